"""Lock lengths: fibers jammed mid-inflation, in the kinematic rule and the equilibrium model.

Expected values come from closed forms (docs/model.md, "Lock lengths"), from the paper's rule as
the kinematics module computes it without locks (lock stretch 1), from an independent linear
program (scipy's HiGHS on a polygon of the wall constraint), from solving the tendon equations
of the taut fibers with scipy.optimize.least_squares, and from the linearised beam.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import least_squares, linprog

from jam_model import OgdenParams, SegmentParams, forward_kinematics, segment_state, stretch_from_pressure
from jam_model.equilibrium import equilibrium_chain, equilibrium_residuals, segment_equilibrium, solve_segment
from jam_model.kinematics import Mode, classify_patterns, curvature_and_arc_length, fiber_stretches
from jam_model.lock_kinematics import locked_section, section_scalar

OG = OgdenParams()
SEG = SegmentParams()                     # 8 fibers at j x 45 deg, r = 12.5 mm, L = 120 mm
ANGLES = np.array(SEG.fiber_angles)
NX, NY = np.cos(ANGLES), np.sin(ANGLES)
R_F, L0 = SEG.fiber_radius, SEG.length
ALL_PATTERNS = np.array([[(c >> j) & 1 for j in range(8)] for c in range(256)], dtype=bool)
SET = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def lam_of(p):
    return float(stretch_from_pressure(p, OG, SEG.inner_radius, SEG.wall_thickness))


def pat(*on):
    m = np.zeros(8, dtype=bool)
    m[list(on)] = True
    return m


def ang_diff(a, b):
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


def locks_of(mask, values):
    return np.where(mask, values, math.inf)


# --------------------------------------------------------------------------- lock stretch 1: today's results
patterns = st.lists(st.booleans(), min_size=8, max_size=8).map(lambda b: np.array(b, dtype=bool))
pressure = st.floats(0.0, 15e3, allow_subnormal=False)
free_values = st.lists(st.floats(0.01, 10.0), min_size=8, max_size=8).map(np.array)


@SET
@given(pats=st.lists(patterns, min_size=1, max_size=3), data=st.data(), free=free_values)
def test_lock_stretch_1_everywhere_gives_the_paper_rule_bit_for_bit(pats, data, free):
    """Chains of 1-3 segments, random patterns and pressures: lock stretch 1 (and any value for the
    free fibers, which do not lock) gives every output of the rule without locks, bit for bit."""
    segs = [SegmentParams(name=f"s{i}") for i in range(len(pats))]
    P = np.array([data.draw(pressure) for _ in pats])
    ref = forward_kinematics(segs, pats, P, OG, samples_per_segment=4)
    for locks in ([np.ones(8)] * len(pats), [np.where(m, 1.0, free) for m in pats], [None] * len(pats)):
        got = forward_kinematics(segs, pats, P, OG, samples_per_segment=4, lock_stretch=locks)
        for f in ("tips", "centreline", "stretch", "curvature", "direction", "bend_angle", "arc_length", "mode",
                  "half_angle"):
            assert np.array_equal(getattr(got, f), getattr(ref, f)), f
    # the batched path (two copies of the chain) too
    batch = forward_kinematics(segs, [np.stack([m, m]) for m in pats], np.stack([P, P]), OG, samples_per_segment=4,
                               lock_stretch=[np.ones((2, 8))] * len(pats))
    plain = forward_kinematics(segs, [np.stack([m, m]) for m in pats], np.stack([P, P]), OG, samples_per_segment=4)
    assert np.array_equal(batch.tips, plain.tips) and np.array_equal(batch.mode, plain.mode)
    for m, p in zip(pats, P):
        assert segment_state(SEG, OG, m, p, lock_stretch=np.where(m, 1.0, free)) == segment_state(SEG, OG, m, p)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mask=patterns, p=pressure, vacuum=st.floats(100.0, 40e3), free=free_values)
def test_lock_stretch_1_everywhere_gives_the_equilibrium_model_bit_for_bit(mask, p, vacuum, free):
    ref = segment_equilibrium(SEG, OG, None, mask, vacuum, p)
    for locks in (np.ones(8), np.where(mask, 1.0, free)):
        got = segment_equilibrium(SEG, OG, None, mask, vacuum, p, lock_stretch=locks)
        for f in ("stretch", "strain", "curvature", "direction", "bend_angle", "arc_length", "fiber_stretch",
                  "fiber_tension", "taut", "iterations"):
            assert np.array_equal(getattr(got, f), getattr(ref, f)), f
    k = np.where(mask, 150.0, 0.0)
    assert solve_segment(SEG, OG, k, p, np.ones(8)).curvature == solve_segment(SEG, OG, k, p).curvature


@pytest.mark.parametrize("lam", [1.0 + 1e-9, 1.001, 1.3291, 2.0, 4.0])
def test_the_general_rule_at_lock_stretch_1_is_the_papers_for_all_256_patterns(lam):
    """The lock rule itself (not the dispatch to the paper's code) at lock stretch 1 against the
    paper's rule: covering-arc midpoint, eq 29 with the half-angle, LOCKED for arcs of pi or more."""
    mode, phi, delta = classify_patterns(SEG.fiber_angles, ALL_PATTERNS)
    kappa, s = curvature_and_arc_length(lam, mode, delta, L0, R_F)
    sec = locked_section(lam, locks_of(ALL_PATTERNS, 1.0), ANGLES)
    assert np.array_equal(sec.mode, mode)
    assert np.allclose(sec.bend / (R_F * sec.stretch), kappa, rtol=1e-12, atol=1e-12)
    assert np.allclose(sec.stretch * L0, s, rtol=1e-13, atol=0.0)
    bend = mode == Mode.BEND
    phi_l = np.arctan2(sec.bend_y, sec.bend_x)
    assert max(ang_diff(a, b) for a, b in zip(phi_l[bend], phi[bend])) <= 1e-12


def test_locks_a_hair_above_1_give_the_paper_rule_to_rounding_continuity():
    for mask in ALL_PATTERNS[1:]:
        ref = forward_kinematics([SEG], [mask], np.array([10e3]), OG, samples_per_segment=0)
        got = forward_kinematics([SEG], [mask], np.array([10e3]), OG, samples_per_segment=0,
                                 lock_stretch=[np.full(8, 1.0 + 1e-13)])
        assert np.abs(got.tips - ref.tips).max() <= 1e-12, mask


# --------------------------------------------------------------------------- closed forms
@pytest.mark.parametrize("p", [2e3, 10e3, 15e3])
@pytest.mark.parametrize("j", [0, 3, 5])
def test_single_fiber_locked_at_lam_l_closed_form(p, j):
    """One taut fiber at lam_L, the opposite generator at lam: a = (lam + lam_L) / 2,
    kappa = (lam - lam_L) / (r (lam + lam_L)), bend angle L (lam - lam_L) / (2 r), toward the fiber."""
    lam = lam_of(p)
    for lock in (0.9, 1.0 + 0.3 * (lam - 1.0), 1.0 + 0.9 * (lam - 1.0)):
        st_ = segment_state(SEG, OG, pat(j), p, lock_stretch=np.full(8, lock))
        assert st_.mode == Mode.BEND
        assert st_.curvature == pytest.approx((lam - lock) / (R_F * (lam + lock)), rel=1e-13)
        assert st_.arc_length == pytest.approx(0.5 * (lam + lock) * L0, rel=1e-14)
        assert st_.bend_angle == pytest.approx(L0 * (lam - lock) / (2 * R_F), rel=1e-13)
        assert ang_diff(st_.direction, ANGLES[j]) <= 1e-14
        assert fiber_stretches(SEG, st_.curvature, st_.direction, st_.arc_length)[j] == pytest.approx(lock, rel=1e-14)


@pytest.mark.parametrize("k", [1, 2, 3])
def test_symmetric_pair_locked_at_lam_l_closed_form(k):
    """Fibers 0 and k (half-angle delta = k x 22.5 deg) both at lam_L: the design note's
    kappa = (lam - lam_L) / (r (lam_L + lam cos delta)), toward the pair's midpoint."""
    lam = lam_of(10e3)
    c = math.cos(k * math.pi / 8)
    for lock in (0.95, 1.1, 1.25):
        st_ = segment_state(SEG, OG, pat(0, k), 10e3, lock_stretch=np.full(8, lock))
        assert st_.curvature == pytest.approx((lam - lock) / (R_F * (lock + lam * c)), rel=1e-12)
        assert ang_diff(st_.direction, k * math.pi / 8) <= 1e-12


@pytest.mark.parametrize("fibers", [(2,), (0, 1), (6, 7, 0), (0, 4), (0, 3, 5)])
@pytest.mark.parametrize("p", [3e3, 10e3, 15e3])
def test_fibers_locked_at_the_free_stretch_of_the_final_pressure_do_not_bend_the_segment(fibers, p):
    """Jammed while the segment extended freely at the final pressure's free stretch: the segment
    extends straight to lam L, in the kinematic rule and in the equilibrium model."""
    lam = lam_of(p)
    st_ = segment_state(SEG, OG, pat(*fibers), p, lock_stretch=np.full(8, lam))
    assert st_.mode == Mode.EXTEND and st_.curvature == 0.0 and st_.arc_length == lam * L0
    eq = segment_equilibrium(SEG, OG, None, pat(*fibers), 10e3, p, lock_stretch=np.full(8, lam))
    assert eq.bend_angle <= 1e-12 and eq.stretch == pytest.approx(lam, rel=1e-12)
    assert (eq.fiber_tension <= 1e-9).all()


def _tendons(lam, locks, j, k):
    """Independent: two taut fibers at their lock lengths and the generator opposite the bend at the
    free stretch, s (1 - kappa r cos(theta_i - phi)) = lam_L,i L, s (1 + kappa r) = lam L, by
    least squares in (s, kappa, phi) from the midpoint."""
    def res(x):
        s, kap, phi = x
        return [s * (1 - kap * R_F * math.cos(ANGLES[j] - phi)) / L0 - locks[0],
                s * (1 - kap * R_F * math.cos(ANGLES[k] - phi)) / L0 - locks[1],
                s * (1 + kap * R_F) / L0 - lam]
    mid = math.atan2(NY[j] + NY[k], NX[j] + NX[k])
    sol = least_squares(res, [L0 * lam, 10.0, mid], xtol=1e-15, ftol=1e-15, gtol=1e-15)
    return sol.x


@pytest.mark.parametrize("j", range(8))
def test_two_adjacent_fibers_locked_apart_point_between_them_closer_to_the_shorter(j):
    k = (j + 1) % 8
    lam = lam_of(12e3)
    for short, long_ in ((1.0, 1.04), (1.02, 1.0), (0.97, 1.01)):
        st_ = segment_state(SEG, OG, pat(j, k), 12e3, lock_stretch=np.where(np.arange(8) == j, short, long_))
        s, kap, phi = _tendons(lam, (short, long_), j, k)
        assert st_.curvature == pytest.approx(kap, rel=1e-10)
        assert st_.arc_length == pytest.approx(s, rel=1e-12)
        assert ang_diff(st_.direction, phi) <= 1e-10
        # between the two, nearer to the one locked shorter
        dj, dk = ang_diff(st_.direction, ANGLES[j]), ang_diff(st_.direction, ANGLES[k])
        assert dj + dk == pytest.approx(math.pi / 4, abs=1e-12)
        assert (dj < dk) == (short < long_)


def _lp_extension(lam, locks, sides=4096):
    """Independent: the largest centreline stretch a with a + |c| <= lam (|c| on a polygon of
    ``sides`` sides, inscribed, so a >= the exact value by at most |c| (1 - cos(pi/sides)) /
    cos(pi/sides)) and a - c . n_j <= lam_L,j, by HiGHS."""
    t = np.arange(sides) * 2 * math.pi / sides
    A = [np.column_stack([np.ones(sides), np.cos(t), np.sin(t)])]
    b = [np.full(sides, lam)]
    held = np.isfinite(locks)
    A.append(np.column_stack([np.ones(held.sum()), -NX[held], -NY[held]]))
    b.append(locks[held])
    r = linprog([-1.0, 0.0, 0.0], A_ub=np.vstack(A), b_ub=np.concatenate(b), bounds=[(None, None)] * 3,
                method="highs")
    assert r.status == 0
    return r.x[0]


@SET
@given(mask=patterns.filter(lambda m: m.any()), lam=st.floats(1.0, 4.0),
       locks=st.lists(st.floats(0.7, 3.0), min_size=8, max_size=8).map(np.array))
def test_the_lock_rule_is_the_largest_extension_the_fibers_allow(mask, lam, locks):
    """Against an independent LP: the same extension; the state satisfies every constraint."""
    L = locks_of(mask, locks)
    sec = locked_section(lam, L, ANGLES)
    a, cx, cy = float(sec.stretch), float(sec.bend_x), float(sec.bend_y)
    assert a + math.hypot(cx, cy) <= lam * (1 + 1e-12)
    assert (a - cx * NX[mask] - cy * NY[mask] <= L[mask] + 1e-12).all()
    assert a == pytest.approx(_lp_extension(lam, L), abs=1e-6)
    # the scalar path and the vectorized one agree
    m2, a2, cx2, cy2 = section_scalar(lam, L.tolist(), NX.tolist(), NY.tolist())
    assert m2 == int(sec.mode) and abs(a2 - a) <= 1e-14 and abs(cx2 - cx) <= 1e-12 and abs(cy2 - cy) <= 1e-12


def test_fibers_covering_pi_locked_apart_hold_the_segment_with_no_free_stretch():
    """Opposite fibers at 1.0 and 1.1 (free stretch beyond both): both taut, bent toward the
    shorter one, a = (1.0 + 1.1) / 2, |c| = 0.05 (the tendon closed form of an opposite pair)."""
    sec = locked_section(2.0, locks_of(pat(0, 4), np.where(np.arange(8) == 0, 1.0, 1.1)), ANGLES)
    assert int(sec.mode) == Mode.BEND
    assert float(sec.stretch) == pytest.approx(1.05, rel=1e-14)
    assert float(sec.bend_x) == pytest.approx(0.05, rel=1e-12) and abs(float(sec.bend_y)) <= 1e-15
    # equal locks covering pi: LOCKED, straight at the lock (the paper's LOCKED at lam_L = 1)
    for fibers in ((0, 4), (0, 3, 5), tuple(range(8))):
        sec = locked_section(2.0, locks_of(pat(*fibers), 1.2), ANGLES)
        assert int(sec.mode) == Mode.LOCKED and float(sec.bend) == 0.0
        assert float(sec.stretch) == pytest.approx(1.2, rel=1e-14)


# --------------------------------------------------------------------------- continuity, monotonicity
def test_single_fiber_bend_falls_continuously_and_monotonically_with_its_lock_stretch():
    lam = lam_of(10e3)
    locks = np.linspace(0.8, lam + 0.1, 2001)
    bends = np.array([segment_state(SEG, OG, pat(0), 10e3, lock_stretch=np.full(8, v)).bend_angle for v in locks])
    assert (np.diff(bends) <= 0.0).all()
    assert np.abs(np.diff(bends)).max() <= L0 * (locks[1] - locks[0]) / (2 * R_F) * (1 + 1e-9)   # Lipschitz
    assert bends[-1] == 0.0


def test_pair_direction_and_bend_move_continuously_and_monotonically_with_one_lock_stretch():
    """Fiber 0 at rest, fiber 1 locked later (longer): the direction moves from the midpoint (22.5
    deg) to fiber 0, and the bend does not grow, continuously."""
    lam = lam_of(10e3)
    locks = np.linspace(1.0, lam, 4001)
    states = [segment_state(SEG, OG, pat(0, 1), 10e3, lock_stretch=np.array([1.0, v] + [1.0] * 6)) for v in locks]
    phi = np.array([s.direction for s in states])
    bend = np.array([s.bend_angle for s in states])
    assert phi[0] == pytest.approx(math.pi / 8, abs=1e-12) and phi[-1] == 0.0
    assert (np.diff(phi) <= 1e-15).all() and (np.diff(bend) <= 1e-15).all()
    assert np.abs(np.diff(phi)).max() <= 0.01 and np.abs(np.diff(bend)).max() <= 0.01


def test_equilibrium_bend_falls_monotonically_with_the_lock_stretch():
    lam = lam_of(10e3)
    bends = [segment_equilibrium(SEG, OG, None, pat(2), 10e3, 10e3, lock_stretch=np.full(8, v)).bend_angle
             for v in np.linspace(0.9, lam, 41)]
    assert (np.diff(bends) < 0.0).all()
    assert bends[-1] <= 1e-12


# --------------------------------------------------------------------------- equilibrium closed form, residuals
@pytest.mark.parametrize("f", [-0.5, 0.0, 0.25, 0.5, 0.9, 1.0])
def test_equilibrium_single_stiff_fiber_locked_mid_inflation_linear_closed_form(f):
    """Linearised wall n = K (lam - 1), K = 3 mu0 T, fiber at r = R locked at strain e_L: constraint
    a - 1 - R beta = e_L, force 2 pi R K (a - 1) + T = P pi R^2, moment T = pi K R^2 beta, so
    beta = P / (3 K) - 2 e_L / (3 R); with e_L = f times the free strain P R / (2 K), (1 - f) P / (3 K)."""
    seg = SegmentParams(fiber_radius=SEG.inner_radius)
    P = 1.0
    K = 3.0 * OG.shear_modulus * seg.wall_thickness
    e_lock = f * P * seg.inner_radius / (2 * K)
    st_ = solve_segment(seg, OG, np.where(pat(0), 1e9, 0.0), P, np.full(8, 1.0 + e_lock))
    assert st_.curvature == pytest.approx((1 - f) * P / (3 * K), abs=1e-4 * P / (3 * K))
    if f < 1:
        assert st_.fiber_tension[0] == pytest.approx(math.pi * K * seg.inner_radius ** 2 * (1 - f) * P / (3 * K),
                                                     rel=1e-3)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mask=patterns, p=st.floats(100.0, 15e3), vacuum=st.floats(100.0, 40e3),
       locks=st.lists(st.floats(0.9, 1.4), min_size=8, max_size=8).map(np.array))
