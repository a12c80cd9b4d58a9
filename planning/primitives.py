"""The paper's two motion primitives as tcp motion plans: grasp (x, y, theta, bin), push.

Both run overhead. A grasp descends with the pads open across theta, closes, lifts, carries the
piece to its bin, releases it and returns home. A push picks the brush from its holder, sweeps a
fixed distance from (x, y) along theta with the bristles just above the tray floor, and puts the
brush back.
"""

import dataclasses

import numpy as np
from pydrake.math import RigidTransform

from planning.actions import GraspAction, PushAction
from planning.motion import (
    ClosingAxisAngle,
    MotionBuilder,
    MotionPlan,
    NearestEquivalentAngle,
    TopDownGripperPose,
)
from scrapsort.scenario import MotionConfig

# The fingertips reach this far beyond the tcp frame (the middle of the pads) along the
# approach axis, m; it matches models/robotiq_2f85/robotiq_2f85.sdf (tips at 0.155 m, tcp at
# 0.137 m from the mounting face), which tests/test_station.py checks.
FINGERTIP_BEYOND_TCP = 0.018


@dataclasses.dataclass(frozen=True)
class PrimitiveGeometry:
    """What the primitives need to know of the station."""

    floor_height: float  # z of the tray floor's top, m.
    X_WT_home: RigidTransform  # The tcp at the arm's home configuration.
    bin_centers: dict[str, tuple[float, float, float]]  # Bin floor top centre, by class.
    motion: MotionConfig
    gripper_speed: float  # Pad opening speed, m/s.
    X_WBrushHome: RigidTransform  # The brush standing in its holder, where a push puts it back.

    def CloseDuration(self, opening: float) -> float:
        return opening / self.gripper_speed + 0.25


def PlanGrasp(action: GraspAction, start_time: float, X_WT_start: RigidTransform,
              geometry: PrimitiveGeometry) -> MotionPlan:
    """The grasp primitive: approach, close, lift, carry to the bin, release, return."""
    motion = geometry.motion
    theta = NearestEquivalentAngle(action.theta, ClosingAxisAngle(X_WT_start))
    z_travel = geometry.floor_height + motion.travel_height
    opening = motion.pregrasp_opening if action.opening is None else action.opening
    builder = MotionBuilder(start_time, X_WT_start, motion.pregrasp_opening)
    builder.SetOpening(opening)  # The pads narrow on the way.
    builder.MoveTo(TopDownGripperPose(action.x, action.y, z_travel, theta),
                   motion.move_duration, "move_to_grasp")
    _ApproachCloseLift(builder, action.x, action.y, theta, geometry, opening,
                       action.fingertip_height)
    _CarryAndRelease(builder, action.target_bin, theta, geometry)
    return builder.Build()


def PlanRedirect(start_time: float, X_WT_start: RigidTransform, opening: float,
                 target_bin: str, geometry: PrimitiveGeometry) -> MotionPlan:
    """Carrying a piece at the end of a grasp's carry, with the pads commanded to ``opening``:
    back over the tray ("redirect") and on to above ``target_bin``, down, release, home (a
    grasp's phases "carry", "lower", "release", "return"), for a piece that the tray says
    belongs in another bin."""
    theta = ClosingAxisAngle(X_WT_start)
    builder = MotionBuilder(start_time, X_WT_start, opening)
    # By way of the home pose's (x, y) at travel height: the straight line between the bins
    # passes over the UR5's base, where the arm is singular.
    home_x, home_y, _ = geometry.X_WT_home.translation()
    builder.MoveTo(TopDownGripperPose(home_x, home_y, geometry.floor_height
                                      + geometry.motion.travel_height, theta),
                   geometry.motion.carry_duration, "redirect")
    _CarryAndRelease(builder, target_bin, theta, geometry)
    return builder.Build()


def PlanReturnToTray(start_time: float, X_WT_start: RigidTransform, opening: float,
                     xy: tuple[float, float], geometry: PrimitiveGeometry) -> MotionPlan:
    """Carrying pieces at the end of a grasp's carry, with the pads commanded to ``opening``:
    back over the tray at ``xy`` (where they were grasped), down to
    motion.return_release_height above its floor, release, home (phases "carry", "lower",
    "release", "return"), for a mixed multi-pick that no bin should take."""
    theta = ClosingAxisAngle(X_WT_start)
    builder = MotionBuilder(start_time, X_WT_start, opening)
    _CarryAndLowerOverTray(builder, xy, theta, geometry)
    _ReleaseAndReturn(builder, geometry)
    return builder.Build()


