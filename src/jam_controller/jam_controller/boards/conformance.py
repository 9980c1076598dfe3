"""The conformance kit: the checks of docs/valve-board-protocol.md ("Conformance") run host-side
against a board on a serial port, each with its outcome and the reason (no ROS).

:func:`run_checks` drives a :class:`Line` (a port: ``read(timeout) -> bytes`` and ``write``) and
returns one :class:`Result` per check, in order; :func:`table` prints them as a Markdown table a
lab can attach to a firmware release. The ``board_conformance`` executable is the shell.

The checks send only what the spec allows a host to send, at most 60 % of the board's declared
safe maximum and the middle of its vacuum range: an actuator on the board is moved, so run it on a
bench with the outputs free to vent.
"""

from __future__ import annotations

import os
import select
import time
from dataclasses import dataclass, field
from typing import Callable

from . import protocol as p

__all__ = ["ANSWER_TIME", "RATE_TOLERANCE", "Line", "Result", "run_checks", "table"]

ANSWER_TIME = 0.5        # s: a frame's effect (a STATE showing it) or its ERROR comes within this
RATE_TOLERANCE = 0.10    # 1: the STATE rate, by the board's own clock, within this fraction of the asked one
WATCHDOG_EARLY = 0.9     # 1: the board's watchdog vents no sooner than this fraction of the period
WATCHDOG_LATE = 0.5      # s: and no later than this after the period
WORK_WATCHDOG_MS = 300   # ms: the watchdog of the kit's working session (or the board's shortest, if longer)


@dataclass(frozen=True)
class Result:
    name: str
    outcome: str          # "pass", "fail" or "n/a" (the board does not have what the check needs)
    detail: str = ""


@dataclass(frozen=True)
class Received:
    time: float           # s, time.monotonic() when read
    version: int          # the frame's version byte
    frame: object


class Line:
    """The kit's end of the link: writes frames, reads them with their receive times (and version bytes)."""

    def __init__(self, port):
        self.port = port
        self.log: list[Received] = []
        self._buffer = bytearray()
        self.dropped = 0
        self.last_tx = time.monotonic()

    def send(self, frame, version: int | None = None) -> None:
        self.write(p.encode(frame, version))

    def write(self, data: bytes) -> None:
        self.port.write(data)
        self.last_tx = time.monotonic()

    def pump(self, timeout: float) -> None:
        """Read what arrives within ``timeout`` s (at least one read)."""
        data = self.port.read(timeout)
        now = time.monotonic()
        if not data:
            return
        parts = (bytes(self._buffer) + data).split(b"\x00")
        self._buffer = bytearray(parts.pop())
        for encoded in parts:
            if not encoded:
                continue
            try:
                payload = p.cobs_decode(encoded)
                self.log.append(Received(now, payload[0], p.decode_payload(payload, errors_of_any_version=True)))
            except (p.ProtocolError, IndexError):
                self.dropped += 1

    def mark(self) -> int:
        return len(self.log)

    def since(self, mark: int, kind=None) -> list[Received]:
        return [r for r in self.log[mark:] if kind is None or isinstance(r.frame, kind)]

    def wait(self, predicate: Callable[[Received], bool], timeout: float, mark: int | None = None) -> Received | None:
        """The first frame from ``mark`` on (default: now) for which ``predicate`` holds, within ``timeout`` s."""
        start = self.mark() if mark is None else mark
        deadline = time.monotonic() + timeout
        checked = start
        while True:
            for r in self.log[checked:]:
                if predicate(r):
                    return r
            checked = len(self.log)
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self.pump(min(left, 0.02))

    def listen(self, duration: float) -> None:
        deadline = time.monotonic() + duration
        while time.monotonic() < deadline:
            self.pump(min(deadline - time.monotonic(), 0.02))


