"""Thin deformed plates (aluminium fin fragments) as closed solids.

A plate is a gridded mid-surface, displaced along its normal by waviness, a fold and crumpling
noise, then thickened into a closed solid: top face, bottom face and a rim around the border.
"""

import dataclasses

import numpy as np

from models.scrap.mesh import ConcatenateMeshes, MakeGridSurface, TriangleMesh


@dataclasses.dataclass(frozen=True)
class PlateDeformation:
    """Out-of-plane deformation of a plate, in normalised plate coordinates (s, r) in [0, 1]^2."""

    # Amplitude of a sinusoidal waviness across the plate (along r) [m].
    wave_amplitude: float
    # Number of wave cycles over the plate's height.
    wave_cycles: float
    # Phase of the wave [rad].
    wave_phase: float
    # Normalised height r where the plate is folded.
    fold_position: float
    # Slope (tan of the fold angle) of the part beyond the fold.
    fold_slope: float
    # Amplitude of the crumpling noise [m].
    crumple_amplitude: float
    # Crumple modes, rows of (cycles along s, cycles along r, phase [rad], weight).
    crumple_modes: tuple[tuple[float, float, float, float], ...]
    # Relative height of the ragged outer edge at each grid column (one value per column).
    edge_profile: tuple[float, ...]


@dataclasses.dataclass(frozen=True)
class PlateSolid:
    """A thickened plate: closed mesh and the corner points its convex hull is built from."""

    # Closed, outward-wound mesh.
    mesh: TriangleMesh
    # Points of the top and bottom faces, shape (2 * columns * rows, 3) [m].
    hull_points: np.ndarray


def PlateOffsets(
    deformation: PlateDeformation,
    normalised_s: np.ndarray,
    normalised_r: np.ndarray,
    height: float,
) -> np.ndarray:
    """Normal displacement [m] of the mid-surface at normalised coordinates (s, r)."""
    wave = deformation.wave_amplitude * np.sin(
        2.0 * np.pi * deformation.wave_cycles * normalised_r + deformation.wave_phase
    )
    fold = (
        deformation.fold_slope * height * np.maximum(normalised_r - deformation.fold_position, 0.0)
    )
    crumple = np.zeros_like(normalised_s)
    total_weight = 0.0
    for along_s, along_r, phase, weight in deformation.crumple_modes:
        crumple += weight * np.sin(
            2.0 * np.pi * (along_s * normalised_s + along_r * normalised_r) + phase
        )
        total_weight += weight * weight
    crumple *= deformation.crumple_amplitude / np.sqrt(max(total_weight, 1e-30))
    return wave + fold + crumple


def _BorderLoop(columns: int, rows: int) -> tuple[np.ndarray, np.ndarray]:
    """(column, row) indices around the grid border, counter-clockwise in (s, r)."""
    column_index = np.concatenate(
        [
            np.arange(columns),
            np.full(rows - 1, columns - 1),
            np.arange(columns - 2, -1, -1),
            np.zeros(rows - 2, dtype=int),
        ]
    )
    row_index = np.concatenate(
        [
            np.zeros(columns, dtype=int),
            np.arange(1, rows),
            np.full(columns - 1, rows - 1),
            np.arange(rows - 2, 0, -1),
        ]
    )
    return column_index, row_index


def BuildPlateSolid(
    mid_surface: np.ndarray, plate_coordinates: np.ndarray, thickness: float
) -> PlateSolid:
    """Thickens a gridded mid-surface into a closed plate.

    The texture is laid once over each face, keeping the aspect ratio, with texture coordinates
    within [0, 1] because renderers may clamp them.

    Args:
        mid_surface: Mid-surface points, shape (columns, rows, 3) [m], columns along s, rows
            along r; the top side faces along dP/ds x dP/dr.
        plate_coordinates: Undeformed in-plane coordinates (s, r) of the grid points, shape
            (columns, rows, 2) [m], for the texture.
        thickness: Plate thickness [m].
    """
    d_ds = np.gradient(mid_surface, axis=0)
    d_dr = np.gradient(mid_surface, axis=1)
    normals = np.cross(d_ds, d_dr)
    normals /= np.linalg.norm(normals, axis=2, keepdims=True)
    top = mid_surface + 0.5 * thickness * normals
    bottom = mid_surface - 0.5 * thickness * normals
    lowest = plate_coordinates.reshape(-1, 2).min(axis=0)
    texture_span = float(np.ptp(plate_coordinates.reshape(-1, 2), axis=0).max())
    face_uvs = (plate_coordinates - lowest) / texture_span
    columns, rows, _ = mid_surface.shape
    loop_columns, loop_rows = _BorderLoop(columns, rows)
    rim = np.stack([top[loop_columns, loop_rows], bottom[loop_columns, loop_rows]])
    loop_u = np.arange(loop_columns.size + 1) / loop_columns.size
    rim_uvs = np.stack(
        np.broadcast_arrays(loop_u[None, :], np.array([0.0, thickness / texture_span])[:, None]),
        axis=2,
    )
    mesh = ConcatenateMeshes(
        [
            MakeGridSurface(top, face_uvs, periodic=False, flip=False),
            MakeGridSurface(bottom, face_uvs, periodic=False, flip=True),
            MakeGridSurface(rim, rim_uvs, periodic=True, flip=False),
        ]
    )
    hull_points = np.concatenate([top.reshape(-1, 3), bottom.reshape(-1, 3)])
    return PlateSolid(mesh=mesh, hull_points=hull_points)


def SamplePlateDeformation(
    rng: np.random.Generator,
    columns: int,
    wave_amplitude_max: float,
    fold_slope_max: float,
    crumple_amplitude_max: float,
    ragged_edge: float,
) -> PlateDeformation:
    """Draws a random plate deformation.

    Args:
        rng: Random source.
        columns: Number of grid columns (length of the ragged edge profile).
        wave_amplitude_max: Largest wave amplitude [m].
        fold_slope_max: Largest fold slope (tan of the fold angle), sign random.
        crumple_amplitude_max: Largest crumple amplitude [m].
        ragged_edge: Largest relative shortening of the outer edge (0 keeps it straight).
    """
    mode_count = int(rng.integers(2, 5))
    crumple_modes = tuple(
        (
            float(rng.uniform(0.3, 1.8)),
            float(rng.uniform(0.3, 1.8)),
            float(rng.uniform(0.0, 2.0 * np.pi)),
            float(rng.uniform(0.3, 1.0)),
        )
        for _ in range(mode_count)
    )
    edge_profile = 1.0 - ragged_edge * rng.uniform(0.0, 1.0, size=columns)
    return PlateDeformation(
        wave_amplitude=float(rng.uniform(0.0, wave_amplitude_max)),
        wave_cycles=float(rng.uniform(0.5, 2.0)),
        wave_phase=float(rng.uniform(0.0, 2.0 * np.pi)),
        fold_position=float(rng.uniform(0.3, 0.8)),
        fold_slope=float(rng.uniform(-fold_slope_max, fold_slope_max)),
        crumple_amplitude=float(rng.uniform(0.0, crumple_amplitude_max)),
        crumple_modes=crumple_modes,
        edge_profile=tuple(float(value) for value in edge_profile),
    )
