"""`notc-pin rerun` rebuilds a run from its JSON and reproduces its CSV byte for byte."""

import pytest

from notc_pin.apps.cli import main
from notc_pin.sim import Result


def _run(argv):
    assert main(argv) == 0


@pytest.mark.slow
def test_rerun_paper_notc_is_byte_identical(tmp_path):
    _run(["run", "notc-disturbed", "--out", str(tmp_path / "a"), "--quiet"])
    _run(["rerun", str(tmp_path / "a" / "notc-disturbed.json"), "--out", str(tmp_path / "b")])
    a = (tmp_path / "a" / "notc-disturbed.csv").read_bytes()
    assert a == (tmp_path / "b" / "notc-disturbed.csv").read_bytes()


@pytest.mark.slow
def test_rerun_ur5_with_overrides_is_byte_identical(tmp_path):
    _run(
        [
            "run",
            "notc",
            "--robot",
            "ur5",
            "--duration",
            "1.5",
            "--set",
            "payload.time=1.0",
            "--set",
            "notc.seed=3",
            "--out",
            str(tmp_path / "a"),
            "--quiet",
        ]
    )
    (csv,) = (tmp_path / "a").glob("*.csv")
    _run(["rerun", str(csv), "--out", str(tmp_path / "b"), "--quiet"])
    assert csv.read_bytes() == (tmp_path / "b" / csv.name).read_bytes()


def test_rerun_refuses_a_file_without_a_scenario(tmp_path, capsys):
    p = tmp_path / "x.json"
    p.write_text('{"config": {}}')
    assert main(["rerun", str(p), "--out", str(tmp_path)]) == 2
    assert "records no scenario" in capsys.readouterr().err


def test_run_set_changes_the_controller_parameters(tmp_path):
    import json

    _run(
        [
            "run",
            "ct-disturbed",
            "--duration",
            "0.5",
            "--no-disturbance",
            "--set",
            "controller=pid",
            "--set",
            "controller.omega_i=50",
            "--out",
            str(tmp_path),
            "--name",
            "pid.run",
            "--quiet",
        ]
    )
    meta = json.loads((tmp_path / "pid.run.json").read_text())
    assert meta["config"]["scenario"]["controller"] == "pid"
    assert meta["config"]["scenario"]["controller_params"] == {"omega_i": 50}
    assert meta["config"]["controller"]["omega_i_per_s"] == 50


def test_run_set_unknown_key_is_one_line(capsys):
    assert main(["run", "ct-disturbed", "--set", "colour=red", "--out", "x"]) == 2
    err = capsys.readouterr().err
    assert "unknown key 'colour'" in err and len(err.strip().splitlines()) == 1


def test_rerun_of_a_run_with_a_window_left_out_and_a_dotted_stem(tmp_path):
    """No step, 0.3 s: no move before mid-run, so no ramp window; rerun rebuilds it and the
    result's stem keeps its dots."""
    argv = ["run", "ct-disturbed", "--duration", "0.3", "--no-disturbance", "--quiet"]
    _run([*argv, "--out", str(tmp_path / "a"), "--name", "ct.short"])
    json_path = tmp_path / "a" / "ct.short.json"
    assert Result.load(json_path).config["scenario"]["windows_s"]["ramp"] is None
    _run(["rerun", str(json_path), "--out", str(tmp_path / "b"), "--quiet"])
    again = tmp_path / "b" / "ct.short.csv"
    assert again.read_bytes() == (tmp_path / "a" / "ct.short.csv").read_bytes()
