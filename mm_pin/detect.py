"""What ``mm-pin init`` reads from a robot description: wheels, passive joints, the arm, a start and a case.

:func:`detect` loads a URDF or xacro file (ROS packages resolved as in :mod:`mm_pin.packages`)
into Pinocchio with a planar root and decides, saying why:

* the **driven wheels**: two joints on the platform (the root link) whose axes are horizontal
  and collinear with the line through their centres, and whose child links look like wheels
  (a cylinder, sphere or disc mesh, or "wheel" in the name); of several such pairs the widest;
  the right one is the one at ``-y``;
* the **passive joints** (casters, their swivels, other wheels): locked, with a note;
* the **arm**: of the chains of 1-DoF joints from the platform to a leaf link, the one with the
  most joints after its gripper-like tail (prismatic joints of a few centimetres, or named
  finger, gripper, hand, jaw) is dropped; the other joints (gripper, head) are locked;
* the **end frame**: on the arm's last link, preferring a name such as ``tool``, ``tcp``, ``ee``,
  else the frame farthest from the last arm joint;
* a **start posture** inside the joint limits (10 % to 90 % of each range) that keeps the end
  point ahead of the axle and above the floor: among a deterministic set of candidates (the
  middle of the ranges and 400 draws), of those whose condition number of ``Phi`` is within
  :data:`START_COND_SLACK` of the smallest, the one nearest the middle of the ranges;
* a **task** the arm can reach from there: a straight horizontal line starting at the end point
  (so P_r, which starts there, and the end point agree), at a speed of half the half-track per
  second along the world's x and y;
* a **push** sized to the robot: 10 % of the robot's weight on P0 and 25 % of the arm's weight
  on the end point, per component, for ``1 < t < 2`` s.

Where it cannot decide (several pairs of wheels of the same track, chains of the same length),
:class:`Detection` lists the choices it saw and takes the first.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from . import description
from .errors import UrdfError
from .model import WHEEL_AXIS_TOLERANCE, WHEEL_RADIUS_TOLERANCE

__all__ = ["Detection", "detect", "scenario_document", "GRIPPER_WORDS", "END_WORDS"]

#: Name fragments of gripper joints (locked) and of end frames (preferred).
GRIPPER_WORDS = ("finger", "gripper", "hand", "jaw", "knuckle", "thumb", "palm")
END_WORDS = ("tcp", "tool", "ee", "end_effector", "endeffector", "grasp", "end", "tip", "flange", "gripper")
#: Largest travel [m] of a prismatic joint counted as a gripper's.
GRIPPER_TRAVEL = 0.1
#: Candidate start postures drawn (plus the middle of the ranges); the seed keeps them the same.
START_DRAWS = 400
START_SEED = 0
#: A start posture is chosen among those whose cond(Phi) is at most this factor above the lowest
#: found: the one nearest the middle of the joint ranges (a natural posture, far from the limits).
START_COND_SLACK = 1.5


@dataclass
class Detection:
    """What :func:`detect` decided, and why (``notes``) and what else it saw (``choices``)."""

    path: Path
    wheel_joints: tuple[str, str]
    arm_joints: tuple[str, ...]
    end_frame: str
    locked: dict[str, float]
    start: dict[str, float]
    cond_phi: float
    line_start: tuple[float, ...]
    line_velocity: tuple[float, ...]
    force: tuple[float, ...]
    wheel_radius: float | None
    notes: dict[str, list[str]] = field(default_factory=dict)
    choices: list[str] = field(default_factory=list)
    wheel_axis_tolerance: float | None = None


def _is_wheel_like(name: str, link: str, radius: float | None) -> bool:
    return radius is not None or "wheel" in name.lower() or "wheel" in link.lower()


def _child_links(xml_root: Any) -> dict[str, str]:
    return {j.get("name", ""): (j.find("child").get("link", "") if j.find("child") is not None else "")
            for j in xml_root.iter("joint")}


def detect(path: str | Path, *, xacro_args: Mapping[str, str] | None = None,
           package_dirs: Sequence[str | Path] | None = None) -> Detection:
    """Read a description and decide its structure, start, task and push (see the module's docstring).

    Raises:
        UrdfError: no pair of wheels, or no arm chain of at least two joints, is found (the message
            lists what was seen); or the description cannot be read.
    """
    import xml.etree.ElementTree as ET

    from .model import MobileManipulator
    from .packages import PackageIndex
    from .urdf import default_search_dirs, load_description

    path = Path(path)
    given = [str(p) for p in package_dirs] if package_dirs else []
    packages = PackageIndex([*given, *default_search_dirs(path)])
    xml = load_description(path, mappings=dict(xacro_args) if xacro_args else None, packages=packages)
    dirs = given or description.default_package_dirs(path)
    # the inertias are checked when the scenario is built, where links that end up locked are skipped
    full = description.build_model(xml, str(path), inertials=False)
    root_el = ET.fromstring(xml)
    children = _child_links(root_el)
    types = description.urdf_joint_types(xml)
    root = full.getJointId("root_joint")
    movable = [j for j in range(1, full.njoints) if j != root and full.joints[j].nv == 1]
    notes: dict[str, list[str]] = {}
    choices: list[str] = []

    # ---- wheels ------------------------------------------------------------------------------
    on_platform = [j for j in movable if full.parents[j] == root and not description.is_prismatic(full, j)]
    radii = dict(zip([full.names[j] for j in on_platform],
                     description.wheel_radii(xml, [full.names[j] for j in on_platform], dirs, packages), strict=True))
    candidates = []
    for j in on_platform:
        name = full.names[j]
        axis = description.joint_axis(full, j, root)
        if abs(axis[2]) < 0.1 and _is_wheel_like(name, children.get(name, ""), radii[name][0]):
            candidates.append(j)
    pairs = []
    for i, a in enumerate(candidates):
        for b in candidates[i + 1:]:
            ca, cb = (np.array(full.jointPlacements[j].translation) for j in (a, b))
            axle = cb - ca
            width = float(np.linalg.norm(axle))
            if width < 1e-6:
                continue
            unit = axle / width
            angles = [math.atan2(float(np.linalg.norm(np.cross(description.joint_axis(full, j, root), unit))),
                                 abs(float(description.joint_axis(full, j, root) @ unit))) for j in (a, b)]
            tilt = math.atan2(math.hypot(unit[0], unit[2]), abs(unit[1]))
            if max(*angles, tilt) < 0.05:
                right, left = (a, b) if ca[1] < cb[1] else (b, a)
                pairs.append((width, full.names[right], full.names[left], max(*angles, tilt)))
    if not pairs:
        seen = [full.names[j] for j in on_platform] or ["none"]
        raise UrdfError(f"{path}: no pair of wheel joints found (joints on the platform: {', '.join(seen)}; a pair "
                        "turns about one horizontal axle, across the platform's x axis); write the scenario's "
                        "[robot] wheel_joints yourself")
    pairs.sort(key=lambda p: -p[0])
    _, right, left, off = pairs[0]
    wheel_notes = [f"{right} (right, at -y) and {left} (left): the widest pair of wheel-like joints on one axle, "
                   f"{pairs[0][0]:.4g} m apart"]
    axis_tolerance = None
    if off > WHEEL_AXIS_TOLERANCE:
        axis_tolerance = float(f"{2 * off:.1g}")
        wheel_notes.append(f"their axes are {off * 1e3:.3g} mrad off one horizontal axle (a rounded rpy in the file?), "
                           f"beyond the default tolerance of {WHEEL_AXIS_TOLERANCE:g} rad: wheel_axis_tolerance "
                           "accepts it, and the model takes them as collinear; better, fix the file, remove the key")
    if len(pairs) > 1:
        choices.append("wheel pairs seen: " + "; ".join(f"[{r!r}, {le!r}] {w:.4g} m apart" for w, r, le, _ in pairs))
    radius_pair = [radii[right], radii[left]]
    wheel_radius = None
    (r_right, _), (r_left, _) = radius_pair
    if r_right is None or r_left is None:
        why = next(h for r, h in radius_pair if r is None)
        wheel_notes.append(f"the wheel radius cannot be read ({why}): set wheel_radius [m]; 0.1 m is a guess")
        wheel_radius = 0.1
    elif abs(r_right - r_left) > WHEEL_RADIUS_TOLERANCE:
        wheel_radius = round(0.5 * (r_right + r_left), 6)
        wheel_notes.append(f"the wheels' radii differ ({right} {r_right:.6g} m, {left} {r_left:.6g} m) and the model "
                           f"has one: wheel_radius is their mean, {wheel_radius:g} m; check which the robot has")
    notes["robot.wheel_joints"] = wheel_notes

    # ---- arm chain ---------------------------------------------------------------------------
    wheels = {full.getJointId(right), full.getJointId(left)}
    leaves = [f for f in range(len(full.frames)) if full.frames[f].type == pin.FrameType.BODY
              and not any(full.frames[g].parentFrame == f for g in range(len(full.frames)) if g != f)]
    chains: dict[tuple[int, ...], list[int]] = {}
    stoppers: dict[int, int] = {}  # joints of more than one degree of freedom that ended a chain
    for f in leaves:
        joint = full.frames[f].parentJoint
        chain = [j for j in full.supports[joint] if j not in (0, root)]
        if any(j in wheels for j in chain):
            continue
        if any(full.joints[j].nv != 1 for j in chain):
            stoppers.update((j, full.joints[j].nv) for j in chain if full.joints[j].nv != 1)
            continue
        while chain and _gripper_like(full, chain[-1], types):
            chain = chain[:-1]
        if len(chain) >= 2:
            chains.setdefault(tuple(chain), []).append(f)
    if not chains:
        stopped = ""
        if stoppers:
            stopped = "; a joint of more than one degree of freedom ends a chain: " + ", ".join(
                f"{full.names[j]!r} ({types.get(full.names[j], 'multi-DoF')}, {nv} degrees of freedom)"
                for j, nv in sorted(stoppers.items()))
        raise UrdfError(f"{path}: no arm found (a chain of at least two 1-DoF joints from the platform to a link, "
                        f"besides the wheels){stopped}; write the scenario's [robot] arm_joints yourself")
    ranked = sorted(chains, key=lambda c: -len(c))
    arm = ranked[0]
    same = [c for c in ranked if len(c) == len(arm)]
    if len(same) > 1:
        choices.append("arm chains of the same length seen: " + "; ".join(
            "[" + ", ".join(full.names[j] for j in c) + "]" for c in same))
    arm_names = tuple(full.names[j] for j in arm)
    notes["robot.arm_joints"] = [f"the longest chain of 1-DoF joints from the platform ({len(arm)} joints), "
                                 "its gripper-like tail dropped"]

    # ---- end frame ---------------------------------------------------------------------------
    data = full.createData()
    pin.framesForwardKinematics(full, data, pin.neutral(full))
    last = arm[-1]
    # frames fixed to the last arm link (not those on a finger beyond it, which a locked gripper joint moves)
    on_last = [f for f in range(1, len(full.frames)) if full.frames[f].parentJoint == last
               and full.frames[f].type in (pin.FrameType.BODY, pin.FrameType.OP_FRAME)]
    origin = data.oMi[last].translation

    def score(f: int) -> tuple[int, float]:
        name = full.frames[f].name.lower()
        named = any(re.search(rf"(^|_){w}($|_|\d)", name) for w in END_WORDS)
        return (1 if named else 0, float(np.linalg.norm(data.oMf[f].translation - origin)))

    end = max(on_last, key=score)
    end_frame = full.frames[end].name
    notes["robot.end_frame"] = [("named like an end frame" if score(end)[0] else "the frame farthest from that joint")
                                + f" on the link moved by the last arm joint {full.names[last]!r}"]

    # ---- locks -------------------------------------------------------------------------------
    kept = {right, left, *arm_names}
    locked: dict[str, float] = {}
    lock_notes = []
    for j in range(1, full.njoints):
        name = full.names[j]
        if j == root or name in kept:
            continue
        joint = full.joints[j]
        value = 0.0
        if joint.nq == 1:
            value = description.default_lock(float(full.lowerPositionLimit[joint.idx_q]),
                                             float(full.upperPositionLimit[joint.idx_q]))
        locked[name] = value
        kind = ("a wheel or caster (passive)" if j in candidates or "caster" in name.lower() or full.parents[j] == root
                and "wheel" in children.get(name, "").lower() else
                "a gripper joint" if _gripper_like(full, j, types) else "not on the arm")
        lock_notes.append(f"{name}: {kind}")
    notes["robot.locked"] = ["locked (not a driven wheel nor an arm joint): " + "; ".join(lock_notes)] \
        if lock_notes else []

    # ---- start posture ----------------------------------------------------------------------
    robot = MobileManipulator.from_urdf(path, wheel_joints=(right, left), arm_joints=arm_names, end_frame=end_frame,
                                        locked=locked, package_dirs=given or None, xacro_args=xacro_args,
                                        wheel_radius=wheel_radius,
                                        wheel_axis_tolerance=axis_tolerance or WHEEL_AXIS_TOLERANCE)
    start, cond = _start_posture(robot)
    notes["start"] = [f"inside the joint limits (10 % to 90 % of each range), end point ahead of the axle and above "
                      f"the floor; of {START_DRAWS + 1} candidate postures, the one nearest the middle of the ranges "
                      f"among those within {START_COND_SLACK:g} times the smallest cond(Phi); cond(Phi) = {cond:.3g} "
                      "there (the controller stops above 1e4)"]

    # ---- task and push -----------------------------------------------------------------------
    robot.set_home(robot.coordinates_from_names(start, base=np.zeros(robot.n_coordinates)))
    q = robot.configuration_from_coordinates(robot.home)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    point = data.oMf[robot.frame_end].translation[: robot.n_end]
    speed = round(0.5 * robot.b, 3)
    velocity = (speed, speed, 0.0)[: robot.n_end]
    mass = robot.total_mass()
    arm_mass = float(sum(robot.model.inertias[j].mass for j in range(1, robot.model.njoints)
                         if any(a in robot.model.supports[j] for a in robot.joint_ids[2:])))
    platform_push = round(0.1 * mass * 9.81, 1)
    end_push = round(0.25 * max(arm_mass, 0.1) * 9.81, 1)
    force = (platform_push, platform_push, *(end_push,) * robot.n_end)
    notes["task"] = [f"a horizontal line from the end point at the start ({', '.join(f'{x:.3g}' for x in point)}) m, "
                     f"at {speed:g} m/s along world x and y (half the half-track per second): the platform drives, "
                     "the arm keeps its posture relative to it"]
    notes["push"] = [f"10 % of the robot's weight ({mass:.3g} kg) on P0: {platform_push:g} N per component; 25 % of "
                     f"the arm's weight ({arm_mass:.3g} kg) on the end point: {end_push:g} N per component"]
    return Detection(path=path, wheel_joints=(right, left), arm_joints=arm_names, end_frame=end_frame, locked=locked,
                     start=start, cond_phi=cond, line_start=tuple(float(x) for x in point),
                     line_velocity=velocity, force=force, wheel_radius=wheel_radius, notes=notes, choices=choices,
                     wheel_axis_tolerance=axis_tolerance)


def _gripper_like(model: pin.Model, jid: int, types: Mapping[str, str]) -> bool:
    """A joint of a gripper: named like one, or prismatic with a travel of at most :data:`GRIPPER_TRAVEL`."""
    name = model.names[jid].lower()
    if any(w in name for w in GRIPPER_WORDS):
        return True
    if types.get(model.names[jid]) == "prismatic":
        i = model.joints[jid].idx_q
        travel = model.upperPositionLimit[i] - model.lowerPositionLimit[i]
        return bool(math.isfinite(travel) and travel <= GRIPPER_TRAVEL)
    return False


def _start_posture(robot: Any) -> tuple[dict[str, float], float]:
    """The arm posture (by joint name) of smallest ``cond(Phi)`` among candidates inside the limits
    whose end point is ahead of the axle and above the floor, and that condition number."""
    model = robot.model
    rng = np.random.default_rng(START_SEED)
    lows, highs = [], []
    for k in range(robot.n_arm):
        i = robot.idx_q[2 + k]
        lo, hi = model.lowerPositionLimit[i], model.upperPositionLimit[i]
        if robot.nq_joint[2 + k] != 1 or not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            lo, hi = -math.pi, math.pi
        sign = robot.signs[2 + k]
        lo, hi = sorted((sign * lo, sign * hi))
        lows.append(lo + 0.1 * (hi - lo))
        highs.append(hi - 0.1 * (hi - lo))
    lows_a, highs_a = np.array(lows), np.array(highs)
    candidates = [0.5 * (lows_a + highs_a)] + list(rng.uniform(lows_a, highs_a, size=(START_DRAWS, robot.n_arm)))
    data = model.createData()
    scored: list[tuple[float, np.ndarray]] = []
    zeta = np.zeros(robot.nzeta)
    for arm in candidates:
        coords = np.zeros(robot.n_coordinates)
        coords[5:] = arm
        q = robot.configuration_from_coordinates(coords)
        pin.framesForwardKinematics(model, data, q)
        end = data.oMf[robot.frame_end].translation
        p0 = data.oMf[robot.frame_p0].translation
        if end[0] - p0[0] < 0.05 or end[2] < 0.05:
            continue
        scored.append((float(np.linalg.cond(robot.outputs(q, zeta).Phi)), arm))
    if not scored:
        raise UrdfError("no start posture inside the joint limits puts the end point ahead of the axle and above the "
                        "floor; write the scenario's [start] yourself")
    # of the postures within START_COND_SLACK of the best condition number, the one nearest the middle of the ranges
    lowest = min(c for c, _ in scored)
    middle, half = 0.5 * (lows_a + highs_a), np.maximum(0.5 * (highs_a - lows_a), 1e-9)
    cond, best = min(((c, a) for c, a in scored if c <= START_COND_SLACK * lowest),
                     key=lambda item: float(np.linalg.norm((item[1] - middle) / half)))
    rounded = {name: round(float(v), 4) for name, v in zip(robot.arm_joints, best, strict=True)}
    coords = np.zeros(robot.n_coordinates)
    coords[5:] = list(rounded.values())
    return rounded, float(np.linalg.cond(robot.outputs(robot.configuration_from_coordinates(coords), zeta).Phi))


def scenario_document(found: Detection, out: Path, xacro_args: Mapping[str, str] | None = None,
                      package_dirs: Sequence[str] | None = None) -> tuple[dict, dict[str, str], str]:
    """The scenario of a detection: ``(document, comments, header)`` for :func:`mm_pin.scenario_file.to_toml`,
    paths relative to the folder of ``out``."""
    from .scenario_file import relative_path

    folder = Path(out).resolve().parent
    robot: dict[str, Any] = {"urdf": relative_path(str(found.path.resolve()), folder),
                             "wheel_joints": list(found.wheel_joints), "arm_joints": list(found.arm_joints),
                             "end_frame": found.end_frame, "locked": dict(found.locked)}
    if xacro_args:
        robot["xacro_args"] = dict(xacro_args)
    if package_dirs:
        robot["package_dirs"] = [relative_path(str(Path(d).resolve()), folder) for d in package_dirs]
    if found.wheel_radius is not None:
        robot["wheel_radius"] = found.wheel_radius
    if found.wheel_axis_tolerance is not None:
        robot["wheel_axis_tolerance"] = found.wheel_axis_tolerance
    doc = {
        "robot": robot,
        "start": dict(found.start),
        "task": {"kind": "line", "start": [round(x, 4) for x in found.line_start],
                 "velocity": list(found.line_velocity)},
        "push": {"force": list(found.force), "window": [1.0, 2.0]},
        "gains": {"kp": 25.0, "kv": 10.0},
        "run": {"duration": 4.0},
        "controller": {"kind": "closed-form", "singularity": "stop"},
        "limits": {"source": "urdf"},  # the closed-form law reports the limits it breaks; the QP keeps them
    }
    comments = {f"{k}": "init: " + "\ninit: ".join(v) for k, v in found.notes.items() if v}
    comments["robot"] = "The robot. Paths are relative to this file's folder."
    header = [f"Scenario written by mm-pin init from {found.path.name}: what it detected and why is in the comments.",
              "Edit what you like, then: mm-pin simulate --scenario THIS_FILE --out results/",
              f"cond(Phi) at the start posture: {found.cond_phi:.3g}"]
    for choice in found.choices:
        header.append(f"init could not decide alone, and took the first of the {choice}")
    return doc, comments, "\n".join(header)
