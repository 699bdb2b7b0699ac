"""The MuJoCo plant: the same closed loop against contact physics (docs/mujoco.md)."""

from __future__ import annotations

import dataclasses
import json
import sys
import types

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


def test_the_contact_record_is_the_floors_force_on_each_wheel_and_the_slip_of_its_contact_point(paper):
    """Per wheel (right, left), the contact record is the floor's force on the wheel, its normal part
    and its tangential part along and across the platform's heading (MuJoCo's external force on the wheel
    body, ``cfrc_ext``), and the slip: the velocity of the contact point (the body's velocity from
    ``mj_objectVelocity``, moved to the contact's position) along and across the heading. A wheel off
    the floor has zero forces and the slip of its lowest point."""
    plant = mp.build_mujoco(paper, friction=1.0)
    model, data = plant.model, mujoco.MjData(plant.model)
    coords = np.array(SIMULATION_I.initial_coordinates)
    coords[2] = 0.7  # a heading that mixes world x and y
    mp._place(plant, data, coords)
    for _ in range(1000):  # settle on the contacts
        mujoco.mj_step(model, data)
    data.ctrl[:] = [6.0, -3.0, 1.0, -1.0]  # the wheels pull, one forward, one back
    for _ in range(20):
        mujoco.mj_step(model, data)
    data.qvel[plant.dof[:2]] = [20.0, -12.0]  # spinning wheels: their contact points slide fast
    data.qvel[5] = 0.4  # and the platform turns
    state = mp._State(plant, data)
    for lifted in (False, True):
        if lifted:
            data.qpos[2] += 0.01  # the wheels a centimetre above the floor
        mujoco.mj_forward(model, data)
        values = state.contacts()
        R = np.array(data.xmat[plant.bodies[paper.root_joint]]).reshape(3, 3)
        forward = np.array([R[0, 0], R[1, 0], 0.0]) / np.hypot(R[0, 0], R[1, 0])
        lateral = np.array([-forward[1], forward[0], 0.0])
        assert abs(forward @ [1.0, 0.0, 0.0]) < 0.9
        mujoco.mj_rnePostConstraint(model, data)
        for w, geom in enumerate(plant.wheel_geoms):
            body = int(model.geom_bodyid[geom])
            points = [np.array(data.contact[i].pos) for i in range(data.ncon)
                      if geom in (data.contact[i].geom1, data.contact[i].geom2)]
            assert len(points) == (0 if lifted else 1), (w, lifted)
            force = np.array(data.cfrc_ext[body][3:])
            speed = np.zeros(6)
            mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_BODY, body, speed, 0)
            centre = np.array(data.xpos[body])
            point = centre - [0.0, 0.0, paper.r] if lifted else points[0]
            v = speed[3:] + np.cross(speed[:3], point - centre)
            scale = max(1.0, float(np.abs(force).max()))
            assert values[w, 2] == pytest.approx(force[2], rel=1e-9, abs=1e-9 * scale), (w, lifted)
            assert values[w, 3] == pytest.approx(force @ forward, rel=1e-9, abs=1e-9 * scale), (w, lifted)
            assert values[w, 4] == pytest.approx(force @ lateral, rel=1e-9, abs=1e-9 * scale), (w, lifted)
            assert values[w, 0] == pytest.approx(v @ forward, rel=1e-12, abs=1e-12), (w, lifted)
            assert values[w, 1] == pytest.approx(v @ lateral, rel=1e-12, abs=1e-12), (w, lifted)
            if not lifted:
                assert force[2] > 100.0 and abs(force @ forward) > 1.0  # loaded, and pulling
                assert abs(v @ forward) > 0.5  # the spin's slip
    assert np.all(values[:, 2:] == 0.0)


def _offset_robot(tmp_path):
    """The paper's robot written with its platform origin off P0 (the axle 5 cm behind it and 2.5 cm higher)
    and with the right wheel and the elbow turning about the negative axes (signs -1)."""
    import xml.etree.ElementTree as ET
    from pathlib import Path

    import mm_pin

    root = ET.parse(Path(mm_pin.__file__).parent.parent / "urdf" / "mobile_manipulator.urdf").getroot()
    for joint in root.iter("joint"):
        name, origin = joint.get("name"), joint.find("origin")
        if name in ("wheel_right_joint", "wheel_left_joint"):
            x, y, z = (float(v) for v in origin.get("xyz").split())
            origin.set("xyz", f"{x - 0.05} {y} {z + 0.025}")
        if name == "P0_fixed":
            origin.set("xyz", "-0.05 0 0.025")
        if name == "wheel_right_joint":
            joint.find("axis").set("xyz", "0 -1 0")
        if name == "arm_joint2":
            joint.find("axis").set("xyz", "0 0 -1")
    path = tmp_path / "offset.urdf"
    path.write_text(ET.tostring(root, encoding="unicode"))
    robot = MobileManipulator.from_urdf(path)
    assert robot.signs.tolist() == [-1.0, 1.0, 1.0, -1.0]
    assert np.allclose([*robot.p0_offset, robot.p0_height], [-0.05, 0.0, 0.025], atol=1e-12)
    return robot


