"""The scenario schema: one dataclass tree that is also the YAML format of a sort episode.

A scenario is loaded from a ``*.scenarios.yaml`` file (a named entry of it), then command-line
overrides are applied on top, with ``pydrake.common.yaml.yaml_load_typed``. Every constant of the
station (workspace layout, camera intrinsics, controller gains, motion timing, budgets) lives
here once and is passed down.
"""

import dataclasses
import pathlib

import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.plant import MultibodyPlantConfig

from models.scrap.config import ScrapConfig
from perception.datasets.config import DatasetConfig
from scrapsort.errors import UserInputError
from scrapsort.scenario_validation import ValidateScenario

SCENARIOS_DIRECTORY = pathlib.Path(__file__).resolve().parent / "scenarios"
DEFAULT_SCENARIOS_FILE = SCENARIOS_DIRECTORY / "station.scenarios.yaml"
DEFAULT_SCENARIO_NAME = "default"


@dataclasses.dataclass
class TrayConfig:
    # Centre (x, y) of the tray's floor in the world frame, m.
    center: list[float] = dataclasses.field(default_factory=lambda: [0.45, 0.0])
    # Inner width of the square tray, m.
    inner_width: float = 0.45
    # Height of the rim above the tray floor, m.
    wall_height: float = 0.025
    # Thickness of the floor and walls, m. The floor's top is at z = floor_thickness.
    floor_thickness: float = 0.01
    # Friction coefficient of the tray surfaces.
    friction: float = 0.5
    # RGBA colour of the tray: a dark rubber mat, like the dark belts of industrial colour
    # sorters, against which both copper and bright aluminium stand out.
    color: list[float] = dataclasses.field(default_factory=lambda: [0.13, 0.13, 0.14, 1.0])


@dataclasses.dataclass
class BinConfig:
    # The piece class that belongs in this bin ("Cu", "CuAl", "Al", "brass", ...).
    piece_class: str = "Cu"
    # Centre (x, y) of the bin's floor in the world frame, m.
    center: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.45])
    # Inner width of the square bin, m.
    inner_width: float = 0.16
    # Height of the bin's walls above its floor, m.
    wall_height: float = 0.06
    # RGBA colour of the bin.
    color: list[float] = dataclasses.field(default_factory=lambda: [0.3, 0.3, 0.35, 1.0])


@dataclasses.dataclass
class BrushHolderConfig:
    # Centre (x, y) of the holder's top plate, where the brush stands, in the world frame, m.
    center: list[float] = dataclasses.field(default_factory=lambda: [0.30, -0.38])
    # Height of the holder's top plate above the table, m (level with the tray floor).
    height: float = 0.01
    # Yaw of the brush standing in the holder, rad (0: sweeping width along world y).
    yaw: float = 0.0


@dataclasses.dataclass
class CameraConfig:
    # Camera position (x, y, z) in the world frame, m; it looks straight down.
    position: list[float] = dataclasses.field(default_factory=lambda: [0.45, 0.0, 0.78])
    # Image size in pixels (the D435's common 640x480 working mode).
    width: int = 640
    height: int = 480
    # Vertical field of view, degrees (D435 colour: about 42 degrees).
    fov_y_degrees: float = 42.0
    # Depth range of the sensor, m (D435: minimum about 0.2 m in this mode).
    depth_range: list[float] = dataclasses.field(default_factory=lambda: [0.2, 3.0])
    # Clipping planes of the renderer, m.
    clipping_range: list[float] = dataclasses.field(default_factory=lambda: [0.05, 5.0])


