"""The loop closed on the measured tip, over real processes: valve_driver (board:=sim with a plant that is
not the model), model and planner on the arm scene, shipped defaults otherwise.

The plant of these tests: the Ogden unit 15 % above the scene's and 13.5 mm fibers (the scene's are
12.5 mm). Targets are the plant's tips for static patterns (its own constants), so that some pattern
reaches each of them exactly."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from harness import SCENES, stamp, wait_for
from jam_model.channels import fiber_channel

pytestmark = pytest.mark.integration

ARM = ["--ros-args", "--params-file", str(SCENES / "arm.yaml")]
TOLERANCE = 1e-3        # m, the planner's shipped position_tolerance


def plant():
    from jam_model.plant import Plant, PlantConstants
    from jam_model.scene import load_scene

    scene = load_scene(SCENES / "arm.yaml")
    return Plant(scene, PlantConstants("kinematic", 1.15 * scene.ogden.unit, fiber_radius=13.5e-3))


def plant_arguments():
    return ["-p", f"sim.plant.ogden_unit:={plant().constants.ogden_unit!r}", "-p", "sim.plant.fiber_radius:=0.0135"]


def static_tip(scene, jammed, pressures):
    """The tip (m) of ``scene``'s arm with the fibers ``jammed`` (names) at chamber ``pressures`` (Pa)."""
    from jam_model.kinematics import forward_kinematics

    patterns = [np.array([fiber_channel(s.name, j) in jammed for j in range(4)]) for s in scene.segments]
    return forward_kinematics(scene.segments, patterns, np.array(pressures), scene.ogden).tip[:3, 3]


PLANT_TARGETS = [(("seg0/f0", "seg1/f1"), (8e3, 6e3)), (("seg0/f1", "seg1/f2"), (10e3, 7e3)),
                 (("seg0/f2", "seg0/f3", "seg1/f0"), (6e3, 11e3))]


class Stack:
    def __init__(self, launch, client, driver_args=(), planner_args=()):
        from geometry_msgs.msg import PoseStamped
        from jam_interfaces.action import ReachTarget
        from jam_interfaces.msg import ExecutionState, ValveState
        from rclpy.action import ActionClient

        from jam_model.qos import LATCHED, SENSOR

        launch("jam_controller", "valve_driver", *ARM, *plant_arguments(), *driver_args)
        launch("jam_model", "model", *ARM)
        self.planner = launch("jam_controller", "planner", *ARM, *planner_args)
        self.client = client
        self.states = client.collect(ValveState, "valve_state", qos=500)
        self.tips = []
        client.node.create_subscription(PoseStamped, "tip_pose_measured", self.tips.append, SENSOR)
        self.execution = []
        client.node.create_subscription(ExecutionState, "execution_state", self.execution.append, LATCHED)
        self.action = ActionClient(client.node, ReachTarget, "reach_target")
        wait_for(lambda: self.action.server_is_ready(), 30, "the reach_target action server")
        client.wait_until_seen_by("/jam/planner")

    def reach(self, target, timeout=30.0):
        from jam_interfaces.action import ReachTarget

        goal = ReachTarget.Goal(target_type=ReachTarget.Goal.TARGET_POSE)
        goal.header.frame_id = "jam_base"
        goal.pose.position.x, goal.pose.position.y, goal.pose.position.z = (float(v) for v in target)
        goal.pose.orientation.w = 1.0
        feedback = []
        future = self.action.send_goal_async(goal, feedback_callback=lambda m: feedback.append(m.feedback))
        wait_for(future.done, 10, "the goal response")
        handle = future.result()
        assert handle.accepted
        result = handle.get_result_async()
        wait_for(result.done, timeout, "the goal result")
        return result.result().result, feedback

    def measured_tip(self, seconds=0.5, after=None):
        """Mean measured tip (m) over ``seconds`` of tip_pose_measured (stamped after ``after``, s), and the
        standard deviation of that mean (m, per axis)."""
        start = time.time() if after is None else after
        wait_for(lambda: [m for m in list(self.tips) if stamp(m) >= start + seconds], seconds + 10, "tip measurements")
        window = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z]
                           for m in list(self.tips) if start <= stamp(m) <= start + seconds])
        return window.mean(axis=0), window.std(axis=0).max() / math.sqrt(len(window))

    def vented_states(self, since_sequence=1):
        return [s for s in list(self.states) if s.vented and s.last_sequence >= since_sequence]


def test_with_the_model_judging_reached_hides_nothing_the_measured_tip_is_mm_off(launch, client):
    """tip_feedback model (the default): a target the model reaches exactly is reported reached, and the
    measured tip of the plant is several mm off, which the planner says on execution_status and execution_state."""
    from jam_interfaces.action import ReachTarget
    from jam_model.scene import load_scene

    stack = Stack(launch, client)
    target = static_tip(load_scene(SCENES / "arm.yaml"), ("seg0/f0", "seg1/f1"), (8e3, 6e3))   # the model's own
    result, _ = stack.reach(target)
    assert result.outcome == ReachTarget.Result.REACHED, result.message
    assert result.message.startswith("reached: predicted pose within")
    measured, _ = stack.measured_tip(after=time.time() + 0.5)
    off = float(np.linalg.norm(measured - target))
    told = wait_for(lambda: [m for m in list(stack.execution) if m.event == m.EVENT_TIP_NOTE], 10,
                    "the measured tip's error on execution_state")
    print(f"tip_feedback model: reached; measured tip {off * 1e3:.2f} mm off the target; status: {told[0].message!r}")
    assert off > 5e-3
    assert abs(told[0].measured_error - off) < 1e-3


