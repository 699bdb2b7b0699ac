"""A run that measures nothing says so: a decoupled case stopped at t = 0 or before its push."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from mm_pin import MobileManipulator
from mm_pin.cli import main
from mm_pin.scenario import SIMULATION_I, run_failure, simulation_one, summarize

#: Simulation I from a stretched arm (theta2 = 0): Phi's arm block is singular at t = 0.
SINGULAR_START = dataclasses.replace(SIMULATION_I, initial_coordinates=(0.0, -0.15, 0.0, 0.0, 0.0, math.pi / 4, 0.0))


@pytest.fixture(scope="module")
def paper() -> MobileManipulator:
    return MobileManipulator.paper()


def _summarizable(n: int = 2, **fields):
    """A stand-in for a run's result with what :func:`summarize` reads of every case: ``n`` samples of a
    completed case with zero errors and energy and a push of 1 N, unless ``fields`` say otherwise."""
    from types import SimpleNamespace

    import numpy as np

    case = dict(completed=True, status="completed", stop_time=1.0, message="", t=np.linspace(0.0, 1.0, n),
                e=np.zeros((n, 2)), energy=np.zeros(n), w=np.ones((n, 4)), nfev=4, wall_time=0.01,
                power_balance_residual=lambda: 0.0, constraint_residual=lambda: 0.0)
    return SimpleNamespace(**{**case, **fields})


def test_a_singular_start_is_a_failure_with_its_reason(paper):
    """Both decoupled cases stop singular at t = 0; the failure line names the case, the time, the
    condition number and what to change, and the push-window warning does not blame the window."""
    results = simulation_one(paper, SINGULAR_START, cases=("disturbed", "undisturbed"))
    assert results["disturbed"].status == "singular" and results["disturbed"].stop_time == 0.0
    line = run_failure(results, SINGULAR_START)
    assert line.startswith("the disturbed case stopped singular at t = 0: decoupling matrix Phi is singular")
    assert "condition number" in line and "choose a start posture" in line and "\n" not in line
    summary = summarize(results, SINGULAR_START)
    assert summary["failure"] == line and summary["warnings"] == []


def test_a_completed_run_is_no_failure(paper):
    """A run that completes (here a short one) has an empty failure line."""
    short = dataclasses.replace(SIMULATION_I, duration=0.3)
    results = simulation_one(paper, short, cases=("disturbed", "undisturbed"))
    assert run_failure(results, short) == ""


def test_cli_exits_nonzero_with_the_reason_last_and_draws_nothing(tmp_path, capsys, monkeypatch):
    """``mm-pin simulate`` of a run singular at t = 0 exits 1, its last stderr line is the reason,
    the table says the residual is not measured, and no figure or replay is written."""
    import mm_pin.scenario

    monkeypatch.setattr(mm_pin.scenario, "scenario_for", lambda robot: SINGULAR_START)
    code = main(["simulate", "--out", str(tmp_path), "--quiet"])
    captured = capsys.readouterr()
    assert code == 1
    last = captured.err.strip().splitlines()[-1]
    assert last.startswith("mm-pin: error: the disturbed case stopped singular at t = 0")
    assert "not measured" in captured.out and "0.000e+00" not in captured.out
    assert not list(tmp_path.glob("fig*.png")) and not (tmp_path / "replay.html").exists()
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["failure"] == last.removeprefix("mm-pin: error: ")
    assert (tmp_path / "manifest.json").is_file()


def test_an_interrupted_case_is_no_failure():
    """A decoupled case stopped by Ctrl-C before its push is ``interrupted``, not a run that measured
    nothing: the failure line stays empty (the command line reports the interruption itself)."""
    from types import SimpleNamespace

    stopped = SimpleNamespace(completed=False, status="interrupted", stop_time=0.5, message="interrupted at t=0.5 s")
    assert run_failure({"disturbed": stopped, "undisturbed": stopped}, SIMULATION_I) == ""


def test_a_case_stopped_after_its_scenarios_push_began_is_no_failure():
    """The summary judges a stopped case against the run's own push window: a case that stopped
    singular at t = 0.5 s, after its scenario's push began at 0.1 s, measured something (no failure),
    though it would have stopped before Simulation I's push (1 < t < 2 s)."""
    import numpy as np

    scenario = dataclasses.replace(SIMULATION_I, window=(0.1, 0.3), duration=1.0)
    stopped = _summarizable(3, completed=False, status="singular", stop_time=0.5, message="Phi is singular",
                            t=np.array([0.0, 0.25, 0.5]), w=np.ones((3, 5)), nfev=10)
    assert summarize({"disturbed": stopped}, scenario)["failure"] == ""
    assert run_failure({"disturbed": stopped}, SIMULATION_I) == (
        "the disturbed case stopped singular at t = 0.5 s, before its push (1 < t < 2 s): Phi is singular; choose a "
        "start posture away from the arm's singularities and a task the arm can reach from it (a scenario file's "
        "[start] and [task], see mm-pin init)")


