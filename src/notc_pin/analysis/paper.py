"""The paper's reproduction: which run each figure needs, the paper's numbers beside ours, the report.

Numbers and read-out windows are those of docs/reconstruction.md. ``target`` is what a faithful
reconstruction gives (the acceptance values of the reproduction, +-10 %); ``paper`` is the value the
paper states.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from notc_pin.analysis import plots
from notc_pin.sim import Result

# figure number -> (scenario, plot function, title)
FIGURES: dict[int, tuple[str, Callable, str]] = {
    4: ("ct-structured", plots.motor_tracking, "Fig. 4: CT control, structured uncertainty"),
    5: (
        "ct-disturbed",
        plots.motor_tracking,
        "Fig. 5: CT control, structured + unstructured uncertainty (2 N m step at 5 s)",
    ),
    6: ("notc-disturbed", plots.motor_tracking, "Fig. 6: CT control with NOTC"),
    7: (
        "ct-disturbed",
        plots.motor_disturbance,
        "Fig. 7: disturbance torques on the motors, no NOTC",
    ),
    8: (
        "notc-disturbed",
        plots.motor_disturbance,
        "Fig. 8: disturbance torques on the motors, NOTC",
    ),
    9: ("ct-disturbed", plots.pd_ffc_output, "Fig. 9: PD + FFC outputs before adding NOTC"),
    10: ("notc-disturbed", plots.pd_ffc_output, "Fig. 10: PD + FFC outputs after adding NOTC"),
}


@dataclass(frozen=True)
class PaperNumber:
    """One number the paper states, and where we read ours.

    Attributes:
        quantity: what it is, with unit.
        scenario: the run that gives it.
        metric: key in the run's metrics (a per-joint list).
        paper: the paper's (shoulder, elbow) values.
        target: a faithful reconstruction's (shoulder, elbow) values, checked within 10 %, or None.
        limit: for NOTC claims, an upper bound on abs(ours) instead of a target, or None.
    """

    quantity: str
    scenario: str
    metric: str
    paper: tuple[float, float]
    target: tuple[float, float] | None = None
    limit: float | None = None


PAPER_NUMBERS: tuple[PaperNumber, ...] = (
    PaperNumber(
        "no NOTC: e_m in dwell [rad] (Fig. 4)",
        "ct-structured",
        "em_mean_dwell_before_rad",
        (0.5, 0.04),
        (0.50, 0.040),
    ),
    PaperNumber(
        "no NOTC: e_m in ramp [rad] (Fig. 4)", "ct-structured", "em_mean_ramp_rad", (0.5, 0.12)
    ),
    PaperNumber(
        "no NOTC: disturbance torque on motor, before 5 s [N m] (Fig. 7)",
        "ct-disturbed",
        "dist_motor_mean_dwell_before_Nm",
        (-0.05, -0.005),
        (-0.050, -0.0050),
    ),
    PaperNumber(
        "no NOTC: disturbance torque on motor, after 5 s [N m] (Fig. 7)",
        "ct-disturbed",
        "dist_motor_mean_dwell_after_Nm",
        (-0.07, -0.014),
        (-0.072, -0.0144),
    ),
    PaperNumber(
        "no NOTC: V_pd + V_ffc before 5 s [V] (Fig. 9)",
        "ct-disturbed",
        "v_pd_ffc_mean_dwell_before_V",
        (3.8, 0.4),
        (3.7, 0.38),
    ),
    PaperNumber(
        "no NOTC: V_pd + V_ffc after 5 s [V] (Fig. 9)",
        "ct-disturbed",
        "v_pd_ffc_mean_dwell_after_V",
        (5.4, 1.06),
        (5.35, 1.07),
    ),
    PaperNumber(
        "NOTC: max abs(e_m) in dwell before 5 s [rad] (Fig. 6)",
        "notc-disturbed",
        "em_maxabs_dwell_before_rad",
        (0.006, 0.006),
        limit=0.006,
    ),
    PaperNumber(
        "NOTC: max abs(e_m) in ramp [rad] (Fig. 6)",
        "notc-disturbed",
        "em_maxabs_ramp_rad",
        (0.006, 0.006),
        limit=0.006,
    ),
    PaperNumber(
        "NOTC: max abs(e_m) in dwell after 5 s [rad] (Fig. 6)",
        "notc-disturbed",
        "em_maxabs_dwell_after_rad",
        (0.006, 0.006),
        limit=0.006,
    ),
    PaperNumber(
        "NOTC: max abs(e_m) over the whole run, transients included [rad] (Fig. 6)",
        "notc-disturbed",
        "em_maxabs_run_rad",
        (0.006, 0.006),
    ),
    PaperNumber(
        "NOTC: time to eliminate the 5 s step [s] (Fig. 8)",
        "notc-disturbed",
        "elimination_time_s",
        (0.009, 0.009),
        limit=0.015,
    ),
    PaperNumber(
        "NOTC: V_pd + V_ffc after 5 s [V] (Fig. 10)",
        "notc-disturbed",
        "v_pd_ffc_mean_dwell_after_V",
        (0.006, 0.006),
    ),
)

CONTRADICTIONS = """\
- Table I is garbled in the source text; we read it as in docs/reconstruction.md (controller uses the
  inaccurate values, the true plant the accurate ones). The gear ratios, PD gains, reference,
  control period and disturbance sign are not given; ours are the reconstruction described there.
