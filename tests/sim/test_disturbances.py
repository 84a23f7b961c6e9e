"""External torques: values against their formulas, the switch-on tolerance, constant_on against
its definition (one value over the whole interval), validation and read-only outputs."""

import numpy as np
import pytest

from notc_pin.errors import ConfigError
from notc_pin.sim import (
    ExternalTorque,
    NoTorque,
    PiecewiseConstantTorque,
    SineTorque,
    StepTorque,
    SumTorque,
)

TS = 0.5  # switch time [s]


def constant_by_definition(f: ExternalTorque, t0: float, t1: float) -> bool:
    """True if f.torque is the same at t0, t1 and 15 times in between."""
    ref = f.torque(t0).copy()
    return all(np.array_equal(f.torque(t), ref) for t in (*np.linspace(t0, t1, 17), t1))


# intervals ending or starting on, or a hair around, the switch-on time TS - 1e-9
EDGES = [
    (0.0, 0.4),
    (0.0, TS - 2e-9),
    (0.0, TS - 1e-9),
    (0.0, TS - 0.5e-9),
    (0.0, TS),
    (TS - 1e-9, 1.0),
    (TS - 2e-9, 1.0),
    (TS, 1.0),
    (0.7, 3.0),
]


def test_step_switches_on_a_tolerance_before_its_time():
    s = StepTorque(TS, (1.5, -2.0))
    on, off = np.array([1.5, -2.0]), np.zeros(2)
    for t, want in (
        (0.0, off),
        (TS - 2e-9, off),
        (TS - 1e-9, on),
        (TS - 0.5e-9, on),
        (TS, on),
        (9.0, on),
    ):
        np.testing.assert_array_equal(s.torque(t), want, err_msg=str(t))
        # a piecewise-constant torque takes the sub-step start's value at every stage
        np.testing.assert_array_equal(s.stage_torque(t, t + 1e-3), want)
    np.testing.assert_array_equal(s.stage_torque(TS - 1e-3, TS + 1e-4), off)
    assert not s.smooth and not NoTorque(2).smooth
    assert repr(s) == "StepTorque(time=0.5, torque=[1.5, -2.0])"


@pytest.mark.parametrize("t0, t1", EDGES)
def test_constant_on_is_its_definition(t0, t1):
    step = StepTorque(TS, (1.5, -2.0))
    sine = SineTorque((1.0, 0.5), 3.0, start=TS)
    table = PiecewiseConstantTorque([StepTorque(TS, (1.0, 0.0)), StepTorque(2.0, (0.0, 1.0))])
    zero = NoTorque(2)
    for f in (
        step,
        table,
        zero,
        SumTorque([step, zero]),
        SumTorque([step, StepTorque(0.6, (1.0, 1.0))]),
    ):
        assert f.constant_on(t0, t1) == constant_by_definition(f, t0, t1), (f, t0, t1)
    # a sine is constant only while it is off
    assert sine.constant_on(t0, t1) == (t1 < TS - 1e-9)
    assert SumTorque([step, sine]).constant_on(t0, t1) == (t1 < TS - 1e-9)


def test_sine_is_its_formula_and_switches_on_at_substep_starts():
    A, f, phase = np.array([1.0, -0.5]), 3.0, 0.4
    s = SineTorque(tuple(A), f, phase=phase, start=TS)
    assert s.smooth
    for t in (TS - 1e-9, TS, 0.61, 2.0):
        np.testing.assert_allclose(
            s.torque(t), A * np.sin(2 * np.pi * f * (t - TS) + phase), rtol=1e-13
        )
    for t in (0.0, TS - 2e-9):
        np.testing.assert_array_equal(s.torque(t), 0.0)
    # stage times: on/off decided at the sub-step start t0, the sine taken at t
    np.testing.assert_array_equal(s.stage_torque(TS - 1e-4, TS + 1e-4), 0.0)
    np.testing.assert_allclose(
        s.stage_torque(TS - 1e-9, TS + 1e-4), A * np.sin(2 * np.pi * f * 1e-4 + phase), rtol=1e-12
    )
    t = TS + 1e-4
    np.testing.assert_allclose(
        s.stage_torque(TS, t), A * np.sin(2 * np.pi * f * (t - TS) + phase), rtol=1e-13
    )
    # and off again when asked before the start after being on (the output buffer is reset)
    np.testing.assert_array_equal(s.torque(0.0), 0.0)
    # defaults: phase 0, start 0
    d = SineTorque((2.0,), 2.0)
    np.testing.assert_allclose(d.torque(0.125), 2.0, rtol=1e-15)  # sin(pi / 2)
    np.testing.assert_allclose(d.torque(0.0), 0.0, atol=0)


