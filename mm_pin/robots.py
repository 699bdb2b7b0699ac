"""Preset robots from example-robot-data: TIAGo, and fixed-base arms on the paper's platform.

Each preset is data (:class:`Preset`): where its description is, which joints are the
wheels and the arm, what is locked, the reference point, the home posture and a
Simulation-I-like scenario (a straight 3-D line of the end point in the world while P_r
follows it, and a push). ``mm-pin robots`` lists them.

The descriptions come from the ``example-robot-data`` package (PyPI
``example-robot-data-loaders``, which brings the data); its ``robots`` folder and the share
folder above it are where ``package://`` mesh paths are resolved.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from .description import example_robot_data_dirs, lock_joints, reduce_geometry
from .errors import NameNotFound, UrdfError
from .params import PaperParams
from .urdf import arm_mount_height, build_urdf, check_inertials

if TYPE_CHECKING:
    from .model import MobileManipulator

__all__ = [
    "Preset",
    "ArmPreset",
    "PRESETS",
    "ARMS",
    "build_example",
    "build_arm_on_platform",
    "preset_names",
    "preset_spec",
    "arm_of",
    "example_robot_data_dirs",
]

#: Suffix of the names of arms mounted on the paper's platform (``"panda-on-platform"``).
ON_PLATFORM = "-on-platform"


@dataclass(frozen=True)
class ArmPreset:
    """A fixed-base arm from example-robot-data, to mount on the paper's platform, and its scenario.

    Attributes:
        name: The arm's name (``MobileManipulator.paper_platform_with_arm(name)``).
        description: One line for ``mm-pin robots``.
        urdf: The URDF's path inside example-robot-data's ``robots`` folder.
        arm_joints: The controlled joints, base first (the others, e.g. fingers, are locked).
        end_frame: The end point.
        home: The home posture ``{joint: value}`` (initial state of the scenario).
        reference_point: P_r in the platform frame relative to P0 [m].
        line_start: The scenario's task line at ``t = 0`` (world x, y, z) [m].
        line_velocity: Its velocity [m/s].
        force: The scenario's push ``[Fv_x, Fv_y, Fr_x, Fr_y, Fr_z]`` for ``1 < t < 2`` s [N].
    """

    name: str
    description: str
    urdf: str
    arm_joints: tuple[str, ...]
    end_frame: str
    home: dict[str, float]
    reference_point: tuple[float, float]
    line_start: tuple[float, float, float]
    line_velocity: tuple[float, float, float]
    force: tuple[float, ...]


@dataclass(frozen=True)
class Preset(ArmPreset):
    """A whole mobile manipulator described by one example-robot-data URDF (its own platform).

    Attributes (beyond :class:`ArmPreset`'s):
        wheel_joints: Right and left wheel joints.
        locked: Joints locked at a value [rad or m]; every other joint that is neither a
            wheel nor an arm joint is locked at its neutral position.
    """

    wheel_joints: tuple[str, str] = ("wheel_right_joint", "wheel_left_joint")
    locked: dict[str, float] = field(default_factory=dict)


PRESETS: dict[str, Preset] = {
    "tiago": Preset(
        name="tiago",
        description="PAL TIAGo without hand: torso lift + 7-joint arm (redundant), head locked",
        urdf="tiago_description/robots/tiago_no_hand.urdf",
        wheel_joints=("wheel_right_joint", "wheel_left_joint"),
        arm_joints=("torso_lift_joint", *(f"arm_{k}_joint" for k in range(1, 8))),
        end_frame="arm_tool_link",
        locked={"head_1_joint": 0.0, "head_2_joint": 0.0},
        home={"torso_lift_joint": 0.15, "arm_1_joint": 1.6, "arm_2_joint": 0.3, "arm_3_joint": -1.6,
              "arm_4_joint": 1.6, "arm_5_joint": 0.0, "arm_6_joint": 0.5, "arm_7_joint": 0.0},
        reference_point=(0.5, 0.4),
        line_start=(0.6, 0.3, 0.9),
        line_velocity=(0.25, 0.25, 0.0),
        force=(40.0, 40.0, 10.0, 10.0, 10.0),
    ),
}

ARMS: dict[str, ArmPreset] = {
    "panda": ArmPreset(
        name="panda",
        description="Franka Emika Panda (7 joints, redundant; fingers locked)",
        urdf="panda_description/urdf/panda.urdf",
        arm_joints=tuple(f"panda_joint{k}" for k in range(1, 8)),
        end_frame="panda_hand_tcp",
        home={"panda_joint2": -0.3, "panda_joint4": -2.2, "panda_joint6": 1.9, "panda_joint7": 0.785},
        reference_point=(0.47, 0.0),
        line_start=(0.55, -0.1, 0.5),
        line_velocity=(0.5, 0.5, 0.0),
        force=(100.0, 100.0, 20.0, 20.0, 20.0),
    ),
    "ur5": ArmPreset(
        name="ur5",
        description="Universal Robots UR5 (6 joints, redundant for the 3-D end point)",
        urdf="ur_description/urdf/ur5_robot.urdf",
        arm_joints=("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
                    "wrist_3_joint"),
        end_frame="tool0",
        home={"shoulder_lift_joint": -1.2, "elbow_joint": 1.6, "wrist_1_joint": -1.9, "wrist_2_joint": -1.57},
        reference_point=(0.6, 0.1),
        line_start=(0.7, 0.0, 0.45),
        line_velocity=(0.5, 0.5, 0.0),
        force=(100.0, 100.0, 20.0, 20.0, 20.0),
    ),
    "kinova": ArmPreset(
        name="kinova",
        description="Kinova Jaco j2s6s200 (6 joints; fingers locked)",
        urdf="kinova_description/robots/kinova.urdf",
        arm_joints=tuple(f"j2s6s200_joint_{k}" for k in range(1, 7)),
        end_frame="j2s6s200_end_effector",
        home={"j2s6s200_joint_1": -1.5708, "j2s6s200_joint_2": 3.6, "j2s6s200_joint_3": 1.0,
              "j2s6s200_joint_5": 1.0},
        reference_point=(0.47, 0.0),
        line_start=(0.55, -0.1, 0.7),
        line_velocity=(0.5, 0.5, 0.0),
        force=(100.0, 100.0, 20.0, 20.0, 20.0),
    ),
}


def _urdf_path(subpath: str) -> str:
    robots = example_robot_data_dirs()[0]
    path = os.path.join(robots, subpath)
    if not os.path.isfile(path):
        raise UrdfError(f"example-robot-data has no {subpath} (looked in {robots})")
    return path


def preset_names() -> list[str]:
    """Every name ``mm-pin simulate --robot`` takes: ``paper``, the presets, ``<arm>-on-platform``."""
    return ["paper", *PRESETS, *(f"{a}{ON_PLATFORM}" for a in ARMS)]


def arm_of(name: str) -> str | None:
    """The arm of a ``"<arm>-on-platform"`` name, or ``None``."""
    arm = name[: -len(ON_PLATFORM)] if name.endswith(ON_PLATFORM) else None
    return arm if arm in ARMS else None


def preset_spec(name: str) -> Preset | ArmPreset:
    """The data of a preset (``"tiago"``) or of an arm on the platform (``"panda-on-platform"``).

    Raises:
        NameNotFound: no such preset (the message lists them).
    """
    if name in PRESETS:
        return PRESETS[name]
    arm = arm_of(name)
    if arm is None:
        raise NameNotFound("preset", name, preset_names()[1:])
    return ARMS[arm]


def build_example(cls: Any, name: str = "tiago", *, orientation: bool = False) -> MobileManipulator:
    """The preset ``name`` of :data:`PRESETS`, built with ``cls.from_urdf`` (see
    :meth:`MobileManipulator.example`).

    Raises:
        NameNotFound: no such preset (the message lists them).
    """
    if name not in PRESETS:
        raise NameNotFound("preset", name, list(PRESETS))
    p = PRESETS[name]
    robot = cls.from_urdf(
        _urdf_path(p.urdf), wheel_joints=p.wheel_joints, arm_joints=p.arm_joints, end_frame=p.end_frame,
        reference_point=p.reference_point, locked=p.locked, package_dirs=example_robot_data_dirs(), home=p.home,
        orientation=orientation,
    )
    robot.preset = name
    robot.source = {"kind": "preset", "name": name, "orientation": bool(orientation)}
    return robot


def _unique_names(arm: pin.Model, taken: set[str], prefix: str) -> None:
    """Prefix the arm's frame and joint names that clash with the platform's (in place)."""
    for i in range(1, len(arm.frames)):
        frame = arm.frames[i]
        if frame.name in taken:
            frame.name = prefix + frame.name
            arm.frames[i] = frame
    for j in range(1, arm.njoints):
        if arm.names[j] in taken:
            arm.names[j] = prefix + arm.names[j]


def build_arm_on_platform(cls: Any, arm: str = "panda", params: PaperParams | None = None, *,
                          orientation: bool = False) -> MobileManipulator:
    """An example-robot-data arm mounted on the paper's platform, a ``cls`` (see
    :meth:`MobileManipulator.paper_platform_with_arm`).

    The platform is the paper's (Table I, without its 2R arm) from
    :func:`mm_pin.urdf.build_urdf` ``(arm=False)``; the arm's base link is fixed at
    ``(xb, yb)`` on the deck, at :func:`mm_pin.urdf.arm_mount_height`, with
    ``pin.appendModel``. Frame and joint names of the arm that clash with the platform's are
    prefixed with ``"<arm>_"``. Joints of the arm that are not in its preset (fingers) are
    locked at their neutral positions.

    Raises:
        NameNotFound: unknown arm (the message lists them).
    """
    if arm not in ARMS:
        raise NameNotFound("arm", arm, list(ARMS))
    spec = ARMS[arm]
    p = params if params is not None else PaperParams()
    dirs = example_robot_data_dirs()
    arm_path = _urdf_path(spec.urdf)
    with open(arm_path, encoding="utf-8") as fh:
        arm_xml = fh.read()
    check_inertials(arm_xml)
    platform_xml = build_urdf(p, arm=False)
    platform = pin.buildModelFromXML(platform_xml, pin.JointModelPlanar(), "root_joint")
    arm_model = pin.buildModelFromXML(arm_xml)
    _unique_names(arm_model, {f.name for f in platform.frames} | set(platform.names), f"{arm}_")
    mount = pin.SE3(np.eye(3), np.array([p.xb, p.yb, arm_mount_height(p)]))
    fid = platform.getFrameId("platform")

    def compose(with_geometry: bool) -> tuple[pin.Model, pin.GeometryModel | None]:
        if not with_geometry:
            return pin.appendModel(platform, arm_model, fid, mount), None
        try:
            g_platform = pin.buildGeomFromUrdfString(platform, platform_xml, pin.GeometryType.VISUAL)
            g_arm = pin.buildGeomFromUrdfString(arm_model, arm_xml, pin.GeometryType.VISUAL, package_dirs=dirs)
        except (RuntimeError, ValueError) as exc:
            raise UrdfError(f"cannot load the visual geometry of {arm!r}: {exc} (package_dirs: {dirs})") from exc
        return pin.appendModel(platform, arm_model, g_platform, g_arm, fid, mount)

    full, _ = compose(False)
    wheels = ("wheel_right_joint", "wheel_left_joint")
    model, locked, lock_ids, q_ref = lock_joints(full, wheels, spec.arm_joints, None)  # fingers at neutral

    def visuals(robot: Any, placeholders: bool = False) -> pin.GeometryModel:  # example-robot-data has every mesh
        composed, geom = compose(True)
        assert geom is not None
        return reduce_geometry(composed, geom, lock_ids, q_ref)

    robot = cls(
        model,
        wheel_joints=wheels,
        arm_joints=spec.arm_joints,
        end_frame=spec.end_frame,
        wheel_radius=p.r,
        p0_frame="P0",
        reference_point=spec.reference_point,
        params=p,
        package_dirs=dirs,
        locked=locked,
        visual_factory=visuals,
        preset=f"{arm}{ON_PLATFORM}",
        source={"kind": "arm-on-platform", "arm": arm, "params": p.as_dict(), "orientation": bool(orientation)},
        orientation=orientation,
    )
    robot.set_home(robot.coordinates_from_names(spec.home))
    return robot