def test_the_mjcf_is_written_from_the_robot_and_the_contact_settings(tmp_path):
    """Every part of the MuJoCo model is the robot's or the settings' (read back from the compiled model):
    the options; the floor's and the wheels' friction, the wheels' shape, contact softness and bodies; the
    casters at ``P0 +- (offset, 0, radius)`` in the platform frame; the P0 and end point sites; each joint's
    body placement, type and axis, with no damping, armature or friction loss; each motor's joint and gear
    (the joint's sign); and the plant's maps."""
    from mm_pin.description import joint_motion

    robot = _offset_robot(tmp_path)
    settings = mp.ContactSettings(friction=0.7, timestep=2.5e-4, cone="pyramidal", wheel_solref=(0.003, 0.9),
                                  caster_solref=(0.03, 1.1), caster_offset=0.3, caster_radius=0.025,
                                  iterations=37, tolerance=1e-9, impratio=2.0, noslip_iterations=3)
    plant = mp.build_mujoco(robot, settings)
    m = plant.model

    def mj_id(kind, name):
        return mujoco.mj_name2id(m, kind, name)

    GEOM, BODY, SITE, JOINT = (mujoco.mjtObj.mjOBJ_GEOM, mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_SITE,
                               mujoco.mjtObj.mjOBJ_JOINT)
    opt = m.opt
    assert (opt.timestep, opt.cone, opt.iterations, opt.tolerance, opt.impratio, opt.noslip_iterations) == \
        (2.5e-4, mujoco.mjtCone.mjCONE_PYRAMIDAL, 37, 1e-9, 2.0, 3)
    assert opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST and opt.solver == mujoco.mjtSolver.mjSOL_NEWTON
    np.testing.assert_array_equal(opt.gravity, [0.0, 0.0, -9.81])
    p0 = np.array([-0.05, 0.0, 0.025])
    platform = mj_id(BODY, "platform")
    np.testing.assert_allclose(plant.p0_offset, p0, atol=1e-15)
    np.testing.assert_allclose(m.body_pos[platform], -p0, atol=1e-15)  # P0 starts at the world origin
    floor = mj_id(GEOM, "floor")
    assert m.geom_friction[floor][0] == 0.7 and m.geom_condim[floor] == 3
    for side, x in (("front", 0.3), ("back", -0.3)):
        g = mj_id(GEOM, f"caster_{side}")
        assert m.geom_bodyid[g] == platform and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
        np.testing.assert_allclose(m.geom_pos[g], p0 + [x, 0.0, 0.025], atol=1e-15)
        assert m.geom_size[g][0] == 0.025 and m.geom_condim[g] == 1 and not np.any(m.geom_friction[g])
        np.testing.assert_array_equal(m.geom_solref[g], [0.03, 1.1])
    sites = {name: mj_id(SITE, name) for name in ("P0", "end_point")}
    assert m.site_bodyid[sites["P0"]] == platform
    np.testing.assert_allclose(m.site_pos[sites["P0"]], p0, atol=1e-15)
    end = robot.model.frames[robot.frame_end]
    assert m.site_bodyid[sites["end_point"]] == plant.end_body == plant.bodies[int(end.parentJoint)]
    np.testing.assert_allclose(m.site_pos[sites["end_point"]], end.placement.translation, atol=1e-15)
    np.testing.assert_allclose(plant.end_offset, end.placement.translation, atol=1e-15)
    names = robot.wheel_joints + robot.arm_joints
    for k, (name, sign) in enumerate(zip(names, robot.signs, strict=True)):
        j = robot.model.getJointId(name)
        body = plant.bodies[j]
        assert mujoco.mj_id2name(m, BODY, body) == name
        assert m.body_parentid[body] == plant.bodies[int(robot.model.parents[j])]
        placement = robot.model.jointPlacements[j]
        np.testing.assert_allclose(m.body_pos[body], placement.translation, atol=1e-15)
        quat = pin.Quaternion(placement.rotation)
        assert abs(np.dot(m.body_quat[body], [quat.w, quat.x, quat.y, quat.z])) == pytest.approx(1.0, abs=1e-12)
        jid = mj_id(JOINT, name)
        axis, prismatic = joint_motion(robot.model, j)
        assert m.jnt_type[jid] == (mujoco.mjtJoint.mjJNT_SLIDE if prismatic else mujoco.mjtJoint.mjJNT_HINGE)
        np.testing.assert_allclose(m.jnt_axis[jid], axis / np.linalg.norm(axis), atol=1e-12)
        assert (plant.qpos[k], plant.dof[k]) == (m.jnt_qposadr[jid], m.jnt_dofadr[jid])
        dof = m.jnt_dofadr[jid]  # no damping, rotor inertia or dry friction the robot's model does not have
        assert m.dof_damping[dof] == 0 and m.dof_armature[dof] == 0 and m.dof_frictionloss[dof] == 0
        motor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"tau_{name}")
        assert motor == k and m.actuator_trnid[motor][0] == jid and m.actuator_gear[motor][0] == sign
    for w, side in enumerate(("right", "left")):
        g = plant.wheel_geoms[w]
        assert g == mj_id(GEOM, f"wheel_{side}")
        assert m.geom_bodyid[g] == plant.bodies[robot.model.getJointId(names[w])]
        assert m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE and m.geom_size[g][0] == robot.r
        assert m.geom_friction[g][0] == 0.7 and m.geom_condim[g] == 3 and m.geom_priority[g] == 1
        np.testing.assert_array_equal(m.geom_solref[g], [0.003, 0.9])
    assert plant.describe()["caster_offset"] == 0.3 and plant.describe()["friction"] == 0.7
    assert mp.build_mujoco(robot).caster_offset == pytest.approx(1.2 * robot.b, rel=1e-15)
    # the cylinder wheel: the wheel's width along its turning axis
    wide = mp.build_mujoco(robot, settings, wheel_shape="cylinder", wheel_width=0.05).model
    for w, side in enumerate(("right", "left")):
        g = mujoco.mj_name2id(wide, GEOM, f"wheel_{side}")
        assert wide.geom_type[g] == mujoco.mjtGeom.mjGEOM_CYLINDER
        np.testing.assert_allclose(wide.geom_size[g][:2], [robot.r, 0.025], rtol=1e-15)
        axis = np.empty(9)
        mujoco.mju_quat2Mat(axis, wide.geom_quat[g])
        turning = joint_motion(robot.model, robot.model.getJointId(names[w]))[0]
        assert abs(axis.reshape(3, 3)[:, 2] @ turning) == pytest.approx(np.linalg.norm(turning), rel=1e-12)


