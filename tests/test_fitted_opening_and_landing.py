"""Where the open fingers land and how wide the pads open for the descent: the fitted
opening, the finger-landing mask and preference, and walls at the fitted opening
(gn/grasp_mask.py, planning/policies/push_grasp.py)."""

import dataclasses

import numpy as np
import pytest
from gn_scenes import (
    CLASSES,
    CU_PIECE,
    FLOOR_DEPTH,
    TINY,
    RectangleCenter,
    SceneObservation,
    StubNetwork,
)

from planning.actions import GraspAction, PushAction
from planning.gn.config import CONFIGS
from planning.gn.grasp_mask import (
    BestGraspLandingOnFloor,
    FingerLandingMask,
    FingersLandOnFloor,
    FittedOpening,
    SinglePieceMask,
)
from planning.gn.heightmap import HeightmapFromObservation
from planning.policies.push_grasp import PushGraspPolicy
from scrapsort.scenario import MotionConfig, PushGraspConfig


def test_finger_landing_mask_keeps_the_fingers_off_neighbours_and_the_pieces_own_ends():
    # Neighbours beside the Cu piece, across its length: pads closing across the Cu piece
    # (along y, open 80 mm) reach 40 mm from its middle, and each finger (pad and link) 18 mm
    # beyond that. Closing along the piece's length (x), the fingers land on free floor.
    under_pad = (300, 273, 333, 280, "Cu")  # 41-50 mm from the middle.
    under_link = (300, 280, 333, 287, "Cu")  # 50-58 mm: beyond the pad, under its link.
    clear = (300, 290, 333, 297, "Cu")  # 62-71 mm: beyond the finger.
    angles = np.array([0.0, np.pi / 2])
    center = RectangleCenter(*CU_PIECE[:4])

    def Allowed(rectangles, mask=FingerLandingMask, xy=center):
        heightmap = HeightmapFromObservation(SceneObservation(rectangles), CLASSES, size=224,
                                             pixel_size=0.002)
        allowed = mask(heightmap, angles, opening=0.08)
        row, column = np.round(heightmap.WorldToPixels([xy])[0]).astype(int)
        return list(allowed[:, row, column])

    def Span(rectangle):
        """The nearest and farthest distance of a neighbour from the Cu piece's middle."""
        u0, v0, u1, v1, _ = rectangle
        return (center[1] - RectangleCenter(u0, v0, u1, v0 + 1)[1],
                center[1] - RectangleCenter(u0, v1 - 1, u1, v1)[1])

    assert 0.040 < Span(under_pad)[0] and Span(under_pad)[1] < 0.051
    assert 0.049 < Span(under_link)[0] and Span(under_link)[1] < 0.058
    assert 0.061 < Span(clear)[0]
    assert Allowed([CU_PIECE]) == [True, True]
    assert Allowed([CU_PIECE, under_pad]) == [True, False]
    assert Allowed([CU_PIECE, under_link]) == [True, False]
    assert Allowed([CU_PIECE, clear]) == [True, True]
    # The neighbours lie outside the region the pads close over, so the single-piece mask
    # alone would take that grasp.
    assert Allowed([CU_PIECE, under_pad], SinglePieceMask) == [True, True]
    # A piece 100 mm long: closing along its length, the fingers land on its own ends.
    long_piece = (260, 236, 341, 243, "Cu")
    assert Allowed([long_piece], xy=RectangleCenter(*long_piece[:4])) == [False, True]
    # The policy: the network's best grasp lands a finger on the neighbour, so it is not
    # taken (the stand-in scores every other grasp 0, so the policy pushes); without the
    # mask it is.
    observation = SceneObservation([CU_PIECE, under_link])
    network = StubNetwork(0.95, center, theta=np.pi / 2)
    rng = np.random.default_rng(0)
    masked = PushGraspConfig(clear_finger_landing=True)
    assert isinstance(PushGraspPolicy(network, masked, MotionConfig())(observation, rng),
                      PushAction)
    unmasked = PushGraspPolicy(network, PushGraspConfig(), MotionConfig())(observation, rng)
    assert isinstance(unmasked, GraspAction) and unmasked.theta == np.pi / 2


def _PolicyGrasp(network, observation, rng, **config) -> GraspAction:
    """The policy's action with PushGraspConfig(**config), which must be a grasp."""
    grasp = PushGraspPolicy(network, PushGraspConfig(**config), MotionConfig())(observation, rng)
    assert isinstance(grasp, GraspAction)
    return grasp


