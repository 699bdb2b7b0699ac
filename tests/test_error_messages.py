"""docs/errors.md says "The example messages below were printed by the calls beside them": each example
that runs cheaply is run here, and its message compared with the one the page shows.

The expected text is read from docs/errors.md itself (the backquoted message holding a unique fragment),
so the page and the code cannot drift apart silently: a changed message fails here until the page says
it too. Where the page shows only part of a message (``...``, a placeholder path), that part is compared.
Examples left out (a run of several seconds, a signal to a running sweep, a Dask scheduler or worker) are
covered by the tests named in their own test files."""

from __future__ import annotations

import dataclasses
import errno
import functools
import importlib.util
import json
import math
import os
import re
import shutil
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from ros_tree import ARM_JOINTS, WHEEL_JOINTS, make_tree

import mm_pin.mujoco_plant
import mm_pin.simulate
from mm_pin import (
    GripBound,
    InertiaError,
    InputError,
    LimitAwareController,
    MissingDependency,
    MobileManipulator,
    NameNotFound,
    PaperParams,
    ParameterError,
    ResultFileError,
    SingularityError,
    UrdfError,
    build_urdf,
    check_inertials,
)
from mm_pin.cli import main
from mm_pin.control import DecouplingController
from mm_pin.errors import FileWriteError
from mm_pin.mujoco_plant import ContactSettings
from mm_pin.observer import MomentumObserver
from mm_pin.results import read_csv
from mm_pin.scenario import SIMULATION_I, scenario_for
from mm_pin.scenario_file import ScenarioError, load_scenario
from mm_pin.simulate import simulate
from mm_pin.sweep import parse_spec
from mm_pin.trajectory import Line
from mm_pin.urdf import DEFAULT_URDF, DEFAULT_XACRO

DOC = Path(__file__).resolve().parent.parent / "docs" / "errors.md"


@functools.lru_cache(maxsize=1)
def _doc() -> str:
    """docs/errors.md with its line breaks as spaces: a message wrapped over two lines reads as one."""
    return re.sub(r"[ \t]*\n[ \t]*", " ", DOC.read_text(encoding="utf-8"))


def documented(fragment: str) -> str:
    """The one backquoted text of docs/errors.md that holds ``fragment``."""
    spans = [s for s in re.findall(r"`([^`]*)`", _doc()) if fragment in s]
    assert len(spans) == 1, f"{fragment!r} is in {len(spans)} backquoted texts of {DOC.name}, not one: {spans}"
    return spans[0]


# ------------------------------------------------------------------------------------------ running the examples
@dataclasses.dataclass
class Ctx:
    """What an example's call may use: a folder of its own (the working directory) and monkeypatch."""

    tmp: Path
    monkeypatch: pytest.MonkeyPatch
    capsys: pytest.CaptureFixture[str]


@dataclasses.dataclass
class Outcome:
    """What a call gave: the error it raised, or the command line's exit code and stderr, or a text."""

    text: str
    error: BaseException | None = None
    code: int | str | None = None


class _Stopped(BaseException):
    """Raised in place of a long run once its announcement is out (never caught by the library)."""


def _stop(*args, **kwargs):
    raise _Stopped


def _raises(call: Callable[[], object]) -> Outcome:
    try:
        call()
    except Exception as exc:  # noqa: BLE001 - the example's class is checked by the test
        return Outcome(str(exc), error=exc)
    pytest.fail("the call raised nothing")


def _cli(ctx: Ctx, *argv: str) -> Outcome:
    ctx.capsys.readouterr()
    try:
        code: int | str | None = main(list(argv))
    except _Stopped:
        code = "stopped"
    return Outcome(ctx.capsys.readouterr().err, code=code)


def _quiet(*argv: str) -> tuple[str, ...]:
    return ("simulate", "--out", "out", *argv, "--no-figures", "--no-replay", "--quiet")


@functools.lru_cache(maxsize=1)
def _paper() -> MobileManipulator:
    return MobileManipulator.paper()


