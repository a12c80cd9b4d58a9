"""Mask R-CNN configurations: the paper's ResNet-50-FPN, a CPU-first default, a tiny one for tests.

Every size lives here. The default crops the workspace out of the 640 x 480 camera frame and
scales it to ``input_size`` pixels a side, about 1.9 mm per pixel over the tray, so that a
3-6 cm piece spans 15-31 pixels. (Until 2026-12-17 it was 288 pixels, 1.7 mm; the shipped
network was fine-tuned from that one at 256, which is a fifth less arithmetic a frame.)
"""

import dataclasses


@dataclasses.dataclass(frozen=True)
class MaskRcnnConfig:
    name: str
    # ResNet stages: "resnet50" (torchvision's), or "resnet10" (BasicBlock, one block a stage).
    backbone: str
    # Channels of every FPN level.
    fpn_channels: int
    # Groups of the GroupNorm layers that replace batch norm (training starts from scratch,
    # with small batches).
    norm_groups: int
    # Box head hidden width; mask head conv widths.
    box_representation: int
    mask_layers: tuple[int, ...]
    # Anchor side per FPN level (P2..P6), pixels of the network input, and aspect ratios.
    anchor_sizes: tuple[int, ...]
    anchor_ratios: tuple[float, ...]
    # (u_min, v_min, u_max, v_max) of the camera frame that the network sees, or None for the
    # whole frame; then scaled so that its longer side is ``input_size``.
    crop_box: tuple[int, int, int, int] | None
    input_size: int
    # Proposals kept before and after NMS, training and test.
    rpn_pre_nms_train: int
    rpn_post_nms_train: int
    rpn_pre_nms_test: int
    rpn_post_nms_test: int
    box_batch_size_per_image: int
    detections_per_image: int
    # Detections below this score are dropped; mask probability threshold.
    score_threshold: float = 0.5
    mask_threshold: float = 0.5
    # Scale each colour channel of the crop so that the tray floor has the colour it has
    # under the training light (``TrayWhiteBalanceGains``), in training and inference alike.
    # Checkpoints saved before the field existed load with False, as they were trained.
    white_balance: bool = False
    # A top view shows each pixel of at most one piece. Detections are taken by descending
    # score; one with more than this fraction of its mask on pixels already taken is dropped
    # (a second detection of a piece), the others keep only their pixels not yet taken. None:
    # every detection as the network gives it (as checkpoints saved before the field were).
    max_mask_overlap: float | None = None
    # A fourth input channel: each pixel's height above the tray floor, from the depth image
    # (``HeightChannel``). Touching copper pieces show one colour and a height step at their
    # edge. Without a depth image the channel reads 0, and training drops it from a share of
    # the samples (``DEPTH_DROPOUT``) so that the network still works from colour alone.
    # Checkpoints saved before the field existed load with False, as they were trained.
    depth_channel: bool = False
    # Training.
    batch_size: int = 4
    learning_rate: float = 1e-3
    weight_decay: float = 1e-4
    warmup_iterations: int = 200
    epochs: int = 40


# The tray floor's colour, 0-255 RGB, under the training light: the mean of the white-balance
# estimate (``TrayWhiteBalanceGains``) over the 314 training images of `scrapsort dataset
# --scenario cu-cual --seed 0 --images 440` (2026-12-21; standard deviation 2.8, 2.8 and 3.8
# between images). Every dataset preset and episode shares this tray.
TRAY_REFERENCE_RGB = (31.224, 29.983, 29.052)
# The tray floor is the darkest large surface in the crop and the pieces the brightest, so its
# colour is estimated from the pixels whose brightness ranks between these quantiles: pure
# floor while the pieces cover less than 40% of the crop.
WHITE_BALANCE_BAND = (0.2, 0.6)

# The height channel: metres of height above the tray floor per unit of the channel, and the
# range it is clipped to, m (below the floor is outside the tray, past its walls).
HEIGHT_CHANNEL_SCALE = 0.02
HEIGHT_CHANNEL_RANGE = (-0.01, 0.08)
# The floor is fitted as a plane to the depth pixels within this distance of it, m: a
# camera a few tenths of a degree off vertical sees the floor's depth change by millimetres
# across the tray, as much as a thin piece stands.
FLOOR_FIT_BAND = 0.004
# Share of the training samples whose height channel is zeroed, as without a depth image.
DEPTH_DROPOUT = 0.15

