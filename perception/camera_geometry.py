"""Pinhole geometry of the overhead camera: pixels and depths to world points and back."""

import dataclasses

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.sensors import CameraInfo


@dataclasses.dataclass(frozen=True)
class CameraModel:
    """The camera's intrinsics and its pose X_WC (C: z forward, x right, y down)."""

    intrinsics: CameraInfo
    X_WC: RigidTransform

    def PixelsToWorld(self, u: np.ndarray, v: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """World points (N x 3) of pixels (u, v) at depths along the optical axis (m)."""
        info = self.intrinsics
        p_CP = np.stack(
            [
                (np.asarray(u, float) - info.center_x()) * depth / info.focal_x(),
                (np.asarray(v, float) - info.center_y()) * depth / info.focal_y(),
                np.asarray(depth, float),
            ]
        )
        return (self.X_WC.multiply(p_CP)).T

    def WorldToPixels(self, p_WP: np.ndarray) -> np.ndarray:
        """Pixel coordinates (N x 2) of world points (N x 3)."""
        p_CP = self.X_WC.inverse().multiply(np.atleast_2d(p_WP).T)
        info = self.intrinsics
        u = info.focal_x() * p_CP[0] / p_CP[2] + info.center_x()
        v = info.focal_y() * p_CP[1] / p_CP[2] + info.center_y()
        return np.stack([u, v], axis=1)

    def MetersPerPixelAt(self, depth: float) -> float:
        """The size of one pixel on a plane facing the camera at this depth, m."""
        return depth / self.intrinsics.focal_x()
