"""The stack end to end: start the three nodes, drive a scene's targets through real topics.

    make demo                      # omni: 24 directions, like Fig S8
    make demo SCENE=arm            # reachable and unreachable tip poses
    make demo SCENE=gripper        # pinch, hook, twist
    make demo SCENE=membrane       # flat, cylinder, dome, saddle
    make demo SCENE=fiber          # a stiffness sweep and force-displacement curves (Fig 2A)

Each target: publish it, receive the plan, wait until the model's state from the *measured*
valve state settles, then print a row (target, pattern, pressure, what was achieved, error,
solve time, settle time). Writes ``results.json``, a PNG and the run as a rosbag2 bag (MCAP:
valve commands and states, plans, model outputs; ``jam_controller.recording``) in ``--out`` and
ends with a one-line summary. Exit 0 when every target was planned and every executed plan settled.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from jam_model.channels import fiber_channel
from jam_model.errors import ModelError
from jam_model.model_node import sample_topics
from jam_model.frames import stamp_to_seconds
from jam_model.qos import STATE_SUB
from jam_model.scene import Scene, load_scene

from .plan_status import Status, status_name
from .processes import Client, NodeProcess, localhost_env, wait_for
from .scene_files import SceneNotFound, resolve_scene



@dataclass
class Row:
    target: str
    status: str
    pattern: str = ""
    pressure: str = ""
    achieved: str = ""
    error: float = float("nan")          # in the unit named by error_unit
    error_unit: str = ""
    solve_time: float = float("nan")     # s
    settle_time: float = float("nan")    # s (nan: not executed or did not settle)
    settled: bool = False
    outcome: str = ""                    # the planner's line on the plan's outcome (why a row did not settle)
    data: dict = field(default_factory=dict)


class Demo:
    """The nodes as processes, plus a client node that publishes targets and listens."""

    def __init__(self, scene_path: Path, out: Path, timeout: float, planner_args=(), record: Path | None = None):
        self.scene_path, self.out, self.timeout = scene_path, out, timeout
        self.recorder = None
        self.scene = load_scene(scene_path)
        self.env = localhost_env()
        logs = out / "logs"
        args = ["--ros-args", "--params-file", str(scene_path)]
        self.processes: list[NodeProcess] = []
        self.client = None
        self.extra: dict = {}           # scene-specific results beside the rows (results.json)
        try:   # shipped defaults: the planner holds each plan against the driver's own watchdog
            for package, executable, extra in (("jam_controller", "valve_driver", []), ("jam_model", "model", []),
                                               ("jam_controller", "planner", list(planner_args))):
                self.processes.append(NodeProcess(package, executable, args + extra, self.env, logs))
            self.client = Client("demo")
            if record is not None:       # before any target: the bag has the whole run
                from .recording import Recorder

                # the bag starts at a valve state, so each model output in it has its input (replay)
                self.recorder = Recorder(self.client.node, record, scene_file=scene_path, start_at="valve_state")
            from jam_interfaces.msg import ExecutionState, Plan, ValveState

            self.plans = self.client.collect(Plan, "plan")
            self.execution = self.client.collect(ExecutionState, "execution_state")
            self.valve_states = self.client.collect(ValveState, "valve_state", qos=STATE_SUB)
            if self.recorder is not None:    # no target before the recording has every stream
                self.recorder.wait_until_recording(["valve_state", *sample_topics(self.scene)], 30)
        except BaseException:
            self.close()      # nothing started is left running
            raise

    def close(self) -> list[int]:
        if self.recorder is not None:
            counts = self.recorder.close()
            print(f"bag: {self.recorder.path} ({', '.join(f'{t} {n}' for t, n in sorted(counts.items()))}; "
                  f"{self.recorder.left_out} messages from before its first valve_state left out)", flush=True)
            self.recorder = None
        if self.client is not None:
            self.client.close()
            self.client = None
        return [p.stop() for p in self.processes]

    def check_alive(self) -> None:
        for p in self.processes:
            if p.proc.poll() is not None:
                raise RuntimeError(f"{p.name} exited with {p.proc.returncode}; log:\n{p.log()}")

    def publish(self, msg_type, topic: str, msg) -> tuple:
        """Publish one target; return (plan message, time published)."""
        if not hasattr(self, "_pubs"):
            self._pubs = {}
        if topic not in self._pubs:
            self._pubs[topic] = self.client.publisher(msg_type, topic)
            self.client.wait_for_subscribers(self._pubs[topic], timeout=30)
        self.plans.clear()
        self.execution.clear()
        t0 = time.monotonic()
        self._pubs[topic].publish(msg)
        plan = wait_for(lambda: self.plans[:1], 10, f"a plan for the target on {topic}")[0]
        return plan, t0

    def settle(self, done, t0: float, what: str):
        """Wait until done() returns a value; (value, settle time) or (None, nan)."""
        try:
            value = wait_for(done, self.timeout, what, poll=0.02)
        except AssertionError:
            self.check_alive()
            return None, float("nan")
        return value, time.monotonic() - t0


def pattern_text(command) -> str:
    names = [n for n, j in zip(command.fiber_names, command.fiber_jammed) if j]
    return ",".join(names) if names else "-"


def pressure_text(command) -> str:
    return " ".join(f"{n}={p / 1e3:.2f}kPa" for n, p in zip(command.chamber_names, command.chamber_pressure)) or "-"


def vector(p) -> np.ndarray:
    return np.array([p.x, p.y, p.z])


# ------------------------------------------------------------------------ chain scenes
def chain_listener(demo: Demo):
    from jam_interfaces.msg import ActuatorState
    from nav_msgs.msg import Path as PathMsg

    states = demo.client.collect(ActuatorState, "actuator_state", qos=20)
    paths = demo.client.collect(PathMsg, "actuator_path", qos=20)
    wait_for(lambda: states, 30, "actuator_state from the model")
    return states, paths


def outcome_of(demo: Demo, plan):
    """The planner's execution_state that says how following ``plan`` (or a re-plan of it) went: reached,
    held approximate, failed or canceled; None until it has said."""
    for m in list(demo.execution):
        if m.plan_sequence >= plan.command.sequence and m.outcome != m.OUTCOME_NONE:
            return m
    return None


def outcome_text(demo: Demo, plan) -> str:
    """The planner's line on how following ``plan`` went, for people."""
    outcome = outcome_of(demo, plan)
    return outcome.message if outcome is not None else "no outcome reported in time"


