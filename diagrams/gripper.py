"""The 2F-85's controller: a speed-limited position servo with a force limit.

The real gripper takes a target opening and moves its pads towards it at a set speed until the
target is reached or the pads meet the set force. Here the servo's setpoint ramps towards the
command at the configured speed; the plant's implicit PD actuator (whose effort limit is set from
the grip force) does the rest, so the pads stop on a piece and squeeze it with the limit force.
"""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

# The pads' opening is the sum of the two finger joints, each of which is half of it.
MAXIMUM_OPENING = 0.085


class GripperController(LeafSystem):
    """Ramps the pad opening setpoint towards the commanded opening.

    Input ports:
        command: the target opening between the pads, m (clamped to 0 .. 0.085).
    Output ports:
        desired_state: [q, v] of the driving finger joint (half of the opening and its rate).
    """

    def __init__(self, *, speed: float, period: float, initial_opening: float):
        super().__init__()
        self._speed = speed
        self._period = period
        self._command = self.DeclareVectorInputPort("command", 1)
        self._setpoint_index = self.DeclareDiscreteState(
            np.array([initial_opening, 0.0])
        )
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._UpdateSetpoint)
        self.DeclareVectorOutputPort(
            "desired_state", 2, self._CalcDesiredState,
            prerequisites_of_calc={self.xd_ticket()},
        )

    def _UpdateSetpoint(self, context, discrete_state) -> None:
        target = float(np.clip(self._command.Eval(context)[0], 0.0, MAXIMUM_OPENING))
        opening = context.get_discrete_state(self._setpoint_index).GetAtIndex(0)
        step = np.clip(target - opening, -self._speed * self._period, self._speed * self._period)
        rate = step / self._period
        discrete_state.get_mutable_vector(self._setpoint_index).SetFromVector(
            [opening + step, rate]
        )

    def _CalcDesiredState(self, context, output: BasicVector) -> None:
        opening, rate = context.get_discrete_state(self._setpoint_index).value()
        output.SetFromVector([opening / 2, rate / 2])
