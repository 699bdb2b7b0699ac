"""The limit-aware controller: the closed-form law where no bound is active, every limit kept where
one is, and the push still cancelled through the dynamics equality."""

from __future__ import annotations

import numpy as np
import pytest

from mm_pin import InputError, MobileManipulator, SingularityError
from mm_pin.control import DecouplingController
from mm_pin.disturbance import Pulse
from mm_pin.dynamics import evaluate
from mm_pin.limits import limit_usage, limits_of
from mm_pin.qp import LimitAwareController, make_controller
from mm_pin.scenario import scenario_for
from mm_pin.simulate import SimulationResult, simulate
from mm_pin.tasks import TaskContext
from mm_pin.trajectory import Line


def _case(name: str) -> tuple[MobileManipulator, Line, Pulse, tuple[float, ...]]:
    robot = MobileManipulator.from_name(name)
    sc = scenario_for(robot)
    return robot, Line(sc.line_start, sc.line_velocity), Pulse(sc.force, *sc.window), sc.initial_coordinates


@pytest.fixture(scope="module")
def tiago_case():
    return _case("tiago")


def test_no_limits_given_as_none_are_no_limits() -> None:
    """``limits=None`` is the same as ``limits="none"``: no bound, named so in the metadata."""
    robot, task, _, _ = _case("paper")
    qp = LimitAwareController(robot, task, limits=None)
    assert qp.limits.source == "none" and qp.limits.joints == tuple(robot.wheel_joints + robot.arm_joints)
    assert np.all(np.isinf(qp.limits.effort)) and np.all(np.isinf(qp.limits.velocity))
    assert np.all(np.isinf(qp.limits.lower)) and np.all(np.isinf(qp.limits.upper))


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
    a = simulate(robot, qp, disturbance=Pulse((100.0,) * 4, 1.0, 2.0), duration=2.5, backend="reference")
    b = simulate(robot, DecouplingController(robot), disturbance=Pulse((100.0,) * 4, 1.0, 2.0), duration=2.5,
                 backend="reference")  # the same evaluation path (Pinocchio's terms, the loop in Python)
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
    # the controller counts its damped steps among all it took (each step is one of the three solvers)
    steps = sum(ctrl.counts[k] for k in ("closed-form", "qp", "relaxed"))
    assert 0 < ctrl.counts["damped"] < steps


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


@pytest.mark.parametrize("option", ["limits", "grip", "tasks", "period", "singularity", "damping",
                                    "damping_threshold", "always_solve", "guess_active_set", "eps"])
def test_closed_form_refuses_qp_options(robot: MobileManipulator, option: str) -> None:
    """make_controller names each QP-only option given to the closed-form law (an InputError, not the
    TypeError of an unknown keyword), takes the shared ones, and refuses unknown kinds."""
    with pytest.raises(InputError, match=f"'{option}'.*controller='qp'"):
        make_controller("closed-form", robot, **{option: None})
    assert type(make_controller("closed-form", robot, kp=9.0, kv=6.0)) is DecouplingController
    line = Line((0.7, 0.1), (0.2, 0.3))
    qp = make_controller("qp", robot, line, kp=9.0, period=0.02)
    assert isinstance(qp, LimitAwareController) and qp.trajectory is line and qp.period == 0.02
    assert qp.kp.tolist() == [9.0] * 4
    with pytest.raises(InputError, match="closed-form"):
        make_controller("mpc", robot)
    assert isinstance(make_controller("qp", robot), LimitAwareController)


