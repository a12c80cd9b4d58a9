"""Each failure cause of the taxonomy, produced by a scripted scene built to cause it."""

import copy
import json
import math

import numpy as np
import pytest
import yaml
from pydrake.geometry import Role
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator

from diagrams.sorting import MakeSortingDiagram, SetSortingInitialState
from planning.actions import FAILURE_CAUSES, Outcome
from planning.planner import Mode
from planning.policies.oracle import PAD_THICKNESS
from scrapsort.episode import RunEpisode
from scrapsort.scenario import LoadScenario, MotionConfig

# One copper piece lying flat in the middle of the tray, and a scripted policy.
BASE = {
    "num_pieces": 1,
    "scrap": {"class_fractions": {"Cu": 1.0}, "longest_dimension_range": [0.045, 0.05]},
    "pile": {"kind": "placed", "placements": [[0.45, 0.0, 0.0]], "settle_time": 0.5},
    "episode": {"policy": "scripted", "max_actions": 1},
}


def _Grasp(x, y, theta, target_bin="Cu"):
    return {"type": "grasp", "x": x, "y": y, "theta": theta, "target_bin": target_bin}


# A copper piece with an aluminium fin (scrap seed 213) pinched near one end across 21 mm,
# the pads askew, in the quick carry and lowering of the defaults before 2026-12-17 (1.2 s and
# 0.3 s): in a light grip (25 N) it is carried still (under 1 mm of slip) but stays on a pad
# when the pads open over the bin, and only a release retry frees it; the default 150 N (at
# most k_p w / 4 at this width: README Modelling notes, 2F-85) holds it squarely, and it drops
# into the bin as the pads open. Until the retries shook low in the bin (2026-12-25,
# seventeenth session) the light grip's retry flung it out of the workspace; shaken low, it
# lands in the bin, and so did the neighbours of the 1 ms step's search that the light grip
# lost then (x = 0.434 at 1.38 rad, 0.4308 at 1.42; at 150 N the first sticks through both
# retries). (The 2 ms step's scene was 0.4308 at 1.38; the 4 ms step's light grip dropped it
# in the carry.)
LIGHT_GRIP_PINCH = {
    "random_seed": 213,
    "motion": {"carry_duration": 1.2, "lower_duration": 0.3},
    "scrap": {"class_fractions": {"CuAl": 1.0}, "longest_dimension_range": [0.04, 0.06]},
    "episode": {"script": [_Grasp(0.428, 0.0, 1.38, "CuAl")]},
}

# The bent tube that stays wedged on a pad after the release (see "stuck_to_gripper").
STUCK_SCENE = {
    "random_seed": 30,
    "scrap": {"longest_dimension_range": [0.04, 0.06]},
    "episode": {"script": [_Grasp(0.452, 0.0, 1.5015)]},
}

# A bent tube (scrap seed 26) that stays on a pad at the first release and is shaken off by
# the first release retry, into the bin. Shaken at the release height, as until 2026-12-25
# (seventeenth session), it flew over the bin's wall (lost_at_release); shaken low in the bin
# (motion.shake_height) it lands inside. Of seeds 16-30, 33 and 35-37 at x = 0.452 at the
# 1 ms step, eight needed retries: shaken high, 4 were sorted, seed 26 lost and seeds 30, 33
# and 35 stuck through both retries; shaken low, all but seed 35 were sorted (30 and 33 at
# the second retry).
SHAKEN_OFF_SCENE = STUCK_SCENE | {"random_seed": 26}

# The copper piece grasped for the CuAl bin (the "wrong_bin" scene).
WRONG_BIN_GRASP = _Grasp(0.44, 0.0, math.pi / 2, "CuAl")

