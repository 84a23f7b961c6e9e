"""Metrics on synthetic results whose answers are known by construction."""

import math

import numpy as np
import pytest

from notc_pin.analysis.metrics import (
    Windows,
    elimination_time,
    payload_metrics,
    rms,
    rms_signal,
    standard_metrics,
    window_max_abs,
    window_mean,
)
from notc_pin.errors import ConfigError
from notc_pin.sim import Result

TS = 1e-3  # s


def result_of(signal: np.ndarray, name: str = "dist_motor", **more) -> Result:
    t = np.arange(signal.shape[0]) * TS
    return Result(t, {name: signal, **more}, ("j1", "j2"))


def settling(t_step: float, t_back: float, size: float, n: int = 3001, base=(0.1, -0.2)):
    """A disturbance that jumps by ``size`` at t_step and returns to its base exactly at t_back:
    outside the 5 % band on [t_step, t_back), inside from the sample at t_back on."""
    t = np.arange(n) * TS
    y = np.tile(np.asarray(base, float), (n, 1))
    inside = (t >= t_step - 1e-12) & (t < t_back - 1e-12)
    y[inside] += size
    return y


def test_crossing_is_the_first_sample_back_inside_the_band():
    # steps 0.5 N m at 1.0 s; back at 1.009 s on joint 1, 1.010 s on joint 2
    y = settling(1.0, 1.009, 0.5)
    y[:, 1] = settling(1.0, 1.010, 0.5)[:, 1]
    out = elimination_time(result_of(y), 1.0, [0.5, 0.5])
    np.testing.assert_allclose(out, [0.009, 0.010], rtol=0, atol=1e-12)


def test_a_signal_that_never_leaves_the_band_takes_zero():
    y = settling(1.0, 1.0, 0.0)
    y[1000:1100] += 0.04 * 0.5  # 4 % of the step: inside the 5 % band
    assert elimination_time(result_of(y), 1.0, [0.5, 0.5]).tolist() == [0.0, 0.0]


def test_a_signal_that_never_settles_is_infinite():
    y = settling(1.0, 9.0, 0.5)  # still outside at the end of the horizon
    out = elimination_time(result_of(y), 1.0, [0.5, 0.5], horizon=1.0)
    assert np.all(np.isinf(out))


def test_crossing_at_the_step_sample_itself():
    # outside only at the step sample: back inside from the next sample, one period later
    y = settling(1.0, 1.0 + TS, 0.5)
    np.testing.assert_allclose(elimination_time(result_of(y), 1.0, [0.5, 0.5]), [TS, TS])


def test_band_scales_with_the_step_and_tolerance():
    y = settling(1.0, 1.02, 0.1)  # deviation 0.1 for 20 ms
    # 0.1 is inside a 5 % band of a step of 3 (0.15) but outside that of a step of 1 (0.05)
    out = elimination_time(result_of(y), 1.0, [3.0, 1.0])
    np.testing.assert_allclose(out, [0.0, 0.02], atol=1e-12)
    out = elimination_time(result_of(y), 1.0, [1.0, 1.0], tolerance=0.2)
    assert out.tolist() == [0.0, 0.0]


def test_baseline_is_the_mean_before_the_step():
    y = settling(1.0, 1.01, 0.5, base=(0.3, 0.3))
    y[900:1000] += np.linspace(-0.01, 0.01, 100)[:, None]  # zero-mean ripple before the step
    np.testing.assert_allclose(elimination_time(result_of(y), 1.0, [0.5, 0.5]), [0.01, 0.01])


def test_no_samples_after_the_step_is_refused():
    with pytest.raises(ConfigError, match="after the run"):
        elimination_time(result_of(settling(1.0, 1.01, 0.5)), 5.0, [0.5, 0.5])


def test_window_mean_and_max_abs_use_half_open_windows():
    t = np.arange(11) * 0.1
    y = np.stack([t, -2 * t], axis=1)
    r = Result(t, {"em": y}, ("a", "b"))
    # [0.2, 0.5): samples 0.2, 0.3, 0.4
    np.testing.assert_allclose(window_mean(r, "em", 0.2, 0.5), [0.3, -0.6])
    np.testing.assert_allclose(window_max_abs(r, "em", 0.2, 0.5), [0.4, 0.8])


def test_rms_of_a_sine_over_whole_periods():
    t = np.arange(4000) * TS  # four periods of 1 Hz
    y = np.stack([np.sin(2 * np.pi * t), 3 * np.cos(2 * np.pi * t)], axis=1)
    r = Result(t, {"em": y}, ("a", "b"))
    np.testing.assert_allclose(rms(r, "em"), [1 / math.sqrt(2), 3 / math.sqrt(2)], rtol=1e-9)
    np.testing.assert_allclose(rms_signal(y), rms(r, "em"), rtol=0, atol=0)


def test_payload_metrics_after_the_attach_time():
    t = np.arange(1001) * TS
    q_des = np.zeros((t.size, 2))
    q = np.zeros((t.size, 2))
    q[t >= 0.5, 0] = 0.02  # joint 1 off by 0.02 rad after 0.5 s, joint 2 on target
    m = payload_metrics(Result(t, {"q_des": q_des, "q": q}, ("a", "b")), 0.5)
    np.testing.assert_allclose(m["rms_q_error_after_payload_rad"], [0.02, 0.0])
    assert m["rms_q_error_after_payload_all_rad"] == pytest.approx(0.02 / math.sqrt(2))
    assert m["max_q_error_after_payload_rad"] == pytest.approx(0.02)


def test_standard_metrics_scale_the_joint_step_to_the_motor_side():
    n = np.array([88.0, 210.0])
    tau = np.array([-2.0, -2.0])  # joint side [N m]; on the motor tau / n
    y = settling(5.0, 5.008, tau / n, n=10001)
    T = np.arange(10001) * TS
    z = np.zeros((T.size, 2))
    res = Result(
        T,
        {"dist_motor": y, "em": z, "q_des": z, "q": z, "voltage": z, "current": z},
        ("a", "b"),
    )
    m = standard_metrics(res, Windows(), step_time=5.0, step_torque=tau, gear_ratios=n)
    np.testing.assert_allclose(m["elimination_time_s"], [0.008, 0.008], atol=1e-12)
    np.testing.assert_allclose(m["dist_motor_mean_dwell_after_Nm"], [0.1, -0.2], atol=1e-12)


def test_windows_for_a_new_duration():
    w = Windows()
    assert w.for_duration(10.0) is w
    assert w.for_duration(6.0) == Windows((4.5, 5.0), (2.5, 2.95), (5.5, 6.0))
    assert w.for_duration(3.0) == Windows((2.5, 3.0), (2.5, 2.95), (2.5, 3.0))
    with pytest.raises(ConfigError, match="duration"):
        w.for_duration(0.0)
