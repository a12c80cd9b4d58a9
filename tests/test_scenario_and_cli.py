"""Scenario loading and the command line's answers to bad input (one line, exit code 2)."""

import subprocess
import sys

import pytest

from scrapsort.cli import main
from scrapsort.errors import UserInputError
from scrapsort.scenario import LoadScenario, Scenario


def test_named_scenarios_load_and_overrides_apply():
    default = LoadScenario(name_or_file="default")
    assert default.num_pieces == 20
    assert {b.piece_class for b in default.bins} == {"Cu", "CuAl"}
    assert default.episode.policy == "gn"  # The learned push-grasp policy runs by default,
    assert default.perception.detector == "maskrcnn"  # on what the camera sees.
    small = LoadScenario(name_or_file="small", overrides="{num_pieces: 3, random_seed: 7}")
    assert small.num_pieces == 3
    assert small.random_seed == 7
    assert small.pile.kind == "scattered"
    assert small.perception.detector == "ground_truth"


def test_scenario_file_with_every_section(tmp_path):
    path = tmp_path / "custom.yaml"
    path.write_text(
        "random_seed: 5\nnum_pieces: 2\nscrap: {class_fractions: {Cu: 1.0}}\n"
        "pile: {kind: scattered}\nepisode: {max_actions: 3}\n"
    )
    scenario = LoadScenario(name_or_file=str(path))
    assert isinstance(scenario, Scenario)
    assert scenario.scrap.class_fractions == {"Cu": 1.0}
    assert scenario.episode.max_actions == 3


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("num_pieces: [3\n", "malformed YAML"),
        ("num_pices: 3\n", "num_pices"),
        ("num_pieces: many\n", "invalid scenario"),
        ("num_pieces: 100000\n", "num_pieces"),
        ("pile: {kind: tower}\n", "pile.kind"),
        ("scrap: {class_fractions: {Cu: 0.5, brass: 0.5}}\n", "brass"),
        ("episode: {push_grasp: {avoid_recent_failures: -1}}\n", "avoid_recent_failures"),
        ("episode: {push_grasp: {recent_failure_radius: -0.01}}\n", "recent_failure_radius"),
        ("episode: {push_grasp: {prefer_class_score: 1.5}}\n", "prefer_class_score"),
        ("episode: {push_grasp: {grasp_below_top: -0.01}}\n", "grasp_below_top"),
        ("episode: {push_grasp: {balanced_grip_reach: -0.01}}\n", "balanced_grip_reach"),
        ("episode: {push_grasp: {other_class_clearance: -0.01}}\n", "other_class_clearance"),
        ("motion: {shake_height: 0.3}\n", "motion.shake_height"),
        ("motion: {final_clear_attempts: -1}\n", "final_clear_attempts"),
    ],
)
def test_bad_scenarios_raise_one_clear_error(tmp_path, text, fragment):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(UserInputError) as error:
        LoadScenario(name_or_file=str(path))
    assert fragment in str(error.value)
    assert "\n" not in str(error.value)


def test_unknown_scenario_name_and_missing_file():
    with pytest.raises(UserInputError, match="unknown scenario 'nope'"):
        LoadScenario(name_or_file="nope")
    with pytest.raises(UserInputError, match="not found"):
        LoadScenario(name_or_file="/does/not/exist.yaml")


@pytest.mark.parametrize(
    "arguments, fragment",
    [
        (["--pieces", "-1"], "num_pieces"),
        (["--pieces", "5000"], "num_pieces"),
        (["--scenario", "/does/not/exist.yaml"], "not found"),
        (["--policy", "telepathy"], "unknown policy"),
        (["--set", "{episode: {max_actoins: 3}}"], "max_actoins"),
    ],
)
def test_cli_bad_input_exits_2_and_leaves_nothing(tmp_path, capsys, arguments, fragment):
    out = tmp_path / "run"
    code = main(["episode", *arguments, "--out", str(out), "--no-replay"])
    captured = capsys.readouterr()
    assert code == 2
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert len(lines) == 1, captured.err
    assert fragment in lines[0]
    assert not out.exists()


def test_console_script_malformed_yaml_exit_code(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("num_pieces: {3\n")
    result = subprocess.run(
        [sys.executable, "-m", "scrapsort.cli", "episode", "--scenario", str(path),
         "--out", str(tmp_path / "run")],
        capture_output=True, text=True, check=False,
    )
    assert result.returncode == 2
    assert "malformed YAML" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()


def test_console_script_is_installed_and_documents_its_flags():
    result = subprocess.run(["scrapsort", "episode", "--help"], capture_output=True, text=True,
                            check=False)
    assert result.returncode == 0
    for flag in ("--scenario", "--seed", "--pieces", "--policy", "--out"):
        assert flag in result.stdout
