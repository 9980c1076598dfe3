"""board:=modbus against pymodbus's own server with the simulated pneumatics behind it
(jam_controller.boards.modbus_device, recording every write it receives: tests/board_fixtures),
in-process, on 127.0.0.1: the writes of each call, in order; commands, vents, refusals; an
unanswered poll, a lost and returning device, a map the device does not have. Every wait is
bounded; where a time bound is the point the test says its margin."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from board_fixtures import RecordingModbusDevice, Write
from jam_controller.boards.modbus import BOARD_SIDE_VENT, REHANDSHAKE_AFTER, ModbusBoard
from jam_controller.boards.modbus_device import SimulatedModbusDevice
from jam_controller.boards.modbus_map import RegisterMap, load_map_file
from jam_controller.faults import FaultCode
from jam_model.node_tools import ConfigurationError
from jam_model.scene import load_scene

CONFIG = Path(__file__).resolve().parents[2] / "config"
OMNI = load_scene(CONFIG / "scenes" / "omni.yaml")
MAP = load_map_file(CONFIG / "boards" / "modbus-omni.yaml", OMNI)
WAIT = 5.0                   # s, bound of every wait for an event
ATMOSPHERE = 50.0            # Pa gauge: |measured| below this is vented (the sensors count 10 Pa)
LINK_TIMEOUT = 0.1           # s
# The map's addresses (config/boards/modbus-omni.yaml): fiber coils 0..7, the vent coil 8, the chamber
# setpoint in holding register 0 (10 Pa per count), the vacuum setpoint in 1 (-10 Pa per count).
VENT_COIL = 8
# The safe state as the device receives it: the vent coil first, the chamber setpoint 0 Pa, every fiber coil 0.
SAFE_STATE = [Write(5, VENT_COIL, (True,)), Write(16, 0, (0,)), Write(15, 0, (False,) * 8)]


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
    dev = RecordingModbusDevice(OMNI, MAP, noise_std=0.0).start()
    yield dev
    dev.stop()


@pytest.fixture
def board(device):
    b = ModbusBoard(OMNI, register_map=MAP, port=device.port, connect_timeout=3.0, link_timeout=LINK_TIMEOUT,
                    reconnect_period=0.05)
    b.open()
    yield b
    b.close()


def codes(reading):
    return {f.code for f in reading.faults}


def reading_where(board, predicate, what: str, timeout: float = WAIT):
    try:
        return until(lambda: (lambda r: r if predicate(r) else None)(board.read()), timeout, what)
    except AssertionError as exc:        # say where the board was instead
        raise AssertionError(f"{exc}; last reading {board.read()}; link {board.link_values()}") from None


def pressurize(board, sequence: int):
    """Every fiber on 10 kPa vacuum, the chamber at 8 kPa; returns the reading that measures it."""
    board.apply({n: True for n in OMNI.fiber_names}, -10e3, {"seg0": 8e3}, sequence=sequence)
    return reading_where(board, lambda r: r.acked_sequence == sequence and r.chamber_pressure[0] > 7.5e3
                         and max(r.fiber_pressure) < -9e3, f"command {sequence} measured (8 kPa, fibers at vacuum)")


def measured_vented(reading) -> bool:
    return (reading.fiber_open == (False,) * 8 and reading.chamber_setpoint == (0.0,)
            and abs(reading.chamber_pressure[0]) < ATMOSPHERE
            and max(abs(x) for x in reading.fiber_pressure) < ATMOSPHERE)


def device_in_safe_state(device) -> bool:
    return (device.coils == {**{j: False for j in range(8)}, VENT_COIL: True} and device.holding[0] == 0)


def test_a_session_starts_by_writing_the_safe_state_with_the_vent_coil_first(board, device):
    assert device.writes == SAFE_STATE and device_in_safe_state(device)


def test_a_command_is_written_acknowledged_and_measured_back(board, device):
    first = board.read()
    assert first.connected and first.session == 1 and first.acked_sequence == 0
    assert first.fiber_open == (False,) * 8 and device.coils[MAP.vent_coil]       # the session starts vented
    since, writes = device.mark(), board.link_values()["writes"]
    board.apply({n: n == "seg0/f1" for n in OMNI.fiber_names}, -10e3, {"seg0": 8e3}, sequence=5)
    r = until(lambda: (lambda r: r if r.acked_sequence == 5 and abs(r.chamber_pressure[0] - 8e3) < 100 and
                       r.fiber_pressure[1] < -9e3 else None)(board.read()), 5, "chamber at 8 kPa, fiber 1 at vacuum")
    assert r.fiber_open == tuple(j == 1 for j in range(8)) and r.chamber_setpoint == (8e3,)
    assert not device.coils[MAP.vent_coil] and device.holding[1] == 1000          # vacuum regulator at -10 kPa
    assert r.stamp is not None and abs(r.stamp - time.time()) < 1.0 and not r.faults
    assert board.link_values()["writes"] == writes + 1 >= 2          # the session's safe state, this command
    # Registers first (8 kPa = 800 counts, -10 kPa = 1000 counts), then the coils, then the vent coil cleared.
    assert device.writes[since:] == [Write(16, 0, (800, 1000)), Write(15, 0, tuple(j == 1 for j in range(8))),
                                     Write(5, VENT_COIL, (False,))]


def test_a_fiber_only_command_writes_only_coils_and_a_chamber_only_one_only_registers(board, device):
    since = device.mark()
    board.apply({"seg0/f3": True}, None, {}, sequence=7)
    reading_where(board, lambda r: r.acked_sequence == 7 and r.fiber_open[3], "fiber-only command 7 applied")
    assert device.writes[since:] == [Write(15, 3, (True,)), Write(5, VENT_COIL, (False,))]
    since = device.mark()
    board.apply({}, None, {"seg0": 5e3}, sequence=8)                      # 5 kPa = 500 counts
    reading_where(board, lambda r: r.acked_sequence == 8 and r.chamber_setpoint == (5e3,), "chamber-only command 8")
    assert device.writes[since:] == [Write(16, 0, (500,)), Write(5, VENT_COIL, (False,))]


def test_a_vent_writes_the_safe_state_once_and_the_device_then_measures_atmosphere_everywhere(board, device):
    pressurize(board, 3)
    since = device.mark()
    board.vent(4)
    reading_where(board, lambda r: r.acked_sequence == 4 and measured_vented(r), "vent 4 acknowledged and measured")
    time.sleep(10 * board.poll_period)                     # a vent is written once
    assert device.writes[since:] == SAFE_STATE and device_in_safe_state(device)
    assert board.link_values()["vent_retries"] == 0 and board.wait_vented(0.0)


def test_a_vent_just_before_close_still_reaches_the_device(board, device):
    pressurize(board, 3)
    since = device.mark()
    board.vent(4)
    board.close()
    assert device.writes[since:] == SAFE_STATE and device_in_safe_state(device)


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
    lost = time.time()
    device.stop()
    r = until(lambda: (lambda r: r if not r.connected else None)(board.read()), 5, "the link down")
    assert FaultCode.LINK_DOWN in codes(r) and r.acked_sequence == 0
    assert r.connected is False and r.session == 1 and r.stamp is not None and r.stamp >= lost
    assert board.link_values()["link_errors"] == 1
    from jam_controller.boards.base import BoardUnavailable

    with pytest.raises(BoardUnavailable, match="link down: "):
        board.apply({"seg0/f2": True}, None, {}, sequence=3)
    again = SimulatedModbusDevice(OMNI, MAP, port=device.port, noise_std=0.0).start()
    try:
        r = until(lambda: (lambda r: r if r.connected else None)(board.read()), 5, "the link back")
        assert r.session == 2 and r.acked_sequence == 0 and r.fiber_open == (False,) * 8
        assert board.link_values()["reconnects"] == 1 and board.link_values()["session"] == 2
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


def test_an_unanswered_poll_is_link_silent_within_the_link_timeout_then_a_new_session_in_the_safe_state(board, device):
    """LINK_SILENT (still connected) within link_timeout (0.1 s) + 0.5 s of margin after the device stopped
    answering; the link down (to reconnect) no sooner than the re-handshake delay (1 s), and within it + 2 s."""
    pressurize(board, 2)
    device.hang.set()                               # the device keeps its outputs on and answers nothing
    stopped = time.monotonic()
    r = reading_where(board, lambda r: FaultCode.LINK_SILENT in codes(r), "LINK_SILENT")
    assert time.monotonic() - stopped <= LINK_TIMEOUT + 0.5 and r.connected and r.session == 1
    r = reading_where(board, lambda r: not r.connected, "the link down", timeout=REHANDSHAKE_AFTER + 2.0)
    down_after = time.monotonic() - stopped
    assert REHANDSHAKE_AFTER - 0.05 <= down_after <= REHANDSHAKE_AFTER + 2.0 and codes(r) == {FaultCode.LINK_DOWN}
    assert device.coils[0] and device.holding[0] == 800          # nothing reached the device meanwhile
    since = device.mark()
    device.hang.clear()
    r = reading_where(board, lambda r: r.connected and r.session >= 2, "a new session")
    assert r.acked_sequence == 0 and device_in_safe_state(device)
    # Only the safe state went out (requests of attempts that timed out may land late, all of them safe).
    assert set(device.writes[since:]) == set(SAFE_STATE)
    reading_where(board, measured_vented, "the device at atmosphere on the new session")


def test_a_device_back_with_its_outputs_on_is_put_in_the_safe_state_before_anything_else(board, device):
    pressurize(board, 2)
    device.stop()                                   # the network gone; the device's outputs stay on
    r = reading_where(board, lambda r: not r.connected, "the link down")
    assert codes(r) == {FaultCode.LINK_DOWN} and r.acked_sequence == 0
    assert device.coils[0] and not device.coils[VENT_COIL] and device.holding[0] == 800
    since = device.mark()
    device.start_again()
    r = reading_where(board, lambda r: r.connected and r.session == 2, "session 2")
    assert r.acked_sequence == 0 and device.writes[since:] == SAFE_STATE and device_in_safe_state(device)
    reading_where(board, measured_vented, "the device at atmosphere on the new session")


def test_a_device_that_refuses_every_poll_is_a_link_fault_at_once_then_a_new_session(board, device):
    """An exception is no measurement: LINK_SILENT from the first refused poll (its text says so,
    not the silence of link_timeout), then the link down and a new session once the device answers."""
    pressurize(board, 2)
    refused_from = time.time()
    device.refuse_reads.set()
    r = reading_where(board, lambda r: FaultCode.LINK_SILENT in codes(r), "LINK_SILENT", timeout=LINK_TIMEOUT + 1.0)
    assert r.stamp is not None and r.stamp < refused_from          # the last measurement's time, not now
    import re

    silent = [f for f in r.faults if f.code == FaultCode.LINK_SILENT][0]
    assert "the device refused reading coils 0..8 (DEVICE_FAILURE)" in silent, silent
    assert 0.0 <= float(re.search(r"no measurement for (-?[0-9.]+) s", silent).group(1)) < 2.0, silent
    assert r.connected and any("refused a poll" in f for f in r.faults if f.code == FaultCode.LINK_SILENT), r.faults
    polls = board.link_values()["polls"]
    r = reading_where(board, lambda r: not r.connected, "the link down", timeout=REHANDSHAKE_AFTER + 2.0)
    assert board.link_values()["polls"] == polls          # no refused poll counted as an answer
    assert "the device refused reading coils 0..8" in r.faults[0] and "reconnecting" in r.faults[0], r.faults
    device.refuse_reads.clear()
    reading_where(board, lambda r: r.connected and r.session >= 2 and not r.faults, "a new session without faults")
    assert board.link_values()["link_errors"] == 1
    device.refuse_reads.set()                              # again: a second loss, counted
    reading_where(board, lambda r: not r.connected, "the link down again", timeout=REHANDSHAKE_AFTER + 2.0)
    assert board.link_values()["link_errors"] == 2
    device.refuse_reads.clear()


def test_open_close_open_on_the_same_object_runs_a_new_session_that_takes_commands(board, device):
    pressurize(board, 1)
    board.close()
    since = device.mark()
    board.open()
    assert device.writes[since:] == SAFE_STATE, "no safe state written: no new session"
    pressurize(board, 2)


# ---------------------------------------------------------------------------------------- a device that misbehaves
def writes_of(device, since: int, function_code: int, address: int) -> list:
    return [w for w in device.writes[since:] if w.function_code == function_code and w.address == address]


def test_a_vent_the_device_refuses_is_written_whole_retried_and_reported_only_once_read_back(board, device):
    pressurize(board, 3)
    device.refuse_coil_writes = True
    since = device.mark()
    board.vent(4)
    assert not board.wait_vented(0.3) and not board.vent_confirmed
    # Every request of the safe state went out although the vent coil (the first) was refused:
    # the chamber setpoint is at 0 Pa, the fibers stay at vacuum (coil writes refused).
    assert device.holding[0] == 0 and device.coils[0] and not device.coils[VENT_COIL]
    r = reading_where(board, lambda r: FaultCode.STUCK in codes(r), "STUCK faults of the unconfirmed vent")
    stuck = {f.channel for f in r.faults if f.code == FaultCode.STUCK}
    assert set(OMNI.fiber_names) <= stuck and all("vent not confirmed" in f for f in r.faults
                                                   if f.code == FaultCode.STUCK)
    assert r.acked_sequence == 3 and FaultCode.BOARD_REFUSED in codes(r)
    assert "vent not confirmed: the vent coil 8: coil 8 reads 0, 1 was written" in r.faults
    assert any(f.startswith("vent 4: the device refused writing the vent coil 8 (DEVICE_FAILURE)") for f in r.faults
               if f.code == FaultCode.BOARD_REFUSED), r.faults
    # Retried: the vent coil and the fiber coils are written again, poll after poll.
    until(lambda: len(writes_of(device, since, 15, 0)) >= 3, WAIT, "the fiber coils written again")
    assert len(writes_of(device, since, 5, VENT_COIL)) >= 3 and board.link_values()["vent_retries"] >= 2
    device.refuse_coil_writes = False
    assert board.wait_vented(WAIT) and board.vent_confirmed
    r = reading_where(board, lambda r: r.acked_sequence == 4 and FaultCode.STUCK not in codes(r),
                      "vent 4 confirmed")
    assert device_in_safe_state(device)
    reading_where(board, measured_vented, "the device at atmosphere")
    retries = board.link_values()["vent_retries"]
    time.sleep(10 * board.poll_period)
    assert board.link_values()["vent_retries"] == retries       # confirmed: written no more
    assert len(writes_of(device, since, 5, VENT_COIL)) == retries + 1     # the first write and each retry


def test_a_vent_half_refused_then_a_fiber_command_shows_the_setpoint_the_device_kept(board, device):
    """The safe state's setpoint write refused, then a command that writes coils only: the board holds
    the setpoint it wrote for the vent (0 Pa) as written, so the 8 kPa the device kept is STUCK."""
    pressurize(board, 3)
    device.refuse_register_writes = True
    board.vent(4)
    reading_where(board, lambda r: FaultCode.STUCK in codes(r), "the vent not confirmed")
    board.apply({"seg0/f3": True}, None, {}, sequence=5)      # coils only: the device takes it
    r = reading_where(board, lambda r: r.acked_sequence == 5 and FaultCode.STUCK in codes(r), "command 5, STUCK")
    assert [f for f in r.faults if f.code == FaultCode.STUCK] == [
        "chamber seg0: holding register 0 reads 8000 Pa, 0 Pa was written"], r.faults


def test_each_difference_from_what_was_written_is_named_with_its_channel_and_values():
    """ModbusBoard._differences on a signed map (no device): a fiber coil, the vent coil, a chamber and
    the vacuum setpoint (int16 counts), a register the poll did not return."""
    values = {**MAP.to_parameters(), "signed": True, "vacuum_setpoint_scale": [1.0]}
    signed = RegisterMap.from_parameters(values, fiber_names=OMNI.fiber_names, chamber_names=OMNI.chamber_names,
                                         pressure_max=OMNI.pressure_max, vacuum_pressure=OMNI.vacuum_pressure)
    board = ModbusBoard(OMNI, register_map=signed)
    vacuum = signed.vacuum_setpoint
    want = ({0: True, 1: False, VENT_COIL: False}, {0: 800, 1: vacuum.count_for(-10e3, True)})
    got = board._differences({0: False, 1: False, VENT_COIL: True}, {0: 800, 1: vacuum.count_for(-5e3, True)}, want)
    assert [(f.code, f.text, f.channel) for f in got] == [
        (FaultCode.STUCK, "fiber seg0/f0: coil 0 reads 0, 1 was written", "seg0/f0"),
        (FaultCode.STUCK, f"the vent coil {VENT_COIL}: coil {VENT_COIL} reads 1, 0 was written", ""),
        (FaultCode.STUCK, "the vacuum setpoint: holding register 1 reads -5000 Pa, -10000 Pa was written", "")]
    got = board._differences({0: True, 1: False, VENT_COIL: False}, {1: vacuum.count_for(-10e3, True)}, want)
    assert [(f.text, f.channel) for f in got] == [("chamber seg0: holding register 0 reads nothing, 8000 Pa was "
                                                   "written", "seg0")]


def test_a_vent_the_device_does_not_answer_at_all_is_never_confirmed(board, device):
    pressurize(board, 3)
    device.refuse_all = True
    board.vent(4)
    assert not board.wait_vented(0.3)
    r = reading_where(board, lambda r: FaultCode.LINK_SILENT in codes(r), "LINK_SILENT")
    assert r.acked_sequence == 3 and device.holding[0] == 800 and device.coils[0]
    device.refuse_all = False
    assert board.wait_vented(WAIT) and device_in_safe_state(device)


def test_a_refused_coil_write_is_undone_the_device_keeps_the_old_command_whole(board, device):
    pressurize(board, 3)                               # every fiber at vacuum, 8 kPa (800 counts), vacuum 1000
    device.refuse_coil_writes = True
    since = device.mark()
    board.apply({n: n == "seg0/f1" for n in OMNI.fiber_names}, -20e3, {"seg0": 5e3}, sequence=4)
    r = reading_where(board, lambda r: FaultCode.BOARD_REFUSED in codes(r), "BOARD_REFUSED")
    # The setpoints (written first and answered) were written back from the last poll.
    assert device.writes[since:] == [Write(16, 0, (500, 2000)), Write(15, 0, tuple(j == 1 for j in range(8))),
                                     Write(16, 0, (800, 1000))]
    assert device.holding[0] == 800 and device.holding[1] == 1000 and all(device.coils[j] for j in range(8))
    assert r.acked_sequence == 3
    time.sleep(1.5)                                    # past the 1 s window of a refusal: still shown
    r = board.read()
    assert r.acked_sequence == 3 and any("refused command 4" in f and "holds command 3" in f for f in r.faults
                                         if f.code == FaultCode.BOARD_REFUSED), r.faults
    assert FaultCode.STUCK not in codes(r)             # the device holds command 3 whole
    device.refuse_coil_writes = False
    board.apply({n: n == "seg0/f1" for n in OMNI.fiber_names}, -20e3, {"seg0": 5e3}, sequence=5)
    reading_where(board, lambda r: r.acked_sequence == 5 and not r.faults, "command 5 applied, no fault")


def test_a_refused_register_write_leaves_nothing_written(board, device):
    pressurize(board, 3)
    device.refuse_register_writes = True
    since = device.mark()
    board.apply({n: False for n in OMNI.fiber_names}, None, {"seg0": 5e3}, sequence=4)
    r = reading_where(board, lambda r: FaultCode.BOARD_REFUSED in codes(r), "BOARD_REFUSED")
    assert device.writes[since:] == [Write(16, 0, (500,))] and r.acked_sequence == 3
    assert device.holding[0] == 800 and all(device.coils[j] for j in range(8))
    assert board.link_values()["refused"] == 1
    board.apply({n: False for n in OMNI.fiber_names}, None, {"seg0": 4e3}, sequence=5)
    reading_where(board, lambda r: any("refused command 5" in f for f in r.faults), "command 5 refused")
    assert board.link_values()["refused"] == 2


class RefusesTheUndo(RecordingModbusDevice):
    """Refuses coil writes; once it refused one, it refuses register writes too (the undo)."""

    async def _action(self, function_code, start_address, address, count, registers, values):
        if function_code == 15 and values is not None and self.refuse_coil_writes:
            self.refuse_register_writes = True
        return await super()._action(function_code, start_address, address, count, registers, values)


def test_an_undo_the_device_refuses_too_vents():
    device = RefusesTheUndo(OMNI, MAP, noise_std=0.0).start()
    board = ModbusBoard(OMNI, register_map=MAP, port=device.port, connect_timeout=3.0, link_timeout=LINK_TIMEOUT,
                        reconnect_period=0.05)
    try:
        board.open()
        pressurize(board, 3)
        device.refuse_coil_writes = True
        board.apply({n: n == "seg0/f1" for n in OMNI.fiber_names}, None, {"seg0": 5e3}, sequence=4)
        r = reading_where(board, lambda r: any("venting" in f for f in r.faults if f.code == FaultCode.BOARD_REFUSED),
                          "the refused undo reported")
        assert any("the undo (the device refused writing holding registers 0..0" in f for f in r.faults), r.faults
        assert not board.vent_confirmed and device.holding[0] == 500      # command 4's setpoint, not undone
        device.refuse_coil_writes = device.refuse_register_writes = False
        assert board.wait_vented(WAIT) and device_in_safe_state(device)
        assert board.read().acked_sequence == 3
        reading_where(board, lambda r: not r.faults, "no fault once the vent is confirmed (the refusal window past)")
    finally:
        board.close()
        device.stop()


def test_the_devices_own_vent_is_a_board_side_vent_that_sticks_until_a_new_command(board, device):
    pressurize(board, 3)
    since = device.mark()
    device.vent_by_itself()
    r = reading_where(board, lambda r: BOARD_SIDE_VENT in codes(r), "BOARD_WATCHDOG")
    assert any(f"vent coil {VENT_COIL} reads 1" in f for f in r.faults) and r.connected and r.session == 1
    from jam_controller.boards.base import BoardUnavailable

    with pytest.raises(BoardUnavailable, match="vented by itself"):    # the held command again: refused
        board.apply({n: True for n in OMNI.fiber_names}, -10e3, {"seg0": 8e3}, sequence=3)
    time.sleep(10 * board.poll_period)
    assert device.writes[since:] == [] and device.coils[VENT_COIL]          # the board does not clear it
    assert BOARD_SIDE_VENT in codes(board.read())
    pressurize(board, 4)                                                      # a new command leaves it
    assert not device.coils[VENT_COIL] and BOARD_SIDE_VENT not in codes(board.read())


def test_an_output_reset_of_the_device_is_a_board_side_vent(board, device):
    pressurize(board, 3)
    since = device.mark()
    device.reset_outputs()                          # every coil 0, the vent coil too, every register 0
    r = reading_where(board, lambda r: BOARD_SIDE_VENT in codes(r), "BOARD_WATCHDOG")
    assert any("every fiber coil reads 0" in f for f in r.faults)
    time.sleep(10 * board.poll_period)
    assert device.writes[since:] == []


def test_coils_and_setpoints_the_device_changes_by_itself_are_stuck_faults_per_channel(board, device):
    pressurize(board, 3)
    since = device.mark()
    device.set_coils_by_itself({2: False})
    r = reading_where(board, lambda r: FaultCode.STUCK in codes(r), "STUCK for fiber 2")
    assert {f.channel for f in r.faults if f.code == FaultCode.STUCK} == {"seg0/f2"}
    device.set_holding_by_itself({0: 300})          # 3 kPa where 8 kPa was written
    r = reading_where(board, lambda r: "seg0" in {f.channel for f in r.faults if f.code == FaultCode.STUCK},
                      "STUCK for chamber seg0")
    assert any("3000 Pa, 8000 Pa was written" in f for f in r.faults)
    assert BOARD_SIDE_VENT not in codes(r) and device.writes[since:] == []
    pressurize(board, 4)
    assert FaultCode.STUCK not in codes(board.read())
    # Every fiber coil 0 with the setpoint kept is no vent of the device's own: each fiber is STUCK.
    device.set_coils_by_itself({j: False for j in range(8)})
    r = reading_where(board, lambda r: len([f for f in r.faults if f.code == FaultCode.STUCK]) == 8, "8 STUCK")
    assert BOARD_SIDE_VENT not in codes(r)
    pressurize(board, 5)
    device.set_holding_by_itself({0: 0})              # the setpoint at 0 Pa, every fiber still at vacuum: no vent
    r = reading_where(board, lambda r: "seg0" in {f.channel for f in r.faults if f.code == FaultCode.STUCK},
                      "STUCK for chamber seg0 at 0 Pa")
    assert BOARD_SIDE_VENT not in codes(r)


def test_a_vent_and_a_command_without_a_sequence_are_acknowledged_as_0(board, device):
    pressurize(board, 3)
    board.vent()
    assert board.wait_vented(WAIT) and board.read().acked_sequence == 0
    pressurize(board, 4)
    board.apply({}, None, {"seg0": 5e3})
    reading_where(board, lambda r: r.chamber_setpoint == (5e3,) and r.acked_sequence == 0, "acknowledged as 0")


def test_close_after_a_vent_waits_for_its_read_back_and_no_longer(board, device):
    pressurize(board, 3)
    board.vent(4)
    polls, t0 = board.link_values()["polls"], time.monotonic()
    board.close()
    took = time.monotonic() - t0
    assert board.vent_confirmed and device_in_safe_state(device)
    # Confirmed within a poll or two of the vent: close returns then, not at its 0.5 s bound.
    assert board.link_values()["polls"] - polls <= 10 and took < 0.95, (board.link_values()["polls"] - polls, took)
    from jam_controller.boards.base import BoardUnavailable

    with pytest.raises(BoardUnavailable):
        board.apply({"seg0/f2": True}, None, {}, sequence=5)


def test_close_with_a_vent_the_device_refuses_retries_it_for_half_a_second(board, device):
    pressurize(board, 3)
    device.refuse_coil_writes = True
    since = device.mark()
    board.vent(4)
    t0 = time.monotonic()
    board.close()
    took = time.monotonic() - t0
    assert 0.45 <= took < 0.95 and not board.vent_confirmed, took
    assert len(writes_of(device, since, 5, VENT_COIL)) >= 3 and device.holding[0] == 0


def test_close_does_not_wait_for_a_request_the_device_never_answers_beyond_2_s(device):
    """modbus.timeout 3 s and a device that answers nothing: close gives its I/O thread 2 s."""
    board = ModbusBoard(OMNI, register_map=MAP, port=device.port, connect_timeout=3.0, timeout=3.0)
    board.open()
    try:
        device.hang.set()
        time.sleep(0.1)                                # the I/O thread is in a request now
        t0 = time.monotonic()
        board.close()
        took = time.monotonic() - t0
        assert took < 2.8, took
    finally:
        device.hang.clear()
        board.close()


def test_a_vent_replaced_by_a_command_before_it_was_written_is_not_reported_vented(board, device):
    pressurize(board, 3)
    device.hang.set()                     # nothing is answered: the vent cannot be read back meanwhile
    board.vent(4)
    board.apply({n: True for n in OMNI.fiber_names}, -10e3, {"seg0": 6e3}, sequence=5)
    assert not board.wait_vented(0.2)
    device.hang.clear()
    reading_where(board, lambda r: r.acked_sequence == 5, "command 5 applied")


class VentsDuringACommand:
    """A client whose command's coil write is followed, at once, by a vent asked from another thread
    (as the driver's vent service can, between a cycle's writes and its poll); it records the reading
    the board shows when the vent's first request goes out (after the poll of that cycle)."""

    def __init__(self, client, board_ref: list):
        self.client, self.board_ref = client, board_ref
        self.armed = False
        self.seen = None

    def __getattr__(self, name):
        return getattr(self.client, name)

    def write_coils(self, *args, **kwargs):
        result = self.client.write_coils(*args, **kwargs)
        if self.armed:
            self.armed = False
            self.board_ref[0].vent(6)
        return result

    def write_coil(self, address, value, **kwargs):
        if address == VENT_COIL and value and self.board_ref[0]._want_vent and self.seen is None:
            self.seen = self.board_ref[0].read()
        return self.client.write_coil(address, value, **kwargs)


