"""The true plant: a Pinocchio model driven through geared DC motors, integrated by fixed-step RK4.

State ``x = (q, v, i)``: joint positions q [rad] (nq), joint velocities v [rad/s] (nv) and motor
currents i [A] (nv; absent in the reduced model L -> 0, where i = (V - K_b n v) / R).

Dynamics (joint side, DESIGN.md s.2), with A = diag(n^2 J_m) carried by ``model.armature``:
    (M(q) + A) q'' + h(q, q') = n K_m i - n^2 B_m q' + tau_ext(t)      (solved by ABA)
    L di/dt = V - R i - K_b n q'
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .actuators import MotorBank
from .disturbances import ExternalTorque, NoTorque
from .errors import ConfigError, check_positive


class Plant:
    """True robot + motors + external torques.

    Args:
        model: the true Pinocchio model (copied; its armature is set to n^2 J_m of ``motors``).
        motors: the true motors, one per joint.
        disturbance: external joint torque [N m]; none if omitted.
        electrical: integrate the current (full model) or use the reduced model L -> 0.
    """

    def __init__(
        self,
        model: pin.Model,
        motors: MotorBank,
        disturbance: ExternalTorque | None = None,
        electrical: bool = True,
    ) -> None:
        motors.check_size(model.nv, "true model")
        self.model = pin.Model(model)
        self.model.armature = np.array(motors.armature, dtype=float)
        self.data = self.model.createData()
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
        return pin.aba(self.model, self.data, q, v, tau).copy()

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
        """One classical RK4 step of length h [s] with the voltage held constant."""
        k1 = self.derivative(t, x, voltage)
        k2 = self.derivative(t + 0.5 * h, self._advance(x, k1, 0.5 * h), voltage)
        k3 = self.derivative(t + 0.5 * h, self._advance(x, k2, 0.5 * h), voltage)
        k4 = self.derivative(t + h, self._advance(x, k3, h), voltage)
        return self._advance(x, (k1 + 2.0 * (k2 + k3) + k4) / 6.0, h)

    # --- signals -------------------------------------------------------------------------
    def load_torque(self, t: float, x: np.ndarray, acceleration: np.ndarray) -> np.ndarray:
        """Torque the gears transmit to the arm [N m, joint side]: M q'' + h - tau_ext."""
        q, v, _ = self.split(x)
        tau = pin.rnea(self.model, self.data, q, v, acceleration)
        return tau - self.model.armature * acceleration - self.disturbance.torque(t)

    def energy(self, x: np.ndarray) -> float:
        """Mechanical energy [J]: arm kinetic + potential + rotor kinetic (armature) energy."""
        q, v, _ = self.split(x)
        ke = pin.computeKineticEnergy(self.model, self.data, q, v)
        pe = pin.computePotentialEnergy(self.model, self.data, q)
        return float(ke + pe + 0.5 * np.dot(self.model.armature * v, v))


def check_steps(Ts: float, h: float) -> int:
    """Number of plant sub-steps per control period; Ts must be an integer multiple of h."""
    Ts = check_positive("Ts (control period, s)", Ts)
    h = check_positive("h (integration step, s)", h)
    m = round(Ts / h)
    if m < 1 or abs(m * h - Ts) > 1e-9 * Ts:
        raise ConfigError(f"Ts={Ts} s must be an integer multiple of h={h} s (Ts/h = {Ts / h:g})")
    return m
