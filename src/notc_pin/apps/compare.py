"""Comparison harness: every controller on every scenario, one metrics table and overlay plots.

``notc-pin compare --robot paper --scenarios all --controllers all --out DIR`` writes
``DIR/compare.csv``, ``DIR/compare.md`` and ``DIR/<scenario>.png`` (|q_d - q| and voltage of every
controller, per joint).

Engines (``engine``, ``--engine``): ``batch`` (the default) groups the rows into batches where
they are compatible, the rows of one controller over the scenarios that share the reference,
the timing and the rest of :func:`notc_pin.apps.runner.batch_key` (per-run disturbances,
payloads, friction and noise are allowed), runs each batch as one lockstep simulation
(:func:`notc_pin.sim.loop.iter_batch`: every run equals the same run alone to the bit; a group
whose controllers do not stack runs one by one) and spreads the batches over ``jobs``
processes (default: the cores this process may use). ``pool`` runs one row per task on
``jobs`` processes; ``serial`` runs one row after the other in this process (the reference,
and the fallback). The table is the same, byte for byte, whatever the engine, except its
wall-clock columns: ``wall_s`` is a row's simulation time and ``step_us`` its mean controller
step; for a row run in a batch, ``wall_s`` is the batch's wall time (simulation and metrics)
divided by its runs and ``step_us`` the batched controller's mean step divided by its runs
(each run's share); a row the batch engine ran alone has its own simulation and metrics time.

A folder holds one comparison: ``DIR/compare.spec.json`` (written before the first row) records
its identity, a hash of its rows' specs and its set-up; another comparison there is refused in
one line unless ``overwrite`` (``--overwrite``). Each finished row is appended (and flushed) to
``DIR/compare.rows.jsonl``, the resume log, and after each batch compare.csv and compare.md are
rewritten whole (temporary file, then rename) with the rows finished so far, in the table's
order. The same comparison again reads the rows already there and runs only the missing ones
(and, for their plots or ``--save-runs`` files, rows whose traces or files are missing; their
rows stay as recorded), so an interrupted comparison resumes and ends with the table an
uninterrupted one writes; with ``overwrite`` it starts afresh. The traces the plots need are
kept in ``DIR/.compare.traces/`` until every plot is written. A comparison holds the folder's
lock (:mod:`notc_pin.sim.locks`) for its whole life: a second one into the same folder waits
:data:`notc_pin.sim.locks.WAIT_S`, then is refused in one line.

Robots: ``paper`` (the 2-DOF arm of the paper), an example-robot-data name (``ur5``, ``panda``,
...: :func:`notc_pin.models.load_robot`) or a path to a fixed-base URDF; gears, motors, gains,
payload, friction and reference come from the one set-up of every command
(:func:`notc_pin.scenarios.setup.setup_for`).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import secrets
import shutil
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from notc_pin.apps.engines import BATCH_SIZE, EngineError, InProcess, LocalPool, cpu_count
from notc_pin.apps.resume_log import drop_torn_tail, read_records
from notc_pin.apps.runner import _run_config, _run_group, batch_key, scenario_metrics
from notc_pin.control import Controller, controller_names, get_entry
from notc_pin.errors import ConfigError
from notc_pin.scenarios.catalogue import NOISE_STD, SCENARIO_NAMES  # noqa: F401 (re-exported)
from notc_pin.scenarios.plugins import load_plugins
from notc_pin.scenarios.resolve import check_joints, resolve, resolve_setup
from notc_pin.scenarios.scenario import Scenario, build
from notc_pin.scenarios.setups import RobotSetup
from notc_pin.scenarios.spec import ExperimentSpec
from notc_pin.scenarios.windows import event_time as setup_event_time
from notc_pin.sim import locks, simulate
from notc_pin.sim.results import NEVER, Result, _atomic_write_text, csv_cell

COMPARED = ("ct", "notc", "notc-qv", "notc-noct", "pid", "ctc", "slotine-li")
"""The controllers a comparison runs by default ('all'): names of the controller registry."""

ENGINES = ("batch", "pool", "serial")
"""How a comparison runs its rows (``--engine``): batches on processes, one row per task on
processes, one row after the other in this process."""

WALL_COLUMNS = ("wall_s", "step_us")
"""The columns of compare.csv that are wall-clock times (they differ from run to run and from
engine to engine; every other cell is the same whatever the engine)."""

ROWS_FILE = "compare.rows.jsonl"
"""The resume log of a comparison folder: one JSON line per finished row."""

TRACES_DIR = ".compare.traces"
"""Where a comparison keeps each finished row's plot traces until its plots are written."""

BATCH_COST = 0.35
"""Rough cost of one more run in a batch, in runs alone (for spreading batches over workers
only: it never changes a result)."""


def compare_specs(
    robot: str = "paper",
    scenarios: Sequence[str] | None = None,
    controllers: Sequence[str] | None = None,
    *,
    setup: str | None = None,
    drive: str | None = None,
    duration: float | None = None,
    plugins=(),
    controller_params: Mapping[str, Mapping] | None = None,
    overrides: Mapping | None = None,
) -> list[ExperimentSpec]:
    """The specs of a comparison: the product of catalogue scenarios and controllers, each
    row ``<scenario>-<controller>`` the spec ``run SCENARIO --set controller=C`` builds
    (``overrides``: dotted keys for every row, ``controller_params`` per controller)."""
    sc_names = _names(scenarios, SCENARIO_NAMES, "scenario")
    ctl_names = _names(controllers, COMPARED, "controller", controller_names())
    params = dict(controller_params or {})
    return [
        ExperimentSpec(
            robot=robot,
            scenario=s,
            controller=c,
            setup=setup,
            drive=drive,
            duration=duration,
            overrides=dict(overrides or {})
            | {f"controller.{k}": v for k, v in (params.get(c) or {}).items()},
            plugins=tuple(plugins),
            name=f"{s}-{c}",
        )
        for s in sc_names
        for c in ctl_names
    ]


