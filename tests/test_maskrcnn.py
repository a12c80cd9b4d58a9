"""Mask R-CNN: a tiny model overfits a few generated images, resumes exactly, plugs into the
diagram as a LeafSystem, and refuses corrupt or mismatched checkpoints."""

import dataclasses
import json
import shutil

import numpy as np
import pytest
import torch
import torchvision
import yaml
from torchvision.ops import masks_to_boxes

from perception.datasets.coco import (
    DatasetError,
    HoldOutValidation,
    LoadCocoSplit,
    MergeSplits,
    ValidationCount,
)
from perception.datasets.generate import GenerateDataset
from perception.detections import BoundingBox, Detection
from perception.evaluation.matching import MatchImage
from perception.maskrcnn.checkpoint import (
    CheckpointError,
    LoadCheckpoint,
    ReadCheckpoint,
    SaveCheckpoint,
)
from perception.maskrcnn.config import CONFIGS, WORKSPACE_CROP
from perception.maskrcnn.model import (
    BuildMaskRcnn,
    Mapping,
    MasksToInput,
    PasteMasksInFrame,
    ToInput,
    TrayWhiteBalanceGains,
)
from perception.maskrcnn.predictor import (
    MaskRcnnPredictor,
    ShippedCheckpoint,
    SuppressOverlaps,
)
from perception.maskrcnn.train import TrainMaskRcnn
from scrapsort.cli import main
from scrapsort.scenario import LoadScenario

# Three images of two or three pieces apart; one is the test split.
SPARSE = ("{dataset: {pieces_per_image: [2, 3], test_fraction: 0.34, settle_time: 0.6, "
          "spreads: {sparse: 1.0}}}")
EPOCHS = 60


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("maskrcnn") / "cu-cual"
    scenario = LoadScenario(name_or_file="cu-cual", overrides=SPARSE)
    GenerateDataset(scenario, scenario_name="cu-cual", images=3, seed=11, out=out)
    return out


