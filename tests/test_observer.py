"""The generalised-momentum observer: exact Pdot, first-order estimate dynamics, decoupling without a sensor."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from conftest import random_states
from test_invariants import along_motion, central_difference

from mm_pin import InputError, MobileManipulator
from mm_pin.control import DecouplingController
from mm_pin.disturbance import Pulse, Step
from mm_pin.observer import DiscreteMomentumObserver, MomentumObserver, force_estimate, momentum_rate_terms
from mm_pin.scenario import SIMULATION_I, simulation_one
from mm_pin.simulate import simulate
from mm_pin.trajectory import Line


@pytest.fixture(scope="module")
def paper() -> MobileManipulator:
    """The paper's robot."""
    return MobileManipulator.paper()


@pytest.mark.parametrize("name", ["paper", "tiago"])
def test_Pdot_zeta_is_the_derivative_of_P_along_the_motion(name):
    """``Pdot zeta`` from the Coriolis matrix equals a fourth-order central difference of
    ``P(q(s)) zeta`` along ``q(s) = integrate(q, s S zeta)``."""
    robot = MobileManipulator.from_name(name)
    rng = np.random.default_rng(11)
    for _ in range(5):
        coords = np.array(robot.home) + rng.uniform(-0.3, 0.3, robot.n_coordinates)
        q = robot.configuration_from_coordinates(coords)
        zeta = rng.normal(size=robot.nzeta)
        v = robot.lift(zeta)

        def P_zeta(s: float, q=q, v=v, zeta=zeta) -> np.ndarray:
            return robot.reduced_dynamics(pin.integrate(robot.model, q, s * v), zeta).P @ zeta

        h = 1e-3
        fd = (8 * (P_zeta(h) - P_zeta(-h)) - (P_zeta(2 * h) - P_zeta(-2 * h))) / (12 * h)
        p, Pdot_zeta, xi = momentum_rate_terms(robot, q, zeta)
        assert np.abs(Pdot_zeta - fd).max() < 1e-8 * (1.0 + np.abs(fd).max())
        assert np.allclose(xi, robot.reduced_dynamics(q, zeta).xi, rtol=1e-12, atol=1e-12)
        # the momentum P zeta, with the P of the reduced dynamics (the workspace's, another code path)
        assert np.allclose(p, robot.reduced_dynamics(q, zeta).P @ zeta, rtol=1e-12, atol=1e-12)


def test_residual_stays_at_rounding_level_without_a_disturbance(paper):
    """With ``w = 0`` and an exact model the residual stays below 1e-9 N m along Simulation I's run
    when the integral is integrated tightly (rtol 1e-12, atol 1e-14); what remains of ``r`` is the
    integrator's error on ``I`` times ``K_O``, so it grows as the tolerances are loosened."""
    ctrl = DecouplingController(paper, disturbance_estimate=MomentumObserver(paper, 100.0))
    tight = simulate(paper, ctrl, duration=6.0, rtol=1e-12, atol=1e-14)
    assert tight.completed and np.abs(tight.observer["r"]).max() < 1e-9
    loose = simulate(paper, ctrl, duration=6.0, rtol=1e-8, atol=1e-10)
    assert np.abs(loose.observer["r"]).max() > np.abs(tight.observer["r"]).max()


