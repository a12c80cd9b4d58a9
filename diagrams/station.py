"""The sort station: one Drake diagram with the physics, the robot's servos and the camera.

``MakeSortingStation`` builds a MultibodyPlant workspace (UR5, Robotiq 2F-85, brush, tray, bins
and the scrap pieces of the scenario) on SAP, the UR5 joint servo, the gripper controller and an
overhead RGB-D camera rendered headless with RenderEngineVtk. It exports ports named
``<instance>.<signal>``, like manipulation's ``MakeHardwareStation``.
"""

import dataclasses
import json

import numpy as np
from pydrake.geometry import (
    ClippingRange,
    CollisionFilterDeclaration,
    ColorRenderCamera,
    DepthRange,
    DepthRenderCamera,
    GeometrySet,
    MakeRenderEngineVtk,
    Meshcat,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    RenderCameraCore,
    RenderEngineVtkParams,
    Role,
    SceneGraph,
)
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.meshcat import ContactVisualizer, ContactVisualizerParams
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import ModelInstanceIndex, PdControllerGains
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import MatrixGain, StateInterpolatorWithDiscreteDerivative
from pydrake.systems.sensors import CameraInfo, RgbdSensor

from diagrams.gravity_compensation import Ur5GravityCompensation
from diagrams.gripper import GripperController
from models import AddScrapsortPackage, PackageUrl
from models.robot import AddGripper, AddUr5
from models.scrap.generator import ScrapPiece
from models.scrap.writers import RIGID_HULL_PREFIX
from models.workspace import BrushHolderSdf, OpenBoxParts, StaticModelSdf, TableSdf
from scrapsort.scenario import Scenario

BRUSH_URL = PackageUrl("brush/brush.sdf")
RENDERER_NAME = "vtk"
# Contact forces drawn in the replay: those above this, N, as arrows this many N per metre.
REPLAY_CONTACT_FORCE_THRESHOLD = 2.0
REPLAY_NEWTONS_PER_METER = 250.0
UR5_JOINT_NAMES = (
    "shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
    "wrist_1_joint", "wrist_2_joint", "wrist_3_joint",
)


@dataclasses.dataclass(frozen=True)
class StationLayout:
    """Poses of the station's fixed parts, derived from the scenario once."""

    X_WBase: RigidTransform  # The UR5 base_link on the table.
    X_WTray: RigidTransform  # Middle of the tray floor's underside.
    X_WCamera: RigidTransform  # The camera's optical frame (z forward, x right, y down).
    X_WBrushHome: RigidTransform  # The brush standing in its holder.
    X_WBins: dict[str, RigidTransform]  # Middle of each bin floor's underside, by class.
    tray_floor_height: float  # z of the tray floor's top surface, m.


def StationLayoutFromScenario(scenario: Scenario) -> StationLayout:
    """Computes the fixed poses of the station's parts from the scenario."""
    tray = scenario.tray
    holder = scenario.brush_holder
    return StationLayout(
        X_WBase=RigidTransform(
            RotationMatrix.MakeZRotation(scenario.arm.base_yaw), scenario.arm.base_position
        ),
        X_WTray=RigidTransform([tray.center[0], tray.center[1], 0.0]),
        X_WCamera=RigidTransform(RotationMatrix.MakeXRotation(np.pi), scenario.camera.position),
        X_WBrushHome=RigidTransform(
            RotationMatrix.MakeZRotation(holder.yaw),
            [holder.center[0], holder.center[1], holder.height],
        ),
        X_WBins={
            bin_config.piece_class: RigidTransform([*bin_config.center, 0.0])
            for bin_config in scenario.bins
        },
        tray_floor_height=tray.floor_thickness,
    )


def CameraIntrinsics(scenario: Scenario) -> CameraInfo:
    """The overhead camera's pinhole intrinsics (square pixels, centred principal point)."""
    camera = scenario.camera
    return CameraInfo(
        width=camera.width, height=camera.height, fov_y=np.deg2rad(camera.fov_y_degrees)
    )


