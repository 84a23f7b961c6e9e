"""The named scenarios: the paper's three runs and the endurance run, built from the paper set-up
(:func:`notc_pin.scenarios.setup.paper_setup`)."""

from __future__ import annotations

import functools

from notc_pin.analysis.metrics import Windows
from notc_pin.errors import ConfigError, check_positive
from notc_pin.scenarios.scenario import NOTCConfig, Scenario, StepDisturbance
from notc_pin.scenarios.setup import paper_setup


@functools.lru_cache(maxsize=1)
def _paper_scenarios() -> dict[str, Scenario]:
    setup = paper_setup()
    step = StepDisturbance(setup.step_time, setup.step_torque)
    return {
        s.name: s
        for s in (
            setup.scenario(
                "ct-structured",
                "CT (PD + FFC + computed torque), structured uncertainty only (Fig. 4)",
            ),
            setup.scenario(
                "ct-disturbed",
                "CT, structured uncertainty + 2 N m step load at 5 s (Figs. 5, 7, 9)",
                disturbance=step,
            ),
            setup.scenario(
                "notc-disturbed",
                "CT + NOTC, structured uncertainty + 2 N m step load at 5 s (Figs. 6, 8, 10)",
                disturbance=step,
                notc=setup.notc,
            ),
        )
    }


def __getattr__(name: str):
    if name == "PAPER_SCENARIOS":  # built on first use (the set-up's check takes a second)
        return _paper_scenarios()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def paper_scenario(name: str) -> Scenario:
    """One of the paper's scenarios, by name; ConfigError lists the names otherwise."""
    try:
        return _paper_scenarios()[name]
    except KeyError:
        raise ConfigError(
            f"unknown scenario {name!r}; choose one of {sorted(_paper_scenarios())}"
        ) from None


def endurance_scenario(duration: float = 600.0, period: float = 20.0) -> Scenario:
    """A long NOTC run of the paper arm: every ``period`` [s] a move out (from 1.5 s into the
    period) and, half a period later, the move back, with the 2 N m load switched on 5 s into each
    period and off again 10 s later. For checking long-run stability and bounded weights."""
    from notc_pin.models import Move, RampDwellReference

    duration = check_positive("endurance duration [s]", duration)
    period = check_positive("endurance period [s]", period)
    if period < 16.0:
        raise ConfigError(f"endurance period must be >= 16 s (two moves, two steps), got {period}")
    cycles = int(duration // period)
    if cycles < 1:
        raise ConfigError(f"endurance duration {duration} s is shorter than one period {period} s")
    v = 0.048
    moves = []
    for k in range(cycles):
        t0 = k * period
        moves.append(Move(t0 + 1.5, 1.5, (-v, -v), 0.05))
        moves.append(Move(t0 + 0.5 * period + 1.5, 1.5, (v, v), 0.05))
    torques = []
    for k in range(cycles):
        t0 = k * period
        torques.append(StepDisturbance(t0 + 5.0, (-2.0, -2.0)))
        torques.append(StepDisturbance(t0 + 15.0, (2.0, 2.0)))

    def reference() -> RampDwellReference:
        return RampDwellReference((0.0, 0.0), moves)

    return paper_setup().scenario(
        "notc-endurance",
        f"CT + NOTC, {duration:g} s of repeated moves and 2 N m load steps (period {period:g} s)",
        notc=NOTCConfig(),
        torques=tuple(torques),
        duration=duration,
        windows=Windows((4.5, 5.0), (2.5, 2.95), (duration - 0.5, duration)),
        reference=reference,
    )
