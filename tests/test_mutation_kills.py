"""Tests written against the survivors of mutation testing (``make mutate``, docs/validation.md).

Each group closes one class of weak test that the surviving mutants showed, with expected values
from an independent source (the Pinocchio-free Appendix model, rigid-body kinematics, closed forms,
hand-computed numbers), never from the code under test:

* code paths the paper's robot never takes: a platform link whose origin is not P0 and wheel or
  joint axes that are flipped (the P0 offset and the sign columns of ``A`` and ``S``);
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
import scipy.linalg
from conftest import random_states

from mm_pin import MobileManipulator, PaperParams, build_urdf
from mm_pin import appendix as ap
from mm_pin.constraints import constraint_matrices

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

# --------------------------------------------------------------------------------------------
# A platform link whose origin is not P0, a flipped left wheel and a flipped elbow
# --------------------------------------------------------------------------------------------

#: P0 in the shifted platform link's frame [m].
OFFSET = (0.07, -0.04)


def _shift_and_flip(root: ET.Element) -> None:
    """Move the platform link's origin to (-0.07, 0.04) from P0 (every origin in or on the platform
    link moves by OFFSET, so the physical robot is unchanged), flip the left wheel's and the elbow's axes."""
    ax, ay = OFFSET

    def shift(origin: ET.Element) -> None:
        x, y, z = (float(v) for v in origin.get("xyz").split())
        origin.set("xyz", f"{x + ax!r} {y + ay!r} {z!r}")

    for link in root.iter("link"):
        if link.get("name") == "platform":
            for origin in link.iter("origin"):
                shift(origin)
    for joint in root.iter("joint"):
        if joint.find("parent").get("link") == "platform":
            shift(joint.find("origin"))
        if joint.get("name") in ("wheel_left_joint", "arm_joint2"):
            axis = joint.find("axis")
            axis.set("xyz", " ".join(repr(-float(v) + 0.0) for v in axis.get("xyz").split()))


@pytest.fixture(scope="module")
def shifted(tmp_path_factory: pytest.TempPathFactory) -> MobileManipulator:
    root = ET.fromstring(build_urdf())
    _shift_and_flip(root)
    path = tmp_path_factory.mktemp("shifted") / "shifted.urdf"
    path.write_text(ET.tostring(root, encoding="unicode"))
    return MobileManipulator.from_urdf(path)


def test_shifted_robot_has_the_offset_and_the_signs(shifted):
    """The URDF edit does what it says: P0 at OFFSET in the link frame; left wheel and elbow flipped."""
    assert shifted.p0_offset == pytest.approx(OFFSET, abs=1e-15)
    assert shifted.signs.tolist() == [1.0, -1.0, 1.0, -1.0]


def test_shifted_robot_matches_the_appendix(shifted):
    """Same physical robot, so the reduced model and the outputs in paper coordinates equal the
    Pinocchio-free Appendix model of Table I (which does not know about link frames or axis signs)."""
    p = PaperParams()
    for coords, _, zeta in random_states(shifted, 12, seed=71):
        q = shifted.configuration(*coords)
        am = ap.reduced_model(p, coords, zeta)
        rd, out = shifted.reduced_dynamics(q, zeta), shifted.outputs(q, zeta)
        for got, want in ((rd.P, am.P), (rd.xi, am.xi), (rd.Q, am.Q), (rd.D, am.D), (out.y, am.y),
                          (out.Phi, am.Phi), (out.Phidot_zeta, am.Phidot_zeta)):
            assert np.abs(got - want).max() < 1e-9


def _contact_velocities(robot: MobileManipulator, q: np.ndarray, v: np.ndarray) -> list[np.ndarray]:
    """World velocity of each wheel's ground-contact point (rigid-body kinematics from Pinocchio's joint velocities)."""
    m, d = robot.model, robot.model.createData()
    pin.forwardKinematics(m, d, q, v)
    out = []
    for name in robot.wheel_joints:
        jid = m.getJointId(name)
        R = d.oMi[jid].rotation
        out.append(R @ d.v[jid].linear + np.cross(R @ d.v[jid].angular, [0.0, 0.0, -robot.r]))
    return out


def test_null_space_of_A_is_exactly_the_rolling_motions(shifted):
    """Every velocity with ``A v = 0`` keeps both wheels' contact points at rest, ``A`` has rank 3
    (so it holds all three constraints), and ``A S = 0`` with the offset and the flipped signs."""
    robot = shifted
    assert np.linalg.matrix_rank(robot.A) == 3
    assert np.abs(robot.A @ robot.S).max() < 1e-15
    basis = scipy.linalg.null_space(robot.A)
    assert basis.shape == (robot.model.nv, robot.nzeta)
    rng = np.random.default_rng(5)
    for _, q, _ in random_states(robot, 5, seed=72):
        v = basis @ rng.normal(size=robot.nzeta)
        for contact in _contact_velocities(robot, q, v):
            assert np.abs(contact).max() < 1e-12


def test_lifted_velocity_of_the_shifted_robot(shifted):
    """``v = S zeta`` rolls both wheels; P0 moves at ``r/2 (dtheta_r + dtheta_l)`` along its heading
    with no sideways slip and turns at ``c (dtheta_r - dtheta_l)``; each joint turns at ``sign * zeta``."""
    robot = shifted
    m, d = robot.model, robot.model.createData()
    for _, q, zeta in random_states(robot, 10, seed=73):
        v = robot.S @ zeta
        for contact in _contact_velocities(robot, q, v):
            assert np.abs(contact).max() < 1e-12
        pin.forwardKinematics(m, d, q, v)
        pin.updateFramePlacements(m, d)
        R = d.oMf[robot.frame_p0].rotation
        v_p0 = pin.getFrameVelocity(m, d, robot.frame_p0, LWA)
        assert R[:, 0] @ v_p0.linear == pytest.approx(0.5 * robot.r * (zeta[0] + zeta[1]), abs=1e-12)
        assert abs(R[:, 1] @ v_p0.linear) < 1e-12
        assert v_p0.angular[2] == pytest.approx(robot.c * (zeta[0] - zeta[1]), abs=1e-12)
        for k, iv in enumerate(robot.idx_v):
            assert v[iv] == pytest.approx(robot.signs[k] * zeta[k], abs=1e-15)


def test_constraint_matrices_by_hand():
    """A hand-made layout (root at v[1:4], wheels at v[0] and v[5], one joint at v[4]): every entry
    of ``A`` and ``S`` from the constraint equations written out (``r = 0.1, b = 0.25, c = 0.2``)."""
    r, b, c, ax, ay = 0.1, 0.25, 0.2, 0.3, -0.5
    A, S = constraint_matrices(6, 1, [0, 5, 4], np.array([-1.0, 1.0, -1.0]), r, b, (ax, ay))
    # v = [theta_r', vx, vy, omega, q1', theta_l'] with theta_r' = -v[0], theta_l' = v[5]
    A_expected = np.array([
        [c * -1.0 * -1.0, 0.0, 0.0, 1.0, 0.0, c * 1.0],        # omega - c (theta_r' - theta_l')
        [-0.5 * r * -1.0, 1.0, 0.0, -ay, 0.0, -0.5 * r],        # vx - ay omega - r/2 (theta_r' + theta_l')
        [0.0, 0.0, 1.0, ax, 0.0, 0.0],                          # vy + ax omega
    ])
    S_expected = np.array([
        [-1.0, 0.0, 0.0],
        [0.5 * r + ay * c, 0.5 * r - ay * c, 0.0],
        [-ax * c, ax * c, 0.0],
        [c, -c, 0.0],
        [0.0, 0.0, -1.0],
        [0.0, 1.0, 0.0],
    ])
    assert np.array_equal(A, A_expected)
    assert np.abs(S - S_expected).max() < 1e-16
    assert np.abs(A @ S).max() < 1e-16


def test_constraint_matrices_refuse_a_sign_per_joint_mismatch():
    """One sign per entry of zeta: a missing sign is an error, not a silently dropped joint."""
    with pytest.raises(ValueError):
        constraint_matrices(6, 1, [0, 5, 4], np.array([1.0, 1.0]), 0.1, 0.25)


# --------------------------------------------------------------------------------------------
# Result files: a general robot's columns, files without metadata, pickles
# --------------------------------------------------------------------------------------------


def _table(columns: tuple[str, ...], n: int = 3) -> dict[str, np.ndarray]:
    table = {c: np.arange(n, dtype=float) * (k + 1) + 0.25 for k, c in enumerate(columns)}
    table["t"] = np.arange(n, dtype=float) * 0.5
    return table


def test_npz_with_a_general_robots_columns_round_trips(tmp_path):
    """An NPZ with columns other than COLUMNS lists them in its metadata and reads back whole."""
    from mm_pin.results import COLUMNS, read_npz, write_npz

    columns = ("t", "x0", "q_arm", "tau_arm")
    table = _table(columns)
    write_npz(tmp_path / "g.npz", table, {"case": "general"}, columns=columns)
    back, meta = read_npz(tmp_path / "g.npz")
    assert meta == {"case": "general", "columns": list(columns)}
    assert set(back) == set(columns) and all(np.array_equal(back[c], table[c]) for c in columns)
    write_npz(tmp_path / "p.npz", _table(COLUMNS), {"case": "paper"})
    assert read_npz(tmp_path / "p.npz")[1] == {"case": "paper"}  # the paper's columns are implied


def test_npz_errors_name_the_file(tmp_path):
    """A table missing a column is refused before writing, with the file's name in the message."""
    from mm_pin import ResultFileError
    from mm_pin.results import write_npz

    columns = ("t", "x0")
    with pytest.raises(ResultFileError, match=r"bad\.npz: missing columns \['x0'\]"):
        write_npz(tmp_path / "bad.npz", {"t": np.arange(3.0)}, columns=columns)
    assert not (tmp_path / "bad.npz").exists()


