"""Dataset generation: COCO output, exact masks, resumability, and bad dataset files."""

import json
import shutil

import numpy as np
import pytest
from pycocotools.coco import COCO

from perception.datasets.coco import (
    DatasetError,
    DecodeSegmentation,
    EncodeMask,
    LoadCocoFile,
    LoadCocoSplit,
)
from perception.datasets.generate import GenerateDataset
from scrapsort.cli import main
from scrapsort.scenario import LoadScenario

TINY = "{dataset: {pieces_per_image: [2, 3], test_fraction: 0.34, settle_time: 0.6}}"


def _TinyScenario():
    return LoadScenario(name_or_file="cu-cual", overrides=TINY)


class _InterruptedError(Exception):
    pass


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny") / "cu-cual"
    GenerateDataset(_TinyScenario(), scenario_name="cu-cual", images=3, seed=5, out=out)
    return out


def test_coco_files_load_in_pycocotools_and_masks_are_exact(tiny_dataset):
    manifest = json.loads((tiny_dataset / "dataset.json").read_text())
    assert manifest["complete"] and manifest["splits"] == {"train": 2, "test": 1}
    total = 0
    for split in ("train", "test"):
        coco = COCO(str(tiny_dataset / f"{split}.json"))
        assert {c["name"] for c in coco.loadCats(coco.getCatIds())} == {"Cu", "CuAl"}
        for image_id in coco.getImgIds():
            info = coco.loadImgs(image_id)[0]
            assert (info["height"], info["width"]) == (480, 640)
            for annotation in coco.loadAnns(coco.getAnnIds(imgIds=image_id)):
                mask = coco.annToMask(annotation).astype(bool)
                ours = DecodeSegmentation(annotation["segmentation"], 480, 640)
                np.testing.assert_array_equal(mask, ours)
                assert mask.sum() == annotation["area"] > 0
                x, y, w, h = annotation["bbox"]
                rows, columns = np.nonzero(mask)
                assert (x, y, w, h) == (columns.min(), rows.min(), np.ptp(columns) + 1,
                                        np.ptp(rows) + 1)
                total += 1
    assert total >= 3


def test_masks_round_trip_exactly_through_rle():
    rng = np.random.default_rng(0)
    for _ in range(5):
        mask = rng.uniform(size=(37, 53)) < 0.3
        encoded = json.loads(json.dumps(EncodeMask(mask)))
        np.testing.assert_array_equal(DecodeSegmentation(encoded, 37, 53), mask)


def test_masks_are_the_label_image(tiny_dataset):
    # Every annotated mask is one piece's pixels: masks of an image never overlap.
    split = LoadCocoSplit(tiny_dataset, "train")
    for image in split.images:
        stacked = np.sum([instance.mask for instance in image.instances], axis=0)
        assert stacked.max() == 1


def test_interrupted_and_resumed_run_equals_an_uninterrupted_one(tiny_dataset, tmp_path):
    out = tmp_path / "resumed"

    def InterruptAfterFirst(index):
        if index == 0:
            raise _InterruptedError

    with pytest.raises(_InterruptedError):
        GenerateDataset(_TinyScenario(), scenario_name="cu-cual", images=3, seed=5, out=out,
                        on_image_done=InterruptAfterFirst)
    assert not json.loads((out / "dataset.json").read_text())["complete"]
    assert not (out / "train.json").exists()
    with pytest.raises(DatasetError, match="incomplete"):
        LoadCocoSplit(out, "train")
    summary = GenerateDataset(_TinyScenario(), scenario_name="cu-cual", images=3, seed=5,
                              out=out)
    assert summary.images_generated_now == 2
    for relative in ["train.json", "test.json", "dataset.json"] + [
            f"{folder}/{index:06d}.{ext}" for index in range(3)
            for folder, ext in (("images", "png"), ("depth", "png"), ("records", "json"))]:
        assert (out / relative).read_bytes() == (tiny_dataset / relative).read_bytes(), relative
    assert not list(out.glob(".work-*"))


