"""A rigid payload fixed to a frame of the robot, added to the inertia of the link carrying it."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from notc_pin.errors import ConfigError, check_positive, check_vector
from notc_pin.models.urdf import _frame_parent_joint, check_inertia


@dataclass(frozen=True)
class Payload:
    """A rigid payload fixed to a frame of the robot (e.g. held by the end effector).

    Attributes:
        frame: name of the frame it is attached to (a link or an operational frame).
        mass: [kg] (> 0).
        com: centre of mass in that frame [m].
        inertia: rotational inertia about its COM, in that frame [kg m^2] as (Ixx, Iyy, Izz)
            or a 3x3 nested sequence; default a small sphere of radius 0.02 m.
    """

    frame: str
    mass: float
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: tuple = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", check_positive("Payload.mass [kg]", self.mass))
        object.__setattr__(self, "com", check_vector("Payload.com [m]", self.com, 3))
        if not isinstance(self.inertia, Sequence | np.ndarray) or isinstance(self.inertia, str):
            raise ConfigError(
                f"Payload.inertia [kg m^2] must be 3 principal moments or a 3x3 matrix, "
                f"got {self.inertia!r}"
            )
        if len(self.inertia) == 0:
            d = 0.4 * self.mass * 0.02**2
            inertia = ((d, 0.0, 0.0), (0.0, d, 0.0), (0.0, 0.0, d))
        elif len(self.inertia) == 3 and np.ndim(self.inertia) == 1:
            inertia = tuple(
                tuple(row) for row in np.diag(check_vector("Payload.inertia", self.inertia, 3))
            )
        else:
            arr = np.asarray(check_vector("Payload.inertia", self.inertia, 9)).reshape(3, 3)
            inertia = tuple(tuple(float(x) for x in row) for row in arr)
        object.__setattr__(self, "inertia", inertia)
        check_inertia("Payload", pin.Inertia(self.mass, np.zeros(3), np.array(self.inertia)))

    def to_dict(self) -> dict:
        return {
            "frame": self.frame,
            "mass": self.mass,
            "com": list(self.com),
            "inertia": [list(r) for r in self.inertia],
        }

    @classmethod
    def from_dict(cls, data: Mapping) -> Payload:
        """From a table {frame, mass [kg], com [m], inertia [kg m^2]}; unknown keys rejected."""
        allowed = {"frame", "mass", "com", "inertia"}
        if not isinstance(data, Mapping):
            raise ConfigError(f"payload must be a table, got {data!r}")
        unknown = set(data) - allowed
        if unknown:
            raise ConfigError(
                f"payload has unknown fields {sorted(unknown)}; allowed {sorted(allowed)}"
            )
        if "frame" not in data or "mass" not in data:
            raise ConfigError("payload needs 'frame' (a frame name) and 'mass' [kg]")
        return cls(
            frame=str(data["frame"]),
            mass=data["mass"],
            com=data.get("com", (0.0, 0.0, 0.0)),
            inertia=data.get("inertia", ()),
        )


def attach_payload(model: pin.Model, payload: Payload) -> pin.Model:
    """A copy of ``model`` with ``payload`` rigidly added to the body that carries its frame."""
    if not model.existFrame(payload.frame):
        raise ConfigError(
            f"Payload.frame '{payload.frame}' is not a frame of the model "
            f"(frames: {[f.name for f in model.frames][:30]})"
        )
    out = pin.Model(model)
    frame = out.frames[out.getFrameId(payload.frame)]
    j = _frame_parent_joint(frame)
    if j == 0:
        raise ConfigError(f"Payload.frame '{payload.frame}' is fixed to the world, not to a link")
    local = pin.Inertia(payload.mass, np.array(payload.com), np.array(payload.inertia))
    out.inertias[j] = out.inertias[j] + frame.placement.act(local)
    return out
