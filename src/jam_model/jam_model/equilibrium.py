"""Equilibrium segment model: finite fiber stiffness and plane sections (beyond the paper).

The paper's kinematic rule (Note S3) treats a jammed fiber as inextensible and puts the
free generator at the free stretch of eq 28.  Here the segment is a beam in equilibrium
instead (``docs/model.md``, "Equilibrium segment model"):

* plane sections: a material line at angle theta and radius rho of the cross-section has
  the stretch ``lam(theta) = a - rho (b_x cos theta + b_y sin theta)``, where ``a = s / L``
  is the centreline stretch and ``b = a kappa (cos phi, sin phi)`` (1/m) the curvature
  vector times a (the same kinematics as the paper's: a taut fiber at phi +- delta keeps
  ``s (1 - kappa r cos delta)``);
* the wall, a thin tube at the inner radius R (eq 28's R), carries in each generator the
  uniaxial Ogden line force of eqs 26-27, per unit undeformed circumference (N/m),
  ``n(lam) = T sum_p mu_p (lam^(a_p - 1) - lam^(-a_p/2 - 1))`` = (R/2) P_eq28(lam);
* each fiber j at radius r is a tension-only spring of stiffness k_j (N/m; the pre-slip
  jammed stiffness of Note S2, eqs 10/12, at its vacuum; 0 for a free fiber):
  ``T_j = k_j L max(lam_j - lam_L,j, 0)`` (N), lam_L,j its lock stretch (its length when it
  jammed over L; 1, the default, when it jammed at rest);
* the chamber pressure P pushes the end cap with ``P pi R^2`` (N) at the section's centre.

Every section then balances ``int n R dtheta + sum T_j = P pi R^2`` (axial force) and
``int n R (R cos, R sin) dtheta + sum T_j r (cos, sin theta_j) = 0`` (the two bending
moments about the centre, N m).  These are the gradient of the potential

    Pi / L = int w(lam) R dtheta + sum_j k_j L (lam_j - lam_L,j)_+^2 / 2 - P pi R^2 a,

``w(lam) = T sum_p (mu_p / a_p)(lam^a_p + 2 lam^(-a_p/2) - 3)`` (eq 20 at the uniaxial
stretches lam, lam^-1/2), which is strictly convex while every generator stays in
(lam_lo, lam*) where dn/dlam > 0 (lam* is eq 28's limit point).  So the equilibrium, when
it exists, is unique; it is found by Newton's method on the gradient with a line search on
the directional derivative (``bounded_newton``), with ``scipy.optimize.least_squares`` as
a fallback, and refused (``ModelError`` with the reason) when neither converges.  The
circumferential integrals use the trapezoidal rule on QUADRATURE_NODES equally spaced
angles (exponentially convergent for a smooth periodic integrand; the tests check it
against ``scipy.integrate.quad``).

Unknowns are scaled as ``y = (a - 1, R b_x, R b_y)`` and the line force is evaluated with
expm1/log1p, so small strains keep full relative precision.  SI units: Pa, m, N, N/m, rad.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .actuator import _check_ogden, stretch_from_pressure
from .errors import ModelError
from .fiber import jammed_stiffness
from .kinematics import (ChainPose, Mode, _check_base, _curvature_core, _pattern_array, arc_transform,
                         pattern_geometry)
from .params import (FiberParams, OgdenParams, SegmentParams, _as_float_array, _check_int, _check_positive, _check_real,
                     _fmt)

__all__ = ["QUADRATURE_NODES", "BEND_TOLERANCE", "SegmentEquilibrium", "Residuals", "wall_line_force",
           "solve_segment", "equilibrium_residuals", "taut_fiber_stiffness", "segment_equilibrium",
           "equilibrium_chain", "jammed_fiber_strain", "strain_limited_pressure", "strain_reason"]

#: Circumferential quadrature nodes (trapezoidal rule) of the wall integrals.
QUADRATURE_NODES = 64
#: A bend angle at or below this fraction of the segment's deformation (bend angle plus
#: centreline strain x L / r) is rounding: the segment is LOCKED (taut fibers, no bend).
BEND_TOLERANCE = 1e-9
#: Pa: residuals are relative to the loads, and at least to the end-cap load at this pressure.
_PRESSURE_FLOOR = 1e-6
#: Pa: pressures below this are the rest state: near the subnormals no relative precision is left,
#: and the rest state's residual against the floor's load is then below 1e-9.
_REST_PRESSURE = 1e-15
#: Newton stops when the relative residual is at or below this.
_RESIDUAL_TARGET = 1e-14
#: A solution is accepted when its relative residual is at or below this (or what the
#: conditioning allows, see _attainable).
_RESIDUAL_ACCEPT = 1e-10
_MAX_ITERATIONS = 100
_EPS = np.finfo(float).eps


@dataclass(frozen=True)
class SegmentEquilibrium:
    """Equilibrium of one segment (every array has one entry per fiber, in scene order)."""

    name: str
    mode: Mode                  # EXTEND: no taut fiber; LOCKED: taut, bend at rounding level; BEND otherwise
    stretch: float              # centreline stretch a = s / L
    strain: float               # a - 1, exact where 1 + strain rounds to 1 (tiny pressures)
    free_stretch: float         # lam(P) of eq 28 (the kinematic model's `stretch`)
    curvature: float            # 1/m
    direction: float            # rad, bend direction phi in [-pi, pi) (0 when straight)
    bend_angle: float           # rad, kappa s
    arc_length: float           # m, s = a L
    pressure: float             # Pa gauge
    fiber_stiffness: np.ndarray  # (q,) N/m, 0 = free fiber
    fiber_stretch: np.ndarray    # (q,) lam_j (plane sections at the fiber radius)
    fiber_extension: np.ndarray  # (q,) m, L (lam_j - 1); < 0: the fiber is shorter than at rest (slack)
    fiber_strain: np.ndarray     # (q,) 1, lam_j - 1 (Note S1's limit applies to the jammed fibers' strain)
    fiber_tension: np.ndarray    # (q,) N, >= 0
    taut: np.ndarray             # (q,) bool, fiber in tension
    residual: float              # relative residual of force and moments at the solution
    iterations: int
    method: str                  # "newton" or "least_squares"
    lock_stretch: np.ndarray | None = None   # (q,) 1, the lock stretches solved with (None: 1, jammed at rest)


@dataclass(frozen=True)
class Residuals:
    """Force and moment balance of a section (N, N m) and the scales they are relative to."""

    force: float          # N, wall + fibers - P pi R^2
    moment_x: float       # N m, about the section's x axis direction: sum F x
    moment_y: float       # N m, sum F y
    force_scale: float    # N, P pi R^2 + sum |wall| + sum T_j
    moment_scale: float   # N m, R sum |wall| + r sum T_j

    @property
    def relative(self) -> float:
        f = abs(self.force) / self.force_scale if self.force_scale > 0.0 else abs(self.force)
        m = math.hypot(self.moment_x, self.moment_y)
        m = m / self.moment_scale if self.moment_scale > 0.0 else m
        return max(f, m)


# --------------------------------------------------------------------------- the wall
def _ogden_terms(ogden: OgdenParams):
    """(mu_p, exponent a_p - 1, exponent -a_p/2 - 1) per Ogden term (Pa, 1, 1)."""
    c = ogden.lateral_exponent          # 1/2: eq 28's uniaxial wall; 1: the constrained one
    return tuple((float(m), float(a) - 1.0, -c * float(a) - 1.0) for m, a in zip(ogden.mu, ogden.alphas))


def _line_force(e, terms, T):
    """n(1 + e) (N/m) and dn/dlam (N/m) for strain arrays e = lam - 1 > -1 (eqs 26-27 per
    generator), with expm1/log1p so that small strains keep full relative precision."""
    log_lam = np.log1p(e)
    n = 0.0
    lam_dn = 0.0                  # lam dn/dlam = sum mu_p (p1 lam^p1 - p2 lam^p2)
    for mu, p1, p2 in terms:
        q1 = np.expm1(p1 * log_lam)
        q2 = np.expm1(p2 * log_lam)
        n = n + mu * (q1 - q2)
        lam_dn = lam_dn + mu * (p1 * (1.0 + q1) - p2 * (1.0 + q2))
    return T * n, T * lam_dn / (1.0 + e)


def wall_line_force(stretch, ogden: OgdenParams | None = None, wall_thickness: float = 1.2e-3):
    """Axial line force of the wall (N per m of undeformed circumference) at ``stretch``.

    Eqs 26-27 per generator: sigma_1 = sum mu_p (lam^a_p - lam^(-a_p/2)) on the deformed
    wall thickness T / lam, so ``n = T sum_p mu_p (lam^(a_p-1) - lam^(-a_p/2-1))``; in free
    extension ``2 pi R n = P pi R^2`` is eq 28.  Vectorized; stretch > 0.
    """
    terms = _ogden_terms(_check_ogden(ogden))
    lam = _as_float_array("stretch", stretch)
    if lam.size and not (lam > 0.0).all():
        raise ModelError(f"stretch must be > 0, got {_fmt(lam[~(lam > 0.0)].ravel()[0])}")
    if not wall_thickness > 0.0:
        raise ModelError(f"wall_thickness must be > 0 m, got {_fmt(wall_thickness)}")
    n, _ = _line_force(lam - 1.0, terms, float(wall_thickness))
    n = np.asarray(n, dtype=float)
    return n[()] if n.ndim == 0 else n


@functools.lru_cache(maxsize=256)
def _section(angles: tuple, R: float, T: float, r: float, ogden: OgdenParams):
    """Quadrature and fiber geometry of one section (cached per segment geometry)."""
    M = QUADRATURE_NODES
    th = 2.0 * math.pi * np.arange(M) / M
    W = np.stack([np.ones(M), -np.cos(th), -np.sin(th)])           # d(lam_i)/dy, (3, M)
    rho = r / R
    ang = np.asarray(angles, dtype=float)
    V = np.stack([np.ones(ang.size), -rho * np.cos(ang), -rho * np.sin(ang)])   # d(lam_j)/dy, (3, q)
    for a in (W, V):
        a.setflags(write=False)
    return W, V, R * 2.0 * math.pi / M, _ogden_terms(ogden), lam_bounds(ogden), math.pi * R * R


@functools.lru_cache(maxsize=64)
def lam_bounds(ogden: OgdenParams) -> tuple[float, float]:
    """(lam_lo, lam_hi): the stretch interval around 1 where dn/dlam > 0 (the potential is
    convex there); lam_hi is eq 28's limit point lam* (capped at 1e3 without one).

    A geometric grid brackets the first sign change of dn/dlam on each side of 1 and brentq
    then finds the root to rounding level: the grid point alone is up to 0.16 % inside it.
    """
    from scipy.optimize import brentq

    terms = _ogden_terms(ogden)

    def dn(lam):
        return _line_force(np.asarray(lam, dtype=float) - 1.0, terms, 1.0)[1]

    def edge(grid, cap):
        bad = np.nonzero(dn(grid) <= 0.0)[0]
        if not bad.size:
            return cap
        inside, outside = float(grid[bad[0] - 1]), float(grid[bad[0]])
        if float(dn(outside)) == 0.0:
            return outside
        return float(brentq(lambda x: float(dn(x)), min(inside, outside), max(inside, outside),
                            xtol=1e-300, rtol=4.0 * _EPS, maxiter=200))

    lam_lo = edge(np.geomspace(1.0, 1e-6, 2001), 1e-6)
    lam_hi = edge(np.geomspace(1.0, 1e3, 4001), 1e3)
    return lam_lo, lam_hi


# --------------------------------------------------------------------------- validation
def _check_segment(segment) -> SegmentParams:
    if not isinstance(segment, SegmentParams):
        raise ModelError(f"segment must be a SegmentParams, got {type(segment).__name__}")
    return segment


def _check_lock(segment: SegmentParams, lock_stretch):
    """None (every fiber locked at its rest length) or the lock strains lam_L - 1 (q,)."""
    if lock_stretch is None:
        return None
    lk = _as_float_array(f"lock_stretch (segment {segment.name!r})", lock_stretch)
    if lk.shape != (segment.n_fibers,):
        raise ModelError(f"lock_stretch of segment {segment.name!r} must have one entry per fiber: shape "
                         f"({segment.n_fibers},), got {lk.shape}")
    if lk.size and not (lk > 0.0).all():
        raise ModelError(f"lock_stretch must be > 0 (a fiber's length when it jammed over the rest length), got "
                         f"{_fmt(lk.min())} (segment {segment.name!r})")
    if not (lk != 1.0).any():
        return None                     # every fiber locked at rest: the solve without locks, exactly
    return lk - 1.0


def _check_stiffness(segment: SegmentParams, stiffness) -> np.ndarray:
    k = _as_float_array(f"fiber stiffness (segment {segment.name!r})", stiffness)
    if k.shape != (segment.n_fibers,):
        raise ModelError(f"fiber stiffness of segment {segment.name!r} must have one entry per fiber: shape "
                         f"({segment.n_fibers},), got {k.shape}")
    if k.size and not (k >= 0.0).all():
        raise ModelError(f"fiber stiffness must be >= 0 N/m (0 = free fiber), got {_fmt(k.min())} N/m "
                         f"(segment {segment.name!r})")
    return k


# --------------------------------------------------------------------------- the solve
def _evaluate(y, k, P, geo, T, L, lock=None):
    """Gradient g (N), Hessian H (N) of the potential and the section terms at y, or None
    outside the convex domain (a generator beyond (lam_lo, lam*)). ``lock``: the fibers' lock
    strains lam_L - 1 (None: 0, locked at rest)."""
    W, V, dtheta_R, terms, (lam_lo, lam_hi), area = geo
    e_wall = W.T @ y                                        # lam_i - 1 at the quadrature nodes
    if not (e_wall.min() > lam_lo - 1.0 and e_wall.max() < lam_hi - 1.0):
        return None
    n, dn = _line_force(e_wall, terms, T)
    if not (dn > 0.0).all():
        return None
    e_fib = V.T @ y                                         # lam_j - 1
    over = e_fib if lock is None else e_fib - lock          # lam_j - lam_L,j
    taut = (over > 0.0) & (k > 0.0)
    tension = np.where(taut, k * L * over, 0.0)             # N
    load = P * area                                         # N, P pi R^2 on the end cap
    wall = dtheta_R * n                                     # N per node
    g = W @ wall + V @ tension
    g[0] -= load
    Vt = V[:, taut]
    H = (W * (dtheta_R * dn)) @ W.T + (Vt * (k[taut] * L)) @ Vt.T
    return g, H, wall, tension, taut, e_fib, load


def _relative(g, wall, tension, load, rho):
    fs = load + float(np.abs(wall).sum()) + float(tension.sum())
    ms = float(np.abs(wall).sum()) + rho * float(tension.sum())      # moment scale / R
    f = abs(g[0]) / fs if fs > 0.0 else abs(g[0])
    m = math.hypot(g[1], g[2])
    m = m / ms if ms > 0.0 else m
    return max(f, m)


def _attainable(y, k, L, g_parts, rho):
    """Relative residual that rounding of y alone can leave: a fiber of stiffness k L (N per
    unit stretch) turns an error of eps in its stretch into k L eps of tension."""
    _, _, wall, tension, _, _, load = g_parts
    fs = load + float(np.abs(wall).sum()) + float(tension.sum())
    if fs <= 0.0:
        return _RESIDUAL_ACCEPT
    stiff = float((k * L).sum()) * 16.0 * _EPS * (1.0 + float(np.abs(y).sum()) * (1.0 + rho))
    return max(_RESIDUAL_ACCEPT, stiff / fs)


def bounded_newton(y, k, P, geo, T, L, rho, lock=None):
    """Newton's method on the gradient of the convex potential; the step length keeps every
    generator in the convex domain and stops where the directional derivative has fallen to
    half its magnitude (or changed sign by less).  Returns (y, parts, iterations, ok)."""
    parts = _evaluate(y, k, P, geo, T, L, lock)
    if parts is None:
        return y, None, 0, False
    for it in range(1, _MAX_ITERATIONS + 1):
        g, H = parts[0], parts[1]
        if _relative(g, parts[2], parts[3], parts[6], rho) <= _RESIDUAL_TARGET:
            return y, parts, it - 1, True
        try:
            d = np.linalg.solve(H, -g)
        except np.linalg.LinAlgError:
            return y, parts, it, False
        unit = 1.0 / float(np.abs(g).max())          # slopes in units of |g|: no underflow at tiny loads
        slope0 = float((g * unit) @ d)
        if not (np.isfinite(d).all() and slope0 < 0.0):
            return y, parts, it, False
        t = 1.0
        accepted = None
        for _ in range(60):
            trial = _evaluate(y + t * d, k, P, geo, T, L, lock)
            if trial is None:
                t *= 0.5
                continue
            slope = float((trial[0] * unit) @ d)
            if slope <= -0.5 * slope0:
                accepted = trial
                break
            t *= min(0.9, max(0.1, slope0 / (slope0 - slope)))      # secant on the derivative
        if accepted is None:
            return y, parts, it, False
        step = t * d
        y = y + step
        parts = accepted
        if float(np.abs(step).max()) <= 4.0 * _EPS * float(np.abs(y).max()):      # rounding level
            return y, parts, it, True
    return y, parts, _MAX_ITERATIONS, True


def _least_squares(y, k, P, geo, T, L, lock=None):
    """Fallback: scipy.optimize.least_squares on the force and moment residuals."""
    from scipy.optimize import least_squares

    class _Outside(Exception):
        pass

    def fun(x):
        p = _evaluate(x, k, P, geo, T, L, lock)
        if p is None:
            raise _Outside
        return p[0]

    def jac(x):
        p = _evaluate(x, k, P, geo, T, L, lock)
        if p is None:
            raise _Outside
        return p[1]

    try:
        sol = least_squares(fun, y, jac=jac, method="trf", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=200)
    except (_Outside, ValueError, np.linalg.LinAlgError):
        return y, None
    return sol.x, _evaluate(sol.x, k, P, geo, T, L, lock)


def _initial_guess(seg: SegmentParams, k: np.ndarray, lam_free: float, lock=None) -> np.ndarray:
    """The paper's kinematic state of the fibers with k > 0 (inextensible, at their lock
    stretches): close to the equilibrium for stiff fibers, and always inside the convex domain
    (P < P_max)."""
    if lock is not None:
        from .lock_kinematics import locked_section

        sec = locked_section(lam_free, np.where(k > 0.0, 1.0 + lock, math.inf), seg.fiber_angles)
        scale = seg.inner_radius / seg.fiber_radius                 # R b = (R / r) c
        return np.array([float(sec.stretch) - 1.0, scale * float(sec.bend_x), scale * float(sec.bend_y)])
    geo = pattern_geometry(seg.fiber_angles, k > 0.0)
    if geo.mode == Mode.EXTEND:
        return np.array([lam_free - 1.0, 0.0, 0.0])
    if geo.mode == Mode.LOCKED:
        return np.zeros(3)
    kappa, s = _curvature_core(np.float64(lam_free), np.int8(geo.mode), np.float64(geo.half_angle), seg.length,
                               seg.fiber_radius)
    a = float(s) / seg.length
    Rb = seg.inner_radius * a * float(kappa)
    return np.array([a - 1.0, Rb * math.cos(geo.direction), Rb * math.sin(geo.direction)])


def solve_segment(segment: SegmentParams, ogden: OgdenParams | None, stiffness, pressure,
                  lock_stretch=None) -> SegmentEquilibrium:
    """Equilibrium of one segment whose fiber j is a tension-only spring of ``stiffness[j]``
    (N/m, 0 = free) at chamber pressure ``pressure`` (Pa gauge, 0 <= P < P_max of eq 28),
    taut beyond its lock stretch ``lock_stretch[j]`` (its length when it jammed over the rest
    length; None: 1 for every fiber, jammed at rest).

    Raises ModelError with the reason when there is no stable equilibrium (for example a
    generator pushed past the limit point lam* of eq 28) or the solve does not converge.
    """
    seg = _check_segment(segment)
    og = _check_ogden(ogden)
    k = _check_stiffness(seg, stiffness)
    lock = _check_lock(seg, lock_stretch)
    P = _check_real(f"pressure (segment {seg.name!r})", pressure)
    if P < _REST_PRESSURE:
        # Far below any sensor, and where subnormal arithmetic leaves no relative precision
        # (hypothesis found 2.2e-308 Pa): the rest state.
        P = 0.0
    try:
        lam_free = float(stretch_from_pressure(P, og, seg.inner_radius, seg.wall_thickness))
    except ModelError as exc:
        raise ModelError(f"segment {seg.name!r}: {exc}") from None
    geo = _section(seg.fiber_angles, seg.inner_radius, seg.wall_thickness, seg.fiber_radius, og)
    T, L, rho = seg.wall_thickness, seg.length, seg.fiber_radius / seg.inner_radius
    y0 = _initial_guess(seg, k, lam_free, lock)
    y, parts, iterations, ok = bounded_newton(y0, k, P, geo, T, L, rho, lock)
    method = "newton"
    res = _relative(parts[0], parts[2], parts[3], parts[6], rho) if parts is not None else math.inf
    if not (ok and parts is not None and res <= _attainable(y, k, L, parts, rho)):
        y2, parts2 = _least_squares(y, k, P, geo, T, L, lock)
        res2 = _relative(parts2[0], parts2[2], parts2[3], parts2[6], rho) if parts2 is not None else math.inf
        if parts2 is None or not res2 <= _attainable(y2, k, L, parts2, rho):
            lam_lo, lam_hi = geo[4]
            raise ModelError(
                f"segment {seg.name!r}: no equilibrium found at pressure {_fmt(P)} Pa with fiber stiffness "
                f"{np.array2string(k, precision=4)} N/m (relative residual {res:.3g} after Newton, {res2:.3g} "
                f"after least squares); a stable one needs every wall generator in ({lam_lo:.4g}, {lam_hi:.4g}) "
                f"(lam* = {lam_hi:.4g} is eq 28's limit point): lower the pressure")
        y, parts, res, method = y2, parts2, res2, "least_squares"
    return _state(seg, P, lam_free, k, y, parts, res, iterations, method, lock)


def _state(seg, P, lam_free, k, y, parts, res, iterations, method, lock=None) -> SegmentEquilibrium:
    _, _, _, tension, taut, e_fib, _ = parts
    if not taut.any():
        y = np.array([y[0], 0.0, 0.0])      # no taut fiber: the section is symmetric, no bend
    a = 1.0 + float(y[0])
    beta = math.hypot(float(y[1]), float(y[2])) / seg.inner_radius     # |b| = a kappa, 1/m
    bend = beta * seg.length                                            # kappa s = |b| L, rad
    if not taut.any():
        mode = Mode.EXTEND
    elif bend > BEND_TOLERANCE * (bend + abs(float(y[0])) * seg.length / seg.fiber_radius):
        mode = Mode.BEND
    else:
        mode = Mode.LOCKED                  # taut fibers and a bend at rounding level of the strain
    direction = math.atan2(float(y[2]), float(y[1])) if bend > 0.0 else 0.0
    if direction >= math.pi:
        direction -= 2.0 * math.pi
    ro = lambda x: np.array(x, dtype=float)  # noqa: E731 - fresh, writable copies
    return SegmentEquilibrium(
        name=seg.name, mode=mode, stretch=a, strain=float(y[0]), free_stretch=lam_free,
        curvature=beta / a, direction=direction, bend_angle=bend, arc_length=a * seg.length, pressure=P,
        fiber_stiffness=ro(k), fiber_stretch=ro(1.0 + e_fib), fiber_extension=ro(seg.length * e_fib),
        fiber_strain=ro(e_fib),
        fiber_tension=ro(tension), taut=np.array(taut, dtype=bool), residual=float(res),
        iterations=int(iterations), method=method, lock_stretch=None if lock is None else ro(1.0 + lock))


def equilibrium_residuals(segment: SegmentParams, ogden: OgdenParams | None, stiffness, pressure,
                          strain: float, curvature: float, direction: float, lock_stretch=None) -> Residuals:
    """Force and moment balance (N, N m) of a section for a given centreline strain a - 1,
    curvature kappa (1/m) and bend direction phi (rad), with this module's quadrature
    (``lock_stretch`` as in :func:`solve_segment`)."""
    seg = _check_segment(segment)
    og = _check_ogden(ogden)
    k = _check_stiffness(seg, stiffness)
    lock = _check_lock(seg, lock_stretch)
    P = _check_real("pressure", pressure)
    b = (1.0 + strain) * curvature
    y = np.array([strain, seg.inner_radius * b * math.cos(direction), seg.inner_radius * b * math.sin(direction)])
    geo = _section(seg.fiber_angles, seg.inner_radius, seg.wall_thickness, seg.fiber_radius, og)
    parts = _evaluate(y, k, P, geo, seg.wall_thickness, seg.length, lock)
    if parts is None:
        raise ModelError("the given state puts a wall generator outside the convex domain of eq 28")
    g, _, wall, tension, _, _, load = parts
    R, rho = seg.inner_radius, seg.fiber_radius / seg.inner_radius
    return Residuals(force=float(g[0]), moment_x=-R * float(g[1]), moment_y=-R * float(g[2]),
                     force_scale=max(load + float(np.abs(wall).sum()) + float(tension.sum()),
                                     _PRESSURE_FLOOR * math.pi * R * R),   # the load at the pressure floor
                     moment_scale=R * (float(np.abs(wall).sum()) + rho * float(tension.sum())))


# --------------------------------------------------------------------------- fibers from vacuum
def taut_fiber_stiffness(fiber: FiberParams | None, jammed, vacuum_pa, length_m: float | None = None) -> np.ndarray:
    """Per-fiber spring stiffness (N/m): the pre-slip jammed stiffness of Note S2 (eq 10 for
    N = 2, eq 12 otherwise, + k_m) at each jammed fiber's vacuum magnitude ``vacuum_pa``
    (Pa, one value for all or one per fiber, 0 <= dp < E); an unjammed fiber gets 0 (the
    paper's kinematics: it does not restrain the wall) or, with ``fiber.unjammed == "eq9"``,
    eq 9's unjammed stiffness N k_s + k_m.

    ``length_m`` is the fiber's own length (m; default: Table S2's sample length
    ``fiber.L``).  Note S2's stiffness is that of its 120 mm sample; a fiber of the same
    make and length l is l / L of those samples in series, so its stiffness is
    ``k(L) L / l`` and its rigidity k l (N per unit stretch) does not depend on l.
    """
    mask = np.asarray(jammed)
    if mask.dtype != np.bool_:
        mask = _pattern_array("jammed", mask, mask.shape[-1] if mask.ndim else 1)
    if mask.ndim != 1:
        raise ModelError(f"jammed must be one pattern (q,), got shape {mask.shape}")
    dp = _as_float_array("vacuum_pa", vacuum_pa)
    if dp.ndim == 0:
        dp = np.full(mask.shape, float(dp))
    if dp.shape != mask.shape:
        raise ModelError(f"vacuum_pa must be one value or one per fiber ({mask.size}), got shape {dp.shape}")
    k = np.zeros(mask.shape)
    if mask.any():
        k[mask] = np.atleast_1d(jammed_stiffness(fiber, dp[mask]))
    fp = fiber if fiber is not None else FiberParams()
    if fp.unjammed == "eq9" and not mask.all():
        from .fiber import fiber_stiffness

        k[~mask] = fiber_stiffness(fp, vacuum_pa=0.0).unjammed      # eq 9, N k_s + k_m: no vacuum dependence
    if length_m is not None:
        ref = (fiber if fiber is not None else FiberParams()).L
        k *= ref / _check_positive("fiber length_m", length_m, "m")
    return k


def segment_equilibrium(segment: SegmentParams, ogden: OgdenParams | None, fiber: FiberParams | None, jammed,
                        vacuum_pa, pressure, free_stiffness: float = 0.0, lock_stretch=None) -> SegmentEquilibrium:
    """Equilibrium of one segment for a jamming pattern, its vacuum (Pa magnitude, scalar or
    per fiber) and a chamber pressure (Pa gauge). ``free_stiffness`` (N/m): the spring of each
    free fiber (0, the paper's kinematics; eq 9's unjammed stiffness is the physical one).
    ``lock_stretch`` (q,): each jammed fiber's lock stretch (None: 1, jammed at rest); a free
    fiber's spring always starts at the rest length."""
    seg = _check_segment(segment)
    mask = _pattern_array(f"jammed (segment {seg.name!r})", jammed, seg.n_fibers)
    # The fibers run along the segment: their stiffness is that of a fiber of the segment's length.
    k = taut_fiber_stiffness(fiber, mask, vacuum_pa, seg.length)
    free = _check_real("free_stiffness", free_stiffness)
    if free < 0.0:
        raise ModelError(f"free_stiffness must be >= 0 N/m, got {_fmt(free)} N/m")
    if free > 0.0:
        k = np.where(mask, k, free)
    if lock_stretch is not None:
        lk = _as_float_array(f"lock_stretch (segment {seg.name!r})", lock_stretch)
        if lk.shape != (seg.n_fibers,):
            raise ModelError(f"lock_stretch of segment {seg.name!r} must have one entry per fiber: shape "
                             f"({seg.n_fibers},), got {lk.shape}")
        lock_stretch = np.where(mask, lk, 1.0)
        if not (lock_stretch != 1.0).any():
            lock_stretch = None                 # every jammed fiber at rest: the solve without locks, exactly
    return solve_segment(seg, ogden, k, pressure, lock_stretch)