def test_default_stage_torque_and_constant_on_of_an_external_torque():
    class Ramp(ExternalTorque):
        def torque(self, t):
            return np.array([t])

    r = Ramp()
    assert not r.smooth
    np.testing.assert_array_equal(r.stage_torque(0.2, 0.3), [0.2])  # held at t0
    assert r.constant_on(0.0, 0.0) is False  # the safe default


def test_outputs_are_read_only():
    s = StepTorque(TS, (1.0, 2.0))
    for a in (
        s.torque(0.0),
        s.torque(1.0),
        NoTorque(2).torque(0.0),
        SumTorque([NoTorque(2)]).torque(0.0),
    ):
        with pytest.raises(ValueError):
            a[0] = 1.0
    table = PiecewiseConstantTorque([s])
    assert table.steps == (s,)
    for t in (0.0, 1.0):
        with pytest.raises(ValueError):
            table.torque(t)[0] = 1.0


def test_sum_of_parts():
    step = StepTorque(TS, (1.0, -1.0))
    sine = SineTorque((0.3, 0.2), 5.0, phase=0.1)
    total = SumTorque([step, SumTorque([sine, NoTorque(2)]), StepTorque(0.8, (0.5, 0.5))])
    assert total.smooth
    for t0, t in ((0.0, 0.0), (0.2, 0.21), (TS, TS + 1e-4), (0.9, 0.95)):
        want = step.torque(t0) + StepTorque(0.8, (0.5, 0.5)).torque(t0) + sine.torque(t)
        np.testing.assert_allclose(total.stage_torque(t0, t), want, rtol=1e-15, atol=1e-17)
        want = step.torque(t) + StepTorque(0.8, (0.5, 0.5)).torque(t) + sine.torque(t)
        np.testing.assert_allclose(total.torque(t), want, rtol=1e-15, atol=1e-17)
    # one part: the sum is that part (smooth or not, stage values included)
    one = SumTorque([sine])
    assert one.smooth
    np.testing.assert_array_equal(one.stage_torque(0.1, 0.15), sine.stage_torque(0.1, 0.15))
    np.testing.assert_array_equal(one.torque(0.15), sine.torque(0.15))
    assert not one.constant_on(0.0, 1.0)
    steps_only = SumTorque([step, StepTorque(0.8, (0.5, 0.5))])
    assert not steps_only.smooth
    np.testing.assert_array_equal(steps_only.torque(1.0), [1.5, -0.5])
    # zero parts only: the zero torque of the right size
    none = SumTorque([NoTorque(3), NoTorque(3)])
    np.testing.assert_array_equal(none.torque(1.0), np.zeros(3))
    np.testing.assert_array_equal(none.stage_torque(1.0, 1.1), np.zeros(3))
    assert none.torque(1.0).dtype == float and not none.smooth
    assert none.constant_on(0.0, 10.0)


def test_sum_of_two_sines_sums_at_the_stage_time():
    a = SineTorque((1.0,), 2.0)
    b = SineTorque((0.5,), 3.0, start=0.3)
    total = SumTorque([a, b])
    for t0, t in ((0.2, 0.25), (0.3, 0.35)):
        want = np.sin(2 * np.pi * 2.0 * t) + (
            0.5 * np.sin(2 * np.pi * 3.0 * (t - 0.3)) if t0 >= 0.3 else 0.0
        )
        np.testing.assert_allclose(total.stage_torque(t0, t), [want], rtol=1e-14)
        want = np.sin(2 * np.pi * 2.0 * t) + (
            0.5 * np.sin(2 * np.pi * 3.0 * (t - 0.3)) if t >= 0.3 else 0.0
        )
        np.testing.assert_allclose(total.torque(t), [want], rtol=1e-14)


@pytest.mark.parametrize(
    "make, words",
    [
        (lambda: StepTorque(float("nan"), (1.0,)), "StepTorque.time"),
        (lambda: StepTorque(0.0, (1.0, float("inf"))), "StepTorque.torque"),
        (lambda: SineTorque((float("nan"),), 1.0), "SineTorque.amplitude"),
        (lambda: SineTorque((1.0,), float("nan")), "SineTorque.frequency (Hz)"),
        (lambda: SineTorque((1.0,), 1.0, phase=float("inf")), "SineTorque.phase (rad)"),
        (lambda: SineTorque((1.0,), 1.0, start=float("nan")), "SineTorque.start (s)"),
        (
            lambda: PiecewiseConstantTorque([]),
            "PiecewiseConstantTorque.steps must hold at least one StepTorque",
        ),
        (
            lambda: PiecewiseConstantTorque([StepTorque(0.0, (1.0,)), StepTorque(1.0, (1.0, 2.0))]),
            "PiecewiseConstantTorque.steps: a step has 2 joints, not 1",
        ),
        (lambda: SumTorque([]), "SumTorque.parts must hold at least one torque"),
    ],
)
def test_bad_parameters_are_named(make, words):
    with pytest.raises(ConfigError) as err:
        make()
    assert str(err.value).startswith(words) and "\n" not in str(err.value)
