"""One robot set-up for every command: gears, motors, PD gains (designed for the sampled loop and
checked on the linearised sampled closed loop of every controller), the true arm's perturbation,
payload, friction, step load, reference, timing and the default NOTC configuration.

Two constructors: :func:`paper_setup` (the paper's values exactly, gains given and only checked)
and :func:`urdf_setup` (any fixed-base arm, by the rules below); :func:`setup_for` picks one.
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import pinocchio as pin

from notc_pin.analysis.metrics import Windows
from notc_pin.control import (
    GAIN_MARGIN_SCALES,
    analyse_gains,
    design_joint_gains,
    joint_inertia,
    sampled_check,
)
from notc_pin.errors import ConfigError
from notc_pin.models import (
    ERD_ROBOTS,
    PAPER_GEARS,
    PAPER_URDF,
    DCMotor,
    LinkPerturbation,
    MotorBank,
    Move,
    Payload,
    Perturbation,
    QuinticPointToPoint,
    RampDwellReference,
    Reference,
    ReferenceSpec,
    SumOfSines,
    attach_payload,
    load_robot,
    paper_motor,
    paper_motor_spec,
    paper_perturbation,
    paper_reference,
    size_gears,
)
from notc_pin.scenarios.realism import Realism, drive_preset, merged
from notc_pin.scenarios.scenario import FrictionSpec, NOTCConfig, Scenario

PAPER_NOTC = NOTCConfig()
"""The paper's compensator: 2-3-2 network on q, alpha = 0.045."""
NDOF_NOTC = NOTCConfig(
    hidden=20, learning_rate=0.003, inputs="q,dq,q_des,dq_des,ddq_des", normalise="reference"
)
"""The n-DOF default compensator (derated by the stability check if needed)."""

CHECK_CONTROLLERS = ("ct", "notc", "pid", "ctc", "slotine-li")
RADIUS_TOL = 1e-9
"""A spectral radius up to 1 + RADIUS_TOL counts as stable: central differences of step 1e-6
give the Jacobian to ~1e-10, so an eigenvalue this close to 1 is a neutral direction (held
parameter) that the neutral test left in, not a growing mode."""
MARGIN_CONTROLLERS = ("ct", "notc", "pid")
"""Controllers whose gains the set-up designs (the PD law): they must keep the 6 dB margin. The
ctc and slotine-li gains follow their own rules from omega_n; their upward margin is limited by
their friction compensation n^2 B^ q' (over-compensated when the true torque constant is twice
the model's: on the UR5's wrist, 2.5 N m s/rad against a damping of 0.84), which a lower
bandwidth cannot fix; their margin is reported, their nominal stability required."""
URDF_BANDWIDTH = 20.0  # rad/s, requested PD natural frequency of every joint (URDF arms)
URDF_DAMPING = 2.0  # requested damping ratio (with 1, NOTC on the UR5 oscillates at ~90 Hz)
RUN_DURATION = 10.0  # s, the run length the reference, gears and normalisation are sized for

# 'fast' reference: sines centred at the start, 0.2 rad at 0.5 Hz + 0.1 rad at 1 Hz, 1 s fade-in
FAST_AMPLITUDES = (0.2, 0.1)
FAST_FREQUENCIES = (0.5, 1.0)
FAST_RAMP = 1.0


def reference_peak_torque(model: pin.Model, reference, duration: float, dt: float = 0.01):
    """Peak |tau| per joint [N m] of RNEA along the reference on ``model`` over [0, duration]."""
    data = model.createData()
    t = np.arange(0.0, duration + 1e-9, dt)
    q, v, a, _ = reference.sample_grid(t)
    peak = np.zeros(model.nv)
    for k in range(t.size):
        peak = np.maximum(peak, np.abs(pin.rnea(model, data, q[k], v[k], a[k])))
    return peak


WINDOW_LENGTH = 0.5  # s, longest metric window the rule places
MIN_WINDOW = 0.1  # s, shortest stretch of a segment the rule places a window in


def reference_segments(reference) -> list[tuple[str, float, float, float, float]] | None:
    """("dwell" | "move", t0, t1, s0, s1) [s] of a reference made of dwells and moves, with
    [s0, s1] the move's steady part (a ramp's cruise between its blends, a quintic's middle
    half; the whole dwell); the last dwell is open-ended (t1 = inf). None for other references
    (sums of sines)."""
    angles = getattr(reference, "angles", reference)
    out = []
    if isinstance(angles, QuinticPointToPoint) and angles.move_time.size:
        for kind, a, b in angles.segments()[:-1]:
            c0, c1 = (a + 0.25 * (b - a), a + 0.75 * (b - a)) if kind == "move" else (a, b)
            out.append((kind, a, b, c0, c1))
        t_end = angles.segments()[-1][1]
    elif isinstance(angles, RampDwellReference) and angles.moves:
        t_end = 0.0
        for mv in sorted(angles.moves, key=lambda m: m.start):
            if mv.start > t_end:
                out.append(("dwell", t_end, mv.start, t_end, mv.start))
            b = mv.start + mv.duration
            out.append(("move", mv.start, b, mv.start + mv.blend, b - mv.blend))
            t_end = max(t_end, b)
    else:
        return None
    out.append(("dwell", t_end, math.inf, t_end, math.inf))
    return out


