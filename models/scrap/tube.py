"""Geometry of bent and crushed tube fragments (the copper and brass shells).

The centreline is planar: straight, then bent through ``bend_angle`` over a smooth region, then
straight again. The cross-section is an ellipse (a crushed circle keeping roughly its perimeter)
whose flattening varies linearly along the tube, with a uniform wall, smooth dents and slanted
cut ends. All shape parameters except the centreline length live in ``TubeDesign`` so a piece
can be rebuilt at another length with the same look.
"""

import dataclasses

import numpy as np

from models.scrap.mesh import ConcatenateMeshes, MakeGridSurface, TriangleMesh

# Smallest inner half-gap of a crushed tube [m]; keeps inner and outer walls apart.
MIN_INNER_MINOR_RADIUS = 0.0003
# A bend's radius is kept at least this many times the outer major semi-axis.
MIN_BEND_RADIUS_FACTOR = 1.3


@dataclasses.dataclass(frozen=True)
class TubeDesign:
    """Length-independent shape parameters of a tube fragment."""

    # Nominal outer radius of the round tube [m].
    outer_radius: float
    # Wall thickness [m].
    wall_thickness: float
    # Total bend angle of the centreline [rad]; 0 is straight.
    bend_angle: float
    # Normalised arc length (0..1) where the bend starts.
    bend_start: float
    # Normalised arc length (0..1) where the bend ends (> bend_start).
    bend_end: float
    # Minor outer semi-axis / nominal radius at the start (1 round, smaller is crushed).
    flatten_start: float
    # Minor outer semi-axis / nominal radius at the end.
    flatten_end: float
    # Angle of the crushed section's major axis about the tangent, from the bend normal [rad].
    crush_angle: float
    # Amplitude of the smooth dents, displacing the wall along its normal [m].
    dent_amplitude: float
    # Dent modes, rows of (cycles along the tube, integer cycles around, phase [rad], weight).
    dent_modes: tuple[tuple[float, float, float, float], ...]
    # Slopes (tan of the tilt) of the cut planes at the start and the end.
    cut_slopes: tuple[float, float]
    # Directions of the cut tilts about the tangent at the start and the end [rad].
    cut_phases: tuple[float, float]


@dataclasses.dataclass(frozen=True)
class TubeSections:
    """Cross-section frames and outer semi-axes at given arc lengths."""

    # Arc lengths s, shape (n,) [m].
    arc_lengths: np.ndarray
    # Centreline points, shape (n, 3) [m].
    centers: np.ndarray
    # Unit tangents, shape (n, 3).
    tangents: np.ndarray
    # Unit major axes of the elliptical section, shape (n, 3).
    major_axes: np.ndarray
    # Unit minor axes (major x minor = tangent), shape (n, 3).
    minor_axes: np.ndarray
    # Outer major semi-axes, shape (n,) [m].
    major_radii: np.ndarray
    # Outer minor semi-axes, shape (n,) [m].
    minor_radii: np.ndarray


@dataclasses.dataclass(frozen=True)
class TubeGeometry:
    """The closed shell mesh of a tube and its outer surface grid (for hulls)."""

    # Closed, outward-wound shell (outer wall, inner wall, two end annuli).
    mesh: TriangleMesh
    # Outer wall points, shape (rings, around, 3) [m].
    outer_grid: np.ndarray


def MajorRadiusFactor(flatten: np.ndarray | float) -> np.ndarray | float:
    """Major semi-axis / nominal radius of a circle crushed to minor factor ``flatten``.

    Keeps the perimeter of the ellipse within a few percent of the circle's.
    """
    return 1.0 + 0.75 * (1.0 - flatten)


def _Smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def EffectiveBendAngle(design: TubeDesign, length: float) -> float:
    """The bend angle, reduced if needed so the bend radius stays above the tube's size."""
    bend_width = (design.bend_end - design.bend_start) * length
    widest = design.outer_radius * MajorRadiusFactor(min(design.flatten_start, design.flatten_end))
    # The smoothstep's peak slope is 1.5, so the tightest radius is bend_width / (1.5 angle).
    largest_angle = bend_width / (1.5 * MIN_BEND_RADIUS_FACTOR * widest)
    return float(min(design.bend_angle, largest_angle))


def EvaluateTubeSections(
    design: TubeDesign, length: float, arc_lengths: np.ndarray
) -> TubeSections:
    """Centreline frames and outer semi-axes at ``arc_lengths`` (0 .. length)."""
    arc_lengths = np.asarray(arc_lengths, dtype=float)
    bend_angle = EffectiveBendAngle(design, length)
    bend_width = design.bend_end - design.bend_start

    def Heading(normalised: np.ndarray) -> np.ndarray:
        return bend_angle * _Smoothstep((normalised - design.bend_start) / bend_width)

    fine = np.linspace(0.0, 1.0, 257)
    fine_heading = Heading(fine)
    fine_directions = np.stack([np.cos(fine_heading), np.sin(fine_heading)], axis=1)
    steps = 0.5 * (fine_directions[1:] + fine_directions[:-1]) * (length * np.diff(fine))[:, None]
    fine_points = np.concatenate([np.zeros((1, 2)), np.cumsum(steps, axis=0)])
    normalised = arc_lengths / length
    centers = np.stack(
        [
            np.interp(normalised, fine, fine_points[:, 0]),
            np.interp(normalised, fine, fine_points[:, 1]),
            np.zeros_like(normalised),
        ],
        axis=1,
    )
    heading = Heading(normalised)
    zeros = np.zeros_like(heading)
    tangents = np.stack([np.cos(heading), np.sin(heading), zeros], axis=1)
    normals = np.stack([-np.sin(heading), np.cos(heading), zeros], axis=1)
    binormals = np.stack([zeros, zeros, np.ones_like(heading)], axis=1)
    cos_crush, sin_crush = np.cos(design.crush_angle), np.sin(design.crush_angle)
    flatten = design.flatten_start + (design.flatten_end - design.flatten_start) * normalised
    return TubeSections(
        arc_lengths=arc_lengths,
        centers=centers,
        tangents=tangents,
        major_axes=cos_crush * normals + sin_crush * binormals,
        minor_axes=-sin_crush * normals + cos_crush * binormals,
        major_radii=design.outer_radius * MajorRadiusFactor(flatten),
        minor_radii=design.outer_radius * flatten,
    )