def test_a_vent_asked_between_a_commands_writes_and_its_poll_is_judged_only_after_it_is_written(device):
    from jam_controller.boards.modbus import make_client

    ref: list = []
    clients: list = []

    def factory():
        clients.append(VentsDuringACommand(make_client(transport="tcp", host="127.0.0.1", port=device.port,
                                                       serial_port="", baud=19200, parity="E", stop_bits=1,
                                                       timeout=0.05), ref))
        return clients[-1]
    board = ModbusBoard(OMNI, register_map=MAP, port=device.port, connect_timeout=3.0, link_timeout=LINK_TIMEOUT,
                        client_factory=factory)
    ref.append(board)
    try:
        board.open()
        pressurize(board, 3)
        clients[-1].armed = True
        board.apply({n: False for n in OMNI.fiber_names}, None, {"seg0": 5e3}, sequence=5)
        until(lambda: clients[-1].seen is not None, WAIT, "the vent's first request")
        assert board.wait_vented(WAIT)
        seen = clients[-1].seen
        assert seen is not None and FaultCode.STUCK not in codes(seen), seen
        assert board.read().acked_sequence == 6
    finally:
        board.close()


@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")
def test_an_io_thread_that_dies_of_an_unexpected_exception_reports_the_link_down(board, device):
    pressurize(board, 2)

    def broken(*args):
        raise RuntimeError("injected: the I/O thread dies on the next poll")
    board._publish = broken
    r = reading_where(board, lambda r: not r.connected, "the link down")
    assert codes(r) == {FaultCode.LINK_DOWN} and "I/O thread stopped: RuntimeError: injected" in r.faults[0]
    from jam_controller.boards.base import BoardUnavailable

    with pytest.raises(BoardUnavailable):
        board.apply({"seg0/f2": True}, None, {}, sequence=3)


