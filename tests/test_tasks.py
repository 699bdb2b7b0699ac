"""Tasks as objects: their Jacobians and drifts against finite differences along the constrained
motion, the paper's outputs as tasks, and the decoupling property of other task stacks."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import lifted_tiago

from mm_pin import InputError, MobileManipulator
from mm_pin.disturbance import Pulse
from mm_pin.dynamics import evaluate
from mm_pin.qp import LimitAwareController
from mm_pin.simulate import simulate
from mm_pin.tasks import (
    EndPointInPlatformTask,
    EndPointWorldTask,
    FrameOrientationTask,
    HeadingTask,
    PlatformPointTask,
    TaskContext,
)
from mm_pin.trajectory import Circle, FunctionTrajectory, Line

EPS = 1e-6  # [s] finite-difference step along the motion


def _context(robot: MobileManipulator, coords: np.ndarray, zeta: np.ndarray, t: float = 0.4) -> TaskContext:
    q = robot.configuration_from_coordinates(coords)
    _, out = evaluate(robot, q, zeta)
    return TaskContext(robot, t, coords, zeta, q, out)


def _advance(robot: MobileManipulator, coords: np.ndarray, zeta: np.ndarray, h: float) -> np.ndarray:
    """Coordinates after ``h`` [s] at constant ``zeta`` (second order: the heading turns meanwhile)."""
    mid = coords + 0.5 * h * robot.coordinate_rates(coords, zeta)
    return coords + h * robot.coordinate_rates(mid, zeta)


def _value(task, robot, coords, zeta):
    rows = task.compute(_context(robot, coords, zeta))
    return rows


@pytest.fixture(scope="module")
def tiago() -> MobileManipulator:
    return MobileManipulator.example("tiago")


def _state(robot: MobileManipulator, seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    coords = np.array(robot.home, dtype=float) + rng.normal(0.0, 0.05, robot.n_coordinates)
    return coords, rng.normal(0.0, 0.5, robot.nzeta)


@pytest.mark.parametrize("make", [
    lambda r: EndPointWorldTask(Line((0.5, 0.0, 0.8), (0.1, 0.0, 0.0)), dim=3),
    lambda r: EndPointWorldTask(Line((0.5, 0.0), (0.1, 0.0)), dim=2),
    lambda r: PlatformPointTask(Line((0.5, 0.0, 0.8), (0.1, 0.0, 0.0))),
    lambda r: HeadingTask(0.3),
])
def test_position_task_jacobian_is_the_rate_of_its_value(tiago: MobileManipulator, make) -> None:
    """A position task's J zeta equals the finite-difference rate of its value y along the constrained
    motion, and its drift the rate of J zeta at constant zeta (J zeta_dot + drift = ydd)."""
    task = make(tiago)
    task.check(tiago)
    coords, zeta = _state(tiago)
    rows = _value(task, tiago, coords, zeta)
    ahead = _value(task, tiago, _advance(tiago, coords, zeta, EPS), zeta)
    behind = _value(task, tiago, _advance(tiago, coords, zeta, -EPS), zeta)
    rate = (ahead.y - behind.y) / (2 * EPS)
    assert np.max(np.abs(rows.A @ zeta - rate)) < 1e-6
    acc = (ahead.A @ zeta - behind.A @ zeta) / (2 * EPS)  # d(J zeta)/dt at constant zeta: the drift
    drift = _pd_target(task, rows) - rows.b  # b = ydd* - drift
    assert np.max(np.abs(drift - acc)) < 1e-5


def _pd_target(task, rows) -> np.ndarray:
    """``ydd* = ydd_d - Kv edot - Kp e`` of a task with a Line/constant target (ydd_d = 0 here)."""
    return -task.kv * rows.edot - task.kp * rows.e


@pytest.mark.parametrize("in_platform", [False, True])
def test_orientation_task_jacobian_is_the_angular_velocity(tiago: MobileManipulator, in_platform: bool) -> None:
    """A frame-orientation task's J zeta is the frame's angular velocity (in the world, or relative to
    the platform in its frame), from finite differences of the rotation: log3(R(t+h) R(t-h)^T) / 2h."""
    task = FrameOrientationTask(in_platform=in_platform)
    task.check(tiago)
    coords, zeta = _state(tiago)

    def rotation(c: np.ndarray) -> np.ndarray:
        return pin.exp3(_value(task, tiago, c, zeta).y)

    rows = _value(task, tiago, coords, zeta)
    Ra, Rb = rotation(_advance(tiago, coords, zeta, EPS)), rotation(_advance(tiago, coords, zeta, -EPS))
    omega = pin.log3(Ra @ Rb.T) / (2 * EPS)
    assert np.max(np.abs(rows.A @ zeta - omega)) < 1e-6
    ahead = _value(task, tiago, _advance(tiago, coords, zeta, EPS), zeta)
    behind = _value(task, tiago, _advance(tiago, coords, zeta, -EPS), zeta)
    acc = (ahead.A @ zeta - behind.A @ zeta) / (2 * EPS)
    drift = _pd_target(task, rows) - rows.b
    assert np.max(np.abs(drift - acc)) < 1e-5


@pytest.mark.parametrize("name, trajectory", [
    ("paper", Line()),
    ("paper", Circle((0.4, 0.3), 0.5, 0.8, 0.3)),  # unequal velocity components, an acceleration
    ("tiago", Line((0.9, 0.1, 0.7), (0.3, -0.2, 0.15))),  # the height row: p_d's z rises
    ("tiago", Circle((0.8, 0.2, 0.75), 0.4, -0.6, 1.0)),
    ("tiago-lifted", Line((0.9, 0.1, 0.45), (0.3, -0.2, 0.15))),  # P0 0.25 m below the root frame
])
def test_paper_outputs_are_the_two_tasks(name: str, trajectory, tmp_path) -> None:
    """The platform-point and end-point-in-platform tasks give eq. (8)'s y, y_d and e (the height
    above P0 for a spatial arm), and with the platform rows met their arm rows are eq. (13)'s (the
    closed-form law's zeta_dot solves them), for trajectories whose velocity and acceleration
    components all differ."""
    from mm_pin.control import DecouplingController

    robot = lifted_tiago(tmp_path) if name == "tiago-lifted" else MobileManipulator.from_name(name)
    coords, zeta = (np.array([0.1, -0.1, 0.2, 0.0, 0.0, 0.8, -0.4]), np.array([0.5, 0.2, -0.3, 0.4])) \
        if name == "paper" else _state(robot)
    ctx = _context(robot, coords, zeta, t=0.7)
    law = DecouplingController(robot, trajectory).step(0.7, coords, zeta, np.zeros(robot.n_disturbance), *evaluate(
        robot, robot.configuration_from_coordinates(coords), zeta))
    k = robot.n_end
    rows = [PlatformPointTask(trajectory), EndPointInPlatformTask(trajectory, dim=k)]
    computed = [r.compute(ctx) for r in rows]
    np.testing.assert_allclose(np.concatenate([c.y for c in computed]), law.y, atol=1e-14)
    np.testing.assert_allclose(np.concatenate([c.yd for c in computed]), law.yd, atol=1e-14)
    np.testing.assert_allclose(np.concatenate([c.e for c in computed]), law.e, atol=1e-14)
    np.testing.assert_allclose(np.concatenate([c.edot for c in computed]), law.edot, atol=1e-13)
    for c in computed:
        assert np.max(np.abs(c.A @ law.zeta_dot - c.b)) < 1e-10
    if k == 3:  # the height row: the end point's height above P0 follows p_d's
        assert computed[1].yd[2] == pytest.approx(trajectory(0.7)[0][2] - robot.p0_height, abs=1e-14)


@pytest.mark.parametrize("trajectory", [Line((0.6, 0.0), (0.5, 0.5)), Circle(),
                                        Line((0.2, 0.1, 0.9), (0.1, -0.2, 0.3))])
def test_tasks_sharing_a_trajectory_read_it_once_per_instant(trajectory) -> None:
    """Both paper tasks follow one ``p_d``: a context evaluates it once for them, and their rows are
    the same whether it is given as its own type or as a user function of the same numbers."""
    robot = MobileManipulator.paper() if len(trajectory(0.0)[0]) == 2 else MobileManipulator.example("tiago")
    coords, zeta = _state(robot)
    calls: list[float] = []

    def user(t: float):
        calls.append(t)
        return trajectory(t)

    ctx = _context(robot, coords, zeta, t=0.7)
    k = robot.n_end
    own = [PlatformPointTask(trajectory, kp=[9.0, 16.0], kv=[6.0, 8.0]),
           EndPointInPlatformTask(trajectory, kp=np.arange(1.0, k + 1), kv=np.arange(2.0, k + 2), dim=k)]
    wrapped = FunctionTrajectory(user)
    through = [PlatformPointTask(wrapped, kp=[9.0, 16.0], kv=[6.0, 8.0]),
               EndPointInPlatformTask(wrapped, kp=np.arange(1.0, k + 1), kv=np.arange(2.0, k + 2), dim=k)]
    mine = [task.compute(ctx) for task in own]
    theirs = [task.compute(ctx) for task in through]
    assert calls == [0.7]
    for a, b in zip(mine, theirs, strict=True):
        for field in a._fields:
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    p, v, acc = trajectory(0.7)
    np.testing.assert_array_equal(mine[0].yd, p[:2])
    # the platform rows are the PD law on P_r, written with NumPy arrays; the end point's error is y - y_d
    out, plat, end = ctx.out, mine[0], mine[1]
    edot = out.Phi[:2] @ zeta - v[:2]
    np.testing.assert_allclose(plat.edot, edot, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(plat.b, acc[:2] - own[0].kv * edot - own[0].kp * (out.y[:2] - p[:2])
                               - out.Phidot_zeta[:2], rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(end.e, out.y[2 : 2 + k] - end.yd, rtol=1e-13, atol=1e-14)
    np.testing.assert_array_equal(end.A[:, 2:], out.Phi[2 : 2 + k, 2:])
    if isinstance(trajectory, Line):
        assert [list(x) for x in trajectory.lists(0.7)] == [x.tolist() for x in trajectory(0.7)]


@pytest.mark.parametrize("name", ["paper", "tiago"])
def test_world_end_point_task_decouples_the_push(name: str) -> None:
    """The end point held on a line in the world (with the heading, or with its orientation for the
    spatial arm) under a push: the whole state, and so the task, is identical with and without it
    (limits off: nothing active), to the integration tolerance."""
    robot = MobileManipulator.from_name(name)
    home = np.array(robot.home, dtype=float)
    q = robot.configuration_from_coordinates(home)
    pin.framesForwardKinematics(robot.model, robot.data, q)
    p = robot.data.oMf[robot.frame_end].translation
    if robot.n_end == 2:
        tasks = [EndPointWorldTask(Line((p[0], p[1]), (0.2, 0.1)), dim=2), HeadingTask(0.0)]
        push = Pulse((40.0, 20.0, 20.0, -20.0), 0.5, 1.0)
    else:
        tasks = [EndPointWorldTask(Line(tuple(p), (0.2, 0.1, 0.0)), dim=3), FrameOrientationTask()]
        push = Pulse((40.0, 20.0, 10.0, -10.0, 5.0), 0.5, 1.0)
    runs = []
    for w in (push, None):
        ctrl = LimitAwareController(robot, limits="none", tasks=tasks, always_solve=True)
        runs.append(simulate(robot, ctrl, disturbance=w, duration=1.5))
        assert runs[-1].completed, runs[-1].message
    assert runs[0].state_decoupling_residual(runs[1]) < 1e-8
    # the task is tracked: the end point ends on the line
    end = runs[0].coords[-1]
    q_end = robot.configuration_from_coordinates(end)
    pin.framesForwardKinematics(robot.model, robot.data, q_end)
    target = tasks[0].trajectory(1.5)[0]
    assert np.linalg.norm(robot.data.oMf[robot.frame_end].translation[: robot.n_end] - target) < 0.05


def test_tasks_check_the_robot(robot: MobileManipulator) -> None:
    """A task that does not fit the robot is refused when the controller is built, naming it."""
    with pytest.raises(InputError, match="end_point_in_platform"):
        LimitAwareController(robot, tasks=[EndPointInPlatformTask(dim=3)])
    with pytest.raises(InputError, match="2 or 3"):
        EndPointWorldTask(dim=4)
    with pytest.raises(InputError, match="rotation"):
        FrameOrientationTask(target=np.ones((3, 3)))


def test_orientation_in_platform_task_decouples_the_push() -> None:
    """TIAGo with orientation outputs: the QP's default stack (P_r, the end point in the platform frame and
    the end frame's orientation relative to the platform), solved with limits off, keeps the pushed and the
    unpushed runs identical (whole state, to the integration tolerance) and equal to the closed-form law's run."""
    from mm_pin.control import DecouplingController
    from mm_pin.scenario import scenario_for

    robot = MobileManipulator.example("tiago", orientation=True)
    sc = scenario_for(robot)
    task, push = Line(sc.line_start, sc.line_velocity), Pulse(sc.force, 0.3, 0.8)
    runs = []
    for w in (push, None):
        ctrl = LimitAwareController(robot, task, limits="none", always_solve=True)
        assert any(t.name == "orientation_in_platform" for t in ctrl.tasks)
        runs.append(simulate(robot, ctrl, disturbance=w, initial_coordinates=sc.initial_coordinates, duration=1.0))
        assert runs[-1].completed, runs[-1].message
    assert runs[0].state_decoupling_residual(runs[1]) < 1e-8
    closed = simulate(robot, DecouplingController(robot, task), disturbance=push,
                      initial_coordinates=sc.initial_coordinates, duration=1.0)
    assert runs[0].state_decoupling_residual(closed) < 1e-8


