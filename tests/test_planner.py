"""The planner's state machine on its own, with its inputs fixed (planning/planner.py)."""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import ContactResults
from pydrake.systems.analysis import Simulator

from planning.actions import ActionRecord, FailedGrasps, GraspAction
from planning.bin_check import BACK_TO_TRAY
from planning.clearing import (
    ClearDestination,
    ClearInProgress,
    PlanClear,
    RecordClear,
    UpdateRiders,
)
from planning.judge import HELD, Region, TrackedPiece, WorkspaceRegions
from planning.motion import TopDownGripperPose
from planning.planner import ARM_STUCK_ERROR, Mode, Planner
from planning.primitives import (
    FINGERTIP_BEYOND_TCP,
    PlanClearGripper,
    PlanGrasp,
    PlanReleaseRetry,
    PrimitiveGeometry,
)
from scrapsort.scenario import EpisodeConfig, MotionConfig, Scenario

# Body indices of the fixed poses: the world, the tcp's body, one piece, the brush, the two
# fingers, and a second piece (with ``hanging``).
TCP_BODY, PIECE_BODY, BRUSH_BODY, FINGER_BODIES, HANGING_BODY = 1, 2, 3, {4, 5}, 6
X_WT_HOME = TopDownGripperPose(0.45, 0.0, 0.4, 0.0)
BIN_CU = (0.1, 0.5, 0.0)
BIN_CUAL = (0.1, -0.5, 0.0)


def _Planner(X_WT: RigidTransform, hanging: bool = False):
    """A planner and its context with the tcp held at X_WT, a piece resting in the tray and a
    grasp of it for the Cu bin on offer; with ``hanging``, a second piece hangs in the air
    under the gripper (as one stuck on a pad that no shake frees)."""
    pieces = [TrackedPiece("scrap_000", "Cu", PIECE_BODY)]
    if hanging:
        pieces.append(TrackedPiece("scrap_001", "Cu", HANGING_BODY))
    planner = Planner(
        pieces=pieces, finger_bodies=FINGER_BODIES,
        finger_geometry_bodies={}, piece_geometry_bodies={}, wall_geometry_bodies={},
        brush_body_index=BRUSH_BODY, tcp_body_index=TCP_BODY, X_BT=RigidTransform(),
        regions=WorkspaceRegions(tray=Region((0.45, 0.0), 0.225, 0.0, 0.2), bins={},
                                 held_height=0.09),
        geometry=PrimitiveGeometry(floor_height=0.01, X_WT_home=X_WT_HOME,
                                   bin_centers={"Cu": BIN_CU, "CuAl": BIN_CUAL},
                                   motion=MotionConfig(), gripper_speed=0.1,
                                   X_WBrushHome=RigidTransform()),
        episode=EpisodeConfig(), initial_settle_time=0.1)
    context = planner.CreateDefaultContext()
    _FixPoses(planner, context, X_WT, hanging)
    planner.GetInputPort("body_spatial_velocities").FixValue(
        context, AbstractValue.Make([SpatialVelocity.Zero()] * (6 + hanging)))
    planner.GetInputPort("contact_results").FixValue(context, AbstractValue.Make(
        ContactResults()))
    planner.GetInputPort("gripper_width").FixValue(context, [0.08])
    _OfferGrasp(planner, context, "Cu")
    return planner, context


def _FixPoses(planner, context, X_WT: RigidTransform, hanging: bool,
              p_WPiece=(0.45, 0.0, 0.02)):
    poses = [RigidTransform(), X_WT, RigidTransform(p_WPiece)] + [X_WT] * 3
    if hanging:
        poses.append(RigidTransform(X_WT.translation() - [0.0, 0.0, 0.2]))
    planner.GetInputPort("body_poses").FixValue(context, AbstractValue.Make(poses))


def _OfferGrasp(planner, context, target_bin: str):
    planner.GetInputPort("action").FixValue(context, AbstractValue.Make(
        GraspAction(x=0.45, y=0.0, theta=0.0, target_bin=target_bin, confidence=1.0)))


