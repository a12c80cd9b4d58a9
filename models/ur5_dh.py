"""UR5 (CB-series) kinematic and inertial model from Universal Robots' published parameters.

This module is the single source of truth for the simulated UR5 arm:

* ``UR5_DH_TABLE`` holds the published Denavit-Hartenberg (DH) parameters (standard convention),
  link masses, centres of mass and joint limits.
* ``DhForwardKinematics(q)`` evaluates the DH chain directly (no Drake), giving the pose of DH
  frame 6 in the DH base frame ``base``. It is the reference the URDF is tested against.
* ``models/ur5_urdf.py`` writes the URDF text (``models/ur5/ur5.urdf``) from the table, so that
  the committed URDF is reproducible from the published numbers. Regenerate it with::

      python -m models.ur5_urdf

Frame and joint names follow the ROS 2 layout of ROS-Industrial ``ur_description`` (without a
calibration file): ``base_link`` -> ``base_link_inertia`` (rotated by pi about z, and equal to the
DH base frame) -> ``shoulder_link`` -> ``upper_arm_link`` -> ``forearm_link`` -> ``wrist_1_link``
-> ``wrist_2_link`` -> ``wrist_3_link`` -> ``flange`` -> ``tool0``, plus the fixed frame ``base``
(= ``base_link`` rotated by pi about z, the DH base frame). Every revolute joint turns about the z
axis of its child link. With this layout the URDF link frame ``i`` and the DH frame ``i`` are
related by ``X_{link_i, DH_i} = Tx(a_i) Rx(alpha_i)``, so the joint origin of joint ``i`` in its
parent link ``i - 1`` is ``Tx(a_{i-1}) Rx(alpha_{i-1}) Tz(d_i)``, and ``tool0`` coincides with DH
frame 6. Zero joint angles are those of the real robot (the published DH table has no joint
offsets): at q = 0 the arm is stretched out horizontally along +x of ``base_link``.

The inertia tensors are not published. Each link's rotational inertia is approximated by that of
a solid cylinder of the link's rough size (see ``models/ur5_urdf.py``), about the
published centre of mass and aligned with the link frame axes.

Published figures: Universal Robots, "DH parameters for calculations of kinematics and dynamics"
(UR5 CB-series); joint limits and maximum joint torques from the UR5 technical specifications.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

# --- Published parameters ------------------------------------------------------------------------


@dataclass(frozen=True)
class DhJointParameters:
    """One row of the published UR5 table: DH parameters, link inertial data and joint limits.

    Attributes:
        joint_name: URDF name of the revolute joint (ROS-Industrial ``ur_description`` naming).
        link_name: URDF name of the joint's child link, which the joint moves.
        d: DH offset along the previous z axis [m].
        a: DH length along the new x axis [m].
        alpha: DH twist about the new x axis [rad].
        link_mass: Mass of the link moved by the joint [kg].
        com_in_dh_frame: Centre of mass of the link, p_DHi_Com, expressed in DH frame i [m].
        position_limit: Symmetric joint range, the joint may move within +-position_limit [rad].
        velocity_limit: Maximum joint speed [rad/s].
        effort_limit: Maximum joint torque [N m].
    """

    joint_name: str
    link_name: str
    d: float
    a: float
    alpha: float
    link_mass: float
    com_in_dh_frame: tuple[float, float, float]
    position_limit: float
    velocity_limit: float
    effort_limit: float


# Joint speed limit of every UR5 joint [rad/s] (180 deg/s).
UR5_JOINT_VELOCITY_LIMIT = 3.15
# Maximum torque of the "size 3" joints (base, shoulder, elbow) and the "size 1" wrist joints.
UR5_LARGE_JOINT_EFFORT_LIMIT = 150.0
UR5_WRIST_JOINT_EFFORT_LIMIT = 28.0

UR5_DH_TABLE: tuple[DhJointParameters, ...] = (
    DhJointParameters(
        joint_name="shoulder_pan_joint",
        link_name="shoulder_link",
        d=0.089159,
        a=0.0,
        alpha=math.pi / 2,
        link_mass=3.7,
        com_in_dh_frame=(0.0, -0.02561, 0.00193),
        position_limit=2 * math.pi,
        velocity_limit=UR5_JOINT_VELOCITY_LIMIT,
        effort_limit=UR5_LARGE_JOINT_EFFORT_LIMIT,
    ),
    DhJointParameters(
        joint_name="shoulder_lift_joint",
        link_name="upper_arm_link",
        d=0.0,
        a=-0.425,
        alpha=0.0,
        link_mass=8.393,
        com_in_dh_frame=(0.2125, 0.0, 0.11336),
        position_limit=2 * math.pi,
        velocity_limit=UR5_JOINT_VELOCITY_LIMIT,
        effort_limit=UR5_LARGE_JOINT_EFFORT_LIMIT,
    ),
    DhJointParameters(
        joint_name="elbow_joint",
        link_name="forearm_link",
        d=0.0,
        a=-0.39225,
        alpha=0.0,
        link_mass=2.33,
        com_in_dh_frame=(0.15, 0.0, 0.0265),
        position_limit=math.pi,
        velocity_limit=UR5_JOINT_VELOCITY_LIMIT,
        effort_limit=UR5_LARGE_JOINT_EFFORT_LIMIT,
    ),
    DhJointParameters(
        joint_name="wrist_1_joint",
        link_name="wrist_1_link",
        d=0.10915,
        a=0.0,
        alpha=math.pi / 2,
        link_mass=1.219,
        com_in_dh_frame=(0.0, -0.0018, 0.01634),
        position_limit=2 * math.pi,
        velocity_limit=UR5_JOINT_VELOCITY_LIMIT,
        effort_limit=UR5_WRIST_JOINT_EFFORT_LIMIT,
    ),
    DhJointParameters(
        joint_name="wrist_2_joint",
        link_name="wrist_2_link",
        d=0.09465,
        a=0.0,
        alpha=-math.pi / 2,
        link_mass=1.219,
        com_in_dh_frame=(0.0, 0.0018, 0.01634),
        position_limit=2 * math.pi,
        velocity_limit=UR5_JOINT_VELOCITY_LIMIT,
        effort_limit=UR5_WRIST_JOINT_EFFORT_LIMIT,
    ),
    DhJointParameters(
        joint_name="wrist_3_joint",
        link_name="wrist_3_link",
        d=0.0823,
        a=0.0,
        alpha=0.0,
        link_mass=0.1879,
        com_in_dh_frame=(0.0, 0.0, -0.001159),
        position_limit=2 * math.pi,
        velocity_limit=UR5_JOINT_VELOCITY_LIMIT,
        effort_limit=UR5_WRIST_JOINT_EFFORT_LIMIT,
    ),
)

UR5_NUM_JOINTS = len(UR5_DH_TABLE)
UR5_JOINT_NAMES: tuple[str, ...] = tuple(row.joint_name for row in UR5_DH_TABLE)
UR5_BASE_MASS = 4.0  # [kg], carried by base_link_inertia.

UR5_ROBOT_NAME = "ur5"
# Names of the fixed frames (massless links) of the ROS 2 ur_description layout.
BASE_LINK_NAME = "base_link"
BASE_LINK_INERTIA_NAME = "base_link_inertia"
DH_BASE_FRAME_NAME = "base"
FLANGE_FRAME_NAME = "flange"
TOOL_FRAME_NAME = "tool0"
ARM_COLLISION_FILTER_GROUP_NAME = "ur5_arm"

# Offsets of the upper arm and forearm tubes along the shoulder/elbow axes [m]. They are not part
# of the DH table (only their combination d4 = 0.13585 - 0.1197 + 0.093 is); values from the UR5
# drawings. They only place the primitive geometry.
UR5_UPPER_ARM_TUBE_OFFSET = 0.13585
UR5_FOREARM_TUBE_OFFSET = UR5_UPPER_ARM_TUBE_OFFSET - 0.1197


# --- DH forward kinematics -----------------------------------------------------------------------


def _RotationAboutX(angle: float) -> npt.NDArray[np.float64]:
    """Returns the 3x3 rotation matrix of a rotation by ``angle`` [rad] about x."""
    cosine, sine = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, cosine, -sine], [0.0, sine, cosine]])


def _RotationAboutZ(angle: float) -> npt.NDArray[np.float64]:
    """Returns the 3x3 rotation matrix of a rotation by ``angle`` [rad] about z."""
    cosine, sine = math.cos(angle), math.sin(angle)
    return np.array([[cosine, -sine, 0.0], [sine, cosine, 0.0], [0.0, 0.0, 1.0]])


def DhLinkTransform(theta: float, d: float, a: float, alpha: float) -> npt.NDArray[np.float64]:
    """Returns the standard DH link transform Rz(theta) Tz(d) Tx(a) Rx(alpha) as a 4x4 array.

    Args:
        theta: Joint angle about the previous z axis [rad].
        d: Offset along the previous z axis [m].
        a: Length along the new x axis [m].
        alpha: Twist about the new x axis [rad].

    Returns:
        X_{DH_{i-1}, DH_i}, the pose of DH frame i in DH frame i - 1.
    """
    X_PreviousCurrent = np.eye(4)
    X_PreviousCurrent[:3, :3] = _RotationAboutZ(theta) @ _RotationAboutX(alpha)
    X_PreviousCurrent[:3, 3] = [a * math.cos(theta), a * math.sin(theta), d]
    return X_PreviousCurrent


def DhForwardKinematics(q: Sequence[float] | npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Evaluates the UR5 DH chain.

    Args:
        q: The six joint angles [rad], shoulder_pan_joint first.

    Returns:
        X_B6, the pose of DH frame 6 (= URDF frame ``tool0``) in the DH base frame ``base``, as a
        4x4 homogeneous transform.

    Raises:
        ValueError: If ``q`` does not hold exactly six angles.
    """
    joint_angles = np.asarray(q, dtype=float).reshape(-1)
    if joint_angles.shape != (UR5_NUM_JOINTS,):
        raise ValueError(f"Expected {UR5_NUM_JOINTS} joint angles, got shape {np.shape(q)}.")
    X_B6 = np.eye(4)
    for theta, row in zip(joint_angles, UR5_DH_TABLE, strict=True):
        X_B6 = X_B6 @ DhLinkTransform(float(theta), row.d, row.a, row.alpha)
    return X_B6


def ComOfLinkInLinkFrame(row: DhJointParameters) -> npt.NDArray[np.float64]:
    """Returns the published centre of mass moved from DH frame i into URDF link frame i.

    With the ROS 2 ``ur_description`` layout, X_{link_i, DH_i} = Tx(a_i) Rx(alpha_i).
    """
    return np.array([row.a, 0.0, 0.0]) + _RotationAboutX(row.alpha) @ np.array(row.com_in_dh_frame)
