"""The measurement chain between the plant and the controller: an incremental encoder, a velocity
estimate, a computation delay and a motor-current sensor (docs/drive-and-sensing.md).

Order at each control instant t_k: true joint angle -> encoder quantisation -> + seeded Gaussian
noise (:class:`~notc_pin.sim.MeasurementNoise`) = q_meas; velocity estimate from q_meas; the
controller's command computed at t_k is applied from t_{k+d}. The current sensor gives the mean
motor current of the period [t_{k-1}, t_k] (+ seeded noise, then quantisation) = i_meas.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from notc_pin.errors import ConfigError, check_positive

ENCODER_SIDES = ("motor", "joint")


def _check_int(name: str, value, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise ConfigError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def _check_real(name: str, value, rule: str) -> float:
    """``value`` as a float if it is a finite number obeying ``rule`` (">= 0" or "> 0")."""
    ok = not isinstance(value, bool | str | bytes)
    try:
        x = float(value) if ok else math.nan
    except (TypeError, ValueError):
        x = math.nan
    if not math.isfinite(x) or x < 0.0 or (rule == "> 0" and x == 0.0):
        raise ConfigError(f"{name} must be a finite number {rule}, got {value!r}")
    return x


@dataclass(frozen=True)
class SensorSpec:
    """The controller's sensors; every part is off (ideal) when None / 0.

    Attributes:
        counts_per_rev: encoder counts per revolution N >= 1 (None: no quantisation).
        encoder_side: "motor": on the motor shaft, theta_m = n q is measured as
            floor(theta_m / D) D with D = 2 pi / N, so q_meas lies on the grid 2 pi / (N n);
            "joint": on the joint, q_meas = floor(q / D) D.
        velocity_cutoff_hz: cut-off f_c [Hz] > 0 of the velocity estimate (None: the controller
            gets the true joint velocity): backward difference of q_meas through a first-order
            low-pass discretised exactly for Ts, w_k = a w_{k-1} + (1 - a) (y_k - y_{k-1}) / Ts,
            a = exp(-2 pi f_c Ts).
        velocity_observer_bandwidth: bandwidth w_o [rad/s] > 0 of a tracking observer of the
            measured position (None: not used; exclusive with ``velocity_cutoff_hz``), see
            :class:`TrackingObserver`.
        delay_periods: computation delay d >= 0 [control periods]: the command computed from the
            measurement at t_k is applied from t_{k+d}; before t_d the initial command.
        current_sensor: measure the motor currents (off by default): at t_k (k >= 1) the mean
            current [A] of the period [t_{k-1}, t_k] (:func:`period_mean_current`), given to a
            controller's ``measured_current`` before its ``step`` and logged as ``i_meas``;
            zeros at t_0 (no period has ended).
        current_noise_std: standard deviation [A] >= 0 of the Gaussian noise added to the mean
            (seeded by the run's ``MeasurementNoise.seed``, a stream apart from the angles').
        current_resolution: quantisation step [A] > 0 applied after the noise,
            i_meas = round(i / step) step (nearest multiple, ties to even), or None (none).
    """

    counts_per_rev: int | None = None
    encoder_side: str = "motor"
    velocity_cutoff_hz: float | None = None
    velocity_observer_bandwidth: float | None = None
    delay_periods: int = 0
    current_sensor: bool = False
    current_noise_std: float = 0.0
    current_resolution: float | None = None

    def __post_init__(self) -> None:
        if self.counts_per_rev is not None:
            _check_int("SensorSpec.counts_per_rev", self.counts_per_rev, 1)
        if self.encoder_side not in ENCODER_SIDES:
            raise ConfigError(
                f"SensorSpec.encoder_side must be one of {ENCODER_SIDES}, got {self.encoder_side!r}"
            )
        if self.velocity_cutoff_hz is not None:
            object.__setattr__(
                self,
                "velocity_cutoff_hz",
                check_positive("SensorSpec.velocity_cutoff_hz [Hz]", self.velocity_cutoff_hz),
            )
        if self.velocity_observer_bandwidth is not None:
            object.__setattr__(
                self,
                "velocity_observer_bandwidth",
                check_positive(
                    "SensorSpec.velocity_observer_bandwidth [rad/s]",
                    self.velocity_observer_bandwidth,
                ),
            )
            if self.velocity_cutoff_hz is not None:
                raise ConfigError(
                    "SensorSpec.velocity_observer_bandwidth and velocity_cutoff_hz exclude each "
                    f"other, got {self.velocity_observer_bandwidth!r} and {self.velocity_cutoff_hz!r}"
                )
        _check_int("SensorSpec.delay_periods", self.delay_periods, 0)
        self._check_current()

    def _check_current(self) -> None:
        if not isinstance(self.current_sensor, bool):
            raise ConfigError(
                f"SensorSpec.current_sensor must be true or false, got {self.current_sensor!r}"
            )
        std = _check_real("SensorSpec.current_noise_std [A]", self.current_noise_std, ">= 0")
        object.__setattr__(self, "current_noise_std", std)
        if self.current_resolution is not None:
            step = _check_real("SensorSpec.current_resolution [A]", self.current_resolution, "> 0")
            object.__setattr__(self, "current_resolution", step)
        if not self.current_sensor and (std > 0.0 or self.current_resolution is not None):
            raise ConfigError(
                "SensorSpec.current_noise_std and current_resolution need current_sensor = true "
                "([sensors] current_sensor = true, --set sensors.current_sensor=true)"
            )

    def describe(self) -> dict:
        """The spec as a record (the current sensor's keys only when it is on)."""
        out = {
            "counts_per_rev": self.counts_per_rev,
            "encoder_side": self.encoder_side,
            "velocity_cutoff_hz": self.velocity_cutoff_hz,
            "velocity_observer_bandwidth_rad_s": self.velocity_observer_bandwidth,
            "delay_periods": self.delay_periods,
        }
        if self.current_sensor:
            out["current_sensor"] = True
            out["current_noise_std_A"] = self.current_noise_std
            out["current_resolution_A"] = self.current_resolution
        return out

    def joint_quantum(self, gear_ratios: np.ndarray) -> np.ndarray | None:
        """Grid step of q_meas [rad, joint side] per joint: 2 pi / (N n) or 2 pi / N."""
        if self.counts_per_rev is None:
            return None
        d = 2.0 * math.pi / self.counts_per_rev
        n = np.asarray(gear_ratios, dtype=float)
        return d / n if self.encoder_side == "motor" else np.full(n.shape, d)

    @property
    def has_chain(self) -> bool:
        """A velocity estimate or a delay: dynamics of their own in the sampled loop."""
        return self.estimator(1.0, 1) is not None or self.delay_periods > 0

    def estimator(self, Ts: float, nv: int):
        """The velocity estimate of ``nv`` joints at period ``Ts`` [s]
        (:class:`VelocityFilter` or :class:`TrackingObserver`), or None (true speed)."""
        if self.velocity_cutoff_hz is not None:
            return VelocityFilter(self.velocity_cutoff_hz, Ts, nv)
        if self.velocity_observer_bandwidth is not None:
            return TrackingObserver(self.velocity_observer_bandwidth, Ts, nv)
        return None

    def estimator_matrices(self, Ts: float):
        """One joint's velocity estimate as a discrete LTI system of the measured position y:
        s_{k+1} = As s_k + Bs y_k, estimate_k = Cs s_k + Ds y_k (state s = (y_{k-1}, w_{k-1})
        for the filter, (p_{k-1}, w_{k-1}) for the observer); None without an estimate."""
        est = self.estimator(Ts, 1)
        if est is None:
            return None
        if isinstance(est, VelocityFilter):
            a, g = est.a, (1.0 - est.a) / Ts
            C, D = np.array([[-g, a]]), np.array([[g]])
            A = np.vstack([[0.0, 0.0], C])
            return A, np.array([[1.0], [g]]), C, D
        al, be = est.alpha, est.beta
        g = (al + be) / Ts
        C, D = np.array([[-g, 1.0 - g * Ts]]), np.array([[g]])
        A = np.array([[1.0 - al, (1.0 - al) * Ts], [-be / Ts, 1.0 - be]])
        return A, np.array([[al], [be / Ts]]), C, D


class Encoder:
    """Incremental encoder, counts taken by rounding down (an edge is counted once passed):
    measured angle = floor(angle / D) D, D = 2 pi / N on its side (motor or joint)."""

    def __init__(self, counts_per_rev: int, gear_ratios: np.ndarray, side: str = "motor") -> None:
        self.N = _check_int("counts_per_rev", counts_per_rev, 1)
        self.D = 2.0 * math.pi / self.N
        n = np.asarray(gear_ratios, dtype=float)
        self.n = n if side == "motor" else np.ones_like(n)

    def measure(self, q: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Measured joint angles [rad] of true joint angles q [rad], into ``out``."""
        np.multiply(q, self.n, out=out)  # angle on the encoder's shaft
        np.floor(out / self.D, out=out)
        out *= self.D
        out /= self.n
        return out


class VelocityFilter:
    """Backward difference of the measured position through an exactly discretised first-order
    low-pass: w_k = a w_{k-1} + (1 - a) (y_k - y_{k-1}) / Ts, a = exp(-2 pi f_c Ts) [rad/s].

    The first call (k = 0) takes y_{-1} = y_0 and w_{-1} = 0 (the arm starts at rest)."""

    def __init__(self, cutoff_hz: float, Ts: float, nv: int) -> None:
        f = check_positive("velocity_cutoff_hz [Hz]", cutoff_hz)
        self.Ts = check_positive("Ts [s]", Ts)
        self.a = math.exp(-2.0 * math.pi * f * self.Ts)
        self.w = np.zeros(nv)
        self.y = None

    def update(self, y: np.ndarray) -> np.ndarray:
        """Estimate [rad/s] after the measured position y [rad]; returns the internal state."""
        if self.y is None:
            self.y = np.array(y, dtype=float)
        d = (y - self.y) / self.Ts
        self.w *= self.a
        self.w += (1.0 - self.a) * d
        self.y[...] = y
        return self.w

    def get_state(self, y0: np.ndarray) -> np.ndarray:
        """(y_{k-1}, w_{k-1}) [rad, rad/s]; before the first call, the start from rest at y0."""
        y = np.asarray(y0, dtype=float) if self.y is None else self.y
        return np.concatenate([y, self.w])

    def set_state(self, state: np.ndarray) -> None:
        n = self.w.size
        self.y = np.array(state[:n], dtype=float)
        self.w[...] = state[n:]


class TrackingObserver:
    """Second-order (PLL-type) tracking observer of the measured position y [rad]: predict with
    the integrator's speed w, correct with the error e_k = y_k - (p_{k-1} + Ts w_{k-1}), and give
    the PI output as the estimate v_k [rad/s]:

        p_k = p_{k-1} + Ts w_{k-1} + alpha e_k,   w_k = w_{k-1} + (beta / Ts) e_k,
        v_k = w_k + (alpha / Ts) e_k,

    alpha = 1 - r^2, beta = (1 - r)^2, r = exp(-w_o Ts): the characteristic polynomial
    z^2 - (2 - alpha - beta) z + (1 - alpha) = (z - r)^2 has the double pole r, the exact image of
    the critically damped continuous pair s = -w_o. Type 2: a ramp is tracked without error.
    The first call takes p_{-1} = y_0, w_{-1} = 0 (the arm starts at rest)."""

    def __init__(self, bandwidth: float, Ts: float, nv: int) -> None:
        wo = check_positive("velocity_observer_bandwidth [rad/s]", bandwidth)
        self.Ts = check_positive("Ts [s]", Ts)
        self.r = r = math.exp(-wo * self.Ts)
        self.alpha, self.beta = 1.0 - r * r, (1.0 - r) ** 2
        self.w = np.zeros(nv)
        self.v = np.zeros(nv)
        self.p = None

    def update(self, y: np.ndarray) -> np.ndarray:
        """Estimate v [rad/s] after the measured position y [rad]; returns the internal buffer."""
        if self.p is None:
            self.p = np.array(y, dtype=float)
        self.p += self.Ts * self.w  # prediction
        e = y - self.p
        self.p += self.alpha * e
        self.w += (self.beta / self.Ts) * e
        np.multiply(self.alpha / self.Ts, e, out=self.v)
        self.v += self.w
        return self.v

    def get_state(self, y0: np.ndarray) -> np.ndarray:
        """(p_{k-1}, w_{k-1}) [rad, rad/s]; before the first call, the start from rest at y0."""
        p = np.asarray(y0, dtype=float) if self.p is None else self.p
        return np.concatenate([p, self.w])

    def set_state(self, state: np.ndarray) -> None:
        n = self.w.size
        self.p = np.array(state[:n], dtype=float)
        self.w[...] = state[n:]


class CommandDelay:
    """A delay of d control periods: :meth:`push` returns the command pushed d calls earlier
    (the initial command for the first d calls)."""

    def __init__(self, d: int, initial: np.ndarray) -> None:
        self.d = _check_int("delay_periods", d, 0)
        initial = np.asarray(initial, dtype=float)  # (nv,), or (B, nv) for a batch of runs
        self.buf = np.repeat(initial[None], max(self.d, 1), axis=0)
        self.k = 0

    def push(self, command: np.ndarray) -> np.ndarray:
        if self.d == 0:
            return np.array(command, dtype=float)
        j = self.k % self.d
        out = self.buf[j].copy()
        self.buf[j] = command
        self.k += 1
        return out


CURRENT_NOISE_STREAM = 1
"""The current noise of a run with seed s comes from ``np.random.default_rng((s, 1))``, a stream
apart from its angle noise (``default_rng(s)``)."""


def period_mean_current(
    v_mean, d_angle, d_current, Ts: float, R, L, kbn, out: np.ndarray
) -> np.ndarray:
    """Mean motor current [A] over a control period of Ts [s], into ``out``, from the motor's
    electrical equation L i' = V - R i - K_b n w integrated over the period:

        i_mean = (V_mean - K_b n (Delta theta / Ts) - L (Delta i / Ts)) / R,

    with V_mean [V] the mean applied voltage, Delta theta [rad, joint side] the change of the angle
    whose speed w the back-EMF follows (the rotor's, theta_m / n) and Delta i [A] that of the
    current (None: reduced model, L -> 0). On the plant's RK4 sub-steps this is the RK4-weighted
    mean of the stage currents (the exact period mean up to RK4's error); ``kbn`` = K_b n [V s/rad]."""
    np.divide(d_angle, Ts, out=out)
    out *= kbn
    np.subtract(v_mean, out, out=out)
    if d_current is not None:
        out -= L * (d_current / Ts)
    out /= R
    return out


class CurrentSensor:
    """The current sensor of :class:`SensorSpec`: per control period the mean motor current
    (:func:`period_mean_current` from the plant's state at the period's two ends, with the true
    motor constants R [ohm], L [H], kbn = K_b n [V s/rad]), + the pre-drawn noise ``noise``
    [A] (rows k, or None), then quantised to ``resolution`` [A] (or None). Arrays (*bs, nv)."""

    def __init__(self, R, L, kbn, Ts: float, noise=None, resolution=None) -> None:
        self.R, self.L, self.kbn = (np.asarray(a, dtype=float) for a in (R, L, kbn))
        self.Ts = check_positive("Ts [s]", Ts)
        self.noise = noise
        self.resolution = resolution
        self.angle: np.ndarray | None = None  # at the period's start [rad]
        self.current: np.ndarray | None = None  # at the period's start [A] (full model)

    def start(self, angle: np.ndarray, current: np.ndarray | None) -> None:
        """The state at t_0: the first period starts here."""
        self.angle = np.array(angle, dtype=float)
        self.current = None if current is None else np.array(current, dtype=float)

    def measure(self, k: int, angle, current, v_mean, out: np.ndarray) -> np.ndarray:
        """i_meas [A] of the period [t_{k-1}, t_k] ending at ``angle`` [rad] and ``current`` [A]
        (None: reduced model), with the mean applied voltage ``v_mean`` [V], into ``out``."""
        di = None if current is None else current - self.current
        period_mean_current(v_mean, angle - self.angle, di, self.Ts, self.R, self.L, self.kbn, out)
        self.angle[...] = angle
        if current is not None:
            self.current[...] = current
        if self.noise is not None:
            out += self.noise[k]
        if self.resolution is not None:
            np.divide(out, self.resolution, out=out)
            np.round(out, out=out)
            out *= self.resolution
        return out
