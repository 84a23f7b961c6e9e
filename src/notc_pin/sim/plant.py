"""The true plant: a Pinocchio model driven through geared DC motors, integrated by fixed-step RK4.

State ``x = (q, v, i)``: joint positions q [rad] (nq), joint velocities v [rad/s] (nv) and motor
currents i [A] (nv; absent in the reduced model L -> 0, where i = (V - K_b n v) / R).

Dynamics (joint side, DESIGN.md s.2), with A = diag(n^2 J_m) carried by ``model.armature``:
    (M(q) + A) q'' + h(q, q') = n K_m i - n^2 B_m q' + tau_ext(t) + tau_f(q')   (solved by ABA)
    L di/dt = V - R i - K_b n q'
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from notc_pin.errors import ConfigError, check_nonnegative, check_positive, check_vector
from notc_pin.models import MotorBank
from notc_pin.sim.disturbances import ExternalTorque, NoTorque


class JointFriction:
    """Unmodelled joint friction of the true arm (joint side):
    tau_f = -viscous * v - coulomb * tanh(v / smoothing)  [N m].

    Args:
        viscous: per joint [N m s/rad] (>= 0).
        coulomb: per joint [N m] (>= 0).
        smoothing: velocity scale of the smooth sign [rad/s] (> 0).
    """

    def __init__(self, viscous, coulomb, smoothing: float = 0.01) -> None:
        self.viscous = np.array(check_vector("JointFriction.viscous [N m s/rad]", viscous))
        self.coulomb = np.array(check_vector("JointFriction.coulomb [N m]", coulomb))
        if self.viscous.size != self.coulomb.size:
            raise ConfigError("JointFriction.viscous and .coulomb must have the same size")
        for name, arr in (("viscous", self.viscous), ("coulomb", self.coulomb)):
            for k, x in enumerate(arr):
                check_nonnegative(f"JointFriction.{name}[{k}]", x)
        self.smoothing = check_positive("JointFriction.smoothing [rad/s]", smoothing)

    def torque(self, v: np.ndarray) -> np.ndarray:
        """Friction torque [N m] at joint velocity v [rad/s]."""
        return -self.viscous * v - self.coulomb * np.tanh(v / self.smoothing)


class Plant:
    """True robot + motors + external torques.

    Args:
        model: the true Pinocchio model (copied; its armature is set to n^2 J_m of ``motors``).
        motors: the true motors, one per joint.
        disturbance: external joint torque [N m]; none if omitted.
        electrical: integrate the current (full model) or use the reduced model L -> 0.
        friction: unmodelled joint friction of the true arm, or None.
        model_changes: (time [s], model) pairs: from each time on, the true arm is that model
            (e.g. a payload attached mid-run); times must increase.
    """

    def __init__(
        self,
        model: pin.Model,
        motors: MotorBank,
        disturbance: ExternalTorque | None = None,
        electrical: bool = True,
        friction: JointFriction | None = None,
        model_changes: tuple[tuple[float, pin.Model], ...] = (),
    ) -> None:
        motors.check_size(model.nv, "true model")
        self.models = [self._with_armature(model, motors)]
        self.change_times: list[float] = []
        for t_change, m in model_changes:
            if m.nv != model.nv or m.nq != model.nq:
                raise ConfigError(f"model change at t={t_change} s has a different joint count")
            if self.change_times and t_change <= self.change_times[-1]:
                raise ConfigError("model change times must increase")
            self.change_times.append(float(t_change))
            self.models.append(self._with_armature(m, motors))
        self.datas = [m.createData() for m in self.models]
        self.model, self.data = self.models[0], self.datas[0]
        if friction is not None and friction.viscous.size != model.nv:
            raise ConfigError(
                f"JointFriction has {friction.viscous.size} joints, the model has {model.nv}"
            )
        self.friction = friction
        self.motors = motors
        self.disturbance = disturbance if disturbance is not None else NoTorque(model.nv)
        self.electrical = bool(electrical)
        self.nq, self.nv = model.nq, model.nv
        self.nx = self.nq + self.nv + (self.nv if self.electrical else 0)
        self._n = np.array(motors.n)
        self._gain = np.array(motors.torque_gain)  # n K_m [N m / A]
        self._visc = np.array(motors.viscous)  # n^2 B_m [N m s / rad]
        self._R = np.array(motors.R)
        self._L = np.array(motors.L)
        self._kbn = np.array(motors.K_b * motors.n)  # back-EMF per joint speed [V s / rad]

    @staticmethod
    def _with_armature(model: pin.Model, motors: MotorBank) -> pin.Model:
        m = pin.Model(model)
        m.armature = np.array(motors.armature, dtype=float)
        return m

    def model_at(self, t: float) -> tuple[pin.Model, pin.Data]:
        """The true model (and its data) in force at time t [s]."""
        k = 0
        for tc in self.change_times:
            if t >= tc - 1e-9:
                k += 1
        return self.models[k], self.datas[k]

    def constant_on(self, t0: float, t1: float) -> bool:
        """True if the external torque and the true model are the same at every t in [t0, t1]."""
        for tc in self.change_times:
            if t0 < tc - 1e-9 <= t1:
                return False
        return self.disturbance.constant_on(t0, t1)

    # --- state helpers -------------------------------------------------------------------
    def split(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Views (q, v, i) into state ``x``; i is None for the reduced model."""
        nq, nv = self.nq, self.nv
        return x[:nq], x[nq : nq + nv], (x[nq + nv :] if self.electrical else None)

    def make_state(self, q, v=None, current=None) -> np.ndarray:
        """A state vector from q [rad], v [rad/s] (default 0) and motor currents [A] (default 0)."""
        x = np.zeros(self.nx)
        q = np.asarray(q, dtype=float)
        if q.shape != (self.nq,):
            raise ConfigError(f"initial q must have {self.nq} entries, got shape {q.shape}")
        x[: self.nq] = q
        if v is not None:
            x[self.nq : self.nq + self.nv] = v
        if self.electrical and current is not None:
            x[self.nq + self.nv :] = current
        return x

    def current(self, x: np.ndarray, voltage: np.ndarray) -> np.ndarray:
        """Motor currents [A]: the state's, or the reduced model's (V - K_b n v)/R."""
        _, v, i = self.split(x)
        if i is not None:
            return i.copy()
        return (voltage - self._kbn * v) / self._R

    def motor_torque(self, x: np.ndarray, voltage: np.ndarray) -> np.ndarray:
        """Joint-side torque from the motors [N m]: n K_m i - n^2 B_m v."""
        v = self.split(x)[1]
        return self._gain * self.current(x, voltage) - self._visc * v

    # --- dynamics ------------------------------------------------------------------------
    def acceleration(self, t: float, x: np.ndarray, voltage: np.ndarray) -> np.ndarray:
        """Joint accelerations q'' [rad/s^2] at state x under motor voltages [V] (ABA)."""
        q, v, _ = self.split(x)
        tau = self.motor_torque(x, voltage) + self.disturbance.torque(t)
        if self.friction is not None:
            tau += self.friction.torque(v)
        model, data = self.model_at(t) if self.change_times else (self.model, self.data)
        return pin.aba(model, data, q, v, tau).copy()

    def derivative(self, t: float, x: np.ndarray, voltage: np.ndarray) -> np.ndarray:
        """Time derivative of the state in tangent coordinates: (v, q'', di/dt)."""
        q, v, i = self.split(x)
        dx = np.empty(self.nv * (3 if self.electrical else 2))
        dx[: self.nv] = v
        dx[self.nv : 2 * self.nv] = self.acceleration(t, x, voltage)
        if i is not None:
            dx[2 * self.nv :] = (voltage - self._R * i - self._kbn * v) / self._L
        return dx

    def _advance(self, x: np.ndarray, dx: np.ndarray, dt: float) -> np.ndarray:
        """x (+) dt * dx, with q moved on the configuration manifold by ``pin.integrate``."""
        out = np.empty_like(x)
        nq, nv = self.nq, self.nv
        out[:nq] = pin.integrate(self.model, x[:nq], dt * dx[:nv])
        out[nq:] = x[nq:] + dt * dx[nv:]
        return out

    def rk4_step(self, t: float, x: np.ndarray, voltage: np.ndarray, h: float) -> np.ndarray:
        """One classical RK4 step of length h [s] from time t [s].

        The voltage and the time-dependent inputs (external torque, model changes) are held at
        their values at t over the sub-step (zero-order hold at h), so a step at t_s acts from the
        sub-step that starts at t_s, never inside the one that ends there.
        """
        k1 = self.derivative(t, x, voltage)
        k2 = self.derivative(t, self._advance(x, k1, 0.5 * h), voltage)
        k3 = self.derivative(t, self._advance(x, k2, 0.5 * h), voltage)
        k4 = self.derivative(t, self._advance(x, k3, h), voltage)
        return self._advance(x, (k1 + 2.0 * (k2 + k3) + k4) / 6.0, h)

    # --- signals -------------------------------------------------------------------------
    def load_torque(self, t: float, x: np.ndarray, acceleration: np.ndarray) -> np.ndarray:
        """Torque the gears transmit to the arm [N m, joint side]: M q'' + h - tau_ext - tau_f."""
        q, v, _ = self.split(x)
        model, data = self.model_at(t)
        tau = pin.rnea(model, data, q, v, acceleration)
        tau = tau - model.armature * acceleration - self.disturbance.torque(t)
        if self.friction is not None:
            tau -= self.friction.torque(v)
        return tau

    def stepper(self, h: float, substeps: int = 1) -> RK4Stepper | ManifoldStepper:
        """The fast RK4 integrator of this plant with step h [s], for ``substeps`` sub-steps per
        control period (see :class:`RK4Stepper`, :func:`block_for`)."""
        if self.nq != self.nv:
            return ManifoldStepper(self, h)
        return RK4Stepper(self, h, block_for(self.nv, substeps))

    def energy(self, x: np.ndarray) -> float:
        """Mechanical energy [J]: arm kinetic + potential + rotor kinetic (armature) energy."""
        q, v, _ = self.split(x)
        ke = pin.computeKineticEnergy(self.model, self.data, q, v)
        pe = pin.computePotentialEnergy(self.model, self.data, q)
        return float(ke + pe + 0.5 * np.dot(self.model.armature * v, v))