def _names(
    items: Sequence[str] | None,
    known: Sequence[str],
    what: str,
    allowed: Sequence[str] | None = None,
) -> list[str]:
    """Names from comma or space separated ``items``; 'all' means ``known``; other names must be
    in ``allowed`` (default ``known``)."""
    allowed = known if allowed is None else allowed
    if items is None:
        return list(known)
    out: list[str] = []
    for item in items:
        for name in str(item).split(","):
            name = name.strip()
            if not name:
                continue
            if name == "all":
                out.extend(n for n in known if n not in out)
            elif name not in allowed:
                raise ConfigError(f"unknown {what} {name!r}; choose from {list(allowed)} or 'all'")
            elif name not in out:
                out.append(name)
    if not out:
        raise ConfigError(f"no {what} given")
    return out


# ---------------------------------------------------------------------------------------------
# running


class TimedController(Controller):
    """Wraps a controller and measures the wall time of each ``step`` [s]; its optional hooks
    (``prepare``, ``applied``) are the inner controller's own."""

    def __init__(self, inner: Controller) -> None:
        super().__init__()
        self.inner = inner
        self.prepare = inner.prepare
        if hasattr(inner, "applied"):  # the loop looks for it and reads its signature
            self.applied = inner.applied
        self.nv = inner.nv
        self.signal_names = inner.signal_names
        self.scalar_signal_names = inner.scalar_signal_names
        self.compensation_signals = inner.compensation_signals
        self.signals = inner.signals
        self.total = 0.0
        self.calls = 0

    def reset(self) -> None:
        self.inner.reset()
        self.signals = self.inner.signals

    @classmethod
    def stack(cls, controllers: Sequence[TimedController]) -> TimedController:
        """The timed stack of the inner controllers (their class's ``stack``: a refusal is
        theirs); each of ``controllers`` gets it as ``batch_timer`` (the batch's step time)."""
        inner = type(controllers[0].inner).stack([c.inner for c in controllers])
        timed = cls(inner)
        timed.batch = inner.batch
        for c in controllers:
            c.batch_timer = timed
        return timed

    def step(self, t, q, v):
        t0 = time.perf_counter()
        out = self.inner.step(t, q, v)
        self.total += time.perf_counter() - t0
        self.calls += 1
        return out

    def describe(self) -> dict:
        return self.inner.describe()

    def mean_step_us(self, runs: int = 1) -> float:
        """The mean wall time of one ``step`` [us], divided by ``runs`` (a batch's share)."""
        return 1e6 * self.total / max(1, self.calls) / max(1, runs)


def event_time(sc: Scenario) -> float | None:
    """Time [s] of the scenario's step load or payload change, if any."""
    return setup_event_time(sc.disturbance, sc.payload)


def error_elimination_time(
    result: Result,
    t_event: float,
    tolerance: float = 0.1,
    band: float = 0.01,
    horizon: float = 1.4,
) -> float:
    """Time [s] after ``t_event`` from which |e_m - e_m before| (motor side) stays below
    max(``tolerance`` x its peak after the event, ``band`` [rad]) until ``t_event + horizon``;
    the worst joint; 0 if it never leaves the band; inf if it never comes back (an error that
    settles at a new level, as without integral action, is never eliminated)."""
    t = result.time
    em = result["em"]
    before = (t >= t_event - 0.1 - 1e-9) & (t < t_event - 1e-9)
    after = (t >= t_event - 1e-9) & (t < t_event + horizon - 1e-9)
    if not np.any(before) or not np.any(after):
        return math.nan
    dev = np.abs(em[after] - em[before].mean(axis=0))
    worst = 0.0
    for j in range(em.shape[1]):
        out = np.flatnonzero(dev[:, j] > max(tolerance * dev[:, j].max(), band))
        if out.size == 0:
            continue
        if out[-1] == dev.shape[0] - 1:
            return math.inf
        worst = max(worst, t[after][out[-1] + 1] - t_event)
    return worst


def run_one(sc: Scenario, save: str | None = None, traces: bool = True) -> dict:
    """Run one resolved row alone; returns the table row and (``traces``) the plot traces
    (``save``: a folder the row's result is written to, as ``run`` writes it). A cell without
    a value (the scenario has no such event, or the run could not give the metric) is None."""
    b = build(sc)
    ctl = TimedController(b.controller)
    wall0 = time.perf_counter()
    res = simulate(
        b.plant, ctl, b.reference, b.settings, config=_run_config(sc, b), **b.loop_options
    )
    wall = time.perf_counter() - wall0
    res.metrics = scenario_metrics(sc, res, b.reference)  # the row: on every control row
    if save is not None:
        res.every(sc.log_every).save(save, sc.name)
    return _outcome(sc, res, ctl.mean_step_us(), wall, traces)


def _outcome(sc: Scenario, res: Result, step_us: float | None, wall: float | None, traces: bool):
    """The table row of a run's full-rate result with its metrics (and its plot traces)."""
    err = res["q_des"] - res["q"]
    t = res.time
    T = float(t[-1])
    late = t >= T - 0.5 - 1e-9
    te = event_time(sc)
    m = res.metrics
    row = {
        "status": res.status,
        "rms_err_rad": float(np.sqrt(np.mean(err**2, axis=0)).max()),
        "max_err_rad": float(np.abs(err).max()),
        "ss_err_rad": float(np.abs(err[late]).mean(axis=0).max()),
        "torque_elim_s": over_joints(m, "elimination_time_s", max),
        "error_elim_s": None if te is None or te >= T else _value(error_elimination_time(res, te)),
        "rms_V": float(np.sqrt(np.mean(res["voltage"] ** 2, axis=0)).max()),
        "peak_V": float(np.abs(res["voltage"]).max()),
        "energy_J": over_joints(m, "electrical_energy_J", sum),
        "copper_J": over_joints(m, "copper_loss_J", sum),
        "iae_rad_s": over_joints(m, "iae_rad_s", max),
        "step_us": step_us,
        "clipped_s": over_joints(m, "saturated_time_s", max),
        "peak_cmd_V": float(np.abs(res["v_cmd"]).max()) if "v_cmd" in res else None,
        "wall_s": wall,
        "message": res.message,
    }
    out = {"row": row}
    if traces:
        out.update(t=t, err=err, voltage=res["voltage"], joints=list(res.joint_names))
    return out


