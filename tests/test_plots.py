"""What the figures draw: the lines' data are the recorded quantities, computed here by hand."""

from types import SimpleNamespace

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from mm_pin.errors import InputError  # noqa: E402
from mm_pin.plots import slip_figure  # noqa: E402


@pytest.fixture(autouse=True)
def _close_figures():
    """Close what a test drew (the figures stay open in pyplot until closed)."""
    import matplotlib.pyplot as plt

    yield
    plt.close("all")


def _contact_run(scale: float) -> SimpleNamespace:
    """A contact-physics record of 3 samples: the right wheel sliding 3-4-5, the left one lifted off
    (normal force 0) at the last sample."""
    contact = {
        "slip_long": scale * np.array([[3.0, 0.0], [0.0, 1.0], [6.0, 0.0]]),
        "slip_lat": scale * np.array([[4.0, 0.0], [0.0, 0.0], [8.0, 2.0]]),
        "friction_long": np.array([[30.0, 5.0], [0.0, 0.0], [60.0, 1.0]]),
        "friction_lat": np.array([[40.0, 0.0], [0.0, 0.0], [80.0, 1.0]]),
        "normal": np.array([[100.0, 50.0], [100.0, 50.0], [200.0, 0.0]]),
    }
    return SimpleNamespace(t=np.array([0.0, 0.5, 1.0]), contact=contact, metadata={"mujoco": {"friction": 0.5}})


def test_the_grip_figure_draws_slip_speed_friction_use_and_normal_force_per_wheel():
    fig = slip_figure({"disturbed": _contact_run(1.0), "undisturbed": _contact_run(0.0)}, window=(0.2, 0.8))
    speed, use, normal = fig.axes
    assert "friction 0.5" in speed.get_title()
    assert all(speed.get_shared_x_axes().joined(speed, ax) for ax in (use, normal))  # one time axis for the three
    data = {ax: [line for line in ax.get_lines() if len(line.get_xdata()) == 3] for ax in fig.axes}
    solid = {ax: [line for line in lines if line.get_linestyle() == "-"] for ax, lines in data.items()}
    dashed = {ax: [line for line in lines if line.get_linestyle() == "--"] for ax, lines in data.items()}
    right, left = solid[speed]
    assert np.allclose(right.get_ydata(), [5.0, 1e-9, 10.0]) and np.allclose(left.get_ydata(), [1e-9, 1.0, 2.0])
    assert right.get_label() == "right, disturbed" and left.get_label() == "left, disturbed"
    # |F_t| / (mu N): 50 / (0.5 100) = 1 at the first sample; the lifted wheel has no friction use (NaN)
    use_right, use_left = solid[use]
    assert np.allclose(use_right.get_ydata(), [1.0, 0.0, 1.0])
    assert np.allclose(use_left.get_ydata()[:2], [0.2, 0.0]) and np.isnan(use_left.get_ydata()[2])
    assert [line.get_ydata().tolist() for line in solid[normal]] == [[100.0, 100.0, 200.0], [50.0, 50.0, 0.0]]
    # the undisturbed case, dashed, slides at the floor of the log axis
    assert len(dashed[speed]) == 2 and all(np.allclose(line.get_ydata(), 1e-9) for line in dashed[speed])
    # the friction limit, a line at 1 across the middle axes
    assert [line.get_ydata() for line in use.get_lines() if len(line.get_xdata()) == 2] == [[1.0, 1.0]]
    assert speed.get_yscale() == "log" and normal.get_xlabel() == "t [s]"


def test_the_grip_figure_needs_a_contact_record():
    plain = SimpleNamespace(t=np.zeros(1), contact=None, metadata={})
    with pytest.raises(InputError, match="case 'disturbed' has no contact record"):
        slip_figure({"disturbed": plain})
    with pytest.raises(InputError, match="case 'pushed' has no contact record"):
        slip_figure({"disturbed": _contact_run(1.0)}, case="pushed")
    one = slip_figure({"disturbed": _contact_run(1.0)})  # no undisturbed case: the disturbed lines only
    assert len([line for line in one.axes[0].get_lines() if line.get_linestyle() == "--"]) == 0


def test_the_end_points_world_path_is_pinocchios_end_frame(robot):
    """Fig. 2's end-point path ``p0 + R(phi) y[2:4]`` is where forward kinematics puts the end frame, at
    every sample of a run that turns the platform; Fig. 2 draws exactly that path."""
    import pinocchio as pin

    from mm_pin.control import DecouplingController
    from mm_pin.plots import end_point_world, fig2_motion
    from mm_pin.simulate import simulate

    result = simulate(robot, DecouplingController(robot), duration=1.0, dt=0.1)
    assert np.ptp(result.coords[:, 2]) > 0.05  # the heading changes: a rotation error would show
    data = robot.model.createData()
    want = []
    for coords in result.coords:
        pin.framesForwardKinematics(robot.model, data, robot.configuration(*coords))
        want.append(data.oMf[robot.frame_end].translation[:2].copy())
    path = end_point_world(result)
    assert np.allclose(path, want, rtol=0, atol=1e-12)
    fig = fig2_motion(result)
    drawn = [line for line in fig.axes[0].get_lines() if line.get_label() == "end point"]
    assert len(drawn) == 1 and np.array_equal(np.column_stack(drawn[0].get_data()), path)


