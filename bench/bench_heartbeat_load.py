#!/usr/bin/env python3
"""Heartbeats of a held plan beside CPU hogs: the gaps the driver's 1 s watchdog sees, and vents.

For each scene (omni: a direction target; arm: a pose target) the driver, the model and the planner
run as their own processes (jam_controller.processes, as ``ros2 run`` starts them, shipped defaults:
command_timeout 1 s, the automatic heartbeat of a tenth of it). A plan is reached and then held while
N CPU hogs run beside the stack (N = 0, 1, 2, 4 by default; each hog a busy loop in its own process at
this process's niceness, the stack's too, that ends by itself after the window: processes.CpuHogs).
This process records every valve_command (reliable reader: every one the planner sent) and every
valve_state:

- heartbeat gap: between the header stamps of consecutive valve_commands (the planner stamps a
  heartbeat when it sends it), the last one measured to the end of the window (a silence that is still
  going on counts), or to the first vented state (a failed plan is not heartbeated, on purpose); max,
  p99, median in ms;
- arrival gap: the same between arrival times at this process's reader (includes this process's own
  scheduling under the hogs: an upper bound of what a reader sees);
- vented states: valve_states that say ``vented`` in the window, and vent events (held -> vented); a
  plan vented in one window is reached again before the next.

Discovery stays on this machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) in the inherited
ROS_DOMAIN_ID (bench/run_all.py, env.sh) or one from the process id. Every hog is bounded and killed
in a finally block; every node is stopped with SIGINT, then SIGKILL.

    python bench/bench_heartbeat_load.py [--quick] [--json PATH] [--hogs 0,1,2,4] [--duration S]
                                         [--scenes omni,arm]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCENES = REPO / "config" / "scenes"
RAMP = 0.5                 # s: the hogs run this long before the window opens (every one of them busy)
COOL_DOWN = 1.0            # s between windows: the hogs of one window are gone before the next


def ensure_ros_environment() -> str:
    """Localhost discovery in a domain of our own, before any ROS context exists."""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    if os.environ.get("ROS_DOMAIN_ID", "") in ("", "0"):
        os.environ["ROS_DOMAIN_ID"] = str(10 + os.getpid() % 90)
    return os.environ["ROS_DOMAIN_ID"]


def quantile(xs, p: float) -> float:
    if not xs:
        return math.nan
    s = sorted(xs)
    k = (len(s) - 1) * p / 100.0
    lo = int(k)
    hi = min(lo + 1, len(s) - 1)
    return s[lo] + (s[hi] - s[lo]) * (k - lo)


def gap_stats(times: list, start: float, end: float) -> dict:
    """Gaps (ms) between consecutive ``times`` (s), from the last one before ``start`` (the first one
    counts from ``start`` if there is none) to the end of the window (a silence still going on)."""
    before = [t for t in times if t < start]
    inside = sorted(t for t in times if start <= t <= end)
    points = [before[-1] if before else start, *inside, end]
    gaps = [1e3 * (b - a) for a, b in zip(points, points[1:])]
    return {"n": len(inside), "max_ms": max(gaps), "p99_ms": quantile(gaps, 99), "median_ms": quantile(gaps, 50)}


def cpu_seconds(pid: int) -> float:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return math.nan
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class Inbox:
    """Messages of one topic with their arrival time (monotonic s), appended by the client's spin thread."""

    def __init__(self, client, msg_type, topic: str, qos):
        self.items: list = []
        self.times: list = []
        self._lock = threading.Lock()
        client.node.create_subscription(msg_type, topic, self._on, qos)

    def _on(self, msg) -> None:
        with self._lock:
            self.items.append(msg)
            self.times.append(time.monotonic())

    def since(self, start: int) -> list:
        with self._lock:
            return list(zip(self.times[start:], self.items[start:]))

    def wait(self, predicate, start: int, timeout: float, what: str):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for _, msg in self.since(start):
                if predicate(msg):
                    return msg
            time.sleep(0.02)
        raise RuntimeError(f"timed out after {timeout:g} s waiting for {what}")


