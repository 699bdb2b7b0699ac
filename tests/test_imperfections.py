"""Imperfections a real controller meets: sampled control, delay, noise, saturation, model mismatch."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mm_pin import InputError, MobileManipulator, NameNotFound
from mm_pin.control import DecouplingController
from mm_pin.disturbance import Pulse
from mm_pin.imperfections import MAX_NOISE_STD, MeasurementNoise, torque_limits
from mm_pin.observer import MomentumObserver
from mm_pin.simulate import simulate

DURATION = 2.5  # [s]: the pulse acts for 1 < t < 2


@pytest.fixture(scope="module")
def paper() -> MobileManipulator:
    """The paper's robot."""
    return MobileManipulator.paper()


@pytest.fixture(scope="module")
def continuous(paper):
    """Simulation I's disturbed and undisturbed runs with continuous control, 2.5 s."""
    return (simulate(paper, DecouplingController(paper), disturbance=Pulse(), duration=DURATION),
            simulate(paper, DecouplingController(paper), duration=DURATION))


def _pair(plant, controller_robot, observer_gain=None, **options):
    """Disturbed and matching undisturbed runs under the same imperfections (a fresh controller each)."""
    def run(disturbance):
        observer = MomentumObserver(controller_robot, observer_gain) if observer_gain else None
        ctrl = DecouplingController(controller_robot, disturbance_estimate=observer)
        return simulate(plant, ctrl, disturbance=disturbance, duration=DURATION, **options)

    return run(Pulse()), run(None)


@pytest.fixture(scope="module")
def sampled_500(paper):
    """The measured-force pair sampled at 500/s without delay (shared by the rate and the delay tests)."""
    return _pair(paper, paper, control_rate=500.0)


def test_no_imperfection_changes_nothing(paper, continuous, simulation_one_runs):
    """An unlimited torque limit and a zero payload give bit-identical results to the ideal run, and the
    full Simulation I run keeps the README's numbers: a decoupling residual at the rounding level
    (1.7e-10 m) and the singular stop of the uncompensated case at t = 1.102 s."""
    ideal, _ = continuous
    same = simulate(paper.with_payload(0.0), DecouplingController(paper), disturbance=Pulse(), duration=DURATION,
                    torque_limit=np.inf)
    for a, b in ((ideal.y, same.y), (ideal.tau, same.tau), (ideal.coords, same.coords)):
        assert np.array_equal(a, b)
    assert np.array_equal(same.clipped_fraction, np.zeros(4))
    full = simulation_one_runs
    # rounding of a 6 s run: 1.65e-10 and 1.68e-10 m on two CPUs; its last digits depend on the CPU,
    # the BLAS build and the backend, so a bound (3 times the README's 1.7e-10 m), not the digits
    assert full["disturbed"].decoupling_residual(full["undisturbed"]) < 5e-10
    # the first accepted solver step past cond(Phi) = 1e4 (1.10187 s here): the README's 1.102 s to
    # the millisecond it is given to; rounding moves it by far less
    assert abs(full["uncompensated"].stop_time - 1.102) < 1e-3


def test_sampled_control_converges_to_continuous(paper, continuous, sampled_500):
    """At 250, 500 and 1000 samples/s the outputs approach the continuous run's, about as 1/rate
    (halving the period halves the gap to within 10 %); at 1 kHz they are within 1e-2 m."""
    d, _ = continuous
    gaps = []
    for rate in (250.0, 500.0, 1000.0):
        res = (sampled_500[0] if rate == 500.0 else
               simulate(paper, DecouplingController(paper), disturbance=Pulse(), duration=DURATION, control_rate=rate))
        assert res.completed
        gaps.append(float(np.abs(res.y - d.y).max()))
    assert gaps[0] > gaps[1] > gaps[2] and gaps[2] < 1e-2
    assert 1.8 < gaps[0] / gaps[1] < 2.2 and 1.8 < gaps[1] / gaps[2] < 2.2


