"""The paper's Figures 2-9 for Simulation I, as functions ``(result, ...) -> Figure``.

Nothing here calls ``show()``; :func:`save_figure` writes a figure atomically. The
figures follow section IV of the seed paper: Fig. 2 the motion, Figs. 3-6 joint and wheel
angles and rates, Fig. 7 the tracking errors, Figs. 8-9 the computed torques with and
without the disturbance. :func:`decoupling_figure` adds the comparison of the outputs of
the three cases.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from .io import atomic_write  # noqa: E402
from .limits import Limits  # noqa: E402
from .simulate import SimulationResult  # noqa: E402
from .vectors import PAPER_NAMES  # noqa: E402

__all__ = [
    "end_point_world",
    "fig2_motion",
    "fig3_joint_angles",
    "fig4_joint_rates",
    "fig5_wheel_angles",
    "fig6_wheel_rates",
    "fig7_tracking_errors",
    "fig8_platform_torques",
    "fig9_arm_torques",
    "decoupling_figure",
    "observer_figure",
    "slip_figure",
    "limits_figure",
    "save_figure",
    "paper_figures",
]


def end_point_world(result: SimulationResult) -> np.ndarray:
    """The end point's world path ``p0 + R(phi) y[2:4]`` (N, 2) [m]."""
    c, s = np.cos(result.coords[:, 2]), np.sin(result.coords[:, 2])
    vx, vy = result.y[:, 2], result.y[:, 3]
    return np.column_stack((result.coords[:, 0] + c * vx - s * vy, result.coords[:, 1] + s * vx + c * vy))


def _shade(ax, window: tuple[float, float] | None) -> None:
    if window is not None:
        ax.axvspan(window[0], window[1], color="0.85", zorder=0, label="disturbance")


def _time_plot(result: SimulationResult, series: Sequence[tuple[np.ndarray, str]], ylabel: str, title: str,
               window: tuple[float, float] | None = None) -> Figure:
    fig, ax = plt.subplots(figsize=(6.4, 3.6), layout="constrained")
    _shade(ax, window)
    for values, label in series:
        ax.plot(result.t, values, label=label)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    return fig


def fig2_motion(result: SimulationResult, *, half_length: float = 0.25, half_width: float = 0.171,
                every: float = 0.5) -> Figure:
    """Fig. 2: the platform drawn every ``every`` seconds (dashed squares), P0's path (+),
    the end point's path (solid) and the desired task line (dashed)."""
    fig, ax = plt.subplots(figsize=(6.4, 6.0), layout="constrained")
    step = max(1, int(round(every / (result.t[1] - result.t[0])))) if len(result.t) > 1 else 1
    corners = np.array([[half_length, half_width], [-half_length, half_width], [-half_length, -half_width],
                        [half_length, -half_width]])
    for i in range(0, len(result.t), step):
        x0, y0, phi = result.coords[i, :3]
        R = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
        ax.add_patch(Polygon(corners @ R.T + (x0, y0), closed=True, fill=False, ls="--", lw=0.8, color="0.4"))
        ax.plot(x0, y0, "+", color="tab:blue", ms=8)
    pe = end_point_world(result)
    ax.plot(result.coords[:, 0], result.coords[:, 1], color="tab:blue", lw=0.8, label="P0")
    ax.plot(pe[:, 0], pe[:, 1], "-", color="tab:red", lw=1.5, label="end point")
    ax.plot(result.yd[:, 0], result.yd[:, 1], "--", color="k", lw=1.0, label="task line")
    ax.set_aspect("equal")
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.set_title("Fig. 2 - motion of the mobile manipulator")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left")
    return fig


