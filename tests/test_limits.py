"""Limits as data: read from the URDF, overridden from a file, reported as usage; the grip bound."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from mm_pin import InputError, MobileManipulator
from mm_pin.limits import GRAVITY, GripBound, limit_usage, limits_of, load_limits, static_wheel_loads


@pytest.fixture(scope="module")
def tiago() -> MobileManipulator:
    return MobileManipulator.example("tiago")


def _urdf_limit(xml: str, joint: str) -> dict[str, float]:
    """The ``<limit>`` attributes of ``joint`` read straight from the URDF text (an independent reading)."""
    for element in ET.fromstring(xml).iter("joint"):
        if element.get("name") == joint:
            limit = element.find("limit")
            return {k: float(v) for k, v in (limit.attrib.items() if limit is not None else ())}
    raise KeyError(joint)


def test_tiago_limits_are_the_urdf_limits(tiago: MobileManipulator) -> None:
    """Every effort, velocity and position limit equals the URDF's <limit> tag of its joint."""
    limits = limits_of(tiago)
    assert limits.joints == tiago.wheel_joints + tiago.arm_joints
    for k, joint in enumerate(limits.joints):
        tag = _urdf_limit(tiago.urdf_xml, joint)
        assert limits.effort[k] == pytest.approx(tag["effort"], rel=1e-12)
        assert limits.velocity[k] == pytest.approx(tag["velocity"], rel=1e-12)
        if k >= 2:
            s = tiago.signs[k]
            assert (limits.lower[k], limits.upper[k]) == pytest.approx(
                sorted((s * tag["lower"], s * tag["upper"])), rel=1e-12)
        else:  # a wheel has no position range
            assert limits.lower[k] == -math.inf and limits.upper[k] == math.inf
    # the numbers the issue quotes: the wheels' 6 N m, arm_5_joint's 1.95 rad/s and +-2.09 rad
    k5 = limits.index("arm_5_joint")
    assert limits.effort[0] == 6.0 and limits.velocity[k5] == 1.95
    assert limits.upper[k5] == pytest.approx(2.0944, abs=1e-4)


def test_missing_limits_are_none_and_listed(robot: MobileManipulator) -> None:
    """The paper's wheels have no <limit>: their effort and velocity limits are inf, listed once as missing."""
    limits = limits_of(robot)
    assert np.all(np.isinf(limits.effort[:2])) and np.all(np.isinf(limits.velocity[:2]))
    assert ("wheel_right_joint", "effort") in limits.missing and ("wheel_left_joint", "velocity") in limits.missing
    assert len(limits.missing) == len(set(limits.missing))
    none = limits_of(robot, "none")
    assert none.describe()["joints"]["arm_joint1"]["effort"] is None
    assert none.source == "none"  # what the summary and the limits figure name as the limits' source


def test_zero_limits_are_none_and_the_deceleration_is_a_share_of_effort_over_inertia(
        robot: MobileManipulator, tmp_path) -> None:
    """An effort or velocity of 0 in the description is a placeholder: no limit, listed as missing. The
    viability bound's deceleration is half the effort over the joint's own inertia ``P_kk`` at the home
    posture (10 rad/s^2 without an effort limit); the limits say they come from the URDF."""
    from mm_pin.limits import DECELERATION_SHARE, DEFAULT_DECELERATION
    from mm_pin.model import PaperParams
    from mm_pin.urdf import build_urdf

    xml = build_urdf(PaperParams())
    tag = '<limit lower="-6.283185307179586" upper="6.283185307179586" effort="1000" velocity="100"/>'
    assert xml.count(tag) == 2
    path = tmp_path / "zero_effort.urdf"
    path.write_text(xml.replace(tag, tag.replace('effort="1000"', 'effort="0"'), 1))
    edited = MobileManipulator.from_urdf(path)
    limits = limits_of(edited)
    assert limits.source == "urdf"
    assert math.isinf(limits.effort[2]) and limits.effort[3] == 1000.0
    assert ("arm_joint1", "effort") in limits.missing and ("arm_joint2", "effort") not in limits.missing
    P = edited.reduced_dynamics(edited.configuration_from_coordinates(edited.home), np.zeros(4)).P
    assert DECELERATION_SHARE == 0.5 and DEFAULT_DECELERATION == 10.0
    assert limits.acceleration[3] == pytest.approx(0.5 * 1000.0 / P[3, 3], rel=1e-12)
    assert limits.acceleration[2] == 10.0 and limits.acceleration[0] == 10.0  # no effort limit there


