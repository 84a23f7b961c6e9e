"""Stribeck and LuGre joint friction: closed forms, LuGre's steady state, validation, and the
static model on the fast stepper."""

from __future__ import annotations

import numpy as np
import pytest
from mech_helpers import arm, link_inertia, motors
from scipy.integrate import simpson, solve_ivp

from notc_pin.errors import ConfigError
from notc_pin.sim import JointFriction, LuGreFriction, Plant, RK4Stepper, StribeckFriction

# two joints with different parameters [N m, N m, rad/s, N m s/rad]
FC, FS, VS, FV = (
    np.array([0.3, 0.1]),
    np.array([0.5, 0.25]),
    np.array([0.02, 0.05]),
    np.array([0.1, 0.02]),
)
SIGMA0, SIGMA1 = np.array([200.0, 80.0]), np.array([0.5, 0.2])


def lugre() -> LuGreFriction:
    return LuGreFriction(
        sigma0=tuple(SIGMA0),
        sigma1=tuple(SIGMA1),
        coulomb=tuple(FC),
        static=tuple(FS),
        stribeck_velocity=tuple(VS),
        viscous=tuple(FV),
    )


def stribeck_curve(v: np.ndarray) -> np.ndarray:
    """The Stribeck curve with the exact sign, by hand."""
    return -(FC + (FS - FC) * np.exp(-((v / VS) ** 2))) * np.sign(v) - FV * v


def test_stribeck_closed_form():
    f = StribeckFriction(tuple(FC), tuple(FS), tuple(VS), tuple(FV), smoothing=1e-4)
    # at v = 0 the smooth sign is 0; at v_s the level is F_c + (F_s - F_c) / e;
    # tanh(v / 1e-4) = 1 - 2e-87 for v >= 0.01 rad/s: the exact sign there
    np.testing.assert_array_equal(f.torque(np.zeros(2)), 0.0)
    np.testing.assert_allclose(f.level(VS), FC + (FS - FC) / np.e, rtol=1e-15)
    for v in (np.array([0.01, -0.03]), np.array([-0.5, 2.0]), np.array([3.0, -7.0])):
        np.testing.assert_allclose(f.torque(v), stribeck_curve(v), rtol=1e-14)


def test_stribeck_without_stribeck_effect_is_joint_friction():
    """F_s = F_c: the Stribeck model is today's viscous + smooth Coulomb JointFriction."""
    f = StribeckFriction(tuple(FC), tuple(FC), tuple(VS), tuple(FV), smoothing=0.01)
    g = JointFriction(FV, FC, smoothing=0.01)
    for v in np.random.default_rng(3).uniform(-2.0, 2.0, (20, 2)):
        np.testing.assert_allclose(f.torque(v), g.torque(v), rtol=1e-15, atol=1e-17)


@pytest.mark.parametrize("v", [0.004, -0.01, 0.05, -0.3, 1.0, 4.0])
def test_lugre_steady_friction_is_stribeck_curve(v):
    """At constant speed the bristle state settles and the LuGre torque equals the Stribeck
    curve to 1e-6 relative. z' is integrated by an adaptive solver (not the plant's RK4) over
    40 relaxation times sigma0 |v| / g(v) (e^-40 ~ 4e-18 of the transient is left)."""
    f = lugre()
    vv = np.full(2, v)
    rate = SIGMA0 * abs(v) / f.level(vv)
    t_end = 40.0 / rate.min()
    sol = solve_ivp(
        lambda t, z: f.bristle_rate(vv, z),
        (0.0, t_end),
        np.zeros(2),
        method="DOP853",
        rtol=1e-12,
        atol=1e-15,
    )
    z = sol.y[:, -1]
    np.testing.assert_allclose(z, np.sign(v) * f.level(vv) / SIGMA0, rtol=1e-6)
    tau = f.torque(vv, z, f.bristle_rate(vv, z))
    np.testing.assert_allclose(tau, stribeck_curve(vv), rtol=1e-6)


