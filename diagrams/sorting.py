"""The whole sort episode's diagram: the station wired to perception, policy and planning.

``MakeSortingDiagram`` generates the scenario's scrap, builds the station, and adds the
controller side: a detector on the camera's images, the policy system, the planner state
machine, and differential IK that turns the planner's tcp poses into UR5 joint commands.
"""

import dataclasses
import pathlib

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import Context, Diagram, DiagramBuilder

from diagrams.station import (
    CameraIntrinsics,
    MakeSortingStation,
    SetStationInitialState,
    StationLayoutFromScenario,
)
from models.robot import TCP_FRAME_NAME
from models.scrap.generator import GenerateScrapPieces, ScrapPiece
from perception.camera_geometry import CameraModel
from perception.ground_truth import GroundTruthDetector
from perception.maskrcnn.close_look import (
    CloseLookPath,
    LiftedLook,
    LoadCloseLook,
    WithSecondLooks,
)
from perception.maskrcnn.predictor import MaskRcnnPredictor, ShippedCheckpoint
from perception.predictor_system import PredictorDetector
from planning.bin_check import FloorDepth, TrayPixels
from planning.differential_ik import MakeControlPlant, MakeDifferentialIk, TcpPose
from planning.gn.checkpoint import SHIPPED_CHECKPOINT as GN_SHIPPED_CHECKPOINT
from planning.gn.checkpoint import LoadCheckpoint
from planning.judge import Region, TrackedPiece, WorkspaceRegions
from planning.planner import Planner
from planning.policies.base import Policy, WorkspaceBounds
from planning.policies.heuristic import HeuristicPolicy
from planning.policies.oracle import OraclePolicy
from planning.policies.push_grasp import PushGraspPolicy
from planning.policies.scripted import ScriptedPolicy
from planning.policy_system import PolicySystem
from planning.primitives import PrimitiveGeometry
from scrapsort.errors import UserInputError
from scrapsort.scenario import Scenario

# How high above the tray floor a piece counts as lifted (held by the gripper), m.
HELD_HEIGHT_ABOVE_FLOOR = 0.08


@dataclasses.dataclass
class SortingSetup:
    """The built diagram and the handles an episode runner needs."""

    diagram: Diagram
    station: Diagram
    plant: MultibodyPlant
    planner: Planner
    pieces: list[ScrapPiece]
    tracked_pieces: list[TrackedPiece]
    camera: CameraModel
    # The controller's own plant of the arm; differential IK refers to it.
    control_plant: MultibodyPlant
    # Geometry id -> body index of the fingers' and the pieces' collision geometries, as the
    # planner reads contacts with them.
    finger_geometry_bodies: dict
    piece_geometry_bodies: dict


def MakePolicy(scenario: Scenario) -> Policy:
    """The policy named by ``scenario.episode.policy``."""
    name = scenario.episode.policy
    if name == "oracle":
        return OraclePolicy(scenario.oracle, scenario.motion)
    if name == "gn":
        checkpoint = (pathlib.Path(scenario.episode.gn_checkpoint)
                      if scenario.episode.gn_checkpoint else GN_SHIPPED_CHECKPOINT)
        network, _ = LoadCheckpoint(checkpoint,
                                    expected_classes=tuple(b.piece_class for b in scenario.bins))
        return PushGraspPolicy(network, scenario.episode.push_grasp, scenario.motion)
    if name == "heuristic":
        return HeuristicPolicy(scenario.oracle, scenario.motion)
    if name == "scripted":
        return ScriptedPolicy(scenario.episode.script)
    raise UserInputError(f"unknown policy '{name}' (available: oracle, gn, heuristic, "
                         "scripted)")


def GenerateScenarioPieces(scenario: Scenario,
                           cache_dir: pathlib.Path | None = None) -> list[ScrapPiece]:
    """The scenario's scrap pieces, generated (or taken from the cache) from its seed."""
    try:
        return GenerateScrapPieces(
            scenario.scrap, scenario.num_pieces, np.random.default_rng([scenario.random_seed, 1]),
            cache_dir=cache_dir,
        )
    except ValueError as error:
        raise UserInputError(f"scrap: {error}") from None


