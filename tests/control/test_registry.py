"""The controller registry: every registered name builds, for the paper arm, through a
BuildContext as scenarios.scenario.build assembles it, and gives a controller that holds the
nominal arm at rest with the voltage a hand computation predicts; unknown names are refused
with the list of names.
"""

from __future__ import annotations

from dataclasses import dataclass

import closed_form as cf
import numpy as np
import pytest

from notc_pin.control import (
    BuildContext,
    Controller,
    controller_names,
    get_entry,
    get_factory,
    register_controller,
    resolve,
)
from notc_pin.errors import ConfigError
from notc_pin.models import MotorBank, load_robot
from notc_pin.scenarios.resolve import paper_scenario

# Expected behaviour at rest on the paper reference's first dwell (q = q_d = 0, v = 0): the
# controllers with a model-based gravity term output the nominal gravity hold voltage
# (R^/K^)(1/n) g^(0); the ones without (PD + FFC, PID + FFC without CT) output zero.
WITH_GRAVITY = {"ct", "ctc", "pid", "slotine-li", "slotine-li-fixed"}
WITHOUT_GRAVITY = {"pd-ffc", "pid-noct"}
GRID = np.arange(0, 201) * 1e-3  # control instants [s]


def context(name: str) -> BuildContext:
    """The BuildContext that scenarios.scenario.build hands to the factory of ``name``."""
    sc = paper_scenario("ct-disturbed").with_(controller=name)
    robot = load_robot(sc.urdf, with_visuals=False)
    return BuildContext(sc, robot, MotorBank(sc.model_motors), sc.reference())


def hold_voltage() -> np.ndarray:
    """(R^/K^)(1/n) g^(q = 0) [V]: g from the closed-form nominal arm, Table I inaccurate motors."""
    sc = paper_scenario("ct-disturbed")
    m = MotorBank(sc.model_motors)
    return m.R / m.K_m / m.n * cf.gravity(cf.NOMINAL, (0.0, 0.0))


def test_known_names_are_registered():
    names = controller_names()
    assert WITH_GRAVITY | WITHOUT_GRAVITY <= set(names)
    assert list(names) == sorted(names)


FACTORIES = [n for n in controller_names() if not get_entry(n).is_alias]


def test_aliases_name_a_registered_base():
    # (entries, not names: a plugin another test loaded in this process may add factories)
    aliases = {n for n in controller_names() if get_entry(n).is_alias}
    assert {"notc", "notc-qv", "notc-noct"} <= aliases
    for name in aliases:
        base, notc = resolve(name)
        assert base in FACTORIES and isinstance(notc, dict)


@pytest.mark.parametrize("name", FACTORIES)
def test_every_name_builds_and_steps(name):
    ctl = get_factory(name)(context(name))
    assert isinstance(ctl, Controller)
    assert ctl.nv == 2
    assert set(ctl.compensation_signals) <= set(ctl.signal_names)
    ctl.prepare(GRID)
    ctl.reset()
    q, v = np.zeros(2), np.zeros(2)
    for k in (0, 100, 200):
        out = np.array(ctl.step(GRID[k], q, v))
        assert out.shape == (2,) and np.all(np.isfinite(out))
        for s in ctl.signal_names:
            assert ctl.signals[s].shape == (2,), s
        for s in ctl.scalar_signal_names:
            assert ctl.signals[s].shape == (1,), s
        if name in WITH_GRAVITY:
            # the laws differ in how they compute it (RNEA, CRBA + bias, regressor), but at
            # rest every term but gravity vanishes: agreement to rounding (rtol 1e-12)
            np.testing.assert_allclose(out, hold_voltage(), rtol=1e-12)
        elif name in WITHOUT_GRAVITY:
            np.testing.assert_allclose(out, np.zeros(2), atol=1e-12)
    assert ctl.describe()["type"] == type(ctl).__name__


def test_gravity_hold_is_not_zero():
    """The hold voltage is far from zero, so the two expectations above are distinguishable."""
    assert np.all(np.abs(hold_voltage()) > 0.1)


def test_unknown_name_lists_every_name():
    with pytest.raises(ConfigError) as info:
        get_factory("no-such-controller")
    msg = str(info.value)
    assert "no-such-controller" in msg
    for name in controller_names():
        assert repr(name) in msg


def test_scenario_refuses_an_unknown_controller():
    with pytest.raises(ConfigError, match="unknown controller") as info:
        paper_scenario("ct-disturbed").with_(controller="nope")
    for name in controller_names():
        assert repr(name) in str(info.value)


def test_register_controller_adds_a_name(monkeypatch):
    from notc_pin.control import registry

    registry.controller_names()  # load the built-in entries before copying them
    before = dict(registry._ENTRIES)
    monkeypatch.setattr("notc_pin.control.registry._ENTRIES", dict(before))

    def factory(ctx):
        return "built"

    assert register_controller("test-only")(factory) is factory
    assert "test-only" in registry.controller_names()
    assert registry.get_factory("test-only")(None) == "built"
    assert "test-only" not in before


