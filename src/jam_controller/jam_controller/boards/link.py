"""What the host side of any framed board link shares (pure): the board-clock -> host-clock map,
the capability check against the scene, the resolution the host compares within, whole-command
acknowledgement (every field sent against the state), the board's own vents, and State frame ->
BoardReading."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

from ..faults import Fault, FaultCode
from . import protocol as p
from .base import BoardReading
from .channels import SUPPLY_SENSOR, Calibration, ChannelMap

__all__ = ["BoardClock", "ChannelLayout", "SentCommand", "V1_RESOLUTION_FRACTION", "board_vent", "check_capabilities",
           "command_differences", "reading_from_state", "resolution_of"]

# 1: a version 1 board declares no resolution; the host then accepts a setpoint within this fraction of
# pressure_max_pa and a vacuum level within this fraction of |vacuum_min_pa| (150 Pa at 15 kPa).
V1_RESOLUTION_FRACTION = 0.01


class BoardClock:
    """Board time (uint32 us, wrapping) -> host time (s): offset = the smallest (receive - board time)
    seen (the frame with the least transit delay), allowed to drift up by 200 ppm."""

    DRIFT = 2e-4

    def __init__(self):
        self._last_raw: int | None = None
        self._wraps = 0
        self._offset: float | None = None
        self._last_rx = 0.0

    def stamp(self, board_time_us: int, received: float) -> float:
        if self._last_raw is not None and board_time_us < self._last_raw and self._last_raw - board_time_us > 2 ** 31:
            self._wraps += 1
        self._last_raw = board_time_us
        board = (board_time_us + self._wraps * 2 ** 32) * 1e-6
        candidate = received - board
        if self._offset is None:
            self._offset = candidate
        else:
            self._offset = min(candidate, self._offset + self.DRIFT * max(received - self._last_rx, 0.0))
        self._last_rx = received
        return board + self._offset


@dataclass(frozen=True)
class ChannelLayout:
    """Where each scene channel is in the board's index order."""

    fiber_index: tuple[int, ...]      # scene fiber i -> board fiber index
    chamber_index: tuple[int, ...]    # scene chamber i -> board chamber index


def check_capabilities(caps: p.Capabilities, *, fibers: Sequence[str], chambers: Sequence[str], channel_map: ChannelMap,
                       pressure_max: float, vacuum_pressure: float, state_rate: int, watchdog_ms: int) -> ChannelLayout:
    """The board against the scene; ValueError with one sentence naming every difference."""
    problems = []
    want_f = [channel_map.board_name(n) for n in fibers]
    want_c = [channel_map.board_name(n) for n in chambers]
    if sorted(want_f) != sorted(caps.fibers):
        problems.append(f"fibers: the scene needs {len(want_f)} {want_f}, the board has {len(caps.fibers)} "
                        f"{list(caps.fibers)}")
    if sorted(want_c) != sorted(caps.chambers):
        problems.append(f"chambers: the scene needs {len(want_c)} {want_c}, the board has {len(caps.chambers)} "
                        f"{list(caps.chambers)}")
    if caps.pressure_max_pa < pressure_max:
        problems.append(f"the board's safe maximum {caps.pressure_max_pa} Pa is below the scene's pressure_max "
                        f"{pressure_max:.0f} Pa")
    if not caps.vacuum_min_pa <= vacuum_pressure <= caps.vacuum_max_pa:
        problems.append(f"the scene's vacuum_pressure {vacuum_pressure:.0f} Pa is outside the board's range "
                        f"[{caps.vacuum_min_pa}, {caps.vacuum_max_pa}] Pa")
    if caps.max_state_rate < state_rate:
        problems.append(f"state rate {state_rate} Hz asked, the board streams at most {caps.max_state_rate} Hz")
    if caps.min_watchdog_ms > watchdog_ms:
        problems.append(f"board watchdog {watchdog_ms} ms asked, the board's shortest is {caps.min_watchdog_ms} ms")
    if problems:
        raise ValueError(f"board {caps.board!r} does not match the scene: " + "; ".join(problems))
    return ChannelLayout(tuple(caps.fibers.index(n) for n in want_f), tuple(caps.chambers.index(n) for n in want_c))


