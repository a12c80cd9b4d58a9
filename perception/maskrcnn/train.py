"""``scrapsort train-maskrcnn``: train Mask R-CNN from scratch on a scrapsort dataset.

The run folder holds ``training.json`` (arguments and status), ``last.pt`` (weights,
optimizer and curve after the latest epoch: a killed run resumes from it), ``best.pt`` (the
epoch with the best validation score, for inference), ``curve.csv`` and ``curve.png``.
Augmentation: quarter turns and flips of the top-down view, brightness, contrast,
saturation and per-channel gain (colour cast) jitter of the colour channels, and (for a
network with the height channel) the height channel zeroed in a share of the samples.
Schedule: AdamW, linear warm-up, cosine decay to zero at the last epoch.
Validation each epoch on images held out of the training split (or on the dataset's
validation split, where it has one), never on the test split, which stays unseen until the
model is evaluated: per-class precision and recall (mask IoU >= 0.5) and COCO mask mAP.
"""

import dataclasses
import math
import os
import pathlib
import sys
import time
from collections.abc import Callable, Sequence

import numpy as np
import torch
from torchvision.ops import masks_to_boxes

from perception.datasets.coco import (
    VALIDATION_SPLIT,
    CocoSplit,
    HoldOutValidation,
    LoadCocoSplit,
    MergeSplits,
    ReadManifest,
    WriteJsonAtomically,
)
from perception.evaluation.run import Evaluate
from perception.maskrcnn.checkpoint import (
    LoadCheckpoint,
    PutWeights,
    ReadCheckpoint,
    SaveCheckpoint,
)
from perception.maskrcnn.config import CONFIGS, DEPTH_DROPOUT, MaskRcnnConfig
from perception.maskrcnn.model import BuildMaskRcnn, Mapping, MasksToInput, NetworkInput
from perception.maskrcnn.predictor import MaskRcnnPredictor
from scrapsort.atomic_files import SaveFigureAtomically, WriteCsvAtomically
from scrapsort.errors import UserInputError
from scrapsort.run_folders import InitCheckpointDigest, OpenRunFolder

TRAINING_FILE = "training.json"
CURVE_FIELDS = ("epoch", "iterations", "learning_rate", "loss", "loss_classifier",
                "loss_box_reg", "loss_mask", "loss_objectness", "loss_rpn_box_reg",
                "wall_seconds", "validation_score", "mask_map")
# Colour jitter of the augmentation: brightness factor, and gain of each colour channel.
BRIGHTNESS_RANGE = (0.6, 1.25)
CHANNEL_GAIN_RANGE = (0.85, 1.15)
# The backbone's first convolution, whose input channels are the image's.
FIRST_LAYER = "backbone.body.conv1.weight"
# Largest gradient norm; a few from-scratch steps otherwise blow up.
GRADIENT_CLIP = 10.0


@dataclasses.dataclass(frozen=True)
class Sample:
    # (3, h, w) colour in [0, 1], cropped and scaled, with the height channel fourth where
    # the config has it (``NetworkInput``).
    image: torch.Tensor
    masks: torch.Tensor  # (N, h, w) uint8.
    labels: torch.Tensor  # (N,) int64, 1-based class indices.


def LoadSamples(split: CocoSplit, config: MaskRcnnConfig) -> list[Sample]:
    samples = []
    for labeled in split.images:
        rgb = labeled.LoadRgb()
        mapping = Mapping(config, labeled.height, labeled.width)
        if labeled.instances:
            masks = MasksToInput(np.stack([i.mask for i in labeled.instances]), mapping)
        else:
            masks = torch.zeros((0, *mapping.input_shape), dtype=torch.uint8)
        labels = torch.tensor([split.classes.index(i.piece_class) + 1
                               for i in labeled.instances], dtype=torch.int64)
        depth = labeled.LoadDepth() if config.depth_channel else None
        samples.append(Sample(NetworkInput(config, mapping, rgb, depth), masks, labels))
    return samples


