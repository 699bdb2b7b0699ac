"""Outputs of eq. (8), Phi and Phidot zeta against finite differences and closed forms."""

import copy
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
from conftest import lifted_tiago, random_states
from test_invariants import along_motion, central_difference

from mm_pin import MobileManipulator, build_urdf
from mm_pin.dynamics import evaluate
from mm_pin.robots import build_arm_on_platform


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


# Output maps the paper's robot never takes: a planar three-joint arm, a spatial arm's height


@pytest.fixture(scope="module")
def planar_3r(tmp_path_factory: pytest.TempPathFactory) -> MobileManipulator:
    """The paper's robot with a third planar link (a copy of link 2 after it): a redundant planar arm."""
    root = ET.fromstring(build_urdf())
    link3 = copy.deepcopy(next(x for x in root.iter("link") if x.get("name") == "link2"))
    link3.set("name", "link3")
    joint3 = copy.deepcopy(next(x for x in root.iter("joint") if x.get("name") == "arm_joint2"))
    joint3.set("name", "arm_joint3")
    joint3.find("parent").set("link", "link2")
    joint3.find("child").set("link", "link3")
    root.extend([link3, joint3])
    next(x for x in root.iter("joint") if x.get("name") == "end_point_fixed").find("parent").set("link", "link3")
    path = tmp_path_factory.mktemp("r3") / "r3.urdf"
    path.write_text(ET.tostring(root, encoding="unicode"))
    return MobileManipulator.from_urdf(path, arm_joints=("arm_joint1", "arm_joint2", "arm_joint3"))


def test_planar_three_joint_arm_outputs_match_its_kinematics(planar_3r):
    """A planar arm with three joints (not the paper's shape): ``y`` from Pinocchio's frame placements
    written out (P_r in the world; the end point minus P0 rotated by R(phi)^T), ``Phi zeta`` and
    ``Phidot zeta`` the first and second central differences of ``y`` along ``v = S zeta``."""
    robot = planar_3r
    assert (robot.n_end, robot.nzeta, robot.n_outputs) == (2, 5, 4)
    m, d = robot.model, robot.model.createData()
    rng = np.random.default_rng(97)
    for _ in range(4):
        coords = np.concatenate((rng.uniform(-1, 1, 2), rng.uniform(-3, 3, 3), [0.6, -0.9, 0.7] + rng.normal(
            scale=0.2, size=3)))
        zeta = rng.normal(size=5)
        q = robot.configuration_from_coordinates(coords)
        out = robot.outputs(q, zeta)
        pin.framesForwardKinematics(m, d, q)
        p0 = d.oMf[robot.frame_p0].translation[:2]
        end = d.oMf[robot.frame_end].translation[:2]
        c, s = np.cos(coords[2]), np.sin(coords[2])
        want = np.concatenate((d.oMf[robot.frame_ref].translation[:2], np.array([[c, s], [-s, c]]) @ (end - p0)))
        assert np.abs(out.y - want).max() < 1e-14

        def y_along(s_: float, q=q, zeta=zeta) -> np.ndarray:
            return robot.outputs(along_motion(robot, q, zeta, s_), zeta).y

        first, bound1 = central_difference(y_along, 4e-3, 1)
        second, bound2 = central_difference(y_along, 1e-2, 2)
        assert np.abs(out.Phi @ zeta - first).max() <= bound1
        assert np.abs(out.Phidot_zeta - second).max() <= bound2
        assert np.array_equal(out.Phi[:2, 2:], np.zeros((2, 3))) and np.array_equal(out.Phi[2:, :2], np.zeros((2, 2)))


def test_spatial_arm_height_output_is_above_P0():
    """For the Panda arm on the paper's platform (a spatial arm) the fifth output is the end point's height
    above P0, read from Pinocchio's frame placements."""
    robot = build_arm_on_platform(MobileManipulator, "panda")
    m, d = robot.model, robot.model.createData()
    for coords, _, _ in random_states(robot, 3, seed=98):
        full = robot.home.copy()
        full[:5] = coords[:5]
        q = robot.configuration_from_coordinates(full)
        pin.framesForwardKinematics(m, d, q)
        height = d.oMf[robot.frame_end].translation[2] - d.oMf[robot.frame_p0].translation[2]
        assert abs(robot.outputs(q, np.zeros(robot.nzeta)).y[4] - height) < 1e-14


def test_spatial_height_output_does_not_depend_on_where_the_root_frame_sits(tmp_path):
    """TIAGo described twice: as shipped (its root frame on the floor, P0 height 0) and with a new root
    link 0.25 m above the floor (P0 height -0.25 m in the root frame). The same robot at the same
    coordinates has the same outputs, the end point's height above P0 included, and the same Phi."""
    shipped = MobileManipulator.from_name("tiago")
    lifted = lifted_tiago(tmp_path)
    assert shipped.p0_height == pytest.approx(0.0, abs=1e-9)
    assert lifted.p0_height == pytest.approx(-0.25, abs=1e-9)
    rng = np.random.default_rng(2)
    for _ in range(3):
        coords = shipped.home + np.concatenate(([0.3, -0.2, 2.5], rng.uniform(-0.3, 0.3, shipped.n_coordinates - 3)))
        zeta = rng.normal(size=shipped.nzeta)
        a = shipped.outputs(shipped.configuration_from_coordinates(coords), zeta)
        b = lifted.outputs(lifted.configuration_from_coordinates(coords), zeta)
        assert np.allclose(a.y, b.y, rtol=0, atol=1e-12)
        assert np.allclose(a.Phi, b.Phi, rtol=0, atol=1e-12)
        assert np.allclose(a.Phidot_zeta, b.Phidot_zeta, rtol=0, atol=1e-10)