def test_constant_generalised_force_is_tracked_as_a_first_order_filter():
    """A constant ``D w`` switched on at t1 (a push at P0 along the heading while the platform runs
    straight, so ``D w = (r/2) F (1, 1, 0, 0)`` stays constant to 1e-10) gives
    ``r(t) = D w (1 - exp(-K_O (t - t1)))`` per component, to 1e-6."""
    from mm_pin import PaperParams

    robot = MobileManipulator.paper(PaperParams(yb=0.0))  # P_r on the platform's axis: no turning
    K, F, t1 = 20.0, 30.0, 0.5
    lx, ly = robot.reference_point
    start = (0.0, 0.0, 0.0, 0.0, 0.0, np.radians(45.0), np.radians(-90.0))  # end point on P_r, at rest
    task = Line((lx, ly), (0.4, 0.0))  # straight along the heading: phi stays 0
    ctrl = DecouplingController(robot, task, disturbance_estimate=MomentumObserver(robot, K))
    res = simulate(robot, ctrl, disturbance=Step((F, 0.0, 0.0, 0.0), t1), initial_coordinates=start, duration=1.5)
    # The estimate's lag leaves a small forward force that turns the platform a little (the arm
    # puts the centre of mass off the axis): phi stays below 1e-5 rad, so D w = (r/2) F cos(phi)
    # (1, 1, 0, 0) is constant to 1e-10 N m.
    assert res.completed and np.abs(res.coords[:, 2]).max() < 1e-5
    Dw = 0.5 * robot.r * F * np.array([1.0, 1.0, 0.0, 0.0])
    assert np.allclose(res.observer["Dw"][res.t > t1], Dw, rtol=0, atol=1e-10)
    expected = np.where((res.t > t1)[:, None], Dw * (1.0 - np.exp(-K * (res.t - t1)))[:, None], 0.0)
    assert np.abs(res.observer["r"] - expected).max() < 1e-6


@pytest.fixture(scope="module")
def gain_sweep(paper, simulation_one_runs):
    """Simulation I's undisturbed and uncompensated runs, and the estimated case for three gains (the
    default 100 1/s is Simulation I's own estimated case, shared through conftest)."""
    assert SIMULATION_I.observer_gain == 100.0
    base = simulation_one_runs
    estimated = {100.0: base["estimated"]}
    for K in (30.0, 300.0):
        scenario = dataclasses.replace(SIMULATION_I, observer_gain=K)
        estimated[K] = simulation_one(paper, scenario, cases=("estimated",))["estimated"]
    return base, estimated


def test_estimated_decoupling_improves_with_the_gain(gain_sweep):
    """The estimated case's deviation from the undisturbed run falls monotonically as K_O grows
    (roughly as 1/K_O), and over the uncompensated run's span (to its singular stop at 1.10 s) it is
    below the uncompensated deviation by more than 5 times at 100 1/s."""
    base, estimated = gain_sweep
    und, unc = base["undisturbed"], base["uncompensated"]
    residuals = [estimated[K].decoupling_residual(und) for K in sorted(estimated)]
    assert residuals[0] > residuals[1] > residuals[2]
    assert residuals[0] / residuals[2] > 5.0  # a tenfold gain: about a tenfold smaller residual
    n = len(unc.t)
    span = np.abs(estimated[100.0].y[:n] - und.y[:n]).max()
    assert unc.decoupling_residual(und) > 5.0 * span


def test_discrete_observer_converges_to_the_continuous_one(paper):
    """Fed the samples of a closed-loop run, the discrete observer's residual approaches the
    continuous observer's as its rate grows: 250, 500, 1000 samples/s, error shrinking each time."""
    ctrl = DecouplingController(paper, disturbance_estimate=MomentumObserver(paper, 50.0))
    res = simulate(paper, ctrl, disturbance=Pulse(), duration=1.6, dt=1e-3)
    errors = []
    for stride in (4, 2, 1):
        obs = DiscreteMomentumObserver(paper, 50.0, rate=1000.0 / stride)
        worst = 0.0
        for i in range(0, len(res.t), stride):
            q = paper.configuration_from_coordinates(res.coords[i])
            r = obs.update(q, res.zeta[i], res.tau[i])
            worst = max(worst, float(np.abs(r - res.observer["r"][i]).max()))
        errors.append(worst)
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 0.05 * np.abs(res.observer["Dw"]).max()


