"""The true plant: a Pinocchio model driven through geared DC motors, integrated by fixed-step RK4
(the Pinocchio :class:`~notc_pin.sim.protocols.PlantBackend`).

State ``x = (q, v, i)``: joint positions q [rad] (nq), joint velocities v [rad/s] (nv) and motor
currents i [A] (nv; absent in the reduced model L -> 0, where i = (V - K_b n v) / R).

Dynamics (joint side), with A = diag(n^2 J_m) carried by ``model.armature``:
    (M(q) + A) q'' + h(q, q') = n K_m i - n^2 B_m q' + tau_ext(t) + tau_f(q')   (solved by ABA)
    L di/dt = V - R i - K_b n q'
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from notc_pin.errors import ConfigError
from notc_pin.models import MotorBank
from notc_pin.sim.disturbances import ExternalTorque, NoTorque
from notc_pin.sim.friction import JointFriction
from notc_pin.sim.steppers import ManifoldStepper, RK4Stepper, block_for, check_steps

__all__ = ["JointFriction", "ManifoldStepper", "Plant", "RK4Stepper", "block_for", "check_steps"]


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

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Names of the nv joints, in state order (the model has one DOF per joint)."""
        return tuple(self.model.names[1:])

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

    def initial_state(self, q, voltage) -> np.ndarray:
        """The arm at rest at q [rad] with the motor currents at their steady value V / R [A]
        under motor voltages V (none in the reduced model)."""
        return self.make_state(q, np.zeros(self.nv), np.asarray(voltage) / self.motors.R)

    def joint_angles(self, q: np.ndarray) -> np.ndarray:
        """Configurations q, shape (N, nq), as joint angles [rad], shape (N, nv): q itself for
        revolute/prismatic joints, else ``pin.difference`` from the neutral configuration."""
        if self.nq == self.nv:
            return q
        q0 = pin.neutral(self.model)
        return np.stack([pin.difference(self.model, q0, row) for row in q])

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
    def acceleration(
        self, t: float, x: np.ndarray, voltage: np.ndarray, substep_start: float | None = None
    ) -> np.ndarray:
        """Joint accelerations q'' [rad/s^2] at time t [s], state x, motor voltages [V] (ABA).

        ``substep_start`` [s] (default t) is the start of the RK4 sub-step that t lies in:
        switches (steps, model changes) are taken there, smooth torques at t."""
        q, v, _ = self.split(x)
        t0 = t if substep_start is None else substep_start
        tau = self.motor_torque(x, voltage) + self.disturbance.stage_torque(t0, t)
        if self.friction is not None:
            tau += self.friction.torque(v)
        model, data = self.model_at(t0) if self.change_times else (self.model, self.data)
        return pin.aba(model, data, q, v, tau).copy()

    def derivative(
        self, t: float, x: np.ndarray, voltage: np.ndarray, substep_start: float | None = None
    ) -> np.ndarray:
        """Time derivative of the state in tangent coordinates: (v, q'', di/dt); see
        :meth:`acceleration` for ``substep_start``."""
        q, v, i = self.split(x)
        dx = np.empty(self.nv * (3 if self.electrical else 2))
        dx[: self.nv] = v
        dx[self.nv : 2 * self.nv] = self.acceleration(t, x, voltage, substep_start)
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
        if self.friction is not None:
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
        """
        nq, nv = self.nq, self.nv
        vs = states[:, nq : nq + nv]
        if self.electrical:
            current = states[:, nq + nv :]
        else:
            current = (voltages - self._kbn * vs) / self._R
        motor_torque = self._gain * current - self._visc * vs
        tau_load = motor_torque - np.array(self.model.armature) * accelerations
        # (torque() may return a reused buffer: copy each row)
        tau_ext = np.array([self.disturbance.torque(t).copy() for t in times]).reshape(-1, nv)
        comp_gain = np.array(self.motors.K_m / self.motors.R)
        return {
            "current": current,
            "tau_ext": tau_ext,
            "tau_load": tau_load,
            "dist_motor": comp_gain * compensation - tau_load / self._n,
        }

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
