"""The planner: a LeafSystem state machine that runs the sort episode's action loop.

Modes: SETTLING (wait until every piece is still, then judge the last action from the plant
state and ask the policy for the next one), EXECUTING (follow the primitive's motion plan while
watching finger contacts and the pad opening; at the end of a grasp's carry, look at the tray
again and carry on to another bin if it says so, episode.bin_check), CLEARING (between
actions, take a piece still on the gripper back over the bin it was grasped for and shake
it off, motion.clear_attempts and final_clear_attempts; planning/clearing.py), DONE. The
state lives in the context's abstract state, updated by one periodic unrestricted update, so
a context can be cloned and replayed.
"""

import dataclasses
import enum

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import ContactResults
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from planning.actions import (
    Action,
    ActionRecord,
    FailedGrasps,
    GraspAction,
    GripperClear,
    Outcome,
)
from planning.bin_check import (
    BACK_TO_TRAY,
    BinCheck,
    CheckBin,
    HeightAboveFloor,
    LiftedPieceClassifier,
    TrayView,
    ViewTray,
)
from planning.clearing import ClearInProgress, PlanClear, RecordClear, Riders, UpdateRiders
from planning.judge import (
    HELD,
    TRAY,
    FingerContactForces,
    JudgeAction,
    MaximumPieceSpeed,
    PiecePositions,
    PinchedBodies,
    TrackedPiece,
    WorkspaceRegions,
)
from planning.motion import MotionPlan
from planning.policy_system import PolicyRequest
from planning.primitives import (
    PlanGrasp,
    PlanPush,
    PlanRedirect,
    PlanReleaseRetry,
    PlanReturnToTray,
    PrimitiveGeometry,
)
from planning.record_fields import (
    ActionParameters,
    BinCheckFields,
    Clutter,
    DepthsDownPads,
    OffsetsAcrossPads,
    Rounded,
)
from scrapsort.scenario import EpisodeConfig

# A contact force above this between the fingers and a piece before the pads close means the
# fingers landed on a piece, N.
COLLISION_FORCE = 2.0
# A piece both fingers press on with at least this force each when the pads have closed is
# pinched between them, N (a piece resting against one pad presses with its weight, 0.1-0.3
# N; the pads grip with tens of newtons).
PINCH_FORCE = 1.0
# ... along the pads' closing axis, within acos of this of it: a pad resting on a piece from
# above, as when the closing pads have pushed it out from between them, presses across it.
PINCH_COSINE = 0.5
# Shortest wait after an action before judging it, s.
MINIMUM_SETTLE_WAIT = 0.2
# A tcp farther than this from its commanded position, while it reaches for the action's
# contact, during an action that achieved nothing means differential IK could not follow the
# motion (out of reach, joint limits), m.
UNREACHABLE_TRACKING_ERROR = 0.03
# A tcp still farther than this from the pose it holds between actions when the settle times
# out means the arm is stuck (differential IK found no way there, as when a wrist's turn ran
# into its joint limit): no later action could be executed, so the episode ends, m.
ARM_STUCK_ERROR = 0.03
# The phase whose end closes an action's reach: the tcp's tracking error counts until then.
# Later, on the fast moves to a bin and home, the arm lags at its joint speed limit without
# that saying anything about the action.
REACH_PHASE = {"grasp": "close", "push": "sweep"}


class Mode(enum.Enum):
    SETTLING = "settling"
    EXECUTING = "executing"
    CLEARING = "clearing"
    DONE = "done"


