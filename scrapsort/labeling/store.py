"""The labels of one data folder: per-image JSON files, revisions, polygons, COCO export.

Layout under the data folder ``DIR``:
    images/ (or DIR itself)   the images, PNG or JPEG;
    labels/<stem>.json        one file per labeled image (format below), written atomically;
    labels/classes.json       the class names, fixed when the folder is first labeled;
    labels/coco.json          every saved label as one COCO file (rewritten after each save);
    labels/jobs/<id>/         training jobs (see jobs.py); labels/active_model.json.

A label file holds a revision number that each save increments; a save names the revision it
was based on, and one based on an older revision is refused (another tab saved in between).
"""

import dataclasses
import datetime
import json
import os
import pathlib
import re
import threading

import cv2
import matplotlib.path
import numpy as np

from perception.datasets.coco import MANIFEST_FILE_NAME, DatasetError, WriteJsonAtomically

LABELS_DIR_NAME = "labels"
LABEL_FORMAT = "scrapsort-labels"
LABEL_VERSION = 1
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
# Image names the server accepts: a plain file name, no folders, no leading dot.
SAFE_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,127}$")
DEFAULT_CLASSES = ("Cu", "CuAl")
# Most vertices one polygon may have, and most instances one image may have.
MAX_POLYGON_VERTICES = 5000
MAX_INSTANCES = 500
STATUS_UNLABELED, STATUS_UNVERIFIED, STATUS_LABELED = "unlabeled", "unverified", "labeled"


class LabelError(DatasetError):
    """A request the label store cannot carry out; the message is one line for the user."""


class RevisionConflictError(LabelError):
    """The image was saved by someone else since the client loaded it."""

    def __init__(self, name: str, current: int):
        super().__init__(f"{name} was changed in another tab or by another user (now revision "
                         f"{current}); reload it before saving")
        self.current = current


@dataclasses.dataclass(frozen=True)
class LabelInstance:
    """One labeled piece: a closed polygon in image pixels (x right, y down) and its class."""

    instance_id: int
    piece_class: str
    polygon: tuple[tuple[float, float], ...]
    verified: bool
    source: str  # "manual" or "auto:<model>".
    score: float | None = None

    def ToJson(self) -> dict:
        return {"id": self.instance_id, "class": self.piece_class,
                "polygon": [list(point) for point in self.polygon], "verified": self.verified,
                "source": self.source, "score": self.score}


@dataclasses.dataclass(frozen=True)
class ImageLabels:
    """The saved labels of one image."""

    image: str
    width: int
    height: int
    revision: int  # 0: never saved.
    updated_at: str | None
    instances: tuple[LabelInstance, ...]

    @property
    def status(self) -> str:
        if self.revision == 0:
            return STATUS_UNLABELED
        if any(not instance.verified for instance in self.instances):
            return STATUS_UNVERIFIED
        return STATUS_LABELED

    def ToJson(self) -> dict:
        return {"format": LABEL_FORMAT, "version": LABEL_VERSION, "image": self.image,
                "width": self.width, "height": self.height, "revision": self.revision,
                "updated_at": self.updated_at,
                "instances": [instance.ToJson() for instance in self.instances]}


def UtcNow() -> str:
    return datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def PolygonMask(polygon, width: int, height: int) -> np.ndarray:
    """The (height, width) bool mask of the pixels whose centres lie inside the polygon.

    Pixel (c, r) is the square [c, c + 1] x [r, r + 1] (as the browser canvas draws it), with
    its centre at (c + 0.5, r + 0.5).
    """
    points = np.asarray(polygon, np.float64)
    mask = np.zeros((height, width), bool)
    low = np.maximum(np.floor(points.min(axis=0)).astype(int), 0)
    high = np.minimum(np.ceil(points.max(axis=0)).astype(int), [width, height])
    if (high <= low).any():
        return mask
    columns, rows = np.meshgrid(np.arange(low[0], high[0]), np.arange(low[1], high[1]))
    centres = np.column_stack([columns.ravel() + 0.5, rows.ravel() + 0.5])
    inside = matplotlib.path.Path(points).contains_points(centres)
    mask[low[1]:high[1], low[0]:high[0]] = inside.reshape(columns.shape)
    return mask


