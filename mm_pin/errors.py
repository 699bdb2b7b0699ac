"""The package's exception hierarchy.

Every error raised on purpose by :mod:`mm_pin` derives from :class:`MmPinError`, so a
caller can catch the whole family at once. Errors that carry data (the offending name,
the valid names, the condition number of a singular matrix, the state where it
happened) keep it in attributes as well as in the message.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np

__all__ = [
    "MmPinError",
    "ParameterError",
    "InputError",
    "UrdfError",
    "InertiaError",
    "PackageNotFound",
    "NameNotFound",
    "SingularityError",
    "ResultFileError",
    "MissingDependency",
    "FileWriteError",
]


class MmPinError(Exception):
    """Root of every error that mm_pin raises on purpose."""


class ParameterError(MmPinError, ValueError):
    """A physical parameter is invalid (not finite, out of its allowed range).

    Attributes:
        field: Name of the parameter.
        value: The rejected value.
        rule: The rule it breaks, in words.
    """

    def __init__(self, field: str, value: object, rule: str) -> None:
        self.field = field
        self.value = value
        self.rule = rule
        super().__init__(f"parameter {field}={value!r} is invalid: {rule}")


class InputError(MmPinError, ValueError):
    """An array argument has the wrong shape or holds NaN or infinite values."""


class UrdfError(MmPinError):
    """A robot description cannot be used: unreadable, incomplete or not of the expected kind."""


class InertiaError(UrdfError):
    """A link's mass or inertia tensor is not physical.

    Attributes:
        link: Name of the (first) offending link.
        links: Names of every offending link, in document order.
    """

    def __init__(self, link: str, message: str, links: Iterable[str] | None = None) -> None:
        self.link = link
        self.links = tuple(links) if links is not None else (link,)
        super().__init__(f"link {link!r}: {message}")


class PackageNotFound(UrdfError):
    """A ROS package named by ``$(find pkg)`` or ``package://pkg/...`` is nowhere to be found.

    Attributes:
        name: The package.
        looked: Where it was looked for, in words.
        needed_by: What named it (``$(find pkg) in robot.urdf.xacro``), or ``""``.
        available: The packages that were found.
    """

    def __init__(self, name: str, looked: str, needed_by: str = "", available: Iterable[str] = ()) -> None:
        self.name = name
        self.looked = looked
        self.needed_by = needed_by
        self.available = tuple(available)
        found = f"; packages found: {', '.join(self.available)}" if self.available else ""
        super().__init__(f"ROS package {name!r} not found{f' (needed by {needed_by})' if needed_by else ''}: "
                         f"looked for package.xml in {looked}{found}; give the folder holding it with "
                         "--package-dir (package_dirs=)")


class NameNotFound(MmPinError, KeyError):
    """A joint, link or frame name does not exist; the message lists the names that do.

    Attributes:
        kind: ``"joint"``, ``"frame"`` or ``"link"``.
        name: The name asked for.
        available: The names that exist.
    """

    def __init__(self, kind: str, name: str, available: Iterable[str]) -> None:
        self.kind = kind
        self.name = name
        self.available = tuple(available)
        super().__init__(name)

    def __str__(self) -> str:
        names = ", ".join(repr(n) for n in self.available)
        return f"{self.kind} {self.name!r} not found; available: {names}"


class SingularityError(MmPinError):
    """The decoupling matrix ``Phi`` is (numerically) singular.

    Attributes:
        t: Time [s] at which it happened (``nan`` outside a simulation).
        state: The state ``[coordinates, zeta]`` (the paper's robot:
            ``[x0, y0, phi, theta_r, theta_l, theta1, theta2, zeta...]``).
        condition_number: Condition number of ``Phi`` at that state.
        limit: The largest condition number the controller accepts.
    """

    def __init__(self, t: float, state: np.ndarray, condition_number: float, limit: float) -> None:
        self.t = float(t)
        self.state = np.array(state, dtype=float, copy=True)
        self.condition_number = float(condition_number)
        self.limit = float(limit)
        where = f" at t={self.t:.6g} s" if np.isfinite(self.t) else ""
        message = (f"decoupling matrix Phi is singular{where}: condition number "
                   f"{self.condition_number:.3e} exceeds {self.limit:.1e}")
        if self.state.size == 11:  # the paper's robot, whose arm is singular at theta2 = 0
            message += f" (theta2={self.state[6]:.6g} rad)"
        super().__init__(message)


class ResultFileError(MmPinError):
    """A saved result file is missing, truncated or has the wrong columns."""


class MissingDependency(MmPinError, ImportError):
    """An optional package needed for this feature is not installed (the message says how to)."""


class FileWriteError(MmPinError, OSError):
    """A file could not be written (a full disk, a folder that went away): one line naming the file
    and the reason. It is also an ``OSError`` with the original ``errno`` and ``strerror``; the
    written file is either whole or absent, and an earlier file of that name is left untouched.

    Attributes:
        path: The file that was being written.
    """

    def __init__(self, path: Path, exc: OSError) -> None:
        super().__init__(exc.errno, exc.strerror or str(exc))
        self.path = Path(path)
        self.filename = str(path)

    def __str__(self) -> str:
        return (f"cannot write {self.path}: {self.strerror}; nothing of it was written (an earlier {self.path.name} "
                "is untouched)")


def cannot_write(what: str, path: Path, exc: OSError) -> InputError:
    """The :class:`InputError` for ``what`` (``"the URDF"``) that cannot be written to ``path``
    because of ``exc``, naming the file, or the part of its path that is a file, not a folder."""
    path = Path(path)
    if path.is_dir():
        return InputError(f"cannot write {what} to {path}: it is a folder; name a file")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                return InputError(f"cannot write {what} to {path}: {parent} is a file, not a folder")
            break
    return InputError(f"cannot write {what} to {path}: {exc.strerror or exc}")
