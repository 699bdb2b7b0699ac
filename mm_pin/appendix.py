"""The seed paper's Appendix, term by term, as printed and as corrected.

An independent computation of the reduced model ``P zeta_dot = xi + Q tau + D w``
(section II.B) in the paper's own coordinates, with no Pinocchio in it: closed forms,
homogeneous transforms and pseudo-inertias, and the Uicker/Kahn trace formulas
(``tr(dT_h/dq_i J_h dT_h^T/dq_j)``) with every derivative of ``T_h`` in closed form.
It exists to cross-check :mod:`mm_pin.dynamics` and :mod:`mm_pin.outputs` and to pin
down the Appendix's misprints (listed in ``docs/appendix-errata.md``).

Coordinates (Appendix, first lines):

* ``q_v = [x0, y0, theta_r, theta_l]`` (``m = 4``), ``q_r = [theta1, theta2]`` (``n = 2``);
  the heading is not a coordinate: ``phi = phi0 + c (theta_r - theta_l)``, ``c = r / (2 b)``
  (section II.A), so every function that needs ``phi`` takes ``q_v`` and ``phi0``;
* ``eta = [dtheta_r, dtheta_l]`` with ``qdot_v = S(q_v) eta`` (eq. 5), and the reduced
  velocity ``zeta = [eta; qdot_r]``, the same vector as the library's.

Names follow the paper's symbols (``M_r``, ``C_r1``, ``M_v1``, ``T_v``, ``A_1_0`` for
``A_1^0``, ``J_1`` ...). A function whose print is wrong takes ``printed: bool``:
``printed=True`` evaluates the formula exactly as printed, ``printed=False`` (the
default) the corrected one. Conventions of the corrected forms (the project's):

* the arm base sits at ``(xb, yb)`` in the platform frame; the links are uniform rods;
  ``Ic`` is the platform's inertia (without wheels) about the vertical axis through P0,
  whose centre of mass is ``d`` ahead of P0; a wheel has ``Iw`` about its axle and ``Im``
  about a diameter;
* the disturbance ``w = [Fv_x, Fv_y, Fr_x, Fr_y]`` is a force at P0 and a force at the end
  point, both in the world frame; :func:`disturbance_matrix` is the exact map (the
  end-point force also acts on the platform rows), :func:`paper_disturbance_matrix` is
  the paper's block-diagonal ``D``, whose arm block ``J_r^T`` takes the end-point force
  in the platform frame Sigma_v.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .params import PaperParams

__all__ = [
    "M_PLATFORM",
    "N_ARM",
    "AppendixModel",
    "LinkKinematics",
    "heading",
    "split_coordinates",
    "platform_yaw_inertia",
    "platform_mass",
    "M_r",
    "C_r1",
    "M_v1",
    "C_v1",
    "E_v",
    "A",
    "S",
    "S_dot",
    "J_r",
    "J_v",
    "T_v",
    "A_1_0",
    "A_2_1",
    "J_1",
    "J_2",
    "link_kinematics",
    "link_mass_matrix",
    "link_velocity_terms",
    "R_r",
    "R_v",
    "M_v2",
    "C_r2",
    "C_v2",
    "end_point_platform",
    "end_point_world",
    "reference_point",
    "outputs_y",
    "Phi",
    "Phidot_zeta",
    "disturbance_matrix",
    "paper_disturbance_matrix",
    "reduced_model",
]

#: ``m``: number of platform coordinates ``q_v = [x0, y0, theta_r, theta_l]``.
M_PLATFORM = 4
#: ``n``: number of arm coordinates ``q_r = [theta1, theta2]``.
N_ARM = 2

# 4 x 4 generator of a rotation about z: d/dtheta Rz(theta) = _ZHAT @ Rz(theta).
_ZHAT = np.zeros((4, 4))
_ZHAT[0, 1], _ZHAT[1, 0] = -1.0, 1.0
_ZHAT2 = _ZHAT @ _ZHAT


# --------------------------------------------------------------------------- coordinates
def heading(p: PaperParams, qv: np.ndarray, phi0: float = 0.0) -> float:
    """Heading ``phi = phi0 + c (theta_r - theta_l)`` [rad] (section II.A).

    Args:
        p: Parameters.
        qv: ``[x0, y0, theta_r, theta_l]`` [m, m, rad, rad].
        phi0: Heading when both wheel angles are zero [rad].
    """
    return float(phi0 + p.c * (qv[2] - qv[3]))


def split_coordinates(p: PaperParams, coords: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """``(q_v, q_r, phi0)`` from the library's ``[x0, y0, phi, theta_r, theta_l, theta1, theta2]``."""
    coords = np.asarray(coords, dtype=float)
    qv = coords[[0, 1, 3, 4]].copy()
    qr = coords[5:7].copy()
    phi0 = float(coords[2] - p.c * (coords[3] - coords[4]))
    return qv, qr, phi0


def _rot2(phi: float) -> np.ndarray:
    """2-D rotation ``R(phi)`` (section III.A)."""
    cp, sp = math.cos(phi), math.sin(phi)
    return np.array([[cp, -sp], [sp, cp]])


def _drot2(phi: float) -> np.ndarray:
    """``dR(phi)/dphi``."""
    cp, sp = math.cos(phi), math.sin(phi)
    return np.array([[-sp, -cp], [cp, -sp]])


