"""The ``target`` tool, run as a user runs it (its installed executable, a process of its own),
against a stand-in planner in the test process: an rclpy ActionServer for ReachTarget, the solve,
stop and release services and a valve_state publisher. So the tool is tested without the real
planner's action server; an end-to-end test against the planner belongs with that server."""

from __future__ import annotations

import subprocess
import time

import pytest

from harness import resolve_executable


APPROXIMATE_X = 0.123    # m: the stand-in holds a pose goal with this x as HELD_APPROXIMATE


@pytest.fixture
def standin(client):
    from jam_interfaces.action import ReachTarget
    from jam_interfaces.msg import Plan, ValveCommand, ValveState
    from jam_interfaces.srv import Solve
    from jam_model.qos import COMMAND, LATCHED, STATE
    from rclpy.action import ActionServer
    from std_srvs.srv import Trigger

    node = client.node
    if not node.has_parameter("scene"):
        node.declare_parameter("scene", "gripper")      # the scene the planner reports (recorded bags keep it)
    seen = {"goals": [], "solve": [], "stop": 0, "release": 0}
    plan_pub = node.create_publisher(Plan, "plan", LATCHED)
    command_pub = node.create_publisher(ValveCommand, "valve_command", COMMAND)
    state_pub = node.create_publisher(ValveState, "valve_state", STATE)

    def execute(handle):
        goal = handle.request
        seen["goals"].append(goal)
        plan = Plan(status=2 if goal.pose.position.z < 0 else 0, position_error=0.4e-3, message="stand-in")
        plan_pub.publish(plan)
        command_pub.publish(ValveCommand(sequence=len(seen["goals"])))
        for trims in range(2):
            feedback = ReachTarget.Feedback(phase="settling", trims=trims, predicted_error=1e-3 / (trims + 1),
                                            predicted_error_std=1e-5)
            feedback.measured_tip.position.z = 0.1
            handle.publish_feedback(feedback)
            time.sleep(0.05)
        handle.succeed()
        outcome = ReachTarget.Result.UNREACHABLE if plan.status == 2 else ReachTarget.Result.REACHED
        if goal.pose.position.x == APPROXIMATE_X:
            outcome = ReachTarget.Result.HELD_APPROXIMATE
        return ReachTarget.Result(plan=plan, outcome=outcome, message="stand-in result")

    def solve(request, response):
        seen["solve"].append(request)
        response.plan = Plan(status=0, message="stand-in solve")
        return response

    def trigger(name):
        def call(request, response):
            seen[name] += 1
            response.success, response.message = True, f"stand-in {name}"
            return response
        return call

    server = ActionServer(node, ReachTarget, "reach_target", execute)
    node.create_service(Solve, "solve", solve)
    node.create_service(Trigger, "stop", trigger("stop"))
    node.create_service(Trigger, "release", trigger("release"))

    def publish_state():
        msg = ValveState(fiber_names=["seg0/f0"], fiber_valve_open=[True], fiber_pressure=[-30e3],
                         chamber_names=["seg0"], chamber_setpoint=[10e3], chamber_pressure=[9.9e3])
        msg.header.stamp = node.get_clock().now().to_msg()
        state_pub.publish(msg)

    node.create_timer(0.05, publish_state)
    yield seen
    server.destroy()


def run_tool(ros_env, *args, timeout=60):
    exe = resolve_executable("jam_controller", "target")
    return subprocess.run([str(exe), *args], env=ros_env, capture_output=True, text=True, timeout=timeout)


def test_a_direction_goal_prints_feedback_and_the_result(standin, ros_env):
    out = run_tool(ros_env, "direction", "1", "0", "0", "--frame", "jam_base", "--timeout", "20")
    assert out.returncode == 0, out.stdout + out.stderr
    assert out.stdout.count("feedback: settling") == 2
    assert "result: REACHED: stand-in result" in out.stdout and "plan OK" in out.stdout
    goal = standin["goals"][-1]
    assert goal.target_type == 0 and (goal.direction.x, goal.direction.y, goal.direction.z) == (1.0, 0.0, 0.0)
    assert goal.header.frame_id == "jam_base"


