"""Where the viewer finds a result's robot: catalogue name, absolute path, the result's folder, the
working directory, the run-time ``urdf_resolved`` path, and the ``--robot`` override.

Each case makes the file that must win distinguishable from the others: the losers are either
absent or not XML at all (so picking one fails loudly), and the winner's ``urdf_path`` is checked.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from notc_pin.apps.cli import main
from notc_pin.errors import ConfigError
from notc_pin.models import (
    PAPER_LINKS_NOMINAL,
    PAPER_LINKS_TRUE,
    PAPER_URDF,
    erd_robot_names,
    paper_perturbation,
)
from notc_pin.sim import Result
from notc_pin.viewer import end_effector_path, find_robot, view_command, viewer_robot
from notc_pin.viewer.robot import open_result

JOINTS = ("shoulder", "elbow")
GARBAGE = "this is not a URDF\n"


def _result(urdf: str, perturbation: dict | None = None, **extra) -> Result:
    """A 0.2 s run at rest (q = q_des = 0) whose config names ``urdf``."""
    t = np.linspace(0.0, 0.2, 11)
    z = np.zeros((t.size, 2))
    robot = {"urdf": urdf, "perturbation": perturbation or {}} | extra
    return Result(t, {"q": z, "q_des": z}, JOINTS, config={"scenario": {"robot": robot}})


def _tip_x(vr) -> float:
    """x [m] of the end effector at q = 0 (the stretched arm lies along +x)."""
    return float(end_effector_path(vr, np.zeros((1, 2)))[0, 0])


def test_result_moved_with_its_urdf_beside_it(tmp_path, monkeypatch):
    """A relative URDF path is read beside the result, wherever the result was moved, before cwd."""
    made = tmp_path / "made"
    made.mkdir()
    shutil.copy(PAPER_URDF, made / "arm.urdf")
    _result("arm.urdf").save(made, "run")
    moved = tmp_path / "elsewhere" / "moved"
    shutil.move(made, moved)
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    (cwd / "arm.urdf").write_text(GARBAGE)  # relative to cwd: tried after the result's folder
    monkeypatch.chdir(cwd)
    res, folder = open_result(moved / "run.csv")
    assert folder == moved
    robot = find_robot("arm.urdf", folder)
    assert robot.urdf_path == moved / "arm.urdf"
    # nominal tip: a1 + a2 of Table I's inaccurate arm, since the config has no perturbation
    a = sum(length for length, _ in PAPER_LINKS_NOMINAL.values())
    assert _tip_x(viewer_robot(res, result_dir=folder)) == pytest.approx(a, abs=1e-12)
    # without the copy beside the result, cwd is next (and here holds no URDF)
    (moved / "arm.urdf").unlink()
    with pytest.raises(ConfigError, match="not well-formed"):
        find_robot("arm.urdf", folder)


def test_absolute_path_gone_then_file_of_that_name_beside_the_result(tmp_path):
    here = tmp_path / "results"
    here.mkdir()
    shutil.copy(PAPER_URDF, here / "arm.urdf")
    gone = tmp_path / "gone" / "arm.urdf"
    assert find_robot(str(gone), here).urdf_path == here / "arm.urdf"
    # an absolute path that exists is taken first
    other = tmp_path / "other.urdf"
    shutil.copy(PAPER_URDF, other)
    assert find_robot(str(other), here).urdf_path == other


def test_urdf_resolved_is_the_last_resort_and_errors_name_every_place(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    results = tmp_path / "results"
    results.mkdir()
    runtime = tmp_path / "runtime" / "arm.urdf"
    runtime.parent.mkdir()
    shutil.copy(PAPER_URDF, runtime)
    robot = find_robot("rel/arm.urdf", results, urdf_resolved=str(runtime))
    assert robot.urdf_path == runtime
    with pytest.raises(ConfigError) as err:
        find_robot("rel/arm.urdf", results, urdf_resolved=str(tmp_path / "nowhere.urdf"))
    msg = str(err.value)
    for place in (results / "rel/arm.urdf", tmp_path / "rel/arm.urdf", tmp_path / "nowhere.urdf"):
        assert str(place) in msg
    assert "paper" in msg and "--robot" in msg
    # through a saved result: urdf_resolved is read from the JSON, a missing one is accepted
    _result("rel/arm.urdf", urdf_resolved=str(runtime)).save(results, "run")
    res, folder = open_result(results / "run.csv")
    assert viewer_robot(res, result_dir=folder).name == "planar_2dof"
    _result("rel/arm.urdf").save(results, "bare")
    res, folder = open_result(results / "bare.csv")
    with pytest.raises(ConfigError, match="looked at"):
        viewer_robot(res, result_dir=folder)


def test_catalogue_name_wins_over_a_file_of_that_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "paper").write_text(GARBAGE)
    res = _result("paper", paper_perturbation().to_dict())
    vr = viewer_robot(res)
    # the true arm: a1 + a2 of Table I's accurate values, from the perturbation in the config
    a_true = sum(length for length, _ in PAPER_LINKS_TRUE.values())
    assert _tip_x(vr) == pytest.approx(a_true, abs=1e-12)
    assert find_robot("paper").urdf_path == PAPER_URDF


def test_example_robot_data_name():
    try:
        names = erd_robot_names()
    except ConfigError as exc:
        pytest.skip(f"example-robot-data unavailable: {exc}")
    if "double_pendulum" not in names:
        pytest.skip("example-robot-data ships no double_pendulum")
    robot = find_robot("double_pendulum")
    assert robot.name == "double_pendulum" and robot.visual_model.ngeoms > 0
    assert "example-robot-data" in str(robot.urdf_path)


@pytest.mark.slow
def test_override_replaces_the_robot_the_result_names(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "broken.urdf").write_text(GARBAGE)
    _result("broken.urdf", paper_perturbation().to_dict()).save(tmp_path, "run")
    res, folder = open_result(tmp_path / "run.csv")
    with pytest.raises(ConfigError, match="not well-formed"):
        viewer_robot(res, result_dir=folder)
    a_true = sum(length for length, _ in PAPER_LINKS_TRUE.values())
    # a catalogue name, and a path relative to cwd; the config's perturbation still applies
    assert _tip_x(viewer_robot(res, robot="paper", result_dir=folder)) == pytest.approx(a_true)
    shutil.copy(PAPER_URDF, tmp_path / "mine.urdf")
    vr = viewer_robot(res, robot="mine.urdf", result_dir=folder)
    assert _tip_x(vr) == pytest.approx(a_true, abs=1e-12)
    with pytest.raises(ConfigError, match="the robot override"):
        viewer_robot(res, robot="no_such.urdf")
    # the command and the CLI option
    out = tmp_path / "run.html"
    assert view_command(str(tmp_path / "run.csv"), str(out), 1.0, 10.0, robot="paper") == 0
    assert out.stat().st_size > 0
    out.unlink()
    argv = ["view", str(tmp_path / "run.csv"), "--html", str(out), "--fps", "10"]
    assert main([*argv, "--robot", str(tmp_path / "mine.urdf")]) == 0
    assert out.is_file()
    assert main(argv) != 0  # without the override, the broken URDF is read and refused


def test_nothing_named(tmp_path):
    with pytest.raises(ConfigError, match="names no robot"):
        viewer_robot(_result(""))
