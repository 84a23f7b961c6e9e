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

from notc_pin.errors import ConfigError, check_nonnegative, check_positive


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


# Table I of the paper, with its gear reductions (shoulder 88, elbow 210).
PAPER_GEARS = (88.0, 210.0)


def paper_motor(accurate: bool, n: float) -> DCMotor:
    """Table I motor: the accurate (true plant) or the inaccurate (controller) values."""
    if accurate:
        return DCMotor(R=3.5, L=2.4e-3, K_b=0.047, K_m=0.047, J_m=3.3e-6, B_m=1.0e-4, n=n)
    return DCMotor(R=4.0, L=1.3e-3, K_b=0.053, K_m=0.053, J_m=4.2e-6, B_m=1.0e-3, n=n)


def paper_motors(accurate: bool, gears: Sequence[float] = PAPER_GEARS) -> MotorBank:
    """Both joints' Table I motors (accurate = true plant, inaccurate = controller's belief)."""
    return MotorBank([paper_motor(accurate, n) for n in gears])


# --- motor files (TOML) ------------------------------------------------------------------

MOTOR_FIELDS = ("R", "L", "K_b", "K_m", "J_m", "B_m", "n")


def _motor_table(where: str, table) -> dict[str, float]:
    if not isinstance(table, dict):
        raise ConfigError(f"{where} must be a table of motor parameters, got {table!r}")
    unknown = set(table) - set(MOTOR_FIELDS)
    if unknown:
        raise ConfigError(
            f"{where} has unknown fields {sorted(unknown)}; allowed {list(MOTOR_FIELDS)} "
            "(R [ohm], L [H], K_b [V s/rad], K_m [N m/A], J_m [kg m^2], B_m [N m s/rad], n [-])"
        )
    return {k: check_nonnegative(f"{where}.{k}", v) for k, v in table.items()}


def _items(d: dict) -> tuple:
    return tuple(sorted(d.items()))


