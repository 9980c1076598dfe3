"""``board:=serial``: a board speaking the valve board protocol (docs/valve-board-protocol.md) on a
serial port (pyserial: USB CDC, UART, a pty of the virtual board).

One I/O thread per board owns the port: it opens it (and re-opens it after the device disappears,
every ``serial.reconnect_period``), runs the handshake (HELLO -> CAPABILITIES, checked against the
scene: a mismatch is fatal; an ERROR in answer says what the board cannot do; version 2 first, then
version 1 for a board that does not answer it), decodes the state stream, feeds the board's watchdog
with heartbeats, and resends a command until a state shows every field of it held (the whole-command
acknowledgement: fiber valves, vacuum level and setpoints, within the board's resolution). A board
that answers NOT_READY (it rebooted) gets a new HELLO at once. The driver's thread only queues
frames and reads the latest measurement.
"""

from __future__ import annotations

import os
import select
import threading
import time
from collections import deque
from typing import Callable, Mapping

import serial as pyserial

from ..faults import Fault, FaultCode
from . import protocol as p
from .base import BoardReading, BoardUnavailable, WholeCommandBoard
from .channels import Calibration, ChannelMap, declare_channel_parameters
from .link import (BoardClock, SentCommand, board_vent, check_capabilities, command_differences, placeholder_reading,
                   reading_from_state, reading_with_link_fault, resolution_of, start_and_wait)

__all__ = ["SerialBoard", "declare_serial_parameters"]

DROP_WINDOW = 1.0        # s: link drops within this window are an active fault
REHANDSHAKE_AFTER = 1.0  # s: a board silent for this long (and 4 link timeouts) gets a new HELLO
ACKED_RESENDS = 5        # resends of a command the board acknowledges but does not hold whole, before a fault


class _Sent:
    """The last SET command of this session: its frames, when they went out, and how far it got."""

    def __init__(self, command: SentCommand, frames: list[bytes], at: float):
        self.command, self.frames, self.at = command, frames, at
        self.status = "pending"      # pending (resent), held (whole), given up (acked, never whole), refused, vented
        self.acked_resends = 0       # resends since the board acknowledged the sequence without holding it whole
        self.differences: list[str] = []


def declare_serial_parameters(node) -> dict:
    from jam_model.node_tools import ConfigurationError, declare

    cfg = {
        "port": declare(node, "serial.port", "", "serial device of the board (e.g. /dev/ttyACM0, a virtual board's link)"),
        "baud": declare(node, "serial.baud", 921600, "bit/s; UART speed (ignored by USB CDC and ptys)",
                        low=1200, high=12_000_000, integer=True),
        "state_rate": declare(node, "serial.state_rate", 100, "Hz; state frames the board streams",
                              low=1, high=p.MAX_STATE_RATE, integer=True),
        "board_watchdog": declare(node, "serial.board_watchdog", 0.5,
                                  "s; the board vents by itself when no frame came from the host for this long",
                                  low=0.01, high=60.0),
        "link_timeout": declare(node, "serial.link_timeout", 0.1,
                                "s; no state frame for this long is a link fault (LINK_SILENT)", low=0.005, high=10.0),
        "reconnect_period": declare(node, "serial.reconnect_period", 0.2,
                                    "s; retry opening a vanished port (and re-handshake a silent board) this often",
                                    low=0.01, high=60.0),
        "connect_timeout": declare(node, "serial.connect_timeout", 5.0,
                                   "s; configure fails when no board answered the handshake within this", low=0.1,
                                   high=600.0),
        "resend_period": declare(node, "serial.resend_period", 0.05,
                                 "s; resend a command the state stream does not show applied after this",
                                 low=0.005, high=10.0),
    }
    if not cfg["port"]:
        raise ConfigurationError("parameter 'serial.port' is empty: board:=serial needs the board's device "
                                 "(e.g. serial.port:=/dev/ttyACM0)")
    return cfg