def _torque_run(offset: float) -> SimpleNamespace:
    """A 5-sample record of the paper's robot whose four torque columns differ from one another."""
    from mm_pin.vectors import PAPER_NAMES

    t = np.linspace(0.0, 1.0, 5)
    tau = offset + np.column_stack([10.0 * k + t for k in range(4)])
    return SimpleNamespace(t=t, tau=tau, names=PAPER_NAMES)


def test_the_arm_torque_figure_has_a_panel_per_arm_input_showing_its_torque():
    """Fig. 9 has one panel per arm input (tau1, tau2 for the paper's robot), named by that input and
    drawing its torque column, with the disturbance (solid) and without (dashed)."""
    from mm_pin.plots import fig9_arm_torques

    disturbed, undisturbed = _torque_run(100.0), _torque_run(0.0)
    fig = fig9_arm_torques(disturbed, undisturbed)
    assert len(fig.axes) == 2
    for ax, column, name in zip(fig.axes, (2, 3), ("tau1", "tau2"), strict=True):
        assert ax.get_ylabel().split()[0] == name
        solid, dashed = ax.get_lines()
        assert np.array_equal(solid.get_ydata(), disturbed.tau[:, column])
        assert np.array_equal(dashed.get_ydata(), undisturbed.tau[:, column])
        assert np.array_equal(solid.get_xdata(), disturbed.t)
    assert [text.get_text() for text in fig.axes[0].get_legend().get_texts()] == [
        "with disturbance", "without disturbance"]


def test_the_torque_figures_panels_share_one_time_axis():
    """Figs. 8 and 9 stack their panels on one shared time axis (zooming one zooms all)."""
    from mm_pin.plots import fig8_platform_torques, fig9_arm_torques

    for figure in (fig8_platform_torques, fig9_arm_torques):
        top, bottom = figure(_torque_run(1.0), _torque_run(0.0), (0.2, 0.4)).axes
        assert top.get_shared_x_axes().joined(top, bottom), figure.__name__


def _planar_run(n: int = 21, dt: float = 0.1) -> SimpleNamespace:
    """A record of ``n`` samples ``dt`` apart: the platform drives along x while turning."""
    t = dt * np.arange(n)
    coords = np.zeros((n, 7))
    coords[:, 0], coords[:, 1], coords[:, 2] = 0.5 * t, 0.1 * t, 0.3 * t
    y = np.column_stack((coords[:, 0] + 0.8, coords[:, 1], np.full(n, 0.8), np.zeros(n)))
    return SimpleNamespace(t=t, coords=coords, y=y, yd=y[:, :2] + 0.01)


def test_the_motion_figure_draws_the_platform_every_given_interval_at_its_pose():
    """Fig. 2 draws the platform's outline every ``every`` seconds (here at t = 0, 0.5, ... 2 s), each
    one centred on P0 at that time."""
    from matplotlib.patches import Polygon

    from mm_pin.plots import fig2_motion

    run = _planar_run()
    for every, times in ((0.5, [0.0, 0.5, 1.0, 1.5, 2.0]), (1.0, [0.0, 1.0, 2.0])):
        outlines = [p for p in fig2_motion(run, every=every).axes[0].patches if isinstance(p, Polygon)]
        assert len(outlines) == len(times), every
        centres = np.array([p.get_xy()[:4].mean(axis=0) for p in outlines])
        want = np.column_stack((0.5 * np.array(times), 0.1 * np.array(times)))
        assert np.allclose(centres, want, atol=1e-9)


def test_the_motion_figure_of_a_short_record_draws_the_platform_only_at_the_given_interval():
    """A record of one or two samples follows the same rule as a long one: one sample gives one outline (no
    sampling step to read), and two samples 0.1 s apart give one outline at t = 0 for a 0.5 s interval but
    two for a 0.1 s one (the step is the interval over the sampling, whatever the record's length); an
    interval that is a whole number of samples in exact arithmetic (0.3 s over 0.1 s, 2.999... in floats)
    is that number, not one fewer."""
    from matplotlib.patches import Polygon

    from mm_pin.plots import fig2_motion

    for n, every, times in ((1, 0.5, [0.0]), (2, 0.5, [0.0]), (2, 0.1, [0.0, 0.1]), (3, 0.2, [0.0, 0.2]),
                             (7, 0.3, [0.0, 0.3, 0.6])):
        outlines = [p for p in fig2_motion(_planar_run(n), every=every).axes[0].patches if isinstance(p, Polygon)]
        centres = np.array([p.get_xy()[:4].mean(axis=0) for p in outlines])
        want = np.column_stack((0.5 * np.array(times), 0.1 * np.array(times)))
        assert centres.shape == want.shape and np.allclose(centres, want, atol=1e-9), (n, every)


