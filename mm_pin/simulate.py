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

import collections
import logging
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
from .disturbance import Disturbance, FunctionDisturbance, NoDisturbance
from .errors import InputError, MmPinError, SingularityError
from .imperfections import MeasurementNoise, torque_limits
from .kernel import ClosedLoop, closed_loop, run_backend, workspaces
from .model import MobileManipulator
from .observer import MomentumObserver, check_sampling, force_estimate
from .terms import Outputs, ReducedDynamics, solve_spd
from .vectors import PAPER_NAMES, RobotNames, as_vector, positive_number
from .workspace import Evaluation

__all__ = ["SimulationResult", "simulate", "estimate_cost", "RunCost", "STATUS_COMPLETED", "STATUS_SINGULAR",
           "STATUS_SOLVER_FAILED"]

STATUS_COMPLETED = "completed"
STATUS_SINGULAR = "singular"
STATUS_SOLVER_FAILED = "solver_failed"
STATUS_INTERRUPTED = "interrupted"

_log = logging.getLogger("mm_pin")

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
        clipped_fraction: With torque limits, per input the fraction of control evaluations
            (samples when sampled, recorded samples when continuous) whose torque was clipped.
        observer: With a momentum observer, ``{"r": ..., "Dw": ..., "w_hat": ...}``: its
            residual ``r`` (N, nzeta) [N m], the true ``D w`` it estimates, and the force
            estimate ``w_hat = D^+ r`` (N, k) [N] (see :func:`mm_pin.observer.force_estimate`).
        bounds: With the limit-aware controller (:mod:`mm_pin.qp`), per sample what its step did:
            ``{"tau_active": (N, nzeta), "acc_active": (N, nzeta), "damping": (N, 1)}``: 1 where a
            torque bound (or grip bound) or an acceleration bound from a velocity or position
            limit was active, and the damping ``lambda^2`` of the singularity-robust mode;
            columns ``tau_active1..``, ``acc_active1..``, ``damping1``.
        contact: On a contact-physics plant (:mod:`mm_pin.mujoco_plant`), per wheel contact
            quantities ``{key: (N, 2)}`` (right, left), keys
            :data:`CONTACT_KEYS`; columns ``{key}_r`` and ``{key}_l``.
        status: ``"completed"``, ``"singular"``, ``"solver_failed"`` or ``"interrupted"``
            (``"unstable"`` on a contact-physics plant).
        stop_time: Time the run reached [s]: the final time, or the last accepted solver
            step before a stop (samples lie on the grid up to it).
        final_state: The state ``[coords, zeta, E]`` at ``stop_time`` (then an observer's integral, if
            any); a result read from a file has ``[coords, zeta]``, which is what the files keep.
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
    clipped_fraction: np.ndarray | None = None
    contact: dict[str, np.ndarray] | None = None
    bounds: dict[str, np.ndarray] | None = None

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
        extra = [f"{key}{j + 1}" for group in (self.observer, self.bounds) for key, arr in (group or {}).items()
                 for j in range(arr.shape[1])]
        extra += [f"{key}_{side}" for key in (self.contact or {}) for side in _WHEEL_SIDES]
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
        for group in (self.observer, self.bounds):
            for key, arr in (group or {}).items():
                for j in range(arr.shape[1]):
                    cols[f"{key}{j + 1}"] = arr[:, j]
        for key, arr in (self.contact or {}).items():
            for j, side in enumerate(_WHEEL_SIDES):
                cols[f"{key}_{side}"] = arr[:, j]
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
        bounds = {}
        for key in BOUND_KEYS:
            count = sum(1 for c in table if c.startswith(key) and c[len(key):].isdigit())
            if count:
                bounds[key] = stack([f"{key}{j + 1}" for j in range(count)])
        contact = {key: stack([f"{key}_{side}" for side in _WHEEL_SIDES]) for key in CONTACT_KEYS
                   if all(f"{key}_{side}" in table for side in _WHEEL_SIDES)}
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
            contact=contact or None,
            bounds=bounds or None,
            status=str(meta.get("status", "unknown")),
            stop_time=float(meta.get("stop_time", table["t"][-1]) if meta.get("stop_time", 0.0) is not None
                            else math.nan),
            message=str(meta.get("message", "")),
            final_state=(np.array([math.nan if v is None else v for v in meta["final_state"]], dtype=float)
                         if isinstance(meta.get("final_state"), list) else None),
            metadata={k: v for k, v in meta.items()
                      if k not in {"status", "stop_time", "message", "nfev", "names", "columns"}},
            nfev=int(meta.get("nfev", 0)),
        )


