"""The one resolver: set-ups by name (registry and plugins), the catalogue's aliases, what a
spec records, and the parts a Scenario parses or refuses."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from plugin_helpers import write_plugin

import notc_pin as nc
from notc_pin.apps.cli import main
from notc_pin.errors import ConfigError
from notc_pin.scenarios.resolve import resolve, scenario
from notc_pin.scenarios.spec import ExperimentSpec


def _plugin(tmp_path: Path, name: str = "soft-paper") -> Path:
    return write_plugin(tmp_path, name, f"{name.replace('-', '_')}.py")


def test_a_plugin_registers_a_setup_and_a_controller_every_command_finds(tmp_path, capsys):
    plugin = _plugin(tmp_path)
    out = tmp_path / "runs"
    argv = ["--plugin", str(plugin), "run", "paper", "--setup", "soft-paper", "--duration", "2"]
    argv += ["--set", "disturbance.time=1.0", "--out", str(out), "--quiet"]
    assert main(argv) == 0
    meta = json.loads((out / "paper-ct.json").read_text())
    sc = meta["config"]["scenario"]
    assert sc["kp_V_per_rad"] == pytest.approx([7.45 / 2, 9.40 / 2])  # the plugin's set-up ran
    digest = __import__("hashlib").sha256(plugin.read_bytes()).hexdigest()
    assert sc["setup"]["spec"]["plugins"] == [{"name": plugin.name, "sha256": digest}]
    assert sc["setup"]["spec"]["setup"] == "soft-paper"
    assert "set-up 'soft-paper': named by the spec" in sc["setup"]["resolution"]
    # rerun never runs code a JSON names: it asks for the file, and checks its content
    assert main(["rerun", str(out / "paper-ct.json"), "--out", str(tmp_path / "a")]) == 2
    assert "--plugin" in capsys.readouterr().err
    argv = ["rerun", str(out / "paper-ct.json"), "--out", str(tmp_path / "b"), "--quiet"]
    assert main([*argv, "--plugin", str(plugin)]) == 0
    again = (tmp_path / "b" / "paper-ct.csv").read_bytes()
    assert again == (out / "paper-ct.csv").read_bytes()
    # the plugin's controller, by name, from Python
    sc = scenario(
        "structured", controller="soft-paper-p", setup="soft-paper", duration=0.2, plugins=[plugin]
    )
    res = nc.run(sc)
    np.testing.assert_array_equal(res["voltage"], np.asarray(sc.kp) * res["em"])
    assert main(["--plugin", str(plugin), "scenarios"]) == 0
    listed = capsys.readouterr().out
    assert "soft-paper " in listed and "soft-paper-p" in listed


def _runs(sc) -> dict:
    """What runs: the record without the name and without how it was asked for."""
    d = sc.to_dict() | {"name": ""}
    d["setup"] = {k: v for k, v in d["setup"].items() if k not in ("spec", "resolution")}
    return d


def test_plugin_and_setup_errors_are_one_line(tmp_path, capsys):
    bad = tmp_path / "broken.py"
    bad.write_text("import numpy\nraise RuntimeError('no motors here')\n")
    assert main(["--plugin", str(bad), "scenarios"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "broken.py" in err[0] and "RuntimeError: no motors here" in err[0]
    with pytest.raises(ConfigError, match="known set-ups: paper, (.+, )?urdf"):
        scenario("paper", setup="papr")
    with pytest.raises(ConfigError, match="did you mean 'paper'"):
        scenario("paper", setup="papr")
    with pytest.raises(ConfigError, match="has no option scale"):
        resolve(ExperimentSpec(setup="paper", setup_options={"scale": 2.0}))
    with pytest.raises(ConfigError, match="did you mean 'payload'"):
        scenario("paylod")


def test_a_toml_naming_the_paper_arm_gets_the_paper_setup(tmp_path):
    from notc_pin.scenarios.config import load_scenario_toml

    path = tmp_path / "p.toml"
    path.write_text('name = "mine"\nrobot = "paper"\n')
    sc = load_scenario_toml(path).scenario
    assert sc.kp == (7.45, 9.40) and sc.kd == (5.0, 0.20)
    assert sc.disturbance is not None and sc.disturbance.torque == (-2.0, -2.0)
    assert sc.setup["resolution"][0].startswith("robot 'paper' runs the paper's set-up")
    # it is the paper's ct-disturbed, to the record (only the name differs)
    ref = nc.paper_scenario("ct-disturbed")
    assert _runs(sc) == _runs(ref)
    path.write_text('robot = "paper"\ncontroller = "notc"\n')
    sc = load_scenario_toml(path).scenario
    assert sc.notc.hidden == 3 and sc.notc.inputs == "q" and sc.notc.learning_rate == 0.045


@pytest.mark.slow
def test_the_learning_rate_the_check_derates_is_the_one_that_runs():
    """Under the preset the set-up's check derates NOTC's rate; run and compare run that rate
    (the record's set-up notc), not the undrerated one."""
    sc = scenario("notc-disturbed", drive="realistic")
    derated = sc.setup["notc"]["learning_rate"]
    assert sc.notc.learning_rate == derated
    notes = sc.setup["check"]["notes"]
    if "learning rate" in notes:
        assert derated < 0.045
    from notc_pin.apps.compare import compare_specs

    (spec,) = compare_specs("paper", ["paper"], ["notc"], drive="realistic")
    assert resolve(spec).notc == sc.notc


def test_with_parses_nested_tables_or_refuses_them_in_one_line():
    sc = nc.paper_scenario("notc-disturbed")
    assert sc.with_(notc={"learning_rate": 0.1}).notc.learning_rate == 0.1
    moved = sc.with_(disturbance={"time_s": 3.0, "torque_Nm": [-1.0, 0.0]})
    assert moved.disturbance.time == 3.0 and moved.disturbance.torque == (-1.0, 0.0)
    for field, value, culprit in (
        ("notc", True, "Scenario.notc must be a NOTCConfig"),
        ("notc", {"rate": 0.1}, "Scenario.notc: bad table"),
        ("disturbance", {"time": 3.0}, "lacks the entry 'time_s'"),
        ("friction", 1.0, "Scenario.friction must be a FrictionSpec"),
        ("true_motors", {"R": 1.0}, "Scenario.true_motors must be a list"),
        ("torques", [{"type": "ramp"}], "unknown type 'ramp'"),
    ):
        with pytest.raises(ConfigError) as err:
            sc.with_(**{field: value})
        assert culprit in str(err.value) and "\n" not in str(err.value)


def test_aliases_are_the_catalogue_with_a_controller():
    spec = ExperimentSpec(scenario="notc-disturbed")
    assert (spec.scenario, spec.controller, spec.name) == ("paper", "notc", "notc-disturbed")
    spec = ExperimentSpec(scenario="ct", robot="ur5")
    assert (spec.scenario, spec.controller, spec.name) == (None, "ct", None)
    a = scenario("ct-disturbed").to_dict()
    b = scenario("paper", controller="ct").to_dict()
    assert a | {"name": ""} == b | {"name": ""}  # the same spec: the same record
    with pytest.raises(ConfigError, match="given twice"):
        ExperimentSpec(duration=2.0, overrides={"duration": 3.0})
    with pytest.raises(ConfigError, match="valid presets"):
        ExperimentSpec(drive="ideal")


@pytest.mark.slow
def test_a_users_3_joint_urdf_gets_sized_actuators_and_damping(tmp_path):
    """A URDF without transmissions: a catalogue motor and a gear per joint; Kd > 0 on every
    joint, or the set-up names the joints back-EMF already damps."""
    from urdf_helpers import write_arm

    from notc_pin.scenarios.resolve import resolve_setup

    arm = write_arm(tmp_path)
    setup, _ = resolve_setup(ExperimentSpec(robot=str(arm)))
    rows = setup.sizing.rows
    assert len(rows) == 3 and all(10 <= r.gear <= 200 for r in rows)
    notes = " ".join(setup.design["gain_notes"])
    for j in setup.joints:
        assert j.kd > 0 or f"'{j.name}'" in notes
    lines = "\n".join(setup.lines())
    assert "actuators (motor catalogue, sizing table)" in lines
    assert setup.to_dict()["rated_voltage_V"] == list(setup.sizing.rated_voltages)


@pytest.mark.slow
def test_continuous_joints_are_checked_and_only_the_controllers_that_need_nq_nv_refused():
    sc = scenario("paper", robot="kinova", duration=0.3, **{"disturbance.time": 0.15})
    check = sc.setup["check"]
    assert check["skipped"] == ["ctc", "slotine-li"] and set(check["radius"]) == {
        "ct",
        "notc",
        "pid",
        "notc-id",
    }
    assert nc.run(sc).status == "ok"
    with pytest.raises(ConfigError, match="'slotine-li' needs nq == nv"):
        scenario("paper", robot="kinova", controller="slotine-li", duration=0.3)


@pytest.mark.slow
def test_compare_runs_what_run_runs_on_an_arm_with_continuous_joints(tmp_path, capsys):
    """kinova (3 continuous joints): compare takes ct, notc and pid, leaves the 'fast' sines
    out of 'all' (and says why), and refuses a controller that needs nq == nv by name."""
    argv = ["compare", "--robot", "kinova", "--controllers", "ct,notc,pid", "--duration", "0.3"]
    argv += ["--set", "disturbance=false", "--set", "payload=false", "--no-plots"]
    assert main([*argv, "--out", str(tmp_path)]) == 0
    out = capsys.readouterr()
    rows = (tmp_path / "compare.csv").read_text().splitlines()[1:]
    assert len(rows) == 5 * 3 and not any(r.startswith(("fast,", "noise,")) for r in rows)
    assert "scenario 'fast' left out of 'all'" in out.err
    assert "scenario 'noise' left out of 'all'" in out.err
    with pytest.raises(ConfigError, match="needs an arm without continuous joints"):
        scenario("noise", robot="kinova", duration=0.3)
    with pytest.raises(ConfigError, match="need an arm without continuous joints"):
        scenario("fast", robot="kinova", duration=0.3)
    assert main([*argv[:4], "ctc", "--out", str(tmp_path / "x")]) == 2
    assert "'ctc' needs nq == nv" in capsys.readouterr().err


@pytest.mark.slow
def test_pool_workers_load_the_sweeps_plugins(tmp_path):
    """A sweep naming a plugin in [sweep]: its processes (which import nothing of the parent's
    registrations) load the file themselves and run its set-up and controller."""
    plugin = _plugin(tmp_path, "pool-paper")
    sweep = tmp_path / "s.toml"
    sweep.write_text(
        f'[sweep]\nscenario = "structured"\nsetup = "pool-paper"\n'
        f'controller = "pool-paper-p"\nduration = 0.2\nplugins = ["{plugin.name}"]\n'
        '[grid]\n"kp.1" = [1.0, 2.0]\n'
    )
    argv = ["sweep", str(sweep), "--out", str(tmp_path / "o"), "--engine", "pool"]
    assert main([*argv, "--workers", "2", "--no-progress"]) == 0
    rows = (tmp_path / "o" / "results.csv").read_text().splitlines()
    assert len(rows) == 3 and all(",ok," in r for r in rows[1:])


def test_a_controller_that_needs_nq_nv_is_refused_before_any_set_up_design(monkeypatch):
    """On an arm with continuous joints, ctc is refused from the robot's model alone: no set-up
    is designed first (run and compare alike)."""
    import notc_pin.scenarios.resolve as resolve_mod
    from notc_pin.apps.compare import compare

    def no_design(*args, **kwargs):
        raise AssertionError("a set-up was designed before the refusal")

    monkeypatch.setattr(resolve_mod, "_setup_cached", no_design)
    with pytest.raises(ConfigError, match=r"'ctc' needs nq == nv") as info:
        resolve(ExperimentSpec(robot="kinova", scenario="paper", controller="ctc"))
    assert "nq 9, nv 6" in str(info.value)
    with pytest.raises(ConfigError, match=r"controller 'slotine-li': .* needs nq == nv"):
        compare("kinova", ["paper"], ["ct", "slotine-li"], out="unused", plots=False)
