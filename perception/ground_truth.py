"""A detector that reads the renderer's label image: exact masks and true classes.

It stands in for the learned detector where perception is not under test, and is the upper
bound that Mask R-CNN is measured against.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageLabel16I

from perception.detections import BoundingBox, Detection


def DetectionsFromLabelImage(
    label_image: np.ndarray, classes_by_label: dict[int, str], minimum_pixels: int = 1
) -> list[Detection]:
    """One detection per piece label visible in the label image (ordered by label)."""
    labels = np.asarray(label_image).reshape(label_image.shape[0], label_image.shape[1])
    detections = []
    for label in np.unique(labels):
        piece_class = classes_by_label.get(int(label))
        if piece_class is None:
            continue
        mask = labels == label
        if mask.sum() < minimum_pixels:
            continue
        detections.append(
            Detection(mask=mask, piece_class=piece_class, score=1.0, box=BoundingBox(mask),
                      instance_label=int(label))
        )
    return detections


class GroundTruthDetector(LeafSystem):
    """Detections from the label image, with the true class of each piece.

    Input ports:
        label_image: ImageLabel16I from the RgbdSensor.
    Output ports:
        detections: list[Detection], computed only when evaluated (when the planner asks for
            an observation), never at every simulator step.
    """

    def __init__(self, classes_by_label: dict[int, str], minimum_pixels: int = 1):
        super().__init__()
        self._classes_by_label = dict(classes_by_label)
        self._minimum_pixels = minimum_pixels
        self._label_image = self.DeclareAbstractInputPort(
            "label_image", AbstractValue.Make(ImageLabel16I())
        )
        self.DeclareAbstractOutputPort(
            "detections", lambda: AbstractValue.Make([]), self._CalcDetections
        )

    def _CalcDetections(self, context, output) -> None:
        image = self._label_image.Eval(context)
        output.set_value(
            DetectionsFromLabelImage(image.data, self._classes_by_label, self._minimum_pixels)
        )
