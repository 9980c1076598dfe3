"""Two stacks in one domain and namespace: the driver serves one command source; a second planner is
refused (a FOREIGN_SOURCE fault naming it), says so, and fails its target; the first planner's plan
stays held and is never vented. A second driver makes the planners refuse new targets. Shipped
defaults throughout."""

from __future__ import annotations

import math
import time

import pytest

from harness import SCENES, stamp, wait_for

pytestmark = pytest.mark.integration

OMNI = ["--ros-args", "--params-file", str(SCENES / "omni.yaml")]


def direction(theta_deg: float, phi_deg: float):
    from geometry_msgs.msg import Vector3Stamped

    msg = Vector3Stamped()
    theta, phi = math.radians(theta_deg), math.radians(phi_deg)
    msg.vector.x, msg.vector.y, msg.vector.z = math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), \
        math.cos(theta)
    return msg


def test_a_second_planner_is_refused_and_the_first_keeps_its_plan_held(launch, client):
    from geometry_msgs.msg import Vector3Stamped
    from jam_interfaces.msg import ExecutionState, Plan, ValveCommand, ValveState

    launch("jam_controller", "valve_driver", *OMNI)
    first = launch("jam_controller", "planner", *OMNI)
    states = client.collect(ValveState, "valve_state", qos=2000)
    commands = client.collect(ValveCommand, "valve_command", qos=1000)
    execution = client.collect(ExecutionState, "execution_state", qos=100)
    plans = client.collect(Plan, "plan", qos=100)
    pub = client.publisher(Vector3Stamped, "target_direction")
    client.wait_for_subscribers(pub)
    wait_for(lambda: states, 30, "valve_state")
    pub.publish(direction(50, 90))
    wait_for(lambda: [m for m in list(execution) if m.event == m.EVENT_REACHED], 20, "the first planner reached")
    held = [p for p in list(plans) if p.command.sequence > 0][-1]
    owner = wait_for(lambda: [s.owner for s in list(states)[-5:] if s.owner], 5, "the board's owner")[-1]
    assert owner == held.command.source and owner.startswith("/jam/planner:")

    second = launch("jam_controller", "planner", *OMNI)
    second.wait_for_log("targets on", 30)
    client.wait_for_subscribers(pub, count=2)        # the target must reach the second planner too
    # Both planners subscribe to target_direction: the target reaches both, the driver applies the owner's
    # command and refuses the other's; what each did is told apart by the commands' sources.
    execution.clear()
    since = time.time()
    pub.publish(direction(40, 270))
    refused = wait_for(lambda: [s for s in list(states) if stamp(s) > since and any(
        c == ValveState.FAULT_FOREIGN_SOURCE for c in s.fault_codes)], 20, "a FOREIGN_SOURCE fault")[0]
    text = next(f for f, c in zip(refused.faults, refused.fault_codes) if c == ValveState.FAULT_FOREIGN_SOURCE)
    other = {c.source for c in list(commands) if c.source and c.source != owner}
    assert other and any(repr(o) in text for o in other) and repr(owner) in text, (text, other)
    said = wait_for(lambda: [m.message for m in list(execution) if m.event == m.EVENT_FOREIGN_OWNER], 20,
                    "a planner saying the board is commanded by the other")
    assert repr(owner) in said[0], said
    # The first planner's new target is applied (it owns the board); the second one's fails after its
    # execution_timeout, naming the owner. The board is never vented meanwhile.
    failed = wait_for(lambda: [m.message for m in list(execution) if m.phase == m.FAILED], 20,
                      "the second planner's failure")
    assert repr(owner) in failed[0], failed            # the line names the owner, for people
    window = [s for s in list(states) if stamp(s) > since]
    assert window and not any(s.vented for s in window), next(s.faults for s in window if s.vented)
    assert all(s.owner == owner for s in window[-20:])
    assert second.proc.poll() is None and first.proc.poll() is None


def test_a_second_driver_in_the_namespace_makes_the_planner_refuse_new_targets(launch, client):
    from geometry_msgs.msg import Vector3Stamped
    from jam_interfaces.msg import ExecutionState, Plan, ValveState

    launch("jam_controller", "valve_driver", *OMNI)
    launch("jam_controller", "planner", *OMNI)
    states = client.collect(ValveState, "valve_state", qos=2000)
    execution = client.collect(ExecutionState, "execution_state", qos=100)
    plans = client.collect(Plan, "plan", qos=100)
    pub = client.publisher(Vector3Stamped, "target_direction")
    client.wait_for_subscribers(pub)
    wait_for(lambda: states, 30, "valve_state")
    pub.publish(direction(50, 90))
    wait_for(lambda: [m for m in list(execution) if m.event == m.EVENT_REACHED], 20, "reached")
    launch("jam_controller", "valve_driver", *OMNI)
    wait_for(lambda: [m for m in list(execution) if m.event == m.EVENT_CONFLICT], 20,
             "the planner reporting two drivers")
    plans.clear()
    pub.publish(direction(30, 0))
    plan = wait_for(lambda: plans[:1], 10, "the plan of a target while two drivers run")[0]
    assert plan.status == Plan.INVALID and "2 valve drivers" in plan.message and plan.command.sequence == 0, \
        plan.message
