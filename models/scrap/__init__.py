"""Seeded procedural generator of scrap-metal pieces (Cu, CuAl, Al, brass) as Drake models.

Typical use::

    from models.scrap import GenerateScrapPieces, ScrapConfig

    pieces = GenerateScrapPieces(ScrapConfig(), count=20, rng=7)
    for piece in pieces:
        Parser(plant).AddModels(str(piece.sdf_path))
"""

from models.scrap.config import ScrapAppearance, ScrapConfig, ValidateScrapConfig
from models.scrap.generator import (
    GENERATOR_VERSION,
    DefaultCacheDirectory,
    GenerateScrapPieces,
    ScrapPiece,
)
from models.scrap.mass_properties import ComputeMeshMassProperties, MassProperties
from models.scrap.materials import CLASS_MATERIALS, MATERIALS, Material, PieceClasses

__all__ = [
    "CLASS_MATERIALS",
    "GENERATOR_VERSION",
    "MATERIALS",
    "ComputeMeshMassProperties",
    "DefaultCacheDirectory",
    "GenerateScrapPieces",
    "MassProperties",
    "Material",
    "PieceClasses",
    "ScrapAppearance",
    "ScrapConfig",
    "ScrapPiece",
    "ValidateScrapConfig",
]
