"""notc-pin: Pinocchio-backed trajectory-tracking control research with geared DC motors and the
Neural Online Torque Compensator (NOTC)."""

__version__ = "0.1.0"
