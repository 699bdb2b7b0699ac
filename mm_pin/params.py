"""Physical parameters of the paper's mobile manipulator (Table I of the seed paper)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .errors import ParameterError

__all__ = ["PaperParams", "SIMULATION_I_START", "PARAMETER_RANGES"]

#: Simulation I's start ``(x0, y0, phi, theta_r, theta_l, theta1, theta2)`` [m, rad] (section IV).
SIMULATION_I_START = (0.0, -0.15, 0.0, 0.0, 0.0, math.radians(45.0), math.radians(-15.0))

_POSITIVE = ("r", "b", "l1", "l2", "m1", "m2", "mc", "mw", "Ic", "Im", "Iw")

#: The values a parameter may take, by kind: ``(smallest, largest, unit)``. Far wider than any
#: mobile manipulator's (a 0.1 mm to 1 km link, a 0.1 g to 1000 t body), they keep out the
#: absurd values (``mc=1e300``) whose products overflow or whose reduced mass matrix is singular
#: in floating point. The offsets ``d``, ``xb``, ``yb`` may be 0 and are bounded by the largest length.
PARAMETER_RANGES = {
    "length": (1e-4, 1e3, "m"),
    "mass": (1e-4, 1e6, "kg"),
    "inertia": (1e-12, 1e12, "kg m^2"),
}
_KIND = {"r": "length", "b": "length", "l1": "length", "l2": "length", "d": "length", "xb": "length",
         "yb": "length", "m1": "mass", "m2": "mass", "mc": "mass", "mw": "mass", "Ic": "inertia", "Im": "inertia",
         "Iw": "inertia"}


@dataclass(frozen=True)
class PaperParams:
    """Parameters of the two-wheeled platform and its 2R arm (Table I, plus the arm base).

    Attributes:
        r: Wheel radius [m].
        b: Half track, distance from P0 to each driving wheel [m].
        l1: Length of arm link 1 [m].
        l2: Length of arm link 2 [m].
        m1: Mass of link 1, a uniform rod [kg].
        m2: Mass of link 2, a uniform rod [kg].
        mc: Mass of the platform without wheels [kg].
        mw: Mass of each driving wheel [kg].
        Ic: Platform (without wheels) inertia about the vertical axis through P0 [kg m^2].
        Im: Inertia of each wheel with its motor about a wheel diameter [kg m^2].
        Iw: Inertia of each wheel with its motor about the wheel axle [kg m^2].
        d: Distance from P0 forward to the platform's centre of mass [m].
        xb: Arm base position along the platform's x axis [m].
        yb: Arm base position along the platform's y axis [m].

    Raises:
        ParameterError: a value is not finite, a mass, length or inertia is not positive,
            ``d`` is negative, a value lies outside :data:`PARAMETER_RANGES`, or ``Ic`` is
            smaller than ``mc d^2`` (the inertia about the centre of mass, ``Ic - mc d^2``,
            must stay positive).
    """

    r: float = 0.075
    b: float = 0.171
    l1: float = 0.4
    l2: float = 0.4
    m1: float = 4.0
    m2: float = 4.0
    mc: float = 94.0
    mw: float = 5.0
    Ic: float = 6.609
    Im: float = 0.135
    Iw: float = 0.010
    d: float = 0.0
    xb: float = 0.01
    yb: float = -0.01

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise ParameterError(f.name, value, "must be a real number")
            try:
                number = float(value)
            except OverflowError:  # an int beyond the floats
                number = math.inf
            if not math.isfinite(number):
                raise ParameterError(f.name, value, "must be finite")
            object.__setattr__(self, f.name, number)
        for name in _POSITIVE:
            if getattr(self, name) <= 0.0:
                raise ParameterError(name, getattr(self, name), "must be > 0")
        if self.d < 0.0:
            raise ParameterError("d", self.d, "must be >= 0")
        for name, kind in _KIND.items():
            low, high, unit = PARAMETER_RANGES[kind]
            value = getattr(self, name)
            if name in _POSITIVE and value < low:
                raise ParameterError(name, value, f"must be at least {low:g} {unit} (PARAMETER_RANGES[{kind!r}])")
            if abs(value) > high:
                size = "at most" if name in _POSITIVE else "in magnitude at most"
                raise ParameterError(name, value, f"must be {size} {high:g} {unit} (PARAMETER_RANGES[{kind!r}])")
        if self.Ic <= self.mc * self.d**2:
            raise ParameterError(
                "Ic", self.Ic, f"must exceed mc*d^2 = {self.mc * self.d**2:.6g} (inertia about the centre of mass)"
            )
        if 2.0 * self.Im < self.Iw:
            raise ParameterError(
                "Iw", self.Iw, f"must not exceed 2*Im = {2 * self.Im:.6g} (triangle inequality of the wheel inertia)"
            )

    @property
    def c(self) -> float:
        """The paper's constant ``c = r / (2 b)`` [1/1]."""
        return self.r / (2.0 * self.b)

    @property
    def reference_point(self) -> tuple[float, float]:
        """``(l_x, l_y) = (sqrt(l1^2 + l2^2) + xb, yb)``: P_r in the platform frame [m]."""
        return (math.hypot(self.l1, self.l2) + self.xb, self.yb)

    @property
    def total_mass(self) -> float:
        """``mc + 2 mw + m1 + m2`` [kg]."""
        return self.mc + 2.0 * self.mw + self.m1 + self.m2

    def replace(self, **changes: float) -> PaperParams:
        """A copy with some fields changed (validated like a new instance)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        """The fields as a plain dictionary."""
        return dataclasses.asdict(self)