def test_a_joint_without_a_usable_range_has_none_said_once(robot: MobileManipulator, tmp_path, caplog) -> None:
    """A continuous arm joint, or a range as wide as 1e10, has no position limit: its range is
    (-inf, inf), and the placeholder range is listed as missing; one INFO line lists every missing
    limit; the limits' arrays are read-only."""
    import logging

    from mm_pin.model import PaperParams
    from mm_pin.urdf import build_urdf

    xml = build_urdf(PaperParams())
    tag = '<limit lower="-6.283185307179586" upper="6.283185307179586" effort="1000" velocity="100"/>'
    first = xml.index(tag)
    joint_start = xml.rindex("<joint", 0, first)
    second = xml.index(tag, first + len(tag))
    wide = tag.replace('"-6.283185307179586"', '"-1e10"').replace('"6.283185307179586"', '"1e10"')
    edited = xml[:joint_start] + xml[joint_start:first].replace('type="revolute"', 'type="continuous"') + \
        xml[first:second] + wide + xml[second + len(tag):]
    path = tmp_path / "no_ranges.urdf"
    path.write_text(edited)
    other = MobileManipulator.from_urdf(path)
    with caplog.at_level(logging.INFO, logger="mm_pin"):
        limits = limits_of(other)
    # the continuous joint has no range by nature (not listed); the 1e10 one is a placeholder (listed)
    assert [m for m in limits.missing if m[1] == "position"] == [("arm_joint2", "position")]
    assert limits.lower[2:].tolist() == [-math.inf] * 2 and limits.upper[2:].tolist() == [math.inf] * 2
    lines = [r.getMessage() for r in caplog.records if "gives no" in r.getMessage()]
    assert lines == ["the description gives no " + ", ".join(f"{kind} limit for {j}" for j, kind in limits.missing)]
    assert lines[0].startswith("the description gives no effort limit for wheel_right_joint, velocity limit for")
    with pytest.raises(ValueError):
        limits.effort[2] = 1.0


def test_limit_file_overrides_named_joints(tiago: MobileManipulator, tmp_path) -> None:
    """A TOML file changes the joints it names and keeps the URDF's limits of the others."""
    path = tmp_path / "limits.toml"
    path.write_text('[arm_5_joint]\nvelocity = 1.0\neffort = 2.5\n[wheel_right_joint]\neffort = 4.0\n')
    limits = load_limits(tiago, path)
    urdf = limits_of(tiago)
    k5 = limits.index("arm_5_joint")
    assert limits.velocity[k5] == 1.0 and limits.effort[k5] == 2.5 and limits.effort[0] == 4.0
    assert limits.effort[1] == urdf.effort[1] and limits.upper[k5] == urdf.upper[k5]
    assert limits_of(tiago, str(path)).velocity[k5] == 1.0


def test_the_source_of_changed_limits_names_where_they_came_from_and_the_change(robot: MobileManipulator,
                                                                                tmp_path) -> None:
    """What the summary and the limits figure name as the limits' source: per-joint values keep the
    source they were set on and add ``+overrides`` (the original keeps its own); a limit file is
    named by its file name; the description carries the same source."""
    urdf = limits_of(robot)
    edited = urdf.with_values(arm_joint1={"velocity": 2.0})
    assert edited.source == "urdf+overrides" and urdf.source == "urdf"
    assert edited.describe()["source"] == "urdf+overrides"
    assert limits_of(robot, "none").with_values(arm_joint2={"effort": 3.0}).source == "none+overrides"
    path = tmp_path / "slow_arm.toml"
    path.write_text('[arm_joint1]\nvelocity = 1.0\n')
    assert limits_of(robot, str(path)).source == "slow_arm.toml"