def _PlannerAfter(seconds: float, X_WT: RigidTransform, hanging: bool = False):
    """The planner's state after ``seconds`` (_Planner)."""
    planner, context = _Planner(X_WT, hanging)
    Simulator(planner, context).AdvanceTo(seconds)
    return planner.GetPlannerState(context)


def _AdvanceUntil(simulator, planner, condition, limit: float = 120.0):
    """Advances in half seconds until ``condition(state)``; the planner's state then."""
    context = simulator.get_context()
    while context.get_time() < limit:
        simulator.AdvanceTo(context.get_time() + 0.5)
        state = planner.GetPlannerState(context)
        if condition(state):
            return state
    raise AssertionError(f"not reached in {limit} s: {planner.GetPlannerState(context)}")


def test_an_arm_that_never_reaches_its_hold_pose_ends_the_episode():
    # The arm where it should be: after the initial settle the planner starts the grasp.
    assert _PlannerAfter(0.5, X_WT_HOME).mode == Mode.EXECUTING
    # The arm a little behind (catching up at its speed limit) is waited for, not given up.
    behind = RigidTransform(X_WT_HOME.rotation(),
                            X_WT_HOME.translation() + [0.0, 0.0, 2 * ARM_STUCK_ERROR])
    waiting = _PlannerAfter(0.5, behind)
    assert waiting.mode == Mode.SETTLING and waiting.done_reason is None
    # Still there when the settle times out: the arm is stuck, and no action is started.
    stuck = _PlannerAfter(0.1 + EpisodeConfig().settle_timeout + 0.1, behind)
    assert stuck.mode == Mode.DONE and stuck.done_reason == "arm_stuck"
    assert stuck.records == () and stuck.action is None


def test_a_piece_left_on_the_gripper_is_taken_back_over_the_bin_once_before_the_next_action():
    grasp_end = 0.1 + 0.5  # The first grasp starts after the initial settle; some margin.
    state = _PlannerAfter(grasp_end, X_WT_HOME, hanging=True)
    assert state.mode == Mode.EXECUTING and state.action_index == 0
    # Run on until the first grasp is judged and the clear is under way.
    for seconds in np.arange(grasp_end, 40.0, 0.5):
        state = _PlannerAfter(seconds, X_WT_HOME, hanging=True)
        if state.mode == Mode.CLEARING:
            break
    assert state.mode == Mode.CLEARING and len(state.records) == 1
    assert (state.clearing.pieces, state.clearing.target_bin) == (("scrap_001",), "Cu")
    # Its plan goes over the grasp's bin, and ends home.
    carry = state.plan.PoseAt(state.plan.phases["carry"][1]).translation()
    np.testing.assert_allclose(carry[:2], BIN_CU[:2], atol=1e-9)
    np.testing.assert_allclose(state.plan.PoseAt(state.plan.end_time).translation(),
                               X_WT_HOME.translation(), atol=1e-9)
    # The piece does not come off (its pose is fixed): one clear only, then the next action.
    later = _PlannerAfter(seconds + state.plan.end_time - state.plan.start_time + 1.0,
                          X_WT_HOME, hanging=True)
    assert later.mode == Mode.EXECUTING and later.action_index == 1
    (clear,) = later.clears
    assert (clear.after_action, clear.target_bin, clear.pieces) == (0, "Cu", ["scrap_001"])
    assert clear.still_held == ["scrap_001"] and clear.pieces_into_bins == {}