@pytest.fixture(scope="module")
def trained(dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    # No augmentation: the point is that the network can fit what it is shown.
    status = TrainMaskRcnn(dataset=dataset, config_name="tiny", out=out, epochs=EPOCHS,
                           threads=2, augment=False, progress=lambda _: None)
    return out, status


def test_tiny_model_overfits_and_finds_a_known_piece(dataset, trained):
    out, status = trained
    assert status["status"] == "done" and status["epochs_done"] == EPOCHS
    rows = [line.split(",") for line in (out / "curve.csv").read_text().splitlines()]
    header, rows = rows[0], rows[1:]
    losses = [float(row[header.index("loss")]) for row in rows]
    assert len(losses) == EPOCHS and losses[-1] < 0.5 * losses[0]
    assert (out / "curve.png").stat().st_size > 0

    predictor = MaskRcnnPredictor.Load(out / "last.pt", expected_classes=("Cu", "CuAl"))
    train = LoadCocoSplit(dataset, "train")
    # The best epoch is chosen on the training split's last image, held out; the test split
    # stays unseen.
    train_ids = sorted(labeled.image_id for labeled in train.images)
    test_ids = {labeled.image_id for labeled in LoadCocoSplit(dataset, "test").images}
    assert status["arguments"]["validation_image_ids"] == train_ids[-1:]
    assert not test_ids & set(status["arguments"]["validation_image_ids"])
    found = 0
    for labeled in train.images:
        detections = predictor.Predict(labeled.LoadRgb(), labeled.LoadDepth())
        for instance in labeled.instances:
            ious = [((d.mask & instance.mask).sum() / (d.mask | instance.mask).sum(),
                     d.piece_class) for d in detections]
            best = max(ious, default=(0.0, None))
            found += int(best[0] >= 0.5 and best[1] == instance.piece_class)
    assert found >= 2, f"{found} training pieces found with the right class"


def test_validation_is_held_out_of_the_training_split(dataset):
    train = LoadCocoSplit(dataset, "train")
    fit, validation = HoldOutValidation(train)
    assert [i.image_id for i in fit.images + validation.images] == sorted(
        i.image_id for i in train.images)
    assert len(validation.images) == ValidationCount(len(train.images)) == 1
    # Its COCO dict (what the mask mAP is scored against) holds its own image only.
    ids = {i.image_id for i in validation.images}
    assert {r["id"] for r in validation.coco["images"]} == ids
    assert {a["image_id"] for a in validation.coco["annotations"]} == ids
    assert len(validation.coco["annotations"]) == len(validation.images[0].instances)
    assert ValidationCount(100) == 20
    one = dataclasses.replace(train, images=train.images[:1])
    with pytest.raises(DatasetError, match="at least 2"):
        HoldOutValidation(one)


def test_a_resumed_run_equals_an_uninterrupted_one(dataset, tmp_path):
    class StopError(Exception):
        pass

    def StopAfterFirstEpoch(message):
        if message.startswith("epoch 1/"):
            raise StopError

    with pytest.raises(StopError):
        TrainMaskRcnn(dataset=dataset, config_name="tiny", out=tmp_path / "a", epochs=2,
                      threads=2, progress=StopAfterFirstEpoch)
    resumed = TrainMaskRcnn(dataset=dataset, config_name="tiny", out=tmp_path / "a", epochs=2,
                            threads=2, progress=lambda _: None)
    straight = TrainMaskRcnn(dataset=dataset, config_name="tiny", out=tmp_path / "b", epochs=2,
                             threads=2, progress=lambda _: None)
    assert resumed["epochs_done"] == straight["epochs_done"] == 2
    model_a, *_ = LoadCheckpoint(tmp_path / "a" / "last.pt")
    model_b, *_ = LoadCheckpoint(tmp_path / "b" / "last.pt")
    for (name, a), b in zip(model_a.state_dict().items(), model_b.state_dict().values(),
                            strict=True):
        assert torch.allclose(a, b, atol=1e-5), name
    # Other arguments in the same folder are refused.
    assert main(["train-maskrcnn", "--dataset", str(dataset), "--config", "tiny",
                 "--out", str(tmp_path / "a"), "--epochs", "3"]) == 2


def _FirstEpochLoss(run) -> float:
    rows = [line.split(",") for line in (run / "curve.csv").read_text().splitlines()]
    return float(rows[1][rows[0].index("loss")])


def test_a_fine_tune_starts_from_the_given_checkpoint(dataset, trained, tmp_path):
    out, _ = trained
    tuned = TrainMaskRcnn(dataset=dataset, config_name="tiny", out=tmp_path / "tuned",
                          epochs=1, threads=2, augment=False, init=out / "last.pt",
                          progress=lambda _: None)
    assert tuned["epochs_done"] == 1 and tuned["arguments"]["init"]["sha256"]
    # The same seed and batches from untrained weights: the trained run's own first epoch.
    assert _FirstEpochLoss(tmp_path / "tuned") < 0.5 * _FirstEpochLoss(out)
    # A checkpoint of another config, or another starting point for the same run folder,
    # is refused with one line and nothing written.
    assert main(["train-maskrcnn", "--dataset", str(dataset), "--config", "default",
                 "--out", str(tmp_path / "other"), "--epochs", "1",
                 "--init", str(out / "last.pt")]) == 2
    assert not (tmp_path / "other").exists()
    assert main(["train-maskrcnn", "--dataset", str(dataset), "--config", "tiny",
                 "--out", str(tmp_path / "tuned"), "--epochs", "1",
                 "--init", str(tmp_path / "tuned" / "last.pt")]) == 2


def test_a_run_trains_on_several_datasets_with_the_same_classes(dataset, tmp_path, capsys):
    other = tmp_path / "other"
    shutil.copytree(dataset, other)
    splits = [HoldOutValidation(LoadCocoSplit(folder, "train"))[0]
              for folder in (dataset, other)]
    merged = MergeSplits(splits)
    # Every image once, with ids COCO's mask mAP can tell apart, and its masks unchanged.
    assert len(merged.images) == sum(len(split.images) for split in splits)
    assert [i.image_id for i in merged.images] == list(range(1, len(merged.images) + 1))
    assert [r["id"] for r in merged.coco["images"]] == [i.image_id for i in merged.images]
    annotation_ids = [a["id"] for a in merged.coco["annotations"]]
    assert annotation_ids == [instance.annotation_id for labeled in merged.images
                              for instance in labeled.instances]
    assert len(set(annotation_ids)) == len(annotation_ids)
    first = splits[0].images[0]
    copied = merged.images[len(splits[0].images)]
    assert copied.path.is_relative_to(other) and not first.path.is_relative_to(other)
    assert all((a.mask == b.mask).all() for a, b in zip(first.instances, copied.instances,
                                                        strict=True))

    out = tmp_path / "run"
    assert main(["train-maskrcnn", "--dataset", str(dataset), "--dataset", str(other),
                 "--config", "tiny", "--out", str(out), "--epochs", "1", "--threads", "2"]) == 0
    status = json.loads((out / "training.json").read_text())
    assert status["status"] == "done"
    assert status["arguments"]["dataset"] == [str(dataset.resolve()), str(other.resolve())]
    held_out = sorted(i.image_id for i in LoadCocoSplit(dataset, "train").images)[-1:]
    assert status["arguments"]["validation_image_ids"] == [held_out, held_out]
    capsys.readouterr()

    # The same folder twice, or a dataset of other classes: one line, exit 2, no run folder.
    assert main(["train-maskrcnn", "--dataset", str(dataset), "--dataset", str(dataset),
                 "--config", "tiny", "--out", str(tmp_path / "twice"), "--epochs", "1"]) == 2
    assert "given twice" in capsys.readouterr().err
    renamed = tmp_path / "renamed"
    shutil.copytree(dataset, renamed)
    for split in ("train", "test"):
        path = renamed / f"{split}.json"
        coco = json.loads(path.read_text())
        for category in coco["categories"]:
            category["name"] = {"Cu": "Al", "CuAl": "brass"}[category["name"]]
        path.write_text(json.dumps(coco))
    assert main(["train-maskrcnn", "--dataset", str(dataset), "--dataset", str(renamed),
                 "--config", "tiny", "--out", str(tmp_path / "mixed"), "--epochs", "1"]) == 2
    error = capsys.readouterr().err.strip()
    assert "same classes" in error and len(error.splitlines()) == 1
    assert not (tmp_path / "twice").exists() and not (tmp_path / "mixed").exists()


def test_the_shipped_checkpoint_is_the_default_config_and_finds_pieces(dataset):
    predictor = MaskRcnnPredictor.Load(ShippedCheckpoint(), expected_classes=("Cu", "CuAl"),
                                       expected_config="default")
    # What was shipped is the config as the code defines it (input size included).
    assert predictor.config == CONFIGS["default"]
    found = pieces = 0
    for split in ("train", "test"):
        for labeled in LoadCocoSplit(dataset, split).images:
            detections = predictor.Predict(labeled.LoadRgb(), labeled.LoadDepth())
            matches = MatchImage([(i.mask, i.piece_class) for i in labeled.instances],
                                 [(d.mask, d.piece_class, d.score) for d in detections])
            found += sum(called == instance.piece_class for instance, called
                         in zip(labeled.instances, matches.predicted, strict=True))
            pieces += len(labeled.instances)
    assert pieces >= 6 and found >= 0.75 * pieces


def test_detector_leaf_system_outputs_detections_in_the_diagram(trained):
    from pydrake.systems.analysis import Simulator

    from diagrams.sorting import MakeSortingDiagram, SetSortingInitialState

    out, _ = trained
    scenario = LoadScenario(name_or_file="small", overrides=yaml.safe_dump(
        {"num_pieces": 2, "perception": {"detector": "maskrcnn",
                                         "checkpoint": str(out / "last.pt")}}))
    setup = MakeSortingDiagram(scenario, None)
    detector = setup.diagram.GetSubsystemByName("perception")
    # The network has the height channel: it gets the camera's depth image with the colour.
    assert detector.predictor.uses_depth
    depths = []
    predict = detector.predictor.Predict
    detector.predictor.Predict = lambda rgb, depth=None: depths.append(depth) or predict(
        rgb, depth)
    simulator = Simulator(setup.diagram)
    context = simulator.get_mutable_context()
    SetSortingInitialState(setup, context, scenario)
    simulator.AdvanceTo(0.2)  # Settling: nobody asks for an observation yet.
    assert detector.evaluations == 0
    detections = detector.GetOutputPort("detections").Eval(
        detector.GetMyContextFromRoot(context))
    assert detector.evaluations == 1
    assert isinstance(detections, list)
    assert depths[0].shape == (480, 640) and np.isfinite(depths[0]).mean() > 0.9
    for detection in detections:
        assert detection.mask.shape == (480, 640) and detection.piece_class in ("Cu", "CuAl")
        assert 0.0 <= detection.score <= 1.0


def test_corrupt_and_mismatched_checkpoints_are_refused(trained, dataset, tmp_path, capsys):
    out, _ = trained
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"PK\x03\x04 truncated zip, not a checkpoint")
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    config = CONFIGS["tiny"]
    wrong_config = tmp_path / "wrong_config.pt"
    SaveCheckpoint(wrong_config, BuildMaskRcnn(config, 2),
                   dataclasses.replace(config, fpn_channels=32), ["Cu", "CuAl"])
    cases = {
        tmp_path / "missing.pt": "missing",
        corrupt: "corrupt",
        foreign: "not a scrapsort Mask R-CNN checkpoint",
        wrong_config: "do not fit",
    }
    for path, message in cases.items():
        with pytest.raises(CheckpointError, match=message):
            LoadCheckpoint(path)
    with pytest.raises(CheckpointError, match="trained for classes"):
        LoadCheckpoint(out / "last.pt", expected_classes=("Al", "Cu", "brass"))
    with pytest.raises(CheckpointError, match="holds config 'tiny'"):
        LoadCheckpoint(out / "last.pt", expected_config="default")
    # From the command line: one line, exit code 2.
    code = main(["evaluate", "--model", "maskrcnn", "--dataset", str(dataset),
                 "--load-model", str(corrupt)])
    assert code == 2
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1 and "corrupt" in error


