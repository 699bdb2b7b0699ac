"""Speed of the limit-aware controller's step beside the closed-form law's, per robot.

Run:  python benchmarks/bench_qp.py [--runs] [--backends [--repeat N]] [--only-backends]
For the paper's robot, TIAGo and the Panda on the platform it prints the median step [us] (from the
dynamics and outputs already evaluated at the state, as the simulator calls it) of

- the closed-form law (eqs. 11 + 13);
- the QP controller with limits the closed-form law keeps at that state (its short cut: the law,
  and the bound check). The state is a start of the robot's scenario, where TIAGo's law breaks its
  URDF limits: so the limits of these three columns are the URDF's with effort and velocity x10;
- the QP solved at the same state with no bound active (``always_solve``): the task as an equality,
  from the last step's active set, checked for optimality (``mm_pin.qp`` module docstring);
- the same QP solved by proxsuite at every step (``guess_active_set=False``);
- the QP at a state where torque bounds are active (every effort limit at 60 % of the closed-form
  law's largest torque there), from the last step's active set.

The five are timed in turns (``_timing.median_times``) so that the machine's load affects them alike.
``--runs`` adds, per robot, the median controller step over a whole pushed run with the URDF's
limits (every call the simulator makes, the integrator's trial stages included), closed form beside
QP, and how the QP's steps were answered.
``--backends`` adds, per robot, the wall time of that pushed run with the QP on both backends (medians of
``--repeat`` runs, in turns): its loop stays in Python and its solver is proxsuite either way; ``fast`` reads
the terms ``P, xi, D, y, Phi, Phidot zeta`` from the compiled kernel (``mm_pin.kernel.KernelWorkspace``)
instead of Pinocchio. It prints the largest difference of the states between the two runs too.
"""

from __future__ import annotations

import argparse
import functools
import statistics
import time
from typing import Any

import numpy as np
from _timing import median_times

from mm_pin import MobileManipulator
from mm_pin.control import DecouplingController
from mm_pin.disturbance import Pulse
from mm_pin.dynamics import evaluate
from mm_pin.limits import limits_of
from mm_pin.qp import LimitAwareController
from mm_pin.scenario import scenario_for
from mm_pin.simulate import simulate
from mm_pin.trajectory import Line

ROBOTS = ("paper", "tiago", "panda-on-platform")
NUMBER, REPEAT = 200, 11


def _times(name: str) -> dict[str, float]:
    """Median step [us] of the five controllers at one state of robot ``name``."""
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
    urdf = limits_of(robot, "urdf").scaled(effort=10.0, velocity=10.0)
    tight_limits = limits_of(robot, "none").with_effort(0.6 * np.max(np.abs(tau)))
    ctrls = {"closed": closed,
             "short": LimitAwareController(robot, task, limits=urdf),
             "solved": LimitAwareController(robot, task, limits=urdf, always_solve=True),
             "proxsuite": LimitAwareController(robot, task, limits=urdf, always_solve=True, guess_active_set=False),
             "active": LimitAwareController(robot, task, limits=tight_limits)}
    for ctrl in ctrls.values():
        ctrl.reset(coords)
    for key in ("short", "solved", "proxsuite", "active"):
        ctrls[key].step(0.5, coords, zeta, w, rd, out)
    last = {key: ctrls[key].last for key in ("short", "solved", "proxsuite", "active")}  # type: ignore[attr-defined]
    assert last["short"]["solver"] == "closed-form", "the closed-form law is not inside the limits here"
    assert last["solved"]["solver"] == "qp" and not last["solved"]["tau_active"].any()
    assert not last["solved"]["acc_active"].any()
    assert last["active"]["tau_active"].any()
    fns = {key: functools.partial(ctrl.step, 0.5, coords, zeta, w, rd, out) for key, ctrl in ctrls.items()}
    return {k: v * 1e6 for k, v in median_times(fns, number=NUMBER, repeat=REPEAT).items()}


