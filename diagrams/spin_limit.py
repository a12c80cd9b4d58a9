"""A limit on how fast a scrap piece may spin, applied between simulation steps.

Drake's discrete step treats a free body's gyroscopic term explicitly. A light, slender piece
that a contact kicks into a fast spin (squeezed out between the pads, or hitting a bin wall at
speed) then gains angular speed step after step in free flight, without any contact, until the
state is no longer finite: in one default-scenario episode a piece kicked to 275 rad/s reached
8000 rad/s within 0.08 s of flight and the simulation stopped. Game physics engines meet the
same instability with a cap on angular speed (PhysX's ``maxAngularVelocity``); this module does
the same for the pieces: where a piece spins faster than the limit, its angular velocity is
scaled down to the limit, its direction and the linear velocity unchanged. A 5 cm piece at the
default 100 rad/s moves its ends at 2.5 m/s, faster than anything in the station moves it, so
ordinary motion is never touched. Every intervention is counted for the episode's summary.

A piece flung off the table falls without end (nothing is below it); it has left the station
for good, so once it is ``LOST_DEPTH`` below the world origin it is locked where it is.
"""

import numpy as np
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import Context

# How far below the world origin (the floor under the table) a piece counts as lost, m.
LOST_DEPTH = 1.0


class SpinLimiter:
    """Caps the pieces' angular speed and locks lost pieces; call ``Apply`` between
    ``AdvanceTo`` calls."""

    def __init__(self, plant: MultibodyPlant, body_indices: list[int],
                 max_angular_speed: float):
        self._plant = plant
        self._bodies = [plant.get_body(BodyIndex(index)) for index in body_indices]
        self._max_angular_speed = max_angular_speed
        self.interventions = 0
        self.fastest_spin = 0.0  # The highest angular speed found, rad/s.

    def Apply(self, root_context: Context) -> int:
        """Limits every piece's spin; returns how many pieces were slowed."""
        if self._max_angular_speed <= 0.0:
            return 0
        # Read through the const context; ask for the mutable one (which marks every cached
        # result of the plant's state stale) only for a piece that needs changing.
        context = self._plant.GetMyContextFromRoot(root_context)
        slowed = 0
        for body in self._bodies:
            if body.is_locked(context):
                continue
            if body.EvalPoseInWorld(context).translation()[2] < -LOST_DEPTH:
                body.Lock(self._plant.GetMyMutableContextFromRoot(root_context))
                continue
            V_WB = body.EvalSpatialVelocityInWorld(context)
            w_WB = V_WB.rotational()
            speed = float(np.linalg.norm(w_WB))
            self.fastest_spin = max(self.fastest_spin, speed)
            if not speed > self._max_angular_speed:
                continue
            self._plant.SetFreeBodySpatialVelocity(
                self._plant.GetMyMutableContextFromRoot(root_context), body,
                SpatialVelocity(w_WB * (self._max_angular_speed / speed), V_WB.translational()))
            slowed += 1
        self.interventions += slowed
        return slowed
