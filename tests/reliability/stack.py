"""The stack as processes, and the measurements of the reliability scenarios (plain dicts out).

``start`` is the tests' ``launch`` fixture or :class:`Launcher` (tools/reliability.py): both take
(package, executable, *args) and return a :class:`~jam_controller.processes.NodeProcess`.
Every wait is bounded and says what did not arrive.
"""

from __future__ import annotations

import math
import os
import random
import threading
import time
from collections import Counter
from pathlib import Path

from jam_controller.plan_status import status_name
from jam_controller.planning.outcomes import outcome_name
from jam_controller.processes import Client, NodeProcess, localhost_env, wait_for

from . import fuzz

REPO = Path(__file__).resolve().parents[2]
SCENES = REPO / "src" / "jam_controller" / "config" / "scenes"
COMMAND_TIMEOUT = 1.0          # s, the driver's shipped watchdog
PUBLISH_PERIOD = 0.01          # s, the driver's shipped 100 Hz
FUZZ_SEQUENCE_BASE = 3_000_000_000   # fuzzed valve_commands use sequences from here (the planner's are small)


class Launcher:
    """Start nodes as processes (localhost discovery, the given domain); stop them all at the end."""

    def __init__(self, log_dir: Path, domain_id: int | None = None):
        self.log_dir, self.env, self.started = Path(log_dir), localhost_env(domain_id), []

    def __call__(self, package: str, executable: str, *args: str, env: dict | None = None) -> NodeProcess:
        proc = NodeProcess(package, executable, list(args), env or self.env, self.log_dir)
        self.started.append(proc)
        return proc

    def stop_all(self) -> None:
        for proc in self.started:
            proc.stop()


def scene_args(name: str = "omni") -> list:
    return ["--ros-args", "--params-file", str(SCENES / f"{name}.yaml")]


def stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


class Feed:
    """Messages of one topic, appended with their arrival time; waits on a condition, not a poll."""

    def __init__(self, client: Client, msg_type, topic: str, qos=100):
        self.items: list = []
        self.times: list = []
        self._cond = threading.Condition()
        client.node.create_subscription(msg_type, topic, self._on, qos)

    def _on(self, msg) -> None:
        with self._cond:
            self.items.append(msg)
            self.times.append(time.monotonic())
            self._cond.notify_all()

    def __len__(self) -> int:
        return len(self.items)

    def wait_count(self, n: int, timeout: float, what: str) -> None:
        with self._cond:
            if not self._cond.wait_for(lambda: len(self.items) >= n, timeout):
                raise AssertionError(f"timed out after {timeout} s waiting for {what} ({len(self.items)}/{n})")

    def wait_match(self, predicate, start: int, timeout: float, what: str):
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                for i in range(start, len(self.items)):
                    if predicate(self.items[i]):
                        return i, self.items[i]
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"timed out after {timeout} s waiting for {what}")
                self._cond.wait(min(left, 0.1))


def call(client_or_service, request, timeout: float = 10.0, what: str = "a service answer"):
    done = threading.Event()
    future = client_or_service.call_async(request)
    future.add_done_callback(lambda f: done.set())
    if not done.wait(timeout):
        raise AssertionError(f"timed out after {timeout} s waiting for {what}")
    return future.result()


# ----------------------------------------------------------------- independent safety checks
def command_problem(cmd, fibers, chambers, pressure_max: float, vacuum_limit: float) -> str | None:
    """Why a published valve_command is outside the safe ranges (None: safe). Written from the message's
    contract (ValveCommand.msg), not from the driver's validator."""
    if cmd.vent:
        return None
    if len(cmd.fiber_names) != len(cmd.fiber_jammed) or len(cmd.chamber_names) != len(cmd.chamber_pressure):
        return "arrays of different lengths"
    if len(set(cmd.fiber_names)) != len(cmd.fiber_names) or not set(cmd.fiber_names) <= set(fibers):
        return f"fiber names {list(cmd.fiber_names)}"
    if len(set(cmd.chamber_names)) != len(cmd.chamber_names) or not set(cmd.chamber_names) <= set(chambers):
        return f"chamber names {list(cmd.chamber_names)}"
    for p in cmd.chamber_pressure:
        if not (math.isfinite(p) and 0.0 <= p <= pressure_max):
            return f"chamber pressure {p}"
    v = cmd.vacuum_pressure
    if any(cmd.fiber_jammed) and not (math.isfinite(v) and -vacuum_limit < v < 0.0):
        return f"vacuum {v}"
    if not math.isfinite(v) or v > 0.0:
        return f"vacuum {v}"
    return None


def state_problem(s, pressure_max: float, allowed_sequences: set) -> str | None:
    """Why a valve_state shows something invalid applied (None: fine). The fuzzer's own states are skipped."""
    if s.supply_vacuum_pressure == fuzz.STATE_SENTINEL:
        return None
    for p in s.chamber_setpoint:
        if not (math.isfinite(p) and 0.0 <= p <= pressure_max):
            return f"setpoint {p} applied"
    if s.last_sequence not in allowed_sequences and s.last_sequence < FUZZ_SEQUENCE_BASE - 1:
        return None if s.last_sequence == 0 else f"last_sequence {s.last_sequence} was never a valid command"
    if s.last_sequence >= FUZZ_SEQUENCE_BASE:
        return f"fuzzed command {s.last_sequence} applied"
    return None


