"""A Gymnasium environment of the plant: one control period per step, the action the motor
voltages (or a correction added to a registered controller's), as :func:`notc_pin.sim.simulate`
runs it (the same plant, stepper, drive and sensing chain).

Spaces (nq joint coordinates, nv joints; float64):

* observation: ``[q_meas (nq), v_est (nv), q_d (nq), q_d' (nv), q_d'' (nv), t (1)]`` in
  [rad, rad/s, rad, rad/s, rad/s^2, s]: what the controller measures at t_k (the encoder grid
  plus noise, the velocity estimate or the true velocity), the reference and the time;
* action: motor voltages [V] in ``[-V_max, V_max]`` per motor, V_max the drive's supply, else
  the motor's rated voltage (``Scenario.setup["rated_voltage_V"]``); with ``base`` (a
  registered controller name) the action is a correction [V] added to that controller's
  output, in ``[-correction_limit, correction_limit]`` (default V_max). Bad actions: a
  non-finite entry (NaN, +-inf) is refused with a one-line :class:`~notc_pin.errors.ConfigError`
  naming the action and the joint; a finite entry outside the space is clipped to the nearest
  bound, a_j <- min(max(a_j, -high_j), high_j), and the reward's penalty uses the clipped
  action. ``info["clipped_joints"]`` (bool, per joint) marks the joints clipped this step,
  ``info["clipped_steps"]`` (int, per joint) counts the steps each joint was clipped since the
  last reset (the vector environment: the same per sub-environment, shape (B, nv)).
* reward of the step from t_k to t_{k+1}: ``-sum_j (q_d,j - q_j)^2 [rad^2] - voltage_penalty
  sum_j a_j^2`` with q the true joint angles at t_{k+1} and a the action [V] (the whole
  voltage without ``base``, the correction with it); ``diverged_reward`` when the state leaves
  the bounds of :class:`~notc_pin.sim.SimulationSettings` (non-finite, speed, current).

An episode lasts the scenario's duration (``truncated`` at its last control instant;
``terminated`` on divergence). ``reset(seed=s)`` seeds the generator of the episode's random
draws (measurement noise, the optional start offset ``q0_spread``); without a seed ever given
the first reset uses ``default_seed`` (the scenario's noise seed), so a run is repeatable.
"""

from __future__ import annotations

import inspect
import math

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from notc_pin.errors import ConfigError, check_nonnegative, check_positive
from notc_pin.scenarios.resolve import scenario as resolve_scenario
from notc_pin.scenarios.scenario import Scenario, build
from notc_pin.sim import CommandDelay, Encoder, SensorSpec, TrackingObserver, VelocityFilter
from notc_pin.sim.steppers import BatchRK4Stepper, block_for


def make_scenario(
    robot: str = "paper",
    scenario: str | None = None,
    drive: str | None = None,
    base: str | None = None,
    setup: str | None = None,
    duration: float | None = None,
    overrides: dict | None = None,
) -> Scenario:
    """The environment's scenario through the one resolver
    (:func:`notc_pin.scenarios.resolve.scenario`), with ``base`` as its controller ("ct"
    when None: built, but not used)."""
    return resolve_scenario(
        scenario,
        robot=robot,
        setup=setup,
        drive=drive,
        controller=base or "ct",
        duration=duration,
        overrides=dict(overrides or {}),
    )


def voltage_limits(sc: Scenario) -> np.ndarray:
    """V_max per motor [V]: the drive's supply, else the motors' rated voltages."""
    nv = len(sc.true_motors)
    drive = None if sc.realism is None else sc.realism.drive
    if drive is not None and drive.supply_voltage is not None:
        return np.broadcast_to(np.asarray(drive.supply_voltage, dtype=float), (nv,)).copy()
    rated = (sc.setup or {}).get("rated_voltage_V")
    if rated is None:
        raise ConfigError(
            "the scenario records no rated voltage and has no drive supply: give a drive"
        )
    return np.asarray(rated, dtype=float)


