"""Clearing the gripper between actions: a piece still on a pad once an action has settled
(a rider) is carried back over the bin it was grasped for and shaken off (PlanClearGripper,
motion.clear_attempts; more with the tray empty, motion.final_clear_attempts), and each try
is recorded as a GripperClear.

A rider keeps the bin of the grasp that lifted it (Riders) through the actions it rides
along with: a copper piece stuck on a pad since a grasp for the Cu bin is not shaken off
over the CuAl bin because the next grasp went there.

The planner (planning/planner.py) runs the clear's plan in its CLEARING mode; what is
decided here is where the piece goes and what the record says.
"""

import dataclasses

from pydrake.math import RigidTransform

from planning.actions import ActionRecord, GripperClear
from planning.bin_check import BACK_TO_TRAY
from planning.judge import HELD
from planning.motion import MotionPlan
from planning.primitives import PlanClearGripper, PrimitiveGeometry


@dataclasses.dataclass(frozen=True)
class ClearInProgress:
    """A clear under way: when it began, the pieces on the gripper then (by name), and where
    they are taken (a bin's class, or BACK_TO_TRAY)."""

    start_time: float
    pieces: tuple[str, ...]
    target_bin: str


def ClearDestination(records: tuple[ActionRecord, ...]
                     ) -> tuple[str | None, tuple[float, float] | None]:
    """Where a piece still on the gripper is taken, and the latest grasp's (x, y): the bin
    that grasp released over (its target, or the bin check's), or BACK_TO_TRAY when the check
    sent its pieces back as a mixed pick, whose piece left on a pad belongs in no bin the
    station can name; (None, None) without a grasp."""
    for record in reversed(records):
        if record.action_type == "grasp":
            xy = (record.parameters["x"], record.parameters["y"])
            return record.checked_bin or record.parameters["target_bin"], xy
    return None, None


# The pieces on the gripper between actions, by name, each with the bin it is cleared over.
Riders = tuple[tuple[str, str], ...]


def UpdateRiders(riders: Riders, held: tuple[str, ...],
                 records: tuple[ActionRecord, ...]) -> Riders:
    """The riders once an action has settled with the pieces ``held`` (by name): a piece that
    rode before keeps its bin; one new on the gripper takes the latest grasp's destination
    (ClearDestination); a piece no longer held is no rider. None before the first grasp."""
    bins = dict(riders)
    latest, _ = ClearDestination(records)
    return tuple((name, target_bin) for name in held
                 if (target_bin := bins.get(name, latest)) is not None)


def PlanClear(riders: Riders, records: tuple[ActionRecord, ...], time: float,
              X_WT_start: RigidTransform, geometry: PrimitiveGeometry
              ) -> tuple[MotionPlan, ClearInProgress] | None:
    """The plan and the clear's start for the ``riders`` (UpdateRiders), from the tcp's pose
    X_WT_start at ``time``: over their bin, or over where the latest grasp grasped when they
    belong back in the tray, or to bins that differ (no one bin is right for all); None
    with no rider."""
    if not riders:
        return None
    bins = {target_bin for _, target_bin in riders}
    target_bin = bins.pop() if len(bins) == 1 else BACK_TO_TRAY
    _, grasp_xy = ClearDestination(records)
    plan = PlanClearGripper(time, X_WT_start,
                            grasp_xy if target_bin == BACK_TO_TRAY else target_bin, geometry)
    return plan, ClearInProgress(start_time=time, pieces=tuple(name for name, _ in riders),
                                 target_bin=target_bin)


def RecordClear(clear: ClearInProgress, after_action: int, time: float,
                where: dict[str, str]) -> GripperClear:
    """The record of ``clear`` ending at ``time``, the last action's index ``after_action``,
    from ``where`` each piece is now (by name: a judge location, "bin:<class>" or HELD)."""
    return GripperClear(
        after_action=after_action, start_time=round(clear.start_time, 4),
        end_time=round(time, 4), target_bin=clear.target_bin, pieces=list(clear.pieces),
        pieces_into_bins={name: where[name].removeprefix("bin:") for name in clear.pieces
                          if where[name].startswith("bin:")},
        still_held=[name for name in clear.pieces if where[name] == HELD])
