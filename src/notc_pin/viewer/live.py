"""A live meshcat viewer on localhost that plays a run."""

from __future__ import annotations

import contextlib
import io
import os
import re
import sys
import threading

from notc_pin.errors import ConfigError, check_positive
from notc_pin.models import RobotModel
from notc_pin.sim import Result
from notc_pin.viewer.frames import DEFAULT_FPS, frames
from notc_pin.viewer.robot import open_result, viewer_robot
from notc_pin.viewer.scene import _meshcat, build_scene

_LIVE: dict[str, object] = {}  # web URL -> meshcat.Visualizer started by serve()
_DEFAULT_WEB_PORT = 7000  # where meshcat's server starts looking for a free port
ZMQ_PROBE_TIMEOUT_S = 3.0  # [s] wait for a server given by zmq_url to answer


def _probe_zmq(zmq_url: str) -> None:
    """Raise ConfigError unless a meshcat server answers at zmq_url within ZMQ_PROBE_TIMEOUT_S.

    meshcat's own client would wait forever for a server that is not there.
    """
    import zmq

    timeout_s = ZMQ_PROBE_TIMEOUT_S
    ctx = zmq.Context.instance()
    sock = ctx.socket(zmq.REQ)
    sock.setsockopt(zmq.LINGER, 0)
    try:
        sock.connect(zmq_url)
        sock.send(b"url")
        if not sock.poll(int(timeout_s * 1000)):
            raise ConfigError(
                f"no meshcat server answers at {zmq_url}; start one with `meshcat-server`, or "
                "leave zmq_url unset to start one here"
            )
        sock.recv()
    except zmq.ZMQError as exc:
        raise ConfigError(f"cannot reach a meshcat server at {zmq_url}: {exc}") from None
    finally:
        sock.close()


def _drain(stream) -> None:
    with contextlib.suppress(Exception):
        for _ in iter(stream.readline, b""):
            pass


def _port_of(url: str) -> int | None:
    m = re.match(r"^[a-z]+://[^/:]+:(\d+)", url)
    return int(m.group(1)) if m else None


def serve(
    result: Result | str | os.PathLike,
    speed: float = 1.0,
    fps: float = DEFAULT_FPS,
    zmq_url: str | None = None,
    robot: RobotModel | str | os.PathLike | None = None,
    log=None,
) -> str:
    """Show ``result`` in a live meshcat viewer on localhost, play it, and return the URL to open.

    Without ``zmq_url``, meshcat's server is started as a child process (stopped at exit or by
    :func:`shutdown`); it listens on 127.0.0.1, taking the first free web port from 7000 and
    ZeroMQ port from 6000 (a busy port is skipped, never an error: ``log`` is told, and the
    returned URL has the port in use). With ``zmq_url`` (e.g. ``tcp://127.0.0.1:6000``), an
    already running ``meshcat-server`` is used; ConfigError if none answers there.
    Nothing opens a browser. The animation restarts whenever a browser connects.

    Args:
        robot: the nominal robot, as for :func:`~notc_pin.viewer.html.export_html`.
        log: called with one-line notes (default: print to stderr).
    """
    log = log or (lambda msg: print(msg, file=sys.stderr))
    res, folder = open_result(result)
    speed = check_positive("speed [-]", speed)
    vr = viewer_robot(res, robot, result_dir=folder)
    fr = frames(res, fps)
    meshcat = _meshcat()

    if zmq_url is not None:
        _probe_zmq(zmq_url)
    captured = io.StringIO()
    try:
        with contextlib.redirect_stdout(captured):  # meshcat prints its own URL banner
            vis = meshcat.Visualizer(zmq_url=zmq_url)
    except Exception as exc:
        details = " ".join(captured.getvalue().split())[-300:]
        raise ConfigError(
            f"the meshcat server could not start ({exc}); {details or 'no output'}"
        ) from None
    proc = getattr(vis.window, "server_proc", None)
    if proc is not None:  # meshcat never reads its server's pipes again: keep them from filling
        for stream in (proc.stdout, proc.stderr):
            if stream is not None:
                threading.Thread(target=_drain, args=(stream,), daemon=True).start()
    url = vis.url()
    port = _port_of(url)
    if zmq_url is None and port is not None and port != _DEFAULT_WEB_PORT:
        log(
            f"note: port {_DEFAULT_WEB_PORT} is taken (another viewer running?); "
            f"this viewer uses port {port}"
        )
    try:
        vis["notc_pin"].delete()
        anim = build_scene(vis, vr, fr, speed)
        vis.set_animation(anim, play=True, repetitions=1)
    except BaseException:
        _stop(vis)
        raise
    _LIVE[url] = vis
    return url


def _stop(vis) -> None:
    proc = getattr(vis.window, "server_proc", None)
    if proc is not None and proc.poll() is None:
        proc.kill()
        proc.wait()
    with contextlib.suppress(Exception):
        vis.window.zmq_socket.close(linger=0)


def shutdown(url: str | None = None) -> None:
    """Stop the live viewer serving ``url`` (all those started by :func:`serve` if None)."""
    for key in [url] if url is not None else list(_LIVE):
        vis = _LIVE.pop(key, None)
        if vis is not None:
            _stop(vis)
