"""Domain randomization of one dataset image: lights, batch look, camera pose, sensor effects.

Every function draws from the generator it is given, so an image is a pure function of the
dataset seed and its index.
"""

import dataclasses

import cv2
import numpy as np
from pydrake.geometry import LightParameter, Rgba
from pydrake.math import RigidTransform, RollPitchYaw

from models.scrap.config import ScrapAppearance
from perception.datasets.config import (
    AppearanceRandomization,
    CameraJitter,
    LightingRandomization,
    MotionBlur,
    SensorNoise,
)


def ColorTemperatureToRgb(kelvin: float) -> np.ndarray:
    """RGB (0..1, brightest channel 1) of a black body at ``kelvin``.

    Planck's law integrated against Gaussian approximations of the sRGB primaries' spectral
    sensitivities (peaks 600, 550, 450 nm); good to a few percent over 1500-15000 K, which is
    what a light's tint needs.
    """
    wavelengths = np.linspace(380e-9, 780e-9, 81)
    h, c, k = 6.62607015e-34, 2.99792458e8, 1.380649e-23
    radiance = 1.0 / (wavelengths**5 * np.expm1(h * c / (wavelengths * k * kelvin)))
    peaks, widths = np.array([600e-9, 550e-9, 450e-9]), np.array([40e-9, 40e-9, 30e-9])
    sensitivity = np.exp(-0.5 * ((wavelengths[None, :] - peaks[:, None]) / widths[:, None]) ** 2)
    rgb = sensitivity @ radiance
    reference = sensitivity @ (
        1.0 / (wavelengths**5 * np.expm1(h * c / (wavelengths * k * 6500.0)))
    )
    rgb = rgb / reference  # 6500 K (daylight) is white.
    return rgb / rgb.max()


@dataclasses.dataclass(frozen=True)
class LightSample:
    """One drawn light, kept for the image's metadata."""

    color: tuple[float, float, float]
    intensity: float
    # Direction the light travels, in the world frame (unit, pointing down).
    direction: tuple[float, float, float]
    color_temperature: float


def SampleLights(config: LightingRandomization, rng: np.random.Generator) -> list[LightSample]:
    """Directional lights from above with random tilt, colour temperature and intensity."""
    count = int(rng.integers(config.light_count[0], config.light_count[1] + 1))
    total = rng.uniform(*config.intensity)
    shares = rng.dirichlet(np.full(count, 4.0)) if count > 1 else np.ones(1)
    lights = []
    for share in shares:
        tilt = np.deg2rad(config.max_tilt_degrees) * np.sqrt(rng.uniform())
        azimuth = rng.uniform(0, 2 * np.pi)
        direction = np.array([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth),
                              -np.cos(tilt)])
        kelvin = rng.uniform(*config.color_temperature)
        lights.append(LightSample(
            color=tuple(float(v) for v in ColorTemperatureToRgb(kelvin)),
            intensity=float(total * share),
            direction=tuple(float(v) for v in direction),
            color_temperature=float(kelvin),
        ))
    return lights


def LightParameters(lights: list[LightSample]) -> list[LightParameter]:
    """The renderer's light parameters of the drawn lights."""
    return [
        LightParameter(
            type="directional",
            color=Rgba(*light.color, 1.0),
            intensity=light.intensity,
            direction=np.array(light.direction),
            frame="world",
        )
        for light in lights
    ]


def SampleAppearance(base: ScrapAppearance, config: AppearanceRandomization,
                     rng: np.random.Generator) -> ScrapAppearance:
    """The batch look of one image: the scenario's appearance with drawn batch values."""
    return dataclasses.replace(
        base,
        tint=[float(rng.uniform(*config.tint)) * channel for channel in base.tint],
        oxidation=float(rng.uniform(*config.oxidation)),
        dirt=float(rng.uniform(*config.dirt)),
        roughness=float(rng.uniform(*config.roughness)),
    )


def JitterCameraPose(X_WC: RigidTransform, config: CameraJitter,
                     rng: np.random.Generator) -> RigidTransform:
    """The camera pose perturbed by a small random rotation (in its own frame) and shift."""
    angles = np.deg2rad(config.rotation_std_degrees) * rng.standard_normal(3)
    shift = config.position_std * rng.standard_normal(3)
    return RigidTransform(
        X_WC.rotation() @ RollPitchYaw(angles).ToRotationMatrix(), X_WC.translation() + shift
    )


def ApplyMotionBlur(rgb: np.ndarray, config: MotionBlur,
                    rng: np.random.Generator) -> tuple[np.ndarray, dict | None]:
    """Linear motion blur (a camera sweeping over the scene) with the configured probability.

    Returns the image and the blur's description (None if not blurred). The labels stay those
    of the middle of the exposure.
    """
    blurred = rng.uniform() < config.probability
    length = float(rng.uniform(*config.length_pixels))
    angle = float(rng.uniform(0, np.pi))
    if not blurred:
        return rgb, None
    size = int(np.ceil(length)) | 1
    kernel = np.zeros((size, size), np.float32)
    center = size // 2
    direction = np.array([np.cos(angle), np.sin(angle)])
    for t in np.linspace(-length / 2, length / 2, 4 * size):
        x, y = np.round(center + t * direction).astype(int)
        kernel[y, x] = 1.0
    kernel /= kernel.sum()
    image = cv2.filter2D(rgb, -1, kernel, borderType=cv2.BORDER_REFLECT)
    return image, {"length_pixels": length, "angle_rad": angle}


def ApplySensorNoise(rgb: np.ndarray, depth: np.ndarray, config: SensorNoise,
                     rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Additive Gaussian noise on colour (clipped to 0..255) and on finite depth values."""
    noisy_rgb = rgb.astype(np.float32) + config.rgb_std * rng.standard_normal(rgb.shape)
    noisy_rgb = np.clip(np.round(noisy_rgb), 0, 255).astype(np.uint8)
    noise = (config.depth_std * rng.standard_normal(depth.shape)).astype(np.float32)
    noisy_depth = np.where(np.isfinite(depth), depth + noise, depth).astype(np.float32)
    return noisy_rgb, noisy_depth
