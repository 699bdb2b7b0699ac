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
        virtual_time_ms: Virtual time the page gets before the shot [ms].
        timeout: Wall-clock limit for the browser [s].

    Raises:
        MmPinError: no browser, or it failed or did not write the PNG.
        InputError: a time ``t`` for a live viewer's URL.
    """
    browser = browser or find_browser()
    if browser is None:
        raise MmPinError("no Chromium found for the screenshot; install chromium or set MM_PIN_BROWSER")
    if isinstance(html, str) and html.startswith(("http://", "https://")):
        if t is not None:
            raise InputError("a live viewer cannot be opened at a time t; pass t=None")
        url = html
    else:
        url = Path(html).resolve().as_uri() + (f"#t={t:.6g}" if t is not None else "")
    png = Path(png).resolve()
    png.parent.mkdir(parents=True, exist_ok=True)
    png.unlink(missing_ok=True)
    with tempfile.TemporaryDirectory(prefix="mm_pin_browser_") as profile:
        cmd = [
            browser, "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
            "--use-angle=swiftshader", "--hide-scrollbars", "--mute-audio",
            "--disable-background-networking", "--disable-component-update", "--disable-sync",
            "--disable-default-apps", "--disable-extensions", "--no-first-run", "--no-default-browser-check",
            "--disable-quic", f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}",
            f"--virtual-time-budget={int(virtual_time_ms)}", f"--screenshot={png}", url,
        ]  # fmt: skip
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)
        except subprocess.TimeoutExpired as exc:
            raise MmPinError(f"the browser did not finish the screenshot within {timeout:g} s") from exc
    if proc.returncode != 0 or not png.exists():
        tail = "\n".join(proc.stderr.strip().splitlines()[-5:])
        raise MmPinError(f"the browser failed to write {png.name} (exit code {proc.returncode}): {tail}")
    return png
