"""Outcome judging and the oracle's choices on hand-made scenes."""

import dataclasses

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.sensors import CameraInfo

from perception.camera_geometry import CameraModel
from perception.detections import BoundingBox, Detection
from planning.actions import GraspAction, Outcome, PushAction
from planning.judge import JudgeAction, Region, SqueezedBodies, TrackedPiece, WorkspaceRegions
from planning.motion import ClosingAxisAngle, MotionBuilder, TopDownGripperPose
from planning.policies.base import Observation, WorkspaceBounds
from planning.policies.oracle import (
    BRUSH_HALF_THICKNESS,
    BRUSH_HALF_WIDTH,
    FitSweepInsideTray,
    OraclePolicy,
)
from planning.policies.piece_geometry import PointsInRectangle
from planning.policies.push_sampling import RunUpAndEnd
from scrapsort.scenario import MotionConfig, OracleConfig

PIECES = [TrackedPiece("a", "Cu", 1), TrackedPiece("b", "CuAl", 2)]
REGIONS = WorkspaceRegions(
    tray=Region((0.45, 0.0), 0.23, -0.01, 0.09),
    bins={"Cu": Region((0.05, 0.4), 0.085, -0.01, 0.08),
          "CuAl": Region((0.05, -0.4), 0.085, -0.01, 0.08)},
    held_height=0.09,
)


def _Judge(after: list[str], held=(), approach_force=0.0, action_type="grasp", pinched=()):
    before = np.array([[0.4, 0.0, 0.012], [0.5, 0.0, 0.012]])
    moved = before + np.array([[0.1, 0, 0], [0.1, 0, 0]])
    return JudgeAction(action_type=action_type, pieces=PIECES,
                       locations_before=["tray", "tray"], locations_after=after,
                       positions_before=before, positions_after=moved,
                       held_after_lift=list(held), approach_contact_force=approach_force,
                       collision_force=2.0, pinched_at_close=pinched)


@pytest.mark.parametrize("after, held, force, outcome", [
    (["bin:Cu", "tray"], (), 0.0, Outcome.SORTED_CORRECTLY),
    (["bin:CuAl", "tray"], (), 0.0, Outcome.WRONG_BIN),
    (["bin:Cu", "bin:Cu"], (), 0.0, Outcome.MULTI_PICK),
    (["tray", "tray"], ("a",), 0.0, Outcome.DROPPED_IN_TRANSIT),
    (["tray", "tray"], (), 5.0, Outcome.COLLISION),
    (["tray", "tray"], (), 0.0, Outcome.MISSED),
    (["held", "tray"], ("a",), 0.0, Outcome.STUCK_TO_GRIPPER),
])
def test_grasp_outcomes(after, held, force, outcome):
    assert _Judge(after, held, force).outcome == outcome


@pytest.mark.parametrize("held, force, outcome", [
    ((), 0.0, Outcome.SLIPPED_IN_LIFT),  # Pinched when the pads closed, gone at the lift's top.
    ((), 5.0, Outcome.COLLISION),  # A finger landed on a piece first: that is the cause.
    (("a",), 0.0, Outcome.DROPPED_IN_TRANSIT),  # Still held at the top of the lift.
])
def test_a_pinched_piece_is_judged_by_where_the_pads_lost_it(held, force, outcome):
    judgement = _Judge(["tray", "tray"], held, force, pinched=("a",))
    assert judgement.outcome == outcome and judgement.failure_cause == outcome.value


def _JudgeCarried(after, held_at_release):
    """Piece "a" held at the top of the lift, and (or not) still in the air at the release."""
    before = np.array([[0.4, 0.0, 0.012], [0.5, 0.0, 0.012]])
    return JudgeAction(action_type="grasp", pieces=PIECES,
                       locations_before=["tray", "tray"], locations_after=after,
                       positions_before=before, positions_after=before + 0.1,
                       held_after_lift=["a"], approach_contact_force=0.0,
                       collision_force=2.0, held_at_release=held_at_release)


@pytest.mark.parametrize("after, outcome", [
    (["out", "tray"], Outcome.LOST_AT_RELEASE),  # Bounced out of the bin.
    (["bin:Cu", "tray"], Outcome.SORTED_CORRECTLY),
])
def test_a_piece_carried_to_the_release_is_lost_there_or_sorted(after, outcome):
    judgement = _JudgeCarried(after, held_at_release=("a",))
    assert judgement.outcome == outcome
    if outcome == Outcome.LOST_AT_RELEASE:
        assert judgement.failure_cause == "lost_at_release"
        # Not carried as far as the release: lost on the way.
        assert _JudgeCarried(after, held_at_release=()).outcome == Outcome.DROPPED_IN_TRANSIT


