"""Speed of the reduced dynamics against the bare Pinocchio calls it makes.

Run:  python benchmarks/bench_dynamics.py
Prints median times [us] (median of 21 interleaved batches of 2000 calls) and the ratios.
"""

import numpy as np
import pinocchio as pin
from _timing import median_times

from mm_pin import MobileManipulator
from mm_pin.dynamics import forward_dynamics, reduced_dynamics

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def main() -> None:
    robot = MobileManipulator.paper()
    m, d = robot.model, robot.data
    q = robot.configuration(0.2, -0.1, 0.4, 1.0, -0.5, 0.7, -0.3)
    zeta = np.array([1.0, 0.5, 0.2, -0.3])
    tau, w = np.ones(4), np.full(4, 100.0)
    v = robot.S @ zeta

    def pinocchio_calls() -> None:
        pin.computeAllTerms(m, d, q, v)
        pin.getFrameJacobian(m, d, robot.frame_p0, LWA)
        pin.getFrameJacobian(m, d, robot.frame_end, LWA)

    def pinocchio_minimal() -> None:
        pin.crba(m, d, q, pin.Convention.WORLD)  # also fills the joint Jacobians
        pin.nonLinearEffects(m, d, q, v)
        pin.getFrameJacobian(m, d, robot.frame_p0, LWA)
        pin.getFrameJacobian(m, d, robot.frame_end, LWA)

    rows = median_times(
        {
            "pinocchio calls made (computeAllTerms + 2 frame Jacobians)": pinocchio_calls,
            "pinocchio minimum (crba + nonLinearEffects + 2 frame Jacobians)": pinocchio_minimal,
            "reduced_dynamics": lambda: reduced_dynamics(robot, q, zeta),
            "forward_dynamics": lambda: forward_dynamics(robot, q, zeta, tau, w),
            "MobileManipulator.forward_dynamics (validating)": lambda: robot.forward_dynamics(q, zeta, tau, w),
        }
    )
    width = max(map(len, rows))
    for name, t in rows.items():
        print(f"{name:<{width}}  {t * 1e6:8.2f} us")
    base = rows["pinocchio calls made (computeAllTerms + 2 frame Jacobians)"]
    print(f"\nratio reduced_dynamics / pinocchio calls made: {rows['reduced_dynamics'] / base:.2f}")
    print(f"ratio reduced_dynamics / pinocchio minimum:    "
          f"{rows['reduced_dynamics'] / rows['pinocchio minimum (crba + nonLinearEffects + 2 frame Jacobians)']:.2f}")
    print(f"ratio forward_dynamics / pinocchio calls made: {rows['forward_dynamics'] / base:.2f}")


if __name__ == "__main__":
    main()
