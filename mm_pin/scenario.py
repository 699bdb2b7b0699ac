"""Simulation I of the seed paper (section IV) as data: initial state, task, gains, disturbance.

The same three cases run on any robot: :func:`scenario_for` gives a preset's own
Simulation-I-like scenario (a straight 3-D line of the end point for a spatial arm).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from .observer import DEFAULT_OBSERVER_GAIN
from .params import SIMULATION_I_START
from .robots import preset_spec

if TYPE_CHECKING:
    from .model import MobileManipulator

__all__ = ["Scenario", "SIMULATION_I", "CASES", "simulation_one", "summarize", "scenario_for", "run_failure"]


@dataclass(frozen=True)
class Scenario:
    """A Simulation-I-like scenario.

    Attributes:
        initial_coordinates: ``(x0, y0, phi, theta_r, theta_l, q_1 ... q_n)`` [m, rad];
            the paper's ``(x0, y0, phi, theta_r, theta_l, theta1, theta2)``.
        line_start: ``p_d(0)`` of the straight task line, eq. (15) [m] (2-D, or 3-D for a
            spatial arm).
        line_velocity: ``dp_d/dt`` of the task line [m/s].
        force: ``w`` while the disturbance acts, ``[Fv_x, Fv_y, Fr_x, Fr_y(, Fr_z)]`` [N].
        window: ``(t1, t2)``, the disturbance acts for ``t1 < t < t2`` [s].
        kp: Proportional gain on every output [1/s^2].
        kv: Derivative gain on every output [1/s].
        duration: Length of the run [s].
        observer_gain: ``K_O`` [1/s] of the momentum observer in the ``estimated`` case
            (:data:`mm_pin.observer.DEFAULT_OBSERVER_GAIN`: a 10 ms time constant).
    """

    initial_coordinates: tuple[float, ...] = SIMULATION_I_START
    line_start: tuple[float, ...] = (0.6, 0.0)
    line_velocity: tuple[float, ...] = (0.5, 0.5)
    force: tuple[float, ...] = (100.0, 100.0, 100.0, 100.0)
    window: tuple[float, float] = (1.0, 2.0)
    kp: float = 25.0
    kv: float = 10.0
    duration: float = 6.0
    observer_gain: float = DEFAULT_OBSERVER_GAIN


#: The paper's Simulation I with the project's documented gains ``Kp = 25``, ``Kv = 10``.
SIMULATION_I = Scenario()


CASES = ("disturbed", "undisturbed", "uncompensated", "estimated")


def scenario_for(robot: MobileManipulator) -> Scenario:
    """The Simulation-I-like scenario of a robot: Simulation I for the paper's robot (and any
    planar two-joint arm); for a
    preset (:mod:`mm_pin.robots`) its home state at rest, its 3-D task line and its push for
    ``1 < t < 2`` s with Simulation I's gains and duration; else Simulation I's task and push
    from the robot's ``home`` state (with a 3-D line and push for a spatial arm)."""
    if robot.preset is not None:
        spec = preset_spec(robot.preset)
        return dataclasses.replace(SIMULATION_I, initial_coordinates=tuple(robot.home.tolist()),
                                   line_start=spec.line_start, line_velocity=spec.line_velocity, force=spec.force)
    if robot.planar and robot.n_arm == 2:  # the paper's kind of robot: Simulation I as it is
        return SIMULATION_I
    if robot.n_end == 2:
        return dataclasses.replace(SIMULATION_I, initial_coordinates=tuple(robot.home))
    return dataclasses.replace(SIMULATION_I, initial_coordinates=tuple(robot.home), line_start=(0.6, 0.0, 0.8),
                               line_velocity=(0.5, 0.5, 0.0), force=(100.0, 100.0, 20.0, 20.0, 20.0))


