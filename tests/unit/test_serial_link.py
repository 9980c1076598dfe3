"""board:=serial (jam_controller.boards.serial.SerialBoard) against the board side of the protocol
(BoardCore on the simulated pneumatics) on a pty in this process (tests/board_fixtures.PtyBoard),
which records every frame the host wrote. Frames are asserted exactly; the outcome is what the
board then measures. Every wait is bounded; timing is judged by events and their order, and where
a time bound is the point the test says its margin."""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import pytest

from board_fixtures import PtyBoard
from harness import wait_for
from jam_controller.boards import protocol as p
from jam_controller.boards.base import BoardUnavailable
from jam_controller.boards.channels import ChannelMap
from jam_controller.boards.serial import REHANDSHAKE_AFTER, SerialBoard
from jam_controller.faults import FaultCode
from jam_model.node_tools import ConfigurationError
from jam_model.scene import load_scene

OMNI = load_scene(Path(__file__).resolve().parents[2] / "config" / "scenes" / "omni.yaml")
FIBERS = OMNI.fiber_names                 # seg0/f0 .. seg0/f7, board indices 0..7 (identity channel map)
WAIT = 5.0                                # s, bound of every wait for an event
ATMOSPHERE = 50.0                         # Pa gauge: |measured| below this is vented
# Short periods so that the whole file runs in seconds; the watchdog long enough that a loaded
# machine's scheduling gaps do not trip it where a test does not mean to.
FAST = dict(state_rate=200, board_watchdog=0.4, link_timeout=0.1, reconnect_period=0.05, connect_timeout=WAIT,
            resend_period=0.05)


def serial_board(device: PtyBoard, **overrides) -> SerialBoard:
    return SerialBoard(OMNI, port=device.link, **{**FAST, **overrides})


@pytest.fixture
def device(tmp_path):
    board = PtyBoard(OMNI, tmp_path / "board.link")
    yield board
    board.stop()


@pytest.fixture
def host(device):
    board = serial_board(device)
    board.open()
    yield board
    board.close()


def codes(reading) -> set:
    return {f.code for f in reading.faults}


def reading_where(board, predicate, what: str, timeout: float = WAIT):
    try:
        return wait_for(lambda: (lambda r: r if predicate(r) else None)(board.read()), timeout, what)
    except AssertionError as exc:        # say where the board was instead
        raise AssertionError(f"{exc}; last reading {board.read()}; link {board.link_values()}") from None


def commands(frames) -> list:
    """The frames without the heartbeats."""
    return [f for f in frames if not isinstance(f, p.Heartbeat)]


