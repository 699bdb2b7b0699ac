"""Scenario files: one TOML document describing a whole case (``mm-pin simulate --scenario FILE.toml``).

The tables and their keys (every table and key is optional; what is left out takes the robot's
Simulation-I-like default, :func:`mm_pin.scenario.scenario_for`)::

    [robot]       preset = "tiago"  (or "paper", "<arm>-on-platform"), params = {mc = 120}
                  or urdf = "robot.urdf.xacro", wheel_joints = [right, left], arm_joints = [...],
                  end_frame, locked = {joint = value}, xacro_args = {name = "value"},
                  package_dirs = [...], wheel_radius, wheel_axis_tolerance, reference_point = [lx, ly]
                  and, for both, orientation = false
    [start]       coordinate or joint name = value   (x0, y0, phi, theta_r, theta_l, arm joints) [m, rad]
    [task]        kind = "line" (start, velocity) | "circle" (centre, radius, angular_velocity, phase)
                  | "hold" (point; default the end point at the start)
    [push]        force = [Fv_x, Fv_y, Fr_x, Fr_y(, Fr_z)] or one number for all [N], window = [t1, t2] [s]
    [gains]       kp [1/s^2], kv [1/s]
    [run]         duration [s], dt [s], method, rtol, atol
    [observer]    gain [1/s]
    [plant]       kind = "ideal" | "mujoco", friction, timestep [s], control_rate [1/s],
                  payload_mass [kg], inertia_scale
    [controller]  kind = "closed-form" | "qp", singularity = "stop" | "damped"
    [limits]      source = "urdf" | "none" | "<file>", torque_limit = number or {joint = number},
                  velocity_scale, friction (grip coefficient mu)

``[controller]`` and ``[limits]`` are what ``mm-pin simulate --controller``, ``--singularity``,
``--limits``, ``--torque-limit``, ``--velocity-limit`` and ``--grip`` set (docs/limits.md): the
closed-form law reports its use of the limits (default: the description's), the limit-aware QP
keeps them.

Relative paths (``urdf``, ``package_dirs``, a ``limits.source`` file) are resolved from the
folder of the scenario file, never from the current folder, so a scenario moves with its robot;
the copy ``mm-pin simulate`` writes into its results folder (``scenario.toml``) names them
relative to that folder, so that rerunning it reproduces the run there, and on another machine
holding the same tree.

Errors are :class:`ScenarioError` lines naming the file, the line, the table and the key, with the
closest known key for a misspelled one.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .errors import InputError, MmPinError, NameNotFound
from .io import read_text

if TYPE_CHECKING:
    from .model import MobileManipulator
    from .scenario import Scenario

__all__ = ["CaseScenario", "ScenarioError", "load_scenario", "parse_scenario", "preset_scenario", "relative_path",
           "to_toml", "SCHEMA", "PRESET_FOLDER", "scenario_from_run"]

#: The shipped scenario files of the presets (``mm-pin simulate --scenario tiago``).
PRESET_FOLDER = Path(__file__).with_name("scenarios")

#: Every table and its keys.
SCHEMA: dict[str, tuple[str, ...]] = {
    "robot": ("preset", "params", "urdf", "wheel_joints", "arm_joints", "end_frame", "locked", "xacro_args",
              "package_dirs", "wheel_radius", "wheel_axis_tolerance", "reference_point", "orientation"),
    "start": (),  # any coordinate or joint name
    "task": ("kind", "start", "velocity", "centre", "radius", "angular_velocity", "phase", "point"),
    "push": ("force", "window"),
    "gains": ("kp", "kv"),
    "run": ("duration", "dt", "method", "rtol", "atol"),
    "observer": ("gain",),
    "plant": ("kind", "friction", "timestep", "control_rate", "payload_mass", "inertia_scale"),
    "controller": ("kind", "singularity"),
    "limits": ("source", "torque_limit", "velocity_scale", "friction"),
}
TASK_KINDS = ("line", "circle", "hold")
PLANT_KINDS = ("ideal", "mujoco")
CONTROLLER_KINDS = ("closed-form", "qp")
SINGULARITY_POLICIES = ("stop", "damped")


class ScenarioError(InputError):
    """A scenario file is malformed; the message names the file, the line, the table and the key.

    Attributes:
        source: The file (or ``<dict>``).
        key: The dotted key (``robot.wheel_joints``), or ``""`` for the whole document.
        line: The line of the key in the file (1-based), or ``None``.
    """

    def __init__(self, source: str, key: str, line: int | None, message: str, prefix: str = "") -> None:
        self.source, self.key, self.line, self.prefix = source, key, line, prefix
        where = f"{source}:{line}" if line else source
        table, _, rest = key.partition(".")
        if table:
            table = prefix + table
        elif prefix:  # the whole embedded document: the table that holds it
            table = prefix.rstrip(".")
        what = f"[{table}] {rest}: " if rest else (f"[{table}]: " if table else "")
        super().__init__(f"{where}: {what}{message}")


@dataclass(frozen=True)
class CaseScenario:
    """A parsed scenario file: one value per key, ``None`` where the file leaves the default.

    Attributes:
        robot: The ``[robot]`` table (``urdf`` and ``package_dirs`` as absolute paths).
        start: ``{coordinate or joint name: value}`` [m, rad].
        task: The ``[task]`` table (``kind`` always set).
        push: ``force`` (tuple or None) and ``window`` (pair or None).
        gains: ``kp``, ``kv``.
        run: ``duration``, ``dt``, ``method``, ``rtol``, ``atol``.
        observer_gain: ``[observer] gain`` [1/s].
        plant: The ``[plant]`` table (``kind`` always set).
        controller: ``kind`` and ``singularity`` (:mod:`mm_pin.qp`).
        limits: ``source``, ``torque_limit``, ``velocity_scale``, ``friction`` (:mod:`mm_pin.limits`).
        source: The file read, or ``None``.
        prefix: Where the document sits in its file: ``""`` for a scenario file, ``"scenario."``
            for the ``[scenario]`` table of a sweep spec (errors then name ``[scenario.push]``
            and its line).
    """

    robot: Mapping[str, Any] = field(default_factory=lambda: {"preset": "paper"})
    start: Mapping[str, float] = field(default_factory=dict)
    task: Mapping[str, Any] = field(default_factory=lambda: {"kind": "line"})
    push: Mapping[str, Any] = field(default_factory=dict)
    gains: Mapping[str, float] = field(default_factory=dict)
    run: Mapping[str, Any] = field(default_factory=dict)
    observer_gain: float | None = None
    plant: Mapping[str, Any] = field(default_factory=lambda: {"kind": "ideal"})
    controller: Mapping[str, str] = field(default_factory=lambda: {"kind": "closed-form", "singularity": "stop"})
    limits: Mapping[str, Any] = field(default_factory=lambda: {"source": "urdf"})
    source: Path | None = None
    text: str = field(default="", repr=False, compare=False)
    prefix: str = field(default="", repr=False, compare=False)

    # ------------------------------------------------------------------ errors
    def error(self, key: str, message: str) -> ScenarioError:
        """A :class:`ScenarioError` at ``key`` (``"start.elbow_joint"``) of this file."""
        return ScenarioError(str(self.source or "<dict>"), key, line_of(self.text, key, self.prefix), message,
                             prefix=self.prefix)

    # ------------------------------------------------------------------ building
    def build_robot(self) -> MobileManipulator:
        """The robot of ``[robot]``, its home set to ``[start]`` (so that a spatial arm's orientation
        target and a URDF robot's default P_r are taken there).

        Raises:
            ScenarioError: naming the key whose value the robot refuses (a joint or frame that does
                not exist, a posture outside the joint limits, ...).
        """
        from .model import MobileManipulator
        from .params import PaperParams

        r = self.robot
        orientation = bool(r.get("orientation", False))
        try:
            if r.get("urdf") is not None:
                robot = MobileManipulator.from_urdf(
                    r["urdf"], wheel_joints=r.get("wheel_joints") or ("wheel_right_joint", "wheel_left_joint"),
                    arm_joints=r.get("arm_joints") or ("arm_joint1", "arm_joint2"),
                    end_frame=r.get("end_frame") or "end_point", locked=r.get("locked"),
                    reference_point=r.get("reference_point"), package_dirs=r.get("package_dirs"),
                    wheel_radius=r.get("wheel_radius"), xacro_args=r.get("xacro_args"),
                    orientation=orientation, home=dict(self.start) or None,
                    **({"wheel_axis_tolerance": r["wheel_axis_tolerance"]}
                       if r.get("wheel_axis_tolerance") is not None else {}),
                )
            else:
                params = PaperParams(**r["params"]) if r.get("params") else None
                robot = MobileManipulator.from_name(r.get("preset") or "paper", params, orientation=orientation)
        except NameNotFound as exc:
            if exc.kind == "coordinate":
                raise self.error(f"start.{exc.name}", _unknown(exc.name, exc.available, "coordinate or arm joint")
                                 ) from exc
            key = {"joint": "robot.arm_joints", "frame": "robot.end_frame", "preset": "robot.preset",
                   "robot": "robot.preset"}.get(exc.kind, "robot")
            if exc.kind == "joint" and exc.name in (r.get("wheel_joints") or ()):
                key = "robot.wheel_joints"
            raise self.error(key, str(exc)) from exc
        except MmPinError as exc:
            raise self.error(_robot_key(str(exc), r), str(exc)) from exc
        coords = self.start_coordinates(robot)
        robot.set_home(coords)
        return robot

    def start_coordinates(self, robot: MobileManipulator) -> Any:
        """The start coordinates: ``[start]`` over the robot's home, each arm joint inside its limits.

        Raises:
            ScenarioError: an unknown name (with the closest one), or a joint outside its limits.
        """
        known = [*robot.names.coordinates, *robot.arm_joints]
        for name in self.start:
            if name not in known:
                raise self.error(f"start.{name}", _unknown(name, known, "coordinate or arm joint"))
        coords = robot.coordinates_from_names({k: v for k, v in self.start.items()})
        lower, upper = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
        for k, name in enumerate(robot.arm_joints):
            if robot.nq_joint[2 + k] != 1:
                continue
            i = robot.idx_q[2 + k]
            value = float(coords[5 + k])
            q = robot.signs[2 + k] * value
            if math.isfinite(lower[i]) and math.isfinite(upper[i]) and lower[i] < upper[i] and \
                    not lower[i] - 1e-12 <= q <= upper[i] + 1e-12:
                key = f"start.{name}" if name in self.start or robot.names.coordinates[5 + k] in self.start \
                    else "start"
                raise self.error(key, f"{name} = {value:g} is outside the joint's limits [{lower[i]:g}, "
                                 f"{upper[i]:g}] (the description's <limit>); choose a start posture inside them")
        return coords

    def scenario(self, robot: MobileManipulator) -> Scenario:
        """The :class:`mm_pin.scenario.Scenario` of this file for ``robot`` (built by :meth:`build_robot`)."""
        from .scenario import scenario_for

        base = scenario_for(robot)
        changes: dict[str, Any] = {"initial_coordinates": tuple(float(x) for x in robot.home)}
        task = self.task
        if task.get("kind", "line") == "line":
            if task.get("start") is not None:
                changes["line_start"] = tuple(task["start"])
            if task.get("velocity") is not None:
                changes["line_velocity"] = tuple(task["velocity"])
        force = self.push.get("force")
        if force is not None:
            k = robot.n_disturbance
            if len(force) == 1:
                force = tuple(force) * k
            if len(force) != k:
                raise self.error("push.force", f"takes one number or {k} ({', '.join(robot.names.disturbance)}), "
                                 f"got {len(force)}")
            changes["force"] = tuple(force)
        for key, name in (("window", "window"),):
            if self.push.get(key) is not None:
                changes[name] = tuple(self.push[key])
        for key in ("kp", "kv"):
            if self.gains.get(key) is not None:
                changes[key] = self.gains[key]
        if self.run.get("duration") is not None:
            changes["duration"] = self.run["duration"]
        if self.observer_gain is not None:
            changes["observer_gain"] = self.observer_gain
        return dataclasses.replace(base, **changes)

    def trajectory(self, robot: MobileManipulator, scenario: Scenario) -> Any:
        """The task: a :class:`~mm_pin.trajectory.Line`, :class:`~mm_pin.trajectory.Circle`, or a
        line of zero velocity at ``point`` (default: the end point at the start) for ``hold``."""
        import numpy as np
        import pinocchio as pin

        from .trajectory import Circle, Line

        task, kind = self.task, self.task.get("kind", "line")
        n = robot.n_end
        try:
            if kind == "circle":
                centre = task.get("centre")
                if centre is None:
                    raise self.error("task.centre", "a circle needs its centre [m]")
                # the keys left out take Circle's defaults, as in the library
                return Circle(tuple(centre), **{key: task[key] for key in ("radius", "angular_velocity", "phase")
                                                if task.get(key) is not None})
            if kind == "hold":
                point = task.get("point")
                if point is None:
                    q = robot.configuration_from_coordinates(np.asarray(scenario.initial_coordinates))
                    data = robot.model.createData()
                    pin.framesForwardKinematics(robot.model, data, q)
                    point = data.oMf[robot.frame_end].translation[:n].tolist()
                return Line(tuple(point), (0.0,) * n)
            return Line(scenario.line_start, scenario.line_velocity)
        except ScenarioError:
            raise
        except InputError as exc:
            raise self.error("task", str(exc)) from exc

    def run_options(self) -> dict[str, Any]:
        """``simulate`` options of ``[run]`` (without ``duration``)."""
        return {k: v for k, v in self.run.items() if k != "duration" and v is not None}

    def complete(self, robot: MobileManipulator, scenario: Scenario, *, run: Mapping[str, Any] | None = None,
                 plant: Mapping[str, Any] | None = None, relative_to: Path | None = None) -> dict:
        """The whole case as a TOML document (a dict), every value the run used written out (``run``
        and ``plant``: the options used, by default this file's), paths relative to ``relative_to``
        (the folder the document will be written to) when given."""
        doc = scenario_from_run(robot, scenario, run=self.run if run is None else run,
                                plant=self.plant if plant is None else plant, relative_to=relative_to)
        task = dict(self.task)
        if task.get("kind", "line") != "line":
            if task.get("kind") == "hold" and task.get("point") is None:  # the point it held, written out
                task["point"] = [float(x) for x in self.trajectory(robot, scenario)(0.0)[0]]
            doc["task"] = {k: _plain(v) for k, v in task.items() if v is not None}
        doc["controller"] = dict(self.controller)
        doc["limits"] = {k: (relative_path(v, relative_to) if k == "source" and v not in ("urdf", "none") else v)
                         for k, v in self.limits.items() if v is not None}
        return doc


# ---------------------------------------------------------------------------- reading
def load_scenario(path: str | Path) -> CaseScenario:
    """Read and check a scenario file (a path, or the name of a shipped preset scenario).

    Raises:
        ScenarioError: the file is not TOML (with its line), or a key is unknown (with a suggestion),
            of the wrong type, or out of range.
        InputError: the file cannot be read.
    """
    path = Path(path)
    if not path.suffix and not path.exists() and (PRESET_FOLDER / f"{path.name}.toml").is_file():
        path = PRESET_FOLDER / f"{path.name}.toml"
    text = read_text(path, "scenario file", InputError)
    try:
        import tomllib  # Python >= 3.11
    except ModuleNotFoundError:  # pragma: no cover - Python 3.10
        import tomli as tomllib  # type: ignore[no-redef]
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        match = re.search(r"line (\d+)", str(exc))
        raise ScenarioError(str(path), "", int(match.group(1)) if match else None, f"not valid TOML: {exc}") from exc
    except RecursionError as exc:  # arrays or tables nested thousands deep
        raise ScenarioError(str(path), "", None, "not a scenario: its arrays or tables are nested too deeply "
                            "for the TOML reader") from exc
    return parse_scenario(data, source=path, text=text)


def preset_scenario(name: str) -> CaseScenario:
    """The shipped scenario file of a preset (``"paper"``, ``"tiago"``, ``"panda-on-platform"``...)."""
    path = PRESET_FOLDER / f"{name}.toml"
    if not path.is_file():
        raise NameNotFound("scenario", name, sorted(p.stem for p in PRESET_FOLDER.glob("*.toml")))
    return load_scenario(path)


def parse_scenario(data: Mapping[str, Any], source: str | Path | None = None, text: str = "",
                   prefix: str = "") -> CaseScenario:
    """A :class:`CaseScenario` from a TOML document's dict (see the module's docstring for the keys).

    Relative paths are resolved from ``source``'s folder (the current folder for a dict).
    ``prefix`` is where the document sits inside ``text`` (``"scenario."`` for a sweep spec's
    ``[scenario]`` table), for the tables and lines that errors name.
    """
    src = Path(source) if source is not None else None
    probe = CaseScenario(source=src, text=text, prefix=prefix)

    def err(key: str, message: str) -> ScenarioError:
        return probe.error(key, message)

    for table, body in data.items():
        if table not in SCHEMA:
            raise err(table, _unknown(table, list(SCHEMA), "table"))
        if not isinstance(body, dict):
            raise err(table, f"must be a table ([{table}]), got {_kind(body)}")
        for key in body:
            if SCHEMA[table] and key not in SCHEMA[table]:
                raise err(f"{table}.{key}", _unknown(key, list(SCHEMA[table]), f"key of [{table}]"))
    base = src.resolve().parent if src is not None else Path.cwd()
    get = _Getter(data, err)

    robot: dict[str, Any] = {}
    r = data.get("robot", {})
    if "preset" in r and "urdf" in r:
        raise err("robot.urdf", "give either preset or urdf, not both")
    robot["preset"] = get.string("robot", "preset") if "urdf" not in r else None
    robot["urdf"] = str(_absolute(get.string("robot", "urdf") or "", base)) if "urdf" in r else None
    if robot["urdf"] is None:
        robot["preset"] = robot["preset"] or "paper"
        urdf_only = [k for k in r if k not in ("preset", "params", "orientation")]
        if urdf_only:
            raise err(f"robot.{urdf_only[0]}", "describes a urdf robot; a preset's joints and frames are fixed")
    elif "params" in r:
        raise err("robot.params", "changes the paper's generated robot; it cannot change a urdf file")
    preset = r.get("preset", "paper")
    if "params" in r and isinstance(preset, str) and preset != "paper" and not preset.endswith("-on-platform"):
        raise err("robot.params", f"changes the paper's platform; preset {preset!r} does not have it")
    robot["params"] = get.numbers_table("robot", "params") if "params" in r else None
    robot["wheel_joints"] = get.strings("robot", "wheel_joints", size=2)
    robot["arm_joints"] = get.strings("robot", "arm_joints")
    robot["end_frame"] = get.string("robot", "end_frame")
    robot["locked"] = get.numbers_table("robot", "locked")
    xacro = r.get("xacro_args")
    if xacro is not None and not (isinstance(xacro, dict) and all(isinstance(v, (str, int, float)) and
                                                                  not isinstance(v, bool) for v in xacro.values())):
        raise err("robot.xacro_args", f"must be a table of name = \"value\", got {_kind(xacro)}")
    robot["xacro_args"] = {str(k): str(v) for k, v in xacro.items()} if xacro else None
    dirs = get.strings("robot", "package_dirs")
    robot["package_dirs"] = [str(_absolute(d, base)) for d in dirs] if dirs is not None else None
    robot["wheel_radius"] = get.number("robot", "wheel_radius", positive=True)
    robot["wheel_axis_tolerance"] = get.number("robot", "wheel_axis_tolerance", positive=True)
    robot["reference_point"] = get.numbers("robot", "reference_point", size=2)
    robot["orientation"] = get.boolean("robot", "orientation")
    robot = {k: v for k, v in robot.items() if v is not None}

    start = get.numbers_table("", "start") or {}
    task: dict[str, Any] = {"kind": get.choice("task", "kind", TASK_KINDS) or "line"}
    for key in ("start", "velocity", "centre", "point"):
        task[key] = get.numbers("task", key)
    for key in ("radius", "angular_velocity", "phase"):
        task[key] = get.number("task", key, positive=(key == "radius"))
    allowed = {"line": ("start", "velocity"), "circle": ("centre", "radius", "angular_velocity", "phase"),
               "hold": ("point",)}[task["kind"]]
    for key in SCHEMA["task"][1:]:
        if task[key] is not None and key not in allowed:
            raise err(f"task.{key}", f"is not a key of a {task['kind']} task; its keys are {', '.join(allowed)}")
    task = {k: v for k, v in task.items() if v is not None}

    force = data.get("push", {}).get("force")
    push = {"force": (float(force),) if _is_number(force) else get.numbers("push", "force"),
            "window": get.numbers("push", "window", size=2)}
    if push["window"] is not None and not push["window"][0] < push["window"][1]:
        raise err("push.window", f"must be [t1, t2] with t1 < t2 [s], got {list(push['window'])}")
    gains = {k: get.number("gains", k, positive=True) for k in ("kp", "kv")}
    run = {"duration": get.number("run", "duration", positive=True), "dt": get.number("run", "dt", positive=True),
           "method": get.string("run", "method"), "rtol": get.number("run", "rtol", positive=True),
           "atol": get.number("run", "atol", positive=True)}
    plant = {"kind": get.choice("plant", "kind", PLANT_KINDS) or "ideal",
             "friction": get.number("plant", "friction", positive=True),
             "timestep": get.number("plant", "timestep", positive=True),
             "control_rate": get.number("plant", "control_rate", positive=True),
             "payload_mass": get.number("plant", "payload_mass", positive=True, zero=True),
             "inertia_scale": get.number("plant", "inertia_scale", positive=True)}
    if plant["kind"] == "ideal" and (plant["friction"] is not None or plant["timestep"] is not None):
        raise err("plant.friction" if plant["friction"] is not None else "plant.timestep",
                  "sets the MuJoCo plant: add kind = \"mujoco\"")
    controller = {"kind": get.choice("controller", "kind", CONTROLLER_KINDS) or "closed-form",
                  "singularity": get.choice("controller", "singularity", SINGULARITY_POLICIES) or "stop"}
    limits: dict[str, Any] = {"source": get.string("limits", "source") or "urdf"}
    if limits["source"] not in ("urdf", "none"):
        limits["source"] = str(_absolute(limits["source"], base))
    tl = data.get("limits", {}).get("torque_limit")
    limits["torque_limit"] = get.number("limits", "torque_limit", positive=True) if not isinstance(tl, dict) else \
        get.numbers_table("limits", "torque_limit", positive=True)
    limits["velocity_scale"] = get.number("limits", "velocity_scale", positive=True)
    limits["friction"] = get.number("limits", "friction", positive=True)
    return CaseScenario(
        robot=robot, start=start, task=task, push={k: v for k, v in push.items() if v is not None},
        gains={k: v for k, v in gains.items() if v is not None}, run={k: v for k, v in run.items() if v is not None},
        observer_gain=get.number("observer", "gain", positive=True), plant={k: v for k, v in plant.items()
                                                                            if v is not None},
        controller=controller, limits={k: v for k, v in limits.items() if v is not None}, source=src, text=text,
        prefix=prefix,
    )


class _Getter:
    """Typed reads of ``data[table][key]`` with errors naming the key."""

    def __init__(self, data: Mapping[str, Any], err: Any) -> None:
        self.data, self.err = data, err

    def _value(self, table: str, key: str) -> Any:
        return self.data.get(table, {}).get(key) if table else self.data.get(key)

    def _key(self, table: str, key: str) -> str:
        return f"{table}.{key}" if table else key

    def string(self, table: str, key: str) -> str | None:
        value = self._value(table, key)
        if value is not None and not isinstance(value, str):
            raise self.err(self._key(table, key), f"must be a string, got {_kind(value)}")
        return value

    def choice(self, table: str, key: str, choices: Sequence[str]) -> str | None:
        value = self.string(table, key)
        if value is not None and value not in choices:
            raise self.err(self._key(table, key), f"{value!r} is not one of {', '.join(map(repr, choices))}"
                           + _suggest(value, choices))
        return value

    def boolean(self, table: str, key: str) -> bool | None:
        value = self._value(table, key)
        if value is not None and not isinstance(value, bool):
            raise self.err(self._key(table, key), f"must be true or false, got {_kind(value)}")
        return value

    def number(self, table: str, key: str, positive: bool = False, zero: bool = False) -> float | None:
        value = self._value(table, key)
        if value is None:
            return None
        if not _is_number(value) or not math.isfinite(value):
            raise self.err(self._key(table, key), f"must be a finite number, got {_kind(value)}")
        if positive and not (value > 0 or (zero and value == 0)):
            raise self.err(self._key(table, key), f"must be {'>= 0' if zero else '> 0'}, got {value!r}")
        return float(value)

    def numbers(self, table: str, key: str, size: int | None = None) -> tuple[float, ...] | None:
        value = self._value(table, key)
        if value is None:
            return None
        if not isinstance(value, list) or not all(_is_number(v) and math.isfinite(v) for v in value) or not value:
            raise self.err(self._key(table, key), f"must be a list of finite numbers, got {_kind(value)}")
        if size is not None and len(value) != size:
            raise self.err(self._key(table, key), f"must hold {size} numbers, got {len(value)}")
        return tuple(float(v) for v in value)

    def strings(self, table: str, key: str, size: int | None = None) -> list[str] | None:
        value = self._value(table, key)
        if value is None:
            return None
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise self.err(self._key(table, key), f"must be a list of strings, got {_kind(value)}")
        if size is not None and len(value) != size:
            raise self.err(self._key(table, key), f"must hold {size} names, got {len(value)}")
        return list(value)

    def numbers_table(self, table: str, key: str, positive: bool = False) -> dict[str, float] | None:
        value = self._value(table, key)
        if value is None:
            return None
        if not isinstance(value, dict):
            raise self.err(self._key(table, key), f"must be a table of name = number, got {_kind(value)}")
        out = {}
        for name, number in value.items():
            if not _is_number(number) or not math.isfinite(number) or (positive and not number > 0):
                raise self.err(f"{self._key(table, key)}.{name}" if table else f"{key}.{name}",
                               f"must be a finite number{' > 0' if positive else ''}, got {_kind(number)}")
            out[str(name)] = float(number)
        return out


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _kind(value: object) -> str:
    if isinstance(value, bool):
        return f"the boolean {str(value).lower()}"
    if isinstance(value, str):
        return f"the string {value!r}"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return f"the list {value!r}"
    return repr(value)


def _suggest(name: str, known: Sequence[str]) -> str:
    close = difflib.get_close_matches(name, list(known), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _unknown(name: str, known: Sequence[str], what: str) -> str:
    return f"unknown {what} {name!r}{_suggest(name, known)}; known: {', '.join(known)}"


def line_of(text: str, key: str, prefix: str = "") -> int | None:
    """The 1-based line where dotted ``key`` (``table.key[.sub]``) is set in TOML ``text``, if found;
    ``prefix`` (``"scenario."``) is the table that holds the document inside ``text``."""
    if not text or not key:
        return None
    parts = key.split(".")
    table, name = (prefix + parts[0], parts[1]) if len(parts) > 1 else (prefix.rstrip("."), parts[0])
    own_header = f"{table}.{name}" if table else name
    current = ""
    header = re.compile(r"^\s*\[\s*([^\]\s]+)\s*\]")
    for number, line in enumerate(text.splitlines(), start=1):
        m = header.match(line)
        if m:
            current = m.group(1)
            if current == own_header:
                return number
            continue
        if current == table and re.match(rf"^\s*[\"']?{re.escape(name)}[\"']?\s*=", line):
            return number
    if table:
        for number, line in enumerate(text.splitlines(), start=1):
            m = header.match(line)
            if m and m.group(1) == table:
                return number
    return None


def _robot_key(message: str, robot: Mapping[str, Any]) -> str:
    """The ``[robot]`` key a robot-building error is about, guessed from its message."""
    for key, words in (("robot.wheel_joints", ("wheel",)), ("robot.end_frame", ("end frame", "end_frame")),
                       ("robot.arm_joints", ("arm joint", "arm_joints", "serial chain")),
                       ("robot.package_dirs", ("ROS package",)), ("robot.locked", ("locked",)),
                       ("robot.urdf", ("URDF", "xacro", "mesh"))):
        if any(w in message for w in words):
            return key
    return "robot"


def _absolute(path: str, base: Path) -> Path:
    expanded = Path(os.path.expanduser(path))
    return expanded if expanded.is_absolute() else (base / expanded).resolve()


def relative_path(path: str | None, folder: Path | None) -> str | None:
    """``path`` relative to ``folder`` (with ``/``), or as it is when there is no folder or no relative way."""
    if path is None or folder is None:
        return path
    try:
        return Path(os.path.relpath(Path(path).resolve(), Path(folder).resolve())).as_posix()
    except ValueError:  # another drive
        return str(path)


def _plain(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


# ---------------------------------------------------------------------------- writing
def scenario_from_run(robot: MobileManipulator, scenario: Scenario, *, run: Mapping[str, Any] | None = None,
                      plant: Mapping[str, Any] | None = None, relative_to: Path | None = None) -> dict:
    """The complete scenario document of a run of ``robot`` with ``scenario``: the robot as built,
    the start (every coordinate by name), the task line, the push, gains, run options and plant."""
    source = robot.describe()
    kind = source.get("kind")
    r: dict[str, Any] = {}
    if kind == "urdf":
        r["urdf"] = relative_path(source["path"], relative_to)
        r["wheel_joints"] = list(source["wheel_joints"])
        r["arm_joints"] = list(source["arm_joints"])
        r["end_frame"] = source["end_frame"]
        if source.get("locked"):
            r["locked"] = dict(source["locked"])
        if source.get("xacro_args"):
            r["xacro_args"] = dict(source["xacro_args"])
        if source.get("package_dirs"):
            r["package_dirs"] = [relative_path(d, relative_to) for d in source["package_dirs"]]
        if source.get("wheel_radius") is not None:
            r["wheel_radius"] = source["wheel_radius"]
        if source.get("wheel_axis_tolerance") is not None:
            r["wheel_axis_tolerance"] = source["wheel_axis_tolerance"]
        r["reference_point"] = list(robot.reference_point)
    elif kind == "preset":
        r["preset"] = source["name"]
    elif kind == "arm-on-platform":
        r["preset"] = f"{source['arm']}-on-platform"
        if source.get("params") and robot.params is not None and robot.params != type(robot.params)():
            r["params"] = dict(source["params"])
    else:
        r["preset"] = "paper"
        if robot.params is not None and robot.params != type(robot.params)():
            r["params"] = robot.params.as_dict()
    if robot.orientation:
        r["orientation"] = True
    start = {name: float(v) for name, v in zip(robot.names.coordinates, scenario.initial_coordinates, strict=True)}
    doc: dict[str, Any] = {
        "robot": r,
        "start": start,
        "task": {"kind": "line", "start": list(scenario.line_start), "velocity": list(scenario.line_velocity)},
        "push": {"force": list(scenario.force), "window": list(scenario.window)},
        "gains": {"kp": float(scenario.kp), "kv": float(scenario.kv)},
        "run": {"duration": float(scenario.duration), **{k: v for k, v in (run or {}).items()
                                                          if k != "duration" and v is not None}},
        "observer": {"gain": float(scenario.observer_gain)},
        "plant": {k: v for k, v in (plant or {"kind": "ideal"}).items() if v is not None},
        "controller": {"kind": "closed-form", "singularity": "stop"},
        "limits": {"source": "urdf"},
    }
    return doc


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise InputError(f"a scenario holds finite numbers only, got {value}")
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise InputError(f"cannot write {value!r} into a scenario file")


def _toml_key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else _toml_value(key)


def to_toml(doc: Mapping[str, Mapping[str, Any]], header: str = "",
            comments: Mapping[str, str] | None = None) -> str:
    """TOML text of a scenario document: one table per section, in :data:`SCHEMA`'s order;
    ``comments`` maps ``"table"`` or ``"table.key"`` to a comment written above it."""
    comments = comments or {}
    out = [f"# {line}".rstrip() for line in header.splitlines()] if header else []
    for table in [t for t in SCHEMA if t in doc] + [t for t in doc if t not in SCHEMA]:
        body = doc[table]
        if out:
            out.append("")
        if table in comments:
            out += [f"# {line}".rstrip() for line in comments[table].splitlines()]
        out.append(f"[{table}]")
        for key, value in body.items():
            note = comments.get(f"{table}.{key}")
            if note:
                out += [f"# {line}".rstrip() for line in note.splitlines()]
            out.append(f"{_toml_key(key)} = {_toml_value(value)}")
    return "\n".join(out) + "\n"
