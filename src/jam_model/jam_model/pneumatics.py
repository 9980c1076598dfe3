"""Simulated pneumatic board: valves, chambers, fiber sleeves, vacuum reservoir.

Pure module (numpy, scipy): no rclpy, no message types. SI units everywhere; pressures
on the public API are Pa gauge (relative to ``PneumaticConfig.atmosphere``), the internal
state is absolute pressure. See ``docs/pneumatics.md`` for the model, its equations and
defaults, the regularization of the ISO 6358 law, and the integrator.

    sim = PneumaticSim(PneumaticConfig(), seed=0)
    sim.command(fibers_jammed={"seg0/f0": True}, chamber_setpoints={"seg0": 10e3})
    sim.advance(0.01)          # integrate the true state by 10 ms
    reading = sim.read()       # noisy sensor sample (Pa gauge)
"""

from __future__ import annotations

import heapq
import math
import re
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import numpy as np
from scipy.linalg.lapack import dgetrf as _getrf, dgetrs as _getrs

from .errors import ModelError

__all__ = [
    "ATMOSPHERE",
    "T_REF",
    "RHO_REF",
    "R_AIR",
    "METHODS",
    "ChamberSpec",
    "FiberSpec",
    "PneumaticConfig",
    "Reading",
    "PneumaticSim",
    "flow_function",
    "iso6358_flow",
]

ATMOSPHERE = 101325.0  # Pa absolute
T_REF = 293.15  # K, ISO 8778 reference temperature
RHO_REF = 1.185  # kg/m^3, ISO 8778 reference density (ISO 6358 uses it in the flow law)
R_AIR = 287.05  # J/(kg K), specific gas constant of dry air

DEFAULT_INNER_RADIUS = 11.3e-3  # m, Note S5
DEFAULT_LENGTH = 0.120  # m, Note S5
DEFAULT_TUBING_VOLUME = math.pi * (1e-3) ** 2 * 1.0  # m^3: 1 m of 2 mm ID tube

METHODS = ("implicit", "Radau", "BDF", "LSODA", "RK45", "explicit_euler")

FIBER_STUCK_MODES = ("vacuum", "vent")
REGULATOR_STUCK_MODES = ("closed", "supply", "exhaust")

_CHAMBER_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_FIBER_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z0-9_]+)?$")
RESERVOIR = "reservoir"


# ----------------------------------------------------------------------------- validation


def _fmt_range(lo, hi, lo_open, hi_open, unit):
    left = "(" if lo_open else "["
    right = ")" if hi_open else "]"
    u = f" {unit}" if unit else ""
    return f"{left}{lo:g}, {hi:g}{right}{u}"


def _check_real(name, value, lo=-math.inf, hi=math.inf, lo_open=False, hi_open=False, unit=""):
    """Return ``value`` as a float; ModelError naming it, its value and the range otherwise."""
    rng = _fmt_range(lo, hi, lo_open, hi_open, unit)
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ModelError(f"{name} = {value!r} must be a real number in {rng}")
    v = float(value)
    if not math.isfinite(v):
        raise ModelError(f"{name} = {v!r} must be finite, in {rng}")
    if v < lo or v > hi or (lo_open and v == lo) or (hi_open and v == hi):
        raise ModelError(f"{name} = {v:g} is outside the valid range {rng}")
    return v


def _check_bool(name, value):
    if not isinstance(value, (bool, np.bool_)):
        raise ModelError(f"{name} = {value!r} must be a bool")
    return bool(value)


def _check_choice(name, value, choices):
    if value is not None and value not in choices:
        raise ModelError(f"{name} = {value!r} must be None or one of {choices}")
    return value


# ----------------------------------------------------------------------------- flow law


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


# ----------------------------------------------------------------------------- configuration


@dataclass(frozen=True)
class ChamberSpec:
    """One inflatable chamber (one per segment) behind a proportional pressure regulator.

    Volume law: ``chamber_volume(p_gauge) -> m^3`` if given (e.g. pi R^2 L lam(p) with the Ogden
    inversion of Note S3), else the linear stretch lam = 1 + p/stretch_modulus (p >= 0) and
    lam = exp(p/stretch_modulus) (p < 0, C1 continuation that stays positive). The tubing adds
    a fixed volume. The regulator opening u = clip((setpoint - p)/regulator_band, -1, 1)
    connects the chamber to the supply (u > 0) or the exhaust to atmosphere (u < 0) through a
    sonic conductance u * regulator_conductance.
    """

    name: str = "seg0"
    inner_radius: float = DEFAULT_INNER_RADIUS  # m, R
    length: float = DEFAULT_LENGTH  # m, L
    stretch_modulus: float = 30e3  # Pa: lam = 1 + p/K (secant of the Ogden law at 10 kPa)
    chamber_volume: Callable[[float], float] | None = None  # V(p_gauge) m^3, replaces the linear law
    tubing_volume: float = DEFAULT_TUBING_VOLUME  # m^3
    regulator_conductance: float = 5e-9  # m^3/(s Pa), fully open, both supply and exhaust paths
    regulator_band: float = 2e3  # Pa, proportional band: full opening at |error| >= band
    leak_conductance: float = 0.0  # m^3/(s Pa), fault: orifice to atmosphere
    stuck: str | None = None  # fault: None | "closed" | "supply" | "exhaust"
    initial_pressure: float = 0.0  # Pa gauge
    initial_setpoint: float = 0.0  # Pa gauge

    @property
    def rest_volume(self) -> float:
        """pi R^2 L (m^3), the chamber volume at lam = 1."""
        return math.pi * self.inner_radius**2 * self.length

    def __post_init__(self):
        if not isinstance(self.name, str) or not _CHAMBER_NAME.match(self.name) or self.name == RESERVOIR:
            raise ModelError(
                f"chamber name = {self.name!r} must match [A-Za-z_][A-Za-z0-9_]* and not be {RESERVOIR!r}")
        n = f"chamber {self.name}"
        _check_real(f"{n} inner_radius", self.inner_radius, 0.0, 1.0, True, False, "m")
        _check_real(f"{n} length", self.length, 0.0, 10.0, True, False, "m")
        _check_real(f"{n} stretch_modulus", self.stretch_modulus, 0.0, 1e9, True, False, "Pa")
        if self.chamber_volume is not None and not callable(self.chamber_volume):
            raise ModelError(f"{n} chamber_volume = {self.chamber_volume!r} must be callable or None")
        _check_real(f"{n} tubing_volume", self.tubing_volume, 0.0, 1.0, False, False, "m^3")
        _check_real(f"{n} regulator_conductance", self.regulator_conductance, 0.0, 1e-5, True, False,
                    "m^3/(s Pa)")
        _check_real(f"{n} regulator_band", self.regulator_band, 0.0, 1e6, True, False, "Pa")
        _check_real(f"{n} leak_conductance", self.leak_conductance, 0.0, 1e-5, False, False, "m^3/(s Pa)")
        _check_choice(f"{n} stuck", self.stuck, REGULATOR_STUCK_MODES)
        _check_real(f"{n} initial_setpoint", self.initial_setpoint, 0.0, math.inf, False, False, "Pa")
        _check_real(f"{n} initial_pressure", self.initial_pressure, -ATMOSPHERE, math.inf, True, False, "Pa")
        if self.chamber_volume is not None:
            v0 = self.chamber_volume(float(self.initial_pressure))
            _check_real(f"{n} chamber_volume({self.initial_pressure:g})", v0, 0.0, 1.0, True, False, "m^3")


