"""Robot models: load a URDF into Pinocchio, and build a *true* model by perturbing a nominal one.

The controller's model is the URDF as written (what the designer believes); the true model is a
copy changed by a :class:`Perturbation` (per-link mass, length, COM and inertia changes). Both are
plain ``pinocchio.Model`` objects; model and data are kept apart as in Pinocchio.
"""

from __future__ import annotations

import importlib.resources
import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np
import pinocchio as pin

from notc_pin.errors import ConfigError, RobotModelError, check_positive, check_vector

PAPER_URDF = Path(str(importlib.resources.files("notc_pin.models") / "data" / "planar_2dof.urdf"))
"""The paper's arm as the controller believes it, shipped inside the package (package data)."""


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
        link = _child_link_name(model, j)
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


def _child_link_name(model: pin.Model, j: int) -> str:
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
        link = _child_link_name(model, j)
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


@dataclass(frozen=True)
class ERDRobot:
    """A fixed-base arm shipped by example-robot-data.

    Attributes:
        urdf: path of the URDF below the package's ``robots`` folder.
        lock_joints: joints fixed through Pinocchio's reduced model (e.g. gripper fingers).
        end_effector: frame treated as the end effector (where payloads go by default).
        description: one line.
    """

    urdf: str
    end_effector: str
    lock_joints: tuple[str, ...] = ()
    description: str = ""


ERD_ROBOTS: dict[str, ERDRobot] = {
    "ur3": ERDRobot("ur_description/urdf/ur3_robot.urdf", "tool0", (), "UR3, 6 revolute"),
    "ur5": ERDRobot("ur_description/urdf/ur5_robot.urdf", "tool0", (), "UR5, 6 revolute"),
    "ur10": ERDRobot("ur_description/urdf/ur10_robot.urdf", "tool0", (), "UR10, 6 revolute"),
    "panda": ERDRobot(
        "panda_description/urdf/panda.urdf",
        "panda_hand",
        ("panda_finger_joint1", "panda_finger_joint2"),
        "Franka Panda, 7 revolute (finger joints locked)",
    ),
    "double_pendulum": ERDRobot(
        "double_pendulum_description/urdf/double_pendulum.urdf", "link2", (), "2 revolute"
    ),
    "double_pendulum_simple": ERDRobot(
        "double_pendulum_description/urdf/double_pendulum_simple.urdf", "link2", (), "2 revolute"
    ),
    "double_pendulum_continuous": ERDRobot(
        "double_pendulum_description/urdf/double_pendulum_continuous.urdf",
        "link2",
        (),
        "2 continuous joints (nq = 4, nv = 2)",
    ),
    "kinova": ERDRobot(
        "kinova_description/robots/kinova.urdf",
        "j2s6s200_end_effector",
        (),
        "Kinova Jaco2 6-DOF, 3 continuous joints (nq = 9, nv = 6)",
    ),
    "xarm7": ERDRobot("xarm_description/urdf/xarm7.urdf", "link7", (), "xArm7, 7 revolute"),
    "z1": ERDRobot("z1_description/urdf/z1.urdf", "link06", ("jointGripper",), "Unitree Z1"),
    "so101": ERDRobot("so_arm_description/urdf/so101.urdf", "gripper_link", ("gripper",), "SO-101"),
    "talos_left_arm": ERDRobot(
        "talos_data/robots/talos_left_arm.urdf",
        "arm_left_7_link",
        ("gripper_left_joint",),
        "TALOS left arm, 7 revolute (gripper locked)",
    ),
    "asr_twodof": ERDRobot("asr_twodof_description/urdf/TwoDofs.urdf", "link2", (), "planar 2R"),
    "finger_edu": ERDRobot(
        "finger_edu_description/robots/finger_edu.urdf", "finger_tip_link", (), "3 revolute"
    ),
}


def erd_share_dir() -> Path:
    """The ``share`` folder of the installed example-robot-data distribution (holds
    ``example-robot-data/robots/...``), found through ``importlib.metadata`` (DESIGN.md s.5)."""
    import importlib.metadata as md

    try:
        dist = md.distribution("example-robot-data")
    except md.PackageNotFoundError:
        raise RobotModelError(
            "example-robot-data is not installed (pip install example-robot-data)"
        ) from None
    for f in dist.files or ():
        parts = Path(str(f)).parts
        for k in range(len(parts) - 2):
            if parts[k] == "share" and parts[k + 1] == "example-robot-data":
                return Path(dist.locate_file(Path(*parts[: k + 1])))
    raise RobotModelError(
        f"example-robot-data {dist.version} is installed but ships no share/example-robot-data"
    )


