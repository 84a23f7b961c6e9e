"""The robot set-ups (scenarios/setups/): paper values, the URDF default, the stability check,
drive presets, refusals, and the same gears and gains in every command; the window rule
(scenarios/windows.py)."""

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from closed_form import NOMINAL, gravity, inverse_dynamics, mass_matrix

import notc_pin.scenarios.setups as setup_mod
import notc_pin.scenarios.setups.check as check_mod
import notc_pin.scenarios.windows as windows_mod
from notc_pin.analysis.metrics import Windows
from notc_pin.errors import ConfigError
from notc_pin.models import (
    QuinticPointToPoint,
    RampDwellReference,
    SumOfSines,
    paper_motor,
    paper_reference,
)
from notc_pin.scenarios.scenario import Scenario
from notc_pin.scenarios.setups import (
    ReferenceFactory,
    StabilityCheck,
    paper_setup,
    reference_peak_torque,
    setup_for,
    stability_check,
    urdf_setup,
)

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


@pytest.mark.slow
def test_urdf_default_is_stable_with_margin_and_recorded():
    s = setup_for(str(DATA / "arm3.urdf"))
    assert s.check.stable and s.check.margin and s.check.skipped == ()  # nq == nv: all checked
    assert all(j.sampled_radius < 1.0 for j in s.joints)
    # sized from the motor catalogue: integer gears in size_actuators' range [10, 200]
    assert all(10.0 <= g <= 200.0 and g == int(g) for g in s.gears)
    assert s.gears == s.sizing.gear_ratios and s.true_motors == s.sizing.true_motors()
    assert s.notc.hidden == 20 and s.notc.normalise == "reference"
    sc = s.scenario("x")
    assert sc.describe()["setup"]["joints"][2]["kp_V_per_rad"] == s.kp[2]
    assert sc.describe()["setup"]["rated_voltage_V"] == [m.rated_voltage_V for m in s.sizing.motors]
    # header, one per joint, the sizing heading and table, the gain notes, the check
    notes = s.design["gain_notes"]
    assert len(s.lines()) == 1 + 3 + 1 + len(s.sizing.lines()) + len(notes) + 1
    assert s.lines()[4] == "  actuators (motor catalogue, sizing table):"
    assert s.lines()[-1].startswith("  check (stable, 6 dB margin (ct/notc/pid))")


def _args(**kw):
    base = dict(
        scenario=None, robot=None, duration=None, Ts=None, h=None, reduced=False,
        no_disturbance=False, step_time=None, step_torque=None, kp=None, kd=None, notc=False,
        learning_rate=None, seed=None, hidden=None, set=None,
    )  # fmt: skip
    return argparse.Namespace(**(base | kw))


@pytest.mark.slow
def test_run_compare_bench_sweep_use_the_same_setup():
    """One URDF: `run --robot`, `compare --robot` and `bench` build the same gears and gains
    (for the same run length: a set-up is designed for its run's duration); `sweep` runs the
    paper scenarios, whose gains are the paper set-up's."""
    from notc_pin.apps.bench import arm_case
    from notc_pin.apps.cli import spec_from_args
    from notc_pin.apps.sweep import scenario_for
    from notc_pin.scenarios.catalogue import scenario_set
    from notc_pin.scenarios.resolve import resolve

    s = setup_for("ur5")
    run_sc = resolve(spec_from_args(_args(robot="ur5")))  # what `run --robot ur5` runs
    cmp_sc = scenario_set(s)["paper"]
    bench = arm_case("ur5")  # built, not run: the default 10 s, the run's length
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
    with pytest.raises(ConfigError, match="is neither a URDF file nor a catalogue name") as e:
        setup_for("no-such-robot")
    assert "\n" not in str(e.value)


def _table_i_motors() -> dict:
    """The paper's Table I motor on every joint as a [motors] table (accurate in the plant,
    inaccurate in the controller; gears sized, at least 50)."""
    acc, inacc = paper_motor(True, 1.0), paper_motor(False, 1.0)
    pick = ("R", "L", "K_b", "K_m", "J_m", "B_m")
    return {
        "default": {f: getattr(acc, f) for f in pick},
        "model": {"default": {f: getattr(inacc, f) for f in pick}},
        "min_gear": 50.0,
    }


def test_continuous_joints_are_checked_without_ctc_and_slotine_li_and_refused_there():
    """An arm with continuous joints (nq 4, nv 2; no effort limits: Table I motors, no friction,
    gains at 20 rad/s) is set up and checked in velocity space, the controllers that need
    nq == nv skipped and named; running one of them, or the 'fast' sines (sums in joint space),
    is a one-line refusal."""
    import notc_pin as nc

    opts = {"friction": False, "motors": _table_i_motors(), "gains": {"bandwidth": 20.0}}
    s = setup_for("double_pendulum_continuous", **opts)
    assert (len(s.q0), len(s.joints)) == (4, 2)
    assert s.check.skipped == ("ctc", "slotine-li")
    assert [k for k, _ in s.check.nominal] == ["ct", "notc", "pid", "notc-id"] and s.check.stable
    assert s.check.to_dict()["skipped"] == ["ctc", "slotine-li"]
    assert s.lines()[-1] == (
        "  check skipped ctc, slotine-li: they do not run on an arm with continuous joints "
        "(nq != nv)"
    )
    for ctl in ("ctc", "slotine-li"):
        with pytest.raises(ConfigError, match=f"{ctl!r} needs nq == nv") as e:
            nc.scenario(robot="double_pendulum_continuous", controller=ctl, setup_options=opts)
        assert "\n" not in str(e.value) and "continuous joints (nq 4, nv 2)" in str(e.value)
    with pytest.raises(ConfigError, match="need an arm without continuous joints") as e:
        s.fast()
    assert "\n" not in str(e.value)


# ---------------------------------------------------------------------------------------------
# the set-up rules one by one (cheap: the paper arm, hand-made checks, arm3 without the check)


def _paper_model():
    from notc_pin.models import paper_arm

    return paper_arm(with_visuals=False).model


def test_reference_peak_torque_is_the_largest_rnea_over_the_grid_end_included():
    """At rest: |g(q)|. A quintic from (1.2, 0.3) to the horizontal arm (0, 0), sampled at
    t = 0, 1, 2 s (dt = duration / 2): the largest torque is the gravity at the last sample."""
    model = _paper_model()
    rest = RampDwellReference((0.3, -0.5), ())
    np.testing.assert_allclose(
        reference_peak_torque(model, rest, 1.0), np.abs(gravity(NOMINAL, (0.3, -0.5))), rtol=1e-9
    )
    ref = QuinticPointToPoint([(1.2, 0.3), (0.0, 0.0)], move_time=1.0, dwell=0.5)
    peak = reference_peak_torque(model, ref, 2.0, dt=1.0)
    by_hand = np.zeros(2)
    for t in (0.0, 1.0, 2.0):
        q, v, a, _ = ref.sample(t)
        by_hand = np.maximum(by_hand, np.abs(inverse_dynamics(NOMINAL, q, v, a)))
    np.testing.assert_allclose(peak, by_hand, rtol=1e-9)
    np.testing.assert_allclose(peak, np.abs(gravity(NOMINAL, (0.0, 0.0))), rtol=1e-9)
    # the default step 0.01 s sees the middle of the move too
    mid = ref.sample(1.0)
    assert np.all(
        reference_peak_torque(model, ref, 1.0) >= np.abs(inverse_dynamics(NOMINAL, *mid[:3])) - 1e-9
    )


def test_windows_for_a_quintic_reference():
    """Segments by hand: dwells [0, 1], [2, 3], [4, inf), moves [1, 2], [3, 4] whose steady parts
    are their middle halves. A window is the last 0.5 s of its segment on its side of the event
    (the ramp: of the first move), and a segment part shorter than 0.1 s offers none."""
    ref = QuinticPointToPoint([(0.0, 0.0), (0.3, 0.3), (0.0, 0.0)], move_time=1.0, dwell=1.0)
    w = windows_mod._windows_for(ref, 3.5, 6.0)
    assert w == Windows(dwell_before=(2.5, 3.0), ramp=(1.25, 1.75), dwell_after=(5.5, 6.0))
    assert windows_mod._windows_for(ref, 3.0, 6.0).dwell_before == (2.5, 3.0)  # ends at the event
    # the first dwell cut by an early event: its last 0.5 s before the event, or all of it
    assert windows_mod._windows_for(ref, 0.6, 6.0).dwell_before == pytest.approx((0.1, 0.6))
    assert windows_mod._windows_for(ref, 0.3, 6.0).dwell_before == (0.0, 0.3)
    early = windows_mod._windows_for(ref, 0.05, 6.0)  # 0.05 s of dwell, no move before the event
    assert early.dwell_before is None and early.ramp is None
    # a dwell of 0.3 s is skipped for the later open one; a move without dwell before it
    short = QuinticPointToPoint([(0.0, 0.0), (0.3, 0.3)], move_time=1.0, dwell=0.3)
    assert windows_mod._windows_for(short, 5.0, 6.0) == Windows(
        dwell_before=(4.5, 5.0), ramp=(0.55, 1.05), dwell_after=(5.5, 6.0)
    )
    none = QuinticPointToPoint([(0.0, 0.0), (0.3, 0.3)], move_time=2.0, dwell=0.0)
    assert windows_mod._windows_for(none, 5.0, 6.0).ramp == (1.0, 1.5)  # last 0.5 s of [0.5, 1.5]