#: The limit-aware controller's per-sample record (:attr:`SimulationResult.bounds`).
BOUND_KEYS = ("tau_active", "acc_active", "damping")
#: Suffixes of the per-wheel contact columns: right, left.
_WHEEL_SIDES = ("r", "l")
#: Per-wheel quantities of a contact-physics run: the contact point's slip velocity along the
#: wheel's rolling direction and along its axle [m/s], the normal force [N], the friction force
#: along the rolling direction and along the axle [N].
CONTACT_KEYS = ("slip_long", "slip_lat", "normal", "friction_long", "friction_lat")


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
    control_rate: float | None = None,
    delay: int = 0,
    noise: MeasurementNoise | None = None,
    torque_limit: float | Sequence[float] | None = None,
    backend: str = "auto",
) -> SimulationResult:
    """Integrate the closed loop from ``t = 0`` to ``duration`` and sample it every ``dt``.

    Args:
        robot: The plant. The controller's own robot is its model of the plant: build the
            plant with :meth:`MobileManipulator.with_payload` or ``with_scaled_inertias`` of
            the controller's robot for a model mismatch.
        controller: The decoupling controller.
        disturbance: True disturbance acting on the plant (default none).
        measured: Disturbance the controller sees (default: the true one).
        initial_coordinates: ``[x0, y0, phi, theta_r, theta_l, q_1 ... q_n]`` at t = 0
            (default: ``robot.home``, Simulation I's start for the paper's robot).
        initial_zeta: ``zeta`` at t = 0 (default: at rest).
        duration: Final time [s].
        dt: Sampling interval of the result [s].
        method: A scipy ``OdeSolver`` class name (``"DOP853"``, ``"RK45"``, ``"Radau"``...). The
            kernel's loops in C are DOP853; another method steps in Python on the kernel's rates.
        rtol, atol: Solver tolerances.
        max_step: Largest solver step [s].
        progress: Called as ``progress(t, duration)`` after each solver step.
        metadata: Extra entries for the result's metadata.
        control_rate: ``None`` (default): the law acts continuously. A rate [1/s]: the law
            runs at ``t_k = k / control_rate`` on the measured state and its torque is held
            until the next sample (zero-order hold); the plant is integrated exactly between
            samples (the solver restarts at each). An observer is then run in its discrete
            form at the same rate (:class:`~mm_pin.observer.DiscreteMomentumObserver`).
        delay: Measurement delay in whole control samples (sampled control only): the law at
            ``t_k`` sees the state and the measured force of ``t_{k - delay}``.
        noise: :class:`~mm_pin.imperfections.MeasurementNoise` on what the sampled controller
            reads (sampled control only).
        torque_limit: Per-input limit [N m] (a number for all, or one each): the applied
            torque is clipped; ``result.clipped_fraction`` tells how often.
        backend: ``"auto"`` (default): the compiled kernel (:mod:`mm_pin.kernel`) where it is
            available and covers the case, else the Pinocchio path; ``"reference"``: the
            Pinocchio path; ``"fast"``: the kernel, or an :class:`InputError` saying why not.
            Both give the same motion to the integration's tolerance (``docs/speed.md``). A loop that
            the kernel's loops in C do not contain (the limit-aware QP, the observer with a task given
            as a function) runs in Python on the kernel's terms (:class:`mm_pin.kernel.KernelWorkspace`);
            ``result.metadata["compiled"]`` says ``"closed loop"``, ``"terms"`` or ``"none"``.

    Returns:
        The result; check ``result.status`` (the run stops early at a singular ``Phi``
        or a solver failure, keeping what it computed).
    """
    if not isinstance(robot, MobileManipulator):
        raise InputError(f"robot must be a MobileManipulator, got {robot!r}")
    if not isinstance(controller, DecouplingController):
        raise InputError(f"controller must be a DecouplingController, got {controller!r}")
    nc, nz = robot.n_coordinates, robot.nzeta
    coords0 = as_vector("initial_coordinates", robot.home if initial_coordinates is None else initial_coordinates, nc)
    zeta0 = as_vector("initial_zeta", np.zeros(nz) if initial_zeta is None else initial_zeta, nz)
    for name, value in (("duration", duration), ("dt", dt), ("rtol", rtol), ("atol", atol)):
        number = _number(value)
        if not (math.isfinite(number) and number > 0):
            raise InputError(f"{name} must be finite and > 0, got {value!r}")
    duration, dt, rtol, atol = float(duration), float(dt), float(rtol), float(atol)
    if not MIN_RTOL <= rtol <= MAX_TOLERANCE or not atol <= MAX_TOLERANCE:
        name, value = ("atol", atol) if MIN_RTOL <= rtol <= MAX_TOLERANCE else ("rtol", rtol)
        raise InputError(f"{name}={value:g} is outside the solvers' useful range: rtol from {MIN_RTOL:.2g} (100 "
                         f"machine epsilons) and both at most {MAX_TOLERANCE:g} (MIN_RTOL, MAX_TOLERANCE)")
    if dt > duration:
        raise InputError(f"dt={dt} must not exceed duration={duration}")
    model = controller.robot
    if model is not robot and (model.names != robot.names or model.nq != robot.nq or model.nv != robot.nv):
        raise InputError("the controller's robot does not have the plant's joints: a model mismatch may change "
                         "inertias only (MobileManipulator.with_payload, with_scaled_inertias)")
    solver_class = getattr(scipy.integrate, method, None) if isinstance(method, str) else None
    if method not in METHODS or not (isinstance(solver_class, type) and issubclass(solver_class,
                                                                                  scipy.integrate.OdeSolver)):
        raise InputError(f"unknown integration method {method!r}; choose one of {list(METHODS)}")
    max_step = positive_number("max_step", max_step, "s", allow_inf=True)
    true_w, meas_w = disturbance_pair(robot, disturbance, measured)
    limits = torque_limits(torque_limit, nz)
    imperfections: dict[str, Any] = {}
    if control_rate is None:
        if delay != 0 or noise is not None:
            raise InputError("delay and noise need sampled control: give control_rate (samples per second)")
    else:
        control_rate = positive_number("control_rate", control_rate, "1/s")
        if control_rate * duration > 1e7:
            raise InputError(f"control_rate={control_rate} 1/s over {duration} s is more than 1e7 control samples")
        if control_rate * duration < 1.0:
            raise InputError(f"control_rate={control_rate:g} 1/s gives no control sample after t=0 within "
                             f"duration={duration:g} s; it must be at least 1/duration = {1.0 / duration:.3g} 1/s")
        if isinstance(delay, bool) or not isinstance(delay, (int, np.integer)) or delay < 0:
            raise InputError(f"delay must be a whole number of samples >= 0, got {delay!r}")
        if delay >= control_rate * duration:
            raise InputError(f"delay={delay} samples ({delay / control_rate:.3g} s at {control_rate:g} 1/s) is as long "
                             f"as the run ({duration:g} s): the controller would never see a measurement")
        observer = getattr(controller, "disturbance_estimate", None)
        if isinstance(observer, MomentumObserver):  # run as a discrete observer at the control rate
            check_sampling(observer.K, control_rate)
        if noise is not None:
            if not isinstance(noise, MeasurementNoise):
                raise InputError(f"noise must be a MeasurementNoise, got {noise!r}")
            noise.start(nc, nz)
        imperfections.update(control_rate=float(control_rate), delay=int(delay),
                             noise=noise.describe() if noise is not None else None)
    if limits is not None:
        imperfections["torque_limit"] = limits.tolist()
    if model is not robot:
        imperfections["plant"] = robot.describe()
    controller.reset(coords0)

    fast = closed_loop(robot, controller, backend, limits, sampled=control_rate is not None)
    # a loop that stays in Python (the limit-aware QP) reads the kernel's terms where it has them
    work = workspaces(robot, controller, backend) if fast is None else None
    cost = estimate_cost(robot, controller, duration, dt, method=method, control_rate=control_rate, fast=fast)
    check_result_size(cost.samples, cost.bytes, duration, dt)
    if cost.min_steps > MAX_SOLVER_STEPS:
        raise InputError(f"{cost.fastest} makes the closed loop's fastest rate about {cost.rate:.3g} 1/s: {method} "
                         f"would need at least {cost.min_steps:.3g} steps for {duration:g} s, more than "
                         f"MAX_SOLVER_STEPS = {MAX_SOLVER_STEPS:.0e}; lower the gains or shorten the run")
    if cost.bytes > NOTICE_BYTES or cost.seconds > NOTICE_SECONDS:
        _log.warning("a large run: %s", cost.describe())
    n_samples = int(cost.samples)
    grid = np.arange(n_samples) * dt
    run = _Run(robot, controller, true_w, meas_w, limits, grid, solver_class, dict(rtol=rtol, atol=atol,
                                                                                    max_step=max_step), progress,
               fast, work)
    start = time.perf_counter()
    with np.errstate(all="ignore"):  # a run that overflows ends with a status saying so, not with warnings
        if control_rate is None:
            run.continuous(coords0, zeta0, float(duration))
        else:
            run.sampled(coords0, zeta0, float(duration), float(control_rate), int(delay), noise)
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
        "robot": model.describe(),
        **run_backend("closed loop" if run.fast is not None else None, run.work),
    }
    if imperfections:
        meta["imperfections"] = imperfections
    if robot.params is not None:
        meta["params"] = robot.params.as_dict()
    meta.update(metadata or {})
    with np.errstate(all="ignore"):
        result = run.record()
    result.status, result.message, result.metadata = run.status, run.message, meta
    result.stop_time = float(duration) if run.status == STATUS_COMPLETED else float(run.t_reached)
    result.final_state = run.x_reached.copy()
    meta["final_state"] = run.x_reached[: nc + nz].tolist()
    result.nfev, result.wall_time = run.nfev, wall
    return result


