"""Fixed-step RK4 integrators of the Pinocchio :class:`~notc_pin.sim.plant.Plant` (both satisfy
:class:`~notc_pin.sim.protocols.Stepper`), and the sub-step bookkeeping of a control period."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from notc_pin.errors import ConfigError, check_positive
from notc_pin.sim.protocols import RK4Plant

#: Velocity dimensions of one side-by-side model of a batch's arms at most: Pinocchio's Data
#: holds nv^3 tensors (second-order derivatives), 2 MB at nv = 32, 1 GB at nv = 512.
SIDE_BY_SIDE_NV = 32

#: The frame convention of every ABA call of the plant: the one ``pinocchio.abaInParallel`` uses,
#: so a run of a batch and the same run alone compute the same accelerations to the bit.
ABA_CONVENTION = pin.Convention.WORLD


class RK4Maps:
    """The fixed linear maps of :class:`RK4Stepper` for one plant (see there): per RK4 stage of a
    block of ``block`` sub-steps, the map U (3 nv, nz) from the work vector z to that stage's ABA
    inputs (q, v, tau), and the map (nx, nz) from z to the state after the block.

    Layout of z: ``[x (nx) | V (nv) | e_1 a_1 | e_2 a_2 | ... | e_S a_S]`` (nv each), S = 4 block,
    e_j the external torque at stage j, a_j its ABA output. Stage j's inputs depend on x, V,
    e_j and a_1..a_(j-1) only, a prefix of z: ``stage_maps[j]`` is U restricted to its first
    ``stage_columns[j]`` columns (the rest are zero). ``iV`` and ``iE`` are the offsets of V and
    of e_1; ``stage_rows[j]`` the offset of a_j; ``stage_times[j]`` its (sub-step index,
    offset [s])."""

    def __init__(self, plant: RK4Plant, h: float, block: int | None = None) -> None:
        if plant.nq != plant.nv:
            raise ConfigError(
                f"the RK4 stepper needs nq == nv (revolute/prismatic joints); "
                f"the model has nq={plant.nq}, nv={plant.nv}"
            )
        self.h = h = check_positive("h (integration step, s)", h)
        nv, nx = plant.nv, plant.nx
        B = 1 if block is None else int(block)
        if B < 1:
            raise ConfigError(f"RK4Stepper.block must be >= 1, got {block}")
        S = 4 * B
        self.nv, self.nx, self.block, self.n_stages = nv, nx, B, S
        self.iV, self.iE = iV, iE = nx, nx + nv
        self.nz = nz = iE + 2 * S * nv
        I = np.eye(nv)
        vr = slice(nv, 2 * nv)
        D, DV, T, TV = plant.linear_part()

        def select(start: int, rows: int) -> np.ndarray:
            P = np.zeros((rows, nz))
            P[:, start : start + rows] = np.eye(rows)
            return P

        PV = select(iV, nv)
        X = select(0, nx)  # state at the start of the current sub-step, as a map of z
        self.stage_maps, self.stage_rows, self.stage_times = [], [], []
        self.stage_columns = []
        coef = (0.5 * h, 0.5 * h, h)
        for b in range(B):
            Xs, K = X, []
            for j in range(4):
                g = 4 * b + j
                e0 = iE + 2 * g * nv  # e_g, then a_g
                U = np.vstack([Xs[: 2 * nv], T @ Xs + TV @ PV + select(e0, nv)])
                a0 = e0 + nv
                if np.any(U[:, a0:]):  # would be a bug in the maps: stage g needs a later value
                    raise AssertionError("an RK4 stage map reaches beyond its prefix")
                self.stage_maps.append(np.ascontiguousarray(U[:, :a0]))
                self.stage_columns.append(a0)
                self.stage_rows.append(a0)
                self.stage_times.append((b, (0.0, 0.5 * h, 0.5 * h, h)[j]))
                Kj = D @ Xs + DV @ PV
                Kj[vr, a0 : a0 + nv] += I  # v' = a_j
                K.append(Kj)
                if j < 3:
                    Xs = X + coef[j] * Kj
            X = X + (h / 6.0) * (K[0] + 2.0 * K[1] + 2.0 * K[2] + K[3])
        self.final = X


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
    preallocated buffer and one ``pinocchio.abaInParallel`` of one run on views of it, which
    writes the accelerations straight into z (the same ABA as ``pin.aba`` in the WORLD convention,
    :data:`ABA_CONVENTION`, without the allocation of its return value); the state is updated once
    per block. The result equals :meth:`Plant.rk4_step` up to floating-point rounding (sums are
    ordered differently). As in :meth:`Plant.rk4_step`, smooth external torques are taken at the
    stage times t, t + h/2, t + h/2, t + h (fourth order), switches (steps, model changes) at the
    start of each sub-step.

    Args:
        plant: the plant (needs nq == nv: revolute/prismatic joints, where ``pin.integrate`` is
            q + dq; no LuGre friction, no backlash: they are not linear).
        h: RK4 step [s].
        block: sub-steps folded into one set of maps (default 1); ``advance`` needs a multiple
            of it. Folding a control period's sub-steps saves one product per sub-step, worth it
            where the maps stay small (:func:`block_for`).
    """

    def __init__(self, plant: RK4Plant, h: float, block: int | None = None) -> None:
        self.plant = plant
        maps = RK4Maps(plant, h, block)
        self.maps = maps
        self.h, self.block, self.n_stages = maps.h, maps.block, maps.n_stages
        self.nv, self.nx = plant.nv, plant.nx
        self.z = np.zeros(maps.nz)
        # views of z that the simulation writes into
        self.x = self.z[: maps.nx]
        self.voltage = self.z[maps.iV : maps.iE]
        pairs = self.z[maps.iE :].reshape(maps.n_stages, 2, plant.nv)
        self.tau_ext = pairs[:, 0]  # per stage
        self.accelerations = pairs[:, 1]  # a_1 .. a_S of the last block
        nv = plant.nv
        # one pool of one model/data per true model: abaInParallel of one run (columns (nv, 1))
        models = getattr(plant, "models", None) or [plant.model_at(0.0)[0]]
        self._pools = {id(m): pin.ModelPool(m, 1) for m in models}
        self._general_stages = []
        for U, a0 in zip(maps.stage_maps, maps.stage_rows, strict=True):
            u = np.zeros(3 * nv)
            av = self.z[a0 : a0 + nv]
            # the bound ``U.dot`` is the cheapest call of the product into u; (nv, 1) column
            # views of u and z are what abaInParallel reads and writes without a copy
            cols = (u[:nv, None], u[nv : 2 * nv, None], u[2 * nv :, None], av[:, None])
            self._general_stages.append((U.dot, self.z[:a0], u, u[nv : 2 * nv], u[2 * nv :], cols))
        # per true model, each stage as (product, its input, its output, the arguments of its
        # abaInParallel call): a prebuilt argument tuple is the cheapest way to make the call
        self._plans = {
            key: [
                (Udot, zp, u, (1, pool, *cols)) for Udot, zp, u, _, _, cols in self._general_stages
            ]
            for key, pool in self._pools.items()
        }
        self._stage_times = maps.stage_times
        self._final = maps.final
        self._xnew = np.zeros(maps.nx)
        self.start_acceleration = np.zeros(nv)
        # what advance() need not ask again each period: no model changes, no friction
        self._fixed_model = not getattr(plant, "change_times", True)
        self._key0 = id(plant.model_at(0.0)[0])
        self._pool0 = self._pools[self._key0]
        self._held = None  # the read-only torque array last copied into tau_ext (see advance)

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
        fric = p.friction
        t1 = t + steps * h + 1e-12
        if self._fixed_model:  # Plant.constant_on is then the torque's alone
            general = fric is not None or not p.disturbance.constant_on(t, t1)
            key = self._key0
        else:
            general = fric is not None or not p.constant_on(t, t1)
            key = id(p.model_at(t)[0])
        pool = self._pools[key]
        if not general:
            tq = p.disturbance.torque(t)
            # a read-only array (a step's value, zeros) cannot have changed since it was copied
            if tq is not self._held or tq.flags.writeable:
                self.tau_ext[:] = tq
                self._held = None if tq.flags.writeable else tq
        else:
            self._held = None  # the stage torques overwrite tau_ext
        aba = pin.abaInParallel
        final_dot, xnew, x = self._final.dot, self._xnew, self.x
        # (``a[...] = b`` is the cheapest way to copy into a small preallocated array)
        for n in range(0, steps, B):
            if general:
                stage_torque = p.disturbance.stage_torque
                for (Udot, zp, u, uv, ut, cols), (b, c), e in zip(
                    self._general_stages, self._stage_times, self.tau_ext, strict=True
                ):
                    t0 = t + (n + b) * h  # start of this stage's sub-step, as in rk4_step
                    e[...] = stage_torque(t0, t0 + c)
                    if not self._fixed_model:
                        pool = self._pools[id(p.model_at(t0)[0])]
                    Udot(zp, u)
                    if fric is not None:
                        ut += fric.torque(uv)
                    aba(1, pool, *cols)
            else:
                for Udot, zp, u, args in self._plans[key]:
                    Udot(zp, u)  # u = U z: this stage's (q, v, tau)
                    aba(*args)  # a_j into z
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


