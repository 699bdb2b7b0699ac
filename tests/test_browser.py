"""The static replay rendered by headless Chromium: the robot is drawn, and it moves.

Skipped when no Chromium is installed, unless ``MM_PIN_REQUIRE_BROWSER=1`` (as in CI),
which turns a missing browser into a failure.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from conftest import HANG_LIMIT_S

# test_replay.py's synthetic motion; pytest puts the tests folder on sys.path.
from test_replay import PULSE, synthetic_result

from mm_pin.browser import find_browser, screenshot_html
from mm_pin.replay import write_replay_html

SIZE = (960, 600)  # browser window [px]
TIMES = (0.5, 1.5, 3.5)  # replay times of the shots [s]; the force acts at 1.5 s only


@pytest.fixture(scope="module")
def browser() -> str:
    """The Chromium executable, or a skip (a failure with MM_PIN_REQUIRE_BROWSER=1)."""
    found = find_browser()
    if found is None:
        message = "no Chromium/Chrome on PATH (set MM_PIN_BROWSER to its path)"
        if os.environ.get("MM_PIN_REQUIRE_BROWSER") == "1":
            pytest.fail(f"MM_PIN_REQUIRE_BROWSER=1 but {message}")
        pytest.skip(message)
    return found


@pytest.fixture(scope="module")
def shots(robot, browser, tmp_path_factory) -> dict[float, np.ndarray]:
    """Screenshots of one replay page opened paused at each of :data:`TIMES` (as HSV arrays)."""
    from PIL import Image

    folder = tmp_path_factory.mktemp("browser")
    html = write_replay_html(robot, synthetic_result(), folder / "replay.html")

    out = {}
    for t in TIMES:
        png = screenshot_html(html, folder / f"t{t:g}.png", t=t, size=SIZE, browser=browser,
                             timeout=HANG_LIMIT_S)
        out[t] = np.asarray(Image.open(png).convert("RGB").convert("HSV")).astype(int)
    return out


def _mask(hsv: np.ndarray, hue_degrees: tuple[float, float], min_saturation: float = 0.35) -> np.ndarray:
    """Pixels whose hue lies in ``hue_degrees`` and that are saturated and bright enough to be a coloured surface.

    Hue-based, so that lighting and shading (which change value and saturation) do not matter.
    """
    lo, hi = (round(h / 360 * 255) for h in hue_degrees)
    h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
    return (h >= lo) & (h <= hi) & (s >= min_saturation * 255) & (v >= 0.25 * 255)


ORANGE = (18.0, 42.0)  # link 1 (0.95, 0.55, 0.10): hue 32 deg; also the wheels' spokes
GREEN = (110.0, 150.0)  # link 2 (0.20, 0.75, 0.30): hue 131 deg
BLUE = (212.0, 238.0)  # platform (0.35, 0.45, 0.75): hue 225 deg
MAGENTA = (300.0, 335.0)  # disturbance arrows: hue 319 deg


def test_robot_is_visible(shots):
    """Every shot shows the platform (blue), link 1 (orange) and link 2 (green), next to each other.

    The thresholds are well above what the 1-pixel world axes (red-orange, green, blue) could add.
    """
    for t, hsv in shots.items():
        masks = {name: _mask(hsv, band) for name, band in (("orange", ORANGE), ("green", GREEN), ("blue", BLUE))}
        counts = {name: int(mask.sum()) for name, mask in masks.items()}
        assert counts["blue"] > 2500 and counts["orange"] > 300 and counts["green"] > 250, (t, counts)
        centres = {name: np.argwhere(mask).mean(axis=0) for name, mask in masks.items()}
        reach = 0.25 * max(SIZE)  # the arm is about as long as the platform is wide, here ~100 px
        assert np.linalg.norm(centres["orange"] - centres["blue"]) < reach, (t, centres)
        assert np.linalg.norm(centres["green"] - centres["blue"]) < reach, (t, centres)


def test_robot_moves_between_shots(shots):
    """The platform's image moves by many pixels between 0.5 s and 3.5 s (it drives 1.5 m)."""
    centres = {}
    for t, hsv in shots.items():
        rows, cols = np.nonzero(_mask(hsv, BLUE))
        centres[t] = np.array([cols.mean(), rows.mean()])
    assert np.linalg.norm(centres[3.5] - centres[0.5]) > 100, centres
    assert np.linalg.norm(centres[1.5] - centres[0.5]) > 30, centres


