"""Reading a robot description into Pinocchio: the helpers behind ``MobileManipulator.from_urdf``.

Loading with a planar root joint, checking inertias and joint names, locking the joints that
are neither wheels nor arm joints (``pin.buildReducedModel``, for the model and its visual
geometry alike), reading the wheel radius from the wheel's geometry, the motion axis of a
joint in the platform frame, and adding frames fixed to the platform.
"""

from __future__ import annotations

import contextlib
import copy
import logging
import math
import os
import sys
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from .errors import InputError, MissingDependency, MmPinError, NameNotFound, UrdfError
from .urdf import check_inertials, check_numbers

if TYPE_CHECKING:
    from .packages import PackageIndex

__all__ = [
    "joint_id",
    "frame_id",
    "joint_axis",
    "is_prismatic",
    "build_model",
    "check_tree",
    "check_controlled_joints",
    "WHEEL_FREE_RANGE",
    "add_platform_frame",
    "default_package_dirs",
    "example_robot_data_dirs",
    "reduce_geometry",
    "urdf_joint_types",
    "check_joint_names",
    "lock_joints",
    "urdf_visuals",
    "wheel_radii",
    "resolve_meshes",
    "drop_locked_inertials",
]


def joint_id(model: pin.Model, name: str) -> int:
    if not model.existJointName(name):
        raise NameNotFound("joint", name, [n for n in model.names[1:]])
    return int(model.getJointId(name))


def frame_id(model: pin.Model, name: str) -> int:
    if not model.existFrame(name):
        raise NameNotFound("frame", name, [f.name for f in model.frames])
    return int(model.getFrameId(name))


def joint_motion(model: pin.Model, jid: int, data: pin.Data | None = None) -> tuple[np.ndarray, bool]:
    """The unit motion axis of 1-DoF joint ``jid`` in its own frame, and whether it is prismatic: a
    revolute joint's angular velocity direction, a prismatic one's linear velocity direction, for a
    unit joint rate at ``q = neutral``. ``data`` is a workspace of ``model`` to reuse (probing many
    joints with one: a ``pin.Data`` of a 100-joint model costs far more than the probe)."""
    data = model.createData() if data is None else data
    v = np.zeros(model.nv)
    v[model.joints[jid].idx_v] = 1.0
    pin.forwardKinematics(model, data, pin.neutral(model), v)
    motion = data.v[jid]
    prismatic = bool(np.linalg.norm(motion.angular) < 0.5)
    return np.array(motion.linear if prismatic else motion.angular), prismatic


def joint_axis(model: pin.Model, jid: int, root: int, data: pin.Data | None = None) -> np.ndarray:
    """Unit motion axis of 1-DoF joint ``jid`` in the platform (root body) frame, at ``q = neutral``
    (see :func:`joint_motion`; ``data`` a workspace to reuse)."""
    data = model.createData() if data is None else data
    pin.forwardKinematics(model, data, pin.neutral(model))
    R = data.oMi[root].rotation.T @ data.oMi[jid].rotation
    return R @ joint_motion(model, jid, data)[0]


def is_prismatic(model: pin.Model, jid: int, data: pin.Data | None = None) -> bool:
    return joint_motion(model, jid, data)[1]


def check_tree(xml: str) -> None:
    """Check that the URDF's links form one tree, before urdfdom's C++ parser reads it (it prints its
    own lines on the terminal and Pinocchio then reports only "not a valid URDF model", or loads a
    model without the joints that break the tree).

    Raises:
        UrdfError: a joint naming a link that does not exist, a link with two parents (naming the
            link and both joints), or not exactly one root link (naming them).
    """
    root = ET.fromstring(xml)
    links = [link.get("name", "") for link in root.findall("link")]
    known = set(links)
    parent_of: dict[str, str] = {}
    for joint in root.findall("joint"):
        name = joint.get("name", "")
        parent, child = joint.find("parent"), joint.find("child")
        ends = {"parent": parent.get("link") if parent is not None else None,
                "child": child.get("link") if child is not None else None}
        for role, link in ends.items():
            if link is None:
                raise UrdfError(f"joint {name!r} has no <{role} link=...>")
            if link not in known:
                raise UrdfError(f"joint {name!r} names the {role} link {link!r}, which the description does not have")
        child_link = str(ends["child"])
        if child_link in parent_of:
            raise UrdfError(f"link {child_link!r} has two parents: joints {parent_of[child_link]!r} and {name!r}; "
                            "a URDF is a tree (close a loop with a constraint, not a second joint)")
        parent_of[child_link] = name
    roots = [link for link in links if link not in parent_of]
    if len(roots) != 1:
        shown = ", ".join(repr(r) for r in sorted(roots))
        raise UrdfError(f"the description has {len(roots)} root links ({shown or 'every link has a parent: a loop'}); "
                        "it must be one tree whose root is the platform: join the others to it with a joint")


