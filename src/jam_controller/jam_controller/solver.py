"""Planner core: from a target (tip direction or tip pose) to per-segment jamming patterns and
chamber pressures.  Pure numpy/scipy on top of :mod:`jam_model`; no ROS, no message types.

See ``docs/planner.md`` for the formulation.  In short:

* A plan is, per segment, a binary pattern of jammed fibers and a chamber pressure in
  ``[0, pressure_max]`` (``pressure_max`` strictly below the limit point ``P_max``).
* The 2^q patterns of a segment fall into a few kinematic classes (same mode, bend direction
  and taut half-angle): one *candidate* per class, represented by its pattern with the fewest
  jammed fibers (ties: the lexicographically smallest tuple of jammed fiber indices).
* The continuous variable of a segment is its stretch ``lam`` on the stable branch
  ``[1, lam(pressure_max)]`` (monotone in the pressure; the pressure sent is
  ``pressure_from_stretch(lam)``).  Per candidate, the local tip transform ``T(lam)`` is
  tabulated at construction with the kinematics module's own functions and interpolated by
  a cubic spline (deviation ~2e-9, checked: ``table_error``) for the inner loops; every pose
  plan is re-evaluated with ``forward_kinematics``, and the errors reported are those.
* Direction targets: nearest bend direction (smallest error), bend angle inverted on the
  stable branch, clamped at pressure_max.
* Pose targets: coarse vectorized grid over all candidate combinations, branch-and-bound
  with a Lipschitz lower bound, batched bounded damped-Newton polish.
* :func:`exhaustive_pose_search` is the brute-force reference (all raw patterns, a fine
  pressure grid, ``forward_kinematics`` throughout, scipy ``least_squares`` polish).
"""

from __future__ import annotations

import functools
import itertools
import math
import numbers
import time
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.optimize import least_squares

from jam_model.actuator import limit_point, pressure_from_stretch, stretch_from_pressure
from jam_model.errors import ModelError
from jam_model.kinematics import (Mode, arc_transform, classify_patterns, curvature_and_arc_length,
                                  forward_kinematics, pattern_geometry)
from jam_model.params import OgdenParams, SegmentParams

from .plan_status import Status

__all__ = ["Status", "PlanResult", "Candidate", "ChainSolver", "exhaustive_pose_search",
           "segment_candidates"]

_TWO_PI = 2.0 * math.pi
#: Tolerance (rad) for grouping patterns into kinematic classes.
CLASS_TOLERANCE = 1e-9
#: Two plans whose pose cost differs by less than this (m) are a tie (fibers, then pressure).
TIE_TOLERANCE = 1e-7
#: m, a polished cost below this is converged (far below TIE_TOLERANCE)
_COST_FLOOR = 1e-10
#: Largest number of fibers per segment (2^q patterns are enumerated at construction).
MAX_FIBERS = 16
_TABLE_NODES = 257           # spline knots per candidate over [1, lam_max]
_LIPSCHITZ_SAFETY = 1.05     # margin on Lipschitz constants estimated from dense tables


@dataclass
class PlanResult:
    """The answer to one target.

    ``tip`` is the predicted tip (4x4) in the planning frame (the frame ``base`` is given in;
    the chain base frame when ``base`` is None), from the kinematics module.  For INVALID
    targets the plan is empty (no fiber jammed, zero pressures), ``tip`` is the rest pose and
    both errors are ``inf``; ``message`` gives the reason.
    """

    status: Status
    patterns: list                  # one bool array per segment
    pressures: np.ndarray           # (n_seg,) Pa gauge, in [0, pressure_max]
    tip: np.ndarray                 # (4, 4)
    position_error: float           # m (0 for direction targets: no position target)
    orientation_error: float        # rad
    solve_time: float               # s, wall time
    candidates: int                 # direction: candidates compared; pose: combinations polished
    message: str
    stretches: np.ndarray | None = None   # (n_seg,) the stretch the plan was solved for
    stats: dict = field(default_factory=dict)

    @property
    def n_jammed(self) -> int:
        return int(sum(int(np.count_nonzero(p)) for p in self.patterns))


@dataclass(frozen=True)
class Candidate:
    """One kinematic class of the patterns of a segment."""

    segment: int
    index: int                    # position in ChainSolver.candidates[segment]
    mode: Mode
    direction: float              # rad in [0, 2 pi) (0 unless BEND)
    half_angle: float             # rad (0 unless BEND)
    pattern: tuple                # representative (bool per fiber)
    n_jammed: int
    members: int                  # number of raw patterns in the class

    @property
    def jammed(self) -> tuple:
        return tuple(i for i, b in enumerate(self.pattern) if b)


# --------------------------------------------------------------------------- small helpers
def _circ_dist(a, b):
    """|a - b| on the circle, in [0, pi]."""
    d = np.mod(np.asarray(a, dtype=float) - np.asarray(b, dtype=float) + math.pi, _TWO_PI) - math.pi
    return np.abs(d)


def _wrap(a):
    """a wrapped to (-pi, pi]."""
    return math.pi - np.mod(math.pi - np.asarray(a, dtype=float), _TWO_PI)


def _angle3(u, v) -> float:
    """Angle (rad) between two 3-vectors, accurate near 0 and pi."""
    ux, uy, uz = float(u[0]), float(u[1]), float(u[2])
    vx, vy, vz = float(v[0]), float(v[1]), float(v[2])
    cx, cy, cz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    return math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz), ux * vx + uy * vy + uz * vz)


def _rotation_angle(Ra, Rb):
    """Angle (rad) of Ra^T Rb, accurate near 0 (uses the skew part as well as the trace)."""
    M = np.swapaxes(Ra, -1, -2) @ Rb
    tr = M[..., 0, 0] + M[..., 1, 1] + M[..., 2, 2]
    s = np.stack([M[..., 2, 1] - M[..., 1, 2], M[..., 0, 2] - M[..., 2, 0], M[..., 1, 0] - M[..., 0, 1]], -1)
    return np.arctan2(0.5 * np.linalg.norm(s, axis=-1), 0.5 * (tr - 1.0))


def _rotvec(M):
    """Rotation vectors (B, 3) of rotation matrices (B, 3, 3) via Shepperd's quaternion."""
    m00, m11, m22 = M[:, 0, 0], M[:, 1, 1], M[:, 2, 2]
    tr = m00 + m11 + m22
    cand = np.stack([tr, m00, m11, m22], axis=1)
    k = np.argmax(cand, axis=1)
    q = np.empty((M.shape[0], 4))          # (w, x, y, z)
    # case 0: w largest
    for case in range(4):
        sel = k == case
        if not sel.any():
            continue
        A = M[sel]
        if case == 0:
            t = 1.0 + A[:, 0, 0] + A[:, 1, 1] + A[:, 2, 2]
            s = 0.5 / np.sqrt(t)
            q[sel] = np.stack([0.25 / s, (A[:, 2, 1] - A[:, 1, 2]) * s, (A[:, 0, 2] - A[:, 2, 0]) * s,
                               (A[:, 1, 0] - A[:, 0, 1]) * s], 1)
        elif case == 1:
            t = 1.0 + A[:, 0, 0] - A[:, 1, 1] - A[:, 2, 2]
            s = 0.5 / np.sqrt(t)
            q[sel] = np.stack([(A[:, 2, 1] - A[:, 1, 2]) * s, 0.25 / s, (A[:, 0, 1] + A[:, 1, 0]) * s,
                               (A[:, 0, 2] + A[:, 2, 0]) * s], 1)
        elif case == 2:
            t = 1.0 - A[:, 0, 0] + A[:, 1, 1] - A[:, 2, 2]
            s = 0.5 / np.sqrt(t)
            q[sel] = np.stack([(A[:, 0, 2] - A[:, 2, 0]) * s, (A[:, 0, 1] + A[:, 1, 0]) * s, 0.25 / s,
                               (A[:, 1, 2] + A[:, 2, 1]) * s], 1)
        else:
            t = 1.0 - A[:, 0, 0] - A[:, 1, 1] + A[:, 2, 2]
            s = 0.5 / np.sqrt(t)
            q[sel] = np.stack([(A[:, 1, 0] - A[:, 0, 1]) * s, (A[:, 0, 2] + A[:, 2, 0]) * s,
                               (A[:, 1, 2] + A[:, 2, 1]) * s, 0.25 / s], 1)
    q *= np.where(q[:, :1] < 0.0, -1.0, 1.0)
    v = q[:, 1:]
    nv = np.linalg.norm(v, axis=1)
    ang = 2.0 * np.arctan2(nv, q[:, 0])
    scale = np.where(nv > 1e-300, ang / np.where(nv > 1e-300, nv, 1.0), 2.0)
    return v * scale[:, None]


