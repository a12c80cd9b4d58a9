"""``scrapsort dataset``: seeded, resumable generation of labeled workspace images.

Layout of a dataset folder::

    dataset.json        manifest: arguments, classes, progress, "complete" once finished
    images/NNNNNN.png   RGB images
    depth/NNNNNN.png    depth, uint16 millimetres (0: no return)
    records/NNNNNN.json one record per finished image (instances as RLE, conditions)
    train.json test.json  COCO instance segmentation, written when every image is done

Image ``i`` is a pure function of (scenario, seed, i): its generator is seeded with
``[seed, i]``. A record is written last and atomically, so an image counts as done only when
all its files are; an interrupted run resumes at the first missing record and produces the
same files as an uninterrupted one. The manifest says ``complete`` only after the COCO files
are written.
"""

import dataclasses
import hashlib
import json
import pathlib
import shutil
import sys
import tempfile
from collections.abc import Callable

import numpy as np
import yaml
from pydrake.common.yaml import yaml_dump_typed
from pydrake.geometry import RenderEngineVtkParams

from diagrams.imaging import RenderSettledScene
from diagrams.station import SampleDropPoses, StationLayoutFromScenario
from models.scrap.generator import GenerateScrapPieces
from models.scrap.materials import PieceClasses
from perception.datasets.coco import (
    MANIFEST_FILE_NAME,
    MANIFEST_FORMAT,
    MANIFEST_VERSION,
    BuildCocoDict,
    DatasetError,
    EncodeMask,
    ReadManifest,
    WriteJsonAtomically,
    WritePngAtomically,
)
from perception.datasets.config import SPREAD_OVERLAPPING, SPREAD_SPARSE, SPREAD_TOUCHING
from perception.datasets.randomization import (
    ApplyMotionBlur,
    ApplySensorNoise,
    JitterCameraPose,
    LightParameters,
    SampleAppearance,
    SampleLights,
)
from scrapsort.errors import UserInputError
from scrapsort.scenario import PileConfig, Scenario

# Background colour of the renderer (what lies beyond the table), RGB 0..1.
BACKGROUND_COLOR = (0.25, 0.25, 0.27)
# Radius of the drop region of a "touching" spread per sqrt(piece), in units of the largest
# piece size, and of an "overlapping" heap, m.
TOUCHING_RADIUS_PER_ROOT_PIECE = 0.55
OVERLAPPING_RADIUS = 0.04
# Scenes drawn for one image before giving up (see _GenerateImageWithRetries). Heaps of 14-20
# overlapping pieces fail about one scene in eight, so three in a row came up within a few
# hundred images (`-s14`, image 21, 2026-12-22).
MAX_SCENE_ATTEMPTS = 8


@dataclasses.dataclass(frozen=True)
class DatasetSummary:
    out: pathlib.Path
    images: int
    images_generated_now: int
    instances: dict[str, int]  # Per class, over all images.
    complete: bool


def DatasetClasses(scenario: Scenario) -> tuple[str, ...]:
    """The classes of a dataset: those the scenario's scrap can contain, in canonical order."""
    fractions = scenario.scrap.class_fractions
    return tuple(name for name in PieceClasses.ALL if fractions.get(name, 0.0) > 0.0)


# Scenario fields that only steer episodes (perception, policy, motions, the gripper's servo;
# the arm and gripper are not in the images), not the images. Until 2026-12-17 the gripper's
# fields counted, so the change of its default grip force (c86f3ea) refused every dataset
# made before it.
_NOT_IMAGING_FIELDS = ("perception", "episode", "oracle", "motion", "sleep", "gripper",
                       "max_piece_angular_speed")


def _Fingerprint(scenario: Scenario, images: int, seed: int) -> str:
    fields = yaml.safe_load(yaml_dump_typed(scenario))
    for name in _NOT_IMAGING_FIELDS:
        fields.pop(name, None)
    # The images are made with the dataset's physics, not the episode's. Full hulls (0), as
    # every dataset had before hulls could be capped, hash as they did then.
    dataset = fields["dataset"]
    fields["plant_config"]["time_step"] = dataset.pop("time_step")
    fields["plant_config"]["contact_surface_representation"] = dataset.pop(
        "contact_surface_representation")
    fields["scrap"]["max_hull_vertices"] = dataset.pop("max_hull_vertices")
    if fields["scrap"]["max_hull_vertices"] == 0:
        del fields["scrap"]["max_hull_vertices"]
    text = json.dumps(fields, sort_keys=True) + f"\nimages={images}\nseed={seed}\n"
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _SpreadPile(scenario: Scenario, spread: str, count: int) -> PileConfig:
    center = list(scenario.tray.center)
    if spread == SPREAD_SPARSE:
        return PileConfig(kind="scattered", center=center, drop_height=0.005)
    largest = scenario.scrap.longest_dimension_range[1]
    if spread == SPREAD_TOUCHING:
        radius = TOUCHING_RADIUS_PER_ROOT_PIECE * largest * np.sqrt(count)
        return PileConfig(kind="pile", center=center, radius=float(radius), drop_height=0.005)
    assert spread == SPREAD_OVERLAPPING
    return PileConfig(kind="pile", center=center, radius=OVERLAPPING_RADIUS, drop_height=0.01)


