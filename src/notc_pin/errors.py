"""Exceptions and validation helpers shared by every module.

Every error raised for bad input is a :class:`ConfigError` (a ``ValueError``) whose message names
the field, the value given and what is allowed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


class ConfigError(ValueError):
    """A parameter, file or option is invalid; the message names the field and the allowed range."""


class RobotModelError(ConfigError):
    """A URDF or robot description cannot be turned into a valid model."""


class SimulationDiverged(RuntimeError):
    """The simulated state left its physical bounds (non-finite, runaway current or speed)."""


def check_finite(name: str, value: float) -> float:
    """Return ``value`` as float, or raise ConfigError if it is not a finite real number
    (booleans and strings are refused, not converted)."""
    if isinstance(value, bool | str | bytes):
        raise ConfigError(f"{name} must be a finite number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a finite number, got {value!r}") from None
    if not math.isfinite(x):
        raise ConfigError(f"{name} must be a finite number, got {value!r}")
    return x


def check_positive(name: str, value: float) -> float:
    """Return ``value`` as float, or raise ConfigError unless it is finite and > 0."""
    x = check_finite(name, value)
    if x <= 0.0:
        raise ConfigError(f"{name} must be > 0, got {value!r}")
    return x


def check_nonnegative(name: str, value: float) -> float:
    """Return ``value`` as float, or raise ConfigError unless it is finite and >= 0."""
    x = check_finite(name, value)
    if x < 0.0:
        raise ConfigError(f"{name} must be >= 0, got {value!r}")
    return x


def check_vector(name: str, value: Sequence[float] | np.ndarray, size: int | None = None) -> tuple:
    """Return ``value`` as a tuple of finite floats of length ``size`` (any length if None);
    booleans and strings are refused, not converted."""
    items = value if isinstance(value, list | tuple) else [value]
    if any(isinstance(x, bool | str | bytes) for x in items):
        raise ConfigError(f"{name} must be a vector of numbers, got {value!r}")
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a vector of numbers, got {value!r}") from None
    if size is not None and arr.size != size:
        raise ConfigError(f"{name} must have {size} entries, got {arr.size}: {value!r}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name} must contain only finite numbers, got {value!r}")
    return tuple(float(x) for x in arr)
