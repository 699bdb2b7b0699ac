"""Closed-loop simulation of the reduced model under the decoupling controller.

The state is ``x = [x0, y0, phi, theta_r, theta_l, theta1, theta2, zeta, E]``: the paper's
coordinates (angles accumulated, heading continuous), ``zeta``, and the energy ``E``
delivered by the inputs and disturbances, ``dE/dt = zeta^T (Q tau + D w)``, integrated
alongside so that the power balance can be checked exactly. The plant is
``P zeta_dot = xi + Q tau + D w_true`` (exact ``D``); the controller sees ``w_measured``.

Integration uses a scipy Runge-Kutta solver (DOP853 by default, ``rtol=1e-10``,
``atol=1e-12``) stepped by hand, restarted exactly at the disturbances' jump times, and
sampled on a fixed grid from each step's dense output. If the controller meets a
singular ``Phi`` or the solver fails, the run stops and the result keeps every sample
computed until then, with a status saying why and when.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import scipy.integrate

from . import results as _results
from .control import ControlOutput, DecouplingController
from .disturbance import Disturbance, NoDisturbance
from .dynamics import evaluate, solve_spd
from .errors import InputError, SingularityError
from .model import COORDINATE_NAMES, DISTURBANCE_NAMES, INPUT_NAMES, ZETA_NAMES, MobileManipulator, as_vector
from .scenario import SIMULATION_I

__all__ = ["SimulationResult", "simulate", "STATUS_COMPLETED", "STATUS_SINGULAR", "STATUS_SOLVER_FAILED"]

STATUS_COMPLETED = "completed"
STATUS_SINGULAR = "singular"
STATUS_SOLVER_FAILED = "solver_failed"
STATUS_INTERRUPTED = "interrupted"

ProgressCallback = Callable[[float, float], None]


@dataclass
class SimulationResult:
    """Sampled closed-loop trajectory and how the run ended.

    Attributes:
        t: Sample times [s], shape (N,).
        coords: ``[x0, y0, phi, theta_r, theta_l, theta1, theta2]`` (N, 7) [m, rad].
        zeta: ``[dtheta_r, dtheta_l, dtheta1, dtheta2]`` (N, 4) [rad/s].
        y, yd, e: Outputs, desired outputs, errors (N, 4) [m].
        tau: Torques (N, 4) [N m].
        w: True disturbance acting on the plant (N, 4) [N].
        w_measured: Disturbance fed to the controller (N, 4) [N].
        energy: Energy delivered by ``tau`` and ``w`` since t0 (N,) [J].
        kinetic: Kinetic energy ``1/2 zeta^T P zeta`` (N,) [J].
        status: ``"completed"``, ``"singular"``, ``"solver_failed"`` or ``"interrupted"``.
        stop_time: Time the run reached [s]: the final time, or the last accepted solver
            step before a stop (samples lie on the grid up to it).
        final_state: The state ``[coords, zeta, E]`` at ``stop_time``.
        message: Why the run stopped (empty when completed).
        metadata: Case name, parameters, gains, options.
        nfev: Right-hand-side evaluations.
        wall_time: Integration wall time [s].
    """

    t: np.ndarray
    coords: np.ndarray
    zeta: np.ndarray
    y: np.ndarray
    yd: np.ndarray
    e: np.ndarray
    tau: np.ndarray
    w: np.ndarray
    w_measured: np.ndarray
    energy: np.ndarray
    kinetic: np.ndarray
    status: str = STATUS_COMPLETED
    stop_time: float = math.nan
    final_state: np.ndarray | None = None
    message: str = ""
    metadata: dict[str, Any] = field(default_factory=dict)
    nfev: int = 0
    wall_time: float = 0.0

    @property
    def completed(self) -> bool:
        """True if the run reached its final time."""
        return self.status == STATUS_COMPLETED

    # ------------------------------------------------------------------ quality
    def constraint_residual(self, c: float | None = None) -> float:
        """Largest drift of the heading invariant ``phi - c (theta_r - theta_l)`` [rad].

        The heading constraint integrates to ``phi = phi(0) + c (theta_r - theta_l)``
        (minus its initial value); the simulator integrates ``phi`` separately, so this
        measures integration error. ``c`` defaults to the value in the metadata.
        """
        c = float(self.metadata["c"] if c is None else c)
        inv = self.coords[:, 2] - c * (self.coords[:, 3] - self.coords[:, 4])
        return float(np.max(np.abs(inv - inv[0])))

    def power_balance_residual(self) -> float:
        """``max |KE(t) - KE(0) - E(t)|`` [J]: the energy delivered by the inputs and the
        disturbance against the change of kinetic energy (gravity does no work here).

        Raises:
            InputError: the energies are not known (a result loaded from CSV; NPZ keeps them).
        """
        if not (np.all(np.isfinite(self.energy)) and np.all(np.isfinite(self.kinetic))):
            raise InputError("this result has no energy record (CSV files do not store it; use NPZ)")
        return float(np.max(np.abs(self.kinetic - self.kinetic[0] - self.energy)))

    def decoupling_residual(self, other: SimulationResult) -> float:
        """``max |y - y_other|`` [m] over the samples both runs have (same grid)."""
        n = min(len(self.t), len(other.t))
        if n == 0 or not np.allclose(self.t[:n], other.t[:n], rtol=0, atol=1e-12):
            raise InputError("decoupling_residual needs two results sampled on the same grid")
        return float(np.max(np.abs(self.y[:n] - other.y[:n])))

    def max_torque_change(self, other: SimulationResult) -> np.ndarray:
        """Per-input ``max |tau - tau_other|`` [N m] over the common samples."""
        n = min(len(self.t), len(other.t))
        return np.max(np.abs(self.tau[:n] - other.tau[:n]), axis=0)

    # ------------------------------------------------------------------ files
    def table(self) -> dict[str, np.ndarray]:
        """The columns of :data:`mm_pin.results.COLUMNS`."""
        cols: dict[str, np.ndarray] = {"t": self.t}
        for k, name in enumerate(COORDINATE_NAMES):
            cols[name] = self.coords[:, k]
        for k, name in enumerate(ZETA_NAMES):
            cols[name] = self.zeta[:, k]
        for prefix, arr in (("y", self.y), ("yd", self.yd), ("e", self.e), ("w", self.w)):
            for k in range(4):
                cols[f"{prefix}{k + 1}"] = arr[:, k]
        for k, name in enumerate(INPUT_NAMES):
            cols[name] = self.tau[:, k]
        return cols

    def _file_metadata(self) -> dict[str, Any]:
        return {**self.metadata, "status": self.status, "stop_time": self.stop_time, "message": self.message,
                "nfev": self.nfev}

    def save_csv(self, path: str | Path) -> Path:
        """Write the result table as CSV (atomically); status and metadata in a ``#`` line."""
        return _results.write_csv(path, self.table(), self._file_metadata())

    def save_npz(self, path: str | Path) -> Path:
        """Write every array (including ``w_measured``, ``energy``, ``kinetic``) as NPZ."""
        extra = {"w_measured": self.w_measured, "energy": self.energy, "kinetic": self.kinetic}
        return _results.write_npz(path, self.table(), self._file_metadata(), extra)

    @classmethod
    def load(cls, path: str | Path) -> SimulationResult:
        """Read a result written by :meth:`save_csv` or :meth:`save_npz`.

        Raises:
            ResultFileError: missing, truncated or malformed file.
        """
        path = Path(path)
        table, meta = _results.read_result(path)
        extra: dict[str, np.ndarray] = {}
        if path.suffix.lower() == ".npz":
            with np.load(path, allow_pickle=False) as npz:
                extra = {k[6:]: np.asarray(npz[k]) for k in npz.files if k.startswith("extra_")}
        n = len(table["t"])

        def stack(names: list[str]) -> np.ndarray:
            return np.column_stack([table[c] for c in names])

        nan = np.full(n, np.nan)
        return cls(
            t=table["t"],
            coords=stack(list(COORDINATE_NAMES)),
            zeta=stack(list(ZETA_NAMES)),
            y=stack([f"y{k}" for k in range(1, 5)]),
            yd=stack([f"yd{k}" for k in range(1, 5)]),
            e=stack([f"e{k}" for k in range(1, 5)]),
            tau=stack(list(INPUT_NAMES)),
            w=stack(list(DISTURBANCE_NAMES)),
            w_measured=extra.get("w_measured", stack(list(DISTURBANCE_NAMES))),
            energy=extra.get("energy", nan),
            kinetic=extra.get("kinetic", nan),
            status=str(meta.get("status", "unknown")),
            stop_time=float(meta.get("stop_time", table["t"][-1])),
            message=str(meta.get("message", "")),
            final_state=np.asarray(meta["final_state"]) if "final_state" in meta else None,
            metadata={k: v for k, v in meta.items() if k not in {"status", "stop_time", "message", "nfev"}},
            nfev=int(meta.get("nfev", 0)),
        )


