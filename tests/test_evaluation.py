"""The evaluation harness: matching and metrics against hand-computed values, and mask mAP."""

import numpy as np
import pytest

from perception.datasets.coco import EncodeMask
from perception.evaluation.coco_map import MaskAveragePrecision, PredictionRecord
from perception.evaluation.matching import MatchImage
from perception.evaluation.metrics import ComputeMetrics

SHAPE = (80, 40)


def _Rows(first: int, last: int) -> np.ndarray:
    mask = np.zeros(SHAPE, bool)
    mask[first:last + 1, :] = True
    return mask


def test_metrics_equal_hand_computed_values():
    # Image 1: A (Cu) rows 0-9, B (CuAl) rows 20-29, C (CuAl) rows 40-49.
    truth_1 = [(_Rows(0, 9), "Cu"), (_Rows(20, 29), "CuAl"), (_Rows(40, 49), "CuAl")]
    predictions_1 = [
        (_Rows(0, 7), "Cu", 0.9),  # IoU 0.8 with A: right.
        (_Rows(20, 28), "Cu", 0.8),  # IoU 0.9 with B: matched, wrong class.
        (_Rows(60, 69), "CuAl", 0.7),  # Nothing there: spurious. C is missed.
    ]
    # Image 2: D (Cu) rows 0-9; a CuAl prediction overlapping it with IoU 4/14 < 0.5.
    truth_2 = [(_Rows(0, 9), "Cu")]
    predictions_2 = [(_Rows(6, 13), "CuAl", 0.6)]
    # Image 3: E (Cu) rows 0-9 predicted twice; the better overlap matches, the other is spurious.
    truth_3 = [(_Rows(0, 9), "Cu")]
    predictions_3 = [(_Rows(0, 5), "Cu", 0.95), (_Rows(0, 9), "Cu", 0.5)]
    matches = [MatchImage(truth_1, predictions_1), MatchImage(truth_2, predictions_2),
               MatchImage(truth_3, predictions_3)]
    assert matches[2].pairs[0][2] == pytest.approx(1.0)
    # What each true piece was called, in the truth's order (None: missed).
    assert [m.predicted for m in matches] == [("Cu", "Cu", None), (None,), ("Cu",)]
    metrics = ComputeMetrics(matches, ["Cu", "CuAl"])
    cu, cual = metrics.per_class["Cu"], metrics.per_class["CuAl"]
    # Cu: true A, D, E; predicted as Cu: on A, on B, two on E; right: A and E.
    assert (cu.true_count, cu.predicted_count, cu.right) == (3, 4, 2)
    assert cu.precision == pytest.approx(2 / 4) and cu.recall == pytest.approx(2 / 3)
    assert (cu.missed, cu.spurious) == (1, 1)
    # CuAl: true B, C; predicted as CuAl: the two spurious ones; none right.
    assert (cual.true_count, cual.predicted_count, cual.right) == (2, 2, 0)
    assert cual.precision == 0.0 and cual.recall == 0.0
    assert (cual.missed, cual.spurious) == (1, 2)
    assert (metrics.instances, metrics.missed, metrics.spurious) == (5, 2, 3)
    assert metrics.confusion["CuAl"]["Cu"] == 1 and metrics.confusion["Cu"]["Cu"] == 2


def test_a_class_never_predicted_has_no_precision():
    metrics = ComputeMetrics([MatchImage([(_Rows(0, 9), "CuAl")], [])], ["Cu", "CuAl"])
    assert metrics.per_class["CuAl"].precision is None
    assert metrics.per_class["CuAl"].recall == 0.0
    assert metrics.per_class["Cu"].recall is None


def _GroundTruth(masks_and_classes):
    return {
        "images": [{"id": 1, "width": SHAPE[1], "height": SHAPE[0], "file_name": "x.png"}],
        "annotations": [
            {"id": i + 1, "image_id": 1, "category_id": c, "segmentation": EncodeMask(m),
             "area": int(m.sum()), "bbox": [0, 0, SHAPE[1], SHAPE[0]], "iscrowd": 0}
            for i, (m, c) in enumerate(masks_and_classes)],
        "categories": [{"id": 1, "name": "Cu"}, {"id": 2, "name": "CuAl"}],
    }


def test_mask_map_is_one_for_perfect_and_lower_for_wrong_predictions():
    truth = [(_Rows(0, 9), 1), (_Rows(20, 29), 2)]
    perfect = [PredictionRecord(1, c, m, 0.9) for m, c in truth]
    assert MaskAveragePrecision(_GroundTruth(truth), perfect)["mAP"] == pytest.approx(1.0)
    swapped = [PredictionRecord(1, 3 - c, m, 0.9) for m, c in truth]
    assert MaskAveragePrecision(_GroundTruth(truth), swapped)["mAP"] == pytest.approx(0.0)
