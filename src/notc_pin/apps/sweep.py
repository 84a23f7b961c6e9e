"""Sweeps: a grid and/or seeded random draws over scenario parameters, one table row per run.

A sweep file (TOML) names a base scenario, fixed changes, a grid (every combination is run) and
random draws (``draws`` Monte Carlo samples, each run at every grid point: common random numbers,
so controllers are compared on the same perturbed robots)::

    [sweep]
    scenario = "notc-disturbed"   # base: a name from `notc-pin scenarios`
    seed = 1                      # master seed of the random draws
    draws = 200                   # Monte Carlo samples (default 1: the grid alone)

    [set]                         # fixed changes, same keys as [grid] / [random]
    duration = 10.0

    [grid]                        # lists of values; the sweep runs their cartesian product
    "notc.learning_rate" = [0.02, 0.045]

    [random]                      # one distribution per key, drawn per sample
    "perturbation.link1.mass_scale" = { uniform = [1.0, 1.4] }
    "notc.seed" = { integers = [0, 1000] }

Keys: those of :mod:`notc_pin.scenarios.overrides` (the same as ``notc-pin run --set``), plus
``scenario`` (the base scenario itself, only in ``[grid]``).

Distributions: ``uniform = [lo, hi]``, ``loguniform = [lo, hi]``, ``normal = [mean, std]``,
``integers = [lo, hi]`` (hi excluded), ``choice = [a, b, ...]``. Draw d uses the generator
``numpy.random.default_rng([seed, d])`` and the keys in sorted order, so a run's parameters depend
only on the file and its run id, never on the engine or the order runs finish in.

Output in ``--out``: ``rows.jsonl`` (one line per finished run, appended as runs finish: the
resume log), ``results.csv`` (tidy: one row per run, sorted by run id; per-joint metrics as
``<metric>_<joint>`` with joints from 1), ``results.parquet`` if pyarrow is installed, and
``summary.png`` (metric distributions, one box per grid point, over its draws). Tables and figure
are written whole: to a hidden temporary file in the folder (``.results.csv.<pid>.<hex>.tmp``),
fsynced, then renamed over the old one, so a sweep killed while writing leaves the previous file
in place (its temporary file is removed by the next sweep into the folder). A folder holds one
sweep, told by the ``spec_hash`` its rows carry (:attr:`SweepSpec.text_hash`): the same sweep
resumes, another one is refused in one line unless ``overwrite`` (``--overwrite``: the other
sweep's log, tables, figure and saved runs are removed, and the sweep starts afresh). A sweep
holds the folder's lock (:mod:`notc_pin.sim.locks`) for its whole life: a second sweep into the
same folder waits :data:`notc_pin.sim.locks.WAIT_S`, then is refused in one line.

A sweep of more than :data:`MAX_RUNS` runs (grid points x draws, counted before anything is
listed) is refused unless ``--max-runs N`` or ``max_runs = N`` in ``[sweep]`` allows it.

Bounded draw ranges (uniform, loguniform, integers, choice) are checked at their bounds before
the first run. A grid point whose scenario equals an earlier one's in the same draw (a learning
rate of a run without NOTC) is not run again: its row copies that run's, ``same_as`` naming it.
The command's exit status is 1 when a run failed (or diverged, unless ``--allow-diverged``).
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import math
import os
import re
import secrets
import sys
import time
import traceback
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import BinaryIO

import numpy as np

from notc_pin.apps.engines import BATCH_SIZE, DASK_TIMEOUT_S, Engine, EngineError, make_engine
from notc_pin.apps.resume_log import drop_torn_tail, read_records
from notc_pin.errors import ConfigError
from notc_pin.scenarios.overrides import check_key
from notc_pin.scenarios.resolve import resolve
from notc_pin.scenarios.scenario import Scenario
from notc_pin.scenarios.spec import ExperimentSpec
from notc_pin.sim import locks
from notc_pin.sim.results import _fsync_dir, csv_cell

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

DISTRIBUTIONS = ("uniform", "loguniform", "normal", "integers", "choice")

MAX_RUNS = 100_000
"""Most runs (grid points x draws) a sweep may have unless ``--max-runs`` or ``[sweep] max_runs``
allows more: 100 000 runs of 10 s take about 6 core-days, and listing them about a minute."""

LIST_PROGRESS = 20_000
"""From this many runs on, listing them shows a progress bar (and says so in a line)."""

CHECK_PROGRESS = 200
"""From this many saved runs to check (``--save-runs`` on resume), checking shows a progress bar."""

REPEAT_PROGRESS = 500
"""From this many points to compare (grid points x draws to run, with more than one grid point),
finding repeated scenarios shows a progress bar (and says so in a line)."""


# --- the sweep description ------------------------------------------------------------------
class SweepSpec:
    """A parsed, checked sweep file.

    Attributes:
        scenario: base scenario name; seed: master seed; draws: Monte Carlo samples.
        fixed: key -> value; grid: key -> list of values; random: key -> (distribution, args).
        text_hash: hash of the normalised description (a resumed sweep must have the same).
    """

    def __init__(self, data: Mapping) -> None:
        unknown = set(data) - {"sweep", "set", "grid", "random"}
        if unknown:
            raise ConfigError(f"sweep file: unknown tables {sorted(unknown)}")
        head = dict(data.get("sweep", {}))
        bad = set(head) - {
            "scenario",
            "seed",
            "draws",
            "name",
            "robot",
            "setup",
            "controller",
            "drive",
            "duration",
            "plugins",
            "max_runs",
        }
        if bad:
            raise ConfigError(f"sweep file: unknown keys in [sweep]: {sorted(bad)}")
        self.name = str(head.get("name", "sweep"))
        self.scenario = str(head.get("scenario", "notc-disturbed"))
        self.experiment = {
            k: head[k] for k in ("robot", "setup", "controller", "drive", "duration") if k in head
        }
        self.experiment["plugins"] = tuple(head.get("plugins", ()))
        self.seed = head.get("seed", 0)
        self.draws = head.get("draws", 1)
        # how many runs the file allows (not part of the description: not in text_hash)
        self.max_runs = head.get("max_runs")
        for key, val in (("seed", self.seed), ("draws", self.draws), ("max_runs", self.max_runs)):
            if key == "max_runs" and val is None:
                continue
            if (
                not isinstance(val, int)
                or isinstance(val, bool)
                or val < (0 if key == "seed" else 1)
            ):
                raise ConfigError(
                    f"sweep file: [sweep] {key} must be an integer >= "
                    f"{0 if key == 'seed' else 1}, got {val!r}"
                )
        self.fixed = dict(data.get("set", {}))
        self.grid = {
            k: list(v) if isinstance(v, list) else [v] for k, v in data.get("grid", {}).items()
        }
        for key, vals in self.grid.items():
            if not vals:
                raise ConfigError(f"sweep file: [grid] {key!r} has no values")
        self.random = {}
        for key, dist in data.get("random", {}).items():
            if not isinstance(dist, Mapping) or len(dist) != 1:
                raise ConfigError(
                    f"sweep file: [random] {key!r} must be one distribution, e.g. "
                    f"{{ uniform = [0.9, 1.1] }}; got {dist!r}"
                )
            ((kind, args),) = dist.items()
            if kind not in DISTRIBUTIONS:
                raise ConfigError(
                    f"sweep file: [random] {key!r}: unknown distribution {kind!r}; "
                    f"choose from {list(DISTRIBUTIONS)}"
                )
            if kind != "choice" and (not isinstance(args, list) or len(args) != 2):
                raise ConfigError(
                    f"sweep file: [random] {key!r}: {kind} needs [a, b], got {args!r}"
                )
            self.random[key] = (kind, args)
        both = (set(self.fixed) & set(self.grid)) | (set(self.fixed) & set(self.random))
        both |= set(self.grid) & set(self.random)
        if both:
            raise ConfigError(f"sweep file: keys set in more than one table: {sorted(both)}")
        if "scenario" in self.fixed or "scenario" in self.random:
            raise ConfigError("sweep file: 'scenario' goes in [sweep] or [grid]")
        norm = json.dumps(
            {
                "experiment": self.experiment,
                "scenario": self.scenario,
                "seed": self.seed,
                "draws": self.draws,
                "set": self.fixed,
                "grid": self.grid,
                "random": self.random,
            },
            sort_keys=True,
        )
        self.text_hash = hashlib.sha256(norm.encode()).hexdigest()[:16]
        # fixed and grid values must build, and so must the bounds of every bounded draw range
        # (a normal draw may still fail: that run is a failed row)
        for key in self.random:
            check_key(key)
        for g, point in enumerate(self.points(with_random=False)):
            if g >= 64:
                break
            scenario_for(point)
            if g == 0:
                self._check_ranges(point)

    def _check_ranges(self, point: Mapping) -> None:
        """ConfigError, naming the key and the bound, when a bound of a uniform, loguniform or
        integers range (or a choice) makes a scenario the validation refuses."""
        for key, (kind, args) in sorted(self.random.items()):
            if kind == "normal":
                continue
            if kind in ("uniform", "loguniform") and not all(
                isinstance(a, int | float) and not isinstance(a, bool) for a in args
            ):
                raise ConfigError(f"sweep file: [random] {key!r}: {kind} bounds must be numbers")
            if kind in ("uniform", "loguniform", "integers") and not args[0] < args[1]:
                raise ConfigError(f"sweep file: [random] {key!r}: {kind} = {args!r} needs lo < hi")
            if kind == "loguniform" and args[0] <= 0:
                raise ConfigError(f"sweep file: [random] {key!r}: loguniform needs 0 < lo")
            values = args if kind == "choice" else [args[0], args[1] - (kind == "integers")]
            for val in values:
                try:
                    scenario_for(point | {"params": {**point["params"], key: val}})
                except ConfigError as exc:
                    raise ConfigError(
                        f"sweep file: [random] {key!r} = {{ {kind} = {args!r} }}: the value {val!r} "
                        f"is refused: {exc}"
                    ) from None

    @classmethod
    def load(cls, path: str | Path, drive: str | None = None, plugins=()) -> SweepSpec:
        """Parse a sweep file; ``drive``: a drive preset for every run; ``plugins``: plugin
        files for every run (besides the file's ``plugins``, relative to its folder)."""
        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"sweep file not found: {path}")
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"sweep file {path} is not valid TOML: {exc}") from None
        head = dict(data.get("sweep", {}))
        if drive is not None:
            head["drive"] = drive
        files = [str((path.resolve().parent / p).resolve()) for p in head.get("plugins", [])]
        files += [str(Path(p).resolve()) for p in plugins]
        if files:
            head["plugins"] = files
        if "robot" in head and isinstance(head["robot"], str):
            from notc_pin.scenarios.spec import canonical_robot

            head["robot"] = canonical_robot(head["robot"], path.resolve().parent)
        data["sweep"] = head
        return cls(data)

    @property
    def grid_size(self) -> int:
        return math.prod(len(v) for v in self.grid.values())

    def __len__(self) -> int:
        return self.grid_size * self.draws

    def points(self, with_random: bool = True):
        """Every run: dicts with run_id, grid and draw indices, base scenario and parameters."""
        keys = sorted(self.grid)
        for d in range(self.draws if with_random else 1):
            drawn = self.draw(d) if with_random else {}
            # not listed beforehand: a huge grid is refused by its size (check_size), not by
            # running out of memory
            for g, combo in enumerate(itertools.product(*(self.grid[k] for k in keys))):
                params = dict(self.fixed)
                params.update(zip(keys, combo, strict=True))
                params.update(drawn)
                yield {
                    "run_id": f"g{g:04d}-d{d:05d}",
                    "grid": g,
                    "draw": d,
                    "scenario": params.pop("scenario", self.scenario),
                    "experiment": self.experiment,
                    "params": params,
                    "spec_hash": self.text_hash,
                }

    def draw(self, d: int) -> dict:
        """The random parameters of draw ``d`` (seeded by (seed, d))."""
        rng = np.random.default_rng([self.seed, d])
        out = {}
        for key in sorted(self.random):
            kind, args = self.random[key]
            if kind == "uniform":
                val = float(rng.uniform(args[0], args[1]))
            elif kind == "loguniform":
                val = float(math.exp(rng.uniform(math.log(args[0]), math.log(args[1]))))
            elif kind == "normal":
                val = float(rng.normal(args[0], args[1]))
            elif kind == "integers":
                val = int(rng.integers(args[0], args[1]))
            else:
                val = args[int(rng.integers(0, len(args)))]
            out[key] = val
        return out


