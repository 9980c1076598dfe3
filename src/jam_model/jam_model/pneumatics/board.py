"""The simulated board: valves, chambers, fiber sleeves, vacuum reservoir, sensors, faults.

Pure (numpy, scipy): no rclpy, no message types. Public pressures are Pa gauge (relative to
``PneumaticConfig.atmosphere``), the state is absolute pressure (Pa). ``docs/pneumatics.md``.
"""

from __future__ import annotations

import heapq
import math
import weakref
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
from scipy.optimize import brentq

from ._checks import (FIBER_STUCK_MODES, METHODS, REGULATOR_STUCK_MODES, RESERVOIR, RHO_REF, T_REF,
                      ModelError, _check_bool, _check_choice, _check_real)
from .config import PneumaticConfig
from .flow import _flow_scalar
from .integrators import make_integrator
from ..versions import LSODA_REENTRANT_SINCE, default_method, lsoda_is_reentrant

__all__ = ["Reading", "PneumaticSim"]

# Boards alive in this process: scipy < 1.17's LSODA can serve only one of them (jam_model.versions).
_LIVE: "weakref.WeakSet[PneumaticSim]" = weakref.WeakSet()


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


class PneumaticSim:
    """The simulated board's engine. Deterministic for a given seed; much faster than real time.

    method:
      "auto"            (default) "LSODA" where scipy's is re-entrant (scipy >= 1.17), else
                        "implicit": jam_model.versions.default_method();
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

    def __init__(self, config: PneumaticConfig, seed: int = 0, *, method: str = "auto",
                 rtol: float = 1e-5, atol: float = 1.0, step: float | None = None):
        if not isinstance(config, PneumaticConfig):
            raise ModelError(f"config = {config!r} must be a PneumaticConfig")
        if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ModelError(f"seed = {seed!r} must be a non-negative integer")
        if method == "auto":
            method = default_method()
        if method not in METHODS:
            raise ModelError(f"method = {method!r} must be one of {METHODS} or 'auto'")
        if method == "LSODA" and not lsoda_is_reentrant() and any(
                sim.method == "LSODA" for sim in list(_LIVE)):
            import scipy

            raise ModelError(f"scipy {scipy.__version__}'s LSODA is not re-entrant (before scipy "
                             f"{LSODA_REENTRANT_SINCE}): a second PneumaticSim with method='LSODA' in one process "
                             f"would fail; use method='implicit' or 'auto', or scipy >= {LSODA_REENTRANT_SINCE}")
        rtol = _check_real("rtol", rtol, 1e-14, 1.0, False, False)
        atol = _check_real("atol", atol, 0.0, 1e5, True, False, "Pa")
        if step is not None:
            step = _check_real("step", step, 0.0, 10.0, True, False, "s")
        self.config = cfg = config
        self.method = method
        _LIVE.add(self)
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
        # per chamber: indices of the fibers its volume law reads, and their (physical) pattern
        self._law_fibers = [tuple(self._fiber_index[f] for f in c.law.fibers) if c.law is not None else ()
                            for c in cfg.chambers]
        self._patterns = None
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
        self._stepper = make_integrator(method, lambda y: self._rhs(y, check=False),
                                        lambda y: self._rhs_jac(y, check=False), rtol, atol, step)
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
        effective = self._fiber_effective()
        self._repattern([tuple(effective[j] for j in idx) for idx in self._law_fibers])
        for j, jam in enumerate(effective):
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

    def _repattern(self, patterns):
        """New fiber patterns of the chambers (at a switching instant). A chamber whose pattern
        changes keeps its gas: its pressure jumps to p' with p' V(p', new) = p V(p, old)
        (isothermal, p absolute), since the volume law is quasi-static in the pattern."""
        old, self._patterns = self._patterns, patterns
        if old is None:
            return
        y = None
        atm = self._atm
        for i, (a, b) in enumerate(zip(old, patterns)):
            if a == b:
                continue
            if y is None:
                y = self._y.copy()
            p = float(y[i])
            self._patterns[i] = a
            m_rt = p * self._chamber_volume(i, p - atm)[0]    # m R T, Pa m^3
            self._patterns[i] = b

            def excess(q, i=i, m_rt=m_rt):
                return q * self._chamber_volume(i, q - atm)[0] - m_rt
            lo, hi = p, p
            while excess(lo) > 0.0:
                lo *= 0.5
            while excess(hi) < 0.0:
                hi *= 2.0
            y[i] = brentq(excess, lo, hi, xtol=1e-9, rtol=4 * np.finfo(float).eps) if lo < hi else p
        if y is not None:
            self._y = y
            lo, hi = self._bounds
            self._bounds = (min(lo, float(y.min())), max(hi, float(y.max())))
            self._margin = 0.01 * (self._bounds[1] - self._bounds[0])

    def _chamber_volume(self, i, pg):
        """V(pg) + tubing (m^3), dV/dp, d2V/dp2 of chamber i at gauge pressure pg, for its
        current fiber pattern, from the law's analytic derivatives (a difference quotient
        across the stretch laws' kink at 0 Pa would halve dV/dp there)."""
        c = self._chambers[i]
        V, dV, d2V = c.law(pg, self._patterns[i])
        if not (math.isfinite(V) and math.isfinite(dV) and math.isfinite(d2V)) or V <= 0.0:
            raise ModelError(f"chamber {c.name} volume law at {pg:g} Pa returned {(V, dV, d2V)!r}: V must be "
                             f"finite and > 0 m^3 and its derivatives finite")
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
