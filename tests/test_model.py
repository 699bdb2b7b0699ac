"""MobileManipulator construction: from_urdf on other descriptions of the same kind."""

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from conftest import random_states

from mm_pin import MobileManipulator, UrdfError, build_urdf


def _edit(transform) -> str:
    root = ET.fromstring(build_urdf())
    transform(root)
    return ET.tostring(root, encoding="unicode")


def _same_model(a, b, n=5):
    for coords, _, zeta in random_states(a, n, seed=41):
        qa, qb = a.configuration(*coords), b.configuration(*coords)
        ra, rb = a.reduced_dynamics(qa, zeta), b.reduced_dynamics(qb, zeta)
        oa, ob = a.outputs(qa, zeta), b.outputs(qb, zeta)
        for x, y in ((ra.P, rb.P), (ra.xi, rb.xi), (ra.D, rb.D), (ra.Q, rb.Q), (oa.y, ob.y), (oa.Phi, ob.Phi),
                     (oa.Phidot_zeta, ob.Phidot_zeta)):
            assert np.allclose(x, y, rtol=1e-12, atol=1e-12)


def test_flipped_joint_axes_give_the_same_model(tmp_path, robot):
    """A right wheel turning about -y and an elbow about -z: same P, xi, Q, D and outputs in
    the paper's (sign-corrected) coordinates."""

    def flip(root):
        for joint in root.iter("joint"):
            if joint.get("name") == "wheel_right_joint":
                joint.find("axis").set("xyz", "0 -1 0")
            if joint.get("name") == "arm_joint2":
                joint.find("axis").set("xyz", "0 0 -1")

    path = tmp_path / "flipped.urdf"
    path.write_text(_edit(flip))
    other = MobileManipulator.from_urdf(path)
    assert other.signs.tolist() == [-1.0, 1.0, 1.0, -1.0]
    _same_model(robot, other)
    coords = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7])
    assert np.allclose(other.coordinates(other.configuration(*coords)), coords)


def test_missing_marker_frames_are_added(tmp_path, robot):
    """Without P0 and P_r in the file, from_urdf adds them from the wheel and arm geometry."""

    def strip(root):
        for tag in ("link", "joint"):
            for el in list(root.iter(tag)):
                if el.get("name") in {"P0", "P_r", "P0_fixed", "P_r_fixed"}:
                    root.remove(el)

    path = tmp_path / "bare.urdf"
    path.write_text(_edit(strip))
    other = MobileManipulator.from_urdf(path, p0_frame=None, reference_frame=None)
    _same_model(robot, other)


def test_wheel_radius_and_track_from_the_file(tmp_path):
    """``r`` comes from the wheel's cylinder and ``b`` from the wheel joints' positions,
    unless given."""
    from mm_pin import PaperParams
    from mm_pin.urdf import write_urdf

    path = write_urdf(tmp_path / "r.urdf", PaperParams(r=0.1, b=0.25))
    robot = MobileManipulator.from_urdf(path)
    assert (robot.r, robot.b) == pytest.approx((0.1, 0.25))
    assert MobileManipulator.from_urdf(path, wheel_radius=0.2).r == 0.2


def _write(tmp_path, name, transform):
    path = tmp_path / name
    path.write_text(_edit(transform))
    return path


def _joint(root, name):
    return next(j for j in root.iter("joint") if j.get("name") == name)


def test_wrong_wheel_axis_is_rejected(tmp_path):
    """A wheel turning about z is a UrdfError saying the axes are not collinear."""
    path = _write(tmp_path, "z.urdf", lambda root: _joint(root, "wheel_left_joint").find("axis").set("xyz", "0 0 1"))
    with pytest.raises(UrdfError, match="wheel_left_joint.*not collinear|not collinear.*wheel_left_joint"):
        MobileManipulator.from_urdf(path)


