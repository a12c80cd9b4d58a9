"""COCO mask mAP of a segmenter's predictions, computed by pycocotools' COCOeval."""

import contextlib
import io

import numpy as np
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from perception.datasets.coco import EncodeMask


def MaskAveragePrecision(ground_truth: dict, predictions: list[dict]) -> dict[str, float]:
    """mAP@[.5:.95], AP50 and AP75 of ``predictions`` on ``ground_truth`` (COCO dicts).

    Args:
        ground_truth: A COCO dataset dict (images, annotations, categories).
        predictions: COCO result records {image_id, category_id, segmentation (RLE), score}.
    """
    if not predictions:
        return {"mAP": 0.0, "AP50": 0.0, "AP75": 0.0}
    with contextlib.redirect_stdout(io.StringIO()):
        truth = COCO()
        truth.dataset = ground_truth
        truth.createIndex()
        results = truth.loadRes(predictions)
        evaluation = COCOeval(truth, results, iouType="segm")
        evaluation.evaluate()
        evaluation.accumulate()
        evaluation.summarize()
    stats = evaluation.stats
    return {"mAP": float(max(stats[0], 0.0)), "AP50": float(max(stats[1], 0.0)),
            "AP75": float(max(stats[2], 0.0))}


def PredictionRecord(image_id: int, category_id: int, mask: np.ndarray, score: float) -> dict:
    rle = EncodeMask(mask)
    return {"image_id": image_id, "category_id": category_id, "segmentation": rle,
            "score": float(score)}
