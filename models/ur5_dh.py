"""UR5 (CB-series) kinematic and inertial model from Universal Robots' published parameters.

This module is the single source of truth for the simulated UR5 arm:

* ``UR5_DH_TABLE`` holds the published Denavit-Hartenberg (DH) parameters (standard convention),
  link masses, centres of mass and joint limits.
* ``DhForwardKinematics(q)`` evaluates the DH chain directly (no Drake), giving the pose of DH
  frame 6 in the DH base frame ``base``. It is the reference the URDF is tested against.
* ``WriteUr5Urdf()`` generates the URDF text (``models/ur5/ur5.urdf``) from the table, so that the
  committed URDF is reproducible from the published numbers. Regenerate it with::

      python -m models.ur5_dh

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
a solid cylinder of the link's rough size (see ``LinkGeometry.inertia_cylinder``), about the
published centre of mass and aligned with the link frame axes.

Published figures: Universal Robots, "DH parameters for calculations of kinematics and dynamics"
(UR5 CB-series); joint limits and maximum joint torques from the UR5 technical specifications.
"""

from __future__ import annotations

import argparse
import math
import xml.etree.ElementTree as ElementTree
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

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


# --- Geometry and inertia approximations ---------------------------------------------------------


@dataclass(frozen=True)
class Primitive:
    """A primitive shape attached to a link, used for visual and (optionally) collision geometry.

    Attributes:
        name: Geometry name (unique within its link).
        shape: One of "cylinder", "box" or "sphere".
        dimensions: Cylinder (radius, length), box (size_x, size_y, size_z) or sphere (radius,).
        xyz: Position of the shape centre in the link frame [m].
        rpy: Orientation of the shape in the link frame [rad]; cylinders lie along the shape's z.
        material: Name of a material declared in ``UR5_MATERIALS``.
        has_collision: Whether the shape is also emitted as collision geometry.
    """

    name: str
    shape: str
    dimensions: tuple[float, ...]
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    material: str = "ur_light_grey"
    has_collision: bool = True


@dataclass(frozen=True)
class InertiaCylinder:
    """Solid cylinder whose inertia about the link's centre of mass approximates the link's.

    Attributes:
        radius: Cylinder radius [m].
        length: Cylinder length [m].
        axis: Link-frame axis ("x", "y" or "z") the cylinder lies along.
    """

    radius: float
    length: float
    axis: str


@dataclass(frozen=True)
class LinkGeometry:
    """Geometry of one link: its primitives and the cylinder approximating its inertia."""

    primitives: tuple[Primitive, ...]
    inertia_cylinder: InertiaCylinder


# rgba colours of the CB-series arm: aluminium-grey housings and tubes, light-blue joint caps.
UR5_MATERIALS: dict[str, tuple[float, float, float, float]] = {
    "ur_light_grey": (0.78, 0.80, 0.82, 1.0),
    "ur_blue": (0.30, 0.62, 0.85, 1.0),
    "ur_dark_grey": (0.25, 0.25, 0.27, 1.0),
}

_LARGE_HOUSING_RADIUS = 0.06
_WRIST_HOUSING_RADIUS = 0.045
_UPPER_ARM_TUBE_RADIUS = 0.045
_FOREARM_TUBE_RADIUS = 0.035
_CAP_THICKNESS = 0.008
_ALONG_X = (0.0, math.pi / 2, 0.0)  # rpy turning a cylinder's z axis onto the link's x axis.


def _HousingWithCap(
    name: str, radius: float, z_low: float, z_high: float, cap_at_high_end: bool = True
) -> tuple[Primitive, Primitive]:
    """Returns a joint housing along the link z axis spanning [z_low, z_high] plus a blue cap."""
    housing = Primitive(
        name=f"{name}_housing",
        shape="cylinder",
        dimensions=(radius, z_high - z_low),
        xyz=(0.0, 0.0, 0.5 * (z_low + z_high)),
    )
    cap_centre = z_high + 0.5 * _CAP_THICKNESS if cap_at_high_end else z_low - 0.5 * _CAP_THICKNESS
    cap = Primitive(
        name=f"{name}_cap",
        shape="cylinder",
        dimensions=(radius, _CAP_THICKNESS),
        xyz=(0.0, 0.0, cap_centre),
        material="ur_blue",
        has_collision=False,
    )
    return housing, cap