def _CarryAndLowerOverTray(builder: MotionBuilder, xy: tuple[float, float], theta: float,
                           geometry: PrimitiveGeometry) -> None:
    """At travel height to above the tray at ``xy`` ("carry"), then down to
    motion.return_release_height above its floor ("lower"), the closing axis along theta."""
    motion = geometry.motion
    builder.MoveTo(TopDownGripperPose(*xy, geometry.floor_height + motion.travel_height, theta),
                   motion.carry_duration, "carry")
    builder.MoveTo(TopDownGripperPose(*xy, geometry.floor_height
                                      + motion.return_release_height, theta),
                   motion.lower_duration, "lower")


def _CarryAndRelease(builder: MotionBuilder, target_bin: str, theta: float,
                     geometry: PrimitiveGeometry) -> None:
    """The end of a grasp: carry and lower to the bin, open the pads, return home."""
    _CarryAndLower(builder, target_bin, theta, geometry)
    _ReleaseAndReturn(builder, geometry)


def _ReleaseAndReturn(builder: MotionBuilder, geometry: PrimitiveGeometry) -> None:
    """From where the builder is: open the pads ("release"), then home ("return")."""
    motion = geometry.motion
    builder.SetOpening(motion.pregrasp_opening)
    builder.Hold(geometry.CloseDuration(motion.pregrasp_opening), "release")
    builder.MoveTo(geometry.X_WT_home, motion.move_duration, "return")


def PlanReleaseRetry(start_time: float, X_WT_start: RigidTransform, reclose: bool,
                     over_bin: str | None, geometry: PrimitiveGeometry) -> MotionPlan:
    """Frees a piece that stayed on a pad after the release, then returns home.

    From the release pose, with the pads open: the shake-off (``_ShakeOff``), down at
    motion.shake_height above the floor of the bin ``over_bin`` released over (None: where
    the release was, as over the tray). The phase "release" ends when the shaking, and over
    a bin the way back up, does.
    """
    builder = MotionBuilder(start_time, X_WT_start, geometry.motion.pregrasp_opening)
    _ShakeOff(builder, reclose, geometry, over_bin)
    builder.MoveTo(geometry.X_WT_home, geometry.motion.move_duration, "return")
    return builder.Build()


def PlanClearGripper(start_time: float, X_WT_start: RigidTransform,
                     over: str | tuple[float, float], geometry: PrimitiveGeometry) -> MotionPlan:
    """Between actions: takes a piece still on a pad back over the bin named ``over`` (or,
    given an (x, y), over the tray there, down to motion.return_release_height above its
    floor), shakes it off there (re-closing the pads first) and returns home.

    Phases: "carry" (to above the bin or the tray), "lower", "release" (the shake-off),
    "return".
    """
    motion = geometry.motion
    theta = ClosingAxisAngle(X_WT_start)
    builder = MotionBuilder(start_time, X_WT_start, motion.pregrasp_opening)
    if isinstance(over, str):
        _CarryAndLower(builder, over, theta, geometry)
        _ShakeOff(builder, True, geometry, over)
    else:
        _CarryAndLowerOverTray(builder, over, theta, geometry)
        _ShakeOff(builder, True, geometry)
    builder.MoveTo(geometry.X_WT_home, motion.move_duration, "return")
    return builder.Build()


def _CarryAndLower(builder: MotionBuilder, target_bin: str, theta: float,
                   geometry: PrimitiveGeometry) -> None:
    """At travel height to above the bin ("carry"), then down to the release height
    ("lower"), the pads' closing axis along theta."""
    motion = geometry.motion
    bin_x, bin_y, bin_floor = geometry.bin_centers[target_bin]
    builder.MoveTo(TopDownGripperPose(bin_x, bin_y, geometry.floor_height
                                      + motion.travel_height, theta),
                   motion.carry_duration, "carry")
    builder.MoveTo(TopDownGripperPose(bin_x, bin_y, bin_floor + motion.release_height, theta),
                   motion.lower_duration, "lower")


