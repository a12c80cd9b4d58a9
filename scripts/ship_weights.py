"""Copies trained checkpoints into the repository as the shipped weights, in half precision.

    python scripts/ship_weights.py [--maskrcnn runs/maskrcnn-cu-cual/best.pt] \
        [--gn runs/gn-default/best.pt] [--close-look runs/close-look/best.pt]

Mask R-CNN goes to perception/maskrcnn/weights/default.pt (``perception.detector: maskrcnn``
with an empty checkpoint), the Grasp Network to planning/gn/weights/default.pt (``--policy gn``
with an empty ``episode.gn_checkpoint``), the close look to
perception/maskrcnn/weights/close_look.pt (``perception.close_look: shipped``; in full
precision, it is small; it must be trained for the shipped Mask R-CNN, so ship it after the
network it was trained for). Each is reloaded and checked before it replaces the old file;
training state (optimizer, replay buffer, scene) is left out, the curve and metrics stay.
Shipped weights together must stay under 25 MB.
"""

import argparse
import pathlib
import sys

import torch

from perception.maskrcnn import checkpoint as maskrcnn_checkpoint
from perception.maskrcnn import close_look
from perception.maskrcnn.predictor import SHIPPED_CHECKPOINT as MASKRCNN_SHIPPED
from planning.gn import checkpoint as gn_checkpoint

SHIPPED_LIMIT_BYTES = 25 * 1024 * 1024
# Entries of a training checkpoint that only a resumed run needs.
TRAINING_STATE = ("optimizer", "replay", "runner", "rng", "scheduler")


def _Extra(payload: dict) -> dict:
    kept = {"format", "version", "config", "classes", "state_dict"}
    return {key: value for key, value in payload.items()
            if key not in kept and key not in TRAINING_STATE}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--maskrcnn", type=pathlib.Path)
    parser.add_argument("--gn", type=pathlib.Path)
    parser.add_argument("--close-look", type=pathlib.Path)
    arguments = parser.parse_args()
    if arguments.maskrcnn:
        model, config, classes, payload = maskrcnn_checkpoint.LoadCheckpoint(arguments.maskrcnn)
        MASKRCNN_SHIPPED.parent.mkdir(parents=True, exist_ok=True)
        maskrcnn_checkpoint.SaveCheckpoint(
            MASKRCNN_SHIPPED, model, config, classes,
            {**_Extra(payload), "shipped_from": str(arguments.maskrcnn)}, half_precision=True)
        maskrcnn_checkpoint.LoadCheckpoint(MASKRCNN_SHIPPED, tuple(classes), config.name)
        print(f"{MASKRCNN_SHIPPED}: {MASKRCNN_SHIPPED.stat().st_size / 2**20:.1f} MB")
    if arguments.gn:
        network, payload = gn_checkpoint.LoadCheckpoint(arguments.gn)
        shipped = gn_checkpoint.SHIPPED_CHECKPOINT
        shipped.parent.mkdir(parents=True, exist_ok=True)
        gn_checkpoint.SaveCheckpoint(
            shipped, network, {**_Extra(payload), "shipped_from": str(arguments.gn)},
            half_precision=True)
        gn_checkpoint.LoadCheckpoint(shipped, tuple(network.classes), network.config.name)
        print(f"{shipped}: {shipped.stat().st_size / 2**20:.1f} MB")
    if arguments.close_look:
        look = close_look.LoadCloseLook(arguments.close_look, MASKRCNN_SHIPPED)
        payload = _Extra(torch.load(arguments.close_look, map_location="cpu",
                                    weights_only=True))
        close_look.SaveCloseLook(close_look.SHIPPED_CLOSE_LOOK, look.network, look.config,
                                 look.classes, look.checkpoint_sha256,
                                 {**payload, "shipped_from": str(arguments.close_look)})
        close_look.LoadCloseLook(close_look.SHIPPED_CLOSE_LOOK, MASKRCNN_SHIPPED)
        print(f"{close_look.SHIPPED_CLOSE_LOOK}: "
              f"{close_look.SHIPPED_CLOSE_LOOK.stat().st_size / 2**20:.1f} MB")
    total = sum(path.stat().st_size for path in (MASKRCNN_SHIPPED,
                                                 gn_checkpoint.SHIPPED_CHECKPOINT,
                                                 close_look.SHIPPED_CLOSE_LOOK)
                if path.is_file())
    print(f"shipped weights: {total / 2**20:.1f} MB of {SHIPPED_LIMIT_BYTES / 2**20:.0f} MB")
    return 0 if total <= SHIPPED_LIMIT_BYTES else 1


if __name__ == "__main__":
    sys.exit(main())
