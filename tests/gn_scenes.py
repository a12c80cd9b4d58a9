"""Synthetic overhead scenes and a Grasp Network stand-in, shared by the GN and policy tests."""

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.sensors import CameraInfo

from perception.camera_geometry import CameraModel
from perception.detections import BoundingBox, Detection
from planning.gn.config import CONFIGS
from planning.gn.heightmap import Heightmap
from planning.gn.network import GraspPrediction
from planning.policies.base import Observation, WorkspaceBounds

CLASSES = ("Cu", "CuAl")
TINY = CONFIGS["tiny"]

# A synthetic overhead view, as in test_judge_and_oracle.py: a camera 0.77 m above a flat floor
# at z = 0.01 (camera x along world x, camera y along world -y).
CAMERA = CameraModel(intrinsics=CameraInfo(width=640, height=480, fov_y=np.deg2rad(42.0)),
                     X_WC=RigidTransform(RotationMatrix.MakeXRotation(np.pi), [0.45, 0, 0.78]))
WORKSPACE = WorkspaceBounds(center=(0.45, 0.0), half_width=0.225, floor_height=0.01)
FLOOR_DEPTH, PIECE_DEPTH = 0.77, 0.765


def SceneObservation(rectangles: list[tuple[int, int, int, int, str]], last_grasp_failed=False,
                 rgb_image=None) -> Observation:
    """Pieces 5 mm tall on the floor, one (u0, v0, u1, v1, class) pixel rectangle each."""
    depth = np.full((480, 640), FLOOR_DEPTH, dtype=np.float32)
    detections = []
    for u0, v0, u1, v1, piece_class in rectangles:
        mask = np.zeros((480, 640), bool)
        mask[v0:v1, u0:u1] = True
        depth[mask] = PIECE_DEPTH
        detections.append(Detection(mask=mask, piece_class=piece_class, score=1.0,
                                    box=BoundingBox(mask)))
    return Observation(detections=detections, depth_image=depth, camera=CAMERA,
                       workspace=WORKSPACE, action_index=0,
                       last_grasp_failed=last_grasp_failed, rgb_image=rgb_image)


def RectangleCenter(u0, v0, u1, v1) -> np.ndarray:
    return CAMERA.PixelsToWorld([(u0 + u1 - 1) / 2], [(v0 + v1 - 1) / 2],
                                np.array([PIECE_DEPTH]))[0, :2]


class StubNetwork:
    """A Grasp Network stand-in that always proposes one grasp with a chosen confidence.

    Its score map holds that confidence at the grasp's cell and rotation, 0 elsewhere.
    """

    config = TINY
    classes = CLASSES

    def __init__(self, confidence: float, xy=(0.45, 0.0), theta=0.3):
        self._confidence, self._xy, self._theta = confidence, xy, theta
        self.heightmaps: list[Heightmap] = []

    def Predict(self, heightmap: Heightmap) -> GraspPrediction:
        self.heightmaps.append(heightmap)
        row, column = (int(v) for v in np.round(heightmap.WorldToPixels(self._xy)[0]))
        rotation = int(round(self._theta / (np.pi / TINY.num_rotations))) % TINY.num_rotations
        scores = np.zeros((TINY.num_rotations, heightmap.size, heightmap.size))
        scores[rotation, row, column] = self._confidence
        return GraspPrediction(x=float(self._xy[0]), y=float(self._xy[1]), theta=self._theta,
                               confidence=self._confidence, rotation_index=rotation, row=row,
                               column=column, scores=scores)


# A 40 x 8 mm Cu piece at the image centre, a CuAl one beside it (well apart).
CU_PIECE = (300, 236, 333, 243, "Cu")
CUAL_PIECE = (380, 200, 413, 207, "CuAl")