class SerialPort:
    """A pyserial port as the kit reads it (select on its descriptor)."""

    def __init__(self, path: str, baud: int = 921600):
        import serial as pyserial

        self._port = pyserial.Serial(path, baud, timeout=0, write_timeout=1.0)
        self._port.reset_input_buffer()

    def read(self, timeout: float) -> bytes:
        fd = self._port.fileno()
        ready, _, _ = select.select([fd], [], [], max(timeout, 0.0))
        if not ready:
            return b""
        data = os.read(fd, 65536)
        if not data:
            raise OSError("device disconnected")
        return data

    def write(self, data: bytes) -> None:
        self._port.write(data)
        self._port.flush()

    def close(self) -> None:
        self._port.close()


# ---------------------------------------------------------------------------------------- the checks
def _flags(value: int) -> str:
    names = [f.name for f in p.BoardFlag if value & f]
    return "|".join(names) if names else "none"


def _vented_outputs(state: p.State) -> bool:
    return all(not f & p.ChannelFlag.OPEN for f, _ in state.fibers) and all(sp == 0 for _, sp, _ in state.chambers)


@dataclass
class _Run:
    line: Line
    seconds: float
    results: list[Result] = field(default_factory=list)
    caps: p.Capabilities | None = None
    version: int = p.VERSION
    watchdog_ms: int = WORK_WATCHDOG_MS
    sequence: int = 100
    held: p.State | None = None                 # the state after the last command the kit had applied
    unexpected: list[str] = field(default_factory=list)   # ERRORs nobody asked for (NOT_READY mid-session, ...)
    session_mark: int | None = None             # the log's index when the kit's first session began

    # ---------------------------------------------------------------- helpers
    def add(self, name: str, ok: bool | None, detail: str = "") -> bool:
        outcome = "n/a" if ok is None else ("pass" if ok else "fail")
        if ok is False and self.session_mark is not None:
            self.line.listen(0.05)                  # an ERROR on its way still counts
            self._note_errors(self.session_mark)
        if ok is False and self.unexpected:
            detail += f" (meanwhile the board answered {'; '.join(sorted(set(self.unexpected)))})"
        self.results.append(Result(name, outcome, detail))
        return bool(ok)

    def next_sequence(self) -> int:
        self.sequence += 1
        return self.sequence

    def send(self, frame) -> int:
        mark = self.line.mark()
        self.line.send(frame, frame.version if isinstance(frame, p.Hello) else self.version)
        return mark

    def state_where(self, predicate, mark: int, timeout: float = ANSWER_TIME) -> p.State | None:
        r = self.line.wait(lambda r: isinstance(r.frame, p.State) and predicate(r.frame), timeout, mark)
        self._note_errors(mark)
        return None if r is None else r.frame

    def error_after(self, mark: int, timeout: float = ANSWER_TIME) -> p.Error | None:
        r = self.line.wait(lambda r: isinstance(r.frame, p.Error), timeout, mark)
        return None if r is None else r.frame

    def _note_errors(self, mark: int) -> None:
        start = mark if self.session_mark is None else max(mark, self.session_mark)
        for r in self.line.since(start, p.Error):
            if r.frame.code == p.ErrorCode.NOT_READY:
                self.unexpected.append("NOT_READY: it lost its session (a reboot?)")

    def last_state(self, mark: int = 0) -> p.State | None:
        states = self.line.since(mark, p.State)
        return states[-1].frame if states else None

    def hello(self, rate: int, watchdog_ms: int,
              version: int | None = None) -> tuple[p.Capabilities | None, p.Error | None, int]:
        """HELLO; (its CAPABILITIES, its ERROR, the mark before it)."""
        version = self.version if version is None else version
        mark = self.send(p.Hello(rate, watchdog_ms, version))
        r = self.line.wait(lambda r: isinstance(r.frame, (p.Capabilities, p.Error)), ANSWER_TIME, mark)
        if r is None:
            return None, None, mark
        if isinstance(r.frame, p.Error):
            return None, r.frame, mark
        return r.frame, None, mark

    def apply(self, *frames) -> tuple[int, p.State | None]:
        """Send the frames (one sequence) and wait for a state acknowledging it; (mark, that state)."""
        mark = self.line.mark()
        for frame in frames:
            self.line.send(frame, self.version)
        sequence = frames[-1].sequence
        return mark, self.state_where(lambda s: s.acked_sequence == sequence, mark)

    def feed(self, duration: float) -> int:
        """HEARTBEAT every watchdog/4 for ``duration`` s; returns the mark before."""
        mark = self.line.mark()
        deadline = time.monotonic() + duration
        while time.monotonic() < deadline:
            if time.monotonic() - self.line.last_tx >= self.watchdog_ms * 1e-3 / 4:
                self.line.send(p.Heartbeat(), self.version)
            self.line.pump(0.01)
        return mark

    # ---------------------------------------------------------------- levels the checks command
    def vacuum_level(self) -> int:
        caps = self.caps
        return int(round((caps.vacuum_min_pa + caps.vacuum_max_pa) / 2))

    def setpoint(self) -> int:
        return int(round(0.6 * self.caps.pressure_max_pa)) + 37      # odd: a board that quantizes shows it

    def resolution(self) -> tuple[float, float]:
        from .link import resolution_of

        return resolution_of(self.caps)