def Augment(sample: Sample, rng: np.random.Generator,
            enabled: bool = True) -> tuple[torch.Tensor, dict]:
    """A random quarter turn, flip and colour jitter of a sample, with its target dict; the
    height channel, where there is one, is zeroed with probability ``DEPTH_DROPOUT``."""
    image, masks = sample.image, sample.masks
    if not enabled:
        return _Target(image, masks, sample.labels)
    turns = int(rng.integers(4))
    image, masks = torch.rot90(image, turns, (1, 2)), torch.rot90(masks, turns, (1, 2))
    if rng.random() < 0.5:
        image, masks = image.flip(2), masks.flip(2)
    brightness = rng.uniform(*BRIGHTNESS_RANGE)
    contrast, saturation = rng.uniform(0.75, 1.25, size=2)
    # Per-channel gains: the colour cast of other lights and white balance.
    gains = torch.as_tensor(rng.uniform(*CHANNEL_GAIN_RANGE, size=3), dtype=image.dtype)
    colour, height = image[:3], image[3:]
    gray = colour.mean(dim=0, keepdim=True)
    colour = gray + (colour - gray) * saturation
    colour = (colour - colour.mean()) * contrast + colour.mean()
    colour = (colour * brightness * gains[:, None, None]).clamp(0.0, 1.0)
    if len(height) and rng.random() < DEPTH_DROPOUT:
        height = torch.zeros_like(height)
    return _Target(torch.cat([colour, height]), masks, sample.labels)


def _Target(image: torch.Tensor, masks: torch.Tensor,
            labels: torch.Tensor) -> tuple[torch.Tensor, dict]:
    keep = masks.flatten(1).any(dim=1).bool()
    masks, labels = masks[keep], labels[keep]
    boxes = masks_to_boxes(masks) if len(masks) else torch.zeros((0, 4))
    boxes[:, 2:] += 1.0  # Inclusive pixel boxes to corner coordinates.
    return image.contiguous(), {"boxes": boxes, "labels": labels, "masks": masks.contiguous()}


def LearningRate(config: MaskRcnnConfig, iteration: int, total: int) -> float:
    if iteration < config.warmup_iterations:
        return config.learning_rate * (iteration + 1) / config.warmup_iterations
    progress = (iteration - config.warmup_iterations) / max(1, total - config.warmup_iterations)
    return config.learning_rate * 0.5 * (1.0 + math.cos(math.pi * min(1.0, progress)))


def ValidationScore(metrics) -> float:
    """Mean over classes of the F1 of precision and recall (0 where undefined)."""
    scores = []
    for value in metrics.per_class.values():
        p, r = value.precision or 0.0, value.recall or 0.0
        scores.append(2 * p * r / (p + r) if p + r else 0.0)
    return float(np.mean(scores)) if scores else 0.0