def test_half_precision_checkpoint_predicts_like_the_full_one(trained, dataset, tmp_path):
    out, _ = trained
    model, config, classes, _ = LoadCheckpoint(out / "last.pt")
    SaveCheckpoint(tmp_path / "half.pt", model, config, classes, half_precision=True)
    assert (tmp_path / "half.pt").stat().st_size < 0.6 * (out / "best.pt").stat().st_size
    full = MaskRcnnPredictor(model, config, classes)
    half = MaskRcnnPredictor.Load(tmp_path / "half.pt")
    labeled = LoadCocoSplit(dataset, "train").images[0]
    rgb, depth = labeled.LoadRgb(), labeled.LoadDepth()
    a, b = full.Predict(rgb, depth), half.Predict(rgb, depth)
    assert [d.piece_class for d in a] == [d.piece_class for d in b]
    for x, y in zip(a, b, strict=True):
        assert (x.mask ^ y.mask).sum() <= 0.05 * max(1, x.mask.sum())
    assert json.loads((out / "training.json").read_text())["classes"] == ["Cu", "CuAl"]
    assert np.isfinite([d.score for d in a]).all()


def _FloorColour(rgb: np.ndarray, instances) -> np.ndarray:
    """The mean colour of the pixels that no piece covers in the middle of the crop, which is
    tray floor whatever the camera's jitter."""
    u0, v0, u1, v1 = WORKSPACE_CROP
    free = np.ones(rgb.shape[:2], bool)
    for instance in instances:
        free &= ~instance.mask
    du, dv = (u1 - u0) // 4, (v1 - v0) // 4
    middle = (slice(v0 + dv, v1 - dv), slice(u0 + du, u1 - du))
    return rgb[middle][free[middle]].astype(float).mean(axis=0)


