"""Which of the Grasp Network's grasps the push-grasp policy may take (gn/grasp_mask.py)."""

import dataclasses

import numpy as np
import pytest
from gn_scenes import (
    CLASSES,
    CU_PIECE,
    CUAL_PIECE,
    FLOOR_DEPTH,
    TINY,
    WORKSPACE,
    RectangleCenter,
    SceneObservation,
    StubNetwork,
)

from planning.actions import GraspAction, PushAction
from planning.gn.config import CONFIGS
from planning.gn.grasp_mask import (
    ApartFromOtherClassMask,
    BalancedGripMask,
    CentredGripMask,
    ClosingRegionKernel,
    ExclusionMask,
    GapsToOtherClass,
    InnerGripMask,
    InstanceClosedOver,
    InstancesNearOtherClass,
    SinglePieceMask,
    SureClassMask,
    TopClosedOver,
    WallClearMask,
    WideGripMask,
)
from planning.gn.heightmap import HeightmapFromObservation
from planning.policies.push_grasp import PushGraspPolicy
from scrapsort.scenario import MotionConfig, PushGraspConfig


def test_wall_clear_mask_keeps_the_open_fingers_off_the_walls():
    # The limits found by scripted grasps near the +x wall (x = 0.675) with the fingers 80 mm
    # open: closing along x, x = 0.61 cleared it and x = 0.622 landed on it; closing along y,
    # x = 0.6555 cleared it and x = 0.665 landed on it.
    heightmap = HeightmapFromObservation(SceneObservation([]), CLASSES, size=224, pixel_size=0.002)
    angles = np.array([0.0, np.pi / 2])
    allowed = WallClearMask(heightmap, angles, WORKSPACE, opening=0.08)

    def Allowed(x, rotation):
        row, column = np.round(heightmap.WorldToPixels([[x, 0.0]])[0]).astype(int)
        return bool(allowed[rotation, row, column])

    assert Allowed(0.61, 0) and not Allowed(0.622, 0)
    assert Allowed(0.6555, 1) and not Allowed(0.665, 1)
    assert Allowed(0.45, 0) and Allowed(0.45, 1)
    # The same near the -y wall, with the roles of the two directions swapped.
    row = np.round(heightmap.WorldToPixels([[0.45, -0.205]])[0]).astype(int)
    assert allowed[0, row[0], row[1]] and not allowed[1, row[0], row[1]]


def test_exclusion_mask_covers_a_failed_grasp_and_its_neighbours_only():
    heightmap = HeightmapFromObservation(SceneObservation([]), CLASSES, size=224, pixel_size=0.002)
    angles = np.arange(16) * np.pi / 16
    # Direction pi - 0.05 is 0.05 rad from direction 0 (the pads are interchangeable).
    allowed = ExclusionMask(heightmap, angles, ((0.5, 0.05, np.pi - 0.05),), radius=0.01,
                            angle=0.2)
    row, column = np.round(heightmap.WorldToPixels([[0.5, 0.05]])[0]).astype(int)
    assert not allowed[0, row, column] and not allowed[15, row, column]
    assert allowed[1:15, row, column].all()  # Other directions at the same cell.
    assert allowed[0, row, column + 6] and not allowed[0, row, column + 4]  # 12 and 8 mm away.
    assert allowed.sum() == allowed.size - 2 * (~allowed[0]).sum()


class TwoPeaks(StubNetwork):
    """Best where the stub puts its grasp (its confidence), second at the CuAl piece (0.9)."""

    def Predict(self, heightmap):
        prediction = super().Predict(heightmap)
        cual = RectangleCenter(*CUAL_PIECE[:4])
        row, column = (int(v) for v in np.round(heightmap.WorldToPixels(cual)[0]))
        prediction.scores[0, row, column] = 0.9
        return prediction


