"""The torchvision Mask R-CNN of a configuration, and the frame <-> network-input mapping.

No pretrained weights exist here: every layer starts from torchvision's initialisation, and
GroupNorm replaces batch norm so that training from scratch with small batches is stable.
"""

import dataclasses
import functools

import numpy as np
import torch
import torchvision
from torch import nn
from torchvision.models.detection import MaskRCNN
from torchvision.models.detection.anchor_utils import AnchorGenerator
from torchvision.models.detection.backbone_utils import BackboneWithFPN
from torchvision.models.detection.faster_rcnn import FastRCNNPredictor, TwoMLPHead
from torchvision.models.detection.mask_rcnn import MaskRCNNHeads, MaskRCNNPredictor
from torchvision.models.detection.transform import resize_boxes
from torchvision.models.resnet import BasicBlock, Bottleneck, ResNet

from perception.detections import BoundingBox
from perception.maskrcnn.config import (
    FLOOR_FIT_BAND,
    HEIGHT_CHANNEL_RANGE,
    HEIGHT_CHANNEL_SCALE,
    TRAY_REFERENCE_RGB,
    WHITE_BALANCE_BAND,
    MaskRcnnConfig,
)

# torchvision's normalisation of the colour channels; the height channel is used as it is.
_RGB_MEAN, _RGB_STD = (0.485, 0.456, 0.406), (0.229, 0.224, 0.225)
# Floor fit: every this many rows and columns of the crop, and refits.
_FLOOR_FIT_STRIDE = 4
_FLOOR_FIT_ROUNDS = 3

_STAGES = {"resnet10": (BasicBlock, [1, 1, 1, 1]), "resnet18": (BasicBlock, [2, 2, 2, 2]),
           "resnet50": (Bottleneck, [3, 4, 6, 3])}


def _Backbone(config: MaskRcnnConfig) -> BackboneWithFPN:
    if config.backbone not in _STAGES:
        raise ValueError(f"unknown backbone {config.backbone!r}")
    block, layers = _STAGES[config.backbone]
    norm = functools.partial(nn.GroupNorm, config.norm_groups)
    resnet = ResNet(block, layers, norm_layer=norm)
    if config.depth_channel:  # Colour and height in; initialised as ResNet initialises it.
        resnet.conv1 = nn.Conv2d(4, 64, kernel_size=7, stride=2, padding=3, bias=False)
        nn.init.kaiming_normal_(resnet.conv1.weight, mode="fan_out", nonlinearity="relu")
    widths = [64 * block.expansion * 2 ** i for i in range(4)]
    return BackboneWithFPN(
        resnet, return_layers={"layer1": "0", "layer2": "1", "layer3": "2", "layer4": "3"},
        in_channels_list=widths, out_channels=config.fpn_channels)


def BuildMaskRcnn(config: MaskRcnnConfig, num_classes: int) -> MaskRCNN:
    """The network for ``num_classes`` piece classes (plus background), untrained."""
    backbone = _Backbone(config)
    anchors = AnchorGenerator(sizes=tuple((size,) for size in config.anchor_sizes),
                              aspect_ratios=(config.anchor_ratios,) * len(config.anchor_sizes))
    channels = config.fpn_channels
    mean, std = (_RGB_MEAN + (0.0,), _RGB_STD + (1.0,)) if config.depth_channel else (
        _RGB_MEAN, _RGB_STD)
    box_pool = torchvision.ops.MultiScaleRoIAlign(["0", "1", "2", "3"], 7, 2)
    mask_pool = torchvision.ops.MultiScaleRoIAlign(["0", "1", "2", "3"], 14, 2)
    return MaskRCNN(
        backbone, num_classes=None, min_size=config.input_size, max_size=config.input_size,
        image_mean=list(mean), image_std=list(std),
        rpn_anchor_generator=anchors,
        rpn_pre_nms_top_n_train=config.rpn_pre_nms_train,
        rpn_post_nms_top_n_train=config.rpn_post_nms_train,
        rpn_pre_nms_top_n_test=config.rpn_pre_nms_test,
        rpn_post_nms_top_n_test=config.rpn_post_nms_test,
        box_roi_pool=box_pool,
        box_head=TwoMLPHead(channels * 7 * 7, config.box_representation),
        box_predictor=FastRCNNPredictor(config.box_representation, num_classes + 1),
        box_batch_size_per_image=config.box_batch_size_per_image,
        box_detections_per_img=config.detections_per_image,
        # Only detections at or above the score threshold are used, so the rest are dropped
        # before the mask head, not after it.
        box_score_thresh=config.score_threshold,
        mask_roi_pool=mask_pool,
        mask_head=MaskRCNNHeads(channels, list(config.mask_layers), 1),
        mask_predictor=MaskRCNNPredictor(config.mask_layers[-1], config.mask_layers[-1],
                                         num_classes + 1),
    )


