"""Typed records of the policy's actions and of what became of them."""

import dataclasses
import enum


@dataclasses.dataclass(frozen=True)
class GraspAction:
    """A top-down grasp at (x, y) on the tray floor, closing across angle theta.

    Attributes:
        x, y: Grasp point in the world frame, m.
        theta: Direction of the line between the pads in the world xy plane, rad.
        target_bin: The class whose bin the piece goes to.
        confidence: The policy's confidence that the grasp succeeds, in [0, 1].
        opening: The pads' opening for the descent, m; None opens them to the motion
            config's pre-grasp opening.
        class_score: The detector's score of the piece the pads close over (the detection
            with the most cells between them), its confidence in the class that names the
            bin; None where the policy saw no detection there or uses none.
        fingertip_height: How far above the tray floor the fingertips stop for the close, m;
            None: the motion config's ``fingertip_clearance`` (they skim the floor).
        other_class_gap: How far the piece the pads close over lay, as the policy saw it,
            from the nearest detection of another class, m (grasp_mask.GapsToOtherClass: 0
            touching); None where the policy saw no such pair or uses no detections.
    """

    x: float
    y: float
    theta: float
    target_bin: str
    confidence: float = 1.0
    opening: float | None = None
    class_score: float | None = None
    fingertip_height: float | None = None
    other_class_gap: float | None = None


@dataclasses.dataclass(frozen=True)
class PushAction:
    """A fixed-distance horizontal sweep with the brush from (x, y) along direction theta."""

    x: float
    y: float
    theta: float
    confidence: float = 1.0


Action = GraspAction | PushAction


class Outcome(enum.Enum):
    """What became of an action, judged from the plant state."""

    SORTED_CORRECTLY = "sorted_correctly"  # One piece grasped and put in its bin.
    WRONG_BIN = "wrong_bin"  # One piece grasped and put in another class's bin.
    MULTI_PICK = "multi_pick"  # Several pieces ended in the bin at once.
    # A mixed multi-pick seen by the bin check and released back over the tray.
    RETURNED_TO_TRAY = "returned_to_tray"
    DROPPED_IN_TRANSIT = "dropped_in_transit"  # Held after the lift, lost before the release.
    # Held until the pads opened over the bin, then landed outside it (bounced out, or fell
    # past its wall).
    LOST_AT_RELEASE = "lost_at_release"
    STUCK_TO_GRIPPER = "stuck_to_gripper"  # Still on the pads when they opened over the bin.
    MISSED = "missed"  # Nothing between the pads after closing.
    # Pinched between the pads when they had closed, not held at the top of the lift.
    SLIPPED_IN_LIFT = "slipped_in_lift"
    COLLISION = "collision"  # The fingers landed on a piece or a tray wall; nothing grasped.
    PUSHED = "pushed"  # A push moved pieces and none left the workspace.
    PUSHED_OUT = "pushed_out"  # Pieces left the workspace during the action.
    NO_EFFECT = "no_effect"  # A push that moved no piece.
    UNREACHABLE = "unreachable"  # Differential IK could not follow the reach to the piece.
    TIMEOUT = "timeout"  # The episode's time budget ran out during the action.


# The fixed taxonomy of failure causes (ActionRecord.failure_cause), in report order.
FAILURE_CAUSES = (
    "missed",  # Nothing between the pads after closing.
    "collision",  # The fingers landed on a piece or a tray wall.
    "slipped_in_lift",  # Pinched when the pads had closed, out of them at the lift's top.
    "dropped_in_transit",  # Held after the lift, slipped or dropped before the bin.
    "lost_at_release",  # Held over the bin until the release, but did not end in it.
    "stuck_to_gripper",  # Still on the pads after the release.
    "multi_pick",  # Several pieces lifted at once: into a bin, or (bin check) back to the tray.
    "wrong_bin",  # One piece put into another class's bin (misclassified).
    "pushed_out_of_workspace",  # A piece left the tray and landed in no bin.
    "unreachable",  # Differential IK could not follow the motion.
    "timeout",  # The action did not finish in its time budget.
)
# Radius around an action point within which pieces count as its clutter, m.
CLUTTER_RADIUS = 0.05