def _segments(t0: float, t_final: float, disturbances: list[Disturbance]) -> list[tuple[float, float]]:
    cuts = sorted({b for d in disturbances for b in d.breakpoints if t0 < b < t_final})
    edges = [t0, *cuts, t_final]
    return list(zip(edges[:-1], edges[1:], strict=True))


def simulate(
    robot: MobileManipulator,
    controller: DecouplingController,
    *,
    disturbance: Disturbance | None = None,
    measured: Disturbance | None = None,
    initial_coordinates: np.ndarray | tuple[float, ...] = SIMULATION_I.initial_coordinates,
    initial_zeta: np.ndarray | tuple[float, ...] = (0.0, 0.0, 0.0, 0.0),
    duration: float = 6.0,
    dt: float = 0.01,
    method: str = "DOP853",
    rtol: float = 1e-10,
    atol: float = 1e-12,
    max_step: float = math.inf,
    progress: ProgressCallback | None = None,
    metadata: dict[str, Any] | None = None,
) -> SimulationResult:
    """Integrate the closed loop from ``t = 0`` to ``duration`` and sample it every ``dt``.

    Args:
        robot: The plant.
        controller: The decoupling controller (its robot should be ``robot``).
        disturbance: True disturbance acting on the plant (default none).
        measured: Disturbance the controller sees (default: the true one).
        initial_coordinates: ``[x0, y0, phi, theta_r, theta_l, theta1, theta2]`` at t = 0
            (default: Simulation I's).
        initial_zeta: ``zeta`` at t = 0 [rad/s].
        duration: Final time [s].
        dt: Sampling interval of the result [s].
        method: A scipy ``OdeSolver`` class name (``"DOP853"``, ``"RK45"``, ``"Radau"``...).
        rtol, atol: Solver tolerances.
        max_step: Largest solver step [s].
        progress: Called as ``progress(t, duration)`` after each solver step.
        metadata: Extra entries for the result's metadata.

    Returns:
        The result; check ``result.status`` (the run stops early at a singular ``Phi``
        or a solver failure, keeping what it computed).
    """
    coords0 = as_vector("initial_coordinates", initial_coordinates, 7)
    zeta0 = as_vector("initial_zeta", initial_zeta, 4)
    for name, value in (("duration", duration), ("dt", dt), ("rtol", rtol), ("atol", atol)):
        if not (math.isfinite(value) and value > 0):
            raise InputError(f"{name} must be finite and > 0, got {value!r}")
    if dt > duration:
        raise InputError(f"dt={dt} must not exceed duration={duration}")
    solver_class = getattr(scipy.integrate, method, None)
    if not (isinstance(solver_class, type) and issubclass(solver_class, scipy.integrate.OdeSolver)):
        raise InputError(f"unknown integration method {method!r}; use e.g. 'DOP853', 'RK45', 'Radau'")
    true_w = disturbance if disturbance is not None else NoDisturbance()
    meas_w = measured if measured is not None else true_w

    n_samples = int(math.floor(duration / dt + 1e-9)) + 1
    grid = np.arange(n_samples) * dt
    states = np.empty((n_samples, 12))
    n_done = 0
    qbuf = robot.configuration_from_coordinates(coords0)
    segment = [0.0, 0.0]  # the open interval the solver is in; w is evaluated inside it
    nfev = 0

    def inside(t: float) -> float:
        lo, hi = segment
        return min(max(t, math.nextafter(lo, hi)), math.nextafter(hi, lo))

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        nonlocal nfev
        nfev += 1
        coords, zeta = x[:7], x[7:11]
        q = robot.configuration_from_coordinates(coords, out=qbuf)
        rd, out = evaluate(robot, q, zeta)
        tw = inside(t)
        ctrl = controller.step(t, coords, zeta, meas_w(tw), rd, out, check=False)
        generalised = rd.Q @ ctrl.tau + rd.D @ true_w(tw)
        dx = np.empty(12)
        dx[:7] = robot.coordinate_rates(coords, zeta)
        dx[7:11] = solve_spd(rd.P, rd.xi + generalised)
        dx[11] = zeta @ generalised
        return dx

    x = np.concatenate((coords0, zeta0, [0.0]))
    x_reached = x
    states[0] = x
    n_done = 1
    status, message = STATUS_COMPLETED, ""
    start = time.perf_counter()
    t_reached = 0.0
    try:
        for lo, hi in _segments(0.0, float(duration), [true_w, meas_w]):
            segment[0], segment[1] = lo, hi
            solver = solver_class(rhs, lo, x, hi, rtol=rtol, atol=atol, max_step=max_step)
            while solver.status == "running":
                t_old = solver.t
                msg = solver.step()
                if solver.status == "failed":
                    status, message = STATUS_SOLVER_FAILED, f"solver failed at t={solver.t:.6g} s: {msg}"
                    break
                t_new = solver.t
                k_end = n_done
                while k_end < n_samples and grid[k_end] <= t_new + 1e-12:
                    k_end += 1
                if k_end > n_done:
                    if abs(grid[k_end - 1] - t_new) <= 1e-12 and k_end - n_done == 1:
                        states[n_done] = solver.y
                    else:
                        dense = solver.dense_output()
                        states[n_done:k_end] = dense(np.clip(grid[n_done:k_end], t_old, t_new)).T
                    n_done = k_end
                t_reached, x_reached = t_new, solver.y
                cond = _condition_number(robot, solver.y)
                if not cond <= controller.cond_limit:
                    raise SingularityError(t_new, solver.y[:11], cond, controller.cond_limit)
                if progress is not None:
                    progress(t_new, float(duration))
            if status != STATUS_COMPLETED:
                break
            x = solver.y
    except SingularityError as exc:
        status = STATUS_SINGULAR
        message = str(exc)
    except KeyboardInterrupt:
        status, message = STATUS_INTERRUPTED, f"interrupted at t={t_reached:.6g} s"
    wall = time.perf_counter() - start

    meta = {
        "c": robot.c,
        "r": robot.r,
        "b": robot.b,
        "method": method,
        "rtol": rtol,
        "atol": atol,
        "dt": dt,
        "duration": duration,
        "kp": controller.kp.tolist(),
        "kv": controller.kv.tolist(),
        "compensate": controller.compensate,
        "paper_D": controller.paper_D,
        "disturbance": repr(true_w),
        "measured": repr(meas_w),
    }
    if robot.params is not None:
        meta["params"] = robot.params.as_dict()
    meta.update(metadata or {})
    result = _record(robot, controller, grid[:n_done], states[:n_done], true_w, meas_w)
    result.status, result.message, result.metadata = status, message, meta
    result.stop_time = float(duration) if status == STATUS_COMPLETED else float(t_reached)
    result.final_state = x_reached.copy()
    meta["final_state"] = x_reached[:11].tolist()
    result.nfev, result.wall_time = nfev, wall
    return result