def test_alg2_avoids_the_walls_and_a_grasp_that_failed_on_this_scene():
    observation = SceneObservation([CU_PIECE, CUAL_PIECE])
    rng = np.random.default_rng(0)
    cu, cual = RectangleCenter(*CU_PIECE[:4]), RectangleCenter(*CUAL_PIECE[:4])

    policy = PushGraspPolicy(TwoPeaks(0.95, cu, theta=np.pi / 2), PushGraspConfig(),
                             MotionConfig())
    first = policy(observation, rng)
    assert (first.x, first.y, first.target_bin) == (cu[0], cu[1], "Cu")
    failed = dataclasses.replace(observation, last_grasp_failed=True,
                                 failed_grasps_on_scene=((first.x, first.y, first.theta),))
    second = policy(failed, rng)
    assert isinstance(second, GraspAction) and second.target_bin == "CuAl"
    assert np.hypot(second.x - cual[0], second.y - cual[1]) < TINY.pixel_size
    assert second.theta == 0.0 and second.confidence == pytest.approx(0.9)
    # Every grasp excluded: a push.
    nothing = PushGraspConfig(failed_grasp_exclusion_radius=1.0,
                              failed_grasp_exclusion_angle=np.pi)
    assert isinstance(PushGraspPolicy(TwoPeaks(0.95, cu), nothing, MotionConfig())(
        failed, rng), PushAction)
    # A best grasp whose finger would land on the +x wall gives way to the next best.
    near_wall = PushGraspPolicy(TwoPeaks(0.95, (0.66, 0.0), theta=0.0), PushGraspConfig(),
                                MotionConfig())(observation, rng)
    assert near_wall.target_bin == "CuAl"


def test_alg2_prefers_pieces_the_detector_is_sure_of_the_class_of():
    cu, cual = RectangleCenter(*CU_PIECE[:4]), RectangleCenter(*CUAL_PIECE[:4])

    def Grasp(cu_score, cual_score, **config):
        observation = SceneObservation([CU_PIECE, CUAL_PIECE])
        scores = (cu_score, cual_score)
        observation = dataclasses.replace(observation, detections=[
            dataclasses.replace(detection, score=score)
            for detection, score in zip(observation.detections, scores, strict=True)])
        policy = PushGraspPolicy(TwoPeaks(0.95, cu, theta=np.pi / 2),
                                 PushGraspConfig(**config), MotionConfig())
        grasp = policy(observation, np.random.default_rng(0))
        assert isinstance(grasp, GraspAction)
        return grasp

    unsure_cu = Grasp(0.6, 0.99, prefer_class_score=0.0)
    assert unsure_cu.target_bin == "Cu"  # Off: the network's best.
    assert unsure_cu.class_score == pytest.approx(0.6)  # Recorded with the grasp.
    second = Grasp(0.6, 0.99, prefer_class_score=0.8)
    assert second.target_bin == "CuAl" and second.class_score == pytest.approx(0.99)
    assert np.hypot(second.x - cual[0], second.y - cual[1]) < TINY.pixel_size
    assert Grasp(0.85, 0.99, prefer_class_score=0.8).target_bin == "Cu"  # Sure enough.
    assert Grasp(0.85, 0.99).target_bin == "CuAl"  # The default, 0.95, is stricter.
    # Both unsure: the network's best after all, not a push.
    assert Grasp(0.6, 0.7, prefer_class_score=0.8).target_bin == "Cu"


def test_alg2_closes_the_pads_below_the_seen_top_of_the_piece_not_at_the_floor():
    """The Cu piece stands 20 mm above the floor (lying on another the camera does not see
    apart), the CuAl one 5 mm: below the Cu piece's top by ``grasp_below_top`` the pads
    close above the floor; below the CuAl piece's, at the floor."""
    cu, cual = RectangleCenter(*CU_PIECE[:4]), RectangleCenter(*CUAL_PIECE[:4])
    observation = SceneObservation([CU_PIECE, CUAL_PIECE])
    depth = observation.depth_image.copy()
    depth[observation.detections[0].mask] = FLOOR_DEPTH - 0.020
    observation = dataclasses.replace(observation, depth_image=depth)

    def Grasp(xy, **config):
        policy = PushGraspPolicy(StubNetwork(0.95, xy, theta=np.pi / 2),
                                 PushGraspConfig(**config), MotionConfig())
        grasp = policy(observation, np.random.default_rng(0))
        assert isinstance(grasp, GraspAction)
        return grasp

    assert Grasp(cu, grasp_below_top=0.0).fingertip_height is None  # Off: at the floor.
    # The camera looks nearly straight down: the top reads 20 mm to within a millimetre.
    assert Grasp(cu).fingertip_height == pytest.approx(0.010, abs=1e-3)  # 10 mm, the default.
    assert Grasp(cu, grasp_below_top=0.007).fingertip_height == pytest.approx(0.013, abs=1e-3)
    assert Grasp(cual).fingertip_height == 0.0  # Never under the floor's clearance.
    heightmap = HeightmapFromObservation(observation, CLASSES, size=224, pixel_size=0.002)
    row, column = np.round(heightmap.WorldToPixels([cu])[0]).astype(int)
    assert TopClosedOver(heightmap, np.pi / 2, row, column, 0.08, 0) == pytest.approx(
        0.020, abs=1e-3)
    assert TopClosedOver(heightmap, np.pi / 2, row, column, 0.08, 1) is None  # Not there.


