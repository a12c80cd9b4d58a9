"""The checks of a loaded scenario: each impossible value is answered with one line naming it
(UserInputError), before anything is built or written."""

from __future__ import annotations

import pathlib
from typing import TYPE_CHECKING

from perception.datasets.config import ValidateDatasetConfig
from scrapsort.errors import UserInputError

if TYPE_CHECKING:
    from scrapsort.scenario import Scenario


def ValidateScenario(scenario: Scenario) -> None:
    """Raises UserInputError naming the first impossible value of the scenario."""
    bin_classes = [bin_config.piece_class for bin_config in scenario.bins]
    if len(set(bin_classes)) != len(bin_classes):
        raise UserInputError(f"bins: each piece class needs exactly one bin, got {bin_classes}")
    for piece_class, fraction in scenario.scrap.class_fractions.items():
        if fraction > 0 and piece_class not in bin_classes:
            raise UserInputError(
                f"scrap.class_fractions: class '{piece_class}' has no bin (bins: {bin_classes})"
            )
    maximum_pieces = MaximumPieceCount(scenario)
    if not 0 <= scenario.num_pieces <= maximum_pieces:
        raise UserInputError(
            f"num_pieces: {scenario.num_pieces} is impossible, the tray holds 0 to "
            f"{maximum_pieces} pieces"
        )
    if scenario.pile.kind not in ("pile", "scattered", "placed"):
        raise UserInputError(
            f"pile.kind: '{scenario.pile.kind}' is not 'pile', 'scattered' or 'placed'")
    if scenario.pile.kind == "placed" and (
            len(scenario.pile.placements) != scenario.num_pieces
            or any(len(placement) != 3 for placement in scenario.pile.placements)):
        raise UserInputError("pile.placements needs one [x, y, yaw] per piece for kind 'placed'")
    aluminium_check = scenario.perception.aluminium_check
    if aluminium_check and scenario.perception.detector != "maskrcnn":
        raise UserInputError("perception.aluminium_check is for the maskrcnn detector")
    if (aluminium_check and aluminium_check != "shipped"
            and not pathlib.Path(aluminium_check).is_file()):
        raise UserInputError(f"perception.aluminium_check: {aluminium_check} is not a file")
    for name, close_look in (("perception.close_look", scenario.perception.close_look),
                             ("episode.bin_check.lifted_look",
                              scenario.episode.bin_check.lifted_look)):
        if close_look and close_look != "shipped" and not pathlib.Path(close_look).is_file():
            raise UserInputError(f"{name}: {close_look} is not a file")
    if scenario.perception.detector not in ("ground_truth", "maskrcnn"):
        raise UserInputError(f"perception.detector: '{scenario.perception.detector}' is not "
                             "'ground_truth' or 'maskrcnn'")
    for action in scenario.episode.script:
        if action.type not in ("grasp", "push"):
            raise UserInputError(f"episode.script: action type '{action.type}' is not 'grasp' "
                                 "or 'push'")
    for name in ("push_below_confidence", "push_below_confidence_after_failure",
                 "prefer_class_score"):
        if not 0.0 <= getattr(scenario.episode.push_grasp, name) <= 1.0:
            raise UserInputError(f"episode.push_grasp.{name} must be within 0 to 1")
    if scenario.episode.push_grasp.grasp_below_top < 0.0:
        raise UserInputError("episode.push_grasp.grasp_below_top must not be negative (the "
                             "pads would close above the piece)")
    if scenario.episode.push_grasp.push_candidates < 1:
        raise UserInputError("episode.push_grasp.push_candidates must be at least 1")
    if not scenario.episode.push_grasp.fitted_opening_clearance > 0.0:
        raise UserInputError("episode.push_grasp.fitted_opening_clearance must be positive")
    if scenario.episode.push_grasp.avoid_recent_failures < 0:
        raise UserInputError("episode.push_grasp.avoid_recent_failures must be 0 (none) or "
                             "positive")
    for name in ("failed_grasp_exclusion_radius", "failed_grasp_exclusion_angle",
                 "minimum_grip_chord", "recent_failure_radius", "centred_grip_reach",
                 "inner_grip_margin", "balanced_grip_reach", "other_class_clearance"):
        if not getattr(scenario.episode.push_grasp, name) >= 0.0:
            raise UserInputError(f"episode.push_grasp.{name} must be 0 (none) or positive")
    check = scenario.episode.bin_check
    if (not 0.0 <= check.kept_fraction <= check.lost_fraction or check.mixed_fraction < 0.0
            or check.mixed_total_fraction < 0.0):
        raise UserInputError("episode.bin_check: kept_fraction must be within 0 and "
                             "lost_fraction, and mixed_fraction and mixed_total_fraction 0 "
                             "or more")
    if not (check.unseen_fraction > 0.0 and check.height_change > 0.0
            and check.mask_margin >= 0):
        raise UserInputError("episode.bin_check: unseen_fraction and height_change must be "
                             "positive, and mask_margin 0 or more")
    if scenario.episode.max_actions < 1:
        raise UserInputError("episode.max_actions must be at least 1")
    motion = scenario.motion
    if (min(motion.release_retries, motion.clear_attempts, motion.final_clear_attempts) < 0
            or motion.shake_cycles < 1):
        raise UserInputError("motion.release_retries, clear_attempts and final_clear_attempts "
                             "must be 0 (none) or more, and motion.shake_cycles at least 1")
    for name in ("shake_amplitude", "shake_period", "move_duration", "approach_duration",
                 "lift_duration", "carry_duration", "lower_duration", "push_duration"):
        if not getattr(motion, name) > 0.0:
            raise UserInputError(f"motion.{name} must be positive, got {getattr(motion, name)}")
    if not 0.0 < motion.shake_height <= motion.release_height:
        raise UserInputError(f"motion.shake_height must be above 0 and at most "
                             f"motion.release_height ({motion.release_height}), got "
                             f"{motion.shake_height}")
    sleep = scenario.sleep
    for name in ("linear_speed", "angular_speed", "still_time", "tool_distance",
                 "piece_distance", "check_interval"):
        if not getattr(sleep, name) > 0:
            raise UserInputError(f"sleep.{name} must be positive, got {getattr(sleep, name)}")
    if not scenario.max_piece_angular_speed >= 0.0:
        raise UserInputError(f"max_piece_angular_speed must be 0 (no limit) or positive, got "
                             f"{scenario.max_piece_angular_speed}")
    if not 20.0 <= scenario.gripper.grip_force <= 235.0:
        raise UserInputError("gripper.grip_force must be within the 2F-85's 20 to 235 N")
    if len(scenario.arm.home_positions) != 6:
        raise UserInputError("arm.home_positions needs 6 joint angles")
    for name, values, length in (
        ("tray.center", scenario.tray.center, 2),
        ("tray.color", scenario.tray.color, 4),
        ("camera.position", scenario.camera.position, 3),
        ("pile.center", scenario.pile.center, 2),
        ("brush_holder.center", scenario.brush_holder.center, 2),
    ):
        if len(values) != length:
            raise UserInputError(f"{name} needs {length} numbers, got {values}")
    try:
        ValidateDatasetConfig(scenario.dataset)
    except ValueError as error:
        raise UserInputError(str(error)) from None


def MaximumPieceCount(scenario: Scenario) -> int:
    """The most pieces the tray floor can take in one layer, a generous bound."""
    largest = scenario.scrap.longest_dimension_range[1]
    return int((scenario.tray.inner_width / largest) ** 2 * 2)