def _condition_number(robot: MobileManipulator, x: np.ndarray) -> float:
    """Condition number of ``Phi`` at the state ``x``."""
    from .control import condition_number_block_diagonal
    from .outputs import outputs

    q = robot.configuration_from_coordinates(x[:7])
    return condition_number_block_diagonal(outputs(robot, q, x[7:11]).Phi)


def _record(
    robot: MobileManipulator,
    controller: DecouplingController,
    t: np.ndarray,
    states: np.ndarray,
    true_w: Disturbance,
    meas_w: Disturbance,
) -> SimulationResult:
    """Evaluate the controller and the energies at the sampled states."""
    n = len(t)
    out = {k: np.empty((n, 4)) for k in ("y", "yd", "e", "tau", "w", "w_measured")}
    kinetic = np.empty(n)
    for i in range(n):
        coords, zeta = states[i, :7], states[i, 7:11]
        q = robot.configuration_from_coordinates(coords)
        rd, outs = evaluate(robot, q, zeta)
        w_true, w_meas = true_w(t[i]), meas_w(t[i])
        try:
            ctrl: ControlOutput | None = controller.step(float(t[i]), coords, zeta, w_meas, rd, outs)
        except SingularityError:
            ctrl = None
        if ctrl is None:
            out["y"][i] = outs.y
            for k in ("yd", "e", "tau"):
                out[k][i] = np.nan
        else:
            out["y"][i], out["yd"][i], out["e"][i], out["tau"][i] = ctrl.y, ctrl.yd, ctrl.e, ctrl.tau
        out["w"][i], out["w_measured"][i] = w_true, w_meas
        kinetic[i] = 0.5 * zeta @ rd.P @ zeta
    return SimulationResult(
        t=t.copy(),
        coords=states[:, :7].copy(),
        zeta=states[:, 7:11].copy(),
        energy=states[:, 11].copy(),
        kinetic=kinetic,
        y=out["y"],
        yd=out["yd"],
        e=out["e"],
        tau=out["tau"],
        w=out["w"],
        w_measured=out["w_measured"],
    )
