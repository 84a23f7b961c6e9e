"""Controllers: one small interface, the paper's PD + FFC + computed-torque law, and NOTC.

A controller is called once per control period with the measured joint state and returns the
motor voltages [V], held constant (zero-order hold) until the next call. It reports named
signals (per joint arrays, SI) in ``self.signals`` for the result log.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from notc_pin.control.base import Controller, require_same, stacked
from notc_pin.control.registry import BuildContext, register_controller
from notc_pin.errors import ConfigError, check_vector
from notc_pin.models import MotorBank, Reference


class IndependentJointCT(Controller):
    """The paper's per-joint PD + feedforward + computed-torque disturbance rejection law.

    V = V_pd + V_ffc + V_ct (docs/reconstruction.md), all from the controller's (estimated) model:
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
        self._grid: dict[float, int] = {}  # control instant [s] -> row of the prepared arrays
        self._batch_buffers()

    def reset(self) -> None:
        for arr in self.signals.values():
            arr[...] = 0.0

    #: per-run parameters a batch may vary (:meth:`stack`); everything else must be shared
    batch_parameters: tuple[str, ...] = ("kp", "kd")

    @classmethod
    def stack(cls, controllers):
        """The runs' controllers as one (see :meth:`Controller.stack`): the same model, motors,
        reference and options; the :attr:`batch_parameters` (gains) per run."""
        first = controllers[0]
        require_same(controllers, "the controller type", type)
        if first.batch is not None:
            raise ConfigError(f"{cls.__name__}.stack takes single controllers")
        if not first._same_size:
            raise ConfigError("continuous joints (nq != nv) do not run in a batch")
        require_same(controllers, "the controller's model", lambda c: c.model)
        require_same(controllers, "the controller's motors", lambda c: c.motors.motors)
        require_same(controllers, "the reference", lambda c: reference_key(c.reference))
        for name in ("inductance_feedforward", "computed_torque", "ct_inductance"):
            require_same(controllers, f"{cls.__name__}.{name}", lambda c, n=name: getattr(c, n))
        new = copy.copy(first)
        new.batch = len(controllers)
        for name in cls.batch_parameters:
            values = [getattr(c, name) for c in controllers]
            if any(v is None for v in values):
                require_same(controllers, f"{cls.__name__}.{name}", lambda c, n=name: getattr(c, n))
            else:
                setattr(new, name, stacked(values))
        new._batch_buffers()
        return new

    def _batch_buffers(self) -> None:
        """Allocate the per-run buffers and signals for :attr:`batch_shape`.

        The per-joint signals are rows of one block (*batch_shape, signals, nv), in the order of
        :attr:`signal_names` (a subclass may add its own): where two signals the law computes
        alike are neighbours (``em`` and ``dem``; ``v_ffc`` and ``v_ct``), :meth:`step` treats
        them as one array (the same arithmetic per element, fewer NumPy calls)."""
        bs = self.batch_shape
        self._out = np.zeros((*bs, self.nv))
        self._tmp = np.zeros((*bs, self.nv))
        names = self.signal_names
        self._signal_block = np.zeros((*bs, len(names), self.nv))
        self.signals = {name: self._signal_block[..., i, :] for i, name in enumerate(names)}
        self.signals.update({name: np.zeros((*bs, 1)) for name in self.scalar_signal_names})
        self._errors = self._pair("em", "dem")  # (..., 2 nv): e_m then e_m'
        self._feedforwards = self._pair("v_ffc", "v_ct")
        self._gains = None  # (kp, kd, [kp | kd]), made by step when first needed
        self._n_pair = None  # (n, [n | n])
        self._gain_products = np.zeros((*bs, 2 * self.nv))  # [kp e_m | kd e_m']
        self._kp_em = self._gain_products[..., : self.nv]
        self._kd_dem = self._gain_products[..., self.nv :]

    def _pair(self, first: str, second: str) -> np.ndarray | None:
        """Signals ``first`` and ``second`` as one view (..., 2 nv), ``first`` then ``second``,
        when they are neighbouring rows of the signal block, else None."""
        names = self.signal_names
        if first in names and second in names and names.index(second) == names.index(first) + 1:
            i = names.index(first)
            pair = self._signal_block[..., i : i + 2, :].view()
            pair.shape = (*pair.shape[:-2], 2 * self.nv)  # a view of both rows (never a copy)
            return pair
        return None

    def _feedforward(self, qd, vd, ad, jd) -> tuple[np.ndarray, np.ndarray]:
        """(V_ffc, V_ct) [V] along the desired motion (rows: samples)."""
        v_ffc = self._n * (self._ff1 * vd + self._ff2 * ad + self._ff3 * jd)
        if not self.computed_torque:
            return v_ffc, np.zeros_like(v_ffc)
        model, data = self.model, self.data
        # one rneaInParallel over the samples: each column is the pin.rnea of that sample
        pool = getattr(self, "_rnea_pool", None)
        if pool is None:
            pool = self._rnea_pool = pin.ModelPool(model, 1)
        qd = np.asarray(qd, dtype=float).reshape(-1, model.nq)
        vd, ad = (np.asarray(a, dtype=float).reshape(-1, self.nv) for a in (vd, ad))
        tau_ct = np.empty((self.nv, len(qd)), order="F")
        pin.rneaInParallel(1, pool, qd.T, vd.T, ad.T, tau_ct)
        v_ct = self._ct_gain * tau_ct.T.reshape(v_ffc.shape)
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
        self._ffc_ct = np.concatenate([v_ffc, v_ct], axis=-1)  # rows (..., 2 nv) of both
        self._gains = self._n_pair = None  # taken again from kp, kd, n by the next step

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
            if self._feedforwards is not None:
                self._feedforwards[...] = self._ffc_ct[k]
            else:
                s["v_ffc"][...] = self._v_ffc[k]
                s["v_ct"][...] = self._v_ct[k]
        em, dem, v_pd, out = s["em"], s["dem"], s["v_pd"], self._out
        if self._same_size:
            np.subtract(qd, q, em)
        else:  # continuous joints: the error in the tangent space
            em[...] = pin.difference(self.model, q, qd)
        np.subtract(vd, v, dem)
        pairs = self._errors
        if pairs is not None:  # em *= n, dem *= n in one call
            n_pair = self._n_pair
            if n_pair is None or n_pair[0] is not n:
                n_pair = self._n_pair = (n, np.concatenate([n, n], axis=-1))
            pairs *= n_pair[1]
        else:
            em *= n
            dem *= n
        if pairs is not None:  # kp em and kd dem in one call, then their sum
            gains = self._gains
            if gains is None or gains[0] is not self.kp or gains[1] is not self.kd:
                kp, kd = np.broadcast_arrays(self.kp, self.kd)
                gains = self._gains = (self.kp, self.kd, np.concatenate([kp, kd], axis=-1))
            np.multiply(gains[2], pairs, self._gain_products)
            np.add(self._kp_em, self._kd_dem, v_pd)
        else:
            tmp = self._tmp
            np.multiply(self.kp, em, v_pd)
            np.multiply(self.kd, dem, tmp)
            v_pd += tmp
        return np.add(v_pd, v_ff, out)

    @property
    def replayable_signals(self) -> tuple[str, ...]:
        """Signals :meth:`replay_signals` gives after a run (all of this law's, which are
        functions of t, q, v alone); none for subclasses (their laws may add state) and for
        continuous joints."""
        if type(self) is IndependentJointCT and self._same_size:
            return self.signal_names
        return ()

    def replay_signals(self, q: np.ndarray, v: np.ndarray) -> dict[str, np.ndarray]:
        """The signals :meth:`step` left at the first ``len(q)`` instants of the prepared grid,
        given the q [rad], v [rad/s] it was called with there (rows (len(q), *batch_shape,
        nv)): the same operations on whole columns, so the same values to the bit."""
        rows = len(q)
        at = (slice(0, rows),) + (None,) * len(self.batch_shape)  # grid rows, per run
        n = self._n
        em = np.subtract(self._qd[at], q)
        em *= n
        dem = np.subtract(self._vd[at], v)
        dem *= n
        v_pd = self.kp * em
        v_pd += self.kd * dem
        shape = em.shape
        return {
            "v_pd": v_pd,
            "v_ffc": np.broadcast_to(self._v_ffc[at], shape),
            "v_ct": np.broadcast_to(self._v_ct[at], shape),
            "em": em,
            "dem": dem,
        }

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


