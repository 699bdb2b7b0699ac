"""The MuJoCo plant: the same closed loop against contact physics (docs/mujoco.md)."""

from __future__ import annotations

import dataclasses
import json
import sys

import numpy as np
import pinocchio as pin
import pytest

from mm_pin import MobileManipulator
from mm_pin.control import DecouplingController
from mm_pin.disturbance import Pulse
from mm_pin.errors import InputError, MissingDependency
from mm_pin.scenario import SIMULATION_I, simulation_one
from mm_pin.simulate import SimulationResult
from mm_pin.trajectory import Line

mujoco = pytest.importorskip("mujoco")  # in the test extra; CI installs it

from mm_pin import mujoco_plant as mp  # noqa: E402

SHORT = dataclasses.replace(SIMULATION_I, duration=2.5)


@pytest.fixture(scope="module")
def paper():
    return MobileManipulator.paper()


def _controller(robot, scenario=SIMULATION_I, **kw):
    return DecouplingController(robot, Line(scenario.line_start, scenario.line_velocity), kp=scenario.kp,
                                kv=scenario.kv, **kw)


@pytest.mark.parametrize("name", ["paper", "tiago"])
def test_mass_properties_equal_pinocchio_body_by_body(name):
    robot = MobileManipulator.paper() if name == "paper" else MobileManipulator.from_name(name)
    plant = mp.build_mujoco(robot)
    props = mp.mass_properties(plant)
    assert len(props) == robot.model.njoints - 1  # one moving body per Pinocchio joint
    for p in props:
        (m_mj, m_pin), (c_mj, c_pin), (i_mj, i_pin) = p["mass"], p["com"], p["inertia"]
        assert m_mj == pytest.approx(m_pin, rel=1e-12, abs=0), p["joint"]
        assert np.allclose(c_mj, c_pin, rtol=0, atol=1e-12 * max(1.0, np.abs(c_pin).max())), p["joint"]
        scale = np.abs(i_pin).max()
        assert np.abs(i_mj - i_pin).max() <= 1e-12 * scale, p["joint"]
    total = sum(p["mass"][0] for p in props)
    assert total == pytest.approx(robot.total_mass(), rel=1e-12)


def test_static_load_split_follows_the_lever_rule(paper):
    """At rest, the wheels and the one loaded caster carry the weight as statics says: the front caster
    takes W x_com / a, the wheels the rest, shared by the moment about the axle line (x_com, y_com from
    Pinocchio's centre of mass, an independent computation)."""
    plant = mp.build_mujoco(paper)
    data = mujoco.MjData(plant.model)
    coords = np.array(SIMULATION_I.initial_coordinates)
    mp._place(plant, data, coords)
    for _ in range(int(1.0 / plant.settings.timestep)):
        mujoco.mj_step(plant.model, data)
    state = mp._State(plant, data)
    wheels = state.contacts()[:, 2]
    weight = paper.total_mass() * 9.81
    q = paper.configuration_from_coordinates(coords)
    com = pin.centerOfMass(paper.model, paper.model.createData(), q)
    # CoM in the platform frame relative to P0 (heading 0 at the start, P0 at (x0, y0))
    x_com, y_com = com[0] - coords[0], com[1] - coords[1]
    a, b = plant.caster_offset, paper.b
    assert 0 < x_com < a  # ahead of the axle: the front caster is the loaded one
    assert wheels.sum() == pytest.approx(weight * (1 - x_com / a), rel=2e-3)
    assert wheels[1] - wheels[0] == pytest.approx(weight * y_com / b, rel=2e-3)