@pytest.mark.parametrize(("text", "words"), [
    ('[arm_9_joint]\neffort = 1.0\n', ["arm_9_joint", "arm_5_joint"]),   # unknown joint: lists the names
    ('[arm_5_joint]\nstiffness = 1.0\n', ["stiffness", "effort"]),        # unknown kind
    ('[arm_5_joint]\neffort = "big"\n', ["effort", "number"]),
    ('[arm_5_joint]\neffort = nan\n', ["effort", "number"]),
    ('[arm_5_joint]\neffort = -3.0\n', ["effort", "> 0"]),
    ('[arm_5_joint]\nlower = 3.0\n', ["lower", "below upper"]),
    ('[wheel_left_joint]\nupper = 3.0\n', ["wheel", "position"]),
    ('[arm_5_joint\n', ["not valid TOML"]),
    ('base = "mine"\n', ["base", "urdf"]),
])
def test_bad_limit_files_name_the_culprit(tiago: MobileManipulator, tmp_path, text: str, words: list[str]) -> None:
    """A limit file with an unknown joint or kind, a non-number, a NaN or a crossed range is one InputError
    naming the file and what is wrong."""
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InputError) as info:
        load_limits(tiago, path)
    message = str(info.value)
    assert "bad.toml" in message
    for word in words:
        assert word in message


@pytest.mark.parametrize("kind", ["lower", "upper"])
@pytest.mark.parametrize("wheel", ["wheel_right_joint", "wheel_left_joint"])
def test_a_position_limit_on_either_wheel_is_refused_and_on_the_first_arm_joint_is_kept(wheel: str,
                                                                                        kind: str) -> None:
    """A wheel turns without end: a ``lower`` or an ``upper`` limit for either wheel (entries 0 and 1) is an
    InputError naming the wheel, while its effort and velocity are set; the same position limit on the first
    arm joint (entry 2, the first with a range) is kept as given."""
    limits = limits_of(MobileManipulator.paper())
    with pytest.raises(InputError, match=rf"^{wheel!r} is a wheel: it has no position range"):
        limits.with_table({wheel: {kind: 0.5}}, source="test")
    k = limits.index(wheel)
    wheel_set = limits.with_table({wheel: {"effort": 7.0, "velocity": 3.0}}, source="test")
    assert (wheel_set.effort[k], wheel_set.velocity[k]) == (7.0, 3.0)
    arm = limits.with_table({"arm_joint1": {kind: 0.5 if kind == "upper" else -0.5}}, source="test")
    assert getattr(arm, kind)[limits.index("arm_joint1")] == (0.5 if kind == "upper" else -0.5)
    assert limits.index("arm_joint1") == 2


def test_missing_limit_file_is_an_input_error(robot: MobileManipulator, tmp_path) -> None:
    """A limits file that does not exist is an InputError naming it."""
    with pytest.raises(InputError, match="nowhere.toml"):
        limits_of(robot, str(tmp_path / "nowhere.toml"))


def test_start_outside_the_limits_is_refused(tiago: MobileManipulator) -> None:
    """A state with a joint beyond its range or speed is an InputError naming the joint and the range."""
    limits = limits_of(tiago)
    coords = tiago.home.copy()
    k5 = limits.index("arm_5_joint")
    coords[3 + k5] = 3.0
    with pytest.raises(InputError, match="arm_5_joint.*outside its range"):
        limits.check_state(coords, np.zeros(tiago.nzeta))
    zeta = np.zeros(tiago.nzeta)
    zeta[k5] = 2.5
    with pytest.raises(InputError, match="arm_5_joint.*speed"):
        limits.check_state(tiago.home, zeta)


