"""One way to change a scenario: dotted keys, as used by ``notc-pin run --set KEY=VALUE``, its
options (``--duration`` is ``duration``), sweep files and scenario TOML files.

Keys (a value always *sets* the field):

* a :class:`~notc_pin.scenarios.scenario.Scenario` field: ``name``, ``description``, ``duration``,
  ``Ts``, ``h`` [s], ``log_every`` (keep every K-th control row), ``electrical``, ``controller``;
  ``kp``, ``kd`` (lists, V/rad and V s/rad per
  joint, or one number for every joint) or ``kp.<j>`` (joint j from 1);
* ``controller.<param>``: a parameter of the controller (:func:`notc_pin.control.parameter_names`);
* ``notc``: ``true`` / ``false`` (add the set-up's compensator / remove it); ``notc.<field>`` of
  :class:`~notc_pin.scenarios.scenario.NOTCConfig` (``learning_rate``, ``seed``, ``hidden``, ...);
* ``perturbation.<link>.<field>`` of :class:`~notc_pin.models.LinkPerturbation` (``mass_scale``,
  ``length_scale``, ``inertia_scale``, ``com_offset``); other links keep their values;
* ``disturbance = false``, ``disturbance.time`` [s], ``disturbance.torque`` [N m per joint];
* ``noise = false``, ``noise.q_std`` [rad], ``noise.seed``;
* ``friction = false``; ``payload = false``, ``payload.time`` [s], ``payload.mass`` [kg];
* ``drive = false``, ``drive.<field>`` of :class:`~notc_pin.sim.DriveSpec` (``supply_voltage`` [V],
  ``current_limit`` [A], ``bits``); ``sensors = false``, ``sensors.<field>`` of
  :class:`~notc_pin.sim.SensorSpec` (``counts_per_rev``, ``velocity_cutoff_hz``, ``delay_periods``,
  ``current_sensor``, ``current_noise_std`` [A], ``current_resolution`` [A], ...); ``drive.preset`` = a preset name is a choice of the spec
  (:class:`notc_pin.scenarios.spec.ExperimentSpec`), resolved with the set-up, the explicit
  ``drive.*`` / ``sensors.*`` keys winning over its values, ``kp`` / ``kd`` over its gains;
* ``mechanics`` = a table (``[mechanics]`` of :mod:`notc_pin.scenarios.realism`: friction
  model, elastic joints, backlash);
* ``torques`` = an array of tables (``type = "step"`` or ``"sine"``,
  :func:`notc_pin.scenarios.options.torques_option`), replacing the further torques;
* ``windows.<dwell_before|ramp|dwell_after>`` = ``[t0, t1]`` [s], or ``false`` (no such window).
  A new ``duration``, ``disturbance`` or ``payload`` moves the windows that are not given and no
  longer lie on their segment of the reference, and refuses an event outside the run
  (the window rule of :mod:`notc_pin.scenarios.setup`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields, replace

import tomllib

from notc_pin.analysis.metrics import Windows
from notc_pin.control import parameter_names, resolve
from notc_pin.errors import ConfigError
from notc_pin.models import LinkPerturbation, Payload, Perturbation, Reference, load_robot
from notc_pin.scenarios.realism import Realism
from notc_pin.scenarios.scenario import (
    NOTCConfig,
    Scenario,
    StepDisturbance,
)
from notc_pin.sim import DriveSpec, MeasurementNoise, SensorSpec

SCENARIO_FIELDS = (
    "name",
    "description",
    "duration",
    "Ts",
    "h",
    "log_every",
    "electrical",
    "controller",
)
WINDOW_NAMES = ("dwell_before", "ramp", "dwell_after")
_LINK_FIELDS = tuple(f.name for f in fields(LinkPerturbation))
_NOTC_FIELDS = tuple(f.name for f in fields(NOTCConfig))
_DRIVE_FIELDS = tuple(f.name for f in fields(DriveSpec))
_SENSOR_FIELDS = tuple(f.name for f in fields(SensorSpec))


def override_keys() -> list[str]:
    """The key patterns :func:`apply_overrides` accepts (for error messages and help)."""
    return [
        *SCENARIO_FIELDS,
        "kp",
        "kd",
        "kp.<joint>",
        "kd.<joint>",
        "controller.<param>",
        "notc",
        *(f"notc.{f}" for f in _NOTC_FIELDS),
        *(f"perturbation.<link>.{f}" for f in _LINK_FIELDS),
        "disturbance",
        "disturbance.time",
        "disturbance.torque",
        "noise",
        "noise.q_std",
        "noise.seed",
        "friction",
        "payload",
        "payload.time",
        "payload.mass",
        "drive",
        "drive.preset",
        "mechanics",
        "torques",
        *(f"drive.{f}" for f in _DRIVE_FIELDS),
        "sensors",
        *(f"sensors.{f}" for f in _SENSOR_FIELDS),
        *(f"windows.{w}" for w in WINDOW_NAMES),
    ]


def _unknown(key: str) -> ConfigError:
    return ConfigError(f"unknown key {key!r}; valid keys: {', '.join(override_keys())}")


def default_notc(sc: Scenario) -> NOTCConfig:
    """The compensator ``notc = true`` adds: the set-up's (recorded in ``sc.setup["notc"]``), else
    the paper's."""
    setup_notc = (sc.setup or {}).get("notc")
    return NOTCConfig(**setup_notc) if isinstance(setup_notc, dict) else NOTCConfig()


