"""NOTC-ID: a network that learns the arm's joint-side inverse dynamics online and feeds it
forward in place of the computed-torque term (the paper's future work, section IV).

V = V_pd + V_ffc + V_nn  [V], the set-up's PD and feedforward (inverse motor model, no D^/H^):
    V_nn = y(x_d),  x_d = (q_d, q_d', q_d'') normalised from the reference,
and y [V] is the network's estimate of (R^ / (K^ n)) tau_link, the link torque tau_link =
M q'' + h - tau_ext [N m, joint side] expressed as the voltage the CT term would give it (the
motor map of the CT term; the rotor inertia, friction and back-EMF stay in V_ffc).

Each control period k the network gets two steepest-descent updates of eqs. (1)-(4) (the
paper's rule, :meth:`TwoLayerPerceptron.train` with t = y + e):

1. identification, on the sample of the period just ended [t_{k-1}, t_k] (measured state):
   x_s = (q_mid, v_mean, a),  e_id = y_t - y(x_s),  rate alpha_id;
2. compensation (feedback-error learning, the paper's teaching signal): y(x_d(t_k)) is the
   output, e = V_pd [V], rate alpha.

The identification target y_t = (R^ / (K^ n)) (tau_m - n^2 J^ a - n^2 B^ v_mean) [V] uses the
torque the motors delivered over the period, tau_m = n K^ i_mean [N m], from
:class:`DeliveredTorque` (the applied voltage through the motor's electrical equation, or a
measured current). The period sample is q_mid = (q_{k-1} + q_k) / 2, v_mean = (v_{k-1} +
v_k) / 2, a = (v_k - v_{k-1}) / Ts (the period's mean acceleration, a backward difference of
the measured velocity), optionally each through the same first-order low-pass
(``accel_cutoff_hz``), so that inputs and target keep the same lag.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from notc_pin.control.base import Controller, require_same, stacked
from notc_pin.control.baselines import clipped_joints
from notc_pin.control.network import TwoLayerPerceptron
from notc_pin.control.paper_law import IndependentJointCT
from notc_pin.control.registry import BuildContext, register_controller
from notc_pin.errors import ConfigError, check_nonnegative, check_positive
from notc_pin.models import MotorBank, Reference

TORQUE_ESTIMATES = ("voltage", "current")
"""Sources of the delivered-torque estimate: the applied voltage through the controller's motor
model, or a measured motor current (:meth:`DeliveredTorque.measured_current`)."""


class DeliveredTorque:
    """Mean motor torque over the last control period, tau_m = n K^ i_mean [N m, joint side].

    ``"voltage"``: i_mean from the applied voltage V [V] (held over the period) and the motor's
    electrical equation L^ i' + R^ i = V - K_b^ n v with v the period's mean joint speed:
        reduced model (L -> 0):  i_mean = (V - K_b^ n v) / R^;
        full model:  i(t) = i_ss + (i_0 - i_ss) exp(-t R^/L^), i_ss = (V - K_b^ n v) / R^, so
            i_mean = i_ss + (i_0 - i_ss) (L^ / (R^ Ts)) (1 - exp(-Ts R^/L^)) and the next
            period starts from i(Ts) (a filter of the voltage; it starts at i_ss, at rest).
    ``"current"``: i_mean [A] is the measured mean current of the period, given by
    :meth:`measured_current` before each estimate (the loop's current sensor,
    :class:`~notc_pin.sim.SensorSpec` ``current_sensor``).

    Arrays have shape (*bs, nv); ``motors_hat`` the controller's motor estimates.
    """

    def __init__(self, motors_hat: MotorBank, source: str = "voltage", electrical: bool = False):
        if source not in TORQUE_ESTIMATES:
            raise ConfigError(f"torque_estimate must be one of {TORQUE_ESTIMATES}, got {source!r}")
        m = motors_hat
        self.source = source
        self.electrical = bool(electrical)
        self.gain = np.array(m.n * m.K_m)  # N m/A, joint side
        self.R = np.array(m.R)
        self.kbn = np.array(m.K_b * m.n)  # V s/rad, joint side
        self.tau_e = np.array(m.L / m.R)  # s
        self.i0: np.ndarray | None = None  # current at the period start [A] (full model)
        self.i_meas: np.ndarray | None = None

    @classmethod
    def stack(cls, estimators) -> DeliveredTorque:
        """The runs' estimators as one (per-run motor constants, rows (B, nv))."""
        first = estimators[0]
        require_same(estimators, "the torque estimate", lambda e: (e.source, e.electrical))
        new = copy.copy(first)
        for name in ("gain", "R", "kbn", "tau_e"):
            setattr(new, name, stacked([getattr(e, name) for e in estimators]))
        new.reset()
        return new

    def reset(self) -> None:
        self.i0 = None
        self.i_meas = None

    def measured_current(self, current: np.ndarray) -> None:
        """The mean motor current [A] over the control period that just ended."""
        self.i_meas = np.array(current, dtype=float)

    def mean_current(self, V: np.ndarray, v_mean: np.ndarray, dt: float) -> np.ndarray:
        """i_mean [A] over a period of dt [s] with voltage V [V] held, mean joint speed v_mean
        [rad/s] (see the class)."""
        if self.source == "current":
            if self.i_meas is None:
                raise ConfigError(
                    "torque_estimate='current' needs the mean motor current of each control "
                    "period: call measured_current(i) before step() (the loop does so with "
                    "SensorSpec(current_sensor=True))"
                )
            i, self.i_meas = self.i_meas, None
            return i
        i_ss = (V - self.kbn * v_mean) / self.R
        if not self.electrical:
            return i_ss
        if self.i0 is None:
            self.i0 = i_ss.copy()  # at rest under the first voltage, as the plant starts
        c = np.exp(-dt / self.tau_e)
        d = self.i0 - i_ss
        i_mean = i_ss + d * (self.tau_e / dt) * (1.0 - c)
        self.i0 = i_ss + d * c
        return i_mean

    def state(self, shape) -> np.ndarray:
        """The current at the period start [A] (zeros before the first period)."""
        return np.zeros(shape) if self.i0 is None else self.i0.copy()


