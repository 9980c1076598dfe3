"""Calibrating the model to an actuator over real processes: valve_driver (board:=sim with a plant that is not
the model: its Ogden unit 15 % above the scene's, 13.5 mm fibers in both segments), model and planner on the arm
scene with shipped defaults; ``calibrate collect`` through the planner, ``calibrate fit``, then the stack restarted
on the calibrated scene with tip_feedback:=model reaching three held-out poses (the plant's own tips for
patterns and pressures the excitation did not hold). Also: collect vents when interrupted."""

from __future__ import annotations

import math
import signal
import time

import numpy as np
import pytest

from harness import SCENES, stamp, wait_for

pytestmark = pytest.mark.integration

ARM = SCENES / "arm.yaml"
UNIT_FACTOR = 1.15
RADIUS = 13.5e-3                # m, the plant's fibers (the scene's: 12.5 mm)
HELD_OUT = [(("seg0/f0", "seg1/f1"), (8e3, 6e3)), (("seg0/f1", "seg1/f2"), (10e3, 7e3)),
            (("seg0/f2", "seg0/f3", "seg1/f0"), (6e3, 11e3))]


def plant():
    from jam_model.plant import Plant, PlantConstants
    from jam_model.scene import load_scene

    scene = load_scene(ARM)
    return Plant(scene, PlantConstants("kinematic", UNIT_FACTOR * scene.ogden.unit, fiber_radius=RADIUS))


def held_out_targets():
    """The plant's tips (m) for the held-out patterns and pressures."""
    the_plant = plant()
    scene = the_plant.scene
    out = []
    for jammed, (p0, p1) in HELD_OUT:
        fibers = {f: (scene.vacuum_pressure if f in jammed else 0.0) for f in scene.fiber_names}
        out.append(the_plant.tips(fibers, {"seg0": p0, "seg1": p1})["arm"][:3, 3])
    return out


class Stack:
    """driver (the plant), model, planner on a scene file; the test client's action client and tip readings."""

    def __init__(self, launch, client, scene_file):
        from geometry_msgs.msg import PoseStamped
        from jam_interfaces.action import ReachTarget
        from jam_interfaces.msg import ValveState
        from rclpy.action import ActionClient

        from jam_model.qos import SENSOR

        scene = ["--ros-args", "--params-file", str(scene_file)]
        unit = UNIT_FACTOR * plant().model_scene.ogden.unit
        self.procs = [
            launch("jam_controller", "valve_driver", *scene, "-p", "board:=sim",
                   "-p", f"sim.plant.ogden_unit:={unit!r}", "-p", f"sim.plant.fiber_radius:={RADIUS!r}"),
            launch("jam_model", "model", *scene),
            launch("jam_controller", "planner", *scene, "-p", "tip_feedback:=model")]
        self.client = client
        self.tips = []
        client.node.create_subscription(PoseStamped, "tip_pose_measured", self.tips.append, SENSOR)
        self.states = client.collect(ValveState, "valve_state", qos=500)
        self.action = ActionClient(client.node, ReachTarget, "reach_target")
        wait_for(self.action.server_is_ready, 30, "the reach_target action server")
        client.wait_until_seen_by("/jam/planner")

    def reach(self, target):
        from jam_interfaces.action import ReachTarget

        goal = ReachTarget.Goal(target_type=ReachTarget.Goal.TARGET_POSE)
        goal.header.frame_id = "jam_base"
        goal.pose.position.x, goal.pose.position.y, goal.pose.position.z = (float(v) for v in target)
        goal.pose.orientation.w = 1.0
        future = self.action.send_goal_async(goal)
        wait_for(future.done, 10, "the goal response")
        result = future.result().get_result_async()
        wait_for(result.done, 30, "the goal result")
        return result.result().result

    def measured_tip(self, seconds=0.5):
        start = time.time() + 0.3        # the tips of the held pose, after their latency
        wait_for(lambda: [m for m in list(self.tips) if stamp(m) >= start + seconds], seconds + 10,
                 "tip measurements")
        window = [m.pose.position for m in list(self.tips) if start <= stamp(m) <= start + seconds]
        return np.mean([[p.x, p.y, p.z] for p in window], axis=0)

    def reach_all(self, targets) -> list[tuple[str, float]]:
        """(outcome, measured tip's distance to the target, m) of each target."""
        from jam_controller.target_cli import OUTCOMES

        out = []
        for target in targets:
            result = self.reach(target)
            out.append((OUTCOMES[result.outcome], float(np.linalg.norm(self.measured_tip() - target))))
        return out

    def stop(self):
        for proc in self.procs:
            proc.stop()


