"""The momentum observer of D w: how well the law decouples with an estimate instead of a measured force.

No force is measured: a generalised-momentum observer, r_dot = K_O (D w - r), estimates the
generalised force D w from q, zeta and the applied torques, and the law uses r in place of D w.

  a. Sweep of the observer gain K_O on Simulation I's pulse (100 N on every component, 1 < t < 2 s).
  b. A sinusoidal push and a step at the default gain, against the measured-force law.
  c. Measurement noise on zeta with the discrete observer at 1 kHz, fed with a recorded run: the
     open-loop estimate quality under noise (a closed loop with noise needs sampled control,
     which the simulator does not have).
  d. Figures: observer_sweep.png, observer_estimate.png, observer_deviation.png.

--headless (used by the tests) runs a reduced study: 3 gains instead of 5, 3 s runs instead
of 6 s, and the noise study at the default gain only. The numbers in docs/observer.md are
from the full run.

Run:  python examples/observer_study.py [--out DIR] [--headless]
"""

import argparse
import dataclasses
import math
import time
from pathlib import Path

import numpy as np

from mm_pin import MobileManipulator
from mm_pin.control import DecouplingController
from mm_pin.disturbance import Sinusoid, Step
from mm_pin.observer import DEFAULT_OBSERVER_GAIN, DiscreteMomentumObserver, MomentumObserver, force_estimate
from mm_pin.plots import decoupling_figure, observer_figure, save_figure
from mm_pin.scenario import SIMULATION_I, simulation_one
from mm_pin.simulate import simulate
from mm_pin.trajectory import Line

GAINS = (10.0, 30.0, 100.0, 300.0, 1000.0)  # observer gains K_O swept [1/s]
HEADLESS_GAINS = (10.0, 100.0, 1000.0)  # the reduced sweep of --headless [1/s]
DURATION = SIMULATION_I.duration  # length of every run [s] (6 s)
HEADLESS_DURATION = 3.0  # length of every run with --headless [s]: the pulse and 1 s after it
GAIN = DEFAULT_OBSERVER_GAIN  # the default gain K_O [1/s] (100: a 10 ms time constant)
SETTLE = 0.1  # the estimate error is read this long after each switch of the force [s]
SINUSOID = Sinusoid(amplitude=(20.0, 20.0, 10.0, 10.0), frequency=1.0)  # [N], [Hz]
STEP = Step((50.0, 0.0, 0.0, 20.0), start=1.0)  # [N] from t = 1 s on
RATE = 1000.0  # sample rate of the discrete observer [1/s]
NOISE_STD = 1e-3  # standard deviation of the Gaussian noise on every entry of zeta [rad/s]
NOISE_STD_LARGE = 1e-2  # a ten times larger noise [rad/s]
NOISE_GAINS = (30.0, 100.0, 300.0)  # gains of the discrete observer in the noise study [1/s]
SEED = 20240601  # seed of numpy's default_rng for the noise


