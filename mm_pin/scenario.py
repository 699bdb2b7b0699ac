"""Simulation I of the seed paper (section IV) as data: initial state, task, gains, disturbance."""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Scenario", "SIMULATION_I"]


@dataclass(frozen=True)
class Scenario:
    """A Simulation-I-like scenario.

    Attributes:
        initial_coordinates: ``(x0, y0, phi, theta_r, theta_l, theta1, theta2)`` [m, rad].
        line_start: ``p_d(0)`` of the straight task line, eq. (15) [m].
        line_velocity: ``dp_d/dt`` of the task line [m/s].
        force: ``w`` while the disturbance acts, ``[Fv_x, Fv_y, Fr_x, Fr_y]`` [N].
        window: ``(t1, t2)``, the disturbance acts for ``t1 < t < t2`` [s].
        kp: Proportional gain on every output [1/s^2].
        kv: Derivative gain on every output [1/s].
        duration: Length of the run [s].
    """

    initial_coordinates: tuple[float, ...] = (0.0, -0.15, 0.0, 0.0, 0.0, math.radians(45.0), math.radians(-15.0))
    line_start: tuple[float, float] = (0.6, 0.0)
    line_velocity: tuple[float, float] = (0.5, 0.5)
    force: tuple[float, float, float, float] = (100.0, 100.0, 100.0, 100.0)
    window: tuple[float, float] = (1.0, 2.0)
    kp: float = 25.0
    kv: float = 10.0
    duration: float = 6.0


#: The paper's Simulation I with the project's documented gains ``Kp = 25``, ``Kv = 10``.
SIMULATION_I = Scenario()
