"""Pre-labeling: a model's instance masks become editable, unverified polygons."""

import cv2
import numpy as np

from perception.detections import Detection
from scrapsort.labeling.store import LabelInstance

# Largest distance [px] between a mask's outline and the polygon that replaces it.
POLYGON_TOLERANCE_PIXELS = 1.0


def MaskPolygon(mask: np.ndarray,
                tolerance: float = POLYGON_TOLERANCE_PIXELS) -> list[tuple[float, float]]:
    """The outline of the mask's largest region as a simplified polygon in pixel coordinates.

    Vertices lie on pixel corners around the region, so that filling the polygon (pixel
    centres inside) gives back the region to within ``tolerance``.
    """
    # Upsampling by 2 puts the traced outline between pixels instead of on pixel centres.
    big = cv2.resize(mask.astype(np.uint8), None, fx=2, fy=2, interpolation=cv2.INTER_NEAREST)
    contours, _ = cv2.findContours(big, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return []
    contour = max(contours, key=cv2.contourArea)
    simplified = cv2.approxPolyDP(contour, 2 * tolerance, closed=True).reshape(-1, 2)
    # Pixel coordinates put pixel (c, r) on the square [c, c + 1] x [r, r + 1]. An outline
    # pixel c of the doubled image covers [c/2, c/2 + 1/2] of the original; the region's edge
    # is at c/2 (left, top borders) or c/2 + 1/2 (right, bottom), and the doubled pixel's
    # centre c/2 + 1/4 is within a quarter pixel of either.
    points = simplified.astype(np.float64) / 2.0 + 0.25
    return [(round(float(x), 2), round(float(y), 2)) for x, y in points]


def DetectionsToInstances(detections: list[Detection], model_name: str,
                          first_id: int = 1) -> list[LabelInstance]:
    """Unverified polygons for the detections (largest regions; slivers dropped)."""
    instances = []
    for detection in sorted(detections, key=lambda d: -d.score):
        polygon = MaskPolygon(detection.mask)
        if len(polygon) < 3:
            continue
        instances.append(LabelInstance(
            instance_id=first_id + len(instances), piece_class=detection.piece_class,
            polygon=tuple(polygon), verified=False, source=f"auto:{model_name}"[:64],
            score=round(float(detection.score), 4)))
    return instances
