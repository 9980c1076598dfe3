"""The model's error against a measured tip (pure: plain numbers, no messages).

The model node keeps, for a short span of state time, the tips it predicted from each
valve_state (by the state's stamp). A measured tip (simulated motion capture, or a lab's) is
compared with the prediction from the state at its stamp: the newest state stamped at or
before it, and not older than ``MAX_STATE_GAP``. Measurements that cannot be judged are
refused with a typed reason and counted: not finite, in another frame, stamped in the future
(beyond ``max_lead`` of the node's clock), older than ``max_age``, or with no state at their stamp.
"""

from __future__ import annotations

import bisect
import enum
import math
from collections import Counter
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

__all__ = ["MAX_STATE_GAP", "PredictionHistory", "TipLimits", "TipRejection", "TipRejections", "check_tip"]

#: s: a measurement newer than the newest state by more than this has no state to be judged against
#: (two periods of a 20 Hz state stream; the simulated driver publishes at 100 Hz).
MAX_STATE_GAP = 0.1


class TipRejection(enum.Enum):
    NOT_FINITE = "not finite"
    WRONG_FRAME = "wrong frame"
    FUTURE = "stamped in the future"
    TOO_OLD = "stamped too far in the past"
    NO_STATE = "no valve_state at its stamp"


@dataclass(frozen=True)
class TipLimits:
    frame_id: str               # the scene's base frame: the only frame a measurement may be in
    max_age: float = 0.5        # s: a measurement older than this (against the node's clock) is refused
    max_lead: float = 0.05      # s: a measurement stamped more than this after the node's clock is refused


def check_tip(stamp: float, frame_id: str, position: Sequence[float], orientation: Sequence[float], now: float,
              limits: TipLimits) -> TipRejection | None:
    """Why a measured tip pose (stamp s, frame, position m, quaternion) cannot be judged at ``now`` (s), or None."""
    values = list(position) + list(orientation)
    if not math.isfinite(stamp) or not all(math.isfinite(float(v)) for v in values):
        return TipRejection.NOT_FINITE
    if frame_id != limits.frame_id:
        return TipRejection.WRONG_FRAME
    if stamp > now + limits.max_lead:
        return TipRejection.FUTURE
    if stamp < now - limits.max_age:
        return TipRejection.TOO_OLD
    return None


class PredictionHistory:
    """Predicted tips (chain -> (3,) m) by valve_state stamp (s), for ``span`` s of state time."""

    def __init__(self, span: float = 2.0):
        self.span = span
        self._stamps: list[float] = []
        self._tips: list[dict[str, np.ndarray]] = []

    def __len__(self) -> int:
        return len(self._stamps)

    def add(self, stamp: float, tips: Mapping[str, np.ndarray]) -> None:
        """A new state's prediction; states arrive in stamp order (the node's StampGate refuses stale ones)."""
        if self._stamps and stamp < self._stamps[-1]:
            self.clear()                      # a restarted stream: the old predictions belong to another clock
        self._stamps.append(stamp)
        self._tips.append({chain: np.array(tip, dtype=float) for chain, tip in tips.items()})
        cut = bisect.bisect_left(self._stamps, stamp - self.span)
        if cut:
            del self._stamps[:cut]
            del self._tips[:cut]

    def clear(self) -> None:
        self._stamps.clear()
        self._tips.clear()

    def at(self, stamp: float, max_gap: float = MAX_STATE_GAP) -> tuple[float, dict[str, np.ndarray]] | None:
        """(state stamp, predicted tips) of the newest state stamped at or before ``stamp`` and at most
        ``max_gap`` before it; None when there is none."""
        index = bisect.bisect_right(self._stamps, stamp) - 1
        if index < 0 or stamp - self._stamps[index] > max_gap:
            return None
        return self._stamps[index], self._tips[index]


class TipRejections:
    """Refused measurements, counted by reason (the node logs them throttled, with these counts)."""

    def __init__(self):
        self.counts: Counter = Counter()

    def add(self, reason: TipRejection) -> int:
        self.counts[reason] += 1
        return self.total

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def summary(self) -> str:
        return ", ".join(f"{n} {reason.value}" for reason, n in sorted(self.counts.items(), key=lambda kv: kv[0].name))