def test_usage_is_fractions_of_each_limit(robot: MobileManipulator) -> None:
    """Peak |tau|/effort, peak |zeta|/velocity, the least position margin and the active fractions of
    synthetic samples, against the numbers worked out by hand."""
    limits = limits_of(robot).with_values(arm_joint1={"effort": 10.0, "velocity": 2.0, "lower": -1.0, "upper": 1.0})
    n = 4
    coords = np.zeros((n, robot.n_coordinates))
    coords[:, 5] = [0.0, 0.5, 0.9, 1.0]              # theta1: margins 1, 0.5, 0.1, 0
    zeta = np.zeros((n, robot.nzeta))
    zeta[:, 2] = [0.0, 1.0, 2.0, -1.0]               # |dtheta1| / 2: 0, 0.5, 1, 0.5
    tau = np.zeros((n, robot.nzeta))
    tau[:, 2] = [5.0, -10.0, 2.0, 12.0]              # |tau1| / 10: 0.5, 1, 0.2, 1.2
    usage = limit_usage(limits, coords, zeta, tau)
    assert usage.effort[2] == pytest.approx(1.2) and usage.velocity[2] == pytest.approx(1.0)
    assert usage.position_margin[2] == pytest.approx(0.0, abs=1e-15)
    assert usage.effort_active[2] == pytest.approx(0.5) and usage.velocity_active[2] == pytest.approx(0.25)
    assert usage.position_active[2] == pytest.approx(0.25)
    assert math.isnan(usage.effort[0])              # the wheels have no effort limit
    lines = usage.violations()
    assert len(lines) == 1 and "arm_joint1" in lines[0] and "1.2" in lines[0]


def test_grip_usage_is_each_wheels_peak_over_its_grip(robot: MobileManipulator) -> None:
    """The grip figure is, per wheel, the largest |tau| of the samples with finite torques over that
    wheel's grip bound; a singular sample (NaN torques) is left out; no grip, no figure."""
    limits = limits_of(robot, "none")
    n = 4
    coords, zeta = np.zeros((n, robot.n_coordinates)), np.zeros((n, robot.nzeta))
    tau = np.zeros((n, robot.nzeta))
    tau[:, 0] = [1.0, -3.0, math.nan, 2.0]   # right wheel: peak 3 of the finite rows (the NaN row dropped)
    tau[:, 1] = [0.5, 1.0, 100.0, -1.5]      # left wheel: 1.5 (the 100 N m sits in the dropped row)
    tau[:, 2] = [7.0, 0.0, 0.0, 0.0]         # an arm joint: not a wheel
    usage = limit_usage(limits, coords, zeta, tau, grip=np.array([4.0, 2.0]))
    assert usage.grip == (0.75, 0.75)
    assert limit_usage(limits, coords, zeta, tau).grip is None
    nan_only = np.full((1, robot.nzeta), math.nan)
    assert limit_usage(limits, coords[:1], zeta[:1], nan_only, grip=np.array([4.0, 2.0])).grip == (0.0, 0.0)


def test_position_is_active_within_the_last_share_of_its_range(robot: MobileManipulator) -> None:
    """A joint counts as at its position bound when its margin is at most ``1 - ACTIVE_FRACTION`` of its
    range (the boundary included); a joint without a range never is."""
    from mm_pin.limits import ACTIVE_FRACTION

    limits = limits_of(robot, "none").with_values(arm_joint1={"lower": -1.0, "upper": 1.0})
    edge = (1.0 - ACTIVE_FRACTION) * 2.0  # the margin at which a sample starts to count
    coords = np.zeros((4, robot.n_coordinates))
    coords[:, 5] = [1.0 - edge, 1.0 - 2.0 * edge, -1.0 + edge, 0.0]
    coords[:, 6] = [5.0, 5.0, 5.0, 5.0]      # arm_joint2 has no range here
    zeros = np.zeros((4, robot.nzeta))
    usage = limit_usage(limits, coords, zeros, zeros)
    assert usage.position_active[2] == pytest.approx(0.5)
    assert usage.position_active[3] == 0.0 and usage.position_margin[3] == math.inf


