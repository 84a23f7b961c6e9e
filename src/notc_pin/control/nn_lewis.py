"""A literature baseline: the multilayer neural-net robot controller of Lewis, Yesildirek & Liu,
"Multilayer neural-net robot controller with guaranteed tracking performance", IEEE Trans.
Neural Networks 7(2), 1996, and Lewis, Jagannathan & Yesildirek, "Neural Network Control of
Robot Manipulators and Nonlinear Systems", Taylor & Francis, 1999 (ch. 4).

    e = q_d - q,  r = e' + Lambda e                                   (filtered tracking error)
    x = [e, e', q_d, q_d', q_d'', 1]  (normalised from the reference)
    tau = W^T sigma(V^T x) + K_v r - v,  v = -K_z (||Z||_F + Z_B) r      (robustifying, optional)
    W' = F sigma r^T - F sigma' V^T x r^T - kappa F ||r|| W            (augmented backprop,
    V' = G x (sigma'^T W r)^T - kappa_v G ||r|| V                       e-modification)

sigma = logistic function with a 1 appended (the output bias), sigma' = diag(sigma (1 - sigma))
(zero row for the bias); without ``augmented`` the W update drops its second term (the simple
"backprop" tuning, W' = F sigma r^T - kappa F ||r|| W, as in the brief of this baseline). The
sigma-modification replaces kappa F ||r|| W by kappa F W (and kappa_v G ||r|| V by kappa_v G V).
With G = 0 the hidden layer stays at its seeded draw (a functional-link net, ch. 4.2 of the
book). The updates are integrated over the control period dt by forward Euler, the leak
implicitly: W <- (W + dt (F sigma r^T - ...)) / (1 + dt kappa F ||r||) (likewise V), which is
stable for any dt (forward Euler of the leak is not once kappa F dt ||r|| > 2).

For the e-modification of the simple tuning, d||W||_F^2/dt <= 2 F ||r|| ||W|| (||sigma|| - kappa
||W||), so ||W||_F never grows beyond max(||W(0)||, ||sigma||_max / kappa) = sqrt(L + 1) / kappa
(L hidden units, logistic outputs below 1); the implicit step keeps that bound exactly:
||W_new|| <= (||W|| + c ||sigma|| / kappa) / (1 + c), c = dt kappa F ||r||.

The torque becomes volts through the controller's motor model, as the CT term does:
V = R^/(K^ n) (tau + n^2 B^ q') + K_b^ n q' [V].
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.special import expit

from notc_pin.control.base import Controller, require_same, stacked
from notc_pin.control.baselines import MotorMap, clipped_joints
from notc_pin.control.design import baseline_gains
from notc_pin.control.notc_id import DeliveredTorque, reference_normalisation
from notc_pin.control.paper_law import reference_key
from notc_pin.control.registry import BuildContext, register_controller
from notc_pin.errors import ConfigError, check_nonnegative, check_positive, check_vector
from notc_pin.models import MotorBank, Reference

MODIFICATIONS = ("e", "sigma", "none")
"""Robustifications of the weight tuning: e-modification, sigma-modification, none."""


class NNLewis(Controller):
    """The Lewis-Yesildirek-Liu NN controller (module docstring), any n joints.

    Args:
        model_hat: the controller's Pinocchio model (used only for the error of continuous
            joints, pin.difference).
        motors_hat: the controller's motor estimates (the voltage map, the torque estimate).
        lam [1/s], kv [N m s/rad]: Lambda and K_v per joint.
        reference: the desired motion.
        hidden: L, hidden units.
        F [N m/rad], G [1/(N m rad)]: tuning gains (scalars; G = 0: fixed hidden layer).
        kappa: [1/(N m)] (e-modification of W) or [rad/(N m s)] (sigma-modification).
        kappa_v: [N m] (e-modification of V) or [rad N m/s] (sigma-modification).
        modification: "e", "sigma" or "none".
        augmented: the -F sigma' V^T x r^T term of the W update.
        kz [N m s/rad], z_bound [-]: the robustifying term (kz = 0: off).
        seed, init_range: V(0) uniform in +-init_range from the seed; W(0) = 0.
        input_offset, input_scale: x -> (x - offset) scale for the 2 nv + nq + 2 nv inputs.
        electrical: the full motor model in the delivered-torque estimate (``id_error``).
        freeze_when_saturated, clip_tolerance [V]: a joint the drive clipped contributes
            r_j = 0 to that period's update (all clipped: no update), as Slotine-Li.

    Signals: ``v_nn`` [V] (network torque through the motor map), ``v_fb`` [V] (K_v r - v),
    ``v_emf`` [V] (speed terms), ``em``, ``dem`` (motor side), ``r`` [rad/s], ``tau_nn``
    [N m] = W^T sigma, ``tau_motor_est`` [N m] (:class:`DeliveredTorque` of the last period,
    less the friction n^2 B^ v the map feeds forward), ``id_error`` [N m] = tau_nn of the last
    period minus ``tau_motor_est`` (= -(K_v r - v) + motor-model error: the torque the
    feedback still supplies); ``nn_weight_norm`` = ||(W, V)||_F, ``nn_output_weight_norm`` =
    ||W||_F.
    """

    signal_names = ("v_nn", "v_fb", "v_emf", "em", "dem", "r", "tau_nn", "tau_motor_est")
    signal_names += ("id_error",)
    scalar_signal_names = ("nn_weight_norm", "nn_output_weight_norm")
    applied_under_ideal_drive = True  # its id_error uses the applied voltage
    compensation_signals = ("v_nn",)

    def __init__(
        self,
        model_hat: pin.Model,
        motors_hat: MotorBank,
        lam: Sequence[float],
        kv: Sequence[float],
        reference: Reference,
        hidden: int = 10,
        F: float = 2000.0,
        G: float = 10.0,
        kappa: float = 1e-3,
        kappa_v: float = 1e-3,
        modification: str = "e",
        augmented: bool = True,
        kz: float = 0.0,
        z_bound: float = 0.0,
        seed: int = 0,
        init_range: float = 1.0,
        input_offset: Sequence[float] | None = None,
        input_scale: Sequence[float] | None = None,
        electrical: bool = False,
        freeze_when_saturated: bool = True,
        clip_tolerance: float = 1e-12,
    ) -> None:
        super().__init__()
        motors_hat.check_size(model_hat.nv, "controller model")
        if reference.nq != model_hat.nq:
            raise ConfigError(
                f"reference has {reference.nq} joints, the controller model has {model_hat.nq}"
            )
        self.nv, self.nq = nv, nq = model_hat.nv, model_hat.nq
        self.model = pin.Model(model_hat)
        self.data = self.model.createData()
        self.motors = motors_hat
        self.reference = reference
        self.lam = _gains("NNLewis.lam [1/s]", lam, nv)
        self.kv = _gains("NNLewis.kv [N m s/rad]", kv, nv)
        if isinstance(hidden, bool) or not isinstance(hidden, int | np.integer) or hidden < 1:
            raise ConfigError(f"NNLewis.hidden must be an integer >= 1, got {hidden!r}")
        self.hidden = int(hidden)
        self.F = check_positive("NNLewis.F [N m/rad]", F)
        self.G = check_nonnegative("NNLewis.G [1/(N m rad)]", G)
        self.kappa = check_nonnegative("NNLewis.kappa", kappa)
        self.kappa_v = check_nonnegative("NNLewis.kappa_v", kappa_v)
        if modification not in MODIFICATIONS:
            raise ConfigError(
                f"NNLewis.modification must be one of {MODIFICATIONS}, got {modification!r}"
            )
        self.modification = modification
        for name, val in (
            ("augmented", augmented),
            ("freeze_when_saturated", freeze_when_saturated),
        ):
            if not isinstance(val, bool):
                raise ConfigError(f"NNLewis.{name} must be true or false, got {val!r}")
        self.augmented = augmented
        self.freeze_when_saturated = freeze_when_saturated
        self.kz = check_nonnegative("NNLewis.kz [N m s/rad]", kz)
        self.z_bound = check_nonnegative("NNLewis.z_bound [-]", z_bound)
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
            raise ConfigError(f"NNLewis.seed must be an integer, got {seed!r}")
        self.seed = int(seed)
        self.init_range = check_positive("NNLewis.init_range [-]", init_range)
        self.clip_tolerance = check_nonnegative("NNLewis.clip_tolerance [V]", clip_tolerance)
        self.n_in = n_in = 4 * nv + nq
        off = np.zeros(n_in) if input_offset is None else input_offset
        scl = np.ones(n_in) if input_scale is None else input_scale
        self.input_offset = np.array(check_vector("NNLewis.input_offset", off, n_in))
        self.input_scale = np.array(check_vector("NNLewis.input_scale", scl, n_in))
        self.map = MotorMap(motors_hat)
        self.estimator = DeliveredTorque(motors_hat, "voltage", electrical)
        self._n = np.array(motors_hat.n)
        self._viscous = np.array(motors_hat.viscous)
        self._same_size = nq == nv
        self._grid: dict[float, int] = {}  # control instant [s] -> row of the prepared reference
        self._members = (self,)
        self._rows()

    # -- per-run arrays: rows (Bi, ...), Bi = 1 alone, B in a batch -----------------------------

    #: per-run parameters: scalars become (Bi, 1), vectors (Bi, nv)
    _ROW_PARAMS = ("lam", "kv", "F", "G", "kappa", "kappa_v", "kz", "z_bound", "_n", "_viscous")

    def _rows(self) -> None:
        """Allocate the per-run rows for the members (:attr:`_members`)."""
        members = self._members
        Bi, nv, L, n_in = len(members), self.nv, self.hidden, self.n_in
        for name in self._ROW_PARAMS:
            setattr(self, "_r" + name, stacked([getattr(c, name) for c in members]))
        self._tg = stacked([c.map.torque_gain for c in members])
        self._sg = stacked([c.map.speed_gain for c in members])
        self._nV = (n_in + 1) * L
        self.theta = np.zeros((Bi, self._nV + (L + 1) * nv))
        self.V = self.theta[:, : self._nV].reshape(Bi, n_in + 1, L)
        self.W = self.theta[:, self._nV :].reshape(Bi, L + 1, nv)
        self._VT, self._WT = np.swapaxes(self.V, 1, 2), np.swapaxes(self.W, 1, 2)
        self._theta_before = np.zeros_like(self.theta)
        self._grad = np.zeros_like(self.theta)
        self._dV = self._grad[:, : self._nV].reshape(self.V.shape)
        self._dW = self._grad[:, self._nV :].reshape(self.W.shape)
        self._xa = np.ones((Bi, n_in + 1))  # normalised input, then 1
        self._sa = np.ones((Bi, L + 1))  # hidden outputs, then 1
        self._n1 = np.zeros((Bi, L))
        self._f = np.zeros((Bi, nv))  # W^T sigma [N m]
        self._f_prev = np.zeros((Bi, nv))
        self._r = np.zeros((Bi, nv))
        self._r_used = np.zeros((Bi, nv))
        self._dt = np.zeros((Bi, 1))  # this period's update step [s] per run (0: none)
        self._v_prev = np.zeros((Bi, nv))
        self._V_prev = np.zeros((Bi, nv))
        self._command = np.zeros((Bi, nv))
        self.saturated = np.zeros((*self.batch_shape, nv), dtype=bool)
        self._t_prev: float | None = None
        self._init_signals()
        self.reset()

    @classmethod
    def stack(cls, controllers):
        """The runs' controllers as one (see :meth:`Controller.stack`): the same reference,
        sizes, options (modification, augmented, torque estimate, saturation) and input
        normalisation; per run the gains, tuning rates, seeds and motor estimates. Each run's
        arithmetic is the run alone's (matrix products per run over stacked rows)."""
        first = controllers[0]
        require_same(controllers, "the controller type", type)
        if first.batch is not None:
            raise ConfigError("NNLewis.stack takes single controllers")
        if not first._same_size:
            raise ConfigError("continuous joints (nq != nv) do not run in a batch")
        require_same(controllers, "the reference", lambda c: reference_key(c.reference))
        names = ("nv", "nq", "hidden", "modification", "augmented", "freeze_when_saturated")
        names += ("clip_tolerance", "init_range", "input_offset", "input_scale")
        for name in names:
            require_same(controllers, f"NNLewis.{name}", lambda c, n=name: getattr(c, n))
        require_same(controllers, "the torque estimate", lambda c: c.estimator.electrical)
        new = copy.copy(first)
        new.batch = len(controllers)
        new._members = tuple(controllers)
        new.estimator = DeliveredTorque.stack([c.estimator for c in controllers])
        new._rows()
        return new

    def prepare(self, times) -> None:
        """Sample the reference along the control grid ``times`` [s] once."""
        times = np.asarray(times, dtype=float)
        self._qd, self._vd, self._ad, _ = self.reference.sample_grid(times)
        self._grid = {t: k for k, t in enumerate(times.tolist())}

    def reset(self) -> None:
        self.theta[...] = 0.0
        n_in, L = self.n_in, self.hidden
        r = self.init_range
        for b, c in enumerate(self._members):  # one generator per run: V(0); W(0) = 0
            self.V[b] = np.random.default_rng(c.seed).uniform(-r, r, size=(n_in + 1, L))
        self._theta_before[...] = self.theta
        for a in (self._f, self._f_prev, self._r, self._r_used, self._dt, self._v_prev):
            a[...] = 0.0
        self._V_prev[...] = 0.0
        self._command[...] = 0.0
        self.saturated[...] = False
        self._t_prev = None
        self.estimator.reset()
        for a in self.signals.values():
            a[...] = 0.0
        self._log_norms()

    def get_state(self) -> np.ndarray:
        """The weights (V, W) (the last period's speed, voltage and prediction, for the
        ``id_error`` read-out only, are not part of it)."""
        return self.theta.ravel().copy()

    def set_state(self, state) -> None:
        self.theta[...] = np.asarray(state, dtype=float).reshape(self.theta.shape)

    def _row(self, a: np.ndarray) -> np.ndarray:
        """A per-run row array as the caller sees it: (nv,) alone, (B, nv) in a batch."""
        return a if self.batch is not None else a[0]

    def _log_norms(self) -> None:
        s = self.signals
        th, w = self.theta, self.theta[:, self._nV :]
        s["nn_weight_norm"][..., 0] = self._row(np.sqrt(np.vecdot(th, th)))
        s["nn_output_weight_norm"][..., 0] = self._row(np.sqrt(np.vecdot(w, w)))

    def _update(self, rows, r: np.ndarray) -> None:
        """theta += dt (W', V') of the module docstring on the runs ``rows`` with filtered
        error r (Bi, nv) [rad/s], at the cached forward pass."""
        L = self.hidden
        sa, xa, n1 = self._sa[rows], self._xa[rows], self._n1[rows]
        rn = np.sqrt(np.vecdot(r, r))[:, None, None]  # ||r||, (k, 1, 1)
        F, G = self._rF[rows][..., None], self._rG[rows][..., None]
        W, V = self.W[rows], self.V[rows]
        sp = sa[:, :L] * (1.0 - sa[:, :L])  # sigma (1 - sigma)
        s_w = sa.copy()
        if self.augmented:
            s_w[:, :L] -= sp * n1  # sigma - sigma' V^T x
        dW = F * (s_w[:, :, None] * r[:, None, :])  # F sigma r^T (outer product per run)
        Wr = np.matmul(W, r[:, :, None])[:, :L, 0]  # W r, before the update
        dV = G * (xa[:, :, None] * (sp * Wr)[:, None, :])  # G x (sigma'^T W r)^T
        dt = self._dt[rows][..., None]
        if self.modification == "none":
            self.W[rows] = W + dt * dW
            self.V[rows] = V + dt * dV
            return
        # the leak, implicit: W <- (W + dt dW) / (1 + dt kappa F ||r||) (e-modification)
        leak = rn if self.modification == "e" else 1.0
        kw, kv = self._rkappa[rows][..., None], self._rkappa_v[rows][..., None]
        self.W[rows] = (W + dt * dW) / (1.0 + dt * (kw * leak * F))
        self.V[rows] = (V + dt * dV) / (1.0 + dt * (kv * leak * G))

    def step(self, t, q, v):
        Bi, nv = self.theta.shape[0], self.nv
        q2 = np.reshape(q, (Bi, -1))
        v2 = np.reshape(v, (Bi, nv))
        k = self._grid.get(t)
        if k is None:  # off the prepared grid: sample the reference now
            qd, vd, ad, _ = self.reference.sample(t)
        else:
            qd, vd, ad = self._qd[k], self._vd[k], self._ad[k]
        if self._same_size:
            e = qd - q2
        else:  # continuous joints: the error in the tangent space (one run)
            e = pin.difference(self.model, q2[0], qd)[None]
        de = vd - v2
        r = self._r
        np.multiply(self._rlam, e, r)
        r += de  # r = e' + Lambda e
        # the input x = [e, e', q_d, q_d', q_d''] normalised, then 1
        xa, nx = self._xa, self.n_in
        xa[:, :nv], xa[:, nv : 2 * nv] = e, de
        xa[:, 2 * nv : nx] = np.concatenate([qd, vd, ad])
        xa[:, :nx] -= self.input_offset
        xa[:, :nx] *= self.input_scale
        np.matmul(self._VT, xa[:, :, None], out=self._n1[:, :, None])  # V^T x
        expit(self._n1, self._sa[:, : self.hidden])
        f = self._f
        np.matmul(self._WT, self._sa[:, :, None], out=f[:, :, None])  # W^T sigma
        tau_fb = self._rkv * r
        if np.any(self._rkz > 0.0):
            zn = np.sqrt(np.vecdot(self.theta, self.theta))[:, None]
            tau_fb = tau_fb + self._rkz * (zn + self._rz_bound) * r
        s = self.signals
        # the last period: delivered torque and the prediction error (read-outs only)
        dt = 0.0 if self._t_prev is None else t - self._t_prev
        if dt > 0.0:
            v_mean = 0.5 * (self._v_prev + v2)
            i_mean = self.estimator.mean_current(self._V_prev, v_mean, dt)
            tau_m = self.estimator.gain * i_mean - self._r_viscous * v_mean
            s["tau_motor_est"][...] = self._row(tau_m)
            s["id_error"][...] = self._row(self._f_prev - tau_m)
        self._t_prev = t
        self._v_prev[...] = v2
        self._f_prev[...] = f
        # the update (its output takes effect from the next period)
        self._theta_before[...] = self.theta
        self._dt[...] = dt
        self._r_used[...] = r
        if dt > 0.0:
            self._update(slice(None), r)
        self._log_norms()
        v_nn, v_fb = self._tg * f, self._tg * tau_fb
        v_emf = self._sg * v2
        V = v_nn + v_fb + v_emf
        self._command[...] = V
        self._V_prev[...] = V
        for name, val in (("v_nn", v_nn), ("v_fb", v_fb), ("v_emf", v_emf), ("r", r)):
            s[name][...] = self._row(val)
        s["tau_nn"][...] = self._row(f)
        s["em"][...] = self._row(self._r_n * e)
        s["dem"][...] = self._row(self._r_n * de)
        return self._row(V).copy()

    def applied(self, voltage: np.ndarray, command: np.ndarray | None = None) -> None:
        """The drive applied ``voltage`` [V] for ``command`` [V] (default: this period's
        output): the next ``id_error`` uses ``voltage``; on the clipped joints this period's
        update is redone from the weights before it with r_j = 0 (all clipped: no update)."""
        Bi, nv = self.theta.shape[0], self.nv
        cmd = self._command if command is None else np.reshape(command, (Bi, nv))
        V = np.reshape(np.asarray(voltage, dtype=float), (Bi, nv))
        self._V_prev[...] = V
        sat = clipped_joints(V, cmd, self.clip_tolerance)
        self.saturated[...] = self._row(sat)
        if not self.freeze_when_saturated:
            return
        redo = np.flatnonzero(sat.any(axis=-1) & (self._dt[:, 0] > 0.0))
        if redo.size == 0:
            return
        self.theta[redo] = self._theta_before[redo]
        part = redo[~sat[redo].all(axis=-1)]
        if part.size:
            r = np.where(sat[part], 0.0, self._r_used[part])
            self._update(part, r)
        self._log_norms()

    def describe(self) -> dict:
        if self.batch is not None:
            return {
                "type": type(self).__name__,
                "batch": self.batch,
                "runs": [c.describe() for c in self._members],
            }
        return {
            "type": type(self).__name__,
            "reference": "Lewis, Yesildirek & Liu, IEEE TNN 7(2), 1996",
            "lambda_per_s": self.lam.tolist(),
            "kv_Nms_per_rad": self.kv.tolist(),
            "hidden": self.hidden,
            "F_Nm_per_rad": self.F,
            "G_per_Nm_rad": self.G,
            "kappa": self.kappa,
            "kappa_v": self.kappa_v,
            "modification": self.modification,
            "augmented": self.augmented,
            "kz_Nms_per_rad": self.kz,
            "z_bound": self.z_bound,
            "seed": self.seed,
            "init_range": self.init_range,
            "input_offset": self.input_offset.tolist(),
            "input_scale": self.input_scale.tolist(),
            "freeze_when_saturated": self.freeze_when_saturated,
            "motors_hat": [vars(m) for m in self.motors.motors],
        }


