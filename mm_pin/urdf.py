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

``build_urdf(params, arm=False)`` is the platform alone (platform, wheels, ``P0``), for
mounting another arm at :func:`arm_mount_height`. ``urdf/mobile_manipulator.urdf.xacro``
is the same description as a xacro file whose arguments are the fields of
:class:`~mm_pin.params.PaperParams`; :func:`load_description` reads either kind of file.

Neither Pinocchio nor yourdfpy rejects a negative mass or a non-physical inertia tensor,
so :func:`check_inertials` does.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .errors import InertiaError, InputError, MissingDependency, PackageNotFound, UrdfError, cannot_write
from .io import atomic_write_text, read_text
from .params import PaperParams

if TYPE_CHECKING:
    from .packages import PackageIndex

__all__ = [
    "DEFAULT_URDF",
    "DEFAULT_XACRO",
    "ROBOT_NAME",
    "JOINT_NAMES",
    "FRAME_NAMES",
    "INERTIA_RTOL",
    "INERTIA_ATOL",
    "arm_mount_height",
    "rod_radius",
    "build_urdf",
    "check_inertials",
    "check_numbers",
    "load_description",
    "write_urdf",
]

#: Where the Table I description lives in a source checkout.
DEFAULT_URDF = Path(__file__).resolve().parent.parent / "urdf" / "mobile_manipulator.urdf"
#: The same robot as a xacro file (arguments: the fields of PaperParams), in a source checkout.
DEFAULT_XACRO = DEFAULT_URDF.with_name("mobile_manipulator.urdf.xacro")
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

#: Relative tolerance of :func:`check_inertials`: a fraction of the link's largest principal moment [1].
INERTIA_RTOL = 1e-6
#: Absolute floor of the tolerance of :func:`check_inertials` [kg m^2].
INERTIA_ATOL = 1e-6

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


def rod_radius(length: float) -> float:
    """The drawn radius ``rho`` of an arm link of ``length`` [m]: 15 mm, or half the length for a
    link shorter than 30 mm.

    ``rho`` enters only the drawing and the link's moment about its own axis, ``m rho^2 / 2``,
    which the planar dynamics never uses (the paper's uniform rods have ``m l^2 / 12`` about
    their transverse axes whatever ``rho``). A short link must be thinner than 15 mm for its
    moments to satisfy the triangle inequality ``2 m l^2 / 12 >= m rho^2 / 2``, which needs
    ``rho <= l / sqrt(3)``.
    """
    return min(_ROD_RADIUS, 0.5 * length)


def arm_mount_height(params: PaperParams | None = None) -> float:
    """Height of the arm base (the origin of ``arm_joint1``) above P0 [m].

    It is the wheel radius plus the deck thickness plus the arm rod's radius, ``r + 0.06 +
    0.015`` m, and it is also the height of ``P_r``. An arm mounted on the platform of
    ``build_urdf(params, arm=False)`` at this height sits where the paper's arm does.

    Args:
        params: The robot's parameters (Table I by default); only ``r`` enters.

    Returns:
        The height [m]; 0.15 m (to rounding) for Table I.
    """
    p = params if params is not None else PaperParams()
    return (p.r + _DECK_THICKNESS) + _ROD_RADIUS


