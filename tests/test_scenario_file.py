"""Scenario files: the schema, its errors, the shipped presets, and reruns from a result's scenario.toml."""

from __future__ import annotations

import json

import pytest
from ros_tree import ARM_JOINTS, hold_scenario, make_tree

from mm_pin import MobileManipulator
from mm_pin.cli import main
from mm_pin.errors import NameNotFound
from mm_pin.robots import preset_names
from mm_pin.scenario import scenario_for
from mm_pin.scenario_file import PRESET_FOLDER, ScenarioError, load_scenario, parse_scenario, preset_scenario, to_toml


def _write(tmp_path, text: str, name: str = "case.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("name", preset_names())
def test_shipped_preset_scenarios_are_the_presets_cases(name):
    """Each preset's shipped scenario file gives exactly the Simulation-I-like case of ``--robot NAME``."""
    spec = load_scenario(name)
    robot = spec.build_robot()
    reference = MobileManipulator.from_name(name)
    assert spec.scenario(robot) == scenario_for(reference)
    assert list(robot.home) == list(reference.home)
    assert (PRESET_FOLDER / f"{name}.toml").is_file()
    assert preset_scenario(name).scenario(robot) == spec.scenario(robot)


def test_a_preset_scenario_of_another_name_lists_the_shipped_ones():
    with pytest.raises(NameNotFound) as info:
        preset_scenario("tiagoo")
    assert info.value.name == "tiagoo" and set(info.value.available) == set(preset_names())


def test_the_run_table_gives_the_simulate_options_without_the_duration(tmp_path):
    spec = load_scenario(_write(tmp_path, "[robot]\npreset = \"paper\"\n[run]\nduration = 2\nrtol = 1e-9\n"
                                          "method = \"Radau\"\n"))
    assert spec.run_options() == {"rtol": 1e-9, "method": "Radau"}


@pytest.mark.parametrize(("text", "culprit"), [
    ("[robot]\npreset = \"paper\"\n[gains]\nkpp = 3\n", "case.toml:4: [gains] kpp: unknown key of [gains] 'kpp' "
                                                      "(did you mean 'kp'?)"),
    ("[robt]\npreset = \"paper\"\n", "case.toml:1: [robt]: unknown table 'robt' (did you mean 'robot'?)"),
    ("[robot]\nurdf = \"r.urdf\"\nwheel_joint = [\"a\", \"b\"]\n",
     "case.toml:3: [robot] wheel_joint: unknown key of [robot] 'wheel_joint' (did you mean 'wheel_joints'?)"),
    ("[gains]\nkp = \"25\"\n", "case.toml:2: [gains] kp: must be a finite number, got the string '25'"),
    ("[push]\nwindow = [2, 1]\n", "case.toml:2: [push] window: must be [t1, t2] with t1 < t2"),
    ("[task]\nkind = \"cirle\"\n", "[task] kind: 'cirle' is not one of 'line', 'circle', 'hold' (did you mean "
                                    "'circle'?)"),
    ("[task]\nkind = \"hold\"\nvelocity = [1, 0]\n", "[task] velocity: is not a key of a hold task"),
    ("[controller]\nkind = \"QP\"\n", "[controller] kind: 'QP' is not one of 'closed-form', 'qp'"),
    ("[controller]\nsingularity = \"ignore\"\n", "[controller] singularity: 'ignore' is not one of 'stop', 'damped'"),
    ("[limits]\ntorque_limit = {arm_joint1 = -3}\n", "[limits] torque_limit.arm_joint1: must be a finite number > 0"),
    ("[limits]\nvelocity_scale = true\n", "[limits] velocity_scale: must be a finite number, got the boolean true"),
    ("[robot]\npreset = \"paper\"\nend_frame = \"tool\"\n", "[robot] end_frame: describes a urdf robot"),
    ("[plant]\nfriction = 0.8\n", "[plant] friction: sets the MuJoCo plant"),
    ("[gains\nkp = 1\n", "case.toml:1: not valid TOML"),
    ("[robot]\npreset = \"tiago\"\nparams = {mc = 50}\n", "[robot] params: changes the paper's platform; preset "
                                                         "'tiago' does not have it"),
])
def test_bad_scenarios_are_one_line_naming_file_line_and_key(tmp_path, text, culprit):
    """Unknown or misspelled tables and keys (with the closest name), wrong types and values, invalid TOML:
    one ScenarioError line naming the file, the line and the key."""
    with pytest.raises(ScenarioError) as info:
        load_scenario(_write(tmp_path, text))
    message = str(info.value)
    assert "\n" not in message and culprit in message


def test_controller_and_limits_tables_are_kept(tmp_path):
    """[controller] and [limits] are checked and stored on the scenario; a relative limits file is resolved
    from the scenario's folder; without them a case runs the closed-form law against the URDF's limits."""
    spec = load_scenario(_write(tmp_path, "[controller]\nkind = \"qp\"\nsingularity = \"damped\"\n[limits]\n"
                                "source = \"limits/mine.toml\"\ntorque_limit = {arm_joint1 = 30, arm_joint2 = 20}\n"
                                "velocity_scale = 0.8\nfriction = 0.6\n"))
    assert spec.controller == {"kind": "qp", "singularity": "damped"}
    assert spec.limits == {"source": str(tmp_path / "limits" / "mine.toml"),
                           "torque_limit": {"arm_joint1": 30.0, "arm_joint2": 20.0}, "velocity_scale": 0.8,
                           "friction": 0.6}
    default = parse_scenario({})
    assert default.controller == {"kind": "closed-form", "singularity": "stop"} and default.limits == {"source": "urdf"}


def test_start_outside_the_limits_and_unknown_names(tmp_path):
    """A start posture beyond a joint's <limit> and an unknown coordinate name are one line each, naming the key."""
    tree = make_tree(tmp_path)
    robot = (f"[robot]\nurdf = \"{tree.relative_to(tmp_path)}\"\narm_joints = {list(ARM_JOINTS)!r}\n"
             "end_frame = \"tool_link\"\n").replace("'", '"')
    spec = load_scenario(_write(tmp_path, robot + "[start]\nelbow_joint = 3.0\n"))
    with pytest.raises(ScenarioError, match=r"case.toml:6: \[start\] elbow_joint: elbow_joint = 3 is outside the "
                                            r"joint's limits \[-2.6, 2.6\]"):
        spec.build_robot()
    spec = load_scenario(_write(tmp_path, robot + "[start]\nelbow = 1.0\n"))
    with pytest.raises(ScenarioError, match=r"\[start\] elbow: unknown coordinate or arm joint 'elbow' \(did you "
                                            r"mean 'elbow_joint'\?\)"):
        spec.build_robot()


def test_robot_errors_name_the_robot_key(tmp_path):
    """An end frame on the platform and a wheel joint that is not a wheel are refused naming the key."""
    tree = make_tree(tmp_path)
    head = (f"[robot]\nurdf = \"{tree.relative_to(tmp_path)}\"\narm_joints = {list(ARM_JOINTS)!r}\n").replace("'", '"')
    with pytest.raises(ScenarioError, match=r"\[robot\] end_frame: end frame 'base_link' is on the platform"):
        load_scenario(_write(tmp_path, head + "end_frame = \"base_link\"\n")).build_robot()
    with pytest.raises(ScenarioError, match=r"\[robot\] wheel_joints: .*head_pan_joint"):
        load_scenario(_write(tmp_path, head + "end_frame = \"tool_link\"\n"
                             "wheel_joints = [\"wheel_right_joint\", \"head_pan_joint\"]\n")).build_robot()


def test_cli_scenario_errors_exit_2(tmp_path, capsys):
    """``mm-pin simulate --scenario`` with a misspelled key, or with a flag the file sets, exits 2 in one line."""
    path = _write(tmp_path, "[run]\nduraton = 1\n")
    assert main(["simulate", "--scenario", str(path), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "(did you mean 'duration'?)" in err
    assert main(["simulate", "--scenario", "paper", "--kp", "3", "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "--kp cannot be combined with --scenario" in capsys.readouterr().err


def test_a_result_stores_its_scenario_and_a_rerun_reproduces_it(tmp_path, capsys):
    """``mm-pin simulate --scenario`` writes scenario.toml; rerunning that file elsewhere gives the same
    outputs sample for sample, and a hold-still task runs (its residual is the decoupling's)."""
    tree = make_tree(tmp_path)
    text = to_toml(hold_scenario(str(tree.relative_to(tmp_path))))
    first = tmp_path / "first"
    assert main(["simulate", "--scenario", str(_write(tmp_path, text)), "--out", str(first), "--quiet",
                 "--no-figures", "--no-replay"]) == 0
    stored = (first / "scenario.toml").read_text()
    assert 'urdf = "../ws/src/demo_description/urdf/robot.urdf.xacro"' in stored and 'kind = "hold"' in stored
    assert "point = [" in stored  # the held point, written out
    second = tmp_path / "second"
    assert main(["simulate", "--scenario", str(first / "scenario.toml"), "--out", str(second), "--quiet",
                 "--no-figures", "--no-replay"]) == 0
    a = (first / "simulation1_disturbed.csv").read_text()
    b = (second / "simulation1_disturbed.csv").read_text()
    assert a == b  # the same case computed twice on one machine: the same numbers
    summary = json.loads((first / "summary.json").read_text())
    assert summary["max_decoupling_residual_m"] < 1e-8  # integration tolerance of a 0.6 s run
    task = summary["scenario_document"]["task"]
    assert task["kind"] == "hold" and len(task["point"]) == 3
    assert any("bounding box of mesh" in note for note in summary["robot_notes"])
    assert (second / "scenario.toml").read_text().replace("second", "first") == stored.replace("second", "first")


def test_every_run_stores_a_scenario_that_reruns_it(tmp_path):
    """A run without --scenario (here the paper's, shortened) also writes scenario.toml, and it reruns the same case."""
    first = tmp_path / "a"
    assert main(["simulate", "--duration", "1.2", "--kp", "16", "--out", str(first), "--quiet", "--no-figures",
                 "--no-replay"]) == 0
    spec = load_scenario(first / "scenario.toml")
    assert spec.gains == {"kp": 16.0, "kv": 10.0} and spec.run["duration"] == 1.2
    second = tmp_path / "b"
    assert main(["simulate", "--scenario", str(first / "scenario.toml"), "--out", str(second), "--quiet",
                 "--no-figures", "--no-replay"]) == 0
    assert (first / "simulation1_disturbed.csv").read_text() == (second / "simulation1_disturbed.csv").read_text()


def test_circle_task_and_paper_params(tmp_path):
    """A circle task gives a Circle of the file's centre, radius and rate; params change the paper's robot."""
    from mm_pin.trajectory import Circle

    spec = load_scenario(_write(tmp_path, "[robot]\npreset = \"paper\"\nparams = {mc = 120}\n[task]\n"
                                "kind = \"circle\"\ncentre = [0.8, 0.2]\nradius = 0.3\nangular_velocity = 0.4\n"))
    robot = spec.build_robot()
    assert robot.params.mc == 120.0
    task = spec.trajectory(robot, spec.scenario(robot))
    assert task == Circle((0.8, 0.2), 0.3, 0.4)
    # the keys left out take the library's defaults (the file's radius was 0.2 m, Circle's 0.5 m)
    bare = load_scenario(_write(tmp_path, "[task]\nkind = \"circle\"\ncentre = [0.8, 0.2]\n"))
    assert bare.trajectory(robot, bare.scenario(robot)) == Circle((0.8, 0.2))


def test_a_toml_nesting_bomb_is_a_scenario_error_from_the_api(tmp_path):
    """``load_scenario`` of 100,000 nested arrays raises a ScenarioError naming the file, not the TOML
    reader's RecursionError (the command line's one-line error rests on this)."""
    bomb = tmp_path / "bomb.toml"
    bomb.write_text("x = " + "[" * 100_000 + "]" * 100_000)
    with pytest.raises(ScenarioError, match=r"bomb\.toml.*nested too deeply"):
        load_scenario(bomb)


def test_orientation_must_be_a_toml_boolean(tmp_path):
    """``orientation = "false"`` (a string, which Python would take as true) is refused naming the line
    and key; ``orientation = false`` builds the robot without orientation rows."""
    with pytest.raises(ScenarioError, match=r"case.toml:3: \[robot\] orientation: must be true or false, got the "
                                            r"string 'false'"):
        load_scenario(_write(tmp_path, '[robot]\npreset = "tiago"\norientation = "false"\n')).build_robot()
    robot = load_scenario(_write(tmp_path, '[robot]\npreset = "tiago"\norientation = false\n')).build_robot()
    assert robot.orientation is False


def test_an_unknown_preset_is_an_error_at_the_preset_key_listing_the_robots(tmp_path):
    """``preset = "nobot"`` is refused at that key and line, with the names of the robots there are."""
    with pytest.raises(ScenarioError) as info:
        load_scenario(_write(tmp_path, '[robot]\npreset = "nobot"\n')).build_robot()
    assert (info.value.key, info.value.line) == ("robot.preset", 2)
    assert "robot 'nobot' not found; available: 'paper', 'tiago'" in str(info.value)


def test_a_missing_urdf_file_is_an_error_at_the_urdf_key(tmp_path):
    """A ``[robot] urdf`` that names no file is refused at that key and its line, not at the table."""
    path = _write(tmp_path, '[robot]\nurdf = "nowhere.urdf"\n')
    with pytest.raises(ScenarioError) as info:
        load_scenario(path).build_robot()
    assert info.value.key == "robot.urdf" and info.value.line == 2
    assert "case.toml:2: [robot] urdf: cannot read URDF" in str(info.value)


def test_the_document_of_an_orientation_run_reruns_with_orientation():
    """``scenario_from_run`` of a robot that controls its end frame's orientation writes
    ``orientation = true``, so the document builds the same robot again (with its orientation rows)."""
    from mm_pin.scenario_file import scenario_from_run

    robot = MobileManipulator.from_name("panda-on-platform", orientation=True)
    doc = scenario_from_run(robot, scenario_for(robot))
    assert doc["robot"]["orientation"] is True
    again = parse_scenario(doc).build_robot()
    assert again.orientation is True and again.n_outputs == robot.n_outputs


def test_the_document_of_a_run_reads_back_with_the_descriptions_limits(tmp_path):
    """``scenario_from_run``'s document, written and read back, takes the limits from the robot's
    description (``source = "urdf"``), not from a file of some other name."""
    from mm_pin.scenario_file import scenario_from_run

    robot = MobileManipulator.paper()
    path = _write(tmp_path, to_toml(scenario_from_run(robot, scenario_for(robot))))
    assert load_scenario(path).limits == {"source": "urdf"}


def test_a_document_written_without_a_header_holds_no_comment():
    """``to_toml`` without a header writes the tables only: its first line is the first table."""
    text = to_toml({"gains": {"kp": 16.0}})
    assert text.splitlines()[0] == "[gains]"
    assert not [line for line in text.splitlines() if line.startswith("#")]


def test_the_complete_document_of_a_default_line_task_writes_the_line_out(tmp_path):
    """A scenario file that leaves its line task's start and velocity to the robot's defaults: the
    complete document (what scenario.toml holds) writes the line that ran, start and velocity."""
    spec = load_scenario(_write(tmp_path, '[robot]\npreset = "paper"\n[task]\nkind = "line"\n'))
    robot = spec.build_robot()
    scenario = spec.scenario(robot)
    task = spec.complete(robot, scenario)["task"]
    assert task["kind"] == "line"
    assert task["start"] == list(scenario.line_start) and task["velocity"] == list(scenario.line_velocity)


def _tree_robot(tmp_path, extra: str = "") -> str:
    tree = make_tree(tmp_path)
    return (f"[robot]\nurdf = \"{tree.relative_to(tmp_path)}\"\narm_joints = {list(ARM_JOINTS)!r}\n"
            f"end_frame = \"tool_link\"\n{extra}").replace("'", '"')


def test_a_joint_locked_outside_its_limits_is_refused_at_the_locked_key(tmp_path):
    """A ``[robot] locked`` value outside the joint's limits is refused naming ``robot.locked``."""
    spec = load_scenario(_write(tmp_path, _tree_robot(tmp_path, "locked = { head_pan_joint = 9.0 }\n")))
    with pytest.raises(ScenarioError, match=r"\[robot\] locked: joint 'head_pan_joint' cannot be locked at 9") as info:
        spec.build_robot()
    assert info.value.key == "robot.locked"


def test_params_of_a_urdf_robot_are_refused(tmp_path):
    """``[robot] params`` (Table I of the generated robot) with a ``urdf`` is refused at ``robot.params``."""
    with pytest.raises(ScenarioError, match=r"\[robot\] params: changes the paper's generated robot; it cannot "
                                            r"change a urdf file") as info:
        load_scenario(_write(tmp_path, '[robot]\nurdf = "r.urdf"\n[robot.params]\nmc = 50.0\n'))
    assert info.value.key == "robot.params"


def test_a_scenario_files_payload_and_inertia_scale_reach_its_plant(tmp_path):
    """``[plant] payload_mass`` and ``inertia_scale`` are read into the scenario's plant under their names,
    and the command line runs that plant (its arguments carry them)."""
    from mm_pin.cli import _from_scenario_file, build_parser

    path = _write(tmp_path, '[robot]\npreset = "paper"\n[plant]\npayload_mass = 0.5\ninertia_scale = 1.2\n')
    spec = load_scenario(path)
    assert spec.plant["payload_mass"] == 0.5 and spec.plant["inertia_scale"] == 1.2
    args = build_parser().parse_args(["simulate", "--scenario", str(path)])
    _from_scenario_file(args)
    assert args.payload_mass == 0.5 and args.inertia_scale == 1.2


def test_a_scenario_files_limits_reach_the_run_unscaled_unless_it_scales_them(tmp_path):
    """The limits a ``--scenario`` run uses are its ``[limits]``: a limits file's velocity and effort as
    the file gives them when the scenario sets no velocity_scale, torque_limit or friction (no grip bound,
    no torque limit); with ``velocity_scale = 0.5`` every velocity limit is halved, a torque_limit table
    sets its joint's effort and ``friction`` is the run's grip."""
    import numpy as np

    from mm_pin.cli import _from_scenario_file, _limits, build_parser
    from mm_pin.limits import load_limits

    table = _write(tmp_path, "[arm_joint1]\neffort = 50.0\nvelocity = 2.0\n[arm_joint2]\nvelocity = 3.0\n",
                   "limits.toml")

    def used(extra: str):
        path = _write(tmp_path, f'[robot]\npreset = "paper"\n[limits]\nsource = "limits.toml"\n{extra}')
        args = build_parser().parse_args(["simulate", "--scenario", str(path)])
        _, robot, _, _ = _from_scenario_file(args)
        return args, robot, _limits(args, robot)

    args, robot, limits = used("")
    given = load_limits(robot, table)
    assert np.array_equal(limits.velocity, given.velocity) and np.array_equal(limits.effort, given.effort)
    assert list(limits.velocity[2:]) == [2.0, 3.0]
    assert args.grip is None and args.torque_limit is None
    args, robot, limits = used("velocity_scale = 0.5\ntorque_limit = {arm_joint2 = 30.0}\nfriction = 0.7\n")
    assert np.array_equal(limits.velocity, 0.5 * given.velocity)
    assert list(limits.effort[2:]) == [50.0, 30.0] and args.grip == 0.7


def test_the_completed_scenario_keeps_the_files_plant(tmp_path):
    """A scenario file's complete document keeps its ``[plant]`` (payload, inertia scale) when no other
    plant is given, and takes the one given otherwise."""
    spec = load_scenario(_write(tmp_path, '[robot]\npreset = "paper"\n[plant]\npayload_mass = 0.5\n'
                                          'inertia_scale = 1.2\n'))
    robot = spec.build_robot()
    doc = spec.complete(robot, spec.scenario(robot))
    assert doc["plant"]["payload_mass"] == 0.5 and doc["plant"]["inertia_scale"] == 1.2
    other = spec.complete(robot, spec.scenario(robot), plant={"kind": "ideal", "payload_mass": 2.0})
    assert other["plant"] == {"kind": "ideal", "payload_mass": 2.0}


def test_the_stored_scenarios_package_folders_are_relative_to_its_folder(tmp_path):
    """The complete document of a URDF robot written into a result folder gives its ROS package folders
    relative to that folder, so that the result tree can be moved with its workspace."""
    from mm_pin.scenario_file import scenario_from_run

    spec = load_scenario(_write(tmp_path, _tree_robot(tmp_path, 'package_dirs = ["ws/src"]\n')))
    robot = spec.build_robot()
    doc = scenario_from_run(robot, spec.scenario(robot), relative_to=tmp_path / "out")
    assert doc["robot"]["package_dirs"] == ["../ws/src"]
    assert doc["robot"]["urdf"] == "../ws/src/demo_description/urdf/robot.urdf.xacro"


def test_the_document_of_a_urdf_robots_run_rebuilds_the_same_robot(tmp_path):
    """``scenario_from_run`` of a robot from a URDF writes what built it, its reference point, wheel radius,
    wheel-axis tolerance and locked joints included, each under its own key: read back, the document
    builds a robot that describes itself the same, at the same home (a key misnamed is refused, a key
    left out falls back to another value)."""
    from mm_pin.scenario_file import scenario_from_run

    extra = ("reference_point = [0.35, 0.05]\nwheel_radius = 0.11\nwheel_axis_tolerance = 0.002\n"
             "locked = { head_pan_joint = 0.25 }\n")
    spec = load_scenario(_write(tmp_path, _tree_robot(tmp_path, extra)))
    robot = spec.build_robot()
    doc = scenario_from_run(robot, spec.scenario(robot))
    again = parse_scenario(doc).build_robot()
    # the rebuilt robot's home is the document's start, given by name: the same coordinates
    assert {k: v for k, v in again.describe().items() if k != "home"} == \
        {k: v for k, v in robot.describe().items() if k != "home"}
    assert again.home.tolist() == robot.home.tolist()
    assert again.reference_point == robot.reference_point == (0.35, 0.05)
    described = robot.describe()
    assert (described["wheel_radius"], described["wheel_axis_tolerance"]) == (0.11, 0.002)
    assert described["locked"]["head_pan_joint"] == 0.25


def test_the_complete_document_names_the_limits_file_relative_to_its_own_folder(tmp_path):
    """A scenario whose limits come from a file: its complete document written into another folder names
    that file relative to that folder (so the document read back there finds the same file), names it as
    read without a folder, and keeps ``urdf`` and ``none``, which are no files, as they are; the other
    limits keys are kept."""
    spec = load_scenario(_write(tmp_path, '[robot]\npreset = "paper"\n[limits]\nsource = "limits/mine.toml"\n'
                                          'velocity_scale = 0.5\n'))
    robot = spec.build_robot()
    scenario = spec.scenario(robot)
    out = tmp_path / "results" / "run"
    out.mkdir(parents=True)
    limits = spec.complete(robot, scenario, relative_to=out)["limits"]
    assert limits == {"source": "../../limits/mine.toml", "velocity_scale": 0.5}
    back = load_scenario(_write(out, to_toml(spec.complete(robot, scenario, relative_to=out)), "scenario.toml"))
    assert back.limits["source"] == spec.limits["source"] == str(tmp_path / "limits" / "mine.toml")
    assert spec.complete(robot, scenario)["limits"]["source"] == spec.limits["source"]
    for word in ("urdf", "none"):
        named = load_scenario(_write(tmp_path, f'[robot]\npreset = "paper"\n[limits]\nsource = "{word}"\n'))
        assert named.complete(robot, scenario, relative_to=out)["limits"] == {"source": word}


def test_a_hold_task_holds_its_given_point_and_without_one_the_start_end_point(tmp_path):
    """``kind = "hold"`` with a ``point`` is a line of zero velocity at that point (at any time), and the
    complete document writes that point; without one it holds the end point at the start, written out."""
    import numpy as np
    import pinocchio as pin

    given = load_scenario(_write(tmp_path, '[robot]\npreset = "paper"\n[task]\nkind = "hold"\npoint = [1.25, -0.5]\n'))
    robot = given.build_robot()
    scenario = given.scenario(robot)
    traj = given.trajectory(robot, scenario)
    for t in (0.0, 2.5):
        assert traj(t)[0].tolist() == [1.25, -0.5] and not np.any(traj(t)[1])
    assert given.complete(robot, scenario)["task"] == {"kind": "hold", "point": [1.25, -0.5]}
    bare = load_scenario(_write(tmp_path, '[robot]\npreset = "paper"\n[task]\nkind = "hold"\n', "bare.toml"))
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.configuration_from_coordinates(
        np.asarray(scenario.initial_coordinates)))
    start = data.oMf[robot.frame_end].translation[:2].tolist()
    assert bare.trajectory(robot, scenario)(1.0)[0].tolist() == start != [1.25, -0.5]
    assert bare.complete(robot, scenario)["task"] == {"kind": "hold", "point": start}


@pytest.mark.parametrize("value", ["[inf, 0.0]", "[0.0, -inf]", "[nan, 0.0]", "[true, 0.0]", "[0.0, \"1\"]",
                                   "[[0.1, 0.0]]", "[]", "0.1", "\"0.1, 0\"", "{ x = 0.1 }"])
def test_a_list_of_numbers_refuses_anything_but_a_non_empty_list_of_finite_numbers_at_its_key(tmp_path, value):
    """A key that takes a list of numbers (the line task's velocity) refuses an infinite or NaN entry, a
    boolean, a string or a list among them, an empty list, and a value that is no list, each as one
    ScenarioError at that key and line (never a TypeError); finite integers and floats are read as floats."""
    with pytest.raises(ScenarioError) as info:
        load_scenario(_write(tmp_path, f'[task]\nkind = "line"\nvelocity = {value}\n'))
    assert (info.value.key, info.value.line) == ("task.velocity", 3)
    assert "[task] velocity: must be a list of finite numbers, got " in str(info.value)
    spec = load_scenario(_write(tmp_path, '[task]\nkind = "line"\nvelocity = [1, -0.25]\n', "good.toml"))
    assert spec.task["velocity"] == (1.0, -0.25) and all(type(v) is float for v in spec.task["velocity"])


@pytest.mark.parametrize(("text", "key", "culprit"), [
    ("[push]\nwindow = [0.1, 0.2, 0.3]\n", "push.window", "[push] window: must hold 2 numbers, got 3"),
    ("[push]\nwindow = [0.1]\n", "push.window", "[push] window: must hold 2 numbers, got 1"),
    ('[robot]\nurdf = "r.urdf"\nreference_point = [0.3, 0.0, 0.1]\n', "robot.reference_point",
     "[robot] reference_point: must hold 2 numbers, got 3"),
])
def test_a_list_of_numbers_of_a_fixed_size_refuses_another_count_at_its_key(tmp_path, text, key, culprit):
    """The push window is ``[t1, t2]`` and the reference point ``[lx, ly]``: a list of another length is one
    ScenarioError at that key saying how many numbers it must hold and how many it has."""
    with pytest.raises(ScenarioError) as info:
        load_scenario(_write(tmp_path, text))
    assert info.value.key == key and culprit in str(info.value)


def _every_key(tmp_path) -> dict:
    """A document that sets every key of the schema (a urdf robot, a circle task, the MuJoCo plant, the QP),
    each to a value of its own."""
    return {
        "robot": {"urdf": str(tmp_path / "r.urdf"), "wheel_joints": ["wr", "wl"], "arm_joints": ["a1", "a2", "a3"],
                  "end_frame": "tool", "locked": {"head": 0.25}, "xacro_args": {"arm": "ur5", "n": 3},
                  "package_dirs": [str(tmp_path / "pkgs")], "wheel_radius": 0.11, "wheel_axis_tolerance": 1e-3,
                  "reference_point": [0.4, -0.05], "orientation": True},
        "start": {"x0": 0.5, "a1": 0.2},
        "task": {"kind": "circle", "centre": [1.0, 2.0], "radius": 0.3, "angular_velocity": 0.7, "phase": 0.1},
        "push": {"force": [1.0, 2.0, 3.0, 4.0], "window": [0.5, 0.75]},
        "gains": {"kp": 36.0, "kv": 12.0},
        "run": {"duration": 3.5, "dt": 0.005, "method": "Radau", "rtol": 1e-8, "atol": 1e-11},
        "observer": {"gain": 80.0},
        "plant": {"kind": "mujoco", "friction": 0.6, "timestep": 2e-4, "control_rate": 500.0, "payload_mass": 0.0,
                  "inertia_scale": 1.1},
        "controller": {"kind": "qp", "singularity": "damped"},
        "limits": {"source": "none", "torque_limit": {"a1": 20.0}, "velocity_scale": 0.5, "friction": 0.7},
    }


def test_every_key_of_a_scenario_file_is_read_into_its_place_with_its_value(tmp_path):
    """Each key of each table of the schema, set in a document, is read into the scenario unchanged (numbers
    as floats, lists of numbers as tuples, xacro arguments as strings): none is dropped, renamed or read from
    another table."""
    s = parse_scenario(_every_key(tmp_path))
    assert s.robot == {"urdf": str(tmp_path / "r.urdf"), "wheel_joints": ["wr", "wl"], "arm_joints": ["a1", "a2", "a3"],
                       "end_frame": "tool", "locked": {"head": 0.25}, "xacro_args": {"arm": "ur5", "n": "3"},
                       "package_dirs": [str(tmp_path / "pkgs")], "wheel_radius": 0.11, "wheel_axis_tolerance": 1e-3,
                       "reference_point": (0.4, -0.05), "orientation": True}
    assert s.start == {"x0": 0.5, "a1": 0.2}
    assert s.task == {"kind": "circle", "centre": (1.0, 2.0), "radius": 0.3, "angular_velocity": 0.7, "phase": 0.1}
    assert s.push == {"force": (1.0, 2.0, 3.0, 4.0), "window": (0.5, 0.75)}
    assert s.gains == {"kp": 36.0, "kv": 12.0}
    assert s.run == {"duration": 3.5, "dt": 0.005, "method": "Radau", "rtol": 1e-8, "atol": 1e-11}
    assert s.observer_gain == 80.0
    assert s.plant == {"kind": "mujoco", "friction": 0.6, "timestep": 2e-4, "control_rate": 500.0,
                       "payload_mass": 0.0, "inertia_scale": 1.1}
    assert s.controller == {"kind": "qp", "singularity": "damped"}
    assert s.limits == {"source": "none", "torque_limit": {"a1": 20.0}, "velocity_scale": 0.5, "friction": 0.7}
    for value in (*s.run.values(), *s.gains.values(), *s.plant.values()):
        assert not isinstance(value, int) or isinstance(value, bool)  # TOML integers read as floats


def test_a_scenario_file_without_keys_takes_the_documented_defaults():
    """An empty document is the paper's robot, a line task, the ideal plant, the closed-form law with the
    stop policy and the description's limits; nothing else is set."""
    s = parse_scenario({})
    assert s.robot == {"preset": "paper"} and s.start == {} and s.task == {"kind": "line"}
    assert s.push == {} and s.gains == {} and s.run == {} and s.observer_gain is None
    assert s.plant == {"kind": "ideal"}
    assert s.controller == {"kind": "closed-form", "singularity": "stop"}
    assert s.limits == {"source": "urdf"}
    assert parse_scenario({"push": {"force": 7}}).push == {"force": (7.0,)}  # one number for every component
    assert parse_scenario({"limits": {"torque_limit": 9}}).limits["torque_limit"] == 9.0


@pytest.mark.parametrize("table, key", [
    ("robot", "wheel_radius"), ("robot", "wheel_axis_tolerance"), ("task", "radius"), ("gains", "kp"),
    ("gains", "kv"), ("run", "duration"), ("run", "dt"), ("run", "rtol"), ("run", "atol"), ("observer", "gain"),
    ("plant", "friction"), ("plant", "timestep"), ("plant", "control_rate"), ("plant", "inertia_scale"),
    ("limits", "velocity_scale"), ("limits", "friction"), ("limits", "torque_limit"),
])
def test_a_quantity_that_must_be_positive_refuses_zero_and_less_at_its_key(tmp_path, table, key):
    """Gains, times, tolerances, rates, radii, frictions and scales must be > 0: zero and a negative value are
    errors naming the key, and a positive one is read."""
    for bad in (0.0, -1.0):
        doc = _every_key(tmp_path)
        doc[table][key] = bad
        with pytest.raises(ScenarioError, match=rf"\[{table}\] {key}: must be > 0"):
            parse_scenario(doc)
    doc = _every_key(tmp_path)
    doc[table][key] = 2.5
    read = {"robot": lambda s: s.robot, "task": lambda s: s.task, "gains": lambda s: s.gains, "run": lambda s: s.run,
            "observer": lambda s: {"gain": s.observer_gain}, "plant": lambda s: s.plant,
            "limits": lambda s: s.limits}[table](parse_scenario(doc))
    assert read[key] == 2.5


def test_a_payload_of_zero_is_read_and_a_negative_one_refused(tmp_path):
    """The payload mass may be 0 (none) but not negative; the circle's phase and angular velocity may be
    zero or negative (a direction and a starting angle)."""
    doc = _every_key(tmp_path)
    doc["plant"]["payload_mass"] = -0.5
    with pytest.raises(ScenarioError, match=r"\[plant\] payload_mass: must be >= 0"):
        parse_scenario(doc)
    doc = _every_key(tmp_path)
    doc["task"].update(angular_velocity=-0.7, phase=0.0)
    assert parse_scenario(doc).task["angular_velocity"] == -0.7 and parse_scenario(doc).task["phase"] == 0.0


def test_the_xacro_arguments_of_the_robot_table_reach_the_xacro_and_the_runs_document(tmp_path):
    """``[robot] xacro_args`` are handed to xacro: the tree's ``upper_arm`` argument (0.35 m by default
    in its file) set to 0.5 puts the elbow 0.5 m along the upper arm; the run's document writes the
    arguments back, and read again it builds the same arm."""
    from mm_pin.scenario_file import scenario_from_run

    def elbow_offset(robot: MobileManipulator) -> float:
        return float(robot.model.jointPlacements[robot.model.getJointId("elbow_joint")].translation[0])

    default = load_scenario(_write(tmp_path, _tree_robot(tmp_path))).build_robot()
    assert elbow_offset(default) == pytest.approx(0.35, abs=1e-12)
    spec = load_scenario(_write(tmp_path, _tree_robot(tmp_path, 'xacro_args = { upper_arm = "0.5" }\n')))
    robot = spec.build_robot()
    assert elbow_offset(robot) == pytest.approx(0.5, abs=1e-12)
    assert robot.describe()["xacro_args"] == {"upper_arm": "0.5"}
    doc = scenario_from_run(robot, spec.scenario(robot))
    assert doc["robot"]["xacro_args"] == {"upper_arm": "0.5"}
    assert elbow_offset(parse_scenario(doc).build_robot()) == pytest.approx(0.5, abs=1e-12)
    assert "xacro_args" not in scenario_from_run(default, spec.scenario(default))["robot"]


def test_the_runs_document_keeps_the_scenarios_duration_and_only_the_options_that_were_set():
    """``scenario_from_run``'s ``[run]`` holds the scenario's own duration (a ``duration`` among the run
    options does not replace it) and the options given, without those left unset (``None``, which TOML
    cannot hold); its ``[plant]`` likewise, the ideal plant when none is given. The document is writable."""
    from mm_pin.scenario_file import scenario_from_run

    robot = MobileManipulator.paper()
    scenario = scenario_for(robot)
    doc = scenario_from_run(robot, scenario, run={"duration": scenario.duration + 7.0, "method": "Radau",
                                                  "rtol": None, "atol": 1e-10},
                            plant={"kind": "mujoco", "friction": None, "timestep": 2e-4})
    assert doc["run"] == {"duration": scenario.duration, "method": "Radau", "atol": 1e-10}
    assert doc["plant"] == {"kind": "mujoco", "timestep": 2e-4}
    assert "None" not in to_toml(doc)
    bare = scenario_from_run(robot, scenario)
    assert bare["run"] == {"duration": scenario.duration} and bare["plant"] == {"kind": "ideal"}


def test_a_line_tasks_start_and_velocity_are_the_scenarios_line_each_on_its_own(tmp_path):
    """``[task]`` ``start`` and ``velocity`` of a line (also with ``kind`` left out: a line is the default)
    are the scenario's ``line_start`` and ``line_velocity`` and the task's line, each one given without the
    other keeping the robot's default for the other; the rest of the scenario is the robot's default case."""
    from dataclasses import replace

    import numpy as np

    robot = MobileManipulator.from_name("paper")
    default = scenario_for(robot)
    start, velocity = (1.25, -0.5), (0.1, -0.2)
    assert start != tuple(default.line_start) and velocity != tuple(default.line_velocity)
    cases = {
        '[task]\nkind = "line"\nstart = [1.25, -0.5]\nvelocity = [0.1, -0.2]\n': (start, velocity),
        '[task]\nstart = [1.25, -0.5]\nvelocity = [0.1, -0.2]\n': (start, velocity),
        '[task]\nvelocity = [0.1, -0.2]\n': (tuple(default.line_start), velocity),
        '[task]\nstart = [1.25, -0.5]\n': (start, tuple(default.line_velocity)),
    }
    for k, (text, (line_start, line_velocity)) in enumerate(cases.items()):
        spec = load_scenario(_write(tmp_path, '[robot]\npreset = "paper"\n' + text, f"case{k}.toml"))
        built = spec.build_robot()
        scenario = spec.scenario(built)
        assert scenario == replace(default, line_start=line_start, line_velocity=line_velocity), text
        p, v, a = spec.trajectory(built, scenario)(2.0)
        assert np.allclose(p, np.array(line_start) + 2.0 * np.array(line_velocity), rtol=0.0, atol=1e-12), text
        assert v.tolist() == list(line_velocity) and not a.any(), text
        task = spec.complete(built, scenario)["task"]
        assert task == {"kind": "line", "start": list(line_start), "velocity": list(line_velocity)}, text


def test_the_document_of_a_run_of_the_paper_robot_with_other_parameters_rebuilds_them(tmp_path):
    """``scenario_from_run`` of the paper's robot with parameters other than Table 1's writes them under
    ``[robot] params``: the document, written and read back, builds a robot with those parameters (and the
    same coordinates' names); Table 1's robot writes no ``params`` at all."""
    from mm_pin import PaperParams
    from mm_pin.scenario_file import scenario_from_run

    params = PaperParams(d=0.12, l1=0.5, l2=0.3, m1=3.0, m2=2.0, xb=0.08, yb=0.05)
    robot = MobileManipulator.paper(params)
    doc = scenario_from_run(robot, scenario_for(robot))
    assert doc["robot"]["preset"] == "paper" and doc["robot"]["params"] == params.as_dict()
    again = load_scenario(_write(tmp_path, to_toml(doc))).build_robot()
    assert again.params == params and again.names == robot.names
    table1 = MobileManipulator.paper()
    assert "params" not in scenario_from_run(table1, scenario_for(table1))["robot"]


def test_line_of_finds_the_key_then_its_table_then_nothing():
    """``line_of`` gives the 1-based line of a dotted key's assignment inside its table (not the same name in
    another table), of a sub-table's own header, or, for a key absent from a table that is there, the
    table's header line; ``None`` for a table that is not there. ``prefix`` names the enclosing table."""
    from mm_pin.scenario_file import line_of

    text = '[robot]\npreset = "paper"\n\n[gains]\nkv = 3\nkp = 4\n[run.options]\nrtol = 1e-6\n'
    assert line_of(text, "robot.preset") == 2
    assert line_of(text, "gains.kp") == 6 and line_of(text, "gains.kv") == 5
    assert line_of(text, "run.options") == 7  # a sub-table: its header
    assert line_of(text, "gains.posture") == 4  # absent from [gains]: the table's header
    assert line_of(text, "robot.kp") == 1  # kp is set, but in [gains], not in [robot]
    assert line_of(text, "limits.source") is None and line_of("", "gains.kp") is None
    nested = text.replace("[", "[scenario.")
    assert line_of(nested, "gains.kp", prefix="scenario.") == 6
    assert line_of(nested, "gains.posture", prefix="scenario.") == 4


def test_a_robot_error_no_key_explains_is_placed_at_the_robot_table(tmp_path, monkeypatch):
    """A robot-building failure whose message names none of ``[robot]``'s keys is reported at the
    ``robot`` table itself (key ``robot``, the line of its ``[robot]`` header)."""
    from mm_pin.errors import MmPinError

    def fail(*args, **kwargs):
        raise MmPinError("the model's total mass is not positive")

    monkeypatch.setattr(MobileManipulator, "from_name", fail)
    path = _write(tmp_path, "[task]\nvelocity = [0.1, 0.0]\n\n[robot]\npreset = \"paper\"\n")
    with pytest.raises(ScenarioError, match="total mass is not positive") as info:
        load_scenario(path).build_robot()
    assert info.value.key == "robot" and info.value.line == 4


def test_the_document_of_an_arm_on_platform_run_keeps_its_own_platform_params():
    """``scenario_from_run`` of an arm mounted on a platform of non-default parameters writes them under
    ``params``, so the document builds that same platform again (not the default one)."""
    from mm_pin.params import PaperParams
    from mm_pin.scenario_file import scenario_from_run

    params = PaperParams(mc=PaperParams().mc * 1.5, xb=PaperParams().xb + 0.02)
    robot = MobileManipulator.from_name("ur5-on-platform", params)
    doc = scenario_from_run(robot, scenario_for(robot))
    assert doc["robot"]["preset"] == "ur5-on-platform" and doc["robot"]["params"]["mc"] == params.mc
    again = parse_scenario(doc).build_robot()
    assert again.params == params


def test_a_urdf_robot_without_named_arm_joints_takes_the_paper_arms_joint_names(tmp_path):
    """``[robot] urdf`` with no ``arm_joints`` (and no wheel joints or end frame) uses the paper URDF's
    names (``arm_joint1``, ``arm_joint2``, ``end_point``): the paper's own URDF builds from the path alone."""
    from mm_pin.params import PaperParams
    from mm_pin.urdf import build_urdf

    (tmp_path / "paper.urdf").write_text(build_urdf(PaperParams()), encoding="utf-8")
    robot = load_scenario(_write(tmp_path, "[robot]\nurdf = \"paper.urdf\"\n")).build_robot()
    assert tuple(robot.arm_joints) == ("arm_joint1", "arm_joint2")
    assert tuple(robot.wheel_joints) == ("wheel_right_joint", "wheel_left_joint") and robot.end_frame == "end_point"