class NOTCID(Controller):
    """PD + FFC + a network of the inverse dynamics trained online (module docstring).

    Args:
        base: the PD + FFC law (:class:`IndependentJointCT` without computed torque); its
            ``v_pd`` [V] is the teaching signal.
        network: n_in = nq + 2 nv inputs (q, q', q'', normalised by its input offset and scale),
            nv outputs [V]; its learning rate is alpha of the compensating update.
        motors_hat: the controller's motor estimates.
        reference: the desired motion.
        id_learning_rate: alpha_id >= 0 of the identification update (0: none).
        torque_estimate: "voltage" or "current" (:class:`DeliveredTorque`).
        electrical: the full motor model (L^) in the voltage-based estimate.
        accel_cutoff_hz: f_a [Hz] of the low-pass applied to every channel of the period sample
            (w <- c w + (1 - c) x, c = exp(-2 pi f_a Ts)), or None (the raw sample).
        freeze_when_saturated, clip_tolerance [V]: as :class:`~notc_pin.control.NOTC`; a joint
            the drive clipped gives no compensating error that period and no identification
            error for that period's sample (under a current limit the voltage within a
            period is not the one reported).

    Signals: the base's, ``v_nn`` [V], ``tau_nn`` [N m] = (K^ n / R^) V_nn, ``tau_motor_est``
    [N m] (tau_m of the last period), ``ddq_est`` [rad/s^2] (a, low-passed if so), ``id_error`` [N m]
    = (K^ n / R^) (y(x_s) - y_t), the prediction of the delivered torque minus the delivered
    torque, before the update; ``nn_weight_norm`` [-].
    """

    scalar_signal_names = ("nn_weight_norm",)
    applied_under_ideal_drive = True  # it learns from the applied voltage

    def __init__(
        self,
        base: IndependentJointCT,
        network: TwoLayerPerceptron,
        motors_hat: MotorBank,
        reference: Reference,
        id_learning_rate: float = 0.0075,
        torque_estimate: str = "voltage",
        electrical: bool = False,
        accel_cutoff_hz: float | None = None,
        freeze_when_saturated: bool = True,
        clip_tolerance: float = 1e-12,
    ) -> None:
        super().__init__()
        if base.computed_torque:
            raise ConfigError("NOTCID needs a base without computed torque (PD + FFC)")
        self.base = base
        self.nv = base.nv
        self.nq = reference.nq
        if network.sizes[0] != self.nq + 2 * self.nv or network.sizes[2] != self.nv:
            raise ConfigError(
                f"NOTCID network sizes {network.sizes} do not fit: need {self.nq + 2 * self.nv} "
                f"inputs (q, q', q'') and {self.nv} outputs"
            )
        self.network = network
        self.reference = reference
        self.id_learning_rate = check_nonnegative("NOTCID.id_learning_rate [-]", id_learning_rate)
        self.estimator = DeliveredTorque(motors_hat, torque_estimate, electrical)
        self.torque_estimate = torque_estimate
        self.accel_cutoff_hz = (
            None
            if accel_cutoff_hz is None
            else check_positive("NOTCID.accel_cutoff_hz [Hz]", accel_cutoff_hz)
        )
        if not isinstance(freeze_when_saturated, bool):
            raise ConfigError(
                f"NOTCID.freeze_when_saturated must be true or false, got {freeze_when_saturated!r}"
            )
        self.freeze_when_saturated = freeze_when_saturated
        self.clip_tolerance = check_nonnegative("NOTCID.clip_tolerance [V]", clip_tolerance)
        m = motors_hat
        self._to_volts = np.array(m.R / (m.K_m * m.n))  # V per N m (joint side)
        self._to_torque = np.array(m.K_m * m.n / m.R)  # N m per V
        self._armature = np.array(m.n**2 * m.J_m)  # kg m^2, joint side
        self._viscous = np.array(m.n**2 * m.B_m)  # N m s/rad, joint side
        self._id_ratio = self.id_learning_rate / network.learning_rate  # alpha_id / alpha
        self.signal_names = (
            *base.signal_names,
            "v_nn",
            "tau_nn",
            "tau_motor_est",
            "ddq_est",
            "id_error",
        )
        self.compensation_signals = (*base.compensation_signals, "v_nn")
        self._grid: dict[float, int] = {}
        self._batch_buffers()

    def _batch_buffers(self) -> None:
        bs, nv, nq = self.batch_shape, self.nv, self.nq
        self._x = np.zeros((*bs, nq + 2 * nv))  # network input buffer
        self._q_prev = np.zeros((*bs, nq))
        self._v_prev = np.zeros((*bs, nv))
        self._V_prev = np.zeros((*bs, nv))  # voltage applied over the last period [V]
        self._filt = np.zeros((*bs, nq + 3 * nv))  # low-passed (q_mid, v_mean, a, tau_link)
        self._sample = np.zeros((*bs, nq + 3 * nv))
        self._have_prev = False
        self._filt_started = False
        self._t_prev: float | None = None
        self._theta_before = np.zeros_like(self.network._theta)
        self._e = np.zeros((*bs, nv))
        self._command = np.zeros((*bs, nv))
        self.saturated = np.zeros((*bs, nv), dtype=bool)
        self._init_signals()
        self.signals.update(self.base.signals)

    @classmethod
    def stack(cls, controllers):
        """The runs' NOTC-IDs as one (see :meth:`Controller.stack`): stacked bases, networks
        (per-run seeds and learning rates) and identification rates; the same reference,
        torque estimate, filter and saturation options."""
        first = controllers[0]
        require_same(controllers, "the controller type", type)
        if first.batch is not None:
            raise ConfigError("NOTCID.stack takes single controllers")
        names = ("nq", "torque_estimate", "accel_cutoff_hz", "freeze_when_saturated")
        names += ("clip_tolerance",)
        for name in names:
            require_same(controllers, f"NOTCID.{name}", lambda c, n=name: getattr(c, n))
        new = copy.copy(first)
        new.batch = len(controllers)
        new.base = type(first.base).stack([c.base for c in controllers])
        new.network = type(first.network).stack([c.network for c in controllers])
        new.estimator = DeliveredTorque.stack([c.estimator for c in controllers])
        for name in ("_to_volts", "_to_torque", "_armature", "_viscous", "_id_ratio"):
            setattr(new, name, stacked([getattr(c, name) for c in controllers]))
        new.id_learning_rate = stacked([c.id_learning_rate for c in controllers])
        new._members = tuple(controllers)
        new._batch_buffers()
        return new

    def prepare(self, times) -> None:
        self.base.prepare(times)
        times = np.asarray(times, dtype=float)
        qd, vd, ad, _ = self.reference.sample_grid(times)
        self._xd = np.concatenate([qd, vd, ad], axis=-1)
        self._grid = {t: k for k, t in enumerate(times.tolist())}

    def reset(self) -> None:
        self.base.reset()
        self.network.reset()
        self.estimator.reset()
        self._theta_before = self.network._theta.copy()
        for a in (self._q_prev, self._v_prev, self._V_prev, self._filt, self._e, self._command):
            a[...] = 0.0
        self.saturated[...] = False
        self._have_prev = self._filt_started = False
        self._t_prev = None
        for name in ("v_nn", "tau_nn", "tau_motor_est", "ddq_est", "id_error"):
            self.signals[name][...] = 0.0
        self.signals["nn_weight_norm"][..., 0] = self.network.weight_norm()

    def measured_current(self, current: np.ndarray) -> None:
        """The mean motor current [A] over the control period that just ended (for
        ``torque_estimate="current"``; call it before each :meth:`step`)."""
        self.estimator.measured_current(current)

    @property
    def needs_measured_current(self) -> bool:
        """True with ``torque_estimate="current"``: the loop refuses to run it without a current
        sensor (:class:`~notc_pin.sim.SensorSpec` ``current_sensor``)."""
        return self.torque_estimate == "current"

    def get_state(self) -> np.ndarray:
        """Base state, network weights, the last period's start (q, v, V), the current
        estimate and the low-pass state."""
        shape = self._v_prev.shape
        parts = [self.base.get_state(), self.network._theta.ravel(), self._q_prev.ravel()]
        parts += [self._v_prev.ravel(), self._V_prev.ravel()]
        parts += [self.estimator.state(shape).ravel(), self._filt.ravel()]
        return np.concatenate(parts)

    def set_state(self, state) -> None:
        state = np.asarray(state, dtype=float)
        k = self.base.get_state().size
        self.base.set_state(state[:k])
        for arr in (self.network._theta, self._q_prev, self._v_prev, self._V_prev):
            arr[...] = state[k : k + arr.size].reshape(arr.shape)
            k += arr.size
        i0 = state[k : k + self._v_prev.size].reshape(self._v_prev.shape)
        self.estimator.i0 = i0.copy() if self.estimator.electrical else None
        k += self._v_prev.size
        self._filt[...] = state[k:].reshape(self._filt.shape)
        self._have_prev = self._filt_started = True

    def _desired(self, t: float) -> np.ndarray:
        k = self._grid.get(t)
        if k is not None:
            return self._xd[k]
        qd, vd, ad, _ = self.reference.sample(t)
        return np.concatenate([qd, vd, ad], axis=-1)

    def _identify(self, t: float, q: np.ndarray, v: np.ndarray) -> None:
        """Update 1 (module docstring) on the period [t_prev, t]."""
        s, nq, nv = self.signals, self.nq, self.nv
        dt = t - self._t_prev
        x = self._sample
        qm, vm, a, tl = (x[..., :nq], x[..., nq : nq + nv], x[..., nq + nv : nq + 2 * nv],
                         x[..., nq + 2 * nv :])  # fmt: skip
        np.add(self._q_prev, q, qm)
        qm *= 0.5
        np.add(self._v_prev, v, vm)
        vm *= 0.5
        np.subtract(v, self._v_prev, a)
        a /= dt
        i_mean = self.estimator.mean_current(self._V_prev, vm, dt)
        s["tau_motor_est"][...] = self.estimator.gain * i_mean
        tl[...] = s["tau_motor_est"] - self._armature * a - self._viscous * vm
        if self.accel_cutoff_hz is not None:
            f = self._filt
            if not self._filt_started:
                f[...] = x
                self._filt_started = True
            else:
                c = math.exp(-2.0 * math.pi * self.accel_cutoff_hz * dt)
                f *= c
                f += (1.0 - c) * x
            x = f
        s["ddq_est"][...] = x[..., nq + nv : nq + 2 * nv]
        net = self.network
        y = net.forward(x[..., : nq + 2 * nv])
        e = self._e
        np.multiply(self._to_volts, x[..., nq + 2 * nv :], e)  # y_t [V]
        e -= y  # e_id = y_t - y(x_s)
        s["id_error"][...] = -self._to_torque * e
        if self.freeze_when_saturated:
            e[self.saturated] = 0.0  # the sample of a clipped period
        if np.any(self._id_ratio > 0.0):  # (a run of a batch with alpha_id = 0: e = 0)
            e *= self._id_ratio
            net.train(e)

    def step(self, t, q, v):
        v_base = self.base.step(t, q, v)
        net, s = self.network, self.signals
        if self._have_prev and t > self._t_prev:
            self._identify(t, q, v)
        self._q_prev[...] = q
        self._v_prev[...] = v
        self._t_prev = t
        self._have_prev = True
        y = net.forward(self._desired(t))
        v_nn = s["v_nn"]
        v_nn[...] = y
        np.multiply(self._to_torque, v_nn, s["tau_nn"])
        self._theta_before[...] = net._theta
        self._e[...] = self.base.signals["v_pd"]
        net.train(self._e)
        s["nn_weight_norm"][..., 0] = net.weight_norm()
        V = v_base + v_nn
        self._command[...] = V
        self._V_prev[...] = V
        return V

    def applied(self, voltage: np.ndarray, command: np.ndarray | None = None) -> None:
        """The drive applied ``voltage`` [V] this period for ``command`` [V] (default: this
        period's output): the identification of the next period uses ``voltage``; the clipped
        joints give no compensating error this period (the update is redone from the weights
        before it, as in :meth:`NOTC.applied`)."""
        cmd = self._command if command is None else np.asarray(command, dtype=float)
        V = np.asarray(voltage, dtype=float)
        self._V_prev[...] = V
        sat = clipped_joints(V, cmd, self.clip_tolerance)
        self.saturated[...] = sat
        if not (self.freeze_when_saturated and sat.any()):
            return
        net = self.network
        net._theta[...] = self._theta_before
        every = sat.all(axis=-1)
        if not every.all():  # the network still caches this period's forward pass at x_d
            self._e[...] = self.base.signals["v_pd"]
            self._e[sat] = 0.0
            net.train(self._e)
            if every.any():
                net._theta[every] = self._theta_before[every]
        self.signals["nn_weight_norm"][..., 0] = net.weight_norm()

    def describe(self) -> dict:
        if self.batch is not None:
            return {
                "type": type(self).__name__,
                "batch": self.batch,
                "runs": [c.describe() for c in self._members],
            }
        net = self.network
        return {
            "type": type(self).__name__,
            "base": self.base.describe(),
            "sizes": list(net.sizes),
            "learning_rate": net.learning_rate,
            "id_learning_rate": self.id_learning_rate,
            "seed": net.seed,
            "init_range": net.init_range,
            "input_offset": net.input_offset.tolist(),
            "input_scale": net.input_scale.tolist(),
            "torque_estimate": self.torque_estimate,
            "electrical_estimate": self.estimator.electrical,
            "accel_cutoff_hz": self.accel_cutoff_hz,
            "freeze_when_saturated": self.freeze_when_saturated,
        }


