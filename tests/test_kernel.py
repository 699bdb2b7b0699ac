"""The compiled backend (mm_pin.kernel, mm_pin.symbolic) against the Pinocchio path it must equal.

Skipped where no kernel can be built here (no CasADi, no C compiler), unless ``MM_PIN_REQUIRE_KERNEL=1``
(as in CI), which turns the skip into a failure.
"""

from __future__ import annotations

import logging
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import HANG_LIMIT_S, OTHER_PARAMS
from test_symbolic import small_robot

from mm_pin import MobileManipulator, PaperParams
from mm_pin import kernel as K
from mm_pin.control import DecouplingController, condition_number_block_diagonal
from mm_pin.disturbance import Pulse
from mm_pin.dynamics import evaluate
from mm_pin.errors import InputError
from mm_pin.scenario import SIMULATION_I, scenario_for
from mm_pin.simulate import simulate
from mm_pin.trajectory import Circle, FunctionTrajectory, Line


@pytest.fixture(scope="module", autouse=True)
def _kernels_here() -> None:
    why = K.available()
    if why is not None:
        if os.environ.get("MM_PIN_REQUIRE_KERNEL") == "1":
            pytest.fail(f"MM_PIN_REQUIRE_KERNEL=1 but no kernel can be built: {why}")
        pytest.skip(f"no compiled backend here: {why}")


@pytest.fixture(autouse=True)
def _auto_is_the_default(monkeypatch) -> None:
    """These tests are of the backends themselves: ``auto`` means the default here, whatever
    ``MM_PIN_BACKEND`` the suite runs under (``make mutate`` sets ``reference``); a test of the variable
    sets it."""
    monkeypatch.delenv("MM_PIN_BACKEND", raising=False)


def _relative(got: np.ndarray, ref: np.ndarray) -> float:
    return float(np.max(np.abs(np.asarray(got) - np.asarray(ref)))) / max(float(np.max(np.abs(ref))), 1e-300)


PRESETS: dict[str, MobileManipulator] = {}


def preset(name: str) -> MobileManipulator:
    if name not in PRESETS:
        PRESETS[name] = (MobileManipulator.paper(OTHER_PARAMS[name]) if name in OTHER_PARAMS
                         else MobileManipulator.from_name(name))
    return PRESETS[name]


NAMES = [*sorted(OTHER_PARAMS), "tiago", "panda-on-platform", "ur5-on-platform", "kinova-on-platform"]


def _controller(robot: MobileManipulator, **options) -> DecouplingController:
    sc = scenario_for(robot)
    return DecouplingController(robot, Line(sc.line_start, sc.line_velocity), **options)


@pytest.mark.parametrize("name", NAMES)
def test_terms_equal_pinocchios_at_random_states(name):
    """Every preset (the paper's robot with three parameter sets, TIAGo, each example-robot-data arm on
    the platform): P, xi, D, y, Phi, Phidot zeta and the potential energy from the generated code equal
    Pinocchio's to 1e-12 of each term's largest entry (measured: 7.1e-15 at most, benchmarks/
    kernel_agreement.py), far from home too."""
    _assert_terms_equal_pinocchios(preset(name), seed=7)


def _assert_terms_equal_pinocchios(robot: MobileManipulator, seed: int) -> None:
    """The kernel's terms of ``robot`` against Pinocchio's at 10 random states far from home."""
    kernel = K.kernel_for(robot)
    assert kernel is not None, K.why_not(robot)
    rng = np.random.default_rng(seed)
    for _ in range(10):
        coords = robot.home + rng.uniform(-3.0, 3.0, robot.n_coordinates)
        zeta = rng.uniform(-5.0, 5.0, robot.nzeta)
        q = robot.configuration_from_coordinates(coords)
        rd, out = evaluate(robot, q, zeta)
        rd_k, out_k, potential = kernel.terms(coords, zeta)
        for ref, got in ((rd.P, rd_k.P), (rd.xi, rd_k.xi), (rd.D, rd_k.D), (out.y, out_k.y), (out.Phi, out_k.Phi),
                         (out.Phidot_zeta, out_k.Phidot_zeta)):
            assert ref.shape == got.shape and _relative(got, ref) < 1e-12
        assert abs(potential - robot.potential_energy(q)) <= 1e-12 * max(abs(potential), 1.0)


def test_terms_equal_pinocchios_with_p0_ahead_of_the_platform_origin(tmp_path):
    """A platform whose wheel axle (so P0) lies 0.12 m ahead of its link's origin, the case no preset
    has (their P0 is at the origin): P0's world position, and with it y, Phi and Phidot zeta, turn with
    the heading, and the generated code's terms equal Pinocchio's to 1e-12 at random headings."""
    urdf = (Path(__file__).resolve().parent.parent / "urdf" / "mobile_manipulator.urdf").read_text()
    for side in ("-0.171", "0.171"):
        urdf = urdf.replace(f'<origin xyz="0 {side} 0.075"', f'<origin xyz="0.12 {side} 0.075"')
    (tmp_path / "ahead.urdf").write_text(urdf)
    robot = MobileManipulator.from_urdf(tmp_path / "ahead.urdf", p0_frame=None)
    assert robot.p0_offset == pytest.approx((0.12, 0.0), abs=1e-15)
    _assert_terms_equal_pinocchios(robot, seed=3)


def test_a_spatial_arm_with_a_prismatic_joint_has_pinocchios_terms_and_law(tmp_path):
    """A spatial arm of three joints (one prismatic, one about a tilted axis) for its three end-point rows on a
    platform whose P0 lies below and behind its origin: the generated code's terms (the height row of y, Phi
    and the drift; the prismatic joint's force in xi and its columns of P) equal Pinocchio's to 1e-12 of each
    term's largest entry far from home, and the closed loop (the square arm block solved, not the 2 x 2
    formula; cond(Phi) by the 3 x 3 closed form) is the controller's law through the plant, with the paper's
    D, without compensation and with gains of each row its own."""
    robot = small_robot(tmp_path, "spatial")
    assert robot.n_end == 3 and robot.n_arm == 3 and robot.prismatic == (False, False, True)
    assert robot.p0_height == pytest.approx(-0.07, abs=1e-12)
    assert robot.p0_offset == pytest.approx((-0.04, 0.01), abs=1e-12)
    _assert_terms_equal_pinocchios(robot, seed=5)
    for options in ({}, {"paper_D": True}, {"compensate": False},
                    {"kp": [9.0, 16.0, 25.0, 36.0, 49.0], "kv": [6.0, 8.0, 10.0, 12.0, 14.0]}):
        _assert_rate_is_the_law_and_the_plant(robot, _controller(robot, **options), seed=4)
    _assert_control_is_the_controllers(robot, _controller(robot), seed=6)
    assert _assert_condition_follows_the_blocks(robot)[0] >= 3  # the arm's smallest sets the ratio somewhere