#: The most memory [bytes] the sampled result of one run may take.
MAX_RESULT_BYTES = 2e9
#: A run estimated to take more memory [bytes] or time [s] than these is announced up front (a
#: warning of the ``mm_pin`` logger, printed on stderr by the command line): samples, MB, minutes.
NOTICE_BYTES = 100e6
NOTICE_SECONDS = 60.0
#: The solvers' tolerances: scipy raises an ``rtol`` below 100 machine epsilons to that floor, and
#: tolerances above ``MAX_TOLERANCE`` let the error control accept anything (a run that blows up).
MIN_RTOL = 100 * np.finfo(float).eps
MAX_TOLERANCE = 0.1
#: The scipy solvers ``simulate`` accepts by name.
METHODS = ("DOP853", "RK45", "RK23", "Radau", "BDF", "LSODA")
#: Solver steps a run may take before it stops with ``solver_failed``, and the number of steps in
#: a row shorter than ``COLLAPSED_STEP`` times the duration that stops it too: a motion far too
#: violent for the tolerances (e.g. a start a billion metres from the task), or a control that
#: switches back and forth at a state (a sliding mode: a 2 N m switching torque on the paper's
#: robot held DOP853 at 2.5e-10 s steps), would otherwise run for hours with tiny steps. In the
#: presets' runs the shortest step is 3.3e-5 s, except on the approach to a singular Phi: Simulation
#: I's uncompensated case takes 11 steps under the guard (the shortest 1.4e-9 s) before it stops
#: ``singular`` (``python benchmarks/solver_steps.py``).
MAX_SOLVER_STEPS = 5_000_000
COLLAPSED_STEPS = 1000
COLLAPSED_STEP = 1e-9
#: The compiled loops (:mod:`mm_pin.kernel`) return to Python every ``CHUNK_STEPS`` solver steps or
#: control samples, and, with a progress callback, about ``PROGRESS_CALLS`` times a run: to report
#: progress and to see Ctrl-C.
CHUNK_STEPS = 2000
PROGRESS_CALLS = 100
#: A run crawls when its last ``CRAWLING_STEPS`` steps took it less far than that many steps of
#: ``CRAWLING_STEP`` of the run (and of ``CRAWLING_STEP_SECONDS``) would: at that pace it would need
#: millions of steps (a control stiff or switching beyond what the solver follows, e.g. a limit-aware
#: controller whose active set changes between trial states); it stops ``solver_failed`` too. The
#: presets' steps are above both (the shortest 3.3e-5 s), but for the 59 before Simulation I's
#: uncompensated case stops ``singular`` (``python benchmarks/solver_steps.py``).
CRAWLING_STEPS = 2000
CRAWLING_STEP = 1e-6
CRAWLING_STEP_SECONDS = 1e-5


def _number(value: object) -> float:
    """``value`` as a float, NaN when it is not a number (a string, None, a bool)."""
    if isinstance(value, (str, bytes, bool, np.bool_)):
        return math.nan
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError, OverflowError):
        return math.nan


#: Solver steps per second of simulated time of a smooth run (Simulation I takes about 15 with
#: DOP853 at rtol 1e-10), and right-hand-side evaluations per step of each explicit method.
BASE_STEPS_PER_SECOND = 15.0
_EVALUATIONS_PER_STEP = {"DOP853": 12, "RK45": 6, "RK23": 3}


@dataclass(frozen=True)
class RunCost:
    """What a run will cost, estimated before it starts (:func:`estimate_cost`).

    Attributes:
        samples: Samples of the result (``duration / dt + 1``).
        bytes: Memory of the sampled result [bytes] (its CSV file is about 2.5 times larger).
        seconds: Estimated computing time [s] (within a factor of about 3).
        rate: The closed loop's fastest rate [1/s]: the largest of ``sqrt(kp)``, ``kv``, the
            posture gains and the observer gain (continuous control; 0 when sampled).
        fastest: The gain that sets ``rate``, as ``"kv=10 1/s"``.
        min_steps: The fewest steps an explicit solver takes under continuous control for
            ``rate`` (``rate / 4`` per second; 0 for an implicit method or sampled control).
    """

    samples: float
    bytes: float
    seconds: float
    rate: float = 0.0
    fastest: str = ""
    min_steps: float = 0.0

    def describe(self) -> str:
        """``"6e+06 samples, 1.2 GB of results, about 25 min to compute (estimated)"``."""
        size = f"{self.bytes / 1e9:.3g} GB" if self.bytes >= 1e9 else f"{self.bytes / 1e6:.3g} MB"
        minutes = self.seconds / 60.0
        when = (f"{self.seconds:.0f} s" if minutes < 2 else f"{minutes:.0f} min" if minutes < 120
                else f"{minutes / 60:.3g} h")
        return f"{self.samples:.3g} samples, {size} of results, about {when} to compute (estimated)"


def estimate_cost(robot: MobileManipulator, controller: DecouplingController, duration: float, dt: float, *,
                  method: str = "DOP853", control_rate: float | None = None,
                  fast: ClosedLoop | None = None) -> RunCost:
    """What ``simulate(robot, controller, duration=duration, dt=dt, ...)`` will cost: samples, memory,
    and a rough computing time from the time of one evaluation of the dynamics here (of the compiled
    closed loop ``fast``, if the run uses it), the solver steps a smooth run takes
    (:data:`BASE_STEPS_PER_SECOND`, or one per control sample) and, for an explicit method under
    continuous control, those that the closed loop's fastest rate forces."""
    nc, nz = robot.n_coordinates, robot.nzeta
    samples = math.floor(min(duration / dt, 1e300) + 1e-9) + 1.0
    row_bytes = 8 * (2 * (nc + nz + 1) + 3 * robot.n_outputs + 2 * nz + 2 * robot.n_disturbance + 3)
    gains = [("kp", math.sqrt(float(np.max(controller.kp))), float(np.max(controller.kp)), "1/s^2"),
             ("kv", float(np.max(controller.kv)), float(np.max(controller.kv)), "1/s")]
    if controller.redundant:
        kp, kv = float(np.max(controller.posture_kp)), float(np.max(controller.posture_kv))
        gains += [("posture_kp", math.sqrt(kp), kp, "1/s^2"), ("posture_kv", kv, kv, "1/s")]
    observer = controller.disturbance_estimate
    if observer is not None:
        gain = float(np.max(observer.K))
        gains.append(("observer gain", gain, gain, "1/s"))
    name, rate, value, unit = max(gains, key=lambda g: g[1])
    explicit = method in _EVALUATIONS_PER_STEP and control_rate is None
    stiff = rate * duration if explicit else 0.0  # measured: 0.3 to 3 steps per second per 1/s of rate
    steps = max(BASE_STEPS_PER_SECOND * duration, stiff, 0.5 * duration * (control_rate or 0.0))
    zeta = np.zeros(nz)
    x = np.concatenate((robot.home, zeta, [0.0]))
    w = np.zeros(robot.n_disturbance)
    work = robot.create_workspace() if fast is None else None
    one = math.inf
    for _ in range(5):  # the fastest of a few: the first calls are slow (cold caches)
        tic = time.perf_counter()
        if fast is not None:
            fast.rhs(0.0, x, w, w)
        else:
            work.terms(robot.home, zeta)  # type: ignore[union-attr]
        one = min(one, time.perf_counter() - tic)
    if fast is not None:  # one closed-loop rate; the solver's own work is about as much again
        seconds = one * (2.0 * _EVALUATIONS_PER_STEP.get(method, 12) * steps + 1.5 * samples)
    else:
        per_sample = 5.5 if observer is not None else 3.5  # the record evaluates the law and the energies again
        seconds = one * (5.0 * _EVALUATIONS_PER_STEP.get(method, 12) * steps + per_sample * samples)
    return RunCost(samples, samples * row_bytes, seconds, rate, f"{name}={value:g} {unit}", stiff / 4.0)


def check_result_size(samples: float, size: float, duration: float, dt: float) -> None:
    """Refuse a run whose sampled result would take more than :data:`MAX_RESULT_BYTES`.

    Raises:
        InputError: saying how many samples and GB it would need.
    """
    if size > MAX_RESULT_BYTES:
        gigabytes, limit = size / 1e9, MAX_RESULT_BYTES / 1e9
        raise InputError(f"duration={duration:g} s sampled every dt={dt:g} s is {samples:.3g} samples, "
                         f"{gigabytes:.3g} GB of results (the limit is {limit:g} GB); raise dt or shorten the run")