def over_joints(metrics: Mapping, key: str, how: Callable = max) -> float | None:
    """A per-joint metric as one table cell: ``how`` (max: the worst joint; sum: the total)
    over the joints; None when the run has no such metric or it is null."""
    values = metrics.get(key)
    if values is None or any(v is None for v in values):
        return None
    return float(how(float(v) for v in values))


def _value(x: float) -> float | None:
    return None if math.isnan(x) else float(x)


SPEC_FILE = "compare.spec.json"
"""The file of a comparison folder that records which comparison it holds."""


def comparison_identity(specs: Sequence[ExperimentSpec], setup: RobotSetup) -> dict:
    """What makes a comparison this one: its rows' specs (``spec.to_dict()``, in order) and the
    set-up they run on; ``hash`` is the SHA-256 (16 hex) of both."""
    record = {"rows": [spec.to_dict() for spec in specs], "setup": setup.name}
    text = json.dumps(record, sort_keys=True, default=str)
    return {
        "format_version": 1,
        "hash": hashlib.sha256(text.encode("utf-8")).hexdigest()[:16],
        "setup": setup.name,
        "rows": [f"{spec.scenario}-{spec.controller}" for spec in specs],
        "specs": record["rows"],
    }


def claim_folder(out: str | Path, identity: Mapping, overwrite: bool = False) -> None:
    """Make ``out`` the folder of the comparison ``identity`` (write its ``compare.spec.json``).
    A folder holding another comparison (another hash, or compare.csv / compare.md /
    compare.rows.jsonl without a readable compare.spec.json) is refused in one line, unless
    ``overwrite``: then the other comparison's tables, resume log, traces, plots and saved runs
    are removed first. The same comparison is kept (:func:`compare` resumes it)."""
    out = Path(out)
    path = out / SPEC_FILE
    old = None
    if path.is_file():
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            old = {}
        if not isinstance(old, dict):
            old = {}
    tables = [out / "compare.csv", out / "compare.md", out / ROWS_FILE]
    if old is None and not any(p.exists() for p in tables):
        pass  # a fresh folder (or one without a comparison)
    elif old is not None and old.get("hash") == identity["hash"]:
        pass  # the same comparison: its files are replaced
    elif not overwrite:
        what = (
            f"another comparison (hash {old.get('hash')}, rows {_rows_text(old.get('rows'))}; "
            f"this one {identity['hash']}, rows {_rows_text(identity['rows'])})"
            if old
            else "a comparison of unknown rows (compare.csv or compare.md without a readable "
            f"{SPEC_FILE})"
        )
        raise ConfigError(
            f"{out} holds {what}; give another --out, or pass --overwrite to replace it"
        )
    else:  # replace: the other comparison's outputs go, so none is left beside the new one
        rows = [str(r) for r in (old or {}).get("rows") or []]
        scen = {
            str(s.get("scenario")) for s in (old or {}).get("specs") or [] if isinstance(s, dict)
        }
        victims = [*tables, *(out / f"{name}.png" for name in scen)]
        victims += [out / "runs" / f"{r}{ext}" for r in rows for ext in (".csv", ".json")]
        for victim in victims:
            if victim.is_file() and victim.parent.resolve() in (
                out.resolve(),
                (out / "runs").resolve(),
            ):
                victim.unlink()
        _remove_traces(out)
    _atomic_write_text(path, json.dumps(dict(identity), indent=2, sort_keys=True) + "\n")


def _remove_traces(out: Path) -> None:
    """Remove the plot traces a comparison keeps in ``out`` (:data:`TRACES_DIR`), if any."""
    folder = out / TRACES_DIR
    if folder.is_dir() and not folder.is_symlink():
        shutil.rmtree(folder, ignore_errors=True)


def _rows_text(rows) -> str:
    rows = [str(r) for r in rows or []]
    return ", ".join(rows[:4]) + (f" and {len(rows) - 4} more" if len(rows) > 4 else "")


COLUMNS = (
    ("rms_err_rad", "RMS err [rad]"),
    ("max_err_rad", "max err [rad]"),
    ("ss_err_rad", "late err [rad]"),
    ("torque_elim_s", "torque elim. [s]"),
    ("error_elim_s", "error elim. [s]"),
    ("rms_V", "RMS V [V]"),
    ("peak_V", "peak V [V]"),
    ("energy_J", "energy [J]"),
    ("copper_J", "copper [J]"),
    ("iae_rad_s", "IAE [rad s]"),
    ("step_us", "step [us]"),
)
"""compare.csv and compare.md: (key, heading). Errors, times and voltages are the worst joint;
energy (electrical_energy_J, the integral of V i) and copper (copper_loss_J, of R i^2) are
summed over the joints, the drives' total; IAE (iae_rad_s) is the worst joint (docs/metrics.md)."""


DRIVE_COLUMNS = ("clipped_s", "peak_cmd_V")
"""compare.csv only: the time [s] the drive clipped the command (worst joint; empty without a
supply) and the peak |v_cmd| [V] (empty when the loop logs no command)."""


def _fmt(key: str, x: float | None) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    if isinstance(x, float) and math.isinf(x):
        return NEVER
    if key in ("rms_V", "peak_V"):
        return f"{x:.2f}"
    if key in ("energy_J", "copper_J"):
        return f"{x:#.4g}"
    if key == "step_us":
        return f"{x:.0f}"
    if key.endswith("elim_s"):
        return f"{x:.3f}"
    return f"{x:.2e}"


