"""A robot-free scene for taking dataset pictures: the workspace, some scrap and the camera.

The pieces are dropped, the plant runs until they settle, and the overhead camera renders
colour, depth and labels. The workspace and the camera are the sort station's own (same
builders), so images look like what the station's camera sees; the arm is left out because it
stays outside the camera's view and would only cost simulation time.
"""

import copy
import dataclasses

import numpy as np
from pydrake.geometry import RenderEngineVtkParams
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from diagrams.station import (
    AddOverheadCamera,
    AddWorkspacePlant,
    FilterRigidPieceHullPairs,
)
from models.scrap.generator import ScrapPiece
from scrapsort.scenario import Scenario

# Step of the settle loop, s: how often the pieces' speeds are checked.
SETTLE_CHECK_PERIOD = 0.1


@dataclasses.dataclass(frozen=True)
class RenderedScene:
    """What the camera saw once the pieces settled."""

    rgb: np.ndarray  # (H, W, 3) uint8.
    depth: np.ndarray  # (H, W) float32, m; inf where nothing is in range.
    label: np.ndarray  # (H, W) int32 render labels.
    # Render label of each piece, by model name.
    labels_by_piece: dict[str, int]
    # Simulated time until the pieces settled (or the limit), s.
    settle_time: float
    # Final piece poses, by model name.
    X_WPieces: dict[str, RigidTransform]


def RenderSettledScene(
    scenario: Scenario,
    pieces: list[ScrapPiece],
    X_WPieces: list[RigidTransform],
    X_WCamera: RigidTransform,
    renderer_params: RenderEngineVtkParams,
    *,
    settle_time: float,
    settle_speed: float,
) -> RenderedScene:
    """Drops ``pieces`` at ``X_WPieces``, lets them settle and renders the camera's images.

    Args:
        scenario: Workspace layout, physics and camera intrinsics.
        pieces: The generated pieces.
        X_WPieces: Their drop poses.
        X_WCamera: The camera's optical frame pose (z forward, y down in the image).
        renderer_params: Lights and background of the renderer.
        settle_time: Longest simulated time to wait, s.
        settle_speed: Every piece slower than this (linear speed, m/s) counts as settled.
    """
    builder = DiagramBuilder()
    plant_config = copy.copy(scenario.plant_config)
    plant_config.time_step = scenario.dataset.time_step
    plant_config.contact_surface_representation = (
        scenario.dataset.contact_surface_representation)
    plant, scene_graph, parser, layout = AddWorkspacePlant(builder, scenario, plant_config)
    bodies = {}
    for piece, X_WPiece in zip(pieces, X_WPieces, strict=True):
        (instance,) = parser.AddModels(str(piece.sdf_path))
        bodies[piece.model_name] = plant.GetBodyByName("body", instance)
        plant.SetDefaultFloatingBaseBodyPose(bodies[piece.model_name], X_WPiece)
    plant.Finalize()
    FilterRigidPieceHullPairs(plant, scene_graph, pieces)
    camera = AddOverheadCamera(builder, scene_graph, scenario, X_WCamera, renderer_params)
    diagram = builder.Build()

    simulator = Simulator(diagram)
    root_context = simulator.get_mutable_context()
    plant_context = plant.GetMyContextFromRoot(root_context)
    simulator.Initialize()
    while root_context.get_time() < settle_time - 1e-9:
        simulator.AdvanceTo(min(settle_time, root_context.get_time() + SETTLE_CHECK_PERIOD))
        if _MaxSpeed(plant, plant_context, bodies.values()) < settle_speed:
            break
    camera_context = camera.GetMyContextFromRoot(root_context)
    rgb = camera.color_image_output_port().Eval(camera_context).data[:, :, :3].copy()
    depth = camera.depth_image_32F_output_port().Eval(camera_context).data[:, :, 0].copy()
    label = camera.label_image_output_port().Eval(camera_context).data[:, :, 0].astype(np.int32)
    return RenderedScene(
        rgb=rgb,
        depth=depth,
        label=label,
        labels_by_piece={name: int(body.index()) for name, body in bodies.items()},
        settle_time=float(root_context.get_time()),
        X_WPieces={name: plant.EvalBodyPoseInWorld(plant_context, body)
                   for name, body in bodies.items()},
    )


def _MaxSpeed(plant: MultibodyPlant, plant_context, bodies) -> float:
    speeds = [
        np.linalg.norm(plant.EvalBodySpatialVelocityInWorld(plant_context, body).translational())
        for body in bodies
    ]
    return max(speeds, default=0.0)
