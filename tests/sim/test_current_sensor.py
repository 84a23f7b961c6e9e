"""The motor-current sensor of the sensing chain (SensorSpec.current_sensor) and notc-id's
torque estimate from it.

Independent truths: the plant's own dynamics replayed over each control period with a finer RK4
(``Plant.rk4_step`` at Ts / 40 from the logged state, the drive's ``apply`` at each sub-step
start under a current limit) and integrated by Simpson's rule, against which the measured mean
current is checked; the reduced model's current (V - K_b n w) / R, whose period mean is
(V - K_b n Delta theta / Ts) / R since the mean of w over the period is Delta theta / Ts; the
documented noise stream (``default_rng((seed, 1))``) drawn by hand; the runs alone against the
runs of a batch (equality to the bit).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from notc_pin.errors import ConfigError
from notc_pin.models import MotorBank, Move, RampDwellReference
from notc_pin.scenarios.config import load_scenario_toml
from notc_pin.scenarios.overrides import apply_overrides, parse_assignment
from notc_pin.scenarios.realism import Realism
from notc_pin.scenarios.resolve import scenario
from notc_pin.scenarios.scenario import build
from notc_pin.sim import DriveSpec, MeasurementNoise, SensorSpec, simulate
from notc_pin.sim.loop import BatchRun, simulate_batch

#: a move within a short run (the paper's reference dwells until 1.5 s)
MOVING = RampDwellReference((0.0, 0.0), (Move(0.1, 0.6, (0.4, -0.3), 0.1),))
ON = SensorSpec(current_sensor=True)


def _build(controller="pd-ffc", duration=0.3, electrical=True, **ov):
    sc = scenario("structured", controller=controller, overrides={"duration": duration, **ov})
    sc = sc.with_(reference=MOVING, electrical=electrical)
    return sc, build(sc)


def _run(sensors=ON, controller="pd-ffc", duration=0.3, electrical=True, noise=None, drive=None):
    sc, b = _build(controller, duration, electrical)
    r = simulate(
        b.plant, b.controller, b.reference, b.settings, noise=noise, drive=drive, sensors=sensors
    )
    assert r.status == "ok", r.message
    return sc, b, r


def _replayed_means(b, r, drive=None, fine=40) -> np.ndarray:
    """Per period [t_{k-1}, t_k] (k >= 1) the mean of the plant's current, from the logged state
    at t_{k-1}: the true plant integrated at Ts / fine (RK4), Simpson's rule on the currents of
    each sub-step of h. With a ``drive`` (built for the plant's motors) its voltage is recomputed
    at the start of every sub-step from the logged command, as the loop's current limiter does;
    without one the logged voltage is held."""
    p, s = b.plant, b.settings
    m = s.substeps
    sub = fine // m  # fine steps per sub-step (even: Simpson)
    assert sub * m == fine and sub % 2 == 0
    hh = s.Ts / fine
    w = np.ones(sub + 1)
    w[1:-1:2], w[2:-1:2] = 4.0, 2.0
    out = np.empty((r.time.size - 1, p.nv))
    for k in range(1, r.time.size):
        parts = [r["q"][k - 1], r["dq"][k - 1]]
        x = np.concatenate(parts + ([r["current"][k - 1]] if p.electrical else []))
        t0, V = r.time[k - 1], r["voltage"][k - 1]
        segments = []
        for j in range(m):
            if drive is not None:
                V = drive.apply(r["v_cmd"][k - 1], x[p.nq : p.nq + p.nv], p.split(x)[2])
            seg = [p.current(x, V)]
            for i in range(sub):
                x = p.rk4_step(t0 + (j * sub + i) * hh, x, V, hh)
                seg.append(p.current(x, V))
            segments.append(seg)
        out[k - 1] = np.einsum("j,sjn->n", w, np.array(segments)) * hh / 3.0 / s.Ts
    return out


# -- the options ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "start"),
    [
        ({"current_sensor": 1}, "SensorSpec.current_sensor must be true or false"),
        ({"current_sensor": "yes"}, "SensorSpec.current_sensor must be true or false"),
        (
            {"current_sensor": True, "current_noise_std": -0.01},
            "SensorSpec.current_noise_std [A] must be a finite number >= 0",
        ),
        (
            {"current_sensor": True, "current_noise_std": float("nan")},
            "SensorSpec.current_noise_std [A] must be a finite number >= 0",
        ),
        (
            {"current_sensor": True, "current_noise_std": True},
            "SensorSpec.current_noise_std [A] must be a finite number >= 0",
        ),
        (
            {"current_sensor": True, "current_noise_std": "0.1"},
            "SensorSpec.current_noise_std [A] must be a finite number >= 0",
        ),
        (
            {"current_sensor": True, "current_resolution": 0.0},
            "SensorSpec.current_resolution [A] must be a finite number > 0",
        ),
        (
            {"current_sensor": True, "current_resolution": -1e-3},
            "SensorSpec.current_resolution [A] must be a finite number > 0",
        ),
        (
            {"current_sensor": True, "current_resolution": float("inf")},
            "SensorSpec.current_resolution [A] must be a finite number > 0",
        ),
        (
            {"current_noise_std": 0.01},
            "SensorSpec.current_noise_std and current_resolution need current_sensor = true",
        ),
        (
            {"current_resolution": 0.01},
            "SensorSpec.current_noise_std and current_resolution need current_sensor = true",
        ),
    ],
)
def test_bad_current_options_are_one_line_config_errors(kwargs, start):
    with pytest.raises(ConfigError) as info:
        SensorSpec(**kwargs)
    assert str(info.value).startswith(start)
    assert "\n" not in str(info.value)


def test_the_options_are_recorded_and_reach_the_spec_from_every_door():
    spec = SensorSpec(current_sensor=True, current_noise_std=0.02, current_resolution=1e-3)
    d = spec.describe()
    assert (d["current_sensor"], d["current_noise_std_A"], d["current_resolution_A"]) == (
        True,
        0.02,
        1e-3,
    )
    assert "current_sensor" not in SensorSpec(counts_per_rev=100).describe()  # off: as before
    assert not ON.has_chain  # no dynamics of its own in the sampled loop (design unchanged)
    # a TOML table, a dotted override, a --set assignment
    tab = {"current_sensor": True, "current_noise_std": 0.02, "current_resolution": 1e-3}
    on = Realism.from_dict({"sensors": tab})
    assert on.sensors == spec
    assert on.to_dict()["sensors"]["current_resolution"] == 1e-3
    assert Realism.from_dict(on.to_dict()) == on
    off = Realism(sensors=SensorSpec(counts_per_rev=100))  # its table as before the sensor
    assert set(off.to_dict()["sensors"]) == {
        "counts_per_rev",
        "encoder_side",
        "velocity_cutoff_hz",
        "velocity_observer_bandwidth",
        "delay_periods",
    }
    assert Realism.from_dict(off.to_dict()) == off
    sc = scenario("structured", controller="notc-id", overrides={"duration": 0.1})
    keys = dict(
        parse_assignment(a)
        for a in (
            "sensors.current_sensor=true",
            "sensors.current_noise_std=0.02",
            "sensors.current_resolution=1e-3",
            "controller.torque_estimate=current",
        )
    )
    sc2 = apply_overrides(sc, keys)
    assert sc2.realism.sensors == spec
    assert dict(sc2.controller_params)["torque_estimate"] == "current"
    with pytest.raises(ConfigError, match="need current_sensor = true"):
        apply_overrides(sc, {"sensors.current_noise_std": 0.02})


def test_a_scenario_toml_selects_the_current_estimate_and_the_sensor(tmp_path):
    text = (
        'robot = "paper"\nscenario = "paper"\nduration = 1.0\n'
        '[controller]\nname = "notc-id"\ntorque_estimate = "current"\n'
        '[set]\n"disturbance.time" = 0.5\n'
        "[sensors]\ncurrent_sensor = true\ncurrent_noise_std = 0.01\n"
    )
    (tmp_path / "s.toml").write_text(text)
    sc = load_scenario_toml(tmp_path / "s.toml").scenario
    assert sc.realism.sensors == SensorSpec(current_sensor=True, current_noise_std=0.01)
    ctl = build(sc).controller
    assert ctl.torque_estimate == "current" and ctl.needs_measured_current
    (tmp_path / "s.toml").write_text(text.replace("current_sensor = true\n", ""))
    with pytest.raises(ConfigError, match="need current_sensor = true"):
        load_scenario_toml(tmp_path / "s.toml")


# -- (a) the mean current of the period --------------------------------------------------


@pytest.mark.parametrize("electrical", [True, False])
def test_the_measured_current_is_the_plants_mean_current_of_the_period(electrical):
    """Zero noise, no resolution: i_meas at t_k is the mean current of [t_{k-1}, t_k] of the
    plant replayed at Ts / 40 (h = Ts / 20 here, so the loop's own RK4 error is ~1e-7 A; at the
    default h = Ts / 5 it is ~5e-5 A on this move). Tolerance 1e-6 A against currents of ~3 A;
    the trapezoid of the currents at the period's two ends misses by far more in the full model
    (the current relaxes with L / R = 0.7 ms after each voltage step)."""
    sc, b = _build(electrical=electrical, h=5e-5)
    r = simulate(b.plant, b.controller, b.reference, b.settings, sensors=ON)
    i = r["i_meas"]
    np.testing.assert_array_equal(i[0], 0.0)  # no period has ended at t_0
    truth = _replayed_means(b, r)
    assert np.abs(truth).max() > 1.0
    np.testing.assert_allclose(i[1:], truth, rtol=0, atol=1e-6)
    m = MotorBank(sc.true_motors)
    V, q, dq, Ts = r["voltage"], r["q"], r["dq"], b.settings.Ts
    if electrical:
        trap = 0.5 * (r["current"][1:] + r["current"][:-1])
        assert np.abs(trap - truth).max() > 1e-2
    else:  # the mean of (V - K_b n w) / R with V held: mean w = Delta q / Ts
        mean = (V[:-1] - m.K_b * m.n * np.diff(q, axis=0) / Ts) / m.R
        np.testing.assert_allclose(i[1:], mean, rtol=0, atol=1e-12)
        ends = (V[:-1, None] - m.K_b * m.n * np.stack([dq[:-1], dq[1:]], axis=1)) / m.R[None]
        trap = ends.mean(axis=1)  # the trapezoid of the same current: off by O(Ts^2 w'')
        assert 1e-9 < np.abs(trap - i[1:]).max() < 1e-2


@pytest.mark.parametrize("electrical", [True, False])
def test_under_a_current_limit_it_is_the_mean_over_the_sub_steps_voltages(electrical):
    """The limiter changes the voltage at every sub-step start: the mean current follows the
    sub-steps' voltages (the replay applies the drive at each sub-step start itself)."""
    spec = DriveSpec(supply_voltage=24.0, current_limit=1.5)
    sc, b = _build(electrical=electrical, h=1e-4)
    r = simulate(b.plant, b.controller, b.reference, b.settings, sensors=ON, drive=spec)
    assert r.status == "ok"
    drive = spec.build(b.plant.motors)
    truth = _replayed_means(b, r, drive=drive)
    np.testing.assert_allclose(r["i_meas"][1:], truth, rtol=0, atol=1e-5)
    # the limit binds: the held voltage of the control instant alone would give another mean
    m = MotorBank(sc.true_motors)
    if not electrical:
        held = (r["voltage"][:-1] - m.K_b * m.n * np.diff(r["q"], axis=0) / b.settings.Ts) / m.R
        assert np.abs(held - truth).max() > 1e-3
    assert np.abs(truth).max() > 1.4


def test_with_elastic_joints_the_back_emf_follows_the_rotor_angle():
    """Reduced model, elastic gears (2000 N m/rad, a 24 V supply): i_mean = (V - K_b n Delta
    q_motor / Ts) / R, the rotor's angle, not the link's."""
    ov = {"duration": 0.3, "disturbance.time": 0.15, "electrical": False}
    ov |= {"drive.supply_voltage": 24.0, "sensors.current_sensor": True}
    ov["mechanics"] = {"elasticity": {"stiffness": 2000.0, "damping": 2.0}}
    sc = scenario("ct-disturbed", overrides=ov)
    b = build(sc)
    r = simulate(b.plant, b.controller, b.reference, b.settings, **b.loop_options)
    assert r.status == "ok"
    m, V, Ts = MotorBank(sc.true_motors), r["voltage"], b.settings.Ts
    rotor = (V[:-1] - m.K_b * m.n * np.diff(r["q_motor"], axis=0) / Ts) / m.R
    np.testing.assert_allclose(r["i_meas"][1:], rotor, rtol=0, atol=1e-12)
    link = (V[:-1] - m.K_b * m.n * np.diff(r["q"], axis=0) / Ts) / m.R
    assert np.abs(link - rotor).max() > 1e-2


def test_a_current_sensor_alone_changes_nothing_else_and_feeds_the_hook_before_each_step():
    _, b = _build()
    ideal = simulate(b.plant, b.controller, b.reference, b.settings)
    _, b = _build()
    seen = []
    ctl = b.controller
    step = ctl.step
    ctl.measured_current = lambda i: seen.append(("i", np.array(i)))
    ctl.step = lambda t, q, v: (seen.append(("step", t)), step(t, q, v))[1]
    r = simulate(b.plant, ctl, b.reference, b.settings, sensors=ON)
    assert set(r.signals) == set(ideal.signals) | {"i_meas"}
    for name in ideal.signals:
        np.testing.assert_array_equal(r[name], ideal[name], err_msg=name)
    seen = seen[1:]  # the first step is the initial command's, before the loop
    kinds = [s[0] for s in seen]
    assert kinds == ["i", "step"] * r.time.size
    given = np.array([s[1] for s in seen[0::2]])
    np.testing.assert_array_equal(given, r["i_meas"])


# -- (b) resolution, (c) noise -----------------------------------------------------------


def test_resolution_puts_every_value_on_the_grid_within_half_a_step():
    """pd-ffc does not use the current, so the run with and without a resolution is the same
    trajectory and the exact mean is the unquantised run's i_meas."""
    step = 0.05
    _, _, exact = _run()
    _, _, r = _run(replace(ON, current_resolution=step))
    np.testing.assert_array_equal(r["q"], exact["q"])
    counts = r["i_meas"] / step
    np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-9)
    err = np.abs(r["i_meas"] - exact["i_meas"])
    assert err.max() <= step / 2 * (1 + 1e-12)
    assert err.max() > 0.4 * step  # the grid is coarse enough to be seen
    assert np.unique(np.round(counts)).size > 10