def test_lugre_in_the_plant_settles_on_the_stribeck_curve():
    """A horizontal one-link arm (no gravity work) spun by a constant voltage: the plant's RK4
    integrates z with the arm. At the final constant speed v* the bristle is at its steady
    value and the link torque balance n K_m i - n^2 B_m v* + tau_f = 0 holds with tau_f on the
    Stribeck curve. Tolerance 1e-6 relative: the transient is e^-(rate t) < 1e-20 gone (rate
    sigma0 v*/g > 1e3 /s over t = 1 s) and the link's speed settles with time constant
    J / (n^2 K_m K_b / R + F_v) < 0.05 s (e^-20 of it left)."""
    f = LuGreFriction(
        sigma0=(200.0,),
        sigma1=(0.5,),
        coulomb=(0.3,),
        static=(0.5,),
        stribeck_velocity=(0.02,),
        viscous=(0.1,),
    )
    mb = motors(1, L=0.01)
    p = Plant(arm(1, vertical_plane=False), mb, electrical=True, friction_model=f)
    assert p.nx == 4  # q, v, i, z
    h, V = 5e-4, np.array([6.0])  # h sigma0 v* / F_c < 1.6: inside RK4's stability
    st = p.stepper(h, 10)
    st.set_state(p.initial_state(np.zeros(1), V))
    st.voltage[:] = V
    for k in range(200):
        st.advance(k * 10 * h, 10)
    q, v, i, z = st.x
    assert v > 1.0  # spinning, far above v_s
    level = 0.3 + 0.2 * np.exp(-((v / 0.02) ** 2))
    np.testing.assert_allclose(z, level / 200.0, rtol=1e-6)
    tau_f = f.torque(np.array([v]), np.array([z]), f.bristle_rate(np.array([v]), np.array([z])))
    np.testing.assert_allclose(tau_f, -level - 0.1 * v, rtol=1e-6)
    motor = mb.torque_gain[0] * i - mb.viscous[0] * v
    np.testing.assert_allclose(motor + tau_f, 0.0, atol=1e-6 * abs(motor))


def test_static_friction_model_on_the_fast_stepper():
    """Stribeck friction keeps the linear-map stepper: it equals Plant.rk4_step to rounding."""
    f = StribeckFriction(tuple(FC), tuple(FS), tuple(VS), tuple(FV))
    p = Plant(arm(2, vertical_plane=True), motors(2), friction_model=f)
    st = p.stepper(2e-4, 5)
    assert isinstance(st, RK4Stepper)
    x0 = p.initial_state(np.array([0.3, -0.5]), np.array([1.0, -2.0]))
    st.set_state(x0)
    st.voltage[:] = [1.0, -2.0]
    st.advance(0.0, 5)
    x = x0
    for s in range(5):
        x = p.rk4_step(s * 2e-4, x, np.array([1.0, -2.0]), 2e-4)
    np.testing.assert_allclose(st.x, x, rtol=1e-12, atol=1e-14)


GOOD = {
    "sigma0": 100.0,
    "sigma1": 0.1,
    "coulomb": 0.2,
    "static": 0.3,
    "stribeck_velocity": 0.01,
    "viscous": 0.05,
}


@pytest.mark.parametrize(
    "field,value,words",
    [
        ("sigma0", 0.0, "> 0"),
        ("sigma0", -1.0, "> 0"),
        ("sigma1", -0.1, ">= 0"),
        ("coulomb", -0.1, ">= 0"),
        ("static", 0.1, ">= coulomb"),
        ("stribeck_velocity", 0.0, "> 0"),
        ("viscous", -1e-3, ">= 0"),
        ("viscous", float("nan"), "finite"),
    ],
)
def test_lugre_parameters_out_of_range(field, value, words):
    data = dict(GOOD, **{field: value})
    with pytest.raises(ConfigError) as err:
        LuGreFriction.from_dict(data, nv=2)
    msg = str(err.value)
    assert "\n" not in msg and field in msg and words in msg


def test_from_dict():
    f = LuGreFriction.from_dict(GOOD, nv=2)
    assert f.sigma0 == (100.0, 100.0) and f.nv == 2
    s = StribeckFriction.from_dict(
        {
            "coulomb": [0.1, 0.2],
            "static": [0.1, 0.3],
            "stribeck_velocity": [0.01, 0.02],
            "viscous": [0.0, 0.1],
            "smoothing": 0.001,
        }
    )
    assert s.static == (0.1, 0.3) and s.smoothing == 0.001
    with pytest.raises(ConfigError, match="no field"):
        StribeckFriction.from_dict({"coulomb": 0.1, "stiction": 0.2}, nv=1)
    with pytest.raises(ConfigError, match="entries"):
        StribeckFriction.from_dict(
            {"coulomb": [0.1], "static": [0.1, 0.2], "stribeck_velocity": 0.1, "viscous": 0.0}
        )
    with pytest.raises(ConfigError, match="missing"):
        StribeckFriction.from_dict({"coulomb": 0.1}, nv=1)