def test_delay_makes_the_push_felt(paper, sampled_500):
    """With the measured force, the decoupling residual at 500 samples/s grows with the measurement
    delay: 0, 2, 4 samples."""
    residuals = []
    for delay in (0, 2, 4):
        d, u = sampled_500 if delay == 0 else _pair(paper, paper, control_rate=500.0, delay=delay)
        residuals.append(d.decoupling_residual(u))
    assert residuals[0] < residuals[1] < residuals[2]
    assert residuals[2] > 2.0 * residuals[0]


def test_unknown_payload_breaks_tracking_not_the_measured_decoupling(paper):
    """A payload the controller does not know (0.5, 1, 2 kg at the end point): with the measured
    force the push still cancels exactly (residual < 1e-10 m: the force enters through the kinematic
    D, which the model has right), while the tracking error grows with the payload; with the
    observer, which sees the model error as part of D w, the decoupling residual grows with it."""
    measured, tracking, observed = [], [], []
    for mass in (0.5, 1.0, 2.0):
        plant = paper.with_payload(mass)
        d, u = _pair(plant, paper)
        measured.append(d.decoupling_residual(u))
        tracking.append(float(np.abs(u.e[u.t > 1.0]).max()))
        d_o, u_o = _pair(plant, paper, observer_gain=100.0)
        observed.append(d_o.decoupling_residual(u_o))
    assert max(measured) < 1e-10
    assert tracking[0] < tracking[1] < tracking[2]
    assert observed[0] < observed[1] < observed[2]


def test_known_payload_is_exact_again(paper, continuous):
    """With the payload in the controller's model too, each error follows the PD solution: the
    late errors equal the ideal robot's to 1e-6 m, and the push is decoupled to 1e-8 m."""
    plant = paper.with_payload(2.0)
    d, u = _pair(plant, plant)
    _, ideal = continuous
    assert d.decoupling_residual(u) < 1e-8
    assert np.abs(u.e - ideal.e).max() < 1e-6


def test_scaled_inertias_change_the_plant_only(paper, continuous):
    """A 10 % inertia error on the plant: the nominal controller tracks worse than on the exact plant,
    and the plant's total mass is 1.1 times the nominal."""
    plant = paper.with_scaled_inertias(1.1)
    assert plant.total_mass() == pytest.approx(1.1 * paper.total_mass())
    assert paper.total_mass() == pytest.approx(MobileManipulator.paper().total_mass())
    u = simulate(plant, DecouplingController(paper), duration=DURATION)
    _, ideal = continuous
    assert np.abs(u.e - ideal.e).max() > 1e-4


def test_saturation_clips_and_counts(paper):
    """With a 30 N m limit the applied torques never exceed it, some are clipped (the fraction is
    reported per input); sampled at 500/s the same holds for the held torques."""
    for options in ({}, {"control_rate": 500.0}):
        res = simulate(paper, DecouplingController(paper), disturbance=Pulse(), duration=DURATION, torque_limit=30.0,
                       **options)
        finite = np.isfinite(res.tau)
        assert np.abs(res.tau[finite]).max() <= 30.0
        assert res.clipped_fraction is not None and 0.0 < res.clipped_fraction.max() <= 1.0
        assert res.metadata["imperfections"]["torque_limit"] == [30.0] * 4