def test_sure_class_mask_refuses_grasps_closing_over_an_unsure_detection():
    observation = SceneObservation([CU_PIECE, CUAL_PIECE])
    heightmap = HeightmapFromObservation(observation, CLASSES, size=224, pixel_size=0.002)
    angles = np.array([0.0, np.pi / 2])

    def Sure(xy, rotation, scores):
        allowed = SureClassMask(heightmap, angles, 0.08, scores, minimum_score=0.8)
        row, column = np.round(heightmap.WorldToPixels([xy])[0]).astype(int)
        return bool(allowed[rotation, row, column])

    cu, cual = RectangleCenter(*CU_PIECE[:4]), RectangleCenter(*CUAL_PIECE[:4])
    assert not Sure(cu, 1, (0.6, 0.9)) and Sure(cual, 1, (0.6, 0.9))
    assert Sure(cu, 1, (0.8, 0.9))  # At the threshold: sure.
    assert Sure((0.45, 0.15), 0, (0.1, 0.1))  # Bare floor closes over nothing unsure.
    row, column = np.round(heightmap.WorldToPixels([cu])[0]).astype(int)
    assert InstanceClosedOver(heightmap, np.pi / 2, row, column, 0.08) == 0


def test_alg2_prefers_grasps_away_from_recent_failures_whatever_moved_since():
    cu = RectangleCenter(*CU_PIECE[:4])

    # Action 5; a grasp at the Cu piece failed at action 3 and moved pieces (so it is not on
    # this scene's list), another far from both pieces failed at action 4.
    observation = dataclasses.replace(
        SceneObservation([CU_PIECE, CUAL_PIECE], last_grasp_failed=True), action_index=5,
        failed_grasps=((3, cu[0] + 0.01, cu[1], 0.0), (4, 0.6, 0.15, 0.0)))

    def Bin(**config):
        policy = PushGraspPolicy(TwoPeaks(0.95, cu, theta=np.pi / 2),
                                 PushGraspConfig(**config), MotionConfig())
        grasp = policy(observation, np.random.default_rng(0))
        assert isinstance(grasp, GraspAction)
        return grasp.target_bin

    assert Bin() == "Cu"  # Off by default: the network's best.
    assert Bin(avoid_recent_failures=2) == "CuAl"  # 1 cm from the failure, any direction.
    assert Bin(avoid_recent_failures=1) == "Cu"  # Only action 4's failure counts.
    assert Bin(avoid_recent_failures=2, recent_failure_radius=0.005) == "Cu"  # Beyond 5 mm.
    # Every allowed grasp is near a failure: the best of them after all, not a push.
    assert Bin(avoid_recent_failures=2, recent_failure_radius=1.0) == "Cu"


