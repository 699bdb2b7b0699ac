"""The limit-aware controller: the closed-form law where no bound is active, every limit kept where
one is, and the push still cancelled through the dynamics equality."""

from __future__ import annotations

import numpy as np
import pytest

from mm_pin import InputError, MobileManipulator
from mm_pin.control import DecouplingController
from mm_pin.disturbance import Pulse
from mm_pin.dynamics import evaluate
from mm_pin.limits import limit_usage, limits_of
from mm_pin.qp import LimitAwareController, make_controller
from mm_pin.scenario import scenario_for
from mm_pin.simulate import SimulationResult, simulate
from mm_pin.trajectory import Line


def _case(name: str) -> tuple[MobileManipulator, Line, Pulse, tuple[float, ...]]:
    robot = MobileManipulator.from_name(name)
    sc = scenario_for(robot)
    return robot, Line(sc.line_start, sc.line_velocity), Pulse(sc.force, *sc.window), sc.initial_coordinates


@pytest.fixture(scope="module")
def tiago_case():
    return _case("tiago")


@pytest.mark.parametrize("name", ["paper", "tiago", "panda-on-platform"])
def test_qp_equals_the_closed_form_at_random_states(name: str) -> None:
    """With no bound active the QP's torques (solved, not short-cut) equal eqs. (11) + (13) (with the
    P-weighted inverse and its null-space posture for the redundant arms) to 1e-9 relative."""
    robot, task, _, start = _case(name)
    closed = DecouplingController(robot, task)
    qp = LimitAwareController(robot, task, limits="none", always_solve=True)
    closed.reset(np.array(start))
    qp.reset(np.array(start))
    rng = np.random.default_rng(1)
    for _ in range(20):
        coords = np.array(start) + rng.normal(0.0, 0.1, robot.n_coordinates)
        zeta = rng.normal(0.0, 0.5, robot.nzeta)
        w = rng.normal(0.0, 50.0, robot.n_disturbance)
        rd, out = evaluate(robot, robot.configuration_from_coordinates(coords), zeta)
        a = closed.step(0.3, coords, zeta, w, rd, out)
        b = qp.step(0.3, coords, zeta, w, rd, out)
        assert qp.last["solver"] == "qp"
        assert np.max(np.abs(a.tau - b.tau)) <= 1e-9 * np.max(np.abs(a.tau))
        assert np.max(np.abs(a.zeta_dot - b.zeta_dot)) <= 1e-9 * max(1.0, np.max(np.abs(a.zeta_dot)))


@pytest.mark.parametrize("name", ["paper", "tiago", "panda-on-platform"])
def test_qp_equals_the_closed_form_over_a_whole_run(name: str) -> None:
    """Over every sample of a pushed run with limits off, the solved QP's torques equal the closed-form
    law's at the same states to 1e-9 relative, and the run is the closed-form run's."""
    robot, task, push, start = _case(name)
    qp = LimitAwareController(robot, task, limits="none", always_solve=True)
    run = simulate(robot, qp, disturbance=push, initial_coordinates=start, duration=2.5)
    assert run.completed
    closed = DecouplingController(robot, task)
    closed.reset(np.array(start))
    worst = 0.0
    for i in range(len(run.t)):
        coords, zeta = run.coords[i], run.zeta[i]
        rd, out = evaluate(robot, robot.configuration_from_coordinates(coords), zeta)
        tau = closed.step(float(run.t[i]), coords, zeta, run.w[i], rd, out).tau
        worst = max(worst, float(np.max(np.abs(tau - run.tau[i])) / np.max(np.abs(tau))))
    assert worst <= 1e-9
    reference = simulate(robot, DecouplingController(robot, task), disturbance=push, initial_coordinates=start,
                         duration=2.5)
    assert run.state_decoupling_residual(reference) < 1e-8  # integration of the same law, to its tolerance


def test_qp_short_cut_is_the_closed_form(robot: MobileManipulator) -> None:
    """Where the closed-form law is inside every bound the controller returns it as it is: Simulation I
    with the URDF's limits is the closed-form run, sample for sample."""
    qp = LimitAwareController(robot)
    a = simulate(robot, qp, disturbance=Pulse((100.0,) * 4, 1.0, 2.0), duration=2.5)
    b = simulate(robot, DecouplingController(robot), disturbance=Pulse((100.0,) * 4, 1.0, 2.0), duration=2.5)
    assert qp.counts["qp"] == 0 and qp.counts["closed-form"] > 0
    assert np.array_equal(a.tau, b.tau) and np.array_equal(a.coords, b.coords)