# ---------------------------------------------------------------------------------------------
# registering, parameters and aliases, on a private copy of the registry


@dataclass(frozen=True)
class GainParams:
    """Parameters of the test-only controller: a gain that must be positive."""

    gain: float = 2.0
    name: str = "x"

    def __post_init__(self) -> None:
        if not isinstance(self.gain, float | int) or self.gain <= 0:
            raise ConfigError(f"gain must be > 0, got {self.gain!r}")
        if self.name == "bad":
            raise ValueError("name may not be 'bad'")


@pytest.fixture
def private(monkeypatch):
    """The registry module with a copy of the built-in entries that the test may change."""
    from notc_pin.control import registry

    registry.controller_names()  # load the built-in entries before copying them
    monkeypatch.setattr(registry, "_ENTRIES", dict(registry._ENTRIES))
    return registry


def test_description_defaults_to_the_docstring_first_line(private):
    def documented(ctx):
        """First line.

        More text."""

    def bare(ctx):
        pass

    private.register_controller("t-doc")(documented)
    private.register_controller("t-bare")(bare)
    private.register_controller("t-given", description="given")(documented)
    assert private.get_entry("t-doc").name == "t-doc"
    assert private.get_entry("t-doc").description == "First line."
    assert private.get_entry("t-bare").description == ""
    assert private.get_entry("t-given").description == "given"
    assert ("t-doc", "First line.") in private.describe_controllers()
    assert private.describe_controllers() == sorted(private.describe_controllers())
    names = [n for n, _ in private.describe_controllers()]
    assert names == list(private.controller_names())


def test_params_must_be_a_dataclass(private):
    with pytest.raises(ConfigError, match="'t-bad': params must be a dataclass"):
        private.register_controller("t-bad", params=dict)


def test_factory_gets_default_or_given_params(private):
    seen = []
    private.register_controller("t-gain", params=GainParams)(lambda ctx: seen.append(ctx.params))
    ctx = BuildContext(None, None, None, None)
    private.get_factory("t-gain")(ctx)
    private.get_factory("t-gain")(BuildContext(None, None, None, None, GainParams(gain=5.0)))
    assert seen == [GainParams(), GainParams(gain=5.0)]
    assert ctx.params is None  # the caller's context is not changed
    # the dataclass's fields, then the keys every controller takes (the drive's clip tolerance)
    assert private.parameter_names("t-gain") == ("gain", "name", "clip_tolerance")
    assert private.make_params("t-gain", {"clip_tolerance": 0.01}) == GainParams()
    with pytest.raises(ConfigError, match=r"clip_tolerance \[V\]"):
        private.make_params("t-gain", {"clip_tolerance": -1.0})


def test_make_params_validates_and_names_the_culprit(private):
    private.register_controller("t-gain", params=GainParams)(lambda ctx: None)
    private.register_alias("t-alias", "t-gain", {"inputs": "q,dq", "hidden": 4})
    assert private.make_params("t-gain") == GainParams()
    assert private.make_params("t-alias", {"gain": 3.0}) == GainParams(gain=3.0)
    with pytest.raises(
        ConfigError, match=r"'t-gain' has no parameter 'gian'; valid keys: \['gain'"
    ):
        private.make_params("t-gain", {"gian": 1.0, "gain": 1.0})
    with pytest.raises(ConfigError, match=r"^controller 't-gain': gain must be > 0, got -1"):
        private.make_params("t-gain", {"gain": -1})
    with pytest.raises(ConfigError, match=r"^controller 't-gain': bad parameter value \(name"):
        private.make_params("t-gain", {"name": "bad"})
    with pytest.raises(ConfigError, match=r"'pd-ffc' takes no parameters, got \['gain'\]"):
        private.make_params("pd-ffc", {"gain": 1.0})
    assert private.make_params("pd-ffc") is None
    assert private.make_params("pd-ffc", {}) is None


def test_aliases_resolve_and_are_not_factories(private):
    private.register_alias("t-alias", "pd-ffc", {"inputs": "q,dq", "hidden": 4}, "text")
    entry = private.get_entry("t-alias")
    assert entry.is_alias and entry.factory is None and entry.description == "text"
    assert entry.notc == (("hidden", 4), ("inputs", "q,dq"))  # sorted by key
    assert private.resolve("t-alias") == ("pd-ffc", {"hidden": 4, "inputs": "q,dq"})
    private.register_alias("t-plain", "ct")
    assert private.get_entry("t-plain").name == "t-plain"
    assert private.get_entry("t-plain").description == ""
    assert private.resolve("t-plain") == ("ct", {})
    assert private.resolve("ct") == ("ct", None)
    assert not private.get_entry("ct").is_alias
    assert private.parameter_names("t-plain") == ("inductance", "clip_tolerance")
    assert private.parameter_names("pd-ffc") == ("clip_tolerance",)
    with pytest.raises(ConfigError, match="'t-alias' is an alias of 'pd-ffc' \\+ NOTC"):
        private.get_factory("t-alias")


