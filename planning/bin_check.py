"""Which class a grasp lifted, from the tray seen before the grasp and again from above a bin.

At the end of the carry the arm is over a bin, out of the overhead camera's view of the tray
(at the top of the lift it fills that view). The detections then and before the grasp say, by
class, how much of the tray's piece area went: a grasp aimed at one piece that lifted its
neighbour instead shows the neighbour's class losing a piece's area and the aimed-at class
losing none. The piece is then released over its own class's bin. The check reads the
detector's masks only (ground truth or Mask R-CNN alike), never the plant.

Where the camera's depth image is connected, the check also counts the tray pixels that
something stands on (``Occupied``): a piece the detector missed went with the grasp when the
tray lost more occupied area than its masks explain, and with its class unknown the pieces
go back over the tray.
"""

import dataclasses

import numpy as np

from perception.camera_geometry import CameraModel
from perception.detections import Detection
from planning.policies.base import WorkspaceBounds
from scrapsort.scenario import BinCheckConfig

# BinCheck.bin for pieces to be released back over the tray (a mixed multi-pick).
BACK_TO_TRAY = "tray"


@dataclasses.dataclass(frozen=True)
class TrayView:
    """The tray's detections summed up: each class's mask area (the union of its masks), px,
    and the median detection's area, px (0 with no detection)."""

    class_areas: dict[str, int]
    median_area: float
    # Tray pixels the depth image shows something standing on (Occupied), px; None without
    # a depth image.
    occupied_area: int | None = None


@dataclasses.dataclass(frozen=True)
class BinCheck:
    """What the check found: each class's area lost from the tray since the grasp began (px;
    negative when it grew, as when a lifted piece uncovers another), the classes that lost a
    piece, the bin to release over (BACK_TO_TRAY: back over the tray), and the median
    detection's area before the grasp (px), which the fractions of BinCheckConfig scale;
    and the occupied area lost that no class's masks explain (px; None without depth)."""

    area_lost: dict[str, int]
    lifted_classes: tuple[str, ...]
    bin: str
    median_area: float
    unseen_area_lost: int | None = None


def _FloorSight(camera: CameraModel,
                workspace: WorkspaceBounds) -> tuple[np.ndarray, np.ndarray]:
    """Each pixel's depth (along the optical axis, as the depth image measures it) where its
    line of sight meets the tray floor's plane, (H, W), and the (x, y) it meets it at,
    (H * W, 2)."""
    info = camera.intrinsics
    v, u = np.mgrid[0:info.height(), 0:info.width()]
    p_WC = camera.X_WC.translation()
    # Each pixel's ray at unit depth along the optical axis, then on to the floor's plane.
    p_W1 = camera.PixelsToWorld(u.ravel(), v.ravel(), np.ones(u.size))
    depth = (workspace.floor_height - p_WC[2]) / (p_W1[:, 2] - p_WC[2])
    p_WFloor = p_WC[:2] + depth[:, None] * (p_W1[:, :2] - p_WC[:2])
    return depth.reshape(u.shape), p_WFloor


def TrayPixels(camera: CameraModel, workspace: WorkspaceBounds) -> np.ndarray:
    """(H, W) bool: the pixels whose line of sight meets the tray floor's plane inside the
    tray's inner square, where the check looks.

    Pieces that left the tray can lie in the camera's view on the table beside it, and the
    arm over a bin hides some of them: counted, they would seem lifted by the grasp.
    """
    depth, p_WFloor = _FloorSight(camera, workspace)
    return workspace.Contains(p_WFloor).reshape(depth.shape) & (depth > 0)


def FloorDepth(camera: CameraModel, workspace: WorkspaceBounds) -> np.ndarray:
    """(H, W): the depth each pixel would read on the bare tray floor, m."""
    return _FloorSight(camera, workspace)[0]


def Occupied(depth: np.ndarray, floor_depth: np.ndarray, min_height: float) -> np.ndarray:
    """(H, W) bool: the pixels where the depth image (m; no return reads inf or 0) shows a
    surface at least ``min_height`` nearer than the floor: a piece, whether detected or not.
    """
    depth = np.asarray(depth, dtype=float).reshape(floor_depth.shape)
    return np.isfinite(depth) & (depth > 0) & (depth <= floor_depth - min_height)


def ViewTray(detections: list[Detection], tray_pixels: np.ndarray | None = None,
             occupied: np.ndarray | None = None) -> TrayView:
    """The class areas and the median detection area of ``detections``, counting only their
    pixels in ``tray_pixels`` (TrayPixels) when given, and only the detections with any there;
    and the area of ``occupied`` (Occupied) there, when given.
    """
    masks = [(detection.piece_class, detection.mask if tray_pixels is None
              else detection.mask & tray_pixels) for detection in detections]
    masks = [(piece_class, mask) for piece_class, mask in masks if mask.any()]
    areas: dict[str, int] = {}
    for piece_class in sorted({piece_class for piece_class, _ in masks}):
        union = np.logical_or.reduce([mask for c, mask in masks if c == piece_class])
        areas[piece_class] = int(union.sum())
    median = float(np.median([mask.sum() for _, mask in masks])) if masks else 0.0
    occupied_area = None
    if occupied is not None:
        occupied_area = int((occupied if tray_pixels is None else occupied & tray_pixels).sum())
    return TrayView(class_areas=areas, median_area=median, occupied_area=occupied_area)


def CheckBin(target_bin: str, classes: tuple[str, ...], before: TrayView, after: TrayView,
             config: BinCheckConfig) -> BinCheck:
    """The bin to release over: ``target_bin``, unless the target class lost less than
    ``config.kept_fraction`` of the median piece's area and exactly one other class lost at
    least ``config.lost_fraction`` of it, which then names the bin. A grasp that lifted
    nothing keeps the target, and so does a mixed multi-pick (both lost a piece), unless
    ``config.return_mixed`` and every class lost at least ``config.mixed_fraction`` of the
    median area: then BACK_TO_TRAY.

    With both views' occupied areas (a depth image), the occupied area lost beyond what the
    classes lost (each at least 0) is a piece no mask covered; at least
    ``config.unseen_fraction`` of the median area of it, with ``config.return_unseen``, also
    sends the pieces BACK_TO_TRAY: one of them is of a class nobody saw."""
    lost = {c: before.class_areas.get(c, 0) - after.class_areas.get(c, 0) for c in classes}
    lifted = tuple(c for c in classes if lost[c] >= config.lost_fraction * before.median_area)
    chosen = target_bin
    if (len(lifted) == 1 and lifted[0] != target_bin
            and lost.get(target_bin, 0) < config.kept_fraction * before.median_area):
        chosen = lifted[0]
    if config.return_mixed and classes and all(
            lost[c] >= config.mixed_fraction * before.median_area for c in classes):
        chosen = BACK_TO_TRAY
    unseen = None
    if before.occupied_area is not None and after.occupied_area is not None:
        unseen = (before.occupied_area - after.occupied_area
                  - sum(max(0, value) for value in lost.values()))
        if (config.return_unseen and before.median_area > 0
                and unseen >= config.unseen_fraction * before.median_area):
            chosen = BACK_TO_TRAY
    return BinCheck(area_lost=lost, lifted_classes=lifted, bin=chosen,
                    median_area=before.median_area, unseen_area_lost=unseen)