def equilibrium_chain(segments: Sequence[SegmentParams], patterns, pressures, vacuums, ogden: OgdenParams | None = None,
                      fiber: FiberParams | None = None, base=None, samples_per_segment: int = 16,
                      free_stiffness: float = 0.0, lock_stretch=None):
    """Pose of a chain of equilibrium segments (one chain, no batch dims).

    patterns: one bool (q_i,) array per segment; pressures (n_seg,) Pa gauge; vacuums: one
    per segment, each a scalar or a (q_i,) array of vacuum magnitudes (Pa); free_stiffness
    (N/m): the spring of every free fiber (:func:`segment_equilibrium`); lock_stretch: None or one
    entry per segment, each None or its (q_i,) lock stretches (:func:`segment_equilibrium`).  Returns
    (ChainPose, [SegmentEquilibrium]); the ChainPose's ``stretch`` is the centreline stretch
    s / L (not eq 28's free stretch) and ``half_angle`` is 0.
    """
    segs = [segments] if isinstance(segments, SegmentParams) else list(segments)
    n = len(segs)
    if n == 0:
        raise ModelError("segments must contain at least one SegmentParams")
    pats = list(patterns)
    P = _as_float_array("pressures", pressures)
    vac = list(vacuums) if not np.isscalar(vacuums) else [vacuums] * n
    if len(pats) != n or P.shape != (n,) or len(vac) != n:
        raise ModelError(f"patterns, pressures and vacuums need one entry per segment ({n}), got {len(pats)}, "
                         f"{P.shape} and {len(vac)}")
    S = _check_int("samples_per_segment", samples_per_segment, 0)
    B = _check_base(base)
    locks = [None] * n if lock_stretch is None else list(lock_stretch)
    if len(locks) != n:
        raise ModelError(f"lock_stretch needs one entry per segment ({n}), got {len(locks)}")
    states = [segment_equilibrium(sg, ogden, fiber, pats[i], vac[i], P[i], free_stiffness, locks[i])
              for i, sg in enumerate(segs)]
    Tc = np.eye(4) if B is None else np.array(B, dtype=float)
    tips = np.empty((n, 4, 4))
    centre = np.empty((n * S + 1, 3))
    centre[0] = Tc[:3, 3]
    u = np.arange(1, S + 1) / S if S else np.zeros(0)
    for i, st in enumerate(states):
        if S:
            local = arc_transform(st.curvature, st.direction, st.arc_length * u)
            centre[1 + i * S:1 + (i + 1) * S] = (Tc[:3, :3] @ local[:, :3, 3].T).T + Tc[:3, 3]
        Tc = Tc @ arc_transform(st.curvature, st.direction, st.arc_length)
        tips[i] = Tc
    col = lambda f: np.array([getattr(st, f) for st in states], dtype=float)  # noqa: E731
    pose = ChainPose(tips=tips, centreline=centre, stretch=col("stretch"), curvature=col("curvature"),
                     direction=col("direction"), bend_angle=col("bend_angle"), arc_length=col("arc_length"),
                     mode=np.array([int(st.mode) for st in states], dtype=np.int8), half_angle=np.zeros(n))
    return pose, states


