"""Scenarios: a frozen, validated description of one run, and the builder that turns it into
plant, controller and reference (config -> models -> plant/controller -> simulation).

The paper's three runs (DESIGN.md s.1) are in :data:`PAPER_SCENARIOS`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from .actuators import PAPER_GEARS, DCMotor, MotorBank, paper_motor
from .controllers import NOTC, Controller, IndependentJointCT
from .disturbances import ExternalTorque, NoTorque, StepTorque
from .errors import ConfigError, check_finite, check_positive, check_vector
from .metrics import Windows, standard_metrics
from .nn import TwoLayerPerceptron
from .plant import JointFriction, Plant
from .results import Result
from .robots import (
    PAPER_URDF,
    Payload,
    Perturbation,
    RobotModel,
    apply_perturbation,
    attach_payload,
    load_urdf,
    paper_perturbation,
)
from .simulation import MeasurementNoise, SimulationSettings, simulate
from .trajectories import Reference, paper_reference


@dataclass(frozen=True)
class NOTCConfig:
    """The neural compensator (paper section II): sizes, learning rate, seed.

    Attributes:
        hidden: hidden-layer size (3 in the paper).
        learning_rate: alpha of eqs. (1)-(2) at the control period Ts [-].
        seed: seed of the initial W1, b1 draw.
        init_range: W1, b1 uniform in +-init_range.
        inputs: "q" (measured joint angles, the paper) or "q,v".
    """

    hidden: int = 3
    learning_rate: float = 0.045
    seed: int = 0
    init_range: float = 0.5
    inputs: str = "q"

    def __post_init__(self) -> None:
        if not isinstance(self.hidden, int) or self.hidden < 1:
            raise ConfigError(f"NOTCConfig.hidden must be an integer >= 1, got {self.hidden!r}")
        check_positive("NOTCConfig.learning_rate", self.learning_rate)
        check_positive("NOTCConfig.init_range", self.init_range)
        if not isinstance(self.seed, int):
            raise ConfigError(f"NOTCConfig.seed must be an integer, got {self.seed!r}")
        if self.inputs not in ("q", "q,v"):
            raise ConfigError(f"NOTCConfig.inputs must be 'q' or 'q,v', got {self.inputs!r}")


@dataclass(frozen=True)
class StepDisturbance:
    """External joint torque step: ``torque`` [N m] per joint from ``time`` [s] on."""

    time: float = 5.0
    torque: tuple[float, ...] = (-2.0, -2.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "time", check_finite("StepDisturbance.time", self.time))
        object.__setattr__(self, "torque", check_vector("StepDisturbance.torque", self.torque))

    def build(self, nv: int) -> ExternalTorque:
        if len(self.torque) != nv:
            raise ConfigError(
                f"StepDisturbance.torque has {len(self.torque)} entries, the robot has {nv} joints"
            )
        return StepTorque(self.time, self.torque)


@dataclass(frozen=True)
class FrictionSpec:
    """Unmodelled joint friction of the true arm (see :class:`notc_pin.plant.JointFriction`).

    Attributes:
        viscous: per joint [N m s/rad]; coulomb: per joint [N m]; smoothing: [rad/s].
    """

    viscous: tuple[float, ...]
    coulomb: tuple[float, ...]
    smoothing: float = 0.01

    def build(self, nv: int) -> JointFriction:
        f = JointFriction(self.viscous, self.coulomb, self.smoothing)
        if f.viscous.size != nv:
            raise ConfigError(f"FrictionSpec has {f.viscous.size} joints, the robot has {nv}")
        return f


@dataclass(frozen=True)
class PayloadEvent:
    """A payload that the true arm picks up at ``time`` [s] (0: carried from the start)."""

    payload: Payload
    time: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "time", check_finite("PayloadEvent.time [s]", self.time))


def _paper_motors(accurate: bool) -> tuple[DCMotor, ...]:
    return tuple(paper_motor(accurate, n) for n in PAPER_GEARS)


@dataclass(frozen=True)
class Scenario:
    """Everything that defines one run.

    Attributes:
        name: identifier used in file names.
        description: one line for reports.
        urdf: the controller's (nominal) robot model.
        perturbation: nominal -> true robot (structured uncertainty of the arm).
        true_motors, model_motors: the plant's motors and the controller's estimates.
        kp [V/rad], kd [V s/rad]: PD gains per joint, on motor position.
        controller: name of the base controller in :data:`CONTROLLERS` ("ct": the paper's
            PD + FFC + computed torque; "pd-ffc": without the computed-torque term).
        notc: the compensator wrapped around the base controller, or None.
        disturbance: the external torque step (unstructured uncertainty), or None.
        friction: unmodelled joint friction of the true arm, or None.
        payload: a payload on the true arm (from a given time on), or None.
        noise: measurement noise on the joint angles, or None.
        electrical: full motor model (L di/dt) in plant and feedforward, else the reduced L -> 0.
        duration, Ts, h [s]: run length, control period, integration step.
        windows: read-out windows of the metrics [s].
        reference: desired motion factory (called once per build).
    """

    name: str
    description: str = ""
    urdf: str = str(PAPER_URDF)
    perturbation: Perturbation = field(default_factory=paper_perturbation)
    true_motors: tuple[DCMotor, ...] = field(default_factory=lambda: _paper_motors(True))
    model_motors: tuple[DCMotor, ...] = field(default_factory=lambda: _paper_motors(False))
    kp: tuple[float, ...] = (7.45, 9.40)
    kd: tuple[float, ...] = (5.0, 0.20)
    controller: str = "ct"
    notc: NOTCConfig | None = None
    disturbance: StepDisturbance | None = None
    friction: FrictionSpec | None = None
    payload: PayloadEvent | None = None
    noise: MeasurementNoise | None = None
    electrical: bool = True
    duration: float = 10.0
    Ts: float = 1e-3
    h: float = 2e-4
    windows: Windows = field(default_factory=Windows)
    reference: Callable[[], Reference] = paper_reference

    def __post_init__(self) -> None:
        if not self.name or not isinstance(self.name, str):
            raise ConfigError(f"Scenario.name must be a non-empty string, got {self.name!r}")
        object.__setattr__(self, "kp", check_vector("Scenario.kp [V/rad]", self.kp))
        object.__setattr__(self, "kd", check_vector("Scenario.kd [V s/rad]", self.kd))
        if len(self.true_motors) != len(self.model_motors):
            raise ConfigError(
                f"Scenario has {len(self.true_motors)} true motors and "
                f"{len(self.model_motors)} model motors; they must match"
            )
        if self.controller not in CONTROLLERS:
            raise ConfigError(
                f"Scenario.controller {self.controller!r} is unknown; choose one of "
                f"{sorted(CONTROLLERS)}"
            )
        for gname in ("kp", "kd"):
            if len(getattr(self, gname)) != len(self.true_motors):
                raise ConfigError(
                    f"Scenario.{gname} has {len(getattr(self, gname))} entries, but there are "
                    f"{len(self.true_motors)} motors (one per joint)"
                )
        self.settings()  # validates duration, Ts, h
        self.windows.check_inside(self.duration)

    def settings(self) -> SimulationSettings:
        return SimulationSettings(duration=self.duration, Ts=self.Ts, h=self.h)

    def with_(self, **changes) -> Scenario:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    def describe(self) -> dict:
        """JSON-friendly description (the configuration part of a result's JSON)."""
        return {
            "name": self.name,
            "description": self.description,
            "robot": {"urdf": self.urdf, "perturbation": self.perturbation.to_dict()},
            "true_motors": [asdict(m) for m in self.true_motors],
            "model_motors": [asdict(m) for m in self.model_motors],
            "kp_V_per_rad": list(self.kp),
            "kd_Vs_per_rad": list(self.kd),
            "controller": self.controller,
            "notc": None if self.notc is None else asdict(self.notc),
            "friction": None if self.friction is None else asdict(self.friction),
            "payload": None if self.payload is None else asdict(self.payload),
            "noise": None if self.noise is None else asdict(self.noise),
            "disturbance": None
            if self.disturbance is None
            else {"time_s": self.disturbance.time, "torque_Nm": list(self.disturbance.torque)},
            "electrical_model": self.electrical,
            "windows_s": asdict(self.windows),
        }


@dataclass(eq=False)
class BuildContext:
    """What a controller factory gets: the scenario and the controller-side objects."""

    scenario: Scenario
    robot: RobotModel
    model_motors: MotorBank
    reference: Reference


ControllerFactory = Callable[[BuildContext], Controller]
CONTROLLERS: dict[str, ControllerFactory] = {}


def register_controller(name: str) -> Callable[[ControllerFactory], ControllerFactory]:
    """Decorator: make a base-controller factory available as ``Scenario(controller=name)``."""

    def deco(factory: ControllerFactory) -> ControllerFactory:
        CONTROLLERS[name] = factory
        return factory

    return deco


@register_controller("ct")
def _ct(ctx: BuildContext) -> Controller:
    sc = ctx.scenario
    return IndependentJointCT(
        ctx.robot.model, ctx.model_motors, sc.kp, sc.kd, ctx.reference, sc.electrical, True
    )


@register_controller("pd-ffc")
def _pd_ffc(ctx: BuildContext) -> Controller:
    sc = ctx.scenario
    return IndependentJointCT(
        ctx.robot.model, ctx.model_motors, sc.kp, sc.kd, ctx.reference, sc.electrical, False
    )


@dataclass(eq=False)
class Built:
    """The objects a scenario turns into."""

    robot: RobotModel
    true_model: object
    plant: Plant
    controller: Controller
    reference: Reference
    settings: SimulationSettings


def build(scenario: Scenario) -> Built:
    """Load the robot, perturb it, and assemble plant, controller and reference."""
    robot = load_urdf(Path(scenario.urdf))
    nv = robot.nv
    true_model = apply_perturbation(robot.model, scenario.perturbation)
    true_motors, model_motors = MotorBank(scenario.true_motors), MotorBank(scenario.model_motors)
    true_motors.check_size(nv)
    model_motors.check_size(nv)
    for name, gains in (("kp", scenario.kp), ("kd", scenario.kd)):
        if len(gains) != nv:
            raise ConfigError(
                f"Scenario.{name} has {len(gains)} entries, the robot has {nv} joints"
            )
    disturbance = NoTorque(nv) if scenario.disturbance is None else scenario.disturbance.build(nv)
    friction = None if scenario.friction is None else scenario.friction.build(nv)
    changes = ()
    if scenario.payload is not None:
        loaded = attach_payload(true_model, scenario.payload.payload)
        if scenario.payload.time <= 0.0:
            true_model = loaded
        else:
            changes = ((scenario.payload.time, loaded),)
    plant = Plant(
        true_model,
        true_motors,
        disturbance,
        electrical=scenario.electrical,
        friction=friction,
        model_changes=changes,
    )
    reference = scenario.reference()
    controller = CONTROLLERS[scenario.controller](
        BuildContext(scenario, robot, model_motors, reference)
    )
    if scenario.notc is not None:
        cfg = scenario.notc
        n_in = nv * (1 if cfg.inputs == "q" else 2)
        net = TwoLayerPerceptron(
            n_in, cfg.hidden, nv, cfg.learning_rate, seed=cfg.seed, init_range=cfg.init_range
        )
        controller = NOTC(controller, net, teaching="v_pd", inputs=cfg.inputs)
    return Built(robot, true_model, plant, controller, reference, scenario.settings())


def run(scenario: Scenario, progress: Callable[[float], None] | None = None) -> Result:
    """Build and simulate a scenario; the result carries its configuration and metrics."""
    b = build(scenario)
    result = simulate(
        b.plant,
        b.controller,
        b.reference,
        b.settings,
        config={"scenario": scenario.describe()},
        progress=progress,
        noise=scenario.noise,
    )
    step = scenario.disturbance
    result.metrics = standard_metrics(
        result,
        scenario.windows,
        step_time=None if step is None else step.time,
        step_torque=None if step is None else step.torque,
        gear_ratios=[m.n for m in scenario.true_motors],
    )
    return result


_STEP = StepDisturbance(time=5.0, torque=(-2.0, -2.0))
PAPER_SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario(
            "ct-structured",
            "CT (PD + FFC + computed torque), structured uncertainty only (Fig. 4)",
        ),
        Scenario(
            "ct-disturbed",
            "CT, structured uncertainty + 2 N m step load at 5 s (Figs. 5, 7, 9)",
            disturbance=_STEP,
        ),
        Scenario(
            "notc-disturbed",
            "CT + NOTC, structured uncertainty + 2 N m step load at 5 s (Figs. 6, 8, 10)",
            disturbance=_STEP,
            notc=NOTCConfig(),
        ),
    )
}


def paper_scenario(name: str) -> Scenario:
    """One of :data:`PAPER_SCENARIOS`, by name; ConfigError lists the names otherwise."""
    try:
        return PAPER_SCENARIOS[name]
    except KeyError:
        raise ConfigError(
            f"unknown scenario {name!r}; choose one of {sorted(PAPER_SCENARIOS)}"
        ) from None


from . import baselines as _baselines  # noqa: E402, F401  (registers the baseline controllers)
