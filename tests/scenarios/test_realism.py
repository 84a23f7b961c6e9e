"""A scenario's drive, sensors and mechanics as TOML-like tables, and back."""

import json

import pytest

from notc_pin.errors import ConfigError
from notc_pin.scenarios.realism import Realism
from notc_pin.sim import JointElasticity, LuGreFriction, StribeckFriction

FULL = {
    "drive": {"supply_voltage": 24.0, "current_limit": [3.0, 2.0], "bits": 12},
    "sensors": {"counts_per_rev": 4096, "velocity_cutoff_hz": 200.0, "delay_periods": 1},
    "mechanics": {
        "friction": {
            "type": "stribeck",
            "coulomb": 0.1,
            "static": 0.15,
            "stribeck_velocity": 0.01,
            "viscous": 0.01,
        },
        "elasticity": {"stiffness": 1e5, "damping": 2.0},
        "backlash": {"width": 1e-4},
    },
}


def test_tables_round_trip_through_json():
    r = Realism.from_dict(FULL, nv=2)
    assert isinstance(r.friction, StribeckFriction) and r.friction.coulomb == (0.1, 0.1)
    assert r.drive.current_limit == (3.0, 2.0) and r.sensors.delay_periods == 1
    again = Realism.from_dict(json.loads(json.dumps(r.to_dict())), nv=2)
    assert again == r and not r.is_ideal


def test_lugre_by_type_and_the_empty_realism_is_ideal():
    tab = {"mechanics": {"friction": {"type": "lugre", "sigma0": 1e3, "sigma1": 1.0,
                                      "coulomb": 0.1, "static": 0.2,
                                      "stribeck_velocity": 0.01, "viscous": 0.0}}}  # fmt: skip
    assert isinstance(Realism.from_dict(tab, nv=2).friction, LuGreFriction)
    assert Realism().is_ideal and Realism.from_dict({}).to_dict() == {}


def test_options_for_the_plant_and_the_loop():
    r = Realism.from_dict(FULL, nv=2)
    assert r.plant_options()["elasticity"] == JointElasticity((1e5, 1e5), (2.0, 2.0))
    assert set(r.loop_options()) == {"drive", "sensors"}


@pytest.mark.parametrize(
    "table, culprit",
    [
        ({"drive": {"supply": 24.0}}, "supply"),
        ({"drive": {"supply_voltage": -1.0}}, "supply_voltage"),
        ({"sensors": {"counts_per_rev": -4}}, "counts_per_rev"),
        ({"sensors": {"delay_periods": 1.5}}, "delay_periods"),
        ({"mechanics": {"friction": {"type": "dahl"}}}, "type"),
        ({"mechanics": {"backlash": {"width": 1e-3}}}, "elasticity"),
        ({"mechanics": {"elasticity": {"stiffness": 0.0, "damping": 1.0}}}, "stiffness"),
        ({"noise": {}}, "noise"),
    ],
)
def test_bad_tables_name_the_culprit(table, culprit):
    with pytest.raises(ConfigError) as err:
        Realism.from_dict(table, nv=2)
    assert culprit in str(err.value)


def test_scenario_toml_and_override_keys_reach_the_realism():
    from notc_pin.scenarios.catalogue import PAPER_SCENARIOS
    from notc_pin.scenarios.config import scenario_from_dict
    from notc_pin.scenarios.overrides import apply_overrides

    data = {"robot": "double_pendulum", "duration": 1.0, **FULL}
    sc = scenario_from_dict(data).scenario
    assert sc.realism == Realism.from_dict(FULL, nv=2)
    sc = apply_overrides(sc, {"drive.supply_voltage": 12.0, "sensors": False})
    assert sc.realism.drive.supply_voltage == 12.0 and sc.realism.sensors is None
    with pytest.raises(ConfigError, match="needs supply_voltage"):
        apply_overrides(PAPER_SCENARIOS["ct-disturbed"], {"drive.bits": 10})


def test_a_drive_in_a_scenario_logs_the_command_and_respects_the_supply():
    import numpy as np

    from notc_pin.apps.runner import run
    from notc_pin.scenarios.catalogue import PAPER_SCENARIOS
    from notc_pin.scenarios.overrides import apply_overrides

    sc = apply_overrides(
        PAPER_SCENARIOS["ct-disturbed"],
        {"duration": 0.3, "disturbance": False, "drive.supply_voltage": 4.0},
    )
    res = run(sc)
    assert res.status == "ok" and "v_cmd" in res
    assert np.abs(res["voltage"]).max() <= 4.0 + 1e-12
    assert np.abs(res["v_cmd"]).max() > 4.0  # the paper's shoulder asks for more
    assert res.config["scenario"]["realism"]["drive"]["supply_voltage"] == 4.0
