"""The limit-aware decoupling controller: a lexicographic QP per control step (``DESIGN.md`` section 2c).

Decision variables ``x = (zeta_dot, tau)``. At every step, with the push the law knows
(``D w`` measured, or the observer's ``r``) written ``f_w``:

.. math::

    \\text{stage 1:}\\quad \\min_{x}\\ \\tfrac12\\lVert A\\dot\\zeta - b\\rVert^2
        + \\tfrac12\\lambda^2\\lVert\\dot\\zeta_{arm}\\rVert^2
    \\quad\\text{s.t.}\\quad P\\dot\\zeta - Q\\tau = \\xi + f_w,\\;
    \\underline a \\le \\dot\\zeta \\le \\overline a,\\; |\\tau| \\le \\overline\\tau

    \\text{stage 2:}\\quad \\min_{x}\\ \\tfrac12(\\dot\\zeta - u_p)^T P (\\dot\\zeta - u_p)
    \\quad\\text{s.t. the same, and}\\quad A\\dot\\zeta = A\\dot\\zeta_1

``A zeta_dot = b`` stacks the tasks (:mod:`mm_pin.tasks`; by default the paper's outputs of
eq. (8)); stage 1's least squares is the slack form of the task equality (its residual is
zero when the bounds allow the task); stage 2 spends what freedom is left on the posture
``u_p`` in the ``P`` metric, and is skipped when stage 1 fixes ``zeta_dot`` (as many
independent task rows as ``zeta`` entries, no damping). The dynamics are an equality, so a
known ``D w`` is cancelled by construction.

**Exactness.** Without an active bound the stage-1 optimum is ``A zeta_dot = b``, and stage 2's
optimum is ``u_p + P^-1 A^T (A P^-1 A^T)^-1 (b - A u_p)``: eq. (13)'s law, with the dynamically
consistent inverse for redundant arms, and ``tau = Q^-1 (P zeta_dot - xi - f_w)`` is eq. (11).
So when the closed-form law's accelerations and torques lie inside every bound, they *are*
the QP's solution: the controller then returns them without solving (``always_solve=False``,
the default); the tests solve the QP anyway and compare.

**As solved.** ``tau`` is eliminated through the dynamics equality (``Q`` is invertible), so each
stage runs over ``zeta_dot`` with the torque bounds as the rows ``Q^-1 P``. The acceleration
bounds carry a slack of weight :data:`VIOLATION_WEIGHT` in stage 1: they give way, by their least
violation, only where the torque bounds leave no motion that keeps them. Stage 2 moves in the
null space of the task rows (``zeta_dot = zeta_dot_1 + N s``), which keeps stage 1's task
accelerations exactly. Every answer is polished on proxsuite's active set (a direct KKT solve).

**Bounds.** ``|tau_k| <= effort_k`` (and the grip bound ``margin mu N r`` for the wheels);
velocity and position limits become acceleration bounds over the look-ahead ``period`` ``h``
(the control period), as in the viability method for discrete-time torque control
(Del Prete, IEEE RA-L 2018), for each joint:

- velocity: ``(-v_max - zeta)/h <= zeta_dot <= (v_max - zeta)/h``;
- position: ``p + h zeta + h^2 zeta_dot / 2 <= p_max`` (and the lower end alike);
- viability: after the step the joint can still stop inside the range with the deceleration
  ``a_max`` (``Limits.acceleration``): ``p' + v'^2 / (2 a_max) <= p_max`` with
  ``v' = zeta + h zeta_dot``, ``p' = p + h (zeta + v') / 2``; solved for ``zeta_dot`` in closed form.

**Singularities.** ``singularity="stop"`` raises :class:`~mm_pin.errors.SingularityError`
beyond ``cond_limit`` as the closed-form law does; ``"damped"`` adds the damping
``lambda^2 = damping^2 (1 - (threshold / cond(Phi))^2)`` on the arm's accelerations once
``cond(Phi)`` passes ``damping_threshold`` (zero below it: the law stays exact there), and
never stops.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, overload

import numpy as np

from .control import ControlOutput, DecouplingController, condition_number_block_diagonal
from .dynamics import ReducedDynamics, block_diagonal_disturbance
from .errors import InputError, MissingDependency, MmPinError, SingularityError
from .limits import GripBound, Limits, limits_of
from .tasks import PostureTask, Task, TaskContext, paper_tasks
from .vectors import positive_number

if TYPE_CHECKING:
    from .model import MobileManipulator
    from .outputs import Outputs
    from .trajectory import Trajectory

__all__ = ["LimitAwareController", "QpInfeasible", "SINGULARITY_MODES", "CONTROLLERS", "make_controller"]

#: ``singularity=`` values.
SINGULARITY_MODES = ("stop", "damped")
#: The controllers ``mm-pin simulate --controller`` offers.
CONTROLLERS = ("closed-form", "qp")
#: proxsuite's iteration cap per solve: a warm-started step takes a few; one that takes hundreds
#: is a degenerate stage (its answer is then not used, see ``_solve``).
MAX_ITERATIONS = 1000
#: Weight of the acceleration bounds' slack ``s`` in stage 1, against the task residual's 1: the
#: bounds from the velocity and position limits give way only where the torque bounds leave no
#: motion that keeps them (then ``s`` is their least violation); ``s = 0`` wherever they can be kept.
VIOLATION_WEIGHT = 1e6
#: Stage 1's regularisation of ``A^T A``, relative to its mean diagonal: it moves the task
#: accelerations by about this relative amount, far below the exactness the tests ask (1e-9).
REGULARIZATION = 1e-12
#: A bound counts as active when the solution is within this (relative) distance of it.
ACTIVE_TOLERANCE = 1e-7


class QpInfeasible(MmPinError):
    """The bounds admit no motion at this state, even with the acceleration bounds relaxed."""


def _proxsuite() -> Any:
    try:
        import proxsuite
    except ImportError as exc:  # pragma: no cover - a dependency
        raise MissingDependency("the limit-aware controller needs proxsuite: pip install proxsuite") from exc
    return proxsuite


class _Stage:
    """One dense proxsuite QP of fixed size, re-initialised and warm-started at every solve."""

    def __init__(self, n: int, n_in: int, eps: float, warm_start: bool = True) -> None:
        proxqp = _proxsuite().proxqp
        self.size, self.eps, self.warm_start = (n, n_in), eps, warm_start
        self.qp = self._new()
        self._no_eq = (np.zeros((0, n)), np.zeros(0))
        self.solved = proxqp.QPSolverOutput.PROXQP_SOLVED
        self.initialised = False
        self.warm = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        self.iterations = 0

    def _new(self) -> Any:
        qp = _proxsuite().proxqp.dense.QP(self.size[0], 0, self.size[1])
        qp.settings.eps_abs = self.eps
        qp.settings.eps_rel = 0.0
        qp.settings.verbose = False
        qp.settings.max_iter = MAX_ITERATIONS
        return qp

    def solve(self, H: np.ndarray, g: np.ndarray, C: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
        """``argmin 1/2 x^T H x + g^T x`` subject to ``lo <= C x <= hi``; ``None`` when proxsuite fails."""
        qp = self.qp
        A, b = self._no_eq
        if self.initialised and self.warm_start:
            qp.settings.initial_guess = self.warm
            qp.update(H, g, A, b, C, lo, hi)
            qp.solve()
            if self._ok():
                return _polish(H, g, C, lo, hi, np.array(qp.results.x), np.array(qp.results.z))
        # a cold start: the first solve, a stage whose variables change meaning between calls,
        # or a warm start that failed
        self.qp = qp = self._new()
        qp.init(H, g, A, b, C, lo, hi)
        qp.solve()
        self.initialised = self._ok()
        x, z = np.array(qp.results.x), np.array(qp.results.z)
        if self.initialised:
            return _polish(H, g, C, lo, hi, x, z)
        # proxsuite stopped short (an ill-conditioned stage near a singular Phi): its last iterate's
        # active set, solved exactly, is the answer when it keeps every bound
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(z))):
            x, z = np.zeros(len(g)), np.zeros(len(lo))  # no iterate to read: try the unconstrained optimum
        return _polish(H, g, C, lo, hi, x, z, strict=True)

    def _ok(self) -> bool:
        res = self.qp.results
        self.iterations = int(res.info.iter)
        return bool(res.info.status == self.solved and np.all(np.isfinite(res.x)))


@overload
def _polish(H: np.ndarray, g: np.ndarray, C: np.ndarray, lo: np.ndarray, hi: np.ndarray, x: np.ndarray,
            z: np.ndarray) -> np.ndarray: ...
@overload
def _polish(H: np.ndarray, g: np.ndarray, C: np.ndarray, lo: np.ndarray, hi: np.ndarray, x: np.ndarray,
            z: np.ndarray, strict: bool) -> np.ndarray | None: ...
def _polish(H: np.ndarray, g: np.ndarray, C: np.ndarray, lo: np.ndarray, hi: np.ndarray, x: np.ndarray,
            z: np.ndarray, strict: bool = False) -> np.ndarray | None:
    """The QP's solution to rounding precision on the active set that proxsuite found.

    The rows of ``C`` at a bound (or with a nonzero multiplier ``z``) become equalities and
    the KKT system of what remains is solved directly. An iterative solver's answer is only as
    smooth as its tolerance; this one is a smooth function of the state while the active set
    holds, which is what an adaptive integrator of the closed loop needs. When the polished
    point leaves a bound (a wrong guess of the active set) the solver's own ``x`` is kept
    (``None`` with ``strict``: the solver's ``x`` is not to be trusted either).
    """
    cx = C @ x
    # active: a multiplier clearly nonzero (or the row exactly at its bound). Snapping rows that are
    # merely near a bound onto it would make the answer jump by that distance between calls.
    zs = 1e-9 * max(1.0, float(np.max(np.abs(z)))) if len(z) else 0.0
    touch = 1e-13 * np.maximum(1.0, np.abs(cx))
    at_lo = np.isfinite(lo) & ((z < -zs) | (cx - lo <= touch))
    at_hi = np.isfinite(hi) & ((z > zs) | (hi - cx <= touch)) & ~at_lo
    active = at_lo | at_hi
    n, m = len(x), int(active.sum())
    Ca = C[active]
    K = np.zeros((n + m, n + m))
    K[:n, :n] = H
    K[:n, n:], K[n:, :n] = Ca.T, Ca
    rhs = np.concatenate((-g, np.where(at_lo, lo, hi)[active]))
    dependent = m > 0 and (m > n or np.linalg.matrix_rank(Ca) < m)
    try:
        if dependent:  # more active rows than they have directions (a degenerate vertex)
            raise np.linalg.LinAlgError
        sol = np.linalg.solve(K, rhs)
    except np.linalg.LinAlgError:  # the least-norm solution, multipliers shared among dependent rows
        sol = np.linalg.lstsq(K, rhs, rcond=None)[0]
    out = sol[:n]
    fallback = None if strict else x
    if not np.all(np.isfinite(out)):
        return fallback
    cy = C @ out
    slack = 1e-9 * np.maximum(1.0, np.abs(cy))
    if np.any(cy < lo - slack) or np.any(cy > hi + slack):
        return fallback
    return out


class LimitAwareController(DecouplingController):
    """Disturbance decoupling within the robot's limits: a lexicographic QP per step (module docstring).

    Takes every argument of :class:`~mm_pin.control.DecouplingController` (trajectory, gains,
    ``compensate``, ``paper_D``, ``posture`` and its gains, an observer), and:

    Args:
        limits: ``"urdf"`` (the description's limits, default), ``"none"``, a TOML file
            (:func:`mm_pin.limits.load_limits`) or a :class:`~mm_pin.limits.Limits`.
        grip: A :class:`~mm_pin.limits.GripBound` for the wheels, or a friction coefficient
            ``mu`` (static loads, default margin), or ``None``.
        tasks: The task stack (:mod:`mm_pin.tasks`), in priority order; default: the paper's
            outputs (eq. 8) with ``trajectory``, ``kp`` and ``kv``.
        period: Look-ahead ``h`` of the velocity and position bounds [s] (the control period
            when the control is sampled).
        singularity: ``"stop"`` or ``"damped"``.
        damping: ``lambda`` at full damping [m/s^2 per rad/s^2 of arm acceleration, i.e. in the
            task's units].
        damping_threshold: ``cond(Phi)`` beyond which damping starts (``"damped"`` only).
        always_solve: Solve the QP even when the closed-form law is inside every bound (the
            answer is the same; for tests and benchmarks).
        eps: proxsuite's absolute tolerance.

    Attributes:
        last: What the last step did: ``{"solver": "closed-form" | "qp" | "relaxed", "tau_active":
            bool array, "acc_active": bool array, "damping": lambda^2, "task_residual": |A zeta_dot - b|}``.
    """

    def __init__(
        self,
        robot: MobileManipulator,
        trajectory: Trajectory | None = None,
        *,
        limits: str | Limits | None = "urdf",
        grip: GripBound | float | None = None,
        tasks: Sequence[Task] | None = None,
        period: float = 0.01,
        singularity: str = "stop",
        damping: float = 0.05,
        damping_threshold: float = 100.0,
        always_solve: bool = False,
        eps: float = 1e-9,
        **options: Any,
    ) -> None:
        if singularity not in SINGULARITY_MODES:
            raise InputError(f"singularity must be one of {list(SINGULARITY_MODES)}, got {singularity!r}")
        if tasks is not None and trajectory is None:  # the tasks carry their own targets
            from .trajectory import Line

            trajectory = Line((0.0,) * robot.n_end, (0.0,) * robot.n_end)
        super().__init__(robot, trajectory, **options)
        if limits is None:
            limits = "none"
        self.limits = limits if isinstance(limits, Limits) else limits_of(robot, limits)
        if self.limits.joints != tuple(robot.wheel_joints + robot.arm_joints):
            raise InputError(f"the limits are for joints {list(self.limits.joints)}, not this robot's "
                             f"{list(robot.wheel_joints + robot.arm_joints)}")
        lim = self.limits
        self._vmax = np.array(lim.velocity)
        self._with_velocity = np.flatnonzero(np.isfinite(lim.velocity))
        ranged = np.isfinite(lim.lower) & np.isfinite(lim.upper)
        ranged[:2] = False  # the wheels turn freely
        self._with_range = np.flatnonzero(ranged)
        self._lower, self._upper = np.array(lim.lower)[ranged], np.array(lim.upper)[ranged]
        self._decel = np.array(lim.acceleration)[ranged]
        if grip is not None and not isinstance(grip, GripBound):
            grip = GripBound(grip)  # type: ignore[arg-type]
        self.grip = grip
        self.period = positive_number("period", period, "s")
        self.singularity = singularity
        self.damping = positive_number("damping", damping)
        self.damping_threshold = positive_number("damping_threshold", damping_threshold, above=1.0)
        if singularity == "damped":
            self.cond_limit = math.inf  # the simulator's singularity stop is off: damping handles it
        self.always_solve = bool(always_solve)
        self.eps = positive_number("eps", eps)
        self._default_tasks = tasks is None
        if tasks is None:
            self.tasks: list[Task] = paper_tasks(robot, self.trajectory, self.kp, self.kv,
                                                 self.orientation_target if robot.orientation else None)
        else:
            self.tasks = list(tasks)
            if not self.tasks or not all(isinstance(task, Task) for task in self.tasks):
                raise InputError(f"tasks must be a non-empty list of mm_pin.tasks.Task objects, got {tasks!r}")
            for task in self.tasks:
                task.check(robot)
        self.n_rows = sum(task.dim for task in self.tasks)
        self.posture_task = PostureTask(robot.n_arm, None, self.posture_kp, self.posture_kv)
        n = robot.nzeta
        self._two_stages = self.n_rows < n
        self._stage1: dict[tuple[int, int], _Stage] = {}
        self._stage2: dict[tuple[int, int], _Stage] = {}
        self._wheel_grip = np.full(2, np.inf)
        self.last: dict[str, Any] = {}
        self.counts = {"closed-form": 0, "qp": 0, "relaxed": 0, "damped": 0}

    # ---------------------------------------------------------------- set-up
    def reset(self, coords: np.ndarray) -> None:
        """Start of a run at ``coords``: posture and orientation targets (as the closed-form law),
        the grip bound from the static wheel loads there, and a check that the start is inside the limits."""
        super().reset(coords)
        coords = np.asarray(coords, dtype=float)
        self.posture_task.posture = np.array(self.posture, dtype=float)
        for task in self.tasks:
            if hasattr(task, "reset"):
                task.reset(self.robot, coords)
        if self._default_tasks and self.robot.orientation:
            self.tasks[-1].target = self.orientation_target  # type: ignore[attr-defined]
        self.limits.check_state(coords, np.zeros(self.robot.nzeta))
        self._wheel_grip = self.grip.torques(self.robot, coords) if self.grip is not None else np.full(2, np.inf)
        self.counts = dict.fromkeys(self.counts, 0)
        for stage in (*self._stage1.values(), *self._stage2.values()):
            stage.initialised = False

    def describe(self) -> dict[str, object]:
        out = super().describe()
        out.update(controller="qp", limits=self.limits.describe(), grip=self.grip.describe() if self.grip else None,
                   period=self.period, singularity=self.singularity, tasks=[t.describe() for t in self.tasks])
        if self.singularity == "damped":
            out.update(damping=self.damping, damping_threshold=self.damping_threshold)
        return out

    # ---------------------------------------------------------------- bounds
    def torque_bounds(self) -> np.ndarray:
        """``tau_max`` per input [N m or N]: the effort limits, and the grip bound on the wheels."""
        tau_max = np.array(self.limits.effort, dtype=float)
        tau_max[:2] = np.minimum(tau_max[:2], self._wheel_grip)
        return tau_max

    def acceleration_bounds(self, coords: np.ndarray, zeta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)`` on ``zeta_dot`` from the velocity, position and viability bounds (module docstring)."""
        h, vmax = self.period, self._vmax
        lower, upper = np.full(len(zeta), -np.inf), np.full(len(zeta), np.inf)
        kv = self._with_velocity
        lower[kv] = (-vmax[kv] - zeta[kv]) / h
        upper[kv] = (vmax[kv] - zeta[kv]) / h
        kp = self._with_range
        if kp.size:
            p, v, a = coords[3 + kp], zeta[kp], self._decel
            room_hi, room_lo = self._upper - p, p - self._lower
            hi_p = np.minimum(2.0 * (room_hi - h * v) / (h * h), _viable(room_hi, v, a, h))
            lo_p = np.maximum(2.0 * (-room_lo - h * v) / (h * h), -_viable(room_lo, -v, a, h))
            lo_all, hi_all = np.maximum(lower[kp], lo_p), np.minimum(upper[kp], hi_p)
            crossed = lo_all > hi_all
            if crossed.any():  # outside a bound already: the position side wins, then their midpoint
                lo_all[crossed], hi_all[crossed] = lo_p[crossed], hi_p[crossed]
                still = lo_all > hi_all
                mid = 0.5 * (lo_all + hi_all)
                lo_all[still], hi_all[still] = mid[still], mid[still]
            lower[kp], upper[kp] = lo_all, hi_all
        return lower, upper

    # ---------------------------------------------------------------- the law
    def _known_push(self, w: np.ndarray, rd: ReducedDynamics, estimate: np.ndarray | None) -> np.ndarray:
        """The generalised force the law cancels: ``D w`` (or the paper's ``D``), the observer's ``r``, or 0."""
        if not self.compensate:
            return np.zeros(self.robot.nzeta)
        if self.disturbance_estimate is not None:
            assert estimate is not None
            return np.asarray(estimate, dtype=float)
        return (block_diagonal_disturbance(rd.D) if self.paper_D else rd.D) @ w

    def step(
        self,
        t: float,
        coords: np.ndarray,
        zeta: np.ndarray,
        w: np.ndarray,
        rd: ReducedDynamics,
        out: Outputs,
        check: bool = True,
        estimate: np.ndarray | None = None,
    ) -> ControlOutput:
        """The control at one state (as :meth:`DecouplingController.step`), within the limits."""
        if self.disturbance_estimate is not None and self.compensate and estimate is None:
            raise InputError("this controller compensates the observer's estimate: pass estimate=r (N m)")
        robot = self.robot
        base = None  # the closed-form law, which is the answer wherever it is inside every bound
        if self._default_tasks and not self.always_solve:
            base = DecouplingController.step(self, t, coords, zeta, w, rd, out, check=False, estimate=estimate)
            cond = base.cond
        else:
            cond = condition_number_block_diagonal(out.Phi)
        if self.singularity == "stop" and check and not cond <= self.cond_limit:
            raise SingularityError(t, np.concatenate((coords, zeta)), cond, self.cond_limit)
        lam2 = 0.0
        if self.singularity == "damped" and cond > self.damping_threshold:
            lam2 = self.damping ** 2 * (1.0 - (self.damping_threshold / cond) ** 2) if math.isfinite(cond) \
                else self.damping ** 2
        tau_max = self.torque_bounds()
        acc_lo, acc_hi = self.acceleration_bounds(coords, zeta)
        if base is not None and lam2 == 0.0 and math.isfinite(cond) and _inside(base.tau, -tau_max, tau_max) \
                and _inside(base.zeta_dot, acc_lo, acc_hi):
            self._note("closed-form", np.zeros(len(zeta), bool), np.zeros(len(zeta), bool), 0.0, 0.0)
            return base
        ctx = TaskContext(robot, t, coords, zeta, robot.configuration_from_coordinates(coords), out)
        rows = [task.compute(ctx) for task in self.tasks]
        A = np.vstack([r.A for r in rows])
        b = np.concatenate([r.b for r in rows])
        push = self._known_push(w, rd, estimate)
        x, solver = self._solve(A, b, rd, push, tau_max, acc_lo, acc_hi, lam2, coords, zeta)
        n = robot.nzeta
        acc, tau = x[:n], x[n:]
        tau_active = np.isfinite(tau_max) & (np.abs(tau) >= tau_max * (1.0 - ACTIVE_TOLERANCE) - ACTIVE_TOLERANCE)
        acc_active = (np.isfinite(acc_lo) & (acc - acc_lo <= ACTIVE_TOLERANCE * np.maximum(1.0, np.abs(acc_lo)))) | \
            (np.isfinite(acc_hi) & (acc_hi - acc <= ACTIVE_TOLERANCE * np.maximum(1.0, np.abs(acc_hi))))
        self._note(solver, tau_active, acc_active, lam2, float(np.linalg.norm(A @ acc - b)))
        y = np.concatenate([r.y for r in rows])
        if self._default_tasks:
            yd = np.concatenate([r.yd for r in rows])
            e = np.concatenate([r.e for r in rows])
            edot = np.concatenate([r.edot for r in rows])
        else:  # another task stack: the result's outputs stay the robot's eq. (8) outputs
            y = out.y
            yd = e = edot = np.full(robot.n_outputs, np.nan)
        return ControlOutput(tau, y, yd, e, edot, A @ acc - b, acc, cond)

    def _note(self, solver: str, tau_active: np.ndarray, acc_active: np.ndarray, lam2: float, residual: float) -> None:
        self.counts[solver] += 1
        if lam2 > 0:
            self.counts["damped"] += 1
        self.last = {"solver": solver, "tau_active": tau_active, "acc_active": acc_active, "damping": lam2,
                     "task_residual": residual}

    def _solve(self, A: np.ndarray, b: np.ndarray, rd: ReducedDynamics, push: np.ndarray, tau_max: np.ndarray,
               acc_lo: np.ndarray, acc_hi: np.ndarray, lam2: float, coords: np.ndarray,
               zeta: np.ndarray) -> tuple[np.ndarray, str]:
        """Both stages; returns ``x = (zeta_dot, tau)`` and which path gave it.

        The dynamics equality gives ``tau = Q^-1 (P zeta_dot - xi - f_w)`` (``Q`` is invertible:
        every ``zeta`` entry is driven), so each stage is solved over ``zeta_dot`` alone with
        the torque bounds as the rows ``Q^-1 P`` of its inequalities: the same problem with
        ``tau`` eliminated, smaller and better conditioned. Stage 2 moves in the null space of
        the task rows, ``zeta_dot = zeta_dot_1 + N s``, so that it keeps stage 1's task
        accelerations exactly and always has ``s = 0`` as a feasible point.
        """
        n = self.robot.nzeta
        Qinv = np.eye(n) if self.robot.Q_is_identity else np.linalg.inv(rd.Q)
        M = Qinv @ rd.P
        c0 = Qinv @ (rd.xi + push)
        # Only the bounds that exist become rows; each torque row is scaled by its limit.
        kt = np.isfinite(tau_max)
        ka = np.isfinite(acc_lo) | np.isfinite(acc_hi)
        nt, na = int(kt.sum()), int(ka.sum())
        scale = tau_max[kt]
        Ct = M[kt] / scale[:, None]
        lo_t, hi_t = (c0[kt] - tau_max[kt]) / scale, (c0[kt] + tau_max[kt]) / scale
        Ca = np.eye(n)[ka]
        # stage 1 over (zeta_dot, s): torque rows hard, acceleration rows softened by s (na entries)
        H = np.zeros((n + na, n + na))
        H[:n, :n] = A.T @ A
        # a redundant task leaves A^T A singular: a regularisation at the rounding level keeps stage 1
        # strictly convex (one smooth solution, which stage 2 then moves in the task's null space)
        if self._two_stages:
            H[:n, :n] += REGULARIZATION * max(1.0, float(np.trace(H[:n, :n])) / n) * np.eye(n)
        if lam2 > 0:
            H[2:n, 2:n] += lam2 * np.eye(n - 2)
        H[n:, n:] = VIOLATION_WEIGHT * np.eye(na)
        g = np.concatenate((-A.T @ b, np.zeros(na)))
        C1 = np.vstack((np.hstack((Ct, np.zeros((nt, na)))), np.hstack((Ca, np.eye(na)))))
        lo = np.concatenate((lo_t, acc_lo[ka]))
        hi = np.concatenate((hi_t, acc_hi[ka]))
        x = self._stage(self._stage1, n + na, nt + na).solve(H, g, C1, lo, hi)
        if x is not None:
            acc = x[:n]
            violated = np.abs(x[n:]) > ACTIVE_TOLERANCE * np.maximum(1.0, np.abs(acc[ka]))
            solver = "relaxed" if violated.any() else "qp"
        else:  # proxsuite gave up (a far-off trial state of the integrator): the torque bounds alone
            solver = "relaxed"
            acc_t = self._stage(self._stage1, n, nt).solve(H[:n, :n], g[:n], Ct, lo_t, hi_t)
            if acc_t is None:
                raise QpInfeasible(f"the QP found no motion within the torque bounds at coords="
                                   f"{np.round(coords, 6).tolist()}, zeta={np.round(zeta, 6).tolist()}")
            acc = acc_t
        C = np.vstack((Ct, Ca))
        lo[nt:] = np.minimum(acc_lo[ka], acc[ka])  # stage 2 keeps what stage 1 had to give up, no more
        hi[nt:] = np.maximum(acc_hi[ka], acc[ka])
        if self._two_stages and lam2 == 0.0:
            _, sv, vt = np.linalg.svd(A)
            rank = int(np.sum(sv > sv[0] * 1e-12)) if sv.size and sv[0] > 0 else 0
            N = vt[rank:].T
            if N.shape[1]:
                u = self.posture_task.target(coords, zeta)
                H2 = N.T @ rd.P @ N
                g2 = N.T @ rd.P @ (acc - u)
                base = C @ acc
                step = self._stage(self._stage2, N.shape[1], nt + na).solve(H2, g2, C @ N, lo - base, hi - base)
                if step is not None:
                    acc = acc + N @ step
        tau = M @ acc - c0
        return np.concatenate((acc, tau)), solver

    def _stage(self, stages: dict[tuple[int, int], _Stage], n: int, n_in: int) -> _Stage:
        """The QP of this size, made on first use; stage 1 is warm-started, stage 2 (whose null-space
        coordinates change meaning from one call to the next) is not."""
        stage = stages.get((n, n_in))
        if stage is None:
            stage = stages[(n, n_in)] = _Stage(n, n_in, self.eps, warm_start=stages is self._stage1)
        return stage


def _viable(room: np.ndarray, v: np.ndarray, a: np.ndarray, h: float) -> np.ndarray:
    """Largest ``zeta_dot`` after which a joint ``room`` from its limit, moving at ``v``, can still
    stop inside it with the deceleration ``a`` (``-a`` where it cannot: brake), per joint."""
    # v'^2 + a h v' + 2 a (h v / 2 - room) <= 0 for v' = v + h zeta_dot
    disc = a * a * h * h - 8.0 * a * (0.5 * h * v - room)
    v_next = 0.5 * (-a * h + np.sqrt(np.maximum(disc, 0.0)))
    return np.where(disc >= 0.0, (v_next - v) / h, -a)


def _inside(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    return bool(((x >= lo) & (x <= hi)).all())


def make_controller(kind: str, robot: MobileManipulator, trajectory: Trajectory | None = None,
                    **options: Any) -> DecouplingController:
    """``"closed-form"`` (:class:`~mm_pin.control.DecouplingController`) or ``"qp"``
    (:class:`LimitAwareController`) with ``options``; the QP's own options are refused for the closed form."""
    if kind == "closed-form":
        qp_only = sorted(set(options) & {"limits", "grip", "tasks", "period", "singularity", "damping",
                                         "damping_threshold", "always_solve", "eps"})
        if qp_only:
            raise InputError(f"{qp_only} are options of the limit-aware controller: choose controller='qp'")
        return DecouplingController(robot, trajectory, **options)
    if kind == "qp":
        return LimitAwareController(robot, trajectory, **options)
    raise InputError(f"controller must be one of {list(CONTROLLERS)}, got {kind!r}")
