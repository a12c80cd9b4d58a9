"""The training station: the sort station's grasp physics with a floating 2F-85 instead of the arm.

Self-supervised Grasp Network training needs thousands of grasps; the UR5's dynamics and
differential IK cost most of a station step and add nothing to what decides a grasp. Here the
2F-85 (its model file, pads, finger servo, grip force limit and controller) hangs from a stiff
gantry of four actuated joints, x, y, z (prismatic) and yaw (revolute), whose positions are
exactly the tcp's position and the pads' closing angle theta. The plant (SAP, the scenario's
plant_config and time step), the table, tray and bins, the pieces and the overhead camera are
the station's own builders. The gantry's joints are the plant's implicit PD actuators (with a
gravity feedforward on z), driven by ``GantryPlanFollower`` from the grasp primitive's tcp
motion plan.
"""

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (
    ModelInstanceIndex,
    PdControllerGains,
    PrismaticJoint,
    RevoluteJoint,
    SpatialInertia,
)
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from diagrams.station import (
    AddGripperController,
    AddOverheadCamera,
    AddWorkspacePlant,
    ConfigureGripper,
    FilterRigidPieceHullPairs,
)
from models import AddScrapsortPackage
from models.robot import GRIPPER_URL, TCP_FRAME_NAME
from models.scrap.generator import ScrapPiece
from planning.motion import MotionBuilder, MotionPlan, NearestEquivalentAngle, TopDownGripperPose
from scrapsort.scenario import Scenario

GANTRY_JOINT_NAMES = ("gantry_x", "gantry_y", "gantry_z", "gantry_yaw")
GANTRY_INSTANCE_NAME = "gantry"
GRIPPER_INSTANCE_NAME = "robotiq_2f85"
# Gravity, m/s^2 (Drake's default), for the z joint's feedforward.
GRAVITY = 9.81


@dataclasses.dataclass(frozen=True)
class GantryConfig:
    """The floating gripper's servo. Stiff, like the UR5's position servo at the tcp."""

    # Stiffness (N/m) and damping (N s/m) of the x, y and z joints.
    linear_position_gain: float = 1.0e5
    linear_damping_gain: float = 1.0e3
    # Stiffness (N m/rad) and damping (N m s/rad) of the yaw joint.
    yaw_position_gain: float = 200.0
    yaw_damping_gain: float = 2.0
    # Masses of the carriages (x, y, z, yaw), kg: about a UR5 wrist's share of the arm.
    carriage_masses: tuple[float, float, float, float] = (1.0, 1.0, 0.5, 0.2)


def GantryPositions(X_WT: RigidTransform, yaw_reference: float = 0.0) -> np.ndarray:
    """The gantry joint positions (x, y, z, yaw) that put the tcp at a top-down pose X_WT.

    The yaw is the pads' closing angle, the equivalent (mod 2 pi) nearest yaw_reference.
    """
    y_axis = X_WT.rotation().matrix()[:, 1]
    theta = float(np.arctan2(y_axis[1], y_axis[0]))
    return np.array([*X_WT.translation(),
                     NearestEquivalentAngle(theta, yaw_reference, 2 * np.pi)])


def AddGantryGripper(plant: MultibodyPlant, parser: Parser, scenario: Scenario,
                     config: GantryConfig) -> tuple[ModelInstanceIndex, ModelInstanceIndex]:
    """Adds the four-joint gantry and the 2F-85 on its last carriage; returns (gantry, gripper).

    The yaw carriage's frame C is the tcp frame turned so that the gripper points down:
    X_CT = TopDownGripperPose(0, 0, 0, 0), so that C = (x, y, z, yaw) gives
    X_WT = TopDownGripperPose(x, y, z, yaw).
    """
    gantry = plant.AddModelInstance(GANTRY_INSTANCE_NAME)
    parent = plant.world_frame()
    axes = ([1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, 1])
    for name, axis, mass in zip(GANTRY_JOINT_NAMES, axes, config.carriage_masses, strict=True):
        body = plant.AddRigidBody(f"{name}_carriage", gantry,
                                  SpatialInertia.SolidBoxWithMass(mass, 0.05, 0.05, 0.05))
        joint_type = RevoluteJoint if name == "gantry_yaw" else PrismaticJoint
        joint = plant.AddJoint(joint_type(name, parent, body.body_frame(), axis))
        actuator = plant.AddJointActuator(name, joint)
        if name == "gantry_yaw":
            gains = PdControllerGains(p=config.yaw_position_gain, d=config.yaw_damping_gain)
        else:
            gains = PdControllerGains(p=config.linear_position_gain,
                                      d=config.linear_damping_gain)
        actuator.set_controller_gains(gains)
        parent = body.body_frame()
    AddScrapsortPackage(parser)
    (gripper,) = parser.AddModels(url=GRIPPER_URL)
    X_BaseT = plant.GetFrameByName(TCP_FRAME_NAME, gripper).GetFixedPoseInBodyFrame()
    X_CT = TopDownGripperPose(0.0, 0.0, 0.0, 0.0)
    plant.WeldFrames(parent, plant.GetFrameByName("robotiq_base", gripper),
                     X_CT @ X_BaseT.inverse())
    ConfigureGripper(plant, gripper, scenario)
    return gantry, gripper


