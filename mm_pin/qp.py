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
accelerations exactly.

**Active sets.** Where the bounds allow the task, both stages are one problem: ``min 1/2
(zeta_dot - u_p)^T P (zeta_dot - u_p)`` s.t. ``A zeta_dot = b`` and the bounds (stage 1's optimum
is then the task, nothing relaxed), which is tried first. Every problem is first solved from the
last step's active set, as a direct KKT solve that is then checked for optimality: every other row
within its bounds, every held row's multiplier of the right sign (a strictly convex QP has one
point that passes, its optimum); a failed check corrects the set a few times
(:data:`GUESSES`), as a primal-dual active-set method does. Only then does proxsuite solve, and
its answer is polished the same way from the active set it found (its own ``x`` is kept when
that fails). Consecutive control steps are close, so the guess is nearly always the answer, and
the answer is a smooth function of the state while the active set holds, which is what an
adaptive integrator of the closed loop needs.

**Bounds.** ``|tau_k| <= effort_k`` (and the grip bound ``margin mu N r`` for the wheels);
velocity and position limits become acceleration bounds over the look-ahead ``period`` ``h``
(the control period), as in the viability method for discrete-time torque control
(Del Prete, IEEE RA-L 2018), for each joint:

- velocity: ``(-v_max - zeta)/h <= zeta_dot <= (v_max - zeta)/h``;
- position: ``p + h zeta + h^2 zeta_dot / 2 <= p_max`` (and the lower end alike);
- viability: after the step the joint can still stop inside the range with the deceleration
  ``a_max`` (``Limits.acceleration``): ``p' + v'^2 / (2 a_max) <= p_max`` with
  ``v' = zeta + h zeta_dot``, ``p' = p + h (zeta + v') / 2``; solved for ``zeta_dot`` in closed form.
  Where no ``zeta_dot`` meets it (the joint is too fast to stop in time), the bound is ``-a_max``:
  brake as hard as allowed;
- where the bounds of one joint cross (no acceleration keeps them all: a joint past its range, or
  braking that the velocity bound forbids), the position and stop bounds win over the velocity
  bound; where those cross too, both ends are their midpoint.

**Singularities.** ``singularity="stop"`` raises :class:`~mm_pin.errors.SingularityError`
beyond ``cond_limit`` as the closed-form law does; ``"damped"`` adds the damping
``lambda^2 = damping^2 (1 - (threshold / cond(Phi))^2)`` on the arm's accelerations once
``cond(Phi)`` passes ``damping_threshold`` (zero below it: the law stays exact there), and
never stops.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.linalg.lapack import dgesv as _dgesv

from .control import ControlOutput, DecouplingController, condition_number_block_diagonal
from .dynamics import ReducedDynamics, block_diagonal_disturbance
from .errors import InputError, MissingDependency, MmPinError, SingularityError
from .limits import GripBound, Limits, limits_of
from .tasks import PostureTask, Task, TaskContext, paper_tasks
from .vectors import flag, positive_number

if TYPE_CHECKING:
    from .model import MobileManipulator
    from .outputs import Outputs
    from .trajectory import Trajectory

__all__ = ["LimitAwareController", "QpInfeasible", "SINGULARITY_MODES", "CONTROLLERS", "QP_OPTIONS", "make_controller"]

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
#: Tries of an active-set guess (the last step's, then its corrections) before proxsuite solves.
GUESSES = 4
#: A row off the active set is within its bounds when it is no further past them than this
#: (relative): rounding-level, so that a row joins the set as soon as it reaches its bound.
PRIMAL_TOLERANCE = 1e-11
#: A held row's multiplier may have the wrong sign by this much (relative to the largest multiplier
#: and gradient) before the row leaves the set: at a degenerate point (a row at its bound with a
#: zero multiplier) both sets give the same ``x`` to rounding, and either is taken.
DUAL_TOLERANCE = 1e-10


#: How many entries of a (small) boolean array are true: a C call, where ``ndarray.any()`` costs a
#: Python-level reduction (several times as long on the few entries of a control step).
_count = np.count_nonzero


class QpInfeasible(MmPinError):
    """The bounds admit no motion at this state, even with the acceleration bounds relaxed."""


def _proxsuite() -> Any:
    try:
        import proxsuite
    except ImportError as exc:  # pragma: no cover - a dependency
        raise MissingDependency("the limit-aware controller needs proxsuite: pip install proxsuite") from exc
    return proxsuite


class _Held:
    """The rows of ``lo <= C x <= hi`` that an active-set solve holds at a bound, in the forms its
    KKT solve and check read (made once per set: consecutive steps usually keep the same one)."""

    __slots__ = ("at_lo", "at_hi", "lower", "upper", "index", "sign", "off", "m")

    def __init__(self, at_lo: np.ndarray, at_hi: np.ndarray) -> None:
        self.at_lo, self.at_hi = at_lo, at_hi
        # the held rows: those at their lower bound, then those at their upper bound
        self.lower, self.upper = np.flatnonzero(at_lo), np.flatnonzero(at_hi)
        self.index = np.concatenate((self.lower, self.upper))
        self.m = len(self.index)
        # a multiplier times this is >= 0 at the optimum
        self.sign = np.concatenate((np.full(len(self.lower), -1.0), np.ones(len(self.upper))))
        self.off = ~(at_lo | at_hi)

    @classmethod
    def none(cls, rows: int) -> _Held:
        """No row held."""
        return cls(np.zeros(rows, bool), np.zeros(rows, bool))


class _Stage:
    """One dense QP of fixed size: ``argmin 1/2 x^T H x + g^T x`` s.t. ``E x = e``, ``lo <= C x <= hi``.

    Each solve first tries the active set of the last one (the rows that were at a bound), as a
    direct KKT solve checked for optimality (:func:`_active_set_solve`); consecutive control steps
    are close, so the guess, or a few corrections of it, is usually the answer. Only when that
    fails does proxsuite solve (warm-started), and its answer is polished on its own active set.
    """

    def __init__(self, n: int, n_eq: int, n_in: int, eps: float, warm_start: bool = True,
                 guess: bool = True) -> None:
        proxqp = _proxsuite().proxqp
        self.size, self.eps, self.warm_start, self.guess = (n, n_eq, n_in), eps, warm_start, guess
        self.qp = self._new()
        self.solved = proxqp.QPSolverOutput.PROXQP_SOLVED
        self.initialised = False
        self.warm = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        self._none = _Held.none(n_in)
        self.held = self._none  # the rows the last solve held at a bound: the next one's guess
        self.guessed = self.solver_calls = self.unpolished = 0

    def reset(self) -> None:
        """Forget the last solve (a new run): the next guess is "no bound active"."""
        self.initialised = False
        self.held = self._none

    def _new(self) -> Any:
        qp = _proxsuite().proxqp.dense.QP(*self.size)
        qp.settings.eps_abs = self.eps
        qp.settings.eps_rel = 0.0
        qp.settings.verbose = False
        qp.settings.max_iter = MAX_ITERATIONS
        return qp

    def solve(self, H: np.ndarray, g: np.ndarray, C: np.ndarray, lo: np.ndarray, hi: np.ndarray,
              E: np.ndarray | None = None, e: np.ndarray | None = None, guess_only: bool = False) -> np.ndarray | None:
        """The solution; ``None`` when no answer was found (with ``guess_only``: when the guesses failed)."""
        if E is None or e is None:
            E, e = np.zeros((0, len(g))), np.zeros(0)
        if self.guess:
            found = _active_set_solve(H, g, E, e, C, lo, hi, self.held)
            if found is not None:
                self.guessed += 1
                x, held = found
                self.held = held  # the guess, or its correction: the next solve's guess
                return x
        if guess_only:
            return None
        self.solver_calls += 1
        qp = self.qp
        if self.initialised and self.warm_start:
            qp.settings.initial_guess = self.warm
            qp.update(H, g, E, e, C, lo, hi)
            qp.solve()
            if self._ok():
                return self._polish(H, g, E, e, C, lo, hi, np.array(qp.results.x), np.array(qp.results.z))
        # a cold start: the first solve, a stage whose variables change meaning between calls,
        # or a warm start that failed
        self.qp = qp = self._new()
        qp.init(H, g, E, e, C, lo, hi)
        qp.solve()
        self.initialised = self._ok()
        x, z = np.array(qp.results.x), np.array(qp.results.z)
        if self.initialised:
            return self._polish(H, g, E, e, C, lo, hi, x, z)
        # proxsuite stopped short (an ill-conditioned stage near a singular Phi): its last iterate's
        # active set, solved exactly, is the answer when it keeps every bound
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(z))):
            x, z = np.zeros(len(g)), np.zeros(len(lo))  # no iterate to read: try the unconstrained optimum
        return self._polish(H, g, E, e, C, lo, hi, x, z, strict=True)

    def _ok(self) -> bool:
        res = self.qp.results
        return bool(res.info.status == self.solved and np.all(np.isfinite(res.x)))

    def _polish(self, H: np.ndarray, g: np.ndarray, E: np.ndarray, e: np.ndarray, C: np.ndarray, lo: np.ndarray,
                hi: np.ndarray, x: np.ndarray, z: np.ndarray, strict: bool = False) -> np.ndarray | None:
        """The QP's solution to rounding precision, from the active set proxsuite found.

        The rows with a multiplier clearly nonzero (or exactly at their bound) start the
        active-set solve. An iterative solver's answer is only as smooth as its tolerance; the
        polished one is a smooth function of the state while the active set holds, which is what
        an adaptive integrator of the closed loop needs. When no checked optimum is found from
        there, proxsuite's own ``x`` is the answer (with ``strict``, proxsuite did not converge:
        the polished point when it keeps every bound, else ``None``).
        """
        cx = C @ x
        # snapping rows that are merely near a bound onto it would make the answer jump by that
        # distance between calls: only multipliers decide, and rows exactly at their bound
        zs = 1e-9 * max(1.0, float(np.max(np.abs(z)))) if len(z) else 0.0
        touch = 1e-13 * np.maximum(1.0, np.abs(cx))
        at_lo = np.isfinite(lo) & ((z < -zs) | (cx - lo <= touch))
        at_hi = np.isfinite(hi) & ((z > zs) | (hi - cx <= touch)) & ~at_lo
        held = _Held(at_lo, at_hi)
        found = _active_set_solve(H, g, E, e, C, lo, hi, held)
        if found is not None:
            out, held = found
            self.held = held
            return out
        self.held = held
        self.unpolished += 1
        if not strict:
            return x
        point = _kkt(H, g, E, e, C, lo, hi, held)[0]
        if point is None:
            return None
        cy = C @ point
        slack = 1e-9 * np.maximum(1.0, np.abs(cy))
        return None if np.any(cy < lo - slack) or np.any(cy > hi + slack) else point


