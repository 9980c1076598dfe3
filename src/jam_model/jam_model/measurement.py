"""Measured valve state -> model inputs (pure: plain names and numbers, no messages).

Shared by the model node and the planner's closed loop, so both read a state the same way.
"""

from __future__ import annotations

import math

import numpy as np

from .channels import fiber_channel
from .scene import Scene

__all__ = ["StateError", "measured_inputs", "chamber_inputs", "chain_inputs"]


class StateError(ValueError):
    """A ValveState the model cannot use."""


def _pressures(kind: str, names, pressures, known) -> dict[str, float]:
    """name -> finite pressure (Pa gauge) for every channel in ``known``; nothing unknown, no repeats."""
    if len(names) != len(pressures):
        raise StateError(f"{kind}_names has {len(names)} entries, {kind}_pressure {len(pressures)}")
    known_set = set(known)
    for name in names:
        if name not in known_set:
            raise StateError(f"unknown {kind} {name!r} (not in the scene)")
    if len(set(names)) != len(names):
        raise StateError(f"a {kind} name is listed twice: {list(names)}")
    values = dict(zip(names, pressures))
    out = {}
    for name in known:
        if name not in values:
            raise StateError(f"{kind} {name!r} of the scene is missing from the state")
        p = float(values[name])
        if not math.isfinite(p):
            raise StateError(f"{kind} {name!r} pressure is {p}")
        out[name] = p
    return out


def measured_inputs(scene: Scene, names, pressures, threshold: float) -> dict[str, tuple[bool, float]]:
    """name -> (jammed, vacuum magnitude in Pa) for every fiber of the scene, from a state."""
    out = {}
    for name, p in _pressures("fiber", names, pressures, scene.fiber_names).items():
        vacuum = max(-p, 0.0)
        out[name] = (vacuum > threshold, vacuum)
    return out


def chamber_inputs(scene: Scene, names, pressures) -> dict[str, float]:
    """name -> chamber pressure (Pa gauge, >= 0) for every chamber of the scene."""
    # The model is one of inflation: sensor noise around 0 Pa gauge reads as 0.
    return {name: max(p, 0.0) for name, p in _pressures("chamber", names, pressures, scene.chamber_names).items()}


def chain_inputs(segments, fibers: dict, chambers: dict) -> tuple[list[np.ndarray], np.ndarray]:
    """forward_kinematics inputs of one chain: (a jammed pattern per segment, pressures in Pa),
    from the outputs of :func:`measured_inputs` and :func:`chamber_inputs`."""
    patterns = [np.array([fibers[fiber_channel(s.name, j)][0] for j in range(len(s.fiber_angles))]) for s in segments]
    return patterns, np.array([chambers[s.name] for s in segments])