@dataclasses.dataclass(frozen=True)
class FrameMapping:
    """Where the network input comes from in the camera frame: crop, then uniform scale."""

    u0: int
    v0: int
    width: int  # Crop size in frame pixels.
    height: int
    scale: float  # Network pixels per frame pixel.

    @property
    def input_shape(self) -> tuple[int, int]:
        return (max(1, round(self.height * self.scale)), max(1, round(self.width * self.scale)))

    @property
    def window(self) -> tuple[slice, slice]:
        """The crop's (rows, columns) in the frame."""
        return (slice(self.v0, self.v0 + self.height), slice(self.u0, self.u0 + self.width))


def Mapping(config: MaskRcnnConfig, frame_height: int, frame_width: int) -> FrameMapping:
    if config.crop_box is None:
        u0, v0, u1, v1 = 0, 0, frame_width, frame_height
    else:
        u0, v0, u1, v1 = config.crop_box
        u0, v0 = max(0, u0), max(0, v0)
        u1, v1 = min(frame_width, u1), min(frame_height, v1)
    width, height = u1 - u0, v1 - v0
    return FrameMapping(u0, v0, width, height, config.input_size / max(width, height))


def TrayWhiteBalanceGains(crop: np.ndarray) -> np.ndarray:
    """Per-channel gains that bring the tray floor of ``crop`` ((h, w, 3) uint8, the workspace
    part of a frame) to ``TRAY_REFERENCE_RGB``: the light's colour and brightness divided out.

    The floor's colour is the mean of the pixels (every second row and column) whose
    brightness ranks inside ``WHITE_BALANCE_BAND``.
    """
    pixels = crop[::2, ::2].reshape(-1, 3)
    brightness = pixels.sum(axis=1, dtype=np.int32)
    low, high = np.quantile(brightness, WHITE_BALANCE_BAND)
    floor = pixels[(brightness >= low) & (brightness <= high)].mean(axis=0)
    return np.asarray(TRAY_REFERENCE_RGB) / np.maximum(floor, 1.0)


def ToInput(rgb: np.ndarray, mapping: FrameMapping, white_balance: bool = False) -> torch.Tensor:
    """(H, W, 3) uint8 frame -> (3, h, w) float tensor in [0, 1] of the cropped, scaled part,
    white-balanced on the tray floor if asked (``TrayWhiteBalanceGains``)."""
    crop = rgb[mapping.window]
    # Scaled and balanced in the frame's (h, w, 3) layout, then viewed as (3, h, w).
    pixels = torch.from_numpy(np.ascontiguousarray(crop)).float() / 255.0
    if white_balance:
        gains = torch.as_tensor(TrayWhiteBalanceGains(crop), dtype=pixels.dtype)
        pixels = (pixels * gains).clamp_(0.0, 1.0)
    return nn.functional.interpolate(pixels.permute(2, 0, 1)[None], size=mapping.input_shape,
                                     mode="bilinear", align_corners=False, antialias=True)[0]