def test_scaled_limits_multiply_effort_and_velocity_only(tiago: MobileManipulator) -> None:
    """``scaled`` multiplies every effort and velocity limit by its factor and leaves the ranges and
    decelerations alone; the source says so; factors of 1 return the limits themselves; a factor <= 0,
    NaN or not a number is an InputError naming it."""
    urdf = limits_of(tiago)
    both = urdf.scaled(effort=2.0, velocity=0.5)
    assert np.array_equal(both.effort, urdf.effort * 2.0) and np.array_equal(both.velocity, urdf.velocity * 0.5)
    assert np.array_equal(both.lower, urdf.lower) and np.array_equal(both.upper, urdf.upper)
    assert np.array_equal(both.acceleration, urdf.acceleration)
    assert both.source == "urdf, effort x2, velocity x0.5"
    assert np.array_equal(urdf.scaled(velocity=3.0).effort, urdf.effort)
    assert np.array_equal(urdf.scaled(effort=3.0).velocity, urdf.velocity)
    assert urdf.scaled() is urdf
    for kind in ("effort", "velocity"):
        for bad in (0.0, -2.0, math.nan, "2", True):
            with pytest.raises(InputError, match=f"^{kind} scale must be"):
                urdf.scaled(**{kind: bad})  # type: ignore[arg-type]


def test_with_effort_sets_one_torque_limit_for_all_or_one_each(robot: MobileManipulator) -> None:
    """``with_effort`` replaces the effort limits (one number for every entry, or one each, inf for none)
    and nothing else; a wrong count or a value <= 0 is an InputError naming ``torque_limit`` and its unit."""
    urdf = limits_of(robot)
    one = urdf.with_effort(25.0)
    assert np.array_equal(one.effort, np.full(4, 25.0)) and one.source == "urdf, torque_limit"
    assert np.array_equal(one.velocity, urdf.velocity) and np.array_equal(one.lower, urdf.lower)
    each = urdf.with_effort([1.0, 2.0, math.inf, 4.0])
    assert each.effort.tolist() == [1.0, 2.0, math.inf, 4.0]
    for bad in ([1.0, 2.0], 0.0, -1.0, math.nan):
        with pytest.raises(InputError, match=r"^torque_limit .*\[N m\]"):
            urdf.with_effort(bad)  # type: ignore[arg-type]


def test_with_effort_refuses_a_bad_torque_limit_in_the_same_words_as_the_simulation_does(
        robot: MobileManipulator) -> None:
    """``torque_limit`` is one option whether the QP controller (``with_effort``) or the plant
    (``imperfections.torque_limits``) takes it: a bad value is refused with the same rule, "a number > 0
    or <n> of them [N m]", on both paths."""
    from mm_pin.imperfections import torque_limits

    urdf = limits_of(robot)
    for bad in ([1.0, 2.0], 0.0, -1.0, math.nan, "5", True):
        with pytest.raises(InputError) as qp:
            urdf.with_effort(bad)  # type: ignore[arg-type]
        with pytest.raises(InputError) as plant:
            torque_limits(bad, urdf.size)  # type: ignore[arg-type]
        assert str(qp.value) == str(plant.value), bad
        assert str(qp.value).startswith(f"torque_limit must be a number > 0 or {urdf.size} of them [N m], got"), bad


def test_limits_describe_every_joint_with_its_units(tiago: MobileManipulator) -> None:
    """The JSON description: per joint its five limits (None for none) and the units of a revolute
    joint (N m, rad/s, rad) or of the prismatic torso (N, m/s, m), the source and the missing list."""
    limits = limits_of(tiago)
    doc = limits.describe()
    assert doc["source"] == "urdf" and doc["missing"] == [list(m) for m in limits.missing]
    k5, torso = limits.index("arm_5_joint"), limits.index("torso_lift_joint")
    arm5 = doc["joints"]["arm_5_joint"]
    assert arm5 == {"effort": float(limits.effort[k5]), "velocity": 1.95, "lower": float(limits.lower[k5]),
                    "upper": float(limits.upper[k5]), "acceleration": float(limits.acceleration[k5]),
                    "units": {"effort": "N m", "velocity": "rad/s", "position": "rad"}}
    assert doc["joints"]["torso_lift_joint"]["units"] == {"effort": "N", "velocity": "m/s", "position": "m"}
    assert doc["joints"]["torso_lift_joint"]["upper"] == float(limits.upper[torso])
    assert doc["joints"]["wheel_right_joint"]["lower"] is None and doc["joints"]["wheel_left_joint"]["upper"] is None
    assert doc["joints"]["wheel_right_joint"]["units"]["velocity"] == "rad/s"