def test_the_decoupling_figure_draws_each_cases_deviation_from_the_named_reference():
    """The decoupling figure draws, for every case but the reference, ``max_i |y_i - y_ref,i|`` over
    time, and its y axis names the reference case it was given."""
    from mm_pin.plots import decoupling_figure

    t = np.linspace(0.0, 1.0, 4)
    base = np.zeros((4, 4))
    results = {
        "undisturbed": SimpleNamespace(t=t, y=base, status="ok"),
        "disturbed": SimpleNamespace(t=t, y=base + [[0.0, 0.0, 0.0, 0.0], [0.1, -0.3, 0.0, 0.0],
                                                    [0.0, 0.0, 0.2, 0.0], [0.0, 0.0, 0.0, -0.4]], status="ok"),
    }
    fig = decoupling_figure(results, reference="disturbed")
    ax = fig.axes[0]
    [line] = ax.get_lines()
    assert line.get_label() == "undisturbed (status: ok)"
    assert np.allclose(line.get_ydata(), [1e-16, 0.3, 0.2, 0.4])
    assert "disturbed" in ax.get_ylabel() and "undisturbed" not in ax.get_ylabel()
    assert "undisturbed" in decoupling_figure(results).axes[0].get_ylabel()


def test_the_observer_figure_draws_the_true_force_against_its_estimate():
    """The observer figure's lower panel draws, per disturbance component, the true ``w`` (the line
    labelled "... true") and the estimate ``w_hat`` dashed in the same colour; the upper panel
    ``D w`` against the residual ``r``."""
    from mm_pin.plots import observer_figure
    from mm_pin.vectors import PAPER_NAMES

    t = np.linspace(0.0, 1.0, 6)
    w = np.column_stack([(k + 1.0) * np.sin(3.0 * t + k) for k in range(4)])
    observer = {"Dw": 2.0 * w, "r": 2.0 * w + 0.01, "w_hat": w + 0.05}
    run = SimpleNamespace(t=t, w=w, observer=observer, names=PAPER_NAMES)
    top, bottom = observer_figure(run, window=(0.2, 0.4)).axes
    panels = ((top, observer["Dw"], observer["r"], [f"(D w) on {n}" for n in PAPER_NAMES.zeta]),
              (bottom, w, observer["w_hat"], [f"{n} true" for n in PAPER_NAMES.disturbance]))
    for ax, truth, estimate, labels in panels:
        lines = ax.get_lines()
        assert len(lines) == 8
        for k, label in enumerate(labels):
            solid, dashed = lines[2 * k], lines[2 * k + 1]
            assert solid.get_label() == label
            assert np.array_equal(solid.get_xdata(), t) and np.array_equal(solid.get_ydata(), truth[:, k])
            assert np.array_equal(dashed.get_xdata(), t) and np.array_equal(dashed.get_ydata(), estimate[:, k])
            assert dashed.get_linestyle() == "--" and dashed.get_color() == solid.get_color()
        assert [text.get_text() for text in ax.get_legend().get_texts()] == ["disturbance", *labels]


def test_the_grip_figure_gives_each_wheel_one_colour_on_every_panel():
    """Only the top panel has a legend: each wheel's lines on the lower panels have the colour of its
    legend entry, and the two wheels' colours differ."""
    from matplotlib.colors import to_hex

    fig = slip_figure({"disturbed": _contact_run(1.0), "undisturbed": _contact_run(0.0)})
    legend = {text.get_text(): to_hex(handle.get_color())
              for text, handle in zip(fig.axes[0].get_legend().get_texts(), fig.axes[0].get_legend().legend_handles,
                                      strict=True)}
    right, left = legend["right, disturbed"], legend["left, disturbed"]
    assert right != left
    for ax in fig.axes:
        solid = [to_hex(line.get_color()) for line in ax.get_lines() if len(line.get_xdata()) == 3
                 and line.get_linestyle() == "-"]
        assert solid == [right, left], ax.get_ylabel()


