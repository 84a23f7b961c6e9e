"""The fast loop: RK4 stepper against the plain per-stage RK4, divergence, controller hooks."""

import numpy as np
import pytest

from notc_pin.apps.runner import run
from notc_pin.control import TwoLayerPerceptron
from notc_pin.errors import ConfigError
from notc_pin.models import Payload, attach_payload
from notc_pin.scenarios.resolve import PAPER_SCENARIOS
from notc_pin.scenarios.scenario import NOTCConfig, build
from notc_pin.sim import (
    JointFriction,
    ManifoldStepper,
    Plant,
    RK4Stepper,
    SimulationSettings,
    SineTorque,
    StepTorque,
    SumTorque,
    simulate,
)
from notc_pin.sim.steppers import block_for, check_steps

H = 2e-4


def _plants():
    b = build(PAPER_SCENARIOS["notc-disturbed"])
    m, motors = b.true_model, b.plant.motors
    loaded = attach_payload(m, Payload("link2", 0.5, (0.1, 0.0, 0.0)))
    dist = SumTorque([StepTorque(0.1003, (-2.0, 1.0)), SineTorque((0.5, 0.3), 7.0, start=0.1)])
    return {
        "electrical": Plant(m, motors, StepTorque(0.1, (-2.0, -2.0))),
        "reduced": Plant(m, motors, StepTorque(0.1, (-2.0, -2.0)), electrical=False),
        "friction+sine": Plant(m, motors, dist, friction=JointFriction((0.1, 0.2), (0.3, 0.1))),
        "payload mid-period": Plant(m, motors, model_changes=((0.1006, loaded),)),
    }


@pytest.mark.parametrize("name", list(_plants()))
def test_stepper_equals_plain_rk4(name):
    plant = _plants()[name]
    rng = np.random.default_rng(1)
    x = plant.make_state(rng.normal(size=2), rng.normal(size=2), rng.normal(size=2))
    stepper = plant.stepper(H, 5)
    stepper.set_state(x)
    for k in range(200):  # 0.1 s to 0.12 s in control periods of 5 sub-steps: crosses the events
        V = 3.0 * rng.normal(size=2)
        t = 0.1 + k * 5 * H
        stepper.voltage[:] = V
        stepper.advance(t, 5)
        a0 = plant.acceleration(t, x, V)
        for s in range(5):
            x = plant.rk4_step(t + s * H, x, V, H)
        np.testing.assert_allclose(stepper.x, x, rtol=1e-11, atol=1e-12)
        np.testing.assert_allclose(stepper.start_acceleration, a0, rtol=1e-11, atol=1e-9)


def test_divergence_stops_at_first_row_out_of_bounds():
    from notc_pin.analysis.metrics import Windows

    sc = PAPER_SCENARIOS["notc-disturbed"].with_(
        duration=1.0,
        windows=Windows((0.0, 0.5), (0.0, 0.5), (0.5, 1.0)),
        notc=NOTCConfig(learning_rate=50.0),
    )
    b = build(sc)
    from dataclasses import replace

    # the current bound alone (the voltage bound would trip first)
    res = simulate(b.plant, b.controller, b.reference, replace(b.settings, max_voltage=1e12))
    assert res.status == "diverged"
    assert "exceeds max_current" in res.message
    i = np.abs(res["current"])
    assert i[-1].max() > 1e3 and i[:-1].max() <= 1e3  # the log ends at the first bad row
    assert f"t={res.time[-1]:.4f} s" in res.message
    # the voltage bound
    res = simulate(b.plant, b.controller, b.reference, b.settings)
    assert res.status == "diverged" and "exceeds max_voltage" in res.message
    V = np.abs(res["voltage"])
    assert V[-1].max() > 1e4 and V[:-1].max() <= 1e4


def test_controller_off_grid_matches_grid():
    b = build(PAPER_SCENARIOS["ct-disturbed"])
    c = b.controller
    q, v = np.array([0.01, -0.02]), np.array([0.1, 0.0])
    c.reset()
    V_plain = c.step(2.0, q, v).copy()  # before prepare: samples the reference
    sig_plain = {k: a.copy() for k, a in c.signals.items()}
    c.prepare(np.arange(10001) * 1e-3)
    c.reset()
    V_grid = c.step(2.0, q, v).copy()
    np.testing.assert_allclose(V_grid, V_plain, rtol=1e-14)
    for k, a in sig_plain.items():
        np.testing.assert_allclose(c.signals[k], a, rtol=1e-14)
    V_off = c.step(2.00005, q, v)  # off the grid: still correct
    assert np.all(np.isfinite(V_off))