@dataclasses.dataclass(frozen=True)
class ActionRecord:
    """One line of episode.jsonl."""

    index: int
    start_time: float
    end_time: float
    action_type: str  # "grasp" or "push".
    parameters: dict
    confidence: float
    outcome: str
    failure_cause: str | None
    peak_finger_contact_force: float  # N, largest pad-piece contact force during the action.
    width_at_close: float | None  # Pad opening when closed on the piece, m (grasps).
    width_after_lift: float | None  # Pad opening at the top of the lift, m (grasps).
    pieces_moved: list[str]  # Pieces that moved by more than 5 mm.
    pieces_into_bins: dict[str, str]  # Piece name -> bin class it ended in, this action.
    pieces_out_of_workspace: list[str]  # Pieces that left the tray and are in no bin.
    # Clutter when the action started: pieces in the tray, and of them those whose centre lay
    # within CLUTTER_RADIUS of the action point (x, y).
    pieces_in_tray_before: int = 0
    pieces_near_action: int = 0
    # Finger contact force on the held pieces at the top of the lift, N (grasps).
    finger_force_at_lift: float | None = None
    # Each piece held at the top of the lift (grasps): its centre of mass's distance from the
    # line through the pads' centres, across the pads (the horizontal lever arm of its weight
    # about that line), m.
    offset_across_pads_at_lift: dict[str, float] = dataclasses.field(default_factory=dict)
    # ... and how far down the approach axis from the pads' centres (positive towards the
    # fingertips, which reach planning.primitives.FINGERTIP_BEYOND_TCP, 18 mm), m: a piece
    # held at the tips can slide off them.
    depth_down_pads_at_lift: dict[str, float] = dataclasses.field(default_factory=dict)
    # Largest displacement of a held piece relative to the fingers between the top of the lift
    # and the release, m (grasps): slip in transport.
    slip_during_transport: float | None = None
    # Largest finger contact force on pieces that were not lifted (neighbours), N.
    neighbour_contact_force: float = 0.0
    # Pieces moved by the action that were neither carried nor put into a bin.
    pieces_disturbed: list[str] = dataclasses.field(default_factory=list)
    # Pieces both pads pressed on when they had closed (grasps; planner.PINCH_FORCE): a
    # grasp that pinched one and held none at the top of the lift slipped in the lift.
    pieces_pinched_at_close: list[str] = dataclasses.field(default_factory=list)
    # Pieces between the pads at the top of the lift (grasps): two or more is a multi-pick,
    # whether it went into a bin or back over the tray.
    pieces_lifted: list[str] = dataclasses.field(default_factory=list)
    # Largest distance between the commanded and the actual tcp position, m.
    tracking_error: float = 0.0
    # Release retries (shakes) the grasp needed because a piece stayed on a pad.
    release_retries: int = 0
    # The look at the tray from above the bin (episode.bin_check; grasps): each class's area
    # lost from the tray since the grasp began, px (pixel by pixel with the depth image, else
    # its masks' area), and the bin the pads opened over
    # (the target's, or that of the one class that lost a piece when the target's lost none),
    # and the median detection's area before the grasp, px, that the check's fractions scale;
    # empty and None when no check ran.
    tray_area_lost: dict[str, int] = dataclasses.field(default_factory=dict)
    checked_bin: str | None = None
    tray_median_area: float | None = None
    # The area the tray lost where no mask was before the grasp, px (depth image, pixel by
    # pixel): a piece no mask covered went with the grasp (None: no depth image or no check).
    tray_unseen_area_lost: int | None = None
    # The area the whole tray lost, px (depth image; None without one or without a check).
    tray_total_area_lost: int | None = None
    # The check's lifted look (episode.bin_check.lifted_look): its class of each silhouette
    # that fell, largest first; empty without one.
    lifted_look_classes: list[str] = dataclasses.field(default_factory=list)


@dataclasses.dataclass(frozen=True)
class GripperClear:
    """A move between actions that takes pieces still on the gripper over a bin and shakes
    them off there (motion.clear_attempts); not an action of the policy's, so it counts in
    no action total. One entry of summary.json's ``gripper_clears``."""

    after_action: int  # Index of the action that left the pieces on the gripper.
    start_time: float
    end_time: float
    target_bin: str  # The last grasp's bin, or "tray" (bin_check.BACK_TO_TRAY).
    pieces: list[str]  # On the gripper when the clear began.
    pieces_into_bins: dict[str, str]  # Piece name -> bin it ended in.
    still_held: list[str]  # Still on the gripper when the arm was home again.


def FailedGrasps(records: tuple[ActionRecord, ...]) -> tuple[tuple[int, float, float, float], ...]:
    """(action index, x, y, theta) of each grasp among ``records`` that sorted nothing."""
    return tuple((record.index, record.parameters["x"], record.parameters["y"],
                  record.parameters["theta"]) for record in records
                 if record.action_type == "grasp"
                 and record.outcome != Outcome.SORTED_CORRECTLY.value)
