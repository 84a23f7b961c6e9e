"""Command line: ``notc-pin reproduce | run | view | compare | scenarios | bench | sweep``.

Errors in the input are printed on one line and exit with status 2; ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
import warnings
from pathlib import Path

from notc_pin.apps.engines import BATCH_SIZE, EngineError
from notc_pin.errors import ConfigError, SimulationDiverged

_QUIET = {"on": False}  # --quiet: no output but errors (set by main for one command)


def _log(msg: str) -> None:
    if not _QUIET["on"]:
        print(msg, file=sys.stderr, flush=True)


def _say(msg: str) -> None:
    """A line of the command's report on stdout (none with --quiet)."""
    if not _QUIET["on"]:
        print(msg)


def progress_line(name: str, frac: float, elapsed: float) -> str:
    """``name: pct % (elapsed, time left)``; the time left only once it can be estimated."""
    line = f"  {name}: {int(frac * 100):3d} % ({elapsed:.1f} s elapsed"
    if 0.0 < frac < 1.0 and elapsed > 0.0:
        line += f", ~{elapsed * (1 - frac) / frac:.1f} s left"
    return line + ")"


def _progress_printer(name: str):
    state = {"last": -1, "t0": time.perf_counter()}

    def progress(frac: float) -> None:
        pct = int(frac * 100)
        if pct // 10 != state["last"] // 10 or pct == 100:
            state["last"] = pct
            _log(progress_line(name, frac, time.perf_counter() - state["t0"]))

    return progress


def cmd_reproduce(args) -> int:
    from notc_pin.apps.reproduce import reproduce
    from notc_pin.scenarios.catalogue import PAPER_DESCRIPTIONS
    from notc_pin.scenarios.resolve import paper_scenario
    from notc_pin.sim.results import check_replace

    scenarios = {n: paper_scenario(n) for n in PAPER_DESCRIPTIONS}
    for name, sc in scenarios.items():  # before any run: results of other runs are kept
        check_replace(Path(args.out) / name, sc.describe(), args.overwrite, OVERWRITE_HINT_FOLDER)
    text, results = reproduce(args.out, scenarios, log=_log)
    if not args.no_html:
        try:
            from notc_pin import viewer
        except ImportError:  # viewer not available
            viewer = None
        if viewer is not None:
            for name in ("ct-disturbed", "notc-disturbed"):
                path = viewer.export_html(results[name], Path(args.out) / f"{name}.html")
                _log(f"  playback: {path}")
    print(text.split("\n## ", 1)[0])  # the comparison table; report.md holds the rest
    _log(f"wrote the results, the figures and report.md (figures, parameters) to {args.out}")
    return 0


DRIVE_HELP = (
    "drive preset: 'realistic' (24 V supply, current limit, 2000-count motor encoder, "
    "50 Hz velocity filter, one period of delay, Stribeck friction; gains redesigned for it; "
    "docs/drive-and-sensing.md); default: the ideal drive"
)
"""The help of ``--drive`` on run, compare and sweep."""

OVERWRITE_HINT = "give another --out or --name, or pass --overwrite to replace it"
OVERWRITE_HINT_FOLDER = "give another --out, or pass --overwrite to replace it"


def default_stem(spec, sc) -> str:
    """The file stem of a run when ``--name`` is not given: the run's name (``notc-disturbed``,
    ``ur5-ct``); a robot given as a URDF path puts ``<robot>-<8 hex of the SHA-256 of its
    absolute path>`` in front (``arm3-1a2b3c4d-fast-ct``, ``arm3-1a2b3c4d-ct`` for the set-up's
    default scenario), so the results of two URDFs never share files, even when their robots
    share a name or their files a stem. A name the spec gives (a scenario TOML's ``name``) is
    kept."""
    import hashlib
    import os

    if spec.name is not None or not os.path.isabs(spec.robot):
        return sc.name
    robot = str((sc.setup or {}).get("name") or Path(spec.robot).stem)
    tag = f"{robot}-{hashlib.sha256(spec.robot.encode('utf-8')).hexdigest()[:8]}"
    if sc.name == robot or sc.name.startswith(robot + "-"):
        return tag + sc.name[len(robot) :]
    return f"{tag}-{sc.name}"


