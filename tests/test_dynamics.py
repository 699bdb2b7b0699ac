"""The reduced dynamics P, xi, Q, D and the forward dynamics."""

import numpy as np
import pinocchio as pin
import pytest
from conftest import OTHER_PARAMS, random_states

from mm_pin import InputError, MobileManipulator, NameNotFound, PaperParams, block_diagonal_disturbance

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def test_P_symmetric_positive_definite(any_robot):
    """``P = S^T M S`` is symmetric positive definite at random states."""
    for _, q, zeta in random_states(any_robot, 30, seed=5):
        P = any_robot.reduced_dynamics(q, zeta).P
        assert np.abs(P - P.T).max() < 1e-14 * np.abs(P).max()
        assert np.linalg.eigvalsh(P).min() > 0


def test_P_is_the_kinetic_energy_metric(robot):
    """``1/2 zeta^T P zeta`` equals Pinocchio's kinetic energy at ``v = S zeta``."""
    for _, q, zeta in random_states(robot, 20, seed=6):
        P = robot.reduced_dynamics(q, zeta).P
        ke = pin.computeKineticEnergy(robot.model, robot.model.createData(), q, robot.lift(zeta))
        assert 0.5 * zeta @ P @ zeta == pytest.approx(ke, rel=1e-13)


def test_Q_is_identity(any_robot):
    """Wheel and arm torques act directly on ``zeta``: ``Q = S^T B = I``."""
    _, q, zeta = next(random_states(any_robot, 1))
    assert np.array_equal(any_robot.reduced_dynamics(q, zeta).Q, np.eye(4))


def test_power_of_disturbance(any_robot):
    """``zeta^T D w`` equals the power of the two world-frame forces at their points'
    velocities, taken from Pinocchio's frame velocities."""
    rng = np.random.default_rng(7)
    m, d = any_robot.model, any_robot.model.createData()
    for _, q, zeta in random_states(any_robot, 20, seed=7):
        w = rng.normal(scale=50.0, size=4)
        D = any_robot.reduced_dynamics(q, zeta).D
        pin.forwardKinematics(m, d, q, any_robot.lift(zeta))
        pin.updateFramePlacements(m, d)
        v0 = pin.getFrameVelocity(m, d, any_robot.frame_p0, LWA).linear
        ve = pin.getFrameVelocity(m, d, any_robot.frame_end, LWA).linear
        power = w[:2] @ v0[:2] + w[2:] @ ve[:2]
        assert zeta @ D @ w == pytest.approx(power, rel=1e-12, abs=1e-12)


def test_end_point_force_reaches_the_platform(robot):
    """The exact ``D`` couples the end-point force into the wheel rows; the paper's
    block-diagonal ``D`` does not."""
    _, q, zeta = next(random_states(robot, 1, seed=8))
    D = robot.reduced_dynamics(q, zeta).D
    assert np.abs(D[:2, 2:]).max() > 1e-3
    assert np.abs(D[2:, :2]).max() == 0.0
    Db = block_diagonal_disturbance(D)
    assert np.abs(Db[:2, 2:]).max() == 0.0 and np.array_equal(Db[2:, 2:], D[2:, 2:])


@pytest.mark.parametrize("changes", [{}, {"mc": 50.0}, {"mw": 2.0, "m1": 1.0}, {"m2": 9.0}])
def test_translation_sees_the_total_mass(changes):
    """Rolling straight at ``dtheta = 1`` stores ``(mc + 2 mw + m1 + m2) r^2 / 2 + Iw``:
    ``(1,1,0,0) P (1,1,0,0) = m_total r^2 + 2 Iw``."""
    p = PaperParams(**changes)
    robot = MobileManipulator.paper(p)
    q = robot.configuration(0.3, 0.2, 0.4, 0.0, 0.0, 0.5, -0.6)
    e = np.array([1.0, 1.0, 0.0, 0.0])
    P = robot.reduced_dynamics(q, np.zeros(4)).P
    assert e @ P @ e == pytest.approx(p.total_mass * p.r**2 + 2 * p.Iw, rel=1e-13)


