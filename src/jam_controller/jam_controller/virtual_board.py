"""virtual_board: the valve board protocol on a pseudo-terminal, backed by the simulated board.

    ros2 run jam_controller virtual_board --ros-args --params-file config/scenes/omni.yaml -p link:=/tmp/jam-board

puts a symlink to its pty at ``link``; point the driver at it (``board:=serial serial.port:=/tmp/jam-board``).
The pneumatics are the same as ``board:=sim`` (``sim.*`` parameters, fault injection included).
Link faults, applied at run time: ``fault.drop_rate`` and ``fault.flip_rate`` (per byte, both
directions), ``fault.silent`` (stop transmitting), ``fault.disappear`` (close the pty and remove
the link, as an unplugged USB device; false brings a new pty back at the same link). Board faults:
``fault.quantize``, ``fault.drop_frame``, ``fault.refuse_hello``, ``fault.report_vented``,
``fault.sensor_channel``, and the one-shot ``fault.own_vent``, ``fault.overpressure``, ``fault.reboot``.

It also publishes what its pneumatics measure, read from the board itself and not through the
link, on ``virtual_board/measured_state`` (jam_interfaces/ValveState) at ``measured_rate``: the
truth a test compares with what the driver reports (a vent the driver claims but never sent
shows there as pressure).
"""

from __future__ import annotations

import os
import random
import select
import sys
import threading
import time
import tty

from rclpy.node import Node

from jam_model.node_tools import ConfigurationError, LiveParameters, declare, declare_scene, run_node

from .boards import protocol as p
from .boards.sim import SimulatedBoard, declare_sim_parameters
from .boards.virtual import BoardCore

__all__ = ["VirtualBoard", "PtyLink", "main"]


class PtyLink:
    """A pty whose slave end is reachable at ``link`` (a symlink), with byte-level fault switches."""

    def __init__(self, link: str, seed: int = 0):
        self.link = link
        self.master = self.slave = -1
        self.rng = random.Random(seed)
        self.drop_rate = self.flip_rate = 0.0
        self.silent = False
        self.tx_lost = 0              # bytes not written (pty buffer full: the host does not read)
        self.open()

    @property
    def is_open(self) -> bool:
        return self.master >= 0

    def open(self) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)                    # no echo, no line discipline
        os.set_blocking(self.master, False)
        tmp = f"{self.link}.{os.getpid()}.tmp"
        if os.path.lexists(tmp):
            os.unlink(tmp)
        os.symlink(os.ttyname(self.slave), tmp)
        os.replace(tmp, self.link)

    def close(self) -> None:
        try:
            if os.path.islink(self.link):
                os.unlink(self.link)
        except OSError:
            pass
        for fd in (self.master, self.slave):
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self.master = self.slave = -1

    def _corrupt(self, data: bytes) -> bytes:
        if not data or (self.drop_rate <= 0 and self.flip_rate <= 0):
            return data
        out = bytearray()
        for byte in data:
            if self.drop_rate > 0 and self.rng.random() < self.drop_rate:
                continue
            if self.flip_rate > 0 and self.rng.random() < self.flip_rate:
                byte ^= 1 << self.rng.randrange(8)
            out.append(byte)
        return bytes(out)

    def read(self, timeout: float) -> bytes:
        ready, _, _ = select.select([self.master], [], [], max(timeout, 0.0))
        if not ready:
            return b""
        try:
            data = os.read(self.master, 65536)
        except (BlockingIOError, OSError):      # EIO: no process has the slave open besides us
            return b""
        return self._corrupt(data)

    def write(self, data: bytes) -> None:
        if self.silent or not data:
            return
        data = self._corrupt(data)
        try:
            written = os.write(self.master, data)
        except (BlockingIOError, OSError):
            written = 0
        self.tx_lost += len(data) - written