@dataclass(frozen=True)
class FiberSpec:
    """One jamming fiber's vacuum sleeve, its tubing, and its 3/2 valve (vacuum | vent)."""

    name: str = "seg0/f0"  # "<segment>/f<j>" by convention, or a standalone name ("fiber0")
    sleeve_volume: float = 1e-7  # m^3
    tubing_volume: float = DEFAULT_TUBING_VOLUME  # m^3, lumped with the sleeve
    valve_conductance: float = 1e-9  # m^3/(s Pa), sonic conductance of the 3/2 valve (each way)
    leak_conductance: float = 0.0  # m^3/(s Pa), fault: orifice to atmosphere
    stuck: str | None = None  # fault: None | "vacuum" | "vent"
    initial_pressure: float = 0.0  # Pa gauge
    initially_jammed: bool = False  # valve position at t = 0 (True: open to the reservoir)

    @property
    def volume(self) -> float:
        return self.sleeve_volume + self.tubing_volume

    def __post_init__(self):
        if not isinstance(self.name, str) or not _FIBER_NAME.match(self.name) or self.name == RESERVOIR:
            raise ModelError(f"fiber name = {self.name!r} must look like '<segment>/f<j>' (e.g. 'seg0/f3') "
                             f"or be a plain name (e.g. 'fiber0'), and not {RESERVOIR!r}")
        n = f"fiber {self.name}"
        _check_real(f"{n} sleeve_volume", self.sleeve_volume, 0.0, 1.0, True, False, "m^3")
        _check_real(f"{n} tubing_volume", self.tubing_volume, 0.0, 1.0, False, False, "m^3")
        _check_real(f"{n} valve_conductance", self.valve_conductance, 0.0, 1e-5, True, False, "m^3/(s Pa)")
        _check_real(f"{n} leak_conductance", self.leak_conductance, 0.0, 1e-5, False, False, "m^3/(s Pa)")
        _check_choice(f"{n} stuck", self.stuck, FIBER_STUCK_MODES)
        _check_real(f"{n} initial_pressure", self.initial_pressure, -ATMOSPHERE, math.inf, True, False, "Pa")
        _check_bool(f"{n} initially_jammed", self.initially_jammed)


def _default_chambers():
    return (ChamberSpec("seg0"),)


def _default_fibers():
    return tuple(FiberSpec(f"seg0/f{j}") for j in range(8))