def settled_state(demo: Demo, states, plan):
    """The planner reports the plan reached, held approximate or failed: it judges the pose from *filtered*
    measured pressures, with the uncertainty of the sensor noise; the model's raw state is noisier (on the
    arm, 20 Pa of sensor noise is ~0.8 mm of tip), so it is shown, not judged. Returns (the planner's line,
    the model's state after the outcome) or (the line, None) for a plan not held."""
    state = outcome_of(demo, plan)
    if state is None:
        return None
    outcome = state.message
    if state.outcome not in (state.OUTCOME_REACHED, state.OUTCOME_HELD_APPROXIMATE):
        return outcome, None
    count = len(plan.predicted_chain_tips)
    latest = states[-1:] or [None]
    if latest[0] is None or len(latest[0].chain_tips) != count:
        return None
    return outcome, latest[0]


def run_omni(demo: Demo, quick: bool) -> list[Row]:
    from geometry_msgs.msg import Vector3Stamped

    states, paths = chain_listener(demo)
    count = 4 if quick else 24
    rows = []
    for i in range(count):
        azimuth = 2 * math.pi * i / count
        msg = Vector3Stamped()
        msg.header.frame_id = demo.scene.frame_id
        msg.vector.x, msg.vector.y = math.cos(azimuth), math.sin(azimuth)
        plan, t0 = demo.publish(Vector3Stamped, "target_direction", msg)
        row = Row(f"{math.degrees(azimuth):6.1f} deg", status_name(plan.status), pattern_text(plan.command),
                  pressure_text(plan.command), solve_time=plan.solve_time, error_unit="deg")
        if plan.status in (Status.OK, Status.APPROXIMATE):
            result, row.settle_time = demo.settle(lambda: settled_state(demo, states, plan), t0, "the plan to settle")
            row.settled = bool(result and result[1] is not None)
            row.outcome = result[0] if result else outcome_text(demo, plan)
            state = result[1] if row.settled else states[-1]
            seg = state.segments[0]
            tip = vector(state.tip.position)
            row.error = abs(math.degrees(math.remainder(seg.bend_direction - azimuth, 2 * math.pi)))
            row.achieved = (f"dir {math.degrees(seg.bend_direction) % 360:6.1f} deg, tip "
                            f"({tip[0] * 1e3:6.1f}, {tip[1] * 1e3:6.1f}, {tip[2] * 1e3:6.1f}) mm")
            row.data = {"tip": tip.tolist(), "centreline": [vector(p.pose.position).tolist() for p in paths[-1].poses],
                        "bend_direction": seg.bend_direction, "target_azimuth": azimuth}
        rows.append(row)
        progress(i + 1, count, row)
    plot_chains(demo.out / "omni_directions.png", rows,
                f"omni: {count} equally spaced azimuths at the nominal pressure (binary jamming limit)")
    measured = measure_fig_s8(demo, states, 3 if quick else None)
    demo.extra["fig_s8_readings"] = report_fig_s8(demo.out / "omni_fig_s8.png", demo.scene, count, measured)
    demo.extra["fig_s8"] = measured
    return rows