def _state_problems(run: _Run, state: p.State, fibers: dict[int, bool] | None, vacuum: int | None,
                    setpoints: dict[int, int] | None) -> list[str]:
    pres, vres = run.resolution()
    out = []
    for i, on in (fibers or {}).items():
        if bool(state.fibers[i][0] & p.ChannelFlag.OPEN) != on:
            out.append(f"fiber {i} {'not ' if on else ''}OPEN")
    if vacuum is not None and abs(state.vacuum_setpoint_pa - vacuum) > vres:
        out.append(f"vacuum level {state.vacuum_setpoint_pa} Pa for {vacuum} Pa asked (resolution {vres:g} Pa)")
    for i, sp in (setpoints or {}).items():
        if abs(state.chambers[i][1] - sp) > pres:
            out.append(f"chamber {i} setpoint {state.chambers[i][1]} Pa for {sp} Pa asked (declared resolution "
                       f"{pres:g} Pa)")
    return out


def _check_not_ready(run: _Run) -> None:
    line = run.line
    mark = line.mark()
    line.listen(0.3)
    if line.since(mark, p.State):
        run.add("NOT_READY before HELLO", None, "the board streams already (a session of an earlier host): "
                                                "power-cycle it to check this")
        return
    mark = run.send(p.Vent(7))
    error = run.error_after(mark)
    expected = p.Error(7, p.ErrorCode.NOT_READY, 0)
    run.add("NOT_READY before HELLO", error == expected,
            f"VENT 7 before any HELLO answered {error}" if error != expected else "ERROR NOT_READY, sequence 7")


