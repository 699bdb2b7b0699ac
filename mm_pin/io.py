"""Atomic file writing (a result is either written whole or not at all), and reading text files
with one clear error for a file that cannot be read or is not UTF-8."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["atomic_write_text", "atomic_write", "json_text", "json_safe", "read_text"]


def atomic_write(path: Path, write: Callable[[Path], Any]) -> Path:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then rename it onto ``path``.

    A failure leaves any earlier ``path`` untouched and removes the temporary file; an ``OSError``
    (a full disk) becomes a :class:`~mm_pin.errors.FileWriteError` naming ``path``.
    """
    from .errors import FileWriteError

    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        os.close(fd)
    except FileWriteError:
        raise
    except OSError as exc:
        raise FileWriteError(path, exc) from exc
    tmp = Path(tmp_name)
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; results are ordinary files
        os.replace(tmp, path)
    except FileWriteError:
        tmp.unlink(missing_ok=True)
        raise
    except OSError as exc:  # a full disk, a folder gone: one line naming the file (also an OSError)
        tmp.unlink(missing_ok=True)
        raise FileWriteError(path, exc) from exc
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def read_text(path: Path, what: str, error: type[Exception], *, encoding: str = "utf-8",
              newline: str | None = None) -> str:
    """The text of ``path``, or ``error`` naming ``what`` and the file: ``cannot read <what> <path>:
    <reason>`` or ``<what> <path> is not UTF-8 text (byte <n>: <reason>)``. ``newline`` as for
    :func:`open` (``None``: universal newlines, ``""``: the text as it is)."""
    try:
        with open(path, encoding=encoding, newline=newline) as fh:
            return fh.read()
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise error(f"{what} {path} is not UTF-8 text (byte {exc.start}: {exc.reason})") from exc


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (UTF-8)."""
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def json_safe(value: Any) -> Any:
    """``value`` with every NaN or infinite float (also in NumPy scalars and arrays) replaced by
    ``None``: strict JSON has no NaN (``null`` there means "not a number" or "not reached")."""
    import math

    import numpy as np

    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def json_text(value: Any, **options: Any) -> str:
    """Strict JSON text of ``value`` (see :func:`json_safe`), with a final newline."""
    import json

    return json.dumps(json_safe(value), allow_nan=False, **options) + "\n"