def test_noise_is_seeded(paper):
    """The same seed gives the same noisy run; another seed another; the noise reaches the outputs."""
    def run(seed):
        noise = MeasurementNoise(q_std=1e-4, zeta_std=1e-3, seed=seed)
        return simulate(paper, DecouplingController(paper), duration=0.5, control_rate=500.0, noise=noise)

    a, b, c = run(1), run(1), run(2)
    clean = simulate(paper, DecouplingController(paper), duration=0.5, control_rate=500.0)
    assert np.array_equal(a.y, b.y) and not np.array_equal(a.y, c.y)
    assert np.abs(a.y - clean.y).max() > 1e-7


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"control_rate": 0.0}, r"control_rate must be a finite number > 0 \[1/s\]"),
        ({"control_rate": float("nan")}, "control_rate must be a finite number > 0"),
        ({"control_rate": "fast"}, "control_rate must be a finite number > 0"),
        ({"control_rate": 1e9}, "more than 1e7 control samples"),
        ({"control_rate": 100.0, "delay": -1}, "delay must be a whole number"),
        ({"control_rate": 100.0, "delay": 1.5}, "delay must be a whole number"),
        ({"delay": 2}, "need sampled control"),
        ({"noise": MeasurementNoise(zeta_std=1e-3)}, "need sampled control"),
        ({"control_rate": 100.0, "noise": MeasurementNoise(zeta_std=-1.0)}, "zeta_std must be a standard deviation"),
        ({"control_rate": 100.0, "noise": MeasurementNoise(q_std=[1.0, 2.0])}, "q_std must be"),
        ({"control_rate": 100.0, "noise": MeasurementNoise(seed=-3)}, "seed must be an integer"),
        ({"control_rate": 100.0, "noise": 0.1}, "noise must be a MeasurementNoise"),
        ({"torque_limit": 0.0}, "torque_limit must be a number > 0"),
        ({"torque_limit": [10.0, 10.0]}, "torque_limit must be a number > 0 or 4"),
        ({"torque_limit": float("nan")}, "torque_limit must be"),
    ],
)
def test_bad_imperfection_options(paper, options, message):
    """Bad rates, delays, noise, limits are InputErrors naming the option."""
    with pytest.raises(InputError, match=message):
        simulate(paper, DecouplingController(paper), duration=0.1, **options)


def test_bad_mismatch(paper):
    """A negative payload, a zero scale, an unknown link, and a plant with other joints are errors."""
    with pytest.raises(InputError, match="payload mass"):
        paper.with_payload(-1.0)
    with pytest.raises(InputError, match="payload offset"):
        paper.with_payload(1.0, offset=(0.0, 0.0))
    with pytest.raises(InputError, match="inertia scale"):
        paper.with_scaled_inertias(0.0)
    with pytest.raises(NameNotFound, match="nope"):
        paper.with_scaled_inertias(1.1, links=["nope"])
    tiago = MobileManipulator.example("tiago")
    with pytest.raises(InputError, match="does not have the plant's joints"):
        simulate(tiago, DecouplingController(paper), duration=0.1)


def test_observer_with_delay_follows_the_delayed_measurements(paper, continuous):
    """A sampled observer with delayed measurements pairs each measurement with the torque applied at
    its own sample: with 2 samples of delay at 500/s its residual stays within 1.5 times the
    undelayed one (pairing the delayed state with the current torque made the loop diverge)."""
    def pushed(delay):
        ctrl = DecouplingController(paper, disturbance_estimate=MomentumObserver(paper, 100.0))
        return simulate(paper, ctrl, disturbance=Pulse(), duration=DURATION, control_rate=500.0, delay=delay)

    base, late = pushed(0), pushed(2)
    assert base.completed and late.completed
    _, ideal = continuous
    assert base.decoupling_residual(ideal) < late.decoupling_residual(ideal) < 1.5 * base.decoupling_residual(ideal)


# The noise is exactly the documented draw; model errors on named links and at a given point; torque
# limits clip exactly, on both sides; the options' bounds


