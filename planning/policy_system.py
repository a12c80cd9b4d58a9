"""The policy as a Drake system: observations in, the next action out, on request."""

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from perception.camera_geometry import CameraModel
from planning.policies.base import Observation, Policy, WorkspaceBounds


@dataclasses.dataclass(frozen=True)
class PolicyRequest:
    """What the planner tells the policy with each request."""

    action_index: int
    last_grasp_failed: bool
    # Pushes in a row, up to now, that moved no piece.
    pushes_without_effect: int = 0
    # (x, y, theta) of the grasps that failed since an action last moved a piece.
    failed_grasps_on_scene: tuple[tuple[float, float, float], ...] = ()
    # (action index, x, y, theta) of every grasp of the episode that failed.
    failed_grasps: tuple[tuple[int, float, float, float], ...] = ()


class PolicySystem(LeafSystem):
    """Evaluates a policy on the current observation.

    The output is computed only when the planner evaluates it (when the arm is idle and the
    pieces have settled), which is also when the camera renders. The policy's random generator
    is seeded by (scenario seed, action index), so the same episode makes the same choices.

    Input ports:
        detections: list[Detection].
        depth_image: ImageDepth32F.
        request: PolicyRequest from the planner.
        rgb_image: ImageRgba8U, optional: used only if connected (the observation's
            rgb_image is None otherwise).
    Output ports:
        action: GraspAction, PushAction or None.
    """

    def __init__(self, policy: Policy, camera: CameraModel, workspace: WorkspaceBounds,
                 random_seed: int):
        super().__init__()
        self._policy = policy
        self._camera = camera
        self._workspace = workspace
        self._random_seed = random_seed
        self._detections = self.DeclareAbstractInputPort("detections", AbstractValue.Make([]))
        self._depth = self.DeclareAbstractInputPort(
            "depth_image", AbstractValue.Make(ImageDepth32F())
        )
        self._request = self.DeclareAbstractInputPort(
            "request", AbstractValue.Make(PolicyRequest(0, False))
        )
        self._rgb = self.DeclareAbstractInputPort(
            "rgb_image", AbstractValue.Make(ImageRgba8U())
        )
        self.DeclareAbstractOutputPort(
            "action", lambda: AbstractValue.Make(object()), self._CalcAction
        )

    def _CalcAction(self, context, output) -> None:
        request: PolicyRequest = self._request.Eval(context)
        depth = self._depth.Eval(context)
        rgb_image = None
        if self._rgb.HasValue(context):
            rgb_image = np.array(self._rgb.Eval(context).data[:, :, :3], copy=True)
        observation = Observation(
            detections=self._detections.Eval(context),
            depth_image=np.array(depth.data, copy=True),
            camera=self._camera,
            workspace=self._workspace,
            action_index=request.action_index,
            last_grasp_failed=request.last_grasp_failed,
            pushes_without_effect=request.pushes_without_effect,
            failed_grasps_on_scene=request.failed_grasps_on_scene,
            failed_grasps=request.failed_grasps,
            rgb_image=rgb_image,
        )
        rng = np.random.default_rng([self._random_seed, 3, request.action_index])
        output.set_value(self._policy(observation, rng))