def test_task_defaults_are_the_laws_gains_and_planar_rows() -> None:
    """Every task's default gains are the closed-form law's (kp 25, kv 10); the world end point has 2
    rows, the frame orientation is in the world, and the heading holds 0."""
    from mm_pin.control import DecouplingController
    from mm_pin.tasks import OrientationInPlatformTask

    law = DecouplingController(MobileManipulator.paper())
    for task in (PlatformPointTask(), EndPointInPlatformTask(), OrientationInPlatformTask(), EndPointWorldTask(),
                 FrameOrientationTask(), HeadingTask()):
        described = task.describe()
        assert described["task"] == task.name
        assert described["kp"] == [law.kp[0]] * task.dim == [25.0] * task.dim, described
        assert described["kv"] == [law.kv[0]] * task.dim == [10.0] * task.dim, described
    assert EndPointWorldTask().dim == 2 and EndPointInPlatformTask().dim == 2
    assert FrameOrientationTask().in_platform is False
    assert HeadingTask().heading(3.0) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("kind", ["end_point_world", "frame_orientation"])
def test_tasks_follow_the_frame_they_name(tiago: MobileManipulator, kind: str) -> None:
    """A task given a frame by name reads that frame's placement (found at first compute when not
    checked), not the end frame's; an unknown name is an error naming it."""
    from mm_pin.errors import NameNotFound

    coords, zeta = _state(tiago)
    ctx = _context(tiago, coords, zeta)
    name = "arm_4_link"
    data = tiago.model.createData()
    pin.framesForwardKinematics(tiago.model, data, ctx.q)
    placement = data.oMf[tiago.model.getFrameId(name)]
    if kind == "end_point_world":
        line = Line((0.5, 0.0, 0.8), (0.1, 0.0, 0.0))
        named, default = EndPointWorldTask(line, dim=3, frame=name), EndPointWorldTask(line, dim=3)
        expected = placement.translation
    else:
        named, default = FrameOrientationTask(frame=name), FrameOrientationTask()
        expected = pin.log3(placement.rotation)
    rows = named.compute(ctx)  # no check() first
    np.testing.assert_allclose(rows.y, expected, atol=1e-12)
    assert np.max(np.abs(default.compute(ctx).y - expected)) > 1e-3
    with pytest.raises(NameNotFound, match="no_such_link"):
        EndPointWorldTask(frame="no_such_link").check(tiago)


