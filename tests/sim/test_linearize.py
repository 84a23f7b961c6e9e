"""The linearised one-period map (sim/linearize.py) against a hand-derived single joint."""

import numpy as np
import pinocchio as pin
import pytest
from mech_helpers import one_joint

from notc_pin.control import NOTC, IndependentJointCT, MotorPID, TwoLayerPerceptron
from notc_pin.models import MotorBank, RampDwellReference, paper_motor
from notc_pin.sim import Plant, linearise

TS, H = 1e-3, 2e-4
INERTIA = 0.3  # kg m^2 about the joint axis, link only (about the paper shoulder's)


def _one_joint() -> pin.Model:
    return one_joint(INERTIA)


def _rk4_closed_loop(m, kp, kd):
    """By hand: x = (q, q', i), I q'' = n K i - n^2 B q', L i' = V - R i - K_b n q'; RK4 of step h
    on x' = A x + B V is x+ = T x + S V with T = sum_k (hA)^k / k!, k <= 4, and
    S = h sum_k (hA)^k / (k + 1)!, k <= 3; five sub-steps with V held; V = -n (Kp q + Kd q')."""
    I = INERTIA + m.n**2 * m.J_m
    A = np.array(
        [
            [0, 1, 0],
            [0, -(m.n**2) * m.B_m / I, m.n * m.K_m / I],
            [0, -m.K_b * m.n / m.L, -m.R / m.L],
        ]
    )
    B = np.array([0, 0, 1 / m.L])
    hA = H * A
    eye = np.eye(3)
    T = eye + hA + hA @ hA / 2 + hA @ hA @ hA / 6 + hA @ hA @ hA @ hA / 24
    S = H * (eye + hA / 2 + hA @ hA / 6 + hA @ hA @ hA / 24) @ B
    Phi, Gam = np.eye(3), np.zeros(3)
    for _ in range(round(TS / H)):
        Phi, Gam = T @ Phi, T @ Gam + S
    K = np.array([kp * m.n, kd * m.n, 0.0])
    return Phi - np.outer(Gam, K)


@pytest.mark.parametrize("kp, kd", [(7.45, 5.0), (9.40, 0.20)])
def test_single_joint_pd_eigenvalues_match_hand_derivation(kp, kd):
    """The paper's PD gains (shoulder, elbow) on one joint: the Jacobian is the RK4 closed loop
    derived by hand (finite-difference error only: the map is linear, central differences
    of step 1e-6 leave round-off ~1e-16 / 1e-6 = 1e-10 per entry)."""
    m = paper_motor(False, 88.0)
    q = np.array([0.3])
    model = _one_joint()
    bank = MotorBank([m])
    ctl = IndependentJointCT(model, bank, [kp], [kd], RampDwellReference((0.3,), ()))
    lin = linearise(Plant(model, bank), ctl, q, TS, H)
    expected = _rk4_closed_loop(m, kp, kd)
    np.testing.assert_allclose(lin.A, expected, atol=1e-7)
    ev = np.sort_complex(lin.eigenvalues())
    np.testing.assert_allclose(ev, np.sort_complex(np.linalg.eigvals(expected)), atol=1e-6)


def test_pid_integrator_adds_the_hand_derived_row():
    """MotorPID: V_i+ = V_i + omega_i Ts V_pd and V = V_pd + V_i: the augmented matrix."""
    m = paper_motor(False, 88.0)
    model, bank = _one_joint(), MotorBank([m])
    kp, kd, wi = 7.45, 5.0, 90.0
    ctl = MotorPID(model, bank, [kp], [kd], RampDwellReference((0.0,), ()), omega_i=wi)
    lin = linearise(Plant(model, bank), ctl, np.zeros(1), TS, H, t0=TS)
    cl = _rk4_closed_loop(m, kp, kd)
    # input matrix of the held voltage = the closed loop's PD column divided out
    Gam = (_rk4_closed_loop(m, 0.0, 0.0) - cl)[:, 0] / (kp * m.n)
    K = np.array([kp * m.n, kd * m.n, 0.0])
    expected = np.zeros((4, 4))
    expected[:3, :3] = cl - wi * TS * np.outer(Gam, K)  # V uses the updated V_i
    expected[:3, 3] = Gam
    expected[3, :3] = -wi * TS * K
    expected[3, 3] = 1.0
    np.testing.assert_allclose(lin.A, expected, atol=1e-7)
    assert lin.n_neutral == 0 and lin.radius() < 1.0


