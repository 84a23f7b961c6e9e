"""BatchRK4Stepper and side_by_side against the single-run integrator and pin.aba per arm.

The single-run RK4Stepper is the reference (itself checked against Plant.rk4_step and closed
forms in test_steppers.py / test_plant.py); a batch must reproduce each run's state to the bit,
whatever mix of models, motors, friction and external torques the runs have.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from mech_helpers import arm, motors

from notc_pin.errors import ConfigError
from notc_pin.models import DCMotor, MotorBank
from notc_pin.sim import (
    Backlash,
    JointElasticity,
    JointFriction,
    LuGreFriction,
    Plant,
    RK4Stepper,
    SineTorque,
    StepTorque,
)
from notc_pin.sim.steppers import ABA_CONVENTION, BatchRK4Stepper, side_by_side


def _heavier(model: pin.Model, scale: float) -> pin.Model:
    m = pin.Model(model)
    for j in range(1, m.njoints):
        inertia = m.inertias[j]
        inertia.mass = inertia.mass * scale
        m.inertias[j] = inertia
    return m


def test_side_by_side_gives_each_arms_accelerations_to_the_bit():
    base = arm(2, vertical_plane=True)
    models = [_heavier(base, s) for s in (1.0, 1.3, 0.7)]
    for m, a in zip(models, (0.01, 0.02, 0.03), strict=True):
        m.armature = np.array([a, 2 * a])
    both = side_by_side(models)
    assert both.nv == 6 and both.njoints == 7
    rng = np.random.default_rng(5)
    q, v, tau = (rng.uniform(-2, 2, (3, 2)) for _ in range(3))
    a = pin.aba(both, both.createData(), q.ravel(), v.ravel(), tau.ravel(), ABA_CONVENTION)
    for k, m in enumerate(models):
        alone = pin.aba(m, m.createData(), q[k], v[k], tau[k], ABA_CONVENTION)
        np.testing.assert_array_equal(a[2 * k : 2 * k + 2], alone)
    # the arms do not act on each other: arm 1's input changes nothing of arm 0's output
    tau2 = tau.copy()
    tau2[1] += 5.0
    b = pin.aba(both, both.createData(), q.ravel(), v.ravel(), tau2.ravel(), ABA_CONVENTION)
    np.testing.assert_array_equal(b[:2], a[:2])
    assert not np.array_equal(b[2:4], a[2:4])


def _plants():
    """Runs that differ in every way a batch allows: model (shared by two), motors (another
    linear part), friction, external torque (a step at another time, a smooth sine)."""
    base = arm(2, vertical_plane=True)
    heavy = _heavier(base, 1.4)
    other_motors = MotorBank(
        [DCMotor(R=3.0, L=0.05, K_b=0.05, K_m=0.05, J_m=2e-5, B_m=1e-4, n=50.0) for _ in range(2)]
    )
    step = StepTorque(0.0012, [0.3, -0.2])
    return [
        Plant(base, motors(2), disturbance=step),
        Plant(base, motors(2)),
        Plant(heavy, motors(2), disturbance=SineTorque([0.2, 0.1], 40.0)),
        Plant(heavy, other_motors, friction=JointFriction([0.1, 0.05], [0.2, 0.1])),
        Plant(base, motors(2), disturbance=StepTorque(0.0021, [0.1, 0.1])),
    ]


@pytest.mark.parametrize("block", [1, 5])
def test_each_run_of_a_batch_advances_as_it_would_alone(block):
    plants = _plants()
    h, m = 2e-4, 5
    batch = BatchRK4Stepper(plants, h, block)
    alone = [RK4Stepper(p, h, block) for p in plants]
    rng = np.random.default_rng(1)
    x0 = np.stack([p.make_state(rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)) for p in plants])
    batch.set_state(x0)
    for s, x in zip(alone, x0, strict=True):
        s.set_state(x)
    for k in range(4):  # over both steps
        V = rng.uniform(-5, 5, (len(plants), 2))
        batch.voltage[...] = V
        batch.advance(k * 1e-3, m)
        for i, s in enumerate(alone):
            s.voltage[...] = V[i]
            s.advance(k * 1e-3, m)
            np.testing.assert_array_equal(batch.x[i], s.x, err_msg=f"run {i} period {k}")
            np.testing.assert_array_equal(batch.start_acceleration[i], s.start_acceleration)


def test_elastic_joints_advance_batched_too():
    base = arm(1, vertical_plane=False)
    el = JointElasticity((50.0,), (0.1,))
    plants = [
        Plant(base, motors(1), elasticity=el),
        Plant(_heavier(base, 2.0), motors(1), elasticity=el),
    ]
    batch = BatchRK4Stepper(plants, 1e-4, 1)
    alone = [RK4Stepper(p, 1e-4, 1) for p in plants]
    x0 = np.stack([p.make_state([0.1], motor_angle=[0.3]) for p in plants])
    batch.set_state(x0)
    for s, x in zip(alone, x0, strict=True):
        s.set_state(x)
    for k in range(20):
        batch.voltage[...] = 1.0
        batch.advance(k * 1e-4, 1)
        for i, s in enumerate(alone):
            s.voltage[...] = 1.0
            s.advance(k * 1e-4, 1)
            np.testing.assert_array_equal(batch.x[i], s.x)


def test_what_the_linear_maps_cannot_carry_is_refused():
    base = arm(2, vertical_plane=True)
    lugre = LuGreFriction(
        coulomb=(0.1, 0.1),
        static=(0.2, 0.2),
        stribeck_velocity=(0.01, 0.01),
        sigma0=(1e3, 1e3),
        sigma1=(1.0, 1.0),
        viscous=(0.0, 0.0),
    )
    with pytest.raises(ConfigError, match="LuGre friction does not run in a batch"):
        BatchRK4Stepper(
            [Plant(base, motors(2)), Plant(base, motors(2), friction_model=lugre)], 1e-4
        )
    with pytest.raises(ConfigError, match="same sizes and state layout"):
        BatchRK4Stepper([Plant(base, motors(2)), Plant(base, motors(2), electrical=False)], 1e-4)


def test_group_by_keeps_the_first_of_each_group_and_its_indices():
    from notc_pin.sim.steppers import group_by

    items = ["a", "bb", "cc", "d", "eee"]
    groups = group_by(items, len)
    assert [g[0] for g in groups] == ["a", "bb", "eee"]
    for (_, idx), want in zip(groups, ([0, 3], [1, 2], [4]), strict=True):
        np.testing.assert_array_equal(idx, want)
    # one group of every item: a slice (views, not copies)
    assert group_by(items, lambda s: 0) == [("a", slice(None))]
    # keys compared by value: arrays by shape and entries, tuples entry by entry
    keys = [
        (np.ones(2), 1.0),
        (np.ones(2), 1.0),
        (np.ones(3), 1.0),
        (np.ones(2), 2.0),
        (np.array([1.0, 2.0]), 1.0),
        (np.ones(2),),
    ]
    groups = group_by(range(len(keys)), lambda i: keys[i])
    assert [g[0] for g in groups] == [0, 2, 3, 4, 5]
    np.testing.assert_array_equal(groups[0][1], [0, 1])
    nan = float("nan")
    assert group_by([0, 1], lambda i: nan) == [(0, slice(None))]  # the same key object


def test_batch_refusals_name_the_reason():
    from notc_pin.sim.steppers import batch_refusal

    base = arm(2, vertical_plane=True)
    assert batch_refusal(Plant(base, motors(2))) is None
    cont = pin.Model()
    j = cont.addJoint(0, pin.JointModelRUBZ(), pin.SE3.Identity(), "wheel")
    cont.appendBodyToJoint(j, pin.Inertia(1.0, np.zeros(3), np.eye(3)), pin.SE3.Identity())
    assert batch_refusal(Plant(cont, motors(1))) == "continuous joints (nq != nv)"
    with pytest.raises(ConfigError, match=r"^continuous joints \(nq != nv\) does not run in a"):
        BatchRK4Stepper([Plant(cont, motors(1))], 1e-4)
    loose = Plant(
        arm(1, vertical_plane=False),
        motors(1, coupled=False),
        elasticity=JointElasticity(stiffness=(500.0,), damping=(0.5,)),
        backlash=Backlash(width=(0.02,)),
    )
    assert batch_refusal(loose) == "backlash"
    with pytest.raises(ConfigError, match=r"^backlash does not run in a batch"):
        BatchRK4Stepper([loose], 1e-4)


def _run_both(plants, h, block, periods, m, seed=2):
    """Advance a batch and each plant alone over ``periods`` periods of m sub-steps from the
    same random states and voltages; assert each run's state to the bit after every period."""
    batch = BatchRK4Stepper(plants, h, block)
    alone = [RK4Stepper(p, h, block) for p in plants]
    rng = np.random.default_rng(seed)
    x0 = np.stack([p.make_state(rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)) for p in plants])
    batch.set_state(x0)
    for s, x in zip(alone, x0, strict=True):
        s.set_state(x)
    for k in range(periods):
        V = rng.uniform(-5, 5, (len(plants), 2))
        batch.voltage[...] = V
        batch.advance(k * m * h, m)
        for i, s in enumerate(alone):
            s.voltage[...] = V[i]
            s.advance(k * m * h, m)
            np.testing.assert_array_equal(batch.x[i], s.x, err_msg=f"run {i} period {k}")


