"""The piece classes and the material table of the scrap generator, kept in one place.

A *piece class* is the label a sorter must recognise ("Cu", "CuAl", "Al", "brass"); a
*material* is what a part of a piece is made of (density for the mass properties, colours for
the texture).
"""

import dataclasses


class PieceClasses:
    """Names of the scrap piece classes (the class labels)."""

    # Crushed or bent fragment of a pure copper tube.
    CU = "Cu"
    # Copper tube fragment with one to three aluminium fin fragments attached.
    CU_AL = "CuAl"
    # Clump of a few crumpled aluminium fin plates.
    AL = "Al"
    # Fragment of a thick-walled brass fitting (short tube or elbow).
    BRASS = "brass"
    # Stator parts (paper Sec. VI-C): an enamelled copper coil bundle, and a fragment of the
    # silicon steel lamination stack. Their colours are alike; their textures differ.
    COIL = "coil"
    STEEL = "steel"
    # Every class, in a fixed order.
    ALL = (CU, CU_AL, AL, BRASS, COIL, STEEL)


@dataclasses.dataclass(frozen=True)
class Material:
    """Physical and visual constants of one material."""

    # Name, also used for the OBJ/MTL material and the file names.
    name: str
    # Density [kg/m^3].
    density: float
    # Base diffuse colour (linear RGB in 0..1) of clean metal.
    base_color: tuple[float, float, float]
    # Colour of the oxide layer (tarnish) the oxidation blotches blend towards.
    oxide_color: tuple[float, float, float]
    # Colour of the patina that appears inside strongly oxidised blotches.
    patina_color: tuple[float, float, float]
    # Surface pattern of the texture: "" (none), "windings" (wire turns across a coil) or
    # "laminations" (the edges of stacked steel sheets).
    pattern: str = ""


COPPER = "copper"
ALUMINIUM = "aluminium"
BRASS = "brass"
STEEL = "steel"
ENAMELLED_COPPER = "enamelled_copper"
SILICON_STEEL = "silicon_steel"
PATTERN_WINDINGS = "windings"
PATTERN_LAMINATIONS = "laminations"

MATERIALS: dict[str, Material] = {
    COPPER: Material(
        name=COPPER,
        density=8960.0,
        base_color=(0.72, 0.45, 0.20),
        oxide_color=(0.36, 0.19, 0.10),
        patina_color=(0.33, 0.55, 0.44),
    ),
    ALUMINIUM: Material(
        name=ALUMINIUM,
        density=2700.0,
        base_color=(0.80, 0.80, 0.82),
        oxide_color=(0.62, 0.62, 0.60),
        patina_color=(0.88, 0.88, 0.86),
    ),
    BRASS: Material(
        name=BRASS,
        density=8500.0,
        base_color=(0.78, 0.64, 0.30),
        oxide_color=(0.42, 0.33, 0.16),
        patina_color=(0.36, 0.50, 0.38),
    ),
    STEEL: Material(
        name=STEEL,
        density=7850.0,
        base_color=(0.50, 0.50, 0.52),
        oxide_color=(0.45, 0.25, 0.12),
        patina_color=(0.55, 0.30, 0.12),
    ),
    ENAMELLED_COPPER: Material(
        name=ENAMELLED_COPPER,
        density=8900.0,
        base_color=(0.46, 0.30, 0.19),
        oxide_color=(0.30, 0.20, 0.13),
        patina_color=(0.34, 0.26, 0.18),
        pattern=PATTERN_WINDINGS,
    ),
    SILICON_STEEL: Material(
        name=SILICON_STEEL,
        density=7650.0,
        base_color=(0.44, 0.33, 0.24),
        oxide_color=(0.40, 0.22, 0.12),
        patina_color=(0.36, 0.24, 0.15),
        pattern=PATTERN_LAMINATIONS,
    ),
}

# Materials each piece class is made of, in the order their parts are written.
CLASS_MATERIALS: dict[str, tuple[str, ...]] = {
    PieceClasses.CU: (COPPER,),
    PieceClasses.CU_AL: (COPPER, ALUMINIUM),
    PieceClasses.AL: (ALUMINIUM,),
    PieceClasses.BRASS: (BRASS,),
    PieceClasses.COIL: (ENAMELLED_COPPER,),
    PieceClasses.STEEL: (SILICON_STEEL,),
}