def test_first_lookup_imports_every_controller_module(private, monkeypatch):
    """The first look-up imports each module of the control package (but registry and base),
    and their decorators fill the registry: run here on an empty registry with those modules
    unloaded, it finds the same names."""
    import sys

    import notc_pin.control as package

    def own(name: str) -> bool:  # the package's names (not a plugin's another test loaded)
        entry = private.get_entry(name)
        return entry.is_alias or entry.factory.__module__.startswith("notc_pin.")

    want = {n for n in private.controller_names() if own(n)}
    monkeypatch.setattr(private, "_ENTRIES", {})
    monkeypatch.setattr(private, "_loaded", False)
    for name in ("baselines", "design", "network", "notc", "paper_law", "notc_id", "nn_lewis"):
        monkeypatch.setattr(package, name, getattr(package, name))  # restored afterwards
        monkeypatch.delitem(sys.modules, f"notc_pin.control.{name}")
    assert set(private.controller_names()) == want
    assert private._loaded is True


# ---------------------------------------------------------------------------------------------
# continuous joints (nq != nv)

CANNOT_RUN_CONTINUOUS = {"ctc", "slotine-li", "slotine-li-fixed"}


def test_continuous_joint_flags_and_the_refusal_helper():
    from notc_pin.control.registry import (
        controllers_without_continuous_joints,
        runs_with_continuous_joints,
    )

    names = controller_names()
    assert {n for n in names if not runs_with_continuous_joints(n)} == CANNOT_RUN_CONTINUOUS
    assert all(get_entry(n).continuous_joints for n in names if n not in CANNOT_RUN_CONTINUOUS)
    asked = ["slotine-li", "ct", "notc", "ctc", "pid"]
    assert controllers_without_continuous_joints(asked) == ["slotine-li", "ctc"]
    assert controllers_without_continuous_joints(()) == []
    with pytest.raises(ConfigError, match="unknown controller 'nope'"):
        controllers_without_continuous_joints(["ct", "nope"])


def test_register_controller_takes_the_continuous_joint_flag(private):
    private.register_controller("t-rigid", continuous_joints=False)(lambda ctx: None)
    private.register_controller("t-any")(lambda ctx: None)
    private.register_alias("t-rigid-notc", "t-rigid")
    assert private.get_entry("t-rigid").continuous_joints is False
    assert private.get_entry("t-any").continuous_joints is True
    assert private.runs_with_continuous_joints("t-rigid-notc") is False  # the base's flag
    asked = ["t-any", "t-rigid-notc", "t-rigid"]
    assert private.controllers_without_continuous_joints(asked) == ["t-rigid-notc", "t-rigid"]


@pytest.fixture(scope="module")
def continuous_paper_arm(tmp_path_factory):
    """The paper arm with a continuous shoulder (nq = 3, nv = 2), as a RobotModel."""
    from notc_pin.models import PAPER_URDF

    text = PAPER_URDF.read_text()
    old = '<joint name="shoulder" type="revolute">'
    assert old in text
    path = tmp_path_factory.mktemp("urdf") / "continuous_shoulder.urdf"
    path.write_text(text.replace(old, '<joint name="shoulder" type="continuous">'))
    robot = load_robot(str(path), with_visuals=False)
    assert (robot.model.nq, robot.nv) == (3, 2)
    return robot


@pytest.mark.parametrize("name", controller_names())
def test_continuous_joint_flag_is_what_the_controller_does(name, continuous_paper_arm):
    """Every name, built as scenarios.scenario.build_controller builds it, on the arm with a
    continuous shoulder and the paper reference mapped onto its configuration: the flagged
    ones refuse (ConfigError), the others step to finite voltages, the gravity-holding ones at
    rest giving the same hold voltage as on the revolute arm (the shoulder's angle is 0)."""
    from notc_pin.control.registry import runs_with_continuous_joints
    from notc_pin.models import ConfigurationReference
    from notc_pin.scenarios.scenario import build_controller

    robot = continuous_paper_arm
    sc = paper_scenario("ct-disturbed").with_(controller=name)
    reference = ConfigurationReference(robot.model, sc.reference())
    bank = MotorBank(sc.model_motors)
    if not runs_with_continuous_joints(name):
        with pytest.raises(ConfigError, match=r"nq == nv"):
            build_controller(sc, robot, bank, reference)
        return
    ctl = build_controller(sc, robot, bank, reference)
    ctl.prepare(GRID)
    ctl.reset()
    q, v = reference.sample(0.0)[0], np.zeros(2)
    assert q.shape == (3,)
    for k in (0, 100, 200):
        out = np.array(ctl.step(GRID[k], q, v))
        assert out.shape == (2,) and np.all(np.isfinite(out))
        if name in WITH_GRAVITY:
            np.testing.assert_allclose(out, hold_voltage(), rtol=1e-12)
