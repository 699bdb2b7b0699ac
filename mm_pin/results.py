"""The tabular result format: fixed column names, CSV and NPZ files, strict reading.

A result table has one row per sample time. The paper's robot has the columns of
:data:`COLUMNS` (names fixed by the project's conventions); a general robot's columns are
named from its joints (:func:`columns_for`) and listed in the metadata under
``"columns"``. Angles are accumulated, never wrapped. CSV files are plain comma-separated
text with a header row, loadable with ``pandas.read_csv``; the metadata is a JSON file
beside each, written after the data (so it never describes data that is not there).
"""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .errors import InputError, ResultFileError
from .io import atomic_write, json_text, read_text
from .vectors import PAPER_NAMES, RobotNames

__all__ = ["COLUMNS", "columns_for", "names_of", "metadata_path", "write_csv", "read_csv", "write_npz", "read_npz",
           "read_result", "check_recorded_outputs", "check_manifest", "OUTPUT_TOLERANCE", "OUTPUT_CHECK_ROWS"]

COLUMNS: tuple[str, ...] = (
    "t", "x0", "y0", "phi", "theta_r", "theta_l", "theta1", "theta2",
    "dtheta_r", "dtheta_l", "dtheta1", "dtheta2",
    "y1", "y2", "y3", "y4", "yd1", "yd2", "yd3", "yd4", "e1", "e2", "e3", "e4",
    "tau_r", "tau_l", "tau1", "tau2", "w1", "w2", "w3", "w4",
)  # fmt: skip


def columns_for(names: RobotNames) -> tuple[str, ...]:
    """The table columns of a robot with these vector names (:data:`COLUMNS` for the paper's)."""
    return tuple(column for column, _ in names.column_uses())


def names_of(metadata: dict) -> RobotNames:
    """The vector names recorded in a result's metadata (the paper's robot's when absent)."""
    names = metadata.get("names")
    if names is None:
        return PAPER_NAMES
    try:
        return RobotNames.from_dict(names)
    except (KeyError, TypeError, AttributeError, InputError) as exc:
        raise ResultFileError(f"the result's metadata has malformed 'names': {exc}") from exc


def _expected_columns(metadata: dict, origin: str) -> tuple[str, ...]:
    cols = metadata.get("columns")
    if cols is None:
        return COLUMNS
    if not (isinstance(cols, list) and cols and all(isinstance(c, str) for c in cols)):
        raise ResultFileError(f"{origin}: the metadata's 'columns' must be a list of names")
    return tuple(cols)


def _check_table(table: dict[str, np.ndarray], origin: str, columns: Sequence[str] = COLUMNS) -> dict[str, np.ndarray]:
    missing = [c for c in columns if c not in table]
    if missing:
        raise ResultFileError(f"{origin}: missing columns {missing}; expected {list(columns)}")
    n = {len(np.atleast_1d(table[c])) for c in columns}
    if len(n) != 1:
        raise ResultFileError(f"{origin}: columns have different lengths {sorted(n)}")
    out = {c: np.asarray(table[c], dtype=float).reshape(-1) for c in columns}
    if out["t"].size == 0:
        raise ResultFileError(f"{origin}: the table has no rows")
    if np.any(np.diff(out["t"]) <= 0):
        raise ResultFileError(f"{origin}: column 't' is not strictly increasing")
    return out


def metadata_path(path: str | Path) -> Path:
    """The JSON file beside a result CSV that holds its metadata (``run.csv`` -> ``run.json``)."""
    return Path(path).with_suffix(".json")


def write_csv(path: str | Path, table: dict[str, np.ndarray], metadata: dict | None = None,
              columns: Sequence[str] = COLUMNS) -> Path:
    """Write ``table`` (the given ``columns``, default :data:`COLUMNS`) to ``path`` atomically as a plain CSV.

    The file is a header row and numbers only, so ``pandas.read_csv(path)`` reads it as it
    is. ``metadata`` (JSON-serialisable: status, parameters, options) goes beside it into
    :func:`metadata_path`, written atomically after the data; columns other than
    :data:`COLUMNS` are listed in it under ``"columns"``.
    """
    columns = tuple(columns)
    table = _check_table(table, str(path), columns)
    data = np.column_stack([table[c] for c in columns])
    buf = io.StringIO()
    buf.write(",".join(columns) + "\n")
    np.savetxt(buf, data, delimiter=",", fmt="%.17g")
    text = buf.getvalue()
    written = atomic_write(Path(path), lambda tmp: tmp.write_text(text, encoding="utf-8"))
    if metadata is not None or columns != COLUMNS:
        meta = dict(metadata or {})
        if columns != COLUMNS:
            meta["columns"] = list(columns)
        meta_text = json_text(meta, indent=1, sort_keys=True)
        atomic_write(metadata_path(path), lambda tmp: tmp.write_text(meta_text, encoding="utf-8"))
    return written


