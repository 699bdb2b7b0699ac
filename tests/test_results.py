"""Result files: NPZ and CSV round trips with a general robot's columns and names, files without
metadata, the JSON beside a CSV, and the refusals (pickles, missing columns, malformed metadata) that
name the file."""

from __future__ import annotations

import numpy as np
import pytest

from mm_pin import ResultFileError
from mm_pin.io import json_text
from mm_pin.results import COLUMNS, metadata_path, names_of, read_csv, read_npz, write_csv, write_npz
from mm_pin.vectors import PAPER_NAMES, RobotNames


def _table(columns: tuple[str, ...], n: int = 3) -> dict[str, np.ndarray]:
    table = {c: np.arange(n, dtype=float) * (k + 1) + 0.25 for k, c in enumerate(columns)}
    table["t"] = np.arange(n, dtype=float) * 0.5
    return table


def test_npz_with_a_general_robots_columns_round_trips(tmp_path):
    """An NPZ with columns other than COLUMNS lists them in its metadata and reads back whole."""
    columns = ("t", "x0", "q_arm", "tau_arm")
    table = _table(columns)
    write_npz(tmp_path / "g.npz", table, {"case": "general"}, columns=columns)
    back, meta = read_npz(tmp_path / "g.npz")
    assert meta == {"case": "general", "columns": list(columns)}
    assert set(back) == set(columns) and all(np.array_equal(back[c], table[c]) for c in columns)
    write_npz(tmp_path / "p.npz", _table(COLUMNS), {"case": "paper"})
    assert read_npz(tmp_path / "p.npz")[1] == {"case": "paper"}  # the paper's columns are implied


def test_npz_write_refuses_a_missing_column_naming_the_file(tmp_path):
    """A table missing a column is refused before writing, with the file's name in the message."""
    columns = ("t", "x0")
    with pytest.raises(ResultFileError, match=r"bad\.npz: missing columns \['x0'\]"):
        write_npz(tmp_path / "bad.npz", {"t": np.arange(3.0)}, columns=columns)
    assert not (tmp_path / "bad.npz").exists()


def test_npz_write_refuses_a_column_named_like_the_files_own_entries(tmp_path):
    """The NPZ keeps its metadata under ``metadata`` and each extra array under ``extra_<name>``: a column of
    either name (a joint called so) would be overwritten and the file refused on reading, so it is refused
    before writing, naming the file and the column; other columns with extras still round-trip."""
    for columns, extra in ((("t", "x0", "metadata"), None), (("t", "x0", "extra_energy"), {"energy": np.zeros(5)})):
        with pytest.raises(ResultFileError, match=rf"bad\.npz: columns \['{columns[-1]}'\]"):
            write_npz(tmp_path / "bad.npz", _table(columns), columns=columns, extra=extra)
        assert not (tmp_path / "bad.npz").exists()
    columns = ("t", "x0", "extra_energy")
    back, _ = read_npz(write_npz(tmp_path / "ok.npz", _table(columns), columns=columns, extra={"kinetic": np.zeros(5)}))
    assert np.array_equal(back["extra_energy"], _table(columns)["extra_energy"])


def test_npz_without_metadata_reads_with_empty_metadata(tmp_path):
    """An NPZ holding only the columns (no ``metadata`` entry) is a valid result with ``{}`` metadata."""
    table = _table(COLUMNS)
    np.savez(tmp_path / "bare.npz", **table)
    back, meta = read_npz(tmp_path / "bare.npz")
    assert meta == {} and np.array_equal(back["w4"], table["w4"])


def test_npz_with_a_pickled_column_is_refused(tmp_path):
    """Loading never unpickles: a column stored as an object array is a ResultFileError."""
    table = _table(COLUMNS)
    table["x0"] = np.array([0.0, 1.0, 2.0], dtype=object)
    np.savez(tmp_path / "pickled.npz", **table)
    with pytest.raises(ResultFileError, match="not a readable NPZ"):
        read_npz(tmp_path / "pickled.npz")


