"""Reference searches, to measure the solver against: the brute-force exhaustive search (all raw
patterns, a fine pressure grid, ``forward_kinematics`` throughout, scipy ``least_squares``
polish) and a long multi-start search for chains too long for it."""

from __future__ import annotations

import functools
import itertools
import math
import time

import numpy as np
from scipy.optimize import least_squares

from jam_model.actuator import stretch_from_pressure
from jam_model.errors import ModelError
from jam_model.kinematics import forward_kinematics
from jam_model.params import OgdenParams

from ..plan_status import Status
from .candidates import pattern_key
from .checks import check_base, check_pressure_max, check_segments, parse_pose, pose_errors, pose_status
from .result import TIE_TOLERANCE, PlanResult
from .rotations import rotation_vectors


@functools.lru_cache(maxsize=16)
def exhaustive_tables(segments: tuple, ogden: OgdenParams, pressure_max: float, n: int):
    """Per segment: kinematically distinct raw patterns and their local tips on the pressure grid.

    Patterns are grouped by their forward-kinematics tips on the grid itself (not by the
    solver's class rule): the representative is the fewest-fibers, lexicographic first."""
    P = np.linspace(0.0, pressure_max, n)
    out = []
    for seg in segments:
        masks = sorted(itertools.product((False, True), repeat=seg.n_fibers), key=pattern_key)
        reps, tabs = [], []
        for bits in masks:
            pat = np.array(bits, dtype=bool)
            T = np.asarray(forward_kinematics([seg], [pat], P[:, None], ogden, samples_per_segment=0).tips,
                           dtype=float)[:, 0]
            if any(np.abs(T - U).max() <= 1e-12 for U in tabs):
                continue
            reps.append(pat)
            tabs.append(T)
        out.append((tuple(reps), np.stack(tabs)))
    return P, tuple(out)


