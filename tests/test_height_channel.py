"""Mask R-CNN's height channel: the floor fitted from the depth image alone, a colour network
grown into a colour-and-height one unchanged, the augmentation's handling of the channel,
and depth images read (or refused) from a dataset."""

import dataclasses

import numpy as np
import pytest
import torch

from perception.datasets.coco import DatasetError, LabeledImage
from perception.maskrcnn.checkpoint import SaveCheckpoint
from perception.maskrcnn.config import CONFIGS, HEIGHT_CHANNEL_SCALE
from perception.maskrcnn.model import BuildMaskRcnn, FloorHeight, HeightChannel, Mapping
from perception.maskrcnn.train import Augment, Sample, _LoadInitWeights


def _TiltedFloorWithBox() -> tuple[np.ndarray, np.ndarray]:
    """A 200 x 240 depth crop: a floor 0.775 m away, tilted by 0.5 degree along u (8 mm across
    it, more than ``FLOOR_FIT_BAND``), a 20 mm block, a table 12 mm below the floor along
    the left edge and a few pixels with no return; and the block's mask."""
    v, u = np.mgrid[0:200, 0:240]
    depth = 0.775 + np.tan(np.radians(0.5)) * 0.0019 * (u - 120)
    block = (v >= 80) & (v < 120) & (u >= 150) & (u < 200)
    depth = np.where(block, depth - 0.020, depth)
    depth[:, :12] += 0.012
    depth[5:8, 100:110] = np.inf
    depth[9, 100:110] = 0.0
    return depth.astype(np.float32), block


def test_the_floor_is_fitted_from_the_depth_image_alone():
    depth, block = _TiltedFloorWithBox()
    height = FloorHeight(depth)
    floor = ~block
    floor[:, :12] = False
    floor[5:8, 100:110] = floor[9, 100:110] = False
    assert np.abs(height[floor]).max() < 2e-4
    assert np.allclose(height[block], 0.020, atol=2e-4)
    assert np.allclose(height[:, :12], -0.012, atol=2e-4)
    assert (height[5:8, 100:110] == 0.0).all() and (height[9, 100:110] == 0.0).all()
    # No depth at all: height zero everywhere.
    assert (FloorHeight(np.full((20, 20), np.inf, np.float32)) == 0).all()


def test_the_height_channel_is_the_floor_height_scaled_and_zero_without_depth():
    config = CONFIGS["tiny"]
    frame = np.full((480, 640), 0.775, np.float32)
    frame[200:260, 300:360] -= 0.03
    mapping = Mapping(config, 480, 640)
    channel = HeightChannel(frame, mapping)
    assert channel.shape == (1, *mapping.input_shape)
    assert channel.max() == pytest.approx(0.03 / HEIGHT_CHANNEL_SCALE, rel=1e-3)
    assert channel.min() == pytest.approx(0.0, abs=1e-6)
    assert (HeightChannel(None, mapping) == 0).all()


def test_a_colour_network_grown_into_a_height_one_starts_as_it_was(tmp_path):
    depth_config = CONFIGS["tiny"]
    assert depth_config.depth_channel
    colour_config = dataclasses.replace(depth_config, depth_channel=False)
    torch.manual_seed(3)
    colour = BuildMaskRcnn(colour_config, 2).eval()
    SaveCheckpoint(tmp_path / "colour.pt", colour, colour_config, ["Cu", "CuAl"])
    grown = BuildMaskRcnn(depth_config, 2)
    _LoadInitWeights(grown, tmp_path / "colour.pt", ["Cu", "CuAl"], "tiny")
    grown.eval()
    rgb = torch.rand(3, 96, 96)
    height = torch.rand(1, 96, 96)
    with torch.no_grad():
        colour_images, _ = colour.transform([rgb])
        grown_images, _ = grown.transform([torch.cat([rgb, height])])
        assert grown_images.tensors.shape[1] == 4
        expected = colour.backbone(colour_images.tensors)
        actual = grown.backbone(grown_images.tensors)
    for level, features in expected.items():
        assert torch.allclose(features, actual[level], atol=1e-5)
    # The height weights start at zero and train from there.
    assert (grown.backbone.body.conv1.weight[:, 3] == 0).all()


def test_augmentation_jitters_colour_only_and_sometimes_drops_the_height():
    image = torch.rand(4, 32, 32)
    image[3] = torch.linspace(0, 1, 32)[None, :]
    sample = Sample(image, torch.zeros((1, 32, 32), dtype=torch.uint8), torch.tensor([1]))
    sample.masks[0, 10:20, 10:20] = 1
    turned_heights = [torch.rot90(image[3], k, (0, 1)) for k in range(4)]
    choices = turned_heights + [h.flip(1) for h in turned_heights]
    dropped = 0
    for seed in range(60):
        augmented, _ = Augment(sample, np.random.default_rng(seed))
        height = augmented[3]
        if (height == 0).all():
            dropped += 1
        else:
            assert any(torch.equal(height, choice) for choice in choices)
    assert 2 <= dropped <= 20  # DEPTH_DROPOUT of 60.


def test_depth_images_are_read_in_metres_and_bad_ones_refused(tmp_path):
    import cv2

    millimetres = np.full((4, 6), 775, np.uint16)
    millimetres[0, 0] = 0
    cv2.imwrite(str(tmp_path / "d.png"), millimetres)
    labeled = LabeledImage(image_id=1, path=tmp_path / "rgb.png", width=6, height=4,
                           instances=(), depth_path=tmp_path / "d.png")
    depth = labeled.LoadDepth()
    assert depth.dtype == np.float32 and depth[1, 1] == pytest.approx(0.775)
    assert np.isinf(depth[0, 0])
    assert dataclasses.replace(labeled, depth_path=None).LoadDepth() is None
    (tmp_path / "corrupt.png").write_bytes(b"\x89PNG truncated")
    cv2.imwrite(str(tmp_path / "colour.png"), np.zeros((4, 6, 3), np.uint8))
    cv2.imwrite(str(tmp_path / "small.png"), millimetres[:3])
    for name, message in (("missing.png", "missing"), ("corrupt.png", "corrupt"),
                          ("colour.png", "16-bit"), ("small.png", "its record says")):
        with pytest.raises(DatasetError, match=message):
            dataclasses.replace(labeled, depth_path=tmp_path / name).LoadDepth()