SCENES = {
    # Closing on an empty patch of the tray.
    "missed": {"episode": {"script": [_Grasp(0.55, 0.1, 0.0)]}},
    # Closing along the piece: the pads press on its two ends and slide in over them as they
    # close; when the close ends (pads 7 mm apart) both still press along the closing axis,
    # and in the lift the piece pops out under them. Found by trying grasps of it at the 1 ms
    # step (2026-12-25): at x = 0.447, 0.453 and 0.456 the pads are over it by then (missed),
    # at 0.45 they lift it, and turned by -0.03 or 0.05 rad at 0.45 it slips too. (At the
    # 2 ms step the scene was x = 0.45, and 3 mm either side slipped too.)
    "slipped_in_lift": {"episode": {"script": [_Grasp(0.444, 0.0, 0.0)]}},
    # The left pad comes down right on top of a piece lying across its path.
    "collision": {"pile": {"placements": [[0.45, 0.0, math.pi / 2]]},
                  "episode": {"script": [_Grasp(0.4925, 0.0, 0.0)]}},
    # A copper piece carried to the CuAl bin (a misclassification). Pinched 1 cm off its
    # middle: closed right across the middle, the pads squeeze it out within 2 s of the lift.
    # The bin check is off: it would see the Cu piece leave the tray and take it to the Cu bin
    # (test_the_bin_check_takes_a_lifted_piece_to_its_own_bin).
    "wrong_bin": {"episode": {"script": [WRONG_BIN_GRASP], "bin_check": {"enabled": False}}},
    # Two pieces side by side, squeezed together. At the 1 ms step (2026-12-25, scenario
    # plant_config) 6 and 7.5 mm either side of the grasp lift both; at 6.5, 7 (the scene at
    # 2 ms) and 8 mm both are squeezed out in the lift. (At 2 ms, 6 and 7 mm lifted both; at
    # 10 mm the pads push both aside.)
    "multi_pick": {"num_pieces": 2,
                   "pile": {"placements": [[0.45, -0.006, 0.0], [0.45, 0.006, 0.0]]},
                   "episode": {"script": [_Grasp(0.45, 0.0, math.pi / 2)]}},
    # A grasp far beyond the UR5's 0.85 m reach.
    "unreachable": {"episode": {"script": [_Grasp(1.3, 0.0, 0.0)]}},
    # A piece lying across a low rim is swept over it by a brush skimming the floor.
    "pushed_out_of_workspace": {
        "tray": {"wall_height": 0.0005},
        "pile": {"placements": [[0.45, 0.222, 0.0]]},
        "motion": {"push_length": 0.12, "push_brush_clearance": 0.0},
        "episode": {"script": [{"type": "push", "x": 0.45, "y": 0.18, "theta": math.pi / 2}]},
    },
    # A copper piece with an aluminium fin (scrap seed 208) pinched near one end across a thin
    # section, the pads askew: the pads close to 4 mm, where the finger servo presses with
    # about 20 N whatever the set grip (2F-85, README Modelling notes); it holds through the
    # lift, swings about the pads and is flung out in the carry. Chaotic: at the 1 ms step
    # (2026-12-25, scenario plant_config) and a 25 N grip, x = 0.418 at 1.40 rad drops it;
    # 0.420 at 1.38 and 1.40, 0.422 at 1.38 and 1.42, 0.424 and 0.426 at 1.40 hold it into
    # the bin. (At 2 ms, 0.422 at 1.40
    # dropped it, and at 150 N it landed in the bin after slipping 21 cm.)
    "dropped_in_transit": {
        "random_seed": 208,
        "gripper": {"grip_force": 25.0},
        "scrap": {"class_fractions": {"CuAl": 1.0}, "longest_dimension_range": [0.04, 0.06]},
        "episode": {"script": [_Grasp(0.418, 0.0, 1.40, "CuAl")]},
    },
    # Carried all the way to a Cu "bin" only 5 mm wide and flat: released over it, the piece
    # lands beside it. In a light grip (25 N) and a quick carry and lowering (1.2 s and 0.3 s,
    # the defaults before 2026-12-17's): the default's firm grip, or its slower carry, drops it
    # straight onto the 5 mm bin.
    "lost_at_release": {
        "gripper": {"grip_force": 25.0},
        "motion": {"carry_duration": 1.2, "lower_duration": 0.3},
        "bins": [{"piece_class": "Cu", "center": [0.05, 0.40], "inner_width": 0.005,
                  "wall_height": 0.0005},
                 {"piece_class": "CuAl", "center": [0.05, -0.40]}],
        "episode": {"script": [_Grasp(0.45, 0.0, math.pi / 2)]},
    },
    # A bent copper tube (scrap seed 30) grasped across its middle stays on a pad when the pads
    # open over the bin: the pad is wedged between the tube's two end segments. Found by trying
    # seeds 16-36 at x = 0.448, 0.452 and 0.456 at the 2 ms step (2026-12-17, scenario
    # plant_config): seeds 30, 33 and 35 stick at all three, 8 more at one or two (seed 23, the
    # scene at 4 ms, sticks at 0.452 but then falls out of the workspace); at the 1 ms step
    # (2026-12-25) seed 30 still sticks at 0.452 and 0.456, and seeds 33 and 35 at 0.452,
    # even through two release retries (shaken low in the bin since the seventeenth session,
    # seed 30's and 33's come off at the second; SHAKEN_OFF_SCENE). Without release
    # retries (motion.release_retries) it stays stuck through the grasp; the clear between
    # actions (motion.clear_attempts) then takes it back over its bin.
    "stuck_to_gripper": STUCK_SCENE | {"motion": {"release_retries": 0}},
    # The episode's time budget ends in the middle of a grasp.
    "timeout": {"episode": {"max_sim_time": 3.0, "script": [_Grasp(0.45, 0.0, math.pi / 2)]}},
}


