"""Batched runs (simulate_batch): every run of a batch equals the same run alone, signal by
signal, row by row; a run that diverges stops alone; what a batch cannot do is refused.

The runs alone are the independent reference here: :func:`simulate` of one run is the loop with
arrays of shape (nv,), its plant advanced by :class:`RK4Stepper` with one ABA of one run per
stage (``abaInParallel`` of one column: ``pin.aba``'s algorithm in the WORLD convention);
the batch advances (B, nv) rows through :class:`BatchRK4Stepper` (``abaInParallel`` or one model
of the arms side by side). Both compute each run's arithmetic in the same order (the same
matrix-vector products, the same ABA frame convention), so the values are equal to the bit, and
the tests ask for exact equality: a difference of one rounding would show a change of order.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from notc_pin.control import Controller
from notc_pin.errors import ConfigError
from notc_pin.scenarios.overrides import apply_overrides
from notc_pin.scenarios.scenario import PayloadEvent, build
from notc_pin.sim import simulate
from notc_pin.sim.loop import BatchRun, simulate_batch

SHORT = {"duration": 0.4, "disturbance.time": 0.2}


def _short(name: str = "notc-disturbed", **changes):
    from notc_pin.scenarios.resolve import scenario

    return scenario(name, overrides={**SHORT, **changes})


class _Unstackable(Controller):
    """A controller with no batched form: another's law behind the plain interface."""

    def __init__(self, inner: Controller) -> None:
        super().__init__()
        self.inner, self.nv = inner, inner.nv
        self.signals = inner.signals

    def reset(self) -> None:
        self.inner.reset()

    def step(self, t, q, v):
        return self.inner.step(t, q, v)


def _alone_and_batched(scenarios):
    alone = []
    for sc in scenarios:
        b = build(sc)
        alone.append(simulate(b.plant, b.controller, b.reference, b.settings, **b.loop_options))
    builds = [build(sc) for sc in scenarios]
    runs = [
        BatchRun(
            b.plant,
            b.controller,
            noise=b.loop_options.get("noise"),
            drive=b.loop_options.get("drive"),
        )
        for b in builds
    ]
    first = builds[0]
    batch = simulate_batch(runs, first.reference, first.settings, first.loop_options.get("sensors"))
    return alone, batch


def _assert_same(alone, batch) -> None:
    assert len(alone) == len(batch)
    for a, b in zip(alone, batch, strict=True):
        assert a.status == b.status
        assert a.message == b.message
        assert a.joint_names == b.joint_names
        assert list(a.signals) == list(b.signals)  # the same columns, in the same order
        np.testing.assert_array_equal(a.time, b.time)
        for name in a.signals:
            np.testing.assert_array_equal(a.signals[name], b.signals[name], err_msg=name)
        assert a.config == b.config


def test_notc_runs_with_their_own_seeds_and_learning_rates_equal_the_runs_alone():
    base = _short()
    lr = base.notc.learning_rate
    scenarios = [
        replace(base, notc=replace(base.notc, seed=s, learning_rate=lr * f))
        for s, f in ((0, 1.0), (7, 0.5), (3, 1.7))
    ]
    alone, batch = _alone_and_batched(scenarios)
    _assert_same(alone, batch)
    # the runs differ from each other (the batch did not give every run the first one's values)
    assert not np.array_equal(batch[0]["v_nn"], batch[1]["v_nn"])
    assert batch[2].config["controller"]["learning_rate"] == pytest.approx(1.7 * lr)


def test_gains_noise_seeds_and_the_pid_stack_too():
    base = _short("ct-disturbed")
    scenarios = [
        apply_overrides(
            base, {"controller": "pid", "kp.1": kp, "noise.q_std": 1e-5, "noise.seed": s}
        )
        for kp, s in ((7.45, 0), (5.0, 1))
    ]
    alone, batch = _alone_and_batched(scenarios)
    _assert_same(alone, batch)
    assert not np.array_equal(batch[0]["q_meas"], batch[1]["q_meas"])


@pytest.mark.slow  # three set-ups of perturbed arms
def test_runs_with_a_true_model_of_their_own_equal_the_runs_alone():
    """One perturbation draw per run: the arms advance as one model side by side."""
    scenarios = [
        _short(**{"perturbation.link1.mass_scale": m, "notc.seed": k})
        for k, m in enumerate((1.0, 1.25, 1.4))
    ]
    alone, batch = _alone_and_batched(scenarios)
    _assert_same(alone, batch)
    assert not np.array_equal(batch[0]["q"], batch[2]["q"])


def test_a_payload_picked_up_mid_run_changes_the_models_of_every_run():
    from notc_pin.scenarios.setups import paper_setup

    setup = paper_setup()
    event = PayloadEvent(setup.payload, 0.2)
    scenarios = [
        replace(_short(**{"disturbance": False, "notc.seed": k}), payload=event) for k in range(2)
    ]
    alone, batch = _alone_and_batched(scenarios)
    _assert_same(alone, batch)