def _timed(ctrl: DecouplingController) -> list[float]:
    """Time every step of ``ctrl`` from now on (its ``step`` wrapped on the instance); the samples [s]."""
    samples: list[float] = []
    step = ctrl.step

    def timed_step(*args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        try:
            return step(*args, **kwargs)
        finally:
            samples.append(time.perf_counter() - start)

    ctrl.step = timed_step  # type: ignore[method-assign]
    return samples


def _run_times(name: str) -> str:
    """Median step [us] over one pushed run with the URDF's limits, closed form beside the QP."""
    robot = MobileManipulator.from_name(name)
    sc = scenario_for(robot)
    task = Line(sc.line_start, sc.line_velocity)
    push = Pulse(sc.force, *sc.window)
    out = {}
    qp = LimitAwareController(robot, task, limits="urdf")
    for key, ctrl in (("closed", DecouplingController(robot, task)), ("qp", qp)):
        samples = _timed(ctrl)
        run = simulate(robot, ctrl, disturbance=push, initial_coordinates=sc.initial_coordinates,
                       duration=min(sc.duration, 3.0), backend="reference")  # both step through Python
        out[key] = (statistics.median(samples) * 1e6, len(samples), run.status)
    stages = [*qp._kept.values(), *qp._stage1.values(), *qp._stage2.values()]
    guessed = sum(s.guessed for s in stages)
    solver_calls = sum(s.solver_calls for s in stages)
    unpolished = sum(s.unpolished for s in stages)
    (tc, nc, sc_), (tq, nq, sq) = out["closed"], out["qp"]
    return (f"{name:<20} closed form {tc:7.1f} us ({nc} calls, {sc_})   QP {tq:7.1f} us ({nq} calls, {sq}): "
            f"{tq / tc:.1f}x; steps {qp.counts}; stage solves from the guessed active set {guessed}, "
            f"by proxsuite {solver_calls} (its own answer kept, unpolished: {unpolished})")


def _backend_times(name: str, repeat: int) -> str:
    """Median wall time [s] of one pushed QP run on each backend, and the largest state difference."""
    robot = MobileManipulator.from_name(name)
    sc = scenario_for(robot)
    task = Line(sc.line_start, sc.line_velocity)
    push = Pulse(sc.force, *sc.window)
    walls: dict[str, list[float]] = {"reference": [], "fast": []}
    runs = {}
    for _ in range(repeat):
        for backend in walls:
            qp = LimitAwareController(robot, task, limits="urdf")
            start = time.perf_counter()
            runs[backend] = simulate(robot, qp, disturbance=push, initial_coordinates=sc.initial_coordinates,
                                     duration=min(sc.duration, 3.0), backend=backend)
            walls[backend].append(time.perf_counter() - start)
    a, b = runs["reference"], runs["fast"]
    n = min(len(a.t), len(b.t))
    gap = max(float(np.max(np.abs(a.coords[:n] - b.coords[:n]))), float(np.max(np.abs(a.zeta[:n] - b.zeta[:n]))))
    ref, fast = statistics.median(walls["reference"]), statistics.median(walls["fast"])
    return (f"{name:<20} QP run: Pinocchio terms {ref:6.3f} s, kernel terms {fast:6.3f} s ({ref / fast:.2f}x; "
            f"compiled={b.metadata['compiled']!r}); states within {gap:.1e}; {a.status}/{b.status}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", action="store_true", help="also time every step of a whole run per robot")
    parser.add_argument("--backends", action="store_true", help="also time a whole QP run on both backends")
    parser.add_argument("--only-backends", action="store_true", help="only the --backends table")
    parser.add_argument("--repeat", type=int, default=5, help="runs per backend for --backends (default 5)")
    args = parser.parse_args()
    if args.repeat < 1:
        parser.error("--repeat must be at least 1")
    if args.only_backends:
        for name in ROBOTS:
            print(_backend_times(name, args.repeat))
        return
    print(f"{'robot':<20} {'closed form':>12} {'QP short cut':>13} {'QP solved':>10} {'by proxsuite':>13} "
          f"{'bounds active':>14}  [us]")
    for name in ROBOTS:
        us = _times(name)
        print(f"{name:<20} {us['closed']:12.1f} {us['short']:13.1f} {us['solved']:10.1f} {us['proxsuite']:13.1f} "
              f"{us['active']:14.1f}   (solved / closed form: {us['solved'] / us['closed']:.1f}x, "
              f"bounds active / closed form: {us['active'] / us['closed']:.1f}x)")
    if args.runs:
        for name in ROBOTS:
            print(_run_times(name))
    if args.backends:
        for name in ROBOTS:
            print(_backend_times(name, args.repeat))


if __name__ == "__main__":
    main()
