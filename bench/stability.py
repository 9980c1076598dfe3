#!/usr/bin/env python3
"""Stability table: every stiff or extreme case the unit tests check, measured again here.

For each case the worst error is recomputed directly with the library (jam_model.fiber,
.actuator, .kinematics, .pneumatics) against a reference computed independently of it:

  * fiber stiffness: the model's equations 3-12 evaluated in exact rational arithmetic
    (fractions.Fraction) from the same float inputs, so the error is the library's rounding;
  * eq 28 and its inversion, arc transforms and chains: the same formulas in extended
    precision (numpy.longdouble; its epsilon is in the output), roots by bisection + Newton;
  * pneumatics: physical bounds, mass balances and the unregularized ISO 6358 law, written out
    here as the tests write them.

Each row names the quantity, the worst value seen, the bound the test applies, and the tests
(file::function) that check the case; a test that no longer exists is flagged. A case that
raises is a row with its error, never a crash. Not a test: nothing here asserts.

    python bench/stability.py [--quick] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import re
import sys
import time
import traceback
from fractions import Fraction
from pathlib import Path

import numpy as np
from jam_model.channels import fiber_channel

REPO = Path(__file__).resolve().parents[1]
try:
    import jam_model  # noqa: F401
except ImportError:  # a source checkout without the workspace environment
    sys.path.insert(0, str(REPO / "src" / "jam_model"))

from jam_model import (FiberParams, Mode, OgdenParams, SegmentParams, arc_transform,  # noqa: E402
                       classify_patterns, forward_kinematics, limit_point, pattern_geometry,
                       pressure_from_stretch, stretch_from_pressure)
from jam_model.actuator import pressure_derivative  # noqa: E402
from jam_model.fiber import fiber_stiffness, jammed_stiffness, vacuum_for_stiffness  # noqa: E402

LD = np.longdouble
EPS = float(np.finfo(float).eps)
EPS_LD = float(np.finfo(LD).eps)
OG = OgdenParams()
R0, T0 = 11.3e-3, 1.2e-3
P_ATM, RHO0, RT = 101325.0, 1.185, 287.05 * 293.15
PI = math.pi

CASES = []


def case(name, quantity, unit, bound_text, tests):
    def wrap(fn):
        CASES.append(dict(name=name, quantity=quantity, unit=unit, bound_text=bound_text, tests=tests, fn=fn))
        return fn
    return wrap


# ============================================================================ references
def exact_fiber(p: FiberParams, N: int, dp: float, gamma: float | None = None) -> dict:
    """Eqs 3-12 (docs/model.md, jam_model.fiber docstring) in exact rational arithmetic."""
    F = Fraction
    E, nu, L, t0 = F(p.E), F(p.nu), F(p.L), F(p.t0)
    A_c, A_m, A_pp, A_ps, A_pm = F(p.A_c), F(p.A_m), F(p.A_pp), F(p.A_ps), F(p.A_pm)
    alpha, e = F(p.alpha), F(p.e)
    g = F(p.gamma if gamma is None else gamma)
    dp = F(dp)
    G = E / (2 * (1 + nu))
    t = t0 * (1 - dp / E)
    k_s, k_m = E * A_c / (L * (1 - g)), E * A_m / L
    k_pp, k_ps, k_pm = alpha * G * A_pp / (2 * t), alpha * G * e * A_ps / t, alpha * G * A_pm / t
    s = k_s + k_ps
    if N == 1:
        jammed = post = k_s + k_m
    else:
        post = 2 * k_pm * s / (k_pm + s) + k_m
        if N == 2:   # eq 10 as printed
            num = 2 * k_pm * s ** 2 + 2 * k_pm * s * k_pp + 2 * k_pm ** 2 * s + k_pm ** 2 * k_pp + s ** 2 * k_pp
            den = 2 * k_pm * s + 2 * k_pm * k_pp + k_pm ** 2 + s ** 2 + 2 * s * k_pp
            jammed = num / den + k_m
        else:        # eq 12, z = N - 1 interfaces
            z = N - 1
            jammed = k_pm ** 2 * z * k_pp / (2 * k_pm * z * k_pp + k_pm ** 2) + k_m
    return dict(unjammed=N * k_s + k_m, jammed=jammed, post_slip=post, thickness=t, k_pm=k_pm, k_m=k_m)


def rel(value: float, exact) -> float:
    """|value - exact| / |exact|, exact a Fraction or a float; inf when value is not finite."""
    if not math.isfinite(value):
        return math.inf
    if isinstance(exact, Fraction):
        return float(abs(Fraction(value) - exact) / abs(exact)) if exact else float(abs(Fraction(value)))
    return abs(value - exact) / abs(exact) if exact else abs(value)


def eq28_ld(lam, R=R0, T=T0, og=OG):
    """Eq 28 in extended precision."""
    lam = np.asarray(lam, dtype=LD)
    out = np.zeros_like(lam)
    for m, a in zip(og.mu, og.alphas):
        out = out + LD(m) * (lam ** (LD(a) - 1) - lam ** (-LD(a) / 2 - 1))
    return LD(2) * LD(T) / LD(R) * out


def deq28_ld(lam, R=R0, T=T0, og=OG):
    lam = LD(lam)
    out = LD(0)
    for m, a in zip(og.mu, og.alphas):
        a = LD(a)
        out += LD(m) * ((a - 1) * lam ** (a - 2) + (a / 2 + 1) * lam ** (-a / 2 - 2))
    return LD(2) * LD(T) / LD(R) * out


def limit_ld(R=R0, T=T0):
    """Stretch of the maximum of eq 28 in extended precision (bisection on the derivative)."""
    lo, hi = LD(1.0), LD(20.0)
    for _ in range(200):
        mid = (lo + hi) / 2
        if deq28_ld(mid, R, T) > 0:
            lo = mid
        else:
            hi = mid
    return (lo + hi) / 2


def root_ld(p: float, lam_star, R=R0, T=T0):
    """Extended-precision root of eq28(lam) = p on the stable branch [1, lam*]."""
    p = LD(p)
    if p == 0:
        return LD(1)
    lo, hi = LD(1), LD(lam_star)
    for _ in range(120):
        mid = (lo + hi) / 2
        if eq28_ld(mid, R, T) < p:
            lo = mid
        else:
            hi = mid
    x = (lo + hi) / 2
    for _ in range(3):       # Newton polish (bisection stalls at the ld resolution)
        d = deq28_ld(x, R, T)
        if d <= 0:
            break
        x_new = x - (eq28_ld(x, R, T) - p) / d
        if not (lo - (hi - lo) <= x_new <= hi + (hi - lo)):
            break
        x = x_new
    return x


def arc_ld(kappa, phi, s):
    """Rz(phi) Ry(kappa s) Rz(-phi) and the arc's tip, in extended precision."""
    k, ph, s = LD(kappa), LD(phi), LD(s)
    th = k * s
    c, sn = np.cos(ph), np.sin(ph)
    ct, st = np.cos(th), np.sin(th)
    Rz = np.array([[c, -sn, 0], [sn, c, 0], [0, 0, 1]], dtype=LD)
    Ry = np.array([[ct, 0, st], [0, 1, 0], [-st, 0, ct]], dtype=LD)
    T = np.eye(4, dtype=LD)
    T[:3, :3] = Rz @ Ry @ Rz.T
    if k == 0:
        T[2, 3] = s
    else:
        one_minus_cos = 2 * np.sin(th / 2) ** 2
        T[:3, 3] = [one_minus_cos / k * c, one_minus_cos / k * sn, st / k]
    return T


