"""The driver's fault and diagnostic policy (pure: no rclpy, no messages).

Every fault is typed (:class:`FaultCode`) and carries the sentence a person reads; the
diagnostic level comes from the codes, never from the words:

- ERROR: a stuck valve, a rejected command (since the last diagnostic), a watchdog vent, the
  board's link down or silent, an over-pressure or sensor fault the board reports, a vent the
  board made itself (its watchdog, an e-stop, a reset) and the driver's vent that follows it;
- WARN: a chamber slow to reach its setpoint, a leak, frames dropped on the link (CRC ...),
  a frame the board refused, a low supply;
- OK: otherwise, including a vent somebody asked for (command, service) and the idle start.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Iterable, Sequence

__all__ = ["VENT_CODES", "Fault", "FaultCode", "Level", "RejectionLog", "SettleMonitor", "clipped", "diagnostic_level",
           "diagnostic_message"]


class FaultCode(enum.Enum):
    LEAK = "leak"                        # a channel loses pressure to atmosphere
    STUCK = "stuck"                      # a valve or regulator does not follow its command
    SENSOR = "sensor"                    # a sensor out of its range
    OVERPRESSURE = "overpressure"        # the board's own limit tripped
    SUPPLY = "supply"                    # vacuum or air supply out of range
    BOARD_WATCHDOG = "board_watchdog"    # the board vented on its own watchdog (host silent)
    BOARD_VENTED = "board_vented"        # the board vented on its own otherwise (an e-stop, a local vent)
    BOARD_REFUSED = "board_refused"      # the board refused a frame (ERROR frame)
    LINK_DOWN = "link_down"              # no connection to the board (device gone, handshake failed)
    LINK_SILENT = "link_silent"          # connected, but no state frame for longer than the link timeout
    LINK_DROPS = "link_drops"            # frames dropped on the link (CRC, framing), either direction
    SLOW = "slow"                        # a chamber off its setpoint for longer than settle_timeout
    REJECTED = "rejected"                # the driver rejected a command whole
    VENTED_WATCHDOG = "vented_watchdog"  # the driver's watchdog vented (no command for command_timeout)
    VENTED_REQUEST = "vented_request"    # vented by a vent command, the vent service or shutdown
    VENTED_LINK = "vented_link"          # vented because the link to the board was lost
    FOREIGN_SOURCE = "foreign_source"    # a command from a source other than the board's owner, refused
    VENTED_BOARD = "vented_board"        # vented because the board vented by itself or started a new session
    UNKNOWN = "unknown"                  # a fault its sender did not type (a text without a code)


# The codes that say the board is vented (by the driver or by itself): what a planner reports as the reason.
VENT_CODES = frozenset({FaultCode.VENTED_WATCHDOG, FaultCode.VENTED_REQUEST, FaultCode.VENTED_LINK,
                        FaultCode.VENTED_BOARD, FaultCode.BOARD_WATCHDOG, FaultCode.OVERPRESSURE,
                        FaultCode.BOARD_VENTED})


class Level(enum.IntEnum):
    OK = 0
    WARN = 1
    ERROR = 2


_ERROR = {FaultCode.STUCK, FaultCode.SENSOR, FaultCode.OVERPRESSURE, FaultCode.BOARD_WATCHDOG,
          FaultCode.BOARD_VENTED, FaultCode.LINK_DOWN, FaultCode.LINK_SILENT, FaultCode.VENTED_WATCHDOG,
          FaultCode.VENTED_LINK, FaultCode.VENTED_BOARD, FaultCode.FOREIGN_SOURCE}
_WARN = {FaultCode.SLOW, FaultCode.LEAK, FaultCode.LINK_DROPS, FaultCode.BOARD_REFUSED, FaultCode.SUPPLY}


class Fault(str):
    """A typed fault that is also its sentence (so it goes into ``valve_state.faults`` as it is)."""

    code: FaultCode
    channel: str              # scene channel name, '' for the board or the link

    def __new__(cls, code: FaultCode, text: str, channel: str = ""):
        self = super().__new__(cls, text)
        self.code = code
        self.channel = channel
        return self

    @property
    def text(self) -> str:
        return str.__str__(self)

    def __repr__(self) -> str:
        return f"Fault({self.code.name}, {self.text!r})"


def diagnostic_level(faults: Iterable[Fault], rejected_since_last: int = 0) -> Level:
    """The /diagnostics level of a set of active faults; a rejection counts until the next diagnostic."""
    codes = {f.code for f in faults}
    if rejected_since_last > 0 or codes & _ERROR:
        return Level.ERROR
    if codes & _WARN:
        return Level.WARN
    return Level.OK


def diagnostic_message(faults: Sequence[Fault], idle: bool) -> str:
    if faults:
        return "; ".join(f.text for f in faults)
    return "OK (idle: vented until the first command)" if idle else "OK"


@dataclass
class SettleMonitor:
    """Chambers further than ``tolerance`` (Pa) from their setpoint for longer than ``timeout`` (s)."""

    timeout: float
    tolerance: float
    _since: dict[str, float] = field(default_factory=dict)

    def update(self, now: float, names: Sequence[str], setpoints: Sequence[float],
               measured: Sequence[float]) -> list[Fault]:
        out = []
        for name, setpoint, value in zip(names, setpoints, measured):
            if abs(value - setpoint) > self.tolerance:
                since = self._since.setdefault(name, now)
                if now - since > self.timeout:
                    out.append(Fault(FaultCode.SLOW, f"slow: chamber {name} at {value:.0f} Pa, setpoint "
                                                     f"{setpoint:.0f} Pa for {now - since:.1f} s", name))
            else:
                self._since.pop(name, None)
        return out

    def reset(self) -> None:
        self._since.clear()


def vent_fault(reason, command_timeout: float) -> Fault | None:
    """The fault a vent shows while it lasts (None: the idle start, or not vented).

    ``reason`` is a :class:`jam_controller.command_gate.VentReason` (or None)."""
    value = getattr(reason, "value", reason)
    if value is None or value == "start-up":
        return None
    if value == "release":
        return Fault(FaultCode.VENTED_REQUEST, f"vented: released by its owner, {command_timeout:g} s later (until a "
                                               f"new command)")
    if value == "watchdog":
        return Fault(FaultCode.VENTED_WATCHDOG, f"vented: no valid command for more than {command_timeout:g} s")
    if value == "link":
        return Fault(FaultCode.VENTED_LINK, "vented: the board link was lost (until a new command; a heartbeat "
                                            "of the last one does not apply it again)")
    if value == "board":
        return Fault(FaultCode.VENTED_BOARD, "vented: the board vented by itself or started a new session (until a "
                                             "new command; a heartbeat of the last one does not apply it again)")
    return Fault(FaultCode.VENTED_REQUEST, f"vented: by {value} (until a new command)")


# s: a rejection stays among the active faults this long after the last one: long enough for every reader
# of valve_state (and the 1 Hz diagnostics, which count rejections separately) to see it, short enough that
# a cause that is gone (a link that came back, a sender that stopped) does not keep the driver red.
REJECTION_SHOWN = 1.0


def rejection_fault(text: str, code: FaultCode = FaultCode.REJECTED) -> Fault:
    return Fault(code, text)


# characters: a rejection's reason as logged and published in valve_state.faults. A malformed command
# can carry 100 kB names; echoing them at 100 Hz in every state and in every log line is a burden that a
# flood of such commands turns into a stall (the heartbeats then wait behind it).
REASON_CHARS = 300


def clipped(text: str, limit: int = REASON_CHARS) -> str:
    """``text``, or its first ``limit`` characters and how long it was."""
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... ({len(text)} characters in all)"


class RejectionLog:
    """Which rejections to log: the first, then at most one per ``period`` s, saying how many were not
    logged in between (diagnostics count every one). A burst of bad commands must not stall the driver
    on its own log."""

    def __init__(self, period: float = 1.0):
        self.period = period
        self._last: float | None = None
        self._unlogged = 0

    def line(self, text: str, now: float) -> str | None:
        """The line to log for this rejection at ``now`` (s, monotonic), or None."""
        if self._last is not None and now - self._last < self.period:
            self._unlogged += 1
            return None
        more = f" ({self._unlogged} more rejected since the last line)" if self._unlogged else ""
        self._last, self._unlogged = now, 0
        return text + more
