"""Tests of the procedural scrap-piece generator (models.scrap)."""

import dataclasses
import pathlib
import re
import xml.etree.ElementTree as ElementTree

import cv2
import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddContactMaterial,
    Box,
    ProximityProperties,
    Role,
)
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    CoulombFriction,
    MultibodyPlantConfig,
)
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from scipy.spatial import ConvexHull

from models.scrap import (
    ComputeMeshMassProperties,
    GenerateScrapPieces,
    PieceClasses,
    ScrapAppearance,
    ScrapConfig,
    ScrapPiece,
)
from models.scrap import generator as scrap_generator
from models.scrap.body import BuildPieceBody
from models.scrap.hulls import ComputeConvexHullMesh
from models.scrap.pieces import SamplePieceDesign
from models.scrap.tube import BuildTube, TubeDesign
from models.workspace import SURFACE_HYDROELASTIC_MARGIN, SURFACE_HYDROELASTIC_MODULUS
from scrapsort.scenario import Scenario

# Stator steel slabs need 35 mm or more.
ALL_CLASSES_CONFIG = ScrapConfig(class_fractions={name: 1.0 for name in PieceClasses.ALL},
                                 longest_dimension_range=[0.036, 0.06])


def _BoxMesh(size: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Outward-wound box centred at the origin."""
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * size / 2
    faces = []
    for axis in range(3):
        for sign in (-1, 1):
            on_side = [i for i in range(8) if np.sign(corners[i, axis]) == sign]
            quad = corners[on_side]
            center = quad.mean(axis=0)
            u, v = (axis + 1) % 3, (axis + 2) % 3
            order = np.argsort(np.arctan2(quad[:, v] - center[v], quad[:, u] - center[u]))
            ring = [on_side[i] for i in order]
            if sign < 0:
                ring = ring[::-1]
            faces += [[ring[0], ring[1], ring[2]], [ring[0], ring[2], ring[3]]]
    return corners, np.array(faces)


def _ReadObj(path: pathlib.Path) -> tuple[np.ndarray, np.ndarray]:
    vertices, faces = [], []
    for line in path.read_text().splitlines():
        fields = line.split()
        if fields and fields[0] == "v":
            vertices.append([float(value) for value in fields[1:4]])
        elif fields and fields[0] == "f":
            faces.append([int(corner.split("/")[0]) - 1 for corner in fields[1:4]])
    return np.array(vertices), np.array(faces)


def _AssertClosedAndConsistent(vertices: np.ndarray, faces: np.ndarray) -> None:
    """Every edge (after welding equal positions) is used once in each direction."""
    _, welded = np.unique(np.round(vertices / 1e-9).astype(np.int64), axis=0, return_inverse=True)
    welded = welded.ravel()[faces]
    welded = welded[(welded[:, 0] != welded[:, 1]) & (welded[:, 1] != welded[:, 2])]
    edges = np.concatenate([welded[:, [0, 1]], welded[:, [1, 2]], welded[:, [2, 0]]])
    directed = {tuple(edge) for edge in edges.tolist()}
    assert len(directed) == len(edges), "an edge is used twice in the same direction"
    assert all((b, a) in directed for a, b in directed), "mesh has a boundary edge"


def _Generate(tmp_path: pathlib.Path, config: ScrapConfig, count: int, seed) -> list[ScrapPiece]:
    return GenerateScrapPieces(config, count, seed, cache_dir=tmp_path)


def _FileContents(pieces: list[ScrapPiece]) -> dict[str, bytes]:
    batch_folder = pieces[0].sdf_path.parent.parent
    return {
        str(path.relative_to(batch_folder)): path.read_bytes()
        for path in sorted(batch_folder.rglob("*"))
        if path.is_file()
    }


@pytest.fixture(scope="module")
def all_class_pieces(tmp_path_factory: pytest.TempPathFactory) -> list[ScrapPiece]:
    return _Generate(tmp_path_factory.mktemp("scrap"), ALL_CLASSES_CONFIG,
                     3 * len(PieceClasses.ALL), 3)


def test_box_mass_properties() -> None:
    size = np.array([0.03, 0.02, 0.01])
    vertices, faces = _BoxMesh(size)
    rotation = np.linalg.qr(np.array([[1.0, 0.2, 0.1], [0.3, 1.0, -0.4], [0.2, 0.5, 1.0]]))[0]
    rotation *= np.sign(np.linalg.det(rotation))
    offset = np.array([0.1, -0.2, 0.05])
    properties = ComputeMeshMassProperties(vertices @ rotation.T + offset, faces, 2700.0)
    mass = 2700.0 * np.prod(size)
    x, y, z = size
    inertia = mass / 12.0 * np.diag([y * y + z * z, x * x + z * z, x * x + y * y])
    assert properties.mass == pytest.approx(mass, rel=1e-12)
    np.testing.assert_allclose(properties.center_of_mass, offset, atol=1e-14)
    np.testing.assert_allclose(
        properties.inertia_about_com, rotation @ inertia @ rotation.T, rtol=0, atol=1e-14
    )


def test_sphere_mass_properties() -> None:
    radius, density, count = 0.02, 8960.0, 4000
    golden = np.pi * (3.0 - np.sqrt(5.0))
    heights = 1.0 - 2.0 * (np.arange(count) + 0.5) / count
    angles = golden * np.arange(count)
    rings = np.sqrt(1.0 - heights**2)
    points = radius * np.stack([rings * np.cos(angles), rings * np.sin(angles), heights], axis=1)
    hull = ConvexHull(points)
    faces = hull.simplices.copy()
    corners = points[faces]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    inward = np.einsum("ij,ij->i", normals, hull.equations[:, :3]) < 0
    faces[inward] = faces[inward][:, ::-1]
    properties = ComputeMeshMassProperties(points, faces, density)
    mass = density * 4.0 / 3.0 * np.pi * radius**3
    assert properties.mass == pytest.approx(mass, rel=2e-3)
    np.testing.assert_allclose(properties.center_of_mass, 0.0, atol=1e-9)
    np.testing.assert_allclose(
        properties.inertia_about_com,
        0.4 * mass * radius**2 * np.eye(3),
        rtol=0,
        atol=5e-3 * 0.4 * mass * radius**2,
    )


def test_mass_properties_rejects_inward_mesh() -> None:
    vertices, faces = _BoxMesh(np.ones(3))
    with pytest.raises(ValueError, match="non-positive volume"):
        ComputeMeshMassProperties(vertices, faces[:, ::-1], 1.0)


def test_straight_tube_volume_is_exact() -> None:
    outer, wall, length, around = 0.005, 0.001, 0.04, 32
    design = TubeDesign(
        outer_radius=outer,
        wall_thickness=wall,
        bend_angle=0.0,
        bend_start=0.2,
        bend_end=0.8,
        flatten_start=1.0,
        flatten_end=1.0,
        crush_angle=0.0,
        dent_amplitude=0.0,
        dent_modes=(),
        cut_slopes=(0.0, 0.0),
        cut_phases=(0.0, 0.0),
    )
    mesh = BuildTube(design, length, rings=5, around=around).mesh
    properties = ComputeMeshMassProperties(mesh.vertices, mesh.faces, 1.0)
    polygon_area = 0.5 * around * np.sin(2.0 * np.pi / around) * (outer**2 - (outer - wall) ** 2)
    assert properties.mass == pytest.approx(polygon_area * length, rel=1e-9)
    _AssertClosedAndConsistent(mesh.vertices, mesh.faces)


@pytest.mark.parametrize("piece_class", PieceClasses.ALL)
def test_part_meshes_are_closed_and_sized(piece_class: str) -> None:
    for seed in range(4):
        design = SamplePieceDesign(piece_class, np.random.default_rng(seed))
        body = BuildPieceBody(design, 0.045)
        assert body.extents.max() == pytest.approx(0.045, rel=2e-3)
        for part in body.parts:
            _AssertClosedAndConsistent(part.mesh.vertices, part.mesh.faces)
            np.testing.assert_allclose(np.linalg.norm(part.mesh.normals, axis=1), 1.0, atol=1e-9)
            assert np.all((part.mesh.uvs >= -1e-12) & (part.mesh.uvs <= 1.0 + 1e-12))
        assert sum(part.mesh.triangle_count for part in body.parts) < 1500
        # Body frame = principal frame at the centre of mass.
        assert np.count_nonzero(body.inertia - np.diag(np.diag(body.inertia))) == 0


def test_same_seed_gives_identical_files(tmp_path: pathlib.Path) -> None:
    first = _Generate(tmp_path / "a", ALL_CLASSES_CONFIG, 6, 11)
    second = _Generate(tmp_path / "b", ALL_CLASSES_CONFIG, 6, 11)
    assert _FileContents(first) == _FileContents(second)
    for one, other in zip(first, second, strict=True):
        assert dataclasses.replace(one, sdf_path=other.sdf_path) == other
    from_generator = _Generate(tmp_path / "c", ALL_CLASSES_CONFIG, 6, np.random.default_rng(5))
    again = _Generate(tmp_path / "d", ALL_CLASSES_CONFIG, 6, np.random.default_rng(5))
    assert _FileContents(from_generator) == _FileContents(again)
    different = _Generate(tmp_path / "a", ALL_CLASSES_CONFIG, 6, 12)
    assert different[0].sdf_path.parent.parent != first[0].sdf_path.parent.parent
    assert _FileContents(different) != _FileContents(first)
    assert [piece.mass for piece in different] != [piece.mass for piece in first]


def test_cache_is_reused(tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch) -> None:
    first = _Generate(tmp_path, ScrapConfig(), 3, 2)
    assert [path.name for path in tmp_path.iterdir()] == [first[0].sdf_path.parent.parent.name]

    def Fail(*args, **kwargs) -> None:
        raise AssertionError("regenerated a cached batch")

    monkeypatch.setattr(scrap_generator, "_GenerateBatch", Fail)
    assert _Generate(tmp_path, ScrapConfig(), 3, 2) == first
    monkeypatch.setenv(scrap_generator.CACHE_ENVIRONMENT_VARIABLE, str(tmp_path))
    assert GenerateScrapPieces(ScrapConfig(), 3, 2) == first


def test_edited_generator_does_not_reuse_the_cache(
    tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    first = _Generate(tmp_path, ScrapConfig(), 2, 2)
    # What an edit to any of the generator's source files does to the digest.
    monkeypatch.setattr(scrap_generator, "GENERATOR_SOURCE_DIGEST", "edited")
    again = _Generate(tmp_path, ScrapConfig(), 2, 2)
    assert again[0].sdf_path.parent.parent != first[0].sdf_path.parent.parent
    assert len(list(tmp_path.iterdir())) == 2


def test_interrupted_generation_leaves_no_batch(
    tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def Interrupt(folder: pathlib.Path, *args, **kwargs) -> None:
        (folder / "partial.txt").write_text("half")
        raise KeyboardInterrupt

    monkeypatch.setattr(scrap_generator, "_GenerateBatch", Interrupt)
    with pytest.raises(KeyboardInterrupt):
        _Generate(tmp_path, ScrapConfig(), 3, 2)
    assert list(tmp_path.iterdir()) == []


def test_classes_sizes_and_files(all_class_pieces: list[ScrapPiece]) -> None:
    low, high = ALL_CLASSES_CONFIG.longest_dimension_range
    assert sorted(piece.piece_class for piece in all_class_pieces) == sorted(PieceClasses.ALL * 3)
    assert [piece.model_name for piece in all_class_pieces] == [
        f"scrap_{i:03d}" for i in range(3 * len(PieceClasses.ALL))]
    for piece in all_class_pieces:
        assert low <= piece.longest_dimension <= high
        assert 0.0 < piece.half_height < piece.longest_dimension / 2
        folder = piece.sdf_path.parent
        for mtl_path in folder.glob("*.mtl"):
            texture_name = re.search(r"^map_Kd (\S+)$", mtl_path.read_text(), re.M).group(1)
            texture = cv2.imread(str(folder / texture_name))
            assert texture.shape == (128, 128, 3)
        for visual_path in folder.glob("visual_*.obj"):
            text = visual_path.read_text()
            assert "\nvt " in text and "\nvn " in text and "\nmtllib " in text
        for hull_path in folder.glob("collision_*.obj"):
            vertices, faces = _ReadObj(hull_path)
            assert len(vertices) <= ALL_CLASSES_CONFIG.max_hull_vertices
            _AssertClosedAndConsistent(vertices, faces)
            corners = vertices[faces]
            normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
            normals /= np.linalg.norm(normals, axis=1, keepdims=True)
            heights = (vertices[None, :, :] - corners[:, :1, :]) @ normals[:, :, None]
            assert heights.max() < 1e-8, "hull is not convex or not outward"


def test_models_load_with_valid_inertia(all_class_pieces: list[ScrapPiece]) -> None:
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.002), builder)
    parser = Parser(plant)
    instances = [parser.AddModels(str(piece.sdf_path))[0] for piece in all_class_pieces]
    plant.Finalize()
    inspector = scene_graph.model_inspector()
    for piece, instance in zip(all_class_pieces, instances, strict=True):
        assert plant.GetModelInstanceName(instance) == piece.model_name
        body = plant.GetBodyByName("body", instance)
        assert body.default_mass() == piece.mass
        assert body.default_spatial_inertia().IsPhysicallyValid()
        frame_id = plant.GetBodyFrameIdOrThrow(body.index())
        hulls = len(list(piece.sdf_path.parent.glob("collision_*.obj")))
        assert len(inspector.GetGeometries(frame_id, Role.kProximity)) == hulls
        visuals = inspector.GetGeometries(frame_id, Role.kIllustration)
        assert len(visuals) == (2 if piece.piece_class == PieceClasses.CU_AL else 1)
        model = ElementTree.parse(piece.sdf_path).getroot()
        friction = model.find(".//{http://drake.mit.edu}mu_dynamic")
        assert float(friction.text) == ALL_CLASSES_CONFIG.friction


def test_cu_al_has_copper_and_aluminium_materials(all_class_pieces: list[ScrapPiece]) -> None:
    cu_al = [piece for piece in all_class_pieces if piece.piece_class == PieceClasses.CU_AL]
    for piece in cu_al:
        uris = [element.text for element in ElementTree.parse(piece.sdf_path).iter("uri")]
        visual_objs = [uri for uri in uris if uri.startswith("visual_")]
        materials = set()
        for obj_name in visual_objs:
            obj_text = (piece.sdf_path.parent / obj_name).read_text()
            mtl_name = re.search(r"^mtllib (\S+)$", obj_text, re.M).group(1)
            mtl_text = (piece.sdf_path.parent / mtl_name).read_text()
            materials.add(re.search(r"^newmtl (\S+)$", mtl_text, re.M).group(1))
        assert materials == {"copper", "aluminium"}


def test_contact_properties_reach_the_plant(tmp_path: pathlib.Path) -> None:
    config = ScrapConfig(friction=0.7, hunt_crossley_dissipation=2.5)
    (piece,) = _Generate(tmp_path, config, 1, 0)
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.002), builder)
    (instance,) = Parser(plant).AddModels(str(piece.sdf_path))
    plant.Finalize()
    inspector = scene_graph.model_inspector()
    body = plant.GetBodyByName("body", instance)
    geometry_ids = plant.GetCollisionGeometriesForBody(body)
    assert geometry_ids
    for geometry_id in geometry_ids:
        properties = inspector.GetProximityProperties(geometry_id)
        friction = properties.GetProperty("material", "coulomb_friction")
        assert friction.static_friction() == friction.dynamic_friction() == 0.7
        assert properties.GetProperty("material", "hunt_crossley_dissipation") == 2.5


def test_dropped_cu_piece_comes_to_rest(tmp_path: pathlib.Path) -> None:
    # The station's contact model (Scenario().plant_config: hydroelastic with fallback, SAP,
    # 2 ms; 4 ms before 2026-12-17) on a floor with the workspace surfaces' compliant
    # hydroelastic properties. Point contact, which the station does not use, gives one point
    # per convex part: a piece on three of them chatters at up to 2.5 rad/s and creeps (1.3
    # degrees in half a second on an Intel Xeon, 2026-12-17), by amounts that differ between
    # CPUs.
    (piece,) = _Generate(tmp_path, ScrapConfig(class_fractions={"Cu": 1.0}), 1, 4)
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(Scenario().plant_config, builder)
    floor = ProximityProperties()
    AddCompliantHydroelasticProperties(0.1, SURFACE_HYDROELASTIC_MODULUS, floor)
    floor.AddProperty("hydroelastic", "margin", SURFACE_HYDROELASTIC_MARGIN)
    AddContactMaterial(friction=CoulombFriction(0.5, 0.5), properties=floor)
    plant.RegisterCollisionGeometry(
        plant.world_body(), RigidTransform([0.0, 0.0, -0.05]), Box(1.0, 1.0, 0.1), "ground",
        floor)
    (instance,) = Parser(plant).AddModels(str(piece.sdf_path))
    body = plant.GetBodyByName("body", instance)
    plant.Finalize()
    diagram = builder.Build()
    simulator = Simulator(diagram)
    plant_context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    drop_pose = RigidTransform(
        RollPitchYaw(0.4, 0.2, 0.0), [0.0, 0.0, piece.longest_dimension / 2 + 0.01]
    )
    plant.SetFreeBodyPose(plant_context, body, drop_pose)
    simulator.AdvanceTo(1.0)
    velocity = plant.EvalBodySpatialVelocityInWorld(plant_context, body)
    X_WB_settled = plant.EvalBodyPoseInWorld(plant_context, body)
    assert np.linalg.norm(velocity.translational()) < 0.01
    assert np.linalg.norm(velocity.rotational()) < 0.1
    assert 0.0 < X_WB_settled.translation()[2] < piece.longest_dimension
    # At rest: no net motion over the next half second (measured on seeds 4-9: at most
    # 0.014 mm and 0.15 degrees).
    simulator.AdvanceTo(1.5)
    X_WB = plant.EvalBodyPoseInWorld(plant_context, body)
    X_BsettledB = X_WB_settled.inverse() @ X_WB
    assert np.linalg.norm(X_WB.translation() - X_WB_settled.translation()) < 0.5e-3
    assert np.degrees(X_BsettledB.rotation().ToAngleAxis().angle()) < 1.0


def test_config_loads_from_yaml() -> None:
    yaml = """
class_fractions: {Cu: 0.2, CuAl: 0.6, Al: 0.2}
longest_dimension_range: [0.035, 0.05]
friction: 0.6
appearance:
  tint: [1.0, 0.95, 0.9]
  oxidation: 0.7
"""
    config = yaml_load_typed(schema=ScrapConfig, data=yaml)
    assert config.class_fractions == {"Cu": 0.2, "CuAl": 0.6, "Al": 0.2}
    assert config.appearance.tint == [1.0, 0.95, 0.9]
    assert config.appearance.dirt == ScrapConfig().appearance.dirt


@pytest.mark.parametrize(
    "changes, count, seed, message",
    [
        ({}, -1, 0, "count"),
        ({}, 2, -3, "seed"),
        ({"class_fractions": {"plutonium": 1.0}}, 2, 0, "unknown piece class"),
        ({"class_fractions": {}}, 2, 0, "empty"),
        ({"class_fractions": {"Cu": -0.5, "CuAl": 1.0}}, 2, 0, "negative"),
        ({"class_fractions": {"Cu": 0.0}}, 2, 0, "all zero"),
        ({"longest_dimension_range": [0.06, 0.03]}, 2, 0, "increasing"),
        ({"longest_dimension_range": [0.03]}, 2, 0, r"\[min, max\]"),
        ({"friction": -0.1}, 2, 0, "friction"),
        ({"longest_dimension_range": [0.005, 0.006]}, 2, 0, "too small"),
        ({"appearance": ScrapAppearance(oxidation=1.5)}, 2, 0, "oxidation"),
        ({"max_hull_vertices": 3}, 2, 0, "max_hull_vertices"),
        ({"max_hull_vertices": 12.5}, 2, 0, "max_hull_vertices"),
    ],
)
def test_bad_requests_raise_value_error(
    tmp_path: pathlib.Path, changes: dict, count: int, seed: int, message: str
) -> None:
    config = dataclasses.replace(ScrapConfig(), **changes)
    with pytest.raises(ValueError, match=message):
        GenerateScrapPieces(config, count, seed, cache_dir=tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_a_capped_hull_keeps_the_extremes_inside_the_full_hull() -> None:
    rng = np.random.default_rng(5)
    # A bent tube's worth of points: a dense ring swept along a curve.
    angles = rng.uniform(0, 2 * np.pi, 80)
    along = rng.uniform(0, 0.04, 80)
    points = np.column_stack([along, 0.006 * np.cos(angles) + 0.1 * along**2,
                              0.006 * np.sin(angles)])
    full = ComputeConvexHullMesh(points)
    capped = ComputeConvexHullMesh(points, max_vertices=16)
    assert len(full.vertices) > 16 and len(capped.vertices) == 16
    _AssertClosedAndConsistent(capped.vertices, capped.faces)
    # Its corners are corners of the full hull, so it lies inside it...
    assert all(np.any(np.all(np.isclose(full.vertices, corner), axis=1))
               for corner in capped.vertices)
    # ...and it keeps the extremes: the extents within 10% and most of the volume.
    np.testing.assert_allclose(np.ptp(capped.vertices, axis=0), np.ptp(full.vertices, axis=0),
                               rtol=0.1)
    assert ConvexHull(capped.vertices).volume > 0.75 * ConvexHull(full.vertices).volume
    again = ComputeConvexHullMesh(points, max_vertices=16)
    np.testing.assert_array_equal(again.vertices, capped.vertices)
