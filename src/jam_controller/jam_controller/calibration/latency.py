"""The latency of tip measurements, fitted from when the tip moves (pure).

The stack's contract is that a tip is stamped with the instant it was there (the simulation does
so; docs/plant.md); a motion-capture system that stamps on arrival is late by its pipeline's
latency. Settled poses cannot show a latency (nothing moves), the transients between them can:
the measured tip starts to move when the measured pressures do, one latency later in its stamps.

:func:`estimate_latency` predicts the tip of every state with the scene's model and finds the
latency that best lines up the measured tip's *speed* with the predicted one (the normalised
correlation of the step lengths between consecutive measurements). Speeds, not positions: a
model whose constants are off moves the tip by other amounts to other places, but at the same
instants. The resolution is the state period (a tip pairs with the newest state at or before its
stamp less the latency).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from jam_model.errors import ModelError
from jam_model.scene import Scene

from .samples import SampleError, StateRecord, TipRecord

__all__ = ["MOTION", "estimate_latency"]

#: m: the model's tip must move by more than this between two states somewhere for a latency to be fitted,
#: and by ten times its median step (the pressure sensors' noise moves the predicted tip too)
MOTION = 1e-3


def _state_tips(scene: Scene, states: Sequence[StateRecord]) -> dict[str, np.ndarray]:
    """chain -> (n_states, 3) m, the model's tip at each state (nan where it has none)."""
    from .fit import predict_tips
    from .samples import Sample

    out = {c.name: np.full((len(states), 3), np.nan) for c in scene.chains}
    for k, state in enumerate(states):
        if state.vented:
            continue
        for chain in out:
            sample = Sample(chain, dict(zip(state.fiber_names, state.fiber_pressure)),
                            dict(zip(state.chamber_names, state.chamber_pressure)), (0.0, 0.0, 0.0))
            try:
                out[chain][k] = predict_tips(scene, [sample])[0]
            except (ModelError, ValueError):
                pass
    return out


def estimate_latency(scene: Scene, states: Sequence[StateRecord], tips: Sequence[TipRecord],
                     max_latency: float = 0.5, step: float = 1e-3) -> float:
    """s: the latency in [0, max_latency] (searched every ``step`` s) that lines up the measured
    tips' motion with the model's (module docstring). Raises SampleError when the data have no
    motion to line up."""
    states = sorted(states, key=lambda s: s.stamp)
    stamps = np.array([s.stamp for s in states])
    predicted = _state_tips(scene, states)
    by_chain: dict[str, list[TipRecord]] = {}
    for tip in tips:
        by_chain.setdefault(tip.chain, []).append(tip)
    candidates = np.arange(0.0, max_latency + 0.5 * step, step)
    score = np.zeros(len(candidates))
    steps = [np.linalg.norm(np.diff(p, axis=0), axis=1) for p in predicted.values()]
    steps = [step[np.isfinite(step)] for step in steps]
    if not any(len(step) and step.max() > max(MOTION, 10.0 * float(np.median(step))) for step in steps):
        raise SampleError("the latency cannot be fitted: the model's tip never moves by more than its noise between "
                          "two states (only settled poses); give it (--latency SECONDS)")
    for chain, chain_tips in by_chain.items():
        chain_tips.sort(key=lambda t: t.stamp)
        t = np.array([m.stamp for m in chain_tips])
        speed_measured = np.linalg.norm(np.diff(np.array([m.position for m in chain_tips]), axis=0), axis=1)
        for i, latency in enumerate(candidates):
            k = np.searchsorted(stamps, t - latency, side="right") - 1
            valid = k >= 0
            p = np.where(valid[:, None], predicted[chain][np.clip(k, 0, None)], np.nan)
            speed_model = np.linalg.norm(np.diff(p, axis=0), axis=1)
            ok = np.isfinite(speed_model) & np.isfinite(speed_measured)
            if not ok.any():
                continue
            a, b = speed_measured[ok], speed_model[ok]
            norm = np.linalg.norm(a) * np.linalg.norm(b)
            if norm > 0:
                score[i] += float(a @ b) / norm
    return float(candidates[int(np.argmax(score))])