def test_noise_is_the_documented_gaussian_draw():
    """``sample`` adds ``q_std * N(0, 1)`` then ``zeta_std * N(0, 1)`` from ``numpy.random.default_rng(seed)``,
    starting itself on first use; ``start`` restarts the stream; seeds are integers >= 0 (0 included)."""
    coords, zeta = np.linspace(-1.0, 1.0, 7), np.array([0.5, -0.5, 2.0, 3.0])
    q_std, z_std = np.array([1e-3, 2e-3, 3e-3, 0.0, 0.0, 4e-3, 5e-3]), 0.25
    for seed in (0, 7):
        rng = np.random.default_rng(seed)
        first = (coords + q_std * rng.standard_normal(7), zeta + z_std * rng.standard_normal(4))
        second = (coords + q_std * rng.standard_normal(7), zeta + z_std * rng.standard_normal(4))
        noise = MeasurementNoise(q_std=q_std, zeta_std=z_std, seed=seed)
        for want in (first, second):
            got = noise.sample(coords, zeta)
            assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
        noise.start(7, 4)
        assert np.array_equal(noise.sample(coords, zeta)[1], first[1])
    assert MeasurementNoise(q_std=0.5, zeta_std=(1, 2, 3, 4), seed=3).describe() == {
        "q_std": [0.5], "zeta_std": [1.0, 2.0, 3.0, 4.0], "seed": 3}
    for bad in (-1, True, 1.5):
        with pytest.raises(InputError, match="seed"):
            MeasurementNoise(seed=bad).start(7, 4)


def test_noise_description_is_floats():
    """Standard deviations given as integers are described as floats (JSON metadata of one type)."""
    described = MeasurementNoise(q_std=1, zeta_std=[0, 2, 0, 1], seed=4).describe()
    assert described == {"q_std": [1.0], "zeta_std": [0.0, 2.0, 0.0, 1.0], "seed": 4}
    assert all(type(x) is float for x in described["q_std"] + described["zeta_std"])


def test_noise_bound_is_inclusive():
    """A standard deviation of exactly MAX_NOISE_STD is accepted, the next float above is refused."""
    MeasurementNoise(q_std=MAX_NOISE_STD, zeta_std=MAX_NOISE_STD).start(7, 4)
    with pytest.raises(InputError):
        MeasurementNoise(zeta_std=(0.0, 0.0, math.nextafter(MAX_NOISE_STD, math.inf), 0.0)).start(7, 4)


def test_scaled_inertias_change_the_named_links_only(robot):
    """Scaling the elbow's link by 2 adds exactly m2 = 4 kg and doubles that link's rotational inertia
    only; a scale below 1 is a valid model error; the change is recorded with the link names."""
    jid = robot.model.getJointId("arm_joint2")
    heavy = robot.with_scaled_inertias(2.0, ["arm_joint2"])
    assert heavy.total_mass() == pytest.approx(robot.total_mass() + 4.0, abs=1e-12)
    assert np.allclose(heavy.model.inertias[jid].inertia, 2.0 * robot.model.inertias[jid].inertia, rtol=0, atol=1e-15)
    others = [j for j in range(robot.model.njoints) if j != jid]
    assert all(heavy.model.inertias[j] == robot.model.inertias[j] for j in others)
    assert heavy.source["modified"][-1] == {"inertia_scale": 2.0, "links": ["arm_joint2"]}
    light = robot.with_scaled_inertias(0.5)
    assert light.total_mass() == pytest.approx(0.5 * robot.total_mass(), rel=1e-14)
    assert light.source["modified"][-1] == {"inertia_scale": 0.5, "links": "all"}
    for bad in ("heavy", 0.0, -1.0, float("inf")):
        with pytest.raises(InputError, match="inertia scale"):
            robot.with_scaled_inertias(bad)
    with pytest.raises(NameNotFound):
        robot.with_scaled_inertias(2.0, ["no_such_joint"])