def fig3_joint_angles(result: SimulationResult) -> Figure:
    """Fig. 3: arm joint angles, in degrees for the paper's robot (as in the paper), else in
    the joints' own units [rad, or m for a prismatic joint]."""
    names = result.names.coordinates[5:]
    paper = result.names == PAPER_NAMES
    scale = np.degrees(1.0) if paper else 1.0
    series = [(scale * result.coords[:, 5 + k], name) for k, name in enumerate(names)]
    return _time_plot(result, series, "angle [deg]" if paper else "joint coordinate [rad or m]",
                      "Fig. 3 - joint angles of the manipulator")


def fig4_joint_rates(result: SimulationResult) -> Figure:
    """Fig. 4: arm joint rates [rad/s]."""
    series = [(result.zeta[:, 2 + k], name) for k, name in enumerate(result.names.zeta[2:])]
    return _time_plot(result, series, "rate [rad/s]", "Fig. 4 - rates of the joint angles")


def fig5_wheel_angles(result: SimulationResult) -> Figure:
    """Fig. 5: wheel angles [rad] (accumulated)."""
    return _time_plot(result, [(result.coords[:, 3], "theta_r"), (result.coords[:, 4], "theta_l")], "angle [rad]",
                      "Fig. 5 - wheel angles of the platform")


def fig6_wheel_rates(result: SimulationResult) -> Figure:
    """Fig. 6: wheel rates [rad/s]."""
    return _time_plot(result, [(result.zeta[:, 0], "dtheta_r"), (result.zeta[:, 1], "dtheta_l")], "rate [rad/s]",
                      "Fig. 6 - rates of the wheel angles")


def fig7_tracking_errors(result: SimulationResult) -> Figure:
    """Fig. 7: tracking errors ``e_i = y_i - y_d,i`` [m]."""
    return _time_plot(result, [(result.e[:, k], f"e{k + 1}") for k in range(result.e.shape[1])], "error [m]",
                      "Fig. 7 - tracking errors")


def _torque_figure(disturbed: SimulationResult, undisturbed: SimulationResult, cols: Sequence[int],
                   names: Sequence[str], title: str, window: tuple[float, float] | None) -> Figure:
    fig, axes = plt.subplots(len(cols), 1, figsize=(6.4, 2.5 * len(cols)), sharex=True, layout="constrained",
                             squeeze=False)
    axes = axes[:, 0]
    for ax, k, name in zip(axes, cols, names, strict=True):
        _shade(ax, window)
        ax.plot(disturbed.t, disturbed.tau[:, k], label="with disturbance")
        ax.plot(undisturbed.t, undisturbed.tau[:, k], "--", label="without disturbance")
        ax.set_ylabel(f"{name} [{'N m' if disturbed.names == PAPER_NAMES else 'N m or N'}]")
        ax.grid(True, alpha=0.3)
    axes[0].legend()
    axes[0].set_title(title)
    axes[-1].set_xlabel("t [s]")
    return fig


def fig8_platform_torques(disturbed: SimulationResult, undisturbed: SimulationResult,
                          window: tuple[float, float] | None = None) -> Figure:
    """Fig. 8: wheel torques with and without the disturbance (window shaded)."""
    return _torque_figure(disturbed, undisturbed, (0, 1), ("tau_r", "tau_l"), "Fig. 8 - platform torques", window)


def fig9_arm_torques(disturbed: SimulationResult, undisturbed: SimulationResult,
                     window: tuple[float, float] | None = None) -> Figure:
    """Fig. 9: arm torques with and without the disturbance (window shaded)."""
    names = disturbed.names.inputs[2:]
    return _torque_figure(disturbed, undisturbed, range(2, 2 + len(names)), names, "Fig. 9 - manipulator torques",
                          window)