def build_urdf(params: PaperParams | None = None, *, arm: bool = True) -> str:
    """The URDF text of the paper's robot for ``params`` (Table I by default).

    With ``arm=False`` the description is the platform alone: the ``platform`` link, the two
    wheels with their joints and the ``P0`` marker, without ``link1``, ``link2``, ``P_r`` and
    ``end_point`` (and without the ``link2`` material), so that another arm can be mounted
    on the paper's platform, e.g. at ``(xb, yb, arm_mount_height(params))``.

    Frames: the platform link's origin is P0 on the ground, x forward, y to the left,
    z up; the right wheel sits at ``y = -b``, the left at ``y = +b``, both at height ``r``
    and spinning about ``+y``; the arm base is at ``(xb, yb)`` on the deck, both arm joints
    turn about ``+z`` and each link lies along its own ``+x``.

    Inertias: the platform's vertical inertia about its centre of mass is
    ``Ic - mc d^2`` (so that it is ``Ic`` about P0); a wheel has ``Iw`` about its axle and
    ``Im`` about a diameter; a link of length ``l`` and mass ``m`` has ``m l^2 / 12`` about
    its transverse axes (a uniform rod, exactly as in the paper) and ``m rho^2 / 2`` about
    its own axis (``rho`` the drawn radius, :func:`rod_radius`). Out-of-plane inertias do not enter the planar
    dynamics; they are chosen to be physical (positive definite, triangle inequality).

    Drawing: the deck is a box centred over P0, long enough to reach 5 cm beyond the centre of mass
    and the arm base and 15 cm beyond the wheels' radius, fore and aft.

    Args:
        params: The robot's parameters.
        arm: Whether to include the 2R arm and the points on it.

    Returns:
        The URDF document as text; numbers are written in their shortest exact form.
    """
    p = params if params is not None else PaperParams()
    arm_z = arm_mount_height(p)
    body_length = max(2.0 * p.r + 0.3, 2.0 * abs(p.xb) + 0.1, 2.0 * p.d + 0.1)
    body_width = max(2.0 * p.b - _WHEEL_WIDTH - 0.01, 0.05)
    izz_c = p.Ic - p.mc * p.d**2
    lx, ly = p.reference_point

    parts = ['<?xml version="1.0"?>\n', f'<robot name="{ROBOT_NAME}">\n']
    note = "" if arm else ", arm=False"
    parts.append(f"  <!-- generated by mm_pin.urdf.build_urdf from PaperParams{p.as_dict()}{note} -->\n")
    for name, rgba in _COLOURS.items():
        if not arm and name == "link2":
            continue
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
    rods = ((p.l1, p.m1, "platform", (p.xb, p.yb, arm_z)), (p.l2, p.m2, "link1", (p.l1, 0.0, 0.0)))
    for i, (length, mass, parent, xyz) in enumerate(rods if arm else (), start=1):
        parts.append(f'  <link name="link{i}">\n')
        transverse = mass * length**2 / 12.0
        rho = rod_radius(length)
        parts.append(_inertial(mass, (0.5 * length, 0.0, 0.0), 0.5 * mass * rho**2, transverse, transverse))
        rod = f'<cylinder radius="{_f(rho)}" length="{_f(length)}"/>'
        parts.append(_visual_collision(rod, (0.5 * length, 0.0, 0.0), (0.0, math.pi / 2, 0.0), f"link{i}"))
        parts.append("  </link>\n")
        parts.append(_joint(f"arm_joint{i}", "revolute", parent, f"link{i}", xyz, axis=(0.0, 0.0, 1.0),
                            limit=_ARM_LIMIT))

    # Massless marker links for the method's points.
    markers = [("P0", "platform", (0.0, 0.0, 0.0))]
    if arm:
        markers += [("P_r", "platform", (lx, ly, arm_z)), ("end_point", "link2", (p.l2, 0.0, 0.0))]
    for name, parent, xyz in markers:
        parts.append(f'  <link name="{name}"/>\n')
        parts.append(_joint(f"{name}_fixed", "fixed", parent, name, xyz))
    parts.append("</robot>\n")
    return "".join(parts)


def write_urdf(path: str | Path, params: PaperParams | None = None, *, arm: bool = True) -> Path:
    """Write :func:`build_urdf` output (``params``, ``arm``) to ``path`` atomically; returns the path.

    Raises:
        InputError: ``path`` is a folder, or cannot be written (the message names it and why).
    """
    path = Path(path)
    text = build_urdf(params, arm=arm)
    try:
        if path.is_dir():
            raise IsADirectoryError(21, "Is a directory")
        return atomic_write_text(path, text)
    except OSError as exc:
        raise cannot_write("the URDF", path, exc) from exc


def parse_xml(xml: str) -> ET.Element:
    """The root element of URDF text, or a :class:`UrdfError` saying where it is not well-formed XML."""
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as exc:
        raise UrdfError(f"the URDF is not well-formed XML: {exc}") from exc
    if root.tag != "robot":
        raise UrdfError(f"the URDF's root element is <{root.tag}>, expected <robot>")
    return root

#: The numeric attributes of a URDF that :func:`check_numbers` reads: (element, attribute, how many numbers).
_NUMBERS = (("origin", "xyz", 3), ("origin", "rpy", 3), ("axis", "xyz", 3), ("cylinder", "radius", 1),
            ("cylinder", "length", 1), ("sphere", "radius", 1), ("box", "size", 3), ("mesh", "scale", 3),
            ("limit", "lower", 1), ("limit", "upper", 1), ("limit", "effort", 1), ("limit", "velocity", 1),
            ("dynamics", "damping", 1), ("dynamics", "friction", 1), ("mimic", "multiplier", 1),
            ("mimic", "offset", 1))