def erd_robot_names() -> tuple[str, ...]:
    """Names accepted by :func:`load_robot` whose URDF the installed package ships."""
    base = erd_share_dir() / "example-robot-data" / "robots"
    return tuple(sorted(n for n, r in ERD_ROBOTS.items() if (base / r.urdf).is_file()))


def load_robot(name_or_path: str | Path, with_visuals: bool = True) -> RobotModel:
    """A robot by example-robot-data name (see :data:`ERD_ROBOTS`) or by URDF path.

    Names are looked up in the installed example-robot-data (never a hard-coded path); its
    ``share`` folder is passed as ``package_dirs`` so the visual meshes resolve.
    """
    key = str(name_or_path)
    if key in ERD_ROBOTS:
        spec = ERD_ROBOTS[key]
        share = erd_share_dir()
        path = share / "example-robot-data" / "robots" / spec.urdf
        if not path.is_file():
            raise RobotModelError(
                f"robot '{key}': the installed example-robot-data does not ship {spec.urdf}"
            )
        robot = load_urdf(path, (share,), with_visuals, spec.lock_joints, name=key)
        if robot.model.existFrame(spec.end_effector):
            robot = replace(robot, end_effector_frame=spec.end_effector)
        return robot
    path = Path(key)
    if path.suffix.lower() == ".urdf" or path.exists():
        dirs = [path.resolve().parent, *path.resolve().parents[:3]]
        return load_urdf(path, dirs, with_visuals)
    known = ", ".join(sorted(ERD_ROBOTS))
    raise RobotModelError(
        f"robot '{key}' is neither a URDF file nor an example-robot-data name; known names: "
        f"{known} (iiwa is not shipped by example-robot-data 6.0.0)"
    )


def paper_arm(with_visuals: bool = True) -> RobotModel:
    """The paper's planar 2-link arm as the controller believes it (Table I inaccurate values)."""
    return load_urdf(PAPER_URDF, with_visuals=with_visuals)


@dataclass(frozen=True)
class LinkPerturbation:
    """How one link of the true robot differs from the nominal model.

    Attributes:
        mass_scale: true mass / nominal mass [-] (> 0).
        length_scale: scale [-] (> 0) of the link's geometry: placements of the joints and frames
            it carries, its COM position, and (with the mass) its inertia, as for a body scaled
            uniformly at its new mass: I_true = mass_scale * length_scale^2 * I_nominal.
        com_offset: added to the (scaled) COM position [m], in the link's joint frame.
        inertia_scale: extra factor on the rotational inertia about the COM [-] (> 0).
    """

    mass_scale: float = 1.0
    length_scale: float = 1.0
    com_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia_scale: float = 1.0

    def __post_init__(self) -> None:
        for name in ("mass_scale", "length_scale", "inertia_scale"):
            object.__setattr__(
                self, name, check_positive(f"LinkPerturbation.{name}", getattr(self, name))
            )
        object.__setattr__(
            self, "com_offset", check_vector("LinkPerturbation.com_offset", self.com_offset, 3)
        )