def WorkspaceRegionsFromScenario(scenario: Scenario) -> WorkspaceRegions:
    floor = scenario.tray.floor_thickness
    tray = Region(center=tuple(scenario.tray.center),
                  half_width=scenario.tray.inner_width / 2 + 0.005,
                  z_min=-0.01, z_max=floor + HELD_HEIGHT_ABOVE_FLOOR)
    bins = {
        b.piece_class: Region(center=tuple(b.center), half_width=b.inner_width / 2 + 0.005,
                              z_min=-0.01, z_max=b.wall_height + 0.02)
        for b in scenario.bins
    }
    return WorkspaceRegions(tray=tray, bins=bins,
                            held_height=floor + HELD_HEIGHT_ABOVE_FLOOR)


def MakeSortingDiagram(scenario: Scenario, meshcat: Meshcat | None = None, *,
                       policy: Policy | None = None,
                       cache_dir: pathlib.Path | None = None) -> SortingSetup:
    """Builds the episode diagram.

    Args:
        scenario: The scenario.
        meshcat: Optional Meshcat to visualize (and record) the episode.
        policy: The policy; by default the one the scenario names.
        cache_dir: Where generated scrap meshes are cached (default: the user cache).

    Returns:
        The diagram (named "sorting") with its station, planner and the pieces' records.
    """
    policy = policy if policy is not None else MakePolicy(scenario)
    pieces = GenerateScenarioPieces(scenario, cache_dir)
    builder = DiagramBuilder()
    station = builder.AddSystem(MakeSortingStation(scenario, meshcat, pieces=pieces))
    plant = station.GetSubsystemByName("plant")
    layout = StationLayoutFromScenario(scenario)

    tracked = [
        TrackedPiece(
            name=piece.model_name, piece_class=piece.piece_class,
            body_index=int(plant.GetBodyByName(
                "body", plant.GetModelInstanceByName(piece.model_name)).index()),
        )
        for piece in pieces
    ]
    classes_by_label = {piece.body_index: piece.piece_class for piece in tracked}
    camera = CameraModel(intrinsics=CameraIntrinsics(scenario), X_WC=layout.X_WCamera)

    lifted_look = None
    if scenario.perception.detector == "maskrcnn":
        checkpoint = (ShippedCheckpoint() if not scenario.perception.checkpoint
                      else pathlib.Path(scenario.perception.checkpoint))
        predictor = MaskRcnnPredictor.Load(
            checkpoint, expected_classes=tuple(b.piece_class for b in scenario.bins))
        if scenario.episode.bin_check.lifted_look:
            lifted_look = LiftedLook(predictor, LoadCloseLook(
                CloseLookPath(scenario.episode.bin_check.lifted_look), checkpoint))
        predictor = WithSecondLooks(predictor, checkpoint,
                                    close_look=scenario.perception.close_look,
                                    aluminium_check=scenario.perception.aluminium_check)
        detector = builder.AddNamedSystem("perception", PredictorDetector(predictor))
        builder.Connect(station.GetOutputPort("camera.rgb_image"),
                        detector.GetInputPort("rgb_image"))
        builder.Connect(station.GetOutputPort("camera.depth_image"),
                        detector.GetInputPort("depth_image"))
    else:
        detector = builder.AddNamedSystem("perception", GroundTruthDetector(classes_by_label))
        builder.Connect(station.GetOutputPort("camera.label_image"), detector.get_input_port())

    workspace = WorkspaceBounds(center=tuple(scenario.tray.center),
                                half_width=scenario.tray.inner_width / 2,
                                floor_height=layout.tray_floor_height)
    policy_system = builder.AddNamedSystem(
        "policy", PolicySystem(policy, camera, workspace, scenario.random_seed)
    )
    builder.Connect(detector.GetOutputPort("detections"),
                    policy_system.GetInputPort("detections"))
    builder.Connect(station.GetOutputPort("camera.depth_image"),
                    policy_system.GetInputPort("depth_image"))
    builder.Connect(station.GetOutputPort("camera.rgb_image"),
                    policy_system.GetInputPort("rgb_image"))

    control_plant = MakeControlPlant(scenario)
    gripper = plant.GetModelInstanceByName("robotiq_2f85")
    fingers = [plant.GetBodyByName(name, gripper) for name in ("left_finger", "right_finger")]
    finger_geometry_bodies = {geometry: int(finger.index()) for finger in fingers
                              for geometry in plant.GetCollisionGeometriesForBody(finger)}
    piece_geometry_bodies = {
        geometry: piece.body_index for piece in tracked
        for geometry in plant.GetCollisionGeometriesForBody(
            plant.get_body(BodyIndex(piece.body_index)))
    }
    # The tray's walls (not its floor, which the fingertips skim by design).
    inspector = station.GetSubsystemByName("scene_graph").model_inspector()
    tray = plant.GetBodyByName("tray", plant.GetModelInstanceByName("tray"))
    wall_geometry_bodies = {geometry: int(tray.index())
                            for geometry in plant.GetCollisionGeometriesForBody(tray)
                            if "wall" in inspector.GetName(geometry)}
    tcp_frame = plant.GetFrameByName(TCP_FRAME_NAME, gripper)
    brush = plant.GetBodyByName("brush")
    geometry = PrimitiveGeometry(
        floor_height=layout.tray_floor_height,
        X_WT_home=TcpPose(control_plant, np.array(scenario.arm.home_positions)),
        bin_centers={b.piece_class: (b.center[0], b.center[1], 0.008) for b in scenario.bins},
        motion=scenario.motion,
        gripper_speed=scenario.gripper.speed,
        X_WBrushHome=layout.X_WBrushHome,
    )
    planner = builder.AddNamedSystem(
        "planner",
        Planner(pieces=tracked, finger_bodies={int(finger.index()) for finger in fingers},
                finger_geometry_bodies=finger_geometry_bodies,
                piece_geometry_bodies=piece_geometry_bodies,
                wall_geometry_bodies=wall_geometry_bodies,
                brush_body_index=int(brush.index()),
                tcp_body_index=int(tcp_frame.body().index()),
                X_BT=tcp_frame.GetFixedPoseInBodyFrame(),
                regions=WorkspaceRegionsFromScenario(scenario), geometry=geometry,
                episode=scenario.episode, initial_settle_time=scenario.pile.settle_time,
                tray_pixels=TrayPixels(camera, workspace),
                floor_depth=FloorDepth(camera, workspace), lifted_look=lifted_look),
    )
    for port in ("body_poses", "body_spatial_velocities", "contact_results"):
        builder.Connect(station.GetOutputPort(port), planner.GetInputPort(port))
    builder.Connect(station.GetOutputPort("gripper.width"), planner.GetInputPort("gripper_width"))
    builder.Connect(policy_system.GetOutputPort("action"), planner.GetInputPort("action"))
    builder.Connect(detector.GetOutputPort("detections"), planner.GetInputPort("detections"))
    builder.Connect(station.GetOutputPort("camera.depth_image"),
                    planner.GetInputPort("depth_image"))
    builder.Connect(station.GetOutputPort("camera.rgb_image"),
                    planner.GetInputPort("rgb_image"))
    builder.Connect(planner.GetOutputPort("policy_request"),
                    policy_system.GetInputPort("request"))
    builder.Connect(planner.GetOutputPort("gripper_command"),
                    station.GetInputPort("gripper.command"))

    differential_ik = builder.AddSystem(MakeDifferentialIk(control_plant, scenario))
    builder.Connect(planner.GetOutputPort("X_WT_desired"),
                    differential_ik.GetInputPort("X_AE_desired"))
    builder.Connect(differential_ik.GetOutputPort("joint_positions"),
                    station.GetInputPort("ur5.position_commanded"))
    diagram = builder.Build()
    diagram.set_name("sorting")
    return SortingSetup(diagram=diagram, station=station, plant=plant, planner=planner,
                        pieces=pieces, tracked_pieces=tracked, camera=camera,
                        control_plant=control_plant,
                        finger_geometry_bodies=finger_geometry_bodies,
                        piece_geometry_bodies=piece_geometry_bodies)


def SetSortingInitialState(setup: SortingSetup, context: Context, scenario: Scenario) -> None:
    """Starts the arm still at home, with differential IK's integrator in agreement."""
    SetStationInitialState(setup.station, context, scenario)
    differential_ik = setup.diagram.GetSubsystemByName("ur5.differential_ik")
    differential_ik.SetPositions(differential_ik.GetMyMutableContextFromRoot(context),
                                 np.array(scenario.arm.home_positions))
