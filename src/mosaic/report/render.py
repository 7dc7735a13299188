"""Render a report in headless Chromium: a screenshot, and the page's console errors (none
expected)."""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from pathlib import Path

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "chrome")
_CONSOLE = re.compile(r":CONSOLE[:(]\d+\)?\]\s*(.*)")  # e.g. "INFO:CONSOLE:1] \"Uncaught ..."


def find_browser() -> str | None:
    return next((p for p in map(shutil.which, BROWSERS) if p), None)


def screenshot(page: str | Path, png: str | Path, width: int = 1280, height: int = 2400,
               timeout: float = 120.0) -> list[str]:
    """Render ``page`` into ``png``; returns the console messages the page logged (errors
    included)."""
    browser = find_browser()
    if browser is None:
        raise FileNotFoundError("no Chromium found (install Debian's package: apt-get install chromium)")
    png = Path(png)
    png.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="mosaic-chromium-") as profile:
        proc = subprocess.run(
            [browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", f"--user-data-dir={profile}",
             "--enable-logging=stderr", "--v=0", f"--window-size={width},{height}", f"--screenshot={png}",
             Path(page).resolve().as_uri()],
            capture_output=True, text=True, timeout=timeout)
    if not png.exists():
        raise RuntimeError(f"{browser} wrote no screenshot (exit {proc.returncode}): {proc.stderr[-500:]}")
    return [m.group(1) for m in map(_CONSOLE.search, proc.stderr.splitlines()) if m]
