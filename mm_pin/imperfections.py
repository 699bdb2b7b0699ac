"""What a real controller meets: a plant that differs from its model, and noisy measurements.

* **Model mismatch.** The plant and the controller use different robots: the controller keeps
  the nominal model, the plant is :func:`with_payload` (a point mass at the end point) and/or
  :func:`with_scaled_inertias` (masses and inertias of all or some links scaled). Pass the
  plant to :func:`mm_pin.simulate.simulate` and build the controller on the nominal robot.
* **Measurement noise.** :class:`MeasurementNoise`: seeded Gaussian noise on the coordinates
  and on ``zeta`` that a sampled controller sees (``simulate(..., control_rate=...)``).

Sampled-data control (a fixed rate with zero-order hold), measurement delay and torque
saturation are options of :func:`mm_pin.simulate.simulate` itself.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from .errors import InputError, NameNotFound
from .vectors import as_vector, per_entry, real_number

if TYPE_CHECKING:
    from .model import MobileManipulator

__all__ = ["MeasurementNoise", "with_payload", "with_scaled_inertias", "torque_limits"]


#: The largest noise standard deviation accepted [m, rad, rad/s]: beyond it a "measurement" says nothing.
MAX_NOISE_STD = 1e3


def _std(name: str, value: float | Sequence[float], size: int) -> np.ndarray:
    std = per_entry(name, value, size, allow_zero=True, what="a standard deviation >= 0")
    if np.any(std > MAX_NOISE_STD):
        raise InputError(f"{name}={value!r} is beyond MAX_NOISE_STD = {MAX_NOISE_STD:g} (m, rad or rad/s): "
                         "such noise leaves nothing of the measurement")
    return std


@dataclass
class MeasurementNoise:
    """Gaussian measurement noise, seeded: what the sampled controller reads is the true
    coordinates plus ``N(0, q_std^2)`` and the true ``zeta`` plus ``N(0, zeta_std^2)``.

    Attributes:
        q_std: Standard deviation per coordinate ``[x0, y0, phi, theta_r, theta_l, q_1 ...]``
            [m, rad], a number for all.
        zeta_std: Standard deviation per ``zeta`` entry [rad/s or m/s], a number for all.
        seed: Seed of the generator (``numpy.random.default_rng``); the same seed gives the
            same noise.
    """

    q_std: float | Sequence[float] = 0.0
    zeta_std: float | Sequence[float] = 0.0
    seed: int = 0
    _rng: np.random.Generator | None = field(default=None, init=False, repr=False)

    def start(self, n_coordinates: int, nzeta: int) -> None:
        """Check the sizes for a robot and restart the generator from the seed."""
        self._q = _std("q_std", self.q_std, n_coordinates)
        self._z = _std("zeta_std", self.zeta_std, nzeta)
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise InputError(f"noise seed must be an integer >= 0, got {self.seed!r}")
        self._rng = np.random.default_rng(int(self.seed))

    def sample(self, coords: np.ndarray, zeta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The measured ``(coords, zeta)``: the true ones plus one draw of the noise."""
        if self._rng is None:
            self.start(len(coords), len(zeta))
        assert self._rng is not None
        return (coords + self._q * self._rng.standard_normal(len(coords)),
                zeta + self._z * self._rng.standard_normal(len(zeta)))

    def describe(self) -> dict[str, object]:
        """The settings (for result metadata)."""
        return {"q_std": np.atleast_1d(np.asarray(self.q_std, dtype=float)).tolist(),
                "zeta_std": np.atleast_1d(np.asarray(self.zeta_std, dtype=float)).tolist(), "seed": int(self.seed)}


def torque_limits(value: float | Sequence[float] | None, size: int) -> np.ndarray | None:
    """Per-input torque limits [N m or N] from a number or ``size`` numbers (``None``: unlimited).

    Raises:
        InputError: a limit is not a number > 0 (``inf`` means unlimited for that input).
    """
    if value is None:
        return None
    return per_entry("torque_limit", value, size, allow_inf=True, what="a number > 0", unit="N m")


def plant_of(robot: MobileManipulator, payload_mass: float = 0.0, payload_offset: Sequence[float] = (0.0, 0.0, 0.0),
             inertia_scale: float = 1.0) -> MobileManipulator:
    """The plant of a run whose law keeps ``robot``: its links' masses and inertias scaled by
    ``inertia_scale`` (:func:`with_scaled_inertias`), then a payload of ``payload_mass`` [kg] at
    ``payload_offset`` (:func:`with_payload`). The payload is a mass of its own, not scaled. With no
    payload and a scale of 1 the plant is ``robot`` itself.

    Raises:
        InputError: a bad mass, offset or scale (as the two functions raise it).
    """
    plant = robot
    if real_number(inertia_scale) != 1.0:
        plant = with_scaled_inertias(plant, inertia_scale)
    if real_number(payload_mass) != 0.0:
        plant = with_payload(plant, payload_mass, payload_offset)
    return plant


def with_payload(robot: MobileManipulator, mass: float, offset: Sequence[float] = (0.0, 0.0, 0.0)) -> MobileManipulator:
    """The robot carrying a point mass ``mass`` [kg] at ``offset`` [m] from the end frame (in its axes).

    The mass is added to the inertia of the link that carries the end frame. The returned
    robot is a plant: the controller keeps the nominal ``robot``.

    Raises:
        InputError: a negative or non-finite mass, or a bad offset.
    """
    m = real_number(mass)  # a bool or a string is not a mass
    if not (math.isfinite(m) and m >= 0):
        raise InputError(f"payload mass must be a finite number >= 0 [kg], got {mass!r}")
    off = as_vector("payload offset", offset, 3)
    model = robot.model.copy()
    frame = model.frames[robot.frame_end]
    where = frame.placement.act(off)  # in the parent joint's frame
    model.inertias[frame.parentJoint] = model.inertias[frame.parentJoint] + pin.Inertia(m, where, np.zeros((3, 3)))
    return robot.with_model(model, {"payload_mass": m, "payload_offset": off.tolist()})


def with_scaled_inertias(robot: MobileManipulator, scale: float, links: Sequence[str] | None = None
                         ) -> MobileManipulator:
    """The robot with the masses and inertias of ``links`` (joint names; default: every body)
    multiplied by ``scale`` (centres of mass unchanged): a model error of ``scale - 1``.

    Raises:
        InputError: a scale that is not a finite number > 0.
        NameNotFound: an unknown joint name.
    """
    k = real_number(scale)  # a bool or a string is not a scale
    if not (math.isfinite(k) and k > 0):
        raise InputError(f"inertia scale must be a finite number > 0, got {scale!r}")
    model = robot.model.copy()
    if links is None:
        joints = list(range(1, model.njoints))
    else:
        joints = []
        for name in links:
            if not model.existJointName(name):
                raise NameNotFound("joint", name, list(model.names[1:]))
            joints.append(int(model.getJointId(name)))
    for j in joints:
        inertia = model.inertias[j]
        model.inertias[j] = pin.Inertia(k * inertia.mass, inertia.lever, k * inertia.inertia)
    return robot.with_model(model, {"inertia_scale": k, "links": list(links) if links else "all"})