def test_slip_free_mujoco_follows_the_ideal_loop_sampled_alike(paper):
    """With friction high enough that nothing slips (peak friction use < 1), the MuJoCo loop follows the
    ideal loop sampled at the same 1 kHz. What remains comes from the soft contacts (the friction's creep
    and the normal compliance): it shrinks with stiffer wheel contacts. docs/mujoco.md has the numbers."""
    pulse = Pulse(SHORT.force, *SHORT.window)
    ideal = {case: simulation_one(paper, SHORT, cases=(case,), control_rate=1000)[case]
             for case in ("disturbed", "undisturbed")}
    diffs = []
    for settings in (mp.ContactSettings(friction=5.0),
                     mp.ContactSettings(friction=5.0, timestep=2.5e-4, wheel_solref=(0.001, 1.0))):
        plant = mp.build_mujoco(paper, settings)
        runs = {case: mp.simulate_mujoco(plant, _controller(paper), disturbance=pulse if case == "disturbed" else None,
                                         initial_coordinates=SHORT.initial_coordinates, duration=SHORT.duration)
                for case in ("disturbed", "undisturbed")}
        for case, res in runs.items():
            assert res.status == "completed"
            assert not res.metadata["contact"]["slipped"]
            assert max(res.metadata["contact"]["peak_friction_use"]) < 1.0
            assert len(res.t) == len(ideal[case].t)
        diff = float(np.max(np.abs(runs["disturbed"].y - ideal["disturbed"].y)))
        diffs.append(diff)
        assert diff < 1e-3  # measured 3.1e-4 m at the defaults, 2.3e-4 m with the stiffer contacts
        # the decoupling residual is the sampled law's (the push's edges fall between samples), not the contacts'
        residual = runs["disturbed"].decoupling_residual(runs["undisturbed"])
        ideal_residual = ideal["disturbed"].decoupling_residual(ideal["undisturbed"])
        assert abs(residual - ideal_residual) < 1e-4  # measured 2.4e-5 m
        assert ideal_residual > 1e-3  # a millimetre-level residual that is the same on both plants
    assert diffs[1] < diffs[0]  # stiffer contacts: closer to the ideal model


def test_first_torques_need_more_grip_than_the_default_friction(paper):
    """Simulation I's first wheel torques ask for a friction coefficient near 1.3: at the default
    friction (1.0) the right wheel slips at the start, and the record says so."""
    plant = mp.build_mujoco(paper)  # default friction
    res = mp.simulate_mujoco(plant, _controller(paper), initial_coordinates=SHORT.initial_coordinates, duration=0.2)
    grip = res.metadata["contact"]
    assert grip["slipped"] and grip["first_slip_s"][0] is not None and grip["first_slip_s"][0] < 0.01
    assert grip["peak_slip_m_s"][0] > 10 * mp.SLIP_SPEED
    assert grip["peak_friction_use"][0] == pytest.approx(1.0, abs=1e-6)  # at the edge of the cone
    # with a friction of 5 the same start uses about a quarter of it: 1.34 / 5
    strong = mp.simulate_mujoco(mp.build_mujoco(paper, friction=5.0), _controller(paper),
                                initial_coordinates=SHORT.initial_coordinates, duration=0.2)
    use = strong.metadata["contact"]["peak_friction_use"][0] * 5.0
    assert 1.2 < use < 1.5 and not strong.metadata["contact"]["slipped"]


def test_push_beyond_the_grip_limit_is_detected_as_slip(paper):
    """At the default friction a push of 300 N along y at the end point (the grip limit found by
    mp.slip_force is about 200 N) makes a wheel slide within the window; 100 N does not."""
    plant = mp.build_mujoco(paper)
    window = (SHORT.window[0], SHORT.window[1] + 0.2)
    for force, slips in ((100.0, False), (300.0, True)):
        res = mp.run_case(paper, SHORT, plant.settings, [0.0, 0.0, 0.0, force], plant=plant)
        assert mp.slipped(res, window) is slips, force
        if slips:
            assert any(a >= 1.0 for a, _ in res.metadata["contact"]["slip_intervals_s"])


