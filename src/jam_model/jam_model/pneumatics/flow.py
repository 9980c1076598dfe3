"""The ISO 6358 flow law with its laminar regularization: vector and scalar forms side by side.

``_psi_and_slope`` and ``_flow_and_partials`` are the vectorized law (numpy broadcasting, used by
``iso6358_flow``, ``flow_function`` and the tests); ``_flow_scalar`` is the same law for one
restriction in plain Python floats, used by the board's right-hand side (a Python loop over a
dozen restrictions is faster than numpy on arrays that small). The tests check that they agree.
Absolute pressures in Pa, mass flows in kg/s, conductances in m^3/(s Pa). ``docs/pneumatics.md``
gives the law and why it is regularized.
"""

from __future__ import annotations

import math

import numpy as np

from ._checks import RHO_REF, T_REF, ModelError, _check_real

__all__ = ["flow_function", "iso6358_flow"]


def _psi_and_slope(r, b, r_lam):
    """ISO 6358 flow function psi(r) and d psi/dr, with the laminar branch above r_lam.

    Vectorized, no validation. r <= b: choked (psi = 1); b < r <= r_lam: subsonic
    psi = sqrt(1 - ((r - b)/(1 - b))^2); r > r_lam: laminar, psi = psi(r_lam) (1 - r)/(1 - r_lam).
    With r_lam = 1 the law is unregularized (slope -inf at r = 1).
    """
    r = np.minimum(r, 1.0)
    x = (r - b) / (1.0 - b)
    one_minus_x2 = np.maximum(1.0 - x * x, 0.0)
    sub = np.sqrt(one_minus_x2)
    choked = r <= b
    if r_lam < 1.0:
        xl = (r_lam - b) / (1.0 - b)
        psi_l = math.sqrt(1.0 - xl * xl)
        lam = r > r_lam
        psi = np.where(choked, 1.0, np.where(lam, psi_l * (1.0 - r) / (1.0 - r_lam), sub))
        with np.errstate(divide="ignore", invalid="ignore"):
            sub_slope = -x / ((1.0 - b) * sub)
        slope = np.where(choked, 0.0, np.where(lam, -psi_l / (1.0 - r_lam), sub_slope))
    else:
        psi = np.where(choked, 1.0, sub)
        with np.errstate(divide="ignore", invalid="ignore"):
            sub_slope = -x / ((1.0 - b) * sub)
        slope = np.where(choked, 0.0, sub_slope)
    return psi, slope


def flow_function(ratio, critical_ratio=0.3, laminar_ratio=0.999):
    """psi(r) of ISO 6358 (dimensionless, in [0, 1]) for pressure ratio r = p_down/p_up in [0, 1].

    ``laminar_ratio`` (r_lam) in (critical_ratio, 1]: above it psi is linear in (1 - r) and joins
    the subsonic branch continuously at r_lam; r_lam = 1 gives the unregularized law.
    """
    b = _check_real("critical_ratio", critical_ratio, 0.0, 1.0, True, True)
    r_lam = _check_real("laminar_ratio", laminar_ratio, b, 1.0, True, False)
    r = np.asarray(ratio, dtype=float)
    if not np.all(np.isfinite(r)) or np.any(r < 0.0) or np.any(r > 1.0):
        raise ModelError(f"ratio = {ratio!r} must be finite, in [0, 1]")
    psi, _ = _psi_and_slope(r, b, r_lam)
    return psi if psi.ndim else float(psi)


