"""Tests of the UR5 model: the generated URDF against the published DH table (models/ur5_dh.py)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest
from pydrake.geometry import SceneGraph
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import Context, Diagram, DiagramBuilder

from models import ur5_dh, ur5_urdf

REPO_ROOT = Path(__file__).resolve().parents[1]
PACKAGE_XML_PATH = REPO_ROOT / "models" / "package.xml"
UR5_URDF_URL = "package://scrapsort_models/ur5/ur5.urdf"
COMMITTED_URDF_PATH = REPO_ROOT / "models" / "ur5" / "ur5.urdf"

NUM_RANDOM_CONFIGURATIONS = 200
POSITION_TOLERANCE = 1e-3  # [m]
ROTATION_TOLERANCE = 1e-3  # [rad]

ARM_LINK_NAMES = (
    "base_link",
    "base_link_inertia",
    "shoulder_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
)
FIXED_FRAME_NAMES = ("base", "flange", "tool0")
EXPECTED_EFFORT_LIMITS = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)


@dataclasses.dataclass
class LoadedUr5:
    """A finalized plant holding only the UR5 (base_link welded to world), with a context.

    The diagram and its context are kept so that the plant context (owned by them) stays alive.
    """

    diagram: Diagram
    diagram_context: Context
    plant: MultibodyPlant
    scene_graph: SceneGraph
    model_instance: ModelInstanceIndex
    plant_context: Context


@pytest.fixture(scope="module")
def ur5() -> LoadedUr5:
    """Loads the committed URDF by package URL; strict parsing turns any warning into an error."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    parser = Parser(plant)
    parser.SetStrictParsing()
    parser.package_map().AddPackageXml(str(PACKAGE_XML_PATH))
    (model_instance,) = parser.AddModels(url=UR5_URDF_URL)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link", model_instance))
    plant.Finalize()
    diagram = builder.Build()
    diagram_context = diagram.CreateDefaultContext()
    return LoadedUr5(
        diagram=diagram,
        diagram_context=diagram_context,
        plant=plant,
        scene_graph=scene_graph,
        model_instance=model_instance,
        plant_context=plant.GetMyMutableContextFromRoot(diagram_context),
    )


def _SetJointAngles(ur5: LoadedUr5, q: npt.ArrayLike) -> None:
    """Sets the six arm joints by name, so the test does not depend on Drake's position order."""
    for joint_name, angle in zip(ur5_dh.UR5_JOINT_NAMES, np.asarray(q), strict=True):
        ur5.plant.GetJointByName(joint_name, ur5.model_instance).set_angle(
            ur5.plant_context, float(angle)
        )


def _FramePose(ur5: LoadedUr5, frame_name: str, expressed_in_frame_name: str) -> RigidTransform:
    plant = ur5.plant
    return plant.GetFrameByName(frame_name, ur5.model_instance).CalcPose(
        ur5.plant_context, plant.GetFrameByName(expressed_in_frame_name, ur5.model_instance)
    )


def _RandomConfigurations(count: int) -> npt.NDArray[np.float64]:
    generator = np.random.default_rng(seed=20240611)
    position_limits = np.array([row.position_limit for row in ur5_dh.UR5_DH_TABLE])
    return generator.uniform(-position_limits, position_limits, size=(count, ur5_dh.UR5_NUM_JOINTS))


def _PoseErrors(X_expected: RigidTransform, X_actual: RigidTransform) -> tuple[float, float]:
    """Returns (position error [m], rotation angle error [rad]) between two poses."""
    position_error = float(np.linalg.norm(X_expected.translation() - X_actual.translation()))
    R_ExpectedActual = X_expected.rotation().inverse() @ X_actual.rotation()
    return position_error, float(R_ExpectedActual.ToAngleAxis().angle())


def test_tool0_in_base_matches_dh_forward_kinematics(ur5: LoadedUr5) -> None:
    max_position_error, max_rotation_error = 0.0, 0.0
    for q in _RandomConfigurations(NUM_RANDOM_CONFIGURATIONS):
        _SetJointAngles(ur5, q)
        X_BT_drake = _FramePose(ur5, "tool0", "base")
        X_BT_dh = RigidTransform(ur5_dh.DhForwardKinematics(q))
        position_error, rotation_error = _PoseErrors(X_BT_dh, X_BT_drake)
        max_position_error = max(max_position_error, position_error)
        max_rotation_error = max(max_rotation_error, rotation_error)
    print(f"max FK errors: position {max_position_error:.3g} m, rotation {max_rotation_error:.3g}")
    assert max_position_error < POSITION_TOLERANCE
    assert max_rotation_error < ROTATION_TOLERANCE
    # The URDF is generated from the same numbers, so the agreement is at round-off level.
    assert max_position_error < 1e-9
    assert max_rotation_error < 1e-9


