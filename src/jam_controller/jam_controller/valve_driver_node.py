"""valve_driver: the valve/pressure board on ROS 2 topics.

Subscribes ``valve_command`` (jam_interfaces/ValveCommand), validates each command whole,
applies it to a :class:`~jam_controller.valve_board.ValveBoard`, and publishes
``valve_state`` (jam_interfaces/ValveState) at ``publish_rate`` from start-up on.
A watchdog vents every channel when no valid command (or heartbeat) arrived for
``command_timeout`` (policy in :mod:`jam_controller.command_gate`); ``vent`` (std_srvs/Trigger)
and a vent command vent at once; stopping the node vents and closes the board.
``/diagnostics`` (diagnostic_msgs/DiagnosticArray) at 1 Hz.
"""

from __future__ import annotations

import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from jam_interfaces.msg import ValveCommand, ValveState
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy

from jam_model.node_tools import ConfigurationError, declare, declare_scene, run_node

from .command_gate import Action, CommandGate, VentReason
from .commands import CommandRejected, validate_command


class ValveDriver(Node):
    def __init__(self, argv, context=None):
        super().__init__("valve_driver", namespace="/jam", context=context)
        from std_srvs.srv import Trigger

        from jam_model.node_tools import LiveParameters

        self.scene = declare_scene(self, argv)
        live = LiveParameters(self)
        rate = declare(self, "publish_rate", 100.0, "Hz; rate of valve_state and of the board's clock (read-only)",
                       low=1.0, high=1000.0)
        self.command_timeout = live.declare(
            "command_timeout", 1.0,
            "s; with no valid command (or heartbeat) for this long every channel is vented (fail-safe)",
            self._set_command_timeout, low=0.01, high=3600.0)
        self.settle_timeout = live.declare(
            "settle_timeout", 2.0, "s; a chamber off its setpoint for longer is reported (WARN)",
            lambda v: setattr(self, "settle_timeout", v), low=0.01, high=3600.0)
        self.settle_tolerance = live.declare(
            "settle_tolerance", 500.0, "Pa; chamber pressure error counted as off setpoint",
            lambda v: setattr(self, "settle_tolerance", v), low=1.0, high=1e5)
        board_kind = declare(self, "board", "sim", "board implementation: 'sim' (simulated pneumatics)")
        if board_kind != "sim":
            raise ConfigurationError(f"parameter 'board' = {board_kind!r}: only 'sim' is implemented")
        from .sim_board import SimulatedBoard, declare_sim_parameters

        self.board = SimulatedBoard(self.scene, **declare_sim_parameters(self, live))
        self.board.vent()   # the rest state until the first command
        self.period = 1.0 / rate
        self.gate = CommandGate(command_timeout=self.command_timeout, last_valid=time.monotonic())
        self.last_step = self.gate.last_valid
        self.rejection: str | None = None
        self.rejected_count = 0
        self.rejected_since_diag = 0
        self.off_setpoint_since: dict[str, float] = {}
        self.last_faults: list[str] = []

        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
        self.state_pub = self.create_publisher(ValveState, "valve_state", qos)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(ValveCommand, "valve_command", self.on_command, qos)
        self.create_service(Trigger, "vent", self.on_vent_service)
        self.create_timer(self.period, self.on_tick)
        self.create_timer(1.0, self.on_diagnostics)
        self.get_logger().info(
            f"valve board '{board_kind}' ready: {len(self.board.fiber_names)} fibers, "
            f"{len(self.board.chamber_names)} chambers, safe maximum {self.scene.pressure_max:.0f} Pa, "
            f"publishing at {rate:g} Hz, watchdog {self.command_timeout:g} s")

    def _set_command_timeout(self, value: float) -> None:
        self.command_timeout = value
        if hasattr(self, "gate"):
            self.gate.command_timeout = value

    # ------------------------------------------------------------------ command
    def on_command(self, msg: ValveCommand) -> None:
        now = time.monotonic()
        if msg.vent:
            self.vent(VentReason.COMMAND, f"vent command {msg.sequence}", now, sequence=msg.sequence)
            return
        try:
            command = validate_command(
                sequence=msg.sequence, fiber_names=list(msg.fiber_names),
                fiber_jammed=list(msg.fiber_jammed), vacuum_pressure=msg.vacuum_pressure,
                chamber_names=list(msg.chamber_names), chamber_pressure=list(msg.chamber_pressure),
                known_fibers=self.board.fiber_names, known_chambers=self.board.chamber_names,
                vacuum_limit=self.scene.fiber.E, pressure_max=self.scene.pressure_max)
        except CommandRejected as exc:
            self.reject(msg.sequence, str(exc))
            return
        except Exception as exc:  # something unforeseen in a message: never die on it
            self.reject(msg.sequence, f"{type(exc).__name__}: {exc}")
            return
        was_vented = self.gate.vented
        action = self.gate.on_command(command, now)
        if action == Action.IGNORED_VENTED:
            self.get_logger().warning(f"heartbeat of command {command.sequence} while vented: staying vented "
                                   f"(send a new command to leave it)", throttle_duration_sec=5.0)
            return
        if action == Action.HEARTBEAT:
            return
        try:
            self.board.apply(command.fibers, command.vacuum_pressure, command.chambers)
        except Exception as exc:  # the board refused it: nothing applied, the gate as before
            self.reject(msg.sequence, f"{type(exc).__name__}: {exc}")
            return
        self.gate.applied(command, now)
        self.rejection = None
        if was_vented:
            self.get_logger().info(f"command {command.sequence} accepted: leaving the vented state")

    def on_vent_service(self, request, response):
        self.vent(VentReason.SERVICE, "vent service", time.monotonic())
        response.success = True
        response.message = "every channel vented; a new command leaves the vented state"
        return response

    def vent(self, reason: VentReason, what: str, now: float, sequence: int | None = None) -> None:
        self.gate.on_vent(reason, now, sequence)
        self.board.vent()
        self.get_logger().warning(f"{what}: every channel vented")
        self.publish_state(now)          # the vent shows at once, not one period later

    def reject(self, sequence: int, reason: str) -> None:
        self.rejection = f"command {sequence} rejected: {reason}"
        self.rejected_count += 1
        self.rejected_since_diag += 1
        self.get_logger().error(self.rejection)

    # ------------------------------------------------------------------ clock
    def on_tick(self) -> None:
        now = time.monotonic()
        # Advance the board by the wall time that passed (bounded, so a stalled process does
        # not ask the integrator for a huge step at once).
        dt = min(max(now - self.last_step, 0.0), 10 * self.period)
        self.last_step = now
        if self.gate.on_tick(now) == Action.VENT:
            self.board.vent()
            self.get_logger().warning(
                f"no valid command for {self.gate.silence(now):.2f} s (> command_timeout "
                f"{self.command_timeout:g} s): every channel vented")
        if dt > 0.0:
            self.board.advance(dt)
        self.publish_state(now)

    def on_shutdown(self) -> None:
        """Stopping (SIGINT, SIGTERM): vent, tell the subscribers, release the board."""
        now = time.monotonic()
        try:
            self.gate.on_vent(VentReason.SHUTDOWN, now)
            self.board.vent()
            self.board.advance(self.period)
            self.publish_state(now)
            self.get_logger().info("shutting down: every channel vented")
        finally:
            self.board.close()

    def publish_state(self, now: float) -> None:
        reading = self.board.read()
        msg = ValveState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self.scene.frame_id
        msg.last_sequence = self.gate.last_sequence
        msg.fiber_names = list(self.board.fiber_names)
        msg.fiber_valve_open = list(reading.fiber_open)
        msg.fiber_pressure = [float(p) for p in reading.fiber_pressure]
        msg.chamber_names = list(self.board.chamber_names)
        msg.chamber_setpoint = [float(p) for p in reading.chamber_setpoint]
        msg.chamber_pressure = [float(p) for p in reading.chamber_pressure]
        msg.supply_vacuum_pressure = float(reading.supply_vacuum)
        msg.vented = self.gate.vented
        msg.command_timeout = float(self.command_timeout)
        faults = list(reading.faults)
        for name, setpoint, measured in zip(self.board.chamber_names, reading.chamber_setpoint,
                                            reading.chamber_pressure):
            if abs(measured - setpoint) > self.settle_tolerance:
                since = self.off_setpoint_since.setdefault(name, now)
                if now - since > self.settle_timeout:
                    faults.append(f"slow: chamber {name} at {measured:.0f} Pa, setpoint {setpoint:.0f} Pa "
                                  f"for {now - since:.1f} s")
            else:
                self.off_setpoint_since.pop(name, None)
        if self.gate.vent_reason == VentReason.WATCHDOG:
            faults.append(f"vented: no valid command for more than {self.command_timeout:g} s")
        elif self.gate.vented and self.gate.vent_reason != VentReason.STARTUP:
            faults.append(f"vented: by {self.gate.vent_reason.value} (until a new command)")
        if self.rejection:
            faults.append(self.rejection)
        msg.faults = faults
        self.last_faults = faults
        self.state_pub.publish(msg)

    # ------------------------------------------------------------------ diagnostics
    def on_diagnostics(self) -> None:
        faults = self.last_faults
        status = DiagnosticStatus()
        status.name = f"{self.get_fully_qualified_name()}: valve board"
        status.hardware_id = "simulated valve board"
        # A vent the user asked for is not an error; the watchdog's is.
        error = self.gate.vent_reason == VentReason.WATCHDOG or self.rejected_since_diag > 0 or any("stuck" in f for f in faults)
        warn = any(f.startswith(("slow", "leak")) for f in faults)
        if error:
            status.level = DiagnosticStatus.ERROR
        elif warn:
            status.level = DiagnosticStatus.WARN
        else:
            status.level = DiagnosticStatus.OK
        idle = self.gate.vent_reason == VentReason.STARTUP
        status.message = "; ".join(faults) if faults else ("OK (idle: vented until the first command)" if idle else "OK")
        status.values = [
            KeyValue(key="last_sequence", value=str(self.gate.last_sequence)),
            KeyValue(key="vented", value=str(self.gate.vented)),
            KeyValue(key="heartbeats", value=str(self.gate.heartbeats)),
            KeyValue(key="rejected_commands", value=str(self.rejected_count)),
            KeyValue(key="command_timeout_s", value=f"{self.command_timeout:g}"),
        ]
        self.rejected_since_diag = 0
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [status]
        self.diag_pub.publish(array)


def main(args=None) -> int:
    return run_node(ValveDriver, args, name="valve_driver")


if __name__ == "__main__":
    sys.exit(main())
