"""Note S2: jamming-fiber stiffness, slip, force-displacement and its inverse."""

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from jam_model import FiberParams, FiberStiffness, ModelError, fiber_force, fiber_stiffness, vacuum_for_stiffness
from jam_model.fiber import _eq10, _eq10_printed, _eq12, jammed_stiffness

P = FiberParams()


def test_defaults_are_table_s2():
    assert (P.E, P.nu, P.L, P.t0) == (82e3, 0.5, 0.120, 1e-3)
    assert (P.A_c, P.A_m, P.A_pp, P.A_ps, P.A_pm) == (1e-6, 25e-6, 48e-6, 48e-6, 72e-6)
    assert (P.alpha, P.e, P.mu, P.n_fibrils, P.gamma) == (0.15, 0.1, 1.52, 8, 0.7)


def test_k_s_is_the_papers_2_28_at_gamma_0_7():
    st = fiber_stiffness(P)
    assert st.k_s == pytest.approx(2.28, abs=5e-3)
    assert isinstance(st, FiberStiffness)


def test_terms_from_equations_3_to_8():
    dp = 30e3
    st = fiber_stiffness(P, vacuum_pa=dp)
    G = 82e3 / (2 * 1.5)
    t = 1e-3 * (1 - dp / 82e3)
    assert st.thickness == pytest.approx(t, rel=1e-15)
    assert st.k_s == pytest.approx(82e3 * 1e-6 / (0.12 * 0.3), rel=1e-14)
    assert st.k_m == pytest.approx(82e3 * 25e-6 / 0.12, rel=1e-14)
    assert st.k_pp == pytest.approx(0.15 * G * 48e-6 / (2 * t), rel=1e-14)
    assert st.k_ps == pytest.approx(0.15 * G * 0.1 * 48e-6 / t, rel=1e-14)
    assert st.k_pm == pytest.approx(0.15 * G * 72e-6 / t, rel=1e-14)
    assert st.k_pm / st.k_pp == pytest.approx(3.0, rel=1e-14)   # model.md: not ~1
    assert st.unjammed == pytest.approx(8 * st.k_s + st.k_m, rel=1e-15)
    assert st.slip_force == pytest.approx(1.52 * dp * 48e-6, rel=1e-15)


def test_eq10_cancelled_form_equals_printed_form_exactly():
    # exact rational arithmetic: the cancellation of (k_pm + s) is an identity
    rng = np.random.default_rng(0)
    for _ in range(200):
        k_pm, s, k_pp = (Fraction(int(v), int(w)) for v, w in rng.integers(1, 10**6, size=(3, 2)))
        assert _eq10(k_pm, s, k_pp) == _eq10_printed(k_pm, s, k_pp)
    # and the factor really is common: numerator and denominator vanish at k_pm = -s
    k_pm, s, k_pp = Fraction(-3), Fraction(3), Fraction(7)
    num = 2 * k_pm * s ** 2 + 2 * k_pm * s * k_pp + 2 * k_pm ** 2 * s + k_pm ** 2 * k_pp + s ** 2 * k_pp
    den = 2 * k_pm * s + 2 * k_pm * k_pp + k_pm ** 2 + s ** 2 + 2 * s * k_pp
    assert num == 0 and den == 0


def test_eq10_floating_point_agrees_with_printed():
    rng = np.random.default_rng(1)
    x = 10.0 ** rng.uniform(-2, 6, size=(3, 1000))
    np.testing.assert_allclose(_eq10(*x), _eq10_printed(*x), rtol=1e-12)


