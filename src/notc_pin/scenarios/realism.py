"""What a scenario adds to the ideal loop: the drive (supply saturation, current limit, PWM
resolution), the sensing chain (encoder, velocity estimate, computation delay, current sensor:
``[sensors] current_sensor = true``) and the true plant's
mechanics beyond rigid gears (Stribeck or LuGre friction, elastic joints, backlash). Each part is
optional; the paper's runs have none. TOML tables ``[drive]``, ``[sensors]``, ``[mechanics]``."""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

from notc_pin.errors import ConfigError
from notc_pin.sim import (
    Backlash,
    DriveSpec,
    JointElasticity,
    LuGreFriction,
    SensorSpec,
    StribeckFriction,
)

FRICTION_TYPES = {"stribeck": StribeckFriction, "lugre": LuGreFriction}


def _plain(value):
    """JSON/TOML-friendly: tuples as lists."""
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def _table(obj) -> dict:
    return {f.name: _plain(getattr(obj, f.name)) for f in fields(obj)}


def _only(where: str, data, allowed) -> dict:
    if not isinstance(data, dict):
        raise ConfigError(f"[{where}] must be a table, got {data!r}")
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        raise ConfigError(f"[{where}] has unknown keys {unknown}; allowed {sorted(allowed)}")
    return data


def _vector_fields(data: dict) -> dict:
    return {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}


@dataclass(frozen=True)
class Realism:
    """The non-ideal parts of one run.

    Attributes:
        drive: between controller and motor (:class:`notc_pin.sim.DriveSpec`), or None (the
            commanded voltage reaches the motor).
        sensors: between plant and controller (:class:`notc_pin.sim.SensorSpec`), or None (the
            controller reads the true q and q').
        friction: a Stribeck or LuGre friction model of the true arm's joints, or None.
        elasticity: elastic joints (:class:`notc_pin.sim.JointElasticity`), or None (rigid gears).
        backlash: a dead zone in the transmission (:class:`notc_pin.sim.Backlash`, needs
            ``elasticity``), or None.
    """

    drive: DriveSpec | None = None
    sensors: SensorSpec | None = None
    friction: StribeckFriction | LuGreFriction | None = None
    elasticity: JointElasticity | None = None
    backlash: Backlash | None = None

    def __post_init__(self) -> None:
        for name, kinds in (
            ("drive", (DriveSpec,)),
            ("sensors", (SensorSpec,)),
            ("friction", (StribeckFriction, LuGreFriction)),
            ("elasticity", (JointElasticity,)),
            ("backlash", (Backlash,)),
        ):
            value = getattr(self, name)
            if value is not None and not isinstance(value, kinds):
                raise ConfigError(
                    f"Realism.{name} must be one of {[k.__name__ for k in kinds]} or None, "
                    f"got {type(value).__name__}"
                )
        if self.backlash is not None and self.elasticity is None:
            raise ConfigError(
                "backlash needs elastic joints (the spring acts outside the gap): give [mechanics] "
                "elasticity too"
            )

    @property
    def is_ideal(self) -> bool:
        return all(getattr(self, f.name) is None for f in fields(self))

    def plant_options(self) -> dict:
        """Keyword arguments of :class:`notc_pin.sim.Plant` for the mechanics."""
        return {
            "friction_model": self.friction,
            "elasticity": self.elasticity,
            "backlash": self.backlash,
        }

    def loop_options(self) -> dict:
        """Keyword arguments of :func:`notc_pin.sim.simulate` for the drive and the sensors."""
        return {"drive": self.drive, "sensors": self.sensors}

    def to_dict(self) -> dict:
        """``{"drive": {...}, "sensors": {...}, "mechanics": {...}}`` (absent parts left out);
        the inverse of :meth:`from_dict`."""
        out: dict = {}
        if self.drive is not None:
            out["drive"] = _table(self.drive)
        if self.sensors is not None:
            out["sensors"] = _table(self.sensors)
            if not self.sensors.current_sensor:  # off: the table as before the current sensor
                for key in ("current_sensor", "current_noise_std", "current_resolution"):
                    del out["sensors"][key]
        mech: dict = {}
        if self.friction is not None:
            kind = next(k for k, c in FRICTION_TYPES.items() if isinstance(self.friction, c))
            mech["friction"] = {"type": kind} | _table(self.friction)
        if self.elasticity is not None:
            mech["elasticity"] = _table(self.elasticity)
        if self.backlash is not None:
            mech["backlash"] = _table(self.backlash)
        if mech:
            out["mechanics"] = mech
        return out

    @classmethod
    def from_dict(cls, data: dict, nv: int | None = None) -> Realism:
        """From TOML-like tables ``drive``, ``sensors`` and ``mechanics`` (with ``friction``
        ``{type = "stribeck" | "lugre", ...}``, ``elasticity``, ``backlash``); one number means every
        joint when ``nv`` is given. ConfigError names an unknown key or a bad value."""
        _only("realism", data, {"drive", "sensors", "mechanics"})
        drive = sensors = friction = elasticity = backlash = None
        if data.get("drive") is not None:
            tab = _only("drive", data["drive"], {f.name for f in fields(DriveSpec)})
            drive = DriveSpec(**_vector_fields(tab))
        if data.get("sensors") is not None:
            tab = _only("sensors", data["sensors"], {f.name for f in fields(SensorSpec)})
            sensors = SensorSpec(**tab)
        mech = data.get("mechanics") or {}
        _only("mechanics", mech, {"friction", "elasticity", "backlash"})
        if mech.get("friction") is not None:
            tab = dict(_only("mechanics.friction", mech["friction"], _friction_keys()))
            kind = tab.pop("type", None)
            if kind not in FRICTION_TYPES:
                raise ConfigError(
                    f"[mechanics.friction] type must be one of {sorted(FRICTION_TYPES)}, got {kind!r}"
                )
            friction = FRICTION_TYPES[kind].from_dict(tab, nv)
        if mech.get("elasticity") is not None:
            elasticity = JointElasticity.from_dict(mech["elasticity"], nv)
        if mech.get("backlash") is not None:
            backlash = Backlash.from_dict(mech["backlash"], nv)
        return cls(drive, sensors, friction, elasticity, backlash)