def test_unstable_run_ends_with_a_status_and_keeps_its_samples(paper):
    """The observer case at the default friction: the start's slip looks like a disturbance, the
    observer feeds it back and the motion diverges within milliseconds. The run ends 'unstable' saying
    why and when, and keeps the finite samples it had."""
    from mm_pin.observer import MomentumObserver

    plant = mp.build_mujoco(paper)
    res = mp.simulate_mujoco(plant, _controller(paper, disturbance_estimate=MomentumObserver(paper, 100.0)),
                             initial_coordinates=SIMULATION_I.initial_coordinates, duration=1.0)
    assert res.status == mp.STATUS_UNSTABLE
    assert "diverges" in res.message and "t=0.00" in res.message and res.stop_time < 0.1
    assert len(res.t) >= 1 and np.all(np.isfinite(res.y)) and np.all(np.isfinite(res.coords))
    # a run far from the paper's: the uncompensated arm is driven to its singularity and stops with a status
    unc = mp.simulate_mujoco(mp.build_mujoco(paper, friction=5.0), _controller(paper, compensate=False),
                             disturbance=Pulse(SIMULATION_I.force, *SIMULATION_I.window),
                             initial_coordinates=SIMULATION_I.initial_coordinates, duration=3.0)
    assert unc.status in ("singular", mp.STATUS_UNSTABLE) and 1.0 < unc.stop_time < 1.3


def test_result_round_trip_with_contact_columns(paper, tmp_path):
    res = mp.simulate_mujoco(mp.build_mujoco(paper, friction=5.0), _controller(paper),
                             initial_coordinates=SIMULATION_I.initial_coordinates, duration=0.3)
    assert res.contact is not None and set(res.contact) == set(mp.CONTACT_KEYS)
    assert "slip_long_r" in res.columns and "normal_l" in res.columns
    back = SimulationResult.load(res.save_csv(tmp_path / "mj.csv"))
    for key in mp.CONTACT_KEYS:
        assert np.array_equal(back.contact[key], res.contact[key])
    assert np.array_equal(back.y, res.y)
    assert back.metadata["mujoco"]["friction"] == 5.0
    # at rest (t = 0) the wheels carry the weight less the front caster's share
    assert 0.8 * paper.total_mass() * 9.81 < res.contact["normal"][0].sum() < paper.total_mass() * 9.81


@pytest.mark.parametrize("field, value", [
    ("friction", float("nan")), ("friction", -1.0), ("friction", 0.0), ("friction", 1e9), ("friction", "abc"),
    ("timestep", 0.0), ("timestep", 1.0), ("cone", "round"), ("wheel_shape", "cube"),
    ("wheel_solref", (0.0, 1.0)), ("settle", -1.0), ("iterations", 0),
])
def test_bad_settings_are_named(field, value):
    with pytest.raises(InputError, match=field):
        mp.ContactSettings(**{field: value})


def test_bad_runner_input(paper):
    plant = mp.build_mujoco(paper)
    with pytest.raises(InputError, match="whole number of MuJoCo timesteps"):
        mp.simulate_mujoco(plant, _controller(paper), control_rate=300.0, duration=0.1)
    with pytest.raises(InputError, match="dt"):
        mp.simulate_mujoco(plant, _controller(paper), dt=0.0105, duration=0.1)
    with pytest.raises(InputError, match="plant must be a MujocoPlant"):
        mp.simulate_mujoco(paper, _controller(paper))
    with pytest.raises(InputError, match="unknown contact setting"):
        mp.build_mujoco(paper, grip=2.0)


def test_missing_mujoco_gives_an_install_hint(monkeypatch, paper):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco now fails
    with pytest.raises(MissingDependency, match=r"pip install 'mm_pin\[mujoco\]'"):
        mp.build_mujoco(paper)


def _cli(capfd, *args):
    """``mm-pin ARGS`` in this process (so that make mutate sees what it calls): its exit code and its
    stderr, MuJoCo's own C-level lines included (``capfd`` reads the file descriptor)."""
    from mm_pin.cli import main

    try:
        code = main(list(args))
    except SystemExit as exc:
        code = exc.code
    return code, capfd.readouterr().err


