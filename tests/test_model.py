"""MobileManipulator construction: from_urdf on other descriptions of the same kind."""

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from conftest import OTHER_PARAMS, random_states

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


def test_the_input_matrix_is_the_identity_and_the_model_says_so_whatever_the_axes_signs(tmp_path):
    """Each torque drives its own ``zeta`` entry with the joint's axis sign on both sides, so
    ``Q = S^T B`` is exactly the identity, for axes flipped either way and for a spatial arm; the
    model says so (``Q_is_identity``, the flag the controllers, the QP and the kernel read to skip
    solving with ``Q``)."""

    def flip(root):
        for joint in root.iter("joint"):
            if joint.get("name") in ("wheel_left_joint", "arm_joint1"):
                joint.find("axis").set("xyz", "0 -1 0" if joint.get("name").startswith("wheel") else "0 0 -1")

    path = tmp_path / "flipped.urdf"
    path.write_text(_edit(flip))
    flipped = MobileManipulator.from_urdf(path)
    assert flipped.signs.tolist() == [1.0, -1.0, -1.0, 1.0]
    for robot in (MobileManipulator.paper(), flipped, MobileManipulator.from_name("tiago")):
        assert np.array_equal(robot.Q, np.eye(robot.nzeta))
        assert robot.Q_is_identity is True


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


def test_arm_on_platform_is_built_on_the_given_parameters():
    """Other platform parameters (a 0.1 m wheel, a 60 kg chassis, the arm base at (0.05, 0.02)) reach the
    Panda on the platform: its wheel radius and mass are theirs, and the arm base sits at their (xb, yb)
    at r + 0.06 + 0.015 m above P0 (the deck over a 0.1 m wheel)."""
    import pinocchio as pin

    from mm_pin import PaperParams
    from mm_pin.robots import ARMS, _urdf_path

    p = PaperParams(r=0.1, mc=60.0, xb=0.05, yb=0.02)
    robot = MobileManipulator.paper_platform_with_arm("panda", p)
    panda = pin.buildModelFromUrdf(_urdf_path(ARMS["panda"].urdf))
    assert robot.r == pytest.approx(0.1)
    assert robot.total_mass() == pytest.approx(60.0 + 2 * p.mw + sum(i.mass for i in panda.inertias), rel=1e-9)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.configuration())
    base = data.oMf[robot.model.getFrameId("panda_link0")].translation
    p0 = data.oMf[robot.model.getFrameId("P0")].translation
    assert base - p0 == pytest.approx([0.05, 0.02, 0.1 + 0.06 + 0.015], abs=1e-9)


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


def _link(root, name):
    return next(lk for lk in root.iter("link") if lk.get("name") == name)


def test_wheel_radius_is_read_from_the_collision_before_the_visual(tmp_path):
    """A wheel whose collision cylinder (r = 0.075 m, what touches the floor) is drawn with a larger
    visual cylinder (0.09 m) rolls on the collision radius, and the note says so."""

    def bigger_visuals(root):
        for side in ("wheel_right", "wheel_left"):
            _link(root, side).find("visual/geometry/cylinder").set("radius", "0.09")

    robot = MobileManipulator.from_urdf(_write(tmp_path, "visual.urdf", bigger_visuals))
    assert robot.r == pytest.approx(0.075, rel=1e-12)
    assert any("collision" in note and "0.09" not in note for note in robot.notes if "radius" in note)


def test_wheel_radius_is_read_from_the_collision_mesh_before_the_visual_mesh(tmp_path):
    """A wheel drawn only by meshes (no cylinder or sphere): a collision disc of r = 0.075 m, what
    touches the floor, and a larger visual disc of 0.09 m listed first in the link. It rolls on the
    collision mesh's radius, and the note names that mesh."""
    from ros_tree import cylinder_stl

    collision, visual = tmp_path / "collision_wheel.stl", tmp_path / "visual_wheel.stl"
    collision.write_text(cylinder_stl(0.075, 0.04))
    visual.write_text(cylinder_stl(0.09, 0.04))

    def mesh_wheels(root):
        for side in ("wheel_right", "wheel_left"):
            link = _link(root, side)
            for tag, stl in (("visual", visual), ("collision", collision)):
                element = link.find(tag)  # the first one: the visual holding the wheel's cylinder
                element.find("origin").set("rpy", "0 0 0")  # the STL disc's axis is already y, the wheel axis
                geometry = element.find("geometry")
                geometry.remove(geometry.find("cylinder"))
                ET.SubElement(geometry, "mesh", filename=str(stl))

    robot = MobileManipulator.from_urdf(_write(tmp_path, "meshes.urdf", mesh_wheels))
    assert robot.r == pytest.approx(0.075, rel=1e-3)
    notes = [note for note in robot.notes if "radius" in note]
    assert any("collision_wheel.stl" in note for note in notes), notes
    assert not any("visual_wheel.stl" in note for note in notes), notes


def _add_link(root, name, parent, joint, kind, *, origin="0 0 0.2", mass="0.5", inertia=("0.001",) * 3,
              limit=None):
    link = ET.SubElement(root, "link", name=name)
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "mass", value=mass)
    ixx, iyy, izz = inertia
    ET.SubElement(inertial, "inertia", ixx=ixx, iyy=iyy, izz=izz, ixy="0", ixz="0", iyz="0")
    j = ET.SubElement(root, "joint", name=joint, type=kind)
    ET.SubElement(j, "parent", link=parent)
    ET.SubElement(j, "child", link=name)
    ET.SubElement(j, "origin", xyz=origin, rpy="0 0 0")
    if kind != "fixed":
        ET.SubElement(j, "axis", xyz="0 0 1")
    if limit is not None:
        ET.SubElement(j, "limit", lower=limit[0], upper=limit[1], effort="10", velocity="1")


def test_a_joint_locked_at_its_lower_limit_is_reported_with_its_unit(tmp_path, caplog):
    """A revolute joint whose limits [0.25, 0.5] rad exclude 0, left to the default lock, is locked at
    its lower limit with one warning that gives the joint, the value and the limits in radians."""

    def flag(root):
        _add_link(root, "flag", "platform", "flag_joint", "revolute", limit=("0.25", "0.5"))

    with caplog.at_level("WARNING", logger="mm_pin"):
        robot = MobileManipulator.from_urdf(_write(tmp_path, "flag.urdf", flag))
    assert robot.locked == {"flag_joint": 0.25}
    warned = [r.getMessage() for r in caplog.records if "flag_joint" in r.getMessage()]
    assert len(warned) == 1
    assert "0.25 rad" in warned[0] and "[0.25, 0.5] rad" in warned[0], warned[0]


def test_dropped_dummy_inertias_say_whether_the_joint_is_fixed_or_locked(tmp_path):
    """Two gripper-like links with a dummy inertia (mass 0, tensor 1) welded into ``link2``, one on a
    fixed joint and one on a movable joint that is locked: each is dropped with a note that names its
    joint as fixed, or as locked."""

    def fingers(root):
        dummy = dict(mass="0", inertia=("1", "1", "1"))
        _add_link(root, "pad", "link2", "pad_fixed", "fixed", origin="0.4 0 0", **dummy)
        _add_link(root, "finger", "link2", "finger_joint", "revolute", origin="0.4 0 0", limit=("-1", "1"),
                  **dummy)

    robot = MobileManipulator.from_urdf(_write(tmp_path, "fingers.urdf", fingers))
    dropped = {note.split("'")[1]: note for note in robot.notes if "dropped" in note}
    assert set(dropped) == {"pad", "finger"}
    assert "fixed joint 'pad_fixed'" in dropped["pad"]
    assert "locked joint 'finger_joint'" in dropped["finger"]


def _with_link2_mesh(filename: str) -> str:
    def mesh(root):
        geometry = _link(root, "link2").find("visual/geometry")
        for shape in list(geometry):
            geometry.remove(shape)
        ET.SubElement(geometry, "mesh", filename=filename)

    return _edit(mesh)


def test_a_file_url_mesh_that_exists_is_found(tmp_path):
    """A visual mesh named ``file:///abs/path`` is the file at that path: not reported missing, and
    named by its absolute path for the loader."""
    from mm_pin.description import resolve_meshes

    stl = tmp_path / "arm.stl"
    stl.write_text("solid arm\nendsolid arm\n")
    out, missing = resolve_meshes(_with_link2_mesh(f"file://{stl}"), [])
    assert missing == []
    filenames = [m.get("filename") for m in ET.fromstring(out).iter("mesh")]
    assert filenames == [str(stl.resolve())]


@pytest.mark.parametrize("placeholders", [False, True])
@pytest.mark.parametrize("mesh", ['<mesh/>', '<mesh filename=""/>'])
def test_a_visual_mesh_naming_no_file_is_an_error_naming_its_link(tmp_path, mesh, placeholders):
    """A visual ``<mesh>`` without a file name (no ``filename``, or an empty one) cannot be drawn, placeholders
    or not: the visual geometry is a UrdfError naming the link (it used to vanish from the drawing with
    urdfdom's C++ lines on the terminal, or to be reported as the mesh "<the URDF's folder>/" of no link)."""
    from mm_pin.description import resolve_meshes

    def unnamed(root):
        geometry = _link(root, "link2").find("visual/geometry")
        for shape in list(geometry):
            geometry.remove(shape)
        geometry.append(ET.fromstring(mesh))

    with pytest.raises(UrdfError, match=r"^link 'link2': a visual <mesh> names no file"):
        resolve_meshes(_edit(unnamed), [str(tmp_path)], placeholders=placeholders)
    robot = MobileManipulator.from_urdf(_write(tmp_path, "unnamed.urdf", unnamed))  # the model needs no mesh
    with pytest.raises(UrdfError, match=r"link 'link2': a visual <mesh> names no file"):
        robot.visual_model(placeholders=placeholders)


def test_a_missing_mesh_is_drawn_as_the_collision_shape_not_another_visual(tmp_path):
    """The placeholder of a missing visual mesh is the link's collision shape (a sphere here), even when
    the link has a second visual of another primitive (a box) listed before the collision."""
    from mm_pin.description import resolve_meshes

    def two_visuals(root):
        link = _link(root, "link2")
        visual = ET.SubElement(link, "visual")
        ET.SubElement(ET.SubElement(visual, "geometry"), "box", size="0.3 0.2 0.1")
        collision = link.find("collision")
        link.remove(collision)
        link.append(collision)  # after both visuals
        collision.find("geometry").remove(collision.find("geometry/cylinder"))
        ET.SubElement(collision.find("geometry"), "sphere", radius="0.05")

    xml = ET.tostring(ET.fromstring(_with_link2_mesh("meshes/none.stl")), encoding="unicode")
    root = ET.fromstring(xml)
    two_visuals(root)
    out, missing = resolve_meshes(ET.tostring(root, encoding="unicode"), [str(tmp_path)], placeholders=True)
    assert missing == ["meshes/none.stl"]
    first = _link(ET.fromstring(out), "link2").find("visual/geometry")
    assert [shape.tag for shape in first] == ["sphere"]