def test_frame_orientation_holds_its_target_or_the_orientation_at_reset(tiago: MobileManipulator) -> None:
    """Without a target the task holds the frame's orientation at reset (relative to the platform, with
    the heading of those coordinates, when ``in_platform``); a given target stays through reset, and the
    task's error is log3(R R_d^T) against it."""
    coords, zeta = _state(tiago)
    ctx = _context(tiago, coords, zeta)
    data = tiago.model.createData()
    pin.framesForwardKinematics(tiago.model, data, ctx.q)
    R = data.oMf[tiago.frame_end].rotation
    c, s = np.cos(coords[2]), np.sin(coords[2])
    Rv = np.array(((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0)))
    for in_platform, held in ((False, R), (True, Rv.T @ R)):
        task = FrameOrientationTask(in_platform=in_platform)
        task.reset(tiago, coords)
        np.testing.assert_allclose(task.target, held, atol=1e-12)
        rows = task.compute(ctx)
        np.testing.assert_allclose(rows.e, 0.0, atol=1e-12)
        np.testing.assert_allclose(rows.yd, pin.log3(held), atol=1e-12)
    turn = pin.exp3(np.array([0.0, 0.0, 0.2]))
    task = FrameOrientationTask(target=R @ turn)
    task.reset(tiago, coords)  # a given target is kept
    np.testing.assert_allclose(task.target, R @ turn, atol=1e-14)
    np.testing.assert_allclose(task.compute(ctx).e, pin.log3(R @ (R @ turn).T), atol=1e-12)