def test_the_floor_touches_the_wheels_and_the_casters_and_nothing_else_touches_anything():
    """MuJoCo lets two geoms touch when the ``contype`` of one shares a bit with the ``conaffinity`` of the
    other: in the compiled model the pairs that may touch are exactly the floor with each wheel and each
    caster; the platform's box and the arm's links touch neither the floor nor each other, and no two
    parts of the robot touch (the wheels roll on the floor alone)."""
    m = mp.build_mujoco(MobileManipulator.paper()).model
    name = {g: mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in range(m.ngeom)}
    touching = {frozenset((name[a], name[b])) for a in range(m.ngeom) for b in range(a + 1, m.ngeom)
                if (m.geom_contype[a] & m.geom_conaffinity[b]) or (m.geom_contype[b] & m.geom_conaffinity[a])}
    assert touching == {frozenset(("floor", part)) for part in
                        ("wheel_right", "wheel_left", "caster_front", "caster_back")}
    assert {"platform_shape", "arm_joint1_link0", "arm_joint2_link0"} <= set(name.values())


def test_the_state_map_reads_a_robot_whose_joints_turn_the_other_way_and_whose_origin_is_off_p0(tmp_path):
    """On a robot with joints about negative axes and its platform origin off P0: coordinates put into MuJoCo
    read back the same; P0, the end point and the P0 site are Pinocchio's; the joint rates read back as
    ``zeta``, the end point's MuJoCo velocity is Pinocchio's at ``S zeta``; the motors' power is
    ``tau . zeta``."""
    robot = _offset_robot(tmp_path)
    plant = mp.build_mujoco(robot)
    data = mujoco.MjData(plant.model)
    coords = np.array([0.4, -0.9, 2.2, 0.3, -0.8, 0.9, -0.7])
    mp._place(plant, data, coords)
    mujoco.mj_forward(plant.model, data)
    state = mp._State(plant, data)
    state.phi = 2.0
    np.testing.assert_allclose(state.coordinates(), coords, rtol=0, atol=1e-12)
    q = robot.configuration_from_coordinates(coords)
    pdata = robot.model.createData()
    pin.framesForwardKinematics(robot.model, pdata, q)
    floor = np.array([0.0, 0.0, robot.p0_height])  # Pinocchio's floor is at P0's height, MuJoCo's at z = 0
    np.testing.assert_allclose(state.p0(), pdata.oMf[robot.frame_p0].translation - floor, atol=1e-12)
    np.testing.assert_allclose(state.p0(), [coords[0], coords[1], 0.0], atol=1e-12)
    site = mujoco.mj_name2id(plant.model, mujoco.mjtObj.mjOBJ_SITE, "P0")
    np.testing.assert_allclose(data.site_xpos[site], state.p0(), atol=1e-12)
    np.testing.assert_allclose(state.end_point(), pdata.oMf[robot.frame_end].translation - floor, atol=1e-12)
    rng = np.random.default_rng(2)
    zeta = rng.normal(size=robot.nzeta)
    _set_velocity(plant, data, robot, coords, zeta)
    data.ctrl[:] = tau = rng.normal(size=robot.nzeta)
    mujoco.mj_forward(plant.model, data)
    np.testing.assert_allclose(state.zeta(), zeta, rtol=0, atol=1e-12)
    jac = np.zeros((3, plant.model.nv))
    mujoco.mj_jac(plant.model, data, jac, None, state.end_point(), plant.end_body)
    pin.computeJointJacobians(robot.model, pdata, q)
    J = pin.getFrameJacobian(robot.model, pdata, robot.frame_end, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
    np.testing.assert_allclose(jac @ data.qvel, J @ robot.S @ zeta, rtol=0, atol=1e-12)
    assert data.qfrc_actuator @ data.qvel == pytest.approx(tau @ zeta, rel=1e-12)


def test_a_run_ends_unstable_at_the_first_sample_whose_joint_rate_is_beyond_the_limit(paper, monkeypatch):
    """The rate guard: with the limit set to the largest joint rate a short run reached by sample k (the
    rates rising there), the same run (MuJoCo is deterministic) keeps sample k, a rate at the limit and not
    beyond it, and ends 'unstable' at the first sample beyond, saying so."""
    plant = mp.build_mujoco(paper, friction=5.0, settle=0.05)
    start = SIMULATION_I.initial_coordinates

    def run():
        return mp.simulate_mujoco(plant, _controller(paper), initial_coordinates=start, duration=0.012, dt=0.001)

    free = run()
    assert free.completed and len(free.t) == 13
    rates = np.max(np.abs(free.zeta), axis=1)
    k = 6
    assert rates[k] > 0 and np.all(rates[:k] <= rates[k]) and rates[k + 1] > rates[k]
    monkeypatch.setattr(mp, "MAX_JOINT_RATE", float(rates[k]))
    guarded = run()
    assert guarded.status == mp.STATUS_UNSTABLE and "diverges" in guarded.message
    assert len(guarded.t) == k + 1 and guarded.stop_time == pytest.approx(free.t[k], abs=1e-12)
    assert f"t={free.t[k + 1]:.6g} s" in guarded.message
    np.testing.assert_array_equal(guarded.zeta, free.zeta[: k + 1])


def test_every_friction_trial_runs_with_the_given_settings_and_scenario(paper, monkeypatch):
    """``minimum_friction`` runs each trial with the contact settings it is given, only the friction
    changed, with the scenario's push (or none), on the given robot; ``slip_force`` likewise, at its
    friction."""
    scenario = dataclasses.replace(SIMULATION_I, force=(10.0, 20.0, 30.0, 40.0), duration=1.5)
    given = mp.ContactSettings(timestep=2.5e-4, settle=0.1, wheel_solref=(0.003, 1.0))
    calls = []

    def fake_run(robot, sc, settings, force, plant=None):
        calls.append((robot, sc, settings, force, plant))
        return settings.friction, force

    monkeypatch.setattr(mp, "run_case", fake_run)
    monkeypatch.setattr(mp, "slipped", lambda run, window=None: run[0] < 0.4)
    mu = mp.minimum_friction(paper, scenario, low=0.1, high=2.0, resolution=0.05, settings=given)
    assert 0.4 <= mu <= 0.45 and len(calls) >= 5
    for robot, sc, settings, force, plant in calls:
        assert robot is paper and sc is scenario and force == scenario.force and plant is None
        assert settings == dataclasses.replace(given, friction=settings.friction)
    calls.clear()
    mp.minimum_friction(paper, scenario, low=0.1, high=2.0, settings=given, with_push=False)
    assert calls and all(force is None for *_, force, _ in calls)
    calls.clear()
    built = []
    monkeypatch.setattr(mp, "build_mujoco", lambda robot, settings=None, **kw: built.append(settings) or "plant")
    monkeypatch.setattr(mp, "slipped", lambda run, window=None: run[1] is not None and max(run[1]) > 50.0)
    force = mp.slip_force(paper, scenario, direction=(0.0, 0.0, 0.0, 1.0), friction=0.8, high=100.0, settings=given)
    assert 50.0 <= force <= 51.0
    assert built == [dataclasses.replace(given, friction=0.8)]
    assert all(settings == built[0] and plant == "plant" and robot is paper for robot, _, settings, _, plant in calls)


class _Recorder:
    """Stands for a MuJoCo or an ideal run: records what it is called with."""

    def __init__(self, status: str = "completed") -> None:
        self.calls: list[tuple[tuple, dict]] = []
        self.status = status

    def __call__(self, *args, **kwargs):
        self.calls.append((args, kwargs))
        return types.SimpleNamespace(status=self.status)


def test_every_argument_of_simulation_one_on_mujoco_reaches_its_runs(paper, monkeypatch):
    """``simulation_one_mujoco`` builds the plant from ``plant`` (else the robot) with ``settings``; each
    case's MuJoCo run gets its law (the robot, the scenario's line and gains, compensation and observer per
    case, the chosen controller and its options), the scenario's start, duration and push (none when
    undisturbed), ``dt``, ``control_rate``, ``torque_limit`` and a progress callback per case; the ideal runs
    get the same robot, plant, scenario, cases, rates, limit, controller and the ideal options. An
    interrupted case ends the study there."""
    from mm_pin.limits import limits_of
    from mm_pin.observer import MomentumObserver
    from mm_pin.qp import LimitAwareController

    scenario = dataclasses.replace(SIMULATION_I, duration=0.7, kp=(9.0, 9.0, 16.0, 16.0), kv=(6.0, 6.0, 8.0, 8.0),
                                   line_start=(0.6, -0.1), line_velocity=(0.1, 0.05), observer_gain=80.0)
    loaded = paper.with_payload(1.0)
    settings = mp.ContactSettings(friction=3.0, timestep=2.5e-4)
    built, runs, ideal = [], _Recorder(), _Recorder()
    real_build = mp.build_mujoco

    def build(robot, s=None, **kw):
        built.append((robot, s))
        return real_build(robot, s, **kw)

    monkeypatch.setattr(mp, "build_mujoco", build)
    monkeypatch.setattr(mp, "simulate_mujoco", runs)
    monkeypatch.setattr(mp, "simulation_one", ideal)
    labels = []
    cases = ("disturbed", "undisturbed", "uncompensated", "estimated")
    mp.simulation_one_mujoco(paper, scenario, cases=cases, settings=settings, control_rate=2000.0, dt=0.02,
                             progress_factory=lambda label: labels.append(label) or label, plant=loaded,
                             torque_limit=[50.0, 50.0, 40.0, 40.0], controller="qp",
                             controller_options={"limits": "none", "period": 0.002}, method="RK45", rtol=1e-7)
    assert built == [(loaded, settings)]
    assert len(runs.calls) == 4 and labels[:4] == [f"{c} (MuJoCo)" for c in cases]
    for case, (args, kw) in zip(cases, runs.calls, strict=True):
        plant, law = args
        assert plant.robot is loaded and plant.settings == settings
        assert isinstance(law, LimitAwareController) and law.robot is paper and law.period == 0.002
        assert law.limits.source == "none"
        assert law.kp.tolist() == list(scenario.kp) and law.kv.tolist() == list(scenario.kv)
        p, v, _ = law.trajectory(0.0)
        assert p.tolist() == [0.6, -0.1] and v.tolist() == [0.1, 0.05]
        assert law.compensate == (case != "uncompensated")
        observer = law.disturbance_estimate
        assert (observer is not None) == (case == "estimated")
        if observer is not None:
            assert isinstance(observer, MomentumObserver)
            np.testing.assert_allclose(observer.K, MomentumObserver(paper, 80.0).K, rtol=1e-15)
        push = kw["disturbance"]
        if case == "undisturbed":
            assert push is None
        else:
            assert tuple(push.force) == tuple(scenario.force) and (push.start, push.stop) == scenario.window
        assert kw["initial_coordinates"] == scenario.initial_coordinates and kw["duration"] == 0.7
        assert kw["dt"] == 0.02 and kw["control_rate"] == 2000.0 and kw["torque_limit"] == [50.0, 50.0, 40.0, 40.0]
        assert kw["progress"] == f"{case} (MuJoCo)" and kw["announce"] is False
        assert kw["metadata"] == {"case": case, "scenario": dataclasses.asdict(scenario)}
    (args, kw), = ideal.calls
    assert args == (paper, scenario) and kw["cases"] == cases and kw["plant"] is loaded
    assert kw["dt"] == 0.02 and kw["control_rate"] == 2000.0 and kw["torque_limit"] == [50.0, 50.0, 40.0, 40.0]
    assert kw["controller"] == "qp" and kw["controller_options"] == {"limits": "none", "period": 0.002}
    assert kw["method"] == "RK45" and kw["rtol"] == 1e-7
    assert kw["progress_factory"]("disturbed") == "disturbed (ideal)"
    # no ideal runs when not asked; the limit-aware controller's efforts become both plants' torque limit
    ideal.calls.clear()
    runs.calls.clear()
    efforts = limits_of(paper, "none").with_effort([70.0, 60.0, 50.0, 40.0])
    mp.simulation_one_mujoco(paper, scenario, cases=("disturbed",), ideal=False, controller="qp",
                             controller_options={"limits": efforts})
    assert not ideal.calls and runs.calls[0][1]["torque_limit"] == [70.0, 60.0, 50.0, 40.0]
    # an interrupted case ends the study: no later case, no ideal run
    stopped = _Recorder("interrupted")
    monkeypatch.setattr(mp, "simulate_mujoco", stopped)
    results, ideal_results = mp.simulation_one_mujoco(paper, scenario, cases=("disturbed", "undisturbed"))
    assert len(stopped.calls) == 1 and list(results) == ["disturbed"] and ideal_results == {} and not ideal.calls


def _quat_about(axis: int, angle: float) -> np.ndarray:
    quat = np.zeros(4)
    quat[0], quat[1 + axis] = np.cos(angle / 2), np.sin(angle / 2)
    return quat


def _rotation(quat: np.ndarray) -> np.ndarray:
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, np.asarray(quat, dtype=float))
    return R.reshape(3, 3)


