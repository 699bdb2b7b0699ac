"""The disturbance-decoupling controller: eq. (11), eq. (13) and a PD outer loop (section III.B).

With the reduced model ``P zeta_dot = xi + Q tau + D w`` and the outputs
``ydot = Phi zeta``, the law

.. math::

    \\tau = Q^{-1}(P u - \\xi) \\quad (11), \\qquad
    u = \\Phi^{-1}\\big(v - \\dot\\Phi\\zeta - \\Phi P^{-1} D w\\big) \\quad (13)

gives ``ydd = v`` whatever the measured disturbance ``w``: ``gamma(x) w = -P^-1 D w``
cancels it. Substituting (13) into (11) gives the form computed here, which needs no
inverse of ``P``: ``tau = Q^-1 (P Phi^-1 (v - Phidot zeta) - xi - D w)``. The outer loop
is ``v = ydd_d - Kv edot - Kp e`` with ``e = y - y_d``.

Desired outputs (the project's conventions): for a world task point ``p_d(t)``,
``y_d[0:2] = p_d`` and ``y_d[2:4] = R(phi)^T (p_d - p0)``; with ``g = p_d - p0`` and
``J = [[0, -1], [1, 0]]``

.. math::

    \\dot y_d[2{:}4] = R^T\\dot g - \\dot\\phi J R^T g, \\qquad
    \\ddot y_d[2{:}4] = R^T\\ddot g - 2\\dot\\phi J R^T\\dot g - \\ddot\\phi J R^T g - \\dot\\phi^2 R^T g,

where ``p0dot, phidot`` come from the state and ``p0dd, phidd`` from the platform's
commanded acceleration ``eta_dot = Phi_v^-1 (v[0:2] - (Phidot zeta)[0:2])``, fixed by the
platform rows of the law before the arm rows are computed (``Phi`` is block diagonal).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import pinocchio as pin

from .errors import InputError, SingularityError
from .model import MobileManipulator
from .terms import Outputs, ReducedDynamics, block_diagonal_disturbance, solve_spd
from .trajectory import Circle, FunctionTrajectory, Line, Trajectory
from .vectors import as_vector, flag, positive_gains, positive_number, rotation_matrix

if TYPE_CHECKING:
    from .observer import MomentumObserver

__all__ = ["ControlOutput", "DecouplingController", "arm_targets_xy", "condition_number_block_diagonal"]


class ControlOutput(NamedTuple):
    """What the controller computed at one instant.

    Attributes:
        tau: Torques ``[tau_r, tau_l, tau_1 ... tau_n]`` [N m] (N for a prismatic joint).
        y: Outputs of eq. (8) (and section 2b) [m].
        yd: Desired outputs [m].
        e: Tracking errors ``y - y_d`` [m].
        edot: Their rates [m/s].
        v: Outer-loop input, the commanded ``ydd`` [m/s^2].
        zeta_dot: The commanded ``Phi^-1 (v - Phidot zeta)`` [rad/s^2] (``u`` without the
            disturbance term).
        cond: Condition number of ``Phi``.
    """

    tau: np.ndarray
    y: np.ndarray
    yd: np.ndarray
    e: np.ndarray
    edot: np.ndarray
    v: np.ndarray
    zeta_dot: np.ndarray
    cond: float


def _block_singular_values(a: float, b: float, c: float, d: float) -> tuple[float, float]:
    f = a * a + b * b + c * c + d * d
    det = a * d - b * c
    root = math.sqrt(max(f * f - 4.0 * det * det, 0.0))
    return math.sqrt(0.5 * (f + root)), math.sqrt(max(0.5 * (f - root), 0.0))


def condition_number_block_diagonal(Phi: np.ndarray) -> float:
    """Condition number (2-norm) of a block-diagonal ``Phi`` from its blocks.

    The platform block is ``Phi[0:2, 0:2]``, the arm block ``Phi[2:, 2:]``; for a wide arm
    block (a redundant arm) the ratio uses its ``k`` nonzero singular values, so it measures
    how far the task rows are from losing rank.
    """
    if Phi.shape == (4, 4):
        return _condition_number(Phi[0, 0], Phi[0, 1], Phi[1, 0], Phi[1, 1],
                                 Phi[2, 2], Phi[2, 3], Phi[3, 2], Phi[3, 3])
    return _condition_number_general(Phi[0, 0], Phi[0, 1], Phi[1, 0], Phi[1, 1], Phi[2:, 2:])


def _condition_number(a: float, b: float, c: float, d: float, e: float, f: float, g: float, h: float) -> float:
    smax1, smin1 = _block_singular_values(a, b, c, d)
    smax2, smin2 = _block_singular_values(e, f, g, h)
    smin = min(smin1, smin2)
    return math.inf if smin == 0.0 else max(smax1, smax2) / smin


class DecouplingController:
    """Input-output linearisation with disturbance decoupling (eqs. 11, 13) and PD tracking.

    For a redundant arm (more arm joints than end-point output rows) the law is
    ``u = Phi# (v - Phidot zeta) + (I - Phi# Phi) u_posture`` with the dynamically consistent
    inverse ``Phi# = P^-1 Phi^T (Phi P^-1 Phi^T)^-1`` and the posture law
    ``u_posture = [0, 0, Kp_post (q_post - q_arm) - Kv_post dq_arm]``; then
    ``tau = Q^-1 (P u - xi - D w)`` gives ``zeta_dot = u`` exactly: the whole state, not only
    ``y``, is decoupled from a measured ``w``.

    Args:
        robot: The robot.
        trajectory: The end point's world task ``p_d(t)`` (default: eq. (15)); 2-D for a
            planar arm, 3-D for a spatial one.
        kp: Proportional gain(s) [1/s^2], a number or one per output.
        kv: Derivative gain(s) [1/s].
        compensate: Include the disturbance term ``gamma(x) w`` of eq. (13).
        paper_D: Use the paper's block-diagonal ``D`` in the law instead of the exact one
            (the plant always has the exact ``D``): decoupling is then not exact.
        cond_limit: Largest condition number of ``Phi`` accepted; beyond it
            :class:`SingularityError` is raised.
        posture: Arm joint coordinates the null-space posture law pulls towards (redundant
            arms); default: the arm part of the initial state of each simulation
            (:meth:`reset`), else of ``robot.home``.
        posture_kp: Posture proportional gain(s) [1/s^2], a number or one per arm joint.
        posture_kv: Posture derivative gain(s) [1/s].
        orientation_target: For a robot with orientation outputs: the end frame's desired
            orientation relative to the platform (a 3 x 3 rotation matrix); default: the
            initial one (:meth:`reset`), else the one at ``robot.home``. Its rows follow
            ``d(omega_rel)/dt = -Kv omega_rel - Kp log3(R_rel R_d^T)``.
        disturbance_estimate: A :class:`~mm_pin.observer.MomentumObserver`: the law then uses
            its residual ``r`` in place of the measured ``D w`` (no force is measured);
            :func:`mm_pin.simulate.simulate` integrates the observer with the plant.
    """

    def __init__(
        self,
        robot: MobileManipulator,
        trajectory: Trajectory | None = None,
        *,
        kp: float | np.ndarray = 25.0,
        kv: float | np.ndarray = 10.0,
        compensate: bool = True,
        paper_D: bool = False,
        cond_limit: float = 1e4,
        posture: np.ndarray | None = None,
        posture_kp: float | np.ndarray = 4.0,
        posture_kv: float | np.ndarray = 4.0,
        orientation_target: np.ndarray | None = None,
        disturbance_estimate: MomentumObserver | None = None,
    ) -> None:
        self.robot = robot
        self.workspace = robot.create_workspace()  # where __call__ evaluates the terms (step is given them)
        if trajectory is None:
            trajectory = Line()
        elif not callable(trajectory):
            raise InputError(f"trajectory must be a Trajectory or a function t -> (p, v, a), got {trajectory!r}")
        elif not isinstance(trajectory, (Line, Circle, FunctionTrajectory)):
            trajectory = FunctionTrajectory(trajectory)  # checks and converts what a plain function returns
        self.trajectory = trajectory
        m = robot.n_outputs
        self.kp = positive_gains("kp", kp, m)
        self.kv = positive_gains("kv", kv, m)
        self._kp, self._kv = tuple(self.kp.tolist()), tuple(self.kv.tolist())
        self.compensate = flag("compensate", compensate)
        self.paper_D = flag("paper_D", paper_D)
        self.cond_limit = positive_number("cond_limit", cond_limit, above=1.0, allow_inf=True)
        self.redundant = robot.n_arm > robot.n_outputs - 2
        self.posture_kp = positive_gains("posture_kp", posture_kp, robot.n_arm)
        self.posture_kv = positive_gains("posture_kv", posture_kv, robot.n_arm)
        self._posture_given = posture is not None
        self.posture = (as_vector("posture", posture, robot.n_arm) if posture is not None
                        else np.array(robot.home[5:], dtype=float))
        if disturbance_estimate is not None:
            from .observer import DiscreteMomentumObserver, MomentumObserver

            if isinstance(disturbance_estimate, DiscreteMomentumObserver):
                raise InputError("the closed loop integrates the continuous observer (MomentumObserver); "
                                 "a DiscreteMomentumObserver is for a sampled controller's own loop")
            if not isinstance(disturbance_estimate, MomentumObserver):
                raise InputError(f"disturbance_estimate must be a MomentumObserver, got {disturbance_estimate!r}")
            if disturbance_estimate.robot is not robot:
                raise InputError("the observer is for another robot; build it with the controller's robot")
        self.disturbance_estimate = disturbance_estimate
        self._orientation_given = orientation_target is not None
        self.orientation_target = np.eye(3)
        if robot.orientation:
            if orientation_target is None:
                self.orientation_target = self._relative_orientation(robot.home)
            else:
                self.orientation_target = rotation_matrix("orientation_target", orientation_target)
        elif orientation_target is not None:
            raise InputError("orientation_target needs a robot with orientation outputs (orientation=True)")
        p, v, a = self.trajectory(0.0)
        dims = {np.shape(p), np.shape(v), np.shape(a)}
        if dims != {(robot.n_end,)}:
            raise InputError(
                f"the trajectory must return a position, velocity and acceleration of {robot.n_end} numbers each "
                f"({'planar arm: x, y' if robot.n_end == 2 else 'spatial arm: x, y, z'}), got shapes {sorted(dims)}"
            )
        self._paper_shape = robot.nzeta == 4 and robot.n_outputs == 4

    def reset(self, coords: np.ndarray) -> None:
        """Start of a run at ``coords``: the default posture (and orientation target) become theirs."""
        if not self._posture_given:
            self.posture = np.array(coords[5:], dtype=float)
        if self.robot.orientation and not self._orientation_given:
            self.orientation_target = self._relative_orientation(coords)

    def _relative_orientation(self, coords: np.ndarray) -> np.ndarray:
        """The end frame's orientation relative to the platform at ``coords``."""
        robot = self.robot
        _, out = self.workspace.terms(as_vector("coords", coords, robot.n_coordinates), np.zeros(robot.nzeta))
        return robot.orientation_reference @ pin.exp3(out.y[5:8])

    def describe(self) -> dict[str, object]:
        """The controller's settings (for result metadata)."""
        out: dict[str, object] = {"kp": self.kp.tolist(), "kv": self.kv.tolist(), "compensate": self.compensate,
                                  "paper_D": self.paper_D, "cond_limit": self.cond_limit}
        if self.disturbance_estimate is not None:
            out["observer"] = self.disturbance_estimate.describe()
        if self.redundant:
            out.update(posture=self.posture.tolist(), posture_kp=self.posture_kp.tolist(),
                       posture_kv=self.posture_kv.tolist())
        return out

    def __call__(self, t: float, coords: np.ndarray, zeta: np.ndarray, w: np.ndarray | None = None,
                 estimate: np.ndarray | None = None) -> ControlOutput:
        """The control at time ``t`` [s], coordinates ``coords``, ``zeta``, measured ``w`` [N]
        (or, with an observer, its residual ``estimate`` of ``D w`` [N m])."""
        robot = self.robot
        coords = as_vector("coords", coords, robot.n_coordinates)
        zeta = as_vector("zeta", zeta, robot.nzeta)
        w = np.zeros(robot.n_disturbance) if w is None else as_vector("w", w, robot.n_disturbance)
        rd, out = self.workspace.terms(coords, zeta)
        if estimate is not None:
            estimate = as_vector("estimate", estimate, robot.nzeta)
        return self.step(float(t), coords, zeta, w, rd, out, estimate=estimate)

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
        """The control from precomputed dynamics and outputs at the same state (unchecked).

        With ``check=False`` the singularity test is left to the caller (the simulator
        applies it to accepted steps only, not to a Runge-Kutta solver's trial stages); an
        exactly singular ``Phi`` then yields non-finite torques. ``estimate`` is the observer's
        residual ``r``, used in place of ``D w`` when the controller has an observer.
        """
        if self.disturbance_estimate is not None and self.compensate and estimate is None:
            raise InputError("this controller compensates the observer's estimate: pass estimate=r (N m)")
        if not self._paper_shape:
            return self._step_general(t, coords, zeta, w, rd, out, check, estimate)
        robot = self.robot
        rows, drift = out.Phi.tolist(), out.Phidot_zeta.tolist()
        (p00, p01, _, _), (p10, p11, _, _), (_, _, p22, p23), (_, _, p32, p33) = rows
        cond = _condition_number(p00, p01, p10, p11, p22, p23, p32, p33)
        if check and not cond <= self.cond_limit:
            raise SingularityError(t, np.concatenate((coords, zeta)), cond, self.cond_limit)
        a0, a1, yd, e, ed, v = outer_loop(FLOAT_OPS, rows, out.y.tolist(), drift, zeta.tolist(), coords[:3].tolist(),
                                          self.trajectory.lists(t), self._kp, self._kv, robot.r, robot.c,
                                          robot.p0_height)
        a2, a3 = _solve2(p22, p23, p32, p33, v[2] - drift[2], v[3] - drift[3])

        # eq. (11) with eq. (13): tau = Q^-1 (P Phi^-1 (v - Phidot zeta) - xi - D w)
        acc = np.array((a0, a1, a2, a3))
        tau = self._torque(acc, w, rd, estimate)
        return ControlOutput(tau, out.y, np.array(yd), np.array(e), np.array(ed), np.array(v), acc, cond)

    def _torque(self, acc: np.ndarray, w: np.ndarray, rd: ReducedDynamics,
                estimate: np.ndarray | None = None) -> np.ndarray:
        """eq. (11) with eq. (13): ``tau = Q^-1 (P u - xi - D w)``, or ``- r`` with an observer."""
        force = rd.P @ acc - rd.xi
        if self.compensate:
            if self.disturbance_estimate is not None:
                force -= estimate
            else:
                force -= (block_diagonal_disturbance(rd.D) if self.paper_D else rd.D) @ w
        return force if self.robot.Q_is_identity else np.linalg.solve(rd.Q, force)

    def _step_general(
        self,
        t: float,
        coords: np.ndarray,
        zeta: np.ndarray,
        w: np.ndarray,
        rd: ReducedDynamics,
        out: Outputs,
        check: bool,
        estimate: np.ndarray | None = None,
    ) -> ControlOutput:
        """The law for any arm: ``k`` end-point rows, ``n >= k`` arm joints (section 2b)."""
        robot = self.robot
        Phi, y, f = out.Phi, out.y, out.Phidot_zeta
        arm_block = Phi[2:, 2:]
        cond = _condition_number_general(Phi[0, 0], Phi[0, 1], Phi[1, 0], Phi[1, 1], arm_block)
        if check and not cond <= self.cond_limit:
            raise SingularityError(t, np.concatenate((coords, zeta)), cond, self.cond_limit)
        a0, a1, yd, e_l, ed_l, v_l = outer_loop(FLOAT_OPS, Phi.tolist(), y.tolist(), f.tolist(), zeta.tolist(),
                                                coords[:3].tolist(), self.trajectory.lists(t), self._kp, self._kv,
                                                robot.r, robot.c, robot.p0_height)
        kp, kv = self._kp, self._kv
        if robot.orientation:  # velocity-level rows: omega_rel, error log3(R_rel R_d^T)
            R_d = self.orientation_target
            e_o = pin.log3(robot.orientation_reference @ pin.exp3(y[5:8]) @ R_d.T).tolist()
            omega = (Phi[5:8, 2:] @ zeta[2:]).tolist()
            yd += pin.log3(robot.orientation_reference.T @ R_d).tolist()
            for i in range(3):
                e_l.append(e_o[i])
                ed_l.append(omega[i])
                v_l.append(-kv[5 + i] * omega[i] - kp[5 + i] * e_o[i])
        v = np.array(v_l)
        target = v - f  # the commanded ydd minus the drift: Phi u = v - Phidot zeta

        if not self.redundant:
            acc = np.empty(robot.nzeta)
            acc[0], acc[1] = a0, a1
            acc[2:] = np.linalg.solve(arm_block, target[2:])
        else:
            u_post = np.zeros(robot.nzeta)
            u_post[2:] = self.posture_kp * (self.posture - coords[5:]) - self.posture_kv * zeta[2:]
            Pinv_PhiT = solve_spd(rd.P, Phi.T)
            acc = u_post + Pinv_PhiT @ solve_spd(Phi @ Pinv_PhiT, target - Phi @ u_post)
        ydv, e, ed = np.array(yd), np.array(e_l), np.array(ed_l)
        return ControlOutput(self._torque(acc, w, rd, estimate), y, ydv, e, ed, v, acc, cond)