def read_csv(path: str | Path) -> tuple[dict[str, np.ndarray], dict]:
    """Read a result CSV; returns ``(table, metadata)``.

    The metadata comes from :func:`metadata_path` if that file exists (else it is empty);
    a leading ``#`` comment line in the CSV is skipped.

    Raises:
        ResultFileError: the file is missing, empty, truncated (a short or non-numeric
            row), has wrong or missing columns, or its times do not increase.
    """
    path = Path(path)
    text = read_text(path, "result file", ResultFileError, encoding="utf-8-sig")  # a BOM (as spreadsheets save) is fine
    if text and not text.endswith("\n"):
        raise ResultFileError(f"{path}: the last line is incomplete (truncated file?)")
    lines = text.splitlines()
    if lines and lines[0].startswith("#"):
        lines = lines[1:]
    metadata: dict = {}
    meta_file = metadata_path(path)
    if meta_file.is_file():
        try:
            metadata = json.loads(meta_file.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ResultFileError(f"{meta_file}: the result's metadata is not readable JSON ({exc})") from exc
    if not lines:
        raise ResultFileError(f"{path}: the file is empty")
    header = [h.strip() for h in lines[0].split(",")]
    if len(set(header)) != len(header):
        raise ResultFileError(f"{path}: duplicate column names in the header")
    rows = [ln for ln in lines[1:] if ln.strip()]
    values = np.empty((len(rows), len(header)))
    for i, row in enumerate(rows):
        cells = row.split(",")
        if len(cells) != len(header):
            raise ResultFileError(
                f"{path}: row {i + 2} has {len(cells)} values, the header has {len(header)} (truncated file?)"
            )
        try:
            values[i] = [float(c) for c in cells]
        except ValueError as exc:
            raise ResultFileError(f"{path}: row {i + 2} is not numeric ({exc})") from exc
    table = {name: values[:, k] for k, name in enumerate(header)}
    if not isinstance(metadata, dict):
        raise ResultFileError(f"{meta_file}: the result's metadata must be a JSON object")
    return _check_table(table, str(path), _expected_columns(metadata, str(path))), metadata


def write_npz(
    path: str | Path, table: dict[str, np.ndarray], metadata: dict | None = None, extra: dict | None = None,
    columns: Sequence[str] = COLUMNS,
) -> Path:
    """Write ``table`` (and ``extra`` arrays, stored as ``extra_<name>``) to ``path``
    atomically as a compressed NPZ; metadata as JSON text."""
    columns = tuple(columns)
    table = _check_table(table, str(path), columns)
    metadata = dict(metadata or {})
    if columns != COLUMNS:
        metadata["columns"] = list(columns)
    stored = {f"extra_{k}": np.asarray(v) for k, v in (extra or {}).items()}
    taken = [c for c in columns if c == "metadata" or c in stored]
    if taken:  # the entry would overwrite the column: a file read_npz refuses
        raise ResultFileError(f"{path}: columns {taken} have the names of the NPZ's own entries (metadata, "
                              "extra_<name>), which would overwrite them; write a CSV instead")
    arrays = {**table, **stored}

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            arrays["metadata"] = np.array(json_text(metadata))
            np.savez_compressed(fh, **arrays)  # type: ignore[arg-type]

    return atomic_write(Path(path), write)


def read_npz(path: str | Path) -> tuple[dict[str, np.ndarray], dict]:
    """Read a result NPZ; returns ``(table, metadata)``; errors as :func:`read_csv`."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as npz:
            table = {k: npz[k] for k in npz.files if k != "metadata"}
            metadata = json.loads(str(npz["metadata"])) if "metadata" in npz.files else {}
    except FileNotFoundError as exc:
        raise ResultFileError(f"cannot read result file {path}: no such file") from exc
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ResultFileError(f"{path}: not a readable NPZ result, truncated? ({exc})") from exc
    if not isinstance(metadata, dict):
        raise ResultFileError(f"{path}: the result's metadata must be a JSON object")
    return _check_table(table, str(path), _expected_columns(metadata, str(path))), metadata


def read_result(path: str | Path) -> tuple[dict[str, np.ndarray], dict]:
    """Read a result file: NPZ if its name ends in ``.npz``, else CSV; ``(table, metadata)``."""
    path = Path(path)
    return read_npz(path) if path.suffix.lower() == ".npz" else read_csv(path)


#: The largest difference [m or rad] accepted between a result's recorded outputs ``y`` and the
#: outputs computed again from its recorded coordinates. Both come from the same coordinates through
#: the same kinematics and agree to rounding (about 1e-12 m); a swapped or edited coordinate column
#: moves them by centimetres.
OUTPUT_TOLERANCE = 1e-6

#: The rows of a result at which :func:`check_recorded_outputs` computes the outputs again (evenly
#: spread, first and last included): a check of bounded cost for a result of any length.
OUTPUT_CHECK_ROWS = 200


def check_recorded_outputs(robot: object, table: dict[str, np.ndarray], origin: str,
                           tolerance: float = OUTPUT_TOLERANCE) -> None:
    """Check that a result's coordinates give its recorded outputs ``y``: the outputs are computed
    again from the coordinates with ``robot``'s model at :data:`OUTPUT_CHECK_ROWS` rows and compared
    with the columns ``y1 ... ym``, where those are finite.

    Raises:
        ResultFileError: naming the file, the output, the time and both values, when they differ by
            more than ``tolerance`` (a swapped or edited coordinate column, or another robot's file).
    """
    names = robot.names  # type: ignore[attr-defined]
    columns = [c for c in names.outputs if c in table]
    if not columns or any(c not in table for c in names.coordinates):
        return
    t = np.asarray(table["t"], dtype=float)
    rows = np.unique(np.linspace(0, t.size - 1, min(t.size, OUTPUT_CHECK_ROWS)).round().astype(int))
    coords = np.column_stack([np.asarray(table[c], dtype=float) for c in names.coordinates])
    recorded = np.column_stack([np.asarray(table[c], dtype=float) for c in columns])
    zeta = np.zeros(robot.nzeta)  # type: ignore[attr-defined]
    work = robot.create_workspace()  # type: ignore[attr-defined]
    for i in rows:
        if not (np.all(np.isfinite(coords[i])) and np.all(np.isfinite(recorded[i]))):
            continue
        y = work.terms(coords[i], zeta)[1].y
        gap = np.abs(y[: len(columns)] - recorded[i])
        k = int(np.argmax(gap))
        if gap[k] > tolerance:
            raise ResultFileError(
                f"{origin}: its coordinates do not give its recorded outputs: at t={t[i]:.6g} s {columns[k]} is "
                f"{recorded[i, k]:.6g} recorded but {y[k]:.6g} from its coordinates (by {gap[k]:.3g}, more than "
                f"{tolerance:g}, OUTPUT_TOLERANCE); a coordinate column was swapped or edited, or the file belongs "
                "to another robot"
            )


def check_manifest(path: str | Path) -> None:
    """Check a result file (and its JSON metadata) against the ``manifest.json`` of its folder, when
    there is one that lists it with its size and SHA-256 (``mm-pin simulate`` writes it last).

    Raises:
        ResultFileError: the file's size or hash differs from what the manifest recorded (it was
            edited or replaced after the run).
    """
    import hashlib

    path = Path(path)
    manifest = path.parent / "manifest.json"
    try:
        listed = json.loads(manifest.read_text(encoding="utf-8")).get("files", [])
        recorded = {str(f["name"]): f for f in listed if isinstance(f, dict) and "name" in f}
    except (OSError, ValueError, AttributeError, TypeError):
        return  # no manifest, or not one of ours: nothing to compare with
    for item in (path, metadata_path(path)):
        entry = recorded.get(item.name)
        if entry is None or not item.is_file():
            continue
        data = item.read_bytes()
        if "bytes" in entry and len(data) != entry["bytes"]:
            change = f"{len(data)} bytes, {entry['bytes']} when written"
        elif "sha256" in entry and hashlib.sha256(data).hexdigest() != entry["sha256"]:
            change = "its SHA-256 differs from the one written"
        else:
            continue
        raise ResultFileError(f"{item} is not the file the run wrote ({change}, manifest.json): it was edited or "
                              "replaced after the run; rerun it, or remove the file's entry from manifest.json to "
                              "use it as it is")