def group_by(items, key) -> list[tuple[object, np.ndarray | slice]]:
    """Items grouped by equal ``key(item)``: (first item of the group, its indices); a group
    holding every item gets ``slice(None)`` (indexing it makes views, not copies)."""
    groups: list[tuple[object, object, list[int]]] = []
    for i, item in enumerate(items):
        k = key(item)
        for g in groups:
            if g[1] is k or _same(g[1], k):
                g[2].append(i)
                break
        else:
            groups.append((item, k, [i]))
    if len(groups) == 1:
        return [(groups[0][0], slice(None))]
    return [(first, np.array(idx)) for first, _, idx in groups]


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.shape(a) == np.shape(b) and bool(np.array_equal(a, b))
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return bool(a == b)


def _pickled(obj) -> bytes | object:
    """A comparable fingerprint of a plain Python object (its pickle), else the object."""
    import pickle

    try:
        return pickle.dumps(obj)
    except Exception:  # not picklable: only the object itself is equal to it
        return obj


def _model_key(p) -> tuple:
    """What runs sharing one ABA call of a batch share: the true models and their schedule."""
    return (tuple(p.models), tuple(p.change_times))


def _friction_key(p) -> bytes | object:
    """What runs sharing one friction call of a batch share."""
    return _pickled(p.friction)