@dataclasses.dataclass
class ArmConfig:
    # Pose of the UR5 base_link on the table: position (x, y, z), m, and yaw, rad.
    base_position: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])
    base_yaw: float = 0.0
    # Joint angles of the home configuration (clear of the camera's view), rad.
    home_positions: list[float] = dataclasses.field(
        default_factory=lambda: [-0.8149, -2.46781, 1.94763, -1.05061, -1.5708, 2.32669]
    )
    # Stiffness and damping of the joint position servo (SAP implicit PD), N m/rad and N m s/rad.
    position_gains: list[float] = dataclasses.field(
        default_factory=lambda: [6000.0, 6000.0, 4000.0, 800.0, 800.0, 400.0]
    )
    damping_gains: list[float] = dataclasses.field(
        default_factory=lambda: [300.0, 300.0, 200.0, 30.0, 30.0, 15.0]
    )
    # Period of the controller (UR's real-time interface runs at 125 Hz), s.
    control_period: float = 0.008
    # Joint speed limit used by differential IK, rad/s (UR5: about 3.15).
    joint_speed_limit: float = 3.15


@dataclasses.dataclass
class GripperConfig:
    # Force limit of the finger servo, N (2F-85: 20 to 235 N). The pads squeeze a piece w thick
    # with min(grip_force, position_gain * w / 4): the servo's setpoint stops at closed, so
    # below 4 grip_force / position_gain (30 mm) the squeeze is the servo's stiffness times w,
    # not the set force. A real 2F-85 presses with the set force at any width; that model
    # squeezed thin edges out of the pads and lost more pieces (README, Sec. VI-D).
    grip_force: float = 150.0
    # Closing and opening speed of the pads, m/s of opening (2F-85: 0.02 to 0.15).
    speed: float = 0.15
    # Stiffness and damping of the finger position servo, N/m and N s/m.
    position_gain: float = 20000.0
    damping_gain: float = 60.0


@dataclasses.dataclass
class PileConfig:
    # How the pieces start: "pile" (dropped in a heap), "scattered" (dropped spread out) or
    # "placed" (lying flat at ``placements``, for scripted scenes).
    kind: str = "pile"
    # For "placed": one (x, y, yaw) per piece, m and rad; the piece's longest axis along yaw.
    placements: list[list[float]] = dataclasses.field(default_factory=list)
    # Centre (x, y) of the drop region in the world frame, m.
    center: list[float] = dataclasses.field(default_factory=lambda: [0.45, 0.0])
    # Radius of the drop region, m (a pile uses a small one, a scatter the tray).
    radius: float = 0.07
    # Height of the lowest drop above the tray floor, m.
    drop_height: float = 0.02
    # Time given to the pieces to settle before the first observation, s.
    settle_time: float = 1.5


