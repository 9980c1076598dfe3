"""The planner over real topics: target in, plan and valve command out, the loop settles."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from harness import SCENES, wait_for

pytestmark = pytest.mark.integration


def scene_args(name, *extra):
    return ["--ros-args", "--params-file", str(SCENES / f"{name}.yaml"), *extra]


def position(pose) -> np.ndarray:
    return np.array([pose.position.x, pose.position.y, pose.position.z])


def start_loop(launch, client, scene, target_type, topic, driver=(), planner=()):
    """The three nodes of a scene as processes, and the client's subscriptions and target publisher."""
    from types import SimpleNamespace

    from jam_interfaces.msg import ActuatorState, ExecutionState, Plan, ValveCommand

    args = scene_args(scene)
    launch("jam_controller", "valve_driver", *args, *driver)
    launch("jam_model", "model", *args)
    launch("jam_controller", "planner", *args, *planner)
    loop = SimpleNamespace(plans=client.collect(Plan, "plan"), commands=client.collect(ValveCommand, "valve_command"),
                           states=client.collect(ActuatorState, "actuator_state", qos=500),
                           execution=client.collect(ExecutionState, "execution_state"),
                           pub=client.publisher(target_type, topic))
    client.wait_for_subscribers(loop.pub)
    wait_for(lambda: loop.states, 30, "actuator_state from the model")
    return loop


def test_pose_target_on_the_arm_settles_within_tolerance(launch, client):
    """Publish a reachable tip pose; receive plan and command; driver + model settle to it."""
    from geometry_msgs.msg import PoseStamped
    from jam_interfaces.msg import Plan

    from jam_model import forward_kinematics
    from jam_model.scene import load_scene

    scene = load_scene(SCENES / "arm.yaml")
    # A target generated from a known plan, so that it is reachable.
    patterns = [np.array([True, False, False, False]), np.array([False, True, True, False])]
    target = forward_kinematics(scene.segments, patterns, np.array([8e3, 11e3]), scene.ogden).tip[:3, 3]
    loop = start_loop(launch, client, "arm", PoseStamped, "target_pose")
    plans, commands, states, execution, pub = loop.plans, loop.commands, loop.states, loop.execution, loop.pub
    msg = PoseStamped()
    msg.header.frame_id = "jam_base"
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in target)
    msg.pose.orientation.w = 1.0
    pub.publish(msg)
    plan = wait_for(lambda: plans[:1], 10, "a Plan")[0]
    assert plan.status == Plan.OK, plan.message
    assert plan.position_error <= 1e-3
    assert np.linalg.norm(position(plan.predicted_tip) - target) == pytest.approx(plan.position_error, abs=1e-9)
    command = wait_for(lambda: commands[:1], 5, "the ValveCommand")[0]
    assert command.sequence >= 1
    assert command.sequence == plan.command.sequence
    assert all(0.0 <= p <= scene.pressure_max for p in command.chamber_pressure)
    assert len(command.fiber_names) == 8
    # The loop: the model's pose from the measured state reaches the target within tolerance.
    settled = wait_for(lambda: [s for s in list(states)[-3:] if np.linalg.norm(position(s.tip) - target) <= 1.5e-3],
                       15, "the measured pose within 1.5 mm of the target", poll=0.05)
    assert settled
    reached = wait_for(lambda: [m for m in execution if m.event == m.EVENT_REACHED], 15, "execution_state reached")
    assert reached[0].outcome == reached[0].OUTCOME_REACHED and reached[0].predicted_error <= 1e-3, reached[0]


def test_direction_target_on_omni_bends_that_way(launch, client):
    from geometry_msgs.msg import Vector3Stamped
    from jam_interfaces.msg import Plan

    loop = start_loop(launch, client, "omni", Vector3Stamped, "target_direction")
    plans, commands, states, pub = loop.plans, loop.commands, loop.states, loop.pub
    phi = math.radians(135.0)
    theta = math.radians(60.0)
    msg = Vector3Stamped()
    msg.vector.x, msg.vector.y, msg.vector.z = (math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi),
                                                math.cos(theta))
    pub.publish(msg)
    plan = wait_for(lambda: plans[:1], 10, "a Plan")[0]
    assert plan.status == Plan.OK, plan.message
    command = wait_for(lambda: commands[:1], 5, "the ValveCommand")[0]
    assert [n for n, j in zip(command.fiber_names, command.fiber_jammed) if j] == ["seg0/f3"]

    def pointing():
        for s in list(states)[-3:]:
            R = s.segments[0]
            if abs(math.remainder(R.bend_direction - phi, 2 * math.pi)) < 1e-6 and abs(R.bend_angle - theta) < 0.02:
                return s
        return None

    wait_for(pointing, 15, "the measured bend at 135 deg, 60 deg", poll=0.05)


