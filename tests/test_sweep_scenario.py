"""Sweeps whose base case is a scenario: a case with nothing swept is ``mm-pin simulate --scenario`` of it,
a swept parameter is the scenario with that key changed, and bad scenarios are one error naming file, line and key."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import HANG_LIMIT_S, time_limit
from ros_tree import hold_scenario, make_tree

from mm_pin import sweep
from mm_pin.cli import main
from mm_pin.errors import InputError
from mm_pin.scenario_file import ScenarioError, load_scenario, to_toml
from mm_pin.simulate import SimulationResult

#: A paper's-robot case that differs from Simulation I in every table a sweep reads: start, a circle
#: task, push, window, gains, duration, sampling, and a payload the law does not know.
PAPER_CASE = {
    "robot": {"preset": "paper"},
    "start": {"theta1": 0.9, "theta2": -0.5},
    "task": {"kind": "circle", "centre": [0.7, 0.1], "radius": 0.15, "angular_velocity": 1.0},
    "push": {"force": [30.0, -20.0, 40.0, 10.0], "window": [0.3, 0.6]},
    "gains": {"kp": 16.0, "kv": 8.0},
    "run": {"duration": 1.0, "dt": 0.02},
    "plant": {"payload_mass": 0.5},
}

#: The same runs computed along two paths (the sweep's case, simulate's disturbed case) may differ
#: by rounding only; a parameter that does not reach the case, or reaches the wrong key, moves the
#: outputs by millimetres (a 2 kg payload moves them by more than 1e-4 m, see the test below).
SAME_RUN_M = 1e-9


@pytest.fixture(autouse=True)
def bounded():
    """A hang guard (minutes): a regression that hangs fails instead of blocking the suite."""
    with time_limit(HANG_LIMIT_S):
        yield


def _simulate(tmp_path, scenario_file, name: str) -> tuple[SimulationResult, SimulationResult]:
    """``mm-pin simulate --scenario FILE``'s disturbed and undisturbed results."""
    out = tmp_path / name
    assert main(["simulate", "--scenario", str(scenario_file), "--out", str(out), "--quiet", "--no-figures",
                 "--no-replay"]) == 0
    return (SimulationResult.load(out / "simulation1_disturbed.csv"),
            SimulationResult.load(out / "simulation1_undisturbed.csv"))


def _case(out, case: int) -> tuple[SimulationResult, SimulationResult]:
    return (SimulationResult.load(out / "cases" / f"case_{case}_disturbed.csv"),
            SimulationResult.load(out / "cases" / f"case_{case}_undisturbed.csv"))


def _assert_same_run(a: SimulationResult, b: SimulationResult) -> None:
    assert a.status == b.status and a.y.shape == b.y.shape and len(a.t) > 10
    assert np.max(np.abs(a.t - b.t)) <= 1e-12
    for name in ("y", "coords", "zeta", "tau"):
        assert np.max(np.abs(getattr(a, name) - getattr(b, name))) <= SAME_RUN_M, name


def _paper_scenario(tmp_path) -> object:
    path = tmp_path / "case.toml"
    path.write_text(to_toml(PAPER_CASE))
    return path


def _qp_scenario(tmp_path) -> object:
    """The limit-aware controller with the damped singularity policy (from a start 5 mrad off the
    stretched-out singularity, where the 'stop' policy stops at once), a per-joint torque table, velocity
    limits scaled until they bind, and the solver's tolerances: what a sweep takes from [controller],
    [limits] and [run]."""
    path = tmp_path / "case.toml"
    path.write_text(to_toml({
        **PAPER_CASE,
        "start": {"theta1": 0.9, "theta2": 0.005},
        "run": {"duration": 0.6, "dt": 0.02, "rtol": 1e-8, "atol": 1e-10},
        "controller": {"kind": "qp", "singularity": "damped"},
        "limits": {"torque_limit": {"arm_joint1": 9.0, "arm_joint2": 7.0}, "velocity_scale": 0.02},
    }))
    return path


