"""The driver's fault and diagnostic policy (jam_controller.faults), the gate on a lost link,
channel maps, calibration and the board registry, without ROS."""

from __future__ import annotations

import pytest

from jam_controller.boards import protocol as p
from jam_controller.boards.channels import Calibration, ChannelError, ChannelMap
from jam_controller.boards.link import BoardClock, ChannelLayout, check_capabilities, reading_from_state
from jam_controller.boards.registry import available_boards, load_board_class
from jam_controller.boards.sim import SimulatedBoard
from jam_controller.command_gate import Action, CommandGate, VentReason
from jam_controller.commands import BoardCommand
from jam_controller.faults import (VENT_CODES, Fault, FaultCode, Level, SettleMonitor, diagnostic_level,
                                   diagnostic_message, rejection_fault, vent_fault)
from jam_model.scene import default_scene


@pytest.mark.parametrize("codes, rejected, level", [
    ((), 0, Level.OK),
    ((FaultCode.VENTED_REQUEST,), 0, Level.OK),             # a vent somebody asked for is not a fault
    ((FaultCode.SLOW,), 0, Level.WARN), ((FaultCode.LEAK,), 0, Level.WARN),
    ((FaultCode.LINK_DROPS,), 0, Level.WARN), ((FaultCode.BOARD_REFUSED,), 0, Level.WARN),
    ((FaultCode.STUCK,), 0, Level.ERROR), ((FaultCode.VENTED_WATCHDOG,), 0, Level.ERROR),
    ((FaultCode.LINK_DOWN,), 0, Level.ERROR), ((FaultCode.LINK_SILENT,), 0, Level.ERROR),
    ((FaultCode.BOARD_WATCHDOG,), 0, Level.ERROR), ((FaultCode.LEAK, FaultCode.STUCK), 0, Level.ERROR),
    ((FaultCode.REJECTED,), 0, Level.OK),                   # an old rejection: only the count since the last diagnostic
    ((), 1, Level.ERROR),
])
def test_the_level_comes_from_the_codes(codes, rejected, level):
    assert diagnostic_level([Fault(c, f"text of {c.value}") for c in codes], rejected) == level


def test_the_level_does_not_read_the_words():
    assert diagnostic_level([Fault(FaultCode.LEAK, "valve stuck? no: a leak")]) == Level.WARN
    assert diagnostic_level([Fault(FaultCode.STUCK, "all fine")]) == Level.ERROR


def test_a_fault_is_its_sentence():
    fault = Fault(FaultCode.LEAK, "leak on seg0: C = 2e-10 m^3/(s Pa)", "seg0")
    assert fault == "leak on seg0: C = 2e-10 m^3/(s Pa)" and "leak on seg0" in fault
    assert fault.code == FaultCode.LEAK and fault.channel == "seg0" and " | ".join([fault, fault])
    assert diagnostic_message([fault], idle=False) == fault.text
    assert diagnostic_message([], idle=True).startswith("OK (idle")


def test_vent_faults_name_their_reason():
    assert vent_fault(None, 1.0) is None and vent_fault(VentReason.STARTUP, 1.0) is None
    assert vent_fault(VentReason.WATCHDOG, 0.5).code == FaultCode.VENTED_WATCHDOG
    assert "0.5 s" in vent_fault(VentReason.WATCHDOG, 0.5)
    assert vent_fault(VentReason.SERVICE, 1.0).code == FaultCode.VENTED_REQUEST
    assert vent_fault(VentReason.LINK, 1.0).code == FaultCode.VENTED_LINK
    assert vent_fault(VentReason.BOARD, 1.0).code == FaultCode.VENTED_BOARD