def test_white_balance_takes_the_light_out_of_the_tray_floor(dataset, tmp_path):
    u0, v0, u1, v1 = WORKSPACE_CROP
    # Under the training light the gains are near 1.
    labeled = LoadCocoSplit(dataset, "train").images[0]
    rgb = labeled.LoadRgb()[..., :3]
    gains = TrayWhiteBalanceGains(rgb[v0:v1, u0:u1])
    assert np.all(np.abs(gains - 1.0) < 0.2)
    balanced_floor = _FloorColour(rgb, labeled.instances) * gains
    # The same frame under a warm, dim light (each channel scaled) gives the same input.
    cast = np.clip(rgb * np.array([0.8, 0.6, 0.4]), 0, 255).astype(np.uint8)
    mapping = Mapping(CONFIGS["tiny"], *rgb.shape[:2])
    neutral, balanced = ToInput(rgb, mapping, True), ToInput(cast, mapping, True)
    assert (balanced - neutral).abs().mean() < 0.01
    assert (ToInput(cast, mapping) - ToInput(rgb, mapping)).abs().mean() > 0.03
    # A frame rendered under the shifted batch's light (3000-4500 K, dimmer), other pieces:
    # its floor differs from the first frame's, and white-balanced the two agree.
    out = tmp_path / "shifted"
    scenario = LoadScenario(name_or_file="cu-cual-new-batch", overrides=SPARSE)
    GenerateDataset(scenario, scenario_name="cu-cual-new-batch", images=1, seed=4, out=out)
    (shifted,) = LoadCocoSplit(out, "train").images
    rgb = shifted.LoadRgb()[..., :3]
    floor = _FloorColour(rgb, shifted.instances)
    assert not np.allclose(floor, balanced_floor, rtol=0.15)
    assert np.allclose(floor * TrayWhiteBalanceGains(rgb[v0:v1, u0:u1]), balanced_floor,
                       rtol=0.05)