def _ros_scenario(tmp_path) -> object:
    """A URDF robot from a ROS-like tree ($(find), xacro arguments, mesh wheels), its path relative to the file."""
    tree = make_tree(tmp_path)
    path = tmp_path / "case.toml"
    path.write_text(to_toml(hold_scenario(str(tree.relative_to(tmp_path)))))
    return path


@pytest.mark.parametrize("make", [_paper_scenario, _qp_scenario, _ros_scenario],
                         ids=["paper-circle-payload", "qp-limits-tolerances", "urdf-hold"])
def test_a_case_with_nothing_swept_is_simulate_of_its_scenario(tmp_path, make):
    """``scenario = "case.toml"`` (relative to the spec) with a grid that changes nothing runs what
    ``mm-pin simulate --scenario case.toml`` runs: the same disturbed and undisturbed outputs, states and
    torques, and the row's residual is theirs."""
    scenario_file = make(tmp_path)
    spec = tmp_path / "spec.toml"
    spec.write_text('scenario = "case.toml"\n[grid]\nforce_scale = [1.0]\n')
    rows = sweep.run_sweep(spec, tmp_path / "sweep", workers=1, progress=False, write_results=True)
    assert rows[0]["status"] == "completed", rows[0]["message"]
    disturbed, undisturbed = _simulate(tmp_path, scenario_file, "simulate")
    case_disturbed, case_undisturbed = _case(tmp_path / "sweep", 0)
    _assert_same_run(case_disturbed, disturbed)
    _assert_same_run(case_undisturbed, undisturbed)
    assert abs(rows[0]["decoupling_residual"] - disturbed.decoupling_residual(undisturbed)) <= SAME_RUN_M
    assert rows[0]["stop_time"] == pytest.approx(load_scenario(scenario_file).run["duration"])
    assert rows[0]["applied_force"] == list(load_scenario(scenario_file).push["force"])  # the scenario's push


@pytest.mark.parametrize(("parameter", "value", "table", "key"), [
    ("payload_mass", 2.0, "plant", "payload_mass"),
    ("kp", 36.0, "gains", "kp"),
    ("kv", 5.0, "gains", "kv"),
    ("window", [0.2, 0.7], "push", "window"),
    ("force", [-50.0, 10.0, 0.0, 60.0], "push", "force"),
    ("duration", 0.8, "run", "duration"),
    ("dt", 0.01, "run", "dt"),
    ("inertia_scale", 1.2, "plant", "inertia_scale"),
    ("control_rate", 250.0, "plant", "control_rate"),
    ("torque_limit", 6.0, "limits", "torque_limit"),
])
def test_a_swept_parameter_is_the_scenario_with_that_key_changed(tmp_path, parameter, value, table, key):
    """A grid over a scenario's parameter gives, for each value, the run of the scenario file with the key
    that parameter maps to (SCENARIO_KEYS) set to that value, and the value changes the outputs."""
    assert sweep.SCENARIO_KEYS[parameter] == f"{table}.{key}"
    scenario_file = _paper_scenario(tmp_path)
    default = load_scenario(scenario_file)
    base_value = sweep.scenario_defaults(default).get(parameter, sweep.PARAMETERS[parameter].default)
    if parameter == "force":
        base_value = list(default.push["force"])
    spec = {"scenario": str(scenario_file), "grid": {parameter: [base_value, value]}}
    rows = sweep.run_sweep(spec, tmp_path / "sweep", workers=1, progress=False, write_results=True)
    assert [r[parameter] for r in rows] == [base_value, value]
    changed = {table: {k: v for k, v in PAPER_CASE.get(table, {}).items()} for table in PAPER_CASE}
    changed.setdefault(table, {})[key] = value
    other = tmp_path / "changed.toml"
    other.write_text(to_toml(changed))
    disturbed, undisturbed = _simulate(tmp_path, other, "simulate")
    swept, swept_twin = _case(tmp_path / "sweep", 1)
    _assert_same_run(swept, disturbed)
    _assert_same_run(swept_twin, undisturbed)
    unchanged, _ = _case(tmp_path / "sweep", 0)
    if parameter in ("dt", "duration"):  # other samples of the same motion
        assert len(swept.t) != len(unchanged.t) and swept.t[-1] == pytest.approx(rows[1]["stop_time"])
        assert swept.t[-1] == pytest.approx(value if parameter == "duration" else 1.0)
        step = 2 if parameter == "dt" else 1
        n = min(len(swept.t[::step]), len(unchanged.t))
        assert np.max(np.abs(swept.y[::step][:n] - unchanged.y[:n])) <= 1e-6  # the integrator's tolerance
    else:  # the outputs, or (for the push, which the law cancels from y) the torques, differ
        n = min(len(unchanged.t), len(swept.t))
        change = max(np.max(np.abs(swept.y[:n] - unchanged.y[:n])), np.max(np.abs(swept.tau[:n] - unchanged.tau[:n])))
        assert change > 1e-4  # the value did reach the case