def test_windows_for_other_references():
    """The paper's ramps by hand: dwells [0, 1.5], [3, 6.5], [8, inf), moves with cruises
    [1.55, 2.95], [6.55, 7.95]."""
    w = windows_mod._windows_for(paper_reference(), 5.0, 10.0)
    assert w == Windows(dwell_before=(4.5, 5.0), ramp=(2.45, 2.95), dwell_after=(9.5, 10.0))
    given = Windows(dwell_before=(4.5, 5.0), ramp=(2.5, 2.95), dwell_after=(9.5, 10.0))
    on_segments = windows_mod._windows_for(paper_reference(), 5.0, 10.0, given)
    assert on_segments == given  # on their segments
    moved = windows_mod._windows_for(paper_reference(), 5.0, 10.0, replace(given, ramp=(3.0, 3.4)))
    assert moved.ramp == (2.45, 2.95)  # a "ramp" lying in a dwell is put back on the move
    # an 8 s run ends in the second move: dwell_after is the end of the dwell [5, 6.5]
    assert windows_mod._windows_for(paper_reference(), 5.0, 8.0).dwell_after == (6.0, 6.5)
    w = windows_mod._windows_for(paper_reference(), 0.8, 10.0)
    assert w.dwell_before == pytest.approx((0.3, 0.8)) and w.ramp is None
    for event, duration in ((12.0, 10.0), (0.0, 10.0)):
        with pytest.raises(ConfigError, match="outside the run"):
            windows_mod._windows_for(paper_reference(), event, duration)
    with pytest.raises(ConfigError, match="duration must be > 0"):
        windows_mod._windows_for(paper_reference(), None, 0.0)
    # sines have no segments, so no dwell and no ramp: no window (their metrics are null)
    assert windows_mod._windows_for(None, None, 6.0) == Windows(None, None, None)


def test_reference_factory_kinds():
    t = np.array([0.0, 0.7, 1.6, 3.1, 7.2, 8.5, 9.5])  # the second ramp ends at 8 s
    for a, b in zip(
        ReferenceFactory("paper")().sample_grid(t), paper_reference().sample_grid(t), strict=True
    ):
        np.testing.assert_array_equal(a, b)
    lo, hi = (-1.0, -2.0), (1.0, 2.0)
    sines = ReferenceFactory("sines", (0.1, -0.2), lo, hi)()
    # documented: 0.2 rad at 0.5 Hz + 0.1 rad at 1 Hz per joint, 1 s fade-in
    want = SumOfSines((0.1, -0.2), [(0.2, 0.1)] * 2, (0.5, 1.0), ramp=1.0, lower=lo, upper=hi)
    for a, b in zip(sines.sample_grid(t), want.sample_grid(t), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-15)
    ramp = ReferenceFactory("ramp", (0.0, 0.0))()  # the paper's ramps, from any start
    for a, b in zip(ramp.sample_grid(t), paper_reference().sample_grid(t), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-15)
    three = ReferenceFactory("ramp", (0.1, 0.2, 0.3))().sample(4.0)[0]
    np.testing.assert_allclose(
        three, np.array([0.1, 0.2, 0.3]) + paper_reference().sample(4.0)[0][0]
    )
    with pytest.raises(ConfigError, match="ReferenceFactory.kind must be paper/spec/sines/ramp"):
        ReferenceFactory("nope")()
    # the limits reach the sines: 0.3 rad of swing does not fit 0.2 rad below the start
    for low, high in (((-0.1, -2.0), hi), (lo, (1.0, 0.0))):
        with pytest.raises(ConfigError):
            ReferenceFactory("sines", (0.1, -0.2), low, high)()


def _check(nominal, radius):
    names = ("ct", "notc", "pid", "ctc", "slotine-li")
    return StabilityCheck(
        tuple(zip(names, radius, strict=True)),
        tuple(zip(names, nominal, strict=True)),
        (0.5, 1.0, 2.0),
        3,
    )


def test_stability_check_verdicts_by_hand():
    """Stable: every nominal radius < 1 + 1e-9; margin: ct, notc, pid < 1 + 1e-9 at every
    scale (ctc and slotine-li may exceed it); failing: nominal failures, then margin ones."""
    tol = 1e-9
    ok = _check([0.9, 0.99, 0.5, 0.95, 1.0 + 0.5 * tol], [0.99, 1.0 + 0.5 * tol, 0.5, 1.2, 1.1])
    assert ok.stable and ok.margin and ok.failing() == []
    bad = _check([0.9, 0.99, 0.5, 0.95, 1.0 + tol], [0.99, 0.99, 1.0 + tol, 1.2, 1.0])
    assert not bad.stable and not bad.margin
    assert bad.failing() == ["slotine-li", "pid"]
    both = _check([1.5, 0.9, 0.9, 0.9, 0.9], [1.5, 0.9, 0.9, 0.9, 0.9])
    assert both.failing() == ["ct"]  # once
    d = replace(ok, notes="x").to_dict()
    assert d == {
        "stable": True,
        "gain_margin_ok": True,
        "radius_nominal": dict(ok.nominal),
        "radius": dict(ok.radius),
        "torque_constant_scales": [0.5, 1.0, 2.0],
        "configurations": 3,
        "notes": "x",
        "skipped": [],
    }
    skipped = replace(ok, skipped=("ctc", "slotine-li"))  # what an arm with continuous joints skips
    assert skipped.to_dict()["skipped"] == ["ctc", "slotine-li"] and skipped.stable
    assert setup_mod.MARGIN_CONTROLLERS == ("ct", "notc", "pid")
    assert setup_mod.CHECK_CONTROLLERS == ("ct", "notc", "pid", "ctc", "slotine-li", "notc-id")


def test_checked_derates_on_pd_failures_and_halves_notc_learning_rate(monkeypatch):
    """Scripted checks: a PD-law failure derates every bandwidth by 0.8; NOTC alone failing
    halves its learning rate, and only NOTC is checked again (the other loops did not change);
    passing returns the set-up with the notes; else ConfigError."""
    base = setup_mod.paper_setup(check=False)
    fail_notc = _check([0.9, 1.2, 0.9, 0.9, 0.9], [0.9] * 5)
    fail_ct = _check([1.3, 0.9, 0.9, 0.9, 0.9], [1.3, 0.9, 0.9, 0.9, 0.9])
    good = _check([0.9] * 5, [0.9] * 5)
    script = [fail_ct, fail_notc, good]
    seen, derates = [], []

    def scripted(s, d, controllers=None):
        seen.append((s, d, controllers))
        return script.pop(0)

    monkeypatch.setattr(check_mod, "stability_check", scripted)
    monkeypatch.setattr(
        check_mod, "_derated", lambda s, f: (derates.append(f), replace(s, name="derated"))[1]
    )
    out = setup_mod._checked(replace(base, duration=7.0))
    assert [d for _, d, _ in seen] == [7.0, 7.0, 7.0]
    assert [c for _, _, c in seen] == [None, None, ["notc"]]
    assert derates == [0.8] and seen[1][0].name == "derated"
    assert seen[2][0].notc.learning_rate == pytest.approx(0.045 / 2)
    assert out.check.notes == "bandwidth x 0.8 (ct unstable); NOTC learning rate -> 0.0225"
    assert out.check.radius == good.radius and out.check.nominal == good.nominal
    assert out.name == "derated"
    two = _check([1.3, 0.9, 1.1, 0.9, 0.9], [1.3, 0.9, 1.1, 0.9, 0.9])  # ct and pid
    script[:] = [two] * 3
    note = r"bandwidth x 0.5 \(ct, pid unstable\)"
    with pytest.raises(
        ConfigError,
        match=rf"robot 'derated': no stable set-up after 2 derating rounds \({note}; {note}\); r",
    ):
        setup_mod._checked(base, derate=0.5, max_rounds=2)
    assert derates[1:] == [0.5, 0.5]
    script[:] = [fail_ct] * 8
    with pytest.raises(ConfigError, match="after 8 derating rounds"):
        setup_mod._checked(base)


def test_probe_reference_starts_as_the_run_and_then_holds():
    ref = QuinticPointToPoint([(0.1, 0.2), (0.5, -0.3)], move_time=1.0, dwell=0.0)
    probe = setup_mod._Probe(ref, (0.7, -0.1))
    start = ref.sample(0.0)
    for a, b in zip(probe.sample(0.0), start, strict=True):
        np.testing.assert_array_equal(a, b)
    q, v, a, j = probe.sample(0.4)
    np.testing.assert_array_equal(q, [0.7, -0.1])
    assert not np.any(v) and not np.any(a) and not np.any(j)
    grid = probe.sample(np.array([0.3, 0.0, 2.0]))
    np.testing.assert_array_equal(grid[0], [[0.7, -0.1], start[0], [0.7, -0.1]])
    np.testing.assert_array_equal(grid[1][1], start[1])
    assert probe.nq == 2


