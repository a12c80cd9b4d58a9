"""The close look: a small CNN that classifies each Mask R-CNN detection again from the frame."""

import dataclasses

import numpy as np
import pytest
import torch

from perception.datasets.coco import DatasetError, LoadCocoSplit
from perception.datasets.generate import GenerateDataset
from perception.detections import BoundingBox, Detection
from perception.maskrcnn.close_look import (
    CloseLook,
    CloseLookNet,
    CloseLookPath,
    CloseLookPredictor,
    FitCloseLook,
    FrameLayers,
    LiftedLook,
    LoadCloseLook,
    PiecePatch,
    PiecePatches,
    SaveCloseLook,
    TrainCloseLook,
    WrongCalls,
)
from perception.maskrcnn.config import CLOSE_LOOK_CONFIGS, TRAY_REFERENCE_RGB
from perception.maskrcnn.predictor import MaskRcnnPredictor, ShippedCheckpoint
from scrapsort.cli import main
from scrapsort.errors import UserInputError
from scrapsort.run_folders import FileDigest
from scrapsort.scenario import LoadScenario

TINY = CLOSE_LOOK_CONFIGS["tiny"]
COPPER, ALUMINIUM = (190, 105, 55), (175, 175, 180)


def _DrawnPieces(count: int, seed: int) -> PiecePatches:
    """Patches of drawn pieces: a copper bar at a random place and length, half of them
    (class 1, CuAl) with a 3 x 3 px aluminium spot somewhere on the bar."""
    rng = np.random.default_rng(seed)
    patches, labels = [], []
    for index in range(count):
        rgb = np.zeros((48, 48, 3), np.uint8)
        rgb[:] = np.round(TRAY_REFERENCE_RGB).astype(np.uint8)
        mask = np.zeros((48, 48), bool)
        left, top, length = rng.integers(4, 12), rng.integers(10, 30), rng.integers(20, 32)
        mask[top:top + 6, left:left + length] = True
        rgb[mask] = COPPER
        label = index % 2
        if label:
            u = left + rng.integers(0, length - 3)
            rgb[top + rng.integers(0, 3):][:3, u:u + 3] = ALUMINIUM
        layers = FrameLayers(rgb=rgb, height=np.where(mask, 0.004, 0.0).astype(np.float32))
        patches.append(PiecePatch(layers, mask, BoundingBox(mask), TINY).astype(np.float16))
        labels.append(label)
    labels = np.asarray(labels, np.int64)
    return PiecePatches(patches=np.stack(patches), labels=labels,
                        network_calls=np.zeros_like(labels))


def test_a_tiny_close_look_learns_to_see_a_small_aluminium_spot():
    fit, held_out = _DrawnPieces(64, seed=0), _DrawnPieces(32, seed=1)
    torch.manual_seed(0)
    untrained = CloseLookNet(TINY, 2)
    before = WrongCalls(untrained, held_out)
    rows = []
    network = FitCloseLook(untrained, fit, held_out, TINY, epochs=TINY.epochs, seed=0,
                           epoch_done=lambda _, row: rows.append(row))
    assert len(rows) == TINY.epochs and rows[-1]["loss"] < 0.5 * rows[0]["loss"]
    after = WrongCalls(network, held_out)
    assert after <= 3 and after < before, f"{before} -> {after} of 32 held-out pieces wrong"


def test_the_patch_is_cut_around_the_box_at_frame_resolution():
    rgb = np.zeros((100, 120, 3), np.uint8)
    mask = np.zeros((100, 120), bool)
    mask[40:50, 60:70] = True
    rgb[mask] = COPPER
    patch = PiecePatch(FrameLayers(rgb=rgb, height=np.zeros((100, 120), np.float32)), mask,
                       BoundingBox(mask), TINY)
    assert patch.shape == (5, TINY.patch_size, TINY.patch_size)
    # A 10 px piece in a 32 px window of 32 px: unscaled, its box's centre at (16, 16).
    assert patch[3].sum() == pytest.approx(100, abs=2)
    rows, columns = np.nonzero(patch[3])
    weights = patch[3][rows, columns]
    assert np.average(rows, weights=weights) == pytest.approx(16, abs=0.1)
    assert np.average(columns, weights=weights) == pytest.approx(16, abs=0.1)
    # Past the frame's edge the patch reads tray floor.
    corner = np.zeros((100, 120), bool)
    corner[0:4, 0:4] = True
    edge = PiecePatch(FrameLayers(rgb=rgb, height=np.zeros((100, 120), np.float32)), corner,
                      BoundingBox(corner), TINY)
    assert np.allclose(edge[:3, 0, 0], edge[:3, 0, 1])


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("close_look") / "cu-cual"
    scenario = LoadScenario(name_or_file="cu-cual", overrides=(
        "{dataset: {pieces_per_image: [3, 4], test_fraction: 0.34, settle_time: 0.6, "
        "spreads: {sparse: 1.0}}}"))
    GenerateDataset(scenario, scenario_name="cu-cual", images=3, seed=11, out=out)
    return out


