"""``scrapsort train-gn``: self-supervised Grasp Network training on simulated grasps.

The network learns as a contextual bandit on grasps, VPG/DQN-style with gamma = 0: it is a
grasping-only policy here, and each grasp's reward is immediate, so the target of the executed
(rotation, cell) is the reward alone, with no bootstrapped future value. Every grasp runs on
the floating-gripper station (diagrams/grasp_trials.py) and is judged from the plant state.

- Action: with probability epsilon, exploration: a random rotation and a random heightmap cell
  showing a piece (ground-truth masks, so that exploring grasps touch something); otherwise
  the greedy grasp, the network's best cell and rotation over the whole heightmap, the grasp
  Alg. 2 would make. Both keep to the grasps whose open fingers clear the tray walls
  (grasp_mask.WallClearMask), as the policy does. epsilon(t) = end + (start - end)
  exp(-t / decay) after t grasps (GraspTrainingConfig: 0.5 down to 0.05, decay 100 grasps).
- Loss: binary cross-entropy between the logit of the executed (rotation, cell) and the
  target 1 for reward +1, 0 otherwise. A mixed multi-pick (-1) maps to 0 like a miss: the
  sigmoid score is the Alg. 2 confidence r_hat, the probability that the grasp earns +1, and
  its thresholds (0.6, 0.8) are probabilities; nothing is learnt about other cells.
- Replay: every grasp enters a ring buffer (heightmap, action, reward). After each grasp the
  optimizer takes ``updates_per_grasp`` AdamW steps on minibatches of ``batch_size`` grasps:
  the newest one in the first minibatch, the rest drawn from the buffer, half of them among
  its successes while there are any (failures far outnumber successes early on).
- Class channels of the heightmap come from ground-truth detections (the label image).
- Randomness: the weights from ``torch.manual_seed(seed)``; every draw of grasp t (scene,
  exploration, replay) from generators seeded with (seed, t), so a run needs no saved RNG
  state to resume exactly.

The run folder holds ``training.json`` (arguments and status), ``last.pt`` (weights, optimizer,
replay buffer, the trial runner's snapshot and the curve after the latest grasp: a killed run
resumes exactly from it), ``best.pt`` (the weights with the best moving-window success rate,
for the policy), ``curve.csv`` (one row per grasp) and ``curve.png`` (single-grasp success rate
against grasp attempts, a moving window of ``success_window`` attempts, as the paper's
Fig. 11). A folder made with other arguments is refused.
"""

import dataclasses
import hashlib
import json
import math
import os
import pathlib
import sys
import time
from collections.abc import Callable

import numpy as np
import torch
import yaml
from pydrake.common.yaml import yaml_dump_typed
from torch.nn import functional

from diagrams.grasp_trials import (
    GraspTrialConfig,
    GraspTrialResult,
    GraspTrialRunner,
    ValidateGraspTrialConfig,
)
from perception.datasets.coco import WriteJsonAtomically
from planning.gn.checkpoint import LoadCheckpoint, ReadCheckpoint, SaveCheckpoint
from planning.gn.config import CONFIGS
from planning.gn.grasp_mask import WallClearMask
from planning.gn.heightmap import Heightmap, HeightmapFromObservation
from planning.gn.network import GraspNetwork, HeightmapToInput, RotationAngles
from planning.gn.replay import ReplayBuffer
from scrapsort.atomic_files import SaveFigureAtomically, WriteCsvAtomically
from scrapsort.errors import UserInputError
from scrapsort.run_folders import InitCheckpointDigest, OpenRunFolder
from scrapsort.scenario import LoadScenario, Scenario

TRAINING_FILE = "training.json"
CURVE_FIELDS = ("grasp", "scene", "pieces_before", "explored", "epsilon", "rotation", "row",
                "column", "x", "y", "theta", "predicted_score", "reward", "success",
                "pieces_grasped", "simulation_failed", "loss", "success_rate", "wall_seconds",
                "simulation_wall_seconds", "simulated_seconds")
# Largest gradient norm of a step.
GRADIENT_CLIP = 10.0