def measure_fig_s8(demo: Demo, states, limit: int | None = None) -> dict:
    """Fig S8 measured through the loop: each natural pattern at the nominal pressure, sent to the
    valve driver as a command of its own (the planner released first: it has no 'pattern' target),
    kept alive by a heartbeat, and the end effector the model computes from the *measured* state,
    averaged over 0.2 s once the chamber is within 100 Pa and the fibers as commanded."""
    from jam_interfaces.msg import ValveCommand
    from std_srvs.srv import Trigger

    from jam_model.fig_s8 import natural_patterns

    release = demo.client.service_client(Trigger, "release", "/jam/planner")
    future = release.call_async(Trigger.Request())
    wait_for(future.done, 10, "the release response")
    scene, seg = demo.scene, demo.scene.segments[0]
    pub = demo.client.publisher(ValveCommand, "valve_command")
    demo.client.wait_for_subscribers(pub, timeout=30)
    heartbeat = demo.client.heartbeat(pub)
    measured = {}
    try:
        for k, pattern in enumerate(natural_patterns(len(seg.fiber_angles))[:limit]):
            cmd = ValveCommand(sequence=1_000_000 + k,
                               fiber_names=[fiber_channel(seg.name, j) for j in range(len(pattern.jammed))],
                               fiber_jammed=list(pattern.jammed), vacuum_pressure=scene.vacuum_pressure,
                               chamber_names=[seg.name], chamber_pressure=[scene.nominal_pressure])
            heartbeat.publish(cmd)
            jammed = [fiber_channel(seg.name, j) for j, on in enumerate(pattern.jammed) if on]

            def settled():
                for v in demo.valve_states[-1:]:
                    fibers = dict(zip(v.fiber_names, v.fiber_pressure))
                    if v.last_sequence == cmd.sequence and abs(v.chamber_pressure[0] - scene.nominal_pressure) < 100 \
                            and all(fibers[n] < -scene.jam_threshold for n in jammed):
                        return stamp_to_seconds(v.header.stamp)
                return None

            since = wait_for(settled, demo.timeout, f"pattern {pattern.label} applied")
            measured[pattern.label] = mean_tip(states, since=since).tolist()
    finally:
        heartbeat.stop()
    return measured