def event_time(disturbance, payload) -> float | None:
    """Time [s] of a run's event: its step load, else a payload attached after the start."""
    if disturbance is not None:
        return float(disturbance.time)
    if payload is not None and payload.time > 0:
        return float(payload.time)
    return None


def check_event(event: float | None, duration: float) -> None:
    """ConfigError unless ``duration`` [s] > 0 and the event time [s] (if any) is inside the run."""
    if not duration > 0:
        raise ConfigError(f"duration must be > 0, got {duration!r} s")
    if event is not None and not 0.0 < event < duration:
        raise ConfigError(
            f"the event (step load or payload) at {event:g} s is outside the run [0, {duration:g}] "
            "s: move it (--step-time, disturbance.time, payload.time) or lengthen the run"
        )


def _windows_for(
    reference, event: float | None, duration: float, given: Windows | None = None
) -> Windows:
    """The metric windows of a run of ``duration`` [s] with its event (step load or payload)
    at ``event`` [s] (None: the split is mid-run), from the reference's segments:

    * dwell_before: the last 0.5 s of the last dwell before the event;
    * ramp: the steady part (at most its last 0.5 s) of the first move that ends before it;
    * dwell_after: the last 0.5 s of the last dwell after it, within the run.

    A window of ``given`` that still lies in a segment of its kind on its side of the event is
    kept; a window no segment offers (at least 0.1 s long) is None (its metrics are not
    reported). A reference without segments (sines) keeps the given windows that fit, else takes
    the 0.5 s before the split, [split - 1.5, split - 1] s (if the run is long enough) and the
    run's last 0.5 s. ConfigError when the event is outside the run."""
    check_event(event, duration)
    split = duration / 2 if event is None else event
    old = dict(given.items()) if given is not None else {}
    eps = 1e-9
    sides = {"dwell_before": (0.0, split), "ramp": (0.0, split), "dwell_after": (split, duration)}
    segs = reference_segments(reference)
    if segs is None:
        fallback = {
            "dwell_before": (max(0.0, split - WINDOW_LENGTH), split),
            "ramp": (max(0.0, split - 1.5), split - 1.0) if split >= 1.0 + MIN_WINDOW else None,
            "dwell_after": (max(0.0, duration - WINDOW_LENGTH), duration),
        }
        out = {}
        for name, (lo, hi) in sides.items():
            w = old.get(name)
            fits = w is not None and w[0] >= lo - eps and w[1] <= hi + eps
            out[name] = w if fits else fallback[name]
        return Windows(**out)
    out = {}
    for name, (lo, hi) in sides.items():
        kind = "move" if name == "ramp" else "dwell"
        spans = [
            (max(c0, lo), min(c1, hi)) for k, _, _, c0, c1 in segs if k == kind
        ]  # the steady parts on this side of the event
        spans = [(a, b) for a, b in spans if b - a >= MIN_WINDOW - eps]
        w = old.get(name)
        if w is not None and any(a - eps <= w[0] and w[1] <= b + eps for a, b in spans):
            out[name] = w
        elif spans:
            a, b = spans[0] if name == "ramp" else spans[-1]
            out[name] = (max(a, b - WINDOW_LENGTH), b)
        else:
            out[name] = None
    return Windows(**out)


@dataclass(frozen=True)
class ReferenceFactory:
    """A picklable reference factory: ``kind`` "paper" (the paper's ramps), "spec" (``spec``
    built on ``urdf``), or "sines" (the 'fast' sines centred at ``q0``, within ``lower``,
    ``upper`` [rad])."""

    kind: str
    q0: tuple[float, ...] = ()
    lower: tuple[float, ...] | None = None
    upper: tuple[float, ...] | None = None
    spec: ReferenceSpec | None = None
    urdf: str = ""

    def __call__(self) -> Reference:
        if self.kind == "paper":
            return paper_reference()
        if self.kind == "spec":
            return self.spec.build(load_robot(self.urdf, with_visuals=False).model)
        if self.kind == "sines":
            return SumOfSines(
                self.q0,
                [FAST_AMPLITUDES for _ in self.q0],
                FAST_FREQUENCIES,
                ramp=FAST_RAMP,
                lower=self.lower,
                upper=self.upper,
            )
        if self.kind == "ramp":  # the paper's ramp shape from q0 (any joint count)
            v = tuple(-0.048 for _ in self.q0)
            return RampDwellReference(self.q0, (Move(1.5, 1.5, v, 0.05), Move(6.5, 1.5, v, 0.05)))
        raise ConfigError(f"ReferenceFactory.kind must be paper/spec/sines/ramp, got {self.kind!r}")


@dataclass(frozen=True)
class JointSetup:
    """One joint: gear n [-], true and model motor, Kp [V/rad], Kd [V s/rad] (motor side), and
    what :func:`notc_pin.control.analyse_gains` says of them at the largest and smallest model
    inertia along the reference: natural frequency [rad/s] and damping ratio; the sampled
    per-joint loop's spectral radius (worst over inertias and torque-constant scales)."""

    name: str
    gear: float
    true_motor: DCMotor
    model_motor: DCMotor
    kp: float
    kd: float
    inertia: tuple[float, float]  # (min, max) of M^_jj + n^2 J^ [kg m^2]
    bandwidth: tuple[float, float]  # at (max, min) inertia [rad/s]
    damping: tuple[float, float]
    sampled_radius: float


