"""COCO instance-segmentation files of a dataset: writing, loading and validating them.

Masks are stored as compressed RLE (pycocotools), which round-trips a binary mask exactly.
Loading checks everything a trainer or the evaluation would otherwise trip over later: the
image file exists and decodes, its size matches the record, categories are known, annotations
point at images that exist, and the dataset was finished.
"""

import dataclasses
import json
import pathlib

import cv2
import numpy as np
from pycocotools import mask as mask_utils

from scrapsort.atomic_files import OpenAtomically
from scrapsort.errors import UserInputError

MANIFEST_FILE_NAME = "dataset.json"
MANIFEST_FORMAT = "scrapsort-dataset"
MANIFEST_VERSION = 1
SPLITS = ("train", "test")
# A split of its own to choose a model by, where a dataset has one (a labeling job's).
VALIDATION_SPLIT = "validation"
# Share of a training split's images held out to choose a model by (the best epoch, for Mask
# R-CNN), at least one image: a model is never chosen by its score on the test split it is
# then reported on.
VALIDATION_FRACTION = 0.2


class DatasetError(UserInputError):
    """A dataset file is missing, corrupt or inconsistent (the message names file and record)."""


def EncodeMask(mask: np.ndarray) -> dict:
    """Compressed RLE of a binary (H, W) mask, with ``counts`` as text (JSON-ready)."""
    rle = mask_utils.encode(np.asfortranarray(mask.astype(np.uint8)))
    return {"size": [int(v) for v in rle["size"]], "counts": rle["counts"].decode("ascii")}


def DecodeSegmentation(segmentation, height: int, width: int) -> np.ndarray:
    """The (H, W) bool mask of a COCO segmentation: compressed or plain RLE, or polygons."""
    if isinstance(segmentation, list):
        rles = mask_utils.frPyObjects(segmentation, height, width)
        rle = mask_utils.merge(rles)
    elif isinstance(segmentation.get("counts"), list):
        rle = mask_utils.frPyObjects(segmentation, height, width)
    else:
        counts = segmentation["counts"]
        rle = {"size": segmentation["size"],
               "counts": counts.encode("ascii") if isinstance(counts, str) else counts}
    return mask_utils.decode(rle).astype(bool)


def WriteJsonAtomically(path: pathlib.Path, data) -> None:
    """Writes JSON to a temporary file beside ``path`` and renames it into place."""
    with OpenAtomically(path, "w") as stream:
        json.dump(data, stream, indent=1, sort_keys=True)


def WritePngAtomically(path: pathlib.Path, image: np.ndarray) -> None:
    """Writes an image (RGB uint8, or single-channel uint8/uint16) as PNG, atomically."""
    array = cv2.cvtColor(image, cv2.COLOR_RGB2BGR) if image.ndim == 3 else image
    ok, encoded = cv2.imencode(".png", array)
    if not ok:
        raise RuntimeError(f"could not encode {path}")
    with OpenAtomically(path) as stream:
        stream.write(encoded.tobytes())


@dataclasses.dataclass(frozen=True)
class Instance:
    """One labeled object of an image."""

    mask: np.ndarray  # (H, W) bool.
    piece_class: str
    annotation_id: int


@dataclasses.dataclass(frozen=True)
class LabeledImage:
    """One image of a split with its ground-truth instances."""

    image_id: int
    path: pathlib.Path
    width: int
    height: int
    instances: tuple[Instance, ...]
    # The depth image (uint16 PNG, millimetres, 0 where nothing returned), where the dataset
    # has one (generated datasets do; a labeling job's photographs do not).
    depth_path: pathlib.Path | None = None

    def LoadRgb(self) -> np.ndarray:
        """The image as (H, W, 3) RGB uint8; a corrupt or resized file raises DatasetError."""
        return ReadRgbImage(self.path, self.width, self.height)

    def LoadDepth(self) -> np.ndarray | None:
        """The depth image as (H, W) float32 metres (inf where nothing returned), or None
        where the image has none; a missing, corrupt or resized file raises DatasetError."""
        if self.depth_path is None:
            return None
        return ReadDepthImage(self.depth_path, self.width, self.height)


