"""The measured tips the planner judges (``tip_feedback: measured``): one filter per chain, the refused
samples counted by reason (pure: no rclpy; a sample comes as its stamp, frame, position and quaternion).

A sample is refused when it cannot be judged (:func:`jam_model.model_error.check_tip`: not finite, in
another frame, too old or ahead of the clock); the others go into the chain's
:class:`~jam_controller.tip_feedback.TipFilter`.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..tip_feedback import TipFilter, TipObservation, TipStatus

__all__ = ["MeasuredTips"]


class MeasuredTips:
    def __init__(self, frame_id: str, chains: int, timeout: float):
        from jam_model.model_error import TipLimits, TipRejections

        self.filters = {index: TipFilter(timeout=timeout) for index in range(chains)}
        self.rejections = TipRejections()
        self.limits = TipLimits(frame_id, max_age=1.0, max_lead=0.05)

    def add(self, index: int, stamp: float, frame_id: str, position: Sequence[float], orientation: Sequence[float],
            now: float):
        """One sample of chain ``index`` (stamp and ``now`` in s, the stamp clock; position m): into its
        filter, or the reason it is refused (jam_model.model_error.TipRejection, counted)."""
        from jam_model.model_error import check_tip

        reason = check_tip(stamp, frame_id, position, orientation, now, self.limits)
        if reason is not None:
            self.rejections.add(reason)
            return reason
        self.filters[index].add(stamp, position)
        return None

    def add_pose(self, index: int, msg, now: float):
        """:meth:`add` for a geometry_msgs/PoseStamped (duck-typed); raises on a message without those fields."""
        from jam_model.frames import stamp_to_seconds

        p, q = msg.pose.position, msg.pose.orientation
        return self.add(index, stamp_to_seconds(msg.header.stamp), msg.header.frame_id,
                        (float(p.x), float(p.y), float(p.z)), (q.x, q.y, q.z, q.w), now)

    def reset(self, since: float) -> None:
        """A command changed the pose: samples count from ``since`` (s, their stamps)."""
        for f in self.filters.values():
            f.reset(since)

    def set_timeout(self, timeout: float) -> None:
        for f in self.filters.values():
            f.timeout = timeout

    def observation(self, chains: Sequence[int], now: float) -> tuple[TipObservation | None, TipStatus]:
        """The filtered tips of ``chains`` (a plan's chain indices) and their status, the worst chain's, at
        ``now`` (s, the stamp clock: the valve_state being judged, so that a planner that stalled and
        catches up on its queue does not take the tips for stale)."""
        filters = [self.filters[i] for i in chains if i in self.filters]
        if not filters or len(filters) != len(chains):
            return None, TipStatus.NONE
        statuses = [f.status(now) for f in filters]
        if TipStatus.STALE in statuses:
            return None, TipStatus.STALE
        if TipStatus.NONE in statuses:
            return None, TipStatus.NONE
        return TipObservation(np.array([f.value for f in filters]), max(f.std for f in filters),
                              min(f.samples for f in filters)), TipStatus.FRESH

    def age_text(self, now: float) -> str:
        """The oldest chain's newest sample age (s), for diagnostics; 'none' without samples."""
        ages = [f.age(now) for f in self.filters.values()]
        return f"{max(ages):.3g}" if ages and math.isfinite(max(ages)) else "none"
