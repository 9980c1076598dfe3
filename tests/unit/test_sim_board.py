"""The simulated board behind the ValveBoard interface, without ROS."""

from __future__ import annotations

import pytest

from jam_controller.boards.sim import SimulatedBoard
from jam_model import ModelError
from jam_model.channels import fiber_channel
from jam_model.scene import default_scene, load_scene

from pathlib import Path

SCENES = Path(__file__).resolve().parents[2] / "config" / "scenes"


def settle(board, seconds=1.0):
    for _ in range(int(seconds / 0.01)):
        board.advance(0.01)
    return board.read()


def test_channels_are_the_scene_channels():
    for name in ("omni", "arm", "gripper", "membrane", "fiber"):
        scene = load_scene(SCENES / f"{name}.yaml")
        board = SimulatedBoard(scene, noise_std=0.0)
        assert board.fiber_names == scene.fiber_names
        assert board.chamber_names == scene.chamber_names


def test_a_command_is_applied_and_measured():
    board = SimulatedBoard(default_scene(), noise_std=0.0)
    board.apply({"seg0/f3": True}, -10e3, {"seg0": 8e3})
    reading = settle(board)
    assert reading.fiber_open == tuple(j == 3 for j in range(8))
    assert reading.fiber_pressure[3] == pytest.approx(-10e3, abs=100)
    assert reading.chamber_pressure[0] == pytest.approx(8e3, abs=50)
    assert reading.chamber_setpoint[0] == 8e3


def test_a_command_the_board_refuses_changes_nothing():
    board = SimulatedBoard(default_scene(), noise_std=0.0, supply_pressure=20e3)
    with pytest.raises(ModelError, match="supply_pressure"):
        board.apply({"seg0/f0": True}, -10e3, {"seg0": 25e3})
    reading = settle(board, 0.2)
    assert not any(reading.fiber_open) and reading.chamber_setpoint[0] == 0.0


def test_vent_opens_everything_to_atmosphere():
    board = SimulatedBoard(default_scene(), noise_std=0.0)
    board.apply({fiber_channel("seg0", j): True for j in range(8)}, -10e3, {"seg0": 10e3})
    settle(board, 0.5)
    board.vent()
    reading = settle(board, 2.0)
    assert not any(reading.fiber_open)
    assert all(abs(p) < 200 for p in reading.fiber_pressure)
    assert reading.chamber_pressure[0] < 500


def test_injected_faults_are_reported():
    board = SimulatedBoard(default_scene(), leak_channel="seg0", stuck_channel="seg0/f2", stuck_mode="vent")
    faults = " | ".join(board.read().faults)
    assert "leak on seg0" in faults and "seg0/f2 stuck" in faults
