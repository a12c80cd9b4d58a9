"""Sleeping pieces: resting scrap far from every tool leaves the dynamics until it is needed.

A pile of 20 compliant pieces on a compliant tray costs the contact solver hundreds of contact
constraints per step even when nothing moves; most of an episode, most pieces lie still while
the arm works elsewhere (carrying a piece to a bin, fetching the brush, picking a piece on the
other side of the tray). Like the island sleeping of game physics engines, a piece that has
been still for a while and has no tool and no moving piece near it is put to sleep:

- its floating body is locked (``RigidBody::Lock``: zero velocity, removed from SAP's problem),
- its contacts with the static workspace (table, tray, bins) and with other sleepers are
  filtered out of SceneGraph's queries (one transient collision filter declaration).

Contacts between a sleeper and anything awake (the fingers, the brush, a moving piece) stay, so
a sleeper is an immovable support, as it was at rest. A sleeper wakes, unlocked with its
contacts restored exactly as they were, as soon as the gap between its bounding sphere and a
tool's is under ``tool_distance``, or under ``piece_distance`` from an awake piece that moves.
Waking happens before contact: ``tool_distance`` exceeds how far a tool travels between two
checks. Everything here depends on the simulated state alone, so episodes stay reproducible.
"""

import dataclasses

import numpy as np
from pydrake.geometry import (
    Box,
    Capsule,
    CollisionFilterDeclaration,
    Convex,
    Cylinder,
    Ellipsoid,
    GeometrySet,
    Mesh,
    SceneGraph,
    SceneGraphInspector,
    Sphere,
)
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, ModelInstanceIndex, RigidBody

from scrapsort.scenario import SleepConfig


def _ShapeCorners(shape) -> np.ndarray:
    """Points (N x 3, geometry frame) whose convex hull contains the shape."""
    if isinstance(shape, (Convex, Mesh)):
        hull = shape.GetConvexHull()
        return np.array([hull.vertex(i) for i in range(hull.num_vertices())])
    if isinstance(shape, Sphere):
        half = np.full(3, shape.radius())
    elif isinstance(shape, Box):
        half = np.array([shape.width(), shape.depth(), shape.height()]) / 2
    elif isinstance(shape, Cylinder):
        half = np.array([shape.radius(), shape.radius(), shape.length() / 2])
    elif isinstance(shape, Capsule):
        half = np.array([shape.radius(), shape.radius(), shape.length() / 2 + shape.radius()])
    elif isinstance(shape, Ellipsoid):
        half = np.array([shape.a(), shape.b(), shape.c()])
    else:
        raise TypeError(f"no bounding volume for a {type(shape).__name__}")
    signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
    return signs * half


def BodyBoundingRadius(plant: MultibodyPlant, inspector: SceneGraphInspector,
                       body: RigidBody) -> float:
    """Radius of a sphere about the body origin that holds all its collision geometry, m."""
    radius = 0.0
    for geometry_id in plant.GetCollisionGeometriesForBody(body):
        X_BG = inspector.GetPoseInFrame(geometry_id)
        p_BV = X_BG.multiply(_ShapeCorners(inspector.GetShape(geometry_id)).T)
        radius = max(radius, float(np.linalg.norm(p_BV, axis=0).max()))
    return radius


def _Gaps(centers_a: np.ndarray, radii_a: np.ndarray, centers_b: np.ndarray,
          radii_b: np.ndarray) -> np.ndarray:
    """Gaps between bounding spheres (len(a) x len(b)), m; negative where they overlap."""
    distances = np.linalg.norm(centers_a[:, None, :] - centers_b[None, :, :], axis=2)
    return distances - radii_a[:, None] - radii_b[None, :]