def test_an_unreadable_mesh_named_by_a_relative_path_is_reported_with_its_link(tmp_path):
    """A malformed mesh file that the description names by a relative path with ``..`` in it: the
    visual geometry's error names the file and the link that uses it."""
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "arm.dae").write_text("<not collada")
    path = tmp_path / "rel.urdf"
    path.write_text(_with_link2_mesh("./meshes/../meshes/arm.dae"))
    robot = MobileManipulator.from_urdf(path)
    with pytest.raises(UrdfError, match=r"arm\.dae of link 'link2': "):
        robot.visual_model()


def test_a_mesh_that_cannot_be_opened_is_named_once_with_why(tmp_path):
    """A visual mesh path that exists but is not a file (a folder): the error is one clause naming the
    path once, its link and that it cannot be read, not the loader's restatement of the path."""
    folder = tmp_path / "deck.stl"
    folder.mkdir()
    path = tmp_path / "folder.urdf"
    path.write_text(_with_link2_mesh(str(folder)))
    with pytest.raises(UrdfError) as info:
        MobileManipulator.from_urdf(path).visual_model()
    message = str(info.value)
    assert f"mesh {folder} of link 'link2': it cannot be read" in message
    assert message.count(str(folder)) == 1, message


@pytest.mark.parametrize("raised", ["end_point_fixed", "arm_joint2"])
def test_default_reference_point_of_a_planar_arm_uses_the_planar_link_lengths(tmp_path, raised):
    """Without a P_r frame, a planar two-joint arm's reference point is ``(sqrt(l1^2 + l2^2) + xb, yb)``
    with the link lengths in the plane: an end point 5 cm above the last link's axis (a tool's height)
    does not lengthen ``l2``, and a second joint 5 cm above the first (a stacked link) does not lengthen
    ``l1``."""

    def raised_tip(root):
        for tag in ("link", "joint"):
            for el in list(root.iter(tag)):
                if el.get("name") in {"P_r", "P_r_fixed"}:
                    root.remove(el)
        _joint(root, raised).find("origin").set("xyz", "0.4 0 0.05")

    robot = MobileManipulator.from_urdf(_write(tmp_path, "tip.urdf", raised_tip), reference_frame=None)
    assert robot.reference_point == pytest.approx((math.hypot(0.4, 0.4) + 0.01, -0.01), abs=1e-12)


def test_default_reference_point_of_a_planar_arm_is_measured_from_an_axle_off_the_platforms_origin(tmp_path):
    """Without a P_r frame, on a platform whose wheel axle's midpoint P0 lies 0.1 m behind and 0.02 m left of
    the platform link's origin (its P0 frame moved with it): the reference point is the arm's reach ahead of the
    arm base, measured from P0, ``(sqrt(l1^2 + l2^2) + 0.01 + 0.1, -0.01 - 0.02)``."""

    def offset_axle(root):
        for tag in ("link", "joint"):
            for el in list(root.iter(tag)):
                if el.get("name") in {"P_r", "P_r_fixed"}:
                    root.remove(el)
        for name, y in (("wheel_right_joint", -0.171 + 0.02), ("wheel_left_joint", 0.171 + 0.02)):
            _joint(root, name).find("origin").set("xyz", f"-0.1 {y} 0.075")
        _joint(root, "P0_fixed").find("origin").set("xyz", "-0.1 0.02 0")

    robot = MobileManipulator.from_urdf(_write(tmp_path, "axle.urdf", offset_axle), reference_frame=None)
    assert robot.reference_point == pytest.approx((math.hypot(0.4, 0.4) + 0.11, -0.03), abs=1e-12)


@pytest.mark.parametrize("norm", [0.5, 1.5, 1.0 + 1e-6])
def test_a_configuration_off_the_unit_circle_is_refused(robot, norm):
    """A ``q`` whose planar root ``(cos phi, sin phi)`` has norm ``norm`` (not 1) is an InputError naming
    the root joint, however far from 1 the norm is."""
    from mm_pin import InputError

    q = robot.configuration(0.1, 0.2, 0.3, 0.0, 0.0, 0.4, -0.5)
    j = robot.root_q + 2
    q[j:j + 2] *= norm
    with pytest.raises(InputError, match="'root_joint'.*not 1"):
        robot.check_configuration(q)
    robot.check_configuration(robot.configuration(0.1, 0.2, 0.3, 0.0, 0.0, 0.4, -0.5))


def test_every_cos_sin_pair_is_held_to_the_unit_circle_to_its_tolerance_and_named():
    """Each ``(cos, sin)`` pair of ``q`` (the planar root and both continuous wheels of the paper's
    robot) is checked on its own: off the circle by 2e-9 (either way) it is an InputError naming that
    joint and its norm, within 1e-10 it is accepted (rounding of a configuration built elsewhere); the
    arm's one-number coordinates are no pair, whatever their values."""
    from mm_pin import InputError

    robot = MobileManipulator.paper()
    q0 = robot.configuration(0.1, 0.2, 0.3, 0.7, -0.4, 2.5, -3.0)
    pairs = {"root_joint": robot.root_q + 2, "wheel_right_joint": robot.idx_q[0],
             "wheel_left_joint": robot.idx_q[1]}
    assert robot.nq_joint[:2] == (2, 2) and robot.nq_joint[2:] == (1, 1)
    for name, j in pairs.items():
        for factor in (1.0 + 2e-9, 1.0 - 2e-9):
            q = q0.copy()
            q[j:j + 2] *= factor
            with pytest.raises(InputError, match=f"joint '{name}' has .cos, sin. = .* of norm 1, not 1"):
                robot.check_configuration(q)
        for factor in (1.0 + 1e-10, 1.0 - 1e-10):
            q = q0.copy()
            q[j:j + 2] *= factor
            assert np.array_equal(robot.check_configuration(q), q)


def test_a_urdf_robot_rebuilt_from_its_metadata_keeps_its_locks_and_orientation():
    """A URDF robot with its head locked away from neutral and orientation outputs: the robot rebuilt
    from its metadata locks the head at the same values and has the orientation rows too."""
    from mm_pin.description import example_robot_data_dirs
    from mm_pin.robots import PRESETS, _urdf_path

    p = PRESETS["tiago"]
    locked = {"head_1_joint": 0.3, "head_2_joint": -0.25}
    robot = MobileManipulator.from_urdf(_urdf_path(p.urdf), wheel_joints=p.wheel_joints, arm_joints=p.arm_joints,
                                        end_frame=p.end_frame, reference_point=p.reference_point, locked=locked,
                                        package_dirs=example_robot_data_dirs(), home=p.home, orientation=True)
    again = MobileManipulator.from_metadata({"robot": robot.describe()})
    assert again.locked == locked
    assert again.orientation is True and again.n_outputs == robot.n_outputs == 8


def _bare_link_urdf(link_body: str, extra: str = "") -> str:
    """A one-link robot whose link ``body`` has ``link_body`` inside it."""
    return f'<robot name="r"><link name="body">{link_body}</link>{extra}</robot>'


def test_a_placeholder_box_has_the_size_its_inertia_implies(tmp_path):
    """A missing visual mesh on a link without a collision shape is drawn as the uniform box whose mass
    and principal moments the link's inertial gives: 0.2 x 0.3 x 0.4 m for a 2 kg box of those sides."""
    from mm_pin.description import resolve_meshes

    m, (a, b, c) = 2.0, (0.2, 0.3, 0.4)
    ixx, iyy, izz = m * (b * b + c * c) / 12, m * (a * a + c * c) / 12, m * (a * a + b * b) / 12
    xml = _bare_link_urdf(
        f'<inertial><mass value="{m}"/><inertia ixx="{ixx}" iyy="{iyy}" izz="{izz}" ixy="0" ixz="0" iyz="0"/>'
        '</inertial><visual><geometry><mesh filename="meshes/none.stl"/></geometry></visual>')
    out, missing = resolve_meshes(xml, [str(tmp_path)], placeholders=True)
    assert missing == ["meshes/none.stl"]
    box = ET.fromstring(out).find("link/visual/geometry/box")
    assert [float(s) for s in box.get("size").split()] == pytest.approx([a, b, c], rel=1e-4)


def test_a_missing_visual_mesh_is_drawn_as_a_collision_mesh_found_in_a_package(tmp_path):
    """The placeholder of a missing visual mesh is the link's collision mesh when that one is found as a
    ``package://`` file through the package index (not through package_dirs)."""
    from ros_tree import PACKAGE_XML

    from mm_pin.description import resolve_meshes
    from mm_pin.packages import PackageIndex

    pkg = tmp_path / "src" / "some-folder"
    (pkg / "meshes").mkdir(parents=True)
    (pkg / "package.xml").write_text(PACKAGE_XML.format(name="parts"))
    part = pkg / "meshes" / "part.stl"
    part.write_text("solid part\nendsolid part\n")
    xml = _bare_link_urdf('<visual><geometry><mesh filename="package://parts/meshes/none.stl"/></geometry></visual>'
                          '<collision><geometry><mesh filename="package://parts/meshes/part.stl"/></geometry>'
                          '</collision>')
    out, missing = resolve_meshes(xml, [], PackageIndex([tmp_path / "src"], environ={}), placeholders=True)
    assert missing == ["package://parts/meshes/none.stl"]
    assert ET.fromstring(out).find("link/visual/geometry/mesh").get("filename") == str(part.resolve())


def test_the_placeholder_warning_says_where_it_looked(tmp_path, caplog):
    """The one warning about meshes drawn as placeholders names the places searched: the package_dirs
    without a package index, the index's folders with one."""
    import pinocchio as pin

    from mm_pin.description import urdf_visuals
    from mm_pin.packages import PackageIndex

    xml = _bare_link_urdf('<visual><geometry><mesh filename="meshes/none.stl"/></geometry></visual>')
    full = pin.buildModelFromXML(xml)
    for packages, where in ((None, f"package_dirs ['{tmp_path}']"),
                            (PackageIndex([tmp_path / "pkgs"], environ={}), f"package folders ({tmp_path / 'pkgs'})")):
        caplog.clear()
        with caplog.at_level("WARNING", logger="mm_pin"):
            geom = urdf_visuals(xml, full, [], pin.neutral(full), [str(tmp_path)], packages)(None, placeholders=True)
        warned = [r.getMessage() for r in caplog.records if "placeholder" in r.getMessage()]
        assert len(warned) == 1 and where in warned[0], warned
        assert geom.ngeoms == 1