@pytest.mark.parametrize("args, needle", [
    (["--plant", "mujoco", "--friction", "-1"], "friction"),
    (["--plant", "mujoco", "--friction", "nan"], "friction"),
    (["--plant", "mujoco", "--timestep", "0.0003"], "timestep"),
    (["--friction", "0.5"], "--plant mujoco"),
    (["--plant", "bullet"], "invalid choice: 'bullet'"),
    (["--plant", "mujoco", "--delay", "1"], "--delay cannot be combined"),
    (["--plant", "mujoco", "--torque-limit", "-3"], "torque_limit"),
])
def test_cli_bad_plant_options(tmp_path, capfd, args, needle):
    code, err = _cli(capfd, "simulate", "--out", str(tmp_path / "o"), "--quiet", "--duration", "0.2", *args)
    assert code == 2, err
    assert needle in err and "Traceback" not in err


def test_cli_simulate_on_mujoco_then_replay(tmp_path, capfd):
    out = tmp_path / "mj"
    code, err = _cli(capfd, "simulate", "--plant", "mujoco", "--friction", "5", "--duration", "1.5", "--out",
                     str(out), "--quiet", "--no-figures")
    assert code == 0, err
    assert "WARNING" not in err  # MuJoCo's own warnings go to the summary, not the terminal
    summary = json.loads((out / "summary.json").read_text())
    assert summary["plant"]["plant"] == "mujoco" and summary["plant"]["friction"] == 5.0
    for case in ("disturbed", "undisturbed"):
        entry = summary["cases"][case]
        assert entry["status"] == "completed"
        assert entry["max_output_difference_from_ideal_m"] < 1e-3
        assert entry["contact"]["slipped"] is False
        assert (out / f"simulation1_{case}_ideal.csv").is_file()
    assert "<mujoco" in (out / "mujoco_model.xml").read_text()
    # the push acts on the disturbed case only (1 < t < 1.5 s here): there the law's torques answer it
    from mm_pin.results import read_csv

    pushed, _ = read_csv(out / "simulation1_disturbed.csv")
    calm, _ = read_csv(out / "simulation1_undisturbed.csv")
    inside, before = (pushed["t"] > 1.05) & (pushed["t"] < 1.5), pushed["t"] < 0.95
    assert np.all(pushed["w1"][inside] == 100.0) and np.all(calm["w1"] == 0.0)
    assert np.abs(pushed["tau1"][inside] - calm["tau1"][inside]).max() > 1.0
    assert np.abs(pushed["tau1"][before] - calm["tau1"][before]).max() < 1e-6
    names = {f["name"] for f in json.loads((out / "manifest.json").read_text())["files"]}
    assert {"mujoco_model.xml", "summary.json", "replay.html", "simulation1_disturbed.csv"} <= names
    code, err = _cli(capfd, "replay", str(out / "simulation1_disturbed.csv"), "--html", str(tmp_path / "r.html"))
    assert code == 0, err
    assert (tmp_path / "r.html").stat().st_size > 1000


def _set_velocity(plant, data, robot, coords, zeta):
    """MuJoCo's qvel for the nonholonomic velocity v = S zeta at ``coords`` (free joint: world linear
    velocity of the platform body's origin, angular velocity in the body frame)."""
    q = robot.configuration_from_coordinates(coords)
    v = robot.S @ zeta
    vx, vy, omega = v[robot.root_v : robot.root_v + 3]
    phi = coords[2]
    c, s = np.cos(phi), np.sin(phi)
    data.qvel[:] = 0.0
    data.qvel[0:3] = [c * vx - s * vy, s * vx + c * vy, 0.0]
    data.qvel[3:6] = [0.0, 0.0, omega]
    data.qvel[plant.dof] = robot.signs * zeta
    return q