def test_force_estimate_names_what_is_identifiable(paper):
    """For the paper's robot ``D`` has rank 3: the end-point force is identifiable, the platform force
    only along the heading; a push along the heading is recovered exactly, a sideways one not at all."""
    q = paper.configuration(0.0, 0.0, 0.0, 0.0, 0.0, 0.6, -0.9)
    D = paper.reduced_dynamics(q, np.zeros(4)).D
    w = np.array([30.0, 0.0, 10.0, -20.0])
    est = force_estimate(D, D @ w)
    assert est.rank == 3
    assert est.identifiable.tolist() == [True, False, True, True]  # heading along x: Fv_x is, Fv_y is not
    assert np.allclose(est.w_hat, w, atol=1e-9)
    sideways = force_estimate(D, D @ np.array([0.0, 50.0, 0.0, 0.0]))
    assert np.allclose(sideways.w_hat, 0.0, atol=1e-9)


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda r: MomentumObserver(r, 0.0), "positive number"),
        (lambda r: MomentumObserver(r, float("nan")), "positive number"),
        (lambda r: MomentumObserver(r, [1.0, 2.0]), "4 positive numbers"),
        (lambda r: DiscreteMomentumObserver(r, 10.0, rate=0.0), "rate must be a finite number > 0"),
        (lambda r: DiscreteMomentumObserver(r, 10.0, rate=float("inf")), "rate must be a finite number > 0"),
        (lambda r: DiscreteMomentumObserver(r, 2000.0, rate=1000.0), "K_O / rate must be < 1"),
        (lambda r: DecouplingController(r, disturbance_estimate=MomentumObserver(MobileManipulator.paper())),
         "another robot"),
        (lambda r: DecouplingController(r, disturbance_estimate=DiscreteMomentumObserver(r)), "MomentumObserver"),
        (lambda r: DecouplingController(r, disturbance_estimate=MomentumObserver(r))(0.0, r.home, np.zeros(4)),
         "pass estimate=r"),
    ],
)
def test_bad_observer_input(paper, make, message):
    """Non-positive or NaN gains, a bad rate, an observer of another robot or of the wrong kind, and a
    missing estimate are InputErrors that say what is wrong."""
    with pytest.raises(InputError, match=message):
        make(paper)


def test_estimated_case_files_carry_the_observer_record(paper, tmp_path):
    """The estimated case's CSV has ``r``, ``Dw`` and ``w_hat`` columns that load back unchanged."""
    from mm_pin.simulate import SimulationResult

    scenario = dataclasses.replace(SIMULATION_I, duration=1.5)
    res = simulation_one(paper, scenario, cases=("estimated",))["estimated"]
    path = res.save_csv(tmp_path / "estimated.csv")
    header = path.read_text().splitlines()[0].split(",")
    assert {"r1", "r4", "Dw1", "w_hat4"} <= set(header)
    loaded = SimulationResult.load(path)
    for key in ("r", "Dw", "w_hat"):
        assert np.array_equal(loaded.observer[key], res.observer[key])


# Both observers from a moving start (the discrete one's algebra sample by sample); the options' bounds;
# the rank cut of the force estimate


def test_discrete_observer_steps_by_the_rectangle_rule_from_a_moving_start(robot):
    """From a moving state (``p(0) != 0``): ``r_0 = 0`` exactly, and
    ``r_1 = K (p_1 - p_0 - dt (Pdot zeta_0 + xi_0 + Q tau_0 + r_0))`` with ``p = P zeta`` and ``Pdot zeta``
    from a central difference of ``P`` along ``v = S zeta`` (not from the Coriolis matrix the observer uses);
    ``apply`` needs a ``measure`` before each call; ``samples`` counts the applied torques."""
    K, rate = np.array([20.0, 30.0, 40.0, 50.0]), 200.0
    obs = DiscreteMomentumObserver(robot, K, rate=rate)
    (c0, q0, z0), (c1, q1, z1) = random_states(robot, 2, seed=91)
    tau0 = np.array([1.5, -2.0, 0.7, 0.3])
    rd0, rd1 = robot.reduced_dynamics(q0, z0), robot.reduced_dynamics(q1, z1)
    p0, p1 = rd0.P @ z0, rd1.P @ z1
    assert np.abs(p0).max() > 0.5
    Pdot, bound = central_difference(lambda s: robot.reduced_dynamics(along_motion(robot, q0, z0, s), z0).P, 4e-3, 1)
    r0 = obs.measure(q0, z0)
    assert np.array_equal(r0, np.zeros(4))
    obs.apply(tau0)
    with pytest.raises(InputError, match="measure"):
        obs.apply(tau0)
    r1 = obs.update(q1, z1, tau0)
    expected = K * (p1 - p0 - (Pdot @ z0 + rd0.xi + rd0.Q @ tau0) / rate)
    assert np.abs(r1 - expected).max() <= K.max() / rate * (bound * np.abs(z0).sum() + 1e-9)
    assert obs.samples == 2
    # a loop that has the reduced dynamics passes them: the same residuals
    fed = DiscreteMomentumObserver(robot, K, rate=rate)
    assert np.array_equal(fed.r, np.zeros(4))  # before any sample
    with pytest.raises(InputError, match="measure"):
        fed.apply(tau0)
    assert np.array_equal(fed.measure(q0, z0, rd0), np.zeros(4))
    fed.apply(tau0)
    assert np.abs(fed.measure(q1, z1, rd1) - r1).max() <= 1e-12 * np.abs(r1).max()