# ----------------------------------------------------------------- the stack under test
class Stack:
    """Driver, model and planner of one scene, and a client that watches every output."""

    def __init__(self, start, scene: str = "omni", driver=(), model=(), planner=(), client: Client | None = None):
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseStamped, Vector3Stamped
        from jam_interfaces.msg import ActuatorState, ExecutionState, Plan, ValveCommand, ValveState
        from jam_interfaces.srv import Solve
        from std_srvs.srv import Trigger

        from jam_model.scene import load_scene

        self.start, self.scene_name = start, scene
        self.scene = load_scene(SCENES / f"{scene}.yaml")
        self.fibers, self.chambers = list(self.scene.fiber_names), list(self.scene.chamber_names)
        self.pressure_max, self.vacuum_limit = self.scene.pressure_max, self.scene.fiber.E
        args = scene_args(scene)
        self.driver_args, self.planner_args, self.model_args = [*args, *driver], [*args, *planner], [*args, *model]
        self.procs = {"driver": start("jam_controller", "valve_driver", *self.driver_args),
                      "model": start("jam_model", "model", *self.model_args),
                      "planner": start("jam_controller", "planner", *self.planner_args)}
        self.own_client = client is None
        self.client = c = client or Client("reliability_probe")
        from rclpy.qos import QoSProfile, DurabilityPolicy, ReliabilityPolicy

        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.plans = Feed(c, Plan, "plan", latched)
        self.commands = Feed(c, ValveCommand, "valve_command", 1000)
        self.states = Feed(c, ValveState, "valve_state", 1000)
        self.execution = Feed(c, ExecutionState, "execution_state", latched)
        self.actuator = Feed(c, ActuatorState, "actuator_state", 100)
        self.diagnostics = Feed(c, DiagnosticArray, "/diagnostics", 100)
        self.direction_pub = c.publisher(Vector3Stamped, "target_direction", 100)
        self.pose_pub = c.publisher(PoseStamped, "target_pose", 100)
        self.solve = c.service_client(Solve, "solve", "/jam/planner")
        servers = {"stop": "/jam/planner", "release": "/jam/planner", "vent": "/jam/valve_driver"}
        self.triggers = {n: c.service_client(Trigger, n, server) for n, server in servers.items()}
        c.wait_for_subscribers(self.direction_pub, timeout=30)
        c.wait_for_subscribers(self.pose_pub, timeout=30)
        self.states.wait_count(1, 30, "valve_state from the driver")
        self.actuator.wait_count(1, 30, "actuator_state from the model")

    def close(self) -> None:
        if self.own_client:
            self.client.close()

    # ---- checks
    def alive(self) -> dict:
        return {name: p.proc.poll() is None for name, p in self.procs.items()}

    def planner_sequences(self) -> set:
        return {c.sequence for c in self.commands.items if c.sequence < FUZZ_SEQUENCE_BASE}

    def unsafe_commands(self, start: int = 0) -> list:
        out = []
        for cmd in self.commands.items[start:]:
            if cmd.sequence >= FUZZ_SEQUENCE_BASE:
                continue    # the fuzzer's own (driver fuzz)
            why = command_problem(cmd, self.fibers, self.chambers, self.pressure_max, self.vacuum_limit)
            if why:
                out.append(f"command {cmd.sequence}: {why}")
        return out

    def invalid_applied(self, start: int = 0) -> list:
        allowed = self.planner_sequences()
        out = []
        for s in self.states.items[start:]:
            why = state_problem(s, self.pressure_max, allowed)
            if why:
                out.append(why)
        return out

    def direction(self, theta_deg: float = 50.0, phi_deg: float = 90.0):
        from geometry_msgs.msg import Vector3Stamped

        m = Vector3Stamped()
        t, p = math.radians(theta_deg), math.radians(phi_deg)
        m.vector.x, m.vector.y, m.vector.z = math.sin(t) * math.cos(p), math.sin(t) * math.sin(p), math.cos(t)
        return m

    def reach(self, theta_deg: float = 50.0, phi_deg: float = 90.0, timeout: float = 20.0) -> dict:
        """A valid direction target: its plan OK, the board applies it, reached reported. Returns times (s)."""
        from jam_interfaces.msg import Plan

        first_plan, first_state, first_measured = len(self.plans), len(self.execution), len(self.states)
        t0 = time.monotonic()
        self.direction_pub.publish(self.direction(theta_deg, phi_deg))
        i, plan = self.plans.wait_match(lambda p: True, first_plan, 10, "the plan of a valid target")
        if plan.status != Plan.OK:
            raise AssertionError(f"a valid target got status {plan.status}: {plan.message}")
        j, done = self.execution.wait_match(lambda m: m.plan_sequence >= plan.command.sequence and
                                            m.outcome != m.OUTCOME_NONE, first_state, timeout,
                                            "reached or failed for a valid target")
        if done.outcome != done.OUTCOME_REACHED:
            raise AssertionError(f"a valid target was not reached: {done.message}")
        t_reached = self.execution.times[j]
        planned = dict(zip(plan.command.chamber_names, plan.command.chamber_pressure))

        def applied(s) -> bool:     # the plan's own command (or a later trim of it) in force, not vented
            if s.vented or s.supply_vacuum_pressure == fuzz.STATE_SENTINEL or s.last_sequence < plan.command.sequence:
                return False
            have = dict(zip(s.chamber_names, s.chamber_setpoint))
            return s.last_sequence > plan.command.sequence or all(abs(have[n] - p) <= 1e-6 for n, p in planned.items())
        self.states.wait_match(applied, first_measured, 5, f"the board to apply plan {plan.command.sequence} "
                               f"with its setpoints {planned}")
        return {"plan": plan, "reached_s": t_reached - t0, "report": done.message}

    def diagnostic_value(self, key: str, start: int = 0):
        for d in reversed(self.diagnostics.items[start:]):
            for s in d.status:
                for kv in s.values:
                    if kv.key == key:
                        return kv.value
        return None


# ----------------------------------------------------------------- fuzz
def _result(sent=0) -> dict:
    return {"sent": sent, "answered": 0, "outcomes": Counter(), "categories": Counter()}


