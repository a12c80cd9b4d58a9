"""A second look at the pieces Mask R-CNN calls Cu: aluminium-coloured pixels in the mask.

Most of the network's CuAl mistakes are CuAl pieces it calls Cu, and many of them show a
little aluminium: a grey end or a grey patch of a few percent of the mask. The colour
baseline's test of Alg. 1 (the share of the piece's pixels inside an HSV box for aluminium:
low saturation, high value) finds those, but the baseline has no good masks. This check runs
the same test on the network's masks, after the network's own tray white balance, and turns
a Cu call into CuAl when the share is above a threshold.

The box and the threshold are fitted (``FitAluminiumCheck``) on labelled images: the
threshold is the largest share any piece of Cu that the network called Cu shows there, so on
the fitting images no Cu piece is turned, and the box is the one that then turns the most
CuAl pieces the network called Cu. On a station whose copper shows grey highlights the fit
raises the threshold (or finds no box) by itself. The fit is tied to the checkpoint it was
fitted for.
"""

import dataclasses
import json
import pathlib

import cv2
import numpy as np

from perception.datasets.coco import CocoSplit, DatasetError, WriteJsonAtomically
from perception.detections import Detection
from perception.evaluation.matching import MaskIou
from perception.maskrcnn.model import Mapping, TrayWhiteBalanceGains
from perception.maskrcnn.predictor import MaskRcnnPredictor
from perception.predictor import DepthInput
from scrapsort.run_folders import FileDigest

CHECK_FORMAT = "scrapsort-aluminium-check"
CHECK_VERSION = 1
# The classes the check is for: a call of NEGATIVE_CLASS may become POSITIVE_CLASS.
NEGATIVE_CLASS, POSITIVE_CLASS = "Cu", "CuAl"
# The aluminium boxes the fit tries: HSV saturation at most, value at least (OpenCV scales).
MAX_SATURATIONS = (30, 40, 50, 60, 70)
MIN_VALUES = (80, 100, 120, 140, 160)
# A detection is a labelled piece's when their masks overlap by this IoU (as the evaluation).
MATCH_IOU = 0.5
# The check fitted for the shipped checkpoint (README, Mask R-CNN, the aluminium check).
SHIPPED_CHECK = pathlib.Path(__file__).parent / "weights" / "aluminium_check.json"


def AluminiumCheckPath(name: str) -> pathlib.Path:
    """A check named in a scenario or on a command line: a file, or ``shipped``."""
    return SHIPPED_CHECK if name == "shipped" else pathlib.Path(name)


@dataclasses.dataclass(frozen=True)
class AluminiumCheck:
    """A Cu call becomes CuAl when more than ``min_fraction`` of its mask's pixels (after
    the tray white balance) have HSV saturation <= ``max_saturation`` and value >=
    ``min_value``. ``checkpoint_sha256``: the network it was fitted for (FileDigest)."""

    max_saturation: int
    min_value: int
    min_fraction: float
    checkpoint_sha256: str
    # What the fit saw (counts, the box's CuAl share); for the record only.
    fit: dict = dataclasses.field(default_factory=dict, compare=False)


def _BalancedHsv(rgb: np.ndarray, predictor: MaskRcnnPredictor) -> np.ndarray:
    """The frame in HSV after the white balance the network's input gets (if its config
    asks for one)."""
    rgb = np.ascontiguousarray(rgb[..., :3])
    if predictor.config.white_balance:
        crop = rgb[Mapping(predictor.config, *rgb.shape[:2]).window]
        rgb = np.clip(rgb * TrayWhiteBalanceGains(crop), 0, 255).astype(np.uint8)
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)


def AluminiumFraction(hsv: np.ndarray, mask: np.ndarray, max_saturation: int,
                      min_value: int) -> float:
    """The share of ``mask``'s pixels of ``hsv`` inside the aluminium box (0 for no pixel)."""
    pixels = hsv[mask]
    if not len(pixels):
        return 0.0
    return float(((pixels[:, 1] <= max_saturation) & (pixels[:, 2] >= min_value)).mean())


class AluminiumCheckedPredictor:
    """A Mask R-CNN predictor whose Cu calls pass the aluminium check."""

    def __init__(self, predictor: MaskRcnnPredictor, check: AluminiumCheck):
        missing = {NEGATIVE_CLASS, POSITIVE_CLASS} - set(predictor.classes)
        if missing:
            raise DatasetError(f"the aluminium check needs a network of classes Cu and CuAl, "
                               f"not {predictor.classes}")
        self.predictor, self.check = predictor, check
        self.classes, self.uses_depth = predictor.classes, predictor.uses_depth
        self.name = f"{predictor.name}+aluminium-check"

    def Predict(self, rgb: np.ndarray, depth: np.ndarray | None = None) -> list[Detection]:
        detections = self.predictor.Predict(rgb, depth)
        if not any(d.piece_class == NEGATIVE_CLASS for d in detections):
            return detections
        hsv = _BalancedHsv(rgb, self.predictor)
        return [dataclasses.replace(d, piece_class=POSITIVE_CLASS)
                if d.piece_class == NEGATIVE_CLASS and AluminiumFraction(
                    hsv, d.mask, self.check.max_saturation, self.check.min_value)
                > self.check.min_fraction else d for d in detections]