@contextlib.contextmanager
def claim_stem(path: Path, scenario: dict, overwrite: bool):
    """Hold the lock of the result stem ``path`` for a run and its save: a second writer of the
    stem waits, then refuses; files there that hold another run are refused unless
    ``overwrite`` (:func:`notc_pin.sim.results.check_replace`)."""
    from notc_pin.sim.locks import locked
    from notc_pin.sim.results import check_replace

    path.parent.mkdir(parents=True, exist_ok=True)
    with locked(path, f"result {path}.csv/.json"):
        check_replace(path, scenario, overwrite, OVERWRITE_HINT)
        yield


OVERWRITE_HELP = (
    "replace result files that hold another run (by default they are refused before the run; "
    "files of the same run, wall-clock fields aside, are replaced)"
)

PLUGIN_HELP = (
    "load a Python file that registers controllers and set-ups (repeatable, before or after "
    "the command; workers load it too; a result records its name and content hash; rerun "
    "needs the same files) (default: none)"
)


def spec_from_args(args):
    """The experiment spec of ``run`` (and ``bench``): a catalogue scenario or alias, or a
    scenario TOML file, with the command's options laid on top (``--robot`` replaces a file's
    robot, ``--setup`` its set-up, ``--drive`` its preset; option overrides and ``--set`` win
    over the file's values)."""
    from notc_pin.scenarios.spec import ExperimentSpec

    name = args.scenario
    robot = getattr(args, "robot", None)
    plugins = tuple(getattr(args, "plugins", None) or ())
    changes = option_overrides(args)
    if name is not None and name.endswith(".toml"):
        from pathlib import Path as _P

        from notc_pin.scenarios.config import read_toml, spec_from_dict

        path = _P(name)
        spec = spec_from_dict(read_toml(path), path.resolve().parent, robot)
        extra = {}
        if getattr(args, "setup", None) is not None:
            extra["setup"] = args.setup
        if getattr(args, "drive", None) is not None:
            extra["drive"] = args.drive
        over = {k: v for k, v in changes.items() if k not in ("drive.preset",)}
        return spec.with_(overrides=over, plugins=spec.plugins + plugins, **extra)
    if name is None and robot is None:
        raise ConfigError("give a scenario name, a scenario TOML file, or --robot NAME|PATH")
    return ExperimentSpec(
        robot=robot or "paper",
        scenario=name,
        setup=getattr(args, "setup", None),
        overrides=changes,
        plugins=plugins,
        name=getattr(args, "name", None),
    )


def option_overrides(args) -> dict:
    """The overrides (keys of :mod:`notc_pin.scenarios.overrides`) that ``run``'s options ask for:
    ``--duration`` is ``duration``, ``--learning-rate`` is ``notc.learning_rate``, and so on;
    ``--set KEY=VALUE`` entries come last and win."""
    from notc_pin.scenarios.overrides import parse_assignment

    changes: dict = {}
    for key, val in (
        ("duration", args.duration),
        ("Ts", args.Ts),
        ("h", args.h),
        ("disturbance.time", args.step_time),
        ("disturbance.torque", None if args.step_torque is None else list(args.step_torque)),
        ("kp", None if args.kp is None else list(args.kp)),
        ("kd", None if args.kd is None else list(args.kd)),
        ("notc.learning_rate", args.learning_rate),
        ("notc.seed", args.seed),
        ("notc.hidden", args.hidden),
        ("log_every", getattr(args, "log_every", None)),
    ):
        if val is not None:
            changes[key] = val
    if args.reduced:
        changes["electrical"] = False
    if args.no_disturbance:
        changes["disturbance"] = False
        changes.pop("disturbance.time", None)
        changes.pop("disturbance.torque", None)
    if args.notc:
        changes["notc"] = True
    if getattr(args, "drive", None) is not None:
        changes["drive.preset"] = args.drive
    for item in args.set or ():
        key, value = parse_assignment(item)
        changes[key] = value
    return changes


def _say_alias(spec_name: str | None) -> None:
    from notc_pin.scenarios.catalogue import ALIASES

    if spec_name in ALIASES:
        scen, ctl = ALIASES[spec_name]
        what = "the set-up's default scenario" if scen is None else f"catalogue scenario {scen!r}"
        _log(f"{spec_name}: {what} with controller {ctl!r}")


