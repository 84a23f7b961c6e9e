"""The logged samples an animation shows, and the true robot's geometry poses at them."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from notc_pin.errors import ConfigError, check_positive
from notc_pin.sim import Result
from notc_pin.viewer.robot import ViewerRobot

DEFAULT_FPS = 25.0
MAX_FPS = 240.0


@dataclass(frozen=True)
class Frames:
    """The logged samples the animation shows.

    Attributes:
        time: sample times [s], shape (K,), about 1/fps apart; rows of the log, not interpolated.
        index: their row numbers in the result.
        q: measured joint angles [rad] at those rows, shape (K, nv), exactly as logged.
        q_des: desired joint angles [rad], shape (K, nv), or None if the result has none.
    """

    time: np.ndarray
    index: np.ndarray
    q: np.ndarray
    q_des: np.ndarray | None


def _check_fps(fps: float) -> float:
    fps = check_positive("fps [frames/s]", fps)
    if fps > MAX_FPS:
        raise ConfigError(f"fps [frames/s] must be <= {MAX_FPS:g}, got {fps:g}")
    return fps


def frames(result: Result, fps: float = DEFAULT_FPS) -> Frames:
    """Pick the logged samples nearest to t0 + k / fps [s], k = 0, 1, ..., plus the last sample.

    A run that diverged is shown up to its last finite sample. Raises ConfigError if the result
    has no ``q`` signal, or no finite sample.
    """
    fps = _check_fps(fps)
    if "q" not in result:
        raise ConfigError(
            f"the result has no 'q' signal to play; signals: {sorted(result.signals)}"
        )
    t = result.time
    q = np.asarray(result["q"], dtype=float)
    if q.ndim == 1:
        q = q[:, None]
    q_des = None
    if "q_des" in result:
        q_des = np.asarray(result["q_des"], dtype=float).reshape(q.shape)
    ok = np.isfinite(t) & np.all(np.isfinite(q), axis=1)
    if q_des is not None:
        ok &= np.all(np.isfinite(q_des), axis=1)
    n = int(np.argmin(ok)) if not ok.all() else t.size  # up to the first bad sample
    if n == 0:
        raise ConfigError("the result has no finite sample of q to play")
    t = t[:n]
    count = int(math.floor((t[-1] - t[0]) * fps + 1e-9)) + 1
    targets = t[0] + np.arange(count) / fps
    idx = np.clip(np.searchsorted(t, targets), 1, max(n - 1, 1))
    if n > 1:
        left = idx - 1
        idx = np.where(np.abs(t[left] - targets) <= np.abs(t[idx] - targets), left, idx)
    else:
        idx = np.zeros(1, dtype=int)
    idx = np.unique(np.append(idx, n - 1))
    return Frames(
        time=t[idx].copy(),
        index=idx,
        q=q[idx].copy(),
        q_des=None if q_des is None else q_des[idx].copy(),
    )


def _configuration(model: pin.Model, q: np.ndarray) -> np.ndarray:
    """Joint angles [rad] (length nv) -> Pinocchio configuration (continuous joints use cos/sin)."""
    if model.nq == model.nv:
        return np.asarray(q, dtype=float)
    return pin.integrate(model, pin.neutral(model), np.asarray(q, dtype=float))


def geometry_transforms(robot: ViewerRobot, q: np.ndarray) -> dict[str, np.ndarray]:
    """World pose (4x4, m) of every visual geometry of the true robot at joint angles q [rad].

    The meshcat node of each geometry gets exactly this transform (without its meshScale).
    """
    data = robot.model.createData()
    gdata = robot.visual_model.createData()
    pin.forwardKinematics(robot.model, data, _configuration(robot.model, q))
    pin.updateGeometryPlacements(robot.model, data, robot.visual_model, gdata)
    return {
        g.name: np.asarray(gdata.oMg[k].homogeneous)
        for k, g in enumerate(robot.visual_model.geometryObjects)
    }


def end_effector_path(robot: ViewerRobot, qs: np.ndarray) -> np.ndarray:
    """End-effector frame origins [m], shape (K, 3), of the true robot at each row of qs [rad]."""
    fid = robot.model.getFrameId(robot.end_effector_frame)
    data = robot.model.createData()
    out = np.empty((len(qs), 3))
    for k, q in enumerate(qs):
        pin.framesForwardKinematics(robot.model, data, _configuration(robot.model, q))
        out[k] = data.oMf[fid].translation
    return out
