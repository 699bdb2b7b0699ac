"""The errors' data and messages, and atomic writing: a file is whole or absent, in any folder, and a
failure is one error naming the file."""

from __future__ import annotations

import errno
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import HANG_LIMIT_S

from mm_pin import PaperParams, ParameterError
from mm_pin.errors import FileWriteError, InputError, SingularityError, cannot_write
from mm_pin.io import atomic_write, atomic_write_text


# ------------------------------------------------------------------------------------------ errors
def test_a_parameter_error_keeps_the_field_the_value_and_the_rule():
    """The rejected field, its value and the rule it breaks are attributes, and the message holds them."""
    with pytest.raises(ParameterError) as info:
        PaperParams(r=-0.5)
    err = info.value
    assert err.field == "r" and err.value == -0.5
    assert isinstance(err.rule, str) and "> 0" in err.rule
    assert "r=-0.5" in str(err) and err.rule in str(err)


def test_a_singularity_error_keeps_its_own_copy_of_the_state():
    """The state in the error is the one at the failure: later changes to the caller's array (an
    integrator's buffer, reused) do not alter it."""
    state = np.linspace(0.0, 1.0, 11)
    err = SingularityError(1.25, state, 3.0e9, 1.0e8)
    state[:] = -7.0
    assert np.array_equal(err.state, np.linspace(0.0, 1.0, 11))
    assert "t=1.25 s" in str(err) and "theta2=0.6" in str(err)


def test_a_singularity_error_outside_a_simulation_names_no_time():
    """Raised outside a simulation (``t`` is NaN), the message says that Phi is singular and by how
    much, with no time in it; the state of a robot other than the paper's names no theta2."""
    err = SingularityError(float("nan"), np.zeros(9), 3.0e9, 1.0e8)
    assert str(err) == "decoupling matrix Phi is singular: condition number 3.000e+09 exceeds 1.0e+08"
    assert np.isnan(err.t)


def test_an_inertia_error_lists_its_link_or_every_link_given():
    """One offending link is the list of offending links unless the others are given too."""
    from mm_pin.errors import InertiaError

    assert InertiaError("link2", "mass -1 kg").links == ("link2",)
    both = InertiaError("link1", "mass -1 kg", links=iter(["link1", "link2"]))
    assert both.link == "link1" and both.links == ("link1", "link2") and str(both) == "link 'link1': mass -1 kg"


def test_a_missing_package_says_what_needs_it_and_what_was_found_only_when_known():
    """The message names the package and where it was looked for; what needed it and the packages found
    are added only when there are some."""
    from mm_pin.errors import PackageNotFound

    bare = PackageNotFound("tiago_description", "the ROS_PACKAGE_PATH")
    assert str(bare) == ("ROS package 'tiago_description' not found: looked for package.xml in the ROS_PACKAGE_PATH; "
                         "give the folder holding it with --package-dir (package_dirs=)")
    full = PackageNotFound("tiago_description", "the ROS_PACKAGE_PATH", needed_by="$(find tiago_description) in "
                           "tiago.urdf.xacro", available=["pmb2_description", "pal_gripper"])
    assert str(full) == ("ROS package 'tiago_description' not found (needed by $(find tiago_description) in "
                         "tiago.urdf.xacro): looked for package.xml in the ROS_PACKAGE_PATH; packages found: "
                         "pmb2_description, pal_gripper; give the folder holding it with --package-dir (package_dirs=)")
    assert full.available == ("pmb2_description", "pal_gripper")


def test_cannot_write_names_the_folder_given_as_a_file(tmp_path):
    """Writing to a path that is a folder is an InputError naming what, where, and that it is a folder."""
    err = cannot_write("the scenario", tmp_path, IsADirectoryError(errno.EISDIR, "Is a directory"))
    assert isinstance(err, InputError)
    assert "the scenario" in str(err) and str(tmp_path) in str(err) and "folder" in str(err)


