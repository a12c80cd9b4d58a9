"""The oracle policy: ground-truth masks and classes, geometric grasp and push choices.

It grasps an isolated piece across the local principal axis of its mask, at the visible point
nearest the piece's centroid, when the pads have room to land; otherwise it pushes the largest
cluster of touching pieces apart with the brush, sweeping through its middle.
"""

import dataclasses

import numpy as np

from planning.actions import Action, GraspAction, PushAction
from planning.policies.base import Observation, WorkspaceBounds
from planning.policies.piece_geometry import (
    ClusterPieces,
    LocalMajorAxisAngle,
    NearestOtherDistances,
    PointsInRectangle,
    SeenPiece,
    SeePiecesInWorkspace,
)
from scrapsort.scenario import MotionConfig, OracleConfig

# The 2F-85 pad footprint on the tray: 22 mm along the piece, 6 mm thick, m.
PAD_HALF_LENGTH = 0.011
PAD_THICKNESS = 0.006
# How far a finger's outer face (its link, models/robotiq_2f85/robotiq_2f85.sdf) lies beyond
# its pad's gripping face along the closing axis, m: the open fingers span opening + 2 x this.
FINGER_OUTER_BEYOND_PAD = 0.018
# Gap kept between the open fingers' footprint and the tray's inner walls, m. A finger that
# lands on a wall top stops the descent and the closing: a collision.
WALL_CLEARANCE = 0.003
# The brush block's footprint: 30 mm along the sweep, 100 mm across, m.
BRUSH_HALF_THICKNESS = 0.015
BRUSH_HALF_WIDTH = 0.05
# Candidate grasp angles tried around the preferred one, rad.
GRASP_ANGLE_OFFSETS = np.deg2rad([0, 15, -15, 30, -30, 45, -45, 60, -60, 75, -75, 90])


def FingersClearWalls(xy, theta: float, opening: float, workspace: WorkspaceBounds):
    """Whether fingers open by ``opening`` across ``theta`` over each point xy (..., 2) stay
    WALL_CLEARANCE inside the tray's inner walls.

    The fingers' footprint spans the opening plus each finger's outer face
    (FINGER_OUTER_BEYOND_PAD) along the closing axis, and a pad's length across it.
    """
    along = opening / 2 + FINGER_OUTER_BEYOND_PAD
    cos, sin = abs(np.cos(theta)), abs(np.sin(theta))
    reach_x = along * cos + PAD_HALF_LENGTH * sin
    reach_y = along * sin + PAD_HALF_LENGTH * cos
    offset = np.abs(np.asarray(xy, dtype=float) - np.asarray(workspace.center, dtype=float))
    limit = workspace.half_width - WALL_CLEARANCE
    return (offset[..., 0] + reach_x <= limit) & (offset[..., 1] + reach_y <= limit)


# Gap kept between the brush block's footprint and the tray's inner walls over a sweep, m.
BRUSH_WALL_CLEARANCE = 0.005


def FitSweepInsideTray(run_up: np.ndarray, end: np.ndarray, theta: float,
                       workspace: WorkspaceBounds) -> np.ndarray | None:
    """The shift (x, y) that brings a sweep from ``run_up`` to ``end`` along ``theta`` inside
    the tray, the brush block's footprint (30 mm along the sweep, 100 mm across, turned by
    theta) BRUSH_WALL_CLEARANCE clear of the walls from landing to end; zero if it is inside
    already, None if no shift fits it (a sweep longer than the room it has)."""
    cos, sin = abs(np.cos(theta)), abs(np.sin(theta))
    reach = np.array([BRUSH_HALF_THICKNESS * cos + BRUSH_HALF_WIDTH * sin,
                      BRUSH_HALF_THICKNESS * sin + BRUSH_HALF_WIDTH * cos])
    center = np.asarray(workspace.center, float)
    low = center - workspace.half_width + reach + BRUSH_WALL_CLEARANCE
    high = center + workspace.half_width - reach - BRUSH_WALL_CLEARANCE
    first, last = np.minimum(run_up, end), np.maximum(run_up, end)
    if np.any(last - first > high - low):
        return None
    shift = np.maximum(low - first, 0.0) - np.maximum(last - high, 0.0)
    return np.where(np.abs(shift) < 1e-9, 0.0, shift)  # A rounding error is no shift.


@dataclasses.dataclass(frozen=True)
class GraspCriteria:
    """How demanding a grasp check is: the widest section, and whether bends are refused."""

    maximum_section_half_width: float
    check_bend: bool


@dataclasses.dataclass(frozen=True)
class GraspCandidate:
    piece_index: int
    point: np.ndarray
    theta: float
    clearance: float