def test_a_scenario_table_in_the_spec_and_a_preset_name(tmp_path):
    """A [scenario] table of the same schema inside the spec is the same base case as the file it would
    be; ``scenario = "paper"`` is the shipped Simulation I scenario, whose cases equal a spec without one."""
    text = to_toml(PAPER_CASE).replace("\n[", "\n[scenario.").replace("[robot]", "[scenario.robot]", 1)
    assert text.count("[scenario.") == len(PAPER_CASE)
    embedded = tmp_path / "embedded.toml"
    embedded.write_text(text + "\n[grid]\nkp = [16.0, 25.0]\n")
    by_file = tmp_path / "by_file.toml"
    _paper_scenario(tmp_path)
    by_file.write_text('scenario = "case.toml"\n[grid]\nkp = [16.0, 25.0]\n')
    a, b = sweep.load_spec(embedded), sweep.load_spec(by_file)
    assert a.cases == b.cases and a.digest == b.digest
    rows = [sweep.run_case(c, scenario=a.scenario) for c in a.cases]
    assert [r["status"] for r in rows] == ["completed"] * 2

    plain = {"base": {"duration": 1.0, "window": [0.3, 0.6]}, "grid": {"kp": [16.0, 25.0]}}
    preset = {**plain, "scenario": "paper"}
    with_scenario = sweep.run_sweep(preset, tmp_path / "preset", workers=1, progress=False)
    without = sweep.run_sweep(plain, tmp_path / "plain", workers=1, progress=False)
    for x, y in zip(with_scenario, without, strict=True):
        assert {k: v for k, v in x.items() if k != "wall_time"} == {k: v for k, v in y.items() if k != "wall_time"}
    assert sweep.parse_spec(preset).digest != sweep.parse_spec(plain).digest  # a journal knows which it holds


def test_a_changed_scenario_file_is_a_different_spec(tmp_path):
    """The spec's hash covers its scenario: editing the scenario file refuses to resume into the old journal."""
    scenario_file = _paper_scenario(tmp_path)
    spec = tmp_path / "spec.toml"
    spec.write_text('scenario = "case.toml"\n[grid]\nforce_scale = [1.0]\n[base]\nduration = 0.2\n')
    sweep.run_sweep(spec, tmp_path / "out", workers=1, progress=False)
    scenario_file.write_text(scenario_file.read_text().replace("kp = 16.0", "kp = 17.0"))
    with pytest.raises(InputError, match="different spec"):
        sweep.run_sweep(spec, tmp_path / "out", workers=1, progress=False)


def _line(text: str, start: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), start=1) if line.startswith(start))