- An error of 0.006 rad together with a PD output of 0.006 V (Fig. 10) implies Kp near 1 V/rad, not
  the 7-9 V/rad that the no-NOTC numbers require (V_pd / e_m = 3.7 V / 0.5 rad).
- The network integrates the PD output (feedback-error learning), so in dwells the true steady-state
  error is far below 0.006 rad; 0.006-sized errors appear only as transients at segment changes.
  We therefore check 0.006 rad as an upper bound on |e_m| in each window, not as a value to match.
- The elbow's response to the same 2 N m step is less than half the shoulder's, which forces
  unequal gear ratios (88 and 210 here).
- The captions of Figs. 9 and 10 are the same ("after adding the NOTC"); the text says Fig. 9 is
  before adding it, which is how we plot it.
"""


def _fmt(x: float) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    if math.isinf(x):
        return "never"
    if x == 0:
        return "0"
    return f"{x:.3g}" if abs(x) >= 1e-3 else f"{x:.2e}"


def compare(results: dict[str, Result]) -> list[dict]:
    """Each paper number beside ours, with a verdict: 'ok', 'off' (target missed) or '-'."""
    rows = []
    for pn in PAPER_NUMBERS:
        ours = results[pn.scenario].metrics.get(pn.metric)
        if ours is None:
            ours = [math.nan, math.nan]
        ours = [math.inf if v is None else float(v) for v in ours]
        verdict = "-"
        if pn.target is not None:
            ok = all(abs(o - t) <= 0.10 * abs(t) for o, t in zip(ours, pn.target, strict=True))
            verdict = "ok" if ok else "off"
        elif pn.limit is not None:
            verdict = "ok" if all(abs(o) <= pn.limit for o in ours) else "off"
        rows.append({"number": pn, "ours": ours, "verdict": verdict})
    return rows


def report_markdown(results: dict[str, Result], seconds: dict[str, float] | None = None) -> str:
    """The reproduction report: the comparison table, the contradictions, the runs."""
    lines = [
        "# NOTC reproduction report",
        "",
        "Shoulder / elbow values. `target` is a faithful reconstruction's value (checked within "
        "10 %); for the NOTC claims, `target` is an upper bound on abs(ours).",
        "",
        "| quantity | paper | target | ours | check |",
        "|---|---|---|---|---|",
    ]
    for row in compare(results):
        pn = row["number"]
        paper = " / ".join(_fmt(v) for v in pn.paper)
        if pn.target is not None:
            target = " / ".join(_fmt(v) for v in pn.target)
        elif pn.limit is not None:
            target = f"<= {_fmt(pn.limit)}"
        else:
            target = ""
        ours = " / ".join(_fmt(v) for v in row["ours"])
        lines.append(f"| {pn.quantity} | {paper} | {target} | {ours} | {row['verdict']} |")
    lines += ["", "## Contradictions in the paper", "", CONTRADICTIONS, "## Runs", ""]
    for name, res in results.items():
        sc = res.config.get("scenario", {})
        extra = f", {seconds[name]:.1f} s wall" if seconds and name in seconds else ""
        lines.append(f"- `{name}`: {sc.get('description', '')} (status {res.status}{extra})")
    lines.append("")
    return "\n".join(lines)


def write_figure(number: int, results: dict[str, Result], out_dir: str | Path) -> Path:
    """Draw paper figure ``number`` (4-10) from the results and write ``fig{number:02d}.png``."""
    scenario, fn, title = FIGURES[number]
    return plots.save(fn(results[scenario], title), Path(out_dir) / f"fig{number:02d}.png")