def test_tiago_stays_within_every_urdf_limit(tiago_case) -> None:
    """TIAGo with its URDF limits: every joint within its effort, velocity and position limit at every
    sample, while the closed-form law breaks them; the push is still decoupled where the bounds are the
    same in both runs."""
    robot, task, push, start = tiago_case
    limits = limits_of(robot)
    runs = {}
    for pushed in (True, False):
        ctrl = LimitAwareController(robot, task, limits=limits)
        runs[pushed] = simulate(robot, ctrl, disturbance=push if pushed else None, initial_coordinates=start,
                                duration=1.3)  # bounds active from the start; the push from t = 1 s
        assert runs[pushed].completed, runs[pushed].message
        assert ctrl.counts["qp"] > 0
    for run in runs.values():
        usage = limit_usage(limits, run.coords, run.zeta, run.tau)
        assert np.nanmax(usage.effort) <= 1.0 + 1e-6
        assert np.nanmax(usage.velocity) <= 1.0 + 1e-6
        assert np.min(usage.position_margin[2:]) >= -1e-6
        assert run.bounds is not None and run.bounds["tau_active"].any()
    assert runs[True].decoupling_residual(runs[False]) < 1e-8
    closed = simulate(robot, DecouplingController(robot, task), disturbance=push, initial_coordinates=start,
                      duration=1.3)
    assert limit_usage(limits, closed.coords, closed.zeta, closed.tau).violations()


def test_low_torque_limit_completes_where_clipping_goes_singular(robot: MobileManipulator) -> None:
    """Simulation I at 25 N m: the clipped closed-form law drives the arm into its singularity; the QP
    keeps the torques within 25 N m and completes."""
    limits = limits_of(robot).with_effort(25.0)
    push = Pulse((100.0,) * 4, 1.0, 2.0)
    clipped = simulate(robot, DecouplingController(robot), disturbance=push, torque_limit=25.0, duration=3.0)
    assert clipped.status == "singular"  # at t = 1.17 s
    run = simulate(robot, LimitAwareController(robot, limits=limits), disturbance=push, duration=3.0)
    assert run.completed
    assert np.max(np.abs(run.tau)) <= 25.0 * (1 + 1e-6)


def test_damped_mode_passes_the_singularity(robot: MobileManipulator) -> None:
    """The uncompensated Simulation I case stops singular in "stop" mode and completes in "damped" mode,
    passing near theta2 = 0, with the damping recorded where it acted."""
    push = Pulse((100.0,) * 4, 1.0, 2.0)
    stop = simulate(robot, LimitAwareController(robot, compensate=False), disturbance=push, duration=2.0)
    assert stop.status == "singular"
    ctrl = LimitAwareController(robot, compensate=False, singularity="damped")
    run = simulate(robot, ctrl, disturbance=push, duration=3.0)  # the stop-mode run is singular at 1.10 s
    assert run.completed
    assert np.min(np.abs(run.coords[:, 6])) < 0.05
    assert run.bounds is not None
    damped = run.bounds["damping"][:, 0] > 0
    assert damped.any() and not damped[run.t < 1.0].any()  # no damping before the push


def test_bounds_record_round_trips_through_csv(robot: MobileManipulator, tmp_path) -> None:
    """The per-sample bound record is saved as columns and read back."""
    limits = limits_of(robot).with_effort(40.0)
    run = simulate(robot, LimitAwareController(robot, limits=limits), disturbance=Pulse((100.0,) * 4, 1.0, 2.0),
                   duration=2.0)
    path = run.save_csv(tmp_path / "qp.csv")
    back = SimulationResult.load(path)
    assert back.bounds is not None
    for key, arr in run.bounds.items():
        np.testing.assert_array_equal(back.bounds[key], arr)
    assert run.bounds["tau_active"].any()


@pytest.mark.parametrize(("options", "words"), [
    ({"singularity": "sometimes"}, ["singularity", "stop"]),
    ({"grip": 0.0}, ["mu"]),
    ({"grip": -1.0}, ["mu"]),
    ({"period": float("nan")}, ["period"]),
    ({"limits": 3}, ["limits"]),
    ({"tasks": []}, ["tasks"]),
    ({"tasks": ["end point"]}, ["tasks"]),
])
def test_bad_options_are_input_errors(robot: MobileManipulator, options: dict, words: list[str]) -> None:
    """Bad options of the limit-aware controller are one InputError naming the option."""
    with pytest.raises(InputError) as info:
        LimitAwareController(robot, **options)
    for word in words:
        assert word in str(info.value)