def test_the_placeholder_warning_counts_and_lists_every_missing_mesh_once(tmp_path, caplog):
    """Two links whose mesh files are both missing: one warning, "2 mesh files", and its list (between "size): "
    and " (looked in") is those two files, comma-separated, in the description's order."""
    import pinocchio as pin

    from mm_pin.description import urdf_visuals

    xml = ('<robot name="r"><link name="body"><visual><geometry><mesh filename="meshes/first.stl"/></geometry>'
           '</visual></link><link name="arm"><visual><geometry><mesh filename="meshes/second.stl"/></geometry>'
           '</visual></link><joint name="j" type="fixed"><parent link="body"/><child link="arm"/></joint></robot>')
    full = pin.buildModelFromXML(xml)
    with caplog.at_level("WARNING", logger="mm_pin"):
        urdf_visuals(xml, full, [], pin.neutral(full), [str(tmp_path)])(None, placeholders=True)
    [warned] = [r.getMessage() for r in caplog.records if "placeholder" in r.getMessage()]
    assert warned.startswith("2 mesh files not found, drawn as placeholders"), warned
    listed = warned.split("size): ", 1)[1].split(" (looked in ", 1)[0].split(", ")
    assert [name.rsplit("/", 1)[-1] for name in listed] == ["first.stl", "second.stl"], warned


def test_a_mesh_not_found_on_no_link_is_named_by_its_path_and_the_reason():
    """A loader's "Mesh ... could not be found." for a path no link names: the message is the path followed
    directly by the reason, nothing between them."""
    from mm_pin.description import mesh_failure

    out = mesh_failure("Mesh /nowhere/x.stl could not be found.", build_urdf())
    assert out == "mesh /nowhere/x.stl: the file is not found"


def test_a_wheel_link_without_any_shape_says_so_without_a_reason_list():
    """A wheel joint whose child link has no visual or collision: no radius, and the reason ends with what
    is missing (there are no meshes to explain)."""
    from mm_pin.description import wheel_radii

    xml = _bare_link_urdf("", '<link name="w"/><joint name="wj" type="continuous"><parent link="body"/>'
                              '<child link="w"/><axis xyz="0 1 0"/></joint>')
    [(radius, why)] = wheel_radii(xml, ["wj"])
    assert radius is None
    assert why.endswith("has no cylinder, sphere or disc mesh"), why


def test_a_wheel_link_without_a_radius_lists_each_of_its_meshes_reasons_once_in_order(tmp_path):
    """A wheel link whose collision and first visual name the same missing file and whose second visual
    is a box mesh (no disc): no radius, and the reason lists why not for each mesh once, collision
    first, in the order met, after what is missing."""
    from ros_tree import box_stl

    from mm_pin.description import wheel_radii

    (tmp_path / "box.stl").write_text(box_stl(0.2, 0.04, 0.3))
    meshes = [("collision", "gone.stl"), ("visual", "gone.stl"), ("visual", "box.stl")]
    shapes = "".join(f'<{tag}><geometry><mesh filename="{name}"/></geometry></{tag}>' for tag, name in meshes)
    xml = _bare_link_urdf("", f'<link name="w">{shapes}</link><joint name="wj" type="continuous">'
                              '<parent link="body"/><child link="w"/><axis xyz="0 1 0"/></joint>')
    [(radius, why)] = wheel_radii(xml, ["wj"], [str(tmp_path)])
    assert radius is None
    head = "link 'w' has no cylinder, sphere or disc mesh ("
    assert why.startswith(head) and why.endswith(")"), why
    reasons = why[len(head):-1].split("; ")
    assert len(reasons) == 2 and reasons[0] == "mesh gone.stl not found", why
    assert reasons[1].startswith("mesh box.stl is not a disc about the wheel axis"), why


def test_a_wheel_joint_named_like_a_link_is_still_read_from_its_joint():
    """URDF links and joints have separate names: a wheel joint named like a link (listed before it) still
    gives the radius of its child link's cylinder."""
    from mm_pin.description import wheel_radii

    xml = _bare_link_urdf("", '<link name="wheel"/><link name="tyre"><collision><geometry>'
                              '<cylinder radius="0.12" length="0.03"/></geometry></collision></link>'
                              '<joint name="wheel" type="continuous"><parent link="body"/><child link="tyre"/>'
                              '<axis xyz="0 1 0"/></joint>')
    [(radius, why)] = wheel_radii(xml, ["wheel"])
    assert radius == pytest.approx(0.12) and "cylinder" in why


def test_a_given_reference_point_is_where_the_robot_puts_its_reference_frame(tmp_path):
    """``reference_point=(lx, ly)`` on a file that has its own P_r frame, and on a robot whose P0 is not at
    its root's height: the frame the robot names as its reference sits at (lx, ly) from P0, and
    ``reference_point`` reports (lx, ly)."""
    from conftest import lifted_tiago

    from mm_pin.robots import PRESETS
    from mm_pin.urdf import DEFAULT_URDF

    given = MobileManipulator.from_urdf(DEFAULT_URDF, reference_point=(0.3, 0.1))
    tiago = lifted_tiago(tmp_path)
    for robot, point in ((given, (0.3, 0.1)), (tiago, PRESETS["tiago"].reference_point)):
        m = robot.model
        pr = m.frames[m.getFrameId(robot.reference_frame)].placement.translation
        p0 = m.frames[m.getFrameId(robot.p0_frame)].placement.translation
        assert (pr - p0)[:2] == pytest.approx(point, abs=1e-9)
        assert robot.reference_point == pytest.approx(point, abs=1e-9)


def test_a_non_finite_mass_matrix_names_its_rows():
    """A P with a NaN in the row of dtheta1: the problem is named with that row and no other."""
    from mm_pin.urdf import DEFAULT_URDF

    robot = MobileManipulator.from_urdf(DEFAULT_URDF)
    P = np.eye(4)
    P[2, 3] = np.nan
    problem = robot.mass_matrix_problem(P)
    assert problem.endswith("non-finite entries in the rows of dtheta1"), problem


def test_an_ill_conditioned_mass_matrix_blames_its_smallest_and_largest_rows_by_joint():
    """A P whose smallest diagonal entry is in the row of dtheta2 and largest in that of dtheta_l, on a
    robot from a file (no paper parameters): both rows are named, with their joints."""
    from mm_pin.urdf import DEFAULT_URDF

    robot = MobileManipulator.from_urdf(DEFAULT_URDF)
    problem = robot.mass_matrix_problem(np.diag([1.0, 5.0, 1.0, 1e-13]))
    assert "from 1e-13 (dtheta2) to 5 (dtheta_l)" in problem, problem
    assert "dtheta2 of joint 'arm_joint2'" in problem and "dtheta_l of joint 'wheel_left_joint'" in problem


# ---- the constructor's checks, on the paper's description edited one way at a time ------------------------------

def _paper_model(transform=None):
    """Pinocchio's model (planar root, nothing locked) of the paper's URDF, edited by ``transform``."""
    from mm_pin.description import build_model

    return build_model(_edit(transform) if transform is not None else build_urdf(), "<test>")


def _construct(model, **changes):
    """``MobileManipulator(model, ...)`` with the paper's joint and frame names, r = 0.075 m and P_r at
    (0.5, 0) m, changed by ``changes``."""
    kwargs = dict(wheel_joints=("wheel_right_joint", "wheel_left_joint"), arm_joints=("arm_joint1", "arm_joint2"),
                  end_frame="end_point", wheel_radius=0.075, reference_point=(0.5, 0.0))
    kwargs.update(changes)
    return MobileManipulator(model, **kwargs)


@pytest.mark.parametrize("wheels", [("wheel_right_joint",), ("wheel_right_joint", "wheel_left_joint", "arm_joint1")])
def test_the_constructor_takes_exactly_two_wheels(wheels):
    """One wheel joint, or three, is a UrdfError asking for exactly two (right, left)."""
    with pytest.raises(UrdfError, match="exactly two wheel joints"):
        _construct(_paper_model(), wheel_joints=wheels, arm_joints=("arm_joint2", "arm_joint1"))


def test_a_root_joint_other_than_planar_is_refused():
    """A model whose ``root_joint`` is a free flyer (6 DoF) is a UrdfError: the platform moves in the plane."""
    import pinocchio as pin

    model = pin.buildModelFromXML(build_urdf(), pin.JointModelFreeFlyer(), "root_joint")
    with pytest.raises(UrdfError, match="root joint must be pinocchio.JointModelPlanar"):
        _construct(model)
    assert _construct(_paper_model()).nzeta == 4


def test_a_joint_left_in_the_model_that_is_neither_wheel_nor_arm_is_named():
    """A model that still has a caster joint (not locked out of it) is a UrdfError naming that joint."""

    def caster(root):
        _add_link(root, "caster", "platform", "caster_joint", "continuous", origin="-0.2 0 0.05")

    with pytest.raises(UrdfError, match=r"joints \['caster_joint'\] are neither the wheels nor the arm"):
        _construct(_paper_model(caster))


def test_an_arm_joint_of_several_degrees_of_freedom_is_refused():
    """An arm joint that is a URDF ``floating`` joint (6 DoF) is a UrdfError naming it and its DoF."""
    with pytest.raises(UrdfError, match="'arm_joint2' has 6 degrees of freedom"):
        _construct(_paper_model(lambda root: _joint(root, "arm_joint2").set("type", "floating")))


def test_a_wheel_must_hang_on_the_platform(tmp_path):
    """A wheel joint on the arm's first link (moved by ``arm_joint1``) is a UrdfError naming that joint."""
    path = _write(tmp_path, "hung.urdf",
                  lambda root: _joint(root, "wheel_left_joint").find("parent").set("link", "link1"))
    with pytest.raises(UrdfError, match="'wheel_left_joint' must be attached to the platform.*'arm_joint1'"):
        MobileManipulator.from_urdf(path)


def test_a_prismatic_wheel_is_refused(tmp_path):
    """A wheel joint that slides (prismatic) is a UrdfError: a wheel must turn."""

    def slide(root):
        joint = _joint(root, "wheel_left_joint")
        joint.set("type", "prismatic")
        ET.SubElement(joint, "limit", lower="-0.1", upper="0.1", effort="10", velocity="1")

    with pytest.raises(UrdfError, match="'wheel_left_joint' is prismatic"):
        MobileManipulator.from_urdf(_write(tmp_path, "slide.urdf", slide))


def test_two_wheels_at_one_centre_are_refused():
    """Both wheel joints at the same point (no axle to turn about) is a UrdfError giving the centre."""
    same = _paper_model(lambda root: _joint(root, "wheel_left_joint").find("origin").set("xyz", "0 -0.171 0.075"))
    with pytest.raises(UrdfError, match=r"have the same centre \[0.0, -0.171, 0.075\]"):
        _construct(same)