class GantryPlanFollower(LeafSystem):
    """Plays a tcp motion plan on the gantry and the pads.

    Output ports:
        gantry_desired_state: [x, y, z, yaw, and their rates] of the gantry's PD servo.
        gripper_command: the plan's pad opening, m (for the GripperController).

    State: the plan (abstract), set between simulator advances with ``SetPlan``; before its
    start and after its end the plan's first and last poses are held.
    """

    def __init__(self, initial_plan: MotionPlan):
        super().__init__()
        self._plan_index = self.DeclareAbstractState(AbstractValue.Make(initial_plan))
        state_ticket = {self.abstract_state_ticket(self._plan_index), self.time_ticket()}
        self.DeclareVectorOutputPort("gantry_desired_state", 8, self._CalcGantryState,
                                     prerequisites_of_calc=state_ticket)
        self.DeclareVectorOutputPort("gripper_command", 1, self._CalcGripperCommand,
                                     prerequisites_of_calc=state_ticket)

    def GetPlan(self, context) -> MotionPlan:
        return context.get_abstract_state(self._plan_index).get_value()

    def SetPlan(self, context, plan: MotionPlan) -> None:
        context.get_mutable_abstract_state(self._plan_index).set_value(plan)

    def _CalcGantryState(self, context, output) -> None:
        plan = self.GetPlan(context)
        time = context.get_time()
        X_WT_start = plan.PoseAt(plan.start_time)
        q = GantryPositions(plan.PoseAt(time), GantryPositions(X_WT_start)[3])
        v = np.zeros(4)
        if plan.start_time < time < plan.end_time:
            V_WT = plan.X_WT.GetVelocity(time)  # [angular; translational].
            v = np.array([V_WT[3], V_WT[4], V_WT[5], V_WT[2]])
        output.SetFromVector(np.concatenate([q, v]))

    def _CalcGripperCommand(self, context, output) -> None:
        output.SetFromVector([self.GetPlan(context).OpeningAt(context.get_time())])


def HoldPlan(X_WT: RigidTransform, opening: float, time: float) -> MotionPlan:
    """A plan that holds the tcp at X_WT with the pads commanded to ``opening``."""
    builder = MotionBuilder(time, X_WT, opening)
    builder.Hold(1e-3)
    return builder.Build()


def MakeFloatingGripperStation(scenario: Scenario, *, pieces: list[ScrapPiece],
                               X_WT_home: RigidTransform,
                               gantry_config: GantryConfig | None = None) -> Diagram:
    """Builds the training station: workspace, floating 2F-85, pieces and overhead camera.

    Args:
        scenario: The scenario (plant_config, layout, camera, gripper, motion).
        pieces: The scrap pieces; they start at the plant's default pose (the runner places
            or parks each of them).
        X_WT_home: The tcp pose where the gripper starts and waits (out of the camera's view).
        gantry_config: The gantry's servo; GantryConfig() if not given.

    Returns:
        A diagram named "floating_gripper_station" with subsystems "plant", "scene_graph",
        "gantry.follower" (GantryPlanFollower), "gripper.controller", "camera" and output
        ports ``gripper.width``, ``camera.rgb_image``, ``camera.depth_image``,
        ``camera.label_image``, ``body_poses``, ``contact_results``.
    """
    gantry_config = gantry_config or GantryConfig()
    builder = DiagramBuilder()
    plant, scene_graph, parser, layout = AddWorkspacePlant(builder, scenario)
    gantry, gripper = AddGantryGripper(plant, parser, scenario, gantry_config)
    for piece in pieces:
        parser.AddModels(str(piece.sdf_path))
    home = GantryPositions(X_WT_home)
    for name, q in zip(GANTRY_JOINT_NAMES, home, strict=True):
        plant.GetJointByName(name, gantry).set_default_positions([q])
    plant.Finalize()
    FilterRigidPieceHullPairs(plant, scene_graph, pieces)

    follower = builder.AddNamedSystem(
        "gantry.follower",
        GantryPlanFollower(HoldPlan(X_WT_home, scenario.motion.pregrasp_opening, 0.0)))
    builder.Connect(follower.GetOutputPort("gantry_desired_state"),
                    plant.get_desired_state_input_port(gantry))
    # The z carriage carries everything below it: feed its weight forward, so the stiff servo
    # holds the tcp where the plan says rather than a fraction of a millimetre lower.
    carried_bodies = [plant.GetBodyByName(f"{name}_carriage", gantry)
                      for name in GANTRY_JOINT_NAMES[2:]]
    carried_bodies += [plant.get_body(index) for index in plant.GetBodyIndices(gripper)]
    carried_mass = sum(body.default_mass() for body in carried_bodies)
    feedforward = builder.AddNamedSystem(
        "gantry.gravity_feedforward", ConstantVectorSource([0.0, 0.0, carried_mass * GRAVITY,
                                                            0.0]))
    builder.Connect(feedforward.get_output_port(), plant.get_actuation_input_port(gantry))
    gripper_controller, width_sensor = AddGripperController(builder, plant, gripper, scenario)
    builder.Connect(follower.GetOutputPort("gripper_command"),
                    gripper_controller.get_input_port())
    builder.ExportOutput(width_sensor.get_output_port(), "gripper.width")

    camera = AddOverheadCamera(builder, scene_graph, scenario, layout.X_WCamera)
    builder.ExportOutput(camera.color_image_output_port(), "camera.rgb_image")
    builder.ExportOutput(camera.depth_image_32F_output_port(), "camera.depth_image")
    builder.ExportOutput(camera.label_image_output_port(), "camera.label_image")
    builder.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
    builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
    diagram = builder.Build()
    diagram.set_name("floating_gripper_station")
    return diagram