def decoupling_figure(results: dict[str, SimulationResult], reference: str = "undisturbed",
                      window: tuple[float, float] | None = None) -> Figure:
    """Deviation of each case's outputs from the reference case, ``max_i |y_i - y_ref,i|`` [m], log scale."""
    fig, ax = plt.subplots(figsize=(6.4, 3.6), layout="constrained")
    _shade(ax, window)
    ref = results[reference]
    for name, res in results.items():
        if name == reference:
            continue
        n = min(len(res.t), len(ref.t))
        dev = np.max(np.abs(res.y[:n] - ref.y[:n]), axis=1)
        ax.semilogy(res.t[:n], np.maximum(dev, 1e-16), label=f"{name} (status: {res.status})")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"max |y - y_{reference}| [m]")
    ax.set_title("Decoupling: output deviation caused by the disturbance")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    return fig


def observer_figure(result: SimulationResult, window: tuple[float, float] | None = None) -> Figure:
    """The momentum observer at work: its residual ``r`` against the true ``D w`` (generalised
    forces, top), and the force estimate ``w_hat = D^+ r`` against the true ``w`` (bottom).

    Raises:
        InputError: the result has no observer record.
    """
    from .errors import InputError

    if result.observer is None:
        raise InputError("this result has no observer record (run with disturbance_estimate=MomentumObserver)")
    obs = result.observer
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(6.4, 6.4), sharex=True, layout="constrained")
    for ax in (top, bottom):
        _shade(ax, window)
        ax.grid(True, alpha=0.3)
    for k, name in enumerate(result.names.zeta):
        (line,) = top.plot(result.t, obs["Dw"][:, k], lw=2.0, alpha=0.45, label=f"(D w) on {name}")
        top.plot(result.t, obs["r"][:, k], "--", color=line.get_color(), lw=1.0)
    top.set_ylabel("generalised force [N m]")
    top.set_title("Observer: r (dashed) against the true D w (solid)")
    top.legend(fontsize="small", ncol=2)
    for k, name in enumerate(result.names.disturbance):
        (line,) = bottom.plot(result.t, result.w[:, k], lw=2.0, alpha=0.45, label=f"{name} true")
        bottom.plot(result.t, obs["w_hat"][:, k], "--", color=line.get_color(), lw=1.0)
    bottom.set_ylabel("force [N]")
    bottom.set_xlabel("t [s]")
    bottom.set_title("Force estimate D^+ r (dashed) against w (solid)")
    bottom.legend(fontsize="small", ncol=2)
    return fig


def slip_figure(results: dict[str, SimulationResult], window: tuple[float, float] | None = None,
                case: str = "disturbed") -> Figure:
    """The wheels' grip in a contact-physics run (:mod:`mm_pin.mujoco_plant`): each wheel's slip speed
    (top), friction use ``|F_t| / (mu N)`` (middle, 1 = at the friction limit) and normal force
    (bottom), for ``case`` and, dashed, the undisturbed case.

    Raises:
        InputError: the result has no contact record.
    """
    from .errors import InputError

    res = results.get(case)
    if res is None or res.contact is None:
        raise InputError(f"case {case!r} has no contact record (run it on the MuJoCo plant)")
    mu = float(res.metadata.get("mujoco", {}).get("friction", np.nan))
    fig, axes = plt.subplots(3, 1, figsize=(6.4, 7.2), sharex=True, layout="constrained")
    for ax in axes:
        _shade(ax, window)
        ax.grid(True, alpha=0.3)
    for name, style in ((case, "-"), ("undisturbed", "--")):
        other = results.get(name)
        if other is None or other.contact is None or (style == "--" and name == case):
            continue
        c = other.contact
        for j, side in enumerate(("right", "left")):
            speed = np.hypot(c["slip_long"][:, j], c["slip_lat"][:, j])
            use = np.hypot(c["friction_long"][:, j], c["friction_lat"][:, j]) / np.where(
                c["normal"][:, j] > 0, mu * c["normal"][:, j], np.nan)
            colour = "C0" if side == "right" else "C1"
            axes[0].semilogy(other.t, np.maximum(speed, 1e-9), style, color=colour, lw=1.0, label=f"{side}, {name}")
            axes[1].plot(other.t, use, style, color=colour, lw=1.0)
            axes[2].plot(other.t, c["normal"][:, j], style, color=colour, lw=1.0)
    axes[0].set_ylabel("slip speed [m/s]")
    axes[0].set_title(f"Wheel grip on MuJoCo (friction {mu:g})")
    axes[0].legend(fontsize="small", ncol=2)
    axes[1].axhline(1.0, color="k", lw=0.8)
    axes[1].set_ylabel("friction use |F_t| / (mu N)")
    axes[2].set_ylabel("normal force [N]")
    axes[2].set_xlabel("t [s]")
    return fig


