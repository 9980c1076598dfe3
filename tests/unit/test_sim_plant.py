"""The simulated board's actuator and motion capture: board methods and the driver's sim.plant.* parameters
(in-process nodes, no spin)."""

from __future__ import annotations

import dataclasses
import math
import time
import types
from pathlib import Path

import numpy as np
import pytest

from jam_controller.boards.sim import SimulatedBoard
from jam_model import ModelError
from jam_model.plant import Plant, PlantConstants
from jam_model.scene import load_scene

SCENES = Path(__file__).resolve().parents[2] / "config" / "scenes"


def settle(board, seconds):
    for _ in range(int(round(seconds / 0.01))):
        board.advance(0.01)


def test_the_board_measures_the_plant_on_the_true_pressures():
    scene = load_scene(SCENES / "arm.yaml")
    constants = PlantConstants("kinematic", scene.ogden.unit * 1.15, fiber_radius=13.5e-3)
    board = SimulatedBoard(scene, noise_std=200.0, plant=constants)
    board.apply({"seg0/f0": True, "seg1/f1": True}, -10e3, {"seg0": 8e3, "seg1": 6e3})
    settle(board, 1.0)
    truth = board.sim.true_state()
    expected = Plant(scene, constants).tips(truth.fiber_pressure, truth.chamber_pressure)["arm"]
    assert np.abs(board.true_tips()["arm"] - expected).max() == 0.0
    # The sensors are noisy (200 Pa here); the plant reads the true pressures, not the measured ones.
    noisy = dict(zip(board.chamber_names, board.read().chamber_pressure))
    assert max(abs(noisy[n] - truth.chamber_pressure[n]) for n in board.chamber_names) > 1.0


def test_a_plant_the_board_cannot_take_is_refused_and_the_old_one_stays():
    scene = load_scene(SCENES / "arm.yaml")
    board = SimulatedBoard(scene)
    before = board.plant.constants
    with pytest.raises(ModelError, match="needs segment_model equilibrium"):
        board.set_plant(dataclasses.replace(before, unjammed_stiffness=35.0))
    assert board.plant.constants == before


def test_scenes_without_an_actuator_simulate_no_tip():
    for name in ("fiber", "membrane"):
        board = SimulatedBoard(load_scene(SCENES / f"{name}.yaml"))
        assert board.plant is None and board.motion_capture is None and board.true_tips() == {}


@pytest.fixture
def driver_on(request):
    """A valve driver built in this process on a scene (request.param), publishers replaced by lists."""
    import rclpy

    from jam_controller import valve_driver_node

    context = rclpy.Context()
    rclpy.init(context=context)
    node = valve_driver_node.ValveDriver(["--ros-args", "--params-file", str(SCENES / f"{request.param}.yaml")],
                                         context=context)
    node.get_logger = lambda: types.SimpleNamespace(**{level: (lambda *a, **k: None)
                                                       for level in ("debug", "info", "warning", "error")})
    published = {}
    topics = {}
    for chain, pub in node._tip_publishers.items():
        topics[chain] = pub.topic_name
        published[chain] = []
        node._tip_publishers[chain] = types.SimpleNamespace(publish=published[chain].append)
    yield types.SimpleNamespace(node=node, published=published, topics=topics)
    node.destroy_node()
    context.try_shutdown()


def set_parameter(node, name, value):
    from rclpy.parameter import Parameter

    return node.set_parameters([Parameter(name, value=value)])[0]


@pytest.mark.parametrize("driver_on", ["arm"], indirect=True)
def test_the_plant_parameters_have_units_ranges_and_apply_at_run_time(driver_on):
    node = driver_on.node
    described = {d.name: d for d in node.describe_parameters([
        "sim.plant.segment_model", "sim.plant.ogden_unit", "sim.plant.fiber_radius", "sim.plant.length_scale",
        "sim.plant.unjammed_stiffness", "sim.plant.rate", "sim.plant.noise_std", "sim.plant.latency"])}
    assert "Pa" in described["sim.plant.ogden_unit"].description
    assert described["sim.plant.fiber_radius"].description.startswith("m;")
    assert "N/m" in described["sim.plant.unjammed_stiffness"].description
    assert described["sim.plant.noise_std"].floating_point_range[0].to_value == 0.1
    assert described["sim.plant.rate"].read_only and not described["sim.plant.ogden_unit"].read_only
    scene = node.scene
    assert node.get_parameter("sim.plant.ogden_unit").value == scene.ogden.unit      # the scene's, by default
    assert node.get_parameter("sim.plant.fiber_radius").value == 12.5e-3
    assert node.board.plant.constants == PlantConstants.of_scene(scene)

    assert set_parameter(node, "sim.plant.ogden_unit", 1.15 * scene.ogden.unit).successful
    assert set_parameter(node, "sim.plant.fiber_radius", 13.5e-3).successful
    assert node.board.plant.constants == PlantConstants("kinematic", 1.15 * scene.ogden.unit, 13.5e-3)
    refused = set_parameter(node, "sim.plant.unjammed_stiffness", 35.0)
    assert not refused.successful and "needs segment_model equilibrium" in refused.reason
    refused = set_parameter(node, "sim.plant.segment_model", "rigid")
    assert not refused.successful and "segment_model must be one of" in refused.reason
    refused = set_parameter(node, "sim.plant.ogden_unit", 5e3)
    assert not refused.successful and "burst" in refused.reason
    assert node.board.plant.constants == PlantConstants("kinematic", 1.15 * scene.ogden.unit, 13.5e-3)
    assert set_parameter(node, "sim.plant.segment_model", "equilibrium").successful
    assert set_parameter(node, "sim.plant.unjammed_stiffness", 35.0).successful
    assert node.board.plant.constants.unjammed_stiffness == 35.0
    assert set_parameter(node, "sim.plant.fiber_radius", 0.0).successful     # 0: each segment's own again
    assert node.board.plant.constants.fiber_radius is None
    assert set_parameter(node, "sim.plant.noise_std", 1e-3).successful
    assert set_parameter(node, "sim.plant.latency", 0.05).successful
    assert (node.board.motion_capture.noise_std, node.board.motion_capture.latency) == (1e-3, 0.05)
    assert not set_parameter(node, "sim.plant.noise_std", -1.0).successful
    assert node.board.motion_capture.noise_std == 1e-3