def _BuildLinkGeometries() -> dict[str, LinkGeometry]:
    """Returns the primitive geometry of every link with a body, keyed by link name.

    Each shape is placed in its link frame (see the module docstring for the frame layout): at
    q = 0 the arm is horizontal, upper arm and forearm point along -x of their link frames and the
    shoulder/elbow/wrist 1 axes are the links' z axes.
    """
    d1, a2, a3, d4, d5 = (
        UR5_DH_TABLE[0].d,
        UR5_DH_TABLE[1].a,
        UR5_DH_TABLE[2].a,
        UR5_DH_TABLE[3].d,
        UR5_DH_TABLE[4].d,
    )
    base_height = 0.086
    flange_radius = 0.0315
    flange_thickness = 0.01
    return {
        BASE_LINK_INERTIA_NAME: LinkGeometry(
            primitives=(
                Primitive(
                    name="base_mount",
                    shape="cylinder",
                    dimensions=(0.075, base_height),
                    xyz=(0.0, 0.0, 0.5 * base_height),
                ),
            ),
            inertia_cylinder=InertiaCylinder(radius=0.075, length=base_height, axis="z"),
        ),
        # Frame at the shoulder-lift axis height d1, z along the shoulder-pan axis (up).
        "shoulder_link": LinkGeometry(
            primitives=_HousingWithCap(
                "shoulder_pan", _LARGE_HOUSING_RADIUS, base_height - d1, 0.06
            ),
            inertia_cylinder=InertiaCylinder(radius=0.06, length=0.15, axis="z"),
        ),
        # Frame on the shoulder-lift axis (z), the upper arm reaches the elbow along -x.
        "upper_arm_link": LinkGeometry(
            primitives=(
                *_HousingWithCap(
                    "shoulder_lift",
                    _LARGE_HOUSING_RADIUS,
                    0.055,
                    UR5_UPPER_ARM_TUBE_OFFSET + _LARGE_HOUSING_RADIUS,
                ),
                Primitive(
                    name="upper_arm_tube",
                    shape="cylinder",
                    dimensions=(_UPPER_ARM_TUBE_RADIUS, -a2),
                    xyz=(0.5 * a2, 0.0, UR5_UPPER_ARM_TUBE_OFFSET),
                    rpy=_ALONG_X,
                ),
            ),
            inertia_cylinder=InertiaCylinder(radius=0.06, length=-a2, axis="x"),
        ),
        # Frame on the elbow axis (z), the forearm reaches wrist 1 along -x.
        "forearm_link": LinkGeometry(
            primitives=(
                *_HousingWithCap(
                    "elbow",
                    _LARGE_HOUSING_RADIUS,
                    UR5_FOREARM_TUBE_OFFSET - 0.05,
                    UR5_UPPER_ARM_TUBE_OFFSET + _LARGE_HOUSING_RADIUS,
                ),
                Primitive(
                    name="forearm_tube",
                    shape="cylinder",
                    dimensions=(_FOREARM_TUBE_RADIUS, -a3),
                    xyz=(0.5 * a3, 0.0, UR5_FOREARM_TUBE_OFFSET),
                    rpy=_ALONG_X,
                ),
            ),
            inertia_cylinder=InertiaCylinder(radius=0.06, length=-a3, axis="x"),
        ),
        # Frame on the wrist-1 axis (z) where the wrist-2 axis (-y) crosses it; the forearm tube
        # enters at z = -(d4 - forearm offset).
        "wrist_1_link": LinkGeometry(
            primitives=_HousingWithCap(
                "wrist_1",
                _WRIST_HOUSING_RADIUS,
                UR5_FOREARM_TUBE_OFFSET - d4 - _FOREARM_TUBE_RADIUS,
                _WRIST_HOUSING_RADIUS,
                cap_at_high_end=False,
            ),
            inertia_cylinder=InertiaCylinder(radius=0.045, length=0.12, axis="z"),
        ),
        # Frame on the wrist-2 axis (z) where the wrist-3 axis (+y) crosses it; the wrist-1 axis
        # is at z = -d5.
        "wrist_2_link": LinkGeometry(
            primitives=_HousingWithCap(
                "wrist_2",
                _WRIST_HOUSING_RADIUS,
                -d5 + _WRIST_HOUSING_RADIUS - 0.005,
                _WRIST_HOUSING_RADIUS,
            ),
            inertia_cylinder=InertiaCylinder(radius=0.045, length=0.12, axis="z"),
        ),
        # Frame on the flange face, z out of the flange; the wrist-2 axis is at z = -d6.
        "wrist_3_link": LinkGeometry(
            primitives=(
                Primitive(
                    name="wrist_3_housing",
                    shape="cylinder",
                    dimensions=(_WRIST_HOUSING_RADIUS, 0.04),
                    xyz=(0.0, 0.0, -flange_thickness - 0.02),
                ),
                Primitive(
                    name="tool_flange",
                    shape="cylinder",
                    dimensions=(flange_radius, flange_thickness),
                    xyz=(0.0, 0.0, -0.5 * flange_thickness),
                    material="ur_dark_grey",
                ),
            ),
            inertia_cylinder=InertiaCylinder(radius=0.0375, length=0.0345, axis="z"),
        ),
    }


