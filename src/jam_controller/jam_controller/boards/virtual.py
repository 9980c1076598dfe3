"""The board side of the protocol on a :class:`ValveBoard` (the simulation): a firmware's behaviour
as docs/valve-board-protocol.md states it, without I/O. The virtual board node (``virtual_board``)
puts it on a pty; tests and the conformance kit's own tests use it directly.

It speaks versions 1 and 2 (``versions`` narrows it, e.g. ``(1,)`` for a deployed v1 board). The
fault switches make it misbehave the ways a real board can, one at a time: quantize setpoints
(``quantize_pa``, declared or not), lose every frame of one type (:meth:`drop`), refuse every
HELLO (``refuse_hello``), report VENTED without venting (``report_vented``), vent by itself as an
e-stop (:meth:`own_vent`), trip its over-pressure cut-out (:meth:`trip_overpressure`), flag a
sensor (:meth:`sensor_fault`), reboot (:meth:`reboot`: no session until the next HELLO).
"""

from __future__ import annotations

from ..faults import FaultCode
from . import protocol as p

__all__ = ["BoardCore"]

_COMMANDS = (p.SetFibers, p.SetChambers, p.Vent, p.Heartbeat)
_KIND = {p.Hello: p.FrameType.HELLO, p.SetFibers: p.FrameType.SET_FIBERS, p.SetChambers: p.FrameType.SET_CHAMBERS,
         p.Vent: p.FrameType.VENT, p.Heartbeat: p.FrameType.HEARTBEAT}


