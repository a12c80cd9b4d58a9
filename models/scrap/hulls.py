"""Convex collision hulls: closed, outward-wound triangle meshes of point sets."""

import dataclasses

import numpy as np
from scipy.spatial import ConvexHull

# Largest full hull (no ``max_vertices``); a design whose hull has more corners is redrawn.
MAX_HULL_VERTICES = 100
# Points are snapped to a grid of this pitch before the hull is taken, m. Nearly coincident
# corners otherwise make sliver triangles, and Drake's compliant hydroelastic volume mesh of the
# hull (a tetrahedron from each face to the centroid) then has degenerate elements.
HULL_SNAP_PITCH = 2.5e-4
# Coarser pitches tried, in order, when Drake finds a hull's hydroelastic field degenerate.
FALLBACK_SNAP_PITCHES = (5e-4, 1e-3, 2e-3)


@dataclasses.dataclass(frozen=True)
class HullMesh:
    """A convex hull as a triangle mesh."""

    # Hull vertices, shape (N, 3) [m]; only points that are hull corners.
    vertices: np.ndarray
    # Triangles, shape (M, 3), wound counter-clockwise seen from outside.
    faces: np.ndarray


def ComputeConvexHullMesh(points: np.ndarray, snap_pitch: float = HULL_SNAP_PITCH,
                          max_vertices: int | None = None) -> HullMesh:
    """Convex hull of ``points`` with outward-facing triangles.

    With ``max_vertices``, a hull with more corners is replaced by the hull of that many of
    them, chosen by farthest-point sampling (the extremes first, so the piece keeps its extents
    and rests where its full hull would). The simplified hull lies inside the full one.

    Raises:
        ValueError: If the points are degenerate (flat), ``max_vertices`` is under 4, or
            without ``max_vertices`` the hull has more than MAX_HULL_VERTICES corners.
    """
    if max_vertices is not None and max_vertices < 4:
        raise ValueError(f"a convex hull needs at least 4 vertices, got max {max_vertices}")
    points = np.unique(np.round(np.asarray(points, dtype=float) / snap_pitch), axis=0)
    points = points * snap_pitch
    hull = ConvexHull(points)
    corner_indices = np.sort(hull.vertices)
    if max_vertices is None and corner_indices.size > MAX_HULL_VERTICES:
        raise ValueError(
            f"convex hull has {corner_indices.size} vertices, more than {MAX_HULL_VERTICES}"
        )
    if max_vertices is not None and corner_indices.size > max_vertices:
        corners = points[corner_indices]
        hull = ConvexHull(corners[_FarthestPointSample(corners, max_vertices)])
        points = hull.points
        corner_indices = np.sort(hull.vertices)
    remap = np.full(points.shape[0], -1, dtype=np.int64)
    remap[corner_indices] = np.arange(corner_indices.size)
    faces = remap[hull.simplices]
    vertices = points[corner_indices]
    corners = vertices[faces]
    face_normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    # Wind every triangle so that the hull's centroid lies behind it.
    centroid = vertices.mean(axis=0)
    inward = np.einsum("ij,ij->i", face_normals, corners[:, 0] - centroid) < 0.0
    faces[inward] = faces[inward][:, ::-1]
    return HullMesh(vertices=vertices, faces=faces)


def _FarthestPointSample(points: np.ndarray, count: int) -> np.ndarray:
    """Indices of ``count`` points, each the farthest from those chosen before it, starting
    with the point farthest from the centroid (deterministic: ties go to the lowest index)."""
    chosen = [int(np.argmax(np.linalg.norm(points - points.mean(axis=0), axis=1)))]
    distances = np.linalg.norm(points - points[chosen[0]], axis=1)
    while len(chosen) < count:
        chosen.append(int(np.argmax(distances)))
        distances = np.minimum(distances, np.linalg.norm(points - points[chosen[-1]], axis=1))
    return np.sort(chosen)