# --------------------------------------------------------------------------- arm closed forms
def M_r(p: PaperParams, qr: np.ndarray, printed: bool = False) -> np.ndarray:
    """Arm inertia matrix ``M_r(q_r)`` of eq. (1) (Appendix) [kg m^2].

    Corrected (uniform rods, link 2 pivoting at the end of link 1):

    .. math::

        M_r = \\begin{bmatrix}
        \\tfrac13 m_1 l_1^2 + m_2 (l_1^2 + \\tfrac13 l_2^2 + l_1 l_2 \\cos\\theta_2) &
        m_2 (\\tfrac13 l_2^2 + \\tfrac12 l_1 l_2 \\cos\\theta_2) \\\\
        m_2 (\\tfrac13 l_2^2 + \\tfrac12 l_1 l_2 \\cos\\theta_2) & \\tfrac13 m_2 l_2^2
        \\end{bmatrix}

    The print has ``l2^2`` where ``l1 l2`` belongs and ``4/3 m2 l2^2`` for
    ``m2 (l1^2 + l2^2/3)`` (so it holds only for ``l1 = l2``), and its (1,2) entry lacks
    the ``1/2`` of the (2,1) entry (the printed matrix is not symmetric).
    """
    c2 = math.cos(qr[1])
    m1, m2, l1, l2 = p.m1, p.m2, p.l1, p.l2
    if printed:
        return np.array(
            [
                [m1 * l1**2 / 3 + 4 / 3 * m2 * l2**2 + m2 * l2**2 * c2, m2 * l2**2 / 3 + m2 * l2**2 * c2],
                [m2 * l2**2 / 3 + 0.5 * m2 * l2**2 * c2, l2**2 * m2 / 3],
            ]
        )
    m12 = m2 * (l2**2 / 3 + 0.5 * l1 * l2 * c2)
    m11 = m1 * l1**2 / 3 + m2 * (l1**2 + l2**2 / 3 + l1 * l2 * c2)
    return np.array([[m11, m12], [m12, m2 * l2**2 / 3]])


def C_r1(p: PaperParams, qr: np.ndarray, qdot_r: np.ndarray, printed: bool = False) -> np.ndarray:
    """Arm Coriolis and centrifugal vector ``C_r1(q_r, qdot_r)`` of eq. (1) (Appendix) [N m].

    Corrected (the Christoffel symbols of :func:`M_r`):

    .. math::

        C_{r1} = \\begin{bmatrix}
        -\\tfrac12 m_2 l_1 l_2 \\dot\\theta_2^2 \\sin\\theta_2
        - m_2 l_1 l_2 \\dot\\theta_1 \\dot\\theta_2 \\sin\\theta_2 \\\\
        \\tfrac12 m_2 l_1 l_2 \\dot\\theta_1^2 \\sin\\theta_2 \\end{bmatrix}

    The print has ``dtheta1^2 dtheta2^2`` where ``dtheta1 dtheta2`` belongs and ``l2^2``
    where ``l1 l2`` belongs.
    """
    s2 = math.sin(qr[1])
    d1, d2 = qdot_r
    m2 = p.m2
    ll = p.l2**2 if printed else p.l1 * p.l2
    cross = d1**2 * d2**2 if printed else d1 * d2
    return np.array([-0.5 * m2 * ll * d2**2 * s2 - m2 * ll * cross * s2, 0.5 * m2 * ll * d1**2 * s2])


def J_r(p: PaperParams, qr: np.ndarray) -> np.ndarray:
    """Arm Jacobian ``J_r(q_r) = d(vP_e)/dq_r`` in the platform frame Sigma_v (Appendix) [m/rad].

    .. math::

        J_r = \\begin{bmatrix} -l_1 s_1 - l_2 s_{12} & -l_2 s_{12} \\\\
        l_1 c_1 + l_2 c_{12} & l_2 c_{12} \\end{bmatrix}

    As printed. ``J_r^T F`` is the arm's generalised force of an end-point force ``F``
    expressed in Sigma_v, not in the world frame.
    """
    t1, t12 = qr[0], qr[0] + qr[1]
    s1, c1, s12, c12 = math.sin(t1), math.cos(t1), math.sin(t12), math.cos(t12)
    return np.array([[-p.l1 * s1 - p.l2 * s12, -p.l2 * s12], [p.l1 * c1 + p.l2 * c12, p.l2 * c12]])


def _J_r_dot(p: PaperParams, qr: np.ndarray, qdot_r: np.ndarray) -> np.ndarray:
    """``d J_r / dt`` along ``qdot_r``."""
    t1, t12 = qr[0], qr[0] + qr[1]
    w1, w12 = qdot_r[0], qdot_r[0] + qdot_r[1]
    s1, c1, s12, c12 = math.sin(t1), math.cos(t1), math.sin(t12), math.cos(t12)
    return np.array(
        [
            [-p.l1 * c1 * w1 - p.l2 * c12 * w12, -p.l2 * c12 * w12],
            [-p.l1 * s1 * w1 - p.l2 * s12 * w12, -p.l2 * s12 * w12],
        ]
    )


# --------------------------------------------------------------------------- platform closed forms
def platform_mass(p: PaperParams) -> float:
    """``m = mc + 2 mw``: the platform's mass with its wheels (``m`` of ``M_v1``) [kg]."""
    return p.mc + 2.0 * p.mw


def platform_yaw_inertia(p: PaperParams) -> float:
    """``I = Ic + 2 mw b^2 + 2 Im``: platform and wheels about the vertical through P0 [kg m^2]."""
    return p.Ic + 2.0 * p.mw * p.b**2 + 2.0 * p.Im