@dataclasses.dataclass
class MotionConfig:
    # Heights above the tray floor, m: travel height of the tcp, pre-grasp height, and how far
    # above the floor the fingertips stop when grasping. The fingertips skim the floor: pads
    # that close above a flat piece's mid-plane squeeze it down and out of the grasp.
    travel_height: float = 0.22
    pregrasp_height: float = 0.12
    fingertip_clearance: float = 0.0
    # Durations of the motion segments, s (near real UR5 speeds).
    move_duration: float = 1.2
    approach_duration: float = 0.6
    lift_duration: float = 0.6
    # Durations of the loaded segments of a grasp, s: the carry at travel height to above the
    # bin, and the lowering from there to the release height.
    carry_duration: float = 2.4
    lower_duration: float = 0.6
    # Height above the bin floor at which the gripper releases a piece, m.
    release_height: float = 0.16
    # The tcp's height above the tray floor where a mixed multi-pick is released back into the
    # tray (episode.bin_check.return_mixed), m.
    return_release_height: float = 0.08
    # Opening commanded before a grasp, m (the 2F-85 opens up to 0.085).
    pregrasp_opening: float = 0.08
    # A piece can stay wedged on a pad when the pads open over the bin (a bent tube clipped
    # around it). The planner then tries again, up to ``release_retries`` times: it shakes the
    # gripper along its closing axis (``shake_cycles`` strokes of +-``shake_amplitude`` m, each
    # ``shake_period`` s); from the second try on, it closes and reopens the pads first.
    release_retries: int = 2
    # A piece still on the gripper when the arm is home after an action (the retries did not
    # free it, or nothing tried) is taken back over the bin of the last grasp (over the tray
    # where the bin check sent that grasp's pieces back) and shaken off there, re-closing
    # first, up to ``clear_attempts`` times before the next action (or the episode's end);
    # otherwise it would ride along with the next action, and keeps that grasp's bin while it
    # rides. With the tray empty, when no action follows, ``final_clear_attempts`` more.
    clear_attempts: int = 1
    final_clear_attempts: int = 2
    # Over a bin, both shake a piece off lower than the release: with the tcp this high above
    # the bin's floor, m (the fingertips, 18 mm below the tcp, 12 mm over the bins' 60 mm
    # walls). A piece shaken off leaves with the stroke's speed, up to about 0.6 m/s; from
    # release_height it fell 0.1 m to the walls' top and flew up to 0.09 m sideways, over the
    # wall of a bin 0.08 m in half-width; from here it falls 0.03 m there.
    shake_height: float = 0.09
    shake_amplitude: float = 0.02
    shake_cycles: int = 3
    shake_period: float = 0.2
    # Push: sweep length, m; height of the brush above the tray floor while sweeping, m;
    # sweep duration, s; run-up distance before the push start point, m.
    push_length: float = 0.10
    push_brush_clearance: float = 0.003
    push_duration: float = 1.2
    push_run_up: float = 0.03
    # Height of the tcp above the brush's underside when it holds the handle, m.
    brush_grasp_height: float = 0.125


@dataclasses.dataclass
class OracleConfig:
    # Clearance, m, that a piece needs around it to count as isolated for the fingers.
    isolation_clearance: float = 0.008
    # Minimum mask area, pixels, of a piece worth grasping.
    minimum_mask_pixels: int = 30


