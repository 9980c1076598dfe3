"""Vacuum as a control: plans with one vacuum level per fiber, in the equilibrium model.

With the paper's kinematic rule a jammed fiber is inextensible whatever its vacuum, so the
vacuum is binary.  In the equilibrium model (``jam_model.equilibrium``) a fiber's stiffness
k_j(dp) (Note S2, eqs 6, 10/12) sets how much it stretches, so a pair of taut fibers at
different vacuums bends toward the stiffer one, and the vacuum changes the bend.  These
pure functions plan with it:

* :func:`binary_direction_plan` -- every pattern at the scene's one vacuum level (the
  baseline: what a board with one vacuum supply can do);
* :func:`graded_direction_plan` -- adjacent pairs and triples around the target azimuth,
  their vacuums chosen in the board's range by ``scipy.optimize.least_squares``;
* :func:`pose_plan` -- pressures (binary) or pressures and vacuums (graded) of given
  patterns, by least squares on the tip position.

Every plan is checked against slip (eq 17) with the scene's ``slip_margin``: a fiber
above (1 - margin) of its slip tension gets its vacuum raised to the smallest safe level
(within the range); a plan that still slips is INVALID with the reason.  A plan whose jammed
fiber would stretch past the scene's ``strain_limit`` (Note S1) stops at the limit: that
segment's pressure is lowered to the highest one within it, APPROXIMATE with the reason.
Vacuums stay within eq 6's fitted range (``vacuum_fit_max``); a capability beyond it is
refused.  Nothing here
sends anything: the planner node sends what these functions return.  SI units: Pa
(vacuums as magnitudes), m, rad, N.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from scipy.optimize import least_squares

from jam_model.channels import fiber_channel
from jam_model.equilibrium import equilibrium_chain, strain_limited_pressure, strain_reason
from jam_model.errors import ModelError
from jam_model.params import SegmentParams
from jam_model.scene import Scene
from jam_model.slip import FiberLoads, fiber_loads, minimum_safe_vacuum, slip_reason

from .plan_status import Status

__all__ = ["VacuumCapability", "GradedPlan", "capability_for", "binary_direction_plan", "graded_direction_plan",
           "pose_plan"]


@dataclass(frozen=True)
class VacuumCapability:
    """What the board can do with vacuum (``per_fiber``: one regulated level per fiber; False:
    one supply for every fiber) and the range the planner may use (Pa magnitudes)."""

    per_fiber: bool
    vacuum_min: float     # Pa
    vacuum_max: float     # Pa

    def __post_init__(self):
        if not 0.0 < self.vacuum_min <= self.vacuum_max:
            raise ModelError(f"vacuum range must satisfy 0 < vacuum_min <= vacuum_max (Pa), got "
                             f"[{self.vacuum_min:.6g}, {self.vacuum_max:.6g}]")


def capability_for(scene: Scene, per_fiber: bool, vacuum_max: float | None = None) -> VacuumCapability:
    """The default range: from 1.2 x jam_threshold (the model node must still count the
    fiber as jammed) to ``vacuum_max`` (default: the scene's ``vacuum_fit_max``, 40 kPa, the
    range eq 6 was fitted on; beyond it eq 6 extrapolates, 8x the 10 kPa stiffness at 73.8 kPa),
    the scene's own level always inside it.  A ``vacuum_max`` beyond ``vacuum_fit_max`` is
    refused (ModelError with how far beyond)."""
    level = -scene.vacuum_pressure
    lo = min(1.2 * scene.jam_threshold, level)
    hi = scene.vacuum_fit_max if vacuum_max is None else float(vacuum_max)
    if not math.isfinite(hi) or hi > scene.vacuum_fit_max:
        raise ModelError(f"vacuum_max = {hi:.6g} Pa is beyond the fitted range of eq 6 (vacuum_fit_max = "
                         f"{scene.vacuum_fit_max:.6g} Pa) by {hi - scene.vacuum_fit_max:.6g} Pa")
    return VacuumCapability(per_fiber, lo, max(hi, level))


def _vacuum_range_reason(scene: Scene, cap: VacuumCapability) -> str | None:
    if cap.vacuum_max > scene.vacuum_fit_max:
        return (f"the vacuum range reaches {cap.vacuum_max:.6g} Pa, beyond the fitted range of eq 6 "
                f"(vacuum_fit_max = {scene.vacuum_fit_max:.6g} Pa) by {cap.vacuum_max - scene.vacuum_fit_max:.6g} Pa")
    return None


def _strain_limit(scene: Scene, segs, patterns, pressures, vacuums, count: _Counter):
    """Pressures lowered where a jammed fiber would be stretched past the scene's strain_limit
    (each offending segment to the highest pressure within it), and the reason, or (pressures, None)."""
    P = np.asarray(pressures, dtype=float).copy()
    _, states = _chain(scene, segs, patterns, P, vacuums, count)
    reasons = []
    for i, (seg, st) in enumerate(zip(segs, states)):
        why = strain_reason(st, scene.strain_limit, [fiber_channel(seg.name, j) for j in range(seg.n_fibers)],
                            np.asarray(patterns[i], bool))
        if why:
            P[i] = strain_limited_pressure(seg, scene.ogden, scene.fiber, np.asarray(patterns[i], bool),
                                           vacuums[i], scene.strain_limit, float(P[i]))
            reasons.append(f"{why}; chamber {seg.name} stopped at {P[i]:.6g} Pa")
    return P, ("; ".join(reasons) if reasons else None)


@dataclass
class GradedPlan:
    status: Status
    patterns: list                 # one bool (q_i,) array per segment
    pressures: np.ndarray          # (n_seg,) Pa gauge
    vacuums: list                  # one (q_i,) array per segment, Pa magnitude (0 for free fibers)
    tip: np.ndarray                # (4, 4) in the chain base frame
    error: float                   # rad (direction plans) or m (pose plans)
    solve_time: float              # s
    evaluations: int               # equilibrium chain solves
    message: str
    states: list = field(default_factory=list)    # SegmentEquilibrium per segment
    loads: list = field(default_factory=list)     # FiberLoads per segment


# --------------------------------------------------------------------------- shared pieces
def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class _Counter:
    def __init__(self):
        self.n = 0


def _chain(scene: Scene, segs, patterns, pressures, vacuums, count: _Counter):
    count.n += 1
    pose, states = equilibrium_chain(segs, patterns, pressures, vacuums, scene.ogden, scene.fiber,
                                     samples_per_segment=0)
    return pose, states


def _loads(scene: Scene, patterns, vacuums, states) -> list[FiberLoads]:
    return [fiber_loads(scene.fiber, np.asarray(p, bool), v, st.fiber_tension)
            for p, v, st in zip(patterns, vacuums, states)]


def _make_safe(scene: Scene, segs, patterns, pressures, vacuums, cap: VacuumCapability, margin: float,
               count: _Counter):
    """Raise the vacuum of fibers above (1 - margin) of their slip tension to the smallest
    safe level (twice: a stiffer fiber takes a little more tension).  Returns (pose, states,
    loads, vacuums, reason or None)."""
    vac = [np.array(v, dtype=float) for v in vacuums]
    pose, states = _chain(scene, segs, patterns, pressures, vac, count)
    for _ in range(3):
        loads = _loads(scene, patterns, vac, states)
        names = [[fiber_channel(s.name, j) for j in range(s.n_fibers)] for s in segs]
        whys = [slip_reason(ld, margin, nm) for ld, nm in zip(loads, names)]
        if not any(whys):
            return pose, states, loads, vac, None
        changed = False
        for i, ld in enumerate(loads):
            for j in np.flatnonzero(ld.jammed & (ld.usage > 1.0 - margin)):
                try:
                    need = minimum_safe_vacuum(scene.fiber, float(ld.tension[j]) * 1.02, margin)
                except ModelError:
                    need = math.inf
                new = min(max(need, vac[i][j]), cap.vacuum_max)
                if not cap.per_fiber:
                    new_all = np.where(np.asarray(patterns[i], bool), max(new, float(vac[i].max())), 0.0)
                    changed |= bool(np.any(new_all != vac[i]))
                    vac[i] = new_all
                elif new > vac[i][j]:
                    vac[i][j] = new
                    changed = True
        if not changed:
            break
        pose, states = _chain(scene, segs, patterns, pressures, vac, count)
    loads = _loads(scene, patterns, vac, states)
    names = [[fiber_channel(s.name, j) for j in range(s.n_fibers)] for s in segs]
    why = next((w for w in (slip_reason(ld, margin, nm) for ld, nm in zip(loads, names)) if w), None)
    return pose, states, loads, vac, why


def _finish(scene, segs, patterns, pressures, vacuums, cap, margin, count, error_of, tol, t0, what):
    reach = _vacuum_range_reason(scene, cap)
    if reach:
        return GradedPlan(Status.INVALID, [np.zeros_like(np.asarray(p, bool)) for p in patterns],
                          np.zeros(len(segs)), [np.zeros(np.asarray(p).size) for p in patterns], np.eye(4), math.inf,
                          time.perf_counter() - t0, count.n, f"INVALID: refused, {reach}")
    pose, states, loads, vac, why = _make_safe(scene, segs, patterns, pressures, vacuums, cap, margin, count)
    pressures, stopped = _strain_limit(scene, segs, patterns, pressures, vac, count)
    if stopped:
        # lower pressure, lower tension: the slip check above still holds; re-solve the pose at the new pressures
        pose, states, loads, vac, why = _make_safe(scene, segs, patterns, pressures, vac, cap, margin, count)
    tip = np.asarray(pose.tips)[-1]
    err = float(error_of(tip, states))
    if why:
        return GradedPlan(Status.INVALID, [np.zeros_like(np.asarray(p, bool)) for p in patterns],
                          np.zeros(len(segs)), tip, err, time.perf_counter() - t0, count.n,
                          f"INVALID: the {what} plan's fibers would slip even at vacuum_max = "
                          f"{cap.vacuum_max:.6g} Pa: {why}", states, loads)
    status = Status.OK if err <= tol and not stopped else Status.APPROXIMATE
    message = f"{status.name}: {what} error {err:.3g}"
    if stopped:
        message += f" (stopped at the fiber strain limit: {stopped})"
    return GradedPlan(status, [np.asarray(p, bool).copy() for p in patterns], np.asarray(pressures, float).copy(),
                      vac, tip, err, time.perf_counter() - t0, count.n, message, states, loads)


# --------------------------------------------------------------------------- directions
@functools.lru_cache(maxsize=32)
def _binary_table(scene: Scene, seg_index: int, pressure: float):
    """(patterns, bend directions rad, bend angles rad) of every bending pattern of one
    segment at the scene's vacuum, in the equilibrium model."""
    seg = scene.segments[seg_index]
    q = seg.n_fibers
    dp = -scene.vacuum_pressure
    pats, dirs, bends = [], [], []
    for code in range(1, 1 << q):
        mask = np.array([(code >> j) & 1 for j in range(q)], dtype=bool)
        _, states = equilibrium_chain([seg], [mask], [pressure], [np.where(mask, dp, 0.0)], scene.ogden,
                                      scene.fiber, samples_per_segment=0)
        if states[0].bend_angle > 1e-6:
            pats.append(mask)
            dirs.append(states[0].direction)
            bends.append(states[0].bend_angle)
    return tuple(pats), np.array(dirs), np.array(bends)


