"""The valve driver node in-process (no spin, a clock of the test's own): the watchdog vents the
board, not only the gate; a heartbeat while vented stays vented; a new valid command leaves it.

The node carries out what :mod:`jam_controller.command_gate` decides; these tests check that it
does, by the board's own reading (valve states, setpoints) and the published ``vented`` flag.
"""

from __future__ import annotations

import types

import pytest

from jam_controller.faults import FaultCode


class Clock:
    def __init__(self):
        self.t = 1000.0

    def monotonic(self):
        return self.t


@pytest.fixture
def driver(monkeypatch):
    import rclpy

    from jam_controller import valve_driver_node

    clock = Clock()
    import time as real_time

    monkeypatch.setattr(valve_driver_node, "time", types.SimpleNamespace(monotonic=clock.monotonic,
                                                                         time=real_time.time))
    context = rclpy.Context()
    rclpy.init(context=context)
    node = valve_driver_node.ValveDriver(["-p", "command_timeout:=1.0"], context=context)
    published = []
    node.state_pub = types.SimpleNamespace(publish=published.append)
    logged = []
    # rclpy caches a throttled log call's filters per call site, with the node's clock: a second
    # node in this process would be refused, so the test collects the log lines itself.
    node.get_logger = lambda: types.SimpleNamespace(
        **{level: (lambda text, level=level, **_: logged.append((level, text)))
           for level in ("debug", "info", "warn", "warning", "error")})
    vents = []
    board_vent = node.board.vent
    node.board.vent = lambda *args: (vents.append(clock.t), board_vent(*args))[1]
    yield types.SimpleNamespace(node=node, clock=clock, published=published, vents=vents, logged=logged)
    node.destroy_node()
    context.try_shutdown()


def command(sequence, pressure=5e3):
    from jam_interfaces.msg import ValveCommand

    msg = ValveCommand()
    msg.sequence = sequence
    msg.fiber_names = ["seg0/f1"]
    msg.fiber_jammed = [True]
    msg.vacuum_pressure = -10e3
    msg.chamber_names = ["seg0"]
    msg.chamber_pressure = [pressure]
    return msg


def tick(d, at):
    d.clock.t = at
    d.node.on_tick()
    return d.published[-1]


def applied(d):
    """The board's commanded state: (fiber f1 valve open to vacuum, chamber setpoint Pa)."""
    reading = d.node.board.read()
    return reading.fiber_open[d.node.board.fiber_names.index("seg0/f1")], reading.chamber_setpoint[0]


def test_the_watchdog_vents_the_board_once_and_reports_it(driver):
    d = driver
    d.node.on_command(command(1))
    state = tick(d, 1000.01)
    assert not state.vented and state.last_sequence == 1
    assert applied(d) == (True, 5e3)
    for k in range(1, 10):
        assert not tick(d, 1000.0 + 0.1 * k).vented
    assert d.vents == []                           # (the start-up vent came before the spy)
    state = tick(d, 1001.02)                       # 1.02 s without a valid command
    assert state.vented
    assert d.vents == [1001.02]
    assert any(f.startswith("vented: no valid command") for f in state.faults)
    assert any(level == "warning" and "every channel vented" in text for level, text in d.logged)
    tick(d, 1001.1)
    assert applied(d) == (False, 0.0)              # every valve to atmosphere, the chamber exhausted
    tick(d, 1005.0)
    assert d.vents == [1001.02]                    # once


def test_heartbeats_keep_the_command_alive(driver):
    d = driver
    d.node.on_command(command(1))
    for k in range(1, 30):
        d.clock.t = 1000.0 + 0.3 * k
        d.node.on_command(command(1))              # the planner's heartbeat: same sequence and content
        assert not tick(d, d.clock.t + 0.01).vented
    assert applied(d) == (True, 5e3) and d.node.gate.heartbeats == 29


def vented_by_the_watchdog(d, sequence):
    """Command ``sequence`` applied at t0, then 1.5 s of silence: the watchdog vented; now t0 + 1.6 s."""
    d.node.on_command(command(sequence))
    tick(d, 1000.01)
    assert tick(d, 1001.5).vented
    d.clock.t = 1001.6


def test_a_heartbeat_while_vented_stays_vented_and_a_new_command_leaves_it(driver):
    d = driver
    vented_by_the_watchdog(d, 3)
    d.node.on_command(command(3))                  # heartbeat of the vented command
    state = tick(d, 1001.7)
    assert state.vented and applied(d) == (False, 0.0)
    d.clock.t = 1001.8
    d.node.on_command(command(4, pressure=6e3))    # a new valid command
    state = tick(d, 1001.9)
    assert not state.vented and state.last_sequence == 4
    assert not any(f.startswith("vented") for f in state.faults)
    assert applied(d) == (True, 6e3)


