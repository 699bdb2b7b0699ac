"""Physical invariants of the reduced model at random states and random parameters (hypothesis).

* ``P`` is symmetric positive definite;
* power balance ``d/dt (1/2 zeta^T P zeta) = zeta^T (Q tau + D w)``, pointwise (with
  ``dP/dt`` by central differences along ``v = S zeta``) and along simulated trajectories
  (energy change against the integrated power);
* ``Phi zeta`` and ``Phidot zeta`` are the first and second derivatives of ``y`` along the
  constrained motion with constant ``zeta`` (configurations advanced with ``pin.integrate``
  along ``v = S zeta``: ``S`` is constant, so that curve has ``zeta_dot = 0``).

Finite differences are Richardson-extrapolated central differences; their tolerance comes
from the differences themselves: the gap between the extrapolations at steps ``h`` and
``h / 2`` bounds the truncation error, and a rounding floor ``eps |f| / h^k`` is added.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pinocchio as pin
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from mm_pin import MobileManipulator, PaperParams

EPS = np.finfo(float).eps
SETTINGS = settings(deadline=None, max_examples=60, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def paper_params(draw: st.DrawFn) -> PaperParams:
    """Random valid parameters: every field moves, ``Ic > mc d^2`` and ``Iw <= 0.95 * 2 Im`` hold.

    ``Iw`` stays off the boundary ``2 Im``: see :func:`test_every_accepted_parameter_set_builds_a_robot`.
    """
    f = lambda lo, hi: draw(st.floats(lo, hi, allow_nan=False, allow_infinity=False))  # noqa: E731
    mc, d, im = f(10.0, 150.0), f(0.0, 0.2), f(0.005, 0.3)
    return PaperParams(
        r=f(0.03, 0.3), b=f(0.1, 0.4), l1=f(0.1, 0.8), l2=f(0.1, 0.8), m1=f(0.5, 10.0), m2=f(0.5, 10.0),
        mc=mc, mw=f(0.5, 8.0), Ic=mc * d**2 + f(0.3, 10.0), Im=im, Iw=2 * im * f(0.05, 0.95), d=d,
        xb=f(-0.2, 0.2), yb=f(-0.2, 0.2),
    )


def vectors(size: int, scale: float) -> st.SearchStrategy[np.ndarray]:
    """Float vectors with entries in ``[-scale, scale]`` on a grid of ``scale / 10^6`` (no subnormal noise)."""
    entry = st.integers(-10**6, 10**6).map(lambda k: k * scale * 1e-6)
    return st.lists(entry, min_size=size, max_size=size).map(np.array)


coordinates = st.tuples(vectors(2, 2.0), vectors(5, math.pi)).map(np.concatenate)


def along_motion(robot: MobileManipulator, q: np.ndarray, zeta: np.ndarray, s: float) -> np.ndarray:
    """The configuration reached from ``q`` after time ``s`` at constant ``v = S zeta`` (Lie-group integration).

    The planar root's arc is written out without cancellation: Pinocchio's SE(2) exponential
    forms ``(1 - cos t) / t`` directly, which loses the sideways drift when the turn ``t = omega s``
    is below ~1e-7 (it returns 0 at ``t = 1e-8``), an error ``|v| eps / |omega|`` that a second
    difference magnifies by ``1 / h^2``. Here ``1 - cos t = 2 sin^2(t / 2)``.
    """
    v = s * robot.lift(zeta)
    out = pin.integrate(robot.model, q, v)
    i, k = robot.root_q, robot.root_v
    vx, vy, t = v[k : k + 3]
    if t == 0.0:
        dx, dy = vx, vy
    else:
        sin_t, versine = math.sin(t) / t, 2.0 * math.sin(0.5 * t) ** 2 / t
        dx, dy = sin_t * vx - versine * vy, versine * vx + sin_t * vy
    x, y, c, sn = q[i : i + 4]
    out[i], out[i + 1] = x + c * dx - sn * dy, y + sn * dx + c * dy
    out[i + 2], out[i + 3] = c * math.cos(t) - sn * math.sin(t), sn * math.cos(t) + c * math.sin(t)
    return out


def central_difference(f: Callable[[float], np.ndarray], h: float, order: int) -> tuple[np.ndarray, float]:
    """First (``order=1``) or second (``order=2``) derivative at 0 by Richardson-extrapolated central differences.

    With ``D(s)`` the central difference at step ``s`` and ``R(s) = (4 D(s/2) - D(s)) / 3``
    (truncation ``O(s^4)``), returns ``R(h/2)`` and an error bound: ``|R(h) - R(h/2)|``
    (15 times ``R(h/2)``'s truncation error) plus a rounding floor ``10 eps max|f| / (h/4)^order``.
    """

    def diff(step: float) -> np.ndarray:
        if order == 1:
            return (f(step) - f(-step)) / (2 * step)
        return (f(step) - 2 * f(0.0) + f(-step)) / step**2

    d1, d2, d4 = diff(h), diff(h / 2), diff(h / 4)
    coarse, fine = (4 * d2 - d1) / 3, (4 * d4 - d2) / 3
    rounding = 10 * EPS * float(np.abs(f(0.0)).max()) / (h / 4) ** order
    return fine, float(np.abs(coarse - fine).max()) + rounding


@SETTINGS
@given(p=paper_params(), coords=coordinates, zeta=vectors(4, 3.0))
def test_P_is_symmetric_positive_definite(p, coords, zeta):
    """P is symmetric and positive definite for random parameters and states."""
    robot = MobileManipulator.paper(p)
    P = robot.reduced_dynamics(robot.configuration(*coords), zeta).P
    assert np.abs(P - P.T).max() <= 1e-14 * np.abs(P).max()
    assert np.linalg.eigvalsh(P).min() > 0.0


@SETTINGS
@given(p=paper_params(), coords=coordinates, zeta=vectors(4, 3.0), tau=vectors(4, 5.0), w=vectors(4, 50.0))
def test_power_balance_pointwise(p, coords, zeta, tau, w):
    """d/dt(1/2 zeta^T P zeta) = zeta^T (Q tau + D w), with dP/dt by central differences along v = S zeta."""
    robot = MobileManipulator.paper(p)
    q = robot.configuration(*coords)
    rd = robot.reduced_dynamics(q, zeta)
    zeta_dot = robot.forward_dynamics(q, zeta, tau, w)

    def P_at(s: float) -> np.ndarray:
        return robot.reduced_dynamics(along_motion(robot, q, zeta, s), zeta).P

    P_dot, bound = central_difference(P_at, 4e-3, order=1)
    energy_rate = zeta @ rd.P @ zeta_dot + 0.5 * zeta @ P_dot @ zeta
    power = zeta @ (rd.Q @ tau + rd.D @ w)
    # rounding of the terms themselves: 1e-13 of their magnitudes
    scale = np.abs(zeta) @ (np.abs(rd.P @ zeta_dot) + np.abs(rd.Q @ tau) + np.abs(rd.D @ w)) + np.abs(P_dot).max() * (
        zeta @ zeta)
    assert abs(energy_rate - power) <= 0.5 * bound * (zeta @ zeta) + 1e-13 * scale


@settings(deadline=None, max_examples=8)
@given(p=paper_params(), coords=coordinates, zeta=vectors(4, 2.0), tau=vectors(4, 2.0), w=vectors(4, 20.0))
def test_power_balance_along_trajectory(p, coords, zeta, tau, w):
    """Over a simulated second, the change of 1/2 zeta^T P zeta equals the integral of zeta^T (Q tau + D w)."""
    assume(np.abs(zeta).max() > 0.1 and np.abs(w).max() > 1.0)
    robot = MobileManipulator.paper(p)

    def inputs(t: float) -> tuple[np.ndarray, np.ndarray]:
        return tau * math.cos(2.0 * t), w * math.sin(3.0 * t) ** 2

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        c, z = x[:7], x[7:11]
        q = robot.configuration_from_coordinates(c)
        rd = robot.reduced_dynamics(q, z)
        u, f = inputs(t)
        generalised = rd.Q @ u + rd.D @ f
        acc = np.linalg.solve(rd.P, rd.xi + generalised)
        return np.concatenate((robot.coordinate_rates(c, z), acc, [z @ generalised, abs(z @ generalised)]))

    def energy(x: np.ndarray) -> float:
        P = robot.reduced_dynamics(robot.configuration_from_coordinates(x[:7]), x[7:11]).P
        return 0.5 * x[7:11] @ P @ x[7:11]

    x0 = np.concatenate((coords, zeta, [0.0, 0.0]))
    sol = solve_ivp(rhs, (0.0, 1.0), x0, method="DOP853", rtol=1e-11, atol=1e-11)
    assert sol.success, sol.message
    x1 = sol.y[:, -1]
    residual = energy(x1) - energy(x0) - x1[11]
    # DOP853 at rtol = 1e-11 keeps the state to ~1e-10 relative; 1e-8 of the energy scale is a 100x margin.
    assert abs(residual) <= 1e-8 * (energy(x0) + x1[12] + 1e-6)


@SETTINGS
@given(p=paper_params(), coords=coordinates, zeta=vectors(4, 3.0))
def test_Phi_is_the_derivative_of_y(p, coords, zeta):
    """Phi zeta equals the central difference of y along the constrained motion v = S zeta."""
    assume(np.abs(zeta).max() > 0.1)
    robot = MobileManipulator.paper(p)
    q = robot.configuration(*coords)
    fd, bound = central_difference(lambda s: robot.outputs(along_motion(robot, q, zeta, s), zeta).y, 4e-3, 1)
    assert np.abs(robot.outputs(q, zeta).Phi @ zeta - fd).max() <= bound


@SETTINGS
@given(p=paper_params(), coords=coordinates, zeta=vectors(4, 3.0))
def test_Phidot_zeta_is_the_second_derivative_of_y(p, coords, zeta):
    """Phidot_zeta equals the second central difference of y along v = S zeta (where zeta_dot = 0)."""
    assume(np.abs(zeta).max() > 0.1)
    robot = MobileManipulator.paper(p)
    q = robot.configuration(*coords)
    fd, bound = central_difference(lambda s: robot.outputs(along_motion(robot, q, zeta, s), zeta).y, 1e-2, 2)
    assert np.abs(robot.outputs(q, zeta).Phidot_zeta - fd).max() <= bound


@SETTINGS
@given(p=paper_params(), coords=coordinates, zeta=vectors(4, 3.0))
def test_zeta_is_constant_along_the_probe_curve(p, coords, zeta):
    """Along q(s) = integrate(q, s S zeta) the heading, wheel and joint angles advance at the constant rates of zeta."""
    robot = MobileManipulator.paper(p)
    q_far = along_motion(robot, robot.configuration(*coords), zeta, 0.3)
    c0, c1 = robot.coordinates(robot.configuration(*coords)), robot.coordinates(q_far)
    turned = (c1[2:] - c0[2:] - 0.3 * robot.coordinate_rates(c0, zeta)[2:] + math.pi) % (2 * math.pi) - math.pi
    assert np.abs(turned).max() < 1e-12


def test_every_accepted_parameter_set_builds_a_robot():
    """A PaperParams on the boundary Iw = 2 Im (which it accepts) builds a robot."""
    im = 0.1665291196504773
    MobileManipulator.paper(PaperParams(Im=im, Iw=2 * im))
