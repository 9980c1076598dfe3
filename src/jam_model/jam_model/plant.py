"""The simulated actuator (the "plant"): its true shape from the board's true pressures (pure).

The model node and the planner compute the shape with the scene's constants. A real actuator
has its own, which the paper does not pin down: the Ogden unit matched to the FEA's
Mooney-Rivlin modulus, the fiber radius (r = 12.5 mm against "r = R" in Note S3), the rest
length as built, and the stiffness of the free fibers (0 in the paper's kinematics, eq 9 gives
N k_s + k_m ~ 35 N/m). The plant takes each of them, defaulting to the scene's, and computes
the shape with the same functions the model uses (:func:`jam_model.chain_model.chain_model`),
so that with no override it is the model exactly, and with one it is a different actuator:

- ``segment_model``: ``kinematic`` (the paper's rule) or ``equilibrium`` (finite fiber stiffness);
- ``ogden_unit`` (Pa): mu_p = coefficients_p x this;
- ``fiber_radius`` (m): r of every segment (None: each segment's own);
- ``length_scale`` (1): every segment's rest length times this;
- ``unjammed_stiffness`` (N/m): each free fiber is a tension-only spring of this stiffness
  (equilibrium model only: the kinematic rule has no fiber stiffness);
- ``lock_lengths``: ``rest`` (every jammed fiber locked at its rest length, the paper's) or
  ``tracked``: the plant follows its true states (:meth:`Plant.observe`) and each fiber locks at
  its own length at the instant its true vacuum passes the jam threshold (between two states,
  interpolated linearly); unjamming clears the lock (docs/model.md, "Lock lengths").

A fiber counts as jammed when its true vacuum exceeds the scene's ``jam_threshold``, as in the
model. What the plant has that the model lacks is listed in docs/plant.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Mapping

import numpy as np

from .errors import ModelError
from .lock_tracker import LOCK_LENGTHS, LockState, lock_arrays
from .scene import SEGMENT_MODELS, Scene
from .channels import fiber_channel

__all__ = ["Plant", "PlantConstants", "plant_problem"]


@dataclass(frozen=True)
class PlantConstants:
    """The plant's own constants (SI units)."""

    segment_model: str                 # kinematic | equilibrium
    ogden_unit: float                  # Pa: mu_p = coefficients_p x this
    fiber_radius: float | None = None  # m: r of every segment (None: each segment's own)
    length_scale: float = 1.0          # 1: multiplies every segment's rest length
    unjammed_stiffness: float = 0.0    # N/m: tension-only spring of each free fiber (equilibrium only)
    lock_lengths: str = "rest"         # rest | tracked: a jammed fiber's lock length (lock_tracker.LOCK_LENGTHS)

    @classmethod
    def of_scene(cls, scene: Scene) -> "PlantConstants":
        """The scene's own constants: a plant that is the model."""
        return cls(segment_model=scene.segment_model, ogden_unit=scene.ogden.unit)

    def differences(self, scene: Scene) -> list[str]:
        """What differs from the scene, for people (empty: the plant is the model)."""
        out = []
        if self.segment_model != scene.segment_model:
            out.append(f"segment_model {self.segment_model} (scene: {scene.segment_model})")
        if self.ogden_unit != scene.ogden.unit:
            change = 100.0 * (self.ogden_unit / scene.ogden.unit - 1.0)
            out.append(f"Ogden unit {self.ogden_unit:.6g} Pa ({change:+.3g} % of the scene's)")
        if self.fiber_radius is not None and any(s.fiber_radius != self.fiber_radius for s in scene.segments):
            out.append(f"fiber radius {self.fiber_radius * 1e3:.4g} mm (scene: "
                       f"{', '.join(f'{s.fiber_radius * 1e3:.4g}' for s in scene.segments)} mm)")
        if self.length_scale != 1.0:
            out.append(f"rest lengths x {self.length_scale:.6g}")
        if self.unjammed_stiffness != 0.0:
            out.append(f"free fibers {self.unjammed_stiffness:.4g} N/m")
        if self.lock_lengths != "rest":
            out.append(f"lock lengths {self.lock_lengths} (each fiber locks at its length when it jams)")
        return out


def _finite(name: str, value, unit: str) -> str | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return f"{name} must be a finite number ({unit}), got {value!r}"
    return None


