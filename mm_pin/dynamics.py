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
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from scipy.linalg.lapack import dposv as _dposv

from .errors import MmPinError
from .outputs import Outputs, output_terms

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

class ReducedDynamics(NamedTuple):
    """The reduced model's terms at one state.

    Attributes:
        P: Reduced mass matrix ``S^T M S`` (nzeta x nzeta), symmetric positive definite
            [kg m^2] (mixed units for prismatic joints).
        xi: ``-S^T h(q, S zeta)`` (nzeta,): Coriolis, centrifugal and gravity terms [N m].
        Q: Input matrix ``S^T B`` (nzeta x nzeta); the identity when every joint's axis
            has the sign of its coordinate.
        D: Disturbance matrix (nzeta x k) mapping ``w = [Fv_x, Fv_y, Fr_x, Fr_y(, Fr_z)]``
            [N] to generalised forces [N m].
    """

    P: np.ndarray
    xi: np.ndarray
    Q: np.ndarray
    D: np.ndarray

    def accelerations(self, tau: np.ndarray, w: np.ndarray) -> np.ndarray:
        """``zeta_dot = P^-1 (xi + Q tau + D w)`` [rad/s^2] (Cholesky solve, ``P`` SPD)."""
        return solve_spd(self.P, self.xi + self.Q @ tau + self.D @ w)


def solve_spd(P: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``P^-1 rhs`` for a symmetric positive definite ``P`` (LAPACK ``dposv``).

    Raises:
        MmPinError: ``P`` is not positive definite (a non-physical model).
    """
    _, x, info = _dposv(P, rhs)
    if info != 0:
        raise MmPinError(f"the reduced mass matrix P is not positive definite (LAPACK dposv info={info})")
    return x


def reduced_dynamics(robot: MobileManipulator, q: np.ndarray, zeta: np.ndarray) -> ReducedDynamics:
    """``P, xi, Q, D`` at ``(q, zeta)`` from CRBA, nonlinear effects and frame Jacobians.

    Refreshes ``robot.data`` at ``(q, S zeta)``. Arguments are not validated here; the
    :class:`~mm_pin.model.MobileManipulator` methods validate them.
    """
    return project_dynamics(robot, robot.refresh_projected(q, zeta, with_reference=False))


def project_dynamics(robot: MobileManipulator, G: np.ndarray) -> ReducedDynamics:
    """The reduced terms from ``robot.data`` as :meth:`MobileManipulator.refresh` left it.

    Args:
        robot: The refreshed robot.
        G: ``S^T [h, J_P0^T, J_e^T, ...]`` (nzeta x (3 + k) or wider) from
            :meth:`MobileManipulator.refresh_projected`: the nonlinear effects and the
            world-aligned rows of the frame Jacobians of P0 (x, y) and of the end point
            (x, y, and z for a spatial arm), projected on ``S`` in one product.
            ``xi = -G[:, 0]``, ``D = G[:, 1 : 1 + n_disturbance]``.
    """
    return ReducedDynamics(robot.reduced_mass(), -G[:, 0], robot.Q, G[:, 1 : 1 + robot.n_disturbance])


def forward_dynamics(
    robot: MobileManipulator, q: np.ndarray, zeta: np.ndarray, tau: np.ndarray, w: np.ndarray
) -> np.ndarray:
    """``zeta_dot = P^-1 (xi + Q tau + D w)`` at ``(q, zeta)`` (unchecked arguments)."""
    return reduced_dynamics(robot, q, zeta).accelerations(tau, w)


def block_diagonal_disturbance(D: np.ndarray) -> np.ndarray:
    """The paper's block-diagonal ``D``: the exact ``D`` without the end-point force's
    action on the platform rows (and the platform force's on the arm rows, which is zero).

    The first two rows (wheels) keep the first two columns (the force on P0); the arm rows
    keep the end-point force's columns.
    """
    out = np.zeros_like(D)
    out[:2, :2] = D[:2, :2]
    out[2:, 2:] = D[2:, 2:]
    return out


def evaluate(robot: MobileManipulator, q: np.ndarray, zeta: np.ndarray) -> tuple[ReducedDynamics, Outputs]:
    """Reduced dynamics and outputs at ``(q, zeta)`` from one refresh of Pinocchio's data.

    The closed loop needs both at every evaluation; this computes each Pinocchio
    quantity once (the frame Jacobian of the end point serves ``D`` and ``Phi``). Equal to
    ``(reduced_dynamics(robot, q, zeta), outputs(robot, q, zeta))``. Unchecked arguments.
    """
    G = robot.refresh_projected(q, zeta, with_reference=True)
    k = robot.n_end
    J_ang = G[:, 5 + k : 8 + k].T if robot.orientation else None
    return project_dynamics(robot, G), output_terms(robot, q, zeta, G[:, 3 + k : 5 + k].T, G[:, 3 : 3 + k].T, J_ang)
