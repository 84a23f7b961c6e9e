"""n-DOF scenarios: a default set-up for any robot, and the scenario TOML file format.

:func:`ndof_scenario` turns a robot (example-robot-data name or URDF path) into a concrete
:class:`~notc_pin.scenarios.scenario.Scenario`: reference inside the joint limits, motors with gears sized
from the reference's peak torque (:func:`~notc_pin.models.size_gears`), PD gains from a
bandwidth rule (:func:`~notc_pin.control.paper_law.pd_gains_for_bandwidth`), metric windows that fit
the reference. :func:`load_scenario_toml` reads the same choices from a TOML file
(``examples/ur5_notc.toml``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import tomllib

from notc_pin.analysis.metrics import Windows
from notc_pin.errors import ConfigError, check_nonnegative, check_positive
from notc_pin.models import (
    GearSizing,
    LinkPerturbation,
    MotorSpec,
    Payload,
    Perturbation,
    PerturbationDistribution,
    ReferenceSpec,
    load_robot,
)
from notc_pin.scenarios.overrides import apply_overrides
from notc_pin.scenarios.realism import Realism
from notc_pin.scenarios.scenario import (
    FrictionSpec,
    NOTCConfig,
    PayloadEvent,
    Scenario,
    SineDisturbance,
    StepDisturbance,
)
from notc_pin.scenarios.setup import (  # noqa: F401
    _windows_for,
    check_event,
    reference_peak_torque,
)

DEFAULT_MASS_ERROR = Perturbation(default=LinkPerturbation(mass_scale=1.2))
"""The issue's structured uncertainty: every link of the true arm 20 % heavier than modelled."""


@dataclass(eq=False)
class Resolved:
    """A concrete scenario and the choices made on the way (for the log)."""

    scenario: Scenario
    sizing: GearSizing
    notes: str


def _per_joint(name: str, value, nv: int) -> tuple[float, ...]:
    """One number for every joint, or one per joint; ConfigError naming ``name`` otherwise."""
    items = value if isinstance(value, list | tuple) else [value]
    if any(isinstance(x, bool) or not isinstance(x, int | float | np.floating) for x in items):
        raise ConfigError(f"{name} must be a number or an array of {nv} numbers, got {value!r}")
    arr = np.atleast_1d(np.asarray(items, dtype=float))
    if arr.size == 1:
        arr = np.full(nv, arr[0])
    if arr.size != nv:
        raise ConfigError(f"{name} has {arr.size} entries, the robot has {nv} joints (or give one)")
    return tuple(float(x) for x in arr)


def ndof_scenario(
    robot: str,
    name: str | None = None,
    *,
    description: str = "",
    notc: NOTCConfig | str | None = None,
    perturbation: Perturbation | None = DEFAULT_MASS_ERROR,
    payload_mass: float | None = 1.0,
    payload_time: float = 5.0,
    payload_frame: str | None = None,
    payload: Payload | None = None,
    friction: tuple[float, float] | FrictionSpec | None | str = (1.0, 1.0),
    reference: ReferenceSpec | None = None,
    motors: MotorSpec | None = None,
    bandwidth: float = 20.0,
    damping: float = 2.0,
    kp=None,
    kd=None,
    torques: tuple = (),
    duration: float = 10.0,
    Ts: float = 1e-3,
    h: float = 2e-4,
    electrical: bool = True,
    controller: str = "ct",
    windows: Windows | None = None,
    check: bool = True,
    log: Callable[[str], None] | None = None,
) -> Resolved:
    """A concrete n-DOF scenario for ``robot`` on its set-up
    (:func:`notc_pin.scenarios.setup.urdf_setup`: gears, motors, PD gains for ``bandwidth``
    [rad/s] / ``damping`` designed for the sampled loop and checked, every link 20 % heavier,
    a 1 kg payload on the end effector from ``payload_time`` [s], friction (viscous
    [N m s/rad], Coulomb [N m]) per joint, a FrictionSpec, None, or "rule": the set-up's rule
    from the effort limits, as ``run --robot`` and ``compare`` use).
    ``kp``, ``kd`` override the gains; ``notc="default"`` is the set-up's compensator; the
    other arguments set the scenario's fields.
    """
    from notc_pin.scenarios.setup import urdf_setup

    if payload is not None:
        payload_mass, payload_frame = payload.mass, payload.frame
    rob = load_robot(robot, with_visuals=False)
    nv = rob.nv
    fr = friction
    if isinstance(friction, tuple):
        fr = FrictionSpec((float(friction[0]),) * nv, (float(friction[1]),) * nv)
    setup = urdf_setup(
        robot,
        reference=reference,
        payload_mass=payload_mass,
        payload_frame=payload_frame,
        payload_time=payload_time,
        bandwidth=bandwidth,
        damping=damping,
        motors=motors,
        friction=fr,
        duration=duration,
        Ts=Ts,
        h=h,
        check=check,
    )
    if log is not None:
        log("\n".join(setup.lines()))
    if isinstance(notc, str):
        if notc != "default":
            raise ConfigError(f"notc must be a NOTCConfig, 'default' or None, got {notc!r}")
        notc = setup.notc
    kp = setup.kp if kp is None else _per_joint("kp [V/rad]", kp, nv)
    kd = setup.kd if kd is None else _per_joint("kd [V s/rad]", kd, nv)
    event = None if setup.payload is None else PayloadEvent(setup.payload, payload_time)
    ref = setup.reference()
    win = windows or _windows_for(ref, payload_time if event else None, duration)
    sc = setup.scenario(
        name or f"{rob.name}-{'notc' if notc else controller}",
        description
        or f"{rob.name}: {controller}{' + NOTC' if notc else ''}, perturbed model"
        + (f", {setup.payload.mass:g} kg payload at {payload_time:g} s" if event else "")
        + (", friction" if setup.friction else ""),
        perturbation=perturbation or Perturbation(),
        kp=kp,
        kd=kd,
        controller=controller,
        notc=notc,
        torques=tuple(torques),
        friction=setup.friction,
        payload=event,
        electrical=electrical,
        duration=duration,
        windows=win,
    )
    sizing = setup.sizing
    notes = (
        f"gear sizing (peak torque of the reference on the nominal model"
        f"{' with the payload' if event else ''}):\n{sizing.explanation}\n"
        f"PD gains for {bandwidth:g} rad/s, damping {damping:g}: kp = "
        f"{[round(x, 3) for x in kp]} V/rad, kd = {[round(x, 4) for x in kd]} V s/rad"
    )
    if log is not None:
        log(notes)
    return Resolved(sc, sizing, notes)


