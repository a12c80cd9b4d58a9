"""The values of an action's record (planning.actions.ActionRecord) that the planner derives
from what it watched: the action's parameters, the clutter around it, and where the held
pieces sat in the pads at the top of the lift, and what the bin check found."""

import numpy as np
from pydrake.math import RigidTransform

from planning.actions import CLUTTER_RADIUS, Action, GraspAction
from planning.bin_check import BinCheck
from planning.judge import TRAY


def Clutter(action: Action, positions: np.ndarray, locations) -> dict[str, int]:
    """The pieces in the tray when the action began, and of them those whose centre lay
    within CLUTTER_RADIUS of its point."""
    in_tray = [p for p, location in zip(positions, locations, strict=True) if location == TRAY]
    near = [p for p in in_tray
            if np.hypot(p[0] - action.x, p[1] - action.y) <= CLUTTER_RADIUS]
    return {"pieces_in_tray_before": len(in_tray), "pieces_near_action": len(near)}


def OffsetsAcrossPads(X_FPieces: tuple[tuple[int, RigidTransform], ...],
                      names: dict[int, str]) -> dict[str, float]:
    """Each piece's distance from the line through the pads' centres, across the pads, m:
    |x_F| of its pose in the left finger's frame F (the pads close along y_F, their centres
    at x_F = 0; a piece's body origin is its centre of mass, models/scrap/body.py)."""
    return {names[body]: round(abs(float(X_FP.translation()[0])), 5)
            for body, X_FP in X_FPieces}


def DepthsDownPads(X_FPieces: tuple[tuple[int, RigidTransform], ...],
                   names: dict[int, str], X_BT: RigidTransform) -> dict[str, float]:
    """Each piece's distance down the approach axis from the pads' centres (the tcp T), m:
    z of its pose in the left finger's frame F less the tcp's z in the gripper base B (the
    finger moves along y_B only, so F and B share their z axis and its origin)."""
    return {names[body]: round(float(X_FP.translation()[2] - X_BT.translation()[2]), 5)
            for body, X_FP in X_FPieces}


def Rounded(value: float | None, digits: int = 5) -> float | None:
    return None if value is None else round(float(value), digits)


def ActionParameters(action: Action) -> dict:
    parameters = {"x": round(action.x, 5), "y": round(action.y, 5),
                  "theta": round(action.theta, 5)}
    if isinstance(action, GraspAction):
        parameters["target_bin"] = action.target_bin
        if action.opening is not None:
            parameters["opening"] = round(action.opening, 5)
        if action.class_score is not None:
            parameters["class_score"] = round(action.class_score, 4)
        if action.fingertip_height is not None:
            parameters["fingertip_height"] = round(action.fingertip_height, 5)
        if action.other_class_gap is not None:
            parameters["other_class_gap"] = round(action.other_class_gap, 4)
    return parameters


def BinCheckFields(check: BinCheck | None) -> dict:
    """The record's fields of the grasp's bin check (None: no check ran)."""
    return {
        "tray_area_lost": dict(check.area_lost) if check else {},
        "checked_bin": check.bin if check else None,
        "tray_median_area": check.median_area if check else None,
        "tray_unseen_area_lost": check.unseen_area_lost if check else None,
        "tray_total_area_lost": check.total_area_lost if check else None,
        "lifted_look_classes": list(check.looked_classes) if check else [],
    }
