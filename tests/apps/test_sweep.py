"""Sweeps: parameters map onto scenarios, every engine gives the same table, resume, failures."""

import json
from pathlib import Path

import pytest

from notc_pin.apps.cli import main
from notc_pin.apps.engines import DaskEngine, InProcess, LocalPool
from notc_pin.apps.sweep import SweepSpec, chunks, read_rows, run_sweep, scenario_for
from notc_pin.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]

# 2 grid points x 4 draws of 0.3 s runs: some draws are bad (negative mass -> failed row), the
# large learning rate diverges, the rest run.
SPEC = """
[sweep]
name = "tiny"
scenario = "notc-disturbed"
seed = 3
draws = 4
[set]
duration = 0.3
disturbance = false
[grid]
notc = [true, false]
[random]
"perturbation.link1.mass_scale" = { normal = [0.5, 0.6] }
"notc.learning_rate" = { choice = [0.045, 50.0] }
"""


@pytest.fixture
def spec(tmp_path):
    p = tmp_path / "tiny.toml"
    p.write_text(SPEC)
    return SweepSpec.load(p)


def _quiet(msg):
    pass


def test_points_are_seeded_and_map_onto_scenarios(spec):
    pts = list(spec.points())
    assert len(pts) == len(spec) == 8
    ids = [p["run_id"] for p in pts]
    assert len(set(ids)) == len(ids)  # every run has its own id, built from its indices
    assert all(p["run_id"] == f"g{p['grid']:04d}-d{p['draw']:05d}" for p in pts)
    again = list(spec.points())
    assert pts == again  # same file, same draws
    # common random numbers: both grid points of a draw see the same perturbation
    by_draw = {}
    for p in pts:
        by_draw.setdefault(p["draw"], []).append(p["params"]["perturbation.link1.mass_scale"])
    assert all(len(set(v)) == 1 for v in by_draw.values())
    ok = next(p for p in pts if p["params"]["perturbation.link1.mass_scale"] > 0)
    sc = scenario_for(ok)
    assert (
        sc.perturbation.as_dict()["link1"].mass_scale
        == ok["params"]["perturbation.link1.mass_scale"]
    )
    assert sc.perturbation.as_dict()["link2"].length_scale == pytest.approx(2.0)  # base kept
    assert (sc.notc is None) == (ok["params"]["notc"] is False)


@pytest.mark.parametrize(
    "text, culprit",
    [
        ("[sweep]\ndraws = 0", "draws"),
        ("[grid]\nnope = [1]", "unknown key 'nope'"),
        ('[random]\n"notc.seed" = { poisson = [1, 2] }', "unknown distribution"),
        ("[grid]\nTs = [0.001]\n[set]\nTs = 0.002", "more than one table"),
        ("[grid]\nh = [0.0003]", "multiple of h"),
        ("[sweep\n", "not valid TOML"),
    ],
)
def test_bad_spec_is_one_config_error(tmp_path, text, culprit):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=culprit):
        SweepSpec.load(p)


@pytest.mark.slow
def test_engines_give_identical_tables(spec, tmp_path):
    with InProcess() as e:
        rows = run_sweep(spec, tmp_path / "a", e, progress=False, log=_quiet)
    status = sorted(r["status"] for r in rows)
    assert {"ok", "failed", "diverged"} <= set(status)
    failed = [r for r in rows if r["status"] == "failed"]
    assert all("mass_scale must be > 0" in r["error"] for r in failed)
    with LocalPool(2) as e:
        run_sweep(spec, tmp_path / "b", e, progress=False, log=_quiet)
    with DaskEngine(local_workers=2) as local:
        with DaskEngine(address=local.address) as e:  # as with --scheduler ADDRESS
            run_sweep(spec, tmp_path / "c", e, progress=False, log=_quiet)
    # batched: compatible runs advance together (the bad draws fail alone, the large learning
    # rates diverge alone inside their batch), in-process, on the pool and on Dask
    with InProcess() as e:
        run_sweep(spec, tmp_path / "d", e, progress=False, log=_quiet, batch_size=3)
    with LocalPool(2) as e:
        run_sweep(spec, tmp_path / "e", e, progress=False, log=_quiet, batch_size=64)
    with DaskEngine(local_workers=2) as e:
        run_sweep(spec, tmp_path / "f", e, progress=False, log=_quiet, batch_size=64)
    ref = (tmp_path / "a" / "results.csv").read_bytes()
    for other in "bcdef":
        assert (tmp_path / other / "results.csv").read_bytes() == ref, other
    header = ref.decode().splitlines()[0].split(",")
    assert header[:8] == [
        "run_id",
        "grid",
        "draw",
        "scenario",
        "controller_label",
        "status",
        "error",
        "same_as",
    ]
    assert "rms_em_rad_1" in header and "rms_em_rad_2" in header
    assert (tmp_path / "a" / "summary.png").stat().st_size > 5000
    pq = pytest.importorskip("pyarrow.parquet")
    t = pq.read_table(tmp_path / "a" / "results.parquet")
    assert t.num_rows == 8


