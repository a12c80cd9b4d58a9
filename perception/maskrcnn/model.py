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
from torchvision.models.resnet import BasicBlock, Bottleneck, ResNet

from perception.maskrcnn.config import TRAY_REFERENCE_RGB, WHITE_BALANCE_BAND, MaskRcnnConfig

_STAGES = {"resnet10": (BasicBlock, [1, 1, 1, 1]), "resnet18": (BasicBlock, [2, 2, 2, 2]),
           "resnet50": (Bottleneck, [3, 4, 6, 3])}


def _Backbone(config: MaskRcnnConfig) -> BackboneWithFPN:
    if config.backbone not in _STAGES:
        raise ValueError(f"unknown backbone {config.backbone!r}")
    block, layers = _STAGES[config.backbone]
    norm = functools.partial(nn.GroupNorm, config.norm_groups)
    resnet = ResNet(block, layers, norm_layer=norm)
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
    box_pool = torchvision.ops.MultiScaleRoIAlign(["0", "1", "2", "3"], 7, 2)
    mask_pool = torchvision.ops.MultiScaleRoIAlign(["0", "1", "2", "3"], 14, 2)
    return MaskRCNN(
        backbone, num_classes=None, min_size=config.input_size, max_size=config.input_size,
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
    pixels = crop[::2, ::2].reshape(-1, 3).astype(np.float64)
    brightness = pixels.sum(axis=1)
    low, high = np.quantile(brightness, WHITE_BALANCE_BAND)
    floor = pixels[(brightness >= low) & (brightness <= high)].mean(axis=0)
    return np.asarray(TRAY_REFERENCE_RGB) / np.maximum(floor, 1.0)


def ToInput(rgb: np.ndarray, mapping: FrameMapping, white_balance: bool = False) -> torch.Tensor:
    """(H, W, 3) uint8 frame -> (3, h, w) float tensor in [0, 1] of the cropped, scaled part,
    white-balanced on the tray floor if asked (``TrayWhiteBalanceGains``)."""
    crop = rgb[mapping.v0:mapping.v0 + mapping.height, mapping.u0:mapping.u0 + mapping.width]
    tensor = torch.from_numpy(np.ascontiguousarray(crop)).permute(2, 0, 1).float() / 255.0
    if white_balance:
        gains = torch.as_tensor(TrayWhiteBalanceGains(crop), dtype=tensor.dtype)
        tensor = (tensor * gains[:, None, None]).clamp(0.0, 1.0)
    return nn.functional.interpolate(tensor[None], size=mapping.input_shape, mode="bilinear",
                                     align_corners=False, antialias=True)[0]


def MasksToInput(masks: np.ndarray, mapping: FrameMapping) -> torch.Tensor:
    """(N, H, W) bool frame masks -> (N, h, w) uint8 network-input masks."""
    crop = masks[:, mapping.v0:mapping.v0 + mapping.height, mapping.u0:mapping.u0 + mapping.width]
    tensor = torch.from_numpy(np.ascontiguousarray(crop)).float()[None]
    scaled = nn.functional.interpolate(tensor, size=mapping.input_shape, mode="bilinear",
                                       align_corners=False)[0]
    return (scaled >= 0.5).to(torch.uint8)


def ProbabilitiesToFrame(probabilities: torch.Tensor, mapping: FrameMapping,
                         frame_height: int, frame_width: int, threshold: float) -> np.ndarray:
    """(N, 1, h, w) mask probabilities of the input -> (N, H, W) bool masks of the frame."""
    count = probabilities.shape[0]
    masks = np.zeros((count, frame_height, frame_width), bool)
    if count:
        scaled = nn.functional.interpolate(probabilities, size=(mapping.height, mapping.width),
                                           mode="bilinear", align_corners=False)[:, 0]
        masks[:, mapping.v0:mapping.v0 + mapping.height,
              mapping.u0:mapping.u0 + mapping.width] = (scaled >= threshold).numpy()
    return masks
