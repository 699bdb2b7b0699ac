"""``mm-pin init``: a commented scenario from a description, then simulate and replay it (the worked example)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from ros_tree import ARM_JOINTS, WHEEL_JOINTS, make_tree

from mm_pin.cli import main
from mm_pin.detect import detect
from mm_pin.scenario_file import load_scenario


@pytest.fixture()
def tree(tmp_path):
    return make_tree(tmp_path)


def test_init_detects_wheels_arm_end_frame_and_locks(tree):
    """The driven wheels (right at -y), the 3-joint arm without the fingers, tool_link, and every other joint
    locked: fingers, caster swivel and wheel, head."""
    found = detect(tree)
    assert found.wheel_joints == WHEEL_JOINTS and found.arm_joints == ARM_JOINTS and found.end_frame == "tool_link"
    assert set(found.locked) == {"finger_left_joint", "finger_right_joint", "caster_swivel_joint",
                                 "caster_wheel_joint", "head_pan_joint"}
    assert found.choices == []


def test_init_start_is_inside_the_limits_and_well_conditioned(tree):
    """The start posture lies inside 10-90 % of each joint's range; cond(Phi) there is far from the 1e4 stop."""
    found = detect(tree)
    limits = {"shoulder_yaw_joint": (-2.8, 2.8), "shoulder_pitch_joint": (-1.6, 1.6), "elbow_joint": (-2.6, 2.6)}
    for name, (lo, hi) in limits.items():
        span = hi - lo
        assert lo + 0.1 * span - 1e-4 <= found.start[name] <= hi - 0.1 * span + 1e-4  # rounded to 1e-4 rad
    assert 1.0 <= found.cond_phi < 100.0  # 6.3 for this robot; the controller stops above 1e4
    assert found.force[0] == pytest.approx(0.1 * 38.6 * 9.81, abs=0.1)  # 10 % of the robot's weight, 1 decimal
    # 25 % of the arm's weight on each end-point component: shoulder, upper arm, forearm and gripper links
    # (1 + 2 + 1.5 + 0.3 kg; the fingers' dummy inertias weigh nothing), to 1 decimal
    assert found.force[2:] == pytest.approx([0.25 * 4.8 * 9.81] * (len(found.force) - 2), abs=0.05)


def test_init_simulate_replay(tree, tmp_path, capsys):
    """The worked example of docs/robots.md: init writes a commented scenario, simulate --scenario runs it
    with a decoupling residual at the integration tolerance, and the replay draws the missing head mesh as a
    placeholder with one warning."""
    case = tmp_path / "demo.toml"
    assert main(["init", "--urdf", str(tree), "--out", str(case)]) == 0
    text = case.read_text()
    assert "# init: wheel_right_joint (right, at -y)" in text and "cond(Phi)" in text
    assert 'urdf = "ws/src/demo_description/urdf/robot.urdf.xacro"' in text  # relative to the scenario's folder
    spec = load_scenario(case)
    assert spec.robot["end_frame"] == "tool_link"
    out = tmp_path / "results"
    capsys.readouterr()
    assert main(["simulate", "--scenario", str(case), "--out", str(out), "--quiet", "--no-figures"]) == 0
    captured = capsys.readouterr()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["max_decoupling_residual_m"] < 1e-8  # integration tolerance of a 4 s run (1e-11 measured)
    # the uncompensated case may stop singular, as the paper's does; the decoupled and observed ones complete
    assert all(summary["cases"][c]["status"] == "completed" for c in ("disturbed", "undisturbed", "estimated"))
    assert captured.err.count("mesh file not found") == 1 and "head.stl" in captured.err
    assert (out / "replay.html").is_file()
    assert main(["replay", str(out / "simulation1_disturbed.csv"), "--html", str(tmp_path / "again.html")]) == 0