def test_start_outside_the_limits_is_refused_before_the_run(tiago_case) -> None:
    """A start beyond a joint's range is refused at the start of the run, naming the joint."""
    robot, task, push, start = tiago_case
    coords = np.array(start)
    coords[3 + robot.nzeta - 1] = 3.0  # arm_7_joint, range +-2.09 rad
    with pytest.raises(InputError, match="arm_7_joint"):
        simulate(robot, LimitAwareController(robot, task), initial_coordinates=coords, duration=0.1)


def test_closed_form_refuses_qp_options(robot: MobileManipulator) -> None:
    """make_controller names the QP-only options given to the closed-form law, and unknown kinds."""
    with pytest.raises(InputError, match="limits"):
        make_controller("closed-form", robot, limits="urdf")
    with pytest.raises(InputError, match="closed-form"):
        make_controller("mpc", robot)
    assert isinstance(make_controller("qp", robot), LimitAwareController)


def _lexicographic_oracle(ctrl: LimitAwareController, coords, zeta, w, rd, out) -> np.ndarray:
    """``(zeta_dot, tau)`` of ``min 1/2 (zeta_dot - u)^T P (zeta_dot - u)`` over both variables subject to
    ``P zeta_dot - Q tau = xi + D w``, the tasks ``A zeta_dot = b`` and ``|tau| <= effort``, solved by
    proxsuite as one QP with equalities: the two stages' optimum wherever the tasks are reachable,
    formulated independently of the controller (``tau`` kept as a variable, no active-set guess)."""
    import proxsuite

    from mm_pin.tasks import TaskContext

    ctx = TaskContext(ctrl.robot, 0.3, coords, zeta, ctrl.robot.configuration_from_coordinates(coords), out)
    rows = [task.compute(ctx) for task in ctrl.tasks]
    A, b = np.vstack([r.A for r in rows]), np.concatenate([r.b for r in rows])
    u = ctrl.posture_task.target(coords, zeta)
    n = len(zeta)
    H = np.zeros((2 * n, 2 * n))
    H[:n, :n] = rd.P
    H[n:, n:] = 1e-14 * np.eye(n)  # tau is fixed by the dynamics equality; keeps H definite
    g = np.concatenate((-rd.P @ u, np.zeros(n)))
    E = np.block([[rd.P, -rd.Q], [A, np.zeros((len(b), n))]])
    e = np.concatenate((rd.xi + ctrl._known_push(w, rd, None), b))  # the push the law cancels
    C = np.hstack((np.zeros((n, n)), np.eye(n)))
    tau_max = np.asarray(ctrl.limits.effort)
    qp = proxsuite.proxqp.dense.QP(2 * n, len(e), n)
    qp.settings.eps_abs, qp.settings.eps_rel, qp.settings.verbose = 0.0, 1e-12, False
    qp.settings.max_iter = 100000
    qp.init(H, g, E, e, C, -tau_max, tau_max)
    qp.solve()
    assert qp.results.info.status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
    return np.array(qp.results.x)


@pytest.mark.parametrize("name", ["tiago", "panda-on-platform"])
def test_direct_active_set_answer_is_the_lexicographic_optimum(name: str) -> None:
    """Where the tasks stay reachable under active torque bounds, the answer found directly on a
    guessed active set (no solver iterations) is the optimum of the two stages, as an independent
    one-QP formulation finds it (1e-6 relative: that solver's tolerance), and keeps every bound."""
    robot, task, _, start = _case(name)
    rng = np.random.default_rng(7)
    direct_used = 0
    for _ in range(8):
        coords = np.array(start) + rng.normal(0.0, 0.05, robot.n_coordinates)
        zeta = rng.normal(0.0, 0.1, robot.nzeta)
        w = rng.normal(0.0, 20.0, robot.n_disturbance)
        rd, out = evaluate(robot, robot.configuration_from_coordinates(coords), zeta)
        closed = DecouplingController(robot, task)
        closed.reset(coords)
        tau0 = closed.step(0.3, coords, zeta, w, rd, out).tau
        limits = limits_of(robot, "none").with_effort(0.9 * np.max(np.abs(tau0)))  # the largest torque bound
        ctrl = LimitAwareController(robot, task, limits=limits)
        ctrl.reset(coords)
        for _ in range(2):  # guesses: the bounds the unbounded law breaks, then the first answer's active set
            before = ctrl.direct
            a = ctrl.step(0.3, coords, zeta, w, rd, out)
            if ctrl.direct == before:
                continue  # answered by the proxsuite stages
            direct_used += 1
            assert ctrl.last["tau_active"].any()
            assert np.max(np.abs(a.tau) / limits.effort) <= 1.0 + 1e-9
            x = _lexicographic_oracle(ctrl, coords, zeta, w, rd, out)
            n = robot.nzeta
            assert np.max(np.abs(a.zeta_dot - x[:n])) <= 1e-6 * max(1.0, np.max(np.abs(x[:n])))
            assert np.max(np.abs(a.tau - x[n:])) <= 1e-6 * np.max(np.abs(x[n:]))
    assert direct_used >= 4  # the guesses were right at half the states or more


