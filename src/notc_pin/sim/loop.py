"""Fixed-step simulation: controller at period Ts with zero-order hold, plant RK4 sub-steps of h."""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from functools import partial

import numpy as np

from notc_pin.control import Controller
from notc_pin.errors import ConfigError, SimulationDiverged, check_positive
from notc_pin.models import Reference
from notc_pin.sim.budget import check_log_memory
from notc_pin.sim.drive import Drive, DriveSpec
from notc_pin.sim.protocols import PlantBackend
from notc_pin.sim.results import Result
from notc_pin.sim.sensors import (
    CURRENT_NOISE_STREAM,
    CommandDelay,
    CurrentSensor,
    Encoder,
    SensorSpec,
    TrackingObserver,
    VelocityFilter,
)
from notc_pin.sim.steppers import BatchRK4Stepper, batch_order, block_for, check_steps


@dataclass(frozen=True)
class SimulationSettings:
    """Timing of a run.

    Attributes:
        duration: simulated time T [s] (> 0, a multiple of Ts).
        Ts: control period [s]; the voltage is held constant over it.
        h: plant integration step [s]; Ts must be an integer multiple of h.
        max_current: a motor current beyond this [A] stops the run as diverged.
        max_speed: a joint speed beyond this [rad/s] stops the run as diverged.
        max_voltage: a commanded motor voltage beyond this [V] stops the run as diverged.
    """

    duration: float = 10.0
    Ts: float = 1e-3
    h: float = 2e-4
    max_current: float = 1e3
    max_speed: float = 1e3
    max_voltage: float = 1e4

    def __post_init__(self) -> None:
        check_positive("duration (s)", self.duration)
        check_positive("max_current (A)", self.max_current)
        check_positive("max_speed (rad/s)", self.max_speed)
        check_positive("max_voltage (V)", self.max_voltage)
        check_steps(self.Ts, self.h)
        k = round(self.duration / self.Ts)
        if abs(k * self.Ts - self.duration) > 1e-9 * self.duration:
            raise ConfigError(f"duration={self.duration} s must be a multiple of Ts={self.Ts} s")

    @property
    def substeps(self) -> int:
        return check_steps(self.Ts, self.h)

    @property
    def control_steps(self) -> int:
        return round(self.duration / self.Ts)


@dataclass(frozen=True)
class MeasurementNoise:
    """Gaussian noise on the joint angles the controller measures.

    Attributes:
        q_std: standard deviation per joint [rad] (scalar: same for all joints).
        seed: seed of the noise generator.
    """

    q_std: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.q_std < 0 or not math.isfinite(self.q_std):
            raise ConfigError(
                f"MeasurementNoise.q_std must be a finite number >= 0 rad, got {self.q_std!r}"
            )
        if not isinstance(self.seed, int):
            raise ConfigError(f"MeasurementNoise.seed must be an integer, got {self.seed!r}")


@dataclass(eq=False)
class BatchRun:
    """One run of :func:`simulate_batch`: what may differ from run to run (the arguments of
    :func:`simulate` of the same names)."""

    plant: PlantBackend
    controller: Controller
    q0: np.ndarray | None = None
    config: dict | None = None
    noise: MeasurementNoise | None = None
    drive: DriveSpec | None = None


