"""Simulation I of the paper: the three cases, an observer-based fourth, the decoupling residual, Figures 2-9.

Run:  python examples/simulation_one.py [--out DIR] [--headless]
"""

import argparse
import math
from pathlib import Path

import numpy as np

from mm_pin import MobileManipulator
from mm_pin.control import DecouplingController
from mm_pin.disturbance import Pulse
from mm_pin.observer import MomentumObserver
from mm_pin.plots import paper_figures, save_figure
from mm_pin.simulate import simulate
from mm_pin.trajectory import Line

DURATION = 6.0  # [s]
KP, KV = 25.0, 10.0  # PD gains on every output [1/s^2], [1/s]
FORCE = (100.0, 100.0, 100.0, 100.0)  # [Fv_x, Fv_y, Fr_x, Fr_y] in N, world frame
WINDOW = (1.0, 2.0)  # the force acts for 1 < t < 2 [s]
START = (0.0, -0.15, 0.0, 0.0, 0.0, math.radians(45), math.radians(-15))  # x0, y0, phi, th_r, th_l, th1, th2
OBSERVER_GAIN = 100.0  # K_O of the momentum observer in the 'estimated' case [1/s]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="results/example", help="folder for the figures")
    parser.add_argument("--headless", action="store_true", help="write files only (used by the tests)")
    args = parser.parse_args()

    # The paper's robot (Table I) and the task line of eq. (15).
    robot = MobileManipulator.paper()
    task = Line(start=(0.6, 0.0), velocity=(0.5, 0.5))
    pulse = Pulse(FORCE, *WINDOW)

    # Four runs: decoupling on with the pulse measured, no pulse, the pulse without gamma(x) w,
    # and the pulse unmeasured, its D w estimated by a momentum observer.
    runs = {}
    for case, compensate, disturbance in (
        ("disturbed", True, pulse),
        ("undisturbed", True, None),
        ("uncompensated", False, pulse),
        ("estimated", True, pulse),
    ):
        observer = MomentumObserver(robot, OBSERVER_GAIN) if case == "estimated" else None
        controller = DecouplingController(robot, task, kp=KP, kv=KV, compensate=compensate,
                                          disturbance_estimate=observer)
        runs[case] = simulate(robot, controller, disturbance=disturbance, initial_coordinates=START,
                              duration=DURATION)
        print(f"{case:>14}: {runs[case].status} at t = {runs[case].stop_time:.3f} s")

    # Decoupling: the outputs do not see the disturbance; the torques do.
    d, u = runs["disturbed"], runs["undisturbed"]
    print(f"max |y_disturbed - y_undisturbed| = {d.decoupling_residual(u):.2e} m")
    print(f"max |y_estimated - y_undisturbed| = {runs['estimated'].decoupling_residual(u):.2e} m "
          f"(no force measured, observer K_O = {OBSERVER_GAIN:g} 1/s)")
    print(f"max torque change [N m] = {np.round(d.max_torque_change(u), 2)}")

    # Figures 2-9 (and the decoupling comparison, the observer's estimate).
    out = Path(args.out)
    for name, fig in paper_figures(runs, WINDOW).items():
        save_figure(fig, out / name)
    print(f"figures in {out}/")
    if not args.headless:
        print("open the PNG files to see them")


if __name__ == "__main__":
    main()