def batch_order(plants) -> list[int]:
    """An order of ``plants`` (indices) in which the runs of :class:`BatchRK4Stepper` that share
    a true model, and within those a friction law, are neighbours: each such group is then
    one contiguous block of the batch's arrays (views, no gathering per RK4 stage). Stable: the
    groups in order of first appearance, the runs of a group in their order. Every run's
    result is the same in any order (a run's arithmetic never involves another run)."""
    rank_model, rank_friction = _ranks(plants, _model_key), _ranks(plants, _friction_key)
    return sorted(range(len(plants)), key=lambda i: (rank_model[i], rank_friction[i]))


def _ranks(items, key) -> list[int]:
    """Per item, the index of its :func:`group_by` group."""
    ranks = [0] * len(items)
    for g, (_, idx) in enumerate(group_by(items, key)):
        for i in range(len(items))[idx] if isinstance(idx, slice) else idx:
            ranks[int(i)] = g
    return ranks


def _block(idx, B: int) -> slice | np.ndarray:
    """A group's indices as a slice when they are one contiguous block (indexing makes views)."""
    if isinstance(idx, slice):
        return slice(0, B)
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + idx.size)
    return idx


def _size(idx, B: int) -> int:
    return len(range(B)[idx]) if isinstance(idx, slice) else int(idx.size)


