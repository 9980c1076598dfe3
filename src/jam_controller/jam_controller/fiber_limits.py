"""The fiber limits every chain plan is held to, whatever planned it (pure).

* **Strain** (Note S1): fibers were pulled to 12 mm of 120 mm, 10 % strain, "a factor of safety from
  performance degradation" (markedly degraded beyond 20 %). A jammed fiber's strain comes from the
  equilibrium segment model at the plan's pressures and vacuums (as for slip: the kinematic rule's
  fibers are inextensible and say nothing about it). A segment whose jammed fiber would pass the
  scene's ``strain_limit`` is stopped at the limit: its pressure is lowered to the highest one
  within it (``jam_model.equilibrium.strain_limited_pressure``) and the plan becomes APPROXIMATE with
  the reason. At 15 kPa an opposite pair would stretch 13.9 mm (11.6 %); it stops at 12.97 kPa.
* **Vacuum** (eq 6): its parameters were fitted on 0 to 40 kPa of vacuum; a plan asking for more
  than the scene's ``vacuum_fit_max`` is refused with the reason.

SI units: Pa (vacuums as magnitudes), m, rad.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from jam_model.channels import fiber_channel
from jam_model.equilibrium import segment_equilibrium, strain_limited_pressure, strain_reason
from jam_model.scene import Scene

__all__ = ["vacuum_reason", "stop_at_strain_limit"]


def _vacuum(scene: Scene, vacuums, i: int, mask: np.ndarray) -> np.ndarray:
    if vacuums is None:
        return np.where(mask, -scene.vacuum_pressure, 0.0)
    v = np.asarray(vacuums[i], dtype=float)
    return np.where(mask, np.broadcast_to(v, mask.shape), 0.0)


def vacuum_reason(scene: Scene, segments: Sequence, patterns, vacuums=None) -> str | None:
    """Why a plan's vacuums leave eq 6's fitted range (``vacuum_fit_max``), or None."""
    for i, seg in enumerate(segments):
        mask = np.asarray(patterns[i], dtype=bool)
        v = _vacuum(scene, vacuums, i, mask)
        if v.size and float(v.max()) > scene.vacuum_fit_max:
            j = int(np.argmax(v))
            return (f"{fiber_channel(seg.name, j)} would be jammed at {v[j]:.6g} Pa of vacuum, beyond the fitted "
                    f"range of eq 6 (vacuum_fit_max = {scene.vacuum_fit_max:.6g} Pa) by "
                    f"{v[j] - scene.vacuum_fit_max:.6g} Pa")
    return None


def stop_at_strain_limit(scene: Scene, segments: Sequence, patterns, pressures, vacuums=None):
    """(pressures, reason or None): every segment whose jammed fiber would be stretched past the
    scene's ``strain_limit`` at its pressure gets the highest pressure within the limit instead."""
    P = np.asarray(pressures, dtype=float).copy()
    reasons = []
    for i, seg in enumerate(segments):
        mask = np.asarray(patterns[i], dtype=bool)
        if not mask.any() or P[i] <= 0.0:
            continue
        dp = _vacuum(scene, vacuums, i, mask)
        st = segment_equilibrium(seg, scene.ogden, scene.fiber, mask, dp, float(P[i]))
        why = strain_reason(st, scene.strain_limit, [fiber_channel(seg.name, j) for j in range(seg.n_fibers)],
                            np.asarray(patterns[i], bool))
        if why:
            P[i] = strain_limited_pressure(seg, scene.ogden, scene.fiber, mask, dp, scene.strain_limit, float(P[i]))
            reasons.append(f"{why}; chamber {seg.name} stopped at {P[i]:.6g} Pa")
    return P, ("; ".join(reasons) if reasons else None)