def cmd_run(args) -> int:
    from notc_pin.apps.runner import run
    from notc_pin.scenarios.resolve import resolve, resolve_setup
    from notc_pin.sim.results import format_value

    spec = spec_from_args(args)
    sc = resolve(spec)  # every input checked before anything is printed or run
    stem = args.name or default_stem(spec, sc)
    with claim_stem(Path(args.out) / stem, sc.describe(), args.overwrite):
        _say_alias(args.scenario)
        _log("\n".join(resolve_setup(spec)[0].lines()))
        for line in sc.setup["resolution"]:
            _log(line)
        t0 = time.perf_counter()
        res = run(sc, progress=None if args.quiet else _progress_printer(sc.name))
        wall = time.perf_counter() - t0
        res.config["wall_time_s"] = wall
        csv_path, json_path = res.save(args.out, stem, lock=False)
    _say(f"{sc.name}: status {res.status} ({wall:.1f} s wall); wrote {csv_path} and {json_path}")
    if res.status != "ok":
        print(f"  {res.message}", file=sys.stderr if _QUIET["on"] else sys.stdout)
    wins = {n: getattr(sc.windows, n) for n in ("dwell_before", "ramp", "dwell_after")}
    _say(
        "  windows [s]: "
        + ", ".join(f"{n} {format_value(w) if w else 'none'}" for n, w in wins.items())
    )
    notes = res.metrics.get("metrics_notes") or {}
    for key, val in res.metrics.items():
        if key != "metrics_notes":
            _say(f"  {key}: {format_value(val)}" + (f" ({notes[key]})" if key in notes else ""))
    return 0 if res.status == "ok" else 1


def cmd_rerun(args) -> int:
    from notc_pin.apps.runner import run
    from notc_pin.scenarios.plugins import check_recorded, load_plugins
    from notc_pin.scenarios.scenario import Scenario
    from notc_pin.sim.results import read_metadata, result_paths

    json_path = result_paths(args.result)[1]
    meta = read_metadata(json_path)
    recorded = (meta.get("config") or {}).get("scenario")
    if not isinstance(recorded, dict):
        raise ConfigError(f"{json_path} records no scenario (config.scenario)")
    spec = ((recorded.get("setup") or {}).get("spec")) or {}
    check_recorded(spec.get("plugins"), load_plugins(args.plugins or ()))
    sc = Scenario.from_dict(recorded)
    stem = args.name or json_path.name[: -len(".json")]
    with claim_stem(Path(args.out) / stem, sc.describe(), args.overwrite):
        res = run(sc, progress=None if args.quiet else _progress_printer(sc.name))
        csv_path, out_json = res.save(args.out, stem, lock=False)
    _say(f"{sc.name}: status {res.status}; wrote {csv_path} and {out_json}")
    if res.status != "ok":
        print(f"  {res.message}", file=sys.stderr if _QUIET["on"] else sys.stdout)
    return 0 if res.status == "ok" else 1


def cmd_view(args) -> int:
    from notc_pin.viewer import view_command

    return view_command(args.result, args.html, args.speed, args.fps, args.robot, host=args.host)


def cmd_scenarios(args) -> int:
    from notc_pin.control import describe_controllers, parameter_names
    from notc_pin.models import ERD_ROBOTS, erd_robot_names
    from notc_pin.scenarios.catalogue import ALIASES, ENTRIES
    from notc_pin.scenarios.setups import describe_setups

    print("scenarios of every robot (run SCENARIO --robot R, compare --scenarios):")
    for e in ENTRIES:
        print(f"  {e.name:16s} {e.description}")
    print("aliases (older spellings; run prints what they resolve to):")
    for alias, (scen, ctl) in ALIASES.items():
        print(f"  {alias:16s} scenario {scen or '(the set-up default)'}, controller {ctl}")
    print("set-ups (run --setup NAME, setup = NAME in a TOML; default: paper for the paper")
    print("arm, urdf for any other):")
    for name, text in describe_setups():
        print(f"  {name:16s} {text}")
    print("controllers (run --set controller=NAME, compare --controllers; parameters as")
    print("controller.KEY):")
    for name, text in describe_controllers():
        keys = parameter_names(name)
        print(f"  {name:18s} {text}" + (f" [{', '.join(keys)}]" if keys else ""))

    try:
        names = erd_robot_names()
    except ConfigError as exc:
        print(f"robots: {exc}")
        return 0
    print("robots for --robot ('paper', a URDF path, or example-robot-data):")
    for name in names:
        print(f"  {name:28s} {ERD_ROBOTS[name].description}")
    return 0


