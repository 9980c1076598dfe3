"""The continuous solve: a batched, bounded, damped Newton method in stretch space.

The model is the spline chain of the per-segment tables (``tables.SegmentTable``): the tip of
a chain is the product of the segments' local transforms.  Many starts (one per candidate
combination) are polished at once, vectorized; see :func:`bounded_newton`.
"""

from __future__ import annotations

import functools
import time

import numpy as np

from .checks import PoseTarget
from .rotations import rotation_vectors

#: m, a polished cost below this is converged (far below result.TIE_TOLERANCE)
COST_FLOOR = 1e-10


def chain_eval(tables, cidx: np.ndarray, lam: np.ndarray):
    """Spline chain (chain base frame): R (B, 3, 3), p (B, 3) for candidate indices and stretches."""
    M = tables[0].local(cidx[:, 0], lam[:, 0])
    R, p = M[:, :, :3], M[:, :, 3]
    for i in range(1, len(tables)):
        M = tables[i].local(cidx[:, i], lam[:, i])
        p = p + (R @ M[:, :, 3:4])[:, :, 0]
        R = R @ M[:, :, :3]
    return R, p

def position_derivatives(tables, target: np.ndarray, cidx: np.ndarray, X: np.ndarray):
    """|p - target|^2, its half-gradient J^T r and the Hessian of |r|^2 / 2, from the
    analytic stretch derivatives of the spline tables (position-only targets)."""
    k, n = X.shape
    if n == 2:
        return _position_derivatives_2(tables, target, cidx, X)
    loc = [tables[i].local_derivatives(cidx[:, i], X[:, i]) for i in range(n)]
    # suffix points: x[i] = tip position in segment i's base frame
    xs = [None] * (n + 1)
    xs[n] = np.zeros((k, 3))
    for i in range(n - 1, -1, -1):
        V = loc[i][0]
        xs[i] = (V[:, :, :3] @ xs[i + 1][:, :, None])[:, :, 0] + V[:, :, 3]
    # prefix rotations: RP[i] = R_0 ... R_{i-1}
    RP = [None] * n
    RP[0] = None
    for i in range(1, n):
        Ri = loc[i - 1][0][:, :, :3]
        RP[i] = Ri if RP[i - 1] is None else RP[i - 1] @ Ri

    def apply(Rpre, v):
        return v if Rpre is None else (Rpre @ v[:, :, None])[:, :, 0]

    r0 = xs[0] - target
    J = np.empty((k, n, 3))
    H = np.empty((k, n, n))
    for a in range(n):
        _, D1, D2 = loc[a]
        J[:, a] = apply(RP[a], (D1[:, :, :3] @ xs[a + 1][:, :, None])[:, :, 0] + D1[:, :, 3])
        paa = apply(RP[a], (D2[:, :, :3] @ xs[a + 1][:, :, None])[:, :, 0] + D2[:, :, 3])
        H[:, a, a] = np.einsum("km,km->k", paa, r0)
        M = loc[a][1][:, :, :3]                   # R_a' then the rotations between a and b
        for b in range(a + 1, n):
            Db = loc[b][1]
            v = (Db[:, :, :3] @ xs[b + 1][:, :, None])[:, :, 0] + Db[:, :, 3]
            pab = apply(RP[a], (M @ v[:, :, None])[:, :, 0])
            c = np.einsum("km,km->k", pab, r0)
            H[:, a, b] = c
            H[:, b, a] = c
            M = M @ loc[b][0][:, :, :3]
    H += J @ np.swapaxes(J, 1, 2)
    g = np.einsum("knm,km->kn", J, r0)
    return np.einsum("km,km->k", r0, r0), g, H