def _kkt(H: np.ndarray, g: np.ndarray, E: np.ndarray, e: np.ndarray, C: np.ndarray, lo: np.ndarray,
         hi: np.ndarray, held: _Held) -> tuple[np.ndarray | None, np.ndarray]:
    """``(x, mu)`` of the equality-constrained QP with the rows ``held`` at their bounds (``mu`` the
    multipliers of the held rows, in ``held.index`` order; ``x`` is ``None`` when not finite, or when
    the system is singular and its least-norm solution misses ``E x = e`` or a held row)."""
    n, k, m = len(g), len(e), held.m
    K = np.zeros((n + k + m, n + k + m))  # [[H, W^T], [W, 0]] with W = [E; the held rows of C]
    K[:n, :n] = H
    K[:n, n:n + k], K[n:n + k, :n] = E.T, E
    if m:
        Cw = C[held.index]
        K[:n, n + k:], K[n + k:, :n] = Cw.T, Cw
        rhs = np.concatenate((-g, e, lo[held.lower], hi[held.upper]))
    else:
        rhs = np.concatenate((-g, e))
    info = 1
    if k + m <= n:  # else more rows than directions (a degenerate vertex)
        _, _, sol, info = _dgesv(K, rhs)  # K is kept (a C-ordered array is copied for LAPACK anyway)
    if info != 0:  # singular: the least-norm solution, multipliers shared among dependent rows
        sol = np.linalg.lstsq(K, rhs, rcond=None)[0]
        # a point of the set only if it meets every row held as an equality (dependent rows that
        # agree); rows that contradict each other leave a least-squares compromise, no point
        if (k or m) and not _equalities_met(K[n:, :n], rhs[n:], sol[:n]):
            return None, np.zeros(m)
    x = sol[:n]
    return (x if math.isfinite(sum(sol.tolist())) else None), sol[n + k:]