def plant_problem(scene: Scene, constants: PlantConstants) -> str | None:
    """Why a plant with these constants cannot stand for the scene's actuator (None: it can)."""
    c = constants
    if c.segment_model not in SEGMENT_MODELS:
        return f"segment_model must be one of {list(SEGMENT_MODELS)}, got {c.segment_model!r}"
    if c.lock_lengths not in LOCK_LENGTHS:
        return f"lock_lengths must be one of {list(LOCK_LENGTHS)}, got {c.lock_lengths!r}"
    for name, value, unit in (("ogden_unit", c.ogden_unit, "Pa"), ("length_scale", c.length_scale, "1"),
                              ("unjammed_stiffness", c.unjammed_stiffness, "N/m")):
        reason = _finite(name, value, unit)
        if reason:
            return reason
    if c.fiber_radius is not None:
        reason = _finite("fiber_radius", c.fiber_radius, "m")
        if reason:
            return reason
        if not c.fiber_radius > 0.0:
            return f"fiber_radius must be > 0 m, got {c.fiber_radius!r}"
    if not c.ogden_unit > 0.0:
        return f"ogden_unit must be > 0 Pa, got {c.ogden_unit!r}"
    if not c.length_scale > 0.0:
        return f"length_scale must be > 0, got {c.length_scale!r}"
    if c.unjammed_stiffness < 0.0:
        return f"unjammed_stiffness must be >= 0 N/m, got {c.unjammed_stiffness!r}"
    if c.unjammed_stiffness > 0.0 and c.segment_model != "equilibrium":
        return (f"unjammed_stiffness {c.unjammed_stiffness:g} N/m needs segment_model equilibrium: the kinematic rule "
                f"has no fiber stiffness (set segment_model first)")
    if scene.segments:
        from .actuator import limit_point

        ogden = replace(scene.ogden, unit=c.ogden_unit)
        for seg in scene.segments:
            _, p_limit = limit_point(ogden, seg.inner_radius, seg.wall_thickness)
            if scene.pressure_max >= p_limit:
                return (f"with Ogden unit {c.ogden_unit:.6g} Pa the limit-point pressure of segment {seg.name!r} is "
                        f"{p_limit:.6g} Pa, not above pressure_max {scene.pressure_max:.6g} Pa: the plant would burst")
    return None