def test_a_piece_riding_along_is_cleared_over_the_bin_it_was_grasped_for():
    # Stuck on a pad since a grasp for the Cu bin, the piece rides along with a grasp for the
    # CuAl bin (as scrap_013 through four grasps of runs/sh_a's seed 1, 2026-12-25): the clear
    # after that grasp takes it over the Cu bin, not the CuAl one.
    planner, context = _Planner(X_WT_HOME, hanging=True)
    simulator = Simulator(planner, context)
    state = _AdvanceUntil(simulator, planner, lambda s: s.mode == Mode.CLEARING)
    assert state.clearing.target_bin == "Cu" and state.riders == (("scrap_001", "Cu"),)
    _OfferGrasp(planner, context, "CuAl")
    state = _AdvanceUntil(simulator, planner, lambda s: len(s.records) == 2
                          and s.mode == Mode.CLEARING)
    assert state.records[1].parameters["target_bin"] == "CuAl"
    # Nor is it shaken over the CuAl bin when the pads open there: the grasp for the Cu bin
    # retried its release, the one for the CuAl bin does not.
    assert [record.release_retries for record in state.records] == [
        MotionConfig().release_retries, 0]
    assert (state.clearing.pieces, state.clearing.target_bin) == (("scrap_001",), "Cu")
    carry = state.plan.PoseAt(state.plan.phases["carry"][1]).translation()
    np.testing.assert_allclose(carry[:2], BIN_CU[:2], atol=1e-9)


def test_with_the_tray_empty_a_piece_on_the_gripper_gets_the_final_clears_too():
    # The piece in the tray leaves it during the first grasp (it is put far outside): no action
    # follows, so the planner clears the gripper clear_attempts + final_clear_attempts times
    # before the episode ends.
    planner, context = _Planner(X_WT_HOME, hanging=True)
    simulator = Simulator(planner, context)
    _AdvanceUntil(simulator, planner, lambda s: s.mode == Mode.EXECUTING)
    _FixPoses(planner, context, X_WT_HOME, True, p_WPiece=(2.0, 2.0, 0.02))
    state = _AdvanceUntil(simulator, planner, lambda s: s.mode == Mode.DONE, limit=200.0)
    motion = MotionConfig()
    assert state.done_reason == "workspace_empty" and len(state.records) == 1
    assert len(state.clears) == motion.clear_attempts + motion.final_clear_attempts == 3
    assert all(clear.target_bin == "Cu" and clear.still_held == ["scrap_001"]
               for clear in state.clears)


def test_a_piece_left_on_the_gripper_after_a_mixed_pick_goes_back_to_the_tray_not_a_bin():
    def Grasp(checked_bin):
        return ActionRecord(index=0, start_time=0.0, end_time=1.0, action_type="grasp",
                            parameters={"x": 0.42, "y": -0.03, "theta": 0.5,
                                        "target_bin": "Cu"},
                            confidence=1.0, outcome="returned_to_tray", failure_cause=None,
                            peak_finger_contact_force=0.0, width_at_close=None,
                            width_after_lift=None, pieces_moved=[], pieces_into_bins={},
                            pieces_out_of_workspace=[], checked_bin=checked_bin)

    # The bin the grasp released over: its target, or the one the check chose.
    assert ClearDestination((Grasp(None),)) == ("Cu", (0.42, -0.03))
    assert ClearDestination((Grasp("CuAl"),)) == ("CuAl", (0.42, -0.03))
    # Sent back as a mixed pick: the piece still held is of a class no check named.
    assert ClearDestination((Grasp(BACK_TO_TRAY),)) == (BACK_TO_TRAY, (0.42, -0.03))
    assert ClearDestination(()) == (None, None)
    geometry = PrimitiveGeometry(floor_height=0.01, X_WT_home=X_WT_HOME,
                                 bin_centers={"Cu": BIN_CU}, motion=MotionConfig(),
                                 gripper_speed=0.1, X_WBrushHome=RigidTransform())
    records = (Grasp(BACK_TO_TRAY),)
    assert UpdateRiders((), ("scrap_001",), records) == (("scrap_001", BACK_TO_TRAY),)
    assert PlanClear((), records, 0.0, X_WT_HOME, geometry) is None
    plan, clear = PlanClear((("scrap_001", BACK_TO_TRAY),), records, 0.0, X_WT_HOME, geometry)
    assert clear == ClearInProgress(start_time=0.0, pieces=("scrap_001",),
                                    target_bin=BACK_TO_TRAY)
    lowered = plan.PoseAt(plan.phases["lower"][1]).translation()
    np.testing.assert_allclose(lowered, [0.42, -0.03, 0.01 + MotionConfig().return_release_height],
                               atol=1e-9)
    assert plan.OpeningAt(plan.phases["release"][1]) == MotionConfig().pregrasp_opening
    np.testing.assert_allclose(plan.PoseAt(plan.end_time).translation(),
                               X_WT_HOME.translation(), atol=1e-9)
    # A rider keeps its bin; a piece new on the gripper takes the latest grasp's; one no
    # longer held is dropped. Riders bound for two bins go back to the tray.
    records = (Grasp(None),)
    assert UpdateRiders((("a", "CuAl"), ("c", "Cu")), ("a", "b"), records) == (
        ("a", "CuAl"), ("b", "Cu"))
    assert UpdateRiders((("a", "CuAl"),), ("a",), ()) == (("a", "CuAl"),)
    assert UpdateRiders((), ("a",), ()) == ()
    _, clear = PlanClear((("a", "CuAl"), ("b", "Cu")), records, 0.0, X_WT_HOME, geometry)
    assert clear.target_bin == BACK_TO_TRAY and clear.pieces == ("a", "b")


