"""The closed loop on MuJoCo: the decoupling law against contact physics, where wheels can slip.

Every other plant of :mod:`mm_pin` is the ideal nonholonomic model ``P zeta_dot = xi + Q tau + D w``:
its wheels cannot slip. Here the plant is a MuJoCo model written from the same Pinocchio model:

- a free-floating platform (MuJoCo ``free`` joint) on a floor plane, with gravity;
- each wheel a body on a hinge, touching the floor through a **sphere** of the wheel's radius
  (a point contact below the wheel centre, like the thin disc the nonholonomic model assumes; a
  wide cylinder would touch along its width and scrub when the platform turns), with Coulomb
  friction ``mu`` on an elliptic cone (``condim=3``: sliding friction, no torsional or rolling
  friction);
- two frictionless caster spheres, ahead of and behind the axle, that keep the platform level;
- the arm's bodies, joints and motors; every body's mass, centre of mass and inertia written
  from the Pinocchio model (:func:`mass_properties` checks them body by body);
- the disturbance applied as forces at P0 and at the end point (``mj_applyFT``), not at the
  bodies' centres of mass.

:func:`simulate_mujoco` drives that plant with the project's controller, sampled at a fixed rate
(1 kHz by default, zero-order hold), reading the MuJoCo state mapped to the paper's coordinates
and ``zeta``; the result holds the usual columns and, per wheel, the slip velocity of the contact
point (longitudinal and lateral), the normal force and the friction force.

MuJoCo is an optional dependency: ``pip install 'mm_pin[mujoco]'``.
"""

from __future__ import annotations

import logging
import math
import time
import xml.etree.ElementTree as ET
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
import pinocchio as pin

from .control import DecouplingController
from .description import joint_motion
from .disturbance import Disturbance, Pulse
from .errors import InputError, MissingDependency, MmPinError, SingularityError
from .imperfections import torque_limits
from .kernel import closed_loop, run_backend, workspaces
from .model import MobileManipulator
from .observer import DiscreteMomentumObserver, MomentumObserver, check_sampling, force_estimate
from .qp import make_controller
from .scenario import CASES, scenario_for, simulation_one, summarize
from .simulate import (
    CONTACT_KEYS,
    STATUS_COMPLETED,
    STATUS_INTERRUPTED,
    STATUS_SINGULAR,
    STATUS_SOLVER_FAILED,
    SimulationResult,
    check_result_size,
    disturbance_pair,
)
from .trajectory import Line
from .vectors import as_vector, positive_number, real_number

__all__ = ["ContactSettings", "MujocoPlant", "build_mujoco", "mass_properties", "simulate_mujoco",
           "simulation_one_mujoco", "summarize_mujoco", "run_case", "slipped", "minimum_friction", "slip_force",
           "STATUS_UNSTABLE", "CONTACT_KEYS", "DEFAULT_FRICTION", "SLIP_SPEED", "MujocoCost", "estimate_mujoco_steps",
           "announce_mujoco_run", "MUJOCO_STEP_SECONDS", "CONTROL_SAMPLE_SECONDS"]

_log = logging.getLogger("mm_pin")

#: The run ended because the platform left its wheels (tipped, lifted off) or MuJoCo's state blew up.
STATUS_UNSTABLE = "unstable"
#: Friction coefficient of wheel on floor when none is given (rubber on a dry hard floor).
DEFAULT_FRICTION = 1.0
#: A wheel slips when its contact point slides faster than this [m/s]. Soft contacts creep a little
#: even when they grip: the creep measured along Simulation I is stated in docs/mujoco.md.
SLIP_SPEED = 0.01
#: Largest roll or pitch of the platform [rad] before a run ends as ``unstable`` (tipping).
MAX_TILT = 0.3
#: Largest joint rate [rad/s, m/s] before a run ends as ``unstable``: a wheel of 7.5 cm radius at
#: 1000 rad/s would run at 75 m/s; beyond it the motion has diverged (huge torques near a singularity).
MAX_JOINT_RATE = 1000.0


def _mujoco() -> Any:
    try:
        import mujoco
    except ImportError as exc:
        raise MissingDependency("the MuJoCo plant needs MuJoCo: pip install 'mm_pin[mujoco]' "
                                "(or pip install mujoco)") from exc
    return mujoco


@dataclass(frozen=True)
class ContactSettings:
    """How the MuJoCo plant touches the floor, and how it is integrated.

    Attributes:
        friction: Coulomb friction coefficient ``mu`` of wheel on floor.
        timestep: MuJoCo's time step [s]; the control period must be a whole number of steps.
        cone: ``"elliptic"`` (friction force within a circle of radius ``mu N``) or
            ``"pyramidal"`` (MuJoCo's default, a four-sided approximation).
        wheel_solref: MuJoCo ``solref`` ``(time constant [s], damping ratio)`` of the wheels' contacts.
        caster_solref: The same for the casters; softer than the wheels' so that the casters' share
            of the weight is set by the geometry and this softness, not left to the solver.
        caster_offset: Distance of the front and back casters from the axle [m] (default
            ``1.2 b``, the half track times 1.2).
        caster_radius: Radius of the caster spheres [m].
        wheel_shape: ``"sphere"`` (a point contact) or ``"cylinder"`` (the wheel's width, scrubbing).
        wheel_width: Width of a cylinder wheel [m].
        settle: Time [s] the robot rests on its contacts, torques off, before ``t = 0``.
        iterations: MuJoCo solver iterations per step; ``tolerance``: its tolerance.
    """

    friction: float = DEFAULT_FRICTION
    timestep: float = 5e-4
    cone: str = "elliptic"
    wheel_solref: tuple[float, float] = (0.002, 1.0)
    caster_solref: tuple[float, float] = (0.02, 1.0)
    caster_offset: float | None = None
    caster_radius: float = 0.02
    wheel_shape: str = "sphere"
    wheel_width: float = 0.04
    settle: float = 0.5
    iterations: int = 100
    tolerance: float = 1e-10
    impratio: float = 1.0
    noslip_iterations: int = 0

    def __post_init__(self) -> None:
        positive_number("friction", self.friction, "")
        if self.friction > 100:
            raise InputError(f"friction={self.friction} is not a friction coefficient (0 < mu <= 100)")
        positive_number("timestep", self.timestep, "s")
        if self.timestep > 0.01:
            raise InputError(f"timestep={self.timestep} s is too long for contact dynamics (at most 0.01 s)")
        if self.cone not in ("elliptic", "pyramidal"):
            raise InputError(f"cone must be 'elliptic' or 'pyramidal', got {self.cone!r}")
        if self.wheel_shape not in ("sphere", "cylinder"):
            raise InputError(f"wheel_shape must be 'sphere' or 'cylinder', got {self.wheel_shape!r}")
        for name in ("wheel_solref", "caster_solref"):
            value = as_vector(name, getattr(self, name), 2)
            if not np.all(value > 0):
                raise InputError(f"{name} must be (time constant > 0 s, damping ratio > 0), got {value.tolist()}")
        if self.caster_offset is not None:
            positive_number("caster_offset", self.caster_offset, "m")
        positive_number("caster_radius", self.caster_radius, "m")
        positive_number("wheel_width", self.wheel_width, "m")
        if not 0 <= real_number(self.settle) <= 10:
            raise InputError(f"settle must be a number between 0 and 10 s, got {self.settle!r}")
        for name, low in (("iterations", 1), ("noslip_iterations", 0)):
            value = getattr(self, name)
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < low:
                raise InputError(f"{name} must be a whole number >= {low}, got {value!r}")
        positive_number("tolerance", self.tolerance, "")
        positive_number("impratio", self.impratio, "")