@pytest.mark.parametrize("block", [1, 5])
def test_without_friction_steps_inside_a_period_and_model_changes_match_the_runs_alone(block):
    """No friction, so periods where nothing changes take the batch's constant-input path;
    a step torque 0.3 sub-steps into period 1 and model changes (a heavier arm from 0.0017 s,
    shared by two runs; other times for runs with their own model) inside periods 1-3 take the
    per-stage path. Each run equals itself alone to the bit."""
    base = arm(2, vertical_plane=True)
    h, m = 2e-4, 5  # periods of 1 ms
    heavy, heavier = _heavier(base, 1.5), _heavier(base, 2.0)
    step = StepTorque(1e-3 + 0.3 * h, [0.4, -0.3])
    plants = [
        Plant(base, motors(2)),
        Plant(base, motors(2), disturbance=step),
        Plant(base, motors(2), model_changes=[(0.0017, heavy)]),
        Plant(base, motors(2), model_changes=[(0.0017, heavy)], disturbance=step),
        Plant(_heavier(base, 0.8), motors(2), model_changes=[(0.0026, heavier)]),
        Plant(_heavier(base, 1.2), motors(2), model_changes=[(0.0031, heavy)]),
    ]
    _run_both(plants, h, block, 5, m)


def test_a_batch_of_one_run_advances_as_alone():
    """B = 1, with and without a model of its own in the batch's grouping."""
    base = arm(2, vertical_plane=True)
    _run_both([Plant(base, motors(2))], 2e-4, 5, 3, 5)
    _run_both(
        [Plant(base, motors(2), model_changes=[(0.0012, _heavier(base, 2.0))])], 2e-4, 1, 3, 5
    )