def test_a_redundant_arm_runs_the_posture_law_in_the_kernel(tmp_path):
    """A planar arm of three joints for its two end-point rows (redundant; one joint about -z): the generated
    code's terms equal Pinocchio's, and its law (the dynamically consistent inverse P^-1 Phi^T (Phi P^-1
    Phi^T)^-1 by Cholesky solves, plus the null-space posture law with a gain of each joint its own and a
    posture away from the state) is the controller's: torque, commanded accelerations and cond(Phi) (the
    redundant 2-row block's closed form, for this arm and one a fifth as long, whose platform block's largest
    singular value sets the ratio's top)."""
    robot = small_robot(tmp_path, "planar3")
    assert robot.n_end == 2 and robot.n_arm == 3 and robot.planar
    _assert_terms_equal_pinocchios(robot, seed=9)
    posture = dict(posture=robot.home[5:] + np.array([0.4, -0.3, 0.2]), posture_kp=[3.0, 5.0, 7.0],
                   posture_kv=[2.0, 4.0, 6.0])
    controller = _controller(robot, **posture)
    assert controller.redundant
    _assert_rate_is_the_law_and_the_plant(robot, controller, seed=2)
    _assert_control_is_the_controllers(robot, controller, seed=6)
    assert _assert_condition_follows_the_blocks(robot)[0] >= 3  # the arm's smallest sets the ratio somewhere
    # an arm a fifth as long (the same structure, so the same kernel): the platform's largest sets it too
    assert _assert_condition_follows_the_blocks(small_robot(tmp_path, "planar3", scale=0.2))[1] >= 3


def _assert_condition_follows_the_blocks(robot: MobileManipulator) -> tuple[int, int]:
    """The kernel's cond(Phi) (its closed forms for the arm block's Gram matrix) equals the Python path's at
    200 random states far from home, to 1e-10 relative (the 3 x 3 Gram's eigenvalues through acos lose digits
    near a repeated one: measured 6e-12 at most). Returns at how many of them the arm block's smallest
    singular value is below the platform block's, and the platform block's largest above the arm's (which
    block sets each end of the ratio)."""
    loop = K.closed_loop(robot, _controller(robot), "fast", None)
    rng = np.random.default_rng(1)
    arm_smallest = platform_largest = 0
    for _ in range(200):
        coords = robot.home + rng.uniform(-3.0, 3.0, robot.n_coordinates)
        Phi = evaluate(robot, robot.configuration_from_coordinates(coords), np.zeros(robot.nzeta))[1].Phi
        ref = condition_number_block_diagonal(Phi)
        assert abs(loop.condition(np.concatenate((coords, np.zeros(robot.nzeta), [0.0]))) - ref) <= 1e-10 * ref
        platform, arm = (np.linalg.svd(block, compute_uv=False) for block in (Phi[:2, :2], Phi[2:, 2:]))
        arm_smallest += arm[-1] < platform[-1]
        platform_largest += platform[0] > arm[0]
    return arm_smallest, platform_largest


def _assert_control_is_the_controllers(robot: MobileManipulator, controller: DecouplingController, seed: int) -> None:
    """ClosedLoop.control's whole output at 3 random states equals the controller's."""
    loop = K.closed_loop(robot, controller, "fast", None)
    rng = np.random.default_rng(seed)
    for _ in range(3):
        coords = robot.home + rng.uniform(-0.3, 0.3, robot.n_coordinates)
        zeta = rng.uniform(-1.0, 1.0, robot.nzeta)
        w = rng.uniform(-50.0, 50.0, robot.n_disturbance)
        t = float(rng.uniform(0.0, 3.0))
        got, ref = loop.control(t, coords, zeta, w), controller(t, coords, zeta, w)
        assert _relative(got.tau, ref.tau) < 1e-10
        for key in ("y", "yd", "e", "edot", "v", "zeta_dot"):
            assert np.max(np.abs(getattr(got, key) - getattr(ref, key))) < 1e-9, key
        assert abs(got.cond - ref.cond) <= 1e-10 * ref.cond


def test_the_observers_known_rate_in_the_kernel_is_pinocchios(tmp_path):
    """The kernel's momentum-observer terms (what the sampled loop in C reads): ``p = P zeta`` and its known
    rate ``Pdot zeta + xi`` (the derivative of ``P zeta`` along the coordinates' rates, which include the
    platform's heading and position) equal Pinocchio's (``pdot_zeta`` from its Coriolis matrix) to 1e-12 of
    the largest entry, on the paper's robot and on a spatial arm with a prismatic joint, far from home."""
    from mm_pin.observer import pdot_zeta
    from mm_pin.workspace import Workspace

    for robot in (MobileManipulator.paper(OTHER_PARAMS["offset_com"]), small_robot(tmp_path, "spatial")):
        loop = K.closed_loop(robot, _controller(robot), "fast", None)
        work = Workspace(robot)
        rng = np.random.default_rng(12)
        nz = robot.nzeta
        for _ in range(5):
            coords = robot.home + rng.uniform(-2.0, 2.0, robot.n_coordinates)
            zeta = rng.uniform(-3.0, 3.0, nz)
            q = robot.configuration_from_coordinates(coords)
            rd = evaluate(robot, q, zeta)[0]
            momentum, known = np.empty(nz), np.empty(nz)
            loop._obs(np.concatenate((coords, zeta, [0.0])), loop.params_model, loop._geometry, momentum, known)
            assert _relative(momentum, rd.P @ zeta) < 1e-12
            assert _relative(known, pdot_zeta(robot, q, zeta, work.data) + rd.xi) < 1e-12


def test_one_kernel_serves_every_robot_of_a_structure(tmp_path):
    """Geometry and inertias are inputs: the paper's robot with other Table I parameters and with a
    payload shares one compiled module; a robot of another structure (a third arm joint) has its own; and a
    payload's terms are the payload's."""
    kernels = [K.kernel_for(preset(n)) for n in sorted(OTHER_PARAMS)]
    assert len({k.name for k in kernels}) == 1
    heavy = preset("table1").with_payload(3.0, (0.05, 0.0, 0.0))
    k_heavy = K.kernel_for(heavy)
    assert k_heavy.name == kernels[0].name and k_heavy.module is kernels[0].module
    assert not np.array_equal(k_heavy.params, K.kernel_for(preset("table1")).params)
    other = small_robot(tmp_path, "planar3")
    assert K.kernel_for(other).name != kernels[0].name
    with pytest.raises(InputError, match="the plant's kinematic structure differs from the controller's model"):
        K.closed_loop(other, DecouplingController(preset("table1")), "fast", None)
    assert K.closed_loop(other, DecouplingController(preset("table1")), "auto", None) is None
    coords, zeta = heavy.home + 0.2, np.full(4, 0.5)
    rd = evaluate(heavy, heavy.configuration_from_coordinates(coords), zeta)[0]
    assert _relative(k_heavy.terms(coords, zeta)[0].P, rd.P) < 1e-12


