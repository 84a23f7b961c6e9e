"""Gain rules (control/design.py): closed form, inverse analysis, the sampled joint loop."""

import numpy as np
import pytest
from closed_form import NOMINAL, mass_matrix
from scipy.signal import cont2discrete

from notc_pin.control import (
    analyse_gains,
    design_joint_gains,
    gains_for_inertia,
    pd_gains_for_bandwidth,
    sampled_joint_radius,
)
from notc_pin.errors import ConfigError
from notc_pin.models import MotorBank, paper_arm, paper_motor, paper_motors


def test_kp_kd_closed_form_on_the_paper_arm():
    """Kp = w^2 (M_jj + n^2 J) R / (n^2 K), Kd = 2 zeta w (M_jj + n^2 J) R / (n^2 K) - K_b - R B / K
    with M from the two-link closed form (not Pinocchio)."""
    q = np.array([0.4, -0.7])
    w, zeta = 30.0, 1.5
    motors = paper_motors(False)
    kp, kd = pd_gains_for_bandwidth(paper_arm(with_visuals=False).model, motors, q, w, zeta)
    M = mass_matrix(NOMINAL, q)
    for j, m in enumerate(motors.motors):
        inertia = M[j, j] + m.n**2 * m.J_m
        per = m.n**2 * m.K_m / m.R
        assert kp[j] == pytest.approx(w**2 * inertia / per, rel=1e-12)
        expected = 2 * zeta * w * inertia / per - m.K_b - m.R * m.B_m / m.K_m
        assert kd[j] == pytest.approx(max(0.0, expected), rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("w, zeta", [(80.0, 1.0), (100.0, 2.0), (150.0, 5.0)])
def test_design_then_analysis_round_trip(w, zeta):
    motors = MotorBank([paper_motor(False, 88.0), paper_motor(False, 210.0)])
    inertia = np.array([0.12, 0.5]) + motors.n**2 * motors.J_m
    kp, kd = gains_for_inertia(inertia, motors, w, zeta)
    assert np.all(kd > 0)  # else the clamp at 0 changes zeta
    w2, z2 = analyse_gains(inertia, motors, kp, kd)
    np.testing.assert_allclose(w2, w, rtol=1e-12)
    np.testing.assert_allclose(z2, zeta, rtol=1e-12)


def _scipy_radius(inertia, m, kp, kd, Ts, scale=1.0):
    """Independent: the third-order joint model written out, ZOH by scipy, PD state feedback."""
    A = np.array(
        [
            [0, 1, 0],
            [0, -(m.n**2) * m.B_m / inertia, m.n * scale * m.K_m / inertia],
            [0, -m.K_b * m.n / m.L, -m.R / m.L],
        ]
    )
    B = np.array([[0], [0], [1 / m.L]])
    Phi, Gam, *_ = cont2discrete((A, B, np.eye(3), np.zeros((3, 1))), Ts, method="zoh")
    K = np.array([[kp * m.n, kd * m.n, 0.0]])
    return np.max(np.abs(np.linalg.eigvals(Phi - Gam @ K)))


@pytest.mark.parametrize("kd", [0.2, 5.0, 20.0])
@pytest.mark.parametrize("scale", [0.5, 1.0, 2.0])
def test_sampled_joint_radius_matches_scipy_zoh(kd, scale):
    m = paper_motor(False, 88.0)
    inertia = 0.1 + m.n**2 * m.J_m
    r = sampled_joint_radius(inertia, m, 7.45, kd, 1e-3, scale)
    # two exact discretisations (expm of the augmented matrix) agree to round-off
    assert r == pytest.approx(_scipy_radius(inertia, m, 7.45, kd, 1e-3, scale), rel=1e-9)


def test_fast_velocity_loop_is_unstable_sampled_and_design_derates_it():
    """A light joint with a high velocity gain: the continuous loop is stable for any gains
    (all coefficients positive), the 1 ms sampled one is not; the design lowers the bandwidth
    until the sampled loop at K x 0.5, 1, 2 is inside the unit circle."""
    m = paper_motor(False, 50.0)
    inertia = np.array([[0.002 + m.n**2 * m.J_m]])
    bank = MotorBank([m])
    kp, kd = gains_for_inertia(inertia[0], bank, 1200.0, 2.0)
    assert sampled_joint_radius(inertia[0, 0], m, kp[0], kd[0], 1e-3) > 1.0
    kp2, kd2, w, radius = design_joint_gains(inertia, bank, 1200.0, 2.0, 1e-3)
    assert w[0] < 1200.0 and radius[0] < 1.0
    for s in (0.5, 1.0, 2.0):
        assert _scipy_radius(inertia[0, 0], m, kp2[0], kd2[0], 1e-3, s) < 1.0
    # one derating step earlier (w / 0.8) is unstable at some scale: the design stops at the
    # first stable bandwidth
    kp3, kd3 = gains_for_inertia(inertia[0], bank, w[0] / 0.8, 2.0)
    assert max(_scipy_radius(inertia[0, 0], m, kp3[0], kd3[0], 1e-3, s) for s in (0.5, 1, 2)) >= 1


def test_bad_design_inputs_raise():
    bank = MotorBank([paper_motor(False, 50.0)])
    with pytest.raises(ConfigError, match="bandwidth"):
        gains_for_inertia([0.1], bank, -1.0, 1.0)