@dataclass
class MujocoPlant:
    """A MuJoCo model of a :class:`MobileManipulator` and the maps between the two.

    Attributes:
        robot: The robot it was written from.
        settings: Its :class:`ContactSettings`.
        xml: The MJCF text (save it to look at the model in MuJoCo's viewer).
        model: The compiled ``mujoco.MjModel``.
        bodies: MuJoCo body id of each Pinocchio joint (its moving body), by Pinocchio joint id.
        qpos, dof: MuJoCo ``qpos`` and ``dof`` address of each ``zeta`` entry's joint.
        wheel_geoms: The right and left wheels' contact geoms.
        end_body, end_offset: The end point, as a body and a point in its frame.
        p0_offset: P0 in the platform body's frame.
    """

    robot: MobileManipulator
    settings: ContactSettings
    xml: str
    model: Any
    bodies: dict[int, int]
    qpos: np.ndarray
    dof: np.ndarray
    wheel_geoms: tuple[int, int]
    end_body: int
    end_offset: np.ndarray
    p0_offset: np.ndarray

    def describe(self) -> dict[str, Any]:
        """The settings, for result metadata."""
        return {"plant": "mujoco", **asdict(self.settings),
                "caster_offset": self.caster_offset}

    @property
    def caster_offset(self) -> float:
        s = self.settings
        return float(s.caster_offset if s.caster_offset is not None else 1.2 * self.robot.b)


def _num(values: Sequence[float] | np.ndarray) -> str:
    """Numbers for MJCF, exactly (the shortest repr of each double)."""
    return " ".join(repr(float(v)) for v in np.ravel(values))


def _quat(rotation: np.ndarray) -> np.ndarray:
    """``(w, x, y, z)`` of a rotation matrix."""
    q = pin.Quaternion(np.asarray(rotation))
    return np.array([q.w, q.x, q.y, q.z])


def _link_of(model: pin.Model, joint: int) -> str | None:
    """The name of the link that ``joint`` moves (the body frame right after the joint's own frame)."""
    for frame in model.frames:
        if (frame.type == pin.FrameType.BODY and frame.parentJoint == joint
                and model.frames[frame.parentFrame].type != pin.FrameType.BODY):
            return str(frame.name)
    return None


def _inertial(body: ET.Element, model: pin.Model, joint: int, name: str) -> None:
    inertia = model.inertias[joint]
    mass = float(inertia.mass)
    if not mass > 0:
        link = _link_of(model, joint)
        which = f"{name!r} (link {link!r})" if link is not None else repr(name)
        raise InputError(f"MuJoCo needs a positive mass for every moving body; {which} has {mass} kg "
                         "(give the link a mass, or lock its joint)")
    inert = np.asarray(inertia.inertia)
    ET.SubElement(body, "inertial", pos=_num(inertia.lever), mass=repr(mass),
                  fullinertia=_num([inert[0, 0], inert[1, 1], inert[2, 2], inert[0, 1], inert[0, 2], inert[1, 2]]))


