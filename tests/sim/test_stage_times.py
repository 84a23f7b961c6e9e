"""Inputs inside an RK4 sub-step: smooth torques at the stage times (fourth order), switches at
sub-step starts; the sum of many steps as one switch table."""

import numpy as np
import pytest

from notc_pin.models import Payload, attach_payload, paper_arm, paper_motors
from notc_pin.sim import (
    ManifoldStepper,
    NoTorque,
    PiecewiseConstantTorque,
    Plant,
    RK4Stepper,
    SineTorque,
    StepTorque,
    SumTorque,
)

MODEL = paper_arm(with_visuals=False).model
MOTORS = paper_motors(True)
X0 = (np.array([0.3, -0.5]), np.array([0.5, -1.0]), np.array([0.2, 0.1]))
V = np.array([2.0, -1.0])


def _stepper(kind, plant, h):
    if kind == "manifold":
        return ManifoldStepper(plant, h)
    return RK4Stepper(plant, h, block=1 if kind == "linear-map" else 5)


def _run(kind, plant, h, t0, steps):
    st = _stepper(kind, plant, h)
    st.set_state(plant.make_state(*X0))
    st.voltage[:] = V
    st.advance(t0, steps)
    return st.x.copy()


@pytest.mark.parametrize("kind", ["linear-map", "linear-map block 5", "manifold"])
def test_fourth_order_under_sine_torque(kind):
    # a 3 Hz sine (plus a step switched on before the stretch) on the full electrical model
    dist = SumTorque([StepTorque(0.05, (0.5, -0.5)), SineTorque((1.0, 0.5), 3.0, phase=0.3)])
    plant = Plant(MODEL, MOTORS, dist)
    T, t0 = 0.02, 0.1  # a 20 ms stretch
    counts = (25, 50, 100)  # h = 0.8, 0.4, 0.2 ms; all multiples of the block of 5
    ref = _run(kind, plant, T / 1600, t0, 1600)
    err = [np.max(np.abs(_run(kind, plant, T / n, t0, n) - ref)) for n in counts]
    # the reference's own error is (1/16)^4 of the finest run's, so it moves the ratios < 0.1 %
    ratios = [err[0] / err[1], err[1] / err[2]]
    # observed order log2(ratio) must be nearer 4 than 3 or 5: ratio in [16/sqrt 2, 16 sqrt 2]
    # (inputs held over the sub-step give order 1, ratio 2)
    for r in ratios:
        assert 16.0 / np.sqrt(2.0) < r < 16.0 * np.sqrt(2.0), (err, ratios)


def _loaded():
    return attach_payload(MODEL, Payload("link2", 0.5, (0.1, 0.0, 0.0)))


SWITCHES = {
    # name: (plant with the switch at t_s, plant before it, plant after it)
    "step": (
        lambda ts: Plant(MODEL, MOTORS, StepTorque(ts, (-2.0, 1.0))),
        lambda: Plant(MODEL, MOTORS, NoTorque(2)),
        lambda: Plant(MODEL, MOTORS, StepTorque(-1.0, (-2.0, 1.0))),
    ),
    "step in a sum with a sine": (
        lambda ts: Plant(
            MODEL, MOTORS, SumTorque([StepTorque(ts, (-2.0, 1.0)), SineTorque((0.4, 0.2), 7.0)])
        ),
        lambda: Plant(MODEL, MOTORS, SineTorque((0.4, 0.2), 7.0)),
        lambda: Plant(
            MODEL, MOTORS, SumTorque([StepTorque(-1.0, (-2.0, 1.0)), SineTorque((0.4, 0.2), 7.0)])
        ),
    ),
    "payload": (
        lambda ts: Plant(MODEL, MOTORS, model_changes=((ts, _loaded()),)),
        lambda: Plant(MODEL, MOTORS),
        lambda: Plant(_loaded(), MOTORS),
    ),
}


@pytest.mark.parametrize("kind", ["linear-map", "linear-map block 5", "manifold"])
@pytest.mark.parametrize("name", list(SWITCHES))
def test_switch_acts_from_the_substep_that_starts_at_it(name, kind):
    """A control period of 5 sub-steps from t0 with a switch at t0 + 3h (or inside the third
    sub-step, or a rounding hair either side of t0 + 3h): the result is 3 sub-steps of the
    plant without it, then 2 of the plant with it."""
    with_switch, before, after = SWITCHES[name]
    h, t0 = 2e-4, 0.1
    b, a = before(), after()

    def pieces(k):
        x = b.make_state(*X0)
        for s in range(k):
            x = b.rk4_step(t0 + s * h, x, V, h)
        for s in range(k, 5):
            x = a.rk4_step(t0 + s * h, x, V, h)
        return x

    expected = pieces(3)
    # sums are ordered differently in the linear-map stepper: a few ulps of O(1) numbers
    tol = dict(rtol=1e-11, atol=1e-12)
    for ts in (t0 + 3 * h, t0 + 3 * h - 1e-12, t0 + 3 * h + 1e-12, t0 + 2.5 * h):
        np.testing.assert_allclose(_run(kind, with_switch(ts), h, t0, 5), expected, **tol)
    # switching one sub-step early or late is far outside that tolerance
    for k in (2, 4):
        assert not np.allclose(pieces(k), expected, **tol)


def test_stage_torque_switches_at_substep_start_and_follows_the_sine():
    w = 2 * np.pi * 3.0
    sine = SineTorque((1.0, -2.0), 3.0, phase=0.2, start=0.5)
    step = StepTorque(0.5, (0.3, 0.4))
    total = SumTorque([step, sine])
    assert total.smooth and sine.smooth and not step.smooth
    # the sub-step starting before the switch sees neither part, even at stage time 0.5001
    np.testing.assert_array_equal(total.stage_torque(0.4999, 0.5001), (0.0, 0.0))
    t0, t = 0.5, 0.5001
    want = np.array([0.3, 0.4]) + np.array([1.0, -2.0]) * np.sin(w * (t - 0.5) + 0.2)
    np.testing.assert_allclose(total.stage_torque(t0, t), want, rtol=1e-15)


def _steps(rng, k):
    times = np.round(rng.uniform(0.0, 10.0, k), 3)
    times[1] = times[0]  # two steps at the same time
    return [StepTorque(t, rng.normal(size=2)) for t in times]


def test_sum_of_steps_is_the_plain_sum_bit_for_bit():
    rng = np.random.default_rng(7)
    steps = _steps(rng, 60)
    table = PiecewiseConstantTorque(steps)
    nested = SumTorque([SumTorque(steps[:20]), NoTorque(2), *steps[20:]])
    on = np.array([s.time for s in steps])
    probes = np.concatenate(
        [rng.uniform(-1.0, 11.0, 300), on, on - 0.5e-9, on - 2e-9, on + 1e-12, [-5.0, 20.0]]
    )
    for t in probes:
        plain = np.zeros(2)
        for s in steps:  # the definition: add every step's torque in order
            plain += s.torque(t)
        np.testing.assert_array_equal(table.torque(t), plain)
        np.testing.assert_array_equal(nested.torque(t), plain)
        np.testing.assert_array_equal(nested.stage_torque(t, t + 1e-4), plain)
    for t0 in probes[:200]:
        for t1 in (t0 + 1e-3, t0 + 0.5, t0 + 5.0):
            plain = all(s.constant_on(t0, t1) for s in steps)
            assert table.constant_on(t0, t1) == plain
            assert nested.constant_on(t0, t1) == plain
    assert not nested.smooth