def test_check_configurations_are_at_0_a_third_and_two_thirds():
    ref = paper_reference()
    q = setup_mod._check_configurations(ref, 9.0)
    np.testing.assert_array_equal(q, ref.sample_grid(np.array([0.0, 3.0, 6.0]))[0])
    moving = QuinticPointToPoint([(0.0, 0.0), (0.6, -0.3), (0.2, 0.4)], move_time=4.5, dwell=0.0)
    np.testing.assert_array_equal(
        setup_mod._check_configurations(moving, 9.0),
        [moving.sample(t)[0] for t in (0.0, 3.0, 6.0)],
    )


def test_stability_check_rules_on_the_paper_arm():
    """The nominal radius is the worst of the unscaled estimates and the true arm; the worst
    radius adds the other scales; an unknown name is refused."""
    s = setup_mod.paper_setup(check=False)
    one = stability_check(s, controllers=("ct",), scales=(1.0,))
    other = stability_check(s, controllers=("ct",), scales=(2.0,))
    assert one.configurations == 3 and one.scales == (1.0,)
    assert one.nominal == one.radius and 0.0 < one.nominal[0][1] < 1.0
    both = stability_check(s, controllers=("ct",), scales=(1.0, 2.0))
    assert both.nominal == one.nominal
    assert both.radius[0][1] == pytest.approx(max(one.radius[0][1], other.radius[0][1]))
    # without the unscaled estimates the nominal radius is the true arm's alone
    assert other.nominal[0][1] <= one.nominal[0][1] + 1e-12
    with pytest.raises(ConfigError, match="stability check: unknown controller 'nope'"):
        stability_check(s, controllers=("nope",), scales=(1.0,))


def test_paper_joint_table_by_hand():
    """Inertia range of M_jj + n^2 J along the paper reference (41 samples over 10 s, closed
    form), omega_n and zeta at its ends, and the sampled radius of the joint loop."""
    from notc_pin.control import sampled_check
    from notc_pin.models import MotorBank

    s = setup_mod.paper_setup(check=False)
    q = paper_reference().sample_grid(np.linspace(0.0, 10.0, 41))[0]
    for j, js in enumerate(s.joints):
        m = js.model_motor
        inertias = np.array([mass_matrix(NOMINAL, qk)[j, j] for qk in q]) + m.n**2 * m.J_m
        assert js.inertia == pytest.approx((inertias.min(), inertias.max()), rel=1e-12)
        w = [np.sqrt(m.n**2 * m.K_m * js.kp / (m.R * i)) for i in (inertias.max(), inertias.min())]
        assert js.bandwidth == pytest.approx(tuple(w), rel=1e-12)
        c = m.n**2 * (m.K_m * (js.kd + m.K_b) / m.R + m.B_m)
        z = [c / (2 * wi * i) for wi, i in zip(w, (inertias.max(), inertias.min()), strict=True)]
        assert js.damping == pytest.approx(tuple(z), rel=1e-12)
        r = sampled_check(inertias[:, None], MotorBank([m]), [js.kp], [js.kd], 1e-3)[0]
        assert js.sampled_radius == pytest.approx(r, rel=1e-12)
        assert js.gear == m.n and js.true_motor == paper_motor(True, m.n)


def test_paper_setup_fields_scenario_and_record():
    s = setup_mod.paper_setup(check=False)
    assert s.check is None and setup_mod.paper_setup(False) is s  # cached
    assert s.payload.frame == "tool" and s.payload.mass == 0.5 and s.payload_time == 5.0
    assert s.step_torque == (-2.0, -2.0) and s.step_time == 5.0
    # friction: Coulomb 2 % and viscous 1 % (per rad/s) of the effort limits 20, 10 N m
    assert s.friction.coulomb == (0.4, 0.2) and s.friction.viscous == (0.2, 0.1)
    assert s.q0 == (0.0, 0.0) and s.duration == 10.0 and s.notc == setup_mod.PAPER_NOTC
    lo, hi = s.fast.lower, s.fast.upper
    assert s.fast.kind == "sines" and s.fast.q0 == (0.0, 0.0) and len(lo) == len(hi) == 2
    assert s.scenario("x").description == ""
    sc = s.scenario("x", "about x", duration=12.0)
    assert (sc.name, sc.description, sc.duration) == ("x", "about x", 12.0)
    assert sc.kp == s.kp and sc.kd == s.kd and (sc.Ts, sc.h) == (1e-3, 2e-4)
    assert sc.true_motors == s.true_motors and sc.model_motors == s.model_motors
    assert sc.perturbation == s.perturbation and sc.windows == s.windows
    assert sc.reference == s.reference and sc.urdf == s.urdf
    d = s.to_dict()
    assert (d["name"], d["Ts_s"], d["h_s"], d["check"]) == ("paper", 1e-3, 2e-4, None)
    j0 = d["joints"][0]
    assert j0["kp_V_per_rad"] == 7.45 and j0["kd_Vs_per_rad"] == 5.0
    assert j0["inertia_kgm2"] == list(s.joints[0].inertia)
    assert j0["bandwidth_rad_per_s"] == list(s.joints[0].bandwidth)
    assert j0["damping"] == list(s.joints[0].damping)
    assert j0["sampled_radius"] == s.joints[0].sampled_radius and j0["name"] == s.joints[0].name
    assert j0["true_motor"]["R"] == 3.5 and j0["model_motor"]["R"] == 4.0
    assert d["notc"]["learning_rate"] == 0.045 and d["design"] == {"rule": "paper values (given)"}
    lines = s.lines()
    assert lines[0] == "set-up 'paper' (paper values (given)), Ts 1 ms:" and len(lines) == 3
    assert "Kp     7.45 V/rad" in lines[1] and "Kd      0.2 V s/rad" in lines[2]
    assert "n      88  motor R 3.5 ohm K 0.047" in lines[1]


def test_lines_print_the_check():
    s = replace(
        setup_mod.paper_setup(check=False),
        check=replace(_check([0.9] * 5, [0.95, 0.9, 0.9, 1.2, 0.9]), notes="n1"),
    )
    last = s.lines()[-1]
    assert last.startswith("  check (stable, 6 dB margin (ct/notc/pid)): spectral radius")
    assert "worst of K x 0.5/1/2 at 3 configurations: ct 0.9000/0.9500, notc" in last
    assert last.endswith("slotine-li 0.9000/0.9000; n1")
    assert replace(s, design={}).lines()[0] == "set-up 'paper' (), Ts 1 ms:"
    bad = replace(s, check=_check([1.1] * 5, [1.1] * 5))
    assert bad.lines()[-1].startswith("  check (UNSTABLE, margin short)")
    assert bad.lines()[-1].endswith("slotine-li 1.1000/1.1000")


def _gains_by_hand(js, w, zeta):
    """Kp, Kd of the closed-form rule at the joint's largest model inertia."""
    m, inertia = js.model_motor, js.inertia[1]
    per = m.n**2 * m.K_m / m.R
    kd = 2 * zeta * w * inertia / per - m.K_b - m.R * m.B_m / m.K_m
    return w**2 * inertia / per, max(0.0, kd)


