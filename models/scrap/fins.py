"""Placement of aluminium plates: fin fragments on a tube, and plates of a crumpled clump."""

import dataclasses

import numpy as np

from models.scrap.plates import BuildPlateSolid, PlateDeformation, PlateOffsets, PlateSolid
from models.scrap.tube import EvaluateTubeSections, TubeDesign

# A fin "sticks out" of the tube wall, or is crushed and "wrap"ped part way around the tube
# (the paper's "copper pieces that are partially wrapped in aluminum", its Fig. 2b).
FIN_RADIAL = "radial"
FIN_WRAP = "wrap"
# Gap between a wrap's inner face and the tube wall, beyond the wall's dents [m].
WRAP_GAP = 0.0002
# A fin is at most this fraction of the tube length high, so short pieces stay fittable.
MAX_FIN_HEIGHT_FRACTION = 0.5
# Clump deformation amplitudes are given for a clump of this size and scale with the clump [m].
REFERENCE_CLUMP_SIZE = 0.045


@dataclasses.dataclass(frozen=True)
class FinDesign:
    """A fin fragment attached to a tube, in length-independent parameters."""

    # FIN_RADIAL (sticking out of the wall) or FIN_WRAP (wrapped around the tube).
    mode: str
    # Centre of the fin along the tube, as normalised arc length.
    center: float
    # Width of the fin along the tube, as a fraction of the tube length.
    width_fraction: float
    # Radial: extent of the plate away from its root [m]; capped at MAX_FIN_HEIGHT_FRACTION of
    # the tube length. Wrap: the length over which its deformation (fold) is scaled [m].
    height: float
    # Radial: direction of the fin about the tangent, from the section's major axis [rad].
    # Wrap: where the wrap starts around the tube, from the section's major axis [rad].
    around_angle: float
    # Radial: lean of the plate away from the radial direction [rad].
    lean: float
    # Wrap: angle the wrap covers around the tube [rad]; the ragged edge shortens it per column.
    wrap_angle: float
    # Plate thickness [m].
    thickness: float
    # Out-of-plane deformation.
    deformation: PlateDeformation


@dataclasses.dataclass(frozen=True)
class ClumpPlateDesign:
    """One plate of a crumpled aluminium clump, sized relative to the clump."""

    # Width (along s) as a fraction of the clump size.
    width_fraction: float
    # Height (along r) as a fraction of the clump size.
    height_fraction: float
    # Plate thickness [m].
    thickness: float
    # Rotation of the plate into the clump frame, row-major 3x3.
    rotation: tuple[float, ...]
    # In-plane offset of the plate centre as fractions of the clump size (x, y).
    offset_fraction: tuple[float, float]
    # Offset of the plate centre along the stacking axis z [m].
    stack_offset: float
    # Out-of-plane deformation, amplitudes for a clump of REFERENCE_CLUMP_SIZE.
    deformation: PlateDeformation


def _WallRadius(major_radii, minor_radii, cos_angle, sin_angle) -> np.ndarray:
    """Distance from a section's centre to its elliptic wall, toward angle (cos, sin) from the
    major axis [m]."""
    return major_radii * minor_radii / np.sqrt(
        (minor_radii * cos_angle) ** 2 + (major_radii * sin_angle) ** 2
    )


def _Normalize(vectors: np.ndarray) -> np.ndarray:
    return vectors / np.linalg.norm(vectors, axis=-1, keepdims=True)


