"""Controllers: one small interface, the paper's PD + FFC + computed-torque law, and NOTC.

A controller is called once per control period with the measured joint state and returns the
motor voltages [V], held constant (zero-order hold) until the next call. It reports named
signals (per joint arrays, SI) in ``self.signals`` for the result log.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from .actuators import MotorBank
from .errors import ConfigError, check_vector
from .nn import TwoLayerPerceptron
from .trajectories import Reference


class Controller(ABC):
    """Interface of every controller.

    Attributes:
        nv: number of joints.
        signal_names: names of the per-joint signals in ``signals`` (each shape (nv,)).
        scalar_signal_names: names of scalar signals in ``signals`` (each shape (1,)).
        compensation_signals: voltages [V] that compensate the load torque (summed, times the
            true K_m/R, they give the compensating motor torque of the paper's Figs. 7-8).
    """

    nv: int
    signal_names: tuple[str, ...] = ()
    scalar_signal_names: tuple[str, ...] = ()
    compensation_signals: tuple[str, ...] = ()

    def __init__(self) -> None:
        self.signals: dict[str, np.ndarray] = {}

    def _init_signals(self) -> None:
        self.signals = {name: np.zeros(self.nv) for name in self.signal_names}
        self.signals.update({name: np.zeros(1) for name in self.scalar_signal_names})

    def prepare(self, times: np.ndarray) -> None:  # noqa: B027 (optional hook)
        """Optional: precompute what depends only on time along the control grid ``times`` [s]
        (e.g. the reference and feedforward terms), called once by the simulation before the run.
        ``step`` must still accept any t; the default does nothing."""

    @abstractmethod
    def reset(self) -> None:
        """Return to the initial internal state (integrators, network weights)."""

    @abstractmethod
    def step(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Motor voltages [V] for measured q [rad], v [rad/s] (joint side) at time t [s].

        The returned array may be reused by the next call; q and v must not be modified."""

    def describe(self) -> dict:
        """JSON-friendly description of the controller and its parameters."""
        return {"type": type(self).__name__}


class IndependentJointCT(Controller):
    """The paper's per-joint PD + feedforward + computed-torque disturbance rejection law.

    V = V_pd + V_ffc + V_ct (DESIGN.md s.2), all from the controller's (estimated) model:
        V_pd  = Kp e_m + Kd e_m',  e_m = n q_d - n q       (motor side, rad)
    (for continuous joints, nq != nv: e_m = n pin.difference(q, q_d), per velocity dimension)
        V_ffc = (R^ (J^ th'' + B^ th') + L^ (J^ th''' + B^ th'')) / K_m^ + K_b^ th',  th = n q_d
        V_ct  = (R^ / K_m^) (1/n) tau_ct,  tau_ct = D^(q_d) q_d'' + H^(q_d, q_d')   (RNEA)

    Args:
        model_hat: the controller's Pinocchio model (its armature is ignored; rotor inertia is in
            the feedforward).
        motors_hat: the controller's motor estimates.
        kp: PD proportional gains per joint [V/rad], on motor position.
        kd: PD derivative gains per joint [V s/rad], on motor speed.
        reference: desired joint motion.
        inductance_feedforward: include the L^ terms (False for the reduced motor model).
        computed_torque: include V_ct (False gives PD + FFC only).
        ct_inductance: also feed forward the inductance term of the computed torque,
            (L^ / K_m^) (1/n) d tau_ct/dt, with d tau_ct/dt = dtau/dq qd_dot + dtau/dv qd_ddot
            + M qd_dddot (pin.computeRNEADerivatives). Not in the paper (default False); with it
            and a matched model, CT tracking is exact up to the hold and integration error.
    """

    signal_names = ("v_pd", "v_ffc", "v_ct", "em", "dem")
    compensation_signals = ("v_ct",)

    def __init__(
        self,
        model_hat: pin.Model,
        motors_hat: MotorBank,
        kp: Sequence[float],
        kd: Sequence[float],
        reference: Reference,
        inductance_feedforward: bool = True,
        computed_torque: bool = True,
        ct_inductance: bool = False,
    ) -> None:
        super().__init__()
        motors_hat.check_size(model_hat.nv, "controller model")
        if reference.nq != model_hat.nq:
            raise ConfigError(
                f"reference has {reference.nq} joints, the controller model has {model_hat.nq}"
            )
        self.nv = model_hat.nv
        # continuous joints (nq != nv): position errors through pin.difference(q, q_d)
        self._same_size = model_hat.nq == model_hat.nv
        self.model = pin.Model(model_hat)
        self.model.armature = np.zeros(self.nv)
        self.data = self.model.createData()
        self.motors = motors_hat
        self.kp = np.array(check_vector("kp [V/rad]", kp, self.nv))
        self.kd = np.array(check_vector("kd [V s/rad]", kd, self.nv))
        if np.any(self.kp < 0) or np.any(self.kd < 0):
            raise ConfigError(f"kp and kd must be >= 0, got kp={kp!r}, kd={kd!r}")
        self.reference = reference
        self.inductance_feedforward = bool(inductance_feedforward)
        self.computed_torque = bool(computed_torque)
        self.ct_inductance = bool(ct_inductance)
        m = motors_hat
        self._ct_l_gain = m.L / m.K_m / m.n
        self._n = np.array(m.n)
        self._ct_gain = m.R / m.K_m / m.n  # volts per joint-side N m
        self._ff1 = m.R * m.B_m / m.K_m + m.K_b  # on th'
        self._ff2 = m.R * m.J_m / m.K_m  # on th''
        if self.inductance_feedforward:
            self._ff2 = self._ff2 + m.L * m.B_m / m.K_m
            self._ff3 = m.L * m.J_m / m.K_m  # on th'''
        else:
            self._ff3 = np.zeros(self.nv)
        self._out = np.zeros(self.nv)
        self._tmp = np.zeros(self.nv)
        self._grid: dict[float, int] = {}  # control instant [s] -> row of the prepared arrays
        self._init_signals()

    def reset(self) -> None:
        for arr in self.signals.values():
            arr[:] = 0.0

    def _feedforward(self, qd, vd, ad, jd) -> tuple[np.ndarray, np.ndarray]:
        """(V_ffc, V_ct) [V] along the desired motion (rows: samples)."""
        v_ffc = self._n * (self._ff1 * vd + self._ff2 * ad + self._ff3 * jd)
        if not self.computed_torque:
            return v_ffc, np.zeros_like(v_ffc)
        model, data, rnea = self.model, self.data, pin.rnea
        tau_ct = np.array([rnea(model, data, *qva) for qva in zip(qd, vd, ad, strict=True)])
        v_ct = self._ct_gain * tau_ct.reshape(v_ffc.shape)
        if self.ct_inductance:
            for k, (q_, v_, a_, j_) in enumerate(zip(qd, vd, ad, jd, strict=True)):
                dq, dv, M = pin.computeRNEADerivatives(model, data, q_, v_, a_)
                v_ct[k] += self._ct_l_gain * (dq @ v_ + dv @ a_ + M @ j_)
        return v_ffc, v_ct

    def prepare(self, times):
        """Sample the reference and V_ffc, V_ct (one RNEA per control instant) along ``times``."""
        times = np.asarray(times, dtype=float)
        qd, vd, ad, jd = self.reference.sample_grid(times)
        v_ffc, v_ct = self._feedforward(qd, vd, ad, jd)
        self._grid = {t: k for k, t in enumerate(times.tolist())}  # t [s] -> index
        self._qd, self._vd, self._v_ffc, self._v_ct = qd, vd, v_ffc, v_ct
        self._v_ff = v_ffc + v_ct

    def step(self, t, q, v):
        s = self.signals
        n = self._n
        k = self._grid.get(t)
        if k is None:  # off the prepared grid: sample the reference now
            qd, vd, ad, jd = self.reference.sample(t)
            v_ffc, v_ct = self._feedforward(qd[None], vd[None], ad[None], jd[None])
            s["v_ffc"][:] = v_ffc[0]
            s["v_ct"][:] = v_ct[0]
            v_ff = s["v_ffc"] + s["v_ct"]
        else:
            qd, vd, v_ff = self._qd[k], self._vd[k], self._v_ff[k]
            s["v_ffc"][...] = self._v_ffc[k]
            s["v_ct"][...] = self._v_ct[k]
        em, dem, v_pd, tmp, out = s["em"], s["dem"], s["v_pd"], self._tmp, self._out
        if self._same_size:
            np.subtract(qd, q, em)
        else:  # continuous joints: the error in the tangent space
            em[...] = pin.difference(self.model, q, qd)
        em *= n
        np.subtract(vd, v, dem)
        dem *= n
        np.multiply(self.kp, em, v_pd)
        np.multiply(self.kd, dem, tmp)
        v_pd += tmp
        return np.add(v_pd, v_ff, out)

    def describe(self) -> dict:
        return {
            "type": type(self).__name__,
            "kp_V_per_rad": self.kp.tolist(),
            "kd_Vs_per_rad": self.kd.tolist(),
            "inductance_feedforward": self.inductance_feedforward,
            "computed_torque": self.computed_torque,
            "ct_inductance": self.ct_inductance,
            "motors_hat": [vars(m) for m in self.motors.motors],
        }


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


def pd_gains_for_bandwidth(
    model_hat: pin.Model,
    motors_hat: MotorBank,
    q: np.ndarray,
    bandwidth: float,
    damping: float = 1.0,
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Default PD gains (Kp [V/rad], Kd [V s/rad], on motor position) that give every joint,
    seen alone with the controller's model, a second-order error response of natural frequency
    ``bandwidth`` [rad/s] and damping ratio ``damping``.

    Joint j: inertia I = M^(q)[j, j] + n^2 J_m^ (CRBA at ``q``), stiffness n^2 K_m^ Kp / R^,
    damping n^2 (K_m^ (Kd + K_b^) / R^ + B_m^) (back-EMF and rotor friction included), so
    Kp = w^2 I R^ / (n^2 K_m^) and Kd = max(0, 2 zeta w I R^ / (n^2 K_m^) - K_b^ - R^ B_m^ / K_m^).
    """
    from .errors import check_positive

    w = check_positive("bandwidth [rad/s]", bandwidth)
    z = check_positive("damping ratio", damping)
    M = pin.crba(model_hat, model_hat.createData(), np.asarray(q, dtype=float))
    m = motors_hat
    inertia = np.diag(M) + m.n**2 * m.J_m
    per = m.n**2 * m.K_m / m.R  # joint torque per volt of V_pd per (rad / n)
    kp = w**2 * inertia / per
    kd = np.maximum(0.0, 2 * z * w * inertia / per - m.K_b - m.R * m.B_m / m.K_m)
    return tuple(float(x) for x in kp), tuple(float(x) for x in kd)