def check_size(spec: SweepSpec, max_runs: int | None = None) -> int:
    """The number of runs of ``spec`` (grid points x draws, counted, not listed); ConfigError in
    one line when it is more than ``max_runs`` (None: the file's ``max_runs``, else
    :data:`MAX_RUNS`)."""
    limit = max_runs if max_runs is not None else spec.max_runs
    limit = MAX_RUNS if limit is None else limit
    if isinstance(limit, bool) or not isinstance(limit, int) or limit < 1:
        raise ConfigError(f"--max-runs must be an integer >= 1, got {limit!r}")
    n = len(spec)
    if n > limit:
        raise ConfigError(
            f"sweep '{spec.name}' has {n} runs ({_counted(spec)}), more than the limit of "
            f"{limit}: pass --max-runs {n} (or set max_runs = "
            f"{n} in [sweep]) to run it anyway"
        )
    return n


def _counted(spec: SweepSpec) -> str:
    """'2 grid points x 100 draws', in words that fit the numbers."""
    g, d = spec.grid_size, spec.draws
    return f"{g} grid point{'s' if g != 1 else ''} x {d} draw{'s' if d != 1 else ''}"


# --- parameters -> scenario -----------------------------------------------------------------
def spec_for(point: Mapping) -> ExperimentSpec:
    """The experiment spec of one sweep point: the sweep's robot, set-up, controller, drive
    and plugins, the point's scenario, its parameters as overrides (``controller``,
    ``duration`` and ``drive.preset`` become spec fields)."""
    exp = dict(point.get("experiment") or {})
    return ExperimentSpec(scenario=point["scenario"], overrides=dict(point["params"]), **exp)


