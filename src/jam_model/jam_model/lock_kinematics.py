"""The paper's bending rule with lock lengths: jammed fibers locked at any stretch (pure, vectorized).

A fiber jammed while the segment is inflated locks at the length it has at that instant (Fig S6:
"the extent of pre-strain does not significantly influence the resultant force"). Its *lock
stretch* lam_L is that length over the rest length L; the paper's rule is the case lam_L = 1
(fibers jammed at rest). ``docs/model.md``, "Lock lengths", derives the rule implemented here:

With plane sections at the fiber radius r, a generator at angle theta has the stretch
``a - c . n(theta)``, where ``a = s / L`` is the centreline stretch, ``c = r a kappa (cos phi,
sin phi)`` the (dimensionless) bend vector and ``n(theta) = (cos theta, sin theta)``. The
segment takes the state that extends it most,

    maximise a   subject to   a + |c| <= lam              (no generator beyond the free stretch of eq 28)
                              a - c . n_j <= lam_L,j       (no jammed fiber beyond its lock: tension only)

and, among the states with that extension, the least bent one (the smallest |c|). The problem is
convex (a second-order cone program in (a, c)); its solution lies where the active constraints
meet, so it is found by enumerating those points in closed form. With every lam_L,j = 1 it is the
paper's rule exactly: the covering arc's end fibers taut, the generator opposite the bend at lam,
and LOCKED (a = 1, c = 0) when the jammed fibers cover pi or more. Directions are in [-pi, pi).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from .errors import ModelError

__all__ = ["LockedSection", "locked_section", "fiber_stretch", "TIE_TOLERANCE"]

#: Two candidate states whose extensions differ by less than this (relative to the stretches)
#: are a tie, decided for the less bent one: rounding leaves ~1e-16 where the paper's rule is
#: LOCKED (fibers covering pi), which would otherwise pick a bend at right angles to them.
TIE_TOLERANCE = 1e-12
#: Sections solved per block (the candidates of a block stay in cache).
_BLOCK = 512


@dataclass(frozen=True)
class LockedSection:
    """The state of a segment's sections (arrays over the batch)."""

    mode: np.ndarray        # int8 Mode values: EXTEND (no fiber holds), BEND, LOCKED (held straight)
    stretch: np.ndarray     # 1, centreline stretch a = s / L
    bend_x: np.ndarray      # 1, c_x = r a kappa cos(phi)
    bend_y: np.ndarray      # 1, c_y = r a kappa sin(phi)

    @property
    def bend(self) -> np.ndarray:
        """|c| = r a kappa: the bend angle is |c| L / r (rad)."""
        return np.hypot(self.bend_x, self.bend_y)


def _pairs(q: int):
    return np.array(list(itertools.combinations(range(q), 2)), dtype=np.intp).reshape(-1, 2)


def _triples(q: int):
    return np.array(list(itertools.combinations(range(q), 3)), dtype=np.intp).reshape(-1, 3)


def _check(lam, locks, angles):
    lam = np.asarray(lam, dtype=float)
    locks = np.asarray(locks, dtype=float)
    ang = np.asarray(angles, dtype=float).reshape(-1)
    q = ang.size
    if locks.ndim == 0 or locks.shape[-1] != q:
        raise ModelError(f"lock stretches must have one entry per fiber: shape (..., {q}), got {locks.shape}")
    if lam.size and not (np.isfinite(lam).all() and lam.min() >= 1.0):
        raise ModelError(f"stretch must be finite and >= 1 (inflation; 1 = rest), got {lam.min()!r}")
    bad = ~((locks > 0.0) | (locks == math.inf))
    if bad.any():
        raise ModelError(f"lock stretches must be > 0 (inf: free fiber), got {locks[bad].ravel()[0]!r}")
    return lam, locks, ang


