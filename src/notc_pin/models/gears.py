"""Gear sizing: per joint, the reduction n that keeps the peak joint torque within a fraction of
the geared motor's stall torque n K_m V / R."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from notc_pin.errors import check_positive, check_vector
from notc_pin.models.motors import DCMotor


@dataclass(frozen=True)
class GearSizing:
    """What :func:`size_gears` chose, and why.

    Attributes:
        gear_ratios: per joint [-].
        peak_torque: per joint, the peak |tau| the arm needs [N m, joint side].
        stall_torque: per joint, n K_m V / R at the chosen ratio [N m, joint side].
        explanation: one line per joint.
    """

    gear_ratios: tuple[float, ...]
    peak_torque: tuple[float, ...]
    stall_torque: tuple[float, ...]
    explanation: str


def size_gears(
    motors: Sequence[DCMotor | dict],
    peak_torque: Sequence[float],
    supply_voltage: float,
    torque_fraction: float = 0.5,
    min_gear: float = 1.0,
    joint_names: Sequence[str] | None = None,
    given: Sequence[float | None] | None = None,
) -> GearSizing:
    """Gear ratios n so that each joint's peak torque stays within ``torque_fraction`` of the
    motor's joint-side stall torque n K_m V / R at ``supply_voltage`` [V]:
    n = max(min_gear, ceil(peak / (fraction K_m V / R))). Ratios in ``given`` are kept (and
    reported, with the margin they leave).
    """
    V = check_positive("supply_voltage [V]", supply_voltage)
    f = check_positive("torque_fraction", torque_fraction)
    peak = check_vector("peak_torque [N m]", peak_torque, len(motors))
    names = list(joint_names or [f"joint{k + 1}" for k in range(len(motors))])
    ratios, stalls, lines = [], [], []
    for k, m in enumerate(motors):
        K_m = m.K_m if isinstance(m, DCMotor) else m["K_m"]
        R = m.R if isinstance(m, DCMotor) else m["R"]
        per_ratio = K_m * V / R  # joint-side stall torque per unit of gear ratio [N m]
        g = None if given is None else given[k]
        if g is not None:
            n, how = float(g), "given"
        else:
            need = float(np.ceil(abs(peak[k]) / (f * per_ratio)))
            n = max(float(min_gear), need)
            how = "sized" if need >= min_gear else f"min_gear; {need:g} would do"
        ratios.append(n)
        stalls.append(n * per_ratio)
        lines.append(
            f"{names[k]}: n = {n:g} ({how}); peak |tau| = {abs(peak[k]):.3g} N m, stall torque "
            f"n K_m V/R = {n:g} x {K_m:g} x {V:g} / {R:g} = {n * per_ratio:.3g} N m "
            f"({abs(peak[k]) / (n * per_ratio) * 100:.0f} % of stall, target <= {f * 100:.0f} %)"
        )
    return GearSizing(tuple(ratios), tuple(abs(p) for p in peak), tuple(stalls), "\n".join(lines))