@functools.lru_cache(maxsize=2)
def _tiago(orientation: bool = False) -> MobileManipulator:
    return MobileManipulator.example("tiago", orientation=orientation)


def _tiago_task(robot: MobileManipulator) -> tuple[Line, np.ndarray]:
    sc = scenario_for(robot)
    return Line(sc.line_start, sc.line_velocity), np.array(sc.initial_coordinates, dtype=float)


def _write(ctx: Ctx, name: str, text: str) -> Path:
    path = ctx.tmp / name
    path.write_text(text, encoding="utf-8")
    return path


def _paper_urdf(ctx: Ctx, name: str, old: str, new: str) -> Path:
    xml = build_urdf()
    assert old in xml
    return _write(ctx, name, xml.replace(old, new, 1))


def _flag_urdf(ctx: Ctx) -> Path:
    """The paper's robot with a revolute flag on the platform, its range [-2.5, 2.5] rad."""
    flag = ('<link name="flag"><inertial><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" '
            'izz="1e-4"/></inertial></link><joint name="flag_joint" type="revolute"><parent link="platform"/>'
            '<child link="flag"/><axis xyz="0 0 1"/><limit lower="-2.5" upper="2.5" effort="1" velocity="1"/>'
            '</joint></robot>')
    return _paper_urdf(ctx, "flag.urdf", "</robot>", flag)


def _deck_urdf(ctx: Ctx, mesh: str) -> Path:
    """The paper's robot whose platform box is drawn by the mesh ``mesh``."""
    box = re.search(r'<box size="[^"]*"/>', build_urdf()).group(0)
    return _paper_urdf(ctx, "deck.urdf", box, f'<mesh filename="{mesh}"/>')


_TREE_FLAGS = ("--wheel-joints", *WHEEL_JOINTS, "--arm-joints", *ARM_JOINTS)


def _tree_model(ctx: Ctx, *argv: str, end_frame: str = "tool_link") -> Outcome:
    tree = make_tree(ctx.tmp)
    return _cli(ctx, "model", "--urdf", str(tree.relative_to(ctx.tmp)), *_TREE_FLAGS, "--end-frame", end_frame, *argv)


def _gripper_moved_away(ctx: Ctx) -> Outcome:
    ctx.monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    ctx.monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    tree = make_tree(ctx.tmp)
    shutil.move(str(ctx.tmp / "ws" / "src" / "gripper-pkg"), str(ctx.tmp / "elsewhere"))
    ctx.monkeypatch.chdir(tree.parent)
    return _cli(ctx, "model", "--urdf", tree.name, *_TREE_FLAGS, "--end-frame", "tool_link")


def _two_inertials() -> str:
    def link(name: str, mass: float, moments: tuple[float, float, float]) -> str:
        ixx, iyy, izz = moments
        return (f'<link name="{name}"><inertial><mass value="{mass}"/><inertia ixx="{ixx}" ixy="0" ixz="0" '
                f'iyy="{iyy}" iyz="0" izz="{izz}"/></inertial></link>')

    return '<robot name="t">' + link("a", -1.0, (1, 1, 1)) + link("b", 1.0, (1, 1, 5)) + "</robot>"


def _start_beyond_arm_7(ctx: Ctx) -> Outcome:
    robot = _tiago()
    task, start = _tiago_task(robot)
    start[3 + robot.nzeta - 1] = 3.0  # arm_7_joint, range +-2.0944 rad
    return _raises(lambda: simulate(robot, LimitAwareController(robot, task), initial_coordinates=start, duration=0.1))


def _fast_with_orientation(ctx: Ctx) -> Outcome:
    robot = _tiago(orientation=True)
    task, start = _tiago_task(robot)
    return _raises(lambda: simulate(robot, DecouplingController(robot, task), initial_coordinates=start,
                                    duration=0.05, backend="fast"))


def _backend_variable(ctx: Ctx) -> Outcome:
    ctx.monkeypatch.setenv("MM_PIN_BACKEND", "quick")
    return _raises(lambda: simulate(_paper(), DecouplingController(_paper()), duration=0.1))


