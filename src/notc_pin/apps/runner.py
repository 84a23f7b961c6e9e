"""Run a scenario: build it, simulate it, and compute its metrics."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from notc_pin.analysis.metrics import payload_metrics, standard_metrics
from notc_pin.scenarios.scenario import Scenario, build
from notc_pin.sim import Result, simulate


def run(scenario: Scenario, progress: Callable[[float], None] | None = None) -> Result:
    """Build and simulate a scenario; the result carries its configuration and metrics."""
    b = build(scenario)
    described = scenario.describe()
    if b.robot.urdf_path is not None:  # where the robot was found, for viewers in other folders
        described["robot"]["urdf_resolved"] = str(Path(b.robot.urdf_path).resolve())
    result = simulate(
        b.plant,
        b.controller,
        b.reference,
        b.settings,
        config={"scenario": described},
        progress=progress,
        **b.loop_options,
    )
    result.metrics = scenario_metrics(scenario, result)
    return result


def scenario_metrics(scenario: Scenario, result: Result) -> dict:
    """The metrics of a run of ``scenario``: the standard set in the scenario's windows, the
    elimination time of its step load, the tracking after its payload attaches."""
    if result.time.size < 2:
        return {"status": result.status}
    step = scenario.disturbance
    metrics = standard_metrics(
        result,
        scenario.windows,
        step_time=None if step is None else step.time,
        step_torque=None if step is None else step.torque,
        gear_ratios=[m.n for m in scenario.true_motors],
    )
    if scenario.payload is not None and 0.0 < scenario.payload.time < result.time[-1]:
        metrics.update(payload_metrics(result, scenario.payload.time))
    return metrics