def test_plant_refuses_bad_friction_combinations():
    model, mb = arm(2, vertical_plane=True), motors(2)
    f = StribeckFriction.from_dict(
        {"coulomb": 0.1, "static": 0.2, "stribeck_velocity": 0.01, "viscous": 0.0}, nv=2
    )
    with pytest.raises(ConfigError, match="not both"):
        Plant(model, mb, friction=JointFriction([0.1, 0.1], [0.1, 0.1]), friction_model=f)
    with pytest.raises(ConfigError, match="3 joints"):
        Plant(model, mb, friction_model=LuGreFriction.from_dict(GOOD, nv=3))
    with pytest.raises(ConfigError, match="friction_model must be"):
        Plant(model, mb, friction_model=JointFriction([0.1, 0.1], [0.1, 0.1]))


def lugre_energy_residual(h: float) -> tuple[float, float]:
    """E(T) - E(0) minus the integral of the net power, for a horizontal one-link arm with LuGre
    friction spun up from rest by a constant voltage (v > 0 after t = 0: |v| stays smooth)."""
    sigma0, sigma1, fc, fs, vs, fv = 50.0, 0.2, 0.2, 0.3, 0.05, 0.05
    f = LuGreFriction((sigma0,), (sigma1,), (fc,), (fs,), (vs,), (fv,))
    mb = motors(1)
    p = Plant(arm(1, vertical_plane=False), mb, friction_model=f)
    V = np.array([2.0])
    steps = round(0.5 / h)
    xs = np.empty((steps + 1, p.nx))
    xs[0] = x = p.initial_state(np.zeros(1), np.zeros(1))
    for s in range(steps):
        xs[s + 1] = x = p.rk4_step(s * h, x, V, h)
    q, v, i, z = xs.T
    J = link_inertia(0) + mb.armature[0]
    E = 0.5 * J * v**2  # horizontal: no potential energy; kinetic of link and rotor
    g = fc + (fs - fc) * np.exp(-((v / vs) ** 2))
    zdot = v - sigma0 * np.abs(v) * z / g
    tau_f = -(sigma0 * z + sigma1 * zdot + fv * v)  # by hand
    P = mb.torque_gain[0] * i * v - mb.viscous[0] * v**2 + v * tau_f
    assert np.all(v[1:] > 0.0)
    return E[-1] - E[0] - simpson(P, dx=h), float(np.abs(P).sum() * h)


def test_energy_balance_with_lugre():
    """Kinetic energy gained = motor work - B_m dissipation + work of the LuGre torque on the
    link. RK4 and Simpson's rule are fourth order: the residual must fall > 10x when h halves
    (16x expected); a wrong friction term leaves a residual that does not fall with h."""
    r1, scale = lugre_energy_residual(1e-3)
    r2, _ = lugre_energy_residual(5e-4)
    assert abs(r2) < abs(r1) / 10.0
    assert abs(r1) < 1e-3 * scale


def test_joint_friction_formula_and_validation():
    f = JointFriction((0.2, 0.0), (0.3, 0.5), smoothing=0.05)
    v = np.array([0.1, -0.02])
    want = -np.array([0.2, 0.0]) * v - np.array([0.3, 0.5]) * np.tanh(v / 0.05)
    np.testing.assert_allclose(f.torque(v), want, rtol=1e-15)
    # the default smoothing is 0.01 rad/s
    np.testing.assert_allclose(
        JointFriction((0.0,), (1.0,)).torque(np.array([0.01])), -np.tanh(1.0), rtol=1e-15
    )
    for args, words in (
        (((0.1, 0.1), (0.1,)), "same size"),
        (((-0.1,), (0.1,)), "JointFriction.viscous[0]"),
        (((0.1, 0.1), (0.1, -0.1)), "JointFriction.coulomb[1]"),
        (((0.1,), (0.1,), 0.0), "JointFriction.smoothing [rad/s]"),
    ):
        with pytest.raises(ConfigError) as err:
            JointFriction(*args)
        assert words in str(err.value)


