"""The UR5 URDF writer: primitive link geometry and approximate inertias around the DH table.

``python -m models.ur5_urdf`` regenerates ``models/ur5/ur5.urdf`` from ``models/ur5_dh.py``.
"""

from __future__ import annotations

import argparse
import math
import xml.etree.ElementTree as ElementTree
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from models.ur5_dh import (
    ARM_COLLISION_FILTER_GROUP_NAME,
    BASE_LINK_INERTIA_NAME,
    BASE_LINK_NAME,
    DH_BASE_FRAME_NAME,
    FLANGE_FRAME_NAME,
    TOOL_FRAME_NAME,
    UR5_BASE_MASS,
    UR5_DH_TABLE,
    UR5_FOREARM_TUBE_OFFSET,
    UR5_ROBOT_NAME,
    UR5_UPPER_ARM_TUBE_OFFSET,
    ComOfLinkInLinkFrame,
    DhJointParameters,
)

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
