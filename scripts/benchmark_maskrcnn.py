"""Mask R-CNN beside the colour methods (Table I, the batch shift, Sec. VI-B/C), and its speed.

    python scripts/benchmark_maskrcnn.py --root runs/datasets --runs runs \
        [--experiments cu-cual,shift,al-cu-brass-lighting,stator] [--epochs N] [--threads N]
        [--speed]

For each experiment it uses (generating if missing, with the colour benchmark's seeds) the
preset datasets under --root, trains the `default` config on the train split with
`scrapsort train-maskrcnn` (resuming a run folder `RUNS/maskrcnn-<dataset>`), and scores its
best checkpoint and the three colour methods on the test split. `--speed` measures frames
per second on 640 x 480 camera frames with 2 CPU threads, pre- and post-processing
included, for the default config (the shipped checkpoint, and with its close look as the
default episode runs it, perception/maskrcnn/close_look.py) and the `paper` config
(ResNet-50-FPN; untrained weights, so it keeps few detections and its post-processing is
cheaper than a trained one's).
"""

import argparse
import json
import pathlib
import sys
import time

import numpy as np
import torch

from perception.color.models import COLOR_MODELS
from perception.datasets.coco import LoadCocoSplit
from perception.datasets.generate import GenerateDataset
from perception.evaluation.run import PRECISION_RECALL_NOTE, MarkdownTable, RunEvaluation
from perception.maskrcnn.close_look import WithSecondLooks
from perception.maskrcnn.config import CONFIGS
from perception.maskrcnn.model import BuildMaskRcnn
from perception.maskrcnn.predictor import ForInference, MaskRcnnPredictor, ShippedCheckpoint
from perception.maskrcnn.train import TrainMaskRcnn
from scrapsort.scenario import LoadScenario

SEEDS = {"cu-cual": 0, "cu-cual-new-batch": 1, "al-cu-brass-lighting": 2, "stator": 3}
# name: (title, train dataset, test dataset, class in focus).
EXPERIMENTS = {
    "cu-cual": ("Table I: CuAl, trained and tested on cu-cual", "cu-cual", "cu-cual", "CuAl"),
    "shift": ("Shift: trained on cu-cual, tested on cu-cual-new-batch", "cu-cual",
              "cu-cual-new-batch", "CuAl"),
    "al-cu-brass-lighting": ("Sec. VI-B: Al / Cu / brass under varied lighting",
                             "al-cu-brass-lighting", "al-cu-brass-lighting", None),
    "stator": ("Sec. VI-C: stator coils vs silicon steel", "stator", "stator", None),
}
SPEED_FRAMES = 20


def _Dataset(root: pathlib.Path, name: str) -> pathlib.Path:
    scenario = LoadScenario(name_or_file=name)
    GenerateDataset(scenario, scenario_name=name, images=scenario.dataset.images,
                    seed=SEEDS[name], out=root / name)
    return root / name


def _Speed(predictor, frames: list[tuple[np.ndarray, np.ndarray | None]]) -> float:
    """Frames a second of ``predictor`` on (colour, depth) frames, its input's making and
    its masks' pasting included."""
    for rgb, depth in frames[:3]:
        predictor.Predict(rgb, depth)
    started = time.perf_counter()
    for index in range(SPEED_FRAMES):
        predictor.Predict(*frames[index % len(frames)])
    return SPEED_FRAMES / (time.perf_counter() - started)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--root", default="runs/datasets")
    parser.add_argument("--runs", default="runs")
    parser.add_argument("--out", default="runs/maskrcnn_benchmark")
    parser.add_argument("--experiments", default=",".join(EXPERIMENTS))
    parser.add_argument("--epochs", type=int, default=60)
    parser.add_argument("--threads", type=int, default=None,
                        help="torch threads for training (default: torch's own choice)")
    parser.add_argument("--speed", action="store_true")
    arguments = parser.parse_args()
    root, runs, out = (pathlib.Path(arguments.root), pathlib.Path(arguments.runs),
                       pathlib.Path(arguments.out))
    out.mkdir(parents=True, exist_ok=True)
    sections, results = [], {}
    for key in [name for name in arguments.experiments.split(",") if name]:
        title, train_name, test_name, focus = EXPERIMENTS[key]
        train, test = _Dataset(root, train_name), _Dataset(root, test_name)
        run = runs / f"maskrcnn-{train_name}"
        TrainMaskRcnn(dataset=train, config_name="default", out=run, epochs=arguments.epochs,
                      threads=arguments.threads)
        reports = [RunEvaluation(model="maskrcnn", dataset=test, train_dataset=None,
                                 out=out / f"{train_name}__{test_name}",
                                 load_model=run / "best.pt")]
        for model in COLOR_MODELS:
            reports.append(RunEvaluation(model=model, dataset=test, train_dataset=train,
                                         out=out / f"{train_name}__{test_name}"))
        for report in reports:
            results[f"{train_name}__{test_name}__{report.model}"] = report.ToJson()
        sections.append(f"**{title}** ({reports[0].metrics.images} test images, "
                        f"{reports[0].metrics.instances} pieces)\n\n"
                        + MarkdownTable(reports, focus))
        print(sections[-1] + "\n", flush=True)
    if arguments.speed:
        torch.set_num_threads(2)
        frames = [(labeled.LoadRgb(), labeled.LoadDepth()) for labeled in
                  LoadCocoSplit(_Dataset(root, "cu-cual"), "test").images[:10]]
        default = MaskRcnnPredictor.Load(ShippedCheckpoint())
        torch.manual_seed(0)
        paper = MaskRcnnPredictor(ForInference(BuildMaskRcnn(CONFIGS["paper"], 2)),
                                  CONFIGS["paper"], ["Cu", "CuAl"])
        looked = WithSecondLooks(default, ShippedCheckpoint(), close_look="shipped")
        speed = {"default (shipped)": _Speed(default, frames),
                 "default (shipped) + close look": _Speed(looked, frames),
                 "paper (untrained weights)": _Speed(paper, frames)}
        results["fps_2_threads"] = speed
        table = ("| config | frames per second, 640 x 480, 2 CPU threads |\n|---|---|\n"
                 + "\n".join(f"| {name} | {fps:.1f} |" for name, fps in speed.items()))
        sections.append(table)
        print(table, flush=True)
    markdown = "\n\n".join(sections) + "\n\n" + PRECISION_RECALL_NOTE + "\n"
    (out / "maskrcnn_benchmark.md").write_text(markdown)
    (out / "maskrcnn_benchmark.json").write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