def FloorHeight(depth: np.ndarray) -> np.ndarray:
    """(h, w) float32: the height of each pixel above the tray floor, m, from a depth image
    crop (m; no return reads inf or 0, and gets height 0).

    The floor is the plane fitted to the depth pixels near it, found from the image alone
    (a dataset's camera pose is jittered, and an episode's is known only as well as it is
    calibrated): it starts at the most common depth, 1 mm bins (the bare floor is the
    largest surface in a tray), and is refitted to the pixels within ``FLOOR_FIT_BAND`` of
    the plane a few times. Past the tray's walls the table lies below the floor: negative.
    """
    depth = np.asarray(depth, dtype=np.float64)
    seen = np.isfinite(depth) & (depth > 0)
    rows, columns = np.mgrid[0:depth.shape[0]:_FLOOR_FIT_STRIDE, 0:depth.shape[1]:_FLOOR_FIT_STRIDE]
    sample = seen[rows, columns]
    if np.count_nonzero(sample) < 3:
        return np.zeros(depth.shape, np.float32)
    v, u = rows[sample].astype(float), columns[sample].astype(float)
    d = depth[rows, columns][sample]
    millimetres = np.round(d * 1000.0).astype(np.int64)
    low = millimetres.min()
    plane = np.array([0.0, 0.0, (np.argmax(np.bincount(millimetres - low)) + low) / 1000.0])
    design = np.stack([u, v, np.ones_like(u)], axis=1)
    for _ in range(_FLOOR_FIT_ROUNDS):
        inliers = np.abs(design @ plane - d) <= FLOOR_FIT_BAND
        if np.count_nonzero(inliers) < 3:
            break
        plane = np.linalg.lstsq(design[inliers], d[inliers], rcond=None)[0]
    floor = (plane[0] * np.arange(depth.shape[1])[None, :]
             + plane[1] * np.arange(depth.shape[0])[:, None] + plane[2])
    return np.where(seen, floor - np.where(seen, depth, 0.0), 0.0).astype(np.float32)


def HeightChannel(depth: np.ndarray | None, mapping: FrameMapping) -> torch.Tensor:
    """(1, h, w) network-input height channel of an (H, W) depth frame (m): the crop's
    ``FloorHeight`` over ``HEIGHT_CHANNEL_SCALE``, clipped to ``HEIGHT_CHANNEL_RANGE``,
    scaled as the colour is; zeros where there is no depth image."""
    if depth is None:
        return torch.zeros((1, *mapping.input_shape))
    height = np.clip(FloorHeight(depth[mapping.window]), *HEIGHT_CHANNEL_RANGE)
    tensor = torch.from_numpy(height / HEIGHT_CHANNEL_SCALE)[None, None]
    return nn.functional.interpolate(tensor, size=mapping.input_shape, mode="bilinear",
                                     align_corners=False, antialias=True)[0]


def NetworkInput(config: MaskRcnnConfig, mapping: FrameMapping, rgb: np.ndarray,
                 depth: np.ndarray | None = None) -> torch.Tensor:
    """The network input of a frame, as its config takes it: (3, h, w) colour (``ToInput``),
    and the height channel (``HeightChannel``) fourth where ``config.depth_channel``."""
    image = ToInput(rgb[..., :3], mapping, config.white_balance)
    if not config.depth_channel:
        return image
    return torch.cat([image, HeightChannel(depth, mapping)])


def MasksToInput(masks: np.ndarray, mapping: FrameMapping) -> torch.Tensor:
    """(N, H, W) bool frame masks -> (N, h, w) uint8 network-input masks."""
    crop = masks[(slice(None), *mapping.window)]
    tensor = torch.from_numpy(np.ascontiguousarray(crop)).float()[None]
    scaled = nn.functional.interpolate(tensor, size=mapping.input_shape, mode="bilinear",
                                       align_corners=False)[0]
    return (scaled >= 0.5).to(torch.uint8)