class RK4Stepper:
    """Classical RK4 of a :class:`Plant` with the voltage held, at one Python-level cost per stage.

    Everything in the state derivative except the accelerations is linear in the state, the held
    voltage V and the external torque: q' = v, L i' = V - R i - K_b n v, and the ABA input torque
    tau = n K_m i - n^2 B_m v + tau_ext (reduced model: i = (V - K_b n v) / R). So the inputs of
    every RK4 stage (q_j, v_j, tau_j) of a block of ``block`` sub-steps, and the state after the
    block, are *fixed* linear maps of one work vector

        z = [x (nx) | V (nv) | tau_ext at each stage (S nv) | ABA outputs a_1..a_S (S nv)],

    S = 4 ``block`` stages. The maps are built once; a stage is one ``np.dot`` into a
    preallocated buffer, one ``pin.aba`` on views of it and one slice copy of the accelerations
    into z; the state is updated once per block. The result equals :meth:`Plant.rk4_step` up to
    floating-point rounding (sums are ordered differently). Unmodelled friction, time-varying
    torques and model changes are held over each sub-step at their values at its start, as in
    :meth:`Plant.rk4_step`.

    Args:
        plant: the plant (needs nq == nv: revolute/prismatic joints, where ``pin.integrate`` is
            q + dq).
        h: RK4 step [s].
        block: sub-steps folded into one set of maps (default 1); ``advance`` needs a multiple
            of it. Folding a control period's sub-steps saves one product per sub-step, worth it
            where the maps stay small (:func:`block_for`).
    """

    def __init__(self, plant: Plant, h: float, block: int | None = None) -> None:
        if plant.nq != plant.nv:
            raise ConfigError(
                f"the RK4 stepper needs nq == nv (revolute/prismatic joints); "
                f"the model has nq={plant.nq}, nv={plant.nv}"
            )
        self.plant = plant
        self.h = h = check_positive("h (integration step, s)", h)
        nv, nx = plant.nv, plant.nx
        B = 1 if block is None else int(block)
        if B < 1:
            raise ConfigError(f"RK4Stepper.block must be >= 1, got {block}")
        S = 4 * B
        self.nv, self.nx, self.block, self.n_stages = nv, nx, B, S
        iV, iE, iA = nx, nx + nv, nx + nv + S * nv
        nz = iA + S * nv
        self.z = np.zeros(nz)
        # views of z that the simulation writes into
        self.x = self.z[:nx]
        self.voltage = self.z[iV:iE]
        self.tau_ext = self.z[iE:iA].reshape(S, nv)  # per stage
        self.accelerations = self.z[iA:].reshape(S, nv)  # a_1 .. a_S of the last block
        I = np.eye(nv)
        vr, ir = slice(nv, 2 * nv), slice(2 * nv, nx)
        m = plant.motors
        # state derivative without accelerations, K = D x + DV V, and the ABA torque T x + TV V
        D = np.zeros((nx, nx))
        DV = np.zeros((nx, nv))
        T = np.zeros((nv, nx))
        TV = np.zeros((nv, nv))
        D[:nv, vr] = I
        if plant.electrical:
            D[ir, vr] = np.diag(-plant._kbn / plant._L)
            D[ir, ir] = np.diag(-plant._R / plant._L)
            DV[ir, :] = np.diag(1.0 / plant._L)
            T[:, ir] = np.diag(m.torque_gain)
            T[:, vr] = np.diag(-m.viscous)
        else:
            T[:, vr] = np.diag(-(m.viscous + m.torque_gain * plant._kbn / plant._R))
            TV[:, :] = np.diag(m.torque_gain / plant._R)

        def select(start: int, rows: int) -> np.ndarray:
            P = np.zeros((rows, nz))
            P[:, start : start + rows] = np.eye(rows)
            return P

        PV = select(iV, nv)
        X = select(0, nx)  # state at the start of the current sub-step, as a map of z
        self._stages = []
        self._stage_times = []  # (sub-step index, offset in it) per stage
        coef = (0.5 * h, 0.5 * h, h)
        for b in range(B):
            Xs, K = X, []
            for j in range(4):
                g = 4 * b + j
                U = np.vstack([Xs[: 2 * nv], T @ Xs + TV @ PV + select(iE + g * nv, nv)])
                u = np.zeros(3 * nv)
                a0 = iA + g * nv
                av = self.z[a0 : a0 + nv]
                # the bound ``U.dot`` is the cheapest call of the product into u
                self._stages.append((U.dot, u, u[:nv], u[nv : 2 * nv], u[2 * nv :], av))
                self._stage_times.append((b, (0.0, 0.5 * h, 0.5 * h, h)[j]))
                Kj = D @ Xs + DV @ PV
                Kj[vr, a0 : a0 + nv] += I  # v' = a_j
                K.append(Kj)
                if j < 3:
                    Xs = X + coef[j] * Kj
            X = X + (h / 6.0) * (K[0] + 2.0 * K[1] + 2.0 * K[2] + K[3])
        self._final = X
        self._xnew = np.zeros(nx)
        self.start_acceleration = np.zeros(nv)

    def set_state(self, x: np.ndarray) -> None:
        self.x[:] = x

    def advance(self, t: float, steps: int) -> None:
        """``steps`` RK4 sub-steps of h from time t [s] with ``self.voltage`` held.

        The external torque and the true model are taken once when they are constant over the
        interval (:meth:`Plant.constant_on`) and there is no joint friction; otherwise they are
        evaluated at every stage time. Afterwards ``self.x`` is the new state and
        ``self.start_acceleration`` the acceleration at t (the first stage's ABA output).
        """
        p = self.plant
        h, z, B = self.h, self.z, self.block
        if steps % B:
            raise ConfigError(f"advance needs a multiple of {B} sub-steps, got {steps}")
        model, data = p.model_at(t)
        fric = p.friction
        general = fric is not None or not p.constant_on(t, t + steps * h + 1e-12)
        if not general:
            self.tau_ext[:] = p.disturbance.torque(t)
        aba = pin.aba
        stages, final_dot, xnew, x = self._stages, self._final.dot, self._xnew, self.x
        # (``a[...] = b`` is the cheapest way to copy into a small preallocated array)
        for n in range(0, steps, B):
            if general:
                dist = p.disturbance
                for (Udot, u, uq, uv, ut, av), (b, _c), e in zip(
                    stages, self._stage_times, self.tau_ext, strict=True
                ):
                    tj = t + (n + b) * h  # inputs held over each sub-step (rk4_step)
                    e[...] = dist.torque(tj)
                    model, data = p.model_at(tj)
                    Udot(z, u)
                    if fric is not None:
                        ut += fric.torque(uv)
                    av[...] = aba(model, data, uq, uv, ut)
            else:
                for Udot, u, uq, uv, ut, av in stages:
                    Udot(z, u)  # u = U z: this stage's (q, v, tau)
                    av[...] = aba(model, data, uq, uv, ut)
            if n == 0:
                self.start_acceleration[...] = self.accelerations[0]
            final_dot(z, xnew)
            x[...] = xnew


