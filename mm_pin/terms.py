"""The per-state terms every layer above the robot reads: the reduced dynamics and the outputs.

``P zeta_dot = xi + Q tau + D w`` (section II.B, :mod:`mm_pin.dynamics`) and ``y``, ``Phi``,
``Phidot zeta`` of eq. (8) (:mod:`mm_pin.outputs`). An evaluation backend fills them at one
state: :class:`mm_pin.workspace.Workspace` from Pinocchio, :class:`mm_pin.kernel.KernelWorkspace`
from the compiled kernel. This module holds only the containers and the algebra on them, so that
it sits below both.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.linalg.lapack import dposv as _dposv

from .errors import MmPinError

__all__ = ["ReducedDynamics", "Outputs", "solve_spd", "block_diagonal_disturbance"]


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


class Outputs(NamedTuple):
    """Outputs of eq. (8) and their derivatives' ingredients at one state.

    Attributes:
        y: ``[wx_r, wy_r, vx_e, vy_e(, vz_e)]`` [m] (and the orientation rows, :mod:`mm_pin.outputs`).
        Phi: decoupling matrix (m x nzeta), ``ydot = Phi zeta`` [m/rad]; block diagonal
            (the platform rows see the wheels only, the arm rows the arm only).
        Phidot_zeta: drift ``Phidot zeta`` (m,) [m/s^2].
    """

    y: np.ndarray
    Phi: np.ndarray
    Phidot_zeta: np.ndarray


def solve_spd(P: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``P^-1 rhs`` for a symmetric positive definite ``P`` (LAPACK ``dposv``).

    Raises:
        MmPinError: ``P`` is not positive definite (a non-physical model).
    """
    _, x, info = _dposv(P, rhs)
    if info != 0:
        raise MmPinError(f"the reduced mass matrix P is not positive definite (LAPACK dposv info={info})")
    return x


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