def _csv(x) -> str:
    """A compare.csv cell: every digit of a number, ``never`` for inf, empty for no value."""
    if x is None:
        return ""
    return csv_cell(x) if isinstance(x, float) else str(x)


def compare(
    robot: str = "paper",
    scenarios: Sequence[str] | None = None,
    controllers: Sequence[str] | None = None,
    out: str | Path = "compare",
    duration: float | None = None,
    jobs: int | None = None,
    log: Callable[[str], None] | None = None,
    plots: bool = True,
    setup_log: Callable[[str], None] | None = None,
    controller_params: Mapping[str, Mapping] | None = None,
    setup: str | None = None,
    drive: str | None = None,
    plugins=(),
    overrides: Mapping | None = None,
    save_runs: bool = False,
    overwrite: bool = False,
    engine: str = "batch",
    progress: bool = False,
    batch_size: int = BATCH_SIZE,
) -> list[dict]:
    """Run every controller on every scenario; write compare.csv, compare.md and plots to ``out``.

    Each row is the spec of :func:`compare_specs`, resolved by the one resolver. Returns the
    table rows (dicts with ``scenario``, ``controller`` and the metric columns).
    Errors are joint-side (q_d - q, true q), the largest over the joints; "late err" is the mean
    |q_d - q| over the last 0.5 s; "torque elim." is the paper's disturbance elimination time
    (:func:`notc_pin.analysis.metrics.elimination_time`), "error elim." :func:`error_elimination_time`
    after the step or payload change; voltages are the largest over the joints; "energy" and
    "copper" are the electrical energy and copper loss summed over the joints, "IAE" the worst
    joint's (:data:`COLUMNS`); "step" is the mean wall time of one controller step (a row run
    in a batch: its share of the batch's, see the module docstring); a cell without a value is
    None (empty in compare.csv, "-" in compare.md). ``setup_log`` gets the set-up (one line
    per joint) once the inputs are checked. ``controller_params`` maps a controller name to
    parameter changes (e.g. ``{"slotine-li": {"gamma": 20.0}}``); ``overrides``: dotted keys
    for every row; ``save_runs``: also write each row's result to
    ``out/runs/<scenario>-<controller>``.

    ``engine``: one of :data:`ENGINES` (module docstring); ``jobs``: processes of ``batch`` and
    ``pool`` (default: the cores this process may use); ``batch_size``: most runs per batch;
    ``progress``: one progress bar (stderr) for the whole comparison; ``log``: a line before
    and after the runs (and one per row without ``progress``).
    ``out`` holds one comparison (:func:`claim_folder`): another one there is refused before any
    run unless ``overwrite``; the same one resumes (module docstring), from the start with
    ``overwrite``.
    """
    if engine not in ENGINES:
        raise ConfigError(f"--engine must be one of {list(ENGINES)}, got {engine!r}")
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise ConfigError(f"--jobs must be an integer >= 1, got {jobs!r}")
    if engine == "serial" and jobs not in (None, 1):
        raise ConfigError(
            f"--engine serial runs one row after the other in this process: drop --jobs {jobs} "
            "(or use --engine batch or pool)"
        )
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise ConfigError(f"batch_size must be an integer >= 1, got {batch_size!r}")
    workers = 1 if engine == "serial" else (cpu_count() if jobs is None else jobs)
    specs = compare_specs(
        robot,
        scenarios,
        controllers,
        setup=setup,
        drive=drive,
        duration=duration,
        plugins=plugins,
        controller_params=controller_params,
        overrides=overrides,
    )
    for spec in specs:  # what the robot's joints refuse, before its set-up is designed
        try:
            check_joints(spec)
        except ConfigError as exc:
            raise ConfigError(
                f"scenario {spec.scenario!r}, controller {spec.controller!r}: {exc}"
            ) from None
    robot_setup, notes = resolve_setup(specs[0])
    asked = [n.strip() for item in (scenarios or ["all"]) for n in str(item).split(",")]
    if "all" in asked:  # 'all': the catalogue scenarios this arm runs (named ones are kept)
        from notc_pin.scenarios.catalogue import entry

        left_out = {}
        for spec in specs:
            why = entry(spec.scenario).unavailable(robot_setup)
            if why is not None and spec.scenario not in asked:
                left_out[spec.scenario] = why
        specs = [spec for spec in specs if spec.scenario not in left_out]
        notes += [f"scenario {n!r} left out of 'all': {why}" for n, why in left_out.items()]
    rows_in: list[_Row] = []
    for spec in specs:  # every row resolved here: a bad input fails in one line, before any run
        try:
            sc = resolve(spec)
        except ConfigError as exc:
            raise ConfigError(
                f"scenario {spec.scenario!r}, controller {spec.controller!r}: {exc}"
            ) from None
        rows_in.append(_Row(len(rows_in), sc, spec.scenario, spec.controller))
    identity = comparison_identity(specs, robot_setup)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    held = _folder_lock(out, log)  # for the whole comparison: its check, runs, tables, plots
    try:
        claim_folder(out, identity, overwrite)
        if setup_log is not None:
            setup_log("\n".join([*robot_setup.lines(), *notes]))
        return _compare(
            rows_in,
            out,
            identity["hash"],
            robot_setup,
            engine,
            workers,
            batch_size,
            plots,
            save_runs,
            overwrite,
            progress,
            log,
            plugins,
        )
    finally:
        held.release()


class _Row:
    """One row of a comparison: its place in the table, scenario and names."""

    __slots__ = ("k", "sc", "scenario", "controller")

    def __init__(self, k: int, sc: Scenario, scenario: str, controller: str) -> None:
        self.k, self.sc, self.scenario, self.controller = k, sc, scenario, controller

    @property
    def name(self) -> str:
        return f"{self.scenario}-{self.controller}"


