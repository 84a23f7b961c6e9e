"""The fixed-step loop (sim/loop.py) on one joint whose closed loop is derived by hand.

One revolute joint about z without gravity, a Table I motor: x = (q, q', i) obeys the linear
x' = A x + b V (I q'' = n K i - n^2 B q', L i' = V - R i - K_b n q', I = link + n^2 J_m), so RK4
of step h is exactly x+ = T x + s V (T = sum_k (hA)^k / k!, k <= 4; s = h sum_k (hA)^k / (k+1)!
b, k <= 3), and a control period of m sub-steps with V held is x+ = T^m x + (sum_j T^j) s V.
The loop's log is checked row by row against that recursion, with the controller's law
evaluated on the hand-propagated state.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest
from mech_helpers import one_joint

from notc_pin.control import Controller
from notc_pin.errors import ConfigError, SimulationDiverged
from notc_pin.models import MotorBank, RampDwellReference, paper_motor
from notc_pin.sim import MeasurementNoise, Plant, SensorSpec, SimulationSettings, simulate
from notc_pin.sim.loop import _check_bounds, _first_bad_rows

TS, H = 1e-3, 2e-4
INERTIA = 0.3  # kg m^2, the link about its axis
MOTOR = paper_motor(True, 88.0)
Q_DES = 0.2  # rad, the reference (at rest)


def _one_joint() -> pin.Model:
    return one_joint(INERTIA)


def _plant(electrical=True) -> Plant:
    return Plant(_one_joint(), MotorBank([MOTOR]), electrical=electrical)


def _linear(electrical=True):
    """(A, b) of x' = A x + b V, by hand."""
    m = MOTOR
    inertia = INERTIA + m.n**2 * m.J_m
    if electrical:
        A = np.array(
            [
                [0.0, 1.0, 0.0],
                [0.0, -(m.n**2) * m.B_m / inertia, m.n * m.K_m / inertia],
                [0.0, -m.K_b * m.n / m.L, -m.R / m.L],
            ]
        )
        return A, np.array([0.0, 0.0, 1.0 / m.L])
    # reduced: i = (V - K_b n q') / R
    damp = (m.n**2 * m.B_m + m.n * m.K_m * m.K_b * m.n / m.R) / inertia
    return np.array([[0.0, 1.0], [0.0, -damp]]), np.array([0.0, m.n * m.K_m / (m.R * inertia)])


def _period(electrical=True, m=5):
    """(Phi, gam): one control period of m RK4 sub-steps of h with V held."""
    A, b = _linear(electrical)
    n = A.shape[0]
    hA, eye = H * A, np.eye(A.shape[0])
    T = eye + hA + hA @ hA / 2 + hA @ hA @ hA / 6 + hA @ hA @ hA @ hA / 24
    s = H * (eye + hA / 2 + hA @ hA / 6 + hA @ hA @ hA / 24) @ b
    Phi, gam = np.eye(n), np.zeros(n)
    for _ in range(m):
        Phi, gam = T @ Phi, T @ gam + s
    return Phi, gam


class Law(Controller):
    """V = c - kp n (q - q*) - kd n q' [V] (``law`` may replace it); records every call, logs
    the voltage as ``u`` (its compensation signal) and the call count as ``calls``."""

    signal_names = ("u",)
    scalar_signal_names = ("calls",)
    compensation_signals = ("u",)

    def __init__(self, law=None, nv=1):
        super().__init__(nv)
        n = MOTOR.n
        self.law = law or (lambda t, q, v: 0.3 - 2.0 * n * (q - 0.25) - 0.05 * n * v)
        self.seen, self.resets, self.prepared = [], 0, None

    def prepare(self, times):
        self.prepared = np.array(times)

    def reset(self):
        self.resets += 1
        for a in self.signals.values():
            a[...] = 0.0

    def step(self, t, q, v):
        self.seen.append((t, np.array(q), np.array(v)))
        V = np.asarray(self.law(t, q, v), dtype=float)
        self.signals["u"][...] = V
        self.signals["calls"][0] += 1.0
        return V

    def describe(self):
        return {"type": "Law", "kp": 2.0}


def _reference(q=Q_DES, nq=1):
    return RampDwellReference((q,) * nq, ())


def _settings(duration=0.1, **kw):
    return SimulationSettings(duration=duration, Ts=TS, h=H, **kw)