def test_urdf_setup_rules_on_a_3_joint_arm():
    """arm3.urdf (efforts 60, 80, 30 N m, no transmissions), without the linearised check."""
    from notc_pin.models import LinkPerturbation, Perturbation, ReferenceSpec, load_robot

    path = str(DATA / "arm3.urdf")
    s = urdf_setup(path, check=False)
    loaded = load_robot(path, with_visuals=False)
    assert s.check is None and s.name == loaded.name and s.urdf == path
    assert [j.name for j in s.joints] == list(loaded.joint_names)
    assert s.gears == tuple(s.sizing.gear_ratios)  # sized (test below): no transmissions
    assert s.true_motors == s.sizing.true_motors()
    assert s.friction.viscous == pytest.approx((0.6, 0.8, 0.3))  # 1 % of the effort per rad/s
    assert s.friction.coulomb == pytest.approx((1.2, 1.6, 0.6))  # 2 %
    assert s.payload.frame == loaded.end_effector_frame and s.payload.mass == 1.0
    assert s.payload_time == 5.0 and s.step_torque == (-2.0,) * 3 and s.step_time == 5.0
    assert s.perturbation == Perturbation(default=LinkPerturbation(mass_scale=1.2))
    ref = ReferenceSpec().build(loaded.model)
    assert s.reference_spec == ReferenceSpec() and s.reference.kind == "spec"
    np.testing.assert_allclose(s.reference().sample(2.3)[0], ref.sample(2.3)[0])
    assert s.q0 == tuple(ref.sample(0.0)[0])
    assert s.fast == ReferenceFactory("sines", s.q0, (-2.5,) * 3, (2.5,) * 3)
    assert s.windows == windows_mod._windows_for(ref, 5.0, 10.0)
    assert (s.Ts, s.h, s.duration, s.notc) == (1e-3, 2e-4, 10.0, setup_mod.NDOF_NOTC)
    assert s.design["rule"] == "URDF default: highest sampled-loop bandwidth, zeta 2"
    assert s.design["requested_bandwidth_rad_per_s"] is None  # none requested: the highest
    assert s.design["requested_damping"] == 2.0
    for js, w in zip(s.joints, s.design["sampled_bandwidth_rad_per_s"], strict=True):
        assert (js.kp, js.kd) == pytest.approx(_gains_by_hand(js, w, 2.0), rel=1e-12)
    assert s.scenario("x").reference_spec == ReferenceSpec()
    assert (s.default_scenario, s.rated_voltage) == ("ndof", s.sizing.rated_voltages)
    # every argument reaches the set-up
    o = urdf_setup(
        path, payload_mass=None, friction=None, bandwidth=10.0, damping=1.0, Ts=2e-3, h=1e-4,
        duration=8.0, payload_time=3.0, check=False,
    )  # fmt: skip
    assert o.payload is None and o.friction is None and o.payload_time == 3.0
    assert (o.Ts, o.h, o.duration) == (2e-3, 1e-4, 8.0)
    assert o.windows == windows_mod._windows_for(ref, 4.0, 8.0)  # no payload: the run's middle
    assert o.design["rule"] == "URDF default: w 10 rad/s, zeta 1"
    assert (o.design["requested_bandwidth_rad_per_s"], o.design["requested_damping"]) == (10, 1)
    for js, w in zip(o.joints, o.design["sampled_bandwidth_rad_per_s"], strict=True):
        assert w <= 10.0
        assert (js.kp, js.kd) == pytest.approx(_gains_by_hand(js, w, 1.0), rel=1e-12)
    with pytest.raises(ConfigError, match="friction must be 'rule', a FrictionSpec or None"):
        urdf_setup(path, friction="none", check=False)


def test_urdf_setup_sizes_catalogue_actuators_within_their_ratings():
    """arm3 (efforts 60, 80, 30 N m): per joint a catalogue motor and an integer gear in
    [10, 200] that, with margin 1.5, carry the sizing's peak torque continuously, turn at its
    peak speed and need at most the rated voltage at both at once, and whose peak current
    min(I_stall, 3 I_rated) reaches the effort limit; the controller's motor by the Table I
    mismatch (inaccurate / accurate, per parameter); the peaks include the step load, the
    friction rule and the 'fast' sines."""
    from notc_pin.models import motor_catalogue

    s = urdf_setup(str(DATA / "arm3.urdf"), check=False)
    effort = (60.0, 80.0, 30.0)
    tau = np.array(s.design["sizing_peak_torque_Nm"])
    speed = np.array(s.design["sizing_peak_speed_rad_per_s"])
    # the 'fast' sines at full swing: 0.2 rad x pi rad/s + 0.1 rad x 2 pi rad/s (t = 2 s)
    np.testing.assert_allclose(speed, 0.4 * np.pi, rtol=1e-9)
    assert np.all(tau >= 2.0 + np.array(s.friction.coulomb) + np.array(s.friction.viscous) * speed)
    names = {m.name for m in motor_catalogue()}
    acc, inacc = paper_motor(True, 1.0), paper_motor(False, 1.0)
    assert len(s.sizing.motors) == 3
    for j, (cm, t, m) in enumerate(
        zip(s.sizing.motors, s.true_motors, s.model_motors, strict=True)
    ):
        assert cm.name in names and t == cm.dc_motor(t.n)
        n = t.n
        assert 10.0 <= n <= 200.0 and n == int(n)
        assert 1.5 * tau[j] <= n * t.K_m * cm.rated_current_A * (1 + 1e-9)
        assert 1.5 * n * speed[j] <= cm.max_speed_rad_per_s * (1 + 1e-9)
        volts = t.R * (tau[j] / (n * t.K_m) + t.B_m * n * speed[j] / t.K_m) + t.K_b * n * speed[j]
        assert 1.5 * volts <= cm.rated_voltage_V * (1 + 1e-9)
        i_peak = min(cm.stall_current_A, 3.0 * cm.rated_current_A)
        assert s.peak_current[j] == pytest.approx(i_peak, rel=1e-12)
        assert effort[j] <= n * t.K_m * i_peak * (1 + 1e-9)
        assert s.rated_voltage[j] == cm.rated_voltage_V
        for f in ("R", "L", "K_b", "K_m", "J_m", "B_m"):
            ratio = getattr(inacc, f) / getattr(acc, f)
            assert getattr(m, f) == pytest.approx(getattr(t, f) * ratio, rel=1e-12)
        assert m.n == n
    d = s.to_dict()
    assert d["rated_voltage_V"] == list(s.rated_voltage)
    assert d["peak_current_A"] == list(s.peak_current) and d["default_scenario"] == "ndof"
    assert d["sizing"] == s.sizing.to_dict()


def test_urdf_gains_are_the_highest_the_sampled_loop_allows():
    """arm3 without a requested bandwidth: per joint w <= 2 pi / (20 Ts); the joint loop with
    these gains is stable at every inertia along the reference (41 rows) and at each torque
    constant x 0.5, 1, 2 (checked one scale at a time); below the cap a slightly higher w (by
    0.1 % at most, the search's tolerance) is unstable; Kd > 0 or the joint is named in the
    gain notes (back-EMF damping alone)."""
    from notc_pin.control import sampled_check
    from notc_pin.models import MotorBank, load_robot

    path = str(DATA / "arm3.urdf")
    s = urdf_setup(path, check=False)
    model = load_robot(path, with_visuals=False).model
    rows = setup_mod._inertias(model, MotorBank(s.model_motors), s.reference(), s.duration)
    cap = 2 * np.pi / (20 * s.Ts)
    notes = " ".join(s.design["gain_notes"])
    for j, (js, w) in enumerate(
        zip(s.joints, s.design["sampled_bandwidth_rad_per_s"], strict=True)
    ):
        bank = MotorBank([js.model_motor])
        assert 0.5 <= w <= cap * (1 + 1e-12)
        for scale in (0.5, 1.0, 2.0):
            r = sampled_check(rows[:, j : j + 1], bank, [js.kp], [js.kd], s.Ts, scales=(scale,))
            assert r[0] < 1.0
        if w < cap * (1 - 1e-9):
            higher = [_gains_by_hand(js, w * (1 + 1e-4 * k), 2.0) for k in range(1, 11)]
            worst = [sampled_check(rows[:, j : j + 1], bank, [p], [d], s.Ts)[0] for p, d in higher]
            assert max(worst) >= 1.0
        assert js.kd > 0.0 or f"joint {js.name!r}" in notes


def test_urdf_setup_takes_transmission_gears_and_setup_for_picks_the_constructor():
    from notc_pin.models import PAPER_URDF

    s = urdf_setup(str(PAPER_URDF), payload_frame="tool", check=False)
    assert s.gears == (88.0, 210.0) and s.payload.frame == "tool"
    assert setup_for("paper", check=False) is paper_setup(False)
    path = str(DATA / "arm3.urdf")
    assert setup_for(path, check=False) is urdf_setup(path, check=False)


def test_derated_scales_kp_by_the_square_and_keeps_the_damping_ratio():
    s = urdf_setup(str(DATA / "arm3.urdf"), check=False)
    d = setup_mod._derated(s, 0.5)
    w0 = s.design["sampled_bandwidth_rad_per_s"]
    assert d.design["sampled_bandwidth_rad_per_s"] == pytest.approx([0.5 * w for w in w0])
    for a, b, w in zip(s.joints, d.joints, w0, strict=True):
        assert b.kp == pytest.approx(0.25 * a.kp, rel=1e-12)
        assert (b.kp, b.kd) == pytest.approx(_gains_by_hand(a, 0.5 * w, 2.0), rel=1e-12)
        assert b.inertia == a.inertia and b.gear == a.gear
    assert d.design["requested_bandwidth_rad_per_s"] is None  # the request is kept: none
    assert d.design["requested_damping"] == 2.0 and d.notc == s.notc


def test_urdf_gears_replace_sizing_only_above_1_and_the_motor_spec_is_used(tmp_path):
    """A reduction of 1 is a placeholder (sized, >= the spec's minimum gear); 70 is taken."""
    from notc_pin.models import paper_motor_spec

    text = (DATA / "arm3.urdf").read_text()
    trans = "".join(
        f'<transmission name="t{k}"><type>transmission_interface/SimpleTransmission</type>'
        f'<joint name="joint{k}"><hardwareInterface>hardware_interface/EffortJointInterface'
        f'</hardwareInterface></joint><actuator name="m{k}"><mechanicalReduction>{n}'
        "</mechanicalReduction></actuator></transmission>"
        for k, n in ((1, 1), (2, 70))
    )
    path = tmp_path / "geared.urdf"
    path.write_text(text.replace("</robot>", trans + "</robot>"))
    s = urdf_setup(str(path), motors=paper_motor_spec(min_gear=90.0), check=False)
    assert s.gears[1] == 70.0
    assert s.gears[0] >= 90.0 and s.gears[2] >= 90.0
    assert s.gears[0] == s.sizing.gear_ratios[0] and s.gears[0] != 1.0


