"""Jam timing through real processes (omni scene, binary valves, one vacuum level): direction goals
between the static patterns' directions are planned as sequences, run step by step on the simulated
board and reached through the loop; a fiber whose valve never jams fails the goal and the board vents.

The model and the plant track lock lengths (``lock_lengths:=tracked``, ``sim.plant.lock_lengths:=tracked``):
with every lock at rest neither would bend the way a fiber jammed mid-inflation makes the segment bend."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from harness import SCENES, wait_for

pytestmark = pytest.mark.integration

OMNI = ["--ros-args", "--params-file", str(SCENES / "omni.yaml")]
DEG = math.pi / 180.0


def direction_goal(azimuth_deg, bend_deg):
    from jam_interfaces.action import ReachTarget
    from jam_controller.solver.jam_timing import target_vector

    v = target_vector(bend_deg * DEG, azimuth_deg * DEG)
    goal = ReachTarget.Goal(target_type=ReachTarget.Goal.TARGET_DIRECTION)
    goal.header.frame_id = "jam_base"
    goal.direction.x, goal.direction.y, goal.direction.z = (float(c) for c in v)
    return goal, v


def start(launch, client, *driver_args):
    from rclpy.action import ActionClient

    from jam_interfaces.action import ReachTarget
    from jam_interfaces.msg import ActuatorState

    launch("jam_controller", "valve_driver", *OMNI, "-p", "sim.plant.lock_lengths:=tracked", *driver_args)
    launch("jam_model", "model", *OMNI, "-p", "lock_lengths:=tracked")
    launch("jam_controller", "planner", *OMNI, "-p", "jam_timing:=true")
    states = client.collect(ActuatorState, "actuator_state", qos=50)
    action = ActionClient(client.node, ReachTarget, "reach_target")
    wait_for(lambda: action.server_is_ready(), 30, "the reach_target action server")
    client.wait_until_seen_by("/jam/planner")
    return action, states


def run(action, goal, timeout=20.0):
    future = action.send_goal_async(goal)
    wait_for(future.done, 10, "the goal response")
    handle = future.result()
    assert handle.accepted
    result = handle.get_result_async()
    wait_for(result.done, timeout, "the goal result")
    return result.result().result


def axis(pose) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    q = pose.orientation
    return Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()[:, 2]


@pytest.mark.parametrize("targets", [[(10, 60), (33, 45), (77, 70), (100, 35), (200, 55), (345, 80)]])
def test_directions_between_the_static_patterns_are_reached_through_the_loop(launch, client, targets):
    from jam_interfaces.action import ReachTarget

    action, states = start(launch, client)
    for azimuth, bend in targets:
        goal, v = direction_goal(azimuth, bend)
        result = run(action, goal)
        assert result.outcome == ReachTarget.Result.REACHED, result.message
        plan = result.plan
        assert len(plan.steps) == 2 and plan.orientation_error < 0.5 * DEG < plan.static_error
        seen = len(states)
        wait_for(lambda: len(states) > seen + 2, 5, "actuator_state after the goal")
        state = states[-1]
        assert state.lock_lengths == state.LOCKS_TRACKED and not state.locks_assumed
        measured = math.acos(min(1.0, float(axis(state.tip) @ v)))
        assert measured < 1.0 * DEG, f"azimuth {azimuth} bend {bend}: model state {measured / DEG:.3f} deg off"


def test_a_jam_that_is_never_confirmed_fails_the_goal_and_the_board_vents(launch, client):
    from jam_controller.planning.scene_planner import PlannerSettings, ScenePlanner
    from jam_interfaces.action import ReachTarget
    from jam_interfaces.msg import ValveState
    from jam_model.scene import load_scene

    goal, v = direction_goal(33, 45)
    planned = ScenePlanner(load_scene(SCENES / "omni.yaml"), PlannerSettings(jam_timing=True)).direction(
        "", SimpleNamespace(x=v[0], y=v[1], z=v[2]))
    first = planned.steps[0].jam[0]
    action, _ = start(launch, client, "-p", f"sim.fault.stuck_channel:={first}", "-p", "sim.fault.stuck_mode:=vent")
    valve = client.collect(ValveState, "valve_state", qos=50)
    result = run(action, goal)
    assert result.outcome == ReachTarget.Result.FAILED
    assert "jam not confirmed" in result.message and first in result.message
    wait_for(lambda: valve and valve[-1].vented, 5, "the board vented")
