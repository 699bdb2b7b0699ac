"""Grip study: Simulation I on MuJoCo, where the wheels hold the floor by friction only.

Prints (as Markdown tables) and saves (``grip_study.json``, ``grip_study.png``):
1. the smallest friction coefficient for which Simulation I runs without a wheel slipping;
2. at the default friction, the push per component of ``w`` at which a wheel begins to slip;
3. the decoupling residual and the tracking error against the push and against the friction;
4. what each modelling choice does (wheel shape, friction cone, caster softness, timestep).

    python examples/grip_study.py --out grip            # the full study (a few minutes)
    python examples/grip_study.py --out grip --headless # a coarse, quick version
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from mm_pin import MobileManipulator
from mm_pin.io import atomic_write_text, json_text
from mm_pin.mujoco_plant import (
    DEFAULT_FRICTION,
    ContactSettings,
    build_mujoco,
    minimum_friction,
    run_case,
    slip_force,
    slipped,
)
from mm_pin.scenario import SIMULATION_I, simulation_one


def measures(robot, scenario, settings, force):
    """Decoupling residual (pushed against unpushed, both on MuJoCo), tracking error after t = 3 s, slip."""
    plant = build_mujoco(robot, settings)
    pushed = run_case(robot, scenario, settings, force, plant=plant)
    calm = run_case(robot, scenario, settings, None, plant=plant)
    late = pushed.t >= 3.0
    window = (scenario.window[0], scenario.window[1] + 0.2)
    return {
        "status": pushed.status,
        "residual_m": pushed.decoupling_residual(calm),
        "tracking_error_m": float(np.nanmax(np.abs(pushed.e[late]))) if np.any(late) else None,
        "slipped_in_window": slipped(pushed, window),
        "slipped": slipped(pushed),
        "peak_slip_m_s": max(pushed.metadata["contact"]["peak_slip_m_s"]),
        "peak_friction_use": max(pushed.metadata["contact"]["peak_friction_use"]),
    }


def _g(value) -> str:
    """A number for the tables; a dash where the run stopped before the time measured."""
    return "—" if value is None else f"{value:.3g}"


def choices(robot, scenario, ideal_y):
    """Each modelling choice against the defaults, at a friction of 5 (no slip): the output difference
    from the ideal model sampled alike, the wheels' share of the weight at rest, the peak slip."""
    base = ContactSettings(friction=5.0)
    variants = {
        "defaults (sphere wheels, elliptic cone, soft casters, 0.5 ms)": base,
        "cylinder wheels 4 cm wide": dataclasses.replace(base, wheel_shape="cylinder"),
        "cylinder wheels 1 cm wide": dataclasses.replace(base, wheel_shape="cylinder", wheel_width=0.01),
        "pyramidal friction cone": dataclasses.replace(base, cone="pyramidal"),
        "casters as stiff as the wheels": dataclasses.replace(base, caster_solref=base.wheel_solref),
        "stiffer wheel contact (1 ms), 0.25 ms step": dataclasses.replace(base, wheel_solref=(0.001, 1.0),
                                                                         timestep=2.5e-4),
        "timestep 1 ms": dataclasses.replace(base, timestep=1e-3),
    }
    rows = {}
    for name, settings in variants.items():
        res = run_case(robot, scenario, settings, scenario.force)
        n = min(len(res.t), len(ideal_y))
        weight = robot.total_mass() * 9.81
        rows[name] = {
            "status": res.status,
            "output_difference_from_ideal_m": float(np.nanmax(np.abs(res.y[:n] - ideal_y[:n]))),
            "wheel_share_of_weight_at_rest": float(res.contact["normal"][0].sum() / weight),
            "peak_slip_m_s": max(res.metadata["contact"]["peak_slip_m_s"]),
            "heading_drift_rad": res.constraint_residual(),
        }
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="grip_study", help="output folder")
    parser.add_argument("--headless", action="store_true", help="a coarse, quick version (no window opens anyway)")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    quick = args.headless
    robot = MobileManipulator.paper()
    short = dataclasses.replace(SIMULATION_I, duration=4.0)  # the push acts for 1 < t < 2 s
    start = time.perf_counter()
    study: dict = {"default_friction": DEFAULT_FRICTION, "command": "python examples/grip_study.py"
                   + (" --headless" if quick else "")}

    # 1. the least friction for Simulation I (with its push), and what its first torques use at a high friction
    study["minimum_friction_simulation_I"] = minimum_friction(robot, SIMULATION_I, low=1.0 if quick else 0.05,
                                                              high=2.0 if quick else 5.0,
                                                              resolution=0.25 if quick else 0.01)
    strong = run_case(robot, SIMULATION_I, ContactSettings(friction=5.0), SIMULATION_I.force)
    study["friction_needed_by_peak_use"] = 5.0 * max(strong.metadata["contact"]["peak_friction_use"])

    # 2. the push per component at which slip begins, at the default friction
    names = ["Fv_x (P0, world x)", "Fv_y (P0, world y)", "Fr_x (end point, world x)", "Fr_y (end point, world y)"]
    study["slip_force_N"] = {}
    for k, name in enumerate(names):
        unit = np.zeros(len(names))
        unit[k] = 1.0
        study["slip_force_N"][name] = slip_force(robot, short, direction=unit, high=1200.0 if quick else 2000.0,
                                                 resolution=300.0 if quick else 2.0)

    # 3. residual and tracking error against the push (all four components alike) and against the friction
    forces = [0.0, 300.0] if quick else [0.0, 50.0, 100.0, 150.0, 200.0, 250.0, 300.0, 400.0]
    study["against_force"] = [{"force_N": f, **measures(robot, short, ContactSettings(), [f] * 4)} for f in forces]
    frictions = [1.5] if quick else [0.4, 0.6, 0.8, 1.0, 1.2, 1.4, 2.0, 5.0]
    study["against_friction"] = [{"friction": mu, **measures(robot, short, ContactSettings(friction=mu),
                                                              list(SIMULATION_I.force))} for mu in frictions]

    # 4. the modelling choices
    study["choices"] = {}
    if not quick:
        ideal = simulation_one(robot, SIMULATION_I, cases=("disturbed",), control_rate=1000)["disturbed"]
        study["choices"] = choices(robot, SIMULATION_I, ideal.y)
    study["wall_time_s"] = time.perf_counter() - start
    atomic_write_text(out / "grip_study.json", json_text(study, indent=1))

    print(f"least friction for Simulation I without slip: {study['minimum_friction_simulation_I']:.3g} "
          f"(its first torques use {study['friction_needed_by_peak_use']:.3g} at a friction of 5)")
    print(f"\npush at which slip begins, friction {DEFAULT_FRICTION} (window {short.window} s):\n")
    print("| component | slip begins at [N] |\n|---|---|")
    for name, f in study["slip_force_N"].items():
        print(f"| {name} | {'holds to 2000' if f is None else f'{f:.0f}'} |")
    print(f"\nagainst the push (every component of w alike), friction {DEFAULT_FRICTION}:\n")
    print("| push [N] | decoupling residual [m] | tracking error t >= 3 s [m] | slip in window | status |")
    print("|---|---|---|---|---|")
    for row in study["against_force"]:
        print(f"| {row['force_N']:.0f} | {_g(row['residual_m'])} | {_g(row['tracking_error_m'])} | "
              f"{'yes' if row['slipped_in_window'] else 'no'} | {row['status']} |")
    print("\nagainst the friction, Simulation I's push (100 N each):\n")
    print("| friction | decoupling residual [m] | tracking error t >= 3 s [m] | slip (anywhere) | status |")
    print("|---|---|---|---|---|")
    for row in study["against_friction"]:
        print(f"| {row['friction']:g} | {_g(row['residual_m'])} | {_g(row['tracking_error_m'])} | "
              f"{'yes' if row['slipped'] else 'no'} | {row['status']} |")
    if study["choices"]:
        print("\nmodelling choices (friction 5, Simulation I):\n")
        print("| choice | status | output difference from ideal [m] | wheels' share of the weight at rest "
              "| peak slip [m/s] |")
        print("|---|---|---|---|---|")
        for name, row in study["choices"].items():
            print(f"| {name} | {row['status']} | {row['output_difference_from_ideal_m']:.3g} | "
                  f"{row['wheel_share_of_weight_at_rest']:.3f} | {row['peak_slip_m_s']:.3g} |")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mm_pin.plots import save_figure

    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
    f = [r["force_N"] for r in study["against_force"]]
    pushed = [r for r in study["against_force"] if r["force_N"] > 0]  # no push: no residual to plot
    left.semilogy([r["force_N"] for r in pushed], [r["residual_m"] for r in pushed], "o-", label="decoupling residual")
    left.semilogy(f, [np.nan if r["tracking_error_m"] is None else r["tracking_error_m"]
                      for r in study["against_force"]], "s--", label="tracking error, t >= 3 s")
    for limit in study["slip_force_N"].values():
        if limit is not None:
            left.axvline(limit, color="grey", lw=0.6)
    left.set_xlabel("push, every component of w [N]")
    left.set_ylabel("[m]")
    left.set_title(f"against the push (friction {DEFAULT_FRICTION}; grey: slip onsets per component)")
    left.legend(fontsize="small")
    mu = [r["friction"] for r in study["against_friction"]]
    right.semilogy(mu, [r["residual_m"] for r in study["against_friction"]], "o-", label="decoupling residual")
    right.semilogy(mu, [np.nan if r["tracking_error_m"] is None else r["tracking_error_m"]
                        for r in study["against_friction"]], "s--",
                   label="tracking error, t >= 3 s")
    right.axvline(study["minimum_friction_simulation_I"], color="grey", lw=0.8, label="least friction without slip")
    right.set_xlabel("friction coefficient")
    right.set_title("against the friction (Simulation I's push)")
    right.legend(fontsize="small")
    save_figure(fig, out / "grip_study.png")
    print(f"\nwrote {out / 'grip_study.json'} and {out / 'grip_study.png'} in {study['wall_time_s']:.0f} s")


if __name__ == "__main__":
    main()