def test_force_arrows_appear_only_while_the_force_acts(shots):
    """Magenta arrows are drawn at 1.5 s (inside the pulse) and absent at 0.5 s and 3.5 s."""
    assert PULSE[0] < 1.5 < PULSE[1]
    # Strongly saturated only: where the red and purple lines cross, their blend is a pale magenta.
    magenta = {t: int(_mask(hsv, MAGENTA, min_saturation=0.65).sum()) for t, hsv in shots.items()}
    assert magenta[1.5] > 150 and magenta[0.5] < 10 and magenta[3.5] < 10, magenta


#: Attempts at the live viewer's screenshot, and each one's limit [s]: on a loaded machine headless Chromium
#: now and then never ends its virtual-time budget on the live page (its websocket holds virtual time; measured
#: 3 stalls in 13 attempts at a load of about 5 on 2 cores), so a stalled browser is killed and started again.
LIVE_SHOT_ATTEMPTS, LIVE_SHOT_LIMIT_S = 4, 120.0


def test_live_viewer_shows_the_robot_and_plays_when_a_browser_connects(browser, tmp_path):
    """``replay --live`` waits for a browser; Chromium opening its loopback URL sees the robot, it plays, and
    Ctrl-C then stops the command (exit 130) and its server."""
    import signal
    import subprocess
    import sys

    from PIL import Image
    from test_replay import _CLI, _gone, _Output, _server_pid

    from mm_pin.errors import MmPinError
    from mm_pin.results import write_csv

    csv = write_csv(tmp_path / "result.csv", synthetic_result(duration=2.0))
    cmd = [sys.executable, "-c", _CLI, "replay", str(csv), "--live", "--speed", "4"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        stdout = _Output(proc)
        output = stdout.until("waiting for a browser", timeout=HANG_LIMIT_S)
        url = output.split(": ", 1)[1].split()[0]
        assert url.startswith("http://127.0.0.1:")
        # 2 s of virtual time, or 10 s of real time where a loaded machine stalls virtual time on the
        # page's websocket: the played motion lasts 0.5 s and the page keeps its last frame.
        for attempt in range(LIVE_SHOT_ATTEMPTS):
            try:
                png = screenshot_html(url, tmp_path / "live.png", size=SIZE, browser=browser, virtual_time_ms=2000,
                                      timeout=LIVE_SHOT_LIMIT_S)
                break
            except MmPinError as exc:
                if "did not finish" not in str(exc) or attempt == LIVE_SHOT_ATTEMPTS - 1:
                    raise
        stdout.until("done; the animation controls are in the viewer's panel", timeout=HANG_LIMIT_S)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=HANG_LIMIT_S) == 130, proc.stderr.read() if proc.stderr else ""
        assert "playing 2 s" in stdout.until("stopped", timeout=HANG_LIMIT_S)
        assert _gone(_server_pid(output))
        hsv = np.asarray(Image.open(png).convert("RGB").convert("HSV")).astype(int)
        assert _mask(hsv, BLUE).sum() > 1000 and _mask(hsv, ORANGE).sum() > 100
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=HANG_LIMIT_S)


def test_a_browser_that_never_finishes_is_killed_with_its_children(tmp_path):
    """Past ``timeout`` the browser's whole process group is killed and the error says so.

    A stand-in "browser" starts a child that would sleep for ten minutes and waits for it,
    as Chromium's main process waits for its renderers. No real browser is needed.
    """
    import stat

    from mm_pin.errors import MmPinError

    pidfile = tmp_path / "child.pid"
    fake = tmp_path / "fake-browser"
    fake.write_text(f"#!/bin/sh\nsleep 600 &\necho $! > {pidfile}\nwait\n")
    fake.chmod(fake.stat().st_mode | stat.S_IXUSR)
    with pytest.raises(MmPinError, match="did not finish the screenshot within 2 s"):
        screenshot_html(tmp_path / "page.html", tmp_path / "shot.png", browser=str(fake), timeout=2.0)
    _assert_dies(int(pidfile.read_text()))
    assert not (tmp_path / "shot.png").exists()


def _assert_dies(child: int) -> None:
    """Fail unless process ``child`` is dead (gone, or a zombie) within the hang limit."""
    import time

    for _ in range(int(HANG_LIMIT_S * 10)):  # the kill is asynchronous: wait until the child is reaped
        try:
            with open(f"/proc/{child}/stat") as f:
                if f.read().split(") ", 1)[1].startswith("Z"):
                    return  # a zombie awaiting its (killed) parent's reaper: it is dead
        except FileNotFoundError:
            return
        time.sleep(0.1)
    pytest.fail(f"the browser's child {child} outlived the timeout")


