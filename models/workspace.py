"""Static workspace models (table, tray, bins, brush holder), written as SDFormat from the layout.

The layout is part of the scenario (the one home of its numbers), so these models are written
from it rather than kept as fixed files: a scenario decides which bins exist and where.
"""

import dataclasses

# Point contact stiffness of the rigid workspace surfaces, N/m. Without it Drake derives a soft
# default from the plant's masses, and a piece squeezed by the pads sinks through the tray.
RIGID_SURFACE_STIFFNESS = 1.0e6
# Compliant hydroelastic modulus of the workspace surfaces, Pa. The pieces meet them over
# hydroelastic patches: point contact between boxes and convex meshes is unreliable in Drake
# 1.51 (a resting piece sinks through the floor).
SURFACE_HYDROELASTIC_MODULUS = 5.0e7
# Hydroelastic margin of the workspace surfaces, m: contact with a falling piece enters the
# solver this far before the surfaces touch (no force until they do), so a fast, light piece
# does not first sink a whole time step into the floor. Without it such an impact could kick a
# piece into a spin that the discrete step's explicit gyroscopic terms then blow up. (A margin
# on the pieces' own hulls does the same but makes Drake 1.51 throw on some contacts between
# a margin hull and a rigid aluminium hull.)
SURFACE_HYDROELASTIC_MARGIN = 1.0e-3
# How far a tray or bin floor reaches below its frame, m (see OpenBoxParts).
FLOOR_DEPTH_BELOW = 0.03

_BOX_TEMPLATE = """
      <visual name="{name}">
        <pose>{x} {y} {z} 0 0 0</pose>
        <geometry><box><size>{sx} {sy} {sz}</size></box></geometry>
        <material><diffuse>{rgba}</diffuse></material>
      </visual>
      <collision name="{name}">
        <pose>{x} {y} {z} 0 0 0</pose>
        <geometry><box><size>{sx} {sy} {sz}</size></box></geometry>
        <drake:proximity_properties>
          <drake:mu_dynamic>{friction}</drake:mu_dynamic>
          <drake:mu_static>{friction}</drake:mu_static>
          <drake:point_contact_stiffness>{stiffness}</drake:point_contact_stiffness>
          <drake:compliant_hydroelastic/>
          <drake:hydroelastic_modulus>{modulus}</drake:hydroelastic_modulus>
          <drake:hydroelastic_margin>{margin}</drake:hydroelastic_margin>
        </drake:proximity_properties>
      </collision>"""


@dataclasses.dataclass(frozen=True)
class Box:
    """An axis-aligned box in its model's frame: centre and full size, m."""

    name: str
    center: tuple[float, float, float]
    size: tuple[float, float, float]


def StaticModelSdf(
    model_name: str, boxes: list[Box], rgba: list[float], friction: float
) -> str:
    """Returns an SDFormat model of one link made of boxes (visual and collision).

    The caller welds the link to the world where it belongs.
    """
    rgba_text = " ".join(f"{value:g}" for value in rgba)
    elements = "".join(
        _BOX_TEMPLATE.format(
            name=box.name,
            x=f"{box.center[0]:.6g}", y=f"{box.center[1]:.6g}", z=f"{box.center[2]:.6g}",
            sx=f"{box.size[0]:.6g}", sy=f"{box.size[1]:.6g}", sz=f"{box.size[2]:.6g}",
            rgba=rgba_text,
            friction=f"{friction:g}",
            stiffness=f"{RIGID_SURFACE_STIFFNESS:g}",
            modulus=f"{SURFACE_HYDROELASTIC_MODULUS:g}",
            margin=f"{SURFACE_HYDROELASTIC_MARGIN:g}",
        )
        for box in boxes
    )
    return f"""<?xml version="1.0"?>
<sdf version="1.9" xmlns:drake="http://drake.mit.edu">
  <model name="{model_name}">
    <link name="{model_name}">{elements}
    </link>
  </model>
</sdf>
"""


def OpenBoxParts(
    inner_width: float, wall_height: float, thickness: float
) -> list[Box]:
    """A square open box: floor with its top at z = thickness, and four walls around it.

    The frame is at the middle of the floor's underside. The floor's collision box reaches
    ``FLOOR_DEPTH_BELOW`` under the frame (into the table) so that a piece pressed hard into it
    is pushed back up rather than through it.
    """
    outer = inner_width + 2 * thickness
    wall_center_z = thickness + wall_height / 2
    offset = inner_width / 2 + thickness / 2
    return [
        Box("floor", (0, 0, (thickness - FLOOR_DEPTH_BELOW) / 2),
            (outer, outer, thickness + FLOOR_DEPTH_BELOW)),
        Box("wall_pos_x", (offset, 0, wall_center_z), (thickness, outer, wall_height)),
        Box("wall_neg_x", (-offset, 0, wall_center_z), (thickness, outer, wall_height)),
        Box("wall_pos_y", (0, offset, wall_center_z), (inner_width, thickness, wall_height)),
        Box("wall_neg_y", (0, -offset, wall_center_z), (inner_width, thickness, wall_height)),
    ]


def TableSdf(half_width: float = 0.9, thickness: float = 0.05) -> str:
    """A table whose top surface is the world's z = 0 plane, and the floor 0.75 m below it."""
    return StaticModelSdf(
        "table",
        [Box("top", (0.3, 0, -thickness / 2), (2 * half_width, 2 * half_width, thickness)),
         Box("floor", (0.3, 0, -0.76), (4.0, 4.0, 0.02))],
        rgba=[0.55, 0.55, 0.52, 1.0],
        friction=0.5,
    )


def BrushHolderSdf(height: float) -> str:
    """A pedestal plate the brush stands on, with its top at z = height."""
    return StaticModelSdf(
        "brush_holder",
        [Box("plate", (0, 0, height / 2), (0.10, 0.16, height))],
        rgba=[0.25, 0.25, 0.28, 1.0],
        friction=0.6,
    )
