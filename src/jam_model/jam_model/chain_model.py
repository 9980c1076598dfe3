"""One chain from a measured (or planned) state, with the scene's segment model (pure).

The model node and the planner's closed loop both call this, so that they agree on the pose:
``segment_model: kinematic`` is the paper's rule (:func:`jam_model.kinematics.forward_kinematics`),
``equilibrium`` the finite-fiber-stiffness model (:func:`jam_model.equilibrium.equilibrium_chain`).
Fiber loads (tension, slip) always come from the equilibrium model: the kinematic rule has
inextensible fibers and no tension of its own. SI units: Pa, m, N.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from .channels import fiber_channel
from .equilibrium import equilibrium_chain, segment_equilibrium
from .errors import ModelError
from .kinematics import fiber_stretches, forward_kinematics, segment_state
from .params import SegmentParams
from .scene import Scene
from .slip import fiber_loads

__all__ = ["ChainModel", "FiberLoad", "chain_model", "chain_vacuums", "segment_fiber_stretch"]


@dataclass(frozen=True)
class FiberLoad:
    taut: bool
    extension: float       # m
    tension: float         # N
    slip_tension: float    # N (inf: never slips)
    usage: float           # 1, tension / slip_tension


@dataclass
class ChainModel:
    pose: object                       # ChainPose: tips, mode, stretch, curvature, direction, bend_angle, ...
    loads: dict                        # fiber name -> FiberLoad (only when asked for)


def chain_vacuums(segments: Sequence[SegmentParams], fibers: Mapping[str, tuple]) -> list[np.ndarray]:
    """Per segment, every fiber's vacuum magnitude (Pa) where it is jammed, 0 where it is free."""
    out = []
    for s in segments:
        row = [fibers[fiber_channel(s.name, j)] for j in range(len(s.fiber_angles))]
        out.append(np.array([v if jammed else 0.0 for jammed, v in row], dtype=float))
    return out


def chain_model(scene: Scene, segments: Sequence[SegmentParams], patterns, pressures, vacuums, *, base=None,
                samples_per_segment: int = 0, with_loads: bool = False, lock_stretch=None) -> ChainModel:
    """The chain's pose with the scene's segment model, and (``with_loads``) every fiber's load.

    patterns: one bool array per segment; pressures (n,) Pa gauge; vacuums: one array of vacuum
    magnitudes (Pa) per segment (0 for free fibers), e.g. from :func:`chain_vacuums`;
    lock_stretch: None (every jammed fiber locked at its rest length) or one (q_i,) array of lock
    stretches per segment (entries of free fibers ignored).
    """
    states = None
    if scene.segment_model == "equilibrium":
        pose, states = equilibrium_chain(segments, patterns, pressures, vacuums, scene.ogden, scene.fiber,
                                         base=base, samples_per_segment=samples_per_segment,
                                         lock_stretch=lock_stretch)
    elif scene.segment_model == "kinematic":
        pose = forward_kinematics(segments, patterns, pressures, scene.ogden, base=base,
                                  samples_per_segment=samples_per_segment, lock_stretch=lock_stretch)
    else:
        raise ModelError(f"segment_model {scene.segment_model!r} is neither kinematic nor equilibrium")
    loads = {}
    if with_loads:
        if states is None:
            states = [segment_equilibrium(s, scene.ogden, scene.fiber, patterns[i], vacuums[i], float(pressures[i]),
                                          lock_stretch=None if lock_stretch is None else lock_stretch[i])
                      for i, s in enumerate(segments)]
        for i, (s, st) in enumerate(zip(segments, states)):
            mask = np.asarray(patterns[i], dtype=bool)
            ld = fiber_loads(scene.fiber, mask, vacuums[i], st.fiber_tension)
            for j in range(len(s.fiber_angles)):
                loads[fiber_channel(s.name, j)] = FiberLoad(bool(st.taut[j]), float(st.fiber_extension[j]),
                                                            float(ld.tension[j]), float(ld.slip_tension[j]),
                                                            float(ld.usage[j]))
    return ChainModel(pose, loads)


def segment_fiber_stretch(scene: Scene, segment: SegmentParams, jammed, pressure: float, vacuum, lock_stretch=None,
                          free_stiffness: float = 0.0) -> np.ndarray:
    """Every fiber's stretch (its length over the rest length, (q,)) in one segment's state with the
    scene's segment model: jammed pattern, chamber pressure (Pa gauge), vacuum magnitudes (Pa, for
    the equilibrium model's stiffness), lock stretches of the jammed fibers (None: 1). A fiber
    that jams in this state locks at its entry."""
    if scene.segment_model == "equilibrium":
        st = segment_equilibrium(segment, scene.ogden, scene.fiber, jammed, vacuum, float(pressure), free_stiffness,
                                 lock_stretch=lock_stretch)
        return np.array(st.fiber_stretch, dtype=float)
    st = segment_state(segment, scene.ogden, jammed, float(pressure), lock_stretch=lock_stretch)
    return np.asarray(fiber_stretches(segment, st.curvature, st.direction, st.arc_length), dtype=float)