def test_a_chamber_is_slow_only_after_the_settle_timeout():
    monitor = SettleMonitor(timeout=2.0, tolerance=500.0)
    assert monitor.update(0.0, ["seg0"], [10e3], [0.0]) == []
    assert monitor.update(1.9, ["seg0"], [10e3], [5e3]) == []
    slow = monitor.update(2.1, ["seg0"], [10e3], [5e3])
    assert [f.code for f in slow] == [FaultCode.SLOW] and slow[0].channel == "seg0"
    assert monitor.update(2.2, ["seg0"], [10e3], [9.8e3]) == []          # back within tolerance: forgotten
    assert monitor.update(4.0, ["seg0"], [10e3], [0.0]) == []


def test_the_diagnostic_message_lists_every_fault_or_says_ok():
    faults = [Fault(FaultCode.LEAK, "leak on seg0"), Fault(FaultCode.SLOW, "slow: chamber seg1")]
    assert diagnostic_message(faults, idle=False) == "leak on seg0; slow: chamber seg1"
    assert diagnostic_message(faults, idle=True) == "leak on seg0; slow: chamber seg1"
    assert diagnostic_message([], idle=False) == "OK"
    assert diagnostic_message([], idle=True) == "OK (idle: vented until the first command)"


def test_vent_faults_say_why_in_full():
    assert vent_fault(VentReason.WATCHDOG, 0.25) == "vented: no valid command for more than 0.25 s"
    assert vent_fault(VentReason.LINK, 1.0) == ("vented: the board link was lost (until a new command; a heartbeat "
                                                "of the last one does not apply it again)")
    assert vent_fault(VentReason.BOARD, 1.0) == ("vented: the board vented by itself or started a new session (until "
                                                 "a new command; a heartbeat of the last one does not apply it again)")
    for reason in (VentReason.COMMAND, VentReason.SERVICE, VentReason.SHUTDOWN, VentReason.DEACTIVATE):
        fault = vent_fault(reason, 1.0)
        assert fault.code == FaultCode.VENTED_REQUEST and fault == f"vented: by {reason.value} (until a new command)"
    # the reason's value works as well as the enum (a driver that keeps it as a string)
    assert vent_fault("watchdog", 0.5).code == FaultCode.VENTED_WATCHDOG and vent_fault("start-up", 1.0) is None
    assert vent_fault("service", 1.0) == "vented: by service (until a new command)"


def test_a_rejected_command_is_an_error_fault_with_its_reason():
    fault = rejection_fault("rejected command 7: seg0 = 16000 Pa over pressure_max")
    assert fault.code == FaultCode.REJECTED and fault == "rejected command 7: seg0 = 16000 Pa over pressure_max"
    assert fault.channel == ""


def test_slow_means_further_than_the_tolerance_for_longer_than_the_timeout():
    monitor = SettleMonitor(timeout=2.0, tolerance=500.0)
    assert monitor.update(0.0, ["a", "b"], [10e3, 8e3], [10e3, 8e3 - 500.0]) == []   # exactly the tolerance: settled
    assert monitor.update(0.5, ["a", "b"], [10e3, 8e3], [5e3, 8e3 - 501.0]) == []
    assert monitor.update(2.5, ["a", "b"], [10e3, 8e3], [5e3, 8e3 - 501.0]) == []    # exactly the timeout: not yet
    slow = monitor.update(3.0, ["a", "b"], [10e3, 8e3], [5e3, 8e3 - 501.0])
    assert slow == ["slow: chamber a at 5000 Pa, setpoint 10000 Pa for 2.5 s",
                    "slow: chamber b at 7499 Pa, setpoint 8000 Pa for 2.5 s"]
    assert [(f.code, f.channel) for f in slow] == [(FaultCode.SLOW, "a"), (FaultCode.SLOW, "b")]
    monitor.reset()                                       # a new setpoint: the clock starts again
    assert monitor.update(4.0, ["a"], [10e3], [5e3]) == [] and monitor.update(6.0, ["a"], [10e3], [5e3]) == []
    assert len(monitor.update(6.5, ["a"], [10e3], [5e3])) == 1


def cmd(sequence):
    return BoardCommand(sequence=sequence, fibers={"seg0/f0": True}, vacuum_pressure=-10e3, chambers={"seg0": 5e3})