@dataclasses.dataclass
class PushGraspConfig:
    # Alg. 2 of the paper: push when the Grasp Network's best grasp confidence is below
    # ``push_below_confidence``, or below ``push_below_confidence_after_failure`` when the last
    # grasp failed; grasp otherwise.
    push_below_confidence: float = 0.6
    push_below_confidence_after_failure: float = 0.8
    # Contact points sampled uniformly on the pieces' boundaries as push candidates; one of
    # those that fit in the tray is chosen at random.
    push_candidates: int = 32
    # Minimum mask area, pixels, of a detection that counts as a piece.
    minimum_mask_pixels: int = 30
    # A grasp that failed on a scene that has not changed since would fail again: grasps
    # within this distance (m) of it, at directions within this angle (rad) of its own, are
    # not taken until an action moves a piece.
    failed_grasp_exclusion_radius: float = 0.01
    failed_grasp_exclusion_angle: float = 0.2
    # A preference, whatever moved since: grasps within ``recent_failure_radius`` (m, any
    # direction) of a grasp that failed in the last ``avoid_recent_failures`` actions are taken
    # only when no other grasp is allowed. 0: none.
    avoid_recent_failures: int = 0
    recent_failure_radius: float = 0.03
    # Of the grasps left, prefer those whose pads close over no detection scored under this
    # (grasp_mask.SureClassMask); 0 prefers none. A Mask R-CNN detection's score is its
    # confidence in its class, the bin the piece goes to; in piles the detections of the wrong
    # class, and masks merged over two pieces, score low. A piece left now is seen again
    # after the next grasp, often freer. Taken before the grip preferences below; with no
    # such grasp, the best of the others. Ground-truth detections all score 1. 0.95 since
    # 2026-12-24: over the ten Sec. VI-D piles it sorted 171 pieces with 16 in a wrong bin in
    # 220 actions, against 165, 22 and 208 with none (README, Sec. VI-D).
    prefer_class_score: float = 0.95
    # Of the grasps left, prefer those whose pads close over no detection lying within this
    # distance of a detection of another class, m (grasp_mask.ApartFromOtherClassMask); 0
    # prefers none. A neighbour touching the grasped piece beside the pads, or partly under
    # it, goes up with it, and one of the other class goes into the wrong bin: 4 of the 4
    # pieces in a wrong bin on the Sec. VI-D seeds 0-4 of 2026-12-24 came from such mixed
    # multi-picks. Taken after the class score's preference; with no such grasp, the best of
    # the others.
    other_class_clearance: float = 0.0
    # Take only grasps whose pads close over one detected piece (grasp_mask.SinglePieceMask):
    # a multi-pick of mixed classes sorts one of them wrongly. With none left, push.
    single_piece_grasps: bool = True
    # Take only grasps whose open fingers land on free floor (grasp_mask.FingerLandingMask):
    # the fingertips descend to the floor, and a finger landing on a piece (a neighbour, or
    # the grasped piece's own end) collides with it or presses it away. With none left, push.
    # Off by default: with the shipped network it turned collisions into misses and took
    # more actions to sort fewer pieces (README, Sec. VI-D).
    clear_finger_landing: bool = False
    # Of the grasps left, prefer those whose pads close where the piece's top-down silhouette
    # is at least this wide along the closing axis, m (grasp_mask.WideGripMask); 0 prefers
    # none. The pads' force grows with the opening they close at, so a thin pinch across a
    # wire or an edge holds weakly and drops the piece in the carry. Where no grasp left is
    # that wide, the policy takes the best of the others. 6 mm with the centred grasps below:
    # over the ten Sec. VI-D piles the pair took the fewest actions (README).
    minimum_grip_chord: float = 0.006
    # Of the grasps left, prefer those whose piece lies on the closing axis within this
    # distance of the grasp's middle, m (grasp_mask.CentredGripMask); 0 prefers none. The
    # single-piece rule lets it lie anywhere between the open pads, up to 40 mm from the
    # middle, where one pad pushes it along the floor to the other. Where no grasp left is
    # centred so, the policy takes the best of the others.
    centred_grip_reach: float = 0.010
    # Of the grasps left, prefer those whose closing axis passes within this distance of the
    # centroid of the piece's top-down silhouette, across the axis, m
    # (grasp_mask.BalancedGripMask); 0 prefers none. A piece held by one end turns about the
    # line between the pads under its weight and the carry's acceleration, and slides out
    # sideways. Where no grasp left is balanced so, the policy takes the best of the others.
    balanced_grip_reach: float = 0.0
    # Of the grasps left, prefer those whose middle lies on a piece at least this far inside
    # its top-down silhouette's edge, m (grasp_mask.InnerGripMask); 0 prefers none. A grasp
    # centred by the rule above may still have its closing axis graze the piece's edge, where
    # only the pads' ends meet it. Taken before the centred preference, which it implies.
    inner_grip_margin: float = 0.0
    # Open the pads for the descent only as wide as the piece between them needs
    # (grasp_mask.FittedOpening): the reach of its heightmap cells along the closing axis plus
    # ``fitted_opening_clearance`` (m) beyond each end, at most motion.pregrasp_opening. The
    # fingers then land inside the region the single-piece rule checks, not at its ends,
    # where a neighbour may lie. Off: always the pre-grasp opening. On by default since the
    # centred grasps: over the ten Sec. VI-D piles it took 223 actions for 184 pieces sorted,
    # against 238 for 183 (README).
    fit_pregrasp_opening: bool = True
    fitted_opening_clearance: float = 0.012
    # Of the grasps left, prefer the best whose open fingers land on free floor at the opening
    # the grasp descends with (the fitted one above, else motion.pregrasp_opening;
    # grasp_mask.BestGraspLandingOnFloor): no cell of any detection, the grasped piece's own
    # ends included, under either finger, but for cells standing 3 mm or more below the
    # fingertips of a grasp closed above the floor (grasp_below_top), which they pass over.
    # The single-piece rule checks the region between pads open by the pre-grasp opening; a
    # finger of a wide opening lands up to 18 mm beyond it, on whatever lies there. A
    # preference, taken last: with no such grasp, the best of the others (clear_finger_landing,
    # the mask at the pre-grasp opening, refuses them).
    # Off by default: with walls_at_fitted_opening, over the ten Sec. VI-D piles, collisions
    # went 13 -> 2 but misses 7 -> 18, and 178 pieces were sorted in 229 actions against 188
    # in 234 (README). With inner_grip_margin 0.002 and grasp_below_top (2026-12-24, tenth
    # session): 228 actions, 178 sorted correctly, 11 in a wrong bin, against 250, 181, 7.
    prefer_fitted_landing: bool = False
    # With fit_pregrasp_opening: a grasp whose fingers, open by the pre-grasp opening, would
    # land on a tray wall is allowed when they clear it open by the grasp's fitted opening
    # (grasp_mask.FittedWallClearMask), as the grasp descends. A piece by a wall or in a corner
    # can then be closed on across, rather than at its end by one pad. Off by default (measured
    # only together with prefer_fitted_landing).
    walls_at_fitted_opening: bool = False
    # Close the pads this far below the top of the piece they close over, m, as the depth
    # image sees it (grasp_mask.TopClosedOver: its highest heightmap cell between the pads),
    # not at the floor; never lower than motion.fingertip_clearance. On the floor a piece's
    # top is its thickness (8-12 mm for an unflattened tube), so the fingertips still skim
    # the floor; a piece lying on another is closed on above the one under it, which pads
    # at the floor lift with it (a multi-pick, of mixed classes where the two differ). Under
    # a piece's thickness and over half of it, so that the pads close below its mid-plane.
    # 0: always at the floor. 10 mm by default since 2026-12-24: over the ten Sec. VI-D piles
    # 183 pieces sorted correctly and 9 in a wrong bin in 250 actions, against 171, 16 and
    # 220 at the floor (13 mm: 170, 11, 230; README).
    grasp_below_top: float = 0.010