def test_arm_rows_are_the_rod_inertias(any_robot):
    """``P[3,3] = m2 l2^2 / 3`` (a rod about its end); ``P[2,2]`` adds link 1 and the
    parallel-axis term of link 2: ``m1 l1^2/3 + m2 (l1^2 + l2^2/3 + l1 l2 cos theta2)``."""
    p = any_robot.params
    for coords, q, zeta in random_states(any_robot, 5, seed=9):
        P = any_robot.reduced_dynamics(q, zeta).P
        assert P[3, 3] == pytest.approx(p.m2 * p.l2**2 / 3, rel=1e-13)
        expected = p.m1 * p.l1**2 / 3 + p.m2 * (p.l1**2 + p.l2**2 / 3 + p.l1 * p.l2 * np.cos(coords[6]))
        assert P[2, 2] == pytest.approx(expected, rel=1e-12)


def test_gravity_does_no_work_in_the_plane(any_robot):
    """At rest ``xi = 0``: gravity is orthogonal to every admissible motion."""
    _, q, _ = next(random_states(any_robot, 1, seed=10))
    assert np.abs(any_robot.reduced_dynamics(q, np.zeros(4)).xi).max() < 1e-12


def test_forward_dynamics_solves_the_model(any_robot):
    """``P zeta_dot = xi + Q tau + D w`` holds for the returned accelerations."""
    rng = np.random.default_rng(11)
    for _, q, zeta in random_states(any_robot, 10, seed=11):
        tau, w = rng.normal(size=4), rng.normal(scale=10, size=4)
        acc = any_robot.forward_dynamics(q, zeta, tau, w)
        rd = any_robot.reduced_dynamics(q, zeta)
        assert np.allclose(rd.P @ acc, rd.xi + rd.Q @ tau + rd.D @ w, rtol=1e-12, atol=1e-12)


def test_bad_inputs_raise_input_error(robot):
    """Wrong shapes and NaN or infinite values raise InputError naming the argument."""
    q = robot.configuration()
    with pytest.raises(InputError, match=r"zeta must have shape \(4,\)"):
        robot.reduced_dynamics(q, np.zeros(3))
    with pytest.raises(InputError, match=r"q must have shape \(10,\)"):
        robot.reduced_dynamics(np.zeros(7), np.zeros(4))
    with pytest.raises(InputError, match="tau contains NaN"):
        robot.forward_dynamics(q, np.zeros(4), [0, np.nan, 0, 0], np.zeros(4))
    with pytest.raises(InputError, match="w contains NaN or infinite"):
        robot.forward_dynamics(q, np.zeros(4), np.zeros(4), [np.inf, 0, 0, 0])
    with pytest.raises(InputError, match="configuration contains NaN"):
        robot.configuration(x0=np.nan)
    with pytest.raises(InputError, match="numeric"):
        robot.lift(["a", "b", "c", "d"])


def test_unknown_names_list_the_existing_ones():
    """An unknown joint or frame name raises NameNotFound listing what exists."""
    from mm_pin.urdf import DEFAULT_URDF

    with pytest.raises(NameNotFound) as info:
        MobileManipulator.from_urdf(DEFAULT_URDF, wheel_joints=("right", "wheel_left_joint"))
    assert info.value.kind == "joint" and "wheel_right_joint" in info.value.available
    assert "'wheel_right_joint'" in str(info.value)
    with pytest.raises(NameNotFound, match="frame 'tip' not found; available: .*'end_point'"):
        MobileManipulator.from_urdf(DEFAULT_URDF, end_frame="tip")


@pytest.mark.parametrize("name", sorted(OTHER_PARAMS))
def test_generated_file_and_paper_agree(tmp_path, name):
    """``from_urdf`` on a written description gives the same model as ``paper``."""
    from mm_pin.urdf import write_urdf

    p = OTHER_PARAMS[name]
    path = write_urdf(tmp_path / "robot.urdf", p)
    a, b = MobileManipulator.paper(p), MobileManipulator.from_urdf(path)
    assert (a.r, a.b) == pytest.approx((b.r, b.b))
    for _, q, zeta in random_states(a, 5, seed=12):
        ra, rb = a.reduced_dynamics(q, zeta), b.reduced_dynamics(q, zeta)
        for field in ("P", "xi", "Q", "D"):
            assert np.allclose(getattr(ra, field), getattr(rb, field), rtol=1e-13, atol=1e-13)
