"""Hostile input, generated: bad parameters, vectors and result files always give an MmPinError
naming the culprit (never another exception type, never a hang), and good values are accepted.

Each test has a hang guard (``signal.alarm`` after conftest's ``HANG_LIMIT_S``, minutes, for all
its examples together) and no per-example deadline: a loaded machine stretches wall time, a hang
never ends.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from mm_pin import InputError, MobileManipulator, PaperParams, ParameterError, ResultFileError
from mm_pin.control import DecouplingController
from mm_pin.disturbance import MAX_FORCE, Pulse
from mm_pin.params import PARAMETER_RANGES
from mm_pin.results import COLUMNS, metadata_path, read_csv, write_csv
from mm_pin.trajectory import Line
from mm_pin.vectors import as_vector

FAST = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

FIELDS = ("r", "b", "l1", "l2", "m1", "m2", "mc", "mw", "Ic", "Im", "Iw", "d", "xb", "yb")
POSITIVE = ("r", "b", "l1", "l2", "m1", "m2", "mc", "mw", "Ic", "Im", "Iw")
KIND = {**{f: "length" for f in ("r", "b", "l1", "l2", "d", "xb", "yb")},
        **{f: "mass" for f in ("m1", "m2", "mc", "mw")}, **{f: "inertia" for f in ("Ic", "Im", "Iw")}}


pytestmark = pytest.mark.usefixtures("hang_guard")  # every test fails past HANG_LIMIT_S (a hang)


@pytest.fixture(scope="module")
def paper() -> MobileManipulator:
    return MobileManipulator.paper()


@pytest.fixture(scope="module")
def paper_law(paper) -> DecouplingController:
    return DecouplingController(paper)


# ------------------------------------------------------------------------------------ parameters
not_numbers = st.one_of(
    st.none(), st.text(max_size=5), st.booleans(), st.just(np.bool_(True)), st.lists(st.floats(), max_size=2),
    st.dictionaries(st.text(max_size=2), st.integers(), max_size=1), st.complex_numbers(allow_nan=False),
    st.just(np.array([4.0])), st.just(b"4"),
)
non_finite = st.sampled_from([math.nan, math.inf, -math.inf, np.float64("nan"), np.float32("inf"), 10**400])


@st.composite
def bad_parameter(draw: st.DrawFn) -> tuple[str, object]:
    """A field and a value it must refuse: not a number, not finite, out of its range, or not positive."""
    field = draw(st.sampled_from(FIELDS))
    low, high, _ = PARAMETER_RANGES[KIND[field]]
    sign = -1.0 if field in ("xb", "yb") and draw(st.booleans()) else 1.0
    choices = [not_numbers, non_finite, st.floats(high * 1.001, 1e308).map(lambda x: sign * x)]
    if field in POSITIVE:
        choices += [st.floats(-1e308, 0.0), st.floats(0.0, low * 0.999, exclude_min=True),
                    st.sampled_from([0, -1, np.int64(0), np.float32(-4.0)])]
    elif field == "d":
        choices.append(st.floats(-1e3, 0.0, exclude_max=True))
    return field, draw(st.one_of(*choices))


@FAST
@given(bad_parameter())
def test_bad_parameters_are_parameter_errors_naming_the_field(case):
    """Every bad value is a ParameterError whose field is the culprit and whose message names it."""
    field, value = case
    with pytest.raises(ParameterError) as info:
        PaperParams(**{field: value})
    assert info.value.field == field and f"parameter {field}=" in str(info.value)


@FAST
@given(st.sampled_from(FIELDS), st.floats(0.5, 2.0), st.sampled_from([float, np.float64, np.float32]))
def test_good_parameters_are_accepted(field, factor, kind):
    """A Table I value scaled by 0.5 to 2, as a float or a NumPy scalar, is accepted as a float (the
    rules between fields kept: Iw <= 2 Im, Ic > mc d^2)."""
    base = PaperParams().as_dict()
    value = {"d": 0.1 * factor, "Iw": 0.01 * factor, "Im": 0.135 * factor}.get(field, base[field] * factor)
    p = PaperParams(**{field: kind(value)})
    assert isinstance(getattr(p, field), float) and getattr(p, field) == pytest.approx(value, rel=1e-6)


# ------------------------------------------------------------------------------------ vectors
finite = st.floats(-1e3, 1e3)


@st.composite
def bad_vector(draw: st.DrawFn, size: int) -> object:
    """Something that is not ``size`` finite numbers."""
    return draw(st.one_of(
        st.lists(finite, max_size=8).filter(lambda v: len(v) != size),
        st.lists(finite, min_size=size, max_size=size).flatmap(
            lambda v: st.sampled_from([math.nan, math.inf, -math.inf]).flatmap(
                lambda bad: st.integers(0, size - 1).map(lambda i: [*v[:i], bad, *v[i + 1:]]))),
        st.lists(st.lists(finite, min_size=2, max_size=2), min_size=1, max_size=4),  # nested
        st.lists(st.text(min_size=1, max_size=3), min_size=size, max_size=size),  # strings
        st.text(max_size=6), st.none(), st.dictionaries(st.text(max_size=2), finite, max_size=2),
        st.just(np.zeros((size, 1))),
    ))


@FAST
@given(bad_vector(4))
def test_bad_vectors_are_input_errors_naming_the_argument(value):
    """as_vector and the robot's validating methods refuse it with an InputError naming the argument."""
    with pytest.raises(InputError, match="^zeta "):
        as_vector("zeta", value, 4)


