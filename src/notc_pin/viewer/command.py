"""The ``notc-pin view`` command."""

from __future__ import annotations

import signal
import sys
import threading
import time as _time

from notc_pin.errors import check_positive
from notc_pin.viewer.frames import _check_fps
from notc_pin.viewer.html import export_html
from notc_pin.viewer.live import serve, shutdown


def view_command(
    result_path: str, html: str | None, speed: float, fps: float, robot: str | None = None
) -> int:
    """``notc-pin view RESULT [--html FILE] [--speed X] [--fps N] [--robot NAME|PATH]``.

    ``robot`` overrides the robot the result names: a catalogue name (``paper``, ``ur5``, ...) or
    a URDF path (absolute or relative to the working directory).

    With ``html``: write the self-contained playback there and print its path. Without: start a
    live viewer on localhost, print the URL to open, play, and wait until Ctrl-C (no browser is
    opened). Returns 0; bad input raises ConfigError (one line, for the CLI).
    """
    speed = check_positive("--speed [-]", speed)
    fps = _check_fps(fps)
    if html is not None:
        out = export_html(result_path, html, robot=robot, fps=fps, speed=speed)
        size = out.stat().st_size / 1e6
        print(f"wrote {out} ({size:.1f} MB): open it in a browser, no network needed")
        return 0
    # Ctrl-C stops the viewer even when started with SIGINT ignored (a background job of a
    # non-interactive shell inherits it ignored, so the wait below would never end)
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.default_int_handler)
    url = serve(result_path, speed=speed, fps=fps, robot=robot)
    print(f"meshcat viewer: open {url} in a browser (Ctrl-C to stop)", flush=True)
    try:
        while True:
            _time.sleep(1.0)
    except KeyboardInterrupt:
        print("viewer stopped", file=sys.stderr)
    finally:
        shutdown(url)
    return 0