def test_the_limits_figure_draws_each_joints_usage_and_the_limit_line(robot):
    """The limits figure draws ``|tau| / effort`` (top) and ``|zeta| / velocity`` (middle) of each
    limited joint, labelled by the joint, against the limit drawn as a line at 1; the position margin
    (bottom) against a line at 0."""
    from mm_pin.limits import limits_of
    from mm_pin.plots import limits_figure

    limits = limits_of(robot)  # the arm joints: 1000 N m, 100 rad/s, +-2 pi rad; the wheels unlimited
    t = np.linspace(0.0, 1.0, 5)
    coords = np.zeros((5, 7))
    coords[:, 5], coords[:, 6] = 1.0 * t, -2.0 * t
    zeta = np.column_stack((t, t, 50.0 * t, -20.0 * t))
    tau = np.column_stack((t, t, 800.0 * t, -300.0 * t))
    run = SimpleNamespace(t=t, coords=coords, zeta=zeta, tau=tau, metadata={})
    top, middle, bottom = limits_figure(run, limits).axes
    want = {top: ([0.8 * t, 0.3 * t], 1.0), middle: ([0.5 * t, 0.2 * t], 1.0),
            bottom: ([2 * np.pi - t, 2 * np.pi - 2.0 * t], 0.0)}
    for ax, (usage, at) in want.items():
        data = [line for line in ax.get_lines() if len(line.get_xdata()) == 5]
        assert [line.get_label() for line in data] == ["arm_joint1", "arm_joint2"]
        for line, values in zip(data, usage, strict=True):
            assert np.allclose(line.get_ydata(), values)
        [limit] = [line for line in ax.get_lines() if len(line.get_xdata()) == 2]
        assert np.array_equal(limit.get_ydata(), [at, at]), ax.get_ylabel()


def test_the_motion_figure_draws_the_platform_every_half_second_by_default():
    """Without ``every``, Fig. 2 draws the platform's outline every 0.5 s, as the paper's figure does."""
    from matplotlib.patches import Polygon

    from mm_pin.plots import fig2_motion

    outlines = [p for p in fig2_motion(_planar_run()).axes[0].patches if isinstance(p, Polygon)]
    centres = np.array([p.get_xy()[:4].mean(axis=0) for p in outlines])
    times = np.array([0.0, 0.5, 1.0, 1.5, 2.0])
    assert np.allclose(centres, np.column_stack((0.5 * times, 0.1 * times)), atol=1e-9)


def test_the_joint_angle_figure_shows_the_paper_robots_angles_in_degrees():
    """For the paper's robot, Fig. 3 draws each arm joint's angle converted from radians to degrees
    (1 rad is 57.3 deg), in the axis' stated unit."""
    from mm_pin.plots import fig3_joint_angles
    from mm_pin.vectors import PAPER_NAMES

    t = np.linspace(0.0, 1.0, 5)
    coords = np.zeros((5, 7))
    coords[:, 5], coords[:, 6] = 1.0, -0.5 * t
    ax = fig3_joint_angles(SimpleNamespace(t=t, coords=coords, names=PAPER_NAMES)).axes[0]
    first, second = ax.get_lines()
    assert "deg" in ax.get_ylabel()
    assert np.allclose(first.get_ydata(), 57.2958, rtol=1e-4)
    assert np.allclose(second.get_ydata(), -28.6479 * t, rtol=1e-4)


def _paper_run(status: str = "completed") -> SimpleNamespace:
    """A record of the paper's robot (5 samples) with every field the paper's figures read."""
    from mm_pin.vectors import PAPER_NAMES

    n = 5
    t = np.linspace(0.0, 2.0, n)
    ramp = np.outer(t, np.ones(4))
    return SimpleNamespace(t=t, coords=np.column_stack((t, 0.1 * t, 0.2 * t, t, t, 1 + 0 * t, -t)),
                           zeta=ramp, y=ramp, yd=ramp[:, :2], e=0.01 * ramp, tau=ramp, w=ramp, status=status,
                           names=PAPER_NAMES, observer={"r": ramp, "Dw": ramp, "w_hat": ramp})


# (file, title, x label, y labels top to bottom, legend of the first panel), from the paper's captions
# (Figs. 2-9) and the quantities' units: angles of the paper's robot in degrees as in its Fig. 3.
PAPER_FIGURE_LABELS = [
    ("fig2_motion.png", "Fig. 2 - motion of the mobile manipulator", "X [m]", ["Y [m]"],
     ["P0", "end point", "task line"]),
    ("fig3_joint_angles.png", "Fig. 3 - joint angles of the manipulator", "t [s]", ["angle [deg]"],
     ["theta1", "theta2"]),
    ("fig4_joint_rates.png", "Fig. 4 - rates of the joint angles", "t [s]", ["rate [rad/s]"],
     ["dtheta1", "dtheta2"]),
    ("fig5_wheel_angles.png", "Fig. 5 - wheel angles of the platform", "t [s]", ["angle [rad]"],
     ["theta_r", "theta_l"]),
    ("fig6_wheel_rates.png", "Fig. 6 - rates of the wheel angles", "t [s]", ["rate [rad/s]"],
     ["dtheta_r", "dtheta_l"]),
    ("fig7_tracking_errors.png", "Fig. 7 - tracking errors", "t [s]", ["error [m]"], ["e1", "e2", "e3", "e4"]),
    ("fig8_platform_torques.png", "Fig. 8 - platform torques", "t [s]", ["tau_r [N m]", "tau_l [N m]"],
     ["disturbance", "with disturbance", "without disturbance"]),
    ("fig9_arm_torques.png", "Fig. 9 - manipulator torques", "t [s]", ["tau1 [N m]", "tau2 [N m]"],
     ["disturbance", "with disturbance", "without disturbance"]),
    ("fig10_decoupling.png", "Decoupling: output deviation caused by the disturbance", "t [s]",
     ["max |y - y_undisturbed| [m]"], ["disturbance", "disturbed (status: completed)",
                                       "uncompensated (status: singular)", "estimated (status: completed)"]),
    ("fig11_observer.png", "Observer: r (dashed) against the true D w (solid)", "t [s]",
     ["generalised force [N m]", "force [N]"], ["disturbance"] + [f"(D w) on {n}" for n in
                                                                 ("dtheta_r", "dtheta_l", "dtheta1", "dtheta2")]),
]


