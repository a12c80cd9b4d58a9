"""How much aluminium each piece of a dataset shows to the camera.

    python scripts/measure_visible_aluminium.py runs/datasets/cu-cual \
        [--checkpoint FILE [--split test]]

For every labeled piece (both splits) it counts the share of its mask's pixels that are grey
and bright, the look of aluminium beside copper's saturated orange, and prints per class the
median share and the fraction of pieces below 2, 5 and 10%. It is a proxy, not a material
label: dirt or strong light can grey a copper pixel, and aluminium in shadow is missed. On the
Cu pieces of `cu-cual` it stays under 2% for 97% of them, so a CuAl piece under 2% shows the
camera too little aluminium to be told from copper by its colour.

With ``--checkpoint`` (a Mask R-CNN checkpoint; ``shipped`` for the shipped one) it runs the
network on the split's images and, per class and per band of grey share, counts what the
pieces were called (matched as in the evaluation harness, mask IoU >= 0.5) or that they were
missed: whether the network's CuAl errors are pieces that show little aluminium.
"""

import argparse
import pathlib
import sys
from collections import Counter, defaultdict

import cv2
import numpy as np

from perception.datasets.coco import LoadCocoSplit
from perception.evaluation.matching import MatchImage
from perception.predictor import DepthInput
from scrapsort.errors import UserInputError

# OpenCV HSV (hue 0-180, saturation and value 0-255): grey-white aluminium.
MAX_SATURATION = 70
MIN_VALUE = 90
THRESHOLDS = (0.02, 0.05, 0.10)


def GreyPixels(rgb: np.ndarray) -> np.ndarray:
    """(H, W) bool: the grey, bright pixels of an RGB frame."""
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    return (hsv[..., 1] < MAX_SATURATION) & (hsv[..., 2] > MIN_VALUE)


def _Band(share: float) -> tuple[int, str]:
    """(order, label) of the band of grey share that ``share`` falls in."""
    for index, threshold in enumerate(THRESHOLDS):
        if share < threshold:
            low = f"{100 * THRESHOLDS[index - 1]:.0f}" if index else "0"
            return index, f"{low}-{100 * threshold:.0f}%"
    return len(THRESHOLDS), f"{100 * THRESHOLDS[-1]:.0f}% or more"


def _Outcomes(dataset: pathlib.Path, checkpoint: str, split: str) -> None:
    from perception.maskrcnn.predictor import CheckpointPath, MaskRcnnPredictor

    path = CheckpointPath(checkpoint)
    predictor = MaskRcnnPredictor.Load(path)
    counts: dict[tuple[str, tuple[int, str]], Counter] = defaultdict(Counter)
    for labeled in LoadCocoSplit(dataset, split).images:
        rgb = labeled.LoadRgb()
        grey = GreyPixels(rgb)
        detections = predictor.Predict(rgb, DepthInput(predictor, labeled))
        matches = MatchImage([(i.mask, i.piece_class) for i in labeled.instances],
                             [(d.mask, d.piece_class, d.score) for d in detections])
        for instance, called in zip(labeled.instances, matches.predicted, strict=True):
            key = (instance.piece_class, _Band(float(grey[instance.mask].mean())))
            counts[key][called or "missed"] += 1
    print(f"\n{path} on the {split} split of {dataset}: what each piece was called")
    for (piece_class, (_, band)), outcomes in sorted(counts.items()):
        total = sum(outcomes.values())
        said = ", ".join(f"{name} {count}" for name, count in sorted(outcomes.items()))
        print(f"{piece_class}, grey share {band}: {total} pieces: {said}")


def _Shares(dataset: pathlib.Path) -> None:
    shares: dict[str, list[float]] = {}
    for split in ("train", "test"):
        for labeled in LoadCocoSplit(dataset, split).images:
            grey = GreyPixels(labeled.LoadRgb())
            for instance in labeled.instances:
                shares.setdefault(instance.piece_class, []).append(
                    float(grey[instance.mask].mean()))
    for piece_class, values in sorted(shares.items()):
        values = np.asarray(values)
        below = ", ".join(f"under {100 * t:.0f}%: {100 * np.mean(values < t):.0f}%"
                          for t in THRESHOLDS)
        print(f"{piece_class}: {values.size} pieces, median grey share "
              f"{100 * np.median(values):.1f}%; pieces {below}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", type=pathlib.Path)
    parser.add_argument("--checkpoint", help="a Mask R-CNN checkpoint, or 'shipped'")
    parser.add_argument("--split", default="test", help="the split --checkpoint runs on")
    arguments = parser.parse_args()
    try:
        _Shares(arguments.dataset)
        if arguments.checkpoint:
            _Outcomes(arguments.dataset, arguments.checkpoint, arguments.split)
    except UserInputError as error:  # A bad dataset, split or checkpoint: one line, exit 2.
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0

if __name__ == "__main__":
    sys.exit(main())