def M_v1(p: PaperParams, qv: np.ndarray, phi0: float = 0.0, printed: bool = False) -> np.ndarray:
    """Platform inertia matrix ``M_v1(q_v)`` of eq. (2) (Appendix) [kg, kg m, kg m^2].

    Corrected, with ``m = mc + 2 mw`` and ``I = Ic + 2 mw b^2 + 2 Im``:

    .. math::

        M_{v1} = \\begin{bmatrix}
        m & 0 & -m_c c d \\sin\\phi & m_c c d \\sin\\phi \\\\
        0 & m & m_c c d \\cos\\phi & -m_c c d \\cos\\phi \\\\
        -m_c c d \\sin\\phi & m_c c d \\cos\\phi & I c^2 + I_w & -I c^2 \\\\
        m_c c d \\sin\\phi & -m_c c d \\cos\\phi & -I c^2 & I c^2 + I_w
        \\end{bmatrix}

    The print has ``Ic^2`` where ``I c^2`` belongs and ``+mc c d cos(phi)`` at (2,4),
    where the symmetry with the (4,2) entry requires ``-mc c d cos(phi)`` (visible only
    for ``d > 0``).
    """
    phi = heading(p, qv, phi0)
    c = p.c
    m = platform_mass(p)
    k = p.mc * c * p.d
    sp, cp = math.sin(phi), math.cos(phi)
    yaw = p.Ic**2 if printed else platform_yaw_inertia(p) * c**2
    m24 = k * cp if printed else -k * cp
    return np.array(
        [
            [m, 0.0, -k * sp, k * sp],
            [0.0, m, k * cp, m24],
            [-k * sp, k * cp, yaw + p.Iw, -yaw],
            [k * sp, -k * cp, -yaw, yaw + p.Iw],
        ]
    )


def C_v1(p: PaperParams, qv: np.ndarray, qdot_v: np.ndarray, phi0: float = 0.0) -> np.ndarray:
    """Platform velocity terms ``C_v1(q_v, qdot_v) = [-mc d phidot^2 cos(phi), -mc d phidot^2 sin(phi), 0, 0]``.

    Appendix, as printed (correct): the centripetal term of the platform's offset centre
    of mass; ``phidot = c (dtheta_r - dtheta_l)`` [N].
    """
    phi = heading(p, qv, phi0)
    phidot = p.c * (qdot_v[2] - qdot_v[3])
    k = p.mc * p.d * phidot**2
    return np.array([-k * math.cos(phi), -k * math.sin(phi), 0.0, 0.0])


def E_v() -> np.ndarray:
    """Input matrix ``E_v`` of eq. (2): the wheel torques act on ``theta_r, theta_l`` (Appendix)."""
    return np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])


def A(p: PaperParams, qv: np.ndarray, phi0: float = 0.0) -> np.ndarray:
    """Constraint matrix ``A(q_v)`` of eq. (4), ``A qdot_v = 0`` (no lateral slip, rolling).

    .. math::

        A = \\begin{bmatrix} -\\sin\\phi & \\cos\\phi & 0 & 0 \\\\
        -\\cos\\phi & -\\sin\\phi & cb & cb \\end{bmatrix}
    """
    phi = heading(p, qv, phi0)
    cb = p.c * p.b
    sp, cp = math.sin(phi), math.cos(phi)
    return np.array([[-sp, cp, 0.0, 0.0], [-cp, -sp, cb, cb]])


def S(p: PaperParams, qv: np.ndarray, phi0: float = 0.0) -> np.ndarray:
    """Null-space basis ``S(q_v)`` of eq. (5), ``qdot_v = S eta``, ``eta = [dtheta_r, dtheta_l]``.

    .. math::

        S = \\begin{bmatrix} cb\\cos\\phi & cb\\cos\\phi \\\\ cb\\sin\\phi & cb\\sin\\phi \\\\
        1 & 0 \\\\ 0 & 1 \\end{bmatrix}
    """
    phi = heading(p, qv, phi0)
    cb = p.c * p.b
    sp, cp = math.sin(phi), math.cos(phi)
    return np.array([[cb * cp, cb * cp], [cb * sp, cb * sp], [1.0, 0.0], [0.0, 1.0]])


def S_dot(p: PaperParams, qv: np.ndarray, eta: np.ndarray, phi0: float = 0.0) -> np.ndarray:
    """``dS/dt = (dS/dphi) phidot`` along ``qdot_v = S eta`` (section II.B), ``phidot = c (eta_1 - eta_2)``."""
    phi = heading(p, qv, phi0)
    cb = p.c * p.b
    rate = p.c * (eta[0] - eta[1])
    sp, cp = math.sin(phi), math.cos(phi)
    out = np.zeros((4, 2))
    out[0, :] = -cb * sp * rate
    out[1, :] = cb * cp * rate
    return out


def J_v(p: PaperParams, qv: np.ndarray, phi0: float = 0.0) -> np.ndarray:
    """Platform Jacobian ``J_v(q_v)`` of eq. (2): named by the paper, never printed.

    The only choice for which ``E_v J_v^T F`` and the force ``F`` (world frame) applied at
    P0 (generalised force ``[F; 0; 0]`` on ``q_v``) differ by a constraint force (so that
    ``S^T E_v J_v^T = S^T [I; 0]``):

    .. math::

        J_v^T = \\frac{r}{2}\\begin{bmatrix} \\cos\\phi & \\sin\\phi \\\\
        \\cos\\phi & \\sin\\phi \\end{bmatrix}
    """
    phi = heading(p, qv, phi0)
    row = 0.5 * p.r * np.array([math.cos(phi), math.sin(phi)])
    return np.vstack((row, row)).T


# --------------------------------------------------------------------------- transforms
def _rz4(angle: float) -> np.ndarray:
    """Homogeneous rotation about z."""
    out = np.eye(4)
    ca, sa = math.cos(angle), math.sin(angle)
    out[:2, :2] = [[ca, -sa], [sa, ca]]
    return out


