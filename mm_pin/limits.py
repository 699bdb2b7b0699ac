"""Joint limits as data: effort, velocity and position per ``zeta`` entry, and how a run used them.

``DESIGN.md`` section 2c: limits are per ``zeta`` entry (effort [N m, or N for a prismatic
joint], velocity [rad/s or m/s]) and per coordinate (position [rad or m]), read from the
URDF's ``<limit>`` tags (through Pinocchio's ``effortLimit``, ``velocityLimit``,
``lowerPositionLimit`` and ``upperPositionLimit``, which also carry the limits of composed
models). Wheels have effort and velocity limits only: a continuous joint has no position
range. A limit the description does not give is ``inf`` ("none"), listed once in
:attr:`Limits.missing`.

Position limits are stated in the project's coordinates (``coords[3 + k]`` for ``zeta``
entry ``k``), which are Pinocchio's joint coordinate times ``robot.signs[k]``: a joint whose
axis points down has its range mirrored.

A **grip bound** per wheel, ``|tau_wheel| <= margin mu N r``, comes from a friction
coefficient ``mu`` and the wheel's normal load ``N`` (:func:`static_wheel_loads`).

Usage of a run (:func:`limit_usage`) is reported as fractions of each limit (1.0 = at the
limit): peak ``|tau| / effort``, peak ``|zeta| / velocity``, the least position margin, and
the fraction of samples at which each bound was active.
"""

from __future__ import annotations

import logging
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from .errors import InputError, NameNotFound
from .vectors import per_entry, positive_number

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

if TYPE_CHECKING:
    from .model import MobileManipulator

__all__ = [
    "Limits",
    "GripBound",
    "LimitUsage",
    "limits_of",
    "load_limits",
    "limit_usage",
    "static_wheel_loads",
    "GRAVITY",
    "ACTIVE_FRACTION",
]

_log = logging.getLogger("mm_pin")

#: Gravity's magnitude [m/s^2] (the models' gravity is -9.81 along the world z).
GRAVITY = 9.81
#: A bound counts as active at a sample when the quantity reaches this fraction of it.
ACTIVE_FRACTION = 1.0 - 1e-6
#: The keys a limit file may give per joint.
LIMIT_KEYS = ("effort", "velocity", "lower", "upper", "acceleration")


def _units(robot: MobileManipulator) -> tuple[tuple[str, str, str], ...]:
    """``(effort, velocity, position)`` units per ``zeta`` entry."""
    kinds = (False, False, *robot.prismatic)
    return tuple(("N", "m/s", "m") if p else ("N m", "rad/s", "rad") for p in kinds)


