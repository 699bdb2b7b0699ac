"""The compiled backend against the Pinocchio path, side by side in one run (mm_pin.kernel).

Run:  python benchmarks/bench_kernel.py [--runs N] [--sweep]

Per robot (the paper's, TIAGo), median times on both backends of:
* one controller step, state -> torque with every term it needs (the Pinocchio path's
  configuration + evaluate + DecouplingController.step; the kernel's compiled law called
  with ready buffers, as the simulator calls it);
* one closed-loop rate (law, plant and the energy's rate: what the integrator calls);
* one continuous case of the robot's Simulation-I-like scenario (6 s, DOP853 rtol 1e-10);
* one case under sampled control at 1 kHz (one DOP853 step per sample);
and the speed-up. With --sweep, also ``examples/robustness.toml`` end to end on 2 local workers,
once per backend (``mm-pin sweep --backend``). The first build of a kernel (seconds) is not timed:
it is cached on disk (``MM_PIN_KERNEL_CACHE``).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _timing import median_times

from mm_pin import MobileManipulator, kernel
from mm_pin.control import DecouplingController
from mm_pin.disturbance import Pulse
from mm_pin.dynamics import evaluate
from mm_pin.scenario import scenario_for
from mm_pin.simulate import simulate
from mm_pin.trajectory import Line

ROBOTS = ("paper", "tiago")
ROOT = Path(__file__).resolve().parent.parent


def case_times(robot: MobileManipulator, backend: str, runs: int, **options: object) -> float:
    sc = scenario_for(robot)
    walls = []
    for _ in range(runs):
        ctrl = DecouplingController(robot, Line(sc.line_start, sc.line_velocity))
        start = time.perf_counter()
        res = simulate(robot, ctrl, disturbance=Pulse(sc.force, *sc.window), initial_coordinates=sc.initial_coordinates,
                       duration=sc.duration, backend=backend, **options)
        walls.append(time.perf_counter() - start)
        assert res.completed and res.metadata["backend"] == backend, res.message
    return statistics.median(walls)


def measure(name: str, runs: int) -> dict[str, float]:
    robot = MobileManipulator.from_name(name)
    sc = scenario_for(robot)
    ctrl = DecouplingController(robot, Line(sc.line_start, sc.line_velocity))
    loop = kernel.closed_loop(robot, ctrl, "fast", None)
    assert loop is not None
    rng = np.random.default_rng(0)
    coords = np.array(robot.home) + np.concatenate(([0.3, 0.1, 0.4, 2.0, 1.0], rng.uniform(-0.1, 0.1, robot.n_arm)))
    zeta = rng.normal(scale=0.5, size=robot.nzeta)
    w = np.full(robot.n_disturbance, 50.0)
    x = np.concatenate((coords, zeta, [0.0]))
    qbuf = robot.configuration_from_coordinates(coords)
    nz, m = robot.nzeta, robot.n_outputs
    rows = [np.empty(n) for n in (nz, m, m, m)]
    ref = loop.reference(1.5)
    k = loop.kernel
    out = [np.empty(n) for n in k.sizes["sample"][1]]
    dx = np.empty(len(x))

    def reference_step() -> None:
        q = robot.configuration_from_coordinates(coords, out=qbuf)
        rd, outs = evaluate(robot, q, zeta)
        ctrl.step(1.5, coords, zeta, w, rd, outs)

    def reference_rate() -> None:
        q = robot.configuration_from_coordinates(coords, out=qbuf)
        rd, outs = evaluate(robot, q, zeta)
        tau = ctrl.step(1.5, coords, zeta, w, rd, outs, check=False).tau
        rd.accelerations(tau, w)

    times = median_times({
        "step_ref": reference_step,
        "step_fast": lambda: k.module.sample(x, ref, w, loop.settings, k.params, k.params, k.geometry, *out),
        "rate_ref": reference_rate,
        "rate_fast": lambda: k.module.rhs(x, ref, w, w, loop.settings, k.params, k.params, k.geometry, dx),
    }, number=500)
    del rows
    return {
        **times,
        "case_ref": case_times(robot, "reference", runs),
        "case_fast": case_times(robot, "fast", runs),
        "khz_ref": case_times(robot, "reference", max(1, runs // 3), control_rate=1000.0),
        "khz_fast": case_times(robot, "fast", runs, control_rate=1000.0),
    }


def sweep_time(backend: str) -> float:
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "mm_pin", "sweep", str(ROOT / "examples" / "robustness.toml"), "--out",
                        out, "--workers", "2", "--backend", backend, "--quiet"], check=True, stdout=subprocess.DEVNULL)
        return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=7, help="cases timed per robot and backend (default 7)")
    parser.add_argument("--sweep", action="store_true", help="also time examples/robustness.toml on both backends")
    parser.add_argument("--only-sweep", action="store_true", help="time the sweep alone")
    args = parser.parse_args()
    for name in ROBOTS:  # builds (or loads) the kernels before anything is timed
        robot = MobileManipulator.from_name(name)
        if kernel.kernel_for(robot) is None:
            sys.exit(f"no kernel for {name}: {kernel.why_not(robot)}")
    print(f"{'robot':<8} {'what':<34} {'Pinocchio':>12} {'kernel':>12} {'speed-up':>9}")
    for name in ROBOTS if not args.only_sweep else ():
        r = measure(name, args.runs)
        for label, key, unit, scale in (("controller step (state -> torque)", "step", "us", 1e6),
                                        ("closed-loop rate (law + plant)", "rate", "us", 1e6),
                                        ("continuous case, 6 s", "case", "s", 1.0),
                                        ("1 kHz sampled case, 6 s", "khz", "s", 1.0)):
            ref, fast = r[f"{key}_ref"], r[f"{key}_fast"]
            digits = 2 if unit == "us" else 4
            print(f"{name:<8} {label:<34} {ref * scale:>9.{digits}f} {unit:<2} {fast * scale:>9.{digits}f} {unit:<2} "
                  f"{ref / fast:>8.1f}x")
    if args.sweep or args.only_sweep:
        ref, fast = sweep_time("reference"), sweep_time("auto")
        print(f"examples/robustness.toml on 2 workers, end to end: Pinocchio {ref:.1f} s, with the kernel "
              f"{fast:.1f} s ({ref / fast:.1f}x)")


if __name__ == "__main__":
    main()
