"""What the board itself measures, for tests that must judge a vent by pressure, not by a flag.

- ``sim``: the driver's ``valve_state`` (the simulation lives in the driver's process; its pressures
  are the simulation's measurement, whatever the driver's gate believes);
- ``serial``: the virtual board's own ``virtual_board/measured_state``, read from its pneumatics and
  not from the link, so a VENT frame that never crossed the link shows as pressure;
- ``modbus``: the simulated device's pneumatics, read in this process.

Every sample is stamped with the host's wall clock (s since the epoch), like ROS stamps here.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from harness import stamp, wait_for

ATMOSPHERE = 250.0     # Pa: |gauge pressure| below this is atmosphere (the sims' sensor noise is 20 Pa std)
REPRESSURIZED = 1000.0  # Pa: a chamber above this after a vent was pressurized again (not the decay's tail)
VENT_TIME = 1.0        # s: from a vent to every chamber and sleeve at atmosphere (the sim board takes ~0.15 s)


@dataclass(frozen=True)
class Sample:
    stamp: float                      # s since the epoch
    chamber_pressure: tuple           # Pa gauge
    fiber_pressure: tuple             # Pa gauge
    fiber_open: tuple                 # True: sleeve on the vacuum supply

    @property
    def at_atmosphere(self) -> bool:
        return all(abs(p) < ATMOSPHERE for p in self.chamber_pressure + self.fiber_pressure) and \
            not any(self.fiber_open)

    def describe(self) -> str:
        return (f"chambers {[round(p) for p in self.chamber_pressure]} Pa, sleeves "
                f"{[round(p) for p in self.fiber_pressure]} Pa, open {list(self.fiber_open)}")


def _from_state(msg) -> Sample:
    return Sample(stamp(msg), tuple(msg.chamber_pressure), tuple(msg.fiber_pressure), tuple(msg.fiber_valve_open))


class BoardProbe:
    def __init__(self, board: str, client, devices: list | None = None):
        from jam_interfaces.msg import ValveState

        self.board = board
        self._states: list = []
        self._samples: list[Sample] = []
        self._stop = threading.Event()
        self._thread = None
        if board == "sim":
            self._states = client.collect(ValveState, "valve_state", qos=1000)
        elif board == "serial":
            self._states = client.collect(ValveState, "virtual_board/measured_state", qos=1000)
        elif board == "modbus":
            self._devices = devices
            self._thread = threading.Thread(target=self._poll, daemon=True)
            self._thread.start()
        else:
            raise ValueError(f"unknown board {board!r}")

    def _poll(self) -> None:
        while not self._stop.is_set():
            if self._devices:
                r = self._devices[-1].board.read()
                self._samples.append(Sample(time.time(), tuple(r.chamber_pressure), tuple(r.fiber_pressure),
                                            tuple(r.fiber_open)))
            time.sleep(0.01)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(1.0)

    def states(self) -> list:
        """The ValveState messages behind the samples (sim, serial)."""
        return list(self._states)

    def samples(self) -> list[Sample]:
        if self.board == "modbus":
            return list(self._samples)
        return [_from_state(m) for m in list(self._states)]

    def wait_pressurized(self, chamber_above: float, after: float, timeout: float = 20.0) -> Sample:
        """Wait for a sample measured after ``after`` (s since the epoch) with a chamber above
        ``chamber_above`` Pa and a sleeve on vacuum."""
        def pressurized():
            return [s for s in self.samples()[-200:] if s.stamp > after and max(s.chamber_pressure) > chamber_above
                    and any(s.fiber_open)]
        return wait_for(pressurized, timeout, f"the {self.board} board pressurized above {chamber_above:.0f} Pa")[-1]

    def assert_vented_after(self, since: float, within: float, what: str) -> Sample:
        """The first sample measured after ``since`` (s since the epoch) with every channel at atmosphere is
        measured at most ``within`` s after it; the board was not at atmosphere just before (else the
        check proves nothing)."""
        before = [s for s in self.samples() if s.stamp <= since]
        assert before and not before[-1].at_atmosphere, \
            f"{what}: the {self.board} board was not pressurized before ({before[-1].describe() if before else 'none'})"

        def vented():
            return [s for s in self.samples() if s.stamp > since and s.at_atmosphere]
        try:
            first = wait_for(vented, within + 10.0, f"{what}: the {self.board} board at atmosphere")[0]
        except AssertionError:
            last = self.samples()[-1]
            raise AssertionError(f"{what}: the {self.board} board never measured atmosphere; last: "
                                 f"{last.describe()}") from None
        assert first.stamp - since <= within, \
            f"{what}: the {self.board} board reached atmosphere {first.stamp - since:.3f} s after, > {within} s"
        return first

    def assert_stays_vented(self, since: float, seconds: float, what: str) -> None:
        """No sample from ``since`` for ``seconds`` s has a valve open or a chamber above REPRESSURIZED
        (the tail of the decay hovers at ATMOSPHERE: noise crosses it; a command would refill the chamber)."""
        wait_for(lambda: [s for s in self.samples() if s.stamp > since + seconds], seconds + 10.0,
                 f"{what}: samples {seconds} s after the vent")
        bad = [s for s in self.samples() if since < s.stamp <= since + seconds and
               (any(s.fiber_open) or max(s.chamber_pressure) > REPRESSURIZED)]
        assert not bad, f"{what}: re-pressurized {bad[0].stamp - since:.3f} s after: {bad[0].describe()}"
