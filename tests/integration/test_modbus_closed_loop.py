"""board:=modbus in the closed loop: valve_driver and model as processes, the driver on Modbus TCP
to pymodbus's own server in this test process (127.0.0.1, a free port) with the simulated
pneumatics of board:=sim behind it, advancing in real time (jam_controller.boards.modbus_device),
through the example register map config/boards/modbus-omni.yaml."""

from __future__ import annotations

import pytest

from harness import SCENES, wait_for

import test_closed_loop as closed_loop

pytestmark = pytest.mark.integration

CONFIG = SCENES.parent
OMNI = ["--ros-args", "--params-file", str(SCENES / "omni.yaml")]


# The unchanged closed-loop tests, with the valve_driver on board:=modbus.
def test_modbus_command_settles_and_is_echoed(modbus_launch, client):
    closed_loop.test_command_settles_and_is_echoed(modbus_launch, client)


def test_modbus_jamming_fiber_k_bends_toward_it_and_matches_the_library(modbus_launch, client):
    closed_loop.test_jamming_fiber_k_bends_toward_it_and_matches_the_library(modbus_launch, client)


def test_a_bad_register_map_stops_the_driver_with_one_fatal_line(launch, tmp_path):
    bad = tmp_path / "bad-map.yaml"
    bad.write_text((CONFIG / "boards" / "modbus-omni.yaml").read_text()
                   .replace("fiber_coils: [0, 1, 2, 3, 4, 5, 6, 7]", "fiber_coils: [0, 1, 2, 3, 4, 5, 6, 6]"))
    driver = launch("jam_controller", "valve_driver", *OMNI, "--params-file", str(bad))
    assert driver.wait_exit(30) == 2
    log = driver.log()
    fatal = [line for line in log.splitlines() if "[FATAL]" in line]
    assert len(fatal) == 1 and "register map" in fatal[0] and "coil addresses [6] are used twice" in fatal[0], log
    assert "Traceback" not in log


def test_a_modbus_driver_stops_cleanly_and_leaves_the_device_vented(modbus_launch, client):
    from jam_interfaces.msg import ValveState

    driver = modbus_launch("jam_controller", "valve_driver", *OMNI)
    states = client.collect(ValveState, "valve_state")
    wait_for(lambda: states, 30, "valve_state from the driver")
    pub = client.publisher(type(closed_loop.command(0)), "valve_command")
    client.wait_for_subscribers(pub)
    client.heartbeat(pub).publish(closed_loop.command(3, jammed=(2,), pressure=6e3))
    wait_for(lambda: [s for s in list(states) if s.last_sequence == 3 and s.chamber_pressure[0] > 5e3], 10,
             "command 3 applied and the chamber above 5 kPa")
    device = modbus_launch.devices[0]
    assert not device.coils[8] and device.coils[2]       # vent coil 0 and fiber 2 to vacuum while it runs
    assert driver.stop() == 0
    log = driver.log()
    assert "every channel vented" in log and "Traceback" not in log, log
    # The driver wrote the safe state and the vent coil on its way out.
    assert device.coils[8] and not any(device.coils[j] for j in range(8)) and device.holding[0] == 0


def test_a_device_that_vents_by_itself_stays_vented_while_the_heartbeat_goes_on(modbus_launch, client):
    """The device's own vent (its vent coil set, as an e-stop does) is a board-side vent: the driver
    reports it (vented, the BOARD_SIDE_VENT code) and the planner's heartbeat of the held command does not undo
    it for two watchdog periods; a new command does."""
    import time

    from jam_controller.boards.modbus import BOARD_SIDE_VENT
    from jam_controller.fault_wire import CODE_OF
    from jam_interfaces.msg import ValveState

    board_side_vent = CODE_OF[BOARD_SIDE_VENT]
    driver = modbus_launch("jam_controller", "valve_driver", *OMNI)
    states = client.collect(ValveState, "valve_state")
    wait_for(lambda: states, 30, "valve_state from the driver")
    pub = client.publisher(type(closed_loop.command(0)), "valve_command")
    client.wait_for_subscribers(pub)
    heartbeat = client.heartbeat(pub, period=0.1)
    heartbeat.publish(closed_loop.command(3, jammed=(2,), pressure=6e3))
    wait_for(lambda: [s for s in list(states) if s.last_sequence == 3 and s.chamber_pressure[0] > 5e3], 10,
             "command 3 applied and the chamber above 5 kPa")
    device = modbus_launch.devices[0]
    device.vent_by_itself()
    since = len(states)
    reported = wait_for(lambda: [s for s in list(states)[since:] if s.vented and board_side_vent in s.fault_codes],
                        10, "valve_state vented with the board-side vent's code")
    assert reported and not any(reported[0].fiber_valve_open)
    time.sleep(2.0)                                   # two driver watchdog periods of heartbeats of command 3
    assert device.coils[8] and not any(device.coils[j] for j in range(8))
    assert abs(device.board.read().chamber_pressure[0]) < 50.0       # measured on the device: at atmosphere
    assert list(states)[-1].vented
    heartbeat.publish(closed_loop.command(4, jammed=(5,), pressure=6e3))    # a new target leaves it
    wait_for(lambda: [s for s in list(states) if s.last_sequence == 4 and s.chamber_pressure[0] > 5e3 and
                      board_side_vent not in s.fault_codes], 10, "command 4 applied")
    assert not device.coils[8] and device.coils[5]
    heartbeat.stop()
    assert driver.stop() == 0 and "Traceback" not in driver.log()