def scenario_for(point: Mapping) -> Scenario:
    """The scenario of one sweep point (:func:`spec_for`, resolved)."""
    return resolve(spec_for(point))


# --- one run (the worker) -------------------------------------------------------------------
def run_point(point: Mapping) -> dict:
    """Run one sweep point and return its table row; never raises (a failure is a row)."""
    from notc_pin.apps.runner import run

    row = _row_head(point)
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        sc = scenario_for(point)
        row["controller_label"] = _label(sc)
        with np.errstate(all="ignore"):
            result = run(sc)
        _row_result(row, result)
    except Exception as exc:  # a bad draw or a bug: recorded, the sweep goes on
        _row_error(row, exc)
    # timings go to the resume log only, not into the table (it must not depend on the engine)
    row["timing"] = {
        "wall_s": time.perf_counter() - t0,
        "cpu_s": time.process_time() - c0,
        "pid": os.getpid(),
    }
    return row


def run_points(task: tuple[list[Mapping], str | None]) -> list[dict]:
    """Run a batch of sweep points (``task`` = (points, folder for each run's full result or
    None)): compatible runs advance together (:func:`notc_pin.apps.runner.run_batch`); one
    table row per point, as :func:`run_point` gives it; never raises."""
    from notc_pin.apps.runner import run_batch

    points, save = task
    rows = [_row_head(p) for p in points]
    scenarios, where = [], []
    for k, (point, row) in enumerate(zip(points, rows, strict=True)):
        try:
            sc = scenario_for(point)
        except Exception as exc:
            _row_error(row, exc)
            continue
        row["controller_label"] = _label(sc)
        scenarios.append(sc)
        where.append(k)
    t0, c0 = time.perf_counter(), time.process_time()
    with np.errstate(all="ignore"):
        for i, outcome in run_batch(scenarios, batch_size=max(1, len(scenarios))):
            row = rows[where[i]]
            if isinstance(outcome, Exception):
                _row_error(row, outcome)
                continue
            _row_result(row, outcome)
            if save is not None:
                outcome.save(Path(save) / row["run_id"])
    n = max(1, len(scenarios))
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    for row in rows:  # the batch's time, shared out (resume log only)
        row["timing"] = {"wall_s": wall / n, "cpu_s": cpu / n, "pid": os.getpid(), "batch": n}
    return rows


def _row_head(point: Mapping) -> dict:
    row = {
        "run_id": point["run_id"],
        "grid": point["grid"],
        "draw": point["draw"],
        "scenario": point["scenario"],
        "spec_hash": point["spec_hash"],
    }
    row.update({f"param.{k}": _cell(v) for k, v in sorted(point["params"].items())})
    return row


def _label(sc: Scenario) -> str:
    return sc.controller + ("+notc" if sc.notc is not None else "")


def _row_result(row: dict, result) -> None:
    row["status"] = result.status
    row["error"] = result.message
    row.update(flatten_metrics(result.metrics))


