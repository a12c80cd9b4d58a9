"""Grasp trials on the floating-gripper station: seeded scenes, one judged grasp at a time.

``GraspTrialRunner`` draws a scene (N pieces, N uniform in a range, dropped as a pile or
scattered with the station's ``SampleDropPoses``), lets it settle, shows it to the camera, and
executes grasps (x, y, theta) with the grasp primitive's own tcp trajectory (pre-grasp above,
top-down approach, close, lift), then carries what it holds towards the bins, as the arm would
(``carry_distance``). Each grasp is judged from the plant state at the end of that carry: a
piece is grasped if it is lifted above the tray (``HELD_HEIGHT_ABOVE_FLOOR``) and held, that is
in contact with a finger or with another held piece. A pinch that holds through the lift but
not through the carry's accelerations earns nothing, as it sorts nothing in an episode. Its
reward follows planning/gn/rewards.py as if the grasped pieces went into the bin of the main
one (the grasped piece nearest the pads' centre): +1 one piece (or several of one class), -1
several of mixed classes, 0 nothing.

Grasped pieces, and pieces that left the tray, are parked: moved below the table, locked
(``RigidBody.Lock``) and filtered out of every collision. The gripper returns to its home above
the camera, the rest settles, and the same scene serves the next trial until it is empty or
``max_consecutive_failures`` grasps in a row failed; then the next scene is drawn. A diagram is
built once per batch of generated pieces (``scenes_per_batch`` scenes draw their pieces from one
batch) because building and generating are slow; each scene gets a fresh context.

Every random choice comes from generators seeded with (seed, scene index), and ``Snapshot`` /
``Restore`` carry the context's state, so a restored runner continues exactly.
"""

import dataclasses
import time

import numpy as np
from pydrake.geometry import CollisionFilterDeclaration, GeometrySet
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator

from diagrams.floating_gripper import (
    GANTRY_INSTANCE_NAME,
    GRIPPER_INSTANCE_NAME,
    GantryConfig,
    GantryPositions,
    HoldPlan,
    MakeFloatingGripperStation,
)
from diagrams.sorting import HELD_HEIGHT_ABOVE_FLOOR, GenerateScenarioPieces
from diagrams.station import CameraIntrinsics, SampleDropPoses, StationLayoutFromScenario
from models.scrap.generator import GenerateScrapPieces, ScrapPiece
from perception.camera_geometry import CameraModel
from perception.ground_truth import DetectionsFromLabelImage
from planning.actions import Outcome
from planning.gn.rewards import GraspReward
from planning.judge import ContactBodyPairs, HeldPieces
from planning.motion import TopDownGripperPose
from planning.policies.base import Observation, WorkspaceBounds
from planning.primitives import PlanGraspLift, PrimitiveGeometry
from scrapsort.errors import UserInputError
from scrapsort.scenario import Scenario

# Parked pieces lie this far below the table top, this far apart along x, m.
PARKING_DEPTH = 2.0
PARKING_SPACING = 0.2
# Step of the settle loops, s: how often the pieces' speeds are checked.
SETTLE_CHECK_PERIOD = 0.1
# A piece whose centre is this far outside the tray's inner square, m, has left the tray.
TRAY_MARGIN = 0.01


@dataclasses.dataclass(frozen=True)
class GraspTrialConfig:
    """How the training draws scenes and runs grasps on them."""

    # Pieces per scene, drawn uniformly from [low, high]. A scenario whose pile kind is
    # "placed" has one fixed scene instead: its own pieces at its placements.
    pieces_per_scene: tuple[int, int] = (1, 6)
    # Chance that a scene is dropped as a pile (the scenario's pile region); else scattered.
    pile_probability: float = 0.5
    # A scene is redrawn after this many failed grasps in a row (or once it is empty).
    max_consecutive_failures: int = 5
    # Scenes that draw their pieces from one generated batch (and share one built diagram).
    scenes_per_batch: int = 20
    # After the lift, the gripper carries what it holds this far towards the bins (the mean of
    # their centres) at travel height, in the carry time of the grasp primitive
    # (motion.carry_duration), m; 0 judges at the top of the lift.
    carry_distance: float = 0.3
    # How long the gripper holds after the lift (and the carry) before the judge looks, s: a
    # piece that slips out falls below the held height by then.
    hold_duration: float = 0.25
    # The gripper waits with its tcp this far above the camera, out of its view, m.
    home_above_camera: float = 0.1
    # The floating gripper's servo.
    gantry: GantryConfig = dataclasses.field(default_factory=GantryConfig)


