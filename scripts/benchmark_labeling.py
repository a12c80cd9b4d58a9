"""Labeling effort for a 20-piece image: from scratch vs auto-label and corrections.

A scripted user drives the real labeling page (`scrapsort label`) in headless Chromium:

1. Generates a cu-cual training set (--train-images, the preset's 2-6 pieces per image) and
   one 20-piece cu-cual image, and puts them in one label folder; the training images get
   their ground truth as verified labels (standing in for earlier labeling work).
2. Trains a colour model from the page (Train, then "Use for auto-label").
3. From scratch: on a copy of the 20-piece image, draws every piece: its class key when the
   class changes, N, one click per vertex of the piece's outline simplified to
   --vertex-tolerance pixels (how closely a careful person follows an outline), Enter; saves.
4. With auto-label: on a second copy, presses A, then judges every proposal against the
   ground truth as a person would by eye: a proposal overlapping a piece with mask IoU >=
   --accept-iou is accepted (click, V), after a class key if its class is wrong; any other
   is deleted (click, Delete); pieces with no accepted proposal are drawn as in 3; saves.

It counts user actions (clicks and key presses) and estimates a person's time with the
Keystroke-Level Model (Card, Moran and Newell): pointing and clicking 1.1 + 0.2 s, a key
0.28 s, one mental preparation of 1.35 s per piece drawn or proposal judged. These are
estimates, not timings of people; the scripted run's own wall time is reported beside them.
Both results are checked against the ground truth (mean IoU, right classes). Usage:

    python scripts/benchmark_labeling.py --out runs/labeling_benchmark
"""

import argparse
import dataclasses
import json
import pathlib
import shutil
import sys
import threading
import time

import cv2
import numpy as np

from perception.datasets.coco import LoadCocoSplit
from perception.datasets.generate import GenerateDataset
from scrapsort.labeling.autolabel import MaskPolygon
from scrapsort.labeling.server import LabelingApp, MakeServer
from scrapsort.labeling.store import LabelStore, PolygonMask
from scrapsort.scenario import LoadScenario

# Keystroke-Level Model operator times, s.
POINT_AND_CLICK_SECONDS = 1.1 + 0.2
KEY_SECONDS = 0.28
MENTAL_SECONDS = 1.35


@dataclasses.dataclass
class Session:
    name: str
    clicks: int = 0
    keys: int = 0
    decisions: int = 0
    drawn: int = 0
    accepted: int = 0
    relabeled: int = 0
    deleted: int = 0
    wall_seconds: float = 0.0
    mean_iou: float = 0.0
    right_class: int = 0
    pieces: int = 0

    @property
    def actions(self) -> int:
        return self.clicks + self.keys

    @property
    def estimated_seconds(self) -> float:
        return (self.clicks * POINT_AND_CLICK_SECONDS + self.keys * KEY_SECONDS
                + self.decisions * MENTAL_SECONDS)


class User:
    """Clicks and keys on the page, counted."""

    def __init__(self, page, session: Session, classes: list[str]):
        self.page, self.session, self.classes = page, session, classes
        self.current_class = None

    def Key(self, key: str) -> None:
        self.page.keyboard.press(key)
        self.session.keys += 1

    def Click(self, x: float, y: float) -> None:
        point = self.page.evaluate(f"window.labeler.imageToClient({x}, {y})")
        self.page.mouse.click(point["x"], point["y"])
        self.session.clicks += 1

    def ChooseClass(self, piece_class: str) -> None:
        if piece_class != self.current_class:
            self.Key(str(self.classes.index(piece_class) + 1))
            self.current_class = piece_class

    def Draw(self, piece_class: str, polygon) -> None:
        self.session.decisions += 1
        self.ChooseClass(piece_class)
        self.Key("n")
        for x, y in polygon:
            self.Click(x, y)
        self.Key("Enter")
        self.session.drawn += 1

    def Select(self, polygon, width: int, height: int, instance_id: int) -> None:
        """Clicks the point of the instance farthest inside it, and checks it got selected."""
        mask = PolygonMask(polygon, width, height).astype(np.uint8)
        distance = cv2.distanceTransform(np.pad(mask, 1), cv2.DIST_L2, 3)[1:-1, 1:-1]
        row, column = np.unravel_index(np.argmax(distance), distance.shape)
        self.Click(column + 0.5, row + 0.5)
        index = self.page.evaluate("window.labeler.selectedIndex()")
        selected = self.page.evaluate("window.labeler.instances()")[index]["id"] if (
            index is not None and index >= 0) else None
        if selected != instance_id:
            raise RuntimeError(f"clicking inside instance {instance_id} selected {selected}")

    def Save(self) -> None:
        self.Key("Control+s")
        self.page.wait_for_function(
            "document.getElementById('status').textContent.startsWith('Saved')")