def test_continuous_observer_from_a_moving_start_sees_no_force(robot):
    """Started moving (``p(0) = P zeta(0) != 0``) with no force acting, the continuous observer's residual
    stays at integration level (it estimates ``D w = 0``); both observers describe themselves exactly."""
    obs = MomentumObserver(robot, 80.0)
    zeta0 = np.array([1.5, 0.5, -0.8, 0.6])
    res = simulate(robot, DecouplingController(robot, disturbance_estimate=obs), initial_zeta=zeta0, duration=0.3)
    p0 = robot.reduced_dynamics(robot.configuration(*robot.home), zeta0).P @ zeta0
    assert res.completed and np.abs(p0).max() > 0.1
    assert np.abs(res.observer["r"]).max() < 1e-6 and np.array_equal(res.observer["Dw"], np.zeros((31, 4)))
    assert obs.describe() == {"kind": "continuous", "gain": [80.0] * 4}
    assert DiscreteMomentumObserver(robot, (10, 20, 30, 40), rate=500.0).describe() == {
        "kind": "discrete", "gain": [10.0, 20.0, 30.0, 40.0], "rate": 500.0}


def test_discrete_observer_needs_gain_over_rate_below_one(robot):
    """``K_O / rate`` must be below 1: exactly 1 is refused, just below accepted; bad gains and rates
    are InputErrors naming them with their unit."""
    with pytest.raises(InputError, match="K_O / rate must be < 1"):
        DiscreteMomentumObserver(robot, (10.0, 10.0, 10.0, 1000.0), rate=1000.0)
    assert DiscreteMomentumObserver(robot, 999.0, rate=1000.0).dt == 1e-3
    with pytest.raises(InputError, match=r"^observer gain \[1/s\] must be"):
        DiscreteMomentumObserver(robot, -5.0)
    with pytest.raises(InputError, match=r"^observer rate must be a finite number > 0 \[1/s\]"):
        DiscreteMomentumObserver(robot, 5.0, rate=0.0)


def test_bad_continuous_observer_gain_is_named_with_its_unit(robot):
    """A bad continuous-observer gain is an InputError naming it with its unit."""
    with pytest.raises(InputError, match=r"^observer gain \[1/s\] must be"):
        MomentumObserver(robot, (1.0, 2.0, -3.0, 4.0))


def test_force_estimate_cuts_at_rcond_relative_to_the_largest_entry():
    """Singular values below ``rcond * max(1, max|D|)`` count as zero, above it they do not: for
    D = diag(10, 5e-10) the second force is not identifiable (cut at 1e-8); for D = diag(1.5, 1.8e-9)
    it is (cut at 1.5e-9), with its exact value recovered."""
    w = np.array([3.0, -4.0])
    low = force_estimate(np.diag([10.0, 5e-10]), np.diag([10.0, 5e-10]) @ w)
    assert low.rank == 1 and low.identifiable.tolist() == [True, False]
    assert low.w_hat[0] == pytest.approx(3.0, rel=1e-15) and low.w_hat[1] == 0.0
    high = force_estimate(np.diag([1.5, 1.8e-9]), np.diag([1.5, 1.8e-9]) @ w)
    assert high.rank == 2 and high.identifiable.tolist() == [True, True]
    assert high.w_hat == pytest.approx(w, rel=1e-12)
