"""The ``mm-pin`` command line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from .errors import MissingDependency, MmPinError
from .options import add_backend_option, backend_choice, xacro_args

__all__ = ["main", "build_parser"]


def _params(pairs: Sequence[str]):
    """``PaperParams`` from ``NAME=VALUE`` strings (Table I for the rest)."""
    import dataclasses

    from .params import PaperParams

    names = [f.name for f in dataclasses.fields(PaperParams)]
    changes = {}
    for pair in pairs:
        name, sep, value = pair.partition("=")
        if not sep or name not in names:
            raise MmPinError(f"--param expects NAME=VALUE with NAME one of {names}, got {pair!r}")
        try:
            changes[name] = float(value)
        except ValueError as exc:
            raise MmPinError(f"--param {name}: {value!r} is not a number") from exc
    return PaperParams(**changes)


def _robot(args: argparse.Namespace):
    from .model import MobileManipulator
    robot_name = getattr(args, "robot", None)
    if getattr(args, "urdf", None):
        if robot_name is not None:
            raise MmPinError("give either --robot or --urdf, not both")
        if args.param:
            raise MmPinError("--param changes the paper's generated robot; it cannot change a --urdf file")
        return MobileManipulator.from_urdf(
            args.urdf, wheel_joints=args.wheel_joints, arm_joints=args.arm_joints, end_frame=args.end_frame,
            locked=_locked(args.lock), reference_point=args.reference_point, orientation=args.orientation,
            xacro_args=xacro_args(args.xacro_arg) or None, package_dirs=args.package_dir or None,
            wheel_radius=args.wheel_radius, **({"wheel_axis_tolerance": args.wheel_axis_tolerance}
                                                if args.wheel_axis_tolerance is not None else {}),
        )
    from .urdf import FRAME_NAMES, JOINT_NAMES

    given = [flag for flag, value, default in (
        ("--wheel-joints", args.wheel_joints, list(JOINT_NAMES[:2])), ("--arm-joints", args.arm_joints,
                                                                       list(JOINT_NAMES[2:])),
        ("--end-frame", args.end_frame, FRAME_NAMES[2]), ("--lock", args.lock, []),
        ("--reference-point", args.reference_point, None), ("--xacro-arg", args.xacro_arg, []),
        ("--package-dir", args.package_dir, []), ("--wheel-radius", args.wheel_radius, None),
        ("--wheel-axis-tolerance", args.wheel_axis_tolerance, None)) if value != default]
    if given:
        raise MmPinError(f"{', '.join(given)} describe{'s' if len(given) == 1 else ''} a --urdf file's robot; "
                         "give --urdf too (a preset's joints and frames are fixed)")
    name = robot_name or "paper"
    if args.param and name not in ("paper",) and not name.endswith("-on-platform"):
        raise MmPinError(f"--param changes the paper's platform; robot {name!r} does not have it")
    return MobileManipulator.from_name(name, _params(args.param) if args.param else None,
                                       orientation=args.orientation)


def _locked(pairs: Sequence[str]) -> dict[str, float]:
    """``{joint: value}`` from ``NAME=VALUE`` strings."""
    out = {}
    for pair in pairs or ():
        name, sep, value = pair.partition("=")
        if not sep or not name:
            raise MmPinError(f"--lock expects JOINT=VALUE, got {pair!r}")
        try:
            out[name] = float(value)
        except ValueError as exc:
            raise MmPinError(f"--lock {name}: {value!r} is not a number") from exc
    return out


#: The files ``mm-pin simulate`` writes (and removes, from an earlier run, before it writes).
OUTPUT_PATTERNS = ("simulation1_*.csv", "simulation1_*.json", "simulation1_*.npz", "fig*_*.png", "summary.json",
                   "replay.html", "manifest.json", "mujoco_model.xml", "scenario.toml")

#: ``mm-pin simulate`` flags whose values a scenario file sets: refused beside ``--scenario``.
SCENARIO_FLAGS = ("robot", "urdf", "wheel_joints", "arm_joints", "end_frame", "lock", "reference_point", "xacro_arg",
                  "package_dir", "wheel_radius", "wheel_axis_tolerance", "orientation", "param", "duration", "kp",
                  "kv", "force", "window", "dt", "method", "rtol", "atol", "observer_gain", "plant", "friction",
                  "timestep", "control_rate", "payload_mass", "inertia_scale", "controller", "singularity", "limits",
                  "velocity_limit", "grip", "torque_limit")
#: Flags the scenario schema has no key for yet: refused beside ``--scenario`` (the stored scenario
#: would not reproduce the run).
NOT_IN_SCENARIO = ("delay", "noise_q", "noise_zeta", "noise_seed", "paper_D")


def _clear_previous_run(out: Any) -> None:
    """Remove what an earlier ``mm-pin simulate`` wrote into ``out`` (only its own file names)."""
    for pattern in OUTPUT_PATTERNS:
        for path in out.glob(pattern):
            if path.is_file():
                path.unlink()


def _write_manifest(out: Any, written: Sequence[Any], results: dict, complete: bool) -> Any:
    """``manifest.json``: every file this run wrote (with its JSON sidecar), its size and SHA-256,
    and how the run ended; written last, so a folder without one holds an unfinished run."""
    import datetime
    import hashlib

    from . import __version__
    from .io import atomic_write_text, json_text
    from .results import metadata_path

    files = []
    for path in written:
        for item in (path, metadata_path(path)) if path.suffix == ".csv" else (path,):
            if item.is_file():
                digest = hashlib.sha256(item.read_bytes()).hexdigest()
                files.append({"name": item.name, "bytes": item.stat().st_size, "sha256": digest})
    manifest = {
        "written": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "mm_pin": __version__,
        "complete": bool(complete),
        "cases": {name: res.status for name, res in results.items()},
        "files": files,
    }
    return atomic_write_text(out / "manifest.json", json_text(manifest, indent=1))


def _writable_folder(out: Any) -> Any:
    """``out`` as a folder that exists and can be written to, checked before anything runs."""
    import tempfile

    if out.exists() and not out.is_dir():
        raise MmPinError(f"--out {out} is a file, not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as exc:
        raise MmPinError(f"cannot write to the output folder {out}: {exc.strerror}") from exc
    return out


def _check_observer_sampling(args: argparse.Namespace, gain: float) -> None:
    """The estimated case's observer runs at the control rate (1 kHz on the MuJoCo plant by default):
    its bound ``K_O / rate < 1`` is checked before the first case, in the flags' words."""
    from .observer import SUGGESTED_GAIN_PER_RATE

    rate = args.control_rate if args.control_rate is not None else (1000.0 if args.plant == "mujoco" else None)
    if rate is not None and rate > 0 and gain / rate >= 1.0:
        flag = f"--control-rate {rate:g}" if args.control_rate is not None else f"the MuJoCo plant's {rate:g} samples/s"
        raise MmPinError(f"{flag} is too slow for the estimated case's observer gain {gain:g} 1/s (K_O / rate "
                         f"must be < 1, it is {gain / rate:.3g}): --observer-gain {SUGGESTED_GAIN_PER_RATE * rate:g} "
                         f"works (K_O / rate = {SUGGESTED_GAIN_PER_RATE:g}, the default's ratio at 1 kHz)")