@dataclasses.dataclass(frozen=True)
class GraspTrainingConfig:
    """Every value of the training schedule (the network's sizes are in config.py)."""

    # Exploration: epsilon(t) = end + (start - end) * exp(-t / decay_grasps).
    epsilon_start: float = 0.5
    epsilon_end: float = 0.05
    epsilon_decay_grasps: float = 100.0
    # AdamW.
    learning_rate: float = 1e-4
    weight_decay: float = 1e-4
    # Replay: capacity (grasps), optimizer steps per grasp, grasps per step's minibatch, and
    # the share of each replayed minibatch drawn among past successes.
    replay_capacity: int = 500
    updates_per_grasp: int = 2
    batch_size: int = 4
    success_share: float = 0.5
    # Moving window of the learning curve, grasp attempts.
    success_window: int = 50
    # last.pt (weights, optimizer, replay buffer, scene) is written every this many grasps and
    # at the end; a killed run resumes from it and repeats the grasps after it exactly.
    checkpoint_every: int = 10
    # The scenes and grasps.
    trials: GraspTrialConfig = dataclasses.field(default_factory=GraspTrialConfig)


def ValidateGraspTrainingConfig(config: GraspTrainingConfig) -> None:
    """Raises UserInputError naming the first impossible value."""
    if not 0.0 <= config.epsilon_end <= config.epsilon_start <= 1.0:
        raise UserInputError("exploration needs 0 <= epsilon_end <= epsilon_start <= 1")
    if config.epsilon_decay_grasps <= 0 or config.learning_rate <= 0:
        raise UserInputError("epsilon_decay_grasps and learning_rate must be positive")
    if min(config.replay_capacity, config.updates_per_grasp, config.batch_size,
           config.success_window, config.checkpoint_every) < 1:
        raise UserInputError("replay_capacity, updates_per_grasp, batch_size and "
                             "success_window must be at least 1")
    if not 0.0 <= config.success_share <= 1.0:
        raise UserInputError("success_share must be within 0 to 1")
    ValidateGraspTrialConfig(config.trials)


def _Overridden(config, changes: dict, where: str):
    """A copy of the (frozen, nested) dataclass ``config`` with ``changes`` applied."""
    fields = {field.name: field for field in dataclasses.fields(config)}
    updates = {}
    for name, value in changes.items():
        if name not in fields:
            raise UserInputError(f"{where}: unknown field '{name}' (known: "
                                 f"{', '.join(fields)})")
        current = getattr(config, name)
        if dataclasses.is_dataclass(current):
            if not isinstance(value, dict):
                raise UserInputError(f"{where}.{name} must be a mapping of fields")
            updates[name] = _Overridden(current, value, f"{where}.{name}")
        elif isinstance(current, tuple):
            if not isinstance(value, list) or len(value) != len(current):
                raise UserInputError(f"{where}.{name} must be a list of {len(current)} values")
            updates[name] = tuple(type(old)(new) for old, new in zip(current, value,
                                                                     strict=True))
        elif isinstance(value, bool) or not isinstance(value, (int, float)):
            raise UserInputError(f"{where}.{name} must be a number, got {value!r}")
        else:
            updates[name] = type(current)(value)
    return dataclasses.replace(config, **updates)


def TrainingConfigFromYaml(text: str | None) -> GraspTrainingConfig:
    """GraspTrainingConfig() with the fields of a YAML mapping (``trials`` nested) applied.

    Raises:
        UserInputError: malformed YAML, an unknown field, a wrong type or an impossible value.
    """
    try:
        changes = yaml.safe_load(text or "{}") or {}
    except yaml.YAMLError:
        raise UserInputError(f"malformed YAML in the training overrides: {text!r}") from None
    if not isinstance(changes, dict):
        raise UserInputError(f"the training overrides must be a YAML mapping: {text!r}")
    try:
        config = _Overridden(GraspTrainingConfig(), changes, "training")
    except (TypeError, ValueError) as error:
        raise UserInputError(f"training overrides: {error}") from None
    ValidateGraspTrainingConfig(config)
    return config


def Epsilon(config: GraspTrainingConfig, grasp: int) -> float:
    """The exploration probability of grasp ``grasp`` (0-based)."""
    return config.epsilon_end + (config.epsilon_start - config.epsilon_end) * math.exp(
        -grasp / config.epsilon_decay_grasps)


def _ConfigToJson(config) -> dict:
    return json.loads(json.dumps(dataclasses.asdict(config)))


def _ScenarioFingerprint(scenario: Scenario) -> str:
    return hashlib.sha256(yaml_dump_typed(scenario).encode()).hexdigest()[:20]


@dataclasses.dataclass(frozen=True)
class ChosenGrasp:
    """A training grasp on a heightmap: where, how, and why."""

    rotation_index: int
    row: int
    column: int
    x: float
    y: float
    theta: float
    predicted_score: float  # The network's score of this grasp before the update.
    explored: bool