def check_numbers(xml: str) -> None:
    """Check that every geometric and joint number of the URDF is a finite number (origins, axes,
    shapes' sizes, limits, dynamics), and that no moving joint's axis is zero, before Pinocchio's C++
    parser reads them: it prints errors on the terminal for a text value, and may drop the element
    without failing.

    Raises:
        UrdfError: naming the link or joint, the element, the attribute and the value found.
    """
    root = parse_xml(xml)
    for owner in (*root.iter("link"), *root.iter("joint")):
        for element in owner.iter():
            for tag, attribute, count in _NUMBERS:
                if element.tag != tag or element.get(attribute) is None:
                    continue
                text = element.get(attribute, "")
                try:
                    values = [float(v) for v in text.split()]
                except ValueError:
                    values = []
                if len(values) != count or not all(math.isfinite(v) for v in values):
                    raise UrdfError(f"{owner.tag} {owner.get('name', '?')!r}: <{tag} {attribute}={text!r}> must be "
                                    f"{'a finite number' if count == 1 else f'{count} finite numbers'}")
                if (tag == "axis" and owner.tag == "joint" and owner.get("type") not in ("fixed", "floating")
                        and not any(values)):
                    raise UrdfError(f"joint {owner.get('name', '?')!r}: <axis xyz={text!r}> is zero: a moving joint "
                                    "turns about, or slides along, a direction")


_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def inertial_problems(inertial: ET.Element) -> list[str]:
    """What is wrong with one ``<inertial>`` element, in words (empty if nothing)."""
    mass_el = inertial.find("mass")
    inertia_el = inertial.find("inertia")
    if mass_el is None or inertia_el is None:
        return ["<inertial> needs both <mass> and <inertia>"]
    absent = [k for k in _INERTIA_KEYS if inertia_el.get(k) is None]
    if absent:  # Pinocchio's URDF parser prints an error and drops the tensor
        return [f"<inertia> lacks {', '.join(absent)} (a URDF inertia has all six entries)"]
    try:
        mass = float(mass_el.get("value", "nan"))
        ixx, ixy, ixz, iyy, iyz, izz = (float(inertia_el.attrib[k]) for k in _INERTIA_KEYS)  # all six present
    except ValueError as exc:
        return [f"mass or inertia is not a number ({exc})"]
    problems = []
    if not math.isfinite(mass) or mass < 0.0:
        problems.append(f"mass {mass!r} must be finite and >= 0 [kg]")
    tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    if not np.all(np.isfinite(tensor)):
        problems.append("inertia tensor has non-finite entries")
        return problems
    if mass == 0.0 and np.any(tensor != 0.0):
        problems.append(f"mass {mass!r} with a nonzero inertia tensor (a massless link needs all six entries 0)")
    moments = np.linalg.eigvalsh(tensor)  # ascending
    tol = max(INERTIA_RTOL * float(np.max(np.abs(moments))), INERTIA_ATOL)
    listed = ", ".join(f"{m:.6g}" for m in moments)
    if moments[0] < -tol:
        problems.append(
            f"inertia tensor is not positive semi-definite: principal moments ({listed}) kg m^2, "
            f"the smallest below -{tol:.3g}"
        )
    deficit = float(moments[2] - moments[0] - moments[1])
    if deficit > tol:
        problems.append(
            f"principal moments ({listed}) kg m^2 break the triangle inequality I_a + I_b >= I_c "
            f"by {deficit:.3g} (tolerance {tol:.3g})"
        )
    return problems


