"""A generalised-momentum observer of the disturbance's generalised force ``D w``.

The law of eqs. (11) and (13) needs the disturbance only through the generalised force it
produces, ``tau = Q^-1 (P u - xi - D w)``. With the reduced momentum ``p = P(q) zeta`` the
reduced model ``P zeta_dot = xi + Q tau + D w`` reads

.. math::

    \\dot p = \\dot P \\zeta + \\xi + Q \\tau + D w ,

so the residual

.. math::

    r(t) = K_O \\Big[ p(t) - p(0) - \\int_0^t (\\dot P \\zeta + \\xi + Q \\tau + r)\\, ds \\Big]

obeys ``r_dot = K_O (D w - r)``: a first-order filter of the unknown ``D w`` built from the
state and the applied torques only (no acceleration, no force sensor). ``Pdot`` must be
exact: ``P = S^T M S`` with ``S`` constant, so ``Pdot = S^T Mdot S`` and ``Mdot = C + C^T``
with Pinocchio's Coriolis matrix ``C(q, v)`` (``computeCoriolisMatrix``; the identity
``Mdot = C + C^T`` holds for the Christoffel ``C`` that Pinocchio computes).

Two forms:

* :class:`MomentumObserver`: the continuous observer. Its state is the integral
  ``I(t)``; :func:`mm_pin.simulate.simulate` integrates it with the plant when the
  controller is given ``disturbance_estimate=observer``.
* :class:`DiscreteMomentumObserver`: what a controller running at a fixed rate (1 kHz by
  default) computes from sampled ``q, zeta`` and the torques it applied (the integral by the
  rectangle rule, the torque held over each sample).

What is identifiable: ``r`` estimates the generalised force ``D w``, all the law needs. The
force itself, ``w_hat = D^+ r``, is determined only where ``D`` has full column rank. For a
differential-drive platform it never has: the platform force's component across the wheel
axle's normal, i.e. along the axle (sideways), does no work on any admissible motion (the
wheels' no-slip constraint absorbs it), so it leaves no trace in ``r``. :func:`force_estimate`
returns the minimum-norm estimate and which directions are identifiable.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pinocchio as pin

from .errors import InputError
from .vectors import positive_gains, positive_number
from .workspace import pdot_zeta  # the observer's known rate, one formula (public here too)

if TYPE_CHECKING:
    from .dynamics import ReducedDynamics
    from .model import MobileManipulator

__all__ = [
    "MomentumObserver",
    "DiscreteMomentumObserver",
    "ForceEstimate",
    "force_estimate",
    "momentum_rate_terms",
    "pdot_zeta",
    "DEFAULT_OBSERVER_GAIN",
    "DEFAULT_OBSERVER_RATE",
    "SUGGESTED_GAIN_PER_RATE",
    "check_sampling",
]

#: Default observer gain ``K_O`` [1/s]: a 10 ms time constant, 20 times faster than the PD
#: loop's double pole at -5 1/s (Kp = 25, Kv = 10), and ``K_O dt = 0.1`` at 1 kHz.
DEFAULT_OBSERVER_GAIN = 100.0
#: Default rate of the discrete observer [1/s].
DEFAULT_OBSERVER_RATE = 1000.0


#: ``K_O / rate`` of the default gain at the default rate: what :func:`check_sampling` suggests.
SUGGESTED_GAIN_PER_RATE = DEFAULT_OBSERVER_GAIN / DEFAULT_OBSERVER_RATE


def check_sampling(gain: float | np.ndarray, rate: float) -> None:
    """Check the discrete observer's sampling bound ``K_O / rate < 1`` (the rectangle rule is stable
    and monotone only below it) before a run starts.

    Raises:
        InputError: naming the gain, the rate and a gain that works (``0.1 rate``, the default's
            ratio at 1 kHz).
    """
    largest = float(np.max(gain))
    if largest / rate >= 1.0:
        raise InputError(f"observer gain {largest:g} 1/s is too large for {rate:g} samples/s: K_O / rate must be "
                         f"< 1 (it is {largest / rate:.3g}); a gain of {SUGGESTED_GAIN_PER_RATE * rate:g} 1/s works")


def momentum_rate_terms(robot: MobileManipulator, q: np.ndarray, zeta: np.ndarray,
                        data: pin.Data | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(p, Pdot zeta, xi)`` at ``(q, zeta)``: the momentum and the known part of its rate.

    ``Pdot zeta = S^T (C + C^T) S zeta`` from Pinocchio's Coriolis matrix at ``v = S zeta``,
    ``p = P zeta`` and ``xi = -S^T h`` (gravity included). Uses ``data`` (a separate
    ``robot.model.createData()`` by default), never ``robot.data``.
    """
    model = robot.model
    data = data if data is not None else model.createData()
    v = robot.S @ zeta
    Pdot_zeta = pdot_zeta(robot, q, zeta, data)
    pin.crba(model, data, q)
    M = np.triu(data.M) + np.triu(data.M, 1).T
    P = robot.S_T @ M @ robot.S
    h = pin.nonLinearEffects(model, data, q, v)
    return P @ zeta, Pdot_zeta, -(robot.S_T @ h)