def test_zero_configuration_sanity_point(ur5: LoadedUr5) -> None:
    _SetJointAngles(ur5, np.zeros(ur5_dh.UR5_NUM_JOINTS))
    X_BaseLinkTool = _FramePose(ur5, "tool0", "base_link")
    np.testing.assert_allclose(
        X_BaseLinkTool.translation(), [0.81725, 0.19145, -0.005491], rtol=0.0, atol=1e-9
    )
    tool_z_axis_in_base_link = X_BaseLinkTool.rotation().col(2)
    np.testing.assert_allclose(tool_z_axis_in_base_link, [0.0, 1.0, 0.0], rtol=0.0, atol=1e-9)
    # The DH chain agrees, in the DH base frame `base` (base_link turned by pi about z).
    X_BaseLinkBase = _FramePose(ur5, "base", "base_link")
    X_BaseLinkTool_dh = X_BaseLinkBase @ RigidTransform(ur5_dh.DhForwardKinematics(np.zeros(6)))
    assert X_BaseLinkTool_dh.IsNearlyEqualTo(X_BaseLinkTool, 1e-9)


def test_fixed_frames_follow_ur_description(ur5: LoadedUr5) -> None:
    for fixed_frame_name in ("base", "base_link_inertia"):
        X_BaseLinkFrame = _FramePose(ur5, fixed_frame_name, "base_link")
        expected = RigidTransform(RotationMatrix.MakeZRotation(math.pi), [0.0, 0.0, 0.0])
        assert X_BaseLinkFrame.IsNearlyEqualTo(expected, 1e-12), fixed_frame_name
    # tool0 coincides with DH frame 6, i.e. with wrist_3_link; flange has x out of the flange.
    assert _FramePose(ur5, "tool0", "wrist_3_link").IsNearlyEqualTo(RigidTransform(), 1e-12)
    X_ToolFlange = _FramePose(ur5, "flange", "tool0")
    np.testing.assert_allclose(X_ToolFlange.rotation().col(0), [0.0, 0.0, 1.0], atol=1e-12)


def test_joint_origins_match_ros2_layout(ur5: LoadedUr5) -> None:
    """Joint frames equal ur_description's ROS 2 layout (compared as poses, not rpy text)."""
    d1, a2, a3, d4, d5, d6 = (
        ur5_dh.UR5_DH_TABLE[0].d,
        ur5_dh.UR5_DH_TABLE[1].a,
        ur5_dh.UR5_DH_TABLE[2].a,
        ur5_dh.UR5_DH_TABLE[3].d,
        ur5_dh.UR5_DH_TABLE[4].d,
        ur5_dh.UR5_DH_TABLE[5].d,
    )
    half_pi = math.pi / 2
    ros2_layout: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
        "shoulder_pan_joint": ((0.0, 0.0, 0.0), (0.0, 0.0, d1)),
        "shoulder_lift_joint": ((half_pi, 0.0, 0.0), (0.0, 0.0, 0.0)),
        "elbow_joint": ((0.0, 0.0, 0.0), (a2, 0.0, 0.0)),
        "wrist_1_joint": ((0.0, 0.0, 0.0), (a3, 0.0, d4)),
        "wrist_2_joint": ((half_pi, 0.0, 0.0), (0.0, -d5, 0.0)),
        "wrist_3_joint": ((half_pi, math.pi, math.pi), (0.0, d6, 0.0)),
    }
    for joint_name, (rpy, xyz) in ros2_layout.items():
        joint = ur5.plant.GetJointByName(joint_name, ur5.model_instance)
        X_ParentJoint = joint.frame_on_parent().GetFixedPoseInBodyFrame()
        expected = RigidTransform(RollPitchYaw(*rpy), xyz)
        assert X_ParentJoint.IsNearlyEqualTo(expected, 1e-12), joint_name
        assert (
            joint.frame_on_child().GetFixedPoseInBodyFrame().IsNearlyEqualTo(RigidTransform(), 0.0)
        )