def _swapped_columns(ctx: Ctx) -> Outcome:
    """Simulation I's start, 0.05 s, written and its theta1 and theta2 columns swapped, then replayed."""
    from mm_pin.replay import replay_file

    simulate(_paper(), DecouplingController(_paper()), initial_coordinates=SIMULATION_I.initial_coordinates,
             duration=0.05).save_csv("run.csv")
    lines = (ctx.tmp / "run.csv").read_text().splitlines()
    header = lines[0].split(",")
    i, j = header.index("theta1"), header.index("theta2")
    header[i], header[j] = header[j], header[i]
    _write(ctx, "swapped.csv", "\n".join([",".join(header), *lines[1:]]) + "\n")
    shutil.copy(ctx.tmp / "run.json", ctx.tmp / "swapped.json")
    return _raises(lambda: replay_file("swapped.csv", html="replay.html"))


def _full_disk(ctx: Ctx) -> Outcome:
    """The atomic write's rename fails as on a full disk; an earlier run.csv is left as it was."""
    result = simulate(_paper(), DecouplingController(_paper()), duration=0.05)
    earlier = _write(ctx, "run.csv", "an earlier run\n")

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    with ctx.monkeypatch.context() as patch:
        patch.setattr(os, "replace", full)
        outcome = _raises(lambda: result.save_csv("run.csv"))
    assert earlier.read_text() == "an earlier run\n"
    return outcome


def _without_xacro(ctx: Ctx) -> Outcome:
    from mm_pin.urdf import load_description

    shutil.copy(DEFAULT_XACRO, ctx.tmp / "robot.urdf.xacro")
    ctx.monkeypatch.setitem(sys.modules, "xacro", None)  # `import xacro` raises ImportError
    return _raises(lambda: load_description("robot.urdf.xacro"))


def _scenario(ctx: Ctx, name: str, text: str, *, build: bool = False) -> Outcome:
    path = _write(ctx, name, text)
    return _raises(lambda: load_scenario(path.name).build_robot() if build else load_scenario(path.name))


def _start_beyond_elbow(ctx: Ctx) -> Outcome:
    """The test tree's robot from a scenario whose [start] elbow_joint = 3.0 is on line 21."""
    tree = make_tree(ctx.tmp)
    head = (f'[robot]\nurdf = "{tree.relative_to(ctx.tmp)}"\narm_joints = {json.dumps(list(ARM_JOINTS))}\n'
            'end_frame = "tool_link"\n')
    text = head + "#\n" * (19 - head.count("\n")) + "[start]\nelbow_joint = 3.0\n"
    assert text.splitlines().index("elbow_joint = 3.0") == 20
    return _scenario(ctx, "bad.toml", text, build=True)


def _large_run(ctx: Ctx) -> Outcome:
    """A 3000 s Simulation I: announced, then stopped before its first solver step."""
    ctx.monkeypatch.setattr(mm_pin.simulate, "_Run", _stop)
    return _cli(ctx, "simulate", "--out", "out", "--duration", "3000", "--no-figures", "--no-replay")


def _long_mujoco_run(ctx: Ctx) -> Outcome:
    """Simulation I on MuJoCo at a 1e-7 s timestep: announced, then stopped before its first case."""
    ctx.monkeypatch.setattr(mm_pin.mujoco_plant, "simulate_mujoco", _stop)
    return _cli(ctx, "simulate", "--out", "out", "--plant", "mujoco", "--timestep", "1e-7", "--no-figures",
                "--no-replay")


def _missing_mesh_replay(ctx: Ctx) -> Outcome:
    urdf = _deck_urdf(ctx, "meshes/deck.stl")
    simulate(_paper(), DecouplingController(_paper()), duration=0.2).save_csv("run.csv")
    outcome = _cli(ctx, "replay", "run.csv", "--html", "replay.html", "--urdf", urdf.name)
    assert outcome.code == 0 and (ctx.tmp / "replay.html").is_file()
    return outcome