# ============================================================================ fiber
P = FiberParams()


@case("vacuum near E", "relative error of jammed / post-slip stiffness and interface thickness vs eqs 3-12 in "
      "exact arithmetic, dp/E = 0.999 ... 1 - 1e-9, N = 2, 8, 1000 (scalar and vectorized)", "relative",
      "finite and > 0; thickness rel 1e-6; vectorized = scalar to 1e-14",
      ["tests/unit/test_fiber.py::test_vacuum_within_a_tenth_of_a_percent_of_E",
       "tests/unit/test_fiber.py::test_jammed_stiffness_vectorized_matches_scalar",
       "tests/unit/test_properties.py::test_stiffness_monotone_in_vacuum"])
def c_vacuum_near_E(quick):
    fracs = (0.999, 0.9999, 1 - 1e-6, 1 - 1e-9)
    worst, at = 0.0, None
    for N in (2, 8, 1000):
        dps = [f * P.E for f in fracs]
        vec = jammed_stiffness(P, np.array(dps), n_fibrils=N)
        for dp, kv in zip(dps, vec):
            st = fiber_stiffness(P, n_fibrils=N, vacuum_pa=dp)
            ex = exact_fiber(P, N, dp)
            for what, v, x in (("jammed", st.jammed, ex["jammed"]), ("post_slip", st.post_slip, ex["post_slip"]),
                               ("thickness", st.thickness, ex["thickness"]), ("vectorized", float(kv), ex["jammed"])):
                e = rel(v, x) if v > 0 else math.inf
                if e > worst:
                    worst, at = e, f"{what}, N = {N}, 1 - dp/E = {1 - dp / P.E:.1e}"
    return dict(worst=worst, bound=1e-6, at=at,
                note="1 - dp/E is rounded once in double: the thickness error grows like eps / (1 - dp/E)")


@case("vacuum near E (inverse)", "|dp(k(dp)) - dp| / E of vacuum_for_stiffness for dp up to 0.9999 E, "
      "N = 2, 3, 8, 1000", "relative to E", "abs 1e-9 E",
      ["tests/unit/test_fiber.py::test_vacuum_for_stiffness_roundtrip"])
def c_vacuum_inverse(quick):
    worst, at = 0.0, None
    for N in (2, 3, 8, 1000):
        for dp in (0.0, 1.0, 10e3, 40e3, 81e3, 0.9999 * P.E):
            k = fiber_stiffness(P, n_fibrils=N, vacuum_pa=dp).jammed
            e = abs(vacuum_for_stiffness(P, k, n_fibrils=N) - dp) / P.E
            if e > worst:
                worst, at = e, f"N = {N}, dp = {dp:.6g} Pa"
    return dict(worst=worst, bound=1e-9, at=at)


@case("N -> 1000", "relative error of unjammed / jammed / post-slip stiffness vs exact arithmetic, "
      "N = 1 ... 1000, dp = 0, 40, 81.9 kPa", "relative", "finite and > 0 (monotone in N)",
      ["tests/unit/test_fiber.py::test_up_to_1000_fibrils_finite_and_positive",
       "tests/unit/test_properties.py::test_stiffness_monotone_in_n"])
def c_n_1000(quick):
    worst, at = 0.0, None
    for N in (1, 2, 3, 10, 100, 1000):
        for dp in (0.0, 40e3, 81.9e3):
            st = fiber_stiffness(P, n_fibrils=N, vacuum_pa=dp)
            ex = exact_fiber(P, N, dp)
            for what in ("unjammed", "jammed", "post_slip"):
                v = getattr(st, what)
                e = rel(v, ex[what]) if v > 0 else math.inf
                if e > worst:
                    worst, at = e, f"{what}, N = {N}, dp = {dp:g} Pa"
    return dict(worst=worst, bound=None, at=at)