class SecondRotation(StubNetwork):
    """The stub's grasp, and second best (0.9) the same cell closing at ``second_theta``; on
    the default config's 2 mm cells."""

    config = CONFIGS["default"]

    def __init__(self, confidence, xy, theta, second_theta):
        super().__init__(confidence, xy, theta)
        self._second = int(round(second_theta / (np.pi / TINY.num_rotations)))

    def Predict(self, heightmap):
        prediction = super().Predict(heightmap)
        prediction.scores[self._second, prediction.row, prediction.column] = 0.9
        return prediction


def test_alg2_prefers_fingers_that_land_on_free_floor_at_the_fitted_opening():
    # The 40 x 8 mm Cu piece along x. Closing along it (theta 0), the pads open to its 40 mm
    # and 12 mm a side, 64-72 mm, and each finger reaches 18 mm (+ a 2 mm cell) beyond its
    # pad: to 52-56 mm from the middle. A neighbour 42-50 mm from the middle along x lies
    # beyond the region pads 80 mm open close over (40 mm), so the single-piece rule does not
    # see it, but under a finger. Closing across (theta pi/2), the fingers land 18-40 mm from
    # the middle along y, on free floor.
    center = RectangleCenter(*CU_PIECE[:4])
    beyond_end = (351, 236, 358, 243, "Cu")
    reach = sorted(abs(RectangleCenter(u, 236, u + 1, 243)[0] - center[0]) for u in (351, 357))
    assert 0.041 < reach[0] and reach[1] < 0.051
    observation = SceneObservation([CU_PIECE, beyond_end])
    network = SecondRotation(0.95, center, theta=0.0, second_theta=np.pi / 2)
    rng = np.random.default_rng(0)

    def Theta(**config):
        return _PolicyGrasp(network, observation, rng, **config).theta

    assert Theta(prefer_fitted_landing=False) == 0.0  # Off: the network's best.
    assert Theta(prefer_fitted_landing=True) == np.pi / 2
    # With no allowed grasp whose fingers land clear, the best allowed one after all.
    config = network.config
    heightmap = HeightmapFromObservation(observation, CLASSES, size=config.heightmap_size,
                                         pixel_size=config.pixel_size)
    prediction = network.Predict(heightmap)
    only_along = np.zeros_like(prediction.scores, bool)
    only_along[0, prediction.row, prediction.column] = True

    def Fitted(theta, row, column):
        return FittedOpening(heightmap, theta, row, column, 0.08, clearance=0.012)

    assert not FingersLandOnFloor(heightmap, 0.0, prediction.row, prediction.column,
                                  Fitted(0.0, prediction.row, prediction.column))
    assert BestGraspLandingOnFloor(prediction, only_along, heightmap, config,
                                   Fitted) is prediction
    assert BestGraspLandingOnFloor(prediction, np.zeros_like(only_along), heightmap, config,
                                   Fitted) is None
    # A neighbour 41-50 mm from the middle along y is under a finger of pads 80 mm open
    # across the piece, not under one of the fitted opening: the mask at 80 mm refuses the
    # grasp (test_finger_landing_mask_...), the preference takes it.
    under_pad = (300, 273, 333, 280, "Cu")
    across = SecondRotation(0.95, center, theta=np.pi / 2, second_theta=0.0)
    grasp = PushGraspPolicy(across, PushGraspConfig(prefer_fitted_landing=True),
                            MotionConfig())(SceneObservation([CU_PIECE, under_pad]), rng)
    assert isinstance(grasp, GraspAction) and grasp.theta == np.pi / 2


