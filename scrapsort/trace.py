"""``scrapsort trace``: one action of an episode, re-run and watched at every step.

The episode runs through ``RunEpisode`` itself, so it is the episode the scenario and seed
give (on this install), and stops once the traced action has its record. While that action
executes, every step of the episode loop (``sleep.check_interval`` of simulated time) writes
the pieces near the pads to ``trace.csv``: each one's pose in the tcp frame T (the middle of
the pads: x_T across them, y_T their closing axis, z_T the approach direction, down into the
tray), its speed and spin, and the fingers' contact force on it, beside the pads' opening and
the plan's phase. That is how a drop, a slip or a squeeze-out is read after the fact: where
the pads took hold of the piece, and when and how it left them.

``trace.json`` holds the traced action's record as the re-run wrote it and, when the trace is
of a campaign's episode, whether it equals the campaign's record of that action (the same
install gives the same episode; another may not, README Known limitations).
"""

import dataclasses
import json
import math
import pathlib

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw

from models.robot import TCP_FRAME_NAME
from planning.judge import FingerContactForces
from planning.planner import Mode
from scrapsort.atomic_files import OpenAtomically, WriteCsvAtomically
from scrapsort.campaign import (
    EpisodeFolder,
    EpisodeTask,
    MergedOverrides,
    ReadCampaignDescription,
)
from scrapsort.errors import UserInputError
from scrapsort.scenario import LoadScenario, Scenario

TRACE_FILE = "trace.csv"
TRACE_SUMMARY_FILE = "trace.json"
TRACE_FIELDS = ("time", "phase", "opening_mm", "piece", "x_mm", "y_mm", "z_mm", "yaw_deg",
                "tilt_deg", "speed", "spin", "finger_force")
# Pieces whose centre of mass lies within this box around the tcp (|x_T|, |y_T|, |z_T|), m,
# are traced: the pads' reach along their closing axis, a piece's length across it and below.
NEAR_TCP = (0.06, 0.06, 0.06)


@dataclasses.dataclass(frozen=True)
class TraceRow:
    time: float
    phase: str  # The plan's phases under way ("close", "lift", "carry", ...), "+"-joined.
    opening_mm: float  # Between the pads.
    piece: str
    # The piece's centre of mass in the tcp frame, mm; its turn about z_T (yaw) and the
    # angle between its body z axis and z_T (tilt), degrees, from the tcp's frame.
    x_mm: float
    y_mm: float
    z_mm: float
    yaw_deg: float
    tilt_deg: float
    speed: float  # m/s, in the world.
    spin: float  # rad/s, in the world.
    finger_force: float  # N, the largest contact force of a finger on the piece.


class ActionTracer:
    """``RunEpisode``'s ``watch``: collects TraceRows while action ``action_index`` runs."""

    def __init__(self, action_index: int):
        self.action_index = action_index
        self.rows: list[TraceRow] = []
        self._ready = False

    def _Prepare(self, setup) -> None:
        plant = setup.plant
        gripper = plant.GetModelInstanceByName("robotiq_2f85")
        tcp = plant.GetFrameByName(TCP_FRAME_NAME, gripper)
        self._tcp_body = int(tcp.body().index())
        self._X_BT = tcp.GetFixedPoseInBodyFrame()
        self._pieces = [(piece.name, piece.body_index) for piece in setup.tracked_pieces]
        self._ready = True

    def __call__(self, setup, context) -> None:
        if not self._ready:
            self._Prepare(setup)
        planner = setup.planner
        state = planner.GetPlannerState(planner.GetMyContextFromRoot(context))
        if (state.mode != Mode.EXECUTING or state.action_index != self.action_index
                or state.plan is None):
            return
        station_context = setup.station.GetMyContextFromRoot(context)
        station = setup.station
        poses = station.GetOutputPort("body_poses").Eval(station_context)
        velocities = station.GetOutputPort("body_spatial_velocities").Eval(station_context)
        forces = FingerContactForces(
            station.GetOutputPort("contact_results").Eval(station_context),
            setup.finger_geometry_bodies, setup.piece_geometry_bodies)
        opening = float(station.GetOutputPort("gripper.width").Eval(station_context)[0])
        time = context.get_time()
        phase = "+".join(name for name, (start, end) in state.plan.phases.items()
                         if start <= time < end)
        X_WT = poses[self._tcp_body].multiply(self._X_BT)
        X_TW = X_WT.inverse()
        for name, body in self._pieces:
            X_TP: RigidTransform = X_TW.multiply(poses[body])
            p = X_TP.translation()
            if np.any(np.abs(p) > NEAR_TCP):
                continue
            R = X_TP.rotation().matrix()
            velocity = velocities[body]
            self.rows.append(TraceRow(
                time=round(time, 4), phase=phase, opening_mm=round(1000.0 * opening, 2),
                piece=name, x_mm=round(1000.0 * p[0], 2), y_mm=round(1000.0 * p[1], 2),
                z_mm=round(1000.0 * p[2], 2),
                yaw_deg=round(math.degrees(RollPitchYaw(X_TP.rotation()).yaw_angle()), 1),
                tilt_deg=round(math.degrees(math.acos(max(-1.0, min(1.0, R[2, 2])))), 1),
                speed=round(float(np.linalg.norm(velocity.translational())), 4),
                spin=round(float(np.linalg.norm(velocity.rotational())), 3),
                finger_force=round(forces.get(body, 0.0), 3)))