@dataclass(frozen=True)
class Perturbation:
    """Changes that turn the nominal (controller) model into the true model; any URDF accepts it.

    Attributes:
        links: link name -> LinkPerturbation, stored as a sorted tuple of pairs.
        default: applied to every moving link not named in ``links`` (None: leave them).
        payload: a rigid payload on the true arm from the start (mass, COM, inertia on a frame),
            or None. (A payload attaching mid-run is a scenario's ``PayloadEvent``.)
    """

    links: tuple[tuple[str, LinkPerturbation], ...] = field(default_factory=tuple)
    default: LinkPerturbation | None = None
    payload: Payload | None = None

    def __init__(
        self,
        links: Mapping[str, LinkPerturbation] | Sequence = (),
        default: LinkPerturbation | None = None,
        payload: Payload | None = None,
    ) -> None:
        items = dict(links).items() if isinstance(links, Mapping) else dict(links).items()
        for name, lp in items:
            if not isinstance(lp, LinkPerturbation):
                raise ConfigError(
                    f"Perturbation link '{name}' must be a LinkPerturbation, got {type(lp).__name__}"
                )
        if default is not None and not isinstance(default, LinkPerturbation):
            raise ConfigError(
                f"Perturbation.default must be a LinkPerturbation, got {type(default).__name__}"
            )
        if payload is not None and not isinstance(payload, Payload):
            raise ConfigError(f"Perturbation.payload must be a Payload, got {payload!r}")
        object.__setattr__(self, "links", tuple(sorted(items)))
        object.__setattr__(self, "default", default)
        object.__setattr__(self, "payload", payload)

    def as_dict(self) -> dict[str, LinkPerturbation]:
        return dict(self.links)

    def to_dict(self) -> dict:
        """JSON/TOML-friendly form: link name -> field -> value; plus "default" and "payload"
        tables when set (no link may be called "default" or "payload")."""
        out: dict = {
            name: asdict(lp) | {"com_offset": list(lp.com_offset)} for name, lp in self.links
        }
        if self.default is not None:
            out["default"] = asdict(self.default) | {"com_offset": list(self.default.com_offset)}
        if self.payload is not None:
            out["payload"] = self.payload.to_dict()
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Mapping]) -> Perturbation:
        """Inverse of :meth:`to_dict`; unknown fields raise ConfigError naming them.

        ``{"link_name": {"mass_scale": 1.2, ...}, "default": {...}, "payload": {"frame": ...,
        "mass": 1.0, "com": [...], "inertia": [...]}}``.
        """
        if not isinstance(data, Mapping):
            raise ConfigError(f"perturbation must be a table of links, got {type(data).__name__}")
        allowed = {f.name for f in fields(LinkPerturbation)}
        links = {}
        default = payload = None
        for name, spec in data.items():
            if not isinstance(spec, Mapping):
                raise ConfigError(f"perturbation of link '{name}' must be a table, got {spec!r}")
            if name == "payload":
                payload = Payload.from_dict(spec)
                continue
            unknown = set(spec) - allowed
            if unknown:
                raise ConfigError(
                    f"perturbation of link '{name}' has unknown fields {sorted(unknown)}; "
                    f"allowed: {sorted(allowed)}"
                )
            try:
                lp = LinkPerturbation(**spec)
            except ConfigError as exc:
                raise ConfigError(f"perturbation of link '{name}': {exc}") from None
            if name == "default":
                default = lp
            else:
                links[name] = lp
        return cls(links, default, payload)


def _range(name: str, value) -> tuple[float, float]:
    lo, hi = check_vector(name, value, 2)
    if lo > hi:
        raise ConfigError(f"{name} = {value!r} must be (low, high) with low <= high")
    return lo, hi


@dataclass(frozen=True)
class PerturbationDistribution:
    """A seeded random draw of a :class:`Perturbation` (for sweeps): independently per moving
    link, factors uniform in the given (low, high) ranges and a COM offset uniform in
    +-com_offset [m] per axis.

    Attributes:
        mass_scale, inertia_scale, length_scale: (low, high) ranges [-], low > 0.
        com_offset: half-width of the uniform COM offset per axis [m] (>= 0).
        links: link names to perturb; empty: every moving link.
    """

    mass_scale: tuple[float, float] = (0.8, 1.2)
    inertia_scale: tuple[float, float] = (1.0, 1.0)
    length_scale: tuple[float, float] = (1.0, 1.0)
    com_offset: float = 0.0
    links: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name in ("mass_scale", "inertia_scale", "length_scale"):
            lo, hi = _range(f"PerturbationDistribution.{name}", getattr(self, name))
            if lo <= 0:
                raise ConfigError(f"PerturbationDistribution.{name} low must be > 0, got {lo}")
            object.__setattr__(self, name, (lo, hi))
        c = float(self.com_offset)
        if not (math.isfinite(c) and c >= 0):
            raise ConfigError(
                f"PerturbationDistribution.com_offset must be >= 0 m, got {self.com_offset!r}"
            )
        object.__setattr__(self, "com_offset", c)
        object.__setattr__(self, "links", tuple(self.links))

    def sample(self, model: pin.Model, seed: int) -> Perturbation:
        """One draw from ``np.random.default_rng(seed)``; validated by applying it to ``model``."""
        if not isinstance(seed, int | np.integer):
            raise ConfigError(
                f"PerturbationDistribution.sample seed must be an integer, got {seed!r}"
            )
        rng = np.random.default_rng(int(seed))
        names = self.links or tuple(moving_links(model))
        out = {}
        for name in names:
            out[name] = LinkPerturbation(
                mass_scale=float(rng.uniform(*self.mass_scale)),
                length_scale=float(rng.uniform(*self.length_scale)),
                com_offset=tuple(float(x) for x in rng.uniform(-1, 1, 3) * self.com_offset),
                inertia_scale=float(rng.uniform(*self.inertia_scale)),
            )
        pert = Perturbation(out)
        apply_perturbation(model, pert)  # validates: link names, masses, inertias
        return pert