class ManifoldStepper:
    """RK4 for models with continuous joints (nq != nv): :meth:`Plant.rk4_step`, which moves q on
    the configuration manifold with ``pin.integrate``, behind the interface of
    :class:`RK4Stepper` (``x``, ``voltage``, ``set_state``, ``advance``,
    ``start_acceleration``). Slower than the linear-map stepper, which needs q + dq."""

    def __init__(self, plant: Plant, h: float) -> None:
        self.plant = plant
        self.h = check_positive("h (integration step, s)", h)
        self.x = np.zeros(plant.nx)
        self.voltage = np.zeros(plant.nv)
        self.start_acceleration = np.zeros(plant.nv)

    def set_state(self, x: np.ndarray) -> None:
        self.x[:] = x

    def advance(self, t: float, steps: int) -> None:
        """``steps`` RK4 sub-steps of h from time t [s] with ``self.voltage`` held."""
        p, h, V = self.plant, self.h, self.voltage
        self.start_acceleration[...] = p.acceleration(t, self.x, V)
        x = self.x
        for s in range(steps):
            x = p.rk4_step(t + s * h, x, V, h)
        self.x[...] = x


def block_for(nv: int, substeps: int) -> int:
    """Sub-steps the RK4 stepper folds into one set of maps: the whole control period for small
    arms (nv <= 3, where the maps stay small), else 1 (the maps would grow as 4 substeps nv)."""
    return substeps if nv <= 3 and substeps <= 10 else 1


def check_steps(Ts: float, h: float) -> int:
    """Number of plant sub-steps per control period; Ts must be an integer multiple of h."""
    Ts = check_positive("Ts (control period, s)", Ts)
    h = check_positive("h (integration step, s)", h)
    m = round(Ts / h)
    if m < 1 or abs(m * h - Ts) > 1e-9 * Ts:
        raise ConfigError(f"Ts={Ts} s must be an integer multiple of h={h} s (Ts/h = {Ts / h:g})")
    return m