def batch_refusal(plant: RK4Plant) -> str | None:
    """Why ``plant`` cannot advance in a batch, or None (the batch needs the linear-map RK4)."""
    if plant.nq != plant.nv:
        return "continuous joints (nq != nv)"
    if getattr(plant, "lugre", None) is not None:
        return "LuGre friction"
    if getattr(plant, "backlash", None) is not None:
        return "backlash"
    return None


class BatchRK4Stepper:
    """:class:`RK4Stepper` for B runs advancing in lockstep, one plant per run: state and work
    vectors become rows of arrays (B, nx) and (B, nz); a stage is one matrix-vector product per
    run (the one :class:`RK4Stepper` makes) and one ABA call per group of runs sharing a true
    model, ``pinocchio.abaInParallel`` over a ``ModelPool``; runs with a model of their own go
    through :func:`side_by_side` models of at most :data:`SIDE_BY_SIDE_NV` velocity dimensions,
    one ``abaInParallel`` of one column each. The maps are those of :class:`RK4Maps` (shared
    when the runs' linear parts agree, else one per run); the external torques, friction and
    model changes are taken per run as in :class:`RK4Stepper`, held over a control period when
    they do not change in it. A group that is one block of rows (:func:`batch_order`, which
    :func:`~notc_pin.sim.loop.simulate_batch` applies) is called on views of the work arrays;
    other groups gather their rows.

    Attributes as :class:`RK4Stepper` (``x`` (B, nx), ``voltage`` (B, nv),
    ``start_acceleration`` (B, nv)).

    Args:
        plants: the runs' plants: the same sizes and state layout; each needs the linear-map
            RK4 (:func:`batch_refusal`).
        h: RK4 step [s].
        block: as :class:`RK4Stepper`.
        threads: threads of ``abaInParallel`` (1: batches are spread over processes instead).
    """

    def __init__(self, plants, h: float, block: int | None = None, threads: int = 1) -> None:
        first = plants[0]
        for p in plants:
            why = batch_refusal(p)
            if why is not None:
                raise ConfigError(f"{why} does not run in a batch; run such runs one by one")
            if (p.nq, p.nv, p.nx, p.electrical, p.elastic) != (
                first.nq,
                first.nv,
                first.nx,
                first.electrical,
                first.elastic,
            ):
                raise ConfigError("the plants of a batch must have the same sizes and state layout")
        self.plants = list(plants)
        self.B = B = len(plants)
        self.threads = int(threads)
        self.nv, self.nx = nv, nx = first.nv, first.nx
        linear = group_by(plants, lambda p: tuple(p.linear_part()))
        maps = [RK4Maps(p, h, block) for p, _ in linear]
        m = maps[0]
        self.maps, self.h, self.block, self.n_stages = m, m.h, m.block, m.n_stages
        self.Z = np.zeros((B, m.nz))
        self.x = self.Z[:, :nx]
        self.voltage = self.Z[:, m.iV : m.iE]
        pairs = self.Z[:, m.iE :].reshape(B, m.n_stages, 2, nv)
        self.tau_ext, self.accelerations = pairs[:, :, 0], pairs[:, :, 1]
        self._u = np.zeros((B, 3 * nv))
        self._xnew = np.zeros((B, nx))
        self.start_acceleration = np.zeros((B, nv))
        # products (B or 1, rows, nz) @ (B, nz, 1): one matrix-vector product per run, the one
        # RK4Stepper computes (a (B, nz) @ (nz, rows) product would round differently)
        if len(linear) == 1:
            self._stage_maps = [U[None] for U in m.stage_maps]
            self._final = m.final[None]
        else:  # a set per run
            per_run = np.empty(B, dtype=int)
            for g, (_, idx) in enumerate(linear):
                per_run[idx] = g
            self._stage_maps = [
                np.stack([maps[g].stage_maps[j] for g in per_run]) for j in range(m.n_stages)
            ]
            self._final = np.stack([maps[g].final for g in per_run])
        self._stage_rows, self._stage_times = m.stage_rows, m.stage_times
        u = self._u
        self._z_all, self._xnew_col = self.Z[:, :, None], self._xnew[:, :, None]
        self._u_col = u[:, :, None]
        self._abi = (u[:, :nv].T, u[:, nv : 2 * nv].T, u[:, 2 * nv :].T)  # (nv, B) views
        # per stage: the prefix of z it reads, as columns (B, a0, 1), where its a_j goes, and
        # that place as the (nv, B) view abaInParallel writes into
        self._stage_io = []
        for Mj, a0 in zip(self._stage_maps, self._stage_rows, strict=True):
            out = self.Z[:, a0 : a0 + nv]
            self._stage_io.append((Mj, self.Z[:, :a0, None], out, out.T))
        # runs sharing a true model (schedule of models and change times): a pool per model;
        # a group that is one block of rows (see batch_order) calls abaInParallel on views,
        # with its arguments prebuilt per model and stage, other groups gather their rows
        self._models, alone = [], []
        model_groups = [(p, _block(idx, B)) for p, idx in group_by(plants, _model_key)]
        singles = sum(1 for _, idx in model_groups if _size(idx, B) == 1)
        for p, idx in model_groups:
            size = _size(idx, B)
            if size > 1 or singles == 1:  # (one run of its own: a group of one, no gathering)
                n_threads = max(1, min(self.threads, size))
                pools = [pin.ModelPool(model, n_threads) for model in p.models]
                plans = None
                if isinstance(idx, slice):
                    cols = [c[:, idx] for c in self._abi]
                    plans = [
                        [(n_threads, pool, *cols, out_t[:, idx]) for *_, out_t in self._stage_io]
                        for pool in pools
                    ]
                self._models.append((p, idx, pools, plans, n_threads))
            else:
                alone.append((p, int(idx[0]) if not isinstance(idx, slice) else idx.start))
        # runs with a model of their own: one Pinocchio model of their arms side by side per
        # model index (for each set of change times), so one ABA call advances them all; its
        # inputs are gathered from u into one buffer (q, v, tau of every such run, run-major),
        # its accelerations land in another, scattered into z once per stage
        self._alone = []
        n_alone = len(alone)
        groups = group_by([p for p, _ in alone], lambda p: tuple(p.change_times))
        order = []  # the runs alone, group after group: buffer position -> index in ``alone``
        for _, idx in groups:
            order += list(range(n_alone)) if isinstance(idx, slice) else [int(i) for i in idx]
        self._alone_rows = np.array([alone[i][1] for i in order], dtype=int)
        self._alone_in = np.zeros((3, n_alone, nv))
        self._alone_out = np.zeros((n_alone, nv))
        per_model = max(1, SIDE_BY_SIDE_NV // nv)  # arms per model (its Data grows as nv^3)
        at = 0
        for p, idx in groups:
            size = n_alone if isinstance(idx, slice) else idx.size
            for start in range(at, at + size, per_model):
                part = slice(start, min(start + per_model, at + size))
                arms = [alone[i][0] for i in order[part]]
                combined = [side_by_side([q.models[k] for q in arms]) for k in range(len(p.models))]
                cols = [self._alone_in[c, part].reshape(-1, 1) for c in range(3)]
                cols.append(self._alone_out[part].reshape(-1, 1))
                self._alone.append((p, [pin.ModelPool(model, 1) for model in combined], cols))
            at += size
        # u rows of the runs alone, as (3, n_alone, nv): a view when every run is one
        ordered = n_alone == B and np.array_equal(self._alone_rows, np.arange(B))
        self._alone_view = u.reshape(B, 3, nv).transpose(1, 0, 2) if ordered else None
        self._disturbances = [
            (p.disturbance, idx) for p, idx in group_by(plants, lambda p: _pickled(p.disturbance))
        ]
        self._held = [None] * len(self._disturbances)  # see advance
        self._frictions = [
            (p.friction, _block(idx, B))
            for p, idx in group_by(plants, _friction_key)
            if p.friction is not None
        ]
        # the common case gets a loop of its own: one model shared by every run; per model of
        # its schedule, each stage as (map, input columns, abaInParallel's prebuilt arguments)
        shared = len(self._models) == 1 and _size(self._models[0][1], B) == B
        self._one_group = self._models[0] if shared and not self._alone else None
        if self._one_group is not None:
            self._plans = [
                [
                    (Mj, z_col, args)
                    for (Mj, z_col, _, _), args in zip(self._stage_io, plan, strict=True)
                ]
                for plan in self._one_group[3]
            ]

    def set_state(self, x: np.ndarray) -> None:
        self.x[...] = x

    @staticmethod
    def _model_index(p, t0: float) -> int:
        """Index in ``p.models`` of the true model in force at t0 [s]."""
        return sum(1 for tc in p.change_times if t0 >= tc - 1e-9) if p.change_times else 0

    def aba_calls(self) -> list[tuple[object, int, int]]:
        """The Pinocchio calls of one RK4 stage: (pool, columns, threads) of each
        ``abaInParallel`` (the models in force at t = 0), for a floor of the batch's ABA."""
        calls = []
        for _, idx, pools, _, n_threads in self._models:
            calls.append((pools[0], _size(idx, self.B), n_threads))
        for _, pools, _ in self._alone:
            calls.append((pools[0], 1, 1))
        return calls

    def _indices(self, t0: float) -> tuple[list[int], list[int]]:
        """The index of the model in force at t0 [s] of each shared group and each side-by-side
        model."""
        return (
            [self._model_index(p, t0) for p, *_ in self._models],
            [self._model_index(p, t0) for p, _, _ in self._alone],
        )

    def _aba(self, models: tuple[list[int], list[int]], j: int, out: np.ndarray) -> None:
        """Accelerations of every run from stage j's inputs ``self._u``, into ``out`` (B, nv),
        with the models ``models`` (:meth:`_indices`)."""
        nv, u = self.nv, self._u
        aba = pin.abaInParallel
        for (_, idx, pools, plans, n_threads), k in zip(self._models, models[0], strict=True):
            if plans is not None:  # a block of rows: in place
                aba(*plans[k][j])
            else:
                ug = u[idx]
                a = np.empty((nv, idx.size))
                aba(n_threads, pools[k], ug[:, :nv].T, ug[:, nv : 2 * nv].T, ug[:, 2 * nv :].T, a)
                out[idx] = a.T
        if self._alone:
            staged = self._alone_in
            if self._alone_view is not None:
                staged[...] = self._alone_view
            else:
                staged[...] = u[self._alone_rows].reshape(-1, 3, nv).transpose(1, 0, 2)
            for (_, pools, cols), k in zip(self._alone, models[1], strict=True):
                aba(1, pools[k], *cols)
            if self._alone_view is not None:
                out[...] = self._alone_out
            else:
                out[self._alone_rows] = self._alone_out

    def _hold_torques(self, t: float) -> None:
        """The external torques at t [s] into every stage of tau_ext, per group of runs (a
        read-only array the group's torque gave last time is not copied again)."""
        for i, (d, idx) in enumerate(self._disturbances):
            tq = d.torque(t)
            if tq is not self._held[i] or tq.flags.writeable:
                self.tau_ext[idx] = tq
                self._held[i] = None if tq.flags.writeable else tq

    def advance(self, t: float, steps: int) -> None:
        """``steps`` RK4 sub-steps of h from time t [s] for every run, ``self.voltage`` held
        (as :meth:`RK4Stepper.advance`, run by run)."""
        h, B, nv = self.h, self.block, self.nv
        if steps % B:
            raise ConfigError(f"advance needs a multiple of {B} sub-steps, got {steps}")
        t1 = t + steps * h + 1e-12
        # the models in force (shared and side by side) and the external torques: held over
        # the period when they do not change in it (as RK4Stepper: the same values)
        models_held = all(p.constant_on(t, t1) for p, *_ in self._models)
        models_held = models_held and all(p.constant_on(t, t1) for p, _, _ in self._alone)
        torques_held = all(d.constant_on(t, t1) for d, _ in self._disturbances)
        if torques_held:
            self._hold_torques(t)
        else:
            self._held = [None] * len(self._disturbances)  # the stage torques overwrite tau_ext
        matmul, u_col = np.matmul, self._u_col
        if models_held and torques_held and not self._frictions and self._one_group is not None:
            p = self._one_group[0]  # one model for all, held all period
            aba, plan = pin.abaInParallel, self._plans[self._model_index(p, t)]
            for n in range(0, steps, B):
                for Mj, z_col, args in plan:
                    matmul(Mj, z_col, u_col)
                    aba(*args)
                if n == 0:
                    self.start_acceleration[...] = self.accelerations[:, 0]
                matmul(self._final, self._z_all, out=self._xnew_col)
                self.x[...] = self._xnew
            return
        uv, ut = self._u[:, nv : 2 * nv], self._u[:, 2 * nv :]
        models = self._indices(t) if models_held else None
        for n in range(0, steps, B):
            for j, ((Mj, z_col, out, _), (b, c)) in enumerate(
                zip(self._stage_io, self._stage_times, strict=True)
            ):
                t0 = t + (n + b) * h  # start of this stage's sub-step
                if not torques_held:
                    for d, idx in self._disturbances:
                        self.tau_ext[idx, j] = d.stage_torque(t0, t0 + c)
                matmul(Mj, z_col, out=u_col)
                for fric, idx in self._frictions:
                    ut[idx] += fric.torque(uv[idx])
                self._aba(models if models_held else self._indices(t0), j, out)
            if n == 0:
                self.start_acceleration[...] = self.accelerations[:, 0]
            matmul(self._final, self._z_all, out=self._xnew_col)
            self.x[...] = self._xnew


def side_by_side(models) -> pin.Model:
    """One Pinocchio model of the arms of ``models`` (same joint structure, nq == nv) side by
    side, each tree on the world: arm i's joints are i nv .. (i + 1) nv - 1 of the result, with
    arm i's own joint placements, inertias and armature (copied exactly, so an ABA of the result
    gives each arm's accelerations to the bit)."""
    first = models[0]
    nj, nv = first.njoints - 1, first.nv
    parts = []
    for i, m in enumerate(models):
        c = pin.Model(m)
        for j in range(1, c.njoints):
            c.names[j] = f"{i}/{c.names[j]}"
        for f in range(1, len(c.frames)):
            frame = c.frames[f]
            frame.name = f"{i}/{frame.name}"
            c.frames[f] = frame
        parts.append(c)
    out = parts[0]
    for c in parts[1:]:
        out = pin.appendModel(out, c, 0, pin.SE3.Identity())
    for i, m in enumerate(models):
        for j in range(1, m.njoints):
            J = i * nj + j
            if out.names[J] != f"{i}/{m.names[j]}" or out.idx_vs[J] != i * nv + m.idx_vs[j]:
                raise ConfigError("side_by_side needs arms whose joints keep their order")
            out.jointPlacements[J] = m.jointPlacements[j]
            out.inertias[J] = m.inertias[j]
    out.armature = np.concatenate([np.asarray(m.armature, dtype=float) for m in models])
    return out
