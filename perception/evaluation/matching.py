"""Matching predicted instances to ground truth by mask IoU.

Matching is class-agnostic and one-to-one: pairs are taken greedily by descending IoU (ties by
descending score), and only pairs with IoU >= the threshold match. A matched pair is then right
or wrong by class. Unmatched ground truth is *missed*, unmatched predictions are *spurious*.
"""

import dataclasses

import numpy as np

IOU_THRESHOLD = 0.5


def MaskIou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.logical_or(a, b).sum()
    if union == 0:
        return 0.0
    return float(np.logical_and(a, b).sum() / union)


@dataclasses.dataclass(frozen=True)
class ImageMatches:
    """The outcome of matching one image's predictions."""

    # (true class, predicted class, IoU, score) of every matched pair.
    pairs: tuple[tuple[str, str, float, float], ...]
    # Classes of the missed ground-truth instances.
    missed: tuple[str, ...]
    # (predicted class, score) of the spurious predictions.
    spurious: tuple[tuple[str, float], ...]
    # The predicted class of each ground-truth instance, in the truth's order: None if missed.
    predicted: tuple[str | None, ...] = ()


def MatchImage(truth: list[tuple[np.ndarray, str]], predictions: list[tuple[np.ndarray, str,
               float]], threshold: float = IOU_THRESHOLD) -> ImageMatches:
    """Matches ``predictions`` (mask, class, score) to ``truth`` (mask, class)."""
    candidates = []
    for pi, (p_mask, _, score) in enumerate(predictions):
        for ti, (t_mask, _) in enumerate(truth):
            iou = MaskIou(p_mask, t_mask)
            if iou >= threshold:
                candidates.append((-iou, -score, pi, ti, iou))
    candidates.sort()
    used_p, used_t, pairs = set(), set(), []
    predicted: list[str | None] = [None] * len(truth)
    for _, _, pi, ti, iou in candidates:
        if pi in used_p or ti in used_t:
            continue
        used_p.add(pi)
        used_t.add(ti)
        pairs.append((truth[ti][1], predictions[pi][1], iou, predictions[pi][2]))
        predicted[ti] = predictions[pi][1]
    return ImageMatches(
        pairs=tuple(pairs),
        missed=tuple(cls for ti, (_, cls) in enumerate(truth) if ti not in used_t),
        spurious=tuple((predictions[pi][1], predictions[pi][2])
                       for pi in range(len(predictions)) if pi not in used_p),
        predicted=tuple(predicted),
    )