def report_fig_s8(path: Path, scene: Scene, count: int, measured: dict | None = None) -> list[dict]:
    """Fig S8 as the model predicts it (the 24 natural patterns' end effector at the nominal
    pressure, table and 3D scatter), as measured through the loop where given, the binary
    model's direction error for the sweep, and the figure's two readings (returned)."""
    from jam_model.fig_s8 import binary_direction_error, fig_s8_points

    measured = measured or {}
    seg = scene.segments[0]
    points = fig_s8_points(seg, scene.nominal_pressure, scene.ogden)
    print(f"Fig S8 ({scene.nominal_pressure / 1e3:.1f} kPa): end effector of the natural patterns, mm "
          f"(predicted by the model; measured through the simulated board and the model node)")
    for p in points:
        x, y, z = (1e3 * v for v in p.tip)
        line = (f"  {p.label:10s} predicted ({x:7.1f}, {y:7.1f}, {z:7.1f})  "
                f"bend {math.degrees(p.bend_direction) % 360:6.1f} deg")
        if p.label in measured:
            m = np.array(measured[p.label]) * 1e3
            line += (f"  measured ({m[0]:7.1f}, {m[1]:7.1f}, {m[2]:7.1f})  "
                     f"{np.linalg.norm(m - np.array([x, y, z])):.2f} mm apart")
        print(line)
    err = binary_direction_error(seg.fiber_angles, count)
    print(f"binary jamming: {len(err.reachable)} bend azimuths; for {count} equally spaced targets the direction "
          f"error is {math.degrees(err.worst):.2f} deg worst, {math.degrees(err.median):.2f} deg median "
          f"(a limit of binary jamming: Note S5's FEA also used partially jammed fibers)")
    readings = print_fig_s8_readings(seg, scene)
    plt = _figure()
    fig = plt.figure(figsize=(7, 6))
    ax = _axes3d(fig)
    for run, colour in ((1, "tab:blue"), (2, "tab:orange"), (3, "tab:green")):
        t = np.array([p.tip for p in points if sum(p.jammed) == run]) * 1e3
        ax.scatter(t[:, 0], t[:, 1], t[:, 2], color=colour, s=18, label=f"{run} adjacent fiber(s), predicted")
        m = np.array([measured[p.label] for p in points if sum(p.jammed) == run and p.label in measured]) * 1e3
        if m.size:
            ax.scatter(m[:, 0], m[:, 1], m[:, 2], color=colour, marker="x", s=40, label=f"{run}: measured")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    ax.legend()
    ax.set_title(f"Fig S8: {len(points)} natural patterns at {scene.nominal_pressure / 1e3:.0f} kPa "
                 f"(dots predicted, x measured)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return readings


def print_fig_s8_readings(seg, scene: Scene) -> list[dict]:
    """Fig S8's 24 directions read two ways (the supplement gives no fiber count): 8 fibers (this
    stack's omni scene, assumed) and 12 fibers (the omni12 scene), each with its direction count."""
    from dataclasses import replace

    from jam_model.fig_s8 import FIG_S8_ASSUMED, fig_s8_reading

    print("Fig S8 read two ways (the supplement gives no fiber count):")
    out = []
    for q in (8, 12):
        segment = seg if len(seg.fiber_angles) == q else \
            replace(seg, fiber_angles=tuple(2 * math.pi * j / q for j in range(q)))
        r = fig_s8_reading(segment, scene.nominal_pressure, scene.ogden)
        which = "assumed: scene omni" if q == FIG_S8_ASSUMED else "scene omni12"
        print(f"  {r.label}: {len(r.points)} points, {r.directions} directions ({which})")
        out.append({"fibers": q, "points": len(r.points), "directions": r.directions,
                    "assumed": q == FIG_S8_ASSUMED})
    return out


def arm_targets(scene: Scene, quick: bool):
    from jam_model import forward_kinematics

    rng = np.random.default_rng(7)
    segments = scene.chain_segments(scene.chains[0])
    targets = []
    n_reachable = 2 if quick else 6
    for _ in range(n_reachable):
        patterns = [rng.random(len(s.fiber_angles)) < 0.3 for s in segments]
        pressures = rng.uniform(3e3, 0.95 * scene.pressure_max, len(segments))
        tip = forward_kinematics(segments, patterns, pressures, scene.ogden, base=scene.chains[0].base).tip
        targets.append(("reachable", tip[:3, 3]))
    targets.append(("unreachable", np.array([0.4, 0.0, 0.6])))
    if not quick:   # below the base, out of reach at pressure_max: the plan sits at the pressure limit
        # ((0, 0, -0.3) m for the arm, -0.45 m for the 3-segment trunk, which reaches -0.3 m
        # curled up, a pose so sensitive that 20 Pa of sensor noise is millimetres of tip)
        targets.append(("below the base", np.array([0.0, 0.0, -0.15 * len(segments)])))
    return targets


# s: a chain row's pose is measured this long after the plan is reported reached. "Reached" means
# within position_tolerance of the plan; the hold then trims a pose outside half of it (hold_band)
# once it has stayed out for settle_time (0.3 s), and the regulator follows in another ~0.3 s: what
# is held is measured, not the instant of reaching (one CI run measured 2.0 mm there on the trunk).
HELD_POSE_DELAY = 1.0
HELD_POSE_STATES = 50     # 0.5 s at 100 Hz


def mean_tip(states, count: int = 20, since=None) -> np.ndarray:
    """m: the model's tip averaged over ``count`` states (0.2 s at 100 Hz by default) from now on, or
    from the state stamped ``since`` (s) on: a loaded model node lags the board, and its outputs then
    describe older states. One raw state carries the sensor noise (20 Pa is ~0.8 mm of tip on the arm,
    ~1.3 mm on the trunk); the average of n carries 1/sqrt(n) of it (white noise)."""
    start = len(states)
    arrived: list = []
    cursor = start if since is None else 0

    def fresh():
        # Incremental: only the states that arrived since the last poll are looked at. Scanning (or
        # copying) the whole list every poll held the GIL long enough, once it had thousands of states,
        # to starve the client's spin thread: the demo's recorder then lost valve states.
        nonlocal cursor
        end = len(states)
        for s in states[cursor:end]:
            if since is None or stamp_to_seconds(s.header.stamp) >= since:
                arrived.append(s)
        cursor = end
        return arrived[:count] if len(arrived) >= count else None

    picked = wait_for(fresh, 10.0, f"{count} actuator states" + ("" if since is None else f" from {since:.3f} s on"),
                      poll=0.02)
    return np.mean([vector(s.tip.position) for s in picked], axis=0)


def run_arm(demo: Demo, quick: bool) -> list[Row]:
    from geometry_msgs.msg import PoseStamped

    states, paths = chain_listener(demo)
    targets = arm_targets(demo.scene, quick)
    rows = []
    for i, (kind, target) in enumerate(targets):
        msg = PoseStamped()
        msg.header.frame_id = demo.scene.frame_id
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in target)
        msg.pose.orientation.w = 1.0
        plan, t0 = demo.publish(PoseStamped, "target_pose", msg)
        label = f"{kind} ({target[0] * 1e3:.0f}, {target[1] * 1e3:.0f}, {target[2] * 1e3:.0f}) mm"
        row = Row(label, status_name(plan.status), pattern_text(plan.command), pressure_text(plan.command),
                  solve_time=plan.solve_time, error_unit="mm", error=plan.position_error * 1e3,
                  data={"kind": kind, "target": target.tolist(), "plan_error": plan.position_error})
        if plan.status in (Status.OK, Status.APPROXIMATE):
            result, row.settle_time = demo.settle(lambda: settled_state(demo, states, plan), t0, "the plan to settle")
            row.settled = bool(result and result[1] is not None)
            row.outcome = result[0] if result else outcome_text(demo, plan)
            latest = demo.valve_states[-1:]
            since = stamp_to_seconds(latest[0].header.stamp) if latest else None
            if row.settled:
                tip = mean_tip(states, HELD_POSE_STATES, since=None if since is None else since + HELD_POSE_DELAY)
            else:
                tip = vector(states[-1].tip.position)
            row.error = float(np.linalg.norm(tip - target) * 1e3)
            row.achieved = f"tip ({tip[0] * 1e3:.1f}, {tip[1] * 1e3:.1f}, {tip[2] * 1e3:.1f}) mm"
            row.data.update(tip=tip.tolist(), centreline=[vector(p.pose.position).tolist() for p in paths[-1].poses])
        else:
            row.achieved = f"not executed ({plan.message[:60]})"
            row.settled = plan.status == Status.UNREACHABLE and kind == "unreachable"
        rows.append(row)
        progress(i + 1, len(targets), row)
    name = demo.scene.name
    plot_chains(demo.out / f"{name}_poses.png", rows, f"{name}: tip pose targets", targets=[t for _, t in targets])
    if name == "arm":
        demo.extra["plant_differs"] = run_plant_differs(demo, quick)
    return rows