@dataclass(frozen=True)
class PneumaticConfig:
    """The whole board. Defaults: one segment "seg0" with 8 fibers (the default actuator)."""

    chambers: tuple[ChamberSpec, ...] = field(default_factory=_default_chambers)
    fibers: tuple[FiberSpec, ...] = field(default_factory=_default_fibers)
    supply_pressure: float = 50e3  # Pa gauge, chamber supply
    atmosphere: float = ATMOSPHERE  # Pa absolute
    temperature: float = T_REF  # K, isothermal gas
    gas_constant: float = R_AIR  # J/(kg K)
    reservoir_volume: float = 1e-3  # m^3
    reservoir_initial: float = -80e3  # Pa gauge
    reservoir_leak: float = 0.0  # m^3/(s Pa), fault: orifice to atmosphere
    pump_speed: float = 1e-4  # m^3/s volumetric speed at the inlet (6 L/min); 0: no pump
    pump_ultimate: float = -80e3  # Pa gauge, initial vacuum level the reservoir is regulated to
    pump_on: bool = True  # initial pump state
    vacuum_bleed_conductance: float = 5e-9  # m^3/(s Pa): the vacuum regulator's relief from atmosphere
    vacuum_band: float = 2e3  # Pa, proportional band of the relief (fully open at level - band)
    valve_delay: float = 4e-3  # s, a commanded change takes effect after this
    critical_ratio: float = 0.3  # b of ISO 6358, all restrictions
    laminar_ratio: float = 0.999  # r_lam: laminar (linear) branch above this pressure ratio
    sensor_rate: float = 100.0  # Hz, pressure sensor sampling
    noise_std: float = 20.0  # Pa, Gaussian sensor noise (0 allowed)

    def __post_init__(self):
        for fname in ("chambers", "fibers"):
            val = getattr(self, fname)
            if isinstance(val, (str, bytes)) or not isinstance(val, (tuple, list)):
                raise ModelError(f"{fname} = {val!r} must be a tuple of specs")
            object.__setattr__(self, fname, tuple(val))
        for c in self.chambers:
            if not isinstance(c, ChamberSpec):
                raise ModelError(f"chambers entry {c!r} must be a ChamberSpec")
        for f in self.fibers:
            if not isinstance(f, FiberSpec):
                raise ModelError(f"fibers entry {f!r} must be a FiberSpec")
        if not self.chambers and not self.fibers:
            raise ModelError("chambers and fibers are both empty: the board has no channel")
        names = [c.name for c in self.chambers] + [f.name for f in self.fibers]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ModelError(f"channel names must be unique, repeated: {dup}")
        atm = _check_real("atmosphere", self.atmosphere, 1e3, 1e6, False, False, "Pa absolute")
        sup = _check_real("supply_pressure", self.supply_pressure, 0.0, 1e6, True, False, "Pa gauge")
        _check_real("temperature", self.temperature, 150.0, 500.0, False, False, "K")
        _check_real("gas_constant", self.gas_constant, 0.0, 1e5, True, False, "J/(kg K)")
        _check_real("reservoir_volume", self.reservoir_volume, 0.0, 10.0, True, False, "m^3")
        _check_real("reservoir_initial", self.reservoir_initial, -atm, 0.0, True, False, "Pa gauge")
        _check_real("reservoir_leak", self.reservoir_leak, 0.0, 1e-5, False, False, "m^3/(s Pa)")
        _check_real("pump_speed", self.pump_speed, 0.0, 1.0, False, False, "m^3/s")
        _check_real("pump_ultimate", self.pump_ultimate, -atm, 0.0, True, False, "Pa gauge")
        _check_bool("pump_on", self.pump_on)
        _check_real("vacuum_bleed_conductance", self.vacuum_bleed_conductance, 0.0, 1e-5, False, False,
                    "m^3/(s Pa)")
        _check_real("vacuum_band", self.vacuum_band, 0.0, 1e6, True, False, "Pa")
        _check_real("valve_delay", self.valve_delay, 0.0, 1.0, False, False, "s")
        b = _check_real("critical_ratio", self.critical_ratio, 0.0, 1.0, True, True)
        _check_real("laminar_ratio", self.laminar_ratio, b, 1.0, True, True)
        _check_real("sensor_rate", self.sensor_rate, 0.0, 1e5, True, False, "Hz")
        _check_real("noise_std", self.noise_std, 0.0, 1e5, False, False, "Pa")
        for c in self.chambers:
            _check_real(f"chamber {c.name} initial_setpoint", c.initial_setpoint, 0.0, sup, False, False,
                        "Pa gauge (0 to supply_pressure)")
            _check_real(f"chamber {c.name} initial_pressure", c.initial_pressure, -atm, sup, True, False,
                        "Pa gauge")
        for f in self.fibers:
            _check_real(f"fiber {f.name} initial_pressure", f.initial_pressure, -atm, sup, True, False,
                        "Pa gauge")

    @classmethod
    def for_segments(cls, segments: Sequence[str] = ("seg0",), fibers_per_segment: int | Sequence[int] = 8,
                     chamber: Mapping | None = None, fiber: Mapping | None = None, **kwargs):
        """Default chambers/fibers for named segments; ``chamber``/``fiber``: spec field overrides."""
        if isinstance(segments, str):
            segments = (segments,)
        segments = tuple(segments)
        if isinstance(fibers_per_segment, (int, np.integer)) and not isinstance(fibers_per_segment, bool):
            counts = (int(fibers_per_segment),) * len(segments)
        else:
            counts = tuple(fibers_per_segment)
        if len(counts) != len(segments):
            raise ModelError(f"fibers_per_segment has {len(counts)} entries, segments has {len(segments)}")
        for s, n in zip(segments, counts):
            if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 0 <= n <= 64:
                raise ModelError(f"fibers_per_segment for {s!r} = {n!r} must be an integer in [0, 64]")
        chambers = tuple(ChamberSpec(name=s, **dict(chamber or {})) for s in segments)
        fibers = tuple(FiberSpec(name=f"{s}/f{j}", **dict(fiber or {}))
                       for s, n in zip(segments, counts) for j in range(n))
        return cls(chambers=chambers, fibers=fibers, **kwargs)


# ----------------------------------------------------------------------------- readings


@dataclass(frozen=True)
class Reading:
    """A board sample. Pressures in Pa gauge; valve fields are positions, not pressures.

    From ``read()``: noisy pressures at the last sensor instant, valve fields as the board drives
    them (commands that have taken effect). From ``true_state()``: noiseless, now, and the valve
    fields as they physically are (a stuck valve shows its stuck position).
    """

    time: float  # s
    fiber_pressure: dict[str, float]  # Pa gauge
    chamber_pressure: dict[str, float]  # Pa gauge
    reservoir_pressure: float  # Pa gauge
    fiber_jammed: dict[str, bool]  # True: fiber line open to the vacuum reservoir
    chamber_setpoint: dict[str, float]  # Pa gauge, the regulator's active setpoint
    regulator_opening: dict[str, float]  # [-1, 1]: > 0 from supply, < 0 to exhaust
    pump_on: bool
    vacuum_level: float  # Pa gauge, the level the reservoir is regulated to (pump above, relief below)


# ----------------------------------------------------------------------------- integrators