def test_orientation_in_platform_task_with_a_target() -> None:
    """The relative-orientation task's error is log3(R_rel R_d^T) against a given target (the robot's
    home orientation when none is given), its desired value the target's rotation vector."""
    from mm_pin.tasks import OrientationInPlatformTask

    robot = MobileManipulator.example("tiago", orientation=True)
    coords, zeta = _state(robot)
    ctx = _context(robot, coords, zeta)
    R_rel = robot.orientation_reference @ pin.exp3(ctx.out.y[5:8])
    R_d = R_rel @ pin.exp3(np.array([0.1, -0.2, 0.05]))
    rows = OrientationInPlatformTask(target=R_d).compute(ctx)
    np.testing.assert_allclose(rows.e, pin.log3(R_rel @ R_d.T), atol=1e-12)
    np.testing.assert_allclose(rows.yd, pin.log3(robot.orientation_reference.T @ R_d), atol=1e-12)
    np.testing.assert_array_equal(rows.y, ctx.out.y[5:8])
    # velocity-level PD rows: omega_rel = Phi[5:8] zeta, b = -kv omega - kp e - drift
    task = OrientationInPlatformTask(target=R_d, kp=[4.0, 9.0, 16.0], kv=[2.0, 3.0, 5.0])
    rows = task.compute(ctx)
    omega = ctx.out.Phi[5:8] @ zeta
    np.testing.assert_allclose(rows.edot, omega, atol=1e-14)
    np.testing.assert_allclose(rows.b, -task.kv * omega - task.kp * rows.e - ctx.out.Phidot_zeta[5:8], atol=1e-12)
    np.testing.assert_array_equal(rows.A, ctx.out.Phi[5:8])
    home = OrientationInPlatformTask().compute(ctx)
    np.testing.assert_allclose(home.e, pin.log3(R_rel @ robot.orientation_reference.T), atol=1e-12)
    with pytest.raises(InputError, match="orientation"):
        OrientationInPlatformTask().check(MobileManipulator.example("tiago"))


