"""notc-id: PD + FFC + a network of the inverse dynamics, identified online from the torque the
motors deliver and taught by the PD output.

Independent truths: the plant's own motor current (its derived ``current`` signal, reduced
model) and the true arm's inverse dynamics (``pinocchio.rnea`` of the perturbed model the plant
integrates), against which the controller's delivered-torque estimate is checked; the runs of a
batch against the runs alone (equality to the bit); the PD + FFC law alone as the tracking
baseline.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from notc_pin.control import DeliveredTorque, NOTCIDParams, make_params
from notc_pin.errors import ConfigError
from notc_pin.models import MotorBank, Move, RampDwellReference
from notc_pin.scenarios.resolve import scenario
from notc_pin.scenarios.scenario import build
from notc_pin.sim import DriveSpec, simulate
from notc_pin.sim.loop import BatchRun, simulate_batch

#: a move within a short run (the paper's reference dwells until 1.5 s)
MOVING = RampDwellReference((0.0, 0.0), (Move(0.1, 0.6, (0.4, -0.3), 0.1),))


def _run(
    controller="notc-id", duration=1.0, reference=MOVING, drive=None, params=None, q0=None, **ov
):
    overrides = {"duration": duration, **{f"controller.{k}": v for k, v in (params or {}).items()}}
    sc = scenario("structured", controller=controller, overrides={**overrides, **ov})
    sc = sc.with_(reference=reference)
    b = build(sc)
    opts = dict(b.loop_options)
    if drive is not None:
        opts["drive"] = drive
    return sc, b, simulate(b.plant, b.controller, b.reference, b.settings, q0=q0, **opts)


def _rms(x, mask):
    return np.sqrt(np.mean(x[mask] ** 2, axis=0))


def test_identification_error_falls_and_tracking_beats_pd_ffc():
    sc, _, r = _run(duration=3.0)
    t = r.time
    assert r.status == "ok"
    first, last = _rms(r["id_error"], t < 0.5), _rms(r["id_error"], t >= 2.5)
    assert np.all(last < 0.05 * first), (first, last)
    _, _, pd = _run("pd-ffc", duration=3.0)
    late = t >= 1.5
    e_id, e_pd = _rms(r["q_des"] - r["q"], late), _rms(pd["q_des"] - pd["q"], late)
    assert np.all(e_id < 0.1 * e_pd), (e_id, e_pd)
    assert r["nn_weight_norm"][-1] > r["nn_weight_norm"][0]  # it learned


def _link_torque_error(electrical: bool, Ts: float) -> tuple[np.ndarray, ...]:
    """Per joint, after the first 0.05 s: the largest |tau_m - n^2 J a - n^2 B v_mean -
    rnea(true arm, q_mid, v_mean, a)| [N m], the largest |rnea| [N m], and the largest error
    of the same with the reduced model's tau_m = n K_m (V - K_b n v_mean) / R, with the true
    motors as the controller's model and ideal sensing."""
    ov = {"duration": 0.5, "Ts": Ts, "h": Ts / 5}
    sc = scenario("structured", controller="notc-id", overrides=ov)
    sc = sc.with_(reference=MOVING, model_motors=sc.true_motors, electrical=electrical)
    b = build(sc)
    r = simulate(b.plant, b.controller, b.reference, b.settings)
    m = MotorBank(sc.true_motors)
    q, v, a = r["q"], r["dq"], r["ddq_est"][1:]
    np.testing.assert_allclose(a, np.diff(v, axis=0) / Ts, rtol=1e-9, atol=1e-9)
    qm, vm = 0.5 * (q[1:] + q[:-1]), 0.5 * (v[1:] + v[:-1])
    link = r["tau_motor_est"][1:] - m.armature * a - m.viscous * vm
    data = b.true_model.createData()
    truth = np.array([pin.rnea(b.true_model, data, *x) for x in zip(qm, vm, a, strict=True)])
    late = r.time[1:] > 0.05
    reduced = m.n * m.K_m * (r["voltage"][:-1] - m.K_b * m.n * vm) / m.R
    reduced = reduced - m.armature * a - m.viscous * vm
    return (
        np.abs(link - truth)[late].max(axis=0),
        np.abs(truth).max(axis=0),
        np.abs(reduced - truth)[late].max(axis=0),
    )


def test_delivered_torque_is_the_true_arms_inverse_dynamics_reduced_model():
    """tau_m - n^2 J a - n^2 B v of each period equals rnea(true arm, q_mid, v_mean, a) up to
    the midpoint sample's O(Ts^2): below 0.2 % of the load, and a quarter of it at Ts / 2."""
    err, scale, _ = _link_torque_error(False, 1e-3)
    assert np.all(scale > 1.0)  # gravity and the move's inertia: a real load
    assert np.all(err < 2e-3 * scale), (err, scale)
    err2, _, _ = _link_torque_error(False, 5e-4)
    assert np.all(err2 < 0.3 * err), (err, err2)