CASES = {
    "decoupled": {},
    "uncompensated": {"compensate": False},
    "paper_D": {"paper_D": True},
    "gains": {"kp": [9.0, 16.0, 25.0, 36.0, 49.0], "kv": [6.0, 8.0, 10.0, 12.0, 14.0]},
}


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("name", ["offset_com", "tiago", "panda-on-platform"])
def test_closed_loop_rate_equals_the_law_and_the_plant(name, case):
    """The kernel's state rate is the Pinocchio path's: the torque of DecouplingController.step (eqs. 11
    and 13, the PD loop, the redundant arm's posture law), clipped to the limits, through the plant's
    forward dynamics; for a plant with a payload the controller's model and the plant differ. The
    accelerations agree to cond(P) 1e-16 (relative), the torques to 1e-12."""
    robot = preset(name)
    options = dict(CASES[case])
    for key in ("kp", "kv"):
        if key in options:
            options[key] = options[key][: robot.n_outputs]
    _assert_rate_is_the_law_and_the_plant(robot, _controller(robot, **options), seed=3)


def _assert_rate_is_the_law_and_the_plant(robot: MobileManipulator, controller: DecouplingController,
                                          seed: int) -> None:
    """The kernel's closed-loop rate, its sample and its cond(Phi) against the controller's torque through the
    plant's forward dynamics, at 6 random states for the robot, a plant with a payload the model lacks and
    torque limits: the accelerations to cond(P) 1e-16 (relative), the torques to 1e-12."""
    m = robot.n_outputs
    plant = robot.with_payload(2.0, (0.02, 0.01, 0.0))
    limits = np.linspace(5.0, 40.0, robot.nzeta)
    rng = np.random.default_rng(seed)
    for plant_, lim in ((robot, None), (plant, None), (robot, limits)):
        loop = K.closed_loop(plant_, controller, "fast", lim)
        for _ in range(6):
            coords = robot.home + rng.uniform(-0.3, 0.3, robot.n_coordinates)
            zeta = rng.uniform(-1.0, 1.0, robot.nzeta)
            w = rng.uniform(-50.0, 50.0, robot.n_disturbance)
            w_true = w + rng.uniform(-5.0, 5.0, robot.n_disturbance)
            t = float(rng.uniform(0.0, 3.0))
            x = np.concatenate((coords, zeta, [0.0]))
            dx = loop.rhs(t, x, w, w_true)
            ctrl = controller(t, coords, zeta, w)
            tau = ctrl.tau if lim is None else np.clip(ctrl.tau, -lim, lim)
            qp = plant_.configuration_from_coordinates(coords)
            rd = plant_.reduced_dynamics(qp, zeta)
            zeta_dot = plant_.forward_dynamics(qp, zeta, tau, w_true)
            nc, nz = robot.n_coordinates, robot.nzeta
            assert _relative(dx[nc : nc + nz], zeta_dot) < np.linalg.cond(rd.P) * 1e-16 * 10
            assert _relative(dx[:nc], plant_.coordinate_rates(coords, zeta)) < 1e-14
            power = zeta @ (rd.Q @ tau + rd.D @ w_true)
            assert abs(dx[-1] - power) <= 1e-11 * max(1.0, abs(power))
            row = {key: np.empty(size) for key, size in (("tau", nz), ("y", m), ("yd", m), ("e", m))}
            cond, kinetic, potential = loop.sample_into(t, x, w, row["tau"], row["y"], row["yd"], row["e"])
            assert _relative(row["tau"], ctrl.tau) < 1e-12
            for key in ("y", "yd", "e"):
                assert np.max(np.abs(row[key] - getattr(ctrl, key))) < 1e-12
            assert abs(cond - ctrl.cond) <= 1e-10 * ctrl.cond
            assert abs(cond - loop.condition(x)) <= 1e-12 * cond
            assert abs(kinetic - 0.5 * zeta @ rd.P @ zeta) <= 1e-12 * max(kinetic, 1.0)
            assert abs(potential - plant_.potential_energy(qp)) <= 1e-12 * max(abs(potential), 1.0)


def test_condition_number_near_singular_arms():
    """The kernel's cond(Phi) follows the Python closed forms up to a singular arm (theta2 -> 0), where
    both grow without bound; an exactly singular Phi is infinite (or not finite) on both."""
    robot = preset("table1")
    loop = K.closed_loop(robot, DecouplingController(robot), "fast", None)
    for theta2 in (1.0, 0.1, 1e-3, 1e-6):
        coords = robot.configuration_from_coordinates(np.array([0, 0, 0.3, 0, 0, 0.7, theta2]))
        coords = robot.coordinates(coords)
        x = np.concatenate((coords, np.zeros(4), [0.0]))
        out = evaluate(robot, robot.configuration_from_coordinates(coords), np.zeros(4))[1]
        ref = condition_number_block_diagonal(out.Phi)
        assert abs(loop.condition(x) - ref) <= 1e-8 * ref
    x = np.concatenate((np.array([0, 0, 0.3, 0, 0, 0.7, 0.0]), np.zeros(4), [0.0]))
    assert not np.isfinite(loop.condition(x)) or loop.condition(x) > 1e15


def test_simulation_one_on_both_backends():
    """Simulation I's cases on the compiled backend: the states within 1e-8 of the Pinocchio path's
    (measured 1.5e-10, benchmarks/kernel_agreement.py), the decoupling residual below 2e-10 m (a bound,
    not digits), the uncompensated case singular at the same time; the result says which backend ran."""
    robot = preset("table1")
    start = SIMULATION_I.initial_coordinates
    runs = {}
    for backend in ("reference", "fast"):
        runs[backend] = {
            "disturbed": simulate(robot, DecouplingController(robot), disturbance=Pulse(), backend=backend,
                                  initial_coordinates=start),
            "undisturbed": simulate(robot, DecouplingController(robot), backend=backend, initial_coordinates=start),
            "uncompensated": simulate(robot, DecouplingController(robot, compensate=False), disturbance=Pulse(),
                                      backend=backend, initial_coordinates=start),
        }
    ref, fast = runs["reference"], runs["fast"]
    for key in ("disturbed", "undisturbed"):
        a, b = ref[key], fast[key]
        assert b.metadata["backend"] == "fast" and a.metadata["backend"] == "reference"
        assert a.completed and b.completed
        assert np.max(np.abs(a.coords - b.coords)) < 1e-8 and np.max(np.abs(a.zeta - b.zeta)) < 1e-8
        assert np.max(np.abs(a.tau - b.tau)) < 1e-6 and np.max(np.abs(a.y - b.y)) < 1e-8
        assert np.max(np.abs(a.kinetic - b.kinetic)) < 1e-7 and np.max(np.abs(a.energy - b.energy)) < 1e-7
        assert b.power_balance_residual() < 1e-8
    assert fast["disturbed"].decoupling_residual(fast["undisturbed"]) < 2e-10
    a, b = ref["uncompensated"], fast["uncompensated"]
    assert a.status == b.status == "singular" and abs(a.stop_time - b.stop_time) < 1e-6
    assert len(a.t) == len(b.t) and np.all(np.isnan(b.tau[-1])) == np.all(np.isnan(a.tau[-1]))