def _folder_lock(out: Path, log: Callable[[str], None] | None) -> locks.Lock:
    """The lock of the comparison folder ``out``: at once if free, else after a line to ``log``
    and a wait of up to :data:`notc_pin.sim.locks.WAIT_S` (then a one-line ConfigError)."""
    what = f"compare folder {out}"
    try:
        return locks.Lock(out, what, 0.0, folder=True)
    except ConfigError:
        if log is not None:
            log(f"{what} is in use by another comparison; waiting up to {locks.WAIT_S:g} s")
    return locks.Lock(out, what, locks.WAIT_S, folder=True)


def _compare(
    rows_in: list[_Row],
    out: Path,
    spec_hash: str,
    robot_setup: RobotSetup,
    engine_name: str,
    workers: int,
    batch_size: int,
    plots: bool,
    save_runs: bool,
    overwrite: bool,
    progress: bool,
    log: Callable[[str], None] | None,
    plugins: Sequence[str] = (),
) -> list[dict]:
    """The runs, tables and plots of :func:`compare`, holding the folder's lock."""
    book = _Book(out, spec_hash, rows_in, robot_setup, plots, log if not progress else None)
    remove_temps(out)  # of a comparison killed while writing its files (we hold the lock)
    if overwrite:  # the same comparison from the start (another one was removed by the claim)
        book.log_path.unlink(missing_ok=True)
        _remove_traces(out)
    drop_torn_tail(book.log_path)
    book.read()
    todo = [r for r in rows_in if r.k not in book.rows]
    scen_names = list(dict.fromkeys(r.scenario for r in rows_in))
    drawn: set[str] = set()  # the scenarios whose plots are drawn (again)
    refill: list[_Row] = []  # rows done before, run again for their traces or files
    if plots:
        fresh = {r.scenario for r in todo}
        drawn = {s for s in scen_names if s in fresh or not (out / f"{s}.png").is_file()}
        for r in rows_in:
            if r.k in book.rows and r.scenario in drawn and not book.load_trace(r):
                refill.append(r)
    save_dir = out / "runs" if save_runs else None
    if save_dir is not None:
        again = {r.k for r in refill}
        refill += [
            r for r in rows_in if r.k in book.rows and r.k not in again and not _saved(save_dir, r)
        ]
    book.refill = {r.k for r in refill}
    to_run = sorted(todo + refill, key=lambda r: r.k)
    if to_run:
        t0 = time.perf_counter()
        tasks, planned = _plan(to_run, engine_name, workers, batch_size)
        n = min(workers, len(tasks))
        preload = ("notc_pin.apps.compare", *(("notc_pin.analysis.plots",) if plots else ()))
        eng = LocalPool(n, preload=preload) if n > 1 else InProcess()
        if log is not None:
            log(
                f"compare: {len(rows_in)} rows, {len(book.rows)} already done, {len(todo)} to "
                "run" + (f" and {len(refill)} again for their traces or files" if refill else "")
                + f" {_where(eng)}, {_tasks_text(engine_name, tasks)}"
            )  # fmt: skip
        save = None if save_dir is None else str(save_dir)
        # a worker imports nothing of this process's registrations: it loads the plugins itself
        files = tuple(dict.fromkeys(str(Path(f).resolve()) for f in plugins))
        work = [([(r.k, r.sc, r.controller) for r in t], save, plots, files) for t in tasks]
        fn = _batch_task if engine_name == "batch" else _row_task
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(to_run), unit="run", desc="compare", smoothing=0.1,
                       file=sys.stderr, mininterval=0.5)  # fmt: skip
        groups: list[dict] = []
        try:
            with eng, open(book.log_path, "a", encoding="utf-8") as f:
                for result in eng.map_unordered(fn, work, label=_task_label(rows_in)):
                    book.take(result["entries"], f)
                    groups += result["groups"]
                    if bar is not None:
                        bar.update(len(result["entries"]))
                        bar.set_postfix(not_ok=book.n_bad, refresh=False)
                if bar is not None:
                    bar.close()
                if log is not None:
                    log(_groups_text(len(to_run), planned, groups, time.perf_counter() - t0))
                table = book.finish(scen_names, drawn, eng)  # the plots on the workers too
        except EngineError as exc:
            raise EngineError(f"{exc}. {_kept(len(book.rows), book.log_path)}") from None
        finally:
            if bar is not None:
                bar.close()
        return table
    if log is not None:
        log(f"compare: all {len(rows_in)} rows already done in {out}: nothing to run")
    return book.finish(scen_names, drawn, None)


