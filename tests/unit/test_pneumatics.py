"""jam_model.pneumatics: the ISO 6358 flow law and its regularization, the board simulation
(chambers, sleeves, reservoir, valves, delay, sensors, faults) and its integrators.

Expected values are computed here from the physics (closed forms, quadratures of the flow law,
mass balances, scipy references), never copied from the module's own output.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.integrate import quad, solve_ivp
from scipy.optimize import brentq

from jam_model.errors import ModelError
from jam_model.pneumatics import (ChamberSpec, FiberSpec, PneumaticConfig, PneumaticSim, Reading,
                                  flow_function, iso6358_flow)
from jam_model import pneumatics as pn
from jam_model.channels import fiber_channel

# Independent constants (ISO 8778 reference atmosphere, dry air)
RHO0, T0, R_AIR, P_ATM = 1.185, 293.15, 287.05, 101325.0
RT = R_AIR * T0
TUBE = math.pi * 1e-6 * 1.0  # 1 m of 2 mm ID tube, m^3


def psi_raw(r, b):
    """The unregularized ISO 6358 flow function, written out independently."""
    return 1.0 if r <= b else math.sqrt(max(0.0, 1.0 - ((r - b) / (1.0 - b)) ** 2))


def q_raw(C, pa, pb, b=0.3):
    """Unregularized ISO 6358 mass flow a -> b (kg/s)."""
    if pa >= pb:
        return C * pa * RHO0 * psi_raw(pb / pa, b)
    return -C * pb * RHO0 * psi_raw(pa / pb, b)


def board(chambers=None, fibers=None, **kw):
    kw.setdefault("noise_std", 0.0)
    if chambers is None:
        chambers = (ChamberSpec("seg0"),)
    if fibers is None:
        fibers = (FiberSpec("seg0/f0"),)
    return PneumaticConfig(chambers=tuple(chambers), fibers=tuple(fibers), **kw)


def run_until(sim, t_end, dt=0.01, record=None):
    out = []
    while sim.time < t_end - 1e-12:
        sim.advance(min(dt, t_end - sim.time))
        if record is not None:
            out.append((sim.time, record(sim.true_state())))
    return out


# ============================================================================ flow law

def test_choked_flow_is_the_closed_form():
    C = 1e-9
    for p_up in (2e4, 101325.0, 3e5):
        for r in (0.0, 0.1, 0.3):
            q = iso6358_flow(C, p_up, r * p_up, critical_ratio=0.3)
            assert q == pytest.approx(C * p_up * RHO0, rel=1e-14)
    # temperature enters as sqrt(T0/T)
    q_hot = iso6358_flow(C, 2e5, 1e4, temperature=350.0)
    assert q_hot == pytest.approx(C * 2e5 * RHO0 * math.sqrt(T0 / 350.0), rel=1e-14)


def test_subsonic_flow_at_a_known_point():
    b = 0.4
    r = b + 0.6 * (1 - b)  # ((r - b)/(1 - b))^2 = 0.36: psi = 0.8
    assert flow_function(r, b, 0.999) == pytest.approx(0.8, rel=1e-14)
    assert iso6358_flow(2e-9, 1.5e5, r * 1.5e5, critical_ratio=b) == pytest.approx(0.8 * 2e-9 * 1.5e5 * RHO0,
                                                                                  rel=1e-13)


@pytest.mark.parametrize("b, r_lam", [(0.3, 0.999), (0.5, 0.999), (0.2, 0.99)])
def test_flow_function_is_continuous_at_b_and_at_r_lam(b, r_lam):
    eps = 1e-10
    for r0 in (b, r_lam):
        lo, hi = flow_function(r0 - eps, b, r_lam), flow_function(r0 + eps, b, r_lam)
        slope_bound = 2 * math.sqrt(1 - ((r_lam - b) / (1 - b)) ** 2) / (1 - r_lam)  # steepest slope
        assert abs(hi - lo) <= slope_bound * 2 * eps + 1e-15
    assert flow_function(b, b, r_lam) == 1.0
    assert flow_function(1.0, b, r_lam) == 0.0
    assert flow_function(r_lam, b, r_lam) == pytest.approx(psi_raw(r_lam, b), rel=1e-14)


@settings(max_examples=300, deadline=None)
@given(r=st.floats(0.0, 1.0), b=st.floats(0.1, 0.6), r_lam=st.floats(0.99, 0.99999))
def test_regularization_changes_the_law_only_above_r_lam_and_by_at_most_psi_r_lam(r, b, r_lam):
    reg = flow_function(r, b, r_lam)
    raw = psi_raw(r, b)
    if r <= r_lam:
        assert reg == pytest.approx(raw, rel=1e-12, abs=1e-15)
    else:
        # the laminar branch is the chord of the concave raw law: below it, never more than psi(r_lam)
        assert -1e-12 <= raw - reg <= psi_raw(r_lam, b) + 1e-12
    assert 0.0 <= reg <= 1.0
    assert flow_function(r, b, 1.0) == pytest.approx(raw, rel=1e-12, abs=1e-15)  # r_lam = 1: no regularization


@settings(max_examples=200, deadline=None)
@given(p_up=st.floats(1e4, 1e6), r1=st.floats(0.0, 1.0), r2=st.floats(0.0, 1.0))
def test_flow_increases_with_the_pressure_difference(p_up, r1, r2):
    lo, hi = sorted((r1, r2))
    q_lo = iso6358_flow(1e-9, p_up, max(lo * p_up, 1.0))  # lower downstream pressure: more flow
    q_hi = iso6358_flow(1e-9, p_up, max(hi * p_up, 1.0))
    assert q_lo >= q_hi - 1e-18
    if lo > 0.3 + 1e-9 and hi - lo > 1e-9:  # strictly outside the choked range
        assert q_lo > q_hi


@settings(max_examples=200, deadline=None)
@given(pa=st.floats(1e3, 1e6), pb=st.floats(1e3, 1e6))
def test_flow_reverses_when_the_pressures_swap(pa, pb):
    qab = iso6358_flow(1e-9, pa, pb)
    assert qab == -iso6358_flow(1e-9, pb, pa)
    assert np.sign(qab) == np.sign(pa - pb)
    assert iso6358_flow(1e-9, pa, pa) == 0.0


@settings(max_examples=200, deadline=None)
@given(pa=st.floats(1e4, 5e5), ratio=st.floats(0.01, 1.2))
def test_flow_partials_match_finite_differences_and_the_scalar_path(pa, ratio):
    b, r_lam = 0.3, 0.999
    pb = pa * ratio
    r = min(pa, pb) / max(pa, pb)
    if min(abs(r - b), abs(r - r_lam), abs(r - 1.0)) < 1e-5:
        return  # a kink: one-sided derivatives differ
    g = 1e-9 * RHO0
    gl = g * math.sqrt(1 - ((r_lam - b) / (1 - b)) ** 2) / (1 - r_lam)
    q, da, db = pn._flow_scalar(g, gl, pa, pb, b, r_lam, 1 / (1 - b))
    qv, dav, dbv = pn._flow_and_partials(1e-9, np.array([pa]), np.array([pb]), b, r_lam, 1.0)
    assert q == pytest.approx(float(qv[0]), rel=1e-12, abs=1e-20)
    h = 1e-6 * max(pa, pb) * min(1.0, abs(1 - r) * 10)
    fd_a = (pn._flow_scalar(g, gl, pa + h, pb, b, r_lam, 1 / (1 - b))[0]
            - pn._flow_scalar(g, gl, pa - h, pb, b, r_lam, 1 / (1 - b))[0]) / (2 * h)
    fd_b = (pn._flow_scalar(g, gl, pa, pb + h, b, r_lam, 1 / (1 - b))[0]
            - pn._flow_scalar(g, gl, pa, pb - h, b, r_lam, 1 / (1 - b))[0]) / (2 * h)
    scale = g * 50
    assert da == pytest.approx(fd_a, rel=1e-4, abs=1e-6 * scale)
    assert db == pytest.approx(fd_b, rel=1e-4, abs=1e-6 * scale)
    assert da == pytest.approx(float(dav[0]), rel=1e-12, abs=1e-22)
    assert db == pytest.approx(float(dbv[0]), rel=1e-12, abs=1e-22)


@pytest.mark.parametrize("call, word", [
    (lambda: flow_function(1.5), "ratio"),
    (lambda: flow_function(0.5, critical_ratio=1.0), "critical_ratio"),
    (lambda: flow_function(0.5, critical_ratio=0.5, laminar_ratio=0.4), "laminar_ratio"),
    (lambda: iso6358_flow(-1e-9, 1e5, 1e5), "conductance"),
    (lambda: iso6358_flow(1e-9, -1.0, 1e5), "p_a"),
    (lambda: iso6358_flow(1e-9, 1e5, float("nan")), "p_b"),
    (lambda: iso6358_flow(1e-9, 1e5, 1e5, temperature=-3.0), "temperature"),
])
def test_flow_law_validates(call, word):
    with pytest.raises(ModelError, match=word):
        call()


# ============================================================================ the board: structure

def test_jacobian_matches_finite_differences():
    cfg = board(chambers=(ChamberSpec("seg0"), ChamberSpec("seg1", leak_conductance=1e-10)),
                fibers=(FiberSpec("seg0/f0"), FiberSpec("seg0/f1", leak_conductance=3e-11),
                        FiberSpec("seg1/f0"), FiberSpec("fiber0", tubing_volume=0.0)),
                reservoir_leak=1e-11)
    sim = PneumaticSim(cfg)
    sim.command(fibers_jammed=[True, True, False, True], chamber_setpoints=[10e3, 3e3])
    sim.advance(0.005)
    atm = P_ATM
    states = [
        # chambers (seg0 in the band, seg1 above its setpoint: exhaust), fibers: choked,
        # subsonic, laminar gap, vented below atm; reservoir above the level (pump on)
        [atm + 9.5e3, atm + 8e3, atm - 20e3, atm - 70e3, atm - 40e3, atm - 79.9e3 + 3.0, atm - 79.9e3],
        # seg0 far below setpoint (full supply), seg1 slightly above: laminar exhaust
        [atm + 500.0, atm + 3.05e3, atm - 10.0, atm - 60e3, atm - 1e3, atm - 50e3, atm - 79e3],
        # reservoir below the level: relief open in its band
        [atm + 9.99e3, atm + 2.5e3, atm - 80e3, atm - 81e3, atm + 20.0, atm - 81.5e3, atm - 80.5e3],
    ]
    for y in states:
        y = np.array(y)
        f, J = sim._rhs_jac(y)
        Jn = np.empty_like(J)
        for k in range(y.size):
            h = 1e-3
            yp, ym = y.copy(), y.copy()
            yp[k] += h
            ym[k] -= h
            Jn[:, k] = (sim._rhs(yp) - sim._rhs(ym)) / (2 * h)
        np.testing.assert_allclose(J, Jn, rtol=1e-5, atol=1e-6 * np.abs(J).max())
        np.testing.assert_array_equal(sim._rhs(y), f)


@pytest.mark.parametrize("method, kw", [("implicit", {}), ("implicit", dict(step=0.01)), ("LSODA", {})])
def test_gas_mass_is_conserved_in_a_closed_system(method, kw):
    # fibers on the reservoir, pump off, no leaks, chamber regulator stuck closed: nothing enters
    fibers = [FiberSpec(fiber_channel("seg0", j), sleeve_volume=(1 + j) * 1e-7) for j in range(4)]
    cfg = board(chambers=(ChamberSpec("seg0", stuck="closed", initial_pressure=5e3),), fibers=fibers,
                pump_on=False, vacuum_bleed_conductance=0.0)
    sim = PneumaticSim(cfg, method=method, **kw)
    vols = [f.sleeve_volume + f.tubing_volume for f in fibers] + [cfg.reservoir_volume]

    def mass(s):
        p = [P_ATM + s.fiber_pressure[f.name] for f in fibers] + [P_ATM + s.reservoir_pressure]
        return sum(pi * vi for pi, vi in zip(p, vols)) / RT

    m0 = mass(sim.true_state())
    sim.command(fibers_jammed=[True] * 4)
    run_until(sim, 1.0)
    s = sim.true_state()
    assert all(p < -70e3 for p in s.fiber_pressure.values())  # gas really moved
    assert s.reservoir_pressure > -80e3 + 1e3
    assert mass(s) == pytest.approx(m0, rel=1e-10)
    assert s.chamber_pressure["seg0"] == pytest.approx(5e3, abs=1e-9)
    assert sim.gas_mass() == pytest.approx(m0 + (P_ATM + 5e3) * (
        cfg.chambers[0].rest_volume * (1 + 5e3 / 30e3) + TUBE) / RT, rel=1e-10)


# ============================================================================ settling times

def test_fiber_reaches_the_reservoir_in_the_time_the_flow_law_predicts():
    # a large reservoir (0.1 m^3) stays at -80 kPa: the fiber is a single node on a fixed pressure
    C, b, V = 1e-9, 0.3, 1e-7 + TUBE
    cfg = board(reservoir_volume=0.1, pump_on=False, fibers=(FiberSpec("seg0/f0"),))
    sim = PneumaticSim(cfg, rtol=1e-9, atol=1e-4)
    sim.command(fibers_jammed={"seg0/f0": True})
    sim.advance(4e-3)  # the valve delay
    t0 = sim.time
    trace = run_until(sim, 0.25, dt=2e-4,
                      record=lambda s: s.fiber_pressure["seg0/f0"] - s.reservoir_pressure)
    t = np.array([a for a, _ in trace]) - t0
    gap = np.array([g for _, g in trace])
    # choked until p_f = p_r / b (exponential with tau = V/(R T C rho0)), then subsonic:
    # t(X) = tau [ln(b p0 / p_r) + int_b^{r_X} dr / (r psi(r))], r_X = p_r/(p_r + X)
    tau = V / (RT * C * RHO0)
    p_r = P_ATM - 80e3
    for X in (1000.0, 100.0):
        r_x = p_r / (p_r + X)
        t_pred = tau * (math.log(b * P_ATM / p_r) + quad(lambda r: 1 / (r * psi_raw(r, b)), b, r_x)[0])
        t_meas = t[np.argmax(gap < X)]
        assert t_meas == pytest.approx(t_pred, rel=0.02), X
    assert 0.05 < t[np.argmax(gap < 100.0)] < 0.08  # documented: ~63 ms to within 100 Pa
    # the laminar tail (r > r_lam, i.e. gap < p_r (1/r_lam - 1) ~ 21 Pa) is exponential with
    # tau_lam = V (1 - r_lam) / (R T C rho0 psi(r_lam))
    tau_lam = V * (1 - 0.999) / (RT * C * RHO0 * psi_raw(0.999, b))
    m = (gap < 5.0) & (gap > 1e-3)
    slope = np.polyfit(t[m], np.log(gap[m]), 1)[0]
    assert -1 / slope == pytest.approx(tau_lam, rel=0.02)


def test_reservoir_pressure_rises_by_the_mass_balance_when_fibers_open():
    fibers = [FiberSpec(fiber_channel("seg0", j)) for j in range(8)]
    cfg = board(fibers=fibers, pump_on=False)
    sim = PneumaticSim(cfg)
    sim.command(fibers_jammed=[True] * 8)
    trace = run_until(sim, 1.0, record=lambda s: s.reservoir_pressure)
    v_f = 8 * (1e-7 + TUBE)
    v_r = cfg.reservoir_volume
    p_end = (v_f * P_ATM + v_r * (P_ATM - 80e3)) / (v_f + v_r) - P_ATM  # isothermal mixing
    res = np.array([r for _, r in trace])
    assert np.all(np.diff(res) >= -0.01)  # it only rises (to within the integration tolerance)
    assert res[-1] == pytest.approx(p_end, abs=0.5)
    assert res[-1] - (-80e3) > 2e3
    assert max(sim.true_state().fiber_pressure.values()) == pytest.approx(p_end, abs=0.5)


def test_pump_pulls_the_reservoir_back_to_the_vacuum_level():
    fibers = [FiberSpec(fiber_channel("seg0", j)) for j in range(8)]
    sim = PneumaticSim(board(fibers=fibers, pump_speed=1e-4))
    sim.command(fibers_jammed=[True] * 8)
    run_until(sim, 0.3)
    dev0 = sim.true_state().reservoir_pressure + 80e3
    run_until(sim, 10.3, dt=0.1)
    dev1 = sim.true_state().reservoir_pressure + 80e3
    # linear pump law: deviation decays with tau = (V_r + 8 V_f) / S ~ 10.3 s
    tau = (1e-3 + 8 * (1e-7 + TUBE)) / 1e-4
    assert dev1 == pytest.approx(dev0 * math.exp(-10.0 / tau), rel=0.02)


def test_chamber_reaches_its_setpoint_in_the_predicted_time():
    sp, band, C, X = 10e3, 2e3, 5e-9, 50.0
    ch = ChamberSpec("seg0")
    V0, K = ch.rest_volume, ch.stretch_modulus
    p_s = P_ATM + 50e3

    def dt_dp(pg):  # capacity / inflow, with the regulator opening u = min(1, (sp - p)/band)
        cap = (V0 * (1 + pg / K) + TUBE + (P_ATM + pg) * V0 / K) / RT
        u = min(1.0, (sp - pg) / band)
        return cap / (u * C * RHO0 * p_s * psi_raw((P_ATM + pg) / p_s, 0.3))

    t_pred = quad(dt_dp, 0.0, sp - X, points=[sp - band], limit=200)[0]
    sim = PneumaticSim(board(chambers=(ch,)))
    sim.command(chamber_setpoints={"seg0": sp})
    trace = run_until(sim, 0.5, dt=1e-3, record=lambda s: s.chamber_pressure["seg0"])
    t = np.array([a for a, _ in trace])
    p = np.array([v for _, v in trace])
    t_meas = t[np.argmax(p > sp - X)] - 4e-3
    assert t_meas == pytest.approx(t_pred, rel=0.03)
    assert 0.05 < t_meas < 0.12  # documented: ~80 ms to within 50 Pa of 10 kPa
    # a P-regulator without overshoot (to within the integration tolerance, ~1 Pa)
    assert np.all(np.diff(p) >= -0.05) and p.max() < sp + 1.0 and p[-1] == pytest.approx(sp, abs=1.0)


# ============================================================================ valves and delay

def test_nothing_changes_before_the_switching_delay():
    sim = PneumaticSim(board(fibers=[FiberSpec(fiber_channel("seg0", j)) for j in range(3)]))
    sim.advance(0.0123)
    before = sim.state_vector()
    sim.command(fibers_jammed={"seg0/f1": True}, chamber_setpoints={"seg0": 10e3})
    for _ in range(3):
        sim.advance(0.0013)  # 3.9 ms after the command
    np.testing.assert_array_equal(sim.state_vector(), before)
    assert sim.true_state().fiber_jammed["seg0/f1"] is False
    sim.advance(0.0011)  # 5 ms after the command: the valve has switched 1 ms ago
    s = sim.true_state()
    assert s.fiber_jammed["seg0/f1"] is True
    assert s.fiber_pressure["seg0/f1"] < -1e3
    assert s.chamber_pressure["seg0"] > 100.0
    assert s.fiber_pressure["seg0/f0"] == 0.0 and s.fiber_pressure["seg0/f2"] == 0.0


@pytest.mark.parametrize("delay", [0.0, 0.02])
def test_switching_delay_is_a_parameter(delay):
    sim = PneumaticSim(board(valve_delay=delay))
    sim.command(fibers_jammed=[True])
    sim.advance(0.019)
    p = sim.true_state().fiber_pressure["seg0/f0"]
    assert (p < -10e3) if delay == 0.0 else (p == 0.0)


def test_vent_all_is_the_fail_safe():
    sim = PneumaticSim(board(fibers=[FiberSpec(fiber_channel("seg0", j)) for j in range(4)]))
    sim.command(fibers_jammed=[True] * 4, chamber_setpoints=[20e3])
    run_until(sim, 0.5)
    s = sim.true_state()
    assert all(p < -75e3 for p in s.fiber_pressure.values()) and s.chamber_pressure["seg0"] > 19e3
    sim.vent_all()
    run_until(sim, 1.5)
    s = sim.true_state()
    assert all(abs(p) < 1.0 for p in s.fiber_pressure.values())
    assert 0.0 <= s.chamber_pressure["seg0"] < 100.0  # the P-regulator's exhaust tail
    assert not any(s.fiber_jammed.values()) and s.chamber_setpoint["seg0"] == 0.0


def test_vacuum_level_is_regulated_both_ways():
    sim = PneumaticSim(board())
    sim.set_vacuum_level(-40e3)
    run_until(sim, 3.0, dt=0.05)
    assert sim.true_state().reservoir_pressure == pytest.approx(-40e3, abs=200.0)  # relief let air in
    assert sim.true_state().vacuum_level == -40e3
    sim.command(vacuum_level=-60e3)
    run_until(sim, 60.0, dt=0.1)
    assert sim.true_state().reservoir_pressure == pytest.approx(-60e3, abs=200.0)  # pumped down


# ============================================================================ sensors

def _sequence(sim, n=60):
    out = []
    for k in range(n):
        if k % 20 == 0:
            sim.command(fibers_jammed=[k % 40 == 0], chamber_setpoints=[5e3 * (k % 40 == 0)])
        sim.advance(0.01)
        out.append(sim.read())
    return out


def test_readings_are_deterministic_for_a_seed_and_differ_between_seeds():
    cfg = board(noise_std=20.0)
    a = _sequence(PneumaticSim(cfg, seed=7))
    b = _sequence(PneumaticSim(cfg, seed=7))
    c = _sequence(PneumaticSim(cfg, seed=8))
    assert a == b
    diff = [ra.fiber_pressure["seg0/f0"] - rc.fiber_pressure["seg0/f0"] for ra, rc in zip(a, c)]
    assert np.std(diff) > 10.0  # independent noise: std ~ 20 sqrt(2)


def test_noise_has_the_requested_standard_deviation():
    sim = PneumaticSim(board(noise_std=20.0), seed=3)
    values = []
    for _ in range(2000):
        sim.advance(0.01)
        r = sim.read()
        values += [r.fiber_pressure["seg0/f0"], r.chamber_pressure["seg0"]]  # both at 0 Pa truth
    assert np.std(values) == pytest.approx(20.0, rel=0.05)
    assert abs(np.mean(values)) < 1.5
    quiet = PneumaticSim(board(noise_std=0.0))
    quiet.command(fibers_jammed=[True])
    quiet.advance(0.05)
    assert quiet.read().fiber_pressure == quiet.true_state().fiber_pressure


def test_sensor_rate_and_sample_times():
    sim = PneumaticSim(board(sensor_rate=50.0, noise_std=5.0))
    times = []
    for _ in range(10):
        sim.advance(0.01)
        times.append(sim.read().time)
    assert times == pytest.approx([0.0, 0.02, 0.02, 0.04, 0.04, 0.06, 0.06, 0.08, 0.08, 0.1][:0] or
                                  [0.0 if k == 0 else 0.02 * ((k + 1) // 2) for k in range(10)], abs=1e-12)


def test_advancing_in_one_call_or_in_publish_steps_gives_the_same_readings():
    cfg = board(noise_std=20.0, fibers=[FiberSpec(fiber_channel("seg0", j)) for j in range(3)])
    for method in ("implicit", "LSODA"):
        a, b = PneumaticSim(cfg, seed=1, method=method), PneumaticSim(cfg, seed=1, method=method)
        for s in (a, b):
            s.command(fibers_jammed=[True, False, True], chamber_setpoints=[8e3])
        for _ in range(30):
            a.advance(0.01)
        b.advance(0.3)
        ra, rb = a.read(), b.read()
        assert ra.time == rb.time
        for name in ra.fiber_pressure:
            assert ra.fiber_pressure[name] == pytest.approx(rb.fiber_pressure[name], abs=1e-6)
        np.testing.assert_allclose(a.state_vector(), b.state_vector(), atol=1e-6)


def test_reading_fields():
    cfg = board(fibers=[FiberSpec("seg0/f0"), FiberSpec("seg0/f1")])
    sim = PneumaticSim(cfg)
    sim.command(fibers_jammed={"seg0/f1": True}, chamber_setpoints={"seg0": 4e3})
    sim.advance(0.01)
    r = sim.read()
    assert isinstance(r, Reading) and r.time == pytest.approx(0.01)
    assert set(r.fiber_pressure) == {"seg0/f0", "seg0/f1"} and set(r.chamber_pressure) == {"seg0"}
    assert r.fiber_jammed == {"seg0/f0": False, "seg0/f1": True}
    assert r.chamber_setpoint == {"seg0": 4e3} and 0.0 < r.regulator_opening["seg0"] <= 1.0
    assert r.pump_on is True and r.vacuum_level == -80e3
    assert r.reservoir_pressure == pytest.approx(-80e3, abs=300.0)
    assert sim.faults() == []


# ============================================================================ faults

def test_leak_on_a_jammed_fiber_holds_it_above_the_reservoir_and_drains_the_vacuum():
    C_v, C_l = 1e-9, 3e-11
    cfg = board(fibers=(FiberSpec("seg0/f0", leak_conductance=C_l),), pump_on=False,
                vacuum_bleed_conductance=0.0)
    sim = PneumaticSim(cfg)
    ref = PneumaticSim(board(fibers=(FiberSpec("seg0/f0"),), pump_on=False, vacuum_bleed_conductance=0.0))
    for s in (sim, ref):
        s.command(fibers_jammed=[True])
        run_until(s, 1.0)
    s, r0 = sim.true_state(), sim.true_state().reservoir_pressure
    # steady state: what leaks in flows on to the reservoir (unregularized law: the valve's
    # pressure ratio is above r_lam only within ~21 Pa of the reservoir)
    p_r = P_ATM + s.reservoir_pressure
    p_f = brentq(lambda p: q_raw(C_v, p, p_r) - q_raw(C_l, P_ATM, p), p_r + 1e-6, P_ATM)
    assert P_ATM + s.fiber_pressure["seg0/f0"] == pytest.approx(p_f, abs=2.0)
    assert s.fiber_pressure["seg0/f0"] - s.reservoir_pressure > 100.0
    assert ref.true_state().fiber_pressure["seg0/f0"] - ref.true_state().reservoir_pressure < 0.01
    # the reservoir drifts up at the leak's (choked) mass flow
    run_until(sim, 3.0, dt=0.05)
    rate = (sim.true_state().reservoir_pressure - r0) / 2.0
    expected = C_l * P_ATM * RHO0 * RT / (cfg.reservoir_volume + 1e-7 + TUBE)
    assert rate == pytest.approx(expected, rel=0.01)
    assert any("leak" in f and "seg0/f0" in f for f in sim.faults())


def test_leak_on_a_closed_chamber_makes_its_pressure_drift_down():
    sim = PneumaticSim(board(chambers=(ChamberSpec("seg0", initial_pressure=10e3, stuck="closed"),)))
    run_until(sim, 1.0)
    assert sim.true_state().chamber_pressure["seg0"] == 10e3  # stuck closed, no leak: holds
    sim.set_leak("seg0", 2e-10)
    trace = run_until(sim, 3.0, record=lambda s: s.chamber_pressure["seg0"])
    p = np.array([v for _, v in trace])
    assert np.all(np.diff(p) < 0) and p[-1] < 8e3
    assert any("leak on seg0" in f for f in sim.faults())
    sim.set_leak("seg0", 0.0)
    assert not any("leak" in f for f in sim.faults())


def test_stuck_fiber_valves_ignore_commands():
    cfg = board(fibers=(FiberSpec("seg0/f0", stuck="vent"), FiberSpec("seg0/f1"), FiberSpec("seg0/f2")))
    sim = PneumaticSim(cfg)
    sim.set_stuck("seg0/f2", "vacuum")
    sim.command(fibers_jammed=[True, True, False])
    run_until(sim, 0.5)
    s, r = sim.true_state(), sim.read()
    assert s.fiber_pressure["seg0/f0"] == pytest.approx(0.0, abs=1e-9)  # stuck vented
    assert s.fiber_pressure["seg0/f1"] < -75e3  # healthy
    assert s.fiber_pressure["seg0/f2"] < -75e3  # stuck on vacuum although commanded vent
    assert r.fiber_jammed["seg0/f0"] is True and s.fiber_jammed["seg0/f0"] is False  # driven vs real
    assert r.fiber_jammed["seg0/f2"] is False and s.fiber_jammed["seg0/f2"] is True
    assert sorted(f for f in sim.faults()) == ["valve seg0/f0 stuck at vent", "valve seg0/f2 stuck at vacuum"]
    sim.vent_all()
    run_until(sim, 1.0)
    assert sim.true_state().fiber_pressure["seg0/f2"] < -75e3
    sim.set_stuck("seg0/f2", None)  # freed: follows the last command (vent)
    run_until(sim, 1.5)
    assert abs(sim.true_state().fiber_pressure["seg0/f2"]) < 1.0


@pytest.mark.parametrize("mode, check", [
    ("closed", lambda p: abs(p) < 1e-9),
    ("supply", lambda p: p > 40e3),
    ("exhaust", lambda p: abs(p) < 1e-9),
])
def test_stuck_regulator_ignores_its_setpoint(mode, check):
    sim = PneumaticSim(board(chambers=(ChamberSpec("seg0", stuck=mode),)))
    sim.command(chamber_setpoints=[10e3])
    run_until(sim, 1.0)
    p = sim.true_state().chamber_pressure["seg0"]
    assert check(p), p
    assert sim.faults() == [f"regulator seg0 stuck {mode}"]


# ============================================================================ integrators

def _stiff_config():
    return board(fibers=(FiberSpec("seg0/f0", tubing_volume=0.0),),  # bare 0.1 ml sleeve
                 chambers=(ChamberSpec("seg0", tubing_volume=1e-4),), pump_on=False)


def test_explicit_euler_at_the_publish_step_blows_up_where_implicit_stays_bounded_and_monotone():
    cfg = _stiff_config()
    # explicit Euler through the simulation: refused as unstable at the first publish step
    sim = PneumaticSim(cfg, method="explicit_euler", step=0.01)
    sim.command(fibers_jammed=[True], chamber_setpoints=[10e3])
    with pytest.raises(ModelError, match="unstable"):
        run_until(sim, 0.1)
    # the raw iteration near equilibrium: the gap is multiplied by 1 - h/tau_lam ~ -500 per step
    probe = PneumaticSim(cfg, step=0.01)
    probe.command(fibers_jammed=[True])
    run_until(probe, 0.2)
    y = probe.state_vector()
    y[1] += 50.0  # 50 Pa above the reservoir: laminar regime
    gaps = []
    for _ in range(3):
        with np.errstate(all="ignore"):
            y = y + 0.01 * probe._rhs(y, check=False)
        gaps.append(y[1] - y[2])
    assert gaps[0] < -1e3 and gaps[1] > 1e5 or not np.all(np.isfinite(gaps))  # sign flips, grows
    # fixed-step implicit (backward Euler) at the same step: monotone, never past the reservoir
    sim = PneumaticSim(cfg, method="implicit", step=0.01)
    sim.command(fibers_jammed=[True], chamber_setpoints=[10e3])
    trace = run_until(sim, 0.5, record=lambda s: (s.fiber_pressure["seg0/f0"], s.reservoir_pressure,
                                                  s.chamber_pressure["seg0"]))
    f = np.array([a for _, (a, _, _) in trace])
    res = np.array([r for _, (_, r, _) in trace])
    ch = np.array([c for _, (_, _, c) in trace])
    assert np.all(np.diff(f) <= 1e-9) and np.all(f >= res - 1e-9) and f[-1] - res[-1] < 1.0
    assert np.all(np.diff(ch) >= -1e-9) and np.all(ch <= 10e3 + 1e-6)


def _normal_sequence(sim, duration=2.0):
    names = sim.fiber_names
    out = []
    n = int(round(duration / 0.01))
    for k in range(n):
        if k % 50 == 0:
            phase = k // 50
            sim.command(fibers_jammed={nm: bool((j + phase) % 2) for j, nm in enumerate(names)},
                        chamber_setpoints=[(5e3, 15e3, 0.0, 10e3)[phase % 4]])
        sim.advance(0.01)
        out.append(sim.state_vector())
    return np.array(out)


def test_error_against_a_tight_radau_reference_is_bounded_at_the_publish_step():
    cfg = board(fibers=[FiberSpec(fiber_channel("seg0", j)) for j in range(4)])
    ref = _normal_sequence(PneumaticSim(cfg, method="Radau", rtol=1e-10, atol=1e-5))
    # the default (LSODA) and the in-house adaptive method at the default tolerances (rtol 1e-5,
    # atol 1 Pa): below the 20 Pa sensor noise
    for method in ("LSODA", "implicit"):
        err = np.abs(_normal_sequence(PneumaticSim(cfg, method=method)) - ref).max()
        assert err < 20.0, (method, err)
    tight = np.abs(_normal_sequence(PneumaticSim(cfg, method="implicit", rtol=1e-8, atol=1e-3)) - ref).max()
    assert tight < 0.1
    # fixed-step backward Euler at the publish step: first order, kPa during transients, bounded,
    # and exact once settled
    be = _normal_sequence(PneumaticSim(cfg, method="implicit", step=0.01))
    assert np.abs(be - ref).max() < 8e3
    assert np.abs(be[-1] - ref[-1]).max() < 5.0


def test_long_run_stays_finite_and_physical():
    cfg = board(fibers=[FiberSpec(fiber_channel("seg0", j)) for j in range(4)], noise_std=20.0)
    sim = PneumaticSim(cfg)
    lo, hi = P_ATM - 80e3, P_ATM + 50e3
    k = 0
    while sim.time < 600.0 - 1e-9:
        if k % 20 == 0:  # a new pattern every second
            phase = k // 20
            sim.command(fibers_jammed=[bool((phase >> j) & 1) for j in range(4)],
                        chamber_setpoints=[(0.0, 10e3, 25e3, 5e3, 50e3)[phase % 5]])
        if k % 1200 == 600:
            sim.vent_all()
        sim.advance(0.05)
        y = sim.state_vector()
        assert np.all(np.isfinite(y)) and np.all(y > 0.0)
        assert y.min() >= lo - 1.0 and y.max() <= hi + 1.0, (sim.time, y)
        k += 1
    r = sim.read()
    assert all(math.isfinite(v) for v in r.fiber_pressure.values())


def test_scipy_methods_agree_with_the_implicit_one():
    cfg = board(fibers=[FiberSpec("seg0/f0"), FiberSpec("seg0/f1")])
    ref = _normal_sequence(PneumaticSim(cfg, method="implicit", rtol=1e-8, atol=1e-3), duration=1.0)
    for method in ("Radau", "BDF", "LSODA"):
        out = _normal_sequence(PneumaticSim(cfg, method=method, rtol=1e-8, atol=1e-3), duration=1.0)
        assert np.abs(out - ref).max() < 0.2, method


# ============================================================================ regularization vs the raw law

def test_regularized_settling_stays_within_the_laminar_band_of_the_unregularized_law():
    C, b, r_lam = 1e-9, 0.3, 0.999
    V_f, V_r = 1e-7 + TUBE, 2e-4
    cfg = board(fibers=(FiberSpec("seg0/f0"),), reservoir_volume=V_r, pump_on=False,
                vacuum_bleed_conductance=0.0)
    sim = PneumaticSim(cfg, rtol=1e-9, atol=1e-4)
    sim.command(fibers_jammed=[True])
    sim.advance(4e-3)
    trace = run_until(sim, 0.4, dt=2e-3, record=lambda s: (s.fiber_pressure["seg0/f0"], s.reservoir_pressure))

    def raw(t, y):  # the same two volumes with the unregularized law (non-Lipschitz at equilibrium)
        q = q_raw(C, y[1], y[0], b)  # reservoir -> fiber
        return [q * RT / V_f, -q * RT / V_r]

    def settled(t, y):  # the raw law reaches equilibrium in finite time: stop there
        return y[0] - y[1] - 1e-3

    settled.terminal = True
    t_eval = np.array([t for t, _ in trace]) - 4e-3
    sol = solve_ivp(raw, (0.0, t_eval[-1]), [P_ATM, P_ATM - 80e3], method="RK45", dense_output=True,
                    events=settled, rtol=1e-10, atol=1e-6)
    t_stop = sol.t[-1]
    y_raw = sol.sol(np.minimum(t_eval, t_stop))
    gap_raw = np.where(t_eval <= t_stop, y_raw[0] - y_raw[1], 0.0)
    gap_reg = np.array([f - r for _, (f, r) in trace])
    band = (P_ATM - 80e3) * (1 / r_lam - 1) * 1.05  # the laminar band: ratio above r_lam
    assert np.max(np.abs(gap_reg - gap_raw)) <= band
    early = t_eval < 0.03  # far from equilibrium the two laws are the same
    assert np.max(np.abs(gap_reg - gap_raw)[early]) < 1.0
    # and both end at the same equilibrium (mass balance)
    p_eq = (V_f * P_ATM + V_r * (P_ATM - 80e3)) / (V_f + V_r)
    assert trace[-1][1][0] + P_ATM == pytest.approx(p_eq, abs=0.01)
    assert y_raw[0][-1] == pytest.approx(p_eq, abs=0.01) and t_stop < 0.2


def test_settled_leak_pressure_differs_from_the_unregularized_law_by_a_bounded_amount():
    # a weak leak on a jammed fiber: the valve passes the leak flow at a pressure ratio near 1,
    # where the laminar branch replaces the square root
    C_v, C_l = 1e-9, 1e-12
    cfg = board(fibers=(FiberSpec("seg0/f0", leak_conductance=C_l),), reservoir_volume=1.0, pump_on=False,
                vacuum_bleed_conductance=0.0)
    sim = PneumaticSim(cfg, rtol=1e-9, atol=1e-4)
    sim.command(fibers_jammed=[True])
    run_until(sim, 1.0, dt=0.05)
    s = sim.true_state()
    p_r = P_ATM + s.reservoir_pressure
    p_unreg = brentq(lambda p: q_raw(C_v, p, p_r) - q_raw(C_l, P_ATM, p), p_r + 1e-9, P_ATM)
    p_sim = P_ATM + s.fiber_pressure["seg0/f0"]
    assert p_unreg - p_r < p_r * (1 / 0.999 - 1)  # the unregularized drop is inside the laminar band
    assert abs(p_sim - p_unreg) <= p_r * (1 / 0.999 - 1)  # bounded by the band width (~21 Pa)
    assert p_sim - p_r > 0.0


# ============================================================================ configuration

class _Law:
    """A pattern-blind volume law written here: V = V0 lam(p) with the closed-form derivatives."""

    fibers = ()

    def __init__(self, v0, stretch):
        self.v0, self.stretch = v0, stretch

    def __call__(self, p, jammed=()):
        lam, d1, d2 = self.stretch(p)
        return self.v0 * lam, self.v0 * d1, self.v0 * d2


def test_volume_law_replaces_the_linear_law():
    ch = ChamberSpec("seg0")
    V0, K = ch.rest_volume, ch.stretch_modulus
    lin = _Law(V0, lambda p: (1 + p / K, 1 / K, 0.0) if p >= 0 else
               (math.exp(p / K), math.exp(p / K) / K, math.exp(p / K) / K**2))
    same = ChamberSpec("seg0", volume_law=lin)
    a = _normal_sequence(PneumaticSim(board(chambers=(ch,))), duration=1.0)
    b = _normal_sequence(PneumaticSim(board(chambers=(same,))), duration=1.0)
    np.testing.assert_allclose(a, b, atol=1.0)  # same law; paths differ within the tolerance
    stiff = ChamberSpec("seg0", volume_law=_Law(V0, lambda p: (1.0, 0.0, 0.0)))  # rigid: fills faster
    sim = PneumaticSim(board(chambers=(stiff,)))
    sim.command(chamber_setpoints=[10e3])
    sim.advance(0.03)
    ref = PneumaticSim(board(chambers=(ch,)))
    ref.command(chamber_setpoints=[10e3])
    ref.advance(0.03)
    assert sim.true_state().chamber_pressure["seg0"] > ref.true_state().chamber_pressure["seg0"] + 1e3


def test_a_plain_volume_callable_is_not_accepted_and_the_board_uses_analytic_slopes_at_0_pa():
    # A V(p) callable had to be differenced; across the kink of V(max(p, 0)) at 0 Pa a central difference
    # halves dV/dp. Only laws with their own derivatives are accepted, and the board uses them as given.
    from jam_model import actuator
    from jam_model.params import OgdenParams

    og = OgdenParams()
    R, T, L = 11.3e-3, 1.2e-3, 0.12
    with pytest.raises(TypeError):
        ChamberSpec("seg0", chamber_volume=lambda p: math.pi * R * R * L)
    ch = ChamberSpec("seg0", ogden=og, inner_radius=R, wall_thickness=T, length=L)
    sim = PneumaticSim(board(chambers=(ch,)))
    V, dV, _ = sim._chamber_volume(0, 0.0)
    # dlam/dp at 0 Pa = 1 / P'(1), P'(1) = (2T/R) sum mu_p (3/2) a_p (closed form of eq 28's slope at lam = 1)
    slope = 1.0 / ((2 * T / R) * sum(m * 1.5 * a for m, a in zip(og.mu, og.alphas)))
    assert V == pytest.approx(math.pi * R * R * L + ch.tubing_volume, rel=1e-15)
    assert dV == pytest.approx(math.pi * R * R * L * slope, rel=1e-12)
    lam = float(actuator.stretch_from_pressure(10e3, og, R, T))
    assert sim._chamber_volume(0, 10e3)[0] == pytest.approx(math.pi * R * R * L * lam + ch.tubing_volume, rel=1e-12)
    bad = PneumaticSim(board(chambers=(ChamberSpec("seg0", volume_law=_Law(-1.0, lambda p: (1.0, 0.0, 0.0))),)))
    with pytest.raises(ModelError, match="volume law"):
        bad._chamber_volume(0, 0.0)


def test_board_without_chambers_and_with_standalone_fibers():
    cfg = PneumaticConfig(chambers=(), fibers=(FiberSpec("fiber0"), FiberSpec("top/f1")), noise_std=0.0)
    sim = PneumaticSim(cfg)
    sim.command(fibers_jammed={"fiber0": True})
    run_until(sim, 0.5)
    s = sim.true_state()
    assert s.chamber_pressure == {} and s.fiber_pressure["fiber0"] < -75e3
    assert s.fiber_pressure["top/f1"] == pytest.approx(0.0, abs=1e-9)
    sim.vent_all()


def test_default_config_is_one_segment_with_eight_fibers():
    cfg = PneumaticConfig()
    assert [c.name for c in cfg.chambers] == ["seg0"]
    assert [f.name for f in cfg.fibers] == [fiber_channel("seg0", j) for j in range(8)]
    assert cfg.chambers[0].rest_volume == pytest.approx(math.pi * 11.3e-3 ** 2 * 0.12)
    assert cfg.fibers[0].tubing_volume == pytest.approx(TUBE)
    assert (cfg.supply_pressure, cfg.reservoir_initial, cfg.valve_delay, cfg.noise_std) == (50e3, -80e3, 4e-3, 20.0)
    two = PneumaticConfig.for_segments(["a", "b"], fibers_per_segment=[2, 3])
    assert [f.name for f in two.fibers] == ["a/f0", "a/f1", "b/f0", "b/f1", "b/f2"]


@pytest.mark.parametrize("make, word", [
    (lambda: ChamberSpec("seg 0"), "chamber name"),
    (lambda: ChamberSpec("seg0", inner_radius=0.0), "inner_radius"),
    (lambda: ChamberSpec("seg0", regulator_band=float("nan")), "regulator_band"),
    (lambda: ChamberSpec("seg0", stuck="open"), "stuck"),
    (lambda: FiberSpec("seg0//f1"), "fiber name"),
    (lambda: FiberSpec("seg0/f0", sleeve_volume=-1e-7), "sleeve_volume"),
    (lambda: FiberSpec("seg0/f0", stuck="closed"), "stuck"),
    (lambda: FiberSpec("seg0/f0", initially_jammed=1), "initially_jammed"),
    (lambda: PneumaticConfig(fibers=(FiberSpec("seg0/f0"), FiberSpec("seg0/f0"))), "unique"),
    (lambda: PneumaticConfig(critical_ratio=0.5, laminar_ratio=0.4), "laminar_ratio"),
    (lambda: PneumaticConfig(laminar_ratio=1.0), "laminar_ratio"),
    (lambda: PneumaticConfig(reservoir_initial=5e3), "reservoir_initial"),
    (lambda: PneumaticConfig(noise_std=-1.0), "noise_std"),
    (lambda: PneumaticConfig(sensor_rate=0.0), "sensor_rate"),
    (lambda: PneumaticConfig(chambers=(ChamberSpec("seg0", initial_setpoint=60e3),)), "initial_setpoint"),
    (lambda: PneumaticConfig(chambers=(), fibers=()), "no channel"),
    (lambda: PneumaticSim(PneumaticConfig(), method="euler"), "method"),
    (lambda: PneumaticSim(PneumaticConfig(), seed=-1), "seed"),
    (lambda: PneumaticSim(PneumaticConfig(), rtol=0.0), "rtol"),
    (lambda: PneumaticSim(PneumaticConfig(), step=0.0), "step"),
])
def test_configuration_is_validated(make, word):
    with pytest.raises(ModelError, match=word):
        make()


@pytest.mark.parametrize("call, word", [
    (lambda s: s.command(fibers_jammed={"seg0/f9": True}), "unknown channel"),
    (lambda s: s.command(fibers_jammed=[True, False]), "fibers_jammed has 2 values"),
    (lambda s: s.command(fibers_jammed={"seg0/f0": "yes"}), "bool"),
    (lambda s: s.command(chamber_setpoints={"seg0": 60e3}), r"chamber_setpoints\['seg0'\] = 60000"),
    (lambda s: s.command(chamber_setpoints={"seg0": -1.0}), "outside the valid range"),
    (lambda s: s.command(chamber_setpoints={"seg0": float("inf")}), "finite"),
    (lambda s: s.command(chamber_setpoints={"segX": 1e3}), "unknown channel"),
    (lambda s: s.command(vacuum_level=-2e5), "vacuum_level"),
    (lambda s: s.advance(0.0), "dt"),
    (lambda s: s.advance(float("nan")), "dt"),
    (lambda s: s.set_leak("nope", 1e-10), "unknown channel"),
    (lambda s: s.set_leak("seg0/f0", -1.0), "leak conductance"),
    (lambda s: s.set_stuck("seg0/f0", "closed"), "stuck mode"),
    (lambda s: s.set_stuck("reservoir", "vent"), "unknown channel"),
])
def test_runtime_inputs_are_validated(call, word):
    sim = PneumaticSim(PneumaticConfig())
    with pytest.raises(ModelError, match=word):
        call(sim)


def test_a_rejected_command_schedules_nothing():
    sim = PneumaticSim(board())
    with pytest.raises(ModelError):
        sim.command(fibers_jammed=[True], chamber_setpoints={"seg0": 99e3})
    run_until(sim, 0.1)
    assert sim.true_state().fiber_pressure["seg0/f0"] == 0.0