@pytest.mark.parametrize(("spec_text", "case_text", "words"), [
    pytest.param('[scenario.robot]\npreset = "paper"\n[scenario.gains]\nkpp = 3.0\n[grid]\nkp = [1.0]\n', None,
                 ["spec.toml:{kpp}: [scenario.gains] kpp: unknown key of [gains] 'kpp' (did you mean 'kp'?)"],
                 id="embedded-unknown-key"),
    pytest.param('[scenario.robt]\npreset = "paper"\n[grid]\nkp = [1.0]\n', None,
                 ["spec.toml:{[scenario.robt]}: [scenario.robt]: unknown table 'robt' (did you mean 'robot'?)"],
                 id="embedded-unknown-table"),
    pytest.param('[scenario.push]\nwindow = "soon"\n[grid]\nkp = [1.0]\n', None,
                 ["spec.toml:{window}: [scenario.push] window: must be a list of finite numbers, got the string "
                  "'soon'"], id="embedded-wrong-type"),
    pytest.param('scenario = "case.toml"\n[grid]\nkp = [1.0]\n', "[gains]\nkp = 25.0\nkvv = 3.0\n",
                 ["spec.toml:{scenario}: scenario 'case.toml'", "case.toml:3: [gains] kvv: unknown key of [gains] "
                  "'kvv' (did you mean 'kv'?)"], id="file-unknown-key"),
    pytest.param('scenario = "case.toml"\n[grid]\nkp = [1.0]\n', "[run]\nduration = true\n",
                 ["case.toml:2: [run] duration: must be a finite number, got the boolean true"], id="file-wrong-type"),
    pytest.param('description = "x"\nscenario = "nope.toml"\n[grid]\nkp = [1.0]\n', None,
                 ["spec.toml:{scenario}: scenario 'nope.toml': no such file", "nope.toml", "spec's folder",
                  "tiago"], id="missing-file"),
    pytest.param('scenario = 5\n[grid]\nkp = [1.0]\n', None,
                 ["spec.toml:{scenario}: scenario must be a scenario file", "got 5"], id="scenario-not-a-name"),
    pytest.param('[scenario.plant]\nkind = "mujoco"\n[grid]\nkp = [1.0]\n', None,
                 ["spec.toml:{kind}: [scenario.plant] kind: 'mujoco': a sweep runs the ideal plant"], id="mujoco"),
    pytest.param('scenario = "tiago"\n[grid]\nrobot = ["paper"]\n', None,
                 ["parameter 'robot' is the base scenario's ('tiago'", "got 'paper'"], id="robot-beside-scenario"),
    pytest.param('scenario = "tiago"\n[scenario.gains]\nkp = 1.0\n', None,
                 ["spec.toml", "not valid TOML"], id="scenario-twice"),
])
def test_bad_scenarios_in_a_spec_name_file_line_and_key(tmp_path, spec_text, case_text, words):
    """An embedded or named scenario with an unknown key (and the closest one), a wrong type, a missing file,
    the MuJoCo plant or a swept robot: one InputError line naming the file, the line and the key."""
    spec = tmp_path / "spec.toml"
    spec.write_text(spec_text)
    if case_text is not None:
        (tmp_path / "case.toml").write_text(case_text)
    with pytest.raises(InputError) as info:
        sweep.run_sweep(spec, tmp_path / "out", workers=1, progress=False)
    message = str(info.value)
    assert "\n" not in message
    for word in words:
        for name in ("kpp", "[scenario.robt]", "window", "scenario", "kind"):
            if "{" + name + "}" in word:
                word = word.replace("{" + name + "}", str(_line(spec_text, name)))
        assert word in message, (word, message)
    assert not (tmp_path / "out").exists()  # nothing is started for a bad spec


def test_embedded_scenario_errors_are_scenario_errors(tmp_path):
    """An error inside a spec's [scenario] table is a ScenarioError whose key and line are the table's."""
    spec = tmp_path / "spec.toml"
    spec.write_text('description = "d"\n\n[scenario.gains]\nkp = -1.0\n\n[grid]\nkv = [1.0]\n')
    with pytest.raises(ScenarioError) as info:
        sweep.load_spec(spec)
    assert info.value.key == "gains.kp" and info.value.line == 4 and "must be > 0" in str(info.value)


