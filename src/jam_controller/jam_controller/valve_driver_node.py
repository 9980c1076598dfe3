"""valve_driver: the valve/pressure board on ROS 2 topics, as a lifecycle (managed) node.

Subscribes ``valve_command`` (jam_interfaces/ValveCommand), validates each command whole,
applies it to a :class:`~jam_controller.boards.base.ValveBoard` found by name (``board``,
entry-point group ``jam_controller.boards``), and publishes ``valve_state``
(jam_interfaces/ValveState) at ``publish_rate`` once configured. Policies live in pure modules:
commands (:mod:`~jam_controller.command_gate`: new command vs heartbeat, sticky vents, watchdog,
link loss) and faults/diagnostics (:mod:`~jam_controller.faults`). ``vent`` (std_srvs/Trigger)
and a vent command vent at once; deactivating, cleaning up and stopping vent.

Lifecycle, as ros2_control treats hardware: configure opens the board and reads its capabilities
(checked against the scene), activate enables outputs (commands are applied), deactivate vents
and refuses commands, cleanup and shutdown vent and close the board. ``autostart`` (default true)
configures and activates at start-up, so ``ros2 run jam_controller valve_driver`` is an active
driver. ``/diagnostics`` (diagnostic_msgs/DiagnosticArray) at 1 Hz.
"""

from __future__ import annotations

import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from jam_interfaces.msg import ValveCommand, ValveState
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.time import Time
from std_srvs.srv import Trigger

from jam_model.node_tools import (ConfigurationError, LiveParameters, building_for_usage, declare,
                                  declare_scene, run_node)

from .boards.base import BoardUnavailable
from .boards.registry import available_boards, load_board_class
from .board_events import BoardEvent, LinkView, board_event
from .command_gate import Action, CommandGate, VentReason
from .command_owner import CommandOwner, Verdict
from .commands import CommandRejected, validate_command
from .fault_wire import wire_codes
from .faults import (REJECTION_SHOWN, FaultCode, RejectionLog, SettleMonitor, clipped, diagnostic_level,
                     diagnostic_message, rejection_fault, vent_fault)

_LEVELS = {0: DiagnosticStatus.OK, 1: DiagnosticStatus.WARN, 2: DiagnosticStatus.ERROR}
# s: how long the vent service waits for a board that reads its outputs back to confirm the vent
# (a Modbus device: one write of the safe state and one poll, ~10 ms) before it answers failure.
VENT_CONFIRM_WAIT = 0.5