def test_single_piece_mask_refuses_closing_over_two_pieces_or_none():
    # Two 40 x 9 mm pieces side by side, 4 mm apart, and the CuAl piece well away.
    pair = [CU_PIECE, (300, 246, 333, 253, "Cu")]
    observation = SceneObservation(pair + [CUAL_PIECE])
    heightmap = HeightmapFromObservation(observation, CLASSES, size=224, pixel_size=0.002)
    angles = np.arange(16) * np.pi / 16
    allowed = SinglePieceMask(heightmap, angles, opening=0.08)

    def Cell(xy):
        return tuple(np.round(heightmap.WorldToPixels([xy])[0]).astype(int))

    between = (RectangleCenter(*pair[0][:4]) + RectangleCenter(*pair[1][:4])) / 2
    assert not allowed[:, Cell(between)[0], Cell(between)[1]].any()
    on_first = Cell(RectangleCenter(*pair[0][:4]))
    assert not allowed[:, on_first[0], on_first[1]].any()  # The pads reach the other one.
    alone = Cell(RectangleCenter(*CUAL_PIECE[:4]))
    assert allowed[:, alone[0], alone[1]].all()
    # Closing over no piece at all is a sure miss.
    empty_floor = Cell(RectangleCenter(*CUAL_PIECE[:4]) + np.array([0.0, 0.1]))
    assert not allowed[:, empty_floor[0], empty_floor[1]].any()
    # The policy then pushes rather than grasp the pair, and grasps the lone piece.
    policy = PushGraspPolicy(StubNetwork(0.95, between, theta=np.pi / 2), PushGraspConfig(),
                             MotionConfig())
    assert isinstance(policy(SceneObservation(pair), np.random.default_rng(0)), PushAction)
    free = PushGraspConfig(single_piece_grasps=False)
    assert isinstance(PushGraspPolicy(StubNetwork(0.95, between, theta=np.pi / 2), free,
                                      MotionConfig())(SceneObservation(pair),
                                                      np.random.default_rng(0)), GraspAction)


def test_single_piece_mask_wants_the_piece_on_the_closing_axis():
    # The Cu piece (40 x 9 mm along world x) and pads closing along x: centred on it, the
    # pads' middles meet on the piece; 12 mm to its side, only the pads' ends reach its edge.
    heightmap = HeightmapFromObservation(SceneObservation([CU_PIECE]), CLASSES, size=224,
                                         pixel_size=0.002)
    allowed = SinglePieceMask(heightmap, np.array([0.0]), opening=0.08)
    center = RectangleCenter(*CU_PIECE[:4])

    def Allowed(xy):
        row, column = np.round(heightmap.WorldToPixels([xy])[0]).astype(int)
        return bool(allowed[0, row, column])

    assert Allowed(center)
    region = ClosingRegionKernel(0.0, 0.08, 0.002)
    half = region.shape[0] // 2
    for side in (1.0, -1.0):
        beside = center + np.array([0.0, side * 0.012])
        row, column = np.round(heightmap.WorldToPixels([beside])[0]).astype(int)
        window = heightmap.instances[row - half:row + half + 1, column - half:column + half + 1]
        assert (window[region > 0] >= 0).sum() >= 3  # The piece's edge is in the region...
        assert not Allowed(beside)  # ...but off the closing axis.
        # A neighbour's single cell on the axis (too few cells to count as a piece under the
        # pads) does not bring the counted piece onto the axis.
        instances = heightmap.instances.copy()
        instances[row, column] = instances.max() + 1
        stray = SinglePieceMask(dataclasses.replace(heightmap, instances=instances),
                                np.array([0.0]), opening=0.08)
        assert not stray[0, row, column]


