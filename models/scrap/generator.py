"""Seeded generation of a batch of scrap pieces as Drake SDFormat models, with a file cache.

A batch is written into ``<cache>/scrap-<key>/`` where the key hashes the config, the seed, the
count, GENERATOR_VERSION and the generator's own source (GENERATOR_SOURCE_DIGEST). A batch is
generated into a temporary folder that is renamed into place only when complete, so an
interrupted run never leaves a folder that looks finished.
"""

import dataclasses
import hashlib
import json
import os
import pathlib
import shutil
import tempfile

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from models.scrap.appearance import MakeMaterialTexture, SamplePieceLook
from models.scrap.body import BuildPieceBody, RehullPieceBody
from models.scrap.config import ScrapConfig, ValidateScrapConfig
from models.scrap.hulls import FALLBACK_SNAP_PITCHES
from models.scrap.materials import MATERIALS, PieceClasses
from models.scrap.pieces import SamplePieceDesign
from models.scrap.writers import (
    SdfContents,
    WriteHullObj,
    WriteMtl,
    WritePng,
    WriteSdf,
    WriteVisualObj,
)

# Edits to this package's sources change the cache key by themselves (GENERATOR_SOURCE_DIGEST);
# bump this for a change from outside them that alters generated files.
GENERATOR_VERSION = "3"
# Environment variable naming the cache root.
CACHE_ENVIRONMENT_VARIABLE = "SCRAPSORT_CACHE"
MANIFEST_FILE_NAME = "manifest.json"


def _SourceDigest() -> str:
    """A digest of this package's Python sources. It is part of the cache key, so any edit to the
    generator makes new batches: a forgotten GENERATOR_VERSION bump (the CuAl wraps, 0fdc617)
    once let episodes load the earlier pieces from the cache."""
    digest = hashlib.sha256()
    for path in sorted(pathlib.Path(__file__).parent.glob("*.py")):
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


GENERATOR_SOURCE_DIGEST = _SourceDigest()
# Target sizes are drawn this fraction of the range away from its ends, so the fitted size
# (within body.SIZE_TOLERANCE) stays inside the range.
SIZE_MARGIN_FRACTION = 0.01
# Shapes drawn for one piece before its size is declared impossible.
MAX_DESIGN_ATTEMPTS = 5


@dataclasses.dataclass(frozen=True)
class ScrapPiece:
    """One generated piece."""

    # Model instance name, e.g. "scrap_007".
    model_name: str
    # Class label: "Cu", "CuAl", "Al" or "brass".
    piece_class: str
    # The SDFormat file of the model (meshes and textures lie next to it).
    sdf_path: pathlib.Path
    # Mass [kg].
    mass: float
    # Longest extent along the body (principal) axes [m].
    longest_dimension: float
    # Half of the smallest extent along the body axes [m], useful for dropping the piece.
    half_height: float


def DefaultCacheDirectory() -> pathlib.Path:
    """``$SCRAPSORT_CACHE`` if set, else ``~/.cache/scrapsort``."""
    configured = os.environ.get(CACHE_ENVIRONMENT_VARIABLE)
    if configured:
        return pathlib.Path(configured)
    return pathlib.Path.home() / ".cache" / "scrapsort"


def _ResolveSeed(rng: np.random.Generator | int) -> int:
    if isinstance(rng, np.random.Generator):
        # Always draw exactly once, so the caller's generator advances the same way whether or
        # not the batch comes from the cache.
        return int(rng.integers(0, 2**63 - 1))
    if isinstance(rng, bool) or not isinstance(rng, int | np.integer):
        raise ValueError(f"rng must be a numpy Generator or a non-negative int, got {rng!r}")
    if rng < 0:
        raise ValueError(f"seed must be non-negative, got {rng}")
    return int(rng)