class ValveDriver(LifecycleNode):
    def __init__(self, argv, context=None):
        super().__init__("valve_driver", namespace="/jam", context=context)
        self.scene = declare_scene(self, argv)
        live = LiveParameters(self)
        rate = declare(self, "publish_rate", 100.0, "Hz; rate of valve_state and of the board's clock (read-only)",
                       low=1.0, high=1000.0)
        self.command_timeout = live.declare(
            "command_timeout", 1.0,
            "s; with no valid command (or heartbeat) for this long every channel is vented (fail-safe)",
            self._set_command_timeout, low=0.01, high=3600.0)
        self.settle = SettleMonitor(timeout=2.0, tolerance=500.0)
        self.settle.timeout = live.declare(
            "settle_timeout", 2.0, "s; a chamber off its setpoint for longer is reported (WARN)",
            lambda v: setattr(self.settle, "timeout", v), low=0.01, high=3600.0)
        self.settle.tolerance = live.declare(
            "settle_tolerance", 500.0, "Pa; chamber pressure error counted as off setpoint",
            lambda v: setattr(self.settle, "tolerance", v), low=1.0, high=1e5)
        self.board_kind = declare(self, "board", "sim", f"board implementation by name: {', '.join(available_boards())} "
                                                        f"(entry-point group jam_controller.boards)")
        autostart = declare(self, "autostart", True, "true: configure and activate at start-up (an active driver); "
                                                     "false: a managed node waiting for its lifecycle transitions")
        try:
            board_class = load_board_class(self.board_kind)
        except LookupError as exc:
            raise ConfigurationError(f"parameter 'board' = {self.board_kind!r}: {exc}") from exc
        self.board = None
        self.board = board_class.from_node(self, self.scene, live)   # parameters only; opened by configure
        self.period = 1.0 / rate
        self.gate = CommandGate(command_timeout=self.command_timeout, last_valid=time.monotonic())
        self.owner = CommandOwner()
        import uuid

        self.driver_id = f"{self.get_fully_qualified_name()}:{uuid.uuid4().hex[:12]}"
        self.last_step = self.gate.last_valid
        self.rejection: str | None = None
        self.rejection_code = FaultCode.REJECTED
        self.rejected_at = -float("inf")          # s, monotonic: the last rejection
        self.rejected_count = 0
        self.rejected_since_diag = 0
        self.rejection_log = RejectionLog()
        self.last_faults: list = []
        self.configured = self.active = False
        self.link_view = LinkView()
        self._vent_wall = 0.0         # s since the epoch: when the driver last vented (0: at start-up)
        self._board_timers = []

        from jam_model.qos import pub_qos, sub_qos

        self.state_pub = self.create_publisher(ValveState, "valve_state", pub_qos("valve_state"))
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", pub_qos("/diagnostics"))
        self.create_subscription(ValveCommand, "valve_command", self.on_command, sub_qos("valve_command"))
        self.create_service(Trigger, "vent", self.on_vent_service)
        self._start_tip_measurements()
        self._autostart = autostart
        self._configure_error = None
        if autostart and not building_for_usage():
            self.trigger_configure()
            if self._configure_error is not None:
                raise self._configure_error
            self.trigger_activate()
        else:
            self.get_logger().info("valve driver unconfigured (autostart:=false): waiting for configure")

    def _set_command_timeout(self, value: float) -> None:
        self.command_timeout = value
        if hasattr(self, "gate"):
            self.gate.command_timeout = value

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state) -> TransitionCallbackReturn:
        try:
            self.board.open()
        except ConfigurationError as exc:
            self._configure_error = exc
            if not self._autostart:     # autostart: run_node logs it once, as [FATAL], and exits 2
                self.get_logger().error(f"configure failed: {exc}")
            return TransitionCallbackReturn.FAILURE
        self.board.vent()   # the rest state until the first command
        reading = self.board.read()
        self.link_view = LinkView(reading.connected, reading.session)
        self.gate = CommandGate(command_timeout=self.command_timeout, last_valid=time.monotonic())
        self.last_step = time.monotonic()
        self.configured = True
        self._board_timers = [self.create_timer(self.period, self.on_tick), self.create_timer(1.0, self.on_diagnostics)]
        self.get_logger().info(
            f"valve board '{self.board_kind}' ready ({self.board.hardware_id}): {len(self.board.fiber_names)} fibers, "
            f"{len(self.board.chamber_names)} chambers, safe maximum {self.scene.pressure_max:.0f} Pa, "
            f"publishing at {1.0 / self.period:g} Hz, watchdog {self.command_timeout:g} s")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state) -> TransitionCallbackReturn:
        self.active = True
        self.get_logger().info("active: commands are applied")
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        self.active = False
        self.vent(VentReason.DEACTIVATE, "deactivated", time.monotonic())
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        self._release("cleaned up")
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state=None) -> TransitionCallbackReturn:
        """Lifecycle shutdown, and stopping the process (SIGINT, SIGTERM: run_node calls this)."""
        self._release("shutting down")
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state) -> TransitionCallbackReturn:
        self._release("error")
        return TransitionCallbackReturn.SUCCESS

    def _release(self, what: str) -> None:
        """Vent, tell the subscribers, release the board (once)."""
        if not self.configured:
            return
        self.configured = self.active = False
        now = time.monotonic()
        for timer in self._board_timers:
            self.destroy_timer(timer)
        self._board_timers = []
        try:
            self.gate.on_vent(VentReason.SHUTDOWN, now)
            self.owner.release()
            self._vent_wall = time.time()
            self.board.vent(self.gate.last_sequence)
            self.board.advance(self.period)
            deadline = time.monotonic() + 5 * self.period      # a board with its own clock: its vented state
            while self.board.read().stamp is not None and self.board.read().connected and \
                    self.board.read().stamp < self._vent_wall and time.monotonic() < deadline:
                time.sleep(0.002)
            confirmed = self.board.wait_vented(VENT_CONFIRM_WAIT)
            self.publish_state(now)
            if confirmed:
                self.get_logger().info(f"{what}: every channel vented")
            else:
                self.get_logger().error(clipped(f"{what}: vent written, not confirmed by the board: "
                                                f"{'; '.join(self.board.read().faults) or 'no read-back'}"))
        finally:
            self.board.close()

    # ------------------------------------------------------------------ command
    def on_command(self, msg: ValveCommand) -> None:
        now = time.monotonic()
        if not self.active:
            self.reject(msg.sequence, "the driver is not active (lifecycle): outputs disabled")
            return
        verdict, why = self.owner.check(msg.source, msg.sequence, vent=msg.vent)
        if verdict != Verdict.ACCEPT:
            self.reject(msg.sequence, why, code=FaultCode.FOREIGN_SOURCE if verdict == Verdict.FOREIGN
                        else FaultCode.REJECTED)
            return
        if msg.release and not msg.vent:
            self.on_release(msg, now)
            return
        if msg.vent:
            self.owner.vent_command(msg.source, msg.sequence)    # its later commands come after this vent
            self.vent(VentReason.COMMAND, f"vent command {msg.sequence}" + (f" from {msg.source!r}" if msg.source
                                                                            else ""), now, sequence=msg.sequence)
            return
        try:
            command = validate_command(
                sequence=msg.sequence, fiber_names=list(msg.fiber_names),
                fiber_jammed=list(msg.fiber_jammed), vacuum_pressure=msg.vacuum_pressure,
                chamber_names=list(msg.chamber_names), chamber_pressure=list(msg.chamber_pressure),
                known_fibers=self.board.fiber_names, known_chambers=self.board.chamber_names,
                vacuum_limit=self.scene.fiber.E, pressure_max=self.scene.pressure_max,
                vacuum_range=self.board.vacuum_range,
                fiber_vacuum=list(msg.fiber_vacuum),
                per_fiber_vacuum=bool(getattr(self.board, "per_fiber_vacuum", False)))
        except CommandRejected as exc:
            self.reject(msg.sequence, str(exc))
            return
        except Exception as exc:  # something unforeseen in a message: never die on it
            self.reject(msg.sequence, f"{type(exc).__name__}: {exc}")
            return
        # A new board session or a lost link the board already shows is the gate's before this
        # command: applied on the new session and only then noticed, it was forgotten at once.
        self._follow_link(self.board.read(), now)
        was_vented = self.gate.vented
        action = self.gate.on_command(command, now, msg.source)
        if action == Action.IGNORED_VENTED:
            self.get_logger().warning(f"heartbeat of command {command.sequence} while vented: staying vented "
                                   f"(send a new command to leave it)", throttle_duration_sec=5.0)
            return
        if action == Action.HEARTBEAT:
            self.owner.claimed(msg.source, command.sequence)
            return
        try:
            self.board.apply(command.fibers, command.vacuum_pressure, command.chambers, sequence=command.sequence)
        except BoardUnavailable as exc:   # the link is down: nothing applied; the next resend tries again
            self.reject(msg.sequence, f"board unavailable: {exc}", throttle=True)
            return
        except Exception as exc:  # the board refused it: nothing applied, the gate as before
            self.reject(msg.sequence, f"{type(exc).__name__}: {exc}")
            return
        self.gate.applied(command, now, msg.source)
        self.owner.claimed(msg.source, command.sequence)
        self.rejection = None
        if was_vented:
            self.get_logger().info(f"command {command.sequence} accepted: leaving the vented state")

    def on_release(self, msg: ValveCommand, now: float) -> None:
        """The owner hands the board back: the board keeps the last command until command_timeout, then
        the watchdog vents it as asked (OK, not a fault); another source may claim the board at once."""
        if self.gate.vented or self.owner.owner is None:
            return                          # nothing held: nothing to release
        self.gate.on_release(now)
        self.owner.vent_command(msg.source, msg.sequence)
        self.owner.release()
        self.get_logger().info(f"command {self.gate.last_sequence} released by {msg.source!r}: held until "
                               f"command_timeout ({self.command_timeout:g} s), then vented")

    def on_vent_service(self, request, response):
        if not self.configured:
            response.success = False
            response.message = "not configured: no board to vent"
            return response
        self.vent(VentReason.SERVICE, "vent service", time.monotonic())
        if not self.board.wait_vented(VENT_CONFIRM_WAIT):
            faults = "; ".join(self.board.read().faults) or "no read-back yet"
            response.success = False
            response.message = clipped(f"vent written, not confirmed by the board within {VENT_CONFIRM_WAIT:g} s "
                                       f"(it is written again until it is): {faults}")
            return response
        response.success = True
        response.message = "every channel vented; a new command leaves the vented state"
        return response

    def vent(self, reason: VentReason, what: str, now: float, sequence: int | None = None) -> None:
        self.gate.on_vent(reason, now, sequence)
        self.owner.release()
        self._vent_wall = time.time()
        self.board.vent(self.gate.last_sequence)
        self.get_logger().warning(f"{what}: every channel vented")
        self.publish_state(now)          # the vent shows at once, not one period later

    def reject(self, sequence: int, reason: str, throttle: bool = False, code: FaultCode = FaultCode.REJECTED) -> None:
        self.rejection = clipped(f"command {sequence} rejected: {reason}")
        self.rejection_code = code
        self.rejected_at = time.monotonic()
        self.rejected_count += 1
        self.rejected_since_diag += 1
        if throttle:
            self.get_logger().error(self.rejection, throttle_duration_sec=2.0)
            return
        line = self.rejection_log.line(self.rejection, time.monotonic())
        if line is not None:
            self.get_logger().error(line)

    # ------------------------------------------------------------------ clock
    def on_tick(self) -> None:
        now = time.monotonic()
        # Advance the board by the wall time that passed (bounded, so a stalled process does
        # not ask the integrator for a huge step at once).
        dt = min(max(now - self.last_step, 0.0), 10 * self.period)
        self.last_step = now
        if self.gate.expired(now):
            # A starved driver can reach this tick before the executor has handed over heartbeats that
            # are already waiting in its reader: they are not silence, so they are handled first.
            self._take_waiting_commands()
        if self.gate.on_tick(now) == Action.VENT:
            self.owner.release()            # the owner's heartbeat ended: the board is free
            self._vent_wall = time.time()
            self.board.vent(self.gate.last_sequence)
            if self.gate.vent_reason == VentReason.RELEASE:
                self.get_logger().info(f"released command_timeout ({self.command_timeout:g} s) ago: every "
                                       f"channel vented")
            else:
                self.get_logger().warning(
                    f"no valid command for {self.gate.silence(now):.2f} s (> command_timeout "
                    f"{self.command_timeout:g} s): every channel vented")
        if dt > 0.0:
            self.board.advance(dt)
        self.publish_state(now)

    def _take_waiting_commands(self) -> int:
        """Take the valve_commands waiting in the reader (oldest first, at most the reader's depth: a
        flood cannot keep the tick here) and handle each as on_command would; returns how many."""
        from jam_model.qos import sub_qos

        subscription = next((s for s in self.subscriptions if s.msg_type is ValveCommand), None)
        taken = 0
        while subscription is not None and taken < sub_qos("valve_command").depth:
            try:
                with subscription.handle:
                    message = subscription.handle.take_message(subscription.msg_type, subscription.raw)
            except Exception:   # an rclpy without this take: the executor hands them over later
                break
            if message is None:
                break
            taken += 1
            self.on_command(message[0])
        return taken

    def _follow_link(self, reading, now: float) -> None:
        """A lost link, a new board session or a vent the board made by itself: the board holds no
        command now. The driver vents as for its own vent (the board too, when it can be reached), and
        the vent sticks until a new command (the held plan's heartbeat does not apply it again)."""
        event, why = board_event(self.link_view, reading, self.gate.last_sequence)
        self.link_view = LinkView(reading.connected, reading.session)
        if event == BoardEvent.NONE:
            return
        if event == BoardEvent.LINK_BACK:
            self.get_logger().info(why)
            return
        if self.gate.vented:                # idle or vented already: that vent stays as it is
            if event == BoardEvent.NEW_SESSION and self.gate.vent_reason != VentReason.STARTUP:
                self.get_logger().info(f"{why}: staying vented")
            return
        self.gate.on_vent(VentReason.LINK if event == BoardEvent.LINK_LOST else VentReason.BOARD, now)
        self.owner.release()
        self._vent_wall = 0.0               # the board lost the command already: the vent shows at once
        self.settle.reset()
        if reading.connected:
            self.board.vent(self.gate.last_sequence)
        self.get_logger().warning(f"{why}: the board holds no command; vented until a new command (a heartbeat "
                                  f"of command {self.gate.last_sequence} does not apply it again)")

    def publish_state(self, now: float) -> None:
        reading = self.board.read()
        self._follow_link(reading, now)
        msg = ValveState()
        if reading.stamp is None:
            msg.header.stamp = self.get_clock().now().to_msg()
        else:
            msg.header.stamp = Time(nanoseconds=int(reading.stamp * 1e9)).to_msg()
        msg.header.frame_id = self.scene.frame_id
        # Vented by the board or the link: the last command, now vented (as for the driver's own vent),
        # whatever the board acknowledges on a new session.
        board_side = self.gate.vented and self.gate.vent_reason in (VentReason.LINK, VentReason.BOARD)
        msg.last_sequence = self.gate.last_sequence if reading.acked_sequence is None or board_side else \
            (reading.acked_sequence if reading.connected else 0)
        msg.owner = self.owner.owner or ""
        msg.driver = self.driver_id
        msg.fiber_names = list(self.board.fiber_names)
        msg.fiber_valve_open = list(reading.fiber_open)
        msg.fiber_pressure = [float(p) for p in reading.fiber_pressure]
        msg.chamber_names = list(self.board.chamber_names)
        msg.chamber_setpoint = [float(p) for p in reading.chamber_setpoint]
        msg.chamber_pressure = [float(p) for p in reading.chamber_pressure]
        msg.supply_vacuum_pressure = float(reading.supply_vacuum)
        # A measurement older than the vent shows the board before it vented (boards with their own
        # reading time): the vent shows from the first measurement after it.
        msg.vented = self.gate.vented and self.board.vent_confirmed and \
            (reading.stamp is None or reading.stamp >= self._vent_wall)
        msg.command_timeout = float(self.command_timeout)
        faults = list(reading.faults)
        faults += self.settle.update(now, self.board.chamber_names, reading.chamber_setpoint, reading.chamber_pressure)
        vented = vent_fault(self.gate.vent_reason if self.gate.vented else None, self.command_timeout)
        if vented is not None:
            faults.append(vented)
        if self.rejection and now - self.rejected_at <= REJECTION_SHOWN:
            faults.append(rejection_fault(self.rejection, self.rejection_code))
        msg.faults = [str(f) for f in faults]
        msg.fault_codes = wire_codes(faults)
        self.last_faults = faults
        self.state_pub.publish(msg)

    # ------------------------------------------------------------------ simulated tip measurements
    def _start_tip_measurements(self) -> None:
        """A board that simulates the actuator (board:=sim) has a motion-capture system on its tips:
        its measurements go out on tip_pose_measured[/<chain>] (sensor data QoS), from a timer of
        their own at twice the measurement rate (the latency is kept to within half a period)."""
        self._tip_publishers = {}
        capture = getattr(self.board, "motion_capture", None)
        if capture is None:
            return
        from geometry_msgs.msg import PoseStamped
        from jam_model.motion_capture import tip_topic
        from jam_model.qos import pub_qos

        chains = [c.name for c in self.scene.chains]
        self._tip_publishers = {chain: self.create_publisher(PoseStamped, tip_topic(chains, chain),
                                                             pub_qos(tip_topic(chains, chain))) for chain in chains}
        self._tip_timer = self.create_timer(0.5 / capture.rate, self.on_tip_timer)
        differences = self.board.plant.constants.differences(self.scene)
        import numpy as np

        shifted = "" if np.array_equal(capture.frame, np.eye(4)) else \
            f", in frame {capture.frame_id or self.scene.frame_id!r} shifted and turned from the base"
        self.get_logger().info(
            f"simulated actuator: {'; '.join(differences) if differences else 'the scene model (no override)'}; tip "
            f"measured at {capture.rate:g} Hz, noise {capture.noise_std * 1e3:g} mm, latency {capture.latency:g} s"
            f"{shifted}")

    def on_tip_timer(self) -> None:
        if not self.configured:
            return
        from jam_model.errors import ModelError

        capture = self.board.motion_capture
        now = self.get_clock().now().nanoseconds * 1e-9
        if capture.sample_due(now):
            try:
                capture.add(now, self.board.true_tips())
            except ModelError as exc:       # the plant has no shape at these pressures: no measurement
                self.get_logger().warning(f"simulated actuator: no tip measurement: {exc}", throttle_duration_sec=2.0)
        for measurement in capture.release(now):
            self._tip_publishers[measurement.chain].publish(self._tip_message(measurement))

    def _tip_message(self, measurement):
        from geometry_msgs.msg import PoseStamped

        msg = PoseStamped()
        msg.header.stamp = Time(nanoseconds=round(measurement.stamp * 1e9)).to_msg()
        msg.header.frame_id = self.board.motion_capture.frame_id or self.scene.frame_id
        p, q = msg.pose.position, msg.pose.orientation
        p.x, p.y, p.z = measurement.position
        q.x, q.y, q.z, q.w = measurement.orientation
        return msg

    # ------------------------------------------------------------------ diagnostics
    def on_diagnostics(self) -> None:
        faults = self.last_faults
        status = DiagnosticStatus()
        status.name = f"{self.get_fully_qualified_name()}: valve board"
        status.hardware_id = self.board.hardware_id
        status.level = _LEVELS[int(diagnostic_level(faults, self.rejected_since_diag))]
        status.message = diagnostic_message(faults, idle=self.gate.vent_reason == VentReason.STARTUP)
        status.values = [
            KeyValue(key="last_sequence", value=str(self.gate.last_sequence)),
            KeyValue(key="vented", value=str(self.gate.vented)),
            KeyValue(key="heartbeats", value=str(self.gate.heartbeats)),
            KeyValue(key="rejected_commands", value=str(self.rejected_count)),
            KeyValue(key="command_timeout_s", value=f"{self.command_timeout:g}"),
            KeyValue(key="active", value=str(self.active)),
            KeyValue(key="fault_codes", value=",".join(sorted({f.code.value for f in faults if hasattr(f, "code")}))),
        ]
        link_values = getattr(self.board, "link_values", None)
        if link_values is not None:
            status.values += [KeyValue(key=f"link_{k}", value=str(v)) for k, v in link_values().items()]
        self.rejected_since_diag = 0
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [status]
        self.diag_pub.publish(array)


def main(args=None) -> int:
    return run_node(ValveDriver, args, name="valve_driver")


if __name__ == "__main__":
    sys.exit(main())