def test_a_rejected_command_does_not_leave_the_vented_state(driver):
    d = driver
    vented_by_the_watchdog(d, 1)
    d.node.on_command(command(2, pressure=1e9))    # over pressure_max: rejected whole
    state = tick(d, 1001.7)
    assert state.vented and applied(d) == (False, 0.0)
    assert any("command 2 rejected" in f for f in state.faults)


def test_a_rejection_is_an_active_fault_for_a_second_then_it_clears(driver):
    """A cause that is gone (a sender that stopped, a link that came back) does not keep the driver red."""
    from jam_controller.faults import REJECTION_SHOWN, FaultCode, diagnostic_level, Level

    d = driver
    d.node.on_command(command(1))
    tick(d, d.clock.t + 0.01)
    d.node.on_command(command(2, pressure=1e9))    # rejected at this instant
    rejected_at = d.clock.t
    state = tick(d, rejected_at + REJECTION_SHOWN - 0.01)
    assert any("command 2 rejected" in f for f in state.faults)
    assert FaultCode.REJECTED in {f.code for f in d.node.last_faults}
    d.node.on_command(command(1))                  # the held command's heartbeat goes on
    state = tick(d, rejected_at + REJECTION_SHOWN + 0.02)
    assert not any("rejected" in f for f in state.faults), list(state.faults)
    assert diagnostic_level(d.node.last_faults) == Level.OK


def set_param(node, name, value):
    from rclpy.parameter import Parameter

    return node.set_parameters([Parameter(name, value=value)])[0]


def test_command_timeout_set_at_run_time_moves_the_watchdog(driver):
    d = driver
    assert set_param(d.node, "command_timeout", 0.3).successful
    d.node.on_command(command(1))
    assert not tick(d, 1000.29).vented
    assert tick(d, 1000.31).vented                       # 0.3 s, not the 1 s it started with
    refused = set_param(d.node, "command_timeout", -1.0)
    assert not refused.successful and d.node.command_timeout == 0.3 and d.node.gate.command_timeout == 0.3


def test_settle_tolerance_and_timeout_set_at_run_time_change_what_is_slow(driver):
    """A chamber commanded to 12 kPa is far from it right after the command: with a 1 Pa tolerance and
    a 0.01 s timeout it is reported slow at once; with the shipped 500 Pa / 2 s it is not."""
    d = driver
    d.node.on_command(command(1, pressure=12e3))
    for k in range(1, 4):
        state = tick(d, 1000.0 + 0.01 * k)
    assert not any(str(f).startswith("slow") for f in state.faults)
    assert set_param(d.node, "settle_tolerance", 1.0).successful
    assert set_param(d.node, "settle_timeout", 0.01).successful
    for k in range(4, 8):
        state = tick(d, 1000.0 + 0.01 * k)
    assert any(str(f).startswith("slow: chamber seg0") for f in state.faults), state.faults
    assert not set_param(d.node, "settle_tolerance", 0.0).successful          # below its range


def test_a_leak_switched_on_at_run_time_shows_in_the_faults_and_a_bad_channel_is_refused(driver):
    d = driver
    assert not any("leak" in str(f) for f in tick(d, 1000.01).faults)
    assert set_param(d.node, "sim.fault.leak_conductance", 1e-9).successful
    assert set_param(d.node, "sim.fault.leak_channel", "seg0").successful
    assert any("leak on seg0" in str(f) for f in tick(d, 1000.02).faults)
    refused = set_param(d.node, "sim.fault.leak_channel", "seg9")
    assert not refused.successful and "seg9" in refused.reason
    assert set_param(d.node, "sim.fault.leak_channel", "").successful
    assert not any("leak" in str(f) for f in tick(d, 1000.03).faults)


def test_a_burst_of_commands_with_huge_names_is_reported_short_and_logged_sparingly(driver):
    """A flood of malformed commands (100 kB names) must not be echoed whole in every valve_state, nor
    logged one line each: the driver would stall on it and the heartbeats wait behind."""
    d = driver
    d.node.on_command(command(1))
    for k in range(200):
        bad = command(100 + k)
        bad.fiber_names = ["z" * 100_000]
        d.clock.t += 0.002
        d.node.on_command(bad)
    state = tick(d, d.clock.t + 0.01)
    rejected = [f for f in state.faults if "rejected" in f]
    assert rejected and all(len(f) < 400 for f in rejected) and "characters in all" in rejected[0]
    errors = [text for level, text in d.logged if level == "error"]
    assert 1 <= len(errors) <= 2 and all(len(t) < 500 for t in errors), errors
    assert d.node.rejected_count == 200
    assert not state.vented and state.last_sequence == 1        # the good command stays applied


