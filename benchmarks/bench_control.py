"""Speed of the decoupling controller and of one Simulation I case.

Run:  python benchmarks/bench_control.py
Prints the median controller step [us] (state -> torque, including the dynamics and
output terms it needs) and the median wall time of one Simulation I case [s].
"""

import statistics
import time

import numpy as np
from _timing import median_times

from mm_pin import MobileManipulator
from mm_pin.control import DecouplingController
from mm_pin.disturbance import Pulse
from mm_pin.dynamics import evaluate
from mm_pin.scenario import SIMULATION_I
from mm_pin.simulate import simulate

RUNS = 7  # Simulation I cases timed


def main() -> None:
    robot = MobileManipulator.paper()
    ctrl = DecouplingController(robot)
    coords = np.array([0.3, 0.1, 0.4, 2.0, 1.0, 0.7, -0.3])
    zeta = np.array([1.0, 0.5, 0.2, -0.3])
    w = np.full(4, 100.0)
    qbuf = robot.configuration_from_coordinates(coords)

    def full_step() -> None:
        q = robot.configuration_from_coordinates(coords, out=qbuf)
        rd, out = evaluate(robot, q, zeta)
        ctrl.step(1.5, coords, zeta, w, rd, out)

    rd, out = evaluate(robot, qbuf, zeta)
    times = median_times(
        {
            "full": full_step,
            "evaluate": lambda: evaluate(robot, qbuf, zeta),
            "law": lambda: ctrl.step(1.5, coords, zeta, w, rd, out),
        }
    )
    t_full, t_eval, t_law = times["full"], times["evaluate"], times["law"]
    print(f"controller step (state -> torque, all terms):  {t_full * 1e6:8.2f} us")
    print(f"  of which dynamics + outputs (evaluate):      {t_eval * 1e6:8.2f} us")
    print(f"  of which the law itself (step):              {t_law * 1e6:8.2f} us")

    walls, nfev = [], 0
    for _ in range(RUNS):
        start = time.perf_counter()
        res = simulate(robot, DecouplingController(robot), disturbance=Pulse(), duration=SIMULATION_I.duration,
                       backend="reference",  # this page times the Pinocchio path; bench_kernel.py the kernel
                       initial_coordinates=SIMULATION_I.initial_coordinates)
        walls.append(time.perf_counter() - start)
        nfev = res.nfev
    print(f"Simulation I disturbed case ({SIMULATION_I.duration:g} s, DOP853 rtol=1e-10): "
          f"median {statistics.median(walls):.3f} s over {RUNS} runs, {nfev} right-hand-side evaluations")


if __name__ == "__main__":
    main()