class Stack:
    """Driver, model and planner of one scene as processes, and the reader of their outputs."""

    def __init__(self, scene: str, logs: Path):
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseStamped, Vector3Stamped
        from jam_interfaces.msg import ExecutionState, Plan, ValveCommand, ValveState
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        from jam_controller.processes import Client, NodeProcess, localhost_env
        from jam_model.qos import COMMAND, LATCHED

        self.scene = scene
        args = ["--ros-args", "--params-file", str(SCENES / f"{scene}.yaml")]
        env = localhost_env()
        env["RCUTILS_LOGGING_BUFFERED_STREAM"] = "0"
        self.procs = {}
        self.client = None
        try:
            for name, package, executable in (("driver", "jam_controller", "valve_driver"),
                                              ("model", "jam_model", "model"),
                                              ("planner", "jam_controller", "planner")):
                self.procs[name] = NodeProcess(package, executable, args, env, logs)
            self.client = Client(f"bench_heartbeat_{scene}")
            every = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
            self.commands = Inbox(self.client, ValveCommand, "valve_command", every)
            self.states = Inbox(self.client, ValveState, "valve_state", every)
            self.execution = Inbox(self.client, ExecutionState, "execution_state", LATCHED)
            self.plans = Inbox(self.client, Plan, "plan", LATCHED)
            self.diagnostics = Inbox(self.client, DiagnosticArray, "/diagnostics", 10)
            msg_type, topic = (Vector3Stamped, "target_direction") if scene == "omni" else (PoseStamped, "target_pose")
            self.target_pub = self.client.publisher(msg_type, topic, COMMAND)
            self.client.wait_for_subscribers(self.target_pub, timeout=30)
            self.states.wait(lambda s: True, 0, 30, "valve_state from the driver")
        except BaseException:
            self.close()
            raise

    def target(self):
        """The held target: a direction (omni) or a pose the arm reaches (arm)."""
        if self.scene == "omni":
            from geometry_msgs.msg import Vector3Stamped

            m = Vector3Stamped()
            t, p = math.radians(50.0), math.radians(90.0)
            m.vector.x, m.vector.y, m.vector.z = math.sin(t) * math.cos(p), math.sin(t) * math.sin(p), math.cos(t)
            return m
        import numpy as np
        from geometry_msgs.msg import PoseStamped

        from jam_model import forward_kinematics
        from jam_model.scene import load_scene

        spec = load_scene(SCENES / "arm.yaml")
        patterns = [np.array([False, True, False, False]), np.array([False, False, True, True])]
        tip = forward_kinematics(spec.segments, patterns, np.array([9e3, 7e3]), spec.ogden).tip[:3, 3]
        m = PoseStamped()
        m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in tip)
        return m

    def hold(self, timeout: float = 30.0):
        """Send the target and wait until its plan is reached (held); returns the Plan."""
        first_plan, first_state = len(self.plans.items), len(self.execution.items)
        self.target_pub.publish(self.target())
        plan = self.plans.wait(lambda p: True, first_plan, 10, "the plan of the target")
        if plan.status != 0:
            raise RuntimeError(f"the target's plan has status {plan.status}: {plan.message}")
        done = self.execution.wait(lambda m: m.plan_sequence >= plan.command.sequence and m.outcome != m.OUTCOME_NONE,
                                   first_state, timeout, "reached or failed")
        if done.outcome != done.OUTCOME_REACHED:
            raise RuntimeError(f"the target was not reached: {done.message}")
        return plan

    def settings(self) -> dict:
        """What the stack runs with, as it reports it: the driver's watchdog (valve_state) and the
        planner's heartbeat period (its /diagnostics)."""
        def period(d):
            for status in d.status:
                for kv in status.values:
                    if kv.key == "heartbeat_period_s" and status.name.startswith("/jam/planner"):
                        return kv.value
            return None

        value = period(self.diagnostics.wait(lambda d: period(d) is not None, 0, 10, "the planner's diagnostics"))
        state = self.states.since(len(self.states.items) - 1)[-1][1]
        return {"command_timeout_s": float(state.command_timeout), "heartbeat_period_s": float(value)}

    def window(self, hogs: int, seconds: float) -> dict:
        """``seconds`` of the held plan with ``hogs`` CPU hogs beside the stack."""
        c0, s0, st0 = len(self.commands.items), len(self.states.items), len(self.execution.items)
        from jam_controller.processes import CpuHogs

        with CpuHogs(hogs, RAMP + seconds + 0.5):
            time.sleep(RAMP)
            cpu0 = {n: cpu_seconds(p.proc.pid) for n, p in self.procs.items()}
            start = time.monotonic()
            wall_start = time.time()
            time.sleep(seconds)
            end = time.monotonic()
            wall_end = time.time()
            cpu1 = {n: cpu_seconds(p.proc.pid) for n, p in self.procs.items()}
        from jam_controller.fault_wire import CODE_OF
        from jam_controller.faults import VENT_CODES
        from jam_model.frames import stamp_to_seconds

        vent_wire = {CODE_OF[c] for c in VENT_CODES}
        commands = self.commands.since(max(c0 - 1, 0))
        stamps = [stamp_to_seconds(m.header.stamp) for _, m in commands]
        states = [(t, s) for t, s in self.states.since(s0) if start <= t <= end]
        vented = [s for _, s in states if s.vented]
        # Once vented, the plan has failed and the planner stops its heartbeat on purpose: gaps are
        # measured while the plan was held, up to the first vented state.
        held_until = min((t for t, s in states if s.vented), default=end)
        held_until_wall = min((stamp_to_seconds(s.header.stamp) for _, s in states if s.vented), default=wall_end)
        events, was = 0, False
        for _, s in states:
            events += bool(s.vented and not was)
            was = s.vented
        failed = [m.message for _, m in self.execution.since(st0) if m.phase == m.FAILED and m.message]
        return {"scene": self.scene, "hogs": hogs, "duration_s": end - start,
                "held_s": held_until - start,
                "heartbeat": gap_stats(stamps, wall_start, min(held_until_wall, wall_end)),
                "arrival": gap_stats([t for t, _ in commands], start, held_until),
                "states": len(states), "vented_states": len(vented), "vent_events": events,
                "vent_faults": sorted({f for s in vented for f, c in zip(s.faults, s.fault_codes)
                                       if c in vent_wire})[:3],
                "failed_reports": failed[:3],
                "cpu_percent": {n: 100.0 * (cpu1[n] - cpu0[n]) / (end - start) for n in cpu0},
                "load_1min": os.getloadavg()[0]}

    def alive(self) -> None:
        for p in self.procs.values():
            if p.proc.poll() is not None:
                raise RuntimeError(f"{p.name} exited with {p.proc.returncode}; log:\n{p.log()[-3000:]}")

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
        for p in reversed(list(self.procs.values())):
            p.stop()