def check_controlled_joints(xml: str, wheel_joints: Sequence[str], arm_joints: Sequence[str]) -> None:
    """Check what the model cannot honour for the joints it controls: a wheel with a position range
    (a wheel turns without end: a ``continuous`` joint, or a ``revolute`` one with no range of its
    own), and a ``<mimic>`` coupling that involves a wheel or an arm joint (the model controls each
    of them on its own, so the coupling would be dropped silently; a mimic between two locked joints,
    a gripper's fingers, is kept as the two locked values).

    Raises:
        UrdfError: naming the joint and its range, or both joints of the coupling.
    """
    root = ET.fromstring(xml)
    controlled = {*wheel_joints, *arm_joints}
    for joint in root.findall("joint"):
        name = joint.get("name", "")
        limit = joint.find("limit")
        if name in wheel_joints and joint.get("type") == "revolute" and limit is not None:
            lower, upper = float(limit.get("lower", "0")), float(limit.get("upper", "0"))
            if lower < upper and upper - lower < WHEEL_FREE_RANGE:
                raise UrdfError(f"wheel joint {name!r} is limited to [{lower:g}, {upper:g}] rad, and any run turns a "
                                "wheel far past that: make it a continuous joint (a wheel turns without end)")
        mimic = joint.find("mimic")
        if mimic is not None:
            source = mimic.get("joint", "")
            if name in controlled or source in controlled:
                how = f"multiplier={mimic.get('multiplier', '1')}, offset={mimic.get('offset', '0')}"
                raise UrdfError(f"joint {name!r} mimics {source!r} (<mimic {how}>), and the model controls "
                                f"{' and '.join(repr(j) for j in (name, source) if j in controlled)} on its own, "
                                "which would drop the coupling: control only one of them and lock the other, or "
                                "remove the <mimic> tag")


#: A revolute wheel joint whose position range is narrower than this [rad] is refused (a description
#: that means "unlimited" writes a range of many turns).
WHEEL_FREE_RANGE = 1e3


def build_model(xml: str, origin: str, *, inertials: bool = True) -> pin.Model:
    """Pinocchio's model of ``xml`` on a planar root joint, after the checks of its numbers, tree and
    (unless ``inertials=False``, for reading a structure whose locked links are judged later) inertials."""
    check_numbers(xml)
    if inertials:
        check_inertials(xml)
    check_tree(xml)
    try:
        with quiet_stderr() as noise:
            return pin.buildModelFromXML(xml, pin.JointModelPlanar(), "root_joint")
    except (RuntimeError, ValueError) as exc:
        said = " ".join(noise.text().split())
        raise UrdfError(f"Pinocchio cannot load the URDF {origin}: {exc}{f' ({said})' if said else ''}") from exc


class _Captured:
    def __init__(self) -> None:
        self.data = b""

    def text(self) -> str:
        return self.data.decode("utf-8", "replace").strip()


@contextlib.contextmanager
def quiet_stderr() -> Iterator[_Captured]:
    """Capture what C++ code writes on file descriptor 2 (urdfdom's "Error: ..." lines) while the
    block runs; the text is in the yielded object's :meth:`text` afterwards, to put in an error."""
    captured = _Captured()
    try:
        sys.stderr.flush()
        sink = tempfile.TemporaryFile()
    except (OSError, ValueError):  # no temporary file (or no stderr to flush): nothing is captured
        yield captured
        return
    try:
        saved = os.dup(2)
    except OSError:  # no real descriptor 2 (an embedded interpreter)
        sink.close()
        yield captured
        return
    with sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield captured
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            captured.data = sink.read(1 << 16)


def add_platform_frame(model: pin.Model, name: str, translation: np.ndarray) -> int:
    root = model.getJointId("root_joint")
    frame = pin.Frame(name, root, 0, pin.SE3(np.eye(3), np.asarray(translation, dtype=float)),
                      pin.FrameType.OP_FRAME)
    return int(model.addFrame(frame))