@pytest.mark.parametrize(("right", "left", "axis"), [
    ("-0.171 0 0.075", "0.171 0 0.075", "1 0 0"),  # an axle along x, the platform's forward direction
    ("0 -0.171 0.075", "0 0.171 0.1092", "0 1 0.1"),  # an axle rising by 0.1 rad across the platform
])
def test_an_axle_off_the_platforms_y_axis_is_refused(right, left, axis):
    """Wheel axes collinear with the line through the wheel centres, that line not along the platform's y
    axis (along x, or tilted 0.1 rad up in z): a UrdfError, unless wheel_axis_tolerance admits the tilt,
    which a note then reports."""

    def axle(root):
        for name, xyz in (("wheel_right_joint", right), ("wheel_left_joint", left)):
            _joint(root, name).find("origin").set("xyz", xyz)
            _joint(root, name).find("axis").set("xyz", axis)

    model = _paper_model(axle)
    with pytest.raises(UrdfError, match="axle must lie along the platform link's y axis"):
        _construct(model)
    if axis == "0 1 0.1":
        robot = _construct(_paper_model(axle), wheel_axis_tolerance=0.2)
        assert any("taken as exactly collinear" in note for note in robot.notes), robot.notes


def test_a_half_track_is_checked_on_both_sides_of_the_wheel_joints():
    """``half_track`` equal to half the wheel joints' distance (0.171 m) is accepted; one 1 mm shorter or
    longer is a UrdfError."""
    model = _paper_model()
    assert _construct(model, half_track=0.171).b == pytest.approx(0.171, abs=1e-12)
    for wrong in (0.170, 0.172):
        with pytest.raises(UrdfError, match=f"half_track={wrong} m disagrees"):
            _construct(_paper_model(), half_track=wrong)


def test_a_p0_frame_must_be_a_frame_of_the_platform_aligned_with_it(tmp_path):
    """``p0_frame`` naming a frame on the arm (``end_point``), or a P0 frame turned 0.1 rad about z, is a
    UrdfError."""
    from mm_pin.urdf import DEFAULT_URDF

    with pytest.raises(UrdfError, match="'end_point' must be fixed to the platform"):
        MobileManipulator.from_urdf(DEFAULT_URDF, p0_frame="end_point")
    path = _write(tmp_path, "turned.urdf", lambda root: _joint(root, "P0_fixed").find("origin").set("rpy", "0 0 0.1"))
    with pytest.raises(UrdfError, match="'P0' must be aligned with the platform link"):
        MobileManipulator.from_urdf(path)


def test_a_derived_p0_is_the_frame_the_robot_names_when_the_file_has_another_p0(tmp_path):
    """With ``p0_frame=None`` on a file whose own ``P0`` frame is off the axle, the robot adds its derived
    P0 under a name of its own: looking up ``robot.p0_frame`` gives the derived frame, on the axle."""
    path = _write(tmp_path, "p0.urdf", lambda root: _joint(root, "P0_fixed").find("origin").set("xyz", "0.06 0 0"))
    robot = MobileManipulator.from_urdf(path, p0_frame=None)
    m = robot.model
    assert robot.p0_frame != "P0" and m.getFrameId(robot.p0_frame) == robot.frame_p0
    assert m.frames[robot.frame_p0].placement.translation == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)


def test_a_spatial_arm_of_two_joints_is_refused():
    """A two-joint arm whose elbow turns about y (spatial: 3 end-point rows) is a UrdfError: two joints
    cannot move three output rows."""
    with pytest.raises(UrdfError, match="outputs have 3 rows .* only 2 joints"):
        _construct(_paper_model(lambda root: _joint(root, "arm_joint2").find("axis").set("xyz", "0 1 0")))


def test_a_reference_point_farther_than_the_length_bound_is_refused():
    """``reference_point`` up to PARAMETER_RANGES['length']'s bound from P0 in x or in y is accepted, 1 %
    beyond it in either is an InputError."""
    from mm_pin import InputError
    from mm_pin.params import PARAMETER_RANGES

    far = PARAMETER_RANGES["length"][1]
    assert _construct(_paper_model(), reference_point=(far, -far)).reference_point == pytest.approx((far, -far))
    for point in ((1.01 * far, 0.0), (0.5, -1.01 * far)):
        with pytest.raises(InputError, match="lies more than"):
            _construct(_paper_model(), reference_point=point)


def test_a_reference_frame_must_be_fixed_to_the_platform():
    """``reference_frame`` naming a frame on the arm is a UrdfError; neither a reference point nor a
    reference frame is a UrdfError asking for the point."""
    from mm_pin.urdf import DEFAULT_URDF

    with pytest.raises(UrdfError, match="'end_point' must be fixed to the platform"):
        MobileManipulator.from_urdf(DEFAULT_URDF, reference_frame="end_point")
    with pytest.raises(UrdfError, match="give reference_point"):
        _construct(_paper_model(), reference_point=None)
    assert _construct(_paper_model(), reference_point=None, reference_frame="P_r").reference_frame == "P_r"


def test_a_planar_arm_of_three_joints_is_named_by_its_joints(tmp_path):
    """A planar arm of three joints (a third about z after ``link2``): its coordinates and rates carry its
    joints' names; only the paper's two-joint planar arm is called theta1, theta2. Its scenario is
    Simulation I from its own home."""

    def third(root):
        _add_link(root, "link3", "link2", "arm_joint3", "revolute", origin="0.4 0 0", limit=("-3", "3"))
        _joint(root, "end_point_fixed").find("parent").set("link", "link3")

    robot = MobileManipulator.from_urdf(_write(tmp_path, "three.urdf", third),
                                        arm_joints=("arm_joint1", "arm_joint2", "arm_joint3"))
    assert robot.planar and robot.names.coordinates[5:] == ("arm_joint1", "arm_joint2", "arm_joint3")
    assert robot.names.zeta[2:] == ("darm_joint1", "darm_joint2", "darm_joint3")
    # its Simulation I: the paper's line and push, from its own home (eight coordinates, not the paper's seven)
    from mm_pin.scenario import SIMULATION_I, scenario_for

    scenario = scenario_for(robot)
    assert scenario.initial_coordinates == tuple(robot.home) and len(scenario.initial_coordinates) == 8
    assert (scenario.line_start, scenario.line_velocity, scenario.force) == (
        SIMULATION_I.line_start, SIMULATION_I.line_velocity, SIMULATION_I.force)


def test_the_papers_robot_starts_at_simulation_one_s_posture():
    """The paper's robot's home (its default initial state) is Simulation I's start."""
    from mm_pin.params import SIMULATION_I_START

    assert tuple(MobileManipulator.paper().home) == SIMULATION_I_START


def _link_mass(values):
    """A transform of the paper's URDF setting the mass of each link named in ``values`` (name -> kg)."""

    def transform(root):
        for link in root.iter("link"):
            if link.get("name") in values:
                link.find("inertial/mass").set("value", repr(values[link.get("name")]))
    return transform


@pytest.mark.parametrize(("link", "joint"), [("platform", "root_joint"), ("wheel_left", "wheel_left_joint"),
                                             ("link1", "arm_joint1"), ("link2", "arm_joint2")])
def test_a_body_above_the_mass_bound_is_refused_naming_its_own_joint_and_mass(link, joint):
    """A body heavier than ``PARAMETER_RANGES["mass"]``'s 1e6 kg, wherever it is in the tree (the chassis,
    a wheel, the first or the last arm link), is a UrdfError naming the joint of that body and its mass
    (not the first body's, nor its neighbour's); the bound itself is allowed."""
    with pytest.raises(UrdfError, match=rf"^the body of joint {joint!r} has a mass of 2e\+06 kg; masses must lie "
                                        r"within 0\.0001 to 1e\+06 kg"):
        _construct(_paper_model(_link_mass({link: 2e6})))
    at_bound = _construct(_paper_model(_link_mass({"link2": 1e6}))).model
    assert at_bound.inertias[at_bound.getJointId("arm_joint2")].mass == 1e6


def test_a_robot_below_the_total_mass_bound_is_refused_naming_its_total():
    """Bodies of 1e-6 kg each, five of them (5e-6 kg in all, below the 1e-4 kg bound of the total), are a
    UrdfError naming the total mass, not a body's; five bodies of 3e-5 kg, each below the bound but 1.5e-4 kg
    in all, are a robot (the bound is on the total)."""
    bodies = ("platform", "wheel_left", "wheel_right", "link1", "link2")
    with pytest.raises(UrdfError, match=r"^the total mass is 5e-06 kg; masses must lie within 0\.0001 to 1e\+06"):
        _construct(_paper_model(_link_mass(dict.fromkeys(bodies, 1e-6))))
    assert _construct(_paper_model(_link_mass(dict.fromkeys(bodies, 3e-5)))).total_mass() == pytest.approx(1.5e-4)


# ---- from_urdf's arguments reach the robot and its metadata; from_metadata rebuilds each kind --------------------

def _tilted_wheel(root):
    """The left wheel's axis 1 mrad off the axle (refused at the default WHEEL_AXIS_TOLERANCE of 0.1 mrad)."""
    _joint(root, "wheel_left_joint").find("axis").set("xyz", "0 1 0.001")


def test_a_urdf_robot_rebuilt_from_its_metadata_is_the_same_robot(tmp_path, monkeypatch):
    """Every from_urdf argument is in the robot's metadata: a robot with a given wheel radius (not its
    cylinders'), a home posture, a reference point, a wheel-axis tolerance its file needs and a
    package folder given relative to the current folder is rebuilt, through JSON and from another
    current folder, with the same radius, home, reference point, folders and notes."""

    from mm_pin.model import WHEEL_AXIS_TOLERANCE

    path = _write(tmp_path, "tilted.urdf", _tilted_wheel)
    (tmp_path / "meshes").mkdir()
    (tmp_path / "elsewhere").mkdir()
    monkeypatch.chdir(tmp_path)
    with pytest.raises(UrdfError, match="not collinear"):
        MobileManipulator.from_urdf(path, wheel_axis_tolerance=WHEEL_AXIS_TOLERANCE)
    robot = MobileManipulator.from_urdf(path, wheel_radius=0.08, home={"arm_joint1": 0.3}, reference_point=(0.6, 0.05),
                                        wheel_axis_tolerance=2e-3, package_dirs=["meshes"])
    assert robot.r == 0.08 and any("wheel radius 0.08 m given" in note for note in robot.notes), robot.notes
    assert robot.home[5] == 0.3 and robot.reference_point == pytest.approx((0.6, 0.05), abs=1e-12)
    assert robot.package_dirs == (str(tmp_path.resolve() / "meshes"),)
    metadata = json.loads(json.dumps({"robot": robot.describe()}))
    monkeypatch.chdir(tmp_path / "elsewhere")
    again = MobileManipulator.from_metadata(metadata)
    assert again.r == robot.r and np.array_equal(again.home, robot.home)
    assert again.reference_point == robot.reference_point and again.package_dirs == robot.package_dirs
    assert again.notes == robot.notes and again.describe() == robot.describe()