def assert_sent_as(frames, expected: list) -> None:
    """``frames`` (heartbeats left out) are ``expected`` once, or again as resends of the whole."""
    sent = commands(frames)
    assert sent and len(sent) % len(expected) == 0, sent
    assert sent == expected * (len(sent) // len(expected)), sent


def pressurize(host, sequence: int):
    """Every fiber on 10 kPa vacuum, the chamber at 8 kPa; returns the reading that measures it."""
    host.apply({n: True for n in FIBERS}, -10e3, {"seg0": 8e3}, sequence=sequence)
    return reading_where(host, lambda r: r.acked_sequence == sequence and r.chamber_pressure[0] > 7.5e3
                         and max(r.fiber_pressure) < -9e3, f"command {sequence} measured (8 kPa, fibers at vacuum)")


def vented(reading) -> bool:
    return (reading.fiber_open == (False,) * len(FIBERS) and reading.chamber_setpoint == (0.0,)
            and abs(reading.chamber_pressure[0]) < ATMOSPHERE
            and max(abs(x) for x in reading.fiber_pressure) < ATMOSPHERE)


# ---------------------------------------------------------------------------------------- handshake
def test_the_handshake_is_one_hello_with_the_configured_rate_and_watchdog(device):
    host = serial_board(device, state_rate=250, board_watchdog=0.3)
    host.open()
    try:
        assert device.frames()[0] == p.Hello(state_rate=250, watchdog_ms=300)
        assert device.answers[0] == device.core.capabilities == host.capabilities
        assert device.core.state_rate == 250 and device.core.watchdog == pytest.approx(0.3)
        r = reading_where(host, lambda r: r.connected, "the first state")
        assert r.session == 1 and r.acked_sequence == 0 and not r.faults
    finally:
        host.close()


def test_a_board_below_the_scenes_safe_maximum_fails_open_and_gets_no_command(tmp_path):
    low = PtyBoard(OMNI, tmp_path / "low.link", pressure_max=OMNI.pressure_max - 1000)
    try:
        host = serial_board(low)
        with pytest.raises(ConfigurationError, match="safe maximum 14000 Pa is below the scene's pressure_max 15000"):
            host.open()
        assert low.frames() and all(isinstance(f, p.Hello) for f in low.frames())
    finally:
        low.stop()


# ---------------------------------------------------------------------------------------- commands
def test_a_command_is_set_chambers_then_set_fibers_with_its_sequence_and_is_measured(host, device):
    since = device.mark()
    jammed = {n: n == "seg0/f1" for n in FIBERS}
    host.apply(jammed, -10e3, {"seg0": 8e3}, sequence=5)
    r = reading_where(host, lambda r: r.acked_sequence == 5 and r.chamber_pressure[0] > 7.9e3
                      and r.fiber_pressure[1] < -9e3, "command 5 measured")
    expected = [p.SetChambers(5, ((0, 8000),)), p.SetFibers(5, -10000, tuple((j, j == 1) for j in range(8)))]
    assert_sent_as(device.frames(since=since), expected)
    assert device.core.applied[-2:] == expected
    assert r.fiber_open == tuple(j == 1 for j in range(8)) and r.chamber_setpoint == (8000.0,)
    assert max(abs(x) for j, x in enumerate(r.fiber_pressure) if j != 1) < ATMOSPHERE


def test_a_fiber_only_command_is_one_set_fibers_and_a_chamber_only_one_set_chambers_and_an_empty_set_fibers(
        host, device):
    since = device.mark()
    host.apply({"seg0/f3": True}, -12e3, {}, sequence=7)
    reading_where(host, lambda r: r.acked_sequence == 7 and r.fiber_open[3], "fiber-only command 7 applied")
    assert_sent_as(device.frames(since=since), [p.SetFibers(7, -12000, ((3, True),))])
    since = device.mark()
    host.apply({}, None, {"seg0": 4e3}, sequence=8)
    reading_where(host, lambda r: r.acked_sequence == 8 and r.chamber_setpoint == (4000.0,), "chamber-only command 8")
    # No vacuum level in the command: 0 Pa on the wire, which the protocol reads as "keep the level".
    assert_sent_as(device.frames(since=since), [p.SetChambers(8, ((0, 4000),)), p.SetFibers(8, 0, ())])
    assert device.core.vacuum_setpoint == -12000


def test_fiber_indices_on_the_wire_are_the_boards_through_the_channel_map(device):
    swapped = ChannelMap.build([*FIBERS, "seg0"], ["seg0/f0", "seg0/f7"], ["seg0/f7", "seg0/f0"])
    host = serial_board(device, channel_map=swapped)
    host.open()
    try:
        since = device.mark()
        host.apply({"seg0/f0": True, "seg0/f2": False}, None, {}, sequence=3)
        r = reading_where(host, lambda r: r.acked_sequence == 3 and r.fiber_open[0], "command 3 applied")
        assert_sent_as(device.frames(since=since), [p.SetFibers(3, 0, ((7, True), (2, False)))])
        # The reading is in the scene's order again: scene fiber 0 is the board's fiber 7.
        assert r.fiber_open == (True,) + (False,) * 7
        # The board's valve 7 (STATE reports the command at once; the valve follows after its delay).
        wait_for(lambda: device.sim.read().fiber_open == (False,) * 7 + (True,), WAIT, "the board's valve 7 open")
    finally:
        host.close()


def test_an_unacknowledged_command_is_resent_every_resend_period_until_the_state_shows_it_then_no_more(device):
    """The resend interval is judged by its median against the documented period (x0.8 .. x3: the
    host resends at its first wake-up after the period, on a loaded machine later)."""
    host = serial_board(device, board_watchdog=5.0)        # the deaf spell must not trip the board's watchdog
    host.open()
    try:
        device.deaf = True                               # the line loses every host frame for now
        since = device.mark()
        host.apply({"seg0/f0": True}, None, {"seg0": 6e3}, sequence=9)
        expected = [p.SetChambers(9, ((0, 6000),)), p.SetFibers(9, 0, ((0, True),))]
        wait_for(lambda: len(device.frames(p.SetChambers, since=since)) >= 5, WAIT, "five copies of command 9")
        assert_sent_as(device.frames(since=since), expected)
        times = [rec.time for rec in device.records(p.SetChambers, since=since)]
        median = statistics.median(b - a for a, b in zip(times, times[1:]))
        assert 0.8 * FAST["resend_period"] <= median <= 3 * FAST["resend_period"], median
        assert host.read().acked_sequence == 0
        device.deaf = False
        reading_where(host, lambda r: r.acked_sequence == 9 and r.chamber_setpoint == (6000.0,), "command 9 applied")
        time.sleep(0.2)                                  # a resend already on the line may still arrive
        copies = len(device.frames(p.SetChambers, since=since))
        time.sleep(6 * FAST["resend_period"])
        assert len(device.frames(p.SetChambers, since=since)) == copies
        assert_sent_as(device.frames(since=since), expected)
        assert host.link_values()["resends"] >= 4
    finally:
        host.close()


def test_a_vent_sends_exactly_one_vent_frame_and_the_board_then_measures_atmosphere_everywhere(host, device):
    pressurize(host, 3)
    since = device.mark()
    host.vent(4)
    r = reading_where(host, lambda r: r.acked_sequence == 4 and vented(r), "vent 4 acknowledged and measured")
    time.sleep(6 * FAST["resend_period"])                # a vent is not resent
    assert commands(device.frames(since=since)) == [p.Vent(4)]
    assert device.core.applied[-1] == p.Vent(4)
    assert r.connected and FaultCode.BOARD_WATCHDOG not in codes(r)


def test_a_vent_while_a_command_is_unacknowledged_ends_its_resends(device):
    host = serial_board(device, board_watchdog=5.0)
    host.open()
    try:
        device.deaf = True
        since = device.mark()
        host.apply({}, None, {"seg0": 6e3}, sequence=12)
        wait_for(lambda: len(device.frames(p.SetChambers, since=since)) >= 2, WAIT, "command 12 resent")
        host.vent(13)
        wait_for(lambda: device.frames(p.Vent, since=since), WAIT, "the vent")
        device.deaf = False
        time.sleep(6 * FAST["resend_period"])
        after_vent = commands(device.frames(since=since))
        after_vent = after_vent[after_vent.index(p.Vent(13)) + 1:]
        assert after_vent == [], after_vent
    finally:
        host.close()


# ---------------------------------------------------------------------------------------- watchdog
def test_an_idle_host_sends_only_heartbeats_every_quarter_watchdog_and_the_board_holds(host, device):
    """The interval is judged by its median (x0.8 .. x1.5 of watchdog/4); that the board did not vent
    is the point: a heartbeat gap of a whole watchdog (0.4 s) would have vented it."""
    pressurize(host, 2)
    since = device.mark()
    wait_for(lambda: len(device.frames(since=since)) >= 9, WAIT, "nine frames from the idle host")
    records = device.records(since=since)
    assert all(isinstance(rec.frame, p.Heartbeat) for rec in records), [rec.frame for rec in records]
    period = FAST["board_watchdog"] / 4
    median = statistics.median(b.time - a.time for a, b in zip(records, records[1:]))
    assert 0.8 * period <= median <= 1.5 * period, median
    assert not device.core.watchdog_vented and host.read().chamber_pressure[0] > 7.5e3


def board_vented_on_its_watchdog(device) -> p.State | None:
    last = device.last_state()
    if last is None:
        return None
    state = last[1]
    flags = p.BoardFlag.WATCHDOG | p.BoardFlag.VENTED
    if state.flags & flags == flags and abs(state.chambers[0][2]) < ATMOSPHERE and \
            max(abs(pa) for _, pa in state.fibers) < ATMOSPHERE:
        return state
    return None


def test_a_board_whose_host_closed_without_a_vent_vents_on_its_own_watchdog(host, device):
    """The board vents no sooner than its watchdog (0.4 s) after the host's last frame, and within
    0.4 s + 1 s of margin for the loaded machine."""
    pressurize(host, 2)
    since = device.mark()
    host.close()
    wait_for(lambda: board_vented_on_its_watchdog(device), WAIT, "the board vented on its watchdog")
    assert device.frames(p.Vent, since=since) == []           # close() itself sends no vent
    last_rx = device.records()[-1].time
    vented_at = next(t for t, s in device.states if t > last_rx and s.flags & p.BoardFlag.WATCHDOG)
    assert FAST["board_watchdog"] - 0.01 <= vented_at - last_rx <= FAST["board_watchdog"] + 1.0


def kill_io_thread(host) -> None:
    """An unexpected exception in the host's I/O thread (on the next frame it decodes): the thread ends."""
    def broken(frame, now):
        raise RuntimeError("injected: the I/O thread dies on the next frame")

    host._on_frame = broken
    wait_for(lambda: not host._thread.is_alive(), WAIT, "the I/O thread gone")


@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")
def test_a_board_whose_hosts_io_thread_died_vents_on_its_own_watchdog(host, device):
    pressurize(host, 2)

    kill_io_thread(host)
    wait_for(lambda: board_vented_on_its_watchdog(device), WAIT, "the board vented on its watchdog")
    assert device.frames(p.Vent) == []


def test_a_host_whose_io_thread_died_reports_the_link_as_failed(host, device):
    pressurize(host, 2)

    kill_io_thread(host)
    r = reading_where(host, lambda r: not r.connected or codes(r) & {FaultCode.LINK_DOWN, FaultCode.LINK_SILENT},
                      "a link fault or the link down", timeout=FAST["link_timeout"] + 1.0)
    assert not r.connected and codes(r) == {FaultCode.LINK_DOWN}
    assert "I/O thread" in r.faults[0] and "RuntimeError" in r.faults[0]
    with pytest.raises(BoardUnavailable):                 # nothing is taken on a dead link
        host.apply({"seg0/f0": True}, None, {}, sequence=3)


# ---------------------------------------------------------------------------------------- link supervision
def test_a_board_that_stops_streaming_is_link_silent_within_the_link_timeout_then_gets_a_new_hello(host, device):
    """LINK_SILENT within link_timeout (0.1 s) + 0.5 s of margin after the last STATE the board sent;
    the new HELLO no sooner than the re-handshake delay (1 s) after it, and within it + 2 s of margin."""
    pressurize(host, 2)
    since = device.mark()
    device.silence_until_hello()
    r = reading_where(host, lambda r: FaultCode.LINK_SILENT in codes(r), "LINK_SILENT")
    detected = time.monotonic()
    last_state = device.last_state()[0]
    assert r.connected and r.session == 1
    assert detected - last_state <= FAST["link_timeout"] + 0.5
    hello = wait_for(lambda: device.records(p.Hello, since=since), WAIT, "a new HELLO")[0]
    assert REHANDSHAKE_AFTER - 0.05 <= hello.time - last_state <= REHANDSHAKE_AFTER + 2.0
    assert hello.frame == p.Hello(FAST["state_rate"], int(FAST["board_watchdog"] * 1000))
    # (A loaded machine may stall a thread for a whole second more: a further session is no failure.)
    r = reading_where(host, lambda r: r.session >= 2 and r.connected and not r.faults, "a new session, streaming")
    assert r.acked_sequence == 0
    reading_where(host, vented, "the board at atmosphere on the new session")     # HELLO vents the board
    values = host.link_values()
    assert values["reconnects"] >= 1 and values["link_errors"] >= 1


def test_a_device_that_disappears_is_link_down_drops_the_pending_command_and_comes_back_vented(host, device):
    pressurize(host, 2)
    device.deaf = True                                   # command 3 stays unacknowledged: pending
    pending_since = device.mark()
    host.apply({n: False for n in FIBERS}, None, {"seg0": 4e3}, sequence=3)
    wait_for(lambda: len(device.frames(p.SetChambers, since=pending_since)) >= 2, WAIT, "command 3 resent")
    device.unplug()
    r = reading_where(host, lambda r: not r.connected, "the link down")
    assert codes(r) == {FaultCode.LINK_DOWN} and r.acked_sequence == 0 and r.session == 1
    with pytest.raises(BoardUnavailable):
        host.apply({"seg0/f0": True}, None, {}, sequence=4)
    device.deaf = False
    since = device.mark()
    device.plug()
    r = reading_where(host, lambda r: r.connected and r.session >= 2, "a new session")
    assert r.acked_sequence == 0 and FaultCode.LINK_DOWN not in codes(r)
    assert isinstance(device.frames(since=since)[0], p.Hello)
    reading_where(host, vented, "the board at atmosphere on the new session")      # HELLO vents the board
    time.sleep(6 * FAST["resend_period"])
    hello = p.Hello(FAST["state_rate"], int(FAST["board_watchdog"] * 1000))
    assert set(commands(device.frames(since=since))) == {hello}        # no copy of command 3 on the new session


# ---------------------------------------------------------------------------------------- refusals
def test_a_refused_set_is_a_board_refused_fault_and_is_not_resent(host, device):
    since = device.mark()
    too_high = int(OMNI.pressure_max) + 1000              # the board's own limit is the scene's pressure_max
    host.apply({}, None, {"seg0": too_high}, sequence=11)
    r = reading_where(host, lambda r: FaultCode.BOARD_REFUSED in codes(r), "BOARD_REFUSED")
    assert p.Error(11, p.ErrorCode.OUT_OF_RANGE, 0) in device.answers
    text = " ".join(f for f in r.faults if f.code == FaultCode.BOARD_REFUSED)
    assert "sequence 11" in text and "OUT_OF_RANGE" in text
    assert r.chamber_setpoint == (0.0,)                   # nothing of the refused frame applied
    time.sleep(0.2)                                       # a resend already on the line may still arrive
    copies = len(device.frames(p.SetChambers, since=since))
    time.sleep(6 * FAST["resend_period"])
    assert len(device.frames(p.SetChambers, since=since)) == copies
    assert host.link_values()["board_refused"] == copies


# ---------------------------------------------------------------------------------------- life cycle
def test_open_close_open_on_the_same_object_runs_a_new_session_that_takes_commands(host, device):
    pressurize(host, 1)
    host.vent(2)
    reading_where(host, lambda r: r.acked_sequence == 2, "vent 2 acknowledged")
    host.close()
    assert not host.read().connected
    since = device.mark()
    host.open()
    assert device.frames(since=since)[:1] == [p.Hello(FAST["state_rate"], int(FAST["board_watchdog"] * 1000))]
    r = reading_where(host, lambda r: r.connected, "a state of the second session")
    assert r.session >= 2 and r.acked_sequence == 0
    pressurize(host, 3)
    host.vent(4)
    reading_where(host, lambda r: r.acked_sequence == 4 and vented(r), "vent 4 on the second session")
    assert commands(device.frames(p.Vent, since=since)) == [p.Vent(4)]


# ---------------------------------------------------------------------------------------- what the board does itself
def on_board(device, action) -> None:
    """Run ``action(core)`` on the board's side, between two turns of its loop."""
    with device.lock:
        action(device.core)


@pytest.mark.parametrize("switch, code, flags", [
    (lambda core: core.own_vent(), FaultCode.BOARD_VENTED, p.BoardFlag.VENTED),
    (lambda core: setattr(core, "report_vented", True), FaultCode.BOARD_VENTED, p.BoardFlag.VENTED),
    (lambda core: core.trip_overpressure(), FaultCode.OVERPRESSURE, p.BoardFlag.VENTED | p.BoardFlag.OVERPRESSURE),
], ids=["own vent (e-stop)", "VENTED reported by itself", "over-pressure cut-out"])
def test_a_board_that_vents_by_itself_is_a_typed_board_vent_and_its_command_is_not_resent(host, device, switch, code,
                                                                                          flags):
    pressurize(host, 2)
    on_board(device, switch)
    r = reading_where(host, lambda r: r.board_vent is not None, "the board's own vent in the reading")
    assert r.board_vent == code and r.acked_sequence == 2 and code in codes(r)
    assert device.last_state()[1].flags & flags == flags
    since = device.mark()
    time.sleep(10 * FAST["resend_period"])
    assert commands(device.frames(since=since)) == []        # nothing re-applied: the board stays as it vented


def test_a_vent_the_host_sent_is_not_a_board_vent(host, device):
    pressurize(host, 2)
    host.vent(2)                                             # the driver vents with the held command's sequence
    r = reading_where(host, lambda r: r.acked_sequence == 2 and vented(r), "vent 2 measured")
    time.sleep(5 * FAST["resend_period"])
    assert host.read().board_vent is None and FaultCode.BOARD_VENTED not in codes(r)


def test_a_board_sensor_out_of_range_reaches_the_reading_as_sensor_faults(host, device):
    pressurize(host, 2)
    on_board(device, lambda core: core.sensor_fault("seg0"))
    r = reading_where(host, lambda r: FaultCode.SENSOR in codes(r), "the sensor fault")
    sensor = [f for f in r.faults if f.code == FaultCode.SENSOR]
    assert {f.channel for f in sensor} == {"", "seg0"}       # the board's flag and the channel's


def test_a_set_fibers_lost_after_its_set_chambers_was_applied_is_noticed_and_resent(host, device):
    """The board applies SET_CHAMBERS 5 (it acknowledges 5) and never sees SET_FIBERS 5: the host must not
    report 5 before the fibers are held, and resends until they are."""
    pressurize(host, 2)
    on_board(device, lambda core: core.drop(p.FrameType.SET_FIBERS, 1))
    since = device.mark()
    host.apply({n: n == "seg0/f1" for n in FIBERS}, -10e3, {"seg0": 6e3}, sequence=5)
    seen = []
    deadline = time.monotonic() + WAIT
    while time.monotonic() < deadline:
        r = host.read()
        seen.append(r)
        if r.acked_sequence == 5:
            break
        time.sleep(0.002)
    assert seen[-1].acked_sequence == 5, "command 5 never reported held"
    assert all(r.fiber_open == tuple(j == 1 for j in range(8)) for r in seen if r.acked_sequence == 5)
    assert device.last_state()[1].acked_sequence == 5
    assert len(device.frames(p.SetFibers, since=since)) >= 2             # sent, lost, sent again
    assert device.core.applied[-1] == p.SetFibers(5, -10000, tuple((j, j == 1) for j in range(8)))
    assert [f for f in device.core.applied if isinstance(f, p.SetFibers) and f.sequence == 5]


def quantizing(tmp_path, name, **core) -> PtyBoard:
    return PtyBoard(OMNI, tmp_path / name, **core)


def test_a_board_that_quantizes_within_its_declared_resolution_is_acknowledged_and_not_resent(tmp_path):
    device = quantizing(tmp_path, "q.link", quantize_pa=100, pressure_resolution_pa=50, vacuum_resolution_pa=50)
    host = serial_board(device)
    try:
        host.open()
        assert host.capabilities.pressure_resolution_pa == 50 and host.version == 2
        since = device.mark()
        host.apply({"seg0/f0": True}, -10_020, {"seg0": 12345}, sequence=6)
        r = reading_where(host, lambda r: r.acked_sequence == 6, "command 6 acknowledged")
        assert r.chamber_setpoint == (12300.0,) and device.last_state()[1].vacuum_setpoint_pa == -10000
        time.sleep(0.2)                                       # a resend already on the line may still arrive
        copies = len(device.frames(p.SetChambers, since=since))
        time.sleep(10 * FAST["resend_period"])
        assert len(device.frames(p.SetChambers, since=since)) == copies <= 2
    finally:
        host.close()
        device.stop()


def test_a_board_that_quantizes_beyond_its_resolution_is_resent_a_bounded_number_of_times_then_a_fault(tmp_path):
    from jam_controller.boards.serial import ACKED_RESENDS

    device = quantizing(tmp_path, "q.link", quantize_pa=1000)        # declares 0 Pa: exact
    host = serial_board(device)
    try:
        host.open()
        pressurize(host, 2)
        since = device.mark()
        host.apply({}, None, {"seg0": 12345}, sequence=7)
        r = reading_where(host, lambda r: FaultCode.BOARD_REFUSED in codes(r), "the fault: not held")
        text = next(f for f in r.faults if f.code == FaultCode.BOARD_REFUSED)
        assert "command 7" in text and "12000 Pa, sent 12345 Pa" in text
        assert r.acked_sequence == 2                          # 7 is never reported applied
        time.sleep(10 * FAST["resend_period"])
        assert len(device.frames(p.SetChambers, since=since)) == 1 + ACKED_RESENDS
        assert host.read().acked_sequence == 2
    finally:
        host.close()
        device.stop()


@pytest.mark.parametrize("answers", [False, True], ids=["drops a v2 HELLO", "answers UNSUPPORTED_VERSION"])
def test_a_version_1_board_is_served_in_version_1_with_the_stated_resolution_fallback(tmp_path, answers):
    from jam_controller.boards.link import V1_RESOLUTION_FRACTION

    device = quantizing(tmp_path, "v1.link", versions=(1,), quantize_pa=100, answers_other_versions=answers)
    host = serial_board(device)
    try:
        host.open()
        assert host.version == 1 and host.capabilities.pressure_resolution_pa is None
        hellos = device.frames(p.Hello)
        assert hellos[-1] == p.Hello(FAST["state_rate"], int(FAST["board_watchdog"] * 1000), version=1)
        assert hellos[0].version == 2                         # the newest first
        if answers:
            assert p.Error(0, p.ErrorCode.UNSUPPORTED_VERSION, 1) in device.answers
        else:
            assert device.core.decoder.dropped[p.DropReason.VERSION] >= 1 and not device.answers[:-1]
        since = device.mark()
        host.apply({"seg0/f2": True}, -10e3, {"seg0": 12345}, sequence=8)     # held as 12300: within 150 Pa
        r = reading_where(host, lambda r: r.acked_sequence == 8, "command 8 acknowledged on a v1 board")
        assert r.chamber_setpoint == (12300.0,) and r.fiber_open[2]
        assert 12345 - 12300 <= V1_RESOLUTION_FRACTION * OMNI.pressure_max
        time.sleep(0.2)
        copies = len(device.frames(p.SetChambers, since=since))
        time.sleep(10 * FAST["resend_period"])
        assert len(device.frames(p.SetChambers, since=since)) == copies <= 2
        assert device.core.version == 1                       # the board frames its session in version 1
    finally:
        host.close()
        device.stop()


@pytest.mark.parametrize("core, rate, expected", [
    (dict(), 200, "refused the handshake (HELLO: OUT_OF_RANGE): it cannot stream STATE at 200 Hz: lower "
                  "serial.state_rate"),
    (dict(min_watchdog_ms=1000), 200, "it cannot keep a watchdog of 400 ms: raise serial.board_watchdog"),
    (dict(versions=(1,), max_state_rate=100), 200, "it cannot do the state rate 200 Hz (serial.state_rate), "
                                                   "watchdog 400 ms (serial.board_watchdog) (a version 1 board"),
    (dict(versions=(3,)), 200, "the board on"),
], ids=["refuses every HELLO", "watchdog too short", "v1 board, rate too high", "a version 3 board"])
def test_a_board_that_answers_hello_with_error_stops_the_handshake_saying_what_it_cannot_do(tmp_path, core, rate,
                                                                                             expected):
    device = quantizing(tmp_path, "e.link", **core)
    device.core.refuse_hello = not core
    host = serial_board(device, state_rate=rate)
    try:
        started = time.monotonic()
        with pytest.raises(ConfigurationError) as info:
            host.open()
        assert expected in str(info.value), str(info.value)
        if core.get("versions") == (3,):
            assert str(info.value).endswith("speaks protocol version 3; this driver speaks 1, 2"), str(info.value)
        assert "no board answered" not in str(info.value)
        assert time.monotonic() - started < FAST["connect_timeout"]       # it did not wait the whole timeout
        assert not device.core.session and device.core.hellos == 0
    finally:
        device.stop()


def test_a_board_that_rebooted_answers_not_ready_and_gets_a_new_hello_at_once(host, device):
    """After the reboot the board streams nothing and refuses the host's heartbeats (NOT_READY): the first
    refusal, not a second of silence, brings the new HELLO (at most two heartbeats before it)."""
    pressurize(host, 2)
    since = device.mark()
    on_board(device, lambda core: core.reboot())
    hello = wait_for(lambda: device.records(p.Hello, since=since), WAIT, "a new HELLO")[0]
    before = [rec.frame for rec in device.records(since=since) if rec.time <= hello.time]
    assert before.count(p.Heartbeat()) <= 2, before
    assert p.Error(0, p.ErrorCode.NOT_READY, 0) in device.answers
    r = reading_where(host, lambda r: r.session == 2 and r.connected, "session 2")
    assert r.acked_sequence == 0
    reading_where(host, vented, "the board at atmosphere on the new session")


def test_the_board_declares_its_vacuum_range_and_the_host_exposes_it(tmp_path):
    device = quantizing(tmp_path, "v.link", vacuum_min=-20_000, vacuum_max=-5_000)
    host = serial_board(device)
    try:
        assert host.vacuum_range is None                      # not open: nothing declared yet
        host.open()
        assert host.vacuum_range == (-20_000.0, -5_000.0)
    finally:
        host.close()
        device.stop()