@dataclasses.dataclass
class ScriptedAction:
    # "grasp" or "push".
    type: str = "grasp"
    # Action point (world frame, m) and direction (rad), as GraspAction / PushAction.
    x: float = 0.45
    y: float = 0.0
    theta: float = 0.0
    # Grasps: the bin the piece is carried to.
    target_bin: str = "Cu"


@dataclasses.dataclass
class BinCheckConfig:
    # At the end of a grasp's carry, with the arm over the bin and out of the camera's view of
    # the tray, look at the tray again: when the aimed-at class lost no piece's area and one
    # other class did, the grasp lifted a neighbour of that class, and the piece is carried on
    # to that class's bin (planning/bin_check.py). Off, every grasp releases over its target.
    enabled: bool = True
    # A class lost a piece when its area fell (by pixel with the depth image, else its masks'
    # area) by at least this fraction of the median
    # detection's area before the grasp, and lost none when it fell by less than
    # ``kept_fraction`` of it.
    lost_fraction: float = 0.5
    kept_fraction: float = 0.2
    # A mixed multi-pick: every class lost at least ``mixed_fraction`` of the median
    # detection's area. With ``return_mixed`` the pieces are carried back over the tray and
    # released there (outcome returned_to_tray) instead of going into the target's bin, where
    # one of them is in the wrong one. On the ten Sec. VI-D piles it turned the two mixed
    # multi-picks of the centred grasps into returns and no piece went into a wrong bin.
    return_mixed: bool = True
    mixed_fraction: float = 0.75
    # With the depth image, a mixed multi-pick also needs the whole tray to have lost at
    # least this many median detections' area (the pixels whose surface fell less those where
    # it rose): a neighbour pushed out of its mask shows its class losing area, which turns up
    # beside it. Chosen on Sec. VI-D seeds 5-9 (README, the bin check): the single pieces
    # that passed the class test there took 1.05-1.75 medians, the three mixed picks 2.2-2.9,
    # and the two touching pieces of tests/test_failure_causes.py take 1.93.
    mixed_total_fraction: float = 1.8
    # With the camera's depth image the areas lost are counted pixel by pixel, in the masks
    # of the look before the grasp, grown by ``mask_margin`` px (a trained detector's mask
    # edges are a pixel or two off): the pixels whose surface fell by ``height_change`` (m)
    # or more, less those where it rose as much. The pieces stand 2.5-10 mm off the floor (a
    # few flat ones less) and the simulated depth is exact.
    height_change: float = 0.002
    mask_margin: int = 2
    # A piece no mask covered went with the grasp: the area lost where no mask was is at
    # least ``unseen_fraction`` of the median detection's area. With ``return_unseen`` the
    # pieces go back over the tray: the missed one's class is unknown. Ground-truth masks
    # miss no piece, so this acts on a trained detector's misses.
    return_unseen: bool = True
    unseen_fraction: float = 0.5
    # For the maskrcnn detector: a lifted look, the close look (perception.close_look's kind of
    # file, trained for perception.checkpoint, or "shipped") at the silhouettes of the pixels
    # whose surface fell, cut from the frame before the grasp (bin_check.LiftedSilhouettes):
    # their class names the bin (two classes: back to the tray, with return_mixed). It sees
    # the piece that went, where a mask merged over two pieces names one class for both.
    # Empty: none. Needs the depth image; the ground-truth detector's checks take none.
    lifted_look: str = ""