@pytest.mark.parametrize("name, title, xlabel, ylabels, legend", PAPER_FIGURE_LABELS,
                         ids=[row[0] for row in PAPER_FIGURE_LABELS])
def test_each_figure_names_what_it_shows_and_in_which_unit(name, title, xlabel, ylabels, legend):
    """Each of the paper's figures (and the decoupling and observer figures) is titled by what it
    shows (the paper's figure number for Figs. 2-9), labels the time or plane axis and each panel's
    quantity with its unit, and its first panel's legend names every line drawn."""
    import matplotlib.pyplot as plt

    from mm_pin.plots import paper_figures

    results = {"disturbed": _paper_run(), "undisturbed": _paper_run(), "uncompensated": _paper_run("singular"),
               "estimated": _paper_run()}
    figs = paper_figures(results, window=(0.5, 1.0))
    try:
        axes = [ax for ax in figs[name].axes if ax.get_ylabel()]
        assert axes[0].get_title() == title
        assert axes[-1].get_xlabel() == xlabel
        assert [ax.get_ylabel() for ax in axes] == ylabels
        assert [text.get_text() for text in axes[0].get_legend().get_texts()] == legend
    finally:
        for fig in figs.values():
            plt.close(fig)


def test_the_second_observer_and_grip_panels_say_what_they_show():
    """The observer figure's lower panel is titled for the force estimate and names each true force;
    the grip figure's title gives the friction coefficient of the run and its panels their units."""
    import matplotlib.pyplot as plt

    from mm_pin.plots import observer_figure

    fig = observer_figure(_paper_run())
    bottom = fig.axes[1]
    assert bottom.get_title() == "Force estimate D^+ r (dashed) against w (solid)"
    assert [t.get_text() for t in bottom.get_legend().get_texts()] == [f"w{k} true" for k in range(1, 5)]
    plt.close(fig)
    fig = slip_figure({"disturbed": _contact_run(1.0), "undisturbed": _contact_run(0.0)})
    speed, use, normal = fig.axes
    assert speed.get_title() == "Wheel grip on MuJoCo (friction 0.5)"
    assert [ax.get_ylabel() for ax in fig.axes] == ["slip speed [m/s]", "friction use |F_t| / (mu N)",
                                                    "normal force [N]"]
    assert normal.get_xlabel() == "t [s]"
    assert [t.get_text() for t in speed.get_legend().get_texts()] == [
        "right, disturbed", "left, disturbed", "right, undisturbed", "left, undisturbed"]
    plt.close(fig)


def test_the_limits_figure_names_the_limits_source_and_the_controller_that_ran(robot):
    """The limits figure's title names where the limits come from and the controller of the run: the one in
    its metadata (``qp`` for the limit-aware law), else the closed-form law, whose runs record none."""
    import matplotlib.pyplot as plt

    from mm_pin.limits import limits_of
    from mm_pin.plots import limits_figure

    limits = limits_of(robot)
    t = np.linspace(0.0, 1.0, 3)
    run = SimpleNamespace(t=t, coords=np.zeros((3, 7)), zeta=np.zeros((3, 4)), tau=np.zeros((3, 4)), metadata={})
    for metadata, title in (({}, "Limit usage (urdf limits, closed-form controller)"),
                            ({"controller": "qp"}, "Limit usage (urdf limits, qp controller)")):
        run.metadata = metadata
        fig = limits_figure(run, limits)
        assert fig.axes[0].get_title() == title
        plt.close(fig)