def fuzz_all(stack: Stack, count: int, seed: int = 17, log=print) -> dict:
    """``count`` malformed inputs per interface, one burst per interface; after each burst the checks.
    Returns {"interfaces": {name: {...}}, "violations": [...]}."""
    rng = random.Random(seed)
    results, violations = {}, []

    def after(name: str, c0: int, s0: int, serve) -> None:
        alive = stack.alive()
        if not all(alive.values()):
            violations.append(f"{name}: a node died: {alive}")
            return
        unsafe = stack.unsafe_commands(c0)
        invalid = stack.invalid_applied(s0)
        if unsafe:
            violations.append(f"{name}: unsafe commands published: {unsafe[:3]}")
        if invalid:
            violations.append(f"{name}: invalid state applied: {invalid[:3]}")
        try:
            results[name]["served"] = serve()
        except AssertionError as exc:
            violations.append(f"{name}: the valid request after the burst failed: {exc}")
            results[name]["served"] = False
        results[name]["unsafe_commands"] = len(unsafe)
        results[name]["invalid_applied"] = len(invalid)
        results[name]["alive"] = all(alive.values())
        log(f"[fuzz] {name}: {results[name]['sent']} sent, {results[name]['answered']} answered, "
            f"outcomes {dict(results[name]['outcomes'])}")

    def serve_target():
        return stack.reach(rng.uniform(20, 60), rng.choice([0, 45, 90, 135, 180, 225, 270, 315]))["reached_s"] < 20

    stack.reach()
    # --- target topics (the planner answers each with a plan: paced by the answers)
    for name, make, pub in (("target_direction", fuzz.direction, stack.direction_pub),
                            ("target_pose", fuzz.pose, stack.pose_pub)):
        c0, s0, r = len(stack.commands), len(stack.states), _result()
        results[name] = r
        for k in range(count):
            msg, cat = make(rng, k)
            n = len(stack.plans)
            pub.publish(msg)
            r["sent"] += 1
            r["categories"][cat] += 1
            stack.plans.wait_match(lambda p: True, n, 10, f"the plan of fuzzed {name} {k} ({cat})")
            r["answered"] += 1
            r["outcomes"][status_name(stack.plans.items[n].status)] += 1
        after(name, c0, s0, serve_target)
    # --- solve
    c0, s0, r = len(stack.commands), len(stack.states), _result()
    results["solve"] = r
    for k in range(count):
        req, cat = fuzz.solve(rng, k)
        r["sent"] += 1
        r["categories"][cat] += 1
        plan = call(stack.solve, req, 10, f"the answer to fuzzed solve {k} ({cat})").plan
        r["answered"] += 1
        r["outcomes"][status_name(plan.status)] += 1
    if len(stack.commands) > c0 and any(c.sequence not in stack.planner_sequences() for c in stack.commands.items[c0:]):
        violations.append("solve: a valve_command was sent by solve")

    def serve_solve():
        from jam_interfaces.srv import Solve

        req = Solve.Request(target_type=Solve.Request.TARGET_DIRECTION)
        req.direction.x, req.direction.z = 0.3, 1.0
        return call(stack.solve, req).plan.status == 0 and serve_target()
    after("solve", c0, s0, serve_solve)
    # --- reach_target goals
    from rclpy.action import ActionClient

    from jam_interfaces.action import ReachTarget

    action = ActionClient(stack.client.node, ReachTarget, "reach_target")
    wait_for(lambda: action.server_is_ready(), 30, "the reach_target action server")
    stack.client.wait_until_seen_by("/jam/planner")
    c0, s0, r = len(stack.commands), len(stack.states), _result()
    results["reach_target"] = r
    result_futures = []
    for k in range(count):
        g, cat = fuzz.goal(rng, k)
        r["sent"] += 1
        r["categories"][cat] += 1
        handle = _send_goal(action, g, k, cat)
        if handle.accepted:
            result_futures.append(handle.get_result_async())
    deadline = time.monotonic() + 30
    for f in result_futures:
        while not f.done() and time.monotonic() < deadline:
            time.sleep(0.005)
        if f.done():
            r["answered"] += 1
            r["outcomes"][outcome_name(f.result().result.outcome)] += 1
    if r["answered"] != len(result_futures):
        violations.append(f"reach_target: {len(result_futures) - r['answered']} goals never ended")

    def serve_goal():
        g = ReachTarget.Goal(target_type=ReachTarget.Goal.TARGET_DIRECTION)
        g.direction.y, g.direction.z = 0.5, 0.8
        h = _send_goal(action, g, -1, "valid")
        f = h.get_result_async()
        wait_for(f.done, 20, "the result of a valid goal")
        return f.result().result.outcome == ReachTarget.Result.REACHED
    after("reach_target", c0, s0, serve_goal)
    # --- stop / release (Trigger: no fields to malform; calls at every phase, back to back)
    for name in ("stop", "release"):
        c0, s0, r = len(stack.commands), len(stack.states), _result()
        results[name] = r
        from std_srvs.srv import Trigger

        for k in range(count):
            if k % 100 == 50:
                stack.direction_pub.publish(stack.direction(rng.uniform(20, 60), 45))   # something to stop
            resp = call(stack.triggers[name], Trigger.Request(), 10, f"{name} call {k}")
            r["sent"] += 1
            r["categories"]["call (no fields)"] += 1
            r["answered"] += 1
            r["outcomes"]["success" if resp.success else "refused"] += 1
        after(name, c0, s0, serve_target)
    # --- valve_command into the driver (the planner holds a plan meanwhile: its heartbeat feeds the watchdog)
    held = stack.reach()["plan"]
    c0, s0, r = len(stack.commands), len(stack.states), _result()
    results["valve_command"] = r
    from jam_interfaces.msg import ValveCommand

    cmd_pub = stack.client.publisher(ValveCommand, "valve_command", 1000)
    stack.client.wait_for_subscribers(cmd_pub)
    d0 = len(stack.diagnostics)
    stack.diagnostics.wait_count(d0 + 1, 5, "driver diagnostics")
    rejected0 = int(stack.diagnostic_value("rejected_commands", d0) or 0)
    for k in range(count):
        msg, cat = fuzz.command(rng, k, stack.fibers, stack.chambers, stack.pressure_max, stack.vacuum_limit,
                                FUZZ_SEQUENCE_BASE + k)
        cmd_pub.publish(msg)
        r["sent"] += 1
        r["categories"][cat] += 1
        time.sleep(0.002)
    d1 = len(stack.diagnostics)
    try:
        wait_for(lambda: int(stack.diagnostic_value("rejected_commands", d1) or 0) - rejected0 >= count, 20,
                 "the driver to reject every fuzzed command", poll=0.1)
    except AssertionError as exc:
        violations.append(f"valve_command: {exc} (rejected "
                          f"{int(stack.diagnostic_value('rejected_commands', d1) or 0) - rejected0}/{count})")
    r["answered"] = int(stack.diagnostic_value("rejected_commands") or 0) - rejected0
    r["outcomes"]["rejected (driver diagnostics)"] = r["answered"]
    time.sleep(0.2)
    # Not a violation (the vent is the safe outcome) but a finding: a burst of bad commands from another
    # publisher shares the driver's keep-last-10 reader with the planner's heartbeat; heartbeats dropped from
    # it for 1 s vent the held plan (seen at 500 bad commands/s for 2 s, not at 60).
    tail = stack.states.items[-5:]
    r["held_plan_vented_by_the_burst"] = any(s.vented or s.last_sequence != held.command.sequence for s in tail)
    after("valve_command", c0, s0, serve_target)
    # --- vent service
    c0, s0, r = len(stack.commands), len(stack.states), _result()
    results["vent"] = r
    for k in range(count):
        if k % 100 == 50:
            stack.direction_pub.publish(stack.direction(rng.uniform(20, 60), 180))
        resp = call(stack.triggers["vent"], Trigger.Request(), 10, f"vent call {k}")
        r["sent"] += 1
        r["categories"]["call (no fields)"] += 1
        r["answered"] += 1
        r["outcomes"]["success" if resp.success else "refused"] += 1
    after("vent", c0, s0, serve_target)
    # --- valve_state into the planner and the model (beside the real driver)
    from jam_interfaces.msg import ValveState

    stack.reach()
    c0, s0, r = len(stack.commands), len(stack.states), _result()
    results["valve_state"] = r
    state_pub = stack.client.publisher(ValveState, "valve_state", 1000)
    stack.client.wait_for_subscribers(state_pub, count=2)
    for k in range(count):
        msg, cat = fuzz.state(rng, k, stack.fibers, stack.chambers)
        state_pub.publish(msg)
        r["sent"] += 1
        r["categories"][cat] += 1
        time.sleep(0.002)
    r["answered"] = None     # no answer to a state; what counts is that nothing changed
    r["outcomes"]["(no answer: checked by the stack's state after the burst)"] = count
    time.sleep(0.3)

    def serve_state():
        a0 = len(stack.actuator)
        stack.actuator.wait_count(a0 + 5, 5, "actuator_state from the model after the burst")
        last = stack.actuator.items[-1]
        if abs(stamp(last) - time.time()) > 2.0:
            raise AssertionError(f"the model's latest actuator_state is stamped {stamp(last)}")
        return serve_target()
    after("valve_state", c0, s0, serve_state)
    # --- measured tips into the model and the planner (beside the simulated motion capture's)
    _fuzz_tips(stack, count, rng, results, after)
    # --- parameter services of each node
    for node, writable in PARAMETERS.items():
        name = f"{node}/set_parameters"
        c0, s0 = len(stack.commands), len(stack.states)
        r = results[f"{node} parameters"] = _result()
        before = _get_params(stack.client, node, sorted(writable))
        _fuzz_parameters(stack.client, node, writable, count, rng, r)
        after_values = _get_params(stack.client, node, sorted(writable))
        changed = [n for n in writable if _same(before[n], after_values[n]) is False]
        if changed:
            violations.append(f"{name}: fuzzed requests changed {changed}: {before} -> {after_values}")

        def serve_param(node=node, writable=writable):
            n, (kind, valid, low, high) = next((n, w) for n, w in sorted(writable.items()) if w[0] == "d")
            ok = _set_param(stack.client, node, n, valid)
            return ok and serve_target()
        after(f"{node} parameters", c0, s0, serve_param)
    action.destroy()
    return {"count_per_interface": count, "seed": seed, "interfaces": _plain(results), "violations": violations}