def _not_three_long(value: object) -> bool:
    """False for a value of 3 entries (a 3-D point, which a task line's start may be)."""
    return not (isinstance(value, (list, np.ndarray)) and np.size(value) == 3)


@FAST
@given(bad_vector(2).filter(_not_three_long))
def test_a_task_lines_bad_start_is_an_input_error_naming_it(value):
    """A task line whose start is not a 2-D (or 3-D) point of finite numbers is refused naming ``start``."""
    with pytest.raises(InputError, match="^start "):
        Line(start=value)


@FAST
@given(st.sampled_from(["zeta", "tau", "w"]), bad_vector(4))
def test_forward_dynamics_names_the_bad_argument(paper, which, value):
    q = paper.configuration_from_coordinates(paper.home)
    args = {"zeta": np.zeros(4), "tau": np.zeros(4), "w": np.zeros(4), which: value}
    with pytest.raises(InputError, match=f"^{which} "):
        paper.forward_dynamics(q, args["zeta"], args["tau"], args["w"])


@FAST
@given(st.sampled_from([("coords", 7), ("zeta", 4), ("w", 4), ("estimate", 4)]).flatmap(
    lambda arg: st.tuples(st.just(arg[0]), bad_vector(arg[1]))))
def test_the_decoupling_law_names_the_bad_argument(paper_law, bad):
    """The law (eq. 17) called with a bad state, force or estimate (not as many finite numbers as that
    argument has: 7 coordinates, 4 of the others) refuses it by its name (``w`` and ``estimate`` may be
    None: no force measured, no observer)."""
    which, value = bad
    assume(value is not None or which in ("coords", "zeta"))
    good = {"coords": paper_law.robot.home, "zeta": np.zeros(4), "w": np.zeros(4), "estimate": np.zeros(4)}
    with pytest.raises(InputError, match=f"^{which} "):
        paper_law(0.0, **{**good, which: value})


@FAST
@given(st.one_of(bad_vector(4), st.lists(st.floats(MAX_FORCE * 1.01, 1e308), min_size=4, max_size=4)))
def test_bad_forces_are_input_errors(value):
    """A disturbance force that is not 4 (or 5) finite numbers up to MAX_FORCE is an InputError naming it."""
    assume(np.size(value) != 5 if isinstance(value, (list, np.ndarray)) else True)
    with pytest.raises(InputError, match="force "):
        Pulse(value)


@FAST
@given(st.lists(finite, min_size=4, max_size=4), st.lists(st.floats(-MAX_FORCE, MAX_FORCE), min_size=4, max_size=4))
def test_good_vectors_are_accepted(zeta, force):
    assert np.array_equal(as_vector("zeta", zeta, 4), np.array(zeta, dtype=float))
    assert Pulse(force).force == tuple(force)


# ------------------------------------------------------------------------------------ result files
@pytest.fixture(scope="module")
def good_csv(tmp_path_factory) -> bytes:
    """A valid result CSV (three rows) as bytes, with its metadata beside it."""
    table = {c: np.array([0.0, 0.01, 0.02]) if c == "t" else np.linspace(-1, 1, 3) for c in COLUMNS}
    path = write_csv(tmp_path_factory.mktemp("good") / "r.csv", table, {"case": "x"})
    return path.read_bytes()


def _write(folder, data: bytes, sidecar: bytes | None = None):
    path = folder / "r.csv"
    path.write_bytes(data)
    meta = metadata_path(path)
    if sidecar is None:
        meta.unlink(missing_ok=True)
    else:
        meta.write_bytes(sidecar)
    return path


