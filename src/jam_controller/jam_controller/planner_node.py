"""planner: a target in, a valve pattern plus pressure out.

Targets, by what the scene has (docs/planner.md):

- ``target_direction`` (geometry_msgs/Vector3Stamped) and ``target_pose``
  (geometry_msgs/PoseStamped): one chain (``target_chain``) of an ``actuator`` scene;
- ``target_mode`` (std_msgs/String): grasp modes ``pinch``, ``hook``, ``twist`` of a scene with
  several chains (the gripper);
- ``target_stiffness`` (std_msgs/Float64, N/m): the ``fiber`` scene;
- ``target_shape`` (jam_interfaces/ShapeTarget): the ``membrane`` scene.

Serves ``solve`` (jam_interfaces/Solve: plan only), publishes ``plan`` (jam_interfaces/Plan)
and, unless ``dry_run``, ``valve_command`` with an increasing sequence. While a chain plan
executes it watches ``valve_state`` and trims the chamber pressures until the model's pose
from the *measured* pressures is within tolerance of the plan, then holds it: a heartbeat keeps
the driver's watchdog fed and the closed loop keeps trimming, until the next target, ``release``
or ``stop`` (std_srvs/Trigger). It reports on ``execution_status`` (std_msgs/String, for people)
and ``execution_state`` (jam_interfaces/ExecutionState, typed). A bad target gets an INVALID plan
with the reason, sends nothing and changes nothing.

``tip_feedback``: ``model`` (default) judges the model's pose from the measured pressures;
``measured`` judges the tip measured on ``tip_pose_measured[/<chain>]``, and re-plans pose targets
with the model's Ogden unit fitted to the measured tips when the trims cannot remove the measured error.

This node is the shell (parameters, topics, the action, timers): planning is
:mod:`jam_controller.planning.scene_planner`, following a plan :mod:`jam_controller.planning.plan_runner`
with the policy :mod:`jam_controller.execution`, the parameters :mod:`jam_controller.planning.parameters`.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.node import Node

from jam_model.node_tools import ConfigurationError, LiveParameters, declare, declare_scene, run_node, subscribe_newest
from jam_model.qos import pub_qos, sub_qos

from .clock_thread import ClockThread
from .execution import ExecutionConfig, ExecutionTracker, auto_heartbeat_period, heartbeat_problem
from .planning import plan_messages as messages
from .planning.plan_runner import Outputs, PlanRunner
from .planning.outcomes import GoalOutcome, refused_outcome
from .planning.parameters import PARAMETERS, PLANNER_FIELDS, TRACKER_FIELDS
from .planning.scene_planner import PlannerSettings, ScenePlanner
from .tip_feedback import TipFeedback

_TICK_PERIOD = 0.02   # s: the heartbeat clock's resolution (heartbeats are >= 5 periods apart)


class PlannerNode(Node):
    def __init__(self, argv, context=None):
        super().__init__("planner", namespace="/jam", context=context)
        import uuid

        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseStamped, Vector3Stamped
        from jam_interfaces.action import ReachTarget
        from jam_interfaces.msg import ExecutionState, Plan, ShapeTarget, ValveCommand, ValveState
        from jam_interfaces.srv import Solve
        from jam_model.motion_capture import tip_topic
        from std_msgs.msg import Float64, String
        from std_srvs.srv import Trigger
        from tf2_msgs.msg import TFMessage

        from .live_writers import LiveWriters
        from .planning.measured_tips import MeasuredTips

        self.ReachTarget = ReachTarget
        self.scene = scene = declare_scene(self, argv)
        self.driver_timeout: float | None = None    # s, the watchdog the driver reports in valve_state
        self.heartbeat_setting = 0.0
        live, values = LiveParameters(self), {}
        for p in PARAMETERS:
            limits = dict(low=p.value("low", scene), high=p.value("high", scene), integer=p.integer)
            if p.live:
                values[p.name] = live.declare(p.name, p.value("default", scene), p.description,
                                              lambda v, name=p.name: self.apply(name, v), check=p.check(), **limits)
            else:
                values[p.name] = declare(self, p.name, p.value("default", scene), p.description, **limits)
                if p.problem(values[p.name]):
                    raise ConfigurationError(f"parameter {p.name!r} = {values[p.name]!r}: {p.problem(values[p.name])}")
        live.add_check("heartbeat_period", lambda v: heartbeat_problem(v, self.driver_timeout) if v > 0 else None)
        self.heartbeat_setting, self.cancel_action = values["heartbeat_period"], values["cancel_action"]
        try:
            self.planner = ScenePlanner(scene, PlannerSettings(**{k: values[k] for k in PLANNER_FIELDS}))
        except ValueError as exc:
            raise ConfigurationError(str(exc)) from exc
        config = {field: values[name] for name, field in TRACKER_FIELDS.items()}
        config.update(tip_feedback=TipFeedback(config["tip_feedback"]), heartbeat_period=self._heartbeat_period())
        self.tracker = ExecutionTracker(ExecutionConfig(pressure_max=scene.pressure_max, **config))
        self.tips = MeasuredTips(scene.frame_id, len(scene.chains) if scene.has("actuator") else 0,
                                 values["tip_timeout"])
        # The driver serves one source at a time (ValveCommand.source): this planner's, for its lifetime.
        source = f"{self.get_fully_qualified_name()}:{uuid.uuid4().hex[:12]}"
        log = self.get_logger()
        self.runner = PlanRunner(scene, self.planner, self.tracker, self.tips, source, Outputs(
            send=lambda m: self.command_pub.publish(m), plan=lambda m: self.plan_pub.publish(m),
            status=lambda text: self.status_pub.publish(String(data=text)), state=lambda m: self.state_pub.publish(m),
            stamp=lambda: self.get_clock().now().to_msg(), info=log.info, warning=log.warning, error=log.error,
            throttled=lambda text: log.warning(text, throttle_duration_sec=2.0), ended=self.end_goal,
            followed=self._followed, feedback=self.publish_feedback, blind=self._blind), values["max_replans"])
        self.runner.dry_run = values["dry_run"]
        self._heartbeat_clock: ClockThread | None = None
        self.goal = None              # the reach_target goal being executed: GoalRun
        self.feedback_period = 0.05   # s, at most 20 Hz of action feedback

        # QoS (the topic table jam_model.qos.TOPICS, README "QoS"): a late subscriber gets the last plan and
        # status; commands are reliable and volatile; the measured state is read best effort.
        self.plan_pub = self.create_publisher(Plan, "plan", pub_qos("plan"))
        self.command_pub = self.create_publisher(ValveCommand, "valve_command", pub_qos("valve_command"))
        self.status_pub = self.create_publisher(String, "execution_status", pub_qos("execution_status"))
        self.state_pub = self.create_publisher(ExecutionState, "execution_state", pub_qos("execution_state"))
        # Every target topic is read, whatever the scene has: a target of a kind the scene lacks gets an
        # INVALID plan with the reason (never silence); the log line names the kinds the scene takes.
        p = self.planner
        for msg_type, topic, make_plan in (
                (Vector3Stamped, "target_direction", lambda m: p.direction(m.header.frame_id, m.vector)),
                (PoseStamped, "target_pose", lambda m: p.pose(m.header.frame_id, m.pose)),
                (String, "target_mode", lambda m: p.mode(m.data)),
                (Float64, "target_stiffness", lambda m: p.stiffness(m.data)),
                (ShapeTarget, "target_shape", lambda m: p.shape(m.shape_class, m.curvature))):
            def on_target(m, plan=make_plan):      # the newest target wins (Plan.targets_dropped counts the rest)
                self.execute(self.safely(lambda: plan(m)))

            subscribe_newest(self, msg_type, topic, on_target, sub_qos(topic), self._dropped)
        self.create_subscription(TFMessage, "/tf_static", self.on_tf_static, sub_qos("/tf_static"))
        self.state_writers = LiveWriters()       # valve drivers heard from lately: two means two stacks here
        self.create_subscription(ValveState, "valve_state", self._on_state_from, sub_qos("valve_state"))
        names = [c.name for c in scene.chains]
        for index in self.tips.filters:
            tips = tip_topic(names, names[index])
            self.create_subscription(PoseStamped, tips, lambda msg, index=index: self.on_tip(msg, index), sub_qos(tips))
        self.action_server = ActionServer(self, ReachTarget, "reach_target", self.execute_goal,
                                          goal_callback=lambda request: GoalResponse.ACCEPT,
                                          cancel_callback=self.on_cancel_goal)
        self.create_service(Solve, "solve", self.on_solve)
        self.create_service(Trigger, "stop", self.on_stop)
        self.create_service(Trigger, "release", self.on_release)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", pub_qos("/diagnostics"))
        self.create_timer(1.0, self.on_diagnostics)
        targets = ["target_direction", "target_pose"] + (["target_mode"] if len(names) > 1 else []) \
            if scene.has("actuator") else []
        targets += ["target_stiffness"] * scene.has("fiber") + ["target_shape"] * scene.has("membrane")
        log.info(f"scene '{scene.name}': targets on {', '.join(targets)}; plans in [0, {p.planning_max:.0f}] Pa "
                 f"(trims up to {scene.pressure_max:.0f} Pa); dry_run={values['dry_run']}; a reached plan is held "
                 f"until the next target, release or stop")

    # ------------------------------------------------------------------ the planner's parts, as tests read them
    solvers = property(lambda self: self.planner.solvers)
    slip_policy = property(lambda self: self.planner.settings.slip_policy)
    unit_fit = property(lambda self: self.planner.unit_fit)
    tip_filters = property(lambda self: self.tips.filters)
    tip_rejections = property(lambda self: self.tips.rejections)
    slip_margin = property(lambda self: self.scene.slip_margin)
    current = property(lambda self: self.runner.current, lambda self, plan: setattr(self.runner, "current", plan))
    tip_samples = property(lambda self: self.runner.tip_samples)

    def predict_tips(self, fibers, chambers):
        """The current plan's chains' tips for a measured state, as the model node computes them."""
        return self.planner.tips(fibers, chambers, self.runner.current.chain_indices)

    def on_tf_static(self, msg) -> None:
        """Static transforms: the frames a target may be given in (each checked; a bad one is ignored)."""
        with self.runner.lock:
            for why in self.planner.add_static_transforms(msg.transforms):
                self.get_logger().warning(f"ignoring a /tf_static transform: {why}", throttle_duration_sec=5.0)

    def plan_direction(self, frame_id: str, vector):
        return self.planner.direction(frame_id, vector)

    def plan_pose(self, frame_id: str, pose, orientation_weight: float = 0.0):
        return self.planner.pose(frame_id, pose, orientation_weight)

    def execute(self, plan) -> None:
        self.runner.execute(plan)

    def carry_out(self, update, end_goal: bool = True) -> None:
        self.runner.carry_out(update, end_goal)

    def replan(self) -> None:
        self.runner.replan()

    # ------------------------------------------------------------------ parameters
    def apply(self, name: str, value) -> None:
        """A parameter set at run time: to the planner, the tracker, the measured tips or the executor."""
        if name in PLANNER_FIELDS:
            self.planner.configure(**{name: value})
        if name == "tip_feedback":
            value = TipFeedback(value)
            if value is TipFeedback.MODEL:      # the fitted model is measured feedback's alone
                self.planner.reset_model()
                self.runner.tip_samples = []
        elif name == "tip_timeout":
            self.tips.set_timeout(value)
        elif name == "heartbeat_period":
            self.heartbeat_setting, value = value, None
            self.tracker.configure(heartbeat_period=self._heartbeat_period())
        elif name in ("dry_run", "max_replans"):
            setattr(self.runner, name, value)
        if name in TRACKER_FIELDS and value is not None:
            self.tracker.configure(**{TRACKER_FIELDS[name]: value})

    def _heartbeat_period(self) -> float:
        """The configured period, or a tenth of the driver's reported watchdog (auto)."""
        if self.heartbeat_setting > 0 and heartbeat_problem(self.heartbeat_setting, self.driver_timeout) is None:
            return self.heartbeat_setting
        return auto_heartbeat_period(self.driver_timeout)

    def _learn_driver_timeout(self, timeout: float) -> None:
        if not (math.isfinite(timeout) and timeout > 0) or timeout == self.driver_timeout:
            return
        self.driver_timeout = timeout
        problem = heartbeat_problem(self.heartbeat_setting, timeout) if self.heartbeat_setting > 0 else None
        if problem:
            self.get_logger().error(f"parameter heartbeat_period refused: {problem}; using a tenth of the "
                                    f"driver's timeout, {auto_heartbeat_period(timeout):.3g} s")
        self.tracker.configure(heartbeat_period=self._heartbeat_period())

    # ------------------------------------------------------------------ targets, measured tips, the solve service
    def safely(self, make_plan):
        return self.planner.safely(make_plan, self.get_logger().error)

    def _dropped(self) -> None:
        self.runner.targets_dropped += 1

    def on_tip(self, msg, index: int) -> None:
        """A measured tip: into the chain's filter, or ignored (counted, throttled warning) when it cannot be used."""
        try:
            reason = self.tips.add_pose(index, msg, time.time())
        except Exception as exc:   # never die on a message
            self.get_logger().warning(f"ignoring a measured tip: {type(exc).__name__}: {exc}",
                                      throttle_duration_sec=2.0)
            return
        if reason is not None:
            r = self.tips.rejections
            self.get_logger().warning(f"ignoring a measured tip of chain {self.scene.chains[index].name!r}: "
                                      f"{reason.value}; {r.total} ignored so far ({r.summary()})",
                                      throttle_duration_sec=2.0)

    def on_solve(self, request, response):
        plan = self.planner.request(request, request.frame_id)
        response.plan = self.runner.to_message(plan, self.runner.command_for(plan, 0))
        return response

    # ------------------------------------------------------------------ reach_target action
    async def execute_goal(self, goal_handle):
        """Plan, execute and wait for the outcome; the plan stays held after the goal ends
        (REACHED, HELD_APPROXIMATE) until the next goal or target, release, stop or cancel."""
        from rclpy.task import Future

        R, runner = self.ReachTarget.Result, self.runner
        request = goal_handle.request
        plan = runner.refused(self.planner.request(request, request.header.frame_id))
        outcome = refused_outcome(plan.status, runner.dry_run)
        if outcome is not None:
            runner.execute(plan)          # publishes the plan; sends nothing; preempts nothing
            message = plan.message if outcome != R.DRY_RUN else f"dry_run: planned, not executed ({plan.message})"
            if outcome == R.DRY_RUN:
                goal_handle.succeed()       # what was asked (a plan) was done
            else:
                goal_handle.abort()
            return R(plan=runner.to_message(plan, runner.command_for(plan, 0)), outcome=int(outcome), message=message)
        with runner.lock:
            runner.execute(plan)             # ends a running goal as PREEMPTED
            run = GoalRun(handle=goal_handle, future=Future(), plan=plan, plan_msg=runner.last_plan_msg)
            self.goal = run
        outcome, message = await run.future
        with runner.lock:
            if self.goal is run:
                self.goal = None
        if outcome == R.CANCELED and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        elif outcome in (R.REACHED, R.HELD_APPROXIMATE):
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return R(plan=run.plan_msg, outcome=outcome, message=message)

    def end_goal(self, outcome: int, message: str) -> None:
        # From either thread: the goal's coroutine awaits the future and goes on in the executor.
        run, self.goal = self.goal, None
        if run is not None and not run.future.done():
            run.future.set_result((outcome, message))

    def _followed(self, plan_msg) -> None:
        if self.goal is not None:
            self.goal.plan_msg = plan_msg

    def on_cancel_goal(self, goal_handle):
        with self.runner.lock:
            if self.goal is None or self.goal.handle is not goal_handle:
                return CancelResponse.REJECT
            vent = self.cancel_action == "vent"
            update = self.runner.stop(end_goal=False) if vent else self.runner.release(end_goal=False)
            self.end_goal(int(GoalOutcome.CANCELED), f"canceled ({self.cancel_action}): {update.report}")
        return CancelResponse.ACCEPT

    def publish_feedback(self, msg, force: bool = False) -> None:
        """Phase, trims, the judged error and the target chain's tip from the measured state."""
        run, current = self.goal, self.runner.current
        now = time.monotonic()
        if run is None or current is None or (now - run.feedback_sent < self.feedback_period and not force):
            return
        run.feedback_sent = now
        tip = None
        if current.chain_indices:
            try:
                tip = self.runner.predictor(msg)({})[0]
            except Exception:     # a state the model cannot use: feedback without a tip
                pass
        run.handle.publish_feedback(messages.feedback_message(self.tracker, tip))

    def _blind(self) -> None:
        if self.goal is not None:
            self.goal.handle.publish_feedback(messages.feedback_message(self.tracker, blind=True))

    # ------------------------------------------------------------------ timers and services
    def start_heartbeat(self) -> None:
        """Run the heartbeat clock (:meth:`on_tick` every 20 ms) on a thread of its own, so that it never
        waits behind the executor's queue of states, targets and solves; ``main`` starts it. In-process
        tests that call on_tick themselves leave it off."""
        if self._heartbeat_clock is None:
            def on_error(exc: BaseException) -> None:
                self.get_logger().error(f"heartbeat clock: {type(exc).__name__}: {exc}", throttle_duration_sec=2.0)

            self._heartbeat_clock = ClockThread(self.on_tick, _TICK_PERIOD, "heartbeat", on_error).start()

    def stop_heartbeat(self) -> None:
        """Stop the heartbeat clock and wait for a tick in progress (before the context goes away)."""
        clock, self._heartbeat_clock = self._heartbeat_clock, None
        if clock is not None:
            clock.stop()

    def destroy_node(self):
        self.stop_heartbeat()
        return super().destroy_node()

    def on_tick(self) -> None:
        """The execution policy's clock (a heartbeat, a vent resent, a blind or timed-out report), carried
        out on the heartbeat thread (or by a test)."""
        self.runner.tick()

    def on_diagnostics(self) -> None:
        """1 Hz: the execution's health (a blind hold, a limited or failed plan) for diagnostic tools."""
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        with self.runner.lock:    # one consistent picture of the tracker
            level, why = self.tracker.health(time.monotonic())
            values = messages.diagnostic_values(self.tracker, self.runner.targets_dropped, self.driver_timeout,
                                                self.tips.age_text(time.time()), self.tips.rejections.total)
        status = DiagnosticStatus(name=f"{self.get_fully_qualified_name()}: execution", hardware_id="planner",
                                  level=bytes([int(level)]), message=why)
        status.values = [KeyValue(key=k, value=v) for k, v in values]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(array)

    def on_stop(self, request, response):
        response.success, response.message = True, self.runner.stop().report
        return response

    def on_release(self, request, response):
        response.success, response.message = True, self.runner.release().report
        return response

    def on_shutdown(self) -> None:
        self.stop_heartbeat()        # first: nothing may be sent after the release
        self.runner.shutdown()

    # ------------------------------------------------------------------ the closed loop
    def on_state(self, msg) -> bool:
        """The closed loop on one valve_state; True when the state was usable (known channels)."""
        with self.runner.lock:
            self._learn_driver_timeout(float(msg.command_timeout))
            usable = self.runner.on_state(msg)
        self.runner.run_pending_replan()        # outside the lock: the heartbeat goes on meanwhile
        return usable

    def _on_state_from(self, msg) -> None:
        """A valve_state: a usable one counts its driver (ValveState.driver) as live; two live drivers are
        two stacks in this namespace, and new targets are refused until one stops."""
        from .execution import Event

        if not (self.on_state(msg) and msg.driver):
            return
        runner = self.runner
        with runner.lock:
            self.state_writers.heard(msg.driver, time.monotonic())
            drivers = self.state_writers.alive(time.monotonic())
            rivals = (f"{drivers} valve drivers publish valve_state in {self.get_namespace()}: two stacks share "
                      f"this namespace; new targets are not executed until one stops") if drivers > 1 else None
            if rivals != runner.rivals:
                runner.rivals = rivals
                if rivals:
                    self.get_logger().error(rivals)
                    runner.report(f"conflict: {rivals}", Event.CONFLICT)


@dataclass
class GoalRun:
    """The reach_target goal being executed."""

    handle: object
    future: object                # rclpy Future, resolved with (outcome, message)
    plan: object                  # ScenePlan
    plan_msg: object              # jam_interfaces/Plan as published
    feedback_sent: float = -math.inf   # s, monotonic


def main(args=None) -> int:
    def make_node(argv, context=None):
        node = PlannerNode(argv, context=context)
        node.start_heartbeat()
        return node

    return run_node(make_node, args, name="planner")


if __name__ == "__main__":
    sys.exit(main())
