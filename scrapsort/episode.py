"""Runs one sort episode headless and writes its run folder.

The run folder holds ``episode.jsonl`` (one record per action, flushed as it goes),
``snapshots/action_NNN.png`` (the camera image at each decision, detections and action drawn),
``summary.json`` and ``replay.html`` (the Meshcat recording, viewable offline). The summary and
replay are written atomically at the end, so a folder with a summary is a finished episode.
"""

import dataclasses
import json
import os
import pathlib
import shutil
import sys
import time
from collections.abc import Callable

from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator

from diagrams.sleeping import MakePieceSleeper
from diagrams.sorting import (
    MakeSortingDiagram,
    SetSortingInitialState,
    WorkspaceRegionsFromScenario,
)
from diagrams.spin_limit import SpinLimiter
from planning.actions import ActionRecord, GripperClear, Outcome
from planning.judge import HELD, OUT, TRAY, PiecePositions
from planning.planner import Mode
from scrapsort.annotations import ActionAnnotator
from scrapsort.errors import UserInputError
from scrapsort.scenario import Scenario

# Simulated seconds advanced between progress checks.
PROGRESS_INTERVAL = 1.0
# Where the replay's viewer camera starts (world frame, m): over the tray, from the front.
REPLAY_CAMERA_POSITION = [1.25, 0.75, 0.75]
REPLAY_CAMERA_TARGET = [0.3, 0.0, 0.05]


@dataclasses.dataclass(frozen=True)
class EpisodeSummary:
    """summary.json."""

    scenario_seed: int
    policy: str
    actions: int
    grasps: int
    pushes: int
    pieces_total: int
    pieces_sorted_correctly: int
    pieces_in_wrong_bin: int
    pieces_left: int
    pieces_out_of_workspace: int
    pieces_stuck_to_gripper: int
    outcomes: dict[str, int]
    end_reason: str
    sim_time_s: float
    wall_time_s: float
    real_time_factor: float
    seconds_per_grasp: float | None
    # What each bin holds at the end: bin class -> piece class -> count.
    bin_contents: dict[str, dict[str, int]] = dataclasses.field(default_factory=dict)
    # Pieces of each class in the episode.
    pieces_per_class: dict[str, int] = dataclasses.field(default_factory=dict)
    # Each piece's class, by name: what the records' piece lists (pieces_lifted) held.
    piece_classes: dict[str, str] = dataclasses.field(default_factory=dict)
    # Mean share of the pieces asleep (diagrams/sleeping.py), None with sleeping off.
    sleeping_fraction: float | None = None
    # Times a piece's spin was cut to max_piece_angular_speed (diagrams/spin_limit.py), and the
    # fastest spin seen at a check, rad/s.
    spin_limit_interventions: int = 0
    fastest_piece_spin: float = 0.0
    # Pieces left on the gripper after an action and taken back over a bin between actions
    # (planning.actions.GripperClear, as dicts); they count in no action total.
    gripper_clears: list[dict] = dataclasses.field(default_factory=list)


def _WriteAtomically(path: pathlib.Path, text: str) -> None:
    temporary = path.with_name(f".{path.name}.partial")
    temporary.write_text(text)
    os.replace(temporary, path)


def _Progress(message: str, enabled: bool) -> None:
    if enabled:
        print(message, file=sys.stderr, flush=True)


# The end reason of an episode stopped after an action by ``RunEpisode(stop_after_action=)``.
STOPPED_AFTER_ACTION = "stopped_after_action"