def test_collect_fit_and_the_calibrated_scene_reaches_held_out_poses_within_1_5_mm(launch, client, tmp_path):
    from jam_model.scene import load_scene

    targets = held_out_targets()
    stack = Stack(launch, client, ARM)
    before = stack.reach_all(targets)
    bag = tmp_path / "calibration_bag"
    started = time.monotonic()
    collect = launch("jam_controller", "calibrate", "collect", "--scene", str(ARM), "--out", str(bag), "--count", "12")
    assert collect.wait_exit(120) == 0, collect.log()
    collected = time.monotonic() - started
    print(collect.log().strip().splitlines()[-3])
    last = list(stack.states)[-1]
    assert wait_for(lambda: any(s.vented for s in list(stack.states) if stamp(s) >= stamp(last) - 1.0), 5,
                    "a vented state at the end of the collection")

    calibrated = tmp_path / "arm_calibrated.yaml"
    fit = launch("jam_controller", "calibrate", "fit", "--bag", str(bag), "--out", str(calibrated))
    assert fit.wait_exit(60) == 0, fit.log()
    print(fit.log())
    scene = load_scene(calibrated)
    truth = {"ogden.unit": UNIT_FACTOR * load_scene(ARM).ogden.unit, "seg0.fiber_radius": RADIUS,
             "seg1.fiber_radius": RADIUS}
    covariance = scene.calibration.covariance_matrix
    values = {"ogden.unit": scene.ogden.unit, "seg0.fiber_radius": scene.segments[0].fiber_radius,
              "seg1.fiber_radius": scene.segments[1].fiber_radius}
    for i, name in enumerate(scene.calibration.parameters):
        error, std = values[name] - truth[name], math.sqrt(covariance[i, i])
        print(f"{name}: {values[name]:.6g} +- {std:.2g}, truth {truth[name]:.6g} ({error / std:+.2f} std errors)")
        assert abs(error) <= 3.0 * std, name
    assert abs(values["ogden.unit"] / truth["ogden.unit"] - 1.0) < 0.02
    assert abs(values["seg0.fiber_radius"] - RADIUS) < 0.3e-3 and abs(values["seg1.fiber_radius"] - RADIUS) < 0.3e-3

    stack.stop()
    stack = Stack(launch, client, calibrated)
    after = stack.reach_all(targets)
    for (jammed, pressures), b, a in zip(HELD_OUT, before, after):
        print(f"{'+'.join(jammed)} at {pressures[0] / 1e3:g}/{pressures[1] / 1e3:g} kPa: measured tip off the target "
              f"{b[1] * 1e3:.2f} mm with the scene ({b[0]}), {a[1] * 1e3:.3f} mm calibrated ({a[0]})")
    print(f"collect (12 poses through the planner, with start-up): {collected:.1f} s")
    assert min(b[1] for b in before) > 3e-3               # several mm before
    assert all(outcome == "REACHED" for outcome, _ in after)
    assert max(a[1] for a in after) < 1.5e-3


def test_an_interrupted_collect_vents_and_leaves_a_bag_that_reads(launch, client, tmp_path):
    from jam_controller.calibration import read_bag
    from jam_interfaces.msg import ValveState
    from jam_model.scene import load_scene

    launch("jam_controller", "valve_driver", "--ros-args", "--params-file", str(ARM), "-p", "board:=sim")
    states = client.collect(ValveState, "valve_state", qos=500)
    wait_for(lambda: states, 30, "the driver's valve_state")
    bag = tmp_path / "bag"
    collect = launch("jam_controller", "calibrate", "collect", "--scene", str(ARM), "--out", str(bag),
                     "--count", "50", "--direct")
    collect.wait_for_log("2/50", 60)
    assert not list(states)[-1].vented
    collect.proc.send_signal(signal.SIGINT)
    assert collect.wait_exit(20) == 130, collect.log()
    assert "interrupted" in collect.log() and "vented" in collect.log()
    assert wait_for(lambda: list(states)[-1].vented, 5, "the vented state")
    recorded, tips, scene_text = read_bag(bag, load_scene(ARM))
    assert len(recorded) > 50 and len(tips) > 50 and "scene: arm" in scene_text
