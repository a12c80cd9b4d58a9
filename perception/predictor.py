"""The interface every instance classifier offers to the evaluation and to the station."""

from typing import Protocol

import numpy as np

from perception.datasets.coco import LabeledImage
from perception.detections import Detection


class InstancePredictor(Protocol):
    """Finds and classifies the scrap pieces of one RGB image.

    The colour baselines (perception/color) and Mask R-CNN implement it, so that ``scrapsort
    evaluate`` and the perception LeafSystem take any of them.
    """

    # Short name used in reports ("color", "svm-hsv", ...).
    name: str
    # The class names it can output.
    classes: list[str]
    # Whether it reads the depth image (it must work without one too).
    uses_depth: bool

    def Predict(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> list[Detection]:
        """Detections (mask, class, score, box) of an (H, W, 3) uint8 RGB image, and of its
        (H, W) float32 depth image (m; inf where nothing returned) where there is one."""
        ...


def DepthInput(predictor: InstancePredictor, labeled: LabeledImage) -> np.ndarray | None:
    """A dataset image's depth image for ``predictor.Predict``: read only where the predictor
    uses depth (and the dataset has it), else None."""
    return labeled.LoadDepth() if predictor.uses_depth else None