def CylinderInertiaAboutCom(mass: float, cylinder: InertiaCylinder) -> tuple[float, float, float]:
    """Returns (ixx, iyy, izz) of a solid cylinder about its centre, in the link frame [kg m^2]."""
    about_axis = 0.5 * mass * cylinder.radius**2
    about_diameter = mass * (3.0 * cylinder.radius**2 + cylinder.length**2) / 12.0
    return {
        "x": (about_axis, about_diameter, about_diameter),
        "y": (about_diameter, about_axis, about_diameter),
        "z": (about_diameter, about_diameter, about_axis),
    }[cylinder.axis]


# --- URDF writer ---------------------------------------------------------------------------------


def _FormatNumber(value: float) -> str:
    """Formats a number for the URDF: 15 significant digits, round-off noise snapped to 0."""
    if abs(value) < 1e-12:
        return "0"
    return f"{value:.15g}"


def _FormatVector(values: Sequence[float]) -> str:
    return " ".join(_FormatNumber(value) for value in values)


def _AddOrigin(
    parent: ElementTree.Element, xyz: Sequence[float], rpy: Sequence[float] = (0.0, 0.0, 0.0)
) -> None:
    ElementTree.SubElement(parent, "origin", xyz=_FormatVector(xyz), rpy=_FormatVector(rpy))


def _AddGeometry(parent: ElementTree.Element, primitive: Primitive) -> None:
    geometry = ElementTree.SubElement(parent, "geometry")
    if primitive.shape == "cylinder":
        radius, length = primitive.dimensions
        ElementTree.SubElement(
            geometry, "cylinder", radius=_FormatNumber(radius), length=_FormatNumber(length)
        )
    elif primitive.shape == "box":
        ElementTree.SubElement(geometry, "box", size=_FormatVector(primitive.dimensions))
    elif primitive.shape == "sphere":
        (radius,) = primitive.dimensions
        ElementTree.SubElement(geometry, "sphere", radius=_FormatNumber(radius))
    else:
        raise ValueError(f"Unknown primitive shape {primitive.shape!r}.")