def _active_set_solve(H: np.ndarray, g: np.ndarray, E: np.ndarray, e: np.ndarray, C: np.ndarray,
                      lo: np.ndarray, hi: np.ndarray, held: _Held) -> tuple[np.ndarray, _Held] | None:
    """The QP's optimum from a guessed active set ``held``, checked: ``(x, the rows held there)`` or ``None``.

    A KKT solve with the guessed rows held at their bounds is the optimum of the (strictly convex)
    QP exactly when it keeps every other row within its bounds, meets ``E x = e``, and every held
    row's multiplier has the sign that pushes away from its bound. Where one of these fails the
    guess is corrected, as in a primal-dual active-set method: rows past a bound join, rows pulling
    toward theirs leave; at most :data:`GUESSES` tries. A row whose bounds are equal is always held.
    """
    if not len(lo):  # no inequalities: the KKT solve is the optimum
        x = _kkt(H, g, E, e, C, lo, hi, held)[0]
        return None if x is None else (x, held)
    tries = GUESSES
    if not held.m:  # the guess "no bound active": the optimum if it keeps every bound
        x = _kkt(H, g, E, e, C, lo, hi, held)[0]
        if x is None:
            return None
        cx = C @ x
        if _inside(cx, lo, hi):  # no tolerance needed
            return x, held
        tol = PRIMAL_TOLERANCE * np.maximum(1.0, np.abs(cx))
        at_lo, at_hi = lo - cx > tol, cx - hi > tol  # the rows it breaks join (the first correction)
        if not (_count(at_lo) or _count(at_hi)):
            return x, held
        held = _Held(at_lo, at_hi)
        tries -= 1
    fixed = lo == hi
    free = None
    if _count(fixed):
        free = ~fixed
        held = _Held(held.at_lo | fixed, held.at_hi & free)
    for _ in range(tries):
        x, mu = _kkt(H, g, E, e, C, lo, hi, held)
        if x is None:
            return None
        cx = C @ x
        off = held.off
        if _count(((cx < lo) | (cx > hi)) & off):  # some row off the set is past a bound: by more than rounding?
            tol = PRIMAL_TOLERANCE * np.maximum(1.0, np.abs(cx))
            past_lo, past_hi = (lo - cx > tol) & off, (cx - hi > tol) & off
            past = bool(_count(past_lo) or _count(past_hi))
        else:
            past = False
        # a held row's multiplier, signed so that a negative one pulls the row toward its bound
        push = mu * held.sign
        pulling = push < 0.0
        if _count(pulling):  # by more than rounding?
            scale = max(1.0, float(np.abs(mu).max()), float(np.abs(g).max()) if len(g) else 0.0)
            pulling = push < -DUAL_TOLERANCE * scale
            if free is not None:
                pulling &= free[held.index]
            pull = bool(_count(pulling))
        else:
            pull = False
        if not (past or pull):
            return x, held
        at_lo, at_hi = held.at_lo, held.at_hi
        if pull:
            leaving = held.index[pulling]
            at_lo, at_hi = at_lo.copy(), at_hi.copy()
            at_lo[leaving] = at_hi[leaving] = False
        if past:
            at_lo, at_hi = at_lo | past_lo, at_hi | past_hi
        held = _Held(at_lo, at_hi)
    return None