def _pushed_states(robot: MobileManipulator, start: tuple[float, ...], count: int, seed: int):
    """``count`` random states near ``start`` with a push: ``(coords, zeta, w, rd, out)``."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        coords = np.array(start) + rng.normal(0.0, 0.1, robot.n_coordinates)
        zeta = rng.normal(0.0, 0.5, robot.nzeta)
        w = rng.normal(0.0, 50.0, robot.n_disturbance)
        yield (coords, zeta, w, *evaluate(robot, robot.configuration_from_coordinates(coords), zeta))


@pytest.mark.parametrize("name", ["paper", "tiago", "panda-on-platform"])
def test_guessed_active_set_gives_proxsuites_answer_with_bounds_active(name: str) -> None:
    """With torque bounds active (every effort limit at 40 % of the law's largest torque), the step
    from the last step's active set (checked for optimality) is the answer proxsuite finds when it
    solves every stage: the same optimum, to proxsuite's tolerance."""
    robot, task, _, start = _case(name)
    states = list(_pushed_states(robot, start, 12, seed=2))
    closed = DecouplingController(robot, task)
    closed.reset(np.array(start))
    peak = max(np.max(np.abs(closed.step(0.3, *s).tau)) for s in states)
    limits = limits_of(robot, "urdf").with_effort(0.4 * peak)
    guessed = LimitAwareController(robot, task, limits=limits)
    solved = LimitAwareController(robot, task, limits=limits, guess_active_set=False)
    active = 0
    for ctrl in (guessed, solved):
        ctrl.reset(np.array(start))
    for coords, zeta, w, rd, out in states:
        a = guessed.step(0.3, coords, zeta, w, rd, out)
        b = solved.step(0.3, coords, zeta, w, rd, out)
        assert guessed.last["solver"] == solved.last["solver"]
        active += bool(guessed.last["tau_active"].any())
        scale = max(1.0, float(np.max(np.abs(b.tau))))
        assert np.max(np.abs(a.tau - b.tau)) <= 1e-6 * scale
        assert np.max(np.abs(a.zeta_dot - b.zeta_dot)) <= 1e-6 * max(1.0, float(np.max(np.abs(b.zeta_dot))))
    assert active >= len(states) // 2  # the comparison is of steps where bounds act
    stages = [*guessed._kept.values(), *guessed._stage1.values(), *guessed._stage2.values()]
    assert sum(s.guessed for s in stages) > 0
    assert sum(s.solver_calls for s in (*solved._kept.values(), *solved._stage1.values(),
                                        *solved._stage2.values())) >= len(states)


def _oracle(robot: MobileManipulator, A: np.ndarray, b: np.ndarray, rd, push: np.ndarray, tau_max: np.ndarray,
            u: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The task kept as an equality, solved as one proxsuite QP over ``x = (zeta_dot, tau)`` with the
    dynamics ``P zeta_dot - Q tau = xi + f_w`` as rows (nothing eliminated, no guess, no polish):
    ``min 1/2 (zeta_dot - u)^T P (zeta_dot - u)`` s.t. ``A zeta_dot = b``, ``|tau| <= tau_max``.
    ``None`` when proxsuite finds it infeasible."""
    import proxsuite

    n = robot.nzeta
    H = np.zeros((2 * n, 2 * n))
    H[:n, :n] = rd.P
    H[n:, n:] = 1e-14 * np.eye(n)  # tau is fixed by the dynamics rows; a tiny weight keeps H definite
    g = np.concatenate((-(rd.P @ u), np.zeros(n)))
    E = np.vstack((np.hstack((A, np.zeros((len(b), n)))), np.hstack((rd.P, -rd.Q))))
    e = np.concatenate((b, rd.xi + push))
    C = np.hstack((np.zeros((n, n)), np.eye(n)))
    qp = proxsuite.proxqp.dense.QP(2 * n, len(e), n)
    qp.settings.eps_abs, qp.settings.eps_rel, qp.settings.max_iter = 1e-12, 0.0, 100000
    qp.init(H, g, E, e, C, -tau_max, tau_max)
    qp.solve()
    if qp.results.info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
        return None
    return qp.results.x[:n].copy(), qp.results.x[n:].copy()


@pytest.mark.parametrize("name", ["tiago", "panda-on-platform"])
def test_bounded_step_is_the_optimum_of_the_unreduced_qp(name: str) -> None:
    """Where the torque bounds act but leave the task feasible, the controller's step is the optimum
    of the QP written out with ``tau`` as a variable and the dynamics as equality rows, solved by
    proxsuite at 1e-12 alone: an independent formulation of stage 1 + stage 2."""
    robot, task, _, start = _case(name)
    states = list(_pushed_states(robot, start, 24, seed=3))
    closed = DecouplingController(robot, task)
    closed.reset(np.array(start))
    peak = max(np.max(np.abs(closed.step(0.3, *s).tau)) for s in states)
    ctrl = LimitAwareController(robot, task, limits=limits_of(robot, "none").with_effort(0.6 * peak))
    ctrl.reset(np.array(start))
    compared = 0
    for coords, zeta, w, rd, out in states:
        step = ctrl.step(0.3, coords, zeta, w, rd, out)
        if not ctrl.last["tau_active"].any() or ctrl.last["task_residual"] > 1e-9:
            continue  # no bound acts, or the task cannot be kept: not this comparison
        rows = [t.compute(TaskContext(robot, 0.3, coords, zeta, None, out)) for t in ctrl.tasks]
        A = np.vstack([r.A for r in rows])
        b = np.concatenate([r.b for r in rows])
        u = ctrl.posture_task.target(coords, zeta)
        found = _oracle(robot, A, b, rd, rd.D @ w, ctrl.torque_bounds(), u)
        assert found is not None
        acc, tau = found
        assert np.max(np.abs(step.zeta_dot - acc)) <= 1e-6 * max(1.0, float(np.max(np.abs(acc))))
        assert np.max(np.abs(step.tau - tau)) <= 1e-6 * max(1.0, float(np.max(np.abs(tau))))
        compared += 1
    assert compared >= 3


def _upper_side_holds(p: float, v: float, a: float, h: float, v_max: float, p_max: float, decel: float) -> bool:
    """The bounds of the module docstring on the upper side, written out for one joint and one
    acceleration ``a``: the speed after the step, the position after it, and the stop from there."""
    v_next = v + h * a
    p_next = p + h * (v + v_next) / 2.0
    slack = 1e-9 * max(1.0, abs(p_max), v_max)
    return v_next <= v_max + slack and p_next <= p_max + slack and \
        p_next + v_next * v_next / (2.0 * decel) <= p_max + slack


@pytest.mark.parametrize("name", ["tiago", "panda-on-platform"])
def test_acceleration_bounds_are_the_largest_viable_accelerations(name: str) -> None:
    """Each joint's bounds on ``zeta_dot`` keep its speed, its position after one period, and its
    stop from there within the URDF's limits, and are the largest such (a little more breaks one):
    at random states inside the ranges, each side checked by the written-out conditions, the lower
    side by mirroring the joint."""
    robot, task, _, start = _case(name)
    ctrl = LimitAwareController(robot, task, limits="urdf", period=0.01)
    lim, h = ctrl.limits, ctrl.period
    lower_q, upper_q = np.array(lim.lower), np.array(lim.upper)
    v_max, decel = np.array(lim.velocity), np.array(lim.acceleration)
    ranged = np.flatnonzero(np.isfinite(lower_q) & np.isfinite(upper_q))
    ranged = ranged[ranged >= 2]
    assert ranged.size >= 6 and np.isfinite(v_max[ranged]).all()
    rng = np.random.default_rng(11)
    checked = 0
    for draw in range(120):
        coords = np.array(start, dtype=float)
        # inside the ranges, and (every other draw) within 0.1 % of an end, where the stop binds hardest
        near = rng.uniform(0, 1e-3, ranged.size)
        share = rng.uniform(0.02, 0.98, ranged.size) if draw % 2 else \
            np.where(rng.random(ranged.size) < 0.5, 1.0 - near, near)
        coords[3 + ranged] = lower_q[ranged] + (upper_q[ranged] - lower_q[ranged]) * share
        speed = np.where(np.isfinite(v_max), v_max, 3.0) * (1.0 if draw % 2 else 0.05)
        zeta = speed * rng.uniform(-0.9, 0.9, robot.nzeta)
        lo, hi = ctrl.acceleration_bounds(coords, zeta)
        # the wheels turn freely: their speed alone bounds them (none without a velocity limit)
        np.testing.assert_allclose(hi[:2], (v_max[:2] - zeta[:2]) / h, rtol=1e-12)
        np.testing.assert_allclose(lo[:2], (-v_max[:2] - zeta[:2]) / h, rtol=1e-12)
        for j in ranged:
            p, v = float(coords[3 + j]), float(zeta[j])
            for bound, sign in ((hi[j], 1.0), (lo[j], -1.0)):  # the lower side as the mirrored joint's upper
                far = upper_q[j] if sign > 0 else -lower_q[j]
                args = (sign * p, sign * v)
                if sign * p + h * sign * v / 2 - h * h * decel[j] / 8 > far:
                    continue  # no acceleration lets it stop in time: the braking test covers it
                a = sign * bound
                # a step past the bound that moves the stop point by more than the conditions' slack
                step = 1e-6 * max(1.0, abs(a)) + 100.0 * 1e-9 * max(1.0, abs(far), v_max[j]) / (h * h)
                assert _upper_side_holds(*args, a, h, v_max[j], far, decel[j]), (j, sign, a)
                assert not _upper_side_holds(*args, a + step, h, v_max[j], far, decel[j]), (j, sign, a)
                checked += 1
    assert checked > 1000


@pytest.mark.parametrize("name", ["tiago", "panda-on-platform"])
def test_acceleration_bounds_brake_or_return_where_no_acceleration_is_viable(name: str) -> None:
    """A joint moving toward its upper end too fast to stop in time (no acceleration meets the stop
    condition: ``p + h v / 2 - h^2 a_max / 8 > p_max``, the least of ``p' + v'^2 / 2 a_max`` over ``v'``)
    brakes: its upper bound is ``-a_max`` (or the position bound, ``p + h v + h^2 a / 2 <= p_max``, where
    that is lower), unless the velocity bound forbids that much braking. A joint
    already past its upper end and moving out gets bounds (beyond the velocity bound's if need be) whose
    upper end brings it back to the range within one step (``p + h v + h^2 a / 2 <= p_max``) where
    coming back leaves room to stop before the lower end, and else both ends at their midpoint: the
    bounds never cross."""
    robot, task, _, start = _case(name)
    ctrl = LimitAwareController(robot, task, limits="urdf", period=0.01)
    lim, h = ctrl.limits, ctrl.period
    lower_q, upper_q = np.array(lim.lower), np.array(lim.upper)
    v_max, decel = np.array(lim.velocity), np.array(lim.acceleration)
    ranged = [j for j in range(2, robot.nzeta) if np.isfinite(lower_q[j]) and np.isfinite(upper_q[j])]
    braked = far = 0
    for j in ranged:
        span = upper_q[j] - lower_q[j]
        a_max = decel[j]
        # (room, speed): fast and close, where the position bound binds, and slow and closer still,
        # v = a h / 2 and room = a h^2 / 16, where stopping is impossible but braking keeps the position
        for room, speed in ((1e-4 * span, 0.5 * v_max[j]), (1e-4 * span, 0.9 * v_max[j]),
                            (1e-3 * span, 0.95 * v_max[j]), (3e-3 * span, v_max[j]),
                            (a_max * h * h / 16, min(a_max * h / 2, v_max[j]))):
            coords, zeta = np.array(start, dtype=float), np.zeros(robot.nzeta)
            coords[3 + j], zeta[j] = upper_q[j] - room, speed
            p, v = coords[3 + j], zeta[j]
            if p + h * v / 2 - h * h * a_max / 8 <= upper_q[j]:
                continue  # it can still stop: the largest-viable test covers it
            lo, hi = ctrl.acceleration_bounds(coords, zeta)
            assert hi[j] >= lo[j]
            back = (upper_q[j] - p - h * v) * 2 / h ** 2  # the position after the step at the end
            if min(-a_max, back) >= (-v_max[j] - v) / h:  # the velocity bound allows that braking
                assert hi[j] == pytest.approx(min(-a_max, back), rel=1e-9), (j, room, speed)
                braked += -a_max < back
        for overshoot in (1e-4, 0.05):  # past the end, moving out: a little, and too far to come back
            coords, zeta = np.array(start, dtype=float), np.zeros(robot.nzeta)
            coords[3 + j], zeta[j] = upper_q[j] + overshoot * span, 0.5 * v_max[j]
            lo, hi = ctrl.acceleration_bounds(coords, zeta)
            p, v = coords[3 + j], zeta[j]
            assert hi[j] >= lo[j]
            if hi[j] > lo[j]:  # back in range after one step
                assert p + h * v + h * h * hi[j] / 2 <= upper_q[j] + 1e-12
            else:  # coming back in one step would overshoot the lower end's stop: the midpoint
                u, low = _crossed_ends(p, v, h, upper_q[j], lower_q[j], decel[j])
                assert low > u  # the position and stop bounds cross: no acceleration meets both
                assert lo[j] == hi[j] == pytest.approx(0.5 * (u + low), rel=1e-9), (j, u, low)
                far += 1
    assert braked >= 3 and far >= 1


def _crossed_ends(p: float, v: float, h: float, upper: float, lower: float, a: float) -> tuple[float, float]:
    """The upper and lower ends on the acceleration of a joint at ``p`` moving at ``v`` from its position and
    stop bounds alone, by another computation than the controller's: the largest speed after the step that
    can still stop inside the range is the larger root of ``v'^2 + a h v' + 2 a (h v_dir / 2 - room) = 0``
    (numpy's polynomial roots, per end, with the motion mirrored for the lower end); no real root means
    braking at ``a``."""

    def stop_speed(v_dir: float, room: float) -> float | None:
        roots = np.roots([1.0, a * h, 2.0 * a * (h * v_dir / 2 - room)])
        real = roots[np.abs(roots.imag) < 1e-9].real
        return float(real.max()) if real.size else None

    top = stop_speed(v, upper - p)
    up_stop = -a if top is None else (top - v) / h
    up_position = (upper - p - h * v) * 2 / h ** 2
    bottom = stop_speed(-v, p - lower)
    down_stop = -a if bottom is None else (bottom + v) / h  # on -zeta_dot
    down_position = (p - lower + h * v) * 2 / h ** 2
    return min(up_stop, up_position), -min(down_stop, down_position)


def _brute_force_qp(H, g, E, e, C, lo, hi):
    """The optimum of ``min 1/2 x^T H x + g^T x`` s.t. ``E x = e``, ``lo <= C x <= hi`` by trying every
    active set (each row free, at its lower or at its upper bound) and keeping the one whose KKT point
    is feasible with multipliers of the right signs: independent of the controller's solver."""
    import itertools

    n, k, m = len(g), len(e), len(lo)
    found = None
    for sides in itertools.product((0, -1, 1), repeat=m):
        held = [i for i, s in enumerate(sides) if s]
        if any(not np.isfinite(lo[i] if sides[i] < 0 else hi[i]) for i in held) or k + len(held) > n:
            continue
        rows = np.vstack([E] + [C[held]]) if held else E
        K = np.block([[H, rows.T], [rows, np.zeros((len(rows), len(rows)))]])
        rhs = np.concatenate((-g, e, [lo[i] if sides[i] < 0 else hi[i] for i in held]))
        try:
            sol = np.linalg.solve(K, rhs)
        except np.linalg.LinAlgError:
            continue
        x, mu = sol[:n], sol[n + k:]
        cx = C @ x
        if np.any(cx < lo - 1e-9) or np.any(cx > hi + 1e-9):
            continue
        # K's multipliers enter as H x + g + rows^T lambda = 0: at a lower bound lambda <= 0, at an upper >= 0
        if any(mu[j] * sides[i] < -1e-9 for j, i in enumerate(held)):
            continue
        assert found is None or np.allclose(found, x, atol=1e-8), "two KKT points of a strictly convex QP"
        found = x
    return found


@pytest.mark.parametrize("guess", [True, False])
def test_stage_answers_are_the_optimum_of_random_qps(guess: bool) -> None:
    """A QP stage (the last step's active set checked and corrected, or proxsuite and its polish) gives
    the optimum that trying every active set finds, along a sequence of slowly changing QPs as the
    controller's steps are (bounds coming on and off), from a reset, and with an equality row."""
    from mm_pin.qp import _Stage

    rng = np.random.default_rng(5)
    n, m = 4, 5
    for case in range(6):
        G = rng.normal(size=(n, n))
        H0 = G @ G.T + 0.5 * np.eye(n)
        C = rng.normal(size=(m, n))
        E = rng.normal(size=(1, n)) if case % 2 else np.zeros((0, n))
        e = rng.normal(size=len(E))
        stage = _Stage(n, len(E), m, 1e-10, guess=guess)
        g0, dg = rng.normal(size=n) * 3.0, rng.normal(size=n)
        for step in range(12):
            g = g0 + dg * np.sin(0.3 * step)
            lo = -0.4 - 0.2 * np.cos(0.5 * step + np.arange(m))
            hi = 0.5 + 0.3 * np.sin(0.4 * step + np.arange(m))
            lo[case % m] = -np.inf  # a row bounded on one side only
            x = stage.solve(H0, g, C, lo, hi, E, e)
            oracle = _brute_force_qp(H0, g, E, e, C, lo, hi)
            assert oracle is not None and x is not None, (case, step)
            np.testing.assert_allclose(x, oracle, atol=1e-8, err_msg=f"case {case}, step {step}")
        assert stage.guessed + stage.solver_calls == 12
        assert stage.guessed > 6 if guess else stage.solver_calls == 12
        assert stage.initialised == (stage.solver_calls > 0)  # proxsuite converged: warm starts follow
        assert stage.unpolished == 0  # well-conditioned: every proxsuite answer polished to the optimum
        stage.reset()
        assert stage.held.m == 0 and not stage.initialised


def test_stage_polish_of_a_stopped_solver_keeps_only_feasible_points() -> None:
    """When proxsuite stops short, the polish (strict) returns the exact optimum from the iterate's active
    set when that set is right, and nothing when its point breaks a bound."""
    from mm_pin.qp import _Stage

    H, g = np.eye(2), np.array([-2.0, -2.0])  # unconstrained optimum (2, 2)
    C, lo, hi = np.eye(2), np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    E, e = np.zeros((0, 2)), np.zeros(0)
    stage = _Stage(2, 0, 2, 1e-9)
    # the iterate at the right vertex with upper multipliers: the optimum (1, 1)
    x = stage._polish(H, g, E, e, C, lo, hi, np.array([1.0, 1.0]), np.array([1.0, 1.0]), strict=True)
    np.testing.assert_allclose(x, [1.0, 1.0], atol=1e-14)
    assert stage.unpolished == 0 and stage.held.m == 2
    # an iterate with no multiplier and away from the bounds: the corrections find the vertex again
    x = stage._polish(H, g, E, e, C, lo, hi, np.zeros(2), np.zeros(2), strict=True)
    np.testing.assert_allclose(x, [1.0, 1.0], atol=1e-14)
    # wrong-signed multipliers at the lower vertex, and a cap of no corrections: no checked optimum;
    # the strict polish then refuses the set's point (it breaks no bound here, so it is returned)
    import mm_pin.qp as qp

    guesses, qp.GUESSES = qp.GUESSES, 1
    try:
        x = stage._polish(H, g, E, e, C, lo, hi, np.array([-1.0, -1.0]), np.array([-1.0, -1.0]), strict=True)
        assert stage.unpolished == 1
        np.testing.assert_allclose(x, [-1.0, -1.0], atol=1e-14)
        # not strict: the solver's own x is kept
        mine = np.array([0.3, -0.2])
        assert stage._polish(H, g, E, e, C, lo, hi, mine, np.array([-1.0, -1.0])) is mine
        assert stage.unpolished == 2
        # strict, from an iterate whose set holds x0 at its lower bound only: that set's point
        # (-1, 2) breaks x1 <= 1, and it is refused
        assert stage._polish(H, g, E, e, C, lo, hi, np.array([-1.0, 0.0]), np.array([-1.0, 0.0]),
                             strict=True) is None
        assert stage.unpolished == 3
    finally:
        qp.GUESSES = guesses


def test_kkt_of_dependent_equalities_is_the_least_norm_point_or_none() -> None:
    """Two copies of one equality row make the KKT system singular: the least-norm solution meets them
    when they agree, and there is no point when they contradict each other."""
    from mm_pin.qp import _active_set_solve, _Held, _kkt

    H, g = np.eye(3), np.array([1.0, -2.0, 0.5])
    E = np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 0.0]])
    none = _Held.none(0)
    x, _ = _kkt(H, g, E, np.array([1.0, 1.0]), np.zeros((0, 3)), np.zeros(0), np.zeros(0), none)
    # min 1/2 |x|^2 + g x  s.t. x0 + x1 = 1: x = -g + t (1, 1, 0) with t = (1 - (-g0 - g1)) / 2
    t = (1.0 - (-g[0] - g[1])) / 2.0
    np.testing.assert_allclose(x, -g + t * np.array([1.0, 1.0, 0.0]), atol=1e-12)
    x, _ = _kkt(H, g, E, np.array([1.0, 2.0]), np.zeros((0, 3)), np.zeros(0), np.zeros(0), none)
    assert x is None
    # the same through the active-set solve of a QP without inequalities
    no_rows = (np.zeros((0, 3)), np.zeros(0), np.zeros(0), none)
    found = _active_set_solve(H, g, E, np.array([1.0, 1.0]), *no_rows)
    assert found is not None
    np.testing.assert_allclose(found[0], -g + t * np.array([1.0, 1.0, 0.0]), atol=1e-12)
    assert _active_set_solve(H, g, E, np.array([1.0, 2.0]), *no_rows) is None
    # and without equalities: the unconstrained optimum -H^-1 g
    H2 = np.array([[2.0, 0.5, 0.0], [0.5, 1.0, 0.2], [0.0, 0.2, 3.0]])
    found = _active_set_solve(H2, g, np.zeros((0, 3)), np.zeros(0), *no_rows)
    assert found is not None
    np.testing.assert_allclose(found[0], -np.linalg.solve(H2, g), atol=1e-14)


def test_describe_records_the_qp_settings(robot: MobileManipulator) -> None:
    """A result's metadata names the QP and every setting that shapes its answer: limits, grip,
    period, singularity mode (with its damping when damped) and the tasks."""
    from mm_pin.limits import GripBound

    ctrl = LimitAwareController(robot, limits="urdf", grip=0.8, period=0.02)
    out = ctrl.describe()
    assert out["controller"] == "qp" and out["period"] == 0.02 and out["singularity"] == "stop"
    assert out["limits"] == ctrl.limits.describe() and out["grip"] == GripBound(0.8).describe()
    assert out["tasks"] == [t.describe() for t in ctrl.tasks] and len(out["tasks"]) == 2
    assert "damping" not in out and out["kp"] == ctrl.kp.tolist()  # the law's own settings stay
    damped = LimitAwareController(robot, limits="none", singularity="damped", damping=0.1,
                                  damping_threshold=50.0).describe()
    assert damped["grip"] is None and damped["singularity"] == "damped"
    assert damped["damping"] == 0.1 and damped["damping_threshold"] == 50.0


def test_the_active_acceleration_bounds_are_those_the_step_reaches(robot: MobileManipulator) -> None:
    """With velocity limits acting (joints moving near their limit speed, so the two ends of each
    acceleration range differ), a joint is recorded with its acceleration bound active exactly when
    the step's acceleration is at its lower or its upper end."""
    sc = scenario_for(robot)
    limits = limits_of(robot, "none").with_values(**{j: {"velocity": 1.0} for j in robot.wheel_joints
                                                    + robot.arm_joints})
    ctrl = LimitAwareController(robot, Line(sc.line_start, sc.line_velocity), limits=limits)
    ctrl.reset(np.array(sc.initial_coordinates))
    rng = np.random.default_rng(4)
    active = 0
    for _ in range(20):
        coords = np.array(sc.initial_coordinates) + rng.normal(0.0, 0.1, robot.n_coordinates)
        zeta = rng.choice([-1.0, 1.0], robot.nzeta) * rng.uniform(0.6, 0.98, robot.nzeta)
        w = rng.normal(0.0, 80.0, robot.n_disturbance)
        rd, out = evaluate(robot, robot.configuration_from_coordinates(coords), zeta)
        step = ctrl.step(0.3, coords, zeta, w, rd, out)
        lo, hi = ctrl.acceleration_bounds(coords, zeta)
        assert np.all(lo < hi - 1.0)  # the ranges are wide but not symmetric about zero
        flagged = np.asarray(ctrl.last["acc_active"], dtype=bool)
        scale = np.maximum(1.0, np.maximum(np.abs(lo), np.abs(hi)))
        gap = np.minimum(np.abs(step.zeta_dot - lo), np.abs(step.zeta_dot - hi)) / scale
        assert np.all(gap[flagged] < 1e-5) and np.all(flagged[gap < 1e-10])
        active += int(flagged.sum())
    assert active >= 5  # the comparison is of steps where the bounds act


@pytest.mark.parametrize("name", ["paper", "tiago"])
def test_a_solved_step_reports_the_outputs_and_errors_of_the_closed_form_law(name: str) -> None:
    """Besides its torques, a step the QP solves (limits off, always solved) reports what the closed-form
    law reports at the same state: the outputs ``y``, their desired values, the errors and their rates,
    the output accelerations ``v`` it commands (eq. 17; the step reported its task residual there) and
    ``cond(Phi)``."""
    robot, task, _, start = _case(name)
    closed = DecouplingController(robot, task)
    qp = LimitAwareController(robot, task, limits="none", always_solve=True)
    closed.reset(np.array(start))
    qp.reset(np.array(start))
    for coords, zeta, w, rd, out in _pushed_states(robot, start, 5, seed=7):
        a = closed.step(0.3, coords, zeta, w, rd, out)
        b = qp.step(0.3, coords, zeta, w, rd, out)
        assert qp.last["solver"] == "qp"
        for field in ("y", "yd", "e", "edot"):
            np.testing.assert_allclose(getattr(b, field), getattr(a, field), rtol=1e-12, atol=1e-12, err_msg=field)
        np.testing.assert_allclose(b.v, a.v, rtol=1e-9, atol=1e-9 * max(1.0, float(np.abs(a.v).max())))
        assert b.cond == pytest.approx(a.cond, rel=1e-9)


def _paper_states(robot: MobileManipulator, start: tuple[float, ...]):
    """Two states of the paper's robot: at rest at ``start``, and moving with a hard push; with the
    closed-form law's largest arm torque at each (``(coords, zeta, w, rd, out)`` twice, then the two peaks)."""
    calm = np.array(start), np.zeros(robot.nzeta), np.zeros(robot.n_disturbance)
    pushed = np.array(start), np.array([1.0, -0.5, 0.8, -0.6]), np.array([0.0, 0.0, 0.0, 300.0])
    states = [(c, z, w, *evaluate(robot, robot.configuration_from_coordinates(c), z)) for c, z, w in (calm, pushed)]
    closed = DecouplingController(robot)
    closed.reset(np.array(start))
    peaks = [float(np.max(np.abs(closed.step(0.3, *s).tau[2:]))) for s in states]
    return states, peaks


def test_each_step_is_counted_by_how_it_was_found_and_the_closed_form_is_tried_after_a_step_with_no_bound(
        robot: MobileManipulator) -> None:
    """A new controller, as one just reset, takes the closed-form law where it is inside every bound;
    after a step with a bound active (a torque or an acceleration bound) it solves the next step (the
    same answer), and tries the closed form again after one with none; a reset starts afresh, counts
    at zero. ``counts`` holds one entry per way ("closed-form", "qp", "relaxed") and the damped steps
    besides; ``last["task_residual"]`` is ``|A zeta_dot - b|`` of the task rows (:mod:`mm_pin.tasks`);
    a damped step is solved, never short-cut, with ``lambda^2 = damping^2 (1 - (threshold / cond)^2)`` on
    the arm's accelerations only (with no bound, ``(A^T A + lambda^2 E_arm) zeta_dot = A^T b``); in "stop"
    mode a step beyond ``cond_limit`` raises unless called with ``check=False``."""
    start = scenario_for(robot).initial_coordinates
    (calm, pushed), (calm_peak, pushed_peak) = _paper_states(robot, start)
    assert calm_peak < pushed_peak
    limit = 0.5 * (calm_peak + pushed_peak)  # the calm state's torques are inside, the pushed state's are not
    # arm rates of 2 rad/s at most; at 1.99 and -1.99 rad/s the law's -56 rad/s^2 on the second joint
    # breaks its bound of -1 rad/s^2 ((-2 + 1.99) / h), its torques inside the effort limit
    limits = limits_of(robot).with_effort([np.inf, np.inf, limit, limit]).with_values(
        **{j: {"velocity": 2.0} for j in robot.arm_joints})
    fast = np.array(start), np.array([0.0, 0.0, 1.99, -1.99]), np.zeros(robot.n_disturbance)
    fast = (*fast, *evaluate(robot, robot.configuration_from_coordinates(fast[0]), fast[1]))
    closed = DecouplingController(robot)
    closed.reset(np.array(start))
    for reset in (False, True):
        ctrl = LimitAwareController(robot, limits=limits)
        if reset:
            ctrl.reset(np.array(start))
        assert ctrl.counts == {"closed-form": 0, "qp": 0, "relaxed": 0, "damped": 0}
        seen = []
        for state in (calm, pushed, calm, calm, fast, calm, calm):
            step = ctrl.step(0.3, *state)
            seen.append(ctrl.last["solver"])
            if state is pushed:
                assert np.max(np.abs(step.tau)) <= limit * (1 + 1e-9) and ctrl.last["tau_active"][2:].any()
                coords, zeta, _, _, out = state
                rows = [t.compute(TaskContext(robot, 0.3, coords, zeta, None, out)) for t in ctrl.tasks]
                gap = np.vstack([r.A for r in rows]) @ step.zeta_dot - np.concatenate([r.b for r in rows])
                assert ctrl.last["task_residual"] == pytest.approx(float(np.linalg.norm(gap)), rel=1e-9)
                assert ctrl.last["task_residual"] > 1e-3  # the square task cannot be kept within the bound
            elif state is fast:
                assert step.zeta_dot[3] == pytest.approx(-1.0, rel=1e-6)
                assert ctrl.last["acc_active"].tolist() == [False, False, False, True]
                assert not ctrl.last["tau_active"].any()
            else:
                np.testing.assert_allclose(step.tau, closed.step(0.3, *state).tau, rtol=1e-9, atol=1e-9)
        assert seen == ["closed-form", "qp", "qp", "closed-form", "qp", "qp", "closed-form"], reset
        assert ctrl.counts == {"closed-form": 3, "qp": 4, "relaxed": 0, "damped": 0}
    ctrl.step(0.3, *pushed)  # a bound active, then a new run
    ctrl.reset(np.array(start))
    assert ctrl.counts == {"closed-form": 0, "qp": 0, "relaxed": 0, "damped": 0}
    ctrl.step(0.3, *calm)
    assert ctrl.last["solver"] == "closed-form"
    # near the arm's singularity (theta2 = 0.01 rad: cond(Phi) near 500) in damped mode
    coords = np.array(start)
    coords[6] = 0.01
    zeta, w = np.zeros(robot.nzeta), np.zeros(robot.n_disturbance)
    rd, out = evaluate(robot, robot.configuration_from_coordinates(coords), zeta)
    damped = LimitAwareController(robot, limits="none", singularity="damped", damping=0.2, damping_threshold=100.0)
    damped.reset(np.array(start))
    step = damped.step(0.3, coords, zeta, w, rd, out)
    law = closed.step(0.3, coords, zeta, w, rd, out)
    assert law.cond > 200.0 and step.cond == pytest.approx(law.cond, rel=1e-9)
    assert damped.last["solver"] == "qp"
    assert damped.last["damping"] == pytest.approx(0.2 ** 2 * (1.0 - (100.0 / law.cond) ** 2), rel=1e-12)
    assert damped.counts == {"closed-form": 0, "qp": 1, "relaxed": 0, "damped": 1}
    # no bound: the damped least squares in closed form, (A^T A + lambda^2 E_arm) zeta_dot = A^T b
    rows = [t.compute(TaskContext(robot, 0.3, coords, zeta, None, out)) for t in damped.tasks]
    A, b = np.vstack([r.A for r in rows]), np.concatenate([r.b for r in rows])
    lam2 = damped.last["damping"]
    expected = np.linalg.solve(A.T @ A + lam2 * np.diag([0.0, 0.0, 1.0, 1.0]), A.T @ b)
    np.testing.assert_allclose(step.zeta_dot, expected, rtol=1e-6, atol=1e-6 * np.max(np.abs(expected)))
    # in "stop" mode the step raises beyond cond_limit unless the caller checks (check=False)
    stop = LimitAwareController(robot, limits="none", cond_limit=100.0)
    stop.reset(np.array(start))
    with pytest.raises(SingularityError):
        stop.step(0.3, coords, zeta, w, rd, out)
    assert np.all(np.isfinite(stop.step(0.3, coords, zeta, w, rd, out, check=False).tau))
    assert np.max(np.abs(step.zeta_dot[2:] - law.zeta_dot[2:])) > 1e-3 * np.max(np.abs(law.zeta_dot[2:]))


class _GivesUp:
    """A QP stage that finds no answer (as proxsuite stopping short at a far-off state)."""

    def solve(self, *args, **kwargs):
        return None

    def reset(self) -> None:
        pass


def test_a_stage_one_that_gives_up_falls_back_to_the_torque_bounds_alone(robot: MobileManipulator) -> None:
    """When stage 1 (with the softened acceleration bounds) finds no answer, the step is the least-squares
    task within the torque bounds alone, reported as "relaxed": the optimum of ``min |A zeta_dot - b|^2``
    s.t. ``P zeta_dot - Q tau = xi + D w``, ``|tau| <= tau_max``, found here over ``(zeta_dot, tau)`` by
    trying every active set of the torque rows."""
    start = scenario_for(robot).initial_coordinates
    (_, pushed), (calm_peak, pushed_peak) = _paper_states(robot, start)
    limit = 0.5 * (calm_peak + pushed_peak)
    limits = limits_of(robot).with_effort([np.inf, np.inf, limit, limit])
    ctrl = LimitAwareController(robot, limits=limits, guess_active_set=False)
    ctrl.reset(np.array(start))
    n, nt, na = robot.nzeta, 2, 2  # the arm's torque rows, the arm's acceleration rows (its velocity limits)
    assert int(ctrl._kt.sum()) == nt and int(ctrl._ka.sum()) == na
    ctrl._stage1[(n + na, 0, nt + na)] = _GivesUp()
    coords, zeta, w, rd, out = pushed
    step = ctrl.step(0.3, coords, zeta, w, rd, out)
    assert ctrl.last["solver"] == "relaxed" and ctrl.counts["relaxed"] == 1
    rows = [t.compute(TaskContext(robot, 0.3, coords, zeta, None, out)) for t in ctrl.tasks]
    A, b = np.vstack([r.A for r in rows]), np.concatenate([r.b for r in rows])
    H = np.zeros((2 * n, 2 * n))
    H[:n, :n] = A.T @ A
    H[n:, n:] = 1e-12 * np.eye(n)  # tau is fixed by the dynamics rows; a tiny weight keeps H definite
    g = np.concatenate((-A.T @ b, np.zeros(n)))
    E, e = np.hstack((rd.P, -rd.Q)), rd.xi + rd.D @ w
    C = np.hstack((np.zeros((nt, n)), np.eye(n)[2:]))
    oracle = _brute_force_qp(H, g, E, e, C, np.full(nt, -limit), np.full(nt, limit))
    assert oracle is not None
    np.testing.assert_allclose(step.zeta_dot, oracle[:n], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(step.tau, oracle[n:], rtol=1e-6, atol=1e-6 * limit)
    assert np.max(np.abs(step.tau[2:])) == pytest.approx(limit, rel=1e-9)  # a torque at its bound


@pytest.mark.parametrize("push", ["D w", "paper D", "observer", "none"])
def test_the_qp_cancels_the_push_the_closed_form_law_cancels(robot: MobileManipulator, push: str) -> None:
    """With no bound active, the solved QP's torques are the closed-form law's with each way of knowing
    the push: the measured ``D w``, the paper's block-diagonal ``D`` (``paper_D``), the observer's ``r``
    (``estimate=``), or none (``compensate=False``)."""
    from mm_pin.observer import MomentumObserver

    start = scenario_for(robot).initial_coordinates
    options = {"D w": {}, "paper D": {"paper_D": True}, "none": {"compensate": False},
               "observer": {"disturbance_estimate": MomentumObserver(robot, 50.0)}}[push]
    closed = DecouplingController(robot, **options)
    qp = LimitAwareController(robot, limits="none", always_solve=True, **options)
    closed.reset(np.array(start))
    qp.reset(np.array(start))
    rng = np.random.default_rng(8)
    unpushed = None
    for coords, zeta, w, rd, out in _pushed_states(robot, start, 4, seed=9):
        estimate = rng.normal(0.0, 30.0, robot.nzeta) if push == "observer" else None
        a = closed.step(0.3, coords, zeta, w, rd, out, estimate=estimate)
        b = qp.step(0.3, coords, zeta, w, rd, out, estimate=estimate)
        np.testing.assert_allclose(b.tau, a.tau, rtol=1e-9, atol=1e-9 * np.max(np.abs(a.tau)))
        unpushed = qp.step(0.3, coords, zeta, 0.0 * w, rd, out, estimate=None if estimate is None else 0.0 * estimate)
        # the push changes the torques unless it is not compensated
        assert (np.max(np.abs(unpushed.tau - b.tau)) > 1.0) == (push != "none")
    assert unpushed is not None


def test_torque_bounds_are_the_efforts_with_the_wheels_lowered_to_their_grip(tiago_case) -> None:
    """``torque_bounds`` is the effort limit per input, the wheels' lowered to the grip bound
    ``margin mu N r`` of the posture the run starts from (only where that is lower), from the reset on;
    the steps keep them."""
    from mm_pin.limits import GripBound

    robot, task, _, start = tiago_case
    grip = GripBound(0.5)
    wheel_grip = grip.torques(robot, np.array(start))
    effort = np.array(limits_of(robot).effort, dtype=float)
    effort[0], effort[1] = 0.5 * wheel_grip[0], 2.0 * wheel_grip[1]  # the right wheel's effort below its grip
    limits = limits_of(robot).with_effort(effort.tolist())
    ctrl = LimitAwareController(robot, task, limits=limits, grip=grip)
    np.testing.assert_array_equal(ctrl.torque_bounds(), effort)  # no grip before a run starts
    ctrl.reset(np.array(start))
    expected = effort.copy()
    expected[1] = wheel_grip[1]
    np.testing.assert_allclose(ctrl.torque_bounds(), expected, rtol=1e-15)
    assert np.all(np.isfinite(wheel_grip)) and np.all(wheel_grip > 0)
    # the steps keep those bounds: a hard push at P0 (400 N along world y) asks both wheels for more than that
    coords, zeta = np.array(start), np.zeros(robot.nzeta)
    w = np.zeros(robot.n_disturbance)
    w[1] = 400.0
    rd, out = evaluate(robot, robot.configuration_from_coordinates(coords), zeta)
    closed = DecouplingController(robot, task)
    closed.reset(np.array(start))
    assert np.all(np.abs(closed.step(0.3, coords, zeta, w, rd, out).tau[:2]) > expected[:2])
    step = ctrl.step(0.3, coords, zeta, w, rd, out)
    assert np.all(np.abs(step.tau) <= expected * (1 + 1e-9))


def test_a_damped_controller_never_stops_and_damps_fully_at_a_singular_arm(robot: MobileManipulator) -> None:
    """In "damped" mode the run's singularity stop is off (an infinite ``cond_limit``) and a step at the
    arm's singularity itself (theta2 = 0: ``cond(Phi)`` infinite) is solved with the full damping
    ``lambda^2 = damping^2``, its torques finite."""
    start = scenario_for(robot).initial_coordinates
    ctrl = LimitAwareController(robot, limits="none", singularity="damped", damping=0.3)
    assert ctrl.cond_limit == np.inf and LimitAwareController(robot).cond_limit < np.inf
    ctrl.reset(np.array(start))
    coords = np.array(start)
    coords[6] = 0.0
    zeta = np.zeros(robot.nzeta)
    step = ctrl.step(0.3, coords, zeta, np.zeros(robot.n_disturbance),
                     *evaluate(robot, robot.configuration_from_coordinates(coords), zeta))
    assert not np.isfinite(step.cond) or step.cond > 1e12
    assert ctrl.last["solver"] == "qp" and ctrl.last["damping"] == pytest.approx(0.3 ** 2, rel=1e-12)
    assert np.all(np.isfinite(step.tau))


def test_a_joint_with_a_range_and_no_speed_limit_still_stops_inside_its_range(robot: MobileManipulator) -> None:
    """A joint limited in position only (no velocity limit) still gets acceleration bounds: moving fast
    toward its upper end, the step's acceleration keeps it inside the range after the period, able to stop
    there with its deceleration ``Limits.acceleration``."""
    lim = limits_of(robot, "urdf")
    limits = lim.with_values(**{j: {"velocity": np.inf, "lower": -1.0, "upper": 1.0} for j in robot.arm_joints})
    ctrl = LimitAwareController(robot, limits=limits)
    start = np.array(scenario_for(robot).initial_coordinates)
    ctrl.reset(start)
    coords, zeta = start.copy(), np.zeros(robot.nzeta)
    coords[5], zeta[2] = 0.98, 3.0  # 0.02 rad from the end, at 3 rad/s toward it
    rd, out = evaluate(robot, robot.configuration_from_coordinates(coords), zeta)
    step = ctrl.step(0.3, coords, zeta, np.zeros(robot.n_disturbance), rd, out)
    h, a_max = ctrl.period, float(limits.acceleration[2])
    v_next = zeta[2] + h * step.zeta_dot[2]
    p_next = coords[5] + h * (zeta[2] + v_next) / 2
    assert p_next <= 1.0 + 1e-9 and p_next + v_next ** 2 / (2 * a_max) <= 1.0 + 1e-9  # and it can still stop
    assert ctrl.last["acc_active"][2] and ctrl.last["solver"] != "closed-form"


def test_a_step_past_an_acceleration_bound_is_reported_relaxed(tiago_case) -> None:
    """TIAGo at 20 % of its efforts, its joints near their limit speeds: where the torque bounds leave no
    motion within the acceleration bounds, the step breaks one and is reported "relaxed" (and counted so;
    stage 2 may bring a relaxed step back inside); the torques stay within their bounds either way."""
    robot, task, _, start = tiago_case
    lim = limits_of(robot)
    ctrl = LimitAwareController(robot, task, limits=lim.scaled(effort=0.2))
    ctrl.reset(np.array(start))
    n, v_max = robot.nzeta, np.where(np.isfinite(lim.velocity), lim.velocity, 1.0)
    rng = np.random.default_rng(4)
    relaxed = kept = broke = 0
    for _ in range(12):
        coords = np.array(start) + rng.normal(0.0, 0.05, robot.n_coordinates)
        zeta = rng.choice([-1.0, 1.0], n) * rng.uniform(0.8, 0.99, n) * v_max
        w = rng.normal(0.0, 30.0, robot.n_disturbance)
        rd, out = evaluate(robot, robot.configuration_from_coordinates(coords), zeta)
        step = ctrl.step(0.3, coords, zeta, w, rd, out)
        lo, hi = ctrl.acceleration_bounds(coords, zeta)
        tol = 1e-6 * np.maximum(1.0, np.maximum(np.abs(lo), np.abs(hi)))
        broken = bool(np.any(step.zeta_dot < lo - tol) or np.any(step.zeta_dot > hi + tol))
        said = ctrl.last["solver"] == "relaxed"
        assert said or not broken  # a step past an acceleration bound says so
        assert np.all(np.abs(step.tau) <= ctrl.torque_bounds() * (1 + 1e-6))
        relaxed += said
        kept += not said
        broke += broken
    assert broke >= 3 and kept >= 1 and ctrl.counts["relaxed"] == relaxed


def _counting_kkt(monkeypatch):
    """Count the KKT solves of the active-set solve (the real ones)."""
    import mm_pin.qp as qp

    calls = [0]
    real = qp._kkt

    def kkt(*args):
        calls[0] += 1
        return real(*args)

    monkeypatch.setattr(qp, "_kkt", kkt)
    return calls


def test_the_active_set_solve_gives_up_after_guesses_kkt_solves(monkeypatch) -> None:
    """A box-bounded QP whose active set, corrected from "no bound active", is found at the fifth KKT
    solve: with GUESSES = 4 the solve gives up (``None``, left to proxsuite) after four; allowed five, it
    returns the optimum (x0 free with zero gradient, x1 at its upper bound, x2 at its lower bound, each
    held bound's gradient pointing out of the box)."""
    import mm_pin.qp as qp
    from mm_pin.qp import _active_set_solve, _Held

    H = np.array([[5.6, -2.9, -5.6], [-2.9, 2.0, 4.1], [-5.6, 4.1, 9.1]])
    g = np.array([-0.7, -0.5, 2.9])
    assert np.linalg.eigvalsh(H).min() > 0.05  # strictly convex
    box = (np.eye(3), np.full(3, -0.3), np.full(3, 0.3))
    none = (np.zeros((0, 3)), np.zeros(0))
    calls = _counting_kkt(monkeypatch)
    assert qp.GUESSES == 4
    assert _active_set_solve(H, g, *none, *box, _Held.none(3)) is None
    assert calls[0] == qp.GUESSES
    monkeypatch.setattr(qp, "GUESSES", 5)
    calls[0] = 0
    found = _active_set_solve(H, g, *none, *box, _Held.none(3))
    assert found is not None and calls[0] == 5
    x, held = found
    grad = H @ x + g
    # bounds far above the rounding of a 3 x 3 KKT solve (H's condition number is about 200), far below 0.3
    assert abs(x[1] - 0.3) < 1e-11 and abs(x[2] + 0.3) < 1e-11 and abs(x[0]) < 0.3 and abs(grad[0]) < 1e-10
    assert grad[1] < 0.0 < grad[2]
    assert list(held.at_hi) == [False, True, False] and list(held.at_lo) == [False, False, True]


def test_a_multiplier_wrong_by_rounding_keeps_its_row_and_a_wrong_one_lets_it_go(monkeypatch) -> None:
    """At a gradient of 1e6, a held bound whose multiplier is negative by 1e-8 (rounding there, far below
    DUAL_TOLERANCE of the scale) stays held: the guess is the answer at the first KKT solve. One negative
    by 1 (it pulls the row toward its bound) lets the row go: the optimum is then off the bound."""
    from mm_pin.qp import _active_set_solve, _Held

    H, g = np.eye(2), np.array([-1e6, 0.5])
    C, lo = np.eye(2), np.array([-1e9, -1.0])
    none = (np.zeros((0, 2)), np.zeros(0))
    guess = _Held(np.zeros(2, bool), np.array([True, False]))
    calls = _counting_kkt(monkeypatch)
    hi = np.array([1e6 + 1e-8, 1.0])  # the unconstrained x0 = 1e6 is just inside
    assert 0.0 < hi[0] - 1e6 < 1e-7
    found = _active_set_solve(H, g, *none, C, lo, hi, guess)
    assert found is not None and calls[0] == 1
    x, held = found
    assert x[0] == hi[0] and x[1] == -0.5 and list(held.at_hi) == [True, False]
    calls[0] = 0
    hi[0] = 1e6 + 1.0
    found = _active_set_solve(H, g, *none, C, lo, hi, guess)
    assert found is not None and calls[0] == 2
    x, held = found
    assert x[0] == 1e6 and held.m == 0


def test_a_position_range_given_for_a_wheel_does_not_bound_it(robot: MobileManipulator) -> None:
    """The wheels turn freely: a Limits built with a position range for them (which ``limits_of`` and
    ``with_values`` never give) bounds neither their accelerations, even with the wheel angles far
    beyond it, nor anything else; the arm's ranges still act."""
    import dataclasses

    base = limits_of(robot, "none").with_values(**{j: {"lower": -0.5, "upper": 0.5, "acceleration": 2.0}
                                                   for j in robot.arm_joints})
    wheeled = dataclasses.replace(base, lower=np.concatenate(([-0.1, -0.1], base.lower[2:])),
                                  upper=np.concatenate(([0.1, 0.1], base.upper[2:])))
    coords = np.array([0.0, 0.0, 0.0, 3.0, -3.0, 0.45, -0.45])  # wheels past the "range", the arm near its ends
    zeta = np.array([2.0, -2.0, 0.8, -0.8])
    free = LimitAwareController(robot, limits=base, period=0.01)
    given = LimitAwareController(robot, limits=wheeled, period=0.01)
    lo_free, hi_free = free.acceleration_bounds(coords, zeta)
    lo, hi = given.acceleration_bounds(coords, zeta)
    assert np.array_equal(lo, lo_free) and np.array_equal(hi, hi_free)
    assert np.all(np.isinf(lo[:2])) and np.all(np.isinf(hi[:2]))
    assert np.all(np.isfinite(lo[2:])) and np.all(np.isfinite(hi[2:]))


def _geared(robot: MobileManipulator) -> MobileManipulator:
    """The robot with an invertible input matrix other than the identity (a gear ratio per input,
    plant ``P zeta_dot = xi + Q tau + D w``): no preset has one."""
    import copy

    geared = copy.copy(robot)
    geared.Q = np.diag([2.0, 0.5, 1.5, 3.0])
    geared.Q_is_identity = False
    return geared


def test_the_qp_solves_for_the_actuator_torques_of_an_input_matrix_other_than_the_identity() -> None:
    """With ``Q`` not the identity the QP's ``tau`` are the actuators' torques: with no bound (solved,
    not short-cut) ``Q tau`` is the ungeared law's force and the accelerations are its own; with effort
    limits that bind, each ``|tau|`` stays within its limit (the limit is on ``tau``, not on ``Q tau``) and
    the step's accelerations are what the plant makes of those torques."""
    robot, task, _, start = _case("paper")
    geared = _geared(robot)
    rng = np.random.default_rng(11)
    states = []
    for _ in range(6):
        coords = np.array(start) + rng.normal(0.0, 0.1, robot.n_coordinates)
        zeta, w = rng.normal(0.0, 0.5, robot.nzeta), rng.normal(0.0, 50.0, robot.n_disturbance)
        q = geared.configuration(*coords)
        states.append((coords, zeta, w, geared.reduced_dynamics(q, zeta), geared.outputs(q, zeta)))
    assert np.array_equal(states[0][3].Q, geared.Q)
    plain = DecouplingController(robot, task)
    free = LimitAwareController(geared, task, limits="none", always_solve=True)
    plain.reset(np.array(start))
    free.reset(np.array(start))
    peak = np.zeros(robot.nzeta)
    for s in states:
        a, b = plain.step(0.3, *s), free.step(0.3, *s)
        assert free.last["solver"] == "qp"
        assert np.max(np.abs(geared.Q @ b.tau - a.tau)) <= 1e-9 * np.max(np.abs(a.tau))
        assert np.max(np.abs(b.zeta_dot - a.zeta_dot)) <= 1e-9 * max(1.0, np.max(np.abs(a.zeta_dot)))
        peak = np.maximum(peak, np.abs(b.tau))
    limit = 0.6 * peak  # each actuator's limit below its largest unbounded torque: a bound acts
    bounded = LimitAwareController(geared, task, limits=limits_of(robot, "none").with_effort(limit))
    bounded.reset(np.array(start))
    active = 0
    for coords, zeta, w, rd, out in states:
        step = bounded.step(0.3, coords, zeta, w, rd, out)
        assert np.all(np.abs(step.tau) <= limit * (1.0 + 1e-9))
        force = rd.xi + rd.Q @ step.tau + rd.D @ w
        assert np.max(np.abs(rd.P @ step.zeta_dot - force)) <= 1e-8 * max(1.0, float(np.max(np.abs(force))))
        active += int(bounded.last["tau_active"].any())
    assert active >= 3


def test_the_unconstrained_optimum_past_a_bound_by_at_most_the_tolerance_is_taken_as_it_is(monkeypatch) -> None:
    """From the guess "no row held", an optimum past a bound by up to PRIMAL_TOLERANCE (of max(1, |C x|)),
    on either side, is the answer with no row held; past it by twice that, each broken row joins at the
    bound it breaks (the first correction is right: two KKT solves in all) and the answer sits on it."""
    from mm_pin.qp import PRIMAL_TOLERANCE, _active_set_solve, _Held

    H, g = np.eye(2), np.zeros(2)  # the unconstrained optimum is x = 0
    none = (np.zeros((0, 2)), np.zeros(0))
    C = np.eye(2)
    for past in (0.5, 1.0):
        for lo, hi in ((np.array([past * PRIMAL_TOLERANCE, -1.0]), np.array([1.0, 1.0])),
                       (np.array([-1.0, -1.0]), np.array([1.0, -past * PRIMAL_TOLERANCE]))):
            found = _active_set_solve(H, g, *none, C, lo, hi, _Held.none(2))
            assert found is not None
            x, held = found
            assert held.m == 0 and list(x) == [0.0, 0.0], (past, lo, hi)
    lo, hi = np.array([2.0 * PRIMAL_TOLERANCE, -1.0]), np.array([1.0, -2.0 * PRIMAL_TOLERANCE])
    calls = _counting_kkt(monkeypatch)
    found = _active_set_solve(H, g, *none, C, lo, hi, _Held.none(2))
    assert found is not None and calls[0] == 2
    x, held = found
    assert list(held.at_lo) == [True, False] and list(held.at_hi) == [False, True]
    assert x[0] == lo[0] and x[1] == hi[1]


@pytest.mark.parametrize("bound", ["lower", "upper"])
def test_the_dual_tolerance_is_the_same_at_a_lower_and_an_upper_bound(bound) -> None:
    """``min 1/2 x^2 + g x`` with ``x`` held at a bound at 0: the held row's multiplier is ``g`` pulling
    the row toward the bound by ``|g|``. Pulling by 3/4 of DUAL_TOLERANCE (scale 1) keeps the row held
    (x = 0 on the bound); by 3/2 of it the row leaves (x = -g, off it). Both bounds use the same band:
    a sign, or a factor on one side's multipliers, shows as one bound keeping or freeing the wrong row."""
    from mm_pin.qp import DUAL_TOLERANCE, _active_set_solve, _Held

    at_lo = bound == "lower"
    C, lo, hi = np.eye(1), np.array([0.0 if at_lo else -1.0]), np.array([1.0 if at_lo else 0.0])
    none = (np.zeros((0, 1)), np.zeros(0))
    guess = _Held(np.array([at_lo]), np.array([not at_lo]))
    pull = -1.0 if at_lo else 1.0  # the sign of g whose unconstrained optimum -g is inside the box
    for fraction, kept in ((0.75, True), (1.5, False)):
        g = np.array([pull * fraction * DUAL_TOLERANCE])
        found = _active_set_solve(np.eye(1), g, *none, C, lo, hi, guess)
        assert found is not None
        x, held = found
        assert held.m == (1 if kept else 0) and bool(held.at_lo[0]) == (kept and at_lo)
        assert x[0] == (0.0 if kept else -g[0])
    found = _active_set_solve(np.eye(1), np.array([-pull]), *none, C, lo, hi, guess)  # a bound that binds
    assert found is not None and found[1].m == 1 and found[0][0] == 0.0


def test_a_kkt_solve_holds_each_row_at_its_own_bound_with_its_own_multiplier() -> None:
    """Row 0 held at its lower bound 0.2 and row 1 at its upper bound -0.3 of ``min 1/2 |x|^2 + g x``
    (``g = (1, -1)``: both pushed out of the box): the solve puts each coordinate on its own bound, the
    multipliers in ``held.index`` order balance the gradient there (``H x + g + C_w^T mu = 0``)."""
    from mm_pin.qp import _active_set_solve, _Held, _kkt

    H, g, C = np.eye(2), np.array([1.0, -1.0]), np.eye(2)
    lo, hi = np.array([0.2, -1.0]), np.array([1.0, -0.3])
    none = (np.zeros((0, 2)), np.zeros(0))
    held = _Held(np.array([True, False]), np.array([False, True]))
    x, mu = _kkt(H, g, *none, C, lo, hi, held)
    # the KKT matrix is of identity blocks (condition number about 3): a few ulp of 0.3 at most
    assert x is not None and np.allclose(x, [0.2, -0.3], rtol=0, atol=1e-15)
    assert np.allclose(H @ x + g + C[held.index].T @ mu, 0.0, rtol=0, atol=1e-15)
    found = _active_set_solve(H, g, *none, C, lo, hi, held)
    assert found is not None and np.allclose(found[0], [0.2, -0.3], rtol=0, atol=1e-15) and found[1].m == 2
