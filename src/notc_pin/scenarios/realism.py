"""What a scenario adds to the ideal loop: the drive (supply saturation, current limit, PWM
resolution), the sensing chain (encoder, velocity estimate, computation delay) and the true plant's
mechanics beyond rigid gears (Stribeck or LuGre friction, elastic joints, backlash). Each part is
optional; the paper's runs have none. TOML tables ``[drive]``, ``[sensors]``, ``[mechanics]``."""

from __future__ import annotations

from dataclasses import dataclass, fields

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