def locked_section(stretch, locks, fiber_angles) -> LockedSection:
    """The section state of segments with locked fibers (see the module docstring).

    stretch: free stretch lam >= 1 of eq 28, shape (...); locks: (..., q) lock stretches of the
    jammed fibers, ``inf`` for a free fiber; fiber_angles: (q,) rad. Batch shapes broadcast.
    """
    lam, locks, ang = _check(stretch, locks, fiber_angles)
    batch = np.broadcast_shapes(lam.shape, locks.shape[:-1])
    q = ang.size
    lam_f = np.broadcast_to(lam, batch).reshape(-1)
    Lk = np.broadcast_to(locks, batch + (q,)).reshape(-1, q)
    nx, ny = np.cos(ang), np.sin(ang)
    if lam_f.size == 1:
        m, a, cx, cy = section_scalar(float(lam_f[0]), Lk[0].tolist(), nx.tolist(), ny.tolist())
        return LockedSection(np.full(batch, m, dtype=np.int8), np.full(batch, a), np.full(batch, cx),
                             np.full(batch, cy))
    parts = [_solve(lam_f[i:i + _BLOCK], Lk[i:i + _BLOCK], nx, ny) for i in range(0, max(lam_f.size, 1), _BLOCK)]
    mode, a, cx, cy = (np.concatenate([p[n] for p in parts]) for n in range(4))
    return LockedSection(mode.reshape(batch), a.reshape(batch), cx.reshape(batch), cy.reshape(batch))


def _solve(lam, L, nx, ny):
    """(mode, a, c_x, c_y) for lam (B,), locks L (B, q), fiber normals (q,)."""
    B, q = L.shape
    held = np.isfinite(L)
    Lf = np.where(held, L, 0.0)
    cands = [np.zeros((B, 1, 2))]                                     # c = 0
    d = np.where(held, lam[:, None] - Lf, 0.0)
    one = np.where(d > 0.0, 0.5 * d, 0.0)                             # the wall and one fiber taut
    cands.append(np.stack([one * nx, one * ny], axis=-1))
    if q >= 2:
        P = _pairs(q)
        j, k = P[:, 0], P[:, 1]
        both = held[:, j] & held[:, k]
        # ridge of two fibers, its point nearest c = 0: c . (n_j - n_k) = L_k - L_j
        mx, my = nx[j] - nx[k], ny[j] - ny[k]
        m2 = mx * mx + my * my
        t = np.where(both, (Lf[:, k] - Lf[:, j]) / m2, 0.0)
        cands.append(np.stack([t * mx, t * my], axis=-1))
        # the wall and two fibers taut: c . n_i = d_i - |c| for i = j, k; with N = [n_j; n_k],
        # c = u - rho w (u = N^-1 d, w = N^-1 1) and |c| = rho: (|w|^2 - 1) rho^2 - 2 (u.w) rho + |u|^2 = 0
        det = nx[j] * ny[k] - ny[j] * nx[k]
        ok = both & (np.abs(det) > 1e-9) & (d[:, j] > 0.0) & (d[:, k] > 0.0)
        inv = np.where(np.abs(det) > 1e-9, 1.0 / np.where(det == 0.0, 1.0, det), 0.0)
        dj, dk = d[:, j], d[:, k]
        ux = (ny[k] * dj - ny[j] * dk) * inv
        uy = (-nx[k] * dj + nx[j] * dk) * inv
        wx = (ny[k] - ny[j]) * inv
        wy = (-nx[k] + nx[j]) * inv
        A2 = wx * wx + wy * wy - 1.0
        B2 = ux * wx + uy * wy
        C2 = ux * ux + uy * uy
        disc = np.maximum(B2 * B2 - A2 * C2, 0.0)
        qq = B2 + np.copysign(np.sqrt(disc), B2)
        with np.errstate(divide="ignore", invalid="ignore"):
            r1 = np.where(A2 != 0.0, qq / A2, np.inf)
            r2 = np.where(qq != 0.0, C2 / qq, 0.0)
        for rho in (r1, r2):
            good = ok & np.isfinite(rho) & (rho >= 0.0)
            rho = np.where(good, rho, 0.0)
            cands.append(np.stack([np.where(good, ux - rho * wx, 0.0), np.where(good, uy - rho * wy, 0.0)], axis=-1))
    if q >= 3 and (held.sum(axis=1) >= 3).any():
        T = _triples(q)
        three = held[:, T].all(axis=2)
        # a - c . n_i = L_i for the three fibers: (1, -n_i) (a, c) = L_i
        M = np.stack([np.ones(T.shape), -nx[T], -ny[T]], axis=-1)          # (t, 3, 3)
        rhs = Lf[:, T]                                                      # (B, t, 3)
        sol = np.linalg.solve(np.broadcast_to(M, (B,) + M.shape), rhs[..., None])[..., 0]
        cands.append(np.where(three[..., None], sol[..., 1:], 0.0))
    C = np.concatenate(cands, axis=1)                                       # (B, K, 2)
    norm = np.hypot(C[..., 0], C[..., 1])
    proj = C[..., 0, None] * nx + C[..., 1, None] * ny                      # (B, K, q)
    fib = np.where(held[:, None, :], Lf[:, None, :] + proj, np.inf).min(axis=2)
    value = np.minimum(lam[:, None] - norm, fib)                            # the extension each allows
    best = value.max(axis=1)
    scale = np.maximum(lam, np.where(held, np.abs(Lf), 0.0).max(axis=1, initial=0.0))
    near = value >= (best - TIE_TOLERANCE * scale)[:, None]
    pick = np.argmin(np.where(near, norm, np.inf), axis=1)
    rows = np.arange(B)
    cx, cy = C[rows, pick, 0], C[rows, pick, 1]
    a = value[rows, pick]
    bent = (cx != 0.0) | (cy != 0.0)
    extend = ~bent & (a >= lam - TIE_TOLERANCE * scale)
    mode = np.where(bent, 1, np.where(extend, 0, 2)).astype(np.int8)
    a = np.where(extend, lam, a)
    return mode, a, cx + 0.0, cy + 0.0


