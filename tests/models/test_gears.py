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


def test_defaults_are_half_of_stall_and_a_floor_of_one():
    # default torque_fraction 0.5: 0.3 N m per unit ratio, peak 7.3 -> ceil(24.33) = 25
    assert size_gears([MOTOR], [7.3], V).gear_ratios == (25.0,)
    # default min_gear 1: a tiny peak needs ceil(0.01 / 0.3) = 1, a zero peak 0 -> floor of 1
    assert size_gears([MOTOR, MOTOR], [0.01, 0.0], V).gear_ratios == (1.0, 1.0)
    # default joint names are joint1, joint2, ... in motor order
    lines = size_gears([MOTOR, MOTOR], [1.0, 1.0], V).explanation.splitlines()
    assert [line.split(":")[0] for line in lines] == ["joint1", "joint2"]


def test_a_ratio_equal_to_the_floor_is_reported_as_sized():
    # peak 1.5 N m at 0.3 N m per unit ratio needs exactly 5 = min_gear: the floor does not bind
    g = size_gears([MOTOR], [1.5], V, torque_fraction=0.5, min_gear=5.0)
    assert g.gear_ratios == (5.0,)
    assert g.explanation.startswith("joint1: n = 5 (sized)")


def test_explanation_reports_the_target_fraction_in_percent():
    # fraction 1: ceil(6 / 0.6) = 10, stall 6 N m: 100 % of stall, target <= 100 %
    g = size_gears([MOTOR], [6.0], V, torque_fraction=1.0)
    assert g.explanation.endswith("= 6 N m (100 % of stall, target <= 100 %)")


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"supply_voltage": 0.0}, "supply_voltage [V]"),
        ({"torque_fraction": -0.1}, "torque_fraction"),
        ({"peak_torque": [1.0, 2.0]}, "peak_torque [N m]"),
    ],
)
def test_errors_start_with_the_field_and_its_unit(kwargs, field):
    args = {"motors": [MOTOR], "peak_torque": [1.0], "supply_voltage": V} | kwargs
    with pytest.raises(ConfigError) as info:
        size_gears(**args)
    assert str(info.value).startswith(field + " ")