def build_mujoco(robot: MobileManipulator, settings: ContactSettings | None = None,
                 **overrides: Any) -> MujocoPlant:
    """Write and compile the MuJoCo model of ``robot`` (see the module's docstring).

    Args:
        robot: The robot (its Pinocchio model, with locked joints already merged).
        settings: Contact and integration settings (default :class:`ContactSettings`).
        **overrides: Fields of ``settings`` to change (``friction=0.5``...).

    Raises:
        MissingDependency: MuJoCo is not installed.
        InputError: a bad setting, or a moving body without mass.
    """
    mujoco = _mujoco()
    if not isinstance(robot, MobileManipulator):
        raise InputError(f"robot must be a MobileManipulator, got {robot!r}")
    settings = settings if settings is not None else ContactSettings()
    if not isinstance(settings, ContactSettings):
        raise InputError(f"settings must be a ContactSettings, got {settings!r}")
    try:
        settings = replace(settings, **overrides) if overrides else settings
    except TypeError as exc:
        raise InputError(f"unknown contact setting: {exc}") from exc
    model = robot.model
    root = robot.root_joint
    p0 = np.array([robot.p0_offset[0], robot.p0_offset[1], robot.p0_height])
    caster_offset = float(settings.caster_offset if settings.caster_offset is not None else 1.2 * robot.b)

    mj = ET.Element("mujoco", model=f"mm_pin {robot.describe().get('preset') or 'robot'}")
    ET.SubElement(mj, "compiler", angle="radian", inertiafromgeom="false", autolimits="true")
    ET.SubElement(mj, "option", timestep=repr(float(settings.timestep)), gravity="0 0 -9.81",
                  cone=settings.cone, integrator="implicitfast", iterations=str(settings.iterations),
                  tolerance=repr(float(settings.tolerance)), solver="Newton",
                  impratio=repr(float(settings.impratio)), noslip_iterations=str(settings.noslip_iterations))
    world = ET.SubElement(mj, "worldbody")
    ET.SubElement(world, "geom", name="floor", type="plane", size="0 0 1", contype="1", conaffinity="0",
                  friction=_num([settings.friction, 0, 0]), condim="3", rgba="0.8 0.8 0.8 1")

    wheel_ids = {robot.joint_ids[0]: "right", robot.joint_ids[1]: "left"}
    body_of: dict[int, ET.Element] = {}
    # The platform: Pinocchio's root body (every link fixed to it merged in), free in MuJoCo.
    platform = ET.SubElement(world, "body", name="platform", pos=_num(-p0))
    ET.SubElement(platform, "freejoint", name="platform")
    _inertial(platform, model, root, "platform")
    body_of[root] = platform
    ET.SubElement(platform, "site", name="P0", pos=_num(p0), size="0.01")
    for side, x in (("front", caster_offset), ("back", -caster_offset)):
        ET.SubElement(platform, "geom", name=f"caster_{side}", type="sphere", size=repr(settings.caster_radius),
                      pos=_num(p0 + [x, 0.0, settings.caster_radius]), contype="0", conaffinity="1", condim="1",
                      priority="1", friction="0 0 0", solref=_num(settings.caster_solref), rgba="0.3 0.3 0.3 1")
    ET.SubElement(platform, "geom", name="platform_shape", type="box", contype="0", conaffinity="0",
                  size=_num([caster_offset, 0.8 * robot.b, 0.02]), pos=_num(p0 + [0.0, 0.0, robot.r]),
                  rgba="0.2 0.4 0.8 0.5")
    for j in range(1, model.njoints):
        if j == root:
            continue
        parent = body_of.get(int(model.parents[j]))
        if parent is None:
            raise InputError(f"joint {model.names[j]!r} hangs from a joint the MuJoCo model has not written")
        placement = model.jointPlacements[j]
        body = ET.SubElement(parent, "body", name=model.names[j], pos=_num(placement.translation),
                             quat=_num(_quat(placement.rotation)))
        body_of[j] = body
        axis, prismatic = joint_motion(model, j)
        ET.SubElement(body, "joint", name=model.names[j], type="slide" if prismatic else "hinge", axis=_num(axis),
                      damping="0", armature="0", frictionloss="0")
        _inertial(body, model, j, model.names[j])
        if j in wheel_ids:
            common = dict(contype="0", conaffinity="1", condim="3", priority="1",
                          friction=_num([settings.friction, 0, 0]), solref=_num(settings.wheel_solref),
                          rgba="0.1 0.1 0.1 1")
            if settings.wheel_shape == "sphere":
                shape = {"type": "sphere", "size": repr(robot.r)}
            else:  # a cylinder along the wheel's axis
                shape = {"type": "cylinder", "size": _num([robot.r, 0.5 * settings.wheel_width]),
                         "quat": _num(_quat(_frame_with_z(axis / np.linalg.norm(axis))))}
            ET.SubElement(body, "geom", attrib={"name": f"wheel_{wheel_ids[j]}", **shape, **common})
    end_frame = model.frames[robot.frame_end]
    end_joint = int(end_frame.parentJoint)
    ET.SubElement(body_of[end_joint], "site", name="end_point", pos=_num(end_frame.placement.translation),
                  size="0.01")
    # Arm links drawn as capsules from each joint to its child (visual only, no contact, no mass).
    for j, body in body_of.items():
        if j == root or j in wheel_ids:
            continue
        children = [int(k) for k in range(1, model.njoints) if model.parents[k] == j]
        ends = [np.asarray(model.jointPlacements[k].translation) for k in children]
        if j == end_joint:
            ends.append(np.asarray(end_frame.placement.translation))
        for k, tip in enumerate(ends):
            if np.linalg.norm(tip) > 1e-6:
                ET.SubElement(body, "geom", name=f"{model.names[j]}_link{k}", type="capsule", size="0.02",
                              fromto=_num([0, 0, 0, *tip]), contype="0", conaffinity="0", rgba="0.9 0.5 0.1 1")
    actuators = ET.SubElement(mj, "actuator")
    names = robot.wheel_joints + robot.arm_joints
    for name, sign in zip(names, robot.signs, strict=True):
        ET.SubElement(actuators, "motor", name=f"tau_{name}", joint=name, gear=repr(float(sign)))
    xml = ET.tostring(mj, encoding="unicode")
    try:
        compiled = mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        raise InputError(f"MuJoCo cannot compile the model of this robot: {exc}") from exc

    def mj_id(kind: Any, name: str) -> int:
        return int(mujoco.mj_name2id(compiled, kind, name))

    bodies = {j: mj_id(mujoco.mjtObj.mjOBJ_BODY, "platform" if j == root else model.names[j]) for j in body_of}
    jids = [mj_id(mujoco.mjtObj.mjOBJ_JOINT, n) for n in names]
    return MujocoPlant(
        robot=robot, settings=settings, xml=xml, model=compiled, bodies=bodies,
        qpos=np.array([compiled.jnt_qposadr[k] for k in jids]), dof=np.array([compiled.jnt_dofadr[k] for k in jids]),
        wheel_geoms=(mj_id(mujoco.mjtObj.mjOBJ_GEOM, "wheel_right"), mj_id(mujoco.mjtObj.mjOBJ_GEOM, "wheel_left")),
        end_body=bodies[end_joint], end_offset=np.asarray(end_frame.placement.translation, dtype=float).copy(),
        p0_offset=p0,
    )


def _frame_with_z(z: np.ndarray) -> np.ndarray:
    """A rotation whose third column is the unit vector ``z``."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack((x, np.cross(z, x), z))


def mass_properties(plant: MujocoPlant) -> list[dict[str, Any]]:
    """Per moving body: its mass, centre of mass and inertia (about the centre of mass, in the
    body's frame) in MuJoCo and in Pinocchio, as the compiled model holds them."""
    mujoco = _mujoco()
    model, mj = plant.robot.model, plant.model
    out = []
    for j, b in plant.bodies.items():
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, mj.body_iquat[b])
        R = rot.reshape(3, 3)
        inertia = model.inertias[j]
        out.append({
            "joint": model.names[j],
            "body": mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_BODY, b),
            "mass": (float(mj.body_mass[b]), float(inertia.mass)),
            "com": (np.array(mj.body_ipos[b]), np.asarray(inertia.lever).copy()),
            "inertia": (R @ np.diag(mj.body_inertia[b]) @ R.T, np.asarray(inertia.inertia).copy()),
        })
    return out


