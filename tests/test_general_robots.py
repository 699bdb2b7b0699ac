"""Any differential-drive mobile manipulator: the paper's robot, TIAGo and the Panda on the platform.

Each property of the method is checked on three robots that differ in every way that
matters: the paper's planar 2R arm (4 outputs, no gravity work), TIAGo (a prismatic torso
lift and a 7-joint arm: 8 arm joints for 3 end-point rows, head locked, gravity) and a
Panda on the paper's platform (7 joints, fingers locked, composed with ``pin.appendModel``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest

from mm_pin import MobileManipulator
from mm_pin.control import DecouplingController
from mm_pin.disturbance import Pulse
from mm_pin.scenario import scenario_for, simulation_one
from mm_pin.simulate import simulate
from mm_pin.trajectory import Line

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
ROBOTS = ("paper", "tiago", "panda-on-platform")


@pytest.fixture(scope="module", params=ROBOTS)
def general(request: pytest.FixtureRequest) -> MobileManipulator:
    """The paper's robot, TIAGo and the Panda on the paper's platform."""
    return MobileManipulator.from_name(request.param)


def _states(robot: MobileManipulator, n: int, seed: int):
    """Random states around the robot's home posture: ``(coords, q, zeta)``."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        coords = np.array(robot.home, dtype=float)
        coords[:3] += rng.uniform(-1.0, 1.0, 3)
        coords[3:5] = rng.uniform(-np.pi, np.pi, 2)
        coords[5:] += rng.uniform(-0.3, 0.3, robot.n_arm) * np.where(robot.prismatic, 0.1, 1.0)
        yield coords, robot.configuration_from_coordinates(coords), rng.normal(scale=1.0, size=robot.nzeta)


def test_S_spans_the_null_space_of_A(general):
    """``A S = 0``, ``S`` has full column rank ``nv - 3``, and ``Q`` is the identity."""
    assert np.abs(general.A @ general.S).max() < 1e-15
    assert np.linalg.matrix_rank(general.S) == general.nzeta == general.nv - 3
    assert np.array_equal(general.Q, np.eye(general.nzeta))


def test_no_wheel_slip_along_S(general):
    """Along ``v = S zeta`` the wheels' contact points are at rest and P0 does not slip sideways,
    read from Pinocchio's own frame velocities."""
    m, d = general.model, general.model.createData()
    for _, q, zeta in _states(general, 10, seed=1):
        pin.forwardKinematics(m, d, q, general.lift(zeta))
        pin.updateFramePlacements(m, d)
        v_p0 = pin.getFrameVelocity(m, d, general.frame_p0, LWA).linear
        assert abs(d.oMf[general.frame_p0].rotation[:, 1] @ v_p0) < 1e-12
        for jid in general.joint_ids[:2]:
            R = d.oMi[jid].rotation
            v_contact = R @ d.v[jid].linear + np.cross(R @ d.v[jid].angular, [0.0, 0.0, -general.r])
            assert np.linalg.norm(v_contact) < 1e-12


def test_P_is_symmetric_positive_definite(general):
    """``P = S^T M S`` is symmetric positive definite and ``1/2 zeta^T P zeta`` is Pinocchio's kinetic energy."""
    data = general.model.createData()
    for _, q, zeta in _states(general, 10, seed=2):
        P = general.reduced_dynamics(q, zeta).P
        assert np.abs(P - P.T).max() <= 1e-14 * np.abs(P).max()
        assert np.linalg.eigvalsh(P).min() > 0
        ke = pin.computeKineticEnergy(general.model, data, q, general.lift(zeta))
        assert 0.5 * zeta @ P @ zeta == pytest.approx(ke, rel=1e-12)


