"""Recovery in the default suite, judged by events and their order (not by timings, which make soak
measures): each node killed mid-hold and started again, and an outage of the planner (SIGSTOP for
twice the driver's watchdog, then SIGCONT) with its clean recovery. Shipped defaults throughout."""

from __future__ import annotations

import signal
import time

import pytest

from reliability.stack import COMMAND_TIMEOUT, Stack, restarts

pytestmark = pytest.mark.integration


def test_each_node_killed_mid_hold_is_recovered_in_order(launch, client):
    stack = Stack(launch, "omni", client=client)
    r = restarts(stack, log=lambda line: None)
    # the driver: the planner says it holds blind, keeps the heartbeat, and the restarted driver gets the held
    # command (its sequence and setpoints), then the plan is reached (or held) again, never failed
    from jam_interfaces.msg import ExecutionState, ValveState

    assert r["driver_kill_event"] == ExecutionState.EVENT_BLIND, r
    assert r["held_plan_resent_with_its_sequence"] and r["driver_restart_reached"], r
    assert r["restarted_setpoints_match_held_command_pa"] < 1e-6, r
    # the model: the planner's closed loop does not need it
    assert r["model_dead_actuator_states"] == 0 and not r["model_dead_failed_reports"], r
    # the planner: the driver vents on its watchdog, and a new planner's commands are a new lifetime
    assert ValveState.FAULT_VENTED_WATCHDOG in r["planner_kill_vent_codes"], r
    assert r["command_timeout_s"] == COMMAND_TIMEOUT
    assert r["sequence_problems"] == [], r
    assert r["unsafe_commands"] == 0 and r["invalid_applied"] == 0 and all(r["alive"].values()), r


def test_a_planner_outage_vents_the_board_and_the_vent_sticks_until_a_new_target(launch, client):
    """SIGSTOP: the planner is silent as across a cut link. Its heartbeat, due when it resumes, must not
    undo the watchdog's vent; it reports the vent as failed and sends nothing more; a new target is held."""
    stack = Stack(launch, "omni", client=client)
    held = stack.reach(45, 135)["plan"]
    planner = stack.procs["planner"].proc
    s0, st = len(stack.execution), len(stack.states)
    planner.send_signal(signal.SIGSTOP)
    try:
        k, vented = stack.states.wait_match(lambda s: s.vented, st, 10 * COMMAND_TIMEOUT,
                                            "the driver's watchdog vent while the planner is stopped")
        assert vented.FAULT_VENTED_WATCHDOG in vented.fault_codes, list(vented.faults)
        time.sleep(COMMAND_TIMEOUT)
    finally:
        planner.send_signal(signal.SIGCONT)
    j, failed = stack.execution.wait_match(lambda m: m.phase == m.FAILED or m.event == m.EVENT_REACHED,
                                           s0, 20, "the planner's report of the vent once it resumed")
    assert failed.event == failed.EVENT_FAILED_VENTED, failed.message
    time.sleep(0.5)                       # a heartbeat sent just before the report can still be on its way
    c0 = len(stack.commands.items)
    time.sleep(3 * COMMAND_TIMEOUT)
    assert len(stack.commands.items) == c0, [c.sequence for c in stack.commands.items[c0:]]
    after_vent = stack.states.items[k:]
    assert all(s.vented for s in after_vent), next(s for s in after_vent if not s.vented)
    again = stack.reach(35, 270)
    assert again["plan"].command.sequence > held.command.sequence
    assert stack.unsafe_commands() == [] and all(stack.alive().values())
