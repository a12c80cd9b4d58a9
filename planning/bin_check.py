"""Which class a grasp lifted, from the tray seen before the grasp and again from above a bin.

At the end of the carry the arm is over a bin, out of the overhead camera's view of the tray
(at the top of the lift it fills that view). The detections then and before the grasp say, by
class, how much of the tray's piece area went: a grasp aimed at one piece that lifted its
neighbour instead shows the neighbour's class losing a piece's area and the aimed-at class
losing none. The piece is then released over its own class's bin. The check reads the
detector's masks (ground truth or Mask R-CNN alike) and the camera's depth image, never the
plant.

Where the camera's depth image is connected, the check counts pixel by pixel instead: the
pixels inside each class's masks of the first look whose surface fell (something left
there), and those outside every mask, where a piece the detector missed stood. When such a
piece went with the grasp its class is unknown, and the pieces go back over the tray.

With a lifted look (``episode.bin_check.lifted_look``: the close look of
perception/maskrcnn/close_look.py), the pixels whose surface fell are also the lifted pieces'
silhouettes as the look before the grasp saw them, and the look classifies each from that
frame: the class of what was lifted, whatever mask covered it. A mask the detector merged
over a Cu piece lying on a CuAl one is called CuAl; the grasp lifts the Cu piece, its mask's
area goes, and only the look at the lifted silhouette says Cu.
"""

import dataclasses
from typing import Protocol

import cv2
import numpy as np

from perception.camera_geometry import CameraModel
from perception.detections import Detection
from planning.policies.base import WorkspaceBounds
from scrapsort.scenario import BinCheckConfig

# BinCheck.bin for pieces to be released back over the tray (a mixed multi-pick).
BACK_TO_TRAY = "tray"
# How near a region that fell the pixels that rose are counted, px (LiftedSilhouettes): a
# nudged piece's two crescents lie its width less the nudge apart, and the pieces are 6-12 mm
# wide, 5-11 of the camera's 1.1 mm pixels.
MOVED_RING = 8


@dataclasses.dataclass(frozen=True)
class TrayView:
    """The tray's detections summed up: each class's mask area (the union of its masks), px,
    and the median detection's area, px (0 with no detection); and, for the pixel-wise check,
    each class's union mask itself and, with a depth image, each pixel's height above the
    floor (both over the tray's pixels only, where ViewTray is given them)."""

    class_areas: dict[str, int]
    median_area: float
    # (H, W) bool, by class; compared by the areas above, not pixel by pixel.
    class_masks: dict[str, np.ndarray] = dataclasses.field(default_factory=dict,
                                                           compare=False)
    # (H, W) float32, m: how far above the floor the depth image sees a surface (0 where no
    # surface returns, and off the tray's pixels); None without a depth image.
    height: np.ndarray | None = dataclasses.field(default=None, compare=False)
    # The frame itself, for a lifted look: (H, W, 3) uint8 colour and (H, W) float32 depth,
    # m (inf or 0: no return); None where not kept (the look after the carry needs neither).
    rgb: np.ndarray | None = dataclasses.field(default=None, compare=False)
    depth: np.ndarray | None = dataclasses.field(default=None, compare=False)


class LiftedPieceClassifier(Protocol):
    """Names the class of each of ``masks``, the (H, W) bool silhouettes of the pieces a grasp
    lifted, from the frame the look before the grasp saw them in (rgb (H, W, 3) uint8, depth
    (H, W) float32, m)."""

    def __call__(self, rgb: np.ndarray, depth: np.ndarray,
                 masks: list[np.ndarray]) -> list[str]: ...


@dataclasses.dataclass(frozen=True)
class BinCheck:
    """What the check found: each class's area lost from the tray since the grasp began (px;
    negative when it grew, as when, without depth, a lifted piece uncovers another), the
    classes that lost a
    piece, the bin to release over (BACK_TO_TRAY: back over the tray), and the median
    detection's area before the grasp (px), which the fractions of BinCheckConfig scale;
    and the area lost where no mask was before the grasp (px; None without depth)."""

    area_lost: dict[str, int]
    lifted_classes: tuple[str, ...]
    bin: str
    median_area: float
    unseen_area_lost: int | None = None
    # The area lost over the whole tray, px (None without depth).
    total_area_lost: int | None = None
    # The lifted look's class of each lifted silhouette (LiftedSilhouettes), largest first;
    # empty without a lifted look or when nothing large enough fell.
    looked_classes: tuple[str, ...] = ()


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


