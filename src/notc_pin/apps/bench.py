"""Benchmark of single runs: wall time, real-time factor, plant/control split and the Pinocchio floor.

``notc-pin bench`` times three runs (10 s simulated, Ts = 1 ms, h = 0.2 ms, full electrical model):

* ``paper-notc``: the paper's NOTC scenario on the 2-DOF arm (``notc-disturbed``);
* ``ur5-ct`` and ``panda-ct``: the UR5 and the Panda (example-robot-data URDFs, the Panda's fingers
  locked) on their default set-up (:func:`notc_pin.scenarios.setup.urdf_setup`: gears, motors,
  gains, true arm 20 % heavier) under the paper's PD + FFC + computed-torque law, following the
  set-up's 'fast' sines (trajectories.SumOfSines) on every joint.

For each it prints the median wall time of ``simulate`` over several runs, the real-time factor
(simulated / wall time), the cost split between plant sub-steps and control steps (replayed
separately on the logged trajectory, so the timed run itself carries no instrumentation), and the
*floor*: the time of the Pinocchio calls alone that the run needs (4 ABA per RK4 sub-step, one RNEA
per control step, each called from a Python loop on the run's own models), measured in the same
process. The ratio run / floor says how much the loop adds to Pinocchio. It also prints the time of
the calls as the run makes them (``abaInParallel`` of one column into a preallocated buffer, one
``rneaInParallel`` over the control grid; the same algorithms to the bit) and run / that.

``notc-pin bench --batch B`` (:func:`batch_bench`) times B batched runs beside the same runs one
by one, and the floor of the batch's own ABA calls (:func:`batch_aba_floor`): as many
``abaInParallel`` calls of the same sizes and threads, in the same process; it prints
``batched / ABA floor = R``.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from notc_pin.control import Controller
from notc_pin.errors import ConfigError
from notc_pin.models import (
    Reference,
    load_robot,
)
from notc_pin.scenarios.resolve import resolve, resolve_setup
from notc_pin.scenarios.scenario import build
from notc_pin.scenarios.spec import ExperimentSpec
from notc_pin.sim import Plant, SimulationSettings, simulate


def load_robot_data_arm(name: str) -> pin.Model:
    """The UR5 ("ur5") or the Panda with its fingers locked ("panda") as a Pinocchio model."""
    if name not in ("ur5", "panda"):
        raise ConfigError(f"unknown benchmark robot {name!r}; choose 'ur5' or 'panda'")
    return load_robot(name, with_visuals=False).model


@dataclass(eq=False)
class BenchCase:
    """What one benchmark run needs."""

    name: str
    plant: Plant
    controller: Controller
    reference: Reference
    settings: SimulationSettings
    controller_model: pin.Model


def _paper_spec(duration: float) -> ExperimentSpec:
    """The paper's NOTC run for ``duration`` [s] (the step load mid-run when the run ends
    before 5 s)."""
    over = {} if duration > 5.0 else {"disturbance.time": duration / 2}
    return ExperimentSpec(scenario="notc-disturbed", duration=duration, overrides=over)


def paper_case(duration: float = 10.0) -> BenchCase:
    b = build(resolve(_paper_spec(duration)))
    return BenchCase("paper-notc", b.plant, b.controller, b.reference, b.settings, b.robot.model)


def arm_case(name: str, duration: float = 10.0) -> BenchCase:
    """CT on the UR5 or Panda on its default set-up, following the set-up's 'fast' sines."""
    load_robot_data_arm(name)  # ConfigError for other names
    b = build(
        resolve(ExperimentSpec(robot=name, scenario="fast", controller="ct", duration=duration))
    )
    return BenchCase(f"{name}-ct", b.plant, b.controller, b.reference, b.settings, b.robot.model)


def _bench_windows(duration: float):
    from notc_pin.analysis.metrics import Windows

    half = (0.0, duration / 2)
    return Windows(half, half, (duration / 2, duration))


CASES: dict[str, Callable[[float], BenchCase]] = {
    "paper": paper_case,
    "ur5": lambda d: arm_case("ur5", d),
    "panda": lambda d: arm_case("panda", d),
}


def _median_times(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    """Median (wall, CPU) seconds of ``fn()``; CPU time is this process's (less sensitive to
    other processes on a shared machine)."""
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall), statistics.median(cpu)


