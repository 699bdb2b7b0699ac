"""Closed-loop simulation: decoupling, linear error dynamics, stops, result files."""

import math

import numpy as np
import pytest

from mm_pin import InputError, MobileManipulator, ResultFileError
from mm_pin.control import DecouplingController
from mm_pin.disturbance import FunctionDisturbance, NoDisturbance, Pulse, Sinusoid, Step
from mm_pin.results import COLUMNS
from mm_pin.scenario import SIMULATION_I
from mm_pin.simulate import SimulationResult, simulate
from mm_pin.trajectory import Circle, FunctionTrajectory


@pytest.fixture(scope="module")
def sim1(simulation_one_runs):
    """Simulation I's cases, run once for the session (conftest)."""
    return simulation_one_runs


def _pd_error(t, e0, ed0, kp, kv):
    """Analytic solution of ``e'' + kv e' + kp e = 0`` from ``e(0), e'(0)``."""
    disc = kv * kv - 4 * kp
    if abs(disc) < 1e-12:
        lam = -kv / 2
        return (e0 + (ed0 - lam * e0) * t) * np.exp(lam * t)
    if disc > 0:
        l1, l2 = (-kv + math.sqrt(disc)) / 2, (-kv - math.sqrt(disc)) / 2
        a = (ed0 - l2 * e0) / (l1 - l2)
        return a * np.exp(l1 * t) + (e0 - a) * np.exp(l2 * t)
    sigma, omega = -kv / 2, math.sqrt(-disc) / 2
    return np.exp(sigma * t) * (e0 * np.cos(omega * t) + (ed0 - sigma * e0) / omega * np.sin(omega * t))


def test_disturbed_and_undisturbed_outputs_agree(sim1):
    """Decoupling: the outputs with and without the 100 N pulse agree to 1e-8 m all run long."""
    d, u = sim1["disturbed"], sim1["undisturbed"]
    assert d.completed and u.completed and d.t[-1] == pytest.approx(6.0)
    assert d.decoupling_residual(u) < 1e-8
    # ... while the torques do change during the pulse
    window = (d.t > 1.0) & (d.t < 2.0)
    assert np.abs(d.tau[window] - u.tau[window]).max() > 5.0
    assert np.abs(d.tau[~window] - u.tau[~window]).max() < 1e-6


def test_uncompensated_case_is_not_decoupled_and_stops_cleanly(sim1):
    """Without ``gamma w`` the outputs leave the undisturbed ones; the run ends with the
    'singular' status at the arm singularity, keeping the samples computed before it."""
    unc, u = sim1["uncompensated"], sim1["undisturbed"]
    assert unc.decoupling_residual(u) > 1e-2
    assert unc.status == "singular" and "singular" in unc.message and "t=" in unc.message
    assert 1.0 < unc.stop_time < 6.0 and len(unc.t) == math.floor(unc.stop_time / 0.01) + 1
    assert np.all(np.isfinite(unc.coords)) and abs(np.sin(unc.final_state[6])) < 1e-3
    assert f"t={unc.stop_time:.6g}" in unc.message


def _initial_error_rates(scenario=SIMULATION_I):
    """At rest ``ydot = 0``, so ``e'(0) = -yd'(0)``: the task velocity, and the same
    velocity turned into the platform frame (``phi(0) = 0``, ``p0' = 0``)."""
    vx, vy = scenario.line_velocity
    phi = scenario.initial_coordinates[2]
    c, s = math.cos(phi), math.sin(phi)
    return -np.array([vx, vy, c * vx + s * vy, -s * vx + c * vy])


@pytest.mark.parametrize("case", ["disturbed", "undisturbed"])
def test_errors_follow_the_pd_solution(sim1, case):
    """Each error equals the analytic solution of ``e'' + 10 e' + 25 e = 0`` to 1e-6 m."""
    res = sim1[case]
    ed0 = _initial_error_rates()
    for k in range(4):
        expected = _pd_error(res.t, res.e[0, k], ed0[k], 25.0, 10.0)
        assert np.abs(res.e[:, k] - expected).max() < 1e-6


