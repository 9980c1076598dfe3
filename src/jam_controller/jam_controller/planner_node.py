"""planner: a target direction or pose in, a valve pattern plus pressure out.

Subscribes ``target_direction`` (geometry_msgs/Vector3Stamped) and ``target_pose``
(geometry_msgs/PoseStamped), serves ``solve`` (jam_interfaces/Solve, plan only), publishes
``plan`` (jam_interfaces/Plan) and, unless ``dry_run``, ``valve_command`` with an increasing
sequence. While a plan executes it watches ``valve_state`` and trims the chamber pressures
until the model's pose from the *measured* pressures is within tolerance of the plan, or
reports on ``execution_status`` (std_msgs/String) why it cannot.
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np
from rclpy.node import Node

from jam_model.node_tools import declare, declare_scene, pose_from_matrix, run_node

from .execution import ExecutionTracker, Phase


class PlannerNode(Node):
    def __init__(self, argv):
        super().__init__("planner", namespace="/jam")
        from geometry_msgs.msg import PoseStamped, Vector3Stamped
        from jam_interfaces.msg import Plan, ValveCommand, ValveState
        from jam_interfaces.srv import Solve
        from std_msgs.msg import String

        self.scene = scene = declare_scene(self, argv)
        self.dry_run = declare(self, "dry_run", False, "plan only: publish plan, never valve_command",
                               read_only=False)
        self.position_tolerance = declare(self, "position_tolerance", 1e-3,
                                          "m; a plan within this of the target is OK", low=1e-9, high=1.0)
        self.orientation_tolerance = declare(self, "orientation_tolerance", 0.02,
                                             "rad; a plan within this of the target direction/orientation is OK",
                                             low=1e-9, high=math.pi)
        self.max_solve_time = declare(self, "max_solve_time", 0.05,
                                      "s; time budget of one pose solve", low=1e-4, high=10.0)
        self.closed_loop = declare(self, "closed_loop", True,
                                   "trim chamber pressures until the model's measured pose matches the plan")
        self.execution_timeout = declare(self, "execution_timeout", 5.0,
                                         "s; give up reaching a plan (reported) after this", low=0.1, high=600.0)
        self.settle_time = declare(self, "settle_time", 0.5,
                                   "s; wait this long after a command before judging or trimming",
                                   low=0.0, high=60.0)
        self.chain_index = 0
        if not scene.has("actuator"):
            from jam_model.node_tools import ConfigurationError

            raise ConfigurationError(f"scene '{scene.name}' has no actuator: the planner has nothing to plan "
                                     f"(components {sorted(scene.components)})")
        from .solver import ChainSolver

        self.chain = scene.chains[self.chain_index]
        self.segments = scene.chain_segments(self.chain)
        self.base = self.chain.base
        self.solver = ChainSolver(self.segments, scene.ogden, scene.pressure_max,
                                  position_tolerance=self.position_tolerance,
                                  orientation_tolerance=self.orientation_tolerance,
                                  nominal_pressure=scene.nominal_pressure)
        self.sequence = 0
        self.tracker = ExecutionTracker(pressure_max=scene.pressure_max,
                                        position_tolerance=self.position_tolerance,
                                        timeout=self.execution_timeout, settle_time=self.settle_time)
        self.Plan, self.ValveCommand, self.String = Plan, ValveCommand, String
        self.plan_pub = self.create_publisher(Plan, "plan", 10)
        self.command_pub = self.create_publisher(ValveCommand, "valve_command", 10)
        self.status_pub = self.create_publisher(String, "execution_status", 10)
        self.create_subscription(Vector3Stamped, "target_direction", self.on_direction, 10)
        self.create_subscription(PoseStamped, "target_pose", self.on_pose, 10)
        self.create_subscription(ValveState, "valve_state", self.on_state, 10)
        self.create_service(Solve, "solve", self.on_solve)
        self.get_logger().info(
            f"planning for chain '{self.chain.name}' ({len(self.segments)} segment(s), "
            f"{sum(len(s.fiber_angles) for s in self.segments)} fibers), pressure in [0, "
            f"{scene.pressure_max:.0f}] Pa, dry_run={self.dry_run}")

    # ------------------------------------------------------------------ targets
    def _frame_ok(self, frame_id: str) -> str | None:
        if frame_id and frame_id != self.scene.frame_id:
            return f"target frame '{frame_id}' is not the base frame '{self.scene.frame_id}' (no tf here)"
        return None

    def _to_chain(self, vector: np.ndarray, is_point: bool) -> np.ndarray:
        """Scene base frame -> chain base frame."""
        R, p = self.base[:3, :3], self.base[:3, 3]
        return R.T @ (vector - p) if is_point else R.T @ vector

    def plan_direction(self, frame_id: str, vector) -> "object":
        from .solver import PlanResult, Status

        reason = self._frame_ok(frame_id)
        if reason:
            return self.solver.invalid(reason)
        direction = np.array([vector.x, vector.y, vector.z], dtype=float)
        return self.solver.solve_direction(self._to_chain(direction, False))

    def plan_pose(self, frame_id: str, pose, orientation_weight: float = 0.0):
        reason = self._frame_ok(frame_id)
        if reason:
            return self.solver.invalid(reason)
        position = self._to_chain(np.array([pose.position.x, pose.position.y, pose.position.z]), True)
        q = np.array([pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w])
        orientation = None
        if orientation_weight > 0.0:
            from scipy.spatial.transform import Rotation

            norm = float(np.linalg.norm(q)) if np.isfinite(q).all() else float("nan")
            if not math.isfinite(norm) or norm < 1e-9:
                return self.solver.invalid(f"target orientation quaternion {q.tolist()} cannot be normalized")
            R_chain = self.base[:3, :3].T @ Rotation.from_quat(q / norm).as_matrix()
            orientation = Rotation.from_matrix(R_chain).as_quat()
        return self.solver.solve_pose(position, orientation, orientation_weight=orientation_weight,
                                      max_time=self.max_solve_time)

    def on_direction(self, msg) -> None:
        self.execute(self.safely(lambda: self.plan_direction(msg.header.frame_id, msg.vector)))

    def on_pose(self, msg) -> None:
        self.execute(self.safely(lambda: self.plan_pose(msg.header.frame_id, msg.pose)))

    def on_solve(self, request, response):
        from jam_interfaces.srv import Solve

        def plan():
            if request.target_type == Solve.Request.TARGET_DIRECTION:
                return self.plan_direction(request.frame_id, request.direction)
            if request.target_type == Solve.Request.TARGET_POSE:
                if not math.isfinite(request.orientation_weight) or request.orientation_weight < 0:
                    return self.solver.invalid(f"orientation_weight must be >= 0 m/rad, got "
                                               f"{request.orientation_weight}")
                return self.plan_pose(request.frame_id, request.pose, request.orientation_weight)
            return self.solver.invalid(f"target_type {request.target_type} is not supported by scene "
                                       f"'{self.scene.name}' (direction = 0, pose = 1)")

        response.plan = self.to_message(self.safely(plan))
        return response

    def safely(self, plan):
        try:
            return plan()
        except Exception as exc:  # never die on a target
            self.get_logger().error(f"planning failed: {type(exc).__name__}: {exc}")
            return self.solver.invalid(f"internal error: {type(exc).__name__}: {exc}")

    # ------------------------------------------------------------------ output
    def to_message(self, result, command=None):
        from .solver import Status

        msg = self.Plan()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self.scene.frame_id
        msg.status = int(result.status)
        if result.status != Status.INVALID:
            msg.command = command if command is not None else self.command_for(result, sequence=0)
            tip = self.base @ result.tip
            pose_from_matrix(tip, msg.predicted_tip)
            from geometry_msgs.msg import Pose

            chain_tip = Pose()
            pose_from_matrix(tip, chain_tip)
            msg.predicted_chain_tips = [chain_tip]
        else:
            msg.predicted_tip.orientation.w = 1.0
        msg.position_error = float(result.position_error)
        msg.orientation_error = float(result.orientation_error)
        msg.solve_time = float(result.solve_time)
        msg.candidates = int(result.candidates)
        msg.message = result.message
        return msg

    def command_for(self, result, sequence: int, pressures: dict | None = None):
        cmd = self.ValveCommand()
        cmd.header.stamp = self.get_clock().now().to_msg()
        cmd.sequence = sequence
        for seg, pattern in zip(self.segments, result.patterns):
            cmd.fiber_names.extend(f"{seg.name}/f{j}" for j in range(len(seg.fiber_angles)))
            cmd.fiber_jammed.extend(bool(b) for b in pattern)
        cmd.vacuum_pressure = float(self.scene.vacuum_pressure)
        cmd.chamber_names = [seg.name for seg in self.segments]
        values = pressures or {seg.name: float(p) for seg, p in zip(self.segments, result.pressures)}
        cmd.chamber_pressure = [float(values[seg.name]) for seg in self.segments]
        return cmd

    def execute(self, result) -> None:
        from .solver import Status

        if result.status == Status.INVALID or self.dry_run:
            self.plan_pub.publish(self.to_message(result))
            if result.status == Status.INVALID:
                self.get_logger().warn(f"target refused: {result.message}")
            return
        self.sequence += 1
        command = self.command_for(result, self.sequence)
        self.plan_pub.publish(self.to_message(result, command))
        self.command_pub.publish(command)
        self.current = result
        pressures = dict(zip(command.chamber_names, command.chamber_pressure))
        self.tracker.start(self.sequence, pressures, self.base @ result.tip, time.monotonic())

    # ------------------------------------------------------------------ closed loop
    def on_state(self, msg) -> None:
        if self.tracker.phase != Phase.SETTLING:
            return
        try:
            update = self.tracker.update(
                now=time.monotonic(), last_sequence=msg.last_sequence, vented=msg.vented,
                faults=list(msg.faults), measured=dict(zip(msg.chamber_names, msg.chamber_pressure)),
                predicted_tip=lambda: self.predict_measured(msg))
        except Exception as exc:  # a malformed state must not stop the planner
            self.get_logger().warn(f"closed loop: ignoring a valve_state: {type(exc).__name__}: {exc}",
                                   throttle_duration_sec=2.0)
            return
        if update.new_setpoints is not None and self.closed_loop:
            self.sequence += 1
            command = self.command_for(self.current, self.sequence, update.new_setpoints)
            self.command_pub.publish(command)
            self.tracker.retarget(self.sequence, time.monotonic())
        elif update.new_setpoints is not None:
            self.tracker.phase = Phase.REACHED
            update.phase, update.message = Phase.REACHED, "open loop: " + update.message
        if update.phase in (Phase.REACHED, Phase.FAILED) or update.new_setpoints is not None:
            text = f"{update.phase.value}: {update.message}"
            (self.get_logger().warn if update.phase == Phase.FAILED else self.get_logger().info)(text)
            self.status_pub.publish(self.String(data=text))

    def predict_measured(self, msg) -> np.ndarray:
        """The model's tip (scene base frame) from the measured state, as the model node computes it."""
        from jam_model.kinematics import forward_kinematics
        from jam_model.measurement import chamber_inputs, measured_inputs

        fibers = measured_inputs(self.scene, list(msg.fiber_names), list(msg.fiber_pressure),
                                 self.scene.jam_threshold)
        chambers = chamber_inputs(self.scene, list(msg.chamber_names), list(msg.chamber_pressure))
        patterns = [np.array([fibers[f"{s.name}/f{j}"][0] for j in range(len(s.fiber_angles))])
                    for s in self.segments]
        pressures = np.array([chambers[s.name] for s in self.segments])
        fk = forward_kinematics(self.segments, patterns, pressures, self.scene.ogden, base=self.base)
        return fk.tip


def main(args=None) -> int:
    return run_node(PlannerNode, args, name="planner")


if __name__ == "__main__":
    sys.exit(main())