def GenerateImage(scenario: Scenario, seed: int, index: int, work_dir: pathlib.Path,
                  attempt: int = 0) -> dict:
    """Renders image ``index``; returns its arrays and record (not yet written).

    ``attempt`` > 0 redraws the whole scene (after the simulator failed on the previous one).
    """
    config = scenario.dataset
    rng = np.random.default_rng([seed, index] if attempt == 0 else [seed, index, attempt])
    count = int(rng.integers(config.pieces_per_image[0], config.pieces_per_image[1] + 1))
    spread_names = sorted(config.spreads)
    weights = np.array([config.spreads[name] for name in spread_names], dtype=float)
    spread = str(rng.choice(spread_names, p=weights / weights.sum()))
    appearance = SampleAppearance(scenario.scrap.appearance, config.appearance, rng)
    lights = SampleLights(config.lighting, rng)
    layout = StationLayoutFromScenario(scenario)
    X_WCamera = JitterCameraPose(layout.X_WCamera, config.camera_jitter, rng)
    pieces = GenerateScrapPieces(
        dataclasses.replace(scenario.scrap, appearance=appearance,
                            max_hull_vertices=config.max_hull_vertices), count, rng,
        cache_dir=work_dir,
    )
    drop_scenario = dataclasses.replace(
        scenario, random_seed=int(rng.integers(0, 2**31 - 1)),
        pile=_SpreadPile(scenario, spread, count),
    )
    drop_poses = SampleDropPoses(drop_scenario, pieces, layout)
    scene = RenderSettledScene(
        scenario, pieces, drop_poses, X_WCamera,
        RenderEngineVtkParams(lights=LightParameters(lights),
                              default_clear_color=list(BACKGROUND_COLOR)),
        settle_time=config.settle_time, settle_speed=config.settle_speed,
    )
    rgb, blur = ApplyMotionBlur(scene.rgb, config.motion_blur, rng)
    rgb, depth = ApplySensorNoise(rgb, scene.depth, config.noise, rng)
    instances = []
    for piece in pieces:
        mask = scene.label == scene.labels_by_piece[piece.model_name]
        area = int(mask.sum())
        if area < config.minimum_visible_pixels:
            continue
        rows, columns = np.nonzero(mask)
        instances.append({
            "model_name": piece.model_name,
            "piece_class": piece.piece_class,
            "segmentation": EncodeMask(mask),
            "area": area,
            "bbox": [int(columns.min()), int(rows.min()),
                     int(columns.max() - columns.min() + 1), int(rows.max() - rows.min() + 1)],
        })
    conditions = {
        "spread": spread,
        "pieces_dropped": count,
        "appearance": dataclasses.asdict(appearance),
        "lights": [dataclasses.asdict(light) for light in lights],
        "X_WCamera": X_WCamera.GetAsMatrix4().tolist(),
        "motion_blur": blur,
        "settle_time_s": scene.settle_time,
    }
    depth_mm = np.where(np.isfinite(depth), np.clip(np.round(depth * 1000.0), 0, 65535), 0)
    return {"rgb": rgb, "depth_mm": depth_mm.astype(np.uint16), "instances": instances,
            "conditions": conditions}