def disturbance_pair(robot: MobileManipulator, disturbance: object, measured: object) -> tuple[Disturbance,
                                                                                               Disturbance]:
    """The true disturbance and the one the controller sees (default: the true one), each a
    :class:`Disturbance` with the robot's number of components.

    Raises:
        InputError: a disturbance is of the wrong kind or size.
    """
    true_w = _as_disturbance("disturbance", disturbance, robot)
    meas_w = _as_disturbance("measured", measured, robot) if measured is not None else true_w
    for label, dist in (("disturbance", true_w), ("measured", meas_w)):
        size = np.size(dist(0.0))
        if size != robot.n_disturbance:
            raise InputError(f"{label} has {size} components; this robot's w has {robot.n_disturbance} "
                             f"({', '.join(robot.names.disturbance)}: force on P0 (x, y), force on the end point)")
    return true_w, meas_w


def _as_disturbance(label: str, value: object, robot: MobileManipulator) -> Disturbance:
    """A :class:`Disturbance` from ``value``: one already, ``None`` (no force), or a plain
    function ``t -> w`` (wrapped, without breakpoints)."""
    if value is None:
        return NoDisturbance(robot.n_disturbance)
    if isinstance(value, Disturbance):
        return value
    if callable(value):
        return FunctionDisturbance(value, size=robot.n_disturbance, name=label)
    raise InputError(f"{label} must be a Disturbance or a function t -> w (N), got {value!r}")


#: A state entry beyond this [m, rad, rad/s] when ``P`` cannot be solved with means that the
#: motion blew up (a wheel turning at a million rad/s), not that the model is wrong.
BLOWN_UP = 1e6


def _accelerations(robot: MobileManipulator, P: np.ndarray, b: np.ndarray, coords: np.ndarray,
                   zeta: np.ndarray) -> np.ndarray:
    """``P^-1 b``; when ``P`` cannot be factorised, an error saying why: a state that blew up, or
    the rows of ``P`` (the masses and inertias) to blame."""
    try:
        return solve_spd(P, b)
    except MmPinError as exc:
        names = (*robot.names.coordinates, *robot.names.zeta)
        state = np.concatenate((coords, zeta))
        wild = [(n, v) for n, v in zip(names, state, strict=True) if not abs(v) <= BLOWN_UP]
        if wild:
            name, value = max(wild, key=lambda item: abs(item[1]) if math.isfinite(item[1]) else math.inf)
            raise MmPinError(f"the motion blew up: {name} reached {value:.3g} ({len(wild)} state entries beyond "
                             f"{BLOWN_UP:g}); there {exc}") from exc
        problem = robot.mass_matrix_problem(P)
        raise MmPinError(f"{exc}: {problem}" if problem else str(exc)) from exc


def _not_finite(robot: MobileManipulator, t: float, coords: np.ndarray, zeta: np.ndarray) -> MmPinError:
    """The error for a right-hand side that is not finite at ``t``: the state entry that ran away."""
    names = (*robot.names.coordinates, *robot.names.zeta)
    state = np.concatenate((coords, zeta))
    k = int(np.argmax(np.where(np.isfinite(state), np.abs(state), np.inf)))
    return MmPinError(f"the state's rates are not finite at t={t:.6g} s: the motion blew up ({names[k]}="
                      f"{state[k]:.3g})")