def test_the_motion_figure_draws_each_outline_turned_by_the_heading_p0s_path_and_the_task_line():
    """Fig. 2 in the plane (equal scales): each platform outline is the 0.5 m x 0.342 m rectangle turned by
    the heading phi about P0 (corner ``(+-L, +-W)`` at ``P0 + R(phi) (+-L, +-W)``), a + marks P0 there, the
    P0 line is the recorded path and the task line the desired end-point path ``yd``; an interval shorter
    than the sampling draws every sample."""
    from matplotlib.patches import Polygon

    from mm_pin.plots import fig2_motion

    run = _planar_run()  # phi = 0.3 t
    ax = fig2_motion(run).axes[0]
    outlines = [p for p in ax.patches if isinstance(p, Polygon)]
    times = [0.0, 0.5, 1.0, 1.5, 2.0]
    for outline, t in zip(outlines, times, strict=True):
        x0, y0, phi = 0.5 * t, 0.1 * t, 0.3 * t
        c, s = np.cos(phi), np.sin(phi)
        want = [(x0 + lx * c - ly * s, y0 + lx * s + ly * c)
                for lx, ly in ((0.25, 0.171), (-0.25, 0.171), (-0.25, -0.171), (0.25, -0.171))]
        assert np.allclose(outline.get_xy()[:4], want, atol=1e-12), t
    marks = [line for line in ax.get_lines() if line.get_marker() == "+"]
    assert np.allclose([line.get_xydata()[0] for line in marks], [(0.5 * t, 0.1 * t) for t in times])
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert np.array_equal(lines["P0"].get_xydata(), run.coords[:, :2])
    assert np.array_equal(lines["task line"].get_xydata(), run.yd)
    assert ax.get_aspect() == 1.0
    dense = [p for p in fig2_motion(run, every=0.05).axes[0].patches if isinstance(p, Polygon)]
    assert len(dense) == len(run.t)


def _general_run(n_arm: int = 3) -> SimpleNamespace:
    """A 4-sample record of a robot of ``n_arm`` arm joints (not the paper's) in which every column of every
    array differs from the others."""
    from mm_pin.vectors import RobotNames

    names = RobotNames.for_arm([f"j{k + 1}" for k in range(n_arm)], 4, 5)
    t = np.linspace(0.0, 0.3, 4)

    def columns(count: int, base: float) -> np.ndarray:
        return np.column_stack([base + k + t for k in range(count)])

    return SimpleNamespace(t=t, names=names, coords=columns(5 + n_arm, 10.0), zeta=columns(2 + n_arm, 20.0),
                           e=columns(4, 30.0), y=columns(4, 40.0), tau=columns(2 + n_arm, 50.0), status="completed")


def test_the_time_figures_draw_each_recorded_column_labelled_by_its_name():
    """Figs. 3-7 draw, against t, each arm coordinate (a general robot's in its own units, not degrees), each
    arm rate, the right then left wheel angle and rate, and each tracking error, labelled by its name."""
    from mm_pin.plots import (
        fig3_joint_angles,
        fig4_joint_rates,
        fig5_wheel_angles,
        fig6_wheel_rates,
        fig7_tracking_errors,
    )

    run = _general_run()
    want = {
        fig3_joint_angles: [(run.coords[:, 5 + k], f"j{k + 1}") for k in range(3)],
        fig4_joint_rates: [(run.zeta[:, 2 + k], f"dj{k + 1}") for k in range(3)],
        fig5_wheel_angles: [(run.coords[:, 3], "theta_r"), (run.coords[:, 4], "theta_l")],
        fig6_wheel_rates: [(run.zeta[:, 0], "dtheta_r"), (run.zeta[:, 1], "dtheta_l")],
        fig7_tracking_errors: [(run.e[:, k], f"e{k + 1}") for k in range(4)],
    }
    for figure, series in want.items():
        ax = figure(run).axes[0]
        lines = ax.get_lines()
        assert [line.get_label() for line in lines] == [label for _, label in series], figure.__name__
        for line, (values, _) in zip(lines, series, strict=True):
            assert np.array_equal(line.get_xdata(), run.t) and np.array_equal(line.get_ydata(), values)
    assert fig3_joint_angles(run).axes[0].get_ylabel() == "joint coordinate [rad or m]"


def test_the_platform_torque_figure_has_the_right_then_the_left_wheel_and_a_general_arm_a_panel_per_joint():
    """Fig. 8's panels are tau_r (column 0) then tau_l (column 1); a general robot's Fig. 9 has one panel per
    arm input, in the inputs' order, in N m or N (a prismatic joint's force); both shade the push window."""
    from mm_pin.plots import fig8_platform_torques, fig9_arm_torques

    pushed, calm = _general_run(), _general_run()
    calm.tau = -calm.tau
    fig8 = fig8_platform_torques(pushed, calm, window=(0.1, 0.2))
    fig9 = fig9_arm_torques(pushed, calm)
    panels = [(ax, k) for ax, k in zip(fig8.axes, (0, 1), strict=True)] + [
        (ax, k) for ax, k in zip(fig9.axes, (2, 3, 4), strict=True)]
    for ax, column in panels:
        solid, dashed = ax.get_lines()
        assert np.array_equal(solid.get_ydata(), pushed.tau[:, column])
        assert np.array_equal(dashed.get_ydata(), calm.tau[:, column])
    assert [ax.get_ylabel() for ax in fig9.axes] == ["tau_j1 [N m or N]", "tau_j2 [N m or N]", "tau_j3 [N m or N]"]
    assert [ax.get_ylabel() for ax in fig8.axes] == ["tau_r [N m or N]", "tau_l [N m or N]"]
    assert all(len(ax.patches) == 1 for ax in fig8.axes) and all(len(ax.patches) == 0 for ax in fig9.axes)