@case("N -> 1000 (limit)", "relative error of jammed - k_m vs 999/1999 k_pm (eq 12 with k_pm = k_pp, "
      "exact k_pm), N = 1000", "relative", "rel 1e-14",
      ["tests/unit/test_fiber.py::test_eq12_tends_to_half_k_pm_plus_k_m_for_equal_shear_terms"])
def c_n_limit(quick):
    eq = FiberParams(A_pm=24e-6)
    worst, at = 0.0, None
    for dp in (0.0, 20e3, 60e3, 0.999 * eq.E):
        st = fiber_stiffness(eq, n_fibrils=1000, vacuum_pa=dp)
        ex = exact_fiber(eq, 1000, dp)
        e = rel(st.jammed - st.k_m, Fraction(999, 1999) * ex["k_pm"])
        if e > worst:
            worst, at = e, f"dp = {dp:g} Pa"
    return dict(worst=worst, bound=1e-14, at=at)


# ============================================================================ actuator
def _deltas(quick):
    return (1e-3, 5e-4, 1e-4, 1e-5, 1e-6, 1e-8, 1e-10, 1e-12)


@case("pressure near the limit point (backward)", "|P(lambda) - p| / p with P evaluated in extended precision, "
      "p = (1 - d) P_max, d = 1e-3 ... 1e-12, scalar and vector paths", "relative", "rtol 5e-15",
      ["tests/unit/test_actuator.py::test_inversion_within_a_tenth_of_a_percent_of_pmax",
       "tests/unit/test_properties.py::test_stretch_backward_error_up_to_pmax"])
def c_limit_backward(quick):
    _, p_max = limit_point(OG, R0, T0)
    p = (1.0 - np.array(_deltas(quick))) * p_max
    worst, at = 0.0, None
    vec = stretch_from_pressure(np.concatenate([p, np.full(20, 1e3)]), OG, R0, T0)[:p.size]
    sca = np.array([stretch_from_pressure(float(v), OG, R0, T0) for v in p])
    for path, lam in (("vector", vec), ("scalar", sca)):
        back = eq28_ld(lam)
        for d, v, b in zip(_deltas(quick), p, back):
            e = float(abs(b - LD(v)) / LD(v))
            if e > worst:
                worst, at = e, f"{path}, 1 - p/P_max = {d:g}"
    return dict(worst=worst, bound=5e-15, at=at)


@case("pressure near the limit point (forward)", "|lambda - lambda_ref| / lambda_ref against the "
      "extended-precision root, p = (1 - d) P_max, d = 1e-3 ... 1e-12; worst value and worst ratio to "
      "the test's bound max(1e-12, 20 kappa eps), kappa = p / (lambda P'(lambda))", "relative",
      "max(1e-12, 20 kappa eps) per point",
      ["tests/unit/test_actuator.py::test_inversion_within_a_tenth_of_a_percent_of_pmax"])
def c_limit_forward(quick):
    lam_star, p_max = limit_point(OG, R0, T0)
    lam_star_ld = limit_ld()
    worst, worst_ratio, at, kappa_max = 0.0, 0.0, None, 0.0
    for d in _deltas(quick):
        v = (1.0 - d) * p_max
        lam = stretch_from_pressure(v, OG, R0, T0)
        ref = root_ld(v, lam_star_ld)
        e = float(abs(LD(lam) - ref) / ref)
        kappa = v / (lam * max(pressure_derivative(lam, OG, R0, T0), 1e-300))
        ratio = e / max(1e-12, 20 * kappa * EPS)
        kappa_max = max(kappa_max, kappa)
        if e > worst:
            worst, at = e, f"1 - p/P_max = {d:g} (kappa = {kappa:.3g})"
        worst_ratio = max(worst_ratio, ratio)
    return dict(worst=worst, bound=None, within=worst_ratio <= 1.0, at=at,
                note=f"worst error / per-point bound = {worst_ratio:.3g}; kappa up to {kappa_max:.3g}; "
                     f"lambda* (double) vs extended: {abs(float(lam_star_ld) - lam_star) / lam_star:.2g} rel")


@case("extreme geometry", "|P(lambda) - p| (extended precision) over rtol 5e-15 + atol 1e-15 P_max, "
      "R, T from 1e-4 to 0.1 m, p up to (1 - 1e-7) P_max", "ratio to bound", "<= 1",
      ["tests/unit/test_actuator.py::test_extreme_geometry"])
def c_extreme_geometry(quick):
    worst, at = 0.0, None
    for Ri, Ti in ((1e-3, 1e-4), (1e-3, 1e-3), (0.1, 1e-3), (0.1, 0.01)):
        lam_star, p_max = limit_point(OG, Ri, Ti)
        p = p_max * np.array([0.0, 1e-9, 0.5, 0.999, 0.9999999])
        lam = stretch_from_pressure(p, OG, Ri, Ti)
        if not (np.all(np.isfinite(lam)) and np.all(lam >= 1.0) and np.all(lam <= lam_star)):
            return dict(worst=math.inf, bound=1.0, at=f"R = {Ri}, T = {Ti}: lambda outside [1, lambda*]")
        back = eq28_ld(lam, Ri, Ti)
        for v, b in zip(p, back):
            r = float(abs(b - LD(v))) / (5e-15 * v + 1e-15 * p_max)
            if r > worst:
                worst, at = r, f"R = {Ri} m, T = {Ti} m, p/P_max = {v / p_max:.7g}"
    return dict(worst=worst, bound=1.0, at=at)