def test_deadzone_by_hand():
    from notc_pin.sim.friction import deadzone

    half = np.array([0.01, 0.0, 0.02])
    np.testing.assert_allclose(
        deadzone(np.array([0.015, -0.3, -0.005]), half), [0.005, -0.3, 0.0], rtol=1e-15
    )
    np.testing.assert_allclose(
        deadzone(np.array([-0.04, 0.2, 0.02]), half), [-0.03, 0.2, 0.0], atol=1e-17
    )


def test_parameter_tables_validation():
    from notc_pin.sim import Backlash, JointElasticity

    with pytest.raises(ConfigError, match="needs at least one joint"):
        JointElasticity((), ())
    with pytest.raises(
        ConfigError,
        match=r"JointElasticity.damping \[N m s/rad\] has 1 entries, the other fields have 2",
    ):
        JointElasticity((1.0, 2.0), (0.1,))
    with pytest.raises(ConfigError, match=r"must be a mapping, got list"):
        Backlash.from_dict([0.01])
    with pytest.raises(
        ConfigError,
        match=r"StribeckFriction.static\[1\] = 0.1 N m must be >= coulomb\[1\] = 0.2 N m",
    ):
        StribeckFriction((0.1, 0.2), (0.1, 0.1), (0.01, 0.01), (0.0, 0.0))
    with pytest.raises(ConfigError, match=r"StribeckFriction.smoothing \[rad/s\] must be > 0"):
        StribeckFriction((0.1,), (0.1,), (0.01,), (0.0,), smoothing=0.0)
    with pytest.raises(
        ConfigError, match=r"LuGreFriction.stribeck_velocity\[0\] \[rad/s\] must be > 0"
    ):
        LuGreFriction.from_dict(dict(GOOD, stribeck_velocity=0.0), nv=1)
    # a scalar applies to every joint when nv is given, the smoothing stays a scalar
    s = StribeckFriction.from_dict(
        {
            "coulomb": 0.1,
            "static": 0.2,
            "stribeck_velocity": 0.01,
            "viscous": 0.0,
            "smoothing": 0.002,
        },
        nv=3,
    )
    assert s.coulomb == (0.1, 0.1, 0.1) and s.smoothing == 0.002 and s.nv == 3
    assert JointElasticity.from_dict(
        {"stiffness": 100.0, "damping": [0.1, 0.2]}, nv=2
    ).stiffness == (100.0, 100.0)
    assert Backlash.from_dict({"width": 0.01}, nv=2).nv == 2
    assert JointElasticity((1.0,), (0.0,)).nv == 1
    # a boolean is not a number: refused, not spread over the joints
    with pytest.raises(ConfigError, match="Backlash.width"):
        Backlash.from_dict({"width": True}, nv=2)


def test_lugre_bristle_rate_and_torque_by_hand():
    f = lugre()
    v, z = np.array([0.03, -0.2]), np.array([1e-3, -4e-3])
    g = FC + (FS - FC) * np.exp(-((v / VS) ** 2))
    np.testing.assert_allclose(f.level(v), g, rtol=1e-15)
    rate = v - SIGMA0 * np.abs(v) * z / g
    np.testing.assert_allclose(f.bristle_rate(v, z), rate, rtol=1e-14)
    zr = np.array([0.5, -0.7])
    np.testing.assert_allclose(f.torque(v, z, zr), -(SIGMA0 * z + SIGMA1 * zr + FV * v), rtol=1e-15)


def test_joint_and_stribeck_friction_refusals_word_for_word():
    for args, msg in (
        (
            (("a",), (0.1,)),
            "JointFriction.viscous [N m s/rad] must be a vector of numbers, got ('a',)",
        ),
        (((0.1,), ("a",)), "JointFriction.coulomb [N m] must be a vector of numbers, got ('a',)"),
        (((0.1, 0.1), (0.1,)), "JointFriction.viscous and .coulomb must have the same size"),
        (((0.1,), (0.1,), 0.0), "JointFriction.smoothing [rad/s] must be > 0, got 0.0"),
    ):
        with pytest.raises(ConfigError) as err:
            JointFriction(*args)
        assert str(err.value) == msg
    # v_s must be > 0 (it divides v), unlike the levels, which may be 0
    with pytest.raises(ConfigError) as err:
        StribeckFriction((0.1,), (0.2,), (0.0,), (0.0,))
    assert str(err.value) == "StribeckFriction.stribeck_velocity[0] [rad/s] must be > 0, got 0.0"
    assert StribeckFriction((0.0,), (0.0,), (0.01,), (0.0,)).nv == 1