def test_wide_grip_mask_measures_the_piece_across_the_pads_middles():
    # The Cu piece is 40 mm long along world x and 8 mm wide. Pads closing along x (theta 0)
    # close on its length, along y (theta pi/2) across its width.
    heightmap = HeightmapFromObservation(SceneObservation([CU_PIECE]), CLASSES, size=224,
                                         pixel_size=0.002)
    angles = np.array([0.0, np.pi / 2])
    center = RectangleCenter(*CU_PIECE[:4])
    row, column = np.round(heightmap.WorldToPixels([center])[0]).astype(int)

    def Allowed(minimum_chord):
        return list(WideGripMask(heightmap, angles, 0.08, minimum_chord)[:, row, column])

    assert Allowed(0.004) == [True, True]
    assert Allowed(0.015) == [True, False]  # Across its 8 mm width: a thin pinch.
    assert Allowed(0.03) == [True, False]
    assert Allowed(0.06) == [False, False]  # Nothing here is 60 mm across.
    # Where no piece is between the pads there is nothing to hold.
    empty = np.round(heightmap.WorldToPixels([center + np.array([0.0, 0.1])])[0]).astype(int)
    assert not WideGripMask(heightmap, angles, 0.08, 0.001)[:, empty[0], empty[1]].any()

    class AcrossThenAlong(StubNetwork):
        """Best across the piece (0.95), second along it (0.9), at its centre."""

        def Predict(self, heightmap):
            prediction = super().Predict(heightmap)
            prediction.scores[0, prediction.row, prediction.column] = 0.9
            return prediction

    observation = SceneObservation([CU_PIECE])
    rng = np.random.default_rng(0)

    def Theta(minimum_grip_chord):
        policy = PushGraspPolicy(AcrossThenAlong(0.95, center, theta=np.pi / 2),
                                 PushGraspConfig(minimum_grip_chord=minimum_grip_chord),
                                 MotionConfig())
        grasp = policy(observation, rng)
        assert isinstance(grasp, GraspAction) and grasp.target_bin == "Cu"
        return grasp.theta

    assert Theta(0.0) == np.pi / 2  # No preference: the network's best.
    assert Theta(0.015) == 0.0  # The wide grip, though the network scores it lower.
    assert Theta(0.1) == np.pi / 2  # No grasp is that wide: the best of the others.


def _CuPieceScene():
    """The heightmap of the Cu piece alone (40 mm along world x, 8 mm wide), its centre, and
    the cell at an (x, y) offset from the centre."""
    heightmap = HeightmapFromObservation(SceneObservation([CU_PIECE]), CLASSES, size=224,
                                         pixel_size=0.002)
    center = RectangleCenter(*CU_PIECE[:4])

    def Cell(offset):
        return tuple(np.round(heightmap.WorldToPixels([center + np.array(offset)])[0])
                     .astype(int))

    return heightmap, center, Cell


class _BestThenCuPieceMiddle(StubNetwork):
    """The stub's grasp best (its confidence), and second (0.9) at the Cu piece's middle at
    the same rotation."""

    def Predict(self, heightmap):
        prediction = super().Predict(heightmap)
        middle = np.round(heightmap.WorldToPixels([RectangleCenter(*CU_PIECE[:4])])[0])
        row, column = middle.astype(int)
        prediction.scores[prediction.rotation_index, row, column] = 0.9
        return prediction


def _GraspOverCuPiece(best_xy, config: PushGraspConfig) -> np.ndarray:
    """(x, y) of the policy's grasp on the Cu piece alone, the network's best at ``best_xy``
    closing along world y (0.95) and its second at the piece's middle (0.9)."""
    policy = PushGraspPolicy(_BestThenCuPieceMiddle(0.95, best_xy, theta=np.pi / 2), config,
                             MotionConfig())
    grasp = policy(SceneObservation([CU_PIECE]), np.random.default_rng(0))
    assert isinstance(grasp, GraspAction) and grasp.target_bin == "Cu"
    return np.array([grasp.x, grasp.y])


def test_centred_grip_mask_wants_the_piece_near_the_grasps_middle_along_the_axis():
    # The Cu piece, 40 mm along world x and 8 mm wide. Closing along y (across it) 30 mm to
    # its side along the axis, the single-piece rule allows the grasp (the piece is on the
    # axis, between the open pads) but one pad would push it 26 mm along the floor first.
    heightmap, center, Cell = _CuPieceScene()
    angles = np.array([0.0, np.pi / 2])
    single = SinglePieceMask(heightmap, angles, 0.08)
    centred = CentredGripMask(heightmap, angles, 0.08, 0.012)
    assert single[1][Cell((0.0, 0.0))] and centred[1][Cell((0.0, 0.0))]
    assert single[1][Cell((0.0, 0.03))] and not centred[1][Cell((0.0, 0.03))]
    # Along the piece, 30 mm from its middle, its end is 10 mm from the grasp's middle.
    assert centred[0][Cell((0.03, 0.0))]
    assert not CentredGripMask(heightmap, angles, 0.08, 0.006)[0][Cell((0.03, 0.0))]
    # Where no piece is between the pads nothing is centred.
    assert not centred[:, Cell((0.0, 0.1))[0], Cell((0.0, 0.1))[1]].any()

    def Grasp(reach):  # Best 30 mm to the piece's side along the axis.
        return _GraspOverCuPiece(center + np.array([0.0, 0.03]),
                                 PushGraspConfig(centred_grip_reach=reach))

    # Within a few cells: the best, then the centred one (30 mm apart).
    assert np.linalg.norm(Grasp(0.0) - (center + [0.0, 0.03])) < 0.005
    assert np.linalg.norm(Grasp(0.012) - center) < 0.005


