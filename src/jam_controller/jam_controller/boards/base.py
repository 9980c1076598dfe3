"""The valve/pressure board as the driver node sees it (the interface every board implements).

Everything is SI, pressures in Pa gauge. A board is found by name (``board:=<name>``) through
the entry-point group ``jam_controller.boards`` (:mod:`jam_controller.boards.registry`); a board
class declares its own node parameters in :meth:`ValveBoard.from_node`.

Life cycle, as ros2_control treats hardware: ``from_node`` (parameters only) -> ``open`` (connect,
read capabilities, check them against the scene) -> commands and reads -> ``vent`` -> ``close``.
A board that talks to hardware does its I/O in a thread of its own; ``read`` returns the latest
measurement, stamped with the time the board measured it.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Mapping

from ..faults import Fault, FaultCode

__all__ = ["BoardReading", "BoardUnavailable", "ValveBoard", "WholeCommandBoard"]


class BoardUnavailable(RuntimeError):
    """The board cannot take a command now (link down, handshake pending); nothing was applied."""


@dataclass(frozen=True)
class BoardReading:
    """One measurement of every channel, in the board's channel order (the scene's names)."""

    time: float                               # s, board clock
    fiber_open: tuple[bool, ...]              # True: sleeve on the vacuum supply
    fiber_pressure: tuple[float, ...]         # Pa gauge
    chamber_setpoint: tuple[float, ...]       # Pa gauge
    chamber_pressure: tuple[float, ...]       # Pa gauge
    supply_vacuum: float                      # Pa gauge, vacuum reservoir
    faults: tuple[Fault, ...] = ()            # active faults (typed; each is also its sentence)
    stamp: float | None = None                # s since the epoch (host clock) when measured; None: now
    acked_sequence: int | None = None         # last sequence the board acknowledged (None: not tracked)
    connected: bool = True                    # False: the link is down (the values are the last known)
    session: int = 0                          # +1 per successful handshake (a new board session)
    # The board vented by itself while it held acked_sequence (its watchdog, its over-pressure cut-out,
    # an e-stop: FaultCode BOARD_WATCHDOG, OVERPRESSURE, BOARD_VENTED); None: it did not, or cannot say.
    board_vent: FaultCode | None = None


class ValveBoard(abc.ABC):
    """Open/close fiber valves, set chamber pressures, read pressures and faults."""

    fiber_names: tuple[str, ...]
    chamber_names: tuple[str, ...]
    hardware_id: str = "valve board"

    @classmethod
    def from_node(cls, node, scene, live=None) -> "ValveBoard":
        """Declare this board's node parameters (descriptors, units, ranges) and build it, not yet open."""
        return cls(scene)

    def open(self) -> None:
        """Connect and check the board against the scene; raise ConfigurationError on a mismatch."""

    @property
    def vacuum_range(self) -> tuple[float, float] | None:
        """(deepest, shallowest) vacuum level the board takes, Pa gauge, once open (None: it declares none)."""
        return None

    @abc.abstractmethod
    def set_fibers(self, jammed: Mapping[str, bool], vacuum_pressure: float | None) -> None:
        """Connect the named fibers to vacuum (True) or atmosphere (False); set the vacuum level (Pa gauge) if given."""

    @abc.abstractmethod
    def set_chambers(self, setpoints: Mapping[str, float]) -> None:
        """Chamber pressure setpoints, Pa gauge, already validated against the safe maximum."""

    def apply(self, jammed: Mapping[str, bool], vacuum_pressure: float | None,
              setpoints: Mapping[str, float], sequence: int = 0) -> None:
        """One validated command, whole: a board that can check it atomically overrides this and
        raises before changing anything when it cannot apply all of it (BoardUnavailable when the
        link is down)."""
        self.set_fibers(jammed, vacuum_pressure)
        self.set_chambers(setpoints)

    @abc.abstractmethod
    def vent(self, sequence: int = 0) -> None:
        """Fail-safe: every fiber and chamber open to atmosphere."""

    @property
    def vent_confirmed(self) -> bool:
        """False while the last vent is not known to hold (a board that reads its outputs back and
        found them otherwise, or has not read them yet); a board that cannot tell: True."""
        return True

    def wait_vented(self, timeout: float) -> bool:
        """Wait up to ``timeout`` (s) for :attr:`vent_confirmed` after a vent; its value."""
        return self.vent_confirmed

    def advance(self, dt: float) -> None:
        """Let dt seconds pass (the simulation integrates; a real board does nothing)."""

    @abc.abstractmethod
    def read(self) -> BoardReading:
        """Measure every channel (a hardware board: its latest measurement)."""

    def close(self) -> None:
        """Release the hardware (after a vent)."""


class WholeCommandBoard(ValveBoard):
    """A board whose primitive is :meth:`apply` (a command sent whole): fibers or chambers alone
    are a command with the other part empty."""

    def set_fibers(self, jammed: Mapping[str, bool], vacuum_pressure: float | None) -> None:
        self.apply(jammed, vacuum_pressure, {})

    def set_chambers(self, setpoints: Mapping[str, float]) -> None:
        self.apply({}, None, setpoints)