def test_delivered_torque_with_the_inductance_follows_the_exponential_current():
    """Full motor model: the estimate integrates the exponential current of L i' + R i = V -
    K_b n v over the period (back-EMF at the period's mean speed), within 0.5 % of the load;
    the reduced formula on the same run would be off by the current's lag."""
    err, scale, reduced = _link_torque_error(True, 1e-3)
    assert np.all(err < 5e-3 * scale), (err, scale)
    assert np.all(reduced > 5.0 * err), (reduced, err)


def test_voltage_estimate_is_n_km_i_of_the_plants_current_reduced_model():
    """Reduced model: i = (V - K_b n v) / R within a period of held V; the estimate is n K_m
    times its mean with v at the period's mean speed, i.e. the mean of the plant's current at
    both ends of the period: the logged current at t_{k-1} and (V_{k-1} - K_b n v_k) / R."""
    sc = scenario("structured", controller="notc-id", overrides={"duration": 0.5})
    sc = sc.with_(reference=MOVING, model_motors=sc.true_motors, electrical=False)
    b = build(sc)
    r = simulate(b.plant, b.controller, b.reference, b.settings)
    m = MotorBank(sc.true_motors)
    V, v, i = r["voltage"], r["dq"], r["current"]
    end = (V[:-1] - m.K_b * m.n * v[1:]) / m.R  # the current just before t_k
    expected = m.n * m.K_m * 0.5 * (i[:-1] + end)
    np.testing.assert_allclose(r["tau_motor_est"][1:], expected, rtol=1e-12, atol=1e-12)
    assert np.abs(expected).max() > 1.0


def test_current_estimate_takes_the_measured_current():
    motors = MotorBank(scenario("structured").model_motors)
    est = DeliveredTorque(motors, "current")
    with pytest.raises(ConfigError, match="measured_current"):
        est.mean_current(np.zeros(2), np.zeros(2), 1e-3)
    est.measured_current([0.5, -0.25])
    np.testing.assert_array_equal(est.mean_current(np.ones(2), np.ones(2), 1e-3), [0.5, -0.25])
    with pytest.raises(ConfigError, match="measured_current"):  # one per period
        est.mean_current(np.zeros(2), np.zeros(2), 1e-3)


def test_a_run_with_the_current_estimate_needs_the_current_sensor():
    """Refused before the run, saying how to switch the sensor on; with it on the run goes."""
    with pytest.raises(ConfigError, match=r"--set sensors\.current_sensor=true"):
        _run(duration=0.05, params={"torque_estimate": "current"})
    _, _, r = _run(
        duration=0.05, params={"torque_estimate": "current"}, **{"sensors.current_sensor": True}
    )
    assert r.status == "ok" and r.config["controller"]["torque_estimate"] == "current"


def _batch(scenarios):
    alone = []
    for sc in scenarios:
        b = build(sc)
        alone.append(simulate(b.plant, b.controller, b.reference, b.settings, **b.loop_options))
    builds = [build(sc) for sc in scenarios]
    runs = [BatchRun(b.plant, b.controller, drive=b.loop_options.get("drive")) for b in builds]
    first = builds[0]
    sensors = first.loop_options.get("sensors")
    return alone, simulate_batch(runs, first.reference, first.settings, sensors)


@pytest.mark.parametrize("drive", [None, "realistic"])
def test_batch_equals_the_runs_alone_to_the_bit(drive):
    rows = ({"seed": 0}, {"seed": 7, "learning_rate": 0.02}, {"id_learning_rate": 0.0})
    scs = [
        scenario(
            "structured",
            controller="notc-id",
            drive=drive,
            overrides={"duration": 0.3, **{f"controller.{k}": x for k, x in p.items()}},
        ).with_(reference=MOVING)
        for p in rows
    ]
    alone, batch = _batch(scs)
    for a, b in zip(alone, batch, strict=True):
        assert a.status == b.status == "ok"
        assert list(a.signals) == list(b.signals)
        for name in a.signals:
            np.testing.assert_array_equal(a.signals[name], b.signals[name], err_msg=name)
        assert a.config == b.config
    assert not np.array_equal(batch[0]["v_nn"], batch[1]["v_nn"])
    assert not np.array_equal(batch[0]["v_nn"], batch[2]["v_nn"])