def test_a_checkpoint_saved_before_white_balance_loads_without_it(trained, tmp_path):
    out, _ = trained
    payload = ReadCheckpoint(out / "last.pt")
    assert payload["config"]["white_balance"] is True
    del payload["config"]["white_balance"]
    torch.save(payload, tmp_path / "before.pt")
    _, config, _, _ = LoadCheckpoint(tmp_path / "before.pt")
    assert config.white_balance is False
    payload["config"]["unknown_field"] = 1
    torch.save(payload, tmp_path / "unknown.pt")
    with pytest.raises(CheckpointError, match="bad configuration"):
        LoadCheckpoint(tmp_path / "unknown.pt")


def test_overlapping_detections_become_disjoint_masks():
    def Square(u, v, side, piece_class, score):
        mask = np.zeros((40, 40), bool)
        mask[v:v + side, u:u + side] = True
        return Detection(mask=mask, piece_class=piece_class, score=score, box=BoundingBox(mask))

    best = Square(0, 0, 10, "Cu", 0.9)
    second_look = Square(1, 0, 10, "CuAl", 0.8)  # 90% on the best one's pixels: dropped.
    neighbour = Square(8, 0, 10, "CuAl", 0.7)  # 20% on them: kept, without those pixels.
    apart = Square(25, 25, 5, "Cu", 0.6)
    kept = SuppressOverlaps([apart, neighbour, second_look, best], max_overlap=0.5)
    assert [d.score for d in kept] == [0.9, 0.7, 0.6]
    assert kept[0].mask.sum() == 100 and kept[2].mask.sum() == 25
    assert kept[1].mask.sum() == 80 and kept[1].box == (10, 0, 17, 9)
    assert not (kept[0].mask & kept[1].mask).any()


def test_mask_targets_paste_back_onto_their_pieces_in_the_frame():
    """Piece masks, cut to their boxes' M x M cells as training cuts mask targets, pasted back
    into the camera frame land on their pieces: no shift beyond what the cutting loses (the
    targets start half an input pixel inside the box), the same pixels but a rim. Pasting
    into the network input and scaling that up, as torchvision's forward would, shifts
    them by two thirds of a frame pixel up and left, and IoU 0.86."""
    mapping = Mapping(CONFIGS["default"], 480, 640)
    rng = np.random.default_rng(0)
    v, u = np.mgrid[:480, :640]
    ious, row_shifts, column_shifts = [], [], []
    for _ in range(40):  # Tube tops: ellipses 16-50 x 10-24 pixels, any direction.
        (cu, cv), (a, b) = rng.uniform((200, 100), (400, 300)), rng.uniform((8, 5), (25, 12))
        c, s = np.cos(angle := rng.uniform(0.0, np.pi)), np.sin(angle)
        along, across = (u - cu) * c + (v - cv) * s, (v - cv) * c - (u - cu) * s
        frame = (along / a) ** 2 + (across / b) ** 2 <= 1.0
        target = MasksToInput(frame[None], mapping).float()
        box = masks_to_boxes(target)
        box[:, 2:] += 1.0  # As training does (train.LoadSamples).
        cells = torchvision.ops.roi_align(target[:, None], [box], (28, 28), 1.0)
        ((pasted, pasted_box),) = PasteMasksInFrame(cells, box, mapping, 480, 640, 0.5)
        assert pasted_box == BoundingBox(pasted)
        ious.append((pasted & frame).sum() / (pasted | frame).sum())
        (rows, columns), (true_rows, true_columns) = np.nonzero(pasted), np.nonzero(frame)
        row_shifts.append(rows.mean() - true_rows.mean())
        column_shifts.append(columns.mean() - true_columns.mean())
    assert np.mean(ious) > 0.9 and min(ious) > 0.7
    assert abs(np.mean(row_shifts)) < 0.3 and abs(np.mean(column_shifts)) < 0.3