def test_cannot_write_names_the_part_of_the_path_that_is_a_file(tmp_path):
    """Writing below a file (``notes.txt/out.toml``) is an InputError naming that file as not a folder."""
    blocker = tmp_path / "notes.txt"
    blocker.write_text("x")
    target = blocker / "sub" / "out.toml"
    err = cannot_write("the scenario", target, NotADirectoryError(errno.ENOTDIR, "Not a directory"))
    assert isinstance(err, InputError)
    assert str(target) in str(err) and f"{blocker} is a file" in str(err)


def test_a_failed_write_is_a_file_write_error_with_the_errno_and_the_file(tmp_path):
    """A full disk during a write is a FileWriteError that is also the OSError it was: its errno,
    strerror and filename name the reason and the file; nothing is left behind."""
    path = tmp_path / "result.csv"

    def full(tmp):
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(FileWriteError) as info:
        atomic_write(path, full)
    err = info.value
    assert isinstance(err, OSError) and err.errno == errno.ENOSPC and err.strerror == "No space left on device"
    assert err.filename == str(path) and err.path == path
    assert str(path) in str(err) and "No space left on device" in str(err)
    assert list(tmp_path.iterdir()) == []


def test_a_failed_write_without_an_errno_says_the_reason(tmp_path):
    """An OSError carrying only a message (no errno) still gives that message as the reason."""
    def fails(tmp):
        raise OSError("quota of the project exceeded")

    with pytest.raises(FileWriteError, match="quota of the project exceeded"):
        atomic_write(tmp_path / "result.csv", fails)


# ------------------------------------------------------------------------------------ atomic writing
def test_a_file_is_written_into_folders_that_do_not_exist_yet(tmp_path):
    """Missing folders on the way to the file are made."""
    path = tmp_path / "a" / "b" / "c" / "out.txt"
    assert atomic_write_text(path, "done\n") == path
    assert path.read_text() == "done\n"


def test_the_temporary_file_is_hidden_beside_the_target_and_named_after_it(tmp_path):
    """While it is written, the partial file is a hidden ``.<name>.*.tmp`` in the target's folder (so a
    listing or a ``*.csv`` glob never shows a half-written file, and one can tell whose it is)."""
    seen = []
    atomic_write(tmp_path / "result.csv", lambda tmp: (seen.append(tmp), tmp.write_text("x")))
    tmp = seen[0]
    assert tmp.parent == tmp_path and tmp.name.startswith(".result.csv.") and tmp.name.endswith(".tmp")
    assert [p.name for p in tmp_path.iterdir()] == ["result.csv"]


@pytest.mark.parametrize("failure", ["oserror", "file_write_error", "other"])
def test_a_folder_removed_during_the_write_gives_the_write_error(tmp_path, failure):
    """When the folder goes away while the file is written (and its temporary file with it), the
    caller gets the write's own error (a FileWriteError naming the file, or the writer's exception),
    not a complaint that the temporary file is missing."""
    folder = tmp_path / "out"
    path = folder / "result.csv"

    def write(tmp):
        shutil.rmtree(folder)
        if failure == "oserror":
            tmp.write_text("x")  # the folder is gone: FileNotFoundError
        elif failure == "file_write_error":
            raise FileWriteError(path, OSError(errno.ENOENT, "No such file or directory"))
        else:
            raise ValueError("the writer's own error")

    expected = ValueError if failure == "other" else FileWriteError
    with pytest.raises(expected) as info:
        atomic_write(path, write)
    assert type(info.value) is expected
    assert not folder.exists()


def test_text_is_written_as_utf8_whatever_the_locale(tmp_path):
    """atomic_write_text writes UTF-8 even where the locale's encoding is ASCII (or another one)."""
    path = tmp_path / "out.txt"
    code = f"from mm_pin.io import atomic_write_text; atomic_write_text({str(path)!r}, 'Zo\\u00eb, 3 \\u00b5m')"
    # ASCII: no UTF-8 mode, and no coercion of the C locale to C.UTF-8 (PEP 538)
    env = {**os.environ, "LC_ALL": "C", "LANG": "C", "PYTHONUTF8": "0", "PYTHONCOERCECLOCALE": "0"}
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          timeout=HANG_LIMIT_S, cwd=Path(__file__).resolve().parent.parent)
    assert proc.returncode == 0, proc.stderr
    assert path.read_bytes() == "Zoë, 3 µm".encode()