def test_the_decoupling_figure_is_logarithmic_and_draws_a_case_that_stopped_early_up_to_its_stop():
    """The deviation axis is logarithmic (deviations span 1e-16 m to metres); a case that stopped before the
    reference (a singular uncompensated run) is drawn at its own samples only."""
    from mm_pin.plots import decoupling_figure

    t = np.linspace(0.0, 1.0, 5)
    results = {"undisturbed": SimpleNamespace(t=t, y=np.zeros((5, 4)), status="completed"),
               "uncompensated": SimpleNamespace(t=t[:3], y=np.full((3, 4), 0.5) * [1, -2, 0, 0], status="singular")}
    ax = decoupling_figure(results).axes[0]
    [line] = ax.get_lines()
    assert ax.get_yscale() == "log"
    assert np.array_equal(line.get_xdata(), t[:3]) and np.allclose(line.get_ydata(), 1.0)


def test_the_paper_figures_show_the_disturbed_case_and_only_the_comparisons_the_results_hold():
    """Figs. 2-9 draw the disturbed case (Figs. 8-9 solid, against the undisturbed one dashed); the decoupling
    figure comes with a third case, the observer figure only with an estimated case that has an observer
    record."""
    import matplotlib.pyplot as plt

    from mm_pin.plots import paper_figures

    pushed, calm = _paper_run(), _paper_run()
    pushed.e, pushed.zeta, pushed.tau = 2.0 * pushed.e, 3.0 * pushed.zeta, 4.0 * pushed.tau
    pushed.coords = 5.0 * pushed.coords
    figs = paper_figures({"disturbed": pushed, "undisturbed": calm}, window=None)
    assert sorted(figs) == [f"fig{k}_{n}.png" for k, n in ((2, "motion"), (3, "joint_angles"), (4, "joint_rates"),
                                                            (5, "wheel_angles"), (6, "wheel_rates"),
                                                            (7, "tracking_errors"), (8, "platform_torques"),
                                                            (9, "arm_torques"))]
    first = {name: fig.axes[0].get_lines()[0].get_ydata() for name, fig in figs.items()}
    assert np.array_equal(first["fig3_joint_angles.png"], np.degrees(pushed.coords[:, 5]))
    assert np.array_equal(first["fig4_joint_rates.png"], pushed.zeta[:, 2])
    assert np.array_equal(first["fig5_wheel_angles.png"], pushed.coords[:, 3])
    assert np.array_equal(first["fig6_wheel_rates.png"], pushed.zeta[:, 0])
    assert np.array_equal(first["fig7_tracking_errors.png"], pushed.e[:, 0])
    for name in ("fig8_platform_torques.png", "fig9_arm_torques.png"):
        column = 0 if name.startswith("fig8") else 2
        solid, dashed = figs[name].axes[0].get_lines()
        assert np.array_equal(solid.get_ydata(), pushed.tau[:, column])
        assert np.array_equal(dashed.get_ydata(), calm.tau[:, column])
    p0 = [line for line in figs["fig2_motion.png"].axes[0].get_lines() if line.get_label() == "P0"]
    assert np.array_equal(p0[0].get_xydata(), pushed.coords[:, :2])
    plt.close("all")
    blind = _paper_run()
    blind.observer = None
    figs = paper_figures({"disturbed": pushed, "undisturbed": calm, "estimated": blind}, window=None)
    assert "fig10_decoupling.png" in figs and "fig11_observer.png" not in figs
    plt.close("all")


def test_a_saved_figure_is_a_png_at_the_path_and_is_closed(tmp_path):
    """save_figure writes a PNG file at the path it is given, returns that path and closes the figure (a long
    run of figures does not keep them all open)."""
    import matplotlib.pyplot as plt

    from mm_pin.plots import fig5_wheel_angles, save_figure

    fig = fig5_wheel_angles(_paper_run())
    path = save_figure(fig, tmp_path / "wheels.png")
    assert path == tmp_path / "wheels.png" and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not plt.fignum_exists(fig.number)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["wheels.png"]


def test_the_grip_figure_draws_no_friction_use_for_a_run_that_records_no_friction_coefficient():
    """Without the run's friction coefficient the friction use |F_t| / (mu N) is unknown: none is drawn (NaN),
    rather than a use against an assumed coefficient."""
    run = _contact_run(1.0)
    run.metadata = {}
    use = slip_figure({"disturbed": run}).axes[1]
    data = [line for line in use.get_lines() if len(line.get_xdata()) == 3]
    assert len(data) == 2 and all(np.isnan(line.get_ydata()).all() for line in data)