@case("lambda -> 1 (round trip)", "|lambda(P(lambda)) - lambda| / lambda for lambda - 1 = 1e-15 ... 1e-1 "
      "(log-spaced and 2001 points on [1, 1.1]); P = 0 must give lambda = 1 exactly", "relative", "rtol 1e-10",
      ["tests/unit/test_actuator.py::test_roundtrip_stretch_pressure_stretch",
       "tests/unit/test_actuator.py::test_zero_pressure_gives_exactly_one"])
def c_lambda_one_roundtrip(quick):
    lam_star, _ = limit_point(OG, R0, T0)
    def roundtrip(lam):
        back = stretch_from_pressure(pressure_from_stretch(lam, OG, R0, T0), OG, R0, T0)
        return np.abs(back - lam) / lam
    lam = np.concatenate([1.0 + 10.0 ** -np.linspace(1, 15, 57), np.linspace(1.0, 1.1, 2001)])
    err = roundtrip(lam)
    k = int(np.argmax(err))
    full = float(roundtrip(np.linspace(1.0, lam_star * (1 - 1e-4), 20001)).max())
    exact_one = stretch_from_pressure(0.0, OG, R0, T0) == 1.0 and bool(np.all(
        stretch_from_pressure(np.zeros(50), OG, R0, T0) == 1.0))
    return dict(worst=float(err[k]) if exact_one else math.inf, bound=1e-10,
                at=f"lambda - 1 = {lam[k] - 1:.3g}",
                note=(f"the test's whole range [1, lambda* (1 - 1e-4)]: worst {full:.3g}"
                      + ("" if exact_one else "; P = 0 does NOT give lambda = 1")))


@case("lambda -> 1 (small pressures)", "|lambda - lambda_ref| / lambda_ref against the extended-precision "
      "root for p = 1e-3 ... 1e-15 P_max", "relative", "backward rtol 5e-15 (p >= 1e-9 P_max)",
      ["tests/unit/test_actuator.py::test_extreme_geometry",
       "tests/unit/test_actuator.py::test_small_strain_slope_is_three_mu0"])
def c_lambda_one_small_p(quick):
    lam_star_ld = limit_ld()
    _, p_max = limit_point(OG, R0, T0)
    worst, at = 0.0, None
    for k in range(3, 16):
        v = p_max * 10.0 ** -k
        lam = stretch_from_pressure(v, OG, R0, T0)
        e = float(abs(LD(lam) - root_ld(v, lam_star_ld)) / root_ld(v, lam_star_ld))
        if e > worst:
            worst, at = e, f"p = 1e-{k} P_max"
    return dict(worst=worst, bound=None, at=at, note=f"double eps = {EPS:.2g}")


# ============================================================================ kinematics
@case("lambda -> 1 (curvature -> 0)", "max |T - T_ref| over the 4x4 arc transform (m for the translation) "
      "against extended precision, kappa = 1e-300 ... 1e-2 1/m, s = 0.2 m", "absolute",
      "1e-13 (rotation, vs scipy); continuity at kappa = 0",
      ["tests/unit/test_kinematics.py::test_transform_continuous_at_zero_curvature",
       "tests/unit/test_kinematics.py::test_transform_matches_scipy_rotation_and_integrated_tip"])
def c_curvature_zero(quick):
    worst, at = 0.0, None
    for kappa in (1e-300, 1e-200, 1e-12, -1e-12, 1e-10, 1e-8, 1e-6, 1e-4, 1e-2, 0.0):
        for phi in (0.3, -2.0, PI):
            T = arc_transform(kappa, phi, 0.2)
            e = float(np.max(np.abs(T.astype(LD) - arc_ld(kappa, phi, 0.2))))
            if not np.all(np.isfinite(T)):
                e = math.inf
            if e > worst:
                worst, at = e, f"kappa = {kappa:g}, phi = {phi:g}"
    return dict(worst=worst, bound=1e-13, at=at)


@case("extreme segment sizes", "relative error of the bend angle vs L (lambda - 1) / (2 r), L = 1 mm ... 10 m, "
      "r = 1 mm ... 0.1 m", "relative", "rtol 1e-13",
      ["tests/unit/test_kinematics.py::test_extreme_segment_sizes"])
def c_segment_sizes(quick):
    worst, at = 0.0, None
    pat0 = np.zeros(8, bool)
    pat0[0] = True
    pat3 = np.zeros(8, bool)
    pat3[3] = True
    for L, r in ((1e-3, 1e-3), (10.0, 1e-3), (1e-3, 0.1), (10.0, 0.1)):
        seg = SegmentParams(name="x", length=L, fiber_radius=r, inner_radius=r * 0.9, wall_thickness=r * 0.1)
        cp = forward_kinematics([seg, seg], [pat0, pat3], [1e3, 2e3])
        if not (np.all(np.isfinite(cp.tips)) and np.all(np.isfinite(cp.centreline))):
            return dict(worst=math.inf, bound=1e-13, at=f"L = {L}, r = {r}: non-finite")
        lam = stretch_from_pressure(1e3, OG, r * 0.9, r * 0.1)
        e = rel(float(cp.bend_angle[0]), L * (lam - 1) / (2 * r))
        if e > worst:
            worst, at = e, f"L = {L} m, r = {r} m"
    return dict(worst=worst, bound=1e-13, at=at)


def _brute_mode(angles, mask):
    sel = [a % (2 * PI) for a, m in zip(angles, mask) if m]
    if not sel:
        return Mode.EXTEND, None
    w, s0 = min((max((a - s) % (2 * PI) for a in sel), s) for s in sel)
    if w >= PI - 1e-9:
        return Mode.LOCKED, None
    return Mode.BEND, s0 + w / 2


