"""What the figures draw: the lines' data are the recorded quantities, computed here by hand."""

from types import SimpleNamespace

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from mm_pin.errors import InputError  # noqa: E402
from mm_pin.plots import slip_figure  # noqa: E402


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