# Gaps between neighbouring points wider than this split a piece into separate sections, m.
SECTION_GAP = 0.003
# The widest section the oracle closes on, m: a tube (up to about 18 mm across when crushed)
# but not a tube with a fin sticking out, whose fin a descending pad would land on.
MAXIMUM_SECTION_HALF_WIDTH = 0.012
# How much nearer a pad the section's ends may be than its middle, m: more, and the pad would
# close into the inside of a bend and wedge there.
MAXIMUM_SECTION_CURVATURE = 0.0015
# Grasp points tried per piece, at least this far apart, m.
MAXIMUM_GRASP_POINTS = 8
GRASP_POINT_SPACING = 0.006


def _IsOneSection(offsets: np.ndarray, maximum_half_width: float) -> bool:
    """Whether points at these offsets along the closing axis form one section around 0."""
    if len(offsets) == 0:
        return False
    ordered = np.sort(offsets)
    gaps = np.flatnonzero(np.diff(ordered) > SECTION_GAP)
    return len(gaps) == 0 and ordered[0] > -maximum_half_width and ordered[-1] < maximum_half_width


class OraclePolicy:
    """Grasp isolated pieces, push clusters apart; reads ground-truth detections."""

    def __init__(self, oracle: OracleConfig, motion: MotionConfig):
        self._oracle = oracle
        self._motion = motion

    def __call__(self, observation: Observation, rng: np.random.Generator) -> Action | None:
        pieces = SeePiecesInWorkspace(observation.detections, observation.depth_image,
                                      observation.camera, observation.workspace,
                                      self._oracle.minimum_mask_pixels)
        if not pieces:
            return None
        candidate = self._BestGrasp(pieces, observation)
        if candidate is not None:
            piece = pieces[candidate.piece_index]
            return GraspAction(x=float(candidate.point[0]), y=float(candidate.point[1]),
                               theta=candidate.theta,
                               target_bin=piece.detection.piece_class, confidence=1.0)
        return self.ClusterPush(pieces, observation, rng)

    def _BestGrasp(self, pieces: list[SeenPiece],
                   observation: Observation) -> GraspCandidate | None:
        """The first grasp found, strict criteria before relaxed ones, clearest piece first."""
        clearances = NearestOtherDistances(pieces)
        all_xy = np.vstack([piece.xy for piece in pieces])
        isolated = [int(i) for i in np.argsort(-clearances)
                    if clearances[i] >= self._oracle.isolation_clearance]
        opening = self._motion.pregrasp_opening
        for criteria in (GraspCriteria(MAXIMUM_SECTION_HALF_WIDTH, check_bend=True),
                         GraspCriteria(opening / 2 - 0.008, check_bend=True),
                         GraspCriteria(opening / 2 - 0.008, check_bend=False)):
            for index in isolated:
                candidate = self._GraspOnPiece(index, pieces[index], all_xy, observation,
                                               float(clearances[index]), criteria)
                if candidate is not None:
                    return candidate
        return None

    def _GraspOnPiece(self, index: int, piece: SeenPiece, all_xy: np.ndarray,
                      observation: Observation, clearance: float,
                      criteria: GraspCriteria) -> GraspCandidate | None:
        """A grasp whose pads land on free floor and close on one section meeting criteria.

        Grasp points are tried from the piece's centroid outwards; at each, the pads close
        across the local major axis, or up to 90 degrees off it.
        """
        opening = self._motion.pregrasp_opening
        order = np.argsort(np.linalg.norm(piece.xy - piece.centroid_xy, axis=1))
        tried: list[np.ndarray] = []
        for point in piece.xy[order]:
            if len(tried) == MAXIMUM_GRASP_POINTS:
                break
            if any(np.linalg.norm(point - other) < GRASP_POINT_SPACING for other in tried):
                continue
            tried.append(point)
            major = LocalMajorAxisAngle(piece.xy, point, radius=0.015)
            for offset in GRASP_ANGLE_OFFSETS:
                theta = major + np.pi / 2 + offset  # The pads close across the major axis.
                if self._PadsFit(point, theta, all_xy, observation, opening, criteria):
                    return GraspCandidate(piece_index=index, point=point,
                                          theta=float(np.arctan2(np.sin(theta), np.cos(theta))),
                                          clearance=clearance)
        return None

    @staticmethod
    def _PadsFit(point: np.ndarray, theta: float, all_xy: np.ndarray,
                 observation: Observation, opening: float, criteria: GraspCriteria) -> bool:
        """Whether pads closing across theta at point meet one straight, narrow section.

        What lies in the pads' swept path and under the open fingers (each finger, pad and
        link, reaches FINGER_OUTER_BEYOND_PAD beyond its gripping face and lands on what lies
        there) must be one contiguous section around the grasp point (no second arm of a
        bent piece, no fin, no neighbour for a pad to close or a finger to land on),
        narrower than the criteria's half width on each side, and (if the criteria check
        bends) straight along the pads: the inside of a bend would wedge a pad.
        """
        closing = np.array([np.cos(theta), np.sin(theta)])
        along = np.array([-closing[1], closing[0]])
        swept = PointsInRectangle(all_xy, point, theta, opening / 2 + FINGER_OUTER_BEYOND_PAD,
                                  PAD_HALF_LENGTH + 0.003)
        offsets = (all_xy[swept] - point) @ closing
        if not _IsOneSection(offsets, maximum_half_width=criteria.maximum_section_half_width):
            return False
        positions = (all_xy[swept] - point) @ along
        slices = (positions < -PAD_HALF_LENGTH / 2, np.abs(positions) <= PAD_HALF_LENGTH / 4,
                  positions > PAD_HALF_LENGTH / 2)
        if criteria.check_bend and all(mask.any() for mask in slices):
            for side in (-1.0, 1.0):
                # Where each pad first touches, from its ends to its middle: if the ends touch
                # well before the middle, the pad closes into a concave bend and wedges there.
                start, middle, end = (float(np.max(side * offsets[mask])) for mask in slices)
                if (start + end) / 2 - middle > MAXIMUM_SECTION_CURVATURE:
                    return False
        return bool(FingersClearWalls(point, theta, opening, observation.workspace))

    def ClusterPush(self, pieces: list[SeenPiece], observation: Observation,
                    rng: np.random.Generator) -> PushAction | None:
        """Sweep through the largest cluster from a free start point, towards the tray.

        After pushes that moved nothing (a cluster wedged in a corner), the next cluster in
        size order is pushed, or the next of the fallback pushes, so the oracle does not
        repeat a push that failed. A cluster with no push whose brush stays clear of the
        walls gives way to the next; None if no cluster has one.
        """
        clusters = ClusterPieces(pieces, link_distance=self._oracle.isolation_clearance)
        stuck = observation.pushes_without_effect
        all_xy = np.vstack([piece.xy for piece in pieces])
        for offset in range(len(clusters)):
            cluster = clusters[(stuck + offset) % len(clusters)]
            cluster_xy = np.vstack([pieces[i].xy for i in cluster])
            valid, fallback = self._ClusterPushes(cluster_xy, all_xy, observation.workspace)
            if valid:
                return valid[int(rng.integers(len(valid)))]
            if fallback:
                # Unshifted ones first, then those ending nearest the tray's middle; after
                # pushes that moved nothing, the next in turn (the scene is as it was, so the
                # failed one is not redone).
                ranked = sorted(fallback, key=lambda item: (-item[0], -item[1]))
                return ranked[stuck % len(ranked)][2]
        return None

    def _ClusterPushes(self, cluster_xy: np.ndarray, all_xy: np.ndarray,
                       workspace: WorkspaceBounds) -> tuple[list, list]:
        """The pushes at a cluster, in 24 directions, whose brush comes down inside the tray
        and ends its sweep there, clear of the walls (FitSweepInsideTray: landing on a wall
        knocks the brush out of the pads, and a sweep run into a wall turns it in them).

        Returns the valid pushes (from just behind the cluster, the brush landing on free
        floor, the sweep 1 cm short of the walls' margin) and the fallbacks as (unshifted,
        minus the end's distance to the tray's middle, push): those whose brush lands on a
        piece, and those shifted clear of a wall the cluster lies against (it has no room
        behind it there).
        """
        center = cluster_xy.mean(axis=0)
        length = self._motion.push_length
        valid, fallback = [], []
        for angle in np.linspace(0, 2 * np.pi, 24, endpoint=False):
            direction = np.array([np.cos(angle), np.sin(angle)])
            behind = float(np.max((center - cluster_xy) @ direction))
            start = center - (behind + BRUSH_HALF_THICKNESS + 0.008) * direction
            run_up = start - self._motion.push_run_up * direction
            shift = FitSweepInsideTray(run_up, start + length * direction, angle, workspace)
            if shift is None:
                continue
            start, run_up = start + shift, run_up + shift
            end = start + length * direction
            unshifted = not shift.any()
            landing = PointsInRectangle(all_xy, run_up, angle, BRUSH_HALF_THICKNESS + 0.005,
                                        BRUSH_HALF_WIDTH + 0.005)
            push = PushAction(x=float(start[0]), y=float(start[1]), theta=float(angle))
            # The swept area (the block from its start to the sweep's end) must reach the
            # cluster: a shift can take the sweep off it.
            swept = PointsInRectangle(cluster_xy, (start + end) / 2, angle,
                                      length / 2 + BRUSH_HALF_THICKNESS, BRUSH_HALF_WIDTH)
            if not swept.any():
                continue
            if (unshifted and not landing.any()
                    and workspace.Contains(end, margin=BRUSH_HALF_WIDTH + 0.01)[0]):
                valid.append(push)
            else:
                toward_center = -np.linalg.norm(end - np.array(workspace.center))
                fallback.append((unshifted, toward_center, push))
        return valid, fallback