def test_swapped_wheels_are_rejected(robot):
    """``wheel_joints=(left, right)`` is a UrdfError naming the wheel that is really on the right."""
    from mm_pin.urdf import DEFAULT_URDF

    with pytest.raises(UrdfError, match="swap") as info:
        MobileManipulator.from_urdf(DEFAULT_URDF, wheel_joints=("wheel_left_joint", "wheel_right_joint"))
    assert "right wheel (at -y) is 'wheel_right_joint'" in str(info.value)


def test_off_axle_P0_frame_is_rejected(tmp_path):
    """A P0 frame 6 cm ahead of the wheel axle is a UrdfError giving both positions."""
    path = _write(tmp_path, "p0.urdf", lambda root: _joint(root, "P0_fixed").find("origin").set("xyz", "0.06 0 0"))
    with pytest.raises(UrdfError, match=r"P0.*\(0.06, 0\).*midpoint of the wheel centres.*\(0, 0\)"):
        MobileManipulator.from_urdf(path)
    other = MobileManipulator.from_urdf(path, p0_frame=None)  # the derived P0 is used instead
    assert other.p0_offset == (0.0, 0.0)


def test_non_collinear_wheels_are_rejected(tmp_path):
    """A left wheel 5 cm ahead of the right one (axes parallel, centres off the common axis) is a UrdfError."""
    path = _write(tmp_path, "skew.urdf",
                  lambda root: _joint(root, "wheel_left_joint").find("origin").set("xyz", "0.05 0.171 0.075"))
    with pytest.raises(UrdfError, match="not collinear"):
        MobileManipulator.from_urdf(path)


def test_negative_mass_is_rejected(tmp_path):
    """A negative link mass is an InertiaError naming the link."""
    from mm_pin import InertiaError

    def negative(root):
        link = next(lk for lk in root.iter("link") if lk.get("name") == "link2")
        link.find("inertial/mass").set("value", "-4")

    with pytest.raises(InertiaError, match="link2.*mass -4"):
        MobileManipulator.from_urdf(_write(tmp_path, "neg.urdf", negative))


def test_unknown_preset_lists_the_presets():
    """An unknown preset or arm name is a NameNotFound listing those that exist."""
    from mm_pin import NameNotFound

    with pytest.raises(NameNotFound, match="'tiago'"):
        MobileManipulator.example("pr2")
    with pytest.raises(NameNotFound, match="'panda'"):
        MobileManipulator.paper_platform_with_arm("baxter")


def test_fixed_wheel_joint_says_it_is_fixed(tmp_path):
    """A wheel joint that exists but is fixed is reported as fixed, not as missing."""
    path = _write(tmp_path, "fixed.urdf", lambda root: _joint(root, "wheel_left_joint").set("type", "fixed"))
    with pytest.raises(UrdfError, match="'wheel_left_joint' exists but is fixed"):
        MobileManipulator.from_urdf(path)


def test_other_joints_are_locked_and_listed(tmp_path, robot):
    """A caster joint that is neither wheel nor arm is locked (the model is the paper's plus its mass)
    and named in the summary; locking a wheel or an unknown joint is an error."""
    import pinocchio as pin

    def caster(root):
        link = ET.SubElement(root, "link", name="caster")
        inertial = ET.SubElement(link, "inertial")
        ET.SubElement(inertial, "mass", value="1")
        ET.SubElement(inertial, "inertia", ixx="0.01", iyy="0.01", izz="0.01", ixy="0", ixz="0", iyz="0")
        joint = ET.SubElement(root, "joint", name="caster_joint", type="continuous")
        ET.SubElement(joint, "parent", link="platform")
        ET.SubElement(joint, "child", link="caster")
        ET.SubElement(joint, "origin", xyz="-0.2 0 0.05", rpy="0 0 0")
        ET.SubElement(joint, "axis", xyz="0 0 1")

    path = _write(tmp_path, "caster.urdf", caster)
    other = MobileManipulator.from_urdf(path, locked={"caster_joint": 0.3})
    assert other.locked == {"caster_joint": 0.3} and other.nv == robot.nv
    assert "caster_joint = 0.3" in other.summary()
    assert other.total_mass() == pytest.approx(robot.total_mass() + 1.0)
    q = other.configuration(0.1, 0.2, 0.3, 0.0, 0.0, 0.4, -0.5)
    ke = pin.computeKineticEnergy(other.model, other.model.createData(), q, other.lift(np.ones(4)))
    assert ke > 0
    with pytest.raises(UrdfError, match="cannot be locked"):
        MobileManipulator.from_urdf(path, locked={"wheel_left_joint": 0.0})
    from mm_pin import NameNotFound

    with pytest.raises(NameNotFound, match="nope"):
        MobileManipulator.from_urdf(path, locked={"nope": 0.0})


