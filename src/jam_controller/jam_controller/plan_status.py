"""Plan statuses, shared by every planner (chain solver, scene targets) without importing them."""

from __future__ import annotations

from enum import IntEnum

__all__ = ["Status"]


class Status(IntEnum):
    """Same values as ``jam_interfaces/Plan.msg``."""

    OK = 0
    APPROXIMATE = 1
    UNREACHABLE = 2
    INVALID = 3