def ChooseSleepers(*, asleep: np.ndarray, still_for: np.ndarray, moving: np.ndarray,
                   centers: np.ndarray, radii: np.ndarray, tool_centers: np.ndarray,
                   tool_radii: np.ndarray, config: SleepConfig,
                   tool_owners: np.ndarray | None = None) -> np.ndarray:
    """Which pieces sleep from now on.

    Args:
        asleep: Whether each piece sleeps now (N).
        still_for: How long each awake piece has been still, s (N; ignored for sleepers).
        moving: Whether each awake piece moves faster than ``config.linear_speed`` (N).
        centers, radii: The pieces' bounding spheres (N x 3, N), m.
        tool_centers, tool_radii: The tools' bounding spheres (M x 3, M), m.
        config: The thresholds.
        tool_owners: For each tool that may itself sleep (the brush), its index among the N
            bodies, else -1 (M); a tool does not keep itself awake.

    Returns:
        The new asleep flags (N): sleepers near a tool or a moving piece wake; awake pieces
        still for ``config.still_time`` with neither near fall asleep.
    """
    asleep = np.asarray(asleep, bool)
    near_tool = np.zeros(len(asleep), bool)
    if len(tool_radii):
        tool_gaps = _Gaps(centers, radii, tool_centers, tool_radii)
        if tool_owners is not None:
            owned = np.flatnonzero(np.asarray(tool_owners) >= 0)
            tool_gaps[np.asarray(tool_owners)[owned], owned] = np.inf
        near_tool = (tool_gaps < config.tool_distance).any(axis=1)
    movers = ~asleep & np.asarray(moving, bool)
    piece_gaps = _Gaps(centers, radii, centers, radii)
    np.fill_diagonal(piece_gaps, np.inf)
    near_mover = (piece_gaps[:, movers] < config.piece_distance).any(axis=1)
    disturbed = near_tool | near_mover
    falls_asleep = ~asleep & (np.asarray(still_for) >= config.still_time) & ~disturbed
    return (asleep & ~disturbed) | falls_asleep


@dataclasses.dataclass(frozen=True)
class SleepStatistics:
    """How much of the episode the pieces slept."""

    sleeping_fraction: float  # Mean share of the pieces asleep over the checks.
    wake_ups: int  # Times a sleeper was woken.


class PieceSleeper:
    """Locks and unlocks the pieces of one plant between simulator advances.

    The episode runner calls ``Update`` every ``config.check_interval`` of simulated time; the
    plant must be discrete (SAP or TAMSI) for locking.
    """

    def __init__(self, plant: MultibodyPlant, scene_graph: SceneGraph,
                 piece_bodies: list[RigidBody], tool_bodies: list[RigidBody],
                 static_bodies: list[RigidBody], config: SleepConfig,
                 sleeping_tools: list[RigidBody] = ()):
        """``sleeping_tools`` (the brush) sleep by the same rules as the pieces when idle."""
        inspector = scene_graph.model_inspector()
        self._plant = plant
        self._scene_graph = scene_graph
        self._num_pieces = len(piece_bodies)
        # The sleepers: the pieces first, then the tools that may sleep.
        self._pieces = list(piece_bodies) + list(sleeping_tools)
        tool_indices = {int(body.index()) for body in tool_bodies}
        self._tools = list(tool_bodies) + [body for body in sleeping_tools
                                           if int(body.index()) not in tool_indices]
        sleeper_indices = {int(body.index()): i for i, body in enumerate(self._pieces)}
        self._tool_owners = np.array([sleeper_indices.get(int(body.index()), -1)
                                      for body in self._tools], int)
        self._config = config
        self._radii = np.array([BodyBoundingRadius(plant, inspector, body)
                                for body in self._pieces])
        self._tool_radii = np.array([BodyBoundingRadius(plant, inspector, body)
                                     for body in self._tools])
        self._piece_geometries = [plant.GetCollisionGeometriesForBody(body)
                                  for body in self._pieces]
        self._static_geometries = GeometrySet(
            [geometry for body in static_bodies
             for geometry in plant.GetCollisionGeometriesForBody(body)])
        self._asleep = np.zeros(len(self._pieces), bool)
        self._still_since = np.full(len(self._pieces), np.nan)
        self._filter_id = None
        self._checks = 0
        self._asleep_sum = 0
        self._wake_ups = 0

    @property
    def asleep(self) -> np.ndarray:
        """Whether each piece sleeps now (the sleeping tools follow the pieces)."""
        return self._asleep.copy()

    def Statistics(self) -> SleepStatistics:
        """Over the pieces only."""
        fraction = (self._asleep_sum / (self._checks * self._num_pieces)
                    if self._checks and self._num_pieces else 0.0)
        return SleepStatistics(sleeping_fraction=float(fraction), wake_ups=self._wake_ups)

    def Update(self, root_context) -> None:
        """Puts still, undisturbed pieces to sleep and wakes the disturbed ones."""
        plant, config = self._plant, self._config
        plant_context = plant.GetMyMutableContextFromRoot(root_context)
        time = root_context.get_time()
        centers = np.array([plant.EvalBodyPoseInWorld(plant_context, body).translation()
                            for body in self._pieces])
        velocities = [plant.EvalBodySpatialVelocityInWorld(plant_context, body)
                      for body in self._pieces]
        linear = np.array([np.linalg.norm(v.translational()) for v in velocities])
        angular = np.array([np.linalg.norm(v.rotational()) for v in velocities])
        still = (linear < config.linear_speed) & (angular < config.angular_speed)
        self._still_since[~still] = np.nan
        self._still_since[still & np.isnan(self._still_since)] = time
        still_for = np.where(np.isnan(self._still_since), 0.0, time - self._still_since)
        tool_centers = np.array([plant.EvalBodyPoseInWorld(plant_context, body).translation()
                                 for body in self._tools]).reshape(-1, 3)
        asleep = ChooseSleepers(
            asleep=self._asleep, still_for=still_for, moving=linear > config.linear_speed,
            centers=centers, radii=self._radii, tool_centers=tool_centers,
            tool_radii=self._tool_radii, config=config, tool_owners=self._tool_owners)
        changed = asleep != self._asleep
        if changed.any():
            for index in np.flatnonzero(changed):
                body = self._pieces[index]
                if asleep[index]:
                    body.Lock(plant_context)
                else:
                    body.Unlock(plant_context)
                    self._still_since[index] = np.nan
                    self._wake_ups += 1
            self._asleep = asleep
            self._UpdateFilter(root_context)
        self._checks += 1
        self._asleep_sum += int(self._asleep[:self._num_pieces].sum())

    def WakeAll(self, root_context) -> None:
        """Unlocks every sleeper and restores all its contacts."""
        if not self._asleep.any():
            return
        plant_context = self._plant.GetMyMutableContextFromRoot(root_context)
        for index in np.flatnonzero(self._asleep):
            self._pieces[index].Unlock(plant_context)
            self._wake_ups += 1
        self._asleep[:] = False
        self._still_since[:] = np.nan
        self._UpdateFilter(root_context)

    def _UpdateFilter(self, root_context) -> None:
        manager = self._scene_graph.collision_filter_manager(
            self._scene_graph.GetMyMutableContextFromRoot(root_context))
        if self._filter_id is not None:
            manager.RemoveDeclaration(self._filter_id)
            self._filter_id = None
        if self._asleep.any():
            sleepers = GeometrySet([geometry for index in np.flatnonzero(self._asleep)
                                    for geometry in self._piece_geometries[index]])
            self._filter_id = manager.ApplyTransient(
                CollisionFilterDeclaration()
                .ExcludeWithin(sleepers)
                .ExcludeBetween(sleepers, self._static_geometries))


