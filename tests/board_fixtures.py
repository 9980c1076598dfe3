"""The device side of the host boards' links, in the test process, recording what the host sent.

- :class:`PtyBoard`: the valve board protocol's board side (``BoardCore`` on the simulated
  pneumatics) served on a pty by a thread of its own, as a firmware would; every frame the host
  wrote is decoded (the protocol's ``Decoder``) and kept in order with its receive time. Switches:
  ``deaf`` (frames from the host are recorded but not delivered, as a line that loses them),
  ``streaming`` (STATE frames on or off, the port kept), :meth:`silence_until_hello`,
  :meth:`unplug` / :meth:`plug` (the pty closed and its link removed, then a new pty at the link);
  the board's own misbehaviour through ``core`` (BoardCore's switches, under ``lock``) and its
  constructor arguments (versions, resolutions, quantize_pa, vacuum range).
- :class:`RecordingModbusDevice`: the simulated Modbus device, recording every write request it
  received (function code, address, values) in order, with ``hang`` (requests get no answer
  until it is cleared), ``refuse_reads`` (every read answered with a Modbus exception) and
  :meth:`start_again` after ``stop`` (the server gone and back, the outputs kept).
"""

from __future__ import annotations

import asyncio
import threading
import time
from dataclasses import dataclass

from jam_controller.boards import protocol as p
from jam_controller.boards.modbus_device import SimulatedModbusDevice
from jam_controller.boards.sim import SimulatedBoard
from jam_controller.boards.virtual import BoardCore
from jam_controller.virtual_board import PtyLink

__all__ = ["PtyBoard", "Received", "RecordingModbusDevice", "Write"]


@dataclass(frozen=True)
class Received:
    time: float          # s, time.monotonic() when the board read it
    frame: p.Frame