def _DentField(design: TubeDesign, normalised: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Smooth wall displacement [m], shape (len(normalised), len(angles)), periodic in angle."""
    field = np.zeros((normalised.size, angles.size))
    total_weight = 0.0
    for along, around, phase, weight in design.dent_modes:
        field += weight * np.sin(
            2.0 * np.pi * along * normalised[:, None] + around * angles[None, :] + phase
        )
        total_weight += weight * weight
    return design.dent_amplitude * field / np.sqrt(max(total_weight, 1e-30))


def BuildTube(design: TubeDesign, length: float, rings: int, around: int) -> TubeGeometry:
    """Builds the closed shell of a tube fragment with centreline ``length`` [m].

    The texture is laid once over the walls (u around, v along the tube) and projected onto the
    end annuli; texture coordinates stay within [0, 1] because renderers may clamp them.

    Args:
        design: Shape parameters.
        length: Centreline length [m].
        rings: Number of cross-sections along the tube (>= 2).
        around: Number of points around each cross-section.
    """
    sections = EvaluateTubeSections(design, length, np.linspace(0.0, length, rings))
    angles = 2.0 * np.pi * np.arange(around) / around
    cos_angles, sin_angles = np.cos(angles)[None, :, None], np.sin(angles)[None, :, None]
    major_axes = sections.major_axes[:, None, :]
    minor_axes = sections.minor_axes[:, None, :]
    major = sections.major_radii[:, None, None]
    minor = sections.minor_radii[:, None, None]
    thickness = design.wall_thickness
    inner_major = np.maximum(major - thickness, MIN_INNER_MINOR_RADIUS)
    inner_minor = np.maximum(minor - thickness, MIN_INNER_MINOR_RADIUS)
    wall_normals = minor * cos_angles * major_axes + major * sin_angles * minor_axes
    wall_normals /= np.linalg.norm(wall_normals, axis=2, keepdims=True)
    dents = _DentField(design, sections.arc_lengths / length, angles)[:, :, None] * wall_normals
    centers = sections.centers[:, None, :]
    outer_offsets = major * cos_angles * major_axes + minor * sin_angles * minor_axes
    inner_offsets = inner_major * cos_angles * major_axes + inner_minor * sin_angles * minor_axes
    outer = centers + outer_offsets + dents
    inner = centers + inner_offsets + dents
    # Slanted cuts: shift the end rings along the tangent by a plane through the centreline.
    spacing = length / (rings - 1)
    for ring, slope, phase in zip(
        (0, rings - 1), design.cut_slopes, design.cut_phases, strict=True
    ):
        direction = (
            np.cos(phase) * sections.major_axes[ring] + np.sin(phase) * sections.minor_axes[ring]
        )
        for grid, offsets in ((outer, outer_offsets), (inner, inner_offsets)):
            shift = np.clip(slope * offsets[ring] @ direction, -0.4 * spacing, 0.4 * spacing)
            grid[ring] += shift[:, None] * sections.tangents[ring]
    wall_u = np.arange(around + 1) / around
    wall_v = sections.arc_lengths / length
    wall_uvs = np.stack(np.broadcast_arrays(wall_u[None, :], wall_v[:, None]), axis=2)
    patches = [
        MakeGridSurface(outer, wall_uvs, periodic=True, flip=True),
        MakeGridSurface(inner, wall_uvs, periodic=True, flip=False),
    ]
    cap_texture_span = 2.5 * float(sections.major_radii.max())
    for ring, flip in ((0, False), (rings - 1, True)):
        cap = np.stack([outer[ring], inner[ring]])
        cap_offsets = np.stack([outer_offsets[ring], inner_offsets[ring]])
        cap_offsets = np.concatenate([cap_offsets, cap_offsets[:, :1]], axis=1)
        cap_uvs = np.stack(
            [
                0.5 + cap_offsets @ sections.major_axes[ring] / cap_texture_span,
                0.5 + cap_offsets @ sections.minor_axes[ring] / cap_texture_span,
            ],
            axis=2,
        )
        patches.append(MakeGridSurface(cap, cap_uvs, periodic=True, flip=flip))
    return TubeGeometry(mesh=ConcatenateMeshes(patches), outer_grid=outer)


def TubeHullPointSets(outer_grid: np.ndarray, segments: int, max_points: int) -> list[np.ndarray]:
    """Splits the outer wall into ``segments`` pieces along the tube; points to hull for each.

    Neighbouring segments share their boundary ring so the hulls overlap without gaps. Each set
    takes evenly spaced rings (always the first and last) with at most ``max_points`` points.
    """
    rings, around, _ = outer_grid.shape
    boundaries = np.round(np.linspace(0, rings - 1, segments + 1)).astype(int)
    rings_per_hull = max(2, max_points // around)
    point_sets = []
    for first, last in zip(boundaries[:-1], boundaries[1:], strict=True):
        count = min(rings_per_hull, last - first + 1)
        chosen = np.unique(np.round(np.linspace(first, last, count)).astype(int))
        point_sets.append(outer_grid[chosen].reshape(-1, 3))
    return point_sets
