"""Which class a grasp lifted, from the tray seen before the grasp and again from above a bin.

At the end of the carry the arm is over a bin, out of the overhead camera's view of the tray
(at the top of the lift it fills that view). The detections then and before the grasp say, by
class, how much of the tray's piece area went: a grasp aimed at one piece that lifted its
neighbour instead shows the neighbour's class losing a piece's area and the aimed-at class
losing none. The piece is then released over its own class's bin. The check reads the
detector's masks only (ground truth or Mask R-CNN alike), never the plant.
"""

import dataclasses

import numpy as np

from perception.detections import Detection
from scrapsort.scenario import BinCheckConfig

# BinCheck.bin for pieces to be released back over the tray (a mixed multi-pick).
BACK_TO_TRAY = "tray"


@dataclasses.dataclass(frozen=True)
class TrayView:
    """The tray's detections summed up: each class's mask area (the union of its masks), px,
    and the median detection's area, px (0 with no detection)."""

    class_areas: dict[str, int]
    median_area: float


@dataclasses.dataclass(frozen=True)
class BinCheck:
    """What the check found: each class's area lost from the tray since the grasp began (px;
    negative when it grew, as when a lifted piece uncovers another), the classes that lost a
    piece, the bin to release over (BACK_TO_TRAY: back over the tray), and the median
    detection's area before the grasp (px), which the fractions of BinCheckConfig scale."""

    area_lost: dict[str, int]
    lifted_classes: tuple[str, ...]
    bin: str
    median_area: float


def ViewTray(detections: list[Detection]) -> TrayView:
    """The class areas and the median detection area of ``detections``."""
    areas: dict[str, int] = {}
    for piece_class in sorted({detection.piece_class for detection in detections}):
        union = np.logical_or.reduce([detection.mask for detection in detections
                                      if detection.piece_class == piece_class])
        areas[piece_class] = int(union.sum())
    median = float(np.median([d.area for d in detections])) if detections else 0.0
    return TrayView(class_areas=areas, median_area=median)


def CheckBin(target_bin: str, classes: tuple[str, ...], before: TrayView, after: TrayView,
             config: BinCheckConfig) -> BinCheck:
    """The bin to release over: ``target_bin``, unless the target class lost less than
    ``config.kept_fraction`` of the median piece's area and exactly one other class lost at
    least ``config.lost_fraction`` of it, which then names the bin. A grasp that lifted
    nothing keeps the target, and so does a mixed multi-pick (both lost a piece), unless
    ``config.return_mixed`` and every class lost at least ``config.mixed_fraction`` of the
    median area: then BACK_TO_TRAY."""
    lost = {c: before.class_areas.get(c, 0) - after.class_areas.get(c, 0) for c in classes}
    lifted = tuple(c for c in classes if lost[c] >= config.lost_fraction * before.median_area)
    chosen = target_bin
    if (len(lifted) == 1 and lifted[0] != target_bin
            and lost.get(target_bin, 0) < config.kept_fraction * before.median_area):
        chosen = lifted[0]
    if config.return_mixed and classes and all(
            lost[c] >= config.mixed_fraction * before.median_area for c in classes):
        chosen = BACK_TO_TRAY
    return BinCheck(area_lost=lost, lifted_classes=lifted, bin=chosen,
                    median_area=before.median_area)