@dataclass(frozen=True)
class StabilityCheck:
    """The linearised sampled closed loop (:func:`notc_pin.sim.linearise`) of each controller:
    the largest spectral radius over the configurations and torque-constant scales (neutral
    directions excluded); stable when every radius < 1."""

    radius: tuple[tuple[str, float], ...]
    nominal: tuple[tuple[str, float], ...]
    scales: tuple[float, ...]
    configurations: int
    notes: str = ""

    @property
    def stable(self) -> bool:
        """Every controller stable with the nominal torque constant."""
        return all(r < 1.0 + RADIUS_TOL for _, r in self.nominal)

    @property
    def margin(self) -> bool:
        """The PD-law controllers (:data:`MARGIN_CONTROLLERS`) stable at every scale."""
        return all(r < 1.0 + RADIUS_TOL for k, r in self.radius if k in MARGIN_CONTROLLERS)

    def failing(self) -> list[str]:
        """Controllers unstable at the nominal torque constant, or PD-law controllers unstable
        at a scale of the margin."""
        nom = [k for k, r in self.nominal if r >= 1.0 + RADIUS_TOL]
        mar = [k for k, r in self.radius if k in MARGIN_CONTROLLERS and r >= 1.0 + RADIUS_TOL]
        return nom + [k for k in mar if k not in nom]

    def to_dict(self) -> dict:
        return {
            "stable": self.stable,
            "gain_margin_ok": self.margin,
            "radius_nominal": dict(self.nominal),
            "radius": dict(self.radius),
            "torque_constant_scales": list(self.scales),
            "configurations": self.configurations,
            "notes": self.notes,
        }


@dataclass(frozen=True)
class RobotSetup:
    """What every command runs on one robot.

    Attributes:
        name, urdf: label, and the controller's model (URDF path or example-robot-data name).
        joints: per joint, :class:`JointSetup`.
        perturbation: nominal -> true arm.
        payload, payload_time: mass on a frame of the true arm, attached at payload_time [s].
        friction: unmodelled joint friction of the true arm.
        step_torque: the step load per joint [N m] (at ``step_time`` [s]).
        reference: desired motion factory; fast: the 'fast' sines; reference_spec: the n-joint
            reference spec (URDF arms), windows: the metric windows that fit the reference.
        q0: the reference at t = 0 [rad].
        Ts, h: control period, integration step [s].
        notc: the default compensator for this arm.
        check: the stability check of every controller, or None (not run).
        design: the requested design (rule, bandwidth, damping) and what was derated.
        realism: the drive, sensing chain and friction every scenario of the set-up runs with
            (a drive preset, :func:`with_preset`), or None (ideal).
    """

    name: str
    urdf: str
    joints: tuple[JointSetup, ...]
    perturbation: Perturbation
    payload: Payload | None
    payload_time: float
    friction: FrictionSpec | None
    step_torque: tuple[float, ...]
    step_time: float
    reference: ReferenceFactory
    fast: ReferenceFactory
    q0: tuple[float, ...]
    Ts: float = 1e-3
    h: float = 2e-4
    notc: NOTCConfig = PAPER_NOTC
    reference_spec: ReferenceSpec | None = None
    windows: Windows = field(default_factory=Windows)
    duration: float = RUN_DURATION
    sizing: object = field(default=None, hash=False, compare=False)
    check: StabilityCheck | None = None
    design: dict = field(default_factory=dict, hash=False, compare=False)
    realism: Realism | None = None

    @property
    def gears(self) -> tuple[float, ...]:
        return tuple(j.gear for j in self.joints)

    @property
    def true_motors(self) -> tuple[DCMotor, ...]:
        return tuple(j.true_motor for j in self.joints)

    @property
    def model_motors(self) -> tuple[DCMotor, ...]:
        return tuple(j.model_motor for j in self.joints)

    @property
    def kp(self) -> tuple[float, ...]:
        return tuple(j.kp for j in self.joints)

    @property
    def kd(self) -> tuple[float, ...]:
        return tuple(j.kd for j in self.joints)

    def scenario(self, name: str, description: str = "", **changes) -> Scenario:
        """A :class:`Scenario` on this set-up (robot, motors, gains, timing, reference, record);
        ``changes`` set any further field (disturbance, payload, friction, notc, ...)."""
        base = {
            "urdf": self.urdf,
            "perturbation": self.perturbation,
            "true_motors": self.true_motors,
            "model_motors": self.model_motors,
            "kp": self.kp,
            "kd": self.kd,
            "Ts": self.Ts,
            "h": self.h,
            "windows": self.windows,
            "setup": self.to_dict(),
        }
        if self.reference_spec is not None:
            base["reference_spec"] = self.reference_spec
        else:
            base["reference"] = self.reference
        if self.realism is not None:
            base["realism"] = self.realism
            if self.realism.friction is not None:  # the preset's friction model replaces it
                changes.pop("friction", None)
        base.update(changes)
        return Scenario(name, description, **base)

    def to_dict(self) -> dict:
        """JSON-friendly record: per-joint table, design, stability check."""
        return {
            "name": self.name,
            "urdf": self.urdf,
            "Ts_s": self.Ts,
            "h_s": self.h,
            "joints": [
                {
                    "name": j.name,
                    "gear": j.gear,
                    "kp_V_per_rad": j.kp,
                    "kd_Vs_per_rad": j.kd,
                    "inertia_kgm2": list(j.inertia),
                    "bandwidth_rad_per_s": list(j.bandwidth),
                    "damping": list(j.damping),
                    "sampled_radius": j.sampled_radius,
                    "true_motor": asdict(j.true_motor),
                    "model_motor": asdict(j.model_motor),
                }
                for j in self.joints
            ],
            "notc": asdict(self.notc),
            "design": dict(self.design),
            "check": None if self.check is None else self.check.to_dict(),
            **({} if self.realism is None else {"realism": self.realism.to_dict()}),
        }

    def lines(self) -> list[str]:
        """Compact printout: one line per joint, one for the check."""
        out = [f"set-up '{self.name}' ({self.design.get('rule', '')}), Ts {self.Ts * 1e3:g} ms:"]
        if self.realism is not None and self.design.get("preset"):
            out.append(
                f"  drive preset '{self.design['preset']}': {self.design.get('preset_note', '')}"
            )
        for j in self.joints:
            m = j.true_motor
            out.append(
                f"  {j.name:>18s}: n {j.gear:7.4g}  motor R {m.R:g} ohm K {m.K_m:g}  "
                f"Kp {j.kp:8.4g} V/rad  Kd {j.kd:8.4g} V s/rad  "
                f"w {min(j.bandwidth):6.1f}-{max(j.bandwidth):6.1f} rad/s  "
                f"zeta {min(j.damping):5.2f}-{max(j.damping):5.2f}  sampled |z| {j.sampled_radius:.4f}"
            )
        if self.check is not None:
            c = self.check
            rad = ", ".join(
                f"{k} {r0:.4f}/{r:.4f}" for (k, r0), (_, r) in zip(c.nominal, c.radius, strict=True)
            )
            verdict = "stable" if c.stable else "UNSTABLE"
            verdict += ", 6 dB margin (ct/notc/pid)" if c.margin else ", margin short"
            out.append(
                f"  check ({verdict}): spectral radius of the linearised sampled loop, nominal/"
                f"worst of K x {'/'.join(f'{s:g}' for s in c.scales)} at {c.configurations} "
                f"configurations: {rad}" + (f"; {c.notes}" if c.notes else "")
            )
        return out


