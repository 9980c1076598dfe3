"""Running a jam-timing plan's steps (pure: no rclpy, no clock of its own).

A jam-timing plan (:mod:`jam_controller.solver.jam_timing`) is a sequence of steps; step k jams
its ``jam`` fibers while the chamber is held where step k-1 left it (at rest for the first step),
then brings the chamber to its own setpoint. :class:`SequenceTracker` decides, from each measured
state, what to command:

0. **release**: every fiber free and every chamber at 0 Pa, until the measured state shows it (no
   vacuum past ``jam_threshold``, chambers within ``pressure_tolerance`` of 0). A fiber still
   locked from a held plan cannot lengthen, and the first step's fibers must lock at rest: every
   sequence starts from rest (FAILED after the first step's ``jam_timeout``).
1. **jam**: the previous setpoints with step k's pattern (the previous pattern plus the new fibers).
   The tracker waits until every new fiber's measured vacuum passes ``jam_threshold``. The
   filtered chamber pressure at that instant is the pressure the fiber locked at (its lock
   length follows from it). The chamber stays there for ``dwell`` more (every reader of the
   best-effort state stream, the model node too, then sees the fiber jammed at that pressure, even
   one that lost a state). A jam not confirmed within the step's ``jam_timeout`` ends the
   sequence FAILED with the reason: the caller vents the board (every channel at atmosphere,
   every fiber free: the safe state).
2. **inflate**: step k's setpoints with its pattern. For every step but the last the tracker waits
   until each chamber is within ``pressure_tolerance`` of its setpoint (FAILED after
   ``jam_timeout`` too), then jams the next step's fibers. The last step's setpoints are
   re-solved for the measured lock pressures (``resolve``) and handed to the closed loop, which
   trims only them.

SI units: Pa gauge, s.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

__all__ = ["Action", "SequenceStep", "SequenceTracker", "SequenceUpdate", "Stage"]


@dataclass(frozen=True)
class SequenceStep:
    fibers: Mapping[str, bool]        # channel -> jammed during the step (every fiber of the command)
    jam: tuple[str, ...]              # channels that jam at the start of the step
    chambers: Mapping[str, float]     # chamber -> Pa gauge, the step's setpoint
    jam_timeout: float = 2.0          # s: the jam (and the inflation) must be confirmed within this
    jam_pressure: float = 0.0         # Pa gauge: the planned chamber pressure at which ``jam`` jam
    lock_stretch: Mapping[str, float] = field(default_factory=dict)   # 1, channel -> predicted lock stretch
    tip: object = None                # (4, 4) predicted tip at the end of the step, scene base frame (m)


class Stage(enum.Enum):
    RELEASING = "releasing"   # every fiber free, chambers at 0 Pa: waiting for the rest state
    JAMMING = "jamming"       # holding the previous setpoints, waiting for the new fibers' vacuum
    INFLATING = "inflating"   # going to the step's setpoints (not the last step)
    FINAL = "final"           # the last step is commanded: the closed loop has it
    FAILED = "failed"


class Action(enum.Enum):
    WAIT = "wait"             # keep the current command (heartbeated)
    COMMAND = "command"       # send ``fibers`` and ``chambers`` with a new sequence
    FINAL = "final"           # send the last step's (re-solved) command and hand it to the closed loop
    FAILED = "failed"         # vent and end the goal FAILED with ``reason``


@dataclass(frozen=True)
class SequenceUpdate:
    action: Action
    step: int                                      # the step now running (0-based)
    stage: Stage
    fibers: dict[str, bool] = field(default_factory=dict)
    chambers: dict[str, float] = field(default_factory=dict)
    reason: str = ""                               # why it FAILED, or what happened (for people)


class SequenceTracker:
    """Steps through ``steps`` (see the module docstring). ``jam_threshold``: Pa, the vacuum magnitude
    above which a fiber counts as jammed; ``pressure_tolerance``: Pa, a chamber within it of its
    setpoint has reached it; ``resolve(lock_pressures) -> chambers``: the last step's setpoints for
    the measured lock pressures (channel -> Pa; None keeps the planned ones); ``dwell``: s, how long
    the chamber stays at the jam pressure after the jam is confirmed."""

    def __init__(self, steps: Sequence[SequenceStep], jam_threshold: float, pressure_tolerance: float = 300.0,
                 resolve: Callable[[dict[str, float]], Mapping[str, float]] | None = None, dwell: float = 0.0):
        if not steps:
            raise ValueError("a sequence needs at least one step")
        for i, s in enumerate(steps):
            if not (math.isfinite(s.jam_timeout) and s.jam_timeout > 0.0):
                raise ValueError(f"step {i}: jam_timeout must be a finite number > 0 s, got {s.jam_timeout!r}")
            unknown = [f for f in s.jam if f not in s.fibers or not s.fibers[f]]
            if unknown:
                raise ValueError(f"step {i}: jam fibers {unknown} are not jammed in the step's pattern")
        if not (math.isfinite(jam_threshold) and jam_threshold > 0.0):
            raise ValueError(f"jam_threshold must be a finite number > 0 Pa, got {jam_threshold!r}")
        if not (math.isfinite(pressure_tolerance) and pressure_tolerance > 0.0):
            raise ValueError(f"pressure_tolerance must be a finite number > 0 Pa, got {pressure_tolerance!r}")
        if not (math.isfinite(dwell) and dwell >= 0.0):
            raise ValueError(f"dwell must be a finite number >= 0 s, got {dwell!r}")
        self.dwell, self._confirmed = dwell, None
        self.steps, self.jam_threshold, self.pressure_tolerance = list(steps), jam_threshold, pressure_tolerance
        self.resolve = resolve
        self.index, self.stage = 0, Stage.JAMMING
        self.lock_pressures: dict[str, float] = {}     # channel -> Pa gauge, the chamber pressure it jammed at
        self._since = 0.0

    @property
    def last(self) -> bool:
        return self.index == len(self.steps) - 1

    def _held(self) -> dict[str, float]:
        """The setpoints the chamber is held at while step ``index`` jams (the previous step's; 0 first)."""
        if self.index == 0:
            return {name: 0.0 for name in self.steps[0].chambers}
        return dict(self.steps[self.index - 1].chambers)

    def _jam(self, now: float) -> SequenceUpdate:
        step = self.steps[self.index]
        self.stage, self._since, self._confirmed = Stage.JAMMING, now, None
        return SequenceUpdate(Action.COMMAND, self.index, self.stage, dict(step.fibers), self._held(),
                              f"step {self.index + 1} of {len(self.steps)}: jamming {', '.join(step.jam) or 'nothing'}")

    def start(self, now: float) -> SequenceUpdate:
        """The first command: every fiber free, every chamber at 0 Pa (then step 1's fibers jam at rest)."""
        self.index, self.lock_pressures = 0, {}
        self.stage, self._since = Stage.RELEASING, now
        step = self.steps[0]
        return SequenceUpdate(Action.COMMAND, 0, self.stage, {f: False for f in step.fibers},
                              {c: 0.0 for c in step.chambers},
                              f"releasing every fiber and venting the chamber before step 1 of {len(self.steps)}")

    def update(self, now: float, vacuum: Mapping[str, float], chambers: Mapping[str, float]) -> SequenceUpdate:
        """One measured state: ``vacuum`` channel -> Pa magnitude (> 0: vacuum), ``chambers`` chamber ->
        filtered Pa gauge."""
        step = self.steps[self.index]
        if self.stage in (Stage.FINAL, Stage.FAILED):
            return SequenceUpdate(Action.WAIT, self.index, self.stage)
        elapsed = now - self._since
        if self.stage == Stage.RELEASING:
            jammed = [f for f in step.fibers if float(vacuum.get(f, 0.0)) > self.jam_threshold]
            high = {c: float(chambers.get(c, math.nan)) for c in step.chambers}
            if not jammed and all(math.isfinite(p) and p <= self.pressure_tolerance for p in high.values()):
                return self._jam(now)
            if elapsed > step.jam_timeout:
                self.stage = Stage.FAILED
                return SequenceUpdate(Action.FAILED, 0, self.stage, reason=(
                    f"not at rest within {step.jam_timeout:g} s before step 1 (jammed: {', '.join(jammed) or 'none'}; "
                    f"chambers {', '.join(f'{c} {p:.0f} Pa' for c, p in high.items())}, tolerance "
                    f"{self.pressure_tolerance:g} Pa)"))
            return SequenceUpdate(Action.WAIT, 0, self.stage)
        if self.stage == Stage.JAMMING:
            missing = [f for f in step.jam if not float(vacuum.get(f, 0.0)) > self.jam_threshold]
            if missing:
                if elapsed > step.jam_timeout:
                    self.stage = Stage.FAILED
                    worst = ", ".join(f"{f} {float(vacuum.get(f, 0.0)):.0f} Pa" for f in missing)
                    return SequenceUpdate(Action.FAILED, self.index, self.stage, reason=(
                        f"step {self.index + 1} of {len(self.steps)}: jam not confirmed within {step.jam_timeout:g} s "
                        f"(vacuum {worst}, jam_threshold {self.jam_threshold:g} Pa)"))
                return SequenceUpdate(Action.WAIT, self.index, self.stage)
            if self._confirmed is None:
                self._confirmed = now
                at = sum(float(chambers.get(c, 0.0)) for c in step.chambers) / max(len(step.chambers), 1)
                for f in step.jam:
                    self.lock_pressures[f] = at
            if now - self._confirmed < self.dwell:
                return SequenceUpdate(Action.WAIT, self.index, self.stage)
            at = self.lock_pressures[step.jam[0]] if step.jam else 0.0
            target = dict(step.chambers)
            if self.last:
                if self.resolve is not None:
                    target = {k: float(v) for k, v in self.resolve(dict(self.lock_pressures)).items()}
                self.stage, self._since = Stage.FINAL, now
                return SequenceUpdate(Action.FINAL, self.index, self.stage, dict(step.fibers), target,
                                      f"step {self.index + 1} of {len(self.steps)}: jammed at {at:.0f} Pa; final "
                                      f"pressure {', '.join(f'{v:.0f}' for v in target.values())} Pa")
            self.stage, self._since = Stage.INFLATING, now
            return SequenceUpdate(Action.COMMAND, self.index, self.stage, dict(step.fibers), target,
                                  f"step {self.index + 1} of {len(self.steps)}: jammed at {at:.0f} Pa; inflating")
        # INFLATING
        off = {c: float(chambers.get(c, math.nan)) - p for c, p in step.chambers.items()}
        if all(math.isfinite(d) and abs(d) <= self.pressure_tolerance for d in off.values()):
            self.index += 1
            return self._jam(now)
        if elapsed > step.jam_timeout:
            self.stage = Stage.FAILED
            text = ", ".join(f"{c} {d:+.0f} Pa" for c, d in off.items())
            return SequenceUpdate(Action.FAILED, self.index, self.stage, reason=(
                f"step {self.index + 1} of {len(self.steps)}: chamber not at its setpoint within "
                f"{step.jam_timeout:g} s ({text}, tolerance {self.pressure_tolerance:g} Pa)"))
        return SequenceUpdate(Action.WAIT, self.index, self.stage)
