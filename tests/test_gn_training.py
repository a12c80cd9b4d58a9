"""Grasp Network training: the floating-gripper grasp trials, a short run, resume and refusals."""

import json

import numpy as np
import pytest
import torch

from diagrams.grasp_trials import GraspTrialRunner
from planning.actions import Outcome
from planning.gn.checkpoint import CheckpointError, LoadCheckpoint, ReadCheckpoint
from planning.gn.config import CONFIGS
from planning.gn.heightmap import HeightmapFromObservation
from planning.gn.network import GraspNetwork
from planning.gn.train import (
    Epsilon,
    GraspTrainingConfig,
    TrainGraspNetwork,
    TrainingConfigFromYaml,
)
from planning.judge import HeldPieces
from scrapsort.cli import main
from scrapsort.errors import UserInputError
from scrapsort.scenario import LoadScenario

CLASSES = ("Cu", "CuAl")
# One piece lying flat in the middle of the tray, its longest axis along world x.
ONE_PIECE = "{num_pieces: 1, random_seed: 2, pile: {kind: placed, placements: [[0.45, 0, 0]]}}"
# A schedule that learns the one-piece scene in 16 grasps (in 12, its 4 successes left the
# best grasp 1 cm off the piece in one of two runs whose scenes differed by a carry's timing).
GRASPS = 16
KILLED_AFTER = 5
SHORT = GraspTrainingConfig(epsilon_start=0.6, epsilon_decay_grasps=8.0, learning_rate=2e-3,
                            updates_per_grasp=6, checkpoint_every=KILLED_AFTER)


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("scrap")


@pytest.fixture(scope="module")
def one_piece_runner(cache):
    scenario = LoadScenario(name_or_file="small", overrides=ONE_PIECE)
    return GraspTrialRunner(scenario, seed=0, cache_dir=cache)


def _Train(out, cache, progress=lambda message: None):
    return TrainGraspNetwork(scenario_name="small", overrides=ONE_PIECE, config_name="tiny",
                             out=out, grasps=GRASPS, seed=0, threads=1, training=SHORT,
                             cache_dir=cache, progress=progress)


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory, cache):
    out = tmp_path_factory.mktemp("run")
    lines = []
    status = _Train(out, cache, lines.append)
    return out, status, lines


def test_floating_gripper_lifts_a_flat_piece_and_misses_an_empty_spot(one_piece_runner):
    runner = one_piece_runner
    (piece,) = runner.pieces_in_tray
    observation = runner.Observe()
    assert len(observation.detections) == 1
    # Across the piece's width, in the middle: the pads close on it and it is lifted.
    result = runner.Grasp(0.45, 0.0, np.pi / 2)
    assert result.grasped == (piece,)
    assert result.outcome == Outcome.SORTED_CORRECTLY and result.reward == 1.0
    assert result.width_after_lift > 0.003  # Closed on the piece, not on each other.
    assert result.pieces_left == 0 and result.scene_ended  # The scene is drawn again.
    assert runner.pieces_in_tray == [piece]
    # An empty spot of the tray: the pads close on nothing; the piece stays where it was.
    before = runner.PiecePositions([piece])
    result = runner.Grasp(0.55, 0.12, 0.0)
    assert result.grasped == () and result.reward == 0.0 and result.outcome == Outcome.MISSED
    assert result.width_after_lift < 1e-4
    np.testing.assert_allclose(runner.PiecePositions([piece]), before, atol=2e-3)


def test_two_pieces_of_mixed_classes_lifted_at_once_earn_minus_one(cache):
    # A Cu and a CuAl piece side by side, 32 mm apart; the pads close across both. (Both are
    # lifted with the pieces 30-34 mm apart; at some closer spacings the pads squeeze one out.)
    scenario = LoadScenario(name_or_file="small", overrides=(
        "{num_pieces: 2, random_seed: 3, pile: {kind: placed, "
        "placements: [[0.45, -0.016, 0], [0.45, 0.016, 0]]}}"))
    runner = GraspTrialRunner(scenario, seed=0, cache_dir=cache)
    assert sorted(runner.piece_classes.values()) == ["Cu", "CuAl"]
    result = runner.Grasp(0.45, 0.0, np.pi / 2)
    assert sorted(result.grasped_classes) == ["Cu", "CuAl"]
    assert result.outcome == Outcome.MULTI_PICK and result.reward == -1.0