def _median_time(fn: Callable[[], object], repeats: int) -> float:
    return _median_times(fn, repeats)[0]


def pinocchio_floor(case: BenchCase, repeats: int = 3) -> tuple[float, float]:
    """Seconds of the Pinocchio calls the run needs, called from a bare Python loop:
    4 ABA per RK4 sub-step on the true model, one RNEA per control step on the controller's."""
    s = case.settings
    n_aba = 4 * s.substeps * s.control_steps
    n_rnea = s.control_steps + 1
    p = case.plant
    model, data = p.model, p.model.createData()
    rng = np.random.default_rng(0)
    q, v, tau = (rng.uniform(-0.5, 0.5, p.nv) for _ in range(3))
    cm = case.controller_model
    cd = cm.createData()
    aba, rnea = pin.aba, pin.rnea

    def calls() -> None:
        for _ in range(n_aba):
            aba(model, data, q, v, tau)
        for _ in range(n_rnea):
            rnea(cm, cd, q, v, tau)

    return _median_times(calls, repeats)


def own_calls_floor(case: BenchCase, repeats: int = 3) -> tuple[float, float]:
    """Seconds (wall, CPU) of the Pinocchio calls the run makes, called as the run calls them:
    4 ``abaInParallel`` of one column per RK4 sub-step, written into a preallocated column
    (what :class:`~notc_pin.sim.steppers.RK4Stepper` does), and one ``rneaInParallel`` over the
    control grid (what the controller's ``prepare`` does). The same algorithms as
    :func:`pinocchio_floor`'s ``pin.aba`` / ``pin.rnea`` (to the bit), without the allocation of
    a return value per call."""
    s = case.settings
    n_aba = 4 * s.substeps * s.control_steps
    p = case.plant
    pool = pin.ModelPool(p.model, 1)
    rng = np.random.default_rng(0)
    q, v, tau = (rng.uniform(-0.5, 0.5, (p.nv, 1)) for _ in range(3))
    a = np.zeros((p.nv, 1))
    cm = case.controller_model
    cpool = pin.ModelPool(cm, 1)
    grid = [np.asfortranarray(rng.uniform(-0.5, 0.5, (cm.nv, s.control_steps + 1))) for _ in "qva"]
    out = np.zeros((cm.nv, s.control_steps + 1), order="F")
    aba = pin.abaInParallel

    def calls() -> None:
        for _ in range(n_aba):
            aba(1, pool, q, v, tau, a)
        pin.rneaInParallel(1, cpool, *grid, out)

    return _median_times(calls, repeats)


def split(case: BenchCase, result, repeats: int = 3) -> tuple[float, float]:
    """(plant sub-steps, control steps) CPU seconds, replayed on the logged run."""
    s = case.settings
    N, m, Ts = s.control_steps, s.substeps, s.Ts
    nq, nv = case.plant.nq, case.plant.nv
    X = np.hstack(
        [result["q"], result["dq"]] + ([result["current"]] if case.plant.electrical else [])
    )
    V = result["voltage"]
    stepper = case.plant.stepper(s.h, m)  # as in simulate

    def plant_part() -> None:
        for k in range(N):
            stepper.set_state(X[k])
            stepper.voltage[:] = V[k]
            stepper.advance(k * Ts, m)

    ctrl = case.controller
    times = np.arange(N + 1) * Ts
    Q, DQ = result["q"], result["dq"]

    def control_part() -> None:
        ctrl.prepare(times)
        ctrl.reset()
        for k in range(N + 1):
            ctrl.step(k * Ts, Q[k][:nq], DQ[k][:nv])

    return _median_times(plant_part, repeats)[1], _median_times(control_part, repeats)[1]


