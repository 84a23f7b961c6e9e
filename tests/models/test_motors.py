"""DC motors: joint-side arrays, stall torque and motor files, against values worked out by hand."""

from __future__ import annotations

import re

import numpy as np
import pytest

from notc_pin.errors import ConfigError
from notc_pin.models import (
    MOTOR_FIELDS,
    DCMotor,
    MotorBank,
    MotorSpec,
    paper_motor,
    paper_motor_spec,
    paper_motors,
)

# relative tolerance for a handful of float products of decimal inputs: a few ulps (2.2e-16 each)
REL = 1e-14


def test_bank_reflects_rotor_and_torque_to_the_joint():
    # accurate Table I motor at n = 88 and n = 210
    bank = paper_motors(accurate=True)
    # n^2 J_m: 88^2 = 7744, x 3.3e-6 = 0.0255552; 210^2 = 44100, x 3.3e-6 = 0.14553 [kg m^2]
    np.testing.assert_allclose(bank.armature, [0.0255552, 0.14553], rtol=REL)
    # n^2 B_m: 7744 x 1e-4 = 0.7744; 44100 x 1e-4 = 4.41 [N m s/rad]
    np.testing.assert_allclose(bank.viscous, [0.7744, 4.41], rtol=REL)
    # n K_m: 88 x 0.047 = 4.136; 210 x 0.047 = 9.87 [N m/A]
    np.testing.assert_allclose(bank.torque_gain, [4.136, 9.87], rtol=REL)
    np.testing.assert_array_equal(bank.n, [88.0, 210.0])
    assert len(bank) == 2
    with pytest.raises(ValueError):  # read-only: a bank cannot be changed after construction
        bank.armature[0] = 1.0


def test_stall_torque_and_time_constant():
    m = DCMotor(R=2.0, L=4e-3, K_b=0.05, K_m=0.06, J_m=1e-6, B_m=0.0, n=50.0)
    # n K_m V / R = 50 x 0.06 x 24 / 2 = 36 N m (joint side)
    assert m.stall_torque(24.0) == pytest.approx(36.0, rel=REL)
    assert m.electrical_time_constant == pytest.approx(2e-3, rel=REL)  # L / R = 4e-3 / 2
    g = m.with_gear(100.0)
    assert g.n == 100.0 and g.stall_torque(24.0) == pytest.approx(72.0, rel=REL)
    assert (g.R, g.L, g.K_b, g.K_m, g.J_m, g.B_m) == (m.R, m.L, m.K_b, m.K_m, m.J_m, m.B_m)


def test_paper_motor_tables():
    acc, inacc = paper_motor(True, 1.0), paper_motor(False, 1.0)
    assert (acc.R, acc.L, acc.K_m, acc.J_m, acc.B_m) == (3.5, 2.4e-3, 0.047, 3.3e-6, 1.0e-4)
    assert (inacc.R, inacc.L, inacc.K_m, inacc.J_m, inacc.B_m) == (4.0, 1.3e-3, 0.053, 4.2e-6, 1e-3)


@pytest.mark.parametrize("field", ["R", "L", "K_b", "K_m", "J_m", "n"])
def test_motor_refuses_non_positive(field):
    args = dict(R=1.0, L=1e-3, K_b=0.05, K_m=0.05, J_m=1e-6, B_m=0.0, n=10.0)
    with pytest.raises(ConfigError, match=f"DCMotor.{field}"):
        DCMotor(**(args | {field: 0.0}))
    DCMotor(**(args | {"B_m": 0.0}))  # B_m may be zero
    with pytest.raises(ConfigError, match="DCMotor.B_m"):
        DCMotor(**(args | {"B_m": -1.0}))


def test_bank_checks_its_input_and_size():
    with pytest.raises(ConfigError, match="at least one"):
        MotorBank([])
    with pytest.raises(ConfigError, match="motor 1 must be a DCMotor"):
        MotorBank([paper_motor(True, 10.0), "motor"])
    bank = paper_motors(True)
    bank.check_size(2)
    with pytest.raises(ConfigError, match="2 motors but the robot has 3 joints"):
        bank.check_size(3)


SPEC = {
    "supply_voltage": 48.0,
    "torque_fraction": 0.25,
    "default": {"R": 1.0, "L": 1e-3, "K_b": 0.1, "K_m": 0.1, "J_m": 2e-6, "B_m": 1e-5},
    "joints": {"b": {"n": 40.0, "R": 2.0}},
    "model": {"default": {"R": 1.5}, "joints": {"a": {"K_m": 0.2}}},
}


