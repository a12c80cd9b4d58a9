"""A LeafSystem that runs an image predictor (Mask R-CNN, a colour model) on the camera image.

Input ports:
    rgb_image: ImageRgba8U from the RgbdSensor.
    depth_image: ImageDepth32F from the RgbdSensor, read only by a predictor that uses depth
        (``uses_depth``); it may be left unconnected, and then such a predictor runs without.
Output ports:
    detections: list[Detection] (mask, class, score, box per instance), computed only when
        evaluated, that is when the planner asks the policy for a fresh observation, never at
        every simulator step.
"""

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from perception.predictor import InstancePredictor


class PredictorDetector(LeafSystem):
    def __init__(self, predictor: InstancePredictor):
        super().__init__()
        self.predictor = predictor
        self._rgb_image = self.DeclareAbstractInputPort(
            "rgb_image", AbstractValue.Make(ImageRgba8U()))
        self._depth_image = self.DeclareAbstractInputPort(
            "depth_image", AbstractValue.Make(ImageDepth32F()))
        self.DeclareAbstractOutputPort(
            "detections", lambda: AbstractValue.Make([]), self._CalcDetections)
        self.evaluations = 0  # How many frames the predictor ran on (for tests, reports).

    def _CalcDetections(self, context, output) -> None:
        image = self._rgb_image.Eval(context)
        depth = None
        if self.predictor.uses_depth and self._depth_image.HasValue(context):
            depth = self._depth_image.Eval(context).data[:, :, 0].copy()
        self.evaluations += 1
        output.set_value(self.predictor.Predict(image.data[:, :, :3].copy(), depth))