def _board_session(d, session: int, acked: int | None):
    """The board's readings from now on: a link session and the sequence the board acknowledges."""
    import dataclasses

    read = d.node.board.read
    d.node.board.read = lambda: dataclasses.replace(read(), session=session, acked_sequence=acked)


def test_a_new_board_session_vents_and_the_held_plans_heartbeat_does_not_apply_it_again(driver):
    """A new board session (a reboot, a re-handshake) left the board holding nothing: the driver vents as
    for its own vent, the state shows the last command vented (the planner fails safe on it), and the
    planner's heartbeat of that command changes nothing; a new command leaves the vent."""
    d = driver
    d.node.on_command(command(1))
    assert tick(d, 1000.05).last_sequence == 1
    vents = len(d.vents)
    _board_session(d, session=1, acked=0)
    state = tick(d, 1000.06)
    assert state.vented and state.last_sequence == 1
    assert FaultCode.VENTED_BOARD in {f.code for f in d.node.last_faults}
    assert len(d.vents) == vents + 1                       # the board is sent the vent too
    d.node.on_command(command(1))                          # the held plan's heartbeat
    state = tick(d, 1000.07)
    assert state.vented and state.last_sequence == 1 and applied(d) == (False, 0.0)
    d.node.on_command(command(2))                          # a new target
    state = tick(d, 1000.08)
    assert not state.vented and applied(d) == (True, 5e3)


def test_a_heartbeat_that_comes_after_a_new_session_but_before_a_tick_is_not_applied_on_it(driver):
    d = driver
    d.node.on_command(command(1))
    tick(d, 1000.05)
    _board_session(d, session=1, acked=0)        # the board is back; the driver has not looked yet
    d.clock.t = 1000.06
    d.node.on_command(command(1))
    assert d.node.gate.heartbeats == 0 and d.node.gate.vented      # seen before the heartbeat: the vent sticks
    state = tick(d, 1000.07)
    assert state.vented and state.last_sequence == 1 and applied(d) == (False, 0.0)
    assert [t for level, t in d.logged if "new board session" in t]


def _waiting(d, *messages):
    """Publish ``messages`` to the driver's own valve_command reader (same process, same context) and leave
    them there: nothing spins the node, as nothing spins a starved driver's executor."""
    from jam_model.qos import COMMAND

    from harness import wait_for

    pub = d.node.create_publisher(type(messages[0]), "valve_command", COMMAND)
    wait_for(lambda: pub.get_subscription_count() >= 1, 10, "the driver's valve_command reader")
    for msg in messages:
        pub.publish(msg)
    return pub


def test_a_heartbeat_waiting_in_the_reader_is_not_silence(driver):
    """The heartbeat was sent in time but the driver's executor has not handed it over (it is behind): the
    tick that would vent takes it first. Real silence still vents: the next timeout after it."""
    d = driver
    d.node.on_command(command(1))
    tick(d, 1000.01)
    d.clock.t = 1000.9
    _waiting(d, command(1))                        # sent at 1000.9, not yet taken by the executor
    state = tick(d, 1001.2)                        # 1.2 s after the last command the driver handled
    assert not state.vented, list(state.faults)
    assert d.vents == [] and d.node.gate.heartbeats == 1
    assert applied(d) == (True, 5e3)
    assert not tick(d, 1002.15).vented
    assert tick(d, 1002.25).vented                 # then nothing more: just over 1 s after it was taken
    assert d.vents == [1002.25]


def test_commands_waiting_at_the_watchdog_are_handled_in_order_and_a_bad_one_changes_nothing(driver):
    d = driver
    d.node.on_command(command(1))
    tick(d, 1000.01)
    bad = command(3)
    bad.chamber_names = ["nope"]
    _waiting(d, command(2, pressure=6e3), command(2, pressure=6e3), bad)
    state = tick(d, 1001.5)
    assert not state.vented and state.last_sequence == 2
    assert applied(d) == (True, 6e3) and d.node.gate.heartbeats == 1
    assert d.node.rejected_count == 1 and "command 3 rejected" in d.node.rejection


