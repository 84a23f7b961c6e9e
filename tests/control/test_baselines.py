"""Baselines (PID, classic computed torque, Slotine-Li) and the comparison harness."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from notc_pin.analysis.metrics import Windows
from notc_pin.apps.cli import main
from notc_pin.apps.compare import (
    COMPARED,
    ReferenceFactory,
    compare,
    paper_setup,
    robot_setup,
    scenario_set,
)
from notc_pin.apps.runner import run
from notc_pin.control import (
    SlotineLiRegressor,
    ctc_static_error,
    dynamic_parameters,
    model_with_armature,
)
from notc_pin.errors import ConfigError
from notc_pin.models import (
    LinkPerturbation,
    MotorBank,
    Perturbation,
    apply_perturbation,
    load_robot,
    paper_arm,
    paper_motor,
)
from notc_pin.scenarios.catalogue import paper_scenario
from notc_pin.scenarios.scenario import build
from notc_pin.sim import simulate

DATA = Path(__file__).resolve().parents[1] / "data"


def _true_paper():
    s = paper_setup(check=False)
    nominal = paper_arm(with_visuals=False).model
    return apply_perturbation(nominal, s.perturbation), MotorBank(s.true_motors)


def _ur5():
    setup = robot_setup("ur5")
    model = load_robot(setup.urdf, with_visuals=False).model
    return apply_perturbation(model, setup.perturbation), MotorBank(setup.true_motors)


def _arm3():
    """A spatial 3-joint arm (axes z, y, y) with links 30 % heavier and Table I motors."""
    model = load_robot(str(DATA / "arm3.urdf"), with_visuals=False).model
    true = Perturbation(default=LinkPerturbation(mass_scale=1.3))
    return apply_perturbation(model, true), MotorBank([paper_motor(True, n) for n in (60, 80, 50)])


ROBOTS = [_true_paper, _arm3, pytest.param(_ur5, marks=pytest.mark.slow)]


@pytest.mark.parametrize("robot", ROBOTS)
def test_regressor_times_true_parameters_is_rnea_of_true_model(robot):
    model, motors = robot()
    rng = np.random.default_rng(1)
    reg = SlotineLiRegressor(model)
    theta = reg.parameters(model, motors)
    # Pinocchio's parameter order, checked against the inertia's own vector
    j = 1
    I = model.inertias[j]
    assert theta[:10] == pytest.approx(I.toDynamicParameters())
    assert theta[0] == pytest.approx(I.mass)
    assert theta[1:4] == pytest.approx(I.mass * np.asarray(I.lever))
    with_arm = model_with_armature(model, motors)
    for _ in range(5):
        q, v, a = (rng.uniform(-1.5, 1.5, model.nv) for _ in range(3))
        Y = pin.computeJointTorqueRegressor(model, model.createData(), q, v, a)
        assert Y @ dynamic_parameters(model) == pytest.approx(
            pin.rnea(model, model.createData(), q, v, a), rel=1e-10, abs=1e-10
        )
        expected = pin.rnea(with_arm, with_arm.createData(), q, v, a) + motors.viscous * v
        assert reg(q, v, v, a) @ theta == pytest.approx(expected, rel=1e-10, abs=1e-10)


@pytest.mark.parametrize("robot", ROBOTS)
def test_polarised_regressor_is_christoffel_coriolis(robot):
    """Y(q, v, v_r, a_r) theta = M a_r + C(q, v) v_r + g with Pinocchio's C (M' - 2C skew)."""
    model, motors = robot()
    data = model.createData()
    reg = SlotineLiRegressor(model)
    theta = reg.parameters(model, motors)
    rng = np.random.default_rng(2)
    q, v, vr, ar = (rng.uniform(-1.5, 1.5, model.nv) for _ in range(4))
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T + np.diag(motors.armature)
    C = pin.computeCoriolisMatrix(model, data, q, v)
    g = pin.computeGeneralizedGravity(model, data, q)
    expected = M @ ar + C @ vr + g + motors.viscous * v
    assert reg(q, v, vr, ar) @ theta == pytest.approx(expected, rel=1e-9, abs=1e-9)
    # the bilinear Coriolis form is symmetric in (v, v_r) (viscous columns act on v only)
    swapped = reg(q, vr, v, ar) @ theta - motors.viscous * vr
    assert swapped == pytest.approx(expected - motors.viscous * v, rel=1e-9, abs=1e-9)


@pytest.mark.slow
def test_pid_dwell_errors_below_0p01_rad():
    res = run(paper_scenario("ct-disturbed").with_(controller="pid", name="pid"))
    assert res.status == "ok"
    for w in ("dwell_before", "dwell_after"):
        assert max(res.metrics[f"em_maxabs_{w}_rad"]) < 0.01


def _five_seconds(sc):
    return sc.with_(duration=5.0, windows=Windows((4.5, 5.0), (2.5, 2.95), (4.5, 5.0)))


@pytest.mark.slow
def test_adaptive_dwell_error_below_0p01_rad_before_the_step():
    """Before 5 s the uncertainty is parametric (arm, armature, viscous, motor constants)."""
    sc = _five_seconds(paper_scenario("ct-structured").with_(controller="slotine-li", name="sl"))
    res = run(sc)
    assert res.status == "ok"
    assert max(res.metrics["em_maxabs_dwell_before_rad"]) < 0.01


@pytest.mark.slow
def test_ctc_shows_the_steady_state_error_of_missing_integral_action():
    sc = _five_seconds(paper_scenario("ct-structured").with_(controller="ctc", name="ctc"))
    res = run(sc)
    b = build(sc)
    w = res.window(4.5, 5.0)
    measured = (res["q_des"] - res["q"])[w].mean(axis=0)
    predicted = ctc_static_error(
        b.robot.model,
        MotorBank(sc.model_motors),
        b.true_model,
        MotorBank(sc.true_motors),
        b.controller.kp,
        res["q_des"][w][-1],
    )
    assert measured == pytest.approx(predicted, rel=0.02)
    n = np.array([m.n for m in sc.true_motors])
    assert np.max(np.abs(n * measured)) > 0.1  # far above the 0.01 rad of the integrating laws
    assert np.all(np.abs(res["em"][w]).max(axis=0) > 0.01)


@pytest.mark.slow
def test_adaptive_estimate_moves_toward_true_parameters_on_exciting_trajectory():
    """On a sum of sines, the estimate's error in the identifiable directions (torque prediction
    error over the trajectory) falls; only the base parameters are identifiable."""
    setup = paper_setup()
    sc = replace(scenario_set(setup)["fast"], controller="slotine-li", name="sl-pe")
    b = build(sc)
    ctl = b.controller
    theta_true = ctl.theta_true
    theta0 = ctl.theta0.copy()
    res = simulate(b.plant, ctl, b.reference, b.settings)
    assert res.status == "ok"
    t = np.linspace(0.0, 4.0, 200)
    qd, vd, ad, _ = b.reference.sample_grid(t)
    W = np.vstack([ctl.regressor(q, v, v, a).copy() for q, v, a in zip(qd, vd, ad, strict=True)])

    def torque_error(theta):
        return np.sqrt(np.mean((W @ (theta - theta_true)) ** 2))

    before, after = torque_error(theta0), torque_error(ctl.theta_hat)
    assert after < 0.5 * before
    assert res["theta_error_norm"][-1] < res["theta_error_norm"][0]


def test_fast_reference_derivatives_match_finite_differences_and_start_at_rest():
    """The 'fast' scenario's sines (trajectories.SumOfSines, 0.2 rad at 0.5 Hz + 0.1 rad at 1 Hz
    per joint): consistent derivatives, at rest at q0 at t = 0, inside the joint limits."""
    factory = ReferenceFactory("sines", (0.1, -0.2), (-1.0, -1.0), (1.0, 1.0))
    ref = factory()
    for t in (0.37, 1.6):  # during and after the 1 s fade-in
        h = 1e-6
        q0, v0, a0, j0 = ref.sample(t)
        q1, v1, a1, _ = ref.sample(t + h)
        assert (q1 - q0) / h == pytest.approx(v0, rel=1e-4)
        assert (v1 - v0) / h == pytest.approx(a0, rel=1e-4)
        assert (a1 - a0) / h == pytest.approx(j0, rel=1e-4, abs=1e-4)
    assert ref.sample(0.0)[0] == pytest.approx([0.1, -0.2])
    assert ref.sample(0.0)[1] == pytest.approx([0.0, 0.0])
    q = ref.sample_grid(np.linspace(0.0, 10.0, 2001))[0]
    assert 0.25 < np.abs(q - [0.1, -0.2]).max() <= 0.3  # within the sum of the amplitudes
    with pytest.raises(ConfigError, match="joint 1 leaves its limits"):
        ReferenceFactory("sines", (0.9, 0.0), (-1.0, -1.0), (1.0, 1.0))()


@pytest.mark.slow
def test_compare_writes_table_and_plots(tmp_path):
    rows = compare("paper", ["paper"], ["ct", "pid"], tmp_path, duration=1.0, plots=True, log=None)
    assert [r["controller"] for r in rows] == ["ct", "pid"]
    assert all(r["status"] == "ok" for r in rows)
    md = (tmp_path / "compare.md").read_text()
    assert "| paper | pid |" in md and "RMS err [rad]" in md
    assert (tmp_path / "compare.csv").read_text().count("\n") == 3
    assert (tmp_path / "paper.png").stat().st_size > 10_000
    assert set(COMPARED) >= {"notc", "notc-qv", "notc-noct", "pid", "ctc", "slotine-li"}


def test_compare_runs_any_registered_controller_with_parameters(tmp_path):
    """Beyond the default set, any registry name runs; parameters reach the controller."""
    rows = compare(
        "paper",
        ["paper"],
        ["pid-noct", "pid"],
        tmp_path,
        duration=0.5,
        plots=False,
        controller_params={"pid": {"omega_i": 40.0}},
    )
    assert [r["controller"] for r in rows] == ["pid-noct", "pid"]
    assert all(r["status"] == "ok" for r in rows)


@pytest.mark.parametrize(
    "argv, culprit",
    [
        (["compare", "--out", "x", "--controllers", "nope"], "unknown controller"),
        (["compare", "--out", "x", "--scenarios", "paper,bad"], "unknown scenario"),
        (["compare", "--out", "x", "--robot", "nothing"], "--robot"),
        (["compare", "--out", "x", "--robot", "kinova"], "continuous joints"),
    ],
)
def test_compare_bad_input_one_line(argv, culprit, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and culprit in err[0]


@pytest.mark.slow
def test_adaptive_stays_bounded_with_measurement_noise():
    """Viscous columns on the measured v: no noise-squared drift of the estimate."""
    sc = replace(scenario_set(paper_setup())["noise"], controller="slotine-li", name="sl-noise")
    res = run(sc)
    assert res.status == "ok"
    # the true joint error (e_m holds the measurement noise, n x 1e-4 rad): bounded and small
    late = res.window(9.5, 10.0)
    assert np.abs(res["q_des"] - res["q"])[late].max() < 1e-3
    assert max(res.metrics["peak_voltage_V"]) < 20.0


@pytest.mark.slow
def test_pid_anti_windup_clamps_and_holds():
    from notc_pin.control import MotorPID
    from notc_pin.models import paper_reference

    sc = paper_scenario("ct-structured")
    model = paper_arm(with_visuals=False).model
    motors = MotorBank(sc.model_motors)
    pid = MotorPID(model, motors, sc.kp, sc.kd, paper_reference(), omega_i=90.0, vi_max=2.0)
    pid.reset()
    q, v = np.array([-0.5, -0.5]), np.zeros(2)  # far below the reference: positive error
    for k in range(2000):
        pid.step(k * 1e-3, q, v)
    assert pid.signals["v_i"] == pytest.approx([2.0, 2.0])  # clamped at vi_max
    # with an output limit, the integrator does not grow while the output is saturated
    sat = MotorPID(model, motors, sc.kp, sc.kd, paper_reference(), vi_max=50.0, v_max=12.0)
    sat.reset()
    out = [sat.step(k * 1e-3, q, v) for k in range(2000)]
    assert np.max(np.abs(out)) <= 12.0 + 1e-12
    assert np.all(sat.signals["v_i"] < 12.0)
    # on the reference again: the output leaves saturation at once (no wound-up integrator)
    qd, vd, _, _ = paper_reference().sample(2.0)
    assert np.all(np.abs(sat.step(2.0, qd, vd)) < 12.0)


@pytest.mark.slow
def test_robot_setup_takes_example_robot_data_names():
    """Any name of robots.ERD_ROBOTS is a --robot (loaded by robots.load_robot, joints locked)."""
    setup = robot_setup("panda")
    assert setup.name == "panda" and setup.urdf == "panda" and len(setup.kp) == 7
    assert setup.payload.frame == "panda_hand"
    sc = scenario_set(setup)["paper"]
    assert sc.reference_spec.build(load_robot("panda", with_visuals=False).model).nq == 7


@pytest.mark.slow
def test_baselines_run_on_the_ur5(tmp_path):
    """The controllers are written for any nv: a short UR5 comparison runs and tracks."""
    rows = compare("ur5", ["paper"], ["pid", "ctc", "slotine-li"], tmp_path, 0.5, plots=False)
    assert all(r["status"] == "ok" for r in rows)
    # tracking: the error stays below the reference's own excursion (amplitude 0.3 rad)
    assert all(r["max_err_rad"] < 0.3 for r in rows)


def test_error_elimination_time_on_synthetic_errors():
    from notc_pin.apps.compare import error_elimination_time
    from notc_pin.sim import Result

    t = np.arange(0.0, 7.0, 1e-3)
    decaying = np.where(t >= 5.0, 0.5 * np.exp(-(t - 5.0) / 0.05), 0.0)
    settled = np.where(t >= 5.0, 0.5, 0.0)
    sig = {"em": np.column_stack([decaying, 0.001 * np.sin(t)])}
    res = Result(t, sig, ("a", "b"))
    # 0.5 exp(-x / 0.05) < 0.05 from x = 0.05 ln 10 = 0.115 s; joint b never leaves the band
    assert error_elimination_time(res, 5.0) == pytest.approx(0.05 * np.log(10), abs=2e-3)
    res2 = Result(t, {"em": np.column_stack([settled, settled])}, ("a", "b"))
    assert error_elimination_time(res2, 5.0) == np.inf