# The arm demo's actuator that is not the model: the Ogden unit 15 % above the scene's, 13.5 mm fibers
# (the scene's are 12.5 mm): within what the constants the paper leaves open allow (docs/plant.md).
PLANT_OGDEN_FACTOR, PLANT_FIBER_RADIUS = 1.15, 13.5e-3
# static patterns and pressures (Pa) whose tips on that plant are the targets (the plant reaches them)
PLANT_PATTERNS = [(("seg0/f0", "seg1/f1"), (8e3, 6e3)), (("seg0/f1", "seg1/f2"), (10e3, 7e3)),
                  (("seg0/f2", "seg0/f3", "seg1/f0"), (6e3, 11e3))]


def set_parameters(demo: Demo, node: str, values: dict) -> None:
    """Set parameters of one of the stack's nodes at run time (SetParameters); raises on a refusal."""
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    service = demo.client.service_client(SetParameters, f"/jam/{node}/set_parameters", f"/jam/{node}")
    request = SetParameters.Request()
    for name, value in values.items():
        v = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value) if isinstance(value, str) \
            else ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value))
        request.parameters.append(Parameter(name=name, value=v))
    future = service.call_async(request)
    wait_for(future.done, 10, f"{node} set_parameters")
    refused = [r.reason for r in future.result().results if not r.successful]
    if refused:
        raise RuntimeError(f"{node} refused {values}: {refused}")


def run_plant_differs(demo: Demo, quick: bool) -> list[dict]:
    """The arm's plant set off the model (live sim.plant.*), the same plant targets with tip_feedback model
    and measured: the planner's predicted error beside the measured tip's (what a lab would see)."""
    from geometry_msgs.msg import PoseStamped

    from jam_model.plant import Plant, PlantConstants
    from jam_model.qos import SENSOR

    from .planning.outcomes import StateOutcome

    scene = demo.scene
    plant = Plant(scene, PlantConstants("kinematic", PLANT_OGDEN_FACTOR * scene.ogden.unit,
                                        fiber_radius=PLANT_FIBER_RADIUS))
    targets = []
    for jammed, pressures in PLANT_PATTERNS[:1 if quick else len(PLANT_PATTERNS)]:
        fibers = {name: scene.vacuum_pressure if name in jammed else 0.0 for name in scene.fiber_names}
        targets.append(np.asarray(plant.tips(fibers, dict(zip(scene.chamber_names, pressures)))[plant.chain_names[0]])
                       [:3, 3])
    from geometry_msgs.msg import Vector3Stamped

    tips, model_errors = [], []
    demo.client.node.create_subscription(PoseStamped, "tip_pose_measured", tips.append, SENSOR)
    demo.client.node.create_subscription(Vector3Stamped, "model_error", model_errors.append, SENSOR)
    set_parameters(demo, "valve_driver", {"sim.plant.ogden_unit": plant.constants.ogden_unit,
                                          "sim.plant.fiber_radius": PLANT_FIBER_RADIUS})
    print(f"\nthe arm on a plant that is not the model: Ogden unit x{PLANT_OGDEN_FACTOR:g} "
          f"({plant.constants.ogden_unit:.0f} Pa), fiber radius {PLANT_FIBER_RADIUS * 1e3:g} mm (the scene: "
          f"{scene.ogden.unit:.0f} Pa, {scene.segments[0].fiber_radius * 1e3:g} mm); targets the plant reaches")
    print(f"{'target mm':>26s}  {'tip_feedback':12s} {'outcome':16s} {'predicted mm':>12s} {'measured mm':>11s} "
          f"{'model_error mm':>14s}")
    out = []
    try:
        for feedback in ("model", "measured"):
            set_parameters(demo, "planner", {"tip_feedback": feedback})
            for target in targets:
                msg = PoseStamped()
                msg.header.frame_id = scene.frame_id
                msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in target)
                msg.pose.orientation.w = 1.0
                plan, t0 = demo.publish(PoseStamped, "target_pose", msg)
                state = None
                if plan.status in (Status.OK, Status.APPROXIMATE):
                    state, _ = demo.settle(lambda: outcome_of(demo, plan), t0, "the plan's outcome")
                n, e = len(tips), len(model_errors)
                wait_for(lambda: len(tips) >= n + 20 and len(model_errors) >= e + 20, 5,
                         "measured tips and model_error after the outcome")
                measured = np.mean([vector(m.pose.position) for m in tips[n:n + 20]], axis=0)
                # the model node's model_error: the measured tip minus the model's, from the state at its stamp
                model_error = np.mean([vector(m.vector) for m in model_errors[e:e + 20]], axis=0)
                row = {"tip_feedback": feedback, "target": target.tolist(),
                       "outcome": StateOutcome(state.outcome).name if state is not None else "none",
                       "predicted_error_mm": (state.predicted_error if state is not None else math.nan) * 1e3,
                       "measured_error_mm": float(np.linalg.norm(measured - target) * 1e3),
                       "model_error_mm": float(np.linalg.norm(model_error) * 1e3)}
                out.append(row)
                label = f"({target[0] * 1e3:.1f}, {target[1] * 1e3:.1f}, {target[2] * 1e3:.1f})"
                print(f"{label:>26s}  {feedback:12s} {row['outcome'][:16]:16s} {row['predicted_error_mm']:12.3f} "
                      f"{row['measured_error_mm']:11.3f} {row['model_error_mm']:14.3f}", flush=True)
    finally:       # the plant back to the model's constants, the loop back on the model
        set_parameters(demo, "valve_driver", {"sim.plant.ogden_unit": scene.ogden.unit,
                                              "sim.plant.fiber_radius": scene.segments[0].fiber_radius})
        set_parameters(demo, "planner", {"tip_feedback": "model"})
    return out