def _output_names(args: argparse.Namespace) -> list[str]:
    """The files ``mm-pin simulate`` writes into its folder (figures and replay included, when asked)."""
    from .scenario import CASES

    names = [f"simulation1_{case}.csv" for case in CASES] + [f"simulation1_{case}.json" for case in CASES]
    if args.npz:
        names += [f"simulation1_{case}.npz" for case in CASES]
    if args.plant == "mujoco":
        names += [f"simulation1_{case}_ideal.{ext}" for case in CASES for ext in ("csv", "json")]
        names.append("mujoco_model.xml")
    names += ["scenario.toml", "summary.json", "manifest.json"]
    if not args.no_figures:
        names += [f"fig{k}_{name}.png" for k, name in enumerate(
            ("motion", "joint_angles", "joint_rates", "wheel_angles", "wheel_rates", "tracking_errors",
             "platform_torques", "arm_torques", "decoupling", "observer", "slip", "limits"), start=2)]
    if not args.no_replay:
        names.append("replay.html")
    return names


def _check_output_names(out: Any, args: argparse.Namespace) -> None:
    """Refuse, before anything runs, a folder where the run will write one of its files."""
    taken = [name for name in _output_names(args) if (out / name).is_dir()]
    if taken:
        raise MmPinError(f"{out} holds folders where the run writes its files: {', '.join(taken)}; move them or "
                         "give another --out")


def _limits(args: argparse.Namespace, robot: Any) -> Any:
    """The joint limits of ``--limits``, ``--velocity-limit`` and (with the QP) ``--torque-limit``."""
    from .limits import limits_of

    limits = limits_of(robot, args.limits)
    table = getattr(args, "effort_table", None)
    if table:  # a scenario's per-joint torque limits
        limits = limits.with_table({joint: {"effort": value} for joint, value in table.items()},
                                   source=f"{limits.source}+torque_limit")
    if args.velocity_limit != 1.0:
        limits = limits.scaled(velocity=args.velocity_limit)
    if args.controller == "qp" and args.torque_limit is not None:
        limits = limits.with_effort(args.torque_limit)
    return limits


def _controller(args: argparse.Namespace, robot: Any) -> tuple[dict[str, Any], Any]:
    """``simulation_one``'s controller options from the flags, and the limits the run reports against."""
    limits = _limits(args, robot)
    if args.controller == "closed-form":
        if args.grip is not None or args.singularity != "stop":
            raise MmPinError("--grip and --singularity are options of the limit-aware controller: "
                             "add --controller qp")
        return {}, limits
    from .limits import GripBound

    options: dict[str, Any] = {"limits": limits, "singularity": args.singularity}
    if args.grip is not None:
        options["grip"] = GripBound(args.grip)
    if args.control_rate is not None:
        options["period"] = 1.0 / args.control_rate
    return {"controller": "qp", "controller_options": options}, limits