def test_other_gains_give_other_linear_dynamics():
    """With ``Kp = 16, Kv = 10`` (roots -2, -8) the errors follow that solution instead."""
    robot = MobileManipulator.paper()
    ctrl = DecouplingController(robot, kp=16.0, kv=10.0)
    res = simulate(robot, ctrl, disturbance=Pulse(), duration=3.0)
    ed0 = _initial_error_rates()
    for k in range(4):
        assert np.abs(res.e[:, k] - _pd_error(res.t, res.e[0, k], ed0[k], 16.0, 10.0)).max() < 1e-6
        assert np.abs(res.e[:, k] - _pd_error(res.t, res.e[0, k], ed0[k], 25.0, 10.0)).max() > 1e-3


def test_quality_residuals(sim1):
    """Power balance and the heading invariant hold to integration accuracy."""
    for name in ("disturbed", "undisturbed", "uncompensated"):
        res = sim1[name]
        assert res.power_balance_residual() < 1e-6 * max(1.0, np.abs(res.kinetic).max())
        assert res.constraint_residual() < 1e-9


def test_disturbance_window_is_resolved_exactly(sim1):
    """The pulse is off at t = 1 and t = 2 exactly and on strictly between."""
    d = sim1["disturbed"]
    w = dict(zip(np.round(d.t, 10), d.w[:, 0], strict=True))
    assert w[1.0] == 0.0 and w[1.01] == 100.0 and w[1.99] == 100.0 and w[2.0] == 0.0


def test_measured_disturbance_kept_apart():
    """A controller that measures nothing behaves like the uncompensated one."""
    robot = MobileManipulator.paper()
    ctrl = DecouplingController(robot)
    blind = simulate(robot, ctrl, disturbance=Pulse(), measured=NoDisturbance(), duration=1.05)
    clean = simulate(robot, ctrl, duration=1.05)
    assert np.all(blind.w_measured == 0) and blind.w[-1, 0] == 100.0
    assert blind.decoupling_residual(clean) > 1e-5


@pytest.mark.parametrize(
    "disturbance",
    [Step((30.0, -20.0, 10.0, 5.0), 0.5), Sinusoid(), FunctionDisturbance(lambda t: [0, 0, 20 * t, 0], (0.7,))],
)
def test_other_trajectories_and_disturbances_decouple(disturbance):
    """A circle task with a step, a sinusoid or a user disturbance: outputs unaffected."""
    robot = MobileManipulator.paper()
    ctrl = DecouplingController(robot, Circle(centre=(0.6, 0.6), radius=0.6, phase=-math.pi / 2))
    coords = (0.0, -0.15, 0.0, 0.0, 0.0, math.radians(45), math.radians(-60))
    a = simulate(robot, ctrl, disturbance=disturbance, initial_coordinates=coords, duration=2.0)
    b = simulate(robot, ctrl, initial_coordinates=coords, duration=2.0)
    assert a.completed and b.completed
    assert a.decoupling_residual(b) < 1e-8 and np.abs(a.tau - b.tau).max() > 0.1


def test_user_trajectory():
    """A user function trajectory is accepted and its derivatives can be checked."""
    traj = FunctionTrajectory(lambda t: ((0.6 + t, 0.1 * t * t), (1.0, 0.2 * t), (0.0, 0.2)))
    assert traj.check_derivatives(np.linspace(0, 2, 5)) < 1e-8
    robot = MobileManipulator.paper()
    res = simulate(robot, DecouplingController(robot, traj), duration=1.0)
    assert res.completed
    with pytest.raises(InputError, match="position"):
        FunctionTrajectory(lambda t: ((np.nan, 0), (0, 0), (0, 0)))(0.0)