@pytest.mark.slow
def test_resume_skips_finished_runs(spec, tmp_path):
    out = tmp_path / "r"
    with InProcess() as e:
        run_sweep(spec, out, e, limit=3, progress=False, log=_quiet)
    assert len(read_rows(out / "rows.jsonl")) == 3
    with open(out / "rows.jsonl", "a") as f:  # an interrupted write leaves a torn line
        f.write('{"run_id": "g0001-d0')
    msgs = []
    with InProcess() as e:
        run_sweep(spec, out, e, progress=False, log=msgs.append)
    assert "3 already done, 5 to run" in msgs[0]
    assert len({r["run_id"] for r in read_rows(out / "rows.jsonl")}) == 8
    with InProcess() as e:
        run_sweep(spec, tmp_path / "once", e, progress=False, log=_quiet)
    assert (out / "results.csv").read_bytes() == (tmp_path / "once" / "results.csv").read_bytes()


def test_resume_refuses_another_spec(spec, tmp_path):
    with InProcess() as e:
        run_sweep(spec, tmp_path / "x", e, limit=1, progress=False, log=_quiet)
    other = SweepSpec(
        {"sweep": {"seed": 4, "draws": 1}, "set": {"duration": 0.3, "disturbance": False}}
    )
    with pytest.raises(ConfigError, match="different sweep"):
        with InProcess() as e:
            run_sweep(other, tmp_path / "x", e, progress=False, log=_quiet)


@pytest.mark.slow
def test_sweep_cli_and_examples_parse(tmp_path, capsys):
    for p in (ROOT / "examples").glob("sweep_*.toml"):
        assert len(SweepSpec.load(p)) >= 1
    spec_path = tmp_path / "s.toml"
    spec_path.write_text(SPEC)
    argv = [
        "sweep",
        str(spec_path),
        "--out",
        str(tmp_path / "o"),
        "--workers",
        "1",
        "--no-progress",
    ]
    code = main(argv)
    assert code == 1  # the spec has a diverging draw: reported in the summary, exit status 1
    assert "1 diverged and 4 failed of 8 runs" in capsys.readouterr().err
    # resumed, nothing new to run; the failed runs keep the status 1 with --allow-diverged
    assert main([*argv, "--allow-diverged"]) == 1
    rows = [json.loads(x) for x in (tmp_path / "o" / "rows.jsonl").read_text().splitlines()]
    assert len(rows) == 8
    assert main(["sweep", str(tmp_path / "missing.toml"), "--out", "x"]) == 2


@pytest.mark.slow
def test_bench_smoke():
    from notc_pin.apps.bench import bench

    lines = []
    # (the Panda's case is built as the UR5's: one n-DOF arm covers it)
    rows = bench(("paper", "ur5"), repeats=1, duration=0.05, log=lines.append)
    assert [r["status"] for r in rows] == ["ok", "ok"]
    assert [r["nv"] for r in rows] == [2, 6]
    assert all(r["floor_s"] > 0 for r in rows)
    assert any("run / floor" in line for line in lines)


def test_sweep_sets_controller_parameters_and_names_a_bad_one():
    spec = SweepSpec({"set": {"controller": "pid"}, "grid": {"controller.omega_i": [30.0, 60.0]}})
    rates = [dict(scenario_for(p).controller_params)["omega_i"] for p in spec.points()]
    assert sorted(rates) == [30.0, 60.0]
    with pytest.raises(ConfigError, match=r"no parameter 'omega'.*valid keys"):
        SweepSpec({"set": {"controller": "pid"}, "grid": {"controller.omega": [30.0]}})


