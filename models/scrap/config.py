"""Configuration of the scrap generator, part of the YAML scenario schema.

The dataclasses here are loaded with ``pydrake.common.yaml.yaml_load_typed``, so they use only
plain field types (float, int, str, bool, list[float], dict[str, float]) with defaults.
"""

import dataclasses
import math

from models.scrap.materials import PieceClasses


@dataclasses.dataclass
class ScrapAppearance:
    """Appearance of one batch of scrap (how clean, dirty or tarnished the metal looks)."""

    # Multiplicative RGB tint applied to every material's base colour (1, 1, 1 = no tint).
    tint: list[float] = dataclasses.field(default_factory=lambda: [1.0, 1.0, 1.0])
    # Standard deviation of the per-piece, per-channel relative jitter of the tint.
    tint_jitter: float = 0.03
    # Mean oxidation of the batch, 0 (shiny) .. 1 (fully tarnished, with patina).
    oxidation: float = 0.3
    # Standard deviation of the per-piece oxidation around the mean.
    oxidation_spread: float = 0.15
    # Amount of dirt specks and grime, 0 (clean) .. 1 (very dirty).
    dirt: float = 0.2
    # Surface roughness, the amplitude of the fine brightness noise of the texture, 0 .. 1.
    roughness: float = 0.4


@dataclasses.dataclass
class ScrapConfig:
    """What scrap pieces to generate."""

    # Relative frequency of each piece class ("Cu", "CuAl", "Al", "brass"); need not sum to 1.
    class_fractions: dict[str, float] = dataclasses.field(
        default_factory=lambda: {PieceClasses.CU: 0.5, PieceClasses.CU_AL: 0.5}
    )
    # [min, max] of the longest dimension of a piece [m]; each piece draws its size uniformly.
    # Tube classes need about 0.02 or more (a crushed copper tube is up to 18 mm wide).
    longest_dimension_range: list[float] = dataclasses.field(default_factory=lambda: [0.03, 0.06])
    # Coulomb friction coefficient (static and dynamic) of the collision geometry.
    friction: float = 0.5
    # Hunt-Crossley dissipation [s/m] of the collision geometry; negative leaves it unset.
    hunt_crossley_dissipation: float = -1.0
    # Point contact stiffness [N/m] of the collision geometry; negative leaves it unset. Drake's
    # default, derived from the plant's masses, is so soft that pads squeezing a piece push it
    # through the tray floor.
    point_contact_stiffness: float = 2.0e5
    # Compliant hydroelastic modulus [Pa] of the collision hulls; zero or negative declares no
    # hydroelastic properties. With the "hydroelastic_with_fallback" contact model the pieces
    # then touch the tray, each other and the pads over contact patches. (Drake 1.51's point
    # contact between convex meshes and boxes lets a resting piece sink through the floor.)
    hydroelastic_modulus: float = 2.0e8
    # Hydroelastic margin [m] of the compliant hulls (contact enters the solver this far before
    # the surfaces touch). Zero: the workspace surfaces carry the margin instead (see
    # models/workspace.py), because in Drake 1.51 a margin hull meeting a rigid aluminium hull
    # can throw on a degenerate contact polygon.
    hydroelastic_margin: float = 0.0
    # Materials whose hulls are rigid hydroelastic instead of compliant: the 1 mm aluminium
    # fins, whose compliant pressure field is too thin to stop a closing pad from slipping into
    # them (the piece then sticks to the pad). Two rigid hulls would meet by point contact,
    # unreliable between convex meshes in Drake 1.51, so the station filters rigid-rigid pairs.
    rigid_hydroelastic_materials: list[str] = dataclasses.field(
        default_factory=lambda: ["aluminium"]
    )
    # Most corners of one convex collision hull; a hull with more is simplified to the hull of
    # this many of its corners, the extremes first (models/scrap/hulls.py). The cost of a
    # hull's hydroelastic contact grows with its faces, and 16 keeps a tube fragment's section
    # an octagon or better: a resting 20-piece pile simulates 1.8 times faster than with the
    # full hulls (about 50 corners). README, Real-time factor. 0: every corner.
    max_hull_vertices: int = 16
    # Prefix of the model names; pieces are named "<prefix>_000", "<prefix>_001", ...
    model_name_prefix: str = "scrap"
    # Side length in pixels of the square texture generated per material of a piece.
    texture_size: int = 128
    # Appearance of the batch.
    appearance: ScrapAppearance = dataclasses.field(default_factory=ScrapAppearance)