def test_a_piece_on_a_pad_is_shaken_off_low_in_its_bin_and_the_release_ends_back_up():
    # Shaken off at the release height, a piece leaves with the stroke's speed and can fly
    # over the bin's wall (scrapsort/scenario.py, MotionConfig.shake_height).
    motion = MotionConfig()
    geometry = PrimitiveGeometry(floor_height=0.01, X_WT_home=X_WT_HOME,
                                 bin_centers={"Cu": BIN_CU}, motion=motion, gripper_speed=0.1,
                                 X_WBrushHome=RigidTransform())
    X_WT_release = TopDownGripperPose(BIN_CU[0], BIN_CU[1], BIN_CU[2] + motion.release_height,
                                      0.3)
    plans = (PlanReleaseRetry(5.0, X_WT_release, False, "Cu", geometry),
             PlanReleaseRetry(5.0, X_WT_release, True, "Cu", geometry),
             PlanClearGripper(5.0, X_WT_HOME, "Cu", geometry))
    for plan in plans:
        start, end = plan.phases["release"]
        p = np.array([plan.PoseAt(t).translation() for t in np.linspace(start, end, 801)])
        assert p[:, 2].min() == pytest.approx(BIN_CU[2] + motion.shake_height, abs=1e-9)
        # Over the bin's middle all along, the strokes along the closing axis only,
        assert np.linalg.norm(p[:, :2] - BIN_CU[:2], axis=1).max() <= (motion.shake_amplitude
                                                                        + 1e-9)
        # and back at the release height when the phase ends (a piece still on a pad is
        # then in the air, held), before going home.
        np.testing.assert_allclose(p[-1], [BIN_CU[0], BIN_CU[1],
                                           BIN_CU[2] + motion.release_height], atol=1e-9)
        assert plan.PoseAt(plan.end_time).IsNearlyEqualTo(X_WT_HOME, 1e-9)
    # The fingertips stay over the default bins' walls.
    assert motion.shake_height - FINGERTIP_BEYOND_TCP > max(b.wall_height
                                                            for b in Scenario().bins)
    # Over the tray (the pieces of a mixed pick sent back), it shakes where it released.
    X_WT_tray = TopDownGripperPose(0.42, -0.03, 0.01 + motion.return_release_height, 0.3)
    plan = PlanReleaseRetry(5.0, X_WT_tray, True, None, geometry)
    start, end = plan.phases["release"]
    z = [plan.PoseAt(t).translation()[2] for t in np.linspace(start, end, 201)]
    np.testing.assert_allclose(z, 0.01 + motion.return_release_height, atol=1e-9)