def simulate(
    plant: PlantBackend,
    controller: Controller,
    reference: Reference,
    settings: SimulationSettings,
    q0: np.ndarray | None = None,
    config: dict | None = None,
    progress: Callable[[float], None] | None = None,
    noise: MeasurementNoise | None = None,
    drive: DriveSpec | None = None,
    sensors: SensorSpec | None = None,
) -> Result:
    """Run the closed loop and log every control instant.

    The arm starts at rest at ``q0`` (default: the reference at t = 0) with the motor currents at
    the steady value the controller asks for at t = 0. If the state leaves its bounds the run stops
    and the partial result is returned with ``status == "diverged"``.

    The controller's ``prepare(times)`` is called once with the control grid; at each control
    instant ``step(t, q, v)`` gets views of the logged state row: it must not modify them.
    The plant is advanced by its ``stepper`` (:class:`~notc_pin.sim.protocols.Stepper`); the
    signals that are functions of the logged rows come from its ``derived_signals``. Bounds are
    checked on blocks of logged rows; the log ends at the first row out of bounds, as if checked
    at every step.

    Args:
        progress: called with the fraction of the run done, about 100 times per run.
        noise: noise on the measured joint angles (the log keeps the true ``q``, and ``q_meas``).
        drive: the motor drive (:class:`~notc_pin.sim.drive.DriveSpec`); None: ideal, the
            command is applied. With a drive (or a delay) the log has the controller's command
            ``v_cmd`` and the applied ``voltage``; the bound ``max_voltage`` is checked on the
            applied one. With a current limit the plant is advanced one sub-step at a time and
            the drive acts at each sub-step start (``voltage`` logs the one at the control instant).
        sensors: the measurement chain (:class:`~notc_pin.sim.sensors.SensorSpec`); None:
            ideal. An encoder logs ``q_meas``, a velocity estimate (filter or tracking observer) ``dq_est`` (the controller
            gets q_meas and dq_est, never the true v).

    A controller with a method ``applied(voltage)`` gets, when a drive or a delay is
    configured (without them: if it sets ``applied_under_ideal_drive``, the command), the
    voltage [V] applied to the motors at each control instant, right after
    ``step`` (for anti-windup or freezing an adaptation under saturation); if the method has a
    parameter ``command``, also the command [V] the drive acted on (the controller's own, d
    periods old with a delay).
    """
    run = BatchRun(plant, controller, q0, config, noise, drive)
    return next(_simulate([run], reference, settings, sensors, progress, batched=False))


def simulate_batch(
    runs: Sequence[BatchRun],
    reference: Reference,
    settings: SimulationSettings,
    sensors: SensorSpec | None = None,
    progress: Callable[[float], None] | None = None,
    threads: int = 1,
) -> list[Result]:
    """B runs of :func:`simulate` advanced in lockstep, one result per run, each as the run alone
    would give it (the same signals, configuration and status; the values agree to rounding).

    The runs share the reference, the timing and the sensors; each has its own plant (the same
    sizes and state layout), controller (the same type and structure: per-run gains, seeds and
    learning rates, see :meth:`Controller.stack`), start, noise and drive. States are rows of
    arrays (B, nx); the plants advance in a
    :class:`~notc_pin.sim.steppers.BatchRK4Stepper` (``pinocchio.abaInParallel`` for runs
    sharing a true model, with ``threads`` threads). A run that leaves its bounds stops alone
    (``status == "diverged"``, its log ends there); the others go on. What a batch cannot do
    (another controller, LuGre friction, backlash, continuous joints) is refused with a
    :class:`~notc_pin.errors.ConfigError` before the first step."""
    return list(iter_batch(runs, reference, settings, sensors, progress, threads))


def iter_batch(
    runs: Sequence[BatchRun],
    reference: Reference,
    settings: SimulationSettings,
    sensors: SensorSpec | None = None,
    progress: Callable[[float], None] | None = None,
    threads: int = 1,
) -> Iterator[Result]:
    """:func:`simulate_batch` giving the results one at a time, in the order of ``runs`` (each
    is its own copy: dropping it frees it; the batch's logs go with the last)."""
    runs = list(runs)
    if not runs:
        raise ConfigError("simulate_batch needs at least one run")
    # the runs advance in the order that makes their model and friction groups blocks of rows
    # (batch_order: the same results in any order); results come in the order of ``runs``
    order = batch_order([r.plant for r in runs])
    position = np.argsort(order)
    inner = [runs[i] for i in order]
    yield from _simulate(inner, reference, settings, sensors, progress, True, threads, position)