def test_a_case_stopped_at_the_instant_its_push_begins_measured_nothing():
    """The push acts for t strictly after window[0]: a case that stopped (here solver_failed) exactly at
    t = window[0] was never pushed, so it is a failure, with the hint for a failed solve; one that stopped
    just after is not."""
    from types import SimpleNamespace

    def stopped_at(t: float) -> SimpleNamespace:
        return SimpleNamespace(completed=False, status="solver_failed", stop_time=t, message="step size too small")

    assert run_failure({"undisturbed": stopped_at(1.0)}, SIMULATION_I) == (
        "the undisturbed case stopped solver_failed at t = 1 s, before its push (1 < t < 2 s): step size too small; "
        "lower the gains or the push, or choose another start posture")
    assert run_failure({"undisturbed": stopped_at(1.0 + 1e-9)}, SIMULATION_I) == ""


def test_a_bad_control_rate_with_an_observer_is_refused_naming_it(paper):
    """With the estimated case, a control rate that is not positive is refused before any run, naming
    ``control_rate`` and its unit."""
    from mm_pin.errors import InputError

    with pytest.raises(InputError, match=r"^control_rate must be a finite number > 0 \[1/s\], got -5"):
        simulation_one(paper, SIMULATION_I, cases=("estimated",), control_rate=-5.0)


def test_a_bad_observer_gain_with_a_control_rate_is_refused_naming_it(paper):
    """With the estimated case and a control rate, an observer gain that is not positive is refused before
    any run by an InputError naming the observer gain and its unit."""
    from mm_pin.errors import InputError

    scenario = dataclasses.replace(SIMULATION_I, observer_gain=-1.0)
    with pytest.raises(InputError, match=r"^observer gain \[1/s\] must be a positive number or 4 positive numbers"):
        simulation_one(paper, scenario, cases=("estimated",), control_rate=100.0)


def test_a_push_that_never_acts_is_a_warning_of_the_summary():
    """A disturbed case whose recorded push is zero throughout (its window outside the run) gets a
    warning that names the window, the run's length and the force; a push that acts gets none."""
    import numpy as np

    scenario = dataclasses.replace(SIMULATION_I, window=(7.0, 8.0), duration=1.0)
    quiet = summarize({"disturbed": _summarizable(w=np.zeros((2, 4)))}, scenario)
    assert quiet["warnings"] == [
        "the disturbance never acts within the run (window [7.0, 8.0] s, run of 1 s, force [100.0, 100.0, 100.0, "
        "100.0] N): the decoupling residual measures nothing"]
    assert summarize({"disturbed": _summarizable(w=np.ones((2, 4)))}, scenario)["warnings"] == []


def test_the_summarys_deviations_compare_each_case_with_the_undisturbed_one():
    """``summary.json``'s decoupling residual is the disturbed case's deviation from the undisturbed one, and
    the uncompensated and estimated deviations are those cases' own deviations from the undisturbed one,
    each under its own key."""
    from types import SimpleNamespace

    import numpy as np

    deviation = {"disturbed": 1e-10, "uncompensated": 0.2, "estimated": 3e-4}

    def case(name: str) -> SimpleNamespace:
        return _summarizable(
            name=name, stop_time=4.0, t=np.array([0.0, 4.0]), e=np.zeros((2, 4)), observer=None,
            names=SimpleNamespace(inputs=("tau_r", "tau_l", "tau1", "tau2")),
            decoupling_residual=lambda other: deviation[name] if other.name == "undisturbed" else math.nan,
            state_decoupling_residual=lambda other: 2.0 * deviation[name] if other.name == "undisturbed" else math.nan,
            max_torque_change=lambda other: np.full(4, 5.0))

    runs = {name: case(name) for name in ("disturbed", "undisturbed", "uncompensated", "estimated")}
    summary = summarize(runs, SIMULATION_I)
    assert summary["max_decoupling_residual_m"] == 1e-10 and summary["max_state_decoupling_residual"] == 2e-10
    assert summary["uncompensated_max_deviation_m"] == 0.2 and summary["estimated_max_deviation_m"] == 3e-4
    assert summary["peak_torque_change_Nm"] == {"tau_r": 5.0, "tau_l": 5.0, "tau1": 5.0, "tau2": 5.0}