def resolution_of(caps: p.Capabilities) -> tuple[float, float]:
    """(setpoint, vacuum level) resolution in Pa the host compares within: the board's own (version 2),
    or the stated fallback of a version 1 board (V1_RESOLUTION_FRACTION of its range)."""
    if caps.pressure_resolution_pa is None or caps.vacuum_resolution_pa is None:
        return (V1_RESOLUTION_FRACTION * caps.pressure_max_pa, V1_RESOLUTION_FRACTION * abs(caps.vacuum_min_pa))
    return float(caps.pressure_resolution_pa), float(caps.vacuum_resolution_pa)


@dataclass(frozen=True)
class SentCommand:
    """Every field of one command as the host sent it, in the board's channel indices."""

    sequence: int
    fibers: tuple[tuple[int, bool], ...]        # (board fiber index, True: to vacuum)
    vacuum_pa: int                              # Pa gauge, < 0: the level asked; 0: keep the level
    setpoints: tuple[tuple[int, int], ...]      # (board chamber index, setpoint Pa gauge)


def command_differences(sent: SentCommand, state: p.State, resolution: tuple[float, float]) -> list[str]:
    """What a state that acknowledges ``sent.sequence`` does not hold of it (empty: held whole): each
    fiber valve exactly, the vacuum level and each setpoint within the resolution (Pa)."""
    out = []
    for index, on in sent.fibers:
        if bool(state.fibers[index][0] & p.ChannelFlag.OPEN) != on:
            out.append(f"fiber {index} {'vented' if on else 'to vacuum'}, sent {'to vacuum' if on else 'vented'}")
    if sent.vacuum_pa < 0 and abs(state.vacuum_setpoint_pa - sent.vacuum_pa) > resolution[1]:
        out.append(f"vacuum level {state.vacuum_setpoint_pa} Pa, sent {sent.vacuum_pa} Pa (resolution "
                   f"{resolution[1]:g} Pa)")
    for index, setpoint in sent.setpoints:
        if abs(state.chambers[index][1] - setpoint) > resolution[0]:
            out.append(f"chamber {index} setpoint {state.chambers[index][1]} Pa, sent {setpoint} Pa (resolution "
                       f"{resolution[0]:g} Pa)")
    return out


def board_vent(state: p.State, last_set: int | None) -> FaultCode | None:
    """The board vented by itself while holding the host's command: its state says VENTED and
    acknowledges ``last_set``, the sequence of the last frame the host sent on this session when that
    was a SET (None: a VENT, or nothing yet). The code says why: its watchdog, its over-pressure
    cut-out, or BOARD_VENTED (an e-stop, a local vent: VENTED alone)."""
    if last_set is None or not state.flags & p.BoardFlag.VENTED or state.acked_sequence != last_set:
        return None
    if state.flags & p.BoardFlag.WATCHDOG:
        return FaultCode.BOARD_WATCHDOG
    if state.flags & p.BoardFlag.OVERPRESSURE:
        return FaultCode.OVERPRESSURE
    return FaultCode.BOARD_VENTED


def _channel_faults(names: Sequence[str], flags: Sequence[int], kind: str) -> list[Fault]:
    out = []
    for name, f in zip(names, flags):
        if f & p.ChannelFlag.STUCK:
            out.append(Fault(FaultCode.STUCK, f"{'valve' if kind == 'fiber' else 'regulator'} {name} stuck "
                                              f"(board report)", name))
        if f & p.ChannelFlag.LEAK:
            out.append(Fault(FaultCode.LEAK, f"leak on {name} (board report)", name))
        if f & p.ChannelFlag.SENSOR_FAULT:
            out.append(Fault(FaultCode.SENSOR, f"sensor of {name} out of range (board report)", name))
    return out


_BOARD_FLAG_FAULTS = [
    (p.BoardFlag.WATCHDOG, FaultCode.BOARD_WATCHDOG, "board watchdog: the board vented on its own (host silent)"),
    (p.BoardFlag.OVERPRESSURE, FaultCode.OVERPRESSURE, "overpressure: the board's own limit tripped (it vented)"),
    (p.BoardFlag.SUPPLY_LOW, FaultCode.SUPPLY, "supply: vacuum or air supply out of range (board report)"),
    (p.BoardFlag.SENSOR_FAULT, FaultCode.SENSOR, "sensor fault (board report)"),
    (p.BoardFlag.RX_OVERFLOW, FaultCode.LINK_DROPS, "the board's receive buffer overflowed"),
]


