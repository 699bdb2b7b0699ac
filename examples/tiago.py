"""TIAGo from example-robot-data: the paper's three cases and the observer's fourth on a real robot's URDF.

TIAGo without hand: a differential-drive base, a prismatic torso lift and a 7-joint arm
(8 arm joints for the end point's 3 rows: redundant, with a posture law in the null
space), head locked. The end point follows a straight line at 0.9 m height while a push
of 40 N on the base and 10 N per axis on the end point acts for 1 < t < 2 s.

Run:  python examples/tiago.py [--out DIR] [--headless]
"""

import argparse
import dataclasses
from pathlib import Path

from mm_pin import MobileManipulator
from mm_pin.plots import fig2_motion, fig7_tracking_errors, fig9_arm_torques, save_figure
from mm_pin.scenario import scenario_for, simulation_one

DURATION = 6.0  # [s]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="results/tiago", help="folder for the figures and the replay")
    parser.add_argument("--headless", action="store_true", help="write files only (used by the tests)")
    args = parser.parse_args()

    # The preset: wheels, torso + 7 arm joints, head locked, end frame arm_tool_link.
    robot = MobileManipulator.example("tiago")
    scenario = dataclasses.replace(scenario_for(robot), duration=DURATION)
    print(f"TIAGo: nv = {robot.nv}, zeta has {robot.nzeta} entries, locked {robot.locked}")

    runs = simulation_one(robot, scenario)
    for case, res in runs.items():
        print(f"{case:>14}: {res.status} at t = {res.stop_time:.3f} s")
    d, u = runs["disturbed"], runs["undisturbed"]
    print(f"max |y_disturbed - y_undisturbed| = {d.decoupling_residual(u):.2e} m")
    print(f"max |state_disturbed - state_undisturbed| = {d.state_decoupling_residual(u):.2e}")
    print(f"max |y_uncompensated - y_undisturbed| = {runs['uncompensated'].decoupling_residual(u):.2e} m")
    print(f"power balance residual (with gravity) = {d.power_balance_residual():.2e} J")

    out = Path(args.out)
    save_figure(fig2_motion(d, half_length=0.27, half_width=0.27), out / "tiago_motion.png")
    save_figure(fig7_tracking_errors(d), out / "tiago_tracking_errors.png")
    save_figure(fig9_arm_torques(d, u, scenario.window), out / "tiago_arm_torques.png")
    print(f"figures in {out}/")
    if not args.headless:
        from mm_pin.replay import write_replay_html

        path = write_replay_html(robot, d.table(), out / "tiago_replay.html")
        print(f"replay: open {path} in a browser")


if __name__ == "__main__":
    main()