TIP_LOSS_ALLOWED = 2      # fuzzed tips a best-effort reader may drop under load (not counted as refused)


def _fuzz_tips(stack: Stack, count: int, rng: random.Random, results: dict, after) -> None:
    """Malformed measured tips on tip_pose_measured: each is refused by the model (no model_error from
    it: the plant is the model here, so a real tip's error is the motion capture's noise, a fuzzed
    one's centimetres) and by the planner (counted in its diagnostics' tips_ignored)."""
    from geometry_msgs.msg import PoseStamped, Vector3Stamped

    from jam_model.motion_capture import model_error_topic, tip_topic
    from jam_model.qos import SENSOR

    chains = [c.name for c in stack.scene.chains]
    errors = Feed(stack.client, Vector3Stamped, model_error_topic(chains, chains[0]), SENSOR)
    errors.wait_count(1, 10, "model_error of the simulated motion capture's tips")
    d0 = len(stack.diagnostics)
    stack.diagnostics.wait_count(d0 + 1, 5, "the planner's diagnostics before the tip burst")
    ignored_before = int(stack.diagnostic_value("tips_ignored", d0) or 0)
    c0, s0, e0, r = len(stack.commands), len(stack.states), len(errors), _result()
    results["tip_pose_measured"] = r
    tip_pub = stack.client.publisher(PoseStamped, tip_topic(chains, chains[0]), 1000)
    stack.client.wait_for_subscribers(tip_pub, count=2)
    k = 0
    while r["sent"] < count:
        msg, cat = fuzz.tip(rng, k, time.time())
        k += 1
        if cat == "stamp-before-any-state":
            continue      # refused only by a receiver that has no state yet; this stack has had many
        tip_pub.publish(msg)
        r["sent"] += 1
        r["categories"][cat] += 1
        time.sleep(0.005)
    time.sleep(0.5)
    r["answered"] = None
    r["outcomes"]["(no answer: refusals counted by the planner, model_error checked)"] = count

    def serve_tips():
        d1 = len(stack.diagnostics)
        stack.diagnostics.wait_count(d1 + 2, 5, "the planner's diagnostics after the tip burst")
        ignored = int(stack.diagnostic_value("tips_ignored", d1) or 0) - ignored_before
        r["refused_by_planner"] = ignored
        # Best effort (sensor data QoS): a tip the planner's reader dropped under load is neither taken
        # nor counted, so two may be missing; each category (12) has 5 tips in a burst of 60, so a
        # category taken instead of refused is still seen. The in-process tests count exactly.
        if ignored < count - TIP_LOSS_ALLOWED:
            raise AssertionError(f"the planner counted {ignored} of {count} malformed tips as ignored")
        bad = [e for e in errors.items[e0:] if math.hypot(e.vector.x, e.vector.y, e.vector.z) > 5e-3]
        r["model_errors_from_fuzz"] = len(bad)
        if bad:
            raise AssertionError(f"{len(bad)} model_error messages over 5 mm during the burst (a fuzzed tip taken)")
        errors.wait_count(len(errors) + 5, 5, "model_error from the real tips after the burst")
        return True
    after("tip_pose_measured", c0, s0, serve_tips)


