"""Headless Chromium: screenshots of offline scenes (tests, previews in reports)."""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from retarget.errors import RetargetError

#: Executable names tried in order (Debian's package installs ``chromium``).
CHROMIUM_NAMES: tuple[str, ...] = ("chromium", "chromium-browser", "google-chrome")


def find_chromium() -> str | None:
    """Path of a Chromium executable (env ``RETARGET_CHROMIUM`` first), or None."""
    env = os.environ.get("RETARGET_CHROMIUM")
    if env and Path(env).is_file():
        return env
    for name in CHROMIUM_NAMES:
        found = shutil.which(name)
        if found:
            return found
    return None


def screenshot_html(
    html_path: str | Path,
    png_path: str | Path,
    *,
    size: tuple[int, int] = (800, 600),
    virtual_time_ms: int = 2000,
    timeout_s: float = 90.0,
    offline: bool = True,
    at_time_s: float | None = None,
) -> Path:
    """Render a local HTML file in headless Chromium (software WebGL) and save a PNG.

    Args:
        html_path: the page (opened as ``file://``).
        png_path: where the screenshot goes.
        size: window width, height in pixels.
        virtual_time_ms: page time allowed before the shot (animations advance).
        offline: make every host name unresolvable, so the page cannot use the network.
        at_time_s: show a scene's animation paused at this time (``#t=`` of
            :mod:`retarget.viz.html`), instead of wherever playback got to.

    Raises:
        RetargetError: no Chromium, or it failed / wrote no image.
    """
    exe = find_chromium()
    if exe is None:
        raise RetargetError(f"no Chromium found (tried {', '.join(CHROMIUM_NAMES)}; or set RETARGET_CHROMIUM)")
    png_path = Path(png_path).resolve()
    png_path.parent.mkdir(parents=True, exist_ok=True)
    png_path.unlink(missing_ok=True)
    with tempfile.TemporaryDirectory(prefix="retarget-chromium-") as profile:
        args = [
            exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
            "--disable-background-networking", "--disable-component-update", "--disable-sync",
            "--disable-dev-shm-usage", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
            f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}",
            f"--virtual-time-budget={int(virtual_time_ms)}", f"--screenshot={png_path}",
        ]
        if offline:
            args.append("--host-resolver-rules=MAP * ~NOTFOUND")
        uri = Path(html_path).resolve().as_uri()
        args.append(uri if at_time_s is None else f"{uri}#t={float(at_time_s):.4f}")
        try:
            proc = subprocess.run(args, capture_output=True, text=True, timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise RetargetError(f"Chromium did not finish within {timeout_s:.0f} s") from None
    if not png_path.is_file() or png_path.stat().st_size == 0:
        tail = (proc.stderr or "").strip().splitlines()[-3:]
        raise RetargetError(f"Chromium wrote no screenshot (exit {proc.returncode}): {' | '.join(tail)}")
    return png_path