class PtyBoard:
    """A board on a pty reachable at ``link`` (a symlink, as the virtual board makes), started at once."""

    def __init__(self, scene, link, *, pressure_max: float | None = None, max_state_rate: int = p.MAX_STATE_RATE,
                 min_watchdog_ms: int = 10, step: float = 0.002, **core):
        """``core``: more BoardCore arguments (versions, vacuum_min, vacuum_max, resolutions, quantize_pa)."""
        self.sim = SimulatedBoard(scene, noise_std=0.0)
        core.setdefault("vacuum_min", -scene.fiber.E + 1.0)
        self.core = BoardCore(self.sim, pressure_max=scene.pressure_max if pressure_max is None else pressure_max,
                              max_state_rate=max_state_rate, min_watchdog_ms=min_watchdog_ms, **core)
        self.link = str(link)
        self.step = step                       # s, longest wait of the board loop for host bytes
        self.lock = threading.Lock()           # the core, the simulation and the records
        self.received: list[Received] = []     # every frame from the host, in order
        self.states: list[tuple[float, p.State]] = []   # (time.monotonic() s, frame) of every STATE sent
        self.deaf = False
        self.streaming = True
        self._silent_until_hello = False
        self._recorder = p.Decoder()
        self._t0 = time.monotonic()
        self._stop = threading.Event()
        self.error: BaseException | None = None
        self.pty = PtyLink(self.link)
        self._thread = threading.Thread(target=self._run, name="pty board", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ switches
    def silence_until_hello(self) -> None:
        """Stop the state stream until the host's next HELLO (then answer it and stream again)."""
        with self.lock:
            self._silent_until_hello = True
            self.streaming = False

    def unplug(self) -> None:
        with self.lock:
            self.pty.close()

    def plug(self) -> None:
        with self.lock:
            self.pty.open()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self.pty.close()
        if self.error is not None:          # a board loop that died fails the test that used it
            raise AssertionError(f"the pty board's loop stopped: {self.error!r}") from self.error

    # ------------------------------------------------------------------ records
    def frames(self, *types, since: int = 0) -> list[p.Frame]:
        """The host's frames from index ``since`` on (of the given types; all without types)."""
        with self.lock:
            got = self.received[since:]
        return [r.frame for r in got if not types or isinstance(r.frame, types)]

    def records(self, *types, since: int = 0) -> list[Received]:
        with self.lock:
            got = self.received[since:]
        return [r for r in got if not types or isinstance(r.frame, types)]

    def mark(self) -> int:
        """Index of the next frame from the host (for ``since``)."""
        with self.lock:
            return len(self.received)

    @property
    def answers(self) -> list[p.Frame]:
        """CAPABILITIES and ERROR frames sent, in order."""
        return self.core.answers

    def last_state(self) -> tuple[float, p.State] | None:
        with self.lock:
            return self.states[-1] if self.states else None

    # ------------------------------------------------------------------ the board loop
    def _now(self) -> float:
        return time.monotonic() - self._t0       # s, the board's clock

    def _run(self) -> None:
        try:
            self._loop()
        except BaseException as exc:
            self.error = exc

    def _loop(self) -> None:
        last_step = 0.0
        next_state = 0.0
        while not self._stop.is_set():
            with self.lock:                       # unplug() closes the pty under it, never mid-read
                plugged = self.pty.is_open
                # wait for the host no longer than the next STATE is due
                data = (self.pty.read(max(0.0, min(self.step, next_state - self._now())) if self.core.session
                                      else self.step) if plugged else b"")
            if not plugged:                       # unplugged: the board runs on and its watchdog vents
                time.sleep(self.step)
            out = b""
            with self.lock:
                now = self._now()
                if data:
                    self.received.extend(Received(time.monotonic(), f) for f in self._recorder.feed(data))
                    if not self.deaf:
                        hellos = self.core.hellos
                        out += self.core.receive(data, now)
                        if self.core.hellos > hellos and self._silent_until_hello:
                            self._silent_until_hello, self.streaming = False, True
                self.core.tick(now)
                self.sim.advance(min(now - last_step, 0.05))
                last_step = now
                if self.core.session and now >= next_state:
                    period = 1.0 / self.core.state_rate
                    next_state += period
                    if next_state < now - period:                     # far behind: start the cadence again
                        next_state = now + period
                    if self.streaming:
                        state = self.core.state(now)
                        self.states.append((time.monotonic(), state))
                        out += p.encode(state, self.core.version)
                if out and self.pty.is_open:
                    self.pty.write(out)


@dataclass(frozen=True)
class Write:
    function_code: int   # Modbus: 5 write one coil, 15 write coils, 6 / 16 write holding registers
    address: int         # first address
    values: tuple        # bools for coils, uint16 counts for registers


class RecordingModbusDevice(SimulatedModbusDevice):
    """The simulated Modbus device, recording every write request (``writes``) in order."""

    WRITE_CODES = (5, 6, 15, 16)
    READ_CODES = (1, 2, 3, 4)

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.writes: list[Write] = []
        self.hang = threading.Event()            # set: requests wait, unanswered, until it is cleared
        self.refuse_reads = threading.Event()    # set: every read is answered with DEVICE_FAILURE

    def start_again(self, timeout: float = 5.0) -> "RecordingModbusDevice":
        """After stop(): the server again on the same port, the coils, registers and pneumatics as
        they were (a device whose network went away while its outputs stayed on)."""
        self._ready.clear()
        return self.start(timeout)

    def mark(self) -> int:
        return len(self.writes)

    async def _action(self, function_code, start_address, address, count, registers, values):
        while self.hang.is_set():
            await asyncio.sleep(0.005)
        if function_code in self.READ_CODES and self.refuse_reads.is_set():
            from pymodbus.constants import ExcCodes

            return ExcCodes.DEVICE_FAILURE
        if function_code in self.WRITE_CODES and values is not None:
            self.writes.append(Write(function_code, address, tuple(values)))
        return await super()._action(function_code, start_address, address, count, registers, values)