def test_npz_without_metadata_reads_with_empty_metadata(tmp_path):
    """An NPZ holding only the columns (no ``metadata`` entry) is a valid result with ``{}`` metadata."""
    from mm_pin.results import COLUMNS, read_npz

    table = _table(COLUMNS)
    np.savez(tmp_path / "bare.npz", **table)
    back, meta = read_npz(tmp_path / "bare.npz")
    assert meta == {} and np.array_equal(back["w4"], table["w4"])


def test_npz_with_a_pickled_column_is_refused(tmp_path):
    """Loading never unpickles: a column stored as an object array is a ResultFileError."""
    from mm_pin import ResultFileError
    from mm_pin.results import COLUMNS, read_npz

    table = _table(COLUMNS)
    table["x0"] = np.array([0.0, 1.0, 2.0], dtype=object)
    np.savez(tmp_path / "pickled.npz", **table)
    with pytest.raises(ResultFileError, match="not a readable NPZ"):
        read_npz(tmp_path / "pickled.npz")


def test_npz_read_errors_name_the_file(tmp_path):
    """Reading: a missing column and malformed ``columns`` metadata are ResultFileErrors naming the file."""
    from mm_pin import ResultFileError
    from mm_pin.io import json_text
    from mm_pin.results import COLUMNS, read_npz

    table = _table(COLUMNS)
    del table["tau_l"]
    np.savez(tmp_path / "cut.npz", **table)
    with pytest.raises(ResultFileError, match=r"cut\.npz: missing columns \['tau_l'\]"):
        read_npz(tmp_path / "cut.npz")
    for bad in ([], ["t", 3], "t,x0"):
        np.savez(tmp_path / "meta.npz", **_table(COLUMNS), metadata=np.array(json_text({"columns": bad})))
        with pytest.raises(ResultFileError, match=r"meta\.npz: the metadata's 'columns' must be a list of names"):
            read_npz(tmp_path / "meta.npz")


# --------------------------------------------------------------------------------------------
# A general robot's vector names (DESIGN.md section 2b: result columns use the joint names)
# --------------------------------------------------------------------------------------------


def test_general_robot_names_follow_the_convention():
    """``for_arm`` spells every name as the conventions fix them; ``as_dict``/``from_dict`` round-trip."""
    from mm_pin.vectors import RobotNames

    names = RobotNames.for_arm(("torso", "elbow"), 5, 5)
    expected = {
        "coordinates": ["x0", "y0", "phi", "theta_r", "theta_l", "torso", "elbow"],
        "zeta": ["dtheta_r", "dtheta_l", "dtorso", "delbow"],
        "inputs": ["tau_r", "tau_l", "tau_torso", "tau_elbow"],
        "outputs": ["y1", "y2", "y3", "y4", "y5"],
        "disturbance": ["w1", "w2", "w3", "w4", "w5"],
    }
    assert names.as_dict() == expected
    assert RobotNames.from_dict(expected) == names
    assert names.coordinates == tuple(expected["coordinates"])  # tuples, not lists
    assert RobotNames.for_arm(("theta1", "theta2"), 4, 4).as_dict()["zeta"] == ["dtheta_r", "dtheta_l", "dtheta1",
                                                                                "dtheta2"]


def test_result_metadata_names():
    """``names_of`` reads the names a general robot's result records, the paper's when absent,
    and a malformed record is a ResultFileError."""
    from mm_pin import ResultFileError
    from mm_pin.results import names_of
    from mm_pin.vectors import PAPER_NAMES, RobotNames

    names = RobotNames.for_arm(("lift",), 4, 5)
    assert names_of({"names": names.as_dict(), "case": "x"}) == names
    assert names_of({"case": "x"}) is PAPER_NAMES
    with pytest.raises(ResultFileError, match="malformed 'names'"):
        names_of({"names": {"zeta": ["a"]}})


def test_csv_with_a_bom_and_a_comment_line_reads_back(tmp_path):
    """A result CSV that a spreadsheet saved with a UTF-8 BOM, with a leading ``#`` comment line,
    reads back to the same numbers (the comment is not a header, the BOM not part of ``t``)."""
    from mm_pin.results import COLUMNS, read_csv, write_csv

    table = _table(COLUMNS, n=4)
    text = write_csv(tmp_path / "r.csv", table).read_text(encoding="utf-8")
    for name, prefix in (("bom.csv", "\ufeff"), ("comment.csv", "# exported 2 runs\n"),
                         ("both.csv", "\ufeff# exported\n")):
        (tmp_path / name).write_bytes((prefix + text).encode("utf-8"))
        back, meta = read_csv(tmp_path / name)
        assert meta == {} and list(back) == list(COLUMNS)
        assert all(np.array_equal(back[c], table[c]) for c in COLUMNS)


# --------------------------------------------------------------------------------------------
# The integrator's restart at a disturbance's jump
# --------------------------------------------------------------------------------------------