@pytest.mark.parametrize("where", ["origin", "ahead"])
def test_placing_with_a_settled_tilt_turns_it_to_the_new_heading_about_the_vertical(where, tmp_path):
    """``_place`` with the tilt the platform settled to (a yaw of its own and a small roll and pitch):
    the new orientation is the settled one turned about the world's vertical, by the new heading less
    the settled yaw, so the roll and pitch are kept and the heading is the one asked; P0 (at the
    platform's origin, or 0.12 m ahead of it, where the tilt moves it) is over the asked x, y, at the
    given height, with the joints at their angles."""
    from pathlib import Path

    if where == "origin":
        robot = MobileManipulator.paper()
    else:
        urdf = (Path(__file__).resolve().parent.parent / "urdf" / "mobile_manipulator.urdf").read_text()
        for side in ("-0.171", "0.171"):
            urdf = urdf.replace(f'<origin xyz="0 {side} 0.075"', f'<origin xyz="0.12 {side} 0.075"')
        (tmp_path / "ahead.urdf").write_text(urdf)
        robot = MobileManipulator.from_urdf(tmp_path / "ahead.urdf", p0_frame=None)
    plant = mp.build_mujoco(robot)
    assert plant.p0_offset[0] == (0.0 if where == "origin" else pytest.approx(0.12, abs=1e-15))
    data = mujoco.MjData(plant.model)
    tilt = np.empty(4)
    mujoco.mju_mulQuat(tilt, _quat_about(2, 0.8), _quat_about(0, 0.04))
    mujoco.mju_mulQuat(tilt, tilt.copy(), _quat_about(1, -0.03))
    coords = np.array([0.4, -0.7, 2.0, 0.3, -0.2, 0.6, -0.4])
    mp._place(plant, data, coords, height=0.012, tilt=tilt)
    R_new, R_tilt = _rotation(data.qpos[3:7]), _rotation(tilt)
    turn = R_new @ R_tilt.T  # a turn about the world's vertical: it keeps the z axis
    assert np.allclose(turn[2], [0.0, 0.0, 1.0], rtol=0, atol=1e-12)
    assert np.allclose(turn[:, 2], [0.0, 0.0, 1.0], rtol=0, atol=1e-12)
    # the heading (the platform's x axis seen from above) is the one asked
    assert np.arctan2(R_new[1, 0], R_new[0, 0]) == pytest.approx(2.0, abs=1e-12)
    assert abs(np.arctan2(R_tilt[1, 0], R_tilt[0, 0]) - 0.8) < 0.01  # the settled yaw was not it
    assert data.qpos[2] == 0.012
    mujoco.mj_forward(plant.model, data)
    assert np.allclose(mp._State(plant, data).p0()[:2], coords[:2], rtol=0, atol=1e-12)
    assert np.allclose(data.qpos[plant.qpos], robot.signs * coords[3:], rtol=0, atol=0)


