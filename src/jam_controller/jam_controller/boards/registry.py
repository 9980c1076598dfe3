"""Boards by name: the entry-point group ``jam_controller.boards`` (``board:=<name>``).

A lab adds its own board as a package, without editing this one, by declaring in its setup.py::

    entry_points={"jam_controller.boards": ["myboard = my_lab_board.board:MyBoard"]}

where ``MyBoard`` subclasses :class:`jam_controller.boards.base.ValveBoard`. The built-in boards
(sim, serial, modbus) are declared the same way by jam_controller's own setup.py, and are known
here too for a source tree that is not installed.
"""

from __future__ import annotations

from importlib import import_module
from importlib.metadata import entry_points

__all__ = ["GROUP", "available_boards", "load_board_class"]

GROUP = "jam_controller.boards"
_BUILTIN = {"sim": "jam_controller.boards.sim:SimulatedBoard",
            "serial": "jam_controller.boards.serial:SerialBoard",
            "modbus": "jam_controller.boards.modbus:ModbusBoard"}


def _declared() -> dict:
    return {ep.name: ep for ep in entry_points(group=GROUP)}


def available_boards() -> list[str]:
    return sorted(set(_BUILTIN) | set(_declared()))


def load_board_class(name: str):
    """The board class registered under ``name``; LookupError naming the known boards."""
    from .base import ValveBoard

    declared = _declared()
    if name in declared or name in _BUILTIN:
        try:
            if name in declared:
                cls = declared[name].load()
            else:
                module, attr = _BUILTIN[name].split(":")
                cls = getattr(import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            raise LookupError(f"board {name!r} is registered but cannot be loaded: {exc}") from exc
    else:
        raise LookupError(f"no valve board named {name!r}; known: {', '.join(available_boards())} "
                          f"(entry-point group {GROUP!r})")
    if not (isinstance(cls, type) and issubclass(cls, ValveBoard)):
        raise LookupError(f"board {name!r} ({cls!r}) is not a ValveBoard subclass")
    return cls
