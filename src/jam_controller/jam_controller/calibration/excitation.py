"""An excitation that identifies the model's constants: which fibers to jam at which pressures (pure).

What each constant moves (docs/calibration.md): the Ogden unit moves the free stretch of eq 28,
hence the length of a free segment and both curvature and arc length of a bent one; the fiber
radius moves the curvature alone (kappa r, hence the arc length, does not depend on r in eq 29);
a rest length scales a segment's arc length. So the excitation mixes

- **free extension** of every segment at four pressure levels, each segment at a level of its
  own (their lengths add up along the chain: different levels tell them apart), every such
  assignment once before any comes again;
- **bending** of each segment by a single fiber or an adjacent pair (two half-angles delta in
  eq 29), at pressures spread over the range, the other segments bent or free.

One sample in three is a free extension; pressures run from ``low`` to ``high`` x the scene's
``pressure_max``, each bent segment held to the scene's fiber strain limit
(:func:`jam_controller.fiber_limits.stop_at_strain_limit`). Deterministic for a seed. Samples
are ordered so that consecutive ones share their pattern where they can (on a real actuator a
pattern changes with the chambers vented: fibers jam at rest length).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from jam_model.kinematics import Mode, pattern_geometry
from jam_model.scene import Scene
from jam_model.channels import fiber_channel

__all__ = ["Excitation", "design"]


@dataclass(frozen=True)
class Excitation:
    """One pose to hold and measure."""

    jammed: frozenset                   # fiber names jammed (at the scene's vacuum_pressure)
    pressures: Mapping[str, float]      # Pa gauge, every chamber of the scene
    kind: str                           # "free" (no fiber jammed) or "bend", for people


def _bending_options(seg) -> list[tuple[int, ...]]:
    """Single fibers and adjacent pairs (by angle) of a segment that bend it (not lock it)."""
    q = seg.n_fibers
    order = sorted(range(q), key=lambda j: seg.fiber_angles[j] % (2 * np.pi))
    options = [(j,) for j in range(q)]
    for a, b in zip(order, order[1:] + order[:1]):
        if a == b:
            continue
        mask = np.zeros(q, bool)
        mask[[a, b]] = True
        if pattern_geometry(seg.fiber_angles, mask).mode == Mode.BEND:
            options.append(tuple(sorted((a, b))))
    return options


def design(scene: Scene, count: int, seed: int = 0, low: float = 0.3, high: float = 1.0) -> list[Excitation]:
    """``count`` poses that identify the scene's constants (module docstring)."""
    from .. import fiber_limits

    if not scene.segments:
        raise ValueError(f"scene {scene.name!r} has no segment to calibrate")
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    if not 0.0 < low <= high <= 1.0:
        raise ValueError(f"pressure fractions must satisfy 0 < low <= high <= 1, got {low}, {high}")
    rng = np.random.default_rng(seed)
    levels = np.linspace(low, high, 4) * scene.pressure_max
    # free extensions: every segment at a level of its own, each assignment of distinct levels once (in an
    # order of the seed's) before any comes again; random levels when there are more segments than levels
    n = len(scene.segments)
    assignments = list(itertools.permutations(range(len(levels)), n)) if n <= len(levels) else []
    assignments = [assignments[i] for i in rng.permutation(len(assignments))]
    options = {s.name: _bending_options(s) for s in scene.segments}
    out = []
    for k in range(count):
        jammed: set[str] = set()
        pressures = {}
        if k % 3 == 0:
            free = k // 3
            chosen = assignments[free % len(assignments)] if assignments else rng.integers(len(levels), size=n)
            for seg, level in zip(scene.segments, chosen):
                pressures[seg.name] = float(levels[level])
            kind = "free"
        else:
            for seg in scene.segments:
                if rng.random() < 0.85:
                    choice = options[seg.name][int(rng.integers(len(options[seg.name])))]
                    jammed.update(fiber_channel(seg.name, j) for j in choice)
                pressures[seg.name] = float(rng.uniform(low, high) * scene.pressure_max)
            kind = "bend"
        for chain in scene.chains:
            segments = scene.chain_segments(chain)
            patterns = [np.array([fiber_channel(s.name, j) in jammed for j in range(s.n_fibers)]) for s in segments]
            limited, _ = fiber_limits.stop_at_strain_limit(scene, segments, patterns,
                                                           [pressures[s.name] for s in segments])
            for s, p in zip(segments, limited):
                pressures[s.name] = float(p)
        for name in scene.chamber_names:
            pressures.setdefault(name, 0.0)
        out.append(Excitation(frozenset(jammed), pressures, kind))
    out.sort(key=lambda e: (e.kind != "free", sorted(e.jammed), sum(e.pressures.values())))
    return out