def check_key(key: str) -> None:
    """ConfigError (listing the valid keys) unless ``key`` is an override key."""
    parts = key.split(".")
    head = parts[0]
    ok = (
        key in SCENARIO_FIELDS
        or key in ("kp", "kd", "notc", "disturbance", "noise", "friction", "payload")
        or key in ("mechanics", "torques")
        or key in ("drive", "sensors")
        or key == "drive.preset"
        or (head == "drive" and len(parts) == 2 and parts[1] in _DRIVE_FIELDS)
        or (head == "sensors" and len(parts) == 2 and parts[1] in _SENSOR_FIELDS)
        or (head in ("kp", "kd") and len(parts) == 2)
        or (head == "controller" and len(parts) == 2)
        or (head == "notc" and len(parts) == 2 and parts[1] in _NOTC_FIELDS)
        or (head == "perturbation" and len(parts) == 3 and parts[2] in _LINK_FIELDS)
        or (head == "disturbance" and len(parts) == 2 and parts[1] in ("time", "torque"))
        or (head == "noise" and len(parts) == 2 and parts[1] in ("q_std", "seed"))
        or (head == "payload" and len(parts) == 2 and parts[1] in ("time", "mass"))
        or (head == "windows" and len(parts) == 2 and parts[1] in WINDOW_NAMES)
    )
    if not ok:
        raise _unknown(key)


def _joint(key: str, text: str, n: int) -> int:
    try:
        j = int(text) - 1
    except ValueError:
        j = -1
    if not 0 <= j < n:
        raise ConfigError(f"key {key!r}: joint must be 1..{n}")
    return j


def _gains(key: str, value, n: int) -> list:
    if isinstance(value, list | tuple):
        return list(value)
    return [value] * n