@pytest.mark.slow  # the preset's set-up check (~10 s, once per session)
def test_the_realistic_drive_and_sensing_chain_runs_batched():
    scenarios = [
        _short(**{"drive.preset": "realistic", "notc.seed": k, "drive.supply_voltage": v})
        for k, v in ((0, 24.0), (1, 3.0))
    ]
    alone, batch = _alone_and_batched(scenarios)
    _assert_same(alone, batch)
    assert np.max(np.abs(batch[1]["voltage"])) <= 3.0
    assert np.max(np.abs(batch[1]["v_cmd"])) > 3.0  # the low supply clipped that run alone


def test_a_diverging_run_stops_alone_and_the_others_go_on():
    base = _short("ct-disturbed")
    scenarios = [
        base,
        apply_overrides(base, {"kp.1": 4000.0, "kp.2": 4000.0}),  # far beyond the stable gains
        apply_overrides(base, {"kp.1": 6.0}),
    ]
    alone, batch = _alone_and_batched(scenarios)
    assert [r.status for r in batch] == ["ok", "diverged", "ok"]
    assert batch[1].time.size < batch[0].time.size  # its log ends where it left the bounds
    _assert_same(alone, batch)


def test_what_a_batch_cannot_do_is_refused_in_one_line():
    sc = _short()
    b1, b2 = build(sc), build(_short("ct-disturbed", controller="slotine-li"))
    ref, settings = b1.reference, b1.settings
    with pytest.raises(ConfigError, match="share the controller type") as exc:
        simulate_batch(
            [BatchRun(b1.plant, b1.controller), BatchRun(b2.plant, b2.controller)], ref, settings
        )
    assert "\n" not in str(exc.value)
    # a controller without a batched form (no Controller.stack of its own)
    lone = [_Unstackable(build(sc).controller) for _ in range(2)]
    with pytest.raises(ConfigError, match="_Unstackable does not run in a batch"):
        simulate_batch([BatchRun(b1.plant, c) for c in lone], ref, settings)
    b5 = build(_short(**{"drive.supply_voltage": 24.0}))
    with pytest.raises(ConfigError, match="all have a drive, or none"):
        simulate_batch(
            [
                BatchRun(b1.plant, build(sc).controller),
                BatchRun(b5.plant, b5.controller, drive=b5.loop_options["drive"]),
            ],
            ref,
            settings,
        )
    with pytest.raises(ConfigError, match="at least one run"):
        simulate_batch([], ref, settings)


@pytest.mark.slow  # the UR5's set-up (shared with the other UR5 tests of the process)
def test_ur5_runs_under_a_drive_and_sensing_chain_equal_the_runs_alone():
    """A 6-joint arm with a payload, a supply with PWM quantisation and a current limit, an
    encoder, a velocity filter and a delay (the parts of the drive preset, set one by one on the
    UR5's own set-up)."""
    from notc_pin.scenarios.resolve import scenario

    chain = {
        "drive.supply_voltage": 48.0,
        "drive.current_limit": 6.0,
        "drive.bits": 12,
        "sensors.counts_per_rev": 4096,
        "sensors.velocity_cutoff_hz": 200.0,
        "sensors.delay_periods": 1,
    }
    base = scenario(
        "ndof", robot="ur5", controller="notc", duration=0.3, **{"payload.time": 0.15, **chain}
    )
    scenarios = [
        replace(base, notc=replace(base.notc, seed=k, learning_rate=base.notc.learning_rate * f))
        for k, f in ((0, 1.0), (1, 0.6))
    ]
    alone, batch = _alone_and_batched(scenarios)
    _assert_same(alone, batch)
    assert "v_cmd" in batch[0].signals and "dq_est" in batch[0].signals
    assert [r.status for r in batch] == ["ok", "ok"]


def test_a_mixed_batch_runs_in_blocks_and_gives_each_run_its_own_result_in_order():
    """Steps, friction and a payload interleaved: the batch advances them in blocks of rows
    sharing a model and a friction law (batch_order), and returns each run's result, equal to
    the run alone to the bit, in the order the runs were given."""
    from notc_pin.scenarios.setups import paper_setup
    from notc_pin.sim.steppers import batch_order

    setup = paper_setup()
    base = _short("ct-disturbed")
    fric = replace(base, friction=setup.friction)
    payload = replace(base, payload=PayloadEvent(setup.payload, 0.1))
    quiet = apply_overrides(base, {"disturbance": False})
    scenarios = [base, fric, payload, quiet, fric, payload, base]
    plants = [build(sc).plant for sc in scenarios]
    order = batch_order(plants)
    assert sorted(order) == list(range(7))
    # the shared model first (runs 0, 1, 3, 4, 6: friction-free ones, then the friction ones),
    # then the payload runs (2, 5), each group in the order given
    assert order == [0, 3, 6, 1, 4, 2, 5]
    alone, batch = _alone_and_batched(scenarios)
    _assert_same(alone, batch)
    assert not np.array_equal(batch[0]["q"], batch[1]["q"])  # friction changed run 1
    assert not np.array_equal(batch[0]["q"], batch[2]["q"])  # the payload changed run 2