# --------------------------------------------------------------------------- fiber strain limit
def _jammed_mask(state: SegmentEquilibrium, jammed) -> np.ndarray:
    if jammed is None:
        return np.asarray(state.fiber_stiffness) > 0.0       # free unjammed fibers: the stiff ones are jammed
    mask = np.asarray(jammed, dtype=bool)
    if mask.shape != state.fiber_strain.shape:
        raise ModelError(f"jammed must have one entry per fiber {state.fiber_strain.shape}, got {mask.shape}")
    return mask


def jammed_fiber_strain(state: SegmentEquilibrium, jammed=None) -> float:
    """Largest strain (lam_j - 1) of a jammed fiber of a solved segment (``jammed``: the pattern;
    default: the fibers with k_j > 0); 0 if none is stretched."""
    mask = _jammed_mask(state, jammed)
    e = np.asarray(state.fiber_strain)
    return float(max(0.0, e[mask].max())) if mask.any() else 0.0


def strain_reason(state: SegmentEquilibrium, limit: float, names=None, jammed=None) -> str | None:
    """Why a segment's jammed fibers (``jammed``: the pattern; default: k_j > 0) are past
    ``limit`` (a strain, 0 < limit < 1), or None."""
    lim = _check_real("strain limit", limit)
    if not 0.0 < lim < 1.0:
        raise ModelError(f"strain limit must be in (0, 1), got {_fmt(lim)}")
    e = np.asarray(state.fiber_strain)
    bad = np.flatnonzero(_jammed_mask(state, jammed) & (e > lim))
    if bad.size == 0:
        return None
    j = int(bad[np.argmax(e[bad])])
    name = names[j] if names is not None else f"fiber {j}"
    return (f"{name} of segment {state.name!r} would stretch {100.0 * e[j]:.4g} % "
            f"({1e3 * state.fiber_extension[j]:.4g} mm) at {_fmt(state.pressure)} Pa, "
            f"{100.0 * (e[j] - lim):.3g} points above the strain limit "
            f"{100.0 * lim:.4g} % (Note S1); {bad.size} fiber(s) over it")