def limits_figure(result: SimulationResult, limits: Limits, window: tuple[float, float] | None = None) -> Figure:
    """Limit usage per joint over time: ``|tau| / effort`` (top), ``|zeta| / velocity`` (middle) and the
    position margin to the nearer end of the range (bottom) for every joint that has that limit; the line
    at 1 (top, middle) and at 0 (bottom) is the limit."""
    from .limits import usage_series

    series = usage_series(limits, result.coords, result.zeta, result.tau)
    fig, axes = plt.subplots(3, 1, figsize=(6.4, 7.6), sharex=True, layout="constrained")
    for ax in axes:
        _shade(ax, window)
        ax.grid(True, alpha=0.3)
    for ax, key, has in ((axes[0], "effort", np.isfinite(limits.effort)), (axes[1], "velocity",
                         np.isfinite(limits.velocity)), (axes[2], "position_margin",
                                                         np.isfinite(limits.upper - limits.lower))):
        for k, joint in enumerate(limits.joints):
            if has[k]:
                ax.plot(result.t, series[key][:, k], lw=1.0, color=f"C{k % 10}", label=joint)
    axes[0].axhline(1.0, color="k", lw=0.8)
    axes[1].axhline(1.0, color="k", lw=0.8)
    axes[2].axhline(0.0, color="k", lw=0.8)
    axes[0].set_ylabel("|tau| / effort limit")
    axes[1].set_ylabel("|zeta| / velocity limit")
    axes[2].set_ylabel("position margin [rad or m]")
    axes[2].set_xlabel("t [s]")
    controller = result.metadata.get("controller", "closed-form")
    axes[0].set_title(f"Limit usage ({limits.source} limits, {controller} controller)")
    handles = [plt.Line2D([], [], color=f"C{k % 10}", lw=1.0, label=joint) for k, joint in enumerate(limits.joints)]
    axes[0].legend(handles=handles, fontsize="x-small", ncol=3)
    return fig


def save_figure(fig: Figure, path: str | Path, dpi: int = 120) -> Path:
    """Write ``fig`` as PNG to ``path`` atomically and close it."""
    try:
        return atomic_write(Path(path), lambda tmp: fig.savefig(tmp, format="png", dpi=dpi))
    finally:
        plt.close(fig)


def paper_figures(results: dict[str, SimulationResult], window: tuple[float, float] | None) -> dict[str, Figure]:
    """Figures 2-9 (and the decoupling comparison) keyed by file name."""
    dist, undist = results["disturbed"], results["undisturbed"]
    figs = {
        "fig2_motion.png": fig2_motion(dist),
        "fig3_joint_angles.png": fig3_joint_angles(dist),
        "fig4_joint_rates.png": fig4_joint_rates(dist),
        "fig5_wheel_angles.png": fig5_wheel_angles(dist),
        "fig6_wheel_rates.png": fig6_wheel_rates(dist),
        "fig7_tracking_errors.png": fig7_tracking_errors(dist),
        "fig8_platform_torques.png": fig8_platform_torques(dist, undist, window),
        "fig9_arm_torques.png": fig9_arm_torques(dist, undist, window),
    }
    if len(results) > 2:
        figs["fig10_decoupling.png"] = decoupling_figure(results, window=window)
    est = results.get("estimated")
    if est is not None and est.observer is not None:
        figs["fig11_observer.png"] = observer_figure(est, window)
    return figs