def test_xacro_description_loads(robot):
    """The paper's xacro macro file loads to the same reduced model as the generated URDF."""
    pytest.importorskip("xacro")
    from mm_pin.urdf import DEFAULT_XACRO

    _same_model(robot, MobileManipulator.from_urdf(DEFAULT_XACRO))


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"reference_point": (float("nan"), 0.0)}, "InputError", "reference_point contains NaN"),
        ({"reference_point": (0.0, 0.3)}, "UrdfError", "lies on the wheel axle"),
        ({"reference_point": "far"}, "InputError", "reference_point"),
        ({"arm_joints": ("arm_joint1",)}, "UrdfError", "at least two arm joints"),
        ({"arm_joints": ("arm_joint2", "arm_joint1")}, "UrdfError", "serial chain"),
        ({"arm_joints": ("arm_joint1", "arm_joint1")}, "UrdfError", "named twice"),
        ({"home": {"elbow": 1.0}}, "NameNotFound", "coordinate 'elbow' not found"),
        ({"wheel_radius": -0.1}, "UrdfError", "wheel_radius must be a finite number > 0"),
        ({"wheel_radius": "big"}, "UrdfError", "wheel_radius must be a finite number > 0 .m., got 'big'"),
        ({"half_track": "x"}, "UrdfError", "half_track must be a finite number"),
        ({"half_track": 0.3}, "UrdfError", "half_track=0.3 m disagrees"),
        ({"end_frame": "nowhere"}, "NameNotFound", "frame 'nowhere' not found"),
    ],
)
def test_bad_from_urdf_arguments(kwargs, error, message):
    """Each bad from_urdf argument raises its documented error with a message naming it."""
    import mm_pin
    from mm_pin.urdf import DEFAULT_URDF

    with pytest.raises(getattr(mm_pin, error), match=message):
        MobileManipulator.from_urdf(DEFAULT_URDF, **kwargs)


def test_bad_controller_and_simulation_sizes():
    """A posture, gains or disturbance of the wrong size for a robot raise InputError naming them."""
    from mm_pin import InputError
    from mm_pin.control import DecouplingController
    from mm_pin.disturbance import Pulse
    from mm_pin.simulate import simulate
    from mm_pin.trajectory import Line

    robot = MobileManipulator.paper_platform_with_arm("ur5")
    task = Line((0.7, 0.0, 0.45), (0.1, 0.0, 0.0))
    with pytest.raises(InputError, match="posture must have shape"):
        DecouplingController(robot, task, posture=[0.0, 1.0])
    with pytest.raises(InputError, match="kp must be a positive number or 5"):
        DecouplingController(robot, task, kp=[1.0, 2.0, 3.0, 4.0])
    with pytest.raises(InputError, match="posture_kv"):
        DecouplingController(robot, task, posture_kv=float("nan"))
    with pytest.raises(InputError, match="3 numbers each"):
        DecouplingController(robot, Line())
    ctrl = DecouplingController(robot, task)
    with pytest.raises(InputError, match="disturbance has 4 components; this robot's w has 5"):
        simulate(robot, ctrl, disturbance=Pulse(), duration=0.1)
    with pytest.raises(InputError, match="initial_coordinates must have shape"):
        simulate(robot, ctrl, initial_coordinates=np.zeros(7), duration=0.1)