def _Records(scene: dict, out) -> list[dict]:
    """Runs the whole scene (BASE already merged in) on the small scenario; its records."""
    scenario = LoadScenario(name_or_file="small", overrides=yaml.safe_dump(scene))
    RunEpisode(scenario, out, record_replay=False, show_progress=False)
    return [json.loads(line) for line in (out / "episode.jsonl").read_text().splitlines()]


def _Merged(changes: dict) -> dict:
    merged = copy.deepcopy(BASE)
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = {**merged[key], **value}
        else:
            merged[key] = value
    return merged


@pytest.mark.parametrize("cause", sorted(SCENES))
def test_scripted_scene_causes_its_failure(cause, tmp_path):
    records = _Records(_Merged(SCENES[cause]), tmp_path / cause)
    assert len(records) == 1
    (record,) = records
    assert record["failure_cause"] == cause
    assert record["failure_cause"] in FAILURE_CAUSES
    assert Outcome(record["outcome"])  # One of the judge's outcomes.
    if cause == "slipped_in_lift":
        assert record["pieces_pinched_at_close"] == ["scrap_000"]  # Between the pads,
        assert record["width_at_close"] > 0.001
        assert record["pieces_lifted"] == []  # and out of them at the top of the lift.
    if cause in ("missed", "collision"):
        assert record["pieces_pinched_at_close"] == []
    if cause == "pushed_out_of_workspace":
        assert record["pieces_out_of_workspace"] == ["scrap_000"]
    if cause == "unreachable":
        assert record["tracking_error"] > 0.03
    if cause == "dropped_in_transit":
        assert record["finger_force_at_lift"] > 1.0  # Held at the top of the lift,
        assert record["slip_during_transport"] > 0.05  # then lost before the release.
    if cause == "lost_at_release":
        assert record["slip_during_transport"] < 0.01  # Held still to the release,
        assert record["pieces_out_of_workspace"] == ["scrap_000"]  # then not in the bin.
    if cause == "stuck_to_gripper":
        # The grasp failed at its release; before the episode goes on (here: ends), the
        # gripper takes the piece back over the grasp's bin and shakes it off there.
        summary = json.loads((tmp_path / cause / "summary.json").read_text())
        (clear,) = summary["gripper_clears"]
        assert clear["after_action"] == 0 and clear["target_bin"] == "Cu"
        assert clear["pieces"] == ["scrap_000"] and clear["still_held"] == []
        assert clear["pieces_into_bins"] == {"scrap_000": "Cu"}
        assert summary["pieces_sorted_correctly"] == 1
        assert summary["pieces_stuck_to_gripper"] == 0 and summary["actions"] == 1
    if cause in ("wrong_bin", "multi_pick"):
        assert record["finger_force_at_lift"] > 1.0
        assert record["slip_during_transport"] < 0.01
    if cause == "multi_pick":  # Squeezed side by side between the pads.
        assert record["pieces_pinched_at_close"] == ["scrap_000", "scrap_001"]
    if cause == "wrong_bin":  # Pinched 1 cm off its middle, across it.
        assert 0.008 < record["offset_across_pads_at_lift"]["scrap_000"] < 0.012
        # Lying on the floor, it is held by the pads' lower part: its centre of mass under
        # their centres, above the fingertips (18 mm under them).
        assert 0.010 < record["depth_down_pads_at_lift"]["scrap_000"] < 0.018


