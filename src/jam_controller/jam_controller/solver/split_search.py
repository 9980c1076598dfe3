"""Pose search for long chains: meet in the middle on the tip position, then the Newton polish.

The tip of a chain is ``T_prefix(x) @ p_suffix(y)``: the prefix (the first segment) moves the
frame in which the rest of the chain (the suffix) must put its tip.  Built once per scene:

* a table of suffix tip positions: every suffix candidate combination at sampled stretches
  (a grid of ``SUFFIX_CURVE_POINTS`` stretches per candidate when the suffix is one segment,
  else ``SUFFIX_SAMPLES`` seeded random combinations and stretches), in a k-d tree
  (``scipy.spatial.cKDTree``);
* the prefix samples: every candidate of the first segment on a grid of stretches
  (about ``PREFIX_SAMPLES`` in all), with their tip transforms.

Per target: the target expressed in each prefix sample's tip frame is one nearest-neighbour
query into the suffix table; the pairs (prefix sample, suffix sample) nearest to the target
are starting points, and the best few candidate combinations are polished together by the
batched bounded Newton method over all stretches.  The work per target is ``PREFIX_SAMPLES``
queries of ``log(SUFFIX_SAMPLES)`` each plus a polish whose cost grows like n^2 (n segments):
polynomial in the number of segments, where the coarse grid of the bound search grows like
(C G)^n.  The price: no lower bound, so no proof of optimality (``stats["lower_bound"]`` is
0); docs/planner.md gives the measured gap to a long multi-start reference.
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.spatial import cKDTree

from .bound_search import Polished
from .checks import PoseTarget
from .newton import bounded_newton, chain_eval
from .result import TIE_TOLERANCE

#: suffix table size when the suffix has two or more segments (seeded random samples)
SUFFIX_SAMPLES = 1 << 18
#: stretches per candidate when the suffix is a single segment (a grid: its tips are curves)
SUFFIX_CURVE_POINTS = 1024
#: prefix samples (first segment: candidates x a stretch grid), each one query per target
PREFIX_SAMPLES = 1024
#: nearest suffix samples per query
#: at least this many stretches per first-segment candidate (the prefix grid)
PREFIX_MIN_STRETCHES = 32
NEIGHBOURS = 4
#: combinations polished in the first round (nearest pairs), plus the fewest-fiber ones among
#: the near pairs; later rounds (only for targets not reached) take the next ones
POLISH_NEAREST = 16
POLISH_FEWEST = 8
MAX_ROUNDS = 3
#: first query radius, as a fraction of the suffix's reach; pairs wanted before widening it
SEARCH_RADIUS = 0.02
ENOUGH_PAIRS = 4 * (POLISH_NEAREST + POLISH_FEWEST)
_SEED = 20241213


class SplitTables:
    """Prefix samples and the suffix k-d tree of one chain (built once per scene, cached)."""

    def __init__(self, tables):
        t0 = time.perf_counter()
        self.n_seg = len(tables)
        first, rest = tables[0], tables[1:]
        # prefix: every pose candidate of the first segment on a stretch grid
        g = max(PREFIX_MIN_STRETCHES, PREFIX_SAMPLES // first.pose.size)
        lam = np.linspace(1.0, first.lam_max, g)
        ci = np.repeat(first.pose, g)
        x = np.tile(lam, first.pose.size)
        M = first.local(ci, x)                                # (Np, 3, 4) exact to table_error
        self.prefix_R = np.ascontiguousarray(M[:, :, :3])
        self.prefix_p = np.ascontiguousarray(M[:, :, 3])
        self.prefix_cidx = ci
        self.prefix_x = x
        # suffix: tips in the suffix base frame
        if len(rest) == 1:
            m = rest[0]
            lam = np.linspace(1.0, m.lam_max, SUFFIX_CURVE_POINTS)
            sc = np.repeat(m.pose, lam.size)[:, None]
            sx = np.tile(lam, m.pose.size)[:, None]
        else:
            rng = np.random.default_rng(_SEED)
            sc = np.stack([m.pose[rng.integers(0, m.pose.size, SUFFIX_SAMPLES)] for m in rest], axis=1)
            sx = np.stack([rng.uniform(1.0, m.lam_max, SUFFIX_SAMPLES) for m in rest], axis=1)
            # the straight suffix at rest and at full extension belong in every table
            sx[:2] = [[1.0] * len(rest), [m.lam_max for m in rest]]
            sc[:2] = [[m.extend for m in rest]] * 2
        R, p = chain_eval(rest, sc, sx)
        self.suffix_R = np.ascontiguousarray(R)
        self.suffix_p = np.ascontiguousarray(p)
        self.suffix_cidx = sc.astype(np.intp)
        self.suffix_x = sx
        self.tree = cKDTree(self.suffix_p)
        reach = float(np.linalg.norm(self.suffix_p, axis=1).max())
        #: m, query radii tried in turn (the last one unbounded)
        self.radii = (SEARCH_RADIUS * reach, 4 * SEARCH_RADIUS * reach, math.inf)
        njam_first = first.n_jammed
        self.prefix_njam = njam_first[ci]
        self.suffix_njam = sum(m.n_jammed[sc[:, i]] for i, m in enumerate(rest))
        self.combinations = math.prod(int(m.pose.size) for m in tables)
        self.samples = (len(x), len(self.suffix_p))
        self.build_time = time.perf_counter() - t0


_CACHE: dict = {}
_CACHE_SIZE = 8


def split_tables(key, tables) -> SplitTables:
    """:class:`SplitTables` of a chain, cached per scene (key: segments, ogden, pressure_max)
    so that every solver (and node) of the same scene shares one build."""
    st = _CACHE.get(key)
    if st is None:
        st = SplitTables(tables)
        if len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = st
    return st


class SplitSearch:
    """Meet-in-the-middle starts + batched Newton polish (module docstring)."""

    def __init__(self, tables, key):
        self.tables = tables
        self.n_seg = len(tables)
        self.split = split_tables(key, tables)

    def starts(self, tgt: PoseTarget, level: int = 0):
        """Start pairs (cidx (P, n), x0 (P, n), score (P,), njam (P,)), best score first, one per
        candidate combination, and the radius level used (``SplitTables.radii``)."""
        s = self.split
        # target in each prefix sample's tip frame: R^T (t - p)
        q = np.einsum("aji,aj->ai", s.prefix_R, tgt.position[None, :] - s.prefix_p)
        # a query far from every suffix tip is the expensive kind: look within a small radius
        # first, wider only if too few pairs are found
        for level in range(level, len(s.radii)):
            d, j = s.tree.query(q, k=NEIGHBOURS, distance_upper_bound=s.radii[level])
            hit = np.isfinite(d.ravel())
            if np.count_nonzero(hit) >= ENOUGH_PAIRS:
                break
        a = np.repeat(np.arange(q.shape[0]), NEIGHBOURS)[hit]
        j = j.ravel()[hit]
        score = d.ravel()[hit]
        if tgt.weight > 0.0:
            # orientation of the pair: R_prefix R_suffix against the target's
            A = np.einsum("ji,ajk->aik", tgt.R, s.prefix_R)[a]           # R*^T R_prefix
            tr = np.einsum("aij,aji->a", A, s.suffix_R[j])
            ang = np.arccos(np.clip(0.5 * (tr - 1.0), -1.0, 1.0))
            score = np.hypot(score, tgt.weight * ang)
        cidx = np.concatenate([s.prefix_cidx[a][:, None], s.suffix_cidx[j]], axis=1)
        x0 = np.concatenate([s.prefix_x[a][:, None], s.suffix_x[j]], axis=1)
        njam = s.prefix_njam[a] + s.suffix_njam[j]
        order = np.argsort(score, kind="stable")
        _, first = np.unique(cidx[order], axis=0, return_index=True)
        keep = order[np.sort(first)]
        return cidx[keep], x0[keep], score[keep], njam[keep], level

    def run(self, tgt: PoseTarget, t0: float, max_time=None, max_candidates=None) -> Polished:
        """Search (t0: perf_counter at the start of the solve, for ``max_time`` in s)."""
        deadline = None if max_time is None else t0 + float(max_time)
        limit = math.inf if max_candidates is None else int(max_candidates)
        cidx, x0, score, njam, level = self.starts(tgt)
        t_tables = time.perf_counter() - t0
        # first round: the nearest pairs, and the fewest-fiber pairs among the near ones
        near = np.arange(min(len(score), POLISH_NEAREST))
        pool = np.arange(min(len(score), 4 * POLISH_NEAREST))
        few = pool[np.lexsort((score[pool], njam[pool]))][:POLISH_FEWEST]
        todo = np.unique(np.concatenate([near, few]))
        todo = todo[np.argsort(score[todo], kind="stable")][:int(min(limit, todo.size))]
        got_c, got_x, got_k, got_n = [], [], [], []
        done = np.zeros(len(score), dtype=bool)
        rounds, iterations, budget_hit, best = 0, 0, "", math.inf
        n_pol, n_starts = 0, len(score)
        while True:
            if todo.size:
                x, c, it = bounded_newton(self.tables, cidx[todo], x0[todo], tgt, deadline=deadline)
                iterations += it
                done[todo] = True
                n_pol += todo.size
                got_c.append(c), got_x.append(x), got_k.append(cidx[todo]), got_n.append(njam[todo])
                rounds += 1
                best = min(best, float(c.min()))
            left = np.flatnonzero(~done)
            if best <= TIE_TOLERANCE or rounds >= MAX_ROUNDS:
                break
            if left.size == 0:
                if level + 1 >= len(self.split.radii):
                    break
                # every pair found was polished and the target is not reached: a wider radius
                polished = {tuple(r) for k in got_k for r in k}
                cidx, x0, score, njam, level = self.starts(tgt, level + 1)
                fresh = np.array([tuple(r) not in polished for r in cidx], dtype=bool)
                cidx, x0, score, njam = cidx[fresh], x0[fresh], score[fresh], njam[fresh]
                n_starts += len(score)
                done = np.zeros(len(score), dtype=bool)
                left = np.arange(len(score))
                if left.size == 0:
                    todo = left
                    continue
            room = limit - n_pol
            if room <= 0:
                budget_hit = f"max_candidates={limit} reached with {left.size} start combinations not polished"
                break
            if deadline is not None and time.perf_counter() >= deadline:
                budget_hit = f"max_time={max_time:.3g} s reached with {left.size} start combinations not polished"
                break
            todo = left[:int(min(room, 2 * POLISH_NEAREST * rounds))]
        stats = {"method": "split", "combinations": self.split.combinations, "polished": n_pol,
                 "pruned": 0, "rounds": rounds, "grid_points": None, "iterations": iterations,
                 "starts": n_starts, "radius_level": level, "prefix_samples": self.split.samples[0],
                 "suffix_samples": self.split.samples[1], "time_coarse": t_tables,
                 "time_polish": time.perf_counter() - t0 - t_tables, "lower_bound": 0.0}
        msg = (f"{self.split.combinations} combinations: {self.split.samples[0]} prefix x "
               f"{self.split.samples[1]} suffix samples (meet in the middle), {n_pol} combinations polished")
        return Polished(np.concatenate(got_k), np.concatenate(got_x), np.concatenate(got_c), np.concatenate(got_n),
                        dict(stats, summary=msg), budget_hit)