@pytest.mark.parametrize("name", ["tiago", "panda-on-platform"])
def test_whole_cases_of_general_robots_agree(name):
    """A disturbed case of TIAGo (redundant, spatial) and of the Panda on the platform: the same motion
    on both backends (states within 1e-8; measured 3.0e-10 and 1.4e-13, benchmarks/kernel_agreement.py)."""
    robot = preset(name)
    sc = scenario_for(robot)
    results = [simulate(robot, _controller(robot), disturbance=Pulse(sc.force, *sc.window), duration=2.5,
                        initial_coordinates=sc.initial_coordinates, backend=b) for b in ("reference", "fast")]
    a, b = results
    assert a.completed and b.completed
    assert np.max(np.abs(a.coords - b.coords)) < 1e-8 and np.max(np.abs(a.zeta - b.zeta)) < 1e-8


def test_clipped_torques_agree():
    """Simulation I under a 30 N m limit (clipping on three inputs, then singular): the same clipped
    fractions, status and stop on both backends. The clip's kinks void the error estimate, so at rtol
    1e-10 each backend is some 5e-9 from the motion (a third run, at rtol 1e-13, tells): both must be as
    close to it as each other, and at rtol 1e-13 they agree to 1e-10 (measured 4e-12). The singular stop
    within 1e-4 s (measured 1.3e-5 s; the Pinocchio path's own moves by 7e-6 s between rtol 1e-10 and
    1e-11, as the steps shrink on the approach). TIAGo's clipped runs are not compared: there the
    Pinocchio path itself moves by metres between two tolerances."""
    robot = preset("table1")
    a, b = (simulate(robot, DecouplingController(robot), disturbance=Pulse(), duration=3.0, torque_limit=30.0,
                     backend=backend) for backend in ("reference", "fast"))
    assert a.status == b.status == "singular" and abs(a.stop_time - b.stop_time) < 1e-4
    assert np.array_equal(a.clipped_fraction, b.clipped_fraction) and a.clipped_fraction.max() > 0.05
    tight = {backend: simulate(robot, DecouplingController(robot), disturbance=Pulse(), duration=1.1, torque_limit=30.0,
                               backend=backend, rtol=1e-13, atol=1e-14) for backend in ("reference", "fast")}
    motion = tight["reference"]
    assert np.max(np.abs(tight["fast"].zeta - motion.zeta)) < 1e-10
    n = len(motion.t)
    errors = [float(np.max(np.abs(run.zeta[:n] - motion.zeta))) for run in (a, b)]
    assert max(errors) < 2e-8 and max(errors) < 3 * min(errors), errors


def test_circle_and_mismatch_run_on_the_kernel():
    """A circle task and a controller whose model lacks the plant's payload: the same run on both."""
    robot = preset("table1")
    plant = robot.with_payload(4.0, (0.0, 0.0, 0.0))
    results = [simulate(plant, DecouplingController(robot, Circle()), disturbance=Pulse(), duration=3.0, backend=b)
               for b in ("reference", "fast")]
    a, b = results
    assert b.metadata["backend"] == "fast"
    assert np.max(np.abs(a.coords - b.coords)) < 1e-8 and np.max(np.abs(a.e - b.e)) < 1e-8


def test_a_loop_in_python_reads_the_kernels_terms_silently(caplog):
    """What the loops in C do not contain runs its loop in Python on the kernel's terms
    (:class:`mm_pin.kernel.KernelWorkspace`): the limit-aware QP, the observer with a task given as a
    function, the sampled observer on a result grid off the samples. Each says nothing, records
    ``backend="fast"`` and ``compiled="terms"``, and its states agree with the Pinocchio path's within
    1e-8 (a ulp moves mm_pin's own 6 s states by 3.5e-9 to 4.9e-9); backend='fast' runs them too."""
    from mm_pin.observer import MomentumObserver
    from mm_pin.qp import LimitAwareController

    robot = preset("table1")
    K._SAID.clear()
    observer = MomentumObserver(robot, 10.0)
    curve = FunctionTrajectory(lambda t: ((0.6 + t, 0.1 * t * t), (1.0, 0.2 * t), (0.0, 0.2)))
    cases = {
        "qp": lambda: (LimitAwareController(robot), {"duration": 1.0}),
        "observer, function task": lambda: (DecouplingController(robot, curve, disturbance_estimate=observer),
                                            {"duration": 0.5}),
        "sampled observer off the grid": lambda: (DecouplingController(robot, disturbance_estimate=observer),
                                                  {"duration": 0.5, "control_rate": 40.0, "dt": 0.01}),
    }
    for name, make in cases.items():
        runs = {}
        for backend in ("reference", "auto", "fast"):
            controller, options = make()
            with caplog.at_level(logging.WARNING, logger="mm_pin"):
                runs[backend] = simulate(robot, controller, backend=backend, **options)
        assert not [r for r in caplog.records if "compiled backend" in r.getMessage()], name
        ref = runs["reference"]
        assert ref.metadata["backend"] == "reference" and ref.metadata["compiled"] == "none", name
        for backend in ("auto", "fast"):
            got = runs[backend]
            assert got.completed and got.metadata["backend"] == "fast" and got.metadata["compiled"] == "terms", name
            assert np.max(np.abs(got.coords - ref.coords)) < 1e-8 and np.max(np.abs(got.zeta - ref.zeta)) < 1e-8, name
        if "observer" in name:
            assert np.max(np.abs(runs["auto"].observer["r"] - ref.observer["r"])) < 1e-7, name


def test_the_qp_on_the_kernels_terms_is_the_qp_on_pinocchios():
    """The limit-aware QP with its torque bounds active (30 N m on every input, pushed) on the kernel's terms
    and on Pinocchio's: the bounds' kinks void the integrator's error estimate (as a clip's do), so the
    criterion is a third computation: at rtol 1e-13 both runs agree within 1e-10 (measured 9.5e-12; at
    the default tolerances they are 1e-8 apart, as a one-ulp change of the start moves either alone,
    benchmarks/kernel_agreement.py)."""
    from mm_pin.limits import limits_of
    from mm_pin.qp import LimitAwareController

    robot = preset("table1")
    limits = limits_of(robot).with_effort(30.0)
    runs = {}
    for backend in ("reference", "fast"):
        qp = LimitAwareController(robot, limits=limits)
        runs[backend] = simulate(robot, qp, disturbance=Pulse(), duration=1.5, backend=backend, rtol=1e-13, atol=1e-15)
        assert runs[backend].completed and qp.counts["qp"] > 1000, qp.counts
    a, b = runs["reference"], runs["fast"]
    assert b.metadata["compiled"] == "terms" and a.metadata["compiled"] == "none"
    assert max(np.max(np.abs(a.coords - b.coords)), np.max(np.abs(a.zeta - b.zeta))) < 1e-10
    assert np.max(np.abs(a.tau - b.tau)) < 1e-7 * np.max(np.abs(a.tau))