def test_stability_check_sees_the_compensator_of_the_notc_entry():
    """'notc' is ct with the set-up's network: with a learning rate of 1 (22 x the paper's) the
    network's loop is unstable while ct's is not, and only notc fails."""
    s = setup_mod.paper_setup(check=False)
    fast = replace(s, notc=replace(s.notc, learning_rate=1.0))
    chk = stability_check(fast, controllers=("ct", "notc"), scales=(1.0,))
    (_, r_ct), (_, r_notc) = chk.nominal
    assert r_ct < 1.0 < r_notc
    assert [k for k, _ in chk.radius] == ["ct", "notc"]


def test_event_time_is_the_step_else_a_later_payload():
    from notc_pin.models import Payload
    from notc_pin.scenarios.scenario import PayloadEvent, StepDisturbance

    step = StepDisturbance(time=3.0)
    late, carried = PayloadEvent(Payload("tool", 0.5), 2.0), PayloadEvent(Payload("tool", 0.5))
    assert windows_mod.event_time(step, late) == 3.0  # the step wins
    assert windows_mod.event_time(None, late) == 2.0
    assert windows_mod.event_time(None, carried) is None  # carried from the start: no event
    assert windows_mod.event_time(None, None) is None


def test_friction_rule_is_two_and_one_percent_of_the_effort_limit():
    """Coulomb 0.02 and viscous 0.01 (per rad/s) times the effort limit; a joint without a
    finite limit > 0 is named."""
    from mech_helpers import arm

    model = arm(2, vertical_plane=True)
    model.effortLimit = np.array([50.0, 0.5])  # any limit > 0, below 1 N m too
    f = setup_mod.friction_rule(model)
    assert f.coulomb == pytest.approx((1.0, 0.01), rel=1e-15)
    assert f.viscous == pytest.approx((0.5, 0.005), rel=1e-15)
    for bad, names in (([0.0, 20.0], [0]), ([50.0, np.inf], [1]), ([-1.0, np.nan], [0, 1])):
        model.effortLimit = np.array(bad)
        with pytest.raises(ConfigError) as err:
            setup_mod.friction_rule(model)
        assert (
            str(err.value)
            == f"joints {names} have no effort limit > 0; the friction rule needs one"
        )


def test_holding_current_of_the_paper_arm_by_hand():
    """Paper arm, true links (closed form) with the 0.5 kg payload at the tool tip (a point mass:
    m_p g (a1 cos q1 + a2 cos q12, a2 cos q12)) and the -2 N m step: the largest of |g| and
    |g - tau_step| over the check configurations, divided by n K_m of the true motors."""
    from closed_form import TRUE

    s = paper_setup(check=False)
    ref = paper_reference()
    worst = np.zeros(2)
    for q in ref.sample_grid(np.array([0.0, 10.0 / 3.0, 20.0 / 3.0]))[0]:
        c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
        g = gravity(TRUE, q) + 0.5 * 9.81 * np.array([TRUE.a1 * c1 + TRUE.a2 * c12, TRUE.a2 * c12])
        worst = np.maximum(worst, np.maximum(np.abs(g), np.abs(g + 2.0)))
    gain = np.array([n * paper_motor(True, n).K_m for n in (88.0, 210.0)])
    np.testing.assert_allclose(setup_mod.holding_current(s), worst / gain, rtol=1e-9)


def _with_gains(setup, kp, kd):
    """``setup`` with PD gains ``kp``, ``kd`` (its joint table, :func:`_joints`, redone for them:
    what a set-up designed with those gains would hold)."""
    return replace(setup, joints=setup.joint_table(kp, kd))


def _good_check(monkeypatch):
    """stability_check scripted to pass (the check itself is tested above): the preset's own
    rules are what remains. Only with_preset on set-ups built here runs under it (the resolver's
    and the set-up factories' caches must not keep a scripted check)."""
    good = _check([0.9] * 5, [0.95] * 5)
    seen = []
    monkeypatch.setattr(check_mod, "stability_check", lambda s, d: (seen.append(s), good)[1])
    return good, seen


def test_with_preset_sets_the_documented_drive_sensing_and_friction(monkeypatch):
    """The 'realistic' preset on the paper set-up with its own friction: 24 V (the paper's motor
    has no rating), i_max = min(4 A, 24 V / R) = 4 A for the 3.5 ohm true motors, 2000
    counts/rev on the motor, 50 Hz filter, one period of delay; Stribeck with the set-up's F_c
    and F_v, F_s = 1.5 F_c, v_s = 0.05 rad/s, eps = 0.005 rad/s; a scenario's friction field
    emptied (the Stribeck model replaces it)."""
    from notc_pin.scenarios.scenario import FrictionSpec
    from notc_pin.sim import StribeckFriction

    good, seen = _good_check(monkeypatch)
    own = FrictionSpec(viscous=(0.3, 0.05), coulomb=(0.6, 0.1))  # not the effort-limit rule's
    base = replace(paper_setup(check=False), friction=own)
    assert base.rated_voltage is None and base.peak_current is None
    out = setup_mod.with_preset(base, "realistic", check=True)
    r = out.realism
    assert r.drive.supply_voltage == 24.0 and r.drive.current_limit == (4.0, 4.0)
    assert r.drive.bits is None
    s = r.sensors
    assert (s.counts_per_rev, s.encoder_side, s.velocity_cutoff_hz, s.delay_periods) == (
        2000,
        "motor",
        50.0,
        1,
    )
    assert isinstance(r.friction, StribeckFriction)
    assert r.friction.coulomb == (0.6, 0.1) and r.friction.viscous == (0.3, 0.05)
    assert r.friction.static == pytest.approx((0.9, 0.15), rel=1e-15)
    assert r.friction.stribeck_velocity == (0.05, 0.05) and r.friction.smoothing == 0.005
    assert r.elasticity is None and r.backlash is None
    sc = out.scenario("x", friction=own)
    assert sc.friction is None and sc.realism == r
    # the check ran once, on the set-up with the chain
    assert len(seen) == 1 and seen[0].realism.sensors == s
    # everything else is the set-up's
    assert (out.name, out.duration, out.Ts, out.h, out.urdf) == (
        base.name,
        base.duration,
        base.Ts,
        base.h,
        base.urdf,
    )
    assert out.true_motors == base.true_motors and out.model_motors == base.model_motors
    assert (out.step_torque, out.step_time, out.payload) == (
        base.step_torque,
        base.step_time,
        base.payload,
    )
    assert out.perturbation == base.perturbation and out.friction == own
    # explicit keys win; a set-up without friction takes the effort-limit rule (2 %, 1 %)
    lim = setup_mod.with_preset(
        replace(base, friction=None), "realistic", {"drive.current_limit": 3.8}
    )
    assert lim.realism.drive.current_limit == 3.8
    assert lim.realism.friction.coulomb == pytest.approx((0.4, 0.2), rel=1e-12)
    assert lim.realism.friction.viscous == pytest.approx((0.2, 0.1), rel=1e-12)


def test_preset_scenario_keeps_the_mechanics_it_is_given():
    """Through the resolver (the preset is applied to the set-up, then the scenario's values):
    a friction model, elastic joints and backlash given with the run stay; its drive and
    sensors are the preset's; elastic joints and backlash without a friction model keep the
    preset's Stribeck friction (F_s = 1.5 x the rule's F_c)."""
    import notc_pin as nc
    from notc_pin.sim import Backlash, JointElasticity, LuGreFriction

    lugre = LuGreFriction(
        sigma0=(1e3, 1e3),
        sigma1=(1.0, 1.0),
        coulomb=(0.1, 0.1),
        static=(0.2, 0.2),
        stribeck_velocity=(0.01, 0.01),
        viscous=(0.0, 0.0),
    )
    el, bl = JointElasticity((1e5, 2e5), (2.0, 3.0)), Backlash((1e-4, 2e-4))
    tables = {
        "elasticity": {"stiffness": [1e5, 2e5], "damping": [2.0, 3.0]},
        "backlash": {"width": [1e-4, 2e-4]},
    }
    lugre_table = {
        "type": "lugre",
        "sigma0": [1e3, 1e3],
        "sigma1": [1.0, 1.0],
        "coulomb": [0.1, 0.1],
        "static": [0.2, 0.2],
        "stribeck_velocity": [0.01, 0.01],
        "viscous": [0.0, 0.0],
    }
    sc = nc.scenario("paper", drive="realistic", mechanics=tables | {"friction": lugre_table})
    r = sc.realism
    assert (r.friction, r.elasticity, r.backlash) == (lugre, el, bl)
    assert r.drive.supply_voltage == 24.0 and r.sensors.counts_per_rev == 2000
    assert sc.setup["design"]["preset"] == "realistic"
    r = nc.scenario("paper", drive="realistic", mechanics=tables).realism
    assert r.friction.static == pytest.approx((0.6, 0.3), rel=1e-12)
    assert (r.elasticity, r.backlash) == (el, bl) and r.sensors.delay_periods == 1