def simulation_one(
    robot: MobileManipulator | None = None,
    scenario: Scenario | None = None,
    *,
    cases: tuple[str, ...] = CASES,
    progress_factory: Any = None,
    plant: MobileManipulator | None = None,
    task: Any = None,
    **options: Any,
) -> dict:
    """Run Simulation I's cases and return ``{case: SimulationResult}``.

    Cases: ``disturbed`` (decoupling on, the pulse acts and is measured), ``undisturbed`` (no
    pulse), ``uncompensated`` (the pulse acts, the ``gamma(x) w`` term of eq. (13) is off),
    ``estimated`` (the pulse acts, nothing measures it: a momentum observer's estimate of
    ``D w``, gain ``scenario.observer_gain``, takes the place of ``D w`` in the law).

    Args:
        robot: The plant (default: the paper's robot).
        scenario: Initial state, task, gains, disturbance, duration (default:
            :func:`scenario_for` the robot, Simulation I for the paper's).
        cases: Which cases to run.
        progress_factory: ``case -> progress callback`` (see :func:`mm_pin.simulate.simulate`).
        plant: The plant when it differs from the controllers' model ``robot`` (a model
            mismatch: ``robot.with_payload(...)``, ``robot.with_scaled_inertias(...)``).
        task: The desired trajectory ``p_d(t)`` (a :mod:`mm_pin.trajectory` object) instead of
            the scenario's line (a scenario file's circle or hold-still task).
        **options: ``controller="closed-form" | "qp"`` (:func:`mm_pin.qp.make_controller`) with
            ``controller_options`` (the limit-aware controller's ``limits``, ``grip``,
            ``singularity``...); the rest passed to :func:`mm_pin.simulate.simulate` (``dt``, ``rtol``, ``method``,
            ``control_rate``, ``delay``, ``noise``, ``torque_limit``...) and ``paper_D``,
            ``cond_limit`` and the posture options to the controller. A ``noise`` is restarted
            from its seed for each case, so every case sees the same draws.
    """
    from .disturbance import Pulse
    from .errors import InputError
    from .model import MobileManipulator
    from .observer import MomentumObserver, check_sampling
    from .qp import make_controller
    from .simulate import simulate
    from .trajectory import Line
    from .vectors import positive_gains, positive_number

    robot = robot if robot is not None else MobileManipulator.paper()
    scenario = scenario if scenario is not None else scenario_for(robot)
    unknown = [c for c in cases if c not in CASES]
    if unknown:
        raise InputError(f"unknown Simulation I cases {unknown}; choose from {list(CASES)}")
    controller_opts = {k: options.pop(k) for k in ("paper_D", "cond_limit", "posture", "posture_kp", "posture_kv")
                       if k in options}
    kind = options.pop("controller", "closed-form")
    controller_opts.update(options.pop("controller_options", None) or {})
    pulse = Pulse(scenario.force, *scenario.window)
    task = task if task is not None else Line(scenario.line_start, scenario.line_velocity)
    if "estimated" in cases and options.get("control_rate") is not None:  # before the first case, not the last
        check_sampling(positive_gains("observer gain [1/s]", scenario.observer_gain, robot.nzeta),
                       positive_number("control_rate", options["control_rate"], "1/s"))
    out = {}
    for case in cases:
        observer = MomentumObserver(robot, scenario.observer_gain) if case == "estimated" else None
        controller = make_controller(
            kind, robot, task, kp=scenario.kp, kv=scenario.kv, compensate=(case != "uncompensated"),
            disturbance_estimate=observer, **controller_opts
        )
        out[case] = simulate(
            plant if plant is not None else robot,
            controller,
            disturbance=None if case == "undisturbed" else pulse,
            initial_coordinates=scenario.initial_coordinates,
            duration=scenario.duration,
            progress=progress_factory(case) if progress_factory else None,
            metadata={"case": case, "scenario": dataclasses.asdict(scenario)},
            **options,
        )
        if out[case].status == "interrupted":  # Ctrl-C: keep what was computed, run no more cases
            break
    return out


#: The decoupled cases whose comparison is the run's point: if either stops before the push, nothing is measured.
DECOUPLED_CASES = ("disturbed", "undisturbed")