def moving_links(model: pin.Model) -> list[str]:
    """The link (body frame) moved by each joint, in joint order."""
    return [_child_link_name(model, j) for j in range(1, model.njoints)]


def _link_joint(model: pin.Model, link: str) -> int:
    """Index of the joint that moves ``link`` as its body; errors name the link."""
    if not model.existFrame(link):
        known = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
        raise ConfigError(f"perturbation names link '{link}', which is not in the model {known}")
    frame = model.frames[model.getFrameId(link)]
    j = _frame_parent_joint(frame)
    if frame.type != pin.FrameType.BODY or j == 0:
        raise ConfigError(f"perturbation link '{link}' is not a link moved by a joint")
    if not frame.placement.isIdentity():
        raise ConfigError(
            f"perturbation link '{link}' is fixed to another link (merged into joint "
            f"'{model.names[j]}'); perturb the moving link '{_child_link_name(model, j)}' instead"
        )
    return j


def apply_perturbation(model: pin.Model, perturbation: Perturbation) -> pin.Model:
    """A perturbed copy of ``model``: the true robot (DESIGN.md section 1, 'accurate' values)."""
    true = pin.Model(model)
    todo = [(link, _link_joint(true, link), lp) for link, lp in perturbation.links]
    if perturbation.default is not None:
        named = {j for _, j, _ in todo}
        for j in range(1, true.njoints):
            if j not in named:
                todo.append((_child_link_name(true, j), j, perturbation.default))
    for link, j, lp in todo:
        s = lp.length_scale
        inertia = true.inertias[j]
        mass = inertia.mass * lp.mass_scale
        com = np.asarray(inertia.lever) * s + np.asarray(lp.com_offset)
        rot = np.asarray(inertia.inertia) * (lp.mass_scale * s * s * lp.inertia_scale)
        true.inertias[j] = pin.Inertia(mass, com, rot)
        check_inertia(f"perturbed link '{link}'", true.inertias[j])
        if s != 1.0:
            for jj in range(1, true.njoints):
                if true.parents[jj] == j:
                    M = true.jointPlacements[jj]
                    true.jointPlacements[jj] = pin.SE3(M.rotation, M.translation * s)
            for f in true.frames:
                if _frame_parent_joint(f) == j and not f.placement.isIdentity():
                    f.placement = pin.SE3(f.placement.rotation, f.placement.translation * s)
    # frames are copies when read from the list: write them back through the vector
    for fid, f in enumerate(true.frames):
        true.frames[fid] = f
    if perturbation.payload is not None:
        true = attach_payload(true, perturbation.payload)
    return true


# Table I link values (inaccurate = URDF, accurate = true plant).
PAPER_LINKS_NOMINAL = {"link1": (0.25, 1.95), "link2": (0.15, 0.93)}  # (length m, mass kg)
PAPER_LINKS_TRUE = {"link1": (0.35, 2.3), "link2": (0.30, 1.2)}


def paper_perturbation() -> Perturbation:
    """The structured uncertainty of the paper: inaccurate -> accurate arm (Table I)."""
    links = {}
    for name, (a_nom, m_nom) in PAPER_LINKS_NOMINAL.items():
        a, m = PAPER_LINKS_TRUE[name]
        links[name] = LinkPerturbation(mass_scale=m / m_nom, length_scale=a / a_nom)
    return Perturbation(links)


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