@dataclasses.dataclass
class EpisodeConfig:
    # Policy: "oracle" (geometric choices on the detections), "gn" (the Grasp Network's
    # push-grasp policy, Alg. 2, with ``gn_checkpoint``), "heuristic" (the paper's engineered
    # baseline: random pushes, grasps of isolated pieces only) or "scripted" (the actions of
    # ``script``, in order, for scenes built to cause one outcome).
    policy: str = "gn"
    # The actions of the "scripted" policy.
    script: list[ScriptedAction] = dataclasses.field(default_factory=list)
    # The Grasp Network checkpoint of the "gn" policy; empty: the shipped one
    # (planning/gn/weights/default.pt).
    gn_checkpoint: str = ""
    # The "gn" policy's choice between pushing and grasping.
    push_grasp: PushGraspConfig = dataclasses.field(default_factory=PushGraspConfig)
    # The look at the tray from above the bin, before the release.
    bin_check: BinCheckConfig = dataclasses.field(default_factory=BinCheckConfig)
    # The episode stops after this many actions or this much simulated time, s.
    max_actions: int = 60
    max_sim_time: float = 600.0
    # Speed below which every piece counts as settled, m/s.
    settle_speed: float = 0.02
    # Longest wait for the pieces to settle after an action, s.
    settle_timeout: float = 2.0
    # Period of the planner's state machine, s.
    planner_period: float = 0.02
    # Replay recording rate, frames per second of simulated time.
    replay_fps: float = 20.0


@dataclasses.dataclass
class PerceptionConfig:
    # What finds and classifies the pieces in the camera image for the policy:
    # "ground_truth" (the renderer's label image: exact masks, true classes) or "maskrcnn"
    # (a trained Mask R-CNN on the RGB image).
    detector: str = "ground_truth"
    # The Mask R-CNN checkpoint for "maskrcnn"; empty: the shipped default.
    checkpoint: str = ""
    # For "maskrcnn": a fitted aluminium check of the Cu calls (`scrapsort
    # fit-aluminium-check`; perception/maskrcnn/aluminium_check.py), a JSON file fitted for
    # ``checkpoint``, or "shipped" for the one fitted for the shipped checkpoint; empty: none.
    aluminium_check: str = ""
    # For "maskrcnn": the close look, a small CNN that classifies each detection again from
    # its pixels at camera resolution (`scrapsort train-close-look`;
    # perception/maskrcnn/close_look.py), a file trained for ``checkpoint``, or "shipped"
    # for the one trained for the shipped checkpoint; empty: the network's classes (the
    # default scenario's). The ground-truth detector, exact, takes no second look.
    close_look: str = ""


