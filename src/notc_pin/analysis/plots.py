"""Figures of a result, in the paper's layout (Figs. 4-10): one panel per joint, units on axes."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from notc_pin.sim.results import Result  # noqa: E402

JOINT_LABELS = ("shoulder", "elbow")


def _joint_label(result: Result, j: int) -> str:
    name = result.joint_names[j] if j < len(result.joint_names) else f"joint {j + 1}"
    return f"joint {j + 1} ({name})"


def motor_tracking(result: Result, title: str) -> plt.Figure:
    """Desired and actual motor positions (top) and motor position error e_m (bottom), per joint."""
    nv = result.nv
    fig, axes = plt.subplots(2, nv, figsize=(5.0 * nv, 6.0), sharex=True, squeeze=False)
    t = result.time
    for j in range(nv):
        ax = axes[0, j]
        ax.plot(t, result["thm_des"][:, j], "k--", lw=1.2, label="desired")
        ax.plot(t, result["thm"][:, j], "C0", lw=1.0, label="actual")
        ax.set_ylabel("motor position [rad]")
        ax.set_title(_joint_label(result, j))
        ax.legend(loc="best", fontsize=8)
        ax = axes[1, j]
        ax.plot(t, result["em"][:, j], "C3", lw=1.0)
        ax.set_ylabel("motor position error $e_m$ [rad]")
        ax.set_xlabel("time [s]")
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def _per_joint(result: Result, y: np.ndarray, ylabel: str, title: str) -> plt.Figure:
    nv = result.nv
    fig, axes = plt.subplots(1, nv, figsize=(5.0 * nv, 3.6), squeeze=False)
    for j in range(nv):
        ax = axes[0, j]
        ax.plot(result.time, y[:, j], "C0", lw=1.0)
        ax.set_title(_joint_label(result, j))
        ax.set_xlabel("time [s]")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def motor_disturbance(result: Result, title: str) -> plt.Figure:
    """Total disturbance torque on each motor's inertia [N m, motor side] (Figs. 7-8)."""
    return _per_joint(result, result["dist_motor"], "disturbance torque on motor [N m]", title)


def pd_ffc_output(result: Result, title: str) -> plt.Figure:
    """Sum of the PD and feedforward outputs [V] per motor (Figs. 9-10)."""
    y = result["v_pd"] + result["v_ffc"]
    return _per_joint(result, y, "$V_{pd} + V_{ffc}$ [V]", title)


def save(fig: plt.Figure, path: str | Path, dpi: int = 130) -> Path:
    """Write ``fig`` as PNG and close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