def test_a_vented_device_that_reads_otherwise_later_is_vented_again(board, device):
    pressurize(board, 3)
    board.vent(4)
    assert board.wait_vented(WAIT)
    device.set_coils_by_itself({2: True})           # e.g. a command's request that timed out, landing late
    until(lambda: not device.coils[2], WAIT, "the fiber coil written back to 0")
    assert board.wait_vented(WAIT) and device_in_safe_state(device) and board.read().acked_sequence == 4


class TimesOutDuringAVent(VentsDuringACommand):
    """The command's coil write gets no answer (OSError), and a vent is asked meanwhile."""

    def write_coils(self, *args, **kwargs):
        if self.armed:
            self.armed = False
            self.board_ref[0].vent(6)
            raise OSError("injected: no answer")
        return self.client.write_coils(*args, **kwargs)


def test_a_command_that_timed_out_is_not_written_again_after_a_vent_asked_meanwhile(device):
    from jam_controller.boards.modbus import make_client

    ref: list = []
    clients: list = []

    def factory():
        clients.append(TimesOutDuringAVent(make_client(transport="tcp", host="127.0.0.1", port=device.port,
                                                       serial_port="", baud=19200, parity="E", stop_bits=1,
                                                       timeout=0.05), ref))
        return clients[-1]
    board = ModbusBoard(OMNI, register_map=MAP, port=device.port, connect_timeout=3.0, link_timeout=LINK_TIMEOUT,
                        client_factory=factory)
    ref.append(board)
    try:
        board.open()
        pressurize(board, 3)
        clients[-1].armed = True
        since = device.mark()
        board.apply({n: False for n in OMNI.fiber_names}, None, {"seg0": 5e3}, sequence=5)
        until(lambda: not clients[-1].armed, WAIT, "the command's coil write")
        assert board.wait_vented(WAIT) and device_in_safe_state(device)
        time.sleep(10 * board.poll_period)
        # The setpoints went out once (before the coil write that got no answer), never again after the vent.
        assert device.writes[since:].count(Write(16, 0, (500,))) == 1, device.writes[since:]
        assert board.read().acked_sequence == 6
    finally:
        board.close()
