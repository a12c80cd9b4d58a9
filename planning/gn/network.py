"""The Grasp Network: a fully convolutional Q-network scoring top-down grasps at every cell.

As in Zeng et al.'s visual pushing-grasping and the paper's Fig. 7, the heightmap (colour,
height and one channel per class) is padded to hold its own rotations, rotated by each of
``num_rotations`` angles theta_k = k pi / num_rotations, run through the trunk, and the scores
are rotated back. In the rotated frame the pads close along the image's columns, so that
cell (i, j) of rotation k scores a grasp centred there whose pads close along world direction
theta_k: the angle convention of GraspAction.theta.

The trunk is a ResNet-FPN built from torchvision's blocks without pretrained weights, with
GroupNorm in place of batch norm. Its finest level (stride 4) goes through a small head and the
footprint layer: one convolution whose kernel spans the 2F-85 at the layer's resolution, a pad's
length (22 mm) along the rows and the two fully open pads' outer span (85 mm apart plus 6 mm
each) along the columns: 11 x 49 cells at 2 mm, where the paper's is 11 x 57.
"""

import collections
import dataclasses
import functools
import math

import numpy as np
import torch
from torch import nn
from torch.nn import functional
from torchvision.models.detection.backbone_utils import BackboneWithFPN
from torchvision.models.resnet import BasicBlock, Bottleneck, conv1x1

from diagrams.gripper import MAXIMUM_OPENING
from planning.gn.config import GraspNetworkConfig, ValidateGraspNetworkConfig
from planning.gn.heightmap import Heightmap
from planning.policies.oracle import PAD_HALF_LENGTH, PAD_THICKNESS

# Heights are divided by this before they enter the network, m.
HEIGHT_SCALE = 0.05
_BLOCKS = {"basic": BasicBlock, "bottleneck": Bottleneck}


@dataclasses.dataclass(frozen=True)
class GraspPrediction:
    """The network's best grasp and its whole score map.

    Attributes:
        x, y: Grasp point in the world frame, m.
        theta: Direction of the line between the pads, rad, in [0, pi).
        confidence: The predicted grasp score r_hat in [0, 1].
        rotation_index, row, column: Where the best score is in ``scores``.
        scores: (num_rotations, S, S) scores in [0, 1], rotation k at angle theta_k.
    """

    x: float
    y: float
    theta: float
    confidence: float
    rotation_index: int
    row: int
    column: int
    scores: np.ndarray


def _OddCovering(cells: float) -> int:
    """The smallest odd integer not below cells (with slack for rounding), at least 1."""
    return max(1, 2 * math.ceil((cells - 1) / 2 - 1e-6) + 1)


def FootprintKernelShape(pixel_size: float) -> tuple[int, int]:
    """(rows, columns) of the footprint kernel at cells of pixel_size metres.

    Rows span a pad's length, columns the open pads' outer span, both rounded up to odd sizes.
    """
    return (_OddCovering(2 * PAD_HALF_LENGTH / pixel_size),
            _OddCovering((MAXIMUM_OPENING + 2 * PAD_THICKNESS) / pixel_size))


def PaddedSize(heightmap_size: int) -> int:
    """The side of the padded input: holds the heightmap at any rotation, a multiple of 32."""
    return 32 * math.ceil(heightmap_size * math.sqrt(2) / 32)


def RotationAngles(config: GraspNetworkConfig) -> np.ndarray:
    """theta_k of each rotation index k, rad."""
    return np.arange(config.num_rotations) * np.pi / config.num_rotations


def _ResNetBody(config: GraspNetworkConfig, in_channels: int) -> tuple[nn.Module, list[int]]:
    """The stem and four residual stages (torchvision's ResNet layout), and their widths."""
    norm = functools.partial(nn.GroupNorm, config.norm_groups)
    block = _BLOCKS[config.block]
    stem = config.stage_widths[0]
    layers = collections.OrderedDict(
        conv1=nn.Conv2d(in_channels, stem, kernel_size=7, stride=2, padding=3, bias=False),
        bn1=norm(stem), relu=nn.ReLU(inplace=True),
        maxpool=nn.MaxPool2d(kernel_size=3, stride=2, padding=1))
    inplanes, widths = stem, []
    for index, (blocks, width) in enumerate(zip(config.stage_blocks, config.stage_widths,
                                                strict=True)):
        stride = 1 if index == 0 else 2
        outplanes = width * block.expansion
        downsample = None
        if stride != 1 or inplanes != outplanes:
            downsample = nn.Sequential(conv1x1(inplanes, outplanes, stride), norm(outplanes))
        stage = [block(inplanes, width, stride, downsample, norm_layer=norm)]
        stage += [block(outplanes, width, norm_layer=norm) for _ in range(1, blocks)]
        layers[f"layer{index + 1}"] = nn.Sequential(*stage)
        inplanes = outplanes
        widths.append(outplanes)
    return nn.Sequential(layers), widths


