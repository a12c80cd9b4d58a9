"""Drawn test images for the labeling UI's tests: copper ellipses, some with an aluminium fin."""

import pathlib

import cv2
import numpy as np

COPPER_RGB = (200, 110, 60)
ALUMINIUM_RGB = (185, 190, 195)
BACKGROUND_RGB = (35, 35, 40)


def EllipsePolygon(centre, axes, angle_degrees, vertices=24) -> list[list[float]]:
    """The ellipse as a polygon in pixel coordinates (pixel (c, r) is [c, c+1] x [r, r+1])."""
    t = np.linspace(0, 2 * np.pi, vertices, endpoint=False)
    a = np.radians(angle_degrees)
    x = centre[0] + axes[0] * np.cos(t) * np.cos(a) - axes[1] * np.sin(t) * np.sin(a)
    y = centre[1] + axes[0] * np.cos(t) * np.sin(a) + axes[1] * np.sin(t) * np.cos(a)
    return [[round(float(u), 2), round(float(v), 2)] for u, v in zip(x, y, strict=True)]


def DrawImage(seed: int, width=320, height=240, pieces=4):
    """An RGB image and its pieces as (class, polygon), seeded."""
    rng = np.random.default_rng(seed)
    image = np.empty((height, width, 3), np.uint8)
    image[:] = BACKGROUND_RGB
    truth = []
    for index in range(pieces):
        centre = (40 + 80 * index + rng.uniform(-4, 4), height / 2 + rng.uniform(-60, 60))
        axes = (rng.uniform(20, 26), rng.uniform(9, 12))
        angle = rng.uniform(0, 180)
        polygon = EllipsePolygon(centre, axes, angle)
        points = np.round((np.asarray(polygon) - 0.5) * 16).astype(np.int32)
        cv2.fillPoly(image, [points], COPPER_RGB, lineType=cv2.LINE_8, shift=4)
        piece_class = "CuAl" if index % 2 else "Cu"
        if piece_class == "CuAl":
            fin = EllipsePolygon(centre, (axes[0] * 0.5, axes[1] * 0.6), angle)
            fin_points = np.round((np.asarray(fin) - 0.5) * 16).astype(np.int32)
            cv2.fillPoly(image, [fin_points], ALUMINIUM_RGB, lineType=cv2.LINE_8, shift=4)
        truth.append((piece_class, polygon))
    noise = rng.normal(0, 4, image.shape)
    return np.clip(image + noise, 0, 255).astype(np.uint8), truth


def WriteImages(folder: pathlib.Path, count: int, first_seed: int = 0) -> dict:
    """Writes count drawn images into folder/images; returns {name: truth}."""
    (folder / "images").mkdir(parents=True, exist_ok=True)
    truths = {}
    for index in range(count):
        rgb, truth = DrawImage(first_seed + index)
        name = f"{index:06d}.png"
        cv2.imwrite(str(folder / "images" / name), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        truths[name] = truth
    return truths