#: A push that jumps on at JUMP_TIME (mostly on the platform, so the uncompensated arm stays regular).
JUMP_FORCE = np.array([300.0, -200.0, 4.0, -3.0])
JUMP_TIME = 0.25


def _jump(t: float) -> np.ndarray:
    """Zero before the jump, JUMP_FORCE after, and 50 times it at the jump instant itself: no integration
    stage may evaluate the force exactly there (each segment's force is taken strictly inside it)."""
    if t < JUMP_TIME:
        return np.zeros(4)
    return 50.0 * JUMP_FORCE if t == JUMP_TIME else JUMP_FORCE


def test_restart_at_a_jump_matches_a_piecewise_reference(robot):
    """An uncompensated run through a force jump equals scipy's ``solve_ivp`` run separately on each
    side of the jump (at 1e-13); the same jump left undeclared costs the solver twice the evaluations
    and ten times the error."""
    from scipy.integrate import solve_ivp

    from mm_pin.control import DecouplingController
    from mm_pin.disturbance import FunctionDisturbance
    from mm_pin.simulate import simulate

    ctrl = DecouplingController(robot, compensate=False)

    def rhs(t: float, x: np.ndarray, w: np.ndarray) -> np.ndarray:
        coords, zeta = x[:7], x[7:11]
        q = robot.configuration_from_coordinates(coords)
        rd = robot.reduced_dynamics(q, zeta)
        generalised = rd.Q @ ctrl(t, coords, zeta, w).tau + rd.D @ w
        return np.concatenate((robot.coordinate_rates(coords, zeta), np.linalg.solve(rd.P, rd.xi + generalised),
                               [zeta @ generalised]))

    opts = dict(method="DOP853", rtol=1e-13, atol=1e-13, dense_output=True)
    x0 = np.concatenate((robot.home, np.zeros(4), [0.0]))
    before = solve_ivp(rhs, (0.0, JUMP_TIME), x0, args=(np.zeros(4),), **opts)
    after = solve_ivp(rhs, (JUMP_TIME, 0.6), before.y[:, -1], args=(JUMP_FORCE,), **opts)
    runs = {}
    for declared in (True, False):
        res = simulate(robot, ctrl, disturbance=FunctionDisturbance(_jump, (JUMP_TIME,) if declared else ()),
                       duration=0.6, rtol=1e-12, atol=1e-12)
        assert res.completed and len(res.t) == 61
        ref = np.array([before.sol(t) if t <= JUMP_TIME else after.sol(t) for t in res.t])
        runs[declared] = (np.abs(np.column_stack((res.coords, res.zeta, res.energy)) - ref).max(), res.nfev)
    assert runs[True][0] < 1e-10 < runs[False][0]
    assert runs[True][1] < 0.75 * runs[False][1]


def test_table_checks_at_their_boundaries(tmp_path):
    """One row is a table, none is not; equal times are not increasing; integer and column-shaped
    (n x 1) input is stored as flat float columns; errors name the file."""
    from mm_pin import ResultFileError
    from mm_pin.results import COLUMNS, read_csv, read_npz, write_csv, write_npz

    one = _table(COLUMNS, n=1)
    back, _ = read_csv(write_csv(tmp_path / "one.csv", one))
    assert len(back["t"]) == 1 and back["w4"][0] == one["w4"][0]
    with pytest.raises(ResultFileError, match=r"empty\.csv: the table has no rows"):
        write_csv(tmp_path / "empty.csv", {c: np.zeros(0) for c in COLUMNS})
    for t in ([0.0, 0.5, 0.5], [0.0, 0.5, 0.25]):
        with pytest.raises(ResultFileError, match=r"same\.npz: column 't' is not strictly increasing"):
            write_npz(tmp_path / "same.npz", {**_table(COLUMNS), "t": np.array(t)})
    odd = {**_table(COLUMNS), "t": np.array([0, 1, 2]), "x0": np.array([[1.5], [2.5], [3.5]])}
    back, _ = read_npz(write_npz(tmp_path / "odd.npz", odd))
    assert back["t"].dtype == np.float64 and back["t"].tolist() == [0.0, 1.0, 2.0]
    assert back["x0"].shape == (3,) and back["x0"].tolist() == [1.5, 2.5, 3.5]


# --------------------------------------------------------------------------------------------
# The arm rows' desired outputs and their derivatives, at headings where R != R^T
# --------------------------------------------------------------------------------------------


def _second_order_curve(robot: MobileManipulator, coords: np.ndarray, zeta: np.ndarray, wheel_acc: np.ndarray):
    """P0 and the heading along ``s`` to second order: velocities from the state, accelerations from the
    commanded wheel accelerations (rigid-body kinematics of the differential drive, written out here)."""
    r, c = robot.r, robot.c
    phi, phid, phidd = coords[2], c * (zeta[0] - zeta[1]), c * (wheel_acc[0] - wheel_acc[1])
    speed, speed_d = 0.5 * r * (zeta[0] + zeta[1]), 0.5 * r * (wheel_acc[0] + wheel_acc[1])
    heading = np.array([np.cos(phi), np.sin(phi)])
    normal = np.array([-np.sin(phi), np.cos(phi)])
    p0d = speed * heading
    p0dd = speed_d * heading + speed * phid * normal

    def at(s: float) -> tuple[np.ndarray, float]:
        return coords[:2] + s * p0d + 0.5 * s * s * p0dd, phi + s * phid + 0.5 * s * s * phidd

    return at


def test_arm_targets_and_their_derivatives_are_those_of_the_task_seen_from_the_platform(robot):
    """``y_d[2:4] = R(phi)^T (p_d - p0)``: its first and second time derivatives, read back from the
    controller's ``edot = Phi zeta - yd_dot`` and ``v = yd_dd - Kv edot - Kp e``, equal central differences
    of that formula along the motion the state and the commanded platform acceleration give
    (headings and task points all round the circle, so no term hides behind ``R = R^T``)."""
    from test_invariants import central_difference

    from mm_pin.control import DecouplingController
    from mm_pin.trajectory import Circle

    task = Circle(centre=(0.4, -0.3), radius=0.7)
    kp, kv = np.array([4.0, 9.0, 16.0, 25.0]), np.array([3.0, 5.0, 7.0, 11.0])
    ctrl = DecouplingController(robot, task, kp=kp, kv=kv)
    rng = np.random.default_rng(81)
    for phi in (0.9, 2.4, -2.0, 4.0):
        coords = np.array([0.3, -0.2, phi, 0.1, -0.2, 0.7, -1.1]) + rng.normal(scale=0.05, size=7)
        zeta, t = rng.normal(scale=2.0, size=4), rng.uniform(0.0, 5.0)
        out = ctrl(t, coords, zeta)
        Phi = robot.outputs(robot.configuration(*coords), zeta).Phi
        yd_dot = Phi @ zeta - out.edot
        yd_dd = out.v + kv * out.edot + kp * out.e
        curve = _second_order_curve(robot, coords, zeta, out.zeta_dot[:2])

        def yd_arm(s: float, curve=curve, t=t) -> np.ndarray:
            p0, heading = curve(s)
            c, sn = np.cos(heading), np.sin(heading)
            return np.array([[c, sn], [-sn, c]]) @ (task(t + s)[0] - p0)

        first, bound1 = central_difference(yd_arm, 1e-3, 1)
        second, bound2 = central_difference(yd_arm, 1e-2, 2)
        assert np.abs(out.yd[2:] - yd_arm(0.0)).max() < 1e-14
        assert np.abs(yd_dot[2:] - first).max() <= bound1 + 1e-12
        assert np.abs(yd_dd[2:] - second).max() <= bound2 + 1e-9
        # the platform rows: y_d = p_d with the task's own derivatives
        assert np.allclose(yd_dot[:2], task(t)[1], rtol=0, atol=1e-12)
        assert np.allclose(yd_dd[:2], task(t)[2], rtol=0, atol=1e-10)