def test_names_limits_and_mass(ur5: LoadedUr5) -> None:
    plant = ur5.plant
    for frame_name in (*ARM_LINK_NAMES, *FIXED_FRAME_NAMES):
        assert plant.HasFrameNamed(frame_name, ur5.model_instance), frame_name
    for link_name in ARM_LINK_NAMES:
        assert plant.HasBodyNamed(link_name, ur5.model_instance), link_name

    revolute_joint_names = [
        plant.get_joint(index).name()
        for index in plant.GetJointIndices(ur5.model_instance)
        if plant.get_joint(index).type_name() == "revolute"
    ]
    assert revolute_joint_names == list(ur5_dh.UR5_JOINT_NAMES)
    assert ur5_dh.UR5_JOINT_NAMES == (
        "shoulder_pan_joint",
        "shoulder_lift_joint",
        "elbow_joint",
        "wrist_1_joint",
        "wrist_2_joint",
        "wrist_3_joint",
    )
    assert plant.num_positions(ur5.model_instance) == 6

    full_turn = 2 * math.pi
    expected_position_limits = (full_turn, full_turn, math.pi, full_turn, full_turn, full_turn)
    for joint_name, position_limit, effort_limit in zip(
        ur5_dh.UR5_JOINT_NAMES, expected_position_limits, EXPECTED_EFFORT_LIMITS, strict=True
    ):
        joint = plant.GetJointByName(joint_name, ur5.model_instance)
        np.testing.assert_allclose(joint.position_lower_limits(), [-position_limit], rtol=1e-12)
        np.testing.assert_allclose(joint.position_upper_limits(), [position_limit], rtol=1e-12)
        np.testing.assert_allclose(joint.velocity_lower_limits(), [-3.15], rtol=1e-12)
        np.testing.assert_allclose(joint.velocity_upper_limits(), [3.15], rtol=1e-12)
        # Revolute about the child link's z axis.
        np.testing.assert_array_equal(joint.revolute_axis(), [0.0, 0.0, 1.0])
        assert joint.child_body().name() == joint.frame_on_child().name()
        row = ur5_dh.UR5_DH_TABLE[ur5_dh.UR5_JOINT_NAMES.index(joint_name)]
        assert row.effort_limit == effort_limit

    table_mass = sum(row.link_mass for row in ur5_dh.UR5_DH_TABLE) + ur5_dh.UR5_BASE_MASS
    assert table_mass == pytest.approx(3.7 + 8.393 + 2.33 + 1.219 + 1.219 + 0.1879 + 4.0)
    total_mass = plant.CalcTotalMass(ur5.plant_context, [ur5.model_instance])
    assert total_mass == pytest.approx(table_mass, rel=1e-12)
    for row in ur5_dh.UR5_DH_TABLE:
        link = plant.GetBodyByName(row.link_name, ur5.model_instance)
        assert link.default_mass() == pytest.approx(row.link_mass, rel=1e-12)


def test_centres_of_mass_sit_where_the_dh_table_puts_them(ur5: LoadedUr5) -> None:
    """At random q, each link's COM in `base` equals X_{B,DH_i}(q) * p_DHi_Com."""
    for q in _RandomConfigurations(5):
        _SetJointAngles(ur5, q)
        X_BDhi = np.eye(4)
        for theta, row in zip(q, ur5_dh.UR5_DH_TABLE, strict=True):
            X_BDhi = X_BDhi @ ur5_dh.DhLinkTransform(theta, row.d, row.a, row.alpha)
            p_BCom_dh = X_BDhi[:3, :3] @ np.array(row.com_in_dh_frame) + X_BDhi[:3, 3]
            link = ur5.plant.GetBodyByName(row.link_name, ur5.model_instance)
            p_LinkCom = link.CalcCenterOfMassInBodyFrame(ur5.plant_context)
            p_BCom_drake = _FramePose(ur5, row.link_name, "base") @ p_LinkCom
            np.testing.assert_allclose(p_BCom_drake, p_BCom_dh, rtol=0.0, atol=1e-9)


def test_committed_urdf_matches_generator() -> None:
    committed_text = COMMITTED_URDF_PATH.read_text(encoding="utf-8")
    assert committed_text == ur5_urdf.WriteUr5Urdf(), (
        "models/ur5/ur5.urdf is stale: regenerate it with `python -m models.ur5_dh`."
    )


def test_six_actuators_with_published_effort_limits(ur5: LoadedUr5) -> None:
    plant = ur5.plant
    actuator_indices = plant.GetJointActuatorIndices(ur5.model_instance)
    assert len(actuator_indices) == 6
    assert plant.num_actuated_dofs(ur5.model_instance) == 6
    actuators = [plant.get_joint_actuator(index) for index in actuator_indices]
    assert [actuator.joint().name() for actuator in actuators] == list(ur5_dh.UR5_JOINT_NAMES)
    assert [actuator.name() for actuator in actuators] == list(ur5_dh.UR5_JOINT_NAMES)
    assert [actuator.effort_limit() for actuator in actuators] == list(EXPECTED_EFFORT_LIMITS)


def test_arm_links_do_not_collide_with_each_other(ur5: LoadedUr5) -> None:
    inspector = ur5.scene_graph.model_inspector()
    collision_geometry_count = sum(
        len(ur5.plant.GetCollisionGeometriesForBody(ur5.plant.get_body(index)))
        for index in ur5.plant.GetBodyIndices(ur5.model_instance)
    )
    assert collision_geometry_count > 0
    assert inspector.GetCollisionCandidates() == set()


def test_dh_forward_kinematics_rejects_wrong_length() -> None:
    with pytest.raises(ValueError, match="6 joint angles"):
        ur5_dh.DhForwardKinematics(np.zeros(5))
