"""Result files: byte-identical reruns, atomic writes, clear errors on truncated or edited files."""

import json

import numpy as np
import pytest

from notc_pin.analysis.metrics import Windows
from notc_pin.apps.runner import run
from notc_pin.errors import ConfigError
from notc_pin.scenarios.catalogue import paper_scenario
from notc_pin.sim import Result

SHORT = dict(duration=1.0, windows=Windows((0.5, 0.6), (0.6, 0.7), (0.9, 1.0)))


@pytest.fixture(scope="module")
def short_result():
    return run(paper_scenario("notc-disturbed").with_(**SHORT))


def test_same_seed_gives_byte_identical_csv(tmp_path, short_result):
    again = run(paper_scenario("notc-disturbed").with_(**SHORT))
    a, _ = short_result.save(tmp_path / "a", "run")
    b, _ = again.save(tmp_path / "b", "run")
    assert a.read_bytes() == b.read_bytes()


def test_other_seed_changes_the_run(short_result):
    sc = paper_scenario("notc-disturbed")
    other = run(sc.with_(notc=sc.notc.__class__(seed=1), **SHORT))
    assert not np.array_equal(other["v_nn"], short_result["v_nn"])


def test_save_leaves_no_temporary_files(tmp_path, short_result):
    short_result.save(tmp_path, "run")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv", "run.json"]


def test_truncated_csv_is_refused(tmp_path, short_result):
    csv_path, _ = short_result.save(tmp_path, "run")
    lines = csv_path.read_text().splitlines(keepends=True)
    csv_path.write_text("".join(lines[: len(lines) // 2]))
    with pytest.raises(ConfigError, match="truncated"):
        Result.load(csv_path)


def test_half_written_row_is_refused(tmp_path, short_result):
    csv_path, _ = short_result.save(tmp_path, "run")
    text = csv_path.read_text()
    csv_path.write_text(text[: len(text) - 40])
    with pytest.raises(ConfigError, match=str(csv_path.name)):
        Result.load(csv_path)


def test_edited_header_is_refused(tmp_path, short_result):
    csv_path, _ = short_result.save(tmp_path, "run")
    text = csv_path.read_text().replace("em1,", "xx1,", 1)
    csv_path.write_text(text)
    with pytest.raises(ConfigError, match="em1"):
        Result.load(csv_path)


def test_corrupt_json_is_refused(tmp_path, short_result):
    _, json_path = short_result.save(tmp_path, "run")
    json_path.write_text("{not json")
    with pytest.raises(ConfigError, match="not valid JSON"):
        Result.load(json_path)


def test_missing_json_is_refused(tmp_path, short_result):
    csv_path, json_path = short_result.save(tmp_path, "run")
    json_path.unlink()
    with pytest.raises(ConfigError, match="not found"):
        Result.load(csv_path)


def test_round_trip_keeps_metrics_and_config(tmp_path, short_result):
    csv_path, json_path = short_result.save(tmp_path, "run")
    back = Result.load(csv_path)
    assert back.metrics == json.loads(json.dumps(short_result.meta()["metrics"]))
    assert back.metrics["em_maxabs_run_rad"] == short_result.metrics["em_maxabs_run_rad"]
    assert back.config["scenario"]["name"] == "notc-disturbed"
    for name, arr in short_result.signals.items():
        np.testing.assert_array_equal(back[name], arr)
