"""Pinocchio models of the paper arm vs the closed-form 2-link equations (tests/closed_form.py)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from closed_form import NOMINAL, TRUE, Arm, coriolis, gravity, kinetic_energy, mass_matrix
from closed_form import potential_energy as closed_potential

from notc_pin.models import (
    LinkPerturbation,
    Perturbation,
    apply_perturbation,
    paper_arm,
    paper_motors,
    paper_perturbation,
)
from notc_pin.sim import Plant, StepTorque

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