@dataclasses.dataclass
class SleepConfig:
    # Resting pieces far from the tools sleep: their floating body is locked (removed from the
    # dynamics) and their contacts with the static workspace and other sleepers are filtered,
    # until a tool or a moving piece comes near (diagrams/sleeping.py). With the capped hulls
    # and polygon contact surfaces it more than doubles the default episode's real-time factor
    # (README, Real-time factor); ``enabled: false`` simulates every piece at every step.
    enabled: bool = True
    # A piece slower than these (m/s, rad/s) for ``still_time`` s may sleep.
    linear_speed: float = 0.005
    angular_speed: float = 0.1
    still_time: float = 0.2
    # A sleeper wakes when the gap between its bounding sphere and a tool's (a finger, the
    # brush) is under ``tool_distance``, or under ``piece_distance`` from an awake piece's that
    # moves faster than ``linear_speed``, m. The tool margin must exceed how far a tool moves
    # in ``check_interval``.
    tool_distance: float = 0.04
    piece_distance: float = 0.01
    # How often the episode runner revisits who sleeps (and limits the pieces' spin, see
    # ``max_piece_angular_speed``), s of simulated time.
    check_interval: float = 0.02


@dataclasses.dataclass
class Scenario:
    # Seed of every random choice in the episode (pieces, drop poses, policy sampling).
    random_seed: int = 0
    # Number of scrap pieces dropped into the tray.
    num_pieces: int = 20
    # The scrap batch: classes, sizes, appearance.
    scrap: ScrapConfig = dataclasses.field(default_factory=ScrapConfig)
    # Physics: discrete SAP plant; hydroelastic patches between the compliant pieces, pads,
    # finger links, brush block and workspace surfaces, point contact where a pair has no
    # hydroelastic geometry (README, Modelling notes, Contact).
    plant_config: MultibodyPlantConfig = dataclasses.field(
        default_factory=lambda: MultibodyPlantConfig(
            # 1 ms (2 ms before 2026-12-25, 4 ms before 2026-12-17): SAP softens a contact
            # stiffer than a light piece can follow in one step (its near-rigid regime) to about
            # 4 pi^2 m / dt^2, so the pads sank 2-3 mm into a pinched 10 g piece at 4 ms and
            # squeezed it out; at 1 ms the ten Sec. VI-D piles lost 16 pieces in the lift and
            # the carry, against 50 at 2 ms (README, Modelling notes, Contact).
            time_step=0.001,
            discrete_contact_approximation="sap",
            contact_model="hydroelastic_with_fallback",
            # Polygons: a third of the contact constraints of triangles, and twice the speed of
            # a resting pile (README, Real-time factor).
            contact_surface_representation="polygon",
        )
    )
    tray: TrayConfig = dataclasses.field(default_factory=TrayConfig)
    # One bin per piece class that this scenario sorts.
    bins: list[BinConfig] = dataclasses.field(
        default_factory=lambda: [
            BinConfig(piece_class="Cu", center=[0.05, 0.40], color=[0.72, 0.45, 0.2, 1.0]),
            BinConfig(piece_class="CuAl", center=[0.05, -0.40], color=[0.35, 0.45, 0.6, 1.0]),
        ]
    )
    brush_holder: BrushHolderConfig = dataclasses.field(default_factory=BrushHolderConfig)
    camera: CameraConfig = dataclasses.field(default_factory=CameraConfig)
    arm: ArmConfig = dataclasses.field(default_factory=ArmConfig)
    gripper: GripperConfig = dataclasses.field(default_factory=GripperConfig)
    pile: PileConfig = dataclasses.field(default_factory=PileConfig)
    motion: MotionConfig = dataclasses.field(default_factory=MotionConfig)
    oracle: OracleConfig = dataclasses.field(default_factory=OracleConfig)
    sleep: SleepConfig = dataclasses.field(default_factory=SleepConfig)
    # Fastest spin of a scrap piece, rad/s; faster spins are scaled down to it every
    # ``sleep.check_interval`` (diagrams/spin_limit.py: the discrete step's explicit gyroscopic
    # term otherwise spins a kicked slender piece up until the state is not finite). 0: none.
    max_piece_angular_speed: float = 100.0
    perception: PerceptionConfig = dataclasses.field(default_factory=PerceptionConfig)
    episode: EpisodeConfig = dataclasses.field(default_factory=EpisodeConfig)
    # Synthetic image datasets (``scrapsort dataset``): counts, spreads, randomization.
    dataset: DatasetConfig = dataclasses.field(default_factory=DatasetConfig)


