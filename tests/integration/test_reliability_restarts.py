"""Nodes killed (SIGKILL) mid-hold and started again; a flood of targets at 1 kHz.

Shipped defaults throughout (driver command_timeout 1 s, planner execution_timeout 5 s).
"""

from __future__ import annotations

import os

import pytest

from reliability.stack import COMMAND_TIMEOUT, PUBLISH_PERIOD, Stack, flood, restarts

pytestmark = [pytest.mark.integration,
              pytest.mark.skipif(os.environ.get("JAM_SOAK") != "1",
                                 reason="timing under load (restarts, flood, two hosts with loss): run by `make soak`, "
                                        "which sets JAM_SOAK=1; they failed by chance on a loaded 2-core machine")]

FLOOD_SECONDS = float(os.environ.get("JAM_FLOOD_SECONDS", "3"))   # make soak: 10
EXECUTION_TIMEOUT = 5.0     # s, the planner's shipped execution_timeout: 'holding blind' after this silence


def test_driver_model_and_planner_killed_mid_hold_are_survived_and_recovered(launch, client):
    from jam_interfaces.msg import ValveState

    stack = Stack(launch, "omni", client=client)
    r = restarts(stack)
    # the driver: noticed within execution_timeout (+ the 20 ms tick, + delivery), heartbeat kept, re-sent, reached
    assert EXECUTION_TIMEOUT <= r["driver_kill_reported_after_s"] <= EXECUTION_TIMEOUT + 0.5, r
    assert r["heartbeats_per_s_while_blind"] >= 8, r          # a tenth of the 1 s watchdog (10 Hz)
    assert r["held_plan_resent_with_its_sequence"] and r["driver_restart_reached"], r
    assert r["restarted_setpoints_match_held_command_pa"] < 1e-6, r
    # the model: the planner's closed loop does not need it
    assert r["model_dead_actuator_states"] == 0 and not r["model_dead_failed_reports"], r
    # the planner: the driver's watchdog vents within command_timeout plus one period (+ delivery)
    assert r["command_timeout_s"] == COMMAND_TIMEOUT
    assert COMMAND_TIMEOUT <= r["planner_kill_silence_to_vent_s"] <= COMMAND_TIMEOUT + PUBLISH_PERIOD + 0.1, r
    assert ValveState.FAULT_VENTED_WATCHDOG in r["planner_kill_vent_codes"], r
    assert r["sequence_problems"] == [], r
    assert r["unsafe_commands"] == 0 and r["invalid_applied"] == 0 and all(r["alive"].values()), r


def test_a_1_khz_flood_of_targets_keeps_the_newest_bounded_memory_and_latency(launch, client):
    """Bounds fixed before measuring: the newest target planned within 0.25 s (a quarter of the driver's
    watchdog), the planner's RSS grows by less than 20 MB (2 kB per target of a 10 s flood)."""
    stack = Stack(launch, "omni", client=client)
    r = flood(stack, rate=1000.0, duration=FLOOD_SECONDS)
    assert r["sent_rate_hz"] >= 900, r
    assert r["last_plan_is_last_target"], r
    assert r["dropped"] > 0 and r["planned"] + r["dropped"] <= r["sent"], r
    assert r["last_target_latency_s"] <= 0.25, r
    assert (r["latency_max_s"] is not None and
            r["latency_max_s"] <= 0.25), {k: v for k, v in r.items() if k != "rss_samples"}
    assert r["rss_kb_max"] - r["rss_kb_before"] < 20_000, r["rss_samples"]
    assert all(r["alive"].values()) and r["unsafe_commands"] == 0, r