def strain_limited_pressure(segment: SegmentParams, ogden: OgdenParams | None, fiber: FiberParams | None, jammed,
                            vacuum_pa, limit: float, pressure_hi: float) -> float:
    """Highest chamber pressure (Pa) in [0, pressure_hi] at which no jammed fiber of the pattern
    (every jammed fiber at ``vacuum_pa``, Pa magnitude, scalar or per fiber) is stretched past
    ``limit``: ``pressure_hi`` itself when it is within the limit, else brentq on the largest
    jammed-fiber strain (which grows with the pressure) minus the limit, from below."""
    from scipy.optimize import brentq

    seg = _check_segment(segment)
    lim = _check_real("strain limit", limit)
    if not 0.0 < lim < 1.0:
        raise ModelError(f"strain limit must be in (0, 1), got {_fmt(lim)}")
    hi = _check_real("pressure_hi", pressure_hi)
    if not hi >= 0.0:
        raise ModelError(f"pressure_hi must be >= 0 Pa, got {_fmt(hi)} Pa")

    mask = _pattern_array(f"jammed (segment {seg.name!r})", jammed, seg.n_fibers)

    def excess(p):
        return jammed_fiber_strain(segment_equilibrium(seg, ogden, fiber, mask, vacuum_pa, p), mask) - lim

    if excess(hi) <= 0.0:
        return hi
    p = float(brentq(excess, 0.0, hi, xtol=1e-6, rtol=1e-12, maxiter=200))
    # brentq may stop a hair past the root: step down until the strain is within the limit
    while p > 0.0 and excess(p) > 0.0:
        p = max(0.0, p - 1e-6 - 1e-12 * p)
    return p