def test_fingers_of_a_grasp_closed_above_the_floor_pass_over_lower_pieces():
    # The scene of the test above, the Cu piece now standing 25 mm (lying on another), the
    # neighbour beyond its end 5 mm. Closed 10 mm below the Cu piece's top, the fingertips
    # stop 15 mm above the floor and pass over the neighbour, so the landing preference keeps
    # the network's grasp along the piece; closed at the floor, a finger lands on it.
    center = RectangleCenter(*CU_PIECE[:4])
    beyond_end = (351, 236, 358, 243, "Cu")
    observation = SceneObservation([CU_PIECE, beyond_end])
    depth = observation.depth_image.copy()
    depth[observation.detections[0].mask] = FLOOR_DEPTH - 0.025
    observation = dataclasses.replace(observation, depth_image=depth)
    network = SecondRotation(0.95, center, theta=0.0, second_theta=np.pi / 2)
    rng = np.random.default_rng(0)

    along = _PolicyGrasp(network, observation, rng, prefer_fitted_landing=True)
    assert along.theta == 0.0 and along.fingertip_height == pytest.approx(0.015, abs=1e-3)
    at_floor = _PolicyGrasp(network, observation, rng, prefer_fitted_landing=True,
                            grasp_below_top=0.0)
    assert at_floor.theta == np.pi / 2
    heightmap = HeightmapFromObservation(observation, CLASSES, size=224, pixel_size=0.002)
    row, column = np.round(heightmap.WorldToPixels([center])[0]).astype(int)
    opening = FittedOpening(heightmap, 0.0, row, column, 0.08, clearance=0.012)
    assert FingersLandOnFloor(heightmap, 0.0, row, column, opening, fingertip_height=0.015)
    # 3 mm over the neighbour's 5 mm is not enough to pass it (FINGER_PASS_CLEARANCE).
    assert not FingersLandOnFloor(heightmap, 0.0, row, column, opening, fingertip_height=0.007)
    assert not FingersLandOnFloor(heightmap, 0.0, row, column, opening)


def test_alg2_closes_across_a_piece_by_a_wall_at_the_fitted_opening():
    # A 40 x 8 mm Cu piece along y, its middle 47 mm from the +x wall's inner face
    # (x = 0.675). Closing across it (along x), fingers 80 mm open reach 58 mm from the middle:
    # onto the wall (test_wall_clear_mask_...: the limit is x = 0.614). Opened to the piece's
    # 8 mm and 12 mm a side, about 36 mm, they reach 36 mm: clear of it.
    by_wall = (462, 224, 469, 257, "Cu")
    center = RectangleCenter(*by_wall[:4])
    assert 0.625 < center[0] < 0.63
    observation = SceneObservation([by_wall])
    network = SecondRotation(0.95, center, theta=0.0, second_theta=np.pi / 2)
    rng = np.random.default_rng(0)

    def Grasp(**config):
        return _PolicyGrasp(network, observation, rng, **config)

    # Off: the network's second choice, along the piece.
    assert Grasp(walls_at_fitted_opening=False).theta == np.pi / 2
    across = Grasp(walls_at_fitted_opening=True)
    assert across.theta == 0.0 and across.opening < 0.04
    # The fitted opening is what clears the wall: without it the option changes nothing.
    assert Grasp(walls_at_fitted_opening=True, fit_pregrasp_opening=False).theta == np.pi / 2


def test_fitted_opening_passes_the_piece_by_the_clearance_and_no_more():
    # The 40 x 8 mm Cu piece along world x: across it the pads need to pass its 8 mm width,
    # along it its 40 mm length; a cell's half width is added to the cells' reach.
    heightmap = HeightmapFromObservation(SceneObservation([CU_PIECE]), CLASSES, size=224,
                                         pixel_size=0.002)
    center = RectangleCenter(*CU_PIECE[:4])
    row, column = np.round(heightmap.WorldToPixels([center])[0]).astype(int)
    across = FittedOpening(heightmap, np.pi / 2, row, column, 0.08, clearance=0.012)
    along = FittedOpening(heightmap, 0.0, row, column, 0.08, clearance=0.012)
    assert 2 * (0.004 + 0.012) <= across <= 2 * (0.004 + 0.012) + 0.008
    assert 2 * (0.020 + 0.012) <= along <= 2 * (0.020 + 0.012) + 0.008
    assert FittedOpening(heightmap, 0.0, row, column, 0.05, clearance=0.012) == 0.05
    # Nothing between the pads: the full opening.
    assert FittedOpening(heightmap, 0.0, row + 40, column, 0.08, clearance=0.012) == 0.08
    # The policy passes it on with its grasp (the default), and not when told not to.
    network = StubNetwork(0.95, center, theta=np.pi / 2)
    observation = SceneObservation([CU_PIECE])
    rng = np.random.default_rng(0)
    assert PushGraspPolicy(network, PushGraspConfig(fit_pregrasp_opening=False),
                           MotionConfig())(observation, rng).opening is None
    fitted = PushGraspPolicy(network, PushGraspConfig(), MotionConfig())(observation, rng)
    assert fitted.opening < 0.05