def RunEpisode(scenario: Scenario, out_dir: pathlib.Path, *, record_replay: bool = True,
               show_progress: bool = True,
               cache_dir: pathlib.Path | None = None,
               watch: Callable | None = None,
               stop_after_action: int | None = None) -> EpisodeSummary:
    """Simulates the scenario's episode until the tray is empty or a budget runs out.

    Args:
        scenario: The validated scenario.
        out_dir: The run folder; created if needed. An existing summary.json there is an error.
        record_replay: Whether to record the Meshcat replay into replay.html.
        show_progress: Whether to print one line per action to stderr.
        cache_dir: Cache of the generated scrap meshes.
        watch: Called as ``watch(setup, context)`` after each step of the loop (every
            ``sleep.check_interval`` of simulated time); it must only read the context, so that
            the episode is the one it would be without it (scrapsort/trace.py).
        stop_after_action: End the episode once the action of this index (0-based) has its
            record, with the end reason STOPPED_AFTER_ACTION.

    Returns:
        The summary written to summary.json.
    """
    out_dir = pathlib.Path(out_dir)
    if (out_dir / "summary.json").exists():
        raise UserInputError(f"{out_dir} already holds a finished episode; choose another --out")
    meshcat = Meshcat(MeshcatParams(port=0)) if record_replay else None
    setup = MakeSortingDiagram(scenario, meshcat, cache_dir=cache_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for stale in ("replay.html", "episode.jsonl"):
        (out_dir / stale).unlink(missing_ok=True)
    shutil.rmtree(out_dir / "snapshots", ignore_errors=True)

    simulator = Simulator(setup.diagram)
    context = simulator.get_mutable_context()
    SetSortingInitialState(setup, context, scenario)
    planner_context = setup.planner.GetMyContextFromRoot(context)
    visualizer = None
    if meshcat is not None:
        (visualizer,) = [system for system in setup.station.GetSystems()
                         if system.get_name().startswith("meshcat_visualizer")]
        visualizer.StartRecording(set_transforms_while_recording=False)

    annotator = ActionAnnotator(setup, scenario, out_dir, meshcat, visualizer)
    simulator.set_monitor(annotator)
    wall_start = time.perf_counter()
    simulator.Initialize()
    sleeper = None
    piece_bodies = [piece.body_index for piece in setup.tracked_pieces]
    if scenario.sleep.enabled:
        sleeper = MakePieceSleeper(
            setup.plant, setup.station.GetSubsystemByName("scene_graph"), piece_bodies,
            scenario.sleep)
    spin_limiter = SpinLimiter(setup.plant, piece_bodies, scenario.max_piece_angular_speed)
    written = clears_told = 0
    journal_path = out_dir / "episode.jsonl"
    with journal_path.open("w") as journal:
        while True:
            target = context.get_time() + PROGRESS_INTERVAL
            while context.get_time() < target:
                simulator.AdvanceTo(min(target, context.get_time()
                                        + scenario.sleep.check_interval))
                spin_limiter.Apply(context)
                if sleeper is not None:
                    sleeper.Update(context)
                if watch is not None:
                    watch(setup, context)
            state = setup.planner.GetPlannerState(planner_context)
            for record in state.records[written:]:
                entry = dataclasses.asdict(record)
                entry["snapshot"] = annotator.snapshots.get(record.index)
                if visualizer is not None:
                    annotator.ActionEnded(record.index, record.end_time)
                journal.write(json.dumps(entry) + "\n")
                journal.flush()
                _Progress(_DescribeRecord(record), show_progress)
            written = len(state.records)
            for clear in state.clears[clears_told:]:
                _Progress(_DescribeClear(clear), show_progress)
            clears_told = len(state.clears)
            if state.mode == Mode.DONE:
                end_reason = state.done_reason
                break
            if stop_after_action is not None and written > stop_after_action:
                end_reason = STOPPED_AFTER_ACTION
                break
            # The planner ends the episode at its time budget (recording a cut-short action as
            # a timeout); this is only a backstop.
            if context.get_time() >= scenario.episode.max_sim_time + PROGRESS_INTERVAL:
                end_reason = "time_budget"
                break
    wall_time = time.perf_counter() - wall_start
    sim_time = context.get_time()

    body_poses = setup.station.GetOutputPort("body_poses").Eval(
        setup.station.GetMyContextFromRoot(context))
    positions = PiecePositions(body_poses, setup.tracked_pieces)
    regions = WorkspaceRegionsFromScenario(scenario)
    locations = [regions.Locate(p) for p in positions]
    summary = _Summarize(scenario, state.records, setup.tracked_pieces, locations,
                         end_reason, sim_time, wall_time)
    summary = dataclasses.replace(
        summary, spin_limit_interventions=spin_limiter.interventions,
        fastest_piece_spin=round(spin_limiter.fastest_spin, 1),
        gripper_clears=[dataclasses.asdict(clear) for clear in state.clears])
    if sleeper is not None:
        summary = dataclasses.replace(
            summary, sleeping_fraction=round(sleeper.Statistics().sleeping_fraction, 3))
    if visualizer is not None:
        visualizer.StopRecording()
        visualizer.PublishRecording()
        meshcat.SetCameraPose(camera_in_world=REPLAY_CAMERA_POSITION,
                              target_in_world=REPLAY_CAMERA_TARGET)
        _WriteAtomically(out_dir / "replay.html", meshcat.StaticHtml())
    _WriteAtomically(out_dir / "summary.json",
                     json.dumps(dataclasses.asdict(summary), indent=2) + "\n")
    return summary


def _DescribeRecord(record: ActionRecord) -> str:
    cause = f" ({record.failure_cause})" if record.failure_cause else ""
    return (f"[t={record.end_time:7.2f} s] action {record.index + 1}: {record.action_type} "
            f"-> {record.outcome}{cause}")


def _DescribeClear(clear: GripperClear) -> str:
    parts = [f"{name} -> {bin_name}" for name, bin_name in clear.pieces_into_bins.items()]
    if clear.still_held:
        parts.append(f"still on the gripper: {', '.join(clear.still_held)}")
    return (f"[t={clear.end_time:7.2f} s] after action {clear.after_action + 1}: gripper clear "
            f"over the {clear.target_bin} bin ({'; '.join(parts) or 'nothing into a bin'})")


def _Summarize(scenario: Scenario, records: tuple[ActionRecord, ...], tracked_pieces,
               locations: list[str], end_reason: str, sim_time: float,
               wall_time: float) -> EpisodeSummary:
    correct = sum(1 for piece, location in zip(tracked_pieces, locations, strict=True)
                  if location == f"bin:{piece.piece_class}")
    in_bins = sum(1 for location in locations if location.startswith("bin:"))
    outcomes: dict[str, int] = {}
    for record in records:
        outcomes[record.outcome] = outcomes.get(record.outcome, 0) + 1
    grasps = [r for r in records if r.action_type == "grasp"]
    successful = [r for r in grasps if r.outcome == Outcome.SORTED_CORRECTLY.value]
    return EpisodeSummary(
        scenario_seed=scenario.random_seed,
        policy=scenario.episode.policy,
        actions=len(records),
        grasps=len(grasps),
        pushes=len(records) - len(grasps),
        pieces_total=len(tracked_pieces),
        pieces_sorted_correctly=correct,
        pieces_in_wrong_bin=in_bins - correct,
        pieces_left=sum(1 for location in locations if location == TRAY),
        pieces_out_of_workspace=sum(1 for location in locations if location == OUT),
        pieces_stuck_to_gripper=sum(1 for location in locations if location == HELD),
        outcomes=outcomes,
        end_reason=end_reason,
        sim_time_s=round(sim_time, 3),
        wall_time_s=round(wall_time, 3),
        real_time_factor=round(sim_time / wall_time, 3) if wall_time > 0 else 0.0,
        seconds_per_grasp=(round(sum(r.end_time - r.start_time for r in successful)
                                 / len(successful), 3) if successful else None),
        bin_contents=_BinContents(tracked_pieces, locations),
        pieces_per_class=_CountByClass(tracked_pieces),
        piece_classes={piece.name: piece.piece_class for piece in tracked_pieces},
    )


def _BinContents(tracked_pieces, locations: list[str]) -> dict[str, dict[str, int]]:
    contents: dict[str, dict[str, int]] = {}
    for piece, location in zip(tracked_pieces, locations, strict=True):
        if location.startswith("bin:"):
            held = contents.setdefault(location.removeprefix("bin:"), {})
            held[piece.piece_class] = held.get(piece.piece_class, 0) + 1
    return contents


def _CountByClass(tracked_pieces) -> dict[str, int]:
    counts: dict[str, int] = {}
    for piece in tracked_pieces:
        counts[piece.piece_class] = counts.get(piece.piece_class, 0) + 1
    return counts
