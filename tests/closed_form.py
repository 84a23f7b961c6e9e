"""Closed-form dynamics of the planar 2-link arm of uniform rods (independent of Pinocchio).

Convention of ``urdf/planar_2dof.urdf``: links along x, joint axes (0, -1, 0), world z up,
gravity -z. A rotation q about -y takes the link direction x to (cos q, 0, sin q): q = 0 is the
stretched horizontal arm and positive q lifts a link. The arm is thus an ordinary planar arm in
the x-z plane with absolute link angles q1 and q1 + q2, and potential energy

    V(q) = m1 g lc1 sin q1 + m2 g (a1 sin q1 + lc2 sin(q1 + q2)),

so g(q) = dV/dq is positive at q = 0 (the torque that holds the arm up).

Uniform rods: lc = a / 2, inertia about the COM, about the joint axis, I = m a^2 / 12.
Rotor inertia (armature) is NOT included; add diag(n^2 J_m) yourself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

G = 9.81


@dataclass(frozen=True)
class Arm:
    """Link lengths a [m] and masses m [kg] of a 2-link arm of uniform rods."""

    a1: float
    a2: float
    m1: float
    m2: float
    g: float = G

    @property
    def lc1(self) -> float:
        return self.a1 / 2.0

    @property
    def lc2(self) -> float:
        return self.a2 / 2.0

    @property
    def I1(self) -> float:
        return self.m1 * self.a1**2 / 12.0

    @property
    def I2(self) -> float:
        return self.m2 * self.a2**2 / 12.0


# Table I: controller's belief (inaccurate, the URDF) and the true plant (accurate).
NOMINAL = Arm(a1=0.25, a2=0.15, m1=1.95, m2=0.93)
TRUE = Arm(a1=0.35, a2=0.30, m1=2.3, m2=1.2)


def mass_matrix(arm: Arm, q) -> np.ndarray:
    """Joint-space inertia matrix M(q) [kg m^2] (no armature)."""
    c2 = np.cos(q[1])
    m2, a1, lc1, lc2 = arm.m2, arm.a1, arm.lc1, arm.lc2
    m11 = arm.I1 + arm.m1 * lc1**2 + arm.I2 + m2 * (a1**2 + lc2**2 + 2.0 * a1 * lc2 * c2)
    m12 = arm.I2 + m2 * (lc2**2 + a1 * lc2 * c2)
    m22 = arm.I2 + m2 * lc2**2
    return np.array([[m11, m12], [m12, m22]])


def coriolis(arm: Arm, q, v) -> np.ndarray:
    """Coriolis and centrifugal torques h(q, v) = C(q, v) v [N m]."""
    k = arm.m2 * arm.a1 * arm.lc2 * np.sin(q[1])
    v1, v2 = v
    return np.array([-k * (2.0 * v1 * v2 + v2**2), k * v1**2])


def gravity(arm: Arm, q) -> np.ndarray:
    """Gravity torques g(q) = dV/dq [N m] (positive at q = 0: they hold the arm up)."""
    c1 = np.cos(q[0])
    c12 = np.cos(q[0] + q[1])
    g = arm.g
    g2 = arm.m2 * arm.lc2 * g * c12
    g1 = (arm.m1 * arm.lc1 + arm.m2 * arm.a1) * g * c1 + g2
    return np.array([g1, g2])


def potential_energy(arm: Arm, q) -> float:
    """V(q) [J], zero with the arm horizontal."""
    s1 = np.sin(q[0])
    s12 = np.sin(q[0] + q[1])
    return float(arm.g * (arm.m1 * arm.lc1 * s1 + arm.m2 * (arm.a1 * s1 + arm.lc2 * s12)))


def kinetic_energy(arm: Arm, q, v) -> float:
    """0.5 v^T M(q) v [J] (no rotor energy)."""
    v = np.asarray(v, dtype=float)
    return float(0.5 * v @ mass_matrix(arm, q) @ v)


def inverse_dynamics(arm: Arm, q, v, a, armature=(0.0, 0.0)) -> np.ndarray:
    """(M(q) + diag(armature)) a + h(q, v) + g(q) [N m]."""
    M = mass_matrix(arm, q) + np.diag(armature)
    return M @ np.asarray(a, dtype=float) + coriolis(arm, q, v) + gravity(arm, q)


def forward_dynamics(arm: Arm, q, v, tau, armature=(0.0, 0.0)) -> np.ndarray:
    """q'' solving (M(q) + diag(armature)) q'' = tau - h(q, v) - g(q)."""
    M = mass_matrix(arm, q) + np.diag(armature)
    rhs = np.asarray(tau, dtype=float) - coriolis(arm, q, v) - gravity(arm, q)
    return np.linalg.solve(M, rhs)