# ---------------------------------------------------------------------------------------------
# joints table


def _joints(
    robot,
    true_m,
    model_m,
    kp,
    kd,
    reference: Reference,
    Ts: float,
    duration: float,
    sensors=None,
) -> tuple[JointSetup, ...]:
    bank = MotorBank(model_m)
    inertias = _inertias(robot.model, bank, reference, duration)
    lo, hi = inertias.min(axis=0), inertias.max(axis=0)
    w_hi, z_hi = analyse_gains(hi, bank, kp, kd)
    w_lo, z_lo = analyse_gains(lo, bank, kp, kd)
    radius = sampled_check(inertias, bank, kp, kd, Ts, sensors=sensors)
    return tuple(
        JointSetup(
            robot.joint_names[j],
            float(model_m[j].n),
            true_m[j],
            model_m[j],
            float(kp[j]),
            float(kd[j]),
            (float(lo[j]), float(hi[j])),
            (float(w_hi[j]), float(w_lo[j])),
            (float(z_hi[j]), float(z_lo[j])),
            float(radius[j]),
        )
        for j in range(robot.nv)
    )


def _inertias(model, bank: MotorBank, reference: Reference, duration: float) -> np.ndarray:
    """M^_jj + n^2 J^ at 41 configurations along the reference over [0, duration] (rows)."""
    t = np.linspace(0.0, duration, 41)
    q = reference.sample_grid(t)[0]
    return np.array([joint_inertia(model, bank, qk) for qk in q])


def _check_configurations(reference: Reference, duration: float) -> np.ndarray:
    """Configurations of the linearised check: the reference at 0, 1/3 and 2/3 of the run."""
    return reference.sample_grid(np.array([0.0, duration / 3, 2 * duration / 3]))[0]


# ---------------------------------------------------------------------------------------------
# the paper arm


def paper_setup(check: bool = True) -> RobotSetup:
    """The paper's arm exactly: gears 88/210, Table I motors accurate in the plant and
    inaccurate in the controller, Kp (7.45, 9.40) V/rad, Kd (5.0, 0.20) V s/rad, Ts 1 ms,
    h 0.2 ms, the paper perturbation and reference; payload 0.5 kg on 'tool' at 5 s, step
    -2 N m at 5 s, friction Coulomb 2 % and viscous 1 % (per rad/s) of the effort limits (20,
    10 N m). The gains are given: the check reports, never derates."""
    return _paper_setup_cached(bool(check))


@functools.lru_cache(maxsize=4)
def _paper_setup_cached(check: bool) -> RobotSetup:
    robot = load_robot(str(PAPER_URDF), with_visuals=False)
    true_m = tuple(paper_motor(True, n) for n in PAPER_GEARS)
    model_m = tuple(paper_motor(False, n) for n in PAPER_GEARS)
    kp, kd = (7.45, 9.40), (5.0, 0.20)
    ref = paper_reference()
    lo, hi = _limits(robot.model)
    setup = RobotSetup(
        name="paper",
        urdf=str(PAPER_URDF),
        joints=_joints(robot, true_m, model_m, kp, kd, ref, 1e-3, RUN_DURATION),
        perturbation=paper_perturbation(),
        payload=Payload("tool", 0.5),
        payload_time=5.0,
        friction=FrictionSpec(viscous=(0.2, 0.1), coulomb=(0.4, 0.2)),
        step_torque=(-2.0, -2.0),
        step_time=5.0,
        reference=ReferenceFactory("paper"),
        fast=ReferenceFactory("sines", (0.0, 0.0), lo, hi),
        q0=(0.0, 0.0),
        notc=PAPER_NOTC,
        design={"rule": "paper values (given)"},
    )
    if check:
        setup = replace(setup, check=stability_check(setup, RUN_DURATION))
    return setup