def test_held_pieces_are_lifted_and_connected_to_a_finger():
    # Fingers 1, 2; pieces 10 (between the pads), 11 (on 10), 12 (lifted, touching nothing:
    # falling), 13 (touching a finger on the floor).
    names = {10: "a", 11: "b", 12: "c", 13: "d"}
    lifted = {"a": True, "b": True, "c": True, "d": False}
    contacts = {frozenset((1, 10)), frozenset((2, 10)), frozenset((10, 11)),
                frozenset((2, 13))}
    assert HeldPieces(lifted=lifted, contacts=contacts, finger_bodies={1, 2},
                      body_names=names) == ["a", "b"]


def test_short_training_beats_the_untrained_network(trained_run, one_piece_runner):
    out, status, lines = trained_run
    assert status["status"] == "done" and status["grasps_done"] == GRASPS
    assert len(lines) == GRASPS and lines[0].startswith(f"grasp 1/{GRASPS}: ")
    rows = (out / "curve.csv").read_text().splitlines()
    assert len(rows) == GRASPS + 1 and (out / "curve.png").stat().st_size > 0
    assert (out / "best.pt").is_file()

    torch.manual_seed(0)  # The run's initial weights.
    untrained = GraspNetwork(CONFIGS["tiny"], CLASSES).eval()
    trained, _ = LoadCheckpoint(out / "last.pt", CLASSES, "tiny")
    outcomes = {}
    for name, network in (("untrained", untrained), ("trained", trained)):
        one_piece_runner.NextScene()  # The piece where training saw it, untouched.
        heightmap = HeightmapFromObservation(
            one_piece_runner.Observe(), CLASSES, network.config.heightmap_size,
            network.config.pixel_size)
        on_piece = heightmap.class_masks.any(axis=0)
        prediction = network.Predict(heightmap)
        gap = prediction.scores[:, on_piece].mean() - prediction.scores[:, ~on_piece].mean()
        result = one_piece_runner.Grasp(prediction.x, prediction.y, prediction.theta)
        outcomes[name] = (result.reward, gap)
    # The untrained network's best grasp misses, the trained one's lifts the piece, and it
    # has learnt to score the piece's cells above the empty floor.
    assert outcomes["untrained"][0] == 0.0 and outcomes["trained"][0] == 1.0
    assert abs(outcomes["untrained"][1]) < 0.1 < 0.3 < outcomes["trained"][1]


def test_a_killed_run_resumes_to_the_same_weights(trained_run, cache, tmp_path):
    reference, _, _ = trained_run

    class KilledError(Exception):
        pass

    def KillAfter(message: str) -> None:
        if message.startswith(f"grasp {KILLED_AFTER}/"):
            raise KilledError

    with pytest.raises(KilledError):
        _Train(tmp_path, cache, KillAfter)
    assert json.loads((tmp_path / "training.json").read_text())["grasps_done"] == KILLED_AFTER
    lines = []
    _Train(tmp_path, cache, lines.append)
    assert lines[0] == f"resuming {tmp_path} after grasp {KILLED_AFTER}"
    expected = ReadCheckpoint(reference / "last.pt")
    resumed = ReadCheckpoint(tmp_path / "last.pt")
    for key, value in expected["state_dict"].items():
        torch.testing.assert_close(resumed["state_dict"][key], value, rtol=0, atol=0)
    def Outcomes(curve):  # Everything but wall times.
        return [{key: value for key, value in row.items() if "wall" not in key} for row in curve]

    assert Outcomes(resumed["curve"]) == Outcomes(expected["curve"])