def unconfirmed_vents(board):
    """The driver's board, as a board whose vents are not confirmed until ``board.confirm`` is set
    (a Modbus device refusing the safe state's writes): what it waited for is recorded."""
    cls = type(board)
    board.confirm, board.waited = False, []

    def wait_vented(self, timeout):
        self.waited.append(timeout)
        return self.confirm
    board.__class__ = type(f"Unconfirmed{cls.__name__}", (cls,), {
        "vent_confirmed": property(lambda self: self.confirm), "wait_vented": wait_vented})


def test_a_vent_the_board_does_not_confirm_is_a_failed_vent_service_and_not_vented(driver):
    from std_srvs.srv import Trigger

    d = driver
    d.node.on_command(command(1))
    tick(d, 1000.01)
    unconfirmed_vents(d.node.board)
    response = d.node.on_vent_service(Trigger.Request(), Trigger.Response())
    assert not response.success and "not confirmed" in response.message, response.message
    assert d.node.board.waited and d.vents == [1000.01]
    assert not tick(d, 1000.02).vented                 # the gate vented, the board does not confirm it
    d.node.board.confirm = True
    assert tick(d, 1000.03).vented
    response = d.node.on_vent_service(Trigger.Request(), Trigger.Response())
    assert response.success, response.message


def test_an_older_command_resent_after_a_vent_command_does_not_end_the_vent(driver):
    d = driver
    d.node.on_command(command(105879))
    tick(d, 1000.01)
    stop = command(105880)
    stop.vent = True
    d.node.on_command(stop)
    assert tick(d, 1000.02).vented
    d.node.on_command(command(105879))               # the older command, resent after the vent
    state = tick(d, 1000.03)
    assert state.vented and applied(d) == (False, 0.0)
    assert any("105879 after 105880" in f for f in state.faults)
    d.node.on_command(command(105881))               # a new command leaves the vent
    assert not tick(d, 1000.04).vented and applied(d) == (True, 5e3)


def test_a_shutdown_whose_vent_the_board_does_not_confirm_says_so_and_is_not_published_vented(driver):
    from jam_controller import valve_driver_node

    d = driver
    d.node.on_command(command(1))
    tick(d, 1000.01)
    unconfirmed_vents(d.node.board)
    d.node.on_shutdown()
    assert d.node.board.waited == [valve_driver_node.VENT_CONFIRM_WAIT]
    assert any(level == "error" and "not confirmed" in text for level, text in d.logged), d.logged
    assert not any("every channel vented" in text for level, text in d.logged if level == "info")
    assert not d.published[-1].vented


def release(sequence, source=""):
    from jam_interfaces.msg import ValveCommand

    return ValveCommand(sequence=sequence, release=True, source=source)


def diagnostics(d):
    arrays = []
    d.node.diag_pub = types.SimpleNamespace(publish=arrays.append)
    d.node.on_diagnostics()
    return arrays[-1].status[0]


def test_a_release_vents_at_the_timeout_as_asked_and_diagnostics_stay_ok(driver):
    from diagnostic_msgs.msg import DiagnosticStatus

    from jam_controller.fault_wire import wire_codes

    d = driver
    d.node.on_command(command(1, pressure=5e3))
    tick(d, 1000.5)
    d.clock.t = 1000.6
    d.node.on_command(release(1))
    assert not tick(d, 1001.5).vented and applied(d) == (True, 5e3)     # held until command_timeout
    state = tick(d, 1001.65)
    assert state.vented and d.vents == [1001.65]
    assert list(state.fault_codes) == wire_codes([f for f in d.node.last_faults]) and \
        {f.code for f in d.node.last_faults} == {FaultCode.VENTED_REQUEST}
    assert diagnostics(d).level == DiagnosticStatus.OK
    tick(d, 1010.0)
    assert diagnostics(d).level == DiagnosticStatus.OK                   # and stays so while idle


def test_a_held_plan_lost_to_the_watchdog_is_an_error_until_a_new_command(driver):
    from diagnostic_msgs.msg import DiagnosticStatus

    d = driver
    vented_by_the_watchdog(d, 1)
    tick(d, 1002.0)
    assert {f.code for f in d.node.last_faults} == {FaultCode.VENTED_WATCHDOG}
    assert diagnostics(d).level == DiagnosticStatus.ERROR
    d.node.on_command(command(2))
    tick(d, 1002.1)
    assert d.node.last_faults == [] and diagnostics(d).level == DiagnosticStatus.OK


def test_a_release_from_another_source_is_refused_and_the_owner_keeps_the_board(driver):
    d = driver
    msg = command(1)
    msg.source = "owner"
    d.node.on_command(msg)
    d.node.on_command(release(5, source="intruder"))
    assert not d.node.gate.released and d.node.owner.owner == "owner"
    assert d.node.rejection_code == FaultCode.FOREIGN_SOURCE
