"""Alg. 1 lines 1-4: smoothing, the HSV background filter and connected components.

The background filter is a union of HSV boxes (one box is Alg. 1's HSV_BG exactly; the tuner
may use a few, because the tray floor, its shaded walls and the table are different colours).
A pixel inside any box is background; the rest are metal.
"""

import dataclasses

import cv2
import numpy as np

# OpenCV's 8-bit HSV: H in [0, 180), S and V in [0, 256).
HSV_MAXIMUM = (179, 255, 255)


@dataclasses.dataclass
class HsvBox:
    low: list[int]  # (H, S, V), inclusive.
    high: list[int]

    def Contains(self, hsv: np.ndarray) -> np.ndarray:
        return cv2.inRange(hsv, np.array(self.low, np.uint8), np.array(self.high, np.uint8)) > 0


@dataclasses.dataclass
class SegmentationConfig:
    # Side of the square smoothing kernel of lines 1 and 3, pixels (the paper: 9).
    kernel_size: int = 9
    # HSV_BG: background boxes.
    background: list[HsvBox] = dataclasses.field(default_factory=list)
    # Components smaller than this are noise, pixels.
    minimum_component_pixels: int = 40
    # The workspace region of the image, a polygon of (u, v) pixel corners; pixels outside it
    # (table, bins, the tray's rim) are never pieces. Empty: the whole image.
    workspace_polygon: list[list[int]] = dataclasses.field(default_factory=list)


def SmoothImage(rgb: np.ndarray, kernel_size: int) -> np.ndarray:
    """Line 1: dilation then erosion of the colour image (a closing) with a square kernel."""
    kernel = np.ones((kernel_size, kernel_size), np.uint8)
    return cv2.erode(cv2.dilate(rgb, kernel), kernel)


def ToHsv(rgb: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)


def ForegroundMask(hsv: np.ndarray, config: SegmentationConfig) -> np.ndarray:
    """Line 2: pixels outside every background box."""
    background = np.zeros(hsv.shape[:2], bool)
    for box in config.background:
        background |= box.Contains(hsv)
    return ~background


def CleanMask(mask: np.ndarray, kernel_size: int) -> np.ndarray:
    """Line 3: removes specks (opening) and fills pinholes (closing) of the foreground."""
    kernel = np.ones((kernel_size, kernel_size), np.uint8)
    cleaned = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN, kernel)
    return cv2.morphologyEx(cleaned, cv2.MORPH_CLOSE, kernel) > 0


def Components(mask: np.ndarray, minimum_pixels: int) -> list[np.ndarray]:
    """Line 4: the 8-connected components of the foreground, largest first."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), 8)
    order = sorted(range(1, count), key=lambda index: -stats[index, cv2.CC_STAT_AREA])
    return [labels == index for index in order
            if stats[index, cv2.CC_STAT_AREA] >= minimum_pixels]


def WorkspaceMask(shape: tuple[int, int], polygon: list[list[int]]) -> np.ndarray:
    """The pixels inside the workspace polygon (all pixels if it is empty)."""
    if not polygon:
        return np.ones(shape, bool)
    mask = np.zeros(shape, np.uint8)
    cv2.fillPoly(mask, [np.array(polygon, np.int32)], 1)
    return mask > 0


def FitWorkspacePolygon(object_masks: list[np.ndarray], margin: int) -> list[list[int]]:
    """The convex hull of every labeled piece pixel of the training images, grown by
    ``margin`` pixels: where pieces can lie."""
    union = np.logical_or.reduce(object_masks)
    rows, columns = np.nonzero(union)
    hull = cv2.convexHull(np.stack([columns, rows], axis=1).astype(np.int32))[:, 0, :]
    center = hull.mean(axis=0)
    offsets = hull - center
    lengths = np.maximum(np.linalg.norm(offsets, axis=1, keepdims=True), 1e-9)
    grown = hull + margin * offsets / lengths
    return [[int(round(u)), int(round(v))] for u, v in grown]


def Segment(rgb: np.ndarray, config: SegmentationConfig) -> tuple[np.ndarray, list[np.ndarray]]:
    """Lines 1-4: the smoothed HSV image and the components (candidate pieces)."""
    hsv = ToHsv(SmoothImage(rgb, config.kernel_size))
    foreground = ForegroundMask(hsv, config) & WorkspaceMask(hsv.shape[:2],
                                                             config.workspace_polygon)
    foreground = CleanMask(foreground, config.kernel_size)
    return hsv, Components(foreground, config.minimum_component_pixels)


def FitBackgroundBoxes(hsv_pixels: np.ndarray, boxes: int, percentile: float,
                       margin: int, rng: np.random.Generator) -> list[HsvBox]:
    """HSV boxes around the clusters (k-means) of background pixels.

    Args:
        hsv_pixels: (N, 3) uint8 HSV values of known background pixels.
        boxes: Number of clusters / boxes.
        percentile: Each box spans this central percentile range of its cluster, per channel.
        margin: Widening of every box on each side, HSV units.
    """
    samples = hsv_pixels.astype(np.float32)
    if samples.shape[0] > 20000:
        samples = samples[rng.choice(samples.shape[0], 20000, replace=False)]
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 0.5)
    cv2.setRNGSeed(int(rng.integers(0, 2**31 - 1)))
    _, assignment, _ = cv2.kmeans(samples, boxes, None, criteria, 3, cv2.KMEANS_PP_CENTERS)
    result = []
    tail = (100.0 - percentile) / 2.0
    for cluster in range(boxes):
        members = samples[assignment[:, 0] == cluster]
        if members.shape[0] == 0:
            continue
        low = np.percentile(members, tail, axis=0) - margin
        high = np.percentile(members, 100.0 - tail, axis=0) + margin
        result.append(HsvBox(
            low=[int(np.clip(v, 0, m)) for v, m in zip(low, HSV_MAXIMUM, strict=True)],
            high=[int(np.clip(v, 0, m)) for v, m in zip(high, HSV_MAXIMUM, strict=True)],
        ))
    return result
