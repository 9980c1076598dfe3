"""The board side of the protocol on a :class:`ValveBoard` (the simulation): what a firmware does,
without I/O. The virtual board node (``virtual_board``) puts it on a pty; tests use it directly.

- HELLO starts a session: every channel vents, the acknowledged sequence is 0, the state stream
  starts at the asked rate, the watchdog is armed with the asked period.
- A SET or VENT frame is checked whole (channels known, setpoints in [0, safe maximum], vacuum
  in [vacuum_min, vacuum_max] or 0) and applied, or refused with an ERROR frame (nothing applied).
- Any valid frame feeds the watchdog; when it runs out the board vents (BoardFlag.WATCHDOG).
- Frames that fail to decode are counted (``rx_dropped`` in every STATE frame).
"""

from __future__ import annotations

from ..faults import FaultCode
from . import protocol as p

__all__ = ["BoardCore"]


class BoardCore:
    def __init__(self, board, *, pressure_max: float, vacuum_min: float, vacuum_max: float = -1.0,
                 name: str = "jam-virtual-board", max_state_rate: int = p.MAX_STATE_RATE, min_watchdog_ms: int = 10):
        self.board = board
        self.capabilities = p.Capabilities(
            name, tuple(board.fiber_names), tuple(board.chamber_names), int(pressure_max), int(vacuum_min),
            int(vacuum_max), max_state_rate, min_watchdog_ms)
        self.decoder = p.Decoder()
        self.session = False
        self.state_rate = 0
        self.watchdog = 0.0          # s
        self.last_rx = 0.0           # s, board clock of the last valid frame
        self.acked = 0
        self.vented = True
        self.watchdog_vented = False
        self.counter = 0
        self.vacuum_setpoint = 0
        self.applied: list[p.Frame] = []     # every SET / VENT applied, in order (tests, fuzzing)

    # ------------------------------------------------------------------ host -> board
    def receive(self, data: bytes, now: float) -> bytes:
        """Bytes from the host at board time ``now`` (s); returns the bytes to answer (CAPABILITIES, ERROR)."""
        out = b""
        for frame in self.decoder.feed(data):
            out += b"".join(p.encode(f) for f in self.handle(frame, now))
        return out

    def handle(self, frame: p.Frame, now: float) -> list[p.Frame]:
        if isinstance(frame, p.Hello):
            if frame.state_rate > self.capabilities.max_state_rate or frame.watchdog_ms < self.capabilities.min_watchdog_ms:
                return [p.Error(0, p.ErrorCode.OUT_OF_RANGE, 255)]
            self.session, self.state_rate, self.watchdog = True, frame.state_rate, frame.watchdog_ms * 1e-3
            self.last_rx, self.acked = now, 0
            self._vent()
            return [self.capabilities]
        if not isinstance(frame, (p.SetFibers, p.SetChambers, p.Vent, p.Heartbeat)):
            return [p.Error(0, p.ErrorCode.UNKNOWN_TYPE, 0)]      # a board frame sent to the board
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
            self.board.set_fibers({names[i]: on for i, on in frame.channels},
                                  float(frame.vacuum_pa) if frame.vacuum_pa < 0 else None)
            if frame.vacuum_pa < 0:
                self.vacuum_setpoint = frame.vacuum_pa
        else:
            names = self.board.chamber_names
            self.board.set_chambers({names[i]: float(v) for i, v in frame.setpoints})
        self.vented = self.watchdog_vented = False
        self.acked = frame.sequence
        self.applied.append(frame)
        return []

    def _problem(self, frame) -> tuple[int, int] | None:
        caps = self.capabilities
        if isinstance(frame, p.SetFibers):
            for i, _ in frame.channels:
                if i >= len(caps.fibers):
                    return p.ErrorCode.BAD_CHANNEL, i
            if frame.vacuum_pa < 0 and not caps.vacuum_min_pa <= frame.vacuum_pa <= caps.vacuum_max_pa:
                return p.ErrorCode.OUT_OF_RANGE, 255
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

    def state(self, now: float) -> p.State:
        r = self.board.read()
        flags = 0
        if self.vented:
            flags |= p.BoardFlag.VENTED
        if self.watchdog_vented:
            flags |= p.BoardFlag.WATCHDOG
        channel_flags: dict[str, int] = {}
        for fault in r.faults:
            bit = {FaultCode.STUCK: p.ChannelFlag.STUCK, FaultCode.LEAK: p.ChannelFlag.LEAK,
                   FaultCode.SENSOR: p.ChannelFlag.SENSOR_FAULT}.get(getattr(fault, "code", None), 0)
            if getattr(fault, "channel", ""):
                channel_flags[fault.channel] = channel_flags.get(fault.channel, 0) | bit
        self.counter = (self.counter + 1) & 0xFFFF

        def clip(x: float) -> int:
            return int(max(-2 ** 31, min(2 ** 31 - 1, round(x))))

        fibers = tuple((int(p.ChannelFlag.OPEN if op else 0) | channel_flags.get(n, 0), clip(pr))
                       for n, op, pr in zip(self.board.fiber_names, r.fiber_open, r.fiber_pressure))
        chambers = tuple((int(0 if self.vented else p.ChannelFlag.OPEN) | channel_flags.get(n, 0), clip(sp), clip(pr))
                         for n, sp, pr in zip(self.board.chamber_names, r.chamber_setpoint, r.chamber_pressure))
        return p.State(self.counter, int(now * 1e6) & 0xFFFFFFFF, self.acked, int(flags),
                       min(self.decoder.dropped_total, 0xFFFF), self.vacuum_setpoint, clip(r.supply_vacuum),
                       fibers, chambers)
