"""Task trajectories ``p_d(t)`` for the end point in the world frame.

A trajectory is any object with ``__call__(t) -> (p, v, a)``: position [m], velocity
[m/s] and acceleration [m/s^2] of the desired end point, each a length-2 array (world x, y:
a planar arm, eq. 8) or a length-3 array (x, y, z: a spatial arm, ``DESIGN.md`` section 2b).
The desired outputs are built from it by :mod:`mm_pin.control`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from .errors import InputError
from .vectors import as_vector

__all__ = ["Trajectory", "Line", "Circle", "FunctionTrajectory", "MAX_TASK_SPEED"]

Triple = tuple[np.ndarray, np.ndarray, np.ndarray]
#: ``(p, v, a)`` as lists of floats.
Lists = tuple[list[float], list[float], list[float]]

#: The fastest task line accepted [m/s]: no mobile manipulator follows a point moving faster.
MAX_TASK_SPEED = 100.0


@runtime_checkable
class Trajectory(Protocol):
    """The protocol of a task trajectory: ``p, v, a = trajectory(t)``."""

    def __call__(self, t: float) -> Triple: ...


def _point(name: str, value: object) -> tuple[float, ...]:
    """A 2-D or 3-D point as a tuple of floats, or :class:`InputError` naming it."""
    size = int(np.size(value)) if isinstance(value, (tuple, list, np.ndarray)) else 2
    return tuple(as_vector(name, value, 3 if size == 3 else 2).tolist())


@dataclass(frozen=True)
class Line:
    """The straight line of eq. (15): ``p_d(t) = start + velocity * t`` (2-D or 3-D).

    Attributes:
        start: ``p_d(0)`` [m]; the paper's ``(0.6, 0)``.
        velocity: Constant velocity [m/s], of the same size as ``start``; the paper's ``(1/2, 1/2)``.
    """

    start: tuple[float, ...] = (0.6, 0.0)
    velocity: tuple[float, ...] = (0.5, 0.5)

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", _point("start", self.start))
        object.__setattr__(self, "velocity", as_vector("velocity", self.velocity, len(self.start)).tolist())
        object.__setattr__(self, "velocity", tuple(self.velocity))
        speed = math.hypot(*self.velocity)
        if speed > MAX_TASK_SPEED:
            raise InputError(f"the task line's velocity {list(self.velocity)} m/s has a speed of {speed:.3g} m/s, "
                             f"beyond MAX_TASK_SPEED = {MAX_TASK_SPEED:g} m/s")

    def __call__(self, t: float) -> Triple:
        p, v, a = self.lists(t)
        return np.array(p), np.array(v), np.array(a)

    def lists(self, t: float) -> Lists:
        """``self(t)`` as lists of floats (for callers that compute in Python floats)."""
        v = self.velocity
        return [p + vi * t for p, vi in zip(self.start, v, strict=True)], list(v), [0.0] * len(v)

    def samples(self, times: np.ndarray) -> np.ndarray:
        """``[p, v, a]`` at each of ``times`` [s], one row each (a sampled controller's references)."""
        t = np.asarray(times, dtype=float)[:, None]
        start, v = np.array(self.start), np.array(self.velocity)
        return np.hstack((start + v * t, np.broadcast_to(v, (len(t), len(v))), np.zeros((len(t), len(v)))))


@dataclass(frozen=True)
class Circle:
    """A horizontal circle ``p_d(t) = centre + radius (cos(w t + phase), sin(w t + phase)[, 0])``.

    Attributes:
        centre: Centre [m], 2-D or 3-D (then the circle lies at the centre's height).
        radius: Radius [m], > 0.
        angular_velocity: ``w`` [rad/s] (negative turns clockwise).
        phase: Angle at ``t = 0`` [rad].
    """

    centre: tuple[float, ...] = (0.6, 0.5)
    radius: float = 0.5
    angular_velocity: float = 0.5
    phase: float = -math.pi / 2

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre", _point("centre", self.centre))
        numbers = {}
        for name in ("radius", "angular_velocity", "phase"):
            value = getattr(self, name)
            try:
                numbers[name] = math.nan if isinstance(value, (str, bytes, bool)) else float(value)
            except (TypeError, ValueError, OverflowError):
                numbers[name] = math.nan
        if not (math.isfinite(numbers["radius"]) and numbers["radius"] > 0):
            raise InputError(f"radius must be finite and > 0, got {self.radius!r}")
        if not (math.isfinite(numbers["angular_velocity"]) and math.isfinite(numbers["phase"])):
            raise InputError(f"angular_velocity and phase must be finite numbers, got {self.angular_velocity!r} and "
                             f"{self.phase!r}")
        for name, number in numbers.items():
            object.__setattr__(self, name, number)

    def __call__(self, t: float) -> Triple:
        p, v, a = self.lists(t)
        return np.array(p), np.array(v), np.array(a)

    def lists(self, t: float) -> Lists:
        """``self(t)`` as lists of floats (for callers that compute in Python floats)."""
        w, rad = self.angular_velocity, self.radius
        a = w * t + self.phase
        c, s = math.cos(a), math.sin(a)
        tail = list(self.centre[2:])
        zero = [0.0] * len(tail)
        return ([self.centre[0] + rad * c, self.centre[1] + rad * s, *tail],
                [-rad * w * s, rad * w * c, *zero],
                [-rad * w * w * c, -rad * w * w * s, *zero])

    def samples(self, times: np.ndarray) -> np.ndarray:
        """``[p, v, a]`` at each of ``times`` [s], one row each (a sampled controller's references)."""
        return _samples(self, times)


class FunctionTrajectory:
    """A user trajectory from a function ``f(t) -> (p, v, a)``; the result is checked.

    Args:
        function: Returns position [m], velocity [m/s], acceleration [m/s^2], each two
            numbers (planar arm) or three (spatial arm). The caller is responsible for ``v``
            and ``a`` being the derivatives of ``p`` (:meth:`check_derivatives` tests that by
            finite differences).
        name: A label for reports.
    """

    def __init__(self, function: Callable[[float], tuple[object, object, object]], name: str = "user") -> None:
        if not callable(function):
            raise InputError("FunctionTrajectory needs a callable f(t) -> (p, v, a)")
        self.function = function
        self.name = name

    def __call__(self, t: float) -> Triple:
        out = self.function(t)
        try:
            p, v, a = out  # type: ignore[misc]
        except (TypeError, ValueError) as exc:
            raise InputError(f"trajectory {self.name!r} must return (p, v, a), got {out!r}") from exc
        where = f"trajectory {self.name!r} at t={t}:"
        size = 3 if np.size(np.asarray(p, dtype=object)) == 3 else 2
        return (
            as_vector(f"{where} position", p, size),
            as_vector(f"{where} velocity", v, size),
            as_vector(f"{where} acceleration", a, size),
        )

    def lists(self, t: float) -> Lists:
        """``self(t)``, checked, as lists of floats (for callers that compute in Python floats)."""
        p, v, a = self(t)
        return p.tolist(), v.tolist(), a.tolist()

    def samples(self, times: np.ndarray) -> np.ndarray:
        """``[p, v, a]`` at each of ``times`` [s], one row each (a sampled controller's references)."""
        return _samples(self, times)

    def check_derivatives(self, times: np.ndarray, h: float = 1e-5) -> float:
        """Largest relative mismatch between ``v, a`` and central differences of ``p, v``."""
        worst = 0.0
        for t in np.asarray(times, dtype=float):
            p_m, v_m, _ = self(t - h)
            p_p, v_p, _ = self(t + h)
            _, v, a = self(t)
            for num, ana in (((p_p - p_m) / (2 * h), v), ((v_p - v_m) / (2 * h), a)):
                worst = max(worst, float(np.max(np.abs(num - ana)) / (1.0 + np.max(np.abs(ana)))))
        return worst


def _samples(trajectory: Circle | FunctionTrajectory, times: np.ndarray) -> np.ndarray:
    rows = []
    for t in np.asarray(times, dtype=float):
        p, v, a = trajectory.lists(float(t))
        rows.append(p + v + a)
    return np.array(rows, dtype=float).reshape(len(rows), -1)