def test_heading_task_follows_a_function_of_time(tiago: MobileManipulator) -> None:
    """A heading given as a function of time is read at the context's time: error phi - phi_d, rate
    c (zeta_r - zeta_l) - phidot_d."""
    coords, zeta = _state(tiago)
    ctx = _context(tiago, coords, zeta, t=0.4)
    task = HeadingTask(lambda t: (0.5 * t, 0.5, 0.0), kp=4.0, kv=3.0)
    rows = task.compute(ctx)
    np.testing.assert_allclose(rows.e, [coords[2] - 0.2], atol=1e-14)
    np.testing.assert_allclose(rows.edot, [tiago.c * (zeta[0] - zeta[1]) - 0.5], atol=1e-14)
    np.testing.assert_allclose(rows.b, -3.0 * rows.edot - 4.0 * rows.e, atol=1e-14)
    np.testing.assert_allclose(rows.yd, [0.2], atol=1e-15)


def test_posture_target_is_the_arm_pd_law_and_zero_for_the_wheels(tiago: MobileManipulator) -> None:
    """``u_posture = [0, 0, Kp (q_post - q) - Kv zeta_arm]``: with no posture given it holds the joints
    where they are (only the damping acts). Its default gains are the law's posture gains (4, 4), and
    its rows ``zeta_dot_arm = u_posture[2:]`` on the arm's columns."""
    from mm_pin.control import DecouplingController
    from mm_pin.tasks import PostureTask

    law = DecouplingController(tiago, Line((0.9, 0.1, 0.7), (0.3, -0.2, 0.15)))
    default = PostureTask(tiago.n_arm)
    assert default.kp.tolist() == law.posture_kp.tolist() == [4.0] * tiago.n_arm
    assert default.kv.tolist() == law.posture_kv.tolist() == [4.0] * tiago.n_arm
    with pytest.raises(InputError, match=r"\bposture\b"):
        PostureTask(tiago.n_arm, [0.1, 0.2])

    coords, zeta = _state(tiago)
    n_arm = tiago.n_arm
    held = PostureTask(n_arm, None, kp=4.0, kv=3.0).target(coords, zeta)
    np.testing.assert_array_equal(held[:2], 0.0)
    np.testing.assert_allclose(held[2:], -3.0 * zeta[2:], atol=1e-15)
    posture = coords[5:] + np.linspace(-0.2, 0.3, n_arm)
    pulled = PostureTask(n_arm, posture, kp=4.0, kv=3.0).target(coords, zeta)
    np.testing.assert_allclose(pulled[2:], 4.0 * (posture - coords[5:]) - 3.0 * zeta[2:], atol=1e-14)
    rows = PostureTask(n_arm, posture, kp=4.0, kv=3.0).compute(_context(tiago, coords, zeta))
    np.testing.assert_array_equal(rows.A, np.hstack((np.zeros((n_arm, 2)), np.eye(n_arm))))
    np.testing.assert_allclose(rows.b, pulled[2:], atol=1e-15)
    np.testing.assert_array_equal(rows.y, coords[5:])
    np.testing.assert_array_equal(rows.yd, posture)
    np.testing.assert_allclose(rows.e, coords[5:] - posture, atol=1e-15)
    np.testing.assert_array_equal(rows.edot, zeta[2:])
    still = PostureTask(n_arm, None, kp=4.0, kv=3.0).compute(_context(tiago, coords, zeta))  # held where it is
    np.testing.assert_array_equal(still.yd, coords[5:])
    np.testing.assert_array_equal(still.e, np.zeros(n_arm))