def run_gripper(demo: Demo, quick: bool) -> list[Row]:
    from std_msgs.msg import String

    states, _ = chain_listener(demo)
    rows = []
    bases = [c.base[:3, 3] for c in demo.scene.chains]
    for i, mode in enumerate(("pinch", "hook", "twist")):
        plan, t0 = demo.publish(String, "target_mode", String(data=mode))
        row = Row(mode, status_name(plan.status), pattern_text(plan.command), pressure_text(plan.command),
                  solve_time=plan.solve_time, error_unit="deg", error=math.degrees(plan.orientation_error))
        if plan.status in (Status.OK, Status.APPROXIMATE):
            result, row.settle_time = demo.settle(lambda: settled_state(demo, states, plan), t0, "the grasp to settle")
            row.settled = bool(result and result[1] is not None)
            row.outcome = result[0] if result else outcome_text(demo, plan)
            tips = [vector(p.position) for p in (result[1] if row.settled else states[-1]).chain_tips]
            # Fingertip displacement from the finger base, split along the palm's radial and
            # tangential (counterclockwise) directions at that finger.
            radial = [float(np.dot(t - b, b / np.linalg.norm(b))) for t, b in zip(tips, bases)]
            tangential = [float(np.cross(b / np.linalg.norm(b), t - b)[2]) for t, b in zip(tips, bases)]
            row.achieved = ("radial " + " ".join(f"{r * 1e3:+.1f}" for r in radial) + " mm, tangential "
                            + " ".join(f"{t * 1e3:+.1f}" for t in tangential) + " mm")
            row.data = {"tips": [t.tolist() for t in tips], "bases": [b.tolist() for b in bases],
                        "radial": radial, "tangential": tangential}
        rows.append(row)
        progress(i + 1, 3, row)
    plot_gripper(demo.out / "gripper_modes.png", rows)
    return rows


def run_membrane(demo: Demo, quick: bool) -> list[Row]:
    from jam_interfaces.msg import MembraneState, ShapeTarget
    from sensor_msgs.msg import PointCloud2

    states = demo.client.collect(MembraneState, "membrane_state", qos=20)
    clouds = demo.client.collect(PointCloud2, "membrane_surface", qos=20)
    wait_for(lambda: states, 30, "membrane_state from the model")
    rows = []
    shapes = [("flat", 0.0), ("cylinder", 0.0), ("dome", 0.0), ("saddle", 0.0)]
    expected_sign = {"flat": 0, "cylinder": 0, "dome": 1, "saddle": -1}
    for i, (shape, curvature) in enumerate(shapes):
        msg = ShapeTarget(shape_class=shape, curvature=curvature)
        msg.header.frame_id = demo.scene.frame_id
        plan, t0 = demo.publish(ShapeTarget, "target_shape", msg)
        row = Row(shape, status_name(plan.status), pattern_text(plan.command), pressure_text(plan.command),
                  solve_time=plan.solve_time, error_unit="1/m")
        case = {"dome": "cap"}.get(shape, shape)
        wanted = plan.command.chamber_pressure[0] if plan.command.chamber_pressure else 0.0

        def settled():
            for s in states[-2:]:
                vs = demo.valve_states[-1:] or [None]
                if s.shape_class == case and vs[0] is not None and abs(vs[0].chamber_pressure[0] - wanted) < 100:
                    return s
            return None

        state, row.settle_time = demo.settle(settled, t0, f"the {shape} shape")
        if state is not None:
            row.settled = True
            row.achieved = (f"k1 {state.principal_curvature_1:+.2f} k2 {state.principal_curvature_2:+.2f} 1/m, "
                            f"K {state.gaussian_curvature:+.2f} 1/m^2, H {state.mean_curvature:+.2f} 1/m")
            row.error = float(plan.target_error)
            # The surface is a display topic (display_rate, 20 Hz): wait for one of this shape, not any.
            stamp = (state.header.stamp.sec, state.header.stamp.nanosec)
            cloud = wait_for(lambda: [c for c in list(clouds) if (c.header.stamp.sec, c.header.stamp.nanosec) >= stamp],
                             5.0, f"a membrane_surface of the {shape} shape")[-1]
            points = np.frombuffer(bytes(cloud.data), dtype=np.float32).reshape(-1, 3)
            row.data = {"class": state.shape_class, "gaussian": state.gaussian_curvature,
                        "mean": state.mean_curvature, "k1": state.principal_curvature_1,
                        "k2": state.principal_curvature_2, "expected_sign": expected_sign[shape],
                        "points": points.tolist()}
        rows.append(row)
        progress(i + 1, len(shapes), row)
    plot_membrane(demo.out / "membrane_shapes.png", rows)
    return rows


