"""The disturbances and the user trajectories at many times at once (``samples``, which a sampled
controller reads), and the sum of disturbances: the values are written out by hand."""

import numpy as np
import pytest

from mm_pin.disturbance import Disturbance, FunctionDisturbance, NoDisturbance, Pulse, Step, Sum
from mm_pin.trajectory import FunctionTrajectory

TIMES = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 2.5])


def test_a_step_is_on_strictly_after_its_time_at_one_time_and_at_many():
    step = Step(force=(50.0, 0.0, 0.0, 20.0), start=1.0)
    on = [50.0, 0.0, 0.0, 20.0]
    want = np.array([[0.0] * 4, [0.0] * 4, [0.0] * 4, on, on, on])
    assert np.array_equal(step.samples(TIMES), want)
    assert np.array_equal(np.array([step(float(t)) for t in TIMES]), want)
    assert step.breakpoints == (1.0,)


def test_a_sum_adds_its_parts_at_one_time_and_at_many():
    """Simulation I's pulse (100 N on 1 < t < 2) plus a step at 1 s: each sample by hand."""
    total = Pulse() + Step(force=(50.0, 0.0, 0.0, 20.0), start=1.0) + NoDisturbance()
    assert isinstance(total, Sum) and len(total.parts) == 2  # (pulse + step) + nothing: a sum of a sum
    want = np.array([[0.0] * 4, [0.0] * 4, [0.0] * 4, [150.0, 100.0, 100.0, 120.0], [50.0, 0.0, 0.0, 20.0],
                     [50.0, 0.0, 0.0, 20.0]])
    assert np.array_equal(total.samples(TIMES), want)
    assert np.array_equal(np.array([total(float(t)) for t in TIMES]), want)
    assert total.breakpoints == (1.0, 2.0)
    # adding the parts changes none of them: the same sum a second time
    assert np.array_equal(total(1.5), want[3]) and np.array_equal(total.samples(TIMES), want)


def test_a_sum_given_a_list_holds_its_own_tuple_of_the_parts():
    """A Sum made from a list keeps its own copy as a tuple: it equals (and hashes as) the Sum of the same
    parts given as a tuple, and emptying or extending the caller's list afterwards changes neither its
    parts nor its force."""
    step, pulse = Step(force=(50.0, 0.0, 0.0, 20.0), start=1.0), Pulse()
    given = [step, pulse]
    total = Sum(given)
    assert isinstance(total.parts, tuple) and total == Sum((step, pulse))
    assert hash(total) == hash(Sum((step, pulse)))
    given.append(Step(start=0.0))
    given.clear()
    assert total.parts == (step, pulse)
    assert np.array_equal(total(1.5), [150.0, 100.0, 100.0, 120.0])


@pytest.mark.parametrize("parts", [(Pulse(), 3.0), [None], Pulse(), "pulse"])
def test_a_sum_of_anything_but_a_sequence_of_disturbances_is_refused(parts):
    """One part that is not a disturbance among good ones, or parts not given as a sequence (a lone
    disturbance, a string), is an InputError showing what was given."""
    from mm_pin import InputError

    with pytest.raises(InputError, match="^Sum needs one or more disturbances, got "):
        Sum(parts)


def test_a_function_disturbance_and_its_description():
    ramp = FunctionDisturbance(lambda t: (t, 0.0, -t, 2.0 * t))
    assert np.array_equal(ramp.samples(TIMES[:3]), [[0.0, 0.0, 0.0, 0.0], [0.5, 0.0, -0.5, 1.0], [1.0, 0.0, -1.0, 2.0]])
    step = Step(start=0.5)
    assert Disturbance.describe(step) == repr(step) and "start=0.5" in step.describe()


def test_a_function_trajectory_samples_its_function_row_by_row():
    curve = FunctionTrajectory(lambda t: ((0.6 + t, 0.1 * t * t), (1.0, 0.2 * t), (0.0, 0.2)))
    got = curve.samples(np.array([0.0, 1.0, 2.0]))
    assert np.array_equal(got, [[0.6, 0.0, 1.0, 0.0, 0.0, 0.2], [1.6, 0.1, 1.0, 0.2, 0.0, 0.2],
                                [2.6, 0.4, 1.0, 0.4, 0.0, 0.2]])
    with pytest.raises(Exception, match="must return \\(p, v, a\\)"):
        FunctionTrajectory(lambda t: (1.0, 2.0)).samples(np.array([0.0]))


def test_a_sinusoids_bad_offset_and_frequency_are_named_with_their_units():
    """A bad offset is an InputError naming ``offset`` (not the amplitude or a generic force); a bad
    frequency names ``frequency`` and its unit, Hz."""
    from mm_pin import InputError
    from mm_pin.disturbance import Sinusoid

    with pytest.raises(InputError, match=r"^offset \[Fv_x, Fv_y, Fr_x, Fr_y\(, Fr_z\)\] \(N\)"):
        Sinusoid(offset=(1.0, float("nan"), 0.0, 0.0))
    with pytest.raises(InputError, match=r"^frequency must be a finite number \[Hz\], got inf$"):
        Sinusoid(frequency=float("inf"))


