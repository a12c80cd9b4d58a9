"""The planner's state machine on its own, with its inputs fixed (planning/planner.py)."""

from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import ContactResults
from pydrake.systems.analysis import Simulator

from planning.actions import GraspAction
from planning.judge import Region, TrackedPiece, WorkspaceRegions
from planning.motion import TopDownGripperPose
from planning.planner import ARM_STUCK_ERROR, Mode, Planner
from planning.primitives import PrimitiveGeometry
from scrapsort.scenario import EpisodeConfig, MotionConfig

# Body indices of the fixed poses: the world, the tcp's body, one piece, the brush, the two
# fingers.
TCP_BODY, PIECE_BODY, BRUSH_BODY, FINGER_BODIES = 1, 2, 3, {4, 5}
X_WT_HOME = TopDownGripperPose(0.45, 0.0, 0.4, 0.0)


def _PlannerAfter(seconds: float, X_WT: RigidTransform):
    """The planner's state after ``seconds`` with the tcp held at X_WT, a piece resting in
    the tray and a grasp of it always on offer."""
    planner = Planner(
        pieces=[TrackedPiece("scrap_000", "Cu", PIECE_BODY)], finger_bodies=FINGER_BODIES,
        finger_geometries=set(), piece_geometry_bodies={}, wall_geometry_bodies={},
        brush_body_index=BRUSH_BODY, tcp_body_index=TCP_BODY, X_BT=RigidTransform(),
        regions=WorkspaceRegions(tray=Region((0.45, 0.0), 0.225, 0.0, 0.2), bins={},
                                 held_height=0.09),
        geometry=PrimitiveGeometry(floor_height=0.01, X_WT_home=X_WT_HOME,
                                   bin_centers={"Cu": (0.1, 0.5, 0.0)}, motion=MotionConfig(),
                                   gripper_speed=0.1, X_WBrushHome=RigidTransform()),
        episode=EpisodeConfig(), initial_settle_time=0.1)
    context = planner.CreateDefaultContext()
    poses = [RigidTransform(), X_WT, RigidTransform([0.45, 0.0, 0.02])] + [X_WT] * 3
    planner.GetInputPort("body_poses").FixValue(context, AbstractValue.Make(poses))
    planner.GetInputPort("body_spatial_velocities").FixValue(
        context, AbstractValue.Make([SpatialVelocity.Zero()] * len(poses)))
    planner.GetInputPort("contact_results").FixValue(context, AbstractValue.Make(
        ContactResults()))
    planner.GetInputPort("gripper_width").FixValue(context, [0.08])
    planner.GetInputPort("action").FixValue(context, AbstractValue.Make(
        GraspAction(x=0.45, y=0.0, theta=0.0, target_bin="Cu", confidence=1.0)))
    simulator = Simulator(planner, context)
    simulator.AdvanceTo(seconds)
    return planner.GetPlannerState(context)


def test_an_arm_that_never_reaches_its_hold_pose_ends_the_episode():
    # The arm where it should be: after the initial settle the planner starts the grasp.
    assert _PlannerAfter(0.5, X_WT_HOME).mode == Mode.EXECUTING
    # The arm a little behind (catching up at its speed limit) is waited for, not given up.
    behind = RigidTransform(X_WT_HOME.rotation(),
                            X_WT_HOME.translation() + [0.0, 0.0, 2 * ARM_STUCK_ERROR])
    waiting = _PlannerAfter(0.5, behind)
    assert waiting.mode == Mode.SETTLING and waiting.done_reason is None
    # Still there when the settle times out: the arm is stuck, and no action is started.
    stuck = _PlannerAfter(0.1 + EpisodeConfig().settle_timeout + 0.1, behind)
    assert stuck.mode == Mode.DONE and stuck.done_reason == "arm_stuck"
    assert stuck.records == () and stuck.action is None