def test_eq11_corrected_equals_eq12_at_z1_and_is_the_s_to_zero_limit_of_eq10():
    rng = np.random.default_rng(2)
    k_pm, k_pp = 10.0 ** rng.uniform(0, 5, size=(2, 100))
    eq11 = k_pm ** 2 * k_pp / (2 * k_pm * k_pp + k_pm ** 2)
    np.testing.assert_allclose(_eq12(k_pm, k_pp, 1), eq11, rtol=1e-14)
    np.testing.assert_allclose(_eq10(k_pm, 1e-13 * np.minimum(k_pm, k_pp), k_pp), eq11, rtol=1e-9)
    # eq 12 written as printed
    z = 7
    printed12 = k_pm ** 2 * z * k_pp / (2 * k_pm * z * k_pp + k_pm ** 2)
    np.testing.assert_allclose(_eq12(k_pm, k_pp, z), printed12, rtol=1e-14)


def test_eq13_limits_for_equal_shear_stiffness():
    k = 1234.5
    assert _eq12(k, k, 1) == pytest.approx(k / 3, rel=1e-15)
    assert _eq12(k, k, 2) == pytest.approx(2 * k / 5, rel=1e-15)
    assert _eq12(k, k, 10**9) == pytest.approx(k / 2, rel=1e-8)


def test_eq12_tends_to_half_k_pm_plus_k_m_for_equal_shear_terms():
    eq = FiberParams(A_pm=24e-6)                 # k_pm = k_pp (k_pp carries the 1/2)
    st = fiber_stiffness(eq, n_fibrils=1000, vacuum_pa=20e3)
    assert st.k_pm == pytest.approx(st.k_pp, rel=1e-15)
    assert st.jammed == pytest.approx(st.k_pm / 2 + st.k_m, rel=1e-3)
    assert st.jammed < st.k_pm / 2 + st.k_m
    assert st.jammed - st.k_m == pytest.approx(999 / 1999 * st.k_pm, rel=1e-14)


def test_jammed_uses_eq10_for_two_fibrils_and_eq12_otherwise():
    for dp in (0.0, 20e3, 60e3):
        st = fiber_stiffness(P, n_fibrils=2, vacuum_pa=dp)
        s = st.k_s + st.k_ps
        assert st.jammed == pytest.approx(_eq10_printed(st.k_pm, s, st.k_pp) + st.k_m, rel=1e-14)
        assert st.jammed_eq12 == pytest.approx(_eq12(st.k_pm, st.k_pp, 1) + st.k_m, rel=1e-14)
        assert st.jammed > st.jammed_eq12          # eq 10 keeps the fibril springs
        for N in (3, 8, 50):
            st = fiber_stiffness(P, n_fibrils=N, vacuum_pa=dp)
            assert st.jammed == st.jammed_eq12 == pytest.approx(_eq12(st.k_pm, st.k_pp, N - 1) + st.k_m)


def test_single_fibril_has_nothing_to_jam():
    # N = 1: no polyester-polyester interface; eq 12 would give k_m (below unjammed), the
    # library returns the unjammed stiffness and never slips
    for dp in (0.0, 1e3, 60e3):
        st = fiber_stiffness(P, n_fibrils=1, vacuum_pa=dp)
        assert st.jammed_eq12 == pytest.approx(P.E * P.A_m / P.L, rel=1e-14)
        assert st.jammed == st.unjammed == st.post_slip == pytest.approx(st.k_s + st.k_m, rel=1e-15)
        assert st.k_interface == 0.0
    x = np.linspace(0, 0.5, 5)
    np.testing.assert_allclose(fiber_force(P, n_fibrils=1, vacuum_pa=30e3, extension_m=x),
                               fiber_stiffness(P, n_fibrils=1).unjammed * x, rtol=1e-15)


def test_documented_step_between_eq10_and_eq12():
    # eq 10 (N = 2) keeps the fibril springs that eq 12 (N >= 3) drops, so at the Table S2
    # defaults the N = 2 value exceeds the N = 3 value (docs/model.md, known limits)
    assert fiber_stiffness(P, n_fibrils=2).jammed > fiber_stiffness(P, n_fibrils=3).jammed
    assert fiber_stiffness(P, n_fibrils=2).jammed_eq12 < fiber_stiffness(P, n_fibrils=3).jammed_eq12


