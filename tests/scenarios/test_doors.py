"""One experiment, one answer: every door (Python, a scenario TOML, ``run``, ``compare``, a
one-point ``sweep``) builds the same spec, and the one resolver turns it into the same run: the
resolved records and the CSVs agree byte for byte (the display name and wall-clock fields
aside)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from urdf_helpers import write_arm

import notc_pin as nc
from notc_pin.apps.cli import main

ARM_ROBOT = "@arm"  # replaced by the written URDF's path

CORPUS = [
    # robot, scenario, controller, drive, duration [s], overrides
    ("paper", "paper", "ct", None, 6.0, {}),
    ("paper", "paper", "notc", None, 6.0, {}),
    ("paper", "paper", "notc", "realistic", 3.0, {"disturbance.time": 1.5}),
    ("paper", "structured", "pid", None, 2.0, {}),
    ("paper", "paper", "ct", None, 3.0, {"disturbance.time": 1.5}),
    (
        "paper",
        "noise",
        "notc",
        None,
        2.0,
        {"disturbance.time": 1.0, "notc.learning_rate": 0.02, "notc.seed": 3},
    ),
    ("paper", "fast", "slotine-li", None, 2.0, {"controller.gamma": 20.0}),
    ("ur5", "paper", "ct", None, 2.0, {"disturbance.time": 1.0}),
    ("ur5", "ndof", "notc", None, 2.0, {"payload.time": 1.0, "notc.learning_rate": 0.002}),
    ("ur5", "fast", "pid", None, 1.5, {}),  # (a URDF arm under the preset: @arm below)
    ("double_pendulum", "structured", "ct", None, 1.5, {"friction": False}),
    (ARM_ROBOT, "paper", "ct", None, 2.0, {"disturbance.time": 1.0}),
    (ARM_ROBOT, "paper", "notc", "realistic", 2.0, {"disturbance.time": 1.0}),
]


def _toml(value) -> str:
    return json.dumps(value)  # numbers, booleans, strings and arrays: the same in TOML


def _record(json_path: Path) -> tuple[dict, dict]:
    meta = json.loads(json_path.read_text())
    scenario = dict(meta["config"]["scenario"])
    scenario.pop("name")
    return scenario, meta["metrics"]


def _doors(tmp: Path, robot, scen, ctl, drive, duration, over) -> dict[str, Path]:
    """Run the spec through every door; the stem of each door's result."""
    out = {}
    # Python
    sc = nc.scenario(scen, robot=robot, controller=ctl, drive=drive, duration=duration, **over)
    res = nc.run(sc)
    res.save(tmp / "py", "run")
    out["python"] = tmp / "py" / "run"
    # run
    args = ["run", scen, "--robot", robot, "--set", f"controller={ctl}"]
    args += ["--duration", str(duration), "--out", str(tmp / "cli"), "--name", "run", "--quiet"]
    args += [] if drive is None else ["--drive", drive]
    for k, v in over.items():
        args += ["--set", f"{k}={_toml(v)}"]
    assert main(args) in (0, 1)
    out["run"] = tmp / "cli" / "run"
    # a scenario TOML
    lines = [
        f"robot = {_toml(robot)}",
        f"scenario = {_toml(scen)}",
        f"controller = {_toml(ctl)}",
        f"duration = {duration}",
    ]
    lines += [] if drive is None else [f"drive = {_toml(drive)}"]
    lines += ["[set]", *(f'"{k}" = {_toml(v)}' for k, v in over.items())]
    toml = tmp / "exp.toml"
    toml.write_text("\n".join(lines) + "\n")
    assert main(["run", str(toml), "--out", str(tmp / "toml"), "--name", "run", "--quiet"]) in (
        0,
        1,
    )
    out["toml"] = tmp / "toml" / "run"
    # compare, one row
    args = ["compare", "--robot", robot, "--scenarios", scen, "--controllers", ctl]
    args += ["--duration", str(duration), "--out", str(tmp / "cmp"), "--save-runs"]
    args += ["--no-plots", "--quiet", "--allow-diverged"]
    args += [] if drive is None else ["--drive", drive]
    for k, v in over.items():
        args += ["--set", f"{k}={_toml(v)}"]
    assert main(args) == 0
    out["compare"] = tmp / "cmp" / "runs" / f"{scen}-{ctl}"
    # a one-point sweep
    head = [
        "[sweep]",
        f"robot = {_toml(robot)}",
        f"scenario = {_toml(scen)}",
        f"controller = {_toml(ctl)}",
        f"duration = {duration}",
    ]
    head += [] if drive is None else [f"drive = {_toml(drive)}"]
    head += ["[set]", *(f'"{k}" = {_toml(v)}' for k, v in over.items())]
    sweep = tmp / "sweep.toml"
    sweep.write_text("\n".join(head) + "\n")
    args = ["sweep", str(sweep), "--out", str(tmp / "sw"), "--save-runs", "--workers", "1"]
    assert main([*args, "--no-progress", "--allow-diverged"]) == 0
    out["sweep"] = tmp / "sw" / "runs" / "g0000-d00000"
    return out


@pytest.mark.slow
@pytest.mark.parametrize(
    "case", range(len(CORPUS)), ids=lambda k: "-".join(str(x) for x in CORPUS[k][:4])
)
def test_every_door_gives_the_same_record_and_csv(tmp_path, case):
    robot, scen, ctl, drive, duration, over = CORPUS[case]
    if robot == ARM_ROBOT:
        robot = str(write_arm(tmp_path))
    stems = _doors(tmp_path, robot, scen, ctl, drive, duration, over)
    ref_csv = stems["python"].with_suffix(".csv").read_bytes()
    ref_record, ref_metrics = _record(stems["python"].with_suffix(".json"))
    assert ref_record["setup"]["spec"]["controller"] == ctl
    assert ref_record["duration_s"] == duration
    for door, stem in stems.items():
        record, metrics = _record(Path(f"{stem}.json"))
        assert record == ref_record, door
        assert metrics == ref_metrics, door
        assert Path(f"{stem}.csv").read_bytes() == ref_csv, door
    # the record is the run: rebuilt from it, the scenario is the resolved one
    again = nc.Scenario.from_dict(ref_record | {"name": "x"}).to_dict()
    again = json.loads(json.dumps(again))
    again["robot"]["urdf_resolved"] = ref_record["robot"]["urdf_resolved"]
    assert again == ref_record | {"name": "x"}