def test_after_a_lost_link_or_a_board_vent_the_held_plans_heartbeat_stays_vented():
    for reason in (VentReason.LINK, VentReason.BOARD):
        gate = CommandGate(command_timeout=1.0)
        assert gate.on_command(cmd(4), 0.1) == Action.APPLY
        gate.applied(cmd(4), 0.1)
        assert gate.on_command(cmd(4), 0.4) == Action.HEARTBEAT
        gate.on_vent(reason, 0.5)
        assert gate.vented and gate.vent_reason == reason and gate.last_sequence == 4
        assert gate.on_command(cmd(4), 0.7) == Action.IGNORED_VENTED     # the same sequence does not re-apply
        assert gate.vented and vent_fault(gate.vent_reason, 1.0).code in VENT_CODES
        assert gate.on_command(cmd(5), 0.9) == Action.APPLY              # a new command leaves the vent
        gate.applied(cmd(5), 0.9)
        assert not gate.vented and gate.last_sequence == 5


def test_a_sticky_vent_is_not_undone_by_a_heartbeat_but_a_lost_link_is():
    gate = CommandGate(command_timeout=1.0)
    gate.on_command(cmd(2), 0.0)
    gate.applied(cmd(2), 0.0)
    gate.on_vent(VentReason.SERVICE, 0.1)
    assert gate.on_command(cmd(2), 0.2) == Action.IGNORED_VENTED


def test_channel_map_and_calibration():
    names = ["seg0/f0", "seg0/f1", "seg0"]
    m = ChannelMap.build(names, ["seg0/f1", "seg0"], ["V7", "P0"])
    assert [m.board_name(n) for n in names] == ["seg0/f0", "V7", "P0"]
    for scene, board in ((["seg0/f0"], []), (["seg9"], ["X"]), (["seg0/f0", "seg0/f1"], ["A", "A"]),
                         (["seg0/f0"], ["seg0/f1"])):
        with pytest.raises(ChannelError):
            ChannelMap.build(names, scene, board)
    cal = Calibration.build(names, ["seg0"], [1.02], [-35.0])
    assert cal("seg0", 10000.0) == pytest.approx(10165.0) and cal("seg0/f0", -9000.0) == -9000.0
    with pytest.raises(ChannelError):
        Calibration.build(names, ["seg0"], [0.0], [0.0])
    with pytest.raises(ChannelError):
        Calibration.build(names, ["seg0", "seg0/f0"], [1.0], [0.0])


CAPS = p.Capabilities("test", ("V1", "V0"), ("P0",), 20000, -80000, -1000, 500, 10)


def test_capabilities_are_checked_against_the_scene_through_the_channel_map():
    m = ChannelMap.build(["a", "b", "c"], ["a", "b", "c"], ["V0", "V1", "P0"])
    layout = check_capabilities(CAPS, fibers=["a", "b"], chambers=["c"], channel_map=m, pressure_max=15000,
                                vacuum_pressure=-10000, state_rate=100, watchdog_ms=250)
    assert layout == ChannelLayout((1, 0), (0,))
    with pytest.raises(ValueError, match="fibers: the scene needs 3"):
        check_capabilities(CAPS, fibers=["a", "b", "x"], chambers=["c"], channel_map=ChannelMap.build(
            ["a", "b", "c", "x"], ["a", "b", "c"], ["V0", "V1", "P0"]), pressure_max=15000, vacuum_pressure=-10000,
            state_rate=100, watchdog_ms=250)
    with pytest.raises(ValueError, match="safe maximum 20000 Pa is below"):
        check_capabilities(CAPS, fibers=["a", "b"], chambers=["c"], channel_map=m, pressure_max=25000,
                           vacuum_pressure=-10000, state_rate=100, watchdog_ms=250)
    with pytest.raises(ValueError, match="outside the board's range"):
        check_capabilities(CAPS, fibers=["a", "b"], chambers=["c"], channel_map=m, pressure_max=15000,
                           vacuum_pressure=-500, state_rate=100, watchdog_ms=250)