# ---------------------------------------------------------------------------------------------- state maps
class _State:
    """Reads the MuJoCo state as the paper's coordinates and ``zeta``, and the contacts."""

    def __init__(self, plant: MujocoPlant, data: Any) -> None:
        self.plant, self.data = plant, data
        self.mujoco = _mujoco()
        robot = plant.robot
        self.signs = robot.signs
        self.nc, self.nz = robot.n_coordinates, robot.nzeta
        self.platform = plant.bodies[robot.root_joint]
        self.phi = 0.0
        self.jac = np.zeros((3, plant.model.nv))
        self.jacr = np.zeros((3, plant.model.nv))
        self.force6 = np.zeros(6)

    def rotation(self) -> np.ndarray:
        return np.asarray(self.data.xmat[self.platform]).reshape(3, 3)

    def p0(self) -> np.ndarray:
        return np.asarray(self.data.xpos[self.platform]) + self.rotation() @ self.plant.p0_offset

    def end_point(self) -> np.ndarray:
        b = self.plant.end_body
        return np.asarray(self.data.xpos[b]) + np.asarray(self.data.xmat[b]).reshape(3, 3) @ self.plant.end_offset

    def tilt(self) -> float:
        """Angle between the platform's z axis and the vertical [rad]."""
        return float(math.acos(min(1.0, max(-1.0, self.rotation()[2, 2]))))

    def coordinates(self) -> np.ndarray:
        R = self.rotation()
        yaw = math.atan2(R[1, 0], R[0, 0])
        self.phi += math.remainder(yaw - self.phi, 2 * math.pi)  # continuous, never wrapped
        out = np.empty(self.nc)
        out[:2] = self.p0()[:2]
        out[2] = self.phi
        out[3:] = self.signs * self.data.qpos[self.plant.qpos]
        return out

    def zeta(self) -> np.ndarray:
        return np.asarray(self.signs * self.data.qvel[self.plant.dof])

    def contacts(self) -> np.ndarray:
        """Per wheel (right, left): ``CONTACT_KEYS`` values; a wheel off the floor has zero forces and
        the slip of its lowest point."""
        mujoco, data, model = self.mujoco, self.data, self.plant.model
        R = self.rotation()
        forward = np.array([R[0, 0], R[1, 0], 0.0])
        forward /= np.linalg.norm(forward)
        lateral = np.array([-forward[1], forward[0], 0.0])
        values = np.zeros((2, len(CONTACT_KEYS)))
        points: list[np.ndarray | None] = [None, None]
        for i in range(data.ncon):
            con = data.contact[i]
            for w, geom in enumerate(self.plant.wheel_geoms):
                if geom not in (con.geom1, con.geom2):
                    continue
                mujoco.mj_contactForce(model, data, i, self.force6)
                frame = np.asarray(con.frame).reshape(3, 3)
                sign = 1.0 if con.geom2 == geom else -1.0  # MuJoCo's force acts on geom2
                f = sign * (self.force6[0] * frame[0] + self.force6[1] * frame[1] + self.force6[2] * frame[2])
                values[w, 2] += abs(self.force6[0])
                values[w, 3] += f @ forward
                values[w, 4] += f @ lateral
                points[w] = np.array(con.pos)
        for w, geom in enumerate(self.plant.wheel_geoms):
            body = int(model.geom_bodyid[geom])
            point = points[w]
            if point is None:
                point = np.asarray(data.xpos[body]) - np.array([0.0, 0.0, self.plant.robot.r])
            mujoco.mj_jac(model, data, self.jac, self.jacr, point, body)
            v = self.jac @ data.qvel
            values[w, 0], values[w, 1] = v @ forward, v @ lateral
        return values