class _Book:
    """The rows of a comparison folder: those of its resume log, and the new ones as they
    come (each appended to the log and flushed; the tables rewritten after each task)."""

    def __init__(self, out, spec_hash, rows_in, setup, plots, log) -> None:
        self.out, self.hash, self.rows_in, self.setup = out, spec_hash, rows_in, setup
        self.plots, self.log = plots, log
        self.log_path = out / ROWS_FILE
        self.rows: dict[int, dict] = {}  # table position -> row
        self.traces: dict[int, dict] = {}
        self.refill: set[int] = set()  # rows run again for their traces or files only
        self.n_bad = 0

    def read(self) -> None:
        """The rows of this comparison in its resume log (another's, or unknown rows, are
        ignored)."""
        by_name = {r.name: r for r in self.rows_in}
        for rec in read_log(self.log_path):
            r = by_name.get(rec.get("name"))
            if r is not None and rec.get("hash") == self.hash and isinstance(rec.get("row"), dict):
                self.rows[r.k] = self._row(r, rec["row"])

    def load_trace(self, r: _Row) -> bool:
        trace = _load_trace(self.out, r.name)
        if trace is not None:
            self.traces[r.k] = trace
        return trace is not None

    @staticmethod
    def _row(r: _Row, cells: Mapping) -> dict:
        return {"scenario": r.scenario, "controller": r.controller} | dict(cells)

    def finish(self, scen_names: list[str], drawn: set[str], eng) -> list[dict]:
        """Write the whole table, then the plots of the scenarios ``drawn`` (on the workers of
        ``eng``, a process pool, else here); the table's rows."""
        table = [self.rows[r.k] for r in self.rows_in]
        _write_tables(table, self.out, self.setup)
        if not self.plots:
            return table
        jobs = [
            (
                s,
                [(r.controller, self.traces[r.k]) for r in self.rows_in if r.scenario == s],
                self.out / f"{s}.png",
                self.setup.name,
            )
            for s in scen_names
            if s in drawn
        ]
        if isinstance(eng, LocalPool) and len(jobs) > 1:
            for _ in eng.map_unordered(_plot_task, jobs, label=lambda j: f"the plot of {j[0]}"):
                pass
        else:
            for job in jobs:
                _plot(*job)
        if all((self.out / f"{s}.png").is_file() for s in scen_names):
            _remove_traces(self.out)  # every plot is written: the traces are of no more use
        return table

    def take(self, entries, f) -> None:
        """Record a task's rows (``entries``: (position, outcome or exception)); then raise
        the first error among them."""
        error = None
        for k, o in entries:
            r = self.rows_in[k]
            if isinstance(o, BaseException):
                error = error or (r, o)
                continue
            if self.plots and "t" in o:
                self.traces[k] = _trace(o)
                _save_trace(self.out, r.name, self.traces[k])
            if k in self.refill:
                continue  # its row is in the log already: it stays as recorded
            line = {"hash": self.hash, "name": r.name, "row": o["row"]}
            f.write(json.dumps(line, sort_keys=True) + "\n")
            f.flush()
            row = self.rows[k] = self._row(r, o["row"])
            self.n_bad += row["status"] != "ok"
            if self.log is not None:
                why = "" if row["status"] == "ok" else f" {row['status']}: {row['message']}"
                self.log(f"  {r.scenario} / {r.controller}: {row['wall_s']:.1f} s{why}")
        _write_tables([self.rows[k] for k in sorted(self.rows)], self.out, self.setup)
        if error is not None:
            _raise_row_error(*error, len(self.rows), self.log_path)


def _raise_row_error(r: _Row, exc: BaseException, done: int, log_path: Path) -> None:
    """Raise the error a row's run raised: a ConfigError in one line naming the row (and what
    is kept), any other as it came (as the serial path raises it)."""
    if isinstance(exc, ConfigError):
        raise ConfigError(
            f"scenario {r.scenario!r}, controller {r.controller!r}: {exc}. " + _kept(done, log_path)
        ) from None
    raise exc


def _kept(done: int, log_path: Path) -> str:
    """What an interrupted comparison keeps, for its error line."""
    if not done:
        return "No row had finished: the same command starts the comparison again"
    rows = "The finished row is" if done == 1 else f"The {done} finished rows are"
    return f"{rows} kept in {log_path}: run the same command again to resume"


def _task_label(rows_in):
    def label(task) -> str:
        items = task[0]
        names = [rows_in[k].name for k, _, _ in items]
        return f"row {names[0]}" if len(names) == 1 else f"rows {', '.join(names)} (a batch)"

    return label


# --- planning the tasks ----------------------------------------------------------------------
def _has_batched_form(controller: Controller) -> bool:
    """Whether the controller's class has its own :meth:`Controller.stack` (scheduling only: a
    class that has one may still refuse a batch, and then its runs go one by one)."""
    own = getattr(type(controller).stack, "__func__", None)
    return own is not None and own is not Controller.stack.__func__


def _plan(to_run: list[_Row], engine: str, workers: int, batch_size: int):
    """The tasks of the engine (lists of rows) and the planned groups (for the log).

    ``serial`` and ``pool``: one row per task, in table order. ``batch``: rows of one
    controller with one :func:`~notc_pin.apps.runner.batch_key` form a group (at most
    ``batch_size`` rows per task); a group whose controller class has no batched form, or a
    row that cannot be batched, goes in tasks of one row (they spread over the workers); while
    there are fewer tasks than workers the largest batch is halved; the tasks go out largest
    first. Which rows share a task never changes a row (every run equals its run alone)."""
    if engine != "batch":
        return [[r] for r in to_run], []
    from notc_pin.scenarios.scenario import build

    groups: dict[tuple, list[_Row]] = {}
    batched: dict[tuple, bool] = {}
    planned = []
    for r in to_run:
        try:
            b = build(r.sc)
            key = batch_key(b)
            stacks = key is not None and _has_batched_form(b.controller)
        except Exception:  # it fails again in its task, and is reported there
            key, stacks = None, False
        gk = (r.controller, key) if key is not None else (r.controller, None, r.k)
        groups.setdefault(gk, []).append(r)
        batched[gk] = stacks
    tasks: list[list[_Row]] = []
    for gk, items in groups.items():
        planned.append({"controller": gk[0], "runs": len(items), "stacks": batched[gk]})
        if batched[gk] and len(items) > 1:
            tasks += [items[i : i + batch_size] for i in range(0, len(items), batch_size)]
        else:
            tasks += [[r] for r in items]
    while len(tasks) < workers:
        big = max((t for t in tasks if len(t) > 1), key=len, default=None)
        if big is None:
            break
        tasks.remove(big)
        half = (len(big) + 1) // 2
        tasks += [big[:half], big[half:]]
    tasks.sort(key=lambda t: -_cost(t))  # stable: table order among equals
    return tasks, planned


def _cost(task: list) -> float:
    return 1.0 + BATCH_COST * (len(task) - 1)