@dataclasses.dataclass(frozen=True)
class PlannerState:
    mode: Mode
    mode_start_time: float
    minimum_wait: float
    X_WT_hold: RigidTransform
    opening_hold: float
    plan: MotionPlan | None = None
    action: Action | None = None
    action_index: int = 0
    action_start_time: float = 0.0
    locations_before: tuple[str, ...] = ()
    positions_before: np.ndarray | None = None
    peak_force: float = 0.0
    # The largest finger contact force on a piece or a tray wall before the pads close, N.
    approach_force: float = 0.0
    width_at_close: float | None = None
    # The pieces both pads pressed on when they had closed (PINCH_FORCE).
    pinched_at_close: tuple[str, ...] = ()
    width_after_lift: float | None = None
    held_after_lift: tuple[str, ...] = ()
    # Pieces still in the air when the pads have opened over the bin, after the last release
    # retry (None until then), and the retries made (motion.release_retries).
    held_after_release: tuple[str, ...] | None = None
    # Pieces in the air when the pads begin to open over the bin (None until then).
    held_at_release: tuple[str, ...] | None = None
    release_retries: int = 0
    # Finger contact force at the top of the lift, and the held pieces' poses in the finger
    # frame then; the largest slip since; finger forces by piece body; the tcp's largest
    # tracking error while it reaches (REACH_PHASE).
    force_at_lift: float | None = None
    X_FPieces_lift: tuple[tuple[int, RigidTransform], ...] = ()  # (body index, X_FP).
    slip: float | None = None
    forces_by_body: tuple[tuple[int, float], ...] = ()
    tracking_error: float = 0.0
    # The tray's detections when the grasp began, and the look at them from above the bin
    # (episode.bin_check; None until it ran).
    tray_before: TrayView | None = None
    bin_check: BinCheck | None = None
    # The pieces in the air when the check ran: none, and what it sent back to the tray was
    # lost in the carry before (a drop, not a returned multi-pick).
    held_at_check: tuple[str, ...] = ()
    last_grasp_failed: bool = False
    pushes_without_effect: int = 0
    # (x, y, theta) of the grasps that failed since an action last moved a piece.
    failed_grasps_on_scene: tuple[tuple[float, float, float], ...] = ()
    records: tuple[ActionRecord, ...] = ()
    # The clear under way; the clears made since the last action started; every finished
    # clear; the pieces on the gripper when the last action settled, with their bins.
    clearing: ClearInProgress | None = None
    clear_attempts: int = 0
    clears: tuple[GripperClear, ...] = ()
    riders: Riders = ()
    done_reason: str | None = None


# The brush stands (its body z axis within 20 degrees of the world's) in its holder and in
# the pads; lower, it has fallen over.
BRUSH_STANDING_COSINE = float(np.cos(np.deg2rad(20.0)))