def _flow_and_partials(C, pa, pb, b, r_lam, k):
    """Mass flow a -> b (kg/s) and its partial derivatives wrt pa and pb. No validation.

    q = s * C * rho0 * k * p_up * psi(p_down / p_up), s = sign(pa - pb), k = sqrt(T0/T).
    Nonphysical pressures (<= 0, e.g. from an unstable explicit step) give finite values.
    """
    a_up = pa >= pb
    pu = np.where(a_up, pa, pb)
    pd = np.where(a_up, pb, pa)
    pos = pu > 0.0
    pu_safe = np.where(pos, pu, 1.0)
    r = np.where(pos, pd / pu_safe, 0.0)
    r = np.maximum(r, 0.0)
    psi, slope = _psi_and_slope(r, b, r_lam)
    g = C * RHO_REF * k
    s = np.where(a_up, 1.0, -1.0)
    q = np.where(pos, s * g * pu * psi, 0.0)
    if r_lam < 1.0:  # laminar branch in difference form (no cancellation in 1 - r)
        xl = (r_lam - b) / (1.0 - b)
        gl = g * math.sqrt(1.0 - xl * xl) / (1.0 - r_lam)
        q = np.where(pos & (r > r_lam), gl * (pa - pb), q)
    dq_dpu = np.where(pos, s * g * (psi - r * slope), 0.0)
    dq_dpd = np.where(pos & (pd > 0.0), s * g * slope, 0.0)
    dq_dpa = np.where(a_up, dq_dpu, dq_dpd)
    dq_dpb = np.where(a_up, dq_dpd, dq_dpu)
    return q, dq_dpa, dq_dpb


def iso6358_flow(conductance, p_a, p_b, critical_ratio=0.3, laminar_ratio=0.999, temperature=T_REF):
    """ISO 6358 mass flow (kg/s) through a restriction, positive from a to b.

    conductance: sonic conductance C (m^3/(s Pa)); p_a, p_b: ABSOLUTE pressures (Pa, >= 0);
    temperature: upstream gas temperature (K). Vectorized (numpy broadcasting).
    qm = C * p_up * rho0 * sqrt(T0/T) * psi(p_down/p_up), rho0 = 1.185 kg/m^3, T0 = 293.15 K.
    """
    b = _check_real("critical_ratio", critical_ratio, 0.0, 1.0, True, True)
    r_lam = _check_real("laminar_ratio", laminar_ratio, b, 1.0, True, False)
    T = _check_real("temperature", temperature, 0.0, 2000.0, True, False, "K")
    C = np.asarray(conductance, dtype=float)
    pa = np.asarray(p_a, dtype=float)
    pb = np.asarray(p_b, dtype=float)
    if not np.all(np.isfinite(C)) or np.any(C < 0.0):
        raise ModelError(f"conductance = {conductance!r} must be finite, in [0, inf) m^3/(s Pa)")
    for nm, p, raw in (("p_a", pa, p_a), ("p_b", pb, p_b)):
        if not np.all(np.isfinite(p)) or np.any(p < 0.0):
            raise ModelError(f"{nm} = {raw!r} must be a finite absolute pressure in [0, inf) Pa")
    q, _, _ = _flow_and_partials(C, pa, pb, b, r_lam, math.sqrt(T_REF / T))
    return q if q.ndim else float(q)


def _flow_scalar(g, gl, pa, pb, b, r_lam, inv1b):
    """Scalar ISO 6358 flow a -> b (kg/s) and its partials (kg/(s Pa)); g = C rho0 sqrt(T0/T),
    gl = g psi(r_lam)/(1 - r_lam) the laminar coefficient. Same law as _flow_and_partials."""
    if pa >= pb:
        pu, pd, s = pa, pb, 1.0
    else:
        pu, pd, s = pb, pa, -1.0
    if pu <= 0.0:
        return 0.0, 0.0, 0.0
    r = pd / pu
    if r > r_lam:
        return gl * (pa - pb), gl, -gl
    if r <= b:
        q, du, dd = s * g * pu, s * g, 0.0
        if pd <= 0.0:
            r = 0.0
    else:
        x = (r - b) * inv1b
        w = math.sqrt(1.0 - x * x)
        sl = -x * inv1b / w
        q, du, dd = s * g * pu * w, s * g * (w - r * sl), s * g * sl
    return (q, du, dd) if s > 0.0 else (q, dd, du)

