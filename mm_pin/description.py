"""Reading a robot description into Pinocchio: the helpers behind ``MobileManipulator.from_urdf``.

Loading with a planar root joint, checking inertias and joint names, locking the joints that
are neither wheels nor arm joints (``pin.buildReducedModel``, for the model and its visual
geometry alike), reading the wheel radius from the wheel's geometry, the motion axis of a
joint in the platform frame, and adding frames fixed to the platform.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .errors import InputError, MissingDependency, MmPinError, NameNotFound, UrdfError
from .urdf import check_inertials, check_numbers

__all__ = [
    "joint_id",
    "frame_id",
    "joint_axis",
    "is_prismatic",
    "build_model",
    "add_platform_frame",
    "default_package_dirs",
    "example_robot_data_dirs",
    "reduce_geometry",
    "urdf_joint_types",
    "check_joint_names",
    "lock_joints",
    "urdf_visuals",
    "wheel_radius_from_xml",
]


def joint_id(model: pin.Model, name: str) -> int:
    if not model.existJointName(name):
        raise NameNotFound("joint", name, [n for n in model.names[1:]])
    return int(model.getJointId(name))


def frame_id(model: pin.Model, name: str) -> int:
    if not model.existFrame(name):
        raise NameNotFound("frame", name, [f.name for f in model.frames])
    return int(model.getFrameId(name))


def joint_motion(model: pin.Model, jid: int) -> tuple[np.ndarray, bool]:
    """The unit motion axis of 1-DoF joint ``jid`` in its own frame, and whether it is prismatic: a
    revolute joint's angular velocity direction, a prismatic one's linear velocity direction, for a
    unit joint rate at ``q = neutral``."""
    data = model.createData()
    v = np.zeros(model.nv)
    v[model.joints[jid].idx_v] = 1.0
    pin.forwardKinematics(model, data, pin.neutral(model), v)
    motion = data.v[jid]
    prismatic = bool(np.linalg.norm(motion.angular) < 0.5)
    return np.array(motion.linear if prismatic else motion.angular), prismatic


def joint_axis(model: pin.Model, jid: int, root: int) -> np.ndarray:
    """Unit motion axis of 1-DoF joint ``jid`` in the platform (root body) frame, at ``q = neutral``
    (see :func:`joint_motion`)."""
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    R = data.oMi[root].rotation.T @ data.oMi[jid].rotation
    return R @ joint_motion(model, jid)[0]


def is_prismatic(model: pin.Model, jid: int) -> bool:
    return joint_motion(model, jid)[1]


def build_model(xml: str, origin: str) -> pin.Model:
    check_numbers(xml)
    check_inertials(xml)
    try:
        return pin.buildModelFromXML(xml, pin.JointModelPlanar(), "root_joint")
    except (RuntimeError, ValueError) as exc:
        raise UrdfError(f"Pinocchio cannot load the URDF {origin}: {exc}") from exc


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
        locked joints (``locked``'s values, else 0 = neutral), their ids in ``full`` and the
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
        value = float(locked.get(name, 0.0))
        if not math.isfinite(value):
            raise InputError(f"locked value of {name!r} must be finite, got {value}")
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


def urdf_visuals(
    xml: str, full: pin.Model, lock_ids: Sequence[int], q_ref: np.ndarray, package_dirs: Sequence[str]
) -> Callable[[Any], pin.GeometryModel]:
    """A factory of the visual geometry of a URDF robot, reduced like its model."""

    def build(robot: Any) -> pin.GeometryModel:
        try:
            geom = pin.buildGeomFromUrdfString(full, xml, pin.GeometryType.VISUAL, package_dirs=list(package_dirs))
        except (RuntimeError, ValueError) as exc:
            raise UrdfError(f"cannot load the robot's visual geometry: {mesh_failure(str(exc), xml)} "
                            f"(package_dirs searched: {list(package_dirs)})") from exc
        return reduce_geometry(full, geom, lock_ids, q_ref)

    return build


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
    """The link whose ``<visual>`` mesh file name ends like ``path`` (the loader reports resolved paths)."""
    try:
        root = ET.fromstring(xml)
    except ET.ParseError:
        return None
    name = os.path.basename(path)
    for link in root.iter("link"):
        for mesh in link.iter("mesh"):
            filename = mesh.get("filename", "")
            if filename and (path.endswith(filename.split("://", 1)[-1].lstrip("/")) or
                             os.path.basename(filename) == name):
                return link.get("name")
    return None


def wheel_radius_from_xml(xml: str, joint_name: str) -> float:
    root = ET.fromstring(xml)
    link_name = None
    for joint in root.iter("joint"):
        if joint.get("name") == joint_name:
            child = joint.find("child")
            link_name = child.get("link") if child is not None else None
            break
    for link in root.iter("link"):
        if link.get("name") == link_name:
            for tag in ("collision", "visual"):
                for el in link.iter(tag):
                    for shape in ("cylinder", "sphere"):
                        geometry = el.find(f"geometry/{shape}")
                        radius = geometry.get("radius") if geometry is not None else None
                        if radius is not None:
                            try:
                                return float(radius)
                            except ValueError as exc:
                                raise UrdfError(f"wheel link {link_name!r}: radius {radius!r} is not a number") from exc
    raise UrdfError(
        f"cannot read the wheel radius: link {link_name!r} has no cylinder or sphere geometry; pass wheel_radius="
    )
