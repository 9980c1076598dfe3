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
or ``stop`` (std_srvs/Trigger). The policy is :mod:`jam_controller.execution`; this node
publishes what it decides, and reports on ``execution_status`` (std_msgs/String). A bad target
gets an INVALID plan with the reason, sends nothing and changes nothing.

``tip_feedback``: ``model`` (default) judges the model's pose from the measured pressures;
``measured`` judges the tip measured on ``tip_pose_measured[/<chain>]`` (:mod:`.tip_feedback`),
and re-plans pose targets with the model's Ogden unit fitted to the measured tips when the trims
cannot remove the measured error.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from dataclasses import dataclass, replace

import numpy as np
from rclpy.node import Node

from rclpy.action import ActionServer, CancelResponse, GoalResponse

from jam_model.qos import COMMAND, LATCHED, SENSOR, STATE_SUB

from jam_model.node_tools import ConfigurationError, LiveParameters, declare, declare_scene, pose_from_matrix, run_node

from .clock_thread import ClockThread
from .execution import (ACTIVE, Event, ExecutionConfig, ExecutionTracker, Phase, auto_heartbeat_period,
                        heartbeat_problem)
from .planning.outcomes import StateOutcome, goal_outcome, phase_text, refused_outcome, tip_code, wire_phase
from .tip_feedback import TipFeedback, TipFilter, TipObservation, TipStatus

_TICK_PERIOD = 0.02   # s: the heartbeat clock's resolution (heartbeats are >= 5 periods apart)
_TIP_SAMPLES = 20     # judged states the Ogden unit is fitted to (the newest ones)