@st.composite
def bad_result(draw: st.DrawFn, good: bytes) -> tuple[bytes, bytes | None]:
    """A broken CSV (truncated mid-line, binary, wrong header) or a good CSV with a broken sidecar."""
    kind = draw(st.sampled_from(["truncated", "binary", "header", "sidecar", "list sidecar"]))
    if kind == "truncated":
        cut = draw(st.integers(1, len(good) - 2))
        assume(good[cut - 1:cut] != b"\n")
        return good[:cut], None
    if kind == "binary":
        return draw(st.binary(min_size=1, max_size=300).filter(lambda b: b"\xff" in b or b"\x80" in b)), None
    if kind == "header":
        lines = good.split(b"\n")
        names = lines[0].split(b",")
        i = draw(st.integers(0, len(names) - 1))
        names[i] = draw(st.sampled_from([b"", b"bogus", names[(i + 1) % len(names)]]))
        return b"\n".join([b",".join(names), *lines[1:]]), None
    if kind == "sidecar":
        return good, draw(st.sampled_from([b"{", b"{'a': 1}", b"\xff\xfe", b"nul", b"{\"a\": NaN"]))
    return good, json.dumps(draw(st.lists(st.integers(), max_size=3))).encode()


@FAST
@given(st.data())
def test_bad_result_files_are_result_file_errors_naming_the_file(good_csv, tmp_path, data):
    """Every broken result file is a ResultFileError whose message names the CSV or its sidecar."""
    csv_bytes, sidecar = data.draw(bad_result(good_csv))
    path = _write(tmp_path, csv_bytes, sidecar)
    with pytest.raises(ResultFileError) as info:
        read_csv(path)
    assert path.name in str(info.value) or metadata_path(path).name in str(info.value)


@FAST
@given(st.booleans(), st.booleans())
def test_good_result_files_load(good_csv, tmp_path, bom, sidecar):
    """The same file with a UTF-8 BOM, with or without its sidecar, loads to the same table."""
    path = _write(tmp_path, (b"\xef\xbb\xbf" if bom else b"") + good_csv, b'{"case": "x"}' if sidecar else None)
    table, meta = read_csv(path)
    assert np.array_equal(table["t"], [0.0, 0.01, 0.02]) and meta == ({"case": "x"} if sidecar else {})



# ------------------------------------------------------------------------------------ command line
@pytest.fixture(scope="module")
def parser():
    from mm_pin.cli import build_parser

    return build_parser()


@FAST
@given(st.text(max_size=12).filter(lambda s: not s.startswith("-")), st.sampled_from([
    ["simulate"], ["sweep", "spec.toml"]]))
def test_an_unknown_backend_is_refused_by_the_command_line_naming_the_option(parser, capsys, name, command):
    """``--backend`` other than auto, fast or reference stops the command before it runs (exit 2), naming
    ``--backend`` (not an environment variable the user never set) and the backends there are."""
    from mm_pin.kernel import BACKENDS

    assume(name not in BACKENDS)
    capsys.readouterr()
    with pytest.raises(SystemExit) as info:
        parser.parse_args([*command, "--backend", name])
    err = capsys.readouterr().err
    assert info.value.code == 2 and "--backend" in err and all(b in err for b in BACKENDS)


@FAST
@given(bad_vector(2))
def test_a_task_lines_bad_velocity_is_an_input_error_naming_it(value):
    """A task line whose velocity is not finite numbers, one per entry of its start, is refused
    naming ``velocity``."""
    with pytest.raises(InputError, match="^velocity "):
        Line(start=(0.6, 0.0), velocity=value)


def test_task_paths_given_as_lists_or_arrays_are_the_same_paths():
    """A line's start and a circle's centre given as a list or an array are the points as tuples of
    floats: the path equals the one given with tuples (and can be hashed, as a frozen value)."""
    from mm_pin.trajectory import Circle

    line = Line(start=[0.6, 0], velocity=np.array([0.5, 0.5]))
    assert line == Line(start=(0.6, 0.0), velocity=(0.5, 0.5)) and line.start == (0.6, 0.0)
    circle = Circle(centre=np.array([1.0, 0.5]), radius=0.2)
    assert circle == Circle(centre=(1.0, 0.5), radius=0.2) and circle.centre == (1.0, 0.5)
    assert len({line, Line(start=(0.6, 0.0), velocity=(0.5, 0.5))}) == 1 and hash(circle) is not None