def test_a_pick_released_back_over_the_tray_is_a_failed_multi_pick():
    """The bin check sent a mixed multi-pick back to the tray (return_mixed): both pieces
    held to the release, both in the tray after it."""
    before = np.array([[0.4, 0.0, 0.012], [0.5, 0.0, 0.012]])
    judgement = JudgeAction(action_type="grasp", pieces=PIECES,
                            locations_before=["tray", "tray"], locations_after=["tray", "tray"],
                            positions_before=before, positions_after=before + 0.1,
                            held_after_lift=["a", "b"], approach_contact_force=0.0,
                            collision_force=2.0, held_at_release=("a", "b"),
                            returned_to_tray=True)
    assert judgement.outcome == Outcome.RETURNED_TO_TRAY
    assert judgement.failure_cause == "multi_pick" and judgement.pieces_into_bins == {}


def test_a_piece_still_on_the_open_pads_is_stuck_even_if_it_falls_off_later():
    before = np.array([[0.4, 0.0, 0.012], [0.5, 0.0, 0.012]])
    judgement = JudgeAction(action_type="grasp", pieces=PIECES,
                            locations_before=["tray", "tray"], locations_after=["out", "tray"],
                            positions_before=before, positions_after=before + 0.1,
                            held_after_lift=["a"], approach_contact_force=0.0,
                            collision_force=2.0, held_after_release=("a",))
    assert judgement.outcome == Outcome.STUCK_TO_GRIPPER
    assert judgement.failure_cause == "stuck_to_gripper"


def test_unreachable_and_timeout():
    def Judge(approach_contact_force=0.0, **extra):
        before = np.array([[0.4, 0.0, 0.012], [0.5, 0.0, 0.012]])
        return JudgeAction(action_type="grasp", pieces=PIECES,
                           locations_before=["tray", "tray"], locations_after=["tray", "tray"],
                           positions_before=before, positions_after=before, held_after_lift=[],
                           approach_contact_force=approach_contact_force, collision_force=2.0,
                           **extra)

    assert Judge(tracking_error=0.1, unreachable_error=0.03).failure_cause == "unreachable"
    assert Judge(tracking_error=0.01, unreachable_error=0.03).failure_cause == "missed"
    # A piece between the pads when they closed: the arm got there.
    assert Judge(tracking_error=0.1, unreachable_error=0.03,
                 pinched_at_close=("a",)).failure_cause == "slipped_in_lift"
    # A finger on a wall holds the arm up: the lag comes from the collision.
    assert Judge(tracking_error=0.1, unreachable_error=0.03,
                 approach_contact_force=5.0).failure_cause == "collision"
    assert Judge(timed_out=True).outcome == Outcome.TIMEOUT


def test_push_outcomes_and_locations():
    assert _Judge(["tray", "out"], action_type="push").outcome == Outcome.PUSHED_OUT
    assert _Judge(["tray", "tray"], action_type="push").outcome == Outcome.PUSHED
    assert REGIONS.Locate(np.array([0.05, 0.42, 0.02])) == "bin:Cu"
    assert REGIONS.Locate(np.array([0.45, 0.1, 0.015])) == "tray"
    assert REGIONS.Locate(np.array([0.45, 0.1, 0.2])) == "held"
    assert REGIONS.Locate(np.array([0.9, 0.1, 0.0])) == "out"


def test_top_down_pose_and_motion_plan():
    X = TopDownGripperPose(0.4, 0.1, 0.2, 0.3)
    np.testing.assert_allclose(X.rotation().matrix()[:, 2], [0, 0, -1], atol=1e-12)
    assert ClosingAxisAngle(X) == pytest.approx(0.3)
    builder = MotionBuilder(1.0, X, 0.08)
    builder.MoveTo(TopDownGripperPose(0.5, 0.1, 0.2, 0.3), 2.0, "move")
    builder.SetOpening(0.0)
    builder.Hold(0.5, "close")
    plan = builder.Build()
    assert plan.phases == {"move": (1.0, 3.0), "close": (3.0, 3.5)}
    np.testing.assert_allclose(plan.PoseAt(2.0).translation(), [0.45, 0.1, 0.2], atol=1e-9)
    assert plan.OpeningAt(2.9) == 0.08 and plan.OpeningAt(3.1) == 0.0


# A synthetic overhead view: a camera 0.77 m above a flat floor, rectangular piece masks.
CAMERA = CameraModel(intrinsics=CameraInfo(width=640, height=480, fov_y=np.deg2rad(42.0)),
                     X_WC=RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.45, 0, 0.78]))
WORKSPACE = WorkspaceBounds(center=(0.45, 0.0), half_width=0.225, floor_height=0.01)


def _Observation(rectangles: list[tuple[int, int, int, int]]) -> Observation:
    depth = np.full((480, 640), 0.77, dtype=np.float32)
    detections = []
    for u0, v0, u1, v1 in rectangles:
        mask = np.zeros((480, 640), bool)
        mask[v0:v1, u0:u1] = True
        depth[mask] = 0.765
        detections.append(Detection(mask=mask, piece_class="Cu", score=1.0,
                                    box=BoundingBox(mask)))
    return Observation(detections=detections, depth_image=depth, camera=CAMERA,
                       workspace=WORKSPACE, action_index=0, last_grasp_failed=False)


