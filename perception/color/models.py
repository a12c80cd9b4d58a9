"""The colour classifiers of Table I, their automatic tuning, and saving/loading them.

- ``color``: Alg. 1 exactly. Components from the HSV background filter; a component is the
  positive class (CuAl) when the fraction of its pixels inside the HSV_Al box exceeds epsilon.
  With more than two classes (Al/Cu/brass) each class has a colour box and the largest fraction
  wins, the natural extension of pixel counting.
- ``svm-hsv`` / ``svm-rgb``: lines 5-8 replaced by an RBF SVM on the component's colour
  histogram (HSV or RGB), as the paper's two SVM rows.

Every parameter (kernel, background boxes, HSV_Al, epsilon, SVM C and gamma) is tuned on the
training split by grid search against its ground truth; the tuned values are saved with the
model.
"""

import dataclasses
import json
import pathlib
import pickle

import cv2
import numpy as np

from perception.color.segmentation import (
    FitBackgroundBoxes,
    FitWorkspacePolygon,
    HsvBox,
    Segment,
    SegmentationConfig,
    SmoothImage,
    ToHsv,
    WorkspaceMask,
)
from perception.datasets.coco import CocoSplit, DatasetError, LabeledImage, WriteJsonAtomically
from perception.detections import BoundingBox, Detection
from perception.evaluation.matching import MaskIou

MODEL_FORMAT = "scrapsort-color-model"
MODEL_VERSION = 1
PIXEL_COUNTING = "color"
SVM_HSV = "svm-hsv"
SVM_RGB = "svm-rgb"
COLOR_MODELS = (PIXEL_COUNTING, SVM_HSV, SVM_RGB)
# Class whose pieces carry the tell-tale second material, and that material's colour class.
POSITIVE_CLASS = "CuAl"
# Images used for tuning (a subset of the train split keeps tuning to seconds).
TUNING_IMAGES = 40
# Grid of the segmentation tuner.
KERNEL_SIZES = (5, 7, 9)
BACKGROUND_BOX_COUNTS = (1, 2, 3, 4)
BACKGROUND_PERCENTILES = (98.0, 99.5)
BACKGROUND_MARGINS = (3, 8, 14)
MINIMUM_COMPONENT_PIXELS = (40, 100, 200)
# Grid of the HSV_Al box (aluminium is unsaturated and bright): max saturation, min value.
AL_MAX_SATURATION = (25, 40, 60, 80)
AL_MIN_VALUE = (80, 120, 160)
# Growth of the workspace polygon beyond the labeled pieces, pixels.
WORKSPACE_MARGIN_PIXELS = 6
# Histogram bins per channel of the SVM features.
HISTOGRAM_BINS = 16
SVM_C = (1.0, 10.0, 100.0)
SVM_GAMMA = ("scale", 0.3, 3.0)


@dataclasses.dataclass
class PixelCountingParameters:
    # Binary mode: (negative, positive) classes, the HSV_Al box and epsilon.
    classes: list[str]
    marker_boxes: dict[str, HsvBox]
    epsilon: float = 0.0