def ParseInstances(raw, classes: tuple[str, ...], width: int,
                   height: int) -> tuple[LabelInstance, ...]:
    """Checks a client's instance list; LabelError names the first bad entry."""
    if not isinstance(raw, list) or len(raw) > MAX_INSTANCES:
        raise LabelError(f"instances must be a list of at most {MAX_INSTANCES}")
    instances, seen = [], set()
    for index, entry in enumerate(raw):
        where = f"instance {index + 1}"
        if not isinstance(entry, dict):
            raise LabelError(f"{where}: not an object")
        piece_class = entry.get("class")
        if piece_class not in classes:
            raise LabelError(f"{where}: unknown class {piece_class!r} (classes: "
                             f"{', '.join(classes)})")
        polygon = entry.get("polygon")
        if (not isinstance(polygon, list) or not 3 <= len(polygon) <= MAX_POLYGON_VERTICES):
            raise LabelError(f"{where}: a polygon needs 3 to {MAX_POLYGON_VERTICES} vertices")
        try:
            points = np.asarray(polygon, np.float64)
        except (TypeError, ValueError):
            raise LabelError(f"{where}: vertices must be [x, y] number pairs") from None
        if points.shape != (len(polygon), 2) or not np.isfinite(points).all():
            raise LabelError(f"{where}: vertices must be [x, y] number pairs")
        if (points < 0).any() or (points[:, 0] > width).any() or (points[:, 1] > height).any():
            raise LabelError(f"{where}: a vertex lies outside the {width}x{height} image")
        instance_id = entry.get("id", index + 1)
        if not isinstance(instance_id, int) or instance_id in seen:
            instance_id = max(seen, default=0) + 1
        seen.add(instance_id)
        score = entry.get("score")
        instances.append(LabelInstance(
            instance_id=instance_id, piece_class=piece_class,
            polygon=tuple((round(float(x), 2), round(float(y), 2)) for x, y in points),
            verified=bool(entry.get("verified", False)),
            source=str(entry.get("source", "manual"))[:64],
            score=None if not isinstance(score, int | float) else round(float(score), 4),
        ))
    return tuple(instances)


def _ReadLabelFile(path: pathlib.Path, classes: tuple[str, ...]) -> ImageLabels:
    try:
        data = json.loads(path.read_text())
        if data.get("format") != LABEL_FORMAT or data.get("version") != LABEL_VERSION:
            raise ValueError("not a scrapsort label file of this version")
        width, height = int(data["width"]), int(data["height"])
        instances = ParseInstances(data["instances"], classes, width, height)
        return ImageLabels(image=str(data["image"]), width=width, height=height,
                           revision=int(data["revision"]), updated_at=data.get("updated_at"),
                           instances=instances)
    except LabelError as error:
        raise LabelError(f"{path}: {error}") from None
    except Exception as error:  # noqa: BLE001 - any failure means the file is unusable.
        raise LabelError(f"{path}: corrupt label file ({error})") from None