@pytest.mark.parametrize("x, theta, cause", [
    # A finger lands on the top of the +x wall (x = 0.675): the descent stops, and the arm,
    # held up, lags its command by about 3 cm (2.7 cm at a 25 N grip, 3.3 cm at 150 N, where
    # the closing pads drag the finger off the wall). The wall explains the lag: a collision,
    # whatever the tracking error.
    (0.647, 1.9635, "collision"),
    # A plain miss: nothing between the pads. The arm then lags at its joint speed limits on
    # the way to the bin and home, by more than the unreachable threshold, which says nothing
    # about the grasp: the tracking error counts only while the arm reaches for it.
    (0.60, 1.9635, "missed"),
])
def test_grasps_by_the_wall_are_judged_by_what_the_fingers_met(x, theta, cause, tmp_path):
    changes = {"episode": {"script": [_Grasp(x, -0.05, theta)]}}
    (record,) = _Records(_Merged(changes), tmp_path)
    assert record["failure_cause"] == cause
    assert record["peak_finger_contact_force"] == 0.0  # No piece was touched.
    if cause == "missed":
        assert record["tracking_error"] < 0.03


def test_the_default_grip_releases_the_pinch_that_a_light_grip_leaves_on_a_pad(tmp_path):
    """LIGHT_GRIP_PINCH at 25 N: on a pad at the release, freed by a retry into the bin; at
    the default grip force (150 N): sorted as the pads open, no retry needed."""
    (light,) = _Records(_Merged(LIGHT_GRIP_PINCH | {"gripper": {"grip_force": 25.0}}),
                        tmp_path / "light")
    assert light["release_retries"] >= 1 and light["slip_during_transport"] < 0.01
    assert light["pieces_into_bins"] == {"scrap_000": "CuAl"}
    (record,) = _Records(_Merged(LIGHT_GRIP_PINCH), tmp_path / "default")
    assert record["outcome"] == Outcome.SORTED_CORRECTLY.value
    assert record["release_retries"] == 0
    assert record["pieces_into_bins"] == {"scrap_000": "CuAl"}
    assert record["finger_force_at_lift"] > 25.0  # More than the light grip could give.


def test_the_bin_check_takes_a_lifted_piece_to_its_own_bin(tmp_path):
    """The "wrong_bin" grasp with the bin check on (the default): from above the CuAl bin the
    camera sees the Cu piece gone from the tray and no CuAl area gone, and the arm carries the
    piece on to the Cu bin."""
    scene = _Merged({"episode": {"script": [WRONG_BIN_GRASP]}})
    (record,) = _Records(scene, tmp_path)
    assert record["parameters"]["target_bin"] == "CuAl"
    assert record["checked_bin"] == "Cu"
    assert record["tray_area_lost"]["CuAl"] == 0 and record["tray_area_lost"]["Cu"] > 100
    assert record["outcome"] == Outcome.SORTED_CORRECTLY.value
    assert record["pieces_into_bins"] == {"scrap_000": "Cu"}