def test_npz_read_errors_name_the_file(tmp_path):
    """Reading: a missing column and malformed ``columns`` metadata are ResultFileErrors naming the file."""
    table = _table(COLUMNS)
    del table["tau_l"]
    np.savez(tmp_path / "cut.npz", **table)
    with pytest.raises(ResultFileError, match=r"cut\.npz: missing columns \['tau_l'\]"):
        read_npz(tmp_path / "cut.npz")
    for bad in ([], ["t", 3], "t,x0"):
        np.savez(tmp_path / "meta.npz", **_table(COLUMNS), metadata=np.array(json_text({"columns": bad})))
        with pytest.raises(ResultFileError, match=r"meta\.npz: the metadata's 'columns' must be a list of names"):
            read_npz(tmp_path / "meta.npz")


def test_npz_metadata_entry_is_never_read_as_a_column(tmp_path):
    """The NPZ's ``metadata`` entry is the JSON text, not a column: a file whose ``columns`` name a column
    ``metadata`` holds no such column and is refused as missing it (for one row as for many), never read
    with the JSON text as that column's numbers."""
    columns = ("t", "x0", "metadata")
    for n in (1, 3):
        table = _table(columns[:2], n)
        np.savez(tmp_path / "named.npz", **table, metadata=np.array(json_text({"columns": list(columns)})))
        with pytest.raises(ResultFileError, match=r"named\.npz: missing columns \['metadata'\]"):
            read_npz(tmp_path / "named.npz")


def test_npz_whose_metadata_is_not_a_json_object_or_that_is_missing_is_refused_naming_it(tmp_path):
    """Reading an NPZ: metadata that is JSON but not an object (a list, a number, a string) is a
    ResultFileError saying so, and a missing file one saying there is no such file; both name the file."""
    for bad in ([1, 2], 3, "x"):
        np.savez(tmp_path / "odd.npz", **_table(COLUMNS), metadata=np.array(json_text(bad)))
        with pytest.raises(ResultFileError, match=r"odd\.npz: the result's metadata must be a JSON object"):
            read_npz(tmp_path / "odd.npz")
    with pytest.raises(ResultFileError, match=r"cannot read result file .*gone\.npz: no such file"):
        read_npz(tmp_path / "gone.npz")


def test_result_names_are_the_recorded_ones_or_the_papers():
    """``names_of`` reads the names a general robot's result records, the paper's when absent,
    and a malformed record is a ResultFileError."""
    names = RobotNames.for_arm(("lift",), 4, 5)
    assert names_of({"names": names.as_dict(), "case": "x"}) == names
    assert names_of({"case": "x"}) is PAPER_NAMES
    with pytest.raises(ResultFileError, match="malformed 'names'"):
        names_of({"names": {"zeta": ["a"]}})


def test_csv_with_a_bom_and_a_comment_line_reads_back(tmp_path):
    """A result CSV that a spreadsheet saved with a UTF-8 BOM, with a leading ``#`` comment line,
    reads back to the same numbers (the comment is not a header, the BOM not part of ``t``)."""
    table = _table(COLUMNS, n=4)
    text = write_csv(tmp_path / "r.csv", table).read_text(encoding="utf-8")
    for name, prefix in (("bom.csv", "\ufeff"), ("comment.csv", "# exported 2 runs\n"),
                         ("both.csv", "\ufeff# exported\n")):
        (tmp_path / name).write_bytes((prefix + text).encode("utf-8"))
        back, meta = read_csv(tmp_path / name)
        assert meta == {} and list(back) == list(COLUMNS)
        assert all(np.array_equal(back[c], table[c]) for c in COLUMNS)


def test_table_checks_at_their_boundaries(tmp_path):
    """One row is a table, none is not; equal times are not increasing; integer and column-shaped
    (n x 1) input is stored as flat float columns; errors name the file."""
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


def test_csv_metadata_file_is_written_when_needed_and_errors_name_the_csv(tmp_path):
    """The JSON beside a CSV: written (sorted keys, one-space indent: stable diffs) when there is
    metadata or the columns are not the paper's, so a general table reads back without any; absent
    otherwise. Reading errors name the CSV file."""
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


