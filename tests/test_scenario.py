"""The scenario a robot gets by default (:func:`mm_pin.scenario.scenario_for`): Simulation I's, carried to
the robot's own home state and, for a spatial arm, to a 3-D task line and push."""

from __future__ import annotations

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
