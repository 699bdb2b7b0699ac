"""Disturbances ``w(t) = [Fv_x, Fv_y, Fr_x, Fr_y(, Fr_z)]`` [N], world-frame forces on P0 and on the end point.

The force on P0 is horizontal (2 components); the end-point force has 2 components for a
planar arm (the paper's ``w``, 4 in all) and 3 for a spatial arm (5 in all).
A disturbance is any object with ``__call__(t) -> w`` (length-4 or 5 array) and a
``breakpoints`` tuple: the times where ``w`` jumps, at which the simulator restarts its
integrator exactly. The simulator keeps apart the *true* disturbance acting on the plant
and the *measured* one fed to the controller (the paper assumes they are equal).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .errors import InputError
from .vectors import as_vector

__all__ = ["Disturbance", "NoDisturbance", "Pulse", "Step", "Sinusoid", "FunctionDisturbance", "Sum"]


def _force(value: object) -> np.ndarray:
    size = 5 if isinstance(value, (tuple, list, np.ndarray)) and np.size(value) == 5 else 4
    return as_vector("force [Fv_x, Fv_y, Fr_x, Fr_y(, Fr_z)] (N)", value, size)


class Disturbance:
    """Base class: ``w = disturbance(t)``; ``breakpoints`` lists the jump times [s]."""

    breakpoints: tuple[float, ...] = ()

    def __call__(self, t: float) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def __add__(self, other: Disturbance) -> Sum:
        return Sum((self, other))

    def describe(self) -> str:
        """A one-line description for reports."""
        return repr(self)


@dataclass(frozen=True)
class NoDisturbance(Disturbance):
    """``w = 0`` at all times.

    Attributes:
        size: Number of components (4 for a planar arm, 5 for a spatial one).
    """

    size: int = 4

    def __call__(self, t: float) -> np.ndarray:
        return np.zeros(self.size)


@dataclass(frozen=True)
class Pulse(Disturbance):
    """``w = force`` for ``start < t < stop``, zero otherwise (Simulation I: 100 N, 1 < t < 2).

    Attributes:
        force: ``[Fv_x, Fv_y, Fr_x, Fr_y]`` [N].
        start: Start of the window [s].
        stop: End of the window [s], > start.
    """

    force: Sequence[float] = (100.0, 100.0, 100.0, 100.0)
    start: float = 1.0
    stop: float = 2.0
    _w: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_w", _force(self.force))
        object.__setattr__(self, "force", tuple(self._w))
        if not (math.isfinite(self.start) and math.isfinite(self.stop) and self.stop > self.start):
            raise InputError(f"pulse window must satisfy start < stop, got ({self.start}, {self.stop})")

    @property
    def breakpoints(self) -> tuple[float, ...]:  # type: ignore[override]
        return (float(self.start), float(self.stop))

    def __call__(self, t: float) -> np.ndarray:
        return self._w.copy() if self.start < t < self.stop else np.zeros(self._w.size)


@dataclass(frozen=True)
class Step(Disturbance):
    """``w = force`` for ``t > start``.

    Attributes:
        force: ``[Fv_x, Fv_y, Fr_x, Fr_y]`` [N].
        start: Time of the step [s].
    """

    force: Sequence[float] = (50.0, 0.0, 0.0, 20.0)
    start: float = 1.0
    _w: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_w", _force(self.force))
        object.__setattr__(self, "force", tuple(self._w))
        if not math.isfinite(self.start):
            raise InputError(f"step time must be finite, got {self.start}")

    @property
    def breakpoints(self) -> tuple[float, ...]:  # type: ignore[override]
        return (float(self.start),)

    def __call__(self, t: float) -> np.ndarray:
        return self._w.copy() if t > self.start else np.zeros(self._w.size)


@dataclass(frozen=True)
class Sinusoid(Disturbance):
    """``w = amplitude sin(2 pi frequency t + phase) + offset`` (smooth: no breakpoints).

    Attributes:
        amplitude: Per-component amplitude [N].
        frequency: [Hz].
        phase: [rad].
        offset: Per-component constant [N] (default zero).
    """

    amplitude: Sequence[float] = (20.0, 20.0, 10.0, 10.0)
    frequency: float = 1.0
    phase: float = 0.0
    offset: Sequence[float] | None = None
    _a: np.ndarray = field(init=False, repr=False, compare=False)
    _o: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_a", _force(self.amplitude))
        offset = (0.0,) * self._a.size if self.offset is None else self.offset
        object.__setattr__(self, "_o", _force(offset))
        if self._o.size != self._a.size:
            raise InputError(f"amplitude and offset must have the same size, got {self._a.size} and {self._o.size}")
        object.__setattr__(self, "amplitude", tuple(self._a))
        object.__setattr__(self, "offset", tuple(self._o))
        if not (math.isfinite(self.frequency) and math.isfinite(self.phase)):
            raise InputError("frequency and phase must be finite")

    def __call__(self, t: float) -> np.ndarray:
        return self._a * math.sin(2.0 * math.pi * self.frequency * t + self.phase) + self._o


class FunctionDisturbance(Disturbance):
    """A user disturbance ``f(t) -> w`` with its jump times declared in ``breakpoints``."""

    def __init__(self, function: Callable[[float], object], breakpoints: Sequence[float] = (), name: str = "user",
                 size: int = 4):
        if not callable(function):
            raise InputError("FunctionDisturbance needs a callable f(t) -> w")
        if size not in (4, 5):
            raise InputError(f"a disturbance has 4 (planar arm) or 5 (spatial arm) components, got size={size}")
        self.function = function
        self.size = int(size)
        self.breakpoints = tuple(sorted(float(b) for b in breakpoints))
        self.name = name

    def __call__(self, t: float) -> np.ndarray:
        return as_vector(f"disturbance {self.name!r} at t={t}", self.function(t), self.size)

    def __repr__(self) -> str:
        return f"FunctionDisturbance(name={self.name!r}, breakpoints={self.breakpoints})"


@dataclass(frozen=True)
class Sum(Disturbance):
    """The sum of several disturbances."""

    parts: tuple[Disturbance, ...]

    @property
    def breakpoints(self) -> tuple[float, ...]:  # type: ignore[override]
        return tuple(sorted({b for p in self.parts for b in p.breakpoints}))

    def __call__(self, t: float) -> np.ndarray:
        total = self.parts[0](t).copy()
        for p in self.parts[1:]:
            total += p(t)
        return total
