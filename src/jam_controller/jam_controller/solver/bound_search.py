"""Pose search with a proof: a coarse grid over every candidate combination, a Lipschitz lower
bound per combination, and rounds of the batched Newton polish until the bound excludes the rest.

Its cost is ``prod_i (C_i G)`` grid nodes (C_i candidates, G stretches per segment): exact and
fast for one or two segments with few fibers, exponential in the number of segments.  Longer
chains use :mod:`.split_search`.
"""

from __future__ import annotations

import itertools
import math
import time
from typing import NamedTuple

import numpy as np

from .checks import PoseTarget
from .newton import bounded_newton
from .result import TIE_TOLERANCE
from .rotations import rotation_angle

#: grid nodes above which the bound search is not used (memory and time of the coarse grid)
MAX_GRID_NODES = 4_000_000


class Polished(NamedTuple):
    """Polished combinations of a pose search: per row a candidate index per segment, the
    stretches, the cost (m) and the number of jammed fibers; ``stats`` for the PlanResult."""

    cidx: np.ndarray        # (K, n) candidate indices
    x: np.ndarray           # (K, n) stretches
    cost: np.ndarray        # (K,) m
    njam: np.ndarray        # (K,)
    stats: dict
    budget_hit: str         # why a budget stopped the search with work left, or ''


def grid_nodes(tables, G: int) -> float:
    """Number of coarse-grid nodes of the bound search for G points per segment."""
    return float(np.prod([float(m.pose.size * G) for m in tables]))


