"""Gear sizing against the closed form n = max(min_gear, ceil(peak / (fraction K_m V / R)))."""

from __future__ import annotations

import math

import pytest

from notc_pin.errors import ConfigError
from notc_pin.models import DCMotor, size_gears

# K_m V / R = 0.05 x 24 / 2 = 0.6 N m of joint-side stall torque per unit of gear ratio
MOTOR = DCMotor(R=2.0, L=1e-3, K_b=0.05, K_m=0.05, J_m=1e-6, B_m=0.0, n=1.0)
V = 24.0


def test_sized_ratio_is_the_closed_form():
    # fraction 0.5: 0.3 N m per unit ratio; peak 10 N m -> 33.33 -> 34; peak 2 -> 6.67 -> 7
    g = size_gears([MOTOR, MOTOR], [10.0, -2.0], V, torque_fraction=0.5, min_gear=5.0)
    assert g.gear_ratios == (34.0, 7.0)
    assert g.peak_torque == (10.0, 2.0)  # |tau|
    assert g.stall_torque == pytest.approx((34 * 0.6, 7 * 0.6), rel=1e-14)
    for n, peak in zip(g.gear_ratios, g.peak_torque, strict=True):
        assert peak <= 0.5 * n * 0.6  # within the fraction of stall ...
        assert peak > 0.5 * (n - 1) * 0.6  # ... and the smallest integer ratio that is


def test_min_gear_floor_and_dict_motors():
    table = {"K_m": 0.05, "R": 2.0}  # a motor file's table works as well
    g = size_gears([table], [1.0], V, torque_fraction=0.5, min_gear=50.0)
    # ceil(1 / 0.3) = 4 < 50
    assert g.gear_ratios == (50.0,)
    assert "min_gear; 4 would do" in g.explanation


def test_given_ratios_are_kept_and_their_margin_reported():
    g = size_gears(
        [MOTOR, MOTOR], [10.0, 10.0], V, 0.5, 1.0, joint_names=["hip", "knee"], given=[None, 20.0]
    )
    assert g.gear_ratios == (34.0, 20.0)
    hip, knee = g.explanation.splitlines()
    # hip: stall 34 x 0.6 = 20.4 N m, 10 / 20.4 = 49 %; knee: 20 x 0.6 = 12 N m, 10 / 12 = 83 %
    assert hip.startswith("hip: n = 34 (sized)")
    assert "= 20.4 N m (49 % of stall, target <= 50 %)" in hip
    assert knee.startswith("knee: n = 20 (given)")
    assert "= 12 N m (83 % of stall, target <= 50 %)" in knee


def test_fraction_scales_the_ratio():
    # halving the allowed fraction doubles the needed ratio before rounding up
    peak = 7.3
    for fraction in (1.0, 0.5, 0.25):
        (n,) = size_gears([MOTOR], [peak], V, fraction).gear_ratios
        assert n == math.ceil(peak / (fraction * 0.6))


def test_bad_input_is_refused():
    with pytest.raises(ConfigError, match="supply_voltage"):
        size_gears([MOTOR], [1.0], 0.0)
    with pytest.raises(ConfigError, match="torque_fraction"):
        size_gears([MOTOR], [1.0], V, torque_fraction=-0.1)
    with pytest.raises(ConfigError, match="peak_torque"):
        size_gears([MOTOR, MOTOR], [1.0], V)