def test_motor_spec_tables_layer_defaults_overrides_and_model():
    spec = MotorSpec.from_dict(SPEC)
    assert (spec.supply_voltage, spec.torque_fraction, spec.min_gear) == (48.0, 0.25, 1.0)
    true, model = spec.tables(["a", "b"])
    base = SPEC["default"]
    assert true[0] == base
    assert true[1] == base | {"n": 40.0, "R": 2.0}
    # model = true | model default | model joint; the true ratio carries over when not re-given
    assert model[0] == base | {"R": 1.5, "K_m": 0.2}
    assert model[1] == base | {"R": 1.5, "n": 40.0}
    assert spec.given_gears(["a", "b"]) == [None, 40.0]
    t, m = spec.motors(["a", "b"], gears=[30.0, 99.0])
    assert [x.n for x in t] == [30.0, 40.0] and [x.n for x in m] == [30.0, 40.0]
    assert m[0].K_m == 0.2 and m[1].R == 1.5 and t[1].R == 2.0
    with pytest.raises(ConfigError, match="joint 'a' has no gear ratio"):
        spec.motors(["a", "b"])


def test_motor_spec_errors_name_the_field():
    with pytest.raises(ConfigError, match="unknown keys \\['volts'\\]"):
        MotorSpec.from_dict({"volts": 24})
    with pytest.raises(ConfigError, match="motors.default has unknown fields \\['Kt'\\]"):
        MotorSpec.from_dict({"default": {"Kt": 1.0}})
    with pytest.raises(ConfigError, match="motors.joints.c: no such joint"):
        MotorSpec.from_dict({"joints": {"c": {"n": 2.0}}}).tables(["a", "b"])
    with pytest.raises(ConfigError, match="torque_fraction must be in \\(0, 1\\]"):
        MotorSpec(torque_fraction=1.5)
    with pytest.raises(ConfigError, match="supply_voltage"):
        MotorSpec(supply_voltage=0.0)
    with pytest.raises(ConfigError, match="misses \\['B_m'\\]"):
        partial = {k: v for k, v in SPEC["default"].items() if k != "B_m"}
        MotorSpec.from_dict({"default": partial | {"n": 5.0}}).motors(["a"])


def test_paper_motor_spec_puts_table_one_in_plant_and_controller():
    spec = paper_motor_spec()
    t, m = spec.motors(["a"], gears=[60.0])
    acc, inacc = paper_motor(True, 60.0), paper_motor(False, 60.0)
    for f in MOTOR_FIELDS:
        assert getattr(t[0], f) == getattr(acc, f) and getattr(m[0], f) == getattr(inacc, f)
    assert spec.min_gear == 50.0


def _raises_naming(field: str):
    """ConfigError whose message starts with the field's name (the documented promise)."""
    return pytest.raises(ConfigError, match="^" + re.escape(field) + " ")


def test_paper_motor_back_emf_constants_are_table_one():
    # Table I: K_b = K_m in SI units (0.047 accurate, 0.053 inaccurate) [V s/rad]
    assert paper_motor(True, 1.0).K_b == 0.047
    assert paper_motor(False, 1.0).K_b == 0.053


def test_every_bank_array_is_read_only_and_float():
    bank = MotorBank([DCMotor(R=1, L=1, K_b=1, K_m=2, J_m=1, B_m=0, n=3)])
    for name in (*MOTOR_FIELDS, "armature", "viscous", "torque_gain"):
        arr = getattr(bank, name)
        assert arr.dtype == np.float64, name
        with pytest.raises(ValueError):
            arr[0] = 1.0
    # n^2 J_m = 9, n^2 B_m = 0, n K_m = 6 from integer inputs
    assert (bank.armature[0], bank.viscous[0], bank.torque_gain[0]) == (9.0, 0.0, 6.0)


def test_bank_repr_rebuilds_an_equal_bank():
    bank = paper_motors(False, (30.0, 40.0))
    again = eval(repr(bank), {"MotorBank": MotorBank, "DCMotor": DCMotor})
    assert again.motors == bank.motors


def test_bank_refusal_names_the_bank_and_the_wrong_type():
    with pytest.raises(ConfigError, match="^MotorBank needs at least one DCMotor"):
        MotorBank([])
    with pytest.raises(ConfigError, match="motor 0 must be a DCMotor, got str"):
        MotorBank(["motor"])