def quaternion_to_matrix(q) -> np.ndarray:
    """Rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = (float(c) for c in q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _check_base(base) -> np.ndarray:
    if base is None:
        return np.eye(4)
    try:
        B = np.array(base, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"base must be a 4x4 homogeneous transform, got {base!r}") from exc
    if B.shape != (4, 4) or not np.isfinite(B).all():
        raise ModelError(f"base must be a finite 4x4 homogeneous transform, got shape {B.shape}")
    R = B[:3, :3]
    if not np.allclose(B[3], [0, 0, 0, 1], atol=1e-9) or not np.allclose(R.T @ R, np.eye(3), atol=1e-6) \
            or np.linalg.det(R) < 0.0:
        raise ModelError("base must be a rigid transform: rotation part orthonormal with det +1, "
                         "last row (0, 0, 0, 1)")
    return B


def _check_segments(segments) -> tuple:
    try:
        segs = tuple(segments)
    except TypeError as exc:
        raise ModelError(f"segments must be a sequence of SegmentParams, got {segments!r}") from exc
    if not segs:
        raise ModelError("segments must hold at least one SegmentParams, got an empty sequence")
    for i, s in enumerate(segs):
        if not isinstance(s, SegmentParams):
            raise ModelError(f"segments[{i}] must be a SegmentParams, got {type(s).__name__}")
        if s.n_fibers > MAX_FIBERS:
            raise ModelError(f"segments[{i}] has {s.n_fibers} fibers; the planner enumerates 2^q patterns "
                             f"and supports q <= {MAX_FIBERS}")
    return segs


def _check_pressure_max(segs, ogden, pressure_max) -> float:
    if isinstance(pressure_max, (bool, np.bool_)) or not isinstance(pressure_max, (numbers.Real, np.floating,
                                                                                      np.integer)):
        raise ModelError(f"pressure_max must be a real number (Pa gauge), got {pressure_max!r}")
    pm = float(pressure_max)
    if not math.isfinite(pm) or not pm > 0.0:
        raise ModelError(f"pressure_max must be finite and > 0 Pa, got {pm!r}")
    for i, s in enumerate(segs):
        _, p_lim = limit_point(ogden, s.inner_radius, s.wall_thickness)
        if not pm < p_lim:
            raise ModelError(f"pressure_max = {pm:.6g} Pa must be strictly below the limit point P_max = "
                             f"{p_lim:.6g} Pa of segments[{i}] ({s.name}); it is {pm - p_lim:.6g} Pa beyond")
    return pm


def _pattern_key(mask_bits: tuple) -> tuple:
    """Sort key: fewest jammed fibers, then the lexicographically smallest jammed-index tuple."""
    idx = tuple(i for i, b in enumerate(mask_bits) if b)
    return (len(idx), idx)


@functools.lru_cache(maxsize=64)
def _segment_classes(fiber_angles: tuple) -> tuple:
    """Group the 2^q patterns of a segment into kinematic classes (``classify_patterns``).

    Returns a tuple of (mode, direction in [0, 2 pi), half_angle, representative bits,
    members) in the order of their representatives (fewest fibers, then lexicographic)."""
    q = len(fiber_angles)
    masks = sorted(itertools.product((False, True), repeat=q), key=_pattern_key)
    arr = np.array(masks, dtype=bool).reshape(len(masks), q)
    modes, phis, deltas = classify_patterns(fiber_angles, arr)
    classes: list = []    # [mode, direction, half_angle, rep, members]
    index: dict = {}      # quantized key -> class number
    quantum = 1e3 * CLASS_TOLERANCE
    nq = int(round(_TWO_PI / quantum))
    for bits, md, ph, de in zip(masks, modes.tolist(), phis.tolist(), deltas.tolist()):
        mode = Mode(int(md))
        if mode == Mode.BEND:
            direction = float(np.mod(ph, _TWO_PI))
            if direction >= _TWO_PI - CLASS_TOLERANCE:
                direction = 0.0
            # classify_patterns can return -4e-16 for a single fiber (rounding of 2 pi - gap),
            # which curvature_and_arc_length refuses: clamp (work-around, see docs/planner.md)
            half = max(float(de), 0.0)
        else:
            direction, half = 0.0, 0.0
        kd, kh = int(round(direction / quantum)), int(round(half / quantum))
        found = None
        for dd in (-1, 0, 1):
            for dh in (-1, 0, 1):
                c = index.get((int(mode), (kd + dd) % nq, kh + dh))
                if c is not None and _circ_dist(classes[c][1], direction) <= CLASS_TOLERANCE \
                        and abs(classes[c][2] - half) <= CLASS_TOLERANCE:
                    found = c
                    break
            if found is not None:
                break
        if found is None:
            index[(int(mode), kd % nq, kh)] = len(classes)
            classes.append([mode, direction, half, bits, 1])
        else:
            classes[found][4] += 1
    return tuple(tuple(c) for c in classes)


def segment_candidates(segment: SegmentParams, index: int = 0) -> list:
    """The kinematic classes of the patterns of one segment, as :class:`Candidate` s."""
    out = []
    for k, (mode, direction, half, bits, members) in enumerate(_segment_classes(tuple(segment.fiber_angles))):
        out.append(Candidate(index, k, mode, direction, half, tuple(bits), int(sum(bits)), members))
    return out


_EYE3 = np.eye(3)
_EYE4 = np.eye(4)
_POW_INDEX = np.array([[0, 1, 2, 3], [1, 2, 3, 3], [2, 3, 3, 3]])
_POW_MULT = np.array([[1.0, 1.0, 1.0, 1.0], [3.0, 2.0, 1.0, 0.0], [6.0, 2.0, 0.0, 0.0]])


def _power_rows(t: np.ndarray) -> np.ndarray:
    """(B, 3, 4): rows [t^3, t^2, t, 1], d/dt of it, d2/dt2 of it (for cubic coefficients)."""
    tp = np.stack([t * t * t, t * t, t, np.ones_like(t)], axis=1)
    return tp[:, _POW_INDEX] * _POW_MULT


# --------------------------------------------------------------------------- per-segment tables
class _SegmentModel:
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

        n = _TABLE_NODES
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
        self.speed = _LIPSCHITZ_SAFETY * np.linalg.norm(dt, axis=-1).max(axis=0)       # |dt/dlam|
        self.omega = _LIPSCHITZ_SAFETY * np.abs(np.gradient(theta, self.nodes, axis=1)).max(axis=1)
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
        np.minimum(np.maximum(j, 0, out=j), _TABLE_NODES - 2, out=j)
        t = lam - self.nodes[j]
        c = self._coef_flat.take(ci * (_TABLE_NODES - 1) + j, axis=0)     # (B, 4, 12)
        P = np.empty((lam.shape[0], 1, 4))
        t2 = t * t
        P[:, 0, 0], P[:, 0, 1], P[:, 0, 2], P[:, 0, 3] = t2 * t, t2, t, 1.0
        return (P @ c).reshape(-1, 3, 4)

    def local_derivatives(self, ci: np.ndarray, lam: np.ndarray):
        """Spline local transforms and their first and second stretch derivatives, (B, 3, 4) each."""
        j = ((lam - 1.0) * self._inv_dl).astype(np.intp)
        np.minimum(np.maximum(j, 0, out=j), _TABLE_NODES - 2, out=j)
        t = lam - self.nodes[j]
        c = self._coef_flat.take(ci * (_TABLE_NODES - 1) + j, axis=0)     # (B, 4, 12)
        out = (_power_rows(t) @ c).reshape(-1, 3, 3, 4)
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


# --------------------------------------------------------------------------- targets
@dataclass
class _PoseTarget:
    position: np.ndarray          # (3,) in the chain base frame
    R: np.ndarray | None          # (3, 3) in the chain base frame, or None
    weight: float                 # m/rad (0 when R is None)


def _invalid_reason_vector(name, value, n):
    try:
        v = np.array(value, dtype=float)
    except (TypeError, ValueError):
        return None, f"{name} must be {n} finite numbers, got {value!r}"
    if v.shape != (n,):
        return None, f"{name} must have shape ({n},), got shape {v.shape}"
    if not np.isfinite(v).all():
        return None, f"{name} must be finite, got {v.tolist()}"
    return v, None


def _parse_pose(position, orientation, orientation_weight, base):
    p, why = _invalid_reason_vector("position", position, 3)
    if why:
        return None, why
    try:
        w = float(orientation_weight)
    except (TypeError, ValueError):
        return None, f"orientation_weight must be a number >= 0 (m/rad), got {orientation_weight!r}"
    if not math.isfinite(w) or w < 0.0:
        return None, f"orientation_weight must be finite and >= 0 (m/rad), got {w!r}"
    Rb, tb = base[:3, :3], base[:3, 3]
    R = None
    if orientation is not None:
        q, why = _invalid_reason_vector("orientation (quaternion x, y, z, w)", orientation, 4)
        if why:
            return None, why
        nq = float(np.linalg.norm(q))
        if not nq > 1e-9:
            return None, f"orientation quaternion has norm {nq:.3g}: cannot be normalized"
        R = Rb.T @ quaternion_to_matrix(q / nq)
    return _PoseTarget(Rb.T @ (p - tb), R, w if R is not None else 0.0), None


def _is_real(value) -> bool:
    """A real number (int, float, numpy scalar), not a bool nor a string that looks like one."""
    return not isinstance(value, (bool, np.bool_)) and isinstance(value, (numbers.Real, np.floating, np.integer))


def _is_integer(value) -> bool:
    return not isinstance(value, (bool, np.bool_)) and isinstance(value, (numbers.Integral, np.integer))


def _check_budget(max_time, max_candidates):
    """Reason why a pose budget is refused, or None (max_time in s, max_candidates a count)."""
    if max_time is not None:
        if not _is_real(max_time) or not float(max_time) > 0.0:
            return f"max_time must be None or a number of seconds > 0, got {max_time!r}"
    if max_candidates is not None:
        if not _is_integer(max_candidates) or int(max_candidates) < 1:
            return f"max_candidates must be None or an integer >= 1, got {max_candidates!r}"
    return None


def _check_grid_points(grid_points):
    """Reason why a coarse grid size (points per segment) is refused, or None."""
    if not _is_integer(grid_points) or int(grid_points) < 2:
        return f"grid_points must be an integer >= 2, got {grid_points!r}"
    return None


def _pose_errors(tip_chain: np.ndarray, target: _PoseTarget):
    """(position error m, orientation error rad, cost m) of a tip (chain base frame)."""
    pe = float(np.linalg.norm(tip_chain[:3, 3] - target.position))
    oe = float(_rotation_angle(tip_chain[:3, :3], target.R)) if target.R is not None else 0.0
    return pe, oe, math.hypot(pe, target.weight * oe)


def _status_pose(pe, oe, target, tol_p, tol_o, unreachable):
    if unreachable:
        return Status.UNREACHABLE
    ok = pe <= tol_p and (target.weight == 0.0 or oe <= tol_o)
    return Status.OK if ok else Status.APPROXIMATE


# --------------------------------------------------------------------------- the solver
class ChainSolver:
    """Planner for one chain of segments (see the module docstring and docs/planner.md).

    Parameters
    ----------
    segments: sequence of SegmentParams, base to tip.
    ogden: OgdenParams (None: defaults).
    pressure_max: Pa gauge, the largest chamber pressure a plan may use; must be strictly
        below the limit point P_max of every segment.
    base: (4, 4) pose of the chain base in the planning frame (None: identity).  Targets and
        the returned ``tip`` are in the planning frame.
    position_tolerance: m, pose targets within it are OK.
    orientation_tolerance: rad, direction targets (and weighted orientations) within it are OK.
    nominal_pressure: Pa in [0, pressure_max], used by ``solve_direction(...,
        use_nominal_pressure=True)``; None: min(10 kPa, pressure_max).
    grid_points: default coarse grid size per segment (in stretch) of the pose search.
    """

    def __init__(self, segments, ogden=None, pressure_max=15e3, base=None, position_tolerance=1e-3,
                 orientation_tolerance=0.05, nominal_pressure=None, grid_points=16):
        self.segments = _check_segments(segments)
        if ogden is None:
            ogden = OgdenParams()
        if not isinstance(ogden, OgdenParams):
            raise ModelError(f"ogden must be an OgdenParams or None, got {type(ogden).__name__}")
        self.ogden = ogden
        self.pressure_max = _check_pressure_max(self.segments, ogden, pressure_max)
        self.base = _check_base(base)
        self._base_identity = bool(np.array_equal(self.base, np.eye(4)))
        for name, v in (("position_tolerance", position_tolerance),
                        ("orientation_tolerance", orientation_tolerance)):
            if not isinstance(v, (numbers.Real, np.floating)) or not math.isfinite(float(v)) or not float(v) > 0:
                raise ModelError(f"{name} must be finite and > 0, got {v!r}")
        self.position_tolerance = float(position_tolerance)
        self.orientation_tolerance = float(orientation_tolerance)
        if nominal_pressure is None:
            nominal_pressure = min(10e3, self.pressure_max)
        try:
            nominal = float(nominal_pressure)
        except (TypeError, ValueError) as exc:
            raise ModelError(f"nominal_pressure must be a number (Pa), got {nominal_pressure!r}") from exc
        if not 0.0 <= nominal <= self.pressure_max:
            raise ModelError(f"nominal_pressure must be in [0, pressure_max = {self.pressure_max:.6g}] Pa, "
                             f"got {nominal!r}")
        self.nominal_pressure = nominal
        why = _check_grid_points(grid_points)
        if why:
            raise ModelError(why)
        self.grid_points = int(grid_points)
        self._first_batch = 10 ** 6       # first polish round size (all that the bound keeps)
        self._seg = [_SegmentModel(i, s, ogden, self.pressure_max, nominal) for i, s in enumerate(self.segments)]
        self.candidates = [m.candidates for m in self._seg]
        self.n_seg = len(self.segments)
        self._lam_max = np.array([m.lam_max for m in self._seg])
        #: m, upper bound of |tip - chain base|: the chord is at most the arc length.
        self.max_reach = float(sum(m.arc_max for m in self._seg))
        self._theta_linear = all(m.theta_linear for m in self._seg)
        #: largest deviation of the spline tables from the kinematics module (transform entries)
        self.table_error = float(max(m.table_error for m in self._seg))
        self._rest_locals = [m.exact_local(m.extend, 1.0) for m in self._seg]
        self._rest_tip = self._tip_from_local(self._rest_locals)
        self._empty = [np.zeros(s.n_fibers, dtype=bool) for s in self.segments]
        self._combo_cache: dict = {}
        for m in self._seg:
            m.grid(self.grid_points)

    # ------------------------------------------------------------------ common pieces
    def _tip_from_local(self, locals_: Sequence[np.ndarray]) -> np.ndarray:
        T = self.base.copy()
        for L in locals_:
            T = T @ L
        return T

    def _invalid(self, why: str, t0: float) -> PlanResult:
        return PlanResult(Status.INVALID, [p.copy() for p in self._empty], np.zeros(self.n_seg),
                          self._rest_tip.copy(), math.inf, math.inf, time.perf_counter() - t0, 0,
                          f"INVALID: {why}; nothing to execute (no fiber jammed, zero pressures)",
                          stretches=np.ones(self.n_seg))

    def invalid(self, reason: str) -> PlanResult:
        """An INVALID result (empty plan) for a target refused before solving (e.g. by a node)."""
        return self._invalid(str(reason), time.perf_counter())

    def _fk(self, patterns, pressures):
        """forward_kinematics in the chain base frame (base applied by the caller)."""
        return forward_kinematics(self.segments, patterns, np.asarray(pressures, dtype=float), self.ogden,
                                  None, samples_per_segment=0)

    def forward(self, patterns, pressures) -> np.ndarray:
        """Tip (4, 4) of a plan in the planning frame, from ``forward_kinematics``."""
        tip = np.asarray(self._fk([np.asarray(p, dtype=bool) for p in patterns], pressures).tips, dtype=float)[-1]
        return tip if self._base_identity else self.base @ tip

    # ------------------------------------------------------------------ direction targets
    def solve_direction(self, direction, use_nominal_pressure: bool = False, verify: bool = False) -> PlanResult:
        """Plan for a tip direction (3-vector in the planning frame; need not be unit).

        The vector is the direction the tip tangent (tip z axis) should point.  Per segment
        (base first, greedily): the bend direction nearest to the vector's azimuth (its
        projection on the segment's base xy-plane), then the stretch whose bend angle is the
        vector's angle from the segment's z axis projected on that candidate's bending plane
        (exactly the angle from z when the azimuth matches a class), clamped to pressure_max.
        Later segments act only if the earlier ones could not reach the direction (clamped);
        they stay at pressure 0 with no fiber jammed otherwise.  ``use_nominal_pressure``: the
        first segment bends at ``nominal_pressure`` toward the nearest direction and the
        vector's bend angle is ignored (its error is measured against the vector with its bend
        angle replaced by the achieved one, so only the azimuth mismatch counts).

        The predicted tip comes from the spline tables of the kinematics module's transforms
        (``table_error`` bounds their deviation, ~1e-10); ``verify=True`` evaluates it with
        ``forward_kinematics`` instead (about 0.1 ms more).  Either way the stretch is exact
        for the model's bend law (checked at construction; otherwise ``forward_kinematics`` is
        always used, with Newton corrections of the stretch).
        """
        t0 = time.perf_counter()
        v, why = _invalid_reason_vector("direction", direction, 3)
        if why:
            return self._invalid(why, t0)
        nv = math.sqrt(float(v @ v))
        if not nv > 1e-12:
            return self._invalid(f"direction has norm {nv:.3g}: a zero vector has no direction", t0)
        v = v / nv if self._base_identity else self.base[:3, :3].T @ (v / nv)     # chain base frame
        patterns = [p.copy() for p in self._empty]
        pressures = [0.0] * self.n_seg
        stretches = [1.0] * self.n_seg
        targets = [math.nan] * self.n_seg           # bend angle aimed at (segments not clamped)
        chosen = [None] * self.n_seg
        R = _EYE3
        compared = 0
        clamped = False
        nominal_target = None
        for i, m in enumerate(self._seg):
            vl = R.T @ v
            if math.atan2(math.hypot(vl[0], vl[1]), vl[2]) <= 1e-12:
                break
            k, lam, n_cmp, at_max, vt, th = self._direction_segment(m, vl, use_nominal_pressure)
            compared += n_cmp
            if k is not None:
                chosen[i] = k
                patterns[i] = m.patterns[k].copy()
                stretches[i] = lam
                pressures[i] = m.pressure(lam) if not use_nominal_pressure else self.nominal_pressure
                if not (at_max or use_nominal_pressure):
                    targets[i] = th
                if i + 1 < self.n_seg:
                    R = R @ m.local(np.array([k]), np.array([lam]))[0, :, :3]
            if use_nominal_pressure:
                nominal_target = vt
                break
            if not at_max:
                clamped = False
                break
            clamped = True
        if verify or not self._theta_linear:
            pose = self._fk(patterns, pressures)
            # the bend-angle tables are exact for a bend angle linear in the stretch (the model's
            # law); otherwise correct the stretch by Newton steps with the table slope
            aimed = [i for i in range(self.n_seg) if targets[i] == targets[i]]
            for _ in range(4 if aimed else 0):
                bend = np.asarray(pose.bend_angle, dtype=float).reshape(-1)
                dev = {i: float(bend[i] - targets[i]) for i in aimed}
                fix = [i for i in aimed if abs(dev[i]) > 1e-13]
                if not fix:
                    break
                for i in fix:
                    m, k = self._seg[i], chosen[i]
                    j = min(max(int((stretches[i] - 1.0) / m.dl), 0), _TABLE_NODES - 2)
                    slope = (m.theta[k, j + 1] - m.theta[k, j]) / m.dl
                    stretches[i] = min(max(stretches[i] - dev[i] / slope, 1.0), m.lam_max)
                    pressures[i] = m.pressure(stretches[i])
                pose = self._fk(patterns, pressures)
            tip_c = np.asarray(pose.tips, dtype=float)[-1]
        else:
            # spline tables of the kinematics module's transforms (error <= self.table_error)
            tip_c = None
            for i, m in enumerate(self._seg):
                if chosen[i] is None:
                    L = self._rest_locals[i]
                else:
                    L = _EYE4.copy()
                    L[:3, :] = m.local(np.array([chosen[i]]), np.array([stretches[i]]))[0]
                tip_c = L.copy() if tip_c is None else tip_c @ L
        tip = tip_c if self._base_identity else self.base @ tip_c
        zc = tip_c[:3, 2]
        ref = v if nominal_target is None else nominal_target
        err = _angle3(zc, ref)
        status = Status.OK if err <= self.orientation_tolerance else Status.APPROXIMATE
        if use_nominal_pressure:
            msg = (f"direction at nominal pressure {self.nominal_pressure:.6g} Pa: azimuth error {err:.3g} rad "
                   f"(bend angle not targeted; angle to the raw vector "
                   f"{_angle3(zc, v):.3g} rad)")
        else:
            msg = f"direction error {err:.3g} rad"
            if clamped:
                msg += " (bend angle clamped: pressure_max reached on every segment used)"
        return PlanResult(status, patterns, np.array(pressures), tip, 0.0, err, time.perf_counter() - t0,
                          compared, f"{status.name}: {msg}", stretches=np.array(stretches))

    def _direction_segment(self, m: _SegmentModel, v: np.ndarray, nominal: bool):
        """Best (candidate, stretch) of one segment for unit vector v (its base frame).

        Returns (k or None for straight, lam, compared, clamped at lam_max, nominal target)."""
        vx, vy, vz = float(v[0]), float(v[1]), float(v[2])
        rho = math.hypot(vx, vy)
        phi = math.atan2(vy, vx)
        b = m.bend
        if b.size == 0:
            return None, 1.0, 1, False, v, 0.0
        if nominal:
            if rho <= 1e-12:
                return None, 1.0, 1, False, v, 0.0
            d = _circ_dist(phi, m.direction[b])
            # nearest direction, then fewest fibers, then the tightest taut pair, then candidate
            # order.  Not because it bends most: with the paper's rule theta = L (lam - 1) /
            # (r (1 + cos delta)) the widest pair (delta near 90 deg) bends most at a given
            # pressure.  The tightest is preferred because that rule is least credible for wide
            # pairs (two taut fibers far apart carry the tension of the whole arc between them).
            order = np.lexsort((np.arange(b.size), np.round(m.half_angle[b], 9), m.n_jammed[b],
                                d > d.min() + CLASS_TOLERANCE))
            k = int(b[order[0]])
            th = float(m.theta_nominal[k])
            vt = np.array([math.sin(th) * math.cos(phi), math.sin(th) * math.sin(phi), math.cos(th)])
            return k, m.lam_nominal, int(b.size), False, vt, th
        theta = math.atan2(rho, vz)
        dphi = _wrap(phi - m.b_dir)
        cd = np.cos(dphi)
        o = rho * np.sin(dphi)                                # out of the candidate's bending plane
        th_proj = np.arctan2(rho * cd, vz)                    # in-plane angle of the projection
        th = np.minimum(np.maximum(th_proj, 0.0), m.b_tmax)
        ip = np.sqrt(np.maximum(1.0 - o * o, 0.0))
        dl = th - th_proj
        sdl = ip * np.sin(dl)
        err = np.arctan2(np.sqrt(o * o + sdl * sdl), ip * np.cos(dl))
        # straight option (no fiber jammed, zero pressure): error = theta
        e_min = float(err.min())
        n_cmp = int(b.size) + 1
        if theta <= e_min + CLASS_TOLERANCE:
            # straight is as good as any bend (e.g. the target is straight up): pressure 0, empty
            return None, 1.0, n_cmp, False, v, 0.0
        tie = np.flatnonzero(err <= e_min + CLASS_TOLERANCE)
        if tie.size > 1:
            dd = np.abs(dphi[tie])
            tie = tie[dd <= dd.min() + CLASS_TOLERANCE]
            nj = m.b_nj[tie]
            tie = tie[nj == nj.min()]
            if tie.size > 1:
                # lowest pressure = lowest stretch (same chamber); exact ties keep the candidate
                # order, which is the lexicographic order of the representatives
                lams = np.array([m.lam_for_theta(int(b[j]), float(th[j])) for j in tie])
                tie = tie[lams <= lams.min() + 1e-12]
        j = int(tie[0])
        k = int(b[j])
        at_max = bool(th_proj[j] >= m.b_tmax[j])
        lam = m.lam_max if at_max else m.lam_for_theta(k, float(th[j]))
        return k, lam, n_cmp, at_max, v, float(th[j])

    # ------------------------------------------------------------------ pose targets
    def _chain_eval(self, cidx: np.ndarray, lam: np.ndarray):
        """Spline chain (chain base frame): R (B, 3, 3), p (B, 3) for candidate indices and stretches."""
        M = self._seg[0].local(cidx[:, 0], lam[:, 0])
        R, p = M[:, :, :3], M[:, :, 3]
        for i in range(1, self.n_seg):
            M = self._seg[i].local(cidx[:, i], lam[:, i])
            p = p + (R @ M[:, :, 3:4])[:, :, 0]
            R = R @ M[:, :, :3]
        return R, p

    def _position_derivatives(self, target: np.ndarray, cidx: np.ndarray, X: np.ndarray):
        """|p - target|^2, its half-gradient J^T r and the Hessian of |r|^2 / 2, from the
        analytic stretch derivatives of the spline tables (position-only targets)."""
        k, n = X.shape
        if n == 2:
            return self._position_derivatives_2(target, cidx, X)
        loc = [self._seg[i].local_derivatives(cidx[:, i], X[:, i]) for i in range(n)]
        # suffix points: x[i] = tip position in segment i's base frame
        xs = [None] * (n + 1)
        xs[n] = np.zeros((k, 3))
        for i in range(n - 1, -1, -1):
            V = loc[i][0]
            xs[i] = (V[:, :, :3] @ xs[i + 1][:, :, None])[:, :, 0] + V[:, :, 3]
        # prefix rotations: RP[i] = R_0 ... R_{i-1}
        RP = [None] * n
        RP[0] = None
        for i in range(1, n):
            Ri = loc[i - 1][0][:, :, :3]
            RP[i] = Ri if RP[i - 1] is None else RP[i - 1] @ Ri

        def apply(Rpre, v):
            return v if Rpre is None else (Rpre @ v[:, :, None])[:, :, 0]

        r0 = xs[0] - target
        J = np.empty((k, n, 3))
        H = np.empty((k, n, n))
        for a in range(n):
            _, D1, D2 = loc[a]
            J[:, a] = apply(RP[a], (D1[:, :, :3] @ xs[a + 1][:, :, None])[:, :, 0] + D1[:, :, 3])
            paa = apply(RP[a], (D2[:, :, :3] @ xs[a + 1][:, :, None])[:, :, 0] + D2[:, :, 3])
            H[:, a, a] = np.einsum("km,km->k", paa, r0)
            M = loc[a][1][:, :, :3]                   # R_a' then the rotations between a and b
            for b in range(a + 1, n):
                Db = loc[b][1]
                v = (Db[:, :, :3] @ xs[b + 1][:, :, None])[:, :, 0] + Db[:, :, 3]
                pab = apply(RP[a], (M @ v[:, :, None])[:, :, 0])
                c = np.einsum("km,km->k", pab, r0)
                H[:, a, b] = c
                H[:, b, a] = c
                M = M @ loc[b][0][:, :, :3]
        H += J @ np.swapaxes(J, 1, 2)
        g = np.einsum("knm,km->kn", J, r0)
        return np.einsum("km,km->k", r0, r0), g, H

    def _position_derivatives_2(self, target, cidx, X):
        """Two-segment special case of _position_derivatives (same formulas, fewer numpy calls)."""
        A, A1, A2 = self._seg[0].local_derivatives(cidx[:, 0], X[:, 0])
        B, B1, B2 = self._seg[1].local_derivatives(cidx[:, 1], X[:, 1])
        t2 = B[:, :, 3:4]
        Rs = np.concatenate([A[:, :, :3], A1[:, :, :3], A2[:, :, :3]], axis=1)      # (k, 9, 3)
        u = (Rs @ t2)[:, :, 0]                                                     # R1 t2, R1' t2, R1'' t2
        w = A[:, :, :3] @ np.concatenate([B1[:, :, 3:4], B2[:, :, 3:4]], axis=2)    # R1 t2', R1 t2''
        v12 = (A1[:, :, :3] @ B1[:, :, 3:4])[:, :, 0]                               # R1' t2'
        r0 = A[:, :, 3] + u[:, 0:3] - target
        J = np.stack([A1[:, :, 3] + u[:, 3:6], w[:, :, 0]], axis=1)                 # (k, 2, 3)
        H = J @ np.swapaxes(J, 1, 2)
        H[:, 0, 0] += np.sum((A2[:, :, 3] + u[:, 6:9]) * r0, axis=1)
        H[:, 1, 1] += np.sum(w[:, :, 1] * r0, axis=1)
        c = np.sum(v12 * r0, axis=1)
        H[:, 0, 1] += c
        H[:, 1, 0] += c
        g = np.sum(J * r0[:, None, :], axis=2)
        return np.sum(r0 * r0, axis=1), g, H

    @staticmethod
    def _residual(R, p, tgt: _PoseTarget):
        rp = p - tgt.position
        if tgt.weight > 0.0:
            ro = tgt.weight * _rotvec(np.swapaxes(tgt.R, -1, -2)[None] @ R)
            return np.concatenate([rp, ro], axis=1)
        return rp

    def _lm(self, cidx: np.ndarray, x0: np.ndarray, tgt: _PoseTarget, max_iter: int = 30, deadline=None):
        """Batched bounded damped-Newton polish in stretch space from starts x0 (K, n).

        The model is the spline chain; residuals r (position, and w * rotation vector), cost
        f = |r|^2 / 2.  Derivatives by central differences on the splines (no physics
        evaluation; the spline's end polynomials extend smoothly past the bounds): gradient
        J^T r and the full Hessian J^T J + sum r_k Hess(r_k) (Gauss-Newton alone converges
        only linearly for the large residuals of unreachable targets).  Variables at a bound
        whose gradient points outward are held; the step is damped Levenberg-Marquardt style
        (and shifted to positive definite) and accepted only if the cost decreases.
        Returns (x (K, n), cost (K,)) with cost = sqrt(|dp|^2 + (w angle)^2).
        """
        K, n = x0.shape
        lo = np.ones(n)
        hi = self._lam_max
        h = 1e-4
        eye = np.eye(n)
        pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
        offs = np.zeros((1 + 2 * n + len(pairs), n))
        offs[1:1 + n] = h * eye
        offs[1 + n:1 + 2 * n] = -h * eye
        for q, (i, j) in enumerate(pairs):
            offs[1 + 2 * n + q, i] = h
            offs[1 + 2 * n + q, j] = h
        S = offs.shape[0]

        def evaluate(ci, X):
            k = X.shape[0]
            Xs = (X[:, None, :] + offs[None]).reshape(-1, n)
            Cs = np.repeat(ci, S, axis=0)
            R, p = self._chain_eval(Cs, Xs)
            r = self._residual(R, p, tgt).reshape(k, S, -1)
            r0, rp, rm = r[:, 0], r[:, 1:1 + n], r[:, 1 + n:1 + 2 * n]
            J = (rp - rm) / (2.0 * h)                                  # (k, n, m)
            H = J @ np.swapaxes(J, 1, 2)
            d2 = (rp - 2.0 * r0[:, None] + rm) / (h * h)
            H[:, np.arange(n), np.arange(n)] += np.einsum("knm,km->kn", d2, r0)
            for q, (i, j) in enumerate(pairs):
                mixed = (r[:, 1 + 2 * n + q] - rp[:, i] - rp[:, j] + r0) / (h * h)
                c = np.einsum("km,km->k", mixed, r0)
                H[:, i, j] += c
                H[:, j, i] += c
            g = np.einsum("knm,km->kn", J, r0)
            return np.einsum("km,km->k", r0, r0), g, H

        if tgt.weight == 0.0:
            evaluate = functools.partial(self._position_derivatives, tgt.position)
        x = np.minimum(np.maximum(x0, lo), hi)
        f, g, H = evaluate(cidx, x)
        mu = np.full(K, 1e-6)
        stop = np.zeros(K, dtype=bool)
        self._last_iterations = 0
        for _ in range(max_iter):
            self._last_iterations += 1
            if deadline is not None and self._last_iterations > 1 and time.perf_counter() >= deadline:
                break
            fixed = ((x <= lo + 1e-14) & (g > 0.0)) | ((x >= hi - 1e-14) & (g < 0.0))
            free = ~fixed
            gf = g * free
            Hf = H * (free[:, :, None] & free[:, None, :]) + fixed[:, :, None] * eye[None]
            if n == 1:
                lhs = Hf[:, 0, 0]
                tau = np.maximum(0.0, -1.5 * lhs) + mu * np.maximum(np.abs(lhs), 1e-30)
                step = -gf / (lhs + tau)[:, None]
            elif n == 2:
                a_, b_, d_ = Hf[:, 0, 0], Hf[:, 0, 1], Hf[:, 1, 1]
                lam_min = 0.5 * (a_ + d_) - np.sqrt(0.25 * (a_ - d_) ** 2 + b_ * b_)
                tau = np.maximum(0.0, -1.5 * lam_min) + mu * np.maximum(np.maximum(np.abs(a_), np.abs(d_)), 1e-30)
                a_ = a_ + tau
                d_ = d_ + tau
                det = a_ * d_ - b_ * b_
                step = np.stack([-(d_ * gf[:, 0] - b_ * gf[:, 1]), -(a_ * gf[:, 1] - b_ * gf[:, 0])], 1) / det[:, None]
            else:
                lam_min = np.linalg.eigvalsh(Hf)[:, 0]
                scale = np.maximum(np.abs(np.diagonal(Hf, axis1=1, axis2=2)).max(axis=1), 1e-30)
                tau = np.maximum(0.0, -1.5 * lam_min) + mu * scale
                step = np.linalg.solve(Hf + tau[:, None, None] * eye[None], -gf[:, :, None])[:, :, 0]
            # predicted decrease of |r|^2 (= 2 f_half): converged when negligible
            pred = -2.0 * np.sum(gf * step, axis=1) - np.einsum("kn,knm,km->k", step, Hf, step)
            stop |= pred <= 1e-14 * f + 1e-30
            if stop.all():
                break
            # truncate the step at the first bound it meets (per-coordinate clipping would bend a
            # Newton step along a narrow valley and stall), snapping that coordinate onto it
            with np.errstate(divide="ignore", invalid="ignore"):
                room = np.where(step > 0.0, (hi - x) / step, np.where(step < 0.0, (lo - x) / step, np.inf))
            alpha = np.minimum(room.min(axis=1), 1.0)
            xn = x + alpha[:, None] * step
            hit = room <= alpha[:, None] * (1.0 + 1e-12)
            xn = np.where(hit & (step > 0.0), hi, np.where(hit & (step < 0.0), lo, xn))
            xn = np.minimum(np.maximum(xn, lo), hi)
            fn, gn, Hn = evaluate(cidx, xn)
            acc = (fn < f) & ~stop
            moved = np.abs(xn - x).max(axis=1)
            small = acc & (f - fn <= 1e-13 * f + 1e-30)
            x = np.where(acc[:, None], xn, x)
            g = np.where(acc[:, None], gn, g)
            H = np.where(acc[:, None, None], Hn, H)
            f = np.where(acc, fn, f)
            mu = np.where(acc, np.maximum(mu * 0.1, 1e-9), np.maximum(mu * 10.0, 1e-4))
            stop |= small | (moved <= 1e-12) | (f <= _COST_FLOOR ** 2) | (mu > 1e8)
            if stop.all():
                break
        return x, np.sqrt(f)

    def _combo_data(self, G: int):
        """Per-combination constants for grid size G: candidate index tuples, fibers, bound sigma."""
        key = G
        data = self._combo_cache.get(key)
        if data is not None:
            return data
        n = self.n_seg
        Cs = [m.pose.size for m in self._seg]
        combos = np.array(list(itertools.product(*[range(c) for c in Cs])), dtype=np.intp).reshape(-1, n)
        cidx = np.stack([self._seg[i].pose[combos[:, i]] for i in range(n)], axis=1)   # candidate indices
        njam = sum(self._seg[i].n_jammed[cidx[:, i]] for i in range(n))
        half = np.array([(m.lam_max - 1.0) / (G - 1) / 2.0 for m in self._seg])
        # Lipschitz bound of the tip position / orientation w.r.t. stretch per segment
        sig_p = np.zeros(len(combos))
        sig_o = np.zeros(len(combos))
        downstream = np.zeros(len(combos))
        for i in range(n - 1, -1, -1):
            m = self._seg[i]
            ci = cidx[:, i]
            sig_p += half[i] * (m.speed[ci] + m.omega[ci] * downstream)
            sig_o += half[i] * m.omega[ci]
            downstream = downstream + m.reach[ci]
        data = (combos, cidx, njam, sig_p, sig_o)
        self._combo_cache[key] = data
        return data

    def _coarse(self, tgt: _PoseTarget, G: int):
        """Cost on the full coarse grid: (per-combo min (ncombo,), argmin node (ncombo, n))."""
        n = self.n_seg
        grids = [m.grid(G) for m in self._seg]
        Cs = [m.pose.size for m in self._seg]
        R = grids[0][1].reshape(-1, 3, 3)
        p = grids[0][2].reshape(-1, 3)
        for i in range(1, n - 1):
            Ri, ti = grids[i][1].reshape(-1, 3, 3), grids[i][2].reshape(-1, 3)
            p = (p[:, None, :] + np.einsum("aij,bj->abi", R, ti)).reshape(-1, 3)
            R = np.einsum("aij,bjk->abik", R, Ri).reshape(-1, 3, 3)
        if n == 1:
            cost = np.linalg.norm(p - tgt.position, axis=1)
            if tgt.weight > 0.0:
                cost = np.hypot(cost, tgt.weight * _rotation_angle(tgt.R[None], R))
            cost = cost.reshape(Cs[0], G)
        else:
            Rl, tl = grids[-1][1].reshape(-1, 3, 3), grids[-1][2].reshape(-1, 3)
            A, Bn = R.shape[0], tl.shape[0]
            pos = (R.reshape(A * 3, 3) @ tl.T).reshape(A, 3, Bn) + p[:, :, None]
            diff = pos - tgt.position[None, :, None]
            cost = np.sqrt(np.einsum("aib,aib->ab", diff, diff))
            if tgt.weight > 0.0:
                M = np.swapaxes(tgt.R, 0, 1)[None] @ R                      # Rt^T R_prefix
                tr = np.einsum("aij,bji->ab", M, Rl)
                ang = np.arccos(np.clip(0.5 * (tr - 1.0), -1.0, 1.0))
                cost = np.hypot(cost, tgt.weight * ang)
            shape = []
            for c in Cs:
                shape += [c, G]
            cost = cost.reshape(shape)
        axes = list(range(0, 2 * n, 2)) + list(range(1, 2 * n, 2))
        flat = np.transpose(cost, axes).reshape(int(np.prod(Cs)), G ** n)
        j = np.argmin(flat, axis=1)
        gmin = flat[np.arange(flat.shape[0]), j]
        nodes = np.stack(np.unravel_index(j, (G,) * n), axis=1)
        return gmin, nodes, flat

    def solve_pose(self, position, orientation=None, orientation_weight=0.0, max_time=None,
                   max_candidates=None, grid_points=None) -> PlanResult:
        """Plan for a tip position (3,) and optional orientation (quaternion x, y, z, w).

        Minimizes cost = sqrt(|p - p*|^2 + (w_o * angle(R, R*))^2) (m; w_o in m/rad) over every
        candidate combination and the stretches (pressures) of all segments.  ``max_time`` (s)
        and ``max_candidates`` (combinations polished) bound the search after the coarse
        grid; ``grid_points`` overrides the coarse grid size per segment.
        """
        t0 = time.perf_counter()
        tgt, why = _parse_pose(position, orientation, orientation_weight, self.base)
        if why:
            return self._invalid(why, t0)
        why = _check_budget(max_time, max_candidates)
        if why:
            return self._invalid(why, t0)
        G = self.grid_points if grid_points is None else grid_points
        why = _check_grid_points(G)
        if why:
            return self._invalid(why, t0)
        G = int(G)
        cap = 4_000_000
        if np.prod([float(m.pose.size * G) for m in self._seg]) > cap:
            return self._invalid(f"coarse grid of {G} points per segment is too large for {self.n_seg} "
                                 f"segments (> {cap} nodes); pass a smaller grid_points", t0)
        dist = float(np.linalg.norm(tgt.position))
        unreachable = dist > self.max_reach + self.position_tolerance
        combos, cidx, njam, sig_p, sig_o = self._combo_data(G)
        gmin, nodes, _ = self._coarse(tgt, G)
        t_coarse = time.perf_counter() - t0
        iterations = 0
        lb = gmin - (sig_p + tgt.weight * sig_o)
        grids_lam = [m.grid(G)[0] for m in self._seg]
        order = np.argsort(gmin, kind="stable")
        polished = np.zeros(len(combos), dtype=bool)
        res_x = np.zeros((len(combos), self.n_seg))
        res_c = np.full(len(combos), np.inf)
        best = math.inf
        best_nj = 10 ** 9
        limit = len(combos) if max_candidates is None else int(max_candidates)
        # the first round polishes every combination the bound cannot exclude against the best
        # grid value (the polished best is never worse than it), so one round usually settles it
        batch = max(1, min(self._first_batch, int(np.count_nonzero(lb < float(gmin.min()) + TIE_TOLERANCE))))
        deadline = None if max_time is None else t0 + float(max_time)
        rounds = 0
        budget_hit = ""
        while True:
            open_ = ~polished & ((lb < best - TIE_TOLERANCE) | ((lb < best + TIE_TOLERANCE) & (njam < best_nj)))
            todo = order[open_[order]]
            if todo.size == 0:
                break
            left = limit - int(polished.sum())
            if left <= 0:
                budget_hit = f"max_candidates={limit} reached with {todo.size} combinations left unproven"
                break
            if max_time is not None and rounds > 0 and time.perf_counter() - t0 >= max_time:
                budget_hit = f"max_time={max_time:.3g} s reached with {todo.size} combinations left unproven"
                break
            todo = todo[:min(batch, left)]
            x0 = np.stack([grids_lam[i][nodes[todo, i]] for i in range(self.n_seg)], axis=1)
            x, c = self._lm(cidx[todo], x0, tgt, deadline=deadline)
            iterations += self._last_iterations
            polished[todo] = True
            res_x[todo], res_c[todo] = x, c
            best = float(res_c.min())
            near = res_c <= best + TIE_TOLERANCE
            best_nj = int(njam[near].min())
            rounds += 1
            batch = len(combos)
        t_polish = time.perf_counter() - t0 - t_coarse
        # choose: lowest cost; ties (TIE_TOLERANCE) -> fewest fibers -> lowest total pressure
        near = np.nonzero(res_c <= best + TIE_TOLERANCE)[0]
        near = near[njam[near] == njam[near].min()]
        if near.size > 1:
            ptot = np.array([sum(self._seg[i].pressure(res_x[j, i]) for i in range(self.n_seg)) for j in near])
            near = near[np.argsort(ptot, kind="stable")]
        j = int(near[0])
        lam = res_x[j]
        ks = cidx[j]
        patterns = [self._seg[i].patterns[ks[i]].copy() for i in range(self.n_seg)]
        pressures = np.array([self._seg[i].pressure(lam[i]) for i in range(self.n_seg)])
        tip_c = np.asarray(self._fk(patterns, pressures).tips, dtype=float)[-1]
        tip = tip_c if self._base_identity else self.base @ tip_c
        pe, oe, cost = _pose_errors(tip_c, tgt)
        status = _status_pose(pe, oe, tgt, self.position_tolerance, self.orientation_tolerance, unreachable)
        n_pol = int(polished.sum())
        n_pruned = int(np.sum(~polished))
        msg = (f"{status.name}: position error {pe * 1e3:.4g} mm"
               + (f", orientation error {oe:.3g} rad" if tgt.R is not None else "")
               + f"; {len(combos)} combinations on a {G}-point grid, {n_pol} polished, {n_pruned} pruned")
        if unreachable:
            msg += f"; target {dist:.4g} m from the base, beyond the maximum reach {self.max_reach:.4g} m"
        if budget_hit:
            msg += f"; budget: {budget_hit}"
        stats = {"combinations": len(combos), "polished": n_pol, "pruned": n_pruned, "rounds": rounds,
                 "grid_points": G, "cost": cost, "budget_exhausted": bool(budget_hit), "iterations": iterations,
                 "time_coarse": t_coarse, "time_polish": t_polish,
                 "lower_bound": float(min(lb[~polished].min() if n_pruned else math.inf, cost))}
        return PlanResult(status, patterns, pressures, tip, pe, oe, time.perf_counter() - t0, n_pol, msg,
                          stretches=lam.copy(), stats=stats)

    def _candidate_of(self, i: int, pattern):
        """Candidate index of segment i for a raw pattern (bool array), or a reason string."""
        m = self._seg[i]
        try:
            pat = np.asarray(pattern)
        except Exception:  # pragma: no cover
            return None, f"patterns[{i}] is not an array"
        if pat.shape != (m.seg.n_fibers,):
            return None, f"patterns[{i}] must have shape ({m.seg.n_fibers},), got {pat.shape}"
        if pat.dtype != np.bool_:
            if not np.isin(pat, (0, 1)).all():
                return None, f"patterns[{i}] must be booleans (or 0/1), got {pat.tolist()}"
            pat = pat.astype(bool)
        g = pattern_geometry(m.seg.fiber_angles, pat)
        mode = Mode(int(g.mode))
        for k, c in enumerate(m.candidates):
            if c.mode == mode and (mode != Mode.BEND or (
                    _circ_dist(c.direction, float(g.direction)) <= CLASS_TOLERANCE
                    and abs(c.half_angle - float(g.half_angle)) <= CLASS_TOLERANCE)):
                return k, pat
        return None, f"patterns[{i}] = {pat.tolist()} matches no kinematic class"   # pragma: no cover

    def solve_pressures(self, patterns, position, orientation=None, orientation_weight=0.0,
                        initial_pressures=None, grid_points=None) -> PlanResult:
        """Optimize only the pressures for fixed patterns (closed-loop trimming).

        Same cost and statuses as :meth:`solve_pose`.  ``initial_pressures`` (n_seg,) adds a
        warm start (e.g. the plan being executed) to the coarse grid's best node.  The
        returned patterns are the ones given.
        """
        t0 = time.perf_counter()
        tgt, why = _parse_pose(position, orientation, orientation_weight, self.base)
        if why:
            return self._invalid(why, t0)
        try:
            pats = list(patterns)
        except TypeError:
            return self._invalid(f"patterns must be a sequence of {self.n_seg} bool arrays", t0)
        if len(pats) != self.n_seg:
            return self._invalid(f"patterns must hold {self.n_seg} arrays (one per segment), got {len(pats)}", t0)
        ks, clean = [], []
        for i, p in enumerate(pats):
            k, out = self._candidate_of(i, p)
            if k is None:
                return self._invalid(out, t0)
            ks.append(k)
            clean.append(out)
        G = self.grid_points if grid_points is None else grid_points
        why = _check_grid_points(G)
        if why:
            return self._invalid(why, t0)
        G = int(G)
        n = self.n_seg
        lam_grids = [np.linspace(1.0, m.lam_max, G) for m in self._seg]
        X = np.stack([a.ravel() for a in np.meshgrid(*lam_grids, indexing="ij")], axis=1)
        ci = np.tile(np.array(ks, dtype=np.intp), (X.shape[0], 1))
        R, p = self._chain_eval(ci, X)
        r = self._residual(R, p, tgt)
        starts = [X[int(np.argmin(np.sum(r * r, axis=1)))]]
        if initial_pressures is not None:
            ip, why = _invalid_reason_vector("initial_pressures", initial_pressures, n)
            if why:
                return self._invalid(why, t0)
            ip = np.clip(ip, 0.0, self.pressure_max)
            starts.append(np.array([float(stretch_from_pressure(ip[i], self.ogden, m.seg.inner_radius,
                                                                m.seg.wall_thickness))
                                    for i, m in enumerate(self._seg)]))
        x0 = np.array(starts)
        x, c = self._lm(np.tile(np.array(ks, dtype=np.intp), (len(starts), 1)), x0, tgt)
        lam = x[int(np.argmin(c))]
        pressures = np.array([self._seg[i].pressure(lam[i]) for i in range(n)])
        tip_c = np.asarray(self._fk(clean, pressures).tips, dtype=float)[-1]
        tip = tip_c if self._base_identity else self.base @ tip_c
        pe, oe, cost = _pose_errors(tip_c, tgt)
        unreachable = float(np.linalg.norm(tgt.position)) > self.max_reach + self.position_tolerance
        status = _status_pose(pe, oe, tgt, self.position_tolerance, self.orientation_tolerance, unreachable)
        msg = (f"{status.name}: pressures only (patterns fixed): position error {pe * 1e3:.4g} mm"
               + (f", orientation error {oe:.3g} rad" if tgt.R is not None else ""))
        return PlanResult(status, [p.copy() for p in clean], pressures, tip, pe, oe, time.perf_counter() - t0,
                          1, msg, stretches=lam.copy(), stats={"cost": cost, "starts": len(starts)})


# --------------------------------------------------------------------------- reference search
@functools.lru_cache(maxsize=16)
def _exhaustive_tables(segments: tuple, ogden: OgdenParams, pressure_max: float, n: int):
    """Per segment: kinematically distinct raw patterns and their local tips on the pressure grid.

    Patterns are grouped by their forward-kinematics tips on the grid itself (not by the
    solver's class rule): the representative is the fewest-fibers, lexicographic first."""
    P = np.linspace(0.0, pressure_max, n)
    out = []
    for seg in segments:
        masks = sorted(itertools.product((False, True), repeat=seg.n_fibers), key=_pattern_key)
        reps, tabs = [], []
        for bits in masks:
            pat = np.array(bits, dtype=bool)
            T = np.asarray(forward_kinematics([seg], [pat], P[:, None], ogden, samples_per_segment=0).tips,
                           dtype=float)[:, 0]
            if any(np.abs(T - U).max() <= 1e-12 for U in tabs):
                continue
            reps.append(pat)
            tabs.append(T)
        out.append((tuple(reps), np.stack(tabs)))
    return P, tuple(out)


def exhaustive_pose_search(segments, ogden, pressure_max, position, orientation=None, orientation_weight=0.0,
                           base=None, pressures_per_segment=200, polish=True, polish_top=4,
                           position_tolerance=1e-3, orientation_tolerance=0.05) -> PlanResult:
    """Reference pose search: every kinematically distinct raw pattern combination x a uniform
    pressure grid of ``pressures_per_segment`` points per segment on [0, pressure_max]
    (``forward_kinematics`` per segment, chained in bulk), then (``polish``) scipy
    ``least_squares`` on the pressures of the ``polish_top`` best combinations, with
    ``forward_kinematics`` as the model.  Same cost, tie rule and statuses as
    :meth:`ChainSolver.solve_pose`.  ``candidates`` = combinations evaluated on the grid.
    """
    t0 = time.perf_counter()
    segs = _check_segments(segments)
    if ogden is None:
        ogden = OgdenParams()
    pm = _check_pressure_max(segs, ogden, pressure_max)
    B = _check_base(base)
    N = int(pressures_per_segment)
    if N < 2:
        raise ModelError(f"pressures_per_segment must be >= 2, got {pressures_per_segment!r}")
    n = len(segs)
    empty = [np.zeros(s.n_fibers, dtype=bool) for s in segs]
    tgt, why = _parse_pose(position, orientation, orientation_weight, B)
    if why:
        tip = np.asarray(forward_kinematics(segs, empty, np.zeros(n), ogden, B, samples_per_segment=0).tips)[-1]
        return PlanResult(Status.INVALID, empty, np.zeros(n), tip, math.inf, math.inf, time.perf_counter() - t0,
                          0, f"INVALID: {why}; nothing to execute")
    P, tables = _exhaustive_tables(segs, ogden, pm, N)
    Cs = [len(t[0]) for t in tables]
    # prefix over the first n-1 segments (combos x grid), then the last segment in chunks
    R = np.eye(3)[None]
    p = np.zeros((1, 3))
    for i in range(n - 1):
        T = tables[i][1].reshape(-1, 4, 4)
        p = (p[:, None, :] + np.einsum("aij,bj->abi", R, T[:, :3, 3])).reshape(-1, 3)
        R = np.einsum("aij,bjk->abik", R, T[:, :3, :3]).reshape(-1, 3, 3)
    TL = tables[-1][1].reshape(-1, 4, 4)
    Rl, tl = TL[:, :3, :3], TL[:, :3, 3]
    A = p.shape[0]
    ncl = Cs[-1]
    best_c = np.full((A, ncl), np.inf)
    best_j = np.zeros((A, ncl), dtype=np.intp)
    chunk = max(1, 400_000 // tl.shape[0])
    for a0 in range(0, A, chunk):
        a1 = min(A, a0 + chunk)
        pos = np.einsum("aij,bj->abi", R[a0:a1], tl) + p[a0:a1, None, :]
        cost = np.linalg.norm(pos - tgt.position, axis=-1)
        if tgt.weight > 0.0:
            M = tgt.R.T[None] @ R[a0:a1]
            tr = np.einsum("aij,bji->ab", M, Rl)
            cost = np.hypot(cost, tgt.weight * np.arccos(np.clip(0.5 * (tr - 1.0), -1.0, 1.0)))
        cost = cost.reshape(a1 - a0, ncl, N)
        best_j[a0:a1] = np.argmin(cost, axis=2)
        best_c[a0:a1] = np.take_along_axis(cost, best_j[a0:a1, :, None], 2)[:, :, 0]
    # per combination (c_1..c_n): min over the prefix grid nodes
    shape = []
    for c in Cs[:-1]:
        shape += [c, N]
    bc = best_c.reshape(shape + [ncl])
    bj = best_j.reshape(shape + [ncl])
    axes = list(range(0, 2 * (n - 1), 2)) + [2 * (n - 1)] + list(range(1, 2 * (n - 1), 2))
    bc = np.transpose(bc, axes).reshape(int(np.prod(Cs)), N ** (n - 1))
    bj = np.transpose(bj, axes).reshape(int(np.prod(Cs)), N ** (n - 1))
    jp = np.argmin(bc, axis=1)
    combo_cost = bc[np.arange(bc.shape[0]), jp]
    combo_last = bj[np.arange(bc.shape[0]), jp]
    prefix_nodes = np.stack(np.unravel_index(jp, (N,) * (n - 1)), axis=1) if n > 1 else np.zeros((len(jp), 0),
                                                                                                 dtype=np.intp)
    combos = np.array(list(itertools.product(*[range(c) for c in Cs])), dtype=np.intp).reshape(-1, n)
    press = np.concatenate([P[prefix_nodes], P[combo_last][:, None]], axis=1)
    njam = np.array([sum(int(tables[i][0][c[i]].sum()) for i in range(n)) for c in combos])

    def residual(x, pats):
        T = np.asarray(forward_kinematics(segs, pats, np.clip(x, 0.0, pm), ogden, samples_per_segment=0).tips,
                       dtype=float)[-1]
        r = T[:3, 3] - tgt.position
        if tgt.weight > 0.0:
            r = np.concatenate([r, tgt.weight * _rotvec((tgt.R.T @ T[:3, :3])[None])[0]])
        return r

    final_cost = combo_cost.copy()
    if polish:
        for j in np.argsort(combo_cost, kind="stable")[:max(0, int(polish_top))]:
            pats = [tables[i][0][combos[j, i]] for i in range(n)]
            sol = least_squares(residual, press[j], args=(pats,), bounds=(0.0, pm), x_scale=pm,
                                xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=200)
            c = float(np.linalg.norm(sol.fun))
            if c < final_cost[j]:
                final_cost[j] = c
                press[j] = np.clip(sol.x, 0.0, pm)
    best = float(final_cost.min())
    near = np.nonzero(final_cost <= best + TIE_TOLERANCE)[0]
    near = near[njam[near] == njam[near].min()]
    near = near[np.argsort(press[near].sum(axis=1), kind="stable")]
    j = int(near[0])
    pats = [tables[i][0][combos[j, i]].copy() for i in range(n)]
    pressures = press[j].copy()
    tip = np.asarray(forward_kinematics(segs, pats, pressures, ogden, B, samples_per_segment=0).tips,
                     dtype=float)[-1]
    pe, oe, cost = _pose_errors(np.linalg.inv(B) @ tip, tgt)
    max_reach = 0.0
    for seg in segs:
        lam = float(stretch_from_pressure(pm, ogden, seg.inner_radius, seg.wall_thickness))
        max_reach += lam * seg.length
    unreachable = float(np.linalg.norm(tgt.position)) > max_reach + position_tolerance
    status = _status_pose(pe, oe, tgt, position_tolerance, orientation_tolerance, unreachable)
    msg = (f"{status.name}: exhaustive: {len(combos)} combinations x {N}^{n} pressures"
           f"{', polished' if polish else ''}: position error {pe * 1e3:.4g} mm")
    return PlanResult(status, pats, pressures, tip, pe, oe, time.perf_counter() - t0, len(combos), msg,
                      stats={"cost": cost, "grid_cost": float(combo_cost.min())})
