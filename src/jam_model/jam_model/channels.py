"""Channel names: how a fiber's sleeve channel is named, ``<segment>/f<j>`` (j counts the segment's
fibers from 0, in the order of its ``fiber_angles``); a chamber's channel is its segment's name.

The one owner of the convention: scenes, boards, the planner, the model and the tools name fibers
with these functions (tests/unit/test_conventions.py checks that no other module builds the name).
"""

from __future__ import annotations

__all__ = ["fiber_channel", "fiber_channels"]


def fiber_channel(segment: str, index: int) -> str:
    """The channel name of fiber ``index`` of segment ``segment``."""
    return f"{segment}/f{index}"


def fiber_channels(segment: str, count: int) -> tuple[str, ...]:
    """The channel names of a segment's ``count`` fibers, in order."""
    return tuple(fiber_channel(segment, j) for j in range(count))