# ------------------------------------------------------------------ stand-in browsers (no Chromium needed)
def _fake_browser(folder, name: str, body: str = ""):
    """An executable shell script ``folder/name`` that records its arguments (one a line) in
    ``folder/name.args``, then runs ``body``; with no body it writes the ``--screenshot=`` file."""
    import stat

    folder.mkdir(parents=True, exist_ok=True)
    script = folder / name
    shot = 'for a in "$@"; do case "$a" in --screenshot=*) printf png > "${a#--screenshot=}";; esac; done\n'
    script.write_text(f'#!/bin/sh\nfor a in "$@"; do printf "%s\\n" "$a"; done > "{folder / (name + ".args")}"\n'
                      + (body or shot))
    script.chmod(script.stat().st_mode | stat.S_IXUSR)
    return script


def _arguments(script) -> list[str]:
    return script.with_name(script.name + ".args").read_text().splitlines()


@pytest.mark.parametrize("name", ["chromium", "chromium-browser", "google-chrome", "google-chrome-stable", "chrome"])
def test_each_usual_chromium_or_chrome_name_on_path_is_found(name, tmp_path, monkeypatch):
    """A Chromium or Chrome installed under any of its usual executable names is the browser found."""
    fake = _fake_browser(tmp_path / "bin", name)
    monkeypatch.delenv("MM_PIN_BROWSER", raising=False)
    monkeypatch.setenv("PATH", str(fake.parent))
    assert find_browser() == str(fake)


def test_mm_pin_browser_picks_the_browser_over_the_path(tmp_path, monkeypatch):
    """``$MM_PIN_BROWSER`` names the browser used, even where a Chromium is on the PATH; a bare name is
    looked up on the PATH."""
    on_path = _fake_browser(tmp_path / "bin", "chromium")
    chosen = _fake_browser(tmp_path / "bin", "my-chrome")
    monkeypatch.setenv("PATH", str(on_path.parent))
    monkeypatch.setenv("MM_PIN_BROWSER", str(chosen))
    assert find_browser() == str(chosen)
    monkeypatch.setenv("MM_PIN_BROWSER", "my-chrome")
    assert find_browser() == str(chosen)


def test_a_file_is_opened_at_the_time_asked_or_as_it_is(tmp_path):
    """The browser is given the page's file URL, with ``#t=<t>`` when a time is asked and nothing added
    when not; the PNG it writes is returned, in a folder made with its parents."""
    fake = _fake_browser(tmp_path / "bin", "chromium")
    html = tmp_path / "page.html"
    html.write_text("<html></html>")
    png = screenshot_html(html, tmp_path / "out" / "shots" / "a.png", browser=str(fake))
    assert png == (tmp_path / "out" / "shots" / "a.png").resolve() and png.read_text() == "png"
    assert _arguments(fake)[-1] == html.resolve().as_uri()
    screenshot_html(html, tmp_path / "b.png", t=1.5, browser=str(fake))
    assert _arguments(fake)[-1] == html.resolve().as_uri() + "#t=1.5"


def test_a_failing_browser_is_an_error_with_its_exit_code_and_last_messages(tmp_path):
    """A browser that exits non-zero gives an MmPinError with its exit code and the last lines it wrote
    on stderr (not the earlier ones)."""
    from mm_pin.errors import MmPinError

    lines = "".join(f"echo 'line {i}' >&2\n" for i in range(1, 9))
    fake = _fake_browser(tmp_path / "bin", "chromium", lines + "echo 'GPU process crashed' >&2\nexit 3\n")
    with pytest.raises(MmPinError) as info:
        screenshot_html(tmp_path / "page.html", tmp_path / "shot.png", browser=str(fake))
    message = str(info.value)
    assert "exit code 3" in message and "shot.png" in message
    assert "GPU process crashed" in message and "line 8" in message and "line 4" not in message


def test_the_browser_neither_reads_the_callers_input_nor_writes_to_its_output(tmp_path, capfd):
    """The browser's standard output does not reach the caller's, and it cannot consume the caller's
    standard input (it reads an empty input)."""
    read = tmp_path / "read.txt"
    fake = _fake_browser(tmp_path / "bin", "chromium",
                         f'head -c 6 > "{read}"\necho "browser chatter"\n'
                         'for a in "$@"; do case "$a" in --screenshot=*) printf png > "${a#--screenshot=}";; '
                         'esac; done\n')
    r, w = os.pipe()
    saved = os.dup(0)
    try:
        os.write(w, b"secret\n")  # what the caller's own input holds (the pipe stays open: no EOF)
        os.dup2(r, 0)
        capfd.readouterr()
        screenshot_html(tmp_path / "page.html", tmp_path / "shot.png", browser=str(fake))
        out = capfd.readouterr().out
    finally:
        os.dup2(saved, 0)
        for fd in (saved, r, w):
            os.close(fd)
    assert read.read_text() == ""
    assert "browser chatter" not in out