# ---------------------------------------------------------------------------------------------- the runner
def simulate_mujoco(
    plant: MujocoPlant,
    controller: DecouplingController,
    *,
    disturbance: Disturbance | None = None,
    measured: Disturbance | None = None,
    initial_coordinates: np.ndarray | Sequence[float] | None = None,
    duration: float = 6.0,
    dt: float = 0.01,
    control_rate: float = 1000.0,
    progress: Callable[[float, float], None] | None = None,
    metadata: dict[str, Any] | None = None,
    torque_limit: float | Sequence[float] | None = None,
    announce: bool = True,
    backend: str = "auto",
) -> SimulationResult:
    """Run the closed loop on the MuJoCo plant from ``t = 0`` to ``duration``.

    The robot first rests on its contacts for ``settings.settle`` seconds with its torques off.
    Then, at ``t_k = k / control_rate``, the controller reads the MuJoCo state as the paper's
    coordinates (P0's world x, y and the platform's heading from its pose, the joint angles)
    and ``zeta`` (the joint rates), and its torque is held until the next sample. The true
    disturbance acts at P0 and at the end point at every MuJoCo step.

    Args:
        plant: From :func:`build_mujoco`.
        controller: The decoupling controller; its robot is the model it uses (it may differ
            from the robot the plant was written from only in inertias).
        disturbance, measured: The true force and the one the controller sees (default: the same).
        initial_coordinates: ``[x0, y0, phi, theta_r, theta_l, q_1 ... q_n]`` (default: home).
        duration: Length of the run [s].
        dt: Sampling interval of the result [s] (a whole number of control periods).
        control_rate: Controller samples per second.
        progress: Called as ``progress(t, duration)`` at each recorded sample.
        metadata: Extra entries for the result's metadata.
        torque_limit: Per-input limit [N m] (a number for all, or one each): the motors' torque is
            clipped; ``result.clipped_fraction`` tells how often, per input, over the control samples.
        announce: Announce a run estimated to take more than a minute before its first step
            (:func:`announce_mujoco_run`); :func:`simulation_one_mujoco` announces its cases at once.
        backend: Where the law is computed: ``"auto"`` (the compiled kernel where it covers the
            controller), ``"reference"`` (Pinocchio) or ``"fast"`` (:func:`mm_pin.simulate.simulate`).

    Returns:
        A :class:`~mm_pin.simulate.SimulationResult` with ``contact`` filled. Status
        ``completed``, ``singular`` (the controller's ``Phi``), ``unstable`` (the platform tilted
        beyond :data:`MAX_TILT`, a joint turned faster than :data:`MAX_JOINT_RATE`, or MuJoCo's
        state was not finite or MuJoCo reset it) or
        ``interrupted``; the samples before the stop are kept.
    """
    mujoco = _mujoco()
    if not isinstance(plant, MujocoPlant):
        raise InputError(f"plant must be a MujocoPlant (mm_pin.mujoco_plant.build_mujoco), got {plant!r}")
    if not isinstance(controller, DecouplingController):
        raise InputError(f"controller must be a DecouplingController, got {controller!r}")
    robot, model = plant.robot, controller.robot
    if model is not robot and (model.names != robot.names or model.nq != robot.nq):
        raise InputError("the controller's robot does not have the plant's joints")
    nc, nz = robot.n_coordinates, robot.nzeta
    coords0 = as_vector("initial_coordinates", robot.home if initial_coordinates is None else initial_coordinates, nc)
    duration = positive_number("duration", duration, "s")
    dt = positive_number("dt", dt, "s")
    control_rate = positive_number("control_rate", control_rate, "1/s")
    period = 1.0 / control_rate
    ts = plant.settings.timestep
    substeps = round(period / ts)
    if substeps < 1 or abs(substeps * ts - period) > 1e-9 * period:
        raise InputError(f"the control period 1/{control_rate:g} s must be a whole number of MuJoCo timesteps "
                         f"({ts:g} s)")
    per_sample = round(dt * control_rate)
    if per_sample < 1 or abs(per_sample / control_rate - dt) > 1e-9 * dt:
        raise InputError(f"dt={dt:g} s must be a whole number of control periods (1/{control_rate:g} s)")
    if dt > duration:
        raise InputError(f"dt={dt} must not exceed duration={duration}")
    n_samples = int(math.floor(duration / dt + 1e-9)) + 1
    n_steps = int(round(duration * control_rate))
    if n_steps * substeps > 1e8:
        raise InputError(f"{duration:g} s at a MuJoCo timestep of {ts:g} s is more than 1e8 steps")
    if announce:
        announce_mujoco_run(estimate_mujoco_steps(duration, plant.settings, control_rate))
    row_bytes = 8 * (2 * (nc + nz) + 3 * robot.n_outputs + 2 * nz + 2 * robot.n_disturbance + 2 * 5 + 4)
    check_result_size(n_samples, n_samples * row_bytes, duration, dt)
    true_w, meas_w = disturbance_pair(robot, disturbance, measured)
    limits = torque_limits(torque_limit, nz)
    controller.reset(coords0)
    # the law on the compiled kernel where it covers the controller (mm_pin.kernel); its plant is MuJoCo
    fast = closed_loop(model, controller, backend, None, observer=False)
    # else the law runs here in Python, on the kernel's terms where it has them (mm_pin.workspace)
    model_work = None
    if fast is None:
        pair = workspaces(model, controller, backend)
        model_work = pair[1] if pair is not None else model.create_workspace()

    mjm = plant.model
    data = mujoco.MjData(mjm)
    _place(plant, data, coords0)
    state = _State(plant, data)
    state.phi = float(coords0[2])
    p0_site = np.zeros(3)
    force = np.zeros(3)
    zero3 = np.zeros(3)
    applied = np.zeros(mjm.nv)
    platform = plant.bodies[robot.root_joint]
    n_p0 = 2
    n_end = robot.n_end

    def push(w: np.ndarray) -> None:
        """The disturbance ``w`` as generalised forces: at P0 and at the end point, in the world frame."""
        applied[:] = 0.0
        if not np.any(w):
            data.qfrc_applied[:] = 0.0
            return
        p0_site[:] = state.p0()
        force[:] = 0.0
        force[:n_p0] = w[:n_p0]
        mujoco.mj_applyFT(mjm, data, force, zero3, p0_site, platform, applied)
        force[:] = 0.0
        force[:n_end] = w[n_p0 : n_p0 + n_end]
        mujoco.mj_applyFT(mjm, data, force, zero3, state.end_point(), plant.end_body, applied)
        data.qfrc_applied[:] = applied

    # Settle on the contacts with the torques off, then put the robot back at the start (x, y, heading,
    # joint angles) with the vertical position, tilt and contact state it settled to.
    data.ctrl[:] = 0.0
    mujoco.mj_forward(mjm, data)
    for _ in range(int(round(plant.settings.settle / ts))):
        mujoco.mj_step(mjm, data)
    height, tilt_quat = float(data.qpos[2]), np.array(data.qpos[3:7])
    _place(plant, data, coords0, height=height, tilt=tilt_quat)
    data.qvel[:] = 0.0
    data.time = 0.0
    mujoco.mj_forward(mjm, data)

    discrete = (DiscreteMomentumObserver(model, controller.disturbance_estimate.K, rate=control_rate)
                if controller.disturbance_estimate is not None else None)
    m, k_w = robot.n_outputs, robot.n_disturbance
    t_grid = np.arange(n_samples) * dt
    rec = {"coords": np.full((n_samples, nc), np.nan), "zeta": np.full((n_samples, nz), np.nan),
           "y": np.full((n_samples, m), np.nan), "yd": np.full((n_samples, m), np.nan),
           "e": np.full((n_samples, m), np.nan), "tau": np.full((n_samples, nz), np.nan),
           "w": np.full((n_samples, k_w), np.nan), "w_measured": np.full((n_samples, k_w), np.nan),
           "contact": np.full((n_samples, 2, len(CONTACT_KEYS)), np.nan), "tilt": np.full(n_samples, np.nan)}
    observer_rec = ({key: np.full((n_samples, size), np.nan) for key, size in (("r", nz), ("Dw", nz),
                                                                               ("w_hat", k_w))}
                    if discrete is not None else None)
    grip = _Grip()
    clipped = np.zeros(nz)
    n_controls = 0
    mujoco_warnings: list[str] = []
    previous_handler = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda text: mujoco_warnings.append(str(text).strip()))  # not on the terminal
    status, message = STATUS_COMPLETED, ""
    n_done = 0
    t_reached = 0.0
    start = time.perf_counter()
    steps = 0
    try:
        for k in range(n_steps + 1):
            t_k = k * period
            coords, zeta = state.coordinates(), state.zeta()
            if not (np.all(np.isfinite(coords)) and np.all(np.isfinite(zeta))):
                status, message = STATUS_UNSTABLE, f"MuJoCo's state is not finite at t={t_k:.6g} s"
                break
            fastest = float(np.max(np.abs(zeta)))
            if fastest > MAX_JOINT_RATE:
                status, message = (STATUS_UNSTABLE, f"a joint turns at {fastest:.3g} rad/s (more than "
                                   f"{MAX_JOINT_RATE:g}) at t={t_k:.6g} s: the motion diverges")
                break
            tilt = state.tilt()
            if tilt > MAX_TILT:
                status, message = (STATUS_UNSTABLE, f"the platform tilted by {tilt:.3g} rad (more than {MAX_TILT} "
                                   f"rad) at t={t_k:.6g} s: it tips over or lifts off its wheels")
                break
            w_meas = meas_w(t_k)
            if fast is not None:
                r = None
                ctrl = fast.control(t_k, coords, zeta, w_meas)
            else:
                assert model_work is not None
                rd, out = model_work.terms(coords, zeta)
                r = discrete.measure(model_work.q, zeta, rd) if discrete is not None else None
                ctrl = controller.step(t_k, coords, zeta, w_meas, rd, out, estimate=r)
            if not np.all(np.isfinite(ctrl.tau)):
                status, message = STATUS_SOLVER_FAILED, f"the controller's torque is not finite at t={t_k:.6g} s"
                break
            tau = ctrl.tau
            if limits is not None:
                clipped += np.abs(tau) > limits
                tau = np.clip(tau, -limits, limits)
            n_controls += 1
            if discrete is not None:
                discrete.apply(tau)
            cvals = state.contacts()
            grip.update(t_k, cvals, plant.settings.friction)
            if k % per_sample == 0:
                i = k // per_sample
                if i < n_samples:
                    rec["coords"][i], rec["zeta"][i] = coords, zeta
                    rec["y"][i], rec["yd"][i], rec["e"][i], rec["tau"][i] = ctrl.y, ctrl.yd, ctrl.e, tau
                    rec["w"][i], rec["w_measured"][i] = true_w(t_k), w_meas
                    rec["contact"][i] = cvals
                    rec["tilt"][i] = tilt
                    if observer_rec is not None and r is not None:
                        observer_rec["r"][i], observer_rec["Dw"][i] = r, rd.D @ true_w(t_k)
                        observer_rec["w_hat"][i] = force_estimate(rd.D, r).w_hat
                    n_done, t_reached = i + 1, t_k
                    if progress is not None:
                        progress(t_k, duration)
            if k == n_steps:
                break
            data.ctrl[:] = tau
            warnings_before = int(data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number)
            for s in range(substeps):
                push(true_w(t_k + (s + 0.5) * ts))  # the force at the middle of each MuJoCo step
                mujoco.mj_step(mjm, data)
                steps += 1
            if int(data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number) > warnings_before:
                said = f" ({mujoco_warnings[-1]})" if mujoco_warnings else ""
                status, message = (STATUS_UNSTABLE, f"MuJoCo's accelerations became unusable near t={t_k:.6g} s "
                                   f"and it reset its state{said}")
                break
    except SingularityError as exc:
        status, message = STATUS_SINGULAR, str(exc)
    except MmPinError as exc:
        status, message = STATUS_SOLVER_FAILED, f"the run stopped near t={t_reached:.6g} s: {exc}"
    except KeyboardInterrupt:
        status, message = STATUS_INTERRUPTED, f"interrupted at t={t_reached:.6g} s"
    finally:
        mujoco.set_mju_user_warning(previous_handler)
    wall = time.perf_counter() - start

    n = n_done
    contact = {key: rec["contact"][:n, :, j].copy() for j, key in enumerate(CONTACT_KEYS)}
    meta: dict[str, Any] = {
        "c": robot.c, "r": robot.r, "b": robot.b, "dt": dt, "duration": duration,
        "method": "mujoco", "rtol": None, "atol": None,
        **{key: value for key, value in controller.describe().items() if key != "cond_limit"},
        "disturbance": repr(true_w), "measured": repr(meas_w), "robot": model.describe(),
        "mujoco": {**plant.describe(), "control_rate": control_rate, "mujoco_version": mujoco.__version__,
                   "steps": steps},
        "max_tilt_rad": float(np.nanmax(rec["tilt"][:n])) if n else None,
        "contact": grip.summary(),
        "mujoco_warnings": mujoco_warnings[:10],
        **run_backend("law" if fast is not None else None, model_work),
    }
    if robot.params is not None:
        meta["params"] = robot.params.as_dict()
    imperfections: dict[str, Any] = {}
    if limits is not None:
        imperfections["torque_limit"] = limits.tolist()
    if model is not robot:
        imperfections["plant"] = robot.describe()
    if imperfections:
        meta["imperfections"] = imperfections
    meta.update(metadata or {})
    result = SimulationResult(
        t=t_grid[:n].copy(), coords=rec["coords"][:n], zeta=rec["zeta"][:n], y=rec["y"][:n], yd=rec["yd"][:n],
        e=rec["e"][:n], tau=rec["tau"][:n], w=rec["w"][:n], w_measured=rec["w_measured"][:n],
        energy=np.full(n, np.nan), kinetic=np.full(n, np.nan), status=status,
        stop_time=float(duration) if status == STATUS_COMPLETED else float(t_reached), message=message,
        metadata=meta, nfev=steps, wall_time=wall, names=robot.names,
        observer={key: value[:n] for key, value in observer_rec.items()} if observer_rec is not None else None,
        contact=contact,
        clipped_fraction=clipped / max(n_controls, 1) if limits is not None else None,
    )
    result.final_state = np.concatenate((state.coordinates(), state.zeta()))
    meta["final_state"] = result.final_state.tolist()
    return result