def _trans4(x: float, y: float) -> np.ndarray:
    """Homogeneous translation in the plane."""
    out = np.eye(4)
    out[0, 3], out[1, 3] = x, y
    return out


def _tv_parts(p: PaperParams, printed: bool) -> tuple[float, float, float]:
    """``(sigma, xb, yb)`` with ``T_v = Trans(x0, y0) Rz(sigma phi) Trans(xb, yb)``."""
    return (-1.0, 0.0, 0.0) if printed else (1.0, p.xb, p.yb)


def T_v(p: PaperParams, qv: np.ndarray, phi0: float = 0.0, printed: bool = False) -> np.ndarray:
    """Transform from the world frame to the arm's base frame, ``T_v(q_v)`` (Appendix).

    Corrected: ``T_v = Trans(x0, y0) Rz(phi) Trans(xb, yb)``, i.e.

    .. math::

        T_v = \\begin{bmatrix} \\cos\\phi & -\\sin\\phi & 0 & x_0 + x_b\\cos\\phi - y_b\\sin\\phi \\\\
        \\sin\\phi & \\cos\\phi & 0 & y_0 + x_b\\sin\\phi + y_b\\cos\\phi \\\\
        0 & 0 & 1 & 0 \\\\ 0 & 0 & 0 & 1 \\end{bmatrix}

    The print has the rotation transposed (``Rz(-phi)``) and no arm-base offset.
    """
    sigma, xb, yb = _tv_parts(p, printed)
    phi = heading(p, qv, phi0)
    return _trans4(qv[0], qv[1]) @ _rz4(sigma * phi) @ _trans4(xb, yb)


def _link_transform(length: float, angle: float) -> np.ndarray:
    """DH transform ``A_i^{i-1} = Rz(theta_i) Trans(l_i, 0)`` (Appendix)."""
    return _rz4(angle) @ _trans4(length, 0.0)


def A_1_0(p: PaperParams, theta1: float) -> np.ndarray:
    """``A_1^0``: arm base frame to the frame at the end of link 1 (Appendix, as printed).

    .. math::

        A_1^0 = \\begin{bmatrix} \\cos\\theta_1 & -\\sin\\theta_1 & 0 & l_1\\cos\\theta_1 \\\\
        \\sin\\theta_1 & \\cos\\theta_1 & 0 & l_1\\sin\\theta_1 \\\\
        0 & 0 & 1 & 0 \\\\ 0 & 0 & 0 & 1 \\end{bmatrix}
    """
    return _link_transform(p.l1, theta1)


def A_2_1(p: PaperParams, theta2: float) -> np.ndarray:
    """``A_2^1``: frame 1 to the frame at the end of link 2 (Appendix, as printed; ``l2``, ``theta2``)."""
    return _link_transform(p.l2, theta2)


def _rod_pseudo_inertia(mass: float, length: float) -> np.ndarray:
    """Pseudo-inertia ``int r r^T dm`` (``r = [x, y, z, 1]``) of a uniform rod on ``x in [-l, 0]``."""
    out = np.zeros((4, 4))
    out[0, 0] = mass * length**2 / 3.0
    out[0, 3] = out[3, 0] = -0.5 * mass * length
    out[3, 3] = mass
    return out


def J_1(p: PaperParams) -> np.ndarray:
    """Pseudo-inertia ``J_1`` of link 1 in its own frame 1 (Appendix, as printed; correct).

    The rod lies from ``-l1`` to ``0`` along ``x_1`` (frame 1 sits at the link's far end):
    ``J_1[0,0] = m1 l1^2 / 3``, ``J_1[0,3] = J_1[3,0] = -m1 l1 / 2``, ``J_1[3,3] = m1``.
    """
    return _rod_pseudo_inertia(p.m1, p.l1)


def J_2(p: PaperParams) -> np.ndarray:
    """Pseudo-inertia ``J_2`` of link 2 in frame 2 (Appendix, as printed; correct): as :func:`J_1` with ``m2, l2``."""
    return _rod_pseudo_inertia(p.m2, p.l2)


# --------------------------------------------------------------------------- trace formulas
@dataclass(frozen=True)
class LinkKinematics:
    """The arm links' transforms ``T_h = T_v A_1^0 ... A_h^{h-1}`` and their derivatives.

    Derivatives are over the six coordinates ``q = [x0, y0, theta_r, theta_l, theta1, theta2]``
    (``q_v`` first, then ``q_r``), in closed form.

    Attributes:
        T: ``(n, 4, 4)``, ``T[h]`` is ``T_{h+1}``.
        dT: ``(n, 6, 4, 4)``, ``dT[h, a] = dT_{h+1} / dq_a``.
        d2T: ``(n, 6, 6, 4, 4)``, ``d2T[h, a, b] = d^2 T_{h+1} / dq_a dq_b``.
        J: ``(n, 4, 4)``, the pseudo-inertias ``J_1, J_2``.
    """

    T: np.ndarray
    dT: np.ndarray
    d2T: np.ndarray
    J: np.ndarray


def _tv_factor(p: PaperParams, qv: np.ndarray, phi0: float, printed: bool) -> tuple[np.ndarray, ...]:
    """``T_v`` with its first and second derivatives over ``q`` (6 coordinates)."""
    sigma, xb, yb = _tv_parts(p, printed)
    phi = heading(p, qv, phi0)
    rot = _rz4(sigma * phi) @ _trans4(xb, yb)
    value = _trans4(qv[0], qv[1]) @ rot
    dphi = sigma * _ZHAT @ rot  # translation part drops: the last row of _ZHAT @ X is zero
    d2phi = _ZHAT2 @ rot
    dq_dphi = np.array([0.0, 0.0, p.c, -p.c])  # dphi / dq_v
    first = np.zeros((6, 4, 4))
    first[0, 0, 3] = first[1, 1, 3] = 1.0
    first[2:4] = dq_dphi[2:4, None, None] * dphi
    second = np.zeros((6, 6, 4, 4))
    second[2:4, 2:4] = np.outer(dq_dphi[2:4], dq_dphi[2:4])[:, :, None, None] * d2phi
    return value, first, second


