"""Fig S8 of the paper as the model predicts it, and the direction limit of binary jamming.

Fig S8's caption: "Single actuator going in 24 directions in FEA. The coordinates are the final
x-y-z locations of the end effector." With 8 fibers there are 24 natural patterns: the 8
single fibers, the 8 pairs of adjacent fibers and the 8 triples of adjacent fibers (the figure
is not in the text; Note S5 says the FEA also used partially jammed fibers, which the binary
model cannot represent). ``natural_patterns`` lists them and ``fig_s8_points`` gives each
one's end-effector position at a chamber pressure (10 kPa in the paper's FEA) from
``forward_kinematics``.

The binary model bends only toward the midpoints of covering arcs: with q evenly spaced fibers,
2q azimuths (22.5 deg apart for q = 8). ``binary_direction_error`` measures how far equally
spaced target azimuths are from the nearest of them: a limit of binary jamming, not a failure
of a planner (a planner can only pick among these azimuths). Pure: numpy and the model only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ModelError
from .kinematics import Mode, forward_kinematics, pattern_geometry
from .params import OgdenParams, SegmentParams

__all__ = ["NaturalPattern", "natural_patterns", "fig_s8_points", "DirectionError", "binary_direction_error",
           "FigS8Reading", "FIG_S8_ASSUMED", "fig_s8_reading"]


@dataclass(frozen=True)
class NaturalPattern:
    label: str                     # e.g. "f3", "f3+f4", "f2+f3+f4"
    jammed: tuple[bool, ...]       # one per fiber
    tip: tuple[float, float, float] = (0.0, 0.0, 0.0)   # m, end effector in the segment base frame
    bend_direction: float = 0.0    # rad, phi of the pattern


def natural_patterns(fiber_count: int = 8, runs: tuple[int, ...] = (1, 2, 3)) -> list[NaturalPattern]:
    """The patterns of ``runs`` adjacent fibers (default 1, 2 and 3: 3 q patterns; q >= 4 fibers), in
    that order."""
    if isinstance(fiber_count, bool) or not isinstance(fiber_count, int) or fiber_count < 4:
        raise ModelError(f"fiber_count must be an integer >= 4, got {fiber_count!r}")
    if not runs or any(isinstance(r, bool) or not isinstance(r, int) or not 1 <= r < fiber_count for r in runs):
        raise ModelError(f"runs must be integers in [1, {fiber_count - 1}], got {runs!r}")
    out = []
    for run in runs:
        for start in range(fiber_count):
            members = [(start + k) % fiber_count for k in range(run)]
            jammed = tuple(j in members for j in range(fiber_count))
            out.append(NaturalPattern("+".join(f"f{j}" for j in members), jammed))
    return out


def fig_s8_points(segment: SegmentParams | None = None, pressure: float = 10e3,
                  ogden: OgdenParams | None = None, runs: tuple[int, ...] = (1, 2, 3)) -> list[NaturalPattern]:
    """End-effector position (m) of every natural pattern (``runs`` adjacent fibers) at ``pressure`` (Pa gauge)."""
    seg = SegmentParams() if segment is None else segment
    pats = natural_patterns(len(seg.fiber_angles), runs)
    masks = np.array([p.jammed for p in pats])
    pose = forward_kinematics([seg], [masks], np.full((len(pats), 1), float(pressure)), ogden,
                              samples_per_segment=0)
    tips = pose.tip[:, :3, 3]
    out = []
    for p, tip in zip(pats, tips):
        g = pattern_geometry(seg.fiber_angles, list(p.jammed))
        out.append(NaturalPattern(p.label, p.jammed, tuple(float(v) + 0.0 for v in tip),   # no -0.0
                                  g.direction if g.mode == Mode.BEND else 0.0))
    return out


@dataclass(frozen=True)
class DirectionError:
    targets: tuple[float, ...]     # rad, target azimuths
    errors: tuple[float, ...]      # rad, distance to the nearest azimuth a binary pattern bends toward
    worst: float                   # rad
    median: float                  # rad
    reachable: tuple[float, ...]   # rad, the azimuths binary patterns bend toward, sorted


def binary_direction_error(fiber_angles, target_count: int = 24) -> DirectionError:
    """Direction error of the binary model for ``target_count`` equally spaced azimuths.

    The reachable azimuths are the bend directions of every pattern that bends (all 2^q
    patterns, q <= 16), so the result does not depend on any planner.
    """
    angles = tuple(float(a) for a in fiber_angles)
    q = len(angles)
    if not 1 <= q <= 16:
        raise ModelError(f"binary_direction_error takes 1 to 16 fibers, got {q}")
    if isinstance(target_count, bool) or not isinstance(target_count, int) or target_count < 1:
        raise ModelError(f"target_count must be an integer >= 1, got {target_count!r}")
    dirs = set()
    for bits in range(1, 2 ** q):
        g = pattern_geometry(angles, [bool(bits >> j & 1) for j in range(q)])
        if g.mode == Mode.BEND:
            dirs.add(round(g.direction % (2 * math.pi), 12))
    reachable = np.array(sorted(dirs))
    targets = 2 * math.pi * np.arange(target_count) / target_count
    diff = np.abs(np.remainder(targets[:, None] - reachable[None, :] + math.pi, 2 * math.pi) - math.pi)
    errors = diff.min(axis=1)
    return DirectionError(tuple(targets.tolist()), tuple(errors.tolist()), float(errors.max()),
                          float(np.median(errors)), tuple(reachable.tolist()))


@dataclass(frozen=True)
class FigS8Reading:
    """One reading of Fig S8's "24 directions": a fiber count and the patterns that make the 24 points."""

    fiber_count: int
    runs: tuple[int, ...]              # adjacent-fiber run lengths of the patterns
    points: tuple[NaturalPattern, ...]
    directions: int                    # distinct bend azimuths among the points

    @property
    def label(self) -> str:
        names = {1: "singles", 2: "adjacent pairs", 3: "adjacent triples"}
        return f"{self.fiber_count} fibers: " + ", ".join(f"{self.fiber_count} {names.get(r, f'runs of {r}')}"
                                                          for r in self.runs)


# The reading the shipped omni scene takes: Movie S2's actuator has 8 fibers; its 24 natural patterns
# (singles, pairs, triples) are Fig S8's 24 points, though only 16 of their directions differ.
FIG_S8_ASSUMED = 8


def fig_s8_reading(segment: SegmentParams, pressure: float = 10e3, ogden: OgdenParams | None = None) -> FigS8Reading:
    """Fig S8 read for ``segment``'s fiber count q: runs of 1, 2, ... adjacent fibers until there are
    24 patterns or more (8 fibers: singles, pairs and triples, 16 directions; 12 fibers: singles and
    pairs, 24 directions)."""
    q = len(segment.fiber_angles)
    runs = tuple(range(1, min(math.ceil(24 / q), q - 1) + 1))
    points = fig_s8_points(segment, pressure, ogden, runs)
    directions = len({round(p.bend_direction % (2 * math.pi), 9) for p in points})
    return FigS8Reading(q, runs, tuple(points), directions)
