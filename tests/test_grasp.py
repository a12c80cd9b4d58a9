"""One grasp primitive on one piece: the pads close on it, hold it through the lift, and it ends
in its bin."""

import numpy as np
from pydrake.systems.analysis import Simulator

from diagrams.sorting import MakeSortingDiagram, SetSortingInitialState
from planning.judge import PiecePositions
from planning.planner import Mode
from scrapsort.scenario import LoadScenario


def test_one_grasp_puts_one_piece_in_its_bin(tmp_path):
    scenario = LoadScenario(name_or_file="small",
                            overrides="{num_pieces: 1, random_seed: 2}")
    setup = MakeSortingDiagram(scenario, cache_dir=tmp_path)
    simulator = Simulator(setup.diagram)
    context = simulator.get_mutable_context()
    SetSortingInitialState(setup, context, scenario)
    planner_context = setup.planner.GetMyContextFromRoot(context)
    station_context = setup.station.GetMyContextFromRoot(context)
    (piece,) = setup.tracked_pieces
    lifted_height = None
    while not setup.planner.GetPlannerState(planner_context).records:
        simulator.AdvanceTo(context.get_time() + 0.1)
        state = setup.planner.GetPlannerState(planner_context)
        if state.mode == Mode.EXECUTING and lifted_height is None:
            lift = state.plan.phases["lift"]
            if context.get_time() >= lift[1]:
                poses = setup.station.GetOutputPort("body_poses").Eval(station_context)
                lifted_height = PiecePositions(poses, [piece])[0, 2]
        assert context.get_time() < 20.0
    (record,) = setup.planner.GetPlannerState(planner_context).records
    assert record.action_type == "grasp"
    # The pads closed on the piece (not on each other) and still held it after the lift.
    assert record.width_at_close > 0.003
    assert record.width_after_lift > 1e-4  # Empty pads close to exactly 0.
    assert record.peak_finger_contact_force > 5.0
    assert lifted_height is not None and lifted_height > 0.15
    assert record.outcome == "sorted_correctly"
    poses = setup.station.GetOutputPort("body_poses").Eval(station_context)
    p_bin = [b.center for b in scenario.bins if b.piece_class == piece.piece_class][0]
    p_piece = PiecePositions(poses, [piece])[0]
    assert np.linalg.norm(p_piece[:2] - np.array(p_bin)) < 0.08
