#!/usr/bin/env python3
"""CPU of the model node at 100 Hz of measured state, display topics at every state vs at 20 Hz.

The model node (``jam_model model``, arm and omni scenes) runs as its own process; this process
publishes a jam_interfaces/ValveState at 100 Hz (alternating between two jammed patterns so the
pose changes) for ``--duration`` s after a 1 s warm-up and reads the node's user + system CPU
time from /proc/<pid>/stat over the measured window. ``display_rate:=1000`` shows every state
(markers, actuator_path built on each one: what the node did before display_rate existed);
``display_rate:=20`` is the default. CPU is in percent of one core; outputs received on
actuator_state and markers show that the node kept up. Discovery on localhost in the inherited
ROS_DOMAIN_ID (bench/run_all.py, env.sh).

    python bench/bench_model_cpu.py [--quick] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
RATE = 100.0     # Hz of valve_state


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def measure(scene: str, display_rate: float, duration: float, logs: Path) -> dict:
    from jam_controller.processes import Client, NodeProcess, localhost_env, wait_for
    from jam_controller.scene_files import resolve_scene
    from jam_interfaces.msg import ActuatorState, ValveState
    from jam_model.qos import STATE
    from jam_model.scene import load_scene
    from visualization_msgs.msg import MarkerArray

    path = resolve_scene(scene)
    spec = load_scene(path)
    model = NodeProcess("jam_model", "model", ["--ros-args", "--params-file", str(path), "-p",
                                               f"display_rate:={display_rate}"], localhost_env(), logs)
    client = Client("bench_model_cpu")
    try:
        states = client.collect(ActuatorState, "actuator_state", qos=STATE)
        markers = client.collect(MarkerArray, "markers")
        pub = client.node.create_publisher(ValveState, "valve_state", STATE)
        client.wait_for_subscribers(pub, timeout=30)
        msg = ValveState(fiber_names=list(spec.fiber_names), chamber_names=list(spec.chamber_names),
                         chamber_pressure=[10e3] * len(spec.chamber_names))
        patterns = [[-30e3 if j % 4 == k else 0.0 for j in range(len(spec.fiber_names))] for k in (0, 1)]

        def run(seconds: float) -> int:
            n, t0 = 0, time.monotonic()
            while time.monotonic() - t0 < seconds:
                msg.fiber_pressure = patterns[(n // 50) % 2]
                msg.header.stamp = client.node.get_clock().now().to_msg()
                pub.publish(msg)
                n += 1
                time.sleep(max(0.0, t0 + n / RATE - time.monotonic()))
            return n

        run(1.0)
        wait_for(lambda: states, 10, "actuator_state from the model")
        s0, m0 = len(states), len(markers)
        c0, w0 = cpu_seconds(model.proc.pid), time.monotonic()
        sent = run(duration)
        c1, w1 = cpu_seconds(model.proc.pid), time.monotonic()
        time.sleep(0.3)
        return {"scene": scene, "display_rate_hz": display_rate, "duration_s": w1 - w0, "states_sent": sent,
                "cpu_percent": 100.0 * (c1 - c0) / (w1 - w0), "actuator_state_received": len(states) - s0,
                "markers_received": len(markers) - m0}
    finally:
        client.close()
        model.stop()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="the arm only, 2 s per row (the report's form)")
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    duration = 2.0 if args.quick else 10.0
    scenes = ("arm",) if args.quick else ("arm", "omni")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for scene in scenes:
            for rate in (1000.0, 20.0):
                row = measure(scene, rate, duration, Path(tmp))
                rows.append(row)
                print(f"{scene} display_rate {rate:g} Hz: {row['cpu_percent']:.1f} % of a core, "
                      f"{row['actuator_state_received']}/{row['states_sent']} states, "
                      f"{row['markers_received']} marker frames", flush=True)
    by = {(r["scene"], r["display_rate_hz"]): r["cpu_percent"] for r in rows}
    data = {"config": {"state_rate_hz": RATE, "duration_s": duration, "rmw": os.environ.get("RMW_IMPLEMENTATION"),
                       "ros_domain_id": os.environ.get("ROS_DOMAIN_ID")},
            "rows": rows,
            "ratios": {s: by[(s, 1000.0)] / by[(s, 20.0)] for s in scenes if by.get((s, 20.0))}}
    if args.json:
        Path(args.json).write_text(json.dumps(data, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