def test_noise_is_seeded_by_the_runs_noise_seed_and_has_the_set_std():
    std = 0.01
    spec = replace(ON, current_noise_std=std)
    _, _, exact = _run(duration=1.0)
    _, _, a = _run(spec, duration=1.0, noise=MeasurementNoise(seed=3))
    _, _, a2 = _run(spec, duration=1.0, noise=MeasurementNoise(seed=3))
    _, _, c = _run(spec, duration=1.0, noise=MeasurementNoise(seed=4))
    np.testing.assert_array_equal(a["i_meas"], a2["i_meas"])
    assert not np.array_equal(a["i_meas"], c["i_meas"])
    np.testing.assert_array_equal(a["q"], exact["q"])  # pd-ffc: the same trajectory
    residual = (a["i_meas"] - exact["i_meas"])[1:]
    assert residual.size >= 2000
    assert abs(residual.std() / std - 1.0) < 0.1
    assert abs(residual.mean()) < 4 * std / np.sqrt(residual.size)
    # the documented stream: default_rng((seed, 1)), rows k = 0..N, row k used at t_k
    draws = np.random.default_rng((3, 1)).normal(0.0, std, size=(a.time.size, 2))
    np.testing.assert_allclose(residual, draws[1:], rtol=0, atol=1e-12)
    # without MeasurementNoise the seed is 0
    _, _, z = _run(spec, duration=1.0)
    draws0 = np.random.default_rng((0, 1)).normal(0.0, std, size=(a.time.size, 2))
    np.testing.assert_allclose(z["i_meas"][1:] - exact["i_meas"][1:], draws0[1:], atol=1e-12)