@case("opposite / all fibers (modes)", "patterns whose mode (extend / bend / locked) or bend direction differs "
      "from an independent smallest-covering-arc search: all 256 patterns of 8 fibers, random layouts of "
      "3-20 fibers, symmetric sets built from rounded sums", "count", "0",
      ["tests/unit/test_kinematics.py::test_locked_patterns",
       "tests/unit/test_kinematics.py::test_three_at_120_degrees_locked_with_rounding",
       "tests/unit/test_kinematics.py::test_classify_patterns_matches_scalar_rule_all_256",
       "tests/unit/test_properties.py::test_direction_rule_covers_jammed_fibers_minimally"])
def c_locked_modes(quick):
    eight = tuple(j * PI / 4 for j in range(8))
    sets = [(eight, ((np.arange(256)[:, None] >> np.arange(8)) & 1).astype(bool))]
    rng = np.random.default_rng(3)
    for q in (3, 11, 20):
        angles = tuple(rng.uniform(0, 2 * PI, q))
        sets.append((angles, rng.random((100 if quick else 1000, q)) < rng.uniform(0.05, 0.6)))
    a = 0.1 + 0.2
    specials = [(tuple(k * 2 * PI / 3 for k in range(3)), [True] * 3), ((a, a + PI * (1 - 1e-16)), [True, True]),
                ((-PI / 2, PI / 2), [True, True]), ((0.0, PI - 1e-12), [True, True]),
                ((0.0, PI + 1e-12), [True, True]), ((0.0, PI - 1e-6), [True, True])]
    bad, total, worst_dir = 0, 0, 0.0
    first = None
    for angles, masks in sets:
        modes, phis, _ = classify_patterns(angles, masks)
        for m, ph, mask in zip(modes, phis, masks):
            ref, ref_phi = _brute_mode(angles, mask)
            total += 1
            d = 0.0 if ref_phi is None else abs((ph - ref_phi + PI) % (2 * PI) - PI)
            worst_dir = max(worst_dir, d)
            if m != ref or d > 1e-12:
                bad += 1
                first = first or f"{len(angles)} fibers, pattern {mask.astype(int).tolist()}"
    for angles, mask in specials:
        g = pattern_geometry(angles, mask)
        ref, ref_phi = _brute_mode(angles, mask)
        total += 1
        if g.mode != ref:
            bad += 1
            first = first or f"angles {angles}"
    return dict(worst=float(bad), bound=0.0, at=first,
                note=f"{total} patterns; worst bend-direction difference {worst_dir:.2g} rad")


@case("opposite / all fibers (locked chain)", "max |tip - (0, 0, L1 + L2)| and |R - I| of a chain of locked "
      "segments (opposite pairs, all 8 fibers) at 0 ... 0.999 P_max", "m / 1", "rtol 1e-15",
      ["tests/unit/test_kinematics.py::test_pure_extension_and_locked_chain",
       "tests/unit/test_kinematics.py::test_segment_state_modes"])
def c_locked_chain(quick):
    segs = [SegmentParams(name="a"), SegmentParams(name="b", length=0.08)]
    _, p_max = limit_point(OG, segs[0].inner_radius, segs[0].wall_thickness)

    def pat(*on):
        m = np.zeros(8, bool)
        m[list(on)] = True
        return m
    worst, at = 0.0, None
    for pats in ([pat(0, 4), pat(*range(8))], [pat(*range(8)), pat(*range(8))], [pat(1, 5), pat(2, 6)],
                 [pat(0, 3, 5), pat(1, 3, 5, 7)]):
        for f in (0.0, 0.5, 0.9, 0.999):
            cp = forward_kinematics(segs, pats, [f * p_max, f * p_max], OG)
            e = max(float(np.max(np.abs(cp.tip[:3, 3] - [0, 0, 0.2]))),
                    float(np.max(np.abs(cp.tip[:3, :3] - np.eye(3)))))
            if e > worst:
                worst, at = e, f"P = {f:g} P_max"
    return dict(worst=worst, bound=0.2e-15, at=at)


def _ten_segment_batch(n, seed=4):
    rng = np.random.default_rng(seed)
    segs = [SegmentParams(name=f"s{i}") for i in range(10)]
    _, p_max = limit_point(OG, segs[0].inner_radius, segs[0].wall_thickness)
    pats = [rng.random((n, 8)) < 0.3 for _ in segs]
    P = rng.uniform(0, 0.999 * p_max, (n, 10))
    return segs, pats, P, forward_kinematics(segs, pats, P, OG)


@case("chains of 10 segments (orthonormality)", "max |R^T R - I| and |det R - 1| over every segment tip of "
      "random 10-segment chains, P up to 0.999 P_max", "absolute", "atol 1e-12",
      ["tests/unit/test_kinematics.py::test_ten_segment_chain_orthonormal",
       "tests/unit/test_properties.py::test_chain_transforms_orthonormal_and_finite"])
def c_chain10_orth(quick):
    n = 200 if quick else 5000
    _, _, _, cp = _ten_segment_batch(n)
    R = cp.tips[..., :3, :3]
    if not np.all(np.isfinite(cp.tips)):
        return dict(worst=math.inf, bound=1e-12, at="non-finite tips")
    orth = float(np.max(np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3))))
    det = float(np.max(np.abs(np.linalg.det(R) - 1.0)))
    return dict(worst=max(orth, det), bound=1e-12, at=f"{n} chains x 10 segments",
                note=f"orthonormality {orth:.2g}, determinant {det:.2g}")