@pytest.mark.parametrize("name", ["paper", "tiago"])
def test_state_map_and_end_point_agree_with_pinocchio(name):
    """Coordinates put into MuJoCo read back the same, and MuJoCo's end point and P0 are Pinocchio's
    (a heading past pi and nonzero joint angles, so that no convention coincides by accident)."""
    robot = MobileManipulator.paper() if name == "paper" else MobileManipulator.from_name(name)
    plant = mp.build_mujoco(robot)
    data = mujoco.MjData(plant.model)
    rng = np.random.default_rng(3)
    coords = np.concatenate(([0.7, -1.3, 3.6], rng.uniform(-1.0, 1.0, robot.n_coordinates - 3)))
    mp._place(plant, data, coords)
    mujoco.mj_forward(plant.model, data)
    state = mp._State(plant, data)
    state.phi = 3.5  # the previous heading: the reading must continue from it, not wrap
    assert np.allclose(state.coordinates(), coords, rtol=0, atol=1e-12)
    q = robot.configuration_from_coordinates(coords)
    pdata = robot.model.createData()
    pin.framesForwardKinematics(robot.model, pdata, q)
    floor = np.array([0.0, 0.0, robot.p0_height])  # Pinocchio's floor is at P0's height, MuJoCo's at z = 0
    assert np.allclose(state.end_point(), pdata.oMf[robot.frame_end].translation - floor, atol=1e-12)
    assert np.allclose(state.p0(), pdata.oMf[robot.frame_p0].translation - floor, atol=1e-12)


@pytest.mark.parametrize("name", ["paper", "tiago"])
def test_push_enters_as_pinocchio_D_w(name):
    """The push applied with mj_applyFT at P0 and at the end point does the power (D w) . zeta of the
    reduced model, for any zeta: same points, same frames (D from Pinocchio's frame Jacobians)."""
    robot = MobileManipulator.paper() if name == "paper" else MobileManipulator.from_name(name)
    plant = mp.build_mujoco(robot)
    data = mujoco.MjData(plant.model)
    rng = np.random.default_rng(5)
    coords = np.concatenate(([0.2, 0.4, 2.0], rng.uniform(-1.0, 1.0, robot.n_coordinates - 3)))
    mp._place(plant, data, coords)
    mujoco.mj_forward(plant.model, data)
    state = mp._State(plant, data)
    w = rng.uniform(-100.0, 100.0, robot.n_disturbance)
    qfrc = np.zeros(plant.model.nv)
    force = np.zeros(3)
    force[:2] = w[:2]
    mujoco.mj_applyFT(plant.model, data, force, np.zeros(3), state.p0(), plant.bodies[robot.root_joint], qfrc)
    force[:] = 0.0
    force[: robot.n_end] = w[2 : 2 + robot.n_end]
    mujoco.mj_applyFT(plant.model, data, force, np.zeros(3), state.end_point(), plant.end_body, qfrc)
    for _ in range(3):
        zeta = rng.normal(size=robot.nzeta)
        q = _set_velocity(plant, data, robot, coords, zeta)
        D = robot.reduced_dynamics(q, zeta).D
        assert qfrc @ data.qvel == pytest.approx((D @ w) @ zeta, rel=1e-10, abs=1e-9)


@pytest.mark.parametrize("name", ["paper", "tiago"])
def test_kinetic_energy_equals_the_reduced_model(name):
    """MuJoCo's kinetic energy at the nonholonomic velocity S zeta equals 1/2 zeta^T P zeta of the
    reduced model: the MuJoCo bodies carry Pinocchio's inertias on the same kinematic tree."""
    robot = MobileManipulator.paper() if name == "paper" else MobileManipulator.from_name(name)
    plant = mp.build_mujoco(robot)
    plant.model.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    data = mujoco.MjData(plant.model)
    rng = np.random.default_rng(11)
    coords = np.concatenate(([1.0, 2.0, -2.5], rng.uniform(-1.0, 1.0, robot.n_coordinates - 3)))
    mp._place(plant, data, coords)
    for _ in range(3):
        zeta = rng.normal(size=robot.nzeta)
        q = _set_velocity(plant, data, robot, coords, zeta)
        mujoco.mj_forward(plant.model, data)
        P = robot.reduced_dynamics(q, zeta).P
        assert data.energy[1] == pytest.approx(0.5 * zeta @ P @ zeta, rel=1e-12)