# The bodies that can touch pieces (the gripper, the arm's wrist, the brush) and the static
# workspace, by model instance and body name in the station's plant.
TOOL_BODIES = (("robotiq_2f85", None), ("brush", None), ("ur5", "wrist_2_link"),
               ("ur5", "wrist_3_link"))
STATIC_MODEL_INSTANCES = ("table", "tray", "brush_holder")
BIN_MODEL_PREFIX = "bin_"


def MakePieceSleeper(plant: MultibodyPlant, scene_graph: SceneGraph,
                     piece_body_indices: list[int], config: SleepConfig) -> PieceSleeper:
    """The sleeper of the station's pieces, with its tools and static workspace."""
    def Bodies(instance_name: str, body_name: str | None) -> list[RigidBody]:
        instance = plant.GetModelInstanceByName(instance_name)
        if body_name is not None:
            return [plant.GetBodyByName(body_name, instance)]
        return [plant.get_body(index) for index in plant.GetBodyIndices(instance)]

    tools = [body for instance, name in TOOL_BODIES for body in Bodies(instance, name)
             if plant.GetCollisionGeometriesForBody(body)]
    static_instances = list(STATIC_MODEL_INSTANCES) + [
        name for name in _ModelInstanceNames(plant) if name.startswith(BIN_MODEL_PREFIX)]
    static = [body for name in static_instances for body in Bodies(name, None)]
    pieces = [plant.get_body(BodyIndex(index)) for index in piece_body_indices]
    brush = Bodies("brush", None)
    brush_indices = {int(body.index()) for body in brush}
    tools = [body for body in tools if int(body.index()) not in brush_indices]
    return PieceSleeper(plant, scene_graph, pieces, tools, static, config, sleeping_tools=brush)


def _ModelInstanceNames(plant: MultibodyPlant) -> list[str]:
    return [plant.GetModelInstanceName(ModelInstanceIndex(index))
            for index in range(plant.num_model_instances())]