def test_a_draw_range_that_makes_invalid_models_is_refused_before_any_run():
    data = {
        "sweep": {"scenario": "ct-disturbed"},
        "random": {"perturbation.link1.mass_scale": {"uniform": [-1.0, 0.5]}},
    }
    with pytest.raises(ConfigError, match=r"the value -1\.0 is refused: .*mass_scale must be > 0"):
        SweepSpec(data)
    data["random"] = {"notc.seed": {"integers": [0, 10]}, "Ts": {"choice": [1e-3, -1.0]}}
    with pytest.raises(ConfigError, match=r"'Ts' .* the value -1\.0 is refused"):
        SweepSpec(data)
    data["random"] = {"perturbation.link1.mass_scale": {"uniform": [1.2, 1.0]}}
    with pytest.raises(ConfigError, match="needs lo < hi"):
        SweepSpec(data)


@pytest.mark.slow
def test_repeated_grid_points_run_once_and_are_mapped(tmp_path, capsys):
    """CT ignores the learning rate: of the 4 grid points 3 scenarios differ; the repeat copies
    its run's row and says which (same_as); the failed run makes the exit status 1."""
    spec_path = tmp_path / "dup.toml"
    spec_path.write_text(
        '[sweep]\nscenario = "ct-disturbed"\n[set]\nduration = 0.2\ndisturbance = false\n'
        '[grid]\nnotc = [true, false]\n"notc.learning_rate" = [0.02, 0.045]\n'
    )
    spec = SweepSpec.load(spec_path)
    pts = {p["run_id"]: p for p in spec.points()}
    from notc_pin.apps.sweep import duplicates, grid_labels

    same = duplicates(list(pts.values()))
    assert len(same) == 1
    ((copy_id, run_id),) = same.items()
    assert pts[copy_id]["params"]["notc"] is False and pts[run_id]["params"]["notc"] is False
    msgs = []
    with InProcess() as e:
        rows = run_sweep(spec, tmp_path / "o", e, progress=False, log=msgs.append)
    assert "3 to run" in msgs[0] and "1 repeat the scenario" in msgs[0]
    by_id = {r["run_id"]: r for r in rows}
    assert len(by_id) == 4 and by_id[copy_id]["same_as"] == run_id
    assert by_id[copy_id]["rms_em_rad_1"] == by_id[run_id]["rms_em_rad_1"]
    assert by_id[copy_id]["param.notc.learning_rate"] != by_id[run_id]["param.notc.learning_rate"]
    labels = grid_labels([r for r in rows if not r.get("same_as")])
    assert len(set(labels.values())) == 3  # every distinct grid point its own box
    assert "ct, notc=false" in labels.values()  # no learning rate on the run without NOTC
    assert (tmp_path / "o" / "summary.png").stat().st_size > 5000


def test_failed_runs_set_the_exit_status_and_the_summary_says_why():
    from notc_pin.apps.sweep import _axis_label, not_ok_summary

    rows = [
        {"run_id": "a", "status": "failed", "error": "ConfigError: bad mass (sweep.py:1)"},
        {"run_id": "b", "status": "failed", "error": "ConfigError: bad mass (sweep.py:1)"},
        {"run_id": "c", "status": "ok"},
    ]
    text = not_ok_summary(rows)
    assert text.splitlines()[:2] == [
        "0 diverged and 2 failed of 3 runs:",
        "  failed x2: ConfigError: bad mass",
    ]
    assert _axis_label("rms_em_rad") == "rms_em [rad]"
    assert _axis_label("dist_motor_mean_dwell_after_Nm") == "dist_motor_mean_dwell_after [N m]"


def test_batches_are_even_and_keep_every_worker_busy():
    points = list(range(200))
    parts = chunks(points, 64, 2)
    assert [len(c) for c in parts] == [50, 50, 50, 50]  # 4 = ceil(200 / 64), a multiple of 2
    assert sum(parts, []) == points  # consecutive, nothing lost or repeated
    assert [len(c) for c in chunks(points, 64, 1)] == [50, 50, 50, 50]
    assert [len(c) for c in chunks(list(range(5)), 64, 2)] == [3, 2]  # one per worker
    # ceil(7 / 2) = 4 chunks, rounded up to 6 (a multiple of 3 workers): 7 = 2 + 5 x 1
    assert [len(c) for c in chunks(list(range(7)), 2, 3)] == [2, 1, 1, 1, 1, 1]
    assert chunks([], 64, 2) == []
    assert max(len(c) for c in chunks(list(range(1000)), 64, 2)) <= 64


