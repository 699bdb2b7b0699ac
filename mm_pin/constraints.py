"""The nonholonomic constraints in Pinocchio's velocity coordinates (section II.A).

Pinocchio's planar root joint has the body-frame velocity ``[v_x, v_y, omega]`` of the
platform link's origin. Let P0 (mid-point of the wheel axle) sit at ``(a_x, a_y)`` in the
platform frame. With the wheel radius ``r``, the half track ``b`` and ``c = r / (2 b)``,
the three constraints of the platform (eq. 4 of the paper, written in body coordinates)
are

.. math::

    \\omega = c(\\dot\\theta_r - \\dot\\theta_l), \\qquad
    v_x - a_y\\,\\omega = \\tfrac{r}{2}(\\dot\\theta_r + \\dot\\theta_l), \\qquad
    v_y + a_x\\,\\omega = 0,

(heading, rolling, no lateral slip of P0). Their coefficients are constant, so the
null-space basis ``S`` with ``v = S zeta`` is constant and ``Sdot = 0``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["constraint_matrices"]


def constraint_matrices(
    nv: int,
    base_v: int,
    zeta_v: list[int],
    signs: np.ndarray,
    r: float,
    b: float,
    p0_offset: tuple[float, float] = (0.0, 0.0),
) -> tuple[np.ndarray, np.ndarray]:
    """Constraint matrix ``A`` (3 x nv) and its null-space basis ``S`` (nv x nzeta).

    Args:
        nv: Pinocchio's velocity dimension.
        base_v: Index of ``v_x`` of the planar root joint in ``v``.
        zeta_v: Velocity index of each entry of ``zeta`` (right wheel, left wheel, arm joints).
        signs: ``+1`` or ``-1`` per entry of ``zeta``: the joint velocity is ``sign * zeta``
            (a wheel whose URDF axis is ``-y``, or an arm joint turning about ``-z``).
        r: Wheel radius [m].
        b: Half track [m].
        p0_offset: ``(a_x, a_y)``, P0 in the platform link's frame [m].

    Returns:
        ``(A, S)`` with ``A @ S == 0`` and ``S`` of full column rank.
    """
    c = r / (2.0 * b)
    ax, ay = p0_offset
    ivx, ivy, iw = base_v, base_v + 1, base_v + 2
    ir, il = zeta_v[0], zeta_v[1]
    sr, sl = signs[0], signs[1]

    A = np.zeros((3, nv))
    # heading: omega - c (dtheta_r - dtheta_l) = 0
    A[0, iw] = 1.0
    A[0, ir] = -c * sr
    A[0, il] = c * sl
    # rolling: v_x - a_y omega - r/2 (dtheta_r + dtheta_l) = 0
    A[1, ivx] = 1.0
    A[1, iw] = -ay
    A[1, ir] = -0.5 * r * sr
    A[1, il] = -0.5 * r * sl
    # no lateral slip of P0: v_y + a_x omega = 0
    A[2, ivy] = 1.0
    A[2, iw] = ax

    S = np.zeros((nv, len(zeta_v)))
    for k, (iv, s) in enumerate(zip(zeta_v, signs, strict=True)):
        S[iv, k] = s
    S[iw, 0], S[iw, 1] = c, -c
    S[ivx, 0] = 0.5 * r + ay * c
    S[ivx, 1] = 0.5 * r - ay * c
    S[ivy, 0], S[ivy, 1] = -ax * c, ax * c
    return A, S
