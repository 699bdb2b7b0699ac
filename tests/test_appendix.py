"""The Appendix of the seed paper against Pinocchio, term by term, and its misprints.

Three computations meet here: Pinocchio (CRBA, RNEA, frame Jacobians), the Appendix's
closed forms and trace formulas (:mod:`mm_pin.appendix`, no Pinocchio), and a
first-principles Lagrangian (body-by-body kinetic energy written out below, derivatives by
complex step). Where a printed formula disagrees with Pinocchio, the Lagrangian decides.

The unreduced terms of eqs. (1)-(2) live in the paper's six coordinates
``q = [x0, y0, theta_r, theta_l, theta1, theta2]`` (``phi = phi0 + c (theta_r - theta_l)``);
Pinocchio's are mapped there by the chart Jacobian ``G`` (``v = G qdot``):
``M = G^T M_pin G`` and ``C = G^T (h_pin + M_pin Gdot qdot)``.
"""

from __future__ import annotations

import dataclasses
import inspect
import math

import numpy as np
import pinocchio as pin
import pytest
from conftest import OTHER_PARAMS, random_states

from mm_pin import MobileManipulator, PaperParams, block_diagonal_disturbance
from mm_pin import appendix as ap
from mm_pin.scenario import SIMULATION_I

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
TOL = 1e-9  # agreement of two exact computations (both are closed forms up to rounding)
MARGIN = 1e-3  # a printed form "differs" when it is off by more than this (measured gaps are >= 1e-2)

SPECIAL = {
    "equal_links": PaperParams(l1=0.45, l2=0.45, m1=3.0, m2=2.5, d=0.08, xb=0.06, yb=0.03),
    "no_base_offset": PaperParams(xb=0.0, yb=0.0),
    "unit_c": PaperParams(r=0.3, b=0.15),
}


