"""Gravity compensation of the UR5, as its controller does, fed forward into the joint servo."""

from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import BasicVector, LeafSystem

from models.robot import AddGripper, AddUr5


class Ur5GravityCompensation(LeafSystem):
    """Joint torques that hold the arm (with the 2F-85 on its flange) against gravity.

    The controller's model is the arm and the gripper, without any payload, like the real
    robot's; a grasped piece is the servo's to hold.

    Input ports:
        ur5_state: [q, v] of the six arm joints.
    Output ports:
        torque: feedforward joint torques, N m.
    """

    def __init__(self, X_WBase: RigidTransform):
        super().__init__()
        self._plant = MultibodyPlant(time_step=0.0)
        ur5 = AddUr5(self._plant, X_WBase)
        AddGripper(self._plant, ur5)
        self._plant.Finalize()
        self._ur5 = ur5
        self._plant_context = self._plant.CreateDefaultContext()
        self._ur5_state = self.DeclareVectorInputPort("ur5_state", 12)
        self.DeclareVectorOutputPort("torque", 6, self._CalcTorque)

    def _CalcTorque(self, context, output: BasicVector) -> None:
        q = self._ur5_state.Eval(context)[:6]
        self._plant.SetPositions(self._plant_context, self._ur5, q)
        tau_gravity = self._plant.CalcGravityGeneralizedForces(self._plant_context)
        output.SetFromVector(-self._plant.GetVelocitiesFromArray(self._ur5, tau_gravity))