@pytest.mark.parametrize("make, words", [
    (lambda: FrameOrientationTask(target=np.eye(2)), r"\btarget\b"),
    (lambda: FrameOrientationTask(target=2.0 * np.eye(3)), r"\btarget\b"),
    (lambda: __import__("mm_pin.tasks").tasks.OrientationInPlatformTask(target=np.ones((3, 3))), r"\btarget\b"),
    (lambda: HeadingTask("north"), r"\bheading\b"),
    (lambda: HeadingTask(float("nan")), r"\bheading\b"),
    (lambda: EndPointWorldTask(dim=4), "dim"),
    (lambda: PlatformPointTask(kp=-1.0), "platform_point kp"),
    (lambda: EndPointInPlatformTask(kv=[1.0, 2.0, 3.0]), "end_point_in_platform kv"),
])
def test_bad_task_arguments_name_themselves(make, words: str) -> None:
    """A task's bad argument is an InputError naming it."""
    with pytest.raises(InputError, match=words):
        make()


def test_paper_tasks_take_the_laws_gains_per_row_and_the_orientation_target() -> None:
    """``paper_tasks`` splits the law's per-output gains among its tasks (P_r's two rows, the end
    point's, the orientation's) and hands the orientation target to the orientation task."""
    from mm_pin.tasks import OrientationInPlatformTask, paper_tasks

    robot = MobileManipulator.example("tiago", orientation=True)
    kp, kv = np.arange(1.0, 9.0), np.arange(11.0, 19.0)
    target = pin.exp3(np.array([0.1, 0.2, -0.3]))
    tasks = paper_tasks(robot, Line((0.9, 0.1, 0.7), (0.3, -0.2, 0.15)), kp, kv, target)
    assert [type(t) for t in tasks] == [PlatformPointTask, EndPointInPlatformTask, OrientationInPlatformTask]
    assert [t.kp.tolist() for t in tasks] == [kp[:2].tolist(), kp[2:5].tolist(), kp[5:].tolist()]
    assert [t.kv.tolist() for t in tasks] == [kv[:2].tolist(), kv[2:5].tolist(), kv[5:].tolist()]
    np.testing.assert_array_equal(tasks[2].target, target)
