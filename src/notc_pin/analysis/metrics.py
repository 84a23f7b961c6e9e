"""Metrics of a result: window means and extremes, RMS errors, disturbance elimination time.

Window conventions (docs/reconstruction.md): means over [t0, t1) of the signed signal, per joint.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from notc_pin.errors import ConfigError, check_positive, check_vector
from notc_pin.sim import Result


@dataclass(frozen=True)
class Windows:
    """Read-out windows [s], each (t0, t1) with t0 < t1, or None (no such window: its metrics
    are not reported). The scenarios place them on the reference's segments
    (:func:`notc_pin.scenarios.setup.reference_segments`) when a run's duration or event changes.

    Attributes:
        dwell_before: a dwell before the disturbance step.
        ramp: the cruise part of a ramp before the step.
        dwell_after: a dwell after the step.
    """

    dwell_before: tuple[float, float] | None = (4.5, 5.0)
    ramp: tuple[float, float] | None = (2.5, 2.95)
    dwell_after: tuple[float, float] | None = (9.5, 10.0)

    def __post_init__(self) -> None:
        for name, w in self.items():
            t0, t1 = check_vector(f"Windows.{name} [s]", w, 2)
            if not (0.0 <= t0 < t1):
                raise ConfigError(f"Windows.{name} = {w!r} s must satisfy 0 <= t0 < t1")
            object.__setattr__(self, name, (t0, t1))

    def items(self):
        """(name, (t0, t1)) of the windows that are set."""
        return tuple(
            (name, w)
            for name, w in (
                ("dwell_before", self.dwell_before),
                ("ramp", self.ramp),
                ("dwell_after", self.dwell_after),
            )
            if w is not None
        )

    def check_inside(self, duration: float) -> None:
        """ConfigError unless every window ends by ``duration`` [s]."""
        for name, (_, t1) in self.items():
            if t1 > duration + 1e-9:
                raise ConfigError(
                    f"Windows.{name} ends at {t1} s, after the run's duration {duration} s"
                )


DERIVED = {"v_pd_ffc": ("v_pd", "v_ffc")}  # signal -> the logged signals it is the sum of


def series(result: Result, signal: str) -> np.ndarray:
    """A logged signal, or a derived one of :data:`DERIVED` (e.g. v_pd_ffc = v_pd + v_ffc [V])."""
    if signal in DERIVED and signal not in result:
        return sum(result[s] for s in DERIVED[signal])
    return result[signal]


def window_mean(result: Result, signal: str, t0: float, t1: float) -> np.ndarray:
    """Mean of ``signal`` over [t0, t1) [s], per joint."""
    return series(result, signal)[result.window(t0, t1)].mean(axis=0)


def window_max_abs(result: Result, signal: str, t0: float, t1: float) -> np.ndarray:
    """Largest |signal| over [t0, t1) [s], per joint."""
    return np.abs(series(result, signal)[result.window(t0, t1)]).max(axis=0)


def rms(result: Result, signal: str, t0: float | None = None, t1: float | None = None):
    """Root mean square of ``signal`` over [t0, t1) [s] (the whole run by default), per joint."""
    x = result[signal]
    if t0 is not None or t1 is not None:
        lo = result.time[0] if t0 is None else t0
        hi = result.time[-1] + 1e-6 if t1 is None else t1
        x = x[result.window(lo, hi)]
    return np.sqrt(np.mean(x**2, axis=0))


def elimination_time(
    result: Result,
    step_time: float,
    step_size: Sequence[float],
    tolerance: float = 0.05,
    horizon: float = 1.0,
    signal: str = "dist_motor",
    baseline_window: float = 0.1,
) -> np.ndarray:
    """Time after ``step_time`` [s] from which ``signal`` stays within ``tolerance`` x |step_size|
    of its mean over the ``baseline_window`` before the step, until ``step_time + horizon``.

    ``step_size`` is per joint, in the signal's unit (for the disturbance torque on the motor of a
    joint-side step tau: tau / n, N m). Returns seconds per joint; inf where it never settles.
    """
    size = np.abs(np.array(check_vector("step_size", step_size, result.nv)))
    t = result.time
    base = window_mean(result, signal, step_time - baseline_window, step_time)
    after = (t >= step_time - 1e-9) & (t < step_time + horizon - 1e-9)
    if not np.any(after):
        raise ConfigError(f"no samples after the step at {step_time} s")
    tt = t[after]
    dev = np.abs(result[signal][after] - base)
    out = np.empty(result.nv)
    for j in range(result.nv):
        outside = np.flatnonzero(dev[:, j] > tolerance * size[j])
        if outside.size == 0:
            out[j] = 0.0
        elif outside[-1] == tt.size - 1:
            out[j] = np.inf
        else:
            out[j] = tt[outside[-1] + 1] - step_time
    return out


def standard_metrics(
    result: Result,
    windows: Windows,
    step_time: float | None = None,
    step_torque: Sequence[float] | None = None,
    gear_ratios: Sequence[float] | None = None,
) -> dict:
    """The metrics every run reports; per-joint values as lists (SI units in the names)."""
    m: dict = {"status": result.status}
    t_end = float(result.time[-1])
    r = result
    for wname, (t0, t1) in windows.items():
        if t1 > t_end + 1e-6 + (r.time[1] - r.time[0]):
            continue  # a diverged run ends early
        m[f"em_mean_{wname}_rad"] = window_mean(r, "em", t0, t1).tolist()
        m[f"em_maxabs_{wname}_rad"] = window_max_abs(r, "em", t0, t1).tolist()
        m[f"dist_motor_mean_{wname}_Nm"] = window_mean(r, "dist_motor", t0, t1).tolist()
        if "v_pd" in r and "v_ffc" in r:
            m[f"v_pd_ffc_mean_{wname}_V"] = window_mean(r, "v_pd_ffc", t0, t1).tolist()
    m["em_maxabs_run_rad"] = np.abs(r["em"]).max(axis=0).tolist()
    m["rms_q_error_rad"] = rms_signal(r["q_des"] - r["q"]).tolist()
    m["max_q_error_rad"] = np.abs(r["q_des"] - r["q"]).max(axis=0).tolist()
    m["rms_em_rad"] = rms(r, "em").tolist()
    m["rms_voltage_V"] = rms(r, "voltage").tolist()
    m["peak_voltage_V"] = np.abs(r["voltage"]).max(axis=0).tolist()
    m["peak_current_A"] = np.abs(r["current"]).max(axis=0).tolist()
    supply = r.config.get("drive", {}).get("supply_voltage_V") if "v_cmd" in r else None
    if supply is not None:
        m["saturated_time_s"] = saturated_time_s(r, supply).tolist()
    if "nn_weight_norm" in r:
        m["nn_weight_norm_max"] = float(np.max(r["nn_weight_norm"]))
        m["nn_weight_norm_final"] = float(r["nn_weight_norm"][-1])
    if step_time is not None and step_torque is not None and step_time + 0.01 < t_end:
        if gear_ratios is None:
            raise ConfigError("gear_ratios are needed to scale the step to the motor side")
        size = np.abs(np.asarray(step_torque, dtype=float)) / np.asarray(gear_ratios, float)
        m["elimination_time_s"] = elimination_time(
            r, step_time, size, horizon=min(1.0, t_end - step_time)
        ).tolist()
    return m


def saturated_time_s(result: Result, supply_voltage: float | Sequence[float]) -> np.ndarray:
    """Time [s] per joint during which the command ``v_cmd`` exceeds the supply, |v_cmd| > V_s
    [V] (one number or one per joint), so the drive clips it: the count of such samples times
    the control period (each sample's command is held over one period)."""
    cmd = result["v_cmd"]
    nv = cmd.shape[1]
    if isinstance(supply_voltage, list | tuple | np.ndarray):
        vs = np.array(check_vector("supply_voltage [V]", supply_voltage, nv))
    else:
        vs = np.full(nv, check_positive("supply_voltage [V]", supply_voltage))
    t = result.time
    Ts = float(t[1] - t[0]) if t.size > 1 else 0.0
    return (np.abs(cmd) > vs).sum(axis=0) * Ts


def rms_signal(x: np.ndarray) -> np.ndarray:
    """Root mean square over time of an (N, nv) array, per column."""
    return np.sqrt(np.mean(np.asarray(x) ** 2, axis=0))


def payload_metrics(result: Result, t_attach: float) -> dict:
    """RMS joint tracking error [rad] after a payload attaches: per joint, and over all joints
    (sqrt of the mean over joints of the per-joint mean squares)."""
    import numpy as np

    w = result.window(t_attach, result.time[-1] + 1e-6)  # through the last sample
    e = result["q_des"][w] - result["q"][w]
    per = np.sqrt(np.mean(e**2, axis=0))
    return {
        "rms_q_error_after_payload_rad": per.tolist(),
        "rms_q_error_after_payload_all_rad": float(np.sqrt(np.mean(per**2))),
        "max_q_error_after_payload_rad": float(np.abs(e).max()),
    }
