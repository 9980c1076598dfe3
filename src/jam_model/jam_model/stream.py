"""What the model node does with the stamps of a measured state stream (pure; no ROS).

- :class:`StampGate`: a state older than the last one is stale and ignored, unless it is older
  by more than ``restart_threshold`` s: then the stream has restarted (a driver restarted with
  its board clock at zero, a bag replayed again, simulated time reset) and the gate starts over
  from it instead of ignoring every state until time catches up.
- :class:`DisplayThrottle`: display topics (markers, path, surface) at ``rate`` Hz of *state*
  time, so a replay at any speed shows the same frames; a restart shows the next state at once.
"""

from __future__ import annotations

import math
from enum import Enum

__all__ = ["DisplayThrottle", "StampGate", "Verdict"]


class Verdict(Enum):
    NEW = "new"            # newer than (or as new as) the last accepted state
    STALE = "stale"        # older than the last, by at most the restart threshold: ignore
    RESTART = "restart"    # older than the last by more than the threshold: a new stream


class StampGate:
    """Accept states in stamp order; recognise a restarted stream (time going back > threshold)."""

    def __init__(self, restart_threshold: float):
        self.restart_threshold = float(restart_threshold)   # s
        self.last = -math.inf                               # s, stamp of the last accepted state

    def judge(self, stamp: float) -> Verdict:
        """The verdict on a state stamped ``stamp`` (s), without accepting it."""
        if stamp >= self.last:
            return Verdict.NEW
        if self.last - stamp > self.restart_threshold:
            return Verdict.RESTART
        return Verdict.STALE

    def accept(self, stamp: float) -> None:
        """Record ``stamp`` as the last accepted state (after its outputs were computed)."""
        self.last = float(stamp)


class DisplayThrottle:
    """Is a display frame due at this state stamp? ``rate`` Hz; 0 turns display topics off.

    Frames are due on a grid of ``1 / rate`` s in state time (not "at least a period after the
    last frame"), so a 100 Hz stream with jitter shown at 20 Hz gives 20 frames per second.
    """

    _TOLERANCE = 1e-9   # s, float rounding of stamps

    def __init__(self, rate: float):
        self.rate = float(rate)                 # Hz
        self.next_due = -math.inf               # s, state time of the next frame

    def due(self, stamp: float) -> bool:
        if self.rate <= 0.0:
            return False
        return stamp >= self.next_due - self._TOLERANCE

    def shown(self, stamp: float) -> None:
        period = 1.0 / self.rate if self.rate > 0.0 else math.inf
        on_grid = self.next_due + period
        # Behind by more than a period (a gap in the stream, or the first frame): restart the grid.
        self.next_due = on_grid if stamp < on_grid else stamp + period

    def reset(self) -> None:
        self.next_due = -math.inf