def HeightAboveFloor(depth: np.ndarray, floor_depth: np.ndarray) -> np.ndarray:
    """(H, W) float32: how far nearer than the bare floor (FloorDepth) the depth image (m; no
    return reads inf or 0) sees a surface, m: the height of what stands there, roughly (the
    camera looks almost straight down); 0 where nothing returns."""
    depth = np.asarray(depth, dtype=float).reshape(floor_depth.shape)
    seen = np.isfinite(depth) & (depth > 0)
    return np.where(seen, floor_depth - np.where(seen, depth, 0.0), 0.0).astype(np.float32)


def ViewTray(detections: list[Detection], tray_pixels: np.ndarray | None = None,
             height: np.ndarray | None = None, rgb: np.ndarray | None = None,
             depth: np.ndarray | None = None) -> TrayView:
    """The class areas, class masks and median detection area of ``detections``, counting
    only their pixels in ``tray_pixels`` (TrayPixels) when given, and only the detections
    with any there; and ``height`` (HeightAboveFloor) there, when given; ``rgb`` and
    ``depth`` are kept as given, for a lifted look.
    """
    masks = [(detection.piece_class, detection.mask if tray_pixels is None
              else detection.mask & tray_pixels) for detection in detections]
    masks = [(piece_class, mask) for piece_class, mask in masks if mask.any()]
    unions = {piece_class: np.logical_or.reduce([mask for c, mask in masks if c == piece_class])
              for piece_class in sorted({piece_class for piece_class, _ in masks})}
    median = float(np.median([mask.sum() for _, mask in masks])) if masks else 0.0
    if height is not None and tray_pixels is not None:
        height = np.where(tray_pixels, height, 0.0).astype(np.float32)
    return TrayView(class_areas={c: int(union.sum()) for c, union in unions.items()},
                    median_area=median, class_masks=unions, height=height, rgb=rgb,
                    depth=depth)


def _HeightLost(before: TrayView, after: TrayView, classes: tuple[str, ...],
                config: BinCheckConfig) -> tuple[dict[str, int], int, int]:
    """Pixel by pixel, from the depth image: each class's area lost, px, counted in its
    masks before the grasp (grown by ``config.mask_margin`` px) as the pixels whose surface
    fell by ``config.height_change`` or more less those whose surface rose as much (a piece
    sliding in); and the same count where no mask was. A piece uncovered by the one lifted
    off it stands lower than that one did, so a heap loses its top piece's area too, and
    the detections of the second look (which find pieces the first one missed) play no
    part. Last, the same count over the whole tray: the area the grasp took in all."""
    fell = before.height - after.height >= config.height_change
    rose = after.height - before.height >= config.height_change
    kernel = np.ones((2 * config.mask_margin + 1,) * 2, np.uint8)
    regions = {c: cv2.dilate(before.class_masks[c].astype(np.uint8), kernel).astype(bool)
               for c in before.class_masks}
    masked = np.logical_or.reduce(list(regions.values())) if regions else np.zeros_like(fell)

    def Lost(region: np.ndarray) -> int:
        return int((fell & region).sum()) - int((rose & region).sum())

    lost = {c: Lost(regions[c]) if c in regions else 0 for c in classes}
    return lost, Lost(~masked), int(fell.sum()) - int(rose.sum())


