"""One- and two-link URDF arms built in the tests, and test motors, for the mechanics tests."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from notc_pin.models import DCMotor, MotorBank

LINK = """
  <link name="link{k}">
    <inertial>
      <origin xyz="{c} 0 0"/>
      <mass value="{m}"/>
      <inertia ixx="1e-3" ixy="0" ixz="0" iyy="{i}" iyz="0" izz="{i}"/>
    </inertial>
  </link>
  <joint name="joint{k}" type="revolute">
    <parent link="{parent}"/>
    <child link="link{k}"/>
    <origin xyz="{x} 0 0"/>
    <axis xyz="{axis}"/>
    <limit lower="-10" upper="10" effort="100" velocity="100"/>
  </joint>
"""

# per link: mass [kg], centre of mass on x [m], inertia about the centre [kg m^2], length [m]
LINKS = ((1.5, 0.2, 0.01, 0.4), (0.8, 0.15, 0.005, 0.3))


def link_inertia(k: int = 0) -> float:
    """Inertia of link k about its joint axis [kg m^2]: I_c + m c^2 (parallel axis)."""
    m, c, i, _ = LINKS[k]
    return i + m * c * c


def arm(n_links: int, vertical_plane: bool) -> pin.Model:
    """A planar arm of ``n_links`` revolute joints: about y (gravity acts, vertical plane) or about
    z (horizontal plane: gravity along -z does no work)."""
    axis = "0 1 0" if vertical_plane else "0 0 1"
    body = ['<robot name="arm"><link name="base"/>']
    x = 0.0
    for k in range(n_links):
        m, c, i, length = LINKS[k]
        parent = "base" if k == 0 else f"link{k - 1}"
        body.append(LINK.format(k=k, c=c, m=m, i=i, parent=parent, x=x, axis=axis))
        x = length
    body.append("</robot>")
    return pin.buildModelFromXML("".join(body))


def motors(n_joints: int, *, B_m: float = 1e-4, coupled: bool = True, L: float = 0.05) -> MotorBank:
    """Test motors (gear 50, J_m 2e-5 kg m^2, so n^2 J_m = 0.05 kg m^2 joint side). Uncoupled:
    K_m = K_b = 1e-12 (the motor neither drives nor damps: a free two-mass system)."""
    K = 0.05 if coupled else 1e-12
    return MotorBank(
        [DCMotor(R=2.0, L=L, K_b=K, K_m=K, J_m=2e-5, B_m=B_m, n=50.0) for _ in range(n_joints)]
    )


def one_joint(inertia: float) -> pin.Model:
    """One revolute joint about z, no gravity: the joint is exactly I q'' = tau, with I =
    ``inertia`` [kg m^2] for the link about its axis."""
    model = pin.Model()
    j = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "j")
    model.appendBodyToJoint(
        j, pin.Inertia(2.0, np.zeros(3), np.diag([1.0, 1.0, inertia])), pin.SE3.Identity()
    )
    model.gravity.linear[:] = 0.0
    return model
