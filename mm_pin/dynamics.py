"""The reduced (constrained) dynamics ``P zeta_dot = xi + Q tau + D w`` (section II.B).

From Pinocchio's unconstrained model ``M(q) vdot + h(q, v) = B tau + J_P0^T F_v + J_e^T F_r``
and the constant constraint basis ``v = S zeta`` (so ``vdot = S zeta_dot``), projecting
on ``S^T`` removes the constraint forces ``A^T lambda`` (since ``A S = 0``):

.. math::

    \\underbrace{S^T M S}_{P}\\,\\dot\\zeta
    = \\underbrace{-S^T h(q, S\\zeta)}_{\\xi}
    + \\underbrace{S^T B}_{Q}\\,\\tau
    + \\underbrace{S^T [J_{P0}^T \\; J_e^T]}_{D}\\, w

with ``J_P0`` the world-aligned (x, y) linear Jacobian of P0, ``J_e`` that of the end point
((x, y) for a planar arm, (x, y, z) for a spatial one), and ``w = [F_v; F_r]`` both in the
world frame. ``h`` includes gravity (Pinocchio's ``nonLinearEffects``); for the paper's
planar robot gravity does no work along ``S`` and drops out. The paper's ``-S^T M_v Sdot eta``
terms vanish here because ``S`` is constant in Pinocchio's body-frame coordinates.
The end-point force enters the platform rows as well (exact physics); the paper's
block-diagonal ``D`` drops that coupling (:func:`block_diagonal_disturbance`).

The terms are computed in a :class:`~mm_pin.workspace.Workspace` (the containers are in
:mod:`mm_pin.terms`); the free functions here evaluate them in the robot's default workspace,
``robot.workspace``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .terms import Outputs, ReducedDynamics, block_diagonal_disturbance, solve_spd

if TYPE_CHECKING:
    from .model import MobileManipulator

__all__ = [
    "ReducedDynamics",
    "reduced_dynamics",
    "project_dynamics",
    "solve_spd",
    "evaluate",
    "forward_dynamics",
    "block_diagonal_disturbance",
]


def reduced_dynamics(robot: MobileManipulator, q: np.ndarray, zeta: np.ndarray) -> ReducedDynamics:
    """``P, xi, Q, D`` at ``(q, zeta)`` from CRBA, nonlinear effects and frame Jacobians.

    Refreshes ``robot.data`` (its default workspace's) at ``(q, S zeta)``. Arguments are not
    validated here; the :class:`~mm_pin.model.MobileManipulator` methods validate them.
    """
    return robot.workspace.dynamics(q, zeta)


def project_dynamics(robot: MobileManipulator, G: np.ndarray) -> ReducedDynamics:
    """The reduced terms from ``robot.data`` as :meth:`Workspace.project
    <mm_pin.workspace.Workspace.project>` left it, with its product ``G = S^T [h, J_P0^T, J_e^T, ...]``:
    ``xi = -G[:, 0]``, ``D = G[:, 1 : 1 + n_disturbance]``."""
    return robot.workspace.project_dynamics(G)


def forward_dynamics(
    robot: MobileManipulator, q: np.ndarray, zeta: np.ndarray, tau: np.ndarray, w: np.ndarray
) -> np.ndarray:
    """``zeta_dot = P^-1 (xi + Q tau + D w)`` at ``(q, zeta)`` (unchecked arguments)."""
    return robot.workspace.dynamics(q, zeta).accelerations(tau, w)


def evaluate(robot: MobileManipulator, q: np.ndarray, zeta: np.ndarray) -> tuple[ReducedDynamics, Outputs]:
    """Reduced dynamics and outputs at ``(q, zeta)`` from one refresh of Pinocchio's data.

    Equal to ``(reduced_dynamics(robot, q, zeta), outputs(robot, q, zeta))``, in the robot's default
    workspace (:meth:`Workspace.evaluate <mm_pin.workspace.Workspace.evaluate>`). Unchecked arguments.
    """
    return robot.workspace.evaluate(q, zeta)
