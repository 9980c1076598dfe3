"""The stack as a new user starts it: shipped defaults, a target, and the plan is held.

No test here overrides the driver's ``command_timeout``: the planner's heartbeat must keep a
reached plan alive against the watchdog as shipped (1 s), for many times that timeout.
"""

from __future__ import annotations

import math
import os
from types import SimpleNamespace

import numpy as np
import pytest

from harness import SCENES, stamp, wait_for

pytestmark = pytest.mark.integration

COMMAND_TIMEOUT = 1.0     # s, the driver's shipped default (read back from valve_state below)
SETTLE_TOLERANCE = 500.0  # Pa, the driver's shipped settle_tolerance
PUBLISH_PERIOD = 0.01     # s, the driver's shipped publish_rate of 100 Hz
# watchdog timeouts the arm pose is held for: 10 (1000 noisy states, 100 heartbeats) in `make test`, 30 in `make soak`
ARM_HOLD = 30 if os.environ.get("JAM_SOAK") == "1" else 10


def start_stack(launch, client, target_type, topic, *args):
    from jam_interfaces.msg import ExecutionState, Plan, ValveCommand, ValveState

    for package, executable in (("jam_controller", "valve_driver"), ("jam_model", "model"),
                                ("jam_controller", "planner")):
        launch(package, executable, *args)
    stack = SimpleNamespace(plans=client.collect(Plan, "plan"), commands=client.collect(ValveCommand, "valve_command"),
                            states=client.collect(ValveState, "valve_state", qos=1000),
                            execution=client.collect(ExecutionState, "execution_state"),
                            pub=client.publisher(target_type, topic))
    client.wait_for_subscribers(stack.pub)
    wait_for(lambda: stack.states, 30, "valve_state from the driver")
    return stack


def trigger(client, name: str) -> str:
    from std_srvs.srv import Trigger

    service = client.service_client(Trigger, name, "/jam/planner")
    future = service.call_async(Trigger.Request())
    wait_for(future.done, 10, f"the {name} response")
    assert future.result().success
    return future.result().message


def outcome(execution, plan, timeout=20.0):
    """The first execution_state that says how following ``plan`` went: held (reached or approximate) or failed."""
    return wait_for(lambda: [m for m in list(execution) if m.plan_sequence == plan.command.sequence and
                             m.outcome != m.OUTCOME_NONE], timeout, "execution_state reached or failed")[0]


def reached(stack, plan, timeout=20.0):
    done = outcome(stack.execution, plan, timeout)
    assert done.event in (done.EVENT_REACHED, done.EVENT_ACHIEVABLE), [m.message for m in stack.execution]
    return done


def assert_held(stack, plan, seconds: float) -> None:
    """For ``seconds`` after now: never vented, every chamber within the settle tolerance of the plan."""
    import time

    first = len(stack.states)
    time.sleep(seconds)
    held = list(stack.states)[first:]
    assert len(held) > 0.5 * seconds / PUBLISH_PERIOD, f"only {len(held)} states in {seconds} s"
    assert held[-1].command_timeout == pytest.approx(COMMAND_TIMEOUT)
    assert not any(s.vented for s in held), next(s.faults for s in held if s.vented)
    planned = dict(zip(plan.command.chamber_names, plan.command.chamber_pressure))
    worst = max(abs(p - planned[n]) for s in held for n, p in zip(s.chamber_names, s.chamber_pressure))
    assert worst <= SETTLE_TOLERANCE, f"a chamber {worst:.0f} Pa off the plan while held"
    assert not [m.message for m in stack.execution if m.phase == m.FAILED]


def test_a_direction_is_held_for_ten_watchdog_timeouts_with_no_parameters_at_all(launch, client):
    from geometry_msgs.msg import Vector3Stamped
    from jam_interfaces.msg import Plan

    stack = start_stack(launch, client, Vector3Stamped, "target_direction")
    msg = Vector3Stamped()
    theta, phi = math.radians(50.0), math.radians(90.0)
    msg.vector.x, msg.vector.y, msg.vector.z = (math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi),
                                                math.cos(theta))
    stack.pub.publish(msg)
    plan = wait_for(lambda: stack.plans[:1], 10, "a Plan")[0]
    assert plan.status == Plan.OK, plan.message
    reached(stack, plan)
    assert_held(stack, plan, 10 * COMMAND_TIMEOUT)
    # The heartbeat resends the plan's own sequence: nothing new was applied while holding.
    assert {c.sequence for c in stack.commands} == {plan.command.sequence}
    assert len(stack.commands) >= 10 * COMMAND_TIMEOUT / (COMMAND_TIMEOUT / 2)