def _position_derivatives_2(tables, target, cidx, X):
    """Two-segment special case of _position_derivatives (same formulas, fewer numpy calls)."""
    A, A1, A2 = tables[0].local_derivatives(cidx[:, 0], X[:, 0])
    B, B1, B2 = tables[1].local_derivatives(cidx[:, 1], X[:, 1])
    t2 = B[:, :, 3:4]
    Rs = np.concatenate([A[:, :, :3], A1[:, :, :3], A2[:, :, :3]], axis=1)      # (k, 9, 3)
    u = (Rs @ t2)[:, :, 0]                                                     # R1 t2, R1' t2, R1'' t2
    w = A[:, :, :3] @ np.concatenate([B1[:, :, 3:4], B2[:, :, 3:4]], axis=2)    # R1 t2', R1 t2''
    v12 = (A1[:, :, :3] @ B1[:, :, 3:4])[:, :, 0]                               # R1' t2'
    r0 = A[:, :, 3] + u[:, 0:3] - target
    J = np.stack([A1[:, :, 3] + u[:, 3:6], w[:, :, 0]], axis=1)                 # (k, 2, 3)
    H = J @ np.swapaxes(J, 1, 2)
    H[:, 0, 0] += np.sum((A2[:, :, 3] + u[:, 6:9]) * r0, axis=1)
    H[:, 1, 1] += np.sum(w[:, :, 1] * r0, axis=1)
    c = np.sum(v12 * r0, axis=1)
    H[:, 0, 1] += c
    H[:, 1, 0] += c
    g = np.sum(J * r0[:, None, :], axis=2)
    return np.sum(r0 * r0, axis=1), g, H

def pose_residual(R, p, tgt: PoseTarget):
    rp = p - tgt.position
    if tgt.weight > 0.0:
        ro = tgt.weight * rotation_vectors(np.swapaxes(tgt.R, -1, -2)[None] @ R)
        return np.concatenate([rp, ro], axis=1)
    return rp