def test_cli_bad_scenario_in_a_spec_exits_2(tmp_path, capsys):
    """mm-pin sweep with a misspelled key in its scenario exits 2 with one line naming it."""
    spec = tmp_path / "spec.toml"
    spec.write_text('[scenario.run]\nduraton = 1.0\n[grid]\nkp = [1.0]\n')
    code = main(["sweep", str(spec), "--workers", "1", "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert "spec.toml:2: [scenario.run] duraton" in err and "did you mean 'duration'" in err


def test_the_example_scenario_spec_expands_as_documented():
    """examples/sweep_scenario.toml: TIAGo's shipped scenario, 3 payloads x 2 estimators, its duration
    replaced by [base], everything else the scenario's."""
    from pathlib import Path

    spec = sweep.load_spec(Path(__file__).resolve().parent.parent / "examples" / "sweep_scenario.toml")
    tiago = load_scenario("tiago")
    assert len(spec) == 6 and spec.scenario == tiago
    assert {c["robot"] for c in spec.cases} == {"tiago"} and {c["duration"] for c in spec.cases} == {2.0}
    assert sorted({c["payload_mass"] for c in spec.cases}) == [0.0, 1.0, 2.0]
    assert all(c["kp"] == tiago.gains["kp"] and c["window"] == list(tiago.push["window"]) for c in spec.cases)



class _Recorded:
    """A finished run as the sweep reads it (no simulation)."""

    def __init__(self) -> None:
        self.t = np.linspace(0.0, 1.0, 3)
        self.e = np.zeros((3, 2))
        self.tau = np.zeros((3, 4))
        self.status, self.message, self.stop_time, self.clipped_fraction = "completed", "", 1.0, None

    def decoupling_residual(self, other) -> float:
        return 0.0


def _record_runs(monkeypatch) -> tuple[list, list]:
    """Replace ``make_controller`` and ``simulate`` by recorders; their calls, in order."""
    import mm_pin.qp
    import mm_pin.simulate

    controllers: list = []
    runs: list = []
    monkeypatch.setattr(mm_pin.qp, "make_controller",
                        lambda kind, robot, task, **options: controllers.append((kind, robot, task, options)) or kind)
    monkeypatch.setattr(mm_pin.simulate, "simulate",
                        lambda plant, controller, **options: runs.append((plant, options)) or _Recorded())
    return controllers, runs


def test_a_base_scenario_whose_limits_name_no_source_reads_the_urdfs_limits():
    """A base scenario built in code whose ``limits`` has no ``source`` (only a torque table, or nothing)
    gives the limit-aware cases the URDF's limits, as ``mm-pin simulate --scenario`` reads such a scenario
    (and as the field's default says), with the table's efforts on top."""
    import dataclasses

    from mm_pin.limits import limits_of

    base = sweep.as_scenario({**PAPER_CASE, "controller": {"kind": "qp"}})
    robot = sweep._scenario_robot(base)
    urdf = limits_of(robot, "urdf")
    bare = sweep._scenario_limits(robot, dataclasses.replace(base, limits={}))
    assert np.array_equal(bare.velocity, urdf.velocity) and np.array_equal(bare.effort, urdf.effort)
    assert np.array_equal(bare.lower, urdf.lower) and np.array_equal(bare.upper, urdf.upper)
    tabled = sweep._scenario_limits(robot, dataclasses.replace(base, limits={"torque_limit": {"arm_joint1": 9.0}}))
    assert np.array_equal(tabled.velocity, urdf.velocity) and 9.0 in tabled.effort.tolist()


def test_a_scenarios_controller_limits_and_solver_options_reach_each_case(monkeypatch, tmp_path):
    """A sweep on a scenario gives each case the scenario's start, task and solver options (method, rtol, atol),
    and, with its limit-aware controller, the singularity policy, the per-joint torque table and the scaled
    velocity limits of its [limits]; a case's torque_limit then replaces the effort of every joint. The
    closed-form law refuses a singularity policy other than 'stop'."""
    from mm_pin.limits import limits_of

    base = sweep.as_scenario({**PAPER_CASE, "run": {"duration": 1.0, "dt": 0.02, "method": "LSODA", "rtol": 1e-7,
                                                    "atol": 1e-9},
                              "controller": {"kind": "qp", "singularity": "damped"},
                              "limits": {"torque_limit": {"arm_joint1": 9.0, "arm_joint2": 7.0},
                                         "velocity_scale": 0.5}})
    controllers, runs = _record_runs(monkeypatch)
    case = sweep.normalize_case({}, base)
    assert case["controller"] == "qp" and case["torque_limit"] is None  # a per-joint table is not a number
    sweep._simulate_case(case, None, base)
    robot = sweep._scenario_robot(base)
    scenario = base.scenario(robot)
    urdf = limits_of(robot)
    inputs = [robot.model.names[j] for j in robot.joint_ids]  # the joint of each torque
    for kind, model, task, options in controllers:
        assert kind == "qp" and model is robot and options["singularity"] == "damped"
        assert type(task) is type(base.trajectory(robot, scenario))
        limits = options["limits"]
        assert np.array_equal(limits.velocity, 0.5 * urdf.velocity)
        table = {**dict(zip(inputs, urdf.effort, strict=True)), "arm_joint1": 9.0, "arm_joint2": 7.0}
        assert dict(zip(inputs, limits.effort, strict=True)) == table
    for _, options in runs:
        assert (options["method"], options["rtol"], options["atol"]) == ("LSODA", 1e-7, 1e-9)
        assert np.array_equal(options["initial_coordinates"], scenario.initial_coordinates)
        assert (options["duration"], options["dt"]) == (1.0, 0.02)
    controllers.clear()
    sweep._simulate_case(sweep.normalize_case({"torque_limit": 5.0}, base), None, base)
    assert np.array_equal(controllers[0][3]["limits"].effort, np.full_like(urdf.effort, 5.0))
    with pytest.raises(InputError, match="singularity = 'damped'"):
        sweep._simulate_case(sweep.normalize_case({"controller": "closed-form"}, base), None, base)
    unlimited = sweep.as_scenario({**PAPER_CASE, "controller": {"kind": "qp"}, "limits": {"source": "none"}})
    controllers.clear()
    sweep._simulate_case(sweep.normalize_case({}, unlimited), None, unlimited)
    assert np.isfinite(urdf.velocity).any()  # (the URDF's limits are not none)
    assert not np.isfinite(controllers[0][3]["limits"].velocity).any()  # [limits] source = "none": none


def test_a_scenarios_values_are_the_defaults_of_its_cases():
    """scenario_defaults is what the scenario sets, by the parameter it maps to (SCENARIO_KEYS): PAPER_CASE's
    gains, window, run and payload; the rest, its push's force included (force_scale multiplies the
    scenario's), keep the sweep's defaults; a case's own value replaces the scenario's."""
    base = sweep.as_scenario({**PAPER_CASE, "plant": {"payload_mass": 0.5, "inertia_scale": 1.1,
                                                      "control_rate": 250.0},
                              "limits": {"torque_limit": 6.0, "friction": 0.7}, "controller": {"kind": "qp"}})
    assert sweep.scenario_defaults(base) == {
        "robot": "paper", "kp": 16.0, "kv": 8.0, "window": [0.3, 0.6], "duration": 1.0, "dt": 0.02,
        "controller": "qp", "payload_mass": 0.5, "inertia_scale": 1.1, "control_rate": 250.0, "torque_limit": 6.0,
        "grip": 0.7}
    case = sweep.normalize_case({"kv": 9.0}, base)
    assert (case["kp"], case["kv"], case["force"], case["force_scale"], case["observer_gain"]) == (
        16.0, 9.0, None, 1.0, None)
    assert case["window"] == [0.3, 0.6] and case["delay"] == 0 and case["payload_offset"] == [0.0, 0.0, 0.0]
    assert sweep.as_scenario(base) is base and sweep.as_scenario(None) is None
    assert sweep.as_scenario("paper").robot == {"preset": "paper"}
    from types import MappingProxyType

    assert sweep.as_scenario(MappingProxyType(PAPER_CASE)) == sweep.as_scenario(PAPER_CASE)  # any mapping
    with pytest.raises(InputError, match="scenario must be"):
        sweep.as_scenario(3)