def test_equilibrium_with_locks_balances_and_pulls_only_past_the_lock(mask, p, vacuum, locks):
    st_ = segment_equilibrium(SEG, OG, None, mask, vacuum, p, lock_stretch=locks)
    assert st_.residual <= 1e-9
    r = equilibrium_residuals(SEG, OG, st_.fiber_stiffness, p, st_.strain, st_.curvature, st_.direction,
                              lock_stretch=np.where(mask, locks, 1.0))
    assert r.relative <= 1e-9
    # the spring law written here: T_j = k_j L max(lam_j - lam_L,j, 0) at the reported fiber stretch
    expected = st_.fiber_stiffness * L0 * np.maximum(st_.fiber_stretch - np.where(mask, locks, 1.0), 0.0)
    assert np.allclose(st_.fiber_tension, expected, rtol=1e-9, atol=1e-12)
    assert not st_.taut[~mask].any()


def test_chains_take_one_lock_array_per_segment():
    segs = [SegmentParams(name="a"), SegmentParams(name="b")]
    pats = [pat(0), pat(2, 3)]
    locks = [np.full(8, 1.05), np.array([1.0] * 2 + [1.02, 1.08] + [1.0] * 4)]
    pose = forward_kinematics(segs, pats, np.array([8e3, 9e3]), OG, samples_per_segment=0, lock_stretch=locks)
    for i, seg in enumerate(segs):
        st_ = segment_state(seg, OG, pats[i], [8e3, 9e3][i], lock_stretch=locks[i])
        assert pose.curvature[i] == pytest.approx(st_.curvature, rel=1e-14)
        assert pose.direction[i] == pytest.approx(st_.direction, abs=1e-14)
    eq_pose, states = equilibrium_chain(segs, pats, np.array([8e3, 9e3]), [10e3, 10e3], OG, samples_per_segment=0,
                                        lock_stretch=locks)
    for i, seg in enumerate(segs):
        single = segment_equilibrium(seg, OG, None, pats[i], 10e3, [8e3, 9e3][i], lock_stretch=locks[i])
        assert states[i].curvature == single.curvature


@pytest.mark.parametrize("bad", [np.ones(7), np.full(8, np.nan), np.full(8, -1.0), np.zeros(8)])
def test_bad_lock_stretches_are_refused_with_the_reason(bad):
    from jam_model import ModelError

    with pytest.raises(ModelError, match="lock_stretch|lock stretch"):
        segment_state(SEG, OG, pat(0, 1), 5e3, lock_stretch=bad)
    with pytest.raises(ModelError, match="lock_stretch|lock stretch"):
        segment_equilibrium(SEG, OG, None, pat(0, 1), 10e3, 5e3, lock_stretch=bad)