def _row_error(row: dict, exc: BaseException) -> None:
    row["status"] = "failed"
    last = traceback.extract_tb(exc.__traceback__)[-1:]
    where = f" ({Path(last[0].filename).name}:{last[0].lineno})" if last else ""
    row["error"] = f"{type(exc).__name__}: {exc}{where}"


def chunks(points: list, batch_size: int, workers: int) -> list[list]:
    """``points`` in consecutive chunks of at most ``batch_size``, as even as possible and at
    least one per worker (so no worker idles while another runs a long tail)."""
    if not points:
        return []
    n = max(1, min(len(points), max(workers, math.ceil(len(points) / batch_size))))
    if n > workers and n % workers:
        n += workers - n % workers  # a multiple of the workers: they finish together
    n = min(n, len(points))
    size, extra = divmod(len(points), n)
    out, start = [], 0
    for k in range(n):
        stop = start + size + (k < extra)
        out.append(points[start:stop])
        start = stop
    return out


def flatten_metrics(metrics: Mapping) -> dict:
    """Metrics as flat columns: per-joint lists -> ``<metric>_<joint>`` (joints from 1); a metric
    not defined for the run (None) is an empty cell, and the reasons (a table of texts, e.g.
    ``metrics_notes``) one JSON cell."""
    out = {}
    for key, val in metrics.items():
        if key == "status":
            continue
        if isinstance(val, Mapping):
            if val:
                out[key] = json.dumps(val, sort_keys=True)
        elif isinstance(val, (list, tuple)):
            for j, x in enumerate(val):
                out[f"{key}_{j + 1}"] = None if x is None else float(x)
        else:
            out[key] = None if val is None else float(val)
    return out


def _cell(v):
    return json.dumps(v) if isinstance(v, (list, tuple, dict)) else v


# --- the table ------------------------------------------------------------------------------
LEAD = ("run_id", "grid", "draw", "scenario", "controller_label", "status", "error", "same_as")


read_rows = read_records
"""Rows of a ``rows.jsonl`` log: :func:`~notc_pin.apps.resume_log.read_records`."""


def table(rows: list[dict]) -> tuple[list[str], list[dict]]:
    """(columns, rows sorted by run id): lead columns, parameters, then metrics, sorted."""
    rows = sorted({r["run_id"]: r for r in rows}.values(), key=lambda r: r["run_id"])
    keys = set().union(*(r.keys() for r in rows)) if rows else set()
    keys -= {"spec_hash", "timing"}
    params = sorted(k for k in keys if k.startswith("param."))
    metrics = sorted(keys - set(LEAD) - set(params))
    return [*LEAD, *params, *metrics], rows


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return csv_cell(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)


OUTPUTS = ("results.csv", "results.parquet", "summary.png")
"""The tables and the figure a sweep writes (each whole: :func:`atomic_write`)."""

TEMP_RE = re.compile(r"^\.(results\.csv|results\.parquet|summary\.png)\.\d+\.[0-9a-f]{8}\.tmp$")
"""The temporary files of :func:`atomic_write` for :data:`OUTPUTS`: ``.NAME.<pid>.<8 hex>.tmp``."""


def atomic_write(path: Path, write: Callable[[BinaryIO], None]) -> Path:
    """Write ``path`` whole: ``write(f)`` fills a new hidden file beside it
    (``.NAME.<pid>.<8 hex>.tmp``, 0666 less the umask), which is fsynced and renamed over
    ``path``; on any failure (SIGTERM included) the temporary file is removed and ``path`` is
    left as it was. A SIGKILL leaves the temporary file, never a partial ``path``."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)
    return path


def remove_temps(out: Path) -> list[Path]:
    """Remove what killed writes of :data:`OUTPUTS` left in ``out`` (their temporary files, and
    ``results.csv.tmp`` of older versions); call it holding the folder's lock. Returns them."""
    try:
        names = [n for n in os.listdir(out) if TEMP_RE.match(n) or n == "results.csv.tmp"]
    except OSError:
        return []
    for name in names:
        (out / name).unlink(missing_ok=True)
    return [out / n for n in sorted(names)]


