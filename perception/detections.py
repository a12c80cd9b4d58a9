"""The detection record that every detector (ground truth, colour baseline, Mask R-CNN) emits."""

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class Detection:
    """One detected scrap piece in a camera image.

    Attributes:
        mask: Boolean image (height x width), True on the piece's pixels.
        piece_class: The class name ("Cu", "CuAl", ...).
        score: Confidence in [0, 1] (1 for ground truth).
        box: Pixel bounding box (u_min, v_min, u_max, v_max), inclusive.
        instance_label: The renderer's label of the piece for ground truth, else -1.
    """

    mask: np.ndarray
    piece_class: str
    score: float
    box: tuple[int, int, int, int]
    instance_label: int = -1

    @property
    def area(self) -> int:
        return int(self.mask.sum())


def BoundingBox(mask: np.ndarray) -> tuple[int, int, int, int]:
    """The inclusive pixel bounding box (u_min, v_min, u_max, v_max) of a non-empty mask."""
    rows = np.flatnonzero(mask.any(axis=1))
    columns = np.flatnonzero(mask.any(axis=0))
    return int(columns[0]), int(rows[0]), int(columns[-1]), int(rows[-1])