def LiftedSilhouettes(before: TrayView, after: TrayView,
                      config: BinCheckConfig) -> list[np.ndarray]:
    """(H, W) bool masks, largest first: the connected regions (8-connected, after an opening
    by a 3 x 3 square, which cuts thin crescents and the necks between them and the lifted
    piece) of the pixels whose surface fell by ``config.height_change`` or more, each at
    least ``config.lost_fraction`` of the median detection's area, and each with fewer
    pixels whose surface rose as much within ``MOVED_RING`` px of it than half its own: the
    pieces the grasp took, as the look before it saw them. A neighbour the fingers pushed
    aside leaves a region that fell beside one that rose, about as large; it moved, it did
    not go. Empty without both views' heights."""
    if before.height is None or after.height is None or before.median_area <= 0:
        return []
    square = np.ones((3, 3), np.uint8)
    change = before.height - after.height
    fell = cv2.morphologyEx((change >= config.height_change).astype(np.uint8),
                            cv2.MORPH_OPEN, square)
    rose = cv2.morphologyEx((-change >= config.height_change).astype(np.uint8),
                            cv2.MORPH_OPEN, square).astype(bool)
    ring = np.ones((2 * MOVED_RING + 1,) * 2, np.uint8)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(fell, connectivity=8)
    minimum = config.lost_fraction * before.median_area
    regions = []
    for label in range(1, count):
        area = int(stats[label, cv2.CC_STAT_AREA])
        if area < minimum:
            continue
        region = labels == label
        near = cv2.dilate(region.astype(np.uint8), ring).astype(bool)
        if int((rose & near).sum()) < area / 2:
            regions.append((area, label, region))
    return [region for _, _, region in sorted(regions, key=lambda r: (-r[0], r[1]))]


def CheckBin(target_bin: str, classes: tuple[str, ...], before: TrayView, after: TrayView,
             config: BinCheckConfig,
             lifted_look: LiftedPieceClassifier | None = None) -> BinCheck:
    """The bin to release over: ``target_bin``, unless the target class lost less than
    ``config.kept_fraction`` of the median piece's area and exactly one other class lost at
    least ``config.lost_fraction`` of it, which then names the bin. A grasp that lifted
    nothing keeps the target, and so does a mixed multi-pick (both lost a piece), unless
    ``config.return_mixed`` and every class lost at least ``config.mixed_fraction`` of the
    median area: then BACK_TO_TRAY.

    With both views' heights (a depth image), the areas lost are counted pixel by pixel in
    the masks of the first look (_HeightLost); a mixed multi-pick also needs the whole tray
    to have lost ``config.mixed_total_fraction`` of the median area, since a neighbour pushed
    out of its mask shows its class losing area that turns up elsewhere. At least
    ``config.unseen_fraction`` of
    the median area lost where no mask was is a piece the detector missed: with
    ``config.return_unseen`` it also sends the pieces BACK_TO_TRAY, as one of them is of a
    class nobody saw. Without depth the areas lost are the class areas' differences.

    Last, with ``lifted_look`` and the frame of the look before (``before.rgb``,
    ``before.depth``) and both views' heights, unless the pieces already go BACK_TO_TRAY: the
    look classifies each lifted silhouette (LiftedSilhouettes), and its class names the bin
    when it names one class, whatever the masks' classes said; when it names two,
    (``config.return_mixed``) BACK_TO_TRAY, a mixed multi-pick."""
    unseen = total = None
    if before.height is not None and after.height is not None:
        lost, unseen, total = _HeightLost(before, after, classes, config)
    else:
        lost = {c: before.class_areas.get(c, 0) - after.class_areas.get(c, 0) for c in classes}
    lifted = tuple(c for c in classes if lost[c] >= config.lost_fraction * before.median_area)
    chosen = target_bin
    if (len(lifted) == 1 and lifted[0] != target_bin
            and lost.get(target_bin, 0) < config.kept_fraction * before.median_area):
        chosen = lifted[0]
    if config.return_mixed and classes and all(
            lost[c] >= config.mixed_fraction * before.median_area for c in classes) and (
            total is None or total >= config.mixed_total_fraction * before.median_area):
        chosen = BACK_TO_TRAY
    if (unseen is not None and config.return_unseen and before.median_area > 0
            and unseen >= config.unseen_fraction * before.median_area):
        chosen = BACK_TO_TRAY
    looked: tuple[str, ...] = ()
    if (lifted_look is not None and before.rgb is not None and before.depth is not None
            and chosen != BACK_TO_TRAY):
        silhouettes = LiftedSilhouettes(before, after, config)
        if silhouettes:
            looked = tuple(lifted_look(before.rgb, before.depth, silhouettes))
            if len(set(looked)) == 1:
                chosen = looked[0]
            elif config.return_mixed:
                chosen = BACK_TO_TRAY
    return BinCheck(area_lost=lost, lifted_classes=lifted, bin=chosen,
                    median_area=before.median_area, unseen_area_lost=unseen,
                    total_area_lost=total, looked_classes=looked)