def test_cond_limit_is_the_largest_condition_number_accepted(robot):
    """``cond_limit`` itself is accepted, the next float below it is not (a ``<=``, not a ``<``)."""
    import math

    from mm_pin import SingularityError
    from mm_pin.control import DecouplingController

    coords, zeta = np.array([0.1, 0.2, 2.5, 0.0, 0.0, 0.4, 0.05]), np.array([0.3, -0.2, 0.5, 0.1])
    cond = DecouplingController(robot)(0.0, coords, zeta).cond
    Phi = robot.outputs(robot.configuration(*coords), zeta).Phi
    assert cond == pytest.approx(np.linalg.cond(Phi), rel=1e-9) and cond > 10.0
    assert DecouplingController(robot, cond_limit=cond)(0.0, coords, zeta).cond == cond
    with pytest.raises(SingularityError):
        DecouplingController(robot, cond_limit=math.nextafter(cond, 0.0))(0.0, coords, zeta)


# --------------------------------------------------------------------------------------------
# Imperfections: the noise is exactly the documented draw; a model error on named links only
# --------------------------------------------------------------------------------------------


def test_noise_is_the_documented_gaussian_draw():
    """``sample`` adds ``q_std * N(0, 1)`` then ``zeta_std * N(0, 1)`` from ``numpy.random.default_rng(seed)``,
    starting itself on first use; ``start`` restarts the stream; seeds are integers >= 0 (0 included)."""
    from mm_pin import InputError
    from mm_pin.imperfections import MeasurementNoise

    coords, zeta = np.linspace(-1.0, 1.0, 7), np.array([0.5, -0.5, 2.0, 3.0])
    q_std, z_std = np.array([1e-3, 2e-3, 3e-3, 0.0, 0.0, 4e-3, 5e-3]), 0.25
    for seed in (0, 7):
        rng = np.random.default_rng(seed)
        first = (coords + q_std * rng.standard_normal(7), zeta + z_std * rng.standard_normal(4))
        second = (coords + q_std * rng.standard_normal(7), zeta + z_std * rng.standard_normal(4))
        noise = MeasurementNoise(q_std=q_std, zeta_std=z_std, seed=seed)
        for want in (first, second):
            got = noise.sample(coords, zeta)
            assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
        noise.start(7, 4)
        assert np.array_equal(noise.sample(coords, zeta)[1], first[1])
    assert MeasurementNoise(q_std=0.5, zeta_std=(1, 2, 3, 4), seed=3).describe() == {
        "q_std": [0.5], "zeta_std": [1.0, 2.0, 3.0, 4.0], "seed": 3}
    for bad in (-1, True, 1.5):
        with pytest.raises(InputError, match="seed"):
            MeasurementNoise(seed=bad).start(7, 4)


def test_scaled_inertias_of_named_links_only(robot):
    """Scaling the elbow's link by 2 adds exactly m2 = 4 kg and doubles that link's rotational inertia
    only; a scale below 1 is a valid model error; the change is recorded with the link names."""
    from mm_pin import InputError, NameNotFound

    jid = robot.model.getJointId("arm_joint2")
    heavy = robot.with_scaled_inertias(2.0, ["arm_joint2"])
    assert heavy.total_mass() == pytest.approx(robot.total_mass() + 4.0, abs=1e-12)
    assert np.allclose(heavy.model.inertias[jid].inertia, 2.0 * robot.model.inertias[jid].inertia, rtol=0, atol=1e-15)
    others = [j for j in range(robot.model.njoints) if j != jid]
    assert all(heavy.model.inertias[j] == robot.model.inertias[j] for j in others)
    assert heavy.source["modified"][-1] == {"inertia_scale": 2.0, "links": ["arm_joint2"]}
    light = robot.with_scaled_inertias(0.5)
    assert light.total_mass() == pytest.approx(0.5 * robot.total_mass(), rel=1e-14)
    assert light.source["modified"][-1] == {"inertia_scale": 0.5, "links": "all"}
    for bad in ("heavy", 0.0, -1.0, float("inf")):
        with pytest.raises(InputError, match="inertia scale"):
            robot.with_scaled_inertias(bad)
    with pytest.raises(NameNotFound):
        robot.with_scaled_inertias(2.0, ["no_such_joint"])


# --------------------------------------------------------------------------------------------
# The discrete observer from a moving start: its algebra, sample by sample
# --------------------------------------------------------------------------------------------


def test_discrete_observer_steps_by_the_rectangle_rule_from_a_moving_start(robot):
    """From a moving state (``p(0) != 0``): ``r_0 = 0`` exactly, and
    ``r_1 = K (p_1 - p_0 - dt (Pdot zeta_0 + xi_0 + Q tau_0 + r_0))`` with ``p = P zeta`` and ``Pdot zeta``
    from a central difference of ``P`` along ``v = S zeta`` (not from the Coriolis matrix the observer uses);
    ``apply`` needs a ``measure`` before each call; ``samples`` counts the applied torques."""
    from test_invariants import along_motion, central_difference

    from mm_pin import InputError
    from mm_pin.observer import DiscreteMomentumObserver

    K, rate = np.array([20.0, 30.0, 40.0, 50.0]), 200.0
    obs = DiscreteMomentumObserver(robot, K, rate=rate)
    (c0, q0, z0), (c1, q1, z1) = random_states(robot, 2, seed=91)
    tau0 = np.array([1.5, -2.0, 0.7, 0.3])
    rd0, rd1 = robot.reduced_dynamics(q0, z0), robot.reduced_dynamics(q1, z1)
    p0, p1 = rd0.P @ z0, rd1.P @ z1
    assert np.abs(p0).max() > 0.5
    Pdot, bound = central_difference(lambda s: robot.reduced_dynamics(along_motion(robot, q0, z0, s), z0).P, 4e-3, 1)
    r0 = obs.measure(q0, z0)
    assert np.array_equal(r0, np.zeros(4))
    obs.apply(tau0)
    with pytest.raises(InputError, match="measure"):
        obs.apply(tau0)
    r1 = obs.update(q1, z1, tau0)
    expected = K * (p1 - p0 - (Pdot @ z0 + rd0.xi + rd0.Q @ tau0) / rate)
    assert np.abs(r1 - expected).max() <= K.max() / rate * (bound * np.abs(z0).sum() + 1e-9)
    assert obs.samples == 2
    # a loop that has the reduced dynamics passes them: the same residuals
    fed = DiscreteMomentumObserver(robot, K, rate=rate)
    assert np.array_equal(fed.r, np.zeros(4))  # before any sample
    with pytest.raises(InputError, match="measure"):
        fed.apply(tau0)
    assert np.array_equal(fed.measure(q0, z0, rd0), np.zeros(4))
    fed.apply(tau0)
    assert np.abs(fed.measure(q1, z1, rd1) - r1).max() <= 1e-12 * np.abs(r1).max()


