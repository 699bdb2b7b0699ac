"""The decoupling controller: linearisation, decoupling, eq. (13) literally, singularity."""

import numpy as np
import pytest
from conftest import random_coordinates

from mm_pin import InputError, SingularityError
from mm_pin.control import DecouplingController, condition_number_block_diagonal
from mm_pin.dynamics import block_diagonal_disturbance
from mm_pin.trajectory import Circle


def _closed_loop_ydd(robot, ctrl, coords, zeta, w_true):
    """``ydd = Phi zeta_dot + Phidot zeta`` with the plant driven by ``ctrl.tau`` and ``w_true``."""
    q = robot.configuration(*coords)
    out = robot.outputs(q, zeta)
    zeta_dot = robot.forward_dynamics(q, zeta, ctrl.tau, w_true)
    return out.Phi @ zeta_dot + out.Phidot_zeta


def _states(n, seed):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        coords = random_coordinates(rng)
        coords[6] = rng.choice([-1, 1]) * rng.uniform(0.3, 2.8)  # away from the arm singularity
        yield coords, rng.normal(size=4), rng.normal(scale=100.0, size=4)


def test_outputs_follow_v_whatever_the_disturbance(any_robot):
    """With decoupling, ``ydd = v`` for any measured (= true) disturbance ``w``."""
    ctrl = DecouplingController(any_robot, Circle())
    for coords, zeta, w in _states(20, seed=31):
        out = ctrl(1.3, coords, zeta, w)
        assert np.allclose(_closed_loop_ydd(any_robot, out, coords, zeta, w), out.v, rtol=1e-9, atol=1e-9)


def test_uncompensated_and_paper_D_are_not_decoupled(robot):
    """Without ``gamma w`` the disturbance reaches ``ydd``; with the paper's block-diagonal
    ``D`` in the law, the end-point force still reaches the platform outputs."""
    off = DecouplingController(robot, compensate=False)
    paper = DecouplingController(robot, paper_D=True)
    for coords, zeta, w in _states(10, seed=32):
        o = off(0.5, coords, zeta, w)
        assert np.abs(_closed_loop_ydd(robot, o, coords, zeta, w) - o.v).max() > 1e-3
        p = paper(0.5, coords, zeta, w)
        err = _closed_loop_ydd(robot, p, coords, zeta, w) - p.v
        assert np.abs(err[:2]).max() > 1e-3
        # the platform force alone is decoupled by the block-diagonal D as well
        w_platform = np.array([w[0], w[1], 0.0, 0.0])
        p0 = paper(0.5, coords, zeta, w_platform)
        assert np.allclose(_closed_loop_ydd(robot, p0, coords, zeta, w_platform), p0.v, rtol=1e-9, atol=1e-9)


def test_torque_equals_eqs_11_and_13_literally(robot):
    """The implemented torque equals ``Q^-1 (P u - xi)`` with
    ``u = Phi^-1 (v - Phidot zeta - Phi P^-1 D w)`` computed with dense inverses."""
    ctrl = DecouplingController(robot)
    for coords, zeta, w in _states(10, seed=33):
        out = ctrl(2.0, coords, zeta, w)
        q = robot.configuration(*coords)
        rd, o = robot.reduced_dynamics(q, zeta), robot.outputs(q, zeta)
        u = np.linalg.inv(o.Phi) @ (out.v - o.Phidot_zeta - o.Phi @ np.linalg.inv(rd.P) @ rd.D @ w)
        tau = np.linalg.inv(rd.Q) @ (rd.P @ u - rd.xi)
        assert np.allclose(out.tau, tau, rtol=1e-10, atol=1e-9)


def test_block_diagonal_D_is_used_when_asked(robot):
    """``paper_D=True`` uses exactly the block-diagonal part of ``D`` in eq. (13)."""
    exact, paper = DecouplingController(robot), DecouplingController(robot, paper_D=True)
    coords, zeta, w = next(_states(1, seed=34))
    q = robot.configuration(*coords)
    D = robot.reduced_dynamics(q, zeta).D
    diff = paper(0.0, coords, zeta, w).tau - exact(0.0, coords, zeta, w).tau
    assert np.allclose(diff, (D - block_diagonal_disturbance(D)) @ w, rtol=1e-10, atol=1e-10)


def test_desired_outputs_of_the_arm_are_the_task_in_the_platform_frame(robot):
    """``y_d[2:4] = R(phi)^T (p_d - p0)`` and ``y_d[0:2] = p_d``."""
    ctrl = DecouplingController(robot, Circle())
    for coords, zeta, _ in _states(5, seed=35):
        out = ctrl(0.7, coords, zeta)
        pd, _, _ = Circle()(0.7)
        c, s = np.cos(coords[2]), np.sin(coords[2])
        R = np.array([[c, -s], [s, c]])
        assert np.allclose(out.yd[:2], pd) and np.allclose(out.yd[2:], R.T @ (pd - coords[:2]), atol=1e-14)


def test_singular_Phi_raises_with_time_state_and_condition(robot):
    """Near ``theta2 = 0`` the law raises SingularityError carrying t, the state, cond(Phi)."""
    ctrl = DecouplingController(robot, cond_limit=1e4)
    coords = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.4, 1e-6])
    with pytest.raises(SingularityError) as info:
        ctrl(1.25, coords, np.zeros(4))
    err = info.value
    assert err.t == 1.25 and err.condition_number > 1e4 and err.state[6] == 1e-6
    assert "t=1.25" in str(err) and "condition number" in str(err)


def test_condition_number_matches_numpy(robot):
    """The block-wise condition number equals ``numpy.linalg.cond``."""
    for coords, zeta, _ in _states(5, seed=36):
        Phi = robot.outputs(robot.configuration(*coords), zeta).Phi
        assert condition_number_block_diagonal(Phi) == pytest.approx(np.linalg.cond(Phi), rel=1e-10)


@pytest.mark.parametrize("kw", [{"kp": -1.0}, {"kv": [1, 2, 3]}, {"kp": np.nan}, {"cond_limit": 0.5}])
def test_bad_options_raise(robot, kw):
    """Non-positive or malformed gains and limits raise InputError."""
    with pytest.raises(InputError):
        DecouplingController(robot, **kw)


def test_general_condition_number_matches_numpy():
    """The closed-form condition number of a block-diagonal Phi with a wide 2- or 3-row arm block
    equals the ratio of numpy's extreme singular values."""
    rng = np.random.default_rng(37)
    for k in (2, 3):
        for _ in range(200):
            Phi = np.zeros((2 + k, 5 + k))
            Phi[:2, :2] = rng.normal(size=(2, 2))
            Phi[2:, 2:] = rng.normal(size=(k, 3 + k)) * rng.uniform(0.01, 3.0)
            s = np.concatenate((np.linalg.svd(Phi[:2, :2], compute_uv=False),
                                np.linalg.svd(Phi[2:, 2:], compute_uv=False)))
            assert condition_number_block_diagonal(Phi) == pytest.approx(s.max() / s.min(), rel=1e-7)