class PlannerNode(Node):
    def __init__(self, argv, context=None):
        super().__init__("planner", namespace="/jam", context=context)
        from jam_interfaces.action import ReachTarget
        from jam_interfaces.msg import ExecutionState, Plan, ValveCommand, ValveState
        from jam_interfaces.srv import Solve
        from std_msgs.msg import String
        from std_srvs.srv import Trigger

        from .scene_targets import ScenePlan
        from .plan_status import Status

        self.Plan, self.ValveCommand, self.String, self.ReachTarget = Plan, ValveCommand, String, ReachTarget
        self.ExecutionState = ExecutionState
        self.ScenePlan, self.Status = ScenePlan, Status
        self.scene = scene = declare_scene(self, argv)
        self.driver_timeout: float | None = None    # s, the watchdog the driver reports in valve_state
        live = LiveParameters(self)
        self.dry_run = live.declare("dry_run", False, "plan only: new targets publish a plan, never a valve_command "
                                    "(a plan already held stays held)", lambda v: setattr(self, "dry_run", v))
        self.position_tolerance = live.declare(
            "position_tolerance", 1e-3, "m; a pose plan within this of the target is OK, and the measured pose "
            "within this of the plan is reached", self._set_position_tolerance, low=1e-9, high=1.0)
        self.orientation_tolerance = live.declare(
            "orientation_tolerance", 0.02, "rad; a direction (or weighted orientation) within this of the target is OK",
            self._set_orientation_tolerance, low=1e-9, high=math.pi)
        self.value_tolerance = live.declare(
            "value_tolerance", 1e-3, "1; relative tolerance of stiffness and curvature targets",
            lambda v: setattr(self, "value_tolerance", v), low=1e-12, high=1.0)
        self.max_solve_time = live.declare("max_solve_time", 0.05, "s; time budget of one pose solve",
                                           lambda v: setattr(self, "max_solve_time", v), low=1e-4, high=10.0)
        self.direction_mode = declare(
            self, "direction_mode", "pointing",
            "pointing: a target_direction is where the tip should point (fixes bend direction and angle); "
            "azimuth: only its direction around the axis counts, at nominal_pressure (read-only)")
        if self.direction_mode not in ("pointing", "azimuth"):
            raise ConfigurationError(f"parameter 'direction_mode' = {self.direction_mode!r}: use pointing or azimuth")
        self.trim_headroom = declare(
            self, "trim_headroom", 500.0,
            "Pa; plans stay within [0, pressure_max - this] so that the closed loop can trim a regulator that "
            "settles below its setpoint (default: the driver's settle_tolerance) (read-only)",
            low=0.0, high=0.5 * scene.pressure_max)
        from jam_model.slip import SLIP_POLICIES

        self.slip_policy = live.declare(
            "slip_policy", "refuse",
            "refuse | report | off: a plan whose taut fibers would carry more than (1 - slip_margin) of their "
            "slip tension (eq 17; equilibrium scenes and per-fiber vacuum) is refused (INVALID) or reported",
            lambda v: setattr(self, "slip_policy", v),
            check=lambda v: None if v in SLIP_POLICIES else f"use one of {list(SLIP_POLICIES)}")
        # The margin is the scene's (its loader already proved that with one vacuum level no pattern
        # slips up to pressure_max with it): one value for the loader, the planner and the tests.
        self.slip_margin = scene.slip_margin
        self.per_fiber_vacuum = declare(
            self, "per_fiber_vacuum", False,
            "the board regulates one vacuum per fiber (equilibrium scenes then grade the vacuums); the simulated "
            "board has one supply (read-only)")
        config = ExecutionConfig(pressure_max=scene.pressure_max)
        closed_loop = live.declare("closed_loop", True,
                                   "trim chamber pressures until the model's measured pose matches the plan, "
                                   "and again while it is held", lambda v: self.tracker.configure(closed_loop=v))
        timeout = live.declare("execution_timeout", 5.0, "s; give up reaching a plan (reported) after this",
                               lambda v: self.tracker.configure(timeout=v), low=0.1, high=600.0)
        settle = live.declare("settle_time", 0.3, "s; wait this long after a command before judging or trimming",
                              lambda v: self.tracker.configure(settle_time=v), low=0.0, high=60.0)
        self.heartbeat_setting = live.declare(
            "heartbeat_period", 0.0,
            "s; resend the held command this often to feed the driver's watchdog. 0: a tenth of the "
            "command_timeout the driver reports in valve_state (0.1 s until one is known); a period longer "
            "than half the driver's timeout is refused", self._set_heartbeat,
            check=lambda v: heartbeat_problem(v, self.driver_timeout) if v > 0 else None, low=0.0, high=60.0)
        feedback = live.declare(
            "tip_feedback", "model", "model | measured: what settling and holding judge, the model's pose from the "
            "measured pressures (model) or the tip measured on tip_pose_measured (measured; pose re-plans with the "
            "model's Ogden unit fitted to the measured tips)", self._set_tip_feedback,
            check=lambda v: None if v in [f.value for f in TipFeedback] else "use model or measured")
        tip_timeout = live.declare(
            "tip_timeout", 0.2, "s; a measured tip whose newest sample is older than this is stale: the hold goes "
            "on the model and says so", self._set_tip_timeout, low=0.01, high=10.0)
        self.max_replans = live.declare(
            "max_replans", 1, "1; re-plans of a pose target with the model corrected by the measured tips before "
            "it is reported approximate (tip_feedback measured)", lambda v: setattr(self, "max_replans", v),
            low=0, high=10, integer=True)
        self.tracker = ExecutionTracker(replace(config, position_tolerance=self.position_tolerance, timeout=timeout,
                                                settle_time=settle, closed_loop=closed_loop,
                                                heartbeat_period=self._heartbeat_period(),
                                                tip_feedback=TipFeedback(feedback), tip_timeout=tip_timeout))
        chain_names = [c.name for c in scene.chains]
        target_chain = declare(self, "target_chain", chain_names[0] if chain_names else "",
                               "chain that direction and pose targets move (default: the first)")
        self.solvers = []
        if scene.has("actuator"):
            from .solver import ChainSolver

            if target_chain not in chain_names:
                raise ConfigurationError(f"parameter 'target_chain' = {target_chain!r}: the scene's chains are "
                                         f"{chain_names}")
            try:
                planning_max = scene.pressure_max - self.trim_headroom
                self.solvers = [ChainSolver(scene.chain_segments(c), scene.ogden, planning_max, base=c.base,
                                            position_tolerance=self.position_tolerance,
                                            orientation_tolerance=self.orientation_tolerance,
                                            nominal_pressure=min(scene.nominal_pressure, planning_max))
                                for c in scene.chains]
            except Exception as exc:
                raise ConfigurationError(f"cannot build the solver: {exc}") from exc
            self.chain_index = chain_names.index(target_chain)
        # The heartbeat clock runs on a thread of its own (start_heartbeat): this lock is what it shares
        # with the executor's callbacks (the tracker, the command it resends, the goal). Planning runs
        # outside it; one state's judgement (well under a millisecond on the shipped scenes) runs inside.
        self._lock = threading.RLock()
        self._heartbeat_clock: ClockThread | None = None
        self.sequence = 0
        # The driver serves one source at a time (ValveCommand.source): this planner's, for its lifetime.
        import uuid

        self.source = f"{self.get_fully_qualified_name()}:{uuid.uuid4().hex[:12]}"
        self.targets_dropped = 0      # targets replaced by a newer one before they were planned
        self.current = None
        self.last_command = None
        self.last_plan_msg = None
        self.plan_sequence = 0                   # the current plan's first command (ExecutionState.plan_sequence)
        self.plan_outcome = StateOutcome.NONE         # how following it went so far (ExecutionState.outcome)

        # QoS: a late subscriber gets the last plan and status (transient local, depth 1); commands are
        # reliable and volatile (a stale command replayed into a restarted driver would move hardware);
        # the measured state is read best-effort, which matches reliable and best-effort publishers.
        # (jam_model.qos, README "QoS").
        self.plan_pub = self.create_publisher(Plan, "plan", LATCHED)
        self.command_pub = self.create_publisher(ValveCommand, "valve_command", COMMAND)
        self.status_pub = self.create_publisher(String, "execution_status", LATCHED)
        self.state_pub = self.create_publisher(ExecutionState, "execution_state", LATCHED)
        # Every target topic is read, whatever the scene has: a target of a kind the scene lacks gets an
        # INVALID plan with the reason (never silence); the log line names the kinds the scene takes.
        from geometry_msgs.msg import PoseStamped, Vector3Stamped
        from jam_interfaces.msg import ShapeTarget
        from std_msgs.msg import Float64

        self.target_subscription(Vector3Stamped, "target_direction",
                                 lambda m: self.plan_direction(m.header.frame_id, m.vector))
        self.target_subscription(PoseStamped, "target_pose", lambda m: self.plan_pose(m.header.frame_id, m.pose))
        self.target_subscription(String, "target_mode", lambda m: self.plan_mode(m.data))
        self.target_subscription(Float64, "target_stiffness", lambda m: self.plan_stiffness(m.data))
        self.target_subscription(ShapeTarget, "target_shape", lambda m: self.plan_shape(m.shape_class, m.curvature))
        targets = []
        if scene.has("actuator"):
            targets += ["target_direction", "target_pose"] + (["target_mode"] if len(scene.chains) > 1 else [])
        if scene.has("fiber"):
            targets.append("target_stiffness")
        if scene.has("membrane"):
            targets.append("target_shape")
        from .live_writers import LiveWriters

        self.state_writers = LiveWriters()       # valve drivers heard from lately: two means two stacks here
        self.rivals: str | None = None
        self.create_subscription(ValveState, "valve_state", self._on_state_from, STATE_SUB)
        self._subscribe_tips()
        self.cancel_action = declare(
            self, "cancel_action", "release",
            "what canceling a reach_target goal does to the plan: release (end the heartbeat; the driver vents "
            "after its command_timeout) or vent (stop: vent every channel at once) (read-only)")
        if self.cancel_action not in ("release", "vent"):
            raise ConfigurationError(f"parameter 'cancel_action' = {self.cancel_action!r}: use release or vent")
        self.goal = None              # the reach_target goal being executed: GoalRun
        self.feedback_period = 0.05   # s, at most 20 Hz of action feedback
        self.action_server = ActionServer(self, ReachTarget, "reach_target", self.execute_goal,
                                          goal_callback=lambda request: GoalResponse.ACCEPT,
                                          cancel_callback=self.on_cancel_goal)
        self.create_service(Solve, "solve", self.on_solve)
        self.create_service(Trigger, "stop", self.on_stop)
        self.create_service(Trigger, "release", self.on_release)
        from diagnostic_msgs.msg import DiagnosticArray

        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_timer(1.0, self.on_diagnostics)
        self.get_logger().info(
            f"scene '{scene.name}': targets on {', '.join(targets)}; plans in [0, "
            f"{scene.pressure_max - self.trim_headroom:.0f}] Pa (trims up to {scene.pressure_max:.0f} Pa); "
            f"dry_run={self.dry_run}; a reached plan is held until the next target, release or stop")

    # ------------------------------------------------------------------ measured tips
    def _subscribe_tips(self) -> None:
        """One filter and one tip_pose_measured[/<chain>] subscription per chain (SENSOR QoS)."""
        from geometry_msgs.msg import PoseStamped
        from jam_model.model_error import TipLimits, TipRejections
        from jam_model.motion_capture import tip_topic

        self.model_scene = self.scene        # the scene, or with the Ogden unit fitted to measured tips
        self.unit_fit = None                 # the last fit (tip_feedback measured), for people
        self.corrected_solvers = None        # ChainSolvers on model_scene, once it differs from the scene
        self.tip_samples: list = []          # judged states: (fibers, filtered pressures, measured tips, chains)
        self.tip_filters: dict[int, TipFilter] = {}
        self.tip_rejections = TipRejections()
        self.tip_limits = TipLimits(self.scene.frame_id, max_age=1.0, max_lead=0.05)
        if not self.scene.has("actuator"):
            return
        names = [c.name for c in self.scene.chains]
        for index, chain in enumerate(names):
            self.tip_filters[index] = TipFilter(timeout=self.tracker.config.tip_timeout)
            self.create_subscription(PoseStamped, tip_topic(names, chain),
                                     lambda msg, index=index: self.on_tip(msg, index), SENSOR)

    def on_tip(self, msg, index: int) -> None:
        """A measured tip: into the chain's filter, or ignored (counted, throttled warning) when it cannot be used."""
        from jam_model.model_error import check_tip
        from jam_model.frames import stamp_to_seconds

        try:
            stamp = stamp_to_seconds(msg.header.stamp)
            p, q = msg.pose.position, msg.pose.orientation
            position = (float(p.x), float(p.y), float(p.z))
            orientation = (q.x, q.y, q.z, q.w)
            reason = check_tip(stamp, msg.header.frame_id, position, orientation, time.time(), self.tip_limits)
        except Exception as exc:   # never die on a message
            self.get_logger().warning(f"ignoring a measured tip: {type(exc).__name__}: {exc}",
                                      throttle_duration_sec=2.0)
            return
        if reason is not None:
            total = self.tip_rejections.add(reason)
            self.get_logger().warning(f"ignoring a measured tip of chain {self.scene.chains[index].name!r}: "
                                      f"{reason.value}; {total} ignored so far ({self.tip_rejections.summary()})",
                                      throttle_duration_sec=2.0)
            return
        self.tip_filters[index].add(stamp, position)

    def _reset_tip_filters(self) -> None:
        """A command changed the pose: measured tips count from settle_time after now (their stamps)."""
        since = time.time() + self.tracker.config.settle_time
        for f in self.tip_filters.values():
            f.reset(since)

    def tip_observation(self, now: float) -> tuple[TipObservation | None, TipStatus]:
        """The filtered measured tips of the current plan's chains, and their status (the worst chain's) at
        ``now`` (s, the stamp clock: the valve_state being judged, so that a planner that stalled and catches
        up on its queue does not take the tips for stale)."""
        chains = self.current.chain_indices if self.current is not None else []
        filters = [self.tip_filters[i] for i in chains if i in self.tip_filters]
        if not filters or len(filters) != len(chains):
            return None, TipStatus.NONE
        statuses = [f.status(now) for f in filters]
        if TipStatus.STALE in statuses:
            return None, TipStatus.STALE
        if TipStatus.NONE in statuses:
            return None, TipStatus.NONE
        return TipObservation(np.array([f.value for f in filters]), max(f.std for f in filters),
                              min(f.samples for f in filters)), TipStatus.FRESH

    def _set_tip_feedback(self, value: str) -> None:
        self.tracker.configure(tip_feedback=TipFeedback(value))
        if TipFeedback(value) is TipFeedback.MODEL:      # the fitted model is measured feedback's alone
            self.model_scene, self.corrected_solvers, self.unit_fit, self.tip_samples = self.scene, None, None, []

    def _set_tip_timeout(self, value: float) -> None:
        self.tracker.configure(tip_timeout=value)
        for f in self.tip_filters.values():
            f.timeout = value

    # ------------------------------------------------------------------ live parameters
    def _set_position_tolerance(self, value: float) -> None:
        self.position_tolerance = value
        for solver in self.solvers:
            solver.position_tolerance = value
        self.tracker.configure(position_tolerance=value)

    def _set_orientation_tolerance(self, value: float) -> None:
        self.orientation_tolerance = value
        for solver in self.solvers:
            solver.orientation_tolerance = value

    def _heartbeat_period(self) -> float:
        """The configured period, or a tenth of the driver's reported watchdog (auto)."""
        if self.heartbeat_setting > 0 and heartbeat_problem(self.heartbeat_setting, self.driver_timeout) is None:
            return self.heartbeat_setting
        return auto_heartbeat_period(self.driver_timeout)

    def _set_heartbeat(self, value: float) -> None:
        self.heartbeat_setting = value
        if hasattr(self, "tracker"):
            self.tracker.configure(heartbeat_period=self._heartbeat_period())

    def _learn_driver_timeout(self, timeout: float) -> None:
        if not (math.isfinite(timeout) and timeout > 0) or timeout == self.driver_timeout:
            return
        self.driver_timeout = timeout
        problem = heartbeat_problem(self.heartbeat_setting, timeout) if self.heartbeat_setting > 0 else None
        if problem:
            self.get_logger().error(f"parameter heartbeat_period refused: {problem}; using a tenth of the "
                                    f"driver's timeout, {auto_heartbeat_period(timeout):.3g} s")
        self.tracker.configure(heartbeat_period=self._heartbeat_period())

    # ------------------------------------------------------------------ planning (plain data)
    def _invalid(self, reason: str):
        return self.ScenePlan(self.Status.INVALID, message=reason)

    def _frame_error(self, frame_id: str) -> str | None:
        if frame_id and frame_id != self.scene.frame_id:
            return f"target frame '{frame_id}' is not the base frame '{self.scene.frame_id}' (no tf lookup here)"
        return None

    def _from_chain(self, index: int, result, refine=None, scene=None, errors_of=None):
        """A ChainSolver result -> ScenePlan (only that chain's channels are commanded). ``refine``:
        for an equilibrium scene, result -> ChainPlan re-solved (and slip-checked) in that model.
        Every plan is then held to the fiber limits (``fiber_limits``): a vacuum beyond eq 6's fitted
        range is refused, a segment whose jammed fiber would pass the strain limit stops at it
        (APPROXIMATE); ``errors_of(tip) -> (position error m, orientation error rad)`` re-measures
        the stopped plan against its target. ``scene``: the model that plans (default the scene's own;
        with tip feedback, the one corrected by measured tips)."""
        scene = scene or self.scene
        if refine is not None and result.status not in (self.Status.INVALID, self.Status.UNREACHABLE):
            from .equilibrium_plans import check_slip

            started = time.perf_counter()
            chain = self.scene.chains[index]
            refined = check_slip(scene, scene.chain_segments(chain), refine(chain, result),
                                 self.slip_policy, self.slip_margin)
            plan = self.ScenePlan(refined.status, message=refined.message,
                                  position_error=refined.position_error, orientation_error=refined.orientation_error,
                                  solve_time=float(result.solve_time) + time.perf_counter() - started,
                                  candidates=int(result.candidates), slip_usage=refined.slip_usage)
            if refined.status == self.Status.INVALID:
                return plan
            patterns, pressures, tip, vacuums = refined.patterns, refined.pressures, refined.tip, refined.vacuums
        else:
            plan = self.ScenePlan(result.status, message=result.message,
                                  position_error=float(result.position_error),
                                  orientation_error=float(result.orientation_error),
                                  solve_time=float(result.solve_time), candidates=int(result.candidates))
            if result.status == self.Status.INVALID:
                return plan
            patterns, pressures, tip, vacuums = result.patterns, result.pressures, result.tip, None
        chain = self.scene.chains[index]
        from .fiber_limits import stop_at_strain_limit, vacuum_reason

        segments = scene.chain_segments(chain)
        why = vacuum_reason(scene, segments, patterns, vacuums)
        if why:
            return self._invalid(f"refused: {why}")
        pressures, stopped = stop_at_strain_limit(scene, segments, patterns, pressures, vacuums)
        if stopped:
            from jam_model.chain_model import chain_model

            vac = vacuums if vacuums is not None else [np.where(np.asarray(p, bool), -scene.vacuum_pressure, 0.0)
                                                       for p in patterns]
            tip = np.asarray(chain_model(scene, segments, patterns, pressures, vac, base=chain.base).pose.tips[-1])
            if errors_of is not None:
                pos, ori = errors_of(tip)
                plan.position_error = plan.position_error if pos is None else float(pos)
                plan.orientation_error = plan.orientation_error if ori is None else float(ori)
            plan.status = max(plan.status, self.Status.APPROXIMATE)
            head, _, rest = plan.message.partition(": ")
            plan.message = (f"{plan.status.name}: {rest if rest else head}; stopped at the fiber strain limit: "
                            f"{stopped}")
        for i, (seg, pattern, pressure) in enumerate(zip(self.scene.chain_segments(chain), patterns, pressures)):
            for j, jam in enumerate(pattern):
                plan.fibers[f"{seg.name}/f{j}"] = bool(jam)
                if vacuums is not None:
                    plan.fiber_vacuum[f"{seg.name}/f{j}"] = -float(vacuums[i][j]) if jam else 0.0
            plan.chambers[seg.name] = float(pressure)
        plan.vacuum_pressure = self.scene.vacuum_pressure if any(plan.fibers.values()) else 0.0
        plan.chain_tips = [np.asarray(tip, dtype=float)]
        plan.chain_indices = [index]
        return plan

    def _equilibrium(self) -> bool:
        return self.scene.segment_model == "equilibrium"

    def plan_direction(self, frame_id: str, vector):
        if not self.solvers:
            return self._invalid(f"scene '{self.scene.name}' has no actuator: direction targets do not apply")
        reason = self._frame_error(frame_id)
        if reason:
            return self._invalid(reason)
        solver = self.solvers[self.chain_index]
        target = [vector.x, vector.y, vector.z]
        result = solver.solve_direction(target, use_nominal_pressure=self.direction_mode == "azimuth")
        refine = None
        if self._equilibrium():
            from .equilibrium_plans import equilibrium_direction

            def refine(chain, r):
                return equilibrium_direction(self.scene, chain, r, target, self.direction_mode == "azimuth",
                                             self.orientation_tolerance, self.per_fiber_vacuum)
        chain = self.scene.chains[self.chain_index]

        def errors_of(tip):
            z, t = np.asarray(tip)[:3, 2], np.asarray(target, dtype=float)
            if self.direction_mode == "azimuth":       # only the azimuth about the chain's axis counts
                zl, tl = chain.base[:3, :3].T @ z, chain.base[:3, :3].T @ t
                d = math.atan2(zl[1], zl[0]) - math.atan2(tl[1], tl[0])
                return None, abs((d + math.pi) % (2.0 * math.pi) - math.pi)
            return None, math.acos(max(-1.0, min(1.0, float(z @ t) / float(np.linalg.norm(t)))))

        return self._from_chain(self.chain_index, result, refine, errors_of=errors_of)

    def plan_pose(self, frame_id: str, pose, orientation_weight: float = 0.0):
        if not self.solvers:
            return self._invalid(f"scene '{self.scene.name}' has no actuator: pose targets do not apply")
        reason = self._frame_error(frame_id)
        if reason:
            return self._invalid(reason)
        if not math.isfinite(orientation_weight) or orientation_weight < 0:
            return self._invalid(f"orientation_weight must be finite and >= 0 m/rad, got {orientation_weight}")
        p, q = pose.position, pose.orientation
        orientation = [q.x, q.y, q.z, q.w] if orientation_weight > 0 else None
        if orientation is not None:
            norm = math.sqrt(sum(v * v for v in orientation))
            if not math.isfinite(norm) or abs(norm - 1.0) > 1e-3:
                return self._invalid(f"orientation quaternion (x, y, z, w) = {tuple(orientation)} has norm {norm:.6g}: "
                                     f"give a unit quaternion with orientation_weight {orientation_weight:g} m/rad "
                                     f"(or orientation_weight 0 to ignore it)")
        return self._solve_pose((float(p.x), float(p.y), float(p.z)), orientation, orientation_weight)

    def _solve_pose(self, position, orientation, orientation_weight: float):
        """A pose plan for the target chain with the model that plans now: the scene's, or with tip_feedback
        measured and a fitted Ogden unit, the corrected one (model_scene)."""
        scene = self.model_scene if self.corrected_solvers is not None else self.scene
        solvers = self.corrected_solvers if self.corrected_solvers is not None else self.solvers
        result = solvers[self.chain_index].solve_pose(list(position), orientation,
                                                      orientation_weight=orientation_weight,
                                                      max_time=self.max_solve_time)
        refine = None
        if self._equilibrium():
            from .equilibrium_plans import equilibrium_pose

            def refine(chain, r):
                return equilibrium_pose(scene, chain, r, list(position), self.position_tolerance,
                                        self.per_fiber_vacuum)

        def errors_of(tip):
            return float(np.linalg.norm(np.asarray(tip)[:3, 3] - np.asarray(position, dtype=float))), None

        plan = self._from_chain(self.chain_index, result, refine, scene, errors_of)
        plan.pose_target = (tuple(position), orientation, orientation_weight)
        if self.corrected_solvers is not None and plan.message:
            plan.message += f" (model corrected by measured tips: {self.unit_fit.text()})"
        return plan

    def plan_mode(self, mode: str):
        if len(self.solvers) < 2:
            return self._invalid(f"scene '{self.scene.name}' has no named modes (a gripper's pinch, hook, twist)")
        from .scene_targets import plan_grasp

        return plan_grasp(self.scene, self.solvers, mode)

    def plan_stiffness(self, stiffness: float):
        if not self.scene.has("fiber"):
            return self._invalid(f"scene '{self.scene.name}' has no fiber component: stiffness targets do not apply")
        from .scene_targets import plan_stiffness

        return plan_stiffness(self.scene, stiffness, tolerance=self.value_tolerance)

    def plan_shape(self, shape: str, curvature: float):
        if not self.scene.has("membrane"):
            return self._invalid(f"scene '{self.scene.name}' has no membrane: shape targets do not apply")
        from .scene_targets import plan_shape

        return plan_shape(self.scene, shape, curvature or None, tolerance=self.value_tolerance)

    def safely(self, make_plan):
        started = time.perf_counter()
        try:
            plan = make_plan()
        except Exception as exc:  # never die on a target
            self.get_logger().error(f"planning failed: {type(exc).__name__}: {exc}")
            plan = self._invalid(f"internal error: {type(exc).__name__}: {exc}")
        if not plan.solve_time:
            plan.solve_time = time.perf_counter() - started
        return plan

    # ------------------------------------------------------------------ subscriptions and service
    def target_subscription(self, msg_type, topic: str, make_plan) -> None:
        """A target topic on which the newest target wins: when targets come faster than the planner,
        the ones still queued behind the newest are taken and dropped (counted in Plan.targets_dropped)."""
        holder = {}

        def on_target(msg) -> None:
            msg = self.newest(holder["subscription"], msg)
            self.execute(self.safely(lambda: make_plan(msg)))

        holder["subscription"] = self.create_subscription(msg_type, topic, on_target, COMMAND)

    def newest(self, subscription, msg):
        """The newest message waiting on ``subscription``. The executor hands over one message per
        wait; taking the rest here (rclpy's own take, as its executors call it) is what lets the
        newest win without a second thread."""
        while True:
            try:
                with subscription.handle:
                    taken = subscription.handle.take_message(subscription.msg_type, subscription.raw)
            except Exception:   # an API this rclpy does not have: plan the one we were given
                return msg
            if taken is None:
                return msg
            self.targets_dropped += 1
            msg = taken[0]

    def plan_request(self, request, frame_id: str):
        """A plan for a Solve request or a reach_target goal (the same target fields)."""
        from jam_interfaces.srv import Solve

        R = Solve.Request
        handlers = {
            R.TARGET_DIRECTION: lambda: self.plan_direction(frame_id, request.direction),
            R.TARGET_POSE: lambda: self.plan_pose(frame_id, request.pose, request.orientation_weight),
            R.TARGET_MODE: lambda: self.plan_mode(request.mode),
            R.TARGET_STIFFNESS: lambda: self.plan_stiffness(request.stiffness),
            R.TARGET_SHAPE: lambda: self.plan_shape(request.mode, request.magnitude),
        }
        handler = handlers.get(request.target_type)
        if handler is None:
            return self._invalid(f"unknown target_type {request.target_type}; known: 0 direction, 1 pose, "
                                 f"2 mode, 3 stiffness, 4 shape")
        return self.safely(handler)

    def on_solve(self, request, response):
        plan = self.plan_request(request, request.frame_id)
        response.plan = self.to_message(plan, self.command_for(plan, 0))
        return response

    # ------------------------------------------------------------------ reach_target action
    async def execute_goal(self, goal_handle):
        """Plan, execute and wait for the outcome; the plan stays held after the goal ends
        (REACHED, HELD_APPROXIMATE) until the next goal or target, release, stop or cancel."""
        from rclpy.task import Future

        R = self.ReachTarget.Result
        request = goal_handle.request
        plan = self.plan_request(request, request.header.frame_id)
        if self.rivals and plan.status not in (self.Status.INVALID, self.Status.UNREACHABLE) and not self.dry_run:
            plan = self._invalid(f"not executed: {self.rivals}")
        outcome = refused_outcome(plan.status, self.dry_run)
        if outcome is not None:
            self.execute(plan)          # publishes the plan; sends nothing; preempts nothing
            message = plan.message if outcome != R.DRY_RUN else f"dry_run: planned, not executed ({plan.message})"
            if outcome == R.DRY_RUN:
                goal_handle.succeed()       # what was asked (a plan) was done
            else:
                goal_handle.abort()
            return R(plan=self.to_message(plan, self.command_for(plan, 0)), outcome=int(outcome), message=message)
        with self._lock:
            self.execute(plan)             # ends a running goal as PREEMPTED
            run = GoalRun(handle=goal_handle, future=Future(), plan=plan, plan_msg=self.last_plan_msg)
            self.goal = run
        outcome, message = await run.future
        with self._lock:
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

    def on_cancel_goal(self, goal_handle):
        with self._lock:
            if self.goal is None or self.goal.handle is not goal_handle:
                return CancelResponse.REJECT
            if self.cancel_action == "vent":
                update = self.tracker.stop(self.send_vent(), time.monotonic())
            else:
                update = self.tracker.release()
            self.carry_out(update, end_goal=False)
            self.end_goal(self.ReachTarget.Result.CANCELED, f"canceled ({self.cancel_action}): {update.report}")
        return CancelResponse.ACCEPT

    def goal_outcome(self, outcome) -> int:
        return int(goal_outcome(outcome, self.current.status if self.current is not None else self.Status.OK))

    def publish_feedback(self, msg, force: bool = False) -> None:
        """Phase, trims, the judged error and the target chain's tip from the measured state."""
        run = self.goal
        now = time.monotonic()
        if run is None or self.current is None or (now - run.feedback_sent < self.feedback_period and not force):
            return
        run.feedback_sent = now
        feedback = self.ReachTarget.Feedback()
        feedback.phase = phase_text(wire_phase(self.tracker.phase, self.tracker.blind))
        feedback.trims = self.tracker.trims + self.tracker.hold_trims
        error, std = self.tracker.last_error, self.tracker.last_error_std
        feedback.predicted_error = float(error) if error is not None else math.nan
        feedback.predicted_error_std = float(std) if std is not None else math.nan
        measured = self.tracker.last_measured_error
        feedback.measured_error = float(measured) if measured is not None else math.nan
        feedback.tip_status = int(tip_code(self.tracker.tip_status))
        feedback.measured_tip.orientation.w = 1.0
        if self.current.chain_indices:
            try:
                tips = self.predictor(msg)({})
                pose_from_matrix(tips[0], feedback.measured_tip)
            except Exception:     # a state the model cannot use: feedback without a tip
                pass
        run.handle.publish_feedback(feedback)

    # ------------------------------------------------------------------ output
    def command_for(self, plan, sequence: int, chambers: dict | None = None):
        cmd = self.ValveCommand()
        if plan.status == self.Status.INVALID:
            return cmd
        cmd.header.stamp = self.get_clock().now().to_msg()
        cmd.header.frame_id = self.scene.frame_id
        cmd.sequence = sequence
        cmd.source = self.source
        cmd.fiber_names = list(plan.fibers)
        cmd.fiber_jammed = [bool(v) for v in plan.fibers.values()]
        cmd.vacuum_pressure = float(plan.vacuum_pressure)
        if plan.fiber_vacuum:
            cmd.fiber_vacuum = [float(plan.fiber_vacuum.get(n, 0.0)) for n in cmd.fiber_names]
        values = chambers if chambers is not None else plan.chambers
        cmd.chamber_names = list(values)
        cmd.chamber_pressure = [float(v) for v in values.values()]
        return cmd

    def to_message(self, plan, command):
        from geometry_msgs.msg import Pose

        msg = self.Plan()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self.scene.frame_id
        msg.status = int(plan.status)
        msg.command = command
        msg.predicted_tip.orientation.w = 1.0
        for i, tip in enumerate(plan.chain_tips):
            pose = Pose()
            pose_from_matrix(tip, pose)
            msg.predicted_chain_tips.append(pose)
            if i == 0:
                pose_from_matrix(tip, msg.predicted_tip)
        msg.position_error = float(plan.position_error)
        msg.orientation_error = float(plan.orientation_error)
        msg.target_error = float(plan.value_error)
        msg.solve_time = float(plan.solve_time)
        msg.candidates = int(plan.candidates)
        msg.message = plan.message
        msg.targets_dropped = self.targets_dropped
        msg.segment_model = self.scene.segment_model
        msg.slip_usage = float(plan.slip_usage)
        return msg

    def execute(self, plan) -> None:
        # INVALID and UNREACHABLE targets send nothing (the closest plan is reported, not run), and
        # change nothing: a plan being held stays held. So does any target while two stacks share the
        # namespace (the held plan, if any, stays held: its driver serves only this planner).
        if self.rivals and plan.status not in (self.Status.INVALID, self.Status.UNREACHABLE) and not self.dry_run:
            plan = self._invalid(f"not executed: {self.rivals}")
        if plan.status in (self.Status.INVALID, self.Status.UNREACHABLE) or self.dry_run:
            self.plan_pub.publish(self.to_message(plan, self.command_for(plan, 0)))
            if plan.status == self.Status.INVALID:
                self.get_logger().warning(f"target refused: {plan.message}")
            elif plan.status == self.Status.UNREACHABLE:
                self.get_logger().warning(f"target unreachable, nothing sent: {plan.message}")
            return
        with self._lock:
            if self.goal is not None:
                self.end_goal(self.ReachTarget.Result.PREEMPTED, "preempted by a newer target")
            self.sequence += 1
            command = self.command_for(plan, self.sequence)
            self.command_pub.publish(command)          # first: the plan message costs more to build than the command
            self.last_plan_msg = self.to_message(plan, command)
            self.plan_pub.publish(self.last_plan_msg)
            self.current = plan
            self.last_command = command
            # Chain plans are followed until the model's measured pose matches; fiber and membrane
            # plans until the board acknowledges them. Then both are held (heartbeat, re-trims).
            self.tracker.start(self.sequence, plan.chambers, plan.chain_tips, time.monotonic(),
                               replans_left=self.max_replans if plan.pose_target is not None else 0,
                               target_points=self._target_points(plan))
            self._reset_tip_filters()
            self.plan_sequence, self.plan_outcome = self.sequence, StateOutcome.NONE
            self.report(None, Event.STARTED)

    # ------------------------------------------------------------------ holding, stop, release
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
        """The execution policy's clock: whatever it decides (a heartbeat, a vent resent, a blind or
        timed-out report) is carried out here, on the heartbeat thread (or by a test)."""
        with self._lock:
            update = self.tracker.tick(time.monotonic())
            if update.blind and self.goal is not None:
                feedback = self.ReachTarget.Feedback(phase=phase_text(wire_phase(self.tracker.phase, True)),
                                                     trims=self.tracker.trims + self.tracker.hold_trims,
                                                     predicted_error=math.nan, predicted_error_std=math.nan,
                                                     measured_error=math.nan)
                feedback.measured_tip.orientation.w = 1.0
                self.goal.handle.publish_feedback(feedback)
            self.carry_out(update)

    def send_vent(self) -> int:
        """Publish a vent command with a new sequence; it is what a heartbeat resends until the board
        reports it (ExecutionTracker.stop). Returns its sequence."""
        self.sequence += 1
        vent = self.ValveCommand(sequence=self.sequence, vent=True, source=self.source)
        vent.header.stamp = self.get_clock().now().to_msg()
        vent.header.frame_id = self.scene.frame_id
        self.command_pub.publish(vent)
        self.last_command = vent
        return self.sequence

    def on_diagnostics(self) -> None:
        """1 Hz: the execution's health (a blind hold, a limited or failed plan) for diagnostic tools."""
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        with self._lock:    # one consistent picture of the tracker
            level, why = self.tracker.health(time.monotonic())
            t = self.tracker
            values = (("phase", t.phase.value), ("sequence", t.sequence), ("trims", t.trims),
                      ("hold_trims", t.hold_trims), ("targets_dropped", self.targets_dropped),
                      ("heartbeat_period_s", f"{t.config.heartbeat_period:.3g}"),
                      ("driver_command_timeout_s", self.driver_timeout), ("tip_feedback", t.config.tip_feedback.value),
                      ("tip_status", t.tip_status.value), ("tip_age_s", self._tip_age_text()),
                      ("tips_ignored", self.tip_rejections.total))
        status = DiagnosticStatus(name=f"{self.get_fully_qualified_name()}: execution", hardware_id="planner",
                                  level=bytes([int(level)]), message=why)
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(array)

    @staticmethod
    def _target_points(plan):
        """(1, 3) m: a pose plan's target position, what the measured tip is judged against; None otherwise."""
        return None if plan.pose_target is None else np.array([plan.pose_target[0]], dtype=float)

    def _tip_age_text(self) -> str:
        ages = [f.age(time.time()) for f in self.tip_filters.values()]
        return f"{max(ages):.3g}" if ages and math.isfinite(max(ages)) else "none"

    def on_stop(self, request, response):
        with self._lock:
            update = self.tracker.stop(self.send_vent(), time.monotonic())
            self.carry_out(update)
        response.success, response.message = True, update.report
        return response

    def on_release(self, request, response):
        with self._lock:
            update = self.tracker.release()
            self.carry_out(update)
        response.success, response.message = True, update.report
        return response

    def on_shutdown(self) -> None:
        self.stop_heartbeat()        # first: nothing may be sent after the release
        with self._lock:
            if self.tracker.phase in ACTIVE:
                self.carry_out(self.tracker.release())

    # ------------------------------------------------------------------ closed loop
    def _on_state_from(self, msg) -> None:
        """A valve_state: a usable one counts its driver (ValveState.driver) as live."""
        if self.on_state(msg) and msg.driver:
            with self._lock:
                self.state_writers.heard(msg.driver, time.monotonic())
                self._check_rivals()

    def _check_rivals(self) -> None:
        drivers = self.state_writers.alive(time.monotonic())
        rivals = (f"{drivers} valve drivers publish valve_state in {self.get_namespace()}: two stacks share this "
                  f"namespace; new targets are not executed until one stops") if drivers > 1 else None
        if rivals != self.rivals:
            self.rivals = rivals
            if rivals:
                self.get_logger().error(rivals)
                self.report(f"conflict: {rivals}", Event.CONFLICT)

    def on_state(self, msg) -> bool:
        """The closed loop on one valve_state; True when the state was usable (known channels)."""
        with self._lock:
            self._learn_driver_timeout(float(msg.command_timeout))
            if self.tracker.phase not in ACTIVE:
                self.tracker.vent_seen(int(msg.last_sequence), bool(msg.vented))   # a stop's vent acknowledged
                return self._usable(msg)
            try:
                from jam_model.measurement import measured_inputs

                from .fault_wire import faults_from_state

                fibers = measured_inputs(self.scene, list(msg.fiber_names), list(msg.fiber_pressure),
                                         self.scene.jam_threshold)
                off_plan = [name for name, jammed in self.current.fibers.items()
                            if name in fibers and fibers[name][0] != bool(jammed)]
                from jam_model.frames import stamp_to_seconds

                tip, tip_status = self.tip_observation(stamp_to_seconds(msg.header.stamp))
                update = self.tracker.update(
                    now=time.monotonic(), last_sequence=msg.last_sequence, vented=msg.vented,
                    faults=faults_from_state(list(msg.faults), list(msg.fault_codes)),
                    measured=dict(zip(msg.chamber_names, msg.chamber_pressure)),
                    predict=self.predictor(msg, fibers), fibers_off_plan=off_plan, tip=tip, tip_status=tip_status,
                    foreign_owner=msg.owner if msg.owner not in ("", self.source) else None)
                if tip is not None and update.measured_error is not None and \
                        (update.new_setpoints is not None or update.replan or update.outcome is not None):
                    # A judged, settled state: what the mismatch estimate of a re-plan is fitted to.
                    self.tip_samples = (self.tip_samples + [(fibers, self.tracker.filtered_pressures(), tip.points,
                                                             list(self.current.chain_indices))])[-_TIP_SAMPLES:]
            except Exception as exc:  # a malformed state must not stop the planner
                self.get_logger().warning(f"closed loop: ignoring a valve_state: {type(exc).__name__}: {exc}",
                                          throttle_duration_sec=2.0)
                return False
            self.publish_feedback(msg, force=update.outcome is not None)   # the judgement that ends a goal too
            self.carry_out(update)
            return True

    def _usable(self, msg) -> bool:
        from jam_model.measurement import chamber_inputs, measured_inputs

        try:
            measured_inputs(self.scene, list(msg.fiber_names), list(msg.fiber_pressure), self.scene.jam_threshold)
            chamber_inputs(self.scene, list(msg.chamber_names), list(msg.chamber_pressure))
        except Exception:       # a state no reader may use (a malformed message): not a driver's
            return False
        return True

    def carry_out(self, update, end_goal: bool = True) -> None:
        """Publish what the execution policy decided: a trimmed command, a heartbeat, a report. Called with
        the lock held: a heartbeat of the old command must not follow a trim that replaced it."""
        if update.new_setpoints is not None and self.current is not None:
            self.sequence += 1
            self.last_command = self.command_for(self.current, self.sequence, update.new_setpoints)
            self.command_pub.publish(self.last_command)
            self.tracker.retarget(self.sequence, time.monotonic())
            self._reset_tip_filters()
        elif update.heartbeat and self.last_command is not None:
            # The same command (sequence and content), stamped when it is sent again.
            self.last_command.header.stamp = self.get_clock().now().to_msg()
            self.command_pub.publish(self.last_command)
        if update.report:
            # One call site per severity: rclpy refuses a call site whose severity changes between calls.
            if update.phase == Phase.FAILED:
                self.get_logger().warning(update.report)
            else:
                self.get_logger().info(update.report)
            if update.outcome is not None:
                self.plan_outcome = StateOutcome(self.goal_outcome(update.outcome))
            self.report(update.report, update.event, update.faults)
        if update.replan:
            self.replan()
        if end_goal and update.outcome is not None and self.goal is not None:
            self.end_goal(self.goal_outcome(update.outcome), update.report)

    def report(self, text: str | None, event: Event | None, faults=()) -> None:
        """Publish what the execution does: ``text`` on execution_status (when given), and the typed
        execution_state beside it."""
        from .fault_wire import wire_codes

        if text:
            self.status_pub.publish(self.String(data=text))
        if event is None:        # every report of the policy names its event (tests/unit/test_typed_decisions.py)
            self.get_logger().error(f"a report without an event, not on execution_state: {text}")
            return
        t = self.tracker
        msg = self.ExecutionState(phase=int(wire_phase(t.phase, t.blind)), event=int(event),
                                  outcome=int(self.plan_outcome), plan_sequence=self.plan_sequence,
                                  command_sequence=t.sequence, trims=t.trims + t.hold_trims,
                                  fault_codes=wire_codes(faults), message=text or "")
        msg.predicted_error = math.nan if t.last_error is None else float(t.last_error)
        msg.measured_error = math.nan if t.last_measured_error is None else float(t.last_measured_error)
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self.scene.frame_id
        self.state_pub.publish(msg)

    def predictor(self, msg, fibers=None):
        """predict(chamber pressures) -> the planned chains' tips (scene base frame) for the measured fiber
        state of ``msg`` (``fibers``: measured_inputs of it, if already made), as the model node computes them."""
        from jam_model.measurement import chamber_inputs, measured_inputs

        if fibers is None:
            fibers = measured_inputs(self.scene, list(msg.fiber_names), list(msg.fiber_pressure),
                                     self.scene.jam_threshold)
        names = list(msg.chamber_names)
        measured = list(msg.chamber_pressure)

        def predict(pressures):
            values = [float(pressures.get(n, p)) for n, p in zip(names, measured)]
            return self.predict_tips(fibers, chamber_inputs(self.scene, names, values))
        return predict

    def predict_tips(self, fibers, chambers) -> np.ndarray:
        """The planned chains' tips with the scene's segment model, as the model node computes them."""

        return self.chain_tips(self.model_scene, fibers, chambers, self.current.chain_indices)

    def chain_tips(self, scene, fibers, chambers, chain_indices) -> np.ndarray:
        """(k, 4, 4): the tips of the given chains with ``scene``'s constants and segment model."""
        from jam_model.chain_model import chain_model, chain_vacuums
        from jam_model.measurement import chain_inputs

        tips = []
        for index in chain_indices:
            chain = scene.chains[index]
            segments = scene.chain_segments(chain)
            patterns, pressures = chain_inputs(segments, fibers, chambers)
            vacuums = chain_vacuums(segments, fibers) if self._equilibrium() else None
            if vacuums is None:
                from jam_model.kinematics import forward_kinematics

                tips.append(forward_kinematics(segments, patterns, pressures, scene.ogden, base=chain.base).tip)
            else:
                tips.append(chain_model(scene, segments, patterns, pressures, vacuums, base=chain.base).pose.tips[-1])
        return np.array(tips)

    # ------------------------------------------------------------------ re-planning on measured tips
    def corrected_scene(self, unit: float, radius_scale: float):
        """The scene with Ogden unit ``unit`` (Pa) and every fiber radius times ``radius_scale``."""
        segments = tuple(replace(s, fiber_radius=s.fiber_radius * radius_scale) for s in self.scene.segments)
        return replace(self.scene, ogden=replace(self.scene.ogden, unit=unit), segments=segments)

    def replan(self) -> None:
        """The trims cannot remove the measured error: fit the model's Ogden unit and fiber radii to the
        measured tips so far, plan the same pose target with the corrected model, and follow that plan
        (the goal goes on)."""
        from .solver import ChainSolver
        from .tip_feedback import fit_mismatch

        plan, tracker = self.current, self.tracker
        if plan is None or plan.pose_target is None or not self.tip_samples:
            tracker.replans_left = 0          # the next judgement reports the target approximate
            return
        samples = list(self.tip_samples)

        def residuals(unit: float, radius_scale: float) -> np.ndarray:
            scene = self.corrected_scene(unit, radius_scale)
            out = []
            for fibers, pressures, measured, chains in samples:
                chambers = {name: max(p, 0.0) for name, p in pressures.items()}   # as chamber_inputs reads them
                out.append((self.chain_tips(scene, fibers, chambers, chains)[:, :3, 3] - measured).ravel())
            return np.concatenate(out)

        try:
            start = (self.unit_fit.unit, self.unit_fit.radius_scale) if self.unit_fit else (self.scene.ogden.unit, 1.0)
            fit = fit_mismatch(residuals, self.scene.ogden.unit, start, len(samples))
            model_scene = self.corrected_scene(fit.unit, fit.radius_scale)
            planning_max = self.scene.pressure_max - self.trim_headroom
            solvers = [ChainSolver(model_scene.chain_segments(c), model_scene.ogden, planning_max, base=c.base,
                                   position_tolerance=self.position_tolerance,
                                   orientation_tolerance=self.orientation_tolerance,
                                   nominal_pressure=min(model_scene.nominal_pressure, planning_max))
                       for c in model_scene.chains]
        except Exception as exc:       # a fit or solver that fails: report the target approximate instead
            self.get_logger().warning(f"re-plan failed: {type(exc).__name__}: {exc}")
            tracker.replans_left = 0
            return
        self.model_scene, self.corrected_solvers, self.unit_fit = model_scene, solvers, fit
        position, orientation, weight = plan.pose_target
        new = self.safely(lambda: self._solve_pose(position, orientation, weight))
        if new.status in (self.Status.INVALID, self.Status.UNREACHABLE):
            self.report(f"re-plan refused ({new.message}); {fit.text()}", Event.REPLAN_REFUSED)
            tracker.replans_left = 0
            return
        done, left = tracker.replans + 1, tracker.replans_left - 1
        self.sequence += 1
        command = self.command_for(new, self.sequence)
        self.command_pub.publish(command)
        self.last_plan_msg = self.to_message(new, command)
        self.plan_pub.publish(self.last_plan_msg)
        if self.goal is not None:
            self.goal.plan_msg = self.last_plan_msg
        self.current, self.last_command = new, command
        tracker.start(self.sequence, new.chambers, new.chain_tips, time.monotonic(), replans_done=done,
                      replans_left=left, target_points=self._target_points(new))
        self._reset_tip_filters()
        self.plan_sequence, self.plan_outcome = self.sequence, StateOutcome.NONE
        report = f"re-planned ({done} of {done + left}): {fit.text()}; {new.message or new.status.name}"
        self.get_logger().info(report)
        self.report(report, Event.REPLANNED)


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