def cmd_compare(args) -> int:
    from notc_pin.apps.compare import compare, diverged_summary
    from notc_pin.scenarios.overrides import parse_assignment

    params = {}
    overrides = dict(parse_assignment(item) for item in args.set or ())
    if args.adaptation_gain is not None:
        params = {"slotine-li": {"gamma": args.adaptation_gain}}
    t0 = time.perf_counter()
    rows = compare(
        robot=args.robot,
        setup=args.setup,
        drive=args.drive,
        plugins=tuple(args.plugins or ()),
        overrides=overrides,
        save_runs=args.save_runs,
        overwrite=args.overwrite,
        scenarios=args.scenarios,
        controllers=args.controllers,
        out=args.out,
        duration=args.duration,
        jobs=args.jobs,
        engine=args.engine,
        progress=not args.quiet,
        log=None if args.quiet else _log,
        plots=not args.no_plots,
        setup_log=_log,
        controller_params=params,
    )
    _say((Path(args.out) / "compare.md").read_text())
    _log(f"{len(rows)} runs in {time.perf_counter() - t0:.1f} s; wrote compare.csv, compare.md")
    bad = diverged_summary(rows)
    if bad:
        print(bad.rstrip(), file=sys.stderr)  # the reason of a non-zero exit, even with --quiet
    return 0 if not bad or args.allow_diverged else 1


def cmd_bench(args) -> int:
    from notc_pin.apps.bench import BATCH_CASES, CASES, batch_bench, bench

    if args.batch is not None:
        cases = args.cases or list(BATCH_CASES)
        for c in cases:
            if c not in BATCH_CASES:
                raise ConfigError(f"unknown batch case {c!r}; choose from {list(BATCH_CASES)}")
        batch_bench(cases, B=args.batch, serial=args.serial, duration=args.duration)
        return 0
    bench(args.cases or list(CASES), repeats=args.repeats, duration=args.duration, setup_log=_log)
    return 0


def cmd_sweep(args) -> int:
    from notc_pin.apps.sweep import sweep_command

    return sweep_command(args)


