"""Outputs of eq. (8), Phi and Phidot zeta against finite differences and closed forms."""

import numpy as np
import pinocchio as pin
import pytest
from conftest import random_states

from mm_pin.dynamics import evaluate


def _y_along(robot, q, zeta, h):
    """``y`` after moving for time ``h`` along the constrained motion ``v = S zeta``."""
    qh = pin.integrate(robot.model, q, robot.lift(zeta) * h)
    return robot.outputs(qh, zeta)


def test_Phi_is_the_derivative_of_y(any_robot):
    """``Phi zeta`` equals the central difference of ``y`` along constrained motion."""
    h = 1e-5
    for _, q, zeta in random_states(any_robot, 10, seed=21):
        fd = (_y_along(any_robot, q, zeta, h).y - _y_along(any_robot, q, zeta, -h).y) / (2 * h)
        assert np.allclose(any_robot.outputs(q, zeta).Phi @ zeta, fd, rtol=0, atol=1e-8)


def test_Phidot_zeta_is_the_derivative_of_Phi_zeta(any_robot):
    """``Phidot zeta`` equals the central difference of ``Phi zeta`` at constant ``zeta``."""
    h = 1e-5
    for _, q, zeta in random_states(any_robot, 10, seed=22):
        fd = (_y_along(any_robot, q, zeta, h).Phi - _y_along(any_robot, q, zeta, -h).Phi) @ zeta / (2 * h)
        assert np.allclose(any_robot.outputs(q, zeta).Phidot_zeta, fd, rtol=0, atol=1e-7)


def test_y_is_eq_8(any_robot):
    """``y`` equals eq. (8) written out: P_r = p0 + R(phi)(l_x, l_y) and the 2R arm's
    forward kinematics plus the base offset, in the platform frame."""
    p = any_robot.params
    lx, ly = p.reference_point
    for coords, q, zeta in random_states(any_robot, 10, seed=23):
        x0, y0, phi, _, _, t1, t2 = coords
        c, s = np.cos(phi), np.sin(phi)
        expected = [
            x0 + c * lx - s * ly,
            y0 + s * lx + c * ly,
            p.l1 * np.cos(t1) + p.l2 * np.cos(t1 + t2) + p.xb,
            p.l1 * np.sin(t1) + p.l2 * np.sin(t1 + t2) + p.yb,
        ]
        assert np.allclose(any_robot.outputs(q, zeta).y, expected, rtol=0, atol=1e-12)


def test_Phi_is_block_diagonal(robot):
    """The platform outputs depend on the wheels only, the arm outputs on the arm only."""
    for _, q, zeta in random_states(robot, 5, seed=24):
        Phi = robot.outputs(q, zeta).Phi
        assert np.abs(Phi[:2, 2:]).max() == 0.0 and np.abs(Phi[2:, :2]).max() == 0.0


def test_evaluate_equals_the_separate_functions(any_robot):
    """The closed loop's one-pass ``evaluate`` equals ``reduced_dynamics`` and ``outputs``."""
    for _, q, zeta in random_states(any_robot, 5, seed=25):
        rd, out = evaluate(any_robot, q, zeta)
        rd2, out2 = any_robot.reduced_dynamics(q, zeta), any_robot.outputs(q, zeta)
        for a, b in ((rd.P, rd2.P), (rd.xi, rd2.xi), (rd.D, rd2.D), (out.y, out2.y), (out.Phi, out2.Phi),
                     (out.Phidot_zeta, out2.Phidot_zeta)):
            assert np.array_equal(a, b)


@pytest.mark.parametrize("theta2", [0.0, np.pi, 1e-9])
def test_arm_block_singular_at_straight_arm(robot, theta2):
    """``det Phi_arm = l1 l2 sin(theta2)`` vanishes when the arm is stretched or folded."""
    q = robot.configuration(theta1=0.3, theta2=theta2)
    Phi = robot.outputs(q, np.zeros(4)).Phi
    assert abs(np.linalg.det(Phi[2:, 2:])) == pytest.approx(0.16 * abs(np.sin(theta2)), abs=1e-15)
