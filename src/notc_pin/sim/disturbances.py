"""External joint torques applied to the true arm (joint side, N m): unstructured uncertainty."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np

from notc_pin.errors import check_finite, check_vector


class ExternalTorque(ABC):
    """A joint-side torque tau_ext(t) [N m] acting on the true arm."""

    @abstractmethod
    def torque(self, t: float) -> np.ndarray:
        """tau_ext at time ``t`` [s], shape (nv,). Callers must not modify the returned array."""

    def constant_on(self, t0: float, t1: float) -> bool:
        """True if :meth:`torque` is the same at every time in [t0, t1] [s] (lets the integrator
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
        # switch-on tolerance: times computed as k*h land a hair either side of the step time
        self._on_from = self.time - 1e-9

    def torque(self, t: float) -> np.ndarray:
        return self.value if t >= self._on_from else self._zero

    def constant_on(self, t0: float, t1: float) -> bool:
        return not (t0 < self._on_from <= t1)

    def __repr__(self) -> str:
        return f"StepTorque(time={self.time}, torque={self.value.tolist()})"


class SineTorque(ExternalTorque):
    """``amplitude`` [N m] * sin(2 pi ``frequency`` [Hz] (t - start) + ``phase`` [rad]) per joint,
    zero before ``start`` [s]."""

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

    def torque(self, t: float) -> np.ndarray:
        if t < self.start:
            self._out[:] = 0.0
        else:
            np.multiply(
                self.amplitude, np.sin(self._w * (t - self.start) + self.phase), out=self._out
            )
        return self._out

    def constant_on(self, t0: float, t1: float) -> bool:
        return t1 < self.start


class SumTorque(ExternalTorque):
    """The sum of several external torques."""

    def __init__(self, parts: Sequence[ExternalTorque]) -> None:
        self.parts = tuple(parts)
        if not self.parts:
            raise ValueError("SumTorque needs at least one part")
        self._out = np.zeros_like(self.parts[0].torque(0.0), dtype=float)

    def torque(self, t: float) -> np.ndarray:
        if len(self.parts) == 1:
            return self.parts[0].torque(t)
        self._out[:] = 0.0
        for p in self.parts:
            self._out += p.torque(t)
        return self._out

    def constant_on(self, t0: float, t1: float) -> bool:
        return all(p.constant_on(t0, t1) for p in self.parts)
