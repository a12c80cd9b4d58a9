"""An orthographic top-down heightmap of the tray from the overhead RGB-D view.

Every camera pixel with a valid depth becomes a world point; each heightmap cell keeps the
highest point that falls in it (what a straight-down view sees), with that pixel's colour and
the class of the detection mask it belongs to. Cells no point fell in take their nearest
filled neighbour's values. Heights are measured from the tray floor.

Cell (row i, column j) has its centre at x = c_x + (j - (S - 1) / 2) * s,
y = c_y + (i - (S - 1) / 2) * s: columns run along world +x and rows along world +y, so that
(column, row) is a right-handed frame like (x, y) and a rotation of the arrays is a rotation of
the scene. (Shown as an image, the heightmap is upside down unless drawn with origin "lower".)
"""

import dataclasses
from collections.abc import Sequence

import numpy as np
from scipy import ndimage

from perception.camera_geometry import CameraModel
from perception.detections import Detection
from planning.policies.base import Observation


@dataclasses.dataclass(frozen=True)
class Heightmap:
    """A top-down view of the tray on a square grid of cells (S x S).

    Attributes:
        heights: (S, S) float32, height of the highest seen point above the tray floor, m.
        colors: (S, S, 3) uint8 colour of that point (zeros when there was no RGB image).
        class_masks: (C, S, S) bool, True where the point belongs to a detection of class c.
        instances: (S, S) int32, index of the detection the point belongs to, -1 for none.
        classes: The class of each channel of class_masks.
        center: World (x, y) of the grid's centre, m.
        pixel_size: Side of a cell, m.
    """

    heights: np.ndarray
    colors: np.ndarray
    class_masks: np.ndarray
    instances: np.ndarray
    classes: tuple[str, ...]
    center: tuple[float, float]
    pixel_size: float

    @property
    def size(self) -> int:
        return int(self.heights.shape[0])

    def PixelsToWorld(self, rows: np.ndarray, columns: np.ndarray) -> np.ndarray:
        """World (x, y) (N x 2) of the centres of cells (rows, columns)."""
        middle = (self.size - 1) / 2
        x = self.center[0] + (np.asarray(columns, float) - middle) * self.pixel_size
        y = self.center[1] + (np.asarray(rows, float) - middle) * self.pixel_size
        return np.stack([np.atleast_1d(x), np.atleast_1d(y)], axis=1)

    def WorldToPixels(self, xy: np.ndarray) -> np.ndarray:
        """Continuous (row, column) (N x 2) of world points (N x 2); round for the cell."""
        xy = np.atleast_2d(np.asarray(xy, float))
        middle = (self.size - 1) / 2
        columns = (xy[:, 0] - self.center[0]) / self.pixel_size + middle
        rows = (xy[:, 1] - self.center[1]) / self.pixel_size + middle
        return np.stack([rows, columns], axis=1)

    def ClassAt(self, xy: np.ndarray) -> str | None:
        """The class seen at the cell under xy, else at the nearest cell showing a detection.

        None if no cell shows a detection.
        """
        row, column = np.rint(self.WorldToPixels(xy)[0]).astype(int)
        labelled = self.class_masks.any(axis=0)
        if not labelled.any():
            return None
        if not (0 <= row < self.size and 0 <= column < self.size and labelled[row, column]):
            rows, columns = np.nonzero(labelled)
            nearest = int(np.argmin((rows - row) ** 2 + (columns - column) ** 2))
            row, column = int(rows[nearest]), int(columns[nearest])
        return self.classes[int(np.argmax(self.class_masks[:, row, column]))]