def test_a_guessed_active_set_is_accepted_only_if_it_is_the_optimum() -> None:
    """``_verified``: on the active set of proxsuite's answer it returns that answer; on a set with a
    row too many or too few it returns nothing (a multiplier of the wrong sign, or a row past its bound)."""
    proxsuite = pytest.importorskip("proxsuite")
    from mm_pin.qp import _active_rows, _verified

    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(30):
        n, m = 6, 8
        L = rng.normal(size=(n, n))
        H, g = L @ L.T + 0.1 * np.eye(n), rng.normal(size=n)
        C = rng.normal(size=(m, n))
        lo, hi = -rng.uniform(0.05, 0.5, m), rng.uniform(0.05, 0.5, m)
        qp = proxsuite.proxqp.dense.QP(n, 0, m)
        qp.settings.eps_abs, qp.settings.eps_rel, qp.settings.verbose = 1e-12, 0.0, False
        qp.init(H, g, np.zeros((0, n)), np.zeros(0), C, lo, hi)
        qp.solve()
        x, z = np.array(qp.results.x), np.array(qp.results.z)
        at_lo, at_hi = _active_rows(C, lo, hi, x, z)
        if not (at_lo | at_hi).any():
            continue
        checked += 1
        got = _verified(H, g, C, lo, hi, at_lo, at_hi)
        assert got is not None and np.max(np.abs(got - x)) <= 1e-8 * max(1.0, np.max(np.abs(x)))
        k = int(np.flatnonzero(at_lo | at_hi)[0])
        fewer_lo, fewer_hi = at_lo.copy(), at_hi.copy()
        fewer_lo[k] = fewer_hi[k] = False  # drop an active row: the answer passes its bound
        assert _verified(H, g, C, lo, hi, fewer_lo, fewer_hi) is None
        j = int(np.flatnonzero(~(at_lo | at_hi))[0]) if (~(at_lo | at_hi)).any() else None
        if j is not None:  # hold an inactive row at the bound it is far from: its multiplier has the wrong sign
            more_lo, more_hi = at_lo.copy(), at_hi.copy()
            far_from_hi = hi[j] - C[j] @ x > C[j] @ x - lo[j]
            (more_hi if far_from_hi else more_lo)[j] = True
            assert _verified(H, g, C, lo, hi, more_lo, more_hi) is None
    assert checked >= 10


def test_large_equality_multipliers_do_not_excuse_a_wrong_bound_multiplier() -> None:
    """The sign test of the bound rows' multipliers is relative to those multipliers, not to the
    equalities' (the task rows' multipliers grow with the accelerations and may be 1e8 times larger):
    ``min |x|^2 / 2`` with ``x_0 = 1e8`` and ``x_1 <= 1e-3`` has ``x_1 = 0``, and holding ``x_1`` at
    1e-3 (multiplier -1e-3 at an upper bound) is refused."""
    from mm_pin.qp import _verified

    H, g = np.eye(3), np.zeros(3)
    E, e = np.array([[1.0, 0.0, 0.0]]), np.array([1e8])
    C, lo, hi = np.array([[0.0, 1.0, 0.0]]), np.array([-1.0]), np.array([1e-3])
    none = np.zeros(1, bool)
    free = _verified(H, g, C, lo, hi, none, none, E, e)
    assert free is not None and np.allclose(free, [1e8, 0.0, 0.0])
    assert _verified(H, g, C, lo, hi, none, np.ones(1, bool), E, e) is None
