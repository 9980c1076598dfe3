#!/usr/bin/env python3
"""Measured tip error and time to reach, the loop closed on the model or on the measured tip,
over plants that differ from the model.

One arm stack (driver with ``board:=sim``, model, planner as their own processes, shipped defaults
otherwise). For each plant mismatch (the simulated actuator's ``sim.plant.ogden_unit`` 0, 5, 10, 20 %
above the scene's, its ``sim.plant.fiber_radius`` 1 mm above and below the scene's 12.5 mm, each set
at run time on the driver) and each ``tip_feedback`` (model, measured; set at run time on the
planner), pose goals go through the planner's ``reach_target`` action. The targets are the *plant's*
tips for static patterns (its own constants), so that some pattern reaches each of them exactly;
each goal starts from the vented board (the planner's ``stop`` before it). Per goal:

- measured tip error: the mean of 20 tip_pose_measured samples (0.2 s at the shipped 100 Hz, noise
  0.2 mm) after the result, against the target (mm);
- time to reach: from sending the goal to its result (s);
- the outcome (REACHED, HELD_APPROXIMATE, ...).

    python bench/bench_tip_feedback.py [--quick] [--json PATH] [--plot PATH]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SCENES = REPO / "config" / "scenes"
FEEDBACKS = ("model", "measured")
# (label, Ogden unit factor, fiber radius m): the plant against the scene (unit x1, r 12.5 mm)
MISMATCHES = [("none", 1.00, 12.5e-3), ("Ogden unit +5 %", 1.05, 12.5e-3), ("Ogden unit +10 %", 1.10, 12.5e-3),
              ("Ogden unit +20 %", 1.20, 12.5e-3), ("fiber radius +1 mm", 1.00, 13.5e-3),
              ("fiber radius -1 mm", 1.00, 11.5e-3)]
QUICK_MISMATCHES = [MISMATCHES[3]]
# static patterns and chamber pressures (Pa) whose plant tips are the targets
PATTERNS = [(("seg0/f0", "seg1/f1"), (8e3, 6e3)), (("seg0/f1", "seg1/f2"), (10e3, 7e3)),
            (("seg0/f2", "seg0/f3", "seg1/f0"), (6e3, 11e3))]
TIP_SAMPLES = 20


def ensure_ros_environment() -> str:
    """Localhost discovery in a domain of our own, before any ROS context exists."""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    if os.environ.get("ROS_DOMAIN_ID", "") in ("", "0"):
        os.environ["ROS_DOMAIN_ID"] = str(10 + os.getpid() % 90)
    return os.environ["ROS_DOMAIN_ID"]


def plant_targets(scene, unit_factor: float, fiber_radius: float, count: int) -> list:
    """The plant's tips (m) of the first ``count`` static patterns, with the plant's constants."""
    from jam_model.plant import Plant, PlantConstants

    plant = Plant(scene, PlantConstants("kinematic", unit_factor * scene.ogden.unit, fiber_radius=fiber_radius))
    out = []
    for jammed, pressures in PATTERNS[:count]:
        fibers = {name: scene.vacuum_pressure if name in jammed else 0.0 for name in scene.fiber_names}
        tips = plant.tips(fibers, dict(zip(scene.chamber_names, pressures)))
        out.append(np.asarray(tips[plant.chain_names[0]])[:3, 3])
    return out


class Stack:
    def __init__(self, logs: Path):
        from geometry_msgs.msg import PoseStamped
        from jam_interfaces.action import ReachTarget
        from rclpy.action import ActionClient
        from std_srvs.srv import Trigger

        from jam_controller.processes import Client, NodeProcess, localhost_env, wait_for
        from jam_interfaces.msg import ValveState
        from jam_model.qos import SENSOR

        args = ["--ros-args", "--params-file", str(SCENES / "arm.yaml")]
        env = localhost_env()
        self.procs = {}
        self.client = None
        try:
            for name, package, executable in (("driver", "jam_controller", "valve_driver"),
                                              ("model", "jam_model", "model"),
                                              ("planner", "jam_controller", "planner")):
                self.procs[name] = NodeProcess(package, executable, args, env, logs)
            self.client = c = Client("bench_tip_feedback")
            self.tips: list = []
            c.node.create_subscription(PoseStamped, "tip_pose_measured", self.tips.append, SENSOR)
            self.states = c.collect(ValveState, "valve_state", qos=200)
            self.action = ActionClient(c.node, ReachTarget, "reach_target")
            wait_for(lambda: self.action.server_is_ready(), 30, "the reach_target action server")
            self.stop = c.service_client(Trigger, "stop", "/jam/planner")
            c.wait_until_seen_by("/jam/planner")
            wait_for(lambda: self.tips, 30, "tip_pose_measured from the simulated motion capture")
        except BaseException:
            self.close()
            raise

    def set_parameters(self, node: str, values: dict) -> None:
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters

        from jam_controller.processes import wait_for

        service = self.client.service_client(SetParameters, f"/jam/{node}/set_parameters", f"/jam/{node}")
        request = SetParameters.Request()
        for name, value in values.items():
            if isinstance(value, str):
                v = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
            else:
                v = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value))
            request.parameters.append(Parameter(name=name, value=v))
        future = service.call_async(request)
        wait_for(future.done, 10, f"{node} set_parameters")
        refused = [r.reason for r in future.result().results if not r.successful]
        if refused:
            raise RuntimeError(f"{node} refused {values}: {refused}")

    def vent(self) -> None:
        from std_srvs.srv import Trigger

        from jam_controller.processes import wait_for

        start = len(self.states)
        future = self.stop.call_async(Trigger.Request())
        wait_for(future.done, 10, "the planner's stop")
        wait_for(lambda: any(s.vented for s in self.states[start:]), 10, "the board vented")

    def reach(self, target) -> dict:
        from jam_interfaces.action import ReachTarget

        from jam_controller.processes import wait_for

        goal = ReachTarget.Goal(target_type=ReachTarget.Goal.TARGET_POSE)
        goal.header.frame_id = "jam_base"
        goal.pose.position.x, goal.pose.position.y, goal.pose.position.z = (float(v) for v in target)
        goal.pose.orientation.w = 1.0
        t0 = time.monotonic()
        sent = self.action.send_goal_async(goal)
        wait_for(sent.done, 10, "the goal response")
        result = sent.result().get_result_async()
        wait_for(result.done, 60, "the goal's result")
        elapsed = time.monotonic() - t0
        r = result.result().result
        n = len(self.tips)
        wait_for(lambda: len(self.tips) >= n + TIP_SAMPLES, 5, "tip measurements after the result")
        tips = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z]
                         for m in self.tips[n:n + TIP_SAMPLES]])
        from jam_controller.planning.outcomes import GoalOutcome

        outcome = GoalOutcome(r.outcome).name if r.outcome in {int(o) for o in GoalOutcome} else str(r.outcome)
        return {"outcome": outcome, "time_to_result_s": elapsed,
                "measured_error_mm": 1e3 * float(np.linalg.norm(tips.mean(axis=0) - np.asarray(target)))}

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
        for p in reversed(list(self.procs.values())):
            p.stop()


def measure(mismatches, count: int, logs: Path, log=print) -> list:
    from jam_controller.planning.outcomes import GoalOutcome
    from jam_model.scene import load_scene

    scene = load_scene(SCENES / "arm.yaml")
    stack = Stack(logs)
    rows = []
    try:
        for label, factor, radius in mismatches:
            stack.vent()
            stack.set_parameters("valve_driver", {"sim.plant.ogden_unit": factor * scene.ogden.unit,
                                                  "sim.plant.fiber_radius": radius})
            targets = plant_targets(scene, factor, radius, count)
            for feedback in FEEDBACKS:
                stack.set_parameters("planner", {"tip_feedback": feedback})
                goals = []
                for target in targets:
                    stack.vent()
                    goals.append(stack.reach(target))
                errors = [g["measured_error_mm"] for g in goals]
                times = [g["time_to_result_s"] for g in goals]
                row = {"mismatch": label, "ogden_factor": factor, "fiber_radius_m": radius, "tip_feedback": feedback,
                       "goals": goals, "error_mm_max": max(errors), "error_mm_median": float(np.median(errors)),
                       "time_s_median": float(np.median(times)),
                       "reached": sum(g["outcome"] == GoalOutcome.REACHED.name for g in goals)}
                rows.append(row)
                log(f"{label:20s} {feedback:8s}: measured tip error median {row['error_mm_median']:.2f} mm, "
                    f"max {row['error_mm_max']:.2f} mm; to the result {row['time_s_median']:.2f} s; "
                    f"{row['reached']}/{len(goals)} REACHED", flush=True)
        stack.vent()
    finally:
        stack.close()
    return rows


def plot(rows: list, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = list(dict.fromkeys(r["mismatch"] for r in rows))
    x = np.arange(len(labels))
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    for k, feedback in enumerate(FEEDBACKS):
        by = {r["mismatch"]: r for r in rows if r["tip_feedback"] == feedback}
        err = [by[m]["error_mm_median"] if m in by else math.nan for m in labels]
        top = [by[m]["error_mm_max"] if m in by else math.nan for m in labels]
        t = [by[m]["time_s_median"] if m in by else math.nan for m in labels]
        ax1.bar(x + (k - 0.5) * 0.38, err, 0.38, label=f"tip_feedback {feedback} (median)")
        ax1.scatter(x + (k - 0.5) * 0.38, top, marker="_", s=200, color="k")
        ax2.bar(x + (k - 0.5) * 0.38, t, 0.38, label=f"tip_feedback {feedback}")
    ax1.set_ylabel("measured tip error (mm); bar median, dash max")
    ax2.set_ylabel("goal sent -> result (s), median")
    for ax in (ax1, ax2):
        ax.set_xticks(x, labels, rotation=20, ha="right", fontsize=8)
        ax.legend(fontsize=8)
    ax1.set_yscale("symlog", linthresh=1.0)
    fig.suptitle("arm: closed loop on the model vs on the measured tip, plants that differ from the model")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one mismatch (Ogden +20 %%), one target (the report's form)")
    ap.add_argument("--json", default=None)
    ap.add_argument("--plot", default=None)
    args = ap.parse_args(argv)
    domain = ensure_ros_environment()
    mismatches = QUICK_MISMATCHES if args.quick else MISMATCHES
    count = 1 if args.quick else len(PATTERNS)
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="jam_bench_tip_feedback_") as tmp:
        rows = measure(mismatches, count, Path(tmp))
    data = {"config": {"scene": "arm", "targets_per_row": count, "tip_samples": TIP_SAMPLES,
                       "rmw": os.environ.get("RMW_IMPLEMENTATION"), "ros_domain_id": domain, "cores": os.cpu_count()},
            "rows": rows, "wall_s": time.monotonic() - t0}
    if args.json:
        Path(args.json).write_text(json.dumps(data, indent=1))
    if args.plot:
        plot(rows, Path(args.plot))
    return 0


if __name__ == "__main__":
    sys.exit(main())
