"""`compare --engine batch|pool|serial`: one table whatever the engine (its wall-clock columns
aside), rows written as batches finish, and an interrupted comparison that resumes."""

from __future__ import annotations

import csv
import io
import json

import pytest
from plugin_helpers import write_plugin

import notc_pin.apps.compare as cmp
from notc_pin.apps.cli import main
from notc_pin.apps.compare import ROWS_FILE, TRACES_DIR, WALL_COLUMNS, compare
from notc_pin.errors import ConfigError
from notc_pin.sim import locks

# short rows: the step (and so every event) at 1 s of 1.5 s runs
SHORT = {"duration": 1.5, "overrides": {"disturbance.time": 1.0}}


def _blank(csv_bytes: bytes) -> str:
    """compare.csv with its wall-clock columns emptied."""
    rows = list(csv.reader(io.StringIO(csv_bytes.decode("utf-8"))))
    cols = [rows[0].index(c) for c in WALL_COLUMNS]
    for row in rows[1:]:
        for c in cols:
            row[c] = ""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(rows)
    return buf.getvalue()


def _md_without_step(md: str) -> str:
    """compare.md with its step column (a wall-clock time) emptied."""
    lines = []
    for line in md.splitlines():
        cells = line.split(" | ")
        if line.startswith("| ") and len(cells) > 3:
            cells[-1] = "" if not cells[-1].startswith("---") else cells[-1]
        lines.append(" | ".join(cells))
    return "\n".join(lines)


def _same_table(a, b) -> None:
    assert _blank((a / "compare.csv").read_bytes()) == _blank((b / "compare.csv").read_bytes())
    md_a, md_b = (a / "compare.md").read_text(), (b / "compare.md").read_text()
    assert _md_without_step(md_a) == _md_without_step(md_b)


@pytest.mark.parametrize(
    "robot, drive, scenarios, controllers",
    [
        # fast: a reference alone; payload: a model of its own in the batch. (n-DOF arms under
        # the drive preset in a batch: tests/sim/test_loop_batch.py, equal to the runs alone)
        ("paper", None, "paper,noise,friction,payload,fast", "ct,notc,pid"),
    ],
)
def test_batch_and_serial_engines_write_the_same_table(
    robot, drive, scenarios, controllers, tmp_path
):
    """The batch engine (two processes) groups rows into batches (per-run step loads, noise
    and friction in one batch); every cell but the wall-clock ones is the serial path's, byte
    for byte."""
    kw = dict(robot=robot, drive=drive, scenarios=[scenarios], controllers=[controllers])
    kw |= SHORT | {"plots": False}
    said: list[str] = []
    rows_b = compare(out=tmp_path / "b", engine="batch", jobs=2, log=said.append, **kw)
    rows_s = compare(out=tmp_path / "s", engine="serial", **kw)
    assert [r["status"] for r in rows_s] == ["ok"] * len(rows_s)
    _same_table(tmp_path / "b", tmp_path / "s")
    strip = [{k: v for k, v in r.items() if k not in WALL_COLUMNS} for r in rows_s]
    assert strip == [{k: v for k, v in r.items() if k not in WALL_COLUMNS} for r in rows_b]
    head, tail = said[0], said[-1]
    assert "on 2 worker processes" in head and "batch" in head
    # ct runs in batches (IndependentJointCT stacks); the rest may go one by one
    assert " batches (" in tail and "ct" in tail.split(" batches (")[1]
    assert all(r["wall_s"] > 0 and r["step_us"] > 0 for r in rows_b)


def test_the_command_line_engines_agree_and_pool_with_them(tmp_path):
    argv = ["compare", "--robot", "paper", "--scenarios", "paper,noise", "--controllers", "ct,pid"]
    argv += ["--duration", "1.5", "--set", "disturbance.time=1.0", "--no-plots", "--quiet"]
    for engine in ("batch", "pool", "serial"):
        jobs = [] if engine == "serial" else ["--jobs", "2"]
        assert main([*argv, "--engine", engine, *jobs, "--out", str(tmp_path / engine)]) == 0
    _same_table(tmp_path / "batch", tmp_path / "serial")
    _same_table(tmp_path / "pool", tmp_path / "serial")


def test_engine_options_are_checked(tmp_path):
    with pytest.raises(ConfigError, match="--engine serial runs one row after the other"):
        compare(out=tmp_path, engine="serial", jobs=2)
    with pytest.raises(ConfigError, match="--engine must be one of"):
        compare(out=tmp_path, engine="dask")
    with pytest.raises(ConfigError, match="--jobs must be an integer >= 1"):
        compare(out=tmp_path, jobs=0)
    assert not any(tmp_path.iterdir())  # refused before anything is written


class _Stop(KeyboardInterrupt):
    pass