def ReadRgbImage(path: pathlib.Path, width: int | None = None,
                 height: int | None = None) -> np.ndarray:
    """Reads an RGB image; DatasetError if it is missing, corrupt or not width x height."""
    if not path.is_file():
        raise DatasetError(f"{path}: image file is missing")
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise DatasetError(f"{path}: not a readable image (corrupt or not an image)")
    if width is not None and image.shape[:2] != (height, width):
        raise DatasetError(
            f"{path}: image is {image.shape[1]}x{image.shape[0]}, its record says {width}x{height}"
        )
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def ReadDepthImage(path: pathlib.Path, width: int, height: int) -> np.ndarray:
    """Reads a uint16 millimetre depth PNG as float32 metres, inf where it reads 0;
    DatasetError if it is missing, corrupt, not 16-bit single-channel or not width x height."""
    if not path.is_file():
        raise DatasetError(f"{path}: depth image file is missing")
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise DatasetError(f"{path}: not a readable image (corrupt or not an image)")
    if image.ndim != 2 or image.dtype != np.uint16:
        raise DatasetError(f"{path}: not a 16-bit single-channel depth image")
    if image.shape != (height, width):
        raise DatasetError(f"{path}: depth image is {image.shape[1]}x{image.shape[0]}, its "
                           f"record says {width}x{height}")
    return np.where(image > 0, image.astype(np.float32) / 1000.0, np.inf).astype(np.float32)


@dataclasses.dataclass(frozen=True)
class CocoSplit:
    """A loaded split: the file it came from, the class names and the labeled images."""

    path: pathlib.Path
    classes: tuple[str, ...]
    images: tuple[LabeledImage, ...]
    # The file's COCO dict as read (what pycocotools' COCOeval takes as ground truth).
    coco: dict = dataclasses.field(default_factory=dict, repr=False, compare=False)


def ValidationCount(images: int) -> int:
    """How many of a training split's ``images`` are held out for validation."""
    return max(1, round(VALIDATION_FRACTION * images))


def HoldOutValidation(train: CocoSplit) -> tuple[CocoSplit, CocoSplit]:
    """Splits a training split into the images to fit on and the validation images.

    The validation images are the last ``ValidationCount`` by image id (a generated dataset's
    images are independent draws, so the last ones are as random as any). DatasetError if
    fewer than two images leave nothing to fit on.
    """
    if len(train.images) < 2:
        raise DatasetError(
            f"{train.path}: {len(train.images)} training image(s); at least 2 are needed, one "
            "to fit on and one held out to validate on")
    ordered = sorted(train.images, key=lambda labeled: labeled.image_id)
    count = ValidationCount(len(ordered))
    return _SubSplit(train, ordered[:-count]), _SubSplit(train, ordered[-count:])


def _SubSplit(split: CocoSplit, images: list[LabeledImage]) -> CocoSplit:
    """The part of ``split`` with ``images``, its COCO dict cut to match."""
    ids = {labeled.image_id for labeled in images}
    coco = {**split.coco,
            "images": [r for r in split.coco.get("images", []) if r.get("id") in ids],
            "annotations": [a for a in split.coco.get("annotations", [])
                            if a.get("image_id") in ids]}
    return CocoSplit(path=split.path, classes=split.classes, images=tuple(images), coco=coco)


def MergeSplits(splits: list[CocoSplit]) -> CocoSplit:
    """One split of the images of several, for training on more than one dataset.

    The classes must be the same, in the same order. Image and annotation ids are renumbered
    from 1 in the order given (each dataset numbers its own from 1), so that COCO's mask mAP
    sees every image once; the images keep their files. One split is returned as it is.
    """
    if not splits:
        raise ValueError("MergeSplits needs at least one split")
    if len(splits) == 1:
        return splits[0]
    for split in splits[1:]:
        if split.classes != splits[0].classes:
            raise DatasetError(
                f"{split.path}: classes {', '.join(split.classes)} differ from "
                f"{splits[0].path}'s ({', '.join(splits[0].classes)}); datasets trained on "
                "together need the same classes")
    images, image_records, annotation_records = [], [], []
    for split in splits:
        records = {record.get("id"): record for record in split.coco.get("images", [])}
        annotations = {a.get("id"): a for a in split.coco.get("annotations", [])}
        for labeled in split.images:
            image_id = len(images) + 1
            instances = []
            for instance in labeled.instances:
                annotation_id = len(annotation_records) + 1
                annotation_records.append({**annotations.get(instance.annotation_id, {}),
                                           "id": annotation_id, "image_id": image_id})
                instances.append(dataclasses.replace(instance, annotation_id=annotation_id))
            image_records.append({**records.get(labeled.image_id, {}), "id": image_id})
            images.append(dataclasses.replace(labeled, image_id=image_id,
                                              instances=tuple(instances)))
    coco = {**splits[0].coco, "images": image_records, "annotations": annotation_records}
    return CocoSplit(path=splits[0].path, classes=splits[0].classes, images=tuple(images),
                     coco=coco)


def ReadManifest(dataset_dir: pathlib.Path) -> dict:
    """The dataset's manifest; DatasetError if missing, corrupt or of another format."""
    path = dataset_dir / MANIFEST_FILE_NAME
    if not path.is_file():
        raise DatasetError(f"{path}: no dataset manifest (is {dataset_dir} a scrapsort dataset?)")
    try:
        manifest = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise DatasetError(f"{path}: corrupt manifest ({error})") from None
    if not isinstance(manifest, dict) or manifest.get("format") != MANIFEST_FORMAT:
        raise DatasetError(f"{path}: not a {MANIFEST_FORMAT} manifest")
    return manifest


