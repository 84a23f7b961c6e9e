"""The true plant: a Pinocchio model driven through geared DC motors, integrated by fixed-step RK4
(the Pinocchio :class:`~notc_pin.sim.protocols.PlantBackend`).

State ``x = (q, v, i, q_m, w_m, z)``: joint positions q [rad] (nq), joint velocities v [rad/s]
(nv), motor currents i [A] (nv; absent in the reduced model L -> 0, where i = (V - K_b n w) / R),
then only with elastic joints the rotor angle q_m = theta_m / n [rad] and speed
w_m = omega_m / n [rad/s] (joint side, nv each), then only with LuGre friction the bristle
deflections z [rad] (nv).

Rigid gears (A = diag(n^2 J_m) carried by ``model.armature``), joint side:
    (M(q) + A) q'' + h(q, q') = n K_m i - n^2 B_m q' + tau_ext(t) + tau_f   (solved by ABA)
    L di/dt = V - R i - K_b n q'

Elastic joints (``model.armature`` = 0; J_r = n^2 J_m is the rotor's own inertia), joint side:
    M(q) q'' + h(q, q') = tau_s + tau_ext(t) + tau_f                         (solved by ABA)
    J_r w_m' = n K_m i - n^2 B_m w_m - tau_s
    L di/dt = V - R i - K_b n w_m
    tau_s = k dz(q_m - q) + d (w_m - q') c,  dz = dead zone of the backlash (identity without),
    c = 1 in contact, 0 inside the gap (always 1 without backlash).
Joint friction tau_f acts on the link speed q'.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from notc_pin.errors import ConfigError
from notc_pin.models import MotorBank
from notc_pin.sim.disturbances import ExternalTorque, NoTorque
from notc_pin.sim.friction import (
    Backlash,
    JointElasticity,
    JointFriction,
    LuGreFriction,
    StribeckFriction,
    deadzone,
)
from notc_pin.sim.steppers import (
    ABA_CONVENTION,
    ManifoldStepper,
    RK4Stepper,
    block_for,
    check_steps,
)

__all__ = [
    "Backlash",
    "JointElasticity",
    "JointFriction",
    "LuGreFriction",
    "ManifoldStepper",
    "Plant",
    "RK4Stepper",
    "StribeckFriction",
    "block_for",
    "check_steps",
]


def sample_torque(torque: ExternalTorque, times: np.ndarray, nv: int) -> np.ndarray:
    """``torque.torque(t)`` [N m] at each of the increasing ``times`` [s], shape (N, nv): one
    call per stretch of times over which the torque is constant (:meth:`ExternalTorque.constant_on`,
    found by doubling then halving the stretch), one call per time where it varies (a smooth
    torque). Every row is the value ``torque(t)`` gives at its own time."""
    times = np.asarray(times, dtype=float)
    out = np.empty((times.size, nv))
    constant_on = torque.constant_on
    k, N = 0, times.size
    while k < N:
        out[k] = torque.torque(times[k])  # (a reused buffer of the torque's: copied here)
        t0, last = times[k], k  # rows k..last are known to share the value of row k
        step = 1
        while last + 1 < N and constant_on(t0, times[min(last + step, N - 1)]):
            last = min(last + step, N - 1)
            step *= 2
        while step > 1:  # halve the step: the last row of the stretch
            step //= 2
            if last + step < N and constant_on(t0, times[last + step]):
                last += step
        out[k + 1 : last + 1] = out[k]
        k = last + 1
    return out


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
        friction_model: a :class:`StribeckFriction` or :class:`LuGreFriction` joint friction
            instead of ``friction`` (not both), or None.
        elasticity: elastic joints (the rotor angle becomes a state), or None (rigid gears).
        backlash: a dead zone in the transmission; needs ``elasticity``.

    With no or static friction and no backlash (rigid or elastic joints) the plant uses the
    linear-map :class:`RK4Stepper`; LuGre friction and backlash the general
    :class:`ManifoldStepper` (one Python-level :meth:`rk4_step` per sub-step).
    """

    def __init__(
        self,
        model: pin.Model,
        motors: MotorBank,
        disturbance: ExternalTorque | None = None,
        electrical: bool = True,
        friction: JointFriction | None = None,
        model_changes: tuple[tuple[float, pin.Model], ...] = (),
        friction_model: StribeckFriction | LuGreFriction | None = None,
        elasticity: JointElasticity | None = None,
        backlash: Backlash | None = None,
    ) -> None:
        motors.check_size(model.nv, "true model")
        self._check_mechanics(model.nv, friction, friction_model, elasticity, backlash)
        if elasticity is not None and model.nq != model.nv:
            raise ConfigError(
                f"elastic joints need revolute/prismatic joints (nq == nv); the model has "
                f"nq={model.nq}, nv={model.nv}"
            )
        self.elasticity = elasticity
        self.backlash = backlash
        self.lugre = friction_model if isinstance(friction_model, LuGreFriction) else None
        if isinstance(friction_model, StribeckFriction):
            friction = friction_model  # static: same path as JointFriction
        self.elastic = elasticity is not None
        armature = np.zeros(model.nv) if self.elastic else motors.armature
        self.models = [self._with_armature(model, armature)]
        self.change_times: list[float] = []
        for t_change, m in model_changes:
            if m.nv != model.nv or m.nq != model.nq:
                raise ConfigError(f"model change at t={t_change} s has a different joint count")
            if self.change_times and t_change <= self.change_times[-1]:
                raise ConfigError("model change times must increase")
            self.change_times.append(float(t_change))
            self.models.append(self._with_armature(m, armature))
        self.datas = [m.createData() for m in self.models]
        self.model, self.data = self.models[0], self.datas[0]
        if friction is not None and np.size(friction.viscous) != model.nv:
            raise ConfigError(
                f"{type(friction).__name__} has {np.size(friction.viscous)} joints, "
                f"the model has {model.nv}"
            )
        self.friction = friction
        self.motors = motors
        self.disturbance = disturbance if disturbance is not None else NoTorque(model.nv)
        self.electrical = bool(electrical)
        self.nq, self.nv = model.nq, model.nv
        self.nx = self.nq + self.nv + (self.nv if self.electrical else 0)
        self.extended = self.elastic or self.lugre is not None
        if self.elastic:
            self._iqm = slice(self.nx, self.nx + self.nv)  # q_m = theta_m / n [rad]
            self._iwm = slice(self.nx + self.nv, self.nx + 2 * self.nv)  # w_m [rad/s]
            self.nx += 2 * self.nv
            self._k = np.array(elasticity.stiffness)
            self._d = np.array(elasticity.damping)
            self._Jr = np.array(motors.armature)  # rotor inertia n^2 J_m [kg m^2, joint side]
            self._half_gap = None if backlash is None else 0.5 * np.array(backlash.width)
        if self.lugre is not None:
            self._iz = slice(self.nx, self.nx + self.nv)  # bristle deflection z [rad]
            self.nx += self.nv
        self._n = np.array(motors.n)
        self._gain = np.array(motors.torque_gain)  # n K_m [N m / A]
        self._visc = np.array(motors.viscous)  # n^2 B_m [N m s / rad]
        self._R = np.array(motors.R)
        self._L = np.array(motors.L)
        self._kbn = np.array(motors.K_b * motors.n)  # back-EMF per joint speed [V s / rad]

    @staticmethod
    def _with_armature(model: pin.Model, armature: np.ndarray) -> pin.Model:
        m = pin.Model(model)
        m.armature = np.array(armature, dtype=float)
        return m

    @staticmethod
    def _check_mechanics(nv, friction, friction_model, elasticity, backlash) -> None:
        if friction is not None and friction_model is not None:
            raise ConfigError("give either friction or friction_model to the Plant, not both")
        if friction_model is not None and not isinstance(
            friction_model, StribeckFriction | LuGreFriction
        ):
            raise ConfigError(
                "friction_model must be a StribeckFriction or LuGreFriction, "
                f"got {type(friction_model).__name__}"
            )
        if backlash is not None and elasticity is None:
            raise ConfigError(
                "backlash needs elasticity: a gap in a rigid gear transmits no defined "
                "torque, give a JointElasticity (a stiff spring if the gear is stiff)"
            )
        for name, obj in (
            ("friction_model", friction_model),
            ("elasticity", elasticity),
            ("backlash", backlash),
        ):
            if obj is not None and obj.nv != nv:
                raise ConfigError(f"{name} has {obj.nv} joints, the model has {nv}")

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

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Names of the nv joints, in state order (the model has one DOF per joint)."""
        return tuple(self.model.names[1:])

    # --- state helpers -------------------------------------------------------------------
    def split(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Views (q, v, i) into state ``x``; i is None for the reduced model."""
        nq, nv = self.nq, self.nv
        i = x[nq + nv : nq + 2 * nv] if self.electrical else None
        return x[:nq], x[nq : nq + nv], i

    def rotor(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Views (q_m, w_m) of the rotor angle theta_m / n [rad] and speed omega_m / n [rad/s]
        (joint side) in state ``x``; for rigid gears (q, v) themselves."""
        if self.elastic:
            return x[self._iqm], x[self._iwm]
        return x[: self.nq], x[self.nq : self.nq + self.nv]

    def bristle(self, x: np.ndarray) -> np.ndarray | None:
        """View of the LuGre bristle deflections z [rad] in state ``x`` (None without LuGre)."""
        return x[self._iz] if self.lugre is not None else None

    def make_state(
        self, q, v=None, current=None, *, motor_angle=None, motor_speed=None, bristle=None
    ) -> np.ndarray:
        """A state vector from q [rad], v [rad/s] (default 0) and motor currents [A] (default 0);
        with elastic joints the rotor angle theta_m / n [rad] and speed omega_m / n [rad/s]
        (joint side; default q and v: spring relaxed), with LuGre the bristle deflections z
        [rad] (default 0)."""
        x = np.zeros(self.nx)
        q = np.asarray(q, dtype=float)
        if q.shape != (self.nq,):
            raise ConfigError(f"initial q must have {self.nq} entries, got shape {q.shape}")
        nq, nv = self.nq, self.nv
        x[:nq] = q
        if v is not None:
            x[nq : nq + nv] = v
        if self.electrical and current is not None:
            x[nq + nv : nq + 2 * nv] = current
        if self.elastic:
            x[self._iqm] = q if motor_angle is None else motor_angle
            x[self._iwm] = x[nq : nq + nv] if motor_speed is None else motor_speed
        if self.lugre is not None and bristle is not None:
            x[self._iz] = bristle
        return x

    def initial_state(self, q, voltage) -> np.ndarray:
        """The arm at rest at q [rad] with the motor currents at their steady value V / R [A]
        under motor voltages V (none in the reduced model). With elastic joints the rotor is at
        rest too, its angle deflecting the spring by k dz(delta) = g(q) (the gravity torque,
        beyond the backlash gap): the link starts in equilibrium."""
        current = np.asarray(voltage) / self.motors.R
        if not self.elastic:
            return self.make_state(q, np.zeros(self.nv), current)
        q = np.asarray(q, dtype=float)
        if q.shape != (self.nq,):
            raise ConfigError(f"initial q must have {self.nq} entries, got shape {q.shape}")
        g = pin.computeGeneralizedGravity(self.model, self.data, q)
        delta = g / self._k
        if self._half_gap is not None:
            delta = delta + np.sign(g) * self._half_gap
        return self.make_state(q, np.zeros(self.nv), current, motor_angle=q + delta)

    def joint_angles(self, q: np.ndarray) -> np.ndarray:
        """Configurations q, shape (N, nq), as joint angles [rad], shape (N, nv): q itself for
        revolute/prismatic joints, else ``pin.difference`` from the neutral configuration."""
        if self.nq == self.nv:
            return q
        q0 = pin.neutral(self.model)
        return np.stack([pin.difference(self.model, q0, row) for row in q])

    def current(self, x: np.ndarray, voltage: np.ndarray) -> np.ndarray:
        """Motor currents [A]: the state's, or the reduced model's (V - K_b n w_m)/R (w_m = v
        for rigid gears)."""
        i = self.split(x)[2]
        if i is not None:
            return i.copy()
        return (voltage - self._kbn * self.rotor(x)[1]) / self._R

    def motor_torque(self, x: np.ndarray, voltage: np.ndarray) -> np.ndarray:
        """Joint-side torque from the motors on the rotor [N m]: n K_m i - n^2 B_m w_m (w_m = v
        for rigid gears)."""
        return self._gain * self.current(x, voltage) - self._visc * self.rotor(x)[1]

    def spring_torque(self, q, v, q_m, w_m) -> np.ndarray:
        """Torque the elastic transmission applies to the link [N m, joint side]:
        k dz(q_m - q) + d (w_m - v) in contact, 0 inside the backlash gap (arrays of any
        matching shape, last axis the joints)."""
        delta = q_m - q
        rate = w_m - v
        if self._half_gap is None:
            return self._k * delta + self._d * rate
        contact = np.abs(delta) >= self._half_gap  # always for a zero width
        return self._k * deadzone(delta, self._half_gap) + self._d * rate * contact

    # --- dynamics ------------------------------------------------------------------------
    def acceleration(
        self, t: float, x: np.ndarray, voltage: np.ndarray, substep_start: float | None = None
    ) -> np.ndarray:
        """Joint accelerations q'' [rad/s^2] at time t [s], state x, motor voltages [V] (ABA).

        ``substep_start`` [s] (default t) is the start of the RK4 sub-step that t lies in:
        switches (steps, model changes) are taken there, smooth torques at t."""
        if self.extended:
            return self._extended_derivative(t, x, voltage, substep_start)[self.nv : 2 * self.nv]
        q, v, _ = self.split(x)
        t0 = t if substep_start is None else substep_start
        tau = self.motor_torque(x, voltage) + self.disturbance.stage_torque(t0, t)
        if self.friction is not None:
            tau += self.friction.torque(v)
        model, data = self.model_at(t0) if self.change_times else (self.model, self.data)
        return pin.aba(model, data, q, v, tau, ABA_CONVENTION).copy()

    def derivative(
        self, t: float, x: np.ndarray, voltage: np.ndarray, substep_start: float | None = None
    ) -> np.ndarray:
        """Time derivative of the state in tangent coordinates: (v, q'', di/dt, w_m, w_m', z');
        see :meth:`acceleration` for ``substep_start``."""
        if self.extended:
            return self._extended_derivative(t, x, voltage, substep_start)
        q, v, i = self.split(x)
        dx = np.empty(self.nv * (3 if self.electrical else 2))
        dx[: self.nv] = v
        dx[self.nv : 2 * self.nv] = self.acceleration(t, x, voltage, substep_start)
        if i is not None:
            dx[2 * self.nv :] = (voltage - self._R * i - self._kbn * v) / self._L
        return dx

    def _extended_derivative(
        self, t: float, x: np.ndarray, voltage: np.ndarray, substep_start: float | None
    ) -> np.ndarray:
        """:meth:`derivative` with elastic joints and/or LuGre friction."""
        nq, nv = self.nq, self.nv
        q, v, i = self.split(x)
        t0 = t if substep_start is None else substep_start
        dx = np.empty(nv + self.nx - nq)
        dx[:nv] = v
        q_m, w_m = self.rotor(x)
        current = i if i is not None else (voltage - self._kbn * w_m) / self._R
        tau_motor = self._gain * current - self._visc * w_m
        if self.elastic:
            tau_s = self.spring_torque(q, v, q_m, w_m)
            tau = tau_s + self.disturbance.stage_torque(t0, t)
            j = self._iqm.start - nq + nv  # tangent offset of q_m
            dx[j : j + nv] = w_m
            dx[j + nv : j + 2 * nv] = (tau_motor - tau_s) / self._Jr
        else:
            tau = tau_motor + self.disturbance.stage_torque(t0, t)
        if self.lugre is not None:
            z = x[self._iz]
            z_rate = self.lugre.bristle_rate(v, z)
            tau += self.lugre.torque(v, z, z_rate)
            j = self._iz.start - nq + nv
            dx[j : j + nv] = z_rate
        elif self.friction is not None:
            tau += self.friction.torque(v)
        if i is not None:
            dx[2 * nv : 3 * nv] = (voltage - self._R * i - self._kbn * w_m) / self._L
        model, data = self.model_at(t0) if self.change_times else (self.model, self.data)
        dx[nv : 2 * nv] = pin.aba(model, data, q, v, tau, ABA_CONVENTION)
        return dx

    def linear_part(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The parts of the dynamics linear in the state x and the voltage V (nq == nv, no LuGre,
        no backlash): the tangent derivative is D x + DV V with the link accelerations added to
        the v rows, and the ABA input torque is T x + TV V + tau_ext (+ static friction).
        Shapes (nx, nx), (nx, nv), (nv, nx), (nv, nv)."""
        nv, nx = self.nv, self.nx
        if self.nq != nv or self.lugre is not None or self.backlash is not None:
            raise ConfigError("linear_part needs nq == nv, no LuGre friction and no backlash")
        I = np.eye(nv)
        vr, ir = slice(nv, 2 * nv), slice(2 * nv, 3 * nv)
        m = self.motors
        R, L = np.array(m.R), np.array(m.L)
        kbn = np.array(m.K_b * m.n)  # back-EMF per joint speed [V s / rad]
        D = np.zeros((nx, nx))
        DV = np.zeros((nx, nv))
        T = np.zeros((nv, nx))
        TV = np.zeros((nv, nv))
        D[:nv, vr] = I
        if not self.elastic:
            if self.electrical:
                D[ir, vr] = np.diag(-kbn / L)
                D[ir, ir] = np.diag(-R / L)
                DV[ir, :] = np.diag(1.0 / L)
                T[:, ir] = np.diag(m.torque_gain)
                T[:, vr] = np.diag(-m.viscous)
            else:
                T[:, vr] = np.diag(-(m.viscous + m.torque_gain * kbn / R))
                TV[:, :] = np.diag(m.torque_gain / R)
            return D, DV, T, TV
        qr, qm, wm = slice(0, nv), self._iqm, self._iwm
        Jr, k, d = self._Jr, self._k, self._d
        D[qm, wm] = I
        # rotor: J_r w_m' = n K_m i - n^2 B_m w_m - tau_s, tau_s = k (q_m - q) + d (w_m - v)
        if self.electrical:
            D[ir, wm] = np.diag(-kbn / L)
            D[ir, ir] = np.diag(-R / L)
            DV[ir, :] = np.diag(1.0 / L)
            D[wm, ir] = np.diag(m.torque_gain / Jr)
            D[wm, wm] = np.diag(-m.viscous / Jr)
        else:
            D[wm, wm] = np.diag(-(m.viscous + m.torque_gain * kbn / R) / Jr)
            DV[wm, :] = np.diag(m.torque_gain / R / Jr)
        D[wm, qm] += np.diag(-k / Jr)
        D[wm, qr] += np.diag(k / Jr)
        D[wm, wm] += np.diag(-d / Jr)
        D[wm, vr] += np.diag(d / Jr)
        T[:, qm], T[:, qr] = np.diag(k), np.diag(-k)
        T[:, wm], T[:, vr] = np.diag(d), np.diag(-d)
        return D, DV, T, TV

    def _advance(self, x: np.ndarray, dx: np.ndarray, dt: float) -> np.ndarray:
        """x (+) dt * dx, with q moved on the configuration manifold by ``pin.integrate``."""
        out = np.empty_like(x)
        nq, nv = self.nq, self.nv
        out[:nq] = pin.integrate(self.model, x[:nq], dt * dx[:nv])
        out[nq:] = x[nq:] + dt * dx[nv:]
        return out

    def rk4_step(self, t: float, x: np.ndarray, voltage: np.ndarray, h: float) -> np.ndarray:
        """One classical RK4 step of length h [s] from time t [s].

        The voltage is held. Smooth external torques are taken at the stage times t, t + h/2,
        t + h/2, t + h (so the step is fourth order under a sine torque); switches (steps, model
        changes) at t, so a step at t_s acts from the sub-step that starts at t_s, never inside
        the one that ends there.
        """
        th, t1 = t + 0.5 * h, t + h
        k1 = self.derivative(t, x, voltage, t)
        k2 = self.derivative(th, self._advance(x, k1, 0.5 * h), voltage, t)
        k3 = self.derivative(th, self._advance(x, k2, 0.5 * h), voltage, t)
        k4 = self.derivative(t1, self._advance(x, k3, h), voltage, t)
        return self._advance(x, (k1 + 2.0 * (k2 + k3) + k4) / 6.0, h)

    # --- signals -------------------------------------------------------------------------
    def load_torque(self, t: float, x: np.ndarray, acceleration: np.ndarray) -> np.ndarray:
        """Torque the gears transmit to the arm [N m, joint side]: M q'' + h - tau_ext - tau_f."""
        q, v, _ = self.split(x)
        model, data = self.model_at(t)
        tau = pin.rnea(model, data, q, v, acceleration)
        tau = tau - model.armature * acceleration - self.disturbance.torque(t)
        if self.lugre is not None:
            z = self.bristle(x)
            tau -= self.lugre.torque(v, z, self.lugre.bristle_rate(v, z))
        elif self.friction is not None:
            tau -= self.friction.torque(v)
        return tau

    def derived_signals(
        self,
        times: np.ndarray,
        states: np.ndarray,
        voltages: np.ndarray,
        accelerations: np.ndarray,
        compensation: np.ndarray | float,
    ) -> dict[str, np.ndarray]:
        """Signals that are functions of logged rows (N of them, at ``times`` [s]):

        - ``current`` [A]: the state's, or the reduced model's (V - K_b n v) / R;
        - ``tau_ext`` [N m]: the external torque at each time;
        - ``tau_load`` [N m, joint side]: M q'' + h - tau_ext - tau_f on the true arm, which by
          (M + A) q'' + h = tau_m + tau_ext + tau_f is tau_m - A q'' with the motor torque
          tau_m = n K_m i - n^2 B_m v;
        - ``dist_motor`` [N m, motor side]: (K_m / R) V_comp - tau_load / n, the torque the
          compensation voltages V_comp [V] (``compensation``, their sum) must cancel.

        With elastic joints ``tau_load`` is the transmitted torque tau_s (the same
        M q'' + h - tau_ext - tau_f, as the link has no armature), the currents follow the rotor
        speed, and there are also ``q_motor`` = theta_m / n [rad, joint side], ``dq_motor`` =
        omega_m / n [rad/s, joint side], ``thm`` = theta_m [rad, motor side] (the real rotor
        angle) and ``tau_spring`` = tau_s [N m]; with LuGre friction ``z_bristle`` [rad].
        """
        nq, nv = self.nq, self.nv
        vs = states[:, nq : nq + nv]
        extra = {}
        if self.elastic:
            q_m, w_m = states[:, self._iqm], states[:, self._iwm]
            speed = w_m
        else:
            speed = vs
        if self.electrical:
            current = states[:, nq + nv : nq + 2 * nv]
        else:
            current = (voltages - self._kbn * speed) / self._R
        if self.elastic:
            tau_load = self.spring_torque(states[:, :nq], vs, q_m, w_m)
            extra = {
                "q_motor": q_m,
                "dq_motor": w_m,
                "thm": q_m * self._n,
                "tau_spring": tau_load,
            }
        else:
            motor_torque = self._gain * current - self._visc * vs
            tau_load = motor_torque - np.array(self.model.armature) * accelerations
        if self.lugre is not None:
            extra["z_bristle"] = states[:, self._iz]
        tau_ext = sample_torque(self.disturbance, times, nv)
        comp_gain = np.array(self.motors.K_m / self.motors.R)
        return {
            "current": current,
            "tau_ext": tau_ext,
            "tau_load": tau_load,
            "dist_motor": comp_gain * compensation - tau_load / self._n,
            **extra,
        }

    def stepper(self, h: float, substeps: int = 1) -> RK4Stepper | ManifoldStepper:
        """The fast RK4 integrator of this plant with step h [s], for ``substeps`` sub-steps per
        control period (see :class:`RK4Stepper`, :func:`block_for`); LuGre friction, backlash
        and continuous joints take the general :class:`ManifoldStepper`."""
        if self.nq != self.nv or self.lugre is not None or self.backlash is not None:
            return ManifoldStepper(self, h)
        return RK4Stepper(self, h, block_for(self.nv, substeps))

    def energy(self, x: np.ndarray) -> float:
        """Mechanical energy [J]: arm kinetic + potential + rotor kinetic (armature) energy;
        with elastic joints the rotor's 1/2 J_r w_m^2 and the spring's 1/2 k dz(q_m - q)^2."""
        q, v, _ = self.split(x)
        ke = pin.computeKineticEnergy(self.model, self.data, q, v)
        pe = pin.computePotentialEnergy(self.model, self.data, q)
        if not self.elastic:
            return float(ke + pe + 0.5 * np.dot(self.model.armature * v, v))
        q_m, w_m = self.rotor(x)
        delta = q_m - q
        if self._half_gap is not None:
            delta = deadzone(delta, self._half_gap)
        rotor = 0.5 * np.dot(self._Jr * w_m, w_m)
        return float(ke + pe + rotor + 0.5 * np.dot(self._k * delta, delta))
