"""What must send no command sends none, asserted on the command stream and on the board: UNREACHABLE
and INVALID topic targets, UNREACHABLE and INVALID goals (which end at once with their outcome), and
dry runs (whose plan carries sequence 0). A valid target at the end proves the subscriptions that saw
nothing were matched."""

from __future__ import annotations

import math
import time

import pytest

from harness import SCENES, stamp, wait_for

pytestmark = pytest.mark.integration

ARM = ["--ros-args", "--params-file", str(SCENES / "arm.yaml")]
QUIET = 1.0     # s: how long nothing may be sent (or measured on the board) after a target that sends nothing


def test_unreachable_invalid_and_dry_run_targets_send_nothing_and_move_nothing(launch, client):
    from geometry_msgs.msg import PoseStamped
    from jam_interfaces.action import ReachTarget
    from jam_interfaces.msg import Plan, ValveCommand, ValveState
    from rcl_interfaces.srv import SetParameters
    from rclpy.action import ActionClient
    from rclpy.parameter import Parameter

    launch("jam_controller", "valve_driver", *ARM)
    launch("jam_controller", "planner", *ARM)
    plans = client.collect(Plan, "plan")
    commands = client.collect(ValveCommand, "valve_command", qos=100)
    states = client.collect(ValveState, "valve_state", qos=1000)
    pub = client.publisher(PoseStamped, "target_pose")
    client.wait_for_subscribers(pub)
    action = ActionClient(client.node, ReachTarget, "reach_target")
    wait_for(action.server_is_ready, 30, "the reach_target action server")
    client.wait_until_seen_by("/jam/planner")
    # The command stream is matched before anything is judged on it (else "nothing sent" proves nothing).
    command_sub = next(s for s in client.node.subscriptions if s.topic_name == "/jam/valve_command")
    wait_for(lambda: command_sub.get_publisher_count() >= 1, 30, "the planner's valve_command matched")
    wait_for(lambda: states, 30, "valve_state")

    def board_idle(since: float) -> None:
        """No command, and the board measured nothing but the rest state, for QUIET s after ``since``."""
        wait_for(lambda: [s for s in list(states) if stamp(s) > since + QUIET], QUIET + 10, "valve states")
        assert not commands, [(c.sequence, list(c.fiber_jammed), list(c.chamber_pressure)) for c in commands]
        window = [s for s in list(states) if stamp(s) > since]
        assert all(s.last_sequence == 0 and not any(s.fiber_valve_open) and max(s.chamber_setpoint) == 0.0
                   and max(s.chamber_pressure) < 250.0 for s in window), window[-1]

    def pose(x, y, z):
        msg = PoseStamped()
        msg.header.frame_id = "jam_base"
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = x, y, z
        msg.pose.orientation.w = 1.0
        return msg

    def plan_for(msg, what):
        plans.clear()
        sent = time.time()
        pub.publish(msg)
        plan = wait_for(lambda: plans[:1], 10, f"the plan of the {what} target")[0]
        return plan, sent

    # Topic targets: unreachable (2 m away, the arm reaches ~0.3 m), invalid (NaN).
    plan, sent = plan_for(pose(2.0, 0.0, 0.0), "unreachable")
    assert plan.status == Plan.UNREACHABLE and plan.position_error > 1.0, (plan.status, plan.message)
    assert plan.command.sequence == 0
    board_idle(sent)
    plan, sent = plan_for(pose(math.nan, 0.0, 0.2), "NaN")
    assert plan.status == Plan.INVALID and "finite" in plan.message, plan.message
    board_idle(sent)

    # Goals: each ends at once with its outcome and sends nothing.
    R = ReachTarget.Result
    for position, outcome in (((2.0, 0.0, 0.0), R.UNREACHABLE), ((math.nan, 0.0, 0.2), R.INVALID)):
        goal = ReachTarget.Goal(target_type=ReachTarget.Goal.TARGET_POSE)
        goal.header.frame_id = "jam_base"
        goal.pose = pose(*position).pose
        sent = time.time()
        future = action.send_goal_async(goal)
        wait_for(future.done, 10, "the goal response")
        result = future.result().get_result_async()
        wait_for(result.done, 10, f"the result of a goal that cannot be executed ({position})")
        assert result.result().result.outcome == outcome, result.result().result.message
        assert result.result().result.plan.command.sequence == 0
        board_idle(sent)

    # A dry run: a valid target is planned (OK, sequence 0) and nothing is sent.
    setter = client.service_client(SetParameters, "planner/set_parameters", "/jam/planner")
    future = setter.call_async(SetParameters.Request(parameters=[Parameter("dry_run", value=True).to_parameter_msg()]))
    wait_for(future.done, 10, "setting dry_run")
    assert future.result().results[0].successful
    reachable = pose(0.05, 0.02, 0.2)
    plan, sent = plan_for(reachable, "dry-run")
    assert plan.status in (Plan.OK, Plan.APPROXIMATE), plan.message
    assert plan.command.sequence == 0 and plan.command.chamber_names, plan.command
    board_idle(sent)
    goal = ReachTarget.Goal(target_type=ReachTarget.Goal.TARGET_POSE)
    goal.pose = reachable.pose
    sent = time.time()
    future = action.send_goal_async(goal)
    wait_for(future.done, 10, "the dry-run goal response")
    result = future.result().get_result_async()
    wait_for(result.done, 10, "the dry-run goal result")
    outcome = result.result().result
    assert outcome.outcome == R.DRY_RUN and outcome.plan.command.sequence == 0 and outcome.plan.command.chamber_names, \
        (outcome.outcome, outcome.message)
    board_idle(sent)

    # The same target with dry_run off: one command, applied by the board.
    future = setter.call_async(SetParameters.Request(parameters=[Parameter("dry_run", value=False).to_parameter_msg()]))
    wait_for(future.done, 10, "clearing dry_run")
    plan, _ = plan_for(reachable, "executed")
    assert plan.command.sequence >= 1
    wait_for(lambda: [s for s in list(states) if s.last_sequence == plan.command.sequence and
                      max(s.chamber_pressure) > 1e3], 10, "the executed target on the board")
    assert {c.sequence for c in commands} >= {plan.command.sequence}