def test_oracle_grasps_an_isolated_piece_across_its_long_axis():
    policy = OraclePolicy(OracleConfig(), MotionConfig())
    # A 40 mm x 8 mm piece lying along the image's u axis (world x).
    action = policy(_Observation([(300, 236, 333, 243)]), np.random.default_rng(0))
    assert isinstance(action, GraspAction)
    assert action.target_bin == "Cu"
    # The pads close across the piece: along world y.
    assert abs(np.sin(action.theta)) == pytest.approx(1.0, abs=0.05)
    expected = CAMERA.PixelsToWorld([316], [240], np.array([0.765]))[0, 0]
    assert action.x == pytest.approx(expected, abs=0.005)


def test_oracle_pushes_when_pieces_touch():
    policy = OraclePolicy(OracleConfig(), MotionConfig())
    # Three pieces side by side, touching: no pad has room.
    action = policy(_Observation([(300, 230, 333, 237), (300, 238, 333, 245),
                                  (300, 246, 333, 253)]), np.random.default_rng(0))
    assert isinstance(action, PushAction)


def test_oracle_sees_nothing_in_an_empty_tray():
    policy = OraclePolicy(OracleConfig(), MotionConfig())
    assert policy(_Observation([]), np.random.default_rng(0)) is None


def test_oracle_does_not_repeat_a_push_that_moved_nothing():
    policy = OraclePolicy(OracleConfig(), MotionConfig())
    # Three touching pieces against the tray's +x wall: no push fits behind them.
    by_wall = _Observation([(470, 230, 500, 237), (470, 238, 500, 245), (470, 246, 500, 253)])
    pushes = []
    for stuck in range(3):
        observation = dataclasses.replace(by_wall, pushes_without_effect=stuck)
        chosen = {policy(observation, np.random.default_rng(seed)) for seed in range(4)}
        assert len(chosen) == 1 and isinstance(next(iter(chosen)), PushAction)
        pushes.append(chosen.pop())
    assert len(set(pushes)) == 3  # Each push that moved nothing is followed by another one.
    for push in pushes:
        # The brush comes down inside the tray and ends its sweep there, clear of the walls:
        # on a wall it is knocked out of the pads, and run into one it turns in them (the
        # default episode at 0e3b064 lost its brush so).
        run_up, end = RunUpAndEnd(push, MotionConfig())
        assert not FitSweepInsideTray(run_up, end, push.theta, WORKSPACE).any()


def test_oracle_sweeps_a_cluster_out_of_a_corner_without_touching_the_walls():
    policy = OraclePolicy(OracleConfig(), MotionConfig())
    # Three touching pieces wedged in the tray's (+x, -y) corner: no push fits behind them,
    # and the pads have no room. A push shifted clear of the walls still sweeps them.
    wedged = [(470, 395, 500, 402), (470, 403, 500, 410), (470, 411, 500, 418)]
    observation = _Observation(wedged)
    push = policy(observation, np.random.default_rng(0))
    assert isinstance(push, PushAction)
    run_up, end = RunUpAndEnd(push, MotionConfig())
    assert not FitSweepInsideTray(run_up, end, push.theta, WORKSPACE).any()
    start = np.array([push.x, push.y])
    v, u = np.nonzero(np.any([detection.mask for detection in observation.detections], axis=0))
    pieces_xy = CAMERA.PixelsToWorld(u, v, np.full(len(u), 0.765))[:, :2]
    length = MotionConfig().push_length
    assert PointsInRectangle(pieces_xy, (start + end) / 2, push.theta,
                             length / 2 + BRUSH_HALF_THICKNESS, BRUSH_HALF_WIDTH).any()


# Finger geometries 1 (left finger, body 10) and 2 (right, body 11); pieces' geometries 5, 6
# and 7 (bodies 20, 21 and 22); the pads close along world y.
FINGERS = {1: 10, 2: 11}
PIECE_GEOMETRIES = {5: 20, 6: 21, 7: 22}
Y = np.array([0.0, 1.0, 0.0])


def _Squeezed(contacts):
    return SqueezedBodies([(ids, np.array(force, float)) for ids, force in contacts],
                          FINGERS, PIECE_GEOMETRIES, Y, minimum_force=1.0, minimum_cosine=0.5)


def test_squeezed_bodies_are_those_the_pads_press_between_them():
    # One piece pressed by both pads along their axis; a neighbour pressed from the side.
    assert _Squeezed([((1, 5), (0, -30, 0)), ((5, 2), (0, -30, 0)),
                      ((5, 6), (0, 3, 0))]) == {20}
    # Two pieces side by side, each pressed by one pad and together: both.
    assert _Squeezed([((1, 5), (0, -30, 0)), ((6, 2), (0, -30, 0)),
                      ((5, 6), (0, -30, 0))]) == {20, 21}
    # Apart (only resting on each other with their weight): neither.
    assert _Squeezed([((1, 5), (0, -30, 0)), ((6, 2), (0, -30, 0)),
                      ((5, 6), (0, 0, 0.2))]) == set()
    # Both pads pressing down on a piece from above (pushed out from between them): none,
    # and no more does a piece one pad alone presses on.
    assert _Squeezed([((1, 5), (0, 3, -20)), ((2, 5), (0, -3, -20))]) == set()
    assert _Squeezed([((1, 7), (0, -30, 0))]) == set()