def _CacheKey(config: ScrapConfig, seed: int, count: int) -> str:
    description = {
        "config": dataclasses.asdict(config),
        "seed": seed,
        "count": count,
        "generator_version": GENERATOR_VERSION,
        "generator_source": GENERATOR_SOURCE_DIGEST,
    }
    text = json.dumps(description, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def AssignClasses(config: ScrapConfig, count: int, rng: np.random.Generator) -> list[str]:
    """Class labels of a batch: proportional to the fractions (largest remainder), shuffled."""
    names = [name for name in PieceClasses.ALL if name in config.class_fractions]
    weights = np.array([config.class_fractions[name] for name in names], dtype=float)
    quotas = count * weights / weights.sum()
    counts = np.floor(quotas).astype(int)
    by_remainder = sorted(range(len(names)), key=lambda index: counts[index] - quotas[index])
    for index in by_remainder[: count - int(counts.sum())]:
        counts[index] += 1
    labels = [name for name, number in zip(names, counts, strict=True) for _ in range(number)]
    return [labels[index] for index in rng.permutation(count)]


def FindLoadDefect(sdf_path: pathlib.Path) -> str | None:
    """Loads the model into a scratch plant; Drake's error message if it fails, else None."""
    plant = MultibodyPlant(time_step=0.001)
    scene_graph = SceneGraph()  # Must outlive the plant's use of it.
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    try:
        Parser(plant).AddModels(str(sdf_path))
    except RuntimeError as error:
        return str(error)
    return None


def _WritePiece(
    folder: pathlib.Path,
    model_name: str,
    piece_class: str,
    config: ScrapConfig,
    piece_seed: np.random.SeedSequence,
) -> dict:
    """Generates one piece into ``folder``; returns its manifest entry."""
    geometry_seed, look_seed = piece_seed.spawn(2)
    geometry_rng = np.random.default_rng(geometry_seed)
    look_rng = np.random.default_rng(look_seed)
    low, high = config.longest_dimension_range
    margin = SIZE_MARGIN_FRACTION * (high - low)
    # A drawn shape may not reach the drawn size (a thick, strongly bent coil's longest extent
    # stops growing with its length); such a draw is replaced by the next one.
    for attempt in range(MAX_DESIGN_ATTEMPTS):
        design = SamplePieceDesign(piece_class, geometry_rng)
        try:
            body = BuildPieceBody(design,
                                  float(geometry_rng.uniform(low + margin, high - margin)),
                                  config.max_hull_vertices or None)
            break
        except ValueError:
            if attempt == MAX_DESIGN_ATTEMPTS - 1:
                raise
    look = SamplePieceLook(config.appearance, look_rng)
    folder.mkdir()
    visuals = []
    for part in body.parts:
        material = MATERIALS[part.material]
        texture = MakeMaterialTexture(
            material, look, config.appearance, config.texture_size, look_rng
        )
        stem = f"visual_{material.name}"
        texture_name = f"texture_{material.name}.png"
        WritePng(folder / texture_name, texture)
        WriteMtl(folder / f"{stem}.mtl", material.name, texture_name)
        WriteVisualObj(folder / f"{stem}.obj", part.mesh, f"{stem}.mtl", material.name)
        visuals.append((stem, f"{stem}.obj"))
    sdf_name = f"{model_name}.sdf"
    # Drake builds each compliant hull's pressure field when the model is loaded; a hull with
    # a sliver face can make a degenerate field element. Such a piece gets coarser hulls.
    for snap_pitch in (None, *FALLBACK_SNAP_PITCHES):
        if snap_pitch is not None:
            body = RehullPieceBody(body, snap_pitch, config.max_hull_vertices or None)
        collisions = []
        for index, hull in enumerate(body.hulls):
            collisions.append(f"collision_{index}.obj")
            WriteHullObj(folder / collisions[-1], hull)
        WriteSdf(
            folder / sdf_name,
            SdfContents(
                model_name=model_name,
                mass=body.mass,
                inertia=body.inertia,
                visuals=tuple(visuals),
                collisions=tuple(collisions),
                friction=config.friction,
                hunt_crossley_dissipation=config.hunt_crossley_dissipation,
                point_contact_stiffness=config.point_contact_stiffness,
                hydroelastic_modulus=config.hydroelastic_modulus,
                hydroelastic_margin=config.hydroelastic_margin,
                rigid_hulls=tuple(material in config.rigid_hydroelastic_materials
                                  for material in body.hull_materials),
            ),
        )
        defect = FindLoadDefect(folder / sdf_name)
        if defect is None:
            break
    else:
        raise RuntimeError(f"{model_name}: Drake cannot load the generated piece: {defect}")
    entry = {
        "model_name": model_name,
        "piece_class": piece_class,
        "sdf": f"{model_name}/{sdf_name}",
        "mass": body.mass,
        "longest_dimension": float(body.extents.max()),
        "half_height": float(0.5 * body.extents.min()),
    }
    sidecar = {
        **entry,
        "sdf": sdf_name,
        "extents": [float(extent) for extent in body.extents],
        "materials": [part.material for part in body.parts],
        "visual_triangles": sum(part.mesh.triangle_count for part in body.parts),
        "hull_vertices": [int(hull.vertices.shape[0]) for hull in body.hulls],
        "generator_version": GENERATOR_VERSION,
    }
    (folder / f"{model_name}.json").write_text(json.dumps(sidecar, indent=2) + "\n")
    return entry


def _GenerateBatch(folder: pathlib.Path, config: ScrapConfig, seed: int, count: int) -> None:
    root_seed = np.random.SeedSequence(seed)
    class_seed, *piece_seeds = root_seed.spawn(count + 1)
    labels = AssignClasses(config, count, np.random.default_rng(class_seed))
    entries = []
    for index, (piece_class, piece_seed) in enumerate(zip(labels, piece_seeds, strict=True)):
        model_name = f"{config.model_name_prefix}_{index:03d}"
        entries.append(
            _WritePiece(folder / model_name, model_name, piece_class, config, piece_seed)
        )
    manifest = {"generator_version": GENERATOR_VERSION,
                "generator_source": GENERATOR_SOURCE_DIGEST, "seed": seed, "pieces": entries}
    (folder / MANIFEST_FILE_NAME).write_text(json.dumps(manifest, indent=2) + "\n")


def _LoadBatch(folder: pathlib.Path) -> list[ScrapPiece]:
    manifest = json.loads((folder / MANIFEST_FILE_NAME).read_text())
    return [
        ScrapPiece(
            model_name=entry["model_name"],
            piece_class=entry["piece_class"],
            sdf_path=folder / entry["sdf"],
            mass=entry["mass"],
            longest_dimension=entry["longest_dimension"],
            half_height=entry["half_height"],
        )
        for entry in manifest["pieces"]
    ]


def GenerateScrapPieces(
    config: ScrapConfig,
    count: int,
    rng: np.random.Generator | int,
    cache_dir: pathlib.Path | None = None,
) -> list[ScrapPiece]:
    """Generates (or loads from the cache) ``count`` scrap pieces.

    Args:
        config: What to generate.
        count: Number of pieces (>= 0).
        rng: A seed, or a generator from which exactly one seed is drawn.
        cache_dir: Cache root; defaults to DefaultCacheDirectory().

    Returns:
        The pieces, named "<prefix>_000" onwards, in order.

    Raises:
        ValueError: If the config, count or seed is invalid.
    """
    ValidateScrapConfig(config)
    if isinstance(count, bool) or not isinstance(count, int | np.integer) or count < 0:
        raise ValueError(f"count must be a non-negative int, got {count!r}")
    count = int(count)
    seed = _ResolveSeed(rng)
    if count == 0:
        return []
    cache_root = pathlib.Path(cache_dir) if cache_dir is not None else DefaultCacheDirectory()
    batch_folder = cache_root / f"scrap-{_CacheKey(config, seed, count)}"
    if (batch_folder / MANIFEST_FILE_NAME).is_file():
        return _LoadBatch(batch_folder)
    cache_root.mkdir(parents=True, exist_ok=True)
    temporary = pathlib.Path(tempfile.mkdtemp(prefix=f".{batch_folder.name}-", dir=cache_root))
    try:
        temporary.chmod(0o755)  # mkdtemp's 0700 would hide a shared cache from other users.
        _GenerateBatch(temporary, config, seed, count)
        if batch_folder.exists() and not (batch_folder / MANIFEST_FILE_NAME).is_file():
            shutil.rmtree(batch_folder)  # Left over from something other than this generator.
        try:
            temporary.rename(batch_folder)
        except OSError:
            if not (batch_folder / MANIFEST_FILE_NAME).is_file():
                raise
            # A concurrent run finished the same batch first; its files are identical.
    finally:
        if temporary.exists():
            shutil.rmtree(temporary, ignore_errors=True)
    return _LoadBatch(batch_folder)