class Plant:
    """The true actuator of a scene: its chains' tips from true fiber and chamber pressures."""

    def __init__(self, scene: Scene, constants: PlantConstants | None = None):
        constants = PlantConstants.of_scene(scene) if constants is None else constants
        problem = plant_problem(scene, constants)
        if problem:
            raise ModelError(f"plant: {problem}")
        self.constants = constants
        self.model_scene = scene
        segments = tuple(replace(s, length=s.length * constants.length_scale,
                                 fiber_radius=s.fiber_radius if constants.fiber_radius is None
                                 else constants.fiber_radius) for s in scene.segments)
        #: The scene with the plant's constants (a Scene: the same chain functions read it).
        self.scene = replace(scene, segments=segments, ogden=replace(scene.ogden, unit=constants.ogden_unit),
                             segment_model=constants.segment_model)
        self._chains = [(chain.name, self.scene.chain_segments(chain), chain.base) for chain in self.scene.chains]
        #: The fibers' locks after the true states observed so far (lock_lengths tracked).
        self.locks = LockState()
        self._last: tuple | None = None     # the last observed state: (time, vacuums, chambers, jammed)
        self._fiber_segment = {fiber_channel(seg.name, j): (seg, j) for seg in self.scene.segments
                               for j in range(len(seg.fiber_angles))}

    @property
    def tracks_locks(self) -> bool:
        return self.constants.lock_lengths == "tracked"

    def adopt(self, other: "Plant") -> None:
        """Take the lock history of another plant of the same scene (new constants, same actuator)."""
        self.locks, self._last = other.locks, other._last

    def observe(self, time: float, fiber_pressure: Mapping[str, float], chamber_pressure: Mapping[str, float]) -> None:
        """Follow the true state at ``time`` (s; pressures Pa gauge): a fiber whose true vacuum passed
        the jam threshold since the last state locks at its length at the crossing (the instant and the
        chamber pressures there interpolated linearly between the two states, fibers in the order they
        crossed), one that fell below it is released. Nothing is kept with ``lock_lengths: rest``."""
        if not self.tracks_locks:
            return
        from .measurement import StateError, chamber_inputs, measured_inputs

        threshold = self.scene.jam_threshold
        try:
            fibers = measured_inputs(self.scene, list(fiber_pressure), list(fiber_pressure.values()), threshold)
            chambers = chamber_inputs(self.scene, list(chamber_pressure), list(chamber_pressure.values()))
        except StateError as exc:
            raise ModelError(f"plant: {exc}") from None
        jammed = {n: j for n, (j, _) in fibers.items()}
        vacuums = {n: v for n, (_, v) in fibers.items()}
        stretches = {}
        new = self.locks.newly_jammed(jammed)
        if new and self._last is not None:
            stretches = self._stretches_at_crossing(new, jammed, vacuums, chambers, threshold)
        self.locks = self.locks.advance(jammed, stretches, time)
        self._last = (float(time), vacuums, chambers, jammed)

    def _stretches_at_crossing(self, new, jammed, vacuums, chambers, threshold) -> dict[str, float]:
        from .chain_model import segment_fiber_stretch

        _, vac0, ch0, jam0 = self._last
        fraction = {}
        for name in new:
            v0, v1 = vac0[name], vacuums[name]
            fraction[name] = min(max((threshold - v0) / (v1 - v0), 0.0), 1.0) if v1 != v0 else 1.0
        held = {n: jam0[n] and jammed[n] for n in jammed}            # released fibers go first
        locks = {n: lk.stretch for n, lk in self.locks.locks.items() if held.get(n, False)}
        out = {}
        for name in sorted(new, key=lambda n: fraction[n]):
            f = fraction[name]
            if name not in self._fiber_segment:      # a fiber of no segment (a membrane's): shapes nothing here
                out[name] = 1.0
                continue
            seg, j = self._fiber_segment[name]
            fibers = [fiber_channel(seg.name, i) for i in range(len(seg.fiber_angles))]
            pattern = np.array([held[n] for n in fibers])
            vac = np.array([(vac0[n] + f * (vacuums[n] - vac0[n])) if held[n] else 0.0 for n in fibers])
            pressure = ch0[seg.name] + f * (chambers[seg.name] - ch0[seg.name])
            lock = np.array([locks.get(n, 1.0) for n in fibers])
            stretch = segment_fiber_stretch(self.scene, seg, pattern, pressure, vac, lock,
                                            self.constants.unjammed_stiffness)
            out[name] = float(stretch[j])
            held[name] = True
            locks[name] = out[name]
        return out

    @property
    def chain_names(self) -> tuple[str, ...]:
        return tuple(name for name, _, _ in self._chains)

    def tips(self, fiber_pressure: Mapping[str, float], chamber_pressure: Mapping[str, float]) -> dict[str, np.ndarray]:
        """Chain name -> its tip (4, 4) in the scene's base frame (m), from the true pressures
        (Pa gauge) of every fiber and chamber of the scene, with the locks observed so far
        (``lock_lengths: tracked``; a jammed fiber with no lock observed is locked at rest). Raises
        ModelError when the plant has no shape there (a pressure past its limit point, an
        equilibrium that does not converge)."""
        from .chain_model import chain_vacuums
        from .measurement import StateError, chain_inputs, chamber_inputs, measured_inputs

        try:
            fibers = measured_inputs(self.scene, list(fiber_pressure), list(fiber_pressure.values()),
                                     self.scene.jam_threshold)
            chambers = chamber_inputs(self.scene, list(chamber_pressure), list(chamber_pressure.values()))
        except StateError as exc:
            raise ModelError(f"plant: {exc}") from None
        out = {}
        for name, segments, base in self._chains:
            patterns, pressures = chain_inputs(segments, fibers, chambers)
            locks = lock_arrays(segments, self.locks) if self.tracks_locks else None
            out[name] = self._chain_tip(segments, patterns, pressures, chain_vacuums(segments, fibers), base, locks)
        return out

    def _chain_tip(self, segments, patterns, pressures, vacuums, base, locks=None) -> np.ndarray:
        if self.constants.unjammed_stiffness > 0.0:
            from .equilibrium import equilibrium_chain

            pose, _ = equilibrium_chain(segments, patterns, pressures, vacuums, self.scene.ogden, self.scene.fiber,
                                        base=base, samples_per_segment=0,
                                        free_stiffness=self.constants.unjammed_stiffness, lock_stretch=locks)
        else:
            from .chain_model import chain_model

            pose = chain_model(self.scene, segments, patterns, pressures, vacuums, base=base, lock_stretch=locks).pose
        return np.array(pose.tips[-1], dtype=float)
