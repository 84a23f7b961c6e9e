"""Property-based tests (hypothesis) of the dynamics identities across random states and
random perturbations of the paper arm."""

import numpy as np
import pinocchio as pin
from hypothesis import given, settings
from hypothesis import strategies as st

from notc_pin.models import (
    LinkPerturbation,
    Perturbation,
    apply_perturbation,
    paper_arm,
    paper_motors,
)
from notc_pin.sim import Plant

NOMINAL = paper_arm(with_visuals=False).model
MOTORS = paper_motors(True)

scale = st.floats(0.3, 3.0)
offset = st.floats(-0.05, 0.05)
angle = st.floats(-np.pi, np.pi)
speed = st.floats(-5.0, 5.0)
torque = st.floats(-20.0, 20.0)


@st.composite
def perturbations(draw):
    links = {}
    for name in ("link1", "link2"):
        links[name] = LinkPerturbation(
            mass_scale=draw(scale),
            length_scale=draw(scale),
            com_offset=(draw(offset), draw(offset), draw(offset)),
            inertia_scale=draw(scale),
        )
    return Perturbation(links)


def vec(strategy):
    return st.tuples(strategy, strategy).map(np.array)


@settings(max_examples=60, deadline=None)
@given(perturbations(), vec(angle), vec(speed), vec(torque))
def test_rnea_inverts_aba_with_armature(pert, q, v, tau):
    plant = Plant(apply_perturbation(NOMINAL, pert), MOTORS, electrical=False)
    m, d = plant.model, plant.data
    a = pin.aba(m, d, q, v, tau).copy()
    np.testing.assert_allclose(pin.rnea(m, d, q, v, a), tau, atol=1e-9 * (1 + np.abs(tau).max()))


@settings(max_examples=60, deadline=None)
@given(perturbations(), vec(angle))
def test_mass_matrix_symmetric_positive_definite_and_matches_rnea(pert, q):
    m = apply_perturbation(NOMINAL, pert)
    d = m.createData()
    M = pin.crba(m, d, q)
    M = np.triu(M) + np.triu(M, 1).T
    assert np.all(np.linalg.eigvalsh(M) > 0)
    g = pin.rnea(m, d, q, np.zeros(2), np.zeros(2)).copy()
    for i in range(2):
        e = np.zeros(2)
        e[i] = 1.0
        np.testing.assert_allclose(pin.rnea(m, d, q, np.zeros(2), e) - g, M[:, i], atol=1e-10)


@settings(max_examples=40, deadline=None)
@given(perturbations(), vec(angle), vec(speed), vec(torque))
def test_power_balance_dE_dt_equals_v_dot_tau(pert, q, v, tau):
    """Along the free dynamics with joint torque tau, dE/dt = v . tau (E includes rotor inertia)."""
    plant = Plant(apply_perturbation(NOMINAL, pert), MOTORS, electrical=False)
    m, d = plant.model, plant.data
    a = pin.aba(m, d, q, v, tau).copy()

    def energy(qq, vv):
        x = np.concatenate([qq, vv])
        return plant.energy(x)

    dt = 1e-6
    e_plus = energy(pin.integrate(m, q, v * dt + 0.5 * a * dt**2), v + a * dt)
    e_minus = energy(pin.integrate(m, q, -v * dt + 0.5 * a * dt**2), v - a * dt)
    dE = (e_plus - e_minus) / (2 * dt)
    power = float(v @ tau)
    assert abs(dE - power) <= 1e-4 * (1.0 + abs(power) + float(np.abs(a).max()))


@settings(max_examples=60, deadline=None)
@given(perturbations())
def test_perturbation_is_exactly_what_was_asked(pert):
    true = apply_perturbation(NOMINAL, pert)
    for j, name in ((1, "link1"), (2, "link2")):
        lp = pert.as_dict()[name]
        nom, got = NOMINAL.inertias[j], true.inertias[j]
        assert np.isclose(got.mass, nom.mass * lp.mass_scale, rtol=1e-14)
        np.testing.assert_allclose(
            got.lever, nom.lever * lp.length_scale + np.array(lp.com_offset), atol=1e-15
        )
        scale_i = lp.mass_scale * lp.length_scale**2 * lp.inertia_scale
        np.testing.assert_allclose(got.inertia, nom.inertia * scale_i, rtol=1e-13)
    s1 = pert.as_dict()["link1"].length_scale
    np.testing.assert_allclose(
        true.jointPlacements[2].translation, NOMINAL.jointPlacements[2].translation * s1
    )
    # the nominal model is untouched
    assert NOMINAL.inertias[1].mass == 1.95 and NOMINAL.jointPlacements[2].translation[0] == 0.25