def measure(scene: str, hog_counts: list, seconds: float, logs: Path, log=print) -> tuple[list, dict]:
    stack = Stack(scene, logs)
    rows = []
    try:
        plan = stack.hold()
        settings = stack.settings()
        for n in hog_counts:
            stack.alive()
            row = stack.window(n, seconds)
            row["held_sequence"] = plan.command.sequence
            rows.append(row)
            hb = row["heartbeat"]
            log(f"{scene} {n} hogs: heartbeat gap max {hb['max_ms']:.0f} ms, p99 {hb['p99_ms']:.0f} ms "
                f"({hb['n']} commands); arrival gap max {row['arrival']['max_ms']:.0f} ms; vented states "
                f"{row['vented_states']}/{row['states']}; planner CPU {row['cpu_percent']['planner']:.0f} %",
                flush=True)
            time.sleep(COOL_DOWN)
            if row["vented_states"] or row["failed_reports"]:
                plan = stack.hold()          # the next window starts from a held plan again
        stack.alive()
    finally:
        stack.close()
    return rows, settings


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="omni only, 0 and 1 hog, 2 s each (the report's form)")
    ap.add_argument("--json", default=None)
    ap.add_argument("--hogs", default=None, help="comma-separated hog counts (default 0,1,2,4; quick 0,1)")
    ap.add_argument("--duration", type=float, default=None, help="s per window (default 6; quick 2)")
    ap.add_argument("--scenes", default=None, help="comma-separated: omni, arm (default both; quick omni)")
    args = ap.parse_args(argv)
    hog_counts = [int(h) for h in (args.hogs or ("0,1" if args.quick else "0,1,2,4")).split(",")]
    seconds = args.duration or (2.0 if args.quick else 6.0)
    scenes = [s.strip() for s in (args.scenes or ("omni" if args.quick else "omni,arm")).split(",")]
    domain = ensure_ros_environment()
    rows, settings = [], {}
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="jam_bench_heartbeat_") as tmp:
        for scene in scenes:
            scene_rows, settings = measure(scene, hog_counts, seconds, Path(tmp))
            rows += scene_rows
    data = {"config": {"scenes": scenes, "hogs": hog_counts, "window_s": seconds, "cores": os.cpu_count(),
                       **settings, "rmw": os.environ.get("RMW_IMPLEMENTATION"), "ros_domain_id": domain},
            "rows": rows, "wall_s": time.monotonic() - t0}
    if args.json:
        Path(args.json).write_text(json.dumps(data, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
