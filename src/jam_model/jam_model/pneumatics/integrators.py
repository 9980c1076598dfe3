"""Time integrators of the board's ODE, behind one small protocol.

An integrator is built for a system ``dy/dt = f(y)`` given as two callables, ``rhs(y)`` and
``rhs_jac(y) -> (f, J)`` (absolute pressures in Pa, f in Pa/s, J in 1/s; no validation, they may
return non-finite values for nonphysical states), and offers

    reset(t, y)      restart from state y at time t (a switching instant: the right-hand side
                     is discontinuous there)
    value_at(T)      the state at T >= the last T (s), integrating as far as needed
    n_steps          steps taken so far

``make_integrator(method, rhs, rhs_jac, rtol, atol, step)`` picks one: ``"implicit"``
(RODAS3 / backward Euler, this package), ``"explicit_euler"`` (benchmarks only) or a
``scipy.integrate`` solver (``"LSODA"``, ``"Radau"``, ``"BDF"``, ``"RK45"``).
"""

from __future__ import annotations

import math
from typing import Callable, Protocol

import numpy as np
from scipy.linalg.lapack import dgetrf as _getrf, dgetrs as _getrs

from ._checks import ModelError

__all__ = ["Integrator", "make_integrator"]


class Integrator(Protocol):
    n_steps: int

    def reset(self, t: float, y: np.ndarray) -> None: ...

    def value_at(self, T: float) -> np.ndarray: ...


class _Implicit:
    """This package's integrator ("implicit"): two schemes for two uses.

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

    def __init__(self, rhs, rhs_jac, rtol, atol, step):
        self.rhs, self.rhs_jac = rhs, rhs_jac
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
        n = y.size
        lu, piv, info = _getrf(np.eye(n) * (2.0 / h) - J)
        if info != 0:
            return np.full(n, np.nan), np.full(n, np.inf)
        k1 = _getrs(lu, piv, f0)[0]
        k2 = _getrs(lu, piv, f0 + (4.0 / h) * k1)[0]
        y3 = y + 2.0 * k1
        d12 = (k1 - k2) * (1.0 / h)
        k3 = _getrs(lu, piv, self.rhs(y3) + d12)[0]
        y4 = y3 + k3
        k4 = _getrs(lu, piv, self.rhs(y4) + d12 - (8.0 / (3.0 * h)) * k3)[0]
        return y4 + k4, k4

    def _adaptive_step(self):
        y = self.y
        if self.fJ is None:
            self.fJ = self.rhs_jac(y)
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
                fJ_new = self.rhs_jac(ynew)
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
        eye = np.eye(y.size)
        z = y
        f, J = self.rhs_jac(z)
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
                    ft, Jt = self.rhs_jac(zt)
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

    def __init__(self, rhs, step):
        self.rhs = rhs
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
                y = y + h * self.rhs(y)
                self.n_steps += 1
                if not np.all(np.isfinite(y)):
                    break
        self.t, self.y = T, y
        return y


class _Scipy:
    """A persistent scipy OdeSolver, restarted at every switching instant, dense output between."""

    def __init__(self, rhs, rhs_jac, method, rtol, atol, step):
        from scipy import integrate

        self.cls = getattr(integrate, method)
        self.method = method
        self.rhs, self.rhs_jac = rhs, rhs_jac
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
        return self.rhs(y)

    def _jac(self, t, y):
        return self.rhs_jac(y)[1]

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



def make_integrator(method: str, rhs: Callable, rhs_jac: Callable, rtol: float, atol: float,
                    step: float | None) -> Integrator:
    """The integrator for ``method`` on the system (rhs, rhs_jac); see the module docstring."""
    if method == "implicit":
        return _Implicit(rhs, rhs_jac, rtol, atol, step)
    if method == "explicit_euler":
        return _ExplicitEuler(rhs, step)
    return _Scipy(rhs, rhs_jac, method, rtol, atol, step)