def bounded_newton(tables, cidx: np.ndarray, x0: np.ndarray, tgt: PoseTarget, max_iter: int = 30,
                   deadline=None):
    """Batched bounded damped-Newton polish in stretch space from starts x0 (K, n).

    The model is the spline chain; residuals r (position, and w * rotation vector), cost
    f = |r|^2 / 2.  Derivatives by central differences on the splines (no physics
    evaluation; the spline's end polynomials extend smoothly past the bounds): gradient
    J^T r and the full Hessian J^T J + sum r_k Hess(r_k) (Gauss-Newton alone converges
    only linearly for the large residuals of unreachable targets).  Variables at a bound
    whose gradient points outward are held; the step is damped Levenberg-Marquardt style
    (and shifted to positive definite) and accepted only if the cost decreases.
    Returns (x (K, n), cost (K,), iterations) with cost = sqrt(|dp|^2 + (w angle)^2).
    """
    K, n = x0.shape
    lo = np.ones(n)
    hi = np.array([m.lam_max for m in tables])
    h = 1e-4
    eye = np.eye(n)
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    offs = np.zeros((1 + 2 * n + len(pairs), n))
    offs[1:1 + n] = h * eye
    offs[1 + n:1 + 2 * n] = -h * eye
    for q, (i, j) in enumerate(pairs):
        offs[1 + 2 * n + q, i] = h
        offs[1 + 2 * n + q, j] = h
    S = offs.shape[0]

    def evaluate(ci, X):
        k = X.shape[0]
        Xs = (X[:, None, :] + offs[None]).reshape(-1, n)
        Cs = np.repeat(ci, S, axis=0)
        R, p = chain_eval(tables, Cs, Xs)
        r = pose_residual(R, p, tgt).reshape(k, S, -1)
        r0, rp, rm = r[:, 0], r[:, 1:1 + n], r[:, 1 + n:1 + 2 * n]
        J = (rp - rm) / (2.0 * h)                                  # (k, n, m)
        H = J @ np.swapaxes(J, 1, 2)
        d2 = (rp - 2.0 * r0[:, None] + rm) / (h * h)
        H[:, np.arange(n), np.arange(n)] += np.einsum("knm,km->kn", d2, r0)
        for q, (i, j) in enumerate(pairs):
            mixed = (r[:, 1 + 2 * n + q] - rp[:, i] - rp[:, j] + r0) / (h * h)
            c = np.einsum("km,km->k", mixed, r0)
            H[:, i, j] += c
            H[:, j, i] += c
        g = np.einsum("knm,km->kn", J, r0)
        return np.einsum("km,km->k", r0, r0), g, H

    if tgt.weight == 0.0:
        evaluate = functools.partial(position_derivatives, tables, tgt.position)
    x = np.minimum(np.maximum(x0, lo), hi)
    f, g, H = evaluate(cidx, x)
    mu = np.full(K, 1e-6)
    stop = np.zeros(K, dtype=bool)
    iterations = 0
    for _ in range(max_iter):
        iterations += 1
        if deadline is not None and iterations > 1 and time.perf_counter() >= deadline:
            break
        fixed = ((x <= lo + 1e-14) & (g > 0.0)) | ((x >= hi - 1e-14) & (g < 0.0))
        free = ~fixed
        gf = g * free
        Hf = H * (free[:, :, None] & free[:, None, :]) + fixed[:, :, None] * eye[None]
        if n == 1:
            lhs = Hf[:, 0, 0]
            tau = np.maximum(0.0, -1.5 * lhs) + mu * np.maximum(np.abs(lhs), 1e-30)
            step = -gf / (lhs + tau)[:, None]
        elif n == 2:
            a_, b_, d_ = Hf[:, 0, 0], Hf[:, 0, 1], Hf[:, 1, 1]
            lam_min = 0.5 * (a_ + d_) - np.sqrt(0.25 * (a_ - d_) ** 2 + b_ * b_)
            tau = np.maximum(0.0, -1.5 * lam_min) + mu * np.maximum(np.maximum(np.abs(a_), np.abs(d_)), 1e-30)
            a_ = a_ + tau
            d_ = d_ + tau
            det = a_ * d_ - b_ * b_
            step = np.stack([-(d_ * gf[:, 0] - b_ * gf[:, 1]), -(a_ * gf[:, 1] - b_ * gf[:, 0])], 1) / det[:, None]
        else:
            lam_min = np.linalg.eigvalsh(Hf)[:, 0]
            scale = np.maximum(np.abs(np.diagonal(Hf, axis1=1, axis2=2)).max(axis=1), 1e-30)
            tau = np.maximum(0.0, -1.5 * lam_min) + mu * scale
            step = np.linalg.solve(Hf + tau[:, None, None] * eye[None], -gf[:, :, None])[:, :, 0]
        # predicted decrease of |r|^2 (= 2 f_half): converged when negligible
        pred = -2.0 * np.sum(gf * step, axis=1) - np.einsum("kn,knm,km->k", step, Hf, step)
        stop |= pred <= 1e-14 * f + 1e-30
        if stop.all():
            break
        # truncate the step at the first bound it meets (per-coordinate clipping would bend a
        # Newton step along a narrow valley and stall), snapping that coordinate onto it
        with np.errstate(divide="ignore", invalid="ignore"):
            room = np.where(step > 0.0, (hi - x) / step, np.where(step < 0.0, (lo - x) / step, np.inf))
        alpha = np.minimum(room.min(axis=1), 1.0)
        xn = x + alpha[:, None] * step
        hit = room <= alpha[:, None] * (1.0 + 1e-12)
        xn = np.where(hit & (step > 0.0), hi, np.where(hit & (step < 0.0), lo, xn))
        xn = np.minimum(np.maximum(xn, lo), hi)
        fn, gn, Hn = evaluate(cidx, xn)
        acc = (fn < f) & ~stop
        moved = np.abs(xn - x).max(axis=1)
        small = acc & (f - fn <= 1e-13 * f + 1e-30)
        x = np.where(acc[:, None], xn, x)
        g = np.where(acc[:, None], gn, g)
        H = np.where(acc[:, None, None], Hn, H)
        f = np.where(acc, fn, f)
        mu = np.where(acc, np.maximum(mu * 0.1, 1e-9), np.maximum(mu * 10.0, 1e-4))
        stop |= small | (moved <= 1e-12) | (f <= COST_FLOOR ** 2) | (mu > 1e8)
        if stop.all():
            break
    return x, np.sqrt(f), iterations
