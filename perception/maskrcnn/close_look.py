"""The close look: each detected piece classified again from its own pixels at camera resolution.

Mask R-CNN's class head sees a piece through the 256-pixel network input (about 1.9 mm per
pixel) and a 7 x 7 RoIAlign of its features; a CuAl piece whose aluminium shows as a few grey
pixels is then easily called Cu. The close look cuts a patch around each detection out of the
camera frame itself (about 1.1 mm per pixel), after the network's tray white balance: colour,
the detection's mask, and the height above the tray floor from the depth image. A small CNN
classifies the patch, and its class replaces the network's; the mask, box and score stay
the network's.

It is trained (``TrainCloseLook``) on the detections that the network it serves makes on
labelled images, matched to their pieces, so that it learns the masks it will be given; a
close look is therefore tied to that network's checkpoint (its SHA-256), as the aluminium
check is. The epoch is chosen on the held-out images that `train-maskrcnn` holds out too.
"""

import dataclasses
import math
import os
import pathlib
import sys
import time
from collections.abc import Callable, Sequence

import cv2
import numpy as np
import torch
from torch import nn

from perception.datasets.coco import (
    CocoSplit,
    DatasetError,
    MergeSplits,
    WriteJsonAtomically,
)
from perception.detections import BoundingBox, Detection
from perception.evaluation.matching import MaskIou
from perception.maskrcnn.config import (
    CLOSE_LOOK_CONFIGS,
    CLOSE_LOOK_MATCH_IOU,
    CLOSE_LOOK_RGB_MEAN,
    CLOSE_LOOK_RGB_STD,
    HEIGHT_CHANNEL_RANGE,
    HEIGHT_CHANNEL_SCALE,
    TRAY_REFERENCE_RGB,
    CloseLookConfig,
)
from perception.maskrcnn.model import FloorHeight, Mapping, TrayWhiteBalanceGains
from perception.maskrcnn.predictor import MaskRcnnPredictor
from perception.maskrcnn.train import TrainingSplits
from perception.predictor import DepthInput
from scrapsort.atomic_files import LoadTorchPayload, SaveTorchAtomically, WriteCsvAtomically
from scrapsort.errors import UserInputError
from scrapsort.run_folders import FileDigest, OpenRunFolder

CLOSE_LOOK_FORMAT = "scrapsort-close-look"
CLOSE_LOOK_VERSION = 1
# Patch channels: balanced RGB, the detection's mask, height above the floor.
PATCH_CHANNELS = 5
# The close look trained for the shipped Mask R-CNN (README, Mask R-CNN, the close look).
SHIPPED_CLOSE_LOOK = pathlib.Path(__file__).parent / "weights" / "close_look.pt"
TRAINING_FILE = "training.json"
CURVE_FIELDS = ("epoch", "loss", "validation_wrong", "validation_pieces", "wall_seconds")


def CloseLookPath(name: str) -> pathlib.Path:
    """A close look named in a scenario or on a command line: a file, or ``shipped``."""
    return SHIPPED_CLOSE_LOOK if name == "shipped" else pathlib.Path(name)


@dataclasses.dataclass(frozen=True)
class FrameLayers:
    """What patches are cut from: the frame white-balanced as the network's input, and each
    pixel's height above the tray floor (0 outside the network's crop or without depth)."""

    rgb: np.ndarray  # (H, W, 3) uint8.
    height: np.ndarray  # (H, W) float32, m.


def MakeFrameLayers(predictor: MaskRcnnPredictor, rgb: np.ndarray,
                    depth: np.ndarray | None) -> FrameLayers:
    rgb = np.ascontiguousarray(rgb[..., :3])
    mapping = Mapping(predictor.config, *rgb.shape[:2])
    if predictor.config.white_balance:
        gains = TrayWhiteBalanceGains(rgb[mapping.window])
        rgb = np.clip(rgb * gains, 0, 255).astype(np.uint8)
    height = np.zeros(rgb.shape[:2], np.float32)
    if depth is not None:
        height[mapping.window] = FloorHeight(depth[mapping.window])
    return FrameLayers(rgb=rgb, height=height)