def test_kkt_constrained_dynamics_agrees(general):
    """Pinocchio's KKT forward dynamics on all ``nv`` velocities (with ``A vdot = 0``) gives
    ``vdot = S zeta_dot`` of the reduced model, gravity and both forces included."""
    rng = np.random.default_rng(3)
    m, d = general.model, general.model.createData()
    k = general.n_end
    for _, q, zeta in _states(general, 8, seed=3):
        tau = rng.normal(scale=5.0, size=general.nzeta)
        w = rng.normal(scale=30.0, size=general.n_disturbance)
        zeta_dot = general.forward_dynamics(q, zeta, tau, w)
        v = general.lift(zeta)
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        forces = (pin.getFrameJacobian(m, d, general.frame_p0, LWA)[:2].T @ w[:2]
                  + pin.getFrameJacobian(m, d, general.frame_end, LWA)[:k].T @ w[2:])
        vdot = pin.forwardDynamics(m, d, q, v, general.B @ tau + forces, general.A, np.zeros(3), 0.0)
        scale = np.abs(vdot).max() + 1.0
        assert np.abs(vdot - general.S @ zeta_dot).max() <= 1e-9 * scale


def _central(f, h: float, order: int) -> np.ndarray:
    if order == 1:
        return (8 * (f(h) - f(-h)) - (f(2 * h) - f(-2 * h))) / (12 * h)
    return (-(f(2 * h) + f(-2 * h)) + 16 * (f(h) + f(-h)) - 30 * f(0.0)) / (12 * h * h)


def test_Phi_and_drift_are_derivatives_of_y(general):
    """``Phi zeta`` and ``Phidot zeta`` equal fourth-order central differences of ``y`` along the
    constrained motion ``q(s) = integrate(q, s S zeta)`` (constant ``zeta``, ``Sdot = 0``)."""
    for _, q, zeta in _states(general, 6, seed=4):
        v = general.lift(zeta)

        def y(s: float, q=q, v=v, zeta=zeta) -> np.ndarray:
            return general.outputs(pin.integrate(general.model, q, s * v), zeta).y

        out = general.outputs(q, zeta)
        assert np.abs(out.Phi @ zeta - _central(y, 1e-3, 1)).max() < 1e-8
        assert np.abs(out.Phidot_zeta - _central(y, 1e-3, 2)).max() < 1e-5
        # block diagonal: platform rows see the wheels only, arm rows the arm only
        assert np.abs(out.Phi[:2, 2:]).max() == 0.0 and np.abs(out.Phi[2:, :2]).max() == 0.0


@pytest.fixture(scope="module")
def runs(general):
    """The robot's Simulation-I-like scenario, 3 s: disturbed and undisturbed runs."""
    scenario = dataclasses.replace(scenario_for(general), duration=3.0)
    return general, scenario, simulation_one(general, scenario, cases=("disturbed", "undisturbed"))


def test_whole_state_is_decoupled(runs):
    """With the measured push compensated, the disturbed and undisturbed whole states (coordinates
    and ``zeta``) agree to 1e-8, while the torques differ during the push."""
    _, _, res = runs
    d, u = res["disturbed"], res["undisturbed"]
    assert d.completed and u.completed
    assert d.state_decoupling_residual(u) < 1e-8
    assert d.decoupling_residual(u) < 1e-8
    assert np.abs(d.tau - u.tau).max() > 1.0


def test_power_balance_with_gravity(runs):
    """Kinetic plus gravity's potential energy changes by the work of the torques and the push, to 1e-8 J."""
    robot, _, res = runs
    for r in res.values():
        assert r.power_balance_residual() < 1e-8
    if robot.preset is not None:  # gravity does work on a spatial arm
        assert np.ptp(res["disturbed"].potential) > 0.1


def _pd_solution(t: np.ndarray, e0: float, ed0: float, kp: float, kv: float) -> np.ndarray:
    disc = kv * kv - 4 * kp
    if abs(disc) < 1e-12:
        lam = -kv / 2
        return (e0 + (ed0 - lam * e0) * t) * np.exp(lam * t)
    l1, l2 = (-kv + math.sqrt(disc)) / 2, (-kv - math.sqrt(disc)) / 2
    a = (ed0 - l2 * e0) / (l1 - l2)
    return a * np.exp(l1 * t) + (e0 - a) * np.exp(l2 * t)


