"""The constraint matrix A, its null-space basis S, and the lifted velocity."""

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
import scipy.linalg
from conftest import random_states

from mm_pin import MobileManipulator, PaperParams, build_urdf
from mm_pin import appendix as ap
from mm_pin.constraints import constraint_matrices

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


# A platform link whose origin is not P0, a flipped left wheel and a flipped elbow: the P0 offset and the
# sign columns of A and S, which the paper's robot (P0 at the link origin, every axis positive) never uses.


#: P0 in the shifted platform link's frame [m].
OFFSET = (0.07, -0.04)


def _shift_and_flip(root: ET.Element) -> None:
    """Move the platform link's origin to (-0.07, 0.04) from P0 (every origin in or on the platform
    link moves by OFFSET, so the physical robot is unchanged), flip the left wheel's and the elbow's axes."""
    ax, ay = OFFSET

    def shift(origin: ET.Element) -> None:
        x, y, z = (float(v) for v in origin.get("xyz").split())
        origin.set("xyz", f"{x + ax!r} {y + ay!r} {z!r}")

    for link in root.iter("link"):
        if link.get("name") == "platform":
            for origin in link.iter("origin"):
                shift(origin)
    for joint in root.iter("joint"):
        if joint.find("parent").get("link") == "platform":
            shift(joint.find("origin"))
        if joint.get("name") in ("wheel_left_joint", "arm_joint2"):
            axis = joint.find("axis")
            axis.set("xyz", " ".join(repr(-float(v) + 0.0) for v in axis.get("xyz").split()))


@pytest.fixture(scope="module")
def shifted(tmp_path_factory: pytest.TempPathFactory) -> MobileManipulator:
    root = ET.fromstring(build_urdf())
    _shift_and_flip(root)
    path = tmp_path_factory.mktemp("shifted") / "shifted.urdf"
    path.write_text(ET.tostring(root, encoding="unicode"))
    return MobileManipulator.from_urdf(path)


def test_shifted_robot_has_the_offset_and_the_signs(shifted):
    """The URDF edit does what it says: P0 at OFFSET in the link frame; left wheel and elbow flipped."""
    assert shifted.p0_offset == pytest.approx(OFFSET, abs=1e-15)
    assert shifted.signs.tolist() == [1.0, -1.0, 1.0, -1.0]


def test_shifted_robot_matches_the_appendix(shifted):
    """Same physical robot, so the reduced model and the outputs in paper coordinates equal the
    Pinocchio-free Appendix model of Table I (which does not know about link frames or axis signs)."""
    p = PaperParams()
    for coords, _, zeta in random_states(shifted, 12, seed=71):
        q = shifted.configuration(*coords)
        am = ap.reduced_model(p, coords, zeta)
        rd, out = shifted.reduced_dynamics(q, zeta), shifted.outputs(q, zeta)
        for got, want in ((rd.P, am.P), (rd.xi, am.xi), (rd.Q, am.Q), (rd.D, am.D), (out.y, am.y),
                          (out.Phi, am.Phi), (out.Phidot_zeta, am.Phidot_zeta)):
            assert np.abs(got - want).max() < 1e-9


def _contact_velocities(robot: MobileManipulator, q: np.ndarray, v: np.ndarray) -> list[np.ndarray]:
    """World velocity of each wheel's ground-contact point (rigid-body kinematics from Pinocchio's joint velocities)."""
    m, d = robot.model, robot.model.createData()
    pin.forwardKinematics(m, d, q, v)
    out = []
    for name in robot.wheel_joints:
        jid = m.getJointId(name)
        R = d.oMi[jid].rotation
        out.append(R @ d.v[jid].linear + np.cross(R @ d.v[jid].angular, [0.0, 0.0, -robot.r]))
    return out