def test_a_clipped_joint_teaches_its_output_nothing():
    """Joint 1 starts 0.01 rad off its reference and its supply is far below what it needs, so
    the drive clips it from the first period on: with the freeze, no error of joint 1 reaches
    the network (neither the PD teaching nor the identification), so its output row (W2[0],
    b2[0]) keeps its initial zeros; joint 2 learns. Without the freeze joint 1's row moves."""
    drive = DriveSpec(supply_voltage=(0.01, 100.0))
    q0 = np.array([0.01, 0.0])
    _, b, r = _run(duration=0.3, drive=drive, q0=q0)
    assert np.all(np.abs(r["v_cmd"][:, 0]) > 0.01)  # clipped at every instant
    V = r["voltage"]
    assert np.all(np.abs(V[:, 0]) <= 0.01 + 1e-12)
    net = b.controller.network
    np.testing.assert_array_equal(net.W2[0], 0.0)
    assert net.b2[0] == 0.0
    assert np.any(net.W2[1] != 0.0)
    _, b2, _ = _run(duration=0.3, drive=drive, q0=q0, params={"freeze_when_saturated": False})
    assert np.any(b2.controller.network.W2[0] != 0.0)


def test_parameters_are_validated_with_the_key_named():
    assert make_params("notc-id", {}) == NOTCIDParams()
    with pytest.raises(ConfigError, match="torque_estimate"):
        make_params("notc-id", {"torque_estimate": "guess"})
    with pytest.raises(ConfigError, match="id_learning_rate"):
        make_params("notc-id", {"id_learning_rate": -1.0})
    with pytest.raises(ConfigError, match="accel_cutoff_hz"):
        make_params("notc-id", {"accel_cutoff_hz": 0.0})


def test_the_low_pass_filters_the_acceleration_difference():
    """With the low-pass, ddq_est (the acceleration the identification sees) is the filtered
    backward difference w_k = c w_{k-1} + (1 - c) (v_k - v_{k-1}) / Ts, c = exp(-2 pi f Ts),
    started at the first difference."""
    f = 40.0
    _, _, r = _run(duration=0.4, params={"accel_cutoff_hz": f})
    raw = np.diff(r["dq"], axis=0) / 1e-3
    c = np.exp(-2 * np.pi * f * 1e-3)
    w = np.empty_like(raw)
    w[0] = raw[0]
    for k in range(1, raw.shape[0]):
        w[k] = c * w[k - 1] + (1 - c) * raw[k]
    np.testing.assert_allclose(r["ddq_est"][1:], w, rtol=1e-9, atol=1e-9)
    assert np.abs(w - raw).max() > 1e-3 * np.abs(raw).max()  # the filter does filter


# -- the update against hand computations (numpy, from the documented equations) -------------


def _small_notc_id(hidden=3):
    sc = scenario(
        "structured", controller="notc-id", overrides={"duration": 0.1, "controller.hidden": hidden}
    )
    sc = sc.with_(reference=MOVING)
    return sc, build(sc).controller


def _logsig(n):
    return 1.0 / (1.0 + np.exp(-n))


def _hand_forward(theta, sizes, x):
    """y = W2 logsig(W1 x + b1) + b2 from the flat vector (W1 | b1 row by row, then W2 | b2)."""
    n_in, n_h, n_out = sizes
    n1 = n_h * (n_in + 1)
    L1 = theta[:n1].reshape(n_h, n_in + 1)
    L2 = theta[n1:].reshape(n_out, n_h + 1)
    a1 = _logsig(L1[:, :n_in] @ x + L1[:, n_in])
    return L2[:, :n_h] @ a1 + L2[:, n_h], a1, L1, L2


def _hand_update(theta, sizes, x, e, alpha):
    """One step of eqs. (1)-(4): S2 = -2 e, S1 = a1 (1 - a1) W2^T S2, W -= alpha S a_prev^T,
    b -= alpha S."""
    n_in, n_h, _ = sizes
    _, a1, L1, L2 = _hand_forward(theta, sizes, x)
    S2 = -2.0 * e
    S1 = a1 * (1.0 - a1) * (L2[:, :n_h].T @ S2)
    W1 = L1[:, :n_in] - alpha * np.outer(S1, x)
    b1 = L1[:, n_in] - alpha * S1
    W2 = L2[:, :n_h] - alpha * np.outer(S2, a1)
    b2 = L2[:, n_h] - alpha * S2
    return np.concatenate([np.column_stack([W1, b1]).ravel(), np.column_stack([W2, b2]).ravel()])