def test_an_arm_pose_is_held_with_the_scene_file_only_and_noise_causes_no_trim(launch, client):
    """ARM_HOLD watchdog timeouts (10; 30 under `make soak`); the arm's tip moves ~39 um per Pa of seg0,
    so the shipped 20 Pa sensor noise is ~0.8 mm of raw tip noise against the 1 mm tolerance: no trim may come of it."""
    from geometry_msgs.msg import PoseStamped
    from jam_interfaces.msg import Plan

    from jam_model import forward_kinematics
    from jam_model.scene import load_scene

    scene = load_scene(SCENES / "arm.yaml")
    patterns = [np.array([False, True, False, False]), np.array([False, False, True, True])]
    target = forward_kinematics(scene.segments, patterns, np.array([9e3, 7e3]), scene.ogden).tip[:3, 3]
    stack = start_stack(launch, client, PoseStamped, "target_pose", "--ros-args", "--params-file",
                        str(SCENES / "arm.yaml"))
    msg = PoseStamped()
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in target)
    stack.pub.publish(msg)
    plan = wait_for(lambda: stack.plans[:1], 10, "a Plan")[0]
    assert plan.status == Plan.OK, plan.message
    reached(stack, plan)
    assert_held(stack, plan, ARM_HOLD * COMMAND_TIMEOUT)
    hold_reports = [m.message for m in stack.execution if m.phase in (m.HOLDING, m.HOLDING_BLIND) and
                    m.event not in (m.EVENT_REACHED, m.EVENT_TIP_NOTE)]
    assert not hold_reports, [m.message for m in stack.execution]


def test_release_lets_the_watchdog_vent_and_stop_vents_at_once(launch, client):
    from geometry_msgs.msg import Vector3Stamped
    from jam_interfaces.msg import ValveState

    stack = start_stack(launch, client, Vector3Stamped, "target_direction")
    msg = Vector3Stamped()
    msg.vector.x, msg.vector.z = 0.5, 0.8
    stack.pub.publish(msg)
    reached(stack, wait_for(lambda: stack.plans[:1], 10, "a Plan")[0])
    # release: the heartbeat ends; the driver keeps the command until command_timeout after the release
    # command, then vents as asked (not a fault: a released board is idle).
    stack.execution.clear()
    assert "no longer held" in trigger(client, "release")
    released_at = client.node.get_clock().now().nanoseconds * 1e-9
    # (states by their stamps, not their arrival: a loaded client's reader can lag)
    vented = wait_for(lambda: [s for s in list(stack.states) if s.vented and stamp(s) > released_at],
                      5 * COMMAND_TIMEOUT, "the watchdog to vent after release")[0]
    # (stamps, not counts: a heartbeat sent just before the release can still be on its way)
    assert not [c for c in list(stack.commands) if stamp(c) > released_at], "a command was sent after release"
    last_command = max(stamp(c) for c in stack.commands)
    silence = stamp(vented) - last_command
    assert COMMAND_TIMEOUT <= silence <= COMMAND_TIMEOUT + PUBLISH_PERIOD + 0.1, silence
    assert list(vented.fault_codes) == [ValveState.FAULT_VENTED_REQUEST], (list(vented.faults), vented.fault_codes)
    wait_for(lambda: [m for m in list(stack.execution) if m.event == m.EVENT_RELEASED], 5, "released reported")
    # A new target leaves the vented state and is held again; stop then vents within one period.
    stack.plans.clear()
    stack.pub.publish(msg)
    reached(stack, wait_for(lambda: stack.plans[:1], 10, "a Plan")[0])
    stopped_at = client.node.get_clock().now().nanoseconds * 1e-9
    assert trigger(client, "stop").startswith("stopped")
    vent_command = wait_for(lambda: [c for c in list(stack.commands) if c.vent], 5, "the vent command")[0]
    vented = wait_for(lambda: [s for s in list(stack.states) if s.vented and stamp(s) > stopped_at], 5,
                      "the driver vented")[0]
    assert vented.last_sequence == vent_command.sequence
    assert stamp(vented) - stamp(vent_command) <= PUBLISH_PERIOD + 0.05
    wait_for(lambda: [m for m in list(stack.execution) if m.event == m.EVENT_STOPPED], 5, "stopped reported")
    import time

    # The vent command is resent only until a state shows it (a lossy link could lose it): once the
    # planner has seen the vented state, nothing more; and nothing but that vent after the stop.
    time.sleep(0.5)
    after = len(stack.commands)
    time.sleep(3 * COMMAND_TIMEOUT)
    assert len(stack.commands) == after, "commands were sent after stop"
    since_stop = list(stack.commands)[list(stack.commands).index(vent_command):]
    assert all(c.vent and c.sequence == vent_command.sequence for c in since_stop), since_stop
    assert all(s.vented for s in list(stack.states)[-10:])


