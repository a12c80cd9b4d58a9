"""The spin limit: fast-spinning pieces are slowed to the limit, lost pieces are locked."""

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import SpatialInertia, UnitInertia
from pydrake.systems.framework import DiagramBuilder

from diagrams.spin_limit import LOST_DEPTH, SpinLimiter


def _TwoFreeRods():
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=0.004)
    assert isinstance(_, SceneGraph)
    # Slender rods, 5 cm x 1 cm: the shape the gyroscopic instability picks on.
    inertia = SpatialInertia(0.02, np.zeros(3), UnitInertia.SolidBox(0.05, 0.01, 0.01))
    bodies = [plant.AddRigidBody(f"rod{i}", inertia) for i in range(2)]
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    return diagram, plant, bodies, context


def test_a_fast_spin_is_cut_to_the_limit_and_slow_ones_are_untouched():
    _, plant, bodies, context = _TwoFreeRods()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    fast = SpatialVelocity([300.0, 0.0, 400.0], [1.0, 2.0, 0.5])
    slow = SpatialVelocity([0.0, 50.0, 0.0], [0.1, 0.0, 0.0])
    plant.SetFreeBodySpatialVelocity(plant_context, bodies[0], fast)
    plant.SetFreeBodySpatialVelocity(plant_context, bodies[1], slow)
    limiter = SpinLimiter(plant, [int(body.index()) for body in bodies], 100.0)
    assert limiter.Apply(context) == 1
    V_fast = bodies[0].EvalSpatialVelocityInWorld(plant_context)
    np.testing.assert_allclose(V_fast.rotational(), [60.0, 0.0, 80.0])  # Same axis, 100 rad/s.
    np.testing.assert_allclose(V_fast.translational(), [1.0, 2.0, 0.5])
    V_slow = bodies[1].EvalSpatialVelocityInWorld(plant_context)
    np.testing.assert_allclose(V_slow.get_coeffs(), slow.get_coeffs())
    assert limiter.interventions == 1 and limiter.fastest_spin == 500.0
    assert limiter.Apply(context) == 0  # Nothing left to cut.


def test_a_piece_fallen_far_below_the_table_is_locked_and_zero_means_no_limit():
    _, plant, bodies, context = _TwoFreeRods()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetFreeBodyPose(plant_context, bodies[0], RigidTransform([0, 0, -LOST_DEPTH - 0.1]))
    plant.SetFreeBodySpatialVelocity(plant_context, bodies[0],
                                     SpatialVelocity([500, 0, 0], [0, 0, -9]))
    SpinLimiter(plant, [int(body.index()) for body in bodies], 100.0).Apply(context)
    assert bodies[0].is_locked(plant_context) and not bodies[1].is_locked(plant_context)
    plant.SetFreeBodySpatialVelocity(plant_context, bodies[1],
                                     SpatialVelocity([500, 0, 0], [0, 0, 0]))
    assert SpinLimiter(plant, [int(bodies[1].index())], 0.0).Apply(context) == 0
    assert np.linalg.norm(bodies[1].EvalSpatialVelocityInWorld(plant_context).rotational()) == 500