def _joint_factor(length: float, angle: float, index: int) -> tuple[np.ndarray, ...]:
    """``A_i^{i-1}`` with its derivatives over ``q``; it depends on ``q[index]`` only."""
    value = _link_transform(length, angle)
    first = np.zeros((6, 4, 4))
    first[index] = _ZHAT @ value
    second = np.zeros((6, 6, 4, 4))
    second[index, index] = _ZHAT2 @ value
    return value, first, second


def _chain(mats: list[np.ndarray]) -> np.ndarray:
    out = np.eye(4)
    for mat in mats:
        out = out @ mat
    return out


def _product_derivatives(factors: list[tuple[np.ndarray, ...]]) -> tuple[np.ndarray, ...]:
    """Value, first and second derivatives of a product of factors (product rule).

    The factors depend on disjoint sets of coordinates, so a second derivative is either
    one factor's second derivative or two factors' first derivatives.
    """
    values = [f[0] for f in factors]
    first = np.zeros((6, 4, 4))
    second = np.zeros((6, 6, 4, 4))
    for i, (_, d1, d2) in enumerate(factors):
        left, right = _chain(values[:i]), _chain(values[i + 1 :])
        first += left @ d1 @ right
        second += left @ d2 @ right
        for j in range(i + 1, len(factors)):
            head = left @ d1 @ _chain(values[i + 1 : j])  # (6, 4, 4): derivative of factor i
            tail = factors[j][1] @ _chain(values[j + 1 :])  # (6, 4, 4): derivative of factor j
            cross = head[:, None] @ tail[None, :]
            second += cross + cross.transpose(1, 0, 2, 3)
    return _chain(values), first, second


def link_kinematics(
    p: PaperParams, qv: np.ndarray, qr: np.ndarray, phi0: float = 0.0, printed: bool = False
) -> LinkKinematics:
    """``T_h``, ``dT_h/dq`` and ``d^2T_h/dq dq`` for ``h = 1..n`` (Appendix, ``T_i = T_v A_1^0 ... A_i^{i-1}``).

    Args:
        p: Parameters.
        qv: ``[x0, y0, theta_r, theta_l]``.
        qr: ``[theta1, theta2]``.
        phi0: Heading offset [rad].
        printed: Use the printed ``T_v`` (transposed rotation, no arm-base offset).
    """
    tv = _tv_factor(p, qv, phi0, printed)
    a1 = _joint_factor(p.l1, qr[0], 4)
    a2 = _joint_factor(p.l2, qr[1], 5)
    links = [_product_derivatives([tv, a1]), _product_derivatives([tv, a1, a2])]
    return LinkKinematics(
        T=np.array([lk[0] for lk in links]),
        dT=np.array([lk[1] for lk in links]),
        d2T=np.array([lk[2] for lk in links]),
        J=np.array([J_1(p), J_2(p)]),
    )


def _tr(kin: LinkKinematics, h: int, left: np.ndarray, right: np.ndarray) -> float:
    """``tr(left J_h right^T)`` for link ``h`` (0-based)."""
    return float(np.einsum("ij,jk,ik->", left, kin.J[h], right))


def link_mass_matrix(kin: LinkKinematics) -> np.ndarray:
    """The arm links' 6 x 6 inertia ``sum_h tr(dT_h/dq_a J_h dT_h^T/dq_b)`` over ``q = [q_v; q_r]``.

    The general trace formula of which ``M_v2``, ``R_r``, ``R_v`` (and ``M_r``) are blocks.
    """
    return np.einsum("haij,hjk,hbik->ab", kin.dT, kin.J, kin.dT)


def link_velocity_terms(kin: LinkKinematics, qdot: np.ndarray) -> np.ndarray:
    """The arm links' complete velocity terms ``sum_h sum_ab tr(dT_h/dq_i J_h d^2T_h^T/dq_a dq_b) qdot_a qdot_b``.

    The general form (d'Alembert with ``T_h``'s second derivatives) of which ``C_r1``,
    ``C_r2`` and ``C_v2`` are pieces; ``qdot`` over ``q = [q_v; q_r]`` (6,).
    """
    accel = np.einsum("habij,a,b->hij", kin.d2T, qdot, qdot)
    return np.einsum("hiab,hbc,hac->i", kin.dT, kin.J, accel)


def R_r(kin: LinkKinematics) -> np.ndarray:
    """``R_r^{(ij)} = sum_{k=i}^{n} tr(dT_k/d rq_i J_k dT_k^T/d vq_j)`` (Appendix, as printed; correct), n x m."""
    out = np.zeros((N_ARM, M_PLATFORM))
    for i in range(N_ARM):
        for j in range(M_PLATFORM):
            out[i, j] = sum(_tr(kin, k, kin.dT[k, 4 + i], kin.dT[k, j]) for k in range(i, N_ARM))
    return out


def R_v(kin: LinkKinematics) -> np.ndarray:
    """``R_v^{(ij)} = sum_{k=j}^{n} tr(dT_k/d vq_i J_k dT_k^T/d rq_j)`` (Appendix, as printed; correct), m x n."""
    out = np.zeros((M_PLATFORM, N_ARM))
    for i in range(M_PLATFORM):
        for j in range(N_ARM):
            out[i, j] = sum(_tr(kin, k, kin.dT[k, i], kin.dT[k, 4 + j]) for k in range(j, N_ARM))
    return out