def test_balanced_grip_mask_wants_the_closing_axis_near_the_pieces_centroid():
    # The Cu piece, 40 mm along world x and 8 mm wide. Closed on across (along y) 14 mm from
    # its middle, the grasp is single-piece and centred (the piece crosses the axis at the
    # grasp's middle), but its centroid lies 14 mm across the axis: held by one end.
    heightmap, center, Cell = _CuPieceScene()
    angles = np.array([0.0, np.pi / 2])
    balanced = BalancedGripMask(heightmap, angles, 0.08, 0.008)
    centred = CentredGripMask(heightmap, angles, 0.08, 0.010)
    assert balanced[1][Cell((0.0, 0.0))] and balanced[1][Cell((0.006, 0.0))]
    assert centred[1][Cell((0.014, 0.0))] and not balanced[1][Cell((0.014, 0.0))]
    assert BalancedGripMask(heightmap, angles, 0.08, 0.016)[1][Cell((0.014, 0.0))]
    # Closed on along the piece, the axis runs through its centroid wherever along it.
    assert balanced[0][Cell((0.014, 0.0))]
    # Where no piece is between the pads nothing is balanced.
    assert not balanced[:, Cell((0.0, 0.1))[0], Cell((0.0, 0.1))[1]].any()

    def Grasp(reach):  # Best across the piece 14 mm from its middle.
        return _GraspOverCuPiece(center + np.array([0.014, 0.0]),
                                 PushGraspConfig(balanced_grip_reach=reach))

    assert np.linalg.norm(Grasp(0.0) - (center + [0.014, 0.0])) < 0.003
    assert np.linalg.norm(Grasp(0.008) - center) < 0.003


def test_inner_grip_mask_wants_the_grasps_middle_inside_the_piece_by_the_margin():
    # The Cu piece, 40 mm along world x and 8 mm wide (4 cells of 2 mm; in the heightmap its
    # rows may round to 3 to 5 cells).
    heightmap = HeightmapFromObservation(SceneObservation([CU_PIECE]), CLASSES, size=224,
                                         pixel_size=0.002)
    angles = np.array([0.0, np.pi / 2])
    center = RectangleCenter(*CU_PIECE[:4])
    rows, columns = np.nonzero(heightmap.instances >= 0)

    def Cell(offset):
        return tuple(np.round(heightmap.WorldToPixels([center + np.array(offset)])[0])
                     .astype(int))

    inner = InnerGripMask(heightmap, angles, 0.002)
    assert inner.shape == (2, 224, 224) and (inner[0] == inner[1]).all()  # Any rotation.
    assert inner[0][Cell((0.0, 0.0))]  # The middle of the piece,
    assert inner[0][Cell((0.015, 0.0))]  # and along its length, 5 mm from its end,
    assert not inner[0][Cell((0.0, 0.05))]  # not beside it,
    # nor on its edge cells: the outermost rows and columns of the piece.
    for row in (rows.min(), rows.max()):
        assert not inner[0][row, int(np.median(columns))]
    assert not inner[0][int(np.median(rows)), columns.min()]
    assert inner[0].sum() < (heightmap.instances >= 0).sum()
    # A margin wider than the piece's half width leaves nothing.
    assert not InnerGripMask(heightmap, angles, 0.006).any()

    class EdgeThenInner(StubNetwork):
        """Best on the piece's edge row (0.95), second in its middle (0.9), both closing
        across it; on the shipped network's 2 mm cells, where the piece has an edge."""

        config = CONFIGS["default"]

        def Predict(self, heightmap):
            prediction = super().Predict(heightmap)
            middle = np.round(heightmap.WorldToPixels([center])[0]).astype(int)
            prediction.scores[prediction.rotation_index, middle[0], middle[1]] = 0.9
            return prediction

    edge_row = rows.min()
    edge = heightmap.PixelsToWorld([edge_row], [int(np.median(columns))])[0]

    def Grasp(margin):
        policy = PushGraspPolicy(EdgeThenInner(0.95, edge, theta=np.pi / 2),
                                 PushGraspConfig(inner_grip_margin=margin), MotionConfig())
        grasp = policy(SceneObservation([CU_PIECE]), np.random.default_rng(0))
        assert isinstance(grasp, GraspAction) and grasp.target_bin == "Cu"
        return np.array([grasp.x, grasp.y])

    assert np.linalg.norm(Grasp(0.0) - edge) < 1e-6  # No preference: the network's best.
    middle = heightmap.PixelsToWorld(*np.round(heightmap.WorldToPixels([center]).T)
                                     .astype(int))[0]
    assert np.linalg.norm(Grasp(0.002) - middle) < 1e-6  # The inner one.


