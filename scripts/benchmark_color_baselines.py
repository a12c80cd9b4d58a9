"""Table I in simulation for the colour methods, and the same methods under the batch shift.

Generates (or resumes) the preset datasets, fits each colour method on a train split, scores it
on the test splits, and prints the Markdown tables the README quotes. Usage:

    python scripts/benchmark_color_baselines.py --root runs/datasets [--out runs/table1]

Datasets: cu-cual (seed 0), cu-cual-new-batch (seed 1), al-cu-brass-lighting (seed 2),
stator (seed 3), each with its preset's image count unless --images is given.
"""

import argparse
import json
import pathlib
import sys
import time

from perception.color.models import COLOR_MODELS
from perception.datasets.generate import GenerateDataset
from perception.evaluation.run import PRECISION_RECALL_NOTE, MarkdownTable, RunEvaluation
from scrapsort.scenario import LoadScenario

DATASETS = (("cu-cual", 0), ("cu-cual-new-batch", 1), ("al-cu-brass-lighting", 2),
            ("stator", 3))
# (title, train dataset, test dataset, class in focus).
EXPERIMENTS = (
    ("Table I: CuAl, trained and tested on cu-cual", "cu-cual", "cu-cual", "CuAl"),
    ("Shift: trained on cu-cual, tested on cu-cual-new-batch", "cu-cual",
     "cu-cual-new-batch", "CuAl"),
    ("Sec. VI-B: Al / Cu / brass under varied lighting", "al-cu-brass-lighting",
     "al-cu-brass-lighting", None),
    ("Sec. VI-C: stator coils vs silicon steel", "stator", "stator", None),
)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--root", default="runs/datasets", help="folder of the datasets")
    parser.add_argument("--out", default="runs/color_baselines", help="report folder")
    parser.add_argument("--images", type=int, help="images per dataset (default: preset's)")
    arguments = parser.parse_args()
    root, out = pathlib.Path(arguments.root), pathlib.Path(arguments.out)
    for name, seed in DATASETS:
        scenario = LoadScenario(name_or_file=name)
        started = time.perf_counter()
        summary = GenerateDataset(scenario, scenario_name=name,
                                  images=arguments.images or scenario.dataset.images,
                                  seed=seed, out=root / name)
        print(f"{name}: {summary.images} images, {summary.instances} "
              f"({time.perf_counter() - started:.0f} s)", file=sys.stderr)
    sections, results = [], {}
    for title, train, test, focus in EXPERIMENTS:
        reports = []
        for model in COLOR_MODELS:
            started = time.perf_counter()
            report = RunEvaluation(model=model, dataset=root / test,
                                   train_dataset=root / train,
                                   out=out / f"{train}__{test}")
            print(f"{title} / {model}: {time.perf_counter() - started:.0f} s", file=sys.stderr)
            reports.append(report)
            results[f"{train}__{test}__{model}"] = report.ToJson()
        sections.append(f"**{title}** ({reports[0].metrics.images} test images, "
                        f"{reports[0].metrics.instances} pieces)\n\n"
                        + MarkdownTable(reports, focus))
    markdown = "\n\n".join(sections) + "\n\n" + PRECISION_RECALL_NOTE + "\n"
    out.mkdir(parents=True, exist_ok=True)
    (out / "color_baselines.md").write_text(markdown)
    (out / "color_baselines.json").write_text(json.dumps(results, indent=1))
    print(markdown)
    return 0


if __name__ == "__main__":
    sys.exit(main())