def test_errors_follow_the_pd_solution(runs):
    """Each output error equals the analytic solution of ``e'' + Kv e' + Kp e = 0`` to 1e-6 m,
    with ``e'(0) = -yd'(0)`` from the task line (the robot starts at rest with ``phi = 0``)."""
    robot, scenario, res = runs
    assert scenario.initial_coordinates[2] == 0.0
    v = np.asarray(scenario.line_velocity)
    ed0 = -np.concatenate((v[:2], v))[: robot.n_outputs]
    for case in ("disturbed", "undisturbed"):
        r = res[case]
        for k in range(robot.n_outputs):
            expected = _pd_solution(r.t, r.e[0, k], ed0[k], scenario.kp, scenario.kv)
            assert np.abs(r.e[:, k] - expected).max() < 1e-6, (case, k)


def test_null_space_motion_follows_the_posture_law():
    """TIAGo (8 arm joints, 3 rows): the plant's ``zeta_dot`` under the law meets the task,
    ``Phi zeta_dot = v - Phidot zeta``, and its null-space part is the posture PD's,
    ``N (zeta_dot - u_post) = 0`` with ``N = I - Phi# Phi``, ``Phi# = P^-1 Phi^T (Phi P^-1 Phi^T)^-1``
    (dense inverses here)."""
    robot = MobileManipulator.example("tiago")
    ctrl = DecouplingController(robot, Line((0.6, 0.3, 0.9), (0.25, 0.25, 0.0)), posture_kp=9.0, posture_kv=6.0)
    assert ctrl.redundant
    rng = np.random.default_rng(5)
    for coords, q, zeta in _states(robot, 6, seed=5):
        w = rng.normal(scale=40.0, size=robot.n_disturbance)
        out = ctrl(0.7, coords, zeta, w)
        zeta_dot = robot.forward_dynamics(q, zeta, out.tau, w)
        o = robot.outputs(q, zeta)
        P = robot.reduced_dynamics(q, zeta).P
        Pinv = np.linalg.inv(P)
        pinv = Pinv @ o.Phi.T @ np.linalg.inv(o.Phi @ Pinv @ o.Phi.T)
        N = np.eye(robot.nzeta) - pinv @ o.Phi
        u_post = np.zeros(robot.nzeta)
        u_post[2:] = 9.0 * (ctrl.posture - coords[5:]) - 6.0 * zeta[2:]
        assert np.abs(o.Phi @ zeta_dot + o.Phidot_zeta - out.v).max() < 1e-8
        assert np.abs(N @ (zeta_dot - u_post)).max() < 1e-8
        assert np.abs(N @ u_post).max() > 1e-3  # the posture law does act


def test_posture_converges_in_the_null_space():
    """With the task held where it is met at the home posture, an arm started off that posture
    returns to it through the null space: the posture error decreases steadily after the task's
    transient and falls below 1e-2 of its start in 6 s (the posture PD alone, ``Kp = Kv = 4``,
    would give 8e-5; the projector ``N(q)`` changes along the way, so the decay is not that exact
    solution; the pointwise law is checked in the test above)."""
    from mm_pin.robots import PRESETS, _urdf_path

    spec = PRESETS["tiago"]
    robot = MobileManipulator.from_urdf(_urdf_path(spec.urdf), wheel_joints=spec.wheel_joints,
                                        arm_joints=spec.arm_joints, end_frame=spec.end_frame, locked=spec.locked,
                                        home=spec.home)  # P_r defaults to the end point at home
    q = robot.configuration_from_coordinates(robot.home)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    target = data.oMf[robot.frame_end].translation.copy()
    ctrl = DecouplingController(robot, Line(tuple(target), (0.0, 0.0, 0.0)), posture=robot.home[5:])
    start = np.array(robot.home)
    start[6:9] += (0.15, -0.1, 0.1)
    res = simulate(robot, ctrl, initial_coordinates=start, duration=6.0)
    assert res.completed
    error = np.abs(res.coords[:, 5:] - robot.home[5:]).max(axis=1)
    assert error[0] > 0.09 and error[-1] < 1e-2 * error[0]
    late = error[res.t >= 3.0]
    assert np.all(np.diff(late) < 0)
    assert np.abs(res.e[-1]).max() < 1e-6
    # the result's metadata records the posture and its gains the run used
    meta = res.metadata
    assert meta["posture"] == list(robot.home[5:]) and len(meta["posture_kp"]) == len(meta["posture_kv"]) == robot.n_arm