def _equalities_met(E: np.ndarray, e: np.ndarray, x: np.ndarray) -> bool:
    """``E x = e`` to rounding (a rank-deficient or overdetermined ``E`` whose ``e`` it cannot reach fails)."""
    return not len(e) or float(np.max(np.abs(E @ x - e))) <= PRIMAL_TOLERANCE * max(1.0, float(np.max(np.abs(e))))


class LimitAwareController(DecouplingController):
    """Disturbance decoupling within the robot's limits: a lexicographic QP per step (module docstring).

    Takes every argument of :class:`~mm_pin.control.DecouplingController` (trajectory, gains,
    ``compensate``, ``paper_D``, ``posture`` and its gains, an observer), and:

    Args:
        limits: ``"urdf"`` (the description's limits, default), ``"none"`` (or ``None``), a TOML file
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
        guess_active_set: Try the last step's active set (checked for optimality) before proxsuite
            solves; ``False`` has proxsuite solve every stage (the answer is the same; for tests
            and benchmarks).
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
        guess_active_set: bool = True,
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
        # per entry and end (row 0 the upper end, row 1 the lower end mirrored), for acceleration_bounds
        self._sign2 = np.array([[1.0], [-1.0]])
        self._vmax2 = np.stack((self._vmax, self._vmax))
        self._bound2 = np.full((2, robot.nzeta), np.inf)
        self._bound2[0, ranged], self._bound2[1, ranged] = np.array(lim.upper)[ranged], -np.array(lim.lower)[ranged]
        decel = np.where(ranged, np.array(lim.acceleration), 1.0)  # 1: any finite deceleration, room is inf there
        self._decel2 = np.stack((decel, decel))
        self._period_terms: tuple[Any, ...] = (math.nan,)
        if grip is not None and not isinstance(grip, GripBound):
            grip = GripBound(grip)  # type: ignore[arg-type]
        self.grip = grip
        self.period = positive_number("period", period, "s")
        self.singularity = singularity
        self.damping = positive_number("damping", damping)
        self.damping_threshold = positive_number("damping_threshold", damping_threshold, above=1.0)
        if singularity == "damped":
            self.cond_limit = math.inf  # the simulator's singularity stop is off: damping handles it
        self.always_solve = flag("always_solve", always_solve)
        self.guess_active_set = flag("guess_active_set", guess_active_set)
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
        self._stage1: dict[tuple[int, int, int], _Stage] = {}
        self._stage2: dict[tuple[int, int, int], _Stage] = {}
        self._kept: dict[tuple[int, int, int], _Stage] = {}  # the task kept as an equality
        self._task_kept = True  # whether the last step kept the task exactly (then try that first)
        self._try_closed_form = True  # whether the last step had no bound active
        self._wheel_grip = np.full(2, np.inf)
        self.last: dict[str, Any] = {}
        self.counts = {"closed-form": 0, "qp": 0, "relaxed": 0, "damped": 0}
        self._refresh_bounds()

    def _refresh_bounds(self) -> None:
        """The torque bounds, and which bounds exist: fixed over a run (the grip bound is set at reset)."""
        n = self.robot.nzeta
        self._tau_max = self.torque_bounds()
        self._kt = np.isfinite(self._tau_max)
        self._tscale = self._tau_max[self._kt]
        self._ka = np.zeros(n, bool)
        self._ka[self._with_velocity] = True
        self._ka[self._with_range] = True
        self._Ca = np.eye(n)[self._ka]
        self._all_accelerations = bool(self._ka.all())
        self._all_torques = bool(self._kt.all())
        self._inv_scale = (1.0 / self._tscale)[:, None]
        # the rows of every stage's inequalities: the torque rows (filled per step), the acceleration rows
        self._C = np.vstack((np.zeros((len(self._tscale), n)), self._Ca))
        # |tau| at or beyond this is at its bound (ACTIVE_TOLERANCE); inf where there is no bound
        self._tau_at = self._tau_max * (1.0 - ACTIVE_TOLERANCE) - ACTIVE_TOLERANCE
        self._neg_tau_max = -self._tau_max
        self._no_bound = np.zeros(n, bool)  # "no bound active" in ``last`` (read-only)
        self._no_bound.flags.writeable = False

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
        self._refresh_bounds()
        self.counts = dict.fromkeys(self.counts, 0)
        for stage in (*self._stage1.values(), *self._stage2.values(), *self._kept.values()):
            stage.reset()
        self._task_kept = self._try_closed_form = True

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
        ends = self._acceleration_ends(coords, zeta)
        return -ends[1], ends[0]

    def _acceleration_ends(self, coords: np.ndarray, zeta: np.ndarray) -> np.ndarray:
        """Both ends of :meth:`acceleration_bounds` as upper bounds, (2, nzeta): row 0 on ``zeta_dot``,
        row 1 on ``-zeta_dot`` (lower = -row 1). A joint without a limit has inf there, which the
        arithmetic keeps."""
        h = self.period
        k = self._period_terms if self._period_terms[0] == h else self._terms_of(h)
        sz = self._sign2 * zeta
        ends = k[1] - sz * k[2]  # velocity: |zeta + h zeta_dot| <= v_max
        if self._with_range.size:
            room = self._bound2 - self._sign2 * coords[3:]  # to the upper end; from the lower end
            position = (room - h * sz) * k[3]  # p + h zeta + h^2 zeta_dot / 2 <= p_max
            # viability: after the step, moving at v' = v + h zeta_dot, the joint can still stop inside
            # the range with the deceleration a: v'^2 + a h v' + 2 a (h v / 2 - room) <= 0, whose root
            # is v' = (sqrt(disc) - a h) / 2 with disc = (a h)^2 + 8 a (room - h v / 2)
            disc = k[5] + k[6] * (room - 0.5 * h * sz)
            viable = (np.sqrt(np.maximum(disc, 0.0)) - k[4] - 2.0 * sz) * (0.5 / h)
            if _count(disc < 0.0):  # no speed after the step can stop inside the range: brake
                viable = np.where(disc >= 0.0, viable, -self._decel2)
            np.minimum(position, viable, out=position)
            np.minimum(ends, position, out=ends)
            crossed = ends[0] + ends[1] < 0.0
            if _count(crossed):
                # no acceleration keeps them all (a joint past its range, or braking that the velocity
                # bound forbids): the position and stop bounds win over the velocity bound, and where
                # those cross too (too far out to come back and still stop), their midpoint
                ends[:, crossed] = position[:, crossed]
                still = ends[0] + ends[1] < 0.0
                mid = 0.5 * (ends[0, still] - ends[1, still])
                ends[0, still], ends[1, still] = mid, -mid
        return ends

    def _terms_of(self, h: float) -> tuple[Any, ...]:
        """The terms of :meth:`acceleration_bounds` that depend on the period ``h`` only (kept until it changes)."""
        a = self._decel2
        self._period_terms = (h, self._vmax2 / h, 1.0 / h, 2.0 / (h * h), a * h, (a * h) ** 2, 8.0 * a)
        return self._period_terms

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
        # (tried first unless the last step had a bound active: then the QP is likely needed again)
        if self._default_tasks and not self.always_solve and self._try_closed_form:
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
        tau_max = self._tau_max
        ends = self._acceleration_ends(coords, zeta)
        acc_lo, acc_hi = -ends[1], ends[0]
        if base is not None and lam2 == 0.0 and math.isfinite(cond) and _inside(base.tau, self._neg_tau_max, tau_max) \
                and _inside(base.zeta_dot, acc_lo, acc_hi):
            self._note("closed-form", self._no_bound, self._no_bound, 0.0, 0.0)
            return base
        ctx = TaskContext(robot, t, coords, zeta, None, out, self.workspace)
        rows = [task.compute(ctx) for task in self.tasks]
        A = np.concatenate([r.A for r in rows])
        b = np.concatenate([r.b for r in rows])
        push = self._known_push(w, rd, estimate)
        acc, tau, solver = self._solve(A, b, rd, push, acc_lo, acc_hi, lam2, coords, zeta)
        tau_active = np.abs(tau) >= self._tau_at
        # an acceleration bound is active within ACTIVE_TOLERANCE of either end (the rows with a bound only)
        tol = np.abs(ends)
        np.maximum(tol, 1.0, out=tol)
        tol *= ACTIVE_TOLERANCE
        near = ends - self._sign2 * acc <= tol
        acc_active = (near[0] | near[1]) & self._ka
        residual = A @ acc - b
        self._note(solver, tau_active, acc_active, lam2, math.sqrt(float(residual @ residual)))
        self._try_closed_form = not (lam2 > 0 or _count(tau_active) or _count(acc_active))
        if self._default_tasks:  # the tasks' values are the outputs y of eq. (8), in their order
            yd = np.concatenate([r.yd for r in rows])
            e = np.concatenate([r.e for r in rows])
            edot = np.concatenate([r.edot for r in rows])
            v = out.Phi @ acc + out.Phidot_zeta  # the output accelerations the step commands (eq. 13)
        else:  # another task stack: the result's outputs stay the robot's eq. (8) outputs
            yd = e = edot = v = np.full(robot.n_outputs, np.nan)
        return ControlOutput(tau, out.y, yd, e, edot, v, acc, cond)

    def _note(self, solver: str, tau_active: np.ndarray, acc_active: np.ndarray, lam2: float, residual: float) -> None:
        self.counts[solver] += 1
        if lam2 > 0:
            self.counts["damped"] += 1
        self.last = {"solver": solver, "tau_active": tau_active, "acc_active": acc_active, "damping": lam2,
                     "task_residual": residual}

    def _solve(self, A: np.ndarray, b: np.ndarray, rd: ReducedDynamics, push: np.ndarray,
               acc_lo: np.ndarray, acc_hi: np.ndarray, lam2: float, coords: np.ndarray,
               zeta: np.ndarray) -> tuple[np.ndarray, np.ndarray, str]:
        """Both stages; returns ``(zeta_dot, tau)`` and which path gave it.

        The dynamics equality gives ``tau = Q^-1 (P zeta_dot - xi - f_w)`` (``Q`` is invertible:
        every ``zeta`` entry is driven), so each stage is solved over ``zeta_dot`` alone with
        the torque bounds as the rows ``Q^-1 P`` of its inequalities: the same problem with
        ``tau`` eliminated, smaller and better conditioned. Stage 2 moves in the null space of
        the task rows, ``zeta_dot = zeta_dot_1 + N s``, so that it keeps stage 1's task
        accelerations exactly and always has ``s = 0`` as a feasible point.
        """
        n = self.robot.nzeta
        if self.robot.Q_is_identity:
            M, c0 = rd.P, rd.xi + push
        else:  # (M | c0) = Q^-1 (P | xi + f_w), one factorisation
            _, _, sol, info = _dgesv(rd.Q, np.column_stack((rd.P, rd.xi + push)))
            if info != 0:
                raise QpInfeasible(f"the input matrix Q is singular at coords={np.round(coords, 6).tolist()}")
            M, c0 = sol[:, :n], sol[:, n]
        # Only the bounds that exist become rows (which do is fixed per run, _refresh_bounds); each
        # torque row is scaled by its limit.
        ka = self._ka
        nt, na = len(self._tscale), len(self._Ca)
        C = self._C.copy()
        Ct = C[:nt]
        np.multiply(M if self._all_torques else M[self._kt], self._inv_scale, out=Ct)
        # |tau / tau_max| <= 1 with tau / tau_max = Ct zeta_dot - c0 / tau_max
        c0t = (c0 if self._all_torques else c0[self._kt]) * self._inv_scale[:, 0]
        lo, hi = np.empty(nt + na), np.empty(nt + na)
        np.subtract(c0t, 1.0, out=lo[:nt])
        np.add(c0t, 1.0, out=hi[:nt])
        lo[nt:], hi[nt:] = (acc_lo, acc_hi) if self._all_accelerations else (acc_lo[ka], acc_hi[ka])
        if lam2 == 0.0 and self._task_kept and self.guess_active_set:
            acc = self._keep_task(A, b, rd.P, C, lo, hi, coords, zeta)
            if acc is not None:
                return acc, M @ acc - c0, "qp"
        lo_t, hi_t = lo[:nt], hi[:nt]
        Ca = self._Ca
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
        x = self._stage(self._stage1, n + na, nt + na).solve(H, g, C1, lo, hi)
        if x is not None:
            acc = x[:n]
            violated = np.abs(x[n:]) > ACTIVE_TOLERANCE * np.maximum(1.0, np.abs(acc[ka]))
            solver = "relaxed" if _count(violated) else "qp"
            # try the task as an equality again once stage 1 keeps it
            self._task_kept = solver == "qp" and float(np.linalg.norm(A @ acc - b)) <= \
                ACTIVE_TOLERANCE * max(1.0, float(np.linalg.norm(b)))
        else:  # proxsuite gave up (a far-off trial state of the integrator): the torque bounds alone
            solver = "relaxed"
            self._task_kept = False
            acc_t = self._stage(self._stage1, n, nt).solve(H[:n, :n], g[:n], Ct, lo_t, hi_t)
            if acc_t is None:
                raise QpInfeasible(f"the QP found no motion within the torque bounds at coords="
                                   f"{np.round(coords, 6).tolist()}, zeta={np.round(zeta, 6).tolist()}")
            acc = acc_t
        lo, hi = lo.copy(), hi.copy()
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
        return acc, M @ acc - c0, solver

    def _stage(self, stages: dict[tuple[int, int, int], _Stage], n: int, n_in: int, n_eq: int = 0) -> _Stage:
        """The QP of this size, made on first use; stage 1 is warm-started, stage 2 (whose null-space
        coordinates change meaning from one call to the next) is not."""
        stage = stages.get((n, n_eq, n_in))
        if stage is None:
            stage = stages[(n, n_eq, n_in)] = _Stage(n, n_eq, n_in, self.eps, warm_start=stages is not self._stage2,
                                                     guess=self.guess_active_set)
        return stage

    def _keep_task(self, A: np.ndarray, b: np.ndarray, P: np.ndarray, C: np.ndarray, lo: np.ndarray,
                   hi: np.ndarray, coords: np.ndarray, zeta: np.ndarray) -> np.ndarray | None:
        """Both stages at once where the bounds allow the task: ``min 1/2 (zeta_dot - u_p)^T P (zeta_dot - u_p)``
        s.t. ``A zeta_dot = b`` and the bounds, from the last active set (``None`` when that finds no
        checked optimum: then the task may not be feasible, and the two stages decide).

        Where this problem is feasible, stage 1's optimum is ``A zeta_dot = b`` with no bound
        relaxed, and stage 2 over what is left is this problem: so its checked optimum is the
        lexicographic solution (to stage 1's rounding-level regularisation).
        """
        n, k = len(zeta), len(b)
        if k > n:
            return None
        if k < n:
            g = P[:, 2:] @ self.posture_task.arm_target(coords, zeta)  # P u_p, u_p = (0, 0, arm target)
            np.negative(g, out=g)
        else:  # the task fixes zeta_dot: the metric does not matter
            g = np.zeros(n)
        return self._stage(self._kept, n, len(lo), k).solve(P, g, C, lo, hi, A, b, guess_only=True)


def _inside(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Every entry of ``x`` within ``[lo, hi]`` (a NaN is not)."""
    return _count((x >= lo) & (x <= hi)) == len(x)


#: The options of :class:`LimitAwareController` that the closed-form law does not take.
QP_OPTIONS = frozenset(inspect.signature(LimitAwareController.__init__).parameters) - \
    frozenset(inspect.signature(DecouplingController.__init__).parameters) - {"options"}


def make_controller(kind: str, robot: MobileManipulator, trajectory: Trajectory | None = None,
                    **options: Any) -> DecouplingController:
    """``"closed-form"`` (:class:`~mm_pin.control.DecouplingController`) or ``"qp"``
    (:class:`LimitAwareController`) with ``options``; the QP's own options are refused for the closed form."""
    if kind == "closed-form":
        qp_only = sorted(set(options) & QP_OPTIONS)
        if qp_only:
            raise InputError(f"{qp_only} are options of the limit-aware controller: choose controller='qp'")
        return DecouplingController(robot, trajectory, **options)
    if kind == "qp":
        return LimitAwareController(robot, trajectory, **options)
    raise InputError(f"controller must be one of {list(CONTROLLERS)}, got {kind!r}")
