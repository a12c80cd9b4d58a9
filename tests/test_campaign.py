"""Campaigns: parallel episodes, resume after a kill, crash records, analysis and the report."""

import json
import os
import pathlib
import re
import signal
import subprocess
import sys
import time

import cv2
import numpy as np
import pytest
from steps import BOOKKEEPING_PLANT

from scrapsort.analysis import GRASP_RANKINGS, Analyze, RankingAuc
from scrapsort.campaign import EpisodeTask, RunCampaign, RunEpisodeTask, _RunOnPool
from scrapsort.cli import main
from scrapsort.report import PLOTS, WriteReport

# One piece, one action, at the bookkeeping step (tests/steps.py).
TINY = f"{{num_pieces: 1, episode: {{max_actions: 1}}, {BOOKKEEPING_PLANT}}}"


class _Bar:
    failed = 0

    def update(self, n):
        pass

    def set_postfix(self, **kwargs):
        pass

    def write(self, *args, **kwargs):
        pass


def test_killed_campaign_resumes_and_records_each_episode_once(tmp_path):
    out = tmp_path / "campaign"
    command = [sys.executable, "-m", "scrapsort.cli", "campaign", "--scenario", "small",
               "--episodes", "3", "--workers", "1", "--no-replay", "--set", TINY,
               "--out", str(out)]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               start_new_session=True)
    first = out / "episodes" / "seed_000000" / "summary.json"
    deadline = time.time() + 300
    while not first.exists() and time.time() < deadline and process.poll() is None:
        time.sleep(0.2)
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    assert first.exists()
    first_bytes = first.read_bytes()
    results = RunCampaign(scenario="small", seeds=[0, 1, 2], policy=None, workers=2, out=out,
                          overrides=TINY, record_replay=False, progress=False)
    assert [r.status for r in results] == ["done", "done", "done"]
    assert first.read_bytes() == first_bytes, "a finished episode was run again"
    summaries = sorted(out.glob("episodes/*/summary.json"))
    assert [p.parent.name for p in summaries] == ["seed_000000", "seed_000001", "seed_000002"]
    for path in summaries:
        summary = json.loads(path.read_text())
        lines = (path.parent / "episode.jsonl").read_text().splitlines()
        assert len(lines) == summary["actions"] >= 1
    # Same arguments again: nothing left to run.
    again = RunCampaign(scenario="small", seeds=[0, 1, 2], policy=None, workers=2, out=out,
                        overrides=TINY, record_replay=False, progress=False)
    assert [r.wall_time_s for r in again] == [r.wall_time_s for r in results]


def _SessionProcesses(session: int) -> set[int]:
    """The live processes of a session (Linux /proc), zombies left out."""
    found = set()
    for stat in pathlib.Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue  # Gone meanwhile.
        if fields[0] != "Z" and int(fields[3]) == session:
            found.add(int(stat.parent.name))
    return found


