"""Differential IK for the UR5: tcp pose commands to joint position commands.

The controller side keeps its own plant of the arm alone (the UR5 with a tcp frame where the
2F-85's pads meet), as a real controller would; the station's plant is never shared with it.
"""

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import (
    DifferentialInverseKinematicsIntegrator,
    DifferentialInverseKinematicsParameters,
)
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame

from models import AddScrapsortPackage
from models.robot import GRIPPER_URL, TCP_FRAME_NAME, AddUr5
from scrapsort.scenario import Scenario


def GripperTcpOffset() -> RigidTransform:
    """X_GT: the tcp frame in the 2F-85 base frame, read from the gripper model."""
    plant = MultibodyPlant(time_step=0.0)
    parser = Parser(plant)
    AddScrapsortPackage(parser)
    parser.AddModels(url=GRIPPER_URL)
    return plant.GetFrameByName(TCP_FRAME_NAME).GetFixedPoseInBodyFrame()


def MakeControlPlant(scenario: Scenario) -> MultibodyPlant:
    """The UR5 alone, welded like the station's, with the tcp frame on tool0."""
    plant = MultibodyPlant(time_step=0.0)
    X_WBase = RigidTransform(
        RotationMatrix.MakeZRotation(scenario.arm.base_yaw),
        np.array(scenario.arm.base_position, float),
    )
    ur5 = AddUr5(plant, X_WBase)
    plant.AddFrame(FixedOffsetFrame(TCP_FRAME_NAME, plant.GetFrameByName("tool0", ur5),
                                    GripperTcpOffset()))
    plant.Finalize()
    return plant


def TcpPose(control_plant: MultibodyPlant, q: np.ndarray) -> RigidTransform:
    """Forward kinematics of the tcp in the world at joint angles q."""
    context = control_plant.CreateDefaultContext()
    control_plant.SetPositions(context, q)
    return control_plant.GetFrameByName(TCP_FRAME_NAME).CalcPoseInWorld(context)


def MakeDifferentialIk(
    control_plant: MultibodyPlant, scenario: Scenario
) -> DifferentialInverseKinematicsIntegrator:
    """A DifferentialInverseKinematicsIntegrator from tcp pose to UR5 joint positions."""
    arm = scenario.arm
    parameters = DifferentialInverseKinematicsParameters(
        control_plant.num_positions(), control_plant.num_velocities()
    )
    parameters.set_time_step(arm.control_period)
    speed = arm.joint_speed_limit
    parameters.set_joint_velocity_limits((-speed * np.ones(6), speed * np.ones(6)))
    parameters.set_joint_position_limits(
        (control_plant.GetPositionLowerLimits(), control_plant.GetPositionUpperLimits())
    )
    parameters.set_nominal_joint_position(np.array(arm.home_positions))
    parameters.set_joint_centering_gain(0.1 * np.eye(6))
    integrator = DifferentialInverseKinematicsIntegrator(
        control_plant,
        control_plant.GetFrameByName(TCP_FRAME_NAME),
        arm.control_period,
        parameters,
    )
    integrator.set_name("ur5.differential_ik")
    return integrator
