"""Mask R-CNN checkpoints scored on every image of a dataset, both splits pooled.

    python scripts/evaluate_whole_dataset.py runs/datasets/cu-cual-new-batch-s5 \
        shipped runs/maskrcnn-cu-cual-440-ft288/best.pt

For a set that no model was trained or chosen on (a second seed of a shifted batch, say),
where `scrapsort evaluate` would score only its test split. Prints, per checkpoint and class,
precision and recall with their counts (right / predicted / true), matched as in the
evaluation harness, and the mean class F1 (the score `train-maskrcnn` chooses its epoch by).
``shipped`` names the shipped checkpoint.

With ``--split validation`` it scores only the images `train-maskrcnn` holds out of the
training split to choose its epoch by, so that a fine-tune's best epoch and the checkpoint it
started from are compared on the same images:

    python scripts/evaluate_whole_dataset.py runs/datasets/cu-cual-440 --split validation \
        runs/shipped.pt runs/maskrcnn-depth/best.pt

``--close-look FILE`` (or ``shipped``) scores each checkpoint with that close look of its
detections (perception/maskrcnn/close_look.py; it must be trained for the checkpoint).

``--with DATASET`` (repeatable) pools more sets into the same counts, so that one line scores
a checkpoint on, say, all the pile sets' held-out images together (the ship rule's figure):

    python scripts/evaluate_whole_dataset.py runs/datasets/cu-cual-piles-s11 \
        --with runs/datasets/cu-cual-piles-s12 --split validation shipped runs/new/best.pt
"""

import argparse
import pathlib
import sys

import torch

from perception.datasets.coco import LoadCocoSplit
from perception.evaluation.run import Evaluate
from perception.maskrcnn.close_look import WithSecondLooks
from perception.maskrcnn.predictor import CheckpointPath, MaskRcnnPredictor
from perception.maskrcnn.train import FitAndValidationSplits
from scrapsort.errors import UserInputError


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", type=pathlib.Path)
    parser.add_argument("checkpoints", nargs="+", help="Mask R-CNN checkpoints, or 'shipped'")
    parser.add_argument("--with", dest="pooled", type=pathlib.Path, action="append",
                        default=[], metavar="DATASET",
                        help="another dataset whose images are pooled into the counts "
                        "(repeatable)")
    parser.add_argument("--split", choices=("all", "validation"), default="all",
                        help="all: both splits pooled; validation: the held-out training "
                        "images train-maskrcnn chooses its epoch by")
    parser.add_argument("--close-look", default="",
                        help="a close look (train-close-look) for the checkpoints, or "
                        "'shipped'")
    parser.add_argument("--threads", type=int, default=2)
    arguments = parser.parse_args()
    torch.set_num_threads(arguments.threads)
    try:
        splits = []
        for dataset in (arguments.dataset, *arguments.pooled):
            if arguments.split == "validation":
                splits.append(FitAndValidationSplits(dataset)[1])
            else:
                splits += [LoadCocoSplit(dataset, name) for name in ("train", "test")]
        for checkpoint in arguments.checkpoints:
            path = CheckpointPath(checkpoint)
            predictor = WithSecondLooks(MaskRcnnPredictor.Load(path), path,
                                        close_look=arguments.close_look)
            counts: dict[str, list[int]] = {}
            for split in splits:
                metrics, _, _ = Evaluate(predictor, split)
                for name, value in metrics.per_class.items():
                    total = counts.setdefault(name, [0, 0, 0])
                    total[0] += value.right
                    total[1] += value.predicted_count
                    total[2] += value.true_count
            f1 = [2 * right / max(1, predicted + true) for right, predicted, true
                  in counts.values()]
            print(f"{checkpoint}: " + ", ".join(
                f"{name} precision {100 * right / max(1, predicted):.1f}% recall "
                f"{100 * right / max(1, true):.1f}% ({right}/{predicted}/{true})"
                for name, (right, predicted, true) in counts.items())
                + f"; mean class F1 {sum(f1) / max(1, len(f1)):.3f}", flush=True)
    except UserInputError as error:  # A bad dataset or checkpoint: one line, exit code 2.
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