BAD_TARGETS = [
    ("direction", dict(x=0.0, y=0.0, z=0.0), "zero"),
    ("direction", dict(x=float("nan"), y=0.0, z=1.0), "finite"),
    ("direction", dict(x=1.0, y=0.0, z=0.0, frame="world"), "frame"),
    ("pose", dict(x=float("inf"), y=0.0, z=0.1), "finite"),
    ("mode", dict(mode="pinch"), "no named modes"),
    ("stiffness", dict(value=100.0), "no fiber component"),
    # the same kinds on their topics: a scene without them still answers, with an INVALID plan
    ("mode topic", dict(mode="pinch"), "no named modes"),
    ("stiffness topic", dict(value=100.0), "no fiber component"),
    ("shape topic", dict(shape="dome"), "no membrane"),
]


def test_bad_targets_are_invalid_and_send_nothing(launch, client):
    """Every bad target: an INVALID plan with the reason, no valve command, the planner still answers.
    One planner for all cases."""
    from geometry_msgs.msg import PoseStamped, Vector3Stamped
    from jam_interfaces.msg import Plan, ValveCommand
    from jam_interfaces.srv import Solve

    planner = launch("jam_controller", "planner", *scene_args("omni"))
    plans = client.collect(Plan, "plan")
    commands = client.collect(ValveCommand, "valve_command")
    solve = client.service_client(Solve, "solve", "/jam/planner")
    from jam_interfaces.msg import ShapeTarget
    from std_msgs.msg import Float64, String

    publishers = {"direction": client.publisher(Vector3Stamped, "target_direction"),
                  "pose": client.publisher(PoseStamped, "target_pose"),
                  "mode topic": client.publisher(String, "target_mode"),
                  "stiffness topic": client.publisher(Float64, "target_stiffness"),
                  "shape topic": client.publisher(ShapeTarget, "target_shape")}
    for pub in publishers.values():
        client.wait_for_subscribers(pub)
    wait_for(lambda: client.node.count_publishers("/jam/valve_command") >= 1, 15, "the planner's valve_command")

    def call(request):
        future = solve.call_async(request)
        wait_for(lambda: future.done(), 10, "the solve response")
        return future.result().plan

    for kind, fill, reason in BAD_TARGETS:
        plans.clear()
        if kind == "mode":
            plan = call(Solve.Request(target_type=Solve.Request.TARGET_MODE, mode=fill["mode"]))
        elif kind == "stiffness":
            plan = call(Solve.Request(target_type=Solve.Request.TARGET_STIFFNESS, stiffness=fill["value"]))
        elif kind.endswith(" topic"):
            msg = {"mode topic": lambda: String(data=fill.get("mode", "")),
                   "stiffness topic": lambda: Float64(data=fill.get("value", 0.0)),
                   "shape topic": lambda: ShapeTarget(shape_class=fill.get("shape", ""), curvature=5.0)}[kind]()
            publishers[kind].publish(msg)
            plan = wait_for(lambda: plans[:1], 10, f"a Plan for the {kind} target the scene lacks")[0]
        else:
            if kind == "direction":
                msg = Vector3Stamped()
                msg.header.frame_id = fill.get("frame", "")
                msg.vector.x, msg.vector.y, msg.vector.z = fill["x"], fill["y"], fill["z"]
            else:
                msg = PoseStamped()
                msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = fill["x"], fill["y"], fill["z"]
            publishers[kind].publish(msg)
            plan = wait_for(lambda: plans[:1], 10, f"a Plan for the bad {kind} target")[0]
        assert plan.status == Plan.INVALID, (kind, fill)
        assert reason in plan.message, plan.message
        assert plan.command.fiber_names == [] and plan.command.chamber_names == []
    request = Solve.Request(target_type=Solve.Request.TARGET_DIRECTION)
    request.direction.z = 1.0
    assert call(request).status == Plan.OK       # still answering
    assert commands == []                        # and nothing was sent (the service does not execute)
    assert_one_command_for_a_valid_target(client, commands, publishers["direction"])
    assert planner.proc.poll() is None