@dataclasses.dataclass(frozen=True)
class TraceSource:
    """Where the traced episode comes from: the scenario, and a campaign's record of the
    action to compare with (None: a scenario of its own)."""

    scenario: Scenario
    campaign_record: dict | None


def CampaignSource(campaign_dir: pathlib.Path, seed: int, action_index: int) -> TraceSource:
    """The scenario of a campaign's episode (campaign.json's scenario, overrides and policy,
    with the seed), and that episode's record of the action, if it has one."""
    campaign_dir = pathlib.Path(campaign_dir)
    description = ReadCampaignDescription(campaign_dir)
    if seed not in description["seeds"]:
        raise UserInputError(f"{campaign_dir}: seed {seed} is not one of the campaign's")
    task = EpisodeTask(scenario=description["scenario"], overrides=description["overrides"],
                       seed=seed, policy=description["policy"], out_dir="",
                       record_replay=False)
    scenario = LoadScenario(name_or_file=task.scenario, overrides=MergedOverrides(task))
    journal = EpisodeFolder(campaign_dir, seed) / "episode.jsonl"
    records = ([json.loads(line) for line in journal.read_text().splitlines() if line.strip()]
               if journal.is_file() else [])
    record = next((r for r in records if r["index"] == action_index), None)
    return TraceSource(scenario=scenario, campaign_record=record)


# Fields a re-run's record is not compared on (RecordsAgree): the snapshot's path (the trace
# writes its own).
_UNCOMPARED = ("snapshot",)


def RecordsAgree(campaign_record: dict, record: dict) -> bool:
    """Whether a re-run's record says what the campaign's did: every field both have is
    equal (but the snapshot's file name), and so is every action parameter the campaign's
    has. Records and their parameters gain fields over the sessions (a grasp's
    ``other_class_gap`` since the thirteenth), which an older campaign's lack."""
    for key, value in record.items():
        if key in _UNCOMPARED or key not in campaign_record:
            continue
        old = campaign_record[key]
        if key == "parameters":
            if any(name not in value or value[name] != old_value
                   for name, old_value in old.items()):
                return False
        elif old != value:
            return False
    return True


def TraceAction(source: TraceSource, action_index: int, out_dir: pathlib.Path,
                show_progress: bool = True) -> dict:
    """Runs the source's episode to the end of action ``action_index`` (0-based), tracing
    it; writes trace.csv and trace.json into ``out_dir`` (the episode's own files too) and
    returns trace.json's content."""
    from scrapsort.episode import RunEpisode  # Loads Drake's systems.

    if action_index < 0:
        raise UserInputError(f"--action must be 0 or more, not {action_index}")
    if action_index >= source.scenario.episode.max_actions:
        raise UserInputError(f"--action {action_index}: the scenario's episodes stop after "
                             f"{source.scenario.episode.max_actions} actions")
    out_dir = pathlib.Path(out_dir)
    tracer = ActionTracer(action_index)
    summary = RunEpisode(source.scenario, out_dir, record_replay=False,
                         show_progress=show_progress, watch=tracer,
                         stop_after_action=action_index)
    records = [json.loads(line) for line in
               (out_dir / "episode.jsonl").read_text().splitlines() if line.strip()]
    record = next((r for r in records if r["index"] == action_index), None)
    if record is None:
        raise UserInputError(f"the episode ended ({summary.end_reason}) after "
                             f"{len(records)} actions, before action {action_index}")
    WriteCsvAtomically(out_dir / TRACE_FILE, TRACE_FIELDS,
                       [dataclasses.asdict(row) for row in tracer.rows])
    result = {"action": action_index, "rows": len(tracer.rows), "record": record,
              "campaign_record_equal": None}
    if source.campaign_record is not None:
        result["campaign_record_equal"] = RecordsAgree(source.campaign_record, record)
    with OpenAtomically(out_dir / TRACE_SUMMARY_FILE, "w") as stream:
        stream.write(json.dumps(result, indent=2) + "\n")
    return result
