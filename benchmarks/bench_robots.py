"""How the cost grows with the robot: the paper's robot, TIAGo and the Panda on the paper's platform.

Run:  python benchmarks/bench_robots.py [--runs N]
Prints, per robot, median times of the bare Pinocchio calls one evaluation needs
(``computeAllTerms`` + the frame Jacobians of P0, the end point and P_r), of
``reduced_dynamics``, of one controller step (state -> torque, dynamics and outputs
included) and its ratio to those Pinocchio calls, and of one simulated case of the robot's
Simulation-I-like scenario (disturbed, 6 s, DOP853 rtol 1e-10).
"""

import argparse
import statistics
import time

import numpy as np
import pinocchio as pin
from _timing import median_times

from mm_pin import MobileManipulator
from mm_pin.control import DecouplingController
from mm_pin.disturbance import Pulse
from mm_pin.dynamics import evaluate, reduced_dynamics
from mm_pin.scenario import scenario_for
from mm_pin.simulate import simulate
from mm_pin.trajectory import Line

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
ROBOTS = ("paper", "tiago", "panda-on-platform")


def measure(name: str, runs: int) -> dict[str, float]:
    robot = MobileManipulator.from_name(name)
    scenario = scenario_for(robot)
    ctrl = DecouplingController(robot, Line(scenario.line_start, scenario.line_velocity))
    rng = np.random.default_rng(0)
    coords = np.array(robot.home) + np.concatenate(([0.3, 0.1, 0.4, 2.0, 1.0], rng.uniform(-0.1, 0.1, robot.n_arm)))
    zeta = rng.normal(scale=0.5, size=robot.nzeta)
    w = np.full(robot.n_disturbance, 50.0)
    qbuf = robot.configuration_from_coordinates(coords)
    m, d = robot.model, robot.data
    v = robot.S @ zeta

    def pinocchio_calls() -> None:
        pin.computeAllTerms(m, d, qbuf, v)
        pin.getFrameJacobian(m, d, robot.frame_p0, LWA)
        pin.getFrameJacobian(m, d, robot.frame_end, LWA)
        pin.getFrameJacobian(m, d, robot.frame_ref, LWA)

    def controller_step() -> None:
        q = robot.configuration_from_coordinates(coords, out=qbuf)
        rd, out = evaluate(robot, q, zeta)
        ctrl.step(1.5, coords, zeta, w, rd, out)

    times = median_times(
        {
            "pinocchio": pinocchio_calls,
            "reduced_dynamics": lambda: reduced_dynamics(robot, qbuf, zeta),
            "controller": controller_step,
        },
        number=1000,
    )
    walls = []
    for _ in range(runs):
        start = time.perf_counter()
        res = simulate(robot, DecouplingController(robot, Line(scenario.line_start, scenario.line_velocity)),
                       backend="reference",  # the Pinocchio path; benchmarks/bench_kernel.py times the kernel
                       disturbance=Pulse(scenario.force, *scenario.window),
                       initial_coordinates=scenario.initial_coordinates, duration=scenario.duration)
        walls.append(time.perf_counter() - start)
        assert res.completed, res.message
    return {"nv": robot.nv, "nzeta": robot.nzeta, **times, "case": statistics.median(walls), "nfev": res.nfev}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=5, help="simulated cases timed per robot (default 5)")
    args = parser.parse_args()
    print(f"{'robot':<20} {'nv':>3} {'nzeta':>5} {'pinocchio [us]':>15} {'reduced_dyn [us]':>17} "
          f"{'controller [us]':>16} {'ctrl/pin':>8} {'one case [s]':>13} {'rhs evals':>9}")
    for name in ROBOTS:
        r = measure(name, args.runs)
        print(f"{name:<20} {r['nv']:>3} {r['nzeta']:>5} {r['pinocchio'] * 1e6:>15.2f} "
              f"{r['reduced_dynamics'] * 1e6:>17.2f} {r['controller'] * 1e6:>16.2f} "
              f"{r['controller'] / r['pinocchio']:>8.2f} {r['case']:>13.3f} {r['nfev']:>9}")


if __name__ == "__main__":
    main()