@case("chains of 10 segments (tip)", "max |tip - tip_ref| (m) and rotation error: library chain vs the "
      "extended-precision product of the same arcs (curvature, direction, arc length)", "m",
      "atol 1e-14 (vs the double product); 1e-11 m (vs the centreline ODE)",
      ["tests/unit/test_kinematics.py::test_chain_equals_product_of_arc_transforms",
       "tests/unit/test_kinematics.py::test_chain_tip_by_integrating_the_centreline_ode"])
def c_chain10_tip(quick):
    n = 20 if quick else 200
    segs, pats, P, cp = _ten_segment_batch(n, seed=8)
    worst_p, worst_r = 0.0, 0.0
    for b in range(n):
        T = np.eye(4, dtype=LD)
        for i in range(10):
            T = T @ arc_ld(cp.curvature[b, i], cp.direction[b, i], cp.arc_length[b, i])
            got = cp.tips[b, i].astype(LD)
            worst_p = max(worst_p, float(np.max(np.abs(got[:3, 3] - T[:3, 3]))))
            worst_r = max(worst_r, float(np.max(np.abs(got[:3, :3] - T[:3, :3]))))
    return dict(worst=worst_p, bound=1e-14, at=f"{n} chains x 10 segments (tip reach up to ~1.7 m)",
                note=f"rotation entries worst {worst_r:.2g}")


# ============================================================================ pneumatics
def _board(chambers=None, fibers=None, **kw):
    from jam_model.pneumatics import ChamberSpec, FiberSpec, PneumaticConfig

    kw.setdefault("noise_std", 0.0)
    return PneumaticConfig(chambers=tuple(chambers if chambers is not None else (ChamberSpec("seg0"),)),
                           fibers=tuple(fibers if fibers is not None else (FiberSpec("seg0/f0"),)), **kw)


def _run_until(sim, t_end, dt=0.01, record=None):
    out = []
    while sim.time < t_end - 1e-12:
        sim.advance(min(dt, t_end - sim.time))
        if record is not None:
            out.append((sim.time, record(sim.true_state())))
    return out


@case("long simulated runs", "worst excursion (Pa) past the physical range [atm - 80 kPa, atm + 50 kPa] over a "
      "long run (4 fibers, a new pattern every second, vents, noise on), negative = inside", "Pa",
      "<= 1 Pa; finite throughout",
      ["tests/unit/test_pneumatics.py::test_long_run_stays_finite_and_physical"])
def c_long_run(quick):
    from jam_model.pneumatics import FiberSpec, PneumaticSim

    duration = 60.0 if quick else 600.0
    cfg = _board(fibers=[FiberSpec(fiber_channel("seg0", j)) for j in range(4)], noise_std=20.0)
    sim = PneumaticSim(cfg)
    lo, hi = P_ATM - 80e3, P_ATM + 50e3
    worst, k, bad = -math.inf, 0, 0
    t0 = time.perf_counter()
    while sim.time < duration - 1e-9:
        if k % 20 == 0:
            phase = k // 20
            sim.command(fibers_jammed=[bool((phase >> j) & 1) for j in range(4)],
                        chamber_setpoints=[(0.0, 10e3, 25e3, 5e3, 50e3)[phase % 5]])
        if k % 1200 == 600:
            sim.vent_all()
        sim.advance(0.05)
        y = sim.state_vector()
        if not (np.all(np.isfinite(y)) and np.all(y > 0)):
            bad += 1
        else:
            worst = max(worst, float(lo - y.min()), float(y.max() - hi))
        k += 1
    r = sim.read()
    finite = all(math.isfinite(v) for v in r.fiber_pressure.values())
    return dict(worst=worst if not bad and finite else math.inf, bound=1.0,
                at=f"{duration:g} s simulated in {time.perf_counter() - t0:.1f} s wall, {k} publish steps",
                note=None if not bad else f"{bad} non-finite or non-positive states")


@case("long simulated runs (mass)", "relative drift of the gas mass (from pressures and volumes) in a closed "
      "system, implicit adaptive, backward Euler at 10 ms, LSODA", "relative", "rel 1e-10",
      ["tests/unit/test_pneumatics.py::test_gas_mass_is_conserved_in_a_closed_system"])
def c_mass(quick):
    from jam_model.pneumatics import ChamberSpec, FiberSpec, PneumaticSim

    duration = 1.0 if quick else 10.0
    fibers = [FiberSpec(fiber_channel("seg0", j), sleeve_volume=(1 + j) * 1e-7) for j in range(4)]
    cfg = _board(chambers=(ChamberSpec("seg0", stuck="closed", initial_pressure=5e3),), fibers=fibers,
                 pump_on=False, vacuum_bleed_conductance=0.0)
    vols = [f.sleeve_volume + f.tubing_volume for f in fibers] + [cfg.reservoir_volume]

    def mass(s):
        p = [P_ATM + s.fiber_pressure[f.name] for f in fibers] + [P_ATM + s.reservoir_pressure]
        return sum(pi * vi for pi, vi in zip(p, vols)) / RT
    worst, at = 0.0, None
    for method, kw in (("implicit", {}), ("implicit", dict(step=0.01)), ("LSODA", {})):
        sim = PneumaticSim(cfg, method=method, **kw)
        m0 = mass(sim.true_state())
        sim.command(fibers_jammed=[True] * 4)
        _run_until(sim, duration)
        e = abs(mass(sim.true_state()) - m0) / m0
        if e > worst or at is None:
            worst, at = max(worst, e), f"{method} {kw or ''}".strip()
    return dict(worst=worst, bound=1e-10, at=f"{at}, {duration:g} s")


