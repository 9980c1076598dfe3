"""Planner-side slip check: would a plan's taut fibers slip? (Note S2, eq 17)

Pure functions on top of ``jam_model.equilibrium`` and ``jam_model.slip``: the fiber
tensions of a plan come from the equilibrium segment model (whatever segment model planned
it: the kinematic rule has inextensible fibers and no tension of its own), each against the
slip tension at the fiber's vacuum: the reason a plan's fiber would carry more than
``(1 - margin)`` of its slip tension, and the largest usage. The planner's policy on it
(refuse, report, off) is ``equilibrium_plans.check_slip``.  SI units: N, Pa.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from jam_model.channels import fiber_channel
from jam_model.equilibrium import SegmentEquilibrium, segment_equilibrium
from jam_model.errors import ModelError
from jam_model.params import SegmentParams
from jam_model.scene import Scene
from jam_model.slip import FiberLoads, fiber_loads, slip_reason


__all__ = ["SLIP_POLICIES", "plan_fiber_loads", "plan_slip_reason"]

from jam_model.slip import SLIP_POLICIES  # noqa: E402  (one owner; re-exported here)


def _vacuum_of(scene: Scene, vacuums, i: int, q: int):
    if vacuums is None:
        return -scene.vacuum_pressure                     # one level: the scene's (Pa magnitude)
    v = np.asarray(vacuums[i], dtype=float)
    if v.ndim == 0:
        return float(v)
    if v.shape != (q,):
        raise ModelError(f"vacuums[{i}] must be one value or one per fiber ({q}), got shape {v.shape}")
    return v


def plan_fiber_loads(scene: Scene, segments: Sequence[SegmentParams], patterns, pressures,
                     vacuums=None) -> tuple[list[SegmentEquilibrium], list[FiberLoads]]:
    """Equilibrium state and fiber loads of every segment of a plan.  ``vacuums``: None (the
    scene's one level) or one entry per segment (a Pa magnitude, or one per fiber)."""
    states, loads = [], []
    for i, seg in enumerate(segments):
        mask = np.asarray(patterns[i], dtype=bool)
        dp = _vacuum_of(scene, vacuums, i, seg.n_fibers)
        st = segment_equilibrium(seg, scene.ogden, scene.fiber, mask, np.where(mask, dp, 0.0), float(pressures[i]))
        states.append(st)
        loads.append(fiber_loads(scene.fiber, mask, np.where(mask, dp, 0.0), st.fiber_tension))
    return states, loads


def plan_slip_reason(scene: Scene, segments: Sequence[SegmentParams], patterns, pressures, vacuums=None,
                     margin: float | None = None) -> tuple[str | None, float]:
    """(why the plan's fibers would slip or None, the largest tension / slip tension)."""
    m = scene.slip_margin if margin is None else margin
    _, loads = plan_fiber_loads(scene, segments, patterns, pressures, vacuums)
    worst = max((float(ld.usage.max()) if ld.usage.size else 0.0) for ld in loads)
    for seg, ld in zip(segments, loads):
        why = slip_reason(ld, m, names=[fiber_channel(seg.name, j) for j in range(seg.n_fibers)])
        if why:
            return why, worst
    return None, worst