def test_notc_hidden_weights_are_neutral_and_factored_out():
    """With W2 = 0, W1 and b1 (n_h (n_in + 1) directions) and, per output, the W2|b2 directions
    orthogonal to [a1; 1] (n_h per output) move nothing and are moved by nothing: eigenvalue 1,
    factored out; the rest (plant + one learning direction per output) is stable."""
    m = paper_motor(False, 88.0)
    model, bank = _one_joint(), MotorBank([m])
    ref = RampDwellReference((0.2,), ())
    n_h = 3
    base = IndependentJointCT(model, bank, [7.45], [5.0], ref)
    ctl = NOTC(base, TwoLayerPerceptron(1, n_h, 1, 0.045, seed=0), inputs="q", reference=ref)
    lin = linearise(Plant(model, bank), ctl, np.array([0.2]), TS, H)
    assert lin.A.shape == (3 + n_h * 2 + (n_h + 1), 3 + n_h * 2 + (n_h + 1))
    assert lin.n_neutral == n_h * 2 + n_h
    ev = lin.eigenvalues()
    assert ev.size == 4 and lin.radius() < 1.0
    # with a vanishing learning rate the learning direction decouples: the rest is the CT's
    # spectrum and one eigenvalue 1 (the output bias, held); the coupling is O(alpha)
    ctl0 = NOTC(base, TwoLayerPerceptron(1, n_h, 1, 1e-9, seed=0), inputs="q", reference=ref)
    ev0 = linearise(Plant(model, bank), ctl0, np.array([0.2]), TS, H).eigenvalues()
    ct_ev = np.linalg.eigvals(_rk4_closed_loop(m, 7.45, 5.0))
    np.testing.assert_allclose(
        np.sort_complex(ev0), np.sort_complex(np.append(ct_ev, 1.0)), atol=1e-6
    )


def test_unstable_sampled_loop_shows_radius_above_one():
    """A derivative gain far beyond the sampled velocity loop's limit: radius > 1."""
    m = paper_motor(False, 50.0)
    model, bank = _one_joint(), MotorBank([m])
    ctl = IndependentJointCT(model, bank, [50.0], [60.0], RampDwellReference((0.0,), ()))
    lin = linearise(Plant(model, bank), ctl, np.zeros(1), TS, H)
    hand = np.max(np.abs(np.linalg.eigvals(_rk4_closed_loop(m, 50.0, 60.0))))
    assert hand > 1.0
    assert lin.radius() == pytest.approx(hand, rel=1e-6)


def _chain_by_hand(m, kp, kd, a, d):
    """The single joint with a backward-difference filter w_k = a w_{k-1} + (1 - a)(q_k -
    q_{k-1}) / Ts and a delay of d in {0, 1} periods, by hand: z = (x, y_{k-1}, w_{k-1}[, b])."""
    cl0 = _rk4_closed_loop(m, 0.0, 0.0)
    Gam = (cl0 - _rk4_closed_loop(m, 1.0, 0.0))[:, 0] / m.n  # the held voltage's column
    g = (1.0 - a) / TS
    V = np.zeros(5 + d)  # V_k as a row over z
    V[0] = -m.n * (kp + kd * g)
    V[3] = m.n * kd * g
    V[4] = -m.n * kd * a
    A = np.zeros((5 + d, 5 + d))
    A[:3, :3] = cl0
    A[:3] += np.outer(Gam, V) if d == 0 else 0.0
    if d:
        A[:3, 5] = Gam
        A[5] = V
    A[3, 0] = 1.0  # y_k = q_k
    A[4, 0], A[4, 3], A[4, 4] = g, -g, a  # w_k
    return A


@pytest.mark.parametrize("d", [0, 1])
def test_velocity_filter_and_delay_add_the_hand_derived_states(d):
    """With a 50 Hz filter and d periods of delay the map is the augmented hand derivation."""
    from notc_pin.sim import SensorSpec

    m = paper_motor(False, 88.0)
    model, bank = _one_joint(), MotorBank([m])
    kp, kd = 3.0, 0.15
    ctl = IndependentJointCT(model, bank, [kp], [kd], RampDwellReference((0.0,), ()))
    sens = SensorSpec(velocity_cutoff_hz=50.0, delay_periods=d)
    lin = linearise(Plant(model, bank), ctl, np.zeros(1), TS, H, sensors=sens)
    a = np.exp(-2 * np.pi * 50.0 * TS)
    np.testing.assert_allclose(lin.A, _chain_by_hand(m, kp, kd, a, d), atol=1e-7)
    assert lin.n_plant == 5 + d and lin.radius() < 1.0


def test_one_period_of_delay_destabilises_the_paper_shoulder_gains():
    """Kd = 5 V s/rad on the true speed is stable; one period of delay makes it unstable (the
    docs' finding), and the sampled per-joint model (ZOH) of the design agrees with the RK4 map
    to the integrator's error."""
    from notc_pin.control.design import sampled_joint_radius
    from notc_pin.sim import SensorSpec

    m = paper_motor(False, 88.0)
    model, bank = _one_joint(), MotorBank([m])
    ctl = IndependentJointCT(model, bank, [7.45], [5.0], RampDwellReference((0.0,), ()))
    sens = SensorSpec(delay_periods=1)
    ideal = linearise(Plant(model, bank), ctl, np.zeros(1), TS, H).radius()
    late = linearise(Plant(model, bank), ctl, np.zeros(1), TS, H, sensors=sens).radius()
    assert ideal < 1.0 < late
    I = INERTIA + m.n**2 * m.J_m
    zoh = sampled_joint_radius(I, m, 7.45, 5.0, TS, sensors=sens)
    assert zoh == pytest.approx(late, rel=1e-4)