def M_v2(kin: LinkKinematics) -> np.ndarray:
    """``M_v2^{(ij)} = sum_{k=1}^{n} tr(dT_k/d vq_i J_k dT_k^T/d vq_j)`` (Appendix, as printed; correct), m x m.

    The arm's contribution to the platform's inertia.
    """
    out = np.zeros((M_PLATFORM, M_PLATFORM))
    for i in range(M_PLATFORM):
        for j in range(M_PLATFORM):
            out[i, j] = sum(_tr(kin, k, kin.dT[k, i], kin.dT[k, j]) for k in range(N_ARM))
    return out


def C_r2(kin: LinkKinematics, qdot_v: np.ndarray, qdot_r: np.ndarray, printed: bool = False) -> np.ndarray:
    """Arm velocity terms caused by the platform's motion, ``C_r2`` of eq. (1) (Appendix) [N m].

    .. math::

        C_{r2}^{(i)} = 2\\sum_{j=1}^{m}\\sum_{k=1}^{n}\\sum_{h=\\max(i,k)}^{n}
        \\mathrm{tr}\\Big[\\frac{\\partial T_h}{\\partial {}^rq_i} J_h
        \\frac{\\partial^2 T_h^T}{\\partial {}^vq_j \\partial {}^rq_k}\\Big]\\,{}^v\\dot q_j\\,{}^r\\dot q_k
        + \\sum_{j=1}^{m}\\sum_{k=1}^{m}\\sum_{h=i}^{n}
        \\mathrm{tr}\\Big[\\frac{\\partial T_h}{\\partial {}^rq_i} J_h
        \\frac{\\partial^2 T_h^T}{\\partial {}^vq_j \\partial {}^vq_k}\\Big]\\,{}^v\\dot q_j\\,{}^v\\dot q_k

    The print (labelled ``C_r2^{(ij)}``, though it is a vector) runs the second sum over
    ``k = 1..n``: only ``x0, y0``, whose second derivatives of ``T_h`` vanish, so the
    platform-platform (centrifugal, ``phidot^2``) term is lost.
    """
    out = np.zeros(N_ARM)
    k_platform = N_ARM if printed else M_PLATFORM
    for i in range(N_ARM):
        vr = sum(
            _tr(kin, h, kin.dT[h, 4 + i], kin.d2T[h, j, 4 + k]) * qdot_v[j] * qdot_r[k]
            for j in range(M_PLATFORM)
            for k in range(N_ARM)
            for h in range(max(i, k), N_ARM)
        )
        vv = sum(
            _tr(kin, h, kin.dT[h, 4 + i], kin.d2T[h, j, k]) * qdot_v[j] * qdot_v[k]
            for j in range(M_PLATFORM)
            for k in range(k_platform)
            for h in range(i, N_ARM)
        )
        out[i] = 2.0 * vr + vv
    return out


def C_v2(kin: LinkKinematics, qdot_v: np.ndarray, qdot_r: np.ndarray, printed: bool = False) -> np.ndarray:
    """Platform velocity terms caused by the arm, ``C_v2`` of eq. (2) (Appendix) [N, N m].

    .. math::

        C_{v2}^{(i)} = 2\\sum_{j=1}^{n}\\sum_{k=1}^{m}\\sum_{h=j}^{n}
        \\mathrm{tr}\\Big[\\frac{\\partial T_h}{\\partial {}^vq_i} J_h
        \\frac{\\partial^2 T_h^T}{\\partial {}^rq_j \\partial {}^vq_k}\\Big]{}^r\\dot q_j\\,{}^v\\dot q_k
        + \\sum_{j,k=1}^{n}\\sum_{h=\\max(j,k)}^{n}\\mathrm{tr}[\\cdots]{}^r\\dot q_j\\,{}^r\\dot q_k
        + \\sum_{j,k=1}^{m}\\sum_{h=1}^{n}
        \\mathrm{tr}\\Big[\\frac{\\partial T_h}{\\partial {}^vq_i} J_h
        \\frac{\\partial^2 T_h^T}{\\partial {}^vq_j \\partial {}^vq_k}\\Big]{}^v\\dot q_j\\,{}^v\\dot q_k

    The print lacks the last (platform-platform) sum: the centrifugal force of the arm's
    masses on the platform when it turns.
    """
    out = np.zeros(M_PLATFORM)
    for i in range(M_PLATFORM):
        rv = sum(
            _tr(kin, h, kin.dT[h, i], kin.d2T[h, 4 + j, k]) * qdot_r[j] * qdot_v[k]
            for j in range(N_ARM)
            for k in range(M_PLATFORM)
            for h in range(j, N_ARM)
        )
        rr = sum(
            _tr(kin, h, kin.dT[h, i], kin.d2T[h, 4 + j, 4 + k]) * qdot_r[j] * qdot_r[k]
            for j in range(N_ARM)
            for k in range(N_ARM)
            for h in range(max(j, k), N_ARM)
        )
        vv = 0.0
        if not printed:
            vv = sum(
                _tr(kin, h, kin.dT[h, i], kin.d2T[h, j, k]) * qdot_v[j] * qdot_v[k]
                for j in range(M_PLATFORM)
                for k in range(M_PLATFORM)
                for h in range(N_ARM)
            )
        out[i] = 2.0 * rv + rr + vv
    return out


