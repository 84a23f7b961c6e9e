"""Unmodelled joint friction of the true arm (joint side)."""

from __future__ import annotations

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
