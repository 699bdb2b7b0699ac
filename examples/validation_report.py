"""Validation report: every number quoted in docs/validation.md and docs/appendix-errata.md.

Three layers, each an independent computation set against Pinocchio's reduced model:

1. the seed paper's Appendix (mm_pin.appendix, no Pinocchio inside), corrected and as
   printed, plus a first-principles Lagrangian (complex-step derivatives);
2. Pinocchio's own KKT constrained forward dynamics on all velocity coordinates,
   integrated on the Lie group, against the reduced model integrated with DOP853;
3. physical invariants at random states and parameters: P symmetric positive definite,
   power balance, Phi and Phidot_zeta against finite differences of y.

Run:  python examples/validation_report.py [--quick] [--headless]
Exit status 1 if any check misses its threshold. The script prints text only, so
--headless changes nothing; the test suite passes it to every example.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from mm_pin import MobileManipulator, PaperParams, block_diagonal_disturbance
from mm_pin import appendix as ap
from mm_pin.scenario import SIMULATION_I

# --------------------------------------------------------------------------- constants
PARAMS = {  # the test suite's parameter sets (tests/conftest.py) and the special cases of the errata
    "table1": PaperParams(),
    "offset_com": PaperParams(d=0.12, l1=0.5, l2=0.3, m1=3.0, m2=2.0, xb=0.08, yb=0.05),
    "small": PaperParams(r=0.05, b=0.2, l1=0.25, l2=0.35, mc=30.0, Ic=1.5, mw=1.0, Im=0.02, Iw=0.004,
                         d=0.05, xb=-0.05, yb=0.02),
    "equal_links": PaperParams(l1=0.45, l2=0.45, m1=3.0, m2=2.5, d=0.08, xb=0.06, yb=0.03),
    "no_base_offset": PaperParams(xb=0.0, yb=0.0),
    "unit_c": PaperParams(r=0.3, b=0.15),
}
N_STATES = 100  # random states per parameter set (--quick: 10)
N_RANDOM_PARAMS = 30  # random parameter sets for the invariants (--quick: 5)
SEED = 2024
TOL_EXACT = 1e-9  # two exact computations agree to this
MARGIN = 1e-3  # a printed form "differs" when it is off by more than this
KKT_T_END = 2.0  # [s]
KKT_PULSE = (0.5, 1.0)  # disturbance window [s]
KKT_W_PEAK = np.array([30.0, -20.0, 10.0, 15.0])  # [N], world frame
KKT_STEPS = 800  # RK4 steps over KKT_T_END, then twice as many
KKT_SAMPLE = 0.1  # comparison period [s]
KKT_INITIAL = np.array([0.1, -0.15, 0.3, 0.0, 0.0, math.radians(45.0), math.radians(-15.0)])
KKT_ZETA0 = np.array([0.5, -0.3, 0.4, -0.2])  # [rad/s]
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

FAILURES: list[str] = []


def report(label: str, value: float, limit: float | None = None, above: bool = False) -> None:
    """Print one number; with ``limit``, check ``value < limit`` (or ``> limit`` if ``above``)."""
    if limit is None:
        print(f"  {label:<72} {value:10.3e}")
        return
    ok = value > limit if above else value < limit
    print(f"  {label:<72} {value:10.3e}  ({'>' if above else '<'} {limit:.0e}: {'ok' if ok else 'FAIL'})")
    if not ok:
        FAILURES.append(label)


def random_state(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Random library coordinates and ``zeta`` (as in the test suite)."""
    return np.concatenate((rng.uniform(-2, 2, 2), rng.uniform(-np.pi, np.pi, 5))), rng.normal(scale=2.0, size=4)


