"""Measured valve state -> model inputs (pure: plain names and numbers, no messages).

Shared by the model node and the planner's closed loop, so both read a state the same way.
"""

from __future__ import annotations

import math

from .scene import Scene

__all__ = ["StateError", "measured_inputs", "chamber_inputs"]


class StateError(ValueError):
    """A ValveState the model cannot use."""


def _no_unknown(kind: str, names, known) -> None:
    known = set(known)
    for name in names:
        if name not in known:
            raise StateError(f"unknown {kind} {name!r} (not in the scene)")
    if len(set(names)) != len(names):
        raise StateError(f"a {kind} name is listed twice: {list(names)}")


def measured_inputs(scene: Scene, names, pressures, threshold: float) -> dict[str, tuple[bool, float]]:
    """name -> (jammed, vacuum magnitude in Pa) for every fiber of the scene, from a state."""
    if len(names) != len(pressures):
        raise StateError(f"fiber_names has {len(names)} entries, fiber_pressure {len(pressures)}")
    values = dict(zip(names, pressures))
    _no_unknown("fiber", names, scene.fiber_names)
    out = {}
    for name in scene.fiber_names:
        if name not in values:
            raise StateError(f"fiber {name!r} of the scene is missing from the state")
        p = float(values[name])
        if not math.isfinite(p):
            raise StateError(f"fiber {name!r} pressure is {p}")
        vacuum = max(-p, 0.0)
        out[name] = (vacuum > threshold, vacuum)
    return out


def chamber_inputs(scene: Scene, names, pressures) -> dict[str, float]:
    """name -> chamber pressure (Pa gauge, >= 0) for every chamber of the scene."""
    if len(names) != len(pressures):
        raise StateError(f"chamber_names has {len(names)} entries, chamber_pressure {len(pressures)}")
    values = dict(zip(names, pressures))
    _no_unknown("chamber", names, scene.chamber_names)
    out = {}
    for name in scene.chamber_names:
        if name not in values:
            raise StateError(f"chamber {name!r} of the scene is missing from the state")
        p = float(values[name])
        if not math.isfinite(p):
            raise StateError(f"chamber {name!r} pressure is {p}")
        # The model is one of inflation: sensor noise around 0 Pa gauge reads as 0.
        out[name] = max(p, 0.0)
    return out