def test_what_the_kernel_cannot_compute_runs_on_pinocchio_with_one_line(caplog):
    """Orientation outputs (no kernel) run on the Pinocchio path under backend='auto', saying why once;
    backend='fast' refuses them up front; a bad backend name is an InputError naming the choices."""
    robot = preset("table1")
    for bad in ("Fast", "", None, 1, "numba"):
        with pytest.raises(InputError, match=r"backend must be one of \['auto', 'fast', 'reference'\]"):
            simulate(robot, DecouplingController(robot), duration=0.1, backend=bad)
    tiago = MobileManipulator.example("tiago", orientation=True)
    assert K.kernel_for(tiago) is None and "orientation" in K.why_not(tiago)
    sc = scenario_for(tiago)
    K._SAID.clear()
    with caplog.at_level(logging.WARNING, logger="mm_pin"):
        for _ in range(2):
            res = simulate(tiago, DecouplingController(tiago, Line(sc.line_start, sc.line_velocity)), duration=0.05,
                           initial_coordinates=sc.initial_coordinates)
            assert res.metadata["backend"] == "reference" and res.metadata["compiled"] == "none"
    lines = [r.getMessage() for r in caplog.records if "compiled backend" in r.getMessage()]
    assert len(lines) == 1 and "orientation" in lines[0]
    with pytest.raises(InputError, match="backend='fast' cannot run this case: .*orientation"):
        simulate(tiago, DecouplingController(tiago, Line(sc.line_start, sc.line_velocity)), duration=0.05,
                 initial_coordinates=sc.initial_coordinates, backend="fast")


def test_no_compiler_or_no_cache_is_the_reference_path_silently(tmp_path, monkeypatch, caplog):
    """Without a compiler, with an unwritable cache or with MM_PIN_BACKEND=reference, a case runs on the
    Pinocchio path and says nothing (backend='fast' says why it cannot; with MM_PIN_BACKEND=reference it
    runs on the kernel: the variable sets what 'auto' means). A bad MM_PIN_BACKEND is an InputError."""
    robot = MobileManipulator.paper(PaperParams(l1=0.45))  # not built in this process yet
    blocked = tmp_path / "file"
    blocked.write_text("not a folder")
    for env in ({"CC": str(tmp_path / "no-such-compiler")}, {"MM_PIN_KERNEL_CACHE": str(blocked / "kernels")},
                {"MM_PIN_BACKEND": "reference"}):
        with monkeypatch.context() as patch:
            for key, value in env.items():
                patch.setenv(key, value)
            K._KERNELS.clear()
            K._MODULES.clear()
            with caplog.at_level(logging.WARNING, logger="mm_pin"):
                res = simulate(robot, DecouplingController(robot), duration=0.2)
            assert res.metadata["backend"] == "reference" and not caplog.records, env
            K._KERNELS.clear()
            if "MM_PIN_BACKEND" in env:  # it says what "auto" means; an explicit backend wins
                assert simulate(robot, DecouplingController(robot), duration=0.2,
                                backend="fast").metadata["backend"] == "fast"
                continue
            with pytest.raises(InputError, match="backend='fast' cannot run this case"):
                simulate(robot, DecouplingController(robot), duration=0.2, backend="fast")
    K._KERNELS.clear()
    monkeypatch.setenv("MM_PIN_BACKEND", "quick")
    with pytest.raises(InputError, match=r"MM_PIN_BACKEND must be one of \['auto', 'fast', 'reference'\], got 'quick'"):
        simulate(robot, DecouplingController(robot), duration=0.2)


def test_a_damaged_cache_file_is_built_again(tmp_path):
    """A truncated module in the cache (a full disk, a killed build) is compiled again on first use.
    (In other processes: a process never maps a file that is replaced, so this one keeps its modules.)"""
    script = ("from mm_pin import MobileManipulator, PaperParams, kernel\n"
              "k = kernel.kernel_for(MobileManipulator.paper(PaperParams(l2=0.35)))\n"
              "print(k is not None and k.check() is None)")
    env = {**os.environ, "MM_PIN_KERNEL_CACHE": str(tmp_path)}
    first = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True,
                           timeout=HANG_LIMIT_S)
    assert first.stdout.strip() == "True"
    (path,) = tmp_path.glob("mmk_*.so")
    damaged = tmp_path / "damaged"
    damaged.write_bytes(path.read_bytes()[:1000])
    os.replace(damaged, path)
    again = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True,
                           timeout=HANG_LIMIT_S)
    assert again.stdout.strip() == "True" and path.stat().st_size > 1000


def test_a_kernel_that_disagrees_with_pinocchio_is_not_used():
    """The check before use names the term that differs: a kernel fed a wrong geometry is refused."""
    robot = preset("table1")
    kernel = K.kernel_for(robot)
    good = kernel.geometry.copy()
    try:
        kernel.geometry[0] *= 1.0 + 1e-9
        message = kernel.check()
        assert message is not None and "differs from Pinocchio's" in message
    finally:
        kernel.geometry[:] = good
    assert kernel.check() is None


def test_the_module_refuses_wrong_arrays():
    """The compiled functions take contiguous float64 arrays of their sizes only: anything else is an
    error naming the array, never a read past its end."""
    robot = preset("table1")
    kernel = K.kernel_for(robot)
    out = [np.empty(n) for n in kernel.sizes["terms"][1]]
    coords, zeta = np.zeros(robot.n_coordinates), np.zeros(robot.nzeta)
    with pytest.raises(ValueError, match="array 0 must be 7 contiguous float64"):
        kernel.module.terms(np.zeros(6), zeta, kernel.params, kernel.geometry, *out)
    with pytest.raises(ValueError, match="array 1 must be 4 contiguous float64"):
        kernel.module.terms(coords, zeta.astype(np.float32), kernel.params, kernel.geometry, *out)
    with pytest.raises(ValueError):
        kernel.module.terms(coords, np.zeros(8)[::2], kernel.params, kernel.geometry, *out)
    with pytest.raises(TypeError, match="terms takes 11 arrays, got 3"):
        kernel.module.terms(coords, zeta, kernel.params)
    frozen = out[0].copy()
    frozen.flags.writeable = False
    with pytest.raises((ValueError, BufferError)):
        kernel.module.terms(coords, zeta, kernel.params, kernel.geometry, frozen, *out[1:])


def test_a_blown_up_run_ends_alike_on_both_backends():
    """A state that runs away ends the run with the Pinocchio path's status and message on both."""
    robot = preset("table1")
    results = [simulate(robot, DecouplingController(robot, kp=1e6, kv=2e3, cond_limit=np.inf),
                        initial_coordinates=[0, 0, 0, 0, 0, 0.7, 1e-9], duration=0.05, backend=b)
               for b in ("reference", "fast")]
    number = re.compile(r"[-+]?\d+(\.\d+)?(e[-+]?\d+)?")
    assert results[0].status == results[1].status
    assert number.sub("#", results[0].message) == number.sub("#", results[1].message)