def test_payload_is_a_point_mass_at_the_offset_from_the_end_frame(robot):
    """2 kg at 0.1 m along the end frame's y: link 2 (4 kg, centre at 0.2 m, end point at 0.4 m along its
    joint frame's x) weighs 6 kg with its centre at ((4 * 0.2 + 2 * 0.4) / 6, 2 * 0.1 / 6, 0); the change
    is recorded; a mass that is not a number and a malformed offset are InputErrors naming them."""
    jid = robot.model.getJointId("arm_joint2")
    plant = robot.with_payload(2.0, (0.0, 0.1, 0.0))
    link = plant.model.inertias[jid]
    assert link.mass == pytest.approx(6.0, abs=1e-12)
    assert np.allclose(link.lever, [1.6 / 6.0, 0.2 / 6.0, 0.0], rtol=0, atol=1e-14)
    assert plant.total_mass() == pytest.approx(robot.total_mass() + 2.0, abs=1e-12)
    assert plant.source["modified"][-1] == {"payload_mass": 2.0, "payload_offset": [0.0, 0.1, 0.0]}
    with pytest.raises(InputError, match="payload mass"):
        robot.with_payload("two")
    with pytest.raises(InputError, match=r"^payload offset must have shape \(3,\)"):
        robot.with_payload(1.0, (0.0, 0.1))


def test_a_plant_scales_the_links_then_carries_the_payload_at_its_own_mass(robot):
    """``plant_of``: no payload and a scale of 1 give the robot itself; a scale and a payload give the links
    scaled plus the payload's unscaled mass, with both changes recorded in that order; a bad mass or scale
    is an InputError naming it."""
    from mm_pin.imperfections import plant_of

    assert plant_of(robot) is robot
    plant = plant_of(robot, payload_mass=2.0, payload_offset=(0.0, 0.1, 0.0), inertia_scale=0.5)
    assert plant.total_mass() == pytest.approx(0.5 * robot.total_mass() + 2.0, rel=1e-14)
    assert plant.source["modified"][-2:] == [{"inertia_scale": 0.5, "links": "all"},
                                             {"payload_mass": 2.0, "payload_offset": [0.0, 0.1, 0.0]}]
    for bad, name in ((math.nan, "inertia scale"), ("1.5", "inertia scale"), (True, "inertia scale")):
        with pytest.raises(InputError, match=name):
            plant_of(robot, inertia_scale=bad)
    for bad in (-1.0, math.inf, "2"):
        with pytest.raises(InputError, match="payload mass"):
            plant_of(robot, payload_mass=bad)


def test_torque_limits_clip_both_ways(robot):
    """With limits (40, 8, 10, 5) N m the recorded torques are the law's torques at the recorded states,
    clipped to [-limit, limit]: both bounds are met, the counts say how often."""
    limits = np.array([40.0, 8.0, 10.0, 5.0])
    ctrl = DecouplingController(robot)
    push = Pulse((30, -20, 10, 15), 0.1, 0.3)
    res = simulate(robot, ctrl, duration=0.4, torque_limit=limits, disturbance=push)
    assert res.completed
    law = np.array([ctrl(t, c, z, w).tau for t, c, z, w in zip(res.t, res.coords, res.zeta, res.w_measured,
                                                                 strict=True)])
    assert np.abs(res.tau - np.clip(law, -limits, limits)).max() < 1e-9
    assert np.all(np.abs(res.tau) <= limits)
    for k in (1, 2, 3):
        assert np.any(res.tau[:, k] == limits[k]) and np.any(res.tau[:, k] == -limits[k])
    assert np.array_equal(res.clipped_fraction, np.mean(np.abs(law) > limits, axis=0))


def test_torque_limits_are_one_for_all_inputs_or_one_each():
    """One number for all inputs or one each, ``inf`` for none; anything else is refused with the unit."""
    assert torque_limits(None, 4) is None
    assert torque_limits(2, 3).tolist() == [2.0, 2.0, 2.0]
    assert torque_limits([1.5, float("inf")], 2).tolist() == [1.5, float("inf")]
    for bad in (-1.0, 0.0, [1.0, 2.0], float("nan")):
        with pytest.raises(InputError, match=r"^torque_limit must be a number > 0 or 3 of them \[N m\], got"):
            torque_limits(bad, 3)


