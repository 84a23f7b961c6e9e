"""Controllers: one small interface, the paper's PD + FFC + computed-torque law, and NOTC.

A controller is called once per control period with the measured joint state and returns the
motor voltages [V], held constant (zero-order hold) until the next call. It reports named
signals (per joint arrays, SI) in ``self.signals`` for the result log.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import numpy as np

from notc_pin.control.base import Controller, require_same
from notc_pin.control.baselines import clipped_joints
from notc_pin.control.network import TwoLayerPerceptron
from notc_pin.control.registry import register_alias
from notc_pin.errors import ConfigError, check_nonnegative, check_positive
from notc_pin.models import Reference

NOTC_SIGNALS = ("q", "dq", "q_des", "dq_des", "ddq_des")


def parse_inputs(inputs: str) -> tuple[str, ...]:
    """NOTC input spec "q" / "q,v" / any comma list of :data:`NOTC_SIGNALS` -> names."""
    if not isinstance(inputs, str) or not inputs.strip():
        raise ConfigError(f"NOTC inputs must be a comma list of {NOTC_SIGNALS}, got {inputs!r}")
    names = tuple(x.strip() for x in inputs.split(","))
    names = tuple("dq" if x == "v" else x for x in names)  # "q,v" is the old spelling
    bad = [x for x in names if x not in NOTC_SIGNALS]
    if bad or len(set(names)) != len(names):
        raise ConfigError(
            f"NOTC inputs {inputs!r}: each of {list(NOTC_SIGNALS)} at most once (got {bad or names})"
        )
    return names


def input_size(names: Sequence[str], nq: int, nv: int) -> int:
    """Length of the NOTC input vector: positions have nq entries, rates nv."""
    return sum(nq if x in ("q", "q_des") else nv for x in names)


class NOTC(Controller):
    """Neural Online Torque Compensator wrapped around a base controller (paper section II).

    V = V_base + V_nn, V_nn = network(input) [V] added at the PD summing node. After each forward
    pass the network is trained once by eqs. (1)-(4) with the base controller's ``teaching``
    signal (the PD output, feedback-error learning).

    Args:
        base: the controller being compensated.
        network: the perceptron; n_in must match the input, n_out the joints. Its input_offset
            and input_scale normalise the input.
        teaching: name of the base signal used as error e(k) [V].
        inputs: comma list of "q" (measured joint configuration, the paper), "dq" (measured
            joint velocity), "q_des", "dq_des", "ddq_des" (reference); "q,v" = "q,dq".
        reference: the desired motion, needed for the "*_des" inputs.
        nq: configuration size (default nv; differs for continuous joints).
        leakage: sigma >= 0 of the sigma-modification [-]: each update also does
            theta <- theta - alpha sigma theta (alpha the learning rate); 0: off.
        dead_zone: e0 >= 0 [V]: a joint with |e_j| <= e0 gives no teaching signal; 0: off.
        output_limit: [V] or None: V_nn_j = clip(y_j, -limit, limit); while |y_j| > limit, a
            teaching signal pushing y_j further out (sign(e_j) == sign(y_j)) is dropped.
        freeze_when_saturated: see below (acts only when the loop reports the applied voltage).
        clip_tolerance: [V], of :func:`~notc_pin.control.baselines.clipped_joints`.

    Under saturation (:meth:`applied`, called by the loop with a drive): a joint whose command
    the drive clipped gives no teaching signal that period (e_j = 0; the update is redone from
    the weights before it), and with every joint clipped the weights do not change at all (no
    leakage either). The teaching signal is the PD output, i.e. the tracking error; while the
    drive clips, that error comes from the missing voltage, not from a wrong compensation, and
    learning from it winds the network's output up as it would an integrator.
    """

    scalar_signal_names = ("nn_weight_norm",)

    def __init__(
        self,
        base: Controller,
        network: TwoLayerPerceptron,
        teaching: str = "v_pd",
        inputs: str = "q",
        reference: Reference | None = None,
        nq: int | None = None,
        leakage: float = 0.0,
        dead_zone: float = 0.0,
        output_limit: float | None = None,
        freeze_when_saturated: bool = True,
        clip_tolerance: float = 1e-12,
    ) -> None:
        super().__init__()
        self.leakage = check_nonnegative("NOTC.leakage (sigma) [-]", leakage)
        self.dead_zone = check_nonnegative("NOTC.dead_zone [V]", dead_zone)
        self.output_limit = (
            None if output_limit is None else check_positive("NOTC.output_limit [V]", output_limit)
        )
        if not isinstance(freeze_when_saturated, bool):
            raise ConfigError(
                f"NOTC.freeze_when_saturated must be true or false, got {freeze_when_saturated!r}"
            )
        self.freeze_when_saturated = freeze_when_saturated
        self.clip_tolerance = check_nonnegative("NOTC.clip_tolerance [V]", clip_tolerance)
        self.base = base
        self.nv = base.nv
        self.nq = self.nv if nq is None else int(nq)
        if teaching not in base.signal_names:
            raise ConfigError(
                f"NOTC teaching signal '{teaching}' is not a signal of {type(base).__name__} "
                f"(has {list(base.signal_names)})"
            )
        self.input_names = parse_inputs(inputs)
        if reference is None:
            reference = getattr(base, "reference", None)
        if any(x.endswith("_des") for x in self.input_names) and reference is None:
            raise ConfigError(f"NOTC inputs {inputs!r} use the reference; pass reference=")
        self.reference = reference
        n_in = input_size(self.input_names, self.nq, self.nv)
        if network.sizes[0] != n_in or network.sizes[2] != self.nv:
            raise ConfigError(
                f"NOTC network sizes {network.sizes} do not fit: need {n_in} inputs "
                f"(inputs={inputs!r}) and {self.nv} outputs"
            )
        self.network = network
        self.teaching = teaching
        self.inputs = inputs
        self.signal_names = (*base.signal_names, "v_nn")
        self.compensation_signals = (*base.compensation_signals, "v_nn")
        self._plain = self.leakage == 0.0 and self.dead_zone == 0.0 and output_limit is None
        self._batch_buffers()

    def _batch_buffers(self) -> None:
        """Allocate the per-run buffers and signals for :attr:`batch_shape`."""
        shape = (*self.batch_shape, self.nv)
        self._x = np.zeros((*self.batch_shape, self.network.sizes[0]))
        self._theta_before = np.zeros_like(self.network._theta)  # weights before this update
        self._e = np.zeros(shape)  # teaching signal used this period [V]
        self._command = np.zeros(shape)  # this period's output [V]
        self.saturated = np.zeros(shape, dtype=bool)  # last period clipped by the drive
        self._init_signals()
        self.signals.update(self.base.signals)  # share the base's arrays: no copy per step
        self._v_nn, self._norm = self.signals["v_nn"], self.signals["nn_weight_norm"]

    @classmethod
    def stack(cls, controllers):
        """The runs' NOTCs as one (see :meth:`Controller.stack`): stacked base controllers and
        networks (per-run gains, seeds, learning rates); the same inputs, teaching signal and
        robustifications."""
        first = controllers[0]
        require_same(controllers, "the controller type", type)
        names = ("teaching", "input_names", "nq", "leakage", "dead_zone", "output_limit")
        names += ("freeze_when_saturated", "clip_tolerance")
        for name in names:
            require_same(controllers, f"NOTC.{name}", lambda c, n=name: getattr(c, n))
        base = type(first.base).stack([c.base for c in controllers])
        new = copy.copy(first)
        new.batch = len(controllers)
        new.base = base
        new.network = type(first.network).stack([c.network for c in controllers])
        new._batch_buffers()
        return new

    def prepare(self, times) -> None:
        self.base.prepare(times)

    def reset(self) -> None:
        self.base.reset()
        self.network.reset()
        self._theta_before = self.network._theta.copy()  # reset() made a new vector
        self._e[:] = 0.0
        self._command[:] = 0.0
        self.saturated[:] = False
        self.signals["v_nn"][...] = 0.0
        self.signals["nn_weight_norm"][..., 0] = self.network.weight_norm()

    def get_state(self) -> np.ndarray:
        """The base controller's state, then the network's weights and biases (the bookkeeping
        of :meth:`applied` lives within one period and is not part of it)."""
        return np.concatenate([self.base.get_state(), self.network._theta])

    def set_state(self, state) -> None:
        k = self.base.get_state().size
        self.base.set_state(state[:k])
        self.network._theta[:] = state[k:]

    def _input(self, t, q, v) -> np.ndarray:
        if self.input_names == ("q",):
            return q
        ref = None
        if any(x.endswith("_des") for x in self.input_names):
            ref = self.reference.sample(t)
        parts = {"q": q, "dq": v}
        if ref is not None:
            parts.update(q_des=ref[0], dq_des=ref[1], ddq_des=ref[2])
        k = 0
        for name in self.input_names:
            x = parts[name]
            n = x.shape[-1]
            self._x[..., k : k + n] = x
            k += n
        return self._x

    def _learn(self, e: np.ndarray) -> None:
        """One update with teaching signal e [V]: eqs. (1)-(4), then the sigma-modification
        theta <- theta - alpha sigma theta (theta before the update)."""
        net = self.network
        if self.leakage == 0.0:
            net.train(e)
            return
        leak = (net.learning_rate * self.leakage) * net._theta
        net.train(e)
        net._theta -= leak

    def step(self, t, q, v):
        v_base = self.base.step(t, q, v)
        net = self.network
        v_nn = self._v_nn  # the network's output is written there
        y = net.forward(q if self.input_names == ("q",) else self._input(t, q, v), v_nn)
        e = self._e
        e[...] = self.base.signals[self.teaching]
        self._theta_before[...] = net._theta
        if not self._plain:
            if self.dead_zone > 0.0:
                e[np.abs(e) <= self.dead_zone] = 0.0
            if self.output_limit is not None:
                out = np.abs(y) > self.output_limit
                e[out & (np.sign(e) == np.sign(y))] = 0.0
                np.clip(v_nn, -self.output_limit, self.output_limit, out=v_nn)
        if self.leakage == 0.0:
            net.train(e)
        else:
            self._learn(e)
        if self.batch is None:
            self._norm[0] = net.weight_norm()
        else:
            self._norm[:, 0] = net.weight_norm()
        # the output is this period's command buffer (reused by the next call)
        return np.add(v_base, v_nn, self._command)

    @property
    def replayable_signals(self) -> tuple[str, ...]:
        """The base's (:meth:`IndependentJointCT.replay_signals`): its signals are this
        controller's, and the network does not change them."""
        return tuple(getattr(self.base, "replayable_signals", ()))

    def replay_signals(self, q: np.ndarray, v: np.ndarray) -> dict[str, np.ndarray]:
        """The base's signals after a run, from the q, v this controller was called with."""
        return self.base.replay_signals(q, v)

    def applied(self, voltage: np.ndarray, command: np.ndarray | None = None) -> None:
        """The drive applied ``voltage`` [V] this period for ``command`` [V] (default: this
        period's output): undo this period's learning on the clipped joints (see the class), and
        pass the base controller its share, voltage - V_nn, if it listens too."""
        cmd = self._command if command is None else np.asarray(command, dtype=float)
        V = np.asarray(voltage, dtype=float)
        sat = clipped_joints(V, cmd, self.clip_tolerance)
        self.saturated[...] = sat
        hook = getattr(self.base, "applied", None)
        if hook is not None:
            v_nn = self.signals["v_nn"]
            hook(V - v_nn, cmd - v_nn)
        if not (self.freeze_when_saturated and sat.any()):
            return
        net = self.network
        net._theta[...] = self._theta_before
        every = sat.all(axis=-1)  # per run: all its joints clipped
        if not every.all():  # the network still caches this period's forward pass
            self._e[sat] = 0.0
            self._learn(self._e)  # (runs without a clipped joint: the same update again)
            if every.any():  # a batch: these runs keep the weights before the update
                net._theta[every] = self._theta_before[every]
        self.signals["nn_weight_norm"][..., 0] = net.weight_norm()

    def describe(self) -> dict:
        net = self.network
        return {
            "type": type(self).__name__,
            "base": self.base.describe(),
            "teaching": self.teaching,
            "inputs": self.inputs,
            "sizes": list(net.sizes),
            "learning_rate": net.learning_rate,
            "seed": net.seed,
            "init_range": net.init_range,
            "input_offset": net.input_offset.tolist(),
            "input_scale": net.input_scale.tolist(),
            "leakage": self.leakage,
            "dead_zone_V": self.dead_zone,
            "output_limit_V": self.output_limit,
            "freeze_when_saturated": self.freeze_when_saturated,
        }


register_alias("notc", "ct", description="ct + NOTC (the set-up's network; the paper: input q)")
register_alias("notc-qv", "ct", {"inputs": "q,dq"}, "ct + NOTC with inputs q, dq")
register_alias("notc-noct", "pd-ffc", description="PD + FFC + NOTC, no computed-torque term")