def _AddLink(
    robot: ElementTree.Element,
    link_name: str,
    mass: float | None = None,
    p_LinkCom: Sequence[float] | None = None,
    geometry: LinkGeometry | None = None,
) -> None:
    """Adds a ``<link>``; without ``mass`` it is a massless frame with no geometry."""
    link = ElementTree.SubElement(robot, "link", name=link_name)
    if mass is None or p_LinkCom is None or geometry is None:
        return
    inertial = ElementTree.SubElement(link, "inertial")
    _AddOrigin(inertial, p_LinkCom)
    ElementTree.SubElement(inertial, "mass", value=_FormatNumber(mass))
    ixx, iyy, izz = CylinderInertiaAboutCom(mass, geometry.inertia_cylinder)
    ElementTree.SubElement(
        inertial,
        "inertia",
        ixx=_FormatNumber(ixx),
        ixy="0",
        ixz="0",
        iyy=_FormatNumber(iyy),
        iyz="0",
        izz=_FormatNumber(izz),
    )
    for primitive in geometry.primitives:
        visual = ElementTree.SubElement(link, "visual", name=primitive.name)
        _AddOrigin(visual, primitive.xyz, primitive.rpy)
        _AddGeometry(visual, primitive)
        ElementTree.SubElement(visual, "material", name=primitive.material)
    for primitive in geometry.primitives:
        if not primitive.has_collision:
            continue
        collision = ElementTree.SubElement(link, "collision", name=primitive.name)
        _AddOrigin(collision, primitive.xyz, primitive.rpy)
        _AddGeometry(collision, primitive)


def _AddFixedJoint(
    robot: ElementTree.Element, name: str, parent: str, child: str, rpy: Sequence[float]
) -> None:
    joint = ElementTree.SubElement(robot, "joint", name=name, type="fixed")
    ElementTree.SubElement(joint, "parent", link=parent)
    ElementTree.SubElement(joint, "child", link=child)
    _AddOrigin(joint, (0.0, 0.0, 0.0), rpy)


def _AddRevoluteJointAndTransmission(
    robot: ElementTree.Element,
    row: DhJointParameters,
    parent: str,
    xyz: Sequence[float],
    rpy: Sequence[float],
) -> None:
    joint = ElementTree.SubElement(robot, "joint", name=row.joint_name, type="revolute")
    ElementTree.SubElement(joint, "parent", link=parent)
    ElementTree.SubElement(joint, "child", link=row.link_name)
    _AddOrigin(joint, xyz, rpy)
    ElementTree.SubElement(joint, "axis", xyz="0 0 1")
    ElementTree.SubElement(
        joint,
        "limit",
        lower=_FormatNumber(-row.position_limit),
        upper=_FormatNumber(row.position_limit),
        effort=_FormatNumber(row.effort_limit),
        velocity=_FormatNumber(row.velocity_limit),
    )
    # Drake turns a SimpleTransmission into a JointActuator named after <actuator name>; we name
    # the actuator after its joint (as Drake's SDFormat parser does). Its effort limit is the
    # joint's <limit effort>.
    transmission = ElementTree.SubElement(
        robot, "transmission", name=row.joint_name.removesuffix("_joint") + "_transmission"
    )
    ElementTree.SubElement(transmission, "type").text = "transmission_interface/SimpleTransmission"
    transmission_joint = ElementTree.SubElement(transmission, "joint", name=row.joint_name)
    ElementTree.SubElement(
        transmission_joint, "hardwareInterface"
    ).text = "hardware_interface/EffortJointInterface"
    actuator = ElementTree.SubElement(transmission, "actuator", name=row.joint_name)
    ElementTree.SubElement(actuator, "mechanicalReduction").text = "1"