def bench(
    names: Sequence[str] = ("paper", "ur5", "panda"),
    repeats: int = 5,
    duration: float = 10.0,
    log: Callable[[str], None] = print,
    setup_log: Callable[[str], None] | None = None,
) -> list[dict]:
    """Run the benchmark; print one block per case and return the figures; ``setup_log`` gets
    each case's set-up (one line per joint)."""
    rows = []
    for name in names:
        if name not in CASES:
            raise ConfigError(f"unknown benchmark case {name!r}; choose from {sorted(CASES)}")
        if setup_log is not None:
            spec = _paper_spec(duration) if name == "paper" else ExperimentSpec(robot=name)
            setup_log("\n".join(resolve_setup(spec)[0].lines()))
        case = CASES[name](duration)
        s = case.settings
        result = None

        def one_run(case=case):
            nonlocal result
            result = simulate(case.plant, case.controller, case.reference, case.settings)

        one_run()  # warm-up (imports, caches)
        wall, cpu = _median_times(one_run, repeats)
        plant_s, ctrl_s = split(case, result, max(1, repeats // 2))
        floor, floor_cpu = pinocchio_floor(case, repeats)
        own, own_cpu = own_calls_floor(case, repeats)
        row = {
            "case": case.name,
            "nv": case.plant.nv,
            "status": result.status,
            "simulated_s": s.duration,
            "wall_median_s": wall,
            "cpu_median_s": cpu,
            "floor_cpu_s": floor_cpu,
            "cpu_ratio_to_floor": cpu / floor_cpu,
            "real_time_factor": s.duration / wall,
            "wall_per_simulated_s": wall / s.duration,
            "plant_substeps_s": plant_s,
            "control_steps_s": ctrl_s,
            "other_s": cpu - plant_s - ctrl_s,
            "floor_s": floor,
            "ratio_to_floor": wall / floor,
            "own_calls_floor_s": own,
            "own_calls_floor_cpu_s": own_cpu,
            "ratio_to_own_calls_floor": wall / own,
            "max_abs_q_error_rad": float(np.max(np.abs(result["q_des"] - result["q"]))),
        }
        rows.append(row)
        log(
            f"{row['case']:11s} nv={row['nv']}  {s.duration:g} s simulated "
            f"(Ts={s.Ts * 1e3:g} ms, h={s.h * 1e3:g} ms, {s.control_steps} control steps, "
            f"{s.control_steps * s.substeps} RK4 sub-steps), status {row['status']}, "
            f"max |q_des - q| {row['max_abs_q_error_rad']:.2e} rad\n"
            f"  wall (median of {repeats})  {wall:8.3f} s   real-time factor {row['real_time_factor']:6.1f}x"
            f"   {1e3 * row['wall_per_simulated_s']:.1f} ms per simulated s   "
            f"(CPU {cpu:.3f} s)\n"
            f"  split (CPU): plant sub-steps {plant_s:.3f} s ({100 * plant_s / cpu:.0f} %), "
            f"control steps {ctrl_s:.3f} s ({100 * ctrl_s / cpu:.0f} %), "
            f"logging and the rest {row['other_s']:.3f} s\n"
            f"  floor (Pinocchio calls alone: {4 * s.substeps * s.control_steps} ABA + "
            f"{s.control_steps + 1} RNEA)  {floor:.3f} s   run / floor = {row['ratio_to_floor']:.2f}"
            f"   (CPU: {floor_cpu:.3f} s, {row['cpu_ratio_to_floor']:.2f})\n"
            f"  the run's own calls ({4 * s.substeps * s.control_steps} abaInParallel of one "
            f"column, 1 rneaInParallel of {s.control_steps + 1})  {own:.3f} s   "
            f"run / own calls = {row['ratio_to_own_calls_floor']:.2f}   (CPU: {own_cpu:.3f} s, "
            f"{cpu / own_cpu:.2f})"
        )
    by = {r["case"]: r for r in rows}
    if "paper-notc" in by:
        base = by["paper-notc"]["wall_per_simulated_s"]
        for r in rows:
            if r["case"] != "paper-notc":
                log(
                    f"{r['case']}: cost per simulated second = "
                    f"{r['wall_per_simulated_s'] / base:.2f} x the 2-DOF paper run's"
                )
    return rows


# --- batched runs ------------------------------------------------------------------------------


def batch_scenarios(name: str, B: int, duration: float = 10.0) -> list:
    """B scenarios of batch case ``name``:

    * ``paper``: the paper's NOTC scenario (``notc-disturbed``), one true arm, network seeds
      0..B-1 and learning rates spread over [0.5, 1.5] x the paper's;
    * ``ur5``: NOTC (the set-up's) on the UR5's default set-up following its 'fast' sines, one
      true arm, seeds and learning rates as above;
    * ``perturbation``: the paper's NOTC scenario with the link masses and lengths of the true arm
      drawn per run (uniform, the ranges of examples/sweep_mc_paper.toml; seed 0): one true model
      per run.
    """
    from dataclasses import replace

    if isinstance(B, bool) or not isinstance(B, int) or B < 1:
        raise ConfigError(f"--batch must be an integer >= 1, got {B!r}")
    spread = np.linspace(0.5, 1.5, B) if B > 1 else np.ones(1)

    def seeds_and_rates(base):
        """B copies of ``base``: network seeds 0..B-1, learning rates spread x base's."""
        lr = base.notc.learning_rate
        return [
            replace(base, notc=replace(base.notc, seed=b, learning_rate=float(lr * spread[b])))
            for b in range(B)
        ]

    spec = _paper_spec(duration)
    if name == "paper":
        return seeds_and_rates(resolve(spec))
    if name == "ur5":
        ur5 = ExperimentSpec(robot="ur5", scenario="fast", controller="notc", duration=duration)
        return seeds_and_rates(resolve(ur5))
    if name == "perturbation":
        ranges = {
            "perturbation.link1.mass_scale": (1.0, 1.4),
            "perturbation.link2.mass_scale": (1.1, 1.5),
            "perturbation.link1.length_scale": (1.3, 1.5),
            "perturbation.link2.length_scale": (1.8, 2.2),
        }
        rng = np.random.default_rng(0)
        out = []
        for b in range(B):
            draw = {k: float(rng.uniform(*r)) for k, r in ranges.items()}
            out.append(resolve(spec.with_(overrides={**draw, "notc.seed": b})))
        return out
    raise ConfigError(f"unknown batch case {name!r}; choose from {list(BATCH_CASES)}")


BATCH_CASES = ("paper", "ur5", "perturbation")


def batch_aba_floor(plants, settings: SimulationSettings, threads: int = 1):
    """The ABA calls of a batch of ``plants`` alone, ready to time: (calls, what), ``calls()``
    making the ``abaInParallel`` calls a batched run makes (per RK4 stage one per group of runs
    sharing a true model, with that group's columns and ``threads``, and one per side-by-side
    model of runs with a model of their own; 4 stages per sub-step), on random inputs, into
    preallocated outputs; ``what`` describes one stage's calls."""
    from notc_pin.sim.steppers import BatchRK4Stepper, block_for

    stepper = BatchRK4Stepper(
        plants, settings.h, block_for(plants[0].nv, settings.substeps), threads
    )
    rng = np.random.default_rng(0)
    prepared = []
    for pool, columns, n_threads in stepper.aba_calls():
        nq, nv = pool.getModel(0).nq, pool.getModel(0).nv
        args = [np.asfortranarray(rng.uniform(-0.5, 0.5, (n, columns))) for n in (nq, nv, nv)]
        prepared.append((n_threads, pool, *args, np.zeros((nv, columns), order="F")))
    n_stages = 4 * settings.substeps * settings.control_steps
    aba = pin.abaInParallel

    def calls(n: int = n_stages) -> None:
        for _ in range(n):
            for args in prepared:
                aba(*args)

    sizes = sorted({c for _, c, _ in stepper.aba_calls()})
    what = (
        f"{n_stages} x {len(prepared)} abaInParallel call(s) of "
        f"{'/'.join(str(c) for c in sizes)} column(s), {threads} thread(s)"
    )
    return calls, n_stages, what


def batch_bench(
    names: Sequence[str] = BATCH_CASES,
    B: int = 256,
    serial: int = 8,
    duration: float = 10.0,
    log: Callable[[str], None] = print,
    threads: int = 1,
) -> list[dict]:
    """Time B batched runs of each case (:func:`batch_scenarios`) beside the first ``serial`` of
    the same runs one after another, in this process (half of them before the batch, half
    after); print runs per CPU-second of both, the largest difference between a run alone and in
    the batch, and ``batched / serial throughput``; then the floor of the batch's ABA calls
    (:func:`batch_aba_floor`: as many ``abaInParallel`` calls, of the same sizes and threads,
    half of them timed before the batch and half after) and ``batched / ABA floor``."""
    from notc_pin.scenarios.scenario import build
    from notc_pin.sim.loop import BatchRun, simulate_batch

    if isinstance(serial, bool) or not isinstance(serial, int) or serial < 1:
        raise ConfigError(f"--serial must be an integer >= 1, got {serial!r}")
    rows = []
    for name in names:
        scenarios = batch_scenarios(name, B, duration)
        k = min(serial, B)

        def one_by_one(which, scenarios=scenarios):
            """The runs ``which`` alone, one after another: (results, CPU seconds)."""
            singles = [build(scenarios[i]) for i in which]  # set-up outside the timing
            c0 = time.process_time()
            out = [
                simulate(b.plant, b.controller, b.reference, b.settings, **b.loop_options)
                for b in singles
            ]
            return out, time.process_time() - c0

        # half of the serial runs before the batch and half after, so that a change in the
        # machine's load during the batch weighs on both figures alike
        first_half, cpu_a = one_by_one(range(0, k, 2))
        builds = [build(sc) for sc in scenarios]
        runs = [
            BatchRun(
                b.plant,
                b.controller,
                noise=b.loop_options["noise"],
                drive=b.loop_options.get("drive"),
            )
            for b in builds
        ]
        first = builds[0]
        floor_calls, n_stages, floor_what = batch_aba_floor(
            [b.plant for b in builds], first.settings, threads
        )
        half = n_stages // 2
        c0, t0 = time.process_time(), time.perf_counter()
        floor_calls(half)
        floor_cpu, floor_wall = time.process_time() - c0, time.perf_counter() - t0
        c0, t0 = time.process_time(), time.perf_counter()
        batch = simulate_batch(
            runs,
            first.reference,
            first.settings,
            first.loop_options.get("sensors"),
            threads=threads,
        )
        batch_cpu, batch_wall = time.process_time() - c0, time.perf_counter() - t0
        c0, t0 = time.process_time(), time.perf_counter()
        floor_calls(n_stages - half)
        floor_cpu += time.process_time() - c0
        floor_wall += time.perf_counter() - t0
        second_half, cpu_b = one_by_one(range(1, k, 2))
        serial_cpu = cpu_a + cpu_b
        pairs = [(r, batch[i]) for r, i in zip(first_half, range(0, k, 2), strict=True)]
        pairs += [(r, batch[i]) for r, i in zip(second_half, range(1, k, 2), strict=True)]
        worst = max(_largest_difference(a, r) for a, r in pairs)
        row = {
            "case": name,
            "B": B,
            "serial_runs": k,
            "serial_cpu_s": serial_cpu,
            "batch_cpu_s": batch_cpu,
            "batch_wall_s": batch_wall,
            "serial_runs_per_cpu_s": k / serial_cpu,
            "batch_runs_per_cpu_s": B / batch_cpu,
            "ratio": (B / batch_cpu) / (k / serial_cpu),
            "largest_difference": worst,
            "diverged": sum(r.status != "ok" for r in batch),
            "aba_floor_cpu_s": floor_cpu,
            "aba_floor_wall_s": floor_wall,
            "ratio_to_aba_floor": batch_cpu / floor_cpu,
        }
        rows.append(row)
        log(
            f"{name:12s} B={B}: {duration:g} s simulated per run; serial: {k} runs in "
            f"{serial_cpu:.2f} s CPU = {row['serial_runs_per_cpu_s']:.3f} runs per CPU-second; "
            f"batched: {B} runs in {batch_cpu:.2f} s CPU ({batch_wall:.2f} s wall) = "
            f"{row['batch_runs_per_cpu_s']:.3f} runs per CPU-second; largest difference alone vs "
            f"batched {worst:.1e} (relative to each signal's largest value), "
            f"{row['diverged']} diverged"
        )
        log(
            f"{name}: ABA floor ({floor_what}) {floor_cpu:.2f} s CPU ({floor_wall:.2f} s wall), "
            f"{1e3 * floor_cpu / B:.1f} ms per run; batched {1e3 * batch_cpu / B:.1f} ms per run"
        )
        log(f"{name}: batched / ABA floor = {row['ratio_to_aba_floor']:.2f}")
        log(f"{name}: batched / serial throughput = {row['ratio']:.2f}")
    return rows


def _largest_difference(a, b) -> float:
    """Largest |a - b| over the signals of two results, relative to each signal's max |a|."""
    worst = 0.0
    for n, x in a.signals.items():
        y = b.signals[n]
        if x.shape != y.shape:
            return float("inf")
        scale = float(np.max(np.abs(x))) if x.size else 0.0
        d = float(np.max(np.abs(x - y))) if x.size else 0.0
        worst = max(worst, d / scale if scale > 0 else d)
    return worst
