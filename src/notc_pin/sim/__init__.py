"""Simulation: the plant (a Pinocchio arm driven by DC motors), its integrators, external torques, the
closed loop and its result."""

from notc_pin.sim.disturbances import (  # noqa: F401
    ExternalTorque,
    NoTorque,
    SineTorque,
    StepTorque,
    SumTorque,
)
from notc_pin.sim.linearize import (  # noqa: F401
    Linearisation,
    linearise,
)
from notc_pin.sim.loop import (  # noqa: F401
    MeasurementNoise,
    SimulationSettings,
    simulate,
)
from notc_pin.sim.plant import (  # noqa: F401
    JointFriction,
    ManifoldStepper,
    Plant,
    RK4Stepper,
    block_for,
    check_steps,
)
from notc_pin.sim.results import (  # noqa: F401
    FORMAT_VERSION,
    SIGNAL_UNITS,
    Result,
)
