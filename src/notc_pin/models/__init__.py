"""Models of the robot and its task: URDF loading and validation (``urdf``), the robot catalogue
(``catalogue``), perturbations and payloads that make the true arm (``perturbation``,
``payload``, ``visual``), DC motors (``motors``) and gear sizing (``gears``), reference
trajectories (``trajectories``)."""

from notc_pin.models.catalogue import (
    ERD_ROBOTS,
    PAPER_NAME,
    PAPER_URDF,
    ERDRobot,
    erd_robot_names,
    erd_share_dir,
    load_robot,
    paper_arm,
)
from notc_pin.models.gears import GearSizing, size_gears
from notc_pin.models.motors import (
    MOTOR_FIELDS,
    PAPER_GEARS,
    DCMotor,
    MotorBank,
    MotorSpec,
    paper_motor,
    paper_motor_spec,
    paper_motors,
)
from notc_pin.models.payload import Payload, attach_payload
from notc_pin.models.perturbation import (
    PAPER_LINKS_NOMINAL,
    PAPER_LINKS_TRUE,
    LinkPerturbation,
    Perturbation,
    PerturbationDistribution,
    apply_perturbation,
    moving_links,
    paper_perturbation,
)
from notc_pin.models.trajectories import (
    ConfigurationReference,
    Move,
    QuinticPointToPoint,
    RampDwellReference,
    Reference,
    ReferenceSpec,
    SumOfSines,
    paper_reference,
    tangent_limits,
)
from notc_pin.models.urdf import (
    RobotModel,
    check_inertia,
    child_link_name,
    load_urdf,
    validate_model,
)
from notc_pin.models.visual import link_axis, perturb_visual_model

__all__ = [
    "ERD_ROBOTS",
    "MOTOR_FIELDS",
    "PAPER_GEARS",
    "PAPER_LINKS_NOMINAL",
    "PAPER_LINKS_TRUE",
    "PAPER_NAME",
    "PAPER_URDF",
    "ConfigurationReference",
    "DCMotor",
    "ERDRobot",
    "GearSizing",
    "LinkPerturbation",
    "MotorBank",
    "MotorSpec",
    "Move",
    "Payload",
    "Perturbation",
    "PerturbationDistribution",
    "QuinticPointToPoint",
    "RampDwellReference",
    "Reference",
    "ReferenceSpec",
    "RobotModel",
    "SumOfSines",
    "apply_perturbation",
    "attach_payload",
    "check_inertia",
    "child_link_name",
    "erd_robot_names",
    "erd_share_dir",
    "link_axis",
    "load_robot",
    "load_urdf",
    "moving_links",
    "paper_arm",
    "paper_motor",
    "paper_motor_spec",
    "paper_motors",
    "paper_perturbation",
    "paper_reference",
    "perturb_visual_model",
    "size_gears",
    "tangent_limits",
    "validate_model",
]