def _condition_number_general(a: float, b: float, c: float, d: float, arm: np.ndarray) -> float:
    """Condition number of ``blockdiag([[a, b], [c, d]], arm)`` for a wide ``arm`` block (k x n).

    The arm block's nonzero singular values are the square roots of the eigenvalues of the
    ``k x k`` Gram matrix ``arm arm^T``, found in closed form for ``k <= 3`` (no SVD call in
    the control loop), with ``eigvalsh`` beyond.
    """
    smax, smin = _block_singular_values(a, b, c, d)
    gram = arm @ arm.T
    if gram.shape == (2, 2):
        (g00, g01), (_, g11) = gram.tolist()
        mean, half = 0.5 * (g00 + g11), math.hypot(0.5 * (g00 - g11), g01)
        lo, hi = mean - half, mean + half
    elif gram.shape == (3, 3):
        lo, hi = _symmetric3_extreme_eigenvalues(gram)
    else:  # orientation rows as well: no closed form
        eig = np.linalg.eigvalsh(gram)
        lo, hi = float(eig[0]), float(eig[-1])
    top = max(smax, math.sqrt(max(hi, 0.0)))
    bottom = min(smin, math.sqrt(max(lo, 0.0)))
    return math.inf if bottom == 0.0 else top / bottom


def _symmetric3_extreme_eigenvalues(A: np.ndarray) -> tuple[float, float]:
    """Smallest and largest eigenvalue of a symmetric 3 x 3 matrix (trigonometric closed form)."""
    (a00, a01, a02), (_, a11, a12), (_, _, a22) = A.tolist()
    p1 = a01 * a01 + a02 * a02 + a12 * a12
    tr = (a00 + a11 + a22) / 3.0
    if p1 == 0.0:
        vals = (a00, a11, a22)
        return min(vals), max(vals)
    b00, b11, b22 = a00 - tr, a11 - tr, a22 - tr
    p = math.sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * p1) / 6.0)
    det = (b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02) + a02 * (a01 * a12 - b11 * a02))
    r = max(-1.0, min(1.0, det / (2.0 * p ** 3)))
    angle = math.acos(r) / 3.0
    hi = tr + 2.0 * p * math.cos(angle)
    lo = tr + 2.0 * p * math.cos(angle + 2.0 * math.pi / 3.0)
    return lo, hi


