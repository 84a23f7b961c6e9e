"""URDF loading and validation: a fixed-base URDF into Pinocchio, with its transmissions' gear
ratios; errors name the file and the link or joint."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from notc_pin.errors import ConfigError, RobotModelError, check_positive


@dataclass(frozen=True, eq=False)
class RobotModel:
    """A robot as loaded: Pinocchio model, optional visual geometry, and what the URDF says of gears.

    Attributes:
        name: robot name from the URDF.
        model: Pinocchio kinematic/dynamic model (joint side, SI).
        visual_model: Pinocchio visual geometry, or None if it could not be built.
        urdf_path: the file it was loaded from.
        package_dirs: folders searched for ``package://`` meshes.
        gear_ratios: per joint (order of ``model.names[1:]``), the transmission's mechanical
            reduction theta_motor / q [-], or None where the URDF has no transmission.
        end_effector_frame: name of the frame treated as the end effector (last frame by default).
    """

    name: str
    model: pin.Model
    visual_model: pin.GeometryModel | None
    urdf_path: Path | None
    package_dirs: tuple[str, ...] = ()
    gear_ratios: tuple[float | None, ...] = ()
    end_effector_frame: str = ""

    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def nv(self) -> int:
        return self.model.nv

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(self.model.names[1:])


def _frame_parent_joint(frame: pin.Frame) -> int:
    return frame.parentJoint if hasattr(frame, "parentJoint") else frame.parent


def _validate_urdf_xml(path: Path) -> ET.Element:
    """Parse the XML and check masses are numbers >= 0; errors name the link."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise RobotModelError(f"URDF {path} is not well-formed XML: {exc}") from None
    if root.tag != "robot":
        raise RobotModelError(f"URDF {path}: root element must be <robot>, got <{root.tag}>")
    for link in root.findall("link"):
        name = link.get("name", "?")
        mass = link.find("inertial/mass")
        if mass is None:
            continue
        raw = mass.get("value")
        try:
            value = float(raw)
        except (TypeError, ValueError):
            raise RobotModelError(
                f"URDF {path}: link '{name}' has a non-numeric mass value={raw!r}; "
                "a mass in kg > 0 is required"
            ) from None
        if not math.isfinite(value) or value < 0:
            raise RobotModelError(
                f"URDF {path}: link '{name}' has mass {raw!r} kg; a finite mass > 0 is required"
            )
        inertia = link.find("inertial/inertia")
        if inertia is not None:
            for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
                raw_i = inertia.get(key, "0")
                try:
                    if not math.isfinite(float(raw_i)):
                        raise ValueError
                except ValueError:
                    raise RobotModelError(
                        f"URDF {path}: link '{name}' has a non-numeric inertia {key}={raw_i!r}"
                    ) from None
    return root


def _transmission_reductions(root: ET.Element) -> dict[str, float]:
    """Joint name -> mechanical reduction, from the URDF's <transmission> elements."""
    out: dict[str, float] = {}
    for tr in root.findall("transmission"):
        joints = tr.findall("joint")
        reds = tr.findall("actuator/mechanicalReduction")
        if len(joints) != 1 or len(reds) != 1:
            continue
        raw = (reds[0].text or "").strip()
        jname = joints[0].get("name", "?")
        try:
            n = float(raw)
        except ValueError:
            raise RobotModelError(
                f"transmission '{tr.get('name')}' of joint '{jname}': mechanicalReduction "
                f"{raw!r} is not a number"
            ) from None
        out[jname] = check_positive(f"transmission of joint '{jname}' mechanicalReduction", n)
    return out


def validate_model(model: pin.Model, source: str = "model") -> None:
    """Check a serial, fixed-base arm with positive masses and consistent inertias."""
    if model.njoints < 2:
        raise RobotModelError(f"{source} has no moving joint")
    for j in range(1, model.njoints):
        jname = model.names[j]
        shortname = model.joints[j].shortname()
        if "FreeFlyer" in shortname or "Planar" in shortname:
            raise RobotModelError(
                f"{source}: joint '{jname}' is a floating base ({shortname}); "
                "only fixed-base arms are supported"
            )
        inertia = model.inertias[j]
        link = child_link_name(model, j)
        if not inertia.mass > 0:
            raise RobotModelError(
                f"{source}: link '{link}' (moved by joint '{jname}') has mass {inertia.mass} kg; "
                "every moving link needs an <inertial> with mass > 0"
            )
        try:
            check_inertia(f"{source}: link '{link}'", inertia)
        except ConfigError as exc:
            raise RobotModelError(str(exc)) from None