def _check_handshake(run: _Run) -> bool:
    caps, error, mark = run.hello(100, 500, p.VERSION)
    if caps is None and error is None:
        run.version = 1
        caps, error, mark = run.hello(100, 500, 1)
        if caps is not None:
            run.add(f"handshake (version {p.VERSION})", False, "no answer to a version 2 HELLO; a version 1 "
                                                               "HELLO is answered: a version 1 board")
    if error is not None:
        run.add(f"handshake (version {p.VERSION})", False, f"HELLO 100 Hz, 500 ms answered with {error}, no "
                                                           f"CAPABILITIES")
        return False
    if caps is None:
        run.add(f"handshake (version {p.VERSION})", False, f"no CAPABILITIES within {ANSWER_TIME:g} s of a HELLO "
                                                           f"(version 2 or 1)")
        return False
    run.caps = caps
    run.session_mark = mark
    answer = next(r for r in run.line.since(mark, p.Capabilities))
    if run.version == p.VERSION:
        ok = caps.version == p.VERSION and answer.version == p.VERSION
        run.add(f"handshake (version {p.VERSION})", ok,
                f"CAPABILITIES of {caps.board!r}: {len(caps.fibers)} fibers, {len(caps.chambers)} chambers, "
                f"[0, {caps.pressure_max_pa}] Pa, vacuum [{caps.vacuum_min_pa}, {caps.vacuum_max_pa}] Pa, "
                f"resolutions {caps.pressure_resolution_pa} / {caps.vacuum_resolution_pa} Pa, up to "
                f"{caps.max_state_rate} Hz, watchdog >= {caps.min_watchdog_ms} ms" if ok else
                f"CAPABILITIES of layout version {caps.version} framed in version {answer.version}")
    state = run.state_where(lambda s: True, mark)
    problems = []
    if state is None:
        problems.append(f"no STATE within {ANSWER_TIME:g} s of CAPABILITIES")
    else:
        if (len(state.fibers), len(state.chambers)) != (len(caps.fibers), len(caps.chambers)):
            problems.append(f"{len(state.fibers)} fibers, {len(state.chambers)} chambers in STATE")
        if state.acked_sequence != 0:
            problems.append(f"acked_sequence {state.acked_sequence}")
        if state.flags & (p.BoardFlag.VENTED | p.BoardFlag.WATCHDOG | p.BoardFlag.OVERPRESSURE) != p.BoardFlag.VENTED:
            problems.append(f"flags {_flags(state.flags)}")
        if not _vented_outputs(state):
            problems.append("outputs not vented")
    run.add("initial state after HELLO", not problems, "; ".join(problems) or "acked 0, VENTED, every output vented")
    return state is not None


def _check_rate(run: _Run, rate: int) -> None:
    caps, error, mark = run.hello(rate, run.watchdog_ms)
    name = f"STATE at {rate} Hz"
    if caps is None:
        run.add(name, False, f"HELLO at {rate} Hz answered with {error}" if error else "no CAPABILITIES")
        return
    run.feed(run.seconds)
    states = [r.frame for r in run.line.since(mark, p.State)]
    if len(states) < 3:
        run.add(name, False, f"{len(states)} STATE frames in {run.seconds:g} s")
        return
    span = ((states[-1].board_time_us - states[0].board_time_us) & 0xFFFFFFFF) * 1e-6
    measured = (len(states) - 1) / span if span > 0 else float("inf")
    gaps = sum(((b.counter - a.counter) & 0xFFFF) != 1 for a, b in zip(states, states[1:]))
    ok = abs(measured - rate) <= RATE_TOLERANCE * rate and gaps == 0
    run.add(name, ok, f"{measured:.1f} Hz by the board's clock over {len(states)} frames, {gaps} counter gaps "
                      f"(within {RATE_TOLERANCE:.0%}, no gaps)")