@dataclass(frozen=True)
class MotorSpec:
    """Motors of an n-joint robot: one default and per-joint overrides, for the true plant and
    the controller's estimates, plus the supply voltage and torque margin used to size gears.

    TOML layout (see ``examples/motors_ur5.toml``)::

        supply_voltage = 24.0     # [V]
        torque_fraction = 0.5     # sized so peak |tau| <= fraction * stall torque
        [default]                 # true motor of every joint (n omitted: sized)
        R = 3.5  L = 2.4e-3  K_b = 0.047  K_m = 0.047  J_m = 3.3e-6  B_m = 1.0e-4
        [joints.elbow_joint]      # per-joint overrides of the true motor
        n = 150.0
        [model.default]           # controller's estimates (missing values: the true ones)
        R = 4.0 ...
        [model.joints.elbow_joint]

    Attributes:
        default, joints, model_default, model_joints: parameter tables (sorted pairs).
        supply_voltage: [V] (> 0); torque_fraction: (0, 1]; min_gear: smallest ratio [-].
    """

    default: tuple = ()
    joints: tuple = ()
    model_default: tuple = ()
    model_joints: tuple = ()
    supply_voltage: float = 24.0
    torque_fraction: float = 0.5
    min_gear: float = 1.0

    def __post_init__(self) -> None:
        check_positive("MotorSpec.supply_voltage [V]", self.supply_voltage)
        f = check_positive("MotorSpec.torque_fraction", self.torque_fraction)
        if f > 1:
            raise ConfigError(f"MotorSpec.torque_fraction must be in (0, 1], got {f}")
        check_positive("MotorSpec.min_gear", self.min_gear)

    @classmethod
    def from_dict(cls, data: dict) -> MotorSpec:
        """From a parsed TOML table (layout in the class docstring)."""
        if not isinstance(data, dict):
            raise ConfigError(f"motors must be a table, got {data!r}")
        allowed = {"supply_voltage", "torque_fraction", "min_gear", "default", "joints", "model"}
        unknown = set(data) - allowed
        if unknown:
            raise ConfigError(
                f"motors has unknown keys {sorted(unknown)}; allowed {sorted(allowed)}"
            )
        model = data.get("model", {})
        if not isinstance(model, dict) or set(model) - {"default", "joints"}:
            raise ConfigError("motors.model must be a table with 'default' and/or 'joints'")

        def joints(where, tab):
            if not isinstance(tab, dict):
                raise ConfigError(f"{where} must be a table of joint name -> parameters")
            return tuple(
                sorted((j, _items(_motor_table(f"{where}.{j}", t))) for j, t in tab.items())
            )

        return cls(
            default=_items(_motor_table("motors.default", data.get("default", {}))),
            joints=joints("motors.joints", data.get("joints", {})),
            model_default=_items(_motor_table("motors.model.default", model.get("default", {}))),
            model_joints=joints("motors.model.joints", model.get("joints", {})),
            supply_voltage=data.get("supply_voltage", 24.0),
            torque_fraction=data.get("torque_fraction", 0.5),
            min_gear=data.get("min_gear", 1.0),
        )

    def tables(self, joint_names: Sequence[str]) -> tuple[list[dict], list[dict]]:
        """Per joint, the true and the model parameter tables (n possibly missing)."""
        known = set(joint_names)
        for where, jt in (
            ("motors.joints", self.joints),
            ("motors.model.joints", self.model_joints),
        ):
            for j, _ in jt:
                if j not in known:
                    raise ConfigError(f"{where}.{j}: no such joint; joints: {list(joint_names)}")
        jt, mj = dict(self.joints), dict(self.model_joints)
        true, model = [], []
        for j in joint_names:
            t = dict(self.default) | dict(jt.get(j, ()))
            m = t | dict(self.model_default) | dict(mj.get(j, ()))
            if "n" in t and "n" not in dict(self.model_default) and "n" not in dict(mj.get(j, ())):
                m["n"] = t["n"]
            true.append(t)
            model.append(m)
        return true, model

    def motors(
        self, joint_names: Sequence[str], gears: Sequence[float] | None = None
    ) -> tuple[tuple[DCMotor, ...], tuple[DCMotor, ...]]:
        """(true motors, model motors), one per joint; ``gears`` fill in ratios not in the file
        (the same ratio in plant and controller)."""
        true, model = self.tables(joint_names)
        out_t, out_m = [], []
        for k, (t, m) in enumerate(zip(true, model, strict=True)):
            for tab in (t, m):
                if "n" not in tab:
                    if gears is None:
                        raise ConfigError(
                            f"motor of joint '{joint_names[k]}' has no gear ratio n; give one "
                            "or size the gears (size_gears)"
                        )
                    tab["n"] = float(gears[k])
            for what, tab in (("true", t), ("model", m)):
                missing = [f for f in MOTOR_FIELDS if f not in tab]
                if missing:
                    raise ConfigError(
                        f"{what} motor of joint '{joint_names[k]}' misses {missing}; set them in "
                        "[default] or [joints.NAME]"
                    )
            out_t.append(DCMotor(**{f: t[f] for f in MOTOR_FIELDS}))
            out_m.append(DCMotor(**{f: m[f] for f in MOTOR_FIELDS}))
        return tuple(out_t), tuple(out_m)

    def given_gears(self, joint_names: Sequence[str]) -> list[float | None]:
        """Per joint, the true motor's gear ratio from the file, or None (to be sized)."""
        true, _ = self.tables(joint_names)
        return [t.get("n") for t in true]


def paper_motor_spec(
    supply_voltage: float = 24.0, torque_fraction: float = 0.5, min_gear: float = 50.0
) -> MotorSpec:
    """The default n-DOF rule: the paper's Table I motor on every joint (accurate values in the
    plant, inaccurate ones in the controller), gears sized from the reference's peak torque to
    at most ``torque_fraction`` of stall at ``supply_voltage`` [V], and at least ``min_gear``
    (a harmonic-drive-like reduction, so that the rotor inertia n^2 J_m dominates light wrists)."""
    acc, inacc = paper_motor(True, 1.0), paper_motor(False, 1.0)
    pick = ("R", "L", "K_b", "K_m", "J_m", "B_m")
    return MotorSpec(
        default=tuple((f, getattr(acc, f)) for f in pick),
        model_default=tuple((f, getattr(inacc, f)) for f in pick),
        supply_voltage=supply_voltage,
        torque_fraction=torque_fraction,
        min_gear=min_gear,
    )