def _direction_error(azimuth):
    def err(tip, states):
        return abs(_wrap(math.atan2(tip[1, 2], tip[0, 2]) - azimuth))
    return err


def binary_direction_plan(scene: Scene, azimuth: float, pressure: float | None = None, margin: float | None = None,
                          seg_index: int = 0) -> GradedPlan:
    """The pattern of one segment, every jammed fiber at the scene's vacuum, whose bend
    direction is nearest ``azimuth`` (rad) at ``pressure`` (default nominal_pressure): the
    'azimuth' direction mode with a board of one vacuum supply, in the equilibrium model."""
    t0 = time.perf_counter()
    P = scene.nominal_pressure if pressure is None else float(pressure)
    m = scene.slip_margin if margin is None else margin
    pats, dirs, bends = _binary_table(scene, seg_index, P)
    d = np.abs(_wrap(dirs - azimuth))
    order = np.lexsort((np.array([p.sum() for p in pats]), np.round(d, 9)))
    mask = pats[int(order[0])]
    seg = scene.segments[seg_index]
    cap = capability_for(scene, per_fiber=False)
    return _finish(scene, [seg], [mask], [P], [np.where(mask, -scene.vacuum_pressure, 0.0)], cap, m, _Counter(),
                   _direction_error(azimuth), 0.0, t0, "direction")


