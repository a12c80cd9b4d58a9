"""The Grasp Network, its heightmap, checkpoints and rewards; Alg. 2 and the engineered baseline."""

import dataclasses

import numpy as np
import pytest
import torch
from gn_scenes import (
    CAMERA,
    CLASSES,
    CU_PIECE,
    CUAL_PIECE,
    FLOOR_DEPTH,
    TINY,
    WORKSPACE,
    RectangleCenter,
    SceneObservation,
    StubNetwork,
)
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U
from torch import nn

from diagrams.gripper import MAXIMUM_OPENING
from diagrams.sorting import MakePolicy
from perception.detections import BoundingBox, Detection
from planning.actions import ActionRecord, GraspAction, Outcome, PushAction
from planning.gn.checkpoint import CheckpointError, LoadCheckpoint, SaveCheckpoint
from planning.gn.config import CONFIGS
from planning.gn.heightmap import Heightmap, HeightmapFromObservation
from planning.gn.network import (
    FootprintKernelShape,
    GraspNetwork,
    HeightmapToInput,
)
from planning.gn.rewards import GraspReward, RecordReward
from planning.policies.heuristic import HeuristicPolicy
from planning.policies.oracle import (
    BRUSH_HALF_THICKNESS,
    FingersClearWalls,
    FitSweepInsideTray,
    OraclePolicy,
)
from planning.policies.push_grasp import ChoosesPush, PushGraspPolicy
from planning.policies.push_sampling import CONTACT_GAP, RunUpAndEnd
from planning.policy_system import PolicyRequest, PolicySystem
from scrapsort.errors import UserInputError
from scrapsort.scenario import MotionConfig, OracleConfig, PushGraspConfig, Scenario

# Heightmap ------------------------------------------------------------------------------------

def test_heightmap_shows_a_box_at_its_place_with_its_height_class_and_colour():
    # A 40 x 30 mm box, 20 mm tall, off-centre (x = 0.47..0.51, y = 0.02..0.05), seen by
    # casting each pixel's ray on its top face; the floor elsewhere.
    x0, x1, y0, y1, top = 0.47, 0.51, 0.02, 0.05, 0.03
    v, u = np.mgrid[0:480, 0:640]
    camera_z = CAMERA.X_WC.translation()[2]
    on_top = CAMERA.PixelsToWorld(u.ravel(), v.ravel(), np.full(u.size, camera_z - top))
    hit = ((on_top[:, 0] >= x0) & (on_top[:, 0] <= x1) & (on_top[:, 1] >= y0)
           & (on_top[:, 1] <= y1)).reshape(480, 640)
    depth = np.where(hit, camera_z - top, camera_z - WORKSPACE.floor_height)
    depth[0, :] = np.nan  # Unknown depths are skipped.
    rgb = np.zeros((480, 640, 3), np.uint8)
    rgb[hit] = (200, 100, 50)
    box = Detection(mask=hit, piece_class="CuAl", score=1.0, box=BoundingBox(hit))
    observation = dataclasses.replace(SceneObservation([]), detections=[box], depth_image=depth,
                                      rgb_image=rgb)
    heightmap = HeightmapFromObservation(observation, CLASSES, size=224, pixel_size=0.002)

    rows, columns = np.mgrid[0:224, 0:224]
    xy = heightmap.PixelsToWorld(rows.ravel(), columns.ravel()).reshape(224, 224, 2)
    inside = ((xy[..., 0] > x0 + 0.002) & (xy[..., 0] < x1 - 0.002)
              & (xy[..., 1] > y0 + 0.002) & (xy[..., 1] < y1 - 0.002))
    outside = ((xy[..., 0] < x0 - 0.002) | (xy[..., 0] > x1 + 0.002)
               | (xy[..., 1] < y0 - 0.002) | (xy[..., 1] > y1 + 0.002))
    assert inside.sum() == 18 * 13
    np.testing.assert_allclose(heightmap.heights[inside], top - WORKSPACE.floor_height,
                               atol=1e-5)
    np.testing.assert_allclose(heightmap.heights[outside], 0.0, atol=1e-5)
    # Rows run along +y, columns along +x: the box is above and right of the centre cell.
    high_rows, high_columns = np.nonzero(heightmap.heights > 0.01)
    assert 112 + 9 <= high_rows.min() and high_rows.max() <= 112 + 26
    assert 112 + 9 <= high_columns.min() and high_columns.max() <= 112 + 31
    assert heightmap.class_masks[1][inside].all() and not heightmap.class_masks[1][outside].any()
    assert not heightmap.class_masks[0].any()
    assert (heightmap.instances[inside] == 0).all() and (heightmap.instances[outside] == -1).all()
    assert (heightmap.colors[inside] == (200, 100, 50)).all()
    assert (heightmap.colors[outside] == 0).all()
    assert heightmap.ClassAt(np.array([0.49, 0.035])) == "CuAl"
    assert heightmap.ClassAt(np.array([0.30, -0.1])) == "CuAl"  # The nearest mask's class.