def default_package_dirs(path: Path) -> list[str]:
    """Where ``package://`` paths of ``path`` are looked up: its folder, and example-robot-data's
    ``robots`` and share folders when that package is installed."""
    dirs = [str(path.resolve().parent)]
    try:
        dirs += example_robot_data_dirs()
    except MmPinError:  # example-robot-data is not needed for a user's own URDF
        pass
    return dirs


def example_robot_data_dirs() -> list[str]:
    """example-robot-data's ``robots`` folder and the share folder above it (for ``package://``).

    Raises:
        MissingDependency: example-robot-data is not installed.
    """
    try:
        import example_robot_data as erd
    except ImportError as exc:
        raise MissingDependency(
            "the preset robots need example-robot-data; install it with: pip install example-robot-data-loaders"
        ) from exc
    robots = os.path.normpath(erd.getModelPath("tiago_description/robots/tiago_no_hand.urdf"))
    return [robots, os.path.dirname(os.path.dirname(robots))]


def reduce_geometry(full: pin.Model, geom: pin.GeometryModel, lock_ids: Sequence[int],
                    q_ref: np.ndarray) -> pin.GeometryModel:
    """``geom`` of ``full`` on the model with ``lock_ids`` locked at ``q_ref`` (as :func:`lock_joints` built it)."""
    if not lock_ids:
        return geom
    _, geoms = pin.buildReducedModel(full, [geom], list(lock_ids), q_ref)
    return geoms[0]


def urdf_joint_types(xml: str) -> dict[str, str]:
    """``{joint name: type}`` as the URDF text writes them (``""`` for a joint that names no type)."""
    root = ET.fromstring(xml)
    return {j.get("name", ""): j.get("type", "") for j in root.iter("joint")}


def check_joint_names(model: pin.Model, xml: str, wheel_joints: Sequence[str], arm_joints: Sequence[str]) -> None:
    types = urdf_joint_types(xml)
    for name in (*wheel_joints, *arm_joints):
        if not model.existJointName(name):
            if types.get(name) == "fixed":
                raise UrdfError(f"joint {name!r} exists but is fixed in the URDF; a wheel or arm joint must move")
            raise NameNotFound("joint", name, [n for n in model.names[1:]])


def lock_joints(
    full: pin.Model, wheel_joints: Sequence[str], arm_joints: Sequence[str], locked: Mapping[str, float] | None
) -> tuple[pin.Model, dict[str, float], list[int], np.ndarray]:
    """Lock every joint that is neither a wheel nor an arm joint (``pin.buildReducedModel``).

    Returns:
        ``(model, values, lock_ids, q_ref)``: the reduced model, ``{joint: value}`` of the
        locked joints (``locked``'s values, else :func:`default_lock`: 0 = neutral, or a 1-DoF
        joint's lower limit when 0 is outside its limits, with a warning), their ids in ``full`` and the
        configuration of ``full`` they are locked at.
    """
    locked = dict(locked or {})
    keep = {"root_joint", *wheel_joints, *arm_joints}
    for name in locked:
        if name in keep:
            raise UrdfError(f"joint {name!r} cannot be locked: it is a wheel or an arm joint")
        if not full.existJointName(name):
            raise NameNotFound("joint", name, [n for n in full.names[1:]])
    q_ref = pin.neutral(full)
    values: dict[str, float] = {}
    lock_ids: list[int] = []
    for jid in range(1, full.njoints):
        name = full.names[jid]
        if name in keep:
            continue
        joint = full.joints[jid]
        value = locked_value(name, locked.get(name, 0.0))
        if joint.nq == 1:
            lower, upper = float(full.lowerPositionLimit[joint.idx_q]), float(full.upperPositionLimit[joint.idx_q])
            unit = "m" if is_prismatic(full, jid) else "rad"
            outside = lower < upper and not lower <= value <= upper
            if outside and name in locked:
                raise UrdfError(f"joint {name!r} cannot be locked at {value:g} {unit}: outside its limits "
                                f"[{lower:g}, {upper:g}] {unit} (the description's <limit>); choose a value "
                                "inside them")
            if outside:  # the default 0 is outside the range: as mm-pin init does, its lower limit, said once
                value = default_lock(lower, upper)
                logging.getLogger("mm_pin").warning(
                    "joint %r is locked at %g %s, its lower limit (0 is outside its limits [%g, %g] %s); "
                    "pass locked={%r: value} to choose", name, value, unit, lower, upper, unit, name)
        if joint.nq == 1:
            q_ref[joint.idx_q] = value
        elif joint.nq == 2 and joint.nv == 1:
            q_ref[joint.idx_q] = math.cos(value)
            q_ref[joint.idx_q + 1] = math.sin(value)
        elif name in locked:
            raise UrdfError(f"joint {name!r} has {joint.nq} coordinates; only 1-DoF joints can be locked at a value")
        values[name] = value
        lock_ids.append(jid)
    if not lock_ids:
        return full, values, lock_ids, q_ref
    return pin.buildReducedModel(full, lock_ids, q_ref), values, lock_ids, q_ref