def test_payload_is_a_point_mass_at_the_offset_from_the_end_frame(robot):
    """2 kg at 0.1 m along the end frame's y: link 2 (4 kg, centre at 0.2 m, end point at 0.4 m along its
    joint frame's x) weighs 6 kg with its centre at ((4 * 0.2 + 2 * 0.4) / 6, 2 * 0.1 / 6, 0); the change
    is recorded; a mass that is not a number and a malformed offset are InputErrors naming them."""
    from mm_pin import InputError

    jid = robot.model.getJointId("arm_joint2")
    plant = robot.with_payload(2.0, (0.0, 0.1, 0.0))
    link = plant.model.inertias[jid]
    assert link.mass == pytest.approx(6.0, abs=1e-12)
    assert np.allclose(link.lever, [1.6 / 6.0, 0.2 / 6.0, 0.0], rtol=0, atol=1e-14)
    assert plant.total_mass() == pytest.approx(robot.total_mass() + 2.0, abs=1e-12)
    assert plant.source["modified"][-1] == {"payload_mass": 2.0, "payload_offset": [0.0, 0.1, 0.0]}
    with pytest.raises(InputError, match="payload mass"):
        robot.with_payload("two")
    with pytest.raises(InputError, match=r"^payload offset must have shape \(3,\)"):
        robot.with_payload(1.0, (0.0, 0.1))


# --------------------------------------------------------------------------------------------
# The result's quality measures on hand-made records (exact binary fractions, known answers)
# --------------------------------------------------------------------------------------------


def _record(t, coords, zeta=None, y=None, tau=None, energy=None, kinetic=None, potential=None, c=0.25):
    from mm_pin.simulate import SimulationResult

    n = len(t)
    zeros = np.zeros((n, 4))
    return SimulationResult(
        t=np.asarray(t, dtype=float), coords=np.asarray(coords, dtype=float),
        zeta=zeros if zeta is None else np.asarray(zeta, dtype=float), y=zeros if y is None else np.asarray(y),
        yd=zeros, e=zeros, tau=zeros if tau is None else np.asarray(tau, dtype=float), w=zeros, w_measured=zeros,
        energy=np.zeros(n) if energy is None else np.asarray(energy, dtype=float),
        kinetic=np.zeros(n) if kinetic is None else np.asarray(kinetic, dtype=float),
        potential=None if potential is None else np.asarray(potential, dtype=float), metadata={"c": c})


def test_constraint_residual_is_the_drift_of_the_heading_invariant():
    """``phi - c (theta_r - theta_l)`` minus its first value: a heading that starts at 3 rad and turns
    past pi keeps the invariant (residual 0), an offset of 2^-10 rad at one sample is found exactly."""
    t = [0.0, 0.5, 1.0]
    wheels = np.array([[0.0, 0.0], [8.0, 2.0], [16.0, 4.0]])  # c (theta_r - theta_l) = 0, 1.5, 3 rad
    phi = 3.0 + 0.25 * (wheels[:, 0] - wheels[:, 1])  # 3 -> 6 rad: past pi, never wrapped
    coords = np.column_stack((np.zeros(3), np.zeros(3), phi, wheels, np.zeros((3, 2))))
    assert _record(t, coords).constraint_residual() == 0.0
    coords[1, 2] += 2.0**-10
    assert _record(t, coords).constraint_residual() == 2.0**-10
    assert _record(t, coords).constraint_residual(c=0.5) == 3.0  # another c: 3 rad of drift at t = 1


def test_power_balance_residual_on_a_known_record():
    """``max |KE + PE - KE(0) - PE(0) - E|``: energy in = kinetic gained + potential gained is 0."""
    from mm_pin import InputError

    t, coords = [0.0, 1.0, 2.0], np.zeros((3, 7))
    kinetic, potential = [1.0, 3.0, 2.0], [5.0, 4.0, 7.0]
    balanced = [0.0, 1.0, 3.0]  # (3 + 4) - (1 + 5), (2 + 7) - (1 + 5)
    assert _record(t, coords, energy=balanced, kinetic=kinetic, potential=potential).power_balance_residual() == 0.0
    assert _record(t, coords, energy=[0.0, 1.0, 2.5], kinetic=kinetic,
                   potential=potential).power_balance_residual() == 0.5
    assert _record(t, coords, energy=[0.0, 2.0, -1.0], kinetic=kinetic).power_balance_residual() == 2.0  # no PE
    with pytest.raises(InputError, match="no energy record"):
        _record(t, coords, energy=[0.0, np.nan, 1.0], kinetic=kinetic).power_balance_residual()


def test_comparisons_of_two_records():
    """Decoupling and state residuals take the largest gap over the common samples; the torque change is
    per input; records on other grids are refused."""
    from mm_pin import InputError

    t = [0.0, 0.25, 0.5]
    coords = np.zeros((3, 7))
    a = _record(t, coords, y=np.zeros((3, 4)), tau=np.full((3, 4), 0.25))
    y = np.zeros((3, 4))
    y[1, 3] = -0.125
    tau = np.array([[0.25, 1.25, 0.25, 0.25], [0.25, -1.75, 0.75, 0.25], [0.25, 0.25, 0.25, 0.25]])
    zeta = np.zeros((3, 4))
    zeta[2, 1] = 0.375
    moved = coords.copy()
    moved[1, 2] = -0.25
    b = _record(t, moved, zeta=zeta, y=y, tau=tau)
    assert a.decoupling_residual(b) == 0.125 and b.decoupling_residual(a) == 0.125
    assert a.state_decoupling_residual(b) == 0.375
    assert b.max_torque_change(a).tolist() == [0.0, 2.0, 0.5, 0.0]
    shorter = _record(t[:2], moved[:2], zeta=zeta[:2], y=y[:2], tau=tau[:2])
    assert a.decoupling_residual(shorter) == 0.125  # the common samples only
    assert a.state_decoupling_residual(shorter) == 0.25
    assert shorter.max_torque_change(a).tolist() == [0.0, 2.0, 0.5, 0.0]
    with pytest.raises(InputError, match="same grid"):
        a.decoupling_residual(_record([0.0, 0.25, 0.75], coords))
    with pytest.raises(InputError, match="same grid"):
        a.decoupling_residual(_record([0.0, 0.25 + 1e-9, 0.5], coords))
    assert a.decoupling_residual(_record([0.0, 0.25 + 1e-13, 0.5], coords)) == 0.0  # a rounding gap is the same grid


def test_segments_cut_at_the_inner_breakpoints_only():
    """The integration restarts at every jump strictly inside ``(t0, t_final)``, once per jump time; a
    window that starts before the run (or after a nonzero start) cuts it only where it jumps inside."""
    from mm_pin.disturbance import Pulse, Step
    from mm_pin.simulate import _segments

    assert _segments(0.0, 3.0, [Pulse(start=1.0, stop=2.0), Pulse(start=2.0, stop=3.0), Step(start=0.0)]) == [
        (0.0, 1.0), (1.0, 2.0), (2.0, 3.0)]
    assert _segments(0.5, 1.5, [Pulse(start=-1.0, stop=1.0), Step(start=1.5)]) == [(0.5, 1.0), (1.0, 1.5)]
    assert _segments(0.5, 1.5, [Pulse(start=0.5, stop=1.5)]) == [(0.5, 1.5)]
    assert _segments(0.0, 1.0, []) == [(0.0, 1.0)]