def test_uncompensated_push_moves_the_outputs(runs):
    """Without the disturbance term the same push moves the outputs by more than 1 mm."""
    robot, scenario, res = runs
    ctrl = DecouplingController(robot, Line(scenario.line_start, scenario.line_velocity), compensate=False)
    unc = simulate(robot, ctrl, disturbance=Pulse(scenario.force, *scenario.window),
                   initial_coordinates=scenario.initial_coordinates, duration=scenario.duration)
    assert unc.decoupling_residual(res["undisturbed"]) > 1e-3


@pytest.fixture(scope="module")
def tiago_with_orientation() -> MobileManipulator:
    """TIAGo with the end frame's orientation relative to the platform as 3 more outputs."""
    from mm_pin.robots import PRESETS, _urdf_path

    spec = PRESETS["tiago"]
    return MobileManipulator.from_urdf(_urdf_path(spec.urdf), wheel_joints=spec.wheel_joints,
                                       arm_joints=spec.arm_joints, end_frame=spec.end_frame, locked=spec.locked,
                                       home=spec.home, reference_point=spec.reference_point, orientation=True)


def test_orientation_rows_are_the_relative_angular_velocity(tiago_with_orientation):
    """With orientation outputs, ``Phi[5:8] zeta`` is the end frame's angular velocity relative to
    the platform in the platform frame (central difference of ``R_rel = R_ref exp3(y[5:8])``), and
    ``Phidot_zeta[5:8]`` the derivative of ``Phi[5:8] zeta`` along ``v = S zeta``."""
    robot = tiago_with_orientation
    assert robot.n_outputs == 8
    for _, q, zeta in _states(robot, 5, seed=8):
        v = robot.lift(zeta)

        def at(s: float, q=q, v=v, zeta=zeta):
            return robot.outputs(pin.integrate(robot.model, q, s * v), zeta)

        h = 1e-5
        R_ref = robot.orientation_reference
        R_plus, R_minus = R_ref @ pin.exp3(at(h).y[5:8]), R_ref @ pin.exp3(at(-h).y[5:8])
        omega_fd = pin.log3(R_plus @ R_minus.T) / (2 * h)
        out = at(0.0)
        assert np.abs(out.Phi[5:8] @ zeta - omega_fd).max() < 1e-7
        drift_fd = _central(lambda s, zeta=zeta: at(s).Phi[5:8] @ zeta, 1e-3, 1)
        assert np.abs(out.Phidot_zeta[5:8] - drift_fd).max() < 1e-6


def test_orientation_is_decoupled_and_converges(tiago_with_orientation):
    """An orientation target 0.27 rad away is reached (error below 1e-6 rad in 4 s) while the push
    is decoupled from every state variable (to 1e-8)."""
    robot = tiago_with_orientation
    spec_line = Line((0.6, 0.3, 0.9), (0.25, 0.25, 0.0))
    probe = DecouplingController(robot, spec_line)
    target = probe.orientation_target @ pin.exp3(np.array([0.2, -0.1, 0.15]))

    def run(disturbance):
        ctrl = DecouplingController(robot, spec_line, orientation_target=target)
        return simulate(robot, ctrl, disturbance=disturbance, duration=4.0)

    d, u = run(Pulse((40.0, 40.0, 10.0, 10.0, 10.0), 1.0, 2.0)), run(None)
    assert d.completed and u.completed
    assert d.state_decoupling_residual(u) < 1e-8
    assert np.abs(d.e[0, 5:]).max() > 0.2 and np.abs(d.e[-1, 5:]).max() < 1e-6


def test_bad_orientation_options():
    """Orientation outputs on a planar arm, or a target that is not a rotation, are errors."""
    from mm_pin import InputError, UrdfError
    from mm_pin.urdf import DEFAULT_URDF

    with pytest.raises(UrdfError, match="spatial arm"):
        MobileManipulator.from_urdf(DEFAULT_URDF, orientation=True)
    robot = MobileManipulator.paper_platform_with_arm("ur5")
    with pytest.raises(InputError, match="orientation=True"):
        DecouplingController(robot, Line((0.7, 0.0, 0.45), (0.1, 0.0, 0.0)), orientation_target=np.eye(3))
    oriented = MobileManipulator.paper_platform_with_arm("ur5", orientation=True)
    for bad in ("up", np.diag([1.0, 1.0, -1.0]), 2 * np.eye(3), np.eye(2)):
        with pytest.raises(InputError, match="3 x 3 rotation matrix"):
            DecouplingController(oriented, Line((0.7, 0.0, 0.45), (0.1, 0.0, 0.0)), orientation_target=bad)


