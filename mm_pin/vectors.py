"""Vectors and their names: validation of array arguments, and the names of a robot's vectors.

The paper's robot has fixed names (``DESIGN.md`` section 2); a general robot's are built
from its joint names (section 2b). Result columns are made from these names.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .errors import InputError

__all__ = [
    "as_vector",
    "per_entry",
    "positive_gains",
    "positive_number",
    "real_number",
    "rotation_matrix",
    "RobotNames",
    "PAPER_NAMES",
    "COORDINATE_NAMES",
    "ZETA_NAMES",
    "INPUT_NAMES",
    "DISTURBANCE_NAMES",
]

#: The paper's robot: coordinate, velocity, input and disturbance names (fixed conventions).
COORDINATE_NAMES = ("x0", "y0", "phi", "theta_r", "theta_l", "theta1", "theta2")
ZETA_NAMES = ("dtheta_r", "dtheta_l", "dtheta1", "dtheta2")
INPUT_NAMES = ("tau_r", "tau_l", "tau1", "tau2")
DISTURBANCE_NAMES = ("w1", "w2", "w3", "w4")


_kind_names = {"U": "strings", "S": "bytes", "O": "objects (None, or lists of different lengths)", "b": "booleans",
               "c": "complex numbers"}


def _mixes_in_non_numbers(value: object) -> bool:
    """Whether a list or tuple holds a bool or a string among numbers (NumPy would make ``[True, 2]``
    an array of integers and ``[True, 0.5]`` one of floats)."""
    if isinstance(value, (list, tuple)):
        return any(isinstance(v, (bool, np.bool_, str, bytes)) or _mixes_in_non_numbers(v) for v in value)
    return False


def as_vector(name: str, value: object, size: int) -> np.ndarray:
    """``value`` as a finite float vector of length ``size``, or :class:`InputError` naming it
    (numbers only: strings, even of digits, booleans and ragged nestings are refused)."""
    try:
        raw = np.asarray(value)
        if raw.dtype.kind not in "iuf":
            raise TypeError(f"its entries are {_kind_names.get(raw.dtype.kind, str(raw.dtype))}, not numbers")
        if _mixes_in_non_numbers(value):
            raise TypeError("it mixes booleans or strings with numbers")
        arr = raw.astype(float, copy=False)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a numeric vector of length {size}: {exc}") from exc
    if arr.shape != (size,):
        raise InputError(f"{name} must have shape ({size},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} contains NaN or infinite values: {arr}")
    return arr


@dataclass(frozen=True)
class RobotNames:
    """Names of a robot's vectors, in order; result columns are built from them.

    Attributes:
        coordinates: ``x0, y0, phi, theta_r, theta_l`` and one per arm joint.
        zeta: ``dtheta_r, dtheta_l`` and one per arm joint.
        inputs: ``tau_r, tau_l`` and one per arm joint.
        outputs: ``y1 ... ym``.
        disturbance: ``w1 ... wk`` (``k = 4`` for a planar arm, 5 for a spatial one).
    """

    coordinates: tuple[str, ...]
    zeta: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    disturbance: tuple[str, ...]

    def __post_init__(self) -> None:
        """Each name is a result column of its own (:meth:`column_uses`): a name used twice would make
        one column overwrite the other in a result's table and files.

        Raises:
            InputError: a name used twice, naming the column and both of its uses.
        """
        uses: dict[str, str] = {}
        for name, use in self.column_uses():
            if name in uses:
                raise InputError(f"result column {name!r} would be both {uses[name]} and {use}: each name of "
                                 "a robot's vectors must be a column of its own")
            uses[name] = use

    def column_uses(self) -> tuple[tuple[str, str], ...]:
        """The result table's columns in order, each with what it holds: ``t``, the coordinates, ``zeta``,
        the outputs, their references ``yd<k>`` and errors ``e<k>``, the inputs, the disturbance."""
        m = len(self.outputs)

        def of(names: Sequence[str], what: str) -> list[tuple[str, str]]:
            return [(name, f"{what} {k}") for k, name in enumerate(names, start=1)]

        return (("t", "the time"), *of(self.coordinates, "coordinate"), *of(self.zeta, "velocity"),
                *of(self.outputs, "output"), *((f"yd{k}", f"the reference of output {k}") for k in range(1, m + 1)),
                *((f"e{k}", f"the error of output {k}") for k in range(1, m + 1)), *of(self.inputs, "input"),
                *of(self.disturbance, "disturbance"))

    @classmethod
    def for_arm(cls, arm: Sequence[str], n_outputs: int, n_disturbance: int) -> RobotNames:
        """Names for an arm whose joint coordinates are called ``arm``."""
        return cls(
            coordinates=("x0", "y0", "phi", "theta_r", "theta_l", *arm),
            zeta=("dtheta_r", "dtheta_l", *(f"d{a}" for a in arm)),
            inputs=("tau_r", "tau_l", *(f"tau_{a}" for a in arm)),
            outputs=tuple(f"y{k + 1}" for k in range(n_outputs)),
            disturbance=tuple(f"w{k + 1}" for k in range(n_disturbance)),
        )

    def as_dict(self) -> dict[str, list[str]]:
        """The names as plain lists (for JSON metadata)."""
        return {k: list(getattr(self, k)) for k in ("coordinates", "zeta", "inputs", "outputs", "disturbance")}

    @classmethod
    def from_dict(cls, data: Mapping[str, Sequence[str]]) -> RobotNames:
        """The inverse of :meth:`as_dict`."""
        return cls(**{k: tuple(str(x) for x in data[k])
                      for k in ("coordinates", "zeta", "inputs", "outputs", "disturbance")})


#: The paper's robot's names (its result files keep exactly these columns).
PAPER_NAMES = RobotNames(COORDINATE_NAMES, ZETA_NAMES, INPUT_NAMES, ("y1", "y2", "y3", "y4"), DISTURBANCE_NAMES)


def per_entry(name: str, value: object, size: int, *, allow_zero: bool = False, allow_inf: bool = False,
              what: str = "a positive number", many: str = "of them", unit: str = "") -> np.ndarray:
    """``value`` (one number for all, or ``size`` numbers) as ``size`` numbers > 0 (>= 0 with
    ``allow_zero``; ``inf`` allowed with ``allow_inf``), or :class:`InputError` naming it and
    saying what each entry must be (``"<what> or <size> <many> [<unit>]"``)."""
    try:
        raw = np.asarray(value)
        numbers = raw.dtype.kind in "iuf" and not _mixes_in_non_numbers(value)  # no bool, no string
        arr = raw.astype(float) if numbers else np.array([np.nan])
    except (TypeError, ValueError):
        arr = np.array([np.nan])
    if arr.ndim == 0:
        arr = np.full(size, float(arr))
    finite = ~np.isnan(arr) if allow_inf else np.isfinite(arr)
    low = arr >= 0 if allow_zero else arr > 0
    if arr.shape != (size,) or not np.all(finite) or not np.all(low):
        raise InputError(f"{name} must be {what} or {size} {many}{f' [{unit}]' if unit else ''}, got {value!r}")
    return arr


def positive_gains(name: str, value: object, size: int) -> np.ndarray:
    """``value`` (a number, or ``size`` numbers) as ``size`` finite positive gains, or
    :class:`InputError` naming it."""
    return per_entry(name, value, size, what="a positive number", many="positive numbers")


def real_number(value: object) -> float:
    """``value`` as a float when it is a real number (Python's or NumPy's), else NaN: a bool, a string
    (even of digits), bytes or ``None`` is not a number here."""
    if isinstance(value, (bool, np.bool_, str, bytes)):
        return math.nan
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError, OverflowError):
        return math.nan


def flag(name: str, value: object) -> bool:
    """``value`` when it is a bool (Python's or NumPy's), else :class:`InputError` naming it: a string
    (``"false"`` would count as true), a number or ``None`` is not a flag here."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise InputError(f"{name} must be True or False, got {value!r}")


def positive_number(name: str, value: object, unit: str = "", error: type[Exception] = InputError, *,
                    above: float = 0.0, allow_inf: bool = False) -> float:
    """``value`` as one number > ``above`` (finite unless ``allow_inf``), or ``error``
    (:class:`InputError`) naming it, with its ``unit``."""
    number = real_number(value)
    if not (number > above and (allow_inf or math.isfinite(number))):
        kind = "a number" if allow_inf else "a finite number"
        bound = f"{above:g}{f' [{unit}]' if unit else ''}"
        raise error(f"{name} must be {kind} > {bound}{' (inf for no limit)' if allow_inf else ''}, got {value!r}")
    return number


def rotation_matrix(name: str, value: object) -> np.ndarray:
    """``value`` as a 3 x 3 rotation matrix (finite, orthonormal to 1e-9, determinant +1), or
    :class:`InputError` naming it."""
    try:
        R = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        R = np.full(1, np.nan)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)) or not np.allclose(R.T @ R, np.eye(3), atol=1e-9) \
            or np.linalg.det(R) <= 0:
        raise InputError(f"{name} must be a 3 x 3 rotation matrix, got {value!r}")
    return R