def _ShakeOff(builder: MotionBuilder, reclose: bool, geometry: PrimitiveGeometry,
              over_bin: str | None = None) -> None:
    """From where the builder is, pads open: over a bin (``over_bin``), first straight down
    to motion.shake_height above its floor; optionally closes and reopens the pads (a piece
    wedged on one pad is pushed off it by the other), then shakes the gripper along its closing
    axis, the direction in which a bent piece clipped around a pad slides off it, and comes
    back (and up again, over a bin). Marks all of it as the phase "release"."""
    motion = geometry.motion
    release_start = builder.time
    if over_bin is not None:
        # A piece shaken off leaves with the stroke's speed: low in the bin, its walls catch
        # it (scrapsort/scenario.py, MotionConfig.shake_height).
        x, y, _ = builder.pose.translation()
        theta = ClosingAxisAngle(builder.pose)
        bin_floor = geometry.bin_centers[over_bin][2]
        builder.MoveTo(TopDownGripperPose(x, y, bin_floor + motion.shake_height, theta),
                       motion.lower_duration)
    X_WT_start = builder.pose
    if reclose:
        builder.SetOpening(0.0)
        builder.Hold(geometry.CloseDuration(motion.pregrasp_opening))
        builder.SetOpening(motion.pregrasp_opening)
        builder.Hold(geometry.CloseDuration(motion.pregrasp_opening))
    x, y, z = X_WT_start.translation()
    theta = ClosingAxisAngle(X_WT_start)
    stroke = motion.shake_amplitude * np.array([np.cos(theta), np.sin(theta)])
    for _ in range(motion.shake_cycles):
        for sign in (1.0, -1.0):
            builder.MoveTo(TopDownGripperPose(x + sign * stroke[0], y + sign * stroke[1], z,
                                              theta), motion.shake_period / 2)
    builder.MoveTo(X_WT_start, motion.shake_period / 4)
    if over_bin is not None:
        # Back up before the phase ends: down there a piece still on a pad hangs below the
        # height that counts as held (diagrams/sorting.py, HELD_HEIGHT_ABOVE_FLOOR).
        builder.MoveTo(TopDownGripperPose(x, y, bin_floor + motion.release_height, theta),
                       motion.lower_duration)
    builder.MarkPhase("release", release_start)


def PlanGraspLift(x: float, y: float, theta: float, start_time: float,
                  geometry: PrimitiveGeometry,
                  carry_to: tuple[float, float] | None = None) -> MotionPlan:
    """The grasp primitive up to the top of its lift, from above (x, y) at travel height, and
    optionally on at travel height to ``carry_to`` (x, y) in the primitive's carry time.

    The segments are PlanGrasp's own (pre-grasp, approach, close, lift, carry); the training's
    floating gripper starts there instead of flying in from home.
    """
    z_travel = geometry.floor_height + geometry.motion.travel_height
    X_WT_start = TopDownGripperPose(x, y, z_travel, theta)
    builder = MotionBuilder(start_time, X_WT_start, geometry.motion.pregrasp_opening)
    _ApproachCloseLift(builder, x, y, theta, geometry)
    if carry_to is not None and tuple(carry_to) != (x, y):
        builder.MoveTo(TopDownGripperPose(*carry_to, z_travel, theta),
                       geometry.motion.carry_duration, "carry")
    return builder.Build()


def _ApproachCloseLift(builder: MotionBuilder, x: float, y: float, theta: float,
                       geometry: PrimitiveGeometry, opening: float | None = None,
                       fingertip_height: float | None = None) -> None:
    """From above (x, y): down to the pre-grasp height, approach until the fingertips are
    ``fingertip_height`` above the floor (by default the motion's fingertip clearance),
    close (from ``opening``, by default the pre-grasp opening), lift to travel."""
    motion = geometry.motion
    floor = geometry.floor_height
    z_grasp = floor + (motion.fingertip_clearance if fingertip_height is None
                       else fingertip_height) + FINGERTIP_BEYOND_TCP
    builder.MoveTo(TopDownGripperPose(x, y, floor + motion.pregrasp_height, theta),
                   motion.approach_duration / 2)
    builder.MoveTo(TopDownGripperPose(x, y, z_grasp, theta), motion.approach_duration,
                   "approach")
    builder.SetOpening(0.0)
    builder.Hold(geometry.CloseDuration(motion.pregrasp_opening if opening is None
                                        else opening), "close")
    builder.MoveTo(TopDownGripperPose(x, y, floor + motion.travel_height, theta),
                   motion.lift_duration, "lift")