def ValidateGraspTrialConfig(config: GraspTrialConfig) -> None:
    """Raises UserInputError naming the first impossible value."""
    low, high = config.pieces_per_scene
    if not 1 <= low <= high:
        raise UserInputError(f"pieces_per_scene must be 1 <= low <= high, got "
                             f"{list(config.pieces_per_scene)}")
    if not 0.0 <= config.pile_probability <= 1.0:
        raise UserInputError("pile_probability must be within 0 to 1")
    if config.max_consecutive_failures < 1 or config.scenes_per_batch < 1:
        raise UserInputError("max_consecutive_failures and scenes_per_batch must be positive")
    if not config.carry_distance >= 0.0:
        raise UserInputError("carry_distance must be 0 (none) or positive")


@dataclasses.dataclass(frozen=True)
class GraspTrialResult:
    """What one grasp did, judged from the plant state after its lift and carry."""

    x: float  # Grasp point, world frame, m.
    y: float
    theta: float  # Direction of the line between the pads, rad.
    outcome: Outcome  # SORTED_CORRECTLY, MULTI_PICK or MISSED.
    reward: float  # +1, 0 or -1 (planning/gn/rewards.py).
    grasped: tuple[str, ...]  # Pieces held after the lift and carry, main piece first.
    grasped_classes: tuple[str, ...]
    width_after_lift: float  # Pad opening when judged (after the lift and carry), m.
    scene_index: int  # The scene the grasp was made in.
    pieces_before: int  # Pieces in the tray before the grasp.
    pieces_left: int  # Pieces left in that scene's tray after it.
    pieces_lost: tuple[str, ...]  # Pieces that left the tray without being grasped.
    scene_ended: bool  # The scene was done after this grasp (a new one is drawn).
    simulated_seconds: float  # Simulated time of the grasp and the settling after it, s.
    # Wall time of the grasp, its settling and (when the scene ended) the next scene's drop, s.
    wall_seconds: float
    # The contact solver blew up (a non-finite state) during the grasp: the scene was dropped
    # and a new one drawn; nothing is known about the grasp.
    simulation_failed: bool = False


# Scenes drawn in a row whose drop may blow up before one settles.
MAXIMUM_SCENE_ATTEMPTS = 10


def IsSimulationBlowUp(error: RuntimeError) -> bool:
    """Whether Drake stopped on a non-finite state (the contact solver diverged)."""
    return "non-finite" in str(error)


@dataclasses.dataclass
class _Scene:
    """The built diagram of a batch of pieces and the simulation of one of its scenes."""

    batch: int
    pieces: list[ScrapPiece]
    simulator: Simulator
    plant: MultibodyPlant
    bodies: dict  # Piece name -> RigidBody.
    geometry_bodies: dict  # Collision geometry id of a piece or finger -> body index.
    finger_bodies: set  # Body indices of the two fingers.
    in_tray: list[str]  # Names of the scene's pieces still in the tray.
    parked: list[str]  # Names of the batch's pieces parked below the table.
    filter_id: object = None