def test_a_scratch_profile_that_cannot_be_removed_does_not_fail_the_shot(tmp_path):
    """The browser's temporary profile folder is removed on a best-effort basis: a profile the
    browser left in a state that cannot be removed (here: replaced by a file) does not turn a
    written screenshot into an error."""
    fake = _fake_browser(tmp_path / "bin", "chromium",
                         'for a in "$@"; do case "$a" in --user-data-dir=*) p="${a#--user-data-dir=}";; '
                         '--screenshot=*) printf png > "${a#--screenshot=}";; esac; done\n'
                         'rm -rf "$p"; echo left > "$p"\n')
    try:
        assert screenshot_html(tmp_path / "page.html", tmp_path / "shot.png", browser=str(fake)).exists()
    finally:
        profile = next(a.split("=", 1)[1] for a in _arguments(fake) if a.startswith("--user-data-dir="))
        if os.path.isfile(profile):
            os.unlink(profile)


@pytest.mark.parametrize("scheme", ["http", "https"])
def test_a_live_viewers_url_is_opened_as_it_is_with_a_real_time_limit(scheme, tmp_path):
    """An ``http://`` or ``https://`` URL is a live viewer: the browser gets the URL unchanged (not as a
    file), with the real-time ``--timeout`` as well as the virtual-time budget; a time ``t`` for it is
    refused."""
    from mm_pin.errors import InputError

    fake = _fake_browser(tmp_path / "bin", "chromium")
    url = f"{scheme}://127.0.0.1:8123/"
    screenshot_html(url, tmp_path / "live.png", browser=str(fake), virtual_time_ms=1500, live_wait_ms=7000)
    args = _arguments(fake)
    assert args[-1] == url
    assert "--timeout=7000" in args and "--virtual-time-budget=1500" in args
    with pytest.raises(InputError, match="t=None"):
        screenshot_html(url, tmp_path / "live.png", t=1.0, browser=str(fake))


def test_a_failing_browsers_last_messages_are_quoted_line_by_line(tmp_path):
    """The browser's last stderr lines are quoted as it wrote them, one per line, nothing between."""
    from mm_pin.errors import MmPinError

    fake = _fake_browser(tmp_path / "bin", "chromium", "echo 'first' >&2\necho 'second' >&2\nexit 1\n")
    with pytest.raises(MmPinError) as info:
        screenshot_html(tmp_path / "page.html", tmp_path / "shot.png", browser=str(fake))
    assert str(info.value).endswith(": first\nsecond")


def test_an_interrupted_shot_kills_and_reaps_the_browser_and_its_children_and_passes_the_interrupt_on(
        tmp_path, monkeypatch):
    """An interrupt (Ctrl-C) while the browser runs reaches the caller as it is, after the browser's whole
    process group was killed and its main process reaped: nothing is left running or unreaped.

    The wait for the browser is replaced by one that raises KeyboardInterrupt once the stand-in browser has
    started its (ten-minute) child; no real browser or signal is needed."""
    import signal
    import subprocess
    import time

    pidfile = tmp_path / "child.pid"
    fake = _fake_browser(tmp_path / "bin", "chromium", f"sleep 600 &\necho $! > {pidfile}\nwait\n")
    started = []

    class Interrupted(subprocess.Popen):
        def communicate(self, input=None, timeout=None):
            started.append(self)
            for _ in range(int(HANG_LIMIT_S * 100)):
                if pidfile.exists() and pidfile.read_text().strip():
                    raise KeyboardInterrupt
                time.sleep(0.01)
            raise AssertionError("the stand-in browser never started its child")

    monkeypatch.setattr(subprocess, "Popen", Interrupted)
    with pytest.raises(KeyboardInterrupt):
        screenshot_html(tmp_path / "page.html", tmp_path / "shot.png", browser=str(fake), timeout=HANG_LIMIT_S)
    monkeypatch.undo()
    (proc,) = started
    assert proc.returncode == -signal.SIGKILL  # killed, and reaped (a return code is only known once reaped)
    _assert_dies(int(pidfile.read_text()))