def test_a_state_frame_becomes_a_reading_in_scene_order_with_typed_faults():
    state = p.State(1, 2_000_000, 9, int(p.BoardFlag.WATCHDOG | p.BoardFlag.VENTED), 0, -10000, -9500,
                    ((int(p.ChannelFlag.OPEN), -9000), (int(p.ChannelFlag.STUCK), 5)),
                    ((int(p.ChannelFlag.LEAK), 8000, 7000),))
    reading = reading_from_state(state, ChannelLayout((1, 0), (0,)), fibers=["a", "b"], chambers=["c"],
                                 calibration=Calibration.build(["a", "b", "c", "reservoir"], ["c"], [2.0], [10.0]),
                                 stamp=123.0, session=3)
    assert reading.fiber_open == (False, True) and reading.fiber_pressure == (5.0, -9000.0)
    assert reading.chamber_setpoint == (8000.0,) and reading.chamber_pressure == (14010.0,)
    assert reading.acked_sequence == 9 and reading.session == 3 and reading.stamp == 123.0
    codes = sorted(f.code.value for f in reading.faults)
    assert codes == sorted(["board_watchdog", "stuck", "leak"])
    assert [f.channel for f in reading.faults if f.code == FaultCode.STUCK] == ["a"]


def test_the_board_clock_maps_to_the_fastest_transit_and_unwraps():
    clock = BoardClock()
    assert clock.stamp(1_000_000, 101.002) == pytest.approx(101.002)
    assert clock.stamp(1_010_000, 101.011) == pytest.approx(101.011)      # less delay: offset follows
    assert clock.stamp(1_020_000, 101.030) == pytest.approx(101.021, abs=1e-5)   # more delay: stamp from the board
    clock = BoardClock()                        # the uint32 microsecond counter wraps after 71.6 min
    assert clock.stamp(2**32 - 10_000, 50.0) == pytest.approx(50.0)
    assert clock.stamp(5_000, 50.015) == pytest.approx(50.015)


def test_boards_are_found_by_name():
    assert {"sim", "serial", "modbus"} <= set(available_boards())
    assert load_board_class("sim") is SimulatedBoard
    with pytest.raises(LookupError, match="known: "):
        load_board_class("nonexistent")


def test_the_simulated_board_reports_typed_faults():
    board = SimulatedBoard(default_scene(), leak_channel="seg0", stuck_channel="seg0/f2", stuck_mode="vent")
    codes = {(f.code, f.channel) for f in board.read().faults}
    assert codes == {(FaultCode.LEAK, "seg0"), (FaultCode.STUCK, "seg0/f2")}


def test_a_long_reason_is_clipped_and_says_how_long_it_was():
    from jam_controller.faults import REASON_CHARS, clipped

    assert clipped("short") == "short"
    assert clipped("x" * REASON_CHARS) == "x" * REASON_CHARS
    long = clipped("y" * 100_000)
    assert long.startswith("y" * REASON_CHARS + "...") and "100000 characters" in long
    assert len(long) < REASON_CHARS + 40


def test_rejections_are_logged_first_then_once_per_period_with_the_count_left_out():
    from jam_controller.faults import RejectionLog

    log = RejectionLog(period=1.0)
    assert log.line("a", 0.0) == "a"
    assert [log.line("b", 0.01 * k) for k in range(1, 100)] == [None] * 99   # a burst within the period
    assert log.line("c", 1.0) == "c (99 more rejected since the last line)"
    assert log.line("d", 1.5) is None
    assert log.line("e", 2.0) == "e (1 more rejected since the last line)"
    assert log.line("f", 10.0) == "f"


def test_the_rejection_log_period_is_one_second_by_default():
    from jam_controller.faults import RejectionLog

    log = RejectionLog()
    assert log.line("a", 5.0) == "a"
    assert log.line("b", 5.99) is None
    assert log.line("c", 6.0) == "c (1 more rejected since the last line)"
