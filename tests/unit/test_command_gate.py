"""The driver's command policy without ROS: new commands, heartbeats, vents, the watchdog."""

from __future__ import annotations

from jam_controller.command_gate import Action, CommandGate, VentReason
from jam_controller.commands import BoardCommand


def cmd(sequence, pressure=5e3, jammed=True):
    return BoardCommand(sequence=sequence, fibers={"seg0/f0": jammed}, vacuum_pressure=-10e3,
                        chambers={"seg0": pressure})


def applied(gate, command, now):
    action = gate.on_command(command, now)
    if action == Action.APPLY:
        gate.applied(command, now)
    return action


def test_a_new_command_is_applied_and_a_resend_is_a_heartbeat():
    gate = CommandGate(command_timeout=1.0)
    assert applied(gate, cmd(1), 0.1) == Action.APPLY
    assert applied(gate, cmd(1), 0.4) == Action.HEARTBEAT
    assert gate.heartbeats == 1 and gate.last_sequence == 1
    # Same sequence, other content: a new command, not a heartbeat.
    assert applied(gate, cmd(1, pressure=6e3), 0.5) == Action.APPLY


def test_heartbeats_feed_the_watchdog():
    gate = CommandGate(command_timeout=1.0)
    applied(gate, cmd(1), 0.0)
    for k in range(1, 31):
        assert gate.on_tick(0.3 * k) is None
        applied(gate, cmd(1), 0.3 * k)
    assert not gate.vented
    assert gate.on_tick(9.0 + 1.01) == Action.VENT
    assert gate.vented and gate.vent_reason == VentReason.WATCHDOG
    assert gate.on_tick(11.0) is None          # vents once


def test_a_driver_starts_vented_and_idle_and_the_watchdog_arms_with_the_first_command():
    gate = CommandGate(command_timeout=0.5, last_valid=10.0)
    assert gate.vented and gate.vent_reason == VentReason.STARTUP
    assert gate.on_tick(100.0) is None and gate.vent_reason == VentReason.STARTUP
    applied(gate, cmd(1), 100.0)
    assert not gate.vented
    assert gate.on_tick(100.5) is None
    assert gate.on_tick(100.51) == Action.VENT and gate.vent_reason == VentReason.WATCHDOG


def test_a_heartbeat_does_not_leave_the_vented_state_a_new_command_does():
    gate = CommandGate(command_timeout=1.0)
    applied(gate, cmd(3), 0.0)
    gate.on_tick(2.0)
    assert gate.vented
    assert applied(gate, cmd(3), 2.1) == Action.IGNORED_VENTED
    assert gate.vented
    assert applied(gate, cmd(4), 2.2) == Action.APPLY
    assert not gate.vented and gate.vent_reason is None


def test_a_vent_command_takes_its_sequence_and_sticks():
    gate = CommandGate(command_timeout=1.0)
    applied(gate, cmd(1), 0.0)
    assert gate.on_vent(VentReason.COMMAND, 0.1, sequence=2) == Action.VENT
    assert gate.vented and gate.last_sequence == 2
    # The command held before the stop is not a heartbeat of anything now: it is new, and applies.
    assert gate.classify(cmd(1)) == Action.APPLY


def test_a_refused_command_leaves_the_gate_as_it_was():
    gate = CommandGate(command_timeout=1.0)
    applied(gate, cmd(1), 0.0)
    gate.on_tick(1.5)
    assert gate.on_command(cmd(2), 1.6) == Action.APPLY     # the board then refuses it: no applied()
    assert gate.vented and gate.last_sequence == 1


def test_every_heartbeat_is_counted_and_the_gate_leaves_the_vent_as_a_plain_false():
    gate = CommandGate(command_timeout=1.0)
    applied(gate, cmd(1), 0.0)
    assert gate.vented is False                  # the node publishes it in a bool field
    for k in range(1, 4):
        applied(gate, cmd(1), 0.1 * k)
    assert gate.heartbeats == 3


def test_silence_counts_from_the_last_valid_command_or_vent_command():
    gate = CommandGate(command_timeout=1.0, last_valid=5.0)
    assert gate.silence(5.25) == 0.25
    applied(gate, cmd(1), 6.0)
    assert gate.silence(6.5) == 0.5
    gate.on_vent(VentReason.COMMAND, 7.0, sequence=2)
    assert gate.silence(7.5) == 0.5
    gate.on_vent(VentReason.SERVICE, 8.0)        # the service names no sequence: not a command
    assert gate.silence(8.5) == 1.5


def test_a_lost_link_or_a_board_vent_sticks_like_the_drivers_own_vent():
    gate = CommandGate(command_timeout=1.0)
    applied(gate, cmd(4), 0.0)
    applied(gate, cmd(4), 0.2)                   # a heartbeat
    gate.on_vent(VentReason.BOARD, 0.3)
    # vented with the applied command kept (not forgotten as by a gate that just started)
    assert gate.vented and gate.vent_reason == VentReason.BOARD and gate.last_sequence == 4
    assert applied(gate, cmd(4), 0.4) == Action.IGNORED_VENTED   # the held plan's heartbeat does not re-apply it
    assert gate.vented and not gate.expired(10.0)                # and nothing more to vent
    gate.on_vent(VentReason.LINK, 0.5)
    assert applied(gate, cmd(4), 0.6) == Action.IGNORED_VENTED
    assert applied(gate, cmd(5), 0.7) == Action.APPLY            # a new command leaves it
    assert not gate.vented and gate.vent_reason is None
    fresh = CommandGate(command_timeout=1.0)                     # a restarted driver: the heartbeat is new to it
    assert applied(fresh, cmd(4), 0.8) == Action.APPLY


def test_expired_says_whether_the_watchdog_would_vent_and_changes_nothing():
    gate = CommandGate(command_timeout=1.0)
    assert not gate.expired(100.0)                   # vented at start-up: nothing to expire
    applied(gate, cmd(1), 10.0)
    assert not gate.expired(11.0)                    # exactly the timeout: not yet (on_tick agrees)
    assert gate.expired(11.0 + 1e-9)
    assert not gate.vented and gate.last_valid == 10.0    # asking vented nothing
    applied(gate, cmd(1), 11.0 + 2e-9)               # a heartbeat taken late still counts from its taking
    assert not gate.expired(11.5) and gate.on_tick(11.5) is None
    assert gate.expired(12.1) and gate.on_tick(12.1) == Action.VENT
    assert not gate.expired(20.0)                    # once vented, never again


def test_a_release_keeps_the_command_until_the_timeout_then_the_vent_is_the_one_asked_for():
    gate = CommandGate(command_timeout=1.0)
    applied(gate, cmd(1), 0.0)
    gate.on_release(0.5)
    assert not gate.vented and gate.on_tick(1.4) is None          # held for command_timeout after the release
    assert gate.on_tick(1.51) == Action.VENT
    assert gate.vented and gate.vent_reason == VentReason.RELEASE


def test_a_resend_after_a_release_is_a_new_command_and_a_later_watchdog_is_a_lost_planner_again():
    gate = CommandGate(command_timeout=1.0)
    applied(gate, cmd(1), 0.0)
    gate.on_release(0.2)
    assert applied(gate, cmd(1), 0.3) == Action.APPLY             # taken back: not a heartbeat of the released one
    assert gate.on_tick(1.31) == Action.VENT and gate.vent_reason == VentReason.WATCHDOG


def test_a_release_while_vented_changes_nothing():
    gate = CommandGate(command_timeout=1.0)
    gate.on_release(0.2)
    assert gate.vented and gate.vent_reason == VentReason.STARTUP and not gate.released