def reference_normalisation(
    reference: Reference, duration: float, Ts: float, min_range: float
) -> tuple[np.ndarray, np.ndarray]:
    """Input offset and scale of (q, q', q'') from the reference over [0, duration] on the
    control grid Ts [s]: each entry x is fed as (x - c) / r, c the midpoint and r the half-range
    of its reference signal, r >= ``min_range`` (rad, rad/s, rad/s^2)."""
    t = np.arange(round(duration / Ts) + 1) * Ts
    offs, scls = [], []
    for x in reference.sample_grid(t)[:3]:
        lo, hi = x.min(axis=0), x.max(axis=0)
        offs.append(0.5 * (lo + hi))
        scls.append(1.0 / np.maximum(0.5 * (hi - lo), min_range))
    return np.concatenate(offs), np.concatenate(scls)


@dataclass(frozen=True)
class NOTCIDParams:
    """Parameters of the ``notc-id`` controller.

    Attributes:
        hidden: hidden-layer size.
        learning_rate: alpha of the compensating update (teaching signal V_pd) [-] (> 0).
        id_learning_rate: alpha_id of the identification update [-] (>= 0; 0: none).
        seed: seed of the initial W1, b1 draw.
        init_range: W1, b1 uniform in +-init_range.
        min_range: smallest half-range of the input normalisation (rad, rad/s, rad/s^2).
        torque_estimate: "voltage" (the default: applied voltage through the motor model) or
            "current" (the mean current of the loop's current sensor, which must be on:
            ``sensors.current_sensor = true``; :meth:`NOTCID.measured_current`).
        accel_cutoff_hz: low-pass of the identification sample [Hz] (> 0), or None (none).
        freeze_when_saturated: no learning from a joint the drive clipped.
    """

    hidden: int = 12
    learning_rate: float = 0.015
    id_learning_rate: float = 0.0075
    seed: int = 0
    init_range: float = 0.5
    min_range: float = 0.1
    torque_estimate: str = "voltage"
    accel_cutoff_hz: float | None = None
    freeze_when_saturated: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.hidden, bool) or not isinstance(self.hidden, int) or self.hidden < 1:
            raise ConfigError(f"hidden must be an integer >= 1, got {self.hidden!r}")
        check_positive("learning_rate [-]", self.learning_rate)
        check_nonnegative("id_learning_rate [-]", self.id_learning_rate)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise ConfigError(f"seed must be an integer, got {self.seed!r}")
        check_positive("init_range [-]", self.init_range)
        check_positive("min_range", self.min_range)
        if self.torque_estimate not in TORQUE_ESTIMATES:
            raise ConfigError(
                f"torque_estimate must be one of {TORQUE_ESTIMATES}, got {self.torque_estimate!r}"
            )
        if self.accel_cutoff_hz is not None:
            check_positive("accel_cutoff_hz [Hz]", self.accel_cutoff_hz)
        if not isinstance(self.freeze_when_saturated, bool):
            raise ConfigError(
                f"freeze_when_saturated must be true or false, got {self.freeze_when_saturated!r}"
            )