def test_the_wheel_axis_tolerance_reaches_the_robot_that_finds_the_default_reference_point(tmp_path):
    """Without a reference point or P_r frame, from_urdf builds a provisional robot to find the default one:
    a file that needs a wheel-axis tolerance of 2 mrad is accepted with it there too."""

    def tilted_without_p_r(root):
        _tilted_wheel(root)
        for tag in ("link", "joint"):
            for el in list(root.iter(tag)):
                if el.get("name") in {"P_r", "P_r_fixed"}:
                    root.remove(el)

    robot = MobileManipulator.from_urdf(_write(tmp_path, "bare.urdf", tilted_without_p_r), wheel_axis_tolerance=2e-3)
    assert robot.reference_point == pytest.approx((math.hypot(0.4, 0.4) + 0.01, -0.01), abs=1e-12)


def test_xacro_arguments_are_kept_in_the_metadata():
    """A xacro file expanded with ``r=0.1``: the wheel radius read from it is 0.1 m, and the robot rebuilt
    from its metadata expands it with the same argument."""
    pytest.importorskip("xacro")
    from mm_pin.urdf import DEFAULT_XACRO

    robot = MobileManipulator.from_urdf(DEFAULT_XACRO, xacro_args={"r": "0.1"})
    assert robot.r == pytest.approx(0.1, abs=1e-12)
    assert MobileManipulator.from_metadata({"robot": robot.describe()}).r == robot.r


def test_a_path_that_is_not_a_file_name_is_a_urdf_error():
    """from_urdf(None) or from_urdf(3) is a UrdfError naming what a path must be."""
    for path in (None, 3):
        with pytest.raises(UrdfError, match="path must be the name of a URDF or .xacro file"):
            MobileManipulator.from_urdf(path)


def test_metadata_without_a_robot_entry_is_the_papers_robot_with_its_stored_parameters():
    """Metadata with only ``params`` (r = 0.1 m) rebuilds the paper's robot with them, as does an entry of
    kind "paper"; parameters with a key PaperParams does not have are ignored (Table I)."""
    for metadata in ({"params": {"r": 0.1}}, {"robot": {"kind": "paper"}, "params": {"r": 0.1}}):
        assert MobileManipulator.from_metadata(metadata).r == 0.1
    assert MobileManipulator.from_metadata({"params": {"r": 0.1, "wheel": 2}}).r == 0.075
    assert MobileManipulator.from_metadata({}).r == 0.075


def test_an_arm_on_the_platform_is_rebuilt_on_its_stored_parameters():
    """Metadata of kind "arm-on-platform" with stored parameters (r = 0.1 m) rebuilds the arm on that
    platform."""
    robot = MobileManipulator.from_metadata({"robot": {"kind": "arm-on-platform", "arm": "ur5"}, "params": {"r": 0.1}})
    assert robot.r == 0.1 and robot.n_arm == 6


def test_a_preset_is_rebuilt_with_its_orientation_rows():
    """A preset robot with orientation outputs, rebuilt from its metadata, has them too."""
    robot = MobileManipulator.from_name("tiago", orientation=True)
    again = MobileManipulator.from_metadata({"robot": robot.describe()})
    assert again.orientation is True and again.n_outputs == robot.n_outputs == 8


@pytest.mark.parametrize(("entry", "message"), [
    ({"kind": "urdf", "path": "robot.urdf"}, "describes its robot badly"),
    ({"kind": "preset"}, "describes its robot badly"),
    ({"kind": "mars rover"}, "unknown kind of robot: 'mars rover'"),
])
def test_malformed_robot_metadata_is_a_result_file_error(entry, message):
    """A robot entry missing a field its kind needs, or of an unknown kind, is a ResultFileError."""
    from mm_pin import ResultFileError

    with pytest.raises(ResultFileError, match=message):
        MobileManipulator.from_metadata({"robot": entry})


# ---- the summary reports the robot it describes, P at the state asked for ----------------------------------------

def _numbers(line: str) -> list[float]:
    return [float(x) for x in line.replace("(", " ").replace(")", " ").replace(",", " ").split()
            if x.lstrip("-").replace(".", "", 1).replace("e-", "", 1).isdigit()]


def test_the_summary_reports_p_at_the_state_it_is_given_and_the_robots_description(tmp_path):
    """A three-joint arm (two revolute, a prismatic tip) from a file, with a reference point: its summary at
    a state other than home gives that state and P there (to the 5 decimals printed; P there differs from
    P at home), r and b, each arm joint's kind, the reference point, the file and every note."""

    def prismatic_tip(root):
        _add_link(root, "link3", "link2", "arm_joint3", "prismatic", origin="0.4 0 0", limit=("-0.1", "0.1"))
        _joint(root, "end_point_fixed").find("parent").set("link", "link3")

    path = _write(tmp_path, "tip.urdf", prismatic_tip)
    robot = MobileManipulator.from_urdf(path, arm_joints=("arm_joint1", "arm_joint2", "arm_joint3"),
                                        reference_point=(0.6, 0.05))
    coords = np.array([0.5, -0.2, 0.3, 0.1, 0.2, 0.7, 1.2, 0.05])
    text = robot.summary(coords).splitlines()
    state = next(line for line in text if line.startswith("State ("))
    assert _numbers(state.split("=")[1]) == pytest.approx(coords.tolist(), abs=5e-7)
    start = next(k for k, line in enumerate(text) if line.startswith("P = S^T M S"))
    printed = np.array([_numbers(line) for line in text[start + 1:start + 1 + robot.nzeta]])
    P = robot.reduced_dynamics(robot.configuration(*coords), np.zeros(robot.nzeta)).P
    home = robot.reduced_dynamics(robot.configuration(*robot.home), np.zeros(robot.nzeta)).P
    assert np.allclose(printed, P, rtol=0, atol=5e-6) and np.abs(P - home).max() > 1e-3
    joined = "\n".join(text)
    assert "wheel radius r = 0.075 m, half track b = 0.171 m" in joined
    assert "arm_joint1 (revolute), arm_joint2 (revolute), arm_joint3 (prismatic)" in joined
    assert "(lx, ly) = (0.6, 0.05) m" in joined and f"URDF: {path}" in joined
    assert "Locked joints: none" in joined and "Parameters" not in joined and "preset" not in joined
    assert all(f"  - {note}" in text for note in robot.notes) and robot.notes


def test_the_summary_of_a_preset_names_it_and_its_orientation_rows():
    """The UR5 on the paper's platform with orientation outputs: the summary names the preset, the paper's
    parameters it is built on and the end frame's orientation rows; the paper's robot names no preset."""
    robot = MobileManipulator.paper_platform_with_arm("ur5", orientation=True)
    text = robot.summary()
    assert f"(preset {robot.preset!r})" in text and robot.preset
    assert "end frame orientation: 3 rows" in text and "Parameters (Table I and arm base):" in text
    paper = MobileManipulator.paper().summary()
    assert "preset" not in paper and "orientation" not in paper and "Notes:" not in paper


def test_the_summary_prints_p_at_the_state_given_with_the_rows_of_zeta():
    """The summary's ``P = S^T M S`` is the reduced inertia at the state given (not the home posture),
    its rows and columns named by zeta's coordinates: the wheel angles, then the arm joints."""
    robot = MobileManipulator.paper()
    coords = robot.home + np.array([0.3, -0.2, 0.4, 0.1, -0.1, 0.5, 0.9])
    lines = robot.summary(coords).splitlines()
    at = lines.index("P = S^T M S at that state (rows/cols: theta_r, theta_l, theta1, theta2):")
    printed = np.array([[float(x) for x in line.split()] for line in lines[at + 1 : at + 5]])
    P = robot.reduced_dynamics(robot.configuration_from_coordinates(coords), np.zeros(4)).P
    assert np.max(np.abs(printed - P)) <= 5e-6  # printed with 5 decimals
    home = robot.reduced_dynamics(robot.configuration_from_coordinates(robot.home), np.zeros(4)).P
    assert np.max(np.abs(home - P)) > 1e-3


# ---- mass_matrix_problem: reads the upper triangle, judges definiteness and the condition number ----------------

def test_the_mass_matrix_is_judged_from_its_upper_triangle():
    """P as the projection leaves it (upper triangle only, zeros below): rows 0 and 1 nearly dependent
    (off-diagonal 0.999999) give a condition number of about 2e6, above a limit of 1e3; numbers below the
    diagonal are never read (a garbage lower triangle under the identity is fine)."""
    from mm_pin.urdf import DEFAULT_URDF

    robot = MobileManipulator.from_urdf(DEFAULT_URDF)
    upper = np.eye(4)
    upper[0, 1] = 0.999999
    problem = robot.mass_matrix_problem(upper, limit=1e3)
    assert "condition number 2e+06" in problem, problem
    garbage = np.eye(4) + np.tril(np.full((4, 4), 1e9), -1)
    assert robot.mass_matrix_problem(garbage, limit=1e3) == ""


def test_an_indefinite_mass_matrix_is_a_problem_whatever_the_limit():
    """A P with a negative eigenvalue (not positive definite) is a problem for any limit of the condition
    number, an infinite one too (no limit on the conditioning accepts a P that is no mass matrix); its
    diagonal's magnitudes name the rows (|-5| the largest)."""
    from mm_pin.urdf import DEFAULT_URDF

    robot = MobileManipulator.from_urdf(DEFAULT_URDF)
    for limit in (1e300, math.inf):
        problem = robot.mass_matrix_problem(np.diag([1.0, -5.0, 1.0, 0.5]), limit=limit)
        assert "condition number inf" in problem and "from 0.5 (dtheta2) to 5 (dtheta_l)" in problem, problem
    assert robot.mass_matrix_problem(np.diag([1.0, 2.0, 1.0, 0.5]), limit=math.inf) == ""


def test_the_condition_limit_is_inclusive_and_p_condition_limit_by_default():
    """A condition number equal to the limit passes, one above it does not; without a limit, P_CONDITION_LIMIT
    (1e12) is the limit: 5e12 is a problem."""
    from mm_pin.model import P_CONDITION_LIMIT
    from mm_pin.urdf import DEFAULT_URDF

    robot = MobileManipulator.from_urdf(DEFAULT_URDF)
    assert robot.mass_matrix_problem(np.diag([1.0, 100.0, 1.0, 1.0]), limit=100.0) == ""
    assert robot.mass_matrix_problem(np.diag([1.0, 101.0, 1.0, 1.0]), limit=100.0) != ""
    assert robot.mass_matrix_problem(np.diag([1.0, P_CONDITION_LIMIT, 1.0, 1.0])) == ""
    assert robot.mass_matrix_problem(np.diag([1.0, 5.0 * P_CONDITION_LIMIT, 1.0, 1.0])) != ""


def test_an_ill_conditioned_mass_matrix_of_the_papers_robot_blames_each_rows_parameters():
    """On the paper's robot, the smallest diagonal entry in dtheta1's row and the largest in dtheta2's: each
    row is blamed with the parameters that enter it (link 1's and 2's for dtheta1, link 2's for dtheta2)."""
    robot = MobileManipulator.paper()
    problem = robot.mass_matrix_problem(np.diag([1.0, 1.0, 1e-13, 5.0]))
    assert "(dtheta1 from m1=4, l1=0.4, m2=4, l2=0.4; dtheta2 from m2=4, l2=0.4)" in problem, problem


