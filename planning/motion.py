"""End-effector motion plans: timed tcp pose waypoints and pad openings, as trajectories.

A plan is built segment by segment (move, hold, set opening) and becomes a ``PiecewisePose``
for the tcp (smooth start-stop cubic position, slerped orientation) and a zero-order-hold
trajectory for the gripper's commanded opening. Named phases mark the segments the planner
watches (closing, lifting, ...).
"""

import dataclasses

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.trajectories import (
    PiecewisePolynomial,
    PiecewisePose,
    PiecewiseQuaternionSlerp,
)


def TopDownGripperPose(x: float, y: float, z: float, theta: float) -> RigidTransform:
    """The tcp pose X_WT pointing straight down with the pads' closing axis along theta.

    The gripper's approach axis z_T points along -z of the world; its closing axis y_T is
    (cos theta, sin theta, 0).
    """
    R_WT = RotationMatrix.MakeZRotation(theta + np.pi / 2) @ RotationMatrix.MakeXRotation(np.pi)
    return RigidTransform(R_WT, [x, y, z])


def ClosingAxisAngle(X_WT: RigidTransform) -> float:
    """The world angle of the pads' closing axis of a tcp pose."""
    y_axis = X_WT.rotation().matrix()[:, 1]
    return float(np.arctan2(y_axis[1], y_axis[0]))


def NearestEquivalentAngle(theta: float, reference: float, period: float = np.pi) -> float:
    """theta shifted by whole periods to lie within half a period of reference."""
    return reference + (theta - reference + period / 2) % period - period / 2


@dataclasses.dataclass(frozen=True)
class MotionPlan:
    """A timed plan for the tcp and the pads."""

    X_WT: PiecewisePose
    opening: PiecewisePolynomial
    phases: dict[str, tuple[float, float]]  # Phase name -> (start time, end time).

    @property
    def start_time(self) -> float:
        return self.X_WT.start_time()

    @property
    def end_time(self) -> float:
        return self.X_WT.end_time()

    def PoseAt(self, time: float) -> RigidTransform:
        return self.X_WT.GetPose(float(np.clip(time, self.start_time, self.end_time)))

    def OpeningAt(self, time: float) -> float:
        clipped = float(np.clip(time, self.opening.start_time(), self.opening.end_time()))
        return float(self.opening.value(clipped)[0, 0])


class MotionBuilder:
    """Builds a MotionPlan from consecutive segments, starting at a given pose and opening."""

    def __init__(self, start_time: float, X_WT_start: RigidTransform, opening: float):
        self._times = [start_time]
        self._poses = [X_WT_start]
        self._opening_times = [start_time]
        self._openings = [opening]
        self._phases: dict[str, tuple[float, float]] = {}

    @property
    def time(self) -> float:
        return self._times[-1]

    @property
    def pose(self) -> RigidTransform:
        return self._poses[-1]

    def MoveTo(self, X_WT: RigidTransform, duration: float, phase: str | None = None) -> None:
        """Moves the tcp to X_WT in ``duration`` seconds, starting and ending at rest."""
        start = self.time
        self._times.append(start + duration)
        self._poses.append(X_WT)
        if phase is not None:
            self._phases[phase] = (start, start + duration)

    def Hold(self, duration: float, phase: str | None = None) -> None:
        self.MoveTo(self.pose, duration, phase)

    def MarkPhase(self, phase: str, start_time: float) -> None:
        """Names the segments from ``start_time`` to now as one phase."""
        self._phases[phase] = (start_time, self.time)

    def SetOpening(self, opening: float) -> None:
        """Commands the pads to this opening from the current time on."""
        if self._opening_times[-1] == self.time:
            self._openings[-1] = opening
        else:
            self._opening_times.append(self.time)
            self._openings.append(opening)

    def Build(self) -> MotionPlan:
        times = np.array(self._times)
        positions = np.array([X.translation() for X in self._poses]).T
        position = PiecewisePolynomial.CubicHermite(times, positions, np.zeros_like(positions))
        orientation = PiecewiseQuaternionSlerp(
            list(times), [X.rotation() for X in self._poses]
        )
        opening_times = list(self._opening_times) + [max(self.time, self._opening_times[-1])
                                                     + 1e-3]
        openings = list(self._openings) + [self._openings[-1]]
        opening = PiecewisePolynomial.ZeroOrderHold(opening_times, np.array([openings]))
        return MotionPlan(
            X_WT=PiecewisePose(position, orientation), opening=opening,
            phases=dict(self._phases),
        )
