"""The MuJoCo plant: agreement with the ideal model and speed, against the contact settings.

Simulation I (decoupled, with its push) at a friction of 5, where nothing slips, on MuJoCo and on
the ideal model, both sampled at 1 kHz. Per setting: the largest output difference from the ideal
run, MuJoCo's decoupling residual (the ideal one is printed first), the peak slip speed of the
wheels' contact points, the drift of the heading invariant phi - c (theta_r - theta_l), and the wall
time of the 6 s run (median of three). Then the robot at rest at Simulation I's start, after 1 s on
its contacts: the wheels' share of the weight and their sinking into the floor, per caster and cone
setting and per MuJoCo solver (Newton, CG, PGS).

    python benchmarks/bench_mujoco.py
"""

from __future__ import annotations

import statistics

import mujoco
import numpy as np

from mm_pin import MobileManipulator
from mm_pin.mujoco_plant import ContactSettings, _place, _State, build_mujoco, run_case
from mm_pin.scenario import SIMULATION_I, simulation_one

VARIANTS = {
    "defaults (0.5 ms step, wheel solref 2 ms)": {},
    "timestep 1 ms": {"timestep": 1e-3},
    "timestep 0.25 ms": {"timestep": 2.5e-4},
    "wheel solref 4 ms": {"wheel_solref": (0.004, 1.0)},
    "wheel solref 1 ms, timestep 0.25 ms": {"wheel_solref": (0.001, 1.0), "timestep": 2.5e-4},
    "noslip solver, 20 iterations": {"noslip_iterations": 20},
}


def main() -> None:
    robot = MobileManipulator.paper()
    scenario = SIMULATION_I
    ideal = simulation_one(robot, scenario, cases=("disturbed", "undisturbed"), control_rate=1000)
    residual = ideal["disturbed"].decoupling_residual(ideal["undisturbed"])
    print(f"ideal model sampled at 1 kHz: decoupling residual {residual:.4g} m\n")
    print("| setting | max abs(y - y_ideal) [m] | decoupling residual [m] | peak slip [m/s] | heading drift [rad] "
          "| wall time [s] |")
    print("|---|---|---|---|---|---|")
    for label, change in VARIANTS.items():
        settings = ContactSettings(friction=5.0, **change)
        walls = []
        for _ in range(3):
            pushed = run_case(robot, scenario, settings, scenario.force)
            walls.append(pushed.wall_time)
        calm = run_case(robot, scenario, settings, None)
        diff = float(np.max(np.abs(pushed.y - ideal["disturbed"].y)))
        slip = max(pushed.metadata["contact"]["peak_slip_m_s"])
        print(f"| {label} | {diff:.2g} | {pushed.decoupling_residual(calm):.4g} | {slip:.2g} | "
              f"{pushed.constraint_residual():.2g} | {statistics.median(walls):.2f} |")

    print("\n| at rest | solver | wheels' share of the weight | wheel sinking [mm] |")
    print("|---|---|---|---|")
    weight = robot.total_mass() * 9.81
    for label, change in (("defaults (soft casters), friction 1", {}),
                          ("defaults, friction 5", {"friction": 5.0}),
                          ("casters as stiff as the wheels", {"caster_solref": (0.002, 1.0)}),
                          ("pyramidal cone, friction 1", {"cone": "pyramidal"}),
                          ("pyramidal cone, friction 5", {"cone": "pyramidal", "friction": 5.0})):
        for solver in ("NEWTON", "CG", "PGS"):
            plant = build_mujoco(robot, ContactSettings(**change))
            plant.model.opt.solver = getattr(mujoco.mjtSolver, f"mjSOL_{solver}")
            data = mujoco.MjData(plant.model)
            _place(plant, data, np.array(scenario.initial_coordinates))
            for _ in range(int(round(1.0 / plant.settings.timestep))):
                mujoco.mj_step(plant.model, data)
            share = _State(plant, data).contacts()[:, 2].sum() / weight
            sink = max(-data.contact[i].dist for i in range(data.ncon)
                       if plant.wheel_geoms[0] in (data.contact[i].geom1, data.contact[i].geom2)
                       or plant.wheel_geoms[1] in (data.contact[i].geom1, data.contact[i].geom2))
            print(f"| {label} | {solver} | {share:.4f} | {1e3 * sink:.2g} |")


if __name__ == "__main__":
    main()