def assert_one_command_for_a_valid_target(client, commands, direction_pub):
    """The end of a "sends nothing" test: a valid direction target on the same topics gives exactly one
    command (one sequence; the heartbeat resends it, unacknowledged with no driver running), so the
    subscription that saw nothing before was matched."""
    from geometry_msgs.msg import Vector3Stamped

    msg = Vector3Stamped()
    msg.vector.x, msg.vector.z = 0.3, 1.0
    direction_pub.publish(msg)
    wait_for(lambda: commands[:1], 10, "the valve command of a valid target")
    time.sleep(0.5)
    assert len({c.sequence for c in commands}) == 1, [c.sequence for c in commands]
    first = commands[0]
    assert all(list(c.fiber_jammed) == list(first.fiber_jammed) and
               list(c.chamber_pressure) == list(first.chamber_pressure) for c in commands)


def test_solve_service_plans_without_executing(launch, client):
    from jam_interfaces.msg import Plan, ValveCommand
    from jam_interfaces.srv import Solve

    from geometry_msgs.msg import Vector3Stamped

    launch("jam_controller", "planner", *scene_args("arm"))
    commands = client.collect(ValveCommand, "valve_command")
    direction = client.publisher(Vector3Stamped, "target_direction")
    solve = client.service_client(Solve, "solve", "/jam/planner")
    client.wait_for_subscribers(direction)
    wait_for(lambda: client.node.count_publishers("/jam/valve_command") >= 1, 15, "the planner's valve_command")
    request = Solve.Request(target_type=Solve.Request.TARGET_POSE)
    request.pose.position.x, request.pose.position.z = 2.0, 0.0   # far outside the ~0.5 m reach
    future = solve.call_async(request)
    wait_for(lambda: future.done(), 10, "the solve response")
    plan = future.result().plan
    assert plan.status == Plan.UNREACHABLE
    assert plan.position_error > 1.0
    assert plan.candidates >= 1 and plan.solve_time > 0
    ok = Solve.Request(target_type=Solve.Request.TARGET_DIRECTION)
    ok.direction.x, ok.direction.z = 0.3, 1.0
    future = solve.call_async(ok)
    wait_for(lambda: future.done(), 10, "the solve response")
    assert future.result().plan.status == Plan.OK   # a plan the topic would execute: the service does not
    time.sleep(0.3)
    assert commands == []
    assert_one_command_for_a_valid_target(client, commands, direction)


def test_closed_loop_trims_a_leaking_chamber_until_the_pose_matches(launch, client):
    """A leak makes the regulator settle below its setpoint; the planner trims the setpoint
    until the pose the model predicts from the *measured* pressures is within tolerance."""
    from geometry_msgs.msg import PoseStamped
    from jam_interfaces.msg import Plan

    from jam_model import forward_kinematics
    from jam_model.scene import load_scene

    scene = load_scene(SCENES / "arm.yaml")
    patterns = [np.array([False, False, True, False]), np.array([True, False, False, False])]
    target = forward_kinematics(scene.segments, patterns, np.array([10e3, 9e3]), scene.ogden).tip[:3, 3]
    loop = start_loop(launch, client, "arm", PoseStamped, "target_pose",
                      driver=["-p", "sim.fault.leak_channel:=seg0", "-p", "sim.fault.leak_conductance:=1e-9",
                              "-p", "sim.noise_std:=5.0"],
                      planner=["-p", "settle_time:=0.4", "-p", "execution_timeout:=10.0"])
    plans, commands, states, execution, pub = loop.plans, loop.commands, loop.states, loop.execution, loop.pub
    msg = PoseStamped()
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in target)
    pub.publish(msg)
    plan = wait_for(lambda: plans[:1], 10, "a Plan")[0]
    assert plan.status == Plan.OK, plan.message
    done = wait_for(lambda: [m for m in execution if m.outcome != m.OUTCOME_NONE], 15, "the closed loop to finish")
    assert done[0].event == done[0].EVENT_REACHED, [m.message for m in execution]
    assert any(m.event == m.EVENT_TRIM for m in execution), [m.message for m in execution]
    trimmed = [c for c in commands if c.sequence > plan.command.sequence]
    assert trimmed and trimmed[-1].chamber_pressure[0] > plan.command.chamber_pressure[0]   # pushed against the leak
    tip = position(list(states)[-1].tip)
    assert np.linalg.norm(tip - target) <= 1.5e-3


