"""Run a scenario: build it, simulate it, and compute its metrics."""

from __future__ import annotations

import itertools
import json
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

from notc_pin.analysis.metrics import NOTES, payload_metrics, standard_metrics
from notc_pin.apps.engines import BATCH_SIZE
from notc_pin.control.paper_law import reference_key
from notc_pin.errors import ConfigError
from notc_pin.models import Reference
from notc_pin.scenarios.scenario import Built, Scenario, build
from notc_pin.scenarios.windows import event_time, step_segment, window_notes
from notc_pin.sim import Result, simulate
from notc_pin.sim.loop import BatchRun, iter_batch
from notc_pin.sim.steppers import batch_refusal


def run(scenario, progress: Callable[[float], None] | None = None) -> Result:
    """Build and simulate a scenario (a :class:`Scenario`, or an
    :class:`~notc_pin.scenarios.spec.ExperimentSpec`, resolved first); the result carries its
    configuration and metrics."""
    from notc_pin.scenarios.spec import ExperimentSpec

    if isinstance(scenario, ExperimentSpec):
        from notc_pin.scenarios.resolve import resolve

        scenario = resolve(scenario)
    if not isinstance(scenario, Scenario):
        raise ConfigError(
            f"run needs a Scenario or an ExperimentSpec, got {type(scenario).__name__} "
            "(nc.scenario(NAME, robot=...) resolves one)"
        )
    return _run_built(scenario, build(scenario), progress)


def _run_built(scenario: Scenario, b: Built, progress=None, thin: bool = True) -> Result:
    """Simulate a built scenario alone; the result with its configuration and metrics
    (``thin``: every ``scenario.log_every``-th row kept, :func:`finish`; False: every control
    row, the same metrics)."""
    result = simulate(
        b.plant,
        b.controller,
        b.reference,
        b.settings,
        config=_run_config(scenario, b),
        progress=progress,
        **b.loop_options,
    )
    return _finish(scenario, result, b.reference, thin)


def finish(scenario: Scenario, result: Result, reference=None) -> Result:
    """A run's result as every door returns it: its metrics computed on every control row,
    then every ``scenario.log_every``-th row kept (:meth:`notc_pin.sim.Result.every`)."""
    result.metrics = scenario_metrics(scenario, result, reference)
    return result.every(scenario.log_every)


def _finish(scenario: Scenario, result: Result, reference, thin: bool = True) -> Result:
    """:func:`finish`, or with ``thin`` False the metrics alone (every control row kept)."""
    if thin:
        return finish(scenario, result, reference)
    result.metrics = scenario_metrics(scenario, result, reference)
    return result


def _run_config(scenario: Scenario, b: Built) -> dict:
    described = scenario.describe()
    if b.robot.urdf_path is not None:  # where the robot was found, for viewers in other folders
        described["robot"]["urdf_resolved"] = str(Path(b.robot.urdf_path).resolve())
    return {"scenario": described}


def batch_key(b: Built) -> str | None:
    """Runs with equal keys can share a batch (same timing, reference, sensors, controller
    structure, drive parts); None: this run cannot be batched (it runs alone)."""
    if batch_refusal(b.plant) is not None:
        return None
    c = b.controller
    base = getattr(c, "base", None)
    drive = b.loop_options.get("drive")
    parts = [
        b.settings.__dict__,
        reference_key(b.reference),
        b.loop_options.get("sensors"),
        type(c).__name__,
        None if base is None else type(base).__name__,
        None if drive is None else [x is None for x in vars(drive).values()],
        b.plant.nx,
    ]
    return json.dumps(parts, sort_keys=True, default=repr)


def run_batch(
    scenarios: Iterable[Scenario],
    batch_size: int = BATCH_SIZE,
    threads: int = 1,
) -> Iterator[tuple[int, Result | Exception]]:
    """Run scenarios, batching the compatible ones (:func:`batch_key`, at most ``batch_size``
    per batch, :func:`notc_pin.sim.loop.simulate_batch`); yields (index, result with metrics)
    as batches finish, or (index, exception) for a scenario that could not be built or run.
    A group whose controllers cannot be stacked runs one by one; every result equals the
    scenario's :func:`run`."""
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise ConfigError(f"batch_size must be an integer >= 1, got {batch_size!r}")
    groups: dict[str | None, list[tuple[int, Scenario, Built]]] = {}
    for i, sc in enumerate(scenarios):
        try:
            b = build(sc)
        except Exception as exc:  # a bad draw: reported, the others go on
            yield i, exc
            continue
        key = batch_key(b)
        if key is None:
            yield from _run_alone([(i, sc, b)])
            continue
        group = groups.setdefault(key, [])
        group.append((i, sc, b))
        if len(group) >= batch_size:
            yield from _run_group(groups.pop(key), threads)
    for group in groups.values():
        yield from _run_group(group, threads)