def section_scalar(lam: float, locks, nx, ny) -> tuple[int, float, float, float]:
    """:func:`locked_section` for one section, in plain Python (the same candidates, only those
    of the jammed fibers): (mode, a, c_x, c_y). ``locks``: one per fiber, inf = free."""
    held = [i for i, v in enumerate(locks) if v != math.inf]
    cands = [(0.0, 0.0)]
    for i in held:
        d = lam - locks[i]
        if d > 0.0:
            cands.append((0.5 * d * nx[i], 0.5 * d * ny[i]))
    for j, k in itertools.combinations(held, 2):
        mx, my = nx[j] - nx[k], ny[j] - ny[k]
        t = (locks[k] - locks[j]) / (mx * mx + my * my)
        cands.append((t * mx, t * my))
        det = nx[j] * ny[k] - ny[j] * nx[k]
        dj, dk = lam - locks[j], lam - locks[k]
        if abs(det) <= 1e-9 or not (dj > 0.0 and dk > 0.0):
            continue
        inv = 1.0 / det
        ux, uy = (ny[k] * dj - ny[j] * dk) * inv, (-nx[k] * dj + nx[j] * dk) * inv
        wx, wy = (ny[k] - ny[j]) * inv, (-nx[k] + nx[j]) * inv
        A2, B2, C2 = wx * wx + wy * wy - 1.0, ux * wx + uy * wy, ux * ux + uy * uy
        qq = B2 + math.copysign(math.sqrt(max(B2 * B2 - A2 * C2, 0.0)), B2)
        for rho in ((qq / A2) if A2 != 0.0 else math.inf, (C2 / qq) if qq != 0.0 else 0.0):
            if math.isfinite(rho) and rho >= 0.0:
                cands.append((ux - rho * wx, uy - rho * wy))
    if len(held) >= 3:
        for T in itertools.combinations(held, 3):
            M = np.array([[1.0, -nx[i], -ny[i]] for i in T])
            sol = np.linalg.solve(M, np.array([locks[i] for i in T]))
            cands.append((float(sol[1]), float(sol[2])))
    best = -math.inf
    scored = []
    for cx, cy in cands:
        norm = math.hypot(cx, cy)
        v = lam - norm
        for i in held:
            v = min(v, locks[i] + cx * nx[i] + cy * ny[i])
        scored.append((v, norm, cx, cy))
        best = max(best, v)
    scale = max([lam] + [abs(locks[i]) for i in held])
    v, _, cx, cy = min((s for s in scored if s[0] >= best - TIE_TOLERANCE * scale), key=lambda s: s[1])
    if cx != 0.0 or cy != 0.0:
        return 1, v, cx + 0.0, cy + 0.0
    if v >= lam - TIE_TOLERANCE * scale:
        return 0, lam, 0.0, 0.0
    return 2, v, 0.0, 0.0


def fiber_stretch(fiber_angles, curvature, direction, arc_length, length, fiber_radius) -> np.ndarray:
    """Each fiber's stretch (its length over the rest length L) in a constant-curvature state:
    ``s / L (1 - kappa r cos(theta_j - phi))`` (Note S3, "projecting onto the plane of
    curvature"); vectorized over the state's batch, returns (..., q)."""
    ang = np.asarray(fiber_angles, dtype=float).reshape(-1)
    k = np.asarray(curvature, dtype=float)[..., None]
    phi = np.asarray(direction, dtype=float)[..., None]
    s = np.asarray(arc_length, dtype=float)[..., None]
    return s / float(length) * (1.0 - k * float(fiber_radius) * np.cos(ang - phi))