@pytest.mark.parametrize("electrical", [True, False])
def test_the_log_is_the_zero_order_hold_of_the_law_over_rk4_sub_steps(electrical):
    plant, ctl = _plant(electrical), Law()
    res = simulate(plant, ctl, _reference(), _settings(), q0=np.array([0.1]))
    N = 100
    m = MOTOR
    Phi, gam = _period(electrical)
    A, b = _linear(electrical)
    # start at rest at q0 with the current at V0 / R, V0 the law at t = 0 (from rest)
    V0 = ctl.law(0.0, np.array([0.1]), np.zeros(1))[0]
    x = np.array([0.1, 0.0, V0 / m.R]) if electrical else np.array([0.1, 0.0])
    xs, Vs = [], []
    for k in range(N + 1):
        V = ctl.law(k * TS, x[:1], x[1:2])[0]
        xs.append(x)
        Vs.append(V)
        x = Phi @ x + gam * V
    xs, Vs = np.array(xs), np.array(Vs)
    np.testing.assert_array_equal(res.time, np.arange(N + 1) * TS)
    np.testing.assert_allclose(res["q"][:, 0], xs[:, 0], rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(res["dq"][:, 0], xs[:, 1], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(res["voltage"][:, 0], Vs, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(res["u"][:, 0], Vs, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(res["thm"][:, 0], m.n * xs[:, 0], rtol=1e-10)
    current = xs[:, 2] if electrical else (Vs - m.K_b * m.n * xs[:, 1]) / m.R
    np.testing.assert_allclose(res["current"][:, 0], current, rtol=1e-9, atol=1e-12)
    # the load torque is the link's I q'' (no gravity, no external torque), q'' at every row
    # (the last one too) from the hand model
    acc = np.array([(A @ xk + b * Vk)[1] for xk, Vk in zip(xs, Vs, strict=True)])
    np.testing.assert_allclose(res["tau_load"][:, 0], INERTIA * acc, rtol=1e-8, atol=1e-10)
    dist = m.K_m / m.R * Vs - INERTIA * acc / m.n
    np.testing.assert_allclose(res["dist_motor"][:, 0], dist, rtol=1e-8, atol=1e-10)
    np.testing.assert_array_equal(res["tau_ext"], np.zeros((N + 1, 1)))
    # the reference: q_d, q_d' (and the motor side n q_d)
    np.testing.assert_array_equal(res["q_des"], np.full((N + 1, 1), Q_DES))
    np.testing.assert_array_equal(res["dq_des"], np.zeros((N + 1, 1)))
    np.testing.assert_allclose(res["thm_des"], np.full((N + 1, 1), m.n * Q_DES), rtol=1e-15)
    # the controller: prepared on the grid, reset after the initial command, called once per
    # row with the logged state, its scalar signal logged
    np.testing.assert_array_equal(ctl.prepared, res.time)
    assert ctl.resets == 2 and len(ctl.seen) == N + 2
    assert ctl.seen[0][0] == 0.0 and ctl.seen[0][1][0] == 0.1 and ctl.seen[0][2][0] == 0.0
    np.testing.assert_array_equal([s[0] for s in ctl.seen[1:]], res.time)
    np.testing.assert_array_equal(np.array([s[1] for s in ctl.seen[1:]]), res["q"])
    np.testing.assert_array_equal(np.array([s[2] for s in ctl.seen[1:]]), res["dq"])
    np.testing.assert_array_equal(res["calls"], np.arange(1, N + 2))
    assert res.status == "ok" and res.message == "" and res.joint_names == ("j",)
    assert "q_meas" not in res.signals and "v_cmd" not in res.signals


def test_the_start_defaults_to_the_reference_and_the_config_is_complete():
    plant, ctl = _plant(), Law()
    res = simulate(plant, ctl, _reference(), _settings(0.02), config={"name": "x", "a": 1})
    assert res["q"][0, 0] == Q_DES and res["dq"][0, 0] == 0.0
    V0 = ctl.law(0.0, np.array([Q_DES]), np.zeros(1))[0]
    assert res["current"][0, 0] == pytest.approx(V0 / MOTOR.R, rel=1e-14)
    assert res.config == {
        "settings": {"duration_s": 0.02, "Ts_s": TS, "h_s": H},
        "controller": {"type": "Law", "kp": 2.0},
        "electrical_model": True,
        "measurement_noise": None,
        "name": "x",
        "a": 1,
    }
    # the caller's config is merged last (it may override a key)
    res = simulate(plant, Law(), _reference(), _settings(0.02), config={"electrical_model": 0})
    assert res.config["electrical_model"] == 0
    res = simulate(
        _plant(False),
        Law(),
        _reference(),
        _settings(0.02),
        noise=MeasurementNoise(0.0, 3),
        sensors=SensorSpec(),
    )
    assert res.config["electrical_model"] is False
    assert res.config["measurement_noise"] == {"q_std_rad": 0.0, "seed": 3}
    assert res.config["sensors"] == SensorSpec().describe() and "drive" not in res.config
    assert "q_meas" not in res.signals  # zero noise: nothing measured apart


def test_noise_alone_gives_the_controller_q_plus_the_seeded_draw():
    plant, ctl = _plant(), Law()
    res = simulate(plant, ctl, _reference(), _settings(0.05), noise=MeasurementNoise(1e-3, 5))
    draws = np.random.default_rng(5).normal(0.0, 1e-3, size=(51, 1))
    np.testing.assert_array_equal(res["q_meas"], res["q"] + draws)
    np.testing.assert_array_equal(np.array([s[1] for s in ctl.seen[1:]]), res["q_meas"])
    np.testing.assert_array_equal(np.array([s[2] for s in ctl.seen[1:]]), res["dq"])
    # the initial command is computed from the exact start
    assert ctl.seen[0][1][0] == Q_DES
    np.testing.assert_allclose(
        res["voltage"][:, 0], [ctl.law(0, q, v)[0] for _, q, v in ctl.seen[1:]], rtol=1e-14
    )
    assert res.config["measurement_noise"] == {"q_std_rad": 1e-3, "seed": 5}


def test_progress_is_reported_every_hundredth_and_at_the_end():
    seen = []
    simulate(_plant(), Law(), _reference(), _settings(0.2), progress=seen.append)
    N = 200  # every N // 100 = 2 rows, then 1 at the end
    assert seen == [k / N for k in range(0, N, 2)] + [1.0]
    seen = []
    simulate(_plant(), Law(), _reference(), _settings(0.05), progress=seen.append)
    assert seen == [k / 50 for k in range(50)] + [1.0]  # fewer than 100 rows: every row


def test_a_run_that_leaves_its_bounds_stops_at_the_first_bad_row():
    """From row 73 the law asks for 2e4 V (bound 1e4 V): the log ends at row 73, the message
    names the joint, the value, the bound and the time; the loop does not go on to the end."""
    ctl = Law(lambda t, q, v: np.array([2e4 if t >= 0.073 - 1e-12 else 0.5]))
    res = simulate(_plant(), ctl, _reference(), _settings(0.5))
    assert res.status == "diverged" and res.time.size == 74
    assert res.message == (
        "motor of joint 'j' voltage 2e+04 V exceeds max_voltage=10000.0 V at t=0.0730 s"
    )
    assert np.all(np.abs(res["voltage"][:-1]) <= 1e4) and res["voltage"][-1, 0] == 2e4
    assert len(ctl.seen) < 200  # stopped long before the 501 rows of the run
    # out of bounds from the start (row 0), or only at the last row: caught too
    first = simulate(_plant(), Law(lambda t, q, v: np.array([2e4])), _reference(), _settings(0.1))
    assert first.status == "diverged" and first.time.size == 1
    assert first.message.endswith("at t=0.0000 s")
    last = Law(lambda t, q, v: np.array([2e4 if t >= 0.1 - 1e-12 else 0.5]))
    late = simulate(_plant(), last, _reference(), _settings(0.1))
    assert late.status == "diverged" and late.time.size == 101
    # a bound met exactly is no divergence
    at = simulate(
        _plant(), Law(lambda t, q, v: np.array([2.0])), _reference(), _settings(0.06, max_voltage=2)
    )
    assert at.status == "ok" and at.time.size == 61


def test_mismatched_sizes_are_refused():
    with pytest.raises(ConfigError, match="^controller has 2 joints, the plant has 1$"):
        simulate(_plant(), Law(nv=2), _reference(), _settings())
    with pytest.raises(ConfigError, match="^reference has 2 joints, the plant has 1$"):
        simulate(_plant(), Law(), _reference(nq=2), _settings())


def test_measurement_noise_and_settings_refuse_bad_values():
    for q_std in (-1e-3, math.nan, math.inf):
        with pytest.raises(ConfigError, match=r"^MeasurementNoise.q_std must be a finite number"):
            MeasurementNoise(q_std=q_std)
    with pytest.raises(ConfigError, match="^MeasurementNoise.seed must be an integer, got 1.5"):
        MeasurementNoise(1e-3, 1.5)
    assert MeasurementNoise() == MeasurementNoise(0.0, 0)
    for field, unit in (("max_speed", "rad/s"), ("max_voltage", "V"), ("max_current", "A")):
        with pytest.raises(ConfigError, match=rf"^{field} \({unit}\) must be > 0"):
            SimulationSettings(**{field: 0.0})
    # a duration off a multiple of Ts by rounding (1e-9 relative) is accepted, more is not
    assert SimulationSettings(duration=2.0 + 1e-9).control_steps == 2000
    with pytest.raises(ConfigError, match="must be a multiple of Ts"):
        SimulationSettings(duration=2.0 + 1e-8)
    s = SimulationSettings()  # the paper's timing: 10 s at Ts = 1 ms, five sub-steps of 0.2 ms
    assert (s.duration, s.Ts, s.h, s.substeps, s.control_steps) == (10.0, 1e-3, 2e-4, 5, 10000)
    assert (s.max_current, s.max_speed, s.max_voltage) == (1e3, 1e3, 1e4)
    # a duration that is a multiple of Ts up to rounding is accepted (0.3 / 1e-3 = 299.99...)
    assert SimulationSettings(duration=0.3).control_steps == 300


def _bounds_plant(electrical=True):
    return SimpleNamespace(nq=2, nv=2, electrical=electrical, joint_names=("a", "b"))


def test_first_bad_rows_per_run_by_hand():
    """States (N + 1, B, nx) with x = (q, v, i) of two joints; bounds 10 rad/s, 5 V, 2 A."""
    s = SimulationSettings(duration=1.0, max_speed=10.0, max_voltage=5.0, max_current=2.0)
    N, B = 8, 5
    S, V = np.zeros((N + 1, B, 6)), np.zeros((N + 1, B, 2))
    S[6, 0, 0] = np.nan  # run 0: non-finite q at row 6
    S[3, 1, 3] = -10.5  # run 1: joint b speed at row 3; at the bound exactly at row 2 (fine)
    S[2, 1, 2] = 10.0
    V[4, 2, 1] = np.inf  # run 2: a non-finite voltage at row 4, too big from row 5
    V[5:, 2, 0] = 6.0
    S[7, 3, 5] = 2.5  # run 3: a current at row 7 (a voltage and a current at the bound before)
    V[1, 3, 0] = -5.0
    S[2, 3, 4] = -2.0
    # run 4: nothing
    plant = _bounds_plant()
    np.testing.assert_array_equal(_first_bad_rows(S, V, 0, N, plant, s), [6, 3, 4, 7, -1])
    # a block from row k0 to k1 (both included): rows before k0 are not looked at
    np.testing.assert_array_equal(_first_bad_rows(S, V, 4, 6, plant, s), [6, -1, 4, -1, -1])
    np.testing.assert_array_equal(_first_bad_rows(S, V, 5, 7, plant, s), [6, -1, 5, 7, -1])
    np.testing.assert_array_equal(_first_bad_rows(S, V, 0, 2, plant, s), [-1] * 5)
    # the reduced model has no current in the state: column 5 is not a current then
    reduced = _bounds_plant(electrical=False)
    np.testing.assert_array_equal(_first_bad_rows(S, V, 0, N, reduced, s), [6, 3, 4, -1, -1])


def test_check_bounds_messages_by_hand():
    s = SimulationSettings(duration=1.0, max_speed=10.0, max_voltage=5.0, max_current=2.0)
    plant = _bounds_plant()

    def message(x, V, t=0.0125, p=plant):
        with pytest.raises(SimulationDiverged) as info:
            _check_bounds(t, np.array(x, dtype=float), np.array(V, dtype=float), p, s)
        return str(info.value)

    assert message([0, 0, 1, np.nan, 0, 0], [0, 0]) == (
        "non-finite state or voltage at t=0.0125 s (joints ['b'])"
    )
    assert message([np.inf, 0, 0, 0, 0, 0], [0, 0]).endswith("(joints [])")
    assert message([0, 0, 0, 0, 0, 0], [np.nan, 0]).startswith("non-finite state or voltage")
    assert message([0, 0, 3, -12.5, 0, 0], [0, 0]) == (
        "joint 'b' speed -12.5 rad/s exceeds max_speed=10.0 rad/s at t=0.0125 s"
    )
    assert message([0, 0, 11, 12, 0, 0], [0, 0]).startswith("joint 'a' speed 11 rad/s")
    assert message([0, 0, 0, 0, 0, 0], [0, 7.25]) == (
        "motor of joint 'b' voltage 7.25 V exceeds max_voltage=5.0 V at t=0.0125 s"
    )
    assert message([0, 0, 0, 0, -2.5, 0], [0, 0], t=1.0) == (
        "motor of joint 'a' current -2.5 A exceeds max_current=2.0 A at t=1.0000 s"
    )
    # the speed is checked before the voltage, the voltage before the current
    assert message([0, 0, 20, 0, 9, 0], [9, 0]).startswith("joint 'a' speed")
    assert message([0, 0, 0, 0, 9, 0], [9, 0]).startswith("motor of joint 'a' voltage")
    # values at their bounds pass; the reduced model has no current to check
    _check_bounds(0.0, np.array([0, 0, 10, -10, 2, -2.0]), np.array([5.0, -5.0]), plant, s)
    _check_bounds(0.0, np.array([0, 0, 0, 0, 9, 9.0]), np.zeros(2), _bounds_plant(False), s)


def test_a_current_limit_acts_at_every_sub_step_start():
    """Reduced model (i = (V - K_b n q') / R), i_max 2 A: the drive clips the command to
    K_b n q' +- R i_max at each sub-step start, so the hand recursion advances one sub-step
    at a time with that clip; the log keeps the control instant's applied voltage and q''.
    An external step of 0.3 N m at 20.3 ms (mid-period) acts from the next sub-step start,
    20.4 ms: the forcing column f = h sum_k (hA)^k / (k+1)! e, e = (0, 1 / I)."""
    from notc_pin.sim import DriveSpec, StepTorque

    m, imax = MOTOR, 2.0
    ctl = Law()
    plant = Plant(_one_joint(), MotorBank([MOTOR]), StepTorque(0.0203, (0.3,)), electrical=False)
    res = simulate(
        plant,
        ctl,
        _reference(),
        _settings(0.05),
        q0=np.array([0.1]),
        drive=DriveSpec(current_limit=imax),
    )
    T, s = _period(False, m=1)
    A, b = _linear(False)
    e = np.array([0.0, 1.0 / (INERTIA + m.n**2 * m.J_m)])
    hA = H * A
    f = H * (np.eye(2) + hA / 2 + hA @ hA / 6 + hA @ hA @ hA / 24) @ e
    kbn = m.K_b * m.n

    def clip(V, x):
        return float(np.clip(V, kbn * x[1] - m.R * imax, kbn * x[1] + m.R * imax))

    def ext(t):
        return 0.3 if t >= 0.0203 - 1e-12 else 0.0

    x = np.array([0.1, 0.0])
    rows, cmds, applied, acc = [], [], [], []
    for k in range(51):
        V = ctl.law(k * TS, x[:1], x[1:2])[0]
        rows.append(x)
        cmds.append(V)
        applied.append(clip(V, x))
        acc.append((A @ x + b * applied[-1] + e * ext(k * TS))[1] - ext(k * TS) / INERTIA)
        for j in range(5):
            x = T @ x + s * clip(V, x) + f * ext(k * TS + j * H)
    rows = np.array(rows)
    assert max(cmds) > 2 * m.R * imax  # the limit acts (the command asks far more)
    np.testing.assert_allclose(res["q"][:, 0], rows[:, 0], rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(res["dq"][:, 0], rows[:, 1], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(res["v_cmd"][:, 0], cmds, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(res["voltage"][:, 0], applied, rtol=1e-10, atol=1e-12)
    # tau_load = I q'' - tau_ext (the link's own equation)
    np.testing.assert_allclose(res["tau_load"][:, 0], INERTIA * np.array(acc), rtol=1e-8)
    assert np.all(np.abs(res["current"]) <= imax * (1 + 1e-12))
    assert res.config["drive"] == DriveSpec(current_limit=imax).describe()


class Hooked(Law):
    """Records what the loop gives its ``applied`` hook (and changes it, to show it gets
    copies)."""

    def __init__(self, with_command):
        super().__init__()
        self.got = []
        if with_command:
            self.applied = self._applied_with_command
        else:
            self.applied = self._applied

    def _applied(self, voltage):
        self.got.append((voltage.copy(), None))
        voltage[...] = 99.0

    def _applied_with_command(self, voltage, command):
        self.got.append((voltage.copy(), command.copy()))
        voltage[...] = 99.0
        command[...] = 99.0


@pytest.mark.parametrize("with_command", [False, True])
def test_the_hook_gets_copies_of_the_applied_voltage_and_the_delayed_command(with_command):
    """Delay of 2 periods, supply 1 V: the hook hears the applied (clipped) voltage of each row
    and, if it asks, the command the drive acted on (two rows old; the initial one first)."""
    from notc_pin.sim import DriveSpec

    ctl = Hooked(with_command)
    res = simulate(
        _plant(),
        ctl,
        _reference(),
        _settings(0.03),
        q0=np.array([0.1]),
        drive=DriveSpec(supply_voltage=1.0),
        sensors=SensorSpec(delay_periods=2),
    )
    cmd = res["v_cmd"][:, 0]
    delayed = np.r_[cmd[0], cmd[0], cmd[:-2]]
    # at rest under the voltage the drive applies to the initial command: i = 1 V / R
    assert cmd[0] > 1.0 and res["current"][0, 0] == pytest.approx(1.0 / MOTOR.R, rel=1e-14)
    np.testing.assert_array_equal(res["voltage"][:, 0], np.clip(delayed, -1.0, 1.0))
    assert np.abs(cmd).max() > 1.0  # the supply clips
    got_V = np.array([g[0] for g in ctl.got])[:, 0]
    np.testing.assert_array_equal(got_V, res["voltage"][:, 0])
    if with_command:
        np.testing.assert_array_equal(np.array([g[1] for g in ctl.got])[:, 0], delayed)
    else:
        assert all(g[1] is None for g in ctl.got)


@pytest.mark.parametrize("asks", [False, True])
def test_without_a_drive_the_hook_hears_the_command_if_the_controller_asks(asks):
    """No drive, no delay: a controller that sets ``applied_under_ideal_drive`` gets a copy of
    each row's voltage (the command) right after its step, every row; one that does not is
    never called; the run is the same either way."""
    ctl = Hooked(False)
    ctl.applied_under_ideal_drive = asks
    res = simulate(_plant(), ctl, _reference(), _settings(0.03), q0=np.array([0.1]))
    plain = simulate(_plant(), Law(), _reference(), _settings(0.03), q0=np.array([0.1]))
    np.testing.assert_array_equal(res["voltage"], plain["voltage"])
    if not asks:
        assert ctl.got == []
        return
    got = np.array([g[0] for g in ctl.got])
    assert len(ctl.got) == len(res.time)
    np.testing.assert_array_equal(got[:, 0], res["voltage"][:, 0])


def test_an_encoder_needs_revolute_joints():
    model = pin.Model()
    j = model.addJoint(0, pin.JointModelRUBZ(), pin.SE3.Identity(), "wheel")
    model.appendBodyToJoint(j, pin.Inertia(1.0, np.zeros(3), np.eye(3)), pin.SE3.Identity())
    plant = Plant(model, MotorBank([MOTOR]))
    ctl = Law(lambda t, q, v: np.zeros(1))
    ref = RampDwellReference((1.0, 0.0), ())  # (cos, sin) of the angle 0
    with pytest.raises(ConfigError) as info:
        simulate(plant, ctl, ref, _settings(0.01), sensors=SensorSpec(counts_per_rev=100))
    assert str(info.value) == (
        "SensorSpec.counts_per_rev needs revolute/prismatic joints (nq == nv), "
        "the plant has nq=2, nv=1"
    )


class BatchLaw(Law):
    """V = c - kp n (q - q*) - kd n q' + blow (t >= 73 ms) [V], c and blow per run."""

    def __init__(self, c=0.3, blow=0.0):
        super().__init__(self._law)
        self.c, self.blow = c, blow

    def _law(self, t, q, v):
        n = MOTOR.n
        return self.c - 2.0 * n * (q - 0.25) - 0.05 * n * v + self.blow * (t >= 0.073 - 1e-12)

    @classmethod
    def stack(cls, controllers):
        from notc_pin.control.base import stacked

        new = cls(stacked([c.c for c in controllers]), stacked([c.blow for c in controllers]))
        new.batch = len(controllers)
        new._init_signals()
        return new


def test_a_batch_is_each_run_by_the_hand_recursion_and_a_diverging_run_stops_alone():
    from notc_pin.sim.loop import BatchRun, iter_batch, simulate_batch

    starts, offsets, blows = (0.1, 0.3, -0.2), (0.3, -0.5, 0.0), (0.0, 3e4, 0.0)
    runs = [
        BatchRun(_plant(), BatchLaw(c, blow), q0=np.array([q0]), config={"run": i})
        for i, (q0, c, blow) in enumerate(zip(starts, offsets, blows, strict=True))
    ]
    res = simulate_batch(runs, _reference(), _settings(0.2))
    Phi, gam = _period(True)
    assert [r.status for r in res] == ["ok", "diverged", "ok"]
    for i, (r, q0, c, blow) in enumerate(zip(res, starts, offsets, blows, strict=True)):
        law = BatchLaw(c, blow)._law
        x = np.array([q0, 0.0, law(0.0, np.array([q0]), np.zeros(1))[0] / MOTOR.R])
        xs = []
        for k in range(r.time.size):
            xs.append(x)
            x = Phi @ x + gam * law(k * TS, x[:1], x[1:2])[0]
        xs = np.array(xs)
        np.testing.assert_allclose(r["q"][:, 0], xs[:, 0], rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(r["current"][:, 0], xs[:, 2], rtol=1e-9, atol=1e-12)
        assert r.config["run"] == i and r["u"].shape == (r.time.size, 1)
        assert r["calls"].shape == (r.time.size,)
    assert res[0].time.size == res[2].time.size == 201 and res[1].time.size == 74
    assert res[1].message.startswith("motor of joint 'j' voltage") and res[0].message == ""
    # one at a time, in the order of the runs
    again = [BatchRun(_plant(), BatchLaw(), q0=np.array([q0])) for q0 in starts]
    it = iter_batch(again, _reference(), _settings(0.02))
    assert [next(it)["q"][0, 0] for _ in range(3)] == list(starts)
    with pytest.raises(StopIteration):
        next(it)


@pytest.mark.parametrize("drive", [None, "supply"])
def test_a_batch_run_without_noise_has_no_measured_angle_as_alone(drive):
    from notc_pin.sim import DriveSpec
    from notc_pin.sim.loop import BatchRun, simulate_batch

    spec = None if drive is None else DriveSpec(supply_voltage=50.0)
    noises = (None, MeasurementNoise(1e-3, 5), MeasurementNoise(0.0, 2))
    runs = [BatchRun(_plant(), BatchLaw(), noise=n, drive=spec) for n in noises]
    res = simulate_batch(runs, _reference(), _settings(0.02))
    alone = [
        simulate(_plant(), BatchLaw(), _reference(), _settings(0.02), noise=n, drive=spec)
        for n in noises
    ]
    for r, a in zip(res, alone, strict=True):
        assert list(r.signals) == list(a.signals)
    assert "q_meas" not in res[0].signals and "q_meas" not in res[2].signals
    draws = np.random.default_rng(5).normal(0.0, 1e-3, size=(21, 1))
    np.testing.assert_array_equal(res[1]["q_meas"], res[1]["q"] + draws)
    # with an encoder every run measures apart
    enc = simulate_batch(runs, _reference(), _settings(0.02), SensorSpec(counts_per_rev=1000))
    assert all("q_meas" in r.signals for r in enc)


@pytest.mark.parametrize("estimator", ["filter", "observer"])
def test_encoder_noise_and_velocity_estimate_feed_the_law_by_hand(estimator):
    """2000 counts on the motor shaft, then seeded noise, then the velocity estimate from rest:
    the filtered backward difference (a = exp(-2 pi f_c Ts)) or the tracking observer's
    recursion (alpha = 1 - r^2, beta = (1 - r)^2, r = exp(-w_o Ts)); the law sees
    (q_meas, dq_est) computed by hand from the hand-propagated state."""
    N_counts, fc, wo, std, seed = 2000, 50.0, 300.0, 1e-5, 9
    ctl = Law()
    if estimator == "filter":
        spec = SensorSpec(counts_per_rev=N_counts, velocity_cutoff_hz=fc)
    else:
        spec = SensorSpec(counts_per_rev=N_counts, velocity_observer_bandwidth=wo)
    res = simulate(
        _plant(),
        ctl,
        _reference(),
        _settings(0.05),
        q0=np.array([0.1]),
        noise=MeasurementNoise(std, seed),
        sensors=spec,
    )
    Phi, gam = _period(True)
    D, n = 2 * math.pi / N_counts, MOTOR.n
    a = math.exp(-2 * math.pi * fc * TS)
    draws = np.random.default_rng(seed).normal(0.0, std, size=(51, 1))[:, 0]
    V0 = ctl.law(0.0, np.array([0.1]), np.zeros(1))[0]
    x = np.array([0.1, 0.0, V0 / MOTOR.R])
    r = math.exp(-wo * TS)
    al, be = 1 - r * r, (1 - r) ** 2
    w, p, y_prev = 0.0, None, None
    qm, vm = [], []
    for k in range(51):
        y = math.floor(x[0] * n / D) * D / n + draws[k]
        if estimator == "filter":
            w = a * w + (1 - a) * (0.0 if y_prev is None else (y - y_prev) / TS)
            est = w
        else:
            p = (y if p is None else p) + TS * w
            e = y - p
            p, w = p + al * e, w + be / TS * e
            est = w + al / TS * e
        y_prev = y
        qm.append(y)
        vm.append(est)
        x = Phi @ x + gam * ctl.law(k * TS, np.array([y]), np.array([est]))[0]
    np.testing.assert_allclose(res["q_meas"][:, 0], qm, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(res["dq_est"][:, 0], vm, rtol=1e-8, atol=1e-10)
    np.testing.assert_array_equal(np.array([s[1] for s in ctl.seen[1:]]), res["q_meas"])
    np.testing.assert_array_equal(np.array([s[2] for s in ctl.seen[1:]]), res["dq_est"])
    np.testing.assert_array_equal(res["voltage"], res["u"])  # no drive: the command applied
    assert "v_cmd" not in res.signals  # no drive and no delay: no command apart
    assert np.abs(np.diff(qm)).max() > 0  # the arm crosses counts


def test_a_batch_refuses_plants_of_other_sizes():
    from notc_pin.sim.loop import BatchRun, simulate_batch

    runs = [BatchRun(_plant(), BatchLaw()), BatchRun(_plant(False), BatchLaw())]
    with pytest.raises(ConfigError) as info:
        simulate_batch(runs, _reference(), _settings(0.01))
    assert str(info.value) == "the plants of a batch must have the same sizes and state layout"


def test_mechanics_with_states_of_their_own_are_logged():
    """Elastic joint: the rotor angle and speed (joint side) are logged, thm is the real rotor
    angle n q_m, and tau_load the spring's k (q_m - q) + d (w_m - q'); LuGre: the bristles."""
    from notc_pin.sim import JointElasticity, LuGreFriction

    k, d = 40.0, 0.05
    plant = Plant(_one_joint(), MotorBank([MOTOR]), elasticity=JointElasticity((k,), (d,)))
    res = simulate(plant, Law(), _reference(), _settings(0.02), q0=np.array([0.1]))
    qm, wm = res["q_motor"], res["dq_motor"]
    assert np.abs(qm - res["q"]).max() > 1e-6  # the spring deflects
    np.testing.assert_allclose(res["thm"], MOTOR.n * qm, rtol=1e-15)
    spring = k * (qm - res["q"]) + d * (wm - res["dq"])
    np.testing.assert_allclose(res["tau_spring"], spring, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(res["tau_load"], spring, rtol=1e-12, atol=1e-12)
    lugre = LuGreFriction(
        coulomb=(0.1,),
        static=(0.2,),
        stribeck_velocity=(0.01,),
        sigma0=(1e3,),
        sigma1=(1.0,),
        viscous=(0.0,),
    )
    plant = Plant(_one_joint(), MotorBank([MOTOR]), friction_model=lugre)
    res = simulate(plant, Law(), _reference(), _settings(0.01), q0=np.array([0.1]))
    z = res["z_bristle"]
    assert z.shape == (11, 1) and z[0, 0] == 0.0 and np.abs(z).max() > 0.0
    assert np.all(np.abs(z) <= 0.2 / 1e3 * (1 + 1e-9))  # |z| <= F_s / sigma0


def test_the_current_limiter_of_the_full_model_reads_the_current():
    """Full model, i_max 2 A, the law asking 1 V until 5 ms, 30 V after: below the limit the
    command is applied as it is (30 V at 5 ms, where i is about 0.3 A); then the limiter,
    acting at each sub-step start on the state's current, holds i at the limit: above it by
    at most one sub-step's rise (i_ss - i_max)(1 - e^{-hR/L}), i_ss = (30 V + K_b n q') / R,
    and not below it once reached (V = R i_max + K_b n q' pulls i back to i_max)."""
    from notc_pin.sim import DriveSpec

    m, imax = MOTOR, 2.0
    ctl = Law(lambda t, q, v: np.array([30.0 if t >= 0.005 - 1e-12 else 1.0]))
    res = simulate(
        _plant(), ctl, _reference(), _settings(0.02), drive=DriveSpec(current_limit=imax)
    )
    i = res["current"][:, 0]
    assert i[5] < imax and res["voltage"][5, 0] == 30.0
    i_ss = (30.0 + m.K_b * m.n * np.abs(res["dq"]).max()) / m.R
    over = (i_ss - imax) * (1.0 - math.exp(-H * m.R / m.L))
    assert np.all(i <= imax + over * (1 + 1e-3))
    assert np.all(i[6:] >= imax * (1 - 1e-9))


def test_the_load_torque_of_every_row_takes_the_torque_of_its_own_instant():
    """A sine external torque: at every row (the last one too, which no step starts from)
    tau_load = I q'' - tau_ext with q'' = (n K i - n^2 B q' + tau_ext) / (I + n^2 J) from the
    logged state and the sine at the row's time."""
    from notc_pin.sim import SineTorque

    m = MOTOR
    plant = Plant(_one_joint(), MotorBank([m]), SineTorque((0.5,), 7.0))
    res = simulate(plant, Law(), _reference(), _settings(0.03), q0=np.array([0.1]))
    tau_ext = 0.5 * np.sin(2 * math.pi * 7.0 * res.time)
    np.testing.assert_allclose(res["tau_ext"][:, 0], tau_ext, rtol=1e-12, atol=1e-15)
    i, v = res["current"][:, 0], res["dq"][:, 0]
    acc = (m.n * m.K_m * i - m.n**2 * m.B_m * v + tau_ext) / (INERTIA + m.n**2 * m.J_m)
    np.testing.assert_allclose(
        res["tau_load"][:, 0], INERTIA * acc - tau_ext, rtol=1e-9, atol=1e-12
    )


def test_a_batch_reports_progress_and_refuses_no_runs():
    from notc_pin.sim.loop import BatchRun, iter_batch, simulate_batch

    for run in (simulate_batch, lambda *a, **k: list(iter_batch(*a, **k))):
        seen = []
        runs = [BatchRun(_plant(), BatchLaw()), BatchRun(_plant(), BatchLaw(c=0.1))]
        run(runs, _reference(), _settings(0.05), progress=seen.append)
        assert seen == [k / 50 for k in range(50)] + [1.0]
        with pytest.raises(ConfigError) as info:
            run([], _reference(), _settings(0.05))
        assert str(info.value) == "simulate_batch needs at least one run"


def test_check_bounds_reads_only_the_currents_before_later_states():
    """With states after the currents (an elastic rotor: q_m, w_m), only i is a current."""
    s = SimulationSettings(duration=1.0, max_speed=10.0, max_voltage=5.0, max_current=2.0)
    x = np.array([0, 0, 1.0, 1.0, 1.5, -1.5, 9.0, 9.0, 0.0, 0.0])  # q, v, i, q_m, w_m
    _check_bounds(0.0, x, np.zeros(2), _bounds_plant(), s)
    S = x[None, None, :].repeat(3, axis=0)
    np.testing.assert_array_equal(
        _first_bad_rows(S, np.zeros((3, 1, 2)), 0, 2, _bounds_plant(), s), [-1]
    )


def test_a_batch_measures_each_run_on_its_own_encoder_grid():
    """Gears 88 and 50, 1000 counts on the motor shaft: run b's angles lie on 2 pi / (1000 n_b)
    (rounded down from the true angle)."""
    from notc_pin.sim.loop import BatchRun, simulate_batch

    gears = (88.0, 50.0)
    runs = [
        BatchRun(Plant(_one_joint(), MotorBank([paper_motor(True, n)])), BatchLaw()) for n in gears
    ]
    res = simulate_batch(runs, _reference(), _settings(0.03), SensorSpec(counts_per_rev=1000))
    for r, n in zip(res, gears, strict=True):
        step = 2 * math.pi / (1000 * n)
        counts = r["q_meas"][:, 0] / step
        np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-6)
        e = r["q"][:, 0] - r["q_meas"][:, 0]
        assert np.all(e >= -1e-15) and np.all(e < step)


def test_a_batch_mixing_ideal_and_real_drives_is_refused():
    from notc_pin.sim import DriveSpec
    from notc_pin.sim.loop import BatchRun, simulate_batch

    runs = [
        BatchRun(_plant(), BatchLaw()),
        BatchRun(_plant(), BatchLaw(), drive=DriveSpec(supply_voltage=10.0)),
    ]
    with pytest.raises(ConfigError) as info:
        simulate_batch(runs, _reference(), _settings(0.01))
    assert str(info.value) == "runs of a batch must all have a drive, or none"


class _Ramp:
    """q_d = 0.2 + 0.5 t [rad] (a Reference by duck typing)."""

    nq = 1

    def sample(self, t):
        t = np.asarray(t, dtype=float)
        q = (0.2 + 0.5 * t)[..., None]
        return q, np.full_like(q, 0.5), np.zeros_like(q), np.zeros_like(q)

    def sample_grid(self, times):
        return self.sample(np.asarray(times, dtype=float).reshape(-1))


def test_the_default_start_is_the_reference_at_t_0():
    res = simulate(_plant(), Law(), _Ramp(), _settings(0.01))
    assert res["q"][0, 0] == 0.2 and res["dq"][0, 0] == 0.0
    np.testing.assert_allclose(res["q_des"][:, 0], 0.2 + 0.5 * res.time, rtol=1e-15)


def test_current_limits_run_with_elastic_joints_and_in_batches():
    """The limiter reads the current of an elastic plant's state (before the rotor states);
    a batch under a current limit advances one sub-step at a time too: each run as alone."""
    from notc_pin.sim import DriveSpec, JointElasticity
    from notc_pin.sim.loop import BatchRun, simulate_batch

    imax = 2.0
    spec = DriveSpec(current_limit=imax)
    el = Plant(_one_joint(), MotorBank([MOTOR]), elasticity=JointElasticity((40.0,), (0.05,)))
    ctl = Law(lambda t, q, v: np.array([30.0 if t >= 0.005 - 1e-12 else 1.0]))
    res = simulate(el, ctl, _reference(), _settings(0.02), drive=spec)
    assert res.status == "ok" and res["voltage"][5, 0] == 30.0
    assert np.any(res["voltage"][6:, 0] < 30.0)  # the limiter acts
    free = simulate(el, Law(ctl.law), _reference(), _settings(0.02))
    assert np.abs(res["current"]).max() < 0.5 * np.abs(free["current"]).max()
    runs = [BatchRun(_plant(False), BatchLaw(c), drive=spec) for c in (0.3, -0.5)]
    batch = simulate_batch(runs, _reference(), _settings(0.02))
    for r, c in zip(batch, (0.3, -0.5), strict=True):
        alone = simulate(_plant(False), BatchLaw(c), _reference(), _settings(0.02), drive=spec)
        np.testing.assert_allclose(r["q"], alone["q"], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(r["voltage"], alone["voltage"], rtol=1e-12, atol=1e-12)
        assert np.all(np.abs(r["current"]) <= imax * (1 + 1e-12))


class _CopiedSignals(Controller):
    """A controller's law with its signals copied at every step (no replay after the run)."""

    def __init__(self, inner: Controller) -> None:
        super().__init__()
        self.inner, self.nv = inner, inner.nv
        self.signal_names, self.signals = inner.signal_names, inner.signals
        self.scalar_signal_names = inner.scalar_signal_names
        self.compensation_signals = inner.compensation_signals

    def prepare(self, times):
        self.inner.prepare(times)

    def reset(self) -> None:
        self.inner.reset()

    def step(self, t, q, v):
        return self.inner.step(t, q, v)

    def describe(self) -> dict:
        return self.inner.describe()


@pytest.mark.parametrize(
    "changes",
    [{}, {"noise.q_std": 1e-4, "noise.seed": 2}, {"sensors.counts_per_rev": 4096}],
    ids=["ideal", "noise", "encoder"],
)
def test_replayed_signals_equal_the_ones_copied_at_every_step(changes):
    """A lone run's controller signals that are pure functions of (t, q, v) are recomputed after
    the run from what the controller measured (NOTC on the paper law: v_pd, v_ffc, v_ct, em,
    dem); they equal, to the bit, the signals the controller left at each step."""
    from notc_pin.scenarios.resolve import scenario
    from notc_pin.scenarios.scenario import build

    sc = scenario("notc-disturbed", overrides={"duration": 0.3, "disturbance.time": 0.1, **changes})
    b = build(sc)
    assert set(b.controller.replayable_signals) == {"v_pd", "v_ffc", "v_ct", "em", "dem"}
    replayed = simulate(b.plant, b.controller, b.reference, b.settings, **b.loop_options)
    b = build(sc)
    copied = simulate(
        b.plant, _CopiedSignals(b.controller), b.reference, b.settings, **b.loop_options
    )
    assert list(replayed.signals) == list(copied.signals)
    for name in copied.signals:
        np.testing.assert_array_equal(replayed[name], copied[name], err_msg=name)


def test_the_external_torque_is_sampled_as_at_each_instant():
    """Plant.derived_signals takes tau_ext once per constant stretch (ExternalTorque.constant_on):
    every row equals torque(t) at its own time, for steps (at, between, outside the grid), sums
    of steps and a smooth sine."""
    from notc_pin.sim import SineTorque, StepTorque, SumTorque
    from notc_pin.sim.disturbances import NoTorque
    from notc_pin.sim.plant import sample_torque

    times = np.arange(2001) * 1e-3
    torques = [
        StepTorque(1.0, (-2.0, 1.0)),
        StepTorque(0.0, (1.0, 2.0)),
        StepTorque(5.0, (1.0, 2.0)),
        StepTorque(0.0005, (1.0, 2.0)),
        NoTorque(2),
        SineTorque((0.5, 0.3), 7.0, start=0.1),
        SumTorque([StepTorque(0.1003, (-2.0, 1.0)), StepTorque(1.5, (1.0, 1.0))]),
    ]
    for tau in torques:
        for t in (times, times[:1], times[:7], times[3:977]):
            want = np.array([tau.torque(s).copy() for s in t]).reshape(-1, 2)
            np.testing.assert_array_equal(sample_torque(tau, t, 2), want, err_msg=repr(tau))
