"""The valve/pressure board as the driver node sees it.

The node talks only to :class:`ValveBoard`; the simulation (:class:`SimulatedBoard`, on
``jam_model.pneumatics``) is one implementation, and a serial board (pyserial) can be another
without touching the nodes around it. Everything is SI, pressures in Pa gauge.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Mapping

__all__ = ["BoardReading", "ValveBoard"]


@dataclass(frozen=True)
class BoardReading:
    """One measurement of every channel, in the board's channel order."""

    time: float                               # s, board clock
    fiber_open: tuple[bool, ...]              # True: sleeve on the vacuum supply
    fiber_pressure: tuple[float, ...]         # Pa gauge
    chamber_setpoint: tuple[float, ...]       # Pa gauge
    chamber_pressure: tuple[float, ...]       # Pa gauge
    supply_vacuum: float                      # Pa gauge, vacuum reservoir
    faults: tuple[str, ...] = ()              # active hardware faults (leak, stuck valve, ...)


class ValveBoard(abc.ABC):
    """Open/close fiber valves, set chamber pressures, read pressures and faults."""

    fiber_names: tuple[str, ...]
    chamber_names: tuple[str, ...]

    @abc.abstractmethod
    def set_fibers(self, jammed: Mapping[str, bool], vacuum_pressure: float | None) -> None:
        """Connect the named fibers to vacuum (True) or atmosphere (False); set the vacuum level (Pa gauge) if given."""

    @abc.abstractmethod
    def set_chambers(self, setpoints: Mapping[str, float]) -> None:
        """Chamber pressure setpoints, Pa gauge, already validated against the safe maximum."""

    def apply(self, jammed: Mapping[str, bool], vacuum_pressure: float | None,
              setpoints: Mapping[str, float]) -> None:
        """One validated command, whole: a board that can check it atomically overrides this and
        raises before changing anything when it cannot apply all of it."""
        self.set_fibers(jammed, vacuum_pressure)
        self.set_chambers(setpoints)

    @abc.abstractmethod
    def vent(self) -> None:
        """Fail-safe: every fiber and chamber open to atmosphere."""

    @abc.abstractmethod
    def advance(self, dt: float) -> None:
        """Let dt seconds pass (the simulation integrates; a real board does nothing)."""

    @abc.abstractmethod
    def read(self) -> BoardReading:
        """Measure every channel."""

    def close(self) -> None:  # pragma: no cover - nothing to release in the simulation
        """Release the hardware."""
