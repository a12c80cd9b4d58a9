"""``scrapsort trace``: an action re-run through the episode loop and logged at every step."""

import csv
import json

import pytest
import yaml
from test_failure_causes import SCENES, _Merged

from scrapsort.campaign import CAMPAIGN_FORMAT
from scrapsort.cli import main
from scrapsort.episode import RunEpisode
from scrapsort.scenario import LoadScenario
from scrapsort.trace import RecordsAgree

# The scripted scene whose piece slips out of the pads in the lift, two actions long: the
# same grasp twice (the second closes on the piece wherever the first left it).
SLIP = _Merged(SCENES["slipped_in_lift"])
SLIP["episode"] = {**SLIP["episode"], "max_actions": 2,
                   "script": SLIP["episode"]["script"] * 2}


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """A campaign folder of one episode of SLIP (seed 0), run the way a campaign runs it."""
    folder = tmp_path_factory.mktemp("campaign")
    overrides = yaml.safe_dump(SLIP)
    (folder / "campaign.json").write_text(json.dumps(
        {"format": CAMPAIGN_FORMAT, "scenario": "small", "overrides": overrides, "seeds": [0],
         "policy": "scripted", "record_replay": False}))
    scenario = LoadScenario(name_or_file="small", overrides=yaml.safe_dump(
        {**SLIP, "random_seed": 0}))
    RunEpisode(scenario, folder / "episodes" / "seed_000000", record_replay=False,
               show_progress=False)
    return folder


def test_a_trace_repeats_the_campaigns_action_and_logs_the_piece_leaving_the_pads(
        campaign, tmp_path, capsys):
    out = tmp_path / "trace"
    assert main(["trace", "--campaign", str(campaign), "--seed", "0", "--action", "0",
                 "--out", str(out)]) == 0
    assert "slipped_in_lift" in capsys.readouterr().out
    result = json.loads((out / "trace.json").read_text())
    assert result["campaign_record_equal"] is True
    assert result["record"]["failure_cause"] == "slipped_in_lift"
    # Stopped after the traced action: the second was never run.
    summary = json.loads((out / "summary.json").read_text())
    assert summary["end_reason"] == "stopped_after_action" and summary["actions"] == 1
    with (out / "trace.csv").open() as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == result["rows"] > 20
    assert {row["piece"] for row in rows} == {"scrap_000"}
    pressed = [row for row in rows if "close" in row["phase"]
               and float(row["finger_force"]) > 1.0]
    assert pressed  # The pads pressed on it while they closed,
    lifted = [row for row in rows if "lift" in row["phase"]]
    assert lifted and float(lifted[-1]["finger_force"]) < 1.0  # and it left them in the lift,
    # staying on the floor while the tcp rose: farther down the approach axis from it.
    assert float(lifted[-1]["z_mm"]) > float(pressed[-1]["z_mm"]) + 20.0


def test_trace_refuses_impossible_requests(campaign, tmp_path, capsys):
    out = str(tmp_path / "trace")
    for arguments in (["--campaign", str(campaign), "--action", "0"],  # No seed.
                      ["--campaign", str(campaign), "--seed", "5", "--action", "0"],
                      ["--campaign", str(tmp_path), "--seed", "0", "--action", "0"],
                      ["--campaign", str(campaign), "--seed", "0", "--action", "0",
                       "--set", "{num_pieces: 3}"],
                      ["--scenario", "small", "--action", "12"],  # Past max_actions.
                      ["--scenario", "small", "--action", "-1"]):
        assert main(["trace", *arguments, "--out", out]) == 2
        error = capsys.readouterr().err
        assert error.count("\n") == 1 and error.startswith("scrapsort: error: "), error
    assert not (tmp_path / "trace").exists()  # Nothing was run.


def test_a_record_agrees_with_an_older_campaigns_on_the_fields_both_have():
    old = {"index": 2, "outcome": "sorted_correctly", "snapshot": "snapshots/action_002.png",
           "parameters": {"x": 0.5, "target_bin": "Cu"}}
    new = {**old, "snapshot": "elsewhere.png", "pieces_pinched_at_close": ["scrap_001"],
           "parameters": {**old["parameters"], "other_class_gap": 0.004}}
    assert RecordsAgree(old, new)  # New fields, and new parameters, are not compared.
    assert not RecordsAgree(old, {**new, "outcome": "missed"})
    assert not RecordsAgree(old, {**new, "parameters": {"x": 0.5, "target_bin": "CuAl"}})
    assert not RecordsAgree(old, {**new, "parameters": {"x": 0.5}})  # One went missing.
