"""Closed-loop simulation of the reduced model under the decoupling controller.

The state is ``x = [x0, y0, phi, theta_r, theta_l, q_1 ... q_n, zeta, E]``: the robot's
coordinates (angles accumulated, heading continuous), ``zeta``, and the energy ``E``
delivered by the inputs and disturbances, ``dE/dt = zeta^T (Q tau + D w)``, integrated
alongside so that the power balance (kinetic plus gravity's potential energy) can be
checked exactly. The plant is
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
from collections.abc import Callable, Sequence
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
from .model import MobileManipulator
from .observer import force_estimate
from .vectors import PAPER_NAMES, RobotNames, as_vector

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
        coords: ``[x0, y0, phi, theta_r, theta_l, q_1 ... q_n]`` (N, 5 + n) [m, rad].
        zeta: ``[dtheta_r, dtheta_l, dq_1 ... dq_n]`` (N, 2 + n) [rad/s].
        y, yd, e: Outputs, desired outputs, errors (N, m) [m].
        tau: Torques (N, 2 + n) [N m].
        w: True disturbance acting on the plant (N, k) [N].
        w_measured: Disturbance fed to the controller (N, k) [N].
        energy: Energy delivered by ``tau`` and ``w`` since t0 (N,) [J].
        kinetic: Kinetic energy ``1/2 zeta^T P zeta`` (N,) [J].
        potential: Gravity's potential energy (N,) [J].
        observer: With a momentum observer, ``{"r": ..., "Dw": ..., "w_hat": ...}``: its
            residual ``r`` (N, nzeta) [N m], the true ``D w`` it estimates, and the force
            estimate ``w_hat = D^+ r`` (N, k) [N] (see :func:`mm_pin.observer.force_estimate`).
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
    potential: np.ndarray | None = None
    names: RobotNames = PAPER_NAMES
    observer: dict[str, np.ndarray] | None = None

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
        """``max |KE(t) + PE(t) - KE(0) - PE(0) - E(t)|`` [J]: the energy delivered by the
        inputs and the disturbance against the change of kinetic and gravity's potential
        energy (for the paper's planar robot gravity does no work and ``PE`` is constant).

        Raises:
            InputError: the energies are not known (a result loaded from CSV; NPZ keeps them).
        """
        potential = self.potential if self.potential is not None else np.zeros_like(self.kinetic)
        if not (np.all(np.isfinite(self.energy)) and np.all(np.isfinite(self.kinetic))
                and np.all(np.isfinite(potential))):
            raise InputError("this result has no energy record (CSV files do not store it; use NPZ)")
        mechanical = self.kinetic + potential
        return float(np.max(np.abs(mechanical - mechanical[0] - self.energy)))

    def state_decoupling_residual(self, other: SimulationResult) -> float:
        """``max |[coords, zeta] - [coords_other, zeta_other]|`` over the common samples: with a
        redundant arm the law decouples the whole state from a measured disturbance."""
        n = self._common(other)
        return float(max(np.max(np.abs(self.coords[:n] - other.coords[:n])),
                         np.max(np.abs(self.zeta[:n] - other.zeta[:n]))))

    def _common(self, other: SimulationResult) -> int:
        n = min(len(self.t), len(other.t))
        if n == 0 or not np.allclose(self.t[:n], other.t[:n], rtol=0, atol=1e-12):
            raise InputError("comparing two results needs them sampled on the same grid")
        return n

    def decoupling_residual(self, other: SimulationResult) -> float:
        """``max |y - y_other|`` [m] over the samples both runs have (same grid)."""
        n = self._common(other)
        return float(np.max(np.abs(self.y[:n] - other.y[:n])))

    def max_torque_change(self, other: SimulationResult) -> np.ndarray:
        """Per-input ``max |tau - tau_other|`` [N m] over the common samples."""
        n = min(len(self.t), len(other.t))
        return np.max(np.abs(self.tau[:n] - other.tau[:n]), axis=0)

    # ------------------------------------------------------------------ files
    @property
    def columns(self) -> tuple[str, ...]:
        """The table's column names (:data:`mm_pin.results.COLUMNS` for the paper's robot; a run
        with an observer adds ``r1.., Dw1.., w_hat1..``)."""
        extra = [f"{key}{j + 1}" for key, arr in (self.observer or {}).items() for j in range(arr.shape[1])]
        return (*_results.columns_for(self.names), *extra)

    def table(self) -> dict[str, np.ndarray]:
        """The result table: one column per name of :attr:`columns`."""
        names = self.names
        cols: dict[str, np.ndarray] = {"t": self.t}
        for name, arr in ((names.coordinates, self.coords), (names.zeta, self.zeta)):
            for k, col in enumerate(name):
                cols[col] = arr[:, k]
        for prefix, arr in (("y", self.y), ("yd", self.yd), ("e", self.e)):
            for k in range(arr.shape[1]):
                cols[f"{prefix}{k + 1}"] = arr[:, k]
        for k, col in enumerate(names.inputs):
            cols[col] = self.tau[:, k]
        for k, col in enumerate(names.disturbance):
            cols[col] = self.w[:, k]
        for key, arr in (self.observer or {}).items():
            for j in range(arr.shape[1]):
                cols[f"{key}{j + 1}"] = arr[:, j]
        return cols

    def _file_metadata(self) -> dict[str, Any]:
        meta = {**self.metadata, "status": self.status, "stop_time": self.stop_time, "message": self.message,
                "nfev": self.nfev}
        if self.names != PAPER_NAMES:
            meta["names"] = self.names.as_dict()
        return meta

    def save_csv(self, path: str | Path) -> Path:
        """Write the result table as CSV, and its metadata as JSON beside it (both atomically)."""
        return _results.write_csv(path, self.table(), self._file_metadata(), columns=self.columns)

    def save_npz(self, path: str | Path) -> Path:
        """Write every array (including ``w_measured`` and the energies) as NPZ."""
        extra = {"w_measured": self.w_measured, "energy": self.energy, "kinetic": self.kinetic}
        if self.potential is not None:
            extra["potential"] = self.potential
        return _results.write_npz(path, self.table(), self._file_metadata(), extra, columns=self.columns)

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
        names = _results.names_of(meta)

        def stack(cols: Sequence[str]) -> np.ndarray:
            return np.column_stack([table[c] for c in cols])

        outputs = names.outputs
        nan = np.full(n, np.nan)
        observer = {}
        for key in ("r", "Dw", "w_hat"):
            count = sum(1 for c in table if c.startswith(key) and c[len(key):].isdigit())
            if count:
                observer[key] = stack([f"{key}{j + 1}" for j in range(count)])
        return cls(
            t=table["t"],
            coords=stack(names.coordinates),
            zeta=stack(names.zeta),
            y=stack(outputs),
            yd=stack([f"yd{k + 1}" for k in range(len(outputs))]),
            e=stack([f"e{k + 1}" for k in range(len(outputs))]),
            tau=stack(names.inputs),
            w=stack(names.disturbance),
            w_measured=extra.get("w_measured", stack(names.disturbance)),
            energy=extra.get("energy", nan),
            kinetic=extra.get("kinetic", nan),
            potential=extra.get("potential"),
            names=names,
            observer=observer or None,
            status=str(meta.get("status", "unknown")),
            stop_time=float(meta.get("stop_time", table["t"][-1])),
            message=str(meta.get("message", "")),
            final_state=np.asarray(meta["final_state"]) if "final_state" in meta else None,
            metadata={k: v for k, v in meta.items()
                      if k not in {"status", "stop_time", "message", "nfev", "names", "columns"}},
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
    initial_coordinates: np.ndarray | Sequence[float] | None = None,
    initial_zeta: np.ndarray | Sequence[float] | None = None,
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
        initial_coordinates: ``[x0, y0, phi, theta_r, theta_l, q_1 ... q_n]`` at t = 0
            (default: ``robot.home``, Simulation I's start for the paper's robot).
        initial_zeta: ``zeta`` at t = 0 (default: at rest).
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
    nc, nz = robot.n_coordinates, robot.nzeta
    coords0 = as_vector("initial_coordinates", robot.home if initial_coordinates is None else initial_coordinates, nc)
    zeta0 = as_vector("initial_zeta", np.zeros(nz) if initial_zeta is None else initial_zeta, nz)
    for name, value in (("duration", duration), ("dt", dt), ("rtol", rtol), ("atol", atol)):
        if not (math.isfinite(value) and value > 0):
            raise InputError(f"{name} must be finite and > 0, got {value!r}")
    if dt > duration:
        raise InputError(f"dt={dt} must not exceed duration={duration}")
    if controller.robot is not robot and controller.robot.n_coordinates != nc:
        raise InputError("the controller's robot does not have the plant's coordinates")
    solver_class = getattr(scipy.integrate, method, None)
    if not (isinstance(solver_class, type) and issubclass(solver_class, scipy.integrate.OdeSolver)):
        raise InputError(f"unknown integration method {method!r}; use e.g. 'DOP853', 'RK45', 'Radau'")
    true_w = disturbance if disturbance is not None else NoDisturbance(robot.n_disturbance)
    meas_w = measured if measured is not None else true_w
    for label, dist in (("disturbance", true_w), ("measured", meas_w)):
        size = np.size(dist(0.0))
        if size != robot.n_disturbance:
            raise InputError(f"{label} has {size} components; this robot's w has {robot.n_disturbance} "
                             f"({', '.join(robot.names.disturbance)}: force on P0 (x, y), force on the end point)")
    controller.reset(coords0)

    n_samples = int(math.floor(duration / dt + 1e-9)) + 1
    grid = np.arange(n_samples) * dt
    observer = controller.disturbance_estimate
    n_obs = observer.size if observer is not None else 0
    ie = nc + nz  # index of the delivered energy E; the observer's integral I follows it
    nx = nc + nz + 1 + n_obs
    states = np.empty((n_samples, nx))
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
        coords, zeta = x[:nc], x[nc : nc + nz]
        q = robot.configuration_from_coordinates(coords, out=qbuf)
        rd, out = evaluate(robot, q, zeta)
        tw = inside(t)
        r = observer.residual(rd.P @ zeta, p0, x[ie + 1 :]) if observer is not None else None
        ctrl = controller.step(t, coords, zeta, meas_w(tw), rd, out, check=False, estimate=r)
        Q_tau = rd.Q @ ctrl.tau
        generalised = Q_tau + rd.D @ true_w(tw)
        dx = np.empty(nx)
        dx[:nc] = robot.coordinate_rates(coords, zeta)
        dx[nc : nc + nz] = solve_spd(rd.P, rd.xi + generalised)
        dx[ie] = zeta @ generalised
        if observer is not None and r is not None:
            dx[ie + 1 :] = observer.integral_rate(observer.pdot_zeta(q, zeta), rd.xi, Q_tau, r)
        return dx

    p0 = robot.reduced_dynamics(qbuf, zeta0).P @ zeta0 if observer is not None else np.zeros(nz)
    x = np.concatenate((coords0, zeta0, [0.0], np.zeros(n_obs)))
    x_reached = x
    states[0] = x
    n_done = 1
    status, message = STATUS_COMPLETED, ""
    start = time.perf_counter()
    t_reached = 0.0
    try:
        cond0 = _condition_number(robot, x)
        if not cond0 <= controller.cond_limit:  # singular at the start: no step can be taken
            raise SingularityError(0.0, x[: nc + nz], cond0, controller.cond_limit)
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
                    raise SingularityError(t_new, solver.y[: nc + nz], cond, controller.cond_limit)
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

    meta: dict[str, Any] = {
        "c": robot.c,
        "r": robot.r,
        "b": robot.b,
        "method": method,
        "rtol": rtol,
        "atol": atol,
        "dt": dt,
        "duration": duration,
        **{k: v for k, v in controller.describe().items() if k != "cond_limit"},
        "disturbance": repr(true_w),
        "measured": repr(meas_w),
        "robot": robot.describe(),
    }
    if robot.params is not None:
        meta["params"] = robot.params.as_dict()
    meta.update(metadata or {})
    result = _record(robot, controller, grid[:n_done], states[:n_done], true_w, meas_w, p0)
    result.status, result.message, result.metadata = status, message, meta
    result.stop_time = float(duration) if status == STATUS_COMPLETED else float(t_reached)
    result.final_state = x_reached.copy()
    meta["final_state"] = x_reached[: nc + nz].tolist()
    result.nfev, result.wall_time = nfev, wall
    return result


def _condition_number(robot: MobileManipulator, x: np.ndarray) -> float:
    """Condition number of ``Phi`` at the state ``x``."""
    from .control import condition_number_block_diagonal
    from .outputs import outputs

    nc = robot.n_coordinates
    q = robot.configuration_from_coordinates(x[:nc])
    return condition_number_block_diagonal(outputs(robot, q, x[nc : nc + robot.nzeta]).Phi)


def _record(
    robot: MobileManipulator,
    controller: DecouplingController,
    t: np.ndarray,
    states: np.ndarray,
    true_w: Disturbance,
    meas_w: Disturbance,
    p0: np.ndarray,
) -> SimulationResult:
    """Evaluate the controller, the energies and the observer at the sampled states."""
    n, nc, nz, m, k = len(t), robot.n_coordinates, robot.nzeta, robot.n_outputs, robot.n_disturbance
    out = {"y": np.empty((n, m)), "yd": np.empty((n, m)), "e": np.empty((n, m)), "tau": np.empty((n, nz)),
           "w": np.empty((n, k)), "w_measured": np.empty((n, k))}
    kinetic = np.empty(n)
    potential = np.empty(n)
    observer = controller.disturbance_estimate
    sizes = {"r": nz, "Dw": nz, "w_hat": k}
    estimates = {key: np.empty((n, size)) for key, size in sizes.items()} if observer is not None else {}
    for i in range(n):
        coords, zeta = states[i, :nc], states[i, nc : nc + nz]
        q = robot.configuration_from_coordinates(coords)
        rd, outs = evaluate(robot, q, zeta)
        w_true, w_meas = true_w(t[i]), meas_w(t[i])
        r = None
        if observer is not None:
            r = observer.residual(rd.P @ zeta, p0, states[i, nc + nz + 1 :])
            estimates["r"][i], estimates["Dw"][i] = r, rd.D @ w_true
            estimates["w_hat"][i] = force_estimate(rd.D, r).w_hat
        try:
            ctrl: ControlOutput | None = controller.step(float(t[i]), coords, zeta, w_meas, rd, outs, estimate=r)
        except SingularityError:
            ctrl = None
        if ctrl is None:
            out["y"][i] = outs.y
            for key in ("yd", "e", "tau"):
                out[key][i] = np.nan
        else:
            out["y"][i], out["yd"][i], out["e"][i], out["tau"][i] = ctrl.y, ctrl.yd, ctrl.e, ctrl.tau
        out["w"][i], out["w_measured"][i] = w_true, w_meas
        kinetic[i] = 0.5 * zeta @ rd.P @ zeta
        potential[i] = robot.potential_energy(q)
    return SimulationResult(
        t=t.copy(),
        coords=states[:, :nc].copy(),
        zeta=states[:, nc : nc + nz].copy(),
        energy=states[:, nc + nz].copy(),
        kinetic=kinetic,
        potential=potential,
        y=out["y"],
        yd=out["yd"],
        e=out["e"],
        tau=out["tau"],
        w=out["w"],
        w_measured=out["w_measured"],
        names=robot.names,
        observer=estimates or None,
    )
