"""What :func:`~notc_pin.sim.simulate` needs from a plant and its integrator.

A plant backend is one class satisfying :class:`PlantBackend` whose ``stepper`` returns an object
satisfying :class:`Stepper`; :class:`~notc_pin.sim.Plant` (Pinocchio) is the reference one.

State layout, shared by every backend: ``x = (q, v, i, ...)`` with joint positions q [rad] (nq),
joint velocities v [rad/s] (nv) and motor currents i [A] (nv, present only if ``electrical``),
then any states of the backend's own (the Pinocchio plant's rotor angles and speeds of elastic
joints, LuGre bristle deflections).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from notc_pin.models import MotorBank


@runtime_checkable
class Stepper(Protocol):
    """Fixed-step integrator of a plant over one control period, voltage held.

    Attributes:
        x: the state (written by ``set_state``, updated in place by ``advance``), shape (nx,).
        voltage: motor voltages [V] held over ``advance``; the caller writes into it, shape (nv,).
        start_acceleration: joint accelerations q'' [rad/s^2] at the start time of the last
            ``advance``, shape (nv,).
        h: integration step [s].
    """

    x: np.ndarray
    voltage: np.ndarray
    start_acceleration: np.ndarray
    h: float

    def set_state(self, x: np.ndarray) -> None:
        """Copy state x into ``self.x``."""

    def advance(self, t: float, steps: int) -> None:
        """``steps`` sub-steps of h from time t [s] with ``self.voltage`` held."""


@runtime_checkable
class PlantBackend(Protocol):
    """The true plant as the simulation loop sees it.

    Attributes:
        nq, nv, nx: sizes of q, v and the state x.
        electrical: True if the state carries the motor currents (L > 0).
        motors: the true motors, one per joint (gear ratios n give the motor-side signals).
        joint_names: names of the nv joints, in state order.
    """

    nq: int
    nv: int
    nx: int
    electrical: bool
    motors: MotorBank

    @property
    def joint_names(self) -> tuple[str, ...]: ...

    def make_state(self, q, v=None, current=None) -> np.ndarray:
        """State from q [rad], v [rad/s] (default 0) and currents [A] (default 0)."""

    def initial_state(self, q: np.ndarray, voltage: np.ndarray) -> np.ndarray:
        """The arm at rest at q [rad] with the currents at their steady value under voltage [V]."""

    def stepper(self, h: float, substeps: int = 1) -> Stepper:
        """An integrator with step h [s] for control periods of ``substeps`` steps."""

    def acceleration(self, t: float, x: np.ndarray, voltage: np.ndarray) -> np.ndarray:
        """Joint accelerations q'' [rad/s^2] at time t [s], state x, motor voltages [V]."""

    def joint_angles(self, q: np.ndarray) -> np.ndarray:
        """Rows of configurations (N, nq) as joint angles [rad] (N, nv)."""

    def derived_signals(
        self,
        times: np.ndarray,
        states: np.ndarray,
        voltages: np.ndarray,
        accelerations: np.ndarray,
        compensation: np.ndarray,
    ) -> dict[str, np.ndarray]:
        """Logged signals that are functions of the logged rows: ``current`` [A], ``tau_ext``,
        ``tau_load`` [N m, joint side] and ``dist_motor`` [N m, motor side], each (N, nv)."""


class RK4Plant(PlantBackend, Protocol):
    """What the RK4 steppers of :mod:`notc_pin.sim.steppers` need of a plant beyond
    :class:`PlantBackend`: the external torque, the joint friction, the models in force and one
    RK4 step (the Pinocchio :class:`~notc_pin.sim.plant.Plant` has them)."""

    disturbance: object
    friction: object

    def model_at(self, t: float):
        """(model, data) of the true arm in force at time t [s]."""

    def constant_on(self, t0: float, t1: float) -> bool:
        """True if the inputs are the same at every time in ``[t0, t1]`` [s]."""

    def rk4_step(self, t: float, x: np.ndarray, voltage: np.ndarray, h: float) -> np.ndarray:
        """One classical RK4 step of length h [s] from time t [s]."""

    def linear_part(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(D, DV, T, TV): tangent derivative D x + DV V (+ accelerations on the v rows), ABA
        input torque T x + TV V (+ external torque and static friction)."""