def ChooseGrasp(network: GraspNetwork, heightmap: Heightmap, epsilon: float,
                rng: np.random.Generator, allowed: np.ndarray | None = None) -> ChosenGrasp:
    """Epsilon-greedy: the network's best grasp, or a random rotation on a piece's cell.

    ``allowed`` ((R, S, S) bool, e.g. grasp_mask.WallClearMask) limits both to the grasps the
    station can make, as the policy does; an exploring grasp falls back to any of the pieces'
    cells when none of them is allowed at its rotation.
    """
    config = network.config
    inputs = HeightmapToInput(heightmap, config, network.classes)[None]
    network.eval()
    with torch.no_grad():
        scores = torch.sigmoid(network(inputs))[0].numpy()
    if allowed is None:
        allowed = np.ones(scores.shape, bool)
    on_pieces = heightmap.class_masks.any(axis=0)
    explored = bool(rng.random() < epsilon) and bool(on_pieces.any())
    if explored:
        rotation = int(rng.integers(config.num_rotations))
        cells = np.argwhere(on_pieces & allowed[rotation])
        if len(cells) == 0:
            cells = np.argwhere(on_pieces)
        row, column = (int(v) for v in cells[int(rng.integers(len(cells)))])
    else:
        masked = np.where(allowed, scores, -np.inf) if allowed.any() else scores
        rotation, row, column = (int(v) for v in np.unravel_index(int(np.argmax(masked)),
                                                                  scores.shape))
    x, y = heightmap.PixelsToWorld([row], [column])[0]
    return ChosenGrasp(rotation_index=rotation, row=row, column=column, x=float(x),
                       y=float(y), theta=float(RotationAngles(config)[rotation]),
                       predicted_score=float(scores[rotation, row, column]), explored=explored)


def GraspLoss(network: GraspNetwork, buffer: ReplayBuffer, indices: list[int]) -> torch.Tensor:
    """Mean binary cross-entropy of the executed grasps' logits against reward > 0."""
    losses = []
    for index in indices:
        sample = buffer.Get(index)
        inputs = HeightmapToInput(sample.heightmap, network.config, network.classes)[None]
        logit = network(inputs, [sample.rotation_index])[0, 0, sample.row, sample.column]
        target = torch.tensor(1.0 if sample.reward > 0 else 0.0)
        losses.append(functional.binary_cross_entropy_with_logits(logit, target))
    return torch.stack(losses).mean()


def ReplayIndices(buffer: ReplayBuffer, count: int, success_share: float,
                  rng: np.random.Generator) -> list[int]:
    """``count`` buffer indices: a share among past successes (while there are any)."""
    rewards = buffer.Rewards()
    successes = np.flatnonzero(rewards > 0)
    chosen = []
    for _ in range(count):
        if len(successes) and rng.random() < success_share:
            chosen.append(int(successes[int(rng.integers(len(successes)))]))
        else:
            chosen.append(int(rng.integers(len(buffer))))
    return chosen


def _MovingSuccess(rows: list[dict], window: int) -> float:
    """Success over the last ``window`` grasps whose simulation did not blow up."""
    recent = [row for row in rows if not row.get("simulation_failed")][-window:]
    return float(np.mean([row["success"] for row in recent])) if recent else 0.0


