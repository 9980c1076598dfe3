"""The solver of one chain: construction (checks, per-segment tables), then the three requests
(direction, pose, pressures for fixed patterns) and the choice rule shared by the pose searches."""

from __future__ import annotations

import math
import numbers
import time
from typing import Sequence

import numpy as np

from jam_model.actuator import stretch_from_pressure
from jam_model.errors import ModelError
from jam_model.kinematics import Mode, forward_kinematics, pattern_geometry
from jam_model.params import OgdenParams

from ..plan_status import Status
from . import direction
from .bound_search import MAX_GRID_NODES, BoundSearch, Polished, grid_nodes
from .candidates import CLASS_TOLERANCE
from .checks import (check_base, check_budget, check_grid_points, check_pressure_max, check_segments, parse_pose,
                     pose_errors, pose_status, vector_or_reason)
from .newton import bounded_newton, chain_eval, pose_residual
from .result import TIE_TOLERANCE, PlanResult
from .rotations import circ_dist
from .split_search import SplitSearch
from .tables import SegmentTable

#: pose search methods: "auto" (bound search for one or two segments when its grid is at most
#: MAX_GRID_NODES, else the split search), "bound", "split"
POSE_METHODS = ("auto", "bound", "split")


class ChainSolver:
    """Planner for one chain of segments (see the package docstring and docs/planner.md).

    Parameters
    ----------
    segments: sequence of SegmentParams, base to tip.
    ogden: OgdenParams (None: defaults).
    pressure_max: Pa gauge, the largest chamber pressure a plan may use; must be strictly
        below the limit point P_max of every segment.
    base: (4, 4) pose of the chain base in the planning frame (None: identity).  Targets and
        the returned ``tip`` are in the planning frame.
    position_tolerance: m, pose targets within it are OK.
    orientation_tolerance: rad, direction targets (and weighted orientations) within it are OK.
    nominal_pressure: Pa in [0, pressure_max], used by ``solve_direction(...,
        use_nominal_pressure=True)``; None: min(10 kPa, pressure_max).
    grid_points: default coarse grid size per segment (in stretch) of the bound search.
    """

    def __init__(self, segments, ogden=None, pressure_max=15e3, base=None, position_tolerance=1e-3,
                 orientation_tolerance=0.05, nominal_pressure=None, grid_points=16):
        t0 = time.perf_counter()
        self.segments = check_segments(segments)
        if ogden is None:
            ogden = OgdenParams()
        if not isinstance(ogden, OgdenParams):
            raise ModelError(f"ogden must be an OgdenParams or None, got {type(ogden).__name__}")
        self.ogden = ogden
        self.pressure_max = check_pressure_max(self.segments, ogden, pressure_max)
        self.base = check_base(base)
        self._base_identity = bool(np.array_equal(self.base, np.eye(4)))
        for name, v in (("position_tolerance", position_tolerance),
                        ("orientation_tolerance", orientation_tolerance)):
            if not isinstance(v, (numbers.Real, np.floating)) or not math.isfinite(float(v)) or not float(v) > 0:
                raise ModelError(f"{name} must be finite and > 0, got {v!r}")
        self.position_tolerance = float(position_tolerance)
        self.orientation_tolerance = float(orientation_tolerance)
        if nominal_pressure is None:
            nominal_pressure = min(10e3, self.pressure_max)
        try:
            nominal = float(nominal_pressure)
        except (TypeError, ValueError) as exc:
            raise ModelError(f"nominal_pressure must be a number (Pa), got {nominal_pressure!r}") from exc
        if not 0.0 <= nominal <= self.pressure_max:
            raise ModelError(f"nominal_pressure must be in [0, pressure_max = {self.pressure_max:.6g}] Pa, "
                             f"got {nominal!r}")
        self.nominal_pressure = nominal
        why = check_grid_points(grid_points)
        if why:
            raise ModelError(why)
        self.grid_points = int(grid_points)
        self.tables = [SegmentTable(i, s, ogden, self.pressure_max, nominal) for i, s in enumerate(self.segments)]
        self.candidates = [m.candidates for m in self.tables]
        self.n_seg = len(self.segments)
        #: m, upper bound of |tip - chain base|: the chord is at most the arc length.
        self.max_reach = float(sum(m.arc_max for m in self.tables))
        self._theta_linear = all(m.theta_linear for m in self.tables)
        #: largest deviation of the spline tables from the kinematics module (transform entries)
        self.table_error = float(max(m.table_error for m in self.tables))
        self._rest_locals = [m.exact_local(m.extend, 1.0) for m in self.tables]
        self._rest_tip = self._tip_from_local(self._rest_locals)
        self._empty = [np.zeros(s.n_fibers, dtype=bool) for s in self.segments]
        self._bound = BoundSearch(self.tables)
        self._split = None
        self._scene_key = (self.segments, self.ogden, self.pressure_max)
        #: the method "auto" picks for the default grid
        self.pose_method = self._auto_method(self.grid_points)
        if self.pose_method == "bound":
            for m in self.tables:
                m.grid(self.grid_points)
        else:
            self._split_search()
        #: s, wall time of the construction (tables, and the split search's tree when used)
        self.build_time = time.perf_counter() - t0

    # ------------------------------------------------------------------ common pieces
    def _auto_method(self, G: int) -> str:
        return "bound" if self.n_seg <= 2 and grid_nodes(self.tables, G) <= MAX_GRID_NODES else "split"

    def _split_search(self) -> SplitSearch:
        if self._split is None:
            self._split = SplitSearch(self.tables, self._scene_key)
        return self._split

    def _tip_from_local(self, locals_: Sequence[np.ndarray]) -> np.ndarray:
        T = self.base.copy()
        for L in locals_:
            T = T @ L
        return T

    def _invalid(self, why: str, t0: float) -> PlanResult:
        return PlanResult(Status.INVALID, [p.copy() for p in self._empty], np.zeros(self.n_seg),
                          self._rest_tip.copy(), math.inf, math.inf, time.perf_counter() - t0, 0,
                          f"INVALID: {why}; nothing to execute (no fiber jammed, zero pressures)",
                          stretches=np.ones(self.n_seg))

    def invalid(self, reason: str) -> PlanResult:
        """An INVALID result (empty plan) for a target refused before solving (e.g. by a node)."""
        return self._invalid(str(reason), time.perf_counter())

    def _fk(self, patterns, pressures):
        """forward_kinematics in the chain base frame (base applied by the caller)."""
        return forward_kinematics(self.segments, patterns, np.asarray(pressures, dtype=float), self.ogden,
                                  None, samples_per_segment=0)

    def forward(self, patterns, pressures) -> np.ndarray:
        """Tip (4, 4) of a plan in the planning frame, from ``forward_kinematics``."""
        tip = np.asarray(self._fk([np.asarray(p, dtype=bool) for p in patterns], pressures).tips, dtype=float)[-1]
        return tip if self._base_identity else self.base @ tip

    def _pose_plan(self, tgt, lam, patterns, t0, candidates, message, stats):
        """PlanResult of a pose plan: pressures from the stretches, then forward_kinematics for
        the tip and the errors reported."""
        pressures = np.array([self.tables[i].pressure(lam[i]) for i in range(self.n_seg)])
        tip_c = np.asarray(self._fk(patterns, pressures).tips, dtype=float)[-1]
        tip = tip_c if self._base_identity else self.base @ tip_c
        pe, oe, cost = pose_errors(tip_c, tgt)
        dist = float(np.linalg.norm(tgt.position))
        unreachable = dist > self.max_reach + self.position_tolerance
        status = pose_status(pe, oe, tgt, self.position_tolerance, self.orientation_tolerance, unreachable)
        msg = (f"{status.name}: {message(pe)}"
               + (f", orientation error {oe:.3g} rad" if tgt.R is not None else ""))
        stats = dict(stats, cost=cost)
        return status, pressures, tip, pe, oe, msg, stats, unreachable, dist

    # ------------------------------------------------------------------ direction targets
    def solve_direction(self, direction_, use_nominal_pressure: bool = False, verify: bool = False) -> PlanResult:
        return direction.solve_direction(self, direction_, use_nominal_pressure, verify)

    solve_direction.__doc__ = direction.solve_direction.__doc__

    # ------------------------------------------------------------------ pose targets
    def solve_pose(self, position, orientation=None, orientation_weight=0.0, max_time=None,
                   max_candidates=None, grid_points=None, method="auto") -> PlanResult:
        """Plan for a tip position (3,) and optional orientation (quaternion x, y, z, w).

        Minimizes cost = sqrt(|p - p*|^2 + (w_o * angle(R, R*))^2) (m; w_o in m/rad) over every
        candidate combination and the stretches (pressures) of all segments.  ``max_time`` (s)
        and ``max_candidates`` (combinations polished) bound the search; ``grid_points``
        overrides the coarse grid size per segment of the bound search; ``method`` is one of
        ``POSE_METHODS`` (``stats["method"]`` says which one ran).
        """
        t0 = time.perf_counter()
        tgt, why = parse_pose(position, orientation, orientation_weight, self.base)
        if why:
            return self._invalid(why, t0)
        why = check_budget(max_time, max_candidates)
        if why:
            return self._invalid(why, t0)
        G = self.grid_points if grid_points is None else grid_points
        why = check_grid_points(G)
        if why:
            return self._invalid(why, t0)
        G = int(G)
        if not isinstance(method, str) or method not in POSE_METHODS:
            return self._invalid(f"method must be one of {', '.join(POSE_METHODS)}, got {method!r}", t0)
        if method == "auto":
            method = self._auto_method(G)
        if method == "bound":
            if grid_nodes(self.tables, G) > MAX_GRID_NODES:
                return self._invalid(f"coarse grid of {G} points per segment is too large for {self.n_seg} "
                                     f"segments (> {MAX_GRID_NODES} nodes); pass a smaller grid_points or "
                                     f"method='split'", t0)
            found = self._bound.run(tgt, G, t0, max_time, max_candidates)
        else:
            found = self._split_search().run(tgt, t0, max_time, max_candidates)
        return self._choose(tgt, found, t0)

    def _choose(self, tgt, found: Polished, t0: float) -> PlanResult:
        """The lowest cost; plans within TIE_TOLERANCE of it: fewest jammed fibers, then the
        lowest total pressure."""
        best = float(found.cost.min())
        near = np.nonzero(found.cost <= best + TIE_TOLERANCE)[0]
        near = near[found.njam[near] == found.njam[near].min()]
        if near.size > 1:
            ptot = np.array([sum(self.tables[i].pressure(found.x[j, i]) for i in range(self.n_seg)) for j in near])
            near = near[np.argsort(ptot, kind="stable")]
        j = int(near[0])
        lam = found.x[j]
        ks = found.cidx[j]
        patterns = [self.tables[i].patterns[ks[i]].copy() for i in range(self.n_seg)]
        stats = dict(found.stats)
        summary = stats.pop("summary")
        status, pressures, tip, pe, oe, msg, stats, unreachable, dist = self._pose_plan(
            tgt, lam, patterns, t0, len(found.cost), lambda e: f"position error {e * 1e3:.4g} mm", stats)
        msg += f"; {summary}"
        if unreachable:
            msg += f"; target {dist:.4g} m from the base, beyond the maximum reach {self.max_reach:.4g} m"
        if found.budget_hit:
            msg += f"; budget: {found.budget_hit}"
        stats["budget_exhausted"] = bool(found.budget_hit)
        stats["lower_bound"] = float(min(stats["lower_bound"], stats["cost"]))
        return PlanResult(status, patterns, pressures, tip, pe, oe, time.perf_counter() - t0, len(found.cost), msg,
                          stretches=lam.copy(), stats=stats)

    # ------------------------------------------------------------------ fixed patterns
    def _candidate_of(self, i: int, pattern):
        """Candidate index of segment i for a raw pattern (bool array), or a reason string."""
        m = self.tables[i]
        try:
            pat = np.asarray(pattern)
        except Exception:  # pragma: no cover
            return None, f"patterns[{i}] is not an array"
        if pat.shape != (m.seg.n_fibers,):
            return None, f"patterns[{i}] must have shape ({m.seg.n_fibers},), got {pat.shape}"
        if pat.dtype != np.bool_:
            if not np.isin(pat, (0, 1)).all():
                return None, f"patterns[{i}] must be booleans (or 0/1), got {pat.tolist()}"
            pat = pat.astype(bool)
        g = pattern_geometry(m.seg.fiber_angles, pat)
        mode = Mode(int(g.mode))
        for k, c in enumerate(m.candidates):
            if c.mode == mode and (mode != Mode.BEND or (
                    circ_dist(c.direction, float(g.direction)) <= CLASS_TOLERANCE
                    and abs(c.half_angle - float(g.half_angle)) <= CLASS_TOLERANCE)):
                return k, pat
        return None, f"patterns[{i}] = {pat.tolist()} matches no kinematic class"   # pragma: no cover

    def solve_pressures(self, patterns, position, orientation=None, orientation_weight=0.0,
                        initial_pressures=None, grid_points=None) -> PlanResult:
        """Optimize only the pressures for fixed patterns (closed-loop trimming).

        Same cost and statuses as :meth:`solve_pose`.  ``initial_pressures`` (n_seg,) adds a
        warm start (e.g. the plan being executed) to the coarse grid's best node.  The
        returned patterns are the ones given.
        """
        t0 = time.perf_counter()
        tgt, why = parse_pose(position, orientation, orientation_weight, self.base)
        if why:
            return self._invalid(why, t0)
        try:
            pats = list(patterns)
        except TypeError:
            return self._invalid(f"patterns must be a sequence of {self.n_seg} bool arrays", t0)
        if len(pats) != self.n_seg:
            return self._invalid(f"patterns must hold {self.n_seg} arrays (one per segment), got {len(pats)}", t0)
        ks, clean = [], []
        for i, p in enumerate(pats):
            k, out = self._candidate_of(i, p)
            if k is None:
                return self._invalid(out, t0)
            ks.append(k)
            clean.append(out)
        G = self.grid_points if grid_points is None else grid_points
        why = check_grid_points(G)
        if why:
            return self._invalid(why, t0)
        G = int(G)
        n = self.n_seg
        lam_grids = [np.linspace(1.0, m.lam_max, G) for m in self.tables]
        X = np.stack([a.ravel() for a in np.meshgrid(*lam_grids, indexing="ij")], axis=1)
        ci = np.tile(np.array(ks, dtype=np.intp), (X.shape[0], 1))
        R, p = chain_eval(self.tables, ci, X)
        r = pose_residual(R, p, tgt)
        starts = [X[int(np.argmin(np.sum(r * r, axis=1)))]]
        if initial_pressures is not None:
            ip, why = vector_or_reason("initial_pressures", initial_pressures, n)
            if why:
                return self._invalid(why, t0)
            ip = np.clip(ip, 0.0, self.pressure_max)
            starts.append(np.array([float(stretch_from_pressure(ip[i], self.ogden, m.seg.inner_radius,
                                                                m.seg.wall_thickness))
                                    for i, m in enumerate(self.tables)]))
        x0 = np.array(starts)
        x, c, _ = bounded_newton(self.tables, np.tile(np.array(ks, dtype=np.intp), (len(starts), 1)), x0, tgt)
        lam = x[int(np.argmin(c))]
        status, pressures, tip, pe, oe, msg, stats, _, _ = self._pose_plan(
            tgt, lam, clean, t0, 1, lambda e: f"pressures only (patterns fixed): position error {e * 1e3:.4g} mm",
            {"starts": len(starts)})
        return PlanResult(status, [p.copy() for p in clean], pressures, tip, pe, oe, time.perf_counter() - t0,
                          1, msg, stretches=lam.copy(), stats=stats)
