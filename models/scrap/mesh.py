"""A small triangle-mesh container and a builder for meshes of gridded parametric surfaces.

Every closed part of a scrap piece is assembled from gridded patches (tube walls, end caps, plate
faces and rims). Patches keep their own vertices, so a closed part may repeat a vertex position
along patch borders and texture seams; that is harmless for rendering and for the divergence
theorem, which only needs the triangles to tile the surface with a consistent outward winding.
"""

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class TriangleMesh:
    """A triangle mesh with per-vertex normals and texture coordinates.

    Triangles are wound counter-clockwise seen from outside (right-hand rule gives the outward
    normal).
    """

    # Vertex positions, shape (N, 3) [m].
    vertices: np.ndarray
    # Unit vertex normals, shape (N, 3).
    normals: np.ndarray
    # Texture coordinates (u, v), shape (N, 2).
    uvs: np.ndarray
    # Vertex indices of the triangles, shape (M, 3), int64.
    faces: np.ndarray

    @property
    def triangle_count(self) -> int:
        """Number of triangles."""
        return int(self.faces.shape[0])


def ConcatenateMeshes(meshes: list[TriangleMesh]) -> TriangleMesh:
    """Returns one mesh holding all triangles of ``meshes``."""
    offsets = np.cumsum([0] + [mesh.vertices.shape[0] for mesh in meshes[:-1]])
    return TriangleMesh(
        vertices=np.concatenate([mesh.vertices for mesh in meshes]),
        normals=np.concatenate([mesh.normals for mesh in meshes]),
        uvs=np.concatenate([mesh.uvs for mesh in meshes]),
        faces=np.concatenate(
            [mesh.faces + offset for mesh, offset in zip(meshes, offsets, strict=True)]
        ),
    )


def TransformMesh(
    mesh: TriangleMesh, rotation: np.ndarray, translation: np.ndarray
) -> TriangleMesh:
    """Returns ``mesh`` with every vertex p mapped to rotation @ p + translation."""
    return TriangleMesh(
        vertices=mesh.vertices @ rotation.T + translation,
        normals=mesh.normals @ rotation.T,
        uvs=mesh.uvs,
        faces=mesh.faces,
    )


def ComputeVertexNormals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Returns area-weighted unit vertex normals of a triangle mesh."""
    corners = vertices[faces]
    face_normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normals = np.zeros_like(vertices)
    for corner in range(3):
        np.add.at(normals, faces[:, corner], face_normals)
    lengths = np.linalg.norm(normals, axis=1, keepdims=True)
    return normals / np.maximum(lengths, 1e-300)


def _GridFaces(index_grid: np.ndarray, wrap: bool) -> np.ndarray:
    """Two triangles per grid cell; normal along d/di x d/dj."""
    next_columns = np.roll(index_grid, -1, axis=1) if wrap else index_grid[:, 1:]
    columns = index_grid if wrap else index_grid[:, :-1]
    a = columns[:-1].ravel()
    b = columns[1:].ravel()
    c = next_columns[1:].ravel()
    d = next_columns[:-1].ravel()
    return np.concatenate([np.stack([a, b, c], axis=1), np.stack([a, c, d], axis=1)])


def MakeGridSurface(
    points: np.ndarray, uvs: np.ndarray, periodic: bool, flip: bool
) -> TriangleMesh:
    """Triangulates a grid of surface points.

    Args:
        points: Surface points, shape (ni, nj, 3).
        uvs: Texture coordinates, shape (ni, nj + 1, 2) when periodic (the extra column is the
            texture seam, usually u = 1) else (ni, nj, 2).
        periodic: Whether column nj - 1 connects back to column 0 (a closed strip).
        flip: Without flip the triangles face along dP/di x dP/dj; with flip, the opposite way.

    Returns:
        The patch as a mesh with area-weighted normals (smooth across the periodic seam).
    """
    rows, columns, _ = points.shape
    welded_index = np.arange(rows * columns).reshape(rows, columns)
    welded_vertices = points.reshape(-1, 3)
    welded_faces = _GridFaces(welded_index, wrap=periodic)
    if flip:
        welded_faces = welded_faces[:, ::-1]
    welded_normals = ComputeVertexNormals(welded_vertices, welded_faces).reshape(rows, columns, 3)
    if periodic:
        points = np.concatenate([points, points[:, :1]], axis=1)
        welded_normals = np.concatenate([welded_normals, welded_normals[:, :1]], axis=1)
        columns += 1
    index_grid = np.arange(rows * columns).reshape(rows, columns)
    faces = _GridFaces(index_grid, wrap=False)
    if flip:
        faces = faces[:, ::-1]
    return TriangleMesh(
        vertices=points.reshape(-1, 3).copy(),
        normals=welded_normals.reshape(-1, 3).copy(),
        uvs=np.asarray(uvs, dtype=float).reshape(-1, 2).copy(),
        faces=faces.astype(np.int64),
    )