def PiecePatch(layers: FrameLayers, mask: np.ndarray, box: tuple[int, int, int, int],
               config: CloseLookConfig) -> np.ndarray:
    """(PATCH_CHANNELS, P, P) float32 network input of one piece: the square of the frame
    around ``box`` (``config.margin`` times its longer side, at least ``config.min_side``)
    scaled to ``config.patch_size``, the box's centre at patch pixel (P / 2, P / 2) (half a
    pixel past the middle, both in training and use); outside the frame it reads tray floor
    and height 0."""
    u0, v0, u1, v1 = box
    side = max(config.min_side, config.margin * max(u1 - u0 + 1, v1 - v0 + 1))
    size, scale = config.patch_size, config.patch_size / side
    centre_u, centre_v = (u0 + u1) / 2.0, (v0 + v1) / 2.0
    warp = np.array([[scale, 0.0, size / 2.0 - centre_u * scale],
                     [0.0, scale, size / 2.0 - centre_v * scale]])
    rgb = cv2.warpAffine(layers.rgb, warp, (size, size),
                         flags=cv2.INTER_AREA if scale < 1.0 else cv2.INTER_LINEAR,
                         borderValue=tuple(round(c) for c in TRAY_REFERENCE_RGB))
    piece = cv2.warpAffine(mask.astype(np.float32), warp, (size, size), flags=cv2.INTER_LINEAR)
    height = cv2.warpAffine(layers.height, warp, (size, size), flags=cv2.INTER_LINEAR)
    colour = (rgb.astype(np.float32) / 255.0 - CLOSE_LOOK_RGB_MEAN) / CLOSE_LOOK_RGB_STD
    height = np.clip(height, *HEIGHT_CHANNEL_RANGE) / HEIGHT_CHANNEL_SCALE
    return np.concatenate([colour.transpose(2, 0, 1), piece[None], height[None]])


class CloseLookNet(nn.Module):
    """Convolutions (batch norm, ReLU) of ``config.layers``, then a linear layer on the last
    feature map's channel means and maxima: one logit a class."""

    def __init__(self, config: CloseLookConfig, num_classes: int):
        super().__init__()
        layers, channels = [], PATCH_CHANNELS
        for width, stride in config.layers:
            layers += [nn.Conv2d(channels, width, 3, stride, 1, bias=False),
                       nn.BatchNorm2d(width), nn.ReLU(inplace=True)]
            channels = width
        self.features = nn.Sequential(*layers)
        self.head = nn.Linear(2 * channels, num_classes)

    def forward(self, patches: torch.Tensor) -> torch.Tensor:
        features = self.features(patches)
        return self.head(torch.cat([features.mean((2, 3)), features.amax((2, 3))], 1))


@torch.inference_mode()
def ClassProbabilities(network: CloseLookNet, patches: np.ndarray) -> np.ndarray:
    """(N, classes) softmax of ``network`` (eval mode) on (N, C, P, P) patches. (The mean
    over each patch's eight right-angle turns and flips made as many wrong calls on the
    held-out pieces as the patch alone, 11 of 947, at seven times the cost: README, the
    close look.)"""
    if not len(patches):
        return np.zeros((0, network.head.out_features), np.float32)
    batch = torch.from_numpy(np.ascontiguousarray(patches, dtype=np.float32))
    return torch.softmax(network(batch), 1).numpy()


@dataclasses.dataclass
class CloseLook:
    """A trained close look, for the network of ``checkpoint_sha256`` (FileDigest)."""

    network: CloseLookNet
    config: CloseLookConfig
    classes: list[str]
    checkpoint_sha256: str