def test_one_control_period_equals_the_documented_updates_by_hand():
    """Identification on the period's sample (rate alpha_id, target (R/(K n)) (tau_m - n^2 J a
    - n^2 B v_mean), tau_m = n K i_mean), then compensation at x_d(t_1)
    (rate alpha, e = V_pd), on a 3-hidden-unit network, computed with numpy by hand."""
    sc, ctl = _small_notc_id()
    net = ctl.network
    assert ctl.torque_estimate == "voltage"
    m = MotorBank(sc.model_motors)
    off, scale = net.input_offset, net.input_scale
    rng = np.random.default_rng(7)
    net.reset()
    ctl.reset()
    net._theta[...] += rng.uniform(-0.3, 0.3, net._theta.shape)  # W2, b2 not zero
    ctl._theta_before[...] = net._theta
    q0, v0 = np.array([0.01, -0.02]), np.array([0.3, -0.1])
    t1 = 1e-3
    q1, v1 = q0 + t1 * np.array([0.35, -0.12]), np.array([0.4, -0.15])
    V0 = ctl.step(0.0, q0, v0)
    theta1 = net._theta.copy()
    ctl.step(t1, q1, v1)
    # identification
    qm, vm, a = 0.5 * (q0 + q1), 0.5 * (v0 + v1), (v1 - v0) / t1
    i_ss = (V0 - m.K_b * m.n * vm) / m.R
    i_mean = i_ss
    if ctl.estimator.electrical:  # full model, first period: it starts at i_0 = i_ss
        tau_e, i_0 = m.L / m.R, i_ss
        i_mean = i_ss + (i_0 - i_ss) * (tau_e / t1) * (1.0 - np.exp(-t1 / tau_e))
    tau_m = m.n * m.K_m * i_mean
    y_t = m.R / (m.K_m * m.n) * (tau_m - m.n**2 * m.J_m * a - m.n**2 * m.B_m * vm)
    xs = (np.concatenate([qm, vm, a]) - off) * scale
    y_s = _hand_forward(theta1, net.sizes, xs)[0]
    theta2 = _hand_update(theta1, net.sizes, xs, y_t - y_s, ctl.id_learning_rate)
    np.testing.assert_allclose(
        ctl.signals["id_error"], m.K_m * m.n / m.R * (y_s - y_t), rtol=1e-10, atol=1e-12
    )
    # compensation
    qd, vd, ad, _ = ctl.reference.sample(t1)
    xd = (np.concatenate([qd, vd, ad]) - off) * scale
    y_d = _hand_forward(theta2, net.sizes, xd)[0]
    np.testing.assert_allclose(ctl.signals["v_nn"], y_d, rtol=1e-12, atol=1e-15)
    theta3 = _hand_update(theta2, net.sizes, xd, ctl.base.signals["v_pd"], net.learning_rate)
    np.testing.assert_allclose(net._theta, theta3, rtol=1e-12, atol=1e-15)
    assert not np.allclose(theta3, theta1)


def test_the_identification_step_is_the_gradient_of_its_loss_by_central_differences():
    """theta_before - theta_after = alpha_id grad J, J(theta) = |y_t - y(x_s; theta)|^2 with
    y_t fixed: central differences of J w.r.t. a few weights of each layer."""
    _, ctl = _small_notc_id()
    net = ctl.network
    rng = np.random.default_rng(3)
    ctl.reset()
    net._theta[...] += rng.uniform(-0.3, 0.3, net._theta.shape)
    q0, v0 = np.array([0.02, 0.01]), np.array([0.2, 0.1])
    t1 = 1e-3
    ctl.step(0.0, q0, v0)
    # the period's sample and target as the controller forms them (the identification alone)
    before = net._theta.copy()
    ctl._identify(t1, q0 + t1 * v0, np.array([0.25, 0.05]))
    step = before - net._theta
    alpha_id = ctl.id_learning_rate
    n_q, n_v = ctl.nq, ctl.nv
    x_raw = ctl._sample[: n_q + 2 * n_v].copy()
    y_t = ctl._to_volts * ctl._sample[n_q + 2 * n_v :]
    x = (x_raw - net.input_offset) * net.input_scale

    def loss(theta):
        r = y_t - _hand_forward(theta, net.sizes, x)[0]
        return float(r @ r)

    n1 = net.sizes[1] * (net.sizes[0] + 1)
    picks = [0, 4, n1 - 1, n1, n1 + 2, len(before) - 1]  # W1, b1, W2, b2 entries
    h = 1e-6
    for i in picks:
        d = np.zeros_like(before)
        d[i] = h
        fd = (loss(before + d) - loss(before - d)) / (2 * h)
        assert step[i] / alpha_id == pytest.approx(fd, rel=1e-6, abs=1e-9), i
    assert np.abs(step[picks]).max() > 0.0