def test_noise_then_resolution():
    spec = replace(ON, current_noise_std=0.01, current_resolution=0.02)
    _, _, r = _run(spec, noise=MeasurementNoise(seed=1))
    counts = r["i_meas"] / 0.02
    np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-9)
    _, _, noisy = _run(replace(spec, current_resolution=None), noise=MeasurementNoise(seed=1))
    assert np.abs(r["i_meas"] - noisy["i_meas"]).max() <= 0.01 * (1 + 1e-12)


# -- notc-id with torque_estimate = "current" ---------------------------------------------


def _paper(estimate: str, true_motors: bool, **ov):
    over = {"duration": 1.0, "disturbance.time": 0.5, "controller.torque_estimate": estimate}
    if estimate == "current":
        over["sensors.current_sensor"] = True
    sc = scenario("paper", controller="notc-id", overrides={**over, **ov})
    if true_motors:
        sc = sc.with_(model_motors=sc.true_motors)
    b = build(sc)
    r = simulate(b.plant, b.controller, b.reference, b.settings, **b.loop_options)
    assert r.status == "ok", r.message
    return sc, r


def _rms(r) -> float:
    return float(np.sqrt(np.mean((r["q_des"] - r["q"]) ** 2)))


def test_notc_id_learns_from_the_measured_current_on_the_paper_scenario():
    """Paper scenario, 1 s (the step load at 0.5 s), the controller's motor model = the true
    motors: the current estimate tracks within a factor 2 of the voltage estimate (RMS q error
    over both joints). The estimate the network learns from is n K^ i_meas, and the run's
    record names it."""
    _, rv = _paper("voltage", True)
    sc, rc = _paper("current", True)
    ev, ec = _rms(rv), _rms(rc)
    print(f"RMS q error, controller motors = true: voltage {ev:.3e} rad, current {ec:.3e} rad")
    assert 0.5 * ev < ec < 2.0 * ev
    assert rc.config["controller"]["torque_estimate"] == "current"
    assert rc.config["sensors"]["current_sensor"] is True
    assert rv.config["controller"]["torque_estimate"] == "voltage"
    m = MotorBank(sc.model_motors)
    np.testing.assert_allclose(
        rc["tau_motor_est"][1:], m.n * m.K_m * rc["i_meas"][1:], rtol=1e-12, atol=1e-12
    )
    assert np.abs(rc["i_meas"]).max() > 1.0


