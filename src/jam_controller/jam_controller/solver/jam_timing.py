"""Jam timing: direction targets of one segment reached by jamming fibers mid-inflation (pure).

With on/off valves and one vacuum level a segment's static patterns bend toward a few directions
only (16 for 8 fibers). A fiber jammed while the segment is inflated locks at the length it has
then (docs/model.md, "Lock lengths"); two fibers locked at different lengths point the bend
between them, closer to the shorter one. A *plan* here is a sequence of steps; each step jams
some fibers at the chamber pressure the previous step ended at (0 for the first: at rest), then
brings the chamber to its own pressure:

* **one step** (the paper's static plan): jam a pattern at rest, inflate to P;
* **two steps**: jam fiber f1 at rest, inflate to p2; jam fiber f2 (adjacent) at p2, where its
  length in the bent segment is its lock length; inflate to P. With f1 locked at rest and f2
  locked longer the bend points between f1 and the pair's midpoint; p2 and P are found by
  nested brentq (the direction's sign change over p2, the bend angle's over P).

:class:`JamTimingSolver` returns the plan with the fewest steps that reaches the target (error
within ``reach_tolerance``), the static plan when it is as good as the best (``TIE``), and
otherwise the smallest error. Every prediction is the segment model's own (kinematic rule or
equilibrium model at the scene's one vacuum level), with the lock stretches. SI units: Pa, rad.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from jam_model.actuator import _check_ogden
from jam_model.errors import ModelError
from jam_model.kinematics import Mode, arc_transform, fiber_stretches, segment_state
from jam_model.params import FiberParams, OgdenParams, SegmentParams

from .candidates import segment_candidates
from .rotations import TWO_PI, angle_between, wrap_angle

__all__ = ["JamStep", "JamTimingPlan", "JamTimingSolver", "TIE", "target_vector"]

#: rad: a plan with more steps must beat the static plan by more than this to be chosen.
TIE = 1e-9
#: Pa: the solves stop at this pressure resolution.
_XTOL = 1e-9


@dataclass(frozen=True)
class JamStep:
    """One step: the fibers in ``jam`` jam at ``jam_pressure`` (the previous step's pressure; 0 at
    rest), then the chamber goes to ``pressure`` with ``pattern`` jammed."""

    pattern: tuple[bool, ...]         # every fiber jammed during the step
    jam: tuple[int, ...]              # fibers that jam at the start of the step
    jam_pressure: float               # Pa gauge, the chamber pressure at which they jam
    pressure: float                   # Pa gauge, the chamber setpoint of the step
    lock_stretch: tuple[float, ...]   # 1, each fiber's predicted lock stretch (0: free)
    bend_angle: float                 # rad, predicted at the end of the step
    direction: float                  # rad, bend direction in [-pi, pi), predicted at the end of the step
    tip: np.ndarray                   # (4, 4) predicted tip at the end of the step, planning frame (m)


@dataclass(frozen=True)
class JamTimingPlan:
    steps: tuple[JamStep, ...]
    error: float                      # rad, angle between the predicted tip axis and the target
    static_error: float               # rad, the static plan's error (the one-step plan)
    solve_time: float                 # s, wall time
    evaluations: int                  # segment-model evaluations
    message: str

    @property
    def static(self) -> bool:
        return len(self.steps) == 1


def target_vector(bend_angle: float, azimuth: float) -> np.ndarray:
    """Unit tip axis of a segment bent by ``bend_angle`` toward ``azimuth`` (its base frame)."""
    s = math.sin(bend_angle)
    return np.array([s * math.cos(azimuth), s * math.sin(azimuth), math.cos(bend_angle)])


class _Model:
    """The segment model: (bend angle, direction, fiber stretches, tip) of a pattern, a pressure and
    the lock stretches, with a count of evaluations."""

    def __init__(self, seg: SegmentParams, ogden: OgdenParams, model: str, fiber: FiberParams | None,
                 vacuum: float):
        self.seg, self.ogden, self.model, self.fiber, self.vacuum = seg, ogden, model, fiber, vacuum
        self.count = 0

    def state(self, pattern: np.ndarray, pressure: float, locks: np.ndarray | None):
        self.count += 1
        if self.model == "equilibrium":
            from jam_model.equilibrium import segment_equilibrium

            st = segment_equilibrium(self.seg, self.ogden, self.fiber, pattern, self.vacuum, pressure,
                                     lock_stretch=locks)
            return st.bend_angle, st.direction, np.asarray(st.fiber_stretch, dtype=float), st
        st = segment_state(self.seg, self.ogden, pattern, pressure, lock_stretch=locks)
        return st.bend_angle, st.direction, None, st

    def stretch_of(self, pattern, pressure, locks, j: int) -> float:
        _, _, fs, st = self.state(pattern, pressure, locks)
        if fs is None:
            fs = fiber_stretches(self.seg, st.curvature, st.direction, st.arc_length)
        return float(fs[j])

    def tip(self, pattern, pressure, locks) -> tuple[float, float, np.ndarray]:
        bend, phi, _, st = self.state(pattern, pressure, locks)
        return bend, phi, arc_transform(st.curvature, st.direction, st.arc_length)


class JamTimingSolver:
    """Jam-timing plans for direction targets of one segment (see the module docstring).

    segment, ogden: the segment and its wall; pressure_max: Pa, the largest chamber pressure a plan
    may use (below the limit point); model: ``kinematic`` (the paper's rule with lock lengths) or
    ``equilibrium`` (with ``fiber`` parameters and the one ``vacuum`` magnitude, Pa, of binary
    valves); base: (4, 4) pose of the segment base in the planning frame (None: identity);
    reach_tolerance: rad, a plan within it of the target reaches it (fewest steps first).
    """

    def __init__(self, segment: SegmentParams, ogden: OgdenParams | None = None, pressure_max: float = 15e3, *,
                 model: str = "kinematic", fiber: FiberParams | None = None, vacuum: float = 10e3, base=None,
                 reach_tolerance: float = 1e-4):
        if not isinstance(segment, SegmentParams):
            raise ModelError(f"segment must be a SegmentParams, got {type(segment).__name__}")
        if model not in ("kinematic", "equilibrium"):
            raise ModelError(f"model must be kinematic or equilibrium, got {model!r}")
        ogden = _check_ogden(ogden)
        from jam_model.actuator import limit_point

        _, p_limit = limit_point(ogden, segment.inner_radius, segment.wall_thickness)
        pmax = float(pressure_max)
        if not (math.isfinite(pmax) and 0.0 < pmax < p_limit):
            raise ModelError(f"pressure_max must be in (0, {p_limit:.6g}) Pa (the limit point of eq 28), got "
                             f"{pressure_max!r}")
        tol = float(reach_tolerance)
        if not (math.isfinite(tol) and tol >= 0.0):
            raise ModelError(f"reach_tolerance must be >= 0 rad, got {reach_tolerance!r}")
        vac = float(vacuum)
        if model == "equilibrium" and not (math.isfinite(vac) and vac > 0.0):
            raise ModelError(f"vacuum must be a magnitude > 0 Pa for the equilibrium model, got {vacuum!r}")
        self.segment, self.ogden, self.pressure_max, self.reach_tolerance = segment, ogden, pmax, tol
        self.base = np.eye(4) if base is None else np.array(base, dtype=float)
        self._model = _Model(segment, ogden, model, fiber, vac)
        self.q = segment.n_fibers
        self._classes = [c for c in segment_candidates(segment) if c.mode == Mode.BEND]

    # ------------------------------------------------------------------ requests
    def solve(self, bend_angle: float, azimuth: float) -> JamTimingPlan:
        """The plan for a tip axis bent by ``bend_angle`` (rad, [0, pi)) toward ``azimuth`` (rad)
        in the segment's base frame."""
        t0 = time.perf_counter()
        theta, phi = float(bend_angle), float(azimuth)
        if not (math.isfinite(theta) and math.isfinite(phi)):
            raise ModelError(f"bend angle and azimuth must be finite, got {bend_angle!r}, {azimuth!r}")
        if not 0.0 <= theta < math.pi:
            raise ModelError(f"bend angle must be in [0, pi) rad, got {theta!r}")
        self._model.count = 0
        target = target_vector(theta, phi)
        static = self._static(target, theta, phi)
        best = static
        if static[0] > self.reach_tolerance and self.q >= 2 and theta > 0.0:
            for f1, f2 in self._pairs(phi):
                plan = self._two_steps(target, theta, phi, f1, f2)
                if plan is not None and plan[0] < best[0] - TIE:
                    best = plan
                if best[0] <= self.reach_tolerance:
                    break
        error, steps = best
        kind = "static plan" if len(steps) == 1 else f"{len(steps)} steps (jam timing)"
        message = (f"{kind}: direction error {error:.3g} rad"
                   + ("" if len(steps) == 1 else f" (static plan: {static[0]:.3g} rad)"))
        return JamTimingPlan(steps=tuple(steps), error=error, static_error=static[0],
                             solve_time=time.perf_counter() - t0, evaluations=self._model.count, message=message)

    def solve_vector(self, direction) -> JamTimingPlan:
        """The plan for a tip axis (3-vector in the planning frame, need not be unit)."""
        v = np.asarray(direction, dtype=float).reshape(-1)
        n = float(np.linalg.norm(v)) if v.size == 3 else math.nan
        if not (v.size == 3 and np.isfinite(v).all() and n > 1e-12):
            raise ModelError(f"direction must be a finite nonzero 3-vector, got {direction!r}")
        local = self.base[:3, :3].T @ (v / n)
        return self.solve(math.atan2(math.hypot(local[0], local[1]), local[2]), math.atan2(local[1], local[0]))

    def relocked(self, plan: JamTimingPlan, jam_pressures, bend_angle: float):
        """(final pressure Pa, lock stretches (q,), 1 for free fibers, tip (4, 4)) of ``plan`` when its
        fibers jammed at the measured ``jam_pressures`` (fiber index -> Pa gauge; a fiber not given jams at its planned
        pressure) instead of the planned ones. Each fiber locks at its stretch at that pressure in the
        state before it jammed (the previous steps' pattern and locks; at or below 0 Pa: at rest, 1);
        the last step's pressure is re-solved for ``bend_angle`` (rad, one brentq)."""
        m = self._model
        locks = np.ones(self.q)
        pattern, before = np.zeros(self.q, dtype=bool), None
        p = 0.0
        for step in plan.steps:
            p = max(float(jam_pressures.get(step.jam[0], step.jam_pressure)) if step.jam else step.jam_pressure, 0.0)
            if not math.isfinite(p):
                raise ModelError(f"jam pressures must be finite, got {jam_pressures!r}")
            for f in step.jam:
                pf = max(float(jam_pressures.get(f, step.jam_pressure)), 0.0)
                locks[f] = 1.0 if pf <= 0.0 else m.stretch_of(pattern, pf, before, f)
            pattern, before = np.array(step.pattern, dtype=bool), locks.copy()
        P = self._pressure_for_bend(pattern, locks, float(bend_angle), min(p, self.pressure_max))
        _, _, tip = m.tip(pattern, P, locks)
        return P, locks, self.base @ tip

    # ------------------------------------------------------------------ the static plan
    def _static(self, target, theta, phi):
        """(error, [step]) of the best one-step plan: each bend class at the pressure whose bend
        angle is the target's projected on its bending plane (clamped at pressure_max), the
        classes in order of the error they would have unclamped (a lower bound)."""
        none = np.zeros(self.q, dtype=bool)
        best = (theta, [self._step(none, (), 0.0, 0.0, None)]) if theta > 0.0 else None
        if theta == 0.0:
            return 0.0, [self._step(none, (), 0.0, 0.0, None)]
        bounds = []
        for c in self._classes:
            proj = math.atan2(math.sin(theta) * math.cos(phi - c.direction), math.cos(theta))
            bounds.append((angle_between(target_vector(max(proj, 0.0), c.direction), target), c.n_jammed,
                           c.half_angle, c, max(proj, 0.0)))
        bounds.sort(key=lambda b: b[:3])
        for bound, _, _, c, aim in bounds:
            if best is not None and bound >= best[0] - TIE:
                break
            pattern = np.array(c.pattern, dtype=bool)
            p = self._pressure_for_bend(pattern, None, aim, 0.0)
            step = self._step(pattern, tuple(c.jammed), 0.0, p, None)
            err = angle_between(step.tip[:3, 2], self.base[:3, :3] @ target)
            if best is None or err < best[0] - TIE:
                best = (err, [step])
        return best

    # ------------------------------------------------------------------ two steps
    def _pairs(self, phi):
        """(f1, f2) to try: f1 the fiber nearer to phi, f2 its neighbour on phi's side, for every
        pair of fibers whose shorter arc (< pi) holds phi, tightest first."""
        ang = np.mod(np.asarray(self.segment.fiber_angles, dtype=float), TWO_PI)
        out = []
        for j in range(self.q):
            for k in range(self.q):
                if j == k:
                    continue
                span = float(wrap_angle(ang[k] - ang[j]))         # signed arc j -> k in (-pi, pi]
                if not 0.0 < abs(span) < math.pi - 1e-9:
                    continue
                off = float(wrap_angle(phi - ang[j]))
                # phi strictly between fiber j and the pair's midpoint
                if 0.0 < off * math.copysign(1.0, span) < 0.5 * abs(span):
                    out.append((abs(span), j, k))
        out.sort()
        return [(j, k) for _, j, k in out]

    def _two_steps(self, target, theta, phi, f1, f2):
        """(error, [step 1, step 2]) with f1 jammed at rest and f2 at p2, or None."""
        m = self._model
        one = np.zeros(self.q, dtype=bool)
        one[f1] = True
        both = one.copy()
        both[f2] = True
        ones = np.ones(self.q)
        mid = float(np.arctan2(math.sin(self.segment.fiber_angles[f1]) + math.sin(self.segment.fiber_angles[f2]),
                               math.cos(self.segment.fiber_angles[f1]) + math.cos(self.segment.fiber_angles[f2])))
        sign = math.copysign(1.0, float(wrap_angle(mid - self.segment.fiber_angles[f1])))

        # the highest p2: f2 locked there is taut at the target's bend only if the single fiber has
        # not bent past it yet (P >= p2)
        bend_max = m.state(one, self.pressure_max, None)[0]
        p2_hi = self.pressure_max if bend_max <= theta else self._pressure_for_bend(one, None, theta, 0.0)

        def locks(p2):
            lk = ones.copy()
            lk[f2] = m.stretch_of(one, p2, None, f2)
            return lk

        def final(p2):
            lk = locks(p2)
            if m.state(both, self.pressure_max, lk)[0] <= theta:
                P = self.pressure_max
            else:
                P = self._pressure_for_bend(both, lk, theta, p2)
            return P, lk

        def h(p2):
            P, lk = final(p2)
            phi_f = m.state(both, P, lk)[1]
            return sign * float(wrap_angle(phi_f - phi))

        from scipy.optimize import brentq

        lo, hi = 0.0, p2_hi
        h_lo, h_hi = h(lo), h(hi)
        if not (h_lo > 0.0 > h_hi):
            if h_lo == 0.0:
                hi = lo
            elif h_hi == 0.0:
                lo = hi
            else:
                return None
            p2 = lo
        else:
            p2 = float(brentq(h, lo, hi, xtol=_XTOL, rtol=4 * np.finfo(float).eps, maxiter=200))
        P, lk = final(p2)
        s1 = self._step(one, (f1,), 0.0, p2, ones)
        s2 = self._step(both, (f2,), p2, P, lk)
        err = angle_between(s2.tip[:3, 2], self.base[:3, :3] @ target)
        return err, [s1, s2]

    # ------------------------------------------------------------------ shared
    def _pressure_for_bend(self, pattern, locks, bend, p_lo):
        """Pa in [p_lo, pressure_max]: the pressure whose bend angle is ``bend`` (clamped at the ends;
        the bend angle grows with the pressure)."""
        from scipy.optimize import brentq

        m = self._model
        f_lo = m.state(pattern, p_lo, locks)[0] - bend
        if f_lo >= 0.0:
            return p_lo
        f_hi = m.state(pattern, self.pressure_max, locks)[0] - bend
        if f_hi <= 0.0:
            return self.pressure_max
        return float(brentq(lambda p: m.state(pattern, p, locks)[0] - bend, p_lo, self.pressure_max, xtol=_XTOL,
                            rtol=4 * np.finfo(float).eps, maxiter=200))

    def _step(self, pattern, jam, jam_pressure, pressure, locks) -> JamStep:
        bend, phi, tip = self._model.tip(pattern, pressure, locks)
        lk = tuple(float(locks[j]) if locks is not None else 1.0 if pattern[j] else 0.0 for j in range(self.q))
        lk = tuple(v if pattern[j] else 0.0 for j, v in enumerate(lk))
        return JamStep(pattern=tuple(bool(b) for b in pattern), jam=tuple(int(j) for j in jam),
                       jam_pressure=float(jam_pressure), pressure=float(pressure), lock_stretch=lk,
                       bend_angle=float(bend), direction=float(phi), tip=self.base @ tip)
