"""Fixed-step simulation: controller at period Ts with zero-order hold, plant RK4 sub-steps of h."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .controllers import Controller
from .errors import ConfigError, SimulationDiverged, check_positive
from .plant import Plant, check_steps
from .results import Result
from .trajectories import Reference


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
    plant: Plant,
    controller: Controller,
    reference: Reference,
    settings: SimulationSettings,
    q0: np.ndarray | None = None,
    config: dict | None = None,
    progress: Callable[[float], None] | None = None,
    noise: MeasurementNoise | None = None,
) -> Result:
    """Run the closed loop and log every control instant.

    The arm starts at rest at ``q0`` (default: the reference at t = 0) with the motor currents at
    the steady value the controller asks for at t = 0. If the state leaves its bounds the run stops
    and the partial result is returned with ``status == "diverged"``.

    Args:
        progress: called with the fraction of the run done, about 100 times per run.
        noise: noise on the measured joint angles (the log keeps the true ``q``, and ``q_meas``).
    """
    nv = plant.nv
    if controller.nv != nv:
        raise ConfigError(f"controller has {controller.nv} joints, the plant has {nv}")
    if reference.nq != plant.nq:
        raise ConfigError(f"reference has {reference.nq} joints, the plant has {plant.nq}")
    m = settings.substeps
    N = settings.control_steps
    Ts, h = settings.Ts, settings.h
    times = np.arange(N + 1) * Ts
    q_des, dq_des, _, _ = reference.sample_grid(times)
    # continuous joints (nq != nv): log joint angles, pin.difference from the neutral configuration
    angle = None if plant.nq == nv else _angle_map(plant.model)

    q_start = q_des[0].copy() if q0 is None else np.asarray(q0, dtype=float)
    x = plant.make_state(q_start, np.zeros(nv))
    controller.reset()
    _, v0, _ = plant.split(x)
    V0 = np.array(controller.step(0.0, x[: plant.nq].copy(), v0.copy()))
    controller.reset()
    x = plant.make_state(q_start, np.zeros(nv), V0 / plant.motors.R)

    n = np.array(plant.motors.n)
    comp_gain = np.array(plant.motors.K_m / plant.motors.R)
    log = {
        name: np.zeros((N + 1, nv))
        for name in ("q", "dq", "current", "voltage", "tau_ext", "tau_load", "dist_motor")
    }
    ctrl_log = {name: np.zeros((N + 1, nv)) for name in controller.signal_names}
    scal_log = {name: np.zeros(N + 1) for name in controller.scalar_signal_names}
    if noise is not None and noise.q_std > 0:
        rng = np.random.default_rng(noise.seed)
        q_noise = rng.normal(0.0, noise.q_std, size=(N + 1, plant.nq))
        log["q_meas"] = np.zeros((N + 1, nv))
    else:
        q_noise = None
    status, message, last = "ok", "", N
    every = max(1, N // 100)
    for k in range(N + 1):
        t = k * Ts
        q, v, _ = plant.split(x)
        if q_noise is None:
            V = controller.step(t, q.copy(), v.copy())
        else:
            log["q_meas"][k] = q + q_noise[k]
            V = controller.step(t, log["q_meas"][k].copy(), v.copy())
        acc = plant.acceleration(t, x, V)
        log["q"][k] = q if angle is None else angle(q)
        log["dq"][k] = v
        log["current"][k] = plant.current(x, V)
        log["voltage"][k] = V
        log["tau_ext"][k] = plant.disturbance.torque(t)
        log["tau_load"][k] = plant.load_torque(t, x, acc)
        comp = sum(controller.signals[c] for c in controller.compensation_signals)
        log["dist_motor"][k] = comp_gain * comp - log["tau_load"][k] / n
        for name in controller.signal_names:
            ctrl_log[name][k] = controller.signals[name]
        for name in controller.scalar_signal_names:
            scal_log[name][k] = controller.signals[name][0]
        try:
            _check_bounds(t, x, V, plant, settings)
        except SimulationDiverged as exc:
            status, message, last = "diverged", str(exc), k
            break
        if k == N:
            break
        for s in range(m):
            x = plant.rk4_step(t + s * h, x, V, h)
        if progress is not None and k % every == 0:
            progress(k / N)
    if progress is not None:
        progress(1.0)
    sl = slice(0, last + 1)
    if angle is not None:
        q_des = np.stack([angle(row) for row in q_des])
    signals = {
        "q_des": q_des[sl],
        "q": log["q"][sl],
        "dq_des": dq_des[sl],
        "dq": log["dq"][sl],
        "thm_des": q_des[sl] * n,
        "thm": log["q"][sl] * n,
    }
    signals.update({name: arr[sl] for name, arr in ctrl_log.items()})
    signals.update({name: log[name][sl] for name in log if name not in ("q", "dq")})
    signals.update({name: arr[sl] for name, arr in scal_log.items()})
    run_config = {
        "settings": {"duration_s": settings.duration, "Ts_s": Ts, "h_s": h},
        "controller": controller.describe(),
        "electrical_model": plant.electrical,
        "measurement_noise": None
        if noise is None
        else {"q_std_rad": noise.q_std, "seed": noise.seed},
    }
    run_config.update(config or {})
    return Result(
        times[sl],
        signals,
        tuple(plant.model.names[1:]),
        config=run_config,
        status=status,
        message=message,
    )


def _angle_map(model):
    import pinocchio as pin

    q0 = pin.neutral(model)
    return lambda q: pin.difference(model, q0, q)


def _check_bounds(t: float, x: np.ndarray, V: np.ndarray, plant: Plant, s: SimulationSettings):
    q, v, i = plant.split(x)
    if not (math.isfinite(float(x.sum())) and math.isfinite(float(V.sum()))):
        bad = [plant.model.names[j + 1] for j in range(plant.nv) if not np.isfinite(v[j])]
        raise SimulationDiverged(f"non-finite state or voltage at t={t:.4f} s (joints {bad})")
    big = np.flatnonzero(np.abs(v) > s.max_speed)
    if big.size:
        j = int(big[0])
        raise SimulationDiverged(
            f"joint '{plant.model.names[j + 1]}' speed {v[j]:.3g} rad/s exceeds "
            f"max_speed={s.max_speed} rad/s at t={t:.4f} s"
        )
    big = np.flatnonzero(np.abs(V) > s.max_voltage)
    if big.size:
        j = int(big[0])
        raise SimulationDiverged(
            f"motor of joint '{plant.model.names[j + 1]}' voltage {V[j]:.3g} V exceeds "
            f"max_voltage={s.max_voltage} V at t={t:.4f} s"
        )
    if i is not None:
        big = np.flatnonzero(np.abs(i) > s.max_current)
        if big.size:
            j = int(big[0])
            raise SimulationDiverged(
                f"motor of joint '{plant.model.names[j + 1]}' current {i[j]:.3g} A exceeds "
                f"max_current={s.max_current} A at t={t:.4f} s"
            )
