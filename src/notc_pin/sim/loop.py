"""Fixed-step simulation: controller at period Ts with zero-order hold, plant RK4 sub-steps of h."""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from notc_pin.control import Controller
from notc_pin.errors import ConfigError, SimulationDiverged, check_positive
from notc_pin.models import Reference
from notc_pin.sim.drive import DriveSpec
from notc_pin.sim.protocols import PlantBackend
from notc_pin.sim.results import Result
from notc_pin.sim.sensors import (
    CommandDelay,
    Encoder,
    SensorSpec,
    TrackingObserver,
    VelocityFilter,
)
from notc_pin.sim.steppers import check_steps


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
    configured, the voltage [V] applied to the motors at each control instant, right after
    ``step`` (for anti-windup or freezing an adaptation under saturation); if the method has a
    parameter ``command``, also the command [V] the drive acted on (the controller's own, d
    periods old with a delay).
    """
    nv, nq = plant.nv, plant.nq
    if controller.nv != nv:
        raise ConfigError(f"controller has {controller.nv} joints, the plant has {nv}")
    if reference.nq != plant.nq:
        raise ConfigError(f"reference has {reference.nq} joints, the plant has {plant.nq}")
    m = settings.substeps
    N = settings.control_steps
    Ts, h = settings.Ts, settings.h
    times = np.arange(N + 1) * Ts
    q_des, dq_des, _, _ = reference.sample_grid(times)
    controller.prepare(times)  # work along the whole control grid, done once

    q_start = q_des[0].copy() if q0 is None else np.asarray(q0, dtype=float)
    x = plant.make_state(q_start, np.zeros(nv))
    controller.reset()
    V0 = np.array(controller.step(0.0, x[:nq].copy(), x[nq : nq + nv].copy()))
    controller.reset()
    if drive is None:
        x = plant.initial_state(q_start, V0)
    else:  # at rest under the voltage the drive applies (i = V / R within the current limit)
        x = plant.initial_state(q_start, drive.build(plant.motors).apply(V0, np.zeros(nv), None))
    stepper = plant.stepper(h, m)
    stepper.set_state(x)

    # Logs are preallocated; the loop only copies rows. Signals that are functions of logged
    # ones (currents of the reduced model, load and disturbance torques) are computed after it.
    states = np.zeros((N + 1, plant.nx))
    voltages = np.zeros((N + 1, nv))
    accelerations = np.zeros((N + 1, nv))  # q'' at each control instant (first RK4 stage)
    ctrl_log = {name: np.zeros((N + 1, nv)) for name in controller.signal_names}
    scal_log = {name: np.zeros(N + 1) for name in controller.scalar_signal_names}
    copies = [(ctrl_log[n], controller.signals[n]) for n in controller.signal_names]
    copies += [
        (scal_log[n][:, None], controller.signals[n]) for n in controller.scalar_signal_names
    ]
    if noise is not None and noise.q_std > 0:
        rng = np.random.default_rng(noise.seed)
        q_noise = rng.normal(0.0, noise.q_std, size=(N + 1, plant.nq))
        q_meas = np.zeros((N + 1, nv))
    else:
        q_noise = q_meas = None
    chain = _Chain(plant, settings, drive, sensors, controller, V0, q_noise, N)
    if chain.active:
        q_meas = chain.q_meas
        if chain.limits_current:
            stepper = plant.stepper(h, 1)
            stepper.set_state(x)
    else:
        chain = None
    status, message, last = "ok", "", N
    every = max(1, N // 100)
    check_every = 50  # bounds are checked on blocks of logged rows, see _first_bad_row
    checked = 0
    x_now, V_in = stepper.x, stepper.voltage
    step = controller.step
    with np.errstate(over="ignore", invalid="ignore"):  # a diverging run is caught below
        for k in range(N + 1):
            t = k * Ts
            row = states[k]
            row[...] = x_now
            q, v = row[:nq], row[nq : nq + nv]
            if chain is not None:
                V = chain.control(k, t, q, v, row, step, voltages[k])
            elif q_noise is None:
                V = step(t, q, v)
                voltages[k] = V
            else:
                np.add(q, q_noise[k], out=q_meas[k])
                V = step(t, q_meas[k], v)
                voltages[k] = V
            for dst, src in copies:
                dst[k] = src
            if k == N or k - checked >= check_every:
                bad = _first_bad_row(states, voltages, checked, k, plant, settings)
                if bad is not None:
                    status, last = "diverged", bad
                    try:
                        _check_bounds(bad * Ts, states[bad], voltages[bad], plant, settings)
                    except SimulationDiverged as exc:
                        message = str(exc)
                    break
                checked = k
            if k == N:
                break
            if chain is not None and chain.limits_current:
                chain.advance(stepper, t, m, h, voltages[k])
            else:
                V_in[...] = voltages[k] if chain is not None else V
                stepper.advance(t, m)
            accelerations[k] = stepper.start_acceleration
            if progress is not None and k % every == 0:
                progress(k / N)
    if progress is not None:
        progress(1.0)
    sl = slice(0, last + 1)
    S, Vs = states[sl], voltages[sl]
    vs = S[:, nq : nq + nv]
    # joint angles, one per velocity dimension (continuous joints: not the configuration)
    qs, q_des = plant.joint_angles(S[:, :nq]), plant.joint_angles(q_des)
    # the last row was not stepped from (end of run, or the row that left the bounds)
    accelerations[last] = plant.acceleration(last * Ts, S[-1], Vs[-1])
    n = np.array(plant.motors.n)
    comp = sum(ctrl_log[c][sl] for c in controller.compensation_signals)
    derived = plant.derived_signals(times[sl], S, Vs, accelerations[sl], comp)
    signals = {
        "q_des": q_des[sl],
        "q": qs,
        "dq_des": dq_des[sl],
        "dq": vs,
        "thm_des": q_des[sl] * n,
        "thm": qs * n,
    }
    signals.update({name: arr[sl] for name, arr in ctrl_log.items()})
    signals["current"] = derived["current"]
    if chain is not None and chain.logs_command:
        signals["v_cmd"] = chain.v_cmd[sl]
    signals["voltage"] = Vs
    for name in ("tau_ext", "tau_load", "dist_motor"):
        signals[name] = derived[name]
    # mechanics with states of their own (elastic joints: the rotor; LuGre: the bristles)
    for name in ("thm", "q_motor", "dq_motor", "tau_spring", "z_bristle"):
        if name in derived:
            signals[name] = derived[name]
    if q_meas is not None:
        signals["q_meas"] = q_meas[sl]
    if chain is not None and chain.dq_est is not None:
        signals["dq_est"] = chain.dq_est[sl]
    signals.update({name: arr[sl] for name, arr in scal_log.items()})
    run_config = {
        "settings": {"duration_s": settings.duration, "Ts_s": Ts, "h_s": h},
        "controller": controller.describe(),
        "electrical_model": plant.electrical,
        "measurement_noise": None
        if noise is None
        else {"q_std_rad": noise.q_std, "seed": noise.seed},
    }
    if drive is not None:
        run_config["drive"] = drive.describe()
    if sensors is not None:
        run_config["sensors"] = sensors.describe()
    run_config.update(config or {})
    return Result(
        times[sl],
        signals,
        tuple(plant.joint_names),
        config=run_config,
        status=status,
        message=message,
    )


class _Chain:
    """Drive and sensing around the controller, for :func:`simulate` (inactive when both ideal)."""

    def __init__(self, plant, settings, drive, sensors, controller, V0, q_noise, N) -> None:
        nv, nq = plant.nv, plant.nq
        self.nq, self.nv, self.electrical = nq, nv, plant.electrical
        self.drive = None if drive is None else drive.build(plant.motors)
        self.limits_current = drive is not None and drive.limits_current
        s = sensors if sensors is not None else SensorSpec()
        self.encoder = None
        if s.counts_per_rev is not None:
            if nq != nv:
                raise ConfigError(
                    f"SensorSpec.counts_per_rev needs revolute/prismatic joints (nq == nv), "
                    f"the plant has nq={nq}, nv={nv}"
                )
            self.encoder = Encoder(s.counts_per_rev, np.array(plant.motors.n), s.encoder_side)
        self.filter = None
        if s.velocity_cutoff_hz is not None:
            self.filter = VelocityFilter(s.velocity_cutoff_hz, settings.Ts, nv)
        elif s.velocity_observer_bandwidth is not None:
            self.filter = TrackingObserver(s.velocity_observer_bandwidth, settings.Ts, nv)
        self.delay = None if s.delay_periods == 0 else CommandDelay(s.delay_periods, V0)
        self.active = self.drive is not None or sensors is not None
        self.logs_command = self.drive is not None or self.delay is not None
        self.q_noise = q_noise
        measured = self.encoder is not None or q_noise is not None
        self.q_meas = np.zeros((N + 1, nv)) if measured else None
        self.dq_est = None if self.filter is None else np.zeros((N + 1, nv))
        self.v_cmd = np.zeros((N + 1, nv))
        self.hook = getattr(controller, "applied", None)
        self.hook_takes_command = (
            self.hook is not None and "command" in inspect.signature(self.hook).parameters
        )
        self.command = np.zeros(nv)  # the (delayed) command the drive acts on [V]

    def _current(self, x: np.ndarray) -> np.ndarray | None:
        return x[self.nq + self.nv : self.nq + 2 * self.nv] if self.electrical else None

    def control(self, k, t, q, v, x, step, out) -> np.ndarray:
        """Measure, call the controller, delay, drive: the applied voltage [V] into ``out``."""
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
            out[...] = self.drive.apply(self.command, v, self._current(x))
        if self.hook is not None:
            if self.hook_takes_command:  # and the (delayed) command the drive acted on
                self.hook(out.copy(), self.command.copy())
            else:
                self.hook(out.copy())
        return out

    def advance(self, stepper, t, m, h, first) -> None:
        """One control period as m sub-steps of h, the current limiter acting at each start
        (``first``: the applied voltage at the control instant)."""
        nq, nv = self.nq, self.nv
        x, V_in = stepper.x, stepper.voltage
        V_in[...] = first
        stepper.advance(t, 1)
        a0 = stepper.start_acceleration.copy()
        for s in range(1, m):
            V_in[...] = self.drive.apply(self.command, x[nq : nq + nv], self._current(x))
            stepper.advance(t + s * h, 1)
        stepper.start_acceleration[...] = a0


def _first_bad_row(states, voltages, k0, k1, plant, s) -> int | None:
    """First row in [k0, k1] whose state or voltage is out of bounds (as :func:`_check_bounds`)."""
    nq, nv = plant.nq, plant.nv
    S, V = states[k0 : k1 + 1], voltages[k0 : k1 + 1]
    bad = ~np.isfinite(S).all(axis=1) | ~np.isfinite(V).all(axis=1)
    bad |= (np.abs(S[:, nq : nq + nv]) > s.max_speed).any(axis=1)
    bad |= (np.abs(V) > s.max_voltage).any(axis=1)
    if plant.electrical:
        bad |= (np.abs(S[:, nq + nv : nq + 2 * nv]) > s.max_current).any(axis=1)
    idx = np.flatnonzero(bad)
    return None if idx.size == 0 else k0 + int(idx[0])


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
