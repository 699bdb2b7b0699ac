"""Speed of the limit-aware controller's step beside the closed-form law's, per robot.

Run:  python benchmarks/bench_qp.py
For the paper's robot, TIAGo and the Panda on the platform it prints the median step [us] (from the
dynamics and outputs already evaluated at the state, as the simulator calls it) of

- the closed-form law (eqs. 11 + 13);
- the QP controller where the closed-form law is inside every bound (its short cut: the law, and
  the bound check);
- the QP solved at the same state with no bound active (``always_solve``: stage 1, and stage 2 for
  the redundant arms);
- the QP solved at a state where torque bounds are active (every effort limit at 60 % of the
  closed-form law's largest torque there).

The four are timed in turns (``_timing.median_times``) so that the machine's load affects them alike.
"""

from __future__ import annotations

import functools

import numpy as np
from _timing import median_times

from mm_pin import MobileManipulator
from mm_pin.control import DecouplingController
from mm_pin.dynamics import evaluate
from mm_pin.limits import limits_of
from mm_pin.qp import LimitAwareController
from mm_pin.scenario import scenario_for
from mm_pin.trajectory import Line

ROBOTS = ("paper", "tiago", "panda-on-platform")
NUMBER, REPEAT = 200, 11


def _times(name: str) -> dict[str, float]:
    """Median step [us] of the four controllers at one state of robot ``name``."""
    robot = MobileManipulator.from_name(name)
    sc = scenario_for(robot)
    task = Line(sc.line_start, sc.line_velocity)
    coords = np.array(sc.initial_coordinates, dtype=float)
    coords[3 + 2:] += 0.05
    zeta = np.full(robot.nzeta, 0.2)
    w = np.full(robot.n_disturbance, 20.0)
    rd, out = evaluate(robot, robot.configuration_from_coordinates(coords), zeta)
    closed = DecouplingController(robot, task)
    closed.reset(coords)
    tau = closed.step(0.5, coords, zeta, w, rd, out).tau
    tight_limits = limits_of(robot, "none").with_effort(0.6 * np.max(np.abs(tau)))
    ctrls = {"closed": closed,
             "short": LimitAwareController(robot, task, limits="none"),
             "solved": LimitAwareController(robot, task, limits="none", always_solve=True),
             "active": LimitAwareController(robot, task, limits=tight_limits)}
    for ctrl in ctrls.values():
        ctrl.reset(coords)
    ctrls["active"].step(0.5, coords, zeta, w, rd, out)
    assert ctrls["active"].last["tau_active"].any()  # type: ignore[attr-defined]
    fns = {key: functools.partial(ctrl.step, 0.5, coords, zeta, w, rd, out) for key, ctrl in ctrls.items()}
    return {k: v * 1e6 for k, v in median_times(fns, number=NUMBER, repeat=REPEAT).items()}


def main() -> None:
    print(f"{'robot':<20} {'closed form':>12} {'QP short cut':>13} {'QP solved':>10} {'QP, bounds active':>18}  [us]")
    for name in ROBOTS:
        us = _times(name)
        print(f"{name:<20} {us['closed']:12.1f} {us['short']:13.1f} {us['solved']:10.1f} {us['active']:18.1f}"
              f"   (solved / closed form: {us['solved'] / us['closed']:.1f}x)")


if __name__ == "__main__":
    main()