def AddOverheadCamera(
    builder: DiagramBuilder,
    scene_graph: SceneGraph,
    scenario: Scenario,
    X_WCamera: RigidTransform,
    renderer_params: RenderEngineVtkParams | None = None,
) -> RgbdSensor:
    """Adds a VTK renderer and the D435-like RGB-D camera at ``X_WCamera`` (optical frame).

    Args:
        renderer_params: Lights, background and exposure of the renderer; Drake's default
            (one headlight) if not given.
    """
    scene_graph.AddRenderer(
        RENDERER_NAME, MakeRenderEngineVtk(renderer_params or RenderEngineVtkParams())
    )
    intrinsics = CameraIntrinsics(scenario)
    clipping = ClippingRange(*scenario.camera.clipping_range)
    core = RenderCameraCore(RENDERER_NAME, intrinsics, clipping, RigidTransform())
    camera = builder.AddNamedSystem(
        "camera",
        RgbdSensor(
            parent_id=scene_graph.world_frame_id(),
            X_PB=X_WCamera,
            color_camera=ColorRenderCamera(core, show_window=False),
            depth_camera=DepthRenderCamera(core, DepthRange(*scenario.camera.depth_range)),
        ),
    )
    builder.Connect(scene_graph.get_query_output_port(), camera.query_object_input_port())
    return camera


