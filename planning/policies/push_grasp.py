"""The learned push-grasp policy of the paper's Alg. 2.

1. (x, y, theta), r_hat <- GN(I_RGB, I_D, C): the Grasp Network's best grasp on the heightmap.
2. If r_hat < 0.6, or r_hat < 0.8 and the last grasp failed (both thresholds from
   PushGraspConfig): push. Candidates are contact points sampled uniformly on the pieces'
   boundaries (mask boundary pixels projected to the world), each pushing towards its piece's
   centre; one of those that fit in the tray (the brush lands on free floor, the sweep ends
   inside) is chosen at random; with none (a dense pile), one whose brush lands on a piece
   but inside the tray; with none, a fitting push towards the tray's centre from the far side
   of a piece. With none either (a piece in a corner, where no sweep gets behind it) the
   policy grasps if it has a grasp, else does nothing: a brush landing on a wall is knocked
   out of the pads, which would end the episode anyway.
3. Otherwise grasp at (x, y, theta) (with ``fit_pregrasp_opening``, the default, the pads opened
   only as wide as the piece between them needs; with ``grasp_below_top``, the default, closed
   that far below the piece's seen top, not at the floor, so that a piece lying on another
   is lifted without it) and carry the piece to the bin of the class of
   the masks the pads close over (the paper takes the mask under (x, y), but the network may aim
   at the floor beside a piece, whose nearest mask can be another piece's); where the closing
   region shows none, the class of the nearest heightmap cell that shows one.

"Best" in step 1 is over the grasps the station can make (planning/gn/grasp_mask.py): the
open fingers clear the tray walls, which the heightmap does not show; a grasp that failed
on the unchanged scene is not repeated; (``single_piece_grasps``) the pads close over
exactly one detected piece; and (``clear_finger_landing``, off by default) the open fingers
land on free floor, not on a piece. With none left, the policy pushes. Of the grasps left, it
prefers (``prefer_class_score``, 0.95 by default) those over pieces the detector is sure of
the class of, then (``other_class_clearance``, off by default) those whose piece lies apart
from every piece of the other class, then (``inner_grip_margin``, off by default) those whose
middle lies inside a piece, then
(``centred_grip_reach``) those whose piece lies on the closing axis near the middle, then
(``balanced_grip_reach``, off by default) those whose closing axis passes near the piece's
centroid, then (``minimum_grip_chord``) those where the piece is wide enough across the
pads' middles not to be a thin pinch, which the pads hold weakly.
"""

import functools
from typing import Protocol

import numpy as np

from planning.actions import Action, GraspAction, PushAction
from planning.gn.config import GraspNetworkConfig
from planning.gn.grasp_mask import (
    ApartFromOtherClassMask,
    BestAllowedGrasp,
    BestGraspLandingOnFloor,
    ClassClosedOver,
    ExclusionMask,
    FingerLandingMask,
    FittedOpening,
    FittedWallClearMask,
    GapsToOtherClass,
    InnerGripMask,
    InstanceClosedOver,
    PiecesClosedOver,
    SureClassMask,
    TopClosedOver,
    WallClearMask,
)
from planning.gn.heightmap import Heightmap, HeightmapFromObservation
from planning.gn.network import GraspPrediction, RotationAngles
from planning.policies.base import Observation
from planning.policies.piece_geometry import SeenPiece, SeePiecesInWorkspace
from planning.policies.push_sampling import (
    BoundaryPoints,
    PushFits,
    PushFromContact,
    PushInsideTray,
    PushTowardWorkspaceCenter,
)
from scrapsort.scenario import MotionConfig, PushGraspConfig

# A contact point nearer its piece's centre than this has no push direction, m.
MINIMUM_CONTACT_TO_CENTER = 1e-4


class GraspPredictor(Protocol):
    """What the policy needs of a Grasp Network (GraspNetwork, or a stand-in in tests)."""

    config: GraspNetworkConfig
    classes: tuple[str, ...]

    def Predict(self, heightmap: Heightmap) -> GraspPrediction: ...


def ChoosesPush(confidence: float, last_grasp_failed: bool, config: PushGraspConfig) -> bool:
    """Alg. 2, line 2: whether to push rather than grasp."""
    return (confidence < config.push_below_confidence
            or (last_grasp_failed and confidence < config.push_below_confidence_after_failure))