@pytest.mark.parametrize("csv_listed", [True, False])
def test_an_edited_metadata_file_is_caught_by_the_manifest(tmp_path, csv_listed):
    """A CSV's JSON metadata edited after the run is refused when the manifest lists it, whether the
    CSV beside it is intact in the manifest or not listed there at all."""
    import hashlib
    import json

    from mm_pin.results import check_manifest

    csv = write_csv(tmp_path / "run.csv", _table(COLUMNS), {"note": "as run"})
    meta = metadata_path(csv)
    files = [csv, meta] if csv_listed else [meta]
    entries = [{"name": f.name, "bytes": f.stat().st_size, "sha256": hashlib.sha256(f.read_bytes()).hexdigest()}
               for f in files]
    (tmp_path / "manifest.json").write_text(json.dumps({"files": entries}), encoding="utf-8")
    check_manifest(csv)  # as written: accepted
    meta.write_text(meta.read_text(encoding="utf-8").replace("as run", "as Run"), encoding="utf-8")
    with pytest.raises(ResultFileError, match=r"run\.json is not the file the run wrote"):
        check_manifest(csv)


def test_csv_spells_non_finite_values_as_pandas_reads_them(tmp_path):
    """NaN and infinities are written ``nan``, ``inf`` and ``-inf``: pandas' ``read_csv`` takes these
    as floats, while ``NAN`` and ``INF`` (what an upper-case format gives) turn the whole column into
    strings; numbers keep all 17 significant digits and read back exactly."""
    table = _table(COLUMNS, n=4)
    table["w1"] = np.array([np.nan, np.inf, -np.inf, 1.0 / 3.0])
    path = write_csv(tmp_path / "r.csv", table)
    column = COLUMNS.index("w1")
    cells = [line.split(",")[column] for line in path.read_text(encoding="utf-8").splitlines()[1:]]
    assert cells[:3] == ["nan", "inf", "-inf"]
    assert float(cells[3]) == 1.0 / 3.0
    back, _ = read_csv(path)
    assert np.isnan(back["w1"][0]) and back["w1"][1] == np.inf and back["w1"][2] == -np.inf


def test_every_row_of_a_short_result_has_its_outputs_checked(robot):
    """A result of at most OUTPUT_CHECK_ROWS rows has the outputs of every row computed again from its
    coordinates: one edited output at any row, the second or the last included, is refused, naming its
    time; the untouched table passes. A longer result is checked at rows spread over it, its first and
    last among them."""
    from mm_pin.results import OUTPUT_CHECK_ROWS, check_recorded_outputs

    def table_of(n: int) -> dict[str, np.ndarray]:
        rng = np.random.default_rng(7)
        coords = np.cumsum(rng.normal(0.0, 0.01, (n, 7)), axis=0)
        work = robot.create_workspace()
        ys = np.array([work.terms(c, np.zeros(robot.nzeta))[1].y for c in coords])
        table = {name: coords[:, k] for k, name in enumerate(robot.names.coordinates)}
        table.update({name: ys[:, k] for k, name in enumerate(robot.names.outputs)})
        table["t"] = np.arange(n) * 0.01
        return table

    n = OUTPUT_CHECK_ROWS
    table = table_of(n)
    check_recorded_outputs(robot, table, "whole.csv")
    for row in (1, n // 2 + 1, n - 1):
        edited = {**table, "y2": table["y2"].copy()}
        edited["y2"][row] += 1e-3
        with pytest.raises(ResultFileError, match=rf"edited.csv: .* at t={edited['t'][row]:.6g} s y2 is"):
            check_recorded_outputs(robot, edited, "edited.csv")
    long = table_of(2 * n + 1)
    for row in (0, 2 * n):
        edited = {**long, "y1": long["y1"].copy()}
        edited["y1"][row] += 1e-3
        with pytest.raises(ResultFileError, match=rf"long.csv: .* at t={long['t'][row]:.6g} s y1 is"):
            check_recorded_outputs(robot, edited, "long.csv")
