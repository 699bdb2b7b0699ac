"""The decoupling controller: linearisation, decoupling, eq. (13) literally, singularity."""

import copy
import math

import numpy as np
import pytest
from conftest import random_coordinates
from test_invariants import central_difference

from mm_pin import InputError, MobileManipulator, SingularityError
from mm_pin.control import DecouplingController, _solve2, condition_number_block_diagonal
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


@pytest.mark.parametrize("kw", [{"kp": -1.0}, {"kv": [1, 2, 3]}, {"compensate": "yes"}, {"paper_D": 2},
                                {"cond_limit": 0.5}, {"cond_limit": np.nan}, {"posture_kp": 0.0},
                                {"posture_kv": -2.0}])
def test_a_bad_option_is_named_by_its_keyword(robot, kw):
    """A bad option's InputError starts with the keyword as the caller spells it (case and all), so the
    message names the argument to fix and no other."""
    [(name, value)] = kw.items()
    with pytest.raises(InputError) as info:
        DecouplingController(robot, **kw)
    assert str(info.value).startswith(f"{name} must be "), str(info.value)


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


# The arm rows' desired outputs and their derivatives, at headings where R != R^T


def _second_order_curve(robot: MobileManipulator, coords: np.ndarray, zeta: np.ndarray, wheel_acc: np.ndarray):
    """P0 and the heading along ``s`` to second order: velocities from the state, accelerations from the
    commanded wheel accelerations (rigid-body kinematics of the differential drive, written out here)."""
    r, c = robot.r, robot.c
    phi, phid, phidd = coords[2], c * (zeta[0] - zeta[1]), c * (wheel_acc[0] - wheel_acc[1])
    speed, speed_d = 0.5 * r * (zeta[0] + zeta[1]), 0.5 * r * (wheel_acc[0] + wheel_acc[1])
    heading = np.array([np.cos(phi), np.sin(phi)])
    normal = np.array([-np.sin(phi), np.cos(phi)])
    p0d = speed * heading
    p0dd = speed_d * heading + speed * phid * normal

    def at(s: float) -> tuple[np.ndarray, float]:
        return coords[:2] + s * p0d + 0.5 * s * s * p0dd, phi + s * phid + 0.5 * s * s * phidd

    return at


def test_arm_targets_and_their_derivatives_are_those_of_the_task_seen_from_the_platform(robot):
    """``y_d[2:4] = R(phi)^T (p_d - p0)``: its first and second time derivatives, read back from the
    controller's ``edot = Phi zeta - yd_dot`` and ``v = yd_dd - Kv edot - Kp e``, equal central differences
    of that formula along the motion the state and the commanded platform acceleration give
    (headings and task points all round the circle, so no term hides behind ``R = R^T``)."""
    task = Circle(centre=(0.4, -0.3), radius=0.7)
    kp, kv = np.array([4.0, 9.0, 16.0, 25.0]), np.array([3.0, 5.0, 7.0, 11.0])
    ctrl = DecouplingController(robot, task, kp=kp, kv=kv)
    rng = np.random.default_rng(81)
    for phi in (0.9, 2.4, -2.0, 4.0):
        coords = np.array([0.3, -0.2, phi, 0.1, -0.2, 0.7, -1.1]) + rng.normal(scale=0.05, size=7)
        zeta, t = rng.normal(scale=2.0, size=4), rng.uniform(0.0, 5.0)
        out = ctrl(t, coords, zeta)
        Phi = robot.outputs(robot.configuration(*coords), zeta).Phi
        yd_dot = Phi @ zeta - out.edot
        yd_dd = out.v + kv * out.edot + kp * out.e
        curve = _second_order_curve(robot, coords, zeta, out.zeta_dot[:2])

        def yd_arm(s: float, curve=curve, t=t) -> np.ndarray:
            p0, heading = curve(s)
            c, sn = np.cos(heading), np.sin(heading)
            return np.array([[c, sn], [-sn, c]]) @ (task(t + s)[0] - p0)

        first, bound1 = central_difference(yd_arm, 1e-3, 1)
        second, bound2 = central_difference(yd_arm, 1e-2, 2)
        assert np.abs(out.yd[2:] - yd_arm(0.0)).max() < 1e-14
        assert np.abs(yd_dot[2:] - first).max() <= bound1 + 1e-12
        assert np.abs(yd_dd[2:] - second).max() <= bound2 + 1e-9
        # the platform rows: y_d = p_d with the task's own derivatives
        assert np.allclose(yd_dot[:2], task(t)[1], rtol=0, atol=1e-12)
        assert np.allclose(yd_dd[:2], task(t)[2], rtol=0, atol=1e-10)


