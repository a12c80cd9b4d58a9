"""Procedural textures of scrap metal: tinted base colour, oxidation, patina, dirt, roughness.

Textures tile seamlessly (the noise is filtered white noise on a torus) because tube walls wrap
the texture around their circumference.
"""

import dataclasses

import numpy as np

from models.scrap.config import ScrapAppearance
from models.scrap.materials import PATTERN_LAMINATIONS, PATTERN_WINDINGS, Material

# Colour of dirt specks and grime (RGB in 0..1).
DIRT_COLOR = np.array([0.22, 0.18, 0.13])
# Width of the soft edge of oxidation blotches, in standard deviations of the blotch noise.
BLOTCH_EDGE_WIDTH = 0.7
# Texels per wire turn of a coil, and per steel sheet of a lamination stack.
WINDING_PERIOD_TEXELS = 3.0
LAMINATION_PERIOD_TEXELS = 5


@dataclasses.dataclass(frozen=True)
class PieceLook:
    """Appearance of one piece, drawn from the batch appearance."""

    # Multiplicative RGB tint of this piece, shape (3,).
    tint: np.ndarray
    # Oxidation of this piece, 0..1.
    oxidation: float


def SamplePieceLook(appearance: ScrapAppearance, rng: np.random.Generator) -> PieceLook:
    """Draws a piece's tint and oxidation around the batch values."""
    jitter = 1.0 + appearance.tint_jitter * rng.standard_normal(3)
    tint = np.clip(np.asarray(appearance.tint, dtype=float) * jitter, 0.0, None)
    oxidation = appearance.oxidation + appearance.oxidation_spread * rng.standard_normal()
    return PieceLook(tint=tint, oxidation=float(np.clip(oxidation, 0.0, 1.0)))


def SmoothNoise(rng: np.random.Generator, size: int, feature_pixels: float) -> np.ndarray:
    """Tileable Gaussian-filtered white noise, shape (size, size), zero mean and unit std."""
    white = rng.standard_normal((size, size))
    frequencies = np.fft.fftfreq(size)
    squared = frequencies[:, None] ** 2 + frequencies[None, :] ** 2
    gain = np.exp(-2.0 * np.pi**2 * feature_pixels**2 * squared)
    noise = np.real(np.fft.ifft2(np.fft.fft2(white) * gain))
    noise -= noise.mean()
    return noise / max(float(noise.std()), 1e-12)


def _Smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _CoverageMask(noise: np.ndarray, coverage: float) -> np.ndarray:
    """Soft mask, 1 on roughly the ``coverage`` fraction of pixels where ``noise`` is highest."""
    if coverage <= 0.0:
        return np.zeros_like(noise)
    threshold = np.quantile(noise, 1.0 - min(coverage, 1.0))
    return _Smoothstep((noise - threshold) / BLOTCH_EDGE_WIDTH + 0.5)


def SurfacePattern(pattern: str, size: int) -> np.ndarray:
    """Brightness factor (size x size) of a material's surface pattern.

    Texture rows run along a tube and columns around it. Windings are rounded wire turns
    across the coil, a few texels each; laminations are thin dark sheet edges along the stack.
    """
    if pattern == "":
        return np.ones((size, size))
    if pattern == PATTERN_WINDINGS:
        turns = np.abs(np.sin(np.pi * np.arange(size) / WINDING_PERIOD_TEXELS))
        return np.repeat((0.55 + 0.6 * np.sqrt(turns))[:, None], size, axis=1)
    if pattern == PATTERN_LAMINATIONS:
        edges = (np.arange(size) % LAMINATION_PERIOD_TEXELS == 0).astype(float)
        return np.repeat((1.05 - 0.45 * edges)[None, :], size, axis=0)
    raise ValueError(f"unknown surface pattern {pattern!r}")


def _Blend(color: np.ndarray, target: np.ndarray, weight: np.ndarray) -> np.ndarray:
    return color + (target - color) * weight[:, :, None]


def MakeMaterialTexture(
    material: Material,
    look: PieceLook,
    appearance: ScrapAppearance,
    size: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """Renders the texture of one material of a piece.

    Returns:
        RGB image, shape (size, size, 3), uint8.
    """
    tint = look.tint
    color = np.ones((size, size, 1)) * (np.asarray(material.base_color) * tint)
    color = color * SurfacePattern(material.pattern, size)[:, :, None]
    # Roughness: fine grain plus a softer mottling of the brightness.
    grain = 0.18 * SmoothNoise(rng, size, 0.7) + 0.10 * SmoothNoise(rng, size, size / 40.0)
    color = color * (1.0 + appearance.roughness * grain)[:, :, None]
    # Oxidation: tarnish blotches whose coverage and strength grow with the oxidation level.
    blotches = SmoothNoise(rng, size, size / 10.0) + 0.35 * SmoothNoise(rng, size, size / 30.0)
    tarnish = _CoverageMask(blotches, look.oxidation) * (0.35 + 0.55 * look.oxidation)
    color = _Blend(color, np.asarray(material.oxide_color) * tint, tarnish)
    # Patina inside the blotches of strongly oxidised pieces.
    patina_noise = SmoothNoise(rng, size, size / 16.0)
    patina = _CoverageMask(patina_noise, 0.6 * look.oxidation**2) * np.minimum(tarnish * 2.0, 1.0)
    color = _Blend(color, np.asarray(material.patina_color) * tint, 0.8 * patina)
    # Dirt: broad grime plus dark specks.
    grime = _Smoothstep(0.5 + 0.25 * SmoothNoise(rng, size, size / 8.0))
    color = _Blend(color, DIRT_COLOR, 0.35 * appearance.dirt * grime)
    specks = (rng.uniform(size=(size, size)) < 0.03 * appearance.dirt) * rng.uniform(
        0.5, 1.0, size=(size, size)
    )
    softened = 0.5 * specks + 0.125 * sum(
        np.roll(specks, shift, axis) for shift in (-1, 1) for axis in (0, 1)
    )
    color = _Blend(color, DIRT_COLOR * 0.6, np.clip(softened, 0.0, 1.0))
    return np.round(np.clip(color, 0.0, 1.0) * 255.0).astype(np.uint8)