class BoardCore:
    def __init__(self, board, *, pressure_max: float, vacuum_min: float, vacuum_max: float = -1.0,
                 name: str = "jam-virtual-board", max_state_rate: int = p.MAX_STATE_RATE, min_watchdog_ms: int = 10,
                 versions: tuple[int, ...] = p.VERSIONS, pressure_resolution_pa: int = 0,
                 vacuum_resolution_pa: int = 0, quantize_pa: int = 0, answers_other_versions: bool | None = None):
        """``answers_other_versions``: answer a HELLO of a version it does not speak with ERROR
        UNSUPPORTED_VERSION (None: as its newest version says: version 2 does, a version 1 board drops it)."""
        self.board = board
        self.versions = tuple(sorted(versions))
        self.capabilities = p.Capabilities(
            name, tuple(board.fiber_names), tuple(board.chamber_names), int(pressure_max), int(vacuum_min),
            int(vacuum_max), max_state_rate, min_watchdog_ms,
            *((int(pressure_resolution_pa), int(vacuum_resolution_pa)) if self.versions[-1] >= 2 else (None, None)))
        answers = self.versions[-1] >= 2 if answers_other_versions is None else answers_other_versions
        self.decoder = p.Decoder(self.versions, hello_versions=answers)
        self.version = self.versions[-1]    # of the session (its HELLO's); the newest before any
        self.session = False
        self.hellos = 0                      # HELLOs accepted (sessions started)
        self.state_rate = 0                  # Hz
        self.watchdog = 0.0                  # s
        self.last_rx = 0.0                   # s, board clock of the last valid frame
        self.acked = 0
        self.vented = True
        self.watchdog_vented = False
        self.overpressure = False
        self.counter = 0
        self.vacuum_setpoint = 0             # Pa gauge, the level in force
        self.fiber_open = [False] * len(board.fiber_names)      # as commanded (what STATE reports)
        self.setpoints = [0] * len(board.chamber_names)         # Pa gauge, as held (what STATE reports)
        self.applied: list[p.Frame] = []     # every SET / VENT applied, in order (tests, fuzzing)
        self.answers: list[p.Frame] = []     # every CAPABILITIES and ERROR sent, in order
        # fault switches (a board that misbehaves)
        self.quantize_pa = int(quantize_pa)  # Pa: setpoints and the vacuum level held at multiples of this
        self.refuse_hello = False            # answer every HELLO with ERROR OUT_OF_RANGE alone
        self.report_vented = False           # STATE says VENTED whatever the outputs
        self.sensor_channel = ""             # a channel whose sensor reads out of range ('' none)
        self._drop: dict[int, int | None] = {}   # frame type -> frames of it still to lose (None: all)

    # ------------------------------------------------------------------ fault switches
    def drop(self, kind: p.FrameType, count: int | None = None) -> None:
        """Lose the next ``count`` frames of type ``kind`` from the host (None: every one; 0: none)."""
        if count == 0:
            self._drop.pop(int(kind), None)
        else:
            self._drop[int(kind)] = count

    def own_vent(self) -> None:
        """Vent every output by itself (an e-stop, a local button): VENTED, the host asked nothing."""
        self._vent()

    def trip_overpressure(self) -> None:
        """The board's own pressure cut-out trips: it vents and reports OVERPRESSURE."""
        self._vent()
        self.overpressure = True

    def sensor_fault(self, channel: str) -> None:
        """The named channel's sensor reads out of range ('' clears it)."""
        self.sensor_channel = channel

    def reboot(self) -> None:
        """A reset (brown-out, watchdog reset of the MCU): every output vented, no session, nothing
        acknowledged, the counter from 0; commands are refused (NOT_READY) until the next HELLO."""
        self.session = False
        self._vent()
        self.acked = self.counter = 0
        self.vacuum_setpoint = 0
        self.watchdog_vented = self.overpressure = False
        self.version = self.versions[-1]

    # ------------------------------------------------------------------ host -> board
    def receive(self, data: bytes, now: float) -> bytes:
        """Bytes from the host at board time ``now`` (s); returns the bytes to answer (CAPABILITIES, ERROR)."""
        out = b""
        for frame in self.decoder.feed(data):
            for answer in self.handle(frame, now):
                self.answers.append(answer)
                out += p.encode(answer, self._answer_version(frame, answer))
        return out

    def _answer_version(self, frame, answer) -> int:
        if isinstance(frame, p.ForeignHello):
            return frame.version            # the host that sent it reads an ERROR of its own version
        if isinstance(frame, p.Hello):
            return frame.version if frame.version in self.versions else self.versions[-1]
        return self.version

    def handle(self, frame, now: float) -> list[p.Frame]:
        kind = _KIND.get(type(frame))
        if kind is not None and int(kind) in self._drop:
            left = self._drop[int(kind)]
            if left is not None:
                if left <= 1:
                    del self._drop[int(kind)]
                else:
                    self._drop[int(kind)] = left - 1
            return []                                    # lost, as on the line: nothing of it seen
        if isinstance(frame, p.ForeignHello):
            return [p.Error(0, p.ErrorCode.UNSUPPORTED_VERSION, self.versions[-1])]
        if isinstance(frame, p.Hello):
            return self._hello(frame, now)
        if not isinstance(frame, _COMMANDS):
            return [p.Error(0, p.ErrorCode.UNKNOWN_TYPE, int(_TYPE_OF.get(type(frame), 0)))]   # a board frame
        sequence = getattr(frame, "sequence", 0)
        if not self.session:
            return [p.Error(sequence, p.ErrorCode.NOT_READY, 0)]
        self.last_rx = now
        if isinstance(frame, p.Heartbeat):
            return []
        if isinstance(frame, p.Vent):
            self._vent()
            self.acked = frame.sequence
            self.applied.append(frame)
            return []
        problem = self._problem(frame)
        if problem is not None:
            return [p.Error(sequence, *problem)]
        if isinstance(frame, p.SetFibers):
            names = self.board.fiber_names
            vacuum = self._held(frame.vacuum_pa) if frame.vacuum_pa < 0 else None
            self.board.set_fibers({names[i]: on for i, on in frame.channels}, None if vacuum is None else float(vacuum))
            for i, on in frame.channels:
                self.fiber_open[i] = bool(on)
            if vacuum is not None:
                self.vacuum_setpoint = vacuum
        else:
            names = self.board.chamber_names
            held = {i: self._held(v) for i, v in frame.setpoints}
            self.board.set_chambers({names[i]: float(v) for i, v in held.items()})
            for i, v in held.items():
                self.setpoints[i] = v
        self.vented = self.watchdog_vented = self.overpressure = False
        self.acked = frame.sequence
        self.applied.append(frame)
        return []

    def _hello(self, frame: p.Hello, now: float) -> list[p.Frame]:
        caps = self.capabilities
        field = None
        if self.refuse_hello or frame.state_rate > caps.max_state_rate:
            field = p.HelloField.STATE_RATE
        elif frame.watchdog_ms < caps.min_watchdog_ms:
            field = p.HelloField.WATCHDOG
        if field is not None:               # refused: nothing changes (a session in progress goes on)
            return [p.Error(0, p.ErrorCode.OUT_OF_RANGE, int(field) if frame.version >= 2 else p.DETAIL_NONE)]
        self.session, self.state_rate, self.watchdog = True, frame.state_rate, frame.watchdog_ms * 1e-3
        self.version = frame.version
        self.hellos += 1
        self.last_rx, self.acked = now, 0
        self.watchdog_vented = self.overpressure = False
        self._vent()
        if frame.version < 2:
            return [p.Capabilities(caps.board, caps.fibers, caps.chambers, caps.pressure_max_pa, caps.vacuum_min_pa,
                                   caps.vacuum_max_pa, caps.max_state_rate, caps.min_watchdog_ms)]
        return [caps]

    def _held(self, value: int) -> int:
        """The value the board holds for ``value`` asked: a multiple of quantize_pa (nearest), else itself."""
        q = self.quantize_pa
        return value if q <= 0 else int(round(value / q)) * q

    def _problem(self, frame) -> tuple[int, int] | None:
        caps = self.capabilities
        if isinstance(frame, p.SetFibers):
            for i, _ in frame.channels:
                if i >= len(caps.fibers):
                    return p.ErrorCode.BAD_CHANNEL, i
            if frame.vacuum_pa < 0 and not caps.vacuum_min_pa <= frame.vacuum_pa <= caps.vacuum_max_pa:
                return p.ErrorCode.OUT_OF_RANGE, p.DETAIL_NONE
        else:
            for i, v in frame.setpoints:
                if i >= len(caps.chambers):
                    return p.ErrorCode.BAD_CHANNEL, i
                if v > caps.pressure_max_pa:
                    return p.ErrorCode.OUT_OF_RANGE, i
        return None

    def _vent(self) -> None:
        self.board.vent()
        self.vented = True
        self.fiber_open = [False] * len(self.fiber_open)
        self.setpoints = [0] * len(self.setpoints)

    # ------------------------------------------------------------------ clock and board -> host
    def tick(self, now: float) -> None:
        """The board's own watchdog: vent when no valid frame came for the session's watchdog period."""
        if self.session and not self.vented and now - self.last_rx > self.watchdog:
            self._vent()
            self.watchdog_vented = True

    def end_session(self) -> None:
        """The host is gone for good (the device vanished): vent and wait for a HELLO."""
        self.session = False
        self._vent()

    def flags(self) -> int:
        """BoardFlag bits of the next STATE."""
        flags = 0
        if self.vented or self.report_vented:
            flags |= p.BoardFlag.VENTED
        if self.watchdog_vented:
            flags |= p.BoardFlag.WATCHDOG
        if self.overpressure:
            flags |= p.BoardFlag.OVERPRESSURE
        if self.sensor_channel:
            flags |= p.BoardFlag.SENSOR_FAULT
        return int(flags)

    def state(self, now: float) -> p.State:
        r = self.board.read()
        channel_flags: dict[str, int] = {}
        for fault in r.faults:
            bit = {FaultCode.STUCK: p.ChannelFlag.STUCK, FaultCode.LEAK: p.ChannelFlag.LEAK,
                   FaultCode.SENSOR: p.ChannelFlag.SENSOR_FAULT}.get(getattr(fault, "code", None), 0)
            if getattr(fault, "channel", ""):
                channel_flags[fault.channel] = channel_flags.get(fault.channel, 0) | bit
        if self.sensor_channel:
            channel_flags[self.sensor_channel] = channel_flags.get(self.sensor_channel, 0) | p.ChannelFlag.SENSOR_FAULT
        self.counter = (self.counter + 1) & 0xFFFF

        def clip(x: float) -> int:
            return int(max(-2 ** 31, min(2 ** 31 - 1, round(x))))

        fibers = tuple((int(p.ChannelFlag.OPEN if op else 0) | channel_flags.get(n, 0), clip(pr))
                       for n, op, pr in zip(self.board.fiber_names, self.fiber_open, r.fiber_pressure))
        chambers = tuple((int(0 if self.vented else p.ChannelFlag.OPEN) | channel_flags.get(n, 0), clip(sp), clip(pr))
                         for n, sp, pr in zip(self.board.chamber_names, self.setpoints, r.chamber_pressure))
        return p.State(self.counter, int(now * 1e6) & 0xFFFFFFFF, self.acked, self.flags(),
                       min(self.decoder.dropped_total, 0xFFFF), self.vacuum_setpoint, clip(r.supply_vacuum),
                       fibers, chambers)

    def encode_state(self, now: float) -> bytes:
        """The next STATE, framed in the session's version."""
        return p.encode(self.state(now), self.version)


_TYPE_OF = {p.Capabilities: p.FrameType.CAPABILITIES, p.State: p.FrameType.STATE, p.Error: p.FrameType.ERROR}