def test_an_unreachable_pose_goal_ends_with_exit_1_and_its_outcome(standin, ros_env):
    out = run_tool(ros_env, "pose", "0.4", "0", "-0.3", "--orientation-weight", "0.01", "--timeout", "20")
    assert out.returncode == 1, out.stdout + out.stderr
    assert "result: UNREACHABLE" in out.stdout
    goal = standin["goals"][-1]
    assert goal.target_type == 1 and goal.pose.position.z == -0.3 and goal.orientation_weight == 0.01


def test_solve_stop_and_release_call_the_services(standin, ros_env):
    out = run_tool(ros_env, "solve", "stiffness", "900", "--timeout", "20")
    assert out.returncode == 0, out.stdout + out.stderr
    assert "plan OK" in out.stdout and "stand-in solve" in out.stdout
    assert standin["solve"][-1].target_type == 3 and standin["solve"][-1].stiffness == 900.0
    for name in ("stop", "release"):
        out = run_tool(ros_env, name, "--timeout", "20")
        assert out.returncode == 0 and f"{name}: ok: stand-in {name}" in out.stdout, out.stdout + out.stderr
        assert standin[name] == 1


def test_state_prints_the_measured_state_once(standin, ros_env):
    out = run_tool(ros_env, "state", "--timeout", "20")
    assert out.returncode == 0, out.stdout + out.stderr
    assert "fiber seg0/f0: vacuum, -30.00 kPa" in out.stdout
    assert "chamber seg0: 9.90 kPa (setpoint 10.00 kPa)" in out.stdout


def test_record_writes_a_bag_of_the_run(standin, ros_env, tmp_path):
    from rosbags.highlevel import AnyReader

    bag = tmp_path / "bag"
    out = run_tool(ros_env, "--record", str(bag), "mode", "pinch", "--timeout", "20")
    assert out.returncode == 0, out.stdout + out.stderr
    with AnyReader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
    assert counts.get("/jam/valve_state", 0) > 0 and counts.get("/jam/valve_command") == 1
    assert counts.get("/jam/plan") == 1
    # the scene the planner runs, for the replay; and each topic with the QoS the stack offers it with
    import yaml

    metadata = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert "scene: gripper" in metadata["custom_data"]["scene"] and "keeps no scene" not in out.stderr
    offered = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
               for t in metadata["topics_with_message_count"]}
    assert offered["/jam/plan"][0]["durability"] == "transient_local" and offered["/jam/plan"][0]["depth"] == 1
    assert offered["/jam/valve_state"][0]["reliability"] == "reliable"


def test_without_a_stack_the_tool_says_what_is_missing_and_exits_2(ros_env):
    out = run_tool(ros_env, "--namespace", "/nobody_here", "--timeout", "1", "direction", "0", "0", "1")
    assert out.returncode == 2
    assert "action server /nobody_here/reach_target is not available" in out.stderr
    assert "Traceback" not in out.stderr


@pytest.mark.parametrize("command", [[], ["direction"], ["pose"], ["mode"], ["stiffness"], ["shape"], ["solve"],
                                     ["solve", "pose"], ["stop"], ["release"], ["state"]])
def test_every_command_has_help(command, capsys):
    from jam_controller.target_cli import main

    with pytest.raises(SystemExit) as exit_:
        main([*command, "--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    assert "usage: target" in text and "--timeout" in text


def test_a_held_approximate_goal_exits_1_unless_approximate_is_accepted(standin, ros_env):
    """Scripts read the exit code: 'held, but off the target' is not success unless asked for."""
    out = run_tool(ros_env, "pose", str(APPROXIMATE_X), "0", "0.2", "--timeout", "20")
    assert out.returncode == 1 and "result: HELD_APPROXIMATE" in out.stdout, out.stdout + out.stderr
    out = run_tool(ros_env, "pose", str(APPROXIMATE_X), "0", "0.2", "--timeout", "20", "--accept-approximate")
    assert out.returncode == 0 and "result: HELD_APPROXIMATE" in out.stdout, out.stdout + out.stderr
