"""Which writers of a topic are alive (pure): the ones heard from within a window.

The ROS graph keeps a killed process's endpoints until their lease runs out (seconds), so a
restarted driver would look like two; the writers that actually sent a usable message lately
are what a planner must count to tell two stacks in one namespace from a restart.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Hashable

__all__ = ["LiveWriters"]


@dataclass
class LiveWriters:
    window: float = 2.0                                   # s: a writer heard within this is alive
    _heard: dict = field(default_factory=dict)            # writer -> s (monotonic) last heard

    def heard(self, writer: Hashable, now: float) -> None:
        self._heard[writer] = now

    def alive(self, now: float) -> int:
        """How many writers were heard within ``window`` s of ``now`` (older ones are forgotten)."""
        self._heard = {w: t for w, t in self._heard.items() if now - t <= self.window}
        return len(self._heard)
