"""Pinocchio models of the paper arm vs the closed-form 2-link equations (tests/closed_form.py)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from closed_form import NOMINAL, TRUE, Arm, coriolis, gravity, kinetic_energy, mass_matrix
from closed_form import potential_energy as closed_potential
from mech_helpers import LINKS, arm, link_inertia, motors

from notc_pin.errors import ConfigError
from notc_pin.models import (
    LinkPerturbation,
    Perturbation,
    apply_perturbation,
    paper_arm,
    paper_motors,
    paper_perturbation,
)
from notc_pin.sim import (
    Backlash,
    JointElasticity,
    JointFriction,
    LuGreFriction,
    ManifoldStepper,
    Plant,
    RK4Stepper,
    SineTorque,
    StepTorque,
    SumTorque,
)

RTOL = 1e-9
ATOL = 1e-12
N_STATES = 20


@pytest.fixture(scope="module")
def nominal_model() -> pin.Model:
    return paper_arm(with_visuals=False).model


@pytest.fixture(scope="module")
def true_model(nominal_model) -> pin.Model:
    return apply_perturbation(nominal_model, paper_perturbation())


def random_states(seed: int, n: int = N_STATES):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = rng.uniform(-np.pi, np.pi, 2)
        v = rng.uniform(-3.0, 3.0, 2)
        a = rng.uniform(-20.0, 20.0, 2)
        yield q, v, a


def pin_terms(model: pin.Model, q, v):
    data = model.createData()
    M = pin.crba(model, data, q).copy()
    M = np.triu(M) + np.triu(M, 1).T
    g = pin.computeGeneralizedGravity(model, data, q).copy()
    h = pin.nonLinearEffects(model, data, q, v).copy() - g
    return M, h, g


def _models(nominal_model, true_model):
    return {"nominal": (nominal_model, NOMINAL), "true": (true_model, TRUE)}


@pytest.mark.parametrize("which", ["nominal", "true"])
def test_mass_coriolis_gravity_match_closed_form(which, nominal_model, true_model):
    model, arm = _models(nominal_model, true_model)[which]
    assert np.allclose(model.armature, 0.0), "the robot models carry no rotor inertia"
    for q, v, _ in random_states(seed=11 if which == "nominal" else 12):
        M, h, g = pin_terms(model, q, v)
        np.testing.assert_allclose(M, mass_matrix(arm, q), rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(h, coriolis(arm, q, v), rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(g, gravity(arm, q), rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize("which", ["nominal", "true"])
def test_gravity_sign_at_horizontal(which, nominal_model, true_model):
    """q = 0 is the horizontal arm; holding it up takes positive torque on both joints."""
    model, arm = _models(nominal_model, true_model)[which]
    g = pin.computeGeneralizedGravity(model, model.createData(), np.zeros(2))
    expected = np.array(
        [
            (arm.m1 * arm.lc1 + arm.m2 * arm.a1 + arm.m2 * arm.lc2) * 9.81,
            arm.m2 * arm.lc2 * 9.81,
        ]
    )
    np.testing.assert_allclose(g, expected, rtol=1e-12)
    assert np.all(g > 0)
    # arm straight up (q1 = pi/2): no gravity torque; positive q lifts (potential rises)
    g_up = pin.computeGeneralizedGravity(model, model.createData(), np.array([np.pi / 2, 0.0]))
    np.testing.assert_allclose(g_up, 0.0, atol=1e-12)
    data = model.createData()
    pe0 = pin.computePotentialEnergy(model, data, np.zeros(2))
    pe1 = pin.computePotentialEnergy(model, data, np.array([0.1, 0.1]))
    assert pe1 > pe0


@pytest.mark.parametrize("which", ["nominal", "true"])
def test_energies_match_closed_form(which, nominal_model, true_model):
    model, arm = _models(nominal_model, true_model)[which]
    data = model.createData()
    q_ref = np.zeros(2)
    pe_ref = pin.computePotentialEnergy(model, data, q_ref)
    for q, v, _ in random_states(seed=13):
        ke = pin.computeKineticEnergy(model, data, q, v)
        pe = pin.computePotentialEnergy(model, data, q) - pe_ref
        assert ke == pytest.approx(kinetic_energy(arm, q, v), rel=RTOL, abs=ATOL)
        assert pe == pytest.approx(closed_potential(arm, q), rel=RTOL, abs=ATOL)


def _plant(true_model, disturbance=None, electrical=True) -> Plant:
    return Plant(true_model, paper_motors(accurate=True), disturbance, electrical=electrical)


def test_plant_armature_is_reflected_rotor_inertia(true_model):
    plant = _plant(true_model)
    n = np.array([88.0, 210.0])
    np.testing.assert_allclose(plant.model.armature, n**2 * 3.3e-6, rtol=1e-12)
    # the model given to the plant is copied, not modified
    assert np.allclose(true_model.armature, 0.0)


def test_aba_of_plant_model_matches_closed_form(true_model):
    plant = _plant(true_model)
    model, data = plant.model, plant.data
    armature = np.array([88.0**2, 210.0**2]) * 3.3e-6
    rng = np.random.default_rng(21)
    for q, v, _ in random_states(seed=22):
        tau = rng.uniform(-10.0, 10.0, 2)
        acc = pin.aba(model, data, q, v, tau)
        M = mass_matrix(TRUE, q) + np.diag(armature)
        expected = np.linalg.solve(M, tau - coriolis(TRUE, q, v) - gravity(TRUE, q))
        np.testing.assert_allclose(acc, expected, rtol=1e-9, atol=1e-9)


def test_plant_acceleration_and_current_derivative_match_motor_equations(true_model):
    """(M + n^2 J_m) q'' + h + g = n K_m i - n^2 B_m q' + tau_ext;  L di/dt = V - R i - K_b n q'."""
    step = StepTorque(0.5, (-2.0, 1.5))
    plant = _plant(true_model, step)
    n = np.array([88.0, 210.0])
    R, L, K, J, B = 3.5, 2.4e-3, 0.047, 3.3e-6, 1.0e-4
    rng = np.random.default_rng(31)
    for t in (0.0, 1.0):
        tau_ext = np.zeros(2) if t < 0.5 else np.array([-2.0, 1.5])
        for q, v, _ in random_states(seed=32, n=10):
            i = rng.uniform(-2.0, 2.0, 2)
            V = rng.uniform(-12.0, 12.0, 2)
            x = plant.make_state(q, v, i)
            tau = n * K * i - n**2 * B * v + tau_ext
            M = mass_matrix(TRUE, q) + np.diag(n**2 * J)
            acc = np.linalg.solve(M, tau - coriolis(TRUE, q, v) - gravity(TRUE, q))
            di = (V - R * i - K * n * v) / L
            dx = plant.derivative(t, x, V)
            np.testing.assert_allclose(dx[:2], v, rtol=0, atol=0)
            np.testing.assert_allclose(dx[2:4], acc, rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(dx[4:], di, rtol=1e-12, atol=1e-9)


def test_reduced_plant_uses_static_current(true_model):
    plant = _plant(true_model, electrical=False)
    n = np.array([88.0, 210.0])
    R, K, J, B = 3.5, 0.047, 3.3e-6, 1.0e-4
    for q, v, _ in random_states(seed=33, n=5):
        V = np.array([3.0, -1.0])
        x = plant.make_state(q, v)
        assert x.size == 4
        i = (V - K * n * v) / R
        tau = n * K * i - n**2 * B * v
        M = mass_matrix(TRUE, q) + np.diag(n**2 * J)
        acc = np.linalg.solve(M, tau - coriolis(TRUE, q, v) - gravity(TRUE, q))
        np.testing.assert_allclose(plant.derivative(0.0, x, V)[2:], acc, rtol=1e-9, atol=1e-9)


def test_load_torque_is_arm_inverse_dynamics_minus_external(true_model):
    tau_step = np.array([-2.0, -2.0])
    plant = _plant(true_model, StepTorque(5.0, tau_step))
    for t, tau_ext in ((1.0, np.zeros(2)), (6.0, tau_step)):
        for q, v, a in random_states(seed=41, n=10):
            x = plant.make_state(q, v, np.array([0.3, -0.2]))
            load = plant.load_torque(t, x, a)
            expected = mass_matrix(TRUE, q) @ a + coriolis(TRUE, q, v) + gravity(TRUE, q)
            np.testing.assert_allclose(load, expected - tau_ext, rtol=1e-9, atol=1e-9)


def test_plant_energy_matches_closed_form(true_model):
    plant = _plant(true_model)
    armature = np.array([88.0**2, 210.0**2]) * 3.3e-6
    e0 = plant.energy(plant.make_state(np.zeros(2)))
    for q, v, _ in random_states(seed=51, n=10):
        x = plant.make_state(q, v, np.array([1.0, 1.0]))
        expected = kinetic_energy(TRUE, q, v) + closed_potential(TRUE, q) + 0.5 * armature @ (v * v)
        assert plant.energy(x) - e0 == pytest.approx(expected, rel=1e-9, abs=1e-12)


# --- the perturbation ---------------------------------------------------------------------------


def _link_values(model: pin.Model):
    out = {}
    for name, j in (("link1", 1), ("link2", 2)):
        I = model.inertias[j]
        out[name] = (I.mass, np.asarray(I.lever).copy(), np.asarray(I.inertia).copy())
    return out


@pytest.mark.parametrize(
    "which, arm",
    [("nominal", NOMINAL), ("true", TRUE)],
)
def test_link_inertial_values_are_table_one(which, arm: Arm, nominal_model, true_model):
    model = {"nominal": nominal_model, "true": true_model}[which]
    vals = _link_values(model)
    for name, a, m in (("link1", arm.a1, arm.m1), ("link2", arm.a2, arm.m2)):
        mass, com, inertia = vals[name]
        assert mass == pytest.approx(m, rel=1e-12), name
        np.testing.assert_allclose(com, [a / 2.0, 0.0, 0.0], rtol=1e-12, atol=1e-15)
        assert inertia[1, 1] == pytest.approx(m * a**2 / 12.0, rel=1e-12), f"{name} Iyy"
        assert inertia[2, 2] == pytest.approx(m * a**2 / 12.0, rel=1e-12), f"{name} Izz"
        off = inertia - np.diag(np.diag(inertia))
        np.testing.assert_allclose(off, 0.0, atol=1e-15)
    if which == "nominal":  # the URDF's rods have radius 0.01 m
        for name, m in (("link1", arm.m1), ("link2", arm.m2)):
            assert vals[name][2][0, 0] == pytest.approx(m * 0.01**2 / 2.0, rel=1e-12)


@pytest.mark.parametrize("which, arm", [("nominal", NOMINAL), ("true", TRUE)])
def test_joint_and_tool_placements(which, arm: Arm, nominal_model, true_model):
    model = {"nominal": nominal_model, "true": true_model}[which]
    np.testing.assert_allclose(model.jointPlacements[1].translation, 0.0, atol=1e-15)
    np.testing.assert_allclose(model.jointPlacements[2].translation, [arm.a1, 0, 0], rtol=1e-12)
    tool = model.frames[model.getFrameId("tool")]
    assert tool.parentJoint == 2
    np.testing.assert_allclose(tool.placement.translation, [arm.a2, 0, 0], rtol=1e-12)
    # forward kinematics of the tool tip at a random configuration
    q = np.array([0.7, -1.1])
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    tip = data.oMf[model.getFrameId("tool")].translation
    x = arm.a1 * np.cos(q[0]) + arm.a2 * np.cos(q[0] + q[1])
    z = arm.a1 * np.sin(q[0]) + arm.a2 * np.sin(q[0] + q[1])
    np.testing.assert_allclose(tip, [x, 0.0, z], rtol=1e-12, atol=1e-14)


def test_paper_perturbation_scales_are_table_one_ratios():
    p = paper_perturbation().as_dict()
    assert set(p) == {"link1", "link2"}
    assert p["link1"].mass_scale == pytest.approx(2.3 / 1.95)
    assert p["link1"].length_scale == pytest.approx(0.35 / 0.25)
    assert p["link2"].mass_scale == pytest.approx(1.2 / 0.93)
    assert p["link2"].length_scale == pytest.approx(0.30 / 0.15)


def test_perturbation_leaves_nominal_model_unchanged():
    model = paper_arm(with_visuals=False).model
    before = _link_values(model)
    placements = [model.jointPlacements[j].translation.copy() for j in range(model.njoints)]
    frames = [f.placement.translation.copy() for f in model.frames]
    true = apply_perturbation(model, paper_perturbation())
    assert true is not model
    after = _link_values(model)
    for name in before:
        assert after[name][0] == before[name][0]
        np.testing.assert_array_equal(after[name][1], before[name][1])
        np.testing.assert_array_equal(after[name][2], before[name][2])
    for j in range(model.njoints):
        np.testing.assert_array_equal(model.jointPlacements[j].translation, placements[j])
    for f, t0 in zip(model.frames, frames, strict=True):
        np.testing.assert_array_equal(f.placement.translation, t0)
    # and the nominal model still has the Table I inaccurate values
    assert model.inertias[1].mass == pytest.approx(1.95)
    assert model.jointPlacements[2].translation[0] == pytest.approx(0.25)
    # modifying the true model does not reach the nominal one
    true.inertias[1] = pin.Inertia.Identity()
    assert model.inertias[1].mass == pytest.approx(1.95)


def test_com_offset_and_inertia_scale():
    model = paper_arm(with_visuals=False).model
    p = Perturbation(
        {"link2": LinkPerturbation(mass_scale=2.0, com_offset=(0.01, 0.0, 0.0), inertia_scale=3.0)}
    )
    true = apply_perturbation(model, p)
    I = true.inertias[2]
    assert I.mass == pytest.approx(1.86)
    np.testing.assert_allclose(I.lever, [0.085, 0.0, 0.0], rtol=1e-12)
    assert np.asarray(I.inertia)[1, 1] == pytest.approx(0.93 * 0.15**2 / 12 * 2.0 * 3.0)
    # link 1 untouched, no length change: joint 2 still at 0.25 m
    assert true.inertias[1].mass == pytest.approx(1.95)
    assert true.jointPlacements[2].translation[0] == pytest.approx(0.25)


# --- one horizontal link (no gravity work, M = I_l, h = 0): the signals by hand --------------

LUGRE_1 = dict(
    sigma0=200.0, sigma1=0.5, coulomb=0.3, static=0.5, stribeck_velocity=0.02, viscous=0.1
)


def _lugre_1():
    return LuGreFriction(**{k: (v,) for k, v in LUGRE_1.items()})


def _lugre_1_torque(v, z):
    """tau_f = -(sigma0 z + sigma1 z' + F_v v), z' = v - sigma0 |v| z / g(v), by hand."""
    p = LUGRE_1
    g = p["coulomb"] + (p["static"] - p["coulomb"]) * np.exp(-((v / p["stribeck_velocity"]) ** 2))
    z_rate = v - p["sigma0"] * np.abs(v) * z / g
    return -(p["sigma0"] * z + p["sigma1"] * z_rate + p["viscous"] * v)


def _heavier(model: pin.Model, extra: float) -> pin.Model:
    """The same link with ``extra`` kg m^2 more inertia about its axis (z)."""
    out = pin.Model(model)
    I = out.inertias[1]
    out.inertias[1] = pin.Inertia(I.mass, I.lever, I.inertia + np.diag([0.0, 0.0, extra]))
    return out


def test_model_changes_switch_the_model_and_constant_on_follows_model_at():
    """constant_on(t0, t1) is True exactly when model_at gives one model on all of [t0, t1] (the
    switch is taken from tc - 1e-9 on, see model_at), here at and a hair around the switch."""
    base = arm(1, vertical_plane=False)
    tc = 0.1
    p = Plant(base, motors(1), model_changes=((tc, _heavier(base, 0.02)),))
    before, after = p.model_at(0.0)[0], p.model_at(0.2)[0]
    assert before is not after
    np.testing.assert_allclose(
        after.inertias[1].inertia[2, 2] - before.inertias[1].inertia[2, 2], 0.02
    )
    assert p.model_at(tc - 1e-9)[0] is after and p.model_at(tc - 2e-9)[0] is before
    cases = {
        (tc - 1e-9, 0.2): True,  # already switched at t0
        (0.0, tc - 1e-9): False,  # switched at t1
        (0.0, tc - 5e-10): False,
        (0.0, tc - 2e-9): True,  # not yet at t1
        (0.0, 0.2): False,
        (0.15, 0.2): True,
    }
    for (t0, t1), want in cases.items():
        same = all(p.model_at(t)[0] is p.model_at(t0)[0] for t in np.linspace(t0, t1, 7))
        assert same == want, (t0, t1)
        assert p.constant_on(t0, t1) == want, (t0, t1)


def test_load_torque_with_model_change_and_friction_by_hand():
    """Horizontal link: tau_load = I(t) q'' - tau_ext - tau_f(v), I(t) the link inertia in force."""
    base = arm(1, vertical_plane=False)
    step = StepTorque(0.05, (0.7,))
    fric = JointFriction((0.2,), (0.3,), smoothing=0.05)
    p = Plant(base, motors(1), step, friction=fric, model_changes=((0.1, _heavier(base, 0.02)),))
    x = p.make_state(np.array([0.4]), np.array([0.3]), np.array([1.0]))
    a = np.array([2.5])
    tau_f = -0.2 * 0.3 - 0.3 * np.tanh(0.3 / 0.05)
    for t, inertia, ext in (
        (0.0, link_inertia(0), 0.0),
        (0.07, link_inertia(0), 0.7),
        (0.2, link_inertia(0) + 0.02, 0.7),
    ):
        np.testing.assert_allclose(p.load_torque(t, x, a), inertia * 2.5 - ext - tau_f, rtol=1e-12)


def test_load_torque_with_lugre_by_hand():
    p = Plant(arm(1, vertical_plane=False), motors(1), friction_model=_lugre_1())
    assert p.bristle(p.make_state(np.zeros(1))) is not None
    for v, z in ((0.3, 1e-3), (-0.01, -2e-3), (0.0, 5e-4)):
        x = p.make_state(np.array([0.2]), np.array([v]), np.array([0.5]), bristle=np.array([z]))
        np.testing.assert_allclose(p.bristle(x), z)
        want = link_inertia(0) * 1.5 - _lugre_1_torque(v, z)
        np.testing.assert_allclose(p.load_torque(0.0, x, np.array([1.5])), want, rtol=1e-12)


@pytest.mark.parametrize("electrical", [True, False])
def test_derived_signals_of_elastic_joints_with_lugre_by_hand(electrical):
    """Elastic joint + LuGre: current (state, or (V - K_b n w_m) / R), the rotor signals, the
    spring torque k (q_m - q) + d (w_m - v) as tau_load and the bristle deflection."""
    k, d = 300.0, 0.4
    mb = motors(1)
    el = JointElasticity((k,), (d,))
    p = Plant(
        arm(1, vertical_plane=False),
        mb,
        electrical=electrical,
        friction_model=_lugre_1(),
        elasticity=el,
    )
    rng = np.random.default_rng(5)
    N = 6
    q, v, i, qm, wm, z = (rng.normal(size=(N, 1)) for _ in range(6))
    X = np.stack(
        [
            p.make_state(q[r], v[r], i[r], motor_angle=qm[r], motor_speed=wm[r], bristle=z[r])
            for r in range(N)
        ]
    )
    Vs = rng.normal(size=(N, 1))
    comp = rng.normal(size=(N, 1))
    out = p.derived_signals(np.arange(N) * 1e-3, X, Vs, np.zeros((N, 1)), comp)
    want_i = i if electrical else (Vs - 0.05 * 50.0 * wm) / 2.0
    tau_s = k * (qm - q) + d * (wm - v)
    assert set(out) == {
        "current",
        "tau_ext",
        "tau_load",
        "dist_motor",
        "q_motor",
        "dq_motor",
        "thm",
        "tau_spring",
        "z_bristle",
    }
    np.testing.assert_allclose(out["current"], want_i, rtol=1e-14)
    np.testing.assert_array_equal(out["q_motor"], qm)
    np.testing.assert_array_equal(out["dq_motor"], wm)
    np.testing.assert_allclose(out["thm"], 50.0 * qm, rtol=1e-15)
    np.testing.assert_allclose(out["tau_spring"], tau_s, rtol=1e-13)
    np.testing.assert_allclose(out["tau_load"], tau_s, rtol=1e-13)
    np.testing.assert_array_equal(out["z_bristle"], z)
    np.testing.assert_array_equal(out["tau_ext"], np.zeros((N, 1)))
    np.testing.assert_allclose(out["dist_motor"], 0.05 / 2.0 * comp - tau_s / 50.0, rtol=1e-13)


def test_energy_with_backlash_by_hand():
    """Link in the vertical plane (potential -m g c sin q about +y): E = 1/2 I_l v^2 - m g c sin q
    + 1/2 J_r w_m^2 + 1/2 k dz(q_m - q)^2."""
    k, b = 300.0, 0.02
    mb = motors(1)
    p = Plant(
        arm(1, vertical_plane=True),
        mb,
        elasticity=JointElasticity((k,), (0.1,)),
        backlash=Backlash((b,)),
    )
    mass, c = LINKS[0][:2]
    for delta, dz in ((0.005, 0.0), (0.03, 0.02), (-0.025, -0.015)):
        x = p.make_state(
            np.array([0.3]),
            np.array([0.7]),
            motor_angle=np.array([0.3 + delta]),
            motor_speed=np.array([-1.2]),
        )
        want = (
            0.5 * link_inertia(0) * 0.49
            - mass * 9.81 * c * np.sin(0.3)
            + 0.5 * mb.armature[0] * 1.44
            + 0.5 * k * dz**2
        )
        assert p.energy(x) == pytest.approx(want, rel=1e-12)


@pytest.mark.parametrize("kind", ["elastic", "lugre"])
def test_inputs_of_the_extended_derivative_by_hand(kind):
    """Horizontal link with a step at 0.1 s and a sine: the derivative takes the step at the
    sub-step start (``substep_start``, default t) and the sine at t. Elastic: I_l v' = tau_s +
    tau_ext, J_r w_m' = n K_m i - n^2 B_m w_m - tau_s; LuGre: (I_l + J_r) v' = n K_m i - n^2 B_m v
    + tau_ext + tau_f."""
    dist = SumTorque([StepTorque(0.1, (0.7,)), SineTorque((0.4,), 3.0)])
    mb = motors(1)
    gain, visc, Jr = 50.0 * 0.05, 50.0**2 * 1e-4, 50.0**2 * 2e-5
    k, d = 300.0, 0.4
    if kind == "elastic":
        p = Plant(arm(1, vertical_plane=False), mb, dist, elasticity=JointElasticity((k,), (d,)))
        x = p.make_state(
            np.array([0.2]),
            np.array([0.5]),
            np.array([0.3]),
            motor_angle=np.array([0.21]),
            motor_speed=np.array([-0.4]),
        )
    else:
        p = Plant(arm(1, vertical_plane=False), mb, dist, friction_model=_lugre_1())
        x = p.make_state(
            np.array([0.2]), np.array([0.5]), np.array([0.3]), bristle=np.array([1e-3])
        )
    assert p.bristle(x) is not None if kind == "lugre" else p.bristle(x) is None
    t = 0.1 + 1e-4
    for t0, on in ((0.1 - 1e-4, 0.0), (None, 1.0), (0.1, 1.0)):
        ext = 0.7 * on + 0.4 * np.sin(2 * np.pi * 3.0 * t)
        dx = p.derivative(t, x, np.array([2.0]), t0)
        if kind == "elastic":
            tau_s = k * 0.01 + d * (-0.9)
            np.testing.assert_allclose(dx[1], (tau_s + ext) / link_inertia(0), rtol=1e-12)
            np.testing.assert_allclose(dx[3], -0.4)
            np.testing.assert_allclose(dx[4], (gain * 0.3 - visc * -0.4 - tau_s) / Jr, rtol=1e-12)
        else:
            tau = gain * 0.3 - visc * 0.5 + ext + _lugre_1_torque(0.5, 1e-3)
            np.testing.assert_allclose(dx[1], tau / (link_inertia(0) + Jr), rtol=1e-12)
            z_rate = 0.5 - 200.0 * 0.5 * 1e-3 / (0.3 + 0.2 * np.exp(-((0.5 / 0.02) ** 2)))
            np.testing.assert_allclose(dx[3], z_rate, rtol=1e-12)
        # v, and L di/dt = V - R i - K_b n w_m (w_m = v for the rigid LuGre plant)
        np.testing.assert_allclose(dx[0], 0.5)
        w_m = -0.4 if kind == "elastic" else 0.5
        np.testing.assert_allclose(dx[2], (2.0 - 2.0 * 0.3 - 0.05 * 50.0 * w_m) / 0.05, rtol=1e-12)
        np.testing.assert_allclose(p.acceleration(t, x, np.array([2.0]), t0), dx[1:2], rtol=1e-15)


def test_joint_angles_of_a_continuous_joint():
    """A continuous joint (q = (cos th, sin th), nq = 2, nv = 1): the angle th from the neutral
    configuration; revolute joints give q itself."""
    model = pin.Model()
    model.addJoint(0, pin.JointModelRUBZ(), pin.SE3.Identity(), "wheel")
    model.appendBodyToJoint(1, pin.Inertia.FromCylinder(1.0, 0.1, 0.05), pin.SE3.Identity())
    p = Plant(model, motors(1))
    assert (p.nq, p.nv) == (2, 1)
    th = np.array([-3.0, -1.0, 0.0, 0.5, 2.9])
    q = np.stack([np.cos(th), np.sin(th)], axis=1)
    np.testing.assert_allclose(p.joint_angles(q), th[:, None], rtol=1e-12, atol=1e-14)
    rigid = Plant(arm(2, vertical_plane=True), motors(2))
    qs = np.array([[0.1, -0.2], [3.5, 7.0]])
    np.testing.assert_array_equal(rigid.joint_angles(qs), qs)


@pytest.mark.parametrize("electrical", [True, False])
def test_initial_state_of_rigid_gears_is_at_rest_with_steady_currents(electrical):
    """Rigid gears: x0 = (q, 0, V / R) (no current in the reduced model)."""
    p = Plant(arm(2, vertical_plane=True), motors(2), electrical=electrical)
    q, V = np.array([0.3, -0.4]), np.array([1.0, -3.0])
    want = (
        np.concatenate([q, np.zeros(2), V / 2.0])
        if electrical
        else np.concatenate([q, np.zeros(2)])
    )
    np.testing.assert_allclose(p.initial_state(q, V), want, rtol=1e-15)


def test_zero_backlash_keeps_the_spring_damper_in_contact():
    """A gap of width 0: tau_s = k (q_m - q) + d (w_m - v), the damping included at q_m = q."""
    k, d = 300.0, 0.4
    p = Plant(
        arm(1, vertical_plane=False),
        motors(1),
        elasticity=JointElasticity((k,), (d,)),
        backlash=Backlash((0.0,)),
    )
    for delta in (0.0, 0.01, -0.02):
        tau = p.spring_torque(
            np.array([0.2]), np.array([0.5]), np.array([0.2 + delta]), np.array([-0.1])
        )
        np.testing.assert_allclose(tau, k * delta + d * (-0.6), rtol=1e-12)


def test_elastic_link_follows_a_model_change():
    """Horizontal elastic link whose inertia grows by 0.02 kg m^2 at 0.1 s: I(t0) v' = tau_s."""
    base = arm(1, vertical_plane=False)
    k = 300.0
    p = Plant(
        base,
        motors(1),
        elasticity=JointElasticity((k,), (0.0,)),
        model_changes=((0.1, _heavier(base, 0.02)),),
    )
    x = p.make_state(np.array([0.2]), motor_angle=np.array([0.21]))
    for t, inertia in ((0.05, link_inertia(0)), (0.15, link_inertia(0) + 0.02)):
        np.testing.assert_allclose(
            p.derivative(t, x, np.zeros(1))[1], k * 0.01 / inertia, rtol=1e-10
        )


@pytest.mark.parametrize("width", [0.0, 0.02])
def test_initial_state_of_elastic_joints_by_hand(width):
    """Vertical link, elastic joint (with backlash): x0 = (q, 0, V / R, q + delta, 0), the spring
    holding gravity: k dz(delta) = g(q) = -m g_0 c cos q, so delta = g / k + sign(g) b / 2."""
    k = 300.0
    p = Plant(
        arm(1, vertical_plane=True),
        motors(1),
        elasticity=JointElasticity((k,), (0.1,)),
        backlash=Backlash((width,)),
    )
    mass, c = LINKS[0][:2]
    q, V = 0.3, 1.5
    g = -mass * 9.81 * c * np.cos(q)
    delta = g / k + np.sign(g) * width / 2
    # state layout (q, v, i, q_m, w_m); the test motors have R = 2 ohm
    want = np.array([q, 0.0, V / 2.0, q + delta, 0.0])
    np.testing.assert_allclose(p.initial_state([q], [V]), want, rtol=1e-12, atol=1e-15)
    with pytest.raises(ConfigError, match=r"^initial q must have 1 entries, got shape \(2,\)$"):
        p.initial_state(np.zeros(2), np.zeros(1))


def test_linear_part_refuses_each_nonlinear_mechanism_alone():
    """A continuous joint (nq != nv), LuGre friction and backlash each make the dynamics
    nonlinear in x: linear_part refuses each one on its own, with one message."""
    link = arm(1, vertical_plane=False)
    el = JointElasticity((300.0,), (0.1,))
    plants = (
        Plant(_wheel(), motors(1)),
        Plant(link, motors(1), friction_model=_lugre_1()),
        Plant(link, motors(1), elasticity=el, backlash=Backlash((0.01,))),
    )
    msg = r"^linear_part needs nq == nv, no LuGre friction and no backlash$"
    for p in plants:
        with pytest.raises(ConfigError, match=msg):
            p.linear_part()
    assert Plant(link, motors(1), elasticity=el).linear_part()[0].shape == (5, 5)


def test_model_at_counts_every_change_passed():
    """Two model changes (at 0.1 and 0.2 s): the model in force is the k-th after k switches."""
    base = arm(1, vertical_plane=False)
    p = Plant(
        base,
        motors(1),
        model_changes=((0.1, _heavier(base, 0.02)), (0.2, _heavier(base, 0.05))),
    )
    assert len(p.models) == 3
    for t, k, extra in ((0.05, 0, 0.0), (0.15, 1, 0.02), (0.3, 2, 0.05)):
        model, data = p.model_at(t)
        assert model is p.models[k] and data is p.datas[k]
        np.testing.assert_allclose(
            model.inertias[1].inertia[2, 2] - base.inertias[1].inertia[2, 2], extra, atol=1e-15
        )


def test_make_state_refuses_a_wrong_q_size():
    p = Plant(arm(2, vertical_plane=False), motors(2))
    with pytest.raises(ConfigError, match=r"^initial q must have 2 entries, got shape \(3,\)$"):
        p.make_state(np.zeros(3))


def test_stepper_is_the_linear_map_one_folding_the_period_or_the_general_one():
    """Rigid 2-joint arm: RK4Stepper with the whole period folded (block_for(2, m) = m, 1 by
    default); LuGre friction or backlash: ManifoldStepper."""
    link2 = arm(2, vertical_plane=True)
    p = Plant(link2, motors(2))
    default, five = p.stepper(2e-4), p.stepper(2e-4, 5)
    assert isinstance(default, RK4Stepper) and isinstance(five, RK4Stepper)
    assert (default.block, five.block, five.h) == (1, 5, 2e-4)
    link = arm(1, vertical_plane=False)
    el = JointElasticity((300.0,), (0.1,))
    for other in (
        Plant(link, motors(1), friction_model=_lugre_1()),
        Plant(link, motors(1), elasticity=el, backlash=Backlash((0.01,))),
    ):
        assert isinstance(other.stepper(2e-4, 5), ManifoldStepper)


def _wheel() -> pin.Model:
    """One continuous joint (q = (cos th, sin th): nq = 2, nv = 1)."""
    model = pin.Model()
    model.addJoint(0, pin.JointModelRUBZ(), pin.SE3.Identity(), "wheel")
    model.appendBodyToJoint(1, pin.Inertia.FromCylinder(1.0, 0.1, 0.05), pin.SE3.Identity())
    return model


def test_plant_refuses_motors_and_model_changes_of_another_size():
    link = arm(1, vertical_plane=False)
    msg = r"^MotorBank has 2 motors but the true model has 1 joints \(nv\); give one DCMotor"
    with pytest.raises(ConfigError, match=msg):
        Plant(link, motors(2))
    # the same nv but another nq is another joint layout too
    with pytest.raises(ConfigError, match=r"^model change at t=0.1 s has a different joint count$"):
        Plant(link, motors(1), model_changes=((0.1, _wheel()),))


def test_plant_refuses_model_change_times_that_do_not_increase_and_misfit_friction():
    link = arm(1, vertical_plane=False)
    m = _heavier(link, 0.01)
    for times in ((0.1, 0.1), (0.1, 0.2, 0.3, 0.25)):
        with pytest.raises(ConfigError, match=r"^model change times must increase$"):
            Plant(link, motors(1), model_changes=tuple((t, m) for t in times))
    ok = Plant(link, motors(1), model_changes=((0.1, m), (0.2, m), (0.3, m)))
    assert ok.change_times == [0.1, 0.2, 0.3]
    fric = JointFriction((0.1, 0.1), (0.2, 0.2))
    with pytest.raises(ConfigError, match=r"^JointFriction has 2 joints, the model has 1$"):
        Plant(link, motors(1), friction=fric)


def test_plant_refusals_of_the_mechanics_name_the_culprit():
    """Each refusal of a mechanism that does not fit, word for word."""
    link, mb = arm(1, vertical_plane=False), motors(1)
    el1, el2 = JointElasticity((300.0,), (0.1,)), JointElasticity((300.0,) * 2, (0.1,) * 2)
    cases = (
        (
            dict(friction=JointFriction((0.1,), (0.1,)), friction_model=_lugre_1()),
            "give either friction or friction_model to the Plant, not both",
        ),
        (
            dict(friction_model=JointFriction((0.1,), (0.1,))),
            "friction_model must be a StribeckFriction or LuGreFriction, got JointFriction",
        ),
        (
            dict(backlash=Backlash((0.01,))),
            "backlash needs elasticity: a gap in a rigid gear transmits no defined torque, give "
            "a JointElasticity (a stiff spring if the gear is stiff)",
        ),
        (
            dict(friction_model=LuGreFriction(**{k: (v, v) for k, v in LUGRE_1.items()})),
            "friction_model has 2 joints, the model has 1",
        ),
        (dict(elasticity=el2), "elasticity has 2 joints, the model has 1"),
        (
            dict(elasticity=el1, backlash=Backlash((0.01, 0.01))),
            "backlash has 2 joints, the model has 1",
        ),
    )
    for kwargs, msg in cases:
        with pytest.raises(ConfigError) as err:
            Plant(link, mb, **kwargs)
        assert str(err.value) == msg