def _PlotCurve(rows: list[dict], path: pathlib.Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (loss_axes, score_axes) = plt.subplots(1, 2, figsize=(10, 4))
    epochs = [row["epoch"] for row in rows]
    for key in ("loss", "loss_classifier", "loss_box_reg", "loss_mask", "loss_objectness"):
        loss_axes.plot(epochs, [row[key] for row in rows], label=key)
    loss_axes.set_yscale("log")
    loss_axes.set_xlabel("epoch")
    loss_axes.set_title("training loss")
    loss_axes.legend(fontsize=7)
    score_axes.plot(epochs, [row["validation_score"] for row in rows], label="mean class F1")
    score_axes.plot(epochs, [row["mask_map"] for row in rows], label="mask mAP")
    score_axes.set_ylim(0, 1)
    score_axes.set_xlabel("epoch")
    score_axes.set_title("validation")
    score_axes.legend(fontsize=7)
    figure.tight_layout()
    SaveFigureAtomically(figure, path)


def _WriteCurve(rows: list[dict], out: pathlib.Path) -> None:
    WriteCsvAtomically(out / "curve.csv", CURVE_FIELDS, rows)
    _PlotCurve(rows, out / "curve.png")


def FitAndValidationSplits(dataset: pathlib.Path) -> tuple[CocoSplit, CocoSplit]:
    """The images to fit on and those to choose the best epoch by, never the test split.

    A dataset with a ``validation`` split (a labeling job's) validates on it; otherwise the
    training split's last images are held out (``HoldOutValidation``).
    """
    train = LoadCocoSplit(dataset, "train")
    if (dataset / f"{VALIDATION_SPLIT}.json").is_file():
        return train, LoadCocoSplit(dataset, VALIDATION_SPLIT)
    return HoldOutValidation(train)


def TrainingSplits(datasets: Sequence[pathlib.Path]
                   ) -> tuple[list, list[CocoSplit], list[CocoSplit]]:
    """Each dataset's manifest fingerprint, images to fit on and held-out images
    (``FitAndValidationSplits``); UserInputError when there is none, one is given twice, or
    one is not complete."""
    if not datasets:
        raise UserInputError("no dataset to train on")
    if len({pathlib.Path(folder).resolve() for folder in datasets}) < len(datasets):
        raise UserInputError("a dataset is given twice; each is trained on once")
    fingerprints, fit_splits, validation_splits = [], [], []
    for folder in map(pathlib.Path, datasets):
        manifest = ReadManifest(folder)
        if not manifest.get("complete"):
            raise UserInputError(f"{folder}: the dataset is not complete; finish generating it")
        fingerprints.append(manifest.get("fingerprint"))
        fit, validation = FitAndValidationSplits(folder)
        fit_splits.append(fit)
        validation_splits.append(validation)
    return fingerprints, fit_splits, validation_splits


def _LoadInitWeights(model: torch.nn.Module, init: pathlib.Path, classes: list[str],
                     config_name: str) -> None:
    """Puts the weights of checkpoint ``init`` into ``model``, the network of this run's
    config: the config's input size and thresholds apply, not the checkpoint's (they hold no
    weights), so a network can be fine-tuned at another resolution. A colour-only network
    goes into one with the height channel as it is: the first layer's weights on that
    channel start at zero, so the fine-tune starts from the colour network's outputs."""
    source, _, _, _ = LoadCheckpoint(init, tuple(classes), config_name)
    state = source.state_dict()
    first = model.state_dict()[FIRST_LAYER]
    if state[FIRST_LAYER].shape[1] < first.shape[1]:
        grown = torch.zeros_like(first)
        grown[:, :state[FIRST_LAYER].shape[1]] = state[FIRST_LAYER]
        state[FIRST_LAYER] = grown
    PutWeights(model, state, init, config_name)


def TrainMaskRcnn(*, dataset: pathlib.Path | Sequence[pathlib.Path], config_name: str,
                  out: pathlib.Path,
                  epochs: int | None = None, seed: int = 0, threads: int | None = None,
                  augment: bool = True, init: pathlib.Path | None = None,
                  progress: Callable[[str], None] | None = None) -> dict:
    """Trains (or resumes) a run; returns the final training.json contents.

    ``dataset`` is one dataset folder or several with the same classes: the run fits on all
    their training images and chooses its epoch on all their held-out ones (each dataset's
    own, as for one dataset).

    ``init`` is one of the project's own checkpoints (same config and classes) to start from
    instead of untrained weights: a fine-tune. Its learning-rate schedule, warm-up included,
    is the config's, as from scratch; only the weights differ. The run records the file's
    SHA-256, so a resume from another starting point is refused.
    """
    if config_name not in CONFIGS:
        raise UserInputError(f"unknown Mask R-CNN config '{config_name}' (available: "
                             f"{', '.join(CONFIGS)})")
    config = CONFIGS[config_name]
    epochs = epochs or config.epochs
    if epochs < 1:
        raise UserInputError(f"--epochs must be at least 1, got {epochs}")
    datasets = ([pathlib.Path(dataset)] if isinstance(dataset, str | os.PathLike)
                else [pathlib.Path(d) for d in dataset])
    fingerprints, fit_splits, validation_splits = TrainingSplits(datasets)
    validation_ids = [sorted(i.image_id for i in split.images) for split in validation_splits]
    train_split = MergeSplits(fit_splits)
    validation_split = MergeSplits(validation_splits)
    out = pathlib.Path(out)
    # One dataset is recorded as before, so that runs of earlier versions still resume.
    single = len(datasets) == 1
    names = [str(folder.resolve()) for folder in datasets]
    arguments = {"dataset": names[0] if single else names,
                 "dataset_fingerprint": fingerprints[0] if single else fingerprints,
                 "config": config_name, "epochs": epochs, "seed": seed, "augment": augment,
                 "validation_image_ids": validation_ids[0] if single else validation_ids}
    classes = list(train_split.classes)
    torch.manual_seed(seed)
    model = BuildMaskRcnn(config, len(classes))
    resuming = (out / "last.pt").is_file()
    if init is not None:  # Checked before the run folder is made.
        init = pathlib.Path(init)
        arguments["init"] = {"path": str(init.resolve()), "sha256": InitCheckpointDigest(init)}
        if not resuming:  # A resumed run has its own weights; the digest guards the start.
            _LoadInitWeights(model, init, classes, config_name)
    training_path = OpenRunFolder(out, arguments, TRAINING_FILE, "Mask R-CNN training run")
    torch.set_num_threads(threads or os.cpu_count() or 1)
    say = progress or (lambda message: print(message, file=sys.stderr, flush=True))

    rows, start_epoch, iteration, best, payload = [], 0, 0, -1.0, None
    if resuming:
        model, _, _, payload = LoadCheckpoint(out / "last.pt", tuple(classes), config_name)
    elif init is not None:
        say(f"starting from the weights of {init}")
    optimizer = torch.optim.AdamW(model.parameters(), lr=config.learning_rate,
                                  weight_decay=config.weight_decay)
    if payload is not None:
        optimizer.load_state_dict(payload["optimizer"])
        rows, start_epoch = list(payload["curve"]), int(payload["epoch"])
        iteration, best = int(payload["iteration"]), float(payload["best_score"])
        say(f"resuming {out} after epoch {start_epoch}")
    status = {"arguments": arguments, "classes": classes, "status": "running",
              "epochs_done": start_epoch, "best_epoch": None, "best_score": best}
    if (out / "best.pt").is_file():
        status["best_epoch"] = ReadCheckpoint(out / "best.pt").get("epoch")
    WriteJsonAtomically(training_path, status)

    samples = LoadSamples(train_split, config)
    batches_per_epoch = math.ceil(len(samples) / config.batch_size)
    total = epochs * batches_per_epoch
    for epoch in range(start_epoch, epochs):
        model.train()
        started = time.perf_counter()
        order = np.random.default_rng([seed, epoch]).permutation(len(samples))
        # torchvision's proposal samplers draw from torch's global generator: seed it per
        # epoch, so that a resumed run repeats an uninterrupted one exactly.
        torch.manual_seed(int(np.random.default_rng([seed, epoch, 1]).integers(2**31)))
        sums: dict[str, float] = {}
        for batch_index in range(batches_per_epoch):
            indices = order[batch_index * config.batch_size:(batch_index + 1) * config.batch_size]
            rng = np.random.default_rng([seed, epoch, batch_index])
            images, targets = zip(*(Augment(samples[i], rng, augment) for i in indices),
                                  strict=True)
            for group in optimizer.param_groups:
                group["lr"] = LearningRate(config, iteration, total)
            losses = model(list(images), list(targets))
            loss = sum(losses.values())
            if not torch.isfinite(loss):
                raise RuntimeError(f"training diverged at epoch {epoch + 1} (loss {loss})")
            optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), GRADIENT_CLIP)
            optimizer.step()
            iteration += 1
            for key, value in losses.items():
                sums[key] = sums.get(key, 0.0) + float(value.detach())
            sums["loss"] = sums.get("loss", 0.0) + float(loss.detach())
        model.eval()
        metrics, mask_map, _ = Evaluate(MaskRcnnPredictor(model, config, classes),
                                        validation_split)
        score = ValidationScore(metrics)
        row = {"epoch": epoch + 1, "iterations": iteration,
               "learning_rate": LearningRate(config, iteration - 1, total),
               **{key: sums.get(key, 0.0) / batches_per_epoch
                  for key in CURVE_FIELDS if key.startswith("loss")},
               "wall_seconds": round(time.perf_counter() - started, 2),
               "validation_score": score, "mask_map": mask_map["mAP"]}
        rows.append(row)
        per_class = {name: (value.precision, value.recall)
                     for name, value in metrics.per_class.items()}
        extra = {"epoch": epoch + 1, "iteration": iteration, "curve": rows,
                 "metrics": {name: {"precision": p, "recall": r}
                             for name, (p, r) in per_class.items()},
                 "mask_map": mask_map["mAP"], "dataset": arguments["dataset"]}
        if score > best:
            best = score
            SaveCheckpoint(out / "best.pt", model, config, classes, extra)
            status["best_epoch"] = epoch + 1
        SaveCheckpoint(out / "last.pt", model, config, classes,
                       {**extra, "optimizer": optimizer.state_dict(), "best_score": best})
        _WriteCurve(rows, out)
        status.update(epochs_done=epoch + 1, best_score=best, last_metrics=extra["metrics"],
                      last_mask_map=mask_map["mAP"])
        WriteJsonAtomically(training_path, status)
        say(f"epoch {epoch + 1}/{epochs}: loss {row['loss']:.3f}, validation F1 {score:.3f}, "
            f"mask mAP {mask_map['mAP']:.3f}, " + ", ".join(
                f"{name} P/R {p or 0:.2f}/{r or 0:.2f}" for name, (p, r) in per_class.items())
            + f" ({row['wall_seconds']:.0f} s)")
    status["status"] = "done"
    WriteJsonAtomically(training_path, status)
    return status