def PlanPush(action: PushAction, start_time: float, X_WT_start: RigidTransform,
             X_WBrush: RigidTransform, geometry: PrimitiveGeometry) -> MotionPlan:
    """The push primitive: fetch the brush, sweep along theta, put the brush back in its holder.

    The pads close across the handle along the brush's sweep axis (its x), so the sweep's
    resistance presses the handle into a pad instead of relying on friction alone.
    """
    motion = geometry.motion
    floor = geometry.floor_height
    grasp_height = motion.brush_grasp_height
    brush_x, brush_y, brush_z = X_WBrush.translation()
    brush_axis = X_WBrush.rotation().matrix()[:, 0]
    theta_brush = NearestEquivalentAngle(
        float(np.arctan2(brush_axis[1], brush_axis[0])), ClosingAxisAngle(X_WT_start)
    )
    z_travel = floor + motion.travel_height
    z_handle = brush_z + grasp_height

    builder = MotionBuilder(start_time, X_WT_start, motion.pregrasp_opening)
    builder.MoveTo(TopDownGripperPose(brush_x, brush_y, z_travel, theta_brush),
                   motion.move_duration, "move_to_brush")
    builder.MoveTo(TopDownGripperPose(brush_x, brush_y, z_handle, theta_brush),
                   motion.approach_duration, "approach_brush")
    builder.SetOpening(0.0)
    builder.Hold(geometry.CloseDuration(motion.pregrasp_opening), "grip_brush")
    builder.MoveTo(TopDownGripperPose(brush_x, brush_y, z_travel, theta_brush),
                   motion.lift_duration, "lift_brush")

    direction = np.array([np.cos(action.theta), np.sin(action.theta)])
    start = np.array([action.x, action.y]) - motion.push_run_up * direction
    end = np.array([action.x, action.y]) + motion.push_length * direction
    theta_sweep = NearestEquivalentAngle(action.theta, theta_brush)
    z_sweep = floor + motion.push_brush_clearance + grasp_height
    builder.MoveTo(TopDownGripperPose(*start, z_travel, theta_sweep),
                   motion.move_duration, "move_to_push")
    builder.MoveTo(TopDownGripperPose(*start, z_sweep, theta_sweep),
                   motion.approach_duration, "lower_brush")
    builder.MoveTo(TopDownGripperPose(*end, z_sweep, theta_sweep), motion.push_duration, "sweep")
    builder.MoveTo(TopDownGripperPose(*end, z_travel, theta_sweep), motion.lift_duration,
                   "raise_brush")
    # Back to the middle of the holder, not to where the brush was fetched: the handle can
    # slide a centimetre along the pads in a sweep, and put back where it was taken from, the
    # brush walked off the holder's plate over a dozen pushes and stood tilted on its edge.
    home_x, home_y, home_z = geometry.X_WBrushHome.translation()
    home_axis = geometry.X_WBrushHome.rotation().matrix()[:, 0]
    # Near the fetch's angle, so that the wrist turns back as far as it turned for the sweep
    # (near the sweep's, it could be half a turn from home, and differential IK lost the arm
    # on the way back there).
    theta_home = NearestEquivalentAngle(float(np.arctan2(home_axis[1], home_axis[0])),
                                        theta_brush)
    builder.MoveTo(TopDownGripperPose(home_x, home_y, z_travel, theta_home),
                   motion.move_duration, "return_brush")
    builder.MoveTo(TopDownGripperPose(home_x, home_y, home_z + grasp_height + 0.002,
                                      theta_home), motion.approach_duration, "place_brush")
    builder.SetOpening(motion.pregrasp_opening)
    builder.Hold(geometry.CloseDuration(motion.pregrasp_opening), "release_brush")
    builder.MoveTo(TopDownGripperPose(home_x, home_y, z_travel, theta_home),
                   motion.lift_duration)
    builder.MoveTo(geometry.X_WT_home, motion.move_duration, "return")
    return builder.Build()