class ForceEstimate(NamedTuple):
    """The force ``w`` reconstructed from a generalised force ``r = D w``.

    Attributes:
        w_hat: Minimum-norm ``w`` with ``D w_hat`` closest to ``r`` [N].
        identifiable: ``True`` where that component of ``w`` is determined by ``D w`` (the
            diagonal entry of the projector ``D^+ D`` is 1, to 1e-9): ``w_hat`` equals the true
            component there; elsewhere ``w_hat`` holds only its part in the row space of ``D``
            (for the platform force: its part along the heading, ``cos^2 phi`` of it for ``Fv_x``).
        rank: Rank of ``D``.
    """

    w_hat: np.ndarray
    identifiable: np.ndarray
    rank: int


def force_estimate(D: np.ndarray, r: np.ndarray, rcond: float = 1e-9) -> ForceEstimate:
    """``w_hat = D^+ r`` with what of ``w`` is identifiable from ``D`` (see the module docstring)."""
    pinv = np.linalg.pinv(D, rcond=rcond)
    projector = pinv @ D
    rank = int(np.linalg.matrix_rank(D, tol=rcond * max(1.0, float(np.abs(D).max()))))
    return ForceEstimate(pinv @ r, np.abs(np.diag(projector) - 1.0) < 1e-9, rank)


@dataclass
class MomentumObserver:
    """The continuous generalised-momentum observer, ``r_dot = K_O (D w - r)``.

    Its state is ``I(t) = int_0^t (Pdot zeta + xi + Q tau + r) ds``; with ``p0 = p(0)``,
    ``r = K_O (p - p0 - I)``. :func:`mm_pin.simulate.simulate` integrates ``I`` with the plant
    (``DecouplingController(..., disturbance_estimate=observer)``).

    Args:
        robot: The robot whose ``D w`` is observed.
        gain: ``K_O`` [1/s], a number or one per ``zeta`` entry.
    """

    robot: MobileManipulator
    gain: float | np.ndarray = DEFAULT_OBSERVER_GAIN

    def __post_init__(self) -> None:
        self.K = positive_gains("observer gain [1/s]", self.gain, self.robot.nzeta)
        self.workspace = self.robot.create_workspace()  # its own terms: never the controller's

    @property
    def size(self) -> int:
        """Size of the observer's state (``nzeta``)."""
        return int(self.robot.nzeta)

    def describe(self) -> dict[str, object]:
        """The observer's settings (for result metadata)."""
        return {"kind": "continuous", "gain": self.K.tolist()}

    def pdot_zeta(self, q: np.ndarray, zeta: np.ndarray) -> np.ndarray:
        """``Pdot zeta = S^T (C + C^T) S zeta`` alone (the simulator has ``P`` and ``xi`` already)."""
        return self.workspace.pdot_zeta(q, zeta)

    def residual(self, p: np.ndarray, p0: np.ndarray, integral: np.ndarray) -> np.ndarray:
        """``r = K_O (p - p0 - I)`` [N m]."""
        return self.K * (p - p0 - integral)

    def integral_rate(self, Pdot_zeta: np.ndarray, xi: np.ndarray, Q_tau: np.ndarray, r: np.ndarray) -> np.ndarray:
        """``dI/dt = Pdot zeta + xi + Q tau + r``."""
        return Pdot_zeta + xi + Q_tau + r


