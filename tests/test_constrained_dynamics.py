"""An independent dynamics path: Pinocchio's KKT constrained forward dynamics on all velocities.

The unreduced model ``M vdot + h = B tau + J_P0^T F_v + J_e^T F_r + A^T lambda`` with
``A v = 0`` is solved by ``pin.forwardDynamics`` (KKT system) on all of Pinocchio's
``nv`` velocity coordinates. ``A`` is constant, so the constraint drift term
``gamma = Adot v`` is zero; no Baumgarte stabilisation is used: the fixed-step RK4 below
keeps the linear invariant ``A v`` exactly (every stage has ``A vdot = 0``), so ``|A v|``
stays at rounding level, which the tests check. Configurations move on Pinocchio's Lie
group: Runge-Kutta-Munthe-Kaas, ``q = integrate(q_n, delta)`` with
``delta_dot = dIntegrate(q_n, delta)^-1 v`` over each step.

The reduced path integrates ``robot.forward_dynamics`` and ``robot.coordinate_rates``
with DOP853 at tight tolerances, restarted at the disturbance window's edges. Both see
the same smooth torques and a ``sin^2`` disturbance pulse whose edges fall on the RK4 grid.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from conftest import OTHER_PARAMS
from scipy.integrate import solve_ivp

from mm_pin import MobileManipulator, block_diagonal_disturbance

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
T_END = 2.0  # [s]
PULSE = (0.5, 1.0)  # disturbance window [s]; multiples of every RK4 step used here
W_PEAK = np.array([30.0, -20.0, 10.0, 15.0])  # [N], world frame
STEPS = 800  # RK4 steps over T_END, then twice as many (dt = 2.5 ms, 1.25 ms)
SAMPLE_EVERY = 0.1  # comparison times [s]
INITIAL = np.array([0.1, -0.15, 0.3, 0.0, 0.0, math.radians(45.0), math.radians(-15.0)])
ZETA0 = np.array([0.5, -0.3, 0.4, -0.2])  # [rad/s]


def torques(t: float) -> np.ndarray:
    """Smooth wheel and joint torques [N m]."""
    return np.array([1.5 * math.sin(2 * t), -1.0 + 1.2 * math.cos(3 * t), 0.8 * math.sin(1.5 * t),
                     -0.4 * math.cos(2.5 * t)])


def disturbance(t: float) -> np.ndarray:
    """A ``sin^2`` pulse of world-frame forces ``[Fv_x, Fv_y, Fr_x, Fr_y]`` on ``PULSE`` [N]."""
    t1, t2 = PULSE
    if t1 < t < t2:
        return W_PEAK * math.sin(math.pi * (t - t1) / (t2 - t1)) ** 2
    return np.zeros(4)


def kkt_acceleration(robot: MobileManipulator, data: pin.Data, q: np.ndarray, v: np.ndarray, t: float) -> np.ndarray:
    """``vdot`` from Pinocchio's KKT forward dynamics with the constant constraint Jacobian ``A``."""
    model = robot.model
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    j0 = pin.getFrameJacobian(model, data, robot.frame_p0, LWA)[:2]
    je = pin.getFrameJacobian(model, data, robot.frame_end, LWA)[:2]
    w = disturbance(t)
    tau_full = robot.B @ torques(t) + j0.T @ w[:2] + je.T @ w[2:]
    return pin.forwardDynamics(model, data, q, v, tau_full, robot.A, np.zeros(3), 0.0).copy()


def kkt_step(robot: MobileManipulator, data: pin.Data, q: np.ndarray, v: np.ndarray, t: float, dt: float):
    """One RK4 (Munthe-Kaas) step of ``(q, v)`` on the Lie group."""
    model = robot.model

    def f(delta: np.ndarray, vel: np.ndarray, time: float) -> tuple[np.ndarray, np.ndarray]:
        jac = pin.dIntegrate(model, q, delta, pin.ArgumentPosition.ARG1)
        return np.linalg.solve(jac, vel), kkt_acceleration(robot, data, pin.integrate(model, q, delta), vel, time)

    d1, a1 = f(np.zeros(model.nv), v, t)
    d2, a2 = f(0.5 * dt * d1, v + 0.5 * dt * a1, t + 0.5 * dt)
    d3, a3 = f(0.5 * dt * d2, v + 0.5 * dt * a2, t + 0.5 * dt)
    d4, a4 = f(dt * d3, v + dt * a3, t + dt)
    return pin.integrate(model, q, dt / 6 * (d1 + 2 * d2 + 2 * d3 + d4)), v + dt / 6 * (a1 + 2 * a2 + 2 * a3 + a4)