def _tasks_text(engine: str, tasks: list[list[_Row]]) -> str:
    if engine != "batch":
        return f"one row per task ({len(tasks)} tasks)"
    sizes = sorted((len(t) for t in tasks if len(t) > 1), reverse=True)
    alone = sum(1 for t in tasks if len(t) == 1)
    text = f"{len(sizes)} batch{'es' if len(sizes) != 1 else ''}"
    if sizes:
        text += f" ({' + '.join(map(str, sizes))} runs)"
    return text + f" and {alone} run{'s' if alone != 1 else ''} alone"


def _where(eng) -> str:
    if isinstance(eng, InProcess):
        return "in this process"
    return f"on {eng.workers} worker processes"


def _groups_text(ran: int, planned: list[dict], groups: list[dict], wall: float) -> str:
    """One line: how the rows ran (in batches, one by one and why), and the wall time."""
    stacked = [g for g in groups if g["batched"]]
    refused: dict[str, list] = {}
    for g in groups:
        if g["refusal"] is not None:
            refused.setdefault(g["controller"], []).append(g)
    text = f"compare: {ran} runs in {wall:.1f} s"
    if not planned:
        return text
    n_b = sum(g["runs"] for g in stacked)
    text += f"; {n_b} in {len(stacked)} batch{'es' if len(stacked) != 1 else ''}"
    if stacked:
        names = dict.fromkeys(g["controller"] for g in stacked)
        text += f" ({', '.join(names)})"
    alone = [p for p in planned if not p["stacks"] and p["runs"] > 1]
    if alone:
        text += "; one by one, no batched form: " + ", ".join(
            f"{p['controller']} ({p['runs']} runs)" for p in alone
        )
    for name, gs in refused.items():
        why = gs[0]["refusal"]
        why = why if len(why) <= 120 else why[:117] + "..."
        text += f"; one by one, refused: {name} ({sum(g['runs'] for g in gs)} runs: {why})"
    singles = sum(1 for p in planned if p["runs"] == 1)
    if singles:
        text += (
            f"; {singles} alone (no other row of its controller shares its reference and timing)"
        )
    return text


# --- the tasks (run in the workers) ----------------------------------------------------------
def _row_task(task) -> dict:
    """Rows run one by one (:func:`run_one`); an error is returned, never raised."""
    items, save, traces, files = task
    load_plugins(files)
    entries = []
    for k, sc, _ in items:
        try:
            entries.append((k, run_one(sc, save, traces)))
        except Exception as exc:
            entries.append((k, exc))
    return {"entries": entries, "groups": []}


def _batch_task(task) -> dict:
    """Rows run in batches where they stack (:func:`notc_pin.apps.runner._run_group`, every
    control row kept); the table rows, traces and how each group ran; errors are returned."""
    from notc_pin.scenarios.scenario import build

    items, save, traces, files = task
    load_plugins(files)
    entries: list = []
    groups: dict[tuple, list] = {}
    for k, sc, cname in items:
        try:
            b = build(sc)
            key = batch_key(b)  # of the controller itself, before it is timed
        except Exception as exc:
            entries.append((k, exc))
            continue
        b.controller = TimedController(b.controller)
        gk = (cname, key) if key is not None else (cname, None, k)
        groups.setdefault(gk, []).append((k, sc, b))
    info = []
    for gk, group in groups.items():
        entries += _run_one_group(group, save, traces, info, gk[0])
    return {"entries": entries, "groups": info}


def _run_one_group(group, save, traces, info, cname) -> list:
    """Run one group ((position, scenario, built) sharing a batch key) as one batch, or one
    by one where its controllers refuse to stack; (position, outcome or exception) per row,
    and how the group ran appended to ``info``."""
    refusal: list[str] = []
    scen = {k: (sc, b) for k, sc, b in group}
    out, finished = [], []
    sim = 0.0  # the batch's time in the simulation and metrics (not in saving files)
    last = time.perf_counter()
    with np.errstate(all="ignore"):  # no warnings of a diverging run: the loop stops it
        for k, res in _run_group(group, 1, thin=False, refused=refusal.append):
            now = time.perf_counter()
            sim += now - last
            if isinstance(res, Exception):
                out.append((k, res))
                last = time.perf_counter()
                continue
            sc, b = scen[k]
            try:
                o = _outcome(sc, res, b.controller.mean_step_us(), now - last, traces)
                if save is not None:
                    res.every(sc.log_every).save(save, sc.name)
            except Exception as exc:
                o = exc
            del res
            out.append((k, o))
            if not isinstance(o, Exception):
                finished.append(o)
            last = time.perf_counter()
    batched = len(group) > 1 and not refusal
    timer = getattr(group[0][2].controller, "batch_timer", None)
    if batched and timer is not None:  # every run's share of the batch
        for o in finished:
            o["row"]["wall_s"] = sim / len(group)
            o["row"]["step_us"] = timer.mean_step_us(len(group))
    info.append(
        {
            "controller": cname,
            "runs": len(group),
            "batched": batched,
            "refusal": refusal[0] if refusal else None,
        }
    )
    return out


# --- the folder: resume log, traces, temporary files ------------------------------------------
read_log = read_records
"""The records of a resume log (:data:`ROWS_FILE`): :func:`~notc_pin.apps.resume_log.read_records`."""


TEMP_RE = re.compile(
    r"^\.(compare\.csv|compare\.md|compare\.spec\.json|[^/]+\.png)\.[^/]*\.tmp(\.png)?$"
)
"""The temporary files a comparison writes in its folder (tables, identity, plots)."""


def remove_temps(out: Path) -> list[Path]:
    """Remove what killed writes of a comparison's tables, identity and plots left in ``out``
    (call it holding the folder's lock); returns them."""
    try:
        names = sorted(n for n in os.listdir(out) if TEMP_RE.match(n))
    except OSError:
        return []
    for name in names:
        (out / name).unlink(missing_ok=True)
    return [out / n for n in names]


def _trace(o: Mapping) -> dict:
    return {"t": o["t"], "err": o["err"], "voltage": o["voltage"], "joints": list(o["joints"])}