def test_arm_on_platform_is_the_platform_plus_the_arm():
    """The Panda on the paper's platform weighs the platform's parts plus the Panda's links, its base
    sits at (xb, yb) on the deck, and clashing arm names get the arm's prefix."""
    import pinocchio as pin

    from mm_pin import PaperParams
    from mm_pin.robots import ARMS, _unique_names, _urdf_path
    from mm_pin.urdf import arm_mount_height

    p = PaperParams()
    robot = MobileManipulator.paper_platform_with_arm("panda", p)
    panda = pin.buildModelFromUrdf(_urdf_path(ARMS["panda"].urdf))
    assert robot.total_mass() == pytest.approx(p.mc + 2 * p.mw + sum(i.mass for i in panda.inertias), rel=1e-12)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.configuration())
    base = data.oMf[robot.model.getFrameId("panda_link0")].translation
    assert np.allclose(base, [p.xb, p.yb, arm_mount_height(p)], atol=1e-12)
    _unique_names(panda, {"panda_link0", "panda_joint1"}, "panda_")
    assert panda.existFrame("panda_panda_link0") and panda.names[1] == "panda_panda_joint1"


def test_the_robots_own_evaluation_methods_are_its_default_workspaces(robot):
    """``robot.refresh`` and ``robot.arm_relative_acceleration`` evaluate in ``robot.workspace``: the
    same numbers as Pinocchio's own CRBA and nonlinear effects, and as a fresh workspace."""
    import pinocchio as pin

    fresh = robot.create_workspace()
    for _, q, zeta in random_states(robot, 2, seed=5):
        v = robot.S @ zeta
        robot.refresh(q, v)
        data = robot.model.createData()
        assert np.allclose(np.triu(robot.data.M), np.triu(pin.crba(robot.model, data, q)), rtol=0, atol=1e-12)
        assert np.allclose(robot.data.nle, pin.nonLinearEffects(robot.model, data, q, v), rtol=0, atol=1e-10)
        got, want = robot.arm_relative_acceleration(q, zeta), fresh.arm_relative_acceleration(q, zeta)
        assert np.array_equal(got.vector, want.vector) and np.any(got.vector != 0.0)


def test_an_arm_on_the_platform_draws_its_locked_fingers_on_the_joint_that_carries_them():
    """The Panda on the platform locks its two finger joints: its visual geometry lives on the robot's own
    (reduced) joints, the fingers and the hand on ``panda_joint7``, none on a joint the model no longer has."""
    robot = MobileManipulator.from_name("panda-on-platform")
    assert set(robot.locked) == {"panda_finger_joint1", "panda_finger_joint2"}
    visuals = robot.visual_model().geometryObjects
    assert all(0 <= g.parentJoint < robot.model.njoints for g in visuals)
    carried = {g.name: robot.model.names[g.parentJoint] for g in visuals if "finger" in g.name or "hand" in g.name}
    assert carried == {"panda_hand_0": "panda_joint7", "panda_leftfinger_0": "panda_joint7",
                       "panda_rightfinger_0": "panda_joint7"}


def test_an_example_robot_has_no_orientation_rows_unless_asked_and_finds_its_meshes():
    """``from_name("tiago")`` tracks the end point only (orientation rows are opt-in) and resolves its
    meshes in example-robot-data's folder."""
    tiago = MobileManipulator.from_name("tiago")
    assert tiago.orientation is False and tiago.outputs(tiago.configuration_from_coordinates(tiago.home),
                                                         np.zeros(tiago.nzeta)).Phi.shape[0] == 5
    assert any(Path(d, "tiago_description").is_dir() for d in tiago.package_dirs)
    assert MobileManipulator.from_name("tiago", orientation=True).orientation is True
