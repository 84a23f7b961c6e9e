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
    PIDParams,
    SlotineLi,
    SlotineLiParams,
    SlotineLiRegressor,
    baseline_gains,
    ctc_static_error,
    dynamic_parameters,
    model_with_armature,
    pd_bandwidth,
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
    CTParams,
    IndependentJointCT,
    pd_gains_for_bandwidth,
)
from notc_pin.control.registry import (  # noqa: F401
    BuildContext,
    ControllerEntry,
    ControllerFactory,
    controller_names,
    describe_controllers,
    get_entry,
    get_factory,
    make_params,
    parameter_names,
    register_alias,
    register_controller,
    resolve,
)
