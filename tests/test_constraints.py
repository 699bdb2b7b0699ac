"""The constraint matrix A, its null-space basis S, and the lifted velocity."""

import numpy as np
import pinocchio as pin
import pytest
from conftest import random_states

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def test_S_spans_the_null_space_of_A(any_robot):
    """``A S = 0`` and ``S`` has full column rank 4 = nv - 3."""
    assert np.abs(any_robot.A @ any_robot.S).max() < 1e-15
    assert np.linalg.matrix_rank(any_robot.S) == 4
    assert np.linalg.matrix_rank(any_robot.A) == 3
    assert any_robot.S.shape[0] == any_robot.model.nv


def test_lifted_velocity_satisfies_the_constraints(any_robot):
    """At random states, the velocity ``v = S zeta`` has P0 moving without lateral slip,
    both wheels rolling (contact points at rest) and ``omega = c (dtheta_r - dtheta_l)``,
    each read from Pinocchio's frame velocities."""
    robot = any_robot
    m, d = robot.model, robot.model.createData()
    for _, q, zeta in random_states(robot, 20, seed=1):
        v = robot.lift(zeta)
        pin.forwardKinematics(m, d, q, v)
        pin.updateFramePlacements(m, d)
        # no lateral slip: P0's world velocity is along the platform's x axis
        oMp0 = d.oMf[robot.frame_p0]
        v_p0 = pin.getFrameVelocity(m, d, robot.frame_p0, LWA).linear
        assert abs(oMp0.rotation[:, 1] @ v_p0) < 1e-12
        forward = oMp0.rotation[:, 0] @ v_p0
        assert forward == pytest.approx(0.5 * robot.r * (zeta[0] + zeta[1]), abs=1e-12)
        # rolling: the point of each wheel touching the ground is at rest
        for name in robot.wheel_joints:
            jid = m.getJointId(name)
            R = d.oMi[jid].rotation
            v_centre, omega_w = R @ d.v[jid].linear, R @ d.v[jid].angular
            v_contact = v_centre + np.cross(omega_w, [0.0, 0.0, -robot.r])
            assert np.linalg.norm(v_contact) < 1e-12
        # heading
        omega = pin.getFrameVelocity(m, d, robot.frame_p0, LWA).angular
        assert omega[2] == pytest.approx(robot.c * (zeta[0] - zeta[1]), abs=1e-12)
        assert np.abs(omega[:2]).max() < 1e-15


def test_S_is_constant_so_Sdot_vanishes(robot):
    """The constraints hold with the same S after moving along ``v = S zeta``
    (``pin.integrate``), and the paper-coordinate rates integrate to the same pose."""
    rng = np.random.default_rng(3)
    coords = np.array([0.2, -0.1, 0.7, 0.0, 0.0, 0.3, -0.4])
    zeta = rng.normal(size=4)
    q = robot.configuration(*coords)
    dt = 1e-6
    q_next = pin.integrate(robot.model, q, robot.lift(zeta) * dt)
    coords_next = coords + robot.coordinate_rates(coords, zeta) * dt
    q_expected = robot.configuration(*coords_next)
    assert np.abs(pin.difference(robot.model, q_expected, q_next)).max() < 1e-11
    # the same S is a null-space basis at the new configuration: nothing depends on q
    assert np.abs(robot.A @ robot.S).max() == 0.0


def test_configuration_round_trip(any_robot):
    """``coordinates(configuration(c)) == c`` for angles inside (-pi, pi]."""
    for coords, q, _ in random_states(any_robot, 10, seed=4):
        assert np.allclose(any_robot.coordinates(q), coords, atol=1e-12)
