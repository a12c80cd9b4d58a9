"""The station diagram: its ports, the camera, the servos and the models' agreed constants."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from diagrams.sorting import GenerateScenarioPieces
from diagrams.station import MakeSortingStation, SetStationInitialState
from planning.differential_ik import GripperTcpOffset
from planning.primitives import FINGERTIP_BEYOND_TCP
from scrapsort.scenario import LoadScenario


@pytest.fixture(scope="module")
def station(tmp_path_factory):
    scenario = LoadScenario(name_or_file="small", overrides="{num_pieces: 3}")
    pieces = GenerateScenarioPieces(scenario, tmp_path_factory.mktemp("cache"))
    diagram = MakeSortingStation(scenario, pieces=pieces)
    return scenario, pieces, diagram


def _FixedContext(scenario, diagram, opening=0.08):
    context = diagram.CreateDefaultContext()
    SetStationInitialState(diagram, context, scenario)
    diagram.GetInputPort("ur5.position_commanded").FixValue(context, scenario.arm.home_positions)
    diagram.GetInputPort("gripper.command").FixValue(context, [opening])
    return context


def test_station_exports_named_ports(station):
    _, _, diagram = station
    for name in ("ur5.position_commanded", "gripper.command"):
        assert diagram.HasInputPort(name)
    for name in ("ur5.position_measured", "ur5.state_estimated", "gripper.width",
                 "camera.rgb_image", "camera.depth_image", "camera.label_image", "body_poses",
                 "contact_results", "query_object"):
        assert diagram.HasOutputPort(name)


def test_camera_sees_every_piece_with_its_body_label(station):
    scenario, pieces, diagram = station
    context = _FixedContext(scenario, diagram)
    Simulator(diagram, context).AdvanceTo(1.0)
    rgb = diagram.GetOutputPort("camera.rgb_image").Eval(context)
    depth = diagram.GetOutputPort("camera.depth_image").Eval(context)
    label = np.asarray(diagram.GetOutputPort("camera.label_image").Eval(context).data)
    assert (rgb.width(), rgb.height()) == (scenario.camera.width, scenario.camera.height)
    assert (depth.width(), depth.height()) == (scenario.camera.width, scenario.camera.height)
    plant = diagram.GetSubsystemByName("plant")
    for piece in pieces:
        body = plant.GetBodyByName("body", plant.GetModelInstanceByName(piece.model_name))
        assert (label == int(body.index())).sum() > 50
    # The tray floor is about 0.77 m below the camera.
    floor_depth = float(np.median(np.asarray(depth.data)[200:280, 280:360]))
    expected = scenario.camera.position[2] - scenario.tray.floor_thickness
    assert floor_depth == pytest.approx(expected, abs=0.01)


def test_arm_holds_home_and_gripper_reaches_commanded_opening(station):
    scenario, _, diagram = station
    context = _FixedContext(scenario, diagram, opening=0.03)
    Simulator(diagram, context).AdvanceTo(1.0)
    q = diagram.GetOutputPort("ur5.position_measured").Eval(context)
    np.testing.assert_allclose(q, scenario.arm.home_positions, atol=1e-4)
    width = diagram.GetOutputPort("gripper.width").Eval(context)[0]
    assert width == pytest.approx(0.03, abs=1e-3)


def test_fingertip_constant_matches_gripper_model():
    # Pads end 0.155 m from the mounting face; the tcp frame is their middle.
    assert GripperTcpOffset().translation()[2] + FINGERTIP_BEYOND_TCP == pytest.approx(0.155)