def test_dry_run_and_heartbeat_change_at_run_time_and_bad_values_are_refused(launch, client):
    from geometry_msgs.msg import Vector3Stamped
    from jam_interfaces.msg import Plan
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    stack = start_stack(launch, client, Vector3Stamped, "target_direction")
    setter = client.service_client(SetParameters, "planner/set_parameters", "/jam/planner")

    def set_param(name, value):
        if isinstance(value, bool):
            v = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
        else:
            v = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
        future = setter.call_async(SetParameters.Request(parameters=[Parameter(name=name, value=v)]))
        wait_for(future.done, 10, f"the answer to setting {name}")
        return future.result().results[0]

    assert set_param("dry_run", True).successful
    # The command stream is matched first: else "no command from the dry run" would prove nothing.
    command_sub = next(s for s in client.node.subscriptions if s.topic_name == "/jam/valve_command")
    wait_for(lambda: command_sub.get_publisher_count() >= 1, 30, "the planner's valve_command matched")
    msg = Vector3Stamped()
    msg.vector.y, msg.vector.z = 0.6, 0.8
    stack.pub.publish(msg)
    plan = wait_for(lambda: stack.plans[:1], 10, "a dry-run Plan")[0]
    assert plan.status == Plan.OK
    assert plan.command.sequence == 0 and plan.command.chamber_names     # planned, with no sequence: not sent
    assert set_param("dry_run", False).successful
    stack.pub.publish(msg)
    wait_for(lambda: stack.commands, 10, "a valve_command once dry_run is off again")
    assert {c.sequence for c in stack.commands} == {stack.plans[-1].command.sequence}   # none from the dry run
    # The planner knows the driver's 1 s watchdog from valve_state: a 0.9 s heartbeat is refused.
    refused = set_param("heartbeat_period", 0.9)
    assert not refused.successful and "command_timeout" in refused.reason
    assert not set_param("settle_time", -1.0).successful           # out of its range
    assert set_param("heartbeat_period", 0.2).successful


def test_closed_loop_off_reports_the_open_loop_error_instead_of_reached(launch, client):
    """A leak makes the regulator settle low; without the closed loop that is reported as it is."""
    from geometry_msgs.msg import PoseStamped

    from jam_model import forward_kinematics
    from jam_model.scene import load_scene

    scene = load_scene(SCENES / "arm.yaml")
    patterns = [np.array([False, False, True, False]), np.array([True, False, False, False])]
    target = forward_kinematics(scene.segments, patterns, np.array([10e3, 9e3]), scene.ogden).tip[:3, 3]
    args = ["--ros-args", "--params-file", str(SCENES / "arm.yaml")]
    launch("jam_controller", "valve_driver", *args, "-p", "sim.fault.leak_channel:=seg0",
           "-p", "sim.fault.leak_conductance:=3e-9")
    launch("jam_model", "model", *args)
    launch("jam_controller", "planner", *args, "-p", "closed_loop:=false")
    from jam_interfaces.msg import ExecutionState, Plan

    execution, plans = client.collect(ExecutionState, "execution_state"), client.collect(Plan, "plan")
    pub = client.publisher(PoseStamped, "target_pose")
    client.wait_for_subscribers(pub)
    msg = PoseStamped()
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in target)
    pub.publish(msg)
    done = outcome(execution, wait_for(lambda: plans[:1], 10, "a Plan")[0])
    assert done.event == done.EVENT_OPEN_LOOP and done.outcome == done.OUTCOME_HELD_APPROXIMATE, done.message
    assert done.predicted_error > 1e-3        # m, the position_tolerance: this is not reached


def filtered_errors(scene, states, planned_tip, tau=0.2):
    """m: the tip predicted (library) from exponentially filtered measured chamber pressures (time
    constant ``tau`` s, an observer of our own) against the planned tip, one value per state."""
    from jam_model import forward_kinematics
    from jam_model.measurement import chain_inputs, chamber_inputs, measured_inputs

    errors, filtered, previous = [], None, None
    for s in states:
        t, p = stamp(s), np.array(s.chamber_pressure)
        filtered = p if filtered is None else filtered + (1 - math.exp(-(t - previous) / tau)) * (p - filtered)
        previous = t
        fibers = measured_inputs(scene, list(s.fiber_names), list(s.fiber_pressure), scene.jam_threshold)
        patterns, pressures = chain_inputs(scene.segments, fibers,
                                           chamber_inputs(scene, list(s.chamber_names), list(filtered)))
        tip = forward_kinematics(scene.segments, patterns, pressures, scene.ogden).tip[:3, 3]
        errors.append(float(np.linalg.norm(tip - planned_tip)))
    return np.array(errors)