def test_a_clear_is_recorded_with_where_each_of_its_pieces_went():
    clear = ClearInProgress(start_time=1.23456, pieces=("a", "b", "c"), target_bin="Cu")
    record = RecordClear(clear, 4, 9.87654, {"a": "bin:Cu", "b": HELD, "c": "tray",
                                             "d": "bin:CuAl"})
    assert (record.after_action, record.start_time, record.end_time) == (4, 1.2346, 9.8765)
    assert record.pieces == ["a", "b", "c"] and record.target_bin == "Cu"
    # Only the clear's own pieces: "d" was in a bin before it.
    assert record.pieces_into_bins == {"a": "Cu"} and record.still_held == ["b"]


def test_a_grasp_with_its_own_opening_narrows_the_pads_on_the_way_and_opens_them_fully_after():
    geometry = PrimitiveGeometry(floor_height=0.01, X_WT_home=X_WT_HOME,
                                 bin_centers={"Cu": BIN_CU}, motion=MotionConfig(),
                                 gripper_speed=0.1, X_WBrushHome=RigidTransform())
    full = MotionConfig().pregrasp_opening

    def Plan(opening):
        return PlanGrasp(GraspAction(x=0.45, y=0.0, theta=0.0, target_bin="Cu",
                                     opening=opening), 0.0, X_WT_HOME, geometry)

    for opening, expected in ((None, full), (0.03, 0.03)):
        plan = Plan(opening)
        approach_start, approach_end = plan.phases["approach"]
        assert plan.OpeningAt(0.0) == expected
        assert plan.OpeningAt((approach_start + approach_end) / 2) == expected
        close_start, close_end = plan.phases["close"]
        assert plan.OpeningAt(close_start) == 0.0
        # The pads need opening / speed to close; the hold waits that plus a quarter second.
        assert close_end - close_start == pytest.approx(geometry.CloseDuration(expected))
        release_start, _ = plan.phases["release"]
        assert plan.OpeningAt(release_start) == full
    assert Plan(0.03).end_time < Plan(None).end_time


def test_a_grasp_with_a_fingertip_height_closes_that_far_above_the_floor():
    geometry = PrimitiveGeometry(floor_height=0.01, X_WT_home=X_WT_HOME,
                                 bin_centers={"Cu": BIN_CU}, motion=MotionConfig(),
                                 gripper_speed=0.1, X_WBrushHome=RigidTransform())

    def TcpAtClose(fingertip_height):
        plan = PlanGrasp(GraspAction(x=0.45, y=0.0, theta=0.0, target_bin="Cu",
                                     fingertip_height=fingertip_height), 0.0, X_WT_HOME,
                         geometry)
        close_start, close_end = plan.phases["close"]
        return plan.PoseAt((close_start + close_end) / 2).translation()[2]

    floor_tcp = 0.01 + MotionConfig().fingertip_clearance + FINGERTIP_BEYOND_TCP
    assert TcpAtClose(None) == pytest.approx(floor_tcp)
    assert TcpAtClose(0.013) == pytest.approx(0.01 + 0.013 + FINGERTIP_BEYOND_TCP)


def test_the_policy_is_told_every_grasp_that_sorted_nothing():
    def Record(index, action_type, outcome):
        return ActionRecord(index=index, start_time=0.0, end_time=1.0, action_type=action_type,
                            parameters={"x": [0.4, 0.41, 0.42, 0.43][index], "y": 0.0,
                                        "theta": 0.5},
                            confidence=1.0, outcome=outcome, failure_cause=None,
                            peak_finger_contact_force=0.0, width_at_close=None,
                            width_after_lift=None, pieces_moved=[], pieces_into_bins={},
                            pieces_out_of_workspace=[])

    records = (Record(0, "grasp", "missed"), Record(1, "grasp", "sorted_correctly"),
               Record(2, "push", "no_effect"), Record(3, "grasp", "wrong_bin"))
    assert FailedGrasps(records) == ((0, 0.4, 0.0, 0.5), (3, 0.43, 0.0, 0.5))
    assert FailedGrasps(()) == ()
