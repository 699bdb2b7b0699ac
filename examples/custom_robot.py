"""Your own parameters and disturbance: a heavier platform with an offset centre of mass,
a circular task and a sinusoidal push on the end point.

Run:  python examples/custom_robot.py [--headless]
"""

import argparse
import math

from mm_pin import MobileManipulator, PaperParams
from mm_pin.control import DecouplingController
from mm_pin.disturbance import Sinusoid
from mm_pin.simulate import simulate
from mm_pin.trajectory import Circle

PARAMS = PaperParams(mc=120.0, Ic=9.0, d=0.05, l1=0.45, l2=0.35)  # [kg], [kg m^2], [m]
TASK = Circle(centre=(0.6, 0.6), radius=0.6, angular_velocity=0.5, phase=-math.pi / 2)  # [m], [rad/s]
PUSH = Sinusoid(amplitude=(0.0, 0.0, 30.0, 30.0), frequency=0.5)  # [N], [Hz]
START = (0.0, -0.15, 0.0, 0.0, 0.0, math.radians(45), math.radians(-60))
DURATION = 4.0  # [s]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--headless", action="store_true", help="no interactive output (used by the tests)")
    parser.parse_args()

    # The URDF is regenerated from the parameters.
    robot = MobileManipulator.paper(PARAMS)
    ctrl = DecouplingController(robot, TASK, kp=25.0, kv=10.0)

    pushed = simulate(robot, ctrl, disturbance=PUSH, initial_coordinates=START, duration=DURATION)
    calm = simulate(robot, ctrl, initial_coordinates=START, duration=DURATION)
    print(f"status: {pushed.status}; decoupling residual {pushed.decoupling_residual(calm):.2e} m; "
          f"final |e| = {abs(pushed.e[-1]).max():.2e} m")


if __name__ == "__main__":
    main()