def AddWorkspace(plant: MultibodyPlant, parser: Parser, scenario: Scenario,
                 layout: StationLayout) -> None:
    """Adds the table, the tray, the bins and the brush holder, welded to the world."""
    tray = scenario.tray
    (table_instance,) = parser.AddModelsFromString(TableSdf(), "sdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("table", table_instance))
    tray_sdf = StaticModelSdf(
        "tray",
        OpenBoxParts(tray.inner_width, tray.wall_height, tray.floor_thickness),
        rgba=tray.color,
        friction=tray.friction,
    )
    (tray_instance,) = parser.AddModelsFromString(tray_sdf, "sdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("tray", tray_instance),
                     layout.X_WTray)
    for bin_config in scenario.bins:
        bin_sdf = StaticModelSdf(
            f"bin_{bin_config.piece_class}",
            OpenBoxParts(bin_config.inner_width, bin_config.wall_height, 0.008),
            rgba=bin_config.color,
            friction=0.5,
        )
        (bin_instance,) = parser.AddModelsFromString(bin_sdf, "sdf")
        plant.WeldFrames(
            plant.world_frame(),
            plant.GetFrameByName(f"bin_{bin_config.piece_class}", bin_instance),
            layout.X_WBins[bin_config.piece_class],
        )
    (holder_instance,) = parser.AddModelsFromString(
        BrushHolderSdf(scenario.brush_holder.height), "sdf"
    )
    plant.WeldFrames(
        plant.world_frame(),
        plant.GetFrameByName("brush_holder", holder_instance),
        RigidTransform(layout.X_WBrushHome.rotation(),
                       [*scenario.brush_holder.center, 0.0]),
    )


def AddWorkspacePlant(builder: DiagramBuilder, scenario: Scenario,
                      plant_config: MultibodyPlantConfig | None = None
                      ) -> tuple[MultibodyPlant, SceneGraph, Parser, StationLayout]:
    """A plant named "plant" (``plant_config``, default the scenario's) holding the workspace;
    its parser knows ``package://scrapsort_models``."""
    plant, scene_graph = AddMultibodyPlant(plant_config or scenario.plant_config, builder)
    plant.set_name("plant")
    parser = Parser(plant)
    AddScrapsortPackage(parser)
    layout = StationLayoutFromScenario(scenario)
    AddWorkspace(plant, parser, scenario, layout)
    return plant, scene_graph, parser, layout


def _AddRobot(plant: MultibodyPlant, parser: Parser, scenario: Scenario,
              layout: StationLayout) -> None:
    ur5 = AddUr5(plant, layout.X_WBase, parser)
    gripper = AddGripper(plant, ur5, parser)
    arm = scenario.arm
    for joint_index, joint_name in enumerate(UR5_JOINT_NAMES):
        plant.GetJointActuatorByName(joint_name, ur5).set_controller_gains(
            PdControllerGains(p=arm.position_gains[joint_index],
                              d=arm.damping_gains[joint_index])
        )
    ConfigureGripper(plant, gripper, scenario)
    for joint_name, q in zip(UR5_JOINT_NAMES, arm.home_positions, strict=True):
        plant.GetJointByName(joint_name, ur5).set_default_positions([q])


def ConfigureGripper(plant: MultibodyPlant, gripper: ModelInstanceIndex,
                     scenario: Scenario) -> None:
    """The 2F-85's finger servo gains, grip force limit and open pads (before Finalize)."""
    # One actuator drives the left finger; the coupler constraint drives the right one.
    finger_actuator = plant.GetJointActuatorByName("left_finger_joint", gripper)
    finger_actuator.set_controller_gains(
        PdControllerGains(p=scenario.gripper.position_gain, d=scenario.gripper.damping_gain)
    )
    # The right finger is slaved to the left one, so the actuator's force is shared by both
    # pads: a squeeze of F between the pads needs 2 F from the actuator.
    finger_actuator.set_effort_limit(2.0 * scenario.gripper.grip_force)
    opening = scenario.motion.pregrasp_opening
    for name in ("left_finger_joint", "right_finger_joint"):
        plant.GetJointByName(name, gripper).set_default_positions([opening / 2])


def AddGripperController(builder: DiagramBuilder, plant: MultibodyPlant,
                         gripper: ModelInstanceIndex,
                         scenario: Scenario) -> tuple[GripperController, MatrixGain]:
    """Adds the 2F-85's controller (driving the plant's finger servo) and its width sensor.

    Returns:
        The controller (input: the commanded opening) and the sensor (output: the opening
        between the pads, m).
    """
    gripper_controller = builder.AddNamedSystem(
        "gripper.controller",
        GripperController(
            speed=scenario.gripper.speed,
            period=scenario.arm.control_period,
            initial_opening=scenario.motion.pregrasp_opening,
        ),
    )
    builder.Connect(gripper_controller.get_output_port(),
                    plant.get_desired_state_input_port(gripper))
    width_sensor = builder.AddNamedSystem(
        "gripper.width_sensor", MatrixGain(np.array([[1.0, 1.0, 0.0, 0.0]]))
    )
    builder.Connect(plant.get_state_output_port(gripper), width_sensor.get_input_port())
    return gripper_controller, width_sensor


def _AddBrushAndPieces(plant: MultibodyPlant, parser: Parser, scenario: Scenario,
                       layout: StationLayout, pieces: list[ScrapPiece]) -> None:
    (brush,) = parser.AddModels(url=BRUSH_URL)
    plant.SetDefaultFloatingBaseBodyPose(plant.GetBodyByName("brush", brush), layout.X_WBrushHome)
    drop_poses = SampleDropPoses(scenario, pieces, layout)
    for piece, X_WPiece in zip(pieces, drop_poses, strict=True):
        (instance,) = parser.AddModels(str(piece.sdf_path))
        body = plant.GetBodyByName("body", instance)
        plant.SetDefaultFloatingBaseBodyPose(body, X_WPiece)


def FilterRigidPieceHullPairs(plant: MultibodyPlant, scene_graph: SceneGraph,
                               pieces: list[ScrapPiece]) -> None:
    """Rigid hydroelastic piece hulls (fins) do not collide with each other.

    Two rigid hulls would fall back to point contact, which between convex meshes is
    unreliable in Drake 1.51; fins against everything else stay hydroelastic.
    """
    inspector = scene_graph.model_inspector()
    rigid = []
    for piece in pieces:
        body = plant.GetBodyByName("body", plant.GetModelInstanceByName(piece.model_name))
        for geometry in plant.GetCollisionGeometriesForBody(body):
            name = inspector.GetName(geometry).split("::")[-1]
            if name.startswith(RIGID_HULL_PREFIX):
                rigid.append(geometry)
    if rigid:
        scene_graph.collision_filter_manager().Apply(
            CollisionFilterDeclaration().ExcludeWithin(GeometrySet(rigid))
        )


def PlacedPose(piece: ScrapPiece, placement: list[float],
               floor_height: float) -> RigidTransform:
    """The piece lying flat (shortest body axis up), longest axis along the placement's yaw,
    just above the floor at (x, y)."""
    extents = json.loads(piece.sdf_path.with_suffix(".json").read_text())["extents"]
    order = np.argsort(extents)  # Shortest, middle, longest body axes.
    R_WB = np.zeros((3, 3))
    R_WB[:, order[2]] = [1.0, 0.0, 0.0]
    R_WB[:, order[1]] = [0.0, 1.0, 0.0]
    R_WB[:, order[0]] = np.cross(R_WB[:, order[2]], R_WB[:, order[1]]) * np.sign(
        np.linalg.det(np.eye(3)[:, [order[2], order[1], order[0]]]))
    x, y, yaw = placement
    rotation = RotationMatrix.MakeZRotation(yaw) @ RotationMatrix(R_WB)
    return RigidTransform(rotation, [x, y, floor_height + extents[order[0]] / 2 + 0.002])


def SampleDropPoses(scenario: Scenario, pieces: list[ScrapPiece],
                    layout: StationLayout) -> list[RigidTransform]:
    """Drop poses for the pieces: random, non-overlapping bounding spheres above the tray.

    A pile packs the spheres in a narrow column over ``pile.center``; a scatter spreads them
    over the tray in one or two layers. Randomness comes from the scenario seed alone.
    """
    rng = np.random.default_rng([scenario.random_seed, 2])
    pile = scenario.pile
    tray = scenario.tray
    if pile.kind == "placed":
        return [PlacedPose(piece, placement, layout.tray_floor_height)
                for piece, placement in zip(pieces, pile.placements, strict=True)]
    if pile.kind == "pile":
        radius = pile.radius
        center = np.array(pile.center)
    else:
        radius = tray.inner_width / 2 - scenario.scrap.longest_dimension_range[1] / 2
        center = np.array(tray.center)
    placed: list[tuple[np.ndarray, float]] = []
    poses = []
    for piece in pieces:
        bounding_radius = piece.longest_dimension / 2
        height = layout.tray_floor_height + pile.drop_height + bounding_radius
        for attempt in range(10000):
            angle, distance = rng.uniform(0, 2 * np.pi), radius * np.sqrt(rng.uniform())
            p = np.array([center[0] + distance * np.cos(angle),
                          center[1] + distance * np.sin(angle), height])
            if all(np.linalg.norm(p - q) > bounding_radius + r for q, r in placed):
                break
            if attempt % 50 == 49:
                height += 0.01  # The layer is full: try higher up.
        placed.append((p, bounding_radius))
        rotation = RotationMatrix(RollPitchYaw(rng.uniform(-np.pi, np.pi, size=3)))
        poses.append(RigidTransform(rotation, p))
    return poses


def MakeSortingStation(
    scenario: Scenario,
    meshcat: Meshcat | None = None,
    *,
    pieces: list[ScrapPiece],
) -> Diagram:
    """Builds the sort station.

    Args:
        scenario: The scenario (layout, physics, camera, controller gains).
        meshcat: If given, a MeshcatVisualizer publishes the scene to it.
        pieces: The scrap pieces to drop into the tray (see ``models.scrap``).

    Returns:
        A diagram named "station" with ports
        inputs: ``ur5.position_commanded`` (6), ``gripper.command`` (opening, m);
        outputs: ``ur5.position_measured``, ``ur5.state_estimated``, ``gripper.width``
        (opening between the pads, m), ``gripper.state``, ``camera.rgb_image``,
        ``camera.depth_image``, ``camera.label_image``, ``body_poses``,
        ``body_spatial_velocities``, ``contact_results``, ``query_object``, ``plant_state``.
        Its subsystems "plant" and "scene_graph" are reachable by name.
    """
    builder = DiagramBuilder()
    plant, scene_graph, parser, layout = AddWorkspacePlant(builder, scenario)
    _AddRobot(plant, parser, scenario, layout)
    _AddBrushAndPieces(plant, parser, scenario, layout, pieces)
    plant.Finalize()
    FilterRigidPieceHullPairs(plant, scene_graph, pieces)

    ur5 = plant.GetModelInstanceByName("ur5")
    gripper = plant.GetModelInstanceByName("robotiq_2f85")

    # UR5 joint servo: positions in, [q, v] desired out (velocity by discrete derivative).
    interpolator = builder.AddNamedSystem(
        "ur5.interpolator",
        StateInterpolatorWithDiscreteDerivative(
            6, scenario.arm.control_period, suppress_initial_transient=True
        ),
    )
    builder.Connect(interpolator.get_output_port(), plant.get_desired_state_input_port(ur5))
    builder.ExportInput(interpolator.get_input_port(), "ur5.position_commanded")
    arm_state_to_positions = builder.AddNamedSystem(
        "ur5.position_selector", MatrixGain(np.hstack([np.eye(6), np.zeros((6, 6))]))
    )
    builder.Connect(plant.get_state_output_port(ur5), arm_state_to_positions.get_input_port())
    builder.ExportOutput(arm_state_to_positions.get_output_port(), "ur5.position_measured")
    builder.ExportOutput(plant.get_state_output_port(ur5), "ur5.state_estimated")
    gravity_compensation = builder.AddNamedSystem(
        "ur5.gravity_compensation", Ur5GravityCompensation(layout.X_WBase)
    )
    builder.Connect(plant.get_state_output_port(ur5), gravity_compensation.get_input_port())
    builder.Connect(gravity_compensation.get_output_port(), plant.get_actuation_input_port(ur5))

    gripper_controller, width_sensor = AddGripperController(builder, plant, gripper, scenario)
    builder.ExportInput(gripper_controller.get_input_port(), "gripper.command")
    builder.ExportOutput(width_sensor.get_output_port(), "gripper.width")
    builder.ExportOutput(plant.get_state_output_port(gripper), "gripper.state")

    # Overhead RGB-D camera (D435-like), rendered headless with VTK.
    camera = AddOverheadCamera(builder, scene_graph, scenario, layout.X_WCamera)
    builder.ExportOutput(camera.color_image_output_port(), "camera.rgb_image")
    builder.ExportOutput(camera.depth_image_32F_output_port(), "camera.depth_image")
    builder.ExportOutput(camera.label_image_output_port(), "camera.label_image")

    builder.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
    builder.ExportOutput(plant.get_body_spatial_velocities_output_port(),
                         "body_spatial_velocities")
    builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
    builder.ExportOutput(plant.get_state_output_port(), "plant_state")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")

    if meshcat is not None:
        # Contact forces above the threshold (the pads' squeeze, pushes, impacts) are drawn as
        # arrows and recorded into the replay with the scene.
        ContactVisualizer.AddToBuilder(
            builder, plant, meshcat,
            ContactVisualizerParams(
                publish_period=1.0 / scenario.episode.replay_fps,
                force_threshold=REPLAY_CONTACT_FORCE_THRESHOLD,
                moment_threshold=1e9,  # Forces only; moments of patches would clutter.
                newtons_per_meter=REPLAY_NEWTONS_PER_METER,
            ),
        )
        MeshcatVisualizer.AddToBuilder(
            builder,
            scene_graph.get_query_output_port(),
            meshcat,
            MeshcatVisualizerParams(
                role=Role.kIllustration, publish_period=1.0 / scenario.episode.replay_fps
            ),
        )

    diagram = builder.Build()
    diagram.set_name("station")
    return diagram


def SetStationInitialState(diagram: Diagram, root_context, scenario: Scenario) -> None:
    """Primes the servo states so that the robot starts still at its home configuration.

    Args:
        diagram: The station.
        root_context: The root context of the diagram that holds the station.
        scenario: The scenario the station was built from.
    """
    interpolator = diagram.GetSubsystemByName("ur5.interpolator")
    interpolator.set_initial_position(
        interpolator.GetMyMutableContextFromRoot(root_context), scenario.arm.home_positions
    )