def test_null_space_of_A_is_exactly_the_rolling_motions(shifted):
    """Every velocity with ``A v = 0`` keeps both wheels' contact points at rest, ``A`` has rank 3
    (so it holds all three constraints), and ``A S = 0`` with the offset and the flipped signs."""
    robot = shifted
    assert np.linalg.matrix_rank(robot.A) == 3
    assert np.abs(robot.A @ robot.S).max() < 1e-15
    basis = scipy.linalg.null_space(robot.A)
    assert basis.shape == (robot.model.nv, robot.nzeta)
    rng = np.random.default_rng(5)
    for _, q, _ in random_states(robot, 5, seed=72):
        v = basis @ rng.normal(size=robot.nzeta)
        for contact in _contact_velocities(robot, q, v):
            assert np.abs(contact).max() < 1e-12


def test_lifted_velocity_of_the_shifted_robot_satisfies_the_constraints_and_the_signs(shifted):
    """``v = S zeta`` rolls both wheels; P0 moves at ``r/2 (dtheta_r + dtheta_l)`` along its heading
    with no sideways slip and turns at ``c (dtheta_r - dtheta_l)``; each joint turns at ``sign * zeta``."""
    robot = shifted
    m, d = robot.model, robot.model.createData()
    for _, q, zeta in random_states(robot, 10, seed=73):
        v = robot.S @ zeta
        for contact in _contact_velocities(robot, q, v):
            assert np.abs(contact).max() < 1e-12
        pin.forwardKinematics(m, d, q, v)
        pin.updateFramePlacements(m, d)
        R = d.oMf[robot.frame_p0].rotation
        v_p0 = pin.getFrameVelocity(m, d, robot.frame_p0, LWA)
        assert R[:, 0] @ v_p0.linear == pytest.approx(0.5 * robot.r * (zeta[0] + zeta[1]), abs=1e-12)
        assert abs(R[:, 1] @ v_p0.linear) < 1e-12
        assert v_p0.angular[2] == pytest.approx(robot.c * (zeta[0] - zeta[1]), abs=1e-12)
        for k, iv in enumerate(robot.idx_v):
            assert v[iv] == pytest.approx(robot.signs[k] * zeta[k], abs=1e-15)


def test_constraint_matrices_are_the_constraint_equations_written_out():
    """A hand-made layout (root at v[1:4], wheels at v[0] and v[5], one joint at v[4]): every entry
    of ``A`` and ``S`` from the constraint equations written out (``r = 0.1, b = 0.25, c = 0.2``)."""
    r, b, c, ax, ay = 0.1, 0.25, 0.2, 0.3, -0.5
    A, S = constraint_matrices(6, 1, [0, 5, 4], np.array([-1.0, 1.0, -1.0]), r, b, (ax, ay))
    # v = [theta_r', vx, vy, omega, q1', theta_l'] with theta_r' = -v[0], theta_l' = v[5]
    A_expected = np.array([
        [c * -1.0 * -1.0, 0.0, 0.0, 1.0, 0.0, c * 1.0],        # omega - c (theta_r' - theta_l')
        [-0.5 * r * -1.0, 1.0, 0.0, -ay, 0.0, -0.5 * r],        # vx - ay omega - r/2 (theta_r' + theta_l')
        [0.0, 0.0, 1.0, ax, 0.0, 0.0],                          # vy + ax omega
    ])
    S_expected = np.array([
        [-1.0, 0.0, 0.0],
        [0.5 * r + ay * c, 0.5 * r - ay * c, 0.0],
        [-ax * c, ax * c, 0.0],
        [c, -c, 0.0],
        [0.0, 0.0, -1.0],
        [0.0, 1.0, 0.0],
    ])
    assert np.array_equal(A, A_expected)
    assert np.abs(S - S_expected).max() < 1e-16
    assert np.abs(A @ S).max() < 1e-16


def test_constraint_matrices_refuse_a_sign_per_joint_mismatch():
    """One sign per entry of zeta: a missing sign is an error, not a silently dropped joint."""
    with pytest.raises(ValueError):
        constraint_matrices(6, 1, [0, 5, 4], np.array([1.0, 1.0]), 0.1, 0.25)
