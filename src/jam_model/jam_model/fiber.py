"""Minimal model of a tensile jamming fiber (Note S2), SI units (N/m, N, Pa, m).

Stiffness terms (eqs 3-8), with dp >= 0 the vacuum magnitude:

    k_s  = E A_c / (L (1 - gamma))          k_m  = E A_m / L
    G    = E / (2 (1 + nu))                 t    = t0 (1 - dp/E)
    k_pp = alpha G A_pp / (2 t)             k_ps = alpha G e A_ps / t
    k_pm = alpha G A_pm / t                 s    = k_s + k_ps

Unjammed (eq 9): N k_s + k_m.

Jammed, pre-slip (what ``FiberStiffness.jammed`` holds):
  * N = 2: eq 10, the exact stiffness of the two-fibril spring network of Fig S1C (a
    Wheatstone bridge: k_pm and s in each fibril's path, k_pp across), with the common
    factor (k_pm + s) of numerator and denominator cancelled:
        ((2 s + k_pp) k_pm + s k_pp) / (k_pm + s + 2 k_pp) + k_m
  * any other N: eq 12, z = N - 1 polyester-polyester interfaces in parallel, k_s and
    k_ps neglected:  k_pm^2 z k_pp / (2 k_pm z k_pp + k_pm^2) + k_m
    (evaluated as k_pm z k_pp / (2 z k_pp + k_pm) + k_m).
  * N = 1: there is no polyester-polyester interface, nothing in the minimal model jams,
    and eq 12 (which drops k_s) would give k_m alone, below the unjammed value: the library
    returns the unjammed stiffness k_s + k_m (and post_slip = jammed, no slip).
  ``jammed_eq12`` holds eq 12 for every N (k_m alone at N = 1) for comparison.

Slip (eq 17): F_max = mu dp A_pp per polyester-polyester interface.  Post-slip: eq 10 with
k_pp = 0, i.e. 2 k_pm s / (k_pm + s) + k_m (the printed eq 18, k_pm in series with 2 s,
differs; see docs/model.md).  The post-slip value is used for every N.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from .errors import ModelError
from .params import FiberParams, _as_float_array, _check_int, _check_range, _check_real, _fmt

__all__ = ["FiberStiffness", "fiber_stiffness", "jammed_stiffness", "fiber_force", "vacuum_for_stiffness",
           "VACUUM_MARGIN"]

#: vacuum_for_stiffness searches dp in [0, E (1 - VACUUM_MARGIN)].
VACUUM_MARGIN = 1e-6


@dataclass(frozen=True)
class FiberStiffness:
    unjammed: float      # N/m, eq 9
    jammed: float        # N/m, pre-slip: eq 10 (N = 2) / eq 12 (N >= 3), + k_m; N = 1: k_s + k_m
    slip_force: float    # N, eq 17, per polyester-polyester interface
    post_slip: float     # N/m, eq 10 with k_pp = 0
    k_s: float           # N/m, one fibril's silicone spring, eq 3
    k_m: float           # N/m, membrane, eq 4
    k_pp: float          # N/m, eq 5
    k_ps: float          # N/m, eq 7
    k_pm: float          # N/m, eq 8
    jammed_eq12: float = 0.0      # N/m, eq 12 (+ k_m) for this N, whatever N is
    k_interface: float = 0.0      # N/m, force on one pp interface per unit fiber extension (pre-slip)
    thickness: float = 0.0        # m, t(dp), eq 6
    n_fibrils: int = 0
    gamma: float = 0.0
    vacuum_pa: float = 0.0


# --------------------------------------------------------------------------- validation
def _params(params) -> FiberParams:
    if params is None:
        return FiberParams()
    if not isinstance(params, FiberParams):
        raise ModelError(f"params must be a FiberParams, got {type(params).__name__}")
    return params


def _n_gamma(params: FiberParams, n_fibrils, gamma):
    N = params.n_fibrils if n_fibrils is None else _check_int("n_fibrils", n_fibrils, 1)
    g = params.gamma if gamma is None else _check_range("gamma", gamma, 0.0, 1.0, hi_closed=False)
    return N, g


def _vacuum_error(dp: float, E: float) -> ModelError:
    return ModelError(
        f"vacuum_pa = {_fmt(dp)} Pa is at or beyond the silicone modulus E = {_fmt(E)} Pa "
        f"({100.0 * dp / E:.6g} % of E, {_fmt(dp - E)} Pa past it): eq 6 gives an interface thickness "
        f"t = t0 (1 - dp/E) <= 0 there; valid range 0 <= vacuum_pa < {_fmt(E)} Pa")


def _check_vacuum_scalar(vacuum_pa, E: float) -> float:
    dp = _check_real("vacuum_pa", vacuum_pa)
    if dp < 0.0:
        raise ModelError(f"vacuum_pa is the vacuum magnitude and must be >= 0 (a gauge pressure of -40 kPa is "
                         f"vacuum_pa = 40e3), got {_fmt(dp)} Pa; valid range 0 <= vacuum_pa < {_fmt(E)} Pa")
    if dp >= E:
        raise _vacuum_error(dp, E)
    return dp


def _check_vacuum_array(vacuum_pa, E: float) -> np.ndarray:
    dp = _as_float_array("vacuum_pa", vacuum_pa)
    if dp.size:
        lo, hi = float(dp.min()), float(dp.max())
        if lo < 0.0:
            _check_vacuum_scalar(lo, E)
        if hi >= E:
            raise _vacuum_error(hi, E)
    return dp


# --------------------------------------------------------------------------- formulas
def _terms(p: FiberParams, gamma: float, dp):
    """k_s, k_m, k_pp, k_ps, k_pm, t for vacuum dp (float or array)."""
    k_s = p.E * p.A_c / (p.L * (1.0 - gamma))
    k_m = p.E * p.A_m / p.L
    t = p.t0 * ((p.E - dp) / p.E)   # m, eq 6; E - dp is exact near E (Sterbenz), 1 - dp/E is not
    aG = p.alpha * p.G
    k_pp = aG * p.A_pp / (2.0 * t)
    k_ps = aG * p.e * p.A_ps / t
    k_pm = aG * p.A_pm / t
    return k_s, k_m, k_pp, k_ps, k_pm, t


def _eq10(k_pm, s, k_pp):
    """Eq 10 without k_m, common factor (k_pm + s) cancelled."""
    return ((2 * s + k_pp) * k_pm + s * k_pp) / (k_pm + s + 2 * k_pp)   # int 2: exact with Fractions


def _eq10_printed(k_pm, s, k_pp):
    """Eq 10 without k_m exactly as printed (for tests)."""
    num = 2 * k_pm * s ** 2 + 2 * k_pm * s * k_pp + 2 * k_pm ** 2 * s + k_pm ** 2 * k_pp + s ** 2 * k_pp
    den = 2 * k_pm * s + 2 * k_pm * k_pp + k_pm ** 2 + s ** 2 + 2 * s * k_pp
    return num / den


def _eq12(k_pm, k_pp, z):
    """Eq 12 without k_m: k_pm^2 z k_pp / (2 k_pm z k_pp + k_pm^2), k_pm cancelled."""
    return k_pm * z * k_pp / (2.0 * z * k_pp + k_pm)


def _post_slip(k_pm, s):
    """Eq 10 with k_pp = 0, without k_m."""
    return 2.0 * k_pm * s / (k_pm + s)


def _jammed(N: int, k_pm, s, k_pp, k_s):
    """Jammed stiffness without k_m (see the module docstring for the choice per N)."""
    if N == 1:
        return k_s + 0.0 * k_pp
    return _eq10(k_pm, s, k_pp) if N == 2 else _eq12(k_pm, k_pp, N - 1)


def _interface(N: int, k_pm, s, k_pp):
    """Force on one polyester-polyester interface per unit extension, before slip."""
    if N == 1:
        return 0.0 * k_pp
    if N == 2:
        # bridge: the k_pp spring is stretched by (k_pm - s) x / (k_pm + s + 2 k_pp)
        return k_pp * np.abs(k_pm - s) / (k_pm + s + 2.0 * k_pp)
    z = N - 1
    return k_pm * k_pp / (2.0 * z * k_pp + k_pm)     # chain force shared by z parallel interfaces


# --------------------------------------------------------------------------- public API
def fiber_stiffness(params: FiberParams | None = None, n_fibrils=None, gamma=None, vacuum_pa=0.0) -> FiberStiffness:
    """All stiffness terms of one fiber at vacuum magnitude ``vacuum_pa`` (Pa, 0 <= dp < E).

    ``n_fibrils`` and ``gamma`` override ``params.n_fibrils`` / ``params.gamma``.
    The jammed values are those of the jammed state at this vacuum (at dp = 0 they describe
    a fiber in contact with no extra pressure); ``unjammed`` does not depend on dp.
    """
    p = _params(params)
    N, g = _n_gamma(p, n_fibrils, gamma)
    dp = _check_vacuum_scalar(vacuum_pa, p.E)
    k_s, k_m, k_pp, k_ps, k_pm, t = _terms(p, g, dp)
    s = k_s + k_ps
    return FiberStiffness(
        unjammed=N * k_s + k_m,
        jammed=float(_jammed(N, k_pm, s, k_pp, k_s)) + k_m,
        slip_force=p.mu * dp * p.A_pp,
        post_slip=(k_s if N == 1 else float(_post_slip(k_pm, s))) + k_m,
        k_s=k_s, k_m=k_m, k_pp=k_pp, k_ps=k_ps, k_pm=k_pm,
        jammed_eq12=float(_eq12(k_pm, k_pp, N - 1)) + k_m,
        k_interface=float(_interface(N, k_pm, s, k_pp)),
        thickness=t, n_fibrils=N, gamma=g, vacuum_pa=dp)


def jammed_stiffness(params: FiberParams | None = None, vacuum_pa=0.0, n_fibrils=None, gamma=None):
    """Vectorized ``fiber_stiffness(...).jammed`` over an array of vacuum magnitudes (N/m)."""
    p = _params(params)
    N, g = _n_gamma(p, n_fibrils, gamma)
    dp = _check_vacuum_array(vacuum_pa, p.E)
    k_s, k_m, k_pp, k_ps, k_pm, _ = _terms(p, g, dp)
    out = np.asarray(_jammed(N, k_pm, k_s + k_ps, k_pp, k_s) + k_m, dtype=float)
    return out[()] if out.ndim == 0 else out


def fiber_force(params: FiberParams | None = None, n_fibrils=None, gamma=None, vacuum_pa=0.0, extension_m=None):
    """Tensile force (N) at extension(s) ``extension_m`` >= 0 (m), vectorized (Fig 2A model).

    dp > 0 (jammed): linear with the jammed stiffness until the force on a
    polyester-polyester interface reaches the slip force mu dp A_pp (Bingham-plastic
    interface), then linear with the post-slip stiffness from that point on.
    dp = 0: the fiber is unjammed; the force is linear with the unjammed stiffness (eq 9).
    """
    p = _params(params)
    if extension_m is None:
        raise ModelError("extension_m is required: extension(s) in m, >= 0")
    x = _as_float_array("extension_m", extension_m)
    if x.size and x.min() < 0.0:
        raise ModelError(f"extension_m must be >= 0 m (tension only), got {_fmt(x.min())}")
    st = fiber_stiffness(p, n_fibrils, gamma, vacuum_pa)
    if st.vacuum_pa == 0.0:
        out = st.unjammed * x
    elif st.k_interface <= 0.0:
        out = st.jammed * x          # no force on the pp interface: it never slips
    else:
        x_slip = st.slip_force / st.k_interface
        out = np.where(x <= x_slip, st.jammed * x, st.jammed * x_slip + st.post_slip * (x - x_slip))
    out = np.asarray(out, dtype=float)
    return out[()] if out.ndim == 0 else out


def vacuum_for_stiffness(params: FiberParams | None, target_stiffness, n_fibrils=None, gamma=None) -> float:
    """Vacuum magnitude dp (Pa) at which the jammed stiffness equals ``target_stiffness``
    (N/m), by brentq on [0, E (1 - VACUUM_MARGIN)].  Targets outside [k(0), k(dp_hi)) are
    refused with the reachable range in the message."""
    p = _params(params)
    N, g = _n_gamma(p, n_fibrils, gamma)
    k_t = _check_real("target_stiffness", target_stiffness)
    dp_hi = p.E * (1.0 - VACUUM_MARGIN)

    def k_of(dp):
        k_s, k_m, k_pp, k_ps, k_pm, _ = _terms(p, g, dp)
        return float(_jammed(N, k_pm, k_s + k_ps, k_pp, k_s)) + k_m

    k0, k1 = k_of(0.0), k_of(dp_hi)
    if k_t == k0:
        return 0.0
    if not (k0 < k_t < k1):
        extra = " (N = 1 has no polyester-polyester interface: the jammed stiffness is k_s + k_m at every vacuum)" \
            if N == 1 else ""
        raise ModelError(f"target_stiffness = {_fmt(k_t)} N/m is outside the reachable jammed range "
                         f"[{_fmt(k0)}, {_fmt(k1)}) N/m for N = {N}, gamma = {g:g} "
                         f"(vacuum 0 to {_fmt(dp_hi)} Pa = E (1 - {VACUUM_MARGIN:g})){extra}")
    return float(brentq(lambda d: k_of(d) - k_t, 0.0, dp_hi, xtol=1e-12 * p.E, rtol=8.9e-16, maxiter=500))