def test_the_searches_default_to_the_papers_robot_and_its_scenario(monkeypatch):
    """With no robot and no scenario, ``minimum_friction`` and ``slip_force`` run the paper's robot in
    its scenario (Simulation I, with its push); a robot given alone runs in its own scenario."""
    from mm_pin.scenario import scenario_for

    calls = []

    def fake_run(robot, sc, settings, force, plant=None):
        calls.append((robot, sc, force))
        return settings.friction, force

    monkeypatch.setattr(mp, "run_case", fake_run)
    monkeypatch.setattr(mp, "build_mujoco", lambda robot, settings=None, **kw: None)
    monkeypatch.setattr(mp, "slipped", lambda run, window=None: run[0] < 0.4)
    assert 0.4 <= mp.minimum_friction(low=0.1, high=2.0, resolution=0.05) <= 0.45
    assert calls and all(sc == SIMULATION_I and force == SIMULATION_I.force for _, sc, force in calls)
    assert all(robot.describe() == MobileManipulator.paper().describe() for robot, _, _ in calls)
    calls.clear()
    monkeypatch.setattr(mp, "slipped", lambda run, window=None: run[1] is not None and max(run[1]) > 50.0)
    assert 50.0 <= mp.slip_force(direction=(0.0, 0.0, 0.0, 1.0), high=100.0) <= 51.0
    assert calls and all(sc == SIMULATION_I for _, sc, _ in calls)
    calls.clear()
    tiago = MobileManipulator.from_name("tiago")
    monkeypatch.setattr(mp, "slipped", lambda run, window=None: run[0] < 0.4)
    mp.minimum_friction(tiago, low=0.1, high=2.0, resolution=0.05)
    assert calls and all(robot is tiago and sc == scenario_for(tiago) and force == scenario_for(tiago).force
                         for robot, sc, force in calls)
    assert scenario_for(tiago) != SIMULATION_I