def bridge(k_pm, s, k_pp):
    """Independent solve of the Fig S1C network: nodes A (pulled, x = 1), X1, X2, B (fixed).
    Springs A-X1 k_pm, X1-B s, A-X2 s, X2-B k_pm, X1-X2 k_pp.  Returns (force, pp force)."""
    K = np.array([[k_pm + s + k_pp, -k_pp], [-k_pp, s + k_pm + k_pp]])
    f = np.array([k_pm * 1.0, s * 1.0])
    u1, u2 = np.linalg.solve(K, f)
    return k_pm * (1 - u1) + s * (1 - u2), k_pp * (u1 - u2)


def test_eq10_is_the_spring_network_and_interface_force():
    for dp in (0.0, 10e3, 40e3, 80e3):
        for g in (0.0, 0.7, 0.99):
            st = fiber_stiffness(P, n_fibrils=2, gamma=g, vacuum_pa=dp)
            F, Fpp = bridge(st.k_pm, st.k_s + st.k_ps, st.k_pp)
            assert st.jammed - st.k_m == pytest.approx(F, rel=1e-12)
            assert st.k_interface == pytest.approx(abs(Fpp), rel=1e-12)
            F0, _ = bridge(st.k_pm, st.k_s + st.k_ps, 0.0)
            assert st.post_slip - st.k_m == pytest.approx(F0, rel=1e-12)


def test_post_slip_is_eq10_without_kpp_not_printed_eq18():
    st = fiber_stiffness(P, vacuum_pa=40e3)
    s = st.k_s + st.k_ps
    assert st.post_slip == pytest.approx(_eq10_printed(st.k_pm, s, 0.0) + st.k_m, rel=1e-14)
    assert st.post_slip == pytest.approx(2 * st.k_pm * s / (st.k_pm + s) + st.k_m, rel=1e-14)
    printed18 = 2 * st.k_pm * s / (2 * s + st.k_pm) + st.k_m
    assert abs(printed18 - st.post_slip) > 1.0      # the discrepancy documented in docs/model.md


def test_vacuum_within_a_tenth_of_a_percent_of_E():
    for frac in (0.999, 0.9999, 1 - 1e-9):
        st = fiber_stiffness(P, vacuum_pa=frac * P.E)
        vals = [st.unjammed, st.jammed, st.post_slip, st.slip_force, st.k_pp, st.k_pm, st.k_interface]
        assert all(math.isfinite(v) and v > 0 for v in vals)
        assert st.thickness == pytest.approx(P.t0 * (1 - frac), rel=1e-6)
    lo = fiber_stiffness(P, vacuum_pa=0.999 * P.E).jammed
    hi = fiber_stiffness(P, vacuum_pa=0.9999 * P.E).jammed
    assert hi > 9 * lo                    # shear terms ~ 1/t


@pytest.mark.parametrize("dp", [82e3, 82e3 * (1 + 1e-12), 1e5, 1e9])
def test_refuses_vacuum_at_or_beyond_E(dp):
    with pytest.raises(ModelError) as exc:
        fiber_stiffness(P, vacuum_pa=dp)
    msg = str(exc.value)
    assert "vacuum_pa" in msg and "% of E" in msg and "82000" in msg


@pytest.mark.parametrize("dp", [-1.0, -40e3, math.nan, math.inf, "40e3", True])
def test_refuses_bad_vacuum(dp):
    with pytest.raises(ModelError, match="vacuum_pa"):
        fiber_stiffness(P, vacuum_pa=dp)


def test_negative_vacuum_message_explains_sign():
    with pytest.raises(ModelError, match="magnitude"):
        fiber_stiffness(P, vacuum_pa=-40e3)


@pytest.mark.parametrize("kw", [{"n_fibrils": 0}, {"n_fibrils": -3}, {"n_fibrils": 2.5}, {"n_fibrils": True},
                                {"n_fibrils": math.nan}, {"gamma": 1.0}, {"gamma": -0.1}, {"gamma": math.nan}])