# The condition-number limit at its boundary; an input matrix other than the identity; an exactly singular Phi


def test_cond_limit_is_the_largest_condition_number_accepted(robot):
    """``cond_limit`` itself is accepted, the next float below it is not (a ``<=``, not a ``<``)."""
    coords, zeta = np.array([0.1, 0.2, 2.5, 0.0, 0.0, 0.4, 0.05]), np.array([0.3, -0.2, 0.5, 0.1])
    cond = DecouplingController(robot)(0.0, coords, zeta).cond
    Phi = robot.outputs(robot.configuration(*coords), zeta).Phi
    assert cond == pytest.approx(np.linalg.cond(Phi), rel=1e-9) and cond > 10.0
    assert DecouplingController(robot, cond_limit=cond)(0.0, coords, zeta).cond == cond
    with pytest.raises(SingularityError):
        DecouplingController(robot, cond_limit=math.nextafter(cond, 0.0))(0.0, coords, zeta)


def test_law_inverts_an_input_matrix_other_than_the_identity(robot):
    """``tau = Q^-1 (P u - xi - D w)`` (eq. 11) for an invertible ``Q`` that is not the identity (a gear
    ratio per input): the plant ``P zeta_dot = xi + Q tau + D w`` then gives ``ydd = v`` exactly."""
    geared = copy.copy(robot)
    geared.Q = np.diag([2.0, 0.5, 1.5, 3.0])
    geared.Q_is_identity = False
    ctrl = DecouplingController(geared)
    rng = np.random.default_rng(95)
    for _ in range(5):
        coords = np.concatenate((rng.uniform(-1, 1, 2), rng.uniform(-3, 3, 4), [rng.uniform(0.4, 2.5)]))
        zeta, w = rng.normal(size=4), rng.normal(scale=50.0, size=4)
        out = ctrl(0.4, coords, zeta, w)
        q = geared.configuration(*coords)
        rd = geared.reduced_dynamics(q, zeta)
        assert np.array_equal(rd.Q, geared.Q)
        zeta_dot = np.linalg.solve(rd.P, rd.xi + rd.Q @ out.tau + rd.D @ w)
        o = geared.outputs(q, zeta)
        assert np.abs(o.Phi @ zeta_dot + o.Phidot_zeta - out.v).max() < 1e-9 * max(1.0, np.abs(out.v).max())
        plain = DecouplingController(robot)(0.4, coords, zeta, w).tau
        assert np.allclose(geared.Q @ out.tau, plain, rtol=1e-12, atol=1e-12)


def test_exactly_singular_phi_gives_non_finite_torques_unchecked(robot):
    """At theta2 = 0 the arm block of Phi is exactly singular: ``step(check=False)`` (a solver's trial
    stage) returns non-finite arm accelerations instead of raising; a 2 x 2 system of determinant 1 is
    solved exactly (x = (1, 1) for [[2, 1], [1, 1]] x = (3, 2))."""
    ctrl = DecouplingController(robot)
    coords, zeta = np.array([0.1, -0.2, 0.3, 0.0, 0.0, 0.7, 0.0]), np.array([0.2, 0.1, 0.3, -0.4])
    q = robot.configuration(*coords)
    rd, out = robot.reduced_dynamics(q, zeta), robot.outputs(q, zeta)
    assert out.Phi[2, 2] * out.Phi[3, 3] - out.Phi[2, 3] * out.Phi[3, 2] == 0.0
    res = ctrl.step(0.0, coords, zeta, np.zeros(4), rd, out, check=False)
    assert np.all(np.isfinite(res.zeta_dot[:2])) and np.all(np.isnan(res.zeta_dot[2:]))
    assert _solve2(2.0, 1.0, 1.0, 1.0, 3.0, 2.0) == (1.0, 1.0)