def check_inertia(name: str, inertia: pin.Inertia) -> None:
    """Raise ConfigError unless mass > 0 and the rotational inertia is physically consistent.

    Consistency: the 3x3 inertia about the COM is symmetric positive definite and satisfies the
    triangle inequalities, equivalent to a positive definite pseudo-inertia matrix.
    """
    m = float(inertia.mass)
    I = np.asarray(inertia.inertia)
    if not (math.isfinite(m) and m > 0):
        raise ConfigError(f"{name}: mass must be > 0 kg, got {m}")
    if not np.all(np.isfinite(I)):
        raise ConfigError(f"{name}: inertia must be finite, got {I.tolist()}")
    ev = np.linalg.eigvalsh(0.5 * (I + I.T))
    tol = 1e-12 * max(1.0, float(np.max(np.abs(ev))))
    if ev[0] <= 0 or ev[0] + ev[1] < ev[2] - tol:
        raise ConfigError(
            f"{name}: rotational inertia about the COM is not physically consistent "
            f"(principal moments {ev.tolist()} kg m^2 must be > 0 and satisfy the triangle "
            "inequality)"
        )


def child_link_name(model: pin.Model, j: int) -> str:
    """Name of the link (body frame) moved by joint ``j``; the joint's name if it has none."""
    for f in model.frames:
        if f.type == pin.FrameType.BODY and _frame_parent_joint(f) == j:
            return f.name
    return model.names[j]


def _missing_inertial_links(root: ET.Element) -> set[str]:
    """Names of the URDF links that have no <inertial> element."""
    return {link.get("name", "?") for link in root.findall("link") if link.find("inertial") is None}


def load_urdf(
    path: str | Path,
    package_dirs: Sequence[str | Path] = (),
    with_visuals: bool = True,
    lock_joints: Sequence[str] = (),
    name: str | None = None,
) -> RobotModel:
    """Load a fixed-base URDF into Pinocchio (gravity -z, 9.81 m/s^2) and validate it.

    Args:
        path: the URDF file.
        package_dirs: folders searched for ``package://`` meshes of the visual geometry.
        with_visuals: also build the visual geometry (for the viewer).
        lock_joints: joints fixed at their neutral position through Pinocchio's reduced model
            (``pin.buildReducedModel``), e.g. a gripper's fingers.
        name: robot name (default: the URDF's).

    Raises:
        RobotModelError: file missing, malformed XML, floating base, missing <inertial>,
            zero/negative/non-numeric mass, inconsistent inertia, unknown locked joint; the
            message names the file and the link or joint.
    """
    path = Path(path)
    if not path.is_file():
        raise RobotModelError(f"URDF file not found: {path}")
    root = _validate_urdf_xml(path)
    for jn in root.findall("joint"):
        if jn.get("type") in ("floating", "planar"):
            raise RobotModelError(
                f"URDF {path}: joint '{jn.get('name', '?')}' is of type '{jn.get('type')}' "
                "(a floating base); only fixed-base arms are supported"
            )
    try:
        model = pin.buildModelFromUrdf(str(path))
    except Exception as exc:  # Pinocchio raises one generic ValueError/RuntimeError
        raise RobotModelError(f"URDF {path} failed to load in Pinocchio: {exc}") from None
    dirs = tuple(str(d) for d in package_dirs)
    visual = None
    if with_visuals:
        try:
            visual = pin.buildGeomFromUrdf(
                model, str(path), pin.GeometryType.VISUAL, package_dirs=list(dirs)
            )
        except Exception:  # meshes unavailable: dynamics still work, the viewer will say so
            visual = None
    if lock_joints:
        ids = []
        for jname in lock_joints:
            if not model.existJointName(jname):
                raise RobotModelError(
                    f"URDF {path}: joint to lock '{jname}' is not in the model "
                    f"(joints: {list(model.names[1:])})"
                )
            ids.append(model.getJointId(jname))
        q_lock = pin.neutral(model)
        if visual is not None:
            model, visual = pin.buildReducedModel(model, visual, ids, q_lock)
        else:
            model = pin.buildReducedModel(model, ids, q_lock)
    missing = _missing_inertial_links(root)
    for j in range(1, model.njoints):
        link = child_link_name(model, j)
        if link in missing and not model.inertias[j].mass > 0:
            raise RobotModelError(
                f"URDF {path}: link '{link}' (moved by joint '{model.names[j]}') has no "
                "<inertial> element; every moving link needs an <inertial> with mass > 0 kg"
            )
    validate_model(model, f"URDF {path}")
    reductions = _transmission_reductions(root)
    gears = tuple(reductions.get(n) for n in model.names[1:])
    ee = model.frames[len(model.frames) - 1].name
    return RobotModel(
        name=name or model.name or path.stem,
        model=model,
        visual_model=visual,
        urdf_path=path,
        package_dirs=dirs,
        gear_ratios=gears,
        end_effector_frame=ee,
    )