@dataclasses.dataclass
class ColorModel:
    """A fitted colour classifier: segmentation plus one of the three component classifiers."""

    kind: str
    classes: list[str]
    segmentation: SegmentationConfig
    pixel_counting: PixelCountingParameters | None = None
    svm: object | None = None  # sklearn estimator (svm-hsv / svm-rgb).
    tuning: dict = dataclasses.field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.kind

    # The colour methods read colour only.
    uses_depth = False

    def Predict(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> list[Detection]:
        hsv, components = Segment(rgb, self.segmentation)
        detections = []
        for mask in components:
            piece_class, score = self._Classify(rgb, hsv, mask)
            detections.append(Detection(mask=mask, piece_class=piece_class, score=score,
                                        box=BoundingBox(mask)))
        return detections

    def _Classify(self, rgb, hsv, mask) -> tuple[str, float]:
        if self.kind == PIXEL_COUNTING:
            return _PixelCountingClass(self.pixel_counting, hsv[mask])
        features = HistogramFeatures(rgb, mask, self.kind)[None, :]
        piece_class = str(self.svm.predict(features)[0])
        # Confidence from the decision margin (sigmoid of the distance to the boundary).
        margin = np.atleast_1d(self.svm.decision_function(features)[0])
        distance = abs(float(margin[0])) if margin.size == 1 else float(
            np.sort(margin)[-1] - np.sort(margin)[-2])
        return piece_class, float(1.0 / (1.0 + np.exp(-distance)))

    def Save(self, path: pathlib.Path) -> None:
        """JSON header (kind, classes, tuned values); the SVM pickled beside it."""
        path = pathlib.Path(path)
        header = {
            "format": MODEL_FORMAT, "version": MODEL_VERSION, "kind": self.kind,
            "classes": self.classes, "segmentation": dataclasses.asdict(self.segmentation),
            "pixel_counting": (dataclasses.asdict(self.pixel_counting)
                               if self.pixel_counting else None),
            "tuning": self.tuning,
        }
        if self.svm is not None:
            svm_path = path.with_suffix(".svm.pkl")
            temporary = svm_path.with_name(f".{svm_path.name}.tmp")
            temporary.write_bytes(pickle.dumps(self.svm))
            temporary.replace(svm_path)
            header["svm_file"] = svm_path.name
        WriteJsonAtomically(path, header)


def LoadColorModel(path: pathlib.Path, expected_classes: tuple[str, ...] | None = None
                   ) -> ColorModel:
    """Loads a saved model; DatasetError (one clear line) if missing, corrupt or mismatched."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: model file is missing")
    try:
        header = json.loads(path.read_text())
        if header.get("format") != MODEL_FORMAT or header.get("version") != MODEL_VERSION:
            raise ValueError("not a scrapsort colour model of this version")
        segmentation = header["segmentation"]
        config = SegmentationConfig(
            kernel_size=int(segmentation["kernel_size"]),
            background=[HsvBox(**box) for box in segmentation["background"]],
            minimum_component_pixels=int(segmentation["minimum_component_pixels"]),
            workspace_polygon=[[int(u), int(v)] for u, v in segmentation["workspace_polygon"]],
        )
        counting = None
        if header.get("pixel_counting"):
            raw = header["pixel_counting"]
            counting = PixelCountingParameters(
                classes=list(raw["classes"]),
                marker_boxes={k: HsvBox(**v) for k, v in raw["marker_boxes"].items()},
                epsilon=float(raw["epsilon"]),
            )
        svm = None
        if header["kind"] in (SVM_HSV, SVM_RGB):
            svm = pickle.loads((path.parent / header["svm_file"]).read_bytes())
            if list(svm.classes_) != sorted(header["classes"]):
                raise ValueError("SVM classes do not match the header")
        model = ColorModel(kind=header["kind"], classes=list(header["classes"]),
                           segmentation=config, pixel_counting=counting, svm=svm,
                           tuning=header.get("tuning", {}))
    except Exception as error:  # noqa: BLE001 - any failure means the file is unusable.
        raise DatasetError(f"{path}: corrupt or unreadable colour model ({error})") from None
    if expected_classes is not None and sorted(model.classes) != sorted(expected_classes):
        raise DatasetError(f"{path}: model classes {model.classes} do not match the dataset's "
                           f"{list(expected_classes)}")
    return model


def _PixelCountingClass(parameters: PixelCountingParameters,
                        pixels_hsv: np.ndarray) -> tuple[str, float]:
    fractions = {
        name: float(box.Contains(pixels_hsv[None, :, :]).mean())
        for name, box in parameters.marker_boxes.items()
    }
    if len(parameters.classes) == 2:
        negative, positive = parameters.classes
        p = fractions[positive]
        # Alg. 1 line 7; the score grows with the distance from the threshold.
        if p > parameters.epsilon:
            return positive, float(0.5 + 0.5 * min(1.0, (p - parameters.epsilon) / 0.2))
        return negative, float(0.5 + 0.5 * min(1.0, (parameters.epsilon - p) / 0.2))
    best = max(fractions, key=fractions.get)
    return best, float(fractions[best])


def HistogramFeatures(rgb: np.ndarray, mask: np.ndarray, kind: str) -> np.ndarray:
    """Normalised per-channel colour histogram of the component's pixels (HSV or RGB)."""
    if kind == SVM_HSV:
        pixels = ToHsv(rgb)[mask].astype(np.float32)
        ranges = (180.0, 256.0, 256.0)
    else:
        pixels = rgb[mask].astype(np.float32)
        ranges = (256.0, 256.0, 256.0)
    histograms = [
        np.histogram(pixels[:, channel], bins=HISTOGRAM_BINS, range=(0.0, ranges[channel]))[0]
        for channel in range(3)
    ]
    features = np.concatenate(histograms).astype(np.float64)
    return features / max(1.0, float(pixels.shape[0]))


# ------------------------------------------------------------------------------ tuning


@dataclasses.dataclass
class _TuningImage:
    rgb: np.ndarray
    truth: LabeledImage
    smoothed_hsv: dict[int, np.ndarray]


def _Matches(components: list[np.ndarray], truth: LabeledImage) -> list[tuple[int, int]]:
    """Greedy one-to-one (component, instance) pairs with mask IoU >= 0.5."""
    pairs = sorted(
        ((MaskIou(c, inst.mask), ci, ti) for ci, c in enumerate(components)
         for ti, inst in enumerate(truth.instances)),
        reverse=True,
    )
    used_c, used_t, matches = set(), set(), []
    for iou, ci, ti in pairs:
        if iou < 0.5:
            break
        if ci not in used_c and ti not in used_t:
            used_c.add(ci)
            used_t.add(ti)
            matches.append((ci, ti))
    return matches


def TuneSegmentation(images: list[_TuningImage], rng: np.random.Generator,
                     workspace_polygon: list[list[int]]) -> tuple[SegmentationConfig, dict]:
    """Grid search of kernel and background boxes maximising instance F1 (IoU >= 0.5)."""
    best, best_score, best_entry = None, -1.0, {}
    for kernel in KERNEL_SIZES:
        background = []
        for image in images:
            covered = np.zeros(image.rgb.shape[:2], bool)
            for instance in image.truth.instances:
                covered |= instance.mask
            covered = cv2.dilate(covered.astype(np.uint8), np.ones((kernel + 4,) * 2, np.uint8))
            inside = WorkspaceMask(covered.shape, workspace_polygon)
            background.append(image.smoothed_hsv[kernel][(covered == 0) & inside])
        pixels = np.concatenate(background)
        for count in BACKGROUND_BOX_COUNTS:
            for percentile in BACKGROUND_PERCENTILES:
                for margin in BACKGROUND_MARGINS:
                    boxes = FitBackgroundBoxes(pixels, count, percentile, margin,
                                               np.random.default_rng(rng.integers(2**31)))
                    config = SegmentationConfig(
                        kernel_size=kernel, background=boxes,
                        minimum_component_pixels=min(MINIMUM_COMPONENT_PIXELS),
                        workspace_polygon=workspace_polygon)
                    for minimum, score in _SegmentationF1(images, config).items():
                        if score > best_score:
                            best = dataclasses.replace(config,
                                                       minimum_component_pixels=minimum)
                            best_score = score
                            best_entry = {"kernel_size": kernel, "boxes": count,
                                          "percentile": percentile, "margin": margin,
                                          "minimum_component_pixels": minimum,
                                          "train_instance_f1": score}
    return best, best_entry


def _SegmentationF1(images: list[_TuningImage], config: SegmentationConfig) -> dict[int, float]:
    """Instance F1 (IoU >= 0.5) of the segmentation for each minimum component size."""
    counts = {minimum: [0, 0, 0] for minimum in MINIMUM_COMPONENT_PIXELS}
    for image in images:
        _, components = Segment(image.rgb, config)
        areas = [int(component.sum()) for component in components]
        for minimum, count in counts.items():
            kept = [c for c, area in zip(components, areas, strict=True) if area >= minimum]
            count[0] += len(_Matches(kept, image.truth))
            count[1] += len(kept)
            count[2] += len(image.truth.instances)
    return {minimum: 2.0 * matched / max(1, predicted + truth)
            for minimum, (matched, predicted, truth) in counts.items()}


def _TrainingSamples(images, config: SegmentationConfig):
    """(rgb, hsv, mask, class) of every component matched to a labeled instance.

    Args:
        images: LabeledImage records (loaded one at a time here).
    """
    samples = []
    for labeled in images:
        rgb = labeled.LoadRgb()
        hsv, components = Segment(rgb, config)
        for ci, ti in _Matches(components, labeled):
            samples.append((rgb, hsv, components[ci], labeled.instances[ti].piece_class))
    return samples


def _LoadTuningImages(train: CocoSplit, count: int, rng) -> list[_TuningImage]:
    chosen = train.images
    if len(chosen) > count:
        chosen = [chosen[i] for i in sorted(rng.choice(len(chosen), count, replace=False))]
    images = []
    for labeled in chosen:
        rgb = labeled.LoadRgb()
        images.append(_TuningImage(
            rgb=rgb, truth=labeled,
            smoothed_hsv={k: ToHsv(SmoothImage(rgb, k)) for k in KERNEL_SIZES},
        ))
    return images


def FitColorModel(kind: str, train: CocoSplit, seed: int = 0) -> ColorModel:
    """Tunes and fits ``kind`` (one of COLOR_MODELS) on the training split."""
    if kind not in COLOR_MODELS:
        raise ValueError(f"unknown colour model {kind!r}")
    rng = np.random.default_rng([seed, 11])
    images = _LoadTuningImages(train, TUNING_IMAGES, rng)
    polygon = FitWorkspacePolygon(
        [instance.mask for labeled in train.images for instance in labeled.instances],
        WORKSPACE_MARGIN_PIXELS)
    segmentation, tuning = TuneSegmentation(images, rng, polygon)
    samples = _TrainingSamples(train.images, segmentation)
    classes = list(train.classes)
    if not samples:
        raise DatasetError(f"{train.path}: no training component matched a labeled piece")
    model = ColorModel(kind=kind, classes=classes, segmentation=segmentation,
                       tuning={"segmentation": tuning, "training_components": len(samples)})
    if kind == PIXEL_COUNTING:
        model.pixel_counting, model.tuning["pixel_counting"] = _TunePixelCounting(
            samples, classes)
    else:
        model.svm, model.tuning["svm"] = _FitSvm(samples, kind, seed)
    return model


def _TunePixelCounting(samples, classes: list[str]):
    labels = [piece_class for *_, piece_class in samples]
    if len(classes) == 2 and POSITIVE_CLASS in classes:
        negative = next(name for name in classes if name != POSITIVE_CLASS)
        best, best_accuracy, best_entry = None, -1.0, {}
        for max_saturation in AL_MAX_SATURATION:
            for min_value in AL_MIN_VALUE:
                box = HsvBox(low=[0, 0, min_value], high=[179, max_saturation, 255])
                fractions = np.array([box.Contains(hsv[mask][None]).mean()
                                      for _, hsv, mask, _ in samples])
                positive = np.array([label == POSITIVE_CLASS for label in labels])
                for epsilon in np.unique(np.concatenate([[0.0], fractions])):
                    predicted = fractions > epsilon
                    accuracy = _BalancedAccuracy(predicted, positive)
                    if accuracy > best_accuracy:
                        best_accuracy = accuracy
                        best = PixelCountingParameters(
                            classes=[negative, POSITIVE_CLASS],
                            marker_boxes={POSITIVE_CLASS: box}, epsilon=float(epsilon))
                        best_entry = {"al_max_saturation": max_saturation,
                                      "al_min_value": min_value, "epsilon": float(epsilon),
                                      "train_balanced_accuracy": float(accuracy)}
        return best, best_entry
    # Several classes: one box per class around the central 80% of its pixels.
    boxes = {}
    for name in classes:
        pixels = np.concatenate([hsv[mask] for _, hsv, mask, label in samples if label == name]
                                or [np.zeros((0, 3), np.uint8)])
        if pixels.shape[0] == 0:
            continue
        low, high = np.percentile(pixels, 10, axis=0), np.percentile(pixels, 90, axis=0)
        boxes[name] = HsvBox(low=[int(v) for v in low], high=[int(v) for v in high])
    parameters = PixelCountingParameters(classes=classes, marker_boxes=boxes)
    predicted = [_PixelCountingClass(parameters, hsv[mask])[0] for _, hsv, mask, _ in samples]
    accuracy = float(np.mean([p == t for p, t in zip(predicted, labels, strict=True)]))
    return parameters, {"train_accuracy": accuracy}


def _BalancedAccuracy(predicted: np.ndarray, positive: np.ndarray) -> float:
    rates = [np.mean(predicted[positive]) if positive.any() else 1.0,
             np.mean(~predicted[~positive]) if (~positive).any() else 1.0]
    return float(np.mean(rates))


def _FitSvm(samples, kind: str, seed: int):
    from sklearn.model_selection import GridSearchCV, StratifiedKFold
    from sklearn.svm import SVC

    features = np.stack([HistogramFeatures(rgb, mask, kind) for rgb, _, mask, _ in samples])
    labels = np.array([label for *_, label in samples])
    folds = min(3, int(min(np.unique(labels, return_counts=True)[1])))
    estimator = SVC(kernel="rbf", class_weight="balanced", random_state=seed)
    if folds < 2:
        estimator.fit(features, labels)
        return estimator, {"C": estimator.C, "gamma": estimator.gamma, "cv": None}
    search = GridSearchCV(estimator, {"C": list(SVM_C), "gamma": list(SVM_GAMMA)},
                          cv=StratifiedKFold(folds, shuffle=True, random_state=seed),
                          scoring="balanced_accuracy")
    search.fit(features, labels)
    return search.best_estimator_, {**search.best_params_,
                                    "cv_balanced_accuracy": float(search.best_score_)}