# --------------------------------------------------------------------------- helpers
def paper_state(p: PaperParams, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """Random ``(q_v, q_r, phi0, qdot)`` with an unconstrained ``qdot`` over the six paper coordinates."""
    qv = np.concatenate((rng.uniform(-2, 2, 2), rng.uniform(-math.pi, math.pi, 2)))
    qr = rng.uniform(-math.pi, math.pi, 2)
    return qv, qr, float(rng.uniform(-math.pi, math.pi)), rng.normal(scale=2.0, size=6)


def coords7(p: PaperParams, qv: np.ndarray, qr: np.ndarray, phi0: float) -> np.ndarray:
    """The library's seven coordinates from the paper's ``(q_v, q_r, phi0)``."""
    return np.array([qv[0], qv[1], ap.heading(p, qv, phi0), qv[2], qv[3], qr[0], qr[1]])


def chart_jacobian(robot: MobileManipulator, phi: float, qdot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``G`` with ``v = G qdot`` (Pinocchio's body-frame velocity from the paper's rates) and ``Gdot qdot``."""
    assert robot.p0_offset == (0.0, 0.0), "the chart below assumes the platform link's origin is P0"
    model = robot.model
    root = model.joints[model.getJointId("root_joint")].idx_v
    cp, sp = math.cos(phi), math.sin(phi)
    G = np.zeros((model.nv, 6))
    G[root, :2] = [cp, sp]
    G[root + 1, :2] = [-sp, cp]
    G[root + 2, 2:4] = [robot.c, -robot.c]
    for k, name in enumerate(robot.wheel_joints + robot.arm_joints):
        G[model.joints[model.getJointId(name)].idx_v, 2 + k] = robot.signs[k]
    phidot = robot.c * (qdot[2] - qdot[3])
    gdot = np.zeros(model.nv)
    gdot[root] = phidot * (-sp * qdot[0] + cp * qdot[1])
    gdot[root + 1] = phidot * (-cp * qdot[0] - sp * qdot[1])
    return G, gdot


def pinocchio_paper_terms(robot: MobileManipulator, coords: np.ndarray, qdot: np.ndarray) -> tuple[np.ndarray, ...]:
    """Pinocchio's ``M`` (6 x 6) and velocity terms ``C`` (6,) of eqs. (1)-(2) in paper coordinates."""
    model, data = robot.model, robot.model.createData()
    q = robot.configuration(*coords)
    G, gdot = chart_jacobian(robot, coords[2], qdot)
    v = G @ qdot
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    h = pin.nonLinearEffects(model, data, q, v) - pin.computeGeneralizedGravity(model, data, q)
    return G.T @ M @ G, G.T @ (h + M @ gdot)


def kinetic_energy(p: PaperParams, q: np.ndarray, qdot: np.ndarray, phi0: float) -> complex:
    """First-principles kinetic energy [J]: platform, two wheels, two uniform rods (complex-safe)."""
    phi = phi0 + p.c * (q[2] - q[3])
    phidot = p.c * (qdot[2] - qdot[3])
    e = np.array([np.cos(phi), np.sin(phi)])
    n = np.array([-np.sin(phi), np.cos(phi)])
    v0 = qdot[:2]
    energy = 0.5 * p.mc * _sq(v0 + p.d * phidot * n) + 0.5 * (p.Ic - p.mc * p.d**2) * phidot**2
    for side in (1.0, -1.0):  # right wheel at -b n moves with v0 + b phidot e, the left one with v0 - b phidot e
        energy += 0.5 * p.mw * _sq(v0 + side * p.b * phidot * e) + 0.5 * p.Im * phidot**2
    energy += 0.5 * p.Iw * (qdot[2] ** 2 + qdot[3] ** 2)
    vb = v0 + phidot * (p.xb * n - p.yb * e)  # arm base
    a1, a2 = phi + q[4], phi + q[4] + q[5]
    w1, w2 = phidot + qdot[4], phidot + qdot[4] + qdot[5]
    u1p = np.array([-np.sin(a1), np.cos(a1)])
    u2p = np.array([-np.sin(a2), np.cos(a2)])
    v1 = vb + 0.5 * p.l1 * w1 * u1p
    v2 = vb + p.l1 * w1 * u1p + 0.5 * p.l2 * w2 * u2p
    energy += 0.5 * p.m1 * _sq(v1) + 0.5 * p.m1 * p.l1**2 / 12 * w1**2
    energy += 0.5 * p.m2 * _sq(v2) + 0.5 * p.m2 * p.l2**2 / 12 * w2**2
    return energy


def _sq(x: np.ndarray) -> complex:
    return x[0] * x[0] + x[1] * x[1]


def lagrangian_mass_matrix(p: PaperParams, q: np.ndarray, phi0: float) -> np.ndarray:
    """``M(q)`` by polarisation of the quadratic form ``T(q, .)`` (complex-safe)."""
    eye = np.eye(6)
    t = [kinetic_energy(p, q, eye[a], phi0) for a in range(6)]
    M = np.empty((6, 6), dtype=complex)
    for a in range(6):
        for b in range(6):
            M[a, b] = 2 * t[a] if a == b else kinetic_energy(p, q, eye[a] + eye[b], phi0) - t[a] - t[b]
    return M


def lagrangian_terms(p: PaperParams, q: np.ndarray, qdot: np.ndarray, phi0: float) -> tuple[np.ndarray, ...]:
    """``M`` and ``C = Mdot qdot - dT/dq`` of the Lagrangian, ``dM/dq`` by complex step (exact to rounding)."""
    h = 1e-30
    dM = np.array([lagrangian_mass_matrix(p, q + 1j * h * np.eye(6)[k], phi0).imag / h for k in range(6)])
    C = np.einsum("kab,k,b->a", dM, qdot, qdot) - 0.5 * np.einsum("kab,a,b->k", dM, qdot, qdot)
    return lagrangian_mass_matrix(p, q, phi0).real, C


def pinocchio_states(robot: MobileManipulator, n: int, seed: int):
    """``n`` random ``(q_v, q_r, phi0, qdot, coords)`` states."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        qv, qr, phi0, qdot = paper_state(robot.params, rng)
        yield qv, qr, phi0, qdot, coords7(robot.params, qv, qr, phi0)


def max_abs(x: np.ndarray) -> float:
    return float(np.abs(x).max())


# --------------------------------------------------------------------------- agreement
def test_reduced_model_matches_pinocchio(any_robot):
    """Pinocchio's P, xi, Q, D, y, Phi, Phidot_zeta equal the corrected Appendix model at random states."""
    p = any_robot.params
    for coords, q, zeta in random_states(any_robot, 25, seed=21):
        rd, out = any_robot.reduced_dynamics(q, zeta), any_robot.outputs(q, zeta)
        am = ap.reduced_model(p, coords, zeta)
        pairs = ((rd.P, am.P), (rd.xi, am.xi), (rd.Q, am.Q), (rd.D, am.D), (out.y, am.y),
                 (out.Phi, am.Phi), (out.Phidot_zeta, am.Phidot_zeta))
        for got, expected in pairs:
            assert max_abs(got - expected) < TOL


def test_Sdot_terms_are_needed_in_paper_coordinates(robot):
    """Dropping ``-S^T M_v Sdot eta`` and ``-R_r Sdot eta`` from xi breaks the agreement when the platform turns."""
    p = robot.params
    coords, q, zeta = next(random_states(robot, 1, seed=22))
    qv, qr, phi0 = ap.split_coordinates(p, coords)
    kin = ap.link_kinematics(p, qv, qr, phi0)
    s, sd_eta = ap.S(p, qv, phi0), ap.S_dot(p, qv, zeta[:2], phi0) @ zeta[:2]
    mv = ap.M_v1(p, qv, phi0) + ap.M_v2(kin)
    missing = np.concatenate((-s.T @ mv @ sd_eta, -ap.R_r(kin) @ sd_eta))
    xi_pin = robot.reduced_dynamics(q, zeta).xi
    assert max_abs(xi_pin - ap.reduced_model(p, coords, zeta).xi) < TOL
    assert max_abs(xi_pin - (ap.reduced_model(p, coords, zeta).xi - missing)) > MARGIN


def test_unreduced_terms_match_pinocchio(any_robot):
    """M_v1 + M_v2, R_r, R_v, M_r and C_v1 + C_v2, C_r1 + C_r2 (corrected) equal Pinocchio's in paper coordinates."""
    p = any_robot.params
    for qv, qr, phi0, qdot, coords in pinocchio_states(any_robot, 10, seed=23):
        M, C = pinocchio_paper_terms(any_robot, coords, qdot)
        kin = ap.link_kinematics(p, qv, qr, phi0)
        assert max_abs(M[:4, :4] - (ap.M_v1(p, qv, phi0) + ap.M_v2(kin))) < TOL
        assert max_abs(M[4:, :4] - ap.R_r(kin)) < TOL
        assert max_abs(M[:4, 4:] - ap.R_v(kin)) < TOL
        assert max_abs(M[4:, 4:] - ap.M_r(p, qr)) < TOL
        cv = ap.C_v1(p, qv, qdot[:4], phi0) + ap.C_v2(kin, qdot[:4], qdot[4:])
        cr = ap.C_r1(p, qr, qdot[4:]) + ap.C_r2(kin, qdot[:4], qdot[4:])
        assert max_abs(C[:4] - cv) < TOL
        assert max_abs(C[4:] - cr) < TOL


def test_first_principles_lagrangian_matches_pinocchio(any_robot):
    """The body-by-body Lagrangian (the third computation) gives Pinocchio's M and C in paper coordinates."""
    for qv, qr, phi0, qdot, coords in pinocchio_states(any_robot, 5, seed=24):
        M, C = pinocchio_paper_terms(any_robot, coords, qdot)
        ML, CL = lagrangian_terms(any_robot.params, np.concatenate((qv, qr)), qdot, phi0)
        assert max_abs(M - ML) < TOL
        assert max_abs(C - CL) < TOL


def test_trace_formulas_reproduce_the_arm_closed_forms(any_robot):
    """The trace formulas' arm block equals M_r, and their arm-only velocity terms equal C_r1 (corrected)."""
    p = any_robot.params
    for qv, qr, phi0, qdot, _ in pinocchio_states(any_robot, 5, seed=25):
        kin = ap.link_kinematics(p, qv, qr, phi0)
        assert max_abs(ap.link_mass_matrix(kin)[4:, 4:] - ap.M_r(p, qr)) < TOL
        arm_only = np.concatenate((np.zeros(4), qdot[4:]))
        assert max_abs(ap.link_velocity_terms(kin, arm_only)[4:] - ap.C_r1(p, qr, qdot[4:])) < TOL
        # the pieces C_r1 + C_r2 and C_v2 add up to the complete trace-formula velocity terms
        full = ap.link_velocity_terms(kin, qdot)
        assert max_abs(full[4:] - ap.C_r1(p, qr, qdot[4:]) - ap.C_r2(kin, qdot[:4], qdot[4:])) < TOL
        assert max_abs(full[:4] - ap.C_v2(kin, qdot[:4], qdot[4:])) < TOL


@pytest.mark.parametrize("printed", [False, True])
def test_transform_derivatives_are_finite_differences(printed):
    """The closed-form dT_h/dq and d2T_h/dq dq equal central differences of T_h; also for the printed T_v
    (heading turned the other way, no arm base), whose derivatives the printed terms are built from."""
    p = OTHER_PARAMS["offset_com"]
    rng = np.random.default_rng(26)
    qv, qr, phi0, _ = paper_state(p, rng)
    q = np.concatenate((qv, qr))
    kin = ap.link_kinematics(p, qv, qr, phi0, printed=printed)
    h = 1e-4

    def T(x: np.ndarray) -> np.ndarray:
        return ap.link_kinematics(p, x[:4], x[4:], phi0, printed=printed).T

    eye = np.eye(6)
    for a in range(6):
        fd = (T(q + h * eye[a]) - T(q - h * eye[a])) / (2 * h)
        assert max_abs(fd - kin.dT[:, a]) < 1e-7  # truncation h^2/6 |T'''| ~ 2e-9: entries of T''' are O(1 m)
        for b in range(6):
            fd2 = (T(q + h * eye[a] + h * eye[b]) - T(q + h * eye[a] - h * eye[b])
                   - T(q - h * eye[a] + h * eye[b]) + T(q - h * eye[a] - h * eye[b])) / (4 * h * h)
            assert max_abs(fd2 - kin.d2T[:, a, b]) < 1e-6


def test_transforms_are_pinocchio_link_placements(any_robot):
    """Corrected T_v is the arm base's placement, T_1 the elbow's, T_2 the end point's (in-plane parts)."""
    p, model = any_robot.params, any_robot.model
    data = model.createData()
    j1, j2 = (model.getJointId(n) for n in any_robot.arm_joints)
    for qv, qr, phi0, _, coords in pinocchio_states(any_robot, 5, seed=27):
        pin.framesForwardKinematics(model, data, any_robot.configuration(*coords))
        kin = ap.link_kinematics(p, qv, qr, phi0)
        base = data.oMi[model.parents[j1]] * model.jointPlacements[j1]  # joint 1's frame at theta1 = 0
        elbow = data.oMi[j1] * model.jointPlacements[j2]  # joint 2's frame at theta2 = 0
        for T, placement in ((ap.T_v(p, qv, phi0), base), (kin.T[0], elbow), (kin.T[1], data.oMf[any_robot.frame_end])):
            assert max_abs(T[:2, :2] - placement.rotation[:2, :2]) < TOL
            assert max_abs(T[:2, 3] - placement.translation[:2]) < TOL


def test_pseudo_inertias_are_the_rods(any_robot):
    """J_1, J_2 (as printed) are the rods' integrals of r r^T dm, with Pinocchio's masses and centres of mass."""
    p, model = any_robot.params, any_robot.model
    data = model.createData()
    nodes, weights = np.polynomial.legendre.leggauss(8)
    for J, m, length in ((ap.J_1(p), p.m1, p.l1), (ap.J_2(p), p.m2, p.l2)):
        x = -0.5 * length * (nodes + 1.0)  # the rod on [-l, 0]
        r = np.stack((x, 0 * x, 0 * x, 1 + 0 * x))
        integral = (r * (0.5 * m * weights)) @ r.T  # dm = (m / l) dx, dx = (l / 2) d(node)
        assert max_abs(J - integral) < 1e-12
    qv, qr, phi0, _, coords = next(pinocchio_states(any_robot, 1, seed=28))
    pin.forwardKinematics(model, data, any_robot.configuration(*coords))
    kin = ap.link_kinematics(p, qv, qr, phi0)
    for h, name in enumerate(any_robot.arm_joints):
        jid = model.getJointId(name)
        com_world = data.oMi[jid].act(model.inertias[jid].lever)
        J = kin.J[h]
        assert J[3, 3] == pytest.approx(model.inertias[jid].mass, rel=1e-14)
        assert max_abs((kin.T[h] @ J[:, 3] / J[3, 3])[:2] - com_world[:2]) < TOL
        # polar moment about the centre of mass: int (x^2 + y^2) dm - m |com|^2 = Pinocchio's izz
        com = J[:3, 3] / J[3, 3]
        izz = J[0, 0] + J[1, 1] - J[3, 3] * (com[0] ** 2 + com[1] ** 2)
        assert izz == pytest.approx(model.inertias[jid].inertia[2, 2], rel=1e-10)


def test_constraints_A_and_S_as_printed(any_robot):
    """Eq. (4)'s A and eq. (5)'s S (as printed) satisfy A S = 0 and S eta gives the platform's rates."""
    p = any_robot.params
    for coords, _, zeta in random_states(any_robot, 5, seed=29):
        qv, _, phi0 = ap.split_coordinates(p, coords)
        s = ap.S(p, qv, phi0)
        assert max_abs(ap.A(p, qv, phi0) @ s) < 1e-15
        rates = any_robot.coordinate_rates(coords, zeta)
        assert max_abs(s @ zeta[:2] - rates[[0, 1, 3, 4]]) < 1e-14
        assert max_abs(ap.S(p, qv, phi0).T @ ap.E_v() - np.eye(2)) == 0.0


def test_platform_mass_m_is_mc_plus_two_wheels(any_robot):
    """``m`` of M_v1 (undefined in the paper) is mc + 2 mw: Pinocchio's x0-x0 inertia minus the arm's M_v2."""
    p = any_robot.params
    qv, qr, phi0, qdot, coords = next(pinocchio_states(any_robot, 1, seed=30))
    M, _ = pinocchio_paper_terms(any_robot, coords, qdot)
    arm = ap.M_v2(ap.link_kinematics(p, qv, qr, phi0))
    assert M[0, 0] - arm[0, 0] == pytest.approx(p.mc + 2 * p.mw, rel=1e-13)
    assert arm[0, 0] == pytest.approx(p.m1 + p.m2, rel=1e-13)


# --------------------------------------------------------------------------- misprints
def test_printed_M_r_holds_only_for_equal_links_and_is_asymmetric():
    """Printed M_r: (1,2) lacks 1/2 (asymmetric); other entries right only for l1 = l2, wrong for l1 != l2."""
    rng = np.random.default_rng(31)
    for p in (SPECIAL["equal_links"], OTHER_PARAMS["offset_com"]):
        robot = MobileManipulator.paper(p)
        qv, qr, phi0, qdot = paper_state(p, rng)
        M, _ = pinocchio_paper_terms(robot, coords7(p, qv, qr, phi0), qdot)
        gap = ap.M_r(p, qr, printed=True) - M[4:, 4:]
        # printed m2 l2^2 cos(theta2) against m2 l1 l2 cos(theta2) / 2
        assert gap[0, 1] == pytest.approx(p.m2 * (p.l2**2 - 0.5 * p.l1 * p.l2) * math.cos(qr[1]), abs=1e-12)
        assert abs(gap[0, 1]) > MARGIN
        others = (gap[0, 0], gap[1, 0], gap[1, 1])
        if p.l1 == p.l2:
            assert max(abs(g) for g in others) < TOL
        else:
            assert abs(gap[0, 0]) > MARGIN and abs(gap[1, 0]) > MARGIN


def test_printed_C_r1_has_squared_rates_and_l2_squared():
    """Printed C_r1 differs from Pinocchio's arm-only velocity terms; it holds for l1 = l2 with dtheta1 = 0."""
    cases = {"table1": OTHER_PARAMS["table1"], "offset_com": OTHER_PARAMS["offset_com"]}
    for name, p in cases.items():
        robot = MobileManipulator.paper(p)
        qv, qr, phi0 = np.array([0.3, -0.2, 0.4, 0.1]), np.array([0.5, 1.1]), 0.2
        for rates, should_agree in (((1.3, -0.7), False), ((0.0, -0.9), p.l1 == p.l2)):
            qdot = np.concatenate((np.zeros(4), rates))
            _, C = pinocchio_paper_terms(robot, coords7(p, qv, qr, phi0), qdot)
            gap = max_abs(ap.C_r1(p, qr, qdot[4:], printed=True) - C[4:])
            assert max_abs(ap.C_r1(p, qr, qdot[4:]) - C[4:]) < TOL
            assert (gap < TOL) if should_agree else (gap > MARGIN), (name, rates, gap)


def test_printed_M_v1_yaw_inertia_and_sign():
    """Printed M_v1: 'Ic^2' is not I c^2 (I = Ic + 2 mw b^2 + 2 Im); its (2,4) sign is wrong, visible for d > 0 only."""
    rng = np.random.default_rng(32)
    for name in ("table1", "offset_com"):
        p = OTHER_PARAMS[name]
        robot = MobileManipulator.paper(p)
        qv, qr, phi0, qdot = paper_state(p, rng)
        M, _ = pinocchio_paper_terms(robot, coords7(p, qv, qr, phi0), qdot)
        platform = M[:4, :4] - ap.M_v2(ap.link_kinematics(p, qv, qr, phi0))
        printed = ap.M_v1(p, qv, phi0, printed=True)
        lagrangian = lagrangian_terms(p, np.concatenate((qv, qr)), qdot, phi0)[0][:4, :4]
        assert max_abs(lagrangian - M[:4, :4]) < TOL  # the third computation sides with Pinocchio
        assert abs(printed[2, 2] - platform[2, 2]) > 1.0
        # reading the print as Ic c^2 instead still misses the wheels' 2 (mw b^2 + Im) c^2
        missing = 2 * (p.mw * p.b**2 + p.Im) * p.c**2
        assert platform[2, 2] - (p.Ic * p.c**2 + p.Iw) == pytest.approx(missing, rel=1e-12)
        assert missing > MARGIN
        phi = ap.heading(p, qv, phi0)
        assert printed[1, 3] - platform[1, 3] == pytest.approx(2 * p.mc * p.c * p.d * math.cos(phi), abs=1e-12)
        if p.d == 0:
            assert abs(printed[1, 3] - platform[1, 3]) < TOL
        else:
            assert abs(printed[1, 3] - platform[1, 3]) > MARGIN
            assert abs(printed[1, 3] - printed[3, 1]) > MARGIN  # the print is not symmetric


def test_printed_T_v_is_transposed_and_lacks_the_arm_base():
    """Printed T_v rotates by -phi and ignores (xb, yb): wrong in general, right at phi = 0 with xb = yb = 0."""
    rng = np.random.default_rng(33)
    for name, p in (("table1", OTHER_PARAMS["table1"]), ("no_base_offset", SPECIAL["no_base_offset"])):
        robot = MobileManipulator.paper(p)
        data = robot.model.createData()
        jid = robot.model.getJointId(robot.arm_joints[0])
        qv, qr, phi0, _ = paper_state(p, rng)
        for phi_target, should_agree in ((0.9, False), (0.0, p.xb == p.yb == 0.0)):
            phi0_here = phi_target - p.c * (qv[2] - qv[3])
            pin.forwardKinematics(robot.model, data, robot.configuration(*coords7(p, qv, qr, phi0_here)))
            printed = ap.T_v(p, qv, phi0_here, printed=True)
            base = data.oMi[robot.model.parents[jid]] * robot.model.jointPlacements[jid]
            gap = max(max_abs(printed[:2, :2] - base.rotation[:2, :2]), max_abs(printed[:2, 3] - base.translation[:2]))
            assert (gap < TOL) if should_agree else (gap > MARGIN), (name, phi_target, gap)
            assert max_abs(printed[:2, :2] - base.rotation[:2, :2].T) < TOL  # exactly the transpose


def test_printed_T_v_spoils_the_coupling_R_r(robot):
    """R_r from the printed T_v differs from Pinocchio's arm-platform inertia (the heading turns the wrong way)."""
    p = robot.params
    qv, qr, phi0, qdot, coords = next(pinocchio_states(robot, 1, seed=34))
    M, _ = pinocchio_paper_terms(robot, coords, qdot)
    assert max_abs(ap.R_r(ap.link_kinematics(p, qv, qr, phi0, printed=True)) - M[4:, :4]) > MARGIN


def test_printed_C_r2_loses_the_turning_term(any_robot):
    """Printed C_r2 (second sum over k = 1..n) misses the phidot^2 term: wrong when turning, right when not."""
    p = any_robot.params
    for qv, qr, phi0, qdot, coords in pinocchio_states(any_robot, 3, seed=35):
        for turning in (True, False):
            rates = qdot.copy()
            rates[3] = rates[2] - (1.0 / p.c if turning else 0.0)  # phidot = 1 rad/s, or 0
            _, C = pinocchio_paper_terms(any_robot, coords, rates)
            kin = ap.link_kinematics(p, qv, qr, phi0)
            pinocchio_c_r2 = C[4:] - ap.C_r1(p, qr, rates[4:])
            gap = max_abs(ap.C_r2(kin, rates[:4], rates[4:], printed=True) - pinocchio_c_r2)
            assert (gap > MARGIN) if turning else (gap < TOL), (turning, gap)


def test_printed_C_v2_lacks_the_platform_platform_term(any_robot):
    """Printed C_v2 misses the arm's centrifugal force on the platform: wrong when turning, right when not."""
    p = any_robot.params
    for qv, qr, phi0, qdot, coords in pinocchio_states(any_robot, 3, seed=36):
        for turning in (True, False):
            rates = qdot.copy()
            rates[3] = rates[2] - (1.0 / p.c if turning else 0.0)  # phidot = 1 rad/s, or 0
            _, C = pinocchio_paper_terms(any_robot, coords, rates)
            kin = ap.link_kinematics(p, qv, qr, phi0)
            pinocchio_c_v2 = C[:4] - ap.C_v1(p, qv, rates[:4], phi0)
            gap = max_abs(ap.C_v2(kin, rates[:4], rates[4:], printed=True) - pinocchio_c_v2)
            assert (gap > MARGIN) if turning else (gap < TOL), (turning, gap)


def test_printed_Phi_holds_only_for_c_equal_one():
    """Printed Phi_11..Phi_22 differ from Pinocchio's Phi by a misplaced factor ``c``; they agree
    only when c = r / (2 b) = 1."""
    for name, p in (("table1", OTHER_PARAMS["table1"]), ("unit_c", SPECIAL["unit_c"])):
        robot = MobileManipulator.paper(p)
        for coords, q, zeta in random_states(robot, 3, seed=37):
            qv, qr, phi0 = ap.split_coordinates(p, coords)
            diff = ap.Phi(p, qv, qr, phi0, printed=True) - robot.outputs(q, zeta).Phi
            gap = max_abs(diff)
            assert (gap < TOL) if p.c == 1.0 else (gap > MARGIN), (name, gap)
            # the misprint: the factor c that multiplies each whole entry is printed on b alone
            # (``c b``) and missing on the ``l_x`` terms, so each entry is off by (c - 1) times
            # ``c b cos(phi) +- l_x sin(phi)`` (top row) or ``c b sin(phi) -+ l_x cos(phi)`` (bottom)
            phi, lx = ap.heading(p, qv, phi0), ap.reference_point(p)[0]
            cb, cp, sp = p.c * p.b, math.cos(phi), math.sin(phi)
            typo = (p.c - 1.0) * np.array([[cb * cp + lx * sp, cb * cp - lx * sp],
                                           [cb * sp - lx * cp, cb * sp + lx * cp]])
            assert max_abs(diff[:2, :2] - typo) < TOL and max_abs(diff[2:]) < TOL and max_abs(diff[:, 2:]) < TOL


def test_reference_point_uses_the_arm_base_x(any_robot):
    """P_r is the end point at maximum manipulability (theta2 = 90 deg, level with the base): l_x needs x_b."""
    p = any_robot.params
    theta1 = -math.atan2(p.l2, p.l1)
    coords = np.array([0.3, -0.4, 0.7, 0.0, 0.0, theta1, math.pi / 2])
    data = any_robot.model.createData()
    pin.framesForwardKinematics(any_robot.model, data, any_robot.configuration(*coords))
    oMp0 = data.oMf[any_robot.frame_p0]
    end_in_platform = oMp0.actInv(data.oMf[any_robot.frame_end].translation)[:2]
    assert max_abs(end_in_platform - np.array(ap.reference_point(p))) < TOL
    manipulability = [p.l1 * p.l2 * abs(math.sin(t)) for t in np.linspace(-math.pi, math.pi, 721)]
    assert max(manipulability) == pytest.approx(p.l1 * p.l2 * abs(math.sin(math.pi / 2)), rel=1e-12)
    gap = abs(ap.reference_point(p, printed=True)[0] - end_in_platform[0])
    assert gap == pytest.approx(abs(p.xb), abs=1e-12) and gap > MARGIN


def test_paper_D_arm_block_takes_a_platform_frame_force(any_robot):
    """Block-diagonal D: platform block S^T E_v J_v^T, arm block J_r^T R(phi)^T; J_r^T alone holds at phi = 0."""
    p = any_robot.params
    for coords, q, zeta in random_states(any_robot, 5, seed=38):
        qv, qr, phi0 = ap.split_coordinates(p, coords)
        D_pin = block_diagonal_disturbance(any_robot.reduced_dynamics(q, zeta).D)
        D_paper = ap.paper_disturbance_matrix(p, qv, qr, phi0)
        rot = np.eye(4)
        rot[2:, 2:] = [[math.cos(coords[2]), -math.sin(coords[2])], [math.sin(coords[2]), math.cos(coords[2])]]
        assert max_abs(D_paper @ rot.T - D_pin) < TOL  # F_r rotated into Sigma_v first
        assert max_abs(D_paper - D_pin) > MARGIN  # read with a world-frame F_r
    coords = np.array([0.2, 0.1, 0.0, 0.0, 0.0, 0.4, -0.8])
    q = any_robot.configuration(*coords)
    qv, qr, phi0 = ap.split_coordinates(p, coords)
    D_pin = block_diagonal_disturbance(any_robot.reduced_dynamics(q, np.zeros(4)).D)
    assert max_abs(ap.paper_disturbance_matrix(p, qv, qr, phi0) - D_pin) < TOL


def test_end_point_force_enters_the_arm_equation(robot):
    """The end-point force reaches the arm rows through J_r^T (eq. 1), not the platform rows as eq. (3) prints."""
    p = robot.params
    coords, q, zeta = next(random_states(robot, 1, seed=39))
    qv, qr, phi0 = ap.split_coordinates(p, coords)
    D = robot.reduced_dynamics(q, zeta).D
    cp, sp = math.cos(coords[2]), math.sin(coords[2])
    world_to_platform = np.array([[cp, sp], [-sp, cp]])
    jrt = ap.J_r(p, qr).T @ world_to_platform
    assert max_abs(D[2:, 2:] - jrt) < TOL
    assert max_abs(D[:2, 2:] - jrt) > MARGIN
    assert max_abs(D[:2, 2:] - ap.disturbance_matrix(p, qv, qr, phi0)[:2, 2:]) < TOL


def test_stated_initial_end_point_disagrees_with_the_initial_configuration(robot):
    """At Simulation I's initial configuration the end point is not at the stated (0.6, 0)."""
    coords = np.array(SIMULATION_I.initial_coordinates)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.configuration(*coords))
    end = data.oMf[robot.frame_end].translation[:2]
    qv, qr, phi0 = ap.split_coordinates(robot.params, coords)
    assert max_abs(end - ap.end_point_world(robot.params, qv, qr, phi0)) < TOL
    assert np.linalg.norm(end - np.array(SIMULATION_I.line_start)) > 0.3


def test_printed_model_is_far_from_pinocchio(robot):
    """Assembled wholly from the printed Appendix, P and xi differ from Pinocchio's."""
    coords, q, zeta = next(random_states(robot, 1, seed=40))
    rd = robot.reduced_dynamics(q, zeta)
    printed = ap.reduced_model(robot.params, coords, zeta, printed=True)
    assert max_abs(printed.P - rd.P) > MARGIN
    assert max_abs(printed.xi - rd.xi) > MARGIN



def test_the_link_transforms_chain_to_the_two_link_arms_tip():
    """``A_1^0 A_2^1`` carries the arm base's origin to the tip of link 2: at
    ``(l1 cos t1 + l2 cos(t1 + t2), l1 sin t1 + l2 sin(t1 + t2))``, turned by ``t1 + t2``."""
    p = PaperParams(l1=0.5, l2=0.3)
    t1, t2 = 0.4, -1.1
    tip = ap.A_1_0(p, t1) @ ap.A_2_1(p, t2)
    want = (0.5 * math.cos(t1) + 0.3 * math.cos(t1 + t2), 0.5 * math.sin(t1) + 0.3 * math.sin(t1 + t2))
    assert abs(tip[0, 3] - want[0]) < 1e-12 and abs(tip[1, 3] - want[1]) < 1e-12
    assert abs(tip[0, 0] - math.cos(t1 + t2)) < 1e-12 and abs(tip[1, 0] - math.sin(t1 + t2)) < 1e-12
    # link 2 alone moves its end by l2 along its own turned axis
    end2 = ap.A_2_1(p, t2) @ np.array([0.0, 0.0, 0.0, 1.0])
    assert abs(end2[0] - 0.3 * math.cos(t2)) < 1e-12 and abs(end2[1] - 0.3 * math.sin(t2)) < 1e-12


def test_without_a_heading_offset_every_appendix_function_starts_the_heading_at_zero():
    """``phi0`` omitted is ``phi0 = 0`` (section II.A: ``phi = c (theta_r - theta_l)``) wherever it is taken."""
    p = PaperParams()
    rng = np.random.default_rng(5)
    qv, qr, _, qdot = paper_state(p, rng)
    assert ap.heading(p, qv) == pytest.approx(p.c * (qv[2] - qv[3]), abs=1e-15)
    args = {"p": p, "qv": qv, "qr": qr, "eta": qdot[2:4], "qdot_r": qdot[4:], "qdot_v": qdot[:4]}
    checked, turned = [], []
    for name in ap.__all__:
        f = getattr(ap, name)
        if not callable(f) or "phi0" not in inspect.signature(f).parameters:
            continue
        params = [q for q in inspect.signature(f).parameters if q not in ("phi0", "printed")]
        given = [args[q] for q in params]

        def value(f=f, given=given, **kw):
            out = f(*given, **kw)
            parts = dataclasses.astuple(out) if dataclasses.is_dataclass(out) else (out,)
            return np.concatenate([np.ravel(np.asarray(v, dtype=float)) for v in parts])

        assert np.array_equal(value(), value(phi0=0.0)), name
        checked.append(name)
        if not np.allclose(value(), value(phi0=0.7)):
            turned.append(name)
    assert {"heading", "M_v1", "C_v1", "T_v", "S", "Phi", "outputs_y", "disturbance_matrix"} <= set(checked)
    # the ones that turn with the platform (a mass matrix in the wheel coordinates does not)
    assert {"heading", "A", "S", "J_v", "T_v", "Phi", "end_point_world", "outputs_y"} <= set(turned)
