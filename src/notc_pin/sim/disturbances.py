"""External joint torques applied to the true arm (joint side, N m): unstructured uncertainty.

Within an RK4 sub-step [t0, t0 + h] the integrator asks for the torque at each stage time
t in {t0, t0 + h/2, t0 + h/2, t0 + h} through :meth:`ExternalTorque.stage_torque`: smooth
torques are evaluated at t (RK4 stays fourth order), switches are decided at t0 (a step at t_s
acts from the sub-step that starts at t_s, never inside the one that ends there).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from bisect import bisect_right
from collections.abc import Sequence

import numpy as np

from notc_pin.errors import ConfigError, check_finite, check_vector

# switch-on tolerance [s]: times computed as k*h land a hair either side of a switch time
SWITCH_TOLERANCE = 1e-9


class ExternalTorque(ABC):
    """A joint-side torque tau_ext(t) [N m] acting on the true arm.

    Attributes:
        smooth: True if the torque varies continuously inside a sub-step, so the integrator
            evaluates :meth:`stage_torque` at every RK4 stage; False (the default) if it is
            piecewise constant with switches only, so one value per sub-step is exact.
    """

    smooth: bool = False

    @abstractmethod
    def torque(self, t: float) -> np.ndarray:
        """tau_ext at time ``t`` [s], shape (nv,). Callers must not modify the returned array."""

    def stage_torque(self, t0: float, t: float) -> np.ndarray:
        """tau_ext [N m] at the RK4 stage time t [s] of the sub-step that starts at t0 [s]:
        switches are taken at t0, smooth variation at t. The default holds the value at t0
        (right for piecewise-constant torques); smooth torques override it."""
        return self.torque(t0)

    def constant_on(self, t0: float, t1: float) -> bool:
        """True if :meth:`torque` is the same at every time in ``[t0, t1]`` [s] (lets the integrator
        evaluate it once per control period). The default, False, is always safe."""
        return False


class NoTorque(ExternalTorque):
    """Zero external torque."""

    def __init__(self, nv: int) -> None:
        self._zero = np.zeros(nv)
        self._zero.setflags(write=False)

    def torque(self, t: float) -> np.ndarray:
        return self._zero

    def constant_on(self, t0: float, t1: float) -> bool:
        return True


class StepTorque(ExternalTorque):
    """A constant torque switched on at ``time`` [s]: ``torque`` [N m] per joint from then on."""

    def __init__(self, time: float, torque: Sequence[float]) -> None:
        self.time = check_finite("StepTorque.time", time)
        self.value = np.array(check_vector("StepTorque.torque", torque))
        self.value.setflags(write=False)
        self._zero = np.zeros_like(self.value)
        self._zero.setflags(write=False)
        self._on_from = self.time - SWITCH_TOLERANCE

    def torque(self, t: float) -> np.ndarray:
        return self.value if t >= self._on_from else self._zero

    def constant_on(self, t0: float, t1: float) -> bool:
        return not (t0 < self._on_from <= t1)

    def __repr__(self) -> str:
        return f"StepTorque(time={self.time}, torque={self.value.tolist()})"


class SineTorque(ExternalTorque):
    """``amplitude`` [N m] * sin(2 pi ``frequency`` [Hz] (t - start) + ``phase`` [rad]) per joint,
    zero before ``start`` [s] (the switch-on at ``start`` is taken at a sub-step start, like a
    step; the sine itself is evaluated at the stage times)."""

    smooth = True

    def __init__(
        self,
        amplitude: Sequence[float],
        frequency: float,
        phase: float = 0.0,
        start: float = 0.0,
    ) -> None:
        self.amplitude = np.array(check_vector("SineTorque.amplitude", amplitude))
        self.frequency = check_finite("SineTorque.frequency (Hz)", frequency)
        self.phase = check_finite("SineTorque.phase (rad)", phase)
        self.start = check_finite("SineTorque.start (s)", start)
        self._out = np.zeros_like(self.amplitude)
        self._w = 2.0 * np.pi * self.frequency
        self._on_from = self.start - SWITCH_TOLERANCE

    def _value(self, on: bool, t: float) -> np.ndarray:
        if not on:
            self._out[:] = 0.0
        else:
            np.multiply(
                self.amplitude, np.sin(self._w * (t - self.start) + self.phase), out=self._out
            )
        return self._out

    def torque(self, t: float) -> np.ndarray:
        return self._value(t >= self._on_from, t)

    def stage_torque(self, t0: float, t: float) -> np.ndarray:
        return self._value(t0 >= self._on_from, t)

    def constant_on(self, t0: float, t1: float) -> bool:
        return t1 < self._on_from


class PiecewiseConstantTorque(ExternalTorque):
    """A sum of :class:`StepTorque` s as one switch table: ``torque(t)`` is one bisection in the
    sorted switch times, whatever the number of steps.

    Args:
        steps: the steps (same joint count); the table's values add the steps that are on in
            the order given, so they equal the plain sum bit for bit.
    """

    def __init__(self, steps: Sequence[StepTorque]) -> None:
        steps = tuple(steps)
        if not steps:
            raise ConfigError("PiecewiseConstantTorque.steps must hold at least one StepTorque")
        nv = steps[0].value.size
        for s in steps:
            if s.value.size != nv:
                raise ConfigError(
                    f"PiecewiseConstantTorque.steps: a step has {s.value.size} joints, not {nv}"
                )
        self.steps = steps
        order = sorted(range(len(steps)), key=lambda k: steps[k]._on_from)
        self._times = [steps[k]._on_from for k in order]
        on = np.zeros(len(steps), dtype=bool)
        table = []
        for j in range(len(order) + 1):  # value after the first j switches
            if j:
                on[order[j - 1]] = True
            v = np.zeros(nv)
            for k, s in enumerate(steps):  # sum in the given order, as a plain loop would
                v += s.value if on[k] else s._zero
            v.setflags(write=False)
            table.append(v)
        self._table = table

    def torque(self, t: float) -> np.ndarray:
        return self._table[bisect_right(self._times, t)]

    def constant_on(self, t0: float, t1: float) -> bool:
        return bisect_right(self._times, t0) == bisect_right(self._times, t1)


def _flatten(parts: Sequence[ExternalTorque]) -> list[ExternalTorque]:
    out: list[ExternalTorque] = []
    for p in parts:
        out.extend(_flatten(p.parts) if isinstance(p, SumTorque) else [p])
    return out


class SumTorque(ExternalTorque):
    """The sum of several external torques. Steps are merged into one
    :class:`PiecewiseConstantTorque` (cheap for many steps), zero torques dropped; the sum is
    smooth (evaluated at the RK4 stage times) if any part is."""

    def __init__(self, parts: Sequence[ExternalTorque]) -> None:
        self.parts = tuple(parts)
        if not self.parts:
            raise ConfigError("SumTorque.parts must hold at least one torque")
        flat = _flatten(self.parts)
        steps = [p for p in flat if isinstance(p, StepTorque)]
        rest = [p for p in flat if not isinstance(p, StepTorque | NoTorque)]
        terms: list[ExternalTorque] = [PiecewiseConstantTorque(steps)] if steps else []
        terms += rest
        self._zero = np.zeros_like(flat[0].torque(0.0), dtype=float)
        self._zero.setflags(write=False)
        self._terms = tuple(terms)
        self.smooth = any(p.smooth for p in terms)
        self._out = np.zeros_like(self._zero)

    def torque(self, t: float) -> np.ndarray:
        terms = self._terms
        if len(terms) == 1:
            return terms[0].torque(t)
        if not terms:
            return self._zero
        self._out[:] = 0.0
        for p in terms:
            self._out += p.torque(t)
        return self._out

    def stage_torque(self, t0: float, t: float) -> np.ndarray:
        terms = self._terms
        if len(terms) == 1:
            return terms[0].stage_torque(t0, t)
        if not terms:
            return self._zero
        self._out[:] = 0.0
        for p in terms:
            self._out += p.stage_torque(t0, t)
        return self._out

    def constant_on(self, t0: float, t1: float) -> bool:
        terms = self._terms
        if len(terms) == 1:
            return terms[0].constant_on(t0, t1)
        return all(p.constant_on(t0, t1) for p in terms)