def test_the_newest_target_wins_a_flood_and_the_dropped_ones_are_counted(launch, client):
    """300 targets back to back: the planner cannot plan them all as they come; it plans the newest
    waiting one each time, counts the rest in Plan.targets_dropped, and the last plan is the last target's."""
    from geometry_msgs.msg import Vector3Stamped

    loop = start_loop(launch, client, "omni", Vector3Stamped, "target_direction")
    for k in range(300):
        msg = Vector3Stamped()
        if k < 299:
            msg.vector.x, msg.vector.z = 1.0, 1.0
        else:
            msg.vector.y, msg.vector.z = 1.0, 1.0
        loop.pub.publish(msg)
    last = wait_for(lambda: [p for p in list(loop.plans) if p.predicted_tip.position.y > 0.01], 20,
                    "the plan of the last target")[0]
    assert abs(last.predicted_tip.position.x) < 1e-6
    assert last is list(loop.plans)[-1]
    assert last.targets_dropped > 0
    assert len(loop.plans) + last.targets_dropped <= 300


def test_a_pose_in_a_frame_the_model_mounts_the_base_in_is_planned_and_an_unknown_frame_is_invalid(launch, client):
    """The model mounts jam_base in 'world' (/tf_static: parent_frame, mount_xyz, mount_rpy); a target
    pose given in world is planned OK as the same pose in the base frame, one in 'map' is INVALID."""
    from geometry_msgs.msg import PoseStamped
    from jam_interfaces.msg import Plan

    from jam_model import forward_kinematics
    from jam_model.scene import load_scene
    from jam_model.tf_tree import rpy_matrix

    scene = load_scene(SCENES / "arm.yaml")
    args = scene_args("arm")
    launch("jam_controller", "valve_driver", *args)
    launch("jam_model", "model", *args, "-p", "parent_frame:=world", "-p", "mount_xyz:=[0.3, -0.2, 0.5]",
           "-p", "mount_rpy:=[0.0, 0.0, 1.5707963267948966]")
    launch("jam_controller", "planner", *args)
    plans = client.collect(Plan, "plan")
    pub = client.publisher(PoseStamped, "target_pose")
    client.wait_for_subscribers(pub)
    patterns = [np.array([True, False, False, False]), np.array([False, True, True, False])]
    in_base = forward_kinematics(scene.segments, patterns, np.array([8e3, 11e3]), scene.ogden).tip[:3, 3]
    mount = rpy_matrix((0.3, -0.2, 0.5), (0.0, 0.0, math.pi / 2))
    in_world = mount[:3, :3] @ in_base + mount[:3, 3]

    def plan_in(frame):
        msg = PoseStamped()
        msg.header.frame_id = frame
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in in_world)
        msg.pose.orientation.w = 1.0
        plans.clear()
        pub.publish(msg)
        return wait_for(lambda: plans[:1], 10, f"the plan of a pose in {frame}")[0]

    # the planner hears /tf_static from the model (latched); until then a world target is INVALID
    plan = wait_for(lambda: (lambda p: p if p.status != Plan.INVALID else None)(plan_in("world")), 20,
                    "a world-frame target planned once /tf_static is heard")
    assert plan.status == Plan.OK, plan.message
    assert np.linalg.norm(position(plan.predicted_tip) - in_base) <= 1e-3      # the base frame's pose
    unknown = plan_in("map")
    assert unknown.status == Plan.INVALID and "'map'" in unknown.message and "world" in unknown.message
