"""The robot catalogue: the paper's arm (shipped inside the package) and the fixed-base arms of
example-robot-data, by name; any other URDF by path."""

from __future__ import annotations

import importlib.resources
from dataclasses import dataclass, replace
from pathlib import Path

from notc_pin.errors import RobotModelError
from notc_pin.models.urdf import RobotModel, load_urdf

PAPER_URDF = Path(str(importlib.resources.files("notc_pin.models") / "data" / "planar_2dof.urdf"))
"""The paper's arm as the controller believes it, shipped inside the package (package data)."""

PAPER_NAME = "paper"
"""Catalogue name of :data:`PAPER_URDF` (what a scenario records as its robot)."""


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
    ``example-robot-data/robots/...``), found through ``importlib.metadata``."""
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
    """A robot by catalogue name or by URDF path.

    Names: ``"paper"`` (:data:`PAPER_URDF`, the package's own copy, found wherever the package is
    installed), or an example-robot-data name (see :data:`ERD_ROBOTS`), looked up in the installed
    example-robot-data (never a hard-coded path) whose ``share`` folder is passed as
    ``package_dirs`` so the visual meshes resolve. A name wins over a file of the same name.
    """
    key = str(name_or_path)
    if key == PAPER_NAME:
        return paper_arm(with_visuals)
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
    known = ", ".join([PAPER_NAME, *sorted(ERD_ROBOTS)])
    raise RobotModelError(
        f"robot '{key}' is neither a URDF file nor a catalogue name; known names: "
        f"{known} (iiwa is not shipped by example-robot-data 6.0.0)"
    )


def paper_arm(with_visuals: bool = True) -> RobotModel:
    """The paper's planar 2-link arm as the controller believes it (Table I inaccurate values)."""
    return load_urdf(PAPER_URDF, with_visuals=with_visuals)