def apply_overrides(sc: Scenario, changes: Mapping[str, object]) -> Scenario:
    """``sc`` with every ``key = value`` of ``changes`` applied (keys in the module docstring),
    validated again; ConfigError names the key."""
    for key in changes:
        check_key(key)
    if "drive.preset" in changes:
        raise ConfigError(
            "drive.preset is a choice of the experiment, not a value: give it to the spec "
            "(--drive NAME, drive = NAME in a TOML or a sweep's [sweep], nc.scenario(drive=...))"
        )
    fields_: dict = {}
    controller = changes.get("controller", sc.controller)
    base, alias_notc = resolve(controller)
    params = dict(sc.controller_params) if base == sc.controller else {}
    notc = sc.notc
    if alias_notc is not None:
        notc = replace(notc or default_notc(sc), **alias_notc)
    links = sc.perturbation.as_dict()
    dist, noise, friction, payload = sc.disturbance, sc.noise, sc.friction, sc.payload
    realism = sc.realism or Realism()
    chain: dict[str, dict] = {"drive": {}, "sensors": {}}
    kp, kd = list(sc.kp), list(sc.kd)
    torques = sc.torques
    given: dict = {}  # windows.* keys
    for key in sorted(changes):
        val = changes[key]
        parts = key.split(".")
        head = parts[0]
        try:
            if key in SCENARIO_FIELDS:
                if key != "controller":
                    fields_[key] = val
            elif head in ("kp", "kd"):
                gains = kp if head == "kp" else kd
                if len(parts) == 1:
                    gains[:] = _gains(key, val, len(gains))
                else:
                    gains[_joint(key, parts[1], len(gains))] = val
            elif head == "controller":
                if parts[1] not in parameter_names(base):
                    raise ConfigError(
                        f"key {key!r}: controller {base!r} has no parameter {parts[1]!r}; "
                        f"valid keys: {list(parameter_names(base))}"
                    )
                params[parts[1]] = val
            elif key == "notc":
                if not isinstance(val, bool):
                    raise ConfigError(f"key 'notc' must be true or false, got {val!r}")
                notc = (notc or default_notc(sc)) if val else None
            elif head == "notc":
                if changes.get("notc", True) is not False:  # notc = false wins over notc.*
                    notc = replace(notc or default_notc(sc), **{parts[1]: val})
            elif head == "perturbation":
                lp = links.get(parts[1], sc.perturbation.default or LinkPerturbation())
                v = tuple(val) if parts[2] == "com_offset" else val
                links[parts[1]] = replace(lp, **{parts[2]: v})
            elif key == "disturbance":
                if val is not False:
                    raise ConfigError("key 'disturbance' can only be false (no step load)")
                dist = None
            elif head == "disturbance":
                v = tuple(val) if parts[1] == "torque" else val
                if dist is None:  # a new step: the usual -2 N m on every joint, at 5 s
                    dist = StepDisturbance(torque=tuple(-2.0 for _ in sc.kp))
                dist = replace(dist, **{parts[1]: v})
            elif key in ("noise", "friction", "payload"):
                if val is not False:
                    raise ConfigError(f"key {key!r} can only be false (remove it)")
                noise = None if key == "noise" else noise
                friction = None if key == "friction" else friction
                payload = None if key == "payload" else payload
            elif head == "noise":
                noise = replace(noise or MeasurementNoise(), **{parts[1]: val})
            elif head == "payload":
                if payload is None:
                    raise ConfigError(f"key {key!r}: the scenario has no payload to change")
                if parts[1] == "time":
                    payload = replace(payload, time=val)
                else:
                    p = payload.payload
                    payload = replace(payload, payload=Payload(p.frame, val, p.com, p.inertia))
            elif key == "torques":
                from notc_pin.scenarios.options import torques_option

                torques = torques_option(val, len(sc.kp))
            elif key == "mechanics":
                mech = Realism.from_dict({"mechanics": val}, len(sc.kp))
                realism = replace(
                    realism,
                    **{
                        k: getattr(mech, k)
                        for k in ("friction", "elasticity", "backlash")
                        if getattr(mech, k) is not None
                    },
                )
            elif key in ("drive", "sensors"):
                if val is not False:
                    raise ConfigError(f"key {key!r} can only be false (remove it)")
                realism = replace(realism, **{key: None})
            elif head in ("drive", "sensors"):  # set together below (bits needs the supply)
                chain[head][parts[1]] = tuple(val) if isinstance(val, list) else val
            elif head == "windows":
                if val is True:
                    raise ConfigError(f"key {key!r} is [t0, t1] [s] or false, got true")
                given[parts[1]] = None if val is False else tuple(val)
        except TypeError as exc:
            raise ConfigError(f"key {key!r}: bad value {val!r} ({exc})") from None
    for head, values in chain.items():
        if values:
            part = getattr(realism, head) or (DriveSpec() if head == "drive" else SensorSpec())
            try:
                realism = replace(realism, **{head: replace(part, **values)})
            except TypeError as exc:
                raise ConfigError(f"[{head}]: bad values {values!r} ({exc})") from None
    windows = {n: getattr(sc.windows, n) for n in WINDOW_NAMES}
    if any(k == "duration" or k.split(".")[0] in ("disturbance", "payload") for k in changes):
        windows = _follow_segments(sc, fields_.get("duration", sc.duration), dist, payload)
    fields_.update(
        windows=Windows(**(windows | given)),
        controller=base,
        controller_params=tuple(sorted(params.items())),
        notc=notc,
        perturbation=Perturbation(links, sc.perturbation.default, sc.perturbation.payload),
        disturbance=dist,
        noise=noise,
        friction=friction,
        payload=payload,
        realism=None if realism.is_ideal else realism,
        torques=torques,
        kp=tuple(kp),
        kd=tuple(kd),
    )
    return sc.with_(**fields_)


def _follow_segments(sc: Scenario, duration, dist, payload) -> dict:
    """The windows of ``sc`` moved onto its reference's segments for a new duration or event."""
    from notc_pin.scenarios.windows import _windows_for, event_time

    if isinstance(duration, bool) or not isinstance(duration, int | float):
        raise ConfigError(f"key 'duration' must be a number of seconds, got {duration!r}")
    if sc.reference_spec is not None:
        reference = sc.reference_spec.build(load_robot(sc.urdf, with_visuals=False).model)
    else:
        ref = sc.reference
        reference = ref if isinstance(ref, Reference) else ref()
    win = _windows_for(reference, event_time(dist, payload), float(duration), sc.windows)
    return {n: getattr(win, n) for n in WINDOW_NAMES}


def parse_assignment(text: str) -> tuple[str, object]:
    """``"KEY=VALUE"`` -> (key, value); the value is read as TOML (``0.1``, ``true``,
    ``[1, 2]``, ``"text"``), or kept as a string when it is not TOML."""
    if "=" not in text:
        raise ConfigError(f"--set expects KEY=VALUE, got {text!r}")
    key, raw = (s.strip() for s in text.split("=", 1))
    if not key:
        raise ConfigError(f"--set expects KEY=VALUE, got {text!r}")
    check_key(key)
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value
