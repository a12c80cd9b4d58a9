"""What an episode adds for reviewers: a snapshot per action and action markers in the replay.

``ActionAnnotator`` is a simulator monitor. When the planner starts a new action it renders
the overhead camera, draws the detections and the chosen action on the image and saves it as
``snapshots/action_NNN.png``; with a replay it also adds a marker of the action (the line
between the pads of a grasp, the sweep of a push) that is visible in the recording while the
action runs.
"""

import pathlib

import cv2
import numpy as np
from pydrake.geometry import Box, Meshcat, Rgba
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import EventStatus

from perception.camera_geometry import CameraModel
from perception.datasets.coco import WritePngAtomically
from planning.actions import GraspAction
from planning.planner import Mode

# Colours (RGB 0..255) of the snapshot overlays.
CLASS_COLORS = {"Cu": (255, 140, 40), "CuAl": (60, 160, 255), "Al": (220, 220, 220),
                "brass": (230, 210, 60), "coil": (255, 80, 80), "steel": (160, 160, 255)}
GRASP_COLOR = (60, 255, 60)
PUSH_COLOR = (255, 60, 255)
# Length of a grasp marker: the 2F-85's full opening, m.
GRASP_MARKER_LENGTH = 0.085
MARKER_HEIGHT_ABOVE_FLOOR = 0.004
MARKER_ROOT = "/actions"


class ActionAnnotator:
    """Simulator monitor that writes snapshots and replay markers of each action."""

    def __init__(self, setup, scenario, out_dir: pathlib.Path, meshcat: Meshcat | None,
                 visualizer):
        self._setup = setup
        self._planner = setup.planner
        self._station = setup.station
        self._detector = setup.diagram.GetSubsystemByName("perception")
        self._camera: CameraModel = setup.camera
        self._out_dir = pathlib.Path(out_dir)
        self._meshcat = meshcat
        self._visualizer = visualizer
        self._floor = scenario.tray.floor_thickness
        self._push_length = scenario.motion.push_length
        self._seen: set[int] = set()
        self._open_markers: dict[int, str] = {}
        # Snapshot file (relative to the run folder) of each action index.
        self.snapshots: dict[int, str] = {}

    def __call__(self, root_context) -> EventStatus:
        state = self._planner.GetPlannerState(self._planner.GetMyContextFromRoot(root_context))
        if state.mode == Mode.EXECUTING and state.action_index not in self._seen:
            self._seen.add(state.action_index)
            self._Snapshot(root_context, state.action_index, state.action)
            self._AddMarker(root_context.get_time(), state.action_index, state.action)
        return EventStatus.Succeeded()

    def ActionEnded(self, index: int, end_time: float) -> None:
        """Hides the action's marker from ``end_time`` on in the recording."""
        path = self._open_markers.pop(index, None)
        if path is not None:
            recording = self._visualizer.get_mutable_recording()
            recording.SetProperty(recording.frame(end_time), path, "visible", False)

    def _Snapshot(self, root_context, index: int, action) -> None:
        station_context = self._station.GetMyContextFromRoot(root_context)
        rgb = self._station.GetOutputPort("camera.rgb_image").Eval(station_context).data
        image = np.ascontiguousarray(rgb[:, :, :3])
        detections = self._detector.GetOutputPort("detections").Eval(
            self._detector.GetMyContextFromRoot(root_context))
        for detection in detections:
            contours, _ = cv2.findContours(detection.mask.astype(np.uint8), cv2.RETR_EXTERNAL,
                                           cv2.CHAIN_APPROX_SIMPLE)
            cv2.drawContours(image, contours, -1,
                             CLASS_COLORS.get(detection.piece_class, (255, 255, 255)), 1)
        direction = np.array([np.cos(action.theta), np.sin(action.theta), 0.0])
        start = np.array([action.x, action.y, self._floor])
        if isinstance(action, GraspAction):
            ends = [start - direction * GRASP_MARKER_LENGTH / 2,
                    start + direction * GRASP_MARKER_LENGTH / 2]
            u, v = self._Pixels(ends)
            cv2.line(image, (u[0], v[0]), (u[1], v[1]), GRASP_COLOR, 2)
            label = f"{index + 1}: grasp -> {action.target_bin} ({action.confidence:.2f})"
        else:
            u, v = self._Pixels([start, start + direction * self._push_length])
            cv2.arrowedLine(image, (u[0], v[0]), (u[1], v[1]), PUSH_COLOR, 2, tipLength=0.2)
            label = f"{index + 1}: push"
        cv2.putText(image, label, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 1)
        folder = self._out_dir / "snapshots"
        folder.mkdir(exist_ok=True)
        name = f"action_{index:03d}.png"
        WritePngAtomically(folder / name, image)
        self.snapshots[index] = f"snapshots/{name}"

    def _Pixels(self, points: list[np.ndarray]) -> tuple[list[int], list[int]]:
        uv = self._camera.WorldToPixels(np.array(points))
        return [int(round(x)) for x in uv[:, 0]], [int(round(y)) for y in uv[:, 1]]

    def _AddMarker(self, time: float, index: int, action) -> None:
        if self._meshcat is None or self._visualizer is None:
            return
        path = f"{MARKER_ROOT}/action_{index:03d}"
        direction = np.array([np.cos(action.theta), np.sin(action.theta), 0.0])
        if isinstance(action, GraspAction):
            center, length, color = np.array([action.x, action.y, 0.0]), GRASP_MARKER_LENGTH, \
                Rgba(0.2, 1.0, 0.2, 0.9)
        else:
            center = np.array([action.x, action.y, 0.0]) + direction * self._push_length / 2
            length, color = self._push_length, Rgba(1.0, 0.2, 1.0, 0.9)
        center[2] = self._floor + MARKER_HEIGHT_ABOVE_FLOOR
        self._meshcat.SetObject(path, Box(length, 0.004, 0.002), color)
        self._meshcat.SetTransform(
            path, RigidTransform(RotationMatrix.MakeZRotation(action.theta), center))
        recording = self._visualizer.get_mutable_recording()
        recording.SetProperty(0, path, "visible", False)
        recording.SetProperty(recording.frame(time), path, "visible", True)
        self._open_markers[index] = path