def _adjacent_candidates(seg: SegmentParams, azimuth: float):
    """Patterns of the fibers around the azimuth: the bracketing pair, and the two triples
    that extend it by one fiber on either side."""
    ang = np.mod(np.asarray(seg.fiber_angles), 2.0 * math.pi)
    order = np.argsort(ang)
    rel = np.mod(ang[order] - azimuth, 2.0 * math.pi)
    q = seg.n_fibers
    above = int(np.argmin(rel))                   # first fiber CCW from the azimuth (sorted index)
    below = (above - 1) % q
    out = []
    for idx in ([below, above], [below - 1, below, above], [below, above, above + 1]):
        mask = np.zeros(q, dtype=bool)
        mask[order[[i % q for i in idx]]] = True
        if mask.sum() == len(idx):
            out.append(mask)
    return out


def graded_direction_plan(scene: Scene, azimuth: float, capability: VacuumCapability,
                          pressure: float | None = None, margin: float | None = None, seg_index: int = 0,
                          tolerance: float = 1e-4) -> GradedPlan:
    """Bend direction ``azimuth`` (rad) at ``pressure`` (default nominal) with per-fiber
    vacuums: the binary plan, then adjacent pairs and triples around the azimuth whose
    vacuums (in the capability's range) least-squares fit the azimuth.  A board without
    per-fiber vacuum gets the binary plan.  ``tolerance`` (rad): OK within it."""
    t0 = time.perf_counter()
    reach = _vacuum_range_reason(scene, capability)
    if reach:
        q = scene.segments[seg_index].n_fibers
        return GradedPlan(Status.INVALID, [np.zeros(q, bool)], np.zeros(1), [np.zeros(q)], np.eye(4), math.inf,
                          time.perf_counter() - t0, 0, f"INVALID: refused, {reach}")
    best = binary_direction_plan(scene, azimuth, pressure, margin, seg_index)
    if not capability.per_fiber or best.error <= tolerance:
        return best
    P = scene.nominal_pressure if pressure is None else float(pressure)
    m = scene.slip_margin if margin is None else margin
    seg = scene.segments[seg_index]
    count = _Counter()
    lo, hi = capability.vacuum_min, capability.vacuum_max
    level = min(max(-scene.vacuum_pressure, lo), hi)
    pats, dirs, _ = _binary_table(scene, seg_index, P)
    off = _wrap(dirs - azimuth)
    near = []                                  # the binary patterns just below and just above
    for side in (off < 0.0, off > 0.0):
        ix = np.flatnonzero(side)
        near.extend(pats[int(i)] for i in ix[np.argsort(np.abs(off[ix]))[:2]])
    for mask in near + _adjacent_candidates(seg, azimuth):
        idx = np.flatnonzero(mask)

        def resid(x):
            vac = np.zeros(seg.n_fibers)
            vac[idx] = x
            _, states = _chain(scene, [seg], [mask], [P], [vac], count)
            return [_wrap(states[0].direction - azimuth)]

        for x0 in (np.full(idx.size, level),):
            try:
                sol = least_squares(resid, x0, bounds=(np.full(idx.size, lo), np.full(idx.size, hi)),
                                    x_scale=np.full(idx.size, hi - lo + 1.0), diff_step=1e-6, xtol=1e-12,
                                    ftol=1e-12, gtol=1e-12, max_nfev=12 * idx.size)
            except ModelError:
                continue
            if abs(sol.fun[0]) < best.error - 1e-12:
                vac = np.zeros(seg.n_fibers)
                vac[idx] = sol.x
                cand = _finish(scene, [seg], [mask], [P], [vac], capability, m, count, _direction_error(azimuth),
                               tolerance, t0, "direction")
                if cand.status != Status.INVALID and cand.error < best.error:
                    best = cand
            if best.error <= tolerance:
                break
        if best.error <= tolerance:
            break
    best.solve_time = time.perf_counter() - t0
    best.evaluations += count.n
    return best