class SerialBoard(WholeCommandBoard):
    hardware_id = "serial valve board"

    @classmethod
    def from_node(cls, node, scene, live=None) -> "SerialBoard":
        cfg = declare_serial_parameters(node)
        channel_map, calibration = declare_channel_parameters(node, [*scene.fiber_names, *scene.chamber_names])
        return cls(scene, channel_map=channel_map, calibration=calibration, **cfg)

    def __init__(self, scene, *, port: str, baud: int = 921600, state_rate: int = 100, board_watchdog: float = 0.5,
                 link_timeout: float = 0.1, reconnect_period: float = 0.2, connect_timeout: float = 5.0,
                 resend_period: float = 0.05, channel_map: ChannelMap | None = None,
                 calibration: Calibration | None = None, clock: Callable[[], float] = time.time):
        self.scene = scene
        self.fiber_names = tuple(scene.fiber_names)
        self.chamber_names = tuple(scene.chamber_names)
        self.port, self.baud, self.state_rate = port, int(baud), int(state_rate)
        self.watchdog_ms = max(p.WATCHDOG_RANGE[0], min(p.WATCHDOG_RANGE[1], int(round(board_watchdog * 1e3))))
        self.link_timeout, self.reconnect_period = link_timeout, reconnect_period
        self.connect_timeout, self.resend_period = connect_timeout, resend_period
        self.channel_map = channel_map or ChannelMap()
        self.calibration = calibration or Calibration()
        self.clock = clock
        self.hardware_id = f"serial valve board on {port}"
        self._lock = threading.Lock()
        self._outbox: deque[bytes] = deque()
        self._wake_r, self._wake_w = os.pipe()
        self._sent: _Sent | None = None         # the last SET command of the session
        self._last_set: int | None = None       # its sequence while the host's last frame is a SET (None: a VENT)
        self._confirmed = 0                     # the last sequence the board held whole (reported acknowledged)
        self._mismatch: Fault | None = None     # a command acknowledged but not held after ACKED_RESENDS
        self._rehandshake: str | None = None    # why the session loop must handshake again now (NOT_READY)
        self._version = p.VERSION               # of the session
        self._hello_version = p.VERSION         # of the next HELLO
        self._resolution = (0.0, 0.0)           # Pa: setpoint, vacuum level (the board's, or the v1 fallback)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._connected = False
        self._session = 0
        self._layout = None
        self._capabilities: p.Capabilities | None = None
        self._fatal: str | None = None
        self._problem = Fault(FaultCode.LINK_DOWN, f"link down: {port} not opened yet")
        self._reading = placeholder_reading(self.fiber_names, self.chamber_names, self._problem, 0, clock)
        self._last_state = 0.0
        self._last_counter: int | None = None
        self.decoder = p.Decoder(errors_of_any_version=True)
        self.stats = {"frames": 0, "missing_frames": 0, "link_errors": 0, "reconnects": 0, "resends": 0,
                      "board_dropped": 0, "board_refused": 0}
        self._drop_times: deque[float] = deque()
        self._refusal: tuple[float, str] | None = None

    # ------------------------------------------------------------------ life cycle
    def open(self) -> None:
        # Again after close() (the driver's cleanup -> configure on the same object): what close
        # destroyed is made anew, and no state of the last session counts as connected.
        if self._wake_r < 0:
            self._wake_r, self._wake_w = os.pipe()
        self._stop.clear()
        with self._lock:
            self._connected = False
            self._fatal = None
            self._sent = None
            self._outbox.clear()
        start_and_wait(self, self._run, f"serial board {self.port}", lambda: (
            f"no board answered the handshake on {self.port} within {self.connect_timeout:g} s ({self._problem})"))
        # The first state of the session, so that the driver's first reading is of this session.
        deadline = time.monotonic() + self.connect_timeout
        while time.monotonic() < deadline and not (self._reading.connected and self._reading.session == self._session):
            time.sleep(0.002)

    @property
    def capabilities(self) -> p.Capabilities | None:
        return self._capabilities

    @property
    def version(self) -> int:
        """Protocol version of the session (or of the last one)."""
        return self._version

    @property
    def vacuum_range(self) -> tuple[float, float] | None:
        caps = self._capabilities
        return None if caps is None else (float(caps.vacuum_min_pa), float(caps.vacuum_max_pa))

    def close(self) -> None:
        if self._thread is not None:
            deadline = time.monotonic() + 0.5          # let the last frames (the vent) go out
            while self._outbox and self._connected and time.monotonic() < deadline:
                time.sleep(0.005)
            self._stop.set()
            self._wake()
            self._thread.join(2.0)
            self._thread = None
        with self._lock:
            self._connected = False
            self._problem = Fault(FaultCode.LINK_DOWN, f"link down: {self.port} closed")
            self._reading = reading_with_link_fault(self._reading, self._problem, connected=False,
                                                    session=self._session, stamp=self.clock(), acked_sequence=0)
        for fd in (self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass
        self._wake_r = self._wake_w = -1

    # ------------------------------------------------------------------ commands (driver thread)
    def _board_indices(self):
        caps, layout = self._capabilities, self._layout
        return dict(zip(self.fiber_names, layout.fiber_index)), dict(zip(self.chamber_names, layout.chamber_index)), caps

    def apply(self, jammed: Mapping[str, bool], vacuum_pressure: float | None, setpoints: Mapping[str, float],
              sequence: int = 0) -> None:
        """Queue the command: SET_CHAMBERS (when it has setpoints), then SET_FIBERS (always: its vacuum
        level, 0 to keep the level, and its fibers, maybe none), both with ``sequence``."""
        with self._lock:
            if not self._connected:
                raise BoardUnavailable(f"{self._problem}")
            fiber_index, chamber_index, caps = self._board_indices()
            chambers = tuple((chamber_index[n], int(round(v))) for n, v in setpoints.items())
            fibers = tuple((fiber_index[n], bool(on)) for n, on in jammed.items())
            vacuum = 0 if vacuum_pressure is None else int(round(vacuum_pressure))
            frames = [p.SetChambers(sequence, chambers)] if chambers else []
            frames.append(p.SetFibers(sequence, vacuum, fibers))
            encoded = [p.encode(f, self._version) for f in frames]
            self._sent = _Sent(SentCommand(sequence, fibers, vacuum, chambers), encoded, self.clock())
            self._last_set = sequence
            self._mismatch = None
            self._outbox.extend(encoded)
        self._wake()

    def vent(self, sequence: int = 0) -> None:
        """Queue a VENT (when the link is down the board vents on its own watchdog)."""
        with self._lock:
            self._sent = None
            self._last_set = None
            self._mismatch = None
            if self._connected:
                self._outbox.append(p.encode(p.Vent(sequence), self._version))
        self._wake()

    def read(self) -> BoardReading:
        with self._lock:
            if self._connected and self._thread is not None and not self._thread.is_alive() and \
                    not self._stop.is_set():      # (the thread ends its sessions itself; this is the last guard)
                self._connected = False
                self._problem = Fault(FaultCode.LINK_DOWN, f"link down: the I/O thread of {self.port} stopped")
                self._reading = reading_with_link_fault(self._reading, self._problem, connected=False,
                                                        session=self._session, stamp=self.clock(), acked_sequence=0)
            return self._reading

    def link_values(self) -> dict:
        """Counters for /diagnostics."""
        with self._lock:
            values = dict(self.stats)
            values["dropped"] = self.decoder.dropped_total
            values.update({f"dropped_{r.value}": n for r, n in self.decoder.dropped.items()})
            values["session"] = self._session
            return values

    # ------------------------------------------------------------------ I/O thread
    def _wake(self) -> None:
        try:
            os.write(self._wake_w, b"x")
        except OSError:
            pass

    def _set_down(self, text: str) -> None:
        with self._lock:
            was = self._connected
            self._connected = False
            self._sent = None
            self._outbox.clear()
            self._problem = Fault(FaultCode.LINK_DOWN, f"link down: {text}")
            self._reading = reading_with_link_fault(self._reading, self._problem, connected=False, session=self._session,
                                                    stamp=self.clock(), acked_sequence=0)
            if was:
                self.stats["link_errors"] += 1

    def _run(self) -> None:
        port = None
        while not self._stop.is_set():
            if port is None:
                try:
                    port = pyserial.Serial(self.port, self.baud, timeout=0, write_timeout=0.2)
                except (pyserial.SerialException, OSError, ValueError) as exc:
                    self._set_down(f"cannot open {self.port}: {exc}".splitlines()[0])
                    self._stop.wait(self.reconnect_period)
                    continue
            try:
                self._session_loop(port)
            except (pyserial.SerialException, OSError, TypeError) as exc:
                # TypeError: pyserial on a pty whose other end vanished mid-call.
                self._set_down(f"{self.port}: {type(exc).__name__}: {exc}".splitlines()[0])
            except Exception as exc:          # a bug of this side: a link fault, never a silent dead link
                self._set_down(f"the I/O thread of {self.port} stopped: {type(exc).__name__}: {exc}".splitlines()[0])
                try:
                    port.close()
                except Exception:
                    pass
                return
            try:
                port.close()
            except Exception:
                pass
            port = None
            if self._fatal:              # (mid-run too: a board that now refuses the handshake is a link down)
                self._set_down(self._fatal)
                return
            if not self._stop.is_set():
                self._stop.wait(self.reconnect_period)

    def _read_some(self, port, timeout: float) -> bytes:
        fd = port.fileno()
        ready, _, _ = select.select([fd, self._wake_r], [], [], max(timeout, 0.0))
        if self._wake_r in ready:
            os.read(self._wake_r, 4096)
        if fd in ready:
            data = os.read(fd, 65536)
            if not data:
                raise pyserial.SerialException("device disconnected (read returned no data)")
            return data
        return b""

    def _handshake(self, port) -> bool:
        """HELLO until CAPABILITIES (or a reconnect period passes); True when the session is up. The
        HELLO is of the newest version first; a board that answers UNSUPPORTED_VERSION with one this
        side speaks gets that one at once, a board that does not answer gets the other next time (a
        version 1 board drops a version 2 frame unanswered). An ERROR that refuses the HELLO is fatal,
        with what the board cannot do."""
        version = self._hello_version
        hello = p.encode(p.Hello(self.state_rate, self.watchdog_ms, version))
        deadline = time.monotonic() + max(self.reconnect_period, 0.2)
        port.reset_input_buffer()
        port.write(hello)
        next_hello = time.monotonic() + 0.05
        while time.monotonic() < deadline and not self._stop.is_set():
            for frame in self.decoder.feed(self._read_some(port, 0.02)):
                if isinstance(frame, p.Capabilities):
                    if frame.version != version:
                        continue              # the answer to an earlier HELLO of the other version
                    return self._session_up(frame, version)
                if isinstance(frame, p.Error):
                    if frame.code == p.ErrorCode.UNSUPPORTED_VERSION and frame.detail in p.VERSIONS and \
                            frame.detail != version:
                        version = self._hello_version = frame.detail
                        hello = p.encode(p.Hello(self.state_rate, self.watchdog_ms, version))
                        port.write(hello)
                        next_hello = time.monotonic() + 0.05
                        continue
                    if frame.code in (p.ErrorCode.NOT_READY, p.ErrorCode.BAD_CHANNEL) or frame.sequence != 0:
                        continue              # the answer to a frame of the last session
                    self._fatal = self._refused_hello(frame)
                    self._stop.set()
                    return False
            if time.monotonic() >= next_hello:
                port.write(hello)
                next_hello = time.monotonic() + 0.05
        if len(p.VERSIONS) > 1:           # no answer: the other version next time
            others = [v for v in p.VERSIONS if v != version]
            self._hello_version = others[-1] if version == p.VERSION else p.VERSION
        self._set_down(f"no CAPABILITIES from {self.port} in answer to HELLO (version {version})")
        return False

    def _refused_hello(self, error: p.Error) -> str:
        """The sentence of a fatal handshake refusal: what the board cannot do, and the parameter."""
        asked = f"state rate {self.state_rate} Hz (serial.state_rate), watchdog {self.watchdog_ms} ms " \
                f"(serial.board_watchdog)"
        if error.code == p.ErrorCode.UNSUPPORTED_VERSION:
            return (f"the board on {self.port} speaks protocol version {error.detail}; this driver speaks "
                    f"{', '.join(map(str, p.VERSIONS))}")
        if error.code == p.ErrorCode.OUT_OF_RANGE:
            if error.detail == p.HelloField.STATE_RATE:
                what = f"it cannot stream STATE at {self.state_rate} Hz: lower serial.state_rate"
            elif error.detail == p.HelloField.WATCHDOG:
                what = f"it cannot keep a watchdog of {self.watchdog_ms} ms: raise serial.board_watchdog"
            else:
                what = f"it cannot do the {asked} (a version 1 board does not say which)"
            return f"the board on {self.port} refused the handshake (HELLO: OUT_OF_RANGE): {what}"
        name = p.ErrorCode(error.code).name if error.code in p.ErrorCode._value2member_map_ else str(error.code)
        return f"the board on {self.port} refused the handshake (HELLO: {name}, detail {error.detail}) for the {asked}"

    def _session_up(self, caps: p.Capabilities, version: int) -> bool:
        try:
            layout = check_capabilities(
                caps, fibers=self.fiber_names, chambers=self.chamber_names, channel_map=self.channel_map,
                pressure_max=self.scene.pressure_max, vacuum_pressure=self.scene.vacuum_pressure,
                state_rate=self.state_rate, watchdog_ms=self.watchdog_ms)
        except ValueError as exc:
            self._fatal = str(exc)
            self._stop.set()
            return False
        with self._lock:
            self._capabilities, self._layout, self._version = caps, layout, version
            self._resolution = resolution_of(caps)
            self._session += 1
            if self._session > 1:
                self.stats["reconnects"] += 1
            self._connected = True
            self._sent, self._last_set, self._confirmed, self._mismatch = None, None, 0, None
            self._rehandshake = None
            self._outbox.clear()
            self._last_state = self.clock()
            self._last_counter = None
            self._clock = BoardClock()
            self._problem = None
        return True

    def _session_loop(self, port) -> None:
        if not self._handshake(port):
            return
        heartbeat_period = self.watchdog_ms * 1e-3 / 4
        last_tx = time.monotonic()
        while not self._stop.is_set():
            data = self._read_some(port, min(heartbeat_period, self.link_timeout / 2))
            now = self.clock()
            if data:
                for frame in self.decoder.feed(data):
                    self._on_frame(frame, now)
            self._note_drops(now)
            if self._rehandshake is not None:
                self._set_down(self._rehandshake)
                return                   # a new HELLO at once (the reboot vented the board)
            with self._lock:
                out = b"".join(self._outbox)
                self._outbox.clear()
                out += self._resend(now)
            mono = time.monotonic()
            if not out and mono - last_tx >= heartbeat_period:
                out = p.encode(p.Heartbeat(), self._version)
            if out:
                port.write(out)
                last_tx = mono
            silent = now - self._last_state
            if silent > self.link_timeout:
                self._mark_silent(silent, now)
                if silent > max(REHANDSHAKE_AFTER, 4 * self.link_timeout):
                    self._set_down(f"no state frame for {silent:.2f} s: handshake again")
                    return           # re-handshake a board that stopped talking (reset, hung)
        # stopping: the queued frames (a vent) go out before the port closes
        with self._lock:
            out = b"".join(self._outbox)
            self._outbox.clear()
        if out:
            port.write(out)
            port.flush()

    def _resend(self, now: float) -> bytes:
        """(Under the lock.) The frames of the last command again when the resend period passed and no
        state showed it held whole; after ACKED_RESENDS resends the board acknowledged without holding
        it, no more: a fault says what the board holds instead."""
        sent = self._sent
        if sent is None or sent.status != "pending" or now - sent.at <= self.resend_period:
            return b""
        if sent.differences:
            if sent.acked_resends >= ACKED_RESENDS:
                sent.status = "given up"
                self._mismatch = Fault(FaultCode.BOARD_REFUSED, (
                    f"board refused command {sent.command.sequence} in part: it acknowledges it but holds "
                    f"{'; '.join(sent.differences)} after {ACKED_RESENDS} resends (not reported as applied)"))
                return b""
            sent.acked_resends += 1
        sent.at = now
        self.stats["resends"] += 1
        return b"".join(sent.frames)

    def _mark_silent(self, silent: float, now: float) -> None:
        """No state frame for longer than link_timeout: a fault, the connection kept (a hiccup of a
        loaded host or a busy board loses nothing; a board that vented meanwhile says so itself)."""
        with self._lock:
            fault = Fault(FaultCode.LINK_SILENT, f"link silent: no state frame from the board for {silent:.3f} s "
                                                 f"(> serial.link_timeout {self.link_timeout:g} s)")
            self._reading = reading_with_link_fault(self._reading, fault, connected=True, session=self._session,
                                                    stamp=self._reading.stamp,
                                                    acked_sequence=self._reading.acked_sequence)

    def _note_drops(self, now: float) -> None:
        total = self.decoder.dropped_total + self.stats["board_dropped"]
        if total > getattr(self, "_drops_seen", 0):
            self._drop_times.extend([now] * (total - getattr(self, "_drops_seen", 0)))
            self._drops_seen = total
        while self._drop_times and now - self._drop_times[0] > DROP_WINDOW:
            self._drop_times.popleft()

    def _extra_faults(self, now: float) -> list[Fault]:
        out = []
        if self._drop_times:
            reasons = ", ".join(f"{r.value} {n}" for r, n in sorted(self.decoder.dropped.items(), key=lambda x: x[0].value))
            out.append(Fault(FaultCode.LINK_DROPS, f"link drops: {len(self._drop_times)} frames dropped in the last "
                                                   f"{DROP_WINDOW:g} s (received, by reason: {reasons or 'none'}; "
                                                   f"the board dropped {self.stats['board_dropped']} in total)"))
        if self._refusal is not None and now - self._refusal[0] < DROP_WINDOW:
            out.append(Fault(FaultCode.BOARD_REFUSED, self._refusal[1]))
        if self._mismatch is not None:
            out.append(self._mismatch)
        return out

    def _on_frame(self, frame, now: float) -> None:
        if isinstance(frame, p.State):
            if len(frame.fibers) != len(self._capabilities.fibers) or len(frame.chambers) != len(self._capabilities.chambers):
                self.stats["link_errors"] += 1
                return
            if self._last_counter is not None:
                gap = (frame.counter - self._last_counter - 1) & 0xFFFF
                if gap < 0x8000:
                    self.stats["missing_frames"] += gap
            self._last_counter = frame.counter
            self.stats["frames"] += 1
            self.stats["board_dropped"] = max(self.stats["board_dropped"], frame.rx_dropped)
            stamp = self._clock.stamp(frame.board_time_us, now)
            with self._lock:
                vented = board_vent(frame, self._last_set)
                acked = self._acknowledged(frame, vented)
                extra = self._extra_faults(now)
            reading = reading_from_state(frame, self._layout, fibers=self.fiber_names, chambers=self.chamber_names,
                                         calibration=self.calibration, stamp=stamp, session=self._session,
                                         extra_faults=extra, acked_sequence=acked, vented_by_board=vented)
            with self._lock:
                self._reading = reading
                self._last_state = now
        elif isinstance(frame, p.Error):
            self.stats["board_refused"] += 1
            name = p.ErrorCode(frame.code).name if frame.code in p.ErrorCode._value2member_map_ else frame.code
            text = f"board refused a frame of sequence {frame.sequence}: {name} (detail {frame.detail})"
            with self._lock:
                self._refusal = (now, text)
                if frame.code == p.ErrorCode.NOT_READY:
                    self._rehandshake = "the board answered NOT_READY (it restarted): handshake again"
                elif self._sent is not None and self._sent.command.sequence == frame.sequence and \
                        self._sent.status == "pending":
                    self._sent.status = "refused"

    def _acknowledged(self, state: p.State, vented) -> int:
        """(Under the lock.) The sequence to report acknowledged for ``state``: the board's, except
        for the last command while the board does not hold every field of it (then the last one it
        held whole). A board that vented by itself ends the resends of the command it vented."""
        sent = self._sent
        if sent is None or state.acked_sequence != sent.command.sequence:
            if sent is None:
                self._confirmed = state.acked_sequence
            return state.acked_sequence
        if vented is not None:
            sent.status = "vented"
            return state.acked_sequence
        if sent.status in ("pending", "given up"):
            differences = command_differences(sent.command, state, self._resolution)
            if not differences:
                sent.status, sent.differences, self._mismatch = "held", [], None
            else:
                sent.differences = differences
        if sent.status == "held":
            self._confirmed = sent.command.sequence
            return sent.command.sequence
        return self._confirmed