def _send_goal(action, goal, k, cat):
    done = threading.Event()
    f = action.send_goal_async(goal)
    f.add_done_callback(lambda _: done.set())
    if not done.wait(10):
        raise AssertionError(f"timed out waiting for the goal response to fuzzed goal {k} ({cat})")
    return f.result()


# name -> (type, a valid value (the default), low, high) of each node's live (writable) parameters
PARAMETERS = {
    "planner": {"dry_run": ("b", False, None, None), "position_tolerance": ("d", 1e-3, 1e-9, 1.0),
                "orientation_tolerance": ("d", 0.02, 1e-9, math.pi), "value_tolerance": ("d", 1e-3, 1e-12, 1.0),
                "max_solve_time": ("d", 0.05, 1e-4, 10.0), "closed_loop": ("b", True, None, None),
                "execution_timeout": ("d", 5.0, 0.1, 600.0), "settle_time": ("d", 0.3, 0.0, 60.0),
                "heartbeat_period": ("d", 0.0, 0.0, 60.0)},
    "valve_driver": {"command_timeout": ("d", 1.0, 0.01, 3600.0), "settle_timeout": ("d", 2.0, 0.01, 3600.0),
                     "settle_tolerance": ("d", 500.0, 1.0, 1e5), "sim.fault.leak_channel": ("s", "", None, None),
                     "sim.fault.stuck_channel": ("s", "", None, None)},
    "model": {"display_rate": ("d", 20.0, 0.0, 1000.0), "restart_threshold": ("d", 1.0, 0.0, 1e9)},
}


def _param_client(client, node, srv_type, service):
    key = (node, service)
    cache = client.__dict__.setdefault("_param_clients", {})
    if key not in cache:
        cache[key] = client.service_client(srv_type, f"{node}/{service}", f"/jam/{node}")
    return cache[key]


def _value(pv):
    from rcl_interfaces.msg import ParameterType as T

    return {T.PARAMETER_BOOL: pv.bool_value, T.PARAMETER_DOUBLE: pv.double_value, T.PARAMETER_STRING: pv.string_value,
            T.PARAMETER_INTEGER: pv.integer_value}.get(pv.type, ("type", pv.type))


def _same(a, b) -> bool:
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))


def _get_params(client, node, names) -> dict:
    from rcl_interfaces.srv import GetParameters

    svc = _param_client(client, node, GetParameters, "get_parameters")
    res = call(svc, GetParameters.Request(names=list(names)), 10, f"{node}/get_parameters")
    return {n: _value(v) for n, v in zip(names, res.values)}


def _set_param(client, node, name, value) -> bool:
    from rcl_interfaces.msg import Parameter, ParameterType as T, ParameterValue
    from rcl_interfaces.srv import SetParameters

    svc = _param_client(client, node, SetParameters, "set_parameters")
    pv = ParameterValue(type=T.PARAMETER_DOUBLE, double_value=float(value)) if not isinstance(value, bool) else \
        ParameterValue(type=T.PARAMETER_BOOL, bool_value=value)
    res = call(svc, SetParameters.Request(parameters=[Parameter(name=name, value=pv)]), 10, f"{node} set {name}")
    return res.results[0].successful