def _run_alone(items, thin: bool = True) -> Iterator[tuple[int, Result | Exception]]:
    for i, sc, b in items:
        try:
            result = _run_built(sc, b, thin=thin)
        except Exception as exc:
            yield i, exc
            continue
        yield i, result


def _run_group(
    items, threads: int, thin: bool = True, refused: Callable[[str], None] | None = None
) -> Iterator[tuple[int, Result | Exception]]:
    """Run ``items`` ((index, scenario, built), one :func:`batch_key`) as one batch; yields
    (index, result with metrics, or exception). Controllers that do not stack: the items run
    one by one, each as :func:`run` runs it, and ``refused`` (if given) gets the refusal's
    message first. ``thin``: results as :func:`finish` gives them; False: every control row
    kept (the same metrics)."""
    if len(items) == 1:
        yield from _run_alone(items, thin)
        return
    first = items[0][2]
    runs = [
        BatchRun(
            b.plant,
            b.controller,
            config=_run_config(sc, b),
            noise=b.loop_options.get("noise"),
            drive=b.loop_options.get("drive"),
        )
        for _, sc, b in items
    ]
    try:
        results = iter_batch(
            runs, first.reference, first.settings, first.loop_options.get("sensors"), None, threads
        )
        head = next(results)  # the batch runs here: a refusal comes before any result
    except ConfigError as exc:  # runs that look alike but do not stack (another model): alone
        if refused is not None:
            refused(str(exc))
        yield from _run_alone(items, thin)
        return
    except Exception as exc:
        for i, _, _ in items:
            yield i, exc
        return
    for (i, sc, b), result in zip(items, itertools.chain([head], results), strict=True):
        try:
            result = _finish(sc, result, b.reference, thin)
        except Exception as exc:
            yield i, exc
            continue
        yield i, result


def scenario_metrics(scenario: Scenario, result: Result, reference=None) -> dict:
    """The metrics of a run of ``scenario`` (docs/metrics.md): the standard set in the
    scenario's windows, the energies with its true motors' resistances, the elimination time
    of its step load in the steady part of the reference segment it falls in, the tracking
    after its payload attaches. ``reference``: the run's (default: built from the scenario).

    The keys come from the scenario alone (its windows, step, payload, controller, drive),
    never from how far the run got: a metric the run cannot give is null, and
    ``metrics["metrics_notes"]`` says why."""
    if reference is None:
        reference = _reference(scenario)
    step = scenario.disturbance
    event = event_time(step, scenario.payload)
    options: dict = {}
    if step is not None:
        s0, s1 = step_segment(reference, step.time)
        options = {
            "step_time": step.time,
            "step_torque": step.torque,
            "step_end": min(s1, scenario.duration),
            "step_segment_start": s0,
        }
    metrics = standard_metrics(
        result,
        scenario.windows,
        gear_ratios=[m.n for m in scenario.true_motors],
        resistances=[m.R for m in scenario.true_motors],
        duration=scenario.duration,
        window_notes=window_notes(reference, event, scenario.duration, scenario.windows),
        **options,
    )
    payload = scenario.payload
    if payload is not None and 0.0 < payload.time < scenario.duration:
        more = payload_metrics(result, payload.time)
        metrics[NOTES].update(more.pop(NOTES, {}))
        notes = metrics.pop(NOTES)
        metrics.update(more)
        metrics[NOTES] = notes
    return metrics


def _reference(scenario: Scenario):
    """The reference a run of ``scenario`` follows (a reference spec is built on its robot)."""
    if scenario.reference_spec is not None:
        return build(scenario).reference
    ref = scenario.reference
    return ref if isinstance(ref, Reference) else ref()