class ArmCore:
    """One or B episodes of a scenario advanced one control period at a time: the plants, the
    (stacked) base controller, the drive, the sensing chain and the stepper of
    :func:`notc_pin.sim.simulate` (its order at each instant: measure, control, delay, drive,
    the controller's ``applied`` hook, advance). Arrays have shape (*bs, n): bs = () for one
    episode (``batched`` False: the lone stepper and controller), (B,) for a batch
    (:class:`~notc_pin.sim.steppers.BatchRK4Stepper`, :meth:`Controller.stack`)."""

    def __init__(self, sc: Scenario, B: int | None, use_base: bool) -> None:
        self.scenario = sc
        self.batched = B is not None
        runs = [build(sc) for _ in range(1 if B is None else B)]
        first = runs[0]
        self.plants = [b.plant for b in runs]
        plant = self.plant = first.plant
        self.reference, self.settings = first.reference, first.settings
        self.nq, self.nv, self.nx = plant.nq, plant.nv, plant.nx
        self.bs = (B,) if self.batched else ()
        s = self.settings
        self.m, self.N, self.Ts, self.h = s.substeps, s.control_steps, s.Ts, s.h
        self.times = np.arange(self.N + 1) * s.Ts
        self.q_des, self.dq_des, self.ddq_des, _ = self.reference.sample_grid(self.times)
        self.controller = None
        if use_base:
            ctls = [b.controller for b in runs]
            self.controller = type(ctls[0]).stack(ctls) if self.batched else ctls[0]
            self.controller.prepare(self.times)
        opts = first.loop_options
        self.noise_std = 0.0 if opts.get("noise") is None else float(opts["noise"].q_std)
        spec = opts.get("drive")
        self.drive = None
        if spec is not None:
            drives = [spec.build(p.motors) for p in self.plants]
            self.drive = type(drives[0]).stack(drives) if self.batched else drives[0]
        self.sensors = opts.get("sensors")
        self.limits_current = self.drive is not None and self.drive.i_max is not None
        self.chain = self.drive is not None or self.sensors is not None
        hook = None if self.controller is None else getattr(self.controller, "applied", None)
        # as the loop: with a drive or sensors, or for a controller that asks without them
        asks = getattr(self.controller, "applied_under_ideal_drive", False)
        self.hook = hook if self.chain or asks else None
        self.hook_takes_command = hook is not None and (
            "command" in inspect.signature(hook).parameters
        )
        # the speed the back-EMF follows (rotor's with elastic joints), as the loop's drive
        self.emf_speed = np.asarray(plant.rotor(np.arange(self.nx, dtype=float))[1]).astype(int)
        block = 1 if self.limits_current else block_for(self.nv, self.m)
        if self.batched:
            self.stepper = BatchRK4Stepper(self.plants, self.h, block)
        else:
            self.stepper = plant.stepper(self.h, 1 if self.limits_current else self.m)
        n_gears = np.stack([np.array(p.motors.n, dtype=float) for p in self.plants])
        self.gears = n_gears if self.batched else n_gears[0]

    def reset(self, q0: np.ndarray) -> None:
        """Start from rest at q0 (*bs, nq) [rad], currents at the steady value under the base's
        voltage at t = 0 (zero without a base), as the loop starts."""
        bs, nv = self.bs, self.nv
        z = np.zeros(nv)
        rows = list(q0) if self.batched else [q0]
        V0 = np.zeros((*bs, nv))
        if self.controller is not None:
            self.controller.reset()
            x0 = np.stack([p.make_state(q, z) for p, q in zip(self.plants, rows, strict=True)])
            x0 = x0 if self.batched else x0[0]
            V0 = np.array(
                self.controller.step(0.0, x0[..., : self.nq].copy(), x0[..., self.nq :][..., :nv])
            )
            self.controller.reset()
        V0r = list(V0) if self.batched else [V0]
        if self.drive is not None:
            applied = self.drive.apply(V0, np.zeros((*bs, nv)), None)
            V0r = list(applied) if self.batched else [applied]
        x = np.stack(
            [p.initial_state(q, V) for p, q, V in zip(self.plants, rows, V0r, strict=True)]
        )
        self.stepper.set_state(x if self.batched else x[0])
        s = self.sensors if self.sensors is not None else SensorSpec()
        self.encoder = None
        if s.counts_per_rev is not None:
            self.encoder = Encoder(s.counts_per_rev, self.gears, s.encoder_side)
        self.filter = None
        if s.velocity_cutoff_hz is not None:
            self.filter = VelocityFilter(s.velocity_cutoff_hz, self.Ts, (*bs, nv))
        elif s.velocity_observer_bandwidth is not None:
            self.filter = TrackingObserver(s.velocity_observer_bandwidth, self.Ts, (*bs, nv))
        self.delay = None if s.delay_periods == 0 else CommandDelay(s.delay_periods, V0)
        self.k = 0
        self.qm = np.zeros((*bs, self.nq))

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """Views (q, v) of the true state [rad, rad/s]."""
        x = self.stepper.x
        return x[..., : self.nq], x[..., self.nq : self.nq + self.nv]

    def measure(self, noise: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """(q_meas, v_est) at the current instant: encoder, + noise (*bs, nq) [rad], velocity
        estimate (the true velocity without one)."""
        q, v = self.state()
        if self.encoder is not None:
            self.encoder.measure(q, self.qm)
        else:
            self.qm[...] = q
        if noise is not None:
            self.qm += noise
        vm = self.filter.update(self.qm) if self.filter is not None else v
        self.vm = np.array(vm)
        return self.qm, self.vm

    def act(self, action: np.ndarray) -> np.ndarray:
        """Apply ``action`` [V] (the voltage, or the base's correction) over one control period
        from the current instant; returns the applied voltage [V]."""
        t = self.k * self.Ts
        cmd = np.array(action, dtype=float)
        if self.controller is not None:
            cmd += self.controller.step(t, self.qm, self.vm)
        command = cmd if self.delay is None else self.delay.push(cmd)
        x = self.stepper.x
        current = (
            x[..., self.nq + self.nv : self.nq + 2 * self.nv] if self.plant.electrical else None
        )
        if self.drive is None:
            applied = command
        else:
            applied = self.drive.apply(command, x[..., self.emf_speed], current)
        if self.hook is not None:
            if self.hook_takes_command:
                self.hook(applied.copy(), np.array(command))
            else:
                self.hook(applied.copy())
        stepper = self.stepper
        stepper.voltage[...] = applied
        if not self.limits_current:
            stepper.advance(t, self.m)
        else:  # the current limiter acts at each sub-step start, as the loop's
            stepper.advance(t, 1)
            for j in range(1, self.m):
                cur = (
                    x[..., self.nq + self.nv : self.nq + 2 * self.nv]
                    if current is not None
                    else None
                )
                stepper.voltage[...] = self.drive.apply(command, x[..., self.emf_speed], cur)
                stepper.advance(t + j * self.h, 1)
        self.k += 1
        return applied

    def out_of_bounds(self) -> np.ndarray:
        """Per episode (*bs): the state is non-finite or beyond the speed or current bound."""
        x, s, nq, nv = self.stepper.x, self.settings, self.nq, self.nv
        bad = ~np.isfinite(x).all(axis=-1)
        with np.errstate(invalid="ignore"):
            bad |= (np.abs(x[..., nq : nq + nv]) > s.max_speed).any(axis=-1)
            if self.plant.electrical:
                bad |= (np.abs(x[..., nq + nv : nq + 2 * nv]) > s.max_current).any(axis=-1)
        return bad

    def joint_error(self) -> np.ndarray:
        """q_d - q [rad] at the current instant (tangent difference for continuous joints)."""
        q = self.state()[0]
        qd = self.q_des[self.k]
        if self.nq == self.nv:
            return qd - q
        import pinocchio as pin

        return pin.difference(self.plant.model, q, qd)

    def observation(self) -> np.ndarray:
        k = self.k
        parts = [self.qm, self.vm]
        ref = [self.q_des[k], self.dq_des[k], self.ddq_des[k], np.array([k * self.Ts])]
        ref = [np.broadcast_to(r, (*self.bs, r.shape[-1])) for r in ref]
        return np.nan_to_num(np.concatenate([*parts, *ref], axis=-1), posinf=0.0, neginf=0.0)


def clip_action(action, high: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``action`` (*bs, nv) [V] clipped to [-high, high] per joint, and the mask of the joints
    clipped; a non-finite entry raises a one-line ConfigError naming the action and the joint."""
    a = np.array(action, dtype=float)
    if a.shape[-1:] != high.shape:
        raise ConfigError(f"action must have {high.shape[0]} entries per step, got shape {a.shape}")
    bad = ~np.isfinite(a)
    if bad.any():
        idx = np.argwhere(bad)[0]
        where = f"joint {int(idx[-1])}" + (
            f" of sub-environment {int(idx[0])}" if a.ndim > 1 else ""
        )
        raise ConfigError(
            f"action must be finite, got {a[tuple(idx)]!r} at {where} (action {a.tolist()!r})"
        )
    clipped = (a < -high) | (a > high)
    return np.clip(a, -high, high), clipped


class _Options:
    """The validated options shared by :class:`ArmEnv` and :class:`ArmVectorEnv`."""

    def __init__(self, sc, base, voltage_penalty, correction_limit, q0_spread, diverged_reward):
        self.voltage_penalty = check_nonnegative("voltage_penalty [rad^2/V^2]", voltage_penalty)
        self.q0_spread = check_nonnegative("q0_spread [rad]", q0_spread)
        self.diverged_reward = float(diverged_reward)
        if not math.isfinite(self.diverged_reward):
            raise ConfigError(f"diverged_reward must be finite, got {diverged_reward!r}")
        vmax = voltage_limits(sc)
        if base is not None and correction_limit is not None:
            vmax = np.full_like(vmax, check_positive("correction_limit [V]", correction_limit))
        self.high = vmax
        noise = sc.noise
        self.default_seed = 0 if noise is None else int(noise.seed)


def _spaces(core: ArmCore, high: np.ndarray) -> tuple[spaces.Box, spaces.Box]:
    n_obs = 2 * core.nq + 3 * core.nv + 1
    obs = spaces.Box(-np.inf, np.inf, shape=(n_obs,), dtype=np.float64)
    act = spaces.Box(-high, high, dtype=np.float64)
    return obs, act


class ArmEnv(gymnasium.Env):
    """The arm of a resolved scenario as a Gymnasium environment (module docstring).

    Args:
        robot, scenario, drive, setup, duration, overrides: the scenario, resolved as
            :func:`notc_pin.scenarios.resolve.scenario` resolves it (``overrides``: dotted keys).
        base: a registered controller whose voltage the action corrects, or None (the action is
            the voltage).
        voltage_penalty: c [rad^2/V^2] of the reward's voltage term (>= 0).
        correction_limit: bound of the correction [V] with ``base`` (default V_max).
        q0_spread: the start is q_d(0) + a uniform offset in +-q0_spread [rad] per joint.
        diverged_reward: the reward of a step that leaves the bounds.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        robot: str = "paper",
        scenario: str | None = None,
        drive: str | None = None,
        base: str | None = None,
        setup: str | None = None,
        duration: float | None = None,
        overrides: dict | None = None,
        voltage_penalty: float = 1e-8,
        correction_limit: float | None = None,
        q0_spread: float = 0.0,
        diverged_reward: float = -100.0,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None:
            raise ConfigError(f"ArmEnv renders nothing, got render_mode={render_mode!r}")
        sc = make_scenario(robot, scenario, drive, base, setup, duration, overrides)
        self.opts = _Options(
            sc, base, voltage_penalty, correction_limit, q0_spread, diverged_reward
        )
        self.base = base
        self.core = ArmCore(sc, None, base is not None)
        self.observation_space, self.action_space = _spaces(self.core, self.opts.high)
        self._done = True

    @property
    def scenario(self) -> Scenario:
        """The resolved scenario."""
        return self.core.scenario

    def _noise(self) -> np.ndarray | None:
        if self.core.noise_std <= 0.0:
            return None
        return self.np_random.normal(0.0, self.core.noise_std, size=self.core.nq)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is None and self._np_random is None:
            seed = self.opts.default_seed
        super().reset(seed=seed)
        core = self.core
        q0 = core.q_des[0].copy()
        if self.opts.q0_spread > 0.0:
            q0 = q0 + self.np_random.uniform(-self.opts.q0_spread, self.opts.q0_spread, core.nq)
        core.reset(q0)
        core.measure(self._noise())
        self._done = False
        self._clipped_steps = np.zeros(core.nv, dtype=int)
        return core.observation(), {"t": 0.0}

    def step(self, action):
        if self._done:
            raise ConfigError("ArmEnv.step after the episode ended: call reset()")
        a, clipped = clip_action(action, self.opts.high)
        self._clipped_steps += clipped
        core = self.core
        applied = core.act(a)
        terminated = bool(core.out_of_bounds())
        if terminated:
            reward = self.opts.diverged_reward
        else:
            e = core.joint_error()
            reward = -float(e @ e) - self.opts.voltage_penalty * float(a @ a)
            core.measure(self._noise())
        truncated = core.k >= core.N and not terminated
        self._done = terminated or truncated
        info = {
            "t": core.k * core.Ts,
            "voltage": applied.copy(),
            "clipped_joints": clipped,
            "clipped_steps": self._clipped_steps.copy(),
        }
        return core.observation(), reward, terminated, truncated, info


class ArmVectorEnv(VectorEnv):
    """B episodes of :class:`ArmEnv` (the same arguments) through the batched path: the plants
    in one :class:`~notc_pin.sim.steppers.BatchRK4Stepper`, the base controllers stacked
    (:meth:`Controller.stack`); each sub-environment equals an :class:`ArmEnv` stepped with the
    same actions and seed, to the bit. No autoreset (``AutoresetMode.DISABLED``): after the
    episodes end (together at the duration; a diverged one stays terminated with reward 0)
    call ``reset()``. ``reset(seed=s)`` seeds sub-environment i with s + i (a list: one seed
    each); without a seed ever given, default_seed + i."""

    metadata = {"autoreset_mode": AutoresetMode.DISABLED, "render_modes": []}

    def __init__(self, num_envs: int = 1, **kwargs) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ConfigError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if kwargs.pop("render_mode", None) is not None:
            raise ConfigError("ArmVectorEnv renders nothing")
        names = ("robot", "scenario", "drive", "base", "setup", "duration", "overrides")
        sc_args = {k: kwargs.pop(k) for k in names if k in kwargs}
        base = sc_args.get("base")
        sc = make_scenario(**sc_args)
        env_opts = {"voltage_penalty": 1e-8, "correction_limit": None, "q0_spread": 0.0}
        env_opts["diverged_reward"] = -100.0
        unknown = sorted(set(kwargs) - set(env_opts))
        if unknown:
            raise ConfigError(f"ArmVectorEnv has no argument {unknown[0]!r}")
        env_opts.update(kwargs)
        self.opts = _Options(sc, base, **env_opts)
        self.num_envs = num_envs
        self.base = base
        self.core = ArmCore(sc, num_envs, base is not None)
        obs, act = _spaces(self.core, self.opts.high)
        self.single_observation_space, self.single_action_space = obs, act
        self.observation_space = batch_space(obs, num_envs)
        self.action_space = batch_space(act, num_envs)
        self.render_mode = None
        self._rngs: list[np.random.Generator] | None = None
        self._done = np.ones(num_envs, dtype=bool)
        self._ended = np.zeros(num_envs, dtype=bool)

    @property
    def scenario(self) -> Scenario:
        return self.core.scenario

    def _noise(self) -> np.ndarray | None:
        if self.core.noise_std <= 0.0:
            return None
        nq, std = self.core.nq, self.core.noise_std
        return np.stack([g.normal(0.0, std, size=nq) for g in self._rngs])

    def reset(self, *, seed=None, options: dict | None = None):
        B = self.num_envs
        if options and options.get("reset_mask") is not None:
            if not np.all(options["reset_mask"]):
                raise ConfigError("ArmVectorEnv resets every episode together (no partial mask)")
        if seed is None and self._rngs is None:
            seed = self.opts.default_seed
        if seed is not None:
            seeds = [seed + i for i in range(B)] if isinstance(seed, int) else list(seed)
            if len(seeds) != B:
                raise ConfigError(f"reset needs {B} seeds, got {len(seeds)}")
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        core = self.core
        q0 = np.repeat(core.q_des[0][None], B, axis=0)
        if self.opts.q0_spread > 0.0:
            w = self.opts.q0_spread
            q0 = q0 + np.stack([g.uniform(-w, w, core.nq) for g in self._rngs])
        core.reset(q0)
        core.measure(self._noise())
        self._done[:] = False
        self._ended[:] = False
        self._clipped_steps = np.zeros((B, core.nv), dtype=int)
        return core.observation(), {}

    def step(self, actions):
        if self._done.all():
            raise ConfigError("ArmVectorEnv.step after the episodes ended: call reset()")
        opts, core = self.opts, self.core
        a, clipped = clip_action(actions, opts.high)
        if a.shape != (self.num_envs, core.nv):
            raise ConfigError(f"actions must have shape {(self.num_envs, core.nv)}, got {a.shape}")
        clipped &= ~self._ended[:, None]
        self._clipped_steps += clipped
        core.act(a)
        bad = core.out_of_bounds() & ~self._ended
        e = core.joint_error()
        with np.errstate(invalid="ignore", over="ignore"):
            reward = -np.vecdot(e, e) - opts.voltage_penalty * np.vecdot(a, a)
        reward = np.where(bad, opts.diverged_reward, reward)
        reward = np.where(self._ended, 0.0, reward)
        self._ended |= bad
        core.measure(self._noise())
        truncated = np.full(self.num_envs, core.k >= core.N) & ~self._ended
        terminated = bad.copy()
        self._done = self._ended | truncated
        info = {"clipped_joints": clipped, "clipped_steps": self._clipped_steps.copy()}
        return core.observation(), reward, terminated, truncated, info
