"""The robot's model files, added to a plant the same way by the station and the controllers."""

from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex

from models import AddScrapsortPackage, PackageUrl

UR5_URL = PackageUrl("ur5/ur5.urdf")
GRIPPER_URL = PackageUrl("robotiq_2f85/robotiq_2f85.sdf")
TCP_FRAME_NAME = "tcp"


def AddUr5(plant: MultibodyPlant, X_WBase: RigidTransform,
           parser: Parser | None = None) -> ModelInstanceIndex:
    """Adds the UR5 with its base_link welded to the world at X_WBase."""
    parser = parser or Parser(plant)
    AddScrapsortPackage(parser)
    (ur5,) = parser.AddModels(url=UR5_URL)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link", ur5), X_WBase)
    return ur5


def AddGripper(plant: MultibodyPlant, ur5: ModelInstanceIndex,
               parser: Parser | None = None) -> ModelInstanceIndex:
    """Adds the 2F-85 with its mounting face bolted to the UR5's tool0 flange."""
    parser = parser or Parser(plant)
    AddScrapsortPackage(parser)
    (gripper,) = parser.AddModels(url=GRIPPER_URL)
    plant.WeldFrames(plant.GetFrameByName("tool0", ur5),
                     plant.GetFrameByName("robotiq_base", gripper), RigidTransform())
    return gripper