def test_controller_without_prepare_hook_still_runs():
    from notc_pin.control import Controller

    class MotorPD(Controller):  # the README's example: no prepare()
        signal_names = ("v_pd", "em")

        def __init__(self, n, kp, kd, reference):
            super().__init__()
            self.nv, self.n, self.kp, self.kd, self.ref = len(n), np.asarray(n), kp, kd, reference
            self._init_signals()

        def reset(self):
            for a in self.signals.values():
                a[:] = 0.0

        def step(self, t, q, v):
            qd, vd, _, _ = self.ref.sample(t)
            self.signals["em"][:] = self.n * (qd - q)
            self.signals["v_pd"][:] = self.kp * self.signals["em"] + self.kd * self.n * (vd - v)
            return self.signals["v_pd"].copy()

    b = build(PAPER_SCENARIOS["ct-disturbed"])
    ctrl = MotorPD(b.plant.motors.n, np.array([7.45, 9.4]), np.array([5.0, 0.2]), b.reference)
    res = simulate(b.plant, ctrl, b.reference, SimulationSettings(duration=0.2))
    assert res.status == "ok" and res["em"].shape == (201, 2)
    np.testing.assert_allclose(res["em"], b.plant.motors.n * (res["q_des"] - res["q"]))


def test_network_update_is_eqs_1_to_4():
    net = TwoLayerPerceptron(2, 3, 2, 0.05, seed=4)
    rng = np.random.default_rng(0)
    W1, b1, W2, b2 = (a.copy() for a in (net.W1, net.b1, net.W2, net.b2))
    W2 += rng.normal(size=W2.shape)
    net.W2[:] = W2
    x, e = rng.normal(size=2), rng.normal(size=2)
    y = net.forward(x).copy()
    a1 = 1.0 / (1.0 + np.exp(-(W1 @ x + b1)))
    np.testing.assert_allclose(y, W2 @ a1 + b2, rtol=1e-14)
    net.train(e)
    S2 = -2.0 * e
    S1 = a1 * (1 - a1) * (W2.T @ S2)
    np.testing.assert_allclose(net.W1, W1 - 0.05 * np.outer(S1, x), rtol=1e-14)
    np.testing.assert_allclose(net.b1, b1 - 0.05 * S1, rtol=1e-14)
    np.testing.assert_allclose(net.W2, W2 - 0.05 * np.outer(S2, a1), rtol=1e-14)
    np.testing.assert_allclose(net.b2, b2 - 0.05 * S2, rtol=1e-14)
    norm = np.sqrt(sum(np.sum(a**2) for a in (net.W1, net.b1, net.W2, net.b2)))
    assert net.weight_norm() == pytest.approx(norm, rel=1e-14)
    p = net.parameters()
    np.testing.assert_array_equal(p[:6], net.W1.ravel())


@pytest.mark.slow
def test_measurement_noise_run_is_seeded():
    from notc_pin.sim import MeasurementNoise

    sc = PAPER_SCENARIOS["ct-disturbed"].with_(duration=10.0, noise=MeasurementNoise(1e-4, 3))
    a, b = run(sc), run(sc)
    np.testing.assert_array_equal(a["q_meas"], b["q_meas"])
    # the noise is exactly the seeded draw N(0, 1e-4^2) of numpy's default generator, one row per
    # control instant: q_meas = q + noise in floating point, so q_meas - q equals the draw to
    # within one rounding of q (|q| <= 0.2 rad: 2.8e-17 rad)
    draw = np.random.default_rng(3).normal(0.0, 1e-4, size=a["q"].shape)
    np.testing.assert_allclose(a["q_meas"] - a["q"], draw, rtol=0, atol=1e-16)
    other = run(sc.with_(noise=MeasurementNoise(1e-4, 4)))
    assert not np.array_equal(other["q_meas"] - other["q"], a["q_meas"] - a["q"])


