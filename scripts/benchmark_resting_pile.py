"""Real-time factor of the station with the arm idle while a dropped pile settles and rests.

    python scripts/benchmark_resting_pile.py [--set YAML]

Builds the default scenario's station (20 pieces as a pile), holds the arm at home, simulates
2 s (settling) and 2 more (resting) and prints the real-time factor of each and the contact
surfaces at the end. ``--set "{plant_config: {contact_surface_representation: polygon}}"``
compares contact options; ``--sleep`` lets resting pieces (and the brush) sleep during the
resting phase (diagrams/sleeping.py, checked every 20 ms as in an episode).
"""

import argparse
import sys
import time

from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from diagrams.sleeping import MakePieceSleeper
from diagrams.sorting import GenerateScenarioPieces
from diagrams.station import MakeSortingStation, SetStationInitialState
from scrapsort.scenario import LoadScenario


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--set", help="YAML overrides of scenario fields")
    parser.add_argument("--sleep", action="store_true", help="let resting pieces sleep")
    arguments = parser.parse_args()
    scenario = LoadScenario(name_or_file="default", overrides=arguments.set)
    builder = DiagramBuilder()
    pieces = GenerateScenarioPieces(scenario)
    station = builder.AddSystem(MakeSortingStation(scenario, pieces=pieces))
    builder.ExportInput(station.GetInputPort("ur5.position_commanded"), "q")
    builder.ExportInput(station.GetInputPort("gripper.command"), "opening")
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    SetStationInitialState(station, context, scenario)
    diagram.GetInputPort("q").FixValue(context, scenario.arm.home_positions)
    diagram.GetInputPort("opening").FixValue(context, [scenario.motion.pregrasp_opening])
    simulator.Initialize()
    plant = station.GetSubsystemByName("plant")
    sleeper = MakePieceSleeper(
        plant, station.GetSubsystemByName("scene_graph"),
        [int(plant.GetBodyByName("body", plant.GetModelInstanceByName(piece.model_name)).index())
         for piece in pieces], scenario.sleep)
    for label, end in (("settling", 2.0), ("resting", 4.0)):
        started = time.perf_counter()
        while context.get_time() < end:
            simulator.AdvanceTo(min(end, context.get_time() + scenario.sleep.check_interval))
            if arguments.sleep and label == "resting":
                sleeper.Update(context)
        print(f"{label}: real-time factor {2.0 / (time.perf_counter() - started):.2f}")
    if arguments.sleep:
        print(f"asleep at the end: {int(sleeper.asleep.sum())} of {len(sleeper.asleep)} "
              "(pieces and brush)")
    contacts = station.GetOutputPort("contact_results").Eval(
        station.GetMyContextFromRoot(context))
    faces = sum(contacts.hydroelastic_contact_info(i).contact_surface().num_faces()
                for i in range(contacts.num_hydroelastic_contacts()))
    print(f"hydroelastic surfaces {contacts.num_hydroelastic_contacts()}, faces {faces}, "
          f"point contacts {contacts.num_point_pair_contacts()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
