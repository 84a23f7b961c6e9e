"""Geared permanent-magnet DC motors, one per joint.

Per joint k (motor side ``theta_m = n q``):

* electrical: ``L di/dt + R i + K_b theta_m_dot = V``;
* mechanical, reflected to the joint: the rotor inertia adds ``n^2 J_m`` to the joint's
  inertia (Pinocchio's ``model.armature``), the rotor's viscous friction adds ``n^2 B_m q_dot``
  and the motor delivers ``n K_m i`` to the joint (joint side, N m).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np

from .errors import ConfigError, check_nonnegative, check_positive


@dataclass(frozen=True)
class DCMotor:
    """One geared DC motor.

    Attributes:
        R: armature resistance [ohm] (> 0).
        L: armature inductance [H] (> 0; the reduced model ignores it).
        K_b: back-EMF constant [V s/rad], motor side.
        K_m: torque constant [N m/A], motor side.
        J_m: rotor inertia [kg m^2], motor side.
        B_m: rotor viscous friction [N m s/rad], motor side (>= 0).
        n: gear reduction theta_motor / q_joint [-] (> 0).
    """

    R: float
    L: float
    K_b: float
    K_m: float
    J_m: float
    B_m: float
    n: float

    def __post_init__(self) -> None:
        for f in fields(self):
            check = check_nonnegative if f.name == "B_m" else check_positive
            object.__setattr__(self, f.name, check(f"DCMotor.{f.name}", getattr(self, f.name)))

    @property
    def electrical_time_constant(self) -> float:
        """L / R [s]."""
        return self.L / self.R

    def stall_torque(self, voltage: float) -> float:
        """Joint-side stall torque n K_m V / R [N m] at supply ``voltage`` [V]."""
        return self.n * self.K_m * voltage / self.R

    def with_gear(self, n: float) -> DCMotor:
        """A copy with gear reduction ``n``."""
        return DCMotor(self.R, self.L, self.K_b, self.K_m, self.J_m, self.B_m, n)


class MotorBank:
    """The motors of all joints, as per-joint arrays (SI, motor side unless noted).

    Attributes (each shape (nv,)): ``R``, ``L``, ``K_b``, ``K_m``, ``J_m``, ``B_m``, ``n``,
    ``armature`` = n^2 J_m [kg m^2, joint side], ``viscous`` = n^2 B_m [N m s/rad, joint side],
    ``torque_gain`` = n K_m [N m/A, joint side].
    """

    def __init__(self, motors: Sequence[DCMotor]) -> None:
        motors = tuple(motors)
        if not motors:
            raise ConfigError("MotorBank needs at least one DCMotor, got none")
        for k, m in enumerate(motors):
            if not isinstance(m, DCMotor):
                raise ConfigError(f"MotorBank motor {k} must be a DCMotor, got {type(m).__name__}")
        self.motors = motors
        for name in ("R", "L", "K_b", "K_m", "J_m", "B_m", "n"):
            arr = np.array([getattr(m, name) for m in motors], dtype=float)
            arr.setflags(write=False)
            setattr(self, name, arr)
        self.armature = self.n**2 * self.J_m
        self.viscous = self.n**2 * self.B_m
        self.torque_gain = self.n * self.K_m
        for arr in (self.armature, self.viscous, self.torque_gain):
            arr.setflags(write=False)

    def __len__(self) -> int:
        return len(self.motors)

    def __repr__(self) -> str:
        return f"MotorBank({list(self.motors)!r})"

    def check_size(self, nv: int, what: str = "robot") -> None:
        """Raise ConfigError unless there is one motor per joint velocity of ``what``."""
        if len(self) != nv:
            raise ConfigError(
                f"MotorBank has {len(self)} motors but the {what} has {nv} joints (nv); "
                "give one DCMotor per joint"
            )


# Table I of the paper, with the gear reductions of DESIGN.md section 1 (shoulder 88, elbow 210).
PAPER_GEARS = (88.0, 210.0)


def paper_motor(accurate: bool, n: float) -> DCMotor:
    """Table I motor: the accurate (true plant) or the inaccurate (controller) values."""
    if accurate:
        return DCMotor(R=3.5, L=2.4e-3, K_b=0.047, K_m=0.047, J_m=3.3e-6, B_m=1.0e-4, n=n)
    return DCMotor(R=4.0, L=1.3e-3, K_b=0.053, K_m=0.053, J_m=4.2e-6, B_m=1.0e-3, n=n)


def paper_motors(accurate: bool, gears: Sequence[float] = PAPER_GEARS) -> MotorBank:
    """Both joints' Table I motors (accurate = true plant, inaccurate = controller's belief)."""
    return MotorBank([paper_motor(accurate, n) for n in gears])
