"""Pushes that start at a piece's boundary: contact points, brush placement, feasibility.

Shared by the push-grasp policy of Alg. 2 (pushes towards a piece's centre) and the engineered
baseline (pushes in random directions). A push's (x, y) is where the brush's centre starts the
sweep; it is placed so that the brush's leading face starts just short of the contact point.
"""

import numpy as np
from scipy import ndimage

from perception.camera_geometry import CameraModel
from planning.actions import PushAction
from planning.policies.base import WorkspaceBounds
from planning.policies.oracle import BRUSH_HALF_THICKNESS, BRUSH_HALF_WIDTH
from planning.policies.piece_geometry import PointsInRectangle, SeenPiece
from scrapsort.scenario import MotionConfig

# Gap between the brush's leading face and the contact point at the sweep's start, m.
CONTACT_GAP = 0.005
# Margins from the tray walls, m: the brush where it lands (run-up point) and where the sweep
# ends, as the oracle keeps them.
LANDING_WALL_MARGIN = BRUSH_HALF_WIDTH
END_WALL_MARGIN = BRUSH_HALF_WIDTH + 0.01
# Margin around the brush's footprint that must be free of pieces where it lands, m.
LANDING_CLEARANCE = 0.005


def BoundaryPoints(piece: SeenPiece, depth_image: np.ndarray,
                   camera: CameraModel) -> np.ndarray:
    """World (x, y) (N x 2) of the piece's mask boundary pixels that have a valid depth."""
    mask = np.asarray(piece.detection.mask, bool)
    boundary = mask & ~ndimage.binary_erosion(mask)
    v, u = np.nonzero(boundary)
    depth = np.asarray(depth_image, dtype=float).reshape(depth_image.shape[:2])[v, u]
    valid = np.isfinite(depth) & (depth > 0)
    if not valid.any():
        return np.zeros((0, 2))
    return camera.PixelsToWorld(u[valid], v[valid], depth[valid])[:, :2]


def PushFromContact(contact_xy: np.ndarray, angle: float) -> PushAction:
    """The push along angle whose brush starts its sweep just short of contact_xy."""
    direction = np.array([np.cos(angle), np.sin(angle)])
    start = np.asarray(contact_xy, float) - (BRUSH_HALF_THICKNESS + CONTACT_GAP) * direction
    return PushAction(x=float(start[0]), y=float(start[1]), theta=float(angle))


def RunUpAndEnd(push: PushAction, motion: MotionConfig) -> tuple[np.ndarray, np.ndarray]:
    """Where the brush lands (the run-up point) and where its sweep ends, world (x, y)."""
    direction = np.array([np.cos(push.theta), np.sin(push.theta)])
    start = np.array([push.x, push.y])
    return start - motion.push_run_up * direction, start + motion.push_length * direction


def PushInsideTray(push: PushAction, workspace: WorkspaceBounds,
                   motion: MotionConfig) -> bool:
    """Whether the brush lands inside the tray, clear of the walls, and ends its sweep inside
    it (a brush landing on a wall is knocked out of the pads)."""
    run_up, end = RunUpAndEnd(push, motion)
    return bool(workspace.Contains(run_up, margin=LANDING_WALL_MARGIN)[0]
                and workspace.Contains(end, margin=END_WALL_MARGIN)[0])


def PushFits(push: PushAction, all_xy: np.ndarray, workspace: WorkspaceBounds,
             motion: MotionConfig) -> bool:
    """Whether the brush lands on free floor inside the tray and ends its sweep inside it."""
    if not PushInsideTray(push, workspace, motion):
        return False
    run_up, _ = RunUpAndEnd(push, motion)
    landing = PointsInRectangle(all_xy, run_up, push.theta,
                                BRUSH_HALF_THICKNESS + LANDING_CLEARANCE,
                                BRUSH_HALF_WIDTH + LANDING_CLEARANCE)
    return not landing.any()


def PushTowardWorkspaceCenter(pieces: list[SeenPiece], depth_image: np.ndarray,
                              camera: CameraModel, workspace: WorkspaceBounds,
                              motion: MotionConfig,
                              rng: np.random.Generator) -> PushAction | None:
    """The last resort: a push that fits the tray, towards the tray's centre, from the far
    side of a piece (pieces in random order); None if no piece has one.

    A push that does not fit lands the brush on a wall or on a piece, which can knock it out
    of the pads and end the episode. A piece in a corner, nearer both walls than the brush's
    half width, has none: no sweep can get behind it.
    """
    all_xy = np.vstack([piece.xy for piece in pieces])
    for index in rng.permutation(len(pieces)):
        piece = pieces[index]
        direction = np.array(workspace.center) - piece.centroid_xy
        if np.linalg.norm(direction) < 1e-9:
            continue
        boundary = BoundaryPoints(piece, depth_image, camera)
        if len(boundary) == 0:
            continue
        contact = boundary[int(np.argmin((boundary - piece.centroid_xy) @ direction))]
        push = PushFromContact(contact, float(np.arctan2(direction[1], direction[0])))
        if PushFits(push, all_xy, workspace, motion):
            return push
    return None
