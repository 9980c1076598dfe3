"""Compatibility: the board interface lives in :mod:`jam_controller.boards.base`."""

from .boards.base import BoardReading, BoardUnavailable, ValveBoard  # noqa: F401

__all__ = ["BoardReading", "BoardUnavailable", "ValveBoard"]
