"""Decoupling within the robot's limits: the tables of docs/limits.md.

1. Simulation I (paper robot) at a torque limit of 40 and 25 N m: the clipped closed-form law
   against the limit-aware QP (residual, tracking error, time at a bound).
2. TIAGo's Simulation-I-like case with its URDF limits: the closed-form law's peaks against the
   QP's, per joint, and the output deviation while a bound was active.
3. MuJoCo at friction 1.0: the closed-form law against the QP with the grip bound mu = 1.0.

Run: ``python examples/limits_study.py [--out DIR] [--skip-mujoco] [--headless]``; prints Markdown
tables and writes them, as JSON, to ``DIR/limits_study.json``. ``--headless`` (as the tests run it) is
a quick version: 2.5 s and 1.3 s runs, no MuJoCo.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from mm_pin import MobileManipulator
from mm_pin.control import DecouplingController
from mm_pin.disturbance import Pulse
from mm_pin.limits import GripBound, limit_usage, limits_of
from mm_pin.qp import LimitAwareController
from mm_pin.scenario import scenario_for
from mm_pin.simulate import simulate
from mm_pin.trajectory import Line

TORQUE_LIMITS = (40.0, 25.0)  # [N m], Simulation I
LATE = 3.0  # [s] tracking error measured after this time
FRICTION = 1.0  # MuJoCo's wheel-floor friction and the grip bound's mu


def _late_error(run) -> float | None:
    late = run.t >= LATE
    if not run.completed or not late.any():
        return None
    return float(np.nanmax(np.abs(run.e[late])))


def torque_limit_table(duration: float = 6.0) -> list[dict]:
    robot = MobileManipulator.paper()
    push = Pulse((100.0,) * 4, 1.0, 2.0)
    rows = []
    for limit in TORQUE_LIMITS:
        limits = limits_of(robot).with_effort(limit)
        for kind in ("clipped closed form", "qp"):
            runs = {}
            for pushed in (True, False):
                if kind == "qp":
                    ctrl = LimitAwareController(robot, limits=limits)
                    runs[pushed] = simulate(robot, ctrl, disturbance=push if pushed else None, duration=duration)
                else:
                    runs[pushed] = simulate(robot, DecouplingController(robot), disturbance=push if pushed else None,
                                            torque_limit=limit, duration=duration)
            a, b = runs[True], runs[False]
            active = (float(np.mean(a.bounds["tau_active"].any(axis=1))) if a.bounds is not None
                      else float(np.mean(np.any(np.abs(a.tau) >= limit * (1 - 1e-9), axis=1))))
            rows.append({"torque_limit": limit, "controller": kind, "status": a.status, "stop_time": a.stop_time,
                         "residual": a.decoupling_residual(b), "late_error": _late_error(a),
                         "bound_active": active, "peak_tau": float(np.nanmax(np.abs(a.tau)))})
    return rows


def tiago_table(duration: float = 6.0) -> dict:
    robot = MobileManipulator.example("tiago")
    sc = scenario_for(robot)
    task, push = Line(sc.line_start, sc.line_velocity), Pulse(sc.force, *sc.window)
    limits = limits_of(robot)
    out: dict = {"joints": list(limits.joints)}
    for kind in ("closed-form", "qp"):
        runs = {}
        for pushed in (True, False):
            ctrl = DecouplingController(robot, task) if kind == "closed-form" else LimitAwareController(robot, task)
            start = time.perf_counter()
            runs[pushed] = simulate(robot, ctrl, disturbance=push if pushed else None,
                                    initial_coordinates=sc.initial_coordinates, duration=duration,
                                    backend="reference")  # the QP's evaluation path, for the wall times
            out[f"{kind}_wall_s_{'pushed' if pushed else 'unpushed'}"] = time.perf_counter() - start
        a, b = runs[True], runs[False]
        usage = limit_usage(limits, a.coords, a.zeta, a.tau)
        entry = {"status": a.status, "residual": a.decoupling_residual(b), "usage": usage.describe()}
        if a.bounds is not None:
            active = a.bounds["tau_active"].any(axis=1) | a.bounds["acc_active"].any(axis=1)
            active |= b.bounds["tau_active"].any(axis=1) | b.bounds["acc_active"].any(axis=1)
            dy = np.max(np.abs(a.y - b.y), axis=1)
            entry["share_active"] = float(np.mean(active))
            entry["residual_where_inactive"] = float(np.max(dy[~active])) if (~active).any() else None
            entry["residual_where_active"] = float(np.max(dy[active])) if active.any() else None
        out[kind] = entry
    return out


def mujoco_table() -> list[dict]:
    from mm_pin.mujoco_plant import ContactSettings, simulation_one_mujoco

    robot = MobileManipulator.paper()
    rows = []
    for kind, options in (("closed-form", None), ("qp", {"limits": "urdf", "grip": GripBound(FRICTION),
                                                         "period": 1e-3})):
        results, _ = simulation_one_mujoco(robot, settings=ContactSettings(friction=FRICTION), ideal=False,
                                           cases=("disturbed", "undisturbed", "estimated"), controller=kind,
                                           controller_options=options)
        for case, res in results.items():
            slip = np.hypot(res.contact["slip_long"], res.contact["slip_lat"]) if res.contact else np.zeros((1, 2))
            rows.append({"controller": kind, "case": case, "status": res.status, "stop_time": res.stop_time,
                         "peak_slip_m_s": float(np.nanmax(slip)),
                         "grip": res.metadata.get("grip", {})})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/limits", help="folder for limits_study.json")
    parser.add_argument("--skip-mujoco", action="store_true")
    parser.add_argument("--headless", action="store_true", help="a quick version (the tests): short runs, no MuJoCo")
    args = parser.parse_args()
    report: dict = {"torque_limits": torque_limit_table(2.5 if args.headless else 6.0)}
    print("| torque limit [N m] | controller | status | residual [m] | late error [m] | bound active | peak |tau| |")
    print("|---|---|---|---|---|---|---|")
    for r in report["torque_limits"]:
        late = f"{r['late_error']:.2e}" if r["late_error"] is not None else "—"
        status = r["status"] if r["status"] == "completed" else f"{r['status']} at {r['stop_time']:.3f} s"
        print(f"| {r['torque_limit']:g} | {r['controller']} | {status} | {r['residual']:.3g} | {late} | "
              f"{r['bound_active']:.1%} | {r['peak_tau']:.2f} |")
    report["tiago"] = tiago_table(1.3 if args.headless else 6.0)
    t = report["tiago"]
    print("\n| TIAGo joint | closed form: effort, velocity, margin | QP: effort, velocity, margin |")
    print("|---|---|---|")
    for joint in t["joints"]:
        cells = []
        for kind in ("closed-form", "qp"):
            u = t[kind]["usage"]["joints"][joint]
            margin = f"{u['position_margin']:.3g}" if u["position_margin"] is not None else "—"
            eff = f"{u['effort']:.2f}" if u["effort"] is not None else "—"
            vel = f"{u['velocity']:.2f}" if u["velocity"] is not None else "—"
            cells.append(f"{eff}, {vel}, {margin}")
        print(f"| {joint} | {cells[0]} | {cells[1]} |")
    q = t["qp"]
    print(f"\nTIAGo QP: residual {q['residual']:.3g} m over the run; bounds active at {q['share_active']:.1%} of the "
          f"samples; residual where no bound was active in either run {q['residual_where_inactive']}, where one was "
          f"{q['residual_where_active']}; closed-form residual {t['closed-form']['residual']:.3g} m")
    if not (args.skip_mujoco or args.headless):
        report["mujoco"] = mujoco_table()
        print("\n| MuJoCo, friction 1.0 | case | status | peak slip [m/s] |")
        print("|---|---|---|---|")
        for r in report["mujoco"]:
            status = r["status"] if r["status"] == "completed" else f"{r['status']} at {r['stop_time']:.3f} s"
            print(f"| {r['controller']} | {r['case']} | {status} | {r['peak_slip_m_s']:.3g} |")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "limits_study.json").write_text(json.dumps(report, indent=2, default=float))
    print(f"\nwrote {out / 'limits_study.json'}")


if __name__ == "__main__":
    main()