def test_a_mujoco_run_whose_result_would_pass_the_size_limit_is_refused_before_it_starts(paper, monkeypatch):
    """The size check before a MuJoCo run counts at least the arrays its result holds: with the limit
    set one byte below those of a short run's result, the same run is refused, saying how many samples
    and GB it would need; at the default limit it runs."""
    import mm_pin.simulate as sim

    plant = mp.build_mujoco(paper, mp.ContactSettings(settle=0.01))
    run = dict(initial_coordinates=SIMULATION_I.initial_coordinates, duration=0.02, dt=0.002)
    res = mp.simulate_mujoco(plant, _controller(paper), **run)
    assert res.completed and len(res.t) == 11
    held = sum(a.nbytes for a in (res.t, res.coords, res.zeta, res.y, res.yd, res.e, res.tau, res.w,
                                  res.w_measured, res.energy, res.kinetic, *res.contact.values()))
    monkeypatch.setattr(sim, "MAX_RESULT_BYTES", held - 1)
    with pytest.raises(InputError, match=r"is 11 samples, .* GB of results"):
        mp.simulate_mujoco(plant, _controller(paper), **run)


def test_the_mujoco_summary_compares_each_case_with_its_ideal_run_where_both_have_samples(robot):
    """``summarize_mujoco`` gives each case the ideal run's status, the largest output difference over
    the samples both runs have, and the time it was compared until; a case whose ideal run is missing or
    empty has none of them."""
    from mm_pin.simulate import simulate

    res = simulate(robot, DecouplingController(robot), duration=0.3, dt=0.05, backend="reference")
    other = simulate(robot, DecouplingController(robot, kp=9.0, kv=6.0), duration=0.2, dt=0.05,
                     backend="reference")
    other = dataclasses.replace(other, status="singular")
    empty = dataclasses.replace(other, t=other.t[:0], y=other.y[:0])
    summary = mp.summarize_mujoco({"undisturbed": res, "disturbed": res, "estimated": res},
                                  {"undisturbed": other, "estimated": empty}, SIMULATION_I)
    entry = summary["cases"]["undisturbed"]
    assert entry["ideal_status"] == "singular"
    n = len(other.t)
    assert n == 5 and entry["compared_until_s"] == pytest.approx(0.2, abs=1e-12)
    assert entry["max_output_difference_from_ideal_m"] == float(np.max(np.abs(res.y[:n] - other.y[:n])))
    assert entry["max_output_difference_from_ideal_m"] > 0.0
    for case in ("disturbed", "estimated"):
        assert not {"ideal_status", "compared_until_s", "max_output_difference_from_ideal_m"} & set(
            summary["cases"][case])


