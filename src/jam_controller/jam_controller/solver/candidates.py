"""Kinematic classes of the patterns of a segment: one candidate per class.

The 2^q patterns of a segment fall into a few classes (same mode, bend direction and taut
half-angle, from ``jam_model.kinematics.classify_patterns``); each class is represented by its
pattern with the fewest jammed fibers (ties: the lexicographically smallest tuple of jammed
fiber indices).
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass

import numpy as np

from jam_model.kinematics import Mode, classify_patterns
from jam_model.params import SegmentParams

from .rotations import TWO_PI, circ_dist

#: Tolerance (rad) for grouping patterns into kinematic classes.
CLASS_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Candidate:
    """One kinematic class of the patterns of a segment."""

    segment: int
    index: int                    # position in ChainSolver.candidates[segment]
    mode: Mode
    direction: float              # rad in [0, 2 pi) (0 unless BEND)
    half_angle: float             # rad (0 unless BEND)
    pattern: tuple                # representative (bool per fiber)
    n_jammed: int
    members: int                  # number of raw patterns in the class

    @property
    def jammed(self) -> tuple:
        return tuple(i for i, b in enumerate(self.pattern) if b)



def pattern_key(mask_bits: tuple) -> tuple:
    """Sort key: fewest jammed fibers, then the lexicographically smallest jammed-index tuple."""
    idx = tuple(i for i, b in enumerate(mask_bits) if b)
    return (len(idx), idx)


@functools.lru_cache(maxsize=64)
def segment_classes(fiber_angles: tuple) -> tuple:
    """Group the 2^q patterns of a segment into kinematic classes (``classify_patterns``).

    Returns a tuple of (mode, direction in [0, 2 pi), half_angle, representative bits,
    members) in the order of their representatives (fewest fibers, then lexicographic)."""
    q = len(fiber_angles)
    masks = sorted(itertools.product((False, True), repeat=q), key=pattern_key)
    arr = np.array(masks, dtype=bool).reshape(len(masks), q)
    modes, phis, deltas = classify_patterns(fiber_angles, arr)
    classes: list = []    # [mode, direction, half_angle, rep, members]
    index: dict = {}      # quantized key -> class number
    quantum = 1e3 * CLASS_TOLERANCE
    nq = int(round(TWO_PI / quantum))
    for bits, md, ph, de in zip(masks, modes.tolist(), phis.tolist(), deltas.tolist()):
        mode = Mode(int(md))
        if mode == Mode.BEND:
            direction = float(np.mod(ph, TWO_PI))
            if direction >= TWO_PI - CLASS_TOLERANCE:
                direction = 0.0
            # classify_patterns can return -4e-16 for a single fiber (rounding of 2 pi - gap),
            # which curvature_and_arc_length refuses: clamp (work-around, see docs/planner.md)
            half = max(float(de), 0.0)
        else:
            direction, half = 0.0, 0.0
        kd, kh = int(round(direction / quantum)), int(round(half / quantum))
        found = None
        for dd in (-1, 0, 1):
            for dh in (-1, 0, 1):
                c = index.get((int(mode), (kd + dd) % nq, kh + dh))
                if c is not None and circ_dist(classes[c][1], direction) <= CLASS_TOLERANCE \
                        and abs(classes[c][2] - half) <= CLASS_TOLERANCE:
                    found = c
                    break
            if found is not None:
                break
        if found is None:
            index[(int(mode), kd % nq, kh)] = len(classes)
            classes.append([mode, direction, half, bits, 1])
        else:
            classes[found][4] += 1
    return tuple(tuple(c) for c in classes)


def segment_candidates(segment: SegmentParams, index: int = 0) -> list:
    """The kinematic classes of the patterns of one segment, as :class:`Candidate` s."""
    out = []
    for k, (mode, direction, half, bits, members) in enumerate(segment_classes(tuple(segment.fiber_angles))):
        out.append(Candidate(index, k, mode, direction, half, tuple(bits), int(sum(bits)), members))
    return out