class _Implicit:
    """This module's integrator ("implicit"): two schemes for two uses.

    Adaptive (``step`` None): the Rosenbrock method RODAS3 (Sandu et al. 1997: 4 stages, order 3
    with an embedded order-2 estimate, L-stable, stiffly accurate), on the analytic Jacobian:
        W = 2/h I - J,  W k1 = f(y),  W k2 = f(y) + 4/h k1,  y3 = y + 2 k1,
        W k3 = f(y3) + (k1 - k2)/h,  y4 = y3 + k3,  W k4 = f(y4) + (k1 - k2)/h - 8/(3h) k3,
        y+ = y4 + k4,  error estimate k4 (RMS against atol + rtol |y|),  h ~ err^(-1/3).
    One LU per step, three f evaluations (f at the new point serves the next step). Steps do not
    stop at output instants (sensor samples, the end of advance()): those are served by cubic
    Hermite interpolation, and steps are capped at MAX_STEP so the interpolant stays accurate.

    Fixed (``step`` given): backward Euler with Newton iterations on the analytic Jacobian,
    equal sub-steps of at most ``step`` ending exactly on every output instant. First order,
    but its solution obeys the discrete maximum principle of the flow network (each node's
    pressure moves toward its neighbours' and never past them) at ANY step: bounded and
    monotone at the publish step, however stiff. (A linearly implicit step would not be: at
    h = 6 ms a choked 0.1 ml sleeve, time constant 1 ms, undershoots the reservoir pressure.)
    """

    MAX_STEP = 0.05  # s

    def __init__(self, sim, rtol, atol, step):
        self.sim = sim
        self.rtol = rtol
        self.atol = atol
        self.step = step
        self.n_steps = 0
        self.n_rejected = 0
        self.t = None

    def reset(self, t, y):
        self.t = t
        self.y = y
        self.fJ = None
        self.h = None
        self.seg = None

    def value_at(self, T):
        if self.step is not None:
            return self._fixed_to(T)
        while self.t < T:
            self._adaptive_step()
        if T == self.t:
            return self.y
        t0, y0, f0, t1, y1, f1 = self.seg
        h = t1 - t0
        s = (T - t0) / h
        s1 = 1.0 - s
        return y0 + (s * s * (3.0 - 2.0 * s)) * (y1 - y0) + (s * s1 * h) * (s1 * f0 - s * f1)

    # ---- adaptive RODAS3

    def _rodas3(self, y, f0, J, h):
        sim = self.sim
        n = y.size
        lu, piv, info = _getrf(np.eye(n) * (2.0 / h) - J)
        if info != 0:
            return np.full(n, np.nan), np.full(n, np.inf)
        k1 = _getrs(lu, piv, f0)[0]
        k2 = _getrs(lu, piv, f0 + (4.0 / h) * k1)[0]
        y3 = y + 2.0 * k1
        d12 = (k1 - k2) * (1.0 / h)
        k3 = _getrs(lu, piv, sim._rhs(y3, check=False) + d12)[0]
        y4 = y3 + k3
        k4 = _getrs(lu, piv, sim._rhs(y4, check=False) + d12 - (8.0 / (3.0 * h)) * k3)[0]
        return y4 + k4, k4

    def _adaptive_step(self):
        sim = self.sim
        y = self.y
        if self.fJ is None:
            self.fJ = sim._rhs_jac(y)
        f0, J = self.fJ
        if self.h is None:  # a cautious first step from |f| and |J f| (error ~ h^2 |J f| at order 1)
            sc = self.atol + self.rtol * np.abs(y)
            d1 = math.sqrt(float(np.mean((f0 / sc) ** 2)))
            d2 = math.sqrt(float(np.mean(((J @ f0) / sc) ** 2)))
            h = 0.2 / math.sqrt(d2) if d2 > 0.0 else (0.1 / d1 if d1 > 0.0 else self.MAX_STEP)
            self.h = min(max(h, 1e-8), self.MAX_STEP)
        while True:
            h = self.h
            with np.errstate(all="ignore"):
                ynew, est = self._rodas3(y, f0, J, h)
                e = est / (self.atol + self.rtol * np.maximum(np.abs(y), np.abs(ynew)))
                err = math.sqrt(float(e @ e) / e.size)
            if math.isfinite(err) and err <= 1.0:
                fJ_new = sim._rhs_jac(ynew, check=False)
                if math.isfinite(float(fJ_new[0].sum())):
                    break
                err = math.inf
            self.n_rejected += 1
            self.h = h * (0.2 if not math.isfinite(err) else min(0.9, max(0.2, 0.9 * err ** (-1.0 / 3.0))))
            if self.h < 1e-13:
                raise ModelError(
                    f"implicit integrator: step size underflow at t = {self.t:g} s "
                    f"(rtol = {self.rtol:g}, atol = {self.atol:g} Pa)")
        fac = 6.0 if err == 0.0 else min(6.0, max(0.2, 0.9 * err ** (-1.0 / 3.0)))
        self.seg = (self.t, y, f0, self.t + h, ynew, fJ_new[0])
        self.t += h
        self.y = ynew
        self.fJ = fJ_new
        self.h = min(h * fac, self.MAX_STEP)
        self.n_steps += 1

    # ---- fixed-step backward Euler

    def _backward_euler(self, y, h, depth=0):
        """Solve z = y + h f(z) by damped Newton; halve the step if Newton does not converge."""
        sim = self.sim
        eye = np.eye(y.size)
        z = y
        f, J = sim._rhs_jac(z, check=False)
        G = z - y - h * f
        gn = float(np.max(np.abs(G)))
        tol = 1e-9 * (1.0 + float(np.max(np.abs(y))))  # ~0.1 mPa on 1e5 Pa
        with np.errstate(all="ignore"):
            for _ in range(40):
                if gn <= tol:
                    self.n_steps += 1
                    return z
                lu, piv, info = _getrf(eye - h * J)
                if info != 0:
                    break
                dz = _getrs(lu, piv, G)[0]
                lam = 1.0
                while True:  # backtracking: accept the first step that reduces the residual
                    zt = z - lam * dz
                    ft, Jt = sim._rhs_jac(zt, check=False)
                    Gt = zt - y - h * ft
                    gt = float(np.max(np.abs(Gt)))
                    if gt < gn or lam < 1e-3:
                        break
                    lam *= 0.5
                if not math.isfinite(gt):
                    break
                z, f, J, G, gn = zt, ft, Jt, Gt, gt
        if depth >= 12:
            raise ModelError(f"implicit integrator: Newton failed at t = {self.t:g} s, step {h:g} s")
        half = self._backward_euler(y, 0.5 * h, depth + 1)
        return self._backward_euler(half, 0.5 * h, depth + 1)

    def _fixed_to(self, T):
        y = self.y
        span = T - self.t
        m = max(1, math.ceil(span / self.step - 1e-9))
        h = span / m
        for _ in range(m):
            y = self._backward_euler(y, h)
        self.t, self.y = T, y
        return y


class _ExplicitEuler:
    """Forward Euler, equal sub-steps of at most ``step`` (one step per interval if None)."""

    def __init__(self, sim, step):
        self.sim = sim
        self.step = step
        self.n_steps = 0

    def reset(self, t, y):
        self.t, self.y = t, y

    def value_at(self, T):
        span = T - self.t
        m = 1 if self.step is None else max(1, math.ceil(span / self.step - 1e-9))
        h = span / m
        y = self.y
        with np.errstate(all="ignore"):
            for _ in range(m):
                y = y + h * self.sim._rhs(y, check=False)
                self.n_steps += 1
                if not np.all(np.isfinite(y)):
                    break
        self.t, self.y = T, y
        return y