def test_a_leak_that_grows_during_the_hold_is_trimmed_and_the_pose_kept(launch, client, request):
    """The board's fault switch opens a leak on seg0 after the plan is reached and widens it twice
    (each step lowers the regulated pressure by ~15 Pa, ~0.6 mm of tip): for 30 s the filtered pose
    stays within position_tolerance by re-trims, which are reported with the setpoint offset.
    A quieter sensor (5 Pa) than the shipped one, so that the test's own observer can resolve it."""
    import time

    if request.config.getoption("--board") != "sim":
        pytest.skip("switches the leak through the driver's sim.fault.* parameters; with --board serial or modbus "
                    "the simulation (and its fault switches) lives in the board process")

    from geometry_msgs.msg import PoseStamped
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    from jam_model import forward_kinematics
    from jam_model.scene import load_scene

    scene = load_scene(SCENES / "arm.yaml")
    patterns = [np.array([False, False, True, False]), np.array([True, False, False, False])]
    target = forward_kinematics(scene.segments, patterns, np.array([10e3, 9e3]), scene.ogden).tip[:3, 3]
    args = ["--ros-args", "--params-file", str(SCENES / "arm.yaml")]
    launch("jam_controller", "valve_driver", *args, "-p", "sim.noise_std:=5.0")
    launch("jam_model", "model", *args)
    launch("jam_controller", "planner", *args)
    from jam_interfaces.msg import ExecutionState, Plan, ValveState

    execution = client.collect(ExecutionState, "execution_state")
    plans = client.collect(Plan, "plan")
    states = client.collect(ValveState, "valve_state", qos=5000)
    pub = client.publisher(PoseStamped, "target_pose")
    client.wait_for_subscribers(pub)
    setter = client.service_client(SetParameters, "valve_driver/set_parameters", "/jam/valve_driver")

    def switch(name, value):
        kind = ParameterType.PARAMETER_STRING if isinstance(value, str) else ParameterType.PARAMETER_DOUBLE
        v = ParameterValue(type=kind, string_value=value) if isinstance(value, str) else \
            ParameterValue(type=kind, double_value=value)
        future = setter.call_async(SetParameters.Request(parameters=[Parameter(name=name, value=v)]))
        wait_for(future.done, 10, f"setting {name}")
        assert future.result().results[0].successful, future.result().results[0].reason

    msg = PoseStamped()
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in target)
    pub.publish(msg)
    plan = wait_for(lambda: plans[:1], 10, "a Plan")[0]
    assert outcome(execution, plan).event == ExecutionState.EVENT_REACHED
    time.sleep(1.0)
    first = len(states)
    switch("sim.fault.leak_conductance", 1.2e-10)
    switch("sim.fault.leak_channel", "seg0")
    time.sleep(10.0)
    switch("sim.fault.leak_conductance", 2.4e-10)
    time.sleep(10.0)
    switch("sim.fault.leak_conductance", 3.6e-10)
    time.sleep(10.0)
    held = list(states)[first:]
    planned = np.array([plan.predicted_tip.position.x, plan.predicted_tip.position.y, plan.predicted_tip.position.z])
    errors = filtered_errors(scene, held, planned)
    reports = [m.message for m in execution]
    trims = [m.message for m in execution if m.phase == m.HOLDING and m.event == m.EVENT_TRIM]
    assert len(trims) >= 2, reports
    assert "setpoint offsets seg0 +" in trims[-1]          # what the line tells people: the leak's side
    assert not any(s.vented for s in held) and not [m for m in execution if m.phase == m.FAILED], reports
    # After the first second (the observer's own filter starting up): within tolerance throughout.
    assert errors[100:].max() <= 1e-3, f"filtered pose {errors[100:].max() * 1e3:.3f} mm off; {reports}"


def test_the_arm_target_at_the_pressure_limit_gives_the_same_outcome_20_times(launch, client):
    """(0, 0, -300) mm is out of reach; its plan puts both chambers at the planning limit. With the
    trim headroom every execution ends the same way, never as a noise-dependent failure."""
    from geometry_msgs.msg import PoseStamped
    from jam_interfaces.msg import ExecutionState, Plan

    stack = start_stack(launch, client, PoseStamped, "target_pose", "--ros-args", "--params-file",
                        str(SCENES / "arm.yaml"))
    outcomes, statuses = [], set()
    for k in range(20):
        stack.plans.clear()
        msg = PoseStamped()
        msg.pose.position.z = -0.3 if k % 2 == 0 else -0.30001     # a new target each time
        stack.pub.publish(msg)
        plan = wait_for(lambda: stack.plans[:1], 10, f"plan {k}")[0]
        statuses.add(plan.status)
        assert plan.status == Plan.APPROXIMATE, plan.message
        assert max(plan.command.chamber_pressure) <= 15e3 - 500.0 + 1e-6      # within the headroom
        outcomes.append(outcome(stack.execution, plan).event)
    assert outcomes == [ExecutionState.EVENT_REACHED] * 20, outcomes
    assert len(statuses) == 1