def _edited_journal(ctx: Ctx, change: Callable[[dict], None]) -> Outcome:
    """A two-case sweep run in o3, its case 1's row (journal line 3) edited by ``change``, then run again."""
    _write(ctx, "spec.toml", '[base]\nduration = 0.2\nwindow = [0.05, 0.1]\n[grid]\nkp = [16.0, 25.0]\n')
    argv = ("sweep", "spec.toml", "--out", "o3", "--workers", "1", "--quiet")
    assert _cli(ctx, *argv).code == 0
    journal = ctx.tmp / "o3" / "journal.jsonl"
    lines = journal.read_text().splitlines()
    row = json.loads(lines[2])
    assert row["case"] == 1 and row["kp"] == 25.0
    change(row)
    lines[2] = json.dumps(row)
    journal.write_text("\n".join(lines) + "\n")
    return _cli(ctx, *argv)


def _halve_residual(row: dict) -> None:
    row["decoupling_residual"] *= 0.5


def _status(result) -> Outcome:
    assert result.status == "solver_failed"
    return Outcome(result.message)


# ------------------------------------------------------------------------------------------ the examples
@dataclasses.dataclass(frozen=True)
class Example:
    """One example of docs/errors.md.

    Attributes:
        id: The test id.
        fragment: A part of the documented message found in no other backquoted text of the page.
        run: Makes the call; returns what it gave.
        error: The class it raises (exactly), or ``None`` for the command line, a status or a warning.
        code: The command line's exit code (``"stopped"``: the run was stopped after its announcement).
        call: The call as the page writes it before ``→`` (checked to stand there), if it does.
        warning: The command line prints it as a warning (``mm-pin: warning: ...``), not as its error.
        ends: The page shows the message's end only.
        placeholders: Replaces a placeholder of the page by what the call prints there.
        needs: Optional packages the call needs.
    """

    id: str
    fragment: str
    run: Callable[[Ctx], Outcome]
    error: type[BaseException] | None = None
    code: int | str | None = None
    call: str | None = None
    warning: bool = False
    ends: bool = False
    placeholders: Callable[[Path], dict[str, str]] | None = None
    needs: tuple[str, ...] = ()