class VirtualBoard(Node):
    def __init__(self, argv, context=None):
        super().__init__("virtual_board", namespace="/jam", context=context)
        self.scene = declare_scene(self, argv)
        live = LiveParameters(self)
        self.lock = threading.Lock()
        link = declare(self, "link", "", "path of the symlink to this board's pty (serial.port of the driver)")
        if not link:
            raise ConfigurationError("parameter 'link' is empty: give the path for the pty's symlink, "
                                     "e.g. -p link:=/tmp/jam-board")
        seed = declare(self, "fault.seed", 0, "1; seed of the link fault switches", low=0, high=2**31 - 1, integer=True)
        self.max_rate = declare(self, "max_state_rate", p.MAX_STATE_RATE, "Hz; fastest state stream offered",
                                low=1, high=p.MAX_STATE_RATE, integer=True)
        version = declare(self, "protocol_version", p.VERSION, "1; newest protocol version spoken (2: versions 1 "
                                                                "and 2; 1: a version 1 board)", low=1,
                          high=p.VERSION, integer=True)
        resolution = declare(self, "pressure_resolution", 0, "Pa; setpoint resolution declared in CAPABILITIES "
                                                            "(version 2)", low=0, high=65535, integer=True)
        vacuum_resolution = declare(self, "vacuum_resolution", 0, "Pa; vacuum level resolution declared in "
                                                                 "CAPABILITIES (version 2)", low=0, high=65535,
                                    integer=True)
        self.board = _Locked(SimulatedBoard(self.scene, **declare_sim_parameters(self, live)), self.lock)
        self.core = BoardCore(self.board, pressure_max=self.scene.pressure_max, vacuum_min=-self.scene.fiber.E + 1.0,
                              max_state_rate=self.max_rate, versions=tuple(range(1, version + 1)),
                              pressure_resolution_pa=resolution, vacuum_resolution_pa=vacuum_resolution)
        try:
            self.pty = PtyLink(os.path.abspath(os.path.expanduser(link)), seed)
        except OSError as exc:
            raise ConfigurationError(f"cannot create the pty link {link!r}: {exc}") from exc

        def setter(attr):
            return lambda v: setattr(self.pty, attr, v)
        self.pty.drop_rate = live.declare("fault.drop_rate", 0.0, "1; probability that a byte is lost (each direction)",
                                          setter("drop_rate"), low=0.0, high=1.0)
        self.pty.flip_rate = live.declare("fault.flip_rate", 0.0, "1; probability that a byte has one bit flipped",
                                          setter("flip_rate"), low=0.0, high=1.0)
        self.pty.silent = live.declare("fault.silent", False, "true: the board stops transmitting (it still listens)",
                                       setter("silent"))
        self._declare_board_faults(live)
        self.disappear = live.declare("fault.disappear", False,
                                      "true: close the pty and remove the link (device unplugged); false: back",
                                      lambda v: setattr(self, "disappear", v))
        measured_rate = declare(self, "measured_rate", 50.0,
                                "Hz; rate of virtual_board/measured_state, the board's own measurement (read-only)",
                                low=1.0, high=1000.0)
        from jam_interfaces.msg import ValveState

        from jam_model.qos import pub_qos

        self.measured_pub = self.create_publisher(ValveState, "virtual_board/measured_state",
                                                  pub_qos("virtual_board/measured_state"))
        self.create_timer(1.0 / measured_rate, self.publish_measured)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.run_board, name="virtual board", daemon=True)
        self.thread.start()
        self.get_logger().info(f"virtual board on {self.pty.link} -> {os.readlink(self.pty.link)}: "
                               f"{len(self.board.fiber_names)} fibers, {len(self.board.chamber_names)} chambers, "
                               f"up to {self.max_rate} Hz")

    def _declare_board_faults(self, live) -> None:
        """The board's own misbehaviour, at run time (a one-shot switch acts when set true)."""
        core = self.core

        def locked(action):
            def apply(value):
                with self.lock:
                    action(value)
            return apply

        def frame_type(value: str) -> str | None:
            return None if value == "" or value.upper() in p.FrameType.__members__ else \
                f"a frame type name ({', '.join(p.FrameType.__members__)}) or '' for none"

        def drop(value: str) -> None:
            for kind in p.FrameType:
                core.drop(kind, 0)
            if value:
                core.drop(p.FrameType[value.upper()])

        def one_shot(action):
            return locked(lambda value: action() if value else None)

        core.quantize_pa = live.declare("fault.quantize", 0, "Pa; hold setpoints and the vacuum level at multiples of "
                                                            "this (0: as asked)", locked(lambda v: setattr(
                                                                core, "quantize_pa", int(v))), low=0, high=100000,
                                        integer=True)
        drop(live.declare("fault.drop_frame", "", "lose every frame of this type from the host ('' none)",
                          locked(drop), check=frame_type))
        core.refuse_hello = live.declare("fault.refuse_hello", False, "true: answer every HELLO with ERROR only",
                                         locked(lambda v: setattr(core, "refuse_hello", bool(v))))
        core.report_vented = live.declare("fault.report_vented", False, "true: STATE says VENTED whatever the outputs",
                                          locked(lambda v: setattr(core, "report_vented", bool(v))))
        core.sensor_channel = live.declare("fault.sensor_channel", "", "channel whose sensor reads out of range "
                                                                      "('' none)", locked(core.sensor_fault),
                                          check=lambda v: None if v in ("", *self.board.fiber_names,
                                                                        *self.board.chamber_names)
                                          else f"unknown channel; the board has {list(self.board.fiber_names)} "
                                               f"{list(self.board.chamber_names)}")
        live.declare("fault.own_vent", False, "true: vent every output now, by itself (an e-stop)",
                     one_shot(core.own_vent))
        live.declare("fault.overpressure", False, "true: trip the over-pressure cut-out now (it vents)",
                     one_shot(core.trip_overpressure))
        live.declare("fault.reboot", False, "true: reboot now (no session, NOT_READY until a HELLO)",
                     one_shot(core.reboot))

    def run_board(self) -> None:
        t0 = time.monotonic()
        last_step = 0.0
        next_state = 0.0
        try:
            while not self.stop.is_set():
                now = time.monotonic() - t0
                if self.disappear and self.pty.is_open:
                    self.pty.close()
                    self.get_logger().warning("fault.disappear: pty closed, link removed")
                elif not self.disappear and not self.pty.is_open:
                    self.pty.open()
                    self.get_logger().info(f"back: {self.pty.link} -> {os.readlink(self.pty.link)}")
                period = 1.0 / self.core.state_rate if self.core.session else 0.01
                if self.pty.is_open:
                    data = self.pty.read(max(0.0, next_state - now) if self.core.session else 0.01)
                    now = time.monotonic() - t0
                    if data:
                        with self.lock:
                            answer = self.core.receive(data, now)
                        self.pty.write(answer)
                else:                   # unplugged: the board runs on and its watchdog vents
                    time.sleep(0.01)
                    now = time.monotonic() - t0
                with self.lock:
                    was = self.core.watchdog_vented
                    self.core.tick(now)
                    if self.core.watchdog_vented and not was:
                        self.get_logger().warning(f"board watchdog: no frame from the host for more than "
                                               f"{self.core.watchdog:g} s: every channel vented")
                    if now - last_step > 0.0:
                        self.board.advance(min(now - last_step, 0.05))
                        last_step = now
                    frame = None
                    if self.core.session and now >= next_state:
                        frame = self.core.encode_state(now)
                        next_state += period
                        if next_state < now - period:   # far behind: start the cadence again, no burst
                            next_state = now + period
                if frame is not None and self.pty.is_open:
                    self.pty.write(frame)
        except Exception as exc:      # report, never a silent dead board
            self.get_logger().error(f"board thread stopped: {type(exc).__name__}: {exc}")

    def publish_measured(self) -> None:
        """The board's own measurement (not what crossed the link): pressures, valves, its vent flags."""
        from jam_interfaces.msg import ValveState

        with self.lock:
            r = self.board.read()
            acked, vented, watchdog = self.core.acked, self.core.vented, self.core.watchdog_vented
        msg = ValveState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self.scene.frame_id
        msg.last_sequence = int(acked)
        msg.fiber_names = list(self.board.fiber_names)
        msg.fiber_valve_open = [bool(v) for v in r.fiber_open]
        msg.fiber_pressure = [float(v) for v in r.fiber_pressure]
        msg.chamber_names = list(self.board.chamber_names)
        msg.chamber_setpoint = [float(v) for v in r.chamber_setpoint]
        msg.chamber_pressure = [float(v) for v in r.chamber_pressure]
        msg.supply_vacuum_pressure = float(r.supply_vacuum)
        msg.vented = bool(vented)
        msg.faults = ["board watchdog: vented on its own (host silent)"] if watchdog else []
        self.measured_pub.publish(msg)

    def on_shutdown(self) -> None:
        self.stop.set()
        self.thread.join(2.0)
        with self.lock:
            self.board.vent()
        self.pty.close()
        self.get_logger().info("virtual board stopped: vented, link removed")


class _Locked:
    """The simulated board with the fault switches (set from the executor) under the board thread's lock."""

    def __init__(self, board, lock):
        self._board, self._lock = board, lock

    def set_faults(self, **faults):
        with self._lock:
            self._board.set_faults(**faults)

    def __getattr__(self, name):
        return getattr(self._board, name)


def main(args=None) -> int:
    return run_node(VirtualBoard, args, name="virtual_board")


if __name__ == "__main__":
    sys.exit(main())
