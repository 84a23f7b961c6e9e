"""Controllers: the common interface, the registry, the paper's PD + FFC + CT law, NOTC and its
network, and the baselines."""

from notc_pin.control.base import (  # noqa: F401
    Controller,
)
from notc_pin.control.baselines import (  # noqa: F401
    PAPER_ALPHA,
    ClassicCT,
    MotorMap,
    MotorPID,
    SlotineLi,
    SlotineLiRegressor,
    baseline_gains,
    ctc_static_error,
    dynamic_parameters,
    model_with_armature,
    pd_bandwidth,
    register_slotine_li,
    slotine_li_gamma_rule,
    true_parameters,
)
from notc_pin.control.network import (  # noqa: F401
    TwoLayerPerceptron,
)
from notc_pin.control.notc import (  # noqa: F401
    NOTC,
    NOTC_SIGNALS,
    input_size,
    parse_inputs,
)
from notc_pin.control.paper_law import (  # noqa: F401
    IndependentJointCT,
    pd_gains_for_bandwidth,
)
from notc_pin.control.registry import (  # noqa: F401
    CONTROLLERS,
    BuildContext,
    ControllerFactory,
    controller_names,
    get_factory,
    register_controller,
)
