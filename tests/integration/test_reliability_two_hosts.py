"""The driver on one "host", planner and model on another (two network namespaces and a veth),
discovery confined to that link (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET inside the namespaces only): a held
plan, a 2 s outage (veth down) and its recovery, then 10 % packet loss (nftables). One run for the module.
Skipped, with the reason printed, where namespaces or nftables cannot be made. Delay is not measured (no
netem here)."""

from __future__ import annotations

import os

import pytest

from reliability import netns
from reliability.stack import COMMAND_TIMEOUT, PUBLISH_PERIOD, two_hosts_run

pytestmark = [pytest.mark.integration,
              pytest.mark.skipif(os.environ.get("JAM_SOAK") != "1",
                                 reason="timing under load (restarts, flood, two hosts with loss): run by `make soak`, "
                                        "which sets JAM_SOAK=1; they failed by chance on a loaded 2-core machine")]

LOSS_SECONDS = float(os.environ.get("JAM_LOSS_SECONDS", "8"))       # make soak: 30


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    reason = netns.why_not()
    if reason:
        print(f"SKIPPED two-host tests: {reason}")
        pytest.skip(reason)
    r = two_hosts_run(tmp_path_factory.mktemp("two_hosts"), int(os.environ["ROS_DOMAIN_ID"]),
                      loss_seconds=LOSS_SECONDS, hold_seconds=3.0)
    print(r)
    return r


def test_two_hosts_hold_a_plan_and_recover_cleanly_from_a_2_s_outage(run):
    r = run
    from jam_interfaces.msg import ExecutionState, ValveState

    assert r["first_outcome"] == ExecutionState.OUTCOME_REACHED, r
    p = r["clean_hold"]
    assert p["vented_states"] == 0 and p["commands_in_order"], p
    assert p["commands_at_driver_host"] >= 2 * p["seconds"], p      # heartbeats at ~3 Hz got through
    # the outage: the driver's watchdog vents within command_timeout (+ a period, + the probe's delivery)
    assert COMMAND_TIMEOUT <= r["outage_vent_after_last_command_s"] <= COMMAND_TIMEOUT + PUBLISH_PERIOD + 0.4, r
    assert r["outage_vent_after_link_down_s"] <= COMMAND_TIMEOUT + PUBLISH_PERIOD + 0.4, r
    assert ValveState.FAULT_VENTED_WATCHDOG in r["outage_vent_codes"], r
    # clean recovery (docs/reliability.md): the vent sticks, the planner reports failed and sends nothing more,
    # a new target is reached and held
    assert r["outage_event"] == ExecutionState.EVENT_FAILED_VENTED, r
    assert r["stayed_vented_until_new_target"] and r["commands_after_failed"] == 0, r
    assert r["recovered"] and r["held_after_recovery"], r


def test_under_10_percent_loss_commands_arrive_in_order_and_nothing_dies(run):
    r = run
    assert r["lossy_hold"]["commands_in_order"] and r["all_commands_in_order"], r
    assert r["driver_sequence_never_back"] and all(r["alive"].values()), r


def test_under_10_percent_loss_the_held_plan_is_not_vented(run):
    """Each heartbeat (10 per watchdog period) arrives or is lost on its own at the driver's best-effort
    reader: the held plan survives 10 % loss. With a reliable reader (one lost sample held the later ones
    back for 2-4 s until Fast DDS repaired it) and 3 heartbeats per period it was vented in most runs."""
    p = run["lossy_hold"]
    assert p["vented_states"] == 0 and p["first_vent_after_s"] is None, p
    assert p["driver_states"] > 50 * p["seconds"], p            # the driver kept publishing at ~100 Hz