def paper_terms(robot: MobileManipulator, coords: np.ndarray, qdot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pinocchio's M (6 x 6) and C (6,) of eqs. (1)-(2) in the paper's coordinates, ``v = G qdot``."""
    model, data = robot.model, robot.model.createData()
    root = model.joints[model.getJointId("root_joint")].idx_v
    phi, c = coords[2], robot.c
    G = np.zeros((model.nv, 6))
    G[root, :2], G[root + 1, :2] = [math.cos(phi), math.sin(phi)], [-math.sin(phi), math.cos(phi)]
    G[root + 2, 2:4] = [c, -c]
    for k, name in enumerate(robot.wheel_joints + robot.arm_joints):
        G[model.joints[model.getJointId(name)].idx_v, 2 + k] = robot.signs[k]
    gdot = np.zeros(model.nv)
    rate = c * (qdot[2] - qdot[3])
    gdot[root] = rate * (-math.sin(phi) * qdot[0] + math.cos(phi) * qdot[1])
    gdot[root + 1] = rate * (-math.cos(phi) * qdot[0] - math.sin(phi) * qdot[1])
    q = robot.configuration(*coords)
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    h = pin.nonLinearEffects(model, data, q, G @ qdot) - pin.computeGeneralizedGravity(model, data, q)
    return G.T @ M @ G, G.T @ (h + M @ gdot)


def paper_state(p: PaperParams, rng: np.random.Generator):
    """Random ``(q_v, q_r, phi0, qdot, coords)`` with unconstrained rates over the six paper coordinates."""
    qv = np.concatenate((rng.uniform(-2, 2, 2), rng.uniform(-np.pi, np.pi, 2)))
    qr, phi0, qdot = rng.uniform(-np.pi, np.pi, 2), float(rng.uniform(-np.pi, np.pi)), rng.normal(scale=2.0, size=6)
    coords = np.array([qv[0], qv[1], ap.heading(p, qv, phi0), qv[2], qv[3], qr[0], qr[1]])
    return qv, qr, phi0, qdot, coords


def kinetic_energy(p: PaperParams, q: np.ndarray, qdot: np.ndarray, phi0: float) -> complex:
    """First-principles kinetic energy (platform, wheels, rods); complex-safe for complex-step derivatives."""
    phi, w = phi0 + p.c * (q[2] - q[3]), p.c * (qdot[2] - qdot[3])
    e, n = np.array([np.cos(phi), np.sin(phi)]), np.array([-np.sin(phi), np.cos(phi)])
    sq = lambda x: x[0] * x[0] + x[1] * x[1]  # noqa: E731
    v0 = qdot[:2]
    energy = 0.5 * p.mc * sq(v0 + p.d * w * n) + 0.5 * (p.Ic - p.mc * p.d**2) * w**2
    energy += sum(0.5 * p.mw * sq(v0 + s * p.b * w * e) + 0.5 * p.Im * w**2 for s in (1.0, -1.0))
    energy += 0.5 * p.Iw * (qdot[2] ** 2 + qdot[3] ** 2)
    vb = v0 + w * (p.xb * n - p.yb * e)
    a1, a2, w1, w2 = phi + q[4], phi + q[4] + q[5], w + qdot[4], w + qdot[4] + qdot[5]
    u1, u2 = np.array([-np.sin(a1), np.cos(a1)]), np.array([-np.sin(a2), np.cos(a2)])
    energy += 0.5 * p.m1 * sq(vb + 0.5 * p.l1 * w1 * u1) + p.m1 * p.l1**2 / 24 * w1**2
    energy += 0.5 * p.m2 * sq(vb + p.l1 * w1 * u1 + 0.5 * p.l2 * w2 * u2) + p.m2 * p.l2**2 / 24 * w2**2
    return energy


def lagrangian_terms(p: PaperParams, q: np.ndarray, qdot: np.ndarray, phi0: float) -> tuple[np.ndarray, np.ndarray]:
    """M by polarisation, C = Mdot qdot - dT/dq with dM/dq by complex step."""
    eye = np.eye(6)

    def mass(x: np.ndarray) -> np.ndarray:
        t = [kinetic_energy(p, x, eye[a], phi0) for a in range(6)]
        return np.array([[2 * t[a] if a == b else kinetic_energy(p, x, eye[a] + eye[b], phi0) - t[a] - t[b]
                          for b in range(6)] for a in range(6)])

    dM = np.array([mass(q + 1e-30j * eye[k]).imag / 1e-30 for k in range(6)])
    C = np.einsum("kab,k,b->a", dM, qdot, qdot) - 0.5 * np.einsum("kab,a,b->k", dM, qdot, qdot)
    return mass(q).real, C


def worst(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(np.asarray(a) - np.asarray(b)).max())


# --------------------------------------------------------------------------- layer 1: the Appendix
def appendix_agreement(n_states: int) -> None:
    """Corrected Appendix and Lagrangian against Pinocchio."""
    print("\n[1] Corrected Appendix (mm_pin.appendix) against Pinocchio, max abs difference")
    for name in ("table1", "offset_com", "small"):
        p = PARAMS[name]
        robot = MobileManipulator.paper(p)
        rng = np.random.default_rng(SEED)
        gaps: dict[str, float] = {}
        for _ in range(n_states):
            coords, zeta = random_state(rng)
            q = robot.configuration(*coords)
            rd, out, am = robot.reduced_dynamics(q, zeta), robot.outputs(q, zeta), ap.reduced_model(p, coords, zeta)
            for key, x, y in (("P", rd.P, am.P), ("xi", rd.xi, am.xi), ("Q", rd.Q, am.Q), ("D", rd.D, am.D),
                              ("y", out.y, am.y), ("Phi", out.Phi, am.Phi), ("Phidot_zeta", out.Phidot_zeta,
                                                                            am.Phidot_zeta)):
                gaps[key] = max(gaps.get(key, 0.0), worst(x, y))
        for key, value in gaps.items():
            report(f"{name}: |{key}_pin - {key}_appendix|", value, TOL_EXACT)
        rng = np.random.default_rng(SEED + 1)
        unreduced = lagr = 0.0
        for k in range(n_states):
            qv, qr, phi0, qdot, coords = paper_state(p, rng)
            M, C = paper_terms(robot, coords, qdot)
            kin = ap.link_kinematics(p, qv, qr, phi0)
            mine = np.block([[ap.M_v1(p, qv, phi0) + ap.M_v2(kin), ap.R_v(kin)], [ap.R_r(kin), ap.M_r(p, qr)]])
            cv = ap.C_v1(p, qv, qdot[:4], phi0) + ap.C_v2(kin, qdot[:4], qdot[4:])
            cr = ap.C_r1(p, qr, qdot[4:]) + ap.C_r2(kin, qdot[:4], qdot[4:])
            unreduced = max(unreduced, worst(M, mine), worst(C, np.concatenate((cv, cr))))
            if k < max(3, n_states // 10):
                ML, CL = lagrangian_terms(p, np.concatenate((qv, qr)), qdot, phi0)
                lagr = max(lagr, worst(M, ML), worst(C, CL))
        report(f"{name}: unreduced M_v, R_r, R_v, M_r, C_v, C_r (eqs. 1-2)", unreduced, TOL_EXACT)
        report(f"{name}: first-principles Lagrangian M, C against Pinocchio", lagr, TOL_EXACT)


# --------------------------------------------------------------------------- layer 1b: the errata
def _printed_gap(name: str, n_states: int, term) -> float:
    """Largest ``term(p, robot, state)`` over random states of parameter set ``name``."""
    p = PARAMS[name]
    robot = MobileManipulator.paper(p)
    rng = np.random.default_rng(SEED + 2)
    return max(term(p, robot, paper_state(p, rng)) for _ in range(n_states))


def _m_r(entries):
    def term(p, robot, state):
        qv, qr, phi0, qdot, coords = state
        gap = ap.M_r(p, qr, printed=True) - paper_terms(robot, coords, qdot)[0][4:, 4:]
        return max(abs(gap[i, j]) for i, j in entries)
    return term


def _c_r1(cross_zero: bool):
    def term(p, robot, state):
        qv, qr, phi0, qdot, coords = state
        rates = np.concatenate((np.zeros(4), [0.0 if cross_zero else qdot[4], qdot[5]]))
        return worst(ap.C_r1(p, qr, rates[4:], printed=True), paper_terms(robot, coords, rates)[1][4:])
    return term


def _m_v1(i: int, j: int):
    def term(p, robot, state):
        qv, qr, phi0, qdot, coords = state
        platform = paper_terms(robot, coords, qdot)[0][:4, :4] - ap.M_v2(ap.link_kinematics(p, qv, qr, phi0))
        return abs(ap.M_v1(p, qv, phi0, printed=True)[i, j] - platform[i, j])
    return term


def _t_v(phi_zero: bool):
    def term(p, robot, state):
        qv, qr, phi0, qdot, coords = state
        if phi_zero:
            phi0 = -p.c * (qv[2] - qv[3])
            coords = coords.copy()
            coords[2] = 0.0
        data = robot.model.createData()
        pin.forwardKinematics(robot.model, data, robot.configuration(*coords))
        jid = robot.model.getJointId(robot.arm_joints[0])
        base = data.oMi[robot.model.parents[jid]] * robot.model.jointPlacements[jid]
        T = ap.T_v(p, qv, phi0, printed=True)
        return max(worst(T[:2, :2], base.rotation[:2, :2]), worst(T[:2, 3], base.translation[:2]))
    return term


def _r_r(p, robot, state):
    qv, qr, phi0, qdot, coords = state
    return worst(ap.R_r(ap.link_kinematics(p, qv, qr, phi0, printed=True)), paper_terms(robot, coords, qdot)[0][4:, :4])


def _turning(which: str, turning: bool):
    def term(p, robot, state):
        qv, qr, phi0, qdot, coords = state
        rates = qdot.copy()
        rates[3] = rates[2] - (1.0 / p.c if turning else 0.0)  # phidot = 1 rad/s, or 0
        C = paper_terms(robot, coords, rates)[1]
        kin = ap.link_kinematics(p, qv, qr, phi0)
        if which == "C_r2":
            return worst(ap.C_r2(kin, rates[:4], rates[4:], printed=True), C[4:] - ap.C_r1(p, qr, rates[4:]))
        return worst(ap.C_v2(kin, rates[:4], rates[4:], printed=True), C[:4] - ap.C_v1(p, qv, rates[:4], phi0))
    return term


def _phi(p, robot, state):
    qv, qr, phi0, qdot, coords = state
    q = robot.configuration(*coords)
    return worst(ap.Phi(p, qv, qr, phi0, printed=True), robot.outputs(q, np.zeros(4)).Phi)


def _d_world(p, robot, state):
    qv, qr, phi0, qdot, coords = state
    D = block_diagonal_disturbance(robot.reduced_dynamics(robot.configuration(*coords), np.zeros(4)).D)
    return worst(ap.paper_disturbance_matrix(p, qv, qr, phi0), D)


def _d_coupling(p, robot, state):
    qv, qr, phi0, qdot, coords = state
    return float(np.abs(robot.reduced_dynamics(robot.configuration(*coords), np.zeros(4)).D[:2, 2:]).max())


def _whole(field: str):
    def term(p, robot, state):
        qv, qr, phi0, qdot, coords = state
        zeta = qdot[2:]
        rd = robot.reduced_dynamics(robot.configuration(*coords), zeta)
        return worst(getattr(ap.reduced_model(p, coords, zeta, printed=True), field), getattr(rd, field))
    return term


def errata(n_states: int) -> None:
    """Printed forms against Pinocchio: the gap in general and in the special case where the print holds."""
    print("\n[1b] Appendix as printed against Pinocchio, max abs difference (docs/appendix-errata.md)")
    rows = [
        ("M_r(1,2) printed, l1 = l2 (Table I)", "table1", _m_r([(0, 1)]), MARGIN, True),
        ("M_r(1,1), (2,1), (2,2) printed, l1 = l2 (Table I)", "table1", _m_r([(0, 0), (1, 0), (1, 1)]), TOL_EXACT,
         False),
        ("M_r(1,1), (2,1) printed, l1 != l2 (offset_com)", "offset_com", _m_r([(0, 0), (1, 0)]), MARGIN, True),
        ("C_r1 printed, Table I", "table1", _c_r1(False), MARGIN, True),
        ("C_r1 printed, Table I, dtheta1 = 0", "table1", _c_r1(True), TOL_EXACT, False),
        ("C_r1 printed, l1 != l2 (offset_com), dtheta1 = 0", "offset_com", _c_r1(True), MARGIN, True),
        ("M_v1(3,3) printed 'Ic^2 + Iw', Table I", "table1", _m_v1(2, 2), MARGIN, True),
        ("M_v1(2,4) printed sign, d = 0 (Table I)", "table1", _m_v1(1, 3), TOL_EXACT, False),
        ("M_v1(2,4) printed sign, d > 0 (offset_com)", "offset_com", _m_v1(1, 3), MARGIN, True),
        ("T_v printed vs arm-base placement, Table I", "table1", _t_v(False), MARGIN, True),
        ("T_v printed, xb = yb = 0, phi = 0", "no_base_offset", _t_v(True), TOL_EXACT, False),
        ("R_r from the printed T_v, Table I", "table1", _r_r, MARGIN, True),
        ("C_r2 printed, turning (phidot = 1 rad/s), Table I", "table1", _turning("C_r2", True), MARGIN, True),
        ("C_r2 printed, phidot = 0, Table I", "table1", _turning("C_r2", False), TOL_EXACT, False),
        ("C_v2 printed, turning (phidot = 1 rad/s), Table I", "table1", _turning("C_v2", True), MARGIN, True),
        ("C_v2 printed, phidot = 0, Table I", "table1", _turning("C_v2", False), TOL_EXACT, False),
        ("Phi printed, Table I (c = 0.219)", "table1", _phi, MARGIN, True),
        ("Phi printed, c = 1 (r = 2b)", "unit_c", _phi, TOL_EXACT, False),
        ("paper D with J_r^T taking a world-frame F_r, Table I", "table1", _d_world, MARGIN, True),
        ("exact D: end-point force on the wheel rows (dropped by the paper)", "table1", _d_coupling, MARGIN, True),
        ("whole printed model: P, Table I", "table1", _whole("P"), MARGIN, True),
        ("whole printed model: xi, Table I", "table1", _whole("xi"), MARGIN, True),
    ]
    for label, name, term, limit, above in rows:
        report(label, _printed_gap(name, n_states, term), limit, above)
    p = PARAMS["table1"]
    missing = 2 * (p.mw * p.b**2 + p.Im) * p.c**2
    report("M_v1(3,3) read as 'Ic c^2 + Iw': missing 2 (mw b^2 + Im) c^2, Table I", missing, MARGIN, True)
    report("l_x printed with x_v (read as 0): gap = |xb|, Table I", abs(ap.reference_point(p, True)[0]
                                                                       - ap.reference_point(p)[0]), MARGIN, True)
    robot = MobileManipulator.paper(p)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.configuration(*SIMULATION_I.initial_coordinates))
    end = data.oMf[robot.frame_end].translation[:2]
    print(f"  Simulation I initial end point (Pinocchio): ({end[0]:.5f}, {end[1]:.5f}) m; stated (0.6, 0)")
    report("distance from the stated initial end point [m]", float(np.linalg.norm(end - [0.6, 0.0])), 0.3, True)


# --------------------------------------------------------------------------- layer 2: KKT
def _torques(t: float) -> np.ndarray:
    """Smooth torques [N m] (the test suite's)."""
    return np.array([1.5 * math.sin(2 * t), -1.0 + 1.2 * math.cos(3 * t), 0.8 * math.sin(1.5 * t),
                     -0.4 * math.cos(2.5 * t)])


def _disturbance(t: float) -> np.ndarray:
    t1, t2 = KKT_PULSE
    return KKT_W_PEAK * math.sin(math.pi * (t - t1) / (t2 - t1)) ** 2 if t1 < t < t2 else np.zeros(4)


def _kkt_acc(robot: MobileManipulator, data: pin.Data, q: np.ndarray, v: np.ndarray, t: float) -> np.ndarray:
    model = robot.model
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    w = _disturbance(t)
    tau = (robot.B @ _torques(t) + pin.getFrameJacobian(model, data, robot.frame_p0, LWA)[:2].T @ w[:2]
           + pin.getFrameJacobian(model, data, robot.frame_end, LWA)[:2].T @ w[2:])
    return pin.forwardDynamics(model, data, q, v, tau, robot.A, np.zeros(3), 0.0).copy()


def simulate_kkt(robot: MobileManipulator, steps: int) -> tuple[np.ndarray, float]:
    """RK4 (Munthe-Kaas) on (q, v); rows [coords; zeta] at the sample times, and max |A v|."""
    model, data = robot.model, robot.model.createData()
    q, v, dt = robot.configuration(*KKT_INITIAL), robot.lift(KKT_ZETA0), KKT_T_END / steps
    every, rows, drift = round(KKT_SAMPLE / dt), [], 0.0

    def f(q0, delta, vel, t):
        return (np.linalg.solve(pin.dIntegrate(model, q0, delta, pin.ArgumentPosition.ARG1), vel),
                _kkt_acc(robot, data, pin.integrate(model, q0, delta), vel, t))

    for k in range(steps + 1):
        if k % every == 0:
            rows.append(np.concatenate((robot.coordinates(q), np.linalg.lstsq(robot.S, v, rcond=None)[0])))
        if k == steps:
            break
        t = k * dt
        d1, a1 = f(q, np.zeros(model.nv), v, t)
        d2, a2 = f(q, 0.5 * dt * d1, v + 0.5 * dt * a1, t + 0.5 * dt)
        d3, a3 = f(q, 0.5 * dt * d2, v + 0.5 * dt * a2, t + 0.5 * dt)
        d4, a4 = f(q, dt * d3, v + dt * a3, t + dt)
        q, v = pin.integrate(model, q, dt / 6 * (d1 + 2 * d2 + 2 * d3 + d4)), v + dt / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        drift = max(drift, float(np.abs(robot.A @ v).max()))
    return np.array(rows), drift


def simulate_reduced(robot: MobileManipulator, exact_d: bool = True, tol: float = 1e-13) -> np.ndarray:
    """DOP853 (rtol = atol = tol) on [coords; zeta], restarted at the pulse edges; rows at the sample times."""

    def rhs(t, x):
        rd = robot.reduced_dynamics(robot.configuration_from_coordinates(x[:7]), x[7:])
        D = rd.D if exact_d else block_diagonal_disturbance(rd.D)
        acc = np.linalg.solve(rd.P, rd.xi + rd.Q @ _torques(t) + D @ _disturbance(t))
        return np.concatenate((robot.coordinate_rates(x[:7], x[7:]), acc))

    samples = np.linspace(0.0, KKT_T_END, round(KKT_T_END / KKT_SAMPLE) + 1)
    x = np.concatenate((KKT_INITIAL, KKT_ZETA0))
    rows = [x]
    for a, b in ((0.0, KKT_PULSE[0]), KKT_PULSE, (KKT_PULSE[1], KKT_T_END)):
        t_eval = samples[(samples > a - 1e-12) & (samples < b + 1e-12)]
        sol = solve_ivp(rhs, (a, b), x, method="DOP853", rtol=tol, atol=tol, t_eval=t_eval)
        rows.extend(sol.y.T[1:])
        x = sol.y[:, -1]
    return np.array(rows)


def state_error(a: np.ndarray, b: np.ndarray) -> float:
    diff = a - b
    diff[:, 2:7] = (diff[:, 2:7] + math.pi) % (2 * math.pi) - math.pi
    return float(np.abs(diff).max())


def kkt_layer() -> None:
    """KKT constrained dynamics against the reduced model."""
    print(f"\n[2] Pinocchio KKT constrained dynamics (nv = 7) vs reduced model, {KKT_T_END:g} s, "
          "max over samples of |pose, angles, zeta| difference")
    for name in ("table1", "offset_com"):
        robot = MobileManipulator.paper(PARAMS[name])
        reduced = simulate_reduced(robot)
        coarse, drift_c = simulate_kkt(robot, KKT_STEPS)
        fine, drift_f = simulate_kkt(robot, 2 * KKT_STEPS)
        e_c, e_f = state_error(coarse, reduced), state_error(fine, reduced)
        report(f"{name}: KKT (dt = {KKT_T_END / KKT_STEPS * 1e3:g} ms) - reduced", e_c)
        report(f"{name}: KKT (dt = {KKT_T_END / KKT_STEPS / 2 * 1e3:g} ms) - reduced", e_f, 1e-6)
        report(f"{name}: step-halving difference (bound on the fine run's error)", state_error(coarse, fine))
        report(f"{name}: error ratio under step halving (RK4: ~16)", e_c / e_f, 4.0, above=True)
        report(f"{name}: constraint drift max |A v|", max(drift_c, drift_f), 1e-12)
        report(f"{name}: reduced run itself, DOP853 at tol 1e-11 vs 1e-13", state_error(
            simulate_reduced(robot, tol=1e-11), reduced))
        if name == "table1":
            report(f"{name}: same comparison with the paper's block-diagonal D", state_error(
                coarse, simulate_reduced(robot, exact_d=False)), 1e-4, above=True)


# --------------------------------------------------------------------------- layer 3: invariants
def random_params(rng: np.random.Generator) -> PaperParams:
    """Random valid parameters (the test suite's hypothesis ranges)."""
    u = rng.uniform
    mc, d, im = u(10, 150), u(0, 0.2), u(0.005, 0.3)
    return PaperParams(r=u(0.03, 0.3), b=u(0.1, 0.4), l1=u(0.1, 0.8), l2=u(0.1, 0.8), m1=u(0.5, 10), m2=u(0.5, 10),
                       mc=mc, mw=u(0.5, 8), Ic=mc * d**2 + u(0.3, 10), Im=im, Iw=2 * im * u(0.05, 0.95), d=d,
                       xb=u(-0.2, 0.2), yb=u(-0.2, 0.2))


def _central(f, h: float, order: int) -> tuple[np.ndarray, float]:
    """Richardson-extrapolated central difference R(h/2) and its bound |R(h) - R(h/2)| + rounding."""
    def diff(s):
        return (f(s) - f(-s)) / (2 * s) if order == 1 else (f(s) - 2 * f(0.0) + f(-s)) / s**2
    d1, d2, d4 = diff(h), diff(h / 2), diff(h / 4)
    coarse, fine = (4 * d2 - d1) / 3, (4 * d4 - d2) / 3
    rounding = 10 * np.finfo(float).eps * float(np.abs(f(0.0)).max()) / (h / 4) ** order
    return fine, float(np.abs(coarse - fine).max()) + rounding


def _state_invariants(robot: MobileManipulator, rng: np.random.Generator) -> dict[str, float]:
    """SPD measures, power-balance and finite-difference residuals (and residual / bound) at one random state."""
    coords, zeta = random_state(rng)
    tau, w = rng.normal(scale=3.0, size=4), rng.normal(scale=30.0, size=4)
    q = robot.configuration(*coords)
    rd, out = robot.reduced_dynamics(q, zeta), robot.outputs(q, zeta)
    eig = np.linalg.eigvalsh(rd.P)

    def moved(t: float) -> np.ndarray:  # along v = S zeta, where zeta_dot = 0
        return pin.integrate(robot.model, q, t * robot.lift(zeta))

    Pdot, bound_p = _central(lambda t: robot.reduced_dynamics(moved(t), zeta).P, 4e-3, 1)
    rate = zeta @ rd.P @ robot.forward_dynamics(q, zeta, tau, w) + 0.5 * zeta @ Pdot @ zeta
    power = abs(rate - zeta @ (rd.Q @ tau + rd.D @ w))
    fd1, bound1 = _central(lambda t: robot.outputs(moved(t), zeta).y, 4e-3, 1)
    fd2, bound2 = _central(lambda t: robot.outputs(moved(t), zeta).y, 1e-2, 2)
    return {
        "sym": float(np.abs(rd.P - rd.P.T).max() / np.abs(rd.P).max()),
        "eig": -float(eig[0] / eig[-1]),  # negated so that every entry is maximised
        "power": power,
        "power_ratio": power / (0.5 * bound_p * (zeta @ zeta)),
        "phi": worst(out.Phi @ zeta, fd1),
        "phi_ratio": worst(out.Phi @ zeta, fd1) / bound1,
        "phidot": worst(out.Phidot_zeta, fd2),
        "phidot_ratio": worst(out.Phidot_zeta, fd2) / bound2,
    }


def invariants(n_params: int) -> None:
    """SPD, power balance (pointwise and along trajectories), Phi and Phidot_zeta against finite differences."""
    print(f"\n[3] Invariants over {n_params} random parameter sets x 5 random states")
    rng = np.random.default_rng(SEED + 3)
    most: dict[str, float] = {}
    energy_rel = 0.0
    for k in range(n_params):
        robot = MobileManipulator.paper(random_params(rng))
        for _ in range(5):
            for key, value in _state_invariants(robot, rng).items():
                most[key] = max(most.get(key, -math.inf), value)
        if k < 3:
            energy_rel = max(energy_rel, _energy_residual(robot, rng))
    report("P: max |P - P^T| / max |P|", most["sym"], 1e-14)
    report("P: min over states of eig_min(P) / eig_max(P)", -most["eig"], 0.0, above=True)
    report("power balance pointwise: max |dE/dt - zeta^T (Q tau + D w)| [W]", most["power"])
    report("  ... as a fraction of its finite-difference error bound", most["power_ratio"], 1.0)
    report("power balance along 1 s trajectories: |dE - work| / (E0 + int|power|)", energy_rel, 1e-8)
    report("Phi zeta - central difference of y: max abs [m/s]", most["phi"])
    report("  ... as a fraction of its finite-difference error bound", most["phi_ratio"], 1.0)
    report("Phidot_zeta - second central difference of y: max abs [m/s^2]", most["phidot"])
    report("  ... as a fraction of its finite-difference error bound", most["phidot_ratio"], 1.0)


def _energy_residual(robot: MobileManipulator, rng: np.random.Generator) -> float:
    """Relative power-balance residual over a 1 s DOP853 run (rtol = atol = 1e-11)."""
    coords, zeta = random_state(rng)
    tau, w = rng.normal(scale=2.0, size=4), rng.normal(scale=20.0, size=4)

    def rhs(t, x):
        rd = robot.reduced_dynamics(robot.configuration_from_coordinates(x[:7]), x[7:11])
        gen = rd.Q @ (tau * math.cos(2 * t)) + rd.D @ (w * math.sin(3 * t) ** 2)
        z = x[7:11]
        acc = np.linalg.solve(rd.P, rd.xi + gen)
        return np.concatenate((robot.coordinate_rates(x[:7], z), acc, [z @ gen, abs(z @ gen)]))

    def energy(x):
        return 0.5 * x[7:11] @ robot.reduced_dynamics(robot.configuration_from_coordinates(x[:7]), x[7:11]).P @ x[7:11]

    x0 = np.concatenate((coords, zeta, [0.0, 0.0]))
    x1 = solve_ivp(rhs, (0.0, 1.0), x0, method="DOP853", rtol=1e-11, atol=1e-11).y[:, -1]
    return abs(energy(x1) - energy(x0) - x1[11]) / (energy(x0) + x1[12])


# --------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer random states and parameter sets")
    parser.add_argument("--headless", action="store_true", help="accepted for the test suite; nothing is drawn anyway")
    args = parser.parse_args(argv)
    n_states = 10 if args.quick else N_STATES
    n_params = 5 if args.quick else N_RANDOM_PARAMS
    start = time.perf_counter()
    print(f"mm_pin validation report ({'quick' if args.quick else 'full'}: {n_states} states per parameter set)")
    appendix_agreement(n_states)
    errata(n_states)
    kkt_layer()
    invariants(n_params)
    print(f"\n{len(FAILURES)} check(s) failed" + (": " + "; ".join(FAILURES) if FAILURES else "")
          + f"; {time.perf_counter() - start:.1f} s")
    return 1 if FAILURES else 0


if __name__ == "__main__":
    sys.exit(main())
