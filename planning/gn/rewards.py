"""The Grasp Network's rewards (paper Sec. V-C), from what the judge says became of a grasp.

+1: the grasp succeeded and what it carried went into the correct bin.
 0: the grasp failed: finger collision, a miss, a piece slipped in the lift, dropped in
    transit or stuck to the pads, an unreachable motion or a timeout (nothing was sorted,
    rightly or wrongly).
-1: the grasp succeeded but sorted wrongly: one piece into another class's bin
    (misclassification), or several pieces at once of which any is in another class's bin
    (a multi-pick of mixed classes).

A multi-pick whose pieces are all of the bin's class earns +1: every piece carried is sorted
correctly, which is what the paper rewards; only mixing is punished. (The planner's
``last_grasp_failed`` counts every multi-pick as a failure; Alg. 2 then pushes more readily.)
"""

from collections.abc import Mapping

from planning.actions import ActionRecord, Outcome

SORTED_REWARD = 1.0
FAILED_REWARD = 0.0
WRONGLY_SORTED_REWARD = -1.0

_FAILED_GRASPS = (Outcome.MISSED, Outcome.COLLISION, Outcome.SLIPPED_IN_LIFT,
                  Outcome.DROPPED_IN_TRANSIT, Outcome.LOST_AT_RELEASE, Outcome.STUCK_TO_GRIPPER,
                  Outcome.UNREACHABLE, Outcome.TIMEOUT, Outcome.RETURNED_TO_TRAY)


def GraspReward(outcome: Outcome, pieces_into_bins: Mapping[str, str] | None = None,
                piece_classes: Mapping[str, str] | None = None) -> float:
    """The reward of a grasp.

    Args:
        outcome: What the judge said became of the grasp.
        pieces_into_bins: Piece name -> class of the bin it went into during the grasp;
            needed for a multi-pick.
        piece_classes: Piece name -> its true class; needed for a multi-pick.

    Raises:
        ValueError: a push outcome, or a multi-pick without the pieces' bins and classes.
    """
    if outcome == Outcome.SORTED_CORRECTLY:
        return SORTED_REWARD
    if outcome == Outcome.WRONG_BIN:
        return WRONGLY_SORTED_REWARD
    if outcome in _FAILED_GRASPS:
        return FAILED_REWARD
    if outcome == Outcome.MULTI_PICK:
        if not pieces_into_bins or piece_classes is None:
            raise ValueError("a multi-pick's reward needs the pieces' bins and classes")
        unknown = sorted(set(pieces_into_bins) - set(piece_classes))
        if unknown:
            raise ValueError(f"no class for pieces {unknown}")
        correct = all(piece_classes[name] == bin_class
                      for name, bin_class in pieces_into_bins.items())
        return SORTED_REWARD if correct else WRONGLY_SORTED_REWARD
    raise ValueError(f"'{outcome.value}' is not the outcome of a grasp")


def RecordReward(record: ActionRecord, piece_classes: Mapping[str, str]) -> float:
    """The reward of a grasp's episode record (its outcome and the pieces it binned)."""
    if record.action_type != "grasp":
        raise ValueError(f"action {record.index} is a {record.action_type}, not a grasp")
    return GraspReward(Outcome(record.outcome), record.pieces_into_bins, piece_classes)
