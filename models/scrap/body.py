"""A piece as one rigid body: sized to its target, expressed in its principal frame.

The body frame sits at the centre of mass with its axes along the principal axes of inertia
(x: smallest moment, the long axis). Mass properties come from the closed material meshes (the
tube shell, not its hull) and the materials' densities.
"""

import dataclasses

import numpy as np
from pydrake.multibody.tree import RotationalInertia, SpatialInertia

from models.scrap.hulls import ComputeConvexHullMesh, HullMesh
from models.scrap.mass_properties import (
    CombineMassProperties,
    ComputeMeshMassProperties,
    MassProperties,
    PrincipalAxes,
)
from models.scrap.materials import MATERIALS
from models.scrap.mesh import TransformMesh
from models.scrap.pieces import BuildPieceParts, MaterialPart, PieceDesign

# Relative tolerance on the longest dimension when fitting the scale.
SIZE_TOLERANCE = 1e-3
MAX_FIT_ITERATIONS = 12


@dataclasses.dataclass(frozen=True)
class PieceBody:
    """The parts, hulls and mass properties of a piece in its body (principal) frame."""

    # Material parts, in the body frame.
    parts: tuple[MaterialPart, ...]
    # Convex collision hulls, in the body frame.
    hulls: tuple[HullMesh, ...]
    # Total mass [kg].
    mass: float
    # Rotational inertia about the centre of mass in body axes, shape (3, 3) [kg m^2]; diagonal
    # up to rounding, with ascending moments.
    inertia: np.ndarray
    # Extents of the piece along the body axes [m].
    extents: np.ndarray
    # The material of each hull, in the order of ``hulls``.
    hull_materials: tuple[str, ...] = ()


def _MassPropertiesOfParts(parts: list[MaterialPart]) -> MassProperties:
    return CombineMassProperties(
        [
            ComputeMeshMassProperties(
                part.mesh.vertices, part.mesh.faces, MATERIALS[part.material].density
            )
            for part in parts
        ]
    )


def _Measure(parts: list[MaterialPart]) -> tuple[MassProperties, np.ndarray, np.ndarray]:
    """Mass properties, principal axes and body-frame extents of ``parts``."""
    properties = _MassPropertiesOfParts(parts)
    _, axes = PrincipalAxes(properties.inertia_about_com)
    vertices = np.concatenate([part.mesh.vertices for part in parts])
    local = (vertices - properties.center_of_mass) @ axes
    return properties, axes, local.max(axis=0) - local.min(axis=0)


def FitScale(design: PieceDesign, longest_dimension: float) -> float:
    """The scale at which the piece's longest body-frame extent is ``longest_dimension``.

    Raises:
        ValueError: If no scale gets within SIZE_TOLERANCE (the size is below what the piece's
            cross-section allows, e.g. a tube shorter than its diameter).
    """
    scale = longest_dimension
    previous: tuple[float, float] | None = None
    # Scales known to give a piece too short / too long; the step stays between them, so the
    # search cannot oscillate where the extent is not smooth in the scale (a bend's corner).
    too_short, too_long = 0.0, np.inf
    for _ in range(MAX_FIT_ITERATIONS):
        try:
            _, _, extents = _Measure(BuildPieceParts(design, scale))
        except ValueError as error:  # The plates turned inside out at this tiny scale.
            raise ValueError(
                f"cannot build a {design.piece_class} piece with longest dimension "
                f"{1000 * longest_dimension:.1f} mm ({error})"
            ) from error
        longest = float(extents.max())
        error = longest - longest_dimension
        if abs(error) <= SIZE_TOLERANCE * longest_dimension:
            return scale
        if error < 0.0:
            too_short = max(too_short, scale)
        else:
            too_long = min(too_long, scale)
        slope = None
        if previous is not None and previous[0] != scale:
            slope = (longest - previous[1]) / (scale - previous[0])
        previous = (scale, longest)
        if slope is not None and slope > 0.05:
            next_scale = scale - error / slope
        else:
            next_scale = scale * longest_dimension / longest
        # Never shrink by more than a factor of 3 per step (keeps the scale positive).
        next_scale = max(next_scale, scale / 3.0)
        if np.isfinite(too_long) and not too_short < next_scale < too_long:
            next_scale = 0.5 * (max(too_short, too_long / 3.0) + too_long)
        scale = next_scale
    raise ValueError(
        f"cannot build a {design.piece_class} piece with longest dimension "
        f"{1000 * longest_dimension:.1f} mm (closest {1000 * longest:.1f} mm); "
        "longest_dimension_range is too small for this class"
    )


def BuildPieceBody(design: PieceDesign, longest_dimension: float,
                   max_hull_vertices: int | None = None) -> PieceBody:
    """Builds the piece at the requested size and moves it into its principal frame; each
    convex hull keeps at most ``max_hull_vertices`` corners (all of them if None).

    Raises:
        RuntimeError: If the resulting inertia is not physically valid.
    """
    parts = BuildPieceParts(design, FitScale(design, longest_dimension))
    properties, axes, _ = _Measure(parts)
    rotation = axes.T
    translation = -rotation @ properties.center_of_mass
    body_parts = tuple(
        MaterialPart(
            part.material,
            TransformMesh(part.mesh, rotation, translation),
            tuple(points @ rotation.T + translation for points in part.hull_point_sets),
        )
        for part in parts
    )
    hulls = tuple(
        ComputeConvexHullMesh(points, max_vertices=max_hull_vertices)
        for part in body_parts for points in part.hull_point_sets
    )
    body_properties, _, extents = _Measure(list(body_parts))
    # The body axes are principal: zero the rounding-level products of inertia.
    inertia = body_properties.inertia_about_com.copy()
    inertia[np.abs(inertia) < 1e-12 * np.trace(inertia)] = 0.0
    CheckPhysicallyValid(body_properties.mass, inertia)
    return PieceBody(
        parts=body_parts,
        hulls=hulls,
        mass=body_properties.mass,
        inertia=inertia,
        extents=extents,
        hull_materials=tuple(
            part.material for part in body_parts for _ in part.hull_point_sets
        ),
    )


def RehullPieceBody(body: PieceBody, snap_pitch: float,
                    max_hull_vertices: int | None = None) -> PieceBody:
    """The body with its convex hulls recomputed from points snapped to ``snap_pitch``."""
    hulls = tuple(
        ComputeConvexHullMesh(points, snap_pitch, max_hull_vertices)
        for part in body.parts for points in part.hull_point_sets
    )
    return dataclasses.replace(body, hulls=hulls)


def CheckPhysicallyValid(mass: float, inertia_about_com: np.ndarray) -> None:
    """Raises RuntimeError unless Drake accepts the mass and the inertia about the COM."""
    moments = inertia_about_com
    inertia = RotationalInertia(
        moments[0, 0], moments[1, 1], moments[2, 2], moments[0, 1], moments[0, 2], moments[1, 2]
    )
    spatial_inertia = SpatialInertia.MakeFromCentralInertia(mass, np.zeros(3), inertia)
    if not (
        mass > 0.0 and inertia.CouldBePhysicallyValid() and spatial_inertia.IsPhysicallyValid()
    ):
        raise RuntimeError(
            f"generated piece has invalid mass properties: mass {mass}, inertia {moments.tolist()}"
        )