def test_a_run_whose_heading_turns_past_pi(robot):
    """From phi = 2.9 rad the platform turns past pi (to about 3.75 rad): the heading stays continuous and
    on its invariant, the recorded outputs equal the Appendix's ``y`` at the recorded coordinates, the
    desired outputs are ``p_d`` and ``R(phi)^T (p_d - p0)`` written out, and an asymmetric push
    (30, -20, 10, 15) N leaves the outputs unchanged."""
    import math

    from mm_pin.control import DecouplingController
    from mm_pin.disturbance import Pulse
    from mm_pin.simulate import simulate
    from mm_pin.trajectory import Circle

    phi0 = 2.9
    coords = np.array([0.0, 0.0, phi0, 0.0, 0.0, math.radians(45), math.radians(-60)])
    task = Circle(centre=(0.0, 0.0), radius=0.6, phase=phi0 - 0.2)
    ctrl = DecouplingController(robot, task)
    push = simulate(robot, ctrl, initial_coordinates=coords, duration=2.0,
                    disturbance=Pulse((30, -20, 10, 15), 0.5, 1.0))
    calm = simulate(robot, ctrl, initial_coordinates=coords, duration=2.0)
    assert push.completed and push.coords[-1, 2] > math.pi + 0.5
    assert np.abs(np.diff(push.coords[:, 2])).max() < 0.01 and push.constraint_residual() < 1e-12
    assert push.decoupling_residual(calm) < 1e-8 and np.abs(push.tau - calm.tau).max() > 1.0
    p = PaperParams()
    for i in range(0, len(push.t), 20):
        c = push.coords[i]
        qv, qr, phi_0 = ap.split_coordinates(p, c)
        assert np.abs(push.y[i] - ap.outputs_y(p, qv, qr, phi_0)).max() < 1e-12
        pd = task(push.t[i])[0]
        cs, sn = math.cos(c[2]), math.sin(c[2])
        g = pd - c[:2]
        assert np.abs(push.yd[i] - [pd[0], pd[1], cs * g[0] + sn * g[1], -sn * g[0] + cs * g[1]]).max() < 1e-14
        assert np.abs(push.e[i] - (push.y[i] - push.yd[i])).max() < 1e-15


def test_continuous_observer_from_a_moving_start_sees_no_force(robot):
    """Started moving (``p(0) = P zeta(0) != 0``) with no force acting, the continuous observer's residual
    stays at integration level (it estimates ``D w = 0``); both observers describe themselves exactly."""
    from mm_pin.control import DecouplingController
    from mm_pin.observer import DiscreteMomentumObserver, MomentumObserver
    from mm_pin.simulate import simulate

    obs = MomentumObserver(robot, 80.0)
    zeta0 = np.array([1.5, 0.5, -0.8, 0.6])
    res = simulate(robot, DecouplingController(robot, disturbance_estimate=obs), initial_zeta=zeta0, duration=0.3)
    p0 = robot.reduced_dynamics(robot.configuration(*robot.home), zeta0).P @ zeta0
    assert res.completed and np.abs(p0).max() > 0.1
    assert np.abs(res.observer["r"]).max() < 1e-6 and np.array_equal(res.observer["Dw"], np.zeros((31, 4)))
    assert obs.describe() == {"kind": "continuous", "gain": [80.0] * 4}
    assert DiscreteMomentumObserver(robot, (10, 20, 30, 40), rate=500.0).describe() == {
        "kind": "discrete", "gain": [10.0, 20.0, 30.0, 40.0], "rate": 500.0}


def test_csv_metadata_file_and_its_errors(tmp_path):
    """The JSON beside a CSV: written (sorted keys, one-space indent: stable diffs) when there is
    metadata or the columns are not the paper's, so a general table reads back without any; absent
    otherwise. Reading errors name the CSV file."""
    from mm_pin import ResultFileError
    from mm_pin.results import COLUMNS, metadata_path, read_csv, write_csv

    write_csv(tmp_path / "m.csv", _table(COLUMNS), {"b": 1, "a": [2.5]})
    assert metadata_path(tmp_path / "m.csv").read_text(encoding="utf-8") == '{\n "a": [\n  2.5\n ],\n "b": 1\n}\n'
    write_csv(tmp_path / "plain.csv", _table(COLUMNS))
    assert not (tmp_path / "plain.json").exists()
    columns = ("t", "x0", "q_lift")
    write_csv(tmp_path / "g.csv", _table(columns), columns=columns)
    back, meta = read_csv(tmp_path / "g.csv")
    assert meta == {"columns": list(columns)} and list(back) == list(columns)
    text = write_csv(tmp_path / "cut.csv", _table(COLUMNS)).read_text(encoding="utf-8")
    header, rest = text.split("\n", 1)
    (tmp_path / "cut.csv").write_text(header.replace(",w4", "") + "\n" + "\n".join(
        row.rsplit(",", 1)[0] for row in rest.splitlines()) + "\n", encoding="utf-8")
    with pytest.raises(ResultFileError, match=r"cut\.csv: missing columns \['w4'\]"):
        read_csv(tmp_path / "cut.csv")
    metadata_path(tmp_path / "plain.csv").write_text('{"columns": "t"}', encoding="utf-8")
    with pytest.raises(ResultFileError, match=r"plain\.csv: the metadata's 'columns' must be a list of names"):
        read_csv(tmp_path / "plain.csv")


def test_noise_description_is_floats():
    """Standard deviations given as integers are described as floats (JSON metadata of one type)."""
    from mm_pin.imperfections import MeasurementNoise

    described = MeasurementNoise(q_std=1, zeta_std=[0, 2, 0, 1], seed=4).describe()
    assert described == {"q_std": [1.0], "zeta_std": [0.0, 2.0, 0.0, 1.0], "seed": 4}
    assert all(type(x) is float for x in described["q_std"] + described["zeta_std"])


def test_discrete_observer_gain_and_rate_bounds(robot):
    """``K_O / rate`` must be below 1: exactly 1 is refused, just below accepted; bad gains and rates
    are InputErrors naming them with their unit."""
    from mm_pin import InputError
    from mm_pin.observer import DiscreteMomentumObserver

    with pytest.raises(InputError, match="K_O / rate must be < 1"):
        DiscreteMomentumObserver(robot, (10.0, 10.0, 10.0, 1000.0), rate=1000.0)
    assert DiscreteMomentumObserver(robot, 999.0, rate=1000.0).dt == 1e-3
    with pytest.raises(InputError, match=r"^observer gain \[1/s\] must be"):
        DiscreteMomentumObserver(robot, -5.0)
    with pytest.raises(InputError, match=r"^observer rate must be a finite number > 0 \[1/s\]"):
        DiscreteMomentumObserver(robot, 5.0, rate=0.0)