def BuildFin(
    fin: FinDesign,
    tube: TubeDesign,
    tube_length: float,
    columns: int,
    rows: int,
) -> PlateSolid:
    """Builds a fin fragment whose root follows the (bent, crushed) tube wall."""
    half_width = 0.5 * fin.width_fraction
    first, last = max(fin.center - half_width, 0.0), min(fin.center + half_width, 1.0)
    arc_lengths = np.linspace(first, last, columns) * tube_length
    sections = EvaluateTubeSections(tube, tube_length, arc_lengths)
    major_radii = sections.major_radii[:, None, None]
    minor_radii = sections.minor_radii[:, None, None]
    # Sink the root into the tube wall so the fin visibly touches the tube.
    embed = min(0.5 * fin.thickness, 0.8 * tube.wall_thickness)
    normalised_s = np.linspace(0.0, 1.0, columns)[:, None] * np.ones((1, rows))
    normalised_r = np.ones((columns, 1)) * np.linspace(0.0, 1.0, rows)[None, :]
    height = min(fin.height, MAX_FIN_HEIGHT_FRACTION * tube_length)
    edge = np.asarray(fin.deformation.edge_profile)[:, None]
    reach = height * edge * normalised_r
    offsets = PlateOffsets(fin.deformation, normalised_s, normalised_r, height)
    centers = sections.centers[:, None, :]
    tangents = sections.tangents[:, None, :]
    major_axes = sections.major_axes[:, None, :]
    minor_axes = sections.minor_axes[:, None, :]
    if fin.mode == FIN_RADIAL:
        cos_angle, sin_angle = np.cos(fin.around_angle), np.sin(fin.around_angle)
        outward = cos_angle * major_axes + sin_angle * minor_axes
        root_radius = _WallRadius(major_radii, minor_radii, cos_angle, sin_angle)
        leaning = np.cos(fin.lean) * outward + np.sin(fin.lean) * np.cross(tangents, outward)
        plate_normal = _Normalize(np.cross(tangents, leaning))
        mid_surface = (
            centers
            + (root_radius - embed) * outward
            + reach[:, :, None] * leaning
            + offsets[:, :, None] * plate_normal
        )
        across = reach
    elif fin.mode == FIN_WRAP:
        # Rows run around the tube; the sheet sits loosely on the wall, crumpled outwards only.
        around = fin.wrap_angle * edge * normalised_r
        angles = fin.around_angle + around
        cos_angle, sin_angle = np.cos(angles), np.sin(angles)
        outward = cos_angle[:, :, None] * major_axes + sin_angle[:, :, None] * minor_axes
        wall_radius = _WallRadius(major_radii[:, :, 0], minor_radii[:, :, 0], cos_angle, sin_angle)
        loose = tube.dent_amplitude + WRAP_GAP + np.abs(offsets)
        mid_surface = centers + (wall_radius + 0.5 * fin.thickness + loose)[:, :, None] * outward
        across = wall_radius * around
    else:
        raise ValueError(f"unknown fin mode {fin.mode!r}")
    plate_coordinates = np.stack(np.broadcast_arrays(arc_lengths[:, None], across), axis=2)
    return BuildPlateSolid(mid_surface, plate_coordinates, fin.thickness)


def BuildClumpPlate(
    plate: ClumpPlateDesign, clump_size: float, columns: int, rows: int
) -> PlateSolid:
    """Builds one crumpled plate of an aluminium clump of overall size ``clump_size`` [m]."""
    width = plate.width_fraction * clump_size
    height = plate.height_fraction * clump_size
    normalised_s = np.linspace(0.0, 1.0, columns)[:, None] * np.ones((1, rows))
    normalised_r = np.ones((columns, 1)) * np.linspace(0.0, 1.0, rows)[None, :]
    s = (normalised_s - 0.5) * width
    r = (np.asarray(plate.deformation.edge_profile)[:, None] * normalised_r - 0.5) * height
    offsets = PlateOffsets(plate.deformation, normalised_s, normalised_r, height)
    offsets *= clump_size / REFERENCE_CLUMP_SIZE
    local = np.stack([s, r, offsets], axis=2)
    rotation = np.asarray(plate.rotation).reshape(3, 3)
    translation = np.array(
        [
            plate.offset_fraction[0] * clump_size,
            plate.offset_fraction[1] * clump_size,
            plate.stack_offset,
        ]
    )
    mid_surface = local @ rotation.T + translation
    plate_coordinates = np.stack([s, r], axis=2)
    return BuildPlateSolid(mid_surface, plate_coordinates, plate.thickness)