# --- TOML -------------------------------------------------------------------------------------

_TOP = {
    "name",
    "description",
    "robot",
    "duration",
    "Ts",
    "h",
    "electrical",
    "controller",
    "perturbation",
    "perturbation_random",
    "reference",
    "motors",
    "motors_file",
    "gains",
    "notc",
    "torques",
    "friction",
    "payload",
    "windows",
    "drive",
    "sensors",
    "mechanics",
}


def _only(where: str, table: dict, allowed) -> dict:
    if not isinstance(table, dict):
        raise ConfigError(f"[{where}] must be a table, got {table!r}")
    unknown = set(table) - set(allowed)
    if unknown:
        raise ConfigError(
            f"[{where}] has unknown keys {sorted(unknown)}; allowed {sorted(allowed)}"
        )
    return table


def read_toml(path: str | Path) -> dict:
    """Parse a TOML file; ConfigError (naming the file and line) when it is malformed."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"TOML file not found: {path}")
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None


def load_motor_toml(path: str | Path) -> MotorSpec:
    """A motor file (layout: :class:`notc_pin.models.motors.MotorSpec`)."""
    return MotorSpec.from_dict(read_toml(path))


_NUMBER = (int, float)
# type of each top-level key of a scenario TOML, and how to name it in an error
_TOP_TYPES: dict[str, tuple[tuple[type, ...], str]] = {
    "name": ((str,), "a string"),
    "description": ((str,), "a string"),
    "robot": ((str,), "a robot name or URDF path"),
    "duration": (_NUMBER, "a number of seconds"),
    "Ts": (_NUMBER, "a number of seconds"),
    "h": (_NUMBER, "a number of seconds"),
    "electrical": ((bool,), "true or false"),
    "controller": ((str, dict), "a controller name or a [controller] table"),
    "perturbation": ((dict,), "a table"),
    "perturbation_random": ((dict,), "a table"),
    "reference": ((dict,), "a table"),
    "motors": ((dict,), "a table"),
    "motors_file": ((str,), "a file path"),
    "gains": ((dict,), "a table"),
    "notc": ((dict,), "a table"),
    "torques": ((list,), "an array of tables [[torques]]"),
    "friction": ((dict, bool), "a table (or false)"),
    "payload": ((dict,), "a table"),
    "windows": ((dict,), "a table"),
    "drive": ((dict,), "a table"),
    "sensors": ((dict,), "a table"),
    "mechanics": ((dict,), "a table"),
}


def _array_of(where: str, value) -> list:
    if not isinstance(value, list):
        raise ConfigError(f"scenario TOML: {where} must be an array, got {value!r}")
    return value


def _array(where: str, value) -> tuple:
    """A TOML array of numbers as a tuple; ConfigError naming ``where`` otherwise."""
    _array_of(where, value)
    for x in value:
        if isinstance(x, bool) or not isinstance(x, int | float):
            raise ConfigError(f"scenario TOML: {where} must be an array of numbers, got {value!r}")
    return tuple(value)


def _check_top_types(data: dict) -> None:
    for key, value in data.items():
        types, what = _TOP_TYPES.get(key, ((object,), ""))
        bad_bool = isinstance(value, bool) and bool not in types and types != (object,)
        if not isinstance(value, types) or bad_bool:
            raise ConfigError(f"scenario TOML: {key} must be {what}, got {value!r}")
    for k, tab in enumerate(data.get("torques", [])):
        if not isinstance(tab, dict):
            raise ConfigError(f"scenario TOML: torques[{k}] must be a table, got {tab!r}")


def scenario_from_dict(
    data: dict, base_dir: Path = Path("."), robot: str | None = None, log=None
) -> Resolved:
    """A concrete scenario from a parsed scenario TOML (see ``examples/ur5_notc.toml``).

    Raises:
        ConfigError: naming the key and the value, for any invalid entry.
    """
    _only("scenario", data, _TOP)
    _check_top_types(data)
    try:
        return _scenario_from_dict(data, base_dir, robot, log)
    except (TypeError, ValueError, KeyError, AttributeError, IndexError) as exc:
        if isinstance(exc, ConfigError):
            raise
        # a value of the wrong shape deep inside a table: name it rather than crash
        raise ConfigError(f"scenario TOML: invalid entry ({type(exc).__name__}: {exc})") from None


def _scenario_from_dict(data: dict, base_dir: Path, robot: str | None, log) -> Resolved:
    robot = robot or data.get("robot")
    if not robot:
        raise ConfigError("scenario TOML needs robot = NAME or PATH (or pass --robot)")
    if str(robot).endswith(".urdf") and not Path(robot).is_absolute():
        cand = base_dir / robot
        robot = str(cand) if cand.exists() else robot
    nv = load_robot(robot, with_visuals=False).nv
    kw: dict = {}
    # set-up inputs go to the set-up; scenario fields are overrides, applied as `run --set` would
    for key in ("Ts", "h"):
        if key in data:
            kw[key] = data[key]
    changes = {k: data[k] for k in ("duration", "electrical", "description") if k in data}
    ctl = data.get("controller")
    if isinstance(ctl, dict):
        ctl = dict(ctl)
        if "name" not in ctl or not isinstance(ctl["name"], str):
            raise ConfigError("[controller] needs name = a controller name (notc-pin scenarios)")
        changes["controller"] = ctl.pop("name")
        changes.update({f"controller.{k}": v for k, v in ctl.items()})
    elif ctl is not None:
        changes["controller"] = ctl
    if "perturbation" in data and "perturbation_random" in data:
        raise ConfigError("give either [perturbation] or [perturbation_random], not both")
    if "perturbation" in data:
        kw["perturbation"] = Perturbation.from_dict(data["perturbation"])
    elif "perturbation_random" in data:
        tab = dict(
            _only(
                "perturbation_random",
                data["perturbation_random"],
                {f.name for f in fields(PerturbationDistribution)} | {"seed"},
            )
        )
        if "seed" not in tab:
            raise ConfigError("[perturbation_random] needs an integer seed")
        seed = tab.pop("seed")
        dist = PerturbationDistribution(
            **{k: tuple(v) if isinstance(v, list) else v for k, v in tab.items()}
        )
        kw["perturbation"] = dist.sample(load_robot(robot, with_visuals=False).model, seed)
    else:
        kw["perturbation"] = Perturbation()
    if "reference" in data:
        tab = _only("reference", data["reference"], {f.name for f in fields(ReferenceSpec)})
        tab = {
            k: (
                tuple(
                    _array(f"reference.waypoints[{i}] [rad]", w)
                    for i, w in enumerate(_array_of("reference.waypoints", v))
                )
                if k == "waypoints"
                else tuple(v)
                if isinstance(v, list)
                else v
            )
            for k, v in tab.items()
        }
        if "amplitude" in tab and not isinstance(tab["amplitude"], tuple):
            tab["amplitude"] = (tab["amplitude"],)
        kw["reference"] = ReferenceSpec(**tab)
    if "motors" in data and "motors_file" in data:
        raise ConfigError("give either [motors] or motors_file, not both")
    if "motors_file" in data:
        kw["motors"] = load_motor_toml(base_dir / data["motors_file"])
    elif "motors" in data:
        kw["motors"] = MotorSpec.from_dict(data["motors"])
    gains = _only("gains", data.get("gains", {}), {"bandwidth", "damping", "kp", "kd"})
    for key in ("bandwidth", "damping"):
        if key in gains:
            kw[key] = check_positive(f"gains.{key}", gains[key])
    for key in ("kp", "kd"):
        if key in gains:
            kw[key] = _per_joint(f"gains.{key}", gains[key], nv)
    if "notc" in data:
        tab = _only("notc", data["notc"], {f.name for f in fields(NOTCConfig)})
        changes["notc"] = True
        changes.update({f"notc.{k}": v for k, v in tab.items()})
    torques = []
    for k, tab in enumerate(data.get("torques", [])):
        kind = tab.get("type") if isinstance(tab, dict) else None
        if kind == "step":
            t = _only(f"torques[{k}]", tab, {"type", "time", "torque"})
            torques.append(
                StepDisturbance(
                    t.get("time", 0.0), _per_joint(f"torques[{k}].torque", t.get("torque", 0.0), nv)
                )
            )
        elif kind == "sine":
            t = _only(f"torques[{k}]", tab, {"type", "amplitude", "frequency", "phase", "start"})
            torques.append(
                SineDisturbance(
                    _per_joint(f"torques[{k}].amplitude", t.get("amplitude", 0.0), nv),
                    t.get("frequency", 1.0),
                    t.get("phase", 0.0),
                    t.get("start", 0.0),
                )
            )
        else:
            raise ConfigError(f"[[torques]] entry {k} needs type = 'step' or 'sine', got {tab!r}")
    kw["torques"] = tuple(torques)
    if "friction" in data:
        tab = data["friction"]
        if tab is False or tab == {}:
            kw["friction"] = None
        else:
            t = _only("friction", tab, {"viscous", "coulomb", "smoothing"})
            kw["friction"] = FrictionSpec(
                _per_joint("friction.viscous [N m s/rad]", t.get("viscous", 0.0), nv),
                _per_joint("friction.coulomb [N m]", t.get("coulomb", 0.0), nv),
                t.get("smoothing", 0.01),
            )
    else:
        kw["friction"] = None
    if "payload" in data:
        t = dict(_only("payload", data["payload"], {"frame", "mass", "com", "inertia", "time"}))
        kw["payload_time"] = check_nonnegative("payload.time [s]", t.pop("time", 5.0))
        if "frame" not in t:
            t["frame"] = load_robot(robot, with_visuals=False).end_effector_frame
        kw["payload"] = Payload.from_dict(t)
        kw["payload_mass"] = None
    else:
        kw["payload_mass"] = None
    if "windows" in data:
        t = _only("windows", data["windows"], {"dwell_before", "ramp", "dwell_after"})
        changes.update({f"windows.{k}": list(_array(f"windows.{k} [s]", v)) for k, v in t.items()})
    dur = data.get("duration")
    if isinstance(dur, int | float) and not isinstance(dur, bool):  # refused before the set-up
        check_event(kw.get("payload_time", 5.0) if "payload" in data else None, dur)
    resolved = ndof_scenario(robot, data.get("name"), log=log, **kw)
    sc = apply_overrides(resolved.scenario, changes)
    tables = {k: data[k] for k in ("drive", "sensors", "mechanics") if k in data}
    preset = {}
    if "preset" in tables.get("drive", {}):  # the preset, with the explicit keys winning
        drive = dict(tables.pop("drive"))
        preset["drive.preset"] = drive.pop("preset")
        preset.update({f"drive.{k}": v for k, v in drive.items()})
        preset.update({f"sensors.{k}": v for k, v in tables.pop("sensors", {}).items()})
    if tables:
        sc = sc.with_(realism=Realism.from_dict(tables, nv))
    if preset:
        sc = apply_overrides(sc, preset)
    return replace(resolved, scenario=sc)


def load_scenario_toml(path: str | Path, robot: str | None = None, log=None) -> Resolved:
    """A scenario TOML file -> concrete scenario; ``robot`` overrides the file's ``robot``."""
    path = Path(path)
    return scenario_from_dict(read_toml(path), path.resolve().parent, robot, log)


def load_perturbation_toml(path: str | Path, model: pin.Model | None = None) -> Perturbation:
    """A perturbation file: link tables, ``[default]``, ``[payload]`` (as ``[perturbation]`` of a
    scenario TOML, at top level or under ``[perturbation]``), or ``[random]`` with a seed (drawn
    from :class:`~notc_pin.models.PerturbationDistribution` for ``model``). With ``model`` the
    result is validated against it (link names, masses, inertias)."""
    from notc_pin.models import apply_perturbation

    data = read_toml(path)
    data = data.get("perturbation", data)
    if "random" in data:
        if model is None:
            raise ConfigError(f"{path}: [random] needs the robot model to draw for")
        tab = dict(data["random"])
        if "seed" not in tab:
            raise ConfigError(f"{path}: [random] needs an integer seed")
        seed = tab.pop("seed")
        allowed = {f.name for f in fields(PerturbationDistribution)}
        _only("random", tab, allowed)
        dist = PerturbationDistribution(
            **{k: tuple(v) if isinstance(v, list) else v for k, v in tab.items()}
        )
        return dist.sample(model, seed)
    pert = Perturbation.from_dict(data)
    if model is not None:
        apply_perturbation(model, pert)
    return pert
