"""The one resolver: an :class:`~notc_pin.scenarios.spec.ExperimentSpec` -> the frozen
:class:`~notc_pin.scenarios.scenario.Scenario` that runs. Every door calls it; nothing else
derives a set-up.

The order is fixed (each step reads only what the steps before it settled):

1. plugins are loaded;
2. the set-up: its name (the spec's, else the robot's default), built by its registered
   factory with the spec's set-up options (designed, checked, derated:
   :mod:`notc_pin.scenarios.setups`) over max(10 s, the run's duration), so that one arm has
   the same actuators and gains for every run length up to 10 s;
3. the drive preset, if any (:func:`~notc_pin.scenarios.setups.with_preset`: gains redesigned
   for the sensing chain and checked; the spec's explicit ``drive.*`` / ``sensors.*`` values
   win over the preset's);
4. the catalogue scenario on that set-up (:mod:`notc_pin.scenarios.catalogue`) for the run's
   duration, its windows placed for its event and that duration;
5. the controller (an alias such as ``notc`` wraps the set-up's NOTC, as the check derated it);
6. the value overrides, by dotted key (:mod:`notc_pin.scenarios.overrides`);
7. the record: the spec, the set-up (joints, sizing, design, check) and one line per choice,
   in ``Scenario.setup``.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Callable

from notc_pin.errors import ConfigError
from notc_pin.scenarios.catalogue import PAPER_DESCRIPTIONS, catalogue_scenario
from notc_pin.scenarios.overrides import apply_overrides
from notc_pin.scenarios.plugins import load_plugins
from notc_pin.scenarios.scenario import Scenario
from notc_pin.scenarios.setups import RUN_DURATION, RobotSetup, default_setup, get_setup
from notc_pin.scenarios.setups.presets import with_preset
from notc_pin.scenarios.spec import ExperimentSpec
from notc_pin.scenarios.windows import check_event, event_time

_CHAIN = ("drive.", "sensors.")
_REMOVABLE = ("friction",)
"""Override keys that, set to false, also reach a set-up factory that has such an option (so
that a set-up need not build what the run removes: the friction rule of an arm without effort
limits)."""


@functools.lru_cache(maxsize=64)
def _setup_cached(name: str, robot: str, duration: float, options: str, drive, explicit: str):
    entry = get_setup(name)
    opts = json.loads(options)
    allowed = entry.option_names()
    unknown = sorted(set(opts) - set(allowed))
    if unknown:
        raise ConfigError(
            f"set-up {name!r} has no option {', '.join(unknown)}; its options: "
            f"{', '.join(allowed) or 'none'}"
        )
    if entry.robots is not None and robot not in entry.robots:
        raise ConfigError(f"set-up {name!r} serves robots {', '.join(entry.robots)}, got {robot!r}")
    setup = entry.factory(robot, duration=duration, check=True, **opts)
    if not isinstance(setup, RobotSetup):
        raise ConfigError(f"set-up {name!r} returned {type(setup).__name__}, not a RobotSetup")
    if drive is not None:
        setup = with_preset(setup, drive, json.loads(explicit), check=True)
    return setup


def resolve_setup(spec: ExperimentSpec) -> tuple[RobotSetup, list[str]]:
    """The set-up a spec runs on (steps 1-3 of the module docstring) and one line per choice
    made (which set-up and why, the preset). Cached: specs that share robot, set-up, options,
    duration and drive share one set-up."""
    plugins = load_plugins(spec.plugins)
    if spec.setup is not None:
        name, why = spec.setup, f"set-up {spec.setup!r}: named by the spec"
    else:
        name, why = default_setup(spec.robot)
    options = dict(spec.setup_options)
    overrides = dict(spec.overrides)
    allowed = get_setup(name).option_names()
    for key in _REMOVABLE:
        if overrides.get(key) is False and key in allowed and key not in options:
            options[key] = False
    explicit = {k: v for k, v in overrides.items() if k.startswith(_CHAIN)} if spec.drive else {}
    duration = max(RUN_DURATION, spec.duration or RUN_DURATION)  # one arm for every run length
    setup = _setup_cached(
        name,
        spec.robot,
        float(duration),
        json.dumps(options, sort_keys=True),
        spec.drive,
        json.dumps(explicit, sort_keys=True),
    )
    notes = [why]
    if plugins:
        notes.append("plugins: " + ", ".join(f"{p.name} ({p.sha256[:12]})" for p in plugins))
    if spec.drive is not None:
        notes.append(f"drive preset {spec.drive!r}: {setup.design.get('preset_note', '')}")
    if setup.check is not None and setup.check.notes:
        notes.append(f"stability check: {setup.check.notes}")
    return setup, notes


def _continuous(controller: str, robot: str, nq: int, nv: int) -> ConfigError:
    return ConfigError(
        f"controller {controller!r} does not run on robot {robot!r}: it has continuous joints "
        f"(nq {nq}, nv {nv}) and {controller!r} needs nq == nv"
    )


def check_joints(spec: ExperimentSpec) -> None:
    """Refuse a controller that needs nq == nv on a robot with continuous joints before any
    set-up is designed (the URDF set-up's robot, loaded without visuals; other set-ups, and
    robots that do not load, are checked after their design)."""
    from notc_pin.control.registry import controllers_without_continuous_joints

    controller = spec.controller or "ct"
    if spec.setup not in (None, "urdf") or spec.robot == "paper":
        return
    if not controllers_without_continuous_joints([controller]):
        return
    shape = _robot_shape(spec.robot)
    if shape is not None and shape[0] != shape[1]:
        raise _continuous(controller, spec.robot, *shape)


@functools.lru_cache(maxsize=32)
def _robot_shape(robot: str) -> tuple[int, int] | None:
    """(nq, nv) of a robot as the URDF set-up loads it, or None if it does not load."""
    from notc_pin.models import load_robot

    try:
        model = load_robot(robot, with_visuals=False).model
    except Exception:  # the set-up reports it, in its own words
        return None
    return model.nq, model.nv


def _check_size(spec: ExperimentSpec) -> None:
    """Refuse a run whose logs would not fit in memory before any work: a lower bound (one
    joint; the spec's Ts, else 1 ms) against :func:`notc_pin.sim.budget.check_log_memory`; the
    scenario checks its own size again once it is known."""
    from notc_pin.sim.budget import check_log_memory

    overrides = dict(spec.overrides)
    duration = spec.duration or overrides.get("duration") or RUN_DURATION
    Ts = overrides.get("Ts", 1e-3)
    if isinstance(duration, int | float) and isinstance(Ts, int | float) and duration > 0 < Ts:
        if not isinstance(duration, bool) and not isinstance(Ts, bool):
            check_log_memory(float(duration), float(Ts), None)


def resolve(spec: ExperimentSpec, log: Callable[[str], None] | None = None) -> Scenario:
    """The Scenario of ``spec`` (the steps of the module docstring); ``log`` gets one line per
    choice. ConfigError (one line) for anything the spec names that does not exist or fit."""
    if not isinstance(spec, ExperimentSpec):
        raise ConfigError(f"resolve needs an ExperimentSpec, got {type(spec).__name__}")
    _check_size(spec)  # before the set-up is designed over the run's duration
    check_joints(spec)
    setup, notes = resolve_setup(spec)
    scen = spec.scenario or setup.default_scenario
    if spec.scenario is None:
        notes.append(f"scenario {scen!r}: the set-up's default")
    controller = spec.controller or "ct"
    name = spec.name or (
        f"{setup.name}-{controller}" if spec.scenario is None else f"{scen}-{controller}"
    )
    sc = catalogue_scenario(setup, scen, name, spec.duration)
    overrides = dict(spec.overrides)
    if spec.drive is not None:  # given to the preset with the set-up (step 3)
        overrides = {k: v for k, v in overrides.items() if not k.startswith(_CHAIN)}
    first = {"controller": controller}
    from notc_pin.control import resolve as resolve_controller
    from notc_pin.control.registry import controllers_without_continuous_joints

    if setup.joints and len(setup.q0) != len(setup.joints):  # continuous joints: nq != nv
        if controllers_without_continuous_joints([controller]):
            raise _continuous(controller, spec.robot, len(setup.q0), len(setup.joints))
    if resolve_controller(controller)[1] is None:
        first["notc"] = False
        notc_keys = sorted(k for k in overrides if k.startswith("notc."))
        if notc_keys and "notc" not in overrides:  # notc = false wins over notc.* keys
            raise ConfigError(
                f"{', '.join(notc_keys)} apply to NOTC, but controller {controller!r} has none: "
                "add --notc (notc = true) or run controller notc"
            )
    sc = apply_overrides(sc, first)
    # the learning rates the set-up's check derated (its one rule), unless the spec sets them
    learned = {
        f"controller.{k}": v
        for k, v in setup.learning_params(controller).items()
        if f"controller.{k}" not in overrides
    }
    if learned:
        sc = apply_overrides(sc, learned)
        notes.append(
            f"{controller} learning rates from the set-up's stability check: "
            + ", ".join(f"{k.split('.', 1)[1]} {v:g}" for k, v in learned.items())
        )
    if overrides:
        try:
            sc = apply_overrides(sc, overrides)
        except ConfigError as exc:
            raise ConfigError(f"scenario {scen!r} on set-up {setup.name!r}: {exc}") from None
    check_event(event_time(sc.disturbance, sc.payload), sc.duration)
    record = dict(sc.setup or {})
    record["spec"] = spec.to_dict()
    record["resolution"] = notes + [f"scenario {scen!r}, controller {controller!r}"]
    sc = sc.with_(setup=record)
    if log is not None:
        for line in notes:
            log(line)
    return sc


def scenario(
    name: str | None = None,
    *,
    robot: str = "paper",
    setup: str | None = None,
    drive: str | None = None,
    controller: str | None = None,
    duration: float | None = None,
    setup_options: dict | None = None,
    plugins=(),
    run_name: str | None = None,
    overrides: dict | None = None,
    **more,
) -> Scenario:
    """The Python door: the resolved Scenario of catalogue scenario ``name`` (or an alias
    such as ``"notc-disturbed"``; None: the set-up's default) on ``robot`` with ``setup``,
    ``drive`` and value overrides by dotted key (``overrides`` and/or keyword arguments, e.g.
    ``**{"notc.learning_rate": 0.01}``). ``nc.run`` of it writes the CSV ``notc-pin run``
    writes for the same choices."""
    spec = ExperimentSpec(
        robot=robot,
        scenario=name,
        controller=controller,
        setup=setup,
        setup_options=setup_options or {},
        drive=drive,
        duration=duration,
        overrides=dict(overrides or {}) | more,
        plugins=tuple(plugins),
        name=run_name,
    )
    return resolve(spec)


def paper_scenario(name: str) -> Scenario:
    """One of the paper's runs by name (``ct-structured``, ``ct-disturbed``,
    ``notc-disturbed``), resolved as every door resolves it."""
    if name not in PAPER_DESCRIPTIONS:
        raise ConfigError(f"unknown scenario {name!r}; choose one of {sorted(PAPER_DESCRIPTIONS)}")
    return scenario(name)


def __getattr__(name: str):
    if name == "PAPER_SCENARIOS":  # resolved on first use (the set-up's check takes a second)
        return {n: paper_scenario(n) for n in PAPER_DESCRIPTIONS}
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
