"""The dataset section of a scenario: image counts, spreads and domain randomization.

Loaded with ``pydrake.common.yaml.yaml_load_typed`` as part of the Scenario, so every field is
a plain type with a default. Ranges are ``[min, max]`` and are drawn uniformly per image.
"""

import dataclasses
import math

from models.scrap.config import ValidateHullVertexCap

# How the pieces of one image are spread over the tray.
SPREAD_SPARSE = "sparse"  # Scattered over the whole tray, apart from each other.
SPREAD_TOUCHING = "touching"  # One layer, packed close so that pieces touch.
SPREAD_OVERLAPPING = "overlapping"  # A heap: pieces lie on each other.
SPREADS = (SPREAD_SPARSE, SPREAD_TOUCHING, SPREAD_OVERLAPPING)


@dataclasses.dataclass
class LightingRandomization:
    # Number of lights, [min, max] (integers, inclusive).
    light_count: list[int] = dataclasses.field(default_factory=lambda: [1, 2])
    # Total intensity of all lights together (1 = Drake's default headlight).
    intensity: list[float] = dataclasses.field(default_factory=lambda: [0.85, 1.15])
    # Correlated colour temperature of each light, kelvin (daylight ~6500 K).
    color_temperature: list[float] = dataclasses.field(default_factory=lambda: [5000.0, 6500.0])
    # Largest tilt of a light's direction away from straight down, degrees.
    max_tilt_degrees: float = 25.0


@dataclasses.dataclass
class AppearanceRandomization:
    # Batch oxidation, dirt and roughness (see ScrapAppearance), drawn per image.
    oxidation: list[float] = dataclasses.field(default_factory=lambda: [0.15, 0.4])
    dirt: list[float] = dataclasses.field(default_factory=lambda: [0.05, 0.3])
    roughness: list[float] = dataclasses.field(default_factory=lambda: [0.3, 0.5])
    # Batch tint: each RGB channel of the tint is drawn from this range.
    tint: list[float] = dataclasses.field(default_factory=lambda: [0.95, 1.05])


@dataclasses.dataclass
class CameraJitter:
    # Standard deviation of the camera position around the scenario's camera, m.
    position_std: float = 0.005
    # Standard deviation of each camera rotation angle (roll, pitch, yaw), degrees.
    rotation_std_degrees: float = 1.0


@dataclasses.dataclass
class SensorNoise:
    # Standard deviation of the additive Gaussian noise on each RGB channel (0..255 scale).
    rgb_std: float = 2.0
    # Standard deviation of the additive Gaussian noise on depth, m.
    depth_std: float = 0.001


@dataclasses.dataclass
class MotionBlur:
    # Probability that an image is taken while the camera sweeps (paper Fig. 9).
    probability: float = 0.0
    # Blur length, pixels, [min, max]; the direction is uniform.
    length_pixels: list[float] = dataclasses.field(default_factory=lambda: [4.0, 14.0])


@dataclasses.dataclass
class DatasetConfig:
    # Number of images when the command line does not say.
    images: int = 140
    # Time step of the imaging plant, s: a drop only has to settle into resting poses (no
    # grasps), so it keeps a coarser step than the episode's ``plant_config.time_step``.
    time_step: float = 0.004
    # Contact surfaces and hull corners of the imaging plant. The images only need resting
    # poses, so they keep the full hulls and triangle surfaces they were made with before the
    # episode's plant took cheaper ones (scrap.max_hull_vertices, plant_config): the shipped
    # detector's dataset regenerates exactly. 0 corners: every corner of each hull.
    contact_surface_representation: str = "triangle"
    max_hull_vertices: int = 0
    # Fraction of the images (the last ones) that form the test split.
    test_fraction: float = 40.0 / 140.0
    # Pieces per image, [min, max] (integers, inclusive).
    pieces_per_image: list[int] = dataclasses.field(default_factory=lambda: [3, 8])
    # Relative frequency of each spread (keys from SPREADS).
    spreads: dict[str, float] = dataclasses.field(
        default_factory=lambda: {SPREAD_SPARSE: 0.4, SPREAD_TOUCHING: 0.3,
                                 SPREAD_OVERLAPPING: 0.3}
    )
    # Longest simulated time to let the dropped pieces settle, s, and the speed under which
    # they count as settled, m/s.
    settle_time: float = 1.5
    settle_speed: float = 0.01
    # Pieces with fewer visible pixels than this get no annotation (hidden under others).
    minimum_visible_pixels: int = 40
    lighting: LightingRandomization = dataclasses.field(default_factory=LightingRandomization)
    appearance: AppearanceRandomization = dataclasses.field(
        default_factory=AppearanceRandomization
    )
    camera_jitter: CameraJitter = dataclasses.field(default_factory=CameraJitter)
    noise: SensorNoise = dataclasses.field(default_factory=SensorNoise)
    motion_blur: MotionBlur = dataclasses.field(default_factory=MotionBlur)