def _ReadYamlMapping(filename: pathlib.Path) -> dict:
    try:
        text = filename.read_text()
    except OSError as error:
        raise UserInputError(f"cannot read scenario file {filename}: {error.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise UserInputError(f"malformed YAML in {filename}{where}") from None
    if not isinstance(data, dict):
        raise UserInputError(f"{filename} must hold a mapping of scenario names to scenarios")
    return data


def _LoadTyped(*, data: str, defaults: Scenario, where: str) -> Scenario:
    try:
        return yaml_load_typed(
            schema=Scenario, data=data, defaults=defaults, retain_map_defaults=False
        )
    except (RuntimeError, ValueError, TypeError) as error:
        message = " ".join(str(error).split())
        raise UserInputError(f"invalid scenario ({where}): {message}") from None


def LoadScenario(
    *, name_or_file: str = DEFAULT_SCENARIO_NAME, overrides: str | None = None
) -> Scenario:
    """Loads a scenario by name (from the default scenarios file) or from a YAML file.

    Args:
        name_or_file: A scenario name in ``station.scenarios.yaml``, a path to a YAML file
            holding one scenario, or ``path/to/file.scenarios.yaml:NAME``.
        overrides: Optional YAML text applied on top (for example ``"{num_pieces: 4}"``).

    Returns:
        The validated scenario.

    Raises:
        UserInputError: the file or name is missing, the YAML is malformed, a field is unknown
            or has the wrong type, or a value is impossible.
    """
    path_text, _, child_name = name_or_file.partition(":")
    path = pathlib.Path(path_text)
    if path.suffix in (".yaml", ".yml"):
        if not path.exists():
            raise UserInputError(f"scenario file not found: {path}")
        data = _ReadYamlMapping(path)
        if path.name.endswith(".scenarios.yaml"):
            child_name = child_name or DEFAULT_SCENARIO_NAME
            if child_name not in data:
                raise UserInputError(f"no scenario named '{child_name}' in {path}")
            data = data[child_name]
    else:
        scenarios = _ReadYamlMapping(DEFAULT_SCENARIOS_FILE)
        if name_or_file not in scenarios:
            known = ", ".join(sorted(k for k in scenarios if not k.startswith(".")))
            raise UserInputError(f"unknown scenario '{name_or_file}' (known: {known})")
        data = scenarios[name_or_file]
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise UserInputError(f"scenario '{name_or_file}' must be a mapping of fields")
    scenario = _LoadTyped(data=yaml.safe_dump(data), defaults=Scenario(), where=name_or_file)
    if overrides:
        try:
            override_data = yaml.safe_load(overrides)
        except yaml.YAMLError:
            raise UserInputError(f"malformed YAML in overrides: {overrides!r}") from None
        if not isinstance(override_data, dict):
            raise UserInputError(f"overrides must be a YAML mapping: {overrides!r}")
        scenario = _LoadTyped(
            data=yaml.safe_dump(override_data), defaults=scenario, where="overrides"
        )
    ValidateScenario(scenario)
    return scenario