def test_an_arm_on_the_platform_rebuilt_from_its_metadata_keeps_its_orientation_rows():
    """``panda-on-platform`` with orientation outputs, rebuilt from its metadata: the same outputs,
    the orientation rows included."""
    robot = MobileManipulator.paper_platform_with_arm("panda", orientation=True)
    again = MobileManipulator.from_metadata({"robot": robot.describe()})
    assert again.orientation is True and again.n_outputs == robot.n_outputs == 8


def test_a_preset_built_with_the_defaults_has_no_orientation_rows_and_looks_in_example_robot_data():
    """``build_example(cls)`` with its defaults is ``MobileManipulator.example()``: TIAGo tracking the end
    point only, its ``package://`` meshes looked up in example-robot-data's robots and share folders."""
    from mm_pin.description import example_robot_data_dirs
    from mm_pin.robots import build_example

    tiago = build_example(MobileManipulator)
    assert tiago.orientation is False and tiago.n_outputs == 5
    assert list(tiago.package_dirs) == example_robot_data_dirs()
    assert tiago.visual_model().ngeoms > 0


def test_an_arm_on_the_platform_built_with_the_defaults_is_the_panda_on_table_i_tracking_the_end_point_only():
    """``build_arm_on_platform(cls)`` and ``MobileManipulator.paper_platform_with_arm()`` with their defaults
    are the Panda (its preset's joints and end frame) on the paper's platform of Table I, with the end-point
    rows only: the same robot as the one built with those values given."""
    from mm_pin import PaperParams
    from mm_pin.robots import ARMS, build_arm_on_platform

    given = build_arm_on_platform(MobileManipulator, "panda", PaperParams(), orientation=False).describe()
    for robot in (build_arm_on_platform(MobileManipulator), MobileManipulator.paper_platform_with_arm()):
        assert robot.describe() == given and given["arm"] == "panda" and given["orientation"] is False
        assert robot.arm_joints == ARMS["panda"].arm_joints and robot.n_outputs == 5
        assert robot.model.frames[robot.frame_end].name == ARMS["panda"].end_frame
        assert robot.params == PaperParams()


@pytest.mark.parametrize("name", ["panda-on-platform", "ur5-on-platform"])
def test_an_arm_preset_is_named_exactly_arm_dash_on_platform(name):
    """``arm_of`` reads the arm from a name that ends in ``-on-platform`` only: the same number of characters
    after the arm's name spelled otherwise, the arm's name alone, or an unknown arm on the platform, is no
    arm-on-platform preset (and ``preset_spec`` refuses it by name)."""
    from mm_pin.errors import NameNotFound
    from mm_pin.robots import ARMS, arm_of, preset_spec

    arm = name.split("-", 1)[0]
    assert arm_of(name) == arm and preset_spec(name) is ARMS[arm]
    misspelt = arm + "-on-platforn"
    assert len(misspelt) == len(name)
    for wrong in (misspelt, arm, arm + "-on-platform-x", "tiago-on-platform"):
        assert arm_of(wrong) is None
        with pytest.raises(NameNotFound, match="preset"):
            preset_spec(wrong)


def test_an_arm_on_the_platform_uses_the_platforms_own_P0_frame():
    """The Panda on the paper's platform takes the platform description's ``P0`` frame as its P0 (no second
    P0 frame is added): the midpoint of the wheel centres on the floor, fixed to the platform."""
    robot = MobileManipulator.paper_platform_with_arm("panda")
    assert robot.p0_frame == "P0" and robot.frame_p0 == robot.model.getFrameId("P0")
    assert not robot.model.existFrame("mm_pin_P0")
    assert robot.p0_offset == pytest.approx((0.0, 0.0), abs=1e-12) and robot.p0_height == pytest.approx(0.0, abs=1e-12)