class GraspTrialRunner:
    """Scenes and judged grasps on the floating-gripper station (see the module docstring)."""

    def __init__(self, scenario: Scenario, config: GraspTrialConfig | None = None, *,
                 seed: int, cache_dir=None):
        self._scenario = scenario
        self._config = config or GraspTrialConfig()
        ValidateGraspTrialConfig(self._config)
        self._seed = int(seed)
        self._cache_dir = cache_dir
        layout = StationLayoutFromScenario(scenario)
        self._floor = layout.tray_floor_height
        self.camera = CameraModel(intrinsics=CameraIntrinsics(scenario), X_WC=layout.X_WCamera)
        self.workspace = WorkspaceBounds(center=tuple(scenario.tray.center),
                                         half_width=scenario.tray.inner_width / 2,
                                         floor_height=self._floor)
        camera_position = layout.X_WCamera.translation()
        self.X_WT_home = TopDownGripperPose(
            camera_position[0], camera_position[1],
            camera_position[2] + self._config.home_above_camera, 0.0)
        self._geometry = PrimitiveGeometry(
            floor_height=self._floor, X_WT_home=self.X_WT_home,
            bin_centers={b.piece_class: (b.center[0], b.center[1], 0.008)
                         for b in scenario.bins},
            motion=scenario.motion, gripper_speed=scenario.gripper.speed,
            X_WBrushHome=layout.X_WBrushHome)
        self._placed = scenario.pile.kind == "placed"
        self._scene: _Scene | None = None
        self.scene_index = -1
        self.consecutive_failures = 0
        self.trials = 0
        self.simulation_failures = 0
        self._last_grasp_failed = False

    # Scenes -------------------------------------------------------------------------------

    def _BatchOf(self, scene_index: int) -> int:
        return 0 if self._placed else scene_index // self._config.scenes_per_batch

    def _BatchPieces(self, batch: int) -> list[ScrapPiece]:
        if self._placed:
            return GenerateScenarioPieces(self._scenario, self._cache_dir)
        count = self._config.pieces_per_scene[1]
        return GenerateScrapPieces(self._scenario.scrap, count,
                                   np.random.default_rng([self._seed, 1, batch]),
                                   cache_dir=self._cache_dir)

    def _Build(self, batch: int) -> _Scene:
        pieces = self._BatchPieces(batch)
        diagram = MakeFloatingGripperStation(self._scenario, pieces=pieces,
                                             X_WT_home=self.X_WT_home,
                                             gantry_config=self._config.gantry)
        plant = diagram.GetSubsystemByName("plant")
        bodies = {piece.model_name: plant.GetBodyByName(
            "body", plant.GetModelInstanceByName(piece.model_name)) for piece in pieces}
        gripper = plant.GetModelInstanceByName(GRIPPER_INSTANCE_NAME)
        fingers = [plant.GetBodyByName(name, gripper) for name in ("left_finger",
                                                                    "right_finger")]
        geometry_bodies = {}
        for body in [*bodies.values(), *fingers]:
            for geometry in plant.GetCollisionGeometriesForBody(body):
                geometry_bodies[geometry] = int(body.index())
        return _Scene(batch=batch, pieces=pieces, simulator=Simulator(diagram), plant=plant,
                      bodies=bodies, geometry_bodies=geometry_bodies,
                      finger_bodies={int(finger.index()) for finger in fingers},
                      in_tray=[], parked=[])

    def _SceneChoice(self, scene_index: int,
                     pieces: list[ScrapPiece]) -> tuple[list[ScrapPiece], Scenario]:
        """The scene's pieces and the scenario that drops them (its seed and pile kind)."""
        if self._placed:
            return pieces, self._scenario
        rng = np.random.default_rng([self._seed, 2, scene_index])
        low, high = self._config.pieces_per_scene
        count = int(rng.integers(low, high + 1))
        chosen = sorted(rng.choice(len(pieces), size=count, replace=False))
        kind = "pile" if rng.random() < self._config.pile_probability else "scattered"
        scenario = dataclasses.replace(
            self._scenario, random_seed=int(rng.integers(0, 2**31 - 1)),
            pile=dataclasses.replace(self._scenario.pile, kind=kind))
        return [pieces[i] for i in chosen], scenario

    def _NewContext(self, scene_index: int) -> None:
        """Builds (if its batch is new) and resets the simulation for scene ``scene_index``."""
        batch = self._BatchOf(scene_index)
        if self._scene is None or self._scene.batch != batch:
            self._scene = None  # Release the old diagram before building the next one.
            self._scene = self._Build(batch)
        scene = self._scene
        diagram = scene.simulator.get_system()
        scene.simulator.reset_context(diagram.CreateDefaultContext())
        scene.filter_id = None
        self.scene_index = scene_index

    def _StartScene(self, scene_index: int) -> None:
        """Drops and settles scene ``scene_index``, or the next one whose drop does not blow up."""
        for attempt in range(MAXIMUM_SCENE_ATTEMPTS):
            try:
                self._DropScene(scene_index + attempt)
                return
            except RuntimeError as error:
                if not IsSimulationBlowUp(error):
                    raise
                self.simulation_failures += 1
        raise RuntimeError(f"{MAXIMUM_SCENE_ATTEMPTS} scenes in a row from {scene_index} blew up "
                           "while settling")

    def _DropScene(self, scene_index: int) -> None:
        self._NewContext(scene_index)
        scene = self._scene
        chosen, drop_scenario = self._SceneChoice(scene_index, scene.pieces)
        poses = SampleDropPoses(drop_scenario, chosen, StationLayoutFromScenario(
            drop_scenario))
        context = scene.simulator.get_mutable_context()
        plant_context = scene.plant.GetMyMutableContextFromRoot(context)
        for piece, X_WP in zip(chosen, poses, strict=True):
            scene.plant.SetFreeBodyPose(plant_context, scene.bodies[piece.model_name], X_WP)
        scene.in_tray = [piece.model_name for piece in chosen]
        scene.parked = []
        self._Park([piece.model_name for piece in scene.pieces
                    if piece.model_name not in scene.in_tray])
        self.consecutive_failures = 0
        scene.simulator.Initialize()
        self._Settle(self._scenario.pile.settle_time)
        lost = self._OutOfTray(scene.in_tray)
        if lost:
            self._Park(lost)

    def _Park(self, names: list[str]) -> None:
        """Moves the pieces below the table, locks them and filters all their collisions."""
        scene = self._scene
        context = scene.simulator.get_mutable_context()
        plant_context = scene.plant.GetMyMutableContextFromRoot(context)
        for name in names:
            index = [piece.model_name for piece in scene.pieces].index(name)
            X_WPark = RigidTransform([self._scenario.tray.center[0] + PARKING_SPACING * index,
                                      self._scenario.tray.center[1], -PARKING_DEPTH])
            body = scene.bodies[name]
            scene.plant.SetFreeBodyPose(plant_context, body, X_WPark)
            scene.plant.SetFreeBodySpatialVelocity(plant_context, body, SpatialVelocity.Zero())
        scene.parked = sorted(set(scene.parked) | set(names))
        scene.in_tray = [name for name in scene.in_tray if name not in names]
        self._ApplyParking()

    def _ApplyParking(self) -> None:
        """Locks the parked pieces and excludes their geometry from every collision."""
        scene = self._scene
        context = scene.simulator.get_mutable_context()
        plant_context = scene.plant.GetMyMutableContextFromRoot(context)
        for name in scene.parked:
            scene.bodies[name].Lock(plant_context)
        scene_graph = scene.simulator.get_system().GetSubsystemByName("scene_graph")
        manager = scene_graph.collision_filter_manager(
            scene_graph.GetMyMutableContextFromRoot(context))
        if scene.filter_id is not None:
            manager.RemoveDeclaration(scene.filter_id)
            scene.filter_id = None
        if scene.parked:
            parked = GeometrySet([geometry for name in scene.parked for geometry in
                                  scene.plant.GetCollisionGeometriesForBody(scene.bodies[name])])
            everything = GeometrySet(scene_graph.model_inspector().GetAllGeometryIds())
            scene.filter_id = manager.ApplyTransient(
                CollisionFilterDeclaration().ExcludeBetween(parked, everything))

    def _Settle(self, limit: float) -> None:
        """Advances until the pieces in the tray are still, or for ``limit`` seconds."""
        scene = self._scene
        context = scene.simulator.get_mutable_context()
        plant_context = scene.plant.GetMyContextFromRoot(context)
        end = context.get_time() + limit
        while context.get_time() < end - 1e-9:
            scene.simulator.AdvanceTo(min(end, context.get_time() + SETTLE_CHECK_PERIOD))
            speeds = [np.linalg.norm(scene.plant.EvalBodySpatialVelocityInWorld(
                plant_context, scene.bodies[name]).translational()) for name in scene.in_tray]
            if max(speeds, default=0.0) < self._scenario.episode.settle_speed:
                break

    def NextScene(self) -> None:
        """Draws the next scene now (for a "placed" scenario: its fixed scene, anew)."""
        self._StartScene(self.scene_index + 1)
        self._last_grasp_failed = False

    def _EnsureScene(self) -> None:
        if self._scene is None or self.scene_index < 0:
            self._StartScene(max(self.scene_index, 0))

    # The gripper --------------------------------------------------------------------------

    def _PlaceGripper(self, X_WT: RigidTransform, opening: float) -> None:
        """Puts the gripper at rest at the tcp pose X_WT with the pads at ``opening``."""
        scene = self._scene
        diagram = scene.simulator.get_system()
        context = scene.simulator.get_mutable_context()
        plant_context = scene.plant.GetMyMutableContextFromRoot(context)
        gantry = scene.plant.GetModelInstanceByName(GANTRY_INSTANCE_NAME)
        gripper = scene.plant.GetModelInstanceByName(GRIPPER_INSTANCE_NAME)
        scene.plant.SetPositions(plant_context, gantry, GantryPositions(X_WT))
        scene.plant.SetVelocities(plant_context, gantry, np.zeros(4))
        scene.plant.SetPositions(plant_context, gripper, np.full(2, opening / 2))
        scene.plant.SetVelocities(plant_context, gripper, np.zeros(2))
        controller = diagram.GetSubsystemByName("gripper.controller")
        controller.GetMyMutableContextFromRoot(context).SetDiscreteState(
            np.array([opening, 0.0]))
        follower = diagram.GetSubsystemByName("gantry.follower")
        follower.SetPlan(follower.GetMyMutableContextFromRoot(context),
                         HoldPlan(X_WT, opening, context.get_time()))

    # Trials -------------------------------------------------------------------------------

    @property
    def pieces_in_tray(self) -> list[str]:
        self._EnsureScene()
        return list(self._scene.in_tray)

    @property
    def piece_classes(self) -> dict[str, str]:
        """The class of each piece of the current batch, by name."""
        self._EnsureScene()
        return {piece.model_name: piece.piece_class for piece in self._scene.pieces}

    def Observe(self) -> Observation:
        """The camera's view of the current scene, with ground-truth detections."""
        self._EnsureScene()
        scene = self._scene
        station = scene.simulator.get_system()
        context = station.GetMyContextFromRoot(scene.simulator.get_context())
        rgb = station.GetOutputPort("camera.rgb_image").Eval(context).data[:, :, :3].copy()
        depth = station.GetOutputPort("camera.depth_image").Eval(context).data[:, :, 0].copy()
        label = station.GetOutputPort("camera.label_image").Eval(context).data[:, :, 0]
        classes = self.piece_classes
        classes_by_label = {int(scene.bodies[name].index()): classes[name]
                            for name in scene.in_tray}
        return Observation(detections=DetectionsFromLabelImage(label, classes_by_label),
                           depth_image=depth, camera=self.camera, workspace=self.workspace,
                           action_index=self.trials, last_grasp_failed=self._last_grasp_failed,
                           rgb_image=rgb)

    def Grasp(self, x: float, y: float, theta: float) -> GraspTrialResult:
        """Executes and judges one grasp; removes what it lifted; moves on to a new scene when
        the scene is empty or failed too often."""
        started = time.perf_counter()
        self._EnsureScene()
        scene = self._scene
        context = scene.simulator.get_mutable_context()
        start_time = context.get_time()
        scene_index, pieces_before = self.scene_index, len(scene.in_tray)
        opening = self._scenario.motion.pregrasp_opening
        carry_to = self._CarryTarget(x, y)
        plan = PlanGraspLift(x, y, theta, start_time, self._geometry, carry_to)
        self._PlaceGripper(plan.PoseAt(start_time), opening)
        follower = scene.simulator.get_system().GetSubsystemByName("gantry.follower")
        follower.SetPlan(follower.GetMyMutableContextFromRoot(context), plan)
        try:
            scene.simulator.AdvanceTo(plan.end_time + self._config.hold_duration)
        except RuntimeError as error:
            if not IsSimulationBlowUp(error):
                raise
            return self._SimulationFailed(x, y, theta, scene_index, pieces_before, started)
        grasped = self._Judge(scene.in_tray, *carry_to)
        station = scene.simulator.get_system()
        width = float(station.GetOutputPort("gripper.width").Eval(
            station.GetMyContextFromRoot(context))[0])
        classes = self.piece_classes
        if grasped:
            bin_class = classes[grasped[0]]
            outcome = Outcome.SORTED_CORRECTLY if len(grasped) == 1 else Outcome.MULTI_PICK
            reward = GraspReward(outcome, {name: bin_class for name in grasped}, classes)
        else:
            outcome, reward = Outcome.MISSED, GraspReward(Outcome.MISSED)
        self._Park(list(grasped))
        self._PlaceGripper(self.X_WT_home, opening)
        try:
            self._Settle(self._scenario.episode.settle_timeout)
        except RuntimeError as error:
            if not IsSimulationBlowUp(error):
                raise
            return self._SimulationFailed(x, y, theta, scene_index, pieces_before, started)
        lost = self._OutOfTray(scene.in_tray)
        if lost:
            self._Park(lost)
        pieces_left = len(scene.in_tray)
        self.trials += 1
        self._last_grasp_failed = reward <= 0
        self.consecutive_failures = self.consecutive_failures + 1 if reward <= 0 else 0
        scene_ended = (pieces_left == 0
                       or self.consecutive_failures >= self._config.max_consecutive_failures)
        simulated = context.get_time() - start_time
        if scene_ended:
            self._StartScene(scene_index + 1)
            self._last_grasp_failed = False
        return GraspTrialResult(
            x=float(x), y=float(y), theta=float(theta), outcome=outcome, reward=float(reward),
            grasped=tuple(grasped), grasped_classes=tuple(classes[name] for name in grasped),
            width_after_lift=width, scene_index=scene_index, pieces_before=pieces_before,
            pieces_left=pieces_left, pieces_lost=tuple(lost), scene_ended=scene_ended,
            simulated_seconds=float(simulated),
            wall_seconds=time.perf_counter() - started)

    def _SimulationFailed(self, x: float, y: float, theta: float, scene_index: int,
                          pieces_before: int, started: float) -> GraspTrialResult:
        """Records a grasp whose simulation blew up and moves on to a new scene."""
        self.trials += 1
        self.simulation_failures += 1
        self._StartScene(scene_index + 1)
        self._last_grasp_failed = False
        return GraspTrialResult(
            x=float(x), y=float(y), theta=float(theta), outcome=Outcome.MISSED, reward=0.0,
            grasped=(), grasped_classes=(), width_after_lift=float("nan"),
            scene_index=scene_index, pieces_before=pieces_before, pieces_left=0,
            pieces_lost=(), scene_ended=True, simulated_seconds=float("nan"),
            wall_seconds=time.perf_counter() - started, simulation_failed=True)

    def PiecePositions(self, names: list[str]) -> np.ndarray:
        """World positions (N x 3) of the named pieces' bodies, m."""
        scene = self._scene
        plant_context = scene.plant.GetMyContextFromRoot(scene.simulator.get_context())
        return np.array([scene.plant.EvalBodyPoseInWorld(
            plant_context, scene.bodies[name]).translation() for name in names]).reshape(-1, 3)

    def _OutOfTray(self, names: list[str]) -> list[str]:
        positions = self.PiecePositions(names)
        offsets = np.abs(positions[:, :2] - np.array(self.workspace.center))
        outside = ((offsets > self.workspace.half_width + TRAY_MARGIN).any(axis=1)
                   | (positions[:, 2] < self._floor - 0.02))
        return [name for name, out in zip(names, outside, strict=True) if out]

    def _CarryTarget(self, x: float, y: float) -> tuple[float, float]:
        """Where the carry after a grasp at (x, y) ends: ``carry_distance`` towards the bins."""
        bins = np.mean([center[:2] for center in self._geometry.bin_centers.values()], axis=0)
        direction = bins - np.array([x, y])
        norm = float(np.linalg.norm(direction))
        direction = direction / norm if norm > 1e-9 else np.array([1.0, 0.0])
        target = np.array([x, y]) + self._config.carry_distance * direction
        return float(target[0]), float(target[1])

    def _Judge(self, names: list[str], x: float, y: float) -> list[str]:
        """The pieces held now by the pads centred over (x, y), the nearest one first."""
        scene = self._scene
        station = scene.simulator.get_system()
        context = station.GetMyContextFromRoot(scene.simulator.get_context())
        positions = self.PiecePositions(names)
        lifted = positions[:, 2] > self._floor + HELD_HEIGHT_ABOVE_FLOOR
        index_of = {int(scene.bodies[name].index()): name for name in names}
        touching = ContactBodyPairs(station.GetOutputPort("contact_results").Eval(context),
                                    scene.geometry_bodies)
        held = HeldPieces(lifted={name: bool(up) for name, up in
                                  zip(names, lifted, strict=True)},
                          contacts=touching, finger_bodies=scene.finger_bodies,
                          body_names=index_of)
        order = {name: float(np.linalg.norm(position[:2] - [x, y]))
                 for name, position in zip(names, positions, strict=True)}
        return sorted(held, key=lambda name: order[name])

    # Snapshots ----------------------------------------------------------------------------

    def Snapshot(self) -> dict:
        """The runner's whole state, to continue exactly with Restore (plain types, arrays)."""
        self._EnsureScene()
        context = self._scene.simulator.get_context()
        return {
            "scene_index": self.scene_index,
            "consecutive_failures": self.consecutive_failures,
            "trials": self.trials,
            "simulation_failures": self.simulation_failures,
            "last_grasp_failed": self._last_grasp_failed,
            "in_tray": list(self._scene.in_tray),
            "parked": list(self._scene.parked),
            "time": float(context.get_time()),
            "discrete_state": [np.array(context.get_discrete_state(i).value())
                               for i in range(context.num_discrete_state_groups())],
        }

    def Restore(self, snapshot: dict) -> None:
        """Continues from a Snapshot (of a runner with the same scenario, config and seed)."""
        self._NewContext(int(snapshot["scene_index"]))
        scene = self._scene
        context = scene.simulator.get_mutable_context()
        context.SetTime(float(snapshot["time"]))
        for index, value in enumerate(snapshot["discrete_state"]):
            context.SetDiscreteState(index, np.asarray(value, float))
        scene.in_tray = [str(name) for name in snapshot["in_tray"]]
        scene.parked = [str(name) for name in snapshot["parked"]]
        self._ApplyParking()
        # The gripper waits at home (its restored state); the follower holds it there.
        follower = scene.simulator.get_system().GetSubsystemByName("gantry.follower")
        follower.SetPlan(follower.GetMyMutableContextFromRoot(context),
                         HoldPlan(self.X_WT_home, self._scenario.motion.pregrasp_opening,
                                  context.get_time()))
        self.consecutive_failures = int(snapshot["consecutive_failures"])
        self.trials = int(snapshot["trials"])
        self.simulation_failures = int(snapshot.get("simulation_failures", 0))
        self._last_grasp_failed = bool(snapshot["last_grasp_failed"])
        scene.simulator.Initialize()