def _check_commands(run: _Run) -> bool:
    caps = run.caps
    nf, nc = len(caps.fibers), len(caps.chambers)
    level, setpoint = run.vacuum_level(), run.setpoint()
    run.hello(min(100, caps.max_state_rate), run.watchdog_ms)
    # SET_FIBERS: every fiber to vacuum at the middle of the range
    seq = run.next_sequence()
    fibers = {i: True for i in range(nf)}
    _, state = run.apply(p.SetFibers(seq, level, tuple(fibers.items())))
    if state is None:
        run.add("SET_FIBERS applied", False, f"no STATE acknowledged sequence {seq} within {ANSWER_TIME:g} s")
        return False
    problems = _state_problems(run, state, fibers, level, None)
    if state.flags & p.BoardFlag.VENTED:
        problems.append("still VENTED")
    run.add("SET_FIBERS applied", not problems, "; ".join(problems) or
            f"{nf} fibers OPEN at {state.vacuum_setpoint_pa} Pa in the first STATE acknowledging {seq}")
    # SET_CHAMBERS: the fibers keep their state
    seq = run.next_sequence()
    setpoints = {i: setpoint for i in range(nc)}
    _, state = run.apply(p.SetChambers(seq, tuple(setpoints.items())))
    if state is None:
        run.add("SET_CHAMBERS applied", False, f"no STATE acknowledged sequence {seq} within {ANSWER_TIME:g} s")
        return False
    problems = _state_problems(run, state, fibers, level, setpoints)
    problems += [f"chamber {i} not OPEN (regulating)" for i in range(nc)
                 if not state.chambers[i][0] & p.ChannelFlag.OPEN]
    run.add("SET_CHAMBERS applied", not problems, "; ".join(problems) or
            f"{nc} setpoints of {setpoint} Pa held as {[c[1] for c in state.chambers]} Pa, fibers kept")
    # SET_FIBERS with vacuum 0 and no fibers: keeps the level (what the host sends with a chamber-only command)
    seq = run.next_sequence()
    _, state = run.apply(p.SetFibers(seq, 0, ()))
    problems = ["no STATE acknowledged it"] if state is None else _state_problems(run, state, fibers, level, setpoints)
    run.add("SET_FIBERS with vacuum 0 keeps the level", not problems, "; ".join(problems) or
            "level and outputs unchanged")
    # a command as the host sends it: SET_CHAMBERS then SET_FIBERS, one sequence, acknowledged whole
    seq = run.next_sequence()
    fibers = {i: i % 2 == 0 for i in range(nf)}
    setpoints = {i: setpoint // 2 for i in range(nc)}
    mark, state = run.apply(*([p.SetChambers(seq, tuple(setpoints.items()))] if nc else []),
                            p.SetFibers(seq, level, tuple(fibers.items())))
    whole = run.state_where(lambda s: s.acked_sequence == seq and not _state_problems(run, s, fibers, level,
                                                                                        setpoints), mark)
    run.add("whole command acknowledged", whole is not None,
            f"sequence {seq} held whole" if whole else
            (f"no STATE acknowledged {seq}" if state is None else
             "; ".join(_state_problems(run, run.last_state(mark), fibers, level, setpoints))))
    run.held = whole
    return whole is not None


def _check_heartbeat(run: _Run) -> None:
    held = run.held
    duration = max(3 * run.watchdog_ms * 1e-3, run.seconds)
    mark = run.feed(duration)
    states = [r.frame for r in run.line.since(mark, p.State)]
    errors = [r.frame for r in run.line.since(mark, p.Error)]
    bad = [s for s in states if s.acked_sequence != held.acked_sequence or s.flags & p.BoardFlag.VENTED
           or [c[1] for c in s.chambers] != [c[1] for c in held.chambers]]
    ok = bool(states) and not errors and not bad
    detail = (f"{len(states)} STATE frames over {duration:g} s of HEARTBEAT, the command held" if ok else
              f"ERROR {errors[0]}" if errors else "no STATE" if not states else
              f"the board let go of the command while fed: acked {bad[0].acked_sequence}, flags {_flags(bad[0].flags)}")
    run.add("HEARTBEAT feeds the watchdog", ok, detail)


def _check_refusals(run: _Run) -> None:
    caps = run.caps
    nf, nc = len(caps.fibers), len(caps.chambers)
    held = run.held

    def refused(name: str, frame, expected: p.Error, raw: bytes | None = None, version: int | None = None) -> None:
        before = run.last_state()
        mark = run.line.mark()
        if raw is not None:
            run.line.write(raw)
        else:
            run.line.send(frame, run.version if version is None else version)
        error = run.error_after(mark)
        after = run.state_where(lambda s: True, run.line.mark())
        problems = []
        if error != expected:
            problems.append(f"answered {error}, expected {expected}")
        if after is None:
            problems.append("no STATE after it (the session did not go on)")
        elif before is not None and (after.acked_sequence != before.acked_sequence or
                                     [c[1] for c in after.chambers] != [c[1] for c in before.chambers] or
                                     after.vacuum_setpoint_pa != before.vacuum_setpoint_pa or
                                     after.flags & p.BoardFlag.VENTED != before.flags & p.BoardFlag.VENTED):
            problems.append("something of it was applied (acked, setpoints, level or VENTED changed)")
        run.add(name, not problems, "; ".join(problems) or f"ERROR {p.ErrorCode(expected.code).name} detail "
                                                          f"{expected.detail}, nothing applied")

    if nc:
        seq = run.next_sequence()
        refused("refuse a setpoint above pressure_max", p.SetChambers(seq, ((0, caps.pressure_max_pa + 1),)),
                p.Error(seq, p.ErrorCode.OUT_OF_RANGE, 0))
    if nf < p.MAX_CHANNELS:
        seq = run.next_sequence()
        refused("refuse an unknown fiber", p.SetFibers(seq, 0, ((nf, True),)),
                p.Error(seq, p.ErrorCode.BAD_CHANNEL, nf))
    if nc < p.MAX_CHANNELS:
        seq = run.next_sequence()
        refused("refuse an unknown chamber", p.SetChambers(seq, ((nc, 0),)), p.Error(seq, p.ErrorCode.BAD_CHANNEL, nc))
    if caps.vacuum_min_pa > -(2 ** 31):
        seq = run.next_sequence()
        refused("refuse a vacuum level outside the range", p.SetFibers(seq, caps.vacuum_min_pa - 1, ()),
                p.Error(seq, p.ErrorCode.OUT_OF_RANGE, p.DETAIL_NONE))
    refused("refuse a board-to-host frame", held, p.Error(0, p.ErrorCode.UNKNOWN_TYPE, int(p.FrameType.STATE)))
    newest = caps.version
    refused("refuse a HELLO of another version", p.Hello(100, run.watchdog_ms, 9),
            p.Error(0, p.ErrorCode.UNSUPPORTED_VERSION, newest), version=9)
    answer = [r for r in run.line.log if isinstance(r.frame, p.Error)
              and r.frame.code == p.ErrorCode.UNSUPPORTED_VERSION][-1:]
    if answer and answer[0].version != 9:
        run.add("UNSUPPORTED_VERSION framed in the HELLO's version", False, f"framed in version {answer[0].version}")
    if caps.max_state_rate < p.MAX_STATE_RATE:
        refused("refuse a HELLO above max_state_rate", p.Hello(caps.max_state_rate + 1, run.watchdog_ms, run.version),
                p.Error(0, p.ErrorCode.OUT_OF_RANGE, p.HelloField.STATE_RATE if run.version >= 2 else p.DETAIL_NONE))
    else:
        run.add("refuse a HELLO above max_state_rate", None, f"max_state_rate is {p.MAX_STATE_RATE} Hz, the protocol's")
    if caps.min_watchdog_ms > p.WATCHDOG_RANGE[0]:
        refused("refuse a HELLO below min_watchdog_ms", p.Hello(100, caps.min_watchdog_ms - 1, run.version),
                p.Error(0, p.ErrorCode.OUT_OF_RANGE, p.HelloField.WATCHDOG if run.version >= 2 else p.DETAIL_NONE))
    else:
        run.add("refuse a HELLO below min_watchdog_ms", None, f"min_watchdog_ms is {p.WATCHDOG_RANGE[0]} ms, the "
                                                              f"protocol's")
    # three VENT frames with a broken CRC: counted in rx_dropped, nothing answered, nothing vented
    before = run.last_state()
    bad = bytearray(p.encode_payload(p.Vent(run.next_sequence()), run.version))
    bad[-1] ^= 0x5A
    mark = run.line.mark()
    run.line.write((p.cobs_encode(bytes(bad)) + b"\x00") * 3)
    after = run.state_where(lambda s: before is not None and s.rx_dropped >= min(before.rx_dropped + 3, 0xFFFF), mark)
    errors = run.line.since(mark, p.Error)
    ok = after is not None and not errors and not after.flags & p.BoardFlag.VENTED
    run.add("corrupted frames counted in rx_dropped", ok,
            f"rx_dropped {before.rx_dropped} -> {after.rx_dropped}, nothing answered or applied" if ok else
            f"answered {errors[0].frame}" if errors else
            "rx_dropped did not grow by 3" if after is None else "the board vented on a corrupted VENT")


def _check_vent_and_watchdog(run: _Run) -> None:
    seq = run.next_sequence()
    _, state = run.apply(p.Vent(seq))
    problems = ["no STATE acknowledged it"] if state is None else (
        ([] if state.flags & p.BoardFlag.VENTED else ["not VENTED"]) +
        ([] if _vented_outputs(state) else ["outputs not vented"]))
    run.add("VENT applied", not problems, "; ".join(problems) or f"VENTED, every output vented, acked {seq}")
    # pressurize again, then stay silent: the board vents on its watchdog and keeps streaming
    seq = run.next_sequence()
    _, state = run.apply(*([p.SetChambers(seq, tuple((i, run.setpoint()) for i in range(len(run.caps.chambers))))]
                           if run.caps.chambers else []),
                         p.SetFibers(seq, run.vacuum_level(), tuple((i, True) for i in range(len(run.caps.fibers)))))
    if state is None:
        run.add("board watchdog vents", False, f"no STATE acknowledged sequence {seq}")
        return
    silent_from = run.line.last_tx
    period = run.watchdog_ms * 1e-3
    mark = run.line.mark()
    vent = run.line.wait(lambda r: isinstance(r.frame, p.State) and r.frame.flags & p.BoardFlag.WATCHDOG,
                         period + WATCHDOG_LATE + ANSWER_TIME, mark)
    if vent is None:
        run.add("board watchdog vents", False, f"no WATCHDOG flag within {period + WATCHDOG_LATE:g} s of host silence")
        return
    after = vent.time - silent_from
    problems = []
    if after < WATCHDOG_EARLY * period:
        problems.append(f"vented {after * 1e3:.0f} ms after the last frame, before {WATCHDOG_EARLY:.0%} of the "
                        f"{run.watchdog_ms} ms watchdog")
    if after > period + WATCHDOG_LATE:
        problems.append(f"vented {after * 1e3:.0f} ms after the last frame")
    if not vent.frame.flags & p.BoardFlag.VENTED or not _vented_outputs(vent.frame):
        problems.append(f"flags {_flags(vent.frame.flags)}, outputs vented: {_vented_outputs(vent.frame)}")
    run.add("board watchdog vents", not problems, "; ".join(problems) or
            f"VENTED|WATCHDOG {after * 1e3:.0f} ms after the host's last frame ({run.watchdog_ms} ms watchdog)")
    mark = run.line.mark()
    run.line.listen(0.5)
    streamed = len(run.line.since(mark, p.State))
    rate = min(100, run.caps.max_state_rate)
    run.add("STATE streams on after a vent", streamed >= 0.5 * 0.5 * rate,
            f"{streamed} STATE frames in the 0.5 s after the watchdog vent (asked {rate} Hz)")
    seq = run.next_sequence()
    _, state = run.apply(p.SetFibers(seq, 0, ((0, False),)) if run.caps.fibers else p.SetChambers(seq, ((0, 0),)))
    ok = state is not None and not state.flags & (p.BoardFlag.WATCHDOG | p.BoardFlag.VENTED)
    run.add("a SET clears VENTED and WATCHDOG", ok, "cleared by the next applied SET" if ok else
            "no STATE acknowledged it" if state is None else f"flags {_flags(state.flags)}")


def _check_new_session(run: _Run) -> None:
    seq = run.next_sequence()
    run.apply(p.SetFibers(seq, run.vacuum_level(), tuple((i, True) for i in range(len(run.caps.fibers)))))
    caps, error, mark = run.hello(min(100, run.caps.max_state_rate), run.watchdog_ms)
    # The new session's first STATE follows its CAPABILITIES: a STATE already on the line when the HELLO
    # went out is the old session's.
    answered = next((i for i in range(mark, run.line.mark()) if run.line.log[i].frame is caps), mark)
    state = run.state_where(lambda s: True, answered + 1) if caps is not None else None
    problems = ["no CAPABILITIES" if error is None else f"answered {error}"] if caps is None else (
        ["no STATE"] if state is None else
        ([f"acked {state.acked_sequence}"] if state.acked_sequence else []) +
        ([] if state.flags & p.BoardFlag.VENTED and _vented_outputs(state) else ["not vented"]))
    run.add("a new HELLO mid-session vents and starts over", not problems, "; ".join(problems) or
            "CAPABILITIES again, acked 0, every output vented")


def _check_v1_host(run: _Run) -> None:
    if run.version < 2:
        return
    caps, error, mark = run.hello(min(100, run.caps.max_state_rate), run.watchdog_ms, 1)
    answer = run.line.since(mark, p.Capabilities)
    states = []
    if caps is not None:
        run.line.listen(0.1)
        states = run.line.since(mark, p.State)
    ok = caps is not None and caps.version == 1 and answer[0].version == 1 and states and \
        all(r.version == 1 for r in states)
    run.add("serves a version 1 host", ok, "CAPABILITIES and STATE in version 1" if ok else
            f"answered {error}" if error else "no CAPABILITIES" if caps is None else
            f"CAPABILITIES layout {caps.version} framed {answer[0].version}, STATE framed "
            f"{sorted({r.version for r in states})}")
    run.version = p.VERSION
    run.hello(min(100, run.caps.max_state_rate), run.watchdog_ms)


def _check_flags(run: _Run) -> None:
    states = [r.frame for r in run.line.log if isinstance(r.frame, p.State)]
    problems = []
    for s in states:
        if s.flags & p.BoardFlag.VENTED and not _vented_outputs(s):
            problems.append(f"VENTED with outputs on (acked {s.acked_sequence})")
        if s.flags & (p.BoardFlag.WATCHDOG | p.BoardFlag.OVERPRESSURE) and not s.flags & p.BoardFlag.VENTED:
            problems.append(f"{_flags(s.flags)} without VENTED")
        if s.flags & p.BoardFlag.OVERPRESSURE:
            problems.append(f"OVERPRESSURE at setpoints {[c[1] for c in s.chambers]} Pa, all within "
                            f"{run.caps.pressure_max_pa} Pa")
    seen = sorted({f.name for s in states for f in (p.BoardFlag.SUPPLY_LOW, p.BoardFlag.SENSOR_FAULT) if s.flags & f})
    unique = list(dict.fromkeys(problems))
    run.add("flags consistent with the outputs", not unique, "; ".join(unique[:3]) or
            f"{len(states)} STATE frames checked" + (f" (reported meanwhile: {', '.join(seen)})" if seen else ""))


def run_checks(line: Line, *, seconds: float = 1.0) -> list[Result]:
    """Every check, in order; the board is left vented (a VENT at the end)."""
    run = _Run(line, seconds)
    _check_not_ready(run)
    if not _check_handshake(run):
        run.add("the other checks", False, "not run: no session")
        return run.results
    caps = run.caps
    run.watchdog_ms = max(WORK_WATCHDOG_MS, caps.min_watchdog_ms)
    for rate in sorted({min(100, caps.max_state_rate), caps.max_state_rate}):
        _check_rate(run, rate)
    if _check_commands(run):
        _check_heartbeat(run)
        _check_refusals(run)
    else:
        run.add("HEARTBEAT and refusals", False, "not run: no command was held")
    _check_vent_and_watchdog(run)
    _check_new_session(run)
    _check_v1_host(run)
    _check_flags(run)
    line.send(p.Vent(run.next_sequence()), run.version)
    return run.results


def table(results: list[Result], header: str = "") -> str:
    """A Markdown table of the results, with a last line saying whether the board conforms."""
    failed = [r for r in results if r.outcome == "fail"]
    lines = [header, ""] if header else []
    lines += ["| check | result | detail |", "|---|---|---|"]
    lines += [f"| {r.name} | {r.outcome.upper() if r.outcome == 'fail' else r.outcome} | "
              f"{r.detail.replace('|', '/')} |" for r in results]
    lines += ["", f"{len(results) - len(failed)} of {len(results)} checks passed or not applicable; "
                  + ("the board conforms." if not failed else f"{len(failed)} failed: the board does not conform.")]
    return "\n".join(lines)
