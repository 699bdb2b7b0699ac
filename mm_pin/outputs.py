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

The outputs are computed in a :class:`~mm_pin.workspace.Workspace`; the free functions here
evaluate them in the robot's default workspace, ``robot.workspace``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .terms import Outputs

if TYPE_CHECKING:
    from .model import MobileManipulator

__all__ = ["Outputs", "outputs", "output_terms"]


def outputs(robot: MobileManipulator, q: np.ndarray, zeta: np.ndarray, refreshed: bool = False) -> Outputs:
    """``y``, ``Phi`` and ``Phidot zeta`` at ``(q, zeta)`` (unchecked arguments).

    Args:
        robot: The robot.
        q: Pinocchio configuration.
        zeta: Reduced velocity.
        refreshed: ``True`` if ``robot.data`` is already refreshed at ``(q, S zeta)``
            (as :func:`mm_pin.dynamics.reduced_dynamics` leaves it), so that only the output
            terms remain to be computed.
    """
    return robot.workspace.outputs(q, zeta, refreshed)


def output_terms(
    robot: MobileManipulator,
    q: np.ndarray,
    zeta: np.ndarray,
    J_ref: np.ndarray,
    J_end: np.ndarray,
    J_ang: np.ndarray | None = None,
) -> Outputs:
    """The outputs from ``robot.data`` refreshed at ``(q, S zeta)`` and the frames' reduced Jacobians
    (:meth:`Workspace.outputs_from <mm_pin.workspace.Workspace.outputs_from>`).

    Args:
        robot: Robot whose data is refreshed at ``(q, S zeta)``.
        q: Pinocchio configuration.
        zeta: Reduced velocity.
        J_ref: ``J_{P_r}[0:2] S`` (2 x nzeta), world-aligned.
        J_end: ``J_e[0:k] S`` (k x nzeta), world-aligned, ``k = 2`` (planar arm) or 3.
        J_ang: ``J_e[3:6] S``, the end frame's world-aligned angular rows (orientation outputs only).
    """
    return robot.workspace.outputs_from(q, zeta, J_ref, J_end, J_ang)