class _Scipy:
    """A persistent scipy OdeSolver, restarted at every switching instant, dense output between."""

    def __init__(self, sim, method, rtol, atol, step):
        from scipy import integrate

        self.cls = getattr(integrate, method)
        self.method = method
        self.sim = sim
        self.rtol = rtol
        self.atol = atol
        self.max_step = np.inf if step is None else step
        self.solver = None
        self.n_steps = 0

    def reset(self, t, y):
        self.t0, self.y0 = t, y
        self.solver = None
        self.interp = None

    def _fun(self, t, y):
        return self.sim._rhs(y, check=False)

    def _jac(self, t, y):
        return self.sim._rhs_jac(y, check=False)[1]

    def value_at(self, T):
        s = self.solver
        if s is None:
            kw = dict(rtol=self.rtol, atol=self.atol, max_step=self.max_step)
            if self.method != "RK45":
                kw["jac"] = self._jac
            with np.errstate(all="ignore"):
                s = self.solver = self.cls(self._fun, self.t0, self.y0, self.t0 + 1e9, **kw)
            self.interp = None
        with np.errstate(all="ignore"):
            while s.t < T:
                msg = s.step()
                self.n_steps += 1
                if s.status == "failed" or not np.all(np.isfinite(s.y)):
                    raise ModelError(f"{self.method} integrator failed at t = {s.t:g} s: {msg}")
                self.interp = None
        if s.t == T:
            return s.y.copy()
        if self.interp is None:
            self.interp = s.dense_output()
        return np.asarray(self.interp(T), dtype=float)


# ----------------------------------------------------------------------------- the simulator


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