def _limit_report(results: dict, limits: Any, summary: dict, qp: bool) -> None:
    """Add each case's limit usage to ``summary`` (``"limits"``) and, for the closed-form law, one
    warning for the limits the disturbed case broke."""
    import numpy as np

    from .limits import limit_usage

    report = {}
    for case, res in results.items():
        entry = limit_usage(limits, res.coords, res.zeta, res.tau).describe()
        if res.bounds is not None and len(res.t):
            entry["qp_active"] = {"torque": float(np.mean(res.bounds["tau_active"].any(axis=1))),
                                  "acceleration": float(np.mean(res.bounds["acc_active"].any(axis=1))),
                                  "damping": float(np.mean(res.bounds["damping"][:, 0] > 0))}
        report[case] = entry
    summary["limits"] = {"source": limits.source, "controller": "qp" if qp else "closed-form", "cases": report}
    broken = report.get("disturbed", {}).get("violations", [])
    if broken and not qp:
        summary["warnings"].append(f"the closed-form law broke the {limits.source} limits (--controller qp keeps "
                                   f"them): {'; '.join(broken)}")


def _imperfections(args: argparse.Namespace, robot: Any) -> dict[str, Any]:
    """``simulation_one`` options from the imperfection flags of ``mm-pin simulate``."""
    from .imperfections import MeasurementNoise, plant_of

    out: dict[str, Any] = {}
    if args.control_rate is not None:
        out["control_rate"] = args.control_rate
    if args.delay:
        out["delay"] = args.delay
    if args.noise_q or args.noise_zeta:
        out["noise"] = MeasurementNoise(q_std=args.noise_q, zeta_std=args.noise_zeta, seed=args.noise_seed)
        out["noise"].start(robot.n_coordinates, robot.nzeta)  # its checks now; each case restarts it from its seed
    if args.torque_limit is not None and args.controller != "qp":
        out["torque_limit"] = args.torque_limit
    plant = plant_of(robot, payload_mass=args.payload_mass, inertia_scale=args.inertia_scale)
    if plant is not robot:
        out["plant"] = plant
    return out


def _cmd_robots(args: argparse.Namespace) -> int:
    from .robots import ARMS, PRESETS

    print("paper                the seed paper's robot (Table I): planar 2R arm on a differential-drive platform")
    for name, p in PRESETS.items():
        print(f"{name:<20} {p.description}")
    for name, a in ARMS.items():
        print(f"{name + '-on-platform':<20} {a.description}, on the paper's platform")
    return 0


def _cmd_model(args: argparse.Namespace) -> int:
    print(_robot(args).summary())
    return 0


def _cmd_urdf(args: argparse.Namespace) -> int:
    from .urdf import write_urdf

    path = write_urdf(args.out, _params(args.param))
    print(f"wrote {path}")
    return 0