class Planner(LeafSystem):
    """Asks the policy for actions and executes them as motion plans.

    Input ports:
        body_poses, body_spatial_velocities, contact_results: from the station's plant.
        gripper_width: the opening between the pads, m.
        action: the policy's next action (evaluated only when the arm is idle and settled).
        detections: list[Detection], the policy's; read when a grasp begins and at the end of
            its carry (episode.bin_check); optional: unconnected, no check runs.
        depth_image: ImageDepth32F, the camera's, read with the detections by the bin check
            to count the tray's pixels by height (with ``floor_depth``); optional.
        rgb_image: ImageRgba8U, the camera's, kept with the look before a grasp for the bin
            check's ``lifted_look``; optional, read only with one.
    Output ports:
        X_WT_desired: the commanded tcp pose (RigidTransform).
        gripper_command: the commanded pad opening, m.
        policy_request: PolicyRequest for the policy system (from the state alone).
    """

    def __init__(self, *, pieces: list[TrackedPiece], finger_bodies: set[int],
                 finger_geometry_bodies: dict, piece_geometry_bodies: dict,
                 wall_geometry_bodies: dict, brush_body_index: int,
                 tcp_body_index: int, X_BT: RigidTransform,
                 regions: WorkspaceRegions, geometry: PrimitiveGeometry, episode: EpisodeConfig,
                 initial_settle_time: float, tray_pixels: np.ndarray | None = None,
                 floor_depth: np.ndarray | None = None,
                 lifted_look: LiftedPieceClassifier | None = None):
        super().__init__()
        # The bin check's look at the lifted pieces' silhouettes (bin_check.CheckBin); None:
        # the masks' classes alone.
        self._lifted_look = lifted_look
        # The image pixels over the tray floor (bin_check.TrayPixels), where the bin check
        # looks; None: the whole image. The depth each pixel reads on the bare floor
        # (bin_check.FloorDepth), for the heights; None: the check counts mask areas only.
        self._tray_pixels = tray_pixels
        self._floor_depth = floor_depth
        self._pieces = list(pieces)
        # Each finger geometry's finger body index.
        self._finger_geometry_bodies = dict(finger_geometry_bodies)
        self._piece_geometry_bodies = dict(piece_geometry_bodies)
        self._piece_names = {piece.body_index: piece.name for piece in pieces}
        # What the fingers' contacts are read against, by geometry: the pieces, and the tray
        # walls (fingers landing on a wall collide). One pass over the contacts serves both.
        self._touched_geometry_bodies = {**piece_geometry_bodies, **wall_geometry_bodies}
        self._wall_bodies = set(wall_geometry_bodies.values())
        self._tcp_body_index = tcp_body_index
        self._X_BT = X_BT
        self._left_finger_index = min(finger_bodies)
        self._brush_body_index = brush_body_index
        self._regions = regions
        self._geometry = geometry
        self._episode = episode

        self._body_poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()])
        )
        self._body_velocities = self.DeclareAbstractInputPort(
            "body_spatial_velocities", AbstractValue.Make([SpatialVelocity()])
        )
        self._contact_results = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(ContactResults())
        )
        self._gripper_width = self.DeclareVectorInputPort("gripper_width", 1)
        self._action = self.DeclareAbstractInputPort("action", AbstractValue.Make(object()))
        self._detections = self.DeclareAbstractInputPort("detections", AbstractValue.Make([]))
        self._depth_image = self.DeclareAbstractInputPort(
            "depth_image", AbstractValue.Make(ImageDepth32F()))
        self._rgb_image = self.DeclareAbstractInputPort(
            "rgb_image", AbstractValue.Make(ImageRgba8U()))
        self._classes = tuple(sorted(geometry.bin_centers))

        initial = PlannerState(
            mode=Mode.SETTLING, mode_start_time=0.0, minimum_wait=initial_settle_time,
            X_WT_hold=geometry.X_WT_home, opening_hold=geometry.motion.pregrasp_opening,
        )
        self._state_index = self.DeclareAbstractState(AbstractValue.Make(initial))
        self.DeclarePeriodicUnrestrictedUpdateEvent(episode.planner_period, 0.0, self._Update)

        state_and_time = {self.abstract_state_ticket(self._state_index), self.time_ticket()}
        self.DeclareAbstractOutputPort(
            "X_WT_desired", lambda: AbstractValue.Make(RigidTransform()), self._CalcPose,
            prerequisites_of_calc=state_and_time,
        )
        self.DeclareVectorOutputPort(
            "gripper_command", 1, self._CalcOpening, prerequisites_of_calc=state_and_time
        )
        self.DeclareAbstractOutputPort(
            "policy_request", lambda: AbstractValue.Make(PolicyRequest(0, False)),
            self._CalcRequest,
            prerequisites_of_calc={self.abstract_state_ticket(self._state_index)},
        )

    def GetPlannerState(self, context) -> PlannerState:
        """The planner's state in its (sub)context."""
        return context.get_abstract_state(self._state_index).get_value()

    # Outputs.
    def _CalcPose(self, context, output) -> None:
        state = self.GetPlannerState(context)
        if state.mode in (Mode.EXECUTING, Mode.CLEARING):
            output.set_value(state.plan.PoseAt(context.get_time()))
        else:
            output.set_value(state.X_WT_hold)

    def _CalcOpening(self, context, output: BasicVector) -> None:
        state = self.GetPlannerState(context)
        if state.mode in (Mode.EXECUTING, Mode.CLEARING):
            output.SetAtIndex(0, state.plan.OpeningAt(context.get_time()))
        else:
            output.SetAtIndex(0, state.opening_hold)

    def _CalcRequest(self, context, output) -> None:
        state = self.GetPlannerState(context)
        output.set_value(PolicyRequest(state.action_index, state.last_grasp_failed,
                                       state.pushes_without_effect,
                                       state.failed_grasps_on_scene,
                                       FailedGrasps(state.records)))

    # The state machine.
    def _Update(self, context, abstract_state) -> None:
        state = self.GetPlannerState(context)
        if state.mode == Mode.EXECUTING:
            state = self._WatchExecution(context, state)
        elif state.mode == Mode.CLEARING:
            state = self._FollowClear(context, state)
        elif state.mode == Mode.SETTLING:
            state = self._SettleAndDecide(context, state)
        abstract_state.get_mutable_abstract_state(self._state_index).set_value(state)

    def _Locations(self, positions: np.ndarray) -> tuple[str, ...]:
        return tuple(self._regions.Locate(p) for p in positions)

    def _WatchExecution(self, context, state: PlannerState) -> PlannerState:
        time = context.get_time()
        plan = state.plan
        contacts = self._contact_results.Eval(context)
        forces = FingerContactForces(contacts, self._finger_geometry_bodies,
                                     self._touched_geometry_bodies)
        wall_force = max((forces.pop(body, 0.0) for body in self._wall_bodies), default=0.0)
        force = max(forces.values(), default=0.0)
        by_body = dict(state.forces_by_body)
        for body, value in forces.items():
            by_body[body] = max(by_body.get(body, 0.0), value)
        poses = self._body_poses.Eval(context)
        updates = {"peak_force": max(state.peak_force, force),
                   "forces_by_body": tuple(sorted(by_body.items()))}
        reach = plan.phases.get(REACH_PHASE[_ActionType(state.action)])
        if reach is None or time <= reach[1]:
            error = float(np.linalg.norm(self._TcpPose(poses).translation()
                                         - plan.PoseAt(time).translation()))
            updates["tracking_error"] = max(state.tracking_error, error)
        close = plan.phases.get("close")
        if close is not None and time < close[0]:
            updates["approach_force"] = max(state.approach_force, force, wall_force)
        width = float(self._gripper_width.Eval(context)[0])
        if close is not None and time >= close[1] and state.width_at_close is None:
            updates["width_at_close"] = width
            closing_axis_W = poses[self._left_finger_index].rotation().col(1)  # y_F.
            pinched = PinchedBodies(contacts, self._finger_geometry_bodies,
                                    self._piece_geometry_bodies, closing_axis_W, PINCH_FORCE,
                                    PINCH_COSINE)
            updates["pinched_at_close"] = tuple(sorted(self._piece_names[body]
                                                       for body in pinched))
        lift = plan.phases.get("lift")
        X_WF = poses[self._left_finger_index]
        if lift is not None and time >= lift[1] and state.width_after_lift is None:
            updates["width_after_lift"] = width
            updates["force_at_lift"] = force
            held = self._HeldPieces(poses)
            updates["held_after_lift"] = held
            updates["X_FPieces_lift"] = tuple(
                (piece.body_index, X_WF.InvertAndCompose(poses[piece.body_index]))
                for piece in self._pieces if piece.name in held)
        carry = plan.phases.get("carry")
        if (state.tray_before is not None and state.bin_check is None and carry is not None
                and time >= carry[1]):
            check = CheckBin(state.action.target_bin, self._classes, state.tray_before,
                             self._ViewTray(context),
                             self._episode.bin_check, self._lifted_look)
            updates["bin_check"] = check
            updates["held_at_check"] = self._HeldPieces(poses)
            if check.bin != state.action.target_bin:
                start = (time, plan.PoseAt(time), plan.OpeningAt(time))
                redirect = (PlanReturnToTray(*start, (state.action.x, state.action.y),
                                             self._geometry)
                            if check.bin == BACK_TO_TRAY
                            else PlanRedirect(*start, check.bin, self._geometry))
                plan = dataclasses.replace(redirect, phases={**plan.phases, **redirect.phases})
                updates["plan"] = plan
        release = plan.phases.get("release")
        if release is not None and time >= release[0] and state.held_at_release is None:
            updates["held_at_release"] = self._HeldPieces(poses)
        if release is not None and time >= release[1] and state.held_after_release is None:
            held = self._HeldPieces(poses)
            over = state.action.target_bin if state.bin_check is None else state.bin_check.bin
            # A piece that rode along from an earlier grasp for another bin is not shaken
            # off over this one: the clear takes it to its own.
            rider_bins = dict(state.riders)
            if (any(rider_bins.get(name, over) == over for name in held)
                    and state.release_retries < self._geometry.motion.release_retries):
                # A piece stayed on a pad: shake it off (re-closing first from the second try
                # on) before going home. The earlier phases keep their times.
                retry = PlanReleaseRetry(time, plan.PoseAt(release[1]),
                                         state.release_retries >= 1,
                                         None if over == BACK_TO_TRAY else over,
                                         self._geometry)
                plan = dataclasses.replace(retry, phases={**plan.phases, **retry.phases})
                updates["plan"] = plan
                updates["release_retries"] = state.release_retries + 1
            else:
                updates["held_after_release"] = held
        if state.X_FPieces_lift and release is not None and time <= release[0]:
            slip = state.slip or 0.0
            for body_index, X_FP_lift in state.X_FPieces_lift:
                X_FP = X_WF.InvertAndCompose(poses[body_index])
                slip = max(slip, float(np.linalg.norm(
                    X_FP.translation() - X_FP_lift.translation())))
            updates["slip"] = slip
        if time >= self._episode.max_sim_time:
            state = dataclasses.replace(state, **updates)
            positions = PiecePositions(poses, self._pieces)
            state = self._RecordOutcome(state, time, positions, self._Locations(positions),
                                        timed_out=True)
            return dataclasses.replace(state, mode=Mode.DONE, done_reason="time_budget")
        if time >= plan.end_time:
            updates.update(_SettleAfter(plan, time))
        return dataclasses.replace(state, **updates)

    def _SettleAndDecide(self, context, state: PlannerState) -> PlannerState:
        time = context.get_time()
        elapsed = time - state.mode_start_time
        speed = MaximumPieceSpeed(self._body_velocities.Eval(context), self._pieces)
        poses = self._body_poses.Eval(context)
        arm_error = float(np.linalg.norm(self._TcpPose(poses).translation()
                                         - state.X_WT_hold.translation()))
        # The arm may still be catching up with the end of its plan (it lags at its joint
        # speed limit on the fast moves): it has to arrive too.
        arrived = arm_error <= ARM_STUCK_ERROR
        settled = (elapsed >= state.minimum_wait and speed < self._episode.settle_speed
                   and arrived)
        if not settled and elapsed < state.minimum_wait + self._episode.settle_timeout:
            return state
        positions = PiecePositions(poses, self._pieces)
        locations = self._Locations(positions)
        judged = state.action is not None
        if judged:
            state = self._RecordOutcome(state, time, positions, locations)
        if state.clearing is not None:
            state = self._RecordClear(state, time, locations)
        held = tuple(piece.name for piece, location in zip(self._pieces, locations, strict=True)
                     if location == HELD)
        state = dataclasses.replace(state, riders=UpdateRiders(state.riders, held, state.records))
        motion, clear = self._geometry.motion, None
        # With the tray empty no action follows: the clears left are all there is.
        attempts = motion.clear_attempts + (0 if TRAY in locations
                                            else motion.final_clear_attempts)
        if (arrived and time < self._episode.max_sim_time
                and state.clear_attempts < attempts):
            clear = PlanClear(state.riders, state.records, time, state.X_WT_hold,
                              self._geometry)
        if clear is not None:
            plan, clearing = clear
            return dataclasses.replace(
                state, mode=Mode.CLEARING, mode_start_time=time, plan=plan,
                clearing=clearing, clear_attempts=state.clear_attempts + 1)
        if TRAY not in locations:
            return dataclasses.replace(state, mode=Mode.DONE, done_reason="workspace_empty")
        if not arrived:
            return dataclasses.replace(state, mode=Mode.DONE, done_reason="arm_stuck")
        if state.action_index >= self._episode.max_actions:
            return dataclasses.replace(state, mode=Mode.DONE, done_reason="action_budget")
        if time >= self._episode.max_sim_time:
            return dataclasses.replace(state, mode=Mode.DONE, done_reason="time_budget")
        if judged:
            # The policy's request is computed from the context's state, which this update
            # has not written yet: it is asked at the next update, knowing this outcome.
            return state
        action = self._action.Eval(context)
        if action is None:
            # The policy sees no piece it can grasp or push (or none at all).
            return dataclasses.replace(state, mode=Mode.DONE, done_reason="no_action")
        tray_before = None
        if isinstance(action, GraspAction):
            plan = PlanGrasp(action, time, state.X_WT_hold, self._geometry)
            if self._episode.bin_check.enabled and self._detections.HasValue(context):
                tray_before = self._ViewTray(context, keep_frame=self._lifted_look is not None)
        else:
            X_WBrush = poses[self._brush_body_index]
            if X_WBrush.rotation().matrix()[2, 2] < BRUSH_STANDING_COSINE:
                # The brush fell (knocked out of the pads by a push): the primitive fetches it
                # standing in its holder only, so no push can follow.
                return dataclasses.replace(state, mode=Mode.DONE, done_reason="brush_lost")
            plan = PlanPush(action, time, state.X_WT_hold, X_WBrush, self._geometry)
        return dataclasses.replace(
            state, mode=Mode.EXECUTING, mode_start_time=time, plan=plan, action=action,
            action_start_time=time, locations_before=locations, positions_before=positions,
            peak_force=0.0, approach_force=0.0, width_at_close=None, pinched_at_close=(),
            width_after_lift=None,
            held_after_lift=(), held_after_release=None, held_at_release=None,
            release_retries=0, force_at_lift=None,
            X_FPieces_lift=(), slip=None,
            forces_by_body=(), tracking_error=0.0, clear_attempts=0,
            tray_before=tray_before, bin_check=None, held_at_check=(),
        )

    def _ViewTray(self, context, keep_frame: bool = False) -> TrayView:
        """The bin check's look at the tray: the detections, and the heights above the floor
        where the depth image is connected; with ``keep_frame``, the colour and depth images
        too (for the lifted look), where both are connected."""
        height = rgb = depth = None
        if self._floor_depth is not None and self._depth_image.HasValue(context):
            depth = self._depth_image.Eval(context).data[:, :, 0]
            height = HeightAboveFloor(depth, self._floor_depth)
        if keep_frame and depth is not None and self._rgb_image.HasValue(context):
            # Copies: the view outlives the images the ports hold now.
            rgb = self._rgb_image.Eval(context).data[:, :, :3].copy()
            depth = depth.copy()
        return ViewTray(self._detections.Eval(context), self._tray_pixels, height,
                        rgb=rgb, depth=depth if rgb is not None else None)

    def _FollowClear(self, context, state: PlannerState) -> PlannerState:
        """Follows the clear's plan; then settles as after an action (nothing to judge)."""
        time = context.get_time()
        if time >= self._episode.max_sim_time:
            positions = PiecePositions(self._body_poses.Eval(context), self._pieces)
            state = self._RecordClear(state, time, self._Locations(positions))
            return dataclasses.replace(state, mode=Mode.DONE, done_reason="time_budget")
        if time < state.plan.end_time:
            return state
        return dataclasses.replace(state, plan=None, **_SettleAfter(state.plan, time))

    def _RecordClear(self, state: PlannerState, time: float,
                     locations: tuple[str, ...]) -> PlannerState:
        where = {piece.name: location
                 for piece, location in zip(self._pieces, locations, strict=True)}
        clear = RecordClear(state.clearing, state.action_index - 1, time, where)
        return dataclasses.replace(state, clearing=None, clears=state.clears + (clear,))

    def _TcpPose(self, poses) -> RigidTransform:
        """X_WT: where the tcp is, from the plant's body poses."""
        return poses[self._tcp_body_index].multiply(self._X_BT)

    def _HeldPieces(self, poses) -> tuple[str, ...]:
        """The pieces in the air (above the held height), by name."""
        positions = PiecePositions(poses, self._pieces)
        return tuple(piece.name for piece, p in zip(self._pieces, positions, strict=True)
                     if p[2] > self._regions.held_height)

    def _RecordOutcome(self, state: PlannerState, time: float, positions: np.ndarray,
                       locations: tuple[str, ...], timed_out: bool = False) -> PlannerState:
        action = state.action
        action_type = _ActionType(action)
        judgement = JudgeAction(
            action_type=action_type, pieces=self._pieces,
            locations_before=list(state.locations_before), locations_after=list(locations),
            positions_before=state.positions_before, positions_after=positions,
            held_after_lift=list(state.held_after_lift),
            approach_contact_force=state.approach_force, collision_force=COLLISION_FORCE,
            tracking_error=state.tracking_error, unreachable_error=UNREACHABLE_TRACKING_ERROR,
            timed_out=timed_out, held_after_release=tuple(state.held_after_release or ()),
            held_at_release=tuple(state.held_at_release or ()),
            returned_to_tray=(state.bin_check is not None
                              and state.bin_check.bin == BACK_TO_TRAY
                              and bool(state.held_at_check)),
            pinched_at_close=state.pinched_at_close,
        )
        held = set(state.held_after_lift)
        forces = dict(state.forces_by_body)
        neighbour_force = max((forces.get(piece.body_index, 0.0) for piece in self._pieces
                               if piece.name not in held), default=0.0)
        carried = held | set(judgement.pieces_into_bins)
        record = ActionRecord(
            index=state.action_index,
            start_time=round(state.action_start_time, 4),
            end_time=round(time, 4),
            action_type=action_type,
            parameters=ActionParameters(action),
            confidence=float(action.confidence),
            outcome=judgement.outcome.value,
            failure_cause=judgement.failure_cause,
            peak_finger_contact_force=round(state.peak_force, 3),
            width_at_close=Rounded(state.width_at_close),
            pieces_pinched_at_close=list(state.pinched_at_close),
            width_after_lift=Rounded(state.width_after_lift),
            pieces_moved=judgement.pieces_moved,
            pieces_into_bins=judgement.pieces_into_bins,
            pieces_out_of_workspace=judgement.pieces_out_of_workspace,
            **Clutter(action, state.positions_before, state.locations_before),
            finger_force_at_lift=Rounded(state.force_at_lift, 3),
            offset_across_pads_at_lift=OffsetsAcrossPads(state.X_FPieces_lift,
                                                         self._piece_names),
            depth_down_pads_at_lift=DepthsDownPads(state.X_FPieces_lift,
                                                   self._piece_names, self._X_BT),
            slip_during_transport=Rounded(state.slip),
            neighbour_contact_force=round(neighbour_force, 3),
            pieces_disturbed=[name for name in judgement.pieces_moved if name not in carried],
            pieces_lifted=sorted(state.held_after_lift),
            tracking_error=round(state.tracking_error, 5),
            release_retries=state.release_retries,
            **BinCheckFields(state.bin_check),
        )
        last_grasp_failed = state.last_grasp_failed
        if action_type == "grasp":
            last_grasp_failed = judgement.outcome != Outcome.SORTED_CORRECTLY
        pushes_without_effect = (state.pushes_without_effect + 1
                                 if judgement.outcome == Outcome.NO_EFFECT else 0)
        failed_grasps = state.failed_grasps_on_scene
        if judgement.pieces_moved:
            failed_grasps = ()
        elif action_type == "grasp" and judgement.outcome != Outcome.SORTED_CORRECTLY:
            failed_grasps = failed_grasps + ((action.x, action.y, action.theta),)
        return dataclasses.replace(
            state, action=None, plan=None, action_index=state.action_index + 1,
            last_grasp_failed=last_grasp_failed, pushes_without_effect=pushes_without_effect,
            failed_grasps_on_scene=failed_grasps, records=state.records + (record,),
        )


def _SettleAfter(plan: MotionPlan, time: float) -> dict:
    """The state's changes when a plan has run out: settle, holding where it ended."""
    return {"mode": Mode.SETTLING, "mode_start_time": time, "minimum_wait": MINIMUM_SETTLE_WAIT,
            "X_WT_hold": plan.PoseAt(plan.end_time),
            "opening_hold": plan.OpeningAt(plan.end_time)}


def _ActionType(action: Action) -> str:
    return "grasp" if isinstance(action, GraspAction) else "push"
