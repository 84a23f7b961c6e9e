"""Joint friction of the true arm and the transmission's mechanics (joint side, SI units).

- :class:`JointFriction`: viscous + smooth Coulomb.
- :class:`StribeckFriction`: static Stribeck + Coulomb + viscous curve.
- :class:`LuGreFriction`: the dynamic LuGre model, one bristle state z [rad] per joint.
- :class:`JointElasticity`: gear stiffness k and damping d between rotor and link.
- :class:`Backlash`: a dead zone of width b in the transmission (needs elasticity).

The parameter classes are frozen dataclasses of per-joint tuples, validated at construction;
``from_dict`` builds one from a TOML-style table (a scalar applies to every joint when ``nv`` is
given).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from notc_pin.errors import ConfigError, check_nonnegative, check_positive, check_vector


class JointFriction:
    """Unmodelled joint friction of the true arm (joint side):
    tau_f = -viscous * v - coulomb * tanh(v / smoothing)  [N m].

    Args:
        viscous: per joint [N m s/rad] (>= 0).
        coulomb: per joint [N m] (>= 0).
        smoothing: velocity scale of the smooth sign [rad/s] (> 0).
    """

    def __init__(self, viscous, coulomb, smoothing: float = 0.01) -> None:
        self.viscous = np.array(check_vector("JointFriction.viscous [N m s/rad]", viscous))
        self.coulomb = np.array(check_vector("JointFriction.coulomb [N m]", coulomb))
        if self.viscous.size != self.coulomb.size:
            raise ConfigError("JointFriction.viscous and .coulomb must have the same size")
        for name, arr in (("viscous", self.viscous), ("coulomb", self.coulomb)):
            for k, x in enumerate(arr):
                check_nonnegative(f"JointFriction.{name}[{k}]", x)
        self.smoothing = check_positive("JointFriction.smoothing [rad/s]", smoothing)

    def torque(self, v: np.ndarray) -> np.ndarray:
        """Friction torque [N m] at joint velocity v [rad/s]."""
        return -self.viscous * v - self.coulomb * np.tanh(v / self.smoothing)


# --- parameter dataclasses -------------------------------------------------------------------

_UNITS = {
    "coulomb": "N m",
    "static": "N m",
    "stribeck_velocity": "rad/s",
    "viscous": "N m s/rad",
    "sigma0": "N m/rad",
    "sigma1": "N m s/rad",
    "stiffness": "N m/rad",
    "damping": "N m s/rad",
    "width": "rad",
}


def _vectors(obj, positive: tuple[str, ...], scalars: tuple[str, ...] = ()) -> int:
    """Validate the per-joint tuple fields of a frozen dataclass in place (>= 0, or > 0 for
    ``positive``), check they have one size and return it."""
    cls = type(obj).__name__
    size = None
    for f in fields(obj):
        if f.name in scalars:
            continue
        label = f"{cls}.{f.name} [{_UNITS[f.name]}]"
        vec = check_vector(label, getattr(obj, f.name))
        if size is None:
            size = len(vec)
        elif len(vec) != size:
            raise ConfigError(f"{label} has {len(vec)} entries, the other fields have {size}")
        check = check_positive if f.name in positive else check_nonnegative
        for k, x in enumerate(vec):
            check(f"{cls}.{f.name}[{k}] [{_UNITS[f.name]}]", x)
        object.__setattr__(obj, f.name, vec)
        object.__setattr__(obj, "_" + f.name, np.array(vec))
    if not size:
        raise ConfigError(f"{cls} needs at least one joint")
    return size


def _static_above_coulomb(obj) -> None:
    cls = type(obj).__name__
    for k, (fs, fc) in enumerate(zip(obj.static, obj.coulomb, strict=True)):
        if fs < fc:
            raise ConfigError(
                f"{cls}.static[{k}] = {fs} N m must be >= coulomb[{k}] = {fc} N m (F_s >= F_c)"
            )


def _from_dict(cls, data: dict, nv: int | None):
    """``cls`` from a TOML-style table; a scalar applies to all ``nv`` joints if nv is given."""
    if not isinstance(data, dict):
        raise ConfigError(f"{cls.__name__} table must be a mapping, got {type(data).__name__}")
    names = [f.name for f in fields(cls)]
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ConfigError(f"{cls.__name__} has no field(s) {unknown}; allowed: {names}")
    kwargs = {}
    for key, value in data.items():
        if nv is not None and isinstance(value, int | float) and not isinstance(value, bool):
            if key != "smoothing":
                value = (value,) * nv
        kwargs[key] = value
    try:
        return cls(**kwargs)
    except TypeError as exc:  # a missing field
        raise ConfigError(f"{cls.__name__}: {exc}") from None


def _stribeck_level(fc, fs, vs, v):
    """F_c + (F_s - F_c) exp(-(v / v_s)^2) [N m]."""
    r = v / vs
    return fc + (fs - fc) * np.exp(-r * r)


@dataclass(frozen=True)
class StribeckFriction:
    """Static Stribeck + Coulomb + viscous friction per joint (joint side):

        tau_f = -(F_c + (F_s - F_c) exp(-(v / v_s)^2)) tanh(v / smoothing) - F_v v   [N m]

    Attributes:
        coulomb: F_c, sliding (Coulomb) level [N m] (>= 0).
        static: F_s, breakaway level [N m] (>= F_c).
        stribeck_velocity: v_s [rad/s] (> 0).
        viscous: F_v [N m s/rad] (>= 0).
        smoothing: velocity scale of the smooth sign [rad/s] (> 0).
    """

    coulomb: tuple
    static: tuple
    stribeck_velocity: tuple
    viscous: tuple
    smoothing: float = 0.01

    def __post_init__(self) -> None:
        _vectors(self, positive=("stribeck_velocity",), scalars=("smoothing",))
        _static_above_coulomb(self)
        s = check_positive("StribeckFriction.smoothing [rad/s]", self.smoothing)
        object.__setattr__(self, "smoothing", s)

    @property
    def nv(self) -> int:
        return len(self.coulomb)

    @classmethod
    def from_dict(cls, data: dict, nv: int | None = None) -> StribeckFriction:
        """From a table {coulomb, static, stribeck_velocity, viscous[, smoothing]}."""
        return _from_dict(cls, data, nv)

    def level(self, v: np.ndarray) -> np.ndarray:
        """Stribeck level F_c + (F_s - F_c) exp(-(v/v_s)^2) [N m] at joint speed v [rad/s]."""
        return _stribeck_level(self._coulomb, self._static, self._stribeck_velocity, v)

    def torque(self, v: np.ndarray) -> np.ndarray:
        """Friction torque [N m] at joint velocity v [rad/s]."""
        return -self.level(v) * np.tanh(v / self.smoothing) - self._viscous * v


@dataclass(frozen=True)
class LuGreFriction:
    """LuGre dynamic friction per joint (joint side), bristle deflection z [rad]:

        g(v) = F_c + (F_s - F_c) exp(-(v / v_s)^2)            [N m]
        dz/dt = v - sigma0 |v| z / g(v)                         [rad/s]
        tau_f = -(sigma0 z + sigma1 dz/dt + F_v v)              [N m]

    At constant v, z -> sign(v) g(v) / sigma0 and tau_f -> -(g(v) sign(v) + F_v v), the Stribeck
    curve. Explicit RK4 of z is stable while h sigma0 |v| / F_c < 2.78 (the bristle's
    relaxation rate is sigma0 |v| / g(v)).

    Attributes:
        sigma0: bristle stiffness [N m/rad] (> 0).
        sigma1: bristle damping [N m s/rad] (>= 0).
        coulomb, static, stribeck_velocity, viscous: F_c, F_s [N m] (F_s >= F_c >= 0),
            v_s [rad/s] (> 0), F_v [N m s/rad] (>= 0).
    """

    sigma0: tuple
    sigma1: tuple
    coulomb: tuple
    static: tuple
    stribeck_velocity: tuple
    viscous: tuple

    def __post_init__(self) -> None:
        _vectors(self, positive=("sigma0", "stribeck_velocity"))
        _static_above_coulomb(self)

    @property
    def nv(self) -> int:
        return len(self.coulomb)

    @classmethod
    def from_dict(cls, data: dict, nv: int | None = None) -> LuGreFriction:
        """From a table {sigma0, sigma1, coulomb, static, stribeck_velocity, viscous}."""
        return _from_dict(cls, data, nv)

    def level(self, v: np.ndarray) -> np.ndarray:
        """g(v) = F_c + (F_s - F_c) exp(-(v/v_s)^2) [N m] at joint speed v [rad/s]."""
        return _stribeck_level(self._coulomb, self._static, self._stribeck_velocity, v)

    def bristle_rate(self, v: np.ndarray, z: np.ndarray) -> np.ndarray:
        """dz/dt = v - sigma0 |v| z / g(v) [rad/s]."""
        return v - self._sigma0 * np.abs(v) * z / self.level(v)

    def torque(self, v: np.ndarray, z: np.ndarray, z_rate: np.ndarray) -> np.ndarray:
        """tau_f = -(sigma0 z + sigma1 dz/dt + F_v v) [N m]."""
        return -(self._sigma0 * z + self._sigma1 * z_rate + self._viscous * v)


@dataclass(frozen=True)
class JointElasticity:
    """Elastic transmission per joint (Spong's flexible joint), joint side:
    tau_s = k (theta_m / n - q) + d (omega_m / n - q')  [N m].

    Attributes:
        stiffness: k [N m/rad] (> 0).
        damping: d [N m s/rad] (>= 0).
    """

    stiffness: tuple
    damping: tuple

    def __post_init__(self) -> None:
        _vectors(self, positive=("stiffness",))

    @property
    def nv(self) -> int:
        return len(self.stiffness)

    @classmethod
    def from_dict(cls, data: dict, nv: int | None = None) -> JointElasticity:
        """From a table {stiffness, damping}."""
        return _from_dict(cls, data, nv)


@dataclass(frozen=True)
class Backlash:
    """Backlash of the transmission: a dead zone of total width b [rad, joint side] in the
    deflection delta = theta_m / n - q, i.e. no contact while |delta| <= b / 2. Needs
    :class:`JointElasticity`: tau_s = k deadzone(delta, b) + d (omega_m / n - q') in contact,
    0 in the gap.

    Attributes:
        width: b [rad] (>= 0; 0 is no backlash).
    """

    width: tuple

    def __post_init__(self) -> None:
        _vectors(self, positive=())

    @property
    def nv(self) -> int:
        return len(self.width)

    @classmethod
    def from_dict(cls, data: dict, nv: int | None = None) -> Backlash:
        """From a table {width}."""
        return _from_dict(cls, data, nv)


def deadzone(delta: np.ndarray, half_width: np.ndarray) -> np.ndarray:
    """delta - b/2 above b/2, delta + b/2 below -b/2, 0 in between [rad]."""
    return np.maximum(delta - half_width, 0.0) + np.minimum(delta + half_width, 0.0)