def WriteUr5Urdf() -> str:
    """Generates the UR5 URDF from ``UR5_DH_TABLE``.

    Returns:
        The URDF document text (ends with a newline), as committed in ``models/ur5/ur5.urdf``.
    """
    robot = ElementTree.Element(
        "robot", {"name": UR5_ROBOT_NAME, "xmlns:drake": "http://drake.mit.edu"}
    )
    robot.append(
        ElementTree.Comment(
            " Generated by `python -m models.ur5_dh` from the published UR5 DH table; do not edit"
            " by hand. Inertia tensors are solid-cylinder approximations about the published"
            " centres of mass. "
        )
    )
    for material_name, rgba in UR5_MATERIALS.items():
        material = ElementTree.SubElement(robot, "material", name=material_name)
        ElementTree.SubElement(material, "color", rgba=_FormatVector(rgba))

    link_geometries = _BuildLinkGeometries()

    # Base: base_link (massless, the mounting frame) carries base_link_inertia and `base`, both
    # turned by pi about z. base_link_inertia is the DH base frame, parent of shoulder_pan_joint.
    _AddLink(robot, BASE_LINK_NAME)
    _AddLink(
        robot,
        BASE_LINK_INERTIA_NAME,
        mass=UR5_BASE_MASS,
        p_LinkCom=(0.0, 0.0, 0.0),
        geometry=link_geometries[BASE_LINK_INERTIA_NAME],
    )
    _AddFixedJoint(
        robot,
        "base_link-base_link_inertia",
        BASE_LINK_NAME,
        BASE_LINK_INERTIA_NAME,
        rpy=(0.0, 0.0, math.pi),
    )

    # Arm: joint i's origin in link i - 1 is Tx(a_{i-1}) Rx(alpha_{i-1}) Tz(d_i).
    parent_link, previous_a, previous_alpha = BASE_LINK_INERTIA_NAME, 0.0, 0.0
    for row in UR5_DH_TABLE:
        _AddLink(
            robot,
            row.link_name,
            mass=row.link_mass,
            p_LinkCom=ComOfLinkInLinkFrame(row),
            geometry=link_geometries[row.link_name],
        )
        p_ParentJoint = (
            previous_a,
            -math.sin(previous_alpha) * row.d,
            math.cos(previous_alpha) * row.d,
        )
        _AddRevoluteJointAndTransmission(
            robot, row, parent_link, xyz=p_ParentJoint, rpy=(previous_alpha, 0.0, 0.0)
        )
        parent_link, previous_a, previous_alpha = row.link_name, row.a, row.alpha

    # Tool frames: flange (x out of the flange, ROS-Industrial convention) and tool0 (z out of
    # the flange), which coincides with DH frame 6 since a6 = alpha6 = 0.
    _AddLink(robot, FLANGE_FRAME_NAME)
    _AddFixedJoint(
        robot,
        "wrist_3-flange",
        parent_link,
        FLANGE_FRAME_NAME,
        rpy=(0.0, -math.pi / 2, -math.pi / 2),
    )
    _AddLink(robot, TOOL_FRAME_NAME)
    _AddFixedJoint(
        robot,
        "flange-tool0",
        FLANGE_FRAME_NAME,
        TOOL_FRAME_NAME,
        rpy=(math.pi / 2, 0.0, math.pi / 2),
    )
    # `base`: the DH base frame hung off base_link, as in ur_description.
    _AddLink(robot, DH_BASE_FRAME_NAME)
    _AddFixedJoint(
        robot,
        "base_link-base_fixed_joint",
        BASE_LINK_NAME,
        DH_BASE_FRAME_NAME,
        rpy=(0.0, 0.0, math.pi),
    )

    # The arm's own links never collide with each other.
    filter_group = ElementTree.SubElement(
        robot, "drake:collision_filter_group", name=ARM_COLLISION_FILTER_GROUP_NAME
    )
    for link_name in link_geometries:
        ElementTree.SubElement(filter_group, "drake:member", link=link_name)
    ElementTree.SubElement(
        filter_group, "drake:ignored_collision_filter_group", name=ARM_COLLISION_FILTER_GROUP_NAME
    )

    ElementTree.indent(robot, space="  ")
    return '<?xml version="1.0"?>\n' + ElementTree.tostring(robot, encoding="unicode") + "\n"


DEFAULT_URDF_PATH = Path(__file__).resolve().parent / "ur5" / "ur5.urdf"


def main(argv: Sequence[str] | None = None) -> None:
    """Writes the generated URDF (by default to ``models/ur5/ur5.urdf``)."""
    argument_parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    argument_parser.add_argument(
        "--output", type=Path, default=DEFAULT_URDF_PATH, help="Where to write the URDF."
    )
    arguments = argument_parser.parse_args(argv)
    arguments.output.parent.mkdir(parents=True, exist_ok=True)
    arguments.output.write_text(WriteUr5Urdf(), encoding="utf-8")
    print(f"Wrote {arguments.output}")


if __name__ == "__main__":
    main()
