"""Linearised sampled closed loop: the one-control-period map of the real code, by finite
differences, and its spectrum.

z_k = (plant state x_k = (q, q', i), controller state c_k) and z_{k+1} = F(z_k): the controller's
``step`` at t_k from (q_k, q'_k) with state c_k (giving V_k and c_{k+1}), then the plant's RK4
stepper over Ts with V_k held. At rest on a constant reference the Jacobian dF/dz has its
eigenvalues inside the unit circle iff the sampled loop is locally stable, except for *neutral*
controller directions: d c with dF/dz (0, dc) = (0, dc) (they move nothing and nothing moves them,
e.g. NOTC's hidden weights while W2 = 0, Slotine-Li parameters gravity does not see). Those span
an invariant subspace on which F is the identity; they are factored out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from notc_pin.control import Controller
from notc_pin.sim.plant import Plant, check_steps


@dataclass(frozen=True)
class Linearisation:
    """Jacobian ``A`` of the one-period map at ``z0``; the first ``n_plant`` entries of z are
    the plant state. ``rest``: orthonormal basis (columns, full z) of the complement of the
    neutral directions (plant state and the controller directions that are not neutral)."""

    A: np.ndarray
    z0: np.ndarray
    n_plant: int
    rest: np.ndarray

    @property
    def n_neutral(self) -> int:
        return self.A.shape[0] - self.rest.shape[1]

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of A without the neutral directions N (A N = N: in the orthonormal basis
        [R, N], A is block lower triangular with the identity on N, so eig(A) = eig(R^T A R)
        and ones)."""
        R = self.rest
        return np.linalg.eigvals(R.T @ self.A @ R)

    def radius(self) -> float:
        """Spectral radius without the neutral directions (< 1: stable)."""
        ev = self.eigenvalues()
        return float(np.max(np.abs(ev))) if ev.size else 0.0


def _rest(Vc: np.ndarray, Cc: np.ndarray, tol: float) -> np.ndarray:
    """Orthonormal basis of the complement of the neutral controller directions dc, those with
    Vc dc = 0 (no voltage change) and Cc dc = dc (carried over unchanged): the right singular
    vectors of M = [Vc; Cc - I] above ``tol`` x max(1, max |M|). Columns of M that vanish to
    that tolerance (neutral coordinates, e.g. NOTC's hidden weights) are set aside first."""
    nc = Cc.shape[0]
    if nc == 0:
        return np.zeros((0, 0))
    M = np.vstack([Vc, Cc - np.eye(nc)])
    scale = max(1.0, float(np.abs(M).max()))
    live = np.flatnonzero(np.abs(M).max(axis=0) > tol * scale)
    out = np.zeros((nc, 0))
    if live.size:
        _, s, vt = np.linalg.svd(M[:, live], full_matrices=False)
        keep = vt[s > tol * scale].T
        out = np.zeros((nc, keep.shape[1]))
        out[live] = keep
    return out


def linearise(
    plants: Plant | list[Plant],
    controller: Controller,
    q: np.ndarray,
    Ts: float,
    h: float,
    rel_step: float = 1e-6,
    t0: float = 0.0,
    tol: float = 1e-7,
) -> Linearisation | list[Linearisation]:
    """The Jacobian of the one-period map at rest at ``q`` [rad] (central differences), for
    one plant or each of a list (the controller's Jacobian is computed once).

    The map is split as the controller's (q, q', c) -> (V, c') and the plant's (x, V) -> x'
    (RK4 over Ts with V held), so A = [[X_x + X_V V_x, X_V V_c], [C_x, C_c]]. The controller
    must follow a reference constant at ``q`` from ``t0`` [s] on (each evaluation is one further
    control period, t0 + k Ts, so rate-based states like an integrator see dt = Ts). Start:
    the controller reset, one step at t0 at rest, the current at V / R (electrical model).
    Neutral directions: tolerance ``tol`` relative to the largest Jacobian entry.
    """
    single = isinstance(plants, Plant)
    plants = [plants] if single else list(plants)
    m = check_steps(Ts, h)
    p0 = plants[0]
    nq, nv = p0.nq, p0.nv
    q = np.asarray(q, dtype=float)
    controller.reset()
    V0 = np.array(controller.step(t0, q.copy(), np.zeros(nv)))
    c0 = controller.get_state()
    nc = c0.size
    clock = {"k": 0}

    def G(y: np.ndarray) -> np.ndarray:  # (q, v, c) -> (V, c')
        clock["k"] += 1
        controller.set_state(y[nq + nv :])
        V = np.array(controller.step(t0 + clock["k"] * Ts, y[:nq].copy(), y[nq : nq + nv].copy()))
        return np.concatenate([V, controller.get_state()])

    y0 = np.concatenate([q, np.zeros(nv), c0])
    Jc = _jacobian(G, y0, rel_step)  # (nv + nc, nq + nv + nc)
    controller.reset()
    Vy, Cy = Jc[:nv], Jc[nv:]
    rest_c = _rest(Vy[:, nq + nv :], Cy[:, nq + nv :], tol)
    out = []
    for plant in plants:
        x0 = plant.make_state(q, np.zeros(nv), V0 / plant.motors.R if plant.electrical else None)
        nx = x0.size
        stepper = plant.stepper(h, m)

        def P(u: np.ndarray, nx=nx, stepper=stepper) -> np.ndarray:  # (x, V) -> x'
            stepper.set_state(u[:nx])
            stepper.voltage[...] = u[nx:]
            stepper.advance(t0, m)
            return np.array(stepper.x)

        Jp = _jacobian(P, np.concatenate([x0, V0]), rel_step)
        Xx, XV = Jp[:, :nx], Jp[:, nx:]
        Vx = np.zeros((nv, nx))
        Vx[:, : nq + nv] = Vy[:, : nq + nv]
        Cx = np.zeros((nc, nx))
        Cx[:, : nq + nv] = Cy[:, : nq + nv]
        A = np.block([[Xx + XV @ Vx, XV @ Vy[:, nq + nv :]], [Cx, Cy[:, nq + nv :]]])
        R = np.zeros((nx + nc, nx + rest_c.shape[1]))
        R[:nx, :nx] = np.eye(nx)
        R[nx:, nx:] = rest_c
        out.append(Linearisation(A, np.concatenate([x0, c0]), nx, R))
    return out[0] if single else out


def _jacobian(f, y0: np.ndarray, rel_step: float) -> np.ndarray:
    """Central differences, step rel_step x max(1, |y0_i|)."""
    cols = []
    with np.errstate(over="ignore", invalid="ignore"):
        for i in range(y0.size):
            d = rel_step * max(1.0, abs(y0[i]))
            yp, ym = y0.copy(), y0.copy()
            yp[i] += d
            ym[i] -= d
            cols.append((f(yp) - f(ym)) / (2.0 * d))
    return np.array(cols).T
