"""The scenario a robot gets by default (:func:`mm_pin.scenario.scenario_for`): Simulation I's, carried to
the robot's own home state and, for a spatial arm, to a 3-D task line and push."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np

from mm_pin.scenario import SIMULATION_I, scenario_for


def _robot(**kwargs) -> SimpleNamespace:
    """The attributes ``scenario_for`` reads of a robot that is no preset."""
    return SimpleNamespace(**{"preset": None, "planar": False, "n_arm": 3, "n_end": 3,
                              "home": np.linspace(0.0, 0.8, 9), **kwargs})


def test_a_spatial_arm_follows_simulation_one_s_line_in_the_plane_at_a_height():
    """A spatial arm that is no preset starts from its home state and follows Simulation I's task line in
    the plane (its start and velocity), at a height and with no vertical speed, Simulation I's gains, window
    and length kept; its push adds a vertical component."""
    robot = _robot()
    sc = scenario_for(robot)
    assert sc.initial_coordinates == tuple(robot.home)
    assert sc.line_start[:2] == SIMULATION_I.line_start and len(sc.line_start) == 3 and sc.line_start[2] > 0.0
    assert sc.line_velocity == (*SIMULATION_I.line_velocity, 0.0)
    assert len(sc.force) == 5
    assert (sc.kp, sc.kv, sc.window, sc.duration) == (SIMULATION_I.kp, SIMULATION_I.kv, SIMULATION_I.window,
                                                      SIMULATION_I.duration)


def test_a_planar_end_point_keeps_simulation_one_from_its_home_and_the_papers_kind_keeps_it_whole():
    """A robot whose end point moves in the plane (two output rows) but has another arm keeps Simulation I
    from its own home state; a planar two-joint arm (the paper's kind) gets Simulation I as it is."""
    home = np.linspace(0.0, 0.6, 8)
    sc = scenario_for(_robot(n_arm=3, n_end=2, home=home))
    assert sc.initial_coordinates == tuple(home)
    assert (sc.line_start, sc.line_velocity, sc.force) == (SIMULATION_I.line_start, SIMULATION_I.line_velocity,
                                                           SIMULATION_I.force)
    assert scenario_for(_robot(planar=True, n_arm=2, n_end=2, home=home)) is SIMULATION_I


def test_simulation_one_runs_on_the_plant_it_is_given_and_controls_with_the_robot(monkeypatch):
    """``simulation_one(robot, plant=other)`` integrates ``other`` (a loaded robot) while the laws are
    built from ``robot``; without ``plant`` it integrates ``robot`` itself."""
    import mm_pin.simulate as sim
    from mm_pin import MobileManipulator
    from mm_pin.scenario import simulation_one

    robot = MobileManipulator.paper()
    loaded = robot.with_payload(1.0)
    calls = []
    def fake_simulate(plant, controller, **kw):
        calls.append((plant, controller))
        return SimpleNamespace(status="completed")

    monkeypatch.setattr(sim, "simulate", fake_simulate)
    simulation_one(robot, SIMULATION_I, cases=("disturbed",), plant=loaded)
    simulation_one(robot, SIMULATION_I, cases=("disturbed",))
    assert calls[0][0] is loaded and calls[0][1].robot is robot
    assert calls[1][0] is robot


def _fake_run(t, observer=None):
    """The attributes :func:`mm_pin.scenario.summarize` reads of a completed run, no energy record."""
    n = len(t)
    return SimpleNamespace(status="completed", completed=True, stop_time=float(t[-1]), message="", t=t,
                           e=np.zeros((n, 4)), energy=np.full(n, np.nan), nfev=0, wall_time=0.0,
                           constraint_residual=lambda: 0.0, decoupling_residual=lambda other: 0.0,
                           observer=observer)


def test_the_settled_observer_error_leaves_out_the_transient_after_each_window_edge():
    """``observer_settled_estimate_error_Nm`` skips ``5/K_O`` after *both* edges of the push window (the
    estimate's lag at the push's start and at its end), and nothing else: a large error just after either
    edge is only in the peak, an error just before an edge or after the settling time is in both."""
    from mm_pin.scenario import summarize

    scenario = dataclasses.replace(SIMULATION_I, window=(1.0, 2.0), observer_gain=50.0)  # settles in 0.1 s
    t = np.round(np.arange(0.0, 3.0 + 1e-9, 0.01), 10)
    error = np.full(len(t), 0.1)
    error[np.flatnonzero(np.isclose(t, 1.05))] = 7.0  # within the first edge's transient
    error[np.flatnonzero(np.isclose(t, 2.05))] = 5.0  # within the second edge's transient
    zero = np.zeros((len(t), 4))
    for when, value in ((0.95, 0.3), (1.2, 0.4), (2.2, 0.5)):  # outside both transients
        err = error.copy()
        err[np.flatnonzero(np.isclose(t, when))] = value
        est = _fake_run(t, observer={"r": np.column_stack([err, zero[:, :3]]), "Dw": zero})
        summary = summarize({"estimated": est, "undisturbed": _fake_run(t)}, scenario)
        assert summary["observer_max_estimate_error_Nm"] == 7.0
        assert summary["observer_settled_estimate_error_Nm"] == value