class _Features(nn.Module):
    """ResNet-FPN's finest level through the head, resampled to the footprint's stride."""

    def __init__(self, config: GraspNetworkConfig, in_channels: int):
        super().__init__()
        body, widths = _ResNetBody(config, in_channels)
        self.trunk = BackboneWithFPN(
            body, return_layers={f"layer{i + 1}": str(i) for i in range(4)},
            in_channels_list=widths, out_channels=config.fpn_channels)
        self.head = nn.Sequential(
            nn.Conv2d(config.fpn_channels, config.head_channels, 3, padding=1),
            nn.ReLU(inplace=True))
        self._stride = config.footprint_stride

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        finest = self.head(self.trunk(images)["0"])
        size = (images.shape[-2] // self._stride, images.shape[-1] // self._stride)
        return functional.interpolate(finest, size=size, mode="bilinear", align_corners=False)


def _RotationGrids(angles: np.ndarray, batch: int, size: int, dtype) -> torch.Tensor:
    """Sampling grids that rotate (batch x angles) square images by each angle.

    The rotated image J of I by theta is J(p) = I(R(theta) p) about the centre, with p in
    (column, row) coordinates: the scene turned by -theta.
    """
    cos, sin = np.cos(angles), np.sin(angles)
    matrices = np.zeros((len(angles), 2, 3))
    matrices[:, 0, 0], matrices[:, 0, 1] = cos, -sin
    matrices[:, 1, 0], matrices[:, 1, 1] = sin, cos
    matrices = torch.as_tensor(np.repeat(matrices, batch, axis=0), dtype=dtype)
    return functional.affine_grid(matrices, [len(matrices), 1, size, size], align_corners=False)


class GraspNetwork(nn.Module):
    """Scores top-down grasps at every heightmap cell and rotation.

    Input: (B, 4 + C, S, S) tensors from HeightmapToInput. Output: (B, R, S, S) logits;
    sigmoid gives the grasp score in [0, 1]. ``features`` (padded rotated input -> head
    features at the footprint's stride) and ``footprint`` (the last layer) are the two parts.
    """

    def __init__(self, config: GraspNetworkConfig, classes: tuple[str, ...]):
        super().__init__()
        ValidateGraspNetworkConfig(config)
        self.config = config
        self.classes = tuple(classes)
        self.features = _Features(config, in_channels=4 + len(self.classes))
        rows, columns = FootprintKernelShape(config.pixel_size * config.footprint_stride)
        self.footprint = nn.Conv2d(config.head_channels, 1, (rows, columns),
                                   padding=(rows // 2, columns // 2))

    def forward(self, inputs: torch.Tensor,
                rotation_indices: list[int] | None = None) -> torch.Tensor:
        """(B, R, S, S) logits of the rotations asked for (all by default), in that order."""
        indices = list(range(self.config.num_rotations)) if rotation_indices is None \
            else list(rotation_indices)
        batch, _, size, _ = inputs.shape
        padded_size = PaddedSize(size)
        margin = (padded_size - size) // 2
        padded = functional.pad(inputs, (margin, margin, margin, margin))
        angles = RotationAngles(self.config)[indices]
        # Rotation-major batch: all B heightmaps at theta_0, then at theta_1, ...
        stacked = padded.repeat(len(indices), 1, 1, 1)
        rotated = functional.grid_sample(
            stacked, _RotationGrids(angles, batch, padded_size, inputs.dtype),
            mode="bilinear", padding_mode="zeros", align_corners=False)
        logits = self.footprint(self.features(rotated))
        if logits.shape[-1] != padded_size:
            logits = functional.interpolate(logits, size=(padded_size, padded_size),
                                            mode="bilinear", align_corners=False)
        back = functional.grid_sample(
            logits, _RotationGrids(-angles, batch, padded_size, inputs.dtype),
            mode="bilinear", padding_mode="zeros", align_corners=False)
        back = back[:, 0, margin:margin + size, margin:margin + size]
        return back.reshape(len(indices), batch, size, size).transpose(0, 1)

    def Predict(self, heightmap: Heightmap) -> GraspPrediction:
        """The best grasp of the heightmap over all cells and rotations."""
        inputs = HeightmapToInput(heightmap, self.config, self.classes)[None]
        with torch.no_grad():
            scores = torch.sigmoid(self(inputs))[0].numpy()
        return PredictionFromScores(scores, heightmap, self.config)


def PredictionFromScores(scores: np.ndarray, heightmap: Heightmap,
                         config: GraspNetworkConfig) -> GraspPrediction:
    """The best of (R, S, S) scores as a grasp in the world."""
    rotation, row, column = np.unravel_index(int(np.argmax(scores)), scores.shape)
    x, y = heightmap.PixelsToWorld([row], [column])[0]
    return GraspPrediction(x=float(x), y=float(y),
                           theta=float(RotationAngles(config)[rotation]),
                           confidence=float(scores[rotation, row, column]),
                           rotation_index=int(rotation), row=int(row), column=int(column),
                           scores=scores)


def HeightmapToInput(heightmap: Heightmap, config: GraspNetworkConfig,
                     classes: tuple[str, ...]) -> torch.Tensor:
    """(4 + C, S, S) float tensor: colour in [0, 1], height / HEIGHT_SCALE, class masks."""
    if heightmap.size != config.heightmap_size or not math.isclose(
            heightmap.pixel_size, config.pixel_size, rel_tol=1e-9):
        raise ValueError(f"heightmap of {heightmap.size} cells of {heightmap.pixel_size} m, "
                         f"the network takes {config.heightmap_size} of {config.pixel_size} m")
    if tuple(heightmap.classes) != tuple(classes):
        raise ValueError(f"heightmap classes {list(heightmap.classes)}, the network takes "
                         f"{list(classes)}")
    channels = np.concatenate([
        np.moveaxis(heightmap.colors, -1, 0).astype(np.float32) / 255.0,
        heightmap.heights[None].astype(np.float32) / HEIGHT_SCALE,
        heightmap.class_masks.astype(np.float32),
    ])
    return torch.from_numpy(np.ascontiguousarray(channels))
