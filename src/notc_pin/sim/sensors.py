"""The measurement chain between the plant and the controller: an incremental encoder, a velocity
estimate and a computation delay (docs/drive-and-sensing.md).

Order at each control instant t_k: true joint angle -> encoder quantisation -> + seeded Gaussian
noise (:class:`~notc_pin.sim.MeasurementNoise`) = q_meas; velocity estimate from q_meas; the
controller's command computed at t_k is applied from t_{k+d}.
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
    """

    counts_per_rev: int | None = None
    encoder_side: str = "motor"
    velocity_cutoff_hz: float | None = None
    velocity_observer_bandwidth: float | None = None
    delay_periods: int = 0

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

    def describe(self) -> dict:
        return {
            "counts_per_rev": self.counts_per_rev,
            "encoder_side": self.encoder_side,
            "velocity_cutoff_hz": self.velocity_cutoff_hz,
            "velocity_observer_bandwidth_rad_s": self.velocity_observer_bandwidth,
            "delay_periods": self.delay_periods,
        }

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