# ---------------------------------------------------------------------------------- general robots' law
@pytest.fixture(scope="module")
def square_arm() -> MobileManipulator:
    """TIAGo with its torso lift and two arm joints (the other five locked): a spatial arm with exactly
    as many joints as end-point rows, so the law solves the arm block instead of the redundant arm's
    posture law (no preset is such a robot)."""
    from mm_pin.robots import PRESETS, _urdf_path, example_robot_data_dirs

    p = PRESETS["tiago"]
    locked = {**p.locked, "arm_3_joint": -1.6, "arm_4_joint": 1.6, "arm_5_joint": 0.0, "arm_6_joint": 0.5,
              "arm_7_joint": 0.0}
    return MobileManipulator.from_urdf(
        _urdf_path(p.urdf), wheel_joints=p.wheel_joints, arm_joints=("torso_lift_joint", "arm_1_joint", "arm_2_joint"),
        end_frame=p.end_frame, reference_point=p.reference_point, locked=locked,
        package_dirs=example_robot_data_dirs(), home={"torso_lift_joint": 0.15, "arm_1_joint": 1.6,
                                                      "arm_2_joint": 0.3})


@pytest.fixture(scope="module")
def tiago() -> MobileManipulator:
    return MobileManipulator.from_name("tiago")


def _general_states(robot: MobileManipulator, n: int, seed: int):
    rng = np.random.default_rng(seed)
    return [(np.asarray(robot.home) + rng.uniform(-0.2, 0.2, robot.n_coordinates), rng.uniform(-0.5, 0.5, robot.nzeta),
             rng.uniform(-30.0, 30.0, robot.n_disturbance)) for _ in range(n)]


def _line(robot: MobileManipulator):
    from mm_pin.scenario import scenario_for
    from mm_pin.trajectory import Line

    sc = scenario_for(robot)
    return Line(sc.line_start, sc.line_velocity)


def test_a_square_spatial_arm_meets_every_output_row(square_arm):
    """With as many arm joints as end-point rows (3 for x, y, z), eq. (13) solves the arm block: the plant
    ``P zeta_dot = xi + Q tau + D w`` under the law's torque gives ``ydd = Phi zeta_dot + Phidot zeta = v``
    in every row, and the law's ``zeta_dot`` is that plant's."""
    robot = square_arm
    ctrl = DecouplingController(robot, _line(robot))
    assert not ctrl.redundant
    for coords, zeta, w in _general_states(robot, 4, 31):
        out = ctrl(0.3, coords, zeta, w)
        q = robot.configuration(*coords)
        zeta_dot = robot.forward_dynamics(q, zeta, out.tau, w)
        o = robot.outputs(q, zeta)
        ydd = o.Phi @ zeta_dot + o.Phidot_zeta
        assert np.abs(ydd - out.v).max() < 1e-8 * max(1.0, np.abs(out.v).max())
        assert np.abs(zeta_dot - out.zeta_dot).max() < 1e-8 * max(1.0, np.abs(zeta_dot).max())


def test_a_general_robots_condition_number_is_that_of_Phi(square_arm, tiago):
    """The law's ``cond`` for a spatial arm is the condition number of the block-diagonal ``Phi`` (numpy's
    SVD of the whole matrix), and the singularity test uses it: ``cond_limit = cond`` passes, the next
    float below stops the step with a :class:`SingularityError`."""
    for robot in (square_arm, tiago):
        for coords, zeta, _ in _general_states(robot, 3, 37):
            ctrl = DecouplingController(robot, _line(robot))
            cond = ctrl(0.0, coords, zeta).cond
            Phi = robot.outputs(robot.configuration(*coords), zeta).Phi
            assert cond == pytest.approx(np.linalg.cond(Phi), rel=1e-9)
            assert DecouplingController(robot, _line(robot), cond_limit=cond)(0.0, coords, zeta).cond == cond
            with pytest.raises(SingularityError):
                DecouplingController(robot, _line(robot), cond_limit=math.nextafter(cond, 0.0))(0.0, coords, zeta)


