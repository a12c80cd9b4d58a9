"""Short sort episodes end to end: pieces end in their bins, the run folder is complete, and the
same seed gives the same episode."""

import base64
import json
import re

import cv2
import pytest
from steps import BOOKKEEPING_PLANT

from scrapsort.episode import RunEpisode
from scrapsort.scenario import LoadScenario


@pytest.fixture(scope="module")
def short_episode(tmp_path_factory):
    """A 3-piece oracle episode with its replay recorded."""
    out = tmp_path_factory.mktemp("episode")
    scenario = LoadScenario(name_or_file="small", overrides="{num_pieces: 3, random_seed: 1}")
    summary = RunEpisode(scenario, out, record_replay=True, show_progress=False,
                         cache_dir=tmp_path_factory.mktemp("cache"))
    return out, summary


def test_short_episode_sorts_every_piece_into_its_bin(short_episode):
    _, summary = short_episode
    assert summary.pieces_total == 3
    assert summary.pieces_sorted_correctly == 3
    assert summary.pieces_in_wrong_bin == 0
    assert summary.pieces_left == 0
    assert summary.end_reason == "workspace_empty"


def test_run_folder_holds_journal_summary_and_replay(short_episode):
    out, summary = short_episode
    records = [json.loads(line) for line in (out / "episode.jsonl").read_text().splitlines()]
    assert len(records) == summary.actions
    for record in records:
        for key in ("start_time", "action_type", "parameters", "confidence", "outcome",
                    "failure_cause", "peak_finger_contact_force", "pieces_moved"):
            assert key in record
    sorted_records = [r for r in records if r["outcome"] == "sorted_correctly"]
    assert len(sorted_records) == 3
    assert all(r["peak_finger_contact_force"] > 0 for r in sorted_records)
    for record in sorted_records:  # Pinched when the pads closed, held at the lift's top,
        assert record["pieces_pinched_at_close"] == record["pieces_lifted"]
        # within a piece's half length of the line through the pads' centres.
        assert set(record["offset_across_pads_at_lift"]) == set(record["pieces_lifted"])
        assert all(0.0 <= d < 0.03 for d in record["offset_across_pads_at_lift"].values())
        assert set(record["depth_down_pads_at_lift"]) == set(record["pieces_lifted"])
    saved = json.loads((out / "summary.json").read_text())
    for key in ("actions", "grasps", "pushes", "pieces_total", "pieces_sorted_correctly",
                "pieces_in_wrong_bin", "pieces_left", "sim_time_s", "wall_time_s",
                "real_time_factor"):
        assert key in saved
    html = (out / "replay.html").read_text()
    assert "<html" in html.lower()
    # The recording's animation is embedded in the page (meshcat's "animation" command).
    assert "animation" in html
    assert len(html) > 100_000


def _ReplayCommands(html: str) -> list[bytes]:
    """The msgpack commands that meshcat's StaticHtml embeds as base64 data URLs."""
    return [base64.b64decode(blob) for blob in re.findall(r"base64,([A-Za-z0-9+/=]+)\"", html)]


def test_each_action_has_a_snapshot_and_a_replay_marker(short_episode):
    out, summary = short_episode
    records = [json.loads(line) for line in (out / "episode.jsonl").read_text().splitlines()]
    commands = _ReplayCommands((out / "replay.html").read_text())
    (animation,) = [c for c in commands if b"set_animation" in c]
    for record in records:
        snapshot = out / record["snapshot"]
        image = cv2.imread(str(snapshot))
        assert image is not None and image.shape == (480, 640, 3)
        marker = f"/actions/action_{record['index']:03d}".encode()
        assert any(marker in c and b"set_object" in c for c in commands)
        assert marker in animation  # Shown while the action runs, hidden otherwise.
    # The pads' contact forces are drawn as arrows, animated with the recording.
    assert b"contact_forces" in animation


def test_same_seed_same_episode(tmp_path):
    # Determinism is the code's, so at the bookkeeping step (tests/steps.py).
    scenario = LoadScenario(name_or_file="small",
                            overrides=f"{{num_pieces: 2, random_seed: 3, {BOOKKEEPING_PLANT}}}")
    summaries = []
    journals = []
    for attempt in range(2):
        out = tmp_path / f"run{attempt}"
        summary = RunEpisode(scenario, out, record_replay=False, show_progress=False,
                             cache_dir=tmp_path / "cache")
        summaries.append({k: v for k, v in summary.__dict__.items()
                          if k not in ("wall_time_s", "real_time_factor")})
        journals.append((out / "episode.jsonl").read_text())
    assert summaries[0] == summaries[1]
    assert journals[0] == journals[1]