def _save_trace(out: Path, name: str, trace: Mapping) -> None:
    folder = out / TRACES_DIR
    folder.mkdir(exist_ok=True)
    path = folder / f"{name}.npz"
    tmp = folder / f".{name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
    try:
        with open(tmp, "wb") as f:
            np.savez(
                f,
                t=trace["t"],
                err=trace["err"],
                voltage=trace["voltage"],
                joints=np.array(trace["joints"], dtype=str),
            )
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _load_trace(out: Path, name: str) -> dict | None:
    path = out / TRACES_DIR / f"{name}.npz"
    try:
        with np.load(path, allow_pickle=False) as d:
            return {
                "t": d["t"],
                "err": d["err"],
                "voltage": d["voltage"],
                "joints": [str(j) for j in d["joints"]],
            }
    except (OSError, ValueError, KeyError, EOFError):
        return None


def _saved(folder: Path, r: _Row) -> bool:
    """Whether ``folder`` holds the row's saved result whole (its JSON readable, its CSV's
    SHA-256 the one the JSON records)."""
    from notc_pin.sim.results import read_metadata

    stem = folder / r.sc.name
    try:
        meta = read_metadata(stem.with_name(stem.name + ".json"))
        raw = stem.with_name(stem.name + ".csv").read_bytes()
    except (ConfigError, OSError):
        return False
    return hashlib.sha256(raw).hexdigest() == meta.get("csv_sha256")


def _write_tables(rows: list[dict], out: Path, setup: RobotSetup) -> None:
    keys = ["scenario", "controller", "status", *[k for k, _ in COLUMNS], *DRIVE_COLUMNS]
    keys += ["wall_s", "message"]
    lines = [",".join(keys)]
    for r in rows:
        cells = [_csv(r[k]) for k in keys[:-1]]
        msg = str(r.get("message", "")).replace('"', "'")
        lines.append(",".join([*cells, f'"{msg}"' if msg else ""]))
    _atomic_write_text(out / "compare.csv", "\n".join(lines) + "\n")
    md = [
        f"# Comparison on robot `{setup.name}`",
        "",
        "Errors joint side, q_d - q [rad], largest over joints; late err = mean |q_d - q| over "
        "the last 0.5 s; torque elim. = the paper's disturbance elimination time (disturbance "
        "torque on the motor back within 5 % of the step around the level it settles to in "
        "the step's reference segment, metrics.elimination_time, step scenarios); error "
        "elim. = time after the event (step or payload) until "
        "|e_m - e_m before| (motor side) stays below max(10 % of its peak, 0.01 rad), "
        "'never' = not within 1.4 s; worst "
        "joint; voltages largest over joints; energy = integral of V i, copper = integral of "
        "R i^2, summed over joints; IAE = integral of |q_d - q|, worst joint (trapezoid rule "
        "over the logged samples, whole run; docs/metrics.md); '-' = no value (no such event, "
        "or a run that ended early); step = controller wall time per control step "
        "(includes sampling the reference; a row run in a batch: the batch's step divided by "
        "its runs).",
        "",
        "| scenario | controller | " + " | ".join(h for _, h in COLUMNS) + " |",
        "|---|---|" + "---|" * len(COLUMNS),
    ]
    for r in rows:
        cells = [_fmt(k, r[k]) for k, _ in COLUMNS]
        name = r["controller"] + (
            "" if r["status"] == "ok" else f" ({r['status']}: {r.get('message', '')})"
        )
        md.append(f"| {r['scenario']} | {name} | " + " | ".join(cells) + " |")
    used = sorted({r["controller"] for r in rows})
    descr = "\n".join(f"- `{k}`: {get_entry(k).description}" for k in used)
    text = "\n".join(md) + "\n\n" + diverged_summary(rows) + "Set-up:\n\n```\n"
    text += "\n".join(setup.lines()) + "\n```\n\nControllers:\n" + descr + "\n"
    _atomic_write_text(out / "compare.md", text)


def diverged_summary(rows: list[dict]) -> str:
    """One line per run that did not end 'ok' (its reason: signal, joint, time), or ''."""
    bad = [r for r in rows if r["status"] != "ok"]
    if not bad:
        return ""
    lines = [f"{len(bad)} of {len(rows)} runs did not end ok:"]
    lines += [
        f"- {r['scenario']} / {r['controller']}: {r['status']}: {r.get('message', '')}" for r in bad
    ]
    return "\n".join(lines) + "\n\n"


def _plot_task(job) -> Path:
    """:func:`_plot` on a worker: ``job`` = its arguments; the path written."""
    _plot(*job)
    return job[2]


def _plot(scenario: str, traces, path: Path, robot: str) -> None:
    from notc_pin.analysis import plots

    plt = plots.plt
    nv = traces[0][1]["err"].shape[1]
    fig, axes = plt.subplots(nv, 2, figsize=(11, 2.2 * nv + 0.8), sharex=True, squeeze=False)
    for c, o in traces:
        t = o["t"]
        for j in range(nv):
            axes[j, 0].semilogy(t, np.abs(o["err"][:, j]) + 1e-9, lw=0.8, label=c)
            axes[j, 1].plot(t, o["voltage"][:, j], lw=0.8, label=c)
    joints = traces[0][1]["joints"]
    for j in range(nv):
        axes[j, 0].set_ylabel(f"|q_d - q| [rad]\n{joints[j]}")
        axes[j, 1].set_ylabel("voltage [V]")
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    axes[-1, 1].set_xlabel("time [s]")
    axes[0, 1].legend(fontsize=7, loc="best")
    fig.suptitle(f"{robot}: scenario '{scenario}'")
    fig.tight_layout()
    # whole or not at all: a temporary PNG beside it, renamed over it
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp.png")
    try:
        plots.save(fig, tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def markdown_table(path: str | Path) -> str:
    """The Markdown table written by :func:`compare` (for reports)."""
    return Path(path).read_text()