class _DefaultsFormatter(argparse.HelpFormatter):
    """Help that states every default: ``(default: X)`` after an option whose help does not
    already say it (flags default to off)."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "default" in text or action.default in (None, False, argparse.SUPPRESS):
            return text
        return text + " (default: %(default)s)"


def undocumented_defaults(parser: argparse.ArgumentParser) -> list[str]:
    """``command --option`` of every option (not a flag, not required) whose help does not state
    its default."""
    out = []
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, sp in sub.choices.items():
        fmt = sp._get_formatter()
        for a in sp._actions:
            if not a.option_strings or a.required or a.nargs == 0:
                continue
            if "default" not in (fmt._get_help_string(a) or ""):
                out.append(f"{name} {a.option_strings[-1]}")
    return out


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="notc-pin",
        description="Trajectory-tracking control of a geared-DC-motor arm with model mismatch: "
        "computed torque and the Neural Online Torque Compensator (NOTC), on Pinocchio.",
    )
    p.add_argument("--debug", action="store_true", help="show full tracebacks on errors")
    p.add_argument(
        "--max-log-memory",
        type=float,
        metavar="GB",
        help="the most a run's logs may take in memory [GB]; a run over it is refused before "
        "any work (default: half of this machine's memory, or the NOTC_PIN_MAX_LOG_GB "
        "environment variable; workers inherit it)",
    )
    p.add_argument(
        "--plugin",
        dest="global_plugins",
        action="append",
        metavar="FILE.py",
        help=PLUGIN_HELP,
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    r = sub.add_parser(
        "reproduce",
        help="run the paper's scenarios; write Figs. 4-10, CSV/JSON results and report.md",
        description="Run the paper's three scenarios (ct-structured, ct-disturbed, "
        "notc-disturbed), write their results (CSV + JSON), Figs. 4-10 as PNG, an HTML "
        "playback of the CT and NOTC runs, and report.md comparing our numbers with the paper's; "
        "print the comparison table.",
    )
    r.add_argument("--out", required=True, type=Path, help="output folder (created if missing)")
    r.add_argument("--no-html", action="store_true", help="skip the HTML 3D playbacks")
    r.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    r.set_defaults(func=cmd_reproduce)

    u = sub.add_parser(
        "run",
        help="run one scenario and write its CSV + JSON result",
        description="Run one scenario (see `notc-pin scenarios`) and write OUT/NAME.csv and "
        "OUT/NAME.json; print its metrics.",
    )
    u.add_argument(
        "scenario",
        nargs="?",
        help="a catalogue scenario (structured, paper, payload, friction, fast, noise, ndof), an "
        "alias (ct-structured, ct-disturbed, notc-disturbed; ct or notc: the set-up's default "
        "scenario with that controller), or a scenario TOML file (examples/ur5_notc.toml); "
        "`notc-pin scenarios` lists them (default: the set-up's default scenario)",
    )
    u.add_argument(
        "--robot",
        metavar="NAME|PATH",
        help="robot: 'paper', an example-robot-data name (ur5, panda, double_pendulum, ...) or "
        "a URDF path; with a TOML it replaces the file's robot (default: the paper arm, or the "
        "TOML's robot)",
    )
    u.add_argument(
        "--setup",
        metavar="NAME",
        help="robot set-up (`notc-pin scenarios` lists them; default: paper for the paper arm, "
        "urdf for any other)",
    )
    u.add_argument("--out", required=True, type=Path, help="output folder")
    u.add_argument(
        "--name",
        help="file stem of the result (default: the run's name, e.g. notc-disturbed, ur5-ct; a "
        "robot given as a URDF path puts <robot>-<8 hex of its path's SHA-256> in front, e.g. "
        "arm3-1a2b3c4d-fast-ct, so two URDFs never share files)",
    )
    u.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    u.add_argument(
        "--duration",
        type=float,
        help="simulated time [s] (default: the set-up's, 10 on paper and URDF arms)",
    )
    u.add_argument(
        "--Ts",
        type=float,
        help="control period [s] (default: the set-up's, 0.001 on paper and URDF arms)",
    )
    u.add_argument(
        "--h",
        type=float,
        help="RK4 integration step [s]; Ts/h integer (default: the set-up's, 2e-4 on paper and URDF arms)",
    )
    u.add_argument(
        "--log-every",
        type=int,
        metavar="K",
        help="keep every K-th control row in the result and its CSV (the metrics are computed "
        "on every row first; at K > 1 the CSV alone does not reproduce them) (default 1)",
    )
    u.add_argument(
        "--reduced", action="store_true", help="reduced motor model (L -> 0) in plant and FFC"
    )
    u.add_argument("--no-disturbance", action="store_true", help="remove the torque step")
    u.add_argument(
        "--step-time",
        type=float,
        help="time of the joint torque step [s] (default: the scenario's; 5 in the catalogue's paper scenario)",
    )
    u.add_argument(
        "--step-torque",
        type=float,
        nargs="+",
        metavar="TAU",
        help="joint torque step per joint [N m] (default: the scenario's; paper: -2 -2, a load acting with gravity; URDF arms: -2 on every joint)",
    )
    u.add_argument(
        "--kp",
        type=float,
        nargs="+",
        help="PD gains per joint [V/rad, motor side] (default: the set-up's, printed before the run)",
    )
    u.add_argument(
        "--kd",
        type=float,
        nargs="+",
        help="PD gains per joint [V s/rad, motor side] (default: the set-up's, printed before the run)",
    )
    u.add_argument("--notc", action="store_true", help="add the NOTC compensator")
    u.add_argument(
        "--learning-rate",
        type=float,
        help="NOTC learning rate alpha (default: the set-up's, printed before the run; paper: 0.045, or less where the stability check derates it; URDF arms: the set-up's rule, 0.003 before the check derates it, e.g. 0.0015 on the ur5)",
    )
    u.add_argument("--seed", type=int, help="NOTC initial-weight seed (default 0 on every set-up)")
    u.add_argument(
        "--hidden",
        type=int,
        help="NOTC hidden neurons (default: the set-up's; paper: 3; URDF arms: 20)",
    )
    u.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="change any field of the scenario by its dotted key, e.g. controller.omega_i=50, "
        "notc.learning_rate=0.02, perturbation.link1.mass_scale=1.1, windows.ramp=[2.5,2.9] "
        "(values are TOML; repeat for several; keys: notc_pin.scenarios.overrides; default: no change)",
    )
    u.add_argument(
        "--drive",
        metavar="PRESET",
        help=DRIVE_HELP,
    )
    u.add_argument("--quiet", action="store_true", help="no output but errors")
    u.set_defaults(func=cmd_run)

    rr = sub.add_parser(
        "rerun",
        help="run again the scenario recorded in a result's JSON",
        description="Rebuild the scenario recorded in RESULT.json and run it again into OUT; "
        "with the same code the CSV is byte for byte the same.",
    )
    rr.add_argument("result", help="a result's JSON (or CSV) written by run, reproduce, compare")
    rr.add_argument("--out", required=True, type=Path, help="output folder")
    rr.add_argument("--name", help="file stem (default: the result's own stem)")
    rr.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    rr.add_argument("--quiet", action="store_true", help="no output but errors")
    rr.set_defaults(func=cmd_rerun)

    v = sub.add_parser(
        "view",
        help="3D playback of a result in the browser (meshcat)",
        description="Play a saved result (its CSV; the JSON beside it names the robot). Without "
        "--html, start a meshcat server on 127.0.0.1 (--host), print its URL and play until Ctrl-C; "
        "nothing opens a browser by itself. With --html, write one self-contained HTML file.",
    )
    v.add_argument("result", help="result CSV written by `notc-pin run` or `reproduce`")
    v.add_argument(
        "--html",
        help="write a self-contained HTML playback to this file and exit (default: start the live "
        "viewer)",
    )
    v.add_argument("--speed", type=float, default=1.0, help="playback speed, 1 = real time")
    v.add_argument("--fps", type=float, default=25.0, help="animation frames per second")
    v.add_argument(
        "--robot",
        help="the robot to draw instead of the one the result names: a catalogue name "
        "(paper, ur5, ...) or a URDF path (default: the robot the result's JSON names)",
    )
    v.add_argument(
        "--host",
        help="address the live viewer's web server listens on (default: 127.0.0.1, this machine "
        "only; 0.0.0.0, every interface, or another address other machines can reach is allowed "
        "with a warning); not with --html",
    )
    v.set_defaults(func=cmd_view)

    c = sub.add_parser(
        "compare",
        help="run every controller on every scenario; write a metrics table and plots",
        description="Run the baselines and NOTC variants on the comparison scenarios and write "
        "OUT/compare.csv, OUT/compare.md and one overlay plot OUT/<scenario>.png per scenario. "
        "Scenarios: paper (5 s step load), payload (attached at 5 s), friction (unmodelled), "
        "fast (sum of sines), noise (on q). Controllers: ct, notc, notc-qv, notc-noct, pid, ctc, "
        "slotine-li. Lists may be comma or space separated; 'all' selects every one. Each "
        "finished row goes to OUT/compare.rows.jsonl and the tables are rewritten after each "
        "batch: the same command again resumes an interrupted comparison, running only the "
        "rows still missing.",
    )
    c.add_argument(
        "--robot",
        default="paper",
        help="'paper' (default), an example-robot-data name (ur5, panda, ...; listed by `notc-pin "
        "scenarios`), or a fixed-base URDF path",
    )
    c.add_argument(
        "--setup",
        metavar="NAME",
        help="robot set-up (default: paper for the paper arm, urdf for any other)",
    )
    c.add_argument("--scenarios", nargs="+", help="catalogue scenario names (default: all)")
    c.add_argument("--controllers", nargs="+", help="controller names (default: all)")
    c.add_argument("--out", required=True, type=Path, help="output folder")
    c.add_argument(
        "--duration",
        type=float,
        help="simulated time per run [s] (default: the set-up's, 10 on paper and URDF arms)",
    )
    c.add_argument(
        "--engine",
        choices=("batch", "pool", "serial"),
        default="batch",
        help="batch: compatible rows (one controller over scenarios that share the reference "
        "and timing) advance together as one batch, the batches spread over --jobs processes; "
        "pool: one row per process task; serial: one row after the other in this process. "
        "The table is the same, byte for byte, but for its wall-clock columns wall_s and step_us",
    )
    c.add_argument(
        "--jobs",
        type=int,
        help="processes of --engine batch and pool (default: the cores this process may use)",
    )
    c.add_argument(
        "--adaptation-gain",
        type=float,
        metavar="GAMMA",
        help="Slotine-Li adaptation gain gamma [1/(N m rad)] (default: the gain rule)",
    )
    c.add_argument("--no-plots", action="store_true", help="skip the overlay plots")
    c.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="change a field of every row by its dotted key, as `run --set` (repeatable; "
        "default: no change)",
    )
    c.add_argument(
        "--save-runs",
        action="store_true",
        help="also write each row's full result to OUT/runs/SCENARIO-CONTROLLER.csv/.json",
    )
    c.add_argument(
        "--allow-diverged",
        action="store_true",
        help="exit 0 even when a run diverged (by default such a run makes the exit status 1)",
    )
    c.add_argument(
        "--drive",
        metavar="PRESET",
        help=DRIVE_HELP,
    )
    c.add_argument(
        "--overwrite",
        action="store_true",
        help="replace a comparison of other rows in OUT (OUT/compare.spec.json names the one "
        "there; by default another one is refused before any run), or run the same one again "
        "from the start (by default it resumes: only the rows missing from OUT run)",
    )
    c.add_argument("--quiet", action="store_true", help="no output but errors")
    c.set_defaults(func=cmd_compare)
    b = sub.add_parser(
        "bench",
        help="time single runs: wall time, real-time factor, plant/control split, Pinocchio floor",
        description="Time the paper's NOTC run and CT runs of the UR5 and the Panda (10 s "
        "simulated, Ts = 1 ms, h = 0.2 ms, full electrical model). Prints the median wall time, "
        "the real-time factor, the split between plant sub-steps and control steps, the floor "
        "(the Pinocchio calls alone: 4 ABA per RK4 sub-step, 1 RNEA per control step) and the "
        "ratio run / floor. With --batch B: runs per CPU-second of B batched runs beside the "
        "same runs one by one, and their ratio. Figures only, no pass/fail.",
    )
    b.add_argument(
        "cases",
        nargs="*",
        help="paper, ur5, panda; with --batch: paper, ur5, perturbation (default: all)",
    )
    b.add_argument("--repeats", type=int, default=7, help="runs per case; the median is shown")
    b.add_argument("--duration", type=float, default=10.0, help="simulated time per run [s]")
    b.add_argument(
        "--batch",
        type=int,
        metavar="B",
        help="time B batched runs per case (same true model, other seeds and learning rates; "
        "'perturbation': one true model per run) beside the same runs one by one, and print "
        "'batched / serial throughput = R' (default: single runs)",
    )
    b.add_argument(
        "--serial",
        type=int,
        default=8,
        help="with --batch: how many of the B runs are also run one by one for the serial figure",
    )
    b.set_defaults(func=cmd_bench)

    w = sub.add_parser(
        "sweep",
        help="run a grid or Monte Carlo sweep from a TOML file into a tidy table",
        description="Run every point of SWEEP.toml (a grid and/or seeded random draws over "
        "scenario fields, perturbations, learning rate, gains, seeds), one row of metrics per run, "
        "into OUT/results.csv (and results.parquet if pyarrow is installed) and a summary "
        "figure OUT/summary.png. Runs already logged in OUT/rows.jsonl are skipped (resume after an "
        "interruption: run the same command again). Failed "
        "runs are recorded with their error and the sweep goes on; the exit status is then 1. "
        "One sweep at a time per OUT: a second one waits, then is refused.",
    )
    w.add_argument("spec", type=Path, help="sweep description (TOML), see examples/")
    w.add_argument("--out", required=True, type=Path, help="output folder")
    w.add_argument(
        "--workers", type=int, help="local processes (default: all cores; 1 runs in-process)"
    )
    w.add_argument(
        "--scheduler",
        help="address of a dask.distributed scheduler (tcp://host:port) (default: no Dask)",
    )
    w.add_argument(
        "--dask-local",
        type=int,
        metavar="N",
        help="start a local Dask cluster of N workers (default: no Dask)",
    )
    w.add_argument(
        "--engine",
        choices=("batch", "pool", "dask"),
        default="batch",
        help="batch: compatible runs advance together in batches, spread over the local "
        "processes (or the Dask workers with --scheduler/--dask-local); pool: one run per task "
        "on the local processes; dask: one run per task on Dask",
    )
    w.add_argument(
        "--batch-size",
        type=int,
        metavar="B",
        help=f"with --engine batch: runs per batch at most (default: {BATCH_SIZE})",
    )
    w.add_argument(
        "--save-runs",
        action="store_true",
        help="with --engine batch: also write each run's full result to OUT/runs/RUN_ID.csv/.json "
        "(by default only the metrics are kept)",
    )
    w.add_argument(
        "--limit", type=int, help="run at most this many new runs, then stop (default: all)"
    )
    w.add_argument(
        "--max-runs",
        type=int,
        metavar="N",
        help="allow a sweep of up to N runs (grid points x draws); a larger one is refused "
        "before anything is listed (default: the file's [sweep] max_runs, else 100000)",
    )
    w.add_argument(
        "--dask-timeout",
        type=float,
        metavar="S",
        help="with --scheduler/--dask-local: give up after S seconds without any Dask worker "
        "(none yet, or all gone) (default: 300)",
    )
    w.add_argument("--no-progress", action="store_true", help="no progress bar")
    w.add_argument(
        "--allow-diverged",
        action="store_true",
        help="exit 0 even when runs diverged (by default the exit status is then 1)",
    )
    w.add_argument(
        "--drive",
        metavar="PRESET",
        help=DRIVE_HELP,
    )
    w.add_argument(
        "--overwrite",
        action="store_true",
        help="start afresh in an OUT that holds another sweep (its rows.jsonl, tables, figure "
        "and runs are removed; by default another sweep's folder is refused, the same sweep "
        "resumes)",
    )
    w.set_defaults(func=cmd_sweep)

    s = sub.add_parser("scenarios", help="list the scenarios")
    s.set_defaults(func=cmd_scenarios)
    for sp in sub.choices.values():
        sp.formatter_class = _DefaultsFormatter
        sp.add_argument(
            "--plugin", dest="plugins", action="append", metavar="FILE.py", help=PLUGIN_HELP
        )
    return p


EXIT_SYSTEM = 3
"""Exit status when the system refuses an operation (a full disk, a file-size limit, a read-only
folder, no permission, an output path that is a file) or a worker or scheduler of a sweep fails;
1 is a diverged run, 2 bad input."""


class Terminated(BaseException):
    """SIGTERM, raised so that the temporary files of a save in progress are removed."""


def _terminate(signum, frame) -> None:
    raise Terminated


def system_error_text(exc: OSError) -> str:
    """One line for an OSError: the path, the system's text and the errno's name."""
    import errno as errno_names
    import os

    name = errno_names.errorcode.get(exc.errno or 0, "")
    text = exc.strerror or (os.strerror(exc.errno) if exc.errno else str(exc))
    if isinstance(exc, FileExistsError | NotADirectoryError) and exc.filename is not None:
        text += " (a file where a folder is needed)"
    where = " -> ".join(str(p) for p in (exc.filename, exc.filename2) if p is not None)
    return f"{where + ': ' if where else ''}{text}" + (f" ({name})" if name else "")


def main(argv: list[str] | None = None) -> int:
    import signal
    import threading

    parser = build_parser()
    args = parser.parse_args(argv)
    if threading.current_thread() is not threading.main_thread():
        return _main(args)
    before = signal.signal(signal.SIGTERM, _terminate)
    try:
        return _main(args)
    finally:
        signal.signal(signal.SIGTERM, before)


def _main(args) -> int:
    _QUIET["on"] = bool(getattr(args, "quiet", False))
    if args.max_log_memory is not None:
        import math
        import os

        from notc_pin.sim.budget import LIMIT_ENV

        if not (math.isfinite(args.max_log_memory) and args.max_log_memory > 0):
            print(f"notc-pin: error: --max-log-memory must be > 0 GB, got {args.max_log_memory}")
            return 2
        os.environ[LIMIT_ENV] = repr(args.max_log_memory)  # for this process and its workers
    args.plugins = list(args.global_plugins or ()) + list(getattr(args, "plugins", None) or ())
    try:
        if args.plugins:
            from notc_pin.scenarios.plugins import load_plugins

            for plugin in load_plugins(args.plugins):
                _log(f"plugin {plugin.name} loaded (sha256 {plugin.sha256[:12]})")
        with warnings.catch_warnings():
            if _QUIET["on"]:  # e.g. NumPy's overflow warnings in a diverging run
                warnings.simplefilter("ignore")
            return int(args.func(args) or 0)
    except EngineError as exc:  # a worker died, a scheduler is gone: the system, not the input
        if args.debug:
            raise
        print(f"notc-pin: error: {exc}", file=sys.stderr)
        return EXIT_SYSTEM
    except (ConfigError, SimulationDiverged, FileNotFoundError) as exc:
        if args.debug:
            raise
        print(f"notc-pin: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into e.g. `head`, which closed early
        sys.stderr.close()
        return 0
    except OSError as exc:  # the system refused: a full disk, a read-only folder, ...
        if args.debug:
            raise
        print(f"notc-pin: error: {system_error_text(exc)}", file=sys.stderr)
        return EXIT_SYSTEM
    except KeyboardInterrupt:
        print("notc-pin: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print("notc-pin: terminated", file=sys.stderr)
        return 143


if __name__ == "__main__":
    sys.exit(main())