def test_each_joint_has_the_units_of_its_kind(tiago: MobileManipulator) -> None:
    """Both wheels and every revolute arm joint are in N m, rad/s and rad; each prismatic joint (the
    torso lift) in N, m/s and m: the units follow each joint, in ``zeta`` order."""
    limits = limits_of(tiago)
    revolute, prismatic = ("N m", "rad/s", "rad"), ("N", "m/s", "m")
    kinds = [False, False, *tiago.prismatic]
    assert len(limits.units) == len(limits.joints) == tiago.nzeta == len(kinds)
    assert any(kinds), "the TIAGo's torso lift is prismatic"
    for joint, units, is_prismatic in zip(limits.joints, limits.units, kinds, strict=True):
        assert units == (prismatic if is_prismatic else revolute), joint
    assert limits.units[limits.index("wheel_left_joint")] == revolute


def _hand_limits(**changes: object):
    """Limits of three hand-named joints (two wheels, one arm joint), with ``changes`` to its fields."""
    from mm_pin.limits import Limits

    inf = np.full(3, np.inf)
    fields = {"effort": inf, "velocity": inf, "lower": np.array([-np.inf, -np.inf, -1.0]),
              "upper": np.array([np.inf, np.inf, 1.0]), "acceleration": np.full(3, 10.0)}
    fields.update(changes)
    return Limits(("wr", "wl", "a1"), units=(("N m", "rad/s", "rad"),) * 3, **fields)


@pytest.mark.parametrize("name", ["effort", "velocity", "lower", "upper", "acceleration"])
def test_limits_of_the_wrong_shape_or_with_nan_are_an_input_error_naming_the_field(name: str) -> None:
    """Each of the five limit arrays must be one number per joint and no NaN: too few or too many
    entries, one number, a column, and a NaN entry are each an InputError naming that field and
    the count (not a zip's ValueError, nor a NaN read as a missing or crossed limit); the same
    arrays of the right shape are taken."""
    good = _hand_limits()
    assert good.size == 3
    row = np.array(getattr(good, name), dtype=float)
    nan = row.copy()
    nan[2] = np.nan
    for bad in (row[:2], np.append(row, row[2]), row[2], row[:, None], nan):
        with pytest.raises(InputError, match=rf"^limits: {name} must be 3 numbers \(inf for none\)"):
            _hand_limits(**{name: bad})
    taken = _hand_limits(**{name: list(row)})
    assert np.array_equal(getattr(taken, name), row) and not getattr(taken, name).flags.writeable


def test_usage_description_and_one_line_per_broken_limit(robot: MobileManipulator) -> None:
    """Every broken limit is one line naming the joint (or wheel), the peak and the kind; limits kept
    to within the tolerance are not; the JSON description carries the figures and those lines."""
    from mm_pin.limits import LimitUsage

    joints = limits_of(robot).joints
    usage = LimitUsage(joints, np.array([np.nan, 0.5, 1.25, 1.0 + 1e-7]), np.array([np.nan, 2.0, 0.5, 1.0]),
                       np.array([np.inf, np.inf, -0.125, 0.0]), np.array([0.0, 0.0, 0.5, 0.25]),
                       np.array([0.0, 0.75, 0.0, 0.0]), np.array([0.0, 0.0, 0.125, 1.0]), (1.5, 0.5))
    assert usage.violations() == ["wheel_left_joint: speed reached 2 x its velocity limit",
                                  "arm_joint1: |tau| reached 1.25 x its effort limit",
                                  "arm_joint1: 0.125 beyond its position range",
                                  "right wheel: |tau| reached 1.5 x its grip bound"]
    assert usage.violations(tolerance=1e-8)[-2] == "arm_joint2: |tau| reached 1 x its effort limit"
    # "more than the tolerance": a grip use of exactly 1 + tolerance is no violation (1.5 is exact)
    assert usage.violations(tolerance=0.5) == ["wheel_left_joint: speed reached 2 x its velocity limit"]
    doc = usage.describe()
    assert doc["joints"]["arm_joint1"] == {"effort": 1.25, "velocity": 0.5, "position_margin": -0.125,
                                           "effort_active": 0.5, "velocity_active": 0.0, "position_active": 0.125}
    assert doc["joints"]["wheel_right_joint"]["effort"] is None
    assert doc["joints"]["wheel_right_joint"]["position_margin"] is None
    assert doc["joints"]["wheel_left_joint"]["velocity_active"] == 0.75
    assert doc["joints"]["arm_joint2"]["position_active"] == 1.0
    assert doc["grip"] == [1.5, 0.5] and doc["violations"] == usage.violations()


