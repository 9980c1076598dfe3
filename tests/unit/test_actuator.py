"""Eq 28 (Ogden thin-walled actuator), its limit point and its inversion."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq, minimize_scalar

from jam_model import ModelError, OgdenParams, limit_point, pressure_from_stretch, stretch_from_pressure
from jam_model.actuator import pressure_derivative

R, T = 11.3e-3, 1.2e-3
OG = OgdenParams()


def eq28(lam, R=R, T=T, og=OG):
    """Eq 28 written out independently of the library."""
    return (2 * T / R) * sum(m * (lam ** (a - 1) - lam ** (-a / 2 - 1)) for m, a in zip(og.mu, og.alphas))


def test_default_unit_matches_fea_shear_modulus():
    # model.md: u = 63.6 kPa / (0.5 sum c_p a_p) ~ 20.22 kPa, mu0 = 2 (C10 + C01)
    assert OG.unit == pytest.approx(20.22e3, rel=1e-3)
    assert OG.shear_modulus == pytest.approx(2 * (0.0214e6 + 0.0104e6), rel=1e-12)
    np.testing.assert_allclose(OG.mu, np.array([3.842, -0.3533]) * OG.unit)


def test_pressure_matches_eq28():
    lam = np.linspace(1.0, 6.0, 101)
    np.testing.assert_allclose(pressure_from_stretch(lam, OG, R, T), eq28(lam), rtol=1e-13, atol=1e-12)


def test_small_strain_slope_is_three_mu0():
    # dP/dlam at lam = 1 is (2T/R) * sum mu_p * 3 a_p / 2 = (2T/R) * 3 mu0
    h = 1e-6
    slope = (eq28(1 + h) - eq28(1 - h)) / (2 * h)
    assert slope == pytest.approx(2 * T / R * 3 * OG.shear_modulus, rel=1e-8)
    assert pressure_derivative(1.0, OG, R, T) == pytest.approx(slope, rel=1e-8)


def test_limit_point_values_from_model_md():
    lam_star, p_max = limit_point(OG, R, T)
    assert lam_star == pytest.approx(4.354, abs=1e-3)
    assert p_max == pytest.approx(32.9e3, rel=2e-3)


def test_limit_point_is_the_maximum_of_eq28():
    res = minimize_scalar(lambda x: -eq28(x), bounds=(1.0, 10.0), method="bounded",
                          options={"xatol": 1e-10})
    lam_star, p_max = limit_point(OG, R, T)
    assert lam_star == pytest.approx(res.x, rel=1e-6)
    assert p_max == pytest.approx(-res.fun, rel=1e-12)
    assert abs(pressure_derivative(lam_star, OG, R, T)) < 1e-9 * p_max


def test_limit_point_scales_with_geometry():
    lam1, p1 = limit_point(OG, R, T)
    for Ri, Ti in [(1e-3, 1e-4), (0.1, 5e-3), (0.05, 0.02)]:
        lam2, p2 = limit_point(OG, Ri, Ti)
        assert lam2 == lam1
        assert p2 == pytest.approx(p1 * (Ti / Ri) / (T / R), rel=1e-13)


def test_pressure_rises_to_limit_then_falls():
    lam_star, p_max = limit_point(OG, R, T)
    up = pressure_from_stretch(np.linspace(1, lam_star, 2000), OG, R, T)
    down = pressure_from_stretch(np.linspace(lam_star, 3 * lam_star, 2000), OG, R, T)
    assert np.all(np.diff(up) > 0)
    assert np.all(np.diff(down) < 0)
    assert pressure_from_stretch(20.0, OG, R, T) < 0  # falls and goes negative


def test_zero_pressure_gives_exactly_one():
    assert stretch_from_pressure(0.0, OG, R, T) == 1.0
    assert stretch_from_pressure(0, OG, R, T) == 1.0
    out = stretch_from_pressure(np.zeros(50), OG, R, T)
    assert np.all(out == 1.0)
    assert pressure_from_stretch(1.0, OG, R, T) == 0.0


@pytest.mark.parametrize("n", [1, 5, 1000])
def test_inversion_against_brentq(n):
    _, p_max = limit_point(OG, R, T)
    lam_star = limit_point(OG, R, T)[0]
    p = np.linspace(0.0, 0.98 * p_max, n)
    lam = stretch_from_pressure(p, OG, R, T)
    ref = np.array([1.0 if v == 0 else brentq(lambda x: eq28(x) - v, 1.0, lam_star, xtol=1e-15, rtol=1e-15)
                    for v in np.atleast_1d(p)])
    np.testing.assert_allclose(lam, ref, rtol=1e-12)


def test_inversion_within_a_tenth_of_a_percent_of_pmax():
    lam_star, p_max = limit_point(OG, R, T)
    fractions = 1.0 - np.array([1e-3, 5e-4, 1e-4, 1e-5, 1e-6, 1e-8, 1e-10, 1e-12])
    p = fractions * p_max
    for vec in (True, False):
        lam = (stretch_from_pressure(np.concatenate([p, np.full(20, 1e3)]), OG, R, T)[:p.size] if vec
               else np.array([stretch_from_pressure(float(v), OG, R, T) for v in p]))
        assert np.all(lam <= lam_star) and np.all(lam > 1.0)
        # backward error at rounding level
        np.testing.assert_allclose(eq28(lam), p, rtol=5e-15)
        # forward error: the problem's condition number is P / (lam P'(lam)); compare with
        # brentq to that accuracy
        for v, lm in zip(p, lam):
            ref = brentq(lambda x: eq28(x) - v, 1.0, lam_star, xtol=1e-15, rtol=1e-15)
            cond = v / (lm * max(pressure_derivative(lm, OG, R, T), 1e-300))
            assert abs(lm - ref) / ref <= max(1e-12, 20 * cond * 2.2e-16)
    # at 0.1 % below P_max the conditioning is still mild: 1e-12 relative
    v = 0.999 * p_max
    ref = brentq(lambda x: eq28(x) - v, 1.0, lam_star, xtol=1e-15, rtol=1e-15)
    assert stretch_from_pressure(v, OG, R, T) == pytest.approx(ref, rel=1e-12)


def test_roundtrip_stretch_pressure_stretch():
    lam_star, _ = limit_point(OG, R, T)
    lam = np.linspace(1.0, lam_star * (1 - 1e-4), 20001)
    back = stretch_from_pressure(pressure_from_stretch(lam, OG, R, T), OG, R, T)
    np.testing.assert_allclose(back, lam, rtol=1e-10)


def test_scalar_and_vector_paths_agree():
    _, p_max = limit_point(OG, R, T)
    p = np.random.default_rng(3).uniform(0, p_max * 0.9999, 300)
    vec = stretch_from_pressure(p, OG, R, T)
    sca = np.array([stretch_from_pressure(float(v), OG, R, T) for v in p])
    np.testing.assert_allclose(vec, sca, rtol=1e-13)


def test_shapes_and_types():
    p = np.full((3, 4), 5e3)
    assert stretch_from_pressure(p, OG, R, T).shape == (3, 4)
    assert pressure_from_stretch(np.ones((2, 5)), OG, R, T).shape == (2, 5)
    assert isinstance(stretch_from_pressure(5e3, OG, R, T), float)
    assert np.ndim(stretch_from_pressure(np.float64(5e3), OG, R, T)) == 0
    assert stretch_from_pressure([1e3, 2e3], OG, R, T).shape == (2,)
    assert stretch_from_pressure(np.zeros((0,)), OG, R, T).shape == (0,)


def test_default_ogden_when_none():
    assert stretch_from_pressure(1e4, None, R, T) == stretch_from_pressure(1e4, OG, R, T)


@pytest.mark.parametrize("p", [-1.0, -1e-12, [0.0, -5.0]])
def test_refuses_negative_pressure(p):
    with pytest.raises(ModelError, match="pressure"):
        stretch_from_pressure(p, OG, R, T)


def test_refuses_pressure_at_or_beyond_pmax_with_distance():
    _, p_max = limit_point(OG, R, T)
    for p in (p_max, p_max * 1.01, [1e3, p_max * 1.5]):
        with pytest.raises(ModelError) as exc:
            stretch_from_pressure(p, OG, R, T)
        msg = str(exc.value)
        assert "P_max" in msg and f"{p_max:.6g}" in msg and "%" in msg


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, [1.0, math.nan]])
def test_refuses_non_finite(bad):
    with pytest.raises(ModelError):
        stretch_from_pressure(bad, OG, R, T)
    with pytest.raises(ModelError):
        pressure_from_stretch(bad, OG, R, T)


@pytest.mark.parametrize("lam", [0.0, -1.0, [1.0, 0.0]])
def test_pressure_refuses_non_positive_stretch(lam):
    with pytest.raises(ModelError, match="stretch"):
        pressure_from_stretch(lam, OG, R, T)


@pytest.mark.parametrize("geom", [(0.0, T), (-R, T), (R, 0.0), (R, -T), (math.nan, T), (R, math.inf)])
def test_refuses_bad_geometry(geom):
    for f, x in ((stretch_from_pressure, 1e3), (pressure_from_stretch, 1.5)):
        with pytest.raises(ModelError):
            f(x, OG, *geom)
    with pytest.raises(ModelError):
        limit_point(OG, *geom)


def test_refuses_bad_ogden():
    with pytest.raises(ModelError):
        OgdenParams(alphas=(1.0,), coefficients=(1.0, 2.0))
    with pytest.raises(ModelError):
        OgdenParams(alphas=(0.0,), coefficients=(1.0,))
    with pytest.raises(ModelError):
        OgdenParams(coefficients=(-3.842, 0.3533))  # negative small-strain modulus
    with pytest.raises(ModelError):
        OgdenParams(unit=0.0)
    with pytest.raises(ModelError):
        stretch_from_pressure(1e3, "not ogden", R, T)


def test_material_without_limit_point():
    neo = OgdenParams(alphas=(2.0,), coefficients=(1.0,), unit=30e3)   # neo-Hookean: P rises forever
    with pytest.raises(ModelError, match="no limit point"):
        limit_point(neo, R, T)
    lam = stretch_from_pressure(1e4, neo, R, T)
    assert eq28(lam, og=neo) == pytest.approx(1e4, rel=1e-12)


@pytest.mark.parametrize("Ri,Ti", [(1e-3, 1e-4), (1e-3, 1e-3), (0.1, 1e-3), (0.1, 0.01)])
def test_extreme_geometry(Ri, Ti):
    lam_star, p_max = limit_point(OG, Ri, Ti)
    p = p_max * np.array([0.0, 1e-9, 0.5, 0.999, 0.9999999])
    lam = stretch_from_pressure(p, OG, Ri, Ti)
    assert np.all(np.isfinite(lam)) and np.all(lam >= 1.0) and np.all(lam <= lam_star)
    np.testing.assert_allclose(eq28(lam, Ri, Ti), p, rtol=5e-15, atol=1e-15 * p_max)


# --------------------------------------------------------------------------- the constrained wall law
def _constrained_p(lam, og, R=11.3e-3, T=1.2e-3):
    """The radius held (lam_2 = 1, lam_3 = 1/lam): sigma_1 = sum mu_p (lam^a - lam^-a) on the thickness T/lam,
    so P = (2T/R) sum mu_p (lam^(a-1) - lam^(-a-1)) -- written here, not taken from the library."""
    return 2 * T / R * sum(m * (lam ** (a - 1) - lam ** (-a - 1)) for m, a in zip(og.mu, og.alphas))


def _constrained_slope(lam, og, R=11.3e-3, T=1.2e-3):
    return 2 * T / R * sum(m * ((a - 1) * lam ** (a - 2) + (a + 1) * lam ** (-a - 2)) for m, a in zip(og.mu, og.alphas))


def test_the_constrained_wall_law_is_its_closed_form_with_its_own_limit_point():
    from jam_model import OgdenParams, limit_point, pressure_from_stretch, stretch_from_pressure
    from jam_model.equilibrium import wall_line_force

    og = OgdenParams(wall_law="constrained")
    for lam in (0.7, 1.0, 1.2, 2.0, 3.5):
        assert pressure_from_stretch(lam, og) == pytest.approx(_constrained_p(lam, og), rel=1e-13, abs=1e-9)
        assert wall_line_force(lam, og) == pytest.approx(0.5 * 11.3e-3 * _constrained_p(lam, og), rel=1e-13, abs=1e-12)
    lo, hi = 2.0, 8.0                                       # plain bisection on the closed-form slope
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _constrained_slope(mid, og) > 0 else (lo, mid)
    lam_star, p_max = limit_point(og)
    assert lam_star == pytest.approx(lo, rel=1e-12)
    assert p_max == pytest.approx(_constrained_p(lo, og), rel=1e-13)
    for p in (1.0, 5e3, 10e3, 0.99 * p_max):
        lam = float(stretch_from_pressure(p, og))
        assert _constrained_p(lam, og) == pytest.approx(p, abs=5e-15 * p_max)     # backward error, as for eq 28
    assert OgdenParams().wall_law == "uniaxial"
    with pytest.raises(ModelError, match="OgdenParams.wall_law must be one of"):
        OgdenParams(wall_law="biaxial")


def test_the_chamber_stretch_law_follows_the_constrained_wall():
    from jam_model import OgdenParams
    from jam_model.pneumatics.volumes import OgdenStretch

    og = OgdenParams(wall_law="constrained")
    law = OgdenStretch(og)
    lam, d1, _ = law(10e3)
    assert _constrained_p(lam, og) == pytest.approx(10e3, rel=1e-12)
    assert d1 == pytest.approx(1.0 / _constrained_slope(lam, og), rel=1e-12)
    assert law(-1e-9)[1] == pytest.approx(1.0 / _constrained_slope(1.0, og), rel=1e-6)   # C1 at 0 Pa