def check_inertials(xml: str) -> None:
    """Check every link's mass and inertia tensor; raise one :class:`InertiaError` naming every bad link.

    Accepted: links without ``<inertial>`` and massless links (mass 0 with all six tensor
    entries 0), which are frames; point masses and other positive semi-definite tensors.
    Rejected, per link: a missing ``<mass>`` or ``<inertia>`` or tensor entry, a value that is not a number,
    a negative or non-finite mass, a mass of 0 with a nonzero tensor, a non-finite tensor, a
    principal moment below ``-tol``, and principal moments ``I_a <= I_b <= I_c`` with
    ``I_a + I_b < I_c - tol`` (the triangle inequality, which every real body satisfies).

    The tolerance of a link is ``tol = max(INERTIA_RTOL * I_max, INERTIA_ATOL)``
    ``= max(1e-6 * I_max, 1e-6 kg m^2)``, with ``I_max`` the largest principal moment in
    magnitude. The floor is for the tiny placeholder tensors that real files carry: TIAGo's
    antenna links (mass 1e-6 kg) have principal moments (-3.5e-8, 3.5e-8, 9.1e-8) kg m^2 and
    break the triangle inequality by 9.1e-8 kg m^2, a tenth of the floor, while a
    -0.01 kg m^2 moment on a 0.1 kg m^2 body is ten thousand times beyond it.

    Args:
        xml: The URDF text.

    Raises:
        UrdfError: ``xml`` is not well-formed or its root is not ``<robot>``.
        InertiaError: at least one link is bad. ``link`` is the first bad link and
            ``links`` the tuple of all of them, in document order. The message names each
            bad link with its problems (joined by ``", and "``), the links separated by
            ``"; "``: ``link 'a': ...; link 'b': ...``.
    """
    root = parse_xml(xml)
    bad: list[tuple[str, list[str]]] = []
    for link in root.iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        problems = inertial_problems(inertial)
        if problems:
            bad.append((link.get("name", "?"), problems))
    if not bad:
        return
    (first, first_problems), rest = bad[0], bad[1:]
    message = "; ".join([", and ".join(first_problems)] + [f"link {n!r}: " + ", and ".join(ps) for n, ps in rest])
    raise InertiaError(first, message, links=[name for name, _ in bad])


def load_description(path: str | Path, *, mappings: Mapping[str, str] | None = None,
                     packages: PackageIndex | None = None) -> str:
    """The URDF text of a robot description file: a URDF as it is, or a xacro file expanded.

    A file whose name ends in ``.xacro`` (e.g. ``mobile_manipulator.urdf.xacro``) is
    expanded with the xacro package, ``mappings`` playing the part of ``name:=value``
    arguments on xacro's command line (for the repository's file, any field of
    :class:`~mm_pin.params.PaperParams`, e.g. ``{"mc": "120", "d": "0.05"}``, and
    ``"arm": "false"``). Any other file is read as UTF-8 URDF text.

    Args:
        path: The ``.urdf`` or ``.xacro`` file.
        mappings: xacro arguments; only for a ``.xacro`` file.
        packages: Where xacro's ``$(find pkg)`` looks (:class:`~mm_pin.packages.PackageIndex`;
            default: the packages around the file and those of ``ROS_PACKAGE_PATH`` and
            ``AMENT_PREFIX_PATH``). No ROS installation is needed.

    Returns:
        The URDF document as text.

    Raises:
        InputError: ``mappings`` given for a file that is not a xacro file.
        MissingDependency: the file is a xacro file and the xacro package is not installed.
        UrdfError: the file cannot be read, is not UTF-8, or xacro cannot expand it; the
            message names the file.
        PackageNotFound: a ``$(find pkg)`` names a package that is not found (the message
            says where it was looked for).
    """
    path = Path(path)
    is_xacro = path.name.lower().endswith(".xacro")
    if mappings and not is_xacro:
        raise InputError(f"mappings apply to .xacro files only, not to {path}")
    kind = "xacro file" if is_xacro else "URDF"
    text = read_text(path, kind, UrdfError, newline="")  # the text as it is, line ends included
    if not is_xacro:
        return text
    try:
        import xacro
    except ImportError as exc:
        raise MissingDependency(f"expanding {path} needs the xacro package: pip install xacro") from exc
    from .packages import PackageIndex, xacro_find

    args = {str(key): str(value) for key, value in (mappings or {}).items()}  # xacro adds its defaults to it
    index = packages if packages is not None else PackageIndex(default_search_dirs(path))
    try:
        with xacro_find(index, path.name):
            doc = xacro.process_file(str(path), mappings=args)
    except Exception as exc:  # XacroException, but also XML parse and evaluation errors
        cause: BaseException | None = exc
        while cause is not None:  # a package not found, however deep xacro wrapped it
            if isinstance(cause, PackageNotFound):
                raise cause from None
            cause = cause.__cause__ or cause.__context__
        raise UrdfError(f"xacro cannot expand {path}: {exc}") from exc
    return str(doc.toprettyxml(indent="  "))


def default_search_dirs(path: str | Path) -> list[str]:
    """Where the packages of a description are looked for by default: the folder above the package
    that holds ``path`` (its workspace, for sibling packages), else the file's own folder."""
    from .packages import enclosing_package

    package = enclosing_package(Path(path))
    return [str(package.parent)] if package is not None else [str(Path(path).resolve().parent)]
