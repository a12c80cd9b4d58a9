"""Grasp Network checkpoints: the weights with the configuration and classes they belong to.

A checkpoint is a ``torch.save`` dict loaded with ``weights_only=True``. Loading refuses (one
clear line, ``CheckpointError``, a UserInputError) a missing or corrupt file, a file of another
format, classes or a configuration other than the ones asked for, and weights that do not fit
the network: the policy never silently runs on random weights.
"""

import dataclasses
import pathlib

from planning.gn.config import CONFIGS, GraspNetworkConfig, ValidateGraspNetworkConfig
from planning.gn.network import GraspNetwork
from scrapsort.atomic_files import LoadTorchPayload, SaveTorchAtomically
from scrapsort.errors import UserInputError

CHECKPOINT_FORMAT = "scrapsort-grasp-network"
CHECKPOINT_VERSION = 1


class CheckpointError(UserInputError):
    """An unusable Grasp Network checkpoint; the message names the file and the problem."""


# The Grasp Network shipped with the project (scripts/ship_weights.py; README, Grasp Network).
SHIPPED_CHECKPOINT = pathlib.Path(__file__).parent / "weights" / "default.pt"

def _ConfigToDict(config: GraspNetworkConfig) -> dict:
    data = dataclasses.asdict(config)
    return {key: list(value) if isinstance(value, tuple) else value
            for key, value in data.items()}


def _ConfigFromDict(data: dict) -> GraspNetworkConfig:
    fields = {field.name for field in dataclasses.fields(GraspNetworkConfig)}
    if set(data) != fields:
        raise ValueError(f"configuration fields {sorted(set(data) ^ fields)} differ")
    values = {key: tuple(value) if isinstance(value, list) else value
              for key, value in data.items()}
    config = GraspNetworkConfig(**values)
    ValidateGraspNetworkConfig(config)
    return config


def SaveCheckpoint(path: pathlib.Path, network: GraspNetwork, extra: dict | None = None,
                   half_precision: bool = False) -> None:
    """Writes the network's checkpoint atomically; ``half_precision`` stores float16 weights.

    ``extra`` entries (training state, for example) are stored beside the weights.
    """
    state = {key: (value.half() if half_precision and value.is_floating_point() else value)
             for key, value in network.state_dict().items()}
    payload = {**(extra or {}), "format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION,
               "config": _ConfigToDict(network.config), "classes": list(network.classes),
               "state_dict": state}
    SaveTorchAtomically(path, payload)


def ReadCheckpoint(path: pathlib.Path) -> dict:
    """The checkpoint's dict, checked for format; CheckpointError if unreadable."""
    return LoadTorchPayload(path, file_format=CHECKPOINT_FORMAT, version=CHECKPOINT_VERSION,
                            what="Grasp Network checkpoint", error_type=CheckpointError)


def LoadCheckpoint(path: pathlib.Path, expected_classes: tuple[str, ...] | None = None,
                   expected_config: str | None = None) -> tuple[GraspNetwork, dict]:
    """(network in eval mode, the whole checkpoint dict).

    Args:
        path: The checkpoint file.
        expected_classes: The classes (in channel order) the network must have been trained
            for, or None to accept any.
        expected_config: The name of the configuration it must hold, or None.

    Raises:
        CheckpointError: the file is missing, corrupt or of another format, or holds other
            classes, another configuration, or weights that do not fit it.
    """
    path = pathlib.Path(path)
    payload = ReadCheckpoint(path)
    try:
        config = _ConfigFromDict(payload["config"])
        classes = tuple(str(name) for name in payload["classes"])
    except Exception as error:  # noqa: BLE001
        message = " ".join(str(error).split())
        raise CheckpointError(f"{path}: bad configuration or classes ({message})") from None
    if expected_config is not None:
        if expected_config not in CONFIGS:
            raise CheckpointError(f"unknown Grasp Network config {expected_config!r} "
                                  f"(available: {', '.join(CONFIGS)})")
        if config.name != expected_config:
            raise CheckpointError(f"{path}: holds config '{config.name}', not "
                                  f"'{expected_config}'")
    if expected_classes is not None and tuple(expected_classes) != classes:
        raise CheckpointError(f"{path}: trained for classes {list(classes)}, not "
                              f"{list(expected_classes)}")
    network = GraspNetwork(config, classes)
    try:
        state = {key: value.float() if value.is_floating_point() else value
                 for key, value in payload["state_dict"].items()}
        network.load_state_dict(state, strict=True)
    except (AttributeError, KeyError, RuntimeError) as error:
        lines = str(error).strip().splitlines()
        first = lines[0] if lines else type(error).__name__
        raise CheckpointError(f"{path}: weights do not fit the '{config.name}' Grasp Network "
                              f"({first})") from None
    network.eval()
    return network, payload