def _limits(model):
    from notc_pin.models import tangent_limits

    lo, hi = tangent_limits(model)
    return tuple(float(x) for x in lo), tuple(float(x) for x in hi)


# ---------------------------------------------------------------------------------------------
# any URDF arm


def urdf_setup(
    robot: str | Path,
    *,
    reference: ReferenceSpec | None = None,
    payload_mass: float | None = 1.0,
    payload_frame: str | None = None,
    payload_time: float = 5.0,
    bandwidth: float = URDF_BANDWIDTH,
    damping: float = URDF_DAMPING,
    motors=None,
    friction: str | FrictionSpec | None = "rule",
    duration: float = RUN_DURATION,
    Ts: float = 1e-3,
    h: float = 2e-4,
    check: bool = True,
) -> RobotSetup:
    """The default set-up of a fixed-base arm (example-robot-data name or URDF path):

    * motors: Table I (accurate in the plant, inaccurate in the controller), or ``motors``
      (a :class:`~notc_pin.models.MotorSpec`);
    * gears: the URDF transmission reduction where given and > 1 (1 is a placeholder, e.g. the
      UR description), else :func:`~notc_pin.models.size_gears` for the peak RNEA torque of the
      reference over ``duration`` on the nominal model carrying the payload (50 % of stall at
      24 V, n >= 50);
    * reference: the quintic point-to-point :class:`~notc_pin.models.ReferenceSpec` inside the
      joint limits (or ``reference``); 'fast': sines centred at its start;
    * PD gains: per joint, natural frequency ``bandwidth`` [rad/s] and damping ratio
      ``damping`` at the largest model inertia M^_jj + n^2 J^ along the reference
      (:func:`~notc_pin.control.design_joint_gains`), the bandwidth lowered while the sampled
      joint loop (ZOH, L/R pole, back-EMF) is unstable at any inertia along the reference with
      the torque constant x 0.5, 1 or 2; then (``check``) the linearised check of every
      controller (:func:`stability_check`), lowering all bandwidths (or NOTC's learning rate)
      until it passes;
    * true arm: every moving link 20 % heavier; payload ``payload_mass`` [kg] (None: none) on
      the end-effector frame at ``payload_time`` [s]; step -2 N m per joint at 5 s; friction
      ("rule") Coulomb 2 % and viscous 1 % (per rad/s) of the URDF effort limit;
    * NOTC: hidden 20, alpha 0.003, inputs q, dq, q_des, dq_des, ddq_des, normalised.

    ConfigError (one line): a joint without an effort limit > 0 when the friction rule needs
    it. Continuous joints (nq != nv) are accepted without the linearised check
    (:func:`setup_for` refuses them: ctc and slotine-li need nq == nv).
    """
    key = (
        str(robot),
        reference,
        payload_mass,
        payload_frame,
        payload_time,
        bandwidth,
        damping,
        motors,
        friction,
        duration,
        Ts,
        h,
        bool(check),
    )
    return _urdf_setup_cached(key)


@functools.lru_cache(maxsize=32)
def _urdf_setup_cached(key) -> RobotSetup:
    robot, reference, payload_mass, payload_frame, payload_time, bandwidth, damping = key[:7]
    motors, friction, duration, Ts, h, check = key[7:]
    loaded = load_robot(robot, with_visuals=False)
    model, nv = loaded.model, loaded.nv
    effort = np.asarray(model.effortLimit, dtype=float)
    if isinstance(friction, str):
        if friction != "rule":
            raise ConfigError(f"friction must be 'rule', a FrictionSpec or None, got {friction!r}")
        bad = [
            loaded.joint_names[j]
            for j in range(nv)
            if not (np.isfinite(effort[j]) and effort[j] > 0)
        ]
        if bad:
            raise ConfigError(
                f"robot {robot!r}: joints {bad} have no effort limit > 0; the friction rule "
                "needs one"
            )
        friction = FrictionSpec(viscous=tuple(0.01 * effort), coulomb=tuple(0.02 * effort))
    ref_spec = reference or ReferenceSpec()
    ref = ref_spec.build(model)
    payload = None
    if payload_mass is not None:
        payload = Payload(payload_frame or loaded.end_effector_frame, payload_mass)
    sized = model if payload is None else attach_payload(model, payload)
    peak = reference_peak_torque(sized, ref, duration)
    spec = motors or paper_motor_spec()
    names = loaded.joint_names
    true_tables, _ = spec.tables(names)
    for k, t in enumerate(true_tables):
        if "K_m" not in t or "R" not in t:
            raise ConfigError(f"motor of joint '{names[k]}' needs K_m and R")
    given = list(spec.given_gears(names))
    for j in range(nv):
        g = loaded.gear_ratios[j] if j < len(loaded.gear_ratios) else None
        if given[j] is None and g is not None and g > 1:
            given[j] = float(g)
    sizing = size_gears(
        true_tables, peak, spec.supply_voltage, spec.torque_fraction, spec.min_gear, names, given
    )
    true_m, model_m = spec.motors(names, sizing.gear_ratios)
    bank = MotorBank(model_m)
    inertias = _inertias(model, bank, ref, duration)
    kp, kd, w, _ = design_joint_gains(inertias, bank, bandwidth, damping, Ts)
    q0 = tuple(float(x) for x in ref.sample(0.0)[0])
    lo, hi = _limits(model)
    links = Perturbation(default=LinkPerturbation(mass_scale=1.2))
    setup = RobotSetup(
        name=loaded.name,
        urdf=str(robot),
        joints=_joints(loaded, true_m, model_m, kp, kd, ref, Ts, duration),
        perturbation=links,
        payload=payload,
        payload_time=payload_time,
        friction=friction,
        step_torque=tuple(-2.0 for _ in range(nv)),
        step_time=5.0,
        reference=ReferenceFactory("spec", spec=ref_spec, urdf=str(robot)),
        fast=ReferenceFactory("sines", q0, lo, hi),
        q0=q0,
        Ts=Ts,
        h=h,
        notc=NDOF_NOTC,
        reference_spec=ref_spec,
        windows=_windows_for(ref, payload_time if payload else None, duration),
        duration=duration,
        sizing=sizing,
        design={
            "rule": f"URDF default: w {bandwidth:g} rad/s, zeta {damping:g}",
            "requested_bandwidth_rad_per_s": bandwidth,
            "requested_damping": damping,
            "sampled_bandwidth_rad_per_s": [float(x) for x in w],
        },
    )
    if check and model.nq == nv:
        setup = _checked(setup)
    return setup