EXAMPLES = [
    # ParameterError
    Example("param-negative-mass", "parameter mc=-1.0", lambda c: _raises(lambda: PaperParams(mc=-1)),
            ParameterError, call="`PaperParams(mc=-1)`"),
    Example("cli-param-huge-mass", "parameter mc=1e+300", lambda c: _cli(c, "model", "--param", "mc=1e300"),
            code=2, call="`--param mc=1e300`"),
    # InputError
    Example("control-rate-zero", "control_rate must be",
            lambda c: _raises(lambda: simulate(_paper(), DecouplingController(_paper()), control_rate=0.0)),
            InputError, call="`simulate(..., control_rate=0.0)`"),
    Example("cli-force-huge", "beyond MAX_FORCE", lambda c: _cli(c, *_quiet("--force", "1e300")), code=2,
            call="`--force 1e300`"),
    Example("cli-kv-huge", "MAX_SOLVER_STEPS =", lambda c: _cli(c, *_quiet("--kv", "1e12")), code=2,
            call="`--kv 1e12`"),
    Example("cli-rtol-huge", "rtol=1e+300", lambda c: _cli(c, *_quiet("--rtol", "1e300")), code=2,
            call="`--rtol 1e300`"),
    Example("cli-urdf-out-folder", "cannot write the URDF to results",
            lambda c: (c.tmp / "results").mkdir() or _cli(c, "urdf", "--out", "results/"), code=2,
            call="`mm-pin urdf --out results/`"),
    Example("cli-noise-huge", "q_std=1e+300", lambda c: _cli(c, *_quiet("--noise-q", "1e300", "--control-rate", "100")),
            code=2, call="`--noise-q 1e300 --control-rate 100`"),
    Example("cli-mujoco-friction", "friction must be a finite number",
            lambda c: _cli(c, *_quiet("--plant", "mujoco", "--friction", "-1")), code=2,
            call="`--plant mujoco --friction -1`", needs=("mujoco",)),
    Example("cli-mujoco-timestep", "whole number of MuJoCo timesteps",
            lambda c: _cli(c, *_quiet("--plant", "mujoco", "--timestep", "0.0003")), code=2,
            call="`--plant mujoco --timestep 0.0003`", needs=("mujoco",)),
    Example("torque-limit-bool", "torque_limit must be",
            lambda c: _raises(lambda: simulate(_paper(), DecouplingController(_paper()), torque_limit=True)),
            InputError, call="`simulate(..., torque_limit=True)`"),
    Example("compensate-string", "compensate must be",
            lambda c: _raises(lambda: DecouplingController(_paper(), compensate="false")), InputError,
            call='`DecouplingController(robot, compensate="false")`'),
    Example("observer-gain-string", "observer gain [1/s] must be",
            lambda c: _raises(lambda: MomentumObserver(_paper(), "100")),
            InputError, call='`MomentumObserver(robot, "100")`'),
    Example("contact-impratio-nan", "impratio must be",
            lambda c: _raises(lambda: ContactSettings(impratio=math.nan)), InputError,
            call="`ContactSettings(impratio=nan)`"),
    Example("cli-observer-too-fast", "--control-rate 100 is too slow",
            lambda c: _cli(c, *_quiet("--control-rate", "100")), code=2, call="`mm-pin simulate --control-rate 100`"),
    Example("cli-folder-in-the-way", "holds folders where the run writes",
            lambda c: (c.tmp / "results" / "summary.json").mkdir(parents=True)
            or _cli(c, "simulate", "--no-figures", "--no-replay", "--quiet"),
            code=2, call="a folder `results/summary.json`"),
    Example("vector-of-strings", "its entries are strings",
            lambda c: _raises(lambda: DecouplingController(_paper())(0.0, SIMULATION_I.initial_coordinates,
                                                                      ["0", "0", "0", "0"])), InputError),
    # UrdfError
    Example("urdf-radius-text", "<cylinder radius='big'>",
            lambda c: _raises(lambda: MobileManipulator.from_urdf(
                _paper_urdf(c, "big.urdf", '<cylinder radius="0.075"', '<cylinder radius="big"'))), UrdfError),
    Example("urdf-zero-axis", "<axis xyz='0 0 0'> is zero",
            lambda c: _raises(lambda: MobileManipulator.from_urdf(
                _paper_urdf(c, "zero_axis.urdf", '<axis xyz="0 0 1"/>', '<axis xyz="0 0 0"/>'))), UrdfError),
    Example("urdf-wheels-swapped", "wheel_joints must be (right, left)",
            lambda c: _raises(lambda: MobileManipulator.from_urdf(
                DEFAULT_URDF, wheel_joints=("wheel_left_joint", "wheel_right_joint"))), UrdfError,
            call='`from_urdf(..., wheel_joints=("wheel_left_joint", "wheel_right_joint"))`'),
    Example("urdf-p-ill-conditioned", "P_CONDITION_LIMIT): its diagonal",
            lambda c: _raises(lambda: MobileManipulator.paper(PaperParams(l1=1e-4, l2=1e-4, m1=1e-4, m2=1e-4))),
            UrdfError, call="`PaperParams(l1=1e-4, l2=1e-4, m1=1e-4, m2=1e-4)`"),
    Example("urdf-two-parents", "has two parents",
            lambda c: _raises(lambda: MobileManipulator.from_urdf(_paper_urdf(
                c, "two.urdf", "</robot>", '<joint name="extra" type="fixed"><parent link="platform"/>'
                '<child link="link2"/></joint></robot>'))), UrdfError, call="a second joint onto `link2`"),
    Example("urdf-arm-mimic", "mimics 'arm_joint1'",
            lambda c: _raises(lambda: MobileManipulator.from_urdf(_paper_urdf(
                c, "mimic.urdf", '<joint name="arm_joint2" type="revolute">',
                '<joint name="arm_joint2" type="revolute"><mimic joint="arm_joint1" multiplier="-1"/>'))), UrdfError,
            call='`<mimic joint="arm_joint1">` on `arm_joint2`'),
    Example("urdf-locked-outside-limits", "cannot be locked at 3 rad",
            lambda c: _raises(lambda: MobileManipulator.from_urdf(_flag_urdf(c), locked={"flag_joint": 3.0})),
            UrdfError, call='`locked={"flag_joint": 3.0}`'),
    Example("urdf-mesh-missing", "mesh /meshes/deck.stl",
            lambda c: _raises(lambda: MobileManipulator.from_urdf(_deck_urdf(c, "/meshes/deck.stl")).visual_model()),
            UrdfError, call="a URDF naming `/meshes/deck.stl` that is not there"),
    # PackageNotFound
    Example("cli-package-not-found", "ROS package 'demo_gripper' not found", _gripper_moved_away, code=2,
            call="`mm-pin model --urdf robot.urdf.xacro ...` with the gripper package moved away",
            placeholders=lambda tmp: {"package folders (ws/src)": f"package folders ({tmp / 'ws' / 'src'})"},
            needs=("xacro",)),
    # UrdfError, wheel geometry
    Example("cli-wheel-axes-tilted", "the wheel axes are not collinear",
            lambda c: _tree_model(c, "--xacro-arg", "wheel_tilt:=0.0008"), code=2,
            call="`--xacro-arg wheel_tilt:=0.0008`", needs=("xacro",)),
    Example("cli-wheel-radii-differ", "the wheel radii differ",
            lambda c: _tree_model(c, "--xacro-arg", "right_radius:=0.1002"), code=2,
            call="radii 0.1002 and 0.1 m", needs=("xacro",)),
    Example("cli-end-frame-on-platform", "end frame 'base_link' is on the platform",
            lambda c: _tree_model(c, end_frame="base_link"), code=2, call="`--end-frame base_link`",
            needs=("xacro",)),
    # ScenarioError
    Example("scenario-unknown-key", "case.toml:4: [gains] kpp",
            lambda c: _scenario(c, "case.toml", '[robot]\npreset = "paper"\n[gains]\nkpp = 3\n'), ScenarioError,
            call="`[gains] kpp = 3`"),
    Example("scenario-start-outside-limits", "bad.toml:21: [start] elbow_joint", _start_beyond_elbow, ScenarioError,
            call="`[start] elbow_joint = 3.0`", needs=("xacro",)),
    Example("scenario-number-as-string", "case.toml:2: [gains] kp",
            lambda c: _scenario(c, "case.toml", '[gains]\nkp = "25"\n'), ScenarioError, call='`[gains] kp = "25"`'),
    # InputError, limits
    Example("cli-limits-unknown-joint", "joint 'arm_9_joint' not found",
            lambda c: _write(c, "mine.toml", "[arm_9_joint]\neffort = 1.0\n")
            and _cli(c, *_quiet("--robot", "tiago", "--limits", "mine.toml")),
            code=2, call="`--limits mine.toml` with `[arm_9_joint]`"),
    Example("qp-start-outside-range", "the start puts 'arm_7_joint' at 3 rad", _start_beyond_arm_7, InputError,
            call="`simulate(robot, LimitAwareController(robot, task), initial_coordinates=...)` with `arm_7_joint` "
                 "at 3 rad", needs=("proxsuite",)),
    Example("cli-grip-without-qp", "--grip and --singularity are options", lambda c: _cli(c, *_quiet("--grip", "1.0")),
            code=2, call="`--grip 1.0`"),
    Example("grip-friction-zero", "grip friction mu must be", lambda c: _raises(lambda: GripBound(0.0)), InputError,
            call="`GripBound(0.0)`"),
    # InputError, backend
    Example("backend-unknown", "got 'gpu'",
            lambda c: _raises(lambda: simulate(_paper(), DecouplingController(_paper()), backend="gpu")), InputError,
            call='`simulate(..., backend="gpu")`'),
    Example("backend-fast-orientation", "backend='fast' cannot run this case", _fast_with_orientation, InputError,
            call='`simulate(tiago_with_orientation, controller, backend="fast")`'),
    Example("backend-variable-unknown", "MM_PIN_BACKEND must be one of", _backend_variable, InputError,
            call="`MM_PIN_BACKEND=quick`"),
    # InertiaError, NameNotFound, SingularityError
    Example("inertials-two-bad-links", "link 'a': mass -1.0",
            lambda c: _raises(lambda: check_inertials(_two_inertials())), InertiaError),
    Example("preset-unknown", "preset 'pr2' not found", lambda c: _raises(lambda: MobileManipulator.example("pr2")),
            NameNotFound, call='`MobileManipulator.example("pr2")`'),
    Example("phi-singular", "condition number 5.002e+06",
            lambda c: _raises(lambda: DecouplingController(_paper())(0.0, (0, 0, 0, 0, 0, 0.4, 1e-6), np.zeros(4))),
            SingularityError, call="`DecouplingController(robot)(0.0, (0, 0, 0, 0, 0, 0.4, 1e-6), zeta)`"),
    # ResultFileError, FileWriteError, MissingDependency
    Example("result-file-missing", "cannot read result file",
            lambda c: _raises(lambda: read_csv("/nonexistent/run.csv")),
            ResultFileError, call='`read_csv("/nonexistent/run.csv")`'),
    Example("result-columns-swapped", "its coordinates do not give its recorded outputs: at t=0 s y4",
            _swapped_columns, ResultFileError, call="a result with `theta1` and `theta2` swapped",
            needs=("meshcat",)),
    Example("write-full-disk", "No space left on device", _full_disk, FileWriteError,
            call='`result.save_csv("run.csv")` on a full disk'),
    Example("xacro-missing", "pip install xacro", _without_xacro, MissingDependency, ends=True),
    # the prose below the table
    Example("cli-singular-start-failure", "the disturbed case stopped singular at t = 0",
            lambda c: _write(c, "singular.toml", '[robot]\npreset = "paper"\n[start]\ntheta2 = 0.0\n')
            and _cli(c, "simulate", "--scenario", "singular.toml", "--out", "out", "--no-figures", "--no-replay",
                     "--quiet"), code=1),
    Example("rates-not-finite", "the state's rates are not finite",
            lambda c: _status(simulate(_paper(), DecouplingController(_paper()), initial_zeta=[1e300] * 4,
                                       duration=0.1)), ends=True),
    Example("cli-long-mujoco-run", "a long MuJoCo run", _long_mujoco_run, code="stopped", warning=True,
            needs=("mujoco",)),
    Example("cli-large-run", "a large run:", _large_run, code="stopped", warning=True),
    Example("cli-missing-mesh-placeholder", "drawn as placeholders", _missing_mesh_replay, code=0, warning=True,
            needs=("meshcat",)),
    Example("cli-scenario-nested-too-deeply", "bomb.toml: not a scenario",
            lambda c: _write(c, "bomb.toml", "x = " + "[" * 100_000 + "]" * 100_000)
            and _cli(c, "simulate", "--scenario", "bomb.toml", "--out", "out", "--quiet"), code=2),
    Example("sweep-spec-unknown-parameter", "sweep spec <dict>, [base]",
            lambda c: _raises(lambda: parse_spec({"base": {"kpp": 1}})), InputError,
            call='`parse_spec({"base": {"kpp": 1}})`'),
    Example("cli-sweep-scenario-unknown-key", "spec.toml:4: [scenario.gains] kpp",
            lambda c: _write(c, "spec.toml", '[scenario.robot]\npreset = "paper"\n[scenario.gains]\nkpp = 3.0\n'
                                             '[grid]\nkp = [1.0]\n')
            and _cli(c, "sweep", "spec.toml", "--out", "out", "--quiet"), code=2),
    Example("cli-sweep-scenario-missing", "scenario 'nope.toml': no such file",
            lambda c: _write(c, "spec.toml", 'scenario = "nope.toml"\n[grid]\nkp = [1.0]\n')
            and _cli(c, "sweep", "spec.toml", "--out", "out", "--quiet"), code=2),
    Example("cli-sweep-too-many-cases", "more than MAX_CASES = 1000000",
            lambda c: _write(c, "big.toml", "[grid]\n" + "".join(f"{name} = {[float(v) for v in range(1, 1001)]}\n"
                                                                for name in ("kp", "kv", "duration")))
            and _cli(c, "sweep", "big.toml", "--out", "out", "--quiet"), code=2),
    Example("cli-journal-parameter-edited", "column 'kp' is 99.0",
            lambda c: _edited_journal(c, lambda row: row.update(kp=99.0)), code=0, warning=True),
    Example("cli-journal-checksum", "its checksum does not match its values",
            lambda c: _edited_journal(c, _halve_residual), code=0, warning=True),
]