def reading_from_state(state: p.State, layout: ChannelLayout, *, fibers: Sequence[str], chambers: Sequence[str],
                       calibration: Calibration, stamp: float, session: int,
                       extra_faults: Sequence[Fault] = (), acked_sequence: int | None = None,
                       vented_by_board: FaultCode | None = None) -> BoardReading:
    """``acked_sequence``: what the host reports acknowledged (its whole-command check; None: the
    state's); ``vented_by_board``: :func:`board_vent` of this state."""
    f_flags = [state.fibers[i][0] for i in layout.fiber_index]
    c_flags = [state.chambers[i][0] for i in layout.chamber_index]
    faults = [Fault(code, text) for bit, code, text in _BOARD_FLAG_FAULTS if state.flags & bit]
    if vented_by_board == FaultCode.BOARD_VENTED:
        faults.append(Fault(FaultCode.BOARD_VENTED, "board vented on its own: VENTED while it held the host's "
                                                    "command, no VENT sent (an e-stop, a local vent)"))
    faults += _channel_faults(fibers, f_flags, "fiber") + _channel_faults(chambers, c_flags, "chamber")
    faults += list(extra_faults)
    return BoardReading(
        time=state.board_time_us * 1e-6,
        fiber_open=tuple(bool(f & p.ChannelFlag.OPEN) for f in f_flags),
        fiber_pressure=tuple(calibration(n, float(state.fibers[i][1])) for n, i in zip(fibers, layout.fiber_index)),
        chamber_setpoint=tuple(float(state.chambers[i][1]) for i in layout.chamber_index),
        chamber_pressure=tuple(calibration(n, float(state.chambers[i][2])) for n, i in zip(chambers, layout.chamber_index)),
        supply_vacuum=calibration(SUPPLY_SENSOR, float(state.supply_vacuum_pa)),
        faults=tuple(faults), stamp=stamp,
        acked_sequence=state.acked_sequence if acked_sequence is None else acked_sequence, connected=True,
        session=session, board_vent=vented_by_board)


def placeholder_reading(fibers: Sequence[str], chambers: Sequence[str], fault: Fault, session: int,
                        clock: Callable[[], float]) -> BoardReading:
    """No measurement yet (or the link down before the first): zeros, the link fault, not connected."""
    return BoardReading(time=0.0, fiber_open=(False,) * len(fibers), fiber_pressure=(0.0,) * len(fibers),
                        chamber_setpoint=(0.0,) * len(chambers), chamber_pressure=(0.0,) * len(chambers),
                        supply_vacuum=0.0, faults=(fault,), stamp=clock(), acked_sequence=0, connected=False,
                        session=session)


def reading_with_link_fault(last: BoardReading, fault: Fault, *, connected: bool, session: int,
                            stamp: float | None, acked_sequence: int | None) -> BoardReading:
    """The last measurement with a link fault: down (only that fault) or silent (added to the others)."""
    if connected:
        faults = tuple(f for f in last.faults if getattr(f, "code", None) != fault.code) + (fault,)
    else:
        faults = (fault,)
    return BoardReading(time=last.time, fiber_open=last.fiber_open, fiber_pressure=last.fiber_pressure,
                        chamber_setpoint=last.chamber_setpoint, chamber_pressure=last.chamber_pressure,
                        supply_vacuum=last.supply_vacuum, faults=faults, stamp=stamp,
                        acked_sequence=acked_sequence, connected=connected, session=session)


def start_and_wait(board, target: Callable[[], None], name: str, no_answer: Callable[[], str]) -> None:
    """Start a board's I/O thread and wait until it is connected (``board._connected``), fatal
    (``board._fatal``) or ``board.connect_timeout`` passed; then ConfigurationError with the reason."""
    import threading
    import time

    from jam_model.node_tools import ConfigurationError

    board._thread = threading.Thread(target=target, name=name, daemon=True)
    board._thread.start()
    deadline = time.monotonic() + board.connect_timeout
    while time.monotonic() < deadline and not board._fatal:
        if board._connected:
            return
        time.sleep(0.01)
    problem = board._fatal or no_answer()
    board.close()
    raise ConfigurationError(problem)