def _sampled_pair(robot, **options):
    sc = scenario_for(robot)
    push = options.pop("disturbance", Pulse(sc.force, *sc.window))
    return [simulate(robot, _controller(robot), disturbance=push, initial_coordinates=sc.initial_coordinates,
                     backend=b, **options) for b in ("reference", "fast")]


def test_sampled_control_runs_in_the_kernel_as_on_pinocchio():
    """Sampled control at 1 kHz with a two-sample delay, measurement noise and a torque limit: the loop in
    C takes one DOP853 step per sample, as scipy's solver does there (the same number of evaluations),
    and gives the same held torques and states (measured 1e-13)."""
    from mm_pin.imperfections import MeasurementNoise

    robot = preset("table1")
    a, b = (simulate(robot, DecouplingController(robot), disturbance=Pulse(), duration=2.5, control_rate=1000.0,
                     delay=2, noise=MeasurementNoise(1e-4, 1e-3, seed=5), torque_limit=60.0, backend=x)
            for x in ("reference", "fast"))
    assert a.completed and b.completed and b.metadata["backend"] == "fast"
    assert a.nfev == b.nfev
    assert np.max(np.abs(a.coords - b.coords)) < 1e-10 and np.max(np.abs(a.zeta - b.zeta)) < 1e-10
    assert np.max(np.abs(a.tau - b.tau)) < 1e-9 and np.array_equal(a.clipped_fraction, b.clipped_fraction)
    assert np.max(np.abs(a.e - b.e)) < 1e-10


def test_sampled_general_robot_and_the_python_loop_on_the_kernel():
    """TIAGo at 200 Hz (the loop in C), and the paper's robot under a smooth force or a result grid off
    the samples (a Python loop over the samples on the kernel's plant): the Pinocchio path's motion."""
    from mm_pin.disturbance import Sinusoid

    a, b = _sampled_pair(preset("tiago"), duration=1.5, control_rate=200.0)
    assert a.completed and b.completed and np.max(np.abs(a.coords - b.coords)) < 1e-8
    robot = preset("table1")
    smooth = Sinusoid((20.0, 0.0, 10.0, 5.0), 2.0)
    for options in (dict(disturbance=smooth, control_rate=250.0), dict(control_rate=300.0, dt=0.01)):
        a, b = _sampled_pair(robot, duration=2.0, **options)
        assert a.completed and b.completed and b.metadata["backend"] == "fast"
        assert np.max(np.abs(a.coords - b.coords)) < 1e-9 and np.max(np.abs(a.tau - b.tau)) < 1e-8


def test_sampled_stops_alike_at_a_singular_arm_or_a_blow_up():
    """Simulation I's uncompensated case at 100 Hz with cond_limit 50 stops singular; at 1 kHz and at 20 Hz
    it blows up (scipy's step-size rule, mirrored in C, shortens the steps within a sample the same way):
    the same status, time and message on both backends, keeping the samples before it."""
    robot = preset("table1")
    for rate, limit, status in ((100.0, 50.0, "singular"), (1000.0, 1e4, "solver_failed"),
                                (20.0, 1e4, "solver_failed")):
        a, b = (simulate(robot, DecouplingController(robot, compensate=False, cond_limit=limit), disturbance=Pulse(),
                         duration=2.0, control_rate=rate, backend=x) for x in ("reference", "fast"))
        assert a.status == b.status == status and a.stop_time == b.stop_time and len(a.t) == len(b.t)
        number = re.compile(r"[-+]?\d+(\.\d+)?(e[-+]?\d+)?")
        if status == "singular":
            assert number.sub("#", a.message) == number.sub("#", b.message)
        else:  # which entry overflows first (to 1e90 and beyond) is rounding: both say the motion blew up
            assert "the motion blew up" in a.message and "the motion blew up" in b.message
        assert np.max(np.abs(a.coords - b.coords)) < 1e-8
        assert abs(a.nfev - b.nfev) <= 0.01 * a.nfev  # the same steps, up to the last ones


def test_the_sampled_observer_runs_in_the_kernel_as_on_pinocchio():
    """The discrete momentum observer at 1 kHz, with a delay and with noise: its residual r (from the
    kernel's P zeta and Pdot zeta + xi, the latter as the derivative of P zeta along the motion), the
    torques and the motion equal the Pinocchio path's (measured 1e-12, 1e-15)."""
    from mm_pin.imperfections import MeasurementNoise
    from mm_pin.observer import MomentumObserver

    robot = preset("table1")
    for options in (dict(delay=2), dict(noise=MeasurementNoise(0.0, 1e-3, seed=0))):
        a, b = (simulate(robot, DecouplingController(robot, disturbance_estimate=MomentumObserver(robot, 100.0)),
                         disturbance=Pulse(), duration=2.5, control_rate=1000.0, backend=x,
                         **({k: (MeasurementNoise(0.0, 1e-3, seed=0) if k == "noise" else v)
                             for k, v in options.items()}))
                for x in ("reference", "fast"))
        assert a.completed and b.completed and b.metadata["backend"] == "fast"
        assert np.max(np.abs(a.coords - b.coords)) < 1e-10 and np.max(np.abs(a.tau - b.tau)) < 1e-9
        for key in ("r", "Dw", "w_hat"):
            assert np.max(np.abs(a.observer[key] - b.observer[key])) < 1e-9, key
        assert np.max(np.abs(b.observer["r"][150:190] - b.observer["Dw"][150:190])) < 2.0  # it follows D w


@pytest.mark.parametrize("name", ["table1", "tiago"])
def test_the_continuous_observer_runs_in_the_kernel_as_on_pinocchio(name):
    """The continuous momentum observer (its integral in the state) on the kernel: the residual r, the
    torques and the motion equal the Pinocchio path's, for a plant with a payload the model lacks too
    (measured: 5e-12 on the paper's robot, 4e-10 on TIAGo)."""
    from mm_pin.observer import MomentumObserver

    robot = preset(name)
    sc = scenario_for(robot)
    for plant in (robot, robot.with_payload(1.0)):
        a, b = (simulate(plant, _controller(robot, disturbance_estimate=MomentumObserver(robot, 100.0)),
                         disturbance=Pulse(sc.force, *sc.window), initial_coordinates=sc.initial_coordinates,
                         duration=2.5, backend=x) for x in ("reference", "fast"))
        assert a.completed and b.completed and b.metadata["backend"] == "fast"
        assert np.max(np.abs(a.coords - b.coords)) < 1e-8 and np.max(np.abs(a.tau - b.tau)) < 1e-6
        for key in ("r", "Dw", "w_hat"):
            assert np.max(np.abs(a.observer[key] - b.observer[key])) < 1e-6, key