def LoadCocoSplit(dataset_dir: pathlib.Path, split: str, *,
                  require_complete: bool = True) -> CocoSplit:
    """Loads and checks one split (``train`` or ``test``) of a finished dataset."""
    dataset_dir = pathlib.Path(dataset_dir)
    if require_complete:
        manifest = ReadManifest(dataset_dir)
        if not manifest.get("complete"):
            raise DatasetError(
                f"{dataset_dir}: dataset is incomplete ({manifest.get('images_done', 0)} of "
                f"{manifest.get('images')} images); rerun `scrapsort dataset` with the same "
                "arguments to finish it"
            )
    return LoadCocoFile(dataset_dir / f"{split}.json")


def LoadCocoFile(path: pathlib.Path, known_classes: tuple[str, ...] | None = None) -> CocoSplit:
    """Loads and checks a COCO instance-segmentation file; images resolve beside it."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: COCO file is missing")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise DatasetError(f"{path}: corrupt JSON ({error})") from None
    for key in ("images", "annotations", "categories"):
        if not isinstance(data.get(key), list):
            raise DatasetError(f"{path}: no '{key}' list")
    classes_by_id = {}
    for category in data["categories"]:
        name = category.get("name")
        if known_classes is not None and name not in known_classes:
            raise DatasetError(
                f"{path}: category {category.get('id')} '{name}' is not a known class "
                f"({', '.join(known_classes)})"
            )
        classes_by_id[category.get("id")] = name
    images = {}
    for record in data["images"]:
        try:
            image_id, width, height = record["id"], int(record["width"]), int(record["height"])
            file_name = record["file_name"]
        except (KeyError, TypeError, ValueError):
            raise DatasetError(f"{path}: image record {record!r} lacks id/file_name/size") from None
        depth_name = record.get("depth_file_name")
        images[image_id] = (path.parent / file_name, width, height, [],
                            None if depth_name is None else path.parent / depth_name)
    for annotation in data["annotations"]:
        annotation_id = annotation.get("id")
        image = images.get(annotation.get("image_id"))
        if image is None:
            raise DatasetError(
                f"{path}: annotation {annotation_id} refers to unknown image "
                f"{annotation.get('image_id')}"
            )
        if annotation.get("category_id") not in classes_by_id:
            raise DatasetError(
                f"{path}: annotation {annotation_id} has unknown category "
                f"{annotation.get('category_id')}"
            )
        _, width, height, instances, _ = image
        segmentation = annotation.get("segmentation")
        if isinstance(segmentation, dict) and list(segmentation.get("size", [])) != [height,
                                                                                     width]:
            raise DatasetError(
                f"{path}: annotation {annotation_id} mask size {segmentation.get('size')} does "
                f"not match its image's {height}x{width}"
            )
        try:
            mask = DecodeSegmentation(segmentation, height, width)
        except Exception as error:  # noqa: BLE001 - pycocotools raises assorted types.
            raise DatasetError(f"{path}: annotation {annotation_id}: bad segmentation "
                               f"({error})") from None
        instances.append(Instance(mask=mask, piece_class=classes_by_id[annotation["category_id"]],
                                  annotation_id=annotation_id))
    labeled = tuple(
        LabeledImage(image_id=image_id, path=file_path, width=width, height=height,
                     instances=tuple(instances), depth_path=depth_path)
        for image_id, (file_path, width, height, instances, depth_path)
        in sorted(images.items())
    )
    ordered = tuple(classes_by_id[key] for key in sorted(classes_by_id))
    return CocoSplit(path=path, classes=ordered, images=labeled, coco=data)


def BuildCocoDict(image_records: list[dict], classes: tuple[str, ...]) -> dict:
    """A COCO dict from the per-image records the generator writes (see generate.py)."""
    category_ids = {name: index + 1 for index, name in enumerate(classes)}
    images, annotations = [], []
    for record in image_records:
        images.append({
            "id": record["image_id"],
            "file_name": record["file_name"],
            "width": record["width"],
            "height": record["height"],
            "depth_file_name": record["depth_file_name"],
            "scrapsort": record["conditions"],
        })
        for instance in record["instances"]:
            annotations.append({
                "id": len(annotations) + 1,
                "image_id": record["image_id"],
                "category_id": category_ids[instance["piece_class"]],
                "segmentation": instance["segmentation"],
                "area": instance["area"],
                "bbox": instance["bbox"],
                "iscrowd": 0,
                "scrapsort": {"model_name": instance["model_name"]},
            })
    return {
        "info": {"description": "scrapsort synthetic scrap images"},
        "images": images,
        "annotations": annotations,
        "categories": [{"id": category_ids[name], "name": name, "supercategory": "scrap"}
                       for name in classes],
    }