@pytest.mark.parametrize("example", EXAMPLES, ids=[e.id for e in EXAMPLES])
def test_the_documented_message_is_the_one_printed(example: Example, tmp_path, monkeypatch, capsys):
    """The example's message stands in docs/errors.md (once, beside its call where the page names one),
    and the call gives it: the documented class and exactly that message (the page's part of it where
    the page shows only a part); on the command line, the exit code and the message as the last line of
    stderr (``mm-pin: error: ...``) or as one warning line."""
    for module in example.needs:
        if importlib.util.find_spec(module) is None:
            pytest.skip(f"needs the {module} package")
    message = documented(example.fragment)
    if example.call is not None:
        assert f"{example.call} → `{message}`" in _doc(), f"{DOC.name} does not show {example.call} → {message!r}"
    monkeypatch.chdir(tmp_path)
    outcome = example.run(Ctx(tmp_path, monkeypatch, capsys))
    if example.placeholders is not None:
        for placeholder, value in example.placeholders(tmp_path).items():
            assert placeholder in message
            message = message.replace(placeholder, value)
    if example.error is not None:
        assert type(outcome.error) is example.error, f"{type(outcome.error).__name__}: {outcome.error}"
        assert_message(outcome.text, message, ends=example.ends)
        return
    if example.code is not None:
        assert outcome.code == example.code, outcome.text
        lines = outcome.text.strip().splitlines()
        if example.warning:
            warnings = [line for line in lines if line.startswith("mm-pin: warning: ") and _matches(line, message)]
            assert len(warnings) == 1, f"{message!r} is not one warning line of stderr:\n{outcome.text}"
            return
        assert lines, "nothing on stderr"
        expected = message if message.startswith("mm-pin: ") else "mm-pin: error: " + message
        assert_message(lines[-1], expected, ends=example.ends)
        return
    assert_message(outcome.text, message, ends=example.ends)