def test_an_interrupted_comparison_keeps_its_rows_and_resumes(tmp_path, monkeypatch):
    """Ctrl-C after the first batch: its rows are in compare.rows.jsonl and compare.csv (and
    their plot traces kept); the same comparison again runs only the missing rows and ends
    with the table, plots and saved runs of an uninterrupted one; a third time runs nothing."""
    kw = dict(robot="paper", scenarios=["paper,noise"], controllers=["ct,pid"], jobs=1)
    kw |= SHORT | {"save_runs": True}
    whole = compare(out=tmp_path / "whole", plots=False, **kw)
    ran: list[list[str]] = []
    task = cmp._batch_task

    def stop_second(work):
        if ran:
            raise _Stop
        ran.append([sc.name for _, sc, _ in work[0]])
        return task(work)

    out = tmp_path / "cut"
    monkeypatch.setattr(cmp, "_batch_task", stop_second)
    with pytest.raises(_Stop):
        compare(out=out, **kw)
    first = ran[0]
    assert len(first) == 2  # a batch of one controller over paper and noise
    logged = [json.loads(line)["name"] for line in (out / ROWS_FILE).read_text().splitlines()]
    assert logged == first
    table = list(csv.DictReader((out / "compare.csv").open()))
    assert [f"{r['scenario']}-{r['controller']}" for r in table] == sorted(
        first, key=[f"{r['scenario']}-{r['controller']}" for r in whole].index
    )
    assert sorted(p.stem for p in (out / TRACES_DIR).iterdir()) == sorted(first)
    assert not list(out.glob("*.png"))

    names: list[str] = []

    def count(work):
        names.extend(sc.name for _, sc, _ in work[0])
        return task(work)

    monkeypatch.setattr(cmp, "_batch_task", count)
    rows = compare(out=out, **kw)
    assert sorted(names) == sorted(
        set(r["scenario"] + "-" + r["controller"] for r in whole) - set(first)
    )
    assert _blank((out / "compare.csv").read_bytes()) == _blank(
        (tmp_path / "whole" / "compare.csv").read_bytes()
    )
    assert [r["status"] for r in rows] == ["ok"] * 4
    assert sorted(p.name for p in out.glob("*.png")) == ["noise.png", "paper.png"]
    assert not (out / TRACES_DIR).exists()  # every plot written: the traces are gone
    for r in whole:
        stem = f"{r['scenario']}-{r['controller']}"
        for ext in (".csv", ".json"):
            assert (out / "runs" / f"{stem}{ext}").is_file()
    last = [n for n in names if n not in first][-1]  # a row of the resumed comparison
    assert (out / "runs" / f"{last}.csv").read_bytes() == (
        tmp_path / "whole" / "runs" / f"{last}.csv"
    ).read_bytes()
    # the same comparison again: nothing to run, the very same table (wall-clock cells too)
    done = (out / "compare.csv").read_bytes()
    names.clear()
    compare(out=out, **kw)
    assert names == [] and (out / "compare.csv").read_bytes() == done


def test_overwrite_runs_the_same_comparison_again_and_a_held_folder_is_refused(
    tmp_path, monkeypatch
):
    kw = dict(robot="paper", scenarios=["paper"], controllers=["ct"], jobs=1, plots=False)
    kw |= SHORT
    compare(out=tmp_path, **kw)
    names: list[str] = []
    task = cmp._batch_task

    def count(work):
        names.extend(sc.name for _, sc, _ in work[0])
        return task(work)

    monkeypatch.setattr(cmp, "_batch_task", count)
    compare(out=tmp_path, **kw)
    assert names == []  # resumed: nothing missing
    compare(out=tmp_path, overwrite=True, **kw)
    assert names == ["paper-ct"]
    assert len((tmp_path / ROWS_FILE).read_text().splitlines()) == 1
    monkeypatch.setattr(locks, "WAIT_S", 0.2)
    with locks.locked(tmp_path, "another comparison", folder=True):
        with pytest.raises(ConfigError, match="being written by another notc-pin process"):
            compare(out=tmp_path, **kw)


def test_worker_processes_load_the_plugins_and_rows_without_a_batched_form_run_alone(tmp_path):
    """A plugin's controller (no batched form) in a comparison on two processes: the workers
    load the plugin file themselves; its rows run one by one, ct's in a batch."""
    plugin = write_plugin(tmp_path, "cmp-engines")
    argv = ["--plugin", str(plugin), "compare", "--robot", "paper", "--scenarios", "paper,noise"]
    argv += ["--controllers", "cmp-engines-p,ct", "--duration", "1.5", "--set"]
    argv += ["disturbance.time=1.0", "--no-plots", "--quiet"]
    assert main([*argv, "--jobs", "2", "--out", str(tmp_path / "b")]) == 0
    assert main([*argv, "--engine", "serial", "--out", str(tmp_path / "s")]) == 0
    _same_table(tmp_path / "b", tmp_path / "s")
    table = list(csv.DictReader((tmp_path / "b" / "compare.csv").open()))
    assert [r["controller"] for r in table] == ["cmp-engines-p", "ct"] * 2