def _Iou(a: np.ndarray, b: np.ndarray) -> float:
    union = (a | b).sum()
    return float((a & b).sum() / union) if union else 0.0


def _Open(page, name: str) -> None:
    page.click(f'li.image-item[data-name="{name}"]')
    page.wait_for_function(f"window.labeler.ready() && window.labeler.imageName() === '{name}'")


def _Score(session: Session, store: LabelStore, name: str, truth) -> None:
    labels = store.Load(name)
    masks = [(PolygonMask(i.polygon, labels.width, labels.height), i.piece_class)
             for i in labels.instances]
    ious = []
    for mask, piece_class in truth:
        best = max(masks, key=lambda m, t=mask: _Iou(m[0], t), default=None)
        ious.append(_Iou(best[0], mask) if best else 0.0)
        session.right_class += int(best is not None and best[1] == piece_class)
    session.mean_iou, session.pieces = float(np.mean(ious)), len(truth)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="runs/labeling_benchmark")
    parser.add_argument("--train-images", type=int, default=30)
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--model", default="svm-hsv", help="colour model kind to train")
    parser.add_argument("--vertex-tolerance", type=float, default=1.5)
    parser.add_argument("--accept-iou", type=float, default=0.8)
    parser.add_argument("--chromium", default=shutil.which("chromium"))
    arguments = parser.parse_args()
    if not arguments.chromium:
        print("benchmark_labeling: error: no chromium (apt-get install chromium)",
              file=sys.stderr)
        return 2
    out = pathlib.Path(arguments.out)
    train_dir, pile_dir, label_dir = out / "train-data", out / "pile-data", out / "label"

    scenario = LoadScenario(name_or_file="cu-cual",
                            overrides="{dataset: {test_fraction: 0.0}}")
    GenerateDataset(scenario, scenario_name="cu-cual", images=arguments.train_images,
                    seed=arguments.seed, out=train_dir)
    pile = LoadScenario(name_or_file="cu-cual", overrides=(
        "{dataset: {test_fraction: 0.0, pieces_per_image: [20, 20]}}"))
    GenerateDataset(pile, scenario_name="cu-cual", images=1, seed=arguments.seed + 1,
                    out=pile_dir)

    shutil.rmtree(label_dir, ignore_errors=True)
    (label_dir / "images").mkdir(parents=True)
    train = LoadCocoSplit(train_dir, "train")
    for labeled in train.images:
        shutil.copy(labeled.path, label_dir / "images" / f"train_{labeled.path.name}")
    (pile_image,) = LoadCocoSplit(pile_dir, "train").images
    for copy in ("pile_scratch.png", "pile_auto.png"):
        shutil.copy(pile_image.path, label_dir / "images" / copy)
    store = LabelStore(label_dir, train.classes)
    for labeled in train.images:
        store.Save(f"train_{labeled.path.name}", 0, [
            {"class": i.piece_class, "polygon": MaskPolygon(i.mask), "verified": True}
            for i in labeled.instances])
    truth = [(i.mask, i.piece_class) for i in pile_image.instances]
    width, height = pile_image.width, pile_image.height

    from playwright.sync_api import sync_playwright

    server = MakeServer(LabelingApp(store), "127.0.0.1", 0)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    classes = list(train.classes)
    sessions = {}
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=arguments.chromium,
                                             headless=True, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1600, "height": 1000})
        page.goto(f"http://127.0.0.1:{server.server_address[1]}/")
        page.wait_for_selector("li.image-item")

        started = time.perf_counter()
        page.select_option("#job-kind", arguments.model)
        page.click("#btn-train")
        page.wait_for_selector('li.job[data-status="done"], li.job[data-status="failed"]',
                               timeout=1_800_000)
        if page.get_attribute("li.job", "data-status") != "done":
            raise RuntimeError(f"training failed: {page.inner_text('li.job')}")
        page.click('li.job[data-status="done"] .btn-promote')
        page.wait_for_selector("li.job.active")
        training_seconds = time.perf_counter() - started
        job = store.labels_dir.joinpath("active_model.json").read_text()

        # From scratch.
        scratch = Session("from scratch")
        _Open(page, "pile_scratch.png")
        user = User(page, scratch, classes)
        started = time.perf_counter()
        for mask, piece_class in truth:
            user.Draw(piece_class, MaskPolygon(mask, arguments.vertex_tolerance))
        user.Save()
        scratch.wall_seconds = time.perf_counter() - started
        _Score(scratch, store, "pile_scratch.png", truth)
        sessions["scratch"] = scratch

        # Auto-label, then corrections.
        auto = Session("auto-label + corrections")
        _Open(page, "pile_auto.png")
        user = User(page, auto, classes)
        started = time.perf_counter()
        user.Key("a")
        page.wait_for_function(
            "document.getElementById('status').textContent.startsWith('Auto-labeled')")
        proposals = page.evaluate("window.labeler.instances()")
        covered = set()
        # Judge the largest proposals first: a small one inside a big one stays clickable.
        for proposal in sorted(proposals, key=lambda p: -PolygonMask(
                p["polygon"], width, height).sum()):
            auto.decisions += 1
            mask = PolygonMask(proposal["polygon"], width, height)
            scores = [_Iou(mask, t) if k not in covered else 0.0
                      for k, (t, _) in enumerate(truth)]
            best = int(np.argmax(scores)) if scores else -1
            user.Select(proposal["polygon"], width, height, proposal["id"])
            if best >= 0 and scores[best] >= arguments.accept_iou:
                if proposal["class"] != truth[best][1]:
                    user.Key(str(classes.index(truth[best][1]) + 1))
                    auto.relabeled += 1
                user.Key("v")
                auto.accepted += 1
                covered.add(best)
            else:
                user.Key("Delete")
                auto.deleted += 1
        for k, (mask, piece_class) in enumerate(truth):
            if k not in covered:
                user.Draw(piece_class, MaskPolygon(mask, arguments.vertex_tolerance))
        user.Save()
        auto.wall_seconds = time.perf_counter() - started
        _Score(auto, store, "pile_auto.png", truth)
        sessions["auto"] = auto
        browser.close()
    server.shutdown()

    report = {"pieces": len(truth), "train_images": len(train.images),
              "model": json.loads(job), "training_wall_seconds": round(training_seconds, 1),
              "vertex_tolerance_px": arguments.vertex_tolerance,
              "accept_iou": arguments.accept_iou,
              "sessions": {key: {**dataclasses.asdict(s), "actions": s.actions,
                                 "estimated_seconds": round(s.estimated_seconds, 1)}
                           for key, s in sessions.items()}}
    (out / "labeling_benchmark.json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"20-piece image ({len(truth)} pieces), model {arguments.model} trained from the "
          f"page on {len(train.images)} images in {training_seconds:.0f} s\n")
    print("| session | user actions | clicks | keys | drawn | accepted (relabeled) | deleted "
          "| est. person time | images/h | scripted wall time | mean IoU | right class |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for s in sessions.values():
        print(f"| {s.name} | {s.actions} | {s.clicks} | {s.keys} | {s.drawn} | "
              f"{s.accepted} ({s.relabeled}) | {s.deleted} | {s.estimated_seconds:.0f} s | "
              f"{3600 / s.estimated_seconds:.1f} | {s.wall_seconds:.1f} s | "
              f"{s.mean_iou:.3f} | {s.right_class}/{s.pieces} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
