"""Mask R-CNN as an InstancePredictor: camera frame in, detections (frame masks) out."""

import dataclasses
import pathlib

import numpy as np
import torch

from perception.detections import BoundingBox, Detection
from perception.maskrcnn.checkpoint import LoadCheckpoint
from perception.maskrcnn.config import MaskRcnnConfig
from perception.maskrcnn.model import DetectInInput, Mapping, NetworkInput, PasteMasksInFrame

# The checkpoint shipped with the project (scripts/ship_weights.py; README, Mask R-CNN).
SHIPPED_CHECKPOINT = pathlib.Path(__file__).parent / "weights" / "default.pt"


def ShippedCheckpoint() -> pathlib.Path:
    return SHIPPED_CHECKPOINT


def CheckpointPath(name: str) -> pathlib.Path:
    """A checkpoint named on a command line: a file, or ``shipped`` for the shipped one."""
    return ShippedCheckpoint() if name == "shipped" else pathlib.Path(name)


def ForInference(model: torch.nn.Module) -> torch.nn.Module:
    """``model`` in eval mode with channels-last weights, which run oneDNN's faster CPU
    convolutions (the outputs are the same). Not for a model that is still training."""
    return model.eval().to(memory_format=torch.channels_last)


class MaskRcnnPredictor:
    """Runs a trained network on (H, W, 3) uint8 RGB frames, with their depth images where
    the network has the height channel (``uses_depth``; it runs without one too)."""

    def __init__(self, model: torch.nn.Module, config: MaskRcnnConfig, classes: list[str],
                 name: str | None = None):
        self.model, self.config, self.classes = model.eval(), config, list(classes)
        self.name = name or f"maskrcnn-{config.name}"
        self.uses_depth = config.depth_channel

    @classmethod
    def Load(cls, path: pathlib.Path, expected_classes: tuple[str, ...] | None = None,
             expected_config: str | None = None) -> "MaskRcnnPredictor":
        model, config, classes, _ = LoadCheckpoint(path, expected_classes, expected_config)
        return cls(ForInference(model), config, classes)

    @torch.inference_mode()
    def Predict(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> list[Detection]:
        height, width = rgb.shape[:2]
        if depth is not None and depth.shape[:2] != (height, width):
            raise ValueError(f"depth image {depth.shape[:2]} is not the colour image's "
                             f"{(height, width)}")
        mapping = Mapping(self.config, height, width)
        output = DetectInInput(self.model, NetworkInput(self.config, mapping, rgb, depth))
        keep = output["scores"] >= self.config.score_threshold
        pasted = PasteMasksInFrame(output["masks"][keep], output["boxes"][keep], mapping,
                                   height, width, self.config.mask_threshold)
        detections = []
        for paste, label, score in zip(pasted, output["labels"][keep].tolist(),
                                       output["scores"][keep].tolist(), strict=True):
            if paste is not None:
                mask, box = paste
                detections.append(Detection(mask=mask, piece_class=self.classes[label - 1],
                                            score=float(score), box=box))
        if self.config.max_mask_overlap is None:
            return detections
        return SuppressOverlaps(detections, self.config.max_mask_overlap)


def SuppressOverlaps(detections: list[Detection], max_overlap: float) -> list[Detection]:
    """Disjoint masks, as a top view shows: by descending score, a detection with more than
    ``max_overlap`` of its mask on pixels already taken is dropped, the others keep the pixels
    not yet taken (and are dropped if none are left). Works within each detection's box,
    which must bound its mask (``BoundingBox``)."""
    kept: list[Detection] = []
    if not detections:
        return kept
    taken = np.zeros_like(detections[0].mask)
    for detection in sorted(detections, key=lambda d: -d.score):
        u0, v0, u1, v1 = detection.box
        window = (slice(v0, v1 + 1), slice(u0, u1 + 1))
        piece = detection.mask[window]
        free = piece & ~taken[window]
        area, free_count = np.count_nonzero(piece), np.count_nonzero(free)
        if (area - free_count) / area > max_overlap or free_count == 0:
            continue
        mask = np.zeros_like(detection.mask)
        mask[window] = free
        fu0, fv0, fu1, fv1 = BoundingBox(free)
        kept.append(dataclasses.replace(detection, mask=mask,
                                        box=(u0 + fu0, v0 + fv0, u0 + fu1, v0 + fv1)))
        taken[window] |= piece
    return kept
