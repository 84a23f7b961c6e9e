"""Controllers: one small interface, the paper's PD + FFC + computed-torque law, and NOTC.

A controller is called once per control period with the measured joint state and returns the
motor voltages [V], held constant (zero-order hold) until the next call. It reports named
signals (per joint arrays, SI) in ``self.signals`` for the result log.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from notc_pin.control.base import Controller
from notc_pin.control.network import TwoLayerPerceptron
from notc_pin.control.registry import register_alias
from notc_pin.errors import ConfigError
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
    ) -> None:
        super().__init__()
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
        self._x = np.zeros(n_in)
        self._init_signals()
        self.signals.update(base.signals)  # share the base's arrays: no copy per step

    def prepare(self, times) -> None:
        self.base.prepare(times)

    def reset(self) -> None:
        self.base.reset()
        self.network.reset()
        self.signals["v_nn"][:] = 0.0
        self.signals["nn_weight_norm"][0] = self.network.weight_norm()

    def get_state(self) -> np.ndarray:
        """The base controller's state, then the network's weights and biases."""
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
            self._x[k : k + x.size] = x
            k += x.size
        return self._x

    def step(self, t, q, v):
        v_base = self.base.step(t, q, v)
        y = self.network.forward(self._input(t, q, v))
        self.signals["v_nn"][:] = y
        self.network.train(self.base.signals[self.teaching])
        self.signals["nn_weight_norm"][0] = self.network.weight_norm()
        return v_base + self.signals["v_nn"]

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
        }


register_alias("notc", "ct", description="ct + NOTC (the set-up's network; the paper: input q)")
register_alias("notc-qv", "ct", {"inputs": "q,dq"}, "ct + NOTC with inputs q, dq")
register_alias("notc-noct", "pd-ffc", description="PD + FFC + NOTC, no computed-torque term")