def _MatchedFractions(predictor: MaskRcnnPredictor, split: CocoSplit) -> list[tuple]:
    """Per detection matched to a labelled piece: (true class, called class, the aluminium
    share for every box of the grid, (len(MAX_SATURATIONS), len(MIN_VALUES)))."""
    rows = []
    for labeled in split.images:
        rgb = labeled.LoadRgb()
        hsv = _BalancedHsv(rgb, predictor)
        for detection in predictor.Predict(rgb, DepthInput(predictor, labeled)):
            ious = [MaskIou(detection.mask, instance.mask) for instance in labeled.instances]
            if not ious or max(ious) < MATCH_IOU:
                continue
            truth = labeled.instances[int(np.argmax(ious))].piece_class
            shares = np.array([[AluminiumFraction(hsv, detection.mask, s, v)
                                for v in MIN_VALUES] for s in MAX_SATURATIONS])
            rows.append((truth, detection.piece_class, shares))
    return rows


def FitAluminiumCheck(predictor: MaskRcnnPredictor, split: CocoSplit,
                      checkpoint: pathlib.Path) -> AluminiumCheck:
    """The box and threshold from ``split``'s labelled images (see the module's note);
    DatasetError when the classes are not Cu and CuAl or no box finds a CuAl piece without
    turning a Cu one."""
    if sorted(split.classes) != sorted((NEGATIVE_CLASS, POSITIVE_CLASS)):
        raise DatasetError(f"the aluminium check is fitted on Cu and CuAl pieces, not "
                           f"{list(split.classes)}")
    rows = _MatchedFractions(predictor, split)
    copper = np.array([s for t, c, s in rows if t == NEGATIVE_CLASS and c == NEGATIVE_CLASS])
    aluminium = np.array([s for t, _, s in rows if t == POSITIVE_CLASS])
    missed = np.array([s for t, c, s in rows if t == POSITIVE_CLASS and c == NEGATIVE_CLASS])
    if not len(copper) or not len(aluminium):
        raise DatasetError("the aluminium check needs Cu and CuAl pieces that the network "
                           "finds in the fitting images")
    thresholds = copper.max(axis=0)
    found = (aluminium > thresholds).sum(axis=0)
    turned = (missed > thresholds).sum(axis=0) if len(missed) else np.zeros_like(found)
    # The most CuAl pieces called Cu turned, then the most CuAl pieces above the threshold.
    s, v = max(np.ndindex(found.shape), key=lambda i: (turned[i], found[i]))
    if found[s, v] == 0:
        raise DatasetError("no aluminium box tells a CuAl piece from every Cu piece in the "
                           "fitting images")
    turned = int(turned[s, v])
    fit = {"images": len(split.images), "cu_called_cu": len(copper),
           "cual": len(aluminium), "cual_above_threshold": int(found[s, v]),
           "cual_called_cu": len(missed), "cual_called_cu_turned": turned}
    return AluminiumCheck(max_saturation=MAX_SATURATIONS[s], min_value=MIN_VALUES[v],
                          min_fraction=float(thresholds[s, v]),
                          checkpoint_sha256=FileDigest(checkpoint, "checkpoint"), fit=fit)


def SaveAluminiumCheck(check: AluminiumCheck, path: pathlib.Path) -> None:
    WriteJsonAtomically(pathlib.Path(path), {"format": CHECK_FORMAT, "version": CHECK_VERSION,
                                             **dataclasses.asdict(check)})


def LoadAluminiumCheck(path: pathlib.Path, checkpoint: pathlib.Path) -> AluminiumCheck:
    """The check saved at ``path``; DatasetError (one line) if it is missing, corrupt, or
    fitted for another checkpoint than ``checkpoint``."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: aluminium check file is missing")
    try:
        data = json.loads(path.read_text())
        if data.get("format") != CHECK_FORMAT or data.get("version") != CHECK_VERSION:
            raise ValueError("not a scrapsort aluminium check of this version")
        check = AluminiumCheck(max_saturation=int(data["max_saturation"]),
                               min_value=int(data["min_value"]),
                               min_fraction=float(data["min_fraction"]),
                               checkpoint_sha256=str(data["checkpoint_sha256"]),
                               fit=dict(data.get("fit", {})))
    except Exception as error:  # noqa: BLE001 - any failure means the file is unusable.
        raise DatasetError(f"{path}: corrupt or unreadable aluminium check ({error})") from None
    if check.checkpoint_sha256 != FileDigest(checkpoint, "checkpoint"):
        raise DatasetError(f"{path}: fitted for another checkpoint than {checkpoint}; fit it "
                           "again with `scrapsort fit-aluminium-check`")
    return check
