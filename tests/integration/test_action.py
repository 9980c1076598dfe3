"""The planner's reach_target action over real processes: feedback, result, preemption, cancel;
and the latched plan a late subscriber still receives."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harness import SCENES, stamp, wait_for

pytestmark = pytest.mark.integration

ARM = ["--ros-args", "--params-file", str(SCENES / "arm.yaml")]


def arm_target(pressures=(8e3, 11e3)):
    from jam_model import forward_kinematics
    from jam_model.scene import load_scene

    scene = load_scene(SCENES / "arm.yaml")
    patterns = [np.array([True, False, False, False]), np.array([False, True, True, False])]
    return forward_kinematics(scene.segments, patterns, np.array(pressures), scene.ogden).tip[:3, 3]


def pose_goal(target):
    from jam_interfaces.action import ReachTarget

    goal = ReachTarget.Goal(target_type=ReachTarget.Goal.TARGET_POSE)
    goal.header.frame_id = "jam_base"
    goal.pose.position.x, goal.pose.position.y, goal.pose.position.z = (float(v) for v in target)
    goal.pose.orientation.w = 1.0
    return goal


def start(launch, client, *planner_args):
    from rclpy.action import ActionClient

    from jam_interfaces.action import ReachTarget

    launch("jam_controller", "valve_driver", *ARM)
    launch("jam_model", "model", *ARM)
    launch("jam_controller", "planner", *ARM, *planner_args)
    action = ActionClient(client.node, ReachTarget, "reach_target")
    wait_for(lambda: action.server_is_ready(), 30, "the reach_target action server")
    client.wait_until_seen_by("/jam/planner")     # or the first goal response can be lost
    return action


def send(action, goal, feedback=None):
    future = action.send_goal_async(goal, feedback_callback=feedback)
    wait_for(future.done, 10, "the goal response")
    handle = future.result()
    assert handle.accepted
    return handle


def result_of(handle, timeout=20.0):
    future = handle.get_result_async()
    wait_for(future.done, timeout, "the goal result")
    return future.result().result


def test_a_pose_goal_gives_feedback_and_reaches(launch, client):
    from jam_interfaces.action import ReachTarget

    action = start(launch, client)
    feedback = []
    target = arm_target()
    result = result_of(send(action, pose_goal(target), feedback.append))
    assert result.outcome == ReachTarget.Result.REACHED, result.message
    assert result.message.startswith("reached: predicted pose within")
    assert result.plan.position_error <= 1e-3 and result.plan.command.sequence >= 1
    assert feedback, "no feedback before the result"
    phases = {f.feedback.phase for f in feedback}
    assert "settling" in phases
    tip = feedback[-1].feedback.measured_tip.position
    assert np.linalg.norm(np.array([tip.x, tip.y, tip.z]) - target) < 0.02
    judged = [f.feedback.predicted_error for f in feedback if not math.isnan(f.feedback.predicted_error)]
    assert judged and judged[-1] < 5e-3


def test_a_second_goal_preempts_the_first_and_cancel_releases(launch, client):
    from jam_interfaces.action import ReachTarget
    from jam_interfaces.msg import ValveCommand, ValveState

    action = start(launch, client)
    commands = client.collect(ValveCommand, "valve_command")
    states = client.collect(ValveState, "valve_state", qos=1000)
    first = send(action, pose_goal(arm_target((8e3, 11e3))))
    second = send(action, pose_goal(arm_target((5e3, 12e3))))
    preempted = result_of(first)
    assert preempted.outcome == ReachTarget.Result.PREEMPTED, preempted.message
    assert result_of(second).outcome == ReachTarget.Result.REACHED
    # A third goal, canceled while it runs: the default cancel_action is release.
    third = send(action, pose_goal(arm_target((10e3, 6e3))))
    cancel = third.cancel_goal_async()
    wait_for(cancel.done, 10, "the cancel response")
    canceled = result_of(third)
    assert canceled.outcome == ReachTarget.Result.CANCELED and "release" in canceled.message, canceled.message
    released_at = client.node.get_clock().now().nanoseconds * 1e-9     # after the planner released
    # States chosen by their stamps, not by when they arrived: on a loaded machine this client's reader can
    # lag, and the driver's first (vented, idle) states of start-up once arrived after the cancel.
    vented = wait_for(lambda: [s for s in list(states) if s.vented and stamp(s) > released_at], 5,
                      "the watchdog vent after the release")
    # the vent asked for by the release, not a lost planner's
    assert list(vented[0].fault_codes) == [ValveState.FAULT_VENTED_REQUEST], (list(vented[0].faults),
                                                                              vented[0].last_sequence)
    # Nothing sent after the release (each command is stamped when sent; a heartbeat sent just before the
    # release can still be on its way when the result arrives, so counting messages would race)
    late = [c.sequence for c in list(commands) if stamp(c) > released_at]
    assert not late, late


def test_cancel_vents_when_told_to(launch, client):
    from jam_interfaces.action import ReachTarget
    from jam_interfaces.msg import ValveCommand

    action = start(launch, client, "-p", "cancel_action:=vent")
    commands = client.collect(ValveCommand, "valve_command")
    handle = send(action, pose_goal(arm_target()))
    wait_for(lambda: commands, 10, "the goal's command")
    cancel = handle.cancel_goal_async()
    wait_for(cancel.done, 10, "the cancel response")
    result = result_of(handle)
    assert result.outcome == ReachTarget.Result.CANCELED and "vent" in result.message
    wait_for(lambda: [c for c in list(commands) if c.vent], 5, "a vent command")


def test_a_late_subscriber_gets_the_last_plan_and_status(launch, client):
    from jam_interfaces.action import ReachTarget
    from jam_interfaces.msg import ExecutionState, Plan
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    action = start(launch, client)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    published = []  # every status line, as an early subscriber sees them
    client.node.create_subscription(String, "execution_status", published.append, latched)
    result = result_of(send(action, pose_goal(arm_target())))
    assert result.outcome == ReachTarget.Result.REACHED
    wait_for(lambda: published, 10, "a status line")
    before = len(published)
    plans, status, execution = [], [], []
    client.node.create_subscription(Plan, "plan", plans.append, latched)
    client.node.create_subscription(String, "execution_status", status.append, latched)
    client.node.create_subscription(ExecutionState, "execution_state", execution.append, latched)
    plan = wait_for(lambda: plans[:1], 10, "the last plan, published before this subscription")[0]
    assert plan.command.sequence == result.plan.command.sequence
    # The late subscriber's first line is the latest one published before it subscribed (or one
    # published while it was matching: the hold may add lines, e.g. the measured tip's report).
    first = wait_for(lambda: status[:1], 10, "the last status")[0].data
    assert first in [m.data for m in published[before - 1:]]
    # The typed state beside it: the held plan, reached (later lines of the hold keep its outcome).
    state = wait_for(lambda: execution[:1], 10, "the last execution_state")[0]
    assert state.plan_sequence == plan.command.sequence and state.outcome == state.OUTCOME_REACHED, state
    assert state.phase == state.HOLDING, state
