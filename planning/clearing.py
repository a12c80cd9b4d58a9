"""Clearing the gripper between actions: a piece still on a pad once an action has settled
is carried back over the bin its grasp released over and shaken off (PlanClearGripper,
motion.clear_attempts), and each try is recorded as a GripperClear.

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


def PlanClear(records: tuple[ActionRecord, ...], held: tuple[str, ...], time: float,
              X_WT_start: RigidTransform, geometry: PrimitiveGeometry
              ) -> tuple[MotionPlan, ClearInProgress] | None:
    """The plan and the clear's start for the pieces ``held`` on the gripper (by name), from
    the tcp's pose X_WT_start at ``time``: over the latest grasp's bin, or over where it
    grasped when its pieces went back to the tray; None with nothing held or no grasp yet."""
    target_bin, grasp_xy = ClearDestination(records) if held else (None, None)
    if target_bin is None:
        return None
    plan = PlanClearGripper(time, X_WT_start,
                            grasp_xy if target_bin == BACK_TO_TRAY else target_bin, geometry)
    return plan, ClearInProgress(start_time=time, pieces=held, target_bin=target_bin)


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
