"""The output map of eq. (8), its decoupling matrix ``Phi`` and drift ``Phidot zeta``.

``y = [wx_r, wy_r, vx_e, vy_e]``: the reference point P_r in the world frame and the
arm's end point in the platform frame Sigma_v (origin P0). For a spatial arm (a joint not
about the platform's z axis) the end point's height above P0, ``vz_e``, is a fifth output
(``DESIGN.md`` section 2b). With ``orientation=True`` three more rows describe the end
frame's orientation relative to the platform: ``y[5:8] = log3(R_ref^T R_v^T R_e)`` (its
rotation vector from ``robot.orientation_reference``, the orientation at the home posture,
for reports) and ``Phi[5:8] zeta = omega_rel``, the end frame's angular velocity
relative to the platform in the platform frame (so these rows are velocity-level: their
``Phidot zeta`` is the derivative of ``omega_rel`` at ``zeta_dot = 0``, and the controller's
orientation error is ``log3(R_rel R_d^T)``). With ``v = S zeta``,

.. math::

    \\dot y = \\Phi(q)\\,\\zeta, \\qquad \\ddot y = \\Phi\\,\\dot\\zeta + \\dot\\Phi\\,\\zeta .

Everything comes from Pinocchio's frames: ``Phi[0:2] = J_{P_r} S`` (world-aligned
Jacobian of P_r), ``Phi[2:4] = R_{P0}^T J_e S_arm`` (the arm's columns of the end point's
world Jacobian, rotated into the platform frame; the platform's motion does not move
the end point relative to the platform), and the drift terms are the frames' classical
accelerations at zero ``zeta_dot`` (``Sdot = 0``): that of P_r under the full motion, and
that of the end point under the arm's motion alone, rotated into the platform frame.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pinocchio as pin

if TYPE_CHECKING:
    from .model import MobileManipulator

__all__ = ["Outputs", "outputs", "output_terms"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class Outputs(NamedTuple):
    """Outputs of eq. (8) and their derivatives' ingredients at one state.

    Attributes:
        y: ``[wx_r, wy_r, vx_e, vy_e(, vz_e)]`` [m].
        Phi: decoupling matrix (m x nzeta), ``ydot = Phi zeta`` [m/rad]; block diagonal
            (the platform rows see the wheels only, the arm rows the arm only).
        Phidot_zeta: drift ``Phidot zeta`` (m,) [m/s^2].
    """

    y: np.ndarray
    Phi: np.ndarray
    Phidot_zeta: np.ndarray


def outputs(robot: MobileManipulator, q: np.ndarray, zeta: np.ndarray, refreshed: bool = False) -> Outputs:
    """``y``, ``Phi`` and ``Phidot zeta`` at ``(q, zeta)`` (unchecked arguments).

    Args:
        robot: The robot.
        q: Pinocchio configuration.
        zeta: Reduced velocity.
        refreshed: ``True`` if ``robot.data`` is already refreshed at ``(q, S zeta)``
            by :meth:`MobileManipulator.refresh` (as :func:`mm_pin.dynamics.reduced_dynamics`
            leaves it), so that only the output terms remain to be computed.
    """
    if not refreshed:
        robot.refresh(q, robot.S @ zeta)
    model, data, S = robot.model, robot.data, robot.S
    J_ref = pin.getFrameJacobian(model, data, robot.frame_ref, _LWA)[:2] @ S
    J_e = pin.getFrameJacobian(model, data, robot.frame_end, _LWA)
    J_ang = J_e[3:] @ S if robot.orientation else None
    return output_terms(robot, q, zeta, J_ref, J_e[: robot.n_end] @ S, J_ang)


def output_terms(
    robot: MobileManipulator,
    q: np.ndarray,
    zeta: np.ndarray,
    J_ref: np.ndarray,
    J_end: np.ndarray,
    J_ang: np.ndarray | None = None,
) -> Outputs:
    """The outputs from refreshed data and the frames' reduced Jacobians.

    Args:
        robot: Robot whose data is refreshed at ``(q, S zeta)``.
        q: Pinocchio configuration.
        zeta: Reduced velocity.
        J_ref: ``J_{P_r}[0:2] S`` (2 x nzeta), world-aligned.
        J_end: ``J_e[0:k] S`` (k x nzeta), world-aligned, ``k = 2`` (planar arm) or 3.
        J_ang: ``J_e[3:6] S``, the end frame's world-aligned angular rows (orientation outputs only).
    """
    model, data = robot.model, robot.data
    c, s, p0x, p0y = robot.platform_pose(q)  # R(phi) = [[c, -s], [s, c]]: platform -> world

    # Reference point P_r in the world frame: position, Jacobian, drift acceleration.
    rx, ry, _ = pin.updateFramePlacement(model, data, robot.frame_ref).translation.tolist()
    ax, ay, _ = pin.getFrameClassicalAcceleration(model, data, robot.frame_ref, _LWA).linear.tolist()

    # End point in the platform frame: rotate world quantities by R^T. Only the arm's
    # columns move it relative to P0; its drift is that of the arm's motion alone.
    ex, ey, ez = pin.updateFramePlacement(model, data, robot.frame_end).translation.tolist()
    arm_acc = robot.arm_relative_acceleration(q, zeta)
    bx, by, bz = arm_acc.linear.tolist()
    dx, dy = ex - p0x, ey - p0y
    if robot.n_end == 2 and robot.nzeta == 4:  # the paper's robot: scalar arithmetic is faster
        (r00, r01, _, _), (r10, r11, _, _) = J_ref.tolist()
        (_, _, j02, j03), (_, _, j12, j13) = J_end.tolist()
        y = np.array((rx, ry, c * dx + s * dy, c * dy - s * dx))
        Phi = np.array(
            (
                (r00, r01, 0.0, 0.0),
                (r10, r11, 0.0, 0.0),
                (0.0, 0.0, c * j02 + s * j12, c * j03 + s * j13),
                (0.0, 0.0, c * j12 - s * j02, c * j13 - s * j03),
            )
        )
        drift = np.array((ax, ay, c * bx + s * by, c * by - s * bx))
        return Outputs(y, Phi, drift)
    k = robot.n_end
    Phi = np.zeros((robot.n_outputs, robot.nzeta))
    Phi[:2, :2] = J_ref[:, :2]
    Phi[2:4, 2:] = np.array(((c, s), (-s, c))) @ J_end[:2, 2:]
    if k == 3:
        Phi[4, 2:] = J_end[2, 2:]
        y = np.array((rx, ry, c * dx + s * dy, c * dy - s * dx, ez - robot.p0_height))
        drift = np.array((ax, ay, c * bx + s * by, c * by - s * bx, bz))
    else:
        y = np.array((rx, ry, c * dx + s * dy, c * dy - s * dx))
        drift = np.array((ax, ay, c * bx + s * by, c * by - s * bx))
    if not robot.orientation:
        return Outputs(y, Phi, drift)
    # Orientation rows: the end frame's angular velocity relative to the platform, in the
    # platform frame (R_v = Rz(phi)); its drift is the arm-only angular acceleration, rotated.
    assert J_ang is not None
    Rv_T = np.array(((c, s, 0.0), (-s, c, 0.0), (0.0, 0.0, 1.0)))
    Phi[5:8, 2:] = Rv_T @ J_ang[:, 2:]
    R_rel = Rv_T @ data.oMf[robot.frame_end].rotation
    y = np.concatenate((y, pin.log3(robot.orientation_reference.T @ R_rel)))
    drift = np.concatenate((drift, Rv_T @ arm_acc.angular))
    return Outputs(y, Phi, drift)