# --------------------------------------------------------------------------- outputs
def reference_point(p: PaperParams, printed: bool = False) -> tuple[float, float]:
    """``(l_x, l_y) = (sqrt(l1^2 + l2^2) + xb, yb)``: P_r in Sigma_v (section III.A) [m].

    The print writes ``vx_v`` for ``vx_b``; ``x_v`` is not defined in the paper, and read
    as the platform origin's own coordinate (0) it drops the arm-base offset.
    """
    reach = math.hypot(p.l1, p.l2)
    return (reach if printed else reach + p.xb, p.yb)


def end_point_platform(p: PaperParams, qr: np.ndarray) -> np.ndarray:
    """``vP_e = [l1 c1 + l2 c12 + xb, l1 s1 + l2 s12 + yb]``: the end point in Sigma_v (section III.A) [m]."""
    t1, t12 = qr[0], qr[0] + qr[1]
    return np.array(
        [
            p.l1 * math.cos(t1) + p.l2 * math.cos(t12) + p.xb,
            p.l1 * math.sin(t1) + p.l2 * math.sin(t12) + p.yb,
        ]
    )


def end_point_world(p: PaperParams, qv: np.ndarray, qr: np.ndarray, phi0: float = 0.0) -> np.ndarray:
    """``wP_e = wP_0 + R(phi) vP_e`` (section III.A) [m]."""
    return qv[:2] + _rot2(heading(p, qv, phi0)) @ end_point_platform(p, qr)


def outputs_y(p: PaperParams, qv: np.ndarray, qr: np.ndarray, phi0: float = 0.0) -> np.ndarray:
    """The outputs of eq. (8), ``y = [wx_r, wy_r, vx_e, vy_e]`` [m]."""
    ref = np.array(reference_point(p))
    wr = qv[:2] + _rot2(heading(p, qv, phi0)) @ ref
    return np.concatenate((wr, end_point_platform(p, qr)))


def _phi_platform(p: PaperParams, phi: float, printed: bool) -> np.ndarray:
    """The platform block ``[[Phi_11, Phi_12], [Phi_21, Phi_22]]`` of ``Phi``."""
    c, b = p.c, p.b
    lx, ly = reference_point(p)
    sp, cp = math.sin(phi), math.cos(phi)
    if printed:
        return np.array(
            [
                [(c * b - ly) * c * cp - lx * sp, (c * b + ly) * c * cp + lx * sp],
                [(c * b - ly) * c * sp + lx * cp, (c * b + ly) * c * sp - lx * cp],
            ]
        )
    return c * np.array(
        [
            [(b - ly) * cp - lx * sp, (b + ly) * cp + lx * sp],
            [(b - ly) * sp + lx * cp, (b + ly) * sp - lx * cp],
        ]
    )


def _phi_platform_dphi(p: PaperParams, phi: float) -> np.ndarray:
    """``d/dphi`` of the corrected platform block of ``Phi``."""
    c, b = p.c, p.b
    lx, ly = reference_point(p)
    sp, cp = math.sin(phi), math.cos(phi)
    return c * np.array(
        [
            [-(b - ly) * sp - lx * cp, -(b + ly) * sp + lx * cp],
            [(b - ly) * cp - lx * sp, (b + ly) * cp + lx * sp],
        ]
    )


def Phi(p: PaperParams, qv: np.ndarray, qr: np.ndarray, phi0: float = 0.0, printed: bool = False) -> np.ndarray:
    """The decoupling matrix ``Phi``, ``ydot = Phi zeta`` (Appendix; eq. 13) [m/rad].

    Block diagonal; the arm block is ``J_r`` (``Phi_33 .. Phi_44``, as printed). The
    platform block, corrected:

    .. math::

        \\Phi_{11} = c\\,((b - l_y)\\cos\\phi - l_x\\sin\\phi), \\quad
        \\Phi_{12} = c\\,((b + l_y)\\cos\\phi + l_x\\sin\\phi), \\\\
        \\Phi_{21} = c\\,((b - l_y)\\sin\\phi + l_x\\cos\\phi), \\quad
        \\Phi_{22} = c\\,((b + l_y)\\sin\\phi - l_x\\cos\\phi).

    The print reads ``(cb - l_y) c cos(phi) - l_x sin(phi)`` etc.: a ``c`` too many on
    ``b`` and none on ``l_x``; it holds only for ``c = 1`` (``r = 2 b``).
    """
    out = np.zeros((4, 4))
    out[:2, :2] = _phi_platform(p, heading(p, qv, phi0), printed)
    out[2:, 2:] = J_r(p, qr)
    return out


def Phidot_zeta(
    p: PaperParams, qv: np.ndarray, qr: np.ndarray, eta: np.ndarray, qdot_r: np.ndarray, phi0: float = 0.0
) -> np.ndarray:
    """The drift ``Phidot zeta`` of eq. (13): ``[(dPhi_v/dphi) phidot eta; Jdot_r qdot_r]`` [m/s^2]."""
    phidot = p.c * (eta[0] - eta[1])
    top = _phi_platform_dphi(p, heading(p, qv, phi0)) @ eta * phidot
    return np.concatenate((top, _J_r_dot(p, qr, qdot_r) @ qdot_r))


# --------------------------------------------------------------------------- disturbance
def _end_point_jacobian_q(p: PaperParams, qv: np.ndarray, qr: np.ndarray, phi0: float) -> np.ndarray:
    """``d(wP_e)/dq`` (2 x 6) over ``q = [q_v; q_r]``."""
    phi = heading(p, qv, phi0)
    along_phi = _drot2(phi) @ end_point_platform(p, qr)
    out = np.zeros((2, 6))
    out[:, :2] = np.eye(2)
    out[:, 2] = p.c * along_phi
    out[:, 3] = -p.c * along_phi
    out[:, 4:] = _rot2(phi) @ J_r(p, qr)
    return out


