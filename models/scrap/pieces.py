"""Random designs of the piece classes and their assembly into per-material parts.

A ``PieceDesign`` holds every random choice of a piece except its overall scale, so the body
builder can rescale it until its longest dimension matches the requested size.
"""

import dataclasses
import math

import numpy as np

from models.scrap.fins import (
    FIN_RADIAL,
    FIN_WRAP,
    BuildClumpPlate,
    BuildFin,
    ClumpPlateDesign,
    FinDesign,
)
from models.scrap.materials import (
    ALUMINIUM,
    BRASS,
    COPPER,
    ENAMELLED_COPPER,
    SILICON_STEEL,
    PieceClasses,
)
from models.scrap.mesh import ConcatenateMeshes, TriangleMesh
from models.scrap.plates import SamplePlateDeformation
from models.scrap.tube import (
    MIN_INNER_MINOR_RADIUS,
    BuildTube,
    EffectiveBendAngle,
    TubeDesign,
    TubeHullPointSets,
)

# Mesh resolution, chosen to keep a piece under ~1500 visual triangles.
TUBE_RINGS = 15
TUBE_AROUND = 16
FIN_COLUMNS = 6
FIN_ROWS = 5
# Grid rows of a wrap around the tube: enough that its outer face stays off the tube wall.
WRAP_ROWS = 9
# Fraction of CuAl pieces whose first fin is wrapped around the tube (at most one wrap, so
# wraps never overlap); the other fins stick out.
WRAPPED_FRACTION = 0.7
CLUMP_COLUMNS = 6
CLUMP_ROWS = 6
# Points fed to one tube-segment hull (hull vertices stay below 100).
MAX_TUBE_HULL_POINTS = 96
# Aluminium fin thickness [m]; real fins are ~0.1 mm, thicker here for stable contact.
FIN_THICKNESS = 0.001


@dataclasses.dataclass(frozen=True)
class PieceDesign:
    """All random shape choices of one piece, independent of its scale."""

    # Class label, one of PieceClasses.ALL.
    piece_class: str
    # Tube shell, or None for an aluminium clump.
    tube: TubeDesign | None
    # Material of the tube shell.
    tube_material: str
    # Aluminium fin fragments attached to the tube.
    fins: tuple[FinDesign, ...]
    # Plates of an aluminium clump.
    clump_plates: tuple[ClumpPlateDesign, ...]


@dataclasses.dataclass(frozen=True)
class MaterialPart:
    """The closed solid(s) of one material in a piece, with the point sets of its hulls."""

    # Material name (key of materials.MATERIALS).
    material: str
    # Closed, outward-wound mesh of the material (possibly several closed shells).
    mesh: TriangleMesh
    # One point set per convex collision hull.
    hull_point_sets: tuple[np.ndarray, ...]


def _SampleDentModes(rng: np.random.Generator) -> tuple[tuple[float, float, float, float], ...]:
    return tuple(
        (
            float(rng.uniform(0.5, 3.0)),
            float(rng.integers(1, 5)),
            float(rng.uniform(0.0, 2.0 * math.pi)),
            float(rng.uniform(0.3, 1.0)),
        )
        for _ in range(3)
    )


def _SampleBend(rng: np.random.Generator, bend_angle: float) -> dict[str, float]:
    bend_start = float(rng.uniform(0.1, 0.5))
    bend_end = float(min(bend_start + rng.uniform(0.25, 0.6), 0.95))
    return {"bend_angle": bend_angle, "bend_start": bend_start, "bend_end": bend_end}


def _TubeWithRandomDetails(rng: np.random.Generator, *, outer_radius: float,
                           wall_thickness: float, bend_angle: float, flatten: np.ndarray,
                           dent_amplitude: tuple[float, float],
                           cut_slope: float) -> TubeDesign:
    """A tube of the given size, bend and crush; draws the bend's extent, the crush angle, the
    dents and the cut planes (in that order)."""
    return TubeDesign(
        outer_radius=outer_radius,
        wall_thickness=wall_thickness,
        **_SampleBend(rng, float(bend_angle)),
        flatten_start=float(flatten[0]),
        flatten_end=float(flatten[1]),
        crush_angle=float(rng.uniform(0.0, math.pi)),
        dent_amplitude=float(rng.uniform(*dent_amplitude)),
        dent_modes=_SampleDentModes(rng),
        cut_slopes=(float(rng.uniform(-cut_slope, cut_slope)),
                    float(rng.uniform(-cut_slope, cut_slope))),
        cut_phases=(float(rng.uniform(0, 2 * math.pi)), float(rng.uniform(0, 2 * math.pi))),
    )