def test_stepper_block_sizes_agree():
    plant = _plants()["electrical"]
    x = plant.make_state(np.array([0.1, -0.2]), np.array([0.3, 0.1]), np.array([0.5, -0.2]))
    out = []
    for block in (1, 5):
        st = RK4Stepper(plant, H, block=block)
        st.set_state(x)
        st.voltage[:] = (2.0, -1.0)
        st.advance(0.0995, 10)  # crosses the step at 0.1 s
        out.append(st.x.copy())
    np.testing.assert_allclose(out[0], out[1], rtol=1e-12, atol=1e-14)


def _early_step_run(h: float):
    """The paper's NOTC run for 0.3 s with the 2 N m step at 0.1 s (the arm is moved by it)."""
    from notc_pin.analysis.metrics import Windows
    from notc_pin.scenarios.scenario import StepDisturbance

    w = Windows((0.0, 0.1), (0.0, 0.1), (0.2, 0.3))
    sc = PAPER_SCENARIOS["notc-disturbed"].with_(
        duration=0.3, windows=w, h=h, disturbance=StepDisturbance(0.1, (-2.0, -2.0))
    )
    return run(sc)


@pytest.mark.slow
def test_substep_counts_converge_at_fourth_order():
    """The voltage is held over each control period and h divides Ts, so every period is a smooth
    ODE and RK4's global error is C h^4: halving h divides the error by 16. With errors measured
    against h = Ts/40, the reference's own error is (1/8)^4 = 2.4e-4 of the coarsest error below,
    far inside the accepted band [16/sqrt(2), 16 sqrt(2)] (order between 3.5 and 4.5)."""
    ref = _early_step_run(2.5e-5)
    # the step changes the motor currents by about tau / (n K_m) = 2 / (88 x 0.047) = 0.48 A:
    # the comparison is not one of a resting state
    assert np.abs(ref["current"] - ref["current"][0]).max() > 0.1
    err = {}
    for h in (1e-3, 5e-4, 2e-4, 1e-4, 5e-5):
        res = _early_step_run(h)
        assert res.status == "ok"
        err[h] = np.abs(res["current"] - ref["current"]).max()
    # h = 1 ms is coarse for the 0.69 ms electrical time constant: stable, larger error
    assert err[1e-3] > err[5e-4] > err[2e-4] > err[1e-4] > err[5e-5] > 0
    for coarse, fine in ((2e-4, 1e-4), (1e-4, 5e-5)):
        assert 16 / np.sqrt(2) < err[coarse] / err[fine] < 16 * np.sqrt(2), (coarse, err)


def test_block_for_folds_small_arms_and_short_periods_only():
    assert block_for(3, 10) == 10 and block_for(1, 1) == 1 and block_for(2, 5) == 5
    assert block_for(4, 5) == 1  # larger arms: one sub-step per map
    assert block_for(3, 11) == 1  # long periods: the maps would grow


def test_check_steps_counts_substeps_and_refuses_non_multiples():
    assert check_steps(1e-3, 2e-4) == 5
    assert check_steps(1e-3, 1e-3) == 1
    assert check_steps(0.3, 0.1) == 3  # 0.3 / 0.1 = 2.9999999999999996 rounds to 3
    for Ts, h, ratio in (
        (1e-3, 3e-4, "3.33333"),
        (1e-4, 3e-4, "0.333333"),
        (1e-3, 1e-3 * (1 + 1e-6), "0.999999"),
    ):
        with pytest.raises(ConfigError, match=rf"integer multiple of h={h} s \(Ts/h = {ratio}\)$"):
            check_steps(Ts, h)
    with pytest.raises(ConfigError, match=r"^Ts \(control period, s\) must be > 0"):
        check_steps(0.0, 1e-4)
    with pytest.raises(ConfigError, match=r"^h \(integration step, s\) must be > 0"):
        check_steps(1e-3, -1e-4)


def _wheel_plant(electrical: bool = True):
    """One continuous joint (nq = 2, nv = 1)."""
    import pinocchio as pin
    from mech_helpers import motors

    model = pin.Model()
    model.addJoint(0, pin.JointModelRUBZ(), pin.SE3.Identity(), "wheel")
    model.appendBodyToJoint(1, pin.Inertia.FromCylinder(1.0, 0.1, 0.05), pin.SE3.Identity())
    return Plant(model, motors(1), electrical=electrical)


