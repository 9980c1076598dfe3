"""board:=modbus against pymodbus's own server with the simulated pneumatics behind it
(jam_controller.boards.modbus_device), in-process, on 127.0.0.1: commands, vents, refusals,
a lost and returning device, a map the device does not have. Every wait is bounded."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from jam_controller.boards.modbus import ModbusBoard
from jam_controller.boards.modbus_device import SimulatedModbusDevice
from jam_controller.boards.modbus_map import RegisterMap, load_map_file
from jam_controller.faults import FaultCode
from jam_model.node_tools import ConfigurationError
from jam_model.scene import load_scene

CONFIG = Path(__file__).resolve().parents[2] / "config"
OMNI = load_scene(CONFIG / "scenes" / "omni.yaml")
MAP = load_map_file(CONFIG / "boards" / "modbus-omni.yaml", OMNI)


def until(predicate, timeout, what):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.01)
    raise AssertionError(f"within {timeout} s: {what}")


@pytest.fixture
def device():
    dev = SimulatedModbusDevice(OMNI, MAP, noise_std=0.0).start()
    yield dev
    dev.stop()


@pytest.fixture
def board(device):
    b = ModbusBoard(OMNI, register_map=MAP, port=device.port, connect_timeout=3.0)
    b.open()
    yield b
    b.close()


def codes(reading):
    return {f.code for f in reading.faults}


def test_a_command_is_written_acknowledged_and_measured_back(board, device):
    first = board.read()
    assert first.connected and first.session == 1 and first.acked_sequence == 0
    assert first.fiber_open == (False,) * 8 and device.coils[MAP.vent_coil]       # the session starts vented
    board.apply({n: n == "seg0/f1" for n in OMNI.fiber_names}, -10e3, {"seg0": 8e3}, sequence=5)
    r = until(lambda: (lambda r: r if r.acked_sequence == 5 and abs(r.chamber_pressure[0] - 8e3) < 100 and
                       r.fiber_pressure[1] < -9e3 else None)(board.read()), 5, "chamber at 8 kPa, fiber 1 at vacuum")
    assert r.fiber_open == tuple(j == 1 for j in range(8)) and r.chamber_setpoint == (8e3,)
    assert not device.coils[MAP.vent_coil] and device.holding[1] == 1000          # vacuum regulator at -10 kPa
    assert r.stamp is not None and abs(r.stamp - time.time()) < 1.0 and not r.faults


def test_a_vent_writes_the_safe_state_and_sets_the_vent_coil(board, device):
    board.apply({n: True for n in OMNI.fiber_names}, None, {"seg0": 5e3}, sequence=3)
    until(lambda: board.read().acked_sequence == 3, 5, "command 3 acknowledged")
    board.vent(4)
    r = until(lambda: (lambda r: r if r.acked_sequence == 4 else None)(board.read()), 5, "vent 4 acknowledged")
    assert r.fiber_open == (False,) * 8 and r.chamber_setpoint == (0.0,) and device.coils[MAP.vent_coil]


def test_a_value_the_device_refuses_is_a_board_refused_fault_and_nothing_is_acknowledged(board, device):
    # 60 kPa fits the register (the driver's own check against pressure_max is not in this test)
    # but is above the device's 50 kPa supply: the device answers ILLEGAL_VALUE.
    board.apply({"seg0/f0": True}, None, {"seg0": 60e3}, sequence=9)
    r = until(lambda: (lambda r: r if FaultCode.BOARD_REFUSED in codes(r) else None)(board.read()), 5,
              "a BOARD_REFUSED fault")
    assert r.acked_sequence != 9 and device.refused >= 1
    assert "refused command 9" in " ".join(r.faults) and "ILLEGAL_VALUE" in " ".join(r.faults)


def test_a_lost_device_is_link_down_and_a_returning_one_a_new_session_in_the_safe_state(board, device):
    board.apply({"seg0/f2": True}, None, {"seg0": 6e3}, sequence=2)
    until(lambda: board.read().acked_sequence == 2, 5, "command 2 acknowledged")
    device.stop()
    r = until(lambda: (lambda r: r if not r.connected else None)(board.read()), 5, "the link down")
    assert FaultCode.LINK_DOWN in codes(r) and r.acked_sequence == 0
    from jam_controller.boards.base import BoardUnavailable

    with pytest.raises(BoardUnavailable):
        board.apply({"seg0/f2": True}, None, {}, sequence=3)
    again = SimulatedModbusDevice(OMNI, MAP, port=device.port, noise_std=0.0).start()
    try:
        r = until(lambda: (lambda r: r if r.connected else None)(board.read()), 5, "the link back")
        assert r.session == 2 and r.acked_sequence == 0 and r.fiber_open == (False,) * 8
        assert board.link_values()["reconnects"] == 1
    finally:
        again.stop()


def test_a_device_without_a_mapped_register_stops_configure_with_the_address(device):
    values = MAP.to_parameters()
    values["supply_pressure_register"] = 40          # the device's input registers end at 9
    bigger = RegisterMap.from_parameters(values, fiber_names=OMNI.fiber_names, chamber_names=OMNI.chamber_names,
                                         pressure_max=OMNI.pressure_max, vacuum_pressure=OMNI.vacuum_pressure)
    board = ModbusBoard(OMNI, register_map=bigger, port=device.port, connect_timeout=3.0)
    with pytest.raises(ConfigurationError) as err:
        board.open()
    assert "does not fit the register map" in str(err.value) and "input registers 40..40" in str(err.value)


def test_no_device_at_all_fails_configure_within_the_connect_timeout():
    from jam_controller.boards.modbus_device import free_port

    board = ModbusBoard(OMNI, register_map=MAP, port=free_port(), connect_timeout=0.5)
    t0 = time.monotonic()
    with pytest.raises(ConfigurationError, match="no answer from the Modbus device"):
        board.open()
    assert time.monotonic() - t0 < 3.0


def test_an_rtu_port_that_does_not_exist_fails_configure_naming_the_port(tmp_path):
    board = ModbusBoard(OMNI, register_map=MAP, transport="rtu", serial_port=str(tmp_path / "no-such-tty"),
                        connect_timeout=0.5)
    with pytest.raises(ConfigurationError, match="no-such-tty .RTU, 19200 bit/s, E1."):
        board.open()