# The camera frame's part that holds the tray (inner 0.45 m plus walls and a jitter margin).
WORKSPACE_CROP = (112, 8, 536, 432)

CONFIGS = {
    "paper": MaskRcnnConfig(
        name="paper", backbone="resnet50", fpn_channels=256, norm_groups=32,
        box_representation=1024, mask_layers=(256, 256, 256, 256),
        anchor_sizes=(16, 32, 64, 128, 256), anchor_ratios=(0.5, 1.0, 2.0),
        crop_box=None, input_size=640, rpn_pre_nms_train=2000, rpn_post_nms_train=2000,
        rpn_pre_nms_test=1000, rpn_post_nms_test=1000, box_batch_size_per_image=512,
        detections_per_image=100, batch_size=2, learning_rate=5e-4),
    "default": MaskRcnnConfig(
        name="default", backbone="resnet10", fpn_channels=128, norm_groups=16,
        box_representation=256, mask_layers=(128, 128),
        anchor_sizes=(12, 24, 48, 96, 192), anchor_ratios=(0.5, 1.0, 2.0),
        crop_box=WORKSPACE_CROP, input_size=256, rpn_pre_nms_train=600,
        rpn_post_nms_train=300, rpn_pre_nms_test=300, rpn_post_nms_test=60,
        box_batch_size_per_image=128, detections_per_image=40, white_balance=True,
        max_mask_overlap=0.5, depth_channel=True),
    # For tests only: trains in seconds, learns little.
    "tiny": MaskRcnnConfig(
        name="tiny", backbone="resnet10", fpn_channels=64, norm_groups=8,
        box_representation=128, mask_layers=(64, 64),
        anchor_sizes=(8, 16, 32, 64, 128), anchor_ratios=(0.5, 1.0, 2.0),
        crop_box=WORKSPACE_CROP, input_size=224, rpn_pre_nms_train=300,
        rpn_post_nms_train=150, rpn_pre_nms_test=150, rpn_post_nms_test=30,
        box_batch_size_per_image=64, detections_per_image=30, score_threshold=0.3,
        batch_size=1, learning_rate=3e-3, warmup_iterations=20, epochs=60,
        white_balance=True, max_mask_overlap=0.5, depth_channel=True),
}


@dataclasses.dataclass(frozen=True)
class CloseLookConfig:
    """The close look (perception/maskrcnn/close_look.py): a small CNN that classifies each
    detected piece again from its own pixels at camera resolution."""

    name: str
    # The patch: ``patch_size`` pixels a side, cut around the detection's box from a square of
    # the frame ``margin`` times the box's longer side, at least ``min_side`` frame pixels
    # (about 1.1 mm per frame pixel over the tray: 64 px, 7 cm, holds most pieces unscaled).
    patch_size: int
    min_side: int
    margin: float
    # (output channels, stride) of each 3 x 3 convolution; the head sees their mean and max.
    layers: tuple[tuple[int, int], ...]
    batch_size: int
    learning_rate: float
    weight_decay: float
    epochs: int
    # Training augmentation: the eight right-angle rotations and flips of the patch, a shift
    # of up to ``shift`` pixels, and a brightness gain within 1 +- ``gain_jitter``.
    shift: int
    gain_jitter: float


# The patch's colour is normalised as (value - mean) / std, in [0, 1] units.
CLOSE_LOOK_RGB_MEAN, CLOSE_LOOK_RGB_STD = 0.4, 0.3
# A detection is a labelled piece's, for training the close look, at this mask IoU (as the
# evaluation matches them).
CLOSE_LOOK_MATCH_IOU = 0.5

CLOSE_LOOK_CONFIGS = {
    # Chosen on a probe of 2026-12-22 (README, the close look): 20-25 epochs of it made half
    # as many wrong calls as the network on the held-out pieces.
    "default": CloseLookConfig(
        name="default", patch_size=64, min_side=64, margin=1.15,
        layers=((24, 1), (32, 2), (32, 1), (64, 2), (64, 1), (128, 2), (128, 1)),
        batch_size=64, learning_rate=1e-3, weight_decay=1e-4, epochs=20, shift=3,
        gain_jitter=0.1),
    # For tests only.
    "tiny": CloseLookConfig(
        name="tiny", patch_size=32, min_side=32, margin=1.15,
        layers=((8, 2), (16, 2), (16, 1)), batch_size=8, learning_rate=3e-3,
        weight_decay=1e-4, epochs=30, shift=1, gain_jitter=0.1),
}