def _checked(
    setup: RobotSetup, derate: float = 0.8, max_rounds: int = 8, strict: bool = True
) -> RobotSetup:
    """Run the linearised check; while a PD-based controller fails lower every joint's
    bandwidth by ``derate`` (gains scaled: Kp by derate^2, the damping kept), while only NOTC
    fails halve its learning rate; ConfigError after ``max_rounds`` (``strict``), else the
    first set-up's gains with the failing controllers named in the check's notes."""
    notes = []
    first = None
    for _ in range(max_rounds):
        chk = stability_check(setup, setup.duration)
        if first is None:
            first = (setup, chk)
        bad = chk.failing()
        if not bad:
            return replace(setup, check=replace(chk, notes="; ".join(notes)))
        if not strict and not (set(bad) & set(MARGIN_CONTROLLERS)):
            # only controllers whose own rules a lower PD bandwidth does not fix: keep the gains
            note = f"{', '.join(bad)} unstable with these gains"
            return replace(setup, check=replace(chk, notes="; ".join([*notes, note])))
        if bad == ["notc"]:
            lr = setup.notc.learning_rate / 2
            notes.append(f"NOTC learning rate -> {lr:g}")
            setup = replace(setup, notc=replace(setup.notc, learning_rate=lr))
            continue
        setup = _derated(setup, derate)
        notes.append(f"bandwidth x {derate:g} ({', '.join(bad)} unstable)")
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


def _derated(setup: RobotSetup, f: float) -> RobotSetup:
    robot = load_robot(setup.urdf, with_visuals=False)
    bank = MotorBank(setup.model_motors)
    inertias = _inertias(robot.model, bank, setup.reference(), setup.duration)
    w = np.array(setup.design["sampled_bandwidth_rad_per_s"]) * f
    kp, kd = _gains_at(inertias.max(axis=0), bank, w, setup.design["requested_damping"])
    joints = _joints(
        robot,
        setup.true_motors,
        setup.model_motors,
        kp,
        kd,
        setup.reference(),
        setup.Ts,
        setup.duration,
        _sensors(setup),
    )
    design = dict(setup.design, sampled_bandwidth_rad_per_s=[float(x) for x in w])
    return replace(setup, joints=joints, design=design)


def _gains_at(inertia, bank, w, zeta):
    from notc_pin.control import gains_for_inertia

    return gains_for_inertia(inertia, bank, w, zeta)


# ---------------------------------------------------------------------------------------------
# the check


class _Probe(Reference):
    """The run's reference at t = 0 (what the gain rules read), constant at ``q`` after."""

    def __init__(self, reference: Reference, q) -> None:
        self.nq = reference.nq
        self._start = reference.sample(0.0)
        z = np.zeros(self.nq)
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
    from notc_pin.models import apply_perturbation
    from notc_pin.scenarios.scenario import build_controller
    from notc_pin.sim import Plant, linearise

    robot = load_robot(setup.urdf, with_visuals=False)
    true_model = apply_perturbation(robot.model, setup.perturbation)
    ref = setup.reference()
    configs = _check_configurations(ref, duration)
    worst, nominal = [], []
    for name in controllers:
        if name == "notc":
            sc = setup.scenario("check", controller="ct", notc=setup.notc, duration=duration)
        else:
            if name not in controller_names():
                raise ConfigError(f"stability check: unknown controller {name!r}")
            sc = setup.scenario("check", controller=name, duration=duration)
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
        tuple(worst), tuple(nominal), tuple(float(s) for s in scales), len(configs)
    )


# ---------------------------------------------------------------------------------------------


