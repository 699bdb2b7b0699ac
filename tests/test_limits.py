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
    assert limits_of(robot, "none").describe()["joints"]["arm_joint1"]["effort"] is None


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
