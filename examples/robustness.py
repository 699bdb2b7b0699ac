"""How the decoupling degrades as a real controller meets it: Simulation I under model mismatch,
sampled control, delay, noise and torque limits, with the measured force and with the observer.

Run:  python examples/robustness.py [--out DIR] [--workers N] [--headless]

It runs the sweep of examples/robustness.toml (the same as `mm-pin sweep examples/robustness.toml`)
in a local process pool, then prints a Markdown table and draws a figure: the decoupling
residual max |y - y_undisturbed| and the late tracking error (max |e| over the second half of
the run) against each imperfection's level. With --headless (as the tests run it) it runs a
reduced sweep instead: one level per imperfection, 2.5 s runs.
"""

import argparse
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

from mm_pin.plots import save_figure  # noqa: E402
from mm_pin.sweep import load_spec, run_sweep  # noqa: E402

SPEC = Path(__file__).resolve().parent / "robustness.toml"
#: The parameter each named grid of the spec varies, and its unit.
LEVELS = {
    "payload": ("payload_mass", "kg"),
    "inertia": ("inertia_scale", "x"),
    "control_rate": ("control_rate", "1/s"),
    "delay": ("delay", "samples at 1 kHz"),
    "noise": ("noise_zeta", "rad/s"),
    "torque_limit": ("torque_limit", "N m"),
}
#: The reduced sweep of --headless: one level of each imperfection, 2.5 s runs.
HEADLESS = {
    "base": {"robot": "paper", "duration": 2.5, "window": [1.0, 2.0]},
    "grids": [
        {"name": "nominal", "observer_gain": ["none", 100.0]},
        {"name": "payload", "observer_gain": ["none"], "payload_mass": [1.0]},
        {"name": "control_rate", "observer_gain": ["none"], "control_rate": [500.0]},
        {"name": "torque_limit", "observer_gain": ["none"], "torque_limit": [40.0]},
    ],
}


def _fmt(value) -> str:
    return "—" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.3g}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="results/robustness", help="folder for the sweep table and the figure")
    parser.add_argument("--workers", type=int, default=None, help="worker processes (default: one per core)")
    parser.add_argument("--headless", action="store_true", help="a reduced sweep, no progress bar (the tests)")
    args = parser.parse_args()
    out = Path(args.out)

    # The sweep: every case and its matching undisturbed run, in a local process pool.
    spec = load_spec(HEADLESS if args.headless else SPEC)
    rows = run_sweep(spec, out, workers=args.workers, progress=not args.headless)
    by_case = {}
    for row in rows:
        observer = "observer" if row["observer_gain"] is not None else "measured"
        level_name = LEVELS.get(row["grid"], (None, ""))[0]
        level = row[level_name] if level_name else None
        by_case[(row["grid"], level, observer)] = row

    # The table: one line per imperfection and level, the measured force beside the observer.
    print("| imperfection | level | residual, measured force [m] | residual, observer [m] | "
          "late error, measured [m] | late error, observer [m] | status |")
    print("|---|---|---|---|---|---|---|")
    order = ["nominal", *LEVELS]
    for grid, level in sorted({(g, lv) for g, lv, _ in by_case},
                              key=lambda k: (order.index(k[0]) if k[0] in order else len(order), k[1] or 0)):
        measured = by_case.get((grid, level, "measured"), {})
        observed = by_case.get((grid, level, "observer"), {})
        unit = LEVELS.get(grid, (None, ""))[1]
        statuses = {r.get("status") for r in (measured, observed) if r}
        status = ", ".join(sorted(s for s in statuses if s))
        if "singular" in statuses:
            stop = min(r["stop_time"] for r in (measured, observed) if r and r.get("status") == "singular")
            status += f" (at t = {stop:.2f} s)"
        level_text = f"{level:g} {unit}" if level is not None else "—"
        print(f"| {grid} | {level_text} | "
              f"{_fmt(measured.get('decoupling_residual'))} | {_fmt(observed.get('decoupling_residual'))} | "
              f"{_fmt(measured.get('late_error'))} | {_fmt(observed.get('late_error'))} | {status} |")

    # The figure: per imperfection, both metrics against the level, measured force and observer.
    grids = [g for g in LEVELS if any(k[0] == g for k in by_case)]
    fig, axes = plt.subplots(2, max(1, math.ceil(len(grids) / 2)), figsize=(11, 6.4), layout="constrained",
                             squeeze=False)
    for ax, grid in zip(axes.flat, grids, strict=False):
        for observer, colour in (("measured", "tab:blue"), ("observer", "tab:orange")):
            points = sorted((lv, r) for (g, lv, o), r in by_case.items() if g == grid and o == observer)
            if not points:
                continue
            for key, style, label in (("decoupling_residual", "o-", "residual"), ("late_error", "s--", "late error")):
                known = [(lv, r[key]) for lv, r in points if r[key] is not None]  # a run that stopped has no late error
                ax.semilogy([lv for lv, _ in known], [max(v, 1e-16) for _, v in known], style, color=colour,
                            alpha=1.0 if key == "decoupling_residual" else 0.6, label=f"{label}, {observer}")
        if grid == "noise":
            ax.set_xscale("log")
        stopped = [lv for (g, lv, _), r in by_case.items() if g == grid and r["status"] != "completed"]
        stops = f" (stopped at {', '.join(f'{lv:g}' for lv in sorted(set(stopped)))})" if stopped else ""
        ax.set_title(grid + stops)
        ax.set_xlabel(f"{LEVELS[grid][0]} [{LEVELS[grid][1]}]")
        ax.grid(True, which="both", alpha=0.3)
    for ax in axes.flat[len(grids):]:
        ax.axis("off")
    axes.flat[0].set_ylabel("[m]")
    axes.flat[0].legend(fontsize="small")
    fig.suptitle("Simulation I: decoupling residual and late tracking error under each imperfection")
    path = save_figure(fig, out / "robustness.png")
    print(f"\nsweep table: {out / 'sweep.csv'}; figure: {path}")


if __name__ == "__main__":
    main()