class LabelStore:
    """The images and labels of one data folder; safe to use from several threads."""

    def __init__(self, data_dir: pathlib.Path, classes: tuple[str, ...] | None = None):
        data_dir = pathlib.Path(data_dir).resolve()
        if not data_dir.is_dir():
            raise LabelError(f"{data_dir}: no such folder")
        self.data_dir = data_dir
        self.images_dir = data_dir / "images" if (data_dir / "images").is_dir() else data_dir
        self.labels_dir = data_dir / LABELS_DIR_NAME
        self.labels_dir.mkdir(exist_ok=True)
        self.classes = self._Classes(classes)
        self._lock = threading.Lock()
        self._sizes: dict[str, tuple[float, int, int]] = {}

    def _Classes(self, requested: tuple[str, ...] | None) -> tuple[str, ...]:
        path = self.labels_dir / "classes.json"
        saved = None
        if path.is_file():
            try:
                saved = tuple(json.loads(path.read_text())["classes"])
            except Exception as error:  # noqa: BLE001
                raise LabelError(f"{path}: corrupt class list ({error})") from None
        manifest = self.data_dir / MANIFEST_FILE_NAME
        from_manifest = None
        if manifest.is_file():
            try:
                from_manifest = tuple(json.loads(manifest.read_text())["classes"])
            except Exception as error:  # noqa: BLE001
                raise LabelError(f"{manifest}: corrupt dataset manifest ({error})") from None
        classes = requested or saved or from_manifest or DEFAULT_CLASSES
        if saved is not None and classes != saved:
            raise LabelError(f"{self.data_dir} is labeled with classes {list(saved)}, not "
                             f"{list(classes)}")
        if len(set(classes)) != len(classes) or not all(
                isinstance(name, str) and SAFE_NAME.match(name) for name in classes):
            raise LabelError(f"classes must be distinct plain names, got {list(classes)}")
        if saved is None:
            WriteJsonAtomically(path, {"classes": list(classes)})
        return classes

    # ---- images ----------------------------------------------------------------------------

    def ImageNames(self) -> list[str]:
        return sorted(path.name for path in self.images_dir.iterdir()
                      if path.suffix.lower() in IMAGE_SUFFIXES and SAFE_NAME.match(path.name)
                      and path.is_file())

    def ImagePath(self, name: str) -> pathlib.Path:
        """The image's path; LabelError for a name that is not one of the folder's images."""
        if not isinstance(name, str) or not SAFE_NAME.match(name) or (
                pathlib.Path(name).suffix.lower() not in IMAGE_SUFFIXES):
            raise LabelError(f"{name!r} is not an image name")
        path = self.images_dir / name
        if not path.is_file():
            raise LabelError(f"no image {name!r} in {self.images_dir}")
        return path

    def ImageSize(self, name: str) -> tuple[int, int]:
        path = self.ImagePath(name)
        mtime = path.stat().st_mtime
        cached = self._sizes.get(name)
        if cached is None or cached[0] != mtime:
            image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            if image is None:
                raise LabelError(f"{path}: not a readable image (corrupt or not an image)")
            cached = (mtime, image.shape[1], image.shape[0])
            self._sizes[name] = cached
        return cached[1], cached[2]

    def LoadRgb(self, name: str) -> np.ndarray:
        image = cv2.imread(str(self.ImagePath(name)), cv2.IMREAD_COLOR)
        if image is None:
            raise LabelError(f"{name}: not a readable image (corrupt or not an image)")
        return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)

    def AddImage(self, name: str, data: bytes) -> str:
        """Writes an uploaded image (checked by decoding it) without replacing any file."""
        if not isinstance(name, str) or not SAFE_NAME.match(name) or (
                pathlib.Path(name).suffix.lower() not in IMAGE_SUFFIXES):
            raise LabelError(f"{name!r}: upload a .png, .jpg or .jpeg file with a plain name")
        decoded = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        if decoded is None:
            raise LabelError(f"{name}: not a readable image")
        path = self.images_dir / name
        with self._lock:
            if path.exists():
                raise LabelError(f"an image named {name!r} already exists")
            temporary = path.with_name(f".{name}.upload")
            with open(temporary, "wb") as stream:
                stream.write(data)
                stream.flush()
                os.fsync(stream.fileno())
            os.replace(temporary, path)
        return name

    # ---- labels ----------------------------------------------------------------------------

    def _LabelPath(self, name: str) -> pathlib.Path:
        return self.labels_dir / f"{pathlib.Path(name).stem}.json"

    def Load(self, name: str) -> ImageLabels:
        width, height = self.ImageSize(name)
        path = self._LabelPath(name)
        if not path.is_file():
            return ImageLabels(image=name, width=width, height=height, revision=0,
                               updated_at=None, instances=())
        return _ReadLabelFile(path, self.classes)

    def Save(self, name: str, base_revision, raw_instances) -> ImageLabels:
        """Saves the image's instances if nobody saved since ``base_revision``."""
        width, height = self.ImageSize(name)
        instances = ParseInstances(raw_instances, self.classes, width, height)
        if not isinstance(base_revision, int):
            raise LabelError("a save must name the revision it is based on")
        with self._lock:
            current = self.Load(name)
            if base_revision != current.revision:
                raise RevisionConflictError(name, current.revision)
            labels = ImageLabels(image=name, width=width, height=height,
                                 revision=current.revision + 1, updated_at=UtcNow(),
                                 instances=instances)
            WriteJsonAtomically(self._LabelPath(name), labels.ToJson())
            self._ExportCoco()
        return labels

    def Summary(self) -> list[dict]:
        summary = []
        for name in self.ImageNames():
            path = self._LabelPath(name)
            if not path.is_file():
                summary.append({"name": name, "status": STATUS_UNLABELED, "instances": 0,
                                "updated_at": None})
                continue
            try:
                labels = _ReadLabelFile(path, self.classes)
            except LabelError as error:
                summary.append({"name": name, "status": "corrupt", "instances": 0,
                                "updated_at": None, "error": str(error)})
                continue
            summary.append({"name": name, "status": labels.status,
                            "instances": len(labels.instances), "updated_at": labels.updated_at})
        return summary

    def VerifiedImages(self) -> list[ImageLabels]:
        """The labels of every image whose instances are all verified (saved at least once)."""
        verified = []
        for name in self.ImageNames():
            path = self._LabelPath(name)
            if path.is_file():
                labels = _ReadLabelFile(path, self.classes)
                if labels.status == STATUS_LABELED:
                    verified.append(labels)
        return verified

    # ---- COCO ------------------------------------------------------------------------------

    def CocoDict(self, labels: list[ImageLabels], relative_to: pathlib.Path) -> dict:
        """The labels as a COCO instance-segmentation dict; file names relative to a folder."""
        category_ids = {name: index + 1 for index, name in enumerate(self.classes)}
        images, annotations = [], []
        for image_id, image_labels in enumerate(labels, start=1):
            images.append({
                "id": image_id, "width": image_labels.width, "height": image_labels.height,
                "file_name": os.path.relpath(self.images_dir / image_labels.image, relative_to),
                "scrapsort": {"revision": image_labels.revision,
                              "updated_at": image_labels.updated_at,
                              "status": image_labels.status},
            })
            for instance in image_labels.instances:
                mask = PolygonMask(instance.polygon, image_labels.width, image_labels.height)
                if not mask.any():
                    continue
                rows, columns = np.nonzero(mask)
                annotations.append({
                    "id": len(annotations) + 1, "image_id": image_id,
                    "category_id": category_ids[instance.piece_class],
                    "segmentation": [[value for point in instance.polygon for value in point]],
                    "area": int(mask.sum()),
                    "bbox": [int(columns.min()), int(rows.min()),
                             int(columns.max() - columns.min() + 1),
                             int(rows.max() - rows.min() + 1)],
                    "iscrowd": 0,
                    "scrapsort": {"verified": instance.verified, "source": instance.source,
                                  "score": instance.score},
                })
        return {"info": {"description": "scrapsort labels"}, "images": images,
                "annotations": annotations,
                "categories": [{"id": category_ids[name], "name": name, "supercategory": "scrap"}
                               for name in self.classes]}

    def _ExportCoco(self) -> None:
        labels = []
        for name in self.ImageNames():
            path = self._LabelPath(name)
            if path.is_file():
                try:
                    labels.append(_ReadLabelFile(path, self.classes))
                except LabelError:
                    continue  # Listed as corrupt in Summary; never exported.
        WriteJsonAtomically(self.labels_dir / "coco.json", self.CocoDict(labels, self.labels_dir))
