"""The policy interface: an observation in, the next action (or none) out."""

import dataclasses
from typing import Protocol

import numpy as np

from perception.camera_geometry import CameraModel
from perception.detections import Detection
from planning.actions import Action


@dataclasses.dataclass(frozen=True)
class WorkspaceBounds:
    """The tray's inner square in the world frame."""

    center: tuple[float, float]
    half_width: float
    floor_height: float

    def Contains(self, xy: np.ndarray, margin: float = 0.0) -> np.ndarray:
        offset = np.abs(np.atleast_2d(xy) - np.array(self.center))
        return np.all(offset <= self.half_width - margin, axis=1)


@dataclasses.dataclass(frozen=True)
class Observation:
    """What a policy sees before choosing an action.

    Attributes:
        detections: The detector's pieces in the camera image.
        depth_image: Depth along the optical axis, m (height x width), NaN or inf if unknown.
        camera: The camera model that made the images.
        workspace: The tray bounds.
        action_index: How many actions the episode has taken so far.
        last_grasp_failed: Whether the previous grasp earned no reward.
        pushes_without_effect: How many of the latest actions in a row were pushes that moved
            no piece.
        rgb_image: The colour image (height x width x 3, uint8), if the policy is given one.
        failed_grasps_on_scene: (x, y, theta) of the grasps that failed since an action last
            moved a piece: on this unchanged scene they would fail again.
        failed_grasps: (action index, x, y, theta) of every grasp of the episode that failed.
    """

    detections: list[Detection]
    depth_image: np.ndarray
    camera: CameraModel
    workspace: WorkspaceBounds
    action_index: int
    last_grasp_failed: bool
    rgb_image: np.ndarray | None = None
    pushes_without_effect: int = 0
    failed_grasps_on_scene: tuple[tuple[float, float, float], ...] = ()
    failed_grasps: tuple[tuple[int, float, float, float], ...] = ()


class Policy(Protocol):
    """Chooses the next action; returns None when there is nothing left to do."""

    def __call__(self, observation: Observation, rng: np.random.Generator) -> Action | None: ...