def test_csv_and_npz_round_trip(sim1, tmp_path):
    """Saved results load back equal; the CSV has exactly the documented columns."""
    d = sim1["uncompensated"]
    path = d.save_csv(tmp_path / "r.csv")
    lines = path.read_text().splitlines()
    assert lines[0] == ",".join(COLUMNS)  # a plain CSV: header, then numbers
    assert (tmp_path / "r.json").is_file()
    back = SimulationResult.load(path)
    assert back.status == "singular" and back.stop_time == d.stop_time
    assert np.array_equal(back.coords, d.coords) and np.array_equal(back.tau, d.tau, equal_nan=True)
    back2 = SimulationResult.load(d.save_npz(tmp_path / "r.npz"))
    assert np.array_equal(back2.energy, d.energy) and back2.metadata["case"] == "uncompensated"
    assert back2.power_balance_residual() == d.power_balance_residual()
    with pytest.raises(InputError, match="no energy record"):
        back.power_balance_residual()


def test_bad_files_raise_result_file_error(sim1, tmp_path):
    """Missing, truncated and wrong-column files raise ResultFileError."""
    with pytest.raises(ResultFileError, match="cannot read"):
        SimulationResult.load(tmp_path / "none.csv")
    text = sim1["disturbed"].save_csv(tmp_path / "ok.csv").read_text()
    (tmp_path / "cut.csv").write_text(text[: len(text) // 2])
    with pytest.raises(ResultFileError, match="truncated"):
        SimulationResult.load(tmp_path / "cut.csv")
    (tmp_path / "last.csv").write_text(text[:-3])  # cut inside the last number
    with pytest.raises(ResultFileError, match="incomplete"):
        SimulationResult.load(tmp_path / "last.csv")
    npz = sim1["disturbed"].save_npz(tmp_path / "ok.npz").read_bytes()
    (tmp_path / "cut.npz").write_bytes(npz[: len(npz) // 2])
    with pytest.raises(ResultFileError, match="NPZ"):
        SimulationResult.load(tmp_path / "cut.npz")
    (tmp_path / "cols.csv").write_text("t,x0\n0,1\n")
    with pytest.raises(ResultFileError, match="missing columns"):
        SimulationResult.load(tmp_path / "cols.csv")


@pytest.mark.parametrize("kw", [{"duration": -1.0}, {"dt": 0.0}, {"method": "Euler"}, {"initial_zeta": [0, 0]}])
def test_bad_simulation_options(kw):
    """Invalid options raise InputError naming the option."""
    robot = MobileManipulator.paper()
    with pytest.raises(InputError):
        simulate(robot, DecouplingController(robot), **kw)


def test_result_files_are_ordinary_files(sim1, tmp_path):
    """Atomically written results get the usual permissions (umask applied), not 0600."""
    import os

    old = os.umask(0o022)
    try:
        path = sim1["disturbed"].save_csv(tmp_path / "perm.csv")
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o644
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left behind


def test_interrupted_run_keeps_its_samples():
    """Ctrl-C during a run ends it with status 'interrupted' and the samples up to there."""
    robot = MobileManipulator.paper()

    def stop_after_half_a_second(t, total):
        if t > 0.5:
            raise KeyboardInterrupt

    res = simulate(robot, DecouplingController(robot), duration=2.0, progress=stop_after_half_a_second)
    assert res.status == "interrupted" and "t=" in res.message
    assert 0.5 < res.stop_time < 2.0 and res.t[-1] <= res.stop_time and len(res.t) > 50
    assert np.all(np.isfinite(res.tau))


def test_singular_start_stops_at_once_with_the_status():
    """A start at theta2 = 0 (Phi singular) ends at t = 0 with status 'singular' and the condition
    number in the message, instead of letting the solver fail on NaN torques."""
    robot = MobileManipulator.paper()
    res = simulate(robot, DecouplingController(robot), initial_coordinates=(0, 0, 0, 0, 0, 0.5, 0.0), duration=1.0)
    assert res.status == "singular" and res.stop_time == 0.0 and len(res.t) == 1
    assert "condition number" in res.message and "t=0 s" in res.message
