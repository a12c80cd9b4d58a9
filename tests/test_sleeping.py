"""Piece sleeping: who sleeps and wakes, and that a sleeper is locked, filtered and restored."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from diagrams.sleeping import ChooseSleepers, MakePieceSleeper
from diagrams.sorting import MakeSortingDiagram, SetSortingInitialState
from scrapsort.scenario import LoadScenario, SleepConfig

CONFIG = SleepConfig(still_time=0.2, tool_distance=0.04, piece_distance=0.01)


def _Choose(asleep, still_for, moving, centers, radii, tools=(), owners=None):
    tools = np.array(tools, float).reshape(-1, 4)
    return ChooseSleepers(asleep=np.array(asleep), still_for=np.array(still_for, float),
                          moving=np.array(moving), centers=np.array(centers, float),
                          radii=np.array(radii, float), tool_centers=tools[:, :3],
                          tool_radii=tools[:, 3], config=CONFIG,
                          tool_owners=None if owners is None else np.array(owners))


def test_a_still_piece_far_from_tools_falls_asleep_only_after_the_still_time():
    centers, radii = [[0, 0, 0], [0.2, 0, 0]], [0.02, 0.02]
    far_tool = [(0.0, 0.0, 0.5, 0.05)]
    assert _Choose([0, 0], [0.1, 0.3], [0, 0], centers, radii, far_tool).tolist() == [0, 1]


def test_a_tool_or_a_moving_neighbour_wakes_a_sleeper_and_keeps_others_awake():
    centers, radii = [[0, 0, 0], [0.045, 0, 0], [0.3, 0, 0]], [0.02, 0.02, 0.02]
    # The tool's sphere is 3 cm from piece 0's (under the 4 cm margin), far from the others.
    tool = [(0.0, 0.0, 0.07, 0.02)]
    assert _Choose([1, 1, 1], [0, 0, 0], [0, 0, 0], centers, radii, tool).tolist() == [0, 1, 1]
    # Piece 1 moves, 5 mm from piece 0 (under 1 cm): piece 0 wakes, piece 2 sleeps on.
    assert _Choose([1, 0, 1], [0, 0, 0], [0, 1, 0], centers, radii).tolist() == [0, 0, 1]
    # A still awake piece next to a mover does not fall asleep.
    assert _Choose([0, 0, 0], [1, 0, 1], [0, 1, 0], centers, radii).tolist() == [0, 0, 1]


def test_a_sleeping_tool_does_not_keep_itself_awake():
    centers, radii = [[0, 0, 0], [0.5, 0, 0]], [0.02, 0.05]
    brush = [(0.5, 0.0, 0.0, 0.05)]
    assert _Choose([0, 0], [1, 1], [0, 0], centers, radii, brush, owners=[1]).tolist() == [1, 1]
    assert _Choose([0, 0], [1, 1], [0, 0], centers, radii, brush).tolist() == [1, 0]


@pytest.fixture(scope="module")
def settled_station(tmp_path_factory):
    scenario = LoadScenario(name_or_file="small", overrides="{num_pieces: 3, random_seed: 2}")
    setup = MakeSortingDiagram(scenario, cache_dir=tmp_path_factory.mktemp("cache"))
    simulator = Simulator(setup.diagram)
    context = simulator.get_mutable_context()
    SetSortingInitialState(setup, context, scenario)
    simulator.Initialize()
    sleeper = MakePieceSleeper(setup.plant, setup.station.GetSubsystemByName("scene_graph"),
                               [piece.body_index for piece in setup.tracked_pieces],
                               scenario.sleep)
    # The planner waits for the drop to settle before it moves the arm (pile.settle_time): all
    # pieces rest by then, and a piece that came to rest last has had still_time to fall asleep.
    # (A CuAl piece with a fin wrapped around its tube rolls until about 0.9 s here.)
    while context.get_time() < scenario.pile.settle_time + scenario.sleep.still_time:
        simulator.AdvanceTo(context.get_time() + scenario.sleep.check_interval)
        sleeper.Update(context)
    return setup, simulator, context, sleeper


def test_resting_pieces_are_locked_and_their_tray_contacts_filtered(settled_station):
    setup, simulator, context, sleeper = settled_station
    plant = setup.plant
    plant_context = plant.GetMyContextFromRoot(context)
    bodies = [plant.get_body(plant.GetBodyByName("body", plant.GetModelInstanceByName(
        piece.name)).index()) for piece in setup.tracked_pieces]
    assert sleeper.asleep.all()
    assert all(body.is_locked(plant_context) for body in bodies)
    contacts = plant.get_contact_results_output_port().Eval(plant_context)
    piece_geometries = {geometry for body in bodies
                        for geometry in plant.GetCollisionGeometriesForBody(body)}
    touching = [contacts.hydroelastic_contact_info(i).contact_surface()
                for i in range(contacts.num_hydroelastic_contacts())]
    assert not [surface for surface in touching
                if {surface.id_M(), surface.id_N()} & piece_geometries]
    positions = [plant.EvalBodyPoseInWorld(plant_context, body).translation() for body in bodies]
    simulator.AdvanceTo(context.get_time() + 0.5)
    after = [plant.EvalBodyPoseInWorld(plant_context, body).translation() for body in bodies]
    np.testing.assert_array_equal(positions, after)


def test_woken_pieces_keep_resting_where_they_slept(settled_station):
    setup, simulator, context, sleeper = settled_station
    plant = setup.plant
    plant_context = plant.GetMyMutableContextFromRoot(context)
    bodies = [plant.get_body(plant.GetBodyByName("body", plant.GetModelInstanceByName(
        piece.name)).index()) for piece in setup.tracked_pieces]
    positions = np.array([plant.EvalBodyPoseInWorld(plant_context, body).translation()
                          for body in bodies])
    # Waking everyone restores the contacts: nothing falls through the tray or jumps.
    sleeper.WakeAll(context)
    assert not sleeper.asleep.any()
    assert not any(body.is_locked(plant_context) for body in bodies)
    simulator.AdvanceTo(context.get_time() + 0.5)
    after = np.array([plant.EvalBodyPoseInWorld(plant_context, body).translation()
                      for body in bodies])
    assert np.abs(after - positions).max() < 0.001


def test_an_episode_with_sleeping_pieces_sorts_every_piece(tmp_path):
    """The gripper wakes each piece before it lands on it; most of the time pieces sleep."""
    from scrapsort.episode import RunEpisode

    scenario = LoadScenario(name_or_file="small", overrides=(
        "{num_pieces: 3, random_seed: 1, sleep: {enabled: true}}"))
    summary = RunEpisode(scenario, tmp_path / "run", record_replay=False, show_progress=False,
                         cache_dir=tmp_path / "cache")
    assert summary.pieces_sorted_correctly == 3 and summary.end_reason == "workspace_empty"
    assert summary.sleeping_fraction > 0.5