def test_payload_and_torque_limit_on_mujoco(paper):
    """An unknown payload is in the MuJoCo plant (its mass properties are the loaded robot's), not in
    the controller's model; a torque limit clips every motor torque and says how often."""
    loaded = paper.with_payload(2.0)
    plant = mp.build_mujoco(loaded, friction=5.0)
    assert sum(p["mass"][0] for p in mp.mass_properties(plant)) == pytest.approx(paper.total_mass() + 2.0,
                                                                                  rel=1e-12)
    res = mp.simulate_mujoco(plant, _controller(paper), initial_coordinates=SIMULATION_I.initial_coordinates,
                             duration=0.5, torque_limit=30.0)
    assert res.status == "completed"
    assert np.max(np.abs(res.tau)) <= 30.0
    assert res.clipped_fraction is not None and res.clipped_fraction[0] > 0  # tau_r asks for 52.9 N m at t = 0
    assert res.metadata["imperfections"]["torque_limit"] == [30.0] * 4
    assert res.metadata["imperfections"]["plant"] != paper.describe()
    free = mp.simulate_mujoco(plant, _controller(paper), initial_coordinates=SIMULATION_I.initial_coordinates,
                              duration=0.5)
    assert np.max(np.abs(free.tau)) > 50.0 and free.clipped_fraction is None


def test_summary_says_when_a_comparison_stops_early(paper):
    """The observer case at the default friction stops at once: its comparison with the ideal run covers
    t = 0 only, and the printed table says so instead of showing a bare 0 m."""
    from mm_pin.cli import _summary_table

    scenario = dataclasses.replace(SIMULATION_I, duration=0.3)
    results, ideal = mp.simulation_one_mujoco(paper, scenario, cases=("estimated", "undisturbed"))
    summary = mp.summarize_mujoco(results, ideal, scenario)
    entry = summary["cases"]["estimated"]
    assert entry["status"] == mp.STATUS_UNSTABLE and entry["compared_until_s"] == 0.0
    assert "(until t=0 s, where the run stopped)" in _summary_table(summary)
    assert "where the run stopped" not in [r for r in _summary_table(summary).splitlines()
                                           if r.startswith("undisturbed") and "MuJoCo" in r][0]


def test_grip_bound_keeps_the_wheels_from_slipping():
    """At friction 1.0 the closed-form law's first wheel torques exceed the grip and the right wheel slips;
    the limit-aware controller with the grip bound at mu = 1.0 keeps both wheels below the slip speed,
    and the observer case (which reads a slip as a push and goes unstable) completes."""
    from mm_pin.limits import GripBound
    from mm_pin.mujoco_plant import ContactSettings, simulation_one_mujoco, slipped
    from mm_pin.scenario import SIMULATION_I

    scenario = dataclasses.replace(SIMULATION_I, duration=1.5)  # the start and the push's onset
    settings = ContactSettings(friction=1.0)
    closed, _ = simulation_one_mujoco(None, scenario, settings=settings, ideal=False, cases=("disturbed",))
    assert slipped(closed["disturbed"])
    options = {"limits": "urdf", "grip": GripBound(1.0), "period": 1e-3}
    qp, _ = simulation_one_mujoco(None, scenario, settings=settings, ideal=False, cases=("disturbed", "estimated"),
                                  controller="qp", controller_options=options)
    for case, res in qp.items():
        assert res.completed, (case, res.message)
        assert not slipped(res), case