def test_one_compiled_dop853_step_is_scipys():
    """The C stepper the sampled loop uses: one DOP853 step of the plant under a held torque equals
    scipy's DOP853 step from the same state (to 1e-14), and its error norm accepts it as scipy does."""
    import scipy.integrate

    robot = preset("table1")
    loop = K.closed_loop(robot, DecouplingController(robot), "fast", None)
    x = np.concatenate((robot.home, [1.0, 0.5, 0.2, -0.1], [0.0]))
    tau, w = np.array([1.0, 2.0, 3.0, 4.0]), np.array([10.0, 0.0, -5.0, 2.0])
    x_new, f_new, error = loop.step(x, loop.plant(x, tau, w), 1e-3, tau, w, 1e-10, 1e-12)
    solver = scipy.integrate.DOP853(lambda t, y: loop.plant(y, tau, w), 0.0, x, 1e-3, rtol=1e-10, atol=1e-12,
                                    first_step=1e-3)
    solver.step()
    assert solver.t == 1e-3 and np.max(np.abs(solver.y - x_new)) < 1e-14 and error < 1.0
    assert np.max(np.abs(f_new - loop.plant(x_new, tau, w))) < 1e-12


def test_the_kernels_control_output_is_the_controllers(robot):
    """ClosedLoop.control (the sampled loop's law on the kernel) gives the controller's whole output:
    torque, outputs, their references and errors, the commanded accelerations and cond(Phi)."""
    _assert_control_is_the_controllers(robot, _controller(robot), 5)


def test_the_symbolic_cholesky_solve_is_the_inverse_times_the_right_hand_side():
    """``_cholesky_solve`` (what the generated code solves ``P zeta_dot = ...`` with), run on CasADi's
    numbers: ``A^-1 B`` for symmetric positive definite matrices of 1 to 6 rows and several columns,
    to rounding of their condition number."""
    import casadi as ca

    rng = np.random.default_rng(11)
    for n in range(1, 7):
        M = rng.normal(size=(n, n))
        A = M @ M.T + 0.5 * np.eye(n)
        B = rng.normal(size=(n, 3))
        got = np.array(K._cholesky_solve(ca, ca.DM(A), ca.DM(B)))
        ref = np.linalg.solve(A, B)
        assert got.shape == (n, 3)
        assert np.max(np.abs(got - ref)) <= 1e-13 * np.linalg.cond(A) * max(1.0, np.max(np.abs(ref)))


def test_a_compiler_that_hangs_is_given_up_after_the_compile_timeout(tmp_path, monkeypatch):
    """A compilation that takes longer than ``COMPILE_TIMEOUT`` is stopped and given up with a build
    error saying so (the reference path is then used); no module and no work folder are left behind.
    (The 'compiler' sleeps 20 s; the timeout is set to 0.5 s.)"""
    compiler = tmp_path / "slow-cc"
    compiler.write_text("#!/bin/sh\nexec sleep 20\n")
    compiler.chmod(0o755)
    monkeypatch.setenv("CC", str(compiler))
    monkeypatch.setattr(K, "COMPILE_TIMEOUT", 0.5)
    monkeypatch.setattr(K, "_prelude", lambda functions: "")
    monkeypatch.setattr(K, "_wrapper", lambda name, functions: "")
    folder = tmp_path / "cache"
    with pytest.raises(K._BuildError, match=r"could not be compiled \(.*timed out after 0.5 seconds"):
        K._compile("mmk_slow", "int x;\n", [], folder, folder / "mmk_slow.so")
    assert list(folder.iterdir()) == []


def test_the_observers_terms_and_law_read_the_state_before_the_observers_integral(robot):
    """``ClosedLoop.momentum`` and ``ClosedLoop.law`` take a continuous observer's state
    ``[coords, zeta, E, I]`` (as the run stores it) and read ``[coords, zeta, E]`` of it: the momentum
    is Pinocchio's ``P zeta`` and the law's torque with a residual r is the uncompensated one's minus
    ``Q^-1 r``, whatever ``I`` holds."""
    from mm_pin.observer import MomentumObserver

    controller = _controller(robot)
    loop = K.closed_loop(robot, controller, "fast", None)
    rng = np.random.default_rng(21)
    coords = robot.home + rng.uniform(-0.3, 0.3, robot.n_coordinates)
    zeta = rng.uniform(-1.0, 1.0, robot.nzeta)
    w = rng.uniform(-50.0, 50.0, robot.n_disturbance)
    nz = robot.nzeta
    rd = evaluate(robot, robot.configuration_from_coordinates(coords), zeta)[0]
    r = np.linspace(-3.0, 4.0, nz)
    bare = DecouplingController(robot, controller.trajectory, compensate=False)
    for extra in (np.zeros(0), np.full(nz, 7.0), np.arange(1.0, nz + 1.0)):
        x = np.concatenate((coords, zeta, [2.5], extra))
        assert _relative(loop.momentum(x), rd.P @ zeta) < 1e-12
    observed = DecouplingController(robot, controller.trajectory, disturbance_estimate=MomentumObserver(robot, 50.0))
    obs_loop = K.closed_loop(robot, observed, "fast", None)
    expected = bare(0.4, coords, zeta, w).tau - np.linalg.solve(robot.Q, r)
    for extra in (np.zeros(0), np.full(nz, 7.0)):
        x = np.concatenate((coords, zeta, [2.5], extra))
        assert _relative(obs_loop.law(0.4, x, w, r), expected) < 1e-10


def test_the_kernels_control_checks_the_condition_number_unless_told_not_to(robot):
    """``ClosedLoop.control`` raises SingularityError where ``cond(Phi)`` exceeds the controller's limit
    (as ``DecouplingController.step`` does by default), and with ``check=False`` returns the output
    with that condition number."""
    from mm_pin.errors import SingularityError

    controller = DecouplingController(robot, cond_limit=50.0)
    loop = K.closed_loop(robot, controller, "fast", None)
    coords, zeta, w = np.array([0.0, 0.0, 0.3, 0.0, 0.0, 0.7, 0.01]), np.zeros(4), np.zeros(4)
    with pytest.raises(SingularityError, match="condition number"):
        controller(0.1, coords, zeta, w)
    with pytest.raises(SingularityError, match="condition number"):
        loop.control(0.1, coords, zeta, w)
    out = loop.control(0.1, coords, zeta, w, check=False)
    Phi = evaluate(robot, robot.configuration_from_coordinates(coords), zeta)[1].Phi
    assert out.cond > 50.0 and abs(out.cond - condition_number_block_diagonal(Phi)) <= 1e-10 * out.cond
    assert np.all(np.isfinite(out.tau))