def test_with_preset_redesigns_the_gains_and_records_design_and_check(monkeypatch):
    """The paper shoulder (Kd 5 V s/rad) is unstable with the chain: redesigned by the closed-form
    rule at its own natural frequency w_own = sqrt(n^2 K Kp / (R I_max)) (given gains, largest
    inertia) with zeta 2 (stable with the chain at once, so not derated); the elbow keeps 9.40,
    0.20 and its w_own. The set-up record takes the new joints, design, check and realism, and
    keeps its other entries."""
    from notc_pin.control import sampled_check
    from notc_pin.models import MotorBank

    good, _ = _good_check(monkeypatch)
    base = paper_setup(check=False)
    out = setup_mod.with_preset(base, "realistic", check=True)
    assert (out.kp[1], out.kd[1]) == (9.40, 0.20)
    w_own = [
        np.sqrt(j.model_motor.n**2 * j.model_motor.K_m * kp / (j.model_motor.R * j.inertia[1]))
        for j, kp in zip(base.joints, (7.45, 9.40), strict=True)
    ]
    w = out.design["sampled_bandwidth_rad_per_s"]
    assert w == pytest.approx(w_own, rel=1e-12)
    js = base.joints[0]
    assert (out.kp[0], out.kd[0]) == pytest.approx(_gains_by_hand(js, w_own[0], 2.0), rel=1e-12)
    chain = out.realism.sensors
    rows = np.array([js.inertia]).T
    bank = MotorBank([js.model_motor])
    assert sampled_check(rows, bank, [7.45], [5.0], 1e-3, sensors=chain).max() > 1.0
    assert sampled_check(rows, bank, [out.kp[0]], [out.kd[0]], 1e-3, sensors=chain).max() < 1.0
    rec = out.scenario("x").setup  # the record every scenario of the set-up carries
    assert rec["design"]["preset"] == "realistic" and rec["design"]["requested_damping"] == 2.0
    assert rec["design"]["rule"] == "paper values (given)"
    assert "shoulder Kp 7.45 -> " in rec["design"]["preset_note"]
    assert rec["check"] == replace(good, notes="").to_dict()
    assert [j["kp_V_per_rad"] for j in rec["joints"]] == list(out.kp)
    assert [j["kd_Vs_per_rad"] for j in rec["joints"]] == list(out.kd)
    assert rec["realism"]["sensors"]["counts_per_rev"] == 2000
    was = base.scenario("x").setup
    for key in ("name", "urdf", "Ts_s", "h_s", "notc", "rated_voltage_V", "default_scenario"):
        assert rec[key] == was[key]
    assert was.get("realism") is None and was["check"] is None  # the input untouched
    assert base.realism is None and base.check is None and base.kp == (7.45, 9.40)


def test_checked_not_strict_keeps_gains_a_pd_bandwidth_cannot_fix(monkeypatch):
    """Not strict: only ctc / slotine-li failing keeps the gains (named in the notes); a PD-law
    failure is derated as in the strict mode; never passing returns the first set-up and check
    with the failing controllers named."""
    base = setup_mod.paper_setup(check=False)
    only_ctc = _check([0.9, 0.9, 0.9, 1.1, 0.9], [0.9, 0.9, 0.9, 1.1, 0.9])
    fail_ct = _check([1.3, 0.9, 0.9, 0.9, 0.9], [1.3, 0.9, 0.9, 0.9, 0.9])
    script = [fail_ct, only_ctc]
    monkeypatch.setattr(check_mod, "stability_check", lambda s, d: script.pop(0))
    monkeypatch.setattr(check_mod, "_derated", lambda s, f: replace(s, name=f"x{f:g}"))
    out = setup_mod._checked(base, strict=False)
    assert out.name == "x0.8" and out.check.radius == only_ctc.radius
    assert out.check.notes == "bandwidth x 0.8 (ct unstable); ctc unstable with these gains"
    script[:] = [fail_ct] * 3
    out = setup_mod._checked(base, max_rounds=3, strict=False)
    assert out.name == "paper" and out.kp == base.kp and out.check.radius == fail_ct.radius
    assert out.check.notes == "ct unstable; no stable gains in 3 derating rounds"
    assert script == []
    two = _check([1.3, 0.9, 1.2, 1.1, 1.1], [1.3, 0.9, 1.2, 1.1, 1.1])  # ct, pid; ctc, slotine
    script[:] = [two]
    out = setup_mod._checked(base, max_rounds=1, strict=False)
    assert (
        out.check.notes == "ct, pid, ctc, slotine-li unstable; no stable gains in 1 derating rounds"
    )
    script[:] = [_check([0.9, 0.9, 0.9, 1.1, 1.1], [0.9] * 5)]
    out = setup_mod._checked(base, strict=False)
    assert out.check.notes == "ctc, slotine-li unstable with these gains"


def test_with_preset_checks_by_default_only_a_checked_setup(monkeypatch):
    """check=None: the linearised check runs (with the chain) when the set-up had one."""
    good, seen = _good_check(monkeypatch)
    base = setup_mod.paper_setup(check=False)
    assert setup_mod.with_preset(base, "realistic").check is None and seen == []
    checked = setup_mod.with_preset(replace(base, check=good), "realistic")
    assert checked.check == replace(good, notes="") and len(seen) == 1
    assert seen[0].realism.sensors.delay_periods == 1
    assert setup_mod.with_preset(base, "realistic", check=True).check == checked.check
    assert setup_mod.with_preset(replace(base, check=good), "realistic", check=False).check is None


def test_stability_check_runs_with_the_sensing_chain_of_the_setup():
    """The paper gains: stable without a chain; with the preset's filter and delay the shoulder's
    own sampled loop is unstable (radius > 1, :func:`notc_pin.control.sampled_check`), and so is
    the linearised loop of ct."""
    from notc_pin.control import sampled_check
    from notc_pin.models import MotorBank

    base = setup_mod.paper_setup(check=False)
    chain = setup_mod.with_preset(base, "realistic", check=False).realism
    js = base.joints[0]
    rows = np.array([js.inertia]).T
    r_joint = sampled_check(
        rows, MotorBank([js.model_motor]), [7.45], [5.0], 1e-3, sensors=chain.sensors
    )
    assert r_joint.max() > 1.0
    plain = stability_check(base, controllers=("ct",), scales=(1.0,))
    chained = stability_check(replace(base, realism=chain), controllers=("ct",), scales=(1.0,))
    assert plain.nominal[0][1] < 1.0 < chained.nominal[0][1]


def test_windows_for_sines_at_the_edges():
    """Sines have no dwell and no ramp: no window for any event, duration or given windows."""
    sines = SumOfSines((0.0,), [(0.2, 0.1)], (0.5, 1.0), ramp=1.0)
    given = Windows(dwell_before=(1.0, 2.0), ramp=(0.2, 0.4), dwell_after=(2.0, 2.5))
    for event, duration, kept in ((1.1, 4.0, None), (None, 4.0, None), (2.0, 4.0, given)):
        assert windows_mod._windows_for(sines, event, duration, kept) == Windows(None, None, None)
    assert windows_mod.reference_segments(sines) is None


def test_reference_peak_torque_samples_every_10_ms_from_0_to_the_end():
    """The default grid t = 0, 0.01, ..., duration (end included): the largest |tau| of the
    closed-form inverse dynamics over exactly those samples of a quintic that keeps moving after
    the window (a grid starting later, coarser, or running past the end gives another peak)."""
    model = _paper_model()
    ref = QuinticPointToPoint([(1.2, 0.3), (-0.4, 1.0)], move_time=1.0, dwell=0.0)
    by_hand = np.zeros(2)
    for k in range(61):  # 0 .. 0.6 s
        q, v, a, _ = ref.sample(0.01 * k)
        by_hand = np.maximum(by_hand, np.abs(inverse_dynamics(NOMINAL, q, v, a)))
    np.testing.assert_allclose(reference_peak_torque(model, ref, 0.6), by_hand, rtol=1e-9)
    # the start is in the grid: at rest, the largest torque of this move is |g| at t = 0
    down = QuinticPointToPoint([(0.0, 0.0), (1.5, 0.0)], move_time=1.0, dwell=1.0)
    np.testing.assert_allclose(
        reference_peak_torque(model, down, 0.5), np.abs(gravity(NOMINAL, (0.0, 0.0))), rtol=1e-12
    )


def test_event_time_takes_a_payload_attached_before_1_s():
    from notc_pin.models import Payload
    from notc_pin.scenarios.scenario import PayloadEvent

    assert windows_mod.event_time(None, PayloadEvent(Payload("tool", 0.5), 0.4)) == 0.4


def test_lines_print_the_preset_line_only_for_a_preset_setup():
    """The line after the header: "  drive preset '<name>': <note>" when the set-up has a
    realism and a preset in its design; an empty note when the design has none."""
    ps = setup_mod.with_preset(paper_setup(check=False), "realistic", check=False)
    note = ps.design["preset_note"]
    assert ps.lines()[1] == f"  drive preset 'realistic': {note}"
    bare = replace(ps, design={k: v for k, v in ps.design.items() if k != "preset_note"})
    assert bare.lines()[1] == "  drive preset 'realistic': "
    no_realism = replace(ps, realism=None)
    no_preset = replace(ps, design={"rule": "r"})
    for s in (no_realism, no_preset):
        assert len(s.lines()) == 3 and not s.lines()[1].startswith("  drive preset")