class _Run:
    """One closed-loop run: the plant, the controller (with its own model), the integration and
    the samples; :meth:`continuous` or :meth:`sampled` fills the states, :meth:`record` the result."""

    def __init__(self, robot: MobileManipulator, controller: DecouplingController, true_w: Disturbance,
                 meas_w: Disturbance, limits: np.ndarray | None, grid: np.ndarray, solver_class: type,
                 solver_options: dict[str, float], progress: ProgressCallback | None,
                 fast: ClosedLoop | None = None, work: tuple[Any, Any] | None = None) -> None:
        self.robot, self.controller, self.model = robot, controller, controller.robot
        self.fast = fast
        self.same = self.model is robot
        # where the plant's and the controller's model's terms are evaluated (mm_pin.workspace): Pinocchio's,
        # or the compiled kernel's for a controller that runs in Python on them (the QP)
        if work is None:
            plant_work = robot.create_workspace()
            work = (plant_work, plant_work if self.same else self.model.create_workspace())
        self.work: Evaluation = work[0]
        self.work_model: Evaluation = work[1]
        self.true_w, self.meas_w, self.limits = true_w, meas_w, limits
        self.grid, self.solver_class, self.options, self.progress = grid, solver_class, solver_options, progress
        self.duration = 0.0
        self.nc, self.nz = robot.n_coordinates, robot.nzeta
        self.observer = controller.disturbance_estimate
        self.states = np.empty((0, 0))
        self.n_done = 0
        self.nfev = 0
        self.steps = 0
        self.status, self.message = STATUS_COMPLETED, ""
        self.t_reached = 0.0
        self.x_reached = np.empty(0)
        self.p0 = np.zeros(self.nz)
        self.segment = [0.0, 0.0]  # the open interval the solver is in; w is evaluated inside it
        self.held: tuple[np.ndarray, np.ndarray, np.ndarray | None] | None = None
        self.clipped = np.zeros(self.nz)
        self.n_controls = 0

    # ---------------------------------------------------------------- shared pieces
    def inside(self, t: float) -> float:
        lo, hi = self.segment
        return min(max(t, math.nextafter(lo, hi)), math.nextafter(hi, lo))

    def clip(self, tau: np.ndarray) -> np.ndarray:
        if self.limits is None:
            return tau
        return np.clip(tau, -self.limits, self.limits)

    def evaluate_model(self, coords: np.ndarray, zeta: np.ndarray, rd: ReducedDynamics,
                       out: Outputs) -> tuple[ReducedDynamics, Outputs]:
        """The controller's model at the state: the plant's terms when they are the same robot."""
        if self.same:
            return rd, out
        return self.work_model.terms(coords, zeta)  # type: ignore[no-any-return]

    def kernel_terms_only(self) -> None:
        """Leave the compiled closed loop for the loop in Python on the kernel's terms (its workspaces)."""
        assert self.fast is not None
        self.work, self.work_model = self.fast.workspaces(self.robot, self.model)
        self.fast = None

    def condition(self, x: np.ndarray) -> float:
        """Condition number of ``Phi`` at the state ``x`` (from the kernel on the fast path)."""
        from .control import condition_number_block_diagonal

        if self.fast is not None:
            return self.fast.condition(x[: self.nc + self.nz + 1])
        nc = self.nc
        return condition_number_block_diagonal(self.work.terms(x[:nc], x[nc : nc + self.nz])[1].Phi)

    def store(self, solver: Any, t_old: float, t_new: float) -> None:
        """Samples of the result grid in ``(t_old, t_new]`` from the solver's last step."""
        grid, n_samples = self.grid, len(self.grid)
        k_end = self.n_done
        while k_end < n_samples and grid[k_end] <= t_new + 1e-12:
            k_end += 1
        if k_end > self.n_done:
            if abs(grid[k_end - 1] - t_new) <= 1e-12 and k_end - self.n_done == 1:
                self.states[self.n_done] = solver.y
            else:
                dense = solver.dense_output()
                self.states[self.n_done : k_end] = dense(np.clip(grid[self.n_done : k_end], t_old, t_new)).T
            self.n_done = k_end

    def integrate(self, rhs: Callable[[float, np.ndarray], np.ndarray], lo: float, hi: float, x: np.ndarray,
                  check_singular: bool, first_step: float | None = None) -> np.ndarray | None:
        """Integrate ``rhs`` over ``[lo, hi]`` from ``x``, storing the grid; ``None`` when it stopped.

        ``first_step`` (a control sample's length) spares the solver its initial step search; the
        step is still error-controlled and shortened when the tolerances need it.
        """
        self.segment[0], self.segment[1] = lo, hi
        options = dict(self.options)
        if first_step is not None and getattr(self.solver_class, "__name__", "") not in ("LSODA",):
            options["first_step"] = min(first_step, hi - lo, options.get("max_step", math.inf))
        solver = self.solver_class(rhs, lo, x, hi, **options)
        tiny = 0  # consecutive steps shorter than COLLAPSED_STEP of the run
        crawl = min(CRAWLING_STEP * self.duration, CRAWLING_STEP_SECONDS)
        recent = collections.deque([solver.t], maxlen=CRAWLING_STEPS + 1)  # the times of the last steps
        while solver.status == "running":
            self.steps += 1
            crawling = len(recent) > CRAWLING_STEPS and solver.t - recent[0] < CRAWLING_STEPS * crawl
            if self.steps > MAX_SOLVER_STEPS or tiny > COLLAPSED_STEPS or crawling:
                guard = _TOO_MANY_STEPS if self.steps > MAX_SOLVER_STEPS else \
                    _COLLAPSED if tiny > COLLAPSED_STEPS else _CRAWLING
                self.status = STATUS_SOLVER_FAILED
                self.message = _loop_stopped(guard, solver.t, crawl, advanced=solver.t - recent[0])
                return None
            t_old = solver.t
            msg = solver.step()
            if solver.status == "failed":
                self.status, self.message = STATUS_SOLVER_FAILED, f"solver failed at t={solver.t:.6g} s: {msg}"
                return None
            tiny = tiny + 1 if solver.t - t_old < COLLAPSED_STEP * max(self.duration, 1e-300) else 0
            recent.append(solver.t)
            self.store(solver, t_old, solver.t)
            self.t_reached, self.x_reached = solver.t, solver.y
            if check_singular:
                cond = self.condition(solver.y)
                if not cond <= self.controller.cond_limit:
                    raise SingularityError(solver.t, solver.y[: self.nc + self.nz], cond, self.controller.cond_limit)
            if self.progress is not None:
                self.progress(solver.t, self.duration)
        return np.asarray(solver.y)

    def start(self, coords0: np.ndarray, zeta0: np.ndarray, n_extra: int) -> np.ndarray:
        nx = self.nc + self.nz + 1 + n_extra
        self.states = np.empty((len(self.grid), nx))
        x = np.concatenate((coords0, zeta0, [0.0], np.zeros(n_extra)))
        self.states[0] = x
        self.n_done = 1
        self.x_reached = x
        return x

    # ---------------------------------------------------------------- continuous control
    def continuous(self, coords0: np.ndarray, zeta0: np.ndarray, duration: float) -> None:
        self.duration = duration
        robot, controller, observer = self.robot, self.controller, self.observer
        nc, nz = self.nc, self.nz
        n_obs = observer.size if observer is not None else 0
        ie = nc + nz  # index of the delivered energy E; the observer's integral I follows it
        if observer is not None:
            self.p0 = self.work_model.dynamics_at(coords0, zeta0).P @ zeta0
        p0 = self.p0

        def rhs(t: float, x: np.ndarray) -> np.ndarray:
            self.nfev += 1
            coords, zeta = x[:nc], x[nc : nc + nz]
            rd, out = self.work.terms(coords, zeta)
            rd_m, out_m = self.evaluate_model(coords, zeta, rd, out)
            tw = self.inside(t)
            r = observer.residual(rd_m.P @ zeta, p0, x[ie + 1 :]) if observer is not None else None
            ctrl = controller.step(t, coords, zeta, self.meas_w(tw), rd_m, out_m, check=False, estimate=r)
            tau = self.clip(ctrl.tau)
            Q_tau = rd.Q @ tau
            generalised = Q_tau + rd.D @ self.true_w(tw)
            dx = np.empty(len(x))
            dx[:nc] = robot.coordinate_rates(coords, zeta)
            dx[nc : nc + nz] = _accelerations(robot, rd.P, rd.xi + generalised, coords, zeta)
            dx[ie] = zeta @ generalised
            if observer is not None and r is not None:
                dx[ie + 1 :] = observer.integral_rate(observer.pdot_zeta(self.work_model.q, zeta), rd_m.xi,
                                                      rd_m.Q @ tau, r)
            if not math.isfinite(dx.sum()):  # else scipy's step size may become NaN and its step loop never end
                raise _not_finite(robot, t, coords, zeta)
            return dx

        spec = self.fast.trajectory_spec() if self.fast is not None else None
        if (spec is not None and self.solver_class is scipy.integrate.DOP853 and _piecewise_constant(self.true_w)
                and _piecewise_constant(self.meas_w)):  # the loop in C is scipy's DOP853
            self.continuous_fast(coords0, zeta0, spec, rhs, n_obs)
            return
        if observer is not None and self.fast is not None:  # only the loop in C runs the observer on the kernel
            self.kernel_terms_only()
        if self.fast is not None:
            fast, reference_rhs = self.fast, rhs

            def rhs(t: float, x: np.ndarray) -> np.ndarray:  # noqa: F811 - the compiled closed loop
                self.nfev += 1
                tw = self.inside(t)
                dx = fast.rhs(t, x, self.meas_w(tw), self.true_w(tw))
                if not math.isfinite(dx.sum()):  # the Pinocchio path says why (a blown-up state, a bad P)
                    self.nfev -= 1
                    return reference_rhs(t, x)
                return dx

        x: np.ndarray | None = self.start(coords0, zeta0, n_obs)
        try:
            assert x is not None
            cond0 = self.condition(x)
            if not cond0 <= controller.cond_limit:  # singular at the start: no step can be taken
                raise SingularityError(0.0, x[: nc + nz], cond0, controller.cond_limit)
            for lo, hi in _segments(0.0, duration, [self.true_w, self.meas_w]):
                x = self.integrate(rhs, lo, hi, x, check_singular=True)
                if x is None:
                    break
        except SingularityError as exc:
            self.status, self.message = STATUS_SINGULAR, str(exc)
        except MmPinError as exc:  # a non-physical state, or a trajectory or disturbance that failed
            self.status, self.message = STATUS_SOLVER_FAILED, f"the run stopped near t={self.t_reached:.6g} s: {exc}"
        except KeyboardInterrupt:
            self.status, self.message = STATUS_INTERRUPTED, f"interrupted at t={self.t_reached:.6g} s"

    def continuous_fast(self, coords0: np.ndarray, zeta0: np.ndarray, spec: np.ndarray,
                        rhs: Callable[[float, np.ndarray], np.ndarray], n_obs: int = 0) -> None:
        """The whole continuous run in the kernel (what :meth:`integrate` does step by step with scipy): the
        same DOP853 steps, dense output, guards and singularity test, in chunks so that progress is
        reported and Ctrl-C is seen. ``rhs`` is the Python rate, used to say why a state blew up."""
        assert self.fast is not None
        fast, nc, nz = self.fast, self.nc, self.nz
        nx = nc + nz + 1 + n_obs
        x = self.start(coords0, zeta0, n_obs)
        observer = np.concatenate((self.observer.K, self.p0)) if self.observer is not None else None
        cond0 = self.condition(x)
        if not cond0 <= self.controller.cond_limit:  # singular at the start: no step can be taken
            self.status = STATUS_SINGULAR
            self.message = str(SingularityError(0.0, x[: nc + nz], cond0, self.controller.cond_limit))
            return
        segments = _segments(0.0, self.duration, [self.true_w, self.meas_w])
        edges = np.array([lo for lo, _ in segments] + [segments[-1][1]])
        middles = 0.5 * (edges[:-1] + edges[1:])
        forces = np.ascontiguousarray(np.hstack((self.meas_w.samples(middles), self.true_w.samples(middles))))
        state = np.concatenate((x, np.zeros(nx), [0.0, 0.0, 0.0, 1.0]))
        info = np.zeros(8)
        info[4] = self.n_done
        recent = np.zeros(CRAWLING_STEPS + 3)
        options = self.options
        crawl = min(CRAWLING_STEP * self.duration, CRAWLING_STEP_SECONDS)
        status = 0
        every = self.duration / PROGRESS_CALLS if self.progress is not None else math.inf
        try:
            while status == 0:
                control = np.array((options["rtol"], options["atol"], options.get("max_step", math.inf),
                                    MAX_SOLVER_STEPS, COLLAPSED_STEP * max(self.duration, 1e-300), COLLAPSED_STEPS,
                                    crawl, CRAWLING_STEPS, self.controller.cond_limit, self.steps, CHUNK_STEPS,
                                    self.t_reached + every, 0, 0, 0, 0), dtype=float)
                fast.continuous(self.grid, self.states, edges, forces, spec, state, control, info, recent, observer)
                status = int(info[0])
                self.steps, self.nfev, self.n_done = int(info[2]), self.nfev + int(info[3]), int(info[4])
                self.t_reached, self.x_reached = float(info[1]), state[:nx].copy()
                if self.progress is not None:
                    self.progress(self.t_reached, self.duration)
        except KeyboardInterrupt:
            self.status, self.message = STATUS_INTERRUPTED, f"interrupted at t={self.t_reached:.6g} s"
            return
        t = self.t_reached
        if status == 6:
            exc = SingularityError(t, state[: nc + nz], float(info[5]), self.controller.cond_limit)
            self.status, self.message = STATUS_SINGULAR, str(exc)
        elif status == 2:  # the scipy path from the last accepted state says what blew up
            segment = next((i for i, (_, hi) in enumerate(segments) if t < hi), len(segments) - 1)
            try:
                y: np.ndarray | None = state[:nx].copy()
                for lo, hi in [(t, segments[segment][1]), *segments[segment + 1 :]]:
                    assert y is not None
                    y = self.integrate(rhs, lo, hi, y, check_singular=True)
                    if y is None:
                        break
                self.status, self.message = STATUS_SOLVER_FAILED, f"the solver failed near t={t:.6g} s"
            except SingularityError as exc:
                self.status, self.message = STATUS_SINGULAR, str(exc)
            except MmPinError as exc:
                self.status = STATUS_SOLVER_FAILED
                self.message = f"the run stopped near t={self.t_reached:.6g} s: {exc}"
        elif status in (_COLLAPSED, _TOO_MANY_STEPS, _STEP_TOO_SMALL, _CRAWLING):
            self.status, self.message = STATUS_SOLVER_FAILED, _loop_stopped(status, t, crawl)

    # ---------------------------------------------------------------- sampled control
    def sampled(self, coords0: np.ndarray, zeta0: np.ndarray, duration: float, rate: float, delay: int,
                noise: MeasurementNoise | None) -> None:
        from .observer import DiscreteMomentumObserver

        self.duration = duration
        controller, model = self.controller, self.model
        nc, nz = self.nc, self.nz
        n_steps = int(math.ceil(duration * rate - 1e-9))
        times = np.minimum(np.arange(n_steps + 1) / rate, duration)
        if (self.fast is not None and self.solver_class is scipy.integrate.DOP853 and _piecewise_constant(self.true_w)
                and _on_samples(self.grid, rate)):  # the loop in C integrates the plant by scipy's DOP853
            self.sampled_fast(coords0, zeta0, times, rate, delay, noise)
            return
        if self.observer is not None and self.fast is not None:  # only the loop in C runs the observer on the kernel
            self.kernel_terms_only()
        discrete = (DiscreteMomentumObserver(model, self.observer.K, rate=rate)
                    if self.observer is not None else None)
        taus = np.full((n_steps, nz), np.nan)
        rs = np.full((n_steps, nz), np.nan) if discrete is not None else None
        tau = np.zeros(nz)

        def rhs(t: float, x: np.ndarray) -> np.ndarray:  # the plant under the held torque
            self.nfev += 1
            return self.plant_rate(t, x, tau)

        fast = self.fast
        if fast is not None:  # a force that is not piecewise constant, or samples off the grid
            reference_rhs = rhs

            def rhs(t: float, x: np.ndarray) -> np.ndarray:  # noqa: F811 - the compiled plant
                self.nfev += 1
                dx = fast.plant(x, tau, self.true_w(self.inside(t)))
                if not math.isfinite(dx.sum()):  # the Pinocchio path says why
                    self.nfev -= 1
                    return reference_rhs(t, x)
                return dx

        x: np.ndarray | None = self.start(coords0, zeta0, 0)
        past: list[np.ndarray] = []  # the true state at each sample: what a delayed sensor reads later
        r = np.zeros(nz) if discrete is not None else None
        k = 0
        try:
            for k in range(n_steps):
                assert x is not None
                t_k = float(times[k])
                past.append(x[: nc + nz].copy())
                j = k - delay  # the sample whose measurements arrive now
                seen = past[max(0, j)]
                coords_m, zeta_m = seen[:nc], seen[nc:]
                if noise is not None:
                    coords_m, zeta_m = noise.sample(coords_m, zeta_m)
                t_seen = float(times[max(0, j)])  # every sensor, the force's too, is delayed alike
                if fast is not None:
                    ctrl = fast.control(t_k, coords_m, zeta_m, self.meas_w(t_seen))
                else:
                    rd_m, out_m = self.work_model.terms(coords_m, zeta_m)
                    if discrete is not None and j >= 0:  # the observer follows the measurements, sample by sample
                        r = discrete.measure(self.work_model.q, zeta_m, rd_m)
                    ctrl = controller.step(t_k, coords_m, zeta_m, self.meas_w(t_seen), rd_m, out_m, estimate=r)
                tau = self.clip(ctrl.tau)
                self.n_controls += 1
                if self.limits is not None:
                    self.clipped += np.abs(ctrl.tau) > self.limits
                taus[k] = tau
                if discrete is not None and j >= 0:
                    discrete.apply(taus[j])  # the torque that acted while sample j was measured
                    assert rs is not None and r is not None
                if rs is not None and r is not None:
                    rs[k] = r
                for lo, hi in _segments(t_k, float(times[k + 1]), [self.true_w]):
                    x = self.integrate(rhs, lo, hi, x, check_singular=False, first_step=hi - lo)
                    if x is None:
                        break
                if x is None:
                    break
                self.t_reached = float(times[k + 1])
        except SingularityError as exc:
            self.status, self.message = STATUS_SINGULAR, str(exc)
            self.t_reached = float(times[k])
            self.n_done = min(self.n_done, int(np.searchsorted(self.grid, self.t_reached + 1e-12)))
        except MmPinError as exc:  # a non-physical state, or a trajectory or disturbance that failed
            self.status, self.message = STATUS_SOLVER_FAILED, f"the run stopped near t={float(times[k]):.6g} s: {exc}"
        except KeyboardInterrupt:
            self.status, self.message = STATUS_INTERRUPTED, f"interrupted at t={self.t_reached:.6g} s"
        self.held = (times[:-1], taus, rs)

    def sampled_fast(self, coords0: np.ndarray, zeta0: np.ndarray, times: np.ndarray, rate: float, delay: int,
                     noise: MeasurementNoise | None) -> None:
        """The whole sampled loop in the kernel (what :meth:`sampled` does sample by sample): the law on the
        delayed, noisy measurement, the held torque, the plant by scipy's DOP853 rule started with the whole
        sample (one step wherever its error estimate accepts it), run in chunks so that progress is
        reported and Ctrl-C is seen."""
        assert self.fast is not None
        fast, nc, nz = self.fast, self.nc, self.nz
        n = len(times) - 1
        nx = nc + nz + 1
        states = np.empty((n + 1, nx))
        states[0] = self.start(coords0, zeta0, 0)
        seen = times[np.maximum(np.arange(n) - delay, 0)]  # every sensor, the force's too, is delayed alike
        refs = np.ascontiguousarray(fast.trajectory.samples(times[:-1]))
        w_meas = np.ascontiguousarray(self.meas_w.samples(seen), dtype=float)
        cuts = np.array([b for b in self.true_w.breakpoints if 0.0 < b < self.duration], dtype=float)
        edges = np.concatenate(([0.0], cuts, [self.duration]))
        w_pieces = self.true_w.samples(0.5 * (edges[:-1] + edges[1:]))
        draws = np.zeros((n, nc + nz))
        if noise is not None:
            for k in range(n):  # the draws of sample() in its order (the values do not depend on the state)
                draws[k, :nc], draws[k, nc:] = noise.sample(np.zeros(nc), np.zeros(nz))
        pieces = np.ascontiguousarray(np.concatenate((w_pieces.ravel(), draws.ravel())))
        taus = np.full((n, nz), np.nan)
        clipped = np.zeros(nz)
        info = np.zeros(6)
        observer = self.observer  # run as the discrete observer at the control rate (observer.py)
        gains = observer.K if observer is not None else np.zeros(nz)
        obs = np.concatenate(([float(observer is not None), 1.0 / rate], gains, self.model.Q.ravel()))
        obs_state = np.zeros(1 + 2 * nz)
        rs = np.full((n, nz), np.nan)
        options = self.options
        min_step = COLLAPSED_STEP * max(self.duration, 1e-300)
        chunk = max(1, min(n, n // PROGRESS_CALLS if self.progress is not None else CHUNK_STEPS))
        k = 0
        status = 0
        try:
            while k < n and status == 0:
                end = min(n, k + chunk)
                control = np.array((k, end, delay, options["rtol"], options["atol"], options.get("max_step", math.inf),
                                    min_step, MAX_SOLVER_STEPS, self.controller.cond_limit, self.steps,
                                    COLLAPSED_STEPS), dtype=float)
                fast.sampled(states, times, refs, w_meas, cuts, pieces, taus, control, info, clipped, obs, obs_state,
                             rs)
                status, k = int(info[0]), int(info[1])
                self.steps, self.nfev = int(info[2]), self.nfev + int(info[3])
                self.n_controls = k + (1 if status in (2, 3, 4, 5) else 0)
                self.t_reached = float(times[k]) if status == 0 else float(info[4])
                if self.progress is not None:
                    self.progress(self.t_reached, self.duration)
        except KeyboardInterrupt:
            self.status, self.message = STATUS_INTERRUPTED, f"interrupted at t={self.t_reached:.6g} s"
        x_last = states[k + 1].copy() if status in (2, 3, 4, 5) else states[k].copy()
        if status == 1:
            measured = states[max(0, k - delay), : nc + nz] + draws[k]
            exc = SingularityError(float(times[k]), measured, float(info[5]), self.controller.cond_limit)
            self.status, self.message = STATUS_SINGULAR, str(exc)
            self.t_reached = float(times[k])
        elif status == 2:
            try:
                self.plant_error(float(times[k]), states[k].copy(), taus[k].copy(), float(times[k + 1]))
            except MmPinError as exc:
                self.status = STATUS_SOLVER_FAILED
                self.message = f"the run stopped near t={float(times[k]):.6g} s: {exc}"
        elif status in (_COLLAPSED, _TOO_MANY_STEPS, _STEP_TOO_SMALL):
            self.status, self.message = STATUS_SOLVER_FAILED, _loop_stopped(status, float(info[4]))
        # rows 0 .. k of states are the state at the samples reached; the result's grid is on them
        index = np.rint(self.grid * rate).astype(int)
        filled = index[index <= k]
        self.states[: len(filled)] = states[filled]
        self.n_done = len(filled)
        self.x_reached = x_last
        self.clipped += clipped
        self.held = (times[:-1], taus, rs if observer is not None else None)

    def plant_rate(self, t: float, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """The Pinocchio plant's rate under a held torque: ``P zeta_dot = xi + Q tau + D w_true`` (unchecked;
        a rate that is not finite raises the error that says why)."""
        robot, nc, nz = self.robot, self.nc, self.nz
        coords, zeta = x[:nc], x[nc : nc + nz]
        rd = self.work.dynamics_at(coords, zeta)
        generalised = rd.Q @ tau + rd.D @ self.true_w(self.inside(t))
        dx = np.empty(len(x))
        dx[:nc] = robot.coordinate_rates(coords, zeta)
        dx[nc : nc + nz] = _accelerations(robot, rd.P, rd.xi + generalised, coords, zeta)
        dx[nc + nz] = zeta @ generalised
        if not math.isfinite(dx.sum()):
            raise _not_finite(robot, t, coords, zeta)
        return dx

    def plant_error(self, t: float, x: np.ndarray, tau: np.ndarray, t_next: float) -> None:
        """Integrate the sample from ``(t, x)`` again with scipy on the Pinocchio plant, to raise the error
        the Pinocchio path gives for a motion that blows up there."""
        nc, nz = self.nc, self.nz

        def rhs(s: float, y: np.ndarray) -> np.ndarray:
            return self.plant_rate(s, y, tau)

        n_done, states = self.n_done, self.states
        self.states = np.empty((len(self.grid), len(x)))  # the retry's samples are not kept
        try:
            for lo, hi in _segments(t, t_next, [self.true_w]):
                y = self.integrate(rhs, lo, hi, x, check_singular=False, first_step=hi - lo)
                if y is None:
                    return
                x = y
        finally:
            self.states, self.n_done = states, n_done
        raise _not_finite(self.robot, t_next, x[:nc], x[nc : nc + nz])

    # ---------------------------------------------------------------- the result
    def record_fast(self, t: np.ndarray, states: np.ndarray, out: dict[str, np.ndarray], kinetic: np.ndarray,
                    potential: np.ndarray, clipped: np.ndarray, held_index: np.ndarray | None,
                    estimates: dict[str, np.ndarray]) -> None:
        """The samples of the result from the compiled kernel, all at once (what :meth:`record` does state
        by state with Pinocchio); ``held_index``: the sampled controller's torque acting at each; with an
        observer, its residual and the force it estimates into ``estimates``."""
        assert self.fast is not None
        fast, nc, nz, observer = self.fast, self.nc, self.nz, self.observer
        w_meas = self.meas_w.samples(t)
        values = fast.record(t, states[:, : nc + nz + 1], w_meas)
        out["w"][:], out["w_measured"][:] = self.true_w.samples(t), w_meas
        kinetic[:], potential[:] = values["energy"][:, 0], values["energy"][:, 1]
        out["y"][:], out["yd"][:], out["e"][:] = values["y"], values["yd"], values["e"]
        singular = ~(values["cond"] <= self.controller.cond_limit)  # the controller raises SingularityError there
        held = self.held[1][held_index] if held_index is not None and self.held is not None else None
        residuals = self.residuals_fast(states, held_index) if observer is not None else None
        tau = values["tau"]
        if residuals is not None and held is None:  # the continuous observer's residual in the law
            for row in np.flatnonzero(~singular).tolist():
                tau[row] = fast.law(float(t[row]), states[row], w_meas[row], residuals[row])
        if held is not None:
            out["tau"][:] = held
        else:
            if self.limits is not None:
                clipped += np.sum((np.abs(tau) > self.limits) & ~singular[:, None], axis=0)
            out["tau"][:] = self.clip(tau)
        for key in ("yd", "e", "tau"):
            out[key][singular] = np.nan
        if residuals is not None:  # what the observer estimates, against the plant's D w
            for i, residual in enumerate(residuals):
                D = fast.kernel.terms(states[i, :nc], states[i, nc : nc + nz], fast.params_plant)[0].D
                estimates["r"][i], estimates["Dw"][i] = residual, D @ out["w"][i]
                estimates["w_hat"][i] = force_estimate(D, residual).w_hat if np.all(np.isfinite(residual)) \
                    else np.nan

    def residuals_fast(self, states: np.ndarray, held_index: np.ndarray | None) -> np.ndarray:
        """The observer's residual ``r`` at each sampled state: the sampled observer's, held; the continuous
        one's from the integral in the state, ``r = K (P zeta - p0 - I)`` with the kernel's ``P``."""
        assert self.fast is not None and self.observer is not None
        if held_index is not None and self.held is not None and self.held[2] is not None:
            return self.held[2][held_index]
        nc, nz = self.nc, self.nz
        return np.array([self.observer.residual(self.fast.momentum(x), self.p0, x[nc + nz + 1 :]) for x in states])

    def record(self) -> SimulationResult:
        """Evaluate the controller, the energies and the observer at the sampled states."""
        robot, controller = self.robot, self.controller
        t, states = self.grid[: self.n_done], self.states[: self.n_done]
        n, nc, nz, m, k = len(t), self.nc, self.nz, robot.n_outputs, robot.n_disturbance
        out = {"y": np.empty((n, m)), "yd": np.empty((n, m)), "e": np.empty((n, m)), "tau": np.empty((n, nz)),
               "w": np.empty((n, k)), "w_measured": np.empty((n, k))}
        kinetic = np.empty(n)
        potential = np.empty(n)
        observer = self.observer
        sizes = {"r": nz, "Dw": nz, "w_hat": k}
        estimates = {key: np.empty((n, size)) for key, size in sizes.items()} if observer is not None else {}
        held_index = None
        if self.held is not None:
            held_index = np.clip(np.searchsorted(self.held[0], t + 1e-12, side="right") - 1, 0,
                                 max(len(self.held[0]) - 1, 0))
        clipped_grid = np.zeros(nz)
        logs = getattr(controller, "last", None) is not None
        bounds = {"tau_active": np.zeros((n, nz)), "acc_active": np.zeros((n, nz)), "damping": np.zeros((n, 1))} \
            if logs else None
        if self.fast is not None:
            self.record_fast(t, states, out, kinetic, potential, clipped_grid, held_index, estimates)
        else:
            for i in range(n):
                coords, zeta = states[i, :nc], states[i, nc : nc + nz]
                rd, outs = self.work.terms(coords, zeta)
                q = self.work.q.copy()
                rd_m, outs_m = self.evaluate_model(coords, zeta, rd, outs)
                w_true, w_meas = self.true_w(t[i]), self.meas_w(t[i])
                r = None
                if observer is not None:
                    if held_index is not None and self.held is not None and self.held[2] is not None:
                        r = self.held[2][held_index[i]]
                    else:
                        r = observer.residual(rd_m.P @ zeta, self.p0, states[i, nc + nz + 1 :])
                    estimates["r"][i], estimates["Dw"][i] = r, rd.D @ w_true
                    estimates["w_hat"][i] = force_estimate(rd.D, np.nan_to_num(r)).w_hat if np.all(np.isfinite(r)) \
                        else np.nan
                try:
                    ctrl: ControlOutput | None = controller.step(float(t[i]), coords, zeta, w_meas, rd_m, outs_m,
                                                                 estimate=np.nan_to_num(r) if r is not None else None)
                except SingularityError:
                    ctrl = None
                if bounds is not None:
                    last = controller.last if ctrl is not None else {}  # type: ignore[attr-defined]
                    for key in bounds:
                        bounds[key][i] = last.get(key, np.nan) if key != "damping" else [last.get(key, np.nan)]
                if ctrl is None:
                    out["y"][i] = outs.y
                    for key in ("yd", "e", "tau"):
                        out[key][i] = np.nan
                else:
                    out["y"][i], out["yd"][i], out["e"][i] = ctrl.y, ctrl.yd, ctrl.e
                    if held_index is not None and self.held is not None:
                        out["tau"][i] = self.held[1][held_index[i]]
                    else:
                        out["tau"][i] = self.clip(ctrl.tau)
                        if self.limits is not None:
                            clipped_grid += np.abs(ctrl.tau) > self.limits
                out["w"][i], out["w_measured"][i] = w_true, w_meas
                kinetic[i] = 0.5 * zeta @ rd.P @ zeta
                potential[i] = self.work.potential_energy(q)
        clipped = None
        if self.limits is not None:
            clipped = self.clipped / max(self.n_controls, 1) if self.held is not None else clipped_grid / max(n, 1)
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
            clipped_fraction=clipped,
            bounds=bounds,
        )


#: The guards that stop a run, by the status codes the compiled loops return (mm_pin.kernel).
_COLLAPSED, _TOO_MANY_STEPS, _STEP_TOO_SMALL, _CRAWLING = 3, 4, 5, 7


def _loop_stopped(guard: int, t: float, crawl: float = 0.0, advanced: float | None = None) -> str:
    """The message of a guard that stopped the solver at ``t`` (:meth:`_Run.integrate` and the compiled
    loops): collapsed steps, too many steps, scipy's step below the spacing of numbers, or crawling
    (``advanced`` [s] in the last steps, where it is known)."""
    if guard == _STEP_TOO_SMALL:
        return f"solver failed at t={t:.6g} s: Required step size is less than spacing between numbers."
    far = f"{advanced:.3g} s" if advanced is not None else f"less than {CRAWLING_STEPS * crawl:.3g} s"
    what = {_COLLAPSED: f"took {COLLAPSED_STEPS} steps in a row shorter than {COLLAPSED_STEP:g} of the run",
            _TOO_MANY_STEPS: f"took more than {MAX_SOLVER_STEPS} steps",
            _CRAWLING: (f"advanced {far} in its last {CRAWLING_STEPS} steps (steps shorter than {crawl:.3g} s "
                        "on average)")}[guard]
    return (f"the solver {what} by t={t:.6g} s: the motion is far too fast for the tolerances, or the control "
            "switches back and forth there (check the initial state, the task, the forces and the controller)")


def _piecewise_constant(disturbance: Disturbance) -> bool:
    """``disturbance`` is constant between its breakpoints (none, a pulse, a step, or a sum of them)."""
    from .disturbance import Pulse, Step, Sum

    if isinstance(disturbance, Sum):
        return all(_piecewise_constant(part) for part in disturbance.parts)
    return type(disturbance) in (NoDisturbance, Pulse, Step)


def _on_samples(grid: np.ndarray, rate: float) -> bool:
    """Every time of the result's grid is a control sample's (``k / rate``)."""
    k = np.rint(grid * rate)
    return bool(np.all(np.abs(k / rate - grid) <= 1e-9 * np.maximum(1.0, grid)))