def test_the_kernels_record_takes_any_real_arrays_and_equals_the_controller(robot):
    """``ClosedLoop.record`` at a few states: integer forces and a strided slice of a wider state array
    (as the run passes ``states[:, :nc + nz + 1]``) give the controller's torque, outputs, references,
    errors and condition numbers, row by row."""
    controller = _controller(robot)
    loop = K.closed_loop(robot, controller, "fast", None)
    rng = np.random.default_rng(8)
    nc, nz, n = robot.n_coordinates, robot.nzeta, 4
    wide = np.zeros((n, nc + nz + 1 + 3))
    wide[:, :nc] = robot.home + rng.uniform(-0.3, 0.3, (n, nc))
    wide[:, nc : nc + nz] = rng.uniform(-1.0, 1.0, (n, nz))
    wide[:, nc + nz + 1 :] = 99.0  # what a longer state holds beyond E
    times = np.linspace(0.0, 1.5, n)
    w = rng.integers(-40, 40, (n, robot.n_disturbance))
    out = loop.record(times, wide[:, : nc + nz + 1], w)
    for i in range(n):
        ref = controller(float(times[i]), wide[i, :nc], wide[i, nc : nc + nz], w[i].astype(float))
        assert _relative(out["tau"][i], ref.tau) < 1e-10
        for key in ("y", "yd", "e"):
            assert np.max(np.abs(out[key][i] - getattr(ref, key))) < 1e-9, key
        assert abs(out["cond"][i] - ref.cond) <= 1e-10 * ref.cond


def test_the_cache_folder_is_the_variables_else_the_users_cache(tmp_path, monkeypatch):
    """``cache_folder``: MM_PIN_KERNEL_CACHE when set (and not empty), else ``$XDG_CACHE_HOME/mm_pin/kernels``,
    else ``~/.cache/mm_pin/kernels``."""
    monkeypatch.setenv("MM_PIN_KERNEL_CACHE", str(tmp_path / "mine"))
    assert K.cache_folder() == tmp_path / "mine"
    monkeypatch.setenv("MM_PIN_KERNEL_CACHE", "")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert K.cache_folder() == tmp_path / "xdg" / "mm_pin" / "kernels"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert K.cache_folder() == tmp_path / "home" / ".cache" / "mm_pin" / "kernels"


def test_available_names_a_missing_casadi_or_missing_python_headers(tmp_path, monkeypatch):
    """``available`` says why no kernel can be built: CasADi not importable, or no Python.h where the
    interpreter's headers should be; with both and a compiler it is None."""
    import sysconfig

    assert K.available() is None
    paths = sysconfig.get_paths()
    with monkeypatch.context() as patch:
        patch.setattr(sysconfig, "get_paths", lambda: {**paths, "include": str(tmp_path)})
        assert K.available() == "Python's C headers (Python.h) are not installed"
    with monkeypatch.context() as patch:
        patch.setitem(sys.modules, "casadi", None)
        assert "CasADi is not installed" in K.available()
    assert K.available() is None


def test_a_kernel_workspace_reads_pinocchio_for_what_the_kernel_lacks():
    """KernelWorkspace: its terms are the kernel's (Pinocchio's to 1e-12) and leave the configuration in ``q``;
    frames, the potential energy and ``Pdot zeta`` come from one Pinocchio workspace of the robot, made on
    first use and kept; its repr names the kernel and the backend."""
    from mm_pin.workspace import Workspace

    robot = preset("table1")
    kernel = K.kernel_for(robot)
    work = K.KernelWorkspace(kernel)
    assert work.robot is robot and work.params is kernel.params and repr(work) == (
        f"KernelWorkspace({kernel.name!r}, backend='fast')")
    coords, zeta = robot.home + np.array([0.3, -0.2, 0.4, 0.1, 0.2, 0.5, -0.6]), np.array([0.5, -0.3, 0.8, 0.2])
    q = robot.configuration_from_coordinates(coords)
    rd, out = work.terms(coords, zeta)
    ref_rd, ref_out = evaluate(robot, q, zeta)
    assert np.array_equal(work.q, q)
    assert _relative(rd.P, ref_rd.P) < 1e-12 and _relative(out.Phi, ref_out.Phi) < 1e-12
    assert _relative(work.dynamics_at(coords, zeta).xi, ref_rd.xi) < 1e-12
    pinocchio = Workspace(robot)
    assert work.potential_energy(q) == pinocchio.potential_energy(q)
    assert np.array_equal(work.pdot_zeta(q, zeta), pinocchio.pdot_zeta(q, zeta))
    data = work.frames(q, zeta)
    end = robot.frame_end
    assert np.array_equal(data.oMf[end].translation, pinocchio.frames(q, zeta).oMf[end].translation)
    assert work.pinocchio() is work.pinocchio()


def _tiny_module_source(name: str) -> str:
    """The C source of an extension module ``name`` with nothing in it (compiles in well under a second)."""
    return ("#include <Python.h>\n"
            f"static struct PyModuleDef tiny = {{PyModuleDef_HEAD_INIT, \"{name}\", NULL, -1, NULL}};\n"
            f"PyMODINIT_FUNC PyInit_{name}(void) {{ return PyModule_Create(&tiny); }}\n")


def test_a_cached_kernel_is_an_extension_module_that_pythons_import_system_finds(tmp_path, monkeypatch):
    """``_load`` compiles a kernel into the cache as ``name`` + the interpreter's extension suffix, its
    checksum beside it: a file that Python's own finder takes for the module ``name`` in that folder; a
    later load (in a fresh process: the loaded modules forgotten) reads it from there without generating
    it again."""
    import importlib.machinery

    monkeypatch.setenv("MM_PIN_KERNEL_CACHE", str(tmp_path))
    monkeypatch.setattr(K, "_MODULES", {})
    monkeypatch.setattr(K, "_prelude", lambda functions: "")
    monkeypatch.setattr(K, "_wrapper", lambda name, functions: "")
    name, generated = "mmk_tiny_cache_test", []

    def generate() -> tuple[str, list]:
        generated.append(name)
        return _tiny_module_source(name), []

    module = K._load(name, generate)
    assert module.__name__ == name and generated == [name]
    finder = importlib.machinery.FileFinder(
        str(tmp_path), (importlib.machinery.ExtensionFileLoader, importlib.machinery.EXTENSION_SUFFIXES))
    spec = finder.find_spec(name)
    assert spec is not None and spec.origin is not None
    built = Path(spec.origin)
    assert built.name == name + importlib.machinery.EXTENSION_SUFFIXES[0]
    assert built.with_suffix(".sha256").read_text().strip() == K._digest(built)
    monkeypatch.setattr(K, "_MODULES", {})
    assert K._load(name, generate).__name__ == name and generated == [name]  # from the cache


def test_the_fast_sampled_loop_stopped_by_the_step_budget_says_so_and_where(monkeypatch):
    """The compiled sampled loop over the solver's step budget (MAX_SOLVER_STEPS, read at each run) ends
    ``solver_failed`` as the Python loop does, its message naming the guard and a time within the run."""
    import mm_pin.simulate as sim

    robot = MobileManipulator.paper()
    monkeypatch.setattr(sim, "MAX_SOLVER_STEPS", 0.24)
    res = simulate(robot, DecouplingController(robot), duration=0.1, dt=0.1, control_rate=10.0, backend="fast")
    assert res.metadata["backend"] == "fast" and res.status == "solver_failed"
    found = re.search(r"^the solver took more than 0\.24 steps by t=(\S+) s: the motion is far too fast", res.message)
    assert found is not None and 0.0 <= float(found.group(1)) <= 0.1