def test_force_estimate_cuts_at_rcond_relative_to_the_largest_entry():
    """Singular values below ``rcond * max(1, max|D|)`` count as zero, above it they do not: for
    D = diag(10, 5e-10) the second force is not identifiable (cut at 1e-8); for D = diag(1.5, 1.8e-9)
    it is (cut at 1.5e-9), with its exact value recovered."""
    from mm_pin.observer import force_estimate

    w = np.array([3.0, -4.0])
    low = force_estimate(np.diag([10.0, 5e-10]), np.diag([10.0, 5e-10]) @ w)
    assert low.rank == 1 and low.identifiable.tolist() == [True, False]
    assert low.w_hat[0] == pytest.approx(3.0, rel=1e-15) and low.w_hat[1] == 0.0
    high = force_estimate(np.diag([1.5, 1.8e-9]), np.diag([1.5, 1.8e-9]) @ w)
    assert high.rank == 2 and high.identifiable.tolist() == [True, True]
    assert high.w_hat == pytest.approx(w, rel=1e-12)


def test_continuous_observer_gain_message(robot):
    """A bad continuous-observer gain is an InputError naming it with its unit."""
    from mm_pin import InputError
    from mm_pin.observer import MomentumObserver

    with pytest.raises(InputError, match=r"^observer gain \[1/s\] must be"):
        MomentumObserver(robot, (1.0, 2.0, -3.0, 4.0))


def test_one_common_sample_is_a_comparison_and_none_is_not():
    """Two records sharing only t = 0 compare at that sample; an empty record cannot be compared."""
    from mm_pin import InputError

    y = np.zeros((1, 4))
    y[0, 2] = 0.5
    one = _record([0.0], np.zeros((1, 7)), y=y)
    other = _record([0.0, 0.25], np.zeros((2, 7)))
    assert one.decoupling_residual(other) == 0.5
    with pytest.raises(InputError, match="same grid"):
        other.decoupling_residual(_record([], np.zeros((0, 7)), y=np.zeros((0, 4))))


def test_torque_limits_clip_both_ways(robot):
    """With limits (40, 8, 10, 5) N m the recorded torques are the law's torques at the recorded states,
    clipped to [-limit, limit]: both bounds are met, the counts say how often."""
    from mm_pin.control import DecouplingController
    from mm_pin.disturbance import Pulse
    from mm_pin.simulate import simulate

    limits = np.array([40.0, 8.0, 10.0, 5.0])
    ctrl = DecouplingController(robot)
    push = Pulse((30, -20, 10, 15), 0.1, 0.3)
    res = simulate(robot, ctrl, duration=0.4, torque_limit=limits, disturbance=push)
    assert res.completed
    law = np.array([ctrl(t, c, z, w).tau for t, c, z, w in zip(res.t, res.coords, res.zeta, res.w_measured,
                                                                 strict=True)])
    assert np.abs(res.tau - np.clip(law, -limits, limits)).max() < 1e-9
    assert np.all(np.abs(res.tau) <= limits)
    for k in (1, 2, 3):
        assert np.any(res.tau[:, k] == limits[k]) and np.any(res.tau[:, k] == -limits[k])
    assert np.array_equal(res.clipped_fraction, np.mean(np.abs(law) > limits, axis=0))


def test_noise_bound_is_inclusive():
    """A standard deviation of exactly MAX_NOISE_STD is accepted, the next float above is refused."""
    import math

    from mm_pin import InputError
    from mm_pin.imperfections import MAX_NOISE_STD, MeasurementNoise

    MeasurementNoise(q_std=MAX_NOISE_STD, zeta_std=MAX_NOISE_STD).start(7, 4)
    with pytest.raises(InputError):
        MeasurementNoise(zeta_std=(0.0, 0.0, math.nextafter(MAX_NOISE_STD, math.inf), 0.0)).start(7, 4)


def test_torque_limits_per_input():
    """One number for all inputs or one each, ``inf`` for none; anything else is refused with the unit."""
    from mm_pin import InputError
    from mm_pin.imperfections import torque_limits

    assert torque_limits(None, 4) is None
    assert torque_limits(2, 3).tolist() == [2.0, 2.0, 2.0]
    assert torque_limits([1.5, float("inf")], 2).tolist() == [1.5, float("inf")]
    for bad in (-1.0, 0.0, [1.0, 2.0], float("nan")):
        with pytest.raises(InputError, match=r"^torque_limit must be a number > 0 or 3 of them \[N m\], got"):
            torque_limits(bad, 3)


def test_law_inverts_an_input_matrix_other_than_the_identity(robot):
    """``tau = Q^-1 (P u - xi - D w)`` (eq. 11) for an invertible ``Q`` that is not the identity (a gear
    ratio per input): the plant ``P zeta_dot = xi + Q tau + D w`` then gives ``ydd = v`` exactly."""
    import copy

    from mm_pin.control import DecouplingController

    geared = copy.copy(robot)
    geared.Q = np.diag([2.0, 0.5, 1.5, 3.0])
    geared.Q_is_identity = False
    ctrl = DecouplingController(geared)
    rng = np.random.default_rng(95)
    for _ in range(5):
        coords = np.concatenate((rng.uniform(-1, 1, 2), rng.uniform(-3, 3, 4), [rng.uniform(0.4, 2.5)]))
        zeta, w = rng.normal(size=4), rng.normal(scale=50.0, size=4)
        out = ctrl(0.4, coords, zeta, w)
        q = geared.configuration(*coords)
        rd = geared.reduced_dynamics(q, zeta)
        assert np.array_equal(rd.Q, geared.Q)
        zeta_dot = np.linalg.solve(rd.P, rd.xi + rd.Q @ out.tau + rd.D @ w)
        o = geared.outputs(q, zeta)
        assert np.abs(o.Phi @ zeta_dot + o.Phidot_zeta - out.v).max() < 1e-9 * max(1.0, np.abs(out.v).max())
        plain = DecouplingController(robot)(0.4, coords, zeta, w).tau
        assert np.allclose(geared.Q @ out.tau, plain, rtol=1e-12, atol=1e-12)


def test_exactly_singular_phi_gives_non_finite_torques_unchecked(robot):
    """At theta2 = 0 the arm block of Phi is exactly singular: ``step(check=False)`` (a solver's trial
    stage) returns non-finite arm accelerations instead of raising; a 2 x 2 system of determinant 1 is
    solved exactly (x = (1, 1) for [[2, 1], [1, 1]] x = (3, 2))."""
    from mm_pin.control import DecouplingController, _solve2

    ctrl = DecouplingController(robot)
    coords, zeta = np.array([0.1, -0.2, 0.3, 0.0, 0.0, 0.7, 0.0]), np.array([0.2, 0.1, 0.3, -0.4])
    q = robot.configuration(*coords)
    rd, out = robot.reduced_dynamics(q, zeta), robot.outputs(q, zeta)
    assert out.Phi[2, 2] * out.Phi[3, 3] - out.Phi[2, 3] * out.Phi[3, 2] == 0.0
    res = ctrl.step(0.0, coords, zeta, np.zeros(4), rd, out, check=False)
    assert np.all(np.isfinite(res.zeta_dot[:2])) and np.all(np.isnan(res.zeta_dot[2:]))
    assert _solve2(2.0, 1.0, 1.0, 1.0, 3.0, 2.0) == (1.0, 1.0)


