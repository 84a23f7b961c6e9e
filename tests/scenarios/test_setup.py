"""The one robot set-up (scenarios/setup.py): paper values, the URDF default, refusals, and the
same gears and gains in every command."""

import argparse
from pathlib import Path

import numpy as np
import pytest
from closed_form import NOMINAL, mass_matrix

from notc_pin.errors import ConfigError
from notc_pin.models import paper_motor
from notc_pin.scenarios.scenario import Scenario
from notc_pin.scenarios.setup import paper_setup, setup_for, urdf_setup

DATA = Path(__file__).resolve().parents[1] / "data"


def test_paper_setup_is_the_papers_values():
    s = paper_setup()
    assert s.gears == (88.0, 210.0)
    assert s.true_motors == (paper_motor(True, 88.0), paper_motor(True, 210.0))
    assert s.model_motors == (paper_motor(False, 88.0), paper_motor(False, 210.0))
    assert s.kp == (7.45, 9.40) and s.kd == (5.0, 0.20)
    assert (s.Ts, s.h) == (1e-3, 2e-4)
    assert s.notc.hidden == 3 and s.notc.inputs == "q" and s.notc.learning_rate == 0.045
    # the Scenario defaults are the paper set-up's
    d = Scenario("x")
    assert (d.kp, d.kd, d.true_motors, d.model_motors) == (
        s.kp,
        s.kd,
        s.true_motors,
        s.model_motors,
    )


def test_paper_bandwidth_and_damping_by_hand():
    """omega_n^2 = n^2 K Kp / (R I), 2 zeta omega_n I = n^2 (K (Kd + K_b) / R + B), I = M_jj
    + n^2 J from the two-link closed form at q = 0, the controller's motors (the paper's
    elbow: ~169 rad/s, zeta ~2.9)."""
    s = paper_setup()
    M = mass_matrix(NOMINAL, np.zeros(2))
    for j, js in enumerate(s.joints):
        m = js.model_motor
        inertia = M[j, j] + m.n**2 * m.J_m
        w = np.sqrt(m.n**2 * m.K_m * js.kp / (m.R * inertia))
        z = m.n**2 * (m.K_m * (js.kd + m.K_b) / m.R + m.B_m) / (2 * w * inertia)
        # q = 0 is inside the reference's range: between the table's two inertia extremes
        assert min(js.bandwidth) - 1e-9 <= w <= max(js.bandwidth) + 1e-9
        assert min(js.damping) - 1e-9 <= z <= max(js.damping) + 1e-9
    assert s.joints[1].bandwidth[0] == pytest.approx(169.1, abs=0.1)


def test_paper_check_is_reported_not_derated():
    s = paper_setup()
    assert s.check is not None and s.check.stable
    assert s.kp == (7.45, 9.40)  # never derated, even with the margin short
    d = s.to_dict()
    assert d["check"]["radius_nominal"]["ct"] < 1.0
    assert len(d["joints"]) == 2 and d["joints"][0]["gear"] == 88.0


def test_urdf_default_is_stable_with_margin_and_recorded():
    s = setup_for(str(DATA / "arm3.urdf"))
    assert s.check.stable and s.check.margin
    assert all(j.sampled_radius < 1.0 for j in s.joints)
    assert all(g >= 50 for g in s.gears)  # size_gears' minimum of the Table I motor spec
    assert s.notc.hidden == 20 and s.notc.normalise == "reference"
    sc = s.scenario("x")
    assert sc.describe()["setup"]["joints"][2]["kp_V_per_rad"] == s.kp[2]
    assert len(s.lines()) == 1 + 3 + 1  # header, one per joint, the check


def _args(**kw):
    base = dict(
        scenario=None, robot=None, duration=None, Ts=None, h=None, reduced=False,
        no_disturbance=False, step_time=None, step_torque=None, kp=None, kd=None, notc=False,
        learning_rate=None, seed=None, hidden=None, set=None,
    )  # fmt: skip
    return argparse.Namespace(**(base | kw))


@pytest.mark.slow
def test_run_compare_bench_sweep_use_the_same_setup():
    """One URDF: `run --robot`, `compare --robot` and `bench` build the same gears and gains;
    `sweep` runs the paper scenarios, whose gains are the paper set-up's."""
    from notc_pin.apps.bench import arm_case
    from notc_pin.apps.cli import _scenario_from_args
    from notc_pin.apps.compare import scenario_set
    from notc_pin.apps.sweep import scenario_for

    s = setup_for("ur5")
    run_sc = _scenario_from_args(_args(robot="ur5"))
    cmp_sc = scenario_set(s)["paper"]
    bench = arm_case("ur5", 0.01)
    for sc in (run_sc, cmp_sc):
        assert tuple(m.n for m in sc.true_motors) == s.gears
        assert sc.kp == s.kp and sc.kd == s.kd
    np.testing.assert_array_equal(bench.controller.kp, s.kp)
    np.testing.assert_array_equal(bench.plant.motors.n, s.gears)
    sw = scenario_for({"scenario": "notc-disturbed", "params": {}})
    p = paper_setup()
    assert sw.kp == p.kp and tuple(m.n for m in sw.true_motors) == p.gears


def test_refusals_are_one_line(tmp_path):
    text = (DATA / "arm3.urdf").read_text().replace('effort="80.0"', 'effort="0"')
    bad = tmp_path / "noeffort.urdf"
    bad.write_text(text)
    with pytest.raises(ConfigError, match=r"\['joint2'\] have no effort limit") as e:
        urdf_setup(str(bad))
    assert "\n" not in str(e.value)
    with pytest.raises(ConfigError, match="continuous joints") as e:
        setup_for("kinova")
    assert "\n" not in str(e.value)
    with pytest.raises(ConfigError, match="--robot must be"):
        setup_for("no-such-robot")