def test_a_sinusoids_offset_is_kept_and_tells_sinusoids_apart():
    """The offset given reads back as its constant [N], the default is zero, and two sinusoids that
    differ only in their offset are different disturbances (in comparison and in reports)."""
    from mm_pin.disturbance import Sinusoid

    shifted = Sinusoid((20.0, 20.0, 10.0, 10.0), offset=[5, 0, 0, -1])
    plain = Sinusoid((20.0, 20.0, 10.0, 10.0))
    assert shifted.offset == (5.0, 0.0, 0.0, -1.0) and plain.offset == (0.0, 0.0, 0.0, 0.0)
    assert shifted != plain and shifted.describe() != plain.describe()
    assert np.array_equal(shifted(0.0), [5.0, 0.0, 0.0, -1.0])


def test_a_disturbance_given_numpy_values_reads_back_as_plain_numbers():
    """Forces given as arrays of integers and times as numpy scalars are kept as tuples of floats and
    floats: the disturbance equals, hashes and is described like the one given plain numbers (its
    description goes into reports and manifests, where NumPy 2 wrote ``np.float64(50.0)``)."""
    from mm_pin.disturbance import Pulse, Sinusoid, Step

    pairs = [
        (Pulse(np.array([100, 0, 0, 0]), start=np.int64(1), stop=np.float32(2.0)),
         Pulse((100.0, 0.0, 0.0, 0.0), 1.0, 2.0)),
        (Step(np.array([50, 0, 0, 20]), start=np.int64(1)), Step((50.0, 0.0, 0.0, 20.0), start=1.0)),
        (Sinusoid(np.array([20, 20, 10, 10]), frequency=np.int64(2), phase=np.float32(0.5),
                  offset=np.array([5, 0, 0, -1])),
         Sinusoid((20.0, 20.0, 10.0, 10.0), frequency=2.0, phase=0.5, offset=(5.0, 0.0, 0.0, -1.0))),
    ]
    for given, plain in pairs:
        assert given == plain and hash(given) == hash(plain) and given.describe() == plain.describe(), given.describe()
        assert "np." not in given.describe() and "array" not in given.describe(), given.describe()
        for name, value in vars(given).items():
            if not name.startswith("_"):
                numbers = value if isinstance(value, tuple) else (value,)
                assert all(type(x) is float for x in numbers), (type(given).__name__, name, value)


@pytest.mark.parametrize(("cls", "field"), [
    (Pulse, "force"), (Pulse, "start"), (Pulse, "stop"), (Step, "force"), (Step, "start"),
    ("Sinusoid", "amplitude"), ("Sinusoid", "frequency"), ("Sinusoid", "phase"), ("Sinusoid", "offset"),
    ("Circle", "centre"), ("Circle", "radius"), ("Circle", "angular_velocity"), ("Circle", "phase"),
    ("Line", "start"), ("Line", "velocity"),
])
def test_each_field_of_a_disturbance_or_task_given_nan_is_an_input_error_naming_that_field(cls, field):
    """A NaN in any one field of a disturbance or a trajectory (a number or every entry of a vector)
    is refused by an InputError whose message names that field as the user wrote it."""
    import dataclasses

    from mm_pin import InputError, disturbance, trajectory

    if isinstance(cls, str):
        cls = getattr(disturbance, cls, None) or getattr(trajectory, cls)
    default = next(f.default for f in dataclasses.fields(cls) if f.name == field)
    bad = float("nan") if default is None or np.ndim(default) == 0 else tuple(float("nan") for _ in default)
    if default is None:  # the sinusoid's offset defaults to the amplitude's size
        bad = (float("nan"),) * 4
    with pytest.raises(InputError, match=rf"(^|[ (]){field}\b") as caught:
        cls(**{field: bad})
    assert "nan" in str(caught.value)


@pytest.mark.parametrize("scale", [1.0, 1e3])
def test_the_derivative_check_is_relative_to_the_size_of_the_motion(scale):
    """``check_derivatives`` measures the mismatch relative to the derivative's size: a correct
    trajectory of 1 m or 1 km both pass far below 1e-6, and a velocity 1 % too large reads about
    1 % at either scale (between 0.4 % and 1.1 %: the relative measure divides by 1 + |v|)."""
    def circle(t: float, gain: float = 1.0):
        p = scale * np.array([np.cos(t), np.sin(t)])
        v = gain * scale * np.array([-np.sin(t), np.cos(t)])
        return p, v, -p
    times = np.linspace(0.1, 3.0, 7)
    assert FunctionTrajectory(circle).check_derivatives(times) < 1e-6
    off = FunctionTrajectory(lambda t: circle(t, 1.01)).check_derivatives(times)
    assert 0.004 < off < 0.011


def test_a_function_trajectory_is_always_called_with_a_float_time():
    """``FunctionTrajectory`` promises its function ``f(float)``: ``check_derivatives`` and ``samples`` given
    integer times still call it with floats (an integer ``t`` would break a user's ``(1 + t) ** -1``, numpy
    refusing integers to negative powers), and the check of ``p = 1 / (1 + t)`` is then exact to 1e-6."""
    seen = []

    def decay(t):
        seen.append(t)
        return (((1.0 + t) ** -1, 0.0), (-((1.0 + t) ** -2), 0.0), (2.0 * (1.0 + t) ** -3, 0.0))

    trajectory = FunctionTrajectory(decay)
    assert trajectory.check_derivatives(np.array([0, 1, 2])) < 1e-6
    assert trajectory.samples(np.array([0, 1, 2])).shape == (3, 6)
    assert seen and all(isinstance(t, float) for t in seen), {type(t) for t in seen}
