"""Pressure-stretch law of the radially constrained cylindrical actuator (Note S3, eq 28).

    P(lam) = (2 T / R) * sum_p mu_p (lam^(a_p - 1) - lam^(-a_p/2 - 1))

P(lam) = (2T/R) g(lam) where g depends on the Ogden law only, so the limit point lam*
(the first zero of g') is a material property and P_max = (2T/R) g(lam*) scales with the
geometry.  Beyond P_max there is no equilibrium (balloon instability); the inversion
P -> lam uses the stable branch [1, lam*] only.

Everything is vectorized over stretch / pressure.  For many pressures at once
(``stretch_from_pressure`` on arrays) a cached interpolation table gives a starting point
accurate to ~1e-6, then a bracketed (safeguarded) Newton iteration converges to the
rounding level; small inputs go through a scalar loop to keep the per-call overhead low.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy.optimize import brentq

from .errors import ModelError
from .params import OgdenParams, _as_float_array, _check_positive, _fmt

__all__ = ["pressure_from_stretch", "pressure_derivative", "limit_point", "stretch_from_pressure"]

#: Largest stretch searched for a limit point (materials without one are capped here).
STRETCH_CAP = 1.0e3
_TABLE_NODES = 4097
_SCALAR_MAX = 8          # inputs up to this size use the scalar path


# --------------------------------------------------------------------------- helpers
_DEFAULT_OGDEN = OgdenParams()


def _check_ogden(ogden) -> OgdenParams:
    if ogden is None:
        return _DEFAULT_OGDEN
    if not isinstance(ogden, OgdenParams):
        raise ModelError(f"ogden must be an OgdenParams, got {type(ogden).__name__}")
    return ogden


def _geometry_factor(inner_radius, wall_thickness) -> float:
    R = _check_positive("inner_radius", inner_radius, "m")
    T = _check_positive("wall_thickness", wall_thickness, "m")
    return 2.0 * T / R


def _g(lam, mu, alphas, c=0.5):
    """g(lam) = sum mu_p (lam^(a_p-1) - lam^(-c a_p-1)); lam array or float.  c = 1/2: the uniaxial
    wall of eq 28 (lateral stretches lam^-1/2); c = 1: the constrained wall (hoop held, lam_3 = 1/lam)."""
    out = 0.0
    for m, a in zip(mu, alphas):
        out = out + m * (lam ** (a - 1.0) - lam ** (-c * a - 1.0))
    return out


def _dg(lam, mu, alphas, c=0.5):
    out = 0.0
    for m, a in zip(mu, alphas):
        out = out + m * ((a - 1.0) * lam ** (a - 2.0) + (c * a + 1.0) * lam ** (-c * a - 2.0))
    return out


@functools.lru_cache(maxsize=64)
def _branch(ogden: OgdenParams):
    """Stable branch of g for one material: (lam_hi, g_hi, has_limit, table_w, table_lam)."""
    mu = tuple(float(m) for m in ogden.mu)
    alphas = tuple(float(a) for a in ogden.alphas)
    c = ogden.lateral_exponent
    grid = np.geomspace(1.0, STRETCH_CAP, 4001)
    d = _dg(grid, mu, alphas, c)
    neg = np.nonzero(d <= 0.0)[0]
    if neg.size:
        i = int(neg[0])
        if i == 0:  # pragma: no cover - excluded by OgdenParams validation (g'(1) = 3 mu0 > 0)
            raise ModelError("OgdenParams: dP/dlam <= 0 at lam = 1; no stable inflation branch")
        lam_hi = brentq(lambda x: _dg(x, mu, alphas, c), grid[i - 1], grid[i], xtol=1e-15, rtol=8.9e-16,
                        maxiter=200)
        has_limit = True
    else:
        lam_hi = STRETCH_CAP
        has_limit = False
    g_hi = float(_g(lam_hi, mu, alphas, c))
    if not g_hi > 0.0:  # pragma: no cover - g(1) = 0 and g' > 0 below lam_hi
        raise ModelError("OgdenParams: no positive pressure on the stable branch")
    # Table lam(w) at w_j = j/(M-1), w = sqrt(1 - g/g_hi) (lam ~ linear in w near lam*,
    # where lam(P) has infinite slope), solved by vectorized bisection once per material.
    w_nodes = np.linspace(0.0, 1.0, _TABLE_NODES)
    g_nodes = g_hi * (1.0 - w_nodes * w_nodes)
    lo = np.ones(_TABLE_NODES)
    hi = np.full(_TABLE_NODES, float(lam_hi))
    for _ in range(64):
        mid = 0.5 * (lo + hi)
        up = _g(mid, mu, alphas, c) < g_nodes
        lo = np.where(up, mid, lo)
        hi = np.where(up, hi, mid)
    lam_nodes = 0.5 * (lo + hi)
    lam_nodes[0] = lam_hi
    lam_nodes[-1] = 1.0
    # dlam/dw = -2 g_hi w / g'(lam); at w = 0 (lam*) the limit -sqrt(2 g_hi / |g''(lam*)|)
    dg_nodes = _dg(lam_nodes, mu, alphas, c)
    slope = np.empty_like(lam_nodes)
    slope[1:] = -2.0 * g_hi * w_nodes[1:] / dg_nodes[1:]
    d2 = sum(m * ((a - 1.0) * (a - 2.0) * lam_hi ** (a - 3.0) - (c * a + 1.0) * (c * a + 2.0)
                  * lam_hi ** (-c * a - 3.0)) for m, a in zip(mu, alphas))
    slope[0] = -math.sqrt(2.0 * g_hi / abs(d2)) if has_limit and d2 < 0 else slope[1]
    slope *= w_nodes[1] - w_nodes[0]          # per table step (Hermite form)
    terms = tuple((m, a - 1.0, -c * a - 1.0) for m, a in zip(mu, alphas))
    return (float(lam_hi), g_hi, has_limit, w_nodes, lam_nodes, mu, alphas,
            w_nodes.tolist(), lam_nodes.tolist(), terms, slope, slope.tolist(), c)


def _hermite(t, y0, y1, m0, m1):
    """Cubic Hermite on a unit interval, t in [0, 1]."""
    t2 = t * t
    t3 = t2 * t
    return (2 * t3 - 3 * t2 + 1) * y0 + (t3 - 2 * t2 + t) * m0 + (-2 * t3 + 3 * t2) * y1 + (t3 - t2) * m1


def _wrap(value_array, scalar_input):
    return value_array[()] if scalar_input else value_array


# --------------------------------------------------------------------------- public API
def _check_stretch(stretch) -> np.ndarray:
    """Finite stretch array, every entry > 0."""
    lam = _as_float_array("stretch", stretch)
    if lam.size and not (lam > 0.0).all():
        bad = lam[~(lam > 0.0)].ravel()[0]
        raise ModelError(f"stretch must be > 0 (axial stretch ratio, 1 = rest), got {_fmt(bad)}")
    return lam


def pressure_from_stretch(stretch, ogden: OgdenParams | None = None, inner_radius: float = 11.3e-3,
                          wall_thickness: float = 1.2e-3):
    """Eq 28: gauge pressure (Pa) that holds axial stretch ``stretch`` (> 0), vectorized.

    Defined for every stretch > 0 (it falls past lam* and goes negative at large
    stretch; lam < 1 gives negative pressure): the caller decides which branch it needs.
    """
    ogden = _check_ogden(ogden)
    k = _geometry_factor(inner_radius, wall_thickness)
    lam = _check_stretch(stretch)
    br = _branch(ogden)
    out = np.asarray(k * _g(lam, br[5], br[6], br[12]), dtype=float)   # g(1) = 0 exactly
    return _wrap(out, lam.ndim == 0)


def pressure_derivative(stretch, ogden: OgdenParams | None = None, inner_radius: float = 11.3e-3,
                        wall_thickness: float = 1.2e-3):
    """dP/dlam of eq 28 (Pa per unit stretch), vectorized; zero at the limit point."""
    ogden = _check_ogden(ogden)
    k = _geometry_factor(inner_radius, wall_thickness)
    lam = _check_stretch(stretch)
    br = _branch(ogden)
    return _wrap(np.asarray(k * _dg(lam, br[5], br[6], br[12]), dtype=float), lam.ndim == 0)


def limit_point(ogden: OgdenParams | None = None, inner_radius: float = 11.3e-3,
                wall_thickness: float = 1.2e-3) -> tuple[float, float]:
    """(lam*, P_max): the first maximum of eq 28 (dP/dlam = 0, found with brentq).

    Raises ModelError if the material has no limit point below stretch 1e3.
    """
    ogden = _check_ogden(ogden)
    k = _geometry_factor(inner_radius, wall_thickness)
    lam_hi, g_hi, has_limit = _branch(ogden)[:3]
    if not has_limit:
        raise ModelError(f"this Ogden law has no limit point for stretch in [1, {STRETCH_CAP:g}] "
                         f"(P keeps rising); stretch_from_pressure caps the stretch at {STRETCH_CAP:g}")
    return lam_hi, k * g_hi


def _pressure_error(p, p_hi, lam_hi, has_limit, inner_radius, wall_thickness):
    d = p - p_hi
    where = ("the limit point P_max" if has_limit else f"the model's stretch cap lam = {STRETCH_CAP:g}, P")
    return ModelError(
        f"pressure = {_fmt(p)} Pa is at or above {where} = {_fmt(p_hi)} Pa (lam* = {lam_hi:.6g}) "
        f"for inner_radius = {_fmt(inner_radius)} m, wall_thickness = {_fmt(wall_thickness)} m: "
        f"{_fmt(d)} Pa ({100.0 * d / p_hi:.4g} %) beyond it; valid range 0 <= pressure < {_fmt(p_hi)} Pa "
        f"(no equilibrium past P_max: balloon instability; keep a margin)")


def _invert_scalar(gt, br):
    """Safeguarded Newton for one value of g (pure Python: fast for a handful of values).

    Stops when the residual is at rounding level, or when a Newton step is so small
    that the quadratic-convergence estimate |g''| d^2 / (2 g') of the next error is
    below 1e-17 lam (then the step is taken and no further evaluation is needed).
    """
    if gt == 0.0:
        return 1.0
    lam_hi, g_hi, lam_list, terms, sl = br[0], br[1], br[8], br[9], br[11]
    M1 = len(lam_list) - 1
    pos = math.sqrt(max(0.0, 1.0 - gt / g_hi)) * M1
    j = min(int(pos), M1 - 1)
    x = min(max(_hermite(pos - j, lam_list[j], lam_list[j + 1], sl[j], sl[j + 1]), 1.0), lam_hi)
    lo, hi = 1.0, lam_hi
    for _ in range(60):
        f = -gt
        fp = 0.0
        fpp = 0.0
        scale = 0.0
        for m, e1, e2 in terms:
            p1 = x ** e1
            p2 = x ** e2
            f += m * (p1 - p2)
            fp += m * (e1 * p1 - e2 * p2)
            fpp += m * (e1 * (e1 - 1.0) * p1 - e2 * (e2 - 1.0) * p2)
            scale += abs(m) * (p1 + p2)
        if abs(f) <= 2e-15 * scale:
            return x
        if f < 0.0:
            lo = x
        else:
            hi = x
        if fp > 0.0:
            d = f * x / fp
            xn = x - d
            if lo <= xn <= hi:
                if 5.0 * abs(fpp) * d * d <= 1e-17 * x * fp * x:
                    return xn
            else:
                xn = 0.5 * (lo + hi)
        else:
            xn = 0.5 * (lo + hi)
        if abs(xn - x) <= 2e-16 * x:
            return xn
        x = xn
    return x  # pragma: no cover - Newton/bisection converges long before


def stretch_from_pressure(pressure, ogden: OgdenParams | None = None, inner_radius: float = 11.3e-3,
                          wall_thickness: float = 1.2e-3):
    """Inverse of eq 28 on the stable branch [1, lam*], vectorized.

    ``pressure`` is gauge, Pa, 0 <= P < P_max; P = 0 gives lam = 1 exactly.  Refuses
    P < 0 and P >= P_max (the message states P_max and the distance to it).  The result
    satisfies |P(lam) - P| <= a few ulp of P_max (backward error); forward error in lam is
    ~1e-15 relative away from the limit point and grows like 1/dP/dlam close to it.
    """
    ogden = _check_ogden(ogden)
    k = _geometry_factor(inner_radius, wall_thickness)
    br = _branch(ogden)
    lam_hi, g_hi, has_limit = br[:3]
    p_hi = k * g_hi
    if isinstance(pressure, (float, int, np.floating, np.integer)) and not isinstance(pressure, (bool, np.bool_)):
        pv = float(pressure)
        if not math.isfinite(pv):
            raise ModelError(f"pressure must be finite, got {pv!r}")
        _check_pressure_range(pv, pv, p_hi, lam_hi, has_limit, inner_radius, wall_thickness)
        return np.float64(_invert_scalar(pv / k, br))
    p = _as_float_array("pressure", pressure)
    if p.size:
        _check_pressure_range(float(p.min()), float(p.max()), p_hi, lam_hi, has_limit, inner_radius,
                              wall_thickness)
    gt = p / k
    if p.size <= _SCALAR_MAX:
        flat = [_invert_scalar(v, br) for v in gt.ravel().tolist()]
        out = np.array(flat, dtype=float).reshape(p.shape)
        return _wrap(out, p.ndim == 0)
    return _invert_vector(gt, br)


def _stretch_scalar(pressure: float, ogden: OgdenParams, inner_radius: float, wall_thickness: float) -> float:
    """stretch_from_pressure for one float and already validated geometry (no re-checks)."""
    br = _branch(ogden)
    k = 2.0 * wall_thickness / inner_radius
    p_hi = k * br[1]
    if not (0.0 <= pressure < p_hi):
        if not math.isfinite(pressure):
            raise ModelError(f"pressure must be finite, got {pressure!r}")
        _check_pressure_range(pressure, pressure, p_hi, br[0], br[2], inner_radius, wall_thickness)
    return _invert_scalar(pressure / k, br)


def _check_pressure_range(pmin, pmax, p_hi, lam_hi, has_limit, inner_radius, wall_thickness):
    if pmin < 0.0:
        raise ModelError(f"pressure must be >= 0 Pa gauge (eq 28 describes inflation), got {_fmt(pmin)} Pa; "
                         f"valid range 0 <= pressure < {_fmt(p_hi)} Pa")
    if pmax >= p_hi:
        raise _pressure_error(pmax, p_hi, lam_hi, has_limit, inner_radius, wall_thickness)


_CHUNK = 8192


def _invert_vector(gt, br):
    """_invert_block over cache-sized chunks of the flattened input."""
    if gt.size <= 2 * _CHUNK:
        return _invert_block(gt, br)
    flat = gt.ravel()
    out = np.empty(flat.shape)
    for a in range(0, flat.size, _CHUNK):
        out[a:a + _CHUNK] = _invert_block(flat[a:a + _CHUNK], br)
    return out.reshape(gt.shape)


def _invert_block(gt, br):
    """Vectorized inversion: uniform-table start, Newton passes clipped to the branch, the
    same stopping rules as _invert_scalar; anything not converged after a few passes goes
    to the bracketed scalar path."""
    lam_hi, g_hi, lam_nodes, terms, sl = br[0], br[1], br[4], br[9], br[10]
    shape = gt.shape
    gt = gt.ravel()
    M1 = lam_nodes.size - 1
    pos = np.sqrt(np.maximum(0.0, 1.0 - gt / g_hi)) * M1
    j = np.minimum(pos.astype(np.intp), M1 - 1)
    x = np.clip(_hermite(pos - j, lam_nodes[j], lam_nodes[j + 1], sl[j], sl[j + 1]), 1.0, lam_hi)
    idx = None                      # indices still iterating (None: all)
    xa, ga = x, gt
    for _ in range(6):
        lnx = np.log(xa)
        f = -ga
        fp = 0.0
        fpp = 0.0
        scale = 0.0
        for m, e1, e2 in terms:
            p1 = np.exp(e1 * lnx)
            p2 = np.exp(e2 * lnx)
            f = f + m * (p1 - p2)
            fp = fp + m * (e1 * p1 - e2 * p2)
            fpp = fpp + m * (e1 * (e1 - 1.0) * p1 - e2 * (e2 - 1.0) * p2)
            scale = scale + abs(m) * (p1 + p2)
        ok = np.abs(f) <= 2e-15 * scale
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            d = f * xa / fp
            xn = xa - d
            quad = (fp > 0.0) & (5.0 * np.abs(fpp) * d * d <= 1e-17 * xa * fp * xa) \
                & (xn >= 1.0) & (xn <= lam_hi)
        xn = np.clip(np.where(fp > 0.0, xn, xa), 1.0, lam_hi)
        xn = np.where(ok, xa, xn)
        done = ok | quad
        if idx is None:
            x = xn
        else:
            x[idx] = xn
        if done.all():
            break
        keep = ~done
        idx = np.nonzero(keep)[0] if idx is None else idx[keep]
        xa, ga = xn[keep], ga[keep]
    else:
        for i in idx:
            x[i] = _invert_scalar(float(gt[i]), br)
    x[gt == 0.0] = 1.0
    return x.reshape(shape)