def test_a_limit_met_exactly_or_to_the_tolerance_is_not_broken_for_every_kind(robot: MobileManipulator) -> None:
    """"Broken by more than the tolerance", for effort, speed, position and grip alike: a use of
    exactly 1 (a margin of exactly 0) is no violation, with no tolerance or any; a use of exactly
    1 + tolerance (a margin of exactly -tolerance) is none either; beyond it each one is a line.
    (All the figures are exact in binary.)"""
    from mm_pin.limits import LimitUsage

    joints = limits_of(robot).joints
    zeros = np.zeros(4)
    usage = LimitUsage(joints, np.array([np.nan, np.nan, 1.0, 1.5]), np.array([1.0, 1.5, 1.0, 1.5]),
                       np.array([np.inf, np.inf, 0.0, -0.5]), zeros, zeros, zeros, (1.0, 1.5))
    assert usage.violations(tolerance=0.5) == []
    broken = ["wheel_left_joint: speed reached 1.5 x its velocity limit",
              "arm_joint2: |tau| reached 1.5 x its effort limit",
              "arm_joint2: speed reached 1.5 x its velocity limit",
              "arm_joint2: 0.5 beyond its position range",
              "left wheel: |tau| reached 1.5 x its grip bound"]
    assert usage.violations(tolerance=0.0) == broken
    assert usage.violations(tolerance=0.25) == broken


def test_static_wheel_loads_balance_the_weight(tiago: MobileManipulator) -> None:
    """The wheels' and the caster's loads add up to the weight, and the wheels' difference balances the
    roll moment of the centre of mass (computed here from Pinocchio's centerOfMass)."""
    coords = tiago.home.copy()
    coords[5 + 2] += 0.4  # a posture whose centre of mass is off the centre line
    n_r, n_l = static_wheel_loads(tiago, coords)
    q = tiago.configuration_from_coordinates(coords)
    com = pin.centerOfMass(tiago.model, tiago.model.createData(), q)
    c, s, x0, y0 = tiago.platform_pose(q)
    xc = c * (com[0] - x0) + s * (com[1] - y0)
    yc = -s * (com[0] - x0) + c * (com[1] - y0)
    weight = tiago.total_mass() * GRAVITY
    caster = weight * abs(xc) / (1.2 * tiago.b)
    assert n_r + n_l + caster == pytest.approx(weight, rel=1e-12)
    assert tiago.b * (n_l - n_r) == pytest.approx(weight * yc, rel=1e-9, abs=1e-9)
    grip = GripBound(0.8, margin=0.5)
    assert grip.torques(tiago, coords) == pytest.approx(0.5 * 0.8 * tiago.r * np.array([n_r, n_l]))


def test_static_wheel_loads_do_not_depend_on_where_the_platform_stands(tiago: MobileManipulator) -> None:
    """The loads are those of the posture alone: the platform moved to (3, -2) m and turned by 2.5 rad
    carries the same loads as at the origin (the centre of mass is taken relative to P0, in the
    platform's frame)."""
    coords = tiago.home.copy()
    coords[5 + 2] += 0.4
    moved = coords.copy()
    moved[:3] = (3.0, -2.0, 2.5)
    assert static_wheel_loads(tiago, moved) == pytest.approx(static_wheel_loads(tiago, coords), rel=1e-9)


