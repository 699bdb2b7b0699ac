"""The robot description: a URDF generated from :class:`~mm_pin.params.PaperParams`.

The generator is the source of truth; ``urdf/mobile_manipulator.urdf`` in the repository
is its output for Table I (a test keeps the two equal). Every link that has mass carries
inertial, visual and collision elements with primitive shapes, and three massless links
mark the points the method uses: ``P0`` (mid-point of the wheel axle, on the ground),
``P_r`` (the reference point) and ``end_point`` (the arm's tip).

Joint choices: the wheels are ``continuous`` joints (unbounded; Pinocchio stores them as
``cos, sin`` pairs, and the simulator keeps the accumulated wheel angles in its own
state), the arm joints are ``revolute`` with wide limits so that Pinocchio keeps one
angle coordinate each.

Neither Pinocchio nor yourdfpy rejects a negative mass or a non-physical inertia tensor,
so :func:`check_inertials` does.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from .errors import InertiaError, UrdfError
from .params import PaperParams

__all__ = [
    "DEFAULT_URDF",
    "ROBOT_NAME",
    "JOINT_NAMES",
    "FRAME_NAMES",
    "build_urdf",
    "check_inertials",
    "write_urdf",
]

#: Where the Table I description lives in a source checkout.
DEFAULT_URDF = Path(__file__).resolve().parent.parent / "urdf" / "mobile_manipulator.urdf"
ROBOT_NAME = "mobile_manipulator"
#: Joint names of the generated description, in the order of ``zeta``.
JOINT_NAMES = ("wheel_right_joint", "wheel_left_joint", "arm_joint1", "arm_joint2")
#: Frame names of the generated description: P0, the reference point, the end point.
FRAME_NAMES = ("P0", "P_r", "end_point")

# Geometry used only for drawing and collision shapes [m]; none of it enters the planar
# dynamics except through the parameters.
_WHEEL_WIDTH = 0.04
_ROD_RADIUS = 0.015
_DECK_THICKNESS = 0.06
_ARM_LIMIT = 2.0 * math.pi

_COLOURS = {
    "platform": (0.35, 0.45, 0.75, 1.0),
    "wheel": (0.12, 0.12, 0.12, 1.0),
    "link1": (0.95, 0.55, 0.10, 1.0),
    "link2": (0.20, 0.75, 0.30, 1.0),
}


def _f(x: float) -> str:
    """The shortest text that reads back as exactly ``x`` (so no inertia is rounded)."""
    text = repr(float(x))
    return text[:-2] if text.endswith(".0") else text


def _vec(*xs: float) -> str:
    return " ".join(_f(x) for x in xs)


def _inertial(mass: float, com: tuple[float, float, float], ixx: float, iyy: float, izz: float) -> str:
    return (
        "    <inertial>\n"
        f'      <origin xyz="{_vec(*com)}" rpy="0 0 0"/>\n'
        f'      <mass value="{_f(mass)}"/>\n'
        f'      <inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" izz="{_f(izz)}"/>\n'
        "    </inertial>\n"
    )


def _shape(kind: str, geometry: str, xyz: tuple[float, float, float], rpy: tuple[float, float, float],
           material: str | None = None) -> str:
    mat = f'      <material name="{material}"/>\n' if material else ""
    return (
        f"    <{kind}>\n"
        f'      <origin xyz="{_vec(*xyz)}" rpy="{_vec(*rpy)}"/>\n'
        f"      <geometry>{geometry}</geometry>\n"
        f"{mat}"
        f"    </{kind}>\n"
    )


def _visual_collision(geometry: str, xyz: tuple[float, float, float], rpy: tuple[float, float, float],
                      material: str) -> str:
    return _shape("visual", geometry, xyz, rpy, material) + _shape("collision", geometry, xyz, rpy)


def _joint(name: str, kind: str, parent: str, child: str, xyz: tuple[float, float, float],
           axis: tuple[float, float, float] | None = None, limit: float | None = None) -> str:
    out = (
        f'  <joint name="{name}" type="{kind}">\n'
        f'    <parent link="{parent}"/>\n'
        f'    <child link="{child}"/>\n'
        f'    <origin xyz="{_vec(*xyz)}" rpy="0 0 0"/>\n'
    )
    if axis is not None:
        out += f'    <axis xyz="{_vec(*axis)}"/>\n'
    if limit is not None:
        out += f'    <limit lower="{_f(-limit)}" upper="{_f(limit)}" effort="1000" velocity="100"/>\n'
    return out + "  </joint>\n"


def build_urdf(params: PaperParams | None = None) -> str:
    """The URDF text of the paper's robot for ``params`` (Table I by default).

    Frames: the platform link's origin is P0 on the ground, x forward, y to the left,
    z up; the right wheel sits at ``y = -b``, the left at ``y = +b``, both at height ``r``
    and spinning about ``+y``; the arm base is at ``(xb, yb)`` on the deck, both arm joints
    turn about ``+z`` and each link lies along its own ``+x``.

    Inertias: the platform's vertical inertia about its centre of mass is
    ``Ic - mc d^2`` (so that it is ``Ic`` about P0); a wheel has ``Iw`` about its axle and
    ``Im`` about a diameter; a link of length ``l`` and mass ``m`` has ``m l^2 / 12`` about
    its transverse axes (a uniform rod, exactly as in the paper) and ``m rho^2 / 2`` about
    its own axis (``rho`` the drawn radius). Out-of-plane inertias do not enter the planar
    dynamics; they are chosen to be physical (positive definite, triangle inequality).
    """
    p = params if params is not None else PaperParams()
    deck_z = p.r + _DECK_THICKNESS  # top of the deck [m]
    arm_z = deck_z + _ROD_RADIUS
    body_length = max(2.0 * p.r + 0.3, 2.0 * abs(p.xb) + 0.1, 2.0 * p.d + 0.1)
    body_width = max(2.0 * p.b - _WHEEL_WIDTH - 0.01, 0.05)
    izz_c = p.Ic - p.mc * p.d**2
    lx, ly = p.reference_point

    parts = ['<?xml version="1.0"?>\n', f'<robot name="{ROBOT_NAME}">\n']
    parts.append(f"  <!-- generated by mm_pin.urdf.build_urdf from PaperParams{p.as_dict()} -->\n")
    for name, rgba in _COLOURS.items():
        parts.append(f'  <material name="{name}"><color rgba="{_vec(*rgba)}"/></material>\n')

    # Platform: origin at P0 on the ground.
    parts.append('  <link name="platform">\n')
    parts.append(_inertial(p.mc, (p.d, 0.0, p.r), 0.6 * izz_c, 0.6 * izz_c, izz_c))
    box = f'<box size="{_vec(body_length, body_width, _DECK_THICKNESS)}"/>'
    parts.append(_visual_collision(box, (0.0, 0.0, p.r + 0.5 * _DECK_THICKNESS), (0.0, 0.0, 0.0), "platform"))
    parts.append("  </link>\n")

    # Wheels: cylinders whose axis (local z) is turned onto the platform's y axis.
    for side, y in (("right", -p.b), ("left", p.b)):
        parts.append(f'  <link name="wheel_{side}">\n')
        parts.append(_inertial(p.mw, (0.0, 0.0, 0.0), p.Im, p.Iw, p.Im))
        cyl = f'<cylinder radius="{_f(p.r)}" length="{_f(_WHEEL_WIDTH)}"/>'
        parts.append(_visual_collision(cyl, (0.0, 0.0, 0.0), (math.pi / 2, 0.0, 0.0), "wheel"))
        # A spoke so that the spinning is visible in the replay.
        spoke = f'<box size="{_vec(1.6 * p.r, 0.2 * p.r, _WHEEL_WIDTH * 1.2)}"/>'
        parts.append(_shape("visual", spoke, (0.0, 0.0, 0.0), (math.pi / 2, 0.0, 0.0), "link1"))
        parts.append("  </link>\n")
        parts.append(_joint(f"wheel_{side}_joint", "continuous", "platform", f"wheel_{side}",
                            (0.0, y, p.r), axis=(0.0, 1.0, 0.0)))

    # Arm: two uniform rods along their own +x.
    for i, (length, mass, parent, xyz) in enumerate(
        ((p.l1, p.m1, "platform", (p.xb, p.yb, arm_z)), (p.l2, p.m2, "link1", (p.l1, 0.0, 0.0))), start=1
    ):
        parts.append(f'  <link name="link{i}">\n')
        transverse = mass * length**2 / 12.0
        parts.append(_inertial(mass, (0.5 * length, 0.0, 0.0), 0.5 * mass * _ROD_RADIUS**2, transverse, transverse))
        rod = f'<cylinder radius="{_f(_ROD_RADIUS)}" length="{_f(length)}"/>'
        parts.append(_visual_collision(rod, (0.5 * length, 0.0, 0.0), (0.0, math.pi / 2, 0.0), f"link{i}"))
        parts.append("  </link>\n")
        parts.append(_joint(f"arm_joint{i}", "revolute", parent, f"link{i}", xyz, axis=(0.0, 0.0, 1.0),
                            limit=_ARM_LIMIT))

    # Massless marker links for the method's points.
    for name, parent, xyz in (("P0", "platform", (0.0, 0.0, 0.0)), ("P_r", "platform", (lx, ly, arm_z)),
                              ("end_point", "link2", (p.l2, 0.0, 0.0))):
        parts.append(f'  <link name="{name}"/>\n')
        parts.append(_joint(f"{name}_fixed", "fixed", parent, name, xyz))
    parts.append("</robot>\n")
    return "".join(parts)


def write_urdf(path: str | Path, params: PaperParams | None = None) -> Path:
    """Write :func:`build_urdf` output to ``path`` atomically; returns the path."""
    from .io import atomic_write_text

    return atomic_write_text(Path(path), build_urdf(params))


def _parse(xml: str) -> ET.Element:
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as exc:
        raise UrdfError(f"the URDF is not well-formed XML: {exc}") from exc
    if root.tag != "robot":
        raise UrdfError(f"the URDF's root element is <{root.tag}>, expected <robot>")
    return root


def check_inertials(xml: str) -> None:
    """Check every link's mass and inertia tensor; raise :class:`InertiaError` naming the link.

    Rules: the mass is finite and positive; the inertia tensor is finite, symmetric
    positive definite, and its principal moments satisfy the triangle inequality
    ``I_a + I_b >= I_c`` (which every real body does). Links without ``<inertial>`` are
    massless frames and are accepted.
    """
    root = _parse(xml)
    for link in root.iter("link"):
        name = link.get("name", "?")
        inertial = link.find("inertial")
        if inertial is None:
            continue
        mass_el = inertial.find("mass")
        inertia_el = inertial.find("inertia")
        if mass_el is None or inertia_el is None:
            raise InertiaError(name, "<inertial> needs both <mass> and <inertia>")
        try:
            mass = float(mass_el.get("value", "nan"))
            keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
            ixx, ixy, ixz, iyy, iyz, izz = (float(inertia_el.get(k, "0")) for k in keys)
        except ValueError as exc:
            raise InertiaError(name, f"mass or inertia is not a number ({exc})") from exc
        if not math.isfinite(mass) or mass <= 0.0:
            raise InertiaError(name, f"mass {mass!r} must be finite and > 0")
        tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        if not np.all(np.isfinite(tensor)):
            raise InertiaError(name, "inertia tensor has non-finite entries")
        moments = np.linalg.eigvalsh(tensor)
        if moments[0] <= 0.0:
            raise InertiaError(name, f"inertia tensor is not positive definite (principal moments {moments})")
        tol = 1e-12 * moments[-1]
        if moments[0] + moments[1] < moments[2] - tol:
            raise InertiaError(
                name,
                f"principal moments {moments} break the triangle inequality I_a + I_b >= I_c",
            )