def _simulate(
    runs, reference, settings, sensors, progress, batched, threads=1, yield_order=None
) -> Iterator[Result]:
    """The loop of :func:`simulate` (one run, arrays (nv,)) and :func:`simulate_batch` (arrays
    (B, nv)): the same code for both; the results in the order ``yield_order`` (positions in
    ``runs``; default: as ``runs``)."""
    plant = runs[0].plant  # sizes, names and bounds: the same for every run
    nv, nq, nx = plant.nv, plant.nq, plant.nx
    for r in runs:
        if r.controller.nv != r.plant.nv:
            raise ConfigError(
                f"controller has {r.controller.nv} joints, the plant has {r.plant.nv}"
            )
        if reference.nq != r.plant.nq:
            raise ConfigError(f"reference has {reference.nq} joints, the plant has {r.plant.nq}")
        if (r.plant.nq, r.plant.nv, r.plant.nx) != (nq, nv, nx):
            raise ConfigError("the plants of a batch must have the same sizes and state layout")
    B = len(runs)
    bs = (B,) if batched else ()
    m = settings.substeps
    N = settings.control_steps
    Ts, h = settings.Ts, settings.h
    times = np.arange(N + 1) * Ts
    q_des, dq_des, _, _ = reference.sample_grid(times)
    if batched:
        controller = type(runs[0].controller).stack([r.controller for r in runs])
    else:
        controller = runs[0].controller
    if batched:
        stepper_for = partial(BatchRK4Stepper, [r.plant for r in runs], h, threads=threads)
    else:
        stepper_for = plant.stepper
    controller.prepare(times)  # work along the whole control grid, done once

    def rows(make) -> np.ndarray:
        """make(b, run) for every run, as one array (*bs, ...)."""
        out = np.stack([np.asarray(make(b, r), dtype=float) for b, r in enumerate(runs)])
        return out if batched else out[0]

    q_start = rows(lambda b, r: q_des[0] if r.q0 is None else r.q0)
    x = rows(lambda b, r: r.plant.make_state(_run_row(q_start, b, batched), np.zeros(nv)))
    controller.reset()
    V0 = np.array(controller.step(0.0, x[..., :nq].copy(), x[..., nq : nq + nv].copy()))
    controller.reset()
    drives = _drives(runs)
    if drives is None:
        x = rows(
            lambda b, r: r.plant.initial_state(
                _run_row(q_start, b, batched), _run_row(V0, b, batched)
            )
        )
    else:  # at rest under the voltage the drive applies (i = V / R within the current limit)
        x = rows(
            lambda b, r: r.plant.initial_state(
                _run_row(q_start, b, batched),
                drives[b].apply(_run_row(V0, b, batched), np.zeros(nv), None),
            )
        )
    stepper = stepper_for(block_for(nv, m)) if batched else stepper_for(h, m)
    stepper.set_state(x)

    # Logs are preallocated; the loop only copies rows. Signals that are functions of logged
    # ones (currents of the reduced model, load and disturbance torques) are computed after it.
    check_log_memory(settings.duration, Ts, nv, B)  # before any row is allocated
    states = _log(N, bs, nx)
    voltages = _log(N, bs, nv)
    accelerations = _log(N, bs, nv)  # q'' at each control instant (first RK4 stage)
    ctrl_log = {name: _log(N, bs, nv) for name in controller.signal_names}
    scal_log = {name: _log(N, bs, 1) for name in controller.scalar_signal_names}
    # signals a lone run's controller recomputes after the run from what it measured (its
    # step's pure functions of t, q, v: the same arithmetic on whole columns) are not copied
    # per step (a batch copies its small rows: cheaper than whole (N + 1, B, nv) columns)
    replayed = [] if batched else getattr(controller, "replayable_signals", ())
    replayed = [n for n in replayed if n in ctrl_log]
    copies = [(ctrl_log[n], controller.signals[n]) for n in controller.signal_names]
    copies = [c for n, c in zip(controller.signal_names, copies, strict=True) if n not in replayed]
    copies += [(scal_log[n], controller.signals[n]) for n in controller.scalar_signal_names]
    q_noise = _noise(runs, N, nq, batched)
    q_meas = None if q_noise is None else _log(N, bs, nv)
    if drives is not None and batched:
        drive = Drive.stack(drives)
    else:
        drive = None if drives is None else drives[0]
    chain = _Chain(runs, plant, settings, drive, sensors, controller, V0, q_noise, N, bs)
    if chain.active:
        q_meas = chain.q_meas
        if chain.limits_current:
            stepper = stepper_for(1) if batched else stepper_for(h, 1)
            stepper.set_state(x)
    else:
        chain = None
    status, message = ["ok"] * B, [""] * B
    last = np.full(B, N)
    active = np.ones(B, dtype=bool)
    flat_states = states if batched else states[:, None]  # (N + 1, B, nx)
    flat_voltages = voltages if batched else voltages[:, None]
    every = max(1, N // 100)
    check_every = 50  # bounds are checked on blocks of logged rows, see _first_bad_rows
    checked = 0
    bounds = _Bounds(plant, settings)
    x_now, V_in = stepper.x, stepper.voltage
    step, advance, a_start = controller.step, stepper.advance, stepper.start_acceleration
    Q, W = states[..., :nq], states[..., nq : nq + nv]  # (the rows' q and v as views)
    ideal = chain is None and q_noise is None
    # without a chain: the applied voltage is the command; given to the controllers that ask
    told = None
    if chain is None and getattr(controller, "applied_under_ideal_drive", False):
        told = getattr(controller, "applied", None)
    limits = chain is not None and chain.limits_current
    k = 0  # after the loop: the last row the controller was called at
    with np.errstate(over="ignore", invalid="ignore"):  # a diverging run is caught below
        for k in range(N + 1):
            t = k * Ts
            states[k] = x_now
            if ideal:
                V = step(t, Q[k], W[k])
                voltages[k] = V
            elif chain is not None:
                V = chain.control(k, t, Q[k], W[k], states[k], step, voltages[k])
            else:
                np.add(Q[k], q_noise[k], out=q_meas[k])
                V = step(t, q_meas[k], W[k])
                voltages[k] = V
            if told is not None:
                told(voltages[k].copy())
            for dst, src in copies:
                dst[k] = src
            if k == N or k - checked >= check_every:
                bad = bounds.first_bad_rows(flat_states, flat_voltages, checked, k)
                for b in () if bad is None else np.flatnonzero((bad >= 0) & active):
                    status[b], last[b], active[b] = "diverged", bad[b], False
                    try:
                        row_b = flat_states[bad[b], b]
                        _check_bounds(bad[b] * Ts, row_b, flat_voltages[bad[b], b], plant, settings)
                    except SimulationDiverged as exc:
                        message[b] = str(exc)
                if not active.any():
                    break
                checked = k
            if k == N:
                break
            if limits:
                chain.advance(stepper, t, m, h, voltages[k])
            else:
                V_in[...] = voltages[k] if chain is not None else V
                advance(t, m)
            accelerations[k] = a_start
            if progress is not None and k % every == 0:
                progress(k / N)
    if progress is not None:
        progress(1.0)
    if replayed:  # from the q, v the controller was given at rows 0..k
        rows = k + 1
        q_in = Q if q_meas is None else q_meas
        v_in = W if chain is None or chain.dq_est is None else chain.dq_est
        for name, values in controller.replay_signals(q_in[:rows], v_in[:rows]).items():
            if name in replayed:
                ctrl_log[name][:rows] = values
    logs = {"states": states, "voltages": voltages, "accelerations": accelerations}
    logs.update({f"ctrl.{n}": a for n, a in ctrl_log.items()})
    logs.update({f"scal.{n}": a[..., 0] for n, a in scal_log.items()})
    if q_meas is not None:
        logs["q_meas"] = q_meas
    if chain is not None:
        if chain.logs_command:
            logs["v_cmd"] = chain.v_cmd
        if chain.dq_est is not None:
            logs["dq_est"] = chain.dq_est
        if chain.i_meas is not None:
            logs["i_meas"] = chain.i_meas
    encoder = chain is not None and chain.encoder is not None
    if batched:  # each log run by run: a run's rows are then one block (copied out below)
        # (dropping every other reference first: each original log is freed once copied)
        del states, voltages, accelerations, ctrl_log, scal_log, q_meas, copies, Q, W
        del flat_states, flat_voltages
        chain = None
        for name in list(logs):
            logs[name] = _runs_first(logs[name])
    for b in range(B) if yield_order is None else (int(i) for i in yield_order):
        r = runs[b]
        sl = slice(0, int(last[b]) + 1)
        run_logs = {
            name: (a[b, sl].copy() if batched else a[sl])
            for name, a in logs.items()
            if name != "q_meas" or encoder or _noisy(r)  # as the run alone: measured apart
        }
        yield _result(
            r,
            times[sl],
            q_des[sl],
            dq_des[sl],
            run_logs,
            controller,
            settings,
            sensors,
            status[b],
            message[b],
        )


def _log(N: int, bs: tuple[int, ...], width: int) -> np.ndarray:
    """A log of N + 1 rows (N + 1, *bs, width) of zeros (rows written as the run goes)."""
    return np.zeros((N + 1, *bs, width))


def _runs_first(a: np.ndarray, chunk: int = 64) -> np.ndarray:
    """A batch's log (N + 1, B, ...) copied run by run, (B, N + 1, ...), in blocks of ``chunk``
    rows (so that each run's rows are read from memory in order, not one page per row)."""
    out = np.empty((a.shape[1], a.shape[0], *a.shape[2:]))
    for r0 in range(0, a.shape[0], chunk):
        out[:, r0 : r0 + chunk] = a[r0 : r0 + chunk].swapaxes(0, 1)
    return out


def _run_row(a: np.ndarray, b: int, batched: bool) -> np.ndarray:
    return a[b] if batched else a


def _drives(runs) -> list | None:
    """The runs' drives built for their motors, or None (every run ideal)."""
    specs = [r.drive for r in runs]
    if all(d is None for d in specs):
        return None
    if any(d is None for d in specs):
        raise ConfigError("runs of a batch must all have a drive, or none")
    return [d.build(r.plant.motors) for d, r in zip(specs, runs, strict=True)]


def _noisy(run) -> bool:
    """Whether the run has noise on its measured angles."""
    return run.noise is not None and run.noise.q_std > 0


def _noise(runs, N: int, nq: int, batched: bool) -> np.ndarray | None:
    """Each run's seeded noise on the measured angles, (N + 1, *bs, nq), or None (none has any)."""
    if not any(_noisy(r) for r in runs):
        return None
    out = np.zeros((N + 1, len(runs), nq))
    for b, r in enumerate(runs):
        if _noisy(r):
            rng = np.random.default_rng(r.noise.seed)
            out[:, b] = rng.normal(0.0, r.noise.q_std, size=(N + 1, nq))
    return out if batched else out[:, 0]


def _result(run, times, q_des, dq_des, logs, controller, settings, sensors, status, message):
    """One run's :class:`Result` from its slices of the logs (rows up to its last one)."""
    plant = run.plant
    nq, nv = plant.nq, plant.nv
    S, Vs, acc = logs["states"], logs["voltages"], logs["accelerations"]
    vs = S[:, nq : nq + nv]
    # joint angles, one per velocity dimension (continuous joints: not the configuration)
    qs, q_des = plant.joint_angles(S[:, :nq]), plant.joint_angles(q_des)
    # the last row was not stepped from (end of run, or the row that left the bounds)
    acc[-1] = plant.acceleration(times[-1], S[-1], Vs[-1])
    n = np.array(plant.motors.n)
    comp = sum(logs[f"ctrl.{c}"] for c in controller.compensation_signals)
    derived = plant.derived_signals(times, S, Vs, acc, comp)
    signals = {
        "q_des": q_des,
        "q": qs,
        "dq_des": dq_des,
        "dq": vs,
        "thm_des": q_des * n,
        "thm": qs * n,
    }
    signals.update({name: logs[f"ctrl.{name}"] for name in controller.signal_names})
    signals["current"] = derived["current"]
    if "v_cmd" in logs:
        signals["v_cmd"] = logs["v_cmd"]
    signals["voltage"] = Vs
    for name in ("tau_ext", "tau_load", "dist_motor"):
        signals[name] = derived[name]
    # mechanics with states of their own (elastic joints: the rotor; LuGre: the bristles)
    for name in ("thm", "q_motor", "dq_motor", "tau_spring", "z_bristle"):
        if name in derived:
            signals[name] = derived[name]
    if "q_meas" in logs:
        signals["q_meas"] = logs["q_meas"]
    if "dq_est" in logs:
        signals["dq_est"] = logs["dq_est"]
    if "i_meas" in logs:
        signals["i_meas"] = logs["i_meas"]
    signals.update({name: logs[f"scal.{name}"] for name in controller.scalar_signal_names})
    noise = run.noise
    run_config = {
        "settings": {"duration_s": settings.duration, "Ts_s": settings.Ts, "h_s": settings.h},
        "controller": run.controller.describe(),
        "electrical_model": plant.electrical,
        "measurement_noise": None
        if noise is None
        else {"q_std_rad": noise.q_std, "seed": noise.seed},
    }
    if run.drive is not None:
        run_config["drive"] = run.drive.describe()
    if sensors is not None:
        run_config["sensors"] = sensors.describe()
    run_config.update(run.config or {})
    return Result(
        times,
        signals,
        tuple(plant.joint_names),
        config=run_config,
        status=status,
        message=message,
    )


class _Chain:
    """Drive and sensing around the controller, for :func:`simulate` (inactive when both ideal);
    arrays of shape (*bs, nv): bs = () for one run, (B,) for a batch."""

    def __init__(
        self, runs, plant, settings, drive, sensors, controller, V0, q_noise, N, bs
    ) -> None:
        nv, nq = plant.nv, plant.nq
        self.nq, self.nv, self.electrical = nq, nv, plant.electrical
        self.drive = drive
        self.limits_current = drive is not None and drive.i_max is not None
        # the speed the back-EMF follows, as in the plant's electrics: the rotor's w_m with
        # elastic joints, else the joint speed (the same layout for every run of a batch)
        self.emf_speed = _emf_speed_index(plant)
        s = sensors if sensors is not None else SensorSpec()
        self.encoder = None
        if s.counts_per_rev is not None:
            if nq != nv:
                raise ConfigError(
                    f"SensorSpec.counts_per_rev needs revolute/prismatic joints (nq == nv), "
                    f"the plant has nq={nq}, nv={nv}"
                )
            gears = np.stack([np.array(r.plant.motors.n, dtype=float) for r in runs])
            gears = gears if bs else gears[0]
            self.encoder = Encoder(s.counts_per_rev, gears, s.encoder_side)
        self.filter = None
        if s.velocity_cutoff_hz is not None:
            self.filter = VelocityFilter(s.velocity_cutoff_hz, settings.Ts, (*bs, nv))
        elif s.velocity_observer_bandwidth is not None:
            self.filter = TrackingObserver(s.velocity_observer_bandwidth, settings.Ts, (*bs, nv))
        self.delay = None if s.delay_periods == 0 else CommandDelay(s.delay_periods, V0)
        self.active = self.drive is not None or sensors is not None
        self.logs_command = self.drive is not None or self.delay is not None
        self.q_noise = q_noise
        measured = self.encoder is not None or q_noise is not None
        self.q_meas = _log(N, bs, nv) if measured else None
        self.dq_est = None if self.filter is None else _log(N, bs, nv)
        self.v_cmd = _log(N, bs, nv)
        self.hook = getattr(controller, "applied", None) if self.active else None
        self.hook_takes_command = (
            self.hook is not None and "command" in inspect.signature(self.hook).parameters
        )
        self.command = np.zeros((*bs, nv))  # the (delayed) command the drive acts on [V]
        self._current_sensor(runs, plant, settings, s, controller, N, bs)

    def _current_sensor(self, runs, plant, settings, s, controller, N, bs) -> None:
        """The current sensor (``i_meas`` [A], the hook ``measured_current``), or refuse a
        controller that needs measured currents without one."""
        self.current_sensor = self.i_meas = self.current_hook = None
        if not s.current_sensor:
            if getattr(controller, "needs_measured_current", False):
                raise ConfigError(
                    f"{type(controller).__name__} needs measured motor currents: switch the "
                    "current sensor on ([sensors] current_sensor = true, --set "
                    "sensors.current_sensor=true, SensorSpec(current_sensor=True))"
                )
            return
        if self.nq != self.nv:
            raise ConfigError(
                f"SensorSpec.current_sensor needs revolute/prismatic joints (nq == nv), "
                f"the plant has nq={self.nq}, nv={self.nv}"
            )
        motors = [r.plant.motors for r in runs]
        R, L, kbn = (
            np.stack([np.array(f(m), dtype=float) for m in motors])
            for f in (lambda m: m.R, lambda m: m.L, lambda m: m.K_b * m.n)
        )
        noise = None
        if s.current_noise_std > 0.0:
            noise = np.zeros((N + 1, len(runs), self.nv))
            for b, r in enumerate(runs):
                seed = 0 if r.noise is None else r.noise.seed
                rng = np.random.default_rng((seed, CURRENT_NOISE_STREAM))
                noise[:, b] = rng.normal(0.0, s.current_noise_std, size=(N + 1, self.nv))
            noise = noise if bs else noise[:, 0]
        if not bs:
            R, L, kbn = R[0], L[0], kbn[0]
        Ts = settings.Ts
        self.current_sensor = CurrentSensor(R, L, kbn, Ts, noise, s.current_resolution)
        # where the back-EMF's angle lies: the rotor's with elastic joints, else q
        rotor = getattr(plant, "rotor", None)
        where = np.arange(self.nq)
        if rotor is not None:
            where = np.asarray(rotor(np.arange(plant.nx, dtype=float))[0]).astype(int)
        contiguous = where.shape == (self.nv,) and np.all(np.diff(where) == 1)
        self.emf_angle = slice(int(where[0]), int(where[0]) + self.nv) if contiguous else where
        self.i_meas = _log(N, bs, self.nv)  # row 0: zeros (no period has ended)
        self.v_period = np.zeros((*bs, self.nv))  # mean applied voltage of the period [V]
        self.current_hook = getattr(controller, "measured_current", None)

    def _current(self, x: np.ndarray) -> np.ndarray | None:
        return x[..., self.nq + self.nv : self.nq + 2 * self.nv] if self.electrical else None

    def _speed(self, x: np.ndarray) -> np.ndarray:
        """The speed [rad/s, joint side] the motors' back-EMF follows, in state(s) ``x``."""
        return x[..., self.emf_speed]

    def control(self, k, t, q, v, x, step, out) -> np.ndarray:
        """Measure, call the controller, delay, drive: the applied voltage [V] into ``out``."""
        if self.current_sensor is not None:
            i_meas, angle = self.i_meas[k], x[..., self.emf_angle]
            if k == 0:
                self.current_sensor.start(angle, self._current(x))
            else:
                self.current_sensor.measure(k, angle, self._current(x), self.v_period, i_meas)
            if self.current_hook is not None:
                self.current_hook(i_meas.copy())
        if self.q_meas is not None:
            qm = self.q_meas[k]
            if self.encoder is not None:
                self.encoder.measure(q, qm)
            else:
                qm[...] = q
            if self.q_noise is not None:
                qm += self.q_noise[k]
        else:
            qm = q
        if self.filter is not None:
            vm = self.dq_est[k]
            vm[...] = self.filter.update(qm)
        else:
            vm = v
        V = step(t, qm, vm)
        self.v_cmd[k] = V
        self.command[...] = V if self.delay is None else self.delay.push(V)
        if self.drive is None:
            out[...] = self.command
        else:
            out[...] = self.drive.apply(self.command, self._speed(x), self._current(x))
        if self.current_sensor is not None:
            self.v_period[...] = out  # held over the period (without a current limit)
        if self.hook is not None:
            if self.hook_takes_command:  # and the (delayed) command the drive acted on
                self.hook(out.copy(), self.command.copy())
            else:
                self.hook(out.copy())
        return out

    def advance(self, stepper, t, m, h, first) -> None:
        """One control period as m sub-steps of h, the current limiter acting at each start
        (``first``: the applied voltage at the control instant)."""
        x, V_in = stepper.x, stepper.voltage
        V_in[...] = first
        stepper.advance(t, 1)
        a0 = stepper.start_acceleration.copy()
        total = None if self.current_sensor is None else np.array(first, dtype=float)
        for s in range(1, m):
            V_in[...] = self.drive.apply(self.command, self._speed(x), self._current(x))
            if total is not None:
                total += V_in
            stepper.advance(t + s * h, 1)
        stepper.start_acceleration[...] = a0
        if total is not None:  # the period's mean of the sub-steps' voltages [V]
            np.divide(total, m, out=self.v_period)


def _emf_speed_index(plant) -> slice | np.ndarray:
    """Where in the state the speed the back-EMF follows lies: the plant's rotor speed
    (``plant.rotor(x)[1]``: w_m = omega_m / n with elastic joints, v for rigid gears), else v."""
    nq, nv = plant.nq, plant.nv
    rotor = getattr(plant, "rotor", None)
    if rotor is None:
        return slice(nq, nq + nv)
    where = np.asarray(rotor(np.arange(plant.nx, dtype=float))[1]).astype(int)
    if where.shape == (nv,) and np.all(np.diff(where) == 1):
        return slice(int(where[0]), int(where[0]) + nv)
    return where


class _Bounds:
    """The bounds check of a block of logged rows: :func:`_first_bad_rows`, after one quick test
    of the whole block (every state entry finite, within its bound where it has one)."""

    def __init__(self, plant, s: SimulationSettings) -> None:
        nq, nv = plant.nq, plant.nv
        big = np.finfo(float).max  # "finite" for the entries without a bound
        bound = np.full(plant.nx, big)
        bound[nq : nq + nv] = min(s.max_speed, big)
        if plant.electrical:
            bound[nq + nv : nq + 2 * nv] = min(s.max_current, big)
        self.state_bound, self.voltage_bound = bound, min(s.max_voltage, big)
        self.plant, self.settings = plant, s

    def first_bad_rows(self, states, voltages, k0: int, k1: int) -> np.ndarray | None:
        """As :func:`_first_bad_rows` (per run the first bad row in [k0, k1], or -1), or None
        when no row of the block is out of bounds."""
        S, V = states[k0 : k1 + 1], voltages[k0 : k1 + 1]
        # max |x| is NaN (so fails <=) if any entry is NaN, and inf fails a finite bound
        if (np.abs(S).max(axis=0) <= self.state_bound).all() and (
            np.abs(V).max() <= self.voltage_bound
        ):
            return None
        return _first_bad_rows(states, voltages, k0, k1, self.plant, self.settings)


def _first_bad_rows(states, voltages, k0, k1, plant, s) -> np.ndarray:
    """Per run (states (N + 1, B, nx)), the first row in [k0, k1] whose state or voltage is out
    of bounds (as :func:`_check_bounds`), or -1."""
    nq, nv = plant.nq, plant.nv
    S, V = states[k0 : k1 + 1], voltages[k0 : k1 + 1]
    bad = ~np.isfinite(S).all(axis=-1) | ~np.isfinite(V).all(axis=-1)
    bad |= (np.abs(S[..., nq : nq + nv]) > s.max_speed).any(axis=-1)
    bad |= (np.abs(V) > s.max_voltage).any(axis=-1)
    if plant.electrical:
        bad |= (np.abs(S[..., nq + nv : nq + 2 * nv]) > s.max_current).any(axis=-1)
    first = np.argmax(bad, axis=0)  # (B,): first True per run (0 if none)
    return np.where(bad.any(axis=0), k0 + first, -1)


def _check_bounds(
    t: float, x: np.ndarray, V: np.ndarray, plant: PlantBackend, s: SimulationSettings
) -> None:
    nq, nv, names = plant.nq, plant.nv, plant.joint_names
    v = x[nq : nq + nv]
    i = x[nq + nv : nq + 2 * nv] if plant.electrical else None
    if not (math.isfinite(float(x.sum())) and math.isfinite(float(V.sum()))):
        bad = [names[j] for j in range(nv) if not np.isfinite(v[j])]
        raise SimulationDiverged(f"non-finite state or voltage at t={t:.4f} s (joints {bad})")
    checks = [(v, s.max_speed, "joint '{}' speed", "rad/s", "max_speed")]
    checks.append((V, s.max_voltage, "motor of joint '{}' voltage", "V", "max_voltage"))
    if i is not None:
        checks.append((i, s.max_current, "motor of joint '{}' current", "A", "max_current"))
    for values, bound, what, unit, field in checks:
        big = np.flatnonzero(np.abs(values) > bound)
        if big.size:
            j = int(big[0])
            raise SimulationDiverged(
                f"{what.format(names[j])} {values[j]:.3g} {unit} exceeds "
                f"{field}={bound} {unit} at t={t:.4f} s"
            )