def test_derated_joint_table_uses_the_sensing_chain():
    """The derated joints' sampled radius is that of the loop with the set-up's chain over the
    41 inertias M_jj + n^2 J of the reference (closed form), not that of the loop without it."""
    from notc_pin.control import sampled_check
    from notc_pin.models import MotorBank

    ps = setup_mod.with_preset(paper_setup(check=False), "realistic", check=False)
    d = setup_mod._derated(ps, 0.8)
    q = paper_reference().sample_grid(np.linspace(0.0, 10.0, 41))[0]
    for j, js in enumerate(d.joints):
        m = js.model_motor
        inertias = np.array([mass_matrix(NOMINAL, qk)[j, j] for qk in q])[:, None] + m.n**2 * m.J_m
        bank = MotorBank([m])
        plain = sampled_check(inertias, bank, [js.kp], [js.kd], 1e-3)[0]
        chained = sampled_check(inertias, bank, [js.kp], [js.kd], 1e-3, sensors=ps.realism.sensors)
        assert js.sampled_radius == pytest.approx(chained[0], rel=1e-12)
        assert abs(plain - chained[0]) > 1e-5  # the chain matters here


def test_setup_for_passes_the_check_flag_and_takes_any_urdf_suffix(monkeypatch):
    """setup_for checks by default and hands the registered factory ("paper" for the paper
    robot, "urdf" for any other) the flag; a path ending in .urdf (any case) is loaded even if
    it does not exist (the loader names the missing file)."""
    import notc_pin.scenarios.setups.paper as paper_mod
    import notc_pin.scenarios.setups.urdf as urdf_mod
    from notc_pin.errors import RobotModelError

    calls = []
    monkeypatch.setattr(
        paper_mod, "paper_setup", lambda check, duration, pert: calls.append(("paper", check))
    )
    monkeypatch.setattr(urdf_mod, "urdf_setup", lambda r, **kw: calls.append((r, kw["check"])))
    path = str(DATA / "arm3.urdf")
    setup_for("paper")
    setup_for(path)
    setup_for("paper", check=False)
    setup_for(path, check=False)
    assert calls == [("paper", True), (path, True), ("paper", False), (path, False)]
    setup_for("paper", setup="urdf", check=False)  # another set-up named for the paper robot
    assert calls[-1] == ("paper", False) and len(calls) == 5  # ... built by the urdf factory
    for missing in ("/nonexistent/arm.URDF", "/nonexistent/arm.urdf"):
        with pytest.raises(RobotModelError, match="URDF file not found"):
            setup_for(missing)


def test_reference_segments_by_hand():
    """A quintic of two 2 s moves with 1 s dwells: dwell [0, 1], move [1, 3] (steady middle half
    [1.5, 2.5]), dwell [3, 4], move [4, 6] ([4.5, 5.5]), then the open dwell from 6 s; the same
    through a ConfigurationReference. Ramps (moves given out of order, one starting at 0 with no
    dwell before it): the cruise between the blends."""
    from notc_pin.models import ConfigurationReference

    inf = float("inf")
    quintic = QuinticPointToPoint([(0.0, 0.0), (0.4, 0.2), (0.0, 0.1)], move_time=2.0, dwell=1.0)
    want = [
        ("dwell", 0.0, 1.0, 0.0, 1.0),
        ("move", 1.0, 3.0, 1.5, 2.5),
        ("dwell", 3.0, 4.0, 3.0, 4.0),
        ("move", 4.0, 6.0, 4.5, 5.5),
        ("dwell", 6.0, inf, 6.0, inf),
    ]
    assert windows_mod.reference_segments(quintic) == want
    mapped = ConfigurationReference(_paper_model(), quintic)
    assert windows_mod.reference_segments(mapped) == want
    from notc_pin.models import Move

    ramps = RampDwellReference(
        (0.0, 0.0), (Move(3.0, 1.0, (0.1, 0.0), 0.2), Move(0.0, 2.0, (0.1, 0.1), 0.25))
    )
    assert windows_mod.reference_segments(ramps) == (
        [
            ("move", 0.0, 2.0, 0.25, 1.75),
            ("dwell", 2.0, 3.0, 2.0, 3.0),
            ("move", 3.0, 4.0, 3.2, 3.8),
            ("dwell", 4.0, inf, 4.0, inf),
        ]
    )
    with pytest.raises(ConfigError, match="outside the run"):
        windows_mod._windows_for(quintic, 10.0, 10.0)  # at the end: outside


def test_windows_for_keeps_given_windows_up_to_the_edges_of_their_segment():
    """Quintic dwells [0, 1], [2, 3] before an event at 3.5 s: a given dwell_before kept from its
    segment's start to its end (1e-9 s beyond either edge allowed), one that starts before the
    segment is moved to the last 0.5 s; a stretch of 0.1 s (to 1e-9 s) still offers a window."""
    ref = QuinticPointToPoint([(0.0, 0.0), (0.3, 0.3), (0.0, 0.0)], move_time=1.0, dwell=1.0)
    eps = 1e-9
    for w in ((2.0, 2.4), (2.0 - eps, 2.4), (2.5, 3.0 + eps), (0.0, 1.0)):
        given = Windows(dwell_before=w)
        assert windows_mod._windows_for(ref, 3.5, 6.0, given).dwell_before == w
    moved = windows_mod._windows_for(ref, 3.5, 6.0, Windows(dwell_before=(1.5, 2.4)))
    assert moved.dwell_before == (2.5, 3.0)
    assert windows_mod._windows_for(ref, 0.1, 6.0).dwell_before == (0.0, 0.1)
    short = windows_mod._windows_for(ref, 0.1 - eps, 6.0).dwell_before
    assert short == (0.0, 0.1 - eps)


def test_urdf_setup_checks_by_default(monkeypatch):
    import inspect

    import notc_pin.scenarios.setups.urdf as urdf_mod

    keys = []
    monkeypatch.setattr(urdf_mod, "_urdf_setup_cached", keys.append)
    urdf_setup("x.urdf")
    urdf_setup("x.urdf", check=False)
    at = list(inspect.signature(urdf_setup).parameters).index("check")  # the key follows them
    assert [k[at] for k in keys] == [True, False] and keys[0][0] == "x.urdf"


def test_stability_check_plants_controllers_and_radii_scripted(monkeypatch):
    """What the check hands the linearisation, with its radii scripted: per configuration the
    designer's plants (link model, model motors with K_m x each scale) then the true arm (true
    motors), the controller of each entry (notc: ct with the set-up's network) built for the
    check's duration on the probe and the run's reference, the loop started at t0 = Ts with the
    set-up's sensing chain; worst radius over all plants (a non-finite one counts as inf),
    nominal over the unscaled estimates and the true arm."""
    import notc_pin.scenarios.scenario as scenario_mod
    import notc_pin.sim as sim_mod

    s = paper_setup(check=False)
    s = replace(s, windows=windows_mod._windows_for(paper_reference(), 2.0, 4.0))
    built, calls = [], []

    def fake_build(sc, robot, bank, probe, ref):
        built.append((sc.controller, sc.notc, sc.duration, type(probe).__name__, ref))
        return object()

    radii = iter([0.7, 0.8, float("nan"), 0.85] + [0.6, 0.8, 0.9, 0.95] * 20)

    class Lin:
        def __init__(self, r):
            self.r = r

        def radius(self):
            return self.r

    def fake_linearise(plants, ctl, q, Ts, h, t0=0.0, sensors="unset"):
        calls.append((plants, q, Ts, h, t0, sensors))
        return [Lin(next(radii)) for _ in plants]

    monkeypatch.setattr(scenario_mod, "build_controller", fake_build)
    monkeypatch.setattr(sim_mod, "linearise", fake_linearise)
    chk = stability_check(s, 4.0, controllers=("notc", "pid"), scales=(0.5, 1.0, 2.0))
    assert chk.radius == (("notc", float("inf")), ("pid", 0.95))
    assert chk.nominal == (("notc", 0.95), ("pid", 0.95))  # the true arm's 0.95, not 0.8
    assert [b[0] for b in built] == ["ct"] * 3 + ["pid"] * 3
    assert all(b[1] == s.notc for b in built[:3]) and all(b[2] == 4.0 for b in built)
    assert all(b[3] == "_Probe" and isinstance(b[4], RampDwellReference) for b in built)
    plants, q, Ts, h, t0, sensors = calls[0]
    np.testing.assert_array_equal(q, paper_reference().sample(0.0)[0])
    assert (Ts, h, t0, sensors) == (1e-3, 2e-4, 1e-3, None)
    for p, scale in zip(plants[:3], (0.5, 1.0, 2.0), strict=True):
        assert [m.K_m for m in p.motors.motors] == [m.K_m * scale for m in s.model_motors]
    assert tuple(plants[3].motors.motors) == s.true_motors
    np.testing.assert_array_equal(
        calls[1][1], paper_reference().sample_grid(np.array([4.0 / 3]))[0][0]
    )
    chained = setup_mod.with_preset(s, "realistic", check=False)
    stability_check(chained, 4.0, controllers=("ct",), scales=(1.0,))
    assert calls[-1][5] == chained.realism.sensors