def test_the_limits_figure_draws_a_margin_only_for_a_joint_whose_range_has_two_ends(robot):
    """The margin panel, like the limit report's least margin (:func:`mm_pin.limits.limit_usage`), covers the
    joints with a lower and an upper end: a joint limited on one side only is drawn in no margin line."""
    from mm_pin.limits import limits_of
    from mm_pin.plots import limits_figure

    limits = limits_of(robot).with_table({"arm_joint2": {"lower": -np.inf}}, source="one-sided")
    t = np.linspace(0.0, 1.0, 3)
    run = SimpleNamespace(t=t, coords=np.zeros((3, 7)), zeta=np.zeros((3, 4)), tau=np.zeros((3, 4)), metadata={})
    bottom = limits_figure(run, limits).axes[2]
    assert [line.get_label() for line in bottom.get_lines() if len(line.get_xdata()) == 3] == ["arm_joint1"]


def test_the_limits_figures_key_names_every_joint_in_the_colour_of_its_lines_in_every_panel(robot):
    """One key serves the three panels: every joint of the limits is in it with the colour of its lines,
    also a joint drawn in the speed panel only (no effort limit here) and a wheel drawn in none; each joint
    has one colour in every panel. The panels share the time axis and name what they show."""
    from matplotlib.colors import to_rgba

    from mm_pin.limits import limits_of
    from mm_pin.plots import limits_figure

    limits = limits_of(robot).with_table({"arm_joint2": {"effort": np.inf}, "wheel_left_joint": {"velocity": 20.0}},
                                         source="edited")
    t = np.linspace(0.0, 1.0, 3)
    run = SimpleNamespace(t=t, coords=np.zeros((3, 7)), zeta=np.ones((3, 4)), tau=np.ones((3, 4)), metadata={})
    fig = limits_figure(run, limits)
    key = fig.axes[0].get_legend()
    colours = {text.get_text(): to_rgba(handle.get_color())
               for text, handle in zip(key.get_texts(), key.legend_handles, strict=True)}
    assert list(colours) == list(limits.joints)
    drawn = [(line.get_label(), to_rgba(line.get_color())) for ax in fig.axes for line in ax.get_lines()
             if len(line.get_xdata()) == 3]
    assert {name for name, _ in drawn} == {"wheel_left_joint", "arm_joint1", "arm_joint2"}
    assert all(colours[name] == colour for name, colour in drawn)
    assert len(set(colours.values())) == len(colours)
    assert all(fig.axes[0].get_shared_x_axes().joined(fig.axes[0], ax) for ax in fig.axes[1:])  # one time axis
    assert [ax.get_ylabel() for ax in fig.axes] == ["|tau| / effort limit", "|zeta| / velocity limit",
                                                    "position margin [rad or m]"]  # what each panel shows, its unit
    assert fig.axes[2].get_xlabel() == "t [s]"


def test_the_grip_figure_skips_an_undisturbed_case_without_a_contact_record():
    """The undisturbed case is drawn (dashed) only if it has a contact record: one run on the ideal model
    beside the contact run gives the disturbed lines alone, with no error."""
    ideal = SimpleNamespace(t=np.zeros(3), contact=None, metadata={})
    fig = slip_figure({"disturbed": _contact_run(1.0), "undisturbed": ideal})
    for ax in fig.axes:
        data = [line for line in ax.get_lines() if len(line.get_xdata()) == 3]
        assert [line.get_linestyle() for line in data] == ["-", "-"], ax.get_ylabel()
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()] == ["right, disturbed", "left, disturbed"]


def test_the_grip_figure_of_the_undisturbed_case_draws_it_once_solid():
    """``case="undisturbed"`` draws that case's two wheels once, solid, labelled by it: the dashed
    comparison with the undisturbed case is left out (it would be the same lines again), not the case
    asked for."""
    for results in ({"undisturbed": _contact_run(1.0)},
                    {"disturbed": _contact_run(0.0), "undisturbed": _contact_run(1.0)}):
        fig = slip_figure(results, case="undisturbed")
        speed = fig.axes[0]
        data = [line for line in speed.get_lines() if len(line.get_xdata()) == 3]
        assert [line.get_linestyle() for line in data] == ["-", "-"]
        assert [line.get_label() for line in data] == ["right, undisturbed", "left, undisturbed"]
        assert np.allclose(data[0].get_ydata(), [5.0, 1e-9, 10.0])  # the slip of the case asked for
        for ax in fig.axes[1:]:
            assert len([line for line in ax.get_lines() if len(line.get_xdata()) == 3]) == 2, ax.get_ylabel()