def test_init_refuses_to_overwrite_and_reports_bad_descriptions(tree, tmp_path, capsys, monkeypatch):
    """An existing --out needs --force; a description without wheels and a package that is not found are one
    line each, exit 2."""
    case = tmp_path / "demo.toml"
    case.write_text("")
    assert main(["init", "--urdf", str(tree), "--out", str(case)]) == 2
    assert "--force" in capsys.readouterr().err
    from mm_pin.urdf import build_urdf

    no_wheels = tmp_path / "no_wheels.urdf"
    no_wheels.write_text(build_urdf().replace('type="continuous"', 'type="fixed"'))
    assert main(["init", "--urdf", str(no_wheels), "--out", str(tmp_path / "x.toml")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no pair of wheel joints found" in err
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    (tmp_path / "ws" / "src" / "gripper-pkg" / "package.xml").unlink()
    assert main(["init", "--urdf", str(tree), "--out", str(tmp_path / "y.toml")]) == 2
    assert "ROS package 'demo_gripper' not found" in capsys.readouterr().err


def test_init_on_the_papers_robot_finds_its_structure(tmp_path):
    """On the paper's generated URDF: its wheels, its 2R arm and end_point; a planar arm's line is 2-D."""
    from mm_pin.urdf import build_urdf

    path = tmp_path / "paper.urdf"
    path.write_text(build_urdf())
    found = detect(path)
    assert found.wheel_joints == ("wheel_right_joint", "wheel_left_joint")
    assert found.arm_joints == ("arm_joint1", "arm_joint2") and found.end_frame == "end_point"
    assert len(found.line_start) == 2 and len(found.force) == 4
    assert math.isfinite(found.cond_phi) and abs(np.sin(found.start["arm_joint2"])) > 0.1  # away from theta2 = 0


@pytest.mark.parametrize("robot", ["paper", "tilted"])
def test_every_note_of_init_is_written_right_above_the_table_or_key_it_explains(tmp_path, robot):
    """Each of the detection's notes (why these wheels, this arm, this end frame, these locks, this start, line
    and push) is written into the scenario as ``# init:`` lines, one a note, directly above the table
    (``start``, ``task``, ``push``) or the ``[robot]`` key it explains; none is dropped. On the paper's robot,
    and on the demo tree with a tilted right wheel of another radius (three notes on its wheels)."""
    from mm_pin.detect import scenario_document
    from mm_pin.scenario_file import to_toml
    from mm_pin.urdf import build_urdf

    args = None
    if robot == "paper":
        path = tmp_path / "paper.urdf"
        path.write_text(build_urdf())
    else:
        path, args = make_tree(tmp_path), {"wheel_tilt": "0.0008", "right_radius": "0.1002"}
    found = detect(path, xacro_args=args)
    doc, comments, header = scenario_document(found, tmp_path / "case.toml", args)
    lines = to_toml(doc, header=header, comments=comments).splitlines()
    noted = {key for key, notes in found.notes.items() if notes}
    assert {"start", "task", "push", "robot.wheel_joints", "robot.arm_joints", "robot.end_frame"} <= noted
    for key in noted:
        table, _, name = key.partition(".")
        at = lines.index(f"[{table}]")
        if name:
            at = next(i for i in range(at + 1, len(lines)) if lines[i].startswith(f"{name} = "))
        written = [f"# init: {note}" for note in found.notes[key]]
        assert lines[at - len(written):at] == written, key
    assert sum(line.startswith("# init: ") for line in lines) == sum(len(found.notes[key]) for key in noted)


def test_init_accepts_rounded_axes_and_unequal_radii_and_says_so(tree, tmp_path):
    """A right wheel rolled by 0.8 mrad (a file's 1.57 for pi/2) and radii 0.1002 / 0.1 m: init writes a
    wheel_axis_tolerance and the mean radius, each with a note, and the xacro arguments, so that the scenario
    loads the same robot."""
    case = tmp_path / "demo.toml"
    assert main(["init", "--urdf", str(tree), "--xacro-arg", "wheel_tilt:=0.0008", "--xacro-arg",
                 "right_radius:=0.1002", "--out", str(case)]) == 0
    text = case.read_text()
    assert "0.8 mrad off one horizontal axle" in text and "wheel_axis_tolerance = 0.002" in text
    assert "radii differ (wheel_right_joint 0.1002 m, wheel_left_joint 0.1 m)" in text
    scenario = load_scenario(case)
    assert scenario.robot["xacro_args"] == {"wheel_tilt": "0.0008", "right_radius": "0.1002"}  # reruns the same robot
    robot = scenario.build_robot()
    assert robot.r == pytest.approx(0.1001, abs=1e-9)  # the mean, rounded to 1e-6 m


def test_init_lists_the_choices_it_could_not_make(tree, tmp_path, capsys):
    """A second pair of wheels of the same track, 0.2 m ahead (a skid-steer base): init takes the first pair,
    says so on the terminal and in the file's header, and lists both."""
    import copy
    import xml.etree.ElementTree as ET

    from mm_pin.urdf import load_description

    root = ET.fromstring(load_description(tree))
    for side in ("right", "left"):
        joint = next(j for j in root.iter("joint") if j.get("name") == f"wheel_{side}_joint")
        link = next(k for k in root.iter("link") if k.get("name") == f"wheel_{side}_link")
        twin, twin_link = copy.deepcopy(joint), copy.deepcopy(link)
        twin.set("name", f"front_{side}_joint")
        twin.find("child").set("link", f"front_{side}_link")
        origin = twin.find("origin")
        x, y, z = origin.get("xyz").split()
        origin.set("xyz", f"0.2 {y} {z}")
        twin_link.set("name", f"front_{side}_link")
        root.append(twin)
        root.append(twin_link)
    path = tmp_path / "ws" / "src" / "demo_description" / "urdf" / "skid.urdf"
    path.write_text(ET.tostring(root, encoding="unicode"))
    case = tmp_path / "skid.toml"
    assert main(["init", "--urdf", str(path), "--out", str(case)]) == 0
    err = capsys.readouterr().err
    assert "took the first of the wheel pairs seen" in err and "front_right_joint" in err
    header = case.read_text().split("[robot]")[0]
    assert "init could not decide alone" in header and "'front_left_joint'" in header


def test_init_lists_arm_chains_of_the_same_length_it_chose_between(tmp_path, capsys):
    """Two arms of three joints on the paper's platform, beside its own arm of two (a dual-arm robot): init
    takes one of the two longest chains, and lists both, each as its joints in brackets, among the choices it
    could not make alone."""
    right, left = ("r_yaw", "r_pitch", "r_elbow"), ("l_yaw", "l_pitch", "l_elbow")
    path = _paper_edit(tmp_path, lambda root: (_add_chain(root, right), _add_chain(root, left)), "dual.urdf")
    case = tmp_path / "dual.toml"
    assert main(["init", "--urdf", str(path), "--out", str(case)]) == 0
    err = capsys.readouterr().err
    chains = ["[" + ", ".join(names) + "]" for names in (right, left)]
    assert "arm chains of the same length seen: " in err and all(chain in err for chain in chains), err
    assert tuple(load_scenario(case).robot["arm_joints"]) in (right, left)


def test_init_reports_against_the_descriptions_limits(tree, tmp_path):
    """The scenario ``init`` writes measures the run against the URDF's own limits (``[limits] source =
    "urdf"``, the command line's default), so that a closed-form run says when it breaks them."""
    out = tmp_path / "case.toml"
    assert main(["init", "--urdf", str(tree), "--out", str(out)]) == 0
    assert load_scenario(out).limits["source"] == "urdf"


def _paper_edit(tmp_path, transform, name="edited.urdf"):
    """The paper's generated URDF, changed by ``transform(root)``, written to ``tmp_path / name``."""
    import xml.etree.ElementTree as ET

    from mm_pin.urdf import build_urdf

    root = ET.fromstring(build_urdf())
    transform(root)
    path = tmp_path / name
    path.write_text(ET.tostring(root, encoding="unicode"))
    return path


def _named(root, tag, name):
    return next(e for e in root.iter(tag) if e.get("name") == name)


def test_init_takes_joints_whose_child_link_is_a_wheel_as_wheels(tmp_path):
    """Wheel joints named ``drive_*`` whose links are ``wheel_*`` but drawn as boxes (no radius to read):
    the child link's name makes them the wheel pair, and the radius is flagged as a guess."""
    import xml.etree.ElementTree as ET

    def boxes(root):
        for side in ("right", "left"):
            _named(root, "joint", f"wheel_{side}_joint").set("name", f"drive_{side}")
            link = _named(root, "link", f"wheel_{side}")
            for el in list(link):
                if el.tag in ("visual", "collision"):
                    link.remove(el)
            ET.SubElement(ET.SubElement(ET.SubElement(link, "collision"), "geometry"), "box", size="0.1 0.04 0.1")

    found = detect(_paper_edit(tmp_path, boxes))
    assert found.wheel_joints == ("drive_right", "drive_left")
    assert found.wheel_radius == 0.1 and any("cannot be read" in n for n in found.notes["robot.wheel_joints"])


def test_init_start_is_inside_a_narrow_range_away_from_zero(tmp_path):
    """A shoulder limited to [1.0, 1.2] rad: the start posture keeps it within 10-90 % of that range."""
    def narrow(root):
        limit = _named(root, "joint", "arm_joint1").find("limit")
        limit.set("lower", "1.0")
        limit.set("upper", "1.2")

    found = detect(_paper_edit(tmp_path, narrow))
    assert 1.02 - 1e-4 <= found.start["arm_joint1"] <= 1.18 + 1e-4  # rounded to 1e-4 rad


def test_init_prefers_a_frame_named_like_an_end_frame_to_a_later_one(tmp_path):
    """A wrist camera fixed on the last arm link, a frame after end_point in the model: the end frame is
    still end_point, the frame named like one."""
    import xml.etree.ElementTree as ET

    def camera(root):
        ET.SubElement(root, "link", name="wrist_camera")
        joint = ET.SubElement(root, "joint", name="wrist_camera_fixed", type="fixed")
        ET.SubElement(joint, "parent", link="link2")
        ET.SubElement(joint, "child", link="wrist_camera")
        ET.SubElement(joint, "origin", xyz="0.2 0 0.05", rpy="0 0 0")

    assert detect(_paper_edit(tmp_path, camera)).end_frame == "end_point"


def test_init_takes_the_frame_farthest_from_the_last_joint_when_none_is_named_like_an_end(tmp_path):
    """No frame on the last arm link named like an end frame: the end frame is the one farthest from the
    last arm joint (0.4 m behind it, not 0.3 m ahead of it), and the note says so (it read "the frame farthest
    from on the link ...")."""
    import xml.etree.ElementTree as ET

    def markers(root):
        _named(root, "link", "end_point").set("name", "marker_far")
        fixed = _named(root, "joint", "end_point_fixed")
        fixed.find("child").set("link", "marker_far")
        fixed.find("origin").set("xyz", "-0.4 0 0")
        ET.SubElement(root, "link", name="marker_near")
        joint = ET.SubElement(root, "joint", name="marker_near_fixed", type="fixed")
        ET.SubElement(joint, "parent", link="link2")
        ET.SubElement(joint, "child", link="marker_near")
        ET.SubElement(joint, "origin", xyz="0.3 0 0", rpy="0 0 0")

    found = detect(_paper_edit(tmp_path, markers))
    assert found.end_frame == "marker_far"
    [note] = found.notes["robot.end_frame"]
    assert note == "the frame farthest from that joint on the link moved by the last arm joint 'arm_joint2'", note


def test_init_does_not_call_a_vertical_spinner_on_the_platform_a_wheel(tmp_path):
    """A lidar turning about z on the platform, a cylinder: it is locked as a joint not on the arm, not
    described as a wheel or caster."""
    import xml.etree.ElementTree as ET

    def lidar(root):
        link = ET.SubElement(root, "link", name="lidar")
        ET.SubElement(ET.SubElement(ET.SubElement(link, "visual"), "geometry"), "cylinder", radius="0.04",
                      length="0.05")
        joint = ET.SubElement(root, "joint", name="lidar_spin", type="continuous")
        ET.SubElement(joint, "parent", link="platform")
        ET.SubElement(joint, "child", link="lidar")
        ET.SubElement(joint, "origin", xyz="0.15 0 0.2", rpy="0 0 0")
        ET.SubElement(joint, "axis", xyz="0 0 1")

    found = detect(_paper_edit(tmp_path, lidar))
    assert "lidar_spin" in found.locked
    [note] = found.notes["robot.locked"]
    assert "lidar_spin: not on the arm" in note, note


def test_init_calls_a_caster_swivel_on_the_platform_a_caster_and_a_third_wheel_a_wheel(tmp_path):
    """A caster's swivel (about z, so no wheel candidate, its link no wheel) is described as a wheel or
    caster by its name alone; a third wheel found by its cylinder (a roller, neither joint nor link named
    wheel or caster) is described so because it is a wheel candidate: each clause of the test on its own."""
    import xml.etree.ElementTree as ET

    def casters(root):
        for link_name, joint_name, xyz, axis, shape in (
                ("fork", "caster_swivel", "-0.2 0 0.0", "0 0 1", ("box", {"size": "0.03 0.03 0.03"})),
                ("roller", "rear_roller", "-0.3 0 -0.05", "0 1 0",
                 ("cylinder", {"radius": "0.05", "length": "0.02"}))):
            link = ET.SubElement(root, "link", name=link_name)
            visual = ET.SubElement(link, "visual")
            ET.SubElement(visual, "origin", xyz="0 0 0", rpy="1.5707963267948966 0 0" if shape[0] == "cylinder"
                          else "0 0 0")
            ET.SubElement(ET.SubElement(visual, "geometry"), shape[0], **shape[1])
            joint = ET.SubElement(root, "joint", name=joint_name, type="continuous")
            ET.SubElement(joint, "parent", link="platform")
            ET.SubElement(joint, "child", link=link_name)
            ET.SubElement(joint, "origin", xyz=xyz, rpy="0 0 0")
            ET.SubElement(joint, "axis", xyz=axis)

    found = detect(_paper_edit(tmp_path, casters))
    assert {"caster_swivel", "rear_roller"} <= set(found.locked)
    [note] = found.notes["robot.locked"]
    assert "caster_swivel: a wheel or caster (passive)" in note, note
    assert "rear_roller: a wheel or caster (passive)" in note, note


def _start_joint_values(path, found):
    """The joint values [rad] (Pinocchio's ``q``, by arm joint name) of the start posture ``found`` names."""
    from mm_pin.model import MobileManipulator

    robot = MobileManipulator.from_urdf(path, wheel_joints=found.wheel_joints, arm_joints=found.arm_joints,
                                        end_frame=found.end_frame, locked=found.locked,
                                        wheel_radius=found.wheel_radius)
    q = robot.configuration_from_coordinates(robot.coordinates_from_names(found.start,
                                                                          base=np.zeros(robot.n_coordinates)))
    return {name: float(q[robot.idx_q[2 + k]]) for k, name in enumerate(robot.arm_joints)}


@pytest.mark.parametrize("joint", ["arm_joint1", "arm_joint2"])
@pytest.mark.parametrize("axis", ["0 0 1", "0 0 -1"])
def test_init_start_keeps_each_arm_joint_inside_its_own_narrow_range(tmp_path, joint, axis):
    """One arm joint (the first or the second) limited to [1.0, 1.2] rad, its axis up or down (a joint whose
    coordinate is minus its angle): the start posture puts that joint's own angle within 10-90 % of its own
    range, read from that joint's limits (not another coordinate's) and turned by its axis' sign."""
    def narrow(root):
        element = _named(root, "joint", joint)
        element.find("limit").set("lower", "1.0")
        element.find("limit").set("upper", "1.2")
        element.find("axis").set("xyz", axis)

    path = _paper_edit(tmp_path, narrow)
    angle = _start_joint_values(path, detect(path))[joint]
    assert 1.02 - 1e-4 <= angle <= 1.18 + 1e-4, angle  # the start is rounded to 1e-4 rad


def _arm_reaching_behind_the_axle(root):
    """The shoulder turned to point backwards, the elbow bent a little: the end point is behind the axle."""
    for joint, (lower, upper) in (("arm_joint1", (2.2, 4.1)), ("arm_joint2", (0.5, 1.0))):
        limit = _named(root, "joint", joint).find("limit")
        limit.set("lower", str(lower))
        limit.set("upper", str(upper))


def _arm_mounted_at_the_floor(root):
    """The arm's base 3 cm above the ground (it was 15 cm): the planar arm's end point is below 5 cm anywhere."""
    _named(root, "joint", "arm_joint1").find("origin").set("xyz", "0.01 -0.01 0.03")


@pytest.mark.parametrize("edit", [_arm_reaching_behind_the_axle, _arm_mounted_at_the_floor])
def test_init_refuses_a_start_behind_the_axle_or_below_the_floor(tmp_path, edit):
    """An arm whose every posture inside its limits puts the end point behind the axle, or one whose every
    posture puts it at the floor, has no start to offer: init says so (each condition alone rejects a
    posture), rather than starting there."""
    from mm_pin.errors import UrdfError

    with pytest.raises(UrdfError, match="no start posture inside the joint limits puts the end point ahead of the "
                                        "axle and above the floor"):
        detect(_paper_edit(tmp_path, edit))


@pytest.mark.parametrize("half_track", [0.171, 0.3])
def test_init_drives_the_line_at_half_the_half_track_per_second_along_x_and_y(tmp_path, half_track):
    """The task's line runs at half the wheels' half-track per second [m/s] along world x and along y (rounded to
    1 mm/s), as its note says: a wider platform drives the line faster, never at zero speed."""
    def track(root):
        for side, y in (("right", -half_track), ("left", half_track)):
            _named(root, "joint", f"wheel_{side}_joint").find("origin").set("xyz", f"0 {y} 0.075")

    found = detect(_paper_edit(tmp_path, track))
    assert len(found.line_velocity) == 2  # a planar arm: x and y
    for component in found.line_velocity:
        assert abs(component - 0.5 * half_track) <= 0.5e-3 + 1e-12, found.line_velocity
    [note] = found.notes["task"]
    assert f"at {found.line_velocity[0]:g} m/s along world x and y" in note


def test_init_start_of_a_joint_without_a_range_is_drawn_from_a_turn(tmp_path):
    """An arm joint whose limits are empty (lower = upper = 0, as a URDF without them reads): the start draws it
    from (-pi, pi) as for a joint without limits, so it is not left at the singular theta2 = 0 of that
    empty range."""
    def empty(root):
        limit = _named(root, "joint", "arm_joint2").find("limit")
        limit.set("lower", "0")
        limit.set("upper", "0")

    found = detect(_paper_edit(tmp_path, empty))
    assert abs(math.sin(found.start["arm_joint2"])) > 0.1  # away from the singular stretched arm
    assert -0.8 * math.pi <= found.start["arm_joint2"] <= 0.8 * math.pi  # 10-90 % of (-pi, pi)


def _add_chain(root, names, first=False):
    """Revolute joints ``names`` in a chain from the platform (yaw, then pitches), each link 0.2 m long with
    1 kg; ``first`` puts them before the rest of the description (so Pinocchio numbers them first)."""
    import xml.etree.ElementTree as ET

    elements = []
    parent = "platform"
    for k, name in enumerate(names):
        link = ET.Element("link", name=f"{name}_link")
        inertial = ET.SubElement(link, "inertial")
        ET.SubElement(inertial, "mass", value="1.0")
        ET.SubElement(inertial, "inertia", ixx="0.01", ixy="0", ixz="0", iyy="0.01", iyz="0", izz="0.01")
        joint = ET.Element("joint", name=name, type="revolute")
        ET.SubElement(joint, "parent", link=parent)
        ET.SubElement(joint, "child", link=f"{name}_link")
        ET.SubElement(joint, "origin", xyz="0.1 0 0.3" if k == 0 else "0.2 0 0", rpy="0 0 0")
        ET.SubElement(joint, "axis", xyz="0 0 1" if k == 0 else "0 1 0")
        ET.SubElement(joint, "limit", lower="-1.5", upper="1.5", effort="10", velocity="2")
        elements += [link, joint]
        parent = f"{name}_link"
    for at, element in enumerate(elements):
        if first:
            root.insert(at, element)
        else:
            root.append(element)


@pytest.mark.parametrize("first", [False, True])
def test_init_takes_the_longest_chain_as_the_arm_wherever_it_is_written(tmp_path, first):
    """A 3-joint chain on the platform besides the paper's 2-joint arm, written after it or before it: the arm
    is the longer chain, whatever the joints' order, and the 2-joint one is locked (no choice to list)."""
    mast = ["mast_yaw", "mast_pitch", "mast_elbow"]
    found = detect(_paper_edit(tmp_path, lambda root: _add_chain(root, mast, first)))
    assert found.arm_joints == tuple(mast)
    assert {"arm_joint1", "arm_joint2"} <= set(found.locked) and found.choices == []


@pytest.mark.parametrize(("m1", "m2"), [(0.2, 0.1), (4.0, 1.0), (0.002, 0.001)])
@pytest.mark.parametrize("arm_last", [False, True])
def test_init_pushes_with_a_share_of_the_robots_and_the_arms_own_weight(tmp_path, m1, m2, arm_last):
    """The paper's robot with arm links of m1 and m2 kg (light, heavy, nearly massless): the push on P0 is 10 % of
    the whole robot's weight and the one on the end point 25 % of the arm's weight (the arm's links only, not the
    platform's nor the wheels'), each to 1 decimal; an arm of a few grams still gets 25 % of 0.1 kg (so a push
    is never rounded to nothing). ``arm_last``: the arm's joints renamed so that Pinocchio numbers them after the
    wheels' (the arm's last joint is the model's last)."""
    import xml.etree.ElementTree as ET

    from mm_pin.params import PaperParams
    from mm_pin.urdf import build_urdf

    p = PaperParams(m1=m1, m2=m2)
    root = ET.fromstring(build_urdf(p))
    if arm_last:  # Pinocchio takes a link's child joints in the order of their names
        for k in (1, 2):
            _named(root, "joint", f"arm_joint{k}").set("name", f"z_arm_joint{k}")
    path = tmp_path / "paper.urdf"
    path.write_text(ET.tostring(root, encoding="unicode"))
    found = detect(path)
    if arm_last:
        from mm_pin.model import MobileManipulator

        robot = MobileManipulator.from_urdf(path, wheel_joints=found.wheel_joints, arm_joints=found.arm_joints,
                                            end_frame=found.end_frame, locked=found.locked)
        assert robot.model.names[robot.model.njoints - 1] == "z_arm_joint2"
    total = p.mc + 2 * p.mw + m1 + m2
    assert found.force[:2] == pytest.approx([0.1 * total * 9.81] * 2, abs=0.05)
    assert found.force[2:] == pytest.approx([0.25 * max(m1 + m2, 0.1) * 9.81] * 2, abs=0.05)


@pytest.mark.parametrize("kind", ["floating", "planar"])
def test_init_names_the_joint_of_more_than_one_degree_of_freedom_that_stops_the_only_arm(tmp_path, kind):
    """The paper's arm with its elbow made a floating or planar joint has no chain of two 1-DoF joints: init
    says there is no arm, and names the elbow and its degrees of freedom as what stopped the chain, rather
    than suggesting that nothing arm-like is there."""
    from mm_pin.errors import UrdfError

    def elbow(root):
        joint = _named(root, "joint", "arm_joint2")
        joint.set("type", kind)
        for el in [e for e in joint if e.tag in ("limit", "axis")]:
            joint.remove(el)

    with pytest.raises(UrdfError) as info:
        detect(_paper_edit(tmp_path, elbow))
    message = str(info.value)
    dof = 6 if kind == "floating" else 3
    assert "no arm found" in message and f"'arm_joint2' ({kind}, {dof} degrees of freedom)" in message, message


def _tilted_axle(dx: float = 0.342 * 0.0008, dz: float = 0.0):
    """The wheels moved by ``-(dx, 0, dz) / 2`` (right) and ``+(dx, 0, dz) / 2`` (left) [m], their midpoint
    (P0) kept, and both wheel axes turned onto the line through the wheel centres: the axes agree with each
    other and with that line, but the line is off the y axis by ``atan(hypot(dx, dz) / 0.342)`` (0.8 mrad by
    default; the track is 0.342 m)."""
    def edit(root):
        for side, sign in (("right", -1.0), ("left", 1.0)):
            joint = _named(root, "joint", f"wheel_{side}_joint")
            joint.find("origin").set("xyz", f"{sign * dx / 2!r} {sign * 0.171!r} {0.075 + sign * dz / 2!r}")
            joint.find("axis").set("xyz", f"{dx!r} 0.342 {dz!r}")
    return edit


@pytest.mark.parametrize(("dx", "dz"), [(0.342 * 0.0008, 0.0), (0.0, 0.342 * 0.0008)])
def test_init_measures_the_tilt_of_the_axle_itself_not_only_of_the_wheel_axes(tmp_path, dx, dz):
    """Wheel axes collinear with the line through the wheel centres, that line 0.8 mrad off the platform's y
    axis (a wheel moved ahead, or up): detect reports the axle's tilt and a wheel_axis_tolerance that
    admits it (twice the tilt, one figure), and the robot built with it is the one detect measured."""
    from mm_pin import MobileManipulator
    from mm_pin.errors import UrdfError

    path = _paper_edit(tmp_path, _tilted_axle(dx, dz))
    with pytest.raises(UrdfError, match=r"0\.8 mrad off"):  # the model refuses the axle at the default tolerance
        MobileManipulator.from_urdf(path)
    found = detect(path)
    assert found.wheel_joints == ("wheel_right_joint", "wheel_left_joint")
    assert found.wheel_axis_tolerance == 0.002
    assert any("0.8 mrad off one horizontal axle" in note for note in found.notes["robot.wheel_joints"])
    MobileManipulator.from_urdf(path, wheel_axis_tolerance=found.wheel_axis_tolerance)


def test_init_takes_no_wheel_pair_whose_axle_runs_far_off_the_platforms_y_axis(tmp_path):
    """Wheel axes collinear with the line through the wheel centres but that line 0.1 rad off the platform's
    y axis (horizontal, turned about z): no pair turns about an axle across the platform's x axis, so detect
    names the joints it saw instead of taking them with a wide tolerance."""
    from mm_pin.errors import UrdfError

    path = _paper_edit(tmp_path, _tilted_axle(0.342 * math.tan(0.1), 0.0))
    seen = r"no pair of wheel joints found \(joints on the platform: .*wheel_left_joint, wheel_right_joint;"
    with pytest.raises(UrdfError, match=seen):
        detect(path)
