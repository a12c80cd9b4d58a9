"""A policy that plays a fixed list of actions: scenes built to cause one outcome."""

import numpy as np

from planning.actions import Action, GraspAction, PushAction
from planning.policies.base import Observation


class ScriptedPolicy:
    """Returns the script's actions in order (by action index), then nothing."""

    def __init__(self, script):
        self._actions: list[Action] = [
            GraspAction(x=a.x, y=a.y, theta=a.theta, target_bin=a.target_bin, confidence=1.0)
            if a.type == "grasp" else PushAction(x=a.x, y=a.y, theta=a.theta)
            for a in script
        ]

    def __call__(self, observation: Observation, rng: np.random.Generator) -> Action | None:
        if observation.action_index < len(self._actions):
            return self._actions[observation.action_index]
        return None