def link_axis(model: pin.Model, joint: int) -> np.ndarray | None:
    """Unit vector along the link moved by ``joint``, in that joint's frame, or None.

    The link points from its joint's origin to its farthest child joint; a link without child
    joints (the last one) points to the farthest frame fixed to it (a tool, a sub-link). None
    when there is no such point at a distance (> 1e-9 m).
    """
    points = [
        np.asarray(model.jointPlacements[jj].translation)
        for jj in range(1, model.njoints)
        if model.parents[jj] == joint
    ]
    if not points:
        points = [
            np.asarray(f.placement.translation)
            for f in model.frames
            if _frame_parent_joint(f) == joint and f.type != pin.FrameType.JOINT
        ]
    if not points:
        return None
    far = max(points, key=lambda p: float(np.linalg.norm(p)))
    n = float(np.linalg.norm(far))
    return far / n if n > 1e-9 else None


def _stretched_shape(geom, f: np.ndarray):
    """A new Coal primitive stretched by the per-axis factors ``f`` [-], or None if not one."""
    import coal

    radial = math.sqrt(f[0] * f[1]) if abs(f[0] - f[1]) < 1e-9 else 1.0
    if isinstance(geom, coal.Capsule):
        return coal.Capsule(geom.radius * radial, 2.0 * geom.halfLength * f[2])
    if isinstance(geom, coal.Cylinder):
        return coal.Cylinder(geom.radius * radial, 2.0 * geom.halfLength * f[2])
    if isinstance(geom, coal.Cone):
        return coal.Cone(geom.radius * radial, 2.0 * geom.halfLength * f[2])
    if isinstance(geom, coal.Box):
        return coal.Box(2.0 * np.asarray(geom.halfSide) * f)
    if isinstance(geom, coal.Ellipsoid):
        return coal.Ellipsoid(*(np.asarray(geom.radii) * f))
    if isinstance(geom, coal.Sphere):
        if np.ptp(f) < 1e-9:
            return coal.Sphere(geom.radius * f[0])
        return coal.Ellipsoid(*(geom.radius * f))
    return None


def perturb_visual_model(
    visual_model: pin.GeometryModel, nominal_model: pin.Model, perturbation: Perturbation
) -> pin.GeometryModel:
    """The visual geometry of the true robot: a deep copy of ``visual_model`` changed like the links.

    For every perturbed link with ``length_scale`` s != 1, and every geometry moved by that link's
    joint (``parentJoint``):

    - its placement translation [m] in the joint frame is multiplied by s, as
      :func:`apply_perturbation` does for the child joints and frames the link carries, so the
      shapes stay where the true link's parts are;
    - a geometry of the link itself (``parentFrame`` is the link's body frame; parts fixed to the
      link through a fixed joint, such as a tool, are only moved) is also stretched by s along the
      link's axis (:func:`link_axis`), other directions unchanged. In the geometry's own frame,
      with e the link axis expressed there, the per-axis factors are f_i = 1 + (s - 1) e_i^2:
      exact when the link axis is along one of the geometry's axes (as for the URDF cylinders of
      the paper arm, whose length 0.25 m / 0.15 m becomes 0.35 m / 0.30 m), the diagonal of the
      stretch otherwise. A link without an axis is scaled by s in all directions.
      Meshes get ``meshScale`` multiplied by f. Primitives are replaced by a new shape: boxes and
      ellipsoids scale their sides/radii by f; cylinders, capsules and cones scale their length by
      f_z and keep their radius unless the stretch is the same in x and y; a sphere stretched
      unevenly becomes an ellipsoid.

    Masses and inertias do not appear here: see :func:`apply_perturbation` for the true dynamics.
    Raises ConfigError if the perturbation names a link that is not in ``nominal_model``.
    """
    out = visual_model.clone()
    for link, lp in perturbation.links:
        s = lp.length_scale
        j = _link_joint(nominal_model, link)
        if s == 1.0:
            continue
        body = nominal_model.getFrameId(link)
        axis = link_axis(nominal_model, j)
        for gid in range(out.ngeoms):
            g = out.geometryObjects[gid]
            if g.parentJoint != j:
                continue
            M = g.placement
            g.placement = pin.SE3(M.rotation, np.asarray(M.translation) * s)
            if g.parentFrame == body:
                if axis is None:
                    f = np.full(3, s)
                else:
                    e = np.asarray(M.rotation).T @ axis
                    f = 1.0 + (s - 1.0) * e * e
                shape = _stretched_shape(g.geometry, f)
                if shape is not None:
                    g.geometry = shape
                else:
                    g.meshScale = np.asarray(g.meshScale) * f
            out.geometryObjects[gid] = g
    return out
