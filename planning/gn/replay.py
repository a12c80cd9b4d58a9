"""The Grasp Network's replay buffer: past grasps as (heightmap, action, reward).

Heightmaps are kept compact (colours uint8, heights float16, class masks bool) from the moment
they enter, so that a buffer saved in a checkpoint and loaded again trains exactly like the one
that never left memory. When full, the oldest grasp makes room for the newest.
"""

import dataclasses

import numpy as np
import torch

from planning.gn.heightmap import Heightmap


@dataclasses.dataclass(frozen=True)
class GraspSample:
    """One past grasp: the heightmap it was chosen on, where it was made, what it earned."""

    heightmap: Heightmap
    rotation_index: int
    row: int
    column: int
    reward: float
    trial: int  # The training grasp's index.


class ReplayBuffer:
    """A ring of at most ``capacity`` grasps on heightmaps of one grid."""

    def __init__(self, capacity: int):
        if capacity < 1:
            raise ValueError(f"replay capacity must be at least 1, got {capacity}")
        self.capacity = capacity
        self._colors: list[np.ndarray] = []
        self._heights: list[np.ndarray] = []
        self._class_masks: list[np.ndarray] = []
        self._actions: list[tuple[int, int, int]] = []
        self._rewards: list[float] = []
        self._trials: list[int] = []
        self._grid: tuple | None = None  # (classes, centre, pixel size).

    def __len__(self) -> int:
        return len(self._rewards)

    def Add(self, heightmap: Heightmap, rotation_index: int, row: int, column: int,
            reward: float, trial: int) -> None:
        grid = (tuple(heightmap.classes), tuple(heightmap.center), heightmap.pixel_size)
        if self._grid is not None and grid != self._grid:
            raise ValueError("every heightmap of a replay buffer must share one grid")
        self._grid = grid
        self._colors.append(np.ascontiguousarray(heightmap.colors, np.uint8))
        self._heights.append(heightmap.heights.astype(np.float16))
        self._class_masks.append(heightmap.class_masks.astype(bool))
        self._actions.append((int(rotation_index), int(row), int(column)))
        self._rewards.append(float(reward))
        self._trials.append(int(trial))
        if len(self._rewards) > self.capacity:
            for entries in (self._colors, self._heights, self._class_masks, self._actions,
                            self._rewards, self._trials):
                del entries[0]

    def Get(self, index: int) -> GraspSample:
        classes, center, pixel_size = self._grid
        heights = self._heights[index].astype(np.float32)
        heightmap = Heightmap(heights=heights, colors=self._colors[index],
                              class_masks=self._class_masks[index],
                              instances=np.full(heights.shape, -1, np.int32), classes=classes,
                              center=center, pixel_size=pixel_size)
        rotation_index, row, column = self._actions[index]
        return GraspSample(heightmap=heightmap, rotation_index=rotation_index, row=row,
                           column=column, reward=self._rewards[index],
                           trial=self._trials[index])

    def Rewards(self) -> np.ndarray:
        return np.array(self._rewards, float)

    def StateDict(self) -> dict:
        """Tensors and plain values only (a checkpoint loads with weights_only=True)."""
        if not self._rewards:
            return {"capacity": self.capacity, "size": 0}
        classes, center, pixel_size = self._grid
        return {
            "capacity": self.capacity, "size": len(self),
            "classes": list(classes), "center": list(center), "pixel_size": pixel_size,
            "colors": torch.from_numpy(np.stack(self._colors)),
            "heights": torch.from_numpy(np.stack(self._heights)),
            "class_masks": torch.from_numpy(np.stack(self._class_masks)),
            "actions": torch.tensor(self._actions, dtype=torch.int64),
            "rewards": torch.tensor(self._rewards, dtype=torch.float64),
            "trials": torch.tensor(self._trials, dtype=torch.int64),
        }

    @classmethod
    def FromStateDict(cls, state: dict) -> "ReplayBuffer":
        buffer = cls(int(state["capacity"]))
        if int(state["size"]) == 0:
            return buffer
        buffer._grid = (tuple(state["classes"]), tuple(float(v) for v in state["center"]),
                        float(state["pixel_size"]))
        buffer._colors = list(state["colors"].numpy())
        buffer._heights = list(state["heights"].numpy())
        buffer._class_masks = list(state["class_masks"].numpy())
        buffer._actions = [tuple(int(v) for v in row) for row in state["actions"].tolist()]
        buffer._rewards = [float(v) for v in state["rewards"].tolist()]
        buffer._trials = [int(v) for v in state["trials"].tolist()]
        return buffer