def test_notc_id_with_the_current_estimate_is_refused_without_the_sensor():
    with pytest.raises(ConfigError) as info:  # the scenario doors: before the build ends
        build(scenario("paper", controller="notc-id", overrides={
            "duration": 1.0, "disturbance.time": 0.5, "controller.torque_estimate": "current"
        }))  # fmt: skip
    msg = str(info.value)
    assert "\n" not in msg and "--set sensors.current_sensor=true" in msg
    assert "current_sensor = true" in msg
    # the Python API: a controller built with the sensor, run without it
    _, b = _build("notc-id", **{
        "controller.torque_estimate": "current", "sensors.current_sensor": True
    })  # fmt: skip
    with pytest.raises(ConfigError) as info:
        simulate(b.plant, b.controller, b.reference, b.settings)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("NOTCID needs measured motor currents")
    assert "--set sensors.current_sensor=true" in msg


# -- (f) batches -------------------------------------------------------------------------


@pytest.mark.parametrize("limit", [None, 1.5])
def test_batch_equals_the_runs_alone_to_the_bit_with_noise(limit):
    """notc-id fed by a noisy, quantised current sensor; two runs with their own noise seeds
    (and network seeds); with and without a current limit (the sub-step mean)."""
    ov = {
        "controller.torque_estimate": "current",
        "sensors.current_sensor": True,
        "sensors.current_noise_std": 0.01,
        "sensors.current_resolution": 1e-3,
    }
    if limit is not None:
        ov |= {"drive.supply_voltage": 24.0, "drive.current_limit": limit}
    scs = [_build("notc-id", **ov, **{"noise.seed": s, "controller.seed": s})[0] for s in (1, 2)]
    alone = []
    for sc in scs:
        b = build(sc)
        alone.append(simulate(b.plant, b.controller, b.reference, b.settings, **b.loop_options))
    builds = [build(sc) for sc in scs]
    runs = [
        BatchRun(
            b.plant, b.controller, noise=b.loop_options["noise"], drive=b.loop_options["drive"]
        )
        for b in builds
    ]
    first = builds[0]
    batch = simulate_batch(runs, first.reference, first.settings, first.loop_options["sensors"])
    for a, c in zip(alone, batch, strict=True):
        assert a.status == c.status == "ok"
        assert list(a.signals) == list(c.signals)
        for name in a.signals:
            np.testing.assert_array_equal(a.signals[name], c.signals[name], err_msg=name)
        assert a.config == c.config
    assert "i_meas" in batch[0].signals
    assert not np.array_equal(batch[0]["i_meas"], batch[1]["i_meas"])
