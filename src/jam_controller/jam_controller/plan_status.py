"""Plan statuses, shared by every planner (chain solver, scene targets) without importing them."""

from __future__ import annotations

from enum import IntEnum

__all__ = ["Status", "status_name"]


class Status(IntEnum):
    """Same values as ``jam_interfaces/Plan.msg``."""

    OK = 0
    APPROXIMATE = 1
    UNREACHABLE = 2
    INVALID = 3


def status_name(value: int) -> str:
    """The name of a Plan status value (its number, for a value this version does not know)."""
    try:
        return Status(value).name
    except ValueError:
        return str(value)