def MakeHeightmap(*, depth_image: np.ndarray, camera: CameraModel,
                  center: tuple[float, float], floor_height: float, size: int,
                  pixel_size: float, classes: Sequence[str],
                  detections: Sequence[Detection] = (),
                  rgb_image: np.ndarray | None = None) -> Heightmap:
    """The heightmap of size x size cells of pixel_size metres centred on center.

    Args:
        depth_image: Depth along the optical axis, m (H x W or H x W x 1); NaN, inf or 0 where
            unknown.
        camera: The camera model that made the images.
        center: World (x, y) of the heightmap's centre, m.
        floor_height: World z of the tray floor, m (height 0).
        size, pixel_size: Cells a side and a cell's side, m.
        classes: The classes, one class_masks channel each; detections of other classes
            count as instances but mark no channel.
        detections: The detector's pieces, masks in the camera image.
        rgb_image: Optional H x W x 3 (or 4) uint8 colour image of the same camera.

    Returns:
        The heightmap.
    """
    depth = np.asarray(depth_image, dtype=float).reshape(depth_image.shape[:2])
    v, u = np.nonzero(np.isfinite(depth) & (depth > 0))
    p_WP = camera.PixelsToWorld(u, v, depth[v, u])
    middle = size / 2
    columns = np.floor((p_WP[:, 0] - center[0]) / pixel_size + middle).astype(np.int64)
    rows = np.floor((p_WP[:, 1] - center[1]) / pixel_size + middle).astype(np.int64)
    inside = (columns >= 0) & (columns < size) & (rows >= 0) & (rows < size)
    cells = rows[inside] * size + columns[inside]
    z = p_WP[inside, 2]
    u, v = u[inside], v[inside]

    # The highest point of each cell: sort by cell, then by height downwards; take the first.
    order = np.lexsort((-z, cells))
    filled_cells, first = np.unique(cells[order], return_index=True)
    top = order[first]
    filled = np.zeros(size * size, bool)
    filled[filled_cells] = True
    source_v = np.zeros(size * size, np.int64)
    source_u = np.zeros(size * size, np.int64)
    heights = np.zeros(size * size, np.float32)
    source_v[filled_cells], source_u[filled_cells] = v[top], u[top]
    heights[filled_cells] = np.maximum(z[top] - floor_height, 0.0)
    if filled.any() and not filled.all():
        # Cells no point fell in take the values of the nearest filled cell.
        _, (near_rows, near_columns) = ndimage.distance_transform_edt(
            ~filled.reshape(size, size), return_indices=True)
        nearest = (near_rows * size + near_columns).ravel()
        source_v, source_u, heights = source_v[nearest], source_u[nearest], heights[nearest]

    image_shape = depth.shape
    instance_image = np.full(image_shape, -1, np.int32)
    for index, detection in enumerate(detections):
        instance_image[np.asarray(detection.mask, bool)] = index
    instances = instance_image[source_v, source_u]
    if not filled.any():
        instances[:] = -1
    classes = tuple(classes)
    class_masks = np.zeros((len(classes), size * size), bool)
    for index, detection in enumerate(detections):
        if detection.piece_class in classes:
            class_masks[classes.index(detection.piece_class)] |= instances == index
    if rgb_image is not None and filled.any():
        colors = np.asarray(rgb_image)[source_v, source_u, :3].astype(np.uint8)
    else:
        colors = np.zeros((size * size, 3), np.uint8)
    return Heightmap(heights=heights.reshape(size, size),
                     colors=colors.reshape(size, size, 3),
                     class_masks=class_masks.reshape(len(classes), size, size),
                     instances=instances.reshape(size, size).astype(np.int32),
                     classes=classes, center=(float(center[0]), float(center[1])),
                     pixel_size=float(pixel_size))


def HeightmapFromObservation(observation: Observation, classes: Sequence[str], size: int,
                             pixel_size: float) -> Heightmap:
    """The heightmap of a policy's observation, centred on its workspace."""
    return MakeHeightmap(depth_image=observation.depth_image, camera=observation.camera,
                         center=observation.workspace.center,
                         floor_height=observation.workspace.floor_height, size=size,
                         pixel_size=pixel_size, classes=classes,
                         detections=observation.detections, rgb_image=observation.rgb_image)
