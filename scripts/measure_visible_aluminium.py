"""How much aluminium each piece of a dataset shows to the camera.

    python scripts/measure_visible_aluminium.py runs/datasets/cu-cual

For every labeled piece (both splits) it counts the share of its mask's pixels that are grey
and bright, the look of aluminium beside copper's saturated orange, and prints per class the
median share and the fraction of pieces below 2, 5 and 10%. It is a proxy, not a material
label: dirt or strong light can grey a copper pixel, and aluminium in shadow is missed. On the
Cu pieces of `cu-cual` it stays under 2% for 97% of them, so a CuAl piece under 2% shows the
camera too little aluminium to be told from copper by its colour.
"""

import argparse
import pathlib
import sys

import cv2
import numpy as np

from perception.datasets.coco import LoadCocoSplit

# OpenCV HSV (hue 0-180, saturation and value 0-255): grey-white aluminium.
MAX_SATURATION = 70
MIN_VALUE = 90
THRESHOLDS = (0.02, 0.05, 0.10)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", type=pathlib.Path)
    arguments = parser.parse_args()
    shares: dict[str, list[float]] = {}
    for split in ("train", "test"):
        for labeled in LoadCocoSplit(arguments.dataset, split).images:
            hsv = cv2.cvtColor(labeled.LoadRgb(), cv2.COLOR_RGB2HSV)
            grey = (hsv[..., 1] < MAX_SATURATION) & (hsv[..., 2] > MIN_VALUE)
            for instance in labeled.instances:
                shares.setdefault(instance.piece_class, []).append(
                    float(grey[instance.mask].mean()))
    for piece_class, values in sorted(shares.items()):
        values = np.asarray(values)
        below = ", ".join(f"under {100 * t:.0f}%: {100 * np.mean(values < t):.0f}%"
                          for t in THRESHOLDS)
        print(f"{piece_class}: {values.size} pieces, median grey share "
              f"{100 * np.median(values):.1f}%; pieces {below}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
