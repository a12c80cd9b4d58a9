"""Mask R-CNN checkpoints: the weights with the configuration and classes they belong to.

A checkpoint is a ``torch.save`` dict loaded with ``weights_only=True``. Loading refuses
(one clear line, ``CheckpointError``) a missing or corrupt file, a file of another format,
classes or a configuration other than the ones asked for, and weights that do not fit the
network: a model never silently runs on random weights.
"""

import dataclasses
import pathlib

import torch

from perception.datasets.coco import DatasetError
from perception.maskrcnn.config import CONFIGS, MaskRcnnConfig
from perception.maskrcnn.model import BuildMaskRcnn
from scrapsort.atomic_files import LoadTorchPayload, SaveTorchAtomically

CHECKPOINT_FORMAT = "scrapsort-maskrcnn"
CHECKPOINT_VERSION = 1
# Configuration fields added after version 1's first checkpoints; their defaults are the
# behaviour before them.
ADDED_CONFIG_FIELDS = ("white_balance", "max_mask_overlap", "depth_channel")


class CheckpointError(DatasetError):
    """An unusable checkpoint; the message names the file and the problem."""


def _ConfigToDict(config: MaskRcnnConfig) -> dict:
    data = dataclasses.asdict(config)
    return {key: list(value) if isinstance(value, tuple) else value
            for key, value in data.items()}


def _ConfigFromDict(data: dict) -> MaskRcnnConfig:
    fields = {field.name: field for field in dataclasses.fields(MaskRcnnConfig)}
    # A field added since the checkpoint was saved takes the default that reproduces how it
    # was trained; any other difference is a mismatch.
    data = {**{name: fields[name].default for name in ADDED_CONFIG_FIELDS}, **data}
    if set(data) != set(fields):
        raise ValueError(f"configuration fields {sorted(set(data) ^ set(fields))} differ")
    values = {key: tuple(value) if isinstance(value, list) else value
              for key, value in data.items()}
    return MaskRcnnConfig(**values)


def SaveCheckpoint(path: pathlib.Path, model: torch.nn.Module, config: MaskRcnnConfig,
                   classes: list[str], extra: dict | None = None,
                   half_precision: bool = False) -> None:
    """Writes the checkpoint atomically; ``half_precision`` stores float weights as float16."""
    state = {key: (value.half() if half_precision and value.is_floating_point() else value)
             for key, value in model.state_dict().items()}
    payload = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION,
               "config": _ConfigToDict(config), "classes": list(classes), "state_dict": state,
               **(extra or {})}
    SaveTorchAtomically(path, payload)


def ReadCheckpoint(path: pathlib.Path) -> dict:
    """The checkpoint's dict, checked for format; CheckpointError if unreadable."""
    return LoadTorchPayload(path, file_format=CHECKPOINT_FORMAT, version=CHECKPOINT_VERSION,
                            what="Mask R-CNN checkpoint", error_type=CheckpointError)


def LoadCheckpoint(path: pathlib.Path, expected_classes: tuple[str, ...] | None = None,
                   expected_config: str | None = None
                   ) -> tuple[torch.nn.Module, MaskRcnnConfig, list[str], dict]:
    """(model in eval mode, config, classes, the whole checkpoint dict)."""
    payload = ReadCheckpoint(path)
    try:
        config = _ConfigFromDict(payload["config"])
        classes = [str(name) for name in payload["classes"]]
    except Exception as error:  # noqa: BLE001
        raise CheckpointError(f"{path}: bad configuration or classes ({error})") from None
    if expected_config is not None:
        if expected_config not in CONFIGS:
            raise CheckpointError(f"unknown Mask R-CNN config {expected_config!r} (available: "
                                  f"{', '.join(CONFIGS)})")
        if config.name != expected_config:
            raise CheckpointError(f"{path}: holds config '{config.name}', not "
                                  f"'{expected_config}'")
    if expected_classes is not None and list(expected_classes) != classes:
        raise CheckpointError(f"{path}: trained for classes {classes}, not "
                              f"{list(expected_classes)}")
    model = BuildMaskRcnn(config, len(classes))
    state = {key: value.float() if value.is_floating_point() else value
             for key, value in payload["state_dict"].items()}
    PutWeights(model, state, path, config.name)
    model.eval()
    return model, config, classes, payload


def PutWeights(model: torch.nn.Module, state: dict, path: pathlib.Path, config_name: str) -> None:
    """Loads ``state`` (from checkpoint ``path``) into ``model``; CheckpointError if the
    weights do not fit the network."""
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as error:
        first = str(error).strip().splitlines()[0] if str(error).strip() else "mismatch"
        raise CheckpointError(f"{path}: weights do not fit the '{config_name}' network "
                              f"({first})") from None