def default_lock(lower: float, upper: float) -> float:
    """The value a 1-DoF joint with limits ``[lower, upper]`` is locked at when none is given: 0
    (Pinocchio's neutral), or the lower limit when a finite range excludes 0."""
    if math.isfinite(lower) and math.isfinite(upper) and lower < upper and not lower <= 0.0 <= upper:
        return float(lower)
    return 0.0


def locked_value(name: str, value: object) -> float:
    """The value [rad or m] a joint ``name`` is locked at, or :class:`InputError` for a value that is not a
    finite number (a bool or a string included)."""
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise InputError(f"locked value of {name!r} must be a finite number, got {value!r}")
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        number = math.nan
    if not math.isfinite(number):
        raise InputError(f"locked value of {name!r} must be a finite number, got {value!r}")
    return number


def mesh_file(filename: str, package_dirs: Sequence[str], packages: PackageIndex | None = None) -> Path | None:
    """The file a URDF ``<mesh filename=...>`` names, if it exists: ``package://pkg/rest`` as
    Pinocchio looks it up (``<dir>/pkg/rest`` for each of ``package_dirs``), else in the package
    ``pkg`` of ``packages``; ``file://`` and absolute paths as they are; a relative path in
    ``package_dirs``, then in the current folder."""
    if filename.startswith("package://"):
        rest = filename[len("package://"):]
        candidates = [Path(d) / rest for d in package_dirs]
        found = packages.resolve(filename) if packages is not None else None
        candidates += [found] if found is not None else []
    elif filename.startswith("file://"):
        candidates = [Path(filename[len("file://"):])]
    elif os.path.isabs(filename):
        candidates = [Path(filename)]
    else:
        candidates = [Path(d) / filename for d in package_dirs] + [Path(filename)]
    for candidate in candidates:
        if candidate.is_file():
            return candidate.resolve()
    return None


def _placeholder(link: ET.Element, package_dirs: Sequence[str] = (), packages: PackageIndex | None = None
                 ) -> tuple[ET.Element, ET.Element | None]:
    """A ``<geometry>`` for a link whose visual mesh is missing, and the ``<origin>`` to draw it at
    (``None``: the visual's own): the link's collision shape when it is a box, cylinder or sphere, or a
    mesh whose file exists (drawn at the collision's origin); else a box of the size its inertia
    implies (a uniform box of its mass with those principal moments); else a 5 cm cube."""
    for collision in link.iter("collision"):
        geometry = collision.find("geometry")
        if geometry is None:
            continue
        origin = collision.find("origin")
        origin = copy.deepcopy(origin) if origin is not None else ET.Element("origin")
        if any(geometry.find(k) is not None for k in ("box", "cylinder", "sphere")):
            return copy.deepcopy(geometry), origin
        mesh = geometry.find("mesh")
        found = mesh_file(mesh.get("filename", ""), package_dirs, packages) if mesh is not None else None
        if found is not None:
            shape = copy.deepcopy(geometry)
            shape.find("mesh").set("filename", str(found))  # type: ignore[union-attr]
            return shape, origin
    size = [0.05, 0.05, 0.05]
    inertial = link.find("inertial")
    if inertial is not None and inertial.find("mass") is not None and inertial.find("inertia") is not None:
        try:
            mass = float(inertial.find("mass").get("value", "0"))  # type: ignore[union-attr]
            i = inertial.find("inertia")
            ixx, iyy, izz = (float(i.get(k, "0")) for k in ("ixx", "iyy", "izz"))  # type: ignore[union-attr]
            sides = [6.0 * (a + b - c) / mass for a, b, c in ((iyy, izz, ixx), (ixx, izz, iyy), (ixx, iyy, izz))]
            if mass > 0 and all(math.isfinite(x) and x > 0 for x in sides):
                size = [min(max(math.sqrt(x), 0.005), 2.0) for x in sides]
        except (ValueError, ZeroDivisionError):
            pass
    geometry = ET.Element("geometry")
    ET.SubElement(geometry, "box", size=" ".join(f"{x:.6g}" for x in size))
    return geometry, None