# ---- placeholders for missing visual meshes ------------------------------------------------------------------------

def _box_of_inertia(mass, ixx, iyy, izz):
    """The placeholder box's sides [m] of a link with only an inertial and a missing visual mesh."""
    from mm_pin.description import resolve_meshes

    xml = _bare_link_urdf(
        f'<inertial><mass value="{mass}"/><inertia ixx="{ixx}" iyy="{iyy}" izz="{izz}" ixy="0" ixz="0" iyz="0"/>'
        '</inertial><visual><geometry><mesh filename="none.stl"/></geometry></visual>')
    out, _ = resolve_meshes(xml, [], placeholders=True)
    return [float(s) for s in ET.fromstring(out).find("link/visual/geometry/box").get("size").split()]


def test_a_placeholder_box_is_between_5_mm_and_2_m_a_side():
    """The box an inertia implies is clamped to [5 mm, 2 m] a side: a 1 kg link with moments of 1e3 kg m^2
    (a 77 m box) is drawn 2 m a side, one with moments of 1e-9 kg m^2 (0.08 mm) 5 mm a side."""
    assert _box_of_inertia(1.0, 1e3, 1e3, 1e3) == [2.0, 2.0, 2.0]
    assert _box_of_inertia(1.0, 1e-9, 1e-9, 1e-9) == [0.005, 0.005, 0.005]


@pytest.mark.parametrize(("mass", "moments"), [
    (0.0, (1.0, 1.0, 1.0)),  # massless: no box has these moments
    (-2.0, (-0.1, -0.1, -0.1)),  # a negative mass: the sides' formula would give a positive box
    (1.0, (0.1, 0.1, 0.2)),  # flat: ixx + iyy = izz gives a side of 0
    (1.0, (0.1, 0.1, 0.5)),  # izz > ixx + iyy: no box at all
    ("heavy", (0.1, 0.1, 0.1)),  # not a number
])
def test_an_inertia_that_implies_no_box_is_drawn_as_a_5_cm_cube(mass, moments):
    """A link whose inertial is no uniform box of positive sides (no mass, a negative one, a flat or
    impossible tensor, a mass that is not a number) is drawn as a 5 cm cube."""
    assert _box_of_inertia(mass, *moments) == [0.05, 0.05, 0.05]


def test_a_mass_without_an_inertia_tensor_is_drawn_as_a_5_cm_cube():
    """An inertial with a mass and no <inertia> gives the 5 cm cube (no size is implied)."""
    from mm_pin.description import resolve_meshes

    xml = _bare_link_urdf('<inertial><mass value="2"/></inertial>'
                          '<visual><geometry><mesh filename="none.stl"/></geometry></visual>')
    out, _ = resolve_meshes(xml, [], placeholders=True)
    assert ET.fromstring(out).find("link/visual/geometry/box").get("size") == "0.05 0.05 0.05"


def _visual_of(out):
    visuals = ET.fromstring(out).find("link").findall("visual")
    assert len(visuals) == 1
    return visuals[0]


def test_a_placeholder_is_drawn_where_the_collision_puts_its_shape(tmp_path):
    """A missing visual mesh at its own origin (1 m up) is replaced by the collision's shape at the collision's
    origin, the visual's origin removed: a collision box at (0.1, 0.2, 0.3); a collision without <origin> at
    the link's origin; a collision mesh that exists at its origin (0, 0, 0.4). A collision with no geometry
    is passed over for the next one."""
    from mm_pin.description import resolve_meshes

    part = tmp_path / "part.stl"
    part.write_text("solid part\nendsolid part\n")
    visual = '<visual><origin xyz="0 0 1" rpy="0 0 0"/><geometry><mesh filename="none.stl"/></geometry></visual>'
    cases = [
        ('<collision><origin xyz="0.1 0.2 0.3" rpy="0 0 0.5"/><geometry><box size="1 2 3"/></geometry></collision>',
         "box", "0.1 0.2 0.3"),
        ('<collision><geometry><box size="1 2 3"/></geometry></collision>', "box", None),
        (f'<collision><origin xyz="0 0 0.4"/><geometry><mesh filename="{part}"/></geometry></collision>',
         "mesh", "0 0 0.4"),
        ('<collision><origin xyz="0 0 0.9"/></collision>'
         '<collision><origin xyz="0 0 0.2"/><geometry><sphere radius="0.1"/></geometry></collision>',
         "sphere", "0 0 0.2"),
    ]
    for collision, shape, xyz in cases:
        out, missing = resolve_meshes(_bare_link_urdf(visual + collision), [str(tmp_path)], placeholders=True)
        assert missing == ["none.stl"]
        drawn = _visual_of(out)
        assert [s.tag for s in drawn.find("geometry")] == [shape]
        origins = drawn.findall("origin")
        assert len(origins) == 1 and origins[0].get("xyz") == xyz, (collision, ET.tostring(drawn))


def test_a_collision_mesh_not_found_or_naming_no_file_is_passed_over_for_the_next_shape(tmp_path):
    """A collision mesh whose file is not there, or that names no file (``<mesh/>``, ``filename=""``), is
    no placeholder for a missing visual mesh: the next collision's sphere is drawn at its origin, and
    with no other collision the box the link's inertia implies (a 2 kg box of 0.2 x 0.3 x 0.4 m)."""
    from mm_pin.description import resolve_meshes

    m, (a, b, c) = 2.0, (0.2, 0.3, 0.4)
    inertial = (f'<inertial><mass value="{m}"/><inertia ixx="{m * (b * b + c * c) / 12}" ixy="0" ixz="0" '
                f'iyy="{m * (a * a + c * c) / 12}" iyz="0" izz="{m * (a * a + b * b) / 12}"/></inertial>')
    visual = '<visual><geometry><mesh filename="none.stl"/></geometry></visual>'
    sphere = '<collision><origin xyz="0 0 0.2"/><geometry><sphere radius="0.1"/></geometry></collision>'
    for mesh in ('<mesh/>', '<mesh filename=""/>', '<mesh filename="gone.stl"/>'):
        collision = f'<collision><origin xyz="0 0 0.9"/><geometry>{mesh}</geometry></collision>'
        out, missing = resolve_meshes(_bare_link_urdf(inertial + visual + collision + sphere), [str(tmp_path)],
                                      placeholders=True)
        assert missing == ["none.stl"]
        drawn = _visual_of(out)
        assert [s.tag for s in drawn.find("geometry")] == ["sphere"], mesh
        assert [o.get("xyz") for o in drawn.findall("origin")] == ["0 0 0.2"], mesh
        out, _ = resolve_meshes(_bare_link_urdf(inertial + visual + collision), [str(tmp_path)], placeholders=True)
        box = _visual_of(out).find("geometry/box")
        assert box is not None, mesh
        assert [float(s) for s in box.get("size").split()] == pytest.approx([a, b, c], rel=1e-4), mesh
        assert _visual_of(out).findall("origin") == [], mesh  # the visual's own origin: it had none


def test_every_missing_visual_mesh_is_listed_whatever_comes_before_it(tmp_path):
    """A link whose first visual is a box (no mesh) and second a missing mesh, and a link without visual
    before it: the missing mesh is listed; without placeholders the description keeps it as it is."""
    from mm_pin.description import resolve_meshes

    xml = ('<robot name="r"><link name="bare"/><link name="body"><visual><geometry><box size="1 1 1"/></geometry>'
           '</visual><visual><geometry><mesh filename="gone.stl"/></geometry></visual></link></robot>')
    out, missing = resolve_meshes(xml, [str(tmp_path)], placeholders=True)
    assert missing == ["gone.stl"]
    assert [v.find("geometry")[0].tag for v in ET.fromstring(out).iter("visual")] == ["box", "box"]
    kept, missing = resolve_meshes(xml, [str(tmp_path)])
    assert missing == ["gone.stl"] and kept == xml


def test_a_description_whose_meshes_need_no_change_is_returned_as_given(tmp_path):
    """A description with primitives only is returned as the very text given (its declaration and
    comments kept), with nothing missing."""
    from mm_pin.description import resolve_meshes

    xml = build_urdf()
    assert resolve_meshes(xml, [str(tmp_path)], placeholders=True) == (xml, [])


# ---- the visual geometry: reduced like the model, found through the package index, warned about once -----------

def test_a_locked_joints_visual_is_carried_by_the_platform_at_its_locked_pose(tmp_path):
    """A caster arm locked at 0.5 rad (a box 0.1 m along its link's x): the robot's visual geometry has no
    object on a joint the reduced model lacks, and the caster's box is carried by the root joint, turned
    0.5 rad about z."""
    import pinocchio as pin

    def caster(root):
        _add_link(root, "caster", "platform", "caster_joint", "continuous", origin="-0.2 0 0.05")
        visual = ET.SubElement(_link(root, "caster"), "visual")
        ET.SubElement(visual, "origin", xyz="0.1 0 0", rpy="0 0 0")
        ET.SubElement(ET.SubElement(visual, "geometry"), "box", size="0.2 0.02 0.02")

    robot = MobileManipulator.from_urdf(_write(tmp_path, "caster.urdf", caster), locked={"caster_joint": 0.5})
    geoms = robot.visual_model().geometryObjects
    assert all(0 <= g.parentJoint < robot.model.njoints for g in geoms)
    box = next(g for g in geoms if g.name.startswith("caster"))
    assert robot.model.names[box.parentJoint] == "root_joint"
    turned = pin.SE3(pin.rpy.rpyToMatrix(0, 0, 0.5), np.array([-0.2, 0, 0.05]))
    want = turned * pin.SE3(np.eye(3), np.array([0.1, 0, 0]))
    assert box.placement.isApprox(want, 1e-9)


def test_a_visual_mesh_found_only_through_the_package_index_is_loaded(tmp_path, caplog):
    """A ``package://`` visual mesh that only the package index finds (no package_dirs): the geometry loads
    that file, and no placeholder warning is given (nothing is missing)."""
    import pinocchio as pin
    from ros_tree import PACKAGE_XML, box_stl

    from mm_pin.description import urdf_visuals
    from mm_pin.packages import PackageIndex

    pkg = tmp_path / "src" / "some-folder"
    (pkg / "meshes").mkdir(parents=True)
    (pkg / "package.xml").write_text(PACKAGE_XML.format(name="parts"))
    (pkg / "meshes" / "part.stl").write_text(box_stl(0.1, 0.2, 0.3))
    xml = _bare_link_urdf('<visual><geometry><mesh filename="package://parts/meshes/part.stl"/></geometry></visual>')
    full = pin.buildModelFromXML(xml)
    build = urdf_visuals(xml, full, [], pin.neutral(full), [], PackageIndex([tmp_path / "src"], environ={}))
    for placeholders in (False, True):
        with caplog.at_level("WARNING", logger="mm_pin"):
            geom = build(None, placeholders=placeholders)
        assert [Path(g.meshPath).resolve() for g in geom.geometryObjects] == [(pkg / "meshes" / "part.stl").resolve()]
    assert not [r for r in caplog.records if "placeholder" in r.getMessage()]


