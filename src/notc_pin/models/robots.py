"""Former home of the robot models, kept so that old imports still work; the code now lives in
:mod:`~notc_pin.models.urdf`, :mod:`~notc_pin.models.catalogue`,
:mod:`~notc_pin.models.perturbation`, :mod:`~notc_pin.models.payload` and
:mod:`~notc_pin.models.visual`. Import from :mod:`notc_pin.models` instead."""

from notc_pin.models.catalogue import (  # noqa: F401
    ERD_ROBOTS,
    PAPER_URDF,
    ERDRobot,
    erd_robot_names,
    erd_share_dir,
    load_robot,
    paper_arm,
)
from notc_pin.models.payload import Payload, attach_payload  # noqa: F401
from notc_pin.models.perturbation import (  # noqa: F401
    PAPER_LINKS_NOMINAL,
    PAPER_LINKS_TRUE,
    LinkPerturbation,
    Perturbation,
    PerturbationDistribution,
    apply_perturbation,
    moving_links,
    paper_perturbation,
)
from notc_pin.models.urdf import (  # noqa: F401
    RobotModel,
    _child_link_name,
    check_inertia,
    child_link_name,
    load_urdf,
    validate_model,
)
from notc_pin.models.visual import link_axis, perturb_visual_model  # noqa: F401
