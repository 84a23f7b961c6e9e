"""Comparison harness: every controller on every scenario, one metrics table and overlay plots.

``notc-pin compare --robot paper --scenarios all --controllers all --out DIR`` writes
``DIR/compare.csv``, ``DIR/compare.md`` and ``DIR/<scenario>.png`` (|q_d - q| and voltage of every
controller, per joint).

Robots: ``paper`` (the 2-DOF arm of the paper, DESIGN.md s.1), an example-robot-data name
(``ur5``, ``panda``, ...: :func:`notc_pin.models.robots.load_robot`) or a path to a fixed-base URDF.
For a URDF robot the set-up follows documented rules (:func:`urdf_setup`): Table I motors,
gears from the effort limits, PD gains with the paper's elbow loop dynamics, a 20 % heavier
true robot.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pinocchio as pin

from notc_pin.analysis.metrics import Windows, standard_metrics
from notc_pin.control import Controller, pd_bandwidth, pd_gains_for_bandwidth
from notc_pin.errors import ConfigError
from notc_pin.models import DCMotor, MotorBank, paper_motor, paper_motors
from notc_pin.models.robots import (
    ERD_ROBOTS,
    PAPER_URDF,
    LinkPerturbation,
    Payload,
    Perturbation,
    _child_link_name,
    load_robot,
    paper_arm,
    paper_perturbation,
)
from notc_pin.models.trajectories import (
    Move,
    RampDwellReference,
    Reference,
    SumOfSines,
    _tangent_limits,
    paper_reference,
)
from notc_pin.scenarios.scenario import (
    FrictionSpec,
    NOTCConfig,
    PayloadEvent,
    Scenario,
    StepDisturbance,
    build,
)
from notc_pin.sim import MeasurementNoise, simulate
from notc_pin.sim.results import Result, _atomic_write_text

# ---------------------------------------------------------------------------------------------
# references

FAST_AMPLITUDES = (0.2, 0.1)  # rad, every joint
FAST_FREQUENCIES = (0.5, 1.0)  # Hz
FAST_RAMP = 1.0  # s, fade-in of the sines (trajectories.SumOfSines)


@dataclass(frozen=True)
class ReferenceFactory:
    """A picklable reference factory: ``kind`` "ramp" (the paper's ramps and dwells from q0) or
    "sines" (:class:`~notc_pin.models.trajectories.SumOfSines` centred at q0: 0.2 rad at 0.5 Hz +
    0.1 rad at 1 Hz on every joint, zero phase, faded in over 1 s so it starts at rest at q0;
    ConfigError if q0 +- 0.3 rad leaves the joint limits ``lower``, ``upper`` [rad])."""

    kind: str
    q0: tuple[float, ...]
    lower: tuple[float, ...] | None = None
    upper: tuple[float, ...] | None = None

    def __call__(self) -> Reference:
        if self.kind == "ramp":
            v = tuple(-0.048 for _ in self.q0)
            return RampDwellReference(self.q0, (Move(1.5, 1.5, v, 0.05), Move(6.5, 1.5, v, 0.05)))
        if self.kind == "sines":
            return SumOfSines(
                self.q0,
                [FAST_AMPLITUDES for _ in self.q0],
                FAST_FREQUENCIES,
                ramp=FAST_RAMP,
                lower=self.lower,
                upper=self.upper,
            )
        raise ConfigError(f"ReferenceFactory.kind must be 'ramp' or 'sines', got {self.kind!r}")


# ---------------------------------------------------------------------------------------------
# robots


@dataclass(frozen=True)
class RobotSetup:
    """What the scenarios of one robot share."""

    name: str
    urdf: str
    perturbation: Perturbation
    true_motors: tuple[DCMotor, ...]
    model_motors: tuple[DCMotor, ...]
    kp: tuple[float, ...]
    kd: tuple[float, ...]
    q0: tuple[float, ...]
    payload_frame: str
    payload_mass: float
    step_torque: tuple[float, ...]
    friction: FrictionSpec
    ramp: Callable[[], Reference] = field(default=paper_reference)
    lower: tuple[float, ...] | None = None  # joint limits [rad] the 'fast' sines must respect
    upper: tuple[float, ...] | None = None


def _limits(model: pin.Model) -> tuple[tuple[float, ...], tuple[float, ...]]:
    lo, hi = _tangent_limits(model)
    return tuple(float(x) for x in lo), tuple(float(x) for x in hi)


def paper_setup() -> RobotSetup:
    """The paper's arm (DESIGN.md s.1). Friction rule: Coulomb 2 % and viscous 1 % (per rad/s)
    of the URDF effort limit (20, 10 N m)."""
    lower, upper = _limits(paper_arm(with_visuals=False).model)
    return RobotSetup(
        name="paper",
        urdf=str(PAPER_URDF),
        perturbation=paper_perturbation(),
        true_motors=tuple(paper_motor(True, n) for n in (88.0, 210.0)),
        model_motors=tuple(paper_motor(False, n) for n in (88.0, 210.0)),
        kp=(7.45, 9.40),
        kd=(5.0, 0.20),
        q0=(0.0, 0.0),
        payload_frame="tool",
        payload_mass=0.5,
        step_torque=(-2.0, -2.0),
        friction=FrictionSpec(viscous=(0.2, 0.1), coulomb=(0.4, 0.2)),
        lower=lower,
        upper=upper,
    )


# The paper's elbow loop, the template of the PD gain rule for URDF robots.
_V_NOM = 24.0  # V, supply voltage of the gear rule


def _paper_elbow_loop() -> tuple[float, float]:
    """(omega_n [rad/s], zeta) of the paper's elbow PD loop, motor side, at q = 0 with the
    controller's model: J theta'' + (B + K K_b/R + K Kd/R) theta' + K Kp/R theta, J = J_m +
    M_11/n^2 (omega_n = 169 rad/s, zeta = 2.9)."""
    model = paper_arm(with_visuals=False).model
    motors = paper_motors(False)
    kp, kd = (7.45, 9.40), (5.0, 0.20)
    wn = float(pd_bandwidth(model, motors, kp, np.zeros(2))[1])
    m = paper_motor(False, motors.n[1])
    M = pin.crba(model, model.createData(), np.zeros(2))
    J = m.J_m + M[1, 1] / m.n**2
    return wn, (m.B_m + m.K_m * m.K_b / m.R + m.K_m * kd[1] / m.R) / (J * 2.0 * wn)


def urdf_setup(robot: str | Path, name: str | None = None) -> RobotSetup:
    """Set-up of any fixed-base arm, an example-robot-data name or a URDF path
    (:func:`notc_pin.models.robots.load_robot`), by documented rules:

    * motors: Table I (accurate in the plant, inaccurate in the controller), one per joint;
    * gears: the URDF's transmission reduction if given and > 1, else n_j = effort_limit_j / stall
      torque of the true motor at 24 V (K_m 24 / R), rounded, at least 1;
    * PD gains: per joint the motor-side loop, linearised at q0 = neutral with the controller's
      model, has the natural frequency and damping of the paper's elbow loop
      (:func:`notc_pin.control.paper_law.pd_gains_for_bandwidth`: Kp = omega_n^2 R^ J / K^,
      Kd = (2 zeta omega_n J - B^ - K^ K_b^/R^) R^/K^, >= 0). Not the shoulder's: its zeta = 26
      needs a velocity gain K Kd / (R J) whose product with Ts exceeds 2 on the light UR5 joints,
      a velocity loop that the 1 ms sampling makes unstable;
    * true robot: every moving link 20 % heavier with 20 % more rotational inertia;
    * payload 1 kg on the end-effector frame (the last frame, unless example-robot-data names
      one); step -2 N m per joint; friction as :func:`paper_setup` (Coulomb 2 %, viscous 1 % per
      rad/s of the effort limit);
    * reference: the paper's ramps from q0; 'fast': sines within the joint limits.
    """
    loaded = load_robot(robot, with_visuals=False)
    model = loaded.model
    nv = model.nv
    if model.nq != nv:
        raise ConfigError(
            f"robot {str(robot)!r} has continuous joints (nq = {model.nq}, nv = {nv}); the "
            "comparison needs revolute/prismatic joints (nq == nv)"
        )
    effort = np.asarray(model.effortLimit, dtype=float)
    if np.any(~np.isfinite(effort)) or np.any(effort <= 0):
        raise ConfigError(f"URDF {robot}: every joint needs an effort limit > 0 for the gear rule")
    true0, hat0 = paper_motor(True, 1.0), paper_motor(False, 1.0)
    stall = true0.stall_torque(_V_NOM)
    gears = []
    for j in range(nv):
        g = loaded.gear_ratios[j] if j < len(loaded.gear_ratios) else None
        # a reduction of 1 in a URDF transmission is a placeholder (e.g. the UR description)
        gears.append(float(g) if g and g > 1 else float(max(1, round(effort[j] / stall))))
    q0 = pin.neutral(model)
    model_motors = tuple(hat0.with_gear(n) for n in gears)
    wn, zeta = _paper_elbow_loop()
    kp, kd = pd_gains_for_bandwidth(model, MotorBank(model_motors), q0, wn, zeta)
    links = {
        _child_link_name(model, j): LinkPerturbation(mass_scale=1.2, inertia_scale=1.2)
        for j in range(1, model.njoints)
    }
    lower, upper = _limits(model)
    return RobotSetup(
        name=name or loaded.name,
        urdf=str(robot),
        perturbation=Perturbation(links),
        true_motors=tuple(true0.with_gear(n) for n in gears),
        model_motors=model_motors,
        kp=kp,
        kd=kd,
        q0=tuple(float(x) for x in q0),
        payload_frame=loaded.end_effector_frame,
        payload_mass=1.0,
        step_torque=tuple(-2.0 for _ in range(nv)),
        friction=FrictionSpec(viscous=tuple(0.01 * effort), coulomb=tuple(0.02 * effort)),
        ramp=ReferenceFactory("ramp", tuple(float(x) for x in q0)),
        lower=lower,
        upper=upper,
    )


def robot_setup(robot: str) -> RobotSetup:
    """``paper``, an example-robot-data name of :data:`notc_pin.models.robots.ERD_ROBOTS` (``ur5``,
    ``panda``, ...) or a URDF path."""
    if robot == "paper":
        return paper_setup()
    p = Path(robot)
    if robot in ERD_ROBOTS or p.suffix.lower() == ".urdf" or p.is_file():
        return urdf_setup(robot)
    raise ConfigError(
        f"--robot must be 'paper', an example-robot-data name ({', '.join(sorted(ERD_ROBOTS))}) "
        f"or a URDF file, got {robot!r}"
    )


# ---------------------------------------------------------------------------------------------
# scenarios and controllers

SCENARIO_NAMES = ("paper", "payload", "friction", "fast", "noise")
NOISE_STD = 1e-4  # rad, joint angle measurement noise (about a 16-bit encoder's resolution)


def scenario_set(setup: RobotSetup) -> dict[str, Scenario]:
    """The comparison scenarios of a robot (10 s each, structured uncertainty in all):

    * paper: the paper's conditions, step load ``step_torque`` at 5 s;
    * payload: a payload attached to ``payload_frame`` at 5 s, no step;
    * friction: unmodelled joint friction, no step;
    * fast: sum of sines (:class:`~notc_pin.models.trajectories.SumOfSines`) centred at q0, 0.2 rad
      at 0.5 Hz + 0.1 rad at 1 Hz on every joint, faded in over 1 s, no step;
    * noise: the paper scenario with Gaussian noise of 1e-4 rad on the measured angles.
    """
    base = Scenario(
        "base",
        urdf=setup.urdf,
        perturbation=setup.perturbation,
        true_motors=setup.true_motors,
        model_motors=setup.model_motors,
        kp=setup.kp,
        kd=setup.kd,
        reference=setup.ramp,
    )
    step = StepDisturbance(5.0, setup.step_torque)
    payload = PayloadEvent(Payload(setup.payload_frame, setup.payload_mass), time=5.0)
    return {
        "paper": replace(base, name="paper", description="structured + step", disturbance=step),
        "payload": replace(base, name="payload", description="payload at 5 s", payload=payload),
        "friction": replace(
            base, name="friction", description="unmodelled friction", friction=setup.friction
        ),
        "fast": replace(
            base,
            name="fast",
            description="fast periodic trajectory",
            reference=ReferenceFactory("sines", setup.q0, setup.lower, setup.upper),
        ),
        "noise": replace(
            base,
            name="noise",
            description="step + noise on q",
            disturbance=step,
            noise=MeasurementNoise(NOISE_STD, seed=0),
        ),
    }


@dataclass(frozen=True)
class ControllerSpec:
    """A controller of the comparison: a registered base controller, optionally with NOTC."""

    base: str
    notc: NOTCConfig | None = None
    description: str = ""


CONTROLLER_SPECS: dict[str, ControllerSpec] = {
    "ct": ControllerSpec("ct", None, "paper: PD + FFC + CT, no NOTC"),
    "notc": ControllerSpec("ct", NOTCConfig(), "paper: PD + FFC + CT + NOTC (input q)"),
    "notc-qv": ControllerSpec("ct", NOTCConfig(inputs="q,v"), "NOTC with inputs q, v"),
    "notc-noct": ControllerSpec("pd-ffc", NOTCConfig(), "PD + FFC + NOTC (input q), no CT"),
    "pid": ControllerSpec("pid", None, "PID (integrator of PD output) + FFC + CT"),
    "ctc": ControllerSpec("ctc", None, "classic computed torque, measured state"),
    "slotine-li": ControllerSpec("slotine-li", None, "Slotine-Li adaptive"),
}
DEFAULT_CONTROLLERS = tuple(CONTROLLER_SPECS)


def _names(items: Sequence[str] | None, known: Sequence[str], what: str) -> list[str]:
    if items is None:
        return list(known)
    out: list[str] = []
    for item in items:
        for name in str(item).split(","):
            name = name.strip()
            if not name:
                continue
            if name == "all":
                out.extend(n for n in known if n not in out)
            elif name not in known:
                raise ConfigError(f"unknown {what} {name!r}; choose from {list(known)} or 'all'")
            elif name not in out:
                out.append(name)
    if not out:
        raise ConfigError(f"no {what} given")
    return out


# ---------------------------------------------------------------------------------------------
# running


class TimedController(Controller):
    """Wraps a controller and measures the wall time of each ``step`` [s]."""

    def __init__(self, inner: Controller) -> None:
        super().__init__()
        self.inner = inner
        self.nv = inner.nv
        self.signal_names = inner.signal_names
        self.scalar_signal_names = inner.scalar_signal_names
        self.compensation_signals = inner.compensation_signals
        self.signals = inner.signals
        self.total = 0.0
        self.calls = 0

    def reset(self) -> None:
        self.inner.reset()
        self.signals = self.inner.signals

    def step(self, t, q, v):
        t0 = time.perf_counter()
        out = self.inner.step(t, q, v)
        self.total += time.perf_counter() - t0
        self.calls += 1
        return out

    def describe(self) -> dict:
        return self.inner.describe()


def _with_duration(sc: Scenario, duration: float | None) -> Scenario:
    if duration is None or duration == sc.duration:
        return sc
    w = sc.windows

    def clip(win):
        return win if win[1] <= duration else (max(0.0, duration - 0.5), duration)

    return replace(
        sc,
        duration=duration,
        windows=Windows(clip(w.dwell_before), clip(w.ramp), (max(0.0, duration - 0.5), duration)),
    )


def event_time(sc: Scenario) -> float | None:
    """Time [s] of the scenario's step load or payload change, if any."""
    if sc.disturbance is not None:
        return sc.disturbance.time
    if sc.payload is not None and sc.payload.time > 0:
        return sc.payload.time
    return None


def error_elimination_time(
    result: Result,
    t_event: float,
    tolerance: float = 0.1,
    band: float = 0.01,
    horizon: float = 1.4,
) -> float:
    """Time [s] after ``t_event`` from which |e_m - e_m before| (motor side) stays below
    max(``tolerance`` x its peak after the event, ``band`` [rad]) until ``t_event + horizon``;
    the worst joint; 0 if it never leaves the band; inf if it never comes back (an error that
    settles at a new level, as without integral action, is never eliminated)."""
    t = result.time
    em = result["em"]
    before = (t >= t_event - 0.1 - 1e-9) & (t < t_event - 1e-9)
    after = (t >= t_event - 1e-9) & (t < t_event + horizon - 1e-9)
    if not np.any(before) or not np.any(after):
        return math.nan
    dev = np.abs(em[after] - em[before].mean(axis=0))
    worst = 0.0
    for j in range(em.shape[1]):
        out = np.flatnonzero(dev[:, j] > max(tolerance * dev[:, j].max(), band))
        if out.size == 0:
            continue
        if out[-1] == dev.shape[0] - 1:
            return math.inf
        worst = max(worst, t[after][out[-1] + 1] - t_event)
    return worst


def run_one(sc: Scenario, spec: ControllerSpec, name: str) -> dict:
    """Run one controller on one scenario; returns the table row and the plot traces."""
    sc = replace(sc, controller=spec.base, notc=spec.notc, name=f"{sc.name}-{name}")
    b = build(sc)
    ctl = TimedController(b.controller)
    wall0 = time.perf_counter()
    res = simulate(b.plant, ctl, b.reference, b.settings, noise=sc.noise)
    wall = time.perf_counter() - wall0
    step = sc.disturbance
    res.metrics = {}
    if res.time.size > 1:
        res.metrics = standard_metrics(
            res,
            sc.windows,
            step_time=None if step is None else step.time,
            step_torque=None if step is None else step.torque,
            gear_ratios=[m.n for m in sc.true_motors],
        )
    err = res["q_des"] - res["q"]
    t = res.time
    T = float(t[-1])
    late = t >= T - 0.5 - 1e-9
    te = event_time(sc)
    row = {
        "status": res.status,
        "rms_err_rad": float(np.sqrt(np.mean(err**2, axis=0)).max()),
        "max_err_rad": float(np.abs(err).max()),
        "ss_err_rad": float(np.abs(err[late]).mean(axis=0).max()),
        "torque_elim_s": max(res.metrics.get("elimination_time_s", [math.nan])),
        "error_elim_s": math.nan if te is None or te >= T else error_elimination_time(res, te),
        "rms_V": float(np.sqrt(np.mean(res["voltage"] ** 2, axis=0)).max()),
        "peak_V": float(np.abs(res["voltage"]).max()),
        "step_us": 1e6 * ctl.total / max(1, ctl.calls),
        "wall_s": wall,
    }
    return {"row": row, "t": t, "err": err, "voltage": res["voltage"], "joints": res.joint_names}


def _task(args):
    sc, spec, name = args
    return run_one(sc, spec, name)


COLUMNS = (
    ("rms_err_rad", "RMS err [rad]"),
    ("max_err_rad", "max err [rad]"),
    ("ss_err_rad", "late err [rad]"),
    ("torque_elim_s", "torque elim. [s]"),
    ("error_elim_s", "error elim. [s]"),
    ("rms_V", "RMS V [V]"),
    ("peak_V", "peak V [V]"),
    ("step_us", "step [us]"),
)


def _fmt(key: str, x: float) -> str:
    if isinstance(x, float) and math.isnan(x):
        return "-"
    if isinstance(x, float) and math.isinf(x):
        return "never"
    if key in ("rms_V", "peak_V"):
        return f"{x:.2f}"
    if key == "step_us":
        return f"{x:.0f}"
    if key.endswith("elim_s"):
        return f"{x:.3f}"
    return f"{x:.2e}"


def compare(
    robot: str = "paper",
    scenarios: Sequence[str] | None = None,
    controllers: Sequence[str] | None = None,
    out: str | Path = "compare",
    duration: float | None = None,
    jobs: int = 1,
    log: Callable[[str], None] | None = None,
    plots: bool = True,
) -> list[dict]:
    """Run every controller on every scenario; write compare.csv, compare.md and plots to ``out``.

    Returns the table rows (dicts with ``scenario``, ``controller`` and the metric columns).
    Errors are joint-side (q_d - q, true q), the largest over the joints; "late err" is the mean
    |q_d - q| over the last 0.5 s; "torque elim." is the paper's disturbance elimination time
    (:func:`notc_pin.analysis.metrics.elimination_time`), "error elim." :func:`error_elimination_time`
    after the step or payload change; voltages are the largest over the joints; "step" is the mean wall time
    of one controller step.
    """
    setup = robot_setup(robot)
    all_sc = scenario_set(setup)
    sc_names = _names(scenarios, SCENARIO_NAMES, "scenario")
    ctl_names = _names(controllers, tuple(CONTROLLER_SPECS), "controller")
    for s in sc_names:  # references fail here, in one line, rather than in a worker process
        try:
            all_sc[s].reference()
        except ConfigError as exc:
            raise ConfigError(f"robot {setup.name!r}, scenario {s!r}: {exc}") from None
    tasks = [
        (_with_duration(all_sc[s], duration), CONTROLLER_SPECS[c], c)
        for s in sc_names
        for c in ctl_names
    ]
    if jobs < 1:
        raise ConfigError(f"--jobs must be >= 1, got {jobs}")
    if jobs == 1:
        outs = []
        for task in tasks:
            outs.append(_task(task))
            if log:
                log(f"  {task[0].name} / {task[2]}: {outs[-1]['row']['wall_s']:.1f} s")
    else:
        with ProcessPoolExecutor(max_workers=jobs) as ex:
            outs = list(ex.map(_task, tasks))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for (sc, _, cname), o in zip(tasks, outs, strict=True):
        rows.append({"scenario": sc.name, "controller": cname} | o["row"])
    _write_tables(rows, out, setup)
    if plots:
        for s in sc_names:
            traces = [(c, o) for (sc, _, c), o in zip(tasks, outs, strict=True) if sc.name == s]
            _plot(s, traces, out / f"{s}.png", setup.name)
    return rows


def _write_tables(rows: list[dict], out: Path, setup: RobotSetup) -> None:
    keys = ["scenario", "controller", "status", *[k for k, _ in COLUMNS], "wall_s"]
    lines = [",".join(keys)]
    for r in rows:
        lines.append(",".join(str(r[k]) for k in keys))
    _atomic_write_text(out / "compare.csv", "\n".join(lines) + "\n")
    md = [
        f"# Comparison on robot `{setup.name}`",
        "",
        "Errors joint side, q_d - q [rad], largest over joints; late err = mean |q_d - q| over "
        "the last 0.5 s; torque elim. = the paper's disturbance elimination time (disturbance "
        "torque on the motor back within 5 % of the step, metrics.elimination_time, step "
        "scenarios); error elim. = time after the 5 s event (step or payload) until "
        "|e_m - e_m before| (motor side) stays below max(10 % of its peak, 0.01 rad), "
        "'never' = not within 1.4 s; worst "
        "joint; voltages largest over joints; step = controller wall time per control step "
        "(includes sampling the reference).",
        "",
        "| scenario | controller | " + " | ".join(h for _, h in COLUMNS) + " |",
        "|---|---|" + "---|" * len(COLUMNS),
    ]
    for r in rows:
        cells = [_fmt(k, r[k]) for k, _ in COLUMNS]
        name = r["controller"] + ("" if r["status"] == "ok" else f" ({r['status']})")
        md.append(f"| {r['scenario']} | {name} | " + " | ".join(cells) + " |")
    descr = "\n".join(f"- `{k}`: {v.description}" for k, v in CONTROLLER_SPECS.items())
    _atomic_write_text(out / "compare.md", "\n".join(md) + "\n\nControllers:\n" + descr + "\n")


def _plot(scenario: str, traces, path: Path, robot: str) -> None:
    from notc_pin.analysis import plots

    plt = plots.plt
    nv = traces[0][1]["err"].shape[1]
    fig, axes = plt.subplots(nv, 2, figsize=(11, 2.2 * nv + 0.8), sharex=True, squeeze=False)
    for c, o in traces:
        t = o["t"]
        for j in range(nv):
            axes[j, 0].semilogy(t, np.abs(o["err"][:, j]) + 1e-9, lw=0.8, label=c)
            axes[j, 1].plot(t, o["voltage"][:, j], lw=0.8, label=c)
    joints = traces[0][1]["joints"]
    for j in range(nv):
        axes[j, 0].set_ylabel(f"|q_d - q| [rad]\n{joints[j]}")
        axes[j, 1].set_ylabel("voltage [V]")
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    axes[-1, 1].set_xlabel("time [s]")
    axes[0, 1].legend(fontsize=7, loc="best")
    fig.suptitle(f"{robot}: scenario '{scenario}'")
    fig.tight_layout()
    plots.save(fig, path)


def markdown_table(path: str | Path) -> str:
    """The Markdown table written by :func:`compare` (for reports)."""
    return Path(path).read_text()
