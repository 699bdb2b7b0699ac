"""The solver's shortest steps in the presets' Simulation-I-like runs, beside the collapse guard.

Run:  python benchmarks/solver_steps.py
For each preset and case: the status, the shortest step the solver took [s], and how many steps were
shorter than ``simulate.COLLAPSED_STEP`` times the duration (the collapse guard stops a run after
``COLLAPSED_STEPS`` of them in a row) and than the crawling step (a run whose last ``CRAWLING_STEPS``
steps were that short on average stops too). The steps are read from the progress callback, which
the simulator calls after every solver step.
"""

from __future__ import annotations

import numpy as np

from mm_pin import MobileManipulator
from mm_pin.scenario import scenario_for, simulation_one
from mm_pin.simulate import (
    COLLAPSED_STEP,
    COLLAPSED_STEPS,
    CRAWLING_STEP,
    CRAWLING_STEP_SECONDS,
    CRAWLING_STEPS,
)


def main() -> None:
    print(f"guards: {COLLAPSED_STEPS} steps in a row shorter than {COLLAPSED_STEP:g} of the run (collapse); "
          f"{CRAWLING_STEPS} shorter than {CRAWLING_STEP:g} of the run and {CRAWLING_STEP_SECONDS:g} s (crawl)")
    print(f"{'robot':<20} {'case':<14} {'status':<11} {'shortest step [s]':>18} {'under the collapse':>19} "
          f"{'under the crawl':>16}")
    for name in ("paper", "tiago", "panda-on-platform"):
        robot = MobileManipulator.from_name(name)
        duration = scenario_for(robot).duration
        times: dict[str, list[float]] = {}

        def factory(case: str, times: dict[str, list[float]] = times):  # type: ignore[no-untyped-def]
            times[case] = []
            return lambda t, total: times[case].append(t)

        results = simulation_one(robot, progress_factory=factory)
        for case, at in times.items():
            steps = np.diff(at)
            steps = steps[steps > 0]
            under = int(np.sum(steps < COLLAPSED_STEP * duration))
            crawling = int(np.sum(steps < min(CRAWLING_STEP * duration, CRAWLING_STEP_SECONDS)))
            print(f"{name:<20} {case:<14} {results[case].status:<11} {steps.min():18.3g} {under:19d} {crawling:16d}")


if __name__ == "__main__":
    main()
