"""Pieces seen by the camera as world point sets, and the geometric checks policies share.

A detection's mask and the depth image give the piece's visible surface as world points; from
them come the grasp point, the local axis to close across, the clearance to other pieces and the
free space the pads need.
"""

import dataclasses

import numpy as np
from scipy.spatial import cKDTree

from perception.camera_geometry import CameraModel
from perception.detections import Detection

# Pieces are sampled to at most this many points, enough at about 1.2 mm per pixel.
MAXIMUM_POINTS_PER_PIECE = 600


@dataclasses.dataclass(frozen=True)
class SeenPiece:
    """A detected piece as world points (N x 3) of its visible surface."""

    detection: Detection
    p_WPoints: np.ndarray

    @property
    def xy(self) -> np.ndarray:
        return self.p_WPoints[:, :2]

    @property
    def centroid_xy(self) -> np.ndarray:
        return self.xy.mean(axis=0)

    @property
    def top_height(self) -> float:
        return float(self.p_WPoints[:, 2].max())


def SeePieces(detections: list[Detection], depth_image: np.ndarray,
              camera: CameraModel) -> list[SeenPiece]:
    """World points of each detection (pixels with no valid depth are dropped)."""
    depth = np.asarray(depth_image, dtype=float).reshape(depth_image.shape[:2])
    pieces = []
    for detection in detections:
        v, u = np.nonzero(detection.mask)
        if len(u) > MAXIMUM_POINTS_PER_PIECE:
            # A regular subsample keeps the result independent of any random state.
            keep = np.linspace(0, len(u) - 1, MAXIMUM_POINTS_PER_PIECE).astype(int)
            u, v = u[keep], v[keep]
        d = depth[v, u]
        valid = np.isfinite(d) & (d > 0)
        if not valid.any():
            continue
        points = camera.PixelsToWorld(u[valid], v[valid], d[valid])
        pieces.append(SeenPiece(detection=detection, p_WPoints=points))
    return pieces


def NearestOtherDistances(pieces: list[SeenPiece]) -> np.ndarray:
    """For each piece, the smallest xy distance from its points to any other piece's, m."""
    distances = np.full(len(pieces), np.inf)
    trees = [cKDTree(piece.xy) for piece in pieces]
    for i, piece in enumerate(pieces):
        for j, tree in enumerate(trees):
            if i != j:
                distance, _ = tree.query(piece.xy, k=1)
                distances[i] = min(distances[i], float(distance.min()))
    return distances


def LocalMajorAxisAngle(xy: np.ndarray, center: np.ndarray, radius: float) -> float:
    """The direction of the largest spread of the points within radius of center, rad."""
    near = xy[np.linalg.norm(xy - center, axis=1) <= radius]
    if len(near) < 3:
        near = xy
    covariance = np.cov((near - near.mean(axis=0)).T)
    eigenvalues, eigenvectors = np.linalg.eigh(covariance)
    major = eigenvectors[:, np.argmax(eigenvalues)]
    return float(np.arctan2(major[1], major[0]))


def PointsInRectangle(xy: np.ndarray, center: np.ndarray, angle: float,
                      half_length: float, half_width: float) -> np.ndarray:
    """Which points lie in the rectangle whose length runs along angle."""
    along = np.array([np.cos(angle), np.sin(angle)])
    across = np.array([-along[1], along[0]])
    offset = xy - center
    return (np.abs(offset @ along) <= half_length) & (np.abs(offset @ across) <= half_width)


def ClusterPieces(pieces: list[SeenPiece], link_distance: float) -> list[list[int]]:
    """Groups pieces closer than link_distance to each other (transitively)."""
    parent = list(range(len(pieces)))

    def Find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    trees = [cKDTree(piece.xy) for piece in pieces]
    for i in range(len(pieces)):
        for j in range(i + 1, len(pieces)):
            distance, _ = trees[j].query(pieces[i].xy, k=1)
            if float(distance.min()) < link_distance:
                parent[Find(i)] = Find(j)
    clusters: dict[int, list[int]] = {}
    for i in range(len(pieces)):
        clusters.setdefault(Find(i), []).append(i)
    return sorted(clusters.values(), key=lambda members: (-len(members), members[0]))


def SeePiecesInWorkspace(detections: list[Detection], depth_image: np.ndarray,
                         camera: CameraModel, workspace, minimum_mask_pixels: int
                         ) -> list[SeenPiece]:
    """The detections of at least ``minimum_mask_pixels`` whose centroid lies on the tray."""
    large = [d for d in detections if d.area >= minimum_mask_pixels]
    return [piece for piece in SeePieces(large, depth_image, camera)
            if workspace.Contains(piece.centroid_xy)[0]]