# --------------------------------------------------------------------------- poses
def pose_plan(scene: Scene, segments: Sequence[SegmentParams], patterns, position, capability: VacuumCapability,
              start_pressures=None, graded: bool = True, margin: float | None = None,
              tolerance: float = 1e-3, max_nfev: int = 60) -> GradedPlan:
    """Tip position ``position`` (m, chain base frame) with the given patterns: chamber
    pressures in [0, pressure_max] (and, when ``graded`` and the board allows, every jammed
    fiber's vacuum in the capability's range) by least squares on the equilibrium chain's
    tip.  ``start_pressures``: e.g. the kinematic plan's.  ``tolerance`` (m): OK within it."""
    t0 = time.perf_counter()
    segs = list(segments)
    n = len(segs)
    m = scene.slip_margin if margin is None else margin
    target = np.asarray(position, dtype=float)
    masks = [np.asarray(p, dtype=bool) for p in patterns]
    level = min(max(-scene.vacuum_pressure, capability.vacuum_min), capability.vacuum_max)
    jam_idx = [np.flatnonzero(mk) for mk in masks]
    use_vac = graded and capability.per_fiber
    nv = sum(ix.size for ix in jam_idx) if use_vac else 0
    count = _Counter()
    p0 = np.full(n, 0.5 * scene.pressure_max) if start_pressures is None else np.clip(
        np.asarray(start_pressures, float), 0.0, scene.pressure_max)

    def unpack(x):
        P = x[:n] * scene.pressure_max
        vac, k = [], n
        for mk, ix in zip(masks, jam_idx):
            v = np.zeros(mk.size)
            if use_vac:
                v[ix] = x[k:k + ix.size]
                k += ix.size
            else:
                v[ix] = level
            vac.append(v)
        return P, vac

    def resid(x):
        P, vac = unpack(x)
        pose, _ = _chain(scene, segs, masks, P, vac, count)
        return np.asarray(pose.tips)[-1, :3, 3] - target

    x0 = np.concatenate([p0 / scene.pressure_max, np.full(nv, level)])
    lo = np.concatenate([np.zeros(n), np.full(nv, capability.vacuum_min)])
    hi = np.concatenate([np.full(n, 1.0), np.full(nv, capability.vacuum_max)])
    scale = np.concatenate([np.ones(n), np.full(nv, capability.vacuum_max - capability.vacuum_min + 1.0)])
    try:
        sol = least_squares(resid, np.clip(x0, lo, hi), bounds=(lo, hi), x_scale=scale, diff_step=1e-7,
                            xtol=1e-12, ftol=1e-14, gtol=1e-14, max_nfev=max_nfev)
        x = sol.x
    except ModelError:
        x = np.clip(x0, lo, hi)
    P, vac = unpack(x)

    def err(tip, states):
        return float(np.linalg.norm(tip[:3, 3] - target))

    return _finish(scene, segs, masks, P, vac, capability, m, count, err, tolerance, t0,
                   "graded pose" if use_vac else "binary pose")