def GenerateDataset(
    scenario: Scenario,
    *,
    scenario_name: str,
    images: int,
    seed: int,
    out: pathlib.Path,
    progress: Callable[[int, int], None] | None = None,
    on_image_done: Callable[[int], None] | None = None,
) -> DatasetSummary:
    """Generates (or resumes) a dataset into ``out``.

    Args:
        scenario: The scenario; its ``dataset`` section drives the randomization.
        scenario_name: How the scenario was named, recorded in the manifest.
        images: Number of images; the last ``test_fraction`` of them are the test split.
        seed: Dataset seed.
        out: The dataset folder; created, or resumed if it holds a run with the same arguments.
        progress: Called with (images done, images) after each image.
        on_image_done: Called with the index of each image written (tests use it to interrupt).

    Raises:
        UserInputError: ``out`` holds something else (another dataset, or unrelated files).
    """
    out = pathlib.Path(out)
    classes = DatasetClasses(scenario)
    fingerprint = _Fingerprint(scenario, images, seed)
    test_count = int(round(images * scenario.dataset.test_fraction))
    manifest = {
        "format": MANIFEST_FORMAT,
        "version": MANIFEST_VERSION,
        "scenario": scenario_name,
        "fingerprint": fingerprint,
        "seed": seed,
        "images": images,
        "splits": {"train": images - test_count, "test": test_count},
        "classes": list(classes),
        "complete": False,
        "images_done": 0,
    }
    if out.exists() and any(out.iterdir()):
        existing = ReadManifest(out) if (out / MANIFEST_FILE_NAME).exists() else None
        if existing is None:
            raise UserInputError(f"{out} exists and is not a scrapsort dataset; choose another "
                                 "--out")
        if existing.get("fingerprint") != fingerprint:
            raise UserInputError(
                f"{out} holds a dataset made with other arguments (scenario "
                f"'{existing.get('scenario')}', seed {existing.get('seed')}, "
                f"{existing.get('images')} images); choose another --out"
            )
    for name in ("images", "depth", "records"):
        (out / name).mkdir(parents=True, exist_ok=True)
    WriteJsonAtomically(out / MANIFEST_FILE_NAME, {**manifest, "images_done": _DoneCount(out)})

    generated_now = 0
    work_root = pathlib.Path(tempfile.mkdtemp(prefix=".work-", dir=out))
    try:
        for index in range(images):
            record_path = out / "records" / f"{index:06d}.json"
            if record_path.exists():
                continue
            result = _GenerateImageWithRetries(scenario, seed, index, work_root)
            stem = f"{index:06d}.png"
            WritePngAtomically(out / "images" / stem, result["rgb"])
            WritePngAtomically(out / "depth" / stem, result["depth_mm"])
            height, width = result["rgb"].shape[:2]
            WriteJsonAtomically(record_path, {
                "image_id": index + 1,
                "file_name": f"images/{stem}",
                "depth_file_name": f"depth/{stem}",
                "width": width,
                "height": height,
                "split": "train" if index < images - test_count else "test",
                "instances": result["instances"],
                "conditions": result["conditions"],
            })
            generated_now += 1
            done = _DoneCount(out)
            WriteJsonAtomically(out / MANIFEST_FILE_NAME, {**manifest, "images_done": done})
            if progress is not None:
                progress(done, images)
            if on_image_done is not None:
                on_image_done(index)
    finally:
        shutil.rmtree(work_root, ignore_errors=True)

    records = [_ReadRecord(out / "records" / f"{index:06d}.json") for index in range(images)]
    for split in ("train", "test"):
        chosen = [record for record in records if record["split"] == split]
        WriteJsonAtomically(out / f"{split}.json", BuildCocoDict(chosen, classes))
    WriteJsonAtomically(out / MANIFEST_FILE_NAME,
                        {**manifest, "images_done": images, "complete": True})
    counts = {name: 0 for name in classes}
    for record in records:
        for instance in record["instances"]:
            counts[instance["piece_class"]] += 1
    return DatasetSummary(out=out, images=images, images_generated_now=generated_now,
                          instances=counts, complete=True)


def _GenerateImageWithRetries(scenario: Scenario, seed: int, index: int,
                              work_root: pathlib.Path) -> dict:
    """GenerateImage, redrawing the scene if Drake's contact geometry fails on it.

    Drake 1.51's hydroelastic contact can throw on a degenerate intersection of two convex
    hulls (about one scene in several hundred of pieces apart), and a heap of overlapping
    pieces can drive the state non-finite (about one in eight: 17 of 145 scenes of `-s13` and
    `-s14`, 2026-12-22). The scene is then redrawn from a seed derived from (seed, index,
    attempt), so the dataset stays deterministic (an image's first scenes are drawn as
    before); the failures are kept in the image's record.
    """
    failures = []
    for attempt in range(MAX_SCENE_ATTEMPTS):
        work_dir = work_root / f"{index:06d}-{attempt}"
        try:
            result = GenerateImage(scenario, seed, index, work_dir, attempt)
        except RuntimeError as error:
            failures.append(str(error).splitlines()[0][:300])
            print(f"image {index}: simulation failed ({failures[-1]}); redrawing the scene",
                  file=sys.stderr)
            continue
        finally:
            shutil.rmtree(work_dir, ignore_errors=True)
        result["conditions"]["attempt"] = attempt
        result["conditions"]["failed_attempts"] = failures
        return result
    raise RuntimeError(f"image {index}: the simulation failed on {MAX_SCENE_ATTEMPTS} scenes in "
                       f"a row; last error: {failures[-1]}")


def _DoneCount(out: pathlib.Path) -> int:
    return sum(1 for _ in (out / "records").glob("*.json"))


def _ReadRecord(path: pathlib.Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise DatasetError(f"{path}: corrupt image record ({error}); delete it to regenerate "
                           "that image") from None