def test_the_runner_computes_the_law_on_either_backend(paper):
    """The MuJoCo runner's law on the compiled kernel (the default) and on Pinocchio: the same torques
    on the same contact physics, step for step (MuJoCo is deterministic), to 1e-9 N m over a pushed run."""
    from mm_pin import kernel

    if kernel.available() is not None:
        pytest.skip(f"no compiled backend here: {kernel.available()}")
    plant = mp.build_mujoco(paper, mp.ContactSettings(friction=5.0))
    pulse = Pulse(SHORT.force, *SHORT.window)
    runs = {backend: mp.simulate_mujoco(plant, _controller(paper), disturbance=pulse, duration=1.5,
                                        initial_coordinates=SHORT.initial_coordinates, backend=backend)
            for backend in ("reference", "fast")}
    a, b = runs["reference"], runs["fast"]
    assert a.status == b.status == "completed"
    assert np.max(np.abs(a.tau - b.tau)) < 1e-9 and np.max(np.abs(a.coords - b.coords)) < 1e-9
    with pytest.raises(InputError, match="backend must be one of"):
        mp.simulate_mujoco(plant, _controller(paper), duration=0.1, backend="gpu")


def test_the_friction_and_push_searches_find_a_planted_threshold(monkeypatch):
    """``minimum_friction`` and ``slip_force`` bisect on whether a run slips. With a run that slips
    exactly below friction 0.37 (or from a push of 123.4 N up), each returns the threshold to its
    resolution, from above, and refuses a bracket with no threshold in it (the physics of a slip is
    tested above, on MuJoCo)."""
    robot = MobileManipulator.paper()
    threshold = {"mu": 0.37, "push": 123.4}
    monkeypatch.setattr(mp, "build_mujoco", lambda robot, settings=None, **kw: None)
    monkeypatch.setattr(mp, "run_case", lambda robot, scenario, settings, force, plant=None: (settings.friction, force))

    def slipped(run, window=None):
        friction, force = run
        push = 0.0 if force is None else float(np.linalg.norm(force))
        return friction < threshold["mu"] or push >= threshold["push"]

    monkeypatch.setattr(mp, "slipped", slipped)
    mu = mp.minimum_friction(robot, SIMULATION_I, low=0.05, high=5.0, resolution=0.01, with_push=False)
    assert threshold["mu"] <= mu <= threshold["mu"] + 0.01
    assert mp.minimum_friction(robot, SIMULATION_I, low=0.5, high=5.0, with_push=False) == 0.5  # holds at the low end
    with pytest.raises(InputError, match="slip even with friction 5.0"):  # Simulation I's push: 200 N
        mp.minimum_friction(robot, SIMULATION_I)
    with pytest.raises(InputError, match="slip even with friction 0.2"):
        mp.minimum_friction(robot, SIMULATION_I, low=0.05, high=0.2, with_push=False)
    force = mp.slip_force(robot, SIMULATION_I, direction=(0.6, 0.8, 0.0, 0.0), friction=1.0, high=2000.0,
                          resolution=1.0)
    assert threshold["push"] <= force <= threshold["push"] + 1.0
    assert mp.slip_force(robot, SIMULATION_I, direction=(1.0, 0.0, 0.0, 0.0), friction=1.0, high=100.0) is None
    with pytest.raises(InputError, match="slips within the window with no push at friction 0.1"):
        mp.slip_force(robot, SIMULATION_I, direction=(1.0, 0.0, 0.0, 0.0), friction=0.1)


@pytest.mark.parametrize("z", [(0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.95, 0.1, -0.3),
                               (0.3, -0.4, 0.866)])