def test_caster_offset_sets_the_casters_share(tiago: MobileManipulator) -> None:
    """A caster ``caster_offset`` from the axle carries ``m g |x_c| / caster_offset`` of the weight, and
    all of it (no more) when the centre of mass lies beyond the caster; an offset <= 0 is refused."""
    coords = tiago.home.copy()
    coords[5 + 2] += 0.4
    q = tiago.configuration_from_coordinates(coords)
    com = pin.centerOfMass(tiago.model, tiago.model.createData(), q)
    c, s, x0, y0 = tiago.platform_pose(q)
    xc = abs(c * (com[0] - x0) + s * (com[1] - y0))
    weight = tiago.total_mass() * GRAVITY
    wide = 4.0 * xc
    n_r, n_l = static_wheel_loads(tiago, coords, caster_offset=wide)
    assert n_r + n_l == pytest.approx(weight * (1.0 - xc / wide), rel=1e-12)
    n_r, n_l = static_wheel_loads(tiago, coords, caster_offset=0.5 * xc)  # the centre of mass beyond it
    assert n_r + n_l == pytest.approx(0.0, abs=1e-9 * weight)
    for bad in (0.0, -0.1, math.nan):
        with pytest.raises(InputError, match=r"^caster_offset must be a finite number > 0 \[m\]"):
            static_wheel_loads(tiago, coords, caster_offset=bad)


def test_grip_bound_from_given_loads_or_the_static_ones(tiago: MobileManipulator) -> None:
    """``margin mu N r`` per wheel: with the normal loads given, those (numbers or a sequence, as floats);
    without, the static loads with the bound's caster offset; an int or NumPy mu and a margin of exactly
    1 are accepted; a wheel without load is refused, and the description lists every field."""
    coords = tiago.home.copy()
    given = GripBound(np.float64(0.5), normal_loads=(100, 200), margin=1.0)
    assert given.normal_loads == (100.0, 200.0) and isinstance(given.normal_loads[0], float)
    assert given.torques(tiago, coords) == pytest.approx(0.5 * tiago.r * np.array([100.0, 200.0]), rel=1e-15)
    assert GripBound(1).mu == 1.0 and GripBound(np.int64(2)).mu == 2.0
    wide = 3.0 * tiago.b
    static = GripBound(0.8, margin=0.5, caster_offset=wide)
    loads = np.array(static_wheel_loads(tiago, coords, caster_offset=wide))
    assert static.torques(tiago, coords) == pytest.approx(0.5 * 0.8 * tiago.r * loads, rel=1e-15)
    assert static.describe() == {"mu": 0.8, "normal_loads": None, "margin": 0.5, "caster_offset": wide}
    assert given.describe()["normal_loads"] == [100.0, 200.0]
    for bad in ((100.0,), (100.0, -1.0), (100.0, math.nan)):
        with pytest.raises(InputError, match=r"^normal_loads .*\[N\]"):
            GripBound(1.0, normal_loads=bad)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="carries no load"):
        GripBound(1.0, caster_offset=1e-6).torques(tiago, coords)  # the casters carry all the weight


@pytest.mark.parametrize("mu", [0.0, -1.0, math.nan, math.inf, "1", True])
def test_grip_friction_must_be_positive(mu: object) -> None:
    """mu <= 0, NaN, inf or a non-number is an InputError naming the grip friction."""
    with pytest.raises(InputError, match="mu"):
        GripBound(mu)  # type: ignore[arg-type]


@pytest.mark.parametrize("margin", [0.0, 1.5, math.nan])
def test_grip_margin_is_a_share(margin: float) -> None:
    """The grip margin must lie in (0, 1]."""
    with pytest.raises(InputError, match="margin"):
        GripBound(1.0, margin=margin)


def test_a_limit_file_with_base_none_starts_from_no_limits(tiago: MobileManipulator, tmp_path) -> None:
    """``base = "none"``: only the joints the file names are limited; every other joint has no limit."""
    path = tmp_path / "limits.toml"
    path.write_text('base = "none"\n[arm_5_joint]\neffort = 2.5\n')
    limits = load_limits(tiago, path)
    k5 = limits.index("arm_5_joint")
    assert limits.effort[k5] == 2.5
    others = [k for k in range(tiago.nzeta) if k != k5]
    assert all(math.isinf(limits.effort[k]) for k in others)
    assert np.all(np.isinf(limits.velocity)) and np.all(np.isinf(limits.upper))
    assert math.isfinite(limits_of(tiago).effort[others[-1]])  # the URDF's would have limited it