class DiscreteMomentumObserver:
    """The observer a controller runs at a fixed rate from sampled ``q, zeta`` and its torques.

    At each sample ``k`` (period ``dt = 1 / rate``): ``r_k = K_O (p_k - p_0 - I_k)`` and then
    ``I_{k+1} = I_k + dt (Pdot zeta + xi + Q tau + r)_k`` with the torque ``tau_k`` held over
    the sample (the controller's zero-order hold). Call :meth:`update` once per sample, in
    order, with the torque that will be applied until the next one.

    Args:
        robot: The robot.
        gain: ``K_O`` [1/s], a number or one per ``zeta`` entry.
        rate: Samples per second [1/s] (default 1 kHz); ``K_O / rate`` must be below 1 for
            the rectangle rule to be stable and monotone.
    """

    def __init__(self, robot: MobileManipulator, gain: float | np.ndarray = DEFAULT_OBSERVER_GAIN,
                 rate: float = DEFAULT_OBSERVER_RATE) -> None:
        self.robot = robot
        self.K = positive_gains("observer gain [1/s]", gain, robot.nzeta)
        self.rate = positive_number("observer rate", rate, "1/s")
        self.dt = 1.0 / self.rate
        check_sampling(self.K, self.rate)
        self.workspace = robot.create_workspace()  # its own terms: never the controller's
        self.reset()

    def describe(self) -> dict[str, object]:
        """The observer's settings (for result metadata)."""
        return {"kind": "discrete", "gain": self.K.tolist(), "rate": self.rate}

    def reset(self) -> None:
        """Forget every sample: the next :meth:`update` starts the observer."""
        self._p0: np.ndarray | None = None
        self._integral = np.zeros(self.robot.nzeta)
        self._known: np.ndarray | None = None
        self.r = np.zeros(self.robot.nzeta)
        self.samples = 0

    def update(self, q: np.ndarray, zeta: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Take one sample: the residual ``r_k`` [N m], then advance the integral with ``tau_k``."""
        r = self.measure(q, zeta)
        self.apply(tau)
        return r

    def measure(self, q: np.ndarray, zeta: np.ndarray, dynamics: ReducedDynamics | None = None) -> np.ndarray:
        """The residual ``r_k`` [N m] at sample ``k`` (before its torque is known): a closed loop
        calls this, computes ``tau_k`` with ``r_k``, then :meth:`apply`. A loop that has the
        reduced dynamics at ``(q, zeta)`` already passes them, so ``P`` and ``xi`` are not
        computed twice (only ``Pdot zeta`` is added)."""
        if dynamics is None:
            dynamics = self.workspace.dynamics(q, zeta)
        p, Pdot_zeta, xi = dynamics.P @ zeta, self.workspace.pdot_zeta(q, zeta), dynamics.xi
        if self._p0 is None:
            self._p0 = p
        self.r = self.K * (p - self._p0 - self._integral)
        self._known = Pdot_zeta + xi
        return self.r

    def apply(self, tau: np.ndarray) -> None:
        """Advance the integral over one sample with the torque ``tau_k`` held on it."""
        if self._known is None:
            raise InputError("call measure(q, zeta) before apply(tau)")
        self._integral = self._integral + self.dt * (self._known + self.robot.Q @ tau + self.r)
        self._known = None
        self.samples += 1
