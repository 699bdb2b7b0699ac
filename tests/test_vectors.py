"""Shared conventions of the vectors: a general robot's vector names (DESIGN.md section 2b: result
columns use the joint names) and the argument checks' messages (which argument, the rule, the unit)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mm_pin import InputError
from mm_pin.vectors import RobotNames, as_vector, flag, positive_gains, positive_number


def test_general_robot_names_follow_the_convention():
    """``for_arm`` spells every name as the conventions fix them; ``as_dict``/``from_dict`` round-trip."""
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


def test_argument_messages_name_the_argument_and_the_rule():
    """The shared checks say which argument, what it must be and its unit (the words users read)."""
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


@pytest.mark.parametrize("value", ["false", "True", 0, 1, 1.0, None, np.array([True])])
def test_flags_are_booleans_only(value) -> None:
    """A flag is True or False (NumPy's too): a string ("false" would count as true), a number or None
    is an InputError naming the flag, in every public flag."""
    from mm_pin import MobileManipulator
    from mm_pin.control import DecouplingController
    from mm_pin.qp import LimitAwareController
    from mm_pin.tasks import FrameOrientationTask

    assert flag("x", np.bool_(True)) is True and flag("x", False) is False
    robot = MobileManipulator.paper()
    makers = {
        "compensate": lambda v: DecouplingController(robot, compensate=v),
        "paper_D": lambda v: DecouplingController(robot, paper_D=v),
        "always_solve": lambda v: LimitAwareController(robot, always_solve=v),
        "guess_active_set": lambda v: LimitAwareController(robot, guess_active_set=v),
        "in_platform": lambda v: FrameOrientationTask(in_platform=v),
        "orientation": lambda v: MobileManipulator.paper_platform_with_arm("panda", orientation=v),
    }
    for name, make in makers.items():
        with pytest.raises(InputError, match=f"{name} must be True or False, got"):
            make(value)


@pytest.mark.parametrize("value", [[["a", "0", "0"], ["0", "1", "0"], ["0", "0", "1"]],
                                   [[1, 0, 0], [0, None, 0], [0, 0, 1]]])
def test_a_rotation_of_non_numbers_is_an_input_error_naming_it(value):
    """A 3 x 3 "rotation" holding words or None is an InputError naming the argument (not a TypeError)."""
    from mm_pin.vectors import rotation_matrix

    with pytest.raises(InputError, match="^target must be a 3 x 3 rotation matrix"):
        rotation_matrix("target", value)


def test_a_rotation_given_as_integers_is_returned_as_floats():
    """An integer rotation (a quarter turn about z) is accepted and returned as a float matrix."""
    from mm_pin.vectors import rotation_matrix

    R = rotation_matrix("target", [[0, -1, 0], [1, 0, 0], [0, 0, 1]])
    assert R.dtype == np.float64 and R.tolist() == [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]


def test_a_rotation_matrix_is_accepted_to_rounding_and_anything_else_is_refused():
    """A rotation (a turn of 0.7 rad about a skew axis, and the same off by up to 1e-10) is returned as given;
    a reflection, a scaled or sheared matrix (off by 1e-6), a NaN or infinite entry, and anything not 3 x 3 (an
    identity of another size, three numbers, a stack of one rotation, a word, nothing) is an InputError naming
    the argument."""
    from mm_pin.vectors import rotation_matrix

    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    R = np.eye(3) + math.sin(0.7) * K + (1.0 - math.cos(0.7)) * K @ K  # Rodrigues
    for good in (R, R + 1e-11 * np.arange(9.0).reshape(3, 3)):
        assert np.array_equal(rotation_matrix("target", good), good)
    sheared = R.copy()
    sheared[0, 1] += 1e-6
    nan, inf = R.copy(), R.copy()
    nan[1, 1], inf[2, 0] = np.nan, np.inf
    for bad in (R @ np.diag([1.0, 1.0, -1.0]), -R, 2.0 * R, sheared, nan, inf, np.eye(2), np.eye(4), [1.0, 0.0, 0.0],
                R[None], "eye", None):
        with pytest.raises(InputError, match="^target must be a 3 x 3 rotation matrix, got"):
            rotation_matrix("target", bad)


def test_booleans_among_numbers_are_refused():
    """A bool mixed among numbers (NumPy would read ``[True, 2.0]`` as ``[1.0, 2.0]``) is not a number:
    vectors and gains holding one are refused naming the argument."""
    with pytest.raises(InputError, match="^zeta .*booleans"):
        as_vector("zeta", [True, 0.0, 1.0, 2.0], 4)
    with pytest.raises(InputError, match="^kv must be a positive number"):
        positive_gains("kv", [True, 2.0, 3.0], 3)
    with pytest.raises(InputError, match="^kv must be a positive number"):
        positive_gains("kv", [2.0, np.bool_(True), 3.0], 3)


def test_a_per_entry_message_says_what_each_entry_must_be_and_how_many():
    """``per_entry``'s message is "<name> must be <what> or <size> <many> [<unit>], got <value>", the
    rule defaulting to a positive number: what a caller that names no rule (the normal loads) shows."""
    from mm_pin.vectors import per_entry

    with pytest.raises(InputError) as caught:
        per_entry("normal_loads", [1.0, -2.0], 2, unit="N")
    assert str(caught.value) == "normal_loads must be a positive number or 2 of them [N], got [1.0, -2.0]"
    with pytest.raises(InputError, match=r"^sigma must be a standard deviation or 3 of them, got 'x'$"):
        per_entry("sigma", "x", 3, allow_zero=True, what="a standard deviation")
    assert per_entry("gain", 2, 3).tolist() == [2.0, 2.0, 2.0]


def test_robot_names_that_would_give_two_result_columns_one_name_are_refused_naming_both():
    """A robot's vector names become result columns beside ``t``, ``yd<k>`` and ``e<k>``: a name used twice (a
    coordinate and an output, an input and a coordinate) or taking one of those is an InputError naming the
    column and both of its uses; distinct names are accepted."""
    names = RobotNames.for_arm(("a1", "a2"), 3, 4)  # distinct: accepted
    assert names.coordinates[5:] == ("a1", "a2")
    for arm, column, uses in ((("y1", "a2"), "y1", ("coordinate 6", "output 1")),
                              (("a1", "x0"), "x0", ("coordinate 1", "coordinate 7")),
                              (("tau_r",), "tau_r", ("coordinate 6", "input 1")),
                              (("t",), "t", ("the time", "coordinate 6")),
                              (("e2",), "e2", ("the error of output 2", "coordinate 6")),
                              (("yd1",), "yd1", ("the reference of output 1", "coordinate 6"))):
        with pytest.raises(InputError) as info:
            RobotNames.for_arm(arm, 3, 4)
        message = str(info.value)
        assert f"result column {column!r}" in message and all(use in message for use in uses), message
    with pytest.raises(InputError, match="result column 'w1'"):
        RobotNames(("x0",), ("w1",), ("u",), ("y1",), ("w1",))