class PushGraspPolicy:
    """Alg. 2: the Grasp Network's grasp when it is confident enough, else a sampled push."""

    def __init__(self, network: GraspPredictor, config: PushGraspConfig, motion: MotionConfig):
        self._network = network
        self._config = config
        self._motion = motion

    def __call__(self, observation: Observation, rng: np.random.Generator) -> Action | None:
        pieces = SeePiecesInWorkspace(observation.detections, observation.depth_image,
                                      observation.camera, observation.workspace,
                                      self._config.minimum_mask_pixels)
        if not pieces:
            return None
        network_config = self._network.config
        heightmap = HeightmapFromObservation(
            observation, self._network.classes, network_config.heightmap_size,
            network_config.pixel_size)
        prediction = self.BestGrasp(self._network.Predict(heightmap), heightmap, observation)
        if prediction is None or ChoosesPush(prediction.confidence,
                                             observation.last_grasp_failed, self._config):
            push = self.SamplePush(pieces, observation, rng)
            if push is not None or prediction is None:
                return push  # Without a push that fits, the grasp after all.
        point = np.array([prediction.x, prediction.y])
        target_bin = (ClassClosedOver(heightmap, prediction.theta, prediction.row,
                                      prediction.column, self._motion.pregrasp_opening)
                      or heightmap.ClassAt(point))
        if target_bin is None:
            # The heightmap shows no detection of the network's classes: fall back to the
            # class of the piece nearest the point.
            nearest = min(pieces, key=lambda piece: float(
                np.min(np.linalg.norm(piece.xy - point, axis=1))))
            target_bin = nearest.detection.piece_class
        opening = None
        if self._config.fit_pregrasp_opening:
            opening = self.Opening(heightmap, prediction.theta, prediction.row,
                                   prediction.column)
        closed_over = InstanceClosedOver(heightmap, prediction.theta, prediction.row,
                                         prediction.column, self._motion.pregrasp_opening)
        fingertip_height = self._FingertipHeightOver(heightmap, prediction.theta,
                                                     prediction.row, prediction.column,
                                                     closed_over)
        return GraspAction(x=prediction.x, y=prediction.y, theta=prediction.theta,
                           target_bin=target_bin, confidence=prediction.confidence,
                           opening=opening,
                           class_score=(None if closed_over is None else
                                        observation.detections[closed_over].score),
                           fingertip_height=fingertip_height,
                           other_class_gap=(None if closed_over is None else
                                            GapsToOtherClass(heightmap).get(closed_over)))

    def Opening(self, heightmap: Heightmap, theta: float, row: int, column: int) -> float:
        """The pads' opening for the descent of a grasp at (row, column) across ``theta``:
        fitted to the piece between them (``fit_pregrasp_opening``), else the pre-grasp one."""
        if not self._config.fit_pregrasp_opening:
            return self._motion.pregrasp_opening
        return FittedOpening(heightmap, theta, row, column, self._motion.pregrasp_opening,
                             self._config.fitted_opening_clearance)

    def FingertipHeight(self, heightmap: Heightmap, theta: float, row: int,
                        column: int) -> float | None:
        """How far above the floor the fingertips stop for a grasp at (row, column) across
        ``theta``: ``grasp_below_top`` below the top of the piece the pads close over
        (TopClosedOver), never under motion.fingertip_clearance; None (the motion's
        clearance) with ``grasp_below_top`` off or no piece between the pads."""
        if self._config.grasp_below_top <= 0.0:
            return None
        instance = InstanceClosedOver(heightmap, theta, row, column,
                                      self._motion.pregrasp_opening)
        return self._FingertipHeightOver(heightmap, theta, row, column, instance)

    def _FingertipHeightOver(self, heightmap: Heightmap, theta: float, row: int, column: int,
                             instance: int | None) -> float | None:
        """FingertipHeight, given the detection the pads close over (InstanceClosedOver)."""
        if self._config.grasp_below_top <= 0.0:
            return None
        opening = self._motion.pregrasp_opening
        top = (None if instance is None
               else TopClosedOver(heightmap, theta, row, column, opening, instance))
        if top is None:
            return None
        return max(self._motion.fingertip_clearance, top - self._config.grasp_below_top)

    def _FingertipOrClearance(self, heightmap: Heightmap, theta: float, row: int,
                              column: int) -> float:
        height = self.FingertipHeight(heightmap, theta, row, column)
        return self._motion.fingertip_clearance if height is None else height

    def BestGrasp(self, prediction: GraspPrediction, heightmap: Heightmap,
                  observation: Observation) -> GraspPrediction | None:
        """The network's best grasp that clears the walls (with ``walls_at_fitted_opening``,
        open by its fitted opening), has not failed on this scene,
        (with ``single_piece_grasps``) closes over exactly one piece and (with
        ``clear_finger_landing``) lands its fingers on free floor; of those, the ones away from
        the grasps that failed in the last ``avoid_recent_failures`` actions, if any; of those
        the ones whose pads close over no detection scored under ``prefer_class_score``, if
        any; of those the ones whose pads close over no detection within
        ``other_class_clearance`` of one of another class, if any; of those
        the ones whose middle lies ``inner_grip_margin`` inside a piece, if any; of those the
        ones whose piece lies on the axis within ``centred_grip_reach`` of the grasp's
        middle, if any; of those the ones whose axis passes within ``balanced_grip_reach`` of
        the piece's centroid, if any; of those the ones whose pads close where the piece is at least
        ``minimum_grip_chord`` across, if any; and (``prefer_fitted_landing``) the best of
        those whose fingers land on free floor at the opening and the fingertips' height the
        grasp descends with (passing over what stands lower), if any."""
        config = self._config
        angles = RotationAngles(self._network.config)
        allowed = ExclusionMask(heightmap, angles, observation.failed_grasps_on_scene,
                                config.failed_grasp_exclusion_radius,
                                config.failed_grasp_exclusion_angle)
        closed = None
        if config.single_piece_grasps or config.centred_grip_reach > 0.0 \
                or config.minimum_grip_chord > 0.0 or config.balanced_grip_reach > 0.0:
            closed = PiecesClosedOver(heightmap, angles, self._motion.pregrasp_opening,
                                      config.centred_grip_reach or None,
                                      config.balanced_grip_reach or None)
        if config.single_piece_grasps:
            allowed &= closed.single_piece
        if config.clear_finger_landing:
            allowed &= FingerLandingMask(heightmap, angles, self._motion.pregrasp_opening)
        walls = WallClearMask(heightmap, angles, observation.workspace,
                              self._motion.pregrasp_opening)
        if config.fit_pregrasp_opening and config.walls_at_fitted_opening:
            walls |= FittedWallClearMask(heightmap, angles, observation.workspace,
                                         self._motion.pregrasp_opening,
                                         config.fitted_opening_clearance, allowed & ~walls)
        allowed &= walls
        if config.avoid_recent_failures > 0:
            since = observation.action_index - config.avoid_recent_failures
            recent = tuple((x, y, theta) for index, x, y, theta in observation.failed_grasps
                           if index >= since)
            away = allowed & ExclusionMask(heightmap, angles, recent,
                                           config.recent_failure_radius, np.pi / 2)
            if away.any():
                allowed = away  # A preference: with nothing else, the failed place again.
        if config.prefer_class_score > 0.0:
            sure = allowed & SureClassMask(
                heightmap, angles, self._motion.pregrasp_opening,
                [detection.score for detection in observation.detections],
                config.prefer_class_score)
            if sure.any():
                allowed = sure  # A preference: an unsure piece is still grasped last.
        if config.other_class_clearance > 0.0:
            apart = allowed & ApartFromOtherClassMask(
                heightmap, angles, self._motion.pregrasp_opening, config.other_class_clearance)
            if apart.any():
                allowed = apart  # A preference: a piece in a mixed heap is still grasped.
        if config.inner_grip_margin > 0.0:
            inner = allowed & InnerGripMask(heightmap, angles, config.inner_grip_margin)
            if inner.any():
                allowed = inner  # A preference, as the two below.
        if config.centred_grip_reach > 0.0:
            centred = allowed & closed.centred
            if centred.any():
                allowed = centred  # A preference: an off-centre grasp still beats none.
        if config.balanced_grip_reach > 0.0:
            balanced = allowed & closed.balanced
            if balanced.any():
                allowed = balanced  # A preference: a grasp by one end still beats none.
        if config.minimum_grip_chord > 0.0:
            wide = allowed & (closed.chord >= config.minimum_grip_chord)
            if wide.any():
                allowed = wide  # A preference: a thin pinch still beats no grasp.
        if config.prefer_fitted_landing:
            return BestGraspLandingOnFloor(
                prediction, allowed, heightmap, self._network.config,
                functools.partial(self.Opening, heightmap),
                functools.partial(self._FingertipOrClearance, heightmap))
        return BestAllowedGrasp(prediction, allowed, heightmap, self._network.config)

    def SamplePush(self, pieces: list[SeenPiece], observation: Observation,
                   rng: np.random.Generator) -> PushAction | None:
        """Alg. 2's SAMPLEPUSH: from a random boundary point towards its piece's centre, among
        the candidates that fit the tray, else those that land inside it (on a piece); with
        none, a fitting push towards the tray's centre (PushTowardWorkspaceCenter); None if
        there is none either."""
        contacts, centers = [], []
        for piece in pieces:
            boundary = BoundaryPoints(piece, observation.depth_image, observation.camera)
            distances = np.linalg.norm(boundary - piece.centroid_xy, axis=1)
            far = distances > MINIMUM_CONTACT_TO_CENTER
            contacts.append(boundary[far])
            centers.append(np.repeat(piece.centroid_xy[None], int(far.sum()), axis=0))
        contacts, centers = np.vstack(contacts), np.vstack(centers)
        all_xy = np.vstack([piece.xy for piece in pieces])
        chosen = rng.choice(len(contacts), size=min(self._config.push_candidates,
                                                    len(contacts)), replace=False)
        candidates = []
        for index in chosen:
            direction = centers[index] - contacts[index]
            candidates.append(PushFromContact(contacts[index],
                                              float(np.arctan2(direction[1], direction[0]))))
        fitting = [push for push in candidates
                   if PushFits(push, all_xy, observation.workspace, self._motion)]
        if fitting:
            return fitting[int(rng.integers(len(fitting)))]
        # In a dense pile the brush may have to land on a piece; never on a wall.
        inside = [push for push in candidates
                  if PushInsideTray(push, observation.workspace, self._motion)]
        if inside:
            return inside[int(rng.integers(len(inside)))]
        return PushTowardWorkspaceCenter(pieces, observation.depth_image, observation.camera,
                                         observation.workspace, self._motion, rng)