class _Grip:
    """Peaks of the wheels' slip and friction use over every control sample (not only the recorded ones)."""

    def __init__(self) -> None:
        self.peak_slip = np.zeros(2)
        self.peak_use = np.zeros(2)
        self.min_normal = np.full(2, np.inf)
        self.first_slip: list[float | None] = [None, None]
        self.slipping_samples = np.zeros(2, dtype=int)
        self.samples = 0
        self.intervals: list[list[float]] = []  # [start, end] of each stretch of slipping samples
        self.was_slipping = False

    def update(self, t: float, values: np.ndarray, mu: float) -> None:
        self.samples += 1
        speed = np.hypot(values[:, 0], values[:, 1])
        friction = np.hypot(values[:, 3], values[:, 4])
        use = np.where(values[:, 2] > 0, friction / np.maximum(mu * values[:, 2], 1e-300), 0.0)
        np.maximum(self.peak_slip, speed, out=self.peak_slip)
        np.maximum(self.peak_use, use, out=self.peak_use)
        np.minimum(self.min_normal, values[:, 2], out=self.min_normal)
        slipping = speed > SLIP_SPEED
        self.slipping_samples += slipping
        if np.any(slipping):
            if self.was_slipping:
                self.intervals[-1][1] = t
            else:
                self.intervals.append([t, t])
        self.was_slipping = bool(np.any(slipping))
        for w in range(2):
            if slipping[w] and self.first_slip[w] is None:
                self.first_slip[w] = t

    def summary(self) -> dict[str, Any]:
        """Per wheel ``[right, left]``: peak slip speed [m/s], peak friction use ``|F_t| / (mu N)``, least
        normal force [N], the first time it slid faster than :data:`SLIP_SPEED` [s] (``None``: never), the
        fraction of control samples it did; and the stretches of time ``[start, end]`` when a wheel slid
        (at most the first 100)."""
        n = max(self.samples, 1)
        return {
            "slip_speed_threshold_m_s": SLIP_SPEED,
            "peak_slip_m_s": self.peak_slip.tolist(),
            "peak_friction_use": self.peak_use.tolist(),
            "min_normal_N": [float(v) if math.isfinite(v) else None for v in self.min_normal],
            "first_slip_s": list(self.first_slip),
            "slipping_fraction": (self.slipping_samples / n).tolist(),
            "slipped": bool(self.intervals),
            "slip_intervals_s": self.intervals[:100],
        }