def resolve_meshes(xml: str, package_dirs: Sequence[str], packages: PackageIndex | None = None,
                   placeholders: bool = False) -> tuple[str, list[str]]:
    """``xml`` with every visual mesh that exists named by its absolute path, and the mesh file
    names that do not exist. With ``placeholders``, a missing mesh's geometry becomes a primitive
    (:func:`_placeholder`); else it is left as it is, for Pinocchio's loader to report.

    Raises:
        UrdfError: a visual ``<mesh>`` names no file (naming its link)."""
    root = ET.fromstring(xml)
    missing: list[str] = []
    changed = False
    for link in root.iter("link"):
        for visual in link.findall("visual"):
            geometry = visual.find("geometry")
            mesh = geometry.find("mesh") if geometry is not None else None
            if geometry is None or mesh is None:
                continue
            if not mesh.get("filename"):  # urdfdom would drop the visual, or the loader name the URDF's folder
                raise UrdfError(f"link {link.get('name')!r}: a visual <mesh> names no file (give it a filename)")
            filename = mesh.attrib["filename"]  # present and not empty (above)
            found = mesh_file(filename, package_dirs, packages)
            if found is not None:
                mesh.set("filename", str(found))
                changed = True
            else:
                missing.append(filename)
                if placeholders:
                    shape, origin = _placeholder(link, package_dirs, packages)
                    visual.remove(geometry)
                    visual.append(shape)
                    if origin is not None:  # the collision shape, where the collision puts it
                        for old_origin in visual.findall("origin"):
                            visual.remove(old_origin)
                        visual.insert(0, origin)
                    changed = True
    return (ET.tostring(root, encoding="unicode") if changed else xml), missing


def urdf_visuals(
    xml: str, full: pin.Model, lock_ids: Sequence[int], q_ref: np.ndarray, package_dirs: Sequence[str],
    packages: PackageIndex | None = None,
) -> Callable[..., pin.GeometryModel]:
    """A factory of the visual geometry of a URDF robot, reduced like its model:
    ``build(robot, placeholders=False)``; with ``placeholders`` a missing mesh file is drawn as a
    primitive and named in one warning of the ``mm_pin`` logger (:func:`resolve_meshes`)."""

    def build(robot: Any, placeholders: bool = False) -> pin.GeometryModel:
        resolved, missing = resolve_meshes(xml, package_dirs, packages, placeholders)
        if missing and placeholders:
            logging.getLogger("mm_pin").warning(
                "%d mesh file%s not found, drawn as placeholders (the link's collision shape or a box of its "
                "size): %s (looked in %s)", len(missing), "" if len(missing) == 1 else "s", ", ".join(missing),
                packages.where_looked() if packages is not None else f"package_dirs {list(package_dirs)}")
        try:
            geom = pin.buildGeomFromUrdfString(full, resolved, pin.GeometryType.VISUAL,
                                               package_dirs=list(package_dirs))
        except (RuntimeError, ValueError) as exc:
            raise UrdfError(f"cannot load the robot's visual geometry: {mesh_failure(str(exc), xml)} "
                            f"(package_dirs searched: {list(package_dirs)})") from exc
        return reduce_geometry(full, geom, lock_ids, q_ref)

    return build