def run_fiber(demo: Demo, quick: bool) -> list[Row]:
    from jam_interfaces.msg import FiberStiffnessArray
    from std_msgs.msg import Float64

    from jam_model.fiber import fiber_stiffness

    stiff = demo.client.collect(FiberStiffnessArray, "fiber_stiffness", qos=20)
    wait_for(lambda: stiff, 30, "fiber_stiffness from the model")
    params = demo.scene.fiber
    k_low = fiber_stiffness(params, vacuum_pa=2e3).jammed
    k_high = fiber_stiffness(params, vacuum_pa=-demo.scene.vacuum_pressure).jammed
    targets = list(np.linspace(k_low, k_high, 3 if quick else 6))
    targets.append(1.5 * k_high)        # beyond reach: APPROXIMATE at the strongest vacuum
    rows = []
    for i, k_target in enumerate(targets):
        plan, t0 = demo.publish(Float64, "target_stiffness", Float64(data=float(k_target)))
        vacuum = plan.command.vacuum_pressure
        row = Row(f"{k_target:8.1f} N/m", status_name(plan.status), pattern_text(plan.command),
                  f"vacuum {vacuum / 1e3:.2f} kPa", solve_time=plan.solve_time, error_unit="N/m")
        planned = k_target - plan.target_error if k_target > k_high else k_target

        def settled():
            for m in list(stiff)[-2:]:
                f = m.fibers[0]
                if f.jammed and abs(f.stiffness - planned) <= 0.003 * planned:
                    return m
            return None

        m, row.settle_time = demo.settle(settled, t0, "the fiber stiffness to settle")
        if m is not None:
            f = m.fibers[0]
            row.settled = True
            row.error = abs(f.stiffness - k_target)
            row.achieved = f"{f.stiffness:8.1f} N/m at {f.vacuum_pressure / 1e3:.2f} kPa, slip {f.slip_force:.2f} N"
            row.data = {"stiffness": f.stiffness, "vacuum": f.vacuum_pressure,
                        "curve_extension": list(m.curve_extension), "curve_force": list(m.curve_force)}
        rows.append(row)
        progress(i + 1, len(targets), row)
    plot_fiber(demo.out / "fiber_curves.png", rows)
    return rows


RUNNERS = {"omni": run_omni, "omni12": run_omni, "arm": run_arm, "trunk": run_arm, "gripper": run_gripper,
           "membrane": run_membrane, "fiber": run_fiber}


# ------------------------------------------------------------------------ output
def progress(done: int, total: int, row: Row) -> None:
    why = "" if row.settled or not row.outcome else f" -- not settled: {row.outcome}"
    print(f"[{done}/{total}] {row.target}: {row.status}, error {row.error:.3g} {row.error_unit}, "
          f"settle {row.settle_time:.2f} s{why}", flush=True)


def print_table(rows: list[Row]) -> None:
    header = ["target", "status", "pattern", "pressure", "achieved", "error", "solve ms", "settle s"]
    table = [[r.target, r.status, r.pattern, r.pressure, r.achieved, f"{r.error:.3g} {r.error_unit}",
              f"{r.solve_time * 1e3:.2f}", f"{r.settle_time:.2f}"] for r in rows]
    widths = [max(len(h), *(len(t[i]) for t in table)) for i, h in enumerate(header)]
    print("  ".join(h.ljust(w) for h, w in zip(header, widths)))
    print("  ".join("-" * w for w in widths))
    for t in table:
        print("  ".join(c.ljust(w) for c, w in zip(t, widths)))


def _axes3d(fig, index=111):
    ax = fig.add_subplot(index, projection="3d")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    return ax