def test_heightmap_pixel_world_mapping_round_trips():
    heightmap = HeightmapFromObservation(SceneObservation([]), CLASSES, size=224, pixel_size=0.002)
    np.testing.assert_allclose(heightmap.PixelsToWorld([111.5], [111.5]), [[0.45, 0.0]])
    np.testing.assert_allclose(heightmap.PixelsToWorld([0], [0]), [[0.451 - 0.224, -0.223]])
    xy = np.array([[0.3, -0.1], [0.61, 0.2]])
    rows_columns = heightmap.WorldToPixels(xy)
    np.testing.assert_allclose(heightmap.PixelsToWorld(rows_columns[:, 0], rows_columns[:, 1]),
                               xy)


# Network --------------------------------------------------------------------------------------

def test_footprint_layer_spans_the_2f85_pads():
    # 22 mm pads, 85 mm apart and 6 mm thick: 11 x 49 cells at 2 mm (the paper's is 11 x 57).
    assert FootprintKernelShape(0.002) == (11, 49)
    network = GraspNetwork(CONFIGS["paper"], CLASSES)
    assert network.footprint.kernel_size == (11, 49)
    assert network.footprint.in_channels == CONFIGS["paper"].head_channels
    # The ResNet-50-FPN trunk, with its first layer taking colour, height and class channels.
    assert network.features.trunk.body["conv1"].in_channels == 4 + len(CLASSES)
    assert len(network.features.trunk.body["layer3"]) == 6


def _BarHeightmap(size: int, pixel_size: float) -> Heightmap:
    """A 90 x 14 mm bar along 22.5 degrees, off-centre, highest near one end; and a plate."""
    rows, columns = np.mgrid[0:size, 0:size]
    middle = (size - 1) / 2
    x, y = (columns - middle) * pixel_size, (rows - middle) * pixel_size
    angle = np.deg2rad(22.5)
    along = (x - 0.05) * np.cos(angle) + (y + 0.03) * np.sin(angle)
    across = -(x - 0.05) * np.sin(angle) + (y + 0.03) * np.cos(angle)
    bar = (np.abs(along) <= 0.045) & (np.abs(across) <= 0.007)
    heights = np.where(bar, 0.02 - 0.1 * np.abs(along - 0.02), 0.0)
    block = (np.abs(x + 0.1) <= 0.04) & (np.abs(y - 0.1) <= 0.04)  # Wider than the pads open.
    heights = np.where(block, 0.005, heights).astype(np.float32)
    class_masks = np.stack([bar, block])
    instances = np.where(bar, 0, np.where(block, 1, -1)).astype(np.int32)
    return Heightmap(heights=heights, colors=np.zeros((size, size, 3), np.uint8),
                     class_masks=class_masks, instances=instances, classes=CLASSES,
                     center=(0.45, 0.0), pixel_size=pixel_size)


def _Rotate90(heightmap: Heightmap) -> Heightmap:
    """The heightmap's scene turned by -90 degrees about its centre (np.rot90 of the arrays)."""
    return dataclasses.replace(
        heightmap, heights=np.rot90(heightmap.heights).copy(),
        colors=np.rot90(heightmap.colors).copy(),
        class_masks=np.rot90(heightmap.class_masks, axes=(1, 2)).copy(),
        instances=np.rot90(heightmap.instances).copy())


class _HeightFeatures(nn.Module):
    """A hand-built trunk: every head channel is the (rotated) height channel."""

    def __init__(self, channels: int):
        super().__init__()
        self._channels = channels

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return images[:, 3:4].repeat(1, self._channels, 1, 1)