class BoundSearch:
    """Coarse grid + branch and bound over all candidate combinations (docs/planner.md)."""

    first_batch = 10 ** 6       # first polish round size (all that the bound keeps)

    def __init__(self, tables):
        self.tables = tables
        self.n_seg = len(tables)
        self._cache: dict = {}

    def combo_data(self, G: int):
        """Per-combination constants for grid size G: candidate index tuples, fibers, bound sigma."""
        key = G
        data = self._cache.get(key)
        if data is not None:
            return data
        n = self.n_seg
        Cs = [m.pose.size for m in self.tables]
        combos = np.array(list(itertools.product(*[range(c) for c in Cs])), dtype=np.intp).reshape(-1, n)
        cidx = np.stack([self.tables[i].pose[combos[:, i]] for i in range(n)], axis=1)   # candidate indices
        njam = sum(self.tables[i].n_jammed[cidx[:, i]] for i in range(n))
        half = np.array([(m.lam_max - 1.0) / (G - 1) / 2.0 for m in self.tables])
        # Lipschitz bound of the tip position / orientation w.r.t. stretch per segment
        sig_p = np.zeros(len(combos))
        sig_o = np.zeros(len(combos))
        downstream = np.zeros(len(combos))
        for i in range(n - 1, -1, -1):
            m = self.tables[i]
            ci = cidx[:, i]
            sig_p += half[i] * (m.speed[ci] + m.omega[ci] * downstream)
            sig_o += half[i] * m.omega[ci]
            downstream = downstream + m.reach[ci]
        data = (combos, cidx, njam, sig_p, sig_o)
        self._cache[key] = data
        return data

    def coarse(self, tgt: PoseTarget, G: int):
        """Cost on the full coarse grid: (per-combo min (ncombo,), argmin node (ncombo, n))."""
        n = self.n_seg
        grids = [m.grid(G) for m in self.tables]
        Cs = [m.pose.size for m in self.tables]
        R = grids[0][1].reshape(-1, 3, 3)
        p = grids[0][2].reshape(-1, 3)
        for i in range(1, n - 1):
            Ri, ti = grids[i][1].reshape(-1, 3, 3), grids[i][2].reshape(-1, 3)
            p = (p[:, None, :] + np.einsum("aij,bj->abi", R, ti)).reshape(-1, 3)
            R = np.einsum("aij,bjk->abik", R, Ri).reshape(-1, 3, 3)
        if n == 1:
            cost = np.linalg.norm(p - tgt.position, axis=1)
            if tgt.weight > 0.0:
                cost = np.hypot(cost, tgt.weight * rotation_angle(tgt.R[None], R))
            cost = cost.reshape(Cs[0], G)
        else:
            Rl, tl = grids[-1][1].reshape(-1, 3, 3), grids[-1][2].reshape(-1, 3)
            A, Bn = R.shape[0], tl.shape[0]
            pos = (R.reshape(A * 3, 3) @ tl.T).reshape(A, 3, Bn) + p[:, :, None]
            diff = pos - tgt.position[None, :, None]
            cost = np.sqrt(np.einsum("aib,aib->ab", diff, diff))
            if tgt.weight > 0.0:
                M = np.swapaxes(tgt.R, 0, 1)[None] @ R                      # Rt^T R_prefix
                tr = np.einsum("aij,bji->ab", M, Rl)
                ang = np.arccos(np.clip(0.5 * (tr - 1.0), -1.0, 1.0))
                cost = np.hypot(cost, tgt.weight * ang)
            shape = []
            for c in Cs:
                shape += [c, G]
            cost = cost.reshape(shape)
        axes = list(range(0, 2 * n, 2)) + list(range(1, 2 * n, 2))
        flat = np.transpose(cost, axes).reshape(int(np.prod(Cs)), G ** n)
        j = np.argmin(flat, axis=1)
        gmin = flat[np.arange(flat.shape[0]), j]
        nodes = np.stack(np.unravel_index(j, (G,) * n), axis=1)
        return gmin, nodes, flat

    def run(self, tgt: PoseTarget, G: int, t0: float, max_time=None, max_candidates=None) -> Polished:
        """Search (t0: perf_counter at the start of the solve, for ``max_time`` in s)."""
        combos, cidx, njam, sig_p, sig_o = self.combo_data(G)
        gmin, nodes, _ = self.coarse(tgt, G)
        t_coarse = time.perf_counter() - t0
        iterations = 0
        lb = gmin - (sig_p + tgt.weight * sig_o)
        grids_lam = [m.grid(G)[0] for m in self.tables]
        order = np.argsort(gmin, kind="stable")
        polished = np.zeros(len(combos), dtype=bool)
        res_x = np.zeros((len(combos), self.n_seg))
        res_c = np.full(len(combos), np.inf)
        best = math.inf
        best_nj = 10 ** 9
        limit = len(combos) if max_candidates is None else int(max_candidates)
        # the first round polishes every combination the bound cannot exclude against the best
        # grid value (the polished best is never worse than it), so one round usually settles it
        batch = max(1, min(self.first_batch, int(np.count_nonzero(lb < float(gmin.min()) + TIE_TOLERANCE))))
        deadline = None if max_time is None else t0 + float(max_time)
        rounds = 0
        budget_hit = ""
        while True:
            open_ = ~polished & ((lb < best - TIE_TOLERANCE) | ((lb < best + TIE_TOLERANCE) & (njam < best_nj)))
            todo = order[open_[order]]
            if todo.size == 0:
                break
            left = limit - int(polished.sum())
            if left <= 0:
                budget_hit = f"max_candidates={limit} reached with {todo.size} combinations left unproven"
                break
            if deadline is not None and rounds > 0 and time.perf_counter() >= deadline:
                budget_hit = f"max_time={max_time:.3g} s reached with {todo.size} combinations left unproven"
                break
            todo = todo[:min(batch, left)]
            x0 = np.stack([grids_lam[i][nodes[todo, i]] for i in range(self.n_seg)], axis=1)
            x, c, it = bounded_newton(self.tables, cidx[todo], x0, tgt, deadline=deadline)
            iterations += it
            polished[todo] = True
            res_x[todo], res_c[todo] = x, c
            best = float(res_c.min())
            near = res_c <= best + TIE_TOLERANCE
            best_nj = int(njam[near].min())
            rounds += 1
            batch = len(combos)
        n_pol = int(polished.sum())
        n_pruned = len(combos) - n_pol
        stats = {"method": "bound", "combinations": len(combos), "polished": n_pol, "pruned": n_pruned,
                 "rounds": rounds, "grid_points": G, "iterations": iterations, "time_coarse": t_coarse,
                 "time_polish": time.perf_counter() - t0 - t_coarse,
                 "lower_bound": float(lb[~polished].min()) if n_pruned else math.inf}
        msg = f"{len(combos)} combinations on a {G}-point grid, {n_pol} polished, {n_pruned} pruned"
        return Polished(cidx[polished], res_x[polished], res_c[polished], njam[polished],
                        dict(stats, summary=msg), budget_hit)