@pytest.mark.skipif(not pathlib.Path("/proc/self/stat").exists(), reason="reads Linux /proc")
def test_a_killed_campaign_takes_its_workers_with_it(tmp_path):
    out = tmp_path / "campaign"
    command = [sys.executable, "-m", "scrapsort.cli", "campaign", "--scenario", "small",
               "--episodes", "2", "--workers", "1", "--no-replay", "--out", str(out)]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               start_new_session=True)
    try:
        # The worker makes the first episode's folder as the episode starts.
        started = out / "episodes" / "seed_000000"
        deadline = time.time() + 300
        while not started.exists() and time.time() < deadline and process.poll() is None:
            time.sleep(0.2)
        assert started.exists() and process.poll() is None
        assert _SessionProcesses(process.pid) - {process.pid}, "no worker started"
        os.kill(process.pid, signal.SIGKILL)  # The campaign process alone, not its group.
        process.wait()
        deadline = time.time() + 20
        while _SessionProcesses(process.pid) and time.time() < deadline:
            time.sleep(0.2)
        assert not _SessionProcesses(process.pid), "a worker outlived its campaign"
        assert not (started / "summary.json").exists()  # Cut short: a resume starts it over.
    finally:
        try:
            os.killpg(process.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def test_a_crashing_episode_is_recorded_and_the_others_finish(tmp_path):
    good = EpisodeTask(scenario="small", overrides=TINY, seed=4, policy=None,
                       out_dir=str(tmp_path / "good"), record_replay=False)
    bad = EpisodeTask(scenario="small", overrides=TINY, seed=5, policy="telepathy",
                      out_dir=str(tmp_path / "bad"), record_replay=False)
    _RunOnPool([bad, good], 2, _Bar())
    assert (tmp_path / "good" / "summary.json").exists()
    error = json.loads((tmp_path / "bad" / "error.json").read_text())
    assert "unknown policy 'telepathy'" in error["error"] and error["seed"] == 5
    assert RunEpisodeTask(bad).status == "failed"


def _WriteEpisode(folder, summary, records):
    folder.mkdir(parents=True)
    (folder / "summary.json").write_text(json.dumps(summary))
    (folder / "episode.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))


def _Record(index, action_type, outcome, cause=None, confidence=1.0, force=10.0, near=1,
            target="Cu", width=None, class_score=None):
    parameters = {"target_bin": target}
    if class_score is not None:
        parameters["class_score"] = class_score
    return {"index": index, "start_time": float(index), "end_time": index + 1.0,
            "action_type": action_type, "parameters": parameters,
            "confidence": confidence, "outcome": outcome, "failure_cause": cause,
            "peak_finger_contact_force": force, "pieces_near_action": near,
            "width_at_close": width}


@pytest.fixture
def fixed_campaign(tmp_path):
    out = tmp_path / "fixed"
    out.mkdir()
    (out / "campaign.json").write_text(json.dumps(
        {"format": "scrapsort-campaign", "scenario": "small", "overrides": None,
         "seeds": [0, 1, 2], "policy": "oracle", "record_replay": False}))
    base = {"actions": 0, "grasps": 0, "pushes": 0, "pieces_in_wrong_bin": 0,
            "pieces_left": 0, "end_reason": "workspace_empty", "sim_time_s": 10.0,
            "real_time_factor": 1.0}
    _WriteEpisode(out / "episodes" / "seed_000000", {
        **base, "pieces_total": 2, "pieces_sorted_correctly": 2, "actions": 3, "grasps": 2,
        "pushes": 1, "bin_contents": {"Cu": {"Cu": 1}, "CuAl": {"CuAl": 1}},
        "pieces_per_class": {"Cu": 1, "CuAl": 1}}, [
        _Record(0, "push", "pushed"),
        {**_Record(1, "grasp", "sorted_correctly", confidence=0.9, near=0, width=0.004),
         "checked_bin": "Cu", "offset_across_pads_at_lift": {"scrap_000": 0.003}},
        {**_Record(2, "grasp", "sorted_correctly", confidence=0.7, near=2, target="CuAl",
                   width=0.025, class_score=0.97), "checked_bin": "CuAl",
         "offset_across_pads_at_lift": {"scrap_000": 0.004, "scrap_001": 0.012}},
    ])
    _WriteEpisode(out / "episodes" / "seed_000001", {
        **base, "pieces_total": 2, "pieces_sorted_correctly": 1, "pieces_in_wrong_bin": 1,
        "actions": 3, "grasps": 3, "bin_contents": {"Cu": {"Cu": 1, "CuAl": 1}},
        "pieces_per_class": {"Cu": 1, "CuAl": 1},
        "gripper_clears": [
            {"after_action": 0, "start_time": 1.0, "end_time": 1.5, "target_bin": "Cu",
             "pieces": ["scrap_001"], "pieces_into_bins": {}, "still_held": ["scrap_001"]},
            {"after_action": 1, "start_time": 2.0, "end_time": 2.5, "target_bin": "Cu",
             "pieces": ["scrap_001"], "pieces_into_bins": {"scrap_001": "Cu"},
             "still_held": []}]}, [
        {**_Record(0, "grasp", "missed", "missed", confidence=0.3, force=0.0, near=3,
                   width=0.0), "snapshot": "snapshots/action_000.png"},
        {**_Record(1, "grasp", "wrong_bin", "wrong_bin", confidence=0.9, near=0,
                   width=0.0045, class_score=0.62), "checked_bin": "CuAl",
         "offset_across_pads_at_lift": {"scrap_001": 0.017}},
        _Record(2, "grasp", "sorted_correctly", confidence=0.9, near=1, width=0.006),
    ])
    snapshots = out / "episodes" / "seed_000001" / "snapshots"
    snapshots.mkdir()
    cv2.imwrite(str(snapshots / "action_000.png"), np.zeros((4, 4, 3), np.uint8))
    (out / "episodes" / "seed_000002").mkdir()
    (out / "episodes" / "seed_000002" / "error.json").write_text(
        json.dumps({"seed": 2, "error": "RuntimeError: boom", "traceback": ""}))
    return out


def test_analysis_of_a_fixed_campaign_gives_hand_checked_numbers(fixed_campaign):
    a = Analyze(fixed_campaign)
    assert (a["episodes_planned"], a["episodes_done"]) == (3, 2)
    assert a["episodes_failed"] == [{"seed": 2, "error": "RuntimeError: boom"}]
    assert (a["pieces"], a["actions"], a["pushes"], a["grasp_grasps"]) == (4, 6, 1, 5)
    assert a["actions_per_piece"] == pytest.approx(6 / 4)
    assert a["grasp_success_rate"] == pytest.approx(3 / 5)
    assert a["failure_causes"]["missed"] == 1 and a["failure_causes"]["wrong_bin"] == 1
    assert a["failure_cause_rates_per_action"]["missed"] == pytest.approx(1 / 6)
    # Bin Cu holds Cu, Cu and one CuAl; bin CuAl one CuAl.
    assert a["purity_per_bin"] == {"Cu": pytest.approx(2 / 3), "CuAl": 1.0}
    assert a["recovery_per_class"] == {"Cu": 1.0, "CuAl": 0.5}
    assert a["grasps_by_target_class"]["Cu"]["success_rate"] == pytest.approx(2 / 4)
    assert a["grasps_by_clutter"]["0-0"] == {"grasps": 2, "successes": 1, "success_rate": 0.5}
    assert a["grasps_by_clutter"][">=4"]["grasps"] == 0
    high = a["confidence_calibration"][-1]
    assert (high["grasps"], high["successes"]) == (3, 2)  # Confidences 0.9, 0.9, 0.9.
    # Sorted at 0.9, 0.7, 0.9 against not at 0.3, 0.9: of the six pairs, three ranked right,
    # two ties (0.9 against 0.9) and one wrong (0.7 below 0.9).
    assert a["confidence_auc"] == pytest.approx(4 / 6)
    assert a["ranking_auc"]["confidence"] == a["confidence_auc"]
    # Class scores on two grasps only: 0.97 sorted above 0.62 in the wrong bin. No record
    # has an opening.
    assert a["ranking_auc"]["class_score"] == 1.0
    assert a["ranking_auc"]["narrow_opening"] is None
    assert a["actions_per_episode"] == {"0": 3, "1": 3}
    # Two clears of one piece (seed 0's summary has none): the second put it in its bin.
    assert a["gripper_clears"] == {"clears": 2, "pieces": 2, "pieces_into_bins": 1,
                                   "still_held": 1}
    # Three grasps checked from above the bin, one carried on to another bin (and lost).
    assert a["bin_checks"] == {"checked": 3, "redirected": 1, "redirected_sorted": 0,
                               "returned_to_tray": 0}
    assert a["grasp_failure_causes_by_target_class"]["Cu"]["missed"] == 1
    assert a["grasp_failure_causes_by_target_class"]["Cu"]["wrong_bin"] == 1
    assert a["grasp_failure_causes_by_target_class"]["CuAl"]["missed"] == 0
    assert a["grasp_failure_causes_by_clutter"]["2-3"]["missed"] == 1  # 3 pieces nearby.
    assert a["grasp_failure_causes_by_confidence"]["0.2-0.4"]["missed"] == 1
    # Pad openings at closing 4, 25, 0, 4.5 and 6 mm (the bins' edges are [low, high)).
    assert list(a["grasps_by_width_at_close"]) == ["0-0.5 mm", "0.5-6 mm", "6-12 mm",
                                                   ">=20 mm"]
    assert a["grasps_by_width_at_close"]["0.5-6 mm"] == {"grasps": 2, "successes": 1,
                                                         "success_rate": 0.5}
    assert a["grasps_by_width_at_close"]["6-12 mm"]["successes"] == 1
    assert a["grasp_failure_causes_by_width_at_close"]["0-0.5 mm"]["missed"] == 1
    assert a["grasp_failure_causes_by_width_at_close"]["0.5-6 mm"]["wrong_bin"] == 1
    # Held pieces off the pads' line at the lift's top: 3 mm; 4 and 12 mm (the farther
    # counts); 17 mm (the wrong bin); the miss and the last grasp recorded none.
    assert list(a["grasps_by_offset_across_pads_at_lift"]) == ["0-5 mm", "10-15 mm",
                                                              "15-20 mm", "?"]
    assert a["grasps_by_offset_across_pads_at_lift"]["10-15 mm"]["successes"] == 1
    assert a["grasps_by_offset_across_pads_at_lift"]["15-20 mm"]["successes"] == 0
    assert a["grasps_by_offset_across_pads_at_lift"]["?"]["grasps"] == 2
    assert a["grasp_failure_causes_by_offset_across_pads_at_lift"]["15-20 mm"][
        "wrong_bin"] == 1
    # Class scores 0.97 (sorted) and 0.62 (the wrong bin); the other three recorded none.
    assert list(a["grasps_by_class_score"]) == ["0.6-0.8", "0.95-1", "?"]
    assert a["grasps_by_class_score"]["0.95-1"] == {"grasps": 1, "successes": 1,
                                                    "success_rate": 1.0}
    assert a["grasps_by_class_score"]["?"]["grasps"] == 3
    assert a["grasp_failure_causes_by_class_score"]["0.6-0.8"]["wrong_bin"] == 1


def _WriteFourPieceEpisode(folder, records, sorted_correctly):
    """An episode of four pieces, a and b Cu, c and d CuAl, all grasps, one in a wrong bin."""
    (folder / "summary.json").write_text(json.dumps({
        "actions": len(records), "grasps": len(records), "pushes": 0, "pieces_total": 4,
        "pieces_sorted_correctly": sorted_correctly, "pieces_in_wrong_bin": 1,
        "pieces_left": 0, "end_reason": "workspace_empty", "sim_time_s": 10.0,
        "real_time_factor": 1.0,
        "piece_classes": {"a": "Cu", "b": "Cu", "c": "CuAl", "d": "CuAl"}}))
    (folder / "episode.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))


def test_analysis_counts_what_the_returns_and_the_multi_picks_held(fixed_campaign):
    # The fixed campaign's records predate pieces_lifted: its five grasps are unread.
    assert Analyze(fixed_campaign)["lifted"]["grasps_unread"] == 5
    # An episode of four pieces, a and b Cu, c and d CuAl, aiming every grasp at Cu.
    folder = fixed_campaign / "episodes" / "seed_000002"
    (folder / "error.json").unlink()

    def Grasp(index, outcome, lifted, checked, into=None, gap=None):
        record = {**_Record(index, "grasp", outcome), "pieces_lifted": lifted,
                  "checked_bin": checked, "pieces_into_bins": into or {}}
        if gap is not None:
            record["parameters"]["other_class_gap"] = gap
        return record

    records = [
        Grasp(0, "returned_to_tray", ["a", "c"], "tray"),  # Two classes: a wrong piece saved.
        Grasp(1, "returned_to_tray", ["c"], "tray"),  # CuAl alone, aimed at Cu: saved too.
        Grasp(2, "returned_to_tray", ["a"], "tray"),  # The target's class only: for nothing.
        Grasp(3, "returned_to_tray", [], "tray"),  # Nothing held: for nothing.
        Grasp(4, "multi_pick", ["a", "b"], "Cu", {"a": "Cu", "b": "Cu"}, gap=0.012),
        Grasp(5, "multi_pick", ["b", "d"], "Cu", {"b": "Cu", "d": "Cu"}, gap=0.0),
        Grasp(6, "sorted_correctly", ["b"], "Cu", {"b": "Cu"}, gap=0.0008),
    ]
    _WriteFourPieceEpisode(folder, records, sorted_correctly=2)
    assert Analyze(fixed_campaign)["lifted"] == {
        "returned_to_tray": {"mixed": 1, "other_class": 1, "target_class_only": 1,
                             "nothing": 1},
        "multi_picks_into_bins": {"one_class": 1, "mixed": 1},
        "grasps_unread": 5}
    # The gaps the policy saw to the other class: the touching ones (0 and a diagonal 0.8
    # mm) lifted the one mixed pair; the unseen ones ("?") hold the fixed campaign's five and
    # this episode's first four, the first of them mixed.
    analysis = Analyze(fixed_campaign)
    gaps = analysis["grasps_by_other_class_gap"]
    assert list(gaps) == ["0-1 mm", "10-20 mm", "?"]
    assert gaps["0-1 mm"] == {"grasps": 2, "successes": 1, "success_rate": 0.5,
                              "mixed_lifts": 1}
    assert gaps["10-20 mm"]["mixed_lifts"] == 0 and gaps["?"]["grasps"] == 9
    assert gaps["?"]["mixed_lifts"] == 1
    causes = analysis["grasp_failure_causes_by_other_class_gap"]
    assert list(causes) == ["0-1 mm", "10-20 mm", "?"] and causes["?"]["missed"] == 1


def test_analysis_counts_the_detectors_calls_on_pieces_grasped_one_at_a_time(fixed_campaign):
    # An episode of four pieces, a and b Cu, c and d CuAl.
    folder = fixed_campaign / "episodes" / "seed_000002"
    (folder / "error.json").unlink()

    def Grasp(index, outcome, lifted, target, class_score=None):
        return {**_Record(index, "grasp", outcome, target=target, class_score=class_score),
                "pieces_lifted": lifted, "pieces_into_bins": {}}

    records = [
        Grasp(0, "sorted_correctly", ["a"], "Cu", 0.99),  # Called right.
        Grasp(1, "wrong_bin", ["c"], "Cu", 0.97),  # CuAl called Cu, sure of it.
        Grasp(2, "dropped_in_transit", ["b"], "CuAl", 0.7),  # Cu called CuAl, dropped.
        Grasp(3, "returned_to_tray", ["d"], "CuAl"),  # Called right, sent back.
        Grasp(4, "stuck_to_gripper", ["c"], "Cu"),  # It may have ridden along: left out.
        Grasp(5, "multi_pick", ["a", "b"], "Cu"),  # Two pieces: left out.
    ]
    _WriteFourPieceEpisode(folder, records, sorted_correctly=1)
    calls = Analyze(fixed_campaign)["single_piece_calls"]
    assert (calls["grasps"], calls["called_other_class"]) == (4, 2)
    assert calls["rate"] == 0.5
    assert calls["per_class"] == {"Cu": {"grasps": 2, "called_other_class": 1, "rate": 0.5},
                                  "CuAl": {"grasps": 2, "called_other_class": 1, "rate": 0.5}}
    assert calls["called_other_class_by_class_score"] == {"0.6-0.8": 1, "0.95-1": 1}
    # The fixed campaign's records predate pieces_lifted: its four grasps that may have
    # taken a piece (the miss may not) are unread.
    assert calls["grasps_unread"] == 4


def test_report_links_resolve_to_files(fixed_campaign, tmp_path):
    analysis = Analyze(fixed_campaign)
    out = tmp_path / "report"
    index = WriteReport([analysis, analysis], ["a", "b"], [fixed_campaign, fixed_campaign], out)
    page = index.read_text()
    links = re.findall(r"(?:href|src)='([^']+)'", page)
    assert any(link.endswith("error.json") for link in links)
    assert any(link.endswith("snapshots/action_000.png") for link in links)
    assert sum(link in PLOTS.values() for link in links) == 4
    for link in links:
        assert (out / link).exists(), link
    assert "RuntimeError: boom" in page
    assert "grasp failures by target class" in page


def test_campaign_and_analyze_refuse_bad_requests(tmp_path, capsys, fixed_campaign):
    assert main(["campaign", "--seeds", "5:2", "--out", str(tmp_path / "x")]) == 2
    assert "--seeds must be A:B" in capsys.readouterr().err
    assert main(["campaign", "--episodes", "9", "--seeds", "0:3", "--out",
                 str(tmp_path / "x")]) == 2
    assert "does not fit" in capsys.readouterr().err
    assert main(["campaign", "--scenario", "small", "--episodes", "3", "--policy", "other",
                 "--out", str(fixed_campaign)]) == 2
    assert "campaign with other arguments" in capsys.readouterr().err
    assert main(["analyze", str(tmp_path)]) == 2
    assert "not a campaign folder" in capsys.readouterr().err


def test_ray_campaign_on_local_ray(tmp_path):
    pytest.importorskip("ray")
    results = RunCampaign(scenario="small", seeds=[0, 1], policy=None, workers=None,
                          out=tmp_path / "ray", overrides=TINY, record_replay=False,
                          ray_address="local", progress=False)
    assert [r.status for r in results] == ["done", "done"]


def test_ranking_auc_ranks_grasps_by_a_record_value_and_leaves_out_those_without_it():
    def Grasp(outcome, opening):
        parameters = {"target_bin": "Cu"} if opening is None else {"target_bin": "Cu",
                                                                     "opening": opening}
        return {"outcome": outcome, "parameters": parameters, "confidence": 0.9}

    grasps = [Grasp("sorted_correctly", 0.04), Grasp("collision", 0.08),
              Grasp("sorted_correctly", 0.06), Grasp("sorted_correctly", 0.08),
              Grasp("missed", None)]
    # Narrower first: 40 and 60 mm beat the failed 80 mm, the sorted 80 mm ties it; the
    # grasp without an opening is not counted.
    assert RankingAuc(grasps, GRASP_RANKINGS["narrow_opening"]) == pytest.approx(5 / 6)
    assert RankingAuc(grasps, GRASP_RANKINGS["confidence"]) == pytest.approx(0.5)  # All 0.9.
    assert RankingAuc(grasps[:1], GRASP_RANKINGS["narrow_opening"]) is None
