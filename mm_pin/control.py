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
from typing import NamedTuple

import numpy as np

from .dynamics import ReducedDynamics, block_diagonal_disturbance, evaluate
from .errors import InputError, SingularityError
from .model import MobileManipulator, as_vector
from .outputs import Outputs
from .trajectory import Line, Trajectory

__all__ = ["ControlOutput", "DecouplingController", "condition_number_block_diagonal"]


class ControlOutput(NamedTuple):
    """What the controller computed at one instant.

    Attributes:
        tau: Torques ``[tau_r, tau_l, tau1, tau2]`` [N m].
        y: Outputs of eq. (8) [m].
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
    """Condition number (2-norm) of a 4 x 4 block-diagonal ``Phi`` from its 2 x 2 blocks."""
    return _condition_number(Phi[0, 0], Phi[0, 1], Phi[1, 0], Phi[1, 1], Phi[2, 2], Phi[2, 3], Phi[3, 2], Phi[3, 3])


def _condition_number(a: float, b: float, c: float, d: float, e: float, f: float, g: float, h: float) -> float:
    smax1, smin1 = _block_singular_values(a, b, c, d)
    smax2, smin2 = _block_singular_values(e, f, g, h)
    smin = min(smin1, smin2)
    return math.inf if smin == 0.0 else max(smax1, smax2) / smin


def _gains(name: str, value: float | np.ndarray) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (4,)).copy() if np.ndim(value) == 0 else np.asarray(
        value, dtype=float
    )
    if arr.shape != (4,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise InputError(f"{name} must be a positive number or four positive numbers, got {value!r}")
    return arr


class DecouplingController:
    """Input-output linearisation with disturbance decoupling (eqs. 11, 13) and PD tracking.

    Args:
        robot: The robot.
        trajectory: The end point's world task ``p_d(t)`` (default: eq. (15)).
        kp: Proportional gain(s) [1/s^2], a number or one per output.
        kv: Derivative gain(s) [1/s].
        compensate: Include the disturbance term ``gamma(x) w`` of eq. (13).
        paper_D: Use the paper's block-diagonal ``D`` in the law instead of the exact one
            (the plant always has the exact ``D``): decoupling is then not exact.
        cond_limit: Largest condition number of ``Phi`` accepted; beyond it
            :class:`SingularityError` is raised.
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
    ) -> None:
        self.robot = robot
        self.trajectory = trajectory if trajectory is not None else Line()
        if not callable(self.trajectory):
            raise InputError("trajectory must be callable: t -> (p, v, a)")
        self.kp = _gains("kp", kp)
        self.kv = _gains("kv", kv)
        self._kp, self._kv = tuple(self.kp.tolist()), tuple(self.kv.tolist())
        self.compensate = bool(compensate)
        self.paper_D = bool(paper_D)
        if not (cond_limit > 1.0):
            raise InputError(f"cond_limit must be > 1, got {cond_limit!r}")
        self.cond_limit = float(cond_limit)
        self._q_identity = bool(np.array_equal(robot.Q, np.eye(4)))

    def __call__(self, t: float, coords: np.ndarray, zeta: np.ndarray, w: np.ndarray | None = None) -> ControlOutput:
        """The control at time ``t`` [s], paper coordinates ``coords``, ``zeta``, measured ``w`` [N]."""
        coords = as_vector("coords", coords, 7)
        zeta = as_vector("zeta", zeta, 4)
        w = np.zeros(4) if w is None else as_vector("w", w, 4)
        q = self.robot.configuration_from_coordinates(coords)
        rd, out = evaluate(self.robot, q, zeta)
        return self.step(float(t), coords, zeta, w, rd, out)

    def step(
        self,
        t: float,
        coords: np.ndarray,
        zeta: np.ndarray,
        w: np.ndarray,
        rd: ReducedDynamics,
        out: Outputs,
        check: bool = True,
    ) -> ControlOutput:
        """The control from precomputed dynamics and outputs at the same state (unchecked).

        With ``check=False`` the singularity test is left to the caller (the simulator
        applies it to accepted steps only, not to a Runge-Kutta solver's trial stages); an
        exactly singular ``Phi`` then yields non-finite torques.
        """
        robot = self.robot
        (p00, p01, _, _), (p10, p11, _, _), (_, _, p22, p23), (_, _, p32, p33) = out.Phi.tolist()
        cond = _condition_number(p00, p01, p10, p11, p22, p23, p32, p33)
        if check and not cond <= self.cond_limit:
            raise SingularityError(t, np.concatenate((coords, zeta)), cond, self.cond_limit)
        kp0, kp1, kp2, kp3 = self._kp
        kv0, kv1, kv2, kv3 = self._kv
        y0, y1, y2, y3 = out.y.tolist()
        f0, f1, f2, f3 = out.Phidot_zeta.tolist()
        z0, z1, z2, z3 = zeta.tolist()
        x0, x1, phi = coords[:3].tolist()
        pd, vd, ad = self.trajectory(t)
        pdx, pdy = pd.tolist()
        vdx, vdy = vd.tolist()
        adx, ady = ad.tolist()

        # Platform rows: y[0:2] = P_r in the world, y_d[0:2] = p_d.
        e0, e1 = y0 - pdx, y1 - pdy
        ed0, ed1 = p00 * z0 + p01 * z1 - vdx, p10 * z0 + p11 * z1 - vdy
        v0 = adx - kv0 * ed0 - kp0 * e0
        v1 = ady - kv1 * ed1 - kp1 * e1
        a0, a1 = _solve2(p00, p01, p10, p11, v0 - f0, v1 - f1)

        # Platform motion: P0 moves at `rate` along the heading; commanded accelerations.
        c, s = math.cos(phi), math.sin(phi)
        rate = 0.5 * robot.r * (z0 + z1)
        phid = robot.c * (z0 - z1)
        rated = 0.5 * robot.r * (a0 + a1)
        phidd = robot.c * (a0 - a1)
        gx, gy = pdx - x0, pdy - x1
        gdx, gdy = vdx - rate * c, vdy - rate * s
        gddx = adx - (rated * c - rate * phid * s)
        gddy = ady - (rated * s + rate * phid * c)
        # R^T applied to g, gdot, gddot; J (a, b) = (-b, a)
        ux, uy = c * gx + s * gy, -s * gx + c * gy
        udx, udy = c * gdx + s * gdy, -s * gdx + c * gdy
        uddx, uddy = c * gddx + s * gddy, -s * gddx + c * gddy
        yd_dot_x, yd_dot_y = udx + phid * uy, udy - phid * ux
        yd_dd_x = uddx + 2.0 * phid * udy + phidd * uy - phid * phid * ux
        yd_dd_y = uddy - 2.0 * phid * udx - phidd * ux - phid * phid * uy

        # Arm rows: y[2:4] = end point in the platform frame.
        e2, e3 = y2 - ux, y3 - uy
        ed2, ed3 = p22 * z2 + p23 * z3 - yd_dot_x, p32 * z2 + p33 * z3 - yd_dot_y
        v2 = yd_dd_x - kv2 * ed2 - kp2 * e2
        v3 = yd_dd_y - kv3 * ed3 - kp3 * e3
        a2, a3 = _solve2(p22, p23, p32, p33, v2 - f2, v3 - f3)

        # eq. (11) with eq. (13): tau = Q^-1 (P Phi^-1 (v - Phidot zeta) - xi - D w)
        acc = np.array((a0, a1, a2, a3))
        force = rd.P @ acc - rd.xi
        if self.compensate:
            force -= (block_diagonal_disturbance(rd.D) if self.paper_D else rd.D) @ w
        tau = force if self._q_identity else np.linalg.solve(rd.Q, force)
        return ControlOutput(
            tau,
            out.y,
            np.array((pdx, pdy, ux, uy)),
            np.array((e0, e1, e2, e3)),
            np.array((ed0, ed1, ed2, ed3)),
            np.array((v0, v1, v2, v3)),
            acc,
            cond,
        )


def _solve2(a: float, b: float, c: float, d: float, r0: float, r1: float) -> tuple[float, float]:
    det = a * d - b * c
    if det == 0.0:
        return math.nan, math.nan
    return (d * r0 - b * r1) / det, (a * r1 - c * r0) / det