def fmt(value: float) -> str:
    """A number for the tables: 3 significant digits."""
    return f"{value:.3g}" if abs(value) >= 1e-3 or value == 0.0 else f"{value:.2e}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="results/observer", help="folder for the figures")
    parser.add_argument("--headless", action="store_true",
                        help="reduced study (3 gains, 3 s runs, one noise gain), files only (used by the tests)")
    args = parser.parse_args()
    out = Path(args.out)
    started = time.perf_counter()

    # The paper's robot and Simulation I (start, task line, Kp = 25, Kv = 10, the pulse window).
    robot = MobileManipulator.paper()
    gains = HEADLESS_GAINS if args.headless else GAINS
    duration = HEADLESS_DURATION if args.headless else DURATION
    noise_gains = (GAIN,) if args.headless else NOISE_GAINS
    scenario = dataclasses.replace(SIMULATION_I, duration=duration)
    t1, t2 = scenario.window
    print(f"{'reduced study (--headless)' if args.headless else 'full study'}: K_O in {gains} 1/s, "
          f"{duration:g} s runs")

    # a. The cases that do not depend on the gain: measured force, no force, no compensation.
    base = simulation_one(robot, scenario, cases=("disturbed", "undisturbed", "uncompensated"))
    undisturbed, unc = base["undisturbed"], base["uncompensated"]
    unc_deviation = unc.decoupling_residual(undisturbed)
    print(f"uncompensated: status {unc.status} at t = {unc.stop_time:.3f} s, "
          f"max |y_uncompensated - y_undisturbed| up to then = {unc_deviation:.3g} m")
    print(f"measured force: max |y_disturbed - y_undisturbed| = "
          f"{base['disturbed'].decoupling_residual(undisturbed):.2e} m")

    # a. The estimated case for each gain: output deviation from the undisturbed run, estimate error.
    rows, estimated = [], {}
    for gain in gains:
        res = simulation_one(robot, dataclasses.replace(scenario, observer_gain=gain), cases=("estimated",))
        res = estimated[gain] = res["estimated"]
        n = min(len(res.t), len(undisturbed.t))
        t = res.t[:n]
        deviation = np.max(np.abs(res.y[:n] - undisturbed.y[:n]), axis=1)
        error = np.max(np.abs(res.observer["r"] - res.observer["Dw"]), axis=1)[:n]
        rows.append({
            "gain": gain,
            "status": res.status,
            "residual": float(deviation.max()),
            "peak": float(deviation[(t >= t1) & (t <= t2)].max()),
            "until_unc": float(deviation[t <= unc.t[-1] + 1e-12].max()),
            "error": float(error.max()),
            "error_on": float(error[np.argmin(np.abs(t - (t1 + SETTLE)))]),
            "error_off": float(error[np.argmin(np.abs(t - (t2 + SETTLE)))]),
        })

    # a. The table (Markdown), and the slope of the residual against K_O on log-log axes.
    print()
    print(f"Observer gain sweep, Simulation I's pulse ({scenario.force[0]:g} N on every component, "
          f"{t1:g} < t < {t2:g} s), {duration:g} s runs:")
    print()
    print(f"| K_O [1/s] | 1/K_O [ms] | max \\|y_est - y_und\\| over the run [m] | peak deviation, "
          f"{t1:g} <= t <= {t2:g} s [m] | deviation up to t = {unc.t[-1]:.2f} s [m] | max \\|r - D w\\| [N m] | "
          f"\\|r - D w\\| at t = {t1 + SETTLE:g} s [N m] | at t = {t2 + SETTLE:g} s [N m] | status |")
    print("|---|---|---|---|---|---|---|---|---|")
    for row in rows:
        print(f"| {row['gain']:g} | {1e3 / row['gain']:.3g} | {fmt(row['residual'])} | {fmt(row['peak'])} | "
              f"{fmt(row['until_unc'])} | {fmt(row['error'])} | {fmt(row['error_on'])} | {fmt(row['error_off'])} | "
              f"{row['status']} |")
    print(f"| uncompensated | - | - | - | {fmt(unc_deviation)} | - | - | - | {unc.status} at "
          f"t = {unc.stop_time:.3f} s |")
    print()
    for a, b in zip(rows[:-1], rows[1:], strict=True):
        slope = math.log(b["residual"] / a["residual"]) / math.log(b["gain"] / a["gain"])
        print(f"log-log slope of the residual from K_O = {a['gain']:g} to {b['gain']:g} 1/s: {slope:.3f} "
              "(1/K_O is -1)")

    # a. Figure: residual and peak deviation against K_O, with a 1/K_O reference and the uncompensated case.
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2), layout="constrained")
    g = np.array([row["gain"] for row in rows])
    ax.loglog(g, [row["residual"] for row in rows], "o-", label="max |y_est - y_und| over the run")
    ax.loglog(g, [row["peak"] for row in rows], "s--", label=f"peak deviation, {t1:g} <= t <= {t2:g} s")
    ax.loglog(g, [row["until_unc"] for row in rows], "^:", label=f"deviation up to t = {unc.t[-1]:.2f} s")
    ref = rows[len(rows) // 2]
    ax.loglog(g, ref["residual"] * ref["gain"] / g, color="0.5", lw=1.0, label="1/K_O reference")
    ax.axhline(unc_deviation, color="tab:red", lw=1.0,
               label=f"uncompensated, up to its stop (t = {unc.stop_time:.2f} s, {unc.status})")
    ax.set_xlabel("observer gain K_O [1/s]")
    ax.set_ylabel("output deviation from the undisturbed run [m]")
    ax.set_title("Decoupling with the observer's estimate of D w")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    save_figure(fig, out / "observer_sweep.png")

    # b. A sinusoidal push and a step at the default gain: estimated against measured, both against no force.
    task = Line(scenario.line_start, scenario.line_velocity)
    print()
    print(f"Other disturbances, K_O = {GAIN:g} 1/s, {duration:g} s runs:")
    print()
    print("| disturbance | max \\|y_est - y_und\\| [m] | max \\|y_measured - y_und\\| [m] | max \\|r - D w\\| [N m] | "
          f"max \\|r - D w\\| from {SETTLE:g} s after the onset [N m] |")
    print("|---|---|---|---|---|")
    for label, dist, onset in (("sinusoid 20, 20, 10, 10 N at 1 Hz", SINUSOID, 0.0),
                               ("step 50, 0, 0, 20 N at t = 1 s", STEP, STEP.start)):
        runs = {}
        for case in ("measured", "estimated"):
            observer = MomentumObserver(robot, GAIN) if case == "estimated" else None
            controller = DecouplingController(robot, task, kp=scenario.kp, kv=scenario.kv,
                                              disturbance_estimate=observer)
            runs[case] = simulate(robot, controller, disturbance=dist,
                                  initial_coordinates=scenario.initial_coordinates, duration=duration)
        est = runs["estimated"]
        error = np.max(np.abs(est.observer["r"] - est.observer["Dw"]), axis=1)
        print(f"| {label} | {fmt(est.decoupling_residual(undisturbed))} | "
              f"{fmt(runs['measured'].decoupling_residual(undisturbed))} | {fmt(float(error.max()))} | "
              f"{fmt(float(error[est.t >= onset + SETTLE].max()))} |")

    # c. The estimated case sampled at 1 kHz: q, zeta and the torques a 1 kHz controller would have seen.
    sampled = simulation_one(robot, scenario, cases=("estimated",), dt=1.0 / RATE)["estimated"]
    t = sampled.t
    Dw = sampled.observer["Dw"]
    configurations = [robot.configuration_from_coordinates(c) for c in sampled.coords]
    frobenius = np.array([np.sum(robot.reduced_dynamics(q, z).P ** 2)
                          for q, z in zip(configurations, sampled.zeta, strict=True)])
    away = ~(((t >= t1) & (t <= t1 + SETTLE)) | ((t >= t2) & (t <= t2 + SETTLE)))

    # c. The discrete observer fed with the samples, zeta plus seeded Gaussian noise.
    print()
    print(f"Discrete observer at {RATE:g} samples/s on the recorded estimated run (K_O = {GAIN:g} 1/s in the loop),")
    print("zeta + Gaussian noise on every entry. Open-loop estimate quality under noise: the closed loop")
    print("with noise needs sampled control, which the simulator does not have.")
    print()
    print(f"| K_O [1/s] | noise std [rad/s] | RMS of r - D w [N m] | max \\|r - D w\\| [N m] | RMS, outside the "
          f"{SETTLE:g} s after each switch [N m] | max, outside them [N m] | RMS of r - r_noise-free [N m] | "
          "predicted RMS of the noise part [N m] |")
    print("|---|---|---|---|---|---|---|---|")
    continuous = (math.nan, math.nan)
    for gain in noise_gains:
        clean = None
        for std in (0.0, NOISE_STD, NOISE_STD_LARGE):
            observer = DiscreteMomentumObserver(robot, gain, rate=RATE)
            rng = np.random.default_rng(SEED)
            r = np.array([observer.update(q, z + rng.normal(0.0, std, z.shape) if std > 0 else z, tau)
                          for q, z, tau in zip(configurations, sampled.zeta, sampled.tau, strict=True)])
            clean = r if std == 0.0 else clean
            err = r - Dw
            # White noise n on zeta reaches r as K_O times a high-pass of P n; its variance gain is 2 / (2 - K_O dt).
            predicted = gain * std * math.sqrt(np.mean(frobenius) / robot.nzeta * 2.0 / (2.0 - gain / RATE))
            print(f"| {gain:g} | {std:g} | {fmt(float(np.sqrt(np.mean(err ** 2))))} | {fmt(float(np.abs(err).max()))} "
                  f"| {fmt(float(np.sqrt(np.mean(err[away] ** 2))))} | {fmt(float(np.abs(err[away]).max()))} | "
                  f"{fmt(float(np.sqrt(np.mean((r - clean) ** 2))))} | {fmt(predicted)} |")
            if gain == GAIN and std == 0.0:
                continuous = np.abs(r - sampled.observer["r"])
                continuous = (float(continuous.max()), float(continuous[away].max()))
    print()
    print(f"noise-free discrete observer (K_O = {GAIN:g} 1/s) against the continuous one on the same run: "
          f"max |r_discrete - r_continuous| = {continuous[0]:.3g} N m over the run, {continuous[1]:.3g} N m outside "
          f"the {SETTLE:g} s after each switch")
    # c. Why they differ: the simulated law is continuous, so the recorded torques change within a sample,
    # while the discrete observer holds each one over its sample (a bias of about dt/2 |d(Q tau)/dt|).
    rate_of_force = np.abs(np.diff(sampled.tau @ robot.Q.T, axis=0)).max(axis=1) * RATE
    rate_of_force[~(away[:-1] & away[1:])] = 0.0
    print(f"largest |d(Q tau)/dt| of the recorded run outside the {SETTLE:g} s after each switch: "
          f"{rate_of_force.max():.3g} N m/s at t = {t[np.argmax(rate_of_force)]:.3g} s; "
          f"dt/2 times it: {rate_of_force.max() / (2.0 * RATE):.3g} N m")

    # d. Figures of Simulation I at the default gain: the estimate, and the four cases' deviations.
    default = estimated.get(GAIN)
    if default is None:
        default = simulation_one(robot, scenario, cases=("estimated",))["estimated"]
    save_figure(observer_figure(default, scenario.window), out / "observer_estimate.png")

    # d. What the force estimate w_hat = D^+ r shows, in the middle of the pulse: D has rank 3.
    i = int(np.argmin(np.abs(default.t - 0.5 * (t1 + t2))))
    q = robot.configuration_from_coordinates(default.coords[i])
    estimate = force_estimate(robot.reduced_dynamics(q, default.zeta[i]).D, default.observer["r"][i])
    phi = default.coords[i, 2]
    heading = np.array([math.cos(phi), math.sin(phi)])
    forward = (default.w[i, :2] @ heading) * heading
    print()
    print(f"at t = {default.t[i]:g} s (K_O = {GAIN:g} 1/s): heading {math.degrees(phi):.1f} deg, rank(D) = "
          f"{estimate.rank}, identifiable {estimate.identifiable.tolist()}")
    print(f"  w = {np.round(default.w[i], 2).tolist()} N, w_hat = D^+ r = {np.round(estimate.w_hat, 2).tolist()} N; "
          f"the platform force's forward part (F . h) h = {np.round(forward, 2).tolist()} N")
    cases = {"disturbed": base["disturbed"], "undisturbed": undisturbed, "uncompensated": unc, "estimated": default}
    save_figure(decoupling_figure(cases, window=scenario.window), out / "observer_deviation.png")
    print()
    print(f"figures in {out}/: observer_sweep.png, observer_estimate.png, observer_deviation.png")
    print(f"study took {time.perf_counter() - started:.1f} s")
    if not args.headless:
        print("open the PNG files to see them")


if __name__ == "__main__":
    main()