def drop_locked_inertials(xml: str, kept_joints: Sequence[str]) -> tuple[str, list[str]]:
    """``xml`` without the unphysical ``<inertial>`` of links that do not move on their own, and a
    note per link dropped.

    A link whose joint to its parent is fixed, or movable but not in ``kept_joints`` (the
    wheels and the arm: every other joint is locked), is welded into the first link above it
    whose joint is kept (or into the root). When that body carries a valid, positive mass, a
    dummy inertia on the welded link (a gripper finger's mass 0 with a tensor of 1, say) would
    only add garbage to it; its inertial is dropped (the link then has no mass) and a note says
    so. Links on a kept joint are never dropped, and neither is a bad link welded into a body of
    no valid mass: :func:`mm_pin.urdf.check_inertials` reports those.
    """
    from .urdf import inertial_problems, parse_xml

    root = parse_xml(xml)
    links = {link.get("name", ""): link for link in root.iter("link")}
    parent_of: dict[str, tuple[str, str, str]] = {}  # child link -> (parent link, joint, joint type)
    for joint in root.iter("joint"):
        parent, child = joint.find("parent"), joint.find("child")
        if parent is not None and child is not None:
            parent_of[child.get("link", "")] = (parent.get("link", ""), joint.get("name", ""), joint.get("type", ""))
    kept = set(kept_joints)

    def problems(name: str) -> list[str]:
        inertial = links[name].find("inertial") if name in links else None
        return inertial_problems(inertial) if inertial is not None else []

    def body_of(name: str) -> str:
        """The link that ``name`` is welded into (itself if its joint is kept or it is the root)."""
        seen = set()
        while name in parent_of and parent_of[name][1] not in kept and name not in seen:
            seen.add(name)
            name = parent_of[name][0]
        return name

    def carries_mass(name: str) -> bool:
        inertial = links[name].find("inertial") if name in links else None
        if inertial is None or problems(name):
            return False
        mass = inertial.find("mass")
        return mass is not None and float(mass.get("value", "0")) > 0

    notes = []
    for name, link in links.items():
        bad = problems(name)
        if not bad or name not in parent_of or parent_of[name][1] in kept:
            continue
        body = body_of(name)
        if body == name or not carries_mass(body):
            continue
        _, joint_name, kind = parent_of[name]
        how = "fixed" if kind == "fixed" else "locked"
        inertial = link.find("inertial")
        assert inertial is not None
        link.remove(inertial)
        notes.append(f"link {name!r} ({how} joint {joint_name!r}, welded into {body!r}): its inertia is not physical "
                     f"({'; '.join(bad)}); dropped, the link counts as massless")
    return (ET.tostring(root, encoding="unicode") if notes else xml), notes


def mesh_failure(text: str, xml: str) -> str:
    """One line from the message of a failed geometry load: for a mesh file that the mesh loader
    (coal's assimp) could not read, its path, the link that names it and why, instead of the
    loader's C++ source location over six lines; other messages with their lines joined."""
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    for i, line in enumerate(lines):
        if line.startswith("message: Could not load resource ") or line.startswith("message: No meshes found in file "):
            path = line.split(" resource ", 1)[1] if " resource " in line else line.split(" in file ", 1)[1]
            path = path.strip().strip('"')
            if not os.path.exists(path):
                why = "the file does not exist"
            elif line.startswith("message: No meshes found"):
                why = "it holds no mesh"
            else:
                detail = [x for x in lines[i + 1:] if not x.startswith("Hint:") and not x.startswith("Unable to open")]
                why = detail[0].rstrip(".") if detail else "it cannot be read"
            link = _link_of_mesh(xml, path)
            return f"mesh {path}{f' of link {link!r}' if link else ''}: {why}"
    for line in lines:
        if line.startswith("Mesh ") and line.endswith("could not be found."):
            path = line[len("Mesh "):-len(" could not be found.")]
            link = _link_of_mesh(xml, path)
            return f"mesh {path}{f' of link {link!r}' if link else ''}: the file is not found"
    kept = [line for line in lines if not line.startswith(("From file:", "in function:", "at line:"))]
    return "; ".join(line.removeprefix("message: ") for line in kept)


def _link_of_mesh(xml: str, path: str) -> str | None:
    """The link whose ``<visual>`` mesh file ``path`` is (the loader reports resolved paths): the first whose
    file name after its scheme ends ``path`` at a folder boundary, else the first of the same file name."""
    try:
        root = ET.fromstring(xml)
    except ET.ParseError:
        return None
    meshes = [(link.get("name"), mesh.get("filename", "")) for link in root.iter("link") for mesh in link.iter("mesh")]
    for link, filename in meshes:
        tail = filename.split("://", 1)[-1].lstrip("/")
        if tail and (path == tail or path.endswith("/" + tail)):
            return link
    name = os.path.basename(path)
    return next((link for link, filename in meshes if filename and os.path.basename(filename) == name), None)