# A CuAl piece touching the Cu piece's +u end, in line with it.
CUAL_AT_CU_END = (333, 236, 366, 243, "CuAl")


def test_instances_near_another_class_are_those_within_the_clearance():
    def Heightmap(rectangles):
        return HeightmapFromObservation(SceneObservation(rectangles), CLASSES, size=224,
                                        pixel_size=0.002)

    def Near(rectangles, clearance):
        return InstancesNearOtherClass(Heightmap(rectangles), clearance)

    assert Near([CU_PIECE, CUAL_AT_CU_END], 0.004) == [0, 1]  # Touching: both.
    assert GapsToOtherClass(Heightmap([CU_PIECE, CUAL_AT_CU_END])) == {0: 0.0, 1: 0.0}
    # 8 camera pixels (about 10 mm) apart: near within 14 mm, not within 4.
    apart = (341, 236, 374, 243, "CuAl")
    gaps = GapsToOtherClass(Heightmap([CU_PIECE, apart]))
    assert gaps[0] == gaps[1] and 0.008 <= gaps[0] <= 0.011
    assert Near([CU_PIECE, apart], 0.004) == []
    assert Near([CU_PIECE, apart], 0.014) == [0, 1]
    assert GapsToOtherClass(Heightmap([CU_PIECE])) == {}  # No other class in view.
    # Of one class, touching pieces are not near another class; the far CuAl piece neither.
    assert Near([CU_PIECE, (333, 236, 366, 243, "Cu"), CUAL_PIECE], 0.004) == []


def test_alg2_prefers_a_piece_apart_from_the_other_class():
    cu, cual = RectangleCenter(*CU_PIECE[:4]), RectangleCenter(*CUAL_PIECE[:4])
    observation = SceneObservation([CU_PIECE, CUAL_PIECE, CUAL_AT_CU_END])
    heightmap = HeightmapFromObservation(observation, CLASSES, size=224, pixel_size=0.002)
    row, column = np.round(heightmap.WorldToPixels(cu)[0]).astype(int)
    angles = np.array([np.pi / 2])  # Across the Cu piece.
    # The pads close over the Cu piece alone, but it touches the CuAl piece at its end.
    assert SinglePieceMask(heightmap, angles, 0.08)[0, row, column]
    assert not ApartFromOtherClassMask(heightmap, angles, 0.08, 0.004)[0, row, column]

    def Grasp(**config):
        policy = PushGraspPolicy(TwoPeaks(0.95, cu, theta=np.pi / 2),
                                 PushGraspConfig(**config), MotionConfig())
        grasp = policy(observation, np.random.default_rng(0))
        assert isinstance(grasp, GraspAction)
        return grasp

    near = Grasp()
    assert near.target_bin == "Cu"  # Off by default: the network's best.
    assert near.other_class_gap == 0.0  # Recorded with the grasp: it touches the CuAl piece.
    apart = Grasp(other_class_clearance=0.004)
    assert apart.target_bin == "CuAl"
    assert np.hypot(apart.x - cual[0], apart.y - cual[1]) < TINY.pixel_size
