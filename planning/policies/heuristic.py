"""The paper's engineered push-grasp baseline (the Remark of Sec. V-C).

It does not learn: it grasps a piece only when the piece is isolated (no other piece within
OracleConfig.isolation_clearance) and the open pads have room around it, closing across the
piece's principal axis at its centroid, or, when no isolated piece has room that way, at
another direction (ALTERNATIVE_DIRECTIONS: a piece along a wall is grasped along its length);
otherwise it pushes at random, from a uniformly chosen point on the pieces' boundaries in a
uniformly random direction, trying again until the push fits in the tray. Random pushes herd
the pieces against the walls, where none fits (the brush cannot get behind them); then it
pushes as the oracle does (``OraclePolicy.ClusterPush``: shifted clear of the wall, or landing
on the pieces), rather than stop with pieces in the tray.
"""

import numpy as np

from planning.actions import Action, GraspAction, PushAction
from planning.policies.base import Observation
from planning.policies.oracle import (
    FINGER_OUTER_BEYOND_PAD,
    PAD_HALF_LENGTH,
    FingersClearWalls,
    OraclePolicy,
)
from planning.policies.piece_geometry import (
    LocalMajorAxisAngle,
    NearestOtherDistances,
    PointsInRectangle,
    SeenPiece,
    SeePiecesInWorkspace,
)
from planning.policies.push_sampling import (
    BoundaryPoints,
    PushFits,
    PushFromContact,
    PushInsideTray,
    PushTowardWorkspaceCenter,
)
from scrapsort.scenario import MotionConfig, OracleConfig

# Free margin beyond a pad's ends (along the pad) that no other piece may enter, m.
PAD_END_MARGIN = 0.003
# The piece under the pads must be narrower than the opening by this much, m.
OPENING_MARGIN = 0.008
# Random pushes drawn before giving up on finding one that fits.
RANDOM_PUSH_TRIES = 100
# When no isolated piece can be grasped across its principal axis (the fingers would land on
# a wall or a neighbour), these directions are tried, in eighths of a half turn away from
# across; 4 closes along the piece. A piece lying along a wall is then grasped along its
# length instead of waiting for a push, which cannot get behind it.
ALTERNATIVE_DIRECTIONS = (1, -1, 2, -2, 3, -3, 4)


class HeuristicPolicy:
    """Grasp isolated pieces with room for the pads; otherwise push at random."""

    def __init__(self, oracle: OracleConfig, motion: MotionConfig):
        self._oracle = oracle
        self._motion = motion
        # The last resort when no random push fits (module docstring).
        self._cluster_pusher = OraclePolicy(oracle, motion)

    def __call__(self, observation: Observation, rng: np.random.Generator) -> Action | None:
        pieces = SeePiecesInWorkspace(observation.detections, observation.depth_image,
                                      observation.camera, observation.workspace,
                                      self._oracle.minimum_mask_pixels)
        if not pieces:
            return None
        grasp = self._IsolatedGrasp(pieces, observation)
        if grasp is not None:
            return grasp
        return self._RandomPush(pieces, observation, rng)

    def _IsolatedGrasp(self, pieces: list[SeenPiece],
                       observation: Observation) -> GraspAction | None:
        """A grasp at the centroid of the clearest isolated piece whose pads have room
        closing across its principal axis; with none, of the clearest one whose pads have
        room at another direction, the nearest to across first (ALTERNATIVE_DIRECTIONS); or
        None."""
        clearances = NearestOtherDistances(pieces)
        candidates = []  # (piece, the other pieces' points, across its principal axis).
        for index in np.argsort(-clearances, kind="stable"):
            if clearances[index] < self._oracle.isolation_clearance:
                break
            piece = pieces[index]
            others = [other.xy for i, other in enumerate(pieces) if i != index]
            major = LocalMajorAxisAngle(piece.xy, piece.centroid_xy, radius=np.inf)
            candidates.append((piece, np.vstack(others) if others else np.zeros((0, 2)),
                               float(np.arctan2(np.cos(major), -np.sin(major)))))  # + pi / 2.
        for turns in ((0,), ALTERNATIVE_DIRECTIONS):
            for piece, others_xy, across in candidates:
                center = piece.centroid_xy
                for turn in turns:
                    theta = float(np.arctan2(np.sin(across + turn * np.pi / 8),
                                             np.cos(across + turn * np.pi / 8)))
                    if self._PadsHaveRoom(piece, others_xy, center, theta, observation):
                        return GraspAction(x=float(center[0]), y=float(center[1]),
                                           theta=theta,
                                           target_bin=piece.detection.piece_class,
                                           confidence=1.0)
        return None

    def _PadsHaveRoom(self, piece: SeenPiece, others_xy: np.ndarray, center: np.ndarray,
                      theta: float, observation: Observation) -> bool:
        """Whether pads closing across theta at center land on free floor inside the tray.

        No other piece may lie under the open fingers or between them (each finger, pad and
        link, reaches FINGER_OUTER_BEYOND_PAD beyond its gripping face, and lands on what
        lies there), the piece must lie under the closing line (a bent piece's centroid may
        be off it) and fit between the open pads.
        """
        opening = self._motion.pregrasp_opening
        swept_half_length = opening / 2 + FINGER_OUTER_BEYOND_PAD
        if PointsInRectangle(others_xy, center, theta, swept_half_length,
                             PAD_HALF_LENGTH + PAD_END_MARGIN).any():
            return False
        closing = np.array([np.cos(theta), np.sin(theta)])
        under = PointsInRectangle(piece.xy, center, theta, swept_half_length, PAD_HALF_LENGTH)
        if not under.any():
            return False
        offsets = (piece.xy[under] - center) @ closing
        if np.max(np.abs(offsets)) > opening / 2 - OPENING_MARGIN:
            return False
        return bool(FingersClearWalls(center, theta, opening, observation.workspace))

    def _RandomPush(self, pieces: list[SeenPiece], observation: Observation,
                    rng: np.random.Generator) -> PushAction | None:
        """A push from a uniform boundary point in a uniform direction that fits the tray;
        else the first one drawn whose brush lands inside the tray (on a piece, in a dense
        pile), never on a wall; else a fitting push towards the tray's centre; else the
        oracle's push through a cluster, or None."""
        boundary = np.vstack([BoundaryPoints(piece, observation.depth_image, observation.camera)
                              for piece in pieces])
        all_xy = np.vstack([piece.xy for piece in pieces])
        inside = None
        if len(boundary):
            for _ in range(RANDOM_PUSH_TRIES):
                contact = boundary[int(rng.integers(len(boundary)))]
                push = PushFromContact(contact, float(rng.uniform(0.0, 2 * np.pi)))
                if PushFits(push, all_xy, observation.workspace, self._motion):
                    return push
                if inside is None and PushInsideTray(push, observation.workspace, self._motion):
                    inside = push
        if inside is not None:
            return inside
        toward_center = PushTowardWorkspaceCenter(pieces, observation.depth_image,
                                                  observation.camera, observation.workspace,
                                                  self._motion, rng)
        if toward_center is not None:
            return toward_center
        return self._cluster_pusher.ClusterPush(pieces, observation, rng)
