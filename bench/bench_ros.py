#!/usr/bin/env python3
"""End-to-end benchmark over ROS 2: target in, valve command out, across processes.

1. Latency: the planner (``jam_controller planner``, omni scene, dry_run false) runs as its
   own process, started as ``ros2 run`` would start it. This process publishes one
   geometry_msgs/Vector3Stamped on /jam/target_direction at a time and measures the wall time
   until the resulting jam_interfaces/ValveCommand arrives on /jam/valve_command (matched by
   its sequence: the next command after the target). Median and p99 over N targets.
2. Floor: the same measurement against a bare rclpy echo node (bench/ros_echo.py, another
   process) that publishes every Vector3Stamped it receives on /bench/ping back on
   /bench/pong (matched exactly by frame_id). The difference is the planner's own work.
3. Sustained rate: targets are published back to back (at most ``--window`` unanswered, so
   the planner is never idle and the keep-last-10 queues never overflow) for a fixed
   duration; the rate is plans received on /jam/plan per second (pongs for the floor).

Both nodes use reliable keep-last-10 QoS and rclpy's single-threaded executor; this process
spins its own executor in the main thread (no background thread). Discovery stays on this
machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) in a domain id of its own: the inherited
ROS_DOMAIN_ID if one is set (env.sh, the test session, bench/run_all.py), else a free one from
rmw_test_fixture's isolation. Every wait is bounded; every process started is stopped with
SIGINT, then SIGKILL, in a finally block.

    python bench/bench_ros.py [--quick] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import sys
import tempfile
import time
import traceback
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCENE = REPO / "config" / "scenes" / "omni.yaml"
ECHO = Path(__file__).resolve().parent / "ros_echo.py"


# ----------------------------------------------------------------------------- environment
def ensure_ros_environment() -> tuple[str, object]:
    """Localhost discovery and a domain id of our own, before any ROS context exists.
    Returns (domain id, a function to release the isolation or None)."""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    release = None
    if os.environ.get("ROS_DOMAIN_ID", "") in ("", "0"):
        os.environ.pop("ROS_DOMAIN_ID", None)
        try:
            from rmw_test_fixture_implementation import rmw_test_isolation_start, rmw_test_isolation_stop

            rmw_test_isolation_start()
            release = rmw_test_isolation_stop
        except Exception:  # not installed: a domain from the process id (10..99)
            pass
        if os.environ.get("ROS_DOMAIN_ID", "") in ("", "0"):
            os.environ["ROS_DOMAIN_ID"] = str(10 + os.getpid() % 90)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"   # the rule wins over the isolation
    return os.environ["ROS_DOMAIN_ID"], release


def child_env() -> dict:
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = os.environ["ROS_DOMAIN_ID"]
    env["PYTHONUNBUFFERED"] = "1"
    env["RCUTILS_LOGGING_BUFFERED_STREAM"] = "0"
    return env


def alive(p) -> bool:
    """True while the process runs; a process that exited is an error with its log."""
    if p.proc.poll() is not None:
        raise RuntimeError(f"{p.name} exited with {p.proc.returncode}; log:\n{p.log()[-3000:]}")
    return True


# ----------------------------------------------------------------------------- measurement
class Rig:
    """The measuring node, spun by hand in this (main) thread."""

    def __init__(self):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("bench_ros_client", context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)

    def inbox(self, msg_type, topic: str) -> tuple[list, object]:
        """Subscribe; every message is appended as (perf_counter at the callback, msg)."""
        box: list = []
        sub = self.node.create_subscription(msg_type, topic, lambda m: box.append((time.perf_counter(), m)), 10)
        return box, sub

    def spin_until(self, predicate, timeout: float, what: str):
        deadline = time.perf_counter() + timeout
        while True:
            value = predicate()
            if value:
                return value
            left = deadline - time.perf_counter()
            if left <= 0:
                raise TimeoutError(f"timed out after {timeout:g} s waiting for {what}")
            self.ex.spin_once(timeout_sec=min(0.05, left))

    def spin_for(self, seconds: float) -> None:
        end = time.perf_counter() + seconds
        while (left := end - time.perf_counter()) > 0:
            self.ex.spin_once(timeout_sec=min(0.05, left))

    def close(self):
        try:
            self.ex.shutdown()
            self.node.destroy_node()
        finally:
            self.rclpy.try_shutdown(context=self.ctx)


def quantile(xs, p):
    if not xs:
        return float("nan")
    s = sorted(xs)
    k = (len(s) - 1) * p / 100.0
    lo = int(k)
    hi = min(lo + 1, len(s) - 1)
    return s[lo] + (s[hi] - s[lo]) * (k - lo)


def stats_ms(lat_s: list[float], lost: int) -> dict:
    ms = [1e3 * x for x in lat_s]
    return {"n": len(ms), "lost": lost, "median": quantile(ms, 50), "p99": quantile(ms, 99),
            "p90": quantile(ms, 90), "mean": statistics.fmean(ms) if ms else float("nan"),
            "min": min(ms) if ms else float("nan"), "max": max(ms) if ms else float("nan")}


def round_trips(rig: Rig, pub, make, answered, n: int, warmup: int, timeout: float) -> tuple[list, int]:
    """Publish one message, wait for its answer, repeat. ``answered(i, t0)`` returns the
    arrival time of the answer to message i (published at t0) or None."""
    lat, lost = [], 0
    for i in range(warmup + n):
        msg = make(i)
        t0 = time.perf_counter()
        pub.publish(msg)
        try:
            t1 = rig.spin_until(lambda: answered(i, t0), timeout, f"the answer to message {i}")
        except TimeoutError:
            if i >= warmup:
                lost += 1
            rig.spin_for(0.5)          # let a late answer arrive now, not during the next one
            continue
        if i >= warmup:
            lat.append(t1 - t0)
    return lat, lost


def sustained(rig: Rig, pub, make, box: list, duration: float, window: int, stall: float = 1.0) -> dict:
    """Publish back to back with at most ``window`` unanswered; answers per second."""
    base = len(box)
    sent, written_off = 0, 0
    t_start = time.perf_counter()
    t_end = t_start + duration
    last_got, last_rx = 0, t_start
    while (now := time.perf_counter()) < t_end:
        got = len(box) - base
        if got != last_got:
            last_got, last_rx = got, now
        elif now - last_rx > stall and sent - got - written_off > 0:
            written_off = sent - got           # presumed lost: do not stall the window on them
            last_rx = now
        while sent - got - written_off < window:
            pub.publish(make(sent))
            sent += 1
        rig.ex.spin_once(timeout_sec=0.005)
    in_window = sum(1 for t, _ in box[base:] if t <= t_end)
    try:
        rig.spin_until(lambda: len(box) - base >= sent, 2.0, "the last answers")
    except TimeoutError:
        pass
    return {"duration_s": duration, "window": window, "sent": sent, "answered_in_window": in_window,
            "answered_total": len(box) - base, "lost": max(0, sent - (len(box) - base)),
            "rate_hz": in_window / duration}


def flood(rig: Rig, pub, make, commands: list, plans: list, duration: float, rate: float = 2000.0) -> dict:
    """Targets at ``rate`` per second regardless of answers, for ``duration`` s: how many are planned,
    how many the planner reports dropped (the newest waiting target wins), and whether the last
    command answers the last target (its plan's predicted tip is the last target's)."""
    base_cmd, base_plan = len(commands), len(plans)
    period = 1.0 / rate
    sent = 0
    t_start = time.perf_counter()
    next_t = t_start
    while (now := time.perf_counter()) < t_start + duration:
        if now >= next_t:
            pub.publish(make(sent))
            sent += 1
            next_t += period
        rig.ex.spin_once(timeout_sec=0.0)
    t_last = time.perf_counter()
    try:
        rig.spin_until(lambda: plans[-1:] and plans[-1][0] >= t_last, 2.0, "the plan of the last target")
    except TimeoutError:
        pass
    rig.spin_for(0.2)
    last_plan = plans[-1][1] if len(plans) > base_plan else None
    dropped = (last_plan.targets_dropped - plans[base_plan - 1][1].targets_dropped
               if last_plan is not None and base_plan > 0 else (last_plan.targets_dropped if last_plan else 0))
    answered = len(commands) - base_cmd
    return {"rate_asked_hz": rate, "duration_s": duration, "sent": sent, "sent_rate_hz": sent / duration,
            "planned": answered, "planned_rate_hz": answered / duration, "dropped": int(dropped),
            "unaccounted": int(max(0, sent - answered - dropped)),
            "last_answer_after_last_target_ms": (1e3 * (plans[-1][0] - t_last)) if last_plan is not None else None}


def directions(n: int, seed: int = 7):
    import numpy as np

    v = np.random.default_rng(seed).normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def run(args, log_dir: Path) -> dict:
    from geometry_msgs.msg import Vector3Stamped
    from jam_interfaces.msg import Plan, ValveCommand

    n, warmup, duration, window = args.n, args.warmup, args.duration, args.window
    dirs = directions(4096)                     # cycled

    def vec(i, frame):
        m = Vector3Stamped()
        m.header.frame_id = frame
        d = dirs[i % len(dirs)]
        m.vector.x, m.vector.y, m.vector.z = float(d[0]), float(d[1]), float(d[2])
        return m

    from jam_controller.processes import NodeProcess

    procs: list = []
    rig = None
    out: dict = {}
    try:
        # both processes start together (start-up is the slow part), measured one after the other
        echo = NodeProcess.command("ros_echo", [sys.executable, str(ECHO)], child_env(), log_dir)
        procs.append(echo)
        # jam_controller/planner resolved as `ros2 run` resolves it
        planner = NodeProcess("jam_controller", "planner", ["--ros-args", "--params-file", str(SCENE),
                                                            "-p", "dry_run:=false"], child_env(), log_dir)
        procs.append(planner)
        rig = Rig()
        ping = rig.node.create_publisher(Vector3Stamped, "/bench/ping", 10)
        pongs, pong_sub = rig.inbox(Vector3Stamped, "/bench/pong")
        targets = rig.node.create_publisher(Vector3Stamped, "/jam/target_direction", 10)
        commands, cmd_sub = rig.inbox(ValveCommand, "/jam/valve_command")
        plans, plan_sub = rig.inbox(Plan, "/jam/plan")
        t_wait = time.perf_counter()
        # ready = its topics are matched (the planner's log wording is not relied on)
        rig.spin_until(lambda: alive(echo) and ping.get_subscription_count() >= 1
                       and pong_sub.get_publisher_count() >= 1,
                       45.0, "the echo node's topics (/bench/ping, /bench/pong)")
        rig.spin_until(lambda: alive(planner) and targets.get_subscription_count() >= 1
                       and cmd_sub.get_publisher_count() >= 1 and plan_sub.get_publisher_count() >= 1, 60.0,
                       "the planner's topics (/jam/target_direction, /jam/valve_command, /jam/plan)")
        out["startup_and_discovery_s"] = time.perf_counter() - t_wait

        # ------------------------------------------------------------ floor: echo round trips
        def pong_for(i, t0):
            key = str(i)
            for t, m in reversed(pongs[-8:]):
                if m.header.frame_id == key:
                    return t
            return None

        lat, lost = round_trips(rig, ping, lambda i: vec(i, str(i)), pong_for, n, warmup, args.timeout)
        floor = {"latency_ms": stats_ms(lat, lost), "latency_samples_ms": [round(1e3 * x, 4) for x in lat]}
        floor["sustained"] = sustained(rig, ping, lambda i: vec(i, f"s{i}"), pongs, duration, window)

        # ------------------------------------------------------------ planner round trips
        state = {"seq": 0}

        def command_after(i, t0):
            for t, m in commands[-8:]:
                if m.sequence > state["seq"] and t >= t0:
                    state["seq"] = m.sequence
                    return t
            return None

        plans_before = len(plans)
        lat, lost = round_trips(rig, targets, lambda i: vec(i, "jam_base"), command_after, n, warmup,
                                args.timeout)
        measured_plans = [m for _, m in plans[plans_before:]][warmup:]
        from jam_controller.plan_status import status_name

        statuses: dict = {}
        for m in measured_plans:
            statuses[status_name(m.status)] = statuses.get(status_name(m.status), 0) + 1
        solve_ms = [1e3 * m.solve_time for m in measured_plans]
        plan_res = {"latency_ms": stats_ms(lat, lost), "latency_samples_ms": [round(1e3 * x, 4) for x in lat],
                    "statuses": statuses,
                    "solve_time_ms": {"median": quantile(solve_ms, 50), "p99": quantile(solve_ms, 99),
                                      "n": len(solve_ms)}}
        # Count answers as new command sequences: a held plan's heartbeat resends its command with
        # the same sequence, and /jam/plan is latched (depth 1), so neither counts targets.
        new_commands: list = []
        seen = {"seq": state["seq"]}

        def on_command(m):
            if m.sequence > seen["seq"]:
                seen["seq"] = m.sequence
                new_commands.append((time.perf_counter(), m))
        rig.node.create_subscription(ValveCommand, "/jam/valve_command", on_command, 100)
        plan_res["sustained"] = sustained(rig, targets, lambda i: vec(warmup + n + i, "jam_base"), new_commands,
                                          duration, window)
        plan_res["flood"] = flood(rig, targets, lambda i: vec(10 * (warmup + n) + i, "jam_base"), new_commands, plans,
                                  duration)
        out["floor"] = floor
        out["planner"] = plan_res
        fl, pl = floor["latency_ms"], plan_res["latency_ms"]
        out["ratios"] = {
            "latency_median_planner_over_floor": pl["median"] / fl["median"] if fl["median"] else None,
            "latency_p99_planner_over_floor": pl["p99"] / fl["p99"] if fl["p99"] else None,
            "rate_planner_over_floor": (plan_res["sustained"]["rate_hz"] / floor["sustained"]["rate_hz"]
                                        if floor["sustained"]["rate_hz"] else None),
        }
        out["overhead_ms"] = {"planner_minus_floor_median": pl["median"] - fl["median"],
                              "planner_median_minus_solve_median": pl["median"] - plan_res["solve_time_ms"]["median"]}
        if "Traceback" in planner.log():
            out["planner_log_tail"] = planner.log()[-2000:]
        return out
    finally:
        if rig is not None:
            try:
                rig.close()
            except Exception:
                pass
        for p in reversed(procs):
            code = p.stop()
            out.setdefault("exit_codes", {})[p.name] = code


def print_table(res: dict) -> None:
    fl, pl = res["floor"], res["planner"]
    print(f"{'':34s} {'median ms':>10s} {'p99 ms':>10s} {'max ms':>10s} {'lost':>5s} {'rate /s':>10s}")
    for name, r in (("floor: rclpy echo round trip", fl), ("planner: target -> valve_command", pl)):
        lm = r["latency_ms"]
        print(f"{name:34s} {lm['median']:10.3f} {lm['p99']:10.3f} {lm['max']:10.3f} {lm['lost']:5d} "
              f"{r['sustained']['rate_hz']:10.1f}")
    ra = res["ratios"]
    print(f"planner / floor: latency median x{ra['latency_median_planner_over_floor']:.2f}, "
          f"p99 x{ra['latency_p99_planner_over_floor']:.2f}, rate x{ra['rate_planner_over_floor']:.3f}")
    print(f"planner solve time (Plan.solve_time) median {pl['solve_time_ms']['median']:.3f} ms; "
          f"statuses {pl['statuses']}")
    print(f"planner median vs 3 x half the echo round trip: {lm['median']:.3f} ms vs "
          f"{1.5 * fl['latency_ms']['median']:.3f} ms")
    f = pl.get("flood")
    if f:
        print(f"flood: {f['sent']} targets at {f['sent_rate_hz']:.0f}/s -> {f['planned']} planned "
              f"({f['planned_rate_hz']:.0f}/s), {f['dropped']} dropped (newest wins), {f['unaccounted']} unaccounted; "
              f"last target answered after {f['last_answer_after_last_target_ms']} ms")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="50 targets, 2 s sustained (~15 s)")
    ap.add_argument("--json", type=Path, help="write the results as JSON here")
    ap.add_argument("--n", type=int, help="measured round trips (default 500, quick 50)")
    ap.add_argument("--duration", type=float, help="s of sustained publishing (default 10, quick 2)")
    ap.add_argument("--window", type=int, default=4, help="unanswered messages allowed in the sustained phase")
    ap.add_argument("--timeout", type=float, default=5.0, help="s to wait for one answer")
    args = ap.parse_args(argv)
    args.n = args.n or (50 if args.quick else 500)
    args.warmup = 5 if args.quick else 20
    args.duration = args.duration or (2.0 if args.quick else 10.0)
    t0 = time.perf_counter()
    domain, release = ensure_ros_environment()
    log_dir = Path(tempfile.mkdtemp(prefix="bench_ros_"))
    res = {"config": {"quick": args.quick, "n": args.n, "warmup": args.warmup, "duration_s": args.duration,
                      "window": args.window, "scene": str(SCENE.relative_to(REPO)),
                      "rmw": os.environ.get("RMW_IMPLEMENTATION"), "ros_domain_id": domain,
                      "discovery_range": os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE"),
                      "python": platform.python_version()}}
    code = 0
    try:
        res.update(run(args, log_dir))
        res["ok"] = True
        print_table(res)
        shutil.rmtree(log_dir, ignore_errors=True)
    except Exception as exc:
        res["ok"] = False
        res["error"] = f"{type(exc).__name__}: {exc}"
        res["traceback"] = traceback.format_exc()
        res["logs"] = str(log_dir)
        print(f"bench_ros failed: {res['error']} (logs in {log_dir})", file=sys.stderr)
        code = 1
    finally:
        if release is not None:
            release()
    res["wall_time_s"] = time.perf_counter() - t0
    print(f"total {res['wall_time_s']:.1f} s")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(res, indent=2, default=str))
    return code


if __name__ == "__main__":
    sys.exit(main())
