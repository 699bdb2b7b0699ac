"""Closed-loop simulation: decoupling, linear error dynamics, stops, result files."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mm_pin import InputError, MobileManipulator, PaperParams, ResultFileError
from mm_pin import appendix as ap
from mm_pin.control import DecouplingController
from mm_pin.disturbance import FunctionDisturbance, NoDisturbance, Pulse, Sinusoid, Step
from mm_pin.results import COLUMNS
from mm_pin.scenario import SIMULATION_I
from mm_pin.simulate import CONTACT_KEYS, SimulationResult, _Run, _segments, simulate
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
    kept = d.final_state[: 7 + 4]  # the files keep [coords, zeta] of the state (not the energy integral)
    assert np.array_equal(back.final_state, kept, equal_nan=True) and back.metadata["case"] == "uncompensated"
    back2 = SimulationResult.load(d.save_npz(tmp_path / "r.npz"))
    assert np.array_equal(back2.final_state, kept, equal_nan=True)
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


# The integrator's restart at a disturbance's jump, and where the run is cut into segments


#: A push that jumps on at JUMP_TIME (mostly on the platform, so the uncompensated arm stays regular).
JUMP_FORCE = np.array([300.0, -200.0, 4.0, -3.0])
JUMP_TIME = 0.25


def _jump(t: float) -> np.ndarray:
    """Zero before the jump, JUMP_FORCE after, and 50 times it at the jump instant itself: no integration
    stage may evaluate the force exactly there (each segment's force is taken strictly inside it)."""
    if t < JUMP_TIME:
        return np.zeros(4)
    return 50.0 * JUMP_FORCE if t == JUMP_TIME else JUMP_FORCE


def test_restart_at_a_jump_matches_a_piecewise_reference(robot):
    """An uncompensated run through a force jump equals scipy's ``solve_ivp`` run separately on each
    side of the jump (at 1e-13); the same jump left undeclared costs the solver twice the evaluations
    and ten times the error."""
    ctrl = DecouplingController(robot, compensate=False)

    def rhs(t: float, x: np.ndarray, w: np.ndarray) -> np.ndarray:
        coords, zeta = x[:7], x[7:11]
        q = robot.configuration_from_coordinates(coords)
        rd = robot.reduced_dynamics(q, zeta)
        generalised = rd.Q @ ctrl(t, coords, zeta, w).tau + rd.D @ w
        return np.concatenate((robot.coordinate_rates(coords, zeta), np.linalg.solve(rd.P, rd.xi + generalised),
                               [zeta @ generalised]))

    opts = dict(method="DOP853", rtol=1e-13, atol=1e-13, dense_output=True)
    x0 = np.concatenate((robot.home, np.zeros(4), [0.0]))
    before = solve_ivp(rhs, (0.0, JUMP_TIME), x0, args=(np.zeros(4),), **opts)
    after = solve_ivp(rhs, (JUMP_TIME, 0.6), before.y[:, -1], args=(JUMP_FORCE,), **opts)
    runs = {}
    for declared in (True, False):
        res = simulate(robot, ctrl, disturbance=FunctionDisturbance(_jump, (JUMP_TIME,) if declared else ()),
                       duration=0.6, rtol=1e-12, atol=1e-12)
        assert res.completed and len(res.t) == 61
        ref = np.array([before.sol(t) if t <= JUMP_TIME else after.sol(t) for t in res.t])
        runs[declared] = (np.abs(np.column_stack((res.coords, res.zeta, res.energy)) - ref).max(), res.nfev)
    assert runs[True][0] < 1e-10 < runs[False][0]
    assert runs[True][1] < 0.75 * runs[False][1]


def test_segments_cut_at_the_inner_breakpoints_only():
    """The integration restarts at every jump strictly inside ``(t0, t_final)``, once per jump time; a
    window that starts before the run (or after a nonzero start) cuts it only where it jumps inside."""
    assert _segments(0.0, 3.0, [Pulse(start=1.0, stop=2.0), Pulse(start=2.0, stop=3.0), Step(start=0.0)]) == [
        (0.0, 1.0), (1.0, 2.0), (2.0, 3.0)]
    assert _segments(0.5, 1.5, [Pulse(start=-1.0, stop=1.0), Step(start=1.5)]) == [(0.5, 1.0), (1.0, 1.5)]
    assert _segments(0.5, 1.5, [Pulse(start=0.5, stop=1.5)]) == [(0.5, 1.5)]
    assert _segments(0.0, 1.0, []) == [(0.0, 1.0)]


# The result's quality measures on hand-made records (exact binary fractions, known answers)


def _record(t, coords, zeta=None, y=None, tau=None, energy=None, kinetic=None, potential=None, c=0.25):
    n = len(t)
    zeros = np.zeros((n, 4))
    return SimulationResult(
        t=np.asarray(t, dtype=float), coords=np.asarray(coords, dtype=float),
        zeta=zeros if zeta is None else np.asarray(zeta, dtype=float), y=zeros if y is None else np.asarray(y),
        yd=zeros, e=zeros, tau=zeros if tau is None else np.asarray(tau, dtype=float), w=zeros, w_measured=zeros,
        energy=np.zeros(n) if energy is None else np.asarray(energy, dtype=float),
        kinetic=np.zeros(n) if kinetic is None else np.asarray(kinetic, dtype=float),
        potential=None if potential is None else np.asarray(potential, dtype=float), metadata={"c": c})


def test_constraint_residual_is_the_drift_of_the_heading_invariant():
    """``phi - c (theta_r - theta_l)`` minus its first value: a heading that starts at 3 rad and turns
    past pi keeps the invariant (residual 0), an offset of 2^-10 rad at one sample is found exactly."""
    t = [0.0, 0.5, 1.0]
    wheels = np.array([[0.0, 0.0], [8.0, 2.0], [16.0, 4.0]])  # c (theta_r - theta_l) = 0, 1.5, 3 rad
    phi = 3.0 + 0.25 * (wheels[:, 0] - wheels[:, 1])  # 3 -> 6 rad: past pi, never wrapped
    coords = np.column_stack((np.zeros(3), np.zeros(3), phi, wheels, np.zeros((3, 2))))
    assert _record(t, coords).constraint_residual() == 0.0
    coords[1, 2] += 2.0**-10
    assert _record(t, coords).constraint_residual() == 2.0**-10
    assert _record(t, coords).constraint_residual(c=0.5) == 3.0  # another c: 3 rad of drift at t = 1


def test_power_balance_residual_is_the_gap_between_energy_in_and_energy_gained():
    """``max |KE + PE - KE(0) - PE(0) - E|``: energy in = kinetic gained + potential gained is 0."""
    t, coords = [0.0, 1.0, 2.0], np.zeros((3, 7))
    kinetic, potential = [1.0, 3.0, 2.0], [5.0, 4.0, 7.0]
    balanced = [0.0, 1.0, 3.0]  # (3 + 4) - (1 + 5), (2 + 7) - (1 + 5)
    assert _record(t, coords, energy=balanced, kinetic=kinetic, potential=potential).power_balance_residual() == 0.0
    assert _record(t, coords, energy=[0.0, 1.0, 2.5], kinetic=kinetic,
                   potential=potential).power_balance_residual() == 0.5
    assert _record(t, coords, energy=[0.0, 2.0, -1.0], kinetic=kinetic).power_balance_residual() == 2.0  # no PE
    with pytest.raises(InputError, match="no energy record"):
        _record(t, coords, energy=[0.0, np.nan, 1.0], kinetic=kinetic).power_balance_residual()


def test_record_comparisons_take_the_largest_gap_over_the_common_samples():
    """Decoupling and state residuals take the largest gap over the common samples; the torque change is
    per input; records on other grids are refused."""
    t = [0.0, 0.25, 0.5]
    coords = np.zeros((3, 7))
    a = _record(t, coords, y=np.zeros((3, 4)), tau=np.full((3, 4), 0.25))
    y = np.zeros((3, 4))
    y[1, 3] = -0.125
    tau = np.array([[0.25, 1.25, 0.25, 0.25], [0.25, -1.75, 0.75, 0.25], [0.25, 0.25, 0.25, 0.25]])
    zeta = np.zeros((3, 4))
    zeta[2, 1] = 0.375
    moved = coords.copy()
    moved[1, 2] = -0.25
    b = _record(t, moved, zeta=zeta, y=y, tau=tau)
    assert a.decoupling_residual(b) == 0.125 and b.decoupling_residual(a) == 0.125
    assert a.state_decoupling_residual(b) == 0.375
    assert b.max_torque_change(a).tolist() == [0.0, 2.0, 0.5, 0.0]
    shorter = _record(t[:2], moved[:2], zeta=zeta[:2], y=y[:2], tau=tau[:2])
    assert a.decoupling_residual(shorter) == 0.125  # the common samples only
    assert a.state_decoupling_residual(shorter) == 0.25
    assert shorter.max_torque_change(a).tolist() == [0.0, 2.0, 0.5, 0.0]
    with pytest.raises(InputError, match="same grid"):
        a.decoupling_residual(_record([0.0, 0.25, 0.75], coords))
    with pytest.raises(InputError, match="same grid"):
        a.decoupling_residual(_record([0.0, 0.25 + 1e-9, 0.5], coords))
    assert a.decoupling_residual(_record([0.0, 0.25 + 1e-13, 0.5], coords)) == 0.0  # a rounding gap is the same grid


def test_one_common_sample_is_a_comparison_and_none_is_not():
    """Two records sharing only t = 0 compare at that sample; an empty record cannot be compared."""
    y = np.zeros((1, 4))
    y[0, 2] = 0.5
    one = _record([0.0], np.zeros((1, 7)), y=y)
    other = _record([0.0, 0.25], np.zeros((2, 7)))
    assert one.decoupling_residual(other) == 0.5
    with pytest.raises(InputError, match="same grid"):
        other.decoupling_residual(_record([], np.zeros((0, 7)), y=np.zeros((0, 4))))


# A heading past pi, where R(phi) != R(phi)^T and the angle is never wrapped


def test_a_run_whose_heading_turns_past_pi_stays_continuous_and_decoupled(robot):
    """From phi = 2.9 rad the platform turns past pi (to about 3.75 rad): the heading stays continuous and
    on its invariant, the recorded outputs equal the Appendix's ``y`` at the recorded coordinates, the
    desired outputs are ``p_d`` and ``R(phi)^T (p_d - p0)`` written out, and an asymmetric push
    (30, -20, 10, 15) N leaves the outputs unchanged."""
    phi0 = 2.9
    coords = np.array([0.0, 0.0, phi0, 0.0, 0.0, math.radians(45), math.radians(-60)])
    task = Circle(centre=(0.0, 0.0), radius=0.6, phase=phi0 - 0.2)
    ctrl = DecouplingController(robot, task)
    push = simulate(robot, ctrl, initial_coordinates=coords, duration=2.0,
                    disturbance=Pulse((30, -20, 10, 15), 0.5, 1.0))
    calm = simulate(robot, ctrl, initial_coordinates=coords, duration=2.0)
    assert push.completed and push.coords[-1, 2] > math.pi + 0.5
    assert np.abs(np.diff(push.coords[:, 2])).max() < 0.01 and push.constraint_residual() < 1e-12
    assert push.decoupling_residual(calm) < 1e-8 and np.abs(push.tau - calm.tau).max() > 1.0
    p = PaperParams()
    for i in range(0, len(push.t), 20):
        c = push.coords[i]
        qv, qr, phi_0 = ap.split_coordinates(p, c)
        assert np.abs(push.y[i] - ap.outputs_y(p, qv, qr, phi_0)).max() < 1e-12
        pd = task(push.t[i])[0]
        cs, sn = math.cos(c[2]), math.sin(c[2])
        g = pd - c[:2]
        assert np.abs(push.yd[i] - [pd[0], pd[1], cs * g[0] + sn * g[1], -sn * g[0] + cs * g[1]]).max() < 1e-14
        assert np.abs(push.e[i] - (push.y[i] - push.yd[i])).max() < 1e-15


#: A short Simulation I (push 0.2 < t < 0.4 s, 0.6 s, coarse samples) for the summary's entries.
SHORT_PUSH = dataclasses.replace(SIMULATION_I, duration=0.6, window=(0.2, 0.4))


@pytest.fixture
def short_runs():
    """The disturbed, undisturbed and estimated cases of ``SHORT_PUSH`` (run for each test: a shared
    run would be made inside the first test only, and a test's own view of what it calls is what
    the mutation run's map of the tests records)."""
    from mm_pin.scenario import simulation_one

    return simulation_one(MobileManipulator.paper(), SHORT_PUSH, cases=("disturbed", "undisturbed", "estimated"),
                          dt=0.02)


def test_the_summary_has_its_documented_entries(short_runs):
    """summary.json's documented entries are there under their names: each case's
    ``heading_constraint_residual_rad`` (a small drift of the ideal model's heading invariant), and the
    estimated case's ``observer_settled_estimate_error_Nm``, at most its ``observer_max_estimate_error_Nm``
    (the settled error leaves out the jumps of ``D w`` at the push's edges)."""
    from mm_pin.scenario import summarize

    summary = summarize(short_runs, SHORT_PUSH)
    for case in short_runs:
        residual = summary["cases"][case]["heading_constraint_residual_rad"]
        assert isinstance(residual, float) and 0.0 <= residual < 1e-6
    settled, peak = summary["observer_settled_estimate_error_Nm"], summary["observer_max_estimate_error_Nm"]
    assert isinstance(settled, float) and 0.0 <= settled < peak
    assert set(summary["peak_torque_change_Nm"]) == set(short_runs["disturbed"].names.inputs)


def test_a_case_without_an_energy_record_has_no_power_balance_in_the_summary(short_runs):
    """A case whose plant keeps no energy record (NaN energies, as contact physics writes) has no
    ``power_balance_residual_J`` (None, not a number computed from NaNs); a case with one has a small one."""
    import copy

    from mm_pin.scenario import summarize

    kept = short_runs["undisturbed"]
    unknown = copy.copy(kept)
    unknown.energy = np.full_like(kept.energy, np.nan)
    cases = summarize({"undisturbed": unknown, "disturbed": short_runs["disturbed"]}, SHORT_PUSH)["cases"]
    assert cases["undisturbed"]["power_balance_residual_J"] is None
    balance = cases["disturbed"]["power_balance_residual_J"]
    assert isinstance(balance, float) and 0.0 <= balance < 1e-3


def test_each_case_records_the_scenario_it_ran(short_runs, tmp_path):
    """A case's metadata (and so its JSON sidecar) holds the scenario it ran: the push window, the gains."""
    import json

    for case, res in short_runs.items():
        assert res.metadata["case"] == case
        assert list(res.metadata["scenario"]["window"]) == [0.2, 0.4] and res.metadata["scenario"]["kp"] == 25.0
    path = short_runs["disturbed"].save_csv(tmp_path / "disturbed.csv")
    sidecar = json.loads(path.with_suffix(".json").read_text())
    assert sidecar["scenario"]["window"] == [0.2, 0.4] and sidecar["scenario"]["duration"] == 0.6


def test_the_sample_at_3_s_counts_in_the_error_after_3_s():
    """``max_abs_error_after_3s`` is over t >= 3 s: a 3 s run sampled every 0.5 s has one such sample, its last."""
    from mm_pin.scenario import simulation_one, summarize

    scenario = dataclasses.replace(SIMULATION_I, duration=3.0)
    results = simulation_one(MobileManipulator.paper(), scenario, cases=("undisturbed",), dt=0.5)
    res = results["undisturbed"]
    assert res.t[-1] == 3.0 and res.status == "completed"
    late = summarize(results, scenario)["cases"]["undisturbed"]["max_abs_error_after_3s"]
    assert late is not None and late == pytest.approx(float(np.max(np.abs(res.e[-1]))), rel=1e-12)


def test_a_method_outside_the_cost_tables_step_counts_runs():
    """An implicit scipy method (Radau, not among the explicit methods whose evaluations per step the
    cost estimate knows) runs to the end on the compiled loop, whose cost estimate takes its own path."""
    from mm_pin import kernel

    if kernel.available() is not None:
        pytest.skip(f"no compiled kernel here: {kernel.available()}")
    robot = MobileManipulator.paper()
    res = simulate(robot, DecouplingController(robot), duration=0.2, dt=0.1, method="Radau", rtol=1e-6, atol=1e-8,
                   backend="fast")
    assert res.status == "completed" and res.t[-1] == pytest.approx(0.2)
    assert res.metadata["method"] == "Radau"


def test_a_run_on_the_compiled_loop_integrates_with_the_method_it_is_asked_for():
    """On the compiled closed loop, continuous or sampled, a run asked for RK23 is integrated by RK23 (the loops in
    C are DOP853's): it takes the evaluations the Pinocchio path's RK23 run takes, not the DOP853 run's, and
    reaches the same states; its metadata names RK23."""
    from mm_pin import kernel

    if kernel.available() is not None:
        pytest.skip(f"no compiled kernel here: {kernel.available()}")
    robot = MobileManipulator.paper()
    for options in ({}, {"control_rate": 100.0}):
        def run(method, backend, options=options):
            return simulate(robot, DecouplingController(robot), duration=0.5, dt=0.1, method=method, rtol=1e-6,
                            atol=1e-8, backend=backend, **options)

        fast, reference, dop = run("RK23", "fast"), run("RK23", "reference"), run("DOP853", "fast")
        assert fast.completed and reference.completed and fast.metadata["method"] == "RK23"
        assert dop.nfev != reference.nfev, options  # the two methods take different evaluations here
        # the same solver on rates equal to rounding: the same steps, give or take a step
        assert abs(fast.nfev - reference.nfev) <= 0.02 * reference.nfev, (options, fast.nfev, reference.nfev)
        assert np.abs(fast.coords - reference.coords).max() < 1e-8 and np.abs(fast.zeta - reference.zeta).max() < 1e-8


def test_a_result_of_gigabytes_is_described_in_gb():
    """RunCost.describe gives sizes of 1e9 bytes and more in GB, smaller ones in MB."""
    from mm_pin.simulate import RunCost

    assert "2.5 GB of results" in RunCost(samples=1e7, bytes=2.5e9, seconds=10.0).describe()
    assert "1 GB of results" in RunCost(samples=1e7, bytes=1e9, seconds=10.0).describe()
    assert "250 MB of results" in RunCost(samples=1e6, bytes=2.5e8, seconds=10.0).describe()


def test_a_runs_time_is_described_in_seconds_minutes_or_hours():
    """Under 2 minutes in seconds, under 2 hours in minutes, from 2 hours on in hours."""
    from mm_pin.simulate import RunCost

    cases = {90.0: "about 90 s", 119.0: "about 119 s", 120.0: "about 2 min", 7140.0: "about 119 min",
             7200.0: "about 2 h", 9000.0: "about 2.5 h"}
    for seconds, expected in cases.items():
        assert f"{expected} to compute" in RunCost(samples=1e3, bytes=1e5, seconds=seconds).describe(), seconds


class _CollapsingSolver:
    """A scipy-like solver whose first ``tiny`` steps are 1e-12 s long (far under COLLAPSED_STEP of a
    1 s run); the next one reaches the end."""

    tiny = 0

    def __init__(self, fun, t0, y0, t_bound, **options) -> None:
        self.t, self.y, self.t_bound, self.status, self.taken = t0, np.asarray(y0, dtype=float), t_bound, "running", 0

    def step(self):
        self.taken += 1
        if self.taken <= self.tiny:
            self.t += 1e-12
        else:
            self.t, self.status = self.t_bound, "finished"
        return None


@pytest.mark.parametrize(("tiny", "stops"), [(1000, False), (1001, True)])
def test_the_collapse_guard_stops_after_more_than_collapsed_steps_in_a_row(robot, tiny, stops):
    """The Python loop's guard counts as the compiled loop's (``tiny > COLLAPSED_STEPS``): COLLAPSED_STEPS
    steps in a row shorter than COLLAPSED_STEP of the run are borne, one more stops it ``solver_failed``."""
    from mm_pin.simulate import COLLAPSED_STEPS, _Run

    assert tiny - COLLAPSED_STEPS in (0, 1)
    solver = type("Solver", (_CollapsingSolver,), {"tiny": tiny})
    none = NoDisturbance()
    run = _Run(robot, DecouplingController(robot), none, none, None, np.array([0.0, 1.0]), solver,
               {"rtol": 1e-8, "atol": 1e-10}, None)
    run.duration = 1.0
    x = run.start(np.asarray(SIMULATION_I.initial_coordinates, dtype=float), np.zeros(robot.nzeta), 0)
    end = run.integrate(lambda t, y: np.zeros_like(y), 0.0, 1.0, x, check_singular=False)
    assert (end is None) == stops
    assert run.status == ("solver_failed" if stops else "completed")
    assert run.n_done == (1 if stops else 2)


def test_a_state_that_blew_up_is_named_when_the_mass_matrix_cannot_be_solved(robot):
    """When ``P`` cannot be factorised and a state entry is beyond BLOWN_UP, the error says the motion
    blew up and names that entry and its value."""
    from mm_pin.errors import MmPinError
    from mm_pin.simulate import _accelerations

    coords = np.zeros(robot.n_coordinates)
    zeta = np.zeros(robot.nzeta)
    zeta[1] = 3e7
    with pytest.raises(MmPinError, match=rf"the motion blew up: {robot.names.zeta[1]} reached 3e\+07 \(1 state"):
        _accelerations(robot, np.zeros((robot.nzeta, robot.nzeta)), np.ones(robot.nzeta), coords, zeta)


def test_a_blow_up_names_the_largest_wild_entry_by_magnitude_and_a_non_finite_one_first(robot):
    """Among several state entries beyond BLOWN_UP, the blow-up error names the one of largest magnitude (a large
    negative one before a smaller positive one, whatever the names' order) and counts them all; a NaN or infinite
    entry is named before any finite one."""
    from mm_pin.errors import MmPinError
    from mm_pin.simulate import _accelerations

    P, b = np.zeros((robot.nzeta, robot.nzeta)), np.ones(robot.nzeta)
    coords, zeta = np.zeros(robot.n_coordinates), np.zeros(robot.nzeta)
    coords[0], zeta[1] = 2e7, -5e8  # the coordinate's name sorts after the velocity's
    with pytest.raises(MmPinError, match=rf"blew up: {robot.names.zeta[1]} reached -5e\+08 \(2 state entries"):
        _accelerations(robot, P, b, coords, zeta)
    for runaway in (np.nan, -np.inf):
        zeta[2] = runaway
        with pytest.raises(MmPinError, match=rf"blew up: {robot.names.zeta[2]} reached -?(nan|inf) \(3 state"):
            _accelerations(robot, P, b, coords, zeta)


def test_a_large_run_logs_a_warning_with_its_cost(robot, monkeypatch, caplog):
    """A run above the notice size logs one warning that describes its cost (its size in MB)."""
    import logging

    import mm_pin.simulate as sim

    monkeypatch.setattr(sim, "NOTICE_BYTES", 0.0)
    with caplog.at_level(logging.WARNING, logger=sim._log.name):
        simulate(robot, DecouplingController(robot), duration=0.1, dt=0.05)
    messages = [r.getMessage() for r in caplog.records if r.name == sim._log.name]
    assert len(messages) == 1 and messages[0].startswith("a large run: ") and " MB of results" in messages[0]


def test_the_compiled_loop_reports_progress_during_the_run(robot):
    """Under continuous control on the compiled closed loop, the progress callback is called while the
    run goes on (at times before its end), not only once it has finished."""
    from mm_pin import kernel

    if kernel.available() is not None:
        pytest.skip(f"no compiled kernel here: {kernel.available()}")
    calls = []
    res = simulate(robot, DecouplingController(robot), duration=1.0, dt=0.1, progress=lambda t, T: calls.append(t),
                   backend="fast")
    assert res.metadata["backend"] == "fast" and res.status == "completed"
    assert len([t for t in calls if 0.0 < t < 0.5]) >= 2
    assert calls == sorted(calls) and calls[-1] == pytest.approx(1.0)


def test_the_compiled_loop_counts_the_samples_a_torque_limit_clipped(robot):
    """A continuous run on the compiled loop with a torque limit far under Simulation I's torques
    records clipped fractions in (0, 1], and a limit far above them none."""
    from mm_pin import kernel

    if kernel.available() is not None:
        pytest.skip(f"no compiled kernel here: {kernel.available()}")
    low = simulate(robot, DecouplingController(robot), duration=0.5, dt=0.1, torque_limit=5.0, backend="fast")
    high = simulate(robot, DecouplingController(robot), duration=0.5, dt=0.1, torque_limit=1e6, backend="fast")
    assert low.metadata["backend"] == "fast"
    assert np.all(low.clipped_fraction > 0.5) and np.all(low.clipped_fraction <= 1.0)
    assert np.all(high.clipped_fraction == 0.0)
    assert np.all(np.abs(low.tau) <= 5.0 + 1e-12)


def test_the_sampled_torque_before_the_push_is_the_undisturbed_runs(robot):
    """Under sampled control, the torque recorded at each sample is the one held then: before the push
    begins (t < 1 s) the disturbed run records the same torques as the undisturbed one, and during the
    push they differ."""
    from mm_pin.scenario import simulation_one

    scenario = dataclasses.replace(SIMULATION_I, duration=1.5)
    runs = simulation_one(robot, scenario, cases=("disturbed", "undisturbed"), dt=0.05, control_rate=100.0)
    d, u = runs["disturbed"], runs["undisturbed"]
    assert d.status == u.status == "completed"
    before = d.t < 1.0 - 1e-9
    assert np.array_equal(d.tau[before], u.tau[before])
    assert np.max(np.abs(d.tau[d.t > 1.1] - u.tau[u.t > 1.1])) > 1.0


# What a run records, stated against the law evaluated again at the recorded states


def _law(ctrl, t, coords, zeta, w):
    """The law's torque at a state and a measured force (a fresh evaluation, in the controller's own workspace)."""
    return ctrl(float(t), coords, zeta, w).tau


def test_the_continuous_record_is_the_clipped_law_at_each_recorded_state(robot):
    """Under continuous control the record at each sample is the law at the recorded state and measured force:
    ``tau`` is its torque clipped to the limit, ``y``, ``yd``, ``e`` its outputs, and the clipped fraction is the
    fraction of samples whose unclipped torque exceeds the limit. The same law evaluated in another workspace on
    the same numbers agrees to rounding (1e-9 N m on torques of tens of N m)."""
    ctrl = DecouplingController(robot)
    limit = 20.0
    res = simulate(robot, ctrl, disturbance=Pulse((30.0, -20.0, 10.0, 5.0), 0.15, 0.35), duration=0.5, dt=0.05,
                   torque_limit=limit)
    assert res.completed and len(res.t) == 11
    laws = np.array([_law(ctrl, t, c, z, w) for t, c, z, w in zip(res.t, res.coords, res.zeta, res.w_measured,
                                                                        strict=True)])
    assert np.any(np.abs(laws) > limit) and np.any(np.abs(laws) < limit)  # the limit bites on some samples only
    assert np.max(np.abs(res.tau - np.clip(laws, -limit, limit))) < 1e-9
    assert np.array_equal(res.clipped_fraction, np.mean(np.abs(laws) > limit, axis=0))
    for i in (0, 5, 10):
        out = ctrl(float(res.t[i]), res.coords[i], res.zeta[i], res.w_measured[i])
        assert np.max(np.abs(res.y[i] - out.y)) < 1e-12 and np.max(np.abs(res.yd[i] - out.yd)) < 1e-12
        assert np.max(np.abs(res.e[i] - out.e)) < 1e-12
    assert np.array_equal(res.w, res.w_measured) and res.w[4, 0] == 30.0 and res.w[8, 0] == 0.0
    free = simulate(robot, ctrl, disturbance=Pulse((30.0, -20.0, 10.0, 5.0), 0.15, 0.35), duration=0.5, dt=0.05)
    assert np.max(np.abs(res.zeta - free.zeta)) > 0.1  # the clipped torque, not the law's, drives the plant


def test_the_sampled_record_holds_the_law_at_the_delayed_measurement(robot):
    """Sampled at 20 Hz with a two-sample delay and the result on the control samples: the torque recorded at
    ``t_k`` is the law at ``t_k`` on the state and the measured force of ``t_{k-2}`` (of ``t_0`` at the first
    two samples), clipped; the last sample (the final time) keeps the torque held over the last interval; the clipped
    fraction counts the control samples (one fewer than the recorded ones)."""
    ctrl = DecouplingController(robot)
    limit, rate = 20.0, 20.0
    res = simulate(robot, ctrl, disturbance=Pulse((30.0, -20.0, 10.0, 5.0), 0.1, 0.3), duration=0.5, dt=1 / rate,
                   control_rate=rate, delay=2, torque_limit=limit)
    assert res.completed and len(res.t) == 11
    n = len(res.t) - 1  # control samples: t_0 .. t_9; t_10 is the final time
    seen = [max(k - 2, 0) for k in range(n)]
    laws = np.array([_law(ctrl, res.t[k], res.coords[j], res.zeta[j], res.w_measured[j])
                     for k, j in enumerate(seen)])
    assert np.any(np.abs(laws) > limit) and np.any(np.abs(laws) < limit)
    assert np.max(np.abs(res.tau[:n] - np.clip(laws, -limit, limit))) < 1e-9
    assert np.array_equal(res.tau[n], res.tau[n - 1])
    assert np.array_equal(res.clipped_fraction, np.mean(np.abs(laws) > limit, axis=0))
    # the push is on from t_3 (off at its start time 0.1 s exactly): the delayed law sees it from t_5 on
    assert np.all(res.w_measured[:3] == 0.0) and res.w_measured[3, 0] == 30.0
    undelayed = np.array([_law(ctrl, res.t[k], res.coords[j], res.zeta[j], res.w_measured[k])
                          for k, j in enumerate(seen)])
    assert np.array_equal(laws[:3], undelayed[:3]) and np.max(np.abs(laws[3] - undelayed[3])) > 1.0


def test_a_singular_sample_records_the_outputs_and_no_control(robot):
    """At a singular ``Phi`` the law has no torque: the sample records the outputs of the state (finite) and NaN
    for ``yd``, ``e`` and ``tau``."""
    start = (0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 0.0)
    res = simulate(robot, DecouplingController(robot), initial_coordinates=start, duration=0.2, dt=0.1)
    assert res.status == "singular" and len(res.t) == 1
    y = robot.create_workspace().terms(np.asarray(start, dtype=float), np.zeros(4))[1].y
    assert np.array_equal(res.y[0], y) and np.all(np.isfinite(y))
    assert np.all(np.isnan(res.yd)) and np.all(np.isnan(res.e)) and np.all(np.isnan(res.tau))


def test_the_grid_reaches_the_final_time_when_duration_over_dt_rounds_down(robot):
    """``0.3 / 0.1`` is 2.9999999999999996 in floating point: the result still has the samples 0, 0.1, 0.2 and
    0.3 s, the last at the final time, under continuous and sampled control; and ``0.3 * 10`` is
    3.0000000000000004: sampled at 10 Hz the run has three control samples, so the final time keeps the torque
    held over the last one."""
    from mm_pin.simulate import estimate_cost

    assert 0.3 / 0.1 < 3.0
    assert estimate_cost(robot, DecouplingController(robot), 0.3, 0.1).samples == 4
    for options in ({}, {"control_rate": 10.0}):
        res = simulate(robot, DecouplingController(robot), duration=0.3, dt=0.1, **options)
        assert res.completed and len(res.t) == 4 and abs(res.t[-1] - 0.3) < 1e-12 and res.stop_time == 0.3
    assert np.array_equal(res.tau[-1], res.tau[-2]) and not np.array_equal(res.tau[-2], res.tau[-3])


def test_the_run_options_limits_are_inclusive(robot):
    """``dt`` may equal the duration (two samples), one control sample over the run is enough
    (``control_rate * duration == 1``), and a delay of one sample less than the run is accepted while one of the
    whole run is refused."""
    ctrl = DecouplingController(robot)
    res = simulate(robot, ctrl, duration=0.1, dt=0.1)
    assert res.completed and len(res.t) == 2
    with pytest.raises(InputError, match="must not exceed duration"):
        simulate(robot, ctrl, duration=0.1, dt=0.1 + 1e-9)
    assert simulate(robot, ctrl, duration=0.1, dt=0.1, control_rate=10.0).completed
    assert simulate(robot, ctrl, duration=0.2, dt=0.1, control_rate=10.0, delay=1).completed
    with pytest.raises(InputError, match="never see a measurement"):
        simulate(robot, ctrl, duration=0.2, dt=0.1, control_rate=10.0, delay=2)
    with pytest.raises(InputError, match="no control sample"):
        simulate(robot, ctrl, duration=0.2, dt=0.1, control_rate=4.9)


def test_the_metadata_records_what_ran(robot):
    """A run's metadata says what ran: the true and the measured disturbance apart, the controller's gains, the
    controller's model as ``robot`` and the plant (another mass) under ``imperfections`` with the rate, delay
    and limit; a run without imperfections has no such entry; the caller's entries are added."""
    plant = robot.with_payload(0.5)
    ctrl = DecouplingController(robot, kp=16.0)
    push = Pulse((30.0, -20.0, 10.0, 5.0), 0.05, 0.15)
    res = simulate(plant, ctrl, disturbance=push, measured=NoDisturbance(), duration=0.2, dt=0.1, control_rate=20.0,
                   delay=1, torque_limit=50.0, metadata={"case": "mine"})
    meta = res.metadata
    assert res.completed and meta["case"] == "mine"
    assert meta["disturbance"] == repr(push) and "Pulse" not in meta["measured"]
    assert meta["kp"] == [16.0] * 4 and meta["kv"] == [10.0] * 4 and meta["compensate"] is True
    assert meta["robot"] == robot.describe() != plant.describe()
    assert meta["imperfections"] == {"control_rate": 20.0, "delay": 1, "noise": None, "torque_limit": [50.0] * 4,
                                     "plant": plant.describe()}
    assert "imperfections" not in simulate(robot, ctrl, duration=0.1, dt=0.1).metadata


def test_the_cost_estimate_names_the_fastest_gain_and_the_steps_it_forces(robot):
    """``rate`` is the largest of ``sqrt(kp)``, ``kv`` and the observer gain, ``fastest`` names it with its
    unit, and an explicit method under continuous control needs at least ``rate / 4`` steps a second; an
    implicit method or sampled control none."""
    from mm_pin.observer import MomentumObserver
    from mm_pin.simulate import estimate_cost

    cost = estimate_cost(robot, DecouplingController(robot), 2.0, 0.1)  # sqrt(25) = 5 < kv = 10
    assert (cost.rate, cost.fastest, cost.min_steps) == (10.0, "kv=10 1/s", 5.0)
    stiff = DecouplingController(robot, kp=400.0)  # sqrt(400) = 20 > kv = 10
    cost = estimate_cost(robot, stiff, 2.0, 0.1)
    assert (cost.rate, cost.fastest, cost.min_steps) == (20.0, "kp=400 1/s^2", 10.0)
    assert estimate_cost(robot, stiff, 2.0, 0.1, method="Radau").min_steps == 0.0
    assert estimate_cost(robot, stiff, 2.0, 0.1, control_rate=100.0).min_steps == 0.0
    observed = DecouplingController(robot, disturbance_estimate=MomentumObserver(robot, 50.0))
    cost = estimate_cost(robot, observed, 2.0, 0.1)
    assert (cost.rate, cost.fastest, cost.min_steps) == (50.0, "observer gain=50 1/s", 25.0)


def test_the_cost_estimate_counts_a_redundant_arms_posture_gains(tmp_path):
    """A redundant arm's posture law is part of the closed loop: its largest ``sqrt(posture_kp)`` or
    ``posture_kv`` (the largest entry, not the first) is the fastest rate when it tops the task gains, named
    with its unit; below them it changes nothing."""
    from test_symbolic import small_robot

    from mm_pin.simulate import estimate_cost

    robot = small_robot(tmp_path, "planar3")
    line = FunctionTrajectory(lambda t: (np.zeros(2), np.zeros(2), np.zeros(2)))
    ctrl = DecouplingController(robot, line, posture_kp=[1.0, 4.0, 2.0], posture_kv=[3.0, 30.0, 2.0])
    assert ctrl.redundant
    cost = estimate_cost(robot, ctrl, 2.0, 0.1)
    assert (cost.rate, cost.fastest, cost.min_steps) == (30.0, "posture_kv=30 1/s", 15.0)
    ctrl = DecouplingController(robot, line, posture_kp=[1.0, 2500.0, 4.0], posture_kv=2.0)
    cost = estimate_cost(robot, ctrl, 2.0, 0.1)
    assert (cost.rate, cost.fastest, cost.min_steps) == (50.0, "posture_kp=2500 1/s^2", 25.0)
    slow = DecouplingController(robot, line, posture_kp=4.0, posture_kv=2.0)  # below kv = 10
    assert estimate_cost(robot, slow, 2.0, 0.1).fastest == "kv=10 1/s"


def test_the_cost_estimate_counts_the_runs_arrays(robot):
    """The memory estimate is, per sample, the result's arrays, the run's states (``[coords, zeta, E]``) and one
    working torque row, 8 bytes a number."""
    from mm_pin.simulate import estimate_cost

    res = simulate(robot, DecouplingController(robot), duration=0.2, dt=0.1)
    arrays = (res.t, res.coords, res.zeta, res.energy, res.kinetic, res.potential, res.y, res.yd, res.e, res.tau,
              res.w, res.w_measured)
    per_sample = sum(a.nbytes for a in arrays) / len(res.t) + 8 * (robot.n_coordinates + 2 * robot.nzeta + 1)
    cost = estimate_cost(robot, DecouplingController(robot), 0.2, 0.1)
    assert cost.samples == len(res.t) and cost.bytes == cost.samples * per_sample


def test_the_time_estimate_scales_with_the_fastest_timed_evaluation(robot, monkeypatch):
    """The computing time is estimated from the fastest of the timed evaluations (the first are slow): with a
    clock that makes the first take 5 ticks and the others 1, the estimate is the one of a clock of 1 tick,
    and it doubles with the tick; a longer run and a run with an observer cost more."""
    import mm_pin.simulate as sim
    from mm_pin.observer import MomentumObserver

    def clock(first, tick):
        state = {"now": 0.0, "calls": 0}

        def perf_counter():
            state["calls"] += 1
            state["now"] += (first if state["calls"] == 2 else tick) if state["calls"] % 2 == 0 else 0.0
            return state["now"]

        return perf_counter

    ctrl = DecouplingController(robot)

    def seconds(first, tick, duration=2.0, controller=ctrl):
        monkeypatch.setattr(sim.time, "perf_counter", clock(first, tick))
        return sim.estimate_cost(robot, controller, duration, 0.01).seconds

    one = seconds(2.0**-10, 2.0**-10)
    assert seconds(5 * 2.0**-10, 2.0**-10) == one and seconds(2.0**-9, 2.0**-9) == 2 * one
    assert seconds(2.0**-10, 2.0**-10, duration=4.0) > 1.9 * one
    observed = DecouplingController(robot, disturbance_estimate=MomentumObserver(robot, 5.0))
    assert seconds(2.0**-10, 2.0**-10, controller=observed) > one


def test_the_compiled_loops_time_estimate_in_evaluations_covers_the_runs_and_not_tenfold(monkeypatch):
    """On the compiled closed loop the time estimate, with a clock that ticks once per evaluation of the closed
    loop's rate (so that it counts evaluations), is at least the evaluations Simulation I's undisturbed 6 s run
    takes there, and less than 10 times as many; it grows with the run's length and doubles with the time of an
    evaluation."""
    import types

    import mm_pin.simulate as sim
    from mm_pin import kernel

    if kernel.available() is not None:
        pytest.skip(f"no compiled kernel here: {kernel.available()}")
    robot = MobileManipulator.paper()
    res = simulate(robot, DecouplingController(robot), duration=6.0, backend="fast")
    assert res.completed and res.metadata["compiled"] == "closed loop"
    controller = DecouplingController(robot)
    fast = kernel.closed_loop(robot, controller, "fast", None, sampled=False)
    calls = {"n": 0}
    rate = fast.rhs

    def counted(*args):
        calls["n"] += 1
        return rate(*args)

    monkeypatch.setattr(fast, "rhs", counted)
    tick = {"s": 1.0}
    monkeypatch.setattr(sim, "time", types.SimpleNamespace(perf_counter=lambda: tick["s"] * calls["n"]))
    estimated = sim.estimate_cost(robot, controller, 6.0, 0.01, fast=fast).seconds
    assert res.nfev <= estimated < 10 * res.nfev, (estimated, res.nfev)
    assert sim.estimate_cost(robot, controller, 12.0, 0.01, fast=fast).seconds > 1.9 * estimated
    tick["s"] = 2.0  # an evaluation twice as slow: twice the time
    assert sim.estimate_cost(robot, controller, 6.0, 0.01, fast=fast).seconds == 2 * estimated


def test_a_jump_of_the_measured_force_alone_restarts_the_integrator(robot):
    """The integration restarts at the measured force's jumps as at the true force's: a pulse seen by the
    controller only gives the run (the same steps, the same states) of one whose true force is zero but declares
    the same jump times. Both on the Pinocchio path: a function disturbance has no compiled form, and the two runs
    are compared to the last bit."""
    ctrl = DecouplingController(robot)
    seen = Pulse((30.0, -20.0, 10.0, 5.0), 0.1, 0.2)
    alone = simulate(robot, ctrl, measured=seen, duration=0.3, dt=0.05, backend="reference")
    declared = simulate(robot, ctrl, measured=seen, disturbance=FunctionDisturbance(lambda t: np.zeros(4), (0.1, 0.2)),
                        duration=0.3, dt=0.05, backend="reference")
    assert alone.completed and declared.completed and alone.nfev == declared.nfev
    assert np.array_equal(alone.coords, declared.coords) and np.array_equal(alone.zeta, declared.zeta)


class _InterruptedLaw(DecouplingController):
    """A controller whose law is interrupted (Ctrl-C) the first time it is evaluated at ``t >= at``."""

    at = 0.2

    def step(self, t, *args, **kwargs):
        if t >= self.at - 1e-12 and not getattr(self, "fired", False):
            self.fired = True
            raise KeyboardInterrupt
        return super().step(t, *args, **kwargs)


def test_a_sampled_run_interrupted_in_its_law_stops_at_the_last_sample_reached(robot):
    """Ctrl-C while the sampled law is evaluated at ``t_k = 0.2 s`` ends the run ``interrupted`` at ``t_k``: the
    state there was reached, so the run stops there, with every sample up to it (none after)."""
    res = simulate(robot, _InterruptedLaw(robot), duration=0.5, dt=0.05, control_rate=20.0)
    assert res.status == "interrupted" and "t=0.2 s" in res.message
    assert res.stop_time == pytest.approx(0.2, abs=1e-12) and len(res.t) == 5 and res.t[-1] == res.stop_time
    assert np.all(np.isfinite(res.tau[:-1]))  # the torques held before; none was computed at t_k


# Result files: every record a run can carry reads back, and what a file leaves out is said so


def _full_record():
    """A hand-made result carrying every optional record: the observer's, the limit-aware controller's and a
    contact plant's, a stopped run's status, an energy record and a measured force apart from the true one."""
    n = 3
    t = np.array([0.0, 0.25, 0.5])
    grid = np.arange(n * 4, dtype=float).reshape(n, 4)
    res = _record(t, np.arange(n * 7, dtype=float).reshape(n, 7) * 0.5, zeta=grid + 0.125, y=grid - 1.0,
                  tau=grid * 2.0, energy=[0.0, 1.5, 2.5], kinetic=[0.25, 1.0, 2.0], potential=[3.0, 3.0, 3.0])
    res.yd, res.e, res.w, res.w_measured = grid + 2.0, grid - 3.0, grid * 4.0, grid * -4.0
    res.observer = {"r": grid + 0.5, "Dw": grid + 0.75, "w_hat": grid * 3.0}
    res.bounds = {"tau_active": (grid > 5).astype(float), "acc_active": (grid > 8).astype(float),
                  "damping": np.array([[0.0], [0.5], [0.25]])}
    res.contact = {key: np.column_stack((t + k, t - k)) for k, key in enumerate(CONTACT_KEYS)}
    res.status, res.stop_time, res.message, res.nfev = "solver_failed", 0.5, "it stopped", 17
    res.metadata = {"c": 0.25, "case": "hand", "final_state": [0.5] * 10 + [None]}
    return res


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_every_record_of_a_result_reads_back(tmp_path, suffix):
    """A result with the observer's, the bounds' and the contact's records, a stop and a final state with a
    value that is not a number reads back equal from CSV and NPZ: each record under its key, the status, stop
    time, message, evaluations, the final state (NaN where JSON has null) and the caller's metadata (without the
    entries the result keeps as attributes)."""
    res = _full_record()
    path = res.save_csv(tmp_path / "r.csv") if suffix == ".csv" else res.save_npz(tmp_path / "r.npz")
    back = SimulationResult.load(path)
    for name in ("t", "coords", "zeta", "y", "yd", "e", "tau", "w"):
        assert np.array_equal(getattr(back, name), getattr(res, name)), name
    for group in ("observer", "bounds", "contact"):
        got, want = getattr(back, group), getattr(res, group)
        assert set(got) == set(want) and all(np.array_equal(got[k], want[k]) for k in want), group
    assert (back.status, back.stop_time, back.message, back.nfev) == ("solver_failed", 0.5, "it stopped", 17)
    assert np.array_equal(back.final_state, [0.5] * 10 + [np.nan], equal_nan=True)
    assert back.metadata == {"c": 0.25, "case": "hand", "final_state": [0.5] * 10 + [None]}
    assert back.columns == res.columns


def test_npz_keeps_the_energies_and_the_measured_force_csv_does_not(tmp_path):
    """NPZ keeps the energies and the measured force apart from the true one; a CSV has neither, so its
    energies are NaN (no power balance) and its measured force is the true one."""
    res = _full_record()
    npz = SimulationResult.load(res.save_npz(tmp_path / "r.npz"))
    assert np.array_equal(npz.w_measured, res.w_measured) and not np.array_equal(npz.w_measured, npz.w)
    for name in ("energy", "kinetic", "potential"):
        assert np.array_equal(getattr(npz, name), getattr(res, name)), name
    csv = SimulationResult.load(res.save_csv(tmp_path / "r.csv"))
    assert np.array_equal(csv.w_measured, res.w) and np.all(np.isnan(csv.energy)) and csv.potential is None


def test_a_file_without_run_entries_reads_with_their_defaults(tmp_path):
    """A table whose metadata says nothing of the run reads as status ``unknown``, stopped at its last sample,
    with no message, no evaluations and no final state; a stop time written as null (not reached) is NaN."""
    import json

    res = _record([0.0, 0.25, 0.5], np.zeros((3, 7)))
    path = res.save_csv(tmp_path / "r.csv")
    path.with_suffix(".json").write_text(json.dumps({"c": 0.25}))
    back = SimulationResult.load(path)
    assert (back.status, back.stop_time, back.message, back.nfev, back.final_state) == ("unknown", 0.5, "", 0, None)
    assert back.metadata == {"c": 0.25} and back.observer is None and back.bounds is None and back.contact is None
    path.with_suffix(".json").write_text(json.dumps({"c": 0.25, "stop_time": None}))
    assert math.isnan(SimulationResult.load(path).stop_time)


def test_a_wheel_quantity_of_one_side_only_is_not_a_contact_record(tmp_path):
    """A contact record needs both wheels' columns of a quantity: a file with ``normal_r`` alone (another tool's
    column) reads as a plain table with that column left aside, not as a contact record."""
    from mm_pin.results import write_csv

    res = _record([0.0, 0.25, 0.5], np.zeros((3, 7)))
    table = {**res.table(), "normal_r": np.array([1.0, 2.0, 3.0])}
    path = write_csv(tmp_path / "r.csv", table, {"c": 0.25}, columns=(*res.columns, "normal_r"))
    back = SimulationResult.load(path)
    assert back.contact is None and np.array_equal(back.coords, res.coords)


# The solver's own failure, the pieces that pick the loop, and the compiled loops' stops


class _FailingSolver(_CollapsingSolver):
    """A scipy-like solver whose ``fail``-th step fails (its message as scipy's); the others reach the end."""

    fail = 1
    steps = 0

    def step(self):
        type(self).steps += 1
        if type(self).steps == self.fail:
            self.status = "failed"
            return "Required step size is less than spacing between numbers."
        self.t, self.status = self.t_bound, "finished"
        return None


def _failing_run(robot, fail, grid):
    none = NoDisturbance()
    solver = type("Solver", (_FailingSolver,), {"fail": fail, "steps": 0})
    return _Run(robot, DecouplingController(robot), none, none, None, grid, solver, {"rtol": 1e-8, "atol": 1e-10},
                None)


def test_a_failed_solver_step_stops_the_run_with_the_solvers_message(robot):
    """A solver step that fails stops the integration (``None``) with status ``solver_failed`` and the solver's
    message at the time it reached, keeping the samples before it."""
    run = _failing_run(robot, 1, np.array([0.0, 1.0]))
    run.duration = 1.0
    x = run.start(np.asarray(SIMULATION_I.initial_coordinates, dtype=float), np.zeros(robot.nzeta), 0)
    assert run.integrate(lambda t, y: np.zeros_like(y), 0.0, 1.0, x, check_singular=False) is None
    assert run.status == "solver_failed" and run.n_done == 1
    assert run.message == "solver failed at t=0 s: Required step size is less than spacing between numbers."


def test_a_solver_failure_inside_a_control_sample_ends_the_sampled_loop(robot):
    """Under sampled control, a solver failure in the third sample stops the loop there: the samples at
    0, 0.25 and 0.5 s are kept, the run reached 0.5 s, and no later torque is computed."""
    run = _failing_run(robot, 3, np.arange(5) * 0.25)
    coords0 = np.asarray(SIMULATION_I.initial_coordinates, dtype=float)
    run.sampled(coords0, np.zeros(robot.nzeta), 1.0, 4.0, 0, None)
    assert run.status == "solver_failed" and "spacing between numbers" in run.message
    assert run.n_done == 3 and run.t_reached == 0.5 and run.n_controls == 3
    assert np.all(np.isfinite(run.held[1][:3])) and np.all(np.isnan(run.held[1][3:]))


def test_only_pulses_steps_and_their_sums_are_piecewise_constant():
    """The compiled loops take a force as constant between its breakpoints: none, a pulse, a step and sums of
    them are; a sinusoid, a user function, or a sum holding one of them are not."""
    from mm_pin.disturbance import Sum
    from mm_pin.simulate import _piecewise_constant

    assert all(_piecewise_constant(d) for d in (NoDisturbance(), Pulse(), Step(), Pulse() + Step(),
                                                Sum((Pulse(), Pulse() + Step()))))
    user = FunctionDisturbance(lambda t: np.zeros(4), (0.5,))
    assert not any(_piecewise_constant(d) for d in (Sinusoid(), user, Pulse() + Sinusoid(), Sum((user, Step()))))


def test_each_guard_says_which_guard_stopped_the_solver():
    """The message of a stopped solver names its guard (scipy's step below the spacing of numbers, the steps in
    a row under COLLAPSED_STEP, the step budget, the crawl) and the time."""
    from mm_pin.simulate import _COLLAPSED, _CRAWLING, _STEP_TOO_SMALL, _TOO_MANY_STEPS, _loop_stopped

    assert _loop_stopped(_STEP_TOO_SMALL, 1.5).startswith("solver failed at t=1.5 s: Required step size")
    assert "steps in a row shorter than" in _loop_stopped(_COLLAPSED, 1.5)
    assert "took more than" in _loop_stopped(_TOO_MANY_STEPS, 1.5)
    assert "advanced 0.001 s in its last" in _loop_stopped(_CRAWLING, 1.5, 1e-5, advanced=1e-3)
    assert "advanced less than 0.02 s" in _loop_stopped(_CRAWLING, 1.5, 1e-5)
    assert all("by t=1.5 s" in _loop_stopped(g, 1.5, 1e-5) for g in (_COLLAPSED, _TOO_MANY_STEPS, _CRAWLING))


def _kernel_or_skip():
    from mm_pin import kernel

    if kernel.available() is not None:
        pytest.skip(f"no compiled kernel here: {kernel.available()}")


def test_a_smooth_force_on_the_compiled_rates_is_the_pinocchio_run(robot):
    """A sinusoidal force (not piecewise constant: scipy integrates the compiled closed loop's rates), seen by
    the controller or not: the motion and the torques of the Pinocchio path, to the integration's tolerance."""
    _kernel_or_skip()
    smooth = Sinusoid((20.0, -10.0, 10.0, 5.0), 2.0)
    for measured in (None, NoDisturbance()):
        a, b = (simulate(robot, DecouplingController(robot), disturbance=smooth, measured=measured, duration=0.3,
                         dt=0.1, backend=x) for x in ("reference", "fast"))
        assert a.completed and b.completed and b.metadata["backend"] == "fast"
        assert np.max(np.abs(a.coords - b.coords)) < 1e-9 and np.max(np.abs(a.zeta - b.zeta)) < 1e-9
        assert np.max(np.abs(a.tau - b.tau)) < 1e-7 and abs(a.nfev - b.nfev) <= 0.01 * a.nfev


def test_a_blind_controller_on_the_compiled_loop_is_the_pinocchio_run(robot):
    """A push the controller does not measure (the compiled loop takes the measured and the true force apart):
    the motion of the Pinocchio path, to the integration's tolerance."""
    _kernel_or_skip()
    a, b = (simulate(robot, DecouplingController(robot), disturbance=Pulse((30.0, -20.0, 10.0, 5.0), 0.1, 0.2),
                     measured=NoDisturbance(), duration=0.3, dt=0.1, backend=x) for x in ("reference", "fast"))
    assert a.completed and b.completed and b.metadata["backend"] == "fast" and np.all(b.w_measured == 0.0)
    assert np.max(np.abs(a.coords - b.coords)) < 1e-9 and np.max(np.abs(a.zeta - b.zeta)) < 1e-9


def test_the_compiled_loops_stop_at_a_singular_start_and_at_ctrl_c_as_the_pinocchio_path(robot):
    """On the compiled loops, a start at a singular ``Phi`` ends at t = 0 ``singular`` with the condition number,
    and Ctrl-C in the progress callback ends the run ``interrupted`` with its samples up to the time reached,
    under continuous and sampled control."""
    _kernel_or_skip()
    start = (0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 0.0)
    res = simulate(robot, DecouplingController(robot), initial_coordinates=start, duration=0.2, backend="fast")
    assert res.status == "singular" and res.stop_time == 0.0 and len(res.t) == 1 and "condition number" in res.message

    def stop_after(t, total):
        if t > 0.2:
            raise KeyboardInterrupt

    for options in ({}, {"control_rate": 100.0}):
        res = simulate(robot, DecouplingController(robot), duration=1.0, dt=0.01, progress=stop_after,
                       backend="fast", **options)
        assert res.status == "interrupted" and res.metadata["backend"] == "fast", options
        assert 0.2 < res.stop_time < 1.0 and res.t[-1] <= res.stop_time + 1e-12 and len(res.t) >= 5
        assert f"t={res.stop_time:.6g} s" in res.message


def test_a_run_that_reaches_a_singular_arm_midway_stops_there_singular(robot):
    """A task point out of reach (1.5, 1.5) stretches the arm to theta2 = 0 within 0.02 s: the continuous
    run on Pinocchio stops at the first step past the controller's ``cond_limit``, ``singular``, with the
    samples before it, and the condition number at the state it stopped at exceeds the limit (it does
    not step on into the singularity until the solver fails)."""
    from mm_pin.control import condition_number_block_diagonal
    from mm_pin.trajectory import Line

    controller = DecouplingController(robot, Line((1.5, 1.5), (0.0, 0.0)))
    res = simulate(robot, controller, initial_coordinates=SIMULATION_I.initial_coordinates, duration=0.2, dt=0.005,
                   backend="reference")
    assert res.status == "singular" and "condition number" in res.message
    assert 0.0 < res.stop_time < 0.1 and res.t[-1] <= res.stop_time and len(res.t) >= 2
    nc, nz = robot.n_coordinates, robot.nzeta
    coords, zeta = res.final_state[:nc], res.final_state[nc : nc + nz]
    Phi = robot.outputs(robot.configuration_from_coordinates(coords), zeta).Phi
    assert condition_number_block_diagonal(Phi) > controller.cond_limit


def test_a_short_run_sampled_finely_on_the_compiled_loop_completes(robot):
    """2000 control samples of 5e-8 s in a 1e-4 s run: each step is far longer than COLLAPSED_STEP (1e-9)
    of the run, so the compiled sampled loop's collapse guard does not stop it; it completes with its 11
    samples, as the Pinocchio path does."""
    _kernel_or_skip()
    res = simulate(robot, DecouplingController(robot), duration=1e-4, dt=1e-5, control_rate=2e7, backend="fast")
    assert res.metadata["backend"] == "fast"
    assert res.status == "completed" and len(res.t) == 11, res.message


# How a run that goes wrong ends, the argument checks, and a general robot's file


class _BlowingUpLaw(DecouplingController):
    """A controller whose torque is NaN from ``t >= at`` on (a law that broke down): the plant's rate is not finite."""

    at = 0.05

    def step(self, t, *args, **kwargs):
        out = super().step(t, *args, **kwargs)
        return out._replace(tau=out.tau * np.nan) if t >= self.at - 1e-12 else out


def test_a_rate_that_is_not_finite_stops_the_run_solver_failed_with_its_samples(robot):
    """A torque that turns NaN at 0.05 s makes the plant's rate not finite: the continuous run stops ``solver_failed``
    saying so near that time, with the samples before it (finite); the sampled run stops at the control sample whose
    torque broke, with the samples up to it."""
    res = simulate(robot, _BlowingUpLaw(robot), duration=0.2, dt=0.025, backend="reference")
    assert res.status == "solver_failed" and "rates are not finite" in res.message and "blew up" in res.message
    assert 0.0 < res.stop_time <= 0.05 + 1e-12 and res.t[-1] <= res.stop_time and len(res.t) >= 2
    assert np.all(np.isfinite(res.coords)) and np.all(np.isfinite(res.zeta))
    res = simulate(robot, _BlowingUpLaw(robot), duration=0.2, dt=0.025, control_rate=40.0, backend="reference")
    assert res.status == "solver_failed" and "the run stopped near t=0.05 s" in res.message
    assert "rates are not finite" in res.message
    assert res.stop_time == 0.05 and len(res.t) == 3 and res.t[-1] == 0.05


def test_the_error_of_a_rate_that_is_not_finite_names_the_entry_that_ran_away(robot):
    """``_not_finite`` names the largest state entry, a non-finite one before any finite one, with the time."""
    from mm_pin.simulate import _not_finite

    coords, zeta = np.zeros(robot.n_coordinates), np.zeros(robot.nzeta)
    coords[0], zeta[2] = -5e5, 2.0
    assert f"at t=0.5 s: the motion blew up ({robot.names.coordinates[0]}=-5e+05)" in str(
        _not_finite(robot, 0.5, coords, zeta))
    zeta[3] = np.nan
    assert f"({robot.names.zeta[3]}=nan)" in str(_not_finite(robot, 0.5, coords, zeta))


def test_a_mass_matrix_that_cannot_be_solved_at_a_sane_state_names_its_rows(robot):
    """When ``P`` cannot be factorised and no state entry is beyond BLOWN_UP, the error is not a blow-up: it is the
    factorisation's, followed by what is wrong with ``P`` (the rows to blame); a state entry of exactly BLOWN_UP is
    not wild."""
    from mm_pin.errors import MmPinError
    from mm_pin.simulate import BLOWN_UP, _accelerations

    coords, zeta = np.zeros(robot.n_coordinates), np.zeros(robot.nzeta)
    zeta[0] = BLOWN_UP
    P = np.diag([1.0, -1.0, 1.0, 1.0])
    with pytest.raises(MmPinError) as info:
        _accelerations(robot, P, np.ones(robot.nzeta), coords, zeta)
    assert "blew up" not in str(info.value) and robot.mass_matrix_problem(P) in str(info.value)
    assert robot.mass_matrix_problem(P) and robot.mass_matrix_problem(np.eye(4)) == ""


class _SingularLaw(DecouplingController):
    """A controller whose law meets a singular ``Phi`` from ``t >= at`` on (as at a stretched arm)."""

    at = 0.05

    def step(self, t, coords, zeta, *args, **kwargs):
        if t >= self.at - 1e-12:
            from mm_pin.errors import SingularityError

            raise SingularityError(t, np.concatenate((coords, zeta)), 1e20, self.cond_limit)
        return super().step(t, coords, zeta, *args, **kwargs)


def test_a_sampled_law_meeting_a_singular_phi_stops_the_run_singular_at_that_sample(robot):
    """Sampled at 40 Hz, a law that meets a singular ``Phi`` at the control sample 0.05 s stops the run ``singular``
    there, with the law's message, the samples up to that one and the torques held before it; a singular start
    stops at t = 0 with its one sample."""
    res = simulate(robot, _SingularLaw(robot), duration=0.2, dt=0.025, control_rate=40.0, backend="reference")
    assert res.status == "singular" and "condition number" in res.message
    assert res.stop_time == 0.05 and len(res.t) == 3 and res.t[-1] == 0.05
    assert np.all(np.isfinite(res.tau[:2])) and np.array_equal(res.final_state[:7], res.coords[-1])
    start = (0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 0.0)
    res = simulate(robot, DecouplingController(robot), initial_coordinates=start, duration=0.2, dt=0.01,
                   control_rate=100.0, backend="reference")
    assert res.status == "singular" and res.stop_time == 0.0 and len(res.t) == 1


def test_a_solver_failure_in_the_first_segment_ends_the_continuous_run(robot):
    """Under continuous control, a failed solver step in the first of three segments (a pulse's two jumps) stops the
    run there: no later segment is integrated, so the time reached and the samples stay at the start."""
    pulse = Pulse((1.0, 0.0, 0.0, 0.0), 0.25, 0.5)
    solver = type("Solver", (_FailingSolver,), {"fail": 1, "steps": 0})
    run = _Run(robot, DecouplingController(robot), pulse, pulse, None, np.arange(5) * 0.25, solver,
               {"rtol": 1e-8, "atol": 1e-10}, None)
    run.continuous(np.asarray(SIMULATION_I.initial_coordinates, dtype=float), np.zeros(robot.nzeta), 1.0)
    assert run.status == "solver_failed" and "spacing between numbers" in run.message
    assert run.t_reached == 0.0 and run.n_done == 1 and solver.steps == 1


def test_the_disturbances_default_to_none_and_to_the_true_one_and_a_function_is_wrapped(robot):
    """No disturbance is a zero force; no measured force is the true one (the same object); a plain function
    ``t -> w`` becomes a disturbance with that function's values; a force of the wrong size, or a value that is not
    a force, is refused naming it."""
    from mm_pin.simulate import disturbance_pair

    none, seen = disturbance_pair(robot, None, None)
    assert isinstance(none, NoDisturbance) and seen is none and np.array_equal(none(0.3), np.zeros(4))
    true_w, meas_w = disturbance_pair(robot, lambda t: np.array([t, 2.0, 0.0, 0.0]), None)
    assert meas_w is true_w and np.array_equal(true_w(0.5), [0.5, 2.0, 0.0, 0.0])
    push = Pulse((1.0, 0.0, 0.0, 0.0), 0.1, 0.2)
    true_w, meas_w = disturbance_pair(robot, push, lambda t: np.full(4, 3.0))
    assert true_w is push and np.array_equal(meas_w(0.0), np.full(4, 3.0))
    with pytest.raises(InputError, match="^measured has 5 components"):
        disturbance_pair(robot, None, Pulse((1.0, 0.0, 0.0, 0.0, 0.0)))
    with pytest.raises(InputError, match="^disturbance must be a Disturbance"):
        disturbance_pair(robot, 3.0, None)


@pytest.mark.parametrize("kw", [{"duration": "0.1"}, {"dt": True}, {"duration": None}, {"rtol": "1e-8"},
                                {"atol": [1e-10]}])
def test_a_run_option_that_is_not_a_number_is_refused(robot, kw):
    """``duration``, ``dt``, ``rtol``, ``atol`` must be numbers: a string, a bool, None or a list is refused naming the
    option, even where ``float()`` would read it."""
    name = next(iter(kw))
    with pytest.raises(InputError, match=f"^{name} must be finite and > 0"):
        simulate(robot, DecouplingController(robot), **{"duration": 0.1, "dt": 0.1, **kw})


def test_the_tolerances_range_is_inclusive_and_names_the_tolerance_outside_it(robot):
    """``rtol`` from MIN_RTOL and both tolerances up to MAX_TOLERANCE are accepted; a tolerance outside is refused
    naming that tolerance (``rtol`` first when both are)."""
    from mm_pin.simulate import MAX_TOLERANCE, MIN_RTOL

    ctrl = DecouplingController(robot)
    for rtol, atol in ((MIN_RTOL, 1e-12), (MAX_TOLERANCE, MAX_TOLERANCE)):
        assert simulate(robot, ctrl, duration=0.02, dt=0.02, rtol=rtol, atol=atol, backend="reference").completed
    for rtol, atol, name in ((MIN_RTOL * 0.99, 1e-12, "rtol"), (0.11, 1e-12, "rtol"), (1e-8, 0.11, "atol"),
                             (0.11, 0.11, "rtol")):
        with pytest.raises(InputError, match=f"^{name}=.* outside the solvers' useful range"):
            simulate(robot, ctrl, duration=0.02, dt=0.02, rtol=rtol, atol=atol)


def test_a_run_whose_gains_need_more_steps_than_the_budget_is_refused_up_front(robot, monkeypatch):
    """An explicit method under continuous control needs at least ``rate / 4`` steps a second: a run needing more
    than MAX_SOLVER_STEPS is refused before it starts, naming the gain; exactly the budget is accepted, and an
    implicit method or sampled control is not bounded so."""
    import mm_pin.simulate as sim

    ctrl = DecouplingController(robot)  # kv = 10 1/s: 0.25 steps over 0.1 s
    monkeypatch.setattr(sim, "MAX_SOLVER_STEPS", 0.24)
    with pytest.raises(InputError, match=r"^kv=10 1/s makes the closed loop's fastest rate about 10 1/s: DOP853"):
        simulate(robot, ctrl, duration=0.1, dt=0.1)
    for options in ({"method": "Radau"}, {"control_rate": 10.0}):
        res = simulate(robot, ctrl, duration=0.1, dt=0.1, backend="reference", **options)
        assert res.status == "solver_failed" and "took more than 0.24 steps" in res.message  # the run's own guard
    monkeypatch.setattr(sim, "MAX_SOLVER_STEPS", 0.25)
    assert simulate(robot, ctrl, duration=0.1, dt=0.1, backend="reference").status == "solver_failed"


def test_a_result_over_the_size_limit_is_refused_and_one_at_it_is_not():
    """``check_result_size`` refuses a result of more than MAX_RESULT_BYTES, saying how many samples and GB."""
    from mm_pin.simulate import MAX_RESULT_BYTES, check_result_size

    check_result_size(1e6, MAX_RESULT_BYTES, 10.0, 1e-5)
    with pytest.raises(InputError, match=r"^duration=10 s sampled every dt=1e-05 s is 1e\+06 samples, 2 GB"):
        check_result_size(1e6, MAX_RESULT_BYTES * (1 + 1e-9), 10.0, 1e-5)


def test_a_general_robots_result_file_keeps_its_names(tmp_path):
    """A result whose vector names are not the paper's writes them into its metadata and reads back with them (its
    own columns); the paper's robot's file writes no names."""
    from mm_pin.vectors import RobotNames

    names = RobotNames.for_arm(("shoulder", "elbow"), 4, 4)
    res = _record([0.0, 0.25, 0.5], np.arange(21, dtype=float).reshape(3, 7))
    res.names = names
    for path in (res.save_csv(tmp_path / "r.csv"), res.save_npz(tmp_path / "r.npz")):
        back = SimulationResult.load(path)
        assert back.names == names and back.columns == res.columns and "shoulder" in back.columns
        assert np.array_equal(back.coords, res.coords) and "names" not in back.metadata
    paper = _record([0.0, 0.25, 0.5], np.zeros((3, 7)))
    assert "names" not in paper._file_metadata() and res._file_metadata()["names"] == names.as_dict()


class _CrawlingSolver(_CollapsingSolver):
    """A scipy-like solver that takes ``crawl`` steps of ``length`` seconds, then reaches the end."""

    crawl = 0
    length = 0.0

    def step(self):
        self.taken += 1
        if self.taken <= self.crawl:
            self.t += self.length
        else:
            self.t, self.status = self.t_bound, "finished"
        return None


@pytest.mark.parametrize(("duration", "length", "crawl", "stops"), [
    (1.0, 1e-7, 1999, False), (1.0, 1e-7, 2000, True), (1.0, 1.1e-6, 3000, False), (100.0, 2e-6, 2000, True),
    (0.01, 5e-9, 2000, True)])
def test_the_crawl_guard_stops_after_crawling_steps_shorter_than_crawling_step_of_the_run(robot, duration, length,
                                                                                          crawl, stops):
    """The Python loop stops ``solver_failed`` once its last CRAWLING_STEPS steps advanced less than that many steps
    of CRAWLING_STEP of the run (at most CRAWLING_STEP_SECONDS each): CRAWLING_STEPS - 1 such steps are borne,
    CRAWLING_STEPS stop it, steps just over the bound never do; the steps are above the collapse guard's."""
    from mm_pin.simulate import COLLAPSED_STEP, CRAWLING_STEP, CRAWLING_STEP_SECONDS, CRAWLING_STEPS

    assert length > COLLAPSED_STEP * duration
    assert (length < min(CRAWLING_STEP * duration, CRAWLING_STEP_SECONDS)) == (crawl != 3000)
    assert crawl - CRAWLING_STEPS in (-1, 0, 1000)
    solver = type("Solver", (_CrawlingSolver,), {"crawl": crawl, "length": length})
    none = NoDisturbance()
    run = _Run(robot, DecouplingController(robot), none, none, None, np.array([0.0, duration]), solver,
               {"rtol": 1e-8, "atol": 1e-10}, None)
    run.duration = duration
    x = run.start(np.asarray(SIMULATION_I.initial_coordinates, dtype=float), np.zeros(robot.nzeta), 0)
    end = run.integrate(lambda t, y: np.zeros_like(y), 0.0, duration, x, check_singular=False)
    assert (end is None) == stops and run.status == ("solver_failed" if stops else "completed")
    if stops:
        assert f"in its last {CRAWLING_STEPS} steps" in run.message and run.t_reached == pytest.approx(crawl * length)
    else:
        assert run.n_done == 2 and run.t_reached == duration


def test_progress_is_told_each_steps_time_and_the_duration(robot):
    """The Python loop calls ``progress(t, duration)`` after each solver step: increasing times up to the final
    time, always with the run's duration, under continuous and sampled control."""
    for options in ({}, {"control_rate": 20.0}):
        calls = []
        res = simulate(robot, DecouplingController(robot), duration=0.2, dt=0.1, backend="reference",
                       progress=lambda t, total, calls=calls: calls.append((t, total)), **options)
        assert res.completed and len(calls) >= 2
        times = [t for t, _ in calls]
        assert times == sorted(times) and times[0] > 0.0 and times[-1] == pytest.approx(0.2, abs=1e-12)
        assert all(total == 0.2 for _, total in calls)


def test_the_final_state_is_the_state_at_the_final_time(robot):
    """A run whose duration is no whole number of control samples (0.25 s at 10 Hz) or of the grid's steps
    integrates up to the final time and no further: the final state is the last sample's, at the duration; its
    metadata keeps ``[coords, zeta]`` of it."""
    for options, dt in (({}, 0.05), ({"control_rate": 10.0}, 0.05), ({}, 0.1)):
        res = simulate(robot, DecouplingController(robot), disturbance=Pulse((30.0, -20.0, 10.0, 5.0), 0.05, 0.15),
                       duration=0.25, dt=dt, backend="reference", **options)
        assert res.completed and res.stop_time == 0.25
        if dt == 0.05:
            assert len(res.t) == 6 and res.t[-1] == pytest.approx(0.25, abs=1e-12)
            assert np.max(np.abs(res.final_state[:7] - res.coords[-1])) < 1e-12
            assert np.max(np.abs(res.final_state[7:11] - res.zeta[-1])) < 1e-12
        assert len(res.final_state) == 12 and res.metadata["final_state"] == res.final_state[:11].tolist()


def test_each_run_starts_its_controllers_default_posture_at_its_own_start(robot):
    """A controller given no posture holds the arm posture each run starts from (``reset`` at the run's
    start): one controller used for two runs from two starts holds the first start, then the second; a
    posture given to it is kept through both."""
    ctrl = DecouplingController(robot)
    first = np.array(SIMULATION_I.initial_coordinates)
    second = first.copy()
    second[5:] = (0.2, 1.1)
    for start in (first, second):
        res = simulate(robot, ctrl, duration=0.01, dt=0.01, initial_coordinates=start, backend="reference")
        assert res.status == "completed", res.message
        assert np.array_equal(ctrl.posture, start[5:])
    held = DecouplingController(robot, posture=(0.3, 0.9))
    simulate(robot, held, duration=0.01, dt=0.01, initial_coordinates=second, backend="reference")
    assert np.array_equal(held.posture, [0.3, 0.9])
