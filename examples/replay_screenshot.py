"""Screenshot of the meshcat replay, for the docs: docs/img/replay.png (replay_<robot>.png for a preset).

Run:  python examples/replay_screenshot.py [--robot NAME] [--result FILE] [--time T] [--out DIR]
                                           [--html FILE] [--headless]

Without --result it simulates the disturbed case of the robot's Simulation-I-like scenario
(Simulation I for the paper's robot; a few seconds). It writes the replay page (a temporary
file unless --html is given) and renders it with headless Chromium, paused at --time, into
DIR. Without Chromium it stops with an error, or, with --headless (as the tests run it),
just says so.
"""

import argparse
import sys
import tempfile
from pathlib import Path

from mm_pin import MobileManipulator
from mm_pin.browser import find_browser, screenshot_html
from mm_pin.replay import read_result, write_replay_html
from mm_pin.scenario import simulation_one

DOCS_IMG = Path(__file__).resolve().parent.parent / "docs" / "img"  # default output folder
TIME = 1.5  # replay time of the shot [s]: the 100 N pulse acts for 1 < t < 2
SIZE = (1280, 720)  # screenshot [px]
FPS = 30.0  # replay frame rate [1/s]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robot", default="paper", help="paper (default), tiago, panda-on-platform, ...")
    parser.add_argument("--result", help="a result CSV/NPZ (default: simulate the disturbed case)")
    parser.add_argument("--time", type=float, default=TIME, help=f"replay time of the shot [s] (default {TIME})")
    parser.add_argument("--out", default=str(DOCS_IMG), help="folder for replay.png (default docs/img)")
    parser.add_argument("--html", help="also keep the replay page at this path")
    parser.add_argument("--headless", action="store_true", help="no Chromium is not an error (used by the tests)")
    args = parser.parse_args()

    # The robot and the motion: a saved result (with the robot it names), or the disturbed case.
    if args.result:
        table, metadata = read_result(args.result)
        robot = MobileManipulator.from_metadata(metadata)
        print(f"result: {args.result}")
    else:
        robot = MobileManipulator.from_name(args.robot)
        run = simulation_one(robot, cases=("disturbed",))["disturbed"]
        table = run.table()
        print(f"{args.robot}, disturbed case: {run.status} at t = {run.stop_time:.3f} s")
    name = "replay.png" if robot.preset is None else f"replay_{robot.preset}.png"

    with tempfile.TemporaryDirectory() as tmp:
        # The self-contained replay page.
        html = write_replay_html(robot, table, args.html or Path(tmp) / "replay.html", fps=FPS)
        print(f"replay page: {html.stat().st_size / 1e6:.2f} MB" + (f", kept at {html}" if args.html else ""))

        # Headless Chromium opens it paused at the chosen time and saves the shot.
        browser = find_browser()
        if browser is None:
            print("no Chromium found (install chromium or set MM_PIN_BROWSER); no screenshot taken")
            return 0 if args.headless else 1
        png = screenshot_html(html, Path(args.out) / name, t=args.time, size=SIZE, browser=browser)
    print(f"wrote {png} (t = {args.time:g} s, {SIZE[0]}x{SIZE[1]} px)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
