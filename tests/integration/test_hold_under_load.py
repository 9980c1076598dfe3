"""A held plan survives a busy machine: 60 s beside 4 CPU hogs on two cores, shipped defaults.

Nothing is raised for the load: the driver's command_timeout stays 1 s, the heartbeat its automatic
tenth of it, every tolerance as shipped. The hogs run at the stack's own niceness (no priorities:
docs/execution.md "On a real robot" says what a lab adds on top). Checked on the board's side: no
valve_state says vented, every measured chamber stays within the driver's settle tolerance of the
plan, and the plan is still acknowledged when the hogs stop.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest

from harness import SCENES, wait_for

pytestmark = [pytest.mark.integration,
              pytest.mark.skipif(os.environ.get("JAM_SOAK") != "1",
                                 reason="60 s beside 4 CPU hogs per scene: run by `make soak`, which sets JAM_SOAK=1 "
                                        "(too long, and too heavy for the other tests, for `make test`)")]

HOLD = 60.0               # s with the hogs beside the stack
HOGS = 4
COMMAND_TIMEOUT = 1.0     # s, the driver's shipped watchdog (read back from valve_state below)
SETTLE_TOLERANCE = 500.0  # Pa, the driver's shipped settle_tolerance: "near the plan"
PUBLISH_PERIOD = 0.01     # s, the driver's shipped 100 Hz


def direction_target():
    from geometry_msgs.msg import Vector3Stamped

    msg = Vector3Stamped()
    theta, phi = math.radians(50.0), math.radians(90.0)
    msg.vector.x, msg.vector.y, msg.vector.z = (math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi),
                                                math.cos(theta))
    return msg


def pose_target():
    """A pose the arm reaches with two jammed patterns at 9 and 7 kPa."""
    from geometry_msgs.msg import PoseStamped

    from jam_model import forward_kinematics
    from jam_model.scene import load_scene

    scene = load_scene(SCENES / "arm.yaml")
    patterns = [np.array([False, True, False, False]), np.array([False, False, True, True])]
    tip = forward_kinematics(scene.segments, patterns, np.array([9e3, 7e3]), scene.ogden).tip[:3, 3]
    msg = PoseStamped()
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in tip)
    return msg


@pytest.mark.parametrize("scene, topic, make_target", [("omni", "target_direction", direction_target),
                                                       ("arm", "target_pose", pose_target)])
def test_a_plan_held_60_s_beside_4_cpu_hogs_is_never_vented(launch, client, scene, topic, make_target):
    from jam_interfaces.msg import ExecutionState, Plan, ValveState

    from jam_controller.processes import CpuHogs

    args = ("--ros-args", "--params-file", str(SCENES / f"{scene}.yaml"))
    procs = [launch(package, executable, *args) for package, executable in
             (("jam_controller", "valve_driver"), ("jam_model", "model"), ("jam_controller", "planner"))]
    target = make_target()
    plans, execution = client.collect(Plan, "plan"), client.collect(ExecutionState, "execution_state")
    states = client.collect(ValveState, "valve_state", qos=1000)
    pub = client.publisher(type(target), topic)
    client.wait_for_subscribers(pub)
    wait_for(lambda: states, 30, "valve_state from the driver")
    pub.publish(target)
    plan = wait_for(lambda: plans[:1], 10, "a Plan")[0]
    assert plan.status == Plan.OK, plan.message
    done = wait_for(lambda: [m for m in list(execution) if m.outcome != m.OUTCOME_NONE], 20,
                    "execution_state reached or failed")
    assert done[0].event == done[0].EVENT_REACHED, done[0].message

    first = len(states)
    with CpuHogs(HOGS, HOLD + 5.0) as hogs:
        end = time.monotonic() + HOLD
        while time.monotonic() < end:
            time.sleep(0.5)
            vented = next((s for s in list(states)[first:] if s.vented), None)
            loaded = HOLD - (end - time.monotonic())
            assert vented is None, f"vented after {loaded:.1f} s beside the hogs: {list(vented.faults)}"
            assert hogs.running() == HOGS, "a CPU hog ended before the hold did"
    held = list(states)[first:]

    # The test process shares the two cores with the hogs and may miss states; a vent is sticky (every
    # later state says vented), so a quarter of the states is plenty to see one.
    assert len(held) >= 0.25 * HOLD / PUBLISH_PERIOD, f"only {len(held)} states in {HOLD} s"
    assert not any(s.vented for s in held), next(list(s.faults) for s in held if s.vented)
    assert held[-1].command_timeout == pytest.approx(COMMAND_TIMEOUT)
    planned = dict(zip(plan.command.chamber_names, plan.command.chamber_pressure))
    worst = max(abs(p - planned[n]) for s in held for n, p in zip(s.chamber_names, s.chamber_pressure) if n in planned)
    assert worst <= SETTLE_TOLERANCE, f"a chamber {worst:.0f} Pa off the plan while held beside the hogs"
    assert not [m for m in execution if m.phase == m.FAILED], [m.message for m in execution]
    # After the hogs: still held, the plan's command (or a trim of it) acknowledged.
    last = wait_for(lambda: [s for s in list(states)[len(held) + first:] if s.last_sequence >= plan.command.sequence],
                    5, "a valve_state after the hogs")[-1]
    assert not last.vented, list(last.faults)
    assert all(p.proc.poll() is None for p in procs), [p.name for p in procs if p.proc.poll() is not None]