class PneumaticSim:
    """The simulated board's engine. Deterministic for a given seed; much faster than real time.

    method:
      "implicit"        this module (see _Implicit): adaptive RODAS3 Rosenbrock on the analytic
                        Jacobian (rtol, atol), or, if ``step`` (s) is given, fixed-step backward
                        Euler with Newton, bounded and monotone at any step;
      "Radau", "BDF", "LSODA", "RK45"
                        scipy.integrate solvers (rtol, atol; ``step`` is their max_step), kept
                        alive between switching instants, dense output in between;
      "explicit_euler"  sub-steps of ``step`` (one step per interval if None): for benchmarks,
                        it is unstable at the publish step.
    rtol is relative, atol in Pa, both on ABSOLUTE pressures (~1e5 Pa): rtol = 1e-5 with
    atol = 1 Pa asks for ~1 Pa per step.
    """

    def __init__(self, config: PneumaticConfig, seed: int = 0, *, method: str = "LSODA",
                 rtol: float = 1e-5, atol: float = 1.0, step: float | None = None):
        if not isinstance(config, PneumaticConfig):
            raise ModelError(f"config = {config!r} must be a PneumaticConfig")
        if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ModelError(f"seed = {seed!r} must be a non-negative integer")
        if method not in METHODS:
            raise ModelError(f"method = {method!r} must be one of {METHODS}")
        rtol = _check_real("rtol", rtol, 1e-14, 1.0, False, False)
        atol = _check_real("atol", atol, 0.0, 1e5, True, False, "Pa")
        if step is not None:
            step = _check_real("step", step, 0.0, 10.0, True, False, "s")
        self.config = cfg = config
        self.method = method
        self.rtol, self.atol, self.step = rtol, atol, step
        self._rng = np.random.default_rng(int(seed))

        self.chamber_names = tuple(c.name for c in cfg.chambers)
        self.fiber_names = tuple(f.name for f in cfg.fibers)
        self._chamber_index = {n: i for i, n in enumerate(self.chamber_names)}
        self._fiber_index = {n: j for j, n in enumerate(self.fiber_names)}
        nc, nf = len(cfg.chambers), len(cfg.fibers)
        self._nc, self._nf = nc, nf
        self._n = n = nc + nf + 1
        self._ires = n - 1
        self._atm = atm = cfg.atmosphere
        self._p_supply = atm + cfg.supply_pressure
        self._rt = cfg.gas_constant * cfg.temperature
        self._gk = RHO_REF * math.sqrt(T_REF / cfg.temperature)  # q = C * gk * p_up * psi
        b = self._b = cfg.critical_ratio
        r_lam = self._r_lam = cfg.laminar_ratio
        self._inv1b = 1.0 / (1.0 - b)
        xl = (r_lam - b) / (1.0 - b)
        self._lam_coef = math.sqrt(1.0 - xl * xl) / (1.0 - r_lam)  # psi(r_lam)/(1 - r_lam)

        cap = [0.0] * n  # fixed capacities dm/dp (kg/Pa); chambers are pressure dependent
        for j, f in enumerate(cfg.fibers):
            cap[nc + j] = f.volume / self._rt
        cap[self._ires] = cfg.reservoir_volume / self._rt
        self._cap_fixed = cap
        self._chambers = cfg.chambers
        self._fiber_C = [f.valve_conductance for f in cfg.fibers]

        # commanded and effective state
        self._fiber_cmd = [bool(f.initially_jammed) for f in cfg.fibers]
        self._fiber_stuck: list[str | None] = [f.stuck for f in cfg.fibers]
        self._reg_stuck: list[str | None] = [c.stuck for c in cfg.chambers]
        self._setpoint = [float(c.initial_setpoint) for c in cfg.chambers]
        self._fiber_leak = [float(f.leak_conductance) for f in cfg.fibers]
        self._chamber_leak = [float(c.leak_conductance) for c in cfg.chambers]
        self._reservoir_leak = float(cfg.reservoir_leak)
        self._pump_on = bool(cfg.pump_on)
        self._pump_g = cfg.pump_speed / self._rt
        self._p_ult = atm + cfg.pump_ultimate  # vacuum level (absolute), changed by set_vacuum_level
        self._bleed_g = cfg.vacuum_bleed_conductance * self._gk
        self._bleed_gl = self._bleed_g * self._lam_coef
        self._inv_vband = 1.0 / cfg.vacuum_band

        y0 = np.empty(n)
        y0[:nc] = [atm + c.initial_pressure for c in cfg.chambers]
        y0[nc:nc + nf] = [atm + f.initial_pressure for f in cfg.fibers]
        y0[self._ires] = atm + cfg.reservoir_initial
        self._y = y0
        self._t = 0.0
        self._t_state = 0.0
        # physical bounds (maximum principle: every flow goes from high to low pressure)
        lo = min(float(y0.min()), atm, self._p_ult)
        hi = max(float(y0.max()), atm, self._p_supply)
        self._bounds = (lo, hi)
        self._margin = 0.01 * (hi - lo)

        self._events: list = []
        self._seq = 0
        self._sample_period = 1.0 / cfg.sensor_rate
        self._next_sample = 1
        if method == "implicit":
            self._stepper = _Implicit(self, rtol, atol, step)
        elif method == "explicit_euler":
            self._stepper = _ExplicitEuler(self, step)
        else:
            self._stepper = _Scipy(self, method, rtol, atol, step)
        self._apply_configuration()
        self._last_sample = self._sample(0.0)

    # --------------------------------------------------------------- physics

    def _fiber_effective(self):
        return [cmd if s is None else (s == "vacuum") for cmd, s in zip(self._fiber_cmd, self._fiber_stuck)]

    def _apply_configuration(self):
        """Rebuild the list of open restrictions from valve positions and faults, restart the
        integrator (the right-hand side is discontinuous at a switching instant)."""
        nc, gk = self._nc, self._gk
        lc = self._lam_coef
        conns = []  # (index of a or -1, pressure of a if fixed, index of b, g, g_laminar)
        for j, jam in enumerate(self._fiber_effective()):
            g = self._fiber_C[j] * gk
            conns.append((self._ires, 0.0, nc + j, g, g * lc) if jam else (-1, self._atm, nc + j, g, g * lc))
            if self._fiber_leak[j] > 0.0:
                g = self._fiber_leak[j] * gk
                conns.append((-1, self._atm, nc + j, g, g * lc))
        for i in range(nc):
            if self._chamber_leak[i] > 0.0:
                g = self._chamber_leak[i] * gk
                conns.append((-1, self._atm, i, g, g * lc))
        if self._reservoir_leak > 0.0:
            g = self._reservoir_leak * gk
            conns.append((-1, self._atm, self._ires, g, g * lc))
        self._conns = conns
        regs = []
        for i, c in enumerate(self._chambers):
            g = c.regulator_conductance * gk
            fixed = None if self._reg_stuck[i] is None else {"closed": 0.0, "supply": 1.0, "exhaust": -1.0}[
                self._reg_stuck[i]]
            regs.append((i, g, g * lc, 1.0 / c.regulator_band, fixed))
        self._regs = regs
        self._stepper.reset(self._t_state, self._y)

    def _chamber_volume(self, i, pg):
        """V(pg) + tubing (m^3), dV/dp, d2V/dp2 of chamber i at gauge pressure pg."""
        c = self._chambers[i]
        fn = c.chamber_volume
        if fn is None:
            v0, K = c.rest_volume, c.stretch_modulus
            if pg >= 0.0:
                V, dV, d2V = v0 * (1.0 + pg / K), v0 / K, 0.0
            else:
                e = math.exp(pg / K)
                V, dV, d2V = v0 * e, v0 / K * e, v0 / (K * K) * e
        else:
            h = 10.0
            vm, vc, vp = float(fn(pg - h)), float(fn(pg)), float(fn(pg + h))
            if not (math.isfinite(vm) and math.isfinite(vc) and math.isfinite(vp)) or min(vm, vc, vp) <= 0.0:
                raise ModelError(
                    f"chamber {c.name} chamber_volume near {pg:g} Pa returned {(vm, vc, vp)!r}: "
                    f"must be finite and > 0 m^3")
            V, dV, d2V = vc, (vp - vm) / (2.0 * h), (vp - 2.0 * vc + vm) / (h * h)
        return V + c.tubing_volume, dV, d2V

    def _opening_scalar(self, i, pg, inv_band, fixed):
        if fixed is not None:
            return fixed, 0.0
        e = (self._setpoint[i] - pg) * inv_band
        if e >= 1.0:
            return 1.0, 0.0
        if e <= -1.0:
            return -1.0, 0.0
        return e, -inv_band

    def _rhs(self, y, check=True):
        return self._rhs_jac(y, jac=False, check=check)

    def _rhs_jac(self, y, jac=True, check=True):
        """dp/dt (Pa/s) of every node (absolute pressures y, Pa), and optionally the Jacobian (1/s)."""
        n, nc = self._n, self._nc
        b, r_lam, inv1b = self._b, self._r_lam, self._inv1b
        yl = y.tolist()
        inflow = [0.0] * n
        Jf = [0.0] * (n * n) if jac else None
        for ia, pfix, ib, g, gl in self._conns:
            pa = yl[ia] if ia >= 0 else pfix
            q, da, db = _flow_scalar(g, gl, pa, yl[ib], b, r_lam, inv1b)
            inflow[ib] += q
            if ia >= 0:
                inflow[ia] -= q
            if jac:
                Jf[ib * n + ib] += db
                if ia >= 0:
                    Jf[ib * n + ia] += da
                    Jf[ia * n + ia] -= da
                    Jf[ia * n + ib] -= db
        atm, psup = self._atm, self._p_supply
        cap = list(self._cap_fixed)
        dcap = [0.0] * nc
        rt = self._rt
        for i, g, gl, inv_band, fixed in self._regs:
            p = yl[i]
            pg = p - atm
            u, du = self._opening_scalar(i, pg, inv_band, fixed)
            if u > 0.0 or (u == 0.0 and du != 0.0):
                qs, _, dbs = _flow_scalar(g, gl, psup, p, b, r_lam, inv1b)
            else:
                qs = dbs = 0.0
            if u < 0.0 or (u == 0.0 and du != 0.0):
                qe, _, dbe = _flow_scalar(g, gl, atm, p, b, r_lam, inv1b)
            else:
                qe = dbe = 0.0
            if u > 0.0:
                q, dq = u * qs, u * dbs + du * qs
            elif u < 0.0:
                q, dq = -u * qe, -u * dbe - du * qe
            else:  # at the setpoint: no flow; slope: mean of both sides
                q, dq = 0.0, 0.5 * du * (qs - qe)
            inflow[i] += q
            if jac:
                Jf[i * n + i] += dq
            V, dV, d2V = self._chamber_volume(i, pg)
            cap[i] = (V + p * dV) / rt
            dcap[i] = (2.0 * dV + p * d2V) / rt
        ires = self._ires
        pr, lev = yl[ires], self._p_ult
        if pr > lev:  # the pump regulates the reservoir down to the vacuum level
            if self._pump_on and self._pump_g > 0.0:
                inflow[ires] -= self._pump_g * (pr - lev)
                if jac:
                    Jf[ires * n + ires] -= self._pump_g
        elif pr < lev and self._bleed_g > 0.0:  # the relief admits atmosphere up to the level
            o = (lev - pr) * self._inv_vband
            qb, _, dbb = _flow_scalar(self._bleed_g, self._bleed_gl, atm, pr, b, r_lam, inv1b)
            if o >= 1.0:
                inflow[ires] += qb
                if jac:
                    Jf[ires * n + ires] += dbb
            else:
                inflow[ires] += o * qb
                if jac:
                    Jf[ires * n + ires] += o * dbb - self._inv_vband * qb
        cap_a = np.array(cap)
        f = np.array(inflow) / cap_a
        if check and not math.isfinite(float(f.sum())):
            raise ModelError(f"pneumatic model: non-finite derivative at state {y!r} Pa")
        if not jac:
            return f
        J = np.array(Jf).reshape(n, n) / cap_a[:, None]
        for i in range(nc):
            J[i, i] -= inflow[i] * dcap[i] / (cap[i] * cap[i])
        return f, J

    # --------------------------------------------------------------- time stepping

    def _integrate_to(self, t_target):
        if t_target - self._t_state <= 1e-12 * max(1.0, abs(t_target)):
            self._t_state = max(self._t_state, t_target)
            return
        y = self._stepper.value_at(t_target)
        lo, hi = self._bounds
        if not (y.min() >= lo - self._margin and y.max() <= hi + self._margin):  # False for NaN too
            finite = bool(np.all(np.isfinite(y)))
            k = int(np.argmax(np.maximum(lo - y, y - hi))) if finite else int(np.argmin(np.isfinite(y)))
            raise ModelError(
                f"method {self.method!r} went unstable at t = {t_target:g} s: {self._node_name(k)} "
                f"= {y[k]:g} Pa absolute, outside the physical range [{lo:g}, {hi:g}] Pa "
                f"(use method='implicit' or a smaller step)")
        self._y = y
        self._t_state = t_target

    def _node_name(self, k):
        if k < self._nc:
            return f"chamber {self.chamber_names[k]}"
        if k < self._nc + self._nf:
            return f"fiber {self.fiber_names[k - self._nc]}"
        return RESERVOIR

    def _apply_events(self, t_now):
        changed = False
        tol = 1e-12 * max(1.0, abs(t_now))
        while self._events and self._events[0][0] <= t_now + tol:
            _, _, kind, idx, value = heapq.heappop(self._events)
            if kind == "fiber":
                if self._fiber_stuck[idx] is None and self._fiber_cmd[idx] != value:
                    changed = True
                self._fiber_cmd[idx] = value
            elif kind == "setpoint":
                if self._setpoint[idx] != value and self._reg_stuck[idx] is None:
                    changed = True
                self._setpoint[idx] = value
            elif kind == "pump":
                if self._pump_on != value:
                    changed = True
                self._pump_on = value
            elif kind == "vacuum":
                if self._p_ult != value:
                    changed = True
                self._p_ult = value
                lo, hi = self._bounds
                self._bounds = (min(lo, value), hi)
        if changed:
            self._apply_configuration()

    def advance(self, dt: float) -> None:
        """Advance the true state by ``dt`` seconds. The integration restarts at every switching
        instant (a command taking effect); sensor samples are taken at their own instants."""
        if not (type(dt) is float and 0.0 < dt <= 1e6):
            dt = _check_real("dt", dt, 0.0, 1e6, True, False, "s")
        t_end = self._t + dt
        tol = 1e-12 * max(1.0, abs(t_end))
        while True:
            t_ev = self._events[0][0] if self._events else math.inf
            t_smp = self._next_sample * self._sample_period
            t_next = min(t_ev, t_smp)
            if t_next > t_end + tol:
                self._integrate_to(t_end)
                break
            if abs(t_next - t_end) <= tol:
                t_next = t_end
            self._integrate_to(t_next)
            # sample first: a valve switching at a sample instant is seen from the next sample on
            while self._next_sample * self._sample_period <= t_next + tol:
                self._last_sample = self._sample(self._next_sample * self._sample_period)
                self._next_sample += 1
            self._apply_events(t_next)
            if t_next == t_end:
                break
        self._t = t_end
        self._t_state = t_end

    # --------------------------------------------------------------- commands

    def command(self, fibers_jammed: Mapping[str, bool] | Sequence[bool] | None = None,
                chamber_setpoints: Mapping[str, float] | Sequence[float] | None = None,
                pump_on: bool | None = None, vacuum_level: float | None = None) -> None:
        """Command valves now; each change takes effect ``valve_delay`` seconds later.

        fibers_jammed: {fiber name: True (to vacuum) | False (vent)} (a subset is fine) or one
        bool per fiber in config order. chamber_setpoints: {chamber name: Pa gauge} or one value
        per chamber, each in [0, supply_pressure]. pump_on: switch the vacuum pump. vacuum_level:
        Pa gauge in (-atmosphere, 0], the level the reservoir is regulated to (the pump pulls it
        down to the level, the regulator's relief lets atmosphere in when it is below).
        Everything is validated before anything is scheduled.
        """
        sched = []
        if fibers_jammed is not None:
            for name, v in self._items(fibers_jammed, self.fiber_names, self._fiber_index, "fibers_jammed"):
                sched.append(("fiber", self._fiber_index[name], _check_bool(f"fibers_jammed[{name!r}]", v)))
        if chamber_setpoints is not None:
            sup = self.config.supply_pressure
            for name, v in self._items(chamber_setpoints, self.chamber_names, self._chamber_index,
                                       "chamber_setpoints"):
                sp = _check_real(f"chamber_setpoints[{name!r}]", v, 0.0, sup, False, False,
                                 "Pa gauge (0 to supply_pressure)")
                sched.append(("setpoint", self._chamber_index[name], sp))
        if pump_on is not None:
            sched.append(("pump", 0, _check_bool("pump_on", pump_on)))
        if vacuum_level is not None:
            lv = _check_real("vacuum_level", vacuum_level, -self._atm, 0.0, True, False, "Pa gauge")
            sched.append(("vacuum", 0, self._atm + lv))
        t_eff = self._t + self.config.valve_delay
        for kind, idx, value in sched:
            heapq.heappush(self._events, (t_eff, self._seq, kind, idx, value))
            self._seq += 1
        if self.config.valve_delay == 0.0:
            self._apply_events(self._t)

    @staticmethod
    def _items(values, names, index, what):
        if isinstance(values, Mapping):
            unknown = [k for k in values if k not in index]
            if unknown:
                raise ModelError(f"{what}: unknown channel(s) {unknown!r}; known: {list(names)!r}")
            return list(values.items())
        if isinstance(values, (str, bytes)):
            raise ModelError(f"{what} = {values!r} must be a mapping or a sequence of {len(names)} values")
        try:
            vals = list(values)
        except TypeError:
            raise ModelError(f"{what} = {values!r} must be a mapping or a sequence of {len(names)} values") from None
        if len(vals) != len(names):
            raise ModelError(f"{what} has {len(vals)} values, the board has {len(names)}: {list(names)!r}")
        return list(zip(names, vals))

    def set_vacuum_level(self, pressure: float) -> None:
        """Set the vacuum level (Pa gauge, in (-atmosphere, 0]); same as command(vacuum_level=...)."""
        self.command(vacuum_level=pressure)

    def vent_all(self) -> None:
        """Fail-safe: every fiber valve to atmosphere, every chamber setpoint to 0 (exhaust).
        Takes effect after the valve delay like any command; stuck valves stay stuck."""
        self.command(fibers_jammed=[False] * self._nf, chamber_setpoints=[0.0] * self._nc)

    # --------------------------------------------------------------- faults

    def set_leak(self, channel: str, conductance: float) -> None:
        """Fault injection, effective immediately: an orifice to atmosphere on a chamber, a fiber
        line or the reservoir ("reservoir"), of sonic conductance C (m^3/(s Pa)); 0 removes it."""
        c = _check_real(f"leak conductance on {channel!r}", conductance, 0.0, 1e-5, False, False, "m^3/(s Pa)")
        if channel in self._fiber_index:
            self._fiber_leak[self._fiber_index[channel]] = c
        elif channel in self._chamber_index:
            self._chamber_leak[self._chamber_index[channel]] = c
        elif channel == RESERVOIR:
            self._reservoir_leak = c
        else:
            raise ModelError(f"set_leak: unknown channel {channel!r}; known: "
                             f"{list(self.chamber_names) + list(self.fiber_names) + [RESERVOIR]!r}")
        self._apply_configuration()

    def set_stuck(self, channel: str, mode: str | None) -> None:
        """Fault injection, effective immediately: a fiber valve stuck at "vacuum" or "vent", a
        chamber regulator stuck "closed", at "supply" (fully open) or "exhaust"; None frees it."""
        if channel in self._fiber_index:
            self._fiber_stuck[self._fiber_index[channel]] = _check_choice(
                f"stuck mode for {channel!r}", mode, FIBER_STUCK_MODES)
        elif channel in self._chamber_index:
            self._reg_stuck[self._chamber_index[channel]] = _check_choice(
                f"stuck mode for {channel!r}", mode, REGULATOR_STUCK_MODES)
        else:
            raise ModelError(f"set_stuck: unknown channel {channel!r}; known: "
                             f"{list(self.chamber_names) + list(self.fiber_names)!r}")
        self._apply_configuration()

    def faults(self) -> list[str]:
        """Active faults, one human-readable line each (empty list: none)."""
        out = []
        for name, c in zip(self.chamber_names + self.fiber_names, self._chamber_leak + self._fiber_leak):
            if c > 0:
                out.append(f"leak on {name}: C = {c:.3g} m^3/(s Pa) to atmosphere")
        if self._reservoir_leak > 0:
            out.append(f"leak on {RESERVOIR}: C = {self._reservoir_leak:.3g} m^3/(s Pa) to atmosphere")
        for name, s in zip(self.chamber_names, self._reg_stuck):
            if s is not None:
                out.append(f"regulator {name} stuck {s}")
        for name, s in zip(self.fiber_names, self._fiber_stuck):
            if s is not None:
                out.append(f"valve {name} stuck at {s}")
        return out

    # --------------------------------------------------------------- outputs

    @property
    def time(self) -> float:
        """Simulated time (s)."""
        return self._t

    @property
    def integrator_steps(self) -> int:
        """Steps taken by the integrator so far (for benchmarks)."""
        return int(self._stepper.n_steps)

    def _snapshot(self, truth):
        """Valve state for a Reading: as driven (commanded) or as it physically is (truth)."""
        jam = self._fiber_effective() if truth else list(self._fiber_cmd)
        fixed = [r[4] if truth else None for r in self._regs]
        return (jam, list(self._setpoint), fixed, self._pump_on, self._p_ult)

    def _reading(self, t, y, noise, snap):
        nc = self._nc
        jam, setpoint, fixed, pump_on, level = snap
        atm = self._atm
        g = y - atm
        if noise is not None:
            g = g + noise
        gl = g.tolist()
        yl = y.tolist()
        opening = {}
        for (i, _, _, inv_band, _), fx in zip(self._regs, fixed):
            if fx is not None:
                u = fx
            else:
                e = (setpoint[i] - (yl[i] - atm)) * inv_band
                u = min(1.0, max(-1.0, e))
            opening[self.chamber_names[i]] = float(u)
        return Reading(
            time=float(t),
            fiber_pressure={n: gl[nc + j] for j, n in enumerate(self.fiber_names)},
            chamber_pressure={n: gl[i] for i, n in enumerate(self.chamber_names)},
            reservoir_pressure=gl[self._ires],
            fiber_jammed={n: bool(jam[j]) for j, n in enumerate(self.fiber_names)},
            chamber_setpoint={n: float(setpoint[i]) for i, n in enumerate(self.chamber_names)},
            regulator_opening=opening,
            pump_on=bool(pump_on),
            vacuum_level=level - atm,
        )

    def _sample(self, t):
        """Take a sensor sample now (noise drawn now, in a fixed order); build the Reading lazily."""
        std = self.config.noise_std
        noise = self._rng.normal(0.0, std, self._n) if std > 0 else None
        return (t, self._y, noise, self._snapshot(truth=False))

    def read(self) -> Reading:
        """The latest sensor sample (taken at a multiple of 1/sensor_rate, at or before now)."""
        s = self._last_sample
        if not isinstance(s, Reading):
            s = self._last_sample = self._reading(*s)
        return s

    def true_state(self) -> Reading:
        """The noiseless state now, with the physical valve positions (stuck valves included)."""
        return self._reading(self._t, self._y, None, self._snapshot(truth=True))

    def state_vector(self) -> np.ndarray:
        """Absolute pressures (Pa): chambers, then fibers (config order), then the reservoir."""
        return self._y.copy()

    def gas_mass(self) -> float:
        """Total gas mass in chambers, fiber lines and reservoir (kg), p V = m R T."""
        y = self._y.tolist()
        nc = self._nc
        m = sum(c * p for c, p in zip(self._cap_fixed[nc:], y[nc:]))
        for i in range(nc):
            V, _, _ = self._chamber_volume(i, y[i] - self._atm)
            m += V * y[i] / self._rt
        return m