def _Range(name: str, values: list, *, low: float = -math.inf, high: float = math.inf) -> None:
    if len(values) != 2 or not all(isinstance(v, int | float) and math.isfinite(v)
                                   for v in values):
        raise ValueError(f"{name} must be [min, max] of two finite numbers, got {values!r}")
    if not low <= values[0] <= values[1] <= high:
        raise ValueError(f"{name} must satisfy {low} <= min <= max <= {high}, got {values!r}")


def ValidateDatasetConfig(config: DatasetConfig) -> None:
    """Raises ValueError with a one-line message naming the bad field."""
    if not isinstance(config.images, int) or config.images < 1:
        raise ValueError(f"dataset.images must be a positive integer, got {config.images!r}")
    if not config.time_step > 0:
        raise ValueError(f"dataset.time_step must be positive, got {config.time_step!r}")
    if config.contact_surface_representation not in ("triangle", "polygon"):
        raise ValueError(f"dataset.contact_surface_representation must be triangle or polygon, "
                         f"got {config.contact_surface_representation!r}")
    ValidateHullVertexCap("dataset.max_hull_vertices", config.max_hull_vertices)
    if not 0.0 <= config.test_fraction < 1.0:
        raise ValueError(f"dataset.test_fraction must be in [0, 1), got {config.test_fraction!r}")
    _Range("dataset.pieces_per_image", config.pieces_per_image, low=1, high=40)
    if not config.spreads or sum(config.spreads.values()) <= 0:
        raise ValueError("dataset.spreads needs at least one spread with a weight > 0")
    for name, weight in config.spreads.items():
        if name not in SPREADS:
            raise ValueError(f"dataset.spreads: unknown spread {name!r} (known: {SPREADS})")
        if weight < 0:
            raise ValueError(f"dataset.spreads[{name!r}] is negative: {weight!r}")
    if config.settle_time <= 0 or config.settle_speed <= 0:
        raise ValueError("dataset.settle_time and dataset.settle_speed must be positive")
    lighting = config.lighting
    _Range("dataset.lighting.light_count", lighting.light_count, low=1, high=8)
    _Range("dataset.lighting.intensity", lighting.intensity, low=0.0)
    _Range("dataset.lighting.color_temperature", lighting.color_temperature,
           low=1000.0, high=40000.0)
    if not 0.0 <= lighting.max_tilt_degrees < 90.0:
        raise ValueError("dataset.lighting.max_tilt_degrees must be in [0, 90)")
    appearance = config.appearance
    for name in ("oxidation", "dirt", "roughness"):
        _Range(f"dataset.appearance.{name}", getattr(appearance, name), low=0.0, high=1.0)
    _Range("dataset.appearance.tint", appearance.tint, low=0.0)
    if config.camera_jitter.position_std < 0 or config.camera_jitter.rotation_std_degrees < 0:
        raise ValueError("dataset.camera_jitter standard deviations must be non-negative")
    if config.noise.rgb_std < 0 or config.noise.depth_std < 0:
        raise ValueError("dataset.noise standard deviations must be non-negative")
    if not 0.0 <= config.motion_blur.probability <= 1.0:
        raise ValueError("dataset.motion_blur.probability must be in [0, 1]")
    _Range("dataset.motion_blur.length_pixels", config.motion_blur.length_pixels, low=1.0)
