"""``scrapsort evaluate``: fit (or load) a predictor, score it on a test split, write reports.

Any ``InstancePredictor`` (perception/predictor.py) plugs in; it gets each image's depth
image where it reads one and the dataset has them. ``MakePredictor`` knows the colour models
and Mask R-CNN.
"""

import dataclasses
import pathlib
import time

from perception.color.models import COLOR_MODELS, FitColorModel, LoadColorModel
from perception.datasets.coco import CocoSplit, LoadCocoSplit, WriteJsonAtomically
from perception.evaluation.coco_map import MaskAveragePrecision, PredictionRecord
from perception.evaluation.matching import MatchImage
from perception.evaluation.metrics import ComputeMetrics, Metrics
from perception.predictor import DepthInput, InstancePredictor
from scrapsort.errors import UserInputError

# Mask R-CNN is trained by ``scrapsort train-maskrcnn``; evaluate loads a checkpoint (the
# shipped one unless --load-model names another).
MASK_RCNN = "maskrcnn"
PRECISION_RECALL_NOTE = (
    "Precision = right / predicted as the class, recall = right / truly of the class (standard "
    "definitions; an instance is right when a prediction of its class overlaps it with mask "
    "IoU >= 0.5). The paper's Sec. VI-A words the two the other way round."
)


@dataclasses.dataclass(frozen=True)
class EvaluationReport:
    model: str
    dataset: str
    train_dataset: str
    metrics: Metrics
    mask_map: dict[str, float]
    seconds_per_image: float
    markdown: str

    def ToJson(self) -> dict:
        return {
            "model": self.model, "dataset": self.dataset, "train_dataset": self.train_dataset,
            "images": self.metrics.images, "instances": self.metrics.instances,
            "missed": self.metrics.missed, "spurious": self.metrics.spurious,
            "per_class": {k: dataclasses.asdict(v) for k, v in self.metrics.per_class.items()},
            "confusion": self.metrics.confusion, "mask_map": self.mask_map,
            "seconds_per_image": self.seconds_per_image, "note": PRECISION_RECALL_NOTE,
        }


def MakePredictor(model: str, train: CocoSplit | None, load_model: pathlib.Path | None,
                  classes: tuple[str, ...]) -> InstancePredictor:
    """The named predictor, fitted on ``train`` or loaded from ``load_model``."""
    if model in COLOR_MODELS:
        if load_model is not None:
            predictor = LoadColorModel(load_model, expected_classes=classes)
            if predictor.kind != model:
                raise UserInputError(f"{load_model}: holds a '{predictor.kind}' model, "
                                     f"not '{model}'")
            return predictor
        return FitColorModel(model, train)
    if model == MASK_RCNN:
        from perception.maskrcnn.predictor import MaskRcnnPredictor, ShippedCheckpoint

        return MaskRcnnPredictor.Load(load_model or ShippedCheckpoint(),
                                      expected_classes=tuple(classes))
    raise UserInputError(f"unknown model '{model}' (available: "
                         f"{', '.join((*COLOR_MODELS, MASK_RCNN))})")


def Evaluate(predictor: InstancePredictor,
             test: CocoSplit) -> tuple[Metrics, dict[str, float], float]:
    """Runs ``predictor`` on every test image; returns metrics, mask mAP and s/image."""
    matches, records = [], []
    category_ids = {name: index + 1 for index, name in enumerate(test.classes)}
    started = time.perf_counter()
    for labeled in test.images:
        detections = predictor.Predict(labeled.LoadRgb(), DepthInput(predictor, labeled))
        truth = [(instance.mask, instance.piece_class) for instance in labeled.instances]
        matches.append(MatchImage(truth, [(d.mask, d.piece_class, d.score) for d in detections]))
        records += [PredictionRecord(labeled.image_id, category_ids[d.piece_class], d.mask,
                                     d.score)
                    for d in detections if d.piece_class in category_ids]
    seconds = (time.perf_counter() - started) / max(1, len(test.images))
    return (ComputeMetrics(matches, list(test.classes)),
            MaskAveragePrecision(test.coco, records), seconds)