@dataclass(frozen=True)
class Limits:
    """Effort, velocity and position limits of a robot's ``zeta`` entries.

    Attributes:
        joints: The joint names, in ``zeta`` order (wheels first: right, left).
        effort: Largest ``|tau_k|`` [N m or N]; ``inf`` for none.
        velocity: Largest ``|zeta_k|`` [rad/s or m/s]; ``inf`` for none.
        lower, upper: Range of the coordinate ``coords[3 + k]`` [rad or m]; ``-inf``/``inf``
            for none (always for the wheels).
        acceleration: Largest deceleration the position bounds may count on [rad/s^2 or m/s^2]
            (the viability bound of :mod:`mm_pin.qp`); not a URDF field.
        units: ``(effort, velocity, position)`` units per entry.
        source: Where they came from: ``"urdf"``, ``"none"`` or a file name, with overrides.
        missing: ``(joint, kind)`` pairs the description gave no limit for.
    """

    joints: tuple[str, ...]
    effort: np.ndarray
    velocity: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    acceleration: np.ndarray
    units: tuple[tuple[str, str, str], ...]
    source: str = "urdf"
    missing: tuple[tuple[str, str], ...] = field(default=())

    def __post_init__(self) -> None:
        n = len(self.joints)
        for name in ("effort", "velocity", "lower", "upper", "acceleration"):
            arr = np.array(getattr(self, name), dtype=float)
            if arr.shape != (n,) or np.any(np.isnan(arr)):
                raise InputError(f"limits: {name} must be {n} numbers (inf for none), got {getattr(self, name)!r}")
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)
        for name in ("effort", "velocity", "acceleration"):
            bad = [j for j, v in zip(self.joints, getattr(self, name), strict=True) if not v > 0]
            if bad:
                raise InputError(f"limits: {name} must be > 0 (inf for none); {bad} have {getattr(self, name)}")
        crossed = [j for j, lo, hi in zip(self.joints, self.lower, self.upper, strict=True) if not lo < hi]
        if crossed:
            raise InputError(f"limits: lower must be below upper; not so for {crossed}")

    @property
    def size(self) -> int:
        return len(self.joints)

    def index(self, joint: str) -> int:
        """The ``zeta`` index of ``joint``; :class:`NameNotFound` listing the joints otherwise."""
        if joint not in self.joints:
            raise NameNotFound("joint", joint, self.joints)
        return self.joints.index(joint)

    def with_values(self, **per_joint: Mapping[str, float]) -> Limits:
        """A copy with ``{kind: value}`` set per joint, e.g. ``with_values(arm_5_joint={"velocity": 1.0})``."""
        return self.with_table(per_joint, source=f"{self.source}+overrides")

    def with_table(self, table: Mapping[str, Mapping[str, float]], source: str) -> Limits:
        """A copy with the entries of ``{joint: {kind: value}}`` replaced (kinds: :data:`LIMIT_KEYS`)."""
        arrays = {k: np.array(getattr(self, k)) for k in LIMIT_KEYS}
        for joint, entry in table.items():
            k = self.index(joint)
            if not isinstance(entry, Mapping):
                raise InputError(f"limits for {joint!r} must be a table of {list(LIMIT_KEYS)}, got {entry!r}")
            for kind, value in entry.items():
                if kind not in LIMIT_KEYS:
                    raise InputError(f"unknown limit {kind!r} for {joint!r}; the kinds are {list(LIMIT_KEYS)}")
                if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
                    raise InputError(f"limit {kind} of {joint!r} must be a number (inf for none), got {value!r}")
                if kind in ("lower", "upper") and k < 2:
                    raise InputError(f"{joint!r} is a wheel: it has no position range (only effort and velocity)")
                arrays[kind][k] = float(value)
        return replace(self, effort=arrays["effort"], velocity=arrays["velocity"], lower=arrays["lower"],
                       upper=arrays["upper"], acceleration=arrays["acceleration"], source=source)

    def scaled(self, *, effort: float = 1.0, velocity: float = 1.0) -> Limits:
        """A copy with every effort and velocity limit multiplied by a factor > 0."""
        effort = positive_number("effort scale", effort)
        velocity = positive_number("velocity scale", velocity)
        if effort == 1.0 and velocity == 1.0:
            return self
        return replace(self, effort=self.effort * effort, velocity=self.velocity * velocity,
                       source=f"{self.source}, effort x{effort:g}, velocity x{velocity:g}")

    def with_effort(self, value: float | Sequence[float]) -> Limits:
        """A copy whose effort limits are ``value`` (one number for all entries, or one each; inf for none)."""
        effort = per_entry("torque_limit", value, self.size, allow_inf=True, what="a number > 0", unit="N m")
        return replace(self, effort=effort, source=f"{self.source}, torque_limit")

    def describe(self) -> dict[str, Any]:
        """JSON-ready: per joint its limits with units (``None`` for none)."""
        def num(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        return {
            "source": self.source,
            "joints": {
                j: {"effort": num(self.effort[k]), "velocity": num(self.velocity[k]), "lower": num(self.lower[k]),
                    "upper": num(self.upper[k]), "acceleration": num(self.acceleration[k]),
                    "units": dict(zip(("effort", "velocity", "position"), self.units[k], strict=True))}
                for k, j in enumerate(self.joints)
            },
            "missing": [list(m) for m in self.missing],
        }

    def check_state(self, coords: np.ndarray, zeta: np.ndarray, where: str = "the start") -> None:
        """:class:`InputError` naming the first joint whose position or velocity lies outside its limits."""
        for k, j in enumerate(self.joints):
            p, v = float(coords[3 + k]), float(zeta[k])
            lo, hi, unit = self.lower[k], self.upper[k], self.units[k][2]
            if not lo <= p <= hi:
                raise InputError(f"{where} puts {j!r} at {p:.6g} {unit}, outside its range [{lo:.6g}, {hi:.6g}] "
                                 f"{unit} ({self.source} limits); choose a posture inside the limits")
            if not abs(v) <= self.velocity[k]:
                raise InputError(f"{where} gives {j!r} a speed of {v:.6g} {self.units[k][1]}, beyond its limit "
                                 f"{self.velocity[k]:.6g} ({self.source} limits)")


def _no_limits(robot: MobileManipulator, source: str = "none") -> Limits:
    n = robot.nzeta
    inf = np.full(n, np.inf)
    return Limits(tuple(robot.wheel_joints + robot.arm_joints), inf, inf, -inf, inf, inf, _units(robot), source)


#: The deceleration assumed by the viability bound when none is given: this share of the
#: effort limit over the joint's own inertia ``P_kk`` at the home posture.
DECELERATION_SHARE = 0.5
#: ... and this [rad/s^2 or m/s^2] for a joint without an effort limit.
DEFAULT_DECELERATION = 10.0


def limits_of(robot: MobileManipulator, source: str = "urdf") -> Limits:
    """The limits of ``robot``: ``"urdf"`` (its description's), ``"none"``, or a TOML file (:func:`load_limits`).

    URDF limits are read from the Pinocchio model, in ``zeta`` order; an effort or velocity of
    0 or ``inf`` counts as none (a common placeholder), and so does a position range of a
    continuous joint. The deceleration the viability bound assumes is
    ``DECELERATION_SHARE * effort / P_kk`` at the home posture (:data:`DEFAULT_DECELERATION`
    without an effort limit).
    """
    if not isinstance(source, (str, Path)):
        raise InputError(f"limits must be 'urdf', 'none' or a TOML file, got {source!r}")
    if str(source) == "none":
        return _no_limits(robot)
    if str(source) != "urdf":
        return load_limits(robot, source)
    model = robot.model
    joints = tuple(robot.wheel_joints + robot.arm_joints)
    n = robot.nzeta
    effort, velocity = np.full(n, np.inf), np.full(n, np.inf)
    lower, upper = np.full(n, -np.inf), np.full(n, np.inf)
    missing: list[tuple[str, str]] = []
    for k, (name, iq, iv) in enumerate(zip(joints, robot.idx_q, robot.idx_v, strict=True)):
        for kind, values, arr in (("effort", model.effortLimit, effort), ("velocity", model.velocityLimit, velocity)):
            value = float(values[iv])
            if math.isfinite(value) and value > 0:
                arr[k] = value
            else:
                missing.append((name, kind))
        if robot.nq_joint[k] == 1 and k >= 2:
            lo, hi = float(model.lowerPositionLimit[iq]), float(model.upperPositionLimit[iq])
            if math.isfinite(lo) and math.isfinite(hi) and lo < hi and max(abs(lo), abs(hi)) < 1e10:
                s = robot.signs[k]
                lower[k], upper[k] = min(s * lo, s * hi), max(s * lo, s * hi)
            else:
                missing.append((name, "position"))
    P = robot.reduced_dynamics(robot.configuration_from_coordinates(robot.home), np.zeros(n)).P
    accel = np.where(np.isfinite(effort), DECELERATION_SHARE * effort / np.diag(P), DEFAULT_DECELERATION)
    limits = Limits(joints, effort, velocity, lower, upper, accel, _units(robot), "urdf", tuple(missing))
    if missing:
        _log.info("the description gives no %s", ", ".join(f"{kind} limit for {j}" for j, kind in missing))
    return limits


def load_limits(robot: MobileManipulator, path: str | Path) -> Limits:
    """Limits from a TOML file: the URDF's, with the joints it names changed.

    The file has one table per joint (``[arm_5_joint]`` with any of ``effort``, ``velocity``,
    ``lower``, ``upper``, ``acceleration``; ``inf`` for none), and optionally ``base = "none"``
    at the top to start from no limits instead of the URDF's.

    Raises:
        InputError: the file is missing or not TOML, or names an unknown joint or kind (the
            message names the file and lists the valid names).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"limits file {str(path)!r} cannot be read: {exc}") from exc
    try:
        table = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, RecursionError) as exc:
        raise InputError(f"limits file {str(path)!r} is not valid TOML: {exc}") from exc
    base = table.pop("base", "urdf")
    if base not in ("urdf", "none"):
        raise InputError(f"limits file {str(path)!r}: base must be 'urdf' or 'none', got {base!r}")
    start = limits_of(robot, base)
    try:
        return start.with_table(table, source=str(path.name))
    except NameNotFound as exc:
        raise InputError(f"limits file {str(path)!r}: {exc}") from exc
    except InputError as exc:
        raise InputError(f"limits file {str(path)!r}: {exc}") from exc


# ---------------------------------------------------------------------------- grip
def static_wheel_loads(robot: MobileManipulator, coords: np.ndarray, caster_offset: float | None = None
                       ) -> tuple[float, float]:
    """The wheels' normal loads ``(N_r, N_l)`` [N] at rest in the posture ``coords``.

    The platform stands on its two wheels, at ``(0, -b)`` and ``(0, +b)`` from P0, and on a
    front and a back caster on its centre line at ``x = +-caster_offset`` (default ``1.2 b``,
    as in :mod:`mm_pin.mujoco_plant`). Four supports leave the loads statically indeterminate;
    the casters are taken to carry only the pitch moment of the weight about the axle (one
    caster, the one on the side of the centre of mass), and the wheels the rest, split by the
    roll balance about the centre line::

        N_c = m g |x_c| / caster_offset,  N_{r,l} = (m g - N_c) / 2 -+ m g y_c / (2 b)

    with ``(x_c, y_c)`` the centre of mass in the platform frame relative to P0. The dynamic
    load transfer (pitch and roll from accelerating and turning) is not modelled: the grip
    bound's ``margin`` covers it (:class:`GripBound`).
    """
    offset = 1.2 * robot.b if caster_offset is None else positive_number("caster_offset", caster_offset, "m")
    q = robot.configuration_from_coordinates(np.asarray(coords, dtype=float))
    data = robot.model.createData()
    com = pin.centerOfMass(robot.model, data, q)
    c, s, x0, y0 = robot.platform_pose(q)
    dx, dy = com[0] - x0, com[1] - y0
    xc, yc = c * dx + s * dy, -s * dx + c * dy
    weight = robot.total_mass() * GRAVITY
    caster = weight * min(abs(xc) / offset, 1.0)
    share = 0.5 * (weight - caster)
    roll = 0.5 * weight * yc / robot.b
    return share - roll, share + roll


@dataclass(frozen=True)
class GripBound:
    """The grip bound per wheel, ``|tau_wheel| <= margin mu N r`` (``DESIGN.md`` section 2c).

    Attributes:
        mu: Friction coefficient between wheel and floor (> 0).
        normal_loads: ``(N_r, N_l)`` [N]; default: :func:`static_wheel_loads` at the start of a run.
        margin: Share of the static grip the controller may use (0 < margin <= 1); the rest is
            left for the dynamic load transfer, which the static loads do not model.
        caster_offset: For the static loads [m] (default ``1.2 b``).
    """

    mu: float
    normal_loads: tuple[float, float] | None = None
    margin: float = 0.9
    caster_offset: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.mu, bool) or not isinstance(self.mu, (int, float, np.floating, np.integer)):
            raise InputError(f"grip friction mu must be a number > 0, got {self.mu!r}")
        object.__setattr__(self, "mu", positive_number("grip friction mu", self.mu))
        if not 0.0 < _num(self.margin) <= 1.0:
            raise InputError(f"grip margin must be in (0, 1], got {self.margin!r}")
        if self.normal_loads is not None:
            loads = per_entry("normal_loads", self.normal_loads, 2, unit="N")
            object.__setattr__(self, "normal_loads", (float(loads[0]), float(loads[1])))

    def torques(self, robot: MobileManipulator, coords: np.ndarray) -> np.ndarray:
        """``margin mu N r`` per wheel [N m] in the posture ``coords``."""
        loads = self.normal_loads or static_wheel_loads(robot, coords, self.caster_offset)
        if min(loads) <= 0:
            raise InputError(f"a wheel carries no load in this posture (static loads {loads[0]:.4g}, "
                             f"{loads[1]:.4g} N): the grip bound would forbid any wheel torque")
        return self.margin * self.mu * robot.r * np.array(loads)

    def describe(self) -> dict[str, Any]:
        return {"mu": self.mu, "normal_loads": list(self.normal_loads) if self.normal_loads else None,
                "margin": self.margin, "caster_offset": self.caster_offset}


def _num(value: object) -> float:
    if isinstance(value, (bool, str)):
        return math.nan
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return math.nan


# ---------------------------------------------------------------------------- usage
@dataclass(frozen=True)
class LimitUsage:
    """How a run used its limits, per joint (fractions of each limit; 1.0 = at the limit).

    Attributes:
        joints: Joint names in ``zeta`` order.
        effort: Peak ``|tau| / effort`` (``nan`` without a limit).
        velocity: Peak ``|zeta| / velocity``.
        position_margin: Least distance to the nearer end of the range [rad or m] (negative:
            beyond it; ``inf`` without a range).
        effort_active, velocity_active, position_active: Fraction of samples at which the
            bound was reached (``ACTIVE_FRACTION`` of it, or beyond).
        grip: Peak ``|tau_wheel|`` over the grip bound per wheel (``None`` without one).
    """

    joints: tuple[str, ...]
    effort: np.ndarray
    velocity: np.ndarray
    position_margin: np.ndarray
    effort_active: np.ndarray
    velocity_active: np.ndarray
    position_active: np.ndarray
    grip: tuple[float, float] | None = None

    def violations(self, tolerance: float = 1e-6) -> list[str]:
        """One line per limit broken by more than ``tolerance`` (relative): joint, peak and limit."""
        lines = []
        for k, j in enumerate(self.joints):
            if self.effort[k] > 1 + tolerance:
                lines.append(f"{j}: |tau| reached {self.effort[k]:.3g} x its effort limit")
            if self.velocity[k] > 1 + tolerance:
                lines.append(f"{j}: speed reached {self.velocity[k]:.3g} x its velocity limit")
            if self.position_margin[k] < -tolerance:
                lines.append(f"{j}: {-self.position_margin[k]:.3g} beyond its position range")
        if self.grip is not None:
            for side, g in zip(("right", "left"), self.grip, strict=True):
                if g > 1 + tolerance:
                    lines.append(f"{side} wheel: |tau| reached {g:.3g} x its grip bound")
        return lines

    def describe(self) -> dict[str, Any]:
        def num(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        return {
            "joints": {j: {"effort": num(self.effort[k]), "velocity": num(self.velocity[k]),
                           "position_margin": num(self.position_margin[k]),
                           "effort_active": float(self.effort_active[k]),
                           "velocity_active": float(self.velocity_active[k]),
                           "position_active": float(self.position_active[k])}
                       for k, j in enumerate(self.joints)},
            "grip": list(self.grip) if self.grip is not None else None,
            "violations": self.violations(),
        }


def usage_series(limits: Limits, coords: np.ndarray, zeta: np.ndarray, tau: np.ndarray) -> dict[str, np.ndarray]:
    """Per sample and joint: ``|tau|/effort``, ``|zeta|/velocity`` and the position margin (rows: samples)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        eff = np.abs(tau) / limits.effort
        vel = np.abs(zeta) / limits.velocity
    pos = coords[:, 3:]
    margin = np.minimum(pos - limits.lower, limits.upper - pos)
    return {"effort": eff, "velocity": vel, "position_margin": margin}


def limit_usage(limits: Limits, coords: np.ndarray, zeta: np.ndarray, tau: np.ndarray,
                grip: np.ndarray | None = None) -> LimitUsage:
    """The usage of ``limits`` by the samples ``coords``, ``zeta``, ``tau`` (rows: samples).

    ``grip`` is the grip bound per wheel [N m] (``GripBound.torques``), if any. Samples whose
    torque is not finite (a singular instant) are left out of the torque figures.
    """
    series = usage_series(limits, coords, zeta, tau)
    n = max(len(coords), 1)

    def peak(values: np.ndarray, limit: np.ndarray) -> np.ndarray:
        out = np.where(np.isfinite(limit), 0.0, np.nan)
        for k in range(values.shape[1]):
            col = values[:, k]
            col = col[np.isfinite(col)]
            if col.size and np.isfinite(limit[k]):
                out[k] = float(col.max())
        return out

    eff, vel = series["effort"], series["velocity"]
    with np.errstate(invalid="ignore"):
        margin = series["position_margin"]
        least = np.where(np.isfinite(limits.upper - limits.lower), np.nanmin(margin, axis=0) if len(margin) else np.inf,
                         np.inf)
        e_act = np.sum(np.nan_to_num(eff) >= ACTIVE_FRACTION, axis=0) / n
        v_act = np.sum(np.nan_to_num(vel) >= ACTIVE_FRACTION, axis=0) / n
        span = limits.upper - limits.lower
        p_act = np.sum(margin <= (1.0 - ACTIVE_FRACTION) * np.where(np.isfinite(span), span, 0.0), axis=0) / n
    grip_peak = None
    if grip is not None:
        wheel = np.abs(tau[:, :2])
        ok = np.all(np.isfinite(wheel), axis=1)
        top = wheel[ok].max(axis=0) if ok.any() else np.zeros(2)
        grip_peak = (float(top[0] / grip[0]), float(top[1] / grip[1]))
    return LimitUsage(limits.joints, peak(eff, limits.effort), peak(vel, limits.velocity), least, e_act, v_act, p_act,
                      grip_peak)