def test_a_long_mujoco_run_is_announced_with_its_steps_cases_and_time_in_seconds_or_minutes(caplog):
    """The announcement of a MuJoCo run: none up to NOTICE_SECONDS (the bound itself included: "more
    than"); above it one warning with the steps of all the cases, the case count only for more than one
    case, the timestep, and the time of all the cases in seconds under two minutes, in minutes from
    then on."""
    import logging

    from mm_pin.simulate import NOTICE_SECONDS

    def announced(seconds, cases):
        caplog.clear()
        cost = mp.MujocoCost(steps=250000.0, samples=1000.0, seconds=seconds, timestep=0.002)
        with caplog.at_level(logging.WARNING, logger="mm_pin"):
            mp.announce_mujoco_run(cost, cases=cases)
        return [r.getMessage() for r in caplog.records if r.name == "mm_pin"]

    assert announced(NOTICE_SECONDS, 1) == [] and announced(NOTICE_SECONDS / 4, 4) == []
    (one,) = announced(100.0, 1)
    assert "2.5e+05 MuJoCo steps at a timestep of 0.002 s, about 100 s to compute" in one
    assert "case" not in one
    (four,) = announced(29.75, 4)
    assert "1e+06 MuJoCo steps (4 cases) at a timestep of 0.002 s, about 119 s to compute" in four
    (minutes,) = announced(30.0, 4)
    assert "(4 cases) at a timestep of 0.002 s, about 2 min to compute" in minutes
    (long,) = announced(1500.0, 2)
    assert "5e+05 MuJoCo steps (2 cases)" in long and "about 50 min to compute" in long


@pytest.mark.parametrize(("link", "body"), [("link1", "arm_joint1"), ("wheel_left", "wheel_left_joint"),
                                            ("platform", "platform")])
def test_a_moving_body_without_mass_is_refused_naming_its_body(tmp_path, link, body):
    """MuJoCo needs a positive mass for every moving body: a description whose moving link has no
    ``<inertial>`` (an arm link, a wheel, the platform) is an InputError naming that body (the joint
    that moves it, or the platform) and the link, with its 0 kg, before MuJoCo compiles anything."""
    import xml.etree.ElementTree as ET

    from mm_pin import build_urdf

    root = ET.fromstring(build_urdf())
    (element,) = [e for e in root.iter("link") if e.get("name") == link]
    element.remove(element.find("inertial"))
    path = tmp_path / "massless.urdf"
    path.write_text(ET.tostring(root, encoding="unicode"))
    robot = MobileManipulator.from_urdf(path)
    with pytest.raises(InputError, match=f"^MuJoCo needs a positive mass for every moving body; '{body}' "
                                         rf"\(link '{link}'\) has 0.0 kg"):
        mp.build_mujoco(robot)


def _wheel_sample(right_slip: tuple[float, float] = (0.0, 0.0), left_slip: tuple[float, float] = (0.0, 0.0),
                  normal: tuple[float, float] = (100.0, 100.0),
                  friction: tuple[tuple[float, float], tuple[float, float]] = ((0.0, 0.0), (0.0, 0.0))) -> np.ndarray:
    """One control sample's contact values, a row per wheel [right, left] in ``CONTACT_KEYS`` order."""
    return np.array([[*right_slip, normal[0], *friction[0]], [*left_slip, normal[1], *friction[1]]])


def test_the_grip_record_joins_consecutive_slipping_samples_into_one_stretch_and_opens_a_new_one_after_a_grip():
    """Fed hand-built samples, the grip record keeps one ``[start, end]`` stretch while any wheel slides
    (one wheel handing the slide to the other does not split it), starts a new one only after a sample
    where both grip (a stretch of one sample starts and ends at its time), and counts a wheel as sliding
    when its contact point moves faster than ``SLIP_SPEED`` along or across its heading (not at exactly
    that speed)."""
    fast, edge = 10 * mp.SLIP_SPEED, mp.SLIP_SPEED
    grip = mp._Grip()
    samples = [
        (0.0, _wheel_sample()),
        (0.1, _wheel_sample(right_slip=(fast, 0.0))),      # the right wheel slides along its heading
        (0.2, _wheel_sample(right_slip=(0.0, -fast))),     # ... then across it: still one stretch
        (0.3, _wheel_sample(left_slip=(fast, 0.0))),       # the left takes over: still the same stretch
        (0.4, _wheel_sample(right_slip=(edge, 0.0))),      # at exactly SLIP_SPEED: gripping
        (0.5, _wheel_sample(left_slip=(0.0, fast))),       # a new stretch
        (0.6, _wheel_sample(right_slip=(fast, 0.0), left_slip=(fast, 0.0))),
        (0.7, _wheel_sample()),
        (0.8, _wheel_sample(right_slip=(fast, fast))),     # a stretch of one sample starts and ends there
        (0.9, _wheel_sample()),
    ]
    for t, values in samples:
        grip.update(t, values, 1.0)
    out = grip.summary()
    assert out["slip_intervals_s"] == [[0.1, 0.3], [0.5, 0.6], [0.8, 0.8]] and out["slipped"]
    assert out["first_slip_s"] == [0.1, 0.3]
    # right slides at 0.1, 0.2, 0.6, 0.8; left at 0.3, 0.5, 0.6; of 10 samples
    assert out["slipping_fraction"] == [4 / 10, 3 / 10]
    assert out["peak_slip_m_s"] == pytest.approx([2 ** 0.5 * fast, fast], rel=1e-12)  # the speed of (fast, fast)
    quiet = mp._Grip()
    for t in (0.0, 0.1):
        quiet.update(t, _wheel_sample(right_slip=(edge, 0.0), left_slip=(0.0, edge)), 1.0)
    assert quiet.summary()["slip_intervals_s"] == [] and not quiet.summary()["slipped"]
    assert quiet.summary()["first_slip_s"] == [None, None]


