"""The set-up check's rule for learning controllers: while only learning controllers fail the
linearised sampled loop, each failing one's learning rates are halved; the resolver gives the
derated rates to every run of that controller unless the spec sets them.

Independent truth: the linearised loop itself (``stability_check``) with the rates the rule
picked (stable) and with one halving fewer (unstable)."""

from __future__ import annotations

from dataclasses import replace

import pytest

from notc_pin.control import make_params
from notc_pin.control.registry import get_entry, register_controller
from notc_pin.errors import ConfigError
from notc_pin.scenarios.resolve import resolve_setup, scenario
from notc_pin.scenarios.setups.check import stability_check
from notc_pin.scenarios.spec import ExperimentSpec


@pytest.fixture(scope="module")
def realistic():
    setup, _ = resolve_setup(ExperimentSpec(robot="paper", drive="realistic"))
    return setup


def test_notc_id_declares_its_learning_rates():
    assert get_entry("notc-id").learning_rates == ("learning_rate", "id_learning_rate")


def test_the_check_halves_the_rates_until_the_sampled_loop_is_stable(realistic):
    scale = dict(realistic.learning_scale)["notc-id"]
    assert scale in (0.5, 0.25, 0.125, 0.0625)  # a power of two: halvings
    assert "notc-id learning rates x" in realistic.check.notes
    assert dict(realistic.check.nominal)["notc-id"] < 1.0
    # the same set-up with the rates one halving higher is unstable: the rule stopped at the
    # first stable rates, not later
    higher = replace(realistic, learning_scale=(("notc-id", scale * 2),))
    chk = stability_check(higher, higher.duration, controllers=("notc-id",))
    assert dict(chk.nominal)["notc-id"] >= 1.0
    # and the record of every run carries the factor
    assert realistic.to_dict()["learning_scale"] == {"notc-id": scale}


def test_the_resolver_gives_the_derated_rates_and_an_explicit_value_wins(realistic):
    scale = dict(realistic.learning_scale)["notc-id"]
    defaults = make_params("notc-id", {})
    sc = scenario("paper", controller="notc-id", drive="realistic")
    params = dict(sc.controller_params)
    assert params["learning_rate"] == pytest.approx(defaults.learning_rate * scale)
    assert params["id_learning_rate"] == pytest.approx(defaults.id_learning_rate * scale)
    assert any(
        "learning rates from the set-up's stability check" in n for n in sc.setup["resolution"]
    )
    own = scenario(
        "paper", controller="notc-id", drive="realistic", **{"controller.learning_rate": 0.01}
    )
    params = dict(own.controller_params)
    assert params["learning_rate"] == 0.01
    assert params["id_learning_rate"] == pytest.approx(defaults.id_learning_rate * scale)
    # a controller the check did not derate keeps its defaults
    assert dict(scenario("paper", controller="notc-id").controller_params) == {}


def test_learning_rates_must_name_fields_of_the_params():
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class P:
        rate: float = 0.1

    with pytest.raises(ConfigError, match=r"learning_rates \['gain'\] are not fields"):
        register_controller("test-bad-rates", params=P, learning_rates=("gain",))
