"""The stability check of a set-up: the linearised sampled closed loop of every controller, and
the derating rounds that lower the PD bandwidth (or NOTC's learning rate) until it passes."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from notc_pin.control import GAIN_MARGIN_SCALES, gains_for_inertia
from notc_pin.errors import ConfigError
from notc_pin.models import MotorBank, Reference, load_robot
from notc_pin.scenarios.setups.robot import (
    MARGIN_CONTROLLERS,
    RUN_DURATION,
    RobotSetup,
    StabilityCheck,
    _check_configurations,
    _inertias,
    _sensors,
)

CHECK_CONTROLLERS = ("ct", "notc", "pid", "ctc", "slotine-li", "notc-id")

LEARNING_HALVINGS = 6
"""How many times the check may halve one learning controller's rates (to 1/64) before it
gives up on that controller (it stays unstable, named in the check's notes)."""


def _checked(
    setup: RobotSetup, derate: float = 0.8, max_rounds: int = 8, strict: bool = True
) -> RobotSetup:
    """Run the linearised check; while only learning controllers fail (NOTC, or a controller
    with registered ``learning_rates``) halve each failing one's learning rates (NOTC's in
    ``setup.notc``, the others' factor in ``setup.learning_scale``; at most
    :data:`LEARNING_HALVINGS` times each, then that controller is left unstable and named);
    while a PD-based controller fails lower every joint's bandwidth by ``derate`` (gains scaled:
    Kp by derate^2, the damping kept); ConfigError after ``max_rounds`` of bandwidth derating
    (``strict``), else the first set-up's gains with the failing controllers named in the
    check's notes."""
    notes = []
    first = None
    halvings: dict[str, int] = {}
    given_up: list[str] = []
    rounds = 0
    halved: list[str] = []  # re-checked alone: the others' loops did not change
    chk: StabilityCheck | None = None
    while rounds < max_rounds:
        if halved:
            chk = _merged(chk, stability_check(setup, setup.duration, controllers=halved))
        else:
            chk = stability_check(setup, setup.duration)
        halved = []
        if first is None:
            first = (setup, chk)
        bad = [c for c in chk.failing() if c not in given_up]
        if not bad:
            return replace(setup, check=replace(chk, notes="; ".join(notes)))
        if all(_learns(c) for c in bad):
            for c in bad:
                if halvings.get(c, 0) >= LEARNING_HALVINGS:
                    given_up.append(c)
                    notes.append(f"{c} unstable with its learning rates / {2**LEARNING_HALVINGS}")
                    continue
                halvings[c] = halvings.get(c, 0) + 1
                setup = _halved(setup, c)
                halved.append(c)
                if c == "notc":
                    notes.append(f"NOTC learning rate -> {setup.notc.learning_rate:g}")
                else:
                    notes.append(f"{c} learning rates x {0.5 ** halvings[c]:g}")
            continue
        if not strict and not (set(bad) & set(MARGIN_CONTROLLERS)):
            # only controllers whose own rules a lower PD bandwidth does not fix: keep the gains
            note = f"{', '.join(bad)} unstable with these gains"
            return replace(setup, check=replace(chk, notes="; ".join([*notes, note])))
        setup = _derated(setup, derate)
        notes.append(f"bandwidth x {derate:g} ({', '.join(bad)} unstable)")
        rounds += 1
    if not strict:
        s0, c0 = first
        note = (
            f"{', '.join(c0.failing())} unstable; no stable gains in {max_rounds} derating rounds"
        )
        return replace(s0, check=replace(c0, notes=note))
    raise ConfigError(
        f"robot {setup.name!r}: no stable set-up after {max_rounds} derating rounds "
        f"({'; '.join(notes)}); radius {dict(chk.radius)}"
    )


def _merged(chk: StabilityCheck, part: StabilityCheck) -> StabilityCheck:
    """``chk`` with the controllers ``part`` checked again replaced by their new radii."""
    new_worst, new_nominal = dict(part.radius), dict(part.nominal)
    return replace(
        chk,
        radius=tuple((k, new_worst.get(k, r)) for k, r in chk.radius),
        nominal=tuple((k, new_nominal.get(k, r)) for k, r in chk.nominal),
    )


def _learns(controller: str) -> bool:
    """NOTC, or a controller whose learning rates the check may scale."""
    from notc_pin.control.registry import get_entry

    return controller == "notc" or bool(get_entry(controller).learning_rates)


def _halved(setup: RobotSetup, controller: str) -> RobotSetup:
    """``setup`` with ``controller``'s learning rates halved."""
    if controller == "notc":
        return replace(setup, notc=replace(setup.notc, learning_rate=setup.notc.learning_rate / 2))
    scale = dict(setup.learning_scale)
    scale[controller] = scale.get(controller, 1.0) / 2
    return replace(setup, learning_scale=tuple(sorted(scale.items())))


def _derated(setup: RobotSetup, f: float) -> RobotSetup:
    robot = load_robot(setup.urdf, with_visuals=False)
    bank = MotorBank(setup.model_motors)
    inertias = _inertias(robot.model, bank, setup.reference(), setup.duration)
    w = np.array(setup.design["sampled_bandwidth_rad_per_s"]) * f
    kp, kd = _gains_at(inertias.max(axis=0), bank, w, setup.design["requested_damping"])
    joints = setup.joint_table(kp, kd, _sensors(setup))
    design = dict(setup.design, sampled_bandwidth_rad_per_s=[float(x) for x in w])
    return replace(setup, joints=joints, design=design)


def _gains_at(inertia, bank, w, zeta):
    return gains_for_inertia(inertia, bank, w, zeta)


class _Probe(Reference):
    """The run's reference at t = 0 (what the gain rules read), constant at ``q`` after."""

    def __init__(self, reference: Reference, q) -> None:
        self.nq = reference.nq
        self._start = reference.sample(0.0)
        z = np.zeros(np.size(self._start[1]))  # velocity size (nv, also with continuous joints)
        self._hold = (np.asarray(q, dtype=float), z, z, z)

    def sample(self, t):
        if np.ndim(t) == 0:
            src = self._start if float(t) == 0.0 else self._hold
            return tuple(np.array(x) for x in src)
        t = np.asarray(t, dtype=float)
        out = [np.tile(x, (t.size, 1)) for x in self._hold]
        for k in np.flatnonzero(t == 0.0):
            for a, x in zip(out, self._start, strict=True):
                a[k] = x
        return tuple(out)


def stability_check(
    setup: RobotSetup,
    duration: float = RUN_DURATION,
    controllers=CHECK_CONTROLLERS,
    scales=GAIN_MARGIN_SCALES,
) -> StabilityCheck:
    """Linearised sampled closed loop (:func:`notc_pin.sim.linearise`) of each controller at
    rest on a constant reference at three configurations along the set-up's reference, with
    the plant the designer knows (the controller's link model and motor estimates, torque
    constant x each of ``scales``) and the set-up's true arm (perturbed links, true motors; at
    q_d with the model's gravity feed-forward, so not exactly at rest: the local map there);
    the largest spectral radius per controller, neutral directions excluded. "Nominal": the
    estimates unscaled and the true arm. With the set-up's sensing chain (``realism.sensors``:
    velocity estimate and delay) in the loop."""
    from notc_pin.control import controller_names
    from notc_pin.control.registry import controllers_without_continuous_joints
    from notc_pin.models import apply_perturbation
    from notc_pin.scenarios.scenario import build_controller
    from notc_pin.sim import Plant, linearise

    robot = load_robot(setup.urdf, with_visuals=False)
    true_model = apply_perturbation(robot.model, setup.perturbation)
    ref = setup.reference()
    configs = _check_configurations(ref, duration)
    skipped: list[str] = []
    if robot.model.nq != robot.model.nv:  # continuous joints: what cannot run there is not checked
        skipped = controllers_without_continuous_joints(list(controllers))
    worst, nominal = [], []
    for name in (c for c in controllers if c not in skipped):
        if name == "notc":
            sc = setup.scenario("check", controller="ct", notc=setup.notc, duration=duration)
        else:
            if name not in controller_names():
                raise ConfigError(f"stability check: unknown controller {name!r}")
            params = tuple(sorted(setup.learning_params(name).items()))
            sc = setup.scenario(
                "check", controller=name, duration=duration, controller_params=params
            )
        r_max = r_nom = 0.0
        for q in configs:
            probe = _Probe(ref, q)
            plants = [
                Plant(
                    robot.model, MotorBank([replace(m, K_m=m.K_m * s) for m in setup.model_motors])
                )
                for s in scales
            ]
            plants.append(Plant(true_model, MotorBank(setup.true_motors)))
            ctl = build_controller(sc, robot, MotorBank(setup.model_motors), probe, ref)
            lins = linearise(
                plants, ctl, q, setup.Ts, setup.h, t0=setup.Ts, sensors=_sensors(setup)
            )
            for s, lin in zip((*scales, "true"), lins, strict=True):
                r = lin.radius()
                r = r if math.isfinite(r) else math.inf
                r_max = max(r_max, r)
                if s == 1.0 or s == "true":  # the designer's motors and the set-up's true ones
                    r_nom = max(r_nom, r)
        worst.append((name, float(r_max)))
        nominal.append((name, float(r_nom)))
    return StabilityCheck(
        tuple(worst),
        tuple(nominal),
        tuple(float(s) for s in scales),
        len(configs),
        skipped=tuple(skipped),
    )
