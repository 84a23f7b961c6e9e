"""Fixed-step RK4 integrators of the Pinocchio :class:`~notc_pin.sim.plant.Plant` (both satisfy
:class:`~notc_pin.sim.protocols.Stepper`), and the sub-step bookkeeping of a control period."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from notc_pin.errors import ConfigError, check_positive
from notc_pin.sim.protocols import RK4Plant


class RK4Stepper:
    """Classical RK4 of a :class:`~notc_pin.sim.plant.Plant` with the voltage held, at one Python-level cost per stage.

    Everything in the state derivative except the accelerations is linear in the state, the held
    voltage V and the external torque (:meth:`Plant.linear_part`): q' = v, L i' = V - R i - K_b n v,
    and the ABA input torque tau = n K_m i - n^2 B_m v + tau_ext (reduced model:
    i = (V - K_b n v) / R); with elastic joints also the rotor's J_r w_m' = n K_m i - n^2 B_m w_m
    - tau_s and tau = tau_s + tau_ext, tau_s = k (q_m - q) + d (w_m - v). So the inputs of
    every RK4 stage (q_j, v_j, tau_j) of a block of ``block`` sub-steps, and the state after the
    block, are *fixed* linear maps of one work vector

        z = [x (nx) | V (nv) | tau_ext at each stage (S nv) | ABA outputs a_1..a_S (S nv)],

    S = 4 ``block`` stages. The maps are built once; a stage is one ``np.dot`` into a
    preallocated buffer, one ``pin.aba`` on views of it and one slice copy of the accelerations
    into z; the state is updated once per block. The result equals :meth:`Plant.rk4_step` up to
    floating-point rounding (sums are ordered differently). As in :meth:`Plant.rk4_step`,
    smooth external torques are taken at the stage times t, t + h/2, t + h/2, t + h (fourth
    order), switches (steps, model changes) at the start of each sub-step.

    Args:
        plant: the plant (needs nq == nv: revolute/prismatic joints, where ``pin.integrate`` is
            q + dq; no LuGre friction, no backlash: they are not linear).
        h: RK4 step [s].
        block: sub-steps folded into one set of maps (default 1); ``advance`` needs a multiple
            of it. Folding a control period's sub-steps saves one product per sub-step, worth it
            where the maps stay small (:func:`block_for`).
    """

    def __init__(self, plant: RK4Plant, h: float, block: int | None = None) -> None:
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
        vr = slice(nv, 2 * nv)
        D, DV, T, TV = plant.linear_part()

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
        interval (:meth:`Plant.constant_on`) and there is no joint friction; otherwise the torque
        is taken at every stage time (:meth:`ExternalTorque.stage_torque`) and the model at each
        sub-step start. Afterwards ``self.x`` is the new state and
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
                stage_torque = p.disturbance.stage_torque
                for (Udot, u, uq, uv, ut, av), (b, c), e in zip(
                    stages, self._stage_times, self.tau_ext, strict=True
                ):
                    t0 = t + (n + b) * h  # start of this stage's sub-step, as in rk4_step
                    e[...] = stage_torque(t0, t0 + c)
                    model, data = p.model_at(t0)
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

    def __init__(self, plant: RK4Plant, h: float) -> None:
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
