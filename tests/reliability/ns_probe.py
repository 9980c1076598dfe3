#!/usr/bin/env python3
"""Run inside a network namespace: record valve_command, valve_state and execution_state as JSON lines;
optionally publish a direction target (again until a plan answers) and a second one when a trigger file appears.

    ns_probe.py --out FILE [--target THETA_DEG PHI_DEG] [--trigger FILE --second THETA_DEG PHI_DEG]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import time


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--target", nargs=2, type=float)
    ap.add_argument("--trigger")
    ap.add_argument("--second", nargs=2, type=float, default=(35.0, 270.0))
    a = ap.parse_args()
    import rclpy
    from geometry_msgs.msg import Vector3Stamped
    from jam_interfaces.msg import ExecutionState, Plan, ValveCommand, ValveState
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    rclpy.init()
    node = rclpy.create_node("ns_probe", namespace="/jam")
    out = open(a.out, "a", buffering=1)
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))

    def w(kind, **kv):
        out.write(json.dumps({"kind": kind, "t": time.monotonic(), **kv}) + "\n")

    node.create_subscription(ValveCommand, "valve_command",
                             lambda m: w("command", seq=m.sequence, vent=m.vent), 1000)
    node.create_subscription(ValveState, "valve_state",
                             lambda m: w("state", seq=m.last_sequence, vented=m.vented, faults=list(m.faults),
                                         codes=list(m.fault_codes)), 1000)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    plans = []
    node.create_subscription(ExecutionState, "execution_state",
                             lambda m: w("execution", phase=m.phase, event=m.event, outcome=m.outcome,
                                         plan=m.plan_sequence, message=m.message), latched)
    node.create_subscription(Plan, "plan", lambda m: (plans.append(m), w("plan", seq=m.command.sequence)), latched)
    pub = node.create_publisher(Vector3Stamped, "target_direction", 10)

    def target(theta, phi):
        m = Vector3Stamped()
        t, p = math.radians(theta), math.radians(phi)
        m.vector.x, m.vector.y, m.vector.z = math.sin(t) * math.cos(p), math.sin(t) * math.sin(p), math.cos(t)
        return m

    sent_first, sent_second, last_try = a.target is None, a.trigger is None, 0.0
    w("started")
    while not stop:
        rclpy.spin_once(node, timeout_sec=0.05)
        now = time.monotonic()
        if not sent_first and now - last_try > 1.0 and pub.get_subscription_count() > 0:
            if plans:
                sent_first = True
            else:
                pub.publish(target(*a.target))
                w("target", which="first")
                last_try = now
        if sent_first and not sent_second and os.path.exists(a.trigger):
            pub.publish(target(*a.second))
            w("target", which="second")
            sent_second = True
    out.close()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
