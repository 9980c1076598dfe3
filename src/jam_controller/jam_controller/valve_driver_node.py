"""valve_driver: the valve/pressure board on ROS 2 topics.

Subscribes ``valve_command`` (jam_interfaces/ValveCommand), validates each command whole,
applies it to a :class:`~jam_controller.valve_board.ValveBoard`, and publishes
``valve_state`` (jam_interfaces/ValveState) at ``publish_rate`` from start-up on.
A watchdog vents every channel when no valid command arrived for ``command_timeout``.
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

from .commands import CommandRejected, validate_command


class ValveDriver(Node):
    def __init__(self, argv):
        super().__init__("valve_driver", namespace="/jam")
        self.scene = declare_scene(self, argv)
        rate = declare(self, "publish_rate", 100.0, "Hz; rate of valve_state and of the board's clock",
                       low=1.0, high=1000.0)
        self.command_timeout = declare(
            self, "command_timeout", 1.0,
            "s; with no valid command for this long every channel is vented (fail-safe)",
            low=0.01, high=3600.0)
        self.settle_timeout = declare(
            self, "settle_timeout", 2.0, "s; a chamber off its setpoint for longer is reported (WARN)",
            low=0.01, high=3600.0)
        self.settle_tolerance = declare(
            self, "settle_tolerance", 500.0, "Pa; chamber pressure error counted as off setpoint",
            low=1.0, high=1e5)
        board_kind = declare(self, "board", "sim", "board implementation: 'sim' (simulated pneumatics)")
        if board_kind != "sim":
            raise ConfigurationError(f"parameter 'board' = {board_kind!r}: only 'sim' is implemented")
        from .sim_board import SimulatedBoard, declare_sim_parameters

        self.board = SimulatedBoard(self.scene, **declare_sim_parameters(self))
        self.period = 1.0 / rate
        self.last_sequence = 0
        self.vented = False
        self.last_valid = time.monotonic()
        self.last_step = self.last_valid
        self.rejection: str | None = None
        self.rejected_count = 0
        self.rejected_since_diag = 0
        self.off_setpoint_since: dict[str, float] = {}

        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
        self.state_pub = self.create_publisher(ValveState, "valve_state", qos)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(ValveCommand, "valve_command", self.on_command, qos)
        self.create_timer(self.period, self.on_tick)
        self.create_timer(1.0, self.on_diagnostics)
        self.get_logger().info(
            f"valve board '{board_kind}' ready: {len(self.board.fiber_names)} fibers, "
            f"{len(self.board.chamber_names)} chambers, safe maximum {self.scene.pressure_max:.0f} Pa, "
            f"publishing at {rate:g} Hz, watchdog {self.command_timeout:g} s")

    # ------------------------------------------------------------------ command
    def on_command(self, msg: ValveCommand) -> None:
        try:
            command = validate_command(
                sequence=msg.sequence, fiber_names=list(msg.fiber_names),
                fiber_jammed=list(msg.fiber_jammed), vacuum_pressure=msg.vacuum_pressure,
                chamber_names=list(msg.chamber_names), chamber_pressure=list(msg.chamber_pressure),
                known_fibers=self.board.fiber_names, known_chambers=self.board.chamber_names,
                vacuum_limit=self.scene.fiber.E, pressure_max=self.scene.pressure_max)
            self.board.apply(command.fibers, command.vacuum_pressure, command.chambers)
        except CommandRejected as exc:
            self.reject(msg.sequence, str(exc))
            return
        except Exception as exc:  # the board refused it, or something unforeseen: never die on a message
            self.reject(msg.sequence, f"{type(exc).__name__}: {exc}")
            return
        self.last_sequence = command.sequence
        self.last_valid = time.monotonic()
        self.rejection = None
        if self.vented:
            self.vented = False
            self.get_logger().info(f"command {command.sequence} accepted: leaving the vented state")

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
        if not self.vented and now - self.last_valid > self.command_timeout:
            self.board.vent()
            self.vented = True
            self.get_logger().warn(
                f"no valid command for {now - self.last_valid:.2f} s (> command_timeout "
                f"{self.command_timeout:g} s): every channel vented")
        if dt > 0.0:
            self.board.advance(dt)
        self.publish_state(now)

    def publish_state(self, now: float) -> None:
        reading = self.board.read()
        msg = ValveState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self.scene.frame_id
        msg.last_sequence = self.last_sequence
        msg.fiber_names = list(self.board.fiber_names)
        msg.fiber_valve_open = list(reading.fiber_open)
        msg.fiber_pressure = [float(p) for p in reading.fiber_pressure]
        msg.chamber_names = list(self.board.chamber_names)
        msg.chamber_setpoint = [float(p) for p in reading.chamber_setpoint]
        msg.chamber_pressure = [float(p) for p in reading.chamber_pressure]
        msg.supply_vacuum_pressure = float(reading.supply_vacuum)
        msg.vented = self.vented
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
        if self.vented:
            faults.append(f"vented: no valid command for more than {self.command_timeout:g} s")
        if self.rejection:
            faults.append(self.rejection)
        msg.faults = faults
        self.last_faults = faults
        self.state_pub.publish(msg)

    # ------------------------------------------------------------------ diagnostics
    def on_diagnostics(self) -> None:
        faults = getattr(self, "last_faults", [])
        status = DiagnosticStatus()
        status.name = f"{self.get_fully_qualified_name()}: valve board"
        status.hardware_id = "simulated valve board"
        error = self.vented or self.rejected_since_diag > 0 or any("stuck" in f for f in faults)
        warn = any(f.startswith(("slow", "leak")) for f in faults)
        if error:
            status.level = DiagnosticStatus.ERROR
        elif warn:
            status.level = DiagnosticStatus.WARN
        else:
            status.level = DiagnosticStatus.OK
        status.message = "; ".join(faults) if faults else "OK"
        status.values = [
            KeyValue(key="last_sequence", value=str(self.last_sequence)),
            KeyValue(key="vented", value=str(self.vented)),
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