# A Cu and a CuAl piece side by side (scrap seed 2; seeds 1 and 4 do the same, seed 3's
# pads land on one), 7 mm either side of a grasp that squeezes them together and lifts both.
MIXED_PAIR = {
    "num_pieces": 2, "random_seed": 2,
    "scrap": {"class_fractions": {"Cu": 0.5, "CuAl": 0.5}},
    "pile": {"placements": [[0.45, -0.007, 0.0], [0.45, 0.007, 0.0]]},
    "episode": {"script": [_Grasp(0.45, 0.0, math.pi / 2, "Cu")]},
}


@pytest.mark.parametrize("return_mixed", [False, True])
def test_the_bin_check_returns_a_mixed_multi_pick_to_the_tray_when_asked(return_mixed,
                                                                          tmp_path):
    """From above the Cu bin both classes are seen to have lost a piece. Without
    ``return_mixed`` the pair goes into the Cu bin, one of them wrongly; with it (the default)
    the pair is released back over the tray, a failed multi-pick, and both pieces stay there
    to be sorted."""
    scene = _Merged(MIXED_PAIR)
    scene["episode"]["bin_check"] = {"return_mixed": return_mixed}
    (record,) = _Records(scene, tmp_path)
    assert min(record["tray_area_lost"].values()) > 200  # Both classes lost a piece.
    # With the depth image the areas are counted pixel by pixel; the masks (ground truth)
    # cover all the area the tray lost, so no unseen piece is suspected.
    assert record["tray_unseen_area_lost"] is not None
    assert record["tray_unseen_area_lost"] < 0.5 * record["tray_median_area"]
    assert record["pieces_lifted"] == ["scrap_000", "scrap_001"]
    summary = json.loads((tmp_path / "summary.json").read_text())
    if not return_mixed:
        assert record["outcome"] == Outcome.MULTI_PICK.value and record["checked_bin"] == "Cu"
        assert record["pieces_into_bins"] == {"scrap_000": "Cu", "scrap_001": "Cu"}
        assert summary["pieces_in_wrong_bin"] == 1
    else:
        assert record["outcome"] == Outcome.RETURNED_TO_TRAY.value
        assert record["failure_cause"] == "multi_pick" and record["checked_bin"] == "tray"
        # Every class lost at least mixed_fraction (0.75) of the median detection's area, and
        # the tray at least mixed_total_fraction (1.8) of it in all.
        assert min(record["tray_area_lost"].values()) >= 0.75 * record["tray_median_area"]
        assert record["tray_total_area_lost"] >= 1.8 * record["tray_median_area"]
        assert record["pieces_into_bins"] == {} and record["pieces_out_of_workspace"] == []
        assert summary["pieces_left"] == 2 and summary["pieces_in_wrong_bin"] == 0


def test_a_piece_stuck_on_a_pad_is_shaken_off_into_its_bin(tmp_path):
    """A tube stuck on a pad, with the default release retries: the shake frees it."""
    (record,) = _Records(_Merged(SHAKEN_OFF_SCENE), tmp_path)
    assert record["outcome"] == Outcome.SORTED_CORRECTLY.value
    assert record["pieces_into_bins"] == {"scrap_000": "Cu"}
    assert record["release_retries"] >= 1


def test_a_piece_no_retry_frees_comes_off_at_a_final_clear_when_the_tray_is_empty(tmp_path):
    """Scrap seed 35's tube stays on a pad through both release retries and the clear after
    the grasp (2026-12-25, the 1 ms step); the tray is empty, so no action follows and the
    planner clears again (motion.final_clear_attempts): the second clear shakes it into its
    bin. Until the eighteenth session the episode ended with it on the gripper."""
    (record,) = _Records(_Merged(STUCK_SCENE | {"random_seed": 35}), tmp_path)
    assert record["outcome"] == Outcome.STUCK_TO_GRIPPER.value
    assert record["release_retries"] == 2
    summary = json.loads((tmp_path / "summary.json").read_text())
    first, *final = summary["gripper_clears"]
    assert first["still_held"] == ["scrap_000"]
    assert 1 <= len(final) <= MotionConfig().final_clear_attempts
    assert final[-1]["pieces_into_bins"] == {"scrap_000": "Cu"}
    assert summary["pieces_sorted_correctly"] == 1 and summary["pieces_stuck_to_gripper"] == 0