@pytest.mark.skipif(sys.flags.utf8_mode, reason="in UTF-8 mode Python ignores the locale's encoding")
def test_text_is_written_and_read_as_utf8_under_an_ascii_locale_in_this_process(tmp_path):
    """The same in this process (the subprocess test above is outside mutmut's map): with the C
    locale's ASCII encoding set, atomic_write_text still writes UTF-8 bytes and read_text reads them
    back; neither falls back to the locale's encoding."""
    import locale

    from mm_pin.io import read_text

    path = tmp_path / "out.txt"
    old = locale.setlocale(locale.LC_CTYPE)
    try:
        locale.setlocale(locale.LC_CTYPE, "C")
        if locale.getpreferredencoding(False).replace("-", "").lower() in ("utf8", "utf_8"):
            pytest.skip("the C locale's encoding is UTF-8 here")
        atomic_write_text(path, "Zoë, 3 µm\n")
        got = read_text(path, "the text", InputError)
    finally:
        locale.setlocale(locale.LC_CTYPE, old)
    assert path.read_bytes() == "Zoë, 3 µm\n".encode()
    assert got == "Zoë, 3 µm\n"


@pytest.mark.parametrize(("exc", "reason"), [
    (OSError(errno.EACCES, "Permission denied"), "Permission denied"),
    (OSError("quota of the project exceeded"), "quota of the project exceeded"),
])
def test_cannot_write_gives_the_systems_reason(tmp_path, exc, reason):
    """Writing a file that cannot be written is an InputError ending in the system's reason (its
    strerror, else its message), with no ``[Errno n]`` prefix and never ``None``."""
    err = cannot_write("the scenario", tmp_path / "out.toml", exc)
    assert str(err) == f"cannot write the scenario to {tmp_path / 'out.toml'}: {reason}"


def test_a_name_not_found_is_the_key_error_of_the_missing_name():
    """Code catching ``KeyError`` reads the missing name as the error's key (``args[0]``); the message
    lists the names that exist."""
    from mm_pin.errors import NameNotFound

    with pytest.raises(KeyError) as info:
        raise NameNotFound("joint", "elbow", ("shoulder", "wrist"))
    assert info.value.args[0] == "elbow"
    assert str(info.value) == "joint 'elbow' not found; available: 'shoulder', 'wrist'"


def test_a_package_not_found_lists_the_packages_found_comma_separated():
    """The packages that were found are listed after "packages found:", separated by ", "."""
    from mm_pin.errors import PackageNotFound

    err = PackageNotFound("gripper", "somewhere", available=("arm_pkg", "base_pkg"))
    assert "; packages found: arm_pkg, base_pkg;" in str(err)


def test_a_singularity_errors_state_is_floats_even_from_integers():
    """A state given as integers (a caller's list) is kept as a float vector, as documented."""
    err = SingularityError(0.0, [0, 1, 2, 3, 4, 5, 6], 3.0e9, 1.0e8)
    assert err.state.dtype == np.float64 and err.state.tolist() == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]


def test_json_safe_turns_numpy_integers_into_python_integers():
    """A NumPy integer (a count, an index) becomes the same Python int, so strict JSON can hold it."""
    from mm_pin.io import json_safe, json_text

    got = json_safe({"steps": np.int64(12), "sizes": [np.int32(-3)]})
    assert got == {"steps": 12, "sizes": [-3]} and type(got["steps"]) is int
    assert json_text({"n": np.uint8(7)}) == '{"n": 7}\n'


def test_read_text_keeps_line_ends_when_asked(tmp_path):
    """``newline=""`` gives the text as it is on disk (Windows line ends kept); the default translates them."""
    from mm_pin.io import read_text

    path = tmp_path / "robot.urdf"
    path.write_bytes(b"<robot>\r\n</robot>\r\n")
    assert read_text(path, "URDF", InputError, newline="") == "<robot>\r\n</robot>\r\n"
    assert read_text(path, "URDF", InputError) == "<robot>\n</robot>\n"