def test_the_grip_record_keeps_each_wheels_peak_friction_use_and_least_normal_force():
    """Friction use is ``|F_t| / (mu N)`` per wheel, its peak over the samples; a wheel off the floor
    (N = 0) uses none of it; the least normal force is each wheel's own (``None`` before any sample)."""
    assert mp._Grip().summary()["min_normal_N"] == [None, None]
    grip = mp._Grip()
    mu = 0.5
    # right: |(30, 40)| = 50 N of friction on 200 N at mu 0.5 -> half the cone; left: 10 N on 100 N -> 0.2
    grip.update(0.0, _wheel_sample(normal=(200.0, 100.0), friction=((30.0, 40.0), (0.0, 10.0))), mu)
    # right lifts off (no normal force, friction reported but unusable), left: 40 N on 100 N -> 0.8
    grip.update(0.1, _wheel_sample(normal=(0.0, 100.0), friction=((5.0, 0.0), (40.0, 0.0))), mu)
    grip.update(0.2, _wheel_sample(normal=(150.0, 80.0)), mu)
    out = grip.summary()
    assert out["peak_friction_use"] == pytest.approx([0.5, 0.8], rel=1e-12)
    assert out["min_normal_N"] == [0.0, 80.0]
    assert out["slip_intervals_s"] == [] and out["slipping_fraction"] == [0.0, 0.0]


def test_the_friction_use_of_a_lightly_loaded_wheel_is_its_friction_over_its_own_cone():
    """Friction use is ``|F_t| / (mu N)`` at any load, also when ``mu N`` is far below 1 N (a small robot,
    a wheel nearly lifting off): 0.06 N of friction on 0.2 N at mu 0.5 is 0.6 of the cone, 3e-4 N on
    1e-3 N at mu 0.4 is 0.75; a wheel off the floor (N = 0) still uses none."""
    grip = mp._Grip()
    grip.update(0.0, _wheel_sample(normal=(0.2, 0.0), friction=((0.0, 0.06), (0.01, 0.0))), 0.5)
    grip.update(0.1, _wheel_sample(normal=(1e-3, 0.0), friction=((3e-4, 0.0), (0.02, 0.0))), 0.4)
    assert grip.summary()["peak_friction_use"] == pytest.approx([0.75, 0.0], rel=1e-12)
    single = mp._Grip()
    single.update(0.0, _wheel_sample(normal=(0.2, 0.2), friction=((0.0, 0.06), (0.036, 0.048))), 0.5)
    assert single.summary()["peak_friction_use"] == pytest.approx([0.6, 0.6], rel=1e-12)


def test_a_grip_case_without_a_plant_builds_one_from_the_robot_and_its_settings(paper, monkeypatch):
    """``run_case`` with no ``plant`` builds the MuJoCo plant of ``robot`` with ``settings`` and runs on
    that one (not on ``None``), with the push and the control rate it was given."""
    built, seen = [], {}
    settings = mp.ContactSettings(friction=2.0)
    sentinel = object()

    def build(robot, s=None, **kw):
        built.append((robot, s))
        return sentinel

    def fake_run(plant, controller, **kw):
        seen.update(plant=plant, **kw)
        return None

    monkeypatch.setattr(mp, "build_mujoco", build)
    monkeypatch.setattr(mp, "simulate_mujoco", fake_run)
    mp.run_case(paper, SIMULATION_I, settings, [0.0, 0.0, 0.0, 5.0], control_rate=500.0)
    assert built == [(paper, settings)]
    assert seen["plant"] is sentinel and seen["control_rate"] == 500.0
    assert seen["disturbance"] is not None and seen["duration"] == SIMULATION_I.duration


@pytest.mark.parametrize("cases", [("disturbed", "pushed"), ("Disturbed",)])
def test_simulation_one_on_mujoco_rejects_an_unknown_case_before_building_anything(paper, monkeypatch, cases):
    """An unknown case name is an ``InputError`` naming it, raised before the MuJoCo plant is built (a
    typo costs nothing and never runs as some other case)."""

    def build(*args, **kw):
        raise AssertionError("built a plant for an unknown case")

    monkeypatch.setattr(mp, "build_mujoco", build)
    with pytest.raises(InputError, match="unknown Simulation I cases") as info:
        mp.simulation_one_mujoco(paper, SIMULATION_I, cases=cases, ideal=False)
    assert repr(cases[-1]) in str(info.value)


def test_a_mujoco_runs_metadata_holds_the_controllers_settings_but_not_its_condition_limit(paper):
    """A MuJoCo run's metadata carries the controller's description (gains, ``compensate``, ``paper_D``)
    as the ideal run's does; only ``cond_limit`` is left out."""
    plant = mp.build_mujoco(paper)
    law = DecouplingController(paper, Line(SIMULATION_I.line_start, SIMULATION_I.line_velocity),
                               kp=(9.0, 9.0, 16.0, 16.0), kv=(6.0, 6.0, 8.0, 8.0), compensate=False)
    res = mp.simulate_mujoco(plant, law, initial_coordinates=SIMULATION_I.initial_coordinates, duration=0.005,
                             dt=0.005, announce=False)
    meta = res.metadata
    assert meta["kp"] == [9.0, 9.0, 16.0, 16.0] and meta["kv"] == [6.0, 6.0, 8.0, 8.0]
    assert meta["compensate"] is False and meta["paper_D"] == law.paper_D
    assert "cond_limit" not in meta