def _notc_id(ctx: BuildContext) -> Controller:
    sc, p = ctx.scenario, ctx.params
    sensors = getattr(getattr(sc, "realism", None), "sensors", None)
    if p.torque_estimate == "current" and not getattr(sensors, "current_sensor", False):
        raise ConfigError(
            "notc-id with controller.torque_estimate = 'current' needs the motor-current sensor: "
            "switch it on with [sensors] current_sensor = true (--set sensors.current_sensor=true)"
        )
    model = ctx.robot.model
    base = IndependentJointCT(
        model, ctx.model_motors, sc.kp, sc.kd, ctx.reference, sc.electrical, False
    )
    offset, scale = reference_normalisation(ctx.reference, sc.duration, sc.Ts, p.min_range)
    net = TwoLayerPerceptron(
        model.nq + 2 * model.nv,
        p.hidden,
        model.nv,
        p.learning_rate,
        seed=p.seed,
        init_range=p.init_range,
        input_offset=offset,
        input_scale=scale,
    )
    return NOTCID(
        base,
        net,
        ctx.model_motors,
        ctx.reference,
        id_learning_rate=p.id_learning_rate,
        torque_estimate=p.torque_estimate,
        electrical=sc.electrical,
        accel_cutoff_hz=p.accel_cutoff_hz,
        freeze_when_saturated=p.freeze_when_saturated,
    )


def register_entries() -> None:
    """Register ``notc-id`` (run at import, and again by the registry's first look-up)."""
    register_controller(
        "notc-id",
        params=NOTCIDParams,
        description="PD + FFC + a network of the inverse dynamics (identified online + PD teaching)",
        learning_rates=("learning_rate", "id_learning_rate"),
    )(_notc_id)


register_entries()