def test_motor_spec_accepts_a_full_torque_fraction_and_refuses_more():
    assert MotorSpec(torque_fraction=1.0).torque_fraction == 1.0  # (0, 1] includes 1
    with pytest.raises(ConfigError, match="torque_fraction must be in"):
        MotorSpec(torque_fraction=1.0 + 1e-12)


@pytest.mark.parametrize(
    "field, value",
    [("supply_voltage", 0.0), ("torque_fraction", 0.0), ("min_gear", -1.0)],
)
def test_motor_spec_errors_start_with_the_field(field, value):
    name = f"MotorSpec.{field}" + (" [V]" if field == "supply_voltage" else "")
    with _raises_naming(name):
        MotorSpec(**{field: value})


def test_motor_spec_from_dict_reads_every_scalar_and_defaults():
    spec = MotorSpec.from_dict({"supply_voltage": 12.0, "torque_fraction": 0.8, "min_gear": 7.0})
    assert (spec.supply_voltage, spec.torque_fraction, spec.min_gear) == (12.0, 0.8, 7.0)
    # missing keys: 24 V, half of stall, a floor of 1 (the class defaults)
    spec = MotorSpec.from_dict({})
    assert (spec.supply_voltage, spec.torque_fraction, spec.min_gear) == (24.0, 0.5, 1.0)


@pytest.mark.parametrize(
    "data, field",
    [
        ([1.0], "motors"),
        ({"default": 3.0}, "motors.default"),
        ({"default": {"R": -1.0}}, "motors.default.R"),
        ({"joints": 3.0}, "motors.joints"),
        ({"joints": {"a": {"Kt": 1.0}}}, "motors.joints.a"),
        ({"joints": {"a": {"R": -1.0}}}, "motors.joints.a.R"),
        ({"model": 3.0}, "motors.model"),
        ({"model": {"defaults": {}}}, "motors.model"),
        ({"model": {"default": {"Kt": 1.0}}}, "motors.model.default"),
        ({"model": {"joints": 3.0}}, "motors.model.joints"),
        ({"model": {"joints": {"a": {"Kt": 1.0}}}}, "motors.model.joints.a"),
    ],
)
def test_motor_file_errors_start_with_the_table(data, field):
    with _raises_naming(field):
        MotorSpec.from_dict(data)


def test_unknown_motor_field_lists_the_fields_with_their_units():
    with pytest.raises(ConfigError) as info:
        MotorSpec.from_dict({"default": {"Kt": 1.0}})
    msg = str(info.value)
    for unit in ("R [ohm]", "L [H]", "K_b [V s/rad]", "K_m [N m/A]", "J_m [kg m^2]"):
        assert unit in msg
    assert "B_m [N m s/rad]" in msg and "n [-]" in msg


def test_model_joint_of_an_unknown_name_is_refused_naming_its_table():
    spec = MotorSpec.from_dict({"model": {"joints": {"c": {"R": 1.0}}}})
    with _raises_naming("motors.model.joints.c:"):
        spec.tables(["a", "b"])


def test_model_gear_ratio_overrides_the_true_one():
    # the controller's estimate of n wins over the true n, from [model.default] or a model joint
    spec = MotorSpec.from_dict(
        {
            "default": SPEC["default"] | {"n": 40.0},
            "joints": {"b": {"n": 60.0}},
            "model": {"default": {"n": 45.0}, "joints": {"b": {"n": 65.0}}},
        }
    )
    true, model = spec.tables(["a", "b"])
    assert [t["n"] for t in true] == [40.0, 60.0]
    assert [m["n"] for m in model] == [45.0, 65.0]
    only_joint = MotorSpec.from_dict(
        {"joints": {"a": {"n": 60.0}}, "model": {"joints": {"a": {"n": 65.0}}}}
    )
    assert only_joint.tables(["a"])[1][0]["n"] == 65.0


def test_a_missing_true_field_names_the_true_motor():
    partial = {k: v for k, v in SPEC["default"].items() if k != "B_m"}
    spec = MotorSpec.from_dict({"default": partial | {"n": 5.0}, "model": {"default": {"B_m": 0}}})
    with pytest.raises(ConfigError, match="^true motor of joint 'a' misses \\['B_m'\\]"):
        spec.motors(["a"])


def test_paper_motor_spec_passes_its_arguments():
    spec = paper_motor_spec(supply_voltage=48.0, torque_fraction=0.3, min_gear=10.0)
    assert (spec.supply_voltage, spec.torque_fraction, spec.min_gear) == (48.0, 0.3, 10.0)
    spec = paper_motor_spec()
    assert (spec.supply_voltage, spec.torque_fraction) == (24.0, 0.5)
