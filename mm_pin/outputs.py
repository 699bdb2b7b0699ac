"""The output map of eq. (8), its decoupling matrix ``Phi`` and drift ``Phidot zeta``.

``y = [wx_r, wy_r, vx_e, vy_e]``: the reference point P_r in the world frame and the
arm's end point in the platform frame Sigma_v (origin P0). With ``v = S zeta``,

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

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

if TYPE_CHECKING:
    from .model import MobileManipulator

__all__ = ["Outputs", "outputs"]

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True, slots=True)
class Outputs:
    """Outputs of eq. (8) and their derivatives' ingredients at one state.

    Attributes:
        y: ``[wx_r, wy_r, vx_e, vy_e]`` [m].
        Phi: 4 x 4 decoupling matrix, ``ydot = Phi zeta`` [m/rad]; block diagonal.
        Phidot_zeta: drift ``Phidot zeta`` (4,) [m/s^2].
    """

    y: np.ndarray
    Phi: np.ndarray
    Phidot_zeta: np.ndarray


def outputs(robot: MobileManipulator, q: np.ndarray, zeta: np.ndarray, refreshed: bool = False) -> Outputs:
    """``y``, ``Phi`` and ``Phidot zeta`` at ``(q, zeta)`` (unchecked arguments).

    Args:
        robot: The robot.
        q: Pinocchio configuration.
        zeta: Reduced velocity [rad/s].
        refreshed: ``True`` if ``robot.data`` is already refreshed at ``(q, S zeta)``
            (as :func:`mm_pin.dynamics.reduced_dynamics` leaves it).
    """
    model, data = robot.model, robot.data
    if not refreshed:
        robot.refresh(q, robot.S @ zeta)
    oMp0 = data.oMf[robot.frame_p0]
    R = oMp0.rotation
    p_end = data.oMf[robot.frame_end].translation
    y = np.empty(4)
    y[:2] = data.oMf[robot.frame_ref].translation[:2]
    y[2:] = (R.T @ (p_end - oMp0.translation))[:2]

    Phi = np.zeros((4, 4))
    Phi[:2] = pin.getFrameJacobian(model, data, robot.frame_ref, _LWA)[:2] @ robot.S
    Je = pin.getFrameJacobian(model, data, robot.frame_end, _LWA)[:3]
    Phi[2:] = (R.T @ (Je @ robot._S_arm))[:2]

    drift = np.empty(4)
    drift[:2] = pin.getFrameClassicalAcceleration(model, data, robot.frame_ref, _LWA).linear[:2]
    arm = robot.data_arm
    pin.forwardKinematics(model, arm, q, robot._S_arm @ zeta, np.zeros(model.nv))
    a_end = pin.getFrameClassicalAcceleration(model, arm, robot.frame_end, _LWA).linear
    drift[2:] = (R.T @ a_end)[:2]
    return Outputs(y, Phi, drift)
