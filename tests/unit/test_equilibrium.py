"""Equilibrium segment model (jam_model.equilibrium) and fiber slip (jam_model.slip).

Expected values come from independent computations: the covering arc by brute force over
arc starts, the residuals by scipy.integrate.quad with a line force written here from
eqs 26-27, small-strain closed forms of the linearised beam, Table S2 closed forms.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from jam_model import FiberParams, ModelError, OgdenParams, SegmentParams, limit_point, stretch_from_pressure
from jam_model.equilibrium import (BEND_TOLERANCE, equilibrium_chain, equilibrium_residuals, segment_equilibrium,
                                   solve_segment, taut_fiber_stiffness, wall_line_force)
from jam_model.kinematics import Mode, arc_transform
from jam_model.slip import fiber_loads, minimum_safe_vacuum, slip_reason, slip_tension

OGDEN = OgdenParams()
SEG = SegmentParams()                       # 8 fibers at j x 45 deg, Note S5 geometry
FIBER = FiberParams()
PRESSURE_MAX = 15e3                         # Pa, the shipped scenes' pressure_max
E = FIBER.E
ALL_PATTERNS = [np.array([(c >> j) & 1 for j in range(8)], dtype=bool) for c in range(256)]


def covering_arc(angles, mask):
    """(midpoint, arc) of the shortest arc covering the jammed angles, by trying every
    jammed fiber as the arc's start (CCW) -- independent of the library's gap search."""
    sel = [a % (2 * math.pi) for a, m in zip(angles, mask) if m]
    best = None
    for start in sel:
        arc = max((a - start) % (2 * math.pi) for a in sel)
        if best is None or arc < best[1] - 1e-12:
            best = (start + arc / 2.0, arc)
    return best


def ang_diff(a, b):
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


# --------------------------------------------------------------------------- the k -> inf limit
def test_stiff_fibers_bend_toward_the_covering_arc_midpoint_for_every_pattern_of_8_fibers():
    for mask in ALL_PATTERNS:
        st_ = solve_segment(SEG, OGDEN, np.where(mask, 1e9, 0.0), 10e3)
        if not mask.any():
            assert st_.mode == Mode.EXTEND
            continue
        mid, arc = covering_arc(SEG.fiber_angles, mask)
        if arc >= math.pi - 1e-9:        # opposite, all, three at 120 deg: no bend
            assert st_.bend_angle <= 1e-6, mask
            continue
        assert st_.mode == Mode.BEND, mask
        assert ang_diff(st_.direction, mid) <= 1e-6, (mask, st_.direction, mid)


def test_stiff_taut_fibers_keep_their_length():
    for mask in ALL_PATTERNS[1:]:
        st_ = solve_segment(SEG, OGDEN, np.where(mask, 1e9, 0.0), 10e3)
        # a taut fiber at 1e9 N/m stretches by T / k: micrometres at most
        assert np.all(np.abs(st_.fiber_extension[st_.taut]) <= 1e-8)
        assert np.all(st_.fiber_extension[mask & ~st_.taut] <= 1e-12)


def test_inextensible_single_fiber_bends_four_thirds_of_the_paper_rule_at_small_strain():
    # Linearised wall n = K (lam - 1), K = 3 mu0 T (dn/dlam at 1, eqs 26-27), fiber at r = R:
    # constraint a - 1 = R beta, force 2 pi R K (a-1) + T_f = P pi R^2, moment T_f = pi K R^2 beta
    # => beta = P / (3 K), T_f = P pi R^2 / 3; the paper's rule gives kappa = P / (4 K).
    seg = SegmentParams(fiber_radius=SEG.inner_radius)
    P = 1.0                               # Pa: strains ~1e-5, linear to ~1e-5
    K = 3.0 * OGDEN.shear_modulus * seg.wall_thickness
    mask = np.zeros(8, bool)
    mask[0] = True
    st_ = solve_segment(seg, OGDEN, np.where(mask, 1e9, 0.0), P)
    assert st_.curvature == pytest.approx(P / (3.0 * K), rel=1e-4)
    assert st_.fiber_tension[0] == pytest.approx(P * math.pi * seg.inner_radius ** 2 / 3.0, rel=1e-4)
    lam = float(stretch_from_pressure(P, OGDEN, seg.inner_radius, seg.wall_thickness))
    kappa_paper = (lam - 1.0) / (seg.fiber_radius * (lam + 1.0))        # eq 29
    assert st_.curvature / kappa_paper == pytest.approx(4.0 / 3.0, rel=1e-4)


@pytest.mark.parametrize("half_angle_deg", [22.5, 45.0, 67.5])
def test_inextensible_pair_bends_2c_1_plus_c_over_2c2_plus_1_of_the_paper_rule(half_angle_deg):
    # pair at +-delta, c = cos delta, r = R: beta = P / (K (2 c + 1 / c)); paper P / (2 K (1 + c))
    seg = SegmentParams(fiber_radius=SEG.inner_radius)
    d = math.radians(half_angle_deg)
    c = math.cos(d)
    j = int(round(half_angle_deg / 22.5))
    mask = np.zeros(8, bool)
    mask[0] = True
    mask[j] = True                                   # fibers 0 and j x 45 deg: delta = j x 22.5 deg
    P = 1.0
    K = 3.0 * OGDEN.shear_modulus * seg.wall_thickness
    st_ = solve_segment(seg, OGDEN, np.where(mask, 1e9, 0.0), P)
    assert st_.curvature == pytest.approx(P / (K * (2 * c + 1 / c)), rel=2e-4)
    assert st_.curvature / (P / (2 * K * (1 + c))) == pytest.approx(2 * c * (1 + c) / (2 * c * c + 1), rel=2e-4)


def test_finite_stiffness_single_fiber_matches_the_linear_closed_form():
    # with T_f = k L (a - 1 - R beta): beta = P / (K (3 + 2 pi R K / (k L)))
    seg = SegmentParams(fiber_radius=SEG.inner_radius)
    k = 155.5                                        # N/m, a 70% N8 fiber at 10 kPa (Note S2)
    P = 1.0
    K = 3.0 * OGDEN.shear_modulus * seg.wall_thickness
    mask = np.zeros(8, bool)
    mask[2] = True
    st_ = solve_segment(seg, OGDEN, np.where(mask, k, 0.0), P)
    expected = P / (K * (3.0 + 2.0 * math.pi * seg.inner_radius * K / (k * seg.length)))
    assert st_.curvature == pytest.approx(expected, rel=1e-4)
    assert st_.direction == pytest.approx(math.pi / 2, abs=1e-12)


# --------------------------------------------------------------------------- residuals
def _line_force_here(lam):
    """Eqs 26-27 per generator, written independently: T sum mu_p (lam^(a-1) - lam^(-a/2-1))."""
    out = 0.0
    for m, a in zip(OGDEN.mu, OGDEN.alphas):
        out += m * (math.expm1((a - 1) * math.log1p(lam - 1)) - math.expm1((-a / 2 - 1) * math.log1p(lam - 1)))
    return SEG.wall_thickness * out


def _quad_residuals(seg, st_, P):
    R, r = seg.inner_radius, seg.fiber_radius
    e0, kb = st_.strain, st_.stretch * st_.curvature
    c, s = math.cos(st_.direction), math.sin(st_.direction)

    def strain(th):
        return e0 - R * kb * (c * math.cos(th) + s * math.sin(th))

    def n(th):
        e = strain(th)
        out = 0.0
        for m, al in zip(OGDEN.mu, OGDEN.alphas):
            out += m * (math.expm1((al - 1) * math.log1p(e)) - math.expm1((-al / 2 - 1) * math.log1p(e)))
        return seg.wall_thickness * out

    opts = dict(epsabs=0.0, epsrel=1e-13, limit=200)
    F = quad(lambda t: n(t) * R, 0, 2 * math.pi, **opts)[0]
    Fa = quad(lambda t: abs(n(t)) * R, 0, 2 * math.pi, **opts)[0]
    Mx = quad(lambda t: n(t) * R * R * math.cos(t), 0, 2 * math.pi, **opts)[0]
    My = quad(lambda t: n(t) * R * R * math.sin(t), 0, 2 * math.pi, **opts)[0]
    ang = np.asarray(seg.fiber_angles)
    Tj = st_.fiber_tension
    # the tension the solver reports must be the spring law at its own fiber stretch
    e_j = e0 - r * kb * (c * np.cos(ang) + s * np.sin(ang))
    assert np.allclose(Tj, st_.fiber_stiffness * seg.length * np.maximum(e_j, 0.0), rtol=1e-9, atol=1e-300)
    load = P * math.pi * R * R
    force = F + Tj.sum() - load
    mx = Mx + r * float(Tj @ np.cos(ang))
    my = My + r * float(Tj @ np.sin(ang))
    # Relative to the loads, and at least to the load at the model's pressure floor (1e-6 Pa, below
    # which it returns the rest state: near the subnormals no relative precision is left).
    fs = max(load + Fa + Tj.sum(), 1e-6 * math.pi * R * R)
    ms = R * Fa + r * Tj.sum()
    return (abs(force) / fs if fs else abs(force)), (math.hypot(mx, my) / ms if ms else math.hypot(mx, my))


@pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")   # quad at rounding-level loads
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mask=st.lists(st.booleans(), min_size=8, max_size=8),
       pressure=st.floats(0.0, PRESSURE_MAX, allow_subnormal=False),
       vacuum=st.lists(st.floats(0.0, 0.99 * E, exclude_min=True, allow_subnormal=False), min_size=8, max_size=8))
@example(mask=[False] * 8, pressure=2.2250738585072014e-308, vacuum=[1.0] * 8)   # found by hypothesis: the
@example(mask=[False] * 8, pressure=1.192092896e-07, vacuum=[1.0] * 8)            # smallest normal, tiny loads
@example(mask=[True] + [False] * 7, pressure=1e-12, vacuum=[1e4] * 8)
def test_equilibrium_residuals_are_below_1e9_relative(mask, pressure, vacuum):
    mask = np.array(mask, dtype=bool)
    st_ = segment_equilibrium(SEG, OGDEN, FIBER, mask, np.array(vacuum), pressure)
    assert st_.residual <= 1e-9
    f_rel, m_rel = _quad_residuals(SEG, st_, pressure)
    assert f_rel <= 1e-9 and m_rel <= 1e-9, (f_rel, m_rel, st_)
    r = equilibrium_residuals(SEG, OGDEN, st_.fiber_stiffness, pressure, st_.strain, st_.curvature,
                              st_.direction)
    assert r.relative <= 1e-9
    for v in (st_.stretch, st_.curvature, st_.bend_angle, *st_.fiber_tension, *st_.fiber_stretch):
        assert math.isfinite(v)
    assert (st_.fiber_tension >= 0.0).all()
    assert not st_.taut[~mask].any()                   # free fibers carry nothing


def test_no_fiber_jammed_extends_by_the_free_stretch_of_eq_28():
    for P in (0.0, 1.0, 5e3, 10e3, PRESSURE_MAX):
        st_ = segment_equilibrium(SEG, OGDEN, FIBER, np.zeros(8, bool), 10e3, P)
        lam = float(stretch_from_pressure(P, OGDEN, SEG.inner_radius, SEG.wall_thickness))
        assert st_.mode == Mode.EXTEND
        assert st_.stretch == pytest.approx(lam, rel=1e-13)
        assert st_.bend_angle == 0.0


def test_wall_line_force_is_eq_28_times_half_the_radius():
    lam = np.linspace(1.0, 4.0, 31)
    from jam_model import pressure_from_stretch

    expected = 0.5 * SEG.inner_radius * pressure_from_stretch(lam, OGDEN, SEG.inner_radius, SEG.wall_thickness)
    assert np.allclose(wall_line_force(lam, OGDEN, SEG.wall_thickness), expected, rtol=1e-12, atol=1e-12)


def test_stiffer_fiber_of_a_pair_pulls_the_bend_toward_itself():
    mask = np.zeros(8, bool)
    mask[:2] = True                                          # fibers at 0 and 45 deg
    even = segment_equilibrium(SEG, OGDEN, FIBER, mask, 10e3, 10e3)
    graded = segment_equilibrium(SEG, OGDEN, FIBER, mask, np.array([60e3, 10e3, 0, 0, 0, 0, 0, 0]), 10e3)
    assert even.direction == pytest.approx(math.pi / 8, abs=1e-12)
    assert 0.0 < graded.direction < math.pi / 8 - math.radians(3)


def test_refusals_name_the_reason():
    P_max = limit_point(OGDEN, SEG.inner_radius, SEG.wall_thickness)[1]
    with pytest.raises(ModelError, match="limit point"):
        segment_equilibrium(SEG, OGDEN, FIBER, np.ones(8, bool), 10e3, P_max)
    with pytest.raises(ModelError, match=">= 0 N/m"):
        solve_segment(SEG, OGDEN, -np.ones(8), 1e3)
    with pytest.raises(ModelError, match="one entry per fiber"):
        solve_segment(SEG, OGDEN, np.ones(3), 1e3)
    with pytest.raises(ModelError, match="finite"):
        solve_segment(SEG, OGDEN, np.full(8, np.nan), 1e3)
    with pytest.raises(ModelError, match="vacuum"):
        segment_equilibrium(SEG, OGDEN, FIBER, np.ones(8, bool), E, 1e3)


def test_equilibrium_chain_composes_the_segment_arcs():
    segs = [SegmentParams(name="seg0", fiber_angles=(0, math.pi / 2, math.pi, 3 * math.pi / 2)),
            SegmentParams(name="seg1", fiber_angles=(0, math.pi / 2, math.pi, 3 * math.pi / 2))]
    pats = [np.array([1, 0, 0, 0], bool), np.array([0, 1, 0, 0], bool)]
    pose, states = equilibrium_chain(segs, pats, [8e3, 6e3], [10e3, np.array([0, 30e3, 0, 0.0])], OGDEN, FIBER)
    T = np.eye(4)
    for s in states:
        T = T @ arc_transform(s.curvature, s.direction, s.arc_length)
    assert np.allclose(pose.tip, T, atol=1e-14)
    assert np.allclose(pose.centreline[-1], T[:3, 3], atol=1e-14)
    assert states[1].direction == pytest.approx(math.pi / 2, abs=1e-12)


def test_taut_fiber_stiffness_is_the_jammed_stiffness_at_each_vacuum_and_zero_when_free():
    from jam_model.fiber import fiber_stiffness

    k = taut_fiber_stiffness(FIBER, np.array([1, 0, 1], bool), np.array([10e3, 40e3, 40e3]))
    assert k[1] == 0.0
    assert k[0] == pytest.approx(fiber_stiffness(FIBER, vacuum_pa=10e3).jammed, rel=1e-15)
    assert k[2] == pytest.approx(fiber_stiffness(FIBER, vacuum_pa=40e3).jammed, rel=1e-15)


# --------------------------------------------------------------------------- slip
def test_slip_tension_is_eq_17_times_the_share_of_one_interface():
    # Table S2 closed forms: N = 8, z = 7; eq 12's chain carries k_pm k_pp / (2 z k_pp + k_pm)
    # per interface per unit extension; the whole fiber k_j = z k_int + k_m.
    dp = 10e3
    G = E / 3.0
    t = 1e-3 * (1 - dp / E)
    k_pp = 0.15 * G * 48e-6 / (2 * t)
    k_pm = 0.15 * G * 72e-6 / t
    k_m = E * 25e-6 / 0.12
    z = 7
    k_int = k_pm * k_pp / (2 * z * k_pp + k_pm)
    F = 1.52 * dp * 48e-6                                  # eq 17
    assert float(slip_tension(FIBER, dp)) == pytest.approx(F * (z + k_m / k_int), rel=1e-12)
    assert float(slip_tension(FIBER, dp)) == pytest.approx(5.737, abs=1e-3)
    assert float(slip_tension(FIBER, 2e3)) == pytest.approx(1.161, abs=1e-3)


def test_single_fibril_fibers_never_slip():
    one = FiberParams(n_fibrils=1)
    assert math.isinf(float(slip_tension(one, 10e3)))
    loads = fiber_loads(one, np.array([True]), 10e3, np.array([100.0]))
    assert loads.usage[0] == 0.0 and slip_reason(loads, 0.1) is None


def test_slip_reason_names_the_fiber_its_tension_and_the_margin():
    T = float(slip_tension(FIBER, 10e3))
    loads = fiber_loads(FIBER, np.array([True, True, False]), 10e3, np.array([0.5 * T, 0.95 * T, 9.0]))
    assert loads.usage[2] == 0.0
    assert slip_reason(loads, 0.1, names=["a", "b", "c"]).startswith("b carries")
    assert slip_reason(loads, 0.01) is None


def test_minimum_safe_vacuum_holds_the_tension_at_one_minus_margin():
    dp = minimum_safe_vacuum(FIBER, 3.0, 0.1)
    assert float(slip_tension(FIBER, dp)) == pytest.approx(3.0 / 0.9, rel=1e-6)


def test_tension_at_10_kpa_is_below_the_slip_tension_at_the_scenes_vacuum():
    mask = np.zeros(8, bool)
    mask[0] = True
    st_ = segment_equilibrium(SEG, OGDEN, FIBER, mask, 10e3, 10e3)
    loads = fiber_loads(FIBER, mask, 10e3, st_.fiber_tension)
    assert 0.0 < loads.usage[0] < 0.5
    assert st_.bend_angle > BEND_TOLERANCE


# --------------------------------------------------------------------------- fiber length
@pytest.mark.parametrize("length", [0.03, 0.06, 0.24, 0.6])
def test_fiber_stiffness_follows_the_segment_length_linear_closed_form(length):
    # A fiber of length l is l / L_ref of Note S2's 120 mm samples in series: k(l) = k_ref L_ref / l, so its
    # rigidity k l is that of the sample and the small-strain closed form
    # beta = P / (K (3 + 2 pi R K / (k_ref L_ref))) holds for every segment length.
    from jam_model.fiber import fiber_stiffness

    seg = SegmentParams(fiber_radius=SEG.inner_radius, length=length)
    P, dp = 1.0, 10e3
    K = 3.0 * OGDEN.shear_modulus * seg.wall_thickness
    rigidity = fiber_stiffness(FIBER, vacuum_pa=dp).jammed * FIBER.L          # N per unit stretch
    mask = np.zeros(8, bool)
    mask[0] = True
    st_ = segment_equilibrium(seg, OGDEN, FIBER, mask, dp, P)
    expected = P / (K * (3.0 + 2.0 * math.pi * seg.inner_radius * K / rigidity))
    assert st_.curvature == pytest.approx(expected, rel=1e-4)
    assert st_.fiber_stiffness[0] == pytest.approx(rigidity / length, rel=1e-14)


@settings(max_examples=25, deadline=None)
@given(length=st.floats(0.01, 1.0), vacuum=st.floats(1e3, 70e3), fiber=st.integers(0, 7))
def test_equilibrium_curvature_does_not_depend_on_the_segment_length(length, vacuum, fiber):
    # Per unit length the potential is int w R dtheta + sum k_j l (lam_j - 1)_+^2 / 2 - P pi R^2 a: with
    # k_j l fixed it does not contain l, so the curvature at 10 kPa is that of the 120 mm segment (as in the
    # kinematic model, whose curvature has no l either).
    mask = np.zeros(8, bool)
    mask[fiber] = True
    ref = segment_equilibrium(SEG, OGDEN, FIBER, mask, vacuum, 10e3)
    got = segment_equilibrium(SegmentParams(length=length), OGDEN, FIBER, mask, vacuum, 10e3)
    assert got.curvature == pytest.approx(ref.curvature, rel=1e-9)
    assert got.fiber_tension[fiber] == pytest.approx(ref.fiber_tension[fiber], rel=1e-8)


# --------------------------------------------------------------------------- convex interval
def _bisect(f, lo, hi):
    """Plain bisection to adjacent floats (f(lo) > 0 >= f(hi) or the reverse)."""
    flo = f(lo) > 0.0
    while True:
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            return mid
        if (f(mid) > 0.0) == flo:
            lo = mid
        else:
            hi = mid


def test_convex_interval_ends_are_the_zeros_of_the_line_force_slope_to_full_precision():
    from jam_model.equilibrium import lam_bounds

    def slope(lam):        # d/dlam of sum mu_p (lam^(a-1) - lam^(-a/2-1)), written here from eq 28
        return sum(m * ((a - 1) * lam ** (a - 2) + (a / 2 + 1) * lam ** (-a / 2 - 2))
                   for m, a in zip(OGDEN.mu, OGDEN.alphas))

    lam_lo, lam_hi = lam_bounds(OGDEN)
    assert lam_hi == pytest.approx(_bisect(slope, 2.0, 10.0), rel=1e-13)
    assert lam_lo == pytest.approx(_bisect(slope, 1e-3, 0.9), rel=1e-12)
    assert lam_hi == pytest.approx(limit_point(OGDEN)[0], rel=1e-13)


# --------------------------------------------------------------------------- unjammed fibers (scene choice)
def test_unjammed_fibers_at_eq_9_match_the_linear_beam_with_every_fiber_a_spring():
    # fiber_model.unjammed: eq9 gives every unjammed fiber eq 9's N k_s + k_m. Linear wall n = K e, fibers at
    # r = R, all taut: 2 pi R K e + sum k_j L (e - b c_j) = P pi R^2 and pi R K b = sum k_j L c_j (e - b c_j),
    # b = R beta, c_j = cos(theta_j): a 2 x 2 linear system solved here.
    from jam_model.fiber import fiber_stiffness

    seg = SegmentParams(fiber_radius=SEG.inner_radius)
    fiber = FiberParams(unjammed="eq9")
    R, L, P = seg.inner_radius, seg.length, 1.0
    K = 3.0 * OGDEN.shear_modulus * seg.wall_thickness
    mask = np.zeros(8, bool)
    mask[0] = True
    k = np.full(8, fiber_stiffness(fiber, vacuum_pa=0.0).unjammed)
    k[0] = fiber_stiffness(fiber, vacuum_pa=10e3).jammed
    c = np.cos(np.asarray(seg.fiber_angles))
    A = np.array([[2 * math.pi * R * K + (k * L).sum(), -(k * L * c).sum()],
                  [-(k * L * c).sum(), math.pi * R * K + (k * L * c * c).sum()]])
    e, b = np.linalg.solve(A, [P * math.pi * R * R, 0.0])
    assert e > b > 0.0                                     # every fiber is taut, as assumed
    st_ = segment_equilibrium(seg, OGDEN, fiber, mask, 10e3, P)
    assert st_.curvature == pytest.approx(b / R, rel=2e-4)
    assert np.all(st_.fiber_stiffness[1:] == pytest.approx(k[1], rel=1e-14))
    free = segment_equilibrium(seg, OGDEN, FIBER, mask, 10e3, P)
    assert free.curvature > 5 * st_.curvature           # the unjammed springs hold the wall back
    with pytest.raises(ModelError, match="FiberParams.unjammed"):
        FiberParams(unjammed="stiff")
