"""Valve boards: the interface (:mod:`.base`), the simulation (:mod:`.sim`), the serial protocol
board (:mod:`.serial`, wire format in :mod:`.protocol`), Modbus (:mod:`.modbus`), the board side
of the protocol (:mod:`.virtual`), channel maps and calibration (:mod:`.channels`), and boards
by name (:mod:`.registry`). Heavy dependencies (pyserial, pymodbus, scipy) load with their board."""

from .base import BoardReading, BoardUnavailable, ValveBoard
from .registry import available_boards, load_board_class

__all__ = ["BoardReading", "BoardUnavailable", "ValveBoard", "available_boards", "load_board_class"]
