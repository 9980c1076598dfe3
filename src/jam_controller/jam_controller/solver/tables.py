"""Per-segment tables: candidates, spline tables of the local tip transform in the stretch,
exact coarse grids, Lipschitz data of the pruning bound, stretch <-> pressure.

Per candidate the local tip transform ``T(lam)`` (12 entries) is evaluated with the kinematics
module's own functions at ``TABLE_NODES`` stretches on ``[1, lam_max]`` and interpolated by a
cubic spline (its deviation from the exact functions is measured at construction:
``table_error``).
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

from jam_model.actuator import pressure_from_stretch, stretch_from_pressure
from jam_model.errors import ModelError
from jam_model.kinematics import Mode, arc_transform, curvature_and_arc_length
from jam_model.params import OgdenParams, SegmentParams

from .candidates import segment_candidates

TABLE_NODES = 257           # spline knots per candidate over [1, lam_max]
LIPSCHITZ_SAFETY = 1.05     # margin on Lipschitz constants estimated from dense tables
POW_INDEX = np.array([[0, 1, 2, 3], [1, 2, 3, 3], [2, 3, 3, 3]])
POW_MULT = np.array([[1.0, 1.0, 1.0, 1.0], [3.0, 2.0, 1.0, 0.0], [6.0, 2.0, 0.0, 0.0]])


def power_rows(t: np.ndarray) -> np.ndarray:
    """(B, 3, 4): rows [t^3, t^2, t, 1], d/dt of it, d2/dt2 of it (for cubic coefficients)."""
    tp = np.stack([t * t * t, t * t, t, np.ones_like(t)], axis=1)
    return tp[:, POW_INDEX] * POW_MULT



class SegmentTable:
    """Candidates and spline tables of one segment (built with the kinematics module)."""

    def __init__(self, index: int, seg: SegmentParams, ogden: OgdenParams, pressure_max: float,
                 nominal_pressure: float):
        self.index = index
        self.seg = seg
        self.ogden = ogden
        self.pressure_max = pressure_max
        self.lam_max = float(stretch_from_pressure(pressure_max, ogden, seg.inner_radius, seg.wall_thickness))
        self.lam_nominal = float(stretch_from_pressure(nominal_pressure, ogden, seg.inner_radius,
                                                       seg.wall_thickness))
        self.candidates = segment_candidates(seg, index)
        C = len(self.candidates)
        self.mode = np.array([int(c.mode) for c in self.candidates])
        self.direction = np.array([c.direction for c in self.candidates])
        self.half_angle = np.array([c.half_angle for c in self.candidates])
        self.n_jammed = np.array([c.n_jammed for c in self.candidates])
        self.bend = np.nonzero(self.mode == int(Mode.BEND))[0]
        self.extend = int(np.nonzero(self.mode == int(Mode.EXTEND))[0][0])   # the empty pattern
        # pose search uses every class but LOCKED: a LOCKED segment is the straight segment of
        # rest length, i.e. EXTEND at zero pressure, which has fewer fibers (so never wins).
        self.pose = np.nonzero(self.mode != int(Mode.LOCKED))[0]
        self.patterns = [np.array(c.pattern, dtype=bool) for c in self.candidates]

        n = TABLE_NODES
        self.nodes = np.linspace(1.0, self.lam_max, n)
        self.dl = (self.lam_max - 1.0) / (n - 1)
        T = np.empty((C, n, 4, 4))
        theta = np.empty((C, n))
        s_tab = np.empty((C, n))
        for k, c in enumerate(self.candidates):
            kappa, s = self._kappa_s(k, self.nodes)
            T[k] = arc_transform(kappa, np.full(n, c.direction), s)
            theta[k] = kappa * s
            s_tab[k] = s
        self.theta = theta
        for k in self.bend:
            if np.any(np.diff(theta[k]) <= 0.0):
                raise ModelError(f"segments[{index}]: bend angle not increasing with stretch for candidate "
                                 f"{self.candidates[k].jammed}; the planner needs a monotone stable branch")
        self.theta_max = theta[:, -1].copy()
        self.b_dir = self.direction[self.bend].copy()
        self.b_tmax = self.theta_max[self.bend].copy()
        self.b_nj = self.n_jammed[self.bend].copy()
        kappa_n, s_n = zip(*(self._kappa_s(k, np.array([self.lam_nominal])) for k in range(C)))
        self.theta_nominal = np.array([float(a[0] * b[0]) for a, b in zip(kappa_n, s_n)])
        y = T[:, :, :3, :].reshape(C, n, 12)
        spl = CubicSpline(self.nodes, np.moveaxis(y, 1, 0), axis=0)
        # spl.c: (4, n-1, C, 12) -> (C, n-1, 4, 12), highest power first
        self.coef = np.ascontiguousarray(np.transpose(spl.c, (2, 1, 0, 3)))
        self._coef_flat = self.coef.reshape(C * (n - 1), 4, 12)
        self._inv_dl = 1.0 / self.dl
        # Lipschitz data per candidate, from dense evaluation of the spline derivative
        fine = np.linspace(1.0, self.lam_max, 8 * (n - 1) + 1)
        dy = spl(fine, 1)                                  # (m, C, 12)
        dt = dy[..., [3, 7, 11]]
        self.speed = LIPSCHITZ_SAFETY * np.linalg.norm(dt, axis=-1).max(axis=0)       # |dt/dlam|
        self.omega = LIPSCHITZ_SAFETY * np.abs(np.gradient(theta, self.nodes, axis=1)).max(axis=1)
        self.reach = np.linalg.norm(T[:, :, :3, 3], axis=-1).max(axis=1)                 # max chord
        self.arc_max = float(s_tab.max())
        self._grids: dict = {}
        # accuracy of the tables at the interval midpoints, against the exact functions
        mid = 0.5 * (self.nodes[1:] + self.nodes[:-1])
        t_err, th_err = 0.0, 0.0
        for k in range(C):
            kappa, s = self._kappa_s(k, mid)
            Tm = arc_transform(kappa, np.full(mid.size, self.candidates[k].direction), s)
            approx = self.local(np.full(mid.size, k), mid)
            t_err = max(t_err, float(np.abs(approx - Tm[:, :3, :]).max()))
            th_err = max(th_err, float(np.abs(np.interp(mid, self.nodes, theta[k]) - kappa * s).max()))
        self.table_error = t_err                # max |spline - exact| over the 12 transform entries
        self.theta_linear = th_err <= 1e-12     # bend angle exactly linear in the stretch

    def _kappa_s(self, k: int, lam):
        c = self.candidates[k]
        kappa, s = curvature_and_arc_length(lam, c.mode, c.half_angle, self.seg.length, self.seg.fiber_radius)
        return np.asarray(kappa, dtype=float), np.asarray(s, dtype=float)

    def exact_local(self, k: int, lam: float) -> np.ndarray:
        """Local tip transform (4, 4) with the kinematics module's functions."""
        kappa, s = self._kappa_s(k, np.array([lam]))
        return np.asarray(arc_transform(kappa[0], self.candidates[k].direction, s[0]), dtype=float)

    def local(self, ci: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """Spline-interpolated local transforms (B, 3, 4) for candidate indices ci at stretches lam."""
        j = ((lam - 1.0) * self._inv_dl).astype(np.intp)
        np.minimum(np.maximum(j, 0, out=j), TABLE_NODES - 2, out=j)
        t = lam - self.nodes[j]
        c = self._coef_flat.take(ci * (TABLE_NODES - 1) + j, axis=0)     # (B, 4, 12)
        P = np.empty((lam.shape[0], 1, 4))
        t2 = t * t
        P[:, 0, 0], P[:, 0, 1], P[:, 0, 2], P[:, 0, 3] = t2 * t, t2, t, 1.0
        return (P @ c).reshape(-1, 3, 4)

    def local_derivatives(self, ci: np.ndarray, lam: np.ndarray):
        """Spline local transforms and their first and second stretch derivatives, (B, 3, 4) each."""
        j = ((lam - 1.0) * self._inv_dl).astype(np.intp)
        np.minimum(np.maximum(j, 0, out=j), TABLE_NODES - 2, out=j)
        t = lam - self.nodes[j]
        c = self._coef_flat.take(ci * (TABLE_NODES - 1) + j, axis=0)     # (B, 4, 12)
        out = (power_rows(t) @ c).reshape(-1, 3, 3, 4)
        return out[:, 0], out[:, 1], out[:, 2]

    def grid(self, G: int):
        """(lam grid (G,), R (Cp, G, 3, 3), t (Cp, G, 3)) over the pose candidates, exact."""
        g = self._grids.get(G)
        if g is None:
            lam = np.linspace(1.0, self.lam_max, G)
            R = np.empty((self.pose.size, G, 3, 3))
            t = np.empty((self.pose.size, G, 3))
            for a, k in enumerate(self.pose):
                kappa, s = self._kappa_s(int(k), lam)
                T = arc_transform(kappa, np.full(G, self.candidates[k].direction), s)
                R[a], t[a] = T[:, :3, :3], T[:, :3, 3]
            g = (lam, R, t)
            self._grids[G] = g
        return g

    def pressure(self, lam: float) -> float:
        """Pressure (Pa) holding stretch lam, clipped to [0, pressure_max] (exact at the ends)."""
        if lam <= 1.0:
            return 0.0
        if lam >= self.lam_max:
            return self.pressure_max
        p = float(pressure_from_stretch(lam, self.ogden, self.seg.inner_radius, self.seg.wall_thickness))
        return min(max(p, 0.0), self.pressure_max)

    def lam_for_theta(self, k: int, theta: float) -> float:
        """Stretch giving bend angle theta for BEND candidate k, from the table (piecewise
        linear; exact for the linear bend law theta = L (lam - 1) / (r (1 + cos delta)))."""
        if theta <= 0.0:
            return 1.0
        if theta >= self.theta_max[k]:
            return self.lam_max
        return float(np.interp(theta, self.theta[k], self.nodes))
