"""Gain rules (control/design.py): closed form, inverse analysis, the sampled joint loop."""

from types import SimpleNamespace

import numpy as np
import pytest
from closed_form import NOMINAL, mass_matrix
from scipy.signal import cont2discrete

from notc_pin.control import (
    GAIN_MARGIN_SCALES,
    analyse_gains,
    baseline_gains,
    design_joint_gains,
    gains_for_inertia,
    joint_model,
    pd_bandwidth,
    pd_gains_for_bandwidth,
    sampled_check,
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


def _scipy_zoh(inertia, m, scale, Ts):
    A = np.array(
        [
            [0, 1, 0],
            [0, -(m.n**2) * m.B_m / inertia, m.n * scale * m.K_m / inertia],
            [0, -m.K_b * m.n / m.L, -m.R / m.L],
        ]
    )
    B = np.array([[0], [0], [1 / m.L]])
    Phi, Gam, *_ = cont2discrete((A, B, np.eye(3), np.zeros((3, 1))), Ts, method="zoh")
    return Phi, Gam[:, 0]


def _scipy_radius(inertia, m, kp, kd, Ts, scale=1.0):
    """Independent: the third-order joint model written out, ZOH by scipy, PD state feedback."""
    Phi, Gam = _scipy_zoh(inertia, m, scale, Ts)
    K = np.array([[kp * m.n, kd * m.n, 0.0]])
    return np.max(np.abs(np.linalg.eigvals(Phi - Gam[:, None] @ K)))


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


@pytest.mark.parametrize("w, zeta", [(-1.0, 1.0), (0.0, 1.0), (10.0, 0.0), (10.0, -1.0)])
def test_bad_design_inputs_raise(w, zeta):
    bank = MotorBank([paper_motor(False, 50.0)])
    with pytest.raises(ConfigError, match="bandwidth and damping must be > 0"):
        gains_for_inertia([0.1], bank, w, zeta)


def test_pd_gains_refuse_bad_bandwidth_and_damping():
    model = paper_arm(with_visuals=False).model
    motors = paper_motors(False)
    with pytest.raises(ConfigError, match=r"bandwidth \[rad/s\] must be > 0"):
        pd_gains_for_bandwidth(model, motors, np.zeros(2), 0.0)
    with pytest.raises(ConfigError, match="damping ratio must be > 0"):
        pd_gains_for_bandwidth(model, motors, np.zeros(2), 10.0, 0.0)
    with pytest.raises(ConfigError, match=r"kp \[V/rad\] must have 2 entries"):
        pd_bandwidth(model, motors, [1.0], np.zeros(2))


def test_kd_is_clamped_at_zero_and_gains_broadcast_per_joint():
    """Kd = max(0, 2 zeta w I / per - K_b - R B / K): a slow loop needs less damping than the
    back-EMF gives (Kd = 0); bandwidths given per joint act per joint."""
    motors = paper_motors(False)
    inertia = np.array([0.12, 0.5])
    w, zeta = np.array([0.5, 200.0]), 0.5  # bandwidth and damping below 1 are fine
    kp, kd = gains_for_inertia(inertia, motors, w, zeta)
    for j, m in enumerate(motors.motors):
        per = m.n**2 * m.K_m / m.R
        assert kp[j] == pytest.approx(w[j] ** 2 * inertia[j] / per, rel=1e-12)
        raw = 2 * zeta * w[j] * inertia[j] / per - m.K_b - m.R * m.B_m / m.K_m
        assert kd[j] == pytest.approx(max(0.0, raw), rel=1e-12, abs=1e-15)
    assert kd[0] == 0.0 and kd[1] > 0.0  # the clamp is active on joint 0 only


def test_analysis_without_stiffness_has_infinite_damping_ratio():
    """Kp = 0: omega_n = 0 and zeta = inf, without a division warning; a slow loop
    (omega_n = 0.5 rad/s) still gets its finite zeta."""
    import warnings

    motors = paper_motors(False)
    m = motors.motors[1]
    inertia = 0.2
    kp_slow = 0.25 * m.R * inertia / (m.n**2 * m.K_m)  # omega_n = 0.5 rad/s
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        wn, zeta = analyse_gains([0.1, inertia], motors, [0.0, kp_slow], [1.0, 1.0])
    assert wn[0] == 0.0 and zeta[0] == np.inf
    assert wn[1] == pytest.approx(0.5, rel=1e-12)
    c = m.n**2 * (m.K_m * (1.0 + m.K_b) / m.R + m.B_m)
    assert zeta[1] == pytest.approx(c / (2 * 0.5 * inertia), rel=1e-12)


def test_pd_gains_default_to_critical_damping_and_pd_bandwidth_inverts_them():
    """Without a damping ratio the design is critically damped (zeta = 1); pd_bandwidth reads
    omega_n back from Kp alone: sqrt(n^2 K Kp / (R (M_jj + n^2 J))), M by the closed form."""
    q = np.array([0.3, 0.9])
    motors = paper_motors(False)
    model = paper_arm(with_visuals=False).model
    kp, kd = pd_gains_for_bandwidth(model, motors, q, 40.0)
    M = mass_matrix(NOMINAL, q)
    for j, m in enumerate(motors.motors):
        inertia = M[j, j] + m.n**2 * m.J_m
        per = m.n**2 * m.K_m / m.R
        assert kd[j] == pytest.approx(
            max(0.0, 2 * 40.0 * inertia / per - m.K_b - m.R * m.B_m / m.K_m), rel=1e-12
        )
    wn = pd_bandwidth(model, motors, kp, q)
    np.testing.assert_allclose(wn, 40.0, rtol=1e-12)
    wn2 = pd_bandwidth(model, motors, [2.0, 3.0], q)
    for j, m in enumerate(motors.motors):
        inertia = M[j, j] + m.n**2 * m.J_m
        kpj = (2.0, 3.0)[j]
        assert wn2[j] == pytest.approx(np.sqrt(m.n**2 * m.K_m * kpj / (m.R * inertia)))


def test_joint_model_by_hand():
    """I q'' = n s K i - n^2 B q', L i' = V - R i - K_b n q'; s = 1 by default."""
    m = paper_motor(False, 88.0)
    inertia = 0.07
    A, B = joint_model(inertia, m)
    n = m.n
    expected = [
        [0.0, 1.0, 0.0],
        [0.0, -(n**2) * m.B_m / inertia, n * m.K_m / inertia],
        [0.0, -m.K_b * n / m.L, -m.R / m.L],
    ]
    np.testing.assert_allclose(A, expected, rtol=1e-14)
    np.testing.assert_allclose(B, [[0.0], [0.0], [1.0 / m.L]], rtol=1e-14)
    A2, _ = joint_model(inertia, m, 0.5)
    assert A2[1, 2] == pytest.approx(0.5 * n * m.K_m / inertia, rel=1e-14)
    assert sampled_joint_radius(inertia, m, 3.0, 0.5, 1e-3) == pytest.approx(
        _scipy_radius(inertia, m, 3.0, 0.5, 1e-3, 1.0), rel=1e-9
    )


def test_sampled_check_is_the_worst_over_inertias_and_a_6db_margin():
    """Per joint, the largest radius over the inertia rows and the torque-constant scales
    1/2, 1, 2 (6 dB either way: 20 log10 2 = 6.02 dB)."""
    assert GAIN_MARGIN_SCALES == (0.5, 1.0, 2.0)
    motors = MotorBank([paper_motor(False, 50.0), paper_motor(False, 120.0)])
    inertias = np.array([[0.004, 0.3], [0.02, 0.05]]) + motors.n**2 * motors.J_m
    kp, kd = [20.0, 6.0], [3.0, 0.5]
    r = sampled_check(inertias, motors, kp, kd, 1e-3)
    for j, m in enumerate(motors.motors):
        radii = [
            _scipy_radius(inertias[i, j], m, kp[j], kd[j], 1e-3, s)
            for i in range(2)
            for s in (0.5, 1.0, 2.0)
        ]
        assert r[j] == pytest.approx(max(radii), rel=1e-9)
        # the worst case is not the first one tried, so the maximum really matters
        assert max(radii) > radii[0] + 1e-6
    only = sampled_check(inertias[0], motors, kp, kd, 1e-3, scales=(1.0,))
    for j, m in enumerate(motors.motors):
        assert only[j] == pytest.approx(_scipy_radius(inertias[0, j], m, kp[j], kd[j], 1e-3))


def test_design_derates_only_the_joint_that_needs_it_in_steps_of_0p8():
    """Two joints, two configurations (largest inertia in a different row for each): the light
    joint keeps the requested 400 rad/s, the heavy one is derated by powers of 0.8; both get
    the gains of their largest inertia."""
    m_light, m_heavy = paper_motor(False, 50.0), paper_motor(False, 88.0)
    bank = MotorBank([m_light, m_heavy])
    arm = bank.n**2 * bank.J_m
    inertias = np.array([[0.002, 0.4], [0.001, 0.6]]) + arm
    kp, kd, w, radius = design_joint_gains(inertias, bank, 400.0, 2.0, 1e-3)
    assert w[0] == 400.0
    k = np.log(w[1] / 400.0) / np.log(0.8)
    assert k == pytest.approx(round(k), abs=1e-9) and round(k) >= 1
    for j, (m, i_max) in enumerate(((m_light, 0.002), (m_heavy, 0.6))):
        p, d = gains_for_inertia([i_max + arm[j]], MotorBank([m]), w[j], 2.0)
        assert kp[j] == pytest.approx(p[0], rel=1e-12) and kd[j] == pytest.approx(d[0], rel=1e-12)
        radii = [_scipy_radius(i, m, kp[j], kd[j], 1e-3, s) for i in inertias[:, j] for s in
                 (0.5, 1.0, 2.0)]  # fmt: skip
        assert radius[j] == pytest.approx(max(radii), rel=1e-9) and radius[j] < 1.0
    # one step earlier the heavy joint is unstable
    p, d = gains_for_inertia([0.6 + arm[1]], MotorBank([m_heavy]), w[1] / 0.8, 2.0)
    assert max(_scipy_radius(i, m_heavy, p[0], d[0], 1e-3, s) for i in inertias[:, 1] for s in
               (0.5, 1.0, 2.0)) >= 1.0  # fmt: skip


def test_design_gives_up_below_the_minimum_bandwidth():
    m = paper_motor(False, 50.0)
    inertia = np.array([[0.002 + m.n**2 * m.J_m]])
    with pytest.raises(
        ConfigError, match=r"joint 0: no PD bandwidth >= 1000.0 rad/s gives a stable"
    ):
        design_joint_gains(inertia, MotorBank([m]), 1200.0, 2.0, 1e-3, min_bandwidth=1000.0)
    # exactly at the minimum is still allowed: 1200 x 0.8 = 960 is tried (radius 3.26) first
    with pytest.raises(ConfigError, match=r"\(radius 3\.260\)"):
        design_joint_gains(inertia, MotorBank([m]), 1200.0, 2.0, 1e-3, min_bandwidth=1200.0 * 0.8)
    # the limit is on the radius: 1 by default (stops at 1200 x 0.8^4, radius 0.89; one
    # step earlier, 1.02), a looser 1.05 stops one step earlier
    _, _, w1, r1 = design_joint_gains(inertia, MotorBank([m]), 1200.0, 2.0, 1e-3)
    _, _, w2, r2 = design_joint_gains(inertia, MotorBank([m]), 1200.0, 2.0, 1e-3, 1.05)
    assert r1[0] < 1.0 <= r2[0] < 1.05
    assert w2[0] == pytest.approx(w1[0] / 0.8, rel=1e-12)


class _Hold:
    """A reference at q0 at t = 0 and 0.5 rad further at any later time (the rule reads
    q_d(0) only)."""

    def __init__(self, q0):
        self.q0 = np.asarray(q0, dtype=float)
        self.nq = self.q0.size

    def sample(self, t):
        z = np.zeros(self.nq)
        return (self.q0.copy() if t == 0.0 else self.q0 + 0.5), z, z, z


def _ctx(kp, kd, Ts, q0):
    sc = SimpleNamespace(kp=kp, kd=kd, Ts=Ts)
    robot = SimpleNamespace(model=paper_arm(with_visuals=False).model)
    return SimpleNamespace(
        scenario=sc, robot=robot, model_motors=paper_motors(False), reference=_Hold(q0)
    )


def _baseline_by_hand(kp, kd, Ts, q0):
    """The rule of baseline_gains written out with the closed-form mass matrix."""
    m = paper_motors(False)
    n, K, R, Kb, B, J = m.n, m.K_m, m.R, m.K_b, m.B_m, m.J_m
    Dfull = mass_matrix(NOMINAL, q0) + np.diag(n**2 * J)
    D = np.diag(Dfull)
    wn = np.sqrt(n**2 * K * np.asarray(kp) / (R * D))
    feed = n**2 * B + 0.2 * n**2 * K * Kb / R
    Dinv = np.diag(np.linalg.inv(Dfull))
    c = n**2 * K * (np.asarray(kd) + Kb) / R
    return dict(
        omega_n=wn,
        ctc_kp=wn**2,
        ctc_kd=(2 * wn, 2 * feed * Dinv),
        sl_lambda=wn,
        sl_kd=(D * wn, 2 * feed),
        omega_i=(2 * 0.045 / Ts, np.min(0.5 * c / D)),
    )


STIFF = ((100.0, 100.0), (5.0, 5.0), 1e-3, (0.4, -0.8))  # the omega_n terms act
SOFT = ((0.02, 0.01), (0.0, 0.0), 1e-3, (-0.3, 1.1))  # the friction and Routh bounds act


@pytest.mark.parametrize(
    "kp, kd, Ts, q0",
    [
        ((7.45, 9.40), (5.0, 0.20), 1e-3, (0.4, -0.8)),  # the paper's gains
        STIFF,
        SOFT,
    ],
)
def test_baseline_gains_by_hand(kp, kd, Ts, q0):
    g = baseline_gains(_ctx(kp, kd, Ts, q0))
    h = _baseline_by_hand(kp, kd, Ts, q0)
    for key in ("omega_n", "ctc_kp", "sl_lambda"):
        np.testing.assert_allclose(g[key], h[key], rtol=1e-12)
    np.testing.assert_allclose(g["ctc_kd"], np.maximum(*h["ctc_kd"]), rtol=1e-12)
    np.testing.assert_allclose(g["sl_kd"], np.maximum(*h["sl_kd"]), rtol=1e-12)
    assert g["omega_i"] == pytest.approx(min(h["omega_i"]), rel=1e-12)


def test_baseline_gains_cases_reach_every_branch():
    """STIFF and SOFT make each side of every max / min the active one on both joints."""
    a, b = _baseline_by_hand(*STIFF), _baseline_by_hand(*SOFT)
    for key in ("ctc_kd", "sl_kd"):
        assert np.all(a[key][0] > a[key][1]) and np.all(b[key][0] < b[key][1])
    assert (a["omega_i"][0] < a["omega_i"][1]) and (b["omega_i"][0] > b["omega_i"][1])


# --- the sampled loop with the sensing chain, against the runtime parts stepped by hand ---------


def _loop_by_hand(inertia, m, kp, kd, Ts, scale, sensors):
    """The one-period map of the sampled loop, column by column: each unit state goes through
    the plant's ZOH (scipy), the runtime velocity estimate (its update) and the runtime command
    delay (its push), exactly as the control loop calls them."""
    from notc_pin.sim.sensors import CommandDelay

    Phi, Gam = _scipy_zoh(inertia, m, scale, Ts)
    ns = 0 if sensors is None or sensors.estimator(Ts, 1) is None else 2
    d = 0 if sensors is None else sensors.delay_periods
    n = 3 + ns + d
    A = np.zeros((n, n))
    for c in range(n):
        X = np.eye(n)[c]
        q, qd = X[0], X[1]
        est = None if ns == 0 else sensors.estimator(Ts, 1)
        if est is None:
            speed = qd
        else:
            est.set_state(X[3 : 3 + ns])
            speed = float(est.update(np.array([q]))[0])
        V = -(kp * m.n * q + kd * m.n * speed)  # V = -(Kp n e + Kd n e'), motor side
        if d:
            delay = CommandDelay(d, np.zeros(1))
            delay.buf[:, 0] = X[3 + ns :]  # oldest first, as the loop's first call reads it
            u = float(delay.push(np.array([V]))[0])
            held = [delay.buf[(1 + k) % d, 0] for k in range(d)]
        else:
            u, held = V, []
        s = [] if est is None else est.get_state(np.array([q]))
        A[:, c] = np.concatenate([Phi @ X[:3] + Gam * u, s, held])
    return A


CHAINS = [
    None,
    dict(delay_periods=1),
    dict(velocity_cutoff_hz=40.0),
    dict(velocity_cutoff_hz=40.0, delay_periods=3),
    dict(velocity_observer_bandwidth=300.0),
    dict(velocity_observer_bandwidth=300.0, delay_periods=2),
]


@pytest.mark.parametrize("chain", CHAINS)
@pytest.mark.parametrize("scale", [0.5, 1.0, 2.0])
def test_sampled_loop_with_sensing_chain_matches_runtime_parts(chain, scale):
    from notc_pin.control.design import sampled_joint_loop
    from notc_pin.sim.sensors import SensorSpec

    sensors = None if chain is None else SensorSpec(**chain)
    m = paper_motor(False, 88.0)
    inertia, kp, kd, Ts = 0.1 + m.n**2 * m.J_m, 7.45, 3.0, 1e-3
    if scale == 1.0:  # the nominal torque constant by default
        A = sampled_joint_loop(inertia, m, kp, kd, Ts, sensors=sensors)
    else:
        A = sampled_joint_loop(inertia, m, kp, kd, Ts, scale, sensors)
    want = _loop_by_hand(inertia, m, kp, kd, Ts, scale, sensors)
    # two exact ZOH discretisations (expm of the augmented matrix): round-off apart
    np.testing.assert_allclose(A, want, rtol=1e-9, atol=1e-12 * np.abs(want).max())
    r = sampled_joint_radius(inertia, m, kp, kd, Ts, scale, sensors)
    assert r == pytest.approx(np.max(np.abs(np.linalg.eigvals(want))), rel=1e-9)


def test_sensing_chain_changes_the_radius_check_and_design():
    """A delay of 2 periods and a 40 Hz filter destabilise a loop that is stable with the true
    speed: sampled_check sees it, and the design derates that joint further than without the
    chain, to the first bandwidth whose hand-built loop is stable at K x 0.5, 1, 2."""
    from notc_pin.sim.sensors import SensorSpec

    chain = SensorSpec(velocity_cutoff_hz=40.0, delay_periods=2)
    m = paper_motor(False, 88.0)
    bank = MotorBank([m])
    inertias = np.array([[0.05 + m.n**2 * m.J_m], [0.3 + m.n**2 * m.J_m]])
    Ts = 1e-3

    def worst(kp, kd, sensors):
        return max(
            np.max(np.abs(np.linalg.eigvals(_loop_by_hand(I, m, kp, kd, Ts, s, sensors))))
            for I in inertias[:, 0]
            for s in GAIN_MARGIN_SCALES
        )

    kp, kd = gains_for_inertia(inertias.max(axis=0), bank, 150.0, 1.0)
    assert worst(kp[0], kd[0], None) < 1.0 <= worst(kp[0], kd[0], chain)
    r = sampled_check(inertias, bank, kp, kd, Ts, sensors=chain)
    assert r[0] == pytest.approx(worst(kp[0], kd[0], chain), rel=1e-9)
    _, _, w_ideal, _ = design_joint_gains(inertias, bank, 150.0, 1.0, Ts)
    kp2, kd2, w, radius = design_joint_gains(inertias, bank, 150.0, 1.0, Ts, sensors=chain)
    assert w_ideal[0] == 150.0 and w[0] < 150.0
    assert radius[0] == pytest.approx(worst(kp2[0], kd2[0], chain), rel=1e-9) and radius[0] < 1
    kp3, kd3 = gains_for_inertia(inertias.max(axis=0), bank, w[0] / 0.8, 1.0)
    assert worst(kp3[0], kd3[0], chain) >= 1.0


def test_no_stiffness_and_no_damping_give_infinite_zeta_not_nan():
    """Kp = 0 and a damping term c = n^2 (K (Kd + K_b) / R + B) of exactly 0 (B = 0,
    Kd = -K_b): zeta is inf like any loop without stiffness, not 0 / 0."""
    from notc_pin.models import DCMotor

    m = DCMotor(R=2.0, L=1e-3, K_b=0.05, K_m=0.05, J_m=1e-5, B_m=0.0, n=50.0)
    wn, zeta = analyse_gains([0.1], MotorBank([m]), [0.0], [-0.05])
    assert wn[0] == 0.0 and zeta[0] == np.inf


def test_design_default_minimum_bandwidth_is_half_a_radian_per_second():
    """A radius limit no loop meets (0): the design derates by 0.8 until below the default
    minimum, 0.5 rad/s, and names it."""
    m = paper_motor(False, 88.0)
    inertia = np.array([[0.1 + m.n**2 * m.J_m]])
    with pytest.raises(ConfigError, match=r"^joint 0: no PD bandwidth >= 0\.5 rad/s gives"):
        design_joint_gains(inertia, MotorBank([m]), 150.0, 1.0, 1e-3, radius_limit=0.0)