def arm_targets_xy(
    r: float, c_: float, phi: float, x0: float, x1: float, z0: float, z1: float, a0: float, a1: float,
    pdx: float, pdy: float, vdx: float, vdy: float, adx: float, ady: float,
) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
    """``y_d[2:4] = R^T (p_d - p0)`` and its first two time derivatives (``DESIGN.md`` section 2).

    P0 moves at ``rate`` along the heading; ``a0, a1`` are the wheels' commanded accelerations.
    """
    return _arm_targets(math.cos(phi), math.sin(phi), r, c_, x0, x1, z0, z1, a0, a1, pdx, pdy, vdx, vdy, adx, ady)


def _arm_targets(c: Any, s: Any, r: float, c_: float, x0: Any, x1: Any, z0: Any, z1: Any, a0: Any, a1: Any,
                 pdx: Any, pdy: Any, vdx: Any, vdy: Any, adx: Any, ady: Any
                 ) -> tuple[tuple[Any, Any], tuple[Any, Any], tuple[Any, Any]]:
    """:func:`arm_targets_xy` from ``cos phi, sin phi``, on Python floats or CasADi symbols alike."""
    rate = 0.5 * r * (z0 + z1)
    phid = c_ * (z0 - z1)
    rated = 0.5 * r * (a0 + a1)
    phidd = c_ * (a0 - a1)
    gx, gy = pdx - x0, pdy - x1
    gdx, gdy = vdx - rate * c, vdy - rate * s
    gddx = adx - (rated * c - rate * phid * s)
    gddy = ady - (rated * s + rate * phid * c)
    # R^T applied to g, gdot, gddot; J (a, b) = (-b, a)
    ux, uy = c * gx + s * gy, -s * gx + c * gy
    udx, udy = c * gdx + s * gdy, -s * gdx + c * gdy
    uddx, uddy = c * gddx + s * gddy, -s * gddx + c * gddy
    yd_dot = (udx + phid * uy, udy - phid * ux)
    yd_dd = (uddx + 2.0 * phid * udy + phidd * uy - phid * phid * ux,
             uddy - 2.0 * phid * udx - phidd * ux - phid * phid * uy)
    return (ux, uy), yd_dot, yd_dd