#: Largest relative difference of a mesh's two extents across the wheel axis for it to count as a disc.
DISC_TOLERANCE = 0.02


def _rpy_matrix(text: str | None) -> np.ndarray:
    r, p, y = (float(v) for v in (text or "0 0 0").split())
    return np.array(pin.rpy.rpyToMatrix(r, p, y))


def _mesh_disc_radius(element: ET.Element, axis: np.ndarray, package_dirs: Sequence[str],
                      packages: PackageIndex | None) -> tuple[float | None, str]:
    """The radius of the disc that a ``<visual>``/``<collision>`` mesh is (from its bounding box across
    ``axis``, the joint axis in the link frame), or ``(None, why not)``."""
    mesh = element.find("geometry/mesh")
    if mesh is None:
        return None, "no mesh"
    filename = mesh.get("filename", "")
    found = mesh_file(filename, package_dirs, packages)
    if found is None:
        return None, f"mesh {filename} not found"
    try:
        import trimesh

        loaded = trimesh.load(str(found), force="mesh")
        vertices = np.array(getattr(loaded, "vertices", []), dtype=float)
    except Exception as exc:  # any loader failure: the radius is then asked for
        return None, f"mesh {filename} cannot be read ({exc})"
    if vertices.size == 0:
        return None, f"mesh {filename} is empty"
    scale = np.array([float(v) for v in mesh.get("scale", "1 1 1").split()])
    origin = element.find("origin")
    rotation = _rpy_matrix(origin.get("rpy") if origin is not None else None)
    offset = np.array([float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()])
    points = (vertices * scale) @ rotation.T + offset
    axis = axis / np.linalg.norm(axis)
    u = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    extents = [float(np.ptp(points @ d)) for d in (u, v, axis)]
    across = 0.5 * (extents[0] + extents[1])
    if across <= 0 or abs(extents[0] - extents[1]) > DISC_TOLERANCE * across or extents[2] >= across:
        return None, (f"mesh {filename} is not a disc about the wheel axis (extents {extents[0]:.4g} x "
                      f"{extents[1]:.4g} m across it, {extents[2]:.4g} m along it)")
    return 0.5 * across, f"from the bounding box of mesh {filename} (a disc {across:.4g} m across)"


def wheel_radii(xml: str, joint_names: Sequence[str], package_dirs: Sequence[str] = (),
                packages: PackageIndex | None = None) -> list[tuple[float | None, str]]:
    """``(radius [m] or None, how it was found or why not)`` of each wheel joint's child link: its
    cylinder or sphere (collision first, then visual), else a mesh that is a disc about the joint
    axis (:data:`DISC_TOLERANCE`)."""
    root = ET.fromstring(xml)
    links = {link.get("name"): link for link in root.iter("link")}
    out: list[tuple[float | None, str]] = []
    for joint_name in joint_names:
        joint = next((j for j in root.iter("joint") if j.get("name") == joint_name), None)
        child = joint.find("child") if joint is not None else None
        link = links.get(child.get("link")) if child is not None else None
        if joint is None or link is None:
            out.append((None, f"joint {joint_name!r} has no child link"))
            continue
        axis_el = joint.find("axis")
        axis = np.array([float(v) for v in (axis_el.get("xyz", "1 0 0") if axis_el is not None else "1 0 0").split()])
        found: tuple[float | None, str] | None = None
        reasons = []
        for tag in ("collision", "visual"):
            for el in link.iter(tag):
                for shape in ("cylinder", "sphere"):
                    geometry = el.find(f"geometry/{shape}")
                    radius = geometry.get("radius") if geometry is not None else None
                    if radius is not None and found is None:
                        try:
                            found = (float(radius), f"the {shape} of its {tag}")
                        except ValueError as exc:
                            raise UrdfError(f"wheel link {link.get('name')!r}: radius {radius!r} is not a number"
                                            ) from exc
        if found is None:
            for tag in ("collision", "visual"):
                for el in link.iter(tag):
                    disc, how = _mesh_disc_radius(el, axis, package_dirs, packages)
                    if disc is not None and found is None:
                        found = (disc, how)
                    reasons.append(how)
        out.append(found if found is not None else
                   (None, f"link {link.get('name')!r} has no cylinder, sphere or disc mesh"
                    + (f" ({'; '.join(dict.fromkeys(reasons))})" if reasons else "")))
    return out