def test_a_folder_of_other_arguments_or_a_corrupt_checkpoint_is_refused(trained_run, cache,
                                                                        tmp_path, capsys):
    reference, _, _ = trained_run
    # Another --grasps for the same folder: one line, exit code 2, nothing simulated.
    code = main(["train-gn", "--scenario", "small", "--set", ONE_PIECE, "--config", "tiny",
                 "--out", str(reference), "--grasps", str(GRASPS + 1)])
    error = capsys.readouterr().err.strip()
    assert code == 2 and "other arguments" in error and len(error.splitlines()) == 1
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(UserInputError, match="not empty"):
        _Train(tmp_path, cache)
    corrupt = tmp_path / "corrupt"
    corrupt.mkdir()
    (corrupt / "training.json").write_text((reference / "training.json").read_text())
    (corrupt / "last.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="corrupt"):
        _Train(corrupt, cache)


def test_training_overrides_set_nested_fields_and_refuse_bad_ones(tmp_path, capsys):
    config = TrainingConfigFromYaml("{epsilon_end: 0.1, trials: {pieces_per_scene: [4, 16], "
                                    "pile_probability: 0.9}}")
    assert config.epsilon_end == 0.1 and config.trials.pieces_per_scene == (4, 16)
    assert config.trials.pile_probability == 0.9
    assert config.epsilon_start == GraspTrainingConfig().epsilon_start
    assert TrainingConfigFromYaml(None) == GraspTrainingConfig()
    for bad, message in [("{bogus: 1}", "unknown field 'bogus'"),
                         ("{trials: {pieces_per_scene: [4]}}", "list of 2 values"),
                         ("{epsilon_end: high}", "must be a number"),
                         ("{trials: {pieces_per_scene: [5, 2]}}", "low <= high"),
                         ("{epsilon_end: [", "malformed YAML")]:
        with pytest.raises(UserInputError, match=message):
            TrainingConfigFromYaml(bad)
    # On the command line: one line, exit code 2, no folder made.
    out = tmp_path / "run"
    code = main(["train-gn", "--scenario", "small", "--config", "tiny", "--out", str(out),
                 "--grasps", "1", "--training", "{trials: {pile_probability: 2}}"])
    error = capsys.readouterr().err.strip()
    assert code == 2 and "pile_probability" in error and len(error.splitlines()) == 1
    assert not out.exists()


def test_exploration_decays_from_start_to_end():
    config = GraspTrainingConfig()
    assert Epsilon(config, 0) == pytest.approx(config.epsilon_start)
    assert Epsilon(config, 100) < Epsilon(config, 10) < Epsilon(config, 0)
    assert Epsilon(config, 10**6) == pytest.approx(config.epsilon_end)


def test_a_grasp_whose_simulation_blows_up_is_recorded_and_the_scene_replaced(cache,
                                                                             monkeypatch):
    runner = GraspTrialRunner(LoadScenario(name_or_file="small", overrides=ONE_PIECE), seed=0,
                              cache_dir=cache)
    runner.Observe()
    simulator_type = type(runner._scene.simulator)

    def BlowUp(self, time):
        raise RuntimeError("SceneGraph encountered a non-finite value (e.g., NaN or infinity) "
                           "on a pose input port.")

    with monkeypatch.context() as patch:
        patch.setattr(simulator_type, "AdvanceTo", BlowUp, raising=True)
        with pytest.raises(RuntimeError, match="blew up while settling"):
            runner.Grasp(0.45, 0.0, np.pi / 2)  # Every new scene blows up too.
    runner = GraspTrialRunner(LoadScenario(name_or_file="small", overrides=ONE_PIECE), seed=0,
                              cache_dir=cache)
    runner.Observe()
    scene_before = runner.scene_index
    calls = []
    original = simulator_type.AdvanceTo

    def BlowUpOnce(self, time):
        calls.append(time)
        if len(calls) == 1:
            raise RuntimeError("non-finite value on a pose input port")
        return original(self, time)

    with monkeypatch.context() as patch:
        patch.setattr(simulator_type, "AdvanceTo", BlowUpOnce, raising=True)
        result = runner.Grasp(0.45, 0.0, np.pi / 2)
    assert result.simulation_failed and result.reward == 0.0 and result.scene_ended
    assert runner.simulation_failures == 1 and runner.scene_index == scene_before + 1
    assert runner.pieces_in_tray  # The next scene is ready.