def exhaustive_pose_search(segments, ogden, pressure_max, position, orientation=None, orientation_weight=0.0,
                           base=None, pressures_per_segment=200, polish=True, polish_top=4,
                           position_tolerance=1e-3, orientation_tolerance=0.05) -> PlanResult:
    """Reference pose search: every kinematically distinct raw pattern combination x a uniform
    pressure grid of ``pressures_per_segment`` points per segment on [0, pressure_max]
    (``forward_kinematics`` per segment, chained in bulk), then (``polish``) scipy
    ``least_squares`` on the pressures of the ``polish_top`` best combinations, with
    ``forward_kinematics`` as the model.  Same cost, tie rule and statuses as
    :meth:`ChainSolver.solve_pose`.  ``candidates`` = combinations evaluated on the grid.
    """
    t0 = time.perf_counter()
    segs = check_segments(segments)
    if ogden is None:
        ogden = OgdenParams()
    pm = check_pressure_max(segs, ogden, pressure_max)
    B = check_base(base)
    N = int(pressures_per_segment)
    if N < 2:
        raise ModelError(f"pressures_per_segment must be >= 2, got {pressures_per_segment!r}")
    n = len(segs)
    empty = [np.zeros(s.n_fibers, dtype=bool) for s in segs]
    tgt, why = parse_pose(position, orientation, orientation_weight, B)
    if why:
        tip = np.asarray(forward_kinematics(segs, empty, np.zeros(n), ogden, B, samples_per_segment=0).tips)[-1]
        return PlanResult(Status.INVALID, empty, np.zeros(n), tip, math.inf, math.inf, time.perf_counter() - t0,
                          0, f"INVALID: {why}; nothing to execute")
    P, tables = exhaustive_tables(segs, ogden, pm, N)
    Cs = [len(t[0]) for t in tables]
    # prefix over the first n-1 segments (combos x grid), then the last segment in chunks
    R = np.eye(3)[None]
    p = np.zeros((1, 3))
    for i in range(n - 1):
        T = tables[i][1].reshape(-1, 4, 4)
        p = (p[:, None, :] + np.einsum("aij,bj->abi", R, T[:, :3, 3])).reshape(-1, 3)
        R = np.einsum("aij,bjk->abik", R, T[:, :3, :3]).reshape(-1, 3, 3)
    TL = tables[-1][1].reshape(-1, 4, 4)
    Rl, tl = TL[:, :3, :3], TL[:, :3, 3]
    A = p.shape[0]
    ncl = Cs[-1]
    best_c = np.full((A, ncl), np.inf)
    best_j = np.zeros((A, ncl), dtype=np.intp)
    chunk = max(1, 400_000 // tl.shape[0])
    for a0 in range(0, A, chunk):
        a1 = min(A, a0 + chunk)
        pos = np.einsum("aij,bj->abi", R[a0:a1], tl) + p[a0:a1, None, :]
        cost = np.linalg.norm(pos - tgt.position, axis=-1)
        if tgt.weight > 0.0:
            M = tgt.R.T[None] @ R[a0:a1]
            tr = np.einsum("aij,bji->ab", M, Rl)
            cost = np.hypot(cost, tgt.weight * np.arccos(np.clip(0.5 * (tr - 1.0), -1.0, 1.0)))
        cost = cost.reshape(a1 - a0, ncl, N)
        best_j[a0:a1] = np.argmin(cost, axis=2)
        best_c[a0:a1] = np.take_along_axis(cost, best_j[a0:a1, :, None], 2)[:, :, 0]
    # per combination (c_1..c_n): min over the prefix grid nodes
    shape = []
    for c in Cs[:-1]:
        shape += [c, N]
    bc = best_c.reshape(shape + [ncl])
    bj = best_j.reshape(shape + [ncl])
    axes = list(range(0, 2 * (n - 1), 2)) + [2 * (n - 1)] + list(range(1, 2 * (n - 1), 2))
    bc = np.transpose(bc, axes).reshape(int(np.prod(Cs)), N ** (n - 1))
    bj = np.transpose(bj, axes).reshape(int(np.prod(Cs)), N ** (n - 1))
    jp = np.argmin(bc, axis=1)
    combo_cost = bc[np.arange(bc.shape[0]), jp]
    combo_last = bj[np.arange(bc.shape[0]), jp]
    prefix_nodes = np.stack(np.unravel_index(jp, (N,) * (n - 1)), axis=1) if n > 1 else np.zeros((len(jp), 0),
                                                                                                 dtype=np.intp)
    combos = np.array(list(itertools.product(*[range(c) for c in Cs])), dtype=np.intp).reshape(-1, n)
    press = np.concatenate([P[prefix_nodes], P[combo_last][:, None]], axis=1)
    njam = np.array([sum(int(tables[i][0][c[i]].sum()) for i in range(n)) for c in combos])

    def residual(x, pats):
        T = np.asarray(forward_kinematics(segs, pats, np.clip(x, 0.0, pm), ogden, samples_per_segment=0).tips,
                       dtype=float)[-1]
        r = T[:3, 3] - tgt.position
        if tgt.weight > 0.0:
            r = np.concatenate([r, tgt.weight * rotation_vectors((tgt.R.T @ T[:3, :3])[None])[0]])
        return r

    final_cost = combo_cost.copy()
    if polish:
        for j in np.argsort(combo_cost, kind="stable")[:max(0, int(polish_top))]:
            pats = [tables[i][0][combos[j, i]] for i in range(n)]
            sol = least_squares(residual, press[j], args=(pats,), bounds=(0.0, pm), x_scale=pm,
                                xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=200)
            c = float(np.linalg.norm(sol.fun))
            if c < final_cost[j]:
                final_cost[j] = c
                press[j] = np.clip(sol.x, 0.0, pm)
    best = float(final_cost.min())
    near = np.nonzero(final_cost <= best + TIE_TOLERANCE)[0]
    near = near[njam[near] == njam[near].min()]
    near = near[np.argsort(press[near].sum(axis=1), kind="stable")]
    j = int(near[0])
    pats = [tables[i][0][combos[j, i]].copy() for i in range(n)]
    pressures = press[j].copy()
    tip = np.asarray(forward_kinematics(segs, pats, pressures, ogden, B, samples_per_segment=0).tips,
                     dtype=float)[-1]
    pe, oe, cost = pose_errors(np.linalg.inv(B) @ tip, tgt)
    max_reach = 0.0
    for seg in segs:
        lam = float(stretch_from_pressure(pm, ogden, seg.inner_radius, seg.wall_thickness))
        max_reach += lam * seg.length
    unreachable = float(np.linalg.norm(tgt.position)) > max_reach + position_tolerance
    status = pose_status(pe, oe, tgt, position_tolerance, orientation_tolerance, unreachable)
    msg = (f"{status.name}: exhaustive: {len(combos)} combinations x {N}^{n} pressures"
           f"{', polished' if polish else ''}: position error {pe * 1e3:.4g} mm")
    return PlanResult(status, pats, pressures, tip, pe, oe, time.perf_counter() - t0, len(combos), msg,
                      stats={"cost": cost, "grid_cost": float(combo_cost.min())})


def multistart_pose_search(solver, position, orientation=None, orientation_weight=0.0, starts=2048, seed=0,
                           max_iter=60) -> PlanResult:
    """Long reference search for chains too long for :func:`exhaustive_pose_search`: ``starts``
    seeded random starts (a candidate combination drawn uniformly per segment, stretches
    uniform on the stable branch) plus the corners of the stretch box for the straight chain,
    all polished by the solver's batched Newton method (``max_iter`` iterations), then the
    solver's choice rule and ``forward_kinematics`` for the reported errors.  Independent of
    the solver's start selection (bound or split), not of its model tables.
    """
    from .bound_search import Polished
    from .newton import bounded_newton

    t0 = time.perf_counter()
    tgt, why = parse_pose(position, orientation, orientation_weight, solver.base)
    if why:
        return solver.invalid(why)
    rng = np.random.default_rng(seed)
    tables = solver.tables
    n = len(tables)
    cidx = np.stack([m.pose[rng.integers(0, m.pose.size, starts)] for m in tables], axis=1)
    x0 = np.stack([rng.uniform(1.0, m.lam_max, starts) for m in tables], axis=1)
    cidx[0], x0[0] = [m.extend for m in tables], [1.0] * n
    cidx[1], x0[1] = [m.extend for m in tables], [m.lam_max for m in tables]
    xs, cs = [], []
    for a in range(0, starts, 512):
        x, c, _ = bounded_newton(tables, cidx[a:a + 512], x0[a:a + 512], tgt, max_iter=max_iter)
        xs.append(x)
        cs.append(c)
    njam = sum(m.n_jammed[cidx[:, i]] for i, m in enumerate(tables))
    found = Polished(cidx, np.concatenate(xs), np.concatenate(cs), njam,
                     {"method": "multistart", "summary": f"multi-start reference: {starts} random starts polished",
                      "starts": starts, "lower_bound": 0.0}, "")
    return solver._choose(tgt, found, t0)