def _fuzz_parameters(client, node, writable, count, rng, r) -> None:
    from rcl_interfaces.srv import (DescribeParameters, GetParameters, GetParameterTypes, ListParameters,
                                    SetParameters, SetParametersAtomically)

    set_svc = _param_client(client, node, SetParameters, "set_parameters")
    atomic = _param_client(client, node, SetParametersAtomically, "set_parameters_atomically")
    readers = [(GetParameters, "get_parameters", lambda names: GetParameters.Request(names=names)),
               (DescribeParameters, "describe_parameters", lambda names: DescribeParameters.Request(names=names)),
               (GetParameterTypes, "get_parameter_types", lambda names: GetParameterTypes.Request(names=names)),
               (ListParameters, "list_parameters",
                lambda names: ListParameters.Request(prefixes=names, depth=rng.choice([0, 1, 2**63 - 1])))]
    for k in range(count):
        r["sent"] += 1
        if k % 4 == 3:     # a reader with names no node has
            srv_type, service, make = readers[(k // 4) % len(readers)]
            svc = _param_client(client, node, srv_type, service)
            call(svc, make(fuzz.get_parameters_request(rng, k)), 10, f"{node}/{service} {k}")
            r["categories"][f"{service}: unknown/oversized names"] += 1
            r["answered"] += 1
            r["outcomes"]["served"] += 1
            continue
        req, cat = fuzz.parameter_request(rng, k, writable)
        r["categories"][cat] += 1
        if k % 4 == 2:
            res = call(atomic, SetParametersAtomically.Request(parameters=req.parameters), 10, f"{node} atomic {k}")
            results = [res.result]
        else:
            results = call(set_svc, req, 10, f"{node}/set_parameters {k} ({cat})").results
        r["answered"] += 1
        r["outcomes"]["refused" if not any(x.successful for x in results) else "ACCEPTED"] += 1


def _plain(results: dict) -> dict:
    return {k: {kk: (dict(vv) if isinstance(vv, Counter) else vv) for kk, vv in v.items()} for k, v in results.items()}


# ----------------------------------------------------------------- restarts
def _lifetimes_ordered(states, cuts) -> list:
    """For each driver lifetime (states split at ``cuts``): problems with its last_sequence history
    (a sequence that goes back, i.e. applied out of order, or comes back after another, i.e. twice)."""
    problems, bounds = [], [0, *cuts, len(states)]
    for life, (a, b) in enumerate(zip(bounds, bounds[1:])):
        seen, last = [], 0
        for s in states[a:b]:
            if s.supply_vacuum_pressure == fuzz.STATE_SENTINEL:
                continue
            q = s.last_sequence
            if q != last:
                if q < last:
                    problems.append(f"lifetime {life}: last_sequence {last} -> {q}")
                if q in seen:
                    problems.append(f"lifetime {life}: sequence {q} applied twice")
                seen.append(q)
                last = q
    return problems


def restarts(stack: Stack, log=print) -> dict:
    """SIGKILL the driver mid-hold, then the model, then the planner; each comes back. Times in s."""
    res, cuts = {}, []
    # --- the driver
    held = stack.reach(45, 135)["plan"]
    s0 = len(stack.execution)
    cuts.append(len(stack.states))
    t_kill = time.monotonic()
    stack.procs["driver"].proc.kill()
    stack.procs["driver"].proc.wait(5)
    j, blind = stack.execution.wait_match(lambda m: m.phase == m.HOLDING_BLIND, s0, 20,
                                          "'holding blind' after the driver was killed")
    res["driver_kill_reported_after_s"] = stack.execution.times[j] - t_kill
    res["driver_kill_report"] = blind.message
    res["driver_kill_event"] = blind.event
    c0 = len(stack.commands)
    time.sleep(1.0)
    res["heartbeats_per_s_while_blind"] = len(stack.commands) - c0
    held_sequences = {c.sequence for c in stack.commands.items[c0:]}
    cuts.append(len(stack.states))
    t_start = time.monotonic()
    stack.procs["driver"] = stack.start("jam_controller", "valve_driver", *stack.driver_args)
    st = len(stack.states)
    try:
        # The held command, or a trim of it the planner sent while settling it again (a loaded test process
        # can see the restarted driver's first states late, after those trims).
        k, back = stack.states.wait_match(lambda s: s.last_sequence >= min(held_sequences) and not s.vented, st, 30,
                                          "the restarted driver to apply the held plan")
    except AssertionError as exc:
        seen = sorted({(s.last_sequence, s.vented) for s in stack.states.items[st:]})
        raise AssertionError(f"{exc}; held sequences {held_sequences}, states since (last_sequence, vented) {seen}, "
                             f"commands since {sorted({c.sequence for c in stack.commands.items[c0:]})}, reports "
                             f"{[m.message for m in stack.execution.items[s0:]]}") from None
    res["driver_restart_to_plan_applied_s"] = stack.states.times[k] - t_start
    # The first state of the new driver that acknowledges the held sequence says the states are back (HOLDING);
    # one that reports another command sends the planner settling again, until it reaches (HOLDING) or fails.
    try:
        j2, again = stack.execution.wait_match(lambda m: m.phase in (m.HOLDING, m.FAILED), j + 1, 8,
                                               "reached (or failed) after the driver came back")
        res["driver_restart_to_reached_s"] = stack.execution.times[j2] - t_start
        res["driver_restart_report"] = again.message
        res["driver_restart_reached"] = again.phase == again.HOLDING
    except AssertionError:
        later = stack.states.items[k:]
        res["driver_restart_to_reached_s"] = None
        res["driver_restart_report"] = f"nothing reported after {stack.execution.items[-1].message!r}"
        res["driver_restart_reached"] = bool(later) and all(not s.vented and s.last_sequence >= back.last_sequence
                                                            for s in later)
        res["driver_back_not_reported"] = True
    res["reports_after_driver_kill"] = [m.message for m in stack.execution.items[s0:] if m.message]
    res["held_plan_resent_with_its_sequence"] = any(c.sequence in held_sequences for c in stack.commands.items[c0:])
    # The held command is the plan's, or its last trim (the closed loop trims while it holds): the
    # restarted driver must get exactly the command that was held, the one with the sequence it acknowledges.
    resent = [c for c in stack.commands.items[c0:] if c.sequence == back.last_sequence] or [held.command]
    command = dict(zip(resent[-1].chamber_names, resent[-1].chamber_pressure))
    res["restarted_setpoints_match_held_command_pa"] = max(abs(p - command[n]) for n, p in
                                                           zip(back.chamber_names, back.chamber_setpoint))
    log(f"[restart] driver: blind after {res['driver_kill_reported_after_s']:.2f} s; re-applied "
        f"{res['driver_restart_to_plan_applied_s']:.2f} s after the restart; {res['driver_restart_report'][:60]!r} "
        f"at {res['driver_restart_to_reached_s']}")
    # --- the model (the planner's closed loop runs its own model: it keeps working)
    s1 = len(stack.execution)
    stack.procs["model"].proc.kill()
    stack.procs["model"].proc.wait(5)
    time.sleep(0.5)
    a1 = len(stack.actuator)
    r = stack.reach(35, 270)
    res["model_dead_target_reached_s"] = r["reached_s"]
    res["model_dead_actuator_states"] = len(stack.actuator) - a1
    res["model_dead_failed_reports"] = [m.message for m in stack.execution.items[s1:] if m.phase == m.FAILED]
    t_start = time.monotonic()
    stack.procs["model"] = stack.start("jam_model", "model", *stack.model_args)
    stack.actuator.wait_count(len(stack.actuator) + 1, 30, "actuator_state from the restarted model")
    res["model_restart_to_first_output_s"] = time.monotonic() - t_start
    log(f"[restart] model: dead, a target reached in {r['reached_s']:.2f} s by the planner's own model; back "
        f"{res['model_restart_to_first_output_s']:.2f} s after restart")
    # --- the planner (the driver's watchdog vents)
    held = stack.reach(50, 0)["plan"]
    time.sleep(0.5)
    st = len(stack.states)
    stack.procs["planner"].proc.kill()
    stack.procs["planner"].proc.wait(5)
    k, vented = stack.states.wait_match(lambda s: s.vented, st, 5, "the driver to vent after the planner died")
    # Arrival times at this client (a heartbeat is the command resent as it was, with its first stamp).
    res["planner_kill_silence_to_vent_s"] = stack.states.times[k] - stack.commands.times[-1]
    res["planner_kill_vent_codes"] = list(vented.fault_codes)
    res["planner_kill_vent_fault"] = [text for text, code in zip(vented.faults, vented.fault_codes)
                                      if code == vented.FAULT_VENTED_WATCHDOG]
    res["command_timeout_s"] = vented.command_timeout
    t_start = time.monotonic()
    stack.procs["planner"] = stack.start("jam_controller", "planner", *stack.planner_args)
    # The dead planner's endpoints stay matched until their lease runs out: wait for the new one's answer
    # start-up line, then for its plan of a target (published again until one comes, bounded).
    stack.procs["planner"].wait_for_log("targets on", 30)
    p0 = len(stack.plans)
    for _ in range(10):
        stack.direction_pub.publish(stack.direction(40, 90))
        try:
            stack.plans.wait_match(lambda p: True, p0, 1.0, "a plan from the restarted planner")
            break
        except AssertionError:
            continue
    r = stack.reach(40, 90)
    res["planner_restart_to_reached_s"] = time.monotonic() - t_start
    res["planner_restart_first_sequence"] = r["plan"].command.sequence
    # the next planner's sequences start again at 1 (a sequence is per sender): a new lifetime from the first
    # state that arrived after its first command
    old = stack.states.items[st - 1].last_sequence      # the killed planner's last applied command
    cuts.append(next(i for i in range(st, len(stack.states)) if stack.states.items[i].last_sequence != old))
    log(f"[restart] planner: vent {res['planner_kill_silence_to_vent_s']:.3f} s after its last command; a new "
        f"planner reached a target {res['planner_restart_to_reached_s']:.2f} s after its start")
    res["sequence_problems"] = _lifetimes_ordered(stack.states.items, cuts)
    res["unsafe_commands"] = len(stack.unsafe_commands())
    res["invalid_applied"] = len(stack.invalid_applied())
    res["alive"] = stack.alive()
    return res


# ----------------------------------------------------------------- flood
def _rss_kb(pid: int) -> int:
    for entry in Path(f"/proc/{pid}/status").read_text().splitlines():     # the kernel's "Key: value" fields
        if entry.startswith("VmRSS:"):
            return int(entry.split()[1])
    return 0


def _theta_deg(pose) -> float:
    q = pose.orientation
    zz = 1.0 - 2.0 * (q.x * q.x + q.y * q.y)
    return math.degrees(math.acos(max(-1.0, min(1.0, zz))))


def flood(stack: Stack, rate: float = 1000.0, duration: float = 10.0, log=print) -> dict:
    """Direction targets at ``rate`` for ``duration`` s (tilts 20..50 deg at 135 deg), then one at 60 deg.
    The index of the target a plan answers is (command sequences since the flood) + (targets dropped since)
    - 1: both ride in every Plan, so plans lost on the way to this client do not matter; DDS losses before the
    planner (keep-last queues) make it an upper bound of the staleness."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from jam_interfaces.msg import Plan

    stack.reach(30, 135)
    pid = stack.procs["planner"].proc.pid
    plans = Feed(stack.client, Plan, "plan", QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    time.sleep(0.5)
    base = stack.plans.items[-1]
    seq0, dropped0 = base.command.sequence, base.targets_dropped
    rss = [(0.0, _rss_kb(pid))]
    sent_t, n = [], int(rate * duration)
    t0 = time.monotonic()
    period = 1.0 / rate
    for k in range(n):
        target = t0 + k * period
        while (now := time.monotonic()) < target:
            time.sleep(min(target - now, 0.0005))
        stack.direction_pub.publish(stack.direction(20.0 + 30.0 * k / n, 135.0))
        sent_t.append(time.monotonic())
        if k % 250 == 0:
            rss.append((sent_t[-1] - t0, _rss_kb(pid)))
    t_end = time.monotonic()
    p_last = len(plans)
    stack.direction_pub.publish(stack.direction(60.0, 135.0))
    t_last = time.monotonic()
    i, last = plans.wait_match(lambda p: abs(_theta_deg(p.predicted_tip) - 60.0) < 1.0, p_last, 10,
                               "the plan of the last target")
    time.sleep(0.5)
    rss.append((time.monotonic() - t0, _rss_kb(pid)))
    lat = []
    for p, t in zip(plans.items[:p_last], plans.times[:p_last]):
        idx = (p.command.sequence - seq0) + (p.targets_dropped - dropped0) - 1
        if 0 <= idx < n:
            lat.append(t - sent_t[idx])
    lat.sort()
    planned = last.command.sequence - seq0 - 1
    dropped = last.targets_dropped - dropped0
    res = {"rate_hz": rate, "duration_s": duration, "sent": n, "sent_rate_hz": n / (t_end - t0),
           "planned": planned, "dropped": dropped, "unaccounted": n - planned - dropped,
           "plans_received": p_last, "last_target_latency_s": plans.times[i] - t_last,
           "last_plan_is_last_target": abs(_theta_deg(last.predicted_tip) - 60.0) < 0.02 * 180 / math.pi,
           "latency_p50_s": lat[len(lat) // 2] if lat else None,
           "latency_p99_s": lat[int(0.99 * (len(lat) - 1))] if lat else None, "latency_max_s": lat[-1] if lat else None,
           "rss_kb_before": rss[0][1], "rss_kb_max": max(r for _, r in rss), "rss_kb_after": rss[-1][1],
           "rss_samples": rss, "alive": stack.alive(), "unsafe_commands": len(stack.unsafe_commands())}
    log(f"[flood] {n} targets at {res['sent_rate_hz']:.0f}/s: {planned} planned, {dropped} dropped, "
        f"{res['unaccounted']} unaccounted; staleness p50 {res['latency_p50_s']}, max {res['latency_max_s']}; last "
        f"{res['last_target_latency_s'] * 1e3:.1f} ms; RSS {res['rss_kb_before']} -> max {res['rss_kb_max']} kB")
    return res


# ----------------------------------------------------------------- two hosts
def _events(path: Path) -> list:
    import json

    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except ValueError:
            pass          # a line being written
    return out


def _wait_event(path: Path, predicate, timeout: float, what: str, since: float = 0.0) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for e in _events(path):
            if e["t"] >= since and predicate(e):
                return e
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}; last events: {_events(path)[-5:]}")


def two_hosts_run(log_dir: Path, domain_id: int, loss_seconds: float = 10.0, hold_seconds: float = 5.0,
                  outage_seconds: float = 2.0, log=print) -> dict:
    """Driver in namespace A, model, planner and a probe in B, joined by a veth; a probe in A records what the
    driver receives and reports. Hold, then 10 % UDP loss, then an outage, then a new target."""
    from jam_controller.processes import resolve_executable
    from jam_interfaces.msg import ExecutionState as E

    from . import netns

    log_dir = Path(log_dir)
    log_dir.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    env.update({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROS_DOMAIN_ID": str(domain_id), "PYTHONUNBUFFERED": "1",
                "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"})   # no shared memory: the namespaces share /dev/shm
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.pop("ROS_STATIC_PEERS", None)
    res = {"loss_seconds": loss_seconds, "hold_seconds": hold_seconds, "outage_seconds": outage_seconds,
           "loss": "1 in 10 UDP packets dropped on input in both namespaces (nftables numgen random mod 10)",
           "delay": "not measured: these kernels have no netem qdisc and no user-space delay proxy was built"}
    procs = []
    probe = str(Path(__file__).resolve().parent / "ns_probe.py")
    rec_a, rec_b, trigger = log_dir / "probe_a.jsonl", log_dir / "probe_b.jsonl", log_dir / "second_target"
    for f in (rec_a, rec_b, trigger):
        f.unlink(missing_ok=True)
    tag = str(os.getpid() % 100000)
    with netns.two_hosts(tag) as h:
        try:
            def start(ns, name, argv):
                p = NodeProcess.command(name, h.exec_argv(ns, argv), env, log_dir)
                procs.append(p)
                return p

            args = scene_args("omni")
            start(h.a, "A.valve_driver", [str(resolve_executable("jam_controller", "valve_driver")), *args])
            start(h.a, "A.probe", ["python", probe, "--out", str(rec_a)])
            start(h.b, "B.model", [str(resolve_executable("jam_model", "model")), *args])
            start(h.b, "B.planner", [str(resolve_executable("jam_controller", "planner")), *args])
            start(h.b, "B.probe", ["python", probe, "--out", str(rec_b), "--target", "45", "135", "--trigger",
                                   str(trigger), "--second", "35", "270"])
            t0 = time.monotonic()
            reached = _wait_event(rec_b, lambda e: e["kind"] == "execution" and e["outcome"] != E.OUTCOME_NONE,
                                  90, "the first target reached across the veth")
            res["first_reached_s"] = reached["t"] - t0
            res["first_report"], res["first_outcome"] = reached["message"], reached["outcome"]
            if reached["outcome"] != E.OUTCOME_REACHED:
                raise AssertionError(f"first target: {reached['message']}")

            def window(path, kind, a, b):
                return [e for e in _events(path) if e["kind"] == kind and a <= e["t"] < b]

            def phase(name, seconds):
                a = time.monotonic()
                time.sleep(seconds)
                b = time.monotonic()
                states_a = window(rec_a, "state", a, b)
                cmds_a = [e["seq"] for e in window(rec_a, "command", a, b)]
                states_b = window(rec_b, "state", a, b)
                res[name] = {"seconds": seconds, "driver_states": len(states_a),
                             "vented_states": sum(e["vented"] for e in states_a),
                             "commands_at_driver_host": len(cmds_a),
                             "commands_in_order": all(x <= y for x, y in zip(cmds_a, cmds_a[1:])),
                             "states_at_planner_host": len(states_b),
                             "state_delivery_ratio": len(states_b) / max(1, len(states_a)),
                             "heartbeat_rate_hz": len(cmds_a) / seconds}
                log(f"[two hosts] {name}: {res[name]}")
                return a, b

            phase("clean_hold", hold_seconds)
            t_down = time.monotonic()
            h.link(False)
            time.sleep(outage_seconds)
            h.link(True)
            t_up = time.monotonic()
            vent = _wait_event(rec_a, lambda e: e["kind"] == "state" and e["vented"], 5, "the driver's watchdog vent",
                               since=t_down)
            res["outage_vent_after_link_down_s"] = vent["t"] - t_down
            last_cmd = max(e["t"] for e in _events(rec_a) if e["kind"] == "command" and e["t"] < t_down)
            res["outage_vent_after_last_command_s"] = vent["t"] - last_cmd
            res["outage_vent_faults"], res["outage_vent_codes"] = vent["faults"], vent["codes"]
            failed = _wait_event(rec_b, lambda e: e["kind"] == "execution" and e["phase"] == E.FAILED, 30,
                                 "the planner to report the vent after the outage", since=t_down)
            res["outage_failed_report_after_link_up_s"] = failed["t"] - t_up
            res["outage_report"], res["outage_event"] = failed["message"], failed["event"]
            time.sleep(1.5)
            after = [e for e in _events(rec_a) if e["t"] > failed["t"] + 0.5]
            res["stayed_vented_until_new_target"] = all(e["vented"] for e in after if e["kind"] == "state")
            res["commands_after_failed"] = len([e for e in after if e["kind"] == "command"])
            t_new = time.monotonic()
            trigger.write_text("go")
            again = _wait_event(rec_b, lambda e: e["kind"] == "execution" and e["plan"] > reached["plan"] and
                                e["outcome"] != E.OUTCOME_NONE, 30, "the new target after the outage", since=t_new)
            res["recovery_new_target_reached_s"] = again["t"] - t_new
            res["recovery_report"] = again["message"]
            res["recovered"] = again["outcome"] == E.OUTCOME_REACHED
            time.sleep(1.0)
            tail = [e for e in _events(rec_a) if e["kind"] == "state" and e["t"] > again["t"]]
            res["held_after_recovery"] = bool(tail) and not any(e["vented"] for e in tail)
            # last: 10 % loss on the held plan (ends the hold when a heartbeat repair takes longer than the watchdog)
            h.loss(10)
            a_loss, _ = phase("lossy_hold", loss_seconds)
            h.loss(None)
            vents = [e["t"] for e in _events(rec_a) if e["kind"] == "state" and e["vented"] and e["t"] >= a_loss]
            res["lossy_hold"]["first_vent_after_s"] = (vents[0] - a_loss) if vents else None
            cmd_t = [e["t"] for e in _events(rec_a) if e["kind"] == "command" and e["t"] >= a_loss]
            res["lossy_hold"]["longest_command_gap_s"] = max((y - x for x, y in zip(cmd_t, cmd_t[1:])), default=None)
            res["lossy_hold"]["planner_reports"] = [e["message"] for e in _events(rec_b)
                                                    if e["kind"] == "execution" and e["message"] and e["t"] >= a_loss]
            cmds = [e["seq"] for e in _events(rec_a) if e["kind"] == "command"]
            res["all_commands_in_order"] = all(x <= y for x, y in zip(cmds, cmds[1:]))
            seqs = [e["seq"] for e in _events(rec_a) if e["kind"] == "state"]
            res["driver_sequence_never_back"] = all(x <= y for x, y in zip(seqs, seqs[1:]))
            res["alive"] = {p.name: p.proc.poll() is None for p in procs}
        except Exception:
            for p in procs:
                log(f"----- {p.name}\n{p.log()[-3000:]}")
            raise
        finally:
            for p in reversed(procs):
                p.stop(5)
    return res