@pytest.mark.slow
def test_sweep_saves_each_run_only_when_asked(spec, tmp_path):
    text = SPEC.split("[random]")[0].replace("draws = 4", "draws = 1")  # no bad draws
    small = SweepSpec.load(_write(tmp_path, text))
    with InProcess() as e:
        rows = run_sweep(small, tmp_path / "s", e, progress=False, log=_quiet, batch_size=8)
    assert not (tmp_path / "s" / "runs").exists()
    with InProcess() as e:
        run_sweep(
            small, tmp_path / "t", e, progress=False, log=_quiet, batch_size=8, save_runs=True
        )
    saved = sorted(p.name for p in (tmp_path / "t" / "runs").glob("*.csv"))
    assert saved == sorted(f"{r['run_id']}.csv" for r in rows) and len(saved) == 2


def _write(tmp_path, text):
    p = tmp_path / "spec.toml"
    p.write_text(text)
    return p


def test_grid_labels_name_grid_parameters_not_drawn_ones():
    from notc_pin.apps.sweep import grid_labels

    rows = [  # completion order: grid 1's first row is another draw than grid 0's
        {"grid": 1, "draw": 3, "controller_label": "ct", "param.notc": False, "param.m": 1.31},
        {"grid": 0, "draw": 0, "controller_label": "ct+notc", "param.notc": True, "param.m": 1.07},
        {"grid": 0, "draw": 3, "controller_label": "ct+notc", "param.notc": True, "param.m": 1.31},
        {"grid": 1, "draw": 0, "controller_label": "ct", "param.notc": False, "param.m": 1.07},
    ]
    assert grid_labels(rows) == {0: "ct+notc, notc=true", 1: "ct, notc=false"}


@pytest.mark.slow
def test_batch_bench_smoke():
    from notc_pin.apps.bench import batch_bench

    lines = []
    rows = batch_bench(("paper", "perturbation"), B=3, serial=2, duration=0.05, log=lines.append)
    assert [r["case"] for r in rows] == ["paper", "perturbation"]
    assert all(r["largest_difference"] == 0.0 and r["diverged"] == 0 for r in rows)
    assert all(r["ratio"] > 0 for r in rows)
    assert lines[-1].startswith("perturbation: batched / serial throughput = ")
    with pytest.raises(ConfigError, match="--batch must be an integer >= 1"):
        batch_bench(("paper",), B=0)


def test_sweep_options_state_their_defaults_and_need_their_engine(tmp_path, capsys):
    from notc_pin.apps.cli import build_parser
    from notc_pin.apps.engines import DASK_TIMEOUT_S
    from notc_pin.apps.sweep import MAX_RUNS

    parser = build_parser()
    sub = next(a for a in parser._subparsers._group_actions if a.choices).choices["sweep"]
    text = " ".join(sub.format_help().split())
    assert f"else {MAX_RUNS})" in text and f"(default: {DASK_TIMEOUT_S:g})" in text
    spec_path = _write(tmp_path, SPEC)
    base = ["sweep", str(spec_path), "--out", str(tmp_path / "o"), "--no-progress"]
    assert main([*base, "--dask-timeout", "5"]) == 2
    assert main([*base, "--dask-local", "1", "--dask-timeout", "0"]) == 2
    assert main([*base, "--max-runs", "0"]) == 2
    assert main([*base, "--max-runs", "4"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == [
        "notc-pin: error: --dask-timeout needs --scheduler ADDRESS or --dask-local N",
        "notc-pin: error: --dask-timeout must be > 0 s, got 0",
        "notc-pin: error: --max-runs must be an integer >= 1, got 0",
        "notc-pin: error: sweep 'tiny' has 8 runs (2 grid points x 4 draws), more than the "
        "limit of 4: pass --max-runs 8 (or set max_runs = 8 in [sweep]) to run it anyway",
    ]
    assert not (tmp_path / "o").exists()  # refused before anything is written