def test_with_the_measured_tip_judging_three_plant_targets_are_reached_and_held_and_nothing_vents(launch, client):
    from jam_interfaces.action import ReachTarget

    stack = Stack(launch, client, planner_args=["-p", "tip_feedback:=measured"])
    scene = plant().scene
    lines = []
    for jammed, pressures in PLANT_TARGETS:
        target = static_tip(scene, jammed, pressures)
        started = time.monotonic()
        result, feedback = stack.reach(target)
        took = time.monotonic() - started
        assert result.outcome == ReachTarget.Result.REACHED, result.message
        assert result.message.startswith("reached: measured tip within")
        measured, noise = stack.measured_tip(seconds=1.0, after=time.time() + 1.0)     # held 1 s on
        off = float(np.linalg.norm(measured - target))
        lines.append(f"{'+'.join(jammed)} at {pressures[0] / 1e3:g}/{pressures[1] / 1e3:g} kPa: reached in "
                     f"{took:.2f} s, held tip {off * 1e3:.3f} mm off; {result.message}")
        assert off <= TOLERANCE + 3 * noise
        # The judgement that ends the goal is in its last feedback (which may arrive after the result).
        wait_for(lambda: [f for f in list(feedback) if not math.isnan(f.measured_error)], 5,
                 "feedback that carries the measured error")
    print("\n".join(lines))
    print("\n".join(m.message for m in stack.execution if m.event in (m.EVENT_REPLANNING, m.EVENT_REPLANNED,
                                                                        m.EVENT_REPLAN_REFUSED)))
    assert stack.vented_states() == []


def test_tip_measurements_that_stop_mid_hold_are_reported_and_the_hold_resumes_on_the_tip(launch, client):
    """The driver's tips go to sim_tip (remapped, as a lab remaps its mocap) and the test relays them to
    tip_pose_measured, then stops for 3 s mid-hold, then relays again."""
    from geometry_msgs.msg import PoseStamped
    from jam_interfaces.action import ReachTarget

    from jam_model.qos import SENSOR

    relay = {"on": True}
    pub = client.node.create_publisher(PoseStamped, "tip_pose_measured", SENSOR)
    client.node.create_subscription(PoseStamped, "sim_tip", lambda m: pub.publish(m) if relay["on"] else None, SENSOR)
    stack = Stack(launch, client, driver_args=["-r", "tip_pose_measured:=sim_tip"],
                  planner_args=["-p", "tip_feedback:=measured"])
    jammed, pressures = PLANT_TARGETS[0]
    target = static_tip(plant().scene, jammed, pressures)
    result, _ = stack.reach(target)
    assert result.outcome == ReachTarget.Result.REACHED, result.message
    time.sleep(1.0)
    held = list(stack.states)[-1].chamber_setpoint
    before = len(stack.execution)
    relay["on"] = False
    stopped = time.monotonic()
    stale = wait_for(lambda: [m.message for m in list(stack.execution)[before:] if m.phase == m.HOLDING and
                              m.event == m.EVENT_TIPS_MISSING], 5.0,
                     "the hold reported on the model within execution_timeout")
    reported = time.monotonic() - stopped
    time.sleep(3.0)
    during = [s for s in list(stack.states) if stamp(s) > time.time() - 2.5]
    before = len(stack.execution)
    relay["on"] = True
    back = wait_for(lambda: [m.message for m in list(stack.execution)[before:] if m.phase == m.HOLDING and
                             m.event == m.EVENT_TIPS_BACK], 5.0, "the hold back on the tip")
    measured, noise = stack.measured_tip(seconds=1.0, after=time.time() + 1.0)
    off = float(np.linalg.norm(measured - target))
    print(f"tips stopped: reported after {reported:.2f} s: {stale[0]!r}; back: {back[0]!r}; tip {off * 1e3:.3f} mm off")
    assert "stale" in stale[0]
    assert during and all(not s.vented and s.last_sequence == during[0].last_sequence for s in during)
    assert max(abs(a - b) for s in during for a, b in zip(s.chamber_setpoint, held)) < 200.0   # held, not chased
    assert off <= TOLERANCE + 3 * noise
    assert stack.vented_states() == []


def test_noisy_and_delayed_tips_are_reached_and_the_trims_stop(launch, client):
    """1 mm of noise per axis and 50 ms of latency. The criterion: after reached, no trim in 5 s of hold
    (the filtered tip stays inside the hold band, which is widened by twice its noise)."""
    from jam_interfaces.action import ReachTarget

    stack = Stack(launch, client, driver_args=["-p", "sim.plant.noise_std:=0.001", "-p", "sim.plant.latency:=0.05"],
                  planner_args=["-p", "tip_feedback:=measured"])
    jammed, pressures = PLANT_TARGETS[0]
    target = static_tip(plant().scene, jammed, pressures)
    result, _ = stack.reach(target)
    assert result.outcome == ReachTarget.Result.REACHED, result.message
    reached = len(stack.execution)
    measured, noise = stack.measured_tip(seconds=5.0, after=time.time())
    trims = [m.message for m in stack.execution[reached:] if m.event == m.EVENT_TRIM]
    off = float(np.linalg.norm(measured - target))
    print(f"1 mm noise, 50 ms latency: {result.message}; 5 s of hold: {len(trims)} trims, mean tip "
          f"{off * 1e3:.3f} mm off")
    assert trims == []
    assert off <= TOLERANCE + 3 * noise
    assert stack.vented_states() == []