def _friction_keys() -> set[str]:
    keys = {"type"}
    for cls in FRICTION_TYPES.values():
        keys |= {f.name for f in fields(cls)}
    return keys


# ---------------------------------------------------------------------------------------------
# presets


@dataclass(frozen=True)
class DrivePreset:
    """The numbers of a lab drive and sensing chain (docs/drive-and-sensing.md names the
    component class of each).

    Attributes:
        supply_voltage: V_s [V] of every motor.
        drive_peak_current: the drive's peak output current [A]; the current limit of a motor is
            the lower of it and the motor's stall current at the supply, V_s / R (true motor).
        counts_per_rev: motor-side encoder counts per revolution (after quadrature decoding).
        velocity_cutoff_hz: cut-off [Hz] of the backward difference's first-order low-pass.
        delay_periods: computation delay [control periods].
        static_ratio: Stribeck F_s / F_c [-] (F_c and F_v: the scenario's friction, or the
            set-up's rule, Coulomb 2 % and viscous 1 % per rad/s of the effort limit).
        stribeck_velocity: v_s [rad/s], joint side.
        smoothing: eps [rad/s] of the Stribeck model's tanh(v / eps).
    """

    supply_voltage: float
    drive_peak_current: float
    counts_per_rev: int
    velocity_cutoff_hz: float
    delay_periods: int
    static_ratio: float
    stribeck_velocity: float
    smoothing: float

    def current_limits(self, resistances) -> tuple[float, ...]:
        """i_max [A] per motor: min(drive peak current, V_s / R) with R [ohm] per motor."""
        return tuple(min(self.drive_peak_current, self.supply_voltage / r) for r in resistances)

    def realism(self, resistances, coulomb, viscous, supply=None, current_limit=None) -> Realism:
        """The preset for motors of resistances R [ohm] and joints of Coulomb friction F_c [N m]
        and viscous friction F_v [N m s/rad] (one per joint); ``supply`` [V] and
        ``current_limit`` [A] per motor (a sized motor's rating) replace the preset's."""
        limits = self.current_limits(resistances)
        if supply is not None:
            limits = tuple(
                min(i, v / r) for i, v, r in zip(limits, supply, resistances, strict=True)
            )
        if current_limit is not None:
            limits = tuple(float(i) for i in current_limit)
        return Realism(
            drive=DriveSpec(
                supply_voltage=self.supply_voltage if supply is None else tuple(supply),
                current_limit=limits,
            ),
            sensors=SensorSpec(
                counts_per_rev=self.counts_per_rev,
                velocity_cutoff_hz=self.velocity_cutoff_hz,
                delay_periods=self.delay_periods,
            ),
            friction=StribeckFriction(
                coulomb=tuple(float(c) for c in coulomb),
                static=tuple(self.static_ratio * float(c) for c in coulomb),
                stribeck_velocity=tuple(self.stribeck_velocity for _ in coulomb),
                viscous=tuple(float(v) for v in viscous),
                smoothing=self.smoothing,
            ),
        )


PRESETS: dict[str, DrivePreset] = {
    "realistic": DrivePreset(
        supply_voltage=24.0,  # a 24 V lab supply
        drive_peak_current=4.0,  # 4-quadrant servo controller class of 2 A continuous, 4 A peak
        counts_per_rev=2000,  # 500-line quadrature encoder, 4 counts per line
        velocity_cutoff_hz=50.0,
        delay_periods=1,  # the command computed at t_k is applied at t_{k+1}
        static_ratio=1.5,
        stribeck_velocity=0.05,
        smoothing=0.005,
    ),
}
"""The drive presets by name (``--drive NAME``, ``[drive] preset = NAME``)."""


def drive_preset(name) -> DrivePreset:
    """The preset called ``name``; ConfigError listing the valid names otherwise."""
    if not isinstance(name, str) or name not in PRESETS:
        raise ConfigError(f"unknown drive preset {name!r}; valid presets: {sorted(PRESETS)}")
    return PRESETS[name]


def merged(preset: Realism, explicit: dict) -> Realism:
    """``preset`` with explicit ``drive.<field>`` / ``sensors.<field>`` values put in (they win)."""
    parts = {"drive": {}, "sensors": {}}
    for key, value in explicit.items():
        head, _, name = key.partition(".")
        if head not in parts or not name:
            raise ConfigError(f"explicit key {key!r} is not drive.<field> or sensors.<field>")
        allowed = {f.name for f in fields(DriveSpec if head == "drive" else SensorSpec)}
        if name not in allowed:
            raise ConfigError(f"[{head}] has unknown key {name!r}; allowed {sorted(allowed)}")
        parts[head][name] = tuple(value) if isinstance(value, list) else value
    drive, sensors = preset.drive, preset.sensors
    if parts["drive"]:
        drive = replace(drive, **parts["drive"])
    if parts["sensors"]:
        sensors = replace(sensors, **parts["sensors"])
    return Realism(drive, sensors, preset.friction, preset.elasticity, preset.backlash)
