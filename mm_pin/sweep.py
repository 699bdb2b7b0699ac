"""Parameter sweeps: many Simulation-I cases from one spec, on a local process pool or a Dask cluster.

A *spec* (a TOML file or a dict) holds ``[base]``, the parameters every case shares, and one
or more blocks of cases: ``[grid]`` (lists whose cartesian product gives the cases),
``[[grids]]`` (several such grids, each combined with ``[base]`` on its own, so that one
imperfection can vary alone) and ``[random]`` (``n`` seeded draws from ranges). Every case
runs :func:`run_case`: the disturbed run and the matching undisturbed run (same plant, same
imperfections, same noise seed, no push), and becomes one row of the sweep's table.

:func:`run_sweep` runs the cases serially, on a local
:class:`concurrent.futures.ProcessPoolExecutor` or through a ``dask.distributed`` scheduler,
always through :func:`run_case`; rows are sorted by case id, so the table does not depend on
the executor (only ``wall_time`` does). Each finished row is appended to a journal
(``journal.jsonl``, one JSON line per row, flushed): an interrupted sweep keeps its finished
rows, and running it again with the same spec and output folder computes only the missing
ones. The table goes to ``sweep.csv`` (and ``sweep.parquet`` when pyarrow is installed).

``mm-pin sweep SPEC.toml`` is the command line (:func:`add_cli`). The spec format, the
executors, resuming and the table's columns: ``docs/sweeps.md``.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import difflib
import functools
import hashlib
import io
import itertools
import json
import logging
import math
import os
import re
import sys
import time
import uuid
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .errors import InputError, MissingDependency, MmPinError, ResultFileError, cannot_write
from .io import atomic_write, read_text

if TYPE_CHECKING:
    from .model import MobileManipulator
    from .scenario_file import CaseScenario
    from .simulate import SimulationResult

__all__ = [
    "PARAMETERS",
    "COLUMNS",
    "RESULT_COLUMNS",
    "SCENARIO_KEYS",
    "SweepSpec",
    "SweepInterrupted",
    "SchedulerError",
    "ExecutorError",
    "load_spec",
    "parse_spec",
    "normalize_case",
    "run_case",
    "run_sweep",
    "read_table",
    "write_table",
    "add_cli",
    "JOURNAL_NAME",
    "TABLE_NAME",
]

#: File names inside a sweep's output folder.
JOURNAL_NAME = "journal.jsonl"
TABLE_NAME = "sweep.csv"
PARQUET_NAME = "sweep.parquet"
#: Folder (inside the output folder) of the per-case result CSVs written with ``write_results``.
CASES_DIR = "cases"
#: Version of the journal format; part of the spec hash.
JOURNAL_VERSION = 1
#: Largest number of cases a spec may expand to.
MAX_CASES = 1_000_000
#: Seconds to wait for a Dask scheduler to answer before giving up.
DEFAULT_CONNECT_TIMEOUT = 5.0

_NONE_WORDS = ("none", "null")
_log = logging.getLogger("mm_pin")
_INSTALL_DISTRIBUTED = "pip install mm_pin[distributed]"


# ---------------------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class Parameter:
    """One parameter of a case.

    Attributes:
        name: Its name in a spec and its column in the table.
        kind: ``"number"``, ``"integer"``, ``"name"`` (a robot name), ``"choice"`` (one of
            ``choices``), ``"vector"`` (a list of numbers) or ``"limit"`` (a number or a list of numbers).
        default: Its value when the spec does not give it (``None``: see ``doc``).
        unit: Its unit, for messages and docs.
        doc: What it means, in a few words.
        low: Lower bound of the value (or of every entry), ``None`` for none.
        strict: The bound is ``> low`` (else ``>= low``).
        optional: ``None`` (``"none"`` in TOML) is allowed.
        size: Required length of a vector (``None``: any length >= 1).
        allow_inf: Infinite values are allowed (a torque limit of ``inf`` means unlimited).
        choices: The values a ``"choice"`` takes.
    """

    name: str
    kind: str
    default: Any
    unit: str
    doc: str
    low: float | None = None
    strict: bool = False
    optional: bool = False
    size: int | None = None
    allow_inf: bool = False
    choices: tuple[str, ...] = ()

    def rule(self) -> str:
        """The rule a value must follow, in words."""
        if self.kind == "name":
            return "a robot name (mm-pin robots lists them)"
        if self.kind == "choice":
            return "one of " + ", ".join(repr(c) for c in self.choices)
        bound = "" if self.low is None else f" {'>' if self.strict else '>='} {self.low:g}"
        unit = f" [{self.unit}]" if self.unit else ""
        what = {"number": f"a finite number{bound}", "integer": f"an integer{bound}",
                "vector": (f"a list of {self.size} finite numbers" if self.size else "a list of finite numbers")
                + (f"{bound}" if bound else ""),
                "limit": f"a number{bound} or a list of them (inf: unlimited)"}[self.kind]
        return what + unit + (', or "none"' if self.optional else "")


_PARAMETER_LIST = (
    Parameter("robot", "name", "paper", "", "the robot: paper, tiago, panda-on-platform, ... (mm-pin robots)"),
    Parameter("kp", "number", 25.0, "1/s^2", "proportional gain on every output", low=0.0, strict=True),
    Parameter("kv", "number", 10.0, "1/s", "derivative gain on every output", low=0.0, strict=True),
    Parameter("force_scale", "number", 1.0, "", "factor on the push (the scenario's, or force)"),
    Parameter("force", "vector", None, "N", "the push w while it acts (default: the robot's scenario's)",
              optional=True),
    Parameter("window", "vector", (1.0, 2.0), "s", "(t1, t2): the push acts for t1 < t < t2", low=0.0, size=2),
    Parameter("duration", "number", 6.0, "s", "length of each run", low=0.0, strict=True),
    Parameter("dt", "number", 0.01, "s", "sampling interval of the results", low=0.0, strict=True),
    Parameter("observer_gain", "number", None, "1/s",
              "gain K_O of the momentum observer; none: the law uses the measured force", low=0.0, strict=True,
              optional=True),
    Parameter("control_rate", "number", None, "1/s",
              "rate of the sampled control law (zero-order hold); none: continuous control", low=0.0, strict=True,
              optional=True),
    Parameter("delay", "integer", 0, "samples", "measurement delay in control samples (needs control_rate)",
              low=0),
    Parameter("noise_q", "number", 0.0, "m, rad", "standard deviation of the noise on the coordinates "
              "(needs control_rate)", low=0.0),
    Parameter("noise_zeta", "number", 0.0, "rad/s", "standard deviation of the noise on zeta (needs control_rate)",
              low=0.0),
    Parameter("noise_seed", "integer", 0, "", "seed of the measurement noise", low=0),
    Parameter("torque_limit", "limit", None, "N m", "torque saturation, one number or one per input; none: "
              "unlimited (with controller = 'qp': the effort limits the QP keeps)", low=0.0, strict=True,
              optional=True, allow_inf=True),
    Parameter("controller", "choice", "closed-form", "", "the law: 'closed-form' (eqs. 11 + 13) or 'qp' (the "
              "limit-aware QP of mm_pin.qp, with the robot's URDF limits)", choices=("closed-form", "qp")),
    Parameter("grip", "number", None, "", "with controller = 'qp': the grip bound's friction coefficient mu; "
              "none: no grip bound", low=0.0, strict=True, optional=True),
    Parameter("payload_mass", "number", 0.0, "kg", "point mass carried at the end point by the plant (not the "
              "model)", low=0.0),
    Parameter("payload_offset", "vector", (0.0, 0.0, 0.0), "m", "the payload's offset from the end frame", size=3),
    Parameter("inertia_scale", "number", 1.0, "", "factor on every link's mass and inertia in the plant (not the "
              "model, not the payload)", low=0.0, strict=True),
)

#: The parameters of a case, by name, in table order.
PARAMETERS: dict[str, Parameter] = {p.name: p for p in _PARAMETER_LIST}

#: Columns of the table after the parameters, with their meaning.
RESULT_COLUMNS: dict[str, str] = {
    "applied_force": "the push w actually applied while it acts [N] (force_scale times force)",
    "status": "how the disturbed run ended: completed, singular, solver_failed, or error (the case raised)",
    "undisturbed_status": "how the matching undisturbed run ended",
    "stop_time": "time the disturbed run reached [s]",
    "decoupling_residual": "max |y - y_undisturbed| over the samples both runs have [m]",
    "rms_error": "RMS of the tracking error e over the disturbed run's samples and outputs [m]",
    "peak_error": "max |e| over the disturbed run [m]",
    "late_error": "max |e| over the second half of the disturbed run [m] (after the initial transient)",
    "peak_tau": "max |tau| over the disturbed run and every input [N m]",
    "clipped_fraction": "largest fraction (over the inputs) of control evaluations whose torque was clipped",
    "wall_time": "wall time of the case, both runs [s]",
    "message": "why a run stopped early, or the error of a case that raised (empty otherwise)",
}

#: Every column of the table, in order.
COLUMNS: tuple[str, ...] = ("case", "grid", *PARAMETERS, *RESULT_COLUMNS)

_KIND_TYPES = {"number": "float", "integer": "int", "name": "str", "choice": "str", "vector": "json", "limit": "json"}
#: The type of each column: ``int``, ``float``, ``str`` or ``json`` (lists, JSON text in files).
COLUMN_TYPES: dict[str, str] = {
    "case": "int", "grid": "str", **{p.name: _KIND_TYPES[p.kind] for p in _PARAMETER_LIST},
    "applied_force": "json", "status": "str", "undisturbed_status": "str", "stop_time": "float",
    "decoupling_residual": "float", "rms_error": "float", "peak_error": "float", "late_error": "float",
    "peak_tau": "float",
    "clipped_fraction": "float", "wall_time": "float", "message": "str",
}  # fmt: skip


#: Where each parameter sits in a scenario file (:mod:`mm_pin.scenario_file`), for a spec whose base
#: case is a scenario: the scenario's value is the parameter's default, and a case's value replaces it.
#: ``None``: the scenario schema has no such key; the parameter keeps its own default. ``robot`` is the
#: scenario's robot and cannot be swept beside a scenario; ``force = "none"`` is the scenario's push,
#: which ``force_scale`` multiplies; ``torque_limit`` takes the scenario's when it is one number (a
#: per-joint table stays in the limits the QP keeps); ``[observer] gain`` is ``mm-pin simulate``'s
#: estimated case, not the sweep's ``observer_gain`` (``"none"``: the measured force, the scenario's
#: disturbed case).
SCENARIO_KEYS: dict[str, str | None] = {
    "robot": "robot", "kp": "gains.kp", "kv": "gains.kv", "force_scale": None, "force": "push.force",
    "window": "push.window", "duration": "run.duration", "dt": "run.dt", "observer_gain": None,
    "control_rate": "plant.control_rate", "delay": None, "noise_q": None, "noise_zeta": None, "noise_seed": None,
    "torque_limit": "limits.torque_limit", "controller": "controller.kind", "grip": "limits.friction",
    "payload_mass": "plant.payload_mass", "payload_offset": None, "inertia_scale": "plant.inertia_scale",
}


def scenario_label(scenario: CaseScenario) -> str:
    """The ``robot`` column of a case whose base is ``scenario``: its preset's name, or its URDF's file name."""
    urdf = scenario.robot.get("urdf")
    return Path(urdf).name if urdf else str(scenario.robot.get("preset") or "paper")


def scenario_defaults(scenario: CaseScenario) -> dict[str, Any]:
    """The parameters a scenario sets (:data:`SCENARIO_KEYS`), as a case's values: the defaults of a spec
    whose base case is ``scenario``."""
    out: dict[str, Any] = {"robot": scenario_label(scenario)}
    sections = {"gains": scenario.gains, "push": {"window": scenario.push.get("window")}, "run": scenario.run,
                "plant": scenario.plant, "controller": scenario.controller, "limits": scenario.limits}
    for name, key in SCENARIO_KEYS.items():
        if key is None or name in ("robot", "force"):
            continue
        table, _, entry = key.partition(".")
        value = sections[table].get(entry)
        if value is None or isinstance(value, Mapping):  # not set, or a per-joint torque table
            continue
        out[name] = list(value) if isinstance(value, (list, tuple)) else value
    return out


def _robot_names() -> list[str]:
    from .robots import preset_names

    return preset_names()


def _is_number(value: Any) -> bool:
    import numbers

    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _check_value(p: Parameter, value: Any) -> Any:
    """``value`` checked against ``p`` and normalised (floats, ints, lists); raises InputError."""
    if p.optional and (value is None or (isinstance(value, str) and value.strip().lower() in _NONE_WORDS)):
        return None

    def bad(detail: str = "") -> InputError:
        return InputError(f"parameter {p.name!r} must be {p.rule()}, got {value!r}{detail}")

    def number(x: Any, integer: bool = False) -> float | int:
        if not _is_number(x):
            raise bad()
        if integer:
            if not math.isfinite(float(x)) or float(x) != math.floor(float(x)):  # floor(inf) raises
                raise bad()
            v: float | int = int(x)
        else:
            v = float(x)
        if math.isnan(v) or (math.isinf(v) and not p.allow_inf):
            raise bad()
        if p.low is not None and (v <= p.low if p.strict else v < p.low):
            raise bad()
        return v

    if p.kind == "name":
        if not isinstance(value, str):
            raise bad()
        names = _robot_names()
        if value not in names:
            raise InputError(f"parameter 'robot': unknown robot {value!r}; known robots: {', '.join(names)}")
        return value
    if p.kind == "choice":
        if value not in p.choices:
            raise bad()
        return value
    if p.kind in ("number", "integer"):
        return number(value, integer=p.kind == "integer")
    if p.kind == "limit" and _is_number(value):
        return number(value)
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Iterable):
        raise bad()
    items = list(value)
    if not items or (p.size is not None and len(items) != p.size):
        raise bad()
    out = [float(number(x)) for x in items]
    if p.name == "window" and not out[0] < out[1]:
        raise bad(" (t1 must be < t2)")
    return out


def _unknown(name: str, where: str) -> InputError:
    close = difflib.get_close_matches(name, list(PARAMETERS), n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return InputError(f"{where}: unknown parameter {name!r}{hint}; known parameters: {', '.join(PARAMETERS)}")


def normalize_case(params: Mapping[str, Any], scenario: CaseScenario | None = None) -> dict[str, Any]:
    """Every parameter of a case, checked, with the defaults filled in.

    ``params`` may also hold ``case`` (the case id) and ``grid`` (the label of its block),
    which are kept. With ``scenario`` (the spec's base case), the defaults are the scenario's
    values (:func:`scenario_defaults`) and ``robot`` is its robot.

    Raises:
        InputError: an unknown parameter, a value of the wrong type or out of range, or
            options that do not go together (``delay`` or noise without ``control_rate``,
            ``dt`` longer than ``duration``, ``robot`` other than the scenario's); the message
            names the parameter.
    """
    if not isinstance(params, Mapping):
        raise InputError(f"a case must be a table of parameters, got {params!r}")
    for name in params:
        if name not in PARAMETERS and name not in ("case", "grid"):
            raise _unknown(str(name), "case")
    out: dict[str, Any] = {"case": params.get("case"), "grid": str(params.get("grid", ""))}
    if out["case"] is not None and not (isinstance(out["case"], int) and not isinstance(out["case"], bool)):
        raise InputError(f"the case id must be an integer, got {out['case']!r}")
    defaults = {p.name: p.default for p in _PARAMETER_LIST}
    if scenario is not None:
        defaults.update(scenario_defaults(scenario))
        label = defaults["robot"]
        if params.get("robot", label) != label:
            raise InputError(f"parameter 'robot' is the base scenario's ({label!r}, its [robot] table), got "
                             f"{params['robot']!r}: a spec with a scenario sweeps that robot only")
    for p in _PARAMETER_LIST:
        value = params[p.name] if p.name in params else defaults[p.name]
        out[p.name] = value if scenario is not None and p.name == "robot" else _check_value(p, value)
    if out["dt"] > out["duration"]:
        raise InputError(f"parameter 'dt' ({out['dt']:g} s) must not exceed 'duration' ({out['duration']:g} s)")
    if out["control_rate"] is None:
        for name in ("delay", "noise_q", "noise_zeta"):
            if out[name]:
                what = "a measurement delay is counted in control samples" if name == "delay" else (
                    "measurement noise is what a sampled law reads")
                raise InputError(f"parameter {name!r}={out[name]!r} needs 'control_rate' ({what}); "
                                 "give control_rate [1/s]")
    return out


# ---------------------------------------------------------------------------------------- specs
@dataclass(frozen=True)
class SweepSpec:
    """A checked, expanded sweep spec.

    Attributes:
        cases: One dict per case: ``case`` (id 0, 1, ...), ``grid`` (its block's label) and
            every parameter (:func:`normalize_case`).
        digest: Hash of the cases (hex); a journal records it, so that a sweep resumes only
            with the same cases.
        source: Where the spec came from (a file name, or ``"<dict>"``).
        description: The spec's ``description``, if any.
        scenario: The base case (the spec's ``scenario``), or ``None``: the robot's
            Simulation-I-like scenario (:func:`mm_pin.scenario.scenario_for`).
    """

    cases: tuple[dict[str, Any], ...]
    digest: str
    source: str = "<dict>"
    description: str = ""
    scenario: CaseScenario | None = None

    def __len__(self) -> int:
        return len(self.cases)


_TOP_KEYS = ("description", "scenario", "base", "grid", "grids", "random")


def _toml_loads(text: str, source: str) -> dict[str, Any]:
    try:
        import tomllib  # Python >= 3.11
    except ImportError:  # pragma: no cover - Python 3.10
        try:
            import tomli as tomllib  # type: ignore[no-redef]
        except ImportError as exc:
            raise MissingDependency("reading a TOML sweep spec on Python 3.10 needs tomli: pip install tomli") from exc
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"sweep spec {source} is not valid TOML: {exc}") from exc
    except RecursionError:  # arrays or tables nested thousands deep
        raise InputError(f"sweep spec {source} is nested too deeply to be a sweep spec") from None


def _spec_scenario(value: Any, source: str, text: str) -> CaseScenario:
    """The base case a spec's ``scenario`` names (a scenario file, relative to the spec's folder, or a
    preset's name) or holds (a ``[scenario]`` table of the scenario schema)."""
    from .scenario_file import PRESET_FOLDER, line_of, load_scenario, parse_scenario

    line = line_of(text, "scenario")
    where = f"sweep spec {source}" + (f":{line}" if line else "")
    spec_path = None if source == "<dict>" else Path(source)
    if isinstance(value, Mapping):
        return parse_scenario(value, source=spec_path, text=text, prefix="scenario.")
    if not isinstance(value, str) or not value.strip():
        raise InputError(f"{where}: scenario must be a scenario file (relative to the spec's folder), a preset's "
                         f"name or a [scenario] table of the scenario schema, got {value!r}")
    folder = spec_path.parent if spec_path is not None else Path()
    path = Path(os.path.expanduser(value))
    path = path if path.is_absolute() else folder / path
    presets = sorted(p.stem for p in PRESET_FOLDER.glob("*.toml"))
    if not path.is_file():
        if not Path(value).suffix and value in presets:
            path = PRESET_FOLDER / f"{value}.toml"
        else:
            what = "a folder" if path.is_dir() else "no such file"
            raise InputError(f"{where}: scenario {value!r}: {what} ({path}; a relative path is read from the spec's "
                             f"folder), nor a preset's scenario ({', '.join(presets)})")
    try:
        return load_scenario(path)
    except InputError as exc:
        raise InputError(f"{where}: scenario {value!r}: {exc}") from None


def _scenario_identity(scenario: CaseScenario) -> dict[str, Any]:
    """What a base scenario sets, as JSON-able data (part of the spec's hash)."""
    fields = ("robot", "start", "task", "push", "gains", "run", "observer_gain", "plant", "controller", "limits")
    return json.loads(json.dumps({f: getattr(scenario, f) for f in fields}, sort_keys=True, default=list))


def load_spec(spec: str | Path | Mapping[str, Any] | SweepSpec) -> SweepSpec:
    """A sweep spec from a TOML file, a dict of the same shape, or an expanded spec (returned as is).

    Raises:
        InputError: the file cannot be read or is not TOML, or the spec is malformed
            (see :func:`parse_spec`).
    """
    if isinstance(spec, SweepSpec):
        return spec
    if isinstance(spec, Mapping):
        return parse_spec(spec)
    path = Path(spec)
    text = read_text(path, "sweep spec", InputError)
    return parse_spec(_toml_loads(text, str(path)), source=str(path), text=text)


def parse_spec(data: Mapping[str, Any], source: str = "<dict>", text: str = "") -> SweepSpec:
    """Check a spec (``description``, ``scenario``, ``base``, ``grid``, ``grids``, ``random``) and
    expand its cases.

    ``scenario`` is the base case: a scenario file (a path relative to the spec's folder), a
    preset's shipped scenario (``"tiago"``), or a table of the scenario schema
    (:mod:`mm_pin.scenario_file`); the parameters it sets (:data:`SCENARIO_KEYS`) are the
    defaults of every case. ``base`` holds fixed parameters. ``grid`` maps parameters to lists
    of values, and gives their cartesian product (the last parameter varies fastest);
    ``grids`` is a list of such tables, each expanded on its own with ``base``; a grid's
    optional ``name`` labels its cases. ``random`` holds ``n`` (cases), ``seed``, an optional
    ``name`` and, per parameter, ``[low, high]`` (uniform; integers for integer parameters),
    ``{low, high, log = true}`` (log-uniform) or ``{choices = [...]}``. Cases are numbered in
    the order grid, grids, random. The number of cases is counted before any is expanded
    (the product of a grid's list lengths, a random block's ``n``): more than
    :data:`MAX_CASES` is refused before anything is built.

    Args:
        data: The spec's tables.
        source: The file it came from (relative paths of ``scenario`` are read from its
            folder), or ``"<dict>"`` (from the current folder).
        text: The file's text, for the lines that errors in a ``[scenario]`` table name.

    Raises:
        InputError: an unknown key or parameter (the message lists the known ones), an empty
            grid or list of values, a value of the wrong type or out of range, a spec with no
            cases or too many; the message names the block and the parameter (and, in the
            scenario, the file, the line and the key).
    """
    if not isinstance(data, Mapping):
        raise InputError(f"sweep spec {source}: must be a table, got {type(data).__name__}")
    where = f"sweep spec {source}"
    unknown = [k for k in data if k not in _TOP_KEYS]
    if unknown:
        extra = [k for k in unknown if k in PARAMETERS]
        hint = f" (parameters go into [base] or a grid: {extra})" if extra else ""
        raise InputError(f"{where}: unknown section {unknown[0]!r}{hint}; a spec has {', '.join(_TOP_KEYS)}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise InputError(f"{where}: description must be text")
    scenario = _spec_scenario(data["scenario"], source, text) if "scenario" in data else None
    if scenario is not None and scenario.plant.get("kind", "ideal") != "ideal":
        raise scenario.error("plant.kind", f"{scenario.plant['kind']!r}: a sweep runs the ideal plant (the MuJoCo "
                             "plant runs with mm-pin simulate --scenario)")
    base_table = data.get("base", {})
    if not isinstance(base_table, Mapping):
        raise InputError(f"{where}: [base] must be a table of parameters")
    base: dict[str, Any] = {}
    for name, value in base_table.items():
        if name not in PARAMETERS:
            raise _unknown(name, f"{where}, [base]")
        try:
            base[name] = _check_value(PARAMETERS[name], value)
        except InputError as exc:
            raise InputError(f"{where}, [base]: {exc}") from None

    blocks: list[tuple[str, str, Mapping[str, Any]]] = []  # (kind, where, table)
    if "grid" in data:
        blocks.append(("grid", "[grid]", data["grid"]))
    if "grids" in data:
        grids = data["grids"]
        if not isinstance(grids, Sequence) or isinstance(grids, (str, bytes)) or not grids:
            raise InputError(f"{where}: [[grids]] must be a non-empty list of tables")
        blocks += [("grid", f"[[grids]] #{i + 1}", g) for i, g in enumerate(grids)]
    if "random" in data:
        blocks.append(("random", "[random]", data["random"]))
    if not blocks:
        raise InputError(f"{where}: no cases: give [grid], [[grids]] or [random] (with [base] for what is fixed)")

    labelled: list[tuple[str, str, str, Mapping[str, Any]]] = []  # (kind, where, label, table)
    total = 0
    for kind, block_where, table in blocks:
        if not isinstance(table, Mapping):
            hint = " (several grids are [[grids]] tables)" if block_where == "[grid]" else ""
            raise InputError(f"{where}, {block_where}: must be a table{hint}")
        label = table.get("name", "")
        if not isinstance(label, str):
            raise InputError(f"{where}, {block_where}: name must be text")
        bw = f"{where}, {block_where}" + (f" {label!r}" if label else "")
        label = label or (kind if block_where in ("[grid]", "[random]") else f"grids#{block_where.split('#')[1]}")
        total += _grid_size(table, bw) if kind == "grid" else _random_size(table, bw)
        if total > MAX_CASES:  # counted, not expanded: a 1000 x 1000 x 1000 grid is refused at once
            raise InputError(f"{where}: {block_where} brings the spec to {total:.3g} cases, more than MAX_CASES = "
                             f"{MAX_CASES}; split the sweep into several specs or use fewer values")
        labelled.append((kind, bw, label, table))
    cases: list[dict[str, Any]] = []
    for kind, bw, label, table in labelled:
        expanded = _expand_grid(table, bw) if kind == "grid" else _expand_random(table, bw)
        for values in expanded:
            merged = {**base, **values, "case": len(cases), "grid": label}
            try:
                cases.append(normalize_case(merged, scenario))
            except InputError as exc:
                shown = ", ".join(f"{k}={v!r}" for k, v in values.items())
                raise InputError(f"{bw}, case {shown}: {exc}") from None
    content: dict[str, Any] = {"version": JOURNAL_VERSION, "cases": cases}
    if scenario is not None:  # (a spec without one keeps the hash it always had)
        content["scenario"] = _scenario_identity(scenario)
    payload = json.dumps(content, sort_keys=True, allow_nan=True)
    digest = hashlib.sha256(payload.encode()).hexdigest()[:20]
    return SweepSpec(tuple(cases), digest, source, description, scenario)


def _grid_size(table: Mapping[str, Any], where: str) -> int:
    """The number of cases a grid gives: the product of its list lengths (nothing expanded)."""
    size = 1
    for name, values in table.items():
        if name != "name" and isinstance(values, Sequence) and not isinstance(values, (str, bytes)):
            size *= len(values)
    return size


def _random_size(table: Mapping[str, Any], where: str) -> int:
    """A random block's ``n``, checked (nothing drawn)."""
    n = table.get("n")
    if isinstance(n, float) and math.isfinite(n) and n.is_integer() and n > MAX_CASES:
        return int(n)  # n = 1e9 (a TOML float): refused by the case limit, not as a float
    if not (isinstance(n, int) and not isinstance(n, bool) and n >= 1):
        raise InputError(f"{where}: n (the number of cases) must be an integer >= 1, got {n!r}")
    return n


def _expand_grid(table: Mapping[str, Any], where: str) -> list[dict[str, Any]]:
    lists: dict[str, list[Any]] = {}
    for name, values in table.items():
        if name == "name":
            continue
        if name not in PARAMETERS:
            raise _unknown(name, where)
        p = PARAMETERS[name]
        if isinstance(values, (str, bytes, Mapping)) or not isinstance(values, Sequence):
            raise InputError(f"{where}: parameter {name!r} must be a list of values, got {values!r} "
                             "(a fixed value goes into [base])")
        if not values:
            raise InputError(f"{where}: parameter {name!r} has an empty list of values")
        checked = []
        for value in values:
            try:
                checked.append(_check_value(p, value))
            except InputError as exc:
                hint = " (in a grid, a list-valued parameter takes a list of lists)" if p.kind in (
                    "vector", "limit") and _is_number(value) else ""
                raise InputError(f"{where}: {exc}{hint}") from None
        lists[name] = checked
    if not lists:
        raise InputError(f"{where}: the grid is empty (give at least one parameter with a list of values)")
    names = list(lists)
    return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*(lists[n] for n in names))]


def _expand_random(table: Mapping[str, Any], where: str) -> list[dict[str, Any]]:
    import numpy as np

    n, seed = _random_size(table, where), table.get("seed", 0)
    if not (isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0):
        raise InputError(f"{where}: seed must be an integer >= 0, got {seed!r}")
    draws: dict[str, Callable[[np.random.Generator], Any]] = {}
    for name, spec in table.items():
        if name in ("n", "seed", "name"):
            continue
        if name not in PARAMETERS:
            raise _unknown(name, where)
        draws[name] = _sampler(PARAMETERS[name], spec, where)
    if not draws:
        raise InputError(f"{where}: no parameter to draw (give e.g. kp = [10, 50])")
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        case = {}
        for name in sorted(draws):
            value = draws[name](rng)
            try:
                case[name] = _check_value(PARAMETERS[name], value)
            except InputError as exc:
                raise InputError(f"{where}: {exc}") from None
        out.append(case)
    return out


def _sampler(p: Parameter, spec: Any, where: str) -> Callable[[Any], Any]:
    """A function ``rng -> value`` for a ``[random]`` entry."""
    form = "[low, high], {low = ..., high = ..., log = true} or {choices = [...]}"
    if isinstance(spec, Mapping) and "choices" in spec:
        if set(spec) != {"choices"}:
            raise InputError(f"{where}: parameter {p.name!r}: a choices table has only 'choices'")
        choices = spec["choices"]
        if isinstance(choices, (str, bytes)) or not isinstance(choices, Sequence) or not choices:
            raise InputError(f"{where}: parameter {p.name!r}: choices must be a non-empty list")
        for c in choices:
            try:
                _check_value(p, c)
            except InputError as exc:
                raise InputError(f"{where}: {exc}") from None
        values = list(choices)
        return lambda rng: values[int(rng.integers(len(values)))]
    log = False
    if isinstance(spec, Mapping):
        if not set(spec) <= {"low", "high", "log"} or not {"low", "high"} <= set(spec):
            raise InputError(f"{where}: parameter {p.name!r}: a range is {form}, got {spec!r}")
        low, high, log = spec["low"], spec["high"], spec.get("log", False)
        if not isinstance(log, bool):
            raise InputError(f"{where}: parameter {p.name!r}: log must be true or false")
    elif isinstance(spec, Sequence) and not isinstance(spec, (str, bytes)) and len(spec) == 2:
        low, high = spec
    else:
        raise InputError(f"{where}: parameter {p.name!r}: a range is {form}, got {spec!r}")
    if p.kind not in ("number", "integer", "limit"):
        raise InputError(f"{where}: parameter {p.name!r} is not a number: draw it from {{choices = [...]}}")
    for bound in (low, high):
        try:
            _check_value(p, bound)
        except InputError as exc:
            raise InputError(f"{where}: range bound: {exc}") from None
    lo, hi = float(low), float(high)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise InputError(f"{where}: parameter {p.name!r}: the range needs finite low <= high, got [{low}, {high}]")
    if log and lo <= 0:
        raise InputError(f"{where}: parameter {p.name!r}: a log range needs low > 0, got {low}")
    if p.kind == "integer":
        if log:
            raise InputError(f"{where}: parameter {p.name!r} is an integer: no log range")
        return lambda rng: int(rng.integers(int(lo), int(hi), endpoint=True))
    if log:
        return lambda rng: float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
    return lambda rng: float(rng.uniform(lo, hi))


# ---------------------------------------------------------------------------------------- one case
@functools.lru_cache(maxsize=8)
def _nominal_robot(name: str) -> MobileManipulator:
    """The nominal robot (built once per process and name; nothing in a run changes it)."""
    from .model import MobileManipulator

    return MobileManipulator.from_name(name)


#: Robots of base scenarios built in this process, by the hash of what the scenario sets.
_SCENARIO_ROBOTS: dict[str, MobileManipulator] = {}


def _scenario_robot(scenario: CaseScenario) -> MobileManipulator:
    """The robot of a base scenario, its home at the scenario's start (built once per process and scenario)."""
    key = hashlib.sha256(json.dumps(_scenario_identity(scenario), sort_keys=True).encode()).hexdigest()
    if key not in _SCENARIO_ROBOTS:
        if len(_SCENARIO_ROBOTS) >= 8:
            _SCENARIO_ROBOTS.pop(next(iter(_SCENARIO_ROBOTS)))
        _SCENARIO_ROBOTS[key] = scenario.build_robot()
    return _SCENARIO_ROBOTS[key]


def as_scenario(scenario: CaseScenario | str | Path | Mapping[str, Any] | None) -> CaseScenario | None:
    """A base scenario from a :class:`~mm_pin.scenario_file.CaseScenario`, a scenario file or preset
    name (:func:`~mm_pin.scenario_file.load_scenario`), or a dict of the scenario schema."""
    from .scenario_file import CaseScenario, load_scenario, parse_scenario

    if scenario is None or isinstance(scenario, CaseScenario):
        return scenario
    if isinstance(scenario, Mapping):
        return parse_scenario(scenario)
    if isinstance(scenario, (str, Path)):
        return load_scenario(scenario)
    raise InputError(f"scenario must be a scenario file, a preset's name or a scenario table, got {scenario!r}")


def _clean(value: Any) -> Any:
    """``value`` as plain JSON-able Python: numpy scalars and arrays converted, NaN as ``None``."""
    import numpy as np

    if isinstance(value, np.ndarray):
        return [_clean(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and math.isnan(value):
        return None
    return value


def _typed(column: str, value: Any) -> Any:
    """``value`` as its column's type (:data:`COLUMN_TYPES`); a value that is not of it becomes missing."""
    value = _clean(value)
    kind = COLUMN_TYPES[column]
    if kind == "str":
        return "" if value is None else value if isinstance(value, str) else repr(value)
    if kind == "json":
        ok = _is_number(value) or (isinstance(value, list) and all(_is_number(v) for v in value))
        return value if ok else None
    if not _is_number(value):
        return None
    if kind == "int":
        return int(value) if math.isfinite(value) and float(value).is_integer() else None
    return float(value)


def _typed_row(row: Mapping[str, Any]) -> dict[str, Any]:
    """The row's :data:`COLUMNS`, each of its type."""
    return {c: _typed(c, row.get(c)) for c in COLUMNS}


def _row_skeleton(params: Mapping[str, Any]) -> dict[str, Any]:
    """An ``error`` row with the case's parameters as given (for a case whose parameters are not valid)."""
    row: dict[str, Any] = dict.fromkeys(COLUMNS)
    row.update({k: v for k, v in params.items() if k in row})
    row.update(status="error", undisturbed_status="", message="")
    return row


def run_case(params: Mapping[str, Any], *, scenario: CaseScenario | str | Path | Mapping[str, Any] | None = None,
             write_results: bool = False, out_dir: str | Path = ".") -> dict[str, Any]:
    """Run one case: the disturbed run and the matching undisturbed one; return its table row.

    The nominal robot (``robot``) is the controller's model; the plant is the nominal robot
    carrying ``payload_mass`` and/or with its inertias scaled by ``inertia_scale``. The task
    line, initial state and push are the robot's Simulation-I-like scenario
    (:func:`mm_pin.scenario.scenario_for`), or the base ``scenario``'s robot, start, task and
    push, with ``force``/``force_scale``, ``window``, ``kp``, ``kv``, ``duration`` and ``dt``
    from the case. The law is eqs. (11) + (13) with the PD outer loop (or the limit-aware QP,
    ``controller = "qp"``); with ``observer_gain`` it uses a momentum observer's estimate
    instead of the measured force. Control rate, delay, measurement noise (the same seed in
    both runs) and torque limit go to :func:`mm_pin.simulate.simulate` (only when set, so
    that continuous cases need none of them). A case that raises becomes a row with status
    ``"error"`` and the message.

    Args:
        params: The case's parameters (:data:`PARAMETERS`; missing ones take their
            defaults, the scenario's with ``scenario``), and optionally ``case`` (id) and
            ``grid`` (label).
        scenario: The base case (:func:`as_scenario`): with no parameter changed, the case
            runs what ``mm-pin simulate --scenario`` runs as its disturbed and undisturbed
            cases. Which parameter replaces which key: :data:`SCENARIO_KEYS`.
        write_results: Also write both runs' result files, ``case_<id>_disturbed.csv`` and
            ``case_<id>_undisturbed.csv`` (each with its JSON metadata), into
            ``out_dir/cases``.
        out_dir: The sweep's output folder (on the machine that runs the case).

    Returns:
        The row: ``case``, ``grid``, every parameter, and :data:`RESULT_COLUMNS`.

    Raises:
        KeyboardInterrupt: the run was interrupted (the case has no row).
        InputError: ``scenario`` cannot be read (a bad case is an error row, a bad base is not).
    """
    start = time.perf_counter()
    base = as_scenario(scenario)
    row = _row_skeleton(params if isinstance(params, Mapping) else {})
    try:
        case = normalize_case(params, base)
        row.update(case)
        row.update(_simulate_case(case, Path(out_dir) / CASES_DIR if write_results else None, base))
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # a case that raises is a row, never a lost sweep
        row["status"] = "error"
        row["message"] = f"{type(exc).__name__}: {exc}".strip()
    row["wall_time"] = time.perf_counter() - start
    return _typed_row(row)


def _scenario_limits(robot: MobileManipulator, base: CaseScenario) -> Any:
    """The joint limits of a base scenario's ``[limits]`` (as ``mm-pin simulate --scenario`` reads them),
    before a case's ``torque_limit``."""
    from .limits import limits_of

    try:
        limits = limits_of(robot, base.limits.get("source", "urdf"))
    except InputError as exc:
        raise base.error("limits.source", str(exc)) from exc
    table = base.limits.get("torque_limit")
    if isinstance(table, Mapping):  # per-joint effort limits
        limits = limits.with_table({joint: {"effort": value} for joint, value in table.items()},
                                   source=f"{limits.source}+torque_limit")
    scale = base.limits.get("velocity_scale", 1.0)
    return limits.scaled(velocity=scale) if scale != 1.0 else limits


def _simulate_case(case: dict[str, Any], results_dir: Path | None, base: CaseScenario | None = None
                   ) -> dict[str, Any]:
    """Both runs of a checked case (on ``base``, the spec's scenario, when there is one) and the metrics of its row."""
    import numpy as np

    from .disturbance import Pulse
    from .imperfections import MeasurementNoise, plant_of
    from .observer import MomentumObserver
    from .qp import make_controller
    from .scenario import scenario_for
    from .simulate import simulate
    from .trajectory import Line

    run_options: dict[str, Any] = {}
    if base is None:
        nominal = _nominal_robot(case["robot"])
        scenario = scenario_for(nominal)
        task = Line(scenario.line_start, scenario.line_velocity)
    else:
        if base.plant.get("kind", "ideal") != "ideal":
            raise base.error("plant.kind", "a sweep runs the ideal plant")
        nominal = _scenario_robot(base)
        scenario = base.scenario(nominal)
        task = base.trajectory(nominal, scenario)
        run_options = {k: base.run[k] for k in ("method", "rtol", "atol") if k in base.run}
    plant = plant_of(nominal, payload_mass=case["payload_mass"], payload_offset=case["payload_offset"],
                     inertia_scale=case["inertia_scale"])
    force = np.asarray(case["force"] if case["force"] is not None else scenario.force, dtype=float)
    if force.shape != (nominal.n_disturbance,):
        raise InputError(f"parameter 'force' has {force.size} components; robot {case['robot']!r} has "
                         f"{nominal.n_disturbance} ({', '.join(nominal.names.disturbance)}) [N]")
    force = force * case["force_scale"]
    options: dict[str, Any] = {"initial_coordinates": scenario.initial_coordinates, "duration": case["duration"],
                               "dt": case["dt"], **run_options}
    if case["control_rate"] is not None:
        options["control_rate"] = case["control_rate"]
    if case["delay"]:
        options["delay"] = case["delay"]
    qp_options: dict[str, Any] | None = None
    singularity = base.controller.get("singularity", "stop") if base is not None else "stop"
    if case["controller"] == "qp":
        from .limits import GripBound, limits_of

        limits = limits_of(nominal) if base is None else _scenario_limits(nominal, base)
        if case["torque_limit"] is not None:
            limits = limits.with_effort(case["torque_limit"])
        qp_options = {"limits": limits, "grip": GripBound(case["grip"]) if case["grip"] is not None else None}
        if base is not None:
            qp_options["singularity"] = singularity
        if case["control_rate"] is not None:
            qp_options["period"] = 1.0 / case["control_rate"]
    elif case["grip"] is not None:
        raise InputError("parameter 'grip' is a bound of the limit-aware controller: set controller = 'qp'")
    elif singularity != "stop":
        raise InputError(f"the scenario's [controller] singularity = {singularity!r} is an option of the "
                         "limit-aware controller: set controller = 'qp'")
    elif case["torque_limit"] is not None:
        options["torque_limit"] = case["torque_limit"]
    noisy = bool(case["noise_q"] or case["noise_zeta"])

    def run(kind: str, disturbance: Pulse | None) -> SimulationResult:
        observer = MomentumObserver(nominal, case["observer_gain"]) if case["observer_gain"] is not None else None
        controller = make_controller(case["controller"], nominal, task, kp=case["kp"], kv=case["kv"],
                                     disturbance_estimate=observer, **(qp_options or {}))
        extra = dict(options)
        if noisy:  # a fresh generator from the same seed for each run: both runs see the same noise
            extra["noise"] = MeasurementNoise(case["noise_q"], case["noise_zeta"], case["noise_seed"])
        meta = {"case": kind, "sweep": dict(case)}
        return simulate(plant, controller, disturbance=disturbance, metadata=meta, **extra)

    disturbed = run("disturbed", Pulse(tuple(force.tolist()), *case["window"]))
    undisturbed = run("undisturbed", None)
    if "interrupted" in (disturbed.status, undisturbed.status):
        raise KeyboardInterrupt
    if results_dir is not None:
        stem = f"case_{case['case'] if case['case'] is not None else 'x'}"
        disturbed.save_csv(results_dir / f"{stem}_disturbed.csv")
        undisturbed.save_csv(results_dir / f"{stem}_undisturbed.csv")

    def finite_max(values: np.ndarray) -> float | None:
        finite = np.abs(values[np.isfinite(values)])
        return float(finite.max()) if finite.size else None

    e = disturbed.e[np.all(np.isfinite(disturbed.e), axis=1)] if disturbed.e.size else disturbed.e
    clipped = getattr(disturbed, "clipped_fraction", None)
    messages = [f"{kind}: {res.message}" for kind, res in (("disturbed", disturbed), ("undisturbed", undisturbed))
                if res.message]
    return {
        "applied_force": force.tolist(),
        "status": disturbed.status,
        "undisturbed_status": undisturbed.status,
        "stop_time": float(disturbed.stop_time),
        "decoupling_residual": disturbed.decoupling_residual(undisturbed),
        "rms_error": float(np.sqrt(np.mean(e**2))) if e.size else None,
        "peak_error": finite_max(disturbed.e),
        "late_error": finite_max(disturbed.e[disturbed.t >= 0.5 * case["duration"]]),
        "peak_tau": finite_max(disturbed.tau),
        "clipped_fraction": float(np.max(clipped)) if clipped is not None and np.size(clipped) else 0.0,
        "message": "; ".join(messages),
    }


# ---------------------------------------------------------------------------------------- table files
def _cell(column: str, value: Any) -> str:
    if value is None:
        return ""
    if COLUMN_TYPES[column] == "json":
        return json.dumps(value)
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _parse_cell(column: str, text: str | None) -> Any:
    kind = COLUMN_TYPES[column]
    if kind == "str":
        return text or ""
    if text is None or text == "":
        return None
    if kind == "int":
        return int(text)
    if kind == "float":
        return float(text)
    return json.loads(text)


def write_table(rows: Sequence[Mapping[str, Any]], out_dir: str | Path) -> list[Path]:
    """Write the rows to ``out_dir/sweep.csv`` and, when pyarrow is installed, ``sweep.parquet``
    (each atomically: written whole or not at all).

    The CSV has the header :data:`COLUMNS`; an empty cell is a missing value; list values
    (``force``, ``window``, ``payload_offset``, ``torque_limit``, ``applied_force``) are JSON
    text. The Parquet file holds the same columns, typed (int64, float64, string; list
    values as the same JSON text).

    Returns:
        The files written.
    """
    out = Path(out_dir)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(COLUMNS)
    for row in rows:
        writer.writerow([_cell(c, row.get(c)) for c in COLUMNS])
    text = buf.getvalue()
    written = [atomic_write(out / TABLE_NAME, lambda tmp: tmp.write_text(text, encoding="utf-8"))]
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return written
    types = {"int": pa.int64(), "float": pa.float64(), "str": pa.string(), "json": pa.string()}
    arrays = {}
    for c in COLUMNS:
        kind = COLUMN_TYPES[c]
        values = [row.get(c) for row in rows]
        if kind == "json":
            values = [None if v is None else json.dumps(v) for v in values]
        elif kind == "str":
            values = ["" if v is None else str(v) for v in values]
        elif kind == "float":
            values = [None if v is None else float(v) for v in values]
        arrays[c] = pa.array(values, type=types[kind])
    table = pa.table(arrays)
    written.append(atomic_write(out / PARQUET_NAME, lambda tmp: pq.write_table(table, str(tmp))))
    return written


def read_table(path: str | Path) -> list[dict[str, Any]]:
    """Read a sweep table written by :func:`write_table` (``.csv`` or ``.parquet``) into rows.

    Raises:
        ResultFileError: the file is missing or does not have the columns :data:`COLUMNS`.
        MissingDependency: a Parquet file without pyarrow.
    """
    path = Path(path)
    if path.suffix.lower() == ".parquet":
        try:
            import pyarrow.parquet as pq
        except ImportError as exc:
            raise MissingDependency("reading a Parquet table needs pyarrow: pip install pyarrow") from exc
        try:
            table = pq.read_table(str(path))
        except (OSError, ValueError) as exc:
            raise ResultFileError(f"cannot read sweep table {path}: {exc}") from exc
        if tuple(table.column_names) != COLUMNS:
            raise ResultFileError(f"{path}: columns {table.column_names} are not the sweep table's {list(COLUMNS)}")
        rows = table.to_pylist()
        out = []
        for row in rows:
            item = {}
            for c in COLUMNS:
                kind, value = COLUMN_TYPES[c], row[c]
                item[c] = (json.loads(value) if value is not None else None) if kind == "json" else (
                    value or "" if kind == "str" else value)
            out.append(item)
        return out
    text = read_text(path, "sweep table", ResultFileError)
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if header is None or tuple(header) != COLUMNS:
        raise ResultFileError(f"{path}: the header is not the sweep table's columns {list(COLUMNS)}")
    result = []
    for i, cells in enumerate(reader):
        if len(cells) != len(COLUMNS):
            raise ResultFileError(f"{path}: row {i + 2} has {len(cells)} values, the header {len(COLUMNS)}")
        try:
            result.append({c: _parse_cell(c, v) for c, v in zip(COLUMNS, cells, strict=True)})
        except ValueError as exc:
            raise ResultFileError(f"{path}: row {i + 2}: {exc}") from exc
    return result


# ---------------------------------------------------------------------------------------- journal
class _Journal:
    """The append-only record of finished rows: a header line with the spec's hash, then one JSON row per line."""

    def __init__(self, path: Path, spec: SweepSpec) -> None:
        self.path = path
        self.rows: dict[int, dict[str, Any]] = {}
        self.note = ""  # said when resuming a journal that another mm_pin version began
        self.ignored: list[str] = []  # one warning per journal line that is not a valid row of this spec
        fresh = not path.exists()
        if not fresh:
            raw = path.read_bytes()
            complete = raw[: raw.rfind(b"\n") + 1]  # a line cut short by an interruption is dropped
            lines = complete.decode("utf-8", errors="replace").splitlines()
            header = _json_object(lines[0]) if lines else None
            if header is None or "spec_hash" not in header:
                raise InputError(f"{path} is not a sweep journal; use another output folder or delete it")
            rows = [r for r in map(_json_object, lines[1:]) if r is not None]
            if header["spec_hash"] != spec.digest:
                if rows:
                    raise InputError(
                        f"the output folder {path.parent} holds a sweep of a different spec (journal spec hash "
                        f"{header['spec_hash']}, this spec {spec.digest}, from {spec.source}); use another output "
                        f"folder, or delete {path.name} there to start over"
                    )
                fresh = True  # a journal without rows holds nothing to keep
            elif rows and header.get("mm_pin_version") != _version():
                self.note = (f"sweep: the journal's rows were computed by mm_pin {header.get('mm_pin_version')}, "
                             f"this is {_version()}")
            cases = {c["case"]: json.loads(json.dumps(c)) for c in spec.cases}
            signed = bool(header.get("checksums"))  # journals begun before rows carried checksums: none to check
            for number, line in enumerate(lines[1:], start=2):
                row = _json_object(line)
                signature = row.pop(CHECKSUM, None) if row is not None else None
                problem = ("not a JSON object" if line.strip() else None) if row is None else _row_problem(row, cases)
                if problem is None and row is not None and (signed or signature is not None):
                    problem = _checksum_problem(row, signature, spec.digest)
                if problem is None and row is not None:
                    self.rows[int(row["case"])] = _typed_row(row)
                elif problem is not None:  # a hand-edited or foreign line is never taken as a result
                    self.ignored.append(f"sweep: ignored line {number} of {path}: {problem}; it is not taken as a "
                                        "result (its case runs again unless another line holds it)")
            if len(complete) != len(raw) and not fresh:
                with open(path, "r+b") as fh:
                    fh.truncate(len(complete))
        if fresh:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(self._header(spec)) + "\n", encoding="utf-8")
        self.digest = spec.digest
        self._fh = open(path, "a", encoding="utf-8")  # closed by close()

    @staticmethod
    def _header(spec: SweepSpec) -> dict[str, Any]:
        return {"kind": "mm_pin sweep journal", "version": JOURNAL_VERSION, "spec_hash": spec.digest,
                "cases": len(spec.cases), "source": spec.source, "description": spec.description,
                "mm_pin_version": _version(), "checksums": True}

    def append(self, row: Mapping[str, Any]) -> None:
        """Record one finished row, with its checksum (flushed at once)."""
        self._fh.write(json.dumps({**row, CHECKSUM: _row_checksum(row, self.digest)}) + "\n")
        self._fh.flush()
        self.rows[int(row["case"])] = dict(row)

    def close(self) -> None:
        """Close the file."""
        self._fh.close()


#: How a run ends (``status`` of a row): what a journal row may hold.
ROW_STATUSES = ("completed", "singular", "solver_failed", "error")


def _of_column_type(column: str, value: Any) -> bool:
    """Whether ``value`` is of the column's type as a row holds it (``None``: a missing metric, an unset option)."""
    kind = COLUMN_TYPES[column]
    if kind == "str":
        return isinstance(value, str)
    if kind == "int":
        return isinstance(value, int) and not isinstance(value, bool)
    if value is None:
        return True
    if kind == "float":
        return _is_number(value)
    return _is_number(value) or (isinstance(value, list) and all(_is_number(v) for v in value))


#: The journal row's field that holds :func:`_row_checksum` (not a column of the table).
CHECKSUM = "checksum"


def _row_checksum(row: Mapping[str, Any], digest: str) -> str:
    """SHA-256 (16 hex digits) of a row's values (without its checksum) and the spec's hash: an edited value,
    or a row copied from another spec's journal, no longer matches it."""
    return hashlib.sha256((digest + json.dumps(row, sort_keys=True)).encode()).hexdigest()[:16]


def _checksum_problem(row: Mapping[str, Any], signature: object, digest: str) -> str | None:
    """Why a row (its checksum taken out as ``signature``) of a journal whose rows carry checksums does not hold
    the values that were written, or ``None``."""
    if signature is None:
        return "it has no checksum (this journal's rows carry one)"
    if signature != _row_checksum(row, digest):
        return "its checksum does not match its values (a value was edited after the run wrote it)"
    return None


def _row_problem(row: Mapping[str, Any], cases: Mapping[int, Mapping[str, Any]]) -> str | None:
    """Why a journal row is not a result of the spec whose cases are ``cases`` (by id), or ``None``: a
    column missing or extra, a value not of its column's type, a case the spec does not have, a
    parameter other than the spec's case's, a status no run ends with."""
    missing = [c for c in COLUMNS if c not in row]
    if missing:
        more = f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""
        return f"it lacks the column {missing[0]!r}{more}"
    extra = [k for k in row if k not in COLUMNS]
    if extra:
        return f"it has a column {extra[0]!r} the table does not have"
    for column in COLUMNS:
        value = row[column]
        if not _of_column_type(column, value):
            return f"column {column!r} holds {value!r}, not a value of type {COLUMN_TYPES[column]}"
    case = cases.get(row["case"])
    if case is None:
        return f"case {row['case']} is not a case of this spec"
    for name in ("grid", *PARAMETERS):
        if row[name] != case[name]:
            return f"column {name!r} is {row[name]!r}, the spec's case {row['case']} has {case[name]!r}"
    if row["status"] not in ROW_STATUSES:
        return f"status {row['status']!r} is not one a run ends with ({', '.join(ROW_STATUSES)})"
    return None


def _version() -> str:
    from . import __version__

    return __version__


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" + ("" if n == 1 else "s")


def _json_object(line: str) -> dict[str, Any] | None:
    try:
        value = json.loads(line)
    except json.JSONDecodeError:
        return None
    return value if isinstance(value, dict) else None


# ---------------------------------------------------------------------------------------- progress
class _Progress:
    """A tqdm bar on a terminal (when tqdm is installed), else a line at each quarter of the cases."""

    def __init__(self, total: int, done: int, enabled: bool) -> None:
        self.total, self.done, self.enabled = total, done, enabled
        self.errors = 0
        self.start = time.perf_counter()
        self.bar: Any = None
        self.next_mark = 0
        if enabled and sys.stderr.isatty():
            try:
                from tqdm import tqdm

                self.bar = tqdm(total=total, initial=done, unit="case", desc="sweep", file=sys.stderr,
                                dynamic_ncols=True)
            except ImportError:
                pass
        self._advance_mark()

    def _advance_mark(self) -> None:
        while self.next_mark < 4 and self.done >= math.ceil(self.total * (self.next_mark + 1) / 4):
            self.next_mark += 1

    def say(self, text: str) -> None:
        """Print a line on stderr (through the bar, when there is one)."""
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.write(text, file=sys.stderr)
        else:
            print(text, file=sys.stderr, flush=True)

    def update(self, row: Mapping[str, Any]) -> None:
        """One more case finished."""
        self.done += 1
        self.errors += row.get("status") == "error"
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.update(1)
            if self.errors:
                self.bar.set_postfix(errors=self.errors)
            return
        if self.next_mark < 4 and self.done >= math.ceil(self.total * (self.next_mark + 1) / 4):
            self._advance_mark()
            elapsed = time.perf_counter() - self.start
            errors = f", {_count(self.errors, 'error')}" if self.errors else ""
            print(f"sweep: {self.done}/{self.total} cases ({100 * self.done // max(self.total, 1)}%){errors}, "
                  f"{elapsed:.1f} s", file=sys.stderr, flush=True)

    def close(self) -> None:
        """Close the bar."""
        if self.bar is not None:
            self.bar.close()


# ---------------------------------------------------------------------------------------- executors
class SweepInterrupted(KeyboardInterrupt):
    """A sweep stopped by Ctrl-C; its finished rows are in the journal, and running it again resumes.

    Attributes:
        done: Cases finished (in the journal).
        total: Cases of the spec.
        journal: The journal file.
    """

    def __init__(self, done: int, total: int, journal: Path, signum: int | None = None) -> None:
        import signal

        self.done, self.total, self.journal = done, total, journal
        #: The signal that stopped the sweep (SIGINT for Ctrl-C, SIGTERM), or None.
        self.signum = signum
        how = "terminated (SIGTERM)" if signum == signal.SIGTERM else "interrupted"
        super().__init__(f"sweep {how} after {done} of {total} cases; the finished rows are kept in {journal}; "
                         "run the same spec with the same output folder to resume")

    @property
    def exit_code(self) -> int:
        """The command line's exit code: 128 + the signal's number (130 for Ctrl-C, 143 for SIGTERM)."""
        import signal

        return 128 + int(self.signum if self.signum is not None else signal.SIGINT)


class SchedulerError(MmPinError):
    """The Dask scheduler cannot be reached (or its address is not one)."""


class ExecutorError(MmPinError):
    """The local process pool broke (a worker died); the journal keeps the finished rows."""


_ADDRESS = re.compile(r"^(?:[a-z][a-z0-9+.-]*://)?(?:\[[0-9a-f:]+\]|[^\s/:\[\]]+):\d{1,5}/?$", re.IGNORECASE)

RowSink = Callable[[dict[str, Any], bool], None]  # (row, journal it)


def _lost_row(params: Mapping[str, Any], exc: BaseException) -> dict[str, Any]:
    """The row of a case whose executor failed (not journaled: a new run retries it)."""
    row = _row_skeleton(params)
    row["message"] = f"executor failed: {type(exc).__name__}: {exc}"
    return _typed_row(row)


def _run_serial(todo: Sequence[dict[str, Any]], sink: RowSink, case_kwargs: dict[str, Any]) -> None:
    for params in todo:
        sink(run_case(params, **case_kwargs), True)


def _ignore_sigint() -> None:
    """Ctrl-C is the parent's to handle (it stops the workers)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


#: How often [s] a pool worker checks that the sweeping process is alive where the system cannot tell it.
PARENT_POLL_SECONDS = 1.0


#: How long [s] an interrupted pool sweep waits for each terminated worker to end before it kills it.
PROCESS_STOP_SECONDS = 5.0


def _worker_start(parent: int) -> None:
    """Pool worker initializer: ignore Ctrl-C (:func:`_ignore_sigint`), and end when the sweeping process
    ``parent`` ends. The sweep stops its workers itself when it is interrupted or terminated in the main
    thread; a process whose sweep runs in another thread cannot handle SIGTERM there (Python runs signal
    handlers in the main thread only), and SIGKILL is never handled: without this its workers, the
    forkserver and the resource tracker would stay behind, the workers asleep for good."""
    import threading

    _ignore_sigint()
    threading.Thread(target=_exit_with, args=(parent,), name="mm_pin sweep: parent watch", daemon=True).start()


def _exit_with(parent: int) -> None:
    """Wait for process ``parent`` to end (a pidfd where Linux has one, else a check every
    :data:`PARENT_POLL_SECONDS`), then end this process at once (its case's row is lost with the parent)."""
    import select
    import signal

    fd = None
    with contextlib.suppress(AttributeError, OSError):
        fd = os.pidfd_open(parent)
    if fd is not None:
        select.select([fd], [], [])  # readable once the process has ended
    else:
        while True:
            time.sleep(PARENT_POLL_SECONDS)
            try:
                os.kill(parent, 0)
            except ProcessLookupError:
                break
            except PermissionError:  # alive, another user's (a reused number is not ours to wait on)
                continue
    os._exit(128 + signal.SIGTERM)


def _mp_context() -> Any:
    import multiprocessing as mp

    if "forkserver" in mp.get_all_start_methods():
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(["mm_pin.sweep", "mm_pin.simulate"])
        return ctx
    return mp.get_context("spawn")


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Hold Ctrl-C and SIGTERM back while the block runs (in the main thread; elsewhere nothing changes),
    then deliver the first that came to the handler that was in place.

    A pool starts its workers inside ``submit``: a process forked there but not yet recorded in the
    pool cannot be stopped by the sweep, and once the sweep has exited it fails to open the pool's
    semaphores and prints a traceback. Held back, the signal arrives after the pool knows every worker.
    """
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held: list[int] = []

    def hold(signum: int, frame: Any) -> None:
        held.append(signum)

    previous = {signum: signal.signal(signum, hold) for signum in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        if held:
            signal.raise_signal(held[0])


def _refill(pending: dict[Any, dict[str, Any]], queue: Iterator[dict[str, Any]], window: int,
            submit: Callable[[dict[str, Any]], Any]) -> None:
    """Submit cases from ``queue`` until ``window`` futures are pending (or the queue is empty)."""
    while len(pending) < window:
        params = next(queue, None)
        if params is None:
            return
        pending[submit(params)] = params


def _run_pool(todo: Sequence[dict[str, Any]], sink: RowSink, case_kwargs: dict[str, Any], workers: int) -> None:
    from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    fn = functools.partial(run_case, **case_kwargs)
    queue: Iterator[dict[str, Any]] = iter(todo)
    window = 2 * workers
    pending: dict[Future[dict[str, Any]], dict[str, Any]] = {}
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=_mp_context(), initializer=_worker_start,
                               initargs=(os.getpid(),))

    def broken(exc: BaseException) -> ExecutorError:
        text = " ".join(str(exc).split())
        text = text if len(text) <= 160 else text[:157] + "..."
        return ExecutorError(
            f"the local process pool broke ({type(exc).__name__}: {text}): a worker process died, or could not "
            "start (a script that runs a sweep on a pool must call it under if __name__ == '__main__':)"
        )

    try:
        while True:
            try:
                with _signals_held():  # every worker the pool starts is in pool._processes when a signal stops it
                    _refill(pending, queue, window, lambda params: pool.submit(fn, params))
            except (BrokenProcessPool, RuntimeError) as exc:
                raise broken(exc) from exc
            if not pending:
                break
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            failure: BaseException | None = None
            for fut in finished:
                params = pending.pop(fut)
                try:
                    row = fut.result()
                except KeyboardInterrupt:
                    raise
                except BrokenProcessPool as exc:
                    failure = exc
                except BaseException as exc:  # the case could not be sent to a worker or its row returned
                    sink(_lost_row(params, exc), False)
                else:
                    sink(row, True)
            if failure is not None:
                raise broken(failure) from failure
    except BaseException:
        # The pool's own thread cancels the cases not started (a future cancelled here, while that thread
        # still holds it, makes it fail with InvalidStateError once the workers are stopped: Python < 3.12).
        processes = list((getattr(pool, "_processes", None) or {}).values())  # shutdown() forgets them
        pool.shutdown(wait=False, cancel_futures=True)
        # Stop the cases that are running: their rows are not journaled, a new run computes them.
        for process in processes:
            process.terminate()
        for process in processes:  # gone before this process exits and the pool's semaphores with it
            process.join(PROCESS_STOP_SECONDS)
            if process.exitcode is None:
                process.kill()
        raise
    pool.shutdown(wait=True)


def _connect(scheduler: str, timeout: float) -> Any:
    """A ``dask.distributed.Client`` of the scheduler at ``scheduler``."""
    try:
        from dask.distributed import Client
    except ImportError as exc:
        raise MissingDependency(f"running a sweep on a Dask scheduler needs dask.distributed: "
                                f"{_INSTALL_DISTRIBUTED}") from exc
    _probe_scheduler(scheduler, timeout)
    try:
        return Client(scheduler, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise SchedulerError(f"cannot reach the Dask scheduler at {scheduler} within {timeout:g} s: {exc}") from exc
    except ValueError as exc:
        raise SchedulerError(f"{scheduler!r} is not a Dask scheduler address ({exc})") from exc


def _probe_scheduler(scheduler: str, timeout: float) -> None:
    """Ask the server at ``scheduler`` who it is, within ``timeout`` seconds: a Dask ``Client`` waits
    forever for the handshake of a server that accepts the connection but is not a Dask scheduler (an
    HTTP server, a database), whatever its own timeout. The question runs in a thread with its own
    event loop (so that a caller's running loop is not disturbed) and is bounded by ``asyncio.wait_for``."""
    import asyncio
    import threading

    from distributed.comm import connect

    scheme = scheduler.split("://")[0].lower() if "://" in scheduler else "tcp"
    if scheme != "tcp":  # tls://, ucx://...: their security settings are the Client's
        return
    outcome: dict[str, Any] = {}

    async def ask() -> Any:
        comm = await connect(scheduler, timeout=timeout)
        outcome["connected"] = True
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    def run() -> None:
        try:
            outcome["reply"] = asyncio.run(asyncio.wait_for(ask(), timeout))
        except BaseException as exc:  # reported below, in the caller's thread
            outcome["error"] = exc

    thread = threading.Thread(target=run, name="mm_pin-scheduler-probe", daemon=True)
    thread.start()
    thread.join(timeout + 5.0)  # wait_for ends the question at timeout; the margin is the loop's own teardown
    reply, error = outcome.get("reply"), outcome.get("error")
    if isinstance(reply, Mapping) and reply.get("type") == "Scheduler":
        return
    if reply is not None:
        what = f"a Dask {reply.get('type')}" if isinstance(reply, Mapping) else \
            f"something that answers Dask's identity question with a {type(reply).__name__}"
        raise SchedulerError(f"{scheduler} is {what}, not a scheduler: give the scheduler's address")
    if outcome.get("connected") or _accepts_tcp(scheduler, min(timeout, 2.0)):
        detail = f" ({type(error).__name__}: {error})" if error is not None and str(error) else ""
        raise SchedulerError(f"something at {scheduler} accepts connections but does not answer as a Dask scheduler "
                             f"within {timeout:g} s{detail}; is it another service's port?")
    detail = f": {error}" if error is not None and str(error) else ""
    raise SchedulerError(f"cannot reach the Dask scheduler at {scheduler} within {timeout:g} s{detail}")


def _accepts_tcp(address: str, timeout: float) -> bool:
    """Whether a TCP connection to ``[tcp://]HOST:PORT`` opens within ``timeout`` seconds."""
    import socket

    scheme, _, rest = address.rpartition("://")
    if scheme not in ("", "tcp"):
        return False
    host, _, port = rest.rstrip("/").rpartition(":")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout):
            return True
    except (OSError, ValueError):
        return False


def _run_dask(todo: Sequence[dict[str, Any]], sink: RowSink, case_kwargs: dict[str, Any], client: Any,
              say: Callable[[str], None]) -> None:
    workers = client.scheduler_info().get("workers", {})
    threads = sum(int(w.get("nthreads", 1)) for w in workers.values())
    if not workers:
        say("sweep: the scheduler has no workers yet; the cases wait for them")
    window = max(8, 2 * threads)
    queue: Iterator[dict[str, Any]] = iter(todo)
    pending: dict[Any, dict[str, Any]] = {}
    token = uuid.uuid4().hex[:8]
    def submit(params: dict[str, Any]) -> Any:
        return client.submit(run_case, params, pure=False, key=f"mm_pin-case-{params['case']}-{token}", **case_kwargs)

    try:
        while True:
            _refill(pending, queue, window, submit)
            if not pending:
                break
            # Poll the futures' local state: Ctrl-C then lands in the sleep, never inside the client's machinery.
            finished = [fut for fut in pending if fut.done()]
            if not finished:
                time.sleep(0.02)
                continue
            for fut in finished:
                params = pending.pop(fut)
                if fut.status == "finished":
                    sink(fut.result(), True)
                    continue
                try:
                    exc: BaseException = fut.exception()
                except BaseException as error:  # cancelled
                    exc = error
                sink(_lost_row(params, exc), False)
    except BaseException:
        try:
            client.cancel(list(pending))
        except Exception:  # the cluster is gone: there is nothing left to cancel
            pass
        raise


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Ctrl-C's KeyboardInterrupt would be, so that the sweep stops the same way."""


def _stop_on_sigterm(received: dict[str, int]) -> Callable[[], None]:
    """Handle SIGTERM as Ctrl-C while a sweep runs (in the main thread; elsewhere nothing changes): the
    executors then stop their workers, and the journal is kept; ``received["signum"]`` records it (a
    simulation that catches the interrupt re-raises a plain KeyboardInterrupt). Returns what restores the
    old handler."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return lambda: None

    def terminate(signum: int, frame: Any) -> None:
        received["signum"] = signum
        raise _Terminated

    previous = signal.signal(signal.SIGTERM, terminate)

    def restore() -> None:
        signal.signal(signal.SIGTERM, previous)

    return restore


def run_sweep(
    spec: str | Path | Mapping[str, Any] | SweepSpec,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    write_results: bool = False,
    connect_timeout: float = DEFAULT_CONNECT_TIMEOUT,
) -> list[dict[str, Any]]:
    """Run every case of a spec not yet in ``out_dir``'s journal; write and return the table.

    Executors: ``workers=1`` runs the cases one after another in this process; more workers
    (default ``os.cpu_count()``) use a local process pool; ``scheduler`` (an address such as
    ``tcp://HOST:PORT``) sends them to a Dask cluster, whose workers need mm_pin installed (and
    a folder they can write for ``write_results``). All run :func:`run_case`.

    Each finished row is appended to ``out_dir/journal.jsonl`` at once; a second run with the
    same spec and ``out_dir`` computes only the cases the journal lacks. A case whose executor
    failed (a worker died) is an ``error`` row of this run's table but is not journaled, so the
    next run retries it.

    Args:
        spec: A TOML file, a dict or a :class:`SweepSpec`.
        out_dir: Output folder: journal, ``sweep.csv``, ``sweep.parquet`` (with pyarrow), and
            ``cases/`` with ``write_results``.
        workers: Local processes (``1``: serial, in this process); not with ``scheduler``.
        scheduler: Address of a Dask scheduler.
        progress: Report progress on stderr (a tqdm bar on a terminal, else a few lines).
        write_results: Also write each case's two result CSVs into ``out_dir/cases``.
        connect_timeout: Seconds to wait for the Dask scheduler.

    Returns:
        The rows, sorted by case id (columns :data:`COLUMNS`).

    Raises:
        InputError: a bad spec, bad options, or ``out_dir`` holding a different spec's journal.
        SchedulerError: the scheduler cannot be reached within ``connect_timeout``.
        MissingDependency: ``scheduler`` without dask.distributed installed.
        SweepInterrupted: Ctrl-C, or SIGTERM (handled as Ctrl-C while the sweep runs in the main
            thread: the pool's workers are stopped); the journal keeps the finished rows.
    """
    sweep = load_spec(spec)
    if workers is not None and scheduler is not None:
        raise InputError("give either workers (a local pool) or scheduler (a Dask cluster), not both")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise InputError(f"workers must be an integer >= 1, got {workers!r}")
    if scheduler is not None:
        if not isinstance(scheduler, str) or not _ADDRESS.match(scheduler.strip()):
            raise InputError(f"scheduler must be an address like tcp://HOST:PORT, got {scheduler!r}")
        if not (_is_number(connect_timeout) and math.isfinite(connect_timeout) and connect_timeout > 0):
            raise InputError(f"connect_timeout must be a finite number > 0 [s], got {connect_timeout!r}")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"the sweep's output folder {out} is a file, not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise cannot_write("the sweep", out / JOURNAL_NAME, exc) from exc
    for name in (JOURNAL_NAME, TABLE_NAME):
        if (out / name).is_dir():
            raise InputError(f"{out / name} is a folder; the sweep writes a file of that name there")
    journal = _Journal(out / JOURNAL_NAME, sweep)
    rows: dict[int, dict[str, Any]] = dict(journal.rows)
    todo = [c for c in sweep.cases if c["case"] not in rows]
    report = _Progress(len(sweep), len(rows), progress)
    case_kwargs: dict[str, Any] = {"write_results": write_results, "out_dir": str(out.resolve())}
    if sweep.scenario is not None:
        case_kwargs["scenario"] = sweep.scenario

    def sink(row: dict[str, Any], keep: bool) -> None:
        row = json.loads(json.dumps(row))  # the same values whether computed now or read from the journal
        if keep:
            journal.append(row)
        rows[int(row["case"])] = row
        report.update(row)

    client = None
    received: dict[str, int] = {}
    restore = _stop_on_sigterm(received)
    try:
        n_workers = 0
        if scheduler is not None and todo:
            client = _connect(scheduler.strip(), connect_timeout)
            where = f"on the Dask scheduler at {scheduler}"
        else:
            n_workers = min(workers or os.cpu_count() or 1, max(len(todo), 1))
            where = "in this process" if n_workers == 1 else f"on {n_workers} local processes"
        resumed = f" ({len(sweep) - len(todo)} already in {journal.path})" if len(todo) < len(sweep) else ""
        report.say(f"sweep: {len(sweep)} cases{resumed}; {len(todo)} to run {where}")
        if journal.note:
            report.say(journal.note)
        for warning in journal.ignored:
            _log.warning(warning)
        if client is not None:
            _run_dask(todo, sink, case_kwargs, client, report.say)
        elif n_workers == 1:
            _run_serial(todo, sink, case_kwargs)
        elif todo:
            _run_pool(todo, sink, case_kwargs, n_workers)
    except KeyboardInterrupt:
        report.close()
        import signal

        raise SweepInterrupted(len(journal.rows), len(sweep), journal.path,
                               received.get("signum", signal.SIGINT)) from None
    except ExecutorError as exc:
        report.close()
        raise ExecutorError(f"{exc}; {len(journal.rows)} of {len(sweep)} cases are finished and kept in "
                            f"{journal.path}: run again to resume") from exc.__cause__
    finally:
        restore()
        journal.close()
        if client is not None:
            client.close()
    report.close()
    table = [rows[c["case"]] for c in sweep.cases]
    written = write_table(table, out)
    errors = sum(r["status"] == "error" for r in table)
    report.say(f"sweep: {len(table)} cases" + (f", {_count(errors, 'error')}" if errors else "")
               + f"; wrote {', '.join(str(p) for p in written)}")
    return table


# ---------------------------------------------------------------------------------------- command line
def _cmd_sweep(args: argparse.Namespace) -> int:
    out = Path(args.out) if args.out else Path("results") / Path(args.spec).stem
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be >= 1, got {args.workers}")
    from .options import backend_choice

    try:
        with backend_choice(args.backend):
            rows = run_sweep(args.spec, out, workers=args.workers, scheduler=args.scheduler, progress=not args.quiet,
                             write_results=args.write_results, connect_timeout=args.connect_timeout)
    except SweepInterrupted as exc:
        print(f"mm-pin: {exc}", file=sys.stderr)
        return exc.exit_code
    counts: dict[str, int] = {}
    for row in rows:
        counts[row["status"]] = counts.get(row["status"], 0) + 1
    print(f"{len(rows)} cases: " + ", ".join(f"{n} {s}" for s, n in sorted(counts.items())))
    print(f"table: {out / TABLE_NAME}")
    errors = [r for r in rows if r["status"] == "error"]
    for row in errors[:5]:
        print(f"mm-pin: case {row['case']} ({row['grid']}) raised: {row['message']}", file=sys.stderr)
    return 1 if errors else 0


def add_cli(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``mm-pin sweep SPEC.toml [--workers N | --scheduler tcp://HOST:PORT] [--out DIR]
    [--write-results] [--quiet]``.

    The handler (in ``func``) returns 0 when every case has a row without error, 1 when a
    case raised, 130 when interrupted (143 for SIGTERM); a bad spec raises :class:`~mm_pin.errors.MmPinError`
    (exit code 2 from ``mm-pin``).

    Args:
        subparsers: The object returned by ``ArgumentParser.add_subparsers()``.

    Returns:
        The ``sweep`` sub-parser.
    """
    p = subparsers.add_parser(
        "sweep",
        help="run a parameter sweep of Simulation I (robustness to imperfections) from a TOML spec",
        description="Run every case of a sweep spec (TOML: [base], [grid] / [[grids]] / [random]) on a local "
        "process pool or a Dask cluster; write the table sweep.csv (and sweep.parquet with pyarrow). Finished "
        "cases are journaled: running the same spec into the same folder again resumes.",
    )
    p.add_argument("spec", help="the sweep spec (.toml)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, metavar="N",
                       help="local worker processes (default: one per CPU; 1 runs in this process)")
    where.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                       help="run the cases on this Dask scheduler (pip install mm_pin[distributed])")
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default results/<spec name>)")
    p.add_argument("--write-results", action="store_true", help="also write each case's result CSVs into DIR/cases")
    p.add_argument("--connect-timeout", type=float, default=DEFAULT_CONNECT_TIMEOUT, metavar="S",
                   help=f"seconds to wait for the scheduler (default {DEFAULT_CONNECT_TIMEOUT:g})")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    from .options import add_backend_option

    add_backend_option(p, "each case's closed loop (local workers only)")
    p.set_defaults(func=_cmd_sweep)
    return p
