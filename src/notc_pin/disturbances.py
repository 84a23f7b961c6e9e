"""External joint torques applied to the true arm (joint side, N m): unstructured uncertainty."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np

from .errors import check_finite, check_vector


class ExternalTorque(ABC):
    """A joint-side torque tau_ext(t) [N m] acting on the true arm."""

    @abstractmethod
    def torque(self, t: float) -> np.ndarray:
        """tau_ext at time ``t`` [s], shape (nv,). Callers must not modify the returned array."""


class NoTorque(ExternalTorque):
    """Zero external torque."""

    def __init__(self, nv: int) -> None:
        self._zero = np.zeros(nv)
        self._zero.setflags(write=False)

    def torque(self, t: float) -> np.ndarray:
        return self._zero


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

    def __repr__(self) -> str:
        return f"StepTorque(time={self.time}, torque={self.value.tolist()})"