@pytest.mark.parametrize("driver_on", ["arm"], indirect=True)
def test_the_driver_publishes_the_measured_tip_in_the_scene_frame_after_the_latency(driver_on):
    node = driver_on.node
    assert driver_on.topics == {"arm": "/jam/tip_pose_measured"}
    node.on_tip_timer()
    assert driver_on.published["arm"] == []                  # held back for the latency
    time.sleep(node.board.motion_capture.latency + 0.002)
    node.on_tip_timer()
    [msg] = driver_on.published["arm"]
    assert msg.header.frame_id == "jam_base"
    stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
    assert abs(stamp - time.time()) < 1.0
    true = node.board.true_tips()["arm"][:3, 3]                     # vented and idle: straight up
    measured = np.array([msg.pose.position.x, msg.pose.position.y, msg.pose.position.z])
    assert np.linalg.norm(measured - true) < 6 * 2e-4 * math.sqrt(3)
    assert np.linalg.norm(measured - true) > 0.0                    # noisy, 0.2 mm per axis by default
    assert msg.pose.orientation.w == pytest.approx(1.0)


@pytest.mark.parametrize("driver_on", ["gripper"], indirect=True)
def test_with_several_chains_each_tip_has_its_topic(driver_on):
    assert driver_on.topics == {f"finger{k}": f"/jam/tip_pose_measured/finger{k}" for k in range(3)}
    node = driver_on.node
    node.board.motion_capture.latency = 0.0
    node.on_tip_timer()
    assert all(len(v) == 1 for v in driver_on.published.values())


@pytest.mark.parametrize("driver_on", ["fiber"], indirect=True)
def test_a_scene_without_an_actuator_declares_no_plant(driver_on):
    assert driver_on.topics == {}
    assert not driver_on.node.has_parameter("sim.plant.ogden_unit")


@pytest.mark.parametrize("driver_on", ["arm"], indirect=True)
def test_the_tip_can_be_published_in_a_shifted_and_turned_mocap_frame(driver_on):
    from jam_model.motion_capture import mocap_frame

    node = driver_on.node
    described = {d.name: d for d in node.describe_parameters(["sim.mocap.offset", "sim.mocap.yaw",
                                                               "sim.mocap.frame_id"])}
    assert described["sim.mocap.offset"].description.startswith("m;")
    assert described["sim.mocap.yaw"].description.startswith("rad;")
    assert described["sim.mocap.yaw"].floating_point_range[0].to_value == pytest.approx(math.pi)
    assert np.array_equal(node.board.motion_capture.frame, np.eye(4))        # by default: the base frame
    assert set_parameter(node, "sim.mocap.offset", [0.3, -0.2, 0.05]).successful
    assert set_parameter(node, "sim.mocap.yaw", math.radians(30.0)).successful
    assert set_parameter(node, "sim.mocap.frame_id", "world").successful
    assert np.allclose(node.board.motion_capture.frame, mocap_frame((0.3, -0.2, 0.05), math.radians(30.0)))
    refused = set_parameter(node, "sim.mocap.offset", [0.0, 0.0, 11.0])
    assert not refused.successful and "[-10, 10] m" in refused.reason
    assert not set_parameter(node, "sim.mocap.offset", [0.0, 0.0]).successful
    assert not set_parameter(node, "sim.mocap.yaw", 4.0).successful
    node.board.motion_capture.latency = 0.0
    node.board.motion_capture.noise_std = 0.0
    node.on_tip_timer()
    [msg] = driver_on.published["arm"]
    assert msg.header.frame_id == "world"
    true = node.board.true_tips()["arm"][:3, 3]
    expected = mocap_frame((0.3, -0.2, 0.05), math.radians(30.0))[:3, :3] @ true + [0.3, -0.2, 0.05]
    assert [msg.pose.position.x, msg.pose.position.y, msg.pose.position.z] == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("driver_on", ["omni"], indirect=True)
def test_the_plant_lock_lengths_parameter_switches_tracking_at_run_time(driver_on):
    node = driver_on.node
    [described] = node.describe_parameters(["sim.plant.lock_lengths"])
    assert "rest" in described.description and "tracked" in described.description
    assert node.get_parameter("sim.plant.lock_lengths").value == "rest"
    assert not node.board.plant.tracks_locks
    refused = set_parameter(node, "sim.plant.lock_lengths", "soft")
    assert not refused.successful and "lock_lengths must be one of" in refused.reason
    assert set_parameter(node, "sim.plant.lock_lengths", "tracked").successful
    assert node.board.plant.tracks_locks
    node.board.apply({"seg0/f3": True}, -10e3, {"seg0": 0.0})
    settle(node.board, 0.2)
    assert node.board.plant.locks.stretch("seg0/f3") == pytest.approx(1.0, abs=1e-12)
