"""A robot set-up: the per-joint table (gear, motors, gains and what the gain analysis says of
them), the true arm, events, reference and timing every command runs on, and its record."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import pinocchio as pin

from notc_pin.analysis.metrics import Windows
from notc_pin.control import analyse_gains, joint_inertia, sampled_check
from notc_pin.errors import ConfigError
from notc_pin.models import (
    DCMotor,
    MotorBank,
    Move,
    Payload,
    Perturbation,
    RampDwellReference,
    Reference,
    ReferenceSpec,
    SumOfSines,
    load_robot,
    paper_reference,
)
from notc_pin.scenarios.realism import Realism
from notc_pin.scenarios.scenario import FrictionSpec, NOTCConfig, Scenario

PAPER_SUPPLY_V = 24.0
"""[V] the rated voltage recorded for a motor without one (the paper's Table I motor): the
supply of the drive preset ``realistic``."""
PAPER_NOTC = NOTCConfig()
"""The paper's compensator: 2-3-2 network on q, alpha = 0.045."""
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
URDF_DAMPING = 2.0  # requested damping ratio (with 1, NOTC on the UR5 oscillates at ~90 Hz)
RUN_DURATION = 10.0  # s, the run length the reference, gears and normalisation are sized for

# 'fast' reference: sines centred at the start, 0.2 rad at 0.5 Hz + 0.1 rad at 1 Hz, 1 s fade-in
FAST_AMPLITUDES = (0.2, 0.1)
FAST_FREQUENCIES = (0.5, 1.0)
FAST_RAMP = 1.0


def reference_peak_speed(reference, duration: float, dt: float = 0.01) -> np.ndarray:
    """Peak |q_d'| per joint [rad/s] of the reference over [0, duration]."""
    t = np.arange(0.0, duration + 1e-9, dt)
    return np.abs(reference.sample_grid(t)[1]).max(axis=0)


def reference_peak_torque(model: pin.Model, reference, duration: float, dt: float = 0.01):
    """Peak |tau| per joint [N m] of RNEA along the reference on ``model`` over [0, duration]."""
    data = model.createData()
    t = np.arange(0.0, duration + 1e-9, dt)
    q, v, a, _ = reference.sample_grid(t)
    peak = np.zeros(model.nv)
    for k in range(t.size):
        peak = np.maximum(peak, np.abs(pin.rnea(model, data, q[k], v[k], a[k])))
    return peak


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
            if self.lower is not None and len(self.q0) != len(self.lower):
                raise ConfigError(
                    "the 'fast' sines are sums in joint space: they need an arm without "
                    f"continuous joints (nq {len(self.q0)}, nv {len(self.lower)})"
                )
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
    skipped: tuple[str, ...] = ()
    """Controllers not checked: they do not run on an arm with continuous joints."""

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
            "skipped": list(self.skipped),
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
        default_scenario: the catalogue scenario a spec without one runs
            (:mod:`notc_pin.scenarios.catalogue`).
        rated_voltage: per motor [V]: its rating, the supply a drive preset gives it; None:
            the preset's supply (the paper's motor: 24 V, the preset's, stated as such).
        peak_current: per motor [A]: the drive's current limit a preset gives it; None: the
            preset's rule (min of its peak current and V_s / R).
        learning_scale: (controller, factor [-]) pairs: the factor the stability check scaled
            that controller's learning rates by (:meth:`learning_params`); absent: 1.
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
    default_scenario: str = "paper"
    rated_voltage: tuple[float, ...] | None = None
    peak_current: tuple[float, ...] | None = None
    learning_scale: tuple[tuple[str, float], ...] = ()

    def joint_table(self, kp, kd, sensors=None) -> tuple[JointSetup, ...]:
        """The per-joint table of this set-up for PD gains ``kp`` [V/rad], ``kd`` [V s/rad]
        (the gain analysis over its reference; the sampled loop with ``sensors``)."""
        robot = load_robot(self.urdf, with_visuals=False)
        return _joints(
            robot,
            self.true_motors,
            self.model_motors,
            kp,
            kd,
            self.reference(),
            self.Ts,
            self.duration,
            sensors,
        )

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

    def learning_params(self, controller: str) -> dict[str, float]:
        """The set-up's values of a controller's learning rates (the registry's
        ``learning_rates``): its defaults x the factor the stability check derated them by;
        empty when the check left them as they are."""
        from notc_pin.control import make_params
        from notc_pin.control.registry import get_entry

        scale = dict(self.learning_scale).get(controller)
        if scale is None or scale == 1.0:
            return {}
        defaults = make_params(controller, {})
        return {k: getattr(defaults, k) * scale for k in get_entry(controller).learning_rates}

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
            "duration": self.duration,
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
            "rated_voltage_V": self.rated_voltages(),
            "rated_voltage_note": (
                "the motors' ratings (the catalogue's datasheet values)"
                if self.rated_voltage is not None
                else f"the paper's motor has no rating in the paper: {PAPER_SUPPLY_V:g} V, the "
                "drive preset's supply"
            ),
            "peak_current_A": None if self.peak_current is None else list(self.peak_current),
            "sizing": self.sizing.to_dict() if hasattr(self.sizing, "to_dict") else None,
            "default_scenario": self.default_scenario,
            **({} if self.realism is None else {"realism": self.realism.to_dict()}),
            **({"learning_scale": dict(self.learning_scale)} if self.learning_scale else {}),
        }

    def rated_voltages(self) -> list[float]:
        """Per motor [V]: its rating, or the preset's supply (:data:`PAPER_SUPPLY_V`)."""
        if self.rated_voltage is not None:
            return [float(v) for v in self.rated_voltage]
        return [PAPER_SUPPLY_V for _ in self.joints]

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
        if hasattr(self.sizing, "lines"):
            out.append("  actuators (motor catalogue, sizing table):")
            out.extend(f"    {line}" for line in self.sizing.lines())
        for note in self.design.get("gain_notes") or ():
            out.append(f"  {note}")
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
            if c.skipped:
                out.append(
                    f"  check skipped {', '.join(c.skipped)}: they do not run on an arm with "
                    "continuous joints (nq != nv)"
                )
        return out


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


def _limits(model):
    from notc_pin.models import tangent_limits

    lo, hi = tangent_limits(model)
    return tuple(float(x) for x in lo), tuple(float(x) for x in hi)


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


class _Fixed:
    """A reference factory returning one given reference (picklable)."""

    def __init__(self, reference: Reference) -> None:
        self.reference = reference

    def __call__(self) -> Reference:
        return self.reference