def MarkdownTable(reports: list[EvaluationReport], focus_class: str | None = None) -> str:
    """Table I's shape: one row per method, precision and recall (of ``focus_class``, or of
    every class), with counts and mask mAP."""
    classes = [focus_class] if focus_class else list(reports[0].metrics.per_class)
    header = "| Method | " + " | ".join(f"{c} precision (%) | {c} recall (%)" for c in classes)
    header += " | missed | spurious | mask mAP |"
    rule = "|---" * (1 + 2 * len(classes) + 3) + "|"
    rows = [header, rule]
    for report in reports:
        cells = []
        for name in classes:
            metric = report.metrics.per_class.get(name)
            for value in ((metric.precision, metric.recall) if metric else (None, None)):
                cells.append("n/a" if value is None else f"{100 * value:.1f}")
        rows.append(f"| {report.model} | " + " | ".join(cells)
                    + f" | {report.metrics.missed} | {report.metrics.spurious}"
                    + f" | {report.mask_map['mAP']:.3f} |")
    return "\n".join(rows)


def RunEvaluation(*, model: str, dataset: pathlib.Path, train_dataset: pathlib.Path | None,
                  out: pathlib.Path | None, load_model: pathlib.Path | None = None,
                  aluminium_check: pathlib.Path | None = None,
                  close_look: pathlib.Path | None = None) -> EvaluationReport:
    """Fits on the train split (of ``train_dataset`` or ``dataset``), scores the test split;
    Mask R-CNN's detections pass the ``close_look`` and its Cu calls the fitted
    ``aluminium_check`` when they are given (a file, or ``shipped``)."""
    for option, value in (("--aluminium-check", aluminium_check), ("--close-look", close_look)):
        if value is not None and model != MASK_RCNN:
            raise UserInputError(f"{option} is for maskrcnn, not '{model}'")
    test = LoadCocoSplit(dataset, "test")
    if not test.images:
        raise UserInputError(f"{dataset}: the test split has no images")
    train_source = train_dataset or dataset
    train = None
    if load_model is None and model != MASK_RCNN:
        train = LoadCocoSplit(train_source, "train")
        if tuple(train.classes) != tuple(test.classes):
            raise UserInputError(f"{train_source} classes {list(train.classes)} differ from "
                                 f"{dataset} classes {list(test.classes)}")
    predictor = MakePredictor(model, train, load_model, test.classes)
    if close_look is not None or aluminium_check is not None:
        from perception.maskrcnn.close_look import WithSecondLooks
        from perception.maskrcnn.predictor import ShippedCheckpoint

        predictor = WithSecondLooks(predictor, load_model or ShippedCheckpoint(),
                                    close_look=str(close_look or ""),
                                    aluminium_check=str(aluminium_check or ""))
        # "maskrcnn+close-look", "maskrcnn+aluminium-check", or both.
        model += "".join(f"+{look}" for look in predictor.name.split("+")[1:])
    metrics, mask_map, seconds = Evaluate(predictor, test)
    # What the model was fitted on: its file when loaded (Mask R-CNN: the shipped checkpoint
    # by default), else the train split's dataset.
    fitted_on = load_model or train_source
    if load_model is None and model.startswith(MASK_RCNN):
        from perception.maskrcnn.predictor import ShippedCheckpoint

        fitted_on = ShippedCheckpoint()
    report = EvaluationReport(model=model, dataset=str(dataset),
                              train_dataset=str(fitted_on), metrics=metrics,
                              mask_map=mask_map, seconds_per_image=seconds, markdown="")
    focus = "CuAl" if "CuAl" in test.classes else None
    markdown = (f"Model `{model}` fitted on `{report.train_dataset}`, tested on `{dataset}` "
                f"({metrics.images} images, {metrics.instances} pieces).\n\n"
                + MarkdownTable([report], focus) + "\n\n"
                + (MarkdownTable([report]) + "\n\n" if focus else "")
                + PRECISION_RECALL_NOTE + "\n")
    report = dataclasses.replace(report, markdown=markdown)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        WriteJsonAtomically(out / f"{model}.json", report.ToJson())
        (out / f"{model}.md").write_text(markdown)
        if hasattr(predictor, "Save") and load_model is None:
            predictor.Save(out / f"{model}.model.json")
    return report