def setup_for(robot: str, check: bool = True) -> RobotSetup:
    """``"paper"``, a name of :data:`notc_pin.models.ERD_ROBOTS` or a URDF path (its default
    :func:`urdf_setup`); ConfigError for continuous joints (ctc, slotine-li and the check need
    nq == nv)."""
    if robot == "paper":
        return paper_setup(check)
    p = Path(robot)
    if robot in ERD_ROBOTS or p.suffix.lower() == ".urdf" or p.is_file():
        model = load_robot(robot, with_visuals=False).model
        if model.nq != model.nv:
            raise ConfigError(
                f"robot {robot!r} has continuous joints (nq = {model.nq}, nv = {model.nv}); "
                "ctc, slotine-li and the stability check need revolute/prismatic joints"
            )
        return urdf_setup(robot, check=check)
    raise ConfigError(
        f"--robot must be 'paper', an example-robot-data name ({', '.join(sorted(ERD_ROBOTS))}) "
        f"or a URDF file, got {robot!r}"
    )


# ---------------------------------------------------------------------------------------------
# drive presets


def _sensors(setup: RobotSetup):
    return None if setup.realism is None else setup.realism.sensors


def friction_rule(model) -> FrictionSpec:
    """The set-up's joint friction: Coulomb 2 % [N m] and viscous 1 % [N m s/rad] of the URDF
    effort limit; ConfigError for a joint without an effort limit > 0."""
    effort = np.asarray(model.effortLimit, dtype=float)
    bad = [j for j in range(model.nv) if not (np.isfinite(effort[j]) and effort[j] > 0)]
    if bad:
        raise ConfigError(f"joints {bad} have no effort limit > 0; the friction rule needs one")
    return FrictionSpec(viscous=tuple(0.01 * effort), coulomb=tuple(0.02 * effort))


def holding_current(setup: RobotSetup) -> np.ndarray:
    """Largest current per motor [A] that holds the true arm (with its payload and step load)
    still at the check configurations: |g(q) - tau_step| / (n K_m) of the true motors."""
    from notc_pin.models import apply_perturbation

    robot = load_robot(setup.urdf, with_visuals=False)
    model = apply_perturbation(robot.model, setup.perturbation)
    if setup.payload is not None:
        model = attach_payload(model, setup.payload)
    data = model.createData()
    bank = MotorBank(setup.true_motors)
    step = np.asarray(setup.step_torque, dtype=float)
    worst = np.zeros(model.nv)
    for q in _check_configurations(setup.reference(), setup.duration):
        g = pin.computeGeneralizedGravity(model, data, np.asarray(q, dtype=float))
        worst = np.maximum(worst, np.maximum(np.abs(g), np.abs(g - step)))
    return worst / bank.torque_gain


def with_preset(
    setup: RobotSetup, name: str, explicit: dict | None = None, check: bool | None = None
) -> RobotSetup:
    """The set-up under the drive preset ``name`` (:data:`notc_pin.scenarios.realism.PRESETS`),
    explicit ``drive.<field>`` / ``sensors.<field>`` values of ``explicit`` winning, gains
    redesigned for the sensing chain and checked with it:

    * friction: the preset's Stribeck model with the set-up's Coulomb and viscous values;
    * gains: a joint whose sampled loop (:func:`notc_pin.control.sampled_check`, with the
      velocity estimate and the delay) is stable at every inertia and torque-constant scale
      keeps its gains; any other is redesigned (:func:`notc_pin.control.design_joint_gains`)
      at its own natural frequency (at its largest inertia) with the set-up's requested
      damping ratio (:data:`URDF_DAMPING` for given gains), derated until that loop is stable;
    * the linearised check of every controller then runs with the chain; where it fails, the
      PD bandwidth is derated (:func:`_checked`, not strict: a controller that stays unstable
      is named in the check, not refused).

    ``check`` (default: whether ``setup`` was checked) runs the linearised check. ConfigError
    when the preset's current limit cannot hold the arm (:func:`holding_current`).
    """
    preset = drive_preset(name)
    robot = load_robot(setup.urdf, with_visuals=False)
    try:
        fr = setup.friction if setup.friction is not None else friction_rule(robot.model)
    except ConfigError as exc:
        raise ConfigError(
            f"drive preset {name!r} on robot {setup.name!r}: its Stribeck friction takes the "
            f"scenario's friction or the effort-limit rule: {exc}; give [friction]"
        ) from None
    realism = preset.realism([m.R for m in setup.true_motors], fr.coulomb, fr.viscous)
    realism = merged(realism, explicit or {})
    if realism.drive.current_limit is not None:
        need = holding_current(setup)
        i_max = np.broadcast_to(np.asarray(realism.drive.current_limit, dtype=float), need.shape)
        short = [setup.joints[j].name for j in range(need.size) if need[j] >= i_max[j]]
        if short:
            raise ConfigError(
                f"drive preset {name!r}: current limit {[round(float(x), 3) for x in i_max]} A "
                f"cannot hold joints {short} of robot {setup.name!r} (needs "
                f"{[round(float(x), 3) for x in need]} A); set drive.current_limit"
            )
    sensors = realism.sensors
    bank = MotorBank(setup.model_motors)
    ref = setup.reference()
    inertias = _inertias(robot.model, bank, ref, setup.duration)
    kp, kd = np.array(setup.kp), np.array(setup.kd)
    given = sampled_check(inertias, bank, kp, kd, setup.Ts, sensors=sensors)
    w_own = analyse_gains(inertias.max(axis=0), bank, kp, kd)[0]
    redo = given >= 1.0
    w = w_own.copy()
    damping = setup.design.get("requested_damping", URDF_DAMPING)
    if redo.any():
        kp2, kd2, w2, _ = design_joint_gains(
            inertias, bank, w_own, damping, setup.Ts, sensors=sensors
        )
        kp[redo], kd[redo], w[redo] = kp2[redo], kd2[redo], w2[redo]
    design = dict(
        setup.design,
        preset=name,
        sampled_bandwidth_rad_per_s=[float(x) for x in w],
        requested_damping=damping,
    )
    joints = _joints(
        robot, setup.true_motors, setup.model_motors, kp, kd, ref, setup.Ts, setup.duration, sensors
    )
    out = replace(setup, joints=joints, realism=realism, design=design, check=None)
    if (setup.check is not None) if check is None else check:
        out = _checked(out, strict=False)
    kp, kd = out.kp, out.kd
    redo = [j for j in range(len(kp)) if (kp[j], kd[j]) != (setup.kp[j], setup.kd[j])]
    changed = [
        f"{setup.joints[j].name} Kp {setup.kp[j]:.4g} -> {kp[j]:.4g} V/rad, "
        f"Kd {setup.kd[j]:.4g} -> {kd[j]:.4g} V s/rad"
        for j in redo
    ]
    d, s = realism.drive, realism.sensors
    lim = d.current_limit if isinstance(d.current_limit, tuple) else (d.current_limit,)
    note = (
        f"supply {d.supply_voltage} V, current limit "
        f"{'/'.join(f'{x:.3g}' for x in lim)} A, "
        f"encoder {s.counts_per_rev} counts/rev ({s.encoder_side}), velocity "
        + (
            f"filter {s.velocity_cutoff_hz:g} Hz"
            if s.velocity_cutoff_hz is not None
            else f"observer {s.velocity_observer_bandwidth:g} rad/s"
            if s.velocity_observer_bandwidth is not None
            else "true"
        )
        + f", delay {s.delay_periods} period(s), Stribeck friction; "
        + (
            "gains redesigned for the sensing chain: " + "; ".join(changed)
            if changed
            else "the set-up's gains kept (stable with the sensing chain)"
        )
    )
    return replace(out, design=dict(out.design, preset_note=note))


