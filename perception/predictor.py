"""The interface every instance classifier offers to the evaluation and to the station."""

from typing import Protocol

import numpy as np

from perception.detections import Detection


class InstancePredictor(Protocol):
    """Finds and classifies the scrap pieces of one RGB image.

    The colour baselines (perception/color) implement it; Mask R-CNN is to implement it too,
    so that ``scrapsort evaluate`` and the perception LeafSystem take any of them.
    """

    # Short name used in reports ("color", "svm-hsv", ...).
    name: str
    # The class names it can output.
    classes: list[str]

    def Predict(self, rgb: np.ndarray) -> list[Detection]:
        """Detections (mask, class, score, box) of an (H, W, 3) uint8 RGB image."""
        ...