def DetectInInput(model: MaskRCNN, image: torch.Tensor) -> dict[str, torch.Tensor]:
    """The eval-mode network on one (3, h, w) input, its masks left unpasted: ``boxes`` (N, 4)
    in input pixels, ``labels``, ``scores``, and ``masks`` (N, 1, M, M), each mask's
    probabilities over its box (torchvision's ``forward`` would paste them into the input
    image first; ``PasteMasksInFrame`` pastes them into the camera frame in one step)."""
    images, _ = model.transform([image])
    features = model.backbone(images.tensors)
    proposals, _ = model.rpn(images, features)
    (output,), _ = model.roi_heads(features, proposals, images.image_sizes)
    output["boxes"] = resize_boxes(output["boxes"], images.image_sizes[0], image.shape[-2:])
    return output


def _SampleWeights(cells: np.ndarray, side: int) -> np.ndarray:
    """(len(cells), side) weights of linear interpolation between mask cells, zero past the
    mask's edge cells: row k samples the mask at (fractional) cell index ``cells[k]``."""
    weights = np.zeros((len(cells), side))
    low = np.floor(cells).astype(int)
    fraction = cells - low
    for index, weight in ((low, 1.0 - fraction), (low + 1, fraction)):
        valid = (index >= 0) & (index < side)
        weights[np.flatnonzero(valid), index[valid]] = weight[valid]
    return weights


def PasteMasksInFrame(probabilities: torch.Tensor, boxes: torch.Tensor, mapping: FrameMapping,
                      frame_height: int, frame_width: int, threshold: float
                      ) -> list[tuple[np.ndarray, tuple[int, int, int, int]] | None]:
    """(N, 1, M, M) box-relative mask probabilities and their (N, 4) boxes in input pixels ->
    per detection, its (H, W) bool frame mask and inclusive pixel box, or None where no
    pixel reaches ``threshold``.

    Each frame pixel of the crop near the box samples the mask bilinearly where its centre
    falls, in the coordinates the mask targets were made in: torchvision's training crops
    each target with ``roi_align(aligned=False)``, which puts cell j of a box (x0, x1) at
    input coordinate x0 + 0.5 + (j + 0.5) (x1 - x0) / M (pixel i spans [i, i + 1)).
    """
    side = probabilities.shape[-1]
    results: list[tuple[np.ndarray, tuple[int, int, int, int]] | None] = []
    crop_u1, crop_v1 = mapping.u0 + mapping.width, mapping.v0 + mapping.height
    for mask, (x0, y0, x1, y1) in zip(probabilities[:, 0].double().numpy(),
                                      boxes.double().tolist(), strict=True):
        spans = []
        for low, high, origin, end in ((x0, x1, mapping.u0, crop_u1),
                                       (y0, y1, mapping.v0, crop_v1)):
            cell = max(high - low, 1e-6) / side
            # Frame pixels whose centres lie within one cell of the box's mask.
            first = max(origin, int(np.floor((low + 0.5 - cell) / mapping.scale + origin)))
            last = min(end, int(np.ceil((high + 0.5 + cell) / mapping.scale + origin)) + 1)
            inputs = (np.arange(first, last) + 0.5 - origin) * mapping.scale
            spans.append((first, last, _SampleWeights((inputs - low - 0.5) / cell - 0.5, side)))
        (u0, u1, across), (v0, v1, down) = spans
        if u1 <= u0 or v1 <= v0:
            results.append(None)
            continue
        window = (down @ mask @ across.T) >= threshold
        if not window.any():
            results.append(None)
            continue
        frame = np.zeros((frame_height, frame_width), bool)
        frame[v0:v1, u0:u1] = window
        wu0, wv0, wu1, wv1 = BoundingBox(window)
        results.append((frame, (u0 + wu0, v0 + wv0, u0 + wu1, v0 + wv1)))
    return results
