"""Integration accuracy of the plant (RK4 order, energy balance) and the paper's reference."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from notc_pin.models import (
    Move,
    RampDwellReference,
    apply_perturbation,
    paper_arm,
    paper_motors,
    paper_perturbation,
    paper_reference,
)
from notc_pin.sim import Plant

pytestmark = pytest.mark.slow  # end-to-end runs: `pytest -m "not slow"` skips them


@pytest.fixture(scope="module")
def plant() -> Plant:
    model = apply_perturbation(paper_arm(with_visuals=False).model, paper_perturbation())
    return Plant(model, paper_motors(accurate=True), electrical=True)


def _integrate(plant: Plant, x0: np.ndarray, V: np.ndarray, T: float, h: float) -> np.ndarray:
    N = round(T / h)
    assert abs(N * h - T) < 1e-12
    x = x0.copy()
    for k in range(N):
        x = plant.rk4_step(k * h, x, V, h)
    return x


def test_rk4_is_fourth_order(plant):
    x0 = plant.make_state(np.array([0.3, -0.5]), np.array([0.5, -1.0]), np.array([1.0, -0.5]))
    V = np.array([6.0, -3.0])
    T = 0.02
    ref = _integrate(plant, x0, V, T, T / 3200)
    h = 5e-4
    errs = [np.linalg.norm(_integrate(plant, x0, V, T, hh) - ref) for hh in (h, h / 2, h / 4)]
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    for r in ratios:
        assert 12.0 < r < 20.0, f"error ratios {ratios} (errors {errs}); RK4 should give 16"
    # the same holds for the joint angles alone
    eq = [np.linalg.norm(_integrate(plant, x0, V, T, hh)[:2] - ref[:2]) for hh in (h, h / 2)]
    assert 12.0 < eq[0] / eq[1] < 20.0, eq
    # and the state actually moved (the test is not trivially about a resting state)
    assert np.linalg.norm(ref[:2] - x0[:2]) > 1e-3


def test_energy_balance_with_zero_voltage(plant):
    """E_mech + 0.5 sum(L i^2) + int (R i^2 + n^2 B_m v^2) dt is constant when V = 0 (K_b = K_m)."""
    motors = plant.motors
    np.testing.assert_array_equal(motors.K_b, motors.K_m)  # premise of the balance
    R, L, n, B = (np.array(a) for a in (motors.R, motors.L, motors.n, motors.B_m))
    x = plant.make_state(np.array([0.3, -0.4]), np.array([1.0, -2.0]), np.array([1.5, -1.0]))
    V = np.zeros(2)
    h, T = 2e-4, 2.0
    N = round(T / h)
    stored = np.empty(N + 1)
    power = np.empty(N + 1)
    for k in range(N + 1):
        q, v, i = plant.split(x)
        stored[k] = plant.energy(x) + 0.5 * float(np.sum(L * i * i))
        power[k] = float(np.sum(R * i * i) + np.sum(n * n * B * v * v))
        if k < N:
            x = plant.rk4_step(k * h, x, V, h)
    # dissipated energy at every even sample by the composite Simpson rule (O(h^4))
    pairs = h / 3.0 * (power[:-1:2] + 4.0 * power[1::2] + power[2::2])
    dissipated = np.concatenate([[0.0], np.cumsum(pairs)])
    balance = stored[::2] + dissipated
    total = dissipated[-1]
    assert total > 5.0  # a real motion: the arm falls and the motors brake it
    drift = np.max(np.abs(balance - balance[0]))
    assert drift < 1e-5 * total, f"energy drift {drift} J of {total} J dissipated"
    # the stored energy really decreased: the balance is not trivially constant
    assert stored[0] - stored[-1] > 0.9 * total


def test_plant_energy_includes_rotor_kinetic_energy(plant):
    """Plant.energy = arm kinetic + potential + 0.5 n^2 J_m v^2 (large enough to matter here)."""
    q0, v0 = np.array([0.3, -0.4]), np.array([1.0, -2.0])
    x = plant.make_state(q0, v0, np.zeros(2))
    rotor = 0.5 * float(np.sum(plant.motors.armature * v0 * v0))
    assert rotor > 0.1
    arm_only = pin.computeKineticEnergy(plant.model, plant.data, q0, v0)
    arm_only += pin.computePotentialEnergy(plant.model, plant.data, q0)
    assert plant.energy(x) == pytest.approx(arm_only + rotor, rel=1e-12)


# --- reference -----------------------------------------------------------------------------------

V_PAPER = -0.048
MOVES = ((1.5, 1.5), (6.5, 1.5))  # (start, duration) [s]
BLEND = 0.05


def _junctions():
    out = []
    for start, dur in MOVES:
        out += [start, start + BLEND, start + dur - BLEND, start + dur]
    return np.array(out)


def _smooth_times(rng, n=400, keep_away=1e-4):
    t = rng.uniform(0.0, 10.0, n)
    near = np.concatenate([_junctions() + d for d in (-3e-3, -2e-4, 2e-4, 3e-3)])
    t = np.concatenate([t, near])
    # include points inside the blends, where all derivatives vary
    for start, dur in MOVES:
        t = np.concatenate(
            [t, start + rng.uniform(0, BLEND, 20), start + dur - rng.uniform(0, BLEND, 20)]
        )
    dist = np.min(np.abs(t[:, None] - _junctions()[None, :]), axis=1)
    return t[dist > keep_away]


def test_reference_derivatives_match_finite_differences():
    ref = paper_reference()
    rng = np.random.default_rng(3)
    t = _smooth_times(rng)
    d = 1e-6
    q, qd, qdd, qddd = ref.sample_grid(t)
    qp, qdp, qddp, _ = ref.sample_grid(t + d)
    qm, qdm, qddm, _ = ref.sample_grid(t - d)
    np.testing.assert_allclose((qp - qm) / (2 * d), qd, rtol=0, atol=1e-8)
    np.testing.assert_allclose((qdp - qdm) / (2 * d), qdd, rtol=0, atol=1e-6)
    np.testing.assert_allclose((qddp - qddm) / (2 * d), qddd, rtol=0, atol=1e-4)
    assert np.max(np.abs(qddd)) > 50.0  # jerk exists (6 |v| / tb^2 = 115 rad/s^3 peak)


def test_reference_shape_and_displacement():
    ref = paper_reference()
    assert ref.nq == 2
    q0, qd0, qdd0, qddd0 = ref.sample(0.0)
    np.testing.assert_array_equal(q0, [0.0, 0.0])
    for arr in (qd0, qdd0, qddd0):
        np.testing.assert_array_equal(arr, 0.0)
    step = V_PAPER * (1.5 - BLEND)  # displacement per move
    for k, (start, dur) in enumerate(MOVES):
        q_before = ref.sample(start - 0.1)[0]
        q_after, v_after, a_after, _ = ref.sample(start + dur + 0.1)
        np.testing.assert_allclose(q_after - q_before, [step, step], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(q_after, [(k + 1) * step] * 2, rtol=1e-12)
        np.testing.assert_array_equal(v_after, 0.0)
        np.testing.assert_array_equal(a_after, 0.0)
        # cruise at the paper's speed, half speed at mid-blend
        _, v_mid, a_mid, _ = ref.sample(start + dur / 2)
        np.testing.assert_allclose(v_mid, V_PAPER, rtol=1e-12)
        np.testing.assert_allclose(a_mid, 0.0, atol=1e-15)
        np.testing.assert_allclose(ref.sample(start + BLEND / 2)[1], V_PAPER / 2, rtol=1e-12)
        np.testing.assert_allclose(ref.sample(start + dur - BLEND / 2)[1], V_PAPER / 2, rtol=1e-12)
        # peak acceleration of the blend: 1.5 v / tb at mid-blend
        a_peak = ref.sample(start + BLEND / 2)[2]
        np.testing.assert_allclose(a_peak, 1.5 * V_PAPER / BLEND, rtol=1e-12)
    # final position after both moves
    np.testing.assert_allclose(ref.sample(10.0)[0], [2 * step] * 2, rtol=1e-12)


def test_reference_is_continuous_up_to_acceleration():
    ref = paper_reference()
    eps = 1e-9
    for tj in _junctions():
        lo = ref.sample(tj - eps)
        hi = ref.sample(tj + eps)
        at = ref.sample(tj)
        for order, tol in ((0, 1e-9), (1, 1e-8), (2, 1e-6)):  # slope x 2 eps
            np.testing.assert_allclose(hi[order], lo[order], rtol=0, atol=tol, err_msg=f"{tj}")
            np.testing.assert_allclose(at[order], lo[order], rtol=0, atol=tol, err_msg=f"{tj}")
    # a dense sampling shows no jumps in q, q', q'' either
    t = np.linspace(0.0, 10.0, 200001)
    q, qd, qdd, _ = ref.sample_grid(t)
    dt = t[1] - t[0]
    assert np.max(np.abs(np.diff(q, axis=0))) <= 0.048 * dt * 1.0001
    assert np.max(np.abs(np.diff(qd, axis=0))) <= 1.5 * 0.048 / BLEND * dt * 1.0001
    assert np.max(np.abs(np.diff(qdd, axis=0))) <= 6 * 0.048 / BLEND**2 * dt * 1.0001


def test_scalar_and_grid_sampling_agree():
    ref = RampDwellReference((0.1, -0.2), (Move(0.5, 1.0, (0.3, -0.1), 0.2),))
    t = np.array([0.0, 0.55, 0.8, 1.45, 2.0])
    grid = ref.sample_grid(t)
    for k, tk in enumerate(t):
        for order in range(4):
            np.testing.assert_allclose(ref.sample(tk)[order], grid[order][k], rtol=1e-15)
    np.testing.assert_allclose(ref.sample(2.0)[0], [0.1 + 0.3 * 0.8, -0.2 - 0.1 * 0.8], rtol=1e-12)
