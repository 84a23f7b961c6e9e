"""The robot catalogue: ``load_robot("paper")`` is the packaged URDF, found from any directory."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import notc_pin
from notc_pin.errors import RobotModelError
from notc_pin.models import PAPER_LINKS_NOMINAL, PAPER_NAME, PAPER_URDF, load_robot


def test_paper_name_loads_the_packaged_urdf_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / PAPER_NAME).write_text("not a URDF\n")  # a file of that name does not win
    robot = load_robot(PAPER_NAME)
    assert robot.urdf_path == PAPER_URDF
    # the file ships inside the package, not in a source checkout's folder
    assert PAPER_URDF.is_relative_to(Path(notc_pin.__file__).parent)
    # Table I (inaccurate): link masses, and the elbow a1 = 0.25 m from the shoulder along +x
    m = robot.model
    (a1, m1), (_, m2) = PAPER_LINKS_NOMINAL["link1"], PAPER_LINKS_NOMINAL["link2"]
    assert [m.inertias[j].mass for j in (1, 2)] == [m1, m2]
    np.testing.assert_array_equal(m.jointPlacements[2].translation, [a1, 0.0, 0.0])
    assert robot.joint_names == ("shoulder", "elbow")
    assert robot.visual_model is not None and robot.visual_model.ngeoms == 3
    assert load_robot(PAPER_NAME, with_visuals=False).visual_model is None


def test_unknown_name_lists_the_catalogue():
    with pytest.raises(RobotModelError, match="known names: paper, asr_twodof"):
        load_robot("no_such_robot")