def test_the_policy_decides_knowing_the_outcome_of_the_action_just_judged(tmp_path):
    # A two-grasp script: a miss on empty floor, then the piece. The policy is asked for the
    # second action with the first one's outcome in its request (its index, whether the last
    # grasp failed, the grasps that failed on the scene): asked with the request the planner
    # had before it judged the miss, the script played its first grasp twice.
    miss, piece = _Grasp(0.55, 0.1, 0.0), _Grasp(0.45, 0.0, math.pi / 2)
    records = _Records(_Merged({"episode": {"max_actions": 2, "script": [miss, piece]}}),
                       tmp_path / "two")
    assert [record["outcome"] for record in records] == ["missed", "sorted_correctly"]
    assert [record["parameters"]["x"] for record in records] == [0.55, 0.45]


def test_the_brush_stays_upright_and_firm_in_the_pads_through_a_push():
    """The "pushed_out_of_workspace" push, watched every 0.1 s from fetch to put-back, with the
    brush standing 2 cm off the middle of its holder in x and y: the pads hold the 20 mm handle
    at its width, the brush stays upright, and it is put back in the middle of the holder.
    (With the handle in point contact the pads sank 7 mm into it each, and it tilted by 26
    degrees; compliant hydroelastic, it was dragged out of its holder at the put-back; put
    back where it was fetched, it walked off the holder over a dozen pushes.)"""
    scene = _Merged(SCENES["pushed_out_of_workspace"])
    scenario = LoadScenario(name_or_file="small", overrides=yaml.safe_dump(scene))
    setup = MakeSortingDiagram(scenario)
    simulator = Simulator(setup.diagram)
    context = simulator.get_mutable_context()
    SetSortingInitialState(setup, context, scenario)
    plant, planner = setup.plant, setup.planner
    plant_context = plant.GetMyContextFromRoot(context)
    brush = plant.GetBodyByName("brush")
    X_WHome = plant.EvalBodyPoseInWorld(plant_context, brush)
    z_rest = X_WHome.translation()[2]
    plant.SetFreeBodyPose(plant_context, brush, RigidTransform(
        X_WHome.rotation(), X_WHome.translation() + [0.02, 0.02, 0.0]))
    inspector = setup.station.GetSubsystemByName("scene_graph").model_inspector()
    pads = [geometry for geometry in inspector.GetAllGeometryIds(Role.kProximity)
            if inspector.GetName(geometry).endswith("::pad")]
    assert len(pads) == 2
    tilts, held_gaps = [], []
    while planner.GetPlannerState(planner.GetMyContextFromRoot(context)).mode != Mode.DONE:
        simulator.AdvanceTo(context.get_time() + 0.1)
        X_WB = plant.EvalBodyPoseInWorld(plant_context, brush)
        tilts.append(math.degrees(math.acos(min(1.0, X_WB.rotation().matrix()[2, 2]))))
        if X_WB.translation()[2] > z_rest + 0.01:  # Lifted: in the pads.
            query = plant.get_geometry_query_input_port().Eval(plant_context)
            p_WP = [query.GetPoseInWorld(pad).translation() for pad in pads]
            held_gaps.append(float(np.linalg.norm(p_WP[1] - p_WP[0])) - PAD_THICKNESS)
    (record,) = planner.GetPlannerState(planner.GetMyContextFromRoot(context)).records
    assert record.failure_cause == "pushed_out_of_workspace"  # The push did its work.
    assert len(held_gaps) > 20  # The brush was carried to the sweep and back.
    assert max(tilts) < 5.0
    assert min(held_gaps) > 0.019  # The handle is 20 mm thick.
    X_WB = plant.EvalBodyPoseInWorld(plant_context, brush)
    assert np.linalg.norm(X_WB.translation() - X_WHome.translation()) < 0.01