def _place(plant: MujocoPlant, data: Any, coords: np.ndarray, height: float | None = None,
           tilt: np.ndarray | None = None) -> None:
    """Put the MuJoCo robot at the paper's ``coords`` (P0 at its x, y, on the floor, level; or with
    the platform's settled ``height`` and tilt)."""
    mujoco = _mujoco()
    robot = plant.robot
    phi = float(coords[2])
    yaw = np.array([math.cos(phi / 2), 0.0, 0.0, math.sin(phi / 2)])
    quat = yaw
    if tilt is not None:  # keep the settled roll and pitch, turned to the new heading
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, tilt)
        Rm = R.reshape(3, 3)
        settled_yaw = math.atan2(Rm[1, 0], Rm[0, 0])
        undo = np.array([math.cos(-settled_yaw / 2), 0.0, 0.0, math.sin(-settled_yaw / 2)])
        level = np.empty(4)
        mujoco.mju_mulQuat(level, undo, tilt)
        quat = np.empty(4)
        mujoco.mju_mulQuat(quat, yaw, level)
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, quat)
    p0_world = R.reshape(3, 3) @ plant.p0_offset
    data.qpos[0] = coords[0] - p0_world[0]
    data.qpos[1] = coords[1] - p0_world[1]
    data.qpos[2] = -plant.p0_offset[2] if height is None else height
    data.qpos[3:7] = quat
    data.qpos[plant.qpos] = robot.signs * np.asarray(coords[3:])


# ---------------------------------------------------------------------------------------------- Simulation I
#: Rough cost of one MuJoCo step of the paper's robot [s] and of one control sample (the law, the
#: model's dynamics, the observer) [s], measured on one core (a 1 s run: 15,000 steps at a 0.1 ms
#: timestep and 1000 control samples took 1.1 s); estimates are within a factor of a few.
MUJOCO_STEP_SECONDS = 1.5e-5
CONTROL_SAMPLE_SECONDS = 1e-3


@dataclass(frozen=True)
class MujocoCost:
    """What a MuJoCo run will cost: its MuJoCo ``steps`` (the settling included), its control
    ``samples`` and an estimate of the ``seconds`` it takes (:data:`MUJOCO_STEP_SECONDS`,
    :data:`CONTROL_SAMPLE_SECONDS`)."""

    steps: float
    samples: float
    seconds: float
    timestep: float


def estimate_mujoco_steps(duration: float, settings: ContactSettings | None = None,
                          control_rate: float = 1000.0) -> MujocoCost:
    """The cost of a run of ``duration`` [s] on a MuJoCo plant with ``settings``, before it starts."""
    settings = settings if settings is not None else ContactSettings()
    steps = (settings.settle + duration) / settings.timestep
    samples = duration * control_rate
    return MujocoCost(steps=steps, samples=samples, timestep=settings.timestep,
                      seconds=steps * MUJOCO_STEP_SECONDS + samples * CONTROL_SAMPLE_SECONDS)


def announce_mujoco_run(cost: MujocoCost, cases: int = 1) -> None:
    """A warning of the ``mm_pin`` logger (printed on stderr by the command line) when ``cases`` runs
    of ``cost`` are estimated to take more than :data:`mm_pin.simulate.NOTICE_SECONDS`."""
    from .simulate import NOTICE_SECONDS

    seconds = cost.seconds * cases
    if seconds > NOTICE_SECONDS:
        each = f" ({cases} cases)" if cases > 1 else ""
        _log.warning("a long MuJoCo run: %.2g MuJoCo steps%s at a timestep of %g s, about %s to compute "
                     "(estimated); a longer timestep (--timestep) shortens it", cost.steps * cases, each,
                     cost.timestep, f"{seconds / 60:.0f} min" if seconds >= 120 else f"{seconds:.0f} s")


def simulation_one_mujoco(
    robot: MobileManipulator | None = None,
    scenario: Any = None,
    *,
    cases: tuple[str, ...] | None = None,
    settings: ContactSettings | None = None,
    control_rate: float = 1000.0,
    dt: float = 0.01,
    ideal: bool = True,
    progress_factory: Callable[[str], Any] | None = None,
    plant: MobileManipulator | None = None,
    torque_limit: float | Sequence[float] | None = None,
    controller: str = "closed-form",
    controller_options: dict[str, Any] | None = None,
    **ideal_options: Any,
) -> tuple[dict[str, SimulationResult], dict[str, SimulationResult]]:
    """Simulation I's cases on the MuJoCo plant, and (``ideal=True``) on the ideal model sampled at the
    same rate, to compare: ``(mujoco_results, ideal_results)``, each ``{case: SimulationResult}``.

    Args:
        robot: The robot (default: the paper's).
        scenario: Default :func:`mm_pin.scenario.scenario_for` the robot.
        cases: Default all of :data:`mm_pin.scenario.CASES`.
        settings: Contact settings (default :class:`ContactSettings`).
        control_rate: Controller samples per second, on both plants.
        dt: Sampling interval of the results [s].
        ideal: Also run the ideal model.
        progress_factory: ``label -> progress callback``.
        plant: The robot the MuJoCo model (and the ideal plant) is written from when it differs from
            the controllers' model ``robot`` (``robot.with_payload(kg)``, ``robot.with_scaled_inertias(s)``).
        torque_limit: Per-input torque limit [N m] on both plants.
        controller: ``"closed-form"`` or ``"qp"`` (:func:`mm_pin.qp.make_controller`), with
            ``controller_options``; the limit-aware controller's effort limits become the motors'
            torque limits on both plants (so the plant cannot exceed what the controller plans for).
        **ideal_options: For the ideal runs (``method``, ``rtol``, ``atol``).
    """
    robot = robot if robot is not None else MobileManipulator.paper()
    scenario = scenario if scenario is not None else scenario_for(robot)
    cases = tuple(CASES if cases is None else cases)
    unknown = [c for c in cases if c not in CASES]
    if unknown:
        raise InputError(f"unknown Simulation I cases {unknown}; choose from {list(CASES)}")
    mujoco_plant = build_mujoco(plant if plant is not None else robot, settings)
    if "estimated" in cases:  # its observer runs at the control rate: checked before the first case
        check_sampling(MomentumObserver(robot, scenario.observer_gain).K,
                       positive_number("control_rate", control_rate, "1/s"))
    announce_mujoco_run(estimate_mujoco_steps(positive_number("duration", scenario.duration, "s"),
                                              mujoco_plant.settings, control_rate), cases=len(cases))
    pulse = Pulse(scenario.force, *scenario.window)
    if controller == "qp" and torque_limit is None:
        from .limits import limits_of

        limits = (controller_options or {}).get("limits", "urdf")
        effort = (limits if not isinstance(limits, (str, type(None))) else limits_of(robot, limits or "none")).effort
        torque_limit = None if np.all(np.isinf(effort)) else [float(e) for e in effort]
    results: dict[str, SimulationResult] = {}
    for case in cases:
        observer = MomentumObserver(robot, scenario.observer_gain) if case == "estimated" else None
        law = make_controller(controller, robot, Line(scenario.line_start, scenario.line_velocity), kp=scenario.kp,
                              kv=scenario.kv, compensate=(case != "uncompensated"), disturbance_estimate=observer,
                              **(controller_options or {}))
        results[case] = simulate_mujoco(
            mujoco_plant, law, disturbance=None if case == "undisturbed" else pulse,
            initial_coordinates=scenario.initial_coordinates, duration=scenario.duration, dt=dt,
            control_rate=control_rate, progress=progress_factory(f"{case} (MuJoCo)") if progress_factory else None,
            metadata={"case": case, "scenario": asdict(scenario)}, torque_limit=torque_limit, announce=False,
        )
        if results[case].status == STATUS_INTERRUPTED:
            return results, {}
    ideal_results: dict[str, SimulationResult] = {}
    if ideal:
        factory = (lambda case: progress_factory(f"{case} (ideal)")) if progress_factory else None
        ideal_results = simulation_one(robot, scenario, cases=cases, progress_factory=factory, dt=dt,
                                       control_rate=control_rate, plant=plant, torque_limit=torque_limit,
                                       controller=controller, controller_options=controller_options, **ideal_options)
    return results, ideal_results


