"""Simulation: the plant (a Pinocchio arm driven by DC motors), its integrators, external torques, the
closed loop (with an optional drive and measurement chain) and its result. A plant backend implements :class:`PlantBackend` and :class:`Stepper`."""

from notc_pin.sim.disturbances import (  # noqa: F401
    ExternalTorque,
    NoTorque,
    PiecewiseConstantTorque,
    SineTorque,
    StepTorque,
    SumTorque,
)
from notc_pin.sim.drive import Drive, DriveSpec  # noqa: F401
from notc_pin.sim.friction import (  # noqa: F401
    Backlash,
    JointElasticity,
    JointFriction,
    LuGreFriction,
    StribeckFriction,
    deadzone,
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
from notc_pin.sim.plant import Plant  # noqa: F401
from notc_pin.sim.protocols import PlantBackend, Stepper  # noqa: F401
from notc_pin.sim.results import (  # noqa: F401
    FORMAT_VERSION,
    SIGNAL_UNITS,
    Result,
)
from notc_pin.sim.sensors import (  # noqa: F401
    CommandDelay,
    Encoder,
    SensorSpec,
    TrackingObserver,
    VelocityFilter,
)
from notc_pin.sim.steppers import (  # noqa: F401
    ManifoldStepper,
    RK4Stepper,
    block_for,
    check_steps,
)