# ---- drop_locked_inertials: a dummy inertia welded into a body of valid mass is dropped, nothing else -----------

_DUMMY = '<inertial><mass value="0"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial>'
_BODY = '<inertial><mass value="2"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'


def _tree(links, joints):
    """A URDF of ``links`` ({name: inner xml}) and ``joints`` ((name, type, parent, child) each)."""
    body = "".join(f'<link name="{name}">{inner}</link>' for name, inner in links.items())
    body += "".join(f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
                    f'<axis xyz="0 0 1"/></joint>' for name, kind, parent, child in joints)
    return f'<robot name="r">{body}</robot>'


def _arm_with_pad(pad_kind="fixed", body=_BODY):
    """base -(arm, kept)-> link2 (``body``) -(fixed)-> bracket (no inertial) -(``pad_kind``)-> pad (dummy)."""
    return _tree({"base": _BODY, "link2": body, "bracket": "", "pad": _DUMMY},
                 [("arm", "revolute", "base", "link2"), ("bracket_fixed", "fixed", "link2", "bracket"),
                  ("pad_joint", pad_kind, "bracket", "pad")])


def test_a_dummy_inertia_is_welded_into_the_first_body_above_it_on_a_kept_joint():
    """A pad with a dummy inertia two fixed joints below ``link2`` (on the kept joint ``arm``; the bracket
    between has no inertial): its inertial is dropped with one note saying it is welded into link2; every
    other link keeps its inertial."""
    from mm_pin.description import drop_locked_inertials

    out, notes = drop_locked_inertials(_arm_with_pad(), ["arm"])
    assert len(notes) == 1 and notes[0].startswith("link 'pad' (fixed joint 'pad_joint', welded into 'link2')")
    kept = {link.get("name"): link.find("inertial") is not None for link in ET.fromstring(out).iter("link")}
    assert kept == {"base": True, "link2": True, "bracket": False, "pad": False}


@pytest.mark.parametrize(("case", "xml", "kept_joints"), [
    ("on a kept joint", _arm_with_pad("revolute"), ["arm", "pad_joint"]),
    ("into a body without inertial", _arm_with_pad(body=""), ["arm"]),
    ("into a massless body", _arm_with_pad(body=_DUMMY.replace('"1"', '"0"')), ["arm"]),
    ("into a body of unphysical inertia", _arm_with_pad(body=_BODY.replace('ixx="0.01"', 'ixx="1"')), ["arm"]),
    ("the root link", _tree({"base": _DUMMY, "link2": _BODY}, [("arm", "revolute", "base", "link2")]), ["arm"]),
])
def test_a_dummy_inertia_is_kept_unless_welded_into_a_body_of_valid_mass(case, xml, kept_joints):
    """A dummy inertia is not dropped (the description is returned as given, no note; check_inertials then
    reports it) when its link is on a kept joint, is the root, or is welded into a body that has no
    inertial, a mass of 0 or an unphysical tensor."""
    from mm_pin.description import drop_locked_inertials

    assert drop_locked_inertials(xml, kept_joints) == (xml, []), case


def test_dropping_dummy_inertias_survives_a_joint_without_a_link_and_a_loop():
    """A joint without <child> and two links that are each other's parent (check_tree reports both later):
    drop_locked_inertials returns, dropping nothing of them."""
    from mm_pin.description import drop_locked_inertials

    xml = _tree({"base": _BODY, "a": _DUMMY, "b": _DUMMY},
                [("ab", "fixed", "a", "b"), ("ba", "fixed", "b", "a")])
    xml = xml.replace("</robot>", '<joint name="loose" type="fixed"><parent link="base"/></joint></robot>')
    assert drop_locked_inertials(xml, []) == (xml, [])


# ---- a wheel's radius from a mesh: the disc about the joint axis, after the mesh's scale and rotation --------------

def _mesh_wheel(tmp_path, stl, *, mesh_attrs="", rpy="0 0 0", axis='<axis xyz="0 1 0"/>'):
    """wheel_radii of one wheel joint whose child link's collision is the STL text ``stl``."""
    from mm_pin.description import wheel_radii

    (tmp_path / "wheel.stl").write_text(stl)
    xml = _bare_link_urdf("", f'<link name="w"><collision><origin xyz="0 0 0" rpy="{rpy}"/><geometry>'
                              f'<mesh filename="wheel.stl" {mesh_attrs}/></geometry></collision></link>'
                              f'<joint name="wj" type="continuous"><parent link="body"/><child link="w"/>{axis}'
                              '</joint>')
    [found] = wheel_radii(xml, ["wj"], [str(tmp_path)])
    return found


def test_a_disc_mesh_gives_its_radius_after_its_scale_and_rotation(tmp_path):
    """A disc of radius 0.1 m (axis y in the file): scaled by 0.5 across it, it is a disc of 0.05 m; turned
    by rpy (pi/2, 0, pi/2), which takes y to z, it is a disc about a joint axis z, given as (0, 0, 2) (not of
    unit length); about x, a joint without <axis> (URDF's default x) reads a disc turned onto x."""
    from ros_tree import cylinder_stl

    disc = cylinder_stl(0.1, 0.04)
    r = pytest.approx(0.1, rel=1e-3)
    assert _mesh_wheel(tmp_path, disc, mesh_attrs='scale="0.5 1 0.5"')[0] == pytest.approx(0.05, rel=1e-3)
    assert _mesh_wheel(tmp_path, disc, rpy=f"{math.pi / 2} 0 {math.pi / 2}", axis='<axis xyz="0 0 2"/>')[0] == r
    assert _mesh_wheel(tmp_path, disc, rpy=f"0 0 {math.pi / 2}", axis="")[0] == r
    assert _mesh_wheel(tmp_path, disc)[0] == r


@pytest.mark.parametrize("rpy", [(math.pi / 2, math.asin(0.95), 0.0), (math.pi / 2, math.asin(0.97), 0.2),
                                 (math.pi / 2, -math.asin(0.97), 2.9), (0.4, 0.0, 0.8), (1.1, 0.7, -0.5)])
def test_a_disc_mesh_about_an_oblique_joint_axis_gives_its_radius(tmp_path, rpy):
    """A disc of radius 0.1 m (axis y in the file) turned by ``rpy`` onto an oblique joint axis (the one
    Pinocchio's rpyToMatrix takes y to, given as the joint's <axis>): near the link's x (with a y and a
    z part, or none) and away from it, its radius is read as for an axis along x, y or z (within the
    polygon's own spread)."""
    import pinocchio as pin
    from ros_tree import cylinder_stl

    d = pin.rpy.rpyToMatrix(*rpy) @ np.array([0.0, 1.0, 0.0])
    radius, how = _mesh_wheel(tmp_path, cylinder_stl(0.1, 0.04), rpy=" ".join(repr(v) for v in rpy),
                              axis=f'<axis xyz="{" ".join(repr(float(v)) for v in d)}"/>')
    # the file's disc is a 32-gon of corners at 0.1 m: across any direction its half-width lies in
    # [0.1 cos(pi/32), 0.1] m, whichever two directions across the axis are measured
    assert 0.1 * math.cos(math.pi / 32) * (1 - 1e-9) <= radius <= 0.1 * (1 + 1e-9), how


@pytest.mark.parametrize(("stl", "attrs", "why"), [
    ("wide", "", "is not a disc"),  # 0.5 m along the axis, 0.2 m across it
    ("disc", 'scale="1 1 1.05"', "is not a disc"),  # 5 % out of round, beyond DISC_TOLERANCE
    ("box", "", "is not a disc"),
    ("empty", "", "is empty"),
])
def test_a_mesh_that_is_no_disc_about_the_axis_gives_no_radius(tmp_path, stl, attrs, why):
    """A cylinder longer than it is wide, a disc 5 % out of round, a box and an empty mesh give no radius,
    and the reason says which."""
    from ros_tree import box_stl, cylinder_stl

    text = {"wide": cylinder_stl(0.1, 0.5), "disc": cylinder_stl(0.1, 0.04), "box": box_stl(0.2, 0.04, 0.3),
            "empty": "solid wheel\nendsolid wheel\n"}[stl]
    radius, reason = _mesh_wheel(tmp_path, text, mesh_attrs=attrs)
    assert radius is None and why in reason, reason


def test_a_slightly_oval_disc_gives_the_mean_of_its_radii(tmp_path):
    """A disc 1 % out of round (within DISC_TOLERANCE, 2 %): its radius is the mean of its two half-extents
    across the axis, 0.1005 m for 0.1 and 0.101 m."""
    from ros_tree import cylinder_stl

    radius, _ = _mesh_wheel(tmp_path, cylinder_stl(0.1, 0.04), mesh_attrs='scale="1 1 1.01"')
    assert radius == pytest.approx(0.1005, rel=1e-4)


def test_a_wheel_radius_is_read_from_a_sphere_and_refused_when_not_a_number():
    """A wheel link whose collision is a sphere of 0.06 m rolls on it; a radius "big" is a UrdfError naming the
    link; a joint whose child names no link, or a joint not in the file, has no radius."""
    from mm_pin.description import wheel_radii

    def xml(radius, child="w"):
        return _bare_link_urdf("", f'<link name="w"><collision><geometry><sphere radius="{radius}"/></geometry>'
                                   f'</collision></link><joint name="wj" type="continuous"><parent link="body"/>'
                                   f'<child link="{child}"/><axis xyz="0 1 0"/></joint>')

    assert wheel_radii(xml("0.06"), ["wj"]) == [(0.06, "the sphere of its collision")]
    with pytest.raises(UrdfError, match="wheel link 'w': radius 'big' is not a number"):
        wheel_radii(xml("big"), ["wj"])
    [(radius, why)] = wheel_radii(xml("0.06", child="tyre"), ["wj"])
    assert radius is None and why == "joint 'wj' has no child link"
    # a joint the file does not have is no radius either (not an exception), in the place it was asked for
    assert wheel_radii(xml("0.06"), ["nowhere", "wj", "wj"]) == [
        (None, "joint 'nowhere' has no child link"), (0.06, "the sphere of its collision"),
        (0.06, "the sphere of its collision")]


def test_a_wheel_without_a_disc_says_why_for_each_mesh():
    """A wheel link with two meshes that give no radius (neither file exists): the reason names both."""
    from mm_pin.description import wheel_radii

    xml = _bare_link_urdf("", '<link name="w"><visual><geometry><mesh filename="a.stl"/></geometry></visual>'
                              '<collision><geometry><mesh filename="b.stl"/></geometry></collision></link>'
                              '<joint name="wj" type="continuous"><parent link="body"/><child link="w"/></joint>')
    [(radius, why)] = wheel_radii(xml, ["wj"])
    assert radius is None and "mesh a.stl not found" in why and "mesh b.stl not found" in why, why