def write_table(out: Path, rows: list[dict]) -> list[Path]:
    """Write results.csv (and results.parquet if pyarrow is available), each whole
    (:func:`atomic_write`); return the paths."""
    cols, rows = table(rows)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([_fmt(r.get(c)) for c in cols])
    data = buf.getvalue().encode("utf-8")
    csv_path = atomic_write(out / "results.csv", lambda f: f.write(data))
    paths = [csv_path]
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return paths
    data = {}
    for c in cols:
        vals = [r.get(c) for r in rows]
        if all(v is None or isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            data[c] = pa.array([None if v is None else float(v) for v in vals], pa.float64())
        else:
            data[c] = pa.array([None if v is None else _fmt(v) for v in vals], pa.string())
    tab = pa.table(data)
    paths.append(atomic_write(out / "results.parquet", lambda f: pq.write_table(tab, f)))
    return paths


SUMMARY_METRICS = (
    "rms_em_rad",
    "em_maxabs_run_rad",
    "rms_q_error_rad",
    "peak_voltage_V",
    "peak_current_A",
    "elimination_time_s",
)


def grid_labels(rows: list[dict]) -> dict[int, str]:
    """grid index -> a short label: the controller and the grid parameters that vary (the NOTC
    ones only for runs with NOTC)."""
    by_grid: dict[int, dict] = {}
    values: dict[tuple[int, str], set] = {}
    for r in rows:
        by_grid.setdefault(r["grid"], r)
        for k in r:
            if k.startswith("param."):
                values.setdefault((r["grid"], k), set()).add(_fmt(r.get(k)))
    params = sorted({k for r in by_grid.values() for k in r if k.startswith("param.")})
    # a grid parameter is one value per grid point (a drawn one varies within a grid point)
    fixed = [k for k in params if all(len(values.get((g, k), {""})) == 1 for g in by_grid)]
    varying = [k for k in fixed if len({_fmt(r.get(k)) for r in by_grid.values()}) > 1]
    out = {}
    for g, r in sorted(by_grid.items()):
        label = str(r.get("controller_label") or r.get("scenario"))
        used = [k for k in varying if "+notc" in label or not k.startswith("param.notc.")]
        out[g] = ", ".join([label] + [f"{k.rsplit('.', 1)[-1]}={_fmt(r.get(k))}" for k in used])
    return out


def summary_figure(rows: list[dict], path: Path) -> Path | None:
    """Box plots of the main metrics, one box per grid point (over its draws; a grid point that
    repeats another's scenario is left out), one panel per metric and joint."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r.get("status") == "ok" and not r.get("same_as")]
    if not ok:
        return None
    cols = [c for m in SUMMARY_METRICS for c in sorted(ok[0]) if c.startswith(m + "_")]
    cols = [c for c in cols if c[len(c.rsplit("_", 1)[0]) + 1 :].isdigit()][:8]
    labels = grid_labels(ok)
    grids = sorted(labels)
    ncol = min(4, len(cols)) or 1
    nrow = max(1, math.ceil(len(cols) / ncol))
    width = max(3.6, 0.5 * len(grids) + 1.5)
    fig, axes = plt.subplots(nrow, ncol, figsize=(width * ncol, 3.4 * nrow), squeeze=False)
    for ax, c in zip(axes.flat, cols, strict=False):
        data = [[r[c] for r in ok if r["grid"] == g and c in r] for g in grids]
        finite = [[x for x in d if x is not None and math.isfinite(x)] for d in data]
        ax.boxplot([d or [math.nan] for d in finite], showfliers=True)
        flat = [x for d in finite for x in d]
        if flat and min(flat) > 0 and max(flat) > 100 * min(flat):
            ax.set_yscale("log")  # e.g. errors with and without the compensator
        ax.set_xticks(range(1, len(grids) + 1), [labels[g] for g in grids], rotation=30,
                      ha="right", fontsize=7)  # fmt: skip
        metric, joint = c.rsplit("_", 1)
        ax.set_title(f"{metric}, joint {joint}", fontsize=9)
        ax.set_xlabel("grid point", fontsize=8)
        ax.set_ylabel(_axis_label(metric), fontsize=8)
        ax.tick_params(axis="y", labelsize=8)
    for ax in list(axes.flat)[len(cols) :]:
        ax.axis("off")
    n_fail = sum(1 for r in rows if r.get("status") != "ok")
    n_draws = len({r["draw"] for r in ok})
    fig.suptitle(
        f"{len(ok)} ok runs ({len(grids)} grid points x up to {n_draws} draws), "
        f"{n_fail} failed or diverged",
        fontsize=10,
    )
    fig.tight_layout()
    try:
        atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=110))
    finally:
        plt.close(fig)
    return path


def _axis_label(metric: str) -> str:
    """A metric column's quantity and unit, from its name's suffix (``rms_em_rad`` -> [rad])."""
    units = {"rad": "rad", "V": "V", "A": "A", "s": "s", "Nm": "N m"}
    head, _, unit = metric.rpartition("_")
    return f"{head} [{units[unit]}]" if unit in units and head else metric


# --- running a sweep ------------------------------------------------------------------------
def folder_lock(out: Path, log: Callable[[str], None] | None = None) -> locks.Lock:
    """Take the lock of the sweep folder ``out`` (:mod:`notc_pin.sim.locks`): at once if it is
    free, else after a line to ``log`` and a wait of up to :data:`notc_pin.sim.locks.WAIT_S`;
    ConfigError (one line) when another sweep still holds it. Release it with ``.release()``."""
    what = f"sweep folder {out}"
    try:
        return locks.Lock(out, what, 0.0, folder=True)
    except ConfigError:
        if log is not None:
            log(f"{what} is in use by another sweep; waiting up to {locks.WAIT_S:g} s for it")
    return locks.Lock(out, what, locks.WAIT_S, folder=True)


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    engine: Engine,
    limit: int | None = None,
    progress: bool = True,
    log: Callable[[str], None] = print,
    batch_size: int | None = None,
    save_runs: bool = False,
    overwrite: bool = False,
    max_runs: int | None = None,
    lock: bool = True,
) -> list[dict]:
    """Run the points of ``spec`` not yet in ``out``; write table and figure; return all rows.

    ``batch_size``: run compatible points in batches of at most this many on each worker
    (:func:`run_points`); None: one point per task (:func:`run_point`). ``save_runs``: also
    write each run's full result to ``out/runs/<run_id>.csv/.json`` (batches only); runs
    already done whose files are missing or do not load are run again for them (their rows
    stay as recorded). ``out`` holding another sweep's rows is refused, unless ``overwrite``:
    then they are removed (:func:`clear_sweep`) and every point runs. ``max_runs``: see
    :func:`check_size`. ``lock``: hold the folder's lock (:func:`folder_lock`) throughout;
    False when the caller holds it. An :class:`~notc_pin.apps.engines.EngineError` (a worker
    that died, no Dask worker) ends the sweep in one line; the runs done are kept in
    ``rows.jsonl``, and the same command resumes."""
    out = Path(out)
    check_size(spec, max_runs)
    out.mkdir(parents=True, exist_ok=True)
    held = folder_lock(out, log) if lock else None
    try:
        return _run_sweep(spec, out, engine, limit, progress, log, batch_size, save_runs, overwrite)
    finally:
        if held is not None:
            held.release()


def _run_sweep(spec, out, engine, limit, progress, log, batch_size, save_runs, overwrite):
    log_path = out / "rows.jsonl"
    done = read_rows(log_path)
    if other_sweep(out, spec, done, overwrite):
        clear_sweep(out, done)
        done = []
    remove_temps(out)  # of a sweep killed while writing its tables (we hold the lock)
    drop_torn_tail(log_path)
    finished = {r["run_id"]: r for r in done}
    points = list_points(spec, progress, log)
    todo = [p for p in points if p["run_id"] not in finished]
    if limit is not None:
        todo = todo[: max(0, limit)]
    same_as = find_repeats(spec, points, {p["draw"] for p in todo}, progress, log)
    copies = [p for p in todo if p["run_id"] in same_as]
    todo = [p for p in todo if p["run_id"] not in same_as]
    # a copy needs its run: run the ones a copy points at, even beyond --limit
    wanted = {same_as[p["run_id"]] for p in copies} - set(finished)
    queued = {p["run_id"] for p in todo}
    todo += [p for p in points if p["run_id"] in wanted and p["run_id"] not in queued]
    how = engine.describe()
    refill: list[dict] = []
    if batch_size is not None:
        save = str(out / "runs") if save_runs else None
        if save is not None:
            (out / "runs").mkdir(exist_ok=True)
            refill = missing_runs(out / "runs", points, finished, progress, log)
        work = sorted(todo + refill, key=lambda p: (p["grid"], p["draw"]))  # a batch: one grid
        tasks = chunks(work, batch_size, engine.workers)  # point's draws
        how += f", in batches of up to {batch_size} runs ({len(tasks)} tasks)"
    log(
        f"sweep '{spec.name}': {len(spec)} runs, {len(finished)} already done, "
        f"{len(todo)} to run on {how}"
        + (
            f"; {len(refill)} done before are run again for their missing or unreadable "
            "files in runs/ (their rows stay as recorded)"
            if refill
            else ""
        )
        + (
            f"; {len(copies)} repeat the scenario of another grid point (e.g. a learning rate "
            "of a run without NOTC) and copy its row (column same_as)"
            if copies
            else ""
        )
    )
    refill_ids = {p["run_id"] for p in refill}
    bar = None
    if progress and (todo or refill):
        from tqdm import tqdm

        bar = tqdm(total=len(todo) + len(refill), unit="run", smoothing=0.1, file=sys.stderr)
    t0 = time.perf_counter()
    n_bad = 0
    new_rows: list[dict] = []
    differ: list[str] = []
    try:
        with open(log_path, "a", encoding="utf-8") as f:
            if batch_size is None:
                results = ([row] for row in engine.map_unordered(run_point, todo, label=_run_label))
            else:
                results = engine.map_unordered(
                    run_points, [(t, save) for t in tasks], label=_batch_label
                )
            for rows in results:
                for row in rows:
                    if row["run_id"] in refill_ids:  # its row is in the log already
                        why = _differs(finished[row["run_id"]], row)
                        if why:
                            differ.append(f"{row['run_id']} ({why})")
                        continue
                    f.write(json.dumps(row, sort_keys=True) + "\n")
                    done.append(row)
                    new_rows.append(row)
                    finished[row["run_id"]] = row
                    n_bad += row["status"] != "ok"
                f.flush()
                if bar is not None:
                    bar.update(len(rows))
                    bar.set_postfix(failed=n_bad, refresh=False)
            for p in copies:
                row = copy_row(finished[same_as[p["run_id"]]], p)
                f.write(json.dumps(row, sort_keys=True) + "\n")
                done.append(row)
    except EngineError as exc:
        raise EngineError(f"{exc}. {_kept(len(new_rows), len(finished), log_path)}") from None
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    run_wall = sum(r.get("timing", {}).get("wall_s", 0.0) for r in new_rows)
    run_cpu = sum(r.get("timing", {}).get("cpu_s", 0.0) for r in new_rows)
    paths = write_table(out, done)
    fig = summary_figure(done, out / "summary.png")
    log(
        f"ran {len(todo)} runs in {wall:.1f} s ({n_bad} failed or diverged)"
        + (f" and {len(refill)} again for their files" if refill else "")
        + f"; the runs took {run_wall:.1f} s wall, {run_cpu:.1f} s CPU in their workers; wrote "
        + ", ".join(str(p) for p in [*paths, *([fig] if fig else [])])
    )
    if differ:
        log(
            f"{len(differ)} runs run again for their files differ from their recorded rows "
            "(the table keeps the recorded ones): "
            + "; ".join(differ[:5])
            + (" ..." if len(differ) > 5 else "")
        )
    summary = not_ok_summary(done)
    if summary:
        log(summary)
    return done


def _kept(new: int, done: int, log_path: Path) -> str:
    """What an interrupted sweep keeps, for its error line."""
    if not done:
        return "No run had finished: the same command starts the sweep again"
    before = done - new
    text = _runs(new) + " this sweep finished" if new else _runs(before) + " done before"
    if new and before:
        text += f" (and the {before} done before)"
    verb = "is" if (new or before) == 1 and not (new and before) else "are"
    return f"{text} {verb} kept in {log_path}: run the same command again to resume"


def _runs(n: int) -> str:
    return "The run" if n == 1 else f"The {n} runs"


def _run_label(point: Mapping) -> str:
    return f"run {point['run_id']}"


def _batch_label(task) -> str:
    points = task[0]
    if len(points) == 1:
        return f"run {points[0]['run_id']}"
    return f"runs {points[0]['run_id']} .. {points[-1]['run_id']} (a batch of {len(points)})"


def _differs(recorded: Mapping, again: Mapping) -> str:
    """'' when a run's row run again equals its recorded one (timings aside), else the first
    columns that differ."""
    keys = sorted((set(recorded) | set(again)) - {"timing"})
    # as the log writes them (so NaN equals NaN)
    bad = [k for k in keys if json.dumps(recorded.get(k)) != json.dumps(again.get(k))]
    return ", ".join(bad[:3]) + (" ..." if len(bad) > 3 else "")


def list_points(spec: SweepSpec, progress: bool = True, log: Callable | None = None) -> list:
    """Every point of ``spec`` (:meth:`SweepSpec.points`); from :data:`LIST_PROGRESS` runs on
    with a line to ``log`` and (``progress``) a progress bar."""
    n = len(spec)
    if n < LIST_PROGRESS:
        return list(spec.points())
    if log is not None:
        log(f"sweep '{spec.name}': listing its {n} runs ({_counted(spec)})")
    from tqdm import tqdm

    with tqdm(total=n, desc="listing runs", unit="run", file=sys.stderr, disable=not progress,
              mininterval=0.5) as bar:  # fmt: skip
        out = []
        for p in spec.points():
            out.append(p)
            if len(out) % 1000 == 0:
                bar.update(1000)
        bar.update(len(out) % 1000)
    return out


def find_repeats(
    spec: SweepSpec, points: list, draws: set, progress: bool = True, log: Callable | None = None
) -> dict[str, str]:
    """:func:`duplicates` among the points of the ``draws`` given (those with runs to do; a copy
    and the run it copies share a draw), none with one grid point; from
    :data:`REPEAT_PROGRESS` points on with a line to ``log`` and a progress bar."""
    if spec.grid_size < 2 or not draws:
        return {}
    pts = [p for p in points if p["draw"] in draws]
    if len(pts) < REPEAT_PROGRESS:
        return duplicates(pts)
    if log is not None:
        log(f"sweep '{spec.name}': looking for grid points that repeat another's scenario among "
            f"{len(pts)} runs")  # fmt: skip
    from tqdm import tqdm

    with tqdm(total=len(pts), desc="finding repeats", unit="run", file=sys.stderr,
              disable=not progress, mininterval=0.5) as bar:  # fmt: skip
        return duplicates(pts, tick=bar.update)


def missing_runs(
    runs: Path, points: list, finished: Mapping, progress: bool = False, log: Callable | None = None
) -> list[dict]:
    """The points done (in ``finished``) that ran and left a result (status ok or diverged, not
    a copy) whose files ``runs/<run_id>.csv/.json`` are missing or do not load: a JSON that is
    not whole (:func:`~notc_pin.sim.results.read_metadata`), or a CSV whose SHA-256 is not the
    one it records (what :meth:`~notc_pin.sim.results.Result.load` refuses, at a fraction of
    its cost). From :data:`CHECK_PROGRESS` runs on with a line to ``log`` and a progress bar."""
    from notc_pin.sim.results import read_metadata

    ran = [p for p in points if _left_a_result(finished.get(p["run_id"]))]
    bar = None
    if len(ran) >= CHECK_PROGRESS:
        if log is not None:
            log(f"checking the saved files of {len(ran)} runs in {runs}")
        from tqdm import tqdm

        bar = tqdm(total=len(ran), desc="checking runs/", unit="run", file=sys.stderr,
                   disable=not progress, mininterval=0.5)  # fmt: skip
    out = []
    for p in ran:
        stem = runs / p["run_id"]
        try:
            meta = read_metadata(stem.with_name(stem.name + ".json"))
            raw = stem.with_name(stem.name + ".csv").read_bytes()
            whole = hashlib.sha256(raw).hexdigest() == meta.get("csv_sha256")
        except (ConfigError, OSError):
            whole = False
        if not whole:  # missing, torn, edited, or a mismatched pair: run again for its files
            out.append(p)
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return out


def _left_a_result(row: Mapping | None) -> bool:
    """Whether the run of a logged row saved its result (a run that failed has none, a copy
    of another run's row never ran)."""
    return row is not None and not row.get("same_as") and row.get("status") in ("ok", "diverged")


def other_sweep(
    out: Path, spec: SweepSpec, rows: list[dict] | None = None, overwrite: bool = False
) -> bool:
    """Whether ``out`` holds rows of another sweep than ``spec`` (``rows``: its rows.jsonl, read
    if None); without ``overwrite`` such a folder is refused (ConfigError, one line)."""
    rows = read_rows(Path(out) / "rows.jsonl") if rows is None else rows
    other = {r.get("spec_hash") for r in rows} - {spec.text_hash}
    if other and not overwrite:
        raise ConfigError(
            f"{out} holds runs of a different sweep description (hash "
            f"{sorted(map(str, other))[0]}, this file {spec.text_hash}); give another --out, "
            "or pass --overwrite to replace it"
        )
    return bool(other)


def clear_sweep(out: Path, rows: list[dict]) -> None:
    """Remove the files a sweep wrote in ``out``: its resume log, tables, figure (and what a
    killed write of them left, :func:`remove_temps`) and the saved runs of its ``rows``
    (``runs/<run_id>.csv/.json``); nothing else."""
    for name in ("rows.jsonl", *OUTPUTS):
        (out / name).unlink(missing_ok=True)
    remove_temps(out)
    for run_id in {str(r.get("run_id")) for r in rows if r.get("run_id")}:
        if "/" in run_id or "\\" in run_id or run_id.startswith("."):
            continue  # never a path out of runs/
        for ext in (".csv", ".json"):
            (out / "runs" / f"{run_id}{ext}").unlink(missing_ok=True)


def duplicates(points: list[dict], tick: Callable[[int], object] | None = None) -> dict[str, str]:
    """run id -> the run id of the first point of the same draw whose scenario is the same
    (e.g. grid points that differ only in a learning rate of a run without NOTC). ``tick(n)``:
    called as points are compared (a progress bar's update)."""
    first: dict = {}
    out = {}
    for k, p in enumerate(points):
        if tick is not None and k % 100 == 99:
            tick(100)
        try:
            d = scenario_for(p).to_dict()
            d["setup"] = {  # how it was asked for is not what runs
                k: v for k, v in (d["setup"] or {}).items() if k not in ("spec", "resolution")
            }
            key = (p["draw"], json.dumps(d, sort_keys=True, default=str))
        except Exception:  # a bad point: run it, it becomes a failed row
            continue
        if key in first:
            out[p["run_id"]] = first[key]
        else:
            first[key] = p["run_id"]
    if tick is not None:
        tick(len(points) % 100)
    return out


def copy_row(row: Mapping, point: Mapping) -> dict:
    """The row of ``point``, a repeat of the run of ``row``: its metrics, the point's ids and
    parameters, and ``same_as`` = the run id it copies."""
    out = {k: v for k, v in row.items() if not k.startswith("param.") and k != "timing"}
    out.update(run_id=point["run_id"], grid=point["grid"], draw=point["draw"])
    out.update({f"param.{k}": _cell(v) for k, v in sorted(point["params"].items())})
    out["same_as"] = row["run_id"]
    out["timing"] = {"wall_s": 0.0, "cpu_s": 0.0, "pid": os.getpid()}
    return out


def not_ok_summary(rows: list[dict], limit: int = 20) -> str:
    """The runs that did not end 'ok' (diverged: signal, joint and time of the simulation's
    message; failed: the error), one line each (at most ``limit``), or ''."""
    bad = [r for r in rows if r.get("status") != "ok"]
    if not bad:
        return ""
    n_div = sum(1 for r in bad if r.get("status") == "diverged")
    lines = [f"{n_div} diverged and {len(bad) - n_div} failed of {len(rows)} runs:"]
    reasons: dict[str, int] = {}
    for r in bad:
        if r.get("status") == "failed":
            why = str(r.get("error", "")).rsplit(" (", 1)[0]  # without the source line
            reasons[why] = reasons.get(why, 0) + 1
    for why, n in sorted(reasons.items(), key=lambda kv: -kv[1]):
        lines.append(f"  failed x{n}: {why}")
    for r in bad[:limit]:
        lines.append(f"  {r.get('run_id')} ({r.get('scenario')}): {r['status']}: {r.get('error')}")
    if len(bad) > limit:
        lines.append(f"  ... and {len(bad) - limit} more (see the table's status and error)")
    return "\n".join(lines)


ENGINES = ("batch", "pool", "dask")


def sweep_command(args) -> int:
    spec = SweepSpec.load(
        args.spec, drive=getattr(args, "drive", None), plugins=getattr(args, "plugins", None) or ()
    )
    from notc_pin.scenarios.resolve import resolve_setup

    engine_name = getattr(args, "engine", "batch")
    if engine_name not in ENGINES:
        raise ConfigError(f"--engine must be one of {list(ENGINES)}, got {engine_name!r}")
    batch_size = getattr(args, "batch_size", None)
    if engine_name == "batch":
        batch_size = BATCH_SIZE if batch_size is None else batch_size
        if isinstance(batch_size, bool) or batch_size < 1:
            raise ConfigError(f"--batch-size must be an integer >= 1, got {batch_size!r}")
    elif batch_size is not None:
        raise ConfigError(f"--batch-size needs --engine batch (got --engine {engine_name})")
    else:
        batch_size = None
    if getattr(args, "save_runs", False) and engine_name != "batch":
        raise ConfigError("--save-runs needs --engine batch")
    scheduler, dask_local = getattr(args, "scheduler", None), getattr(args, "dask_local", None)
    if engine_name == "dask" and scheduler is None and dask_local is None:
        raise ConfigError("--engine dask needs --scheduler ADDRESS or --dask-local N")
    if engine_name == "pool" and (scheduler is not None or dask_local is not None):
        raise ConfigError("--engine pool runs on local processes: drop --scheduler/--dask-local")
    dask_timeout = getattr(args, "dask_timeout", None)
    if dask_timeout is not None and scheduler is None and dask_local is None:
        raise ConfigError("--dask-timeout needs --scheduler ADDRESS or --dask-local N")
    if dask_timeout is not None and not dask_timeout > 0:
        raise ConfigError(f"--dask-timeout must be > 0 s, got {dask_timeout:g}")
    max_runs = getattr(args, "max_runs", None)
    check_size(spec, max_runs)  # before anything is listed or started

    def log(m):
        print(m, file=sys.stderr, flush=True)

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    held = folder_lock(out, log)  # for the whole sweep: its check, its runs, its tables
    try:
        other_sweep(out, spec, overwrite=getattr(args, "overwrite", False))  # before all
        setup, notes = resolve_setup(spec_for(next(iter(spec.points(with_random=False)))))
        for line in [setup.lines()[0], *notes]:  # which set-up the sweep runs on, and why
            log(line)
        with make_engine(
            args.workers,
            scheduler,
            dask_local,
            preload=("notc_pin.apps.sweep",),
            dask_timeout=DASK_TIMEOUT_S if dask_timeout is None else dask_timeout,
            log=log,
        ) as engine:
            rows = run_sweep(
                spec,
                out,
                engine,
                limit=args.limit,
                progress=not args.no_progress,
                log=log,
                batch_size=batch_size,
                save_runs=getattr(args, "save_runs", False),
                overwrite=getattr(args, "overwrite", False),
                max_runs=max_runs,
                lock=False,
            )
    finally:
        held.release()
    failed = any(r.get("status") == "failed" for r in rows)
    diverged = any(r.get("status") == "diverged" for r in rows)
    return 1 if failed or (diverged and not getattr(args, "allow_diverged", False)) else 0