def test_steppers_refuse_bad_arguments():
    plant = _plants()["electrical"]
    with pytest.raises(ConfigError, match="nq == nv"):
        RK4Stepper(_wheel_plant(), H)
    for bad in (0, -2):
        with pytest.raises(ConfigError, match="RK4Stepper.block must be >= 1"):
            RK4Stepper(plant, H, block=bad)
    for make in (lambda: RK4Stepper(plant, 0.0), lambda: ManifoldStepper(plant, -H)):
        with pytest.raises(ConfigError, match=r"^h \(integration step, s\) must be > 0"):
            make()
    st = RK4Stepper(plant, H, block=5)
    assert (st.block, st.n_stages) == (5, 20)
    with pytest.raises(ConfigError, match="multiple of 5"):
        st.advance(0.0, 7)
    default = RK4Stepper(plant, H)
    assert (default.block, default.n_stages, default.h) == (1, 4, H)


@pytest.mark.parametrize("electrical", [True, False])
def test_manifold_stepper_on_a_continuous_joint_is_rk4_on_the_circle(electrical):
    """A wheel spun at 5 rad/s under 1.5 V: the stepper's state after 4 sub-steps is 4 plain
    rk4_step calls, its angle stays on the unit circle and the start acceleration is the
    plant's at t."""
    p = _wheel_plant(electrical)
    st = p.stepper(H, 4)
    assert isinstance(st, ManifoldStepper)
    x0 = p.make_state(np.array([np.cos(0.3), np.sin(0.3)]), np.array([5.0]), np.array([0.2]))
    # the reduced model's current (V - K_b n v) / R, so its acceleration, depends on V
    st.set_state(x0)
    st.voltage[:] = 1.5
    st.advance(0.2, 4)
    x = x0
    for s in range(4):
        x = p.rk4_step(0.2 + s * H, x, np.array([1.5]), H)
    np.testing.assert_allclose(st.x, x, rtol=1e-14, atol=1e-15)
    assert not np.allclose(st.x, x0)
    assert np.hypot(st.x[0], st.x[1]) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(
        st.start_acceleration, p.acceleration(0.2, x0, np.array([1.5])), rtol=1e-14
    )


@pytest.mark.parametrize("block", [1, 5])
def test_linear_map_stepper_takes_a_sine_at_the_stage_times(block):
    """A 2.7 Hz sine (not a whole number of periods per second, so a stage time off by 1 s
    shows): the stepper equals Plant.rk4_step, whose stages are at t, t + h/2, t + h/2, t + h."""
    plant = Plant(
        _plants()["electrical"].model, _plants()["electrical"].motors, SineTorque((2.0, -1.5), 2.7)
    )
    x = plant.make_state(np.array([0.1, -0.2]), np.array([0.3, 0.1]), np.array([0.5, -0.2]))
    st = RK4Stepper(plant, 1e-3, block=block)
    st.set_state(x)
    st.voltage[:] = (2.0, -1.0)
    st.advance(0.1, 5)
    for s in range(5):
        x = plant.rk4_step(0.1 + s * 1e-3, x, np.array([2.0, -1.0]), 1e-3)
    np.testing.assert_allclose(st.x, x, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("block", [1, 5])
def test_every_stage_is_pin_aba_in_the_world_convention_to_the_bit(block):
    """The stepper calls abaInParallel of one column into z: each stage's accelerations are
    exactly pin.aba of that stage's inputs (q, v, tau = U z) in the WORLD convention."""
    import pinocchio as pin

    from notc_pin.sim.steppers import ABA_CONVENTION

    plant = _plants()["friction+sine"]
    st = RK4Stepper(plant, H, block=block)
    rng = np.random.default_rng(3)
    x0 = plant.make_state(rng.normal(size=2), rng.normal(size=2), rng.normal(size=2))
    st.set_state(x0)
    st.voltage[:] = (1.5, -0.5)
    st.advance(0.0, block)  # one block
    z = st.z.copy()  # its work vector: the stages' inputs and outputs, the state after it
    z[: plant.nx] = x0  # (the state the block started from)
    nv, data = plant.nv, plant.model.createData()
    for U, a0 in zip(st.maps.stage_maps, st.maps.stage_rows, strict=True):
        u = U.dot(z[:a0])
        tau = u[2 * nv :] + plant.friction.torque(u[nv : 2 * nv])
        a = pin.aba(plant.model, data, u[:nv], u[nv : 2 * nv], tau, ABA_CONVENTION)
        np.testing.assert_array_equal(z[a0 : a0 + nv], a)