@pytest.mark.parametrize("which", ["paper", "tiago"])
def test_an_observers_estimate_replaces_D_w(which, robot, tiago):
    """With an observer the law cancels its residual ``r`` in place of ``D w`` (eq. 11 with ``r``): its
    torque is the uncompensated law's minus ``Q^-1 r``, whatever ``w`` is passed, on the paper's robot's
    path and on a general robot's."""
    from mm_pin.observer import MomentumObserver

    model = robot if which == "paper" else tiago
    task = None if which == "paper" else _line(model)
    observed = DecouplingController(model, task, disturbance_estimate=MomentumObserver(model))
    bare = DecouplingController(model, task, compensate=False)
    for coords, zeta, w in _general_states(model, 3, 41):
        r = np.linspace(-5.0, 7.0, model.nzeta)
        tau = observed(0.2, coords, zeta, w, estimate=r).tau
        assert np.allclose(tau, bare(0.2, coords, zeta, w).tau - np.linalg.solve(model.Q, r), rtol=1e-12, atol=1e-9)


def test_orientation_rows_use_their_own_gains():
    """The orientation rows' commanded ``v`` is ``-kv_k omega_k - kp_k e_k`` with each row's own gains
    (distinct per row here), ``edot`` there is the relative angular velocity ``Phi[5:8] zeta``."""
    robot = MobileManipulator.from_name("tiago", orientation=True)
    kp, kv = np.arange(1.0, 9.0), np.arange(11.0, 19.0)
    ctrl = DecouplingController(robot, _line(robot), kp=kp, kv=kv)
    for coords, zeta, _ in _general_states(robot, 3, 43):
        ctrl.reset(np.asarray(robot.home) + 0.1)  # an orientation target away from the state
        out = ctrl(0.1, coords, zeta)
        Phi = robot.outputs(robot.configuration(*coords), zeta).Phi
        assert np.allclose(out.edot[5:8], Phi[5:8] @ zeta, rtol=1e-12, atol=1e-14)
        assert np.allclose(out.v[5:8], -kv[5:8] * out.edot[5:8] - kp[5:8] * out.e[5:8], rtol=1e-12, atol=1e-12)
        assert np.abs(out.e[5:8]).max() > 1e-3


def test_a_given_posture_is_kept_by_reset_and_the_default_one_is_the_start(robot):
    """``reset`` (the start of a run) makes the start's arm angles the posture of a controller given
    none, and leaves a posture that was given as it was, whatever the start."""
    start = np.array([0.1, -0.2, 0.3, 0.0, 0.0, 0.4, -0.5])
    given = np.array([1.1, -0.6])
    held = DecouplingController(robot, posture=given)
    free = DecouplingController(robot)
    assert np.array_equal(held.posture, given) and np.array_equal(free.posture, robot.home[5:])
    for ctrl in (held, free):
        ctrl.reset(start)
    assert np.array_equal(held.posture, given)
    assert np.array_equal(free.posture, start[5:])


def test_the_orientation_error_changes_at_the_rate_the_law_damps_it_with():
    """Where the orientation error is zero, its rate along the motion is the ``edot`` the law uses (the
    relative angular velocity ``Phi[5:8] zeta``): the error and the damping have the same sign and frame, so
    ``-kv edot - kp e`` drives the error to zero (a sign or a transposed target would push it away)."""
    robot = MobileManipulator.from_name("tiago", orientation=True)
    ctrl = DecouplingController(robot, _line(robot))
    h = 1e-5
    for coords, zeta, _ in _general_states(robot, 3, 47):
        ctrl.reset(coords)  # the target: this state's own orientation, so e = 0 here
        out = ctrl(0.1, coords, zeta)
        assert np.abs(out.e[5:8]).max() < 1e-12
        rates = robot.coordinate_rates(coords, zeta)
        ahead, behind = ctrl(0.1, coords + h * rates, zeta).e[5:8], ctrl(0.1, coords - h * rates, zeta).e[5:8]
        rate = (ahead - behind) / (2 * h)
        # central difference: truncation O(h^2) of O(1) derivatives, rounding ~1e-16 / h
        assert np.abs(rate - out.edot[5:8]).max() < 1e-6 * max(1.0, np.abs(out.edot[5:8]).max())
        assert np.abs(out.edot[5:8]).max() > 1e-2  # the end frame does turn