def _RequireFinite(name: str, value: float) -> None:
    if not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")


def _RequireUnitInterval(name: str, value: float) -> None:
    _RequireFinite(name, value)
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} must be in [0, 1], got {value!r}")


def ValidateHullVertexCap(name: str, value: int) -> None:
    """Raises ValueError unless ``value`` is a usable cap on a hull's corners (0: none)."""
    if (isinstance(value, bool) or not isinstance(value, int)
            or not (value == 0 or value >= 4)):
        raise ValueError(f"{name} must be 0 (every corner) or at least 4, got {value!r}")


def ValidateScrapAppearance(appearance: ScrapAppearance) -> None:
    """Raises ValueError with a one-line message if ``appearance`` is not usable."""
    if len(appearance.tint) != 3:
        raise ValueError(f"appearance.tint must have 3 values, got {appearance.tint!r}")
    for channel in appearance.tint:
        _RequireFinite("appearance.tint", channel)
        if channel < 0.0:
            raise ValueError(f"appearance.tint must be non-negative, got {appearance.tint!r}")
    for name in ("tint_jitter", "oxidation_spread"):
        value = getattr(appearance, name)
        _RequireFinite(f"appearance.{name}", value)
        if value < 0.0:
            raise ValueError(f"appearance.{name} must be non-negative, got {value!r}")
    for name in ("oxidation", "dirt", "roughness"):
        _RequireUnitInterval(f"appearance.{name}", getattr(appearance, name))


def ValidateScrapConfig(config: ScrapConfig) -> None:
    """Raises ValueError with a one-line message if ``config`` is not usable."""
    fractions = config.class_fractions
    if not fractions:
        raise ValueError("class_fractions is empty; give at least one class with a fraction > 0")
    for class_name, fraction in fractions.items():
        if class_name not in PieceClasses.ALL:
            raise ValueError(
                f"unknown piece class {class_name!r} in class_fractions; "
                f"known classes: {', '.join(PieceClasses.ALL)}"
            )
        _RequireFinite(f"class_fractions[{class_name!r}]", fraction)
        if fraction < 0.0:
            raise ValueError(f"class_fractions[{class_name!r}] is negative: {fraction!r}")
    if sum(fractions.values()) <= 0.0:
        raise ValueError("class_fractions are all zero; at least one must be > 0")
    size_range = config.longest_dimension_range
    if len(size_range) != 2:
        raise ValueError(f"longest_dimension_range must be [min, max], got {size_range!r}")
    for bound in size_range:
        _RequireFinite("longest_dimension_range", bound)
    if not 0.0 < size_range[0] < size_range[1]:
        raise ValueError(
            f"longest_dimension_range must be increasing and positive, got {size_range!r}"
        )
    _RequireFinite("friction", config.friction)
    if config.friction < 0.0:
        raise ValueError(f"friction must be non-negative, got {config.friction!r}")
    _RequireFinite("hunt_crossley_dissipation", config.hunt_crossley_dissipation)
    _RequireFinite("point_contact_stiffness", config.point_contact_stiffness)
    _RequireFinite("hydroelastic_modulus", config.hydroelastic_modulus)
    _RequireFinite("hydroelastic_margin", config.hydroelastic_margin)
    if config.hydroelastic_margin < 0.0:
        raise ValueError(f"hydroelastic_margin must be non-negative, got "
                         f"{config.hydroelastic_margin!r}")
    ValidateHullVertexCap("max_hull_vertices", config.max_hull_vertices)
    if not config.model_name_prefix or not config.model_name_prefix.isidentifier():
        raise ValueError(
            f"model_name_prefix must be a non-empty identifier, got {config.model_name_prefix!r}"
        )
    if not isinstance(config.texture_size, int) or not 4 <= config.texture_size <= 2048:
        raise ValueError(f"texture_size must be an int in [4, 2048], got {config.texture_size!r}")
    ValidateScrapAppearance(config.appearance)