def simulate_kkt(robot: MobileManipulator, steps: int) -> tuple[list, list, float]:
    """``(q, v)`` at the sample times and the largest ``|A v|`` along the way."""
    data = robot.model.createData()
    q, v = robot.configuration(*INITIAL), robot.lift(ZETA0)
    dt = T_END / steps
    every = round(SAMPLE_EVERY / dt)
    qs, vs, drift = [q], [v], 0.0
    for k in range(steps):
        q, v = kkt_step(robot, data, q, v, k * dt, dt)
        drift = max(drift, float(np.abs(robot.A @ v).max()))
        if (k + 1) % every == 0:
            qs.append(q)
            vs.append(v)
    return qs, vs, drift


def simulate_reduced(robot: MobileManipulator, disturbance_map=None) -> np.ndarray:
    """``[coords; zeta]`` at the sample times (rows) from the reduced model, DOP853, rtol = atol = 1e-13."""

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        coords, zeta = x[:7], x[7:]
        q = robot.configuration_from_coordinates(coords)
        if disturbance_map is None:
            acc = robot.forward_dynamics(q, zeta, torques(t), disturbance(t))
        else:
            rd = robot.reduced_dynamics(q, zeta)
            acc = np.linalg.solve(rd.P, rd.xi + rd.Q @ torques(t) + disturbance_map(rd.D) @ disturbance(t))
        return np.concatenate((robot.coordinate_rates(coords, zeta), acc))

    samples = np.linspace(0.0, T_END, round(T_END / SAMPLE_EVERY) + 1)  # PULSE's edges are among them
    x, rows = np.concatenate((INITIAL, ZETA0)), [np.concatenate((INITIAL, ZETA0))]
    for a, b in ((0.0, PULSE[0]), PULSE, (PULSE[1], T_END)):
        t_eval = samples[(samples > a - 1e-12) & (samples < b + 1e-12)]
        sol = solve_ivp(rhs, (a, b), x, method="DOP853", rtol=1e-13, atol=1e-13, t_eval=t_eval)
        assert sol.success and abs(sol.t[-1] - b) < 1e-12, sol.message
        rows.extend(sol.y.T[1:])
        x = sol.y[:, -1]
    return np.array(rows)


def as_states(robot: MobileManipulator, qs: list, vs: list) -> np.ndarray:
    """Rows ``[coords; zeta]`` from Pinocchio's ``(q, v)`` (angles wrapped, ``zeta`` by least squares on ``S``)."""
    return np.array([np.concatenate((robot.coordinates(q), np.linalg.lstsq(robot.S, v, rcond=None)[0]))
                     for q, v in zip(qs, vs, strict=True)])


def state_error(a: np.ndarray, b: np.ndarray) -> float:
    """Largest difference over samples in pose (x0, y0, phi), wheel and joint angles (wrapped) and zeta."""
    diff = a - b
    diff[:, 2:7] = (diff[:, 2:7] + math.pi) % (2 * math.pi) - math.pi
    return float(np.abs(diff).max())


@pytest.fixture(scope="module", params=["table1", "offset_com"])
def runs(request):
    """The robot, the reduced trajectory and KKT trajectories at two step sizes."""
    robot = MobileManipulator.paper(OTHER_PARAMS[request.param])
    reduced = simulate_reduced(robot)
    coarse, fine = simulate_kkt(robot, STEPS), simulate_kkt(robot, 2 * STEPS)
    return robot, reduced, coarse, fine


def test_kkt_and_reduced_trajectories_agree(runs):
    """The unreduced KKT trajectory converges to the reduced one at RK4's rate as the step halves."""
    robot, reduced, coarse, fine = runs
    coarse_states, fine_states = as_states(robot, *coarse[:2]), as_states(robot, *fine[:2])
    assert coarse_states.shape == fine_states.shape == reduced.shape
    err_coarse, err_fine = state_error(coarse_states, reduced), state_error(fine_states, reduced)
    halving = state_error(coarse_states, fine_states)
    # A model difference would leave a floor (ratio -> 1); RK4's error shrinks ~16x per
    # halving. Require at least 2nd-order decay, and the fine run's error below the halving
    # difference (the usual conservative estimate of it).
    assert err_coarse / err_fine > 4.0, (err_coarse, err_fine)
    assert err_fine < halving, (err_fine, halving)
    assert err_fine < 1e-6  # measured 3e-10 (Table I) and 7e-8 (offset_com)


def test_constraint_drift_stays_at_rounding_level(runs):
    """|A v| along the KKT trajectory stays at rounding level without stabilisation."""
    _, _, coarse, fine = runs
    assert coarse[2] < 1e-12 and fine[2] < 1e-12


def test_comparison_detects_the_block_diagonal_disturbance(robot):
    """The same comparison tells the paper's block-diagonal D from the exact one, by far more than the tolerance."""
    reduced = simulate_reduced(robot, disturbance_map=block_diagonal_disturbance)
    qs, vs, _ = simulate_kkt(robot, STEPS)
    assert state_error(as_states(robot, qs, vs), reduced) > 1e-4