def test_a_frame_with_a_given_third_axis_is_a_rotation(z):
    """The orientation given to a wheel whose axis is ``z`` (any direction, also along x, where the
    helper axis changes): a proper rotation whose third column is ``z``."""
    z = np.asarray(z) / np.linalg.norm(z)
    frame = mp._frame_with_z(z)
    assert np.allclose(frame.T @ frame, np.eye(3), atol=1e-14) and np.linalg.det(frame) == pytest.approx(1.0)
    assert np.allclose(frame[:, 2], z, atol=1e-15)


def test_the_mjcf_text_is_a_string_that_mujoco_loads_from_a_file(paper, tmp_path):
    """``plant.xml`` is the MJCF as text: saved to a file, MuJoCo loads the same model from it."""
    plant = mp.build_mujoco(paper)
    assert isinstance(plant.xml, str)
    path = tmp_path / "robot.xml"
    path.write_text(plant.xml, encoding="utf-8")
    again = mujoco.MjModel.from_xml_path(str(path))
    assert (again.nq, again.nv, again.nbody, again.nu) == (plant.model.nq, plant.model.nv, plant.model.nbody,
                                                           plant.model.nu)
    assert np.array_equal(again.body_mass, plant.model.body_mass)


def test_a_grip_case_tracks_its_own_task_line(paper, monkeypatch):
    """``run_case`` drives the controller along the scenario's line (start and velocity), not the
    default one."""
    scenario = dataclasses.replace(SIMULATION_I, line_start=(0.7, -0.1), line_velocity=(0.2, 0.1))
    seen = {}

    def fake_run(plant, controller, **kw):
        seen["controller"] = controller
        return None

    monkeypatch.setattr(mp, "simulate_mujoco", fake_run)
    mp.run_case(paper, scenario, mp.ContactSettings(), None, plant=object())
    p0, v0, _ = seen["controller"].trajectory(0.0)
    assert np.allclose(p0, [0.7, -0.1], rtol=0, atol=1e-15) and np.allclose(v0, [0.2, 0.1], rtol=0, atol=1e-15)
    p1, _, _ = seen["controller"].trajectory(2.0)
    assert np.allclose(p1, [1.1, 0.1], rtol=0, atol=1e-12)


@pytest.mark.parametrize("field, unit", [("timestep", "s"), ("caster_offset", "m"), ("caster_radius", "m"),
                                         ("wheel_width", "m")])
def test_a_bad_contact_length_or_time_names_the_field_and_its_unit(field, unit):
    """A zero setting that must be a positive length or time is refused with a message naming the
    setting and the unit it is in."""
    with pytest.raises(InputError) as info:
        mp.ContactSettings(**{field: 0.0})
    assert f"{field} must be" in str(info.value) and f"[{unit}]" in str(info.value), str(info.value)


def test_a_mujoco_run_records_its_plant_and_its_push(paper):
    """A short pushed run's metadata says the plant was MuJoCo and records the push it was given (its
    force and window), true and measured alike."""
    pulse = Pulse((3.0, -2.0, 1.5, 0.5), 0.01, 0.04)
    res = mp.simulate_mujoco(mp.build_mujoco(paper, friction=5.0), _controller(paper), disturbance=pulse,
                             initial_coordinates=SIMULATION_I.initial_coordinates, duration=0.05)
    assert res.metadata["mujoco"]["plant"] == "mujoco"
    for key in ("disturbance", "measured"):
        text = res.metadata[key]
        assert "Pulse" in text and "-2" in text and "0.04" in text, (key, text)


def test_simulation_one_on_mujoco_records_each_case_and_its_scenario(paper):
    """Each case of Simulation I on MuJoCo carries its case name and the scenario it ran in its metadata."""
    scenario = dataclasses.replace(SIMULATION_I, duration=0.05)
    results, _ = mp.simulation_one_mujoco(paper, scenario, cases=("undisturbed",), ideal=False)
    meta = results["undisturbed"].metadata
    assert meta["case"] == "undisturbed"
    assert meta["scenario"]["duration"] == 0.05 and meta["scenario"]["kp"] == SIMULATION_I.kp