def test_refuses_bad_n_and_gamma(kw):
    with pytest.raises(ModelError):
        fiber_stiffness(P, vacuum_pa=1e3, **kw)
    with pytest.raises(ModelError):
        FiberParams(**kw)


def test_integral_float_n_accepted():
    assert fiber_stiffness(P, n_fibrils=8.0).jammed == fiber_stiffness(P, n_fibrils=8).jammed


@pytest.mark.parametrize("kw", [{"E": 0}, {"E": -1}, {"L": 0}, {"t0": -1e-3}, {"A_c": 0}, {"A_pp": 0},
                                {"A_pm": 0}, {"alpha": 0}, {"alpha": 1.5}, {"e": 1.1}, {"nu": 0.6},
                                {"nu": -1}, {"mu": -0.1}, {"E": math.inf}])
def test_refuses_bad_params(kw):
    with pytest.raises(ModelError):
        FiberParams(**kw)


def test_params_type_checked():
    with pytest.raises(ModelError):
        fiber_stiffness("params")


def test_up_to_1000_fibrils_finite_and_positive():
    for N in (1, 2, 3, 10, 100, 1000):
        for dp in (0.0, 40e3, 81.9e3):
            st = fiber_stiffness(P, n_fibrils=N, vacuum_pa=dp)
            vals = [st.unjammed, st.jammed, st.post_slip, st.jammed_eq12]
            assert all(math.isfinite(v) and v > 0 for v in vals)


def test_known_limit_weak_gamma_and_n_dependence():
    # docs/model.md: the minimal model predicts almost no dependence on gamma and a weaker
    # N dependence than the +420 % (N 4 -> 10) measured
    a = fiber_stiffness(P, n_fibrils=8, gamma=0.6, vacuum_pa=40e3).jammed
    b = fiber_stiffness(P, n_fibrils=8, gamma=0.7, vacuum_pa=40e3).jammed
    assert a == b                               # eq 12 has no k_s
    k4 = fiber_stiffness(P, n_fibrils=4, gamma=0.6, vacuum_pa=40e3).jammed
    k10 = fiber_stiffness(P, n_fibrils=10, gamma=0.6, vacuum_pa=40e3).jammed
    assert 1.0 < k10 / k4 < 1.5


def test_jammed_stiffness_vectorized_matches_scalar():
    dp = np.linspace(0, 0.999 * P.E, 57).reshape(3, 19)
    for N in (1, 2, 8):
        k = jammed_stiffness(P, dp, n_fibrils=N)
        assert k.shape == (3, 19)
        ref = np.array([fiber_stiffness(P, n_fibrils=N, vacuum_pa=v).jammed for v in dp.ravel()]).reshape(3, 19)
        np.testing.assert_allclose(k, ref, rtol=1e-14)
    with pytest.raises(ModelError):
        jammed_stiffness(P, [0.0, 82e3])
    with pytest.raises(ModelError):
        jammed_stiffness(P, [0.0, -1.0])


# ----------------------------------------------------------------------------- force-displacement
def test_unjammed_force_is_linear():
    x = np.linspace(0, 0.02, 11)
    st = fiber_stiffness(P)
    np.testing.assert_allclose(fiber_force(P, vacuum_pa=0.0, extension_m=x), st.unjammed * x, rtol=1e-15)


def test_jammed_force_bingham_piecewise():
    for N, dp in ((8, 40e3), (8, 5e3), (2, 20e3), (3, 1e3)):
        st = fiber_stiffness(P, n_fibrils=N, vacuum_pa=dp)
        x_slip = st.slip_force / st.k_interface
        x = np.linspace(0, 3 * x_slip, 3001)
        F = fiber_force(P, n_fibrils=N, vacuum_pa=dp, extension_m=x)
        pre = x <= x_slip
        np.testing.assert_allclose(F[pre], st.jammed * x[pre], rtol=1e-14)
        slope_post = np.diff(F[~pre]) / np.diff(x[~pre])
        np.testing.assert_allclose(slope_post, st.post_slip, rtol=1e-8)
        # continuous at slip, and the interface carries exactly the slip force there
        assert fiber_force(P, n_fibrils=N, vacuum_pa=dp, extension_m=x_slip) == pytest.approx(st.jammed * x_slip)
        assert st.k_interface * x_slip == pytest.approx(1.52 * dp * 48e-6, rel=1e-14)


