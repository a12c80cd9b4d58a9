"""The aluminium check of Mask R-CNN's Cu calls: fitted on labelled images, applied to calls."""

import dataclasses
import json
import pathlib

import cv2
import numpy as np
import pytest

from perception.datasets.coco import CocoSplit, DatasetError, Instance, LabeledImage
from perception.detections import BoundingBox, Detection
from perception.maskrcnn.aluminium_check import (
    AluminiumCheck,
    AluminiumCheckedPredictor,
    AluminiumCheckPath,
    FitAluminiumCheck,
    LoadAluminiumCheck,
    SaveAluminiumCheck,
)
from perception.maskrcnn.predictor import ShippedCheckpoint
from scrapsort.cli import main
from scrapsort.errors import UserInputError
from scrapsort.run_folders import FileDigest
from scrapsort.scenario import LoadScenario

COPPER, ALUMINIUM, FLOOR = (200, 110, 50), (170, 170, 175), (40, 40, 40)


@dataclasses.dataclass
class _Config:
    white_balance: bool = False


class _FixedPredictor:
    """Stands in for the network: calls each labelled piece what ``calls`` says."""

    classes = ["Cu", "CuAl"]
    config = _Config()
    name = "fixed"
    uses_depth = False

    def __init__(self, calls: dict[int, list[str]]):
        self.calls = calls  # Image id -> the class called for each of its pieces.

    def Predict(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> list[Detection]:
        image_id = int(rgb[0, 0, 0])  # Each image carries its id in its first pixel.
        masks = _PieceMasks(rgb.shape[:2])
        return [Detection(mask=mask, piece_class=called, score=0.9, box=BoundingBox(mask))
                for mask, called in zip(masks, self.calls[image_id], strict=True)]


def _PieceMasks(shape) -> list[np.ndarray]:
    """Two pieces of 20 x 20 px per image."""
    masks = []
    for left in (10, 50):
        mask = np.zeros(shape, bool)
        mask[10:30, left:left + 20] = True
        masks.append(mask)
    return masks


def _Image(folder: pathlib.Path, image_id: int, grey_rows: tuple[int, int]) -> LabeledImage:
    """A Cu piece (all copper) and a CuAl piece with ``grey_rows`` of 20 in aluminium."""
    rgb = np.full((40, 80, 3), FLOOR, np.uint8)
    cu, cual = _PieceMasks(rgb.shape[:2])
    rgb[cu] = COPPER
    rgb[cual] = COPPER
    rgb[10:10 + grey_rows[0], 50:70] = ALUMINIUM
    rgb[30 - grey_rows[1]:30, 10:30] = ALUMINIUM  # Grey on the Cu piece (a highlight).
    rgb[0, 0] = image_id
    path = folder / f"{image_id}.png"
    cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    return LabeledImage(image_id=image_id, path=path, width=80, height=40, instances=(
        Instance(mask=cu, piece_class="Cu", annotation_id=2 * image_id),
        Instance(mask=cual, piece_class="CuAl", annotation_id=2 * image_id + 1)))


def test_the_fit_turns_cual_calls_with_grey_and_no_cu_piece(tmp_path):
    # Image 1: 6 grey rows of 20 on the CuAl piece, called CuAl. Image 2: 2 grey rows,
    # called Cu (the network's mistake), and a Cu piece with one grey row of highlight.
    images = (_Image(tmp_path, 1, (6, 0)), _Image(tmp_path, 2, (2, 1)))
    split = CocoSplit(path=tmp_path / "train.json", classes=("Cu", "CuAl"), images=images)
    network = _FixedPredictor({1: ["Cu", "CuAl"], 2: ["Cu", "Cu"]})
    checkpoint = tmp_path / "net.pt"
    checkpoint.write_bytes(b"weights")
    check = FitAluminiumCheck(network, split, checkpoint)
    # The threshold is the Cu piece's share (1 row of 20), so the CuAl piece's 2 rows pass.
    assert check.min_fraction == pytest.approx(0.05)
    assert check.fit["cual_called_cu"] == 1 and check.fit["cual_called_cu_turned"] == 1
    checked = AluminiumCheckedPredictor(network, check)
    calls = [d.piece_class for d in checked.Predict(images[1].LoadRgb())]
    assert calls == ["Cu", "CuAl"]
    assert [d.piece_class for d in checked.Predict(images[0].LoadRgb())] == ["Cu", "CuAl"]
    # Saved and loaded for the same checkpoint it is the same check.
    SaveAluminiumCheck(check, tmp_path / "check.json")
    assert LoadAluminiumCheck(tmp_path / "check.json", checkpoint) == check


def test_a_missing_corrupt_or_mismatched_check_is_refused(tmp_path):
    checkpoint = tmp_path / "net.pt"
    checkpoint.write_bytes(b"weights")
    other = tmp_path / "other.pt"
    other.write_bytes(b"other weights")
    with pytest.raises(DatasetError, match="missing"):
        LoadAluminiumCheck(tmp_path / "none.json", checkpoint)
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(DatasetError, match="corrupt"):
        LoadAluminiumCheck(tmp_path / "bad.json", checkpoint)
    check = AluminiumCheck(max_saturation=50, min_value=100, min_fraction=0.02,
                           checkpoint_sha256=FileDigest(checkpoint, "checkpoint"))
    SaveAluminiumCheck(check, tmp_path / "check.json")
    with pytest.raises(DatasetError, match="another checkpoint"):
        LoadAluminiumCheck(tmp_path / "check.json", other)
    assert json.loads((tmp_path / "check.json").read_text())["format"] == (
        "scrapsort-aluminium-check")
    # A network of other classes, and a fit on other classes.
    brass = _FixedPredictor({})
    brass.classes = ["Al", "Cu", "brass"]
    with pytest.raises(DatasetError, match="classes Cu and CuAl"):
        AluminiumCheckedPredictor(brass, check)
    split = CocoSplit(path=tmp_path / "train.json", classes=("Al", "Cu", "brass"), images=())
    with pytest.raises(DatasetError, match="Cu and CuAl"):
        FitAluminiumCheck(_FixedPredictor({}), split, checkpoint)


def test_the_cli_refuses_the_check_for_a_colour_model(tmp_path, capsys):
    assert main(["evaluate", "--model", "color", "--dataset", str(tmp_path),
                 "--aluminium-check", str(tmp_path / "check.json")]) == 2
    assert "for maskrcnn" in capsys.readouterr().err


def test_the_shipped_check_is_fitted_for_the_shipped_network_and_only_for_maskrcnn():
    check = LoadAluminiumCheck(AluminiumCheckPath("shipped"), ShippedCheckpoint())
    assert 0.0 < check.min_fraction < 1.0 and check.fit["cual_called_cu_turned"] > 0
    with pytest.raises(UserInputError, match="for the maskrcnn detector"):
        LoadScenario(name_or_file="default", overrides=(
            "{perception: {detector: ground_truth, aluminium_check: shipped}}"))
    with pytest.raises(UserInputError, match="is not a file"):
        LoadScenario(name_or_file="default",
                     overrides="{perception: {aluminium_check: /no/such/check.json}}")