def test_with_preset_redesigns_a_joint_only_the_chain_destabilises():
    """Shoulder Kd 1 V s/rad: its sampled loop is stable without the chain at every inertia and
    torque-constant scale, unstable with it; so it is redesigned (closed-form rule at its own
    w_own, zeta 2), the elbow kept; the joint table's radius is the loop's with the chain."""
    from notc_pin.control import sampled_check
    from notc_pin.models import MotorBank

    p = paper_setup(check=False)
    s = _with_gains(p, (7.45, 9.40), (1.0, 0.2))
    chain = setup_mod.with_preset(p, "realistic", check=False).realism.sensors
    q = paper_reference().sample_grid(np.linspace(0.0, 10.0, 41))[0]
    inertia = [
        np.array([mass_matrix(NOMINAL, qk)[j, j] for qk in q])[:, None] + m.n**2 * m.J_m
        for j, m in enumerate(s.model_motors)
    ]
    bank0 = MotorBank([s.model_motors[0]])
    assert sampled_check(inertia[0], bank0, [7.45], [1.0], 1e-3)[0] < 1.0
    assert sampled_check(inertia[0], bank0, [7.45], [1.0], 1e-3, sensors=chain)[0] > 1.0
    out = setup_mod.with_preset(s, "realistic", check=False)
    js = s.joints[0]
    m = js.model_motor
    w_own = np.sqrt(m.n**2 * m.K_m * 7.45 / (m.R * js.inertia[1]))
    assert (out.kp[0], out.kd[0]) == pytest.approx(_gains_by_hand(js, w_own, 2.0), rel=1e-12)
    assert (out.kp[1], out.kd[1]) == (9.40, 0.20)
    for j, oj in enumerate(out.joints):
        bank = MotorBank([oj.model_motor])
        r = sampled_check(inertia[j], bank, [oj.kp], [oj.kd], 1e-3, sensors=chain)[0]
        assert oj.sampled_radius == pytest.approx(r, rel=1e-12) and r < 1.0


def test_with_preset_refusals(tmp_path):
    """Without friction and without effort limits: the Stribeck friction has no numbers; a current
    limit equal to the holding current cannot hold the arm."""
    text = (DATA / "arm3.urdf").read_text().replace('effort="80.0"', 'effort="0"')
    bad = tmp_path / "noeffort.urdf"
    bad.write_text(text)
    s = urdf_setup(str(bad), friction=None, check=False)
    with pytest.raises(ConfigError) as e:
        setup_mod.with_preset(s, "realistic", check=False)
    msg = str(e.value)
    assert msg.startswith("drive preset 'realistic' on robot 'arm3': its Stribeck friction")
    assert "joints [1] have no effort limit > 0" in msg and msg.endswith("; give [friction]")
    p = paper_setup(check=False)
    need = setup_mod.holding_current(p)
    with pytest.raises(ConfigError, match=r"cannot hold joints \['shoulder', 'elbow'\]"):
        setup_mod.with_preset(p, "realistic", {"drive.current_limit": tuple(need)}, check=False)
    ok = setup_mod.with_preset(p, "realistic", {"drive.current_limit": tuple(need * (1 + 1e-9))})
    assert ok.realism.drive.current_limit == tuple(need * (1 + 1e-9))


def test_with_preset_derates_a_redesign_the_chain_destabilises():
    """Shoulder Kp 30 V/rad, Kd 1: w_own = sqrt(n^2 K Kp / (R I_max)) ~ 133 rad/s, whose
    zeta-2 gains the chain destabilises: the bandwidth is w_own 0.8^k, the first k >= 1 whose
    sampled loop with the chain (41 closed-form inertias, K x 0.5 / 1 / 2) is stable."""
    from notc_pin.control import sampled_check
    from notc_pin.models import MotorBank

    p = paper_setup(check=False)
    s = _with_gains(p, (30.0, 9.4), (1.0, 0.2))
    out = setup_mod.with_preset(s, "realistic", check=False)
    chain = out.realism.sensors
    js = s.joints[0]
    m = js.model_motor
    w_own = np.sqrt(m.n**2 * m.K_m * 30.0 / (m.R * js.inertia[1]))
    w = out.design["sampled_bandwidth_rad_per_s"][0]
    k = np.log(w / w_own) / np.log(0.8)
    assert k == pytest.approx(round(k), abs=1e-9) and round(k) >= 1
    q = paper_reference().sample_grid(np.linspace(0.0, 10.0, 41))[0]
    inertia = np.array([mass_matrix(NOMINAL, qk)[0, 0] for qk in q])[:, None] + m.n**2 * m.J_m

    def radius(wj):
        kp, kd = _gains_by_hand(js, wj, 2.0)
        return sampled_check(inertia, MotorBank([m]), [kp], [kd], 1e-3, sensors=chain)[0]

    assert radius(w) < 1.0 <= radius(w / 0.8)
    assert (out.kp[0], out.kd[0]) == pytest.approx(_gains_by_hand(js, w, 2.0), rel=1e-12)


def test_with_preset_keeps_the_requested_damping_and_checks_not_strictly(monkeypatch):
    """The design records the set-up's requested damping (arm3 designed at zeta 1); the check
    under the preset is not strict: a ctc-only failure keeps the gains and is noted."""
    a = urdf_setup(str(DATA / "arm3.urdf"), damping=1.0, check=False)
    assert setup_mod.with_preset(a, "realistic", check=False).design["requested_damping"] == 1.0
    only_ctc = _check([0.9, 0.9, 0.9, 1.1, 0.9], [0.9, 0.9, 0.9, 1.1, 0.9])
    monkeypatch.setattr(check_mod, "stability_check", lambda s, d: only_ctc)
    out = setup_mod.with_preset(paper_setup(check=False), "realistic", check=True)
    assert out.check.notes == "ctc unstable with these gains"


def test_with_preset_gives_sized_motors_their_own_rating_as_supply_and_current_limit():
    """arm3's catalogue motors: the preset's supply is each motor's rated voltage and its
    current limit the motor's peak current min(I_stall, 3 I_rated) (datasheet values), not the
    preset's 24 V and 4 A; the note says so. The paper's motor (no rating) keeps 24 V."""
    a = urdf_setup(str(DATA / "arm3.urdf"), check=False)
    out = setup_mod.with_preset(a, "realistic", check=False)
    d = out.realism.drive
    motors = a.sizing.motors
    assert d.supply_voltage == tuple(m.rated_voltage_V for m in motors)
    want = [min(m.stall_current_A, 3.0 * m.rated_current_A) for m in motors]
    assert d.current_limit == pytest.approx(want, rel=1e-12)
    assert "V (the motors' ratings), current limit" in out.design["preset_note"]
    assert out.rated_voltages() == list(d.supply_voltage)
    paper = setup_mod.with_preset(paper_setup(check=False), "realistic", check=False)
    assert paper.rated_voltages() == [24.0, 24.0] and paper.realism.drive.supply_voltage == 24.0


def test_inertias_are_the_model_inertia_at_41_instants_from_0_to_the_end():
    """M_jj + n^2 J (closed form) at t = k duration / 40, k = 0 .. 40, on a quintic that moves
    the elbow through the whole run (so another grid gives other rows)."""
    from notc_pin.models import paper_motors

    bank = paper_motors(False)
    ref = QuinticPointToPoint([(0.0, 0.0), (0.5, 2.0), (0.2, -1.0)], move_time=3.0, dwell=0.0)
    rows = setup_mod._inertias(_paper_model(), bank, ref, 6.0)
    assert rows.shape == (41, 2)
    for k in range(41):
        q = ref.sample(6.0 * k / 40)[0]
        want = np.diag(mass_matrix(NOMINAL, q)) + bank.n**2 * bank.J_m
        np.testing.assert_allclose(rows[k], want, rtol=1e-12)


def test_with_preset_redesigns_at_the_setups_requested_damping():
    """A set-up designed at zeta 1.5 (not the default 2): the joint the chain destabilises is
    redesigned at 1.5, the damping later derating rounds use (the record's), by the closed form."""
    p = paper_setup(check=False)
    s = _with_gains(p, (7.45, 9.40), (1.0, 0.2))
    s = replace(s, design=dict(s.design, requested_damping=1.5))
    out = setup_mod.with_preset(s, "realistic", check=False)
    js = s.joints[0]
    m = js.model_motor
    w_own = np.sqrt(m.n**2 * m.K_m * 7.45 / (m.R * js.inertia[1]))
    assert (out.kp[0], out.kd[0]) == pytest.approx(_gains_by_hand(js, w_own, 1.5), rel=1e-12)
    assert out.design["requested_damping"] == 1.5