# The tiny network at 4 mm: fine enough for a hand-built scorer to tell angles 11.25 deg apart.
FINE = dataclasses.replace(TINY, heightmap_size=112, pixel_size=0.004)


def _HandBuiltNetwork() -> GraspNetwork:
    """Scores height on the closing line, penalizes height under the open pads.

    The footprint kernel is +1 on its three middle columns (12 mm) and -2 on the columns under
    the open pads, the same on every row: symmetric under a half turn, like the gripper.
    """
    network = GraspNetwork(FINE, CLASSES)
    network.features = _HeightFeatures(FINE.head_channels)
    _, columns = network.footprint.kernel_size
    offsets = np.abs(np.arange(columns) - columns // 2) * FINE.pixel_size
    kernel = torch.zeros(network.footprint.weight.shape)
    kernel[0, 0, :, offsets <= FINE.pixel_size] = 1.0
    kernel[0, 0, :, offsets >= MAXIMUM_OPENING / 2] = -2.0
    with torch.no_grad():
        network.footprint.weight.copy_(kernel)
        network.footprint.bias.zero_()
    return network


def test_rotated_scene_gives_the_rotated_best_grasp():
    network = _HandBuiltNetwork()
    heightmap = _BarHeightmap(FINE.heightmap_size, FINE.pixel_size)
    best = network.Predict(heightmap)
    # Across the bar (22.5 + 90 degrees), on it.
    assert best.rotation_index == 10 and best.theta == pytest.approx(np.deg2rad(112.5))
    offset = np.array([best.x - 0.5, best.y + 0.03])
    bar_axis = np.array([np.cos(np.pi / 8), np.sin(np.pi / 8)])
    assert abs(offset @ bar_axis) < 0.045 and abs(offset @ [-bar_axis[1], bar_axis[0]]) < 0.004
    assert best.confidence > 0.9

    rotated = network.Predict(_Rotate90(heightmap))
    # The scene turned by -90 degrees: theta - 90 degrees, the point turned about the centre.
    size = FINE.heightmap_size
    assert rotated.rotation_index == (best.rotation_index - 8) % 16
    assert (rotated.row, rotated.column) == (size - 1 - best.column, best.row)
    np.testing.assert_allclose([rotated.x - 0.45, rotated.y], [best.y, -(best.x - 0.45)],
                               atol=1e-9)
    assert np.cos(2 * (rotated.theta - (best.theta - np.pi / 2))) == pytest.approx(1.0)
    assert rotated.confidence == pytest.approx(best.confidence, abs=1e-5)
    # With a half-turn symmetric footprint the whole score map turns with the scene.
    for k in range(16):
        np.testing.assert_allclose(rotated.scores[(k - 8) % 16], np.rot90(best.scores[k]),
                                   atol=1e-5)


def test_rotation_index_maps_to_the_pads_closing_direction():
    # A thin wall along world x (row 68, y = 0.05): only pads closing along y (theta = 90
    # degrees) straddle it without landing on it. A wall along y (column 68, x = 0.5) picks 0.
    network = _HandBuiltNetwork()
    heightmap = _BarHeightmap(FINE.heightmap_size, FINE.pixel_size)
    rows, columns = np.mgrid[0:FINE.heightmap_size, 0:FINE.heightmap_size]
    for wall, theta, axis, position in ((np.abs(rows - 68) <= 1, np.pi / 2, 1, 0.05),
                                        (np.abs(columns - 68) <= 1, 0.0, 0, 0.5)):
        best = network.Predict(dataclasses.replace(
            heightmap, heights=np.where(wall, 0.02, 0.0).astype(np.float32)))
        assert best.theta == pytest.approx(theta)
        assert [best.x, best.y][axis] == pytest.approx(position, abs=1e-9)


def test_any_trunk_agrees_with_itself_on_a_rotated_scene():
    # Any trunk sees identical rotated inputs for theta_k on the scene and theta_k - 90 degrees
    # on the scene turned by -90: their scores agree exactly for k >= 8.
    torch.manual_seed(0)
    network = GraspNetwork(TINY, CLASSES)
    heightmap = _BarHeightmap(TINY.heightmap_size, TINY.pixel_size)
    scores = network.Predict(heightmap).scores
    rotated = network.Predict(_Rotate90(heightmap)).scores
    for k in range(8, 16):
        np.testing.assert_allclose(rotated[k - 8], np.rot90(scores[k]), atol=1e-5)
    assert scores.shape == (16, 64, 64) and 0 <= scores.min() and scores.max() <= 1


def test_network_refuses_a_heightmap_of_other_classes_or_size():
    heightmap = _BarHeightmap(TINY.heightmap_size, TINY.pixel_size)
    with pytest.raises(ValueError, match="classes"):
        HeightmapToInput(heightmap, TINY, ("Cu", "Al"))
    with pytest.raises(ValueError, match="cells"):
        HeightmapToInput(_BarHeightmap(32, TINY.pixel_size), TINY, CLASSES)


# Checkpoints ----------------------------------------------------------------------------------

def _CheckpointError(path, **expected) -> str:
    with pytest.raises(CheckpointError) as error:
        LoadCheckpoint(path, **expected)
    assert isinstance(error.value, UserInputError)
    message = str(error.value)
    assert "\n" not in message
    return message


def test_checkpoint_round_trip_and_refusals(tmp_path):
    torch.manual_seed(1)
    network = GraspNetwork(TINY, CLASSES)
    path = tmp_path / "gn.pt"
    SaveCheckpoint(path, network, extra={"grasps": 12})
    loaded, payload = LoadCheckpoint(path, expected_classes=CLASSES, expected_config="tiny")
    assert payload["grasps"] == 12 and loaded.classes == CLASSES and loaded.config == TINY
    inputs = torch.rand(1, 6, 64, 64)
    with torch.no_grad():
        torch.testing.assert_close(loaded(inputs, [3]), network(inputs, [3]))

    assert "missing" in _CheckpointError(tmp_path / "none.pt")
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(path.read_bytes()[:1000])
    assert "corrupt" in _CheckpointError(corrupt)
    other = tmp_path / "other.pt"
    torch.save({"format": "scrapsort-maskrcnn", "version": 1}, other)
    assert "not a scrapsort Grasp Network checkpoint" in _CheckpointError(other)
    assert "holds config 'tiny', not 'default'" in _CheckpointError(
        path, expected_config="default")
    assert "trained for classes" in _CheckpointError(path, expected_classes=("Cu", "Al"))
    payload = torch.load(path, weights_only=True)
    payload["config"]["stage_widths"] = [8, 8, 16, 32]
    torch.save(payload, tmp_path / "mismatch.pt")
    assert "weights do not fit" in _CheckpointError(tmp_path / "mismatch.pt")
    payload["config"]["surprise"] = 1
    torch.save(payload, tmp_path / "fields.pt")
    assert "bad configuration" in _CheckpointError(tmp_path / "fields.pt")


def test_make_policy_registers_gn_and_heuristic(tmp_path):
    scenario = Scenario()
    scenario.episode.policy = "heuristic"
    assert isinstance(MakePolicy(scenario), HeuristicPolicy)
    scenario.episode.policy = "gn"
    assert isinstance(MakePolicy(scenario), PushGraspPolicy)  # The shipped checkpoint.
    scenario.episode.gn_checkpoint = str(tmp_path / "absent.pt")
    with pytest.raises(UserInputError, match="missing"):
        MakePolicy(scenario)
    SaveCheckpoint(tmp_path / "gn.pt", GraspNetwork(TINY, CLASSES))
    scenario.episode.gn_checkpoint = str(tmp_path / "gn.pt")
    assert isinstance(MakePolicy(scenario), PushGraspPolicy)
    scenario.episode.policy = "telepathy"
    with pytest.raises(UserInputError, match="oracle, gn, heuristic, scripted"):
        MakePolicy(scenario)


# Rewards --------------------------------------------------------------------------------------

@pytest.mark.parametrize("outcome, reward", [
    (Outcome.SORTED_CORRECTLY, 1.0),
    (Outcome.WRONG_BIN, -1.0),
    (Outcome.MISSED, 0.0),
    (Outcome.COLLISION, 0.0),
    (Outcome.DROPPED_IN_TRANSIT, 0.0),
    (Outcome.LOST_AT_RELEASE, 0.0),
    (Outcome.STUCK_TO_GRIPPER, 0.0),
    (Outcome.UNREACHABLE, 0.0),
    (Outcome.TIMEOUT, 0.0),
])
def test_grasp_rewards(outcome, reward):
    assert GraspReward(outcome) == reward


def test_multi_pick_rewards_and_push_outcomes():
    classes = {"a": "Cu", "b": "Cu", "c": "CuAl"}
    assert GraspReward(Outcome.MULTI_PICK, {"a": "Cu", "b": "Cu"}, classes) == 1.0
    assert GraspReward(Outcome.MULTI_PICK, {"a": "Cu", "c": "Cu"}, classes) == -1.0
    assert GraspReward(Outcome.MULTI_PICK, {"a": "CuAl", "b": "CuAl"}, classes) == -1.0
    with pytest.raises(ValueError, match="bins and classes"):
        GraspReward(Outcome.MULTI_PICK)
    with pytest.raises(ValueError, match="no class"):
        GraspReward(Outcome.MULTI_PICK, {"a": "Cu", "z": "Cu"}, classes)
    for outcome in (Outcome.PUSHED, Outcome.PUSHED_OUT, Outcome.NO_EFFECT):
        with pytest.raises(ValueError, match="not the outcome of a grasp"):
            GraspReward(outcome)
    assert {GraspReward(o, {"a": "Cu", "b": "Cu"}, classes) for o in Outcome
            if o not in (Outcome.PUSHED, Outcome.PUSHED_OUT, Outcome.NO_EFFECT)} == {-1, 0, 1}
    record = ActionRecord(index=3, start_time=0.0, end_time=1.0, action_type="grasp",
                          parameters={}, confidence=0.9, outcome="multi_pick",
                          failure_cause="multi_pick", peak_finger_contact_force=1.0,
                          width_at_close=0.01, width_after_lift=0.01, pieces_moved=["a", "c"],
                          pieces_into_bins={"a": "Cu", "c": "Cu"}, pieces_out_of_workspace=[])
    assert RecordReward(record, classes) == -1.0
    with pytest.raises(ValueError, match="not a grasp"):
        RecordReward(dataclasses.replace(record, action_type="push"), classes)


# Alg. 2 ---------------------------------------------------------------------------------------



@pytest.mark.parametrize("confidence, last_grasp_failed, pushes", [
    (0.59, False, True), (0.6, False, False), (0.7, False, False), (0.95, False, False),
    (0.59, True, True), (0.7, True, True), (0.79, True, True), (0.8, True, False),
    (0.95, True, False),
])
def test_alg2_thresholds_choose_push_or_grasp(confidence, last_grasp_failed, pushes):
    config = PushGraspConfig()
    assert ChoosesPush(confidence, last_grasp_failed, config) == pushes
    xy = RectangleCenter(*CU_PIECE[:4])
    policy = PushGraspPolicy(StubNetwork(confidence, xy), config, MotionConfig())
    action = policy(SceneObservation([CU_PIECE, CUAL_PIECE], last_grasp_failed),
                    np.random.default_rng(0))
    if pushes:
        assert isinstance(action, PushAction)
    else:
        assert isinstance(action, GraspAction)
        assert (action.x, action.y, action.theta) == (xy[0], xy[1], 0.3)
        assert action.confidence == confidence and action.target_bin == "Cu"
    # Thresholds come from the config.
    strict = PushGraspConfig(push_below_confidence=0.96, push_below_confidence_after_failure=1.0)
    assert ChoosesPush(confidence, last_grasp_failed, strict)


def test_alg2_target_bin_is_the_class_the_pads_close_over_or_the_nearest():
    observation = SceneObservation([CU_PIECE, CUAL_PIECE])
    rng = np.random.default_rng(0)
    network = StubNetwork(0.9, RectangleCenter(*CUAL_PIECE[:4]))
    action = PushGraspPolicy(network, PushGraspConfig(), MotionConfig())(observation, rng)
    assert action.target_bin == "CuAl"
    heightmap = network.heightmaps[0]
    assert heightmap.size == TINY.heightmap_size and heightmap.classes == CLASSES
    cu, cual = RectangleCenter(*CU_PIECE[:4]), RectangleCenter(*CUAL_PIECE[:4])
    # A small Cu piece and a CuAl one at right angles; the grasp is on the floor nearer a
    # CuAl cell, but the pads, closing along x, reach the Cu piece only: it goes to the Cu bin.
    small_cu, small_cual = (340, 280, 348, 300, "Cu"), (300, 292, 320, 298, "CuAl")
    corner = SceneObservation([small_cu, small_cual])
    point = RectangleCenter(*small_cual[:4]) + np.array([0.011, 0.013])
    network = StubNetwork(0.9, point, theta=0.0)
    # The preferences for centred and wide grips off: the grasp taken is the network's own,
    # off the Cu piece's middle (test_grasp_mask tests the preferences).
    own_grasp = PushGraspConfig(centred_grip_reach=0.0, minimum_grip_chord=0.0)
    action = PushGraspPolicy(network, own_grasp, MotionConfig())(corner, rng)
    assert network.heightmaps[0].ClassAt(point) == "CuAl"
    assert isinstance(action, GraspAction) and action.target_bin == "Cu"
    # Where the pads close over no piece (only without single_piece_grasps, which refuses
    # such grasps), the class of the nearest cell that shows one.
    anywhere = dataclasses.replace(own_grasp, single_piece_grasps=False)
    beside = cual + np.array([0.0, 0.02])
    action = PushGraspPolicy(StubNetwork(0.9, beside, theta=0.0), anywhere,
                             MotionConfig())(observation, rng)
    assert action.target_bin == "CuAl"
    beside = cu + np.array([-0.03, -0.01])
    action = PushGraspPolicy(StubNetwork(0.9, beside, theta=np.pi / 2), anywhere,
                             MotionConfig())(observation, rng)
    assert action.target_bin == "Cu"


def test_alg2_pushes_from_a_boundary_towards_the_piece_centre():
    observation = SceneObservation([CU_PIECE, CUAL_PIECE])
    policy = PushGraspPolicy(StubNetwork(0.1), PushGraspConfig(), MotionConfig())
    centers = [RectangleCenter(*CU_PIECE[:4]), RectangleCenter(*CUAL_PIECE[:4])]
    starts = set()
    for seed in range(6):
        push = policy(observation, np.random.default_rng(seed))
        assert isinstance(push, PushAction)
        direction = np.array([np.cos(push.theta), np.sin(push.theta)])
        contact = np.array([push.x, push.y]) + (BRUSH_HALF_THICKNESS + CONTACT_GAP) * direction
        # The contact is on a piece's boundary and the push heads to that piece's centre.
        nearest = min(centers, key=lambda c: np.linalg.norm(c - contact))
        toward = (nearest - contact) / np.linalg.norm(nearest - contact)
        assert toward @ direction == pytest.approx(1.0, abs=0.02)
        offset = np.abs(contact - nearest)
        assert offset[0] <= 0.021 and offset[1] <= 0.005
        assert offset[0] >= 0.019 or offset[1] >= 0.0035
        assert WORKSPACE.Contains(np.array([push.x, push.y]))[0]
        starts.add((round(push.x, 4), round(push.y, 4)))
    assert len(starts) > 1  # A random choice.
    assert policy(SceneObservation([]), np.random.default_rng(0)) is None


# Engineered baseline --------------------------------------------------------------------------

def test_baseline_grasps_only_the_isolated_piece():
    policy = HeuristicPolicy(OracleConfig(), MotionConfig())
    # Two touching pieces (side by side, world x 0.59..0.63) and one isolated one at the centre.
    touching = [(420, 300, 453, 307, "Cu"), (420, 307, 453, 314, "CuAl")]
    isolated = (300, 236, 333, 243, "CuAl")
    for seed in range(3):
        action = policy(SceneObservation(touching + [isolated]), np.random.default_rng(seed))
        assert isinstance(action, GraspAction)
        assert action.target_bin == "CuAl"
        np.testing.assert_allclose([action.x, action.y], RectangleCenter(*isolated[:4]),
                                   atol=0.001)
        assert abs(np.sin(action.theta)) == pytest.approx(1.0, abs=0.01)  # Across its length.
    # Without the isolated piece, only pushes, from random points in random directions.
    pushes = [policy(SceneObservation(touching), np.random.default_rng(seed)) for seed in range(4)]
    assert all(isinstance(push, PushAction) for push in pushes)
    assert len({round(push.theta, 3) for push in pushes}) == 4
    for push in pushes:
        assert WORKSPACE.Contains(np.array([push.x, push.y]), margin=0.05)[0]


def test_baseline_needs_room_for_the_pads():
    policy = HeuristicPolicy(OracleConfig(), MotionConfig())
    # Two parallel pieces (along x) 25 mm apart: isolated, but closing across either one, a
    # pad would land on the other. It closes at a slant instead (22.5 degrees from the
    # piece's length), where the fingers clear the neighbour.
    pair = [(300, 236, 333, 243, "Cu"), (300, 263, 333, 270, "Cu")]
    slanted = policy(SceneObservation(pair), np.random.default_rng(0))
    assert isinstance(slanted, GraspAction)
    assert abs(np.sin(slanted.theta)) == pytest.approx(np.sin(np.pi / 8), abs=0.01)
    # The same pieces end to end, 25 mm apart: the pads close beside them, on free floor.
    in_line = [(300, 236, 333, 243, "Cu"), (354, 236, 387, 243, "Cu")]
    assert isinstance(policy(SceneObservation(in_line), np.random.default_rng(0)), GraspAction)
    # A parallel neighbour 50-58 mm away lies beyond the pads but under a finger's link (each
    # finger reaches 18 mm beyond its pad's face): a push. At 62-71 mm the fingers clear it.
    under_link = [(300, 236, 333, 243, "Cu"), (300, 280, 333, 287, "Cu")]
    slanted = policy(SceneObservation(under_link), np.random.default_rng(0))
    assert isinstance(slanted, GraspAction) and abs(np.sin(slanted.theta)) < 0.99
    beyond = [(300, 236, 333, 243, "Cu"), (300, 290, 333, 297, "Cu")]
    across = policy(SceneObservation(beyond), np.random.default_rng(0))
    assert isinstance(across, GraspAction)
    assert abs(np.sin(across.theta)) == pytest.approx(1.0, abs=0.01)
    # A piece wider than the open pads (90 mm square) is never grasped.
    wide = [(283, 203, 356, 276, "Cu")]
    assert isinstance(policy(SceneObservation(wide), np.random.default_rng(0)), PushAction)
    assert policy(SceneObservation([]), np.random.default_rng(0)) is None


def test_baseline_keeps_the_open_fingers_off_the_walls():
    policy = HeuristicPolicy(OracleConfig(), MotionConfig())
    # A lone piece along x, grasped closing along y: the open fingers' outer faces reach 58 mm
    # from the tcp. At y = 0.167 they would end 1 mm from the +y wall (0.225), inside the 3 mm
    # clearance; the pad centres alone (0.043 m out) would seem clear of it.
    near_wall = (300, 100, 333, 107, "Cu")
    assert RectangleCenter(*near_wall[:4])[1] == pytest.approx(0.167, abs=0.001)
    opening = MotionConfig().pregrasp_opening
    assert not FingersClearWalls(RectangleCenter(*near_wall[:4]), np.pi / 2, opening,
                                 WORKSPACE)
    # So it closes at the direction nearest to across whose fingers clear the wall: 45
    # degrees from the piece's length (22.5 degrees does not clear it).
    grasp = policy(SceneObservation([near_wall]), np.random.default_rng(0))
    assert isinstance(grasp, GraspAction)
    np.testing.assert_allclose([grasp.x, grasp.y], RectangleCenter(*near_wall[:4]), atol=0.001)
    assert abs(np.sin(grasp.theta)) == pytest.approx(np.sin(np.pi / 4), abs=0.01)
    assert FingersClearWalls(np.array([grasp.x, grasp.y]), grasp.theta, opening, WORKSPACE)
    for nearer_across in (np.pi / 2 - np.pi / 8, np.pi / 2 + np.pi / 8):
        assert not FingersClearWalls(np.array([grasp.x, grasp.y]), nearer_across, opening,
                                     WORKSPACE)
    # 12 mm farther in, the fingers clear it across the piece.
    inside = (300, 110, 333, 117, "Cu")
    across = policy(SceneObservation([inside]), np.random.default_rng(0))
    assert isinstance(across, GraspAction)
    assert abs(np.sin(across.theta)) == pytest.approx(1.0, abs=0.01)
    # An isolated piece that is graspable across is taken across, before another piece that
    # is graspable only at another direction.
    both = policy(SceneObservation([near_wall, (300, 236, 333, 243, "CuAl")]),
                  np.random.default_rng(0))
    assert both.target_bin == "CuAl" and abs(np.sin(both.theta)) == pytest.approx(1.0, abs=0.01)


def _SweepClearsTheWalls(push: PushAction) -> bool:
    """Whether the brush block stays clear of the walls from landing to the sweep's end."""
    shift = FitSweepInsideTray(*RunUpAndEnd(push, MotionConfig()), push.theta, WORKSPACE)
    return shift is not None and not shift.any()


def test_no_policy_lands_the_brush_on_a_wall_for_a_piece_in_a_corner():
    # A 12 x 9 mm piece 1.5 cm from two walls: the open fingers cannot get beside it, and no
    # sweep can get behind it (the brush block is 10 cm wide). The learned policy does nothing
    # rather than land the brush on a wall, which knocks it out of the pads; the baseline
    # falls back on the oracle's push, which keeps the brush block clear of the walls.
    corner = (143, 65, 153, 72, "Cu")
    center = RectangleCenter(*corner[:4])
    assert WORKSPACE.Contains(center, margin=0.014)[0]
    assert not WORKSPACE.Contains(center, margin=0.016)[0]
    observation = SceneObservation([corner])
    learned = PushGraspPolicy(StubNetwork(0.95, center, theta=0.0), PushGraspConfig(),
                              MotionConfig())
    baseline = HeuristicPolicy(OracleConfig(), MotionConfig())
    for seed in range(3):
        assert learned(observation, np.random.default_rng(seed)) is None
        push = baseline(observation, np.random.default_rng(seed))
        assert isinstance(push, PushAction) and _SweepClearsTheWalls(push)
    # With another piece in the open, each still acts on that one.
    middle = (300, 236, 333, 243, "Cu")
    both = SceneObservation([corner, middle])
    assert baseline(both, np.random.default_rng(0)) is not None
    push = PushGraspPolicy(StubNetwork(0.3, center, theta=0.0), PushGraspConfig(),
                           MotionConfig())(both, np.random.default_rng(0))
    assert isinstance(push, PushAction)
    assert WORKSPACE.Contains(np.array([push.x, push.y]), margin=0.05)[0]


def test_baseline_pushes_a_cluster_off_a_wall_where_no_random_push_fits():
    # Four touching pieces against the +y wall (the first 5 mm from it), as random pushes
    # leave them (the Sec. VI-D baseline at 0b2b31c stopped so after 16 and 11 actions): no
    # random push fits (the brush cannot land behind them), so the baseline pushes as the
    # oracle does, the brush block clear of the walls, away from the wall.
    cluster = [(280, 60, 313, 67, "Cu"), (290, 67, 323, 74, "CuAl"), (300, 74, 333, 81, "Cu"),
               (285, 81, 318, 88, "CuAl")]
    observation = SceneObservation(cluster)
    baseline = HeuristicPolicy(OracleConfig(), MotionConfig())
    oracle = OraclePolicy(OracleConfig(), MotionConfig())
    for seed in range(3):
        push = baseline(observation, np.random.default_rng(seed))
        assert push == oracle(observation, np.random.default_rng(seed))
        assert isinstance(push, PushAction) and _SweepClearsTheWalls(push)
        assert np.sin(push.theta) < -0.5  # Away from the +y wall.


# The policy system's optional colour image ----------------------------------------------------

def test_policy_system_passes_the_rgb_image_only_when_connected():
    seen = []

    def Policy(observation, rng):
        seen.append(observation.rgb_image)
        return None

    system = PolicySystem(Policy, CAMERA, WORKSPACE, random_seed=0)
    context = system.CreateDefaultContext()
    system.GetInputPort("detections").FixValue(context, [])
    depth = ImageDepth32F(8, 6)
    depth.mutable_data[:] = FLOOR_DEPTH
    system.GetInputPort("depth_image").FixValue(context, depth)
    system.GetInputPort("request").FixValue(context, PolicyRequest(0, False))
    system.GetOutputPort("action").Eval(context)
    rgb = ImageRgba8U(8, 6)
    rgb.mutable_data[:] = 7
    system.GetInputPort("rgb_image").FixValue(context, rgb)
    system.GetOutputPort("action").Eval(context)
    assert seen[0] is None
    assert seen[1].shape == (6, 8, 3) and (seen[1] == 7).all()
