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

__all__ = ["Disturbance", "NoDisturbance", "Pulse", "Step", "Sinusoid", "FunctionDisturbance", "Sum", "MAX_FORCE",
           "check_force"]

#: The largest force component [N] a disturbance may have: 1e6 N, the weight of 100 t, a thousand
#: times the paper's robot's weight. Beyond it no mobile manipulator stays in one piece, and far
#: beyond it floating point gives nonsense (a 1e300 N push "decoupled" with 1e299 N m torques).
MAX_FORCE = 1e6


def check_force(name: str, w: np.ndarray) -> np.ndarray:
    """``w`` [N] if no component exceeds :data:`MAX_FORCE` in magnitude, else :class:`InputError` naming ``name``."""
    peak = float(np.max(np.abs(w))) if w.size else 0.0
    if not peak <= MAX_FORCE:
        raise InputError(f"{name} has a component of {peak:.3g} N, beyond MAX_FORCE = {MAX_FORCE:g} N (the weight "
                         "of 100 t): no mobile manipulator survives such a push")
    return w


def _time(name: str, value: object, unit: str = "s") -> float:
    """``value`` as a finite number, or :class:`InputError` naming it."""
    try:
        number = math.nan if isinstance(value, (str, bytes, bool, np.bool_)) else float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError, OverflowError):
        number = math.nan
    if not math.isfinite(number):
        raise InputError(f"{name} must be a finite number [{unit}], got {value!r}")
    return number


def _force(value: object, name: str = "force") -> np.ndarray:
    size = 5 if isinstance(value, (tuple, list, np.ndarray)) and np.size(value) == 5 else 4
    label = f"{name} [Fv_x, Fv_y, Fr_x, Fr_y(, Fr_z)] (N)"
    return check_force(label, as_vector(label, value, size))


class Disturbance:
    """Base class: ``w = disturbance(t)``; ``breakpoints`` lists the jump times [s]."""

    breakpoints: tuple[float, ...] = ()

    def __call__(self, t: float) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def samples(self, times: np.ndarray) -> np.ndarray:
        """``w`` at each of ``times`` [s], one row each (a sampled controller's measurements)."""
        return np.array([self(float(t)) for t in np.asarray(times, dtype=float)]).reshape(len(times), -1)

    def __add__(self, other: Disturbance) -> Sum:
        if not isinstance(other, Disturbance):
            raise InputError(f"a disturbance can be added to another disturbance only, not to {other!r}")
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

    def samples(self, times: np.ndarray) -> np.ndarray:
        return np.zeros((len(times), self.size))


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
        object.__setattr__(self, "force", tuple(self._w.tolist()))
        start, stop = _time("pulse start", self.start), _time("pulse stop", self.stop)
        if not stop > start:
            raise InputError(f"pulse window must satisfy start < stop, got ({self.start}, {self.stop})")
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "stop", stop)

    @property
    def breakpoints(self) -> tuple[float, ...]:  # type: ignore[override]
        return (float(self.start), float(self.stop))

    def __call__(self, t: float) -> np.ndarray:
        return self._w.copy() if self.start < t < self.stop else np.zeros(self._w.size)

    def samples(self, times: np.ndarray) -> np.ndarray:
        t = np.asarray(times, dtype=float)
        return np.where(((self.start < t) & (t < self.stop))[:, None], self._w, 0.0)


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
        object.__setattr__(self, "force", tuple(self._w.tolist()))
        object.__setattr__(self, "start", _time("step start", self.start))

    @property
    def breakpoints(self) -> tuple[float, ...]:  # type: ignore[override]
        return (float(self.start),)

    def __call__(self, t: float) -> np.ndarray:
        return self._w.copy() if t > self.start else np.zeros(self._w.size)

    def samples(self, times: np.ndarray) -> np.ndarray:
        return np.where((np.asarray(times, dtype=float) > self.start)[:, None], self._w, 0.0)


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
        object.__setattr__(self, "_a", _force(self.amplitude, "amplitude"))
        offset = (0.0,) * self._a.size if self.offset is None else self.offset
        object.__setattr__(self, "_o", _force(offset, "offset"))
        if self._o.size != self._a.size:
            raise InputError(f"amplitude and offset must have the same size, got {self._a.size} and {self._o.size}")
        object.__setattr__(self, "amplitude", tuple(self._a.tolist()))
        object.__setattr__(self, "offset", tuple(self._o.tolist()))
        object.__setattr__(self, "frequency", _time("frequency", self.frequency, "Hz"))
        object.__setattr__(self, "phase", _time("phase", self.phase, "rad"))

    def __call__(self, t: float) -> np.ndarray:
        return self._a * math.sin(2.0 * math.pi * self.frequency * t + self.phase) + self._o


class FunctionDisturbance(Disturbance):
    """A user disturbance ``f(t) -> w`` with its jump times declared in ``breakpoints``."""

    def __init__(self, function: Callable[[float], object], breakpoints: Sequence[float] = (), name: str = "user",
                 size: int = 4):
        if not callable(function):
            raise InputError("FunctionDisturbance needs a callable f(t) -> w")
        if isinstance(size, (bool, np.bool_)) or size not in (4, 5):
            raise InputError(f"a disturbance has 4 (planar arm) or 5 (spatial arm) components, got size={size!r}")
        if isinstance(breakpoints, (str, bytes)) or not isinstance(breakpoints, (Sequence, np.ndarray)):
            raise InputError(f"breakpoints must be a sequence of times [s], got {breakpoints!r}")
        self.function = function
        self.size = int(size)
        self.breakpoints = tuple(sorted(_time("breakpoint", b) for b in breakpoints))
        self.name = name

    def __call__(self, t: float) -> np.ndarray:
        label = f"disturbance {self.name!r} at t={t}"
        return check_force(label, as_vector(label, self.function(t), self.size))

    def __repr__(self) -> str:
        return f"FunctionDisturbance(name={self.name!r}, breakpoints={self.breakpoints})"


@dataclass(frozen=True)
class Sum(Disturbance):
    """The sum of several disturbances."""

    parts: tuple[Disturbance, ...]

    def __post_init__(self) -> None:
        parts = tuple(self.parts) if isinstance(self.parts, (tuple, list)) else ()
        if not parts or not all(isinstance(p, Disturbance) for p in parts):
            raise InputError(f"Sum needs one or more disturbances, got {self.parts!r}")
        object.__setattr__(self, "parts", parts)

    @property
    def breakpoints(self) -> tuple[float, ...]:  # type: ignore[override]
        return tuple(sorted({b for p in self.parts for b in p.breakpoints}))

    def __call__(self, t: float) -> np.ndarray:
        total = self.parts[0](t).copy()
        for p in self.parts[1:]:
            total += p(t)
        return total

    def samples(self, times: np.ndarray) -> np.ndarray:
        total = self.parts[0].samples(times).copy()
        for p in self.parts[1:]:
            total += p.samples(times)
        return total