@case("stiff: tiny sleeve beside a large chamber", "backward Euler at the 10 ms publish step on a bare 0.1 ml "
      "sleeve beside a 0.1 l chamber: worst violation (Pa) of monotone fiber / chamber pressures, fiber >= "
      "reservoir, chamber <= setpoint; explicit Euler at the same step must be refused", "Pa",
      "1e-9 Pa (fiber), 1e-6 Pa (chamber)",
      ["tests/unit/test_pneumatics.py::"
       "test_explicit_euler_at_the_publish_step_blows_up_where_implicit_stays_bounded_and_monotone"])
def c_stiff(quick):
    from jam_model.errors import ModelError
    from jam_model.pneumatics import ChamberSpec, FiberSpec, PneumaticSim

    cfg = _board(fibers=(FiberSpec("seg0/f0", tubing_volume=0.0),),
                 chambers=(ChamberSpec("seg0", tubing_volume=1e-4),), pump_on=False)
    sim = PneumaticSim(cfg, method="explicit_euler", step=0.01)
    sim.command(fibers_jammed=[True], chamber_setpoints=[10e3])
    try:
        _run_until(sim, 0.1)
        refused = "explicit Euler NOT refused (no ModelError)"
    except ModelError as exc:
        refused = "explicit Euler refused as unstable" if "unstable" in str(exc) else f"explicit Euler: {exc}"
    sim = PneumaticSim(cfg, method="implicit", step=0.01)
    sim.command(fibers_jammed=[True], chamber_setpoints=[10e3])
    tr = _run_until(sim, 0.5 if quick else 5.0, record=lambda s: (s.fiber_pressure["seg0/f0"], s.reservoir_pressure,
                                                                  s.chamber_pressure["seg0"]))
    f = np.array([a for _, (a, _, _) in tr])
    res = np.array([r for _, (_, r, _) in tr])
    ch = np.array([c for _, (_, _, c) in tr])
    worst = max(float(np.max(np.diff(f))), float(np.max(res - f)), float(np.max(-np.diff(ch))),
                float(np.max(ch - 10e3)), 0.0)
    return dict(worst=worst, bound=1e-9, within=worst <= 1e-9 and "refused as unstable" in refused,
                at=f"settled gap fiber - reservoir {f[-1] - res[-1]:.3g} Pa", note=refused)


def _q_raw(C, pa, pb, b=0.3):
    """Unregularized ISO 6358 mass flow a -> b (kg/s), as the tests write it."""
    def psi(r):
        return 1.0 if r <= b else math.sqrt(max(0.0, 1.0 - ((r - b) / (1.0 - b)) ** 2))
    return C * pa * RHO0 * psi(pb / pa) if pa >= pb else -C * pb * RHO0 * psi(pa / pb)


@case("near-zero pressure differences (leak)", "|settled fiber pressure - unregularized ISO 6358 balance| (Pa) "
      "for a weak leak on a jammed fiber (pressure ratio ~1, laminar branch)", "Pa",
      "laminar band p_r (1/0.999 - 1) ~ 21 Pa",
      ["tests/unit/test_pneumatics.py::test_settled_leak_pressure_differs_from_the_unregularized_law_by_a_bounded_amount"])
def c_leak(quick):
    from scipy.optimize import brentq
    from jam_model.pneumatics import FiberSpec, PneumaticSim

    C_v, C_l = 1e-9, 1e-12
    cfg = _board(fibers=(FiberSpec("seg0/f0", leak_conductance=C_l),), reservoir_volume=1.0, pump_on=False,
                 vacuum_bleed_conductance=0.0)
    sim = PneumaticSim(cfg, rtol=1e-9, atol=1e-4)
    sim.command(fibers_jammed=[True])
    _run_until(sim, 1.0, dt=0.05)
    s = sim.true_state()
    p_r = P_ATM + s.reservoir_pressure
    p_unreg = brentq(lambda p: _q_raw(C_v, p, p_r) - _q_raw(C_l, P_ATM, p), p_r + 1e-9, P_ATM)
    band = p_r * (1 / 0.999 - 1)
    return dict(worst=abs(P_ATM + s.fiber_pressure["seg0/f0"] - p_unreg), bound=band,
                at=f"unregularized drop {p_unreg - p_r:.3g} Pa above the reservoir")


def _raw_settling_gap(t_eval, C, b, V_f, V_r, p_f0, p_r0):
    """Gap p_f - p_r of one fiber volume settling onto a reservoir under the UNREGULARIZED ISO 6358
    law, by quadrature: the mass balance V_f p_f + V_r p_r = M leaves one ODE dg/dt = -h(g), so
    t(g) = int_g^g0 dg'/h(g'); with g = u^2 the sqrt singularity at g = 0 (the raw law reaches
    equilibrium in finite time, it is not Lipschitz there) is removed. (A stiff ODE solver on the
    raw law, as the unit test does with LSODA, needs millions of steps near equilibrium.)"""
    from scipy.integrate import quad
    from scipy.optimize import brentq

    M = V_f * p_f0 + V_r * p_r0
    k = C * RHO0 * RT * (1 / V_f + 1 / V_r)

    def pressures(g):
        p_r = (M - V_f * g) / (V_f + V_r)
        return p_r + g, p_r

    def integrand(u):          # dt/du = 2 u / h(u^2)
        if u == 0.0:
            # h(g) ~ k p sqrt(2 g / ((1 - b) p)) near 0: 2u / h(u^2) -> 2 / (k p sqrt(2 / ((1 - b) p)))
            p_f, _ = pressures(0.0)
            return 2.0 / (k * p_f * math.sqrt(2.0 / ((1.0 - b) * p_f)))
        p_f, p_r = pressures(u * u)
        r = p_r / p_f
        psi = 1.0 if r <= b else math.sqrt(max(0.0, 1.0 - ((r - b) / (1.0 - b)) ** 2))
        return 2.0 * u / (k * p_f * psi)

    u0 = math.sqrt(p_f0 - p_r0)
    g_b = M * (1 - b) / ((V_f + V_r) * b + V_f * (1 - b))      # where p_r / p_f = b (choked above)
    pts = [math.sqrt(g_b)] if 0 < g_b < u0 * u0 else None

    def t_of(u):
        return quad(integrand, u, u0, points=pts if pts and u < pts[0] else None, epsabs=1e-15, epsrel=1e-12,
                    limit=200)[0]
    t_end = t_of(0.0)
    out = []
    for t in t_eval:
        if t <= 0:
            out.append(u0 * u0)
        elif t >= t_end:
            out.append(0.0)
        else:
            u = brentq(lambda x: t_of(x) - t, 0.0, u0, xtol=1e-13, rtol=1e-14)
            out.append(u * u)
    return np.array(out), t_end