def SampleCopperTube(rng: np.random.Generator) -> TubeDesign:
    """A copper tube fragment: bent, crushed, or both."""
    outer_radius = float(rng.uniform(0.004, 0.006))
    wall_thickness = float(rng.uniform(0.0006, 0.001))
    shape = rng.choice(["bent", "crushed", "both"], p=[0.35, 0.3, 0.35])
    bent = shape in ("bent", "both")
    crushed = shape in ("crushed", "both")
    bend_angle = rng.uniform(math.radians(20), math.radians(120)) if bent else rng.uniform(0, 0.1)
    least_flatten = (wall_thickness + MIN_INNER_MINOR_RADIUS) / outer_radius + 0.02
    if crushed:
        flatten = rng.uniform(least_flatten, [0.7, 0.95])
        rng.shuffle(flatten)
    else:
        flatten = rng.uniform(0.88, 1.0, size=2)
    return _TubeWithRandomDetails(
        rng, outer_radius=outer_radius, wall_thickness=wall_thickness, bend_angle=bend_angle,
        flatten=flatten, dent_amplitude=(0.00003, 0.00012), cut_slope=0.6)


def SampleBrassTube(rng: np.random.Generator) -> TubeDesign:
    """A thick-walled brass fitting fragment: an elbow or a short straight piece."""
    outer_radius = float(rng.uniform(0.006, 0.0095))
    elbow = rng.uniform() < 0.6
    bend_angle = rng.uniform(math.radians(75), math.radians(95)) if elbow else 0.0
    flatten = rng.uniform(0.93, 1.0, size=2)
    wall_thickness = float(rng.uniform(0.0015, 0.0025))
    return _TubeWithRandomDetails(
        rng, outer_radius=outer_radius, wall_thickness=wall_thickness, bend_angle=bend_angle,
        flatten=flatten, dent_amplitude=(0.00002, 0.00006), cut_slope=0.25)


def SampleCoilBundle(rng: np.random.Generator) -> TubeDesign:
    """An end turn of a stator coil: a thick, round, curved bundle of enamelled wire."""
    outer_radius = float(rng.uniform(0.006, 0.009))
    flatten = rng.uniform(0.8, 1.0, size=2)
    wall_thickness = float(rng.uniform(0.4, 0.6) * outer_radius)
    bend_angle = float(rng.uniform(math.radians(30), math.radians(140)))
    return _TubeWithRandomDetails(
        rng, outer_radius=outer_radius, wall_thickness=wall_thickness, bend_angle=bend_angle,
        flatten=flatten, dent_amplitude=(0.00002, 0.00008), cut_slope=0.3)


def SampleLaminationStack(rng: np.random.Generator) -> TubeDesign:
    """A fragment of a stator's silicon steel stack: a flat, nearly straight, thick slab."""
    outer_radius = float(rng.uniform(0.008, 0.011))
    flatten = rng.uniform(0.5, 0.65, size=2)
    wall_thickness = float(rng.uniform(0.3, 0.4) * outer_radius)
    bend_angle = float(rng.uniform(0.0, math.radians(25)))
    return _TubeWithRandomDetails(
        rng, outer_radius=outer_radius, wall_thickness=wall_thickness, bend_angle=bend_angle,
        flatten=flatten, dent_amplitude=(0.00001, 0.00004), cut_slope=0.2)


def SampleFin(rng: np.random.Generator, wrap: bool) -> FinDesign:
    """A fin fragment: crushed part way around the tube (``wrap``), or sticking out of it.

    A wrap covers 230-340 degrees of the tube, so some of it shows from above however the
    piece comes to rest, as on the paper's pieces (its Fig. 2b); its free end may peel off a
    little (a small fold).
    """
    return FinDesign(
        mode=FIN_WRAP if wrap else FIN_RADIAL,
        center=float(rng.uniform(0.15, 0.85)),
        width_fraction=float(rng.uniform(0.2, 0.5) if wrap else rng.uniform(0.15, 0.45)),
        height=float(rng.uniform(0.006, 0.018)),
        around_angle=float(rng.uniform(0.0, 2.0 * math.pi)),
        lean=float(rng.uniform(-0.5, 0.5)),
        wrap_angle=float(rng.uniform(math.radians(270), math.radians(340))),
        thickness=FIN_THICKNESS,
        deformation=SamplePlateDeformation(
            rng,
            FIN_COLUMNS,
            wave_amplitude_max=0.001,
            fold_slope_max=0.1 if wrap else 0.6,
            crumple_amplitude_max=0.0006,
            ragged_edge=0.15 if wrap else 0.35,
        ),
    )