def _figure():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_chains(path: Path, rows: list[Row], title: str, targets=None) -> None:
    plt = _figure()
    fig = plt.figure(figsize=(7, 6))
    ax = _axes3d(fig)
    for r in rows:
        if "centreline" in r.data:
            c = np.array(r.data["centreline"]) * 1e3
            ax.plot(c[:, 0], c[:, 1], c[:, 2], color="tab:orange", alpha=0.6, lw=1)
            t = np.array(r.data["tip"]) * 1e3
            ax.scatter(*t, color="tab:blue", s=14)
    if targets is not None:
        t = np.array(targets) * 1e3
        ax.scatter(t[:, 0], t[:, 1], t[:, 2], marker="x", color="tab:red", s=30, label="targets")
        ax.legend()
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_gripper(path: Path, rows: list[Row]) -> None:
    plt = _figure()
    fig, axes = plt.subplots(1, 3, figsize=(11, 4))
    for ax, r in zip(axes, rows):
        if "tips" in r.data:
            b = np.array(r.data["bases"]) * 1e3
            t = np.array(r.data["tips"]) * 1e3
            ax.scatter(b[:, 0], b[:, 1], marker="s", color="gray", label="finger base")
            ax.scatter(t[:, 0], t[:, 1], color="tab:blue", label="fingertip")
            for bi, ti in zip(b, t):
                ax.annotate("", ti[:2], bi[:2], arrowprops={"arrowstyle": "->"})
        ax.set_aspect("equal")
        ax.set_title(f"{r.target} (seen from above)")
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_membrane(path: Path, rows: list[Row]) -> None:
    plt = _figure()
    fig = plt.figure(figsize=(12, 3.5))
    for i, r in enumerate(rows):
        ax = _axes3d(fig, 141 + i)
        if "points" in r.data:
            p = np.array(r.data["points"]) * 1e3
            ax.scatter(p[:, 0], p[:, 1], p[:, 2], c=p[:, 2], s=4, cmap="viridis")
            ax.set_title(f"{r.target}: K {r.data['gaussian']:+.1f} 1/m^2", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_fiber(path: Path, rows: list[Row]) -> None:
    plt = _figure()
    fig, ax = plt.subplots(figsize=(6, 4))
    for r in rows:
        if "curve_force" in r.data:
            ax.plot(np.array(r.data["curve_extension"]) * 1e3, r.data["curve_force"],
                    label=f"{r.data['vacuum'] / 1e3:.1f} kPa")
    ax.set_xlabel("extension (mm)")
    ax.set_ylabel("force (N)")
    ax.set_title("jammed fiber force-displacement (model, cf. Fig 2A)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def summary(scene: str, rows: list[Row]) -> str:
    errors = np.array([r.error for r in rows if math.isfinite(r.error)])
    solve = np.array([r.solve_time for r in rows if math.isfinite(r.solve_time)])
    unit = rows[0].error_unit if rows else ""
    worst = f"{errors.max():.3g}" if errors.size else "n/a"
    median = f"{np.median(errors):.3g}" if errors.size else "n/a"
    return (f"summary: scene {scene}, {len(rows)} targets, {sum(r.settled for r in rows)} settled, "
            f"worst error {worst} {unit}, median error {median} {unit}, "
            f"median solve time {np.median(solve) * 1e3:.3f} ms")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="omni",
                        help="installed scene name (omni, omni12, arm, trunk, gripper, membrane, fiber) or a "
                             "scene file path")
    parser.add_argument("--quick", action="store_true", help="a few targets only (tests)")
    parser.add_argument("--out", default=None, help="output folder (default out/demo/<scene>)")
    parser.add_argument("--timeout", type=float, default=20.0, help="s; longest wait for one target to settle")
    parser.add_argument("--record", default=None, metavar="PATH",
                        help="bag folder to write (rosbag2, MCAP; default <out>/bag, replaced if it exists)")
    parser.add_argument("--no-record", action="store_true", help="do not record the run")
    args = parser.parse_args(argv)
    try:
        scene_path = resolve_scene(args.scene)
    except SceneNotFound as exc:
        print(f"demo: {exc}", file=sys.stderr)
        return 2
    try:
        scene = load_scene(scene_path)
    except ModelError as exc:
        print(f"demo: invalid scene file {scene_path}: {exc}", file=sys.stderr)
        return 2
    runner = RUNNERS.get(scene.name)
    if runner is None:
        print(f"demo: no demo script for scene {scene.name!r}; known: {sorted(RUNNERS)}", file=sys.stderr)
        return 2
    out = Path(args.out or Path("out") / "demo" / scene.name)
    out.mkdir(parents=True, exist_ok=True)
    planner_args = ["-p", "direction_mode:=azimuth"] if scene.name in ("omni", "omni12") else []
    record = None
    if not args.no_record:
        record = Path(args.record) if args.record else out / "bag"
        if args.record is None and record.is_dir():
            shutil.rmtree(record)         # the default bag is this output folder's own
    from .discovery import running_stack

    running = running_stack("/jam")
    if running:
        print(f"demo: a stack is already running in /jam in ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')} "
              f"({', '.join(running)}): stop it first, or run the demo in another domain "
              f"(echo N > .ros_domain_id, then source env.sh)", file=sys.stderr)
        return 2
    print(f"demo: scene '{scene.name}' from {scene_path}; nodes: valve_driver, model, planner "
          f"(ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')}, discovery on localhost); output in {out}", flush=True)
    try:
        demo = Demo(scene_path, out, args.timeout, planner_args, record)
    except Exception as exc:
        print(f"demo: cannot start the nodes: {type(exc).__name__}: {exc}".splitlines()[0], file=sys.stderr)
        return 2
    code = 0
    try:
        rows = runner(demo, args.quick)
        demo.check_alive()
    except Exception as exc:
        print(f"demo: failed: {exc}", file=sys.stderr)
        rows, code = [], 1
    finally:
        exits = demo.close()
    if rows:
        print()
        print_table(rows)
        results = {"scene": scene.name, "rows": [asdict(r) for r in rows], **demo.extra}
        (out / "results.json").write_text(json.dumps(results, indent=1))
        pictures = sorted(str(p) for p in out.glob("*.png"))
        print(f"\npictures: {', '.join(pictures)}\nresults: {out / 'results.json'}")
        if not all(r.settled for r in rows):
            code = 1
    if any(e != 0 for e in exits):
        print(f"demo: node exit codes {exits} (logs in {out / 'logs'})", file=sys.stderr)
        code = 1
    print(summary(scene.name, rows), flush=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