def test_the_controllers_description_names_each_setting_with_the_value_it_was_given():
    """``describe`` holds each setting under its own name with the value given (not the default): gains,
    compensation, the paper's D and the condition limit; an observer adds its own description, a redundant
    arm's posture law its target and gains, and nothing else is added."""
    paper = MobileManipulator.paper()
    kp, kv = np.array([1.0, 2.0, 3.0, 4.0]), np.array([5.0, 6.0, 7.0, 8.0])
    out = DecouplingController(paper, kp=kp, kv=kv, compensate=False, paper_D=True, cond_limit=250.0).describe()
    assert out == {"kp": kp.tolist(), "kv": kv.tolist(), "compensate": False, "paper_D": True, "cond_limit": 250.0}
    from mm_pin.observer import MomentumObserver

    observed = DecouplingController(paper, disturbance_estimate=MomentumObserver(paper, 40.0)).describe()
    assert observed["observer"] == {"kind": "continuous", "gain": [40.0] * paper.nzeta}
    assert set(observed) == {"kp", "kv", "compensate", "paper_D", "cond_limit", "observer"}
    tiago = MobileManipulator.from_name("tiago")
    posture = np.asarray(tiago.home[5:]) + 0.1
    ctrl = DecouplingController(tiago, _line(tiago), cond_limit=float("inf"), posture=posture, posture_kp=3.0,
                                posture_kv=2.0)
    assert ctrl.redundant
    out = ctrl.describe()
    assert set(out) == {"kp", "kv", "compensate", "paper_D", "cond_limit", "posture", "posture_kp", "posture_kv"}
    assert out["cond_limit"] == float("inf") and out["posture"] == posture.tolist()
    assert out["posture_kp"] == [3.0] * tiago.n_arm and out["posture_kv"] == [2.0] * tiago.n_arm


def test_a_given_orientation_target_is_kept_by_reset_and_the_default_one_is_the_start():
    """Likewise for the orientation rows: with no target given, ``reset`` takes the end frame's
    orientation relative to the platform at the start; a given target stays."""
    import pinocchio as pin

    robot = MobileManipulator.from_name("tiago", orientation=True)
    start = np.asarray(robot.home) + 0.1
    target = pin.exp3(np.array([0.2, -0.1, 0.3]))
    held = DecouplingController(robot, _line(robot), orientation_target=target)
    free = DecouplingController(robot, _line(robot))
    at_home = free.orientation_target.copy()
    for ctrl in (held, free):
        ctrl.reset(start)
    assert np.allclose(held.orientation_target, target, rtol=0, atol=1e-15)
    assert not np.allclose(free.orientation_target, at_home, atol=1e-3)  # the start is not home
    assert np.allclose(free.orientation_target, DecouplingController(robot, _line(robot))._relative_orientation(start),
                       rtol=0, atol=1e-15)
    # the default target is the one the start's outputs have: no orientation error there
    free_out = free(0.0, start, np.zeros(robot.nzeta))
    assert np.max(np.abs(free_out.e[5:8])) < 1e-12


def test_the_condition_number_of_an_arm_block_with_orthogonal_rows_matches_numpy():
    """An arm block whose rows are orthogonal (its Gram matrix diagonal: the closed form's own branch),
    with the smallest or the largest singular value in any row: the condition number is numpy's."""
    from mm_pin.control import _symmetric3_extreme_eigenvalues

    rng = np.random.default_rng(38)
    for scales in ([0.2, 1.0, 3.0], [3.0, 0.2, 1.0], [1.0, 3.0, 0.2], [0.5, 0.5, 0.5]):
        Phi = np.zeros((5, 8))
        Phi[:2, :2] = [[1.0, 0.3], [0.2, 0.9]]
        basis = np.linalg.qr(rng.normal(size=(6, 6)))[0][:3]  # three orthonormal rows
        Phi[2:, 2:] = np.diag(scales) @ basis
        s = np.concatenate((np.linalg.svd(Phi[:2, :2], compute_uv=False), np.linalg.svd(Phi[2:, 2:],
                                                                                         compute_uv=False)))
        assert condition_number_block_diagonal(Phi) == pytest.approx(s.max() / s.min(), rel=1e-12)
        gram = np.diag(np.square(scales))
        assert _symmetric3_extreme_eigenvalues(gram) == (min(np.square(scales)), max(np.square(scales)))
    for _ in range(50):  # and any symmetric 3 x 3 matrix: its extreme eigenvalues
        A = rng.normal(size=(3, 3))
        A = A + A.T
        lo, hi = _symmetric3_extreme_eigenvalues(A)
        eig = np.linalg.eigvalsh(A)
        assert abs(lo - eig[0]) <= 1e-12 * np.abs(eig).max() and abs(hi - eig[-1]) <= 1e-12 * np.abs(eig).max()