def test_training_for_the_shipped_network_writes_a_close_look_it_then_uses(
        dataset, tmp_path):
    out = tmp_path / "run"
    status = TrainCloseLook(datasets=[dataset], checkpoint=ShippedCheckpoint(),
                            config_name="tiny", out=out, epochs=3, threads=2,
                            progress=lambda _: None)
    assert status["status"] == "done" and status["epochs_done"] == 3
    assert status["fit_pieces"] >= 3 and status["validation_pieces"] >= 1
    assert len((out / "curve.csv").read_text().splitlines()) == 4
    close_look = LoadCloseLook(out / "best.pt", ShippedCheckpoint())
    assert close_look.classes == ["Cu", "CuAl"] and close_look.config == TINY

    network = MaskRcnnPredictor.Load(ShippedCheckpoint())
    looked = CloseLookPredictor(network, close_look)
    labeled = LoadCocoSplit(dataset, "test").images[0]
    rgb, depth = labeled.LoadRgb(), labeled.LoadDepth()
    plain, seen = network.Predict(rgb, depth), looked.Predict(rgb, depth)
    assert len(seen) == len(plain) > 0
    for a, b in zip(plain, seen, strict=True):  # Only the class is the close look's.
        assert np.array_equal(a.mask, b.mask) and a.score == b.score and a.box == b.box
        assert b.piece_class in ("Cu", "CuAl")


def test_corrupt_and_mismatched_close_looks_are_refused(tmp_path, capsys):
    with pytest.raises(DatasetError, match="file is missing"):
        LoadCloseLook(tmp_path / "none.pt", ShippedCheckpoint())
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(DatasetError, match="corrupt or unreadable close look"):
        LoadCloseLook(tmp_path / "bad.pt", ShippedCheckpoint())
    other = tmp_path / "other.pt"
    other.write_bytes(b"another network")
    network = CloseLookNet(TINY, 2)
    SaveCloseLook(tmp_path / "look.pt", network, TINY, ["Cu", "CuAl"],
                  FileDigest(other, "checkpoint"))
    with pytest.raises(DatasetError, match="trained for another checkpoint"):
        LoadCloseLook(tmp_path / "look.pt", ShippedCheckpoint())
    payload = torch.load(tmp_path / "look.pt", weights_only=True)
    payload["state_dict"].pop(next(iter(payload["state_dict"])))
    torch.save(payload, tmp_path / "short.pt")
    with pytest.raises(DatasetError, match="corrupt close look"):
        LoadCloseLook(tmp_path / "short.pt", other)
    brass = CloseLook(network=network, config=TINY, classes=["Cu", "brass"],
                      checkpoint_sha256="")
    with pytest.raises(DatasetError, match="knows classes"):
        CloseLookPredictor(MaskRcnnPredictor.Load(ShippedCheckpoint()), brass)
    assert main(["evaluate", "--model", "color", "--dataset", str(tmp_path),
                 "--close-look", "shipped"]) == 2
    assert "for maskrcnn" in capsys.readouterr().err
    assert main(["train-close-look", "--dataset", str(tmp_path / "none"),
                 "--out", str(tmp_path / "run")]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_the_shipped_close_look_fits_the_shipped_network_and_is_opt_in():
    close_look = LoadCloseLook(CloseLookPath("shipped"), ShippedCheckpoint())
    assert close_look.classes == ["Cu", "CuAl"]
    assert LoadScenario(name_or_file="default").perception.close_look == ""
    # The ground-truth detector, exact, ignores it; a named file must exist.
    LoadScenario(name_or_file="default", overrides=(
        "{perception: {detector: ground_truth, close_look: shipped}}"))
    with pytest.raises(UserInputError, match="is not a file"):
        LoadScenario(name_or_file="default",
                     overrides="{perception: {close_look: /no/such/look.pt}}")
    with pytest.raises(UserInputError, match="lifted_look: /no/such/look.pt is not a file"):
        LoadScenario(name_or_file="default",
                     overrides="{episode: {bin_check: {lifted_look: /no/such/look.pt}}}")


def test_the_close_look_turns_a_call_the_network_got_wrong():
    """A stand-in network calls both drawn pieces Cu; a close look that answers CuAl for a
    patch with a grey spot turns that one only."""

    class _Spotter(torch.nn.Module):  # Logit CuAl: the patch's brightest-blue pixel.
        head = torch.nn.Linear(1, 2)

        def forward(self, patches):
            blue = patches[:, 2].amax((1, 2))
            return torch.stack([torch.zeros_like(blue), blue - 0.5], 1)

    frame = np.zeros((60, 120, 3), np.uint8)
    masks = []
    for left in (10, 70):
        mask = np.zeros((60, 120), bool)
        mask[20:30, left:left + 30] = True
        frame[mask] = COPPER
        masks.append(mask)
    frame[22:25, 80:83] = ALUMINIUM

    @dataclasses.dataclass
    class _Config:
        white_balance: bool = False
        crop_box: None = None
        input_size: int = 120

    class _Network:
        classes, uses_depth, name, config = ["Cu", "CuAl"], False, "stand-in", _Config()

        def Predict(self, rgb, depth=None):
            return [Detection(mask=m, piece_class="Cu", score=0.9, box=BoundingBox(m))
                    for m in masks]

    close_look = CloseLook(network=_Spotter(), config=TINY, classes=["Cu", "CuAl"],
                           checkpoint_sha256="")
    looked = CloseLookPredictor(_Network(), close_look)
    assert [d.piece_class for d in looked.Predict(frame)] == ["Cu", "CuAl"]
    # The bin check's lifted look classifies silhouettes the same way, in the order given.
    lifted = LiftedLook(_Network(), close_look)
    assert lifted(frame, np.ones((60, 120), np.float32), masks[::-1]) == ["CuAl", "Cu"]
    assert lifted(frame, np.ones((60, 120), np.float32), []) == []
