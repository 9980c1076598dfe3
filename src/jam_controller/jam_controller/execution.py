"""Closed loop on the model while a plan executes (pure: no rclpy, no messages).

The planner sends a plan's pressures as setpoints. A pressure regulator settles with an
offset (and a leak makes it drift), so the pose the model predicts from the *measured*
pressures can differ from the plan. The tracker watches each measured state and, once the
pressures have settled, trims the setpoints by the remaining pressure error until the
predicted pose is within tolerance, or reports why it cannot.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import numpy as np

__all__ = ["ExecutionTracker", "Phase", "TrackerUpdate"]


class Phase(enum.Enum):
    IDLE = "idle"
    SETTLING = "settling"          # waiting for the board to apply and the pressures to settle
    REACHED = "reached"            # predicted pose within tolerance of the plan
    FAILED = "failed"              # cannot reach: vented, valve fault, pressure not reached


def _points(tips) -> np.ndarray:
    arr = np.asarray(tips, dtype=float)
    if arr.shape == (4, 4):
        arr = arr[None]
    return arr[..., :3, 3]


@dataclass
class TrackerUpdate:
    phase: Phase
    message: str = ""
    new_setpoints: dict[str, float] | None = None   # Pa gauge: send a trimmed command
    resend: bool = False                            # the board has not acknowledged: send the command again
    pose_error: float | None = None                 # m, predicted-from-measured vs plan


@dataclass
class ExecutionTracker:
    """Follows one plan: setpoints, the pose it predicts, tolerances and limits."""

    pressure_max: float                    # Pa gauge
    position_tolerance: float = 1e-3       # m
    settle_time: float = 0.3               # s: wait this long after a (trimmed) command before judging
    timeout: float = 5.0                   # s: give up reaching the plan after this
    max_trims: int = 5
    resend_interval: float = 0.5           # s: resend an unacknowledged command this often
    phase: Phase = Phase.IDLE
    sequence: int = 0
    planned_pressures: dict[str, float] = field(default_factory=dict)
    setpoints: dict[str, float] = field(default_factory=dict)
    planned_points: np.ndarray | None = None   # (k, 3) m: every planned chain tip
    started: float = 0.0
    trims: int = 0
    _filtered: dict[str, float] = field(default_factory=dict)
    _changed: float = 0.0
    _sent: float = 0.0

    def start(self, sequence: int, pressures: Mapping[str, float], planned_tips, now: float) -> None:
        """planned_tips: one (4, 4) tip or a sequence of them (one per chain planned); None or
        empty for plans with no pose to check (fiber, membrane): those are followed until the
        board acknowledges them."""
        self.phase = Phase.SETTLING
        self.sequence = sequence
        self.planned_pressures = dict(pressures)
        self.setpoints = dict(pressures)
        self.planned_points = _points(planned_tips) if planned_tips is not None and len(planned_tips) else None
        self.started = now
        self.trims = 0
        self._filtered = {}
        self._changed = now
        self._sent = now

    def retarget(self, sequence: int, now: float) -> None:
        """A trimmed command with this sequence was sent."""
        self.sequence = sequence
        self._changed = now
        self._sent = now
        self._filtered = {}

    def update(self, *, now: float, last_sequence: int, vented: bool, faults: Sequence[str],
               measured: Mapping[str, float], predicted_tip: Callable[[], np.ndarray]) -> TrackerUpdate:
        """One measured state. ``predicted_tip`` computes the model's tip(s) from the measured
        state (called only when needed), in the same order as the planned tips."""
        if self.phase not in (Phase.SETTLING,):
            return TrackerUpdate(self.phase)
        if last_sequence != self.sequence:
            if now - self.started > self.timeout:
                return self._fail(f"the board did not apply command {self.sequence} within {self.timeout:g} s")
            if now - self._sent >= self.resend_interval:
                # A command published before the board's subscription matched is lost: send it again.
                self._sent = now
                return TrackerUpdate(self.phase, f"resending command {self.sequence}", resend=True)
            return TrackerUpdate(self.phase, "waiting for the board to apply the command")
        if vented:
            return self._fail("the board is vented (fail-safe)")
        if self.planned_points is None:
            self.phase = Phase.REACHED
            return TrackerUpdate(Phase.REACHED, f"command {self.sequence} applied (open loop: no pose to check)")
        hard = [f for f in faults if "stuck" in f]  # a leak can be trimmed against; a stuck valve cannot
        if hard:
            return self._fail(f"valve fault: {hard[0]}")
        # Judge only once the pressures had settle_time since the last change: a pressure on its
        # way up crosses the plan's tolerance band before it settles (and may settle outside it).
        settled = self._settled(now, measured)
        error = float(np.max(np.linalg.norm(_points(predicted_tip()) - self.planned_points, axis=-1)))
        if settled and error <= self.position_tolerance:
            self.phase = Phase.REACHED
            return TrackerUpdate(Phase.REACHED, f"predicted pose within {error * 1e3:.3f} mm of the plan",
                                 pose_error=error)
        if now - self.started > self.timeout:
            return self._fail(f"pressure not reached: predicted pose still {error * 1e3:.2f} mm off the "
                              f"plan after {self.timeout:g} s", error)
        if not settled:
            return TrackerUpdate(self.phase, "settling", pose_error=error)
        if self.trims >= self.max_trims:
            return self._fail(f"pressure not reached after {self.trims} trims: predicted pose "
                              f"{error * 1e3:.2f} mm off the plan", error)
        trimmed = {}
        for name, target in self.planned_pressures.items():
            offset = target - self._filtered.get(name, measured.get(name, target))
            trimmed[name] = float(np.clip(self.setpoints[name] + offset, 0.0, self.pressure_max))
        if all(abs(trimmed[n] - self.setpoints[n]) < 1e-9 for n in trimmed):
            return self._fail(f"pressure not reached: setpoints at their limit, predicted pose "
                              f"{error * 1e3:.2f} mm off the plan", error)
        self.setpoints = trimmed
        self.trims += 1
        return TrackerUpdate(self.phase, f"trim {self.trims}: predicted pose {error * 1e3:.2f} mm off",
                             new_setpoints=trimmed, pose_error=error)

    def _settled(self, now: float, measured: Mapping[str, float]) -> bool:
        """Smooth the measured pressures (sensor noise) and wait settle_time after each change."""
        for name in self.planned_pressures:
            if name in measured:
                old = self._filtered.get(name)
                self._filtered[name] = measured[name] if old is None else old + 0.2 * (measured[name] - old)
        return now - self._changed >= self.settle_time

    def _fail(self, message: str, error: float | None = None) -> TrackerUpdate:
        self.phase = Phase.FAILED
        return TrackerUpdate(Phase.FAILED, message, pose_error=error)