# ---- mesh_failure: one line from the loader's message -------------------------------------------------------------

def test_a_mesh_load_failure_says_why_the_mesh_was_not_read(tmp_path):
    """The loader's "Could not load resource" of a path that does not exist (quoted), its "No meshes found in
    file" of a file that exists, and a reason on the line after (its full stop dropped, Hint lines skipped):
    each is one clause naming the path and why."""
    from mm_pin.description import mesh_failure

    real = tmp_path / "deck.stl"
    real.write_text("solid deck\nendsolid deck\n")
    xml = _bare_link_urdf("", '<link name="deck"><visual><geometry><mesh filename="deck.stl"/></geometry></visual>'
                              '</link>')
    gone = tmp_path / "gone.stl"
    assert mesh_failure(f'message: Could not load resource "{gone}"', xml) == f"mesh {gone}: the file does not exist"
    empty = mesh_failure(f"message: No meshes found in file {real}", xml)
    assert empty == f"mesh {real} of link 'deck': it holds no mesh"
    text = f"message: Could not load resource {real}\nHint: check the path\nFile is too small.\n"
    assert mesh_failure(text, xml) == f"mesh {real} of link 'deck': File is too small"


def test_another_geometry_failure_keeps_its_message_without_the_source_location():
    """A load failure that is not about a mesh file: its message lines, without the loader's source file,
    function and line, and without the "message: " prefix; a description that is not XML names no link."""
    from mm_pin.description import mesh_failure

    text = "From file: loader.cpp\nin function: load\nat line: 12\nmessage: the geometry is broken\nsecond line\n"
    assert mesh_failure(text, build_urdf()) == "the geometry is broken; second line"
    assert mesh_failure("Mesh /x/deck.stl could not be found.", "<not xml") == "mesh /x/deck.stl: the file is not found"


def test_the_joint_types_are_read_by_name_as_written():
    """urdf_joint_types gives each joint's type string under its name, "" where none is written."""
    from mm_pin.description import urdf_joint_types

    xml = ('<robot name="r"><joint name="a" type="revolute"/><joint name="b" type="fixed"/><joint name="c"/>'
           '<link name="x"/></robot>')
    assert urdf_joint_types(xml) == {"a": "revolute", "b": "fixed", "c": ""}


@pytest.mark.parametrize("orientation", [False, True])
def test_each_kind_of_robot_stores_its_kind_and_arguments_and_is_rebuilt_from_them(orientation):
    """describe() (a result's metadata "robot") holds the kind of robot and the arguments it was built
    with; from_metadata rebuilds the same robot from it, for the paper's, a preset and an arm on the
    paper's platform, with their parameters and their orientation rows."""
    p = OTHER_PARAMS["offset_com"]
    paper = MobileManipulator.paper(p)
    assert paper.describe() == {"kind": "paper", "params": p.as_dict()}
    tiago = MobileManipulator.example("tiago", orientation=orientation)
    assert tiago.describe() == {"kind": "preset", "name": "tiago", "orientation": orientation}
    panda = MobileManipulator.paper_platform_with_arm("panda", p, orientation=orientation)
    assert panda.describe() == {"kind": "arm-on-platform", "arm": "panda", "params": p.as_dict(),
                                "orientation": orientation}
    for robot in (paper, tiago, panda):
        stored = json.loads(json.dumps({"robot": robot.describe(), "params": p.as_dict()}))
        again = MobileManipulator.from_metadata(stored)
        assert again.preset == robot.preset and again.arm_joints == robot.arm_joints
        assert again.orientation == robot.orientation and again.n_outputs == robot.n_outputs
        assert again.params == robot.params and again.r == robot.r and again.b == robot.b


@pytest.mark.parametrize(("links", "named"), [
    # a mesh in the description's own folder whose name ends the missing file's name
    ((("wheel", "wheel.stl"), ("front", "front_wheel.stl")), "front"),
    # two packages with a mesh of the same file name: the one whose package and folders the path ends with
    ((("left", "package://pkg_a/meshes/base.stl"), ("right", "package://pkg_b/meshes/base.stl")), "right"),
    # a '://' inside a file's path is part of it, not a second scheme
    ((("old", "package://pkg_a/x://meshes/base.stl"), ("new", "package://pkg_b/meshes/base.stl")), "new"),
])
def test_a_missing_mesh_is_put_on_the_link_whose_file_it_is(links, named):
    """The loader reports ``/ws/pkg_b/meshes/front_wheel.stl`` or ``/ws/pkg_b/meshes/base.stl`` missing: the
    message names the link whose mesh file is that one (its path after the scheme ends the reported path at a
    folder boundary), not an earlier link whose file name merely ends like it or shares its file name."""
    from mm_pin.description import mesh_failure

    body = "".join(f'<link name="{name}"><visual><geometry><mesh filename="{filename}"/></geometry></visual></link>'
                   for name, filename in links)
    path = "/ws/pkg_b/meshes/" + links[1][1].rsplit("/", 1)[-1]
    assert mesh_failure(f"Mesh {path} could not be found.", f"<robot>{body}</robot>") == (
        f"mesh {path} of link {named!r}: the file is not found")


def test_the_mass_projector_is_dense_up_to_its_bound_and_sparse_above_and_projects_alike(monkeypatch):
    """``mass_projector`` (nzeta^2 x nv^2) is a dense array while its nzeta^2 nv^2 entries are at most
    DENSE_PROJECTOR_ENTRIES (the paper's robot, and a bound of exactly its size), a sparse matrix above (a bound
    one entry smaller); both give ``S^T M S`` from the upper triangle of ``M``."""
    import pinocchio as pin
    import scipy.sparse

    import mm_pin.model as model_module

    robot = _construct(_paper_model())
    size = robot.nzeta ** 2 * robot.nv ** 2
    assert size <= model_module.DENSE_PROJECTOR_ENTRIES and isinstance(robot.mass_projector, np.ndarray)
    q = robot.configuration_from_coordinates(np.array([0.1, -0.2, 0.3, 0.4, -0.5, 0.6, 1.1]))
    M = pin.crba(robot.model, robot.model.createData(), q)
    expected = robot.S.T @ (np.triu(M) + np.triu(M, 1).T) @ robot.S
    for bound, dense in ((size, True), (size - 1, False)):
        monkeypatch.setattr(model_module, "DENSE_PROJECTOR_ENTRIES", bound)
        K = _construct(_paper_model()).mass_projector
        assert isinstance(K, np.ndarray) == dense and scipy.sparse.issparse(K) != dense
        P = (K @ M.ravel(order="K")).reshape(robot.nzeta, robot.nzeta)  # in CRBA's memory order, as workspace
        assert np.allclose(P, expected, rtol=0, atol=1e-12 * np.abs(M).max())


def test_a_description_pinocchio_refuses_is_named_by_its_file_and_the_parsers_reason(tmp_path):
    """The paper's URDF with the second arm joint's <limit> removed (which the own checks let pass and urdfdom
    refuses for a revolute joint): the UrdfError names the file it read and says why the parser refused it."""
    def no_limit(root):
        joint = _joint(root, "arm_joint2")
        joint.remove(joint.find("limit"))

    path = _write(tmp_path, "no_limit.urdf", no_limit)
    with pytest.raises(UrdfError) as info:
        MobileManipulator.from_urdf(path)
    message = str(info.value)
    assert message.startswith(f"Pinocchio cannot load the URDF {path}: "), message
    assert "does not specify limits" in message, message


def test_coordinates_from_names_set_the_named_entries_on_the_base_and_check_the_result():
    """``coordinates_from_names`` sets the entries named by coordinate (``theta1``) or by arm joint
    (``arm_joint2``) and keeps every other entry of ``base`` (the home posture without one), without
    changing ``base``; an unknown name is a NameNotFound listing the coordinates; a base of another
    length or a non-finite value is an InputError naming the coordinates."""
    from mm_pin import InputError, NameNotFound

    robot = MobileManipulator.paper()
    base = np.array([1.0, 2.0, 0.5, 0.25, -0.25, 0.125, -0.125])
    got = robot.coordinates_from_names({"theta1": 0.75, "arm_joint2": -1.5, "phi": 3.0}, base)
    assert got.tolist() == [1.0, 2.0, 3.0, 0.25, -0.25, 0.75, -1.5]
    assert base.tolist() == [1.0, 2.0, 0.5, 0.25, -0.25, 0.125, -0.125]
    home = np.array(robot.home)
    at_home = robot.coordinates_from_names({"x0": 4.0})
    assert at_home[0] == 4.0 and np.array_equal(at_home[1:], home[1:])
    assert np.array_equal(robot.home, home)
    # a base of integers (a list a user types) still takes fractional values: the result is of floats
    from_ints = robot.coordinates_from_names({"theta1": 0.75, "x0": -2.5}, [1, 2, 0, 0, 0, 0, 3])
    assert from_ints.dtype == float and from_ints.tolist() == [-2.5, 2.0, 0.0, 0.0, 0.0, 0.75, 3.0]
    with pytest.raises(NameNotFound, match="coordinate 'theta9' not found; available: 'x0'.*'theta2'"):
        robot.coordinates_from_names({"theta9": 1.0})
    with pytest.raises(InputError, match=r"^coordinates must have shape \(7,\), got \(3,\)"):
        robot.coordinates_from_names({}, base=[1.0, 2.0, 3.0])
    with pytest.raises(InputError, match="^coordinates contains NaN or infinite values"):
        robot.coordinates_from_names({"theta2": math.nan}, base)


def test_arm_joints_named_like_another_result_column_are_refused_naming_the_column_and_both_uses(tmp_path):
    """A robot whose arm joints are called ``y1`` and ``x0`` would write two columns ``x0`` (the platform's x
    and the joint) and two ``y1`` (the joint and the first output), the second overwriting the first in its
    results: it is refused, as a UrdfError naming the joints, the column and both of its uses."""
    from test_symbolic import small_robot

    small_robot(tmp_path, "planar3")
    text = (tmp_path / "small_planar3_1.urdf").read_text()
    for name in ("x0", "tau_r", "e1"):
        (tmp_path / "clash.urdf").write_text(text.replace('"arm_joint3"', f'"{name}"'))
        with pytest.raises(UrdfError) as info:
            MobileManipulator.from_urdf(tmp_path / "clash.urdf", arm_joints=["arm_joint1", "arm_joint2", name],
                                        end_frame="tip", reference_point=(0.4, 0.0))
        message = str(info.value)
        assert f"'arm_joint1', 'arm_joint2', '{name}'" in message and f"result column {name!r}" in message
        assert "coordinate 8" in message, message
