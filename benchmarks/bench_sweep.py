"""Throughput of parameter sweeps: serially, on a local process pool, and through a Dask LocalCluster.

Run:  python benchmarks/bench_sweep.py [--cases N] [--repeat R] [--duration S]

Each executor runs the same spec (N Simulation I cases of S seconds, measured force; each
case is a disturbed and an undisturbed run) R times, each time into a fresh output folder
(serial and pool interleaved, so that a change of the machine's load affects both alike);
printed are the median cases per second, the speed-up over serial, and the overhead per
case: the worker time an executor spends per case beyond the serial time,
``(T * workers - T_serial) / N``. The pool's start-up is included in its time (a sweep pays
it once). The Dask cluster is started after the serial and pool sweeps (its scheduler runs
in this process and would slow a serial sweep), once for all its sweeps; its start-up is
printed apart.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from mm_pin.sweep import load_spec, run_sweep

WORKERS = 2


def spec(cases: int, duration: float) -> dict:
    """``cases`` measured-force cases: the gain varies, the rest is Simulation I over ``duration`` seconds."""
    return {"base": {"duration": duration, "window": [0.5, 1.0]},
            "grid": {"kp": [16.0 + 20.0 * k / max(cases - 1, 1) for k in range(cases)]}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=24, help="cases per sweep (default 24)")
    parser.add_argument("--repeat", type=int, default=3, help="sweeps per executor (default 3)")
    parser.add_argument("--duration", type=float, default=3.0, help="length of each run [s] (default 3)")
    args = parser.parse_args()
    sweep_spec = load_spec(spec(args.cases, args.duration))

    from dask.distributed import LocalCluster

    times: dict[str, list[float]] = {}
    case_times: list[float] = []

    def measure(executors: dict[str, dict], tmp: Path) -> None:
        for name in executors:
            times[name] = []
        for round_ in range(args.repeat + 1):  # round 0 warms up (imports, the pool's server, the cluster)
            for name, options in executors.items():
                out = tmp / f"{round_}-{name.split()[0]}"
                t0 = time.perf_counter()
                rows = run_sweep(sweep_spec, out, progress=False, **options)
                elapsed = time.perf_counter() - t0
                assert all(r["status"] == "completed" for r in rows), [r["message"] for r in rows]
                if round_:
                    times[name].append(elapsed)
                    if name == "serial":
                        case_times.extend(r["wall_time"] for r in rows)

    workers = {"serial": 1, f"pool ({WORKERS} workers)": WORKERS, f"dask ({WORKERS} workers)": WORKERS}
    with tempfile.TemporaryDirectory() as tmp:
        # Serial and pool first, without the cluster: its scheduler runs in this process and would slow
        # the serial sweep down (it shares the interpreter).
        measure({"serial": {"workers": 1}, f"pool ({WORKERS} workers)": {"workers": WORKERS}}, Path(tmp))
        start = time.perf_counter()
        cluster = LocalCluster(n_workers=WORKERS, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None)
        cluster_start = time.perf_counter() - start
        try:
            measure({f"dask ({WORKERS} workers)": {"scheduler": cluster.scheduler_address}}, Path(tmp))
        finally:
            cluster.close()

    n = args.cases
    serial = statistics.median(times["serial"])
    print(f"{n} cases of {args.duration:g} s (two runs each), median of {args.repeat} sweeps; "
          f"median run_case {1e3 * statistics.median(case_times):.0f} ms")
    print(f"{'executor':<18} {'cases/s':>8} {'speed-up':>9} {'overhead/case':>14}")
    for name, count in workers.items():
        t = statistics.median(times[name])
        overhead = (t * count - serial) / n
        print(f"{name:<18} {n / t:8.2f} {serial / t:8.2f}x {1e3 * overhead:11.1f} ms")
    print(f"Dask LocalCluster start-up (not in the sweeps' times): {cluster_start:.2f} s")


if __name__ == "__main__":
    main()