class CloseLookPredictor:
    """A Mask R-CNN predictor whose detections' classes are the close look's."""

    def __init__(self, predictor: MaskRcnnPredictor, close_look: CloseLook):
        _CheckClasses(predictor, close_look)
        self.predictor, self.close_look = predictor, close_look
        self.classes, self.uses_depth = predictor.classes, predictor.uses_depth
        self.config = predictor.config
        self.name = f"{predictor.name}+close-look"

    def Predict(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> list[Detection]:
        detections = self.predictor.Predict(rgb, depth)
        calls = ClassifyMasks(self.predictor, self.close_look, rgb, depth,
                              [(d.mask, d.box) for d in detections])
        return [dataclasses.replace(d, piece_class=call)
                for d, call in zip(detections, calls, strict=True)]


def _CheckClasses(predictor: MaskRcnnPredictor, close_look: CloseLook) -> None:
    """DatasetError unless ``close_look`` knows the classes of ``predictor``, in its order."""
    if list(close_look.classes) != list(predictor.classes):
        raise DatasetError(f"the close look knows classes {close_look.classes}, the "
                           f"network {predictor.classes}")


def ClassifyMasks(predictor: MaskRcnnPredictor, close_look: CloseLook, rgb: np.ndarray,
                  depth: np.ndarray | None,
                  pieces: Sequence[tuple[np.ndarray, tuple[int, int, int, int]]]) -> list[str]:
    """The close look's class of each (mask, box) of ``pieces`` in the frame (rgb, depth),
    with the crop and white balance of ``predictor``, the network it was trained for."""
    if not pieces:
        return []
    layers = MakeFrameLayers(predictor, rgb, depth)
    patches = np.stack([PiecePatch(layers, mask, box, close_look.config)
                        for mask, box in pieces])
    calls = ClassProbabilities(close_look.network, patches).argmax(axis=1)
    return [predictor.classes[int(call)] for call in calls]


class LiftedLook:
    """The close look at what a grasp lifted (planning/bin_check.LiftedPieceClassifier): each
    lifted silhouette, cut from the frame before the grasp as a detection's mask would be,
    classified by ``close_look``. ``predictor`` is the network the close look was trained for:
    its crop and white balance make the patches' frame."""

    def __init__(self, predictor: MaskRcnnPredictor, close_look: CloseLook):
        _CheckClasses(predictor, close_look)
        self.predictor, self.close_look = predictor, close_look

    def __call__(self, rgb: np.ndarray, depth: np.ndarray,
                 masks: list[np.ndarray]) -> list[str]:
        return ClassifyMasks(self.predictor, self.close_look, rgb, depth,
                             [(mask, BoundingBox(mask)) for mask in masks])


@dataclasses.dataclass(frozen=True)
class PiecePatches:
    """Patches of the network's detections matched to labelled pieces, with the true class
    index of each and the network's own call."""

    patches: np.ndarray  # (N, C, P, P) float16.
    labels: np.ndarray  # (N,) int64.
    network_calls: np.ndarray  # (N,) int64.


def CollectPatches(predictor: MaskRcnnPredictor, split: CocoSplit,
                   config: CloseLookConfig) -> PiecePatches:
    """The patch of every detection whose mask matches a labelled piece's at
    ``CLOSE_LOOK_MATCH_IOU`` (the rest are not pieces, or not one piece)."""
    index = {name: i for i, name in enumerate(predictor.classes)}
    patches, labels, calls = [], [], []
    for labeled in split.images:
        rgb = labeled.LoadRgb()
        depth = DepthInput(predictor, labeled)
        layers = MakeFrameLayers(predictor, rgb, depth)
        for detection in predictor.Predict(rgb, depth):
            ious = [MaskIou(detection.mask, instance.mask) for instance in labeled.instances]
            if not ious or max(ious) < CLOSE_LOOK_MATCH_IOU:
                continue
            truth = labeled.instances[int(np.argmax(ious))].piece_class
            patches.append(PiecePatch(layers, detection.mask, detection.box, config)
                           .astype(np.float16))
            labels.append(index[truth])
            calls.append(index[detection.piece_class])
    shape = (0, PATCH_CHANNELS, config.patch_size, config.patch_size)
    return PiecePatches(patches=np.stack(patches) if patches else np.zeros(shape, np.float16),
                        labels=np.asarray(labels, np.int64),
                        network_calls=np.asarray(calls, np.int64))


def Augment(patches: torch.Tensor, rng: np.random.Generator,
            config: CloseLookConfig) -> torch.Tensor:
    """One of the eight right-angle views of the batch, shifted, its colour scaled about
    the tray floor's normalised value."""
    patches = torch.rot90(patches, int(rng.integers(4)), (2, 3))
    if rng.random() < 0.5:
        patches = patches.flip(3)
    shift = tuple(int(s) for s in rng.integers(-config.shift, config.shift + 1, 2))
    patches = torch.roll(patches, shift, (2, 3)).clone()
    gains = rng.uniform(1.0 - config.gain_jitter, 1.0 + config.gain_jitter,
                        (len(patches), 1, 1, 1)).astype(np.float32)
    zero = -CLOSE_LOOK_RGB_MEAN / CLOSE_LOOK_RGB_STD  # Colour 0 after normalisation.
    patches[:, :3] = (patches[:, :3] - zero) * torch.from_numpy(gains) + zero
    return patches


def WrongCalls(network: CloseLookNet, data: PiecePatches) -> int:
    """How many of ``data``'s pieces ``network`` calls another class than theirs."""
    network.eval()
    calls = ClassProbabilities(network, data.patches).argmax(axis=1)
    return int((calls != data.labels).sum())


def FitCloseLook(network: CloseLookNet, fit: PiecePatches, validation: PiecePatches,
                 config: CloseLookConfig, *, epochs: int, seed: int,
                 epoch_done: Callable[[CloseLookNet, dict], None] | None = None) -> CloseLookNet:
    """Trains ``network`` on ``fit`` (AdamW, cosine decay to zero, ``Augment``), scoring it
    on ``validation`` after each epoch; ``epoch_done(network, row)`` gets each epoch's row
    (``CURVE_FIELDS``). Returns the network in eval mode."""
    optimizer = torch.optim.AdamW(network.parameters(), lr=config.learning_rate,
                                  weight_decay=config.weight_decay)
    patches, labels = torch.from_numpy(fit.patches), torch.from_numpy(fit.labels)
    batches = max(1, len(labels) // config.batch_size)
    total, step = epochs * batches, 0
    for epoch in range(epochs):
        network.train()
        started, loss_sum = time.perf_counter(), 0.0
        rng = np.random.default_rng([seed, epoch])
        order = rng.permutation(len(labels))
        for batch in range(batches):
            indices = torch.from_numpy(order[batch * config.batch_size:
                                             (batch + 1) * config.batch_size])
            for group in optimizer.param_groups:  # Cosine decay to zero.
                group["lr"] = config.learning_rate * 0.5 * (1 + math.cos(math.pi * step / total))
            logits = network(Augment(patches[indices].float(), rng, config))
            loss = nn.functional.cross_entropy(logits, labels[indices])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            step += 1
            loss_sum += float(loss.detach())
        row = {"epoch": epoch + 1, "loss": loss_sum / batches,
               "validation_wrong": WrongCalls(network, validation),
               "validation_pieces": len(validation.labels),
               "wall_seconds": round(time.perf_counter() - started, 2)}
        if epoch_done is not None:
            epoch_done(network, row)
    return network.eval()


def SaveCloseLook(path: pathlib.Path, network: CloseLookNet, config: CloseLookConfig,
                  classes: list[str], checkpoint_sha256: str, extra: dict | None = None) -> None:
    payload = {"format": CLOSE_LOOK_FORMAT, "version": CLOSE_LOOK_VERSION,
               "config": config.name, "classes": list(classes),
               "checkpoint_sha256": checkpoint_sha256, "state_dict": network.state_dict(),
               **(extra or {})}
    SaveTorchAtomically(pathlib.Path(path), payload)


def LoadCloseLook(path: pathlib.Path, checkpoint: pathlib.Path) -> CloseLook:
    """The close look saved at ``path``; DatasetError (one line) if it is missing, corrupt,
    of an unknown config, or trained for another checkpoint than ``checkpoint``."""
    path = pathlib.Path(path)
    payload = LoadTorchPayload(path, file_format=CLOSE_LOOK_FORMAT, version=CLOSE_LOOK_VERSION,
                               what="close look", error_type=DatasetError)
    try:
        config = CLOSE_LOOK_CONFIGS[payload["config"]]
        classes = [str(name) for name in payload["classes"]]
        sha = str(payload["checkpoint_sha256"])
        network = CloseLookNet(config, len(classes))
        network.load_state_dict(payload["state_dict"], strict=True)
    except Exception as error:  # noqa: BLE001 - any failure means the file is unusable.
        raise DatasetError(f"{path}: corrupt close look ({type(error).__name__}: "
                           f"{str(error).strip().splitlines()[0] if str(error) else ''})"
                           ) from None
    if sha != FileDigest(checkpoint, "checkpoint"):
        raise DatasetError(f"{path}: trained for another checkpoint than {checkpoint}; train "
                           "one for it with `scrapsort train-close-look`")
    return CloseLook(network=network.eval(), config=config, classes=classes,
                     checkpoint_sha256=sha)


def TrainCloseLook(*, datasets: Sequence[pathlib.Path], checkpoint: pathlib.Path,
                   config_name: str, out: pathlib.Path, epochs: int | None = None,
                   seed: int = 0, threads: int | None = None,
                   progress: Callable[[str], None] | None = None) -> dict:
    """Trains a close look for the network at ``checkpoint`` on the detections it makes on
    the datasets' training images (``FitAndValidationSplits``: the held-out ones choose the
    epoch, the test split is never read). Writes ``best.pt`` (fewest wrong calls on the
    held-out pieces, the earliest such epoch), ``curve.csv`` and ``training.json`` into
    ``out``; returns the training.json contents."""
    if config_name not in CLOSE_LOOK_CONFIGS:
        raise UserInputError(f"unknown close-look config '{config_name}' (available: "
                             f"{', '.join(CLOSE_LOOK_CONFIGS)})")
    config = CLOSE_LOOK_CONFIGS[config_name]
    epochs = epochs or config.epochs
    if epochs < 1:
        raise UserInputError(f"--epochs must be at least 1, got {epochs}")
    datasets = [pathlib.Path(folder) for folder in datasets]
    _, fit_splits, validation_splits = TrainingSplits(datasets)
    predictor = MaskRcnnPredictor.Load(checkpoint)
    for folder, fit in zip(datasets, fit_splits, strict=True):
        if list(fit.classes) != predictor.classes:
            raise UserInputError(f"{folder}: classes {list(fit.classes)}, the network's "
                                 f"{predictor.classes}")
    sha = FileDigest(checkpoint, "checkpoint")
    arguments = {"dataset": [str(folder.resolve()) for folder in datasets],
                 "checkpoint_sha256": sha, "config": config_name, "epochs": epochs,
                 "seed": seed}
    out = pathlib.Path(out)
    status_path = OpenRunFolder(out, arguments, TRAINING_FILE, "close-look training run")
    torch.set_num_threads(threads or os.cpu_count() or 1)
    say = progress or (lambda message: print(message, file=sys.stderr, flush=True))
    status = {"arguments": arguments, "classes": predictor.classes, "status": "collecting"}
    WriteJsonAtomically(status_path, status)
    fit = CollectPatches(predictor, MergeSplits(fit_splits), config)
    validation = CollectPatches(predictor, MergeSplits(validation_splits), config)
    if not len(fit.labels) or not len(validation.labels):
        raise UserInputError("the network finds no labelled piece to train or validate on")
    network_wrong = int((validation.network_calls != validation.labels).sum())
    say(f"{len(fit.labels)} pieces to fit on, {len(validation.labels)} held out; the network "
        f"calls {network_wrong} of those wrong")
    status.update(status="running", fit_pieces=len(fit.labels),
                  validation_pieces=len(validation.labels),
                  network_validation_wrong=network_wrong, best_epoch=None)
    best: int | None = None
    rows: list[dict] = []

    def EpochDone(network: CloseLookNet, row: dict) -> None:
        nonlocal best
        rows.append(row)
        if best is None or row["validation_wrong"] < best:
            best = row["validation_wrong"]
            SaveCloseLook(out / "best.pt", network, config, predictor.classes, sha,
                          {"epoch": row["epoch"], "validation_wrong": best,
                           "network_validation_wrong": network_wrong})
            status["best_epoch"] = row["epoch"]
        WriteCsvAtomically(out / "curve.csv", CURVE_FIELDS, rows)
        status.update(epochs_done=row["epoch"], best_validation_wrong=best)
        WriteJsonAtomically(status_path, status)
        say(f"epoch {row['epoch']}/{epochs}: loss {row['loss']:.3f}, held-out pieces called "
            f"wrong {row['validation_wrong']} of {len(validation.labels)} (the network "
            f"{network_wrong}) ({row['wall_seconds']:.0f} s)")

    torch.manual_seed(seed)
    FitCloseLook(CloseLookNet(config, len(predictor.classes)), fit, validation, config,
                 epochs=epochs, seed=seed, epoch_done=EpochDone)
    status["status"] = "done"
    WriteJsonAtomically(status_path, status)
    return status


def WithSecondLooks(predictor: MaskRcnnPredictor, checkpoint: pathlib.Path, *,
                    close_look: str = "", aluminium_check: str = ""):
    """``predictor`` (the network of ``checkpoint``) with the close look and then the
    aluminium check of its Cu calls, each where named (a file, or ``shipped``; empty: none).
    Both are checked to belong to ``checkpoint``."""
    from perception.maskrcnn.aluminium_check import (
        AluminiumCheckedPredictor,
        AluminiumCheckPath,
        LoadAluminiumCheck,
    )

    checked = predictor
    if close_look:
        checked = CloseLookPredictor(predictor, LoadCloseLook(CloseLookPath(close_look),
                                                              checkpoint))
    if aluminium_check:
        checked = AluminiumCheckedPredictor(checked, LoadAluminiumCheck(
            AluminiumCheckPath(aluminium_check), checkpoint))
    return checked