def _cmd_init(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .detect import detect, scenario_document
    from .errors import cannot_write
    from .io import atomic_write_text
    from .scenario_file import to_toml

    out = Path(args.out)
    if out.exists() and not args.force:
        raise MmPinError(f"--out {out} exists; give --force to replace it")
    given = xacro_args(args.xacro_arg)
    found = detect(args.urdf, xacro_args=given or None, package_dirs=args.package_dir or None)
    doc, comments, header = scenario_document(found, out, given or None, args.package_dir or None)
    try:
        atomic_write_text(out, to_toml(doc, header=header, comments=comments))
    except OSError as exc:
        raise cannot_write("the scenario", out, exc) from exc
    print(f"wheels (right, left): {', '.join(found.wheel_joints)}")
    print(f"arm joints: {', '.join(found.arm_joints)}; end frame: {found.end_frame}")
    print(f"locked: {', '.join(f'{k} = {v:g}' for k, v in found.locked.items()) or 'none'}")
    print(f"start: {', '.join(f'{k} = {v:g}' for k, v in found.start.items())}; cond(Phi) = {found.cond_phi:.3g}")
    for choice in found.choices:
        print(f"mm-pin: note: took the first of the {choice}", file=sys.stderr)
    print(f"wrote {out}; edit it, then: mm-pin simulate --scenario {out} --out results/")
    return 0


class _Progress:
    """A progress line on stderr: a bar on a terminal, a few milestones otherwise."""

    def __init__(self, label: str, enabled: bool = True) -> None:
        self.label = label
        self.enabled = enabled
        self.tty = sys.stderr.isatty()
        self.last = -1

    def __call__(self, t: float, total: float) -> None:
        if not self.enabled:
            return
        pct = int(100 * t / total) if total > 0 else 100
        if self.tty:
            if pct != self.last:
                bar = "#" * (pct // 4)
                print(f"\r  {self.label:<14} [{bar:<25}] {pct:3d}%  t={t:5.2f} s", end="", file=sys.stderr)
                if pct >= 100:
                    print(file=sys.stderr)
        elif pct // 25 != self.last // 25:
            print(f"  {self.label}: t={t:.2f} s of {total:g} s", file=sys.stderr)
        self.last = pct


def _cmd_simulate(args: argparse.Namespace) -> int:
    with backend_choice(args.backend):
        return _simulate(args)


def _simulate(args: argparse.Namespace) -> int:
    import dataclasses
    import math
    from pathlib import Path

    from .io import atomic_write_text, json_text
    from .scenario import CASES, scenario_for, simulation_one, summarize

    if not (math.isfinite(args.observer_gain) and args.observer_gain > 0):
        raise MmPinError(f"--observer-gain must be a finite number > 0 [1/s], got {args.observer_gain}")
    spec = None
    task = None
    if args.scenario is not None:
        spec, robot, scenario, task = _from_scenario_file(args)
    else:
        robot = _robot(args)
        base = scenario_for(robot)
        k = robot.n_disturbance
        if args.force is None:
            force = list(base.force)
        elif len(args.force) in (1, k):
            force = args.force if len(args.force) == k else args.force * k
        else:
            raise MmPinError(f"--force takes one number (all {k} components) or {k} numbers "
                             f"({', '.join(robot.names.disturbance)})")
        scenario = dataclasses.replace(
            base, duration=args.duration, kp=args.kp, kv=args.kv, force=tuple(force), window=tuple(args.window),
            observer_gain=args.observer_gain,
        )
    out = _writable_folder(Path(args.out))
    _check_output_names(out, args)
    if not args.quiet:
        label = "Simulation I" if robot.preset is None else f"Simulation I-like scenario of {robot.preset}"
        print(f"{label}: {scenario.duration:g} s, Kp={scenario.kp:g}, Kv={scenario.kv:g}, "
              f"w={list(scenario.force)} N for {scenario.window[0]:g} < t < {scenario.window[1]:g} s", file=sys.stderr)
    ideal: dict = {}
    if args.plant == "mujoco":
        if task is not None:
            raise MmPinError(f"{args.scenario}: a {spec.task['kind'] if spec else ''} task cannot run on the MuJoCo "
                             "plant yet (a line can)")
        _check_observer_sampling(args, scenario.observer_gain)
        results, ideal, plant_xml = _run_mujoco(args, robot, scenario)
    else:
        if args.friction is not None or args.timestep is not None:
            raise MmPinError("--friction and --timestep set the MuJoCo plant: add --plant mujoco")
        imperfect = _imperfections(args, robot)
        control, limits = _controller(args, robot)
        _check_observer_sampling(args, scenario.observer_gain)  # before the first case, not the last
        results = simulation_one(
            robot,
            scenario=scenario,
            cases=CASES,
            progress_factory=lambda case: _Progress(case, enabled=not args.quiet),
            dt=args.dt,
            method=args.method,
            rtol=args.rtol,
            atol=args.atol,
            paper_D=args.paper_D,
            task=task,
            **imperfect,
            **control,
        )
    written: list = []
    try:
        _clear_previous_run(out)  # so that the folder never mixes this run's files with an earlier one's
        for case, res in results.items():
            written.append(res.save_csv(out / f"simulation1_{case}.csv"))
            if args.npz:
                written.append(res.save_npz(out / f"simulation1_{case}.npz"))
        for case, res in ideal.items():
            written.append(res.save_csv(out / f"simulation1_{case}_ideal.csv"))
        scenario_path, document = _write_scenario(out, args, spec, robot, scenario)
        written.append(scenario_path)
        if args.plant == "mujoco":
            from .mujoco_plant import summarize_mujoco

            written.append(atomic_write_text(out / "mujoco_model.xml", plant_xml))
            summary = summarize_mujoco(results, ideal, scenario)
            limits = _limits(args, robot)
            _limit_report(results, limits, summary, args.controller == "qp")
        else:
            summary = summarize(results, scenario)
            _limit_report(results, limits, summary, args.controller == "qp")
        summary["scenario_document"] = document  # the complete case, as in scenario.toml
        summary["robot_notes"] = list(robot.notes)  # what loading the description assumed (radius, dropped inertias)
        written.append(atomic_write_text(out / "summary.json", json_text(summary, indent=2)))
        complete = all(c in results for c in CASES)
        failure = summary.get("failure", "")
        if not complete:
            print("mm-pin: interrupted; writing what was computed", file=sys.stderr)
        if not args.no_figures and complete and not failure:  # no figures of a run that measured nothing
            from .plots import paper_figures, save_figure

            for name, fig in paper_figures(results, scenario.window).items():
                written.append(save_figure(fig, out / name))
            if args.plant == "mujoco":
                from .plots import slip_figure

                written.append(save_figure(slip_figure(results, scenario.window), out / "fig12_slip.png"))
            from .plots import limits_figure

            written.append(save_figure(limits_figure(results["disturbed"], limits, scenario.window),
                                       out / "fig13_limits.png"))
        print(_summary_table(summary))
        for warning in summary["warnings"]:
            print(f"mm-pin: warning: {warning}", file=sys.stderr)
        replay_failed = False
        if not args.no_replay and "disturbed" in results and not failure:
            from .replay import write_replay_html

            try:
                written.append(write_replay_html(robot, results["disturbed"].table(), out / "replay.html"))
            except MissingDependency as exc:  # the data and figures are written; say why there is no replay
                print(f"mm-pin: replay skipped: {exc}", file=sys.stderr)
            except MmPinError as exc:  # data, figures and summary are written and printed already
                print(f"mm-pin: error: the replay failed (data, figures and summary.json are written): {exc}",
                      file=sys.stderr)
                replay_failed = True
        manifest = _write_manifest(out, written, results, complete)
        print(f"\nwrote {len(written)} files to {out}/ (listed in {manifest.name})")
    except OSError as exc:  # a full disk, a folder gone: the run is computed, the folder is left unfinished
        names = ", ".join(p.name for p in written) or "none"
        print(f"mm-pin: error: writing the results to {out} failed ({exc.strerror or exc}); the folder has no "
              f"manifest.json, which marks it unfinished. Complete files: {names}", file=sys.stderr)
        return 1
    if not complete or any(r.status == "interrupted" for r in results.values()):
        return 130
    if failure:  # the last line says why the run measured nothing
        print(f"mm-pin: error: {failure}", file=sys.stderr)
        return 1
    ok = all(results[c].completed for c in ("disturbed", "undisturbed"))
    if not ok:
        print("mm-pin: error: a decoupled case did not complete; see summary.json", file=sys.stderr)
    return 0 if ok and not replay_failed else 1


def _from_scenario_file(args: argparse.Namespace) -> tuple[Any, Any, Any, Any]:
    """``(spec, robot, scenario, task)`` of ``--scenario FILE``; the run options of ``args`` are set
    from the file (``dt``, ``method``, ``rtol``, ``atol``, the plant's). ``task`` is ``None`` for a line."""
    from .scenario_file import load_scenario

    defaults = build_parser().parse_args(["simulate"])
    given = [f"--{name.replace('_', '-')}" for name in (*SCENARIO_FLAGS, *NOT_IN_SCENARIO)
             if getattr(args, name) != getattr(defaults, name)]
    if given:
        them = "it" if len(given) == 1 else "them"
        raise MmPinError(f"{', '.join(given)} cannot be combined with --scenario: set {them} in the scenario file"
                         " (see docs/robots.md; noise, delay, --torque-limit and --paper-D have "
                         "no scenario key yet)")
    spec = load_scenario(args.scenario)  # a TOML nested too deeply is its ScenarioError
    for key in ("dt", "method", "rtol", "atol"):
        if key in spec.run:
            setattr(args, key, spec.run[key])
    args.plant = spec.plant.get("kind", "ideal")
    for key in ("friction", "timestep", "control_rate"):
        setattr(args, key, spec.plant.get(key))
    args.payload_mass = spec.plant.get("payload_mass", 0.0)
    args.inertia_scale = spec.plant.get("inertia_scale", 1.0)
    args.controller = spec.controller.get("kind", "closed-form")
    args.singularity = spec.controller.get("singularity", "stop")
    args.limits = spec.limits.get("source", "urdf")
    torque = spec.limits.get("torque_limit")
    args.torque_limit, args.effort_table = (None, torque) if isinstance(torque, dict) else (torque, None)
    args.velocity_limit = spec.limits.get("velocity_scale", 1.0)
    args.grip = spec.limits.get("friction")
    robot = spec.build_robot()
    scenario = spec.scenario(robot)
    task = spec.trajectory(robot, scenario) if spec.task.get("kind", "line") != "line" else None
    return spec, robot, scenario, task


def _write_scenario(out: Any, args: argparse.Namespace, spec: Any, robot: Any, scenario: Any) -> tuple[Any, dict]:
    """``scenario.toml``: the complete case of this run (rerun it with ``--scenario``), paths relative to
    ``out``; returns its path and the document."""
    from .io import atomic_write_text
    from .scenario_file import relative_path, scenario_from_run, to_toml

    run = {"dt": args.dt, "method": args.method, "rtol": args.rtol, "atol": args.atol}
    plant = {"kind": args.plant, "friction": args.friction, "timestep": args.timestep,
             "control_rate": args.control_rate, "payload_mass": args.payload_mass or None,
             "inertia_scale": args.inertia_scale if args.inertia_scale != 1.0 else None}
    doc = (spec.complete(robot, scenario, run=run, plant=plant, relative_to=out) if spec is not None else
           scenario_from_run(robot, scenario, run=run, plant=plant, relative_to=out))
    doc["controller"] = {"kind": args.controller, "singularity": args.singularity}
    limits = doc.get("limits", {}) if spec is not None else {}
    if spec is None and args.limits not in ("urdf", "none"):
        limits["source"] = relative_path(args.limits, out)
    elif spec is None:
        limits["source"] = args.limits
    if spec is None:
        for key, value in (("torque_limit", args.torque_limit), ("friction", args.grip),
                           ("velocity_scale", args.velocity_limit if args.velocity_limit != 1.0 else None)):
            if value is not None:
                limits[key] = value
    doc["limits"] = limits
    header = ["The complete case of this run. Rerun it with: mm-pin simulate --scenario scenario.toml --out FOLDER",
              "Relative paths are resolved from this file's folder."]
    extra = [f"--{name.replace('_', '-')}" for name in NOT_IN_SCENARIO
             if getattr(args, name) not in (None, 0, 0.0, False)]
    if extra:
        header.append(f"This run also used {', '.join(extra)}, which this schema does not hold yet.")
    return atomic_write_text(out / "scenario.toml", to_toml(doc, header="\n".join(header))), doc


def _run_mujoco(args: argparse.Namespace, robot: Any, scenario: Any) -> tuple[dict, dict, str]:
    """Simulation I on the MuJoCo plant and on the ideal model sampled alike."""
    from .mujoco_plant import ContactSettings, build_mujoco, simulation_one_mujoco

    others = [flag for flag, value in (("--delay", args.delay), ("--noise-q", args.noise_q),
                                       ("--noise-zeta", args.noise_zeta), ("--paper-D", args.paper_D)) if value]
    if others:
        raise MmPinError(f"{', '.join(others)} cannot be combined with --plant mujoco yet")
    changes = {k: v for k, v in (("friction", args.friction), ("timestep", args.timestep)) if v is not None}
    settings = ContactSettings(**changes)
    rate = 1000.0 if args.control_rate is None else args.control_rate
    mismatch = _imperfections(args, robot)  # the plant robot (payload, inertia scale) and the torque limit
    plant = mismatch.get("plant")
    xml = build_mujoco(plant if plant is not None else robot, settings).xml
    control, _ = _controller(args, robot)
    if control:
        control["controller_options"]["period"] = 1.0 / rate
    results, ideal = simulation_one_mujoco(
        robot, scenario, settings=settings, control_rate=rate, dt=args.dt, method=args.method, rtol=args.rtol,
        atol=args.atol, progress_factory=lambda label: _Progress(label, enabled=not args.quiet), plant=plant,
        torque_limit=mismatch.get("torque_limit"), **control,
    )
    return results, ideal, xml


def _summary_table(summary: dict) -> str:
    rows = [f"{'case':<14} {'status':<10} {'stop [s]':>8} {'max|e| t>=3s [m]':>17} {'final |e| [m]':>14}"]
    for name, c in summary["cases"].items():
        late = c["max_abs_error_after_3s"]
        final = max(abs(x) for x in c["final_errors"])
        late_text = f"{late:17.3e}" if late is not None else f"{'(stopped)':>17}"
        rows.append(f"{name:<14} {c['status']:<10} {c['stop_time']:8.3f} {late_text} {final:14.3e}")
    if summary.get("failure"):  # no comparison of runs that did not reach the push: zeros and NaN would mislead
        rows.append("decoupling residual: not measured (a decoupled case stopped before the push; see the last line)")
        return "\n".join(rows)
    if "max_decoupling_residual_m" in summary:
        residual = summary["max_decoupling_residual_m"]
        rows.append(f"decoupling residual max|y_disturbed - y_undisturbed| = {residual:.3e} m")
    if "uncompensated_max_deviation_m" in summary:
        rows.append(f"uncompensated deviation max|y_uncompensated - y_undisturbed| = "
                    f"{summary['uncompensated_max_deviation_m']:.3e} m")
    if "estimated_max_deviation_m" in summary:
        gain = summary["scenario"]["observer_gain"]
        rows.append(f"estimated (observer K_O = {gain:g} 1/s, no force measured): max|y_estimated - y_undisturbed| "
                    f"= {summary['estimated_max_deviation_m']:.3e} m")
    if "ideal_max_decoupling_residual_m" in summary:
        ideal = summary["ideal_max_decoupling_residual_m"]
        rows.append(f"ideal model sampled alike: decoupling residual = {ideal:.3e} m")
    for name, c in summary["cases"].items():
        if "max_output_difference_from_ideal_m" in c:
            grip = c["contact"]
            until = c["compared_until_s"]
            span = "" if c["status"] == "completed" else f" (until t={until:.3g} s, where the run stopped)"
            rows.append(f"{name:<14} MuJoCo vs ideal max|dy| = {c['max_output_difference_from_ideal_m']:.3e} m{span}, "
                        f"peak slip {max(grip['peak_slip_m_s']):.3g} m/s, peak friction use "
                        f"{max(grip['peak_friction_use']):.3g}" + (", SLIPPED" if grip["slipped"] else ""))
    if "peak_torque_change_Nm" in summary:
        change = ", ".join(f"{k}={v:.2f}" for k, v in summary["peak_torque_change_Nm"].items())
        rows.append(f"peak torque change caused by the disturbance [N m]: {change}")
    rows.extend(_limits_table(summary))
    return "\n".join(rows)


def _limits_table(summary: dict) -> list[str]:
    """The disturbed case's use of each limit: peak fractions, the least position margin, time at a bound."""
    limits = summary.get("limits")
    case = limits.get("cases", {}).get("disturbed") if limits else None
    if not limits or not case:
        return []

    def frac(v: float | None) -> str:
        return f"{v:8.3f}" if v is not None else f"{'-':>8}"

    rows = [f"limits ({limits['source']}, {limits['controller']}), disturbed case: peak |tau|/effort, peak "
            "|zeta|/velocity, least position margin, share of samples at a bound (torque / velocity / position)",
            f"  {'joint':<22} {'effort':>8} {'velocity':>8} {'margin':>9}  at bound"]
    for joint, u in case["joints"].items():
        margin = f"{u['position_margin']:9.3g}" if u["position_margin"] is not None else f"{'-':>9}"
        rows.append(f"  {joint:<22} {frac(u['effort'])} {frac(u['velocity'])} {margin}  "
                    f"{u['effort_active']:.2f} / {u['velocity_active']:.2f} / {u['position_active']:.2f}")
    if "qp_active" in case:
        a = case["qp_active"]
        rows.append(f"  the QP had a torque bound active at {a['torque']:.1%} of the samples, an acceleration bound "
                    f"(velocity or position limit) at {a['acceleration']:.1%}, damping at {a['damping']:.1%}")
    return rows


def _add_urdf_options(p: argparse.ArgumentParser, what: str) -> None:
    from .robots import preset_names
    from .urdf import FRAME_NAMES, JOINT_NAMES

    p.add_argument("--robot", choices=preset_names(), metavar="NAME",
                   help=f"{what} a preset robot: {', '.join(preset_names())} (default paper; see mm-pin robots)")
    p.add_argument("--urdf", help=f"{what} your own robot's URDF (or .xacro) instead of a preset")
    p.add_argument("--wheel-joints", nargs=2, default=list(JOINT_NAMES[:2]), metavar=("RIGHT", "LEFT"),
                   help="with --urdf: the wheel joints (default %(default)s)")
    p.add_argument("--arm-joints", nargs="+", default=list(JOINT_NAMES[2:]), metavar="JOINT",
                   help="with --urdf: the arm joints, base first, two or more (default %(default)s)")
    p.add_argument("--end-frame", default=FRAME_NAMES[2], help="with --urdf: the arm's end point (default %(default)s)")
    p.add_argument("--lock", action="append", default=[], metavar="JOINT=VALUE",
                   help="with --urdf: lock a joint at a value (repeatable); other joints lock at neutral")
    p.add_argument("--reference-point", type=float, nargs=2, default=None, metavar=("LX", "LY"),
                   help="with --urdf: P_r in the platform frame [m]")
    p.add_argument("--xacro-arg", action="append", default=[], metavar="NAME:=VALUE",
                   help="with a .xacro --urdf: a xacro argument (repeatable)")
    p.add_argument("--package-dir", action="append", default=[], metavar="DIR",
                   help="with --urdf: a folder searched recursively for ROS packages (package.xml), for $(find pkg) "
                   "and package://pkg/... (repeatable; then ROS_PACKAGE_PATH and AMENT_PREFIX_PATH)")
    p.add_argument("--wheel-radius", type=float, default=None, metavar="R",
                   help="with --urdf: the wheel radius for both wheels [m] (default: read from the wheels' geometry)")
    p.add_argument("--wheel-axis-tolerance", type=float, default=None, metavar="RAD",
                   help="with --urdf: the largest angle accepted between the wheel axes and the axle [rad] "
                   "(default 1e-4)")
    p.add_argument("--orientation", action="store_true",
                   help="also control the end frame's orientation relative to the platform (spatial arms of 6+ "
                   "joints; the target is the initial orientation)")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``mm-pin``."""
    parser = argparse.ArgumentParser(
        prog="mm-pin",
        description="Disturbance decoupling for a nonholonomic mobile manipulator (Pinocchio).",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("robots", help="list the preset robots")
    p.set_defaults(func=_cmd_robots)

    p = sub.add_parser("model", help="print a summary of the robot model")
    _add_urdf_options(p, "describe")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="change a Table I parameter (repeatable), e.g. --param mc=120")
    p.set_defaults(func=_cmd_model)

    p = sub.add_parser("init", help="write a commented scenario file for a robot description: wheels, arm, end "
                       "frame, locks, start posture, task and push detected")
    p.add_argument("--urdf", required=True, help="the robot's URDF or .xacro file")
    p.add_argument("--xacro-arg", action="append", default=[], metavar="NAME:=VALUE",
                   help="a xacro argument (repeatable)")
    p.add_argument("--package-dir", action="append", default=[], metavar="DIR",
                   help="a folder searched recursively for ROS packages (repeatable)")
    p.add_argument("--out", required=True, metavar="FILE.toml", help="the scenario file to write")
    p.add_argument("--force", action="store_true", help="replace --out if it exists")
    p.set_defaults(func=_cmd_init)

    p = sub.add_parser("urdf", help="write the robot description for (changed) Table I parameters")
    p.add_argument("--out", default="mobile_manipulator.urdf", help="output file")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="change a Table I parameter (repeatable), e.g. --param d=0.05")
    p.set_defaults(func=_cmd_urdf)

    p = sub.add_parser("simulate", help="run Simulation I (three cases) on a robot: data, figures, replay")
    p.add_argument("--out", default="results", help="output folder (default: results/)")
    p.add_argument("--scenario", default=None, metavar="FILE.toml",
                   help="the whole case from a scenario file (robot, start, task, push, gains, run, plant; see "
                   "docs/robots.md), or the name of a shipped one (paper, tiago, panda-on-platform, ...); every run "
                   "writes its complete scenario to OUT/scenario.toml")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="change a Table I parameter (repeatable), e.g. --param mc=120")
    _add_urdf_options(p, "simulate")
    p.add_argument("--duration", type=float, default=6.0, help="final time [s] (default 6)")
    p.add_argument("--kp", type=float, default=25.0, help="proportional gain [1/s^2] (default 25)")
    p.add_argument("--kv", type=float, default=10.0, help="derivative gain [1/s] (default 10)")
    p.add_argument("--force", type=float, nargs="+", default=None,
                   help="disturbance [N]: one value for all of Fv_x Fv_y Fr_x Fr_y (Fr_z for a spatial arm), or "
                   "one per component (default: the scenario's, 100 N each for the paper's robot)")
    p.add_argument("--window", type=float, nargs=2, default=[1.0, 2.0], metavar=("T1", "T2"),
                   help="the disturbance acts for T1 < t < T2 [s] (default 1 2)")
    p.add_argument("--dt", type=float, default=0.01, help="sampling interval [s] (default 0.01)")
    p.add_argument("--method", default="DOP853", help="scipy integrator (default DOP853)")
    p.add_argument("--rtol", type=float, default=1e-10, help="the integrator's relative tolerance (default 1e-10)")
    p.add_argument("--atol", type=float, default=1e-12, help="the integrator's absolute tolerance (default 1e-12)")
    p.add_argument("--paper-D", action="store_true", help="controller uses the paper's block-diagonal D")
    add_backend_option(p, "the closed loop")
    p.add_argument("--observer-gain", type=float, default=100.0, metavar="K",
                   help="gain K_O [1/s] of the momentum observer of the 'estimated' case (default 100)")
    g = p.add_argument_group("imperfections (default: none)")
    g.add_argument("--control-rate", type=float, default=None, metavar="HZ",
                   help="sampled control at this rate [1/s] with zero-order hold (default: continuous)")
    g.add_argument("--delay", type=int, default=0, metavar="N", help="measurement delay [samples] (sampled)")
    g.add_argument("--noise-q", type=float, default=0.0, metavar="STD",
                   help="noise on every measured coordinate [m, rad] (sampled)")
    g.add_argument("--noise-zeta", type=float, default=0.0, metavar="STD",
                   help="noise on every measured zeta entry [rad/s] (sampled)")
    g.add_argument("--noise-seed", type=int, default=0, metavar="SEED", help="seed of the noise (default 0)")
    g.add_argument("--torque-limit", type=float, default=None, metavar="TAU",
                   help="clip every applied torque to +-TAU [N m]; with --controller qp: every effort limit is TAU "
                   "(the QP keeps the torques within it instead of clipping)")
    g.add_argument("--payload-mass", type=float, default=0.0, metavar="KG",
                   help="an unknown point mass at the end point of the plant [kg]")
    g.add_argument("--inertia-scale", type=float, default=1.0, metavar="S",
                   help="the plant's link masses and inertias times S, not the payload's "
                        "(the controller keeps its model)")
    g = p.add_argument_group("limits and controller (docs/limits.md)")
    g.add_argument("--controller", choices=("closed-form", "qp"), default="closed-form",
                   help="'closed-form': eqs. (11) + (13), limits reported only; 'qp': the limit-aware QP "
                   "(mm_pin.qp), the closed-form law wherever no bound is active")
    g.add_argument("--limits", default="urdf", metavar="urdf|none|FILE",
                   help="the joint limits: the description's (default), none, or a TOML file of overrides")
    g.add_argument("--velocity-limit", type=float, default=1.0, metavar="S",
                   help="scale every velocity limit by S (default 1)")
    g.add_argument("--grip", type=float, default=None, metavar="MU",
                   help="with --controller qp: bound each wheel torque by 0.9 MU N r (static wheel loads N)")
    g.add_argument("--singularity", choices=("stop", "damped"), default="stop",
                   help="with --controller qp: stop at a singular Phi (default) or pass it with damping")
    g = p.add_argument_group("plant (default: the ideal nonholonomic model)")
    g.add_argument("--plant", choices=("ideal", "mujoco"), default="ideal",
                   help="'mujoco': wheels on a floor through friction contact, casters, a free platform "
                   "(needs mm_pin[mujoco]); the controller is sampled (--control-rate, default 1000) and the "
                   "ideal model runs too, sampled alike, for comparison (see docs/mujoco.md)")
    g.add_argument("--friction", type=float, default=None, metavar="MU",
                   help="with --plant mujoco: wheel-floor friction coefficient (default 1.0)")
    g.add_argument("--timestep", type=float, default=None, metavar="DT",
                   help="with --plant mujoco: MuJoCo's time step [s] (default 0.0005)")
    p.add_argument("--npz", action="store_true", help="also write NPZ files")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument("--no-replay", action="store_true", help="skip the HTML replay")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=_cmd_simulate)

    from .replay import add_cli as add_replay
    from .sweep import add_cli as add_sweep

    add_replay(sub)
    add_sweep(sub)
    return parser


def _print_library_warnings() -> None:
    """Print the ``mm_pin`` logger's warnings (a large run announced before it starts) on stderr as
    ``mm-pin: warning: ...`` (once, whatever the number of calls)."""
    import logging

    class StderrHandler(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            print(f"mm-pin: warning: {record.getMessage()}", file=sys.stderr)  # the stderr of the moment

    log = logging.getLogger("mm_pin")
    if not any(type(h).__name__ == "StderrHandler" for h in log.handlers):
        log.addHandler(StderrHandler(logging.WARNING))


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit code (2 for a user error)."""
    args = build_parser().parse_args(argv)
    _print_library_warnings()
    try:
        return int(args.func(args))
    except MmPinError as exc:
        print(f"mm-pin: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mm-pin: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