class _Fixed:
    """A reference factory returning one given reference (picklable)."""

    def __init__(self, reference: Reference) -> None:
        self.reference = reference

    def __call__(self) -> Reference:
        return self.reference


def _setup_of(sc: Scenario) -> RobotSetup:
    """A set-up with the scenario's robot, motors, gains, timing, reference and compensator
    (the inputs of the gain design and the check)."""
    robot = load_robot(sc.urdf, with_visuals=False)
    if sc.reference_spec is not None:
        ref_factory = _Fixed(sc.reference_spec.build(robot.model))
    elif isinstance(sc.reference, Reference):
        ref_factory = _Fixed(sc.reference)
    else:
        ref_factory = sc.reference
    ref = ref_factory()
    recorded = sc.setup or {}
    notc = NOTCConfig(**recorded["notc"]) if isinstance(recorded.get("notc"), dict) else PAPER_NOTC
    nv = robot.nv
    return RobotSetup(
        name=str(recorded.get("name", robot.name)),
        urdf=sc.urdf,
        joints=_joints(
            robot, sc.true_motors, sc.model_motors, sc.kp, sc.kd, ref, sc.Ts, sc.duration
        ),
        perturbation=sc.perturbation,
        payload=None if sc.payload is None else sc.payload.payload,
        payload_time=0.0 if sc.payload is None else sc.payload.time,
        friction=sc.friction,
        step_torque=tuple(sc.disturbance.torque) if sc.disturbance else (0.0,) * nv,
        step_time=sc.disturbance.time if sc.disturbance else 0.0,
        reference=ref_factory,
        fast=ref_factory,
        q0=tuple(float(x) for x in ref.sample(0.0)[0]),
        Ts=sc.Ts,
        h=sc.h,
        notc=sc.notc or notc,
        windows=sc.windows,
        duration=sc.duration,
        design=dict(recorded.get("design") or {}),
    )


def apply_preset(sc: Scenario, name: str, explicit: dict | None = None) -> Scenario:
    """``sc`` under the drive preset ``name`` (:func:`with_preset` on the scenario's own
    robot, motors, gains, timing and reference): its drive, sensing chain and Stribeck friction
    (replacing ``sc.friction``; a friction model, elastic joints and backlash of ``sc.realism``
    stay), the redesigned gains, and the set-up record with the new design and check."""
    drive_preset(name)  # the name first: its error lists the presets
    ps = with_preset(_setup_of(sc), name, explicit, check=True)
    own = sc.realism or Realism()
    realism = replace(
        ps.realism,
        friction=own.friction or ps.realism.friction,
        elasticity=own.elasticity,
        backlash=own.backlash,
    )
    record = dict(sc.setup or {})
    record.update(
        {k: v for k, v in ps.to_dict().items() if k in ("joints", "design", "check", "realism")}
    )
    return sc.with_(kp=ps.kp, kd=ps.kd, realism=realism, friction=None, setup=record)