class Ops(NamedTuple):
    """The scalar operations :func:`outer_loop` needs: Python's on floats, CasADi's on symbols."""

    cos: Callable[[Any], Any]
    sin: Callable[[Any], Any]
    solve2: Callable[..., tuple[Any, Any]]


def outer_loop(ops: Ops, Phi: Sequence[Sequence[Any]], y: Sequence[Any], f: Sequence[Any], zeta: Sequence[Any],
               pose: Sequence[Any], reference: Sequence[Sequence[Any]], kp: Sequence[Any], kv: Sequence[Any],
               r: float, c: float, p0_height: float) -> tuple[Any, Any, list[Any], list[Any], list[Any], list[Any]]:
    """The PD outer loop of the position rows and the platform's commanded accelerations.

    One implementation for both backends: the Pinocchio path calls it on Python floats
    (:data:`FLOAT_OPS`), :mod:`mm_pin.kernel` on CasADi symbols, from which it generates C.

    .. math::

        v = \\ddot y_d - K_v \\dot e - K_p e, \\qquad
        \\dot\\eta = \\Phi_v^{-1}(v_{0:2} - (\\dot\\Phi\\zeta)_{0:2})

    with ``y_d`` from the world task point (``DESIGN.md`` sections 2 and 2b: the arm rows'
    targets need the platform's commanded acceleration, so the platform rows come first).

    Args:
        ops: The scalar operations.
        Phi: ``Phi`` as rows (at least ``2 + k`` of them).
        y, f: The outputs and the drift ``Phidot zeta`` (at least ``2 + k`` entries).
        zeta: The reduced velocity.
        pose: ``(x0, y0, phi)``.
        reference: ``(p_d, pdot_d, pddot_d)``, ``k`` entries each (2: planar arm, 3: spatial).
        kp, kv: Gains per output row.
        r, c: Wheel radius [m] and ``r / (2 b)``.
        p0_height: Height of P0 in the platform frame [m] (spatial arms' height row).

    Returns:
        ``(a0, a1, yd, e, edot, v)``: the wheels' commanded accelerations and, for the
        ``2 + k`` position rows, the desired outputs, the errors, their rates and ``v``.
    """
    pd, vd, ad = reference
    x0, x1, phi = pose
    k = len(pd)
    z0, z1 = zeta[0], zeta[1]
    p00, p01, p10, p11 = Phi[0][0], Phi[0][1], Phi[1][0], Phi[1][1]
    # Platform rows: y[0:2] = P_r in the world, y_d[0:2] = p_d.
    e0, e1 = y[0] - pd[0], y[1] - pd[1]
    ed0, ed1 = p00 * z0 + p01 * z1 - vd[0], p10 * z0 + p11 * z1 - vd[1]
    v0 = ad[0] - kv[0] * ed0 - kp[0] * e0
    v1 = ad[1] - kv[1] * ed1 - kp[1] * e1
    a0, a1 = ops.solve2(p00, p01, p10, p11, v0 - f[0], v1 - f[1])
    (ux, uy), (dx, dy), (ddx, ddy) = _arm_targets(ops.cos(phi), ops.sin(phi), r, c, x0, x1, z0, z1, a0, a1,
                                                  pd[0], pd[1], vd[0], vd[1], ad[0], ad[1])
    # Arm rows: the end point in the platform frame (and its height above P0: the platform stays level).
    yd = [pd[0], pd[1], ux, uy]
    yd_dot = [dx, dy]
    yd_dd = [ddx, ddy]
    if k == 3:
        yd.append(pd[2] - p0_height)
        yd_dot.append(vd[2])
        yd_dd.append(ad[2])
    e, ed, v = [e0, e1], [ed0, ed1], [v0, v1]
    n = len(zeta)
    for i in range(k):
        row = Phi[2 + i]
        rate = row[2] * zeta[2]
        for j in range(3, n):
            rate = rate + row[j] * zeta[j]
        ei = y[2 + i] - yd[2 + i]
        edi = rate - yd_dot[i]
        e.append(ei)
        ed.append(edi)
        v.append(yd_dd[i] - kv[2 + i] * edi - kp[2 + i] * ei)
    return a0, a1, yd, e, ed, v


def _solve2(a: float, b: float, c: float, d: float, r0: float, r1: float) -> tuple[float, float]:
    det = a * d - b * c
    if det == 0.0:
        return math.nan, math.nan
    return (d * r0 - b * r1) / det, (a * r1 - c * r0) / det


#: :func:`outer_loop` on Python floats.
FLOAT_OPS = Ops(math.cos, math.sin, _solve2)


def _solve2_symbolic(a: Any, b: Any, c: Any, d: Any, r0: Any, r1: Any) -> tuple[Any, Any]:
    det = a * d - b * c  # a zero determinant gives non-finite values, as in C
    return (d * r0 - b * r1) / det, (a * r1 - c * r0) / det


def symbolic_ops(ca: Any) -> Ops:
    """:func:`outer_loop`'s operations on CasADi symbols (``ca`` is the ``casadi`` module)."""
    return Ops(ca.cos, ca.sin, _solve2_symbolic)