@case("near-zero pressure differences (settling)", "max |gap_regularized - gap_unregularized| (Pa) of a fiber "
      "settling onto a 0.2 l reservoir; the unregularized law solved by quadrature (mass balance + "
      "time-to-gap integral)", "Pa", "1.05 x laminar band (~22 Pa); < 1 Pa in the first 30 ms",
      ["tests/unit/test_pneumatics.py::test_regularized_settling_stays_within_the_laminar_band_of_the_unregularized_law"])
def c_settling(quick):
    from jam_model.pneumatics import FiberSpec, PneumaticSim

    C, b = 1e-9, 0.3
    V_f, V_r = 1e-7 + math.pi * 1e-6, 2e-4
    cfg = _board(fibers=(FiberSpec("seg0/f0"),), reservoir_volume=V_r, pump_on=False, vacuum_bleed_conductance=0.0)
    sim = PneumaticSim(cfg, rtol=1e-9, atol=1e-4)
    sim.command(fibers_jammed=[True])
    sim.advance(4e-3)
    tr = _run_until(sim, 0.4, dt=2e-3, record=lambda s: (s.fiber_pressure["seg0/f0"], s.reservoir_pressure))
    t_eval = np.array([t for t, _ in tr]) - 4e-3
    gap_raw, t_settle = _raw_settling_gap(t_eval, C, b, V_f, V_r, P_ATM, P_ATM - 80e3)
    diff = np.abs(np.array([f - r for _, (f, r) in tr]) - gap_raw)
    band = (P_ATM - 80e3) * (1 / 0.999 - 1) * 1.05
    early = float(np.max(diff[t_eval < 0.03]))
    return dict(worst=float(diff.max()), bound=band, within=float(diff.max()) <= band and early < 1.0,
                at=f"t = {t_eval[int(np.argmax(diff))] * 1e3:.0f} ms",
                note=f"first 30 ms: {early:.2g} Pa; the raw law reaches equilibrium at {t_settle * 1e3:.1f} ms")


# ============================================================================ driver
def test_exists(test_id: str, cache: dict) -> bool:
    path, _, func = test_id.partition("::")
    if path not in cache:
        f = REPO / path
        cache[path] = f.read_text() if f.is_file() else ""
    return re.search(rf"^def {re.escape(func)}\(", cache[path], re.M) is not None


def run_cases(quick: bool) -> list[dict]:
    rows, cache = [], {}
    for c in CASES:
        row = {k: c[k] for k in ("name", "quantity", "unit", "bound_text", "tests")}
        row["tests_missing"] = [t for t in c["tests"] if not test_exists(t, cache)]
        t0 = time.perf_counter()
        try:
            r = c["fn"](quick)
            row.update(status="ok", worst=r["worst"], bound=r.get("bound"), at=r.get("at"), note=r.get("note"))
            w, b = r["worst"], r.get("bound")
            within = r.get("within", None if b is None else bool(math.isfinite(w) and w <= b))
            row["within"] = None if within is None else bool(within)
            row["worst"] = None if w is None else float(w)
        except Exception as exc:
            row.update(status="error", error=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc(),
                       worst=None, within=None)
        row["time_s"] = time.perf_counter() - t0
        rows.append(row)
        w = row["worst"]
        print(f"{row['name']:44s} {('%.3g' % w) if isinstance(w, float) else row.get('error', '-'):>12s} "
              f"{row['unit']:16s} within={row['within']}  ({row['time_s']:.2f} s)", flush=True)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs and fewer samples (~5 s)")
    ap.add_argument("--json", type=Path, help="write the table as JSON here")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    rows = run_cases(args.quick)
    out = {"quick": args.quick, "python": platform.python_version(), "numpy": np.__version__,
           "double_eps": EPS, "longdouble_eps": EPS_LD,
           "reference_note": ("fiber: exact rational arithmetic; eq 28, arcs, chains: numpy.longdouble "
                              f"(eps {EPS_LD:.3g}"
                              + (", NOT more precise than double on this platform" if EPS_LD >= EPS else "") + ")"),
           "rows": rows, "wall_time_s": time.perf_counter() - t0}
    n_err = sum(r["status"] != "ok" for r in rows)
    n_out = sum(r["within"] is False for r in rows)
    print(f"{len(rows)} cases, {n_err} errors, {n_out} outside the test's bound; {out['wall_time_s']:.1f} s")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=2, default=str))
    return 1 if n_err else 0


if __name__ == "__main__":
    sys.exit(main())