def run_failure(results: dict, scenario: Scenario = SIMULATION_I) -> str:
    """Why a run measured nothing, in one line, or ``""``: a decoupled case (``disturbed`` or
    ``undisturbed``) that stopped (``singular``, ``solver_failed``) at ``t = 0`` or before its push
    begins (``t <= window[0]``), where the two cases cannot differ yet and their decoupling
    residual of 0 m would read like a success. The line gives the case, the time, the reason and
    what to change."""
    t1, t2 = scenario.window
    for case in DECOUPLED_CASES:
        res = results.get(case)
        if res is None or res.completed or res.status == "interrupted":
            continue
        stop = float(res.stop_time)
        if stop > t1:
            continue
        when = "at t = 0" if stop <= 0.0 else f"at t = {stop:.3g} s, before its push ({t1:g} < t < {t2:g} s)"
        if res.status == "singular":
            hint = ("choose a start posture away from the arm's singularities and a task the arm can reach from it "
                    "(a scenario file's [start] and [task], see mm-pin init)")
        else:
            hint = "lower the gains or the push, or choose another start posture"
        return f"the {case} case stopped {res.status} {when}: {res.message}; {hint}"
    return ""


def summarize(results: dict, scenario: Scenario = SIMULATION_I) -> dict:
    """The numbers of ``summary.json``: statuses, decoupling residual, uncompensated and
    estimated (observer) deviations, torque change caused by the disturbance, final errors,
    quality residuals."""
    import numpy as np

    summary: dict = {"scenario": dataclasses.asdict(scenario), "cases": {}, "warnings": []}
    for name, res in results.items():
        summary["cases"][name] = {
            "status": res.status,
            "stop_time": res.stop_time,
            "message": res.message,
            "final_errors": res.e[-1].tolist(),
            "max_abs_error_after_3s": (
                float(np.nanmax(np.abs(res.e[res.t >= 3.0]))) if np.any(res.t >= 3.0) else None
            ),
            # None where the plant keeps no energy record (contact physics dissipates; see docs/mujoco.md)
            "power_balance_residual_J": (res.power_balance_residual() if np.all(np.isfinite(res.energy))
                                         else None),
            "heading_constraint_residual_rad": res.constraint_residual(),
            "rhs_evaluations": res.nfev,
            "wall_time_s": res.wall_time,
        }
    summary["failure"] = run_failure(results, scenario)
    pushed = results.get("disturbed")
    if pushed is not None and len(pushed.w) and not np.any(pushed.w) and not summary["failure"]:
        summary["warnings"].append(
            f"the disturbance never acts within the run (window {list(scenario.window)} s, run of "
            f"{scenario.duration:g} s, force {list(scenario.force)} N): the decoupling residual measures nothing")
    if "disturbed" in results and "undisturbed" in results:
        d, u = results["disturbed"], results["undisturbed"]
        summary["max_decoupling_residual_m"] = d.decoupling_residual(u)
        summary["max_state_decoupling_residual"] = d.state_decoupling_residual(u)
        summary["peak_torque_change_Nm"] = dict(zip(d.names.inputs,
                                                    d.max_torque_change(u).tolist(), strict=True))
    if "uncompensated" in results and "undisturbed" in results:
        summary["uncompensated_max_deviation_m"] = results["uncompensated"].decoupling_residual(results["undisturbed"])
    if "estimated" in results and "undisturbed" in results:
        est = results["estimated"]
        summary["estimated_max_deviation_m"] = est.decoupling_residual(results["undisturbed"])
        if est.observer is not None:
            # The estimate lags each jump of D w by a first-order transient (time constant 1/K_O);
            # its error once settled, 5/K_O after the window's edges, says how good the estimate is.
            settle = 5.0 / scenario.observer_gain
            settled = np.ones(len(est.t), dtype=bool)
            for edge in scenario.window:
                settled &= ~((est.t >= edge) & (est.t <= edge + settle))
            error = np.abs(est.observer["r"] - est.observer["Dw"])
            summary["observer_max_estimate_error_Nm"] = float(np.max(error))
            summary["observer_settled_estimate_error_Nm"] = float(np.max(error[settled]))
    return summary