def _RotationFromAngles(yaw: float, tilt_x: float, tilt_y: float) -> np.ndarray:
    cz, sz, cx, sx, cy, sy = (f(a) for a in (yaw, tilt_x, tilt_y) for f in (math.cos, math.sin))
    rotation_z = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    rotation_x = np.array([[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]])
    rotation_y = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
    return rotation_z @ rotation_x @ rotation_y


def SampleClumpPlates(rng: np.random.Generator) -> tuple[ClumpPlateDesign, ...]:
    """Two to four crumpled aluminium plates stacked loosely into a clump."""
    plates = []
    for index in range(int(rng.integers(2, 5))):
        rotation = _RotationFromAngles(
            rng.uniform(0.0, 2.0 * math.pi), rng.uniform(-0.35, 0.35), rng.uniform(-0.35, 0.35)
        )
        plates.append(
            ClumpPlateDesign(
                width_fraction=float(rng.uniform(0.55, 0.9)),
                height_fraction=float(rng.uniform(0.35, 0.75)),
                thickness=FIN_THICKNESS,
                rotation=tuple(float(value) for value in rotation.ravel()),
                offset_fraction=(float(rng.uniform(-0.12, 0.12)), float(rng.uniform(-0.12, 0.12))),
                stack_offset=index * (FIN_THICKNESS + 0.0015),
                deformation=SamplePlateDeformation(
                    rng,
                    CLUMP_COLUMNS,
                    wave_amplitude_max=0.0025,
                    fold_slope_max=1.5,
                    crumple_amplitude_max=0.003,
                    ragged_edge=0.3,
                ),
            )
        )
    return tuple(plates)


def SamplePieceDesign(piece_class: str, rng: np.random.Generator) -> PieceDesign:
    """Draws the shape of a piece of class ``piece_class``."""
    if piece_class == PieceClasses.CU:
        return PieceDesign(piece_class, SampleCopperTube(rng), COPPER, (), ())
    if piece_class == PieceClasses.CU_AL:
        tube = SampleCopperTube(rng)
        wrapped = rng.uniform() < WRAPPED_FRACTION
        fins = tuple(
            SampleFin(rng, wrap=wrapped and index == 0) for index in range(int(rng.integers(1, 4)))
        )
        return PieceDesign(piece_class, tube, COPPER, fins, ())
    if piece_class == PieceClasses.AL:
        return PieceDesign(piece_class, None, ALUMINIUM, (), SampleClumpPlates(rng))
    if piece_class == PieceClasses.BRASS:
        return PieceDesign(piece_class, SampleBrassTube(rng), BRASS, (), ())
    if piece_class == PieceClasses.COIL:
        return PieceDesign(piece_class, SampleCoilBundle(rng), ENAMELLED_COPPER, (), ())
    if piece_class == PieceClasses.STEEL:
        return PieceDesign(piece_class, SampleLaminationStack(rng), SILICON_STEEL, (), ())
    raise ValueError(f"unknown piece class {piece_class!r}")


def BuildPieceParts(design: PieceDesign, scale: float) -> list[MaterialPart]:
    """Builds the parts of a piece.

    Args:
        design: The piece's shape.
        scale: Tube centreline length, or the clump size of an aluminium clump [m].
    """
    parts = []
    aluminium_solids = []
    if design.tube is not None:
        tube = design.tube
        geometry = BuildTube(tube, scale, TUBE_RINGS, TUBE_AROUND)
        bend_angle = EffectiveBendAngle(tube, scale)
        segments = 1 + int(bend_angle > 0.35) + int(bend_angle > 1.0)
        hull_point_sets = TubeHullPointSets(geometry.outer_grid, segments, MAX_TUBE_HULL_POINTS)
        parts.append(MaterialPart(design.tube_material, geometry.mesh, tuple(hull_point_sets)))
        for fin in design.fins:
            rows = WRAP_ROWS if fin.mode == FIN_WRAP else FIN_ROWS
            aluminium_solids.append(BuildFin(fin, tube, scale, FIN_COLUMNS, rows))
    for plate in design.clump_plates:
        aluminium_solids.append(BuildClumpPlate(plate, scale, CLUMP_COLUMNS, CLUMP_ROWS))
    if aluminium_solids:
        parts.append(
            MaterialPart(
                ALUMINIUM,
                ConcatenateMeshes([solid.mesh for solid in aluminium_solids]),
                tuple(solid.hull_points for solid in aluminium_solids),
            )
        )
    return parts