def test_a_delayed_sampled_observer_is_the_discrete_observer_fed_each_measurement_with_its_own_torque(robot):
    """Sampled at 20 Hz with a two-sample delay, the run's observer residual at ``t_k`` is the discrete observer's
    after the measurements of ``t_0 .. t_{k-2}``, each paired with the torque held from that sample on (zero before
    the first measurement arrives); the final time keeps the last sample's. A short run: the long runs above state
    what this pairing buys."""
    from mm_pin.observer import DiscreteMomentumObserver, MomentumObserver

    rate, delay = 20.0, 2
    ctrl = DecouplingController(robot, disturbance_estimate=MomentumObserver(robot, 10.0))
    res = simulate(robot, ctrl, disturbance=Pulse((30.0, -20.0, 10.0, 5.0), 0.05, 0.2), duration=0.3, dt=1 / rate,
                   control_rate=rate, delay=delay, backend="reference")
    assert res.completed and len(res.t) == 7
    replay = DiscreteMomentumObserver(robot, 10.0, rate=rate)
    expected = []
    for k in range(len(res.t) - 1):
        j = k - delay
        if j < 0:
            expected.append(np.zeros(robot.nzeta))
            continue
        q = robot.configuration_from_coordinates(res.coords[j])
        expected.append(replay.update(q, res.zeta[j], res.tau[j]).copy())
    expected.append(expected[-1])
    r = res.observer["r"]
    assert np.max(np.abs(expected[-1])) > 1.0  # the push is felt by the end
    assert np.max(np.abs(r - np.array(expected))) < 1e-9


def test_a_mismatched_plants_energies_are_the_plants_own(robot):
    """With a payload the controller does not know, the recorded kinetic and potential energies are the plant's:
    the power balance closes on them to integration error (1e-6 J against a kinetic energy of joules), and the
    kinetic energy is the plant's ``1/2 zeta^T P zeta`` at each sample, not the controller's model's."""
    plant = robot.with_payload(2.0)
    res = simulate(plant, DecouplingController(robot), disturbance=Pulse((30.0, -20.0, 10.0, 5.0), 0.05, 0.15),
                   duration=0.2, dt=0.05, backend="reference")
    assert res.completed and np.max(res.kinetic) > 0.1
    assert res.power_balance_residual() < 1e-6
    i = len(res.t) - 1
    P_plant = plant.create_workspace().terms(res.coords[i], res.zeta[i])[0].P
    P_model = robot.create_workspace().terms(res.coords[i], res.zeta[i])[0].P
    assert res.kinetic[i] == pytest.approx(0.5 * res.zeta[i] @ P_plant @ res.zeta[i], rel=1e-12)
    assert abs(res.zeta[i] @ (P_plant - P_model) @ res.zeta[i]) > 1e-3


def test_a_continuous_observer_on_a_mismatched_plant_starts_from_its_models_momentum(robot):
    """The continuous observer's residual ``K (P zeta - p0 - I)`` uses the controller's model for ``P``, so its
    ``p0`` is the model's momentum at the start: from a moving start on a plant with a payload the residual is zero
    at t = 0 (the plant's momentum there would give it ``K (P_model - P_plant) zeta0``)."""
    from mm_pin.observer import MomentumObserver

    plant = robot.with_payload(2.0)
    ctrl = DecouplingController(robot, disturbance_estimate=MomentumObserver(robot, 10.0))
    zeta0 = np.array([1.0, -0.5, 0.8, -0.6])
    res = simulate(plant, ctrl, initial_zeta=zeta0, duration=0.05, dt=0.05, backend="reference")
    assert res.completed
    assert np.max(np.abs(res.observer["r"][0])) < 1e-12
    P_plant = plant.create_workspace().terms(res.coords[0], zeta0)[0].P
    P_model = robot.create_workspace().terms(res.coords[0], zeta0)[0].P
    assert np.max(np.abs(10.0 * (P_model - P_plant) @ zeta0)) > 1e-2