@dataclass(frozen=True)
class CTParams:
    """Parameters of the ``ct`` controller.

    Attributes:
        inductance: also feed forward the computed torque's inductance term
            (L^/K_m^)(1/n) d tau_ct/dt (not in the paper; only with the full motor model).
    """

    inductance: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.inductance, bool):
            raise ConfigError(f"inductance must be true or false, got {self.inductance!r}")


@register_controller("ct", params=CTParams, description="the paper's PD + FFC + CT, no network")
def _ct(ctx: BuildContext) -> Controller:
    sc = ctx.scenario
    return IndependentJointCT(
        ctx.robot.model,
        ctx.model_motors,
        sc.kp,
        sc.kd,
        ctx.reference,
        sc.electrical,
        True,
        ct_inductance=ctx.params.inductance and sc.electrical,
    )


@register_controller("pd-ffc", description="the paper's PD + FFC, no computed torque")
def _pd_ffc(ctx: BuildContext) -> Controller:
    sc = ctx.scenario
    return IndependentJointCT(
        ctx.robot.model, ctx.model_motors, sc.kp, sc.kd, ctx.reference, sc.electrical, False
    )


def reference_key(reference: Reference):
    """What identifies a reference for sharing it in a batch: its table (``to_dict``) where it
    has one, else the object itself."""
    try:
        return (type(reference).__name__, reference.to_dict())
    except ConfigError:
        return reference
