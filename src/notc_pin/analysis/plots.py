"""Figures of a result, in the paper's layout (Figs. 4-10) and the views a control reader expects:
one panel per joint, units on axes, the step disturbance marked, the metric windows shaded and an
inset zoom on the step."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from notc_pin.analysis.metrics import Windows  # noqa: E402
from notc_pin.errors import ConfigError, check_finite, check_positive  # noqa: E402
from notc_pin.sim.results import Result  # noqa: E402

JOINT_LABELS = ("shoulder", "elbow")
WINDOW_COLOURS = {"dwell_before": "C2", "ramp": "C1", "dwell_after": "C4"}


@dataclass(frozen=True)
class Marks:
    """What the time axes of a run's figures mark.

    Attributes:
        event_time: time of the step disturbance [s] (a dotted line and the inset's centre), or
            None (no step: no line, no inset).
        windows: the metric read-out windows [s] (shaded), or None.
        zoom_before, zoom_after: the inset spans ``[event - zoom_before, event + zoom_after]`` [s].
    """

    event_time: float | None = None
    windows: Windows | None = None
    zoom_before: float = 0.01
    zoom_after: float = 0.04

    def __post_init__(self) -> None:
        if self.event_time is not None:
            object.__setattr__(
                self, "event_time", check_finite("Marks.event_time [s]", self.event_time)
            )
        if self.windows is not None and not isinstance(self.windows, Windows):
            raise ConfigError(f"Marks.windows must be a Windows, got {self.windows!r}")
        check_positive("Marks.zoom_before [s]", self.zoom_before)
        check_positive("Marks.zoom_after [s]", self.zoom_after)

    @property
    def zoom(self) -> tuple[float, float] | None:
        """The inset's time span [s], or None without an event."""
        if self.event_time is None:
            return None
        return (self.event_time - self.zoom_before, self.event_time + self.zoom_after)


NO_MARKS = Marks()


def _joint_label(result: Result, j: int) -> str:
    name = result.joint_names[j] if j < len(result.joint_names) else f"joint {j + 1}"
    return f"joint {j + 1} ({name})"


def mark_time_axis(ax, marks: Marks) -> None:
    """Shade the metric windows and draw the event line on a time axis."""
    if marks.windows is not None:
        for name, (t0, t1) in marks.windows.items():
            span = ax.axvspan(
                t0,
                t1,
                color=WINDOW_COLOURS.get(name, "0.5"),
                alpha=0.15,
                lw=0,
                label=f"{name} window",
            )
            span.set_gid(f"window:{name}")
    if marks.event_time is not None:
        line = ax.axvline(
            marks.event_time, color="k", ls=":", lw=1.0, label=f"step at {marks.event_time:g} s"
        )
        line.set_gid("event")


def _free_corner(ax, t: np.ndarray, ys: list[np.ndarray]) -> list[float]:
    """Inset bounds [x0, y0, w, h] (axes fraction) in the corner the curves cross least."""
    boxes = ([0.58, 0.5, 0.4, 0.36], [0.58, 0.12, 0.4, 0.36], [0.08, 0.5, 0.4, 0.36])
    (x_lo, x_hi), (y_lo, y_hi) = ax.get_xlim(), ax.get_ylim()
    xs = (np.asarray(t) - x_lo) / (x_hi - x_lo)
    scale = (y_hi - y_lo) if y_hi > y_lo else 1.0
    pad = 0.06  # curves just outside a box are hidden by its tick labels
    counts = []
    for x0, y0, w, h in boxes:
        n = 0
        for y in ys:
            yy = (np.asarray(y) - y_lo) / scale
            in_x = (xs > x0 - pad) & (xs < x0 + w + pad)
            n += int(np.count_nonzero(in_x & (yy > y0 - pad) & (yy < y0 + h + pad)))
        counts.append(n)
    return boxes[int(np.argmin(counts))]


def add_step_inset(ax, t: np.ndarray, curves, marks: Marks, settle: float | None = None):
    """An inset on ``ax`` zoomed on the step (``marks.zoom``): each (y, style, label) of ``curves``
    again, the event line, and a dashed line ``settle`` [s] after the step if given. Returns the
    inset axes, or None without an event."""
    zoom = marks.zoom
    if zoom is None:
        return None
    ax.relim()
    ax.autoscale_view()
    inset = ax.inset_axes(_free_corner(ax, t, [c[0] for c in curves]))
    inset.set_gid("step-inset")
    inset.set_in_layout(False)  # inside its panel: the layout need not measure it
    sel = (t >= zoom[0]) & (t <= zoom[1])
    for y, style, label in curves:
        inset.plot(t[sel], y[sel], style, lw=1.0, label=label)
    inset.axvline(marks.event_time, color="k", ls=":", lw=1.0)
    heading = "zoom on the step [s]"
    if settle is not None and np.isfinite(settle):
        inset.axvline(marks.event_time + settle, color="C3", ls="--", lw=0.8)
        heading += f"; settled after {1e3 * settle:.0f} ms"
    elif settle is not None:
        heading += "; never eliminated"
    inset.set_xlabel(heading, fontsize=6, labelpad=1)
    inset.set_xlim(*zoom)
    inset.tick_params(labelsize=6)
    inset.grid(True, alpha=0.3)
    inset.set_facecolor("white")
    return inset


def _legend(fig, axes) -> None:
    """One legend under the panels for the labelled curves and the marks (windows, event), so
    none covers a panel or an inset (constrained layout makes room when the figure is drawn)."""
    handles, labels = [], []
    for ax in np.ravel(axes):
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    if handles:
        ncol = min(len(handles), 4)
        fig.legend(handles, labels, loc="outside lower center", ncol=ncol, fontsize=8)


def _settle(result: Result, j: int) -> float | None:
    """Joint ``j``'s elimination time [s] from the metrics (inf: never; a saved result stores
    inf as null), or None when the run has none."""
    times = result.metrics.get("elimination_time_s")
    if not times or j >= len(times):
        return None
    return math.inf if times[j] is None else float(times[j])


def motor_tracking(result: Result, title: str, marks: Marks = NO_MARKS) -> plt.Figure:
    """Desired and actual motor positions (top) and motor position error e_m (bottom, with an
    inset on the step), per joint."""
    nv = result.nv
    fig, axes = plt.subplots(
        2, nv, figsize=(5.0 * nv, 6.4), sharex=True, squeeze=False, layout="constrained"
    )
    t = result.time
    for j in range(nv):
        ax = axes[0, j]
        ax.plot(t, result["thm_des"][:, j], "k--", lw=1.2, label="desired")
        ax.plot(t, result["thm"][:, j], "C0", lw=1.0, label="actual")
        ax.set_ylabel("motor position [rad]")
        ax.set_title(_joint_label(result, j))
        mark_time_axis(ax, marks)
        ax = axes[1, j]
        em = result["em"][:, j]
        ax.plot(t, em, "C3", lw=1.0)
        ax.set_ylabel("motor position error $e_m$ [rad]")
        ax.set_xlabel("time [s]")
        mark_time_axis(ax, marks)
        add_step_inset(ax, t, [(em, "C3", "$e_m$")], marks)
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    fig.suptitle(title)
    _legend(fig, axes)
    return fig


def _per_joint(
    result: Result, curves, ylabel: str, title: str, marks: Marks, settle: bool = False
) -> plt.Figure:
    """One panel per joint; ``curves`` is a list of ((N, nv) array, style, label)."""
    nv = result.nv
    fig, axes = plt.subplots(1, nv, figsize=(5.0 * nv, 4.0), squeeze=False, layout="constrained")
    t = result.time
    for j in range(nv):
        ax = axes[0, j]
        mine = [(y[:, j], style, label) for y, style, label in curves]
        for y, style, label in mine:
            ax.plot(t, y, style, lw=1.0, label=label if len(curves) > 1 else None)
        ax.set_title(_joint_label(result, j))
        ax.set_xlabel("time [s]")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        mark_time_axis(ax, marks)
        add_step_inset(ax, t, mine, marks, _settle(result, j) if settle else None)
    fig.suptitle(title)
    _legend(fig, axes)
    return fig


def motor_disturbance(result: Result, title: str, marks: Marks = NO_MARKS) -> plt.Figure:
    """Total disturbance torque on each motor's inertia [N m, motor side] (Figs. 7-8); the inset
    marks the elimination time of the metrics."""
    curves = [(result["dist_motor"], "C0", "disturbance torque")]
    return _per_joint(result, curves, "disturbance torque on motor [N m]", title, marks, True)


def pd_ffc_output(result: Result, title: str, marks: Marks = NO_MARKS) -> plt.Figure:
    """Sum of the PD and feedforward outputs [V] per motor (Figs. 9-10), and V_ffc alone."""
    curves = [
        (result["v_pd"] + result["v_ffc"], "C0", "$V_{pd} + V_{ffc}$"),
        (result["v_ffc"], "C1--", "$V_{ffc}$"),
    ]
    return _per_joint(result, curves, "voltage [V]", title, marks)


def error_overlay(
    results: Mapping[str, Result],
    title: str,
    marks: Marks = NO_MARKS,
    levels: Mapping[str, float] | None = None,
) -> plt.Figure:
    """|e_m| [rad, motor side] of several runs (e.g. with and without NOTC) on a log scale, with
    horizontal lines at ``levels`` (label -> |e_m| [rad], e.g. a published bound)."""
    runs = list(results.items())
    if not runs:
        raise ConfigError("error_overlay needs at least one result")
    first = runs[0][1]
    nv = first.nv
    fig, axes = plt.subplots(1, nv, figsize=(5.0 * nv, 4.0), squeeze=False, layout="constrained")
    for j in range(nv):
        ax = axes[0, j]
        for k, (label, r) in enumerate(runs):
            y = np.abs(r["em"][:, j])
            ax.plot(r.time, np.where(y > 0, y, np.nan), f"C{k}", lw=0.8, label=label)
        for k, (label, level) in enumerate((levels or {}).items()):
            line = ax.axhline(level, color=f"C{3 + k}", ls="--", lw=0.9, label=label)
            line.set_gid(f"level:{label}")
        ax.set_yscale("log")
        ax.set_title(_joint_label(first, j))
        ax.set_xlabel("time [s]")
        ax.set_ylabel("$|e_m|$ [rad] (log scale)")
        ax.grid(True, which="both", alpha=0.3)
        mark_time_axis(ax, marks)
    fig.suptitle(title)
    _legend(fig, axes)
    return fig


def notc_signals(result: Result, title: str, marks: Marks = NO_MARKS) -> plt.Figure:
    """The network's output V_nn [V] per joint and the norm of its weights [-]."""
    missing = [s for s in ("v_nn", "nn_weight_norm") if s not in result]
    if missing:
        raise ConfigError(f"the result has no NOTC signals {missing} (not a NOTC run)")
    nv = result.nv
    fig, axes = plt.subplots(
        1, nv + 1, figsize=(4.6 * (nv + 1), 4.0), squeeze=False, layout="constrained"
    )
    t = result.time
    for j in range(nv):
        ax = axes[0, j]
        v = result["v_nn"][:, j]
        ax.plot(t, v, "C2", lw=1.0)
        ax.set_title(_joint_label(result, j))
        ax.set_ylabel("network output $V_{nn}$ [V]")
        mark_time_axis(ax, marks)
        add_step_inset(ax, t, [(v, "C2", "$V_{nn}$")], marks)
    ax = axes[0, nv]
    ax.plot(t, result["nn_weight_norm"], "C5", lw=1.0)
    ax.set_title("network weights")
    ax.set_ylabel("norm of weights and biases [-]")
    mark_time_axis(ax, marks)
    for ax in axes.flat:
        ax.set_xlabel("time [s]")
        ax.grid(True, alpha=0.3)
    fig.suptitle(title)
    _legend(fig, axes)
    return fig


def supply_voltage(result: Result) -> np.ndarray | None:
    """The drive's supply V_s [V] per motor from the run's record, or None (no drive or no
    supply limit)."""
    vs = result.config.get("drive", {}).get("supply_voltage_V")
    if vs is None:
        return None
    return np.broadcast_to(np.asarray(vs, dtype=float), (result.nv,)).copy()


def voltage_supply(result: Result, title: str, marks: Marks = NO_MARKS) -> plt.Figure:
    """Applied motor voltage [V] against the commanded one and the +-supply lines of the drive;
    a run without a drive (or without a supply limit) says so on each panel."""
    nv = result.nv
    fig, axes = plt.subplots(1, nv, figsize=(5.0 * nv, 4.0), squeeze=False, layout="constrained")
    t = result.time
    vs = supply_voltage(result)
    for j in range(nv):
        ax = axes[0, j]
        if "v_cmd" in result:
            ax.plot(t, result["v_cmd"][:, j], "C1--", lw=0.8, label="commanded $V_c$")
        ax.plot(t, result["voltage"][:, j], "C0", lw=1.0, label="applied $V$")
        if vs is not None:
            for sign in (1.0, -1.0):
                line = ax.axhline(sign * vs[j], color="C3", ls="-.", lw=1.0)
                line.set_gid("supply+" if sign > 0 else "supply-")
            ax.plot([], [], "C3-.", label=f"supply $\\pm V_s$ = $\\pm${vs[j]:g} V")
        else:
            what = "no drive" if "drive" not in result.config else "drive without a supply limit"
            ax.text(
                0.5,
                0.97,
                f"{what}: the voltage is not limited",
                transform=ax.transAxes,
                ha="center",
                va="top",
                fontsize=8,
                gid="no-supply",
                bbox={"facecolor": "white", "alpha": 0.8, "lw": 0},
            )
        ax.set_title(_joint_label(result, j))
        ax.set_xlabel("time [s]")
        ax.set_ylabel("motor voltage [V]")
        ax.grid(True, alpha=0.3)
        mark_time_axis(ax, marks)
    fig.suptitle(title)
    _legend(fig, axes)
    return fig


def joint_error(results: Mapping[str, Result], title: str, marks: Marks = NO_MARKS) -> plt.Figure:
    """Joint-side tracking error q_des - q [rad], one row per run, one column per joint."""
    runs = list(results.items())
    if not runs:
        raise ConfigError("joint_error needs at least one result")
    nv = runs[0][1].nv
    fig, axes = plt.subplots(
        len(runs),
        nv,
        figsize=(5.0 * nv, 3.0 * len(runs) + 0.8),
        sharex=True,
        squeeze=False,
        layout="constrained",
    )
    for i, (label, r) in enumerate(runs):
        e = r["q_des"] - r["q"]
        for j in range(nv):
            ax = axes[i, j]
            ax.plot(r.time, e[:, j], "C0", lw=1.0)
            ax.set_title(f"{label}: {_joint_label(r, j)}", fontsize=10)
            ax.set_ylabel("joint error $q_d - q$ [rad]")
            ax.grid(True, alpha=0.3)
            mark_time_axis(ax, marks)
            add_step_inset(ax, r.time, [(e[:, j], "C0", "$q_d - q$")], marks)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    fig.suptitle(title)
    _legend(fig, axes)
    return fig


def save(fig: plt.Figure, path: str | Path, dpi: int = 130) -> Path:
    """Write ``fig`` as PNG and close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