def _matches(actual: str, documented: str, ends: bool = False) -> bool:
    """Whether ``actual`` is ``documented``, each ``...`` of which stands for any text (and, with
    ``ends``, anything before it)."""
    pattern = ".*".join(re.escape(part) for part in documented.split("..."))
    return re.fullmatch((".*" if ends else "") + pattern, actual, flags=re.DOTALL) is not None


def assert_message(actual: str, documented: str, *, ends: bool = False) -> None:
    """``actual`` is the documented message: equal to it, or where the page shows parts of it (``...``)
    or its end only, made of them."""
    if "..." not in documented and not ends:
        assert actual == documented
    else:
        assert _matches(actual, documented, ends), f"{actual!r} is not {documented!r}"


def test_the_fragments_pick_distinct_examples():
    """Each example's fragment picks its own message of the page: no two examples test the same text, and
    every id is unique."""
    assert len({e.id for e in EXAMPLES}) == len(EXAMPLES)
    assert len({documented(e.fragment) for e in EXAMPLES}) == len(EXAMPLES)


def test_the_comparison_keeps_the_text_around_the_placeholders():
    """``...`` stands for any text and nothing else does: the parts around it must be there in order."""
    assert _matches("available: 'a', 'b'", "available: ...")
    assert _matches("at t=1.2 s: the motion blew up", "the motion blew up", ends=True)
    assert not _matches("available 'a'", "available: ...")
    assert not _matches("x: the motion blew up!", "the motion blew up", ends=True)
    assert not _matches("a [b] c", "a (...) c")
    assert not _matches("a.b", "a?b")
