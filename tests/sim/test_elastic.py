"""Elastic joints and backlash in the true plant: free oscillation frequency, energy balance,
no torque inside the backlash gap, and each switch off giving today's plant."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from mech_helpers import arm, link_inertia, motors
from scipy.integrate import simpson

from notc_pin.errors import ConfigError
from notc_pin.models import paper_arm, paper_motors
from notc_pin.sim import (
    Backlash,
    JointElasticity,
    LuGreFriction,
    ManifoldStepper,
    Plant,
    RK4Stepper,
    StribeckFriction,
)


def run(plant: Plant, x0: np.ndarray, V: np.ndarray, h: float, steps: int) -> np.ndarray:
    """States at every step of Plant.rk4_step, voltage V held, shape (steps + 1, nx)."""
    xs = np.empty((steps + 1, plant.nx))
    xs[0] = x = x0
    for s in range(steps):
        xs[s + 1] = x = plant.rk4_step(s * h, x, V, h)
    return xs


def test_free_oscillation_frequency():
    """Link and rotor joined by the spring only (horizontal axis, motor uncoupled, B_m = d = 0):
    the deflection oscillates at omega = sqrt(k (1/J_r + 1/J_l)). Period from the interpolated
    zero crossings over 10 periods, 0.1 % tolerance; RK4's phase error per period is
    ~ 2 pi (omega h)^4 / 120 = 8e-9 at omega h = 0.02 and linear interpolation at a crossing
    (zero curvature there) errs by O((omega h)^3) of a step, both far below it."""
    k = 150.0
    mb = motors(1, B_m=0.0, coupled=False)
    p = Plant(
        arm(1, vertical_plane=False),
        mb,
        elasticity=JointElasticity(stiffness=(k,), damping=(0.0,)),
    )
    assert p.nx == 5  # q, v, i, q_m, w_m
    J_l, J_r = link_inertia(0), mb.armature[0]
    omega = np.sqrt(k * (1.0 / J_r + 1.0 / J_l))
    period = 2.0 * np.pi / omega
    h = 0.02 / omega
    steps = int(10.5 * period / h)
    xs = run(p, p.make_state(np.zeros(1), motor_angle=np.array([0.01])), np.zeros(1), h, steps)
    delta = xs[:, 3] - xs[:, 0]
    s = np.flatnonzero(np.sign(delta[:-1]) != np.sign(delta[1:]))
    t_cross = (s + delta[s] / (delta[s] - delta[s + 1])) * h
    measured = 2.0 * (t_cross[-1] - t_cross[0]) / (len(t_cross) - 1)
    assert len(t_cross) >= 20
    assert measured == pytest.approx(period, rel=1e-3)
    # the momentum J_l v + J_r w_m is conserved (zero) and the link moves opposite the rotor
    np.testing.assert_allclose(J_l * xs[:, 1] + J_r * xs[:, 4], 0.0, atol=1e-9)


def power_terms(p: Plant, xs: np.ndarray, V: np.ndarray, fric) -> tuple[np.ndarray, np.ndarray]:
    """Energy [J] and net input power [W] at each row, by hand: kinetic of link (Pinocchio's
    kinetic energy, no armature) and rotor, gravity potential, spring 1/2 k delta^2; power of
    the motor torque n K_m i w_m minus n^2 B_m w_m^2, d (w_m - v)^2, plus v tau_f."""
    m = p.motors
    nv = p.nv
    k, d = np.array(p.elasticity.stiffness), np.array(p.elasticity.damping)
    E, P = np.empty(len(xs)), np.empty(len(xs))
    data = p.model.createData()
    for r, x in enumerate(xs):
        q, v, i = x[:nv], x[nv : 2 * nv], x[2 * nv : 3 * nv]
        qm, wm = x[3 * nv : 4 * nv], x[4 * nv : 5 * nv]
        delta = qm - q
        E[r] = (
            pin.computeKineticEnergy(p.model, data, q, v)
            + pin.computePotentialEnergy(p.model, data, q)
            + 0.5 * np.sum(m.armature * wm**2)
            + 0.5 * np.sum(k * delta**2)
        )
        P[r] = (
            np.sum(m.n * m.K_m * i * wm)
            - np.sum(m.n**2 * m.B_m * wm**2)
            - np.sum(d * (wm - v) ** 2)
            + np.dot(v, fric(v))
        )
    return E, P


def energy_residual(h: float) -> tuple[float, float]:
    T = 0.6
    fc, fs, vs, fv = np.array([0.2, 0.1]), np.array([0.3, 0.15]), 0.05, np.array([0.05, 0.02])
    f = StribeckFriction(tuple(fc), tuple(fs), (vs, vs), tuple(fv), smoothing=0.05)

    def fric(v):  # by hand
        return -(fc + (fs - fc) * np.exp(-((v / vs) ** 2))) * np.tanh(v / 0.05) - fv * v

    p = Plant(
        arm(2, vertical_plane=True),
        motors(2),
        friction_model=f,
        elasticity=JointElasticity(stiffness=(200.0, 120.0), damping=(0.3, 0.1)),
    )
    V = np.array([4.0, -3.0])
    x0 = p.make_state(np.array([0.4, -0.3]), motor_angle=np.array([0.45, -0.2]))
    xs = run(p, x0, V, h, round(T / h))
    E, P = power_terms(p, xs, V, fric)
    work = simpson(P, dx=h)
    np.testing.assert_allclose([p.energy(x) for x in xs[::50]], E[::50], rtol=1e-12)
    return E[-1] - E[0] - work, float(np.abs(P).sum() * h)


def test_energy_balance_with_spring():
    """E(T) - E(0) equals the integral of the net input power (motor work minus the dissipation
    of d, B_m and friction). RK4 and Simpson's rule are both fourth order, so the residual must
    fall ~16x when h halves (asserted > 10x, order > 3.3): a missing or wrong term (the
    spring energy, a dissipation) leaves an O(1) residual that does not fall with h."""
    r1, scale = energy_residual(1e-3)
    r2, _ = energy_residual(5e-4)
    assert abs(r2) < abs(r1) / 10.0
    assert abs(r1) < 1e-3 * scale  # and small against the energy exchanged


def test_no_torque_inside_backlash_gap():
    """Rotor spun at w0 inside a gap of width b, link at rest, no gravity, no friction: the link
    stays exactly at rest and the transmitted torque is exactly 0 until the rotor has crossed
    half the gap, at t_c = (b / 2) / w0; after it the link is pushed."""
    b, w0, h = 0.02, 1.0, 1e-4
    mb = motors(1, B_m=0.0, coupled=False)
    p = Plant(
        arm(1, vertical_plane=False),
        mb,
        elasticity=JointElasticity(stiffness=(500.0,), damping=(0.5,)),
        backlash=Backlash(width=(b,)),
    )
    x0 = p.make_state(np.zeros(1), motor_speed=np.array([w0]))
    steps = 200
    xs = run(p, x0, np.zeros(1), h, steps)
    t = np.arange(steps + 1) * h
    t_c = 0.5 * b / w0
    before, after = t < t_c - h, t > t_c + h
    np.testing.assert_array_equal(xs[before, 0], 0.0)
    np.testing.assert_array_equal(xs[before, 1], 0.0)
    tau = p.derived_signals(t, xs, np.zeros((steps + 1, 1)), np.zeros((steps + 1, 1)), 0.0)
    np.testing.assert_array_equal(tau["tau_load"][before], 0.0)
    np.testing.assert_array_equal(tau["tau_spring"][before], 0.0)
    # the rotor coasts (the uncoupled motor's torque is ~1e-24 N m)
    np.testing.assert_allclose(xs[before, 4], w0, rtol=1e-12)
    assert np.all(xs[after, 1] > 0.0)
    # in contact the torque is k (delta - b/2) + d (w_m - v), by hand
    x = xs[-1]
    delta, rate = x[3] - x[0], x[4] - x[1]
    assert delta > b / 2
    np.testing.assert_allclose(
        tau["tau_spring"][-1], 500.0 * (delta - b / 2) + 0.5 * rate, rtol=1e-14
    )
    # and opposite, beyond -b/2
    xn = p.make_state(np.zeros(1), motor_angle=np.array([-0.015]), motor_speed=np.array([-0.2]))
    np.testing.assert_allclose(
        p.spring_torque(xn[:1], xn[1:2], xn[3:4], xn[4:5]), 500.0 * (-0.005) + 0.5 * (-0.2)
    )


def test_initial_state_holds_the_link_against_gravity():
    """At the initial state the spring carries the gravity torque: the link does not accelerate
    (no motor voltage, no friction)."""
    model = arm(2, vertical_plane=True)
    for backlash in (None, Backlash(width=(0.01, 0.02))):
        p = Plant(
            model,
            motors(2),
            elasticity=JointElasticity(stiffness=(300.0, 200.0), damping=(0.1, 0.1)),
            backlash=backlash,
        )
        x = p.initial_state(np.array([0.5, 0.7]), np.zeros(2))
        np.testing.assert_allclose(p.acceleration(0.0, x, np.zeros(2)), 0.0, atol=1e-12)


def test_switches_off_reproduce_the_rigid_plant():
    """The new keywords at their defaults give today's plant: the linear-map stepper, the same
    state layout, and the same state after a control period, bit for bit."""
    model, mb = paper_arm(with_visuals=False).model, paper_motors(True)
    ref = Plant(model, mb)
    off = Plant(model, mb, friction_model=None, elasticity=None, backlash=None)
    assert off.nx == ref.nx == 6 and not off.extended
    x0 = ref.initial_state(np.array([0.2, -0.4]), np.array([3.0, 1.0]))
    states = []
    for p in (ref, off):
        st = p.stepper(2e-4, 5)
        assert isinstance(st, RK4Stepper)
        st.set_state(x0)
        st.voltage[:] = [3.0, 1.0]
        st.advance(0.0, 5)
        states.append(st.x.copy())
    np.testing.assert_array_equal(states[0], states[1])
    np.testing.assert_array_equal(off.model.armature, mb.armature)


@pytest.mark.slow
def test_stiff_elastic_joint_tends_to_the_rigid_plant():
    """As k grows the elastic plant's link motion tends to the rigid one's: the deviation falls
    like 1/k (the spring's deflection ~ tau / k): a 4x stiffer spring divides it by 4, up to
    the O(1/k) relative correction (asserted between 3x and 5x)."""
    model, mb = arm(2, vertical_plane=True), motors(2)
    V, h, steps = np.array([3.0, -2.0]), 5e-5, 2000
    q0 = np.array([0.3, 0.4])
    rigid = Plant(model, mb)
    x_r = run(rigid, rigid.initial_state(q0, np.zeros(2)), V, h, steps)
    devs = []
    for k in (2e3, 8e3):
        p = Plant(model, mb, elasticity=JointElasticity((k, k), (0.0, 0.0)))
        x_e = run(p, p.initial_state(q0, np.zeros(2)), V, h, steps)
        devs.append(np.abs(x_e[:, :2] - x_r[:, :2]).max())
    assert 3.0 < devs[0] / devs[1] < 5.0


def test_general_stepper_for_elastic_and_lugre():
    model, mb = arm(2, vertical_plane=True), motors(2)
    lugre = LuGreFriction.from_dict(
        {
            "sigma0": 100.0,
            "sigma1": 0.1,
            "coulomb": 0.1,
            "static": 0.2,
            "stribeck_velocity": 0.02,
            "viscous": 0.01,
        },
        nv=2,
    )
    p = Plant(
        model,
        mb,
        friction_model=lugre,
        elasticity=JointElasticity((300.0, 300.0), (0.1, 0.1)),
        electrical=False,
    )
    assert p.nx == 2 + 2 + 4 + 2  # q, v, q_m, w_m, z (no current)
    st = p.stepper(2e-4, 5)
    assert isinstance(st, ManifoldStepper)
    x0 = p.initial_state(np.zeros(2), np.ones(2))
    st.set_state(x0)
    st.voltage[:] = 1.0
    st.advance(0.0, 5)
    x = x0
    for s in range(5):
        x = p.rk4_step(s * 2e-4, x, np.ones(2), 2e-4)
    np.testing.assert_array_equal(st.x, x)


def test_backlash_needs_elasticity():
    with pytest.raises(ConfigError, match="backlash needs elasticity"):
        Plant(arm(1, vertical_plane=False), motors(1), backlash=Backlash((0.01,)))
    model = pin.Model()
    model.addJoint(0, pin.JointModelRUBZ(), pin.SE3.Identity(), "wheel")  # continuous: nq = 2
    model.appendBodyToJoint(1, pin.Inertia.FromCylinder(1.0, 0.1, 0.05), pin.SE3.Identity())
    with pytest.raises(ConfigError, match="nq == nv"):
        Plant(model, motors(1), elasticity=JointElasticity((100.0,), (0.0,)))
    with pytest.raises(ConfigError, match=r"JointElasticity.stiffness\[0\]"):
        JointElasticity((0.0,), (0.0,))
    with pytest.raises(ConfigError, match=r"Backlash.width\[1\]"):
        Backlash((0.01, -0.01))


@pytest.mark.parametrize("electrical", [True, False])
def test_elastic_joints_on_the_linear_map_stepper(electrical):
    """Elastic joints are linear but for the ABA: the linear-map stepper serves them and equals
    Plant.rk4_step (the general path, which calls the derivative directly) to rounding."""
    f = StribeckFriction.from_dict(
        {"coulomb": 0.1, "static": 0.2, "stribeck_velocity": 0.02, "viscous": 0.05}, nv=2
    )
    p = Plant(
        arm(2, vertical_plane=True),
        motors(2),
        electrical=electrical,
        friction_model=f,
        elasticity=JointElasticity((300.0, 200.0), (0.2, 0.1)),
    )
    st = p.stepper(2e-4, 5)
    assert isinstance(st, RK4Stepper)
    V = np.array([2.0, -1.0])
    x0 = p.make_state(
        np.array([0.3, -0.2]),
        np.array([0.5, 1.0]),
        np.array([0.2, -0.1]),
        motor_angle=np.array([0.31, -0.25]),
        motor_speed=np.array([-0.4, 2.0]),
    )
    st.set_state(x0)
    st.voltage[:] = V
    st.advance(0.0, 5)
    x = x0
    for s in range(5):
        x = p.rk4_step(s * 2e-4, x, V, 2e-4)
    np.testing.assert_allclose(st.x, x, rtol=1e-12, atol=1e-14)
    assert not np.allclose(x, x0)
    np.testing.assert_allclose(st.start_acceleration, p.acceleration(0.0, x0, V), rtol=1e-12)


def test_zero_backlash_is_no_backlash():
    """A gap of width 0 changes nothing: the same RK4 steps, bit for bit, as without backlash."""
    model, mb = arm(2, vertical_plane=True), motors(2)
    el = JointElasticity((300.0, 200.0), (0.2, 0.1))
    plain = Plant(model, mb, elasticity=el)
    gap0 = Plant(model, mb, elasticity=el, backlash=Backlash((0.0, 0.0)))
    V = np.array([2.0, -1.0])
    x0 = plain.initial_state(np.array([0.3, -0.2]), V)
    np.testing.assert_array_equal(x0, gap0.initial_state(np.array([0.3, -0.2]), V))
    np.testing.assert_array_equal(run(plain, x0, V, 2e-4, 50), run(gap0, x0, V, 2e-4, 50))
