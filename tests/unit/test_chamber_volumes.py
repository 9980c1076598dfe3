"""Chamber volumes that follow the fiber pattern (jam_model.pneumatics.volumes), analytic dV/dp,
and fill times against an independent integration of the same ODE."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from jam_model.channels import fiber_channel
from jam_model.kinematics import curvature_and_arc_length
from jam_model.params import OgdenParams
from jam_model.pneumatics import ChamberSpec, FiberSpec, PneumaticConfig, PneumaticSim
from jam_model.pneumatics.volumes import LinearStretch, MembraneVolume, OgdenStretch, arc_length_coefficients

# Independent constants (ISO 8778 reference atmosphere, dry air), SI units
RHO0, R_AIR, T0, P_ATM = 1.185, 287.05, 293.15, 101325.0
RT = R_AIR * T0
TUBE = math.pi * 1e-6 * 1.0      # m^3, 1 m of 2 mm ID tube
R, T, L, R_FIBER = 11.3e-3, 1.2e-3, 0.12, 12.5e-3   # m, Note S5
ANGLES = tuple(j * math.pi / 4 for j in range(8))  # rad
NAMES = tuple(fiber_channel("seg0", j) for j in range(8))
OG = OgdenParams()
MU = [c * OG.unit for c in OG.coefficients]         # Pa
ALPHAS = list(OG.alphas)


def eq28(lam):
    """P(lam) of Note S3 eq 28 (Pa), written out."""
    return 2 * T / R * sum(m * (lam ** (a - 1) - lam ** (-a / 2 - 1)) for m, a in zip(MU, ALPHAS))


def eq28_slope(lam):
    return 2 * T / R * sum(m * ((a - 1) * lam ** (a - 2) + (a / 2 + 1) * lam ** (-a / 2 - 2))
                           for m, a in zip(MU, ALPHAS))


def ogden_lam(p):
    return 1.0 if p <= 0 else brentq(lambda x: eq28(x) - p, 1.0, 4.0, xtol=1e-14)


# ----------------------------------------------------------------------------- arc length rule

@settings(max_examples=200, deadline=None)
@given(mask=st.lists(st.booleans(), min_size=8, max_size=8).filter(any), lam=st.floats(1.0001, 3.0))
def test_arc_length_coefficients_are_the_kinematics_arc_length(mask, lam):
    from jam_model.kinematics import pattern_geometry

    a, b = arc_length_coefficients(ANGLES, mask)
    g = pattern_geometry(ANGLES, mask)
    _, s = curvature_and_arc_length(lam, g.mode, g.half_angle, L, R_FIBER)   # the paper's kinematics
    assert L * (a + b * lam) == pytest.approx(s, rel=1e-12)


def test_arc_length_rule_at_the_papers_cases():
    lam = 1.33
    assert arc_length_coefficients(ANGLES, [True] + [False] * 7) == pytest.approx((0.5, 0.5))   # eq 29
    assert arc_length_coefficients(ANGLES, [j in (0, 4) for j in range(8)]) == (1.0, 0.0)   # LOCKED
    a, b = arc_length_coefficients(ANGLES, [j in (0, 1) for j in range(8)])          # pair, delta = 22.5 deg
    c = math.cos(math.pi / 8)
    assert a + b * lam == pytest.approx((1 + lam * c) / (1 + c), rel=1e-14)


# ----------------------------------------------------------------------------- analytic derivatives

@pytest.mark.parametrize("p", [1.0, 10.0, 500.0, 5e3, 10e3, 25e3])
def test_ogden_stretch_law_and_its_derivatives_are_eq_28_inverted(p):
    law = OgdenStretch(OG, R, T)
    lam, d1, d2 = law(p)
    lam_ref = ogden_lam(p)
    assert lam == pytest.approx(lam_ref, rel=1e-12)
    assert d1 == pytest.approx(1 / eq28_slope(lam_ref), rel=1e-10)      # implicit differentiation
    if p >= 500.0:     # second difference, h = 1 % of p (rounding is negligible there)
        h = 0.01 * p
        fd = (ogden_lam(p + h) - 2 * lam_ref + ogden_lam(p - h)) / h ** 2
        assert d2 == pytest.approx(fd, rel=1e-3)


def test_dV_dp_is_continuous_at_zero_and_exact_next_to_it():
    # the old +-10 Pa central difference of V(max(p, 0)) straddled the kink and halved dV/dp there
    ch = ChamberSpec("seg0", ogden=OG, wall_thickness=T, fibers=NAMES, fiber_angles=ANGLES)
    free = (False,) * 8
    V0 = math.pi * R * R * L
    for p in (1e-3, 1.0, 5.0):
        _, dV, _ = ch.law(p, free)
        assert dV == pytest.approx(V0 / eq28_slope(ogden_lam(p)), rel=1e-9)
    left, right = ch.law(-1e-9, free)[1], ch.law(1e-9, free)[1]
    assert left == pytest.approx(right, rel=1e-6)
    one = tuple(j == 0 for j in range(8))
    assert ch.law(5.0, one)[1] == pytest.approx(0.5 * V0 / eq28_slope(ogden_lam(5.0)), rel=1e-9)
    assert ch.law(5.0, tuple(j in (0, 4) for j in range(8)))[1] == 0.0


def test_ogden_law_stays_finite_and_increasing_beyond_the_limit_point():
    law = OgdenStretch(OG, R, T)
    ps = np.linspace(0.0, 60e3, 301)     # P_max ~ 32.9 kPa: continued linearly from 0.9 P_max
    vals = np.array([law(p) for p in ps])
    assert np.all(np.isfinite(vals)) and np.all(np.diff(vals[:, 0]) > 0) and np.all(vals[:, 1] > 0)


@settings(max_examples=100, deadline=None)
@given(p=st.floats(-5e3, 5e3), bits=st.integers(0, 15))
def test_membrane_volume_derivatives_match_finite_differences(p, bits):
    law = MembraneVolume(LinearStretch(1 / 6.55e-5), 1.57e-5)
    jam = tuple(bool(bits >> k & 1) for k in range(4))
    V, dV, d2V = law(p, jam)
    h = 0.01
    Vp, Vm = law(p + h, jam)[0], law(p - h, jam)[0]
    assert V > 0
    assert dV == pytest.approx((Vp - Vm) / (2 * h), rel=1e-6, abs=1e-16)
    if abs(p) > 1.0:       # the exp continuation below 0 is C1, not C2
        assert d2V == pytest.approx((Vp - 2 * V + Vm) / h ** 2, rel=1e-3, abs=1e-14)


def test_membrane_volume_follows_the_free_faces():
    V0, c, p = 1e-5, 6.55e-5, 1000.0
    lam = 1 + c * p
    law = MembraneVolume(LinearStretch(1 / c), V0)
    names = ("top/f0", "top/f1", "bottom/f0", "bottom/f1")

    def vol(jammed):
        return law(p, tuple(n in jammed for n in names))[0]
    assert vol(()) == pytest.approx(V0 * lam ** 2, rel=1e-14)                        # both faces free
    assert vol(("top/f0", "top/f1")) == pytest.approx(V0 * (1 + lam ** 2) / 2, rel=1e-14)   # dome
    assert vol(("top/f0", "top/f1", "bottom/f0")) == pytest.approx(V0 * (1 + lam) / 2, rel=1e-14)
    assert vol(names) == pytest.approx(V0, rel=1e-14)


# ----------------------------------------------------------------------------- fill times

def reference_fill_time(s_over_L, sp=10e3, tol=100.0, C=5e-9, band=2e3, supply=50e3):
    """Time (s) for the regulator to fill the chamber to sp - tol from 0 Pa gauge: solve_ivp of
    dp/dt = R T q / (V + p dV/dp) with V = pi R^2 L s/L(lam) + V_tube, written out here."""
    V0 = math.pi * R * R * L
    p_s = P_ATM + supply

    def rhs(t, y):
        pg = y[0]
        lam = ogden_lam(pg)
        a, b = s_over_L
        V = V0 * (a + b * lam) + TUBE
        dV = V0 * b / eq28_slope(lam)
        u = min(1.0, (sp - pg) / band)
        r = (P_ATM + pg) / p_s
        psi = 1.0 if r <= 0.3 else math.sqrt(1 - ((r - 0.3) / 0.7) ** 2)
        q = u * C * RHO0 * p_s * psi
        return [RT * q / (V + (P_ATM + pg) * dV)]

    def reached(t, y):
        return y[0] - (sp - tol)
    reached.terminal = True
    sol = solve_ivp(rhs, (0, 2.0), [0.0], method="LSODA", events=reached, rtol=1e-10, atol=1e-6)
    return float(sol.t_events[0][0])


def measured_fill_time(jammed_set, sp=10e3, tol=100.0):
    fibers = tuple(FiberSpec(n, initially_jammed=(j in jammed_set), initial_pressure=-80e3 if j in jammed_set else 0.0)
                   for j, n in enumerate(NAMES))
    ch = ChamberSpec("seg0", ogden=OG, wall_thickness=T, fibers=NAMES, fiber_angles=ANGLES)
    sim = PneumaticSim(PneumaticConfig(chambers=(ch,), fibers=fibers, noise_std=0.0, valve_delay=0.0))
    sim.command(chamber_setpoints={"seg0": sp})
    t = 0.0
    while True:
        sim.advance(5e-4)
        t += 5e-4
        if sim.true_state().chamber_pressure["seg0"] >= sp - tol:
            return t
        assert t < 2.0


@pytest.mark.parametrize("jammed_set, s_over_L", [
    ((), (0.0, 1.0)),            # free: s = lam L
    ((0,), (0.5, 0.5)),          # one fiber taut: s = (lam + 1) L / 2 (eq 29)
    ((0, 4), (1.0, 0.0)),        # opposite fibers: LOCKED, s = L
])
def test_fill_time_follows_the_pattern_volume(jammed_set, s_over_L):
    expected = reference_fill_time(s_over_L)
    assert measured_fill_time(jammed_set) == pytest.approx(expected, rel=0.02, abs=1e-3)


def test_simulated_board_fills_a_bent_segment_faster_than_a_free_one():
    # The board built from the omni scene: its chamber follows the commanded pattern.
    from jam_controller.boards.sim import SimulatedBoard
    from jam_model.scene import default_scene

    times = {}
    for label, jam in (("free", {}), ("one", {"seg0/f0": True}), ("locked", {"seg0/f0": True, "seg0/f4": True})):
        board = SimulatedBoard(default_scene(), noise_std=0.0)
        board.apply(jam, -10e3, {"seg0": 10e3})
        t = 0.0
        while board.sim.true_state().chamber_pressure["seg0"] < 10e3 - 100.0:
            board.advance(1e-3)
            t += 1e-3
            assert t < 2.0
        times[label] = t - 4e-3           # from the valve switching instant
    for label, coef in (("free", (0.0, 1.0)), ("one", (0.5, 0.5)), ("locked", (1.0, 0.0))):
        assert times[label] == pytest.approx(reference_fill_time(coef), rel=0.03, abs=2e-3), (label, times)


# ----------------------------------------------------------------------------- pattern switches

def test_a_pattern_switch_keeps_the_gas_and_moves_the_pressure_the_right_way():
    fibers = tuple(FiberSpec(n) for n in NAMES)
    ch = ChamberSpec("seg0", ogden=OG, wall_thickness=T, fibers=NAMES, fiber_angles=ANGLES,
                     stuck="closed", initial_pressure=8e3)
    sim = PneumaticSim(PneumaticConfig(chambers=(ch,), fibers=fibers, noise_std=0.0))
    V0 = math.pi * R * R * L
    lam0 = ogden_lam(8e3)
    m_rt = (P_ATM + 8e3) * (V0 * lam0 + TUBE)            # free chamber at 8 kPa, Pa m^3
    sim.command(fibers_jammed={"seg0/f0": True, "seg0/f4": True})     # lock it: s = L
    sim.advance(0.01)
    p_locked = P_ATM + sim.true_state().chamber_pressure["seg0"]
    assert p_locked * (V0 + TUBE) == pytest.approx(m_rt, rel=1e-9)    # isothermal, same gas
    assert sim.gas_mass() * RT == pytest.approx(m_rt + sum(
        (P_ATM + sim.true_state().fiber_pressure[n]) * (1e-7 + TUBE) for n in NAMES)
        + (P_ATM + sim.true_state().reservoir_pressure) * 1e-3, rel=1e-9)
    sim.command(fibers_jammed={"seg0/f4": False})                    # one fiber: the chamber grows
    sim.advance(0.01)
    p_one = P_ATM + sim.true_state().chamber_pressure["seg0"]
    assert p_one < p_locked
    lam = ogden_lam(p_one - P_ATM)
    assert p_one * (V0 * (1 + lam) / 2 + TUBE) == pytest.approx(m_rt, rel=1e-9)


# ----------------------------------------------------------------------------- equilibrium scenes
def _equilibrium_scene():
    from dataclasses import replace

    from jam_model.scene import default_scene

    return replace(default_scene(), segment_model="equilibrium")


def _state_stretch(seg, scene, mask, p):
    from jam_model.equilibrium import segment_equilibrium

    return segment_equilibrium(seg, scene.ogden, scene.fiber, mask, abs(scene.vacuum_pressure), p).stretch


@pytest.mark.parametrize("fibers", [[0], [0, 1], [0, 1, 2], [0, 3], []])
def test_equilibrium_scene_chambers_hold_the_equilibrium_arc_length(fibers):
    # V = pi R^2 a L with the scene's own segment model: one fiber at 10 kPa has a = 1.2527, where the
    # kinematic (lam + 1)/2 = 1.1646 (eq 29 with lam of eq 28, written here) would be 7.6 % short.
    from jam_controller.boards.sim import SimulatedBoard

    scene = _equilibrium_scene()
    seg = scene.segments[0]
    board = SimulatedBoard(scene, noise_std=0.0)
    law = board.sim.config.chambers[0].law
    mask = tuple(j in fibers for j in range(8))
    V, dV, _ = law(10e3, mask)
    v0 = math.pi * seg.inner_radius ** 2 * seg.length
    a = _state_stretch(seg, scene, list(mask), 10e3)
    assert V / v0 == pytest.approx(a, rel=1e-8)            # cubic Hermite between solved nodes
    if fibers == [0]:
        assert a / ((ogden_lam(10e3) + 1) / 2) == pytest.approx(1.0757, abs=1e-3)
    h = 5.0                                                 # Pa: central difference of the solves, here
    up, down = _state_stretch(seg, scene, list(mask), 10e3 + h), _state_stretch(seg, scene, list(mask), 10e3 - h)
    slope = (up - down) / (2 * h)
    assert dV / v0 == pytest.approx(slope, rel=1e-6)


@settings(max_examples=20, deadline=None)
@given(mask=st.lists(st.booleans(), min_size=8, max_size=8), p=st.floats(0.0, 15e3))
def test_equilibrium_volume_law_interpolates_the_solves_and_is_c1(mask, p):
    from jam_model.pneumatics.volumes import EquilibriumSegmentVolume

    scene = _equilibrium_scene()
    seg = scene.segments[0]
    law = EquilibriumSegmentVolume(seg, scene.ogden, scene.fiber, abs(scene.vacuum_pressure), scene.pressure_max,
                                   NAMES)
    v0 = law.rest_volume
    assert law(p, tuple(mask))[0] / v0 == pytest.approx(_state_stretch(seg, scene, mask, p), rel=1e-7)
    lo, hi = law(-1e-9, tuple(mask)), law(1e-9, tuple(mask))
    assert lo[0] == pytest.approx(hi[0], rel=1e-12) and lo[1] == pytest.approx(hi[1], rel=1e-6)
    assert law(-1e6, tuple(mask))[0] > 0.0