def test_force_shapes_and_validation():
    assert fiber_force(P, vacuum_pa=1e4, extension_m=np.zeros((2, 3))).shape == (2, 3)
    assert np.ndim(fiber_force(P, vacuum_pa=1e4, extension_m=0.001)) == 0
    with pytest.raises(ModelError):
        fiber_force(P, vacuum_pa=1e4, extension_m=-1e-3)
    with pytest.raises(ModelError):
        fiber_force(P, vacuum_pa=1e4, extension_m=[0.0, math.nan])
    with pytest.raises(ModelError):
        fiber_force(P, vacuum_pa=1e4)
    with pytest.raises(ModelError):
        fiber_force(P, vacuum_pa=P.E, extension_m=0.0)


def test_force_at_12mm_is_newtons_for_70_n8_at_40kpa():
    # order of magnitude of Fig 2A (a few N at 12 mm under -40 kPa)
    F = fiber_force(P, vacuum_pa=40e3, extension_m=0.012)
    assert 1.0 < F < 10.0


# ----------------------------------------------------------------------------- inverse
def test_vacuum_for_stiffness_roundtrip():
    for N in (2, 3, 8, 1000):
        for dp in (0.0, 1.0, 10e3, 40e3, 81e3, 0.9999 * P.E):
            k = fiber_stiffness(P, n_fibrils=N, vacuum_pa=dp).jammed
            got = vacuum_for_stiffness(P, k, n_fibrils=N)
            assert got == pytest.approx(dp, abs=1e-9 * P.E)
            assert fiber_stiffness(P, n_fibrils=N, vacuum_pa=got).jammed == pytest.approx(k, rel=1e-9)


def test_vacuum_for_stiffness_refuses_unreachable_targets_with_range():
    k0 = fiber_stiffness(P, vacuum_pa=0.0).jammed
    for target in (k0 * 0.5, 0.0, -1.0, 1e12):
        with pytest.raises(ModelError) as exc:
            vacuum_for_stiffness(P, target)
        assert "reachable" in str(exc.value) and f"{k0:.6g}" in str(exc.value)
    with pytest.raises(ModelError, match="N = 1"):
        vacuum_for_stiffness(P, 100.0, n_fibrils=1)
    k1 = fiber_stiffness(P, n_fibrils=1).jammed
    assert vacuum_for_stiffness(P, k1, n_fibrils=1) == 0.0
    with pytest.raises(ModelError):
        vacuum_for_stiffness(P, math.nan)


@settings(max_examples=200, deadline=None)
@given(st.floats(min_value=1e-13, max_value=1e-3))
def test_eq6_thickness_keeps_its_digits_next_to_E(gap):
    # t = t0 (E - dp)/E in exact rational arithmetic from the float inputs: near dp = E the
    # printed form t0 (1 - dp/E) rounds dp/E first and loses ~|log10(gap)| digits.
    dp = P.E * (1.0 - gap)
    exact = Fraction(P.t0) * (Fraction(P.E) - Fraction(dp)) / Fraction(P.E)
    got = fiber_stiffness(P, vacuum_pa=dp).thickness
    assert abs(Fraction(got) - exact) <= Fraction(4, 10 ** 16) * exact


def test_eq6_thickness_at_one_part_in_a_billion_below_E():
    dp = P.E * (1 - 1e-9)
    exact = Fraction(P.t0) * (Fraction(P.E) - Fraction(dp)) / Fraction(P.E)
    rel = abs(Fraction(fiber_stiffness(P, vacuum_pa=dp).thickness) - exact) / exact
    assert rel < 1e-15
