"""Screenshots of a replay with headless Chromium (for the docs and the browser tests)."""

from __future__ import annotations

import os
import subprocess
import tempfile
from pathlib import Path

from .errors import InputError, MmPinError

__all__ = ["find_browser", "screenshot_html"]


def find_browser() -> str | None:
    """A Chromium or Chrome executable on the ``PATH`` (or ``$MM_PIN_BROWSER``), or ``None``."""
    import shutil

    explicit = os.environ.get("MM_PIN_BROWSER")
    if explicit:
        return shutil.which(explicit)
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable", "chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


def screenshot_html(
    html: str | Path,
    png: str | Path,
    *,
    t: float | None = None,
    size: tuple[int, int] = (1280, 720),
    browser: str | None = None,
    virtual_time_ms: int = 4000,
    timeout: float = 60.0,
    live_wait_ms: int = 10000,
) -> Path:
    """Render a replay to a PNG with headless Chromium, paused at time ``t`` [s].

    Args:
        html: A file written by :func:`write_replay_html`, or the ``http://`` URL of a
            live viewer (then ``t`` must be ``None``).
        png: The PNG to write.
        t: Simulation time to show [s]; ``None`` lets the animation play for
            ``virtual_time_ms`` of the browser's virtual time.
        size: Window width and height [px].
        browser: The Chromium executable (default :func:`find_browser`).
        virtual_time_ms: Virtual time the page gets before the shot [ms] (deterministic,
            independent of the machine's load).
        timeout: Wall-clock limit for the browser [s]; past it the browser and all its
            processes are killed.
        live_wait_ms: For a live viewer's URL, the real time after which the page is shot even
            if its virtual time has not run out [ms]. Its websocket can keep virtual time from
            advancing once the server has gone, so a virtual budget alone may wait for ever on a
            loaded machine; the page keeps its last frame after the server stops.

    Raises:
        MmPinError: no browser, or it failed or did not write the PNG.
        InputError: a time ``t`` for a live viewer's URL.
    """
    browser = browser or find_browser()
    if browser is None:
        raise MmPinError("no Chromium found for the screenshot; install chromium or set MM_PIN_BROWSER")
    live = isinstance(html, str) and html.startswith(("http://", "https://"))
    if live:
        if t is not None:
            raise InputError("a live viewer cannot be opened at a time t; pass t=None")
        url = str(html)
        wait = [f"--virtual-time-budget={int(virtual_time_ms)}", f"--timeout={int(live_wait_ms)}"]
    else:
        url = Path(html).resolve().as_uri() + (f"#t={t:.6g}" if t is not None else "")
        wait = [f"--virtual-time-budget={int(virtual_time_ms)}"]
    png = Path(png).resolve()
    png.parent.mkdir(parents=True, exist_ok=True)
    png.unlink(missing_ok=True)
    with tempfile.TemporaryDirectory(prefix="mm_pin_browser_", ignore_cleanup_errors=True) as profile:
        cmd = [
            browser, "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
            "--use-angle=swiftshader", "--hide-scrollbars", "--mute-audio",
            "--disable-background-networking", "--disable-component-update", "--disable-sync",
            "--disable-default-apps", "--disable-extensions", "--no-first-run", "--no-default-browser-check",
            "--disable-quic", f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}",
            *wait, f"--screenshot={png}", url,
        ]  # fmt: skip
        returncode, stderr = _run_browser(cmd, timeout)
    if returncode is None:
        raise MmPinError(f"the browser did not finish the screenshot within {timeout:g} s")
    if returncode != 0 or not png.exists():
        tail = "\n".join(stderr.strip().splitlines()[-5:])
        raise MmPinError(f"the browser failed to write {png.name} (exit code {returncode}): {tail}")
    return png


def _run_browser(cmd: list[str], timeout: float) -> tuple[int | None, str]:
    """Run the browser in its own process group; ``(None, stderr)`` if it outlived ``timeout``.

    Chromium starts renderer, GPU and zygote processes. On a timeout the whole group is
    killed, so that none is left writing into the profile folder or holding the port.
    """
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
                            text=True, start_new_session=True)  # fmt: skip
    try:
        _, stderr = proc.communicate(timeout=timeout)
        return proc.returncode, stderr
    except subprocess.TimeoutExpired:
        _kill_group(proc)
        _, stderr = proc.communicate()
        return None, stderr
    finally:
        if proc.poll() is None:  # interrupted (KeyboardInterrupt): leave nothing running
            _kill_group(proc)
            proc.wait()
        else:
            _kill_group(proc)  # the main process exited; reap any helper it left behind


def _kill_group(proc: subprocess.Popen) -> None:
    import signal

    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