def _PlotCurve(rows: list[dict], window: int, path: pathlib.Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(figsize=(6, 4))
    grasps = [row["grasp"] for row in rows]
    axes.plot(grasps, [row["success_rate"] for row in rows],
              label=f"success over the last {window} grasps")
    axes.plot(grasps, [row["epsilon"] for row in rows], linestyle=":",
              label="exploration probability")
    axes.set_ylim(0, 1)
    axes.set_xlabel("grasp attempts")
    axes.set_ylabel("single-grasp success rate")
    axes.set_title("Grasp Network training")
    axes.grid(alpha=0.3)
    axes.legend(fontsize=8)
    figure.tight_layout()
    SaveFigureAtomically(figure, path)


def _WriteCurve(rows: list[dict], window: int, out: pathlib.Path) -> None:
    WriteCsvAtomically(out / "curve.csv", CURVE_FIELDS, rows)
    _PlotCurve(rows, window, out / "curve.png")


def _SnapshotToTensors(snapshot: dict) -> dict:
    return {**snapshot, "discrete_state": [torch.from_numpy(np.array(value, np.float64))
                                           for value in snapshot["discrete_state"]]}


def _SnapshotFromTensors(snapshot: dict) -> dict:
    return {**snapshot, "discrete_state": [value.numpy() for value in
                                           snapshot["discrete_state"]]}


def _Describe(grasp: int, grasps: int, chosen: ChosenGrasp, result: GraspTrialResult,
              rate: float, window: int, seconds: float) -> str:
    how = "explore" if chosen.explored else "greedy"
    what = (", ".join(f"{name} {piece_class}" for name, piece_class in
                      zip(result.grasped, result.grasped_classes, strict=True))
            or "nothing")
    if result.simulation_failed:
        what = "nothing known: the simulation blew up, a new scene is drawn"
    else:
        what = f"lifted {what}, reward {result.reward:+.0f}"
    return (f"grasp {grasp}/{grasps}: scene {result.scene_index} ({result.pieces_before} "
            f"pieces), {how} score {chosen.predicted_score:.2f} at ({chosen.x:.3f}, "
            f"{chosen.y:.3f}, {math.degrees(chosen.theta):.0f} deg): {what}; success "
            f"{rate:.2f} over the last {min(grasp, window)} "
            f"({seconds:.1f} s, of which {result.wall_seconds:.1f} s simulating)")


def TrainGraspNetwork(*, scenario_name: str, config_name: str, out: pathlib.Path, grasps: int,
                      seed: int = 0, threads: int | None = None, overrides: str | None = None,
                      training: GraspTrainingConfig | None = None,
                      init: pathlib.Path | None = None,
                      cache_dir: pathlib.Path | None = None,
                      progress: Callable[[str], None] | None = None) -> dict:
    """Trains (or resumes) a run; returns the final training.json contents.

    Args:
        scenario_name: A scenario name or file (LoadScenario); its bins name the classes.
        config_name: The network configuration (planning/gn/config.py).
        out: The run folder.
        grasps: Grasp attempts in all.
        seed: Seed of the weights, the scenes and every random choice.
        threads: CPU threads of torch (default: all).
        overrides: YAML overrides of the scenario's fields.
        training: The schedule; GraspTrainingConfig() if not given.
        init: A Grasp Network checkpoint of the same config and classes whose weights a new
            run starts from (fine-tuning); the optimizer and replay buffer start empty.
        cache_dir: Where generated scrap meshes are cached (default: the user cache).
        progress: Called with one line per grasp (default: print to stderr).

    Raises:
        UserInputError: an unknown config or scenario, impossible values, or a folder that
            holds another run (or other files).
    """
    if config_name not in CONFIGS:
        raise UserInputError(f"unknown Grasp Network config '{config_name}' (available: "
                             f"{', '.join(CONFIGS)})")
    if grasps < 1:
        raise UserInputError(f"--grasps must be at least 1, got {grasps}")
    training = training or GraspTrainingConfig()
    ValidateGraspTrainingConfig(training)
    scenario = LoadScenario(name_or_file=scenario_name, overrides=overrides)
    classes = tuple(b.piece_class for b in scenario.bins)
    out = pathlib.Path(out)
    arguments = {"scenario": scenario_name, "scenario_fingerprint":
                 _ScenarioFingerprint(scenario), "config": config_name, "grasps": grasps,
                 "seed": seed, "training": _ConfigToJson(training)}
    if init is not None:
        init = pathlib.Path(init)
        arguments["init"] = {"path": str(init), "sha256": InitCheckpointDigest(init)}
    training_path = OpenRunFolder(out, arguments, TRAINING_FILE, "Grasp Network training run")
    torch.set_num_threads(threads or os.cpu_count() or 1)
    say = progress or (lambda message: print(message, file=sys.stderr, flush=True))

    runner = GraspTrialRunner(scenario, training.trials, seed=seed, cache_dir=cache_dir)
    torch.manual_seed(seed)
    network = GraspNetwork(CONFIGS[config_name], classes)
    buffer = ReplayBuffer(training.replay_capacity)
    rows, start, best, payload = [], 0, -1.0, None
    if (out / "last.pt").is_file():
        network, payload = LoadCheckpoint(out / "last.pt", classes, config_name)
    elif init is not None:  # A new fine-tuning run; a resumed one has its own weights.
        network, _ = LoadCheckpoint(init, classes, config_name)
    optimizer = torch.optim.AdamW(network.parameters(), lr=training.learning_rate,
                                  weight_decay=training.weight_decay)
    if payload is not None:
        try:
            optimizer.load_state_dict(payload["optimizer"])
            buffer = ReplayBuffer.FromStateDict(payload["replay"])
            runner.Restore(_SnapshotFromTensors(payload["runner"]))
            rows, start = list(payload["curve"]), int(payload["grasp"])
            best = float(payload["best_rate"])
        except (KeyError, ValueError, TypeError, RuntimeError) as error:
            raise UserInputError(f"{out / 'last.pt'}: not a resumable training checkpoint "
                                 f"({type(error).__name__}: {error})") from None
        say(f"resuming {out} after grasp {start}")
    status = {"arguments": arguments, "classes": list(classes), "status": "running",
              "grasps_done": start, "best_grasp": None, "best_success_rate": best}
    if (out / "best.pt").is_file():
        status["best_grasp"] = ReadCheckpoint(out / "best.pt").get("grasp")
    WriteJsonAtomically(training_path, status)

    config = network.config
    for grasp in range(start, grasps):
        started = time.perf_counter()
        observation = runner.Observe()
        heightmap = HeightmapFromObservation(observation, classes, config.heightmap_size,
                                             config.pixel_size)
        epsilon = Epsilon(training, grasp)
        # Grasps whose fingers clear the walls, as the policy's. The policy's single-piece
        # mask is not applied: grasps beside and between pieces teach the network what fails.
        allowed = WallClearMask(heightmap, RotationAngles(config), observation.workspace,
                                scenario.motion.pregrasp_opening)
        chosen = ChooseGrasp(network, heightmap, epsilon,
                             np.random.default_rng([seed, 4, grasp]), allowed)
        result = runner.Grasp(chosen.x, chosen.y, chosen.theta)
        if not result.simulation_failed:  # A blown-up simulation teaches nothing.
            buffer.Add(heightmap, chosen.rotation_index, chosen.row, chosen.column,
                       result.reward, grasp)

        network.train()
        rng = np.random.default_rng([seed, 5, grasp])
        losses = []
        for update in range(training.updates_per_grasp if not result.simulation_failed else 0):
            replayed = training.batch_size - (1 if update == 0 else 0)
            indices = ReplayIndices(buffer, replayed, training.success_share, rng)
            if update == 0:
                indices = [len(buffer) - 1, *indices]
            loss = GraspLoss(network, buffer, indices)
            optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(network.parameters(), GRADIENT_CLIP)
            optimizer.step()
            losses.append(float(loss.detach()))
        network.eval()

        row = {"grasp": grasp + 1, "scene": result.scene_index,
               "pieces_before": result.pieces_before, "explored": chosen.explored,
               "epsilon": round(epsilon, 4), "rotation": chosen.rotation_index,
               "row": chosen.row, "column": chosen.column, "x": round(chosen.x, 4),
               "y": round(chosen.y, 4), "theta": round(chosen.theta, 4),
               "predicted_score": round(chosen.predicted_score, 4), "reward": result.reward,
               "success": int(result.reward > 0), "pieces_grasped": len(result.grasped),
               "simulation_failed": int(result.simulation_failed),
               "loss": round(float(np.mean(losses)), 5) if losses else 0.0}
        rows.append(row)
        rate = _MovingSuccess(rows, training.success_window)
        row["success_rate"] = round(rate, 4)
        row["wall_seconds"] = round(time.perf_counter() - started, 2)
        row["simulation_wall_seconds"] = round(result.wall_seconds, 2)
        row["simulated_seconds"] = round(result.simulated_seconds, 3)
        extra = {"grasp": grasp + 1, "curve": rows, "success_rate": rate,
                 "scenario": scenario_name}
        if grasp + 1 >= min(training.success_window, grasps) and rate >= best:
            best = rate
            SaveCheckpoint(out / "best.pt", network, extra)
            status["best_grasp"] = grasp + 1
        _WriteCurve(rows, training.success_window, out)
        if (grasp + 1) % training.checkpoint_every == 0 or grasp + 1 == grasps:
            SaveCheckpoint(out / "last.pt", network, {
                **extra, "optimizer": optimizer.state_dict(), "replay": buffer.StateDict(),
                "runner": _SnapshotToTensors(runner.Snapshot()), "best_rate": best})
            status.update(grasps_done=grasp + 1, best_success_rate=best,
                          last_success_rate=rate,
                          simulation_failures=sum(r.get("simulation_failed", 0) for r in rows))
            WriteJsonAtomically(training_path, status)
        say(_Describe(grasp + 1, grasps, chosen, result, rate, training.success_window,
                      row["wall_seconds"]))
    status["status"] = "done"
    WriteJsonAtomically(training_path, status)
    return status