def _gains(name: str, value, nv: int) -> np.ndarray:
    arr = np.array(check_vector(name, value, nv))
    if np.any(arr < 0):
        raise ConfigError(f"{name} must be >= 0, got {value!r}")
    return arr


def lewis_normalisation(
    reference: Reference, duration: float, Ts: float, min_range: float
) -> tuple[np.ndarray, np.ndarray]:
    """Input offset and scale of x = [e, e', q_d, q_d', q_d''] from the reference over the run:
    the reference channels as :func:`~notc_pin.control.notc_id.reference_normalisation`, e and
    e' scaled by the half-ranges of q_d (joint angles, nv of them) and q_d' with no offset."""
    off, scl = reference_normalisation(reference, duration, Ts, min_range)
    nq = reference.nq
    nv = (off.size - nq) // 2
    e_scl = scl[:nv] if nq == nv else np.full(nv, 1.0 / min_range)
    de_scl = scl[nq : nq + nv]
    return (
        np.concatenate([np.zeros(2 * nv), off]),
        np.concatenate([e_scl, de_scl, scl]),
    )


@dataclass(frozen=True)
class NNLewisParams:
    """Parameters of the ``nn-lewis`` controller (units as :class:`NNLewis`); Lambda and K_v
    follow the baselines' gain rule (:func:`~notc_pin.control.design.baseline_gains`: those of
    Slotine-Li, double pole at -omega_n), times ``gain_scale``.

    Attributes:
        hidden: L; F, G: tuning gains; kappa, kappa_v: the modification's gains;
        modification: "e", "sigma" or "none"; augmented: the 1996 paper's extra W term;
        kz, z_bound: robustifying term (kz = 0: off); seed, init_range: V(0);
        min_range: smallest half-range of the input normalisation; gain_scale: [-] on
        Lambda and K_v; freeze_when_saturated: no tuning from clipped joints.
    """

    hidden: int = 10
    F: float = 2000.0
    G: float = 10.0
    kappa: float = 1e-3
    kappa_v: float = 1e-3
    modification: str = "e"
    augmented: bool = True
    kz: float = 0.0
    z_bound: float = 0.0
    seed: int = 0
    init_range: float = 1.0
    min_range: float = 0.1
    gain_scale: float = 1.0
    freeze_when_saturated: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.hidden, bool) or not isinstance(self.hidden, int) or self.hidden < 1:
            raise ConfigError(f"hidden must be an integer >= 1, got {self.hidden!r}")
        check_positive("F [N m/rad]", self.F)
        for name in ("G", "kappa", "kappa_v", "kz", "z_bound"):
            check_nonnegative(name, getattr(self, name))
        if self.modification not in MODIFICATIONS:
            raise ConfigError(
                f"modification must be one of {MODIFICATIONS}, got {self.modification!r}"
            )
        for name in ("augmented", "freeze_when_saturated"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"{name} must be true or false, got {getattr(self, name)!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int):
            raise ConfigError(f"seed must be an integer, got {self.seed!r}")
        check_positive("init_range [-]", self.init_range)
        check_positive("min_range", self.min_range)
        check_positive("gain_scale [-]", self.gain_scale)


def _nn_lewis(ctx: BuildContext) -> Controller:
    sc, p = ctx.scenario, ctx.params
    g = baseline_gains(ctx)
    off, scl = lewis_normalisation(ctx.reference, sc.duration, sc.Ts, p.min_range)
    return NNLewis(
        ctx.robot.model,
        ctx.model_motors,
        p.gain_scale * g["sl_lambda"],
        p.gain_scale * g["sl_kd"],
        ctx.reference,
        hidden=p.hidden,
        F=p.F,
        G=p.G,
        kappa=p.kappa,
        kappa_v=p.kappa_v,
        modification=p.modification,
        augmented=p.augmented,
        kz=p.kz,
        z_bound=p.z_bound,
        seed=p.seed,
        init_range=p.init_range,
        input_offset=off,
        input_scale=scl,
        electrical=sc.electrical,
        freeze_when_saturated=p.freeze_when_saturated,
    )


def register_entries() -> None:
    """Register ``nn-lewis`` (run at import, and again by the registry's first look-up)."""
    register_controller(
        "nn-lewis",
        params=NNLewisParams,
        description="NN robot controller of Lewis et al. (1996): W^T sigma(V^T x) + K_v r, e-mod",
    )(_nn_lewis)


register_entries()