def test_corrupt_image_is_named(tiny_dataset, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(tiny_dataset, copy)
    (copy / "images" / "000000.png").write_bytes(b"not a png")
    split = LoadCocoSplit(copy, "train")
    with pytest.raises(DatasetError, match="000000.png: not a readable image"):
        split.images[0].LoadRgb()
    (copy / "images" / "000001.png").unlink()
    with pytest.raises(DatasetError, match="000001.png: image file is missing"):
        split.images[1].LoadRgb()


def test_bad_coco_records_are_named(tiny_dataset, tmp_path):
    data = json.loads((tiny_dataset / "train.json").read_text())
    shutil.copytree(tiny_dataset / "images", tmp_path / "images")
    unknown = json.loads(json.dumps(data))
    unknown["categories"][0]["name"] = "plutonium"
    (tmp_path / "unknown.json").write_text(json.dumps(unknown))
    with pytest.raises(DatasetError, match="'plutonium' is not a known class"):
        LoadCocoFile(tmp_path / "unknown.json", known_classes=("Cu", "CuAl"))
    resized = json.loads(json.dumps(data))
    resized["images"][0]["width"] = 320
    (tmp_path / "resized.json").write_text(json.dumps(resized))
    with pytest.raises(DatasetError, match="annotation .* mask size"):
        LoadCocoFile(tmp_path / "resized.json")
    orphan = json.loads(json.dumps(data))
    orphan["annotations"][0]["image_id"] = 999
    (tmp_path / "orphan.json").write_text(json.dumps(orphan))
    with pytest.raises(DatasetError, match="unknown image 999"):
        LoadCocoFile(tmp_path / "orphan.json")
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(DatasetError, match="broken.json: corrupt JSON"):
        LoadCocoFile(tmp_path / "broken.json")


def test_cli_refuses_foreign_folders_and_other_arguments(tiny_dataset, tmp_path, capsys):
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    assert main(["dataset", "--scenario", "cu-cual", "--images", "2", "--out",
                 str(foreign)]) == 2
    assert "not a scrapsort dataset" in capsys.readouterr().err
    assert (foreign / "notes.txt").read_text() == "keep me"
    assert main(["dataset", "--scenario", "cu-cual", "--images", "7", "--seed", "5", "--out",
                 str(tiny_dataset), "--set", TINY]) == 2
    assert "made with other arguments" in capsys.readouterr().err
    assert main(["evaluate", "--model", "color", "--dataset", str(tmp_path / "none")]) == 2
    assert "no dataset manifest" in capsys.readouterr().err
    assert main(["evaluate", "--model", "deep-magic", "--dataset", str(tiny_dataset)]) == 2
    assert "unknown model 'deep-magic'" in capsys.readouterr().err


def test_a_dataset_stays_valid_when_only_episode_settings_change(tiny_dataset, capsys):
    """The arm and gripper are not in the images: a new grip force (as c86f3ea's default)
    or motion setting resumes the finished dataset; a camera change is another dataset."""
    common = ["dataset", "--scenario", "cu-cual", "--images", "3", "--seed", "5", "--out",
              str(tiny_dataset)]
    episode_only = ("{dataset: {pieces_per_image: [2, 3], test_fraction: 0.34, settle_time: "
                    "0.6}, gripper: {grip_force: 40.0}, motion: {clear_attempts: 0}, "
                    "max_piece_angular_speed: 0.0}")
    assert main(common + ["--set", episode_only]) == 0
    capsys.readouterr()
    camera = ("{dataset: {pieces_per_image: [2, 3], test_fraction: 0.34, settle_time: 0.6}, "
              "camera: {fov_y_degrees: 40.0}}")
    assert main(common + ["--set", camera]) == 2
    assert "made with other arguments" in capsys.readouterr().err