def summarize_mujoco(results: dict[str, SimulationResult], ideal: dict[str, SimulationResult],
                     scenario: Any) -> dict[str, Any]:
    """``summary.json`` of a MuJoCo run: :func:`mm_pin.scenario.summarize`'s numbers, and per case the
    largest output difference from the ideal model's run, the grip record (peak slip, friction use,
    least normal force, when a wheel slid) and the platform's largest tilt; the ideal model's
    decoupling residual beside MuJoCo's."""
    summary = summarize(results, scenario)
    summary["plant"] = next(iter(results.values())).metadata.get("mujoco") if results else None
    for case, res in results.items():
        entry = summary["cases"][case]
        entry["contact"] = res.metadata.get("contact")
        entry["max_tilt_rad"] = res.metadata.get("max_tilt_rad")
        other = ideal.get(case)
        if other is not None and len(res.t) and len(other.t):
            n = min(len(res.t), len(other.t))
            entry["ideal_status"] = other.status
            entry["max_output_difference_from_ideal_m"] = float(np.nanmax(np.abs(res.y[:n] - other.y[:n])))
            entry["compared_until_s"] = float(res.t[n - 1])
        if entry["contact"] and entry["contact"]["slipped"]:
            first = [t for t in entry["contact"]["first_slip_s"] if t is not None]
            summary["warnings"].append(f"{case}: a wheel slid faster than {SLIP_SPEED} m/s from t={min(first):.3g} s "
                                       f"(friction {results[case].metadata['mujoco']['friction']})")
    if "disturbed" in ideal and "undisturbed" in ideal:
        summary["ideal_max_decoupling_residual_m"] = ideal["disturbed"].decoupling_residual(ideal["undisturbed"])
    return summary


# ---------------------------------------------------------------------------------------------- grip study
def run_case(robot: MobileManipulator, scenario: Any, settings: ContactSettings, force: Sequence[float] | None,
              control_rate: float = 1000.0, plant: MujocoPlant | None = None) -> SimulationResult:
    """One decoupled run of ``scenario`` on MuJoCo with the push ``force`` (``None``: no push)."""
    plant = plant if plant is not None else build_mujoco(robot, settings)
    controller = DecouplingController(robot, Line(scenario.line_start, scenario.line_velocity), kp=scenario.kp,
                                      kv=scenario.kv)
    push = Pulse(force, *scenario.window) if force is not None else None
    return simulate_mujoco(plant, controller, disturbance=push, initial_coordinates=scenario.initial_coordinates,
                           duration=scenario.duration, control_rate=control_rate)


def slipped(result: SimulationResult, window: tuple[float, float] | None = None) -> bool:
    """Did a wheel slide faster than :data:`SLIP_SPEED` (within ``window`` when given; a run that did not
    complete counts as slipping)?"""
    if result.status != STATUS_COMPLETED:
        return True
    intervals = result.metadata["contact"]["slip_intervals_s"]
    if window is None:
        return bool(intervals)
    return any(a <= window[1] and b >= window[0] for a, b in intervals)


def minimum_friction(robot: MobileManipulator | None = None, scenario: Any = None, *, low: float = 0.05,
                     high: float = 5.0, resolution: float = 0.01, settings: ContactSettings | None = None,
                     with_push: bool = True) -> float:
    """The smallest friction coefficient (to ``resolution``) for which the scenario (Simulation I by
    default, with its push) runs on MuJoCo without a wheel sliding faster than :data:`SLIP_SPEED`,
    found by bisection between ``low`` and ``high``.

    Raises:
        InputError: it slips even at ``high``, or not even at ``low``.
    """
    robot = robot if robot is not None else MobileManipulator.paper()
    scenario = scenario if scenario is not None else scenario_for(robot)
    settings = settings if settings is not None else ContactSettings()
    force = scenario.force if with_push else None

    def slips(mu: float) -> bool:
        return slipped(run_case(robot, scenario, replace(settings, friction=mu), force))

    if slips(high):
        raise InputError(f"the wheels slip even with friction {high}")
    if not slips(low):
        return low
    while high - low > resolution:
        mid = 0.5 * (low + high)
        low, high = (mid, high) if slips(mid) else (low, mid)
    return high


def slip_force(robot: MobileManipulator | None = None, scenario: Any = None, *, direction: Sequence[float],
               friction: float = DEFAULT_FRICTION, high: float = 2000.0, resolution: float = 1.0,
               settings: ContactSettings | None = None) -> float | None:
    """The smallest push ``F * direction`` [N] (to ``resolution``) acting in the scenario's window at which a
    wheel begins to slide (faster than :data:`SLIP_SPEED`) within the window or just after it (until
    0.2 s after), at ``friction``; ``None`` if it holds up to ``high``. ``direction`` is ``w`` per
    newton, e.g. ``(1, 0, 0, 0)`` for a push along world x at P0.

    Raises:
        InputError: it slips in the window without any push (lower the task's demands or raise the friction).
    """
    robot = robot if robot is not None else MobileManipulator.paper()
    scenario = scenario if scenario is not None else scenario_for(robot)
    settings = replace(settings if settings is not None else ContactSettings(), friction=friction)
    unit = as_vector("direction", direction, robot.n_disturbance)
    plant = build_mujoco(robot, settings)
    window = (scenario.window[0], scenario.window[1] + 0.2)

    def slips(f: float) -> bool:
        return slipped(run_case(robot, scenario, settings, (f * unit).tolist(), plant=plant), window)

    if slips(0.0):
        raise InputError(f"a wheel slips within the window with no push at friction {friction}")
    if not slips(high):
        return None
    low = 0.0
    while high - low > resolution:
        mid = 0.5 * (low + high)
        low, high = (low, mid) if slips(mid) else (mid, high)
    return high