# --------------------------------------------------------------------------------------------
# Output maps the paper's robot never takes: a planar three-joint arm, a spatial arm's height
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def planar_3r(tmp_path_factory: pytest.TempPathFactory) -> MobileManipulator:
    """The paper's robot with a third planar link (a copy of link 2 after it): a redundant planar arm."""
    import copy

    root = ET.fromstring(build_urdf())
    link3 = copy.deepcopy(next(x for x in root.iter("link") if x.get("name") == "link2"))
    link3.set("name", "link3")
    joint3 = copy.deepcopy(next(x for x in root.iter("joint") if x.get("name") == "arm_joint2"))
    joint3.set("name", "arm_joint3")
    joint3.find("parent").set("link", "link2")
    joint3.find("child").set("link", "link3")
    root.extend([link3, joint3])
    next(x for x in root.iter("joint") if x.get("name") == "end_point_fixed").find("parent").set("link", "link3")
    path = tmp_path_factory.mktemp("r3") / "r3.urdf"
    path.write_text(ET.tostring(root, encoding="unicode"))
    return MobileManipulator.from_urdf(path, arm_joints=("arm_joint1", "arm_joint2", "arm_joint3"))


def test_planar_three_joint_arm_outputs(planar_3r):
    """A planar arm with three joints (not the paper's shape): ``y`` from Pinocchio's frame placements
    written out (P_r in the world; the end point minus P0 rotated by R(phi)^T), ``Phi zeta`` and
    ``Phidot zeta`` the first and second central differences of ``y`` along ``v = S zeta``."""
    from test_invariants import along_motion, central_difference

    robot = planar_3r
    assert (robot.n_end, robot.nzeta, robot.n_outputs) == (2, 5, 4)
    m, d = robot.model, robot.model.createData()
    rng = np.random.default_rng(97)
    for _ in range(4):
        coords = np.concatenate((rng.uniform(-1, 1, 2), rng.uniform(-3, 3, 3), [0.6, -0.9, 0.7] + rng.normal(
            scale=0.2, size=3)))
        zeta = rng.normal(size=5)
        q = robot.configuration_from_coordinates(coords)
        out = robot.outputs(q, zeta)
        pin.framesForwardKinematics(m, d, q)
        p0 = d.oMf[robot.frame_p0].translation[:2]
        end = d.oMf[robot.frame_end].translation[:2]
        c, s = np.cos(coords[2]), np.sin(coords[2])
        want = np.concatenate((d.oMf[robot.frame_ref].translation[:2], np.array([[c, s], [-s, c]]) @ (end - p0)))
        assert np.abs(out.y - want).max() < 1e-14

        def y_along(s_: float, q=q, zeta=zeta) -> np.ndarray:
            return robot.outputs(along_motion(robot, q, zeta, s_), zeta).y

        first, bound1 = central_difference(y_along, 4e-3, 1)
        second, bound2 = central_difference(y_along, 1e-2, 2)
        assert np.abs(out.Phi @ zeta - first).max() <= bound1
        assert np.abs(out.Phidot_zeta - second).max() <= bound2
        assert np.array_equal(out.Phi[:2, 2:], np.zeros((2, 3))) and np.array_equal(out.Phi[2:, :2], np.zeros((2, 2)))


def test_spatial_arm_height_output_is_above_P0():
    """For the Panda arm on the paper's platform (a spatial arm) the fifth output is the end point's height
    above P0, read from Pinocchio's frame placements."""
    from mm_pin.robots import build_arm_on_platform

    robot = build_arm_on_platform(MobileManipulator, "panda")
    m, d = robot.model, robot.model.createData()
    for coords, _, _ in random_states(robot, 3, seed=98):
        full = robot.home.copy()
        full[:5] = coords[:5]
        q = robot.configuration_from_coordinates(full)
        pin.framesForwardKinematics(m, d, q)
        height = d.oMf[robot.frame_end].translation[2] - d.oMf[robot.frame_p0].translation[2]
        assert abs(robot.outputs(q, np.zeros(robot.nzeta)).y[4] - height) < 1e-14


def test_argument_messages_name_the_argument_and_the_rule():
    """The shared checks say which argument, what it must be and its unit (the words users read)."""
    from mm_pin import InputError
    from mm_pin.vectors import as_vector, positive_gains, positive_number

    cases = [
        (lambda: positive_gains("kp", -1, 4), r"^kp must be a positive number or 4 positive numbers, got -1$"),
        (lambda: positive_number("cond_limit", 0.5, above=1.0, allow_inf=True),
         r"^cond_limit must be a number > 1 \(inf for no limit\), got 0.5$"),
        (lambda: positive_number("dt", "x", "s"), r"^dt must be a finite number > 0 \[s\], got 'x'$"),
        (lambda: as_vector("zeta", [1, 2], 4), r"^zeta must have shape \(4,\), got \(2,\)$"),
        (lambda: as_vector("zeta", [1, float("nan"), 2, 3], 4), r"^zeta contains NaN or infinite values"),
    ]
    for call, message in cases:
        with pytest.raises(InputError, match=message):
            call()
    assert positive_number("cond_limit", float("inf"), above=1.0, allow_inf=True) == float("inf")
    assert positive_gains("kv", [1, 2, 3], 3).tolist() == [1.0, 2.0, 3.0]
    assert positive_gains("kv", [1, 2, 3], 3).dtype == np.float64
    for bad in ([1.0, float("inf"), 3.0], "fast"):  # gains are finite numbers
        with pytest.raises(InputError, match="^kv must be a positive number"):
            positive_gains("kv", bad, 3)


def test_spatial_height_output_does_not_depend_on_where_the_root_frame_sits(tmp_path):
    """TIAGo described twice: as shipped (its root frame on the floor, P0 height 0) and with a new root
    link 0.25 m above the floor (P0 height -0.25 m in the root frame). The same robot at the same
    coordinates has the same outputs, the end point's height above P0 included, and the same Phi."""
    from mm_pin.description import example_robot_data_dirs
    from mm_pin.robots import PRESETS

    shipped = MobileManipulator.from_name("tiago")
    text = open(shipped.urdf_path, encoding="utf-8").read()
    lifted_root = ('<link name="lifted_root"/>\n  <joint name="lifted_joint" type="fixed">'
                   '<parent link="lifted_root"/><child link="base_footprint"/>'
                   '<origin xyz="0 0 -0.25" rpy="0 0 0"/></joint>\n  <link name="base_footprint">')
    assert text.count('<link name="base_footprint">') == 1
    path = tmp_path / "tiago_lifted_root.urdf"
    path.write_text(text.replace('<link name="base_footprint">', lifted_root))
    p = PRESETS["tiago"]
    lifted = MobileManipulator.from_urdf(path, wheel_joints=p.wheel_joints, arm_joints=p.arm_joints,
                                         end_frame=p.end_frame, reference_point=p.reference_point, locked=p.locked,
                                         package_dirs=example_robot_data_dirs(), home=p.home)
    assert shipped.p0_height == pytest.approx(0.0, abs=1e-9)
    assert lifted.p0_height == pytest.approx(-0.25, abs=1e-9)
    rng = np.random.default_rng(2)
    for _ in range(3):
        coords = shipped.home + np.concatenate(([0.3, -0.2, 2.5], rng.uniform(-0.3, 0.3, shipped.n_coordinates - 3)))
        zeta = rng.normal(size=shipped.nzeta)
        a = shipped.outputs(shipped.configuration_from_coordinates(coords), zeta)
        b = lifted.outputs(lifted.configuration_from_coordinates(coords), zeta)
        assert np.allclose(a.y, b.y, rtol=0, atol=1e-12)
        assert np.allclose(a.Phi, b.Phi, rtol=0, atol=1e-12)
        assert np.allclose(a.Phidot_zeta, b.Phidot_zeta, rtol=0, atol=1e-10)