def _reduced_basis(p: PaperParams, qv: np.ndarray, phi0: float) -> np.ndarray:
    """``blockdiag(S, I)`` (6 x 4): ``qdot = [S eta; qdot_r]``."""
    out = np.zeros((6, 4))
    out[:4, :2] = S(p, qv, phi0)
    out[4:, 2:] = np.eye(2)
    return out


def disturbance_matrix(p: PaperParams, qv: np.ndarray, qr: np.ndarray, phi0: float = 0.0) -> np.ndarray:
    """The exact ``D`` (4 x 4) for ``w = [Fv_x, Fv_y, Fr_x, Fr_y]``, both forces in the world frame.

    ``D = blockdiag(S, I)^T [dP_0/dq^T, dP_e/dq^T]``: the virtual work of a force at P0
    and one at the end point. Unlike the paper's block-diagonal ``D``, the end-point force
    also acts on the platform rows.
    """
    gen = np.zeros((6, 4))
    gen[:2, :2] = np.eye(2)
    gen[:, 2:] = _end_point_jacobian_q(p, qv, qr, phi0).T
    return _reduced_basis(p, qv, phi0).T @ gen


def paper_disturbance_matrix(p: PaperParams, qv: np.ndarray, qr: np.ndarray, phi0: float = 0.0) -> np.ndarray:
    """The paper's ``D = blockdiag(S^T E_v J_v^T, J_r^T)`` (section II.B).

    Its platform block (with the :func:`J_v` the paper leaves unprinted) takes ``F_e^v``
    in the world frame; its arm block ``J_r^T`` takes ``F_e^r`` in the platform frame
    Sigma_v. With a world-frame ``F_r`` the arm block is ``J_r^T R(phi)^T``.
    """
    out = np.zeros((4, 4))
    out[:2, :2] = S(p, qv, phi0).T @ E_v() @ J_v(p, qv, phi0).T
    out[2:, 2:] = J_r(p, qr).T
    return out


# --------------------------------------------------------------------------- assembly
@dataclass(frozen=True)
class AppendixModel:
    """The paper's reduced model and outputs at one state, from the Appendix.

    Attributes:
        P: ``[[S^T M_v S, S^T R_v], [R_r S, M_r]]`` (4 x 4) [kg m^2].
        xi: ``[-S^T M_v Sdot eta - S^T C_v; -C_r - R_r Sdot eta]`` (4,) [N m].
        Q: ``blockdiag(S^T E_v, I)`` (4 x 4).
        D: Disturbance matrix (4 x 4); see :func:`reduced_model`.
        y: Outputs of eq. (8) [m].
        Phi: Decoupling matrix [m/rad].
        Phidot_zeta: Drift ``Phidot zeta`` [m/s^2].
    """

    P: np.ndarray
    xi: np.ndarray
    Q: np.ndarray
    D: np.ndarray
    y: np.ndarray
    Phi: np.ndarray
    Phidot_zeta: np.ndarray


def reduced_model(p: PaperParams, coords: np.ndarray, zeta: np.ndarray, printed: bool = False) -> AppendixModel:
    """Assemble ``P, xi, Q, D`` (section II.B), ``y``, ``Phi`` and ``Phidot zeta`` from the Appendix.

    ``M_v = M_v1 + M_v2``, ``C_v = C_v1 + C_v2``, ``C_r = C_r1 + C_r2`` (eq. 3), with
    ``qdot_v = S eta``; the ``-S^T M_v Sdot eta`` and ``-R_r Sdot eta`` terms are kept
    since ``S(q_v)`` is not constant in these coordinates.

    Args:
        p: Parameters.
        coords: ``[x0, y0, phi, theta_r, theta_l, theta1, theta2]`` [m, rad].
        zeta: ``[dtheta_r, dtheta_l, dtheta1, dtheta2]`` [rad/s].
        printed: Every term as printed (``D`` the paper's block-diagonal one); otherwise
            corrected (``D`` the exact world-frame one of :func:`disturbance_matrix`).
    """
    qv, qr, phi0 = split_coordinates(p, coords)
    zeta = np.asarray(zeta, dtype=float)
    eta, qdot_r = zeta[:2], zeta[2:]
    s = S(p, qv, phi0)
    sdot_eta = S_dot(p, qv, eta, phi0) @ eta
    qdot_v = s @ eta
    kin = link_kinematics(p, qv, qr, phi0, printed=printed)
    mv = M_v1(p, qv, phi0, printed=printed) + M_v2(kin)
    cv = C_v1(p, qv, qdot_v, phi0) + C_v2(kin, qdot_v, qdot_r, printed=printed)
    cr = C_r1(p, qr, qdot_r, printed=printed) + C_r2(kin, qdot_v, qdot_r, printed=printed)
    rr, rv = R_r(kin), R_v(kin)
    P = np.block([[s.T @ mv @ s, s.T @ rv], [rr @ s, M_r(p, qr, printed=printed)]])
    xi = np.concatenate((-s.T @ mv @ sdot_eta - s.T @ cv, -cr - rr @ sdot_eta))
    Q = np.block([[s.T @ E_v(), np.zeros((2, 2))], [np.zeros((2, 2)), np.eye(2)]])
    D = paper_disturbance_matrix(p, qv, qr, phi0) if printed else disturbance_matrix(p, qv, qr, phi0)
    return AppendixModel(
        P=P,
        xi=xi,
        Q=Q,
        D=D,
        y=outputs_y(p, qv, qr, phi0),
        Phi=Phi(p, qv, qr, phi0, printed=printed),
        Phidot_zeta=Phidot_zeta(p, qv, qr, eta, qdot_r, phi0),
    )
