"""Fiber tension against the slip force (Note S2, eq 17), for the equilibrium segment model.

A jammed fiber slips when the shear force on one polyester-polyester interface reaches
``F_max = mu dp A_pp`` (eq 17).  Before slip the interface carries ``k_interface`` (N/m)
per unit fiber extension (``FiberStiffness.k_interface``: the bridge of eq 10 for N = 2,
the series chain of eq 12 otherwise), while the whole fiber carries its jammed stiffness
k_j, so the fiber tension at which slip starts is

    T_slip(dp) = k_j(dp) F_max(dp) / k_interface(dp)          (N)

(the same point where ``fiber_force`` switches to the post-slip slope).  With N = 1, or a
bridge in balance (k_pm = s), no force reaches an interface and the fiber never slips:
T_slip is reported as ``inf`` and the usage as 0.  A fiber at dp = 0 has F_max = 0: any
tension slips it.  SI units: N, Pa.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from .errors import ModelError
from .fiber import fiber_stiffness
from .params import FiberParams, _as_float_array, _check_range, _fmt

__all__ = ["SLIP_POLICIES", "slip_tension", "FiberLoads", "fiber_loads", "slip_reason", "minimum_safe_vacuum",
           "worst_pattern_load"]

#: What a planner does with a plan whose fibers would slip: refuse it, report it, or not check.
SLIP_POLICIES = ("refuse", "report", "off")


@functools.lru_cache(maxsize=4096)
def _slip_tension_scalar(fiber: FiberParams, dp: float) -> float:
    st = fiber_stiffness(fiber, vacuum_pa=dp)
    if st.k_interface <= 0.0:
        return math.inf                       # no force reaches a pp interface: never slips
    return st.jammed * st.slip_force / st.k_interface


def slip_tension(fiber: FiberParams | None, vacuum_pa):
    """Fiber tension (N) at which slip starts, at vacuum magnitude(s) ``vacuum_pa`` (Pa,
    0 <= dp < E); ``inf`` for a fiber that never slips (N = 1).  Vectorized."""
    fp = FiberParams() if fiber is None else fiber
    dp = _as_float_array("vacuum_pa", vacuum_pa)
    out = np.array([_slip_tension_scalar(fp, float(d)) for d in dp.ravel()], dtype=float).reshape(dp.shape)
    return out[()] if out.ndim == 0 else out


@dataclass(frozen=True)
class FiberLoads:
    """Per-fiber load against slip (arrays of one entry per fiber)."""

    tension: np.ndarray         # N
    slip_tension: np.ndarray    # N (inf: never slips; 0 for a free fiber's entry is not used)
    usage: np.ndarray           # tension / slip_tension, 0 for free or never-slipping fibers
    jammed: np.ndarray          # bool

    @property
    def margin(self) -> np.ndarray:
        """1 - usage: the fraction of the slip tension still free (negative: slipping)."""
        return 1.0 - self.usage

    @property
    def worst(self) -> int:
        """Index of the fiber closest to slip (-1 if no fiber is jammed)."""
        return int(np.argmax(self.usage)) if self.jammed.any() else -1


def fiber_loads(fiber: FiberParams | None, jammed, vacuum_pa, tension) -> FiberLoads:
    """Loads of a segment's fibers: ``tension`` (N, e.g. ``SegmentEquilibrium.fiber_tension``)
    against the slip tension at each jammed fiber's vacuum (Pa, scalar or per fiber)."""
    mask = np.asarray(jammed, dtype=bool)
    T = _as_float_array("tension", tension)
    if T.shape != mask.shape:
        raise ModelError(f"tension must have one entry per fiber {mask.shape}, got {T.shape}")
    dp = _as_float_array("vacuum_pa", vacuum_pa)
    dp = np.broadcast_to(dp, mask.shape) if dp.ndim == 0 else dp
    if dp.shape != mask.shape:
        raise ModelError(f"vacuum_pa must be one value or one per fiber {mask.shape}, got {dp.shape}")
    limit = np.full(mask.shape, math.inf)
    if mask.any():
        limit[mask] = np.atleast_1d(slip_tension(fiber, dp[mask]))
    usage = np.zeros(mask.shape)
    for j in np.flatnonzero(mask):
        if math.isinf(limit[j]):
            continue                                  # never slips
        if limit[j] > 0.0:
            usage[j] = T[j] / limit[j]
        elif T[j] > 0.0:
            usage[j] = math.inf                       # dp = 0: F_max = 0, any tension slips
    return FiberLoads(tension=T.copy(), slip_tension=limit, usage=usage, jammed=mask.copy())


def slip_reason(loads: FiberLoads, margin: float, names=None) -> str | None:
    """Why these loads are not safe with ``margin`` (a fiber above (1 - margin) of its slip
    tension), or None when every jammed fiber is within it."""
    m = _check_range("slip margin", margin, 0.0, 1.0, hi_closed=False)
    bad = np.flatnonzero(loads.jammed & (loads.usage > 1.0 - m))
    if bad.size == 0:
        return None
    j = int(bad[np.argmax(loads.usage[bad])])
    name = names[j] if names is not None else f"fiber {j}"
    return (f"{name} carries {_fmt(loads.tension[j])} N, {100.0 * loads.usage[j]:.4g} % of its slip tension "
            f"{_fmt(loads.slip_tension[j])} N (eq 17), above the allowed {100.0 * (1.0 - m):.4g} % "
            f"(slip margin {m:g}); {bad.size} fiber(s) over the limit")


def minimum_safe_vacuum(fiber: FiberParams | None, tension: float, margin: float) -> float:
    """Smallest vacuum magnitude (Pa) at which a fiber carrying ``tension`` (N) stays within
    (1 - margin) of its slip tension (brentq on T_slip(dp), which rises with dp).  Raises
    ModelError when even E (1 - 1e-6) is not enough."""
    from scipy.optimize import brentq

    fp = FiberParams() if fiber is None else fiber
    m = _check_range("slip margin", margin, 0.0, 1.0, hi_closed=False)
    need = float(tension) / (1.0 - m)
    if need <= 0.0:
        return 0.0
    hi = fp.E * (1.0 - 1e-6)
    if _slip_tension_scalar(fp, hi) < need:
        raise ModelError(f"a fiber tension of {_fmt(tension)} N needs a slip tension of {_fmt(need)} N (margin "
                         f"{m:g}), more than the {_fmt(_slip_tension_scalar(fp, hi))} N at dp = E (1 - 1e-6)")
    return float(brentq(lambda d: _slip_tension_scalar(fp, d) - need, 0.0, hi, xtol=1e-9 * fp.E, maxiter=200))


#: Segments with more fibers than this check singles, pairs and triples only.
WORST_CASE_FULL_ENUMERATION = 10


@functools.lru_cache(maxsize=256)
def _worst_pattern_load(angles: tuple, length: float, R: float, T: float, r: float, ogden, fiber, dp: float,
                        pressure: float):
    from itertools import combinations

    from .equilibrium import segment_equilibrium
    from .params import SegmentParams

    seg = SegmentParams(name="worst", fiber_angles=angles, length=length, inner_radius=R, wall_thickness=T,
                        fiber_radius=r)
    q = len(angles)
    if q <= WORST_CASE_FULL_ENUMERATION:
        codes = range(1, 1 << q)
        patterns = (np.array([(c >> j) & 1 for j in range(q)], dtype=bool) for c in codes)
    else:
        def small():
            for size in (1, 2, 3):
                for idx in combinations(range(q), size):
                    m = np.zeros(q, dtype=bool)
                    m[list(idx)] = True
                    yield m
        patterns = small()
    limit = float(slip_tension(fiber, dp))
    worst = (0.0, None)
    for mask in patterns:
        st = segment_equilibrium(seg, ogden, fiber, mask, dp, pressure)
        j = int(np.argmax(st.fiber_tension))
        if st.fiber_tension[j] > worst[0]:
            worst = (float(st.fiber_tension[j]), tuple(int(i) for i in np.flatnonzero(mask)))
    return worst[0], limit, worst[1]


def worst_pattern_load(segment, ogden, fiber, vacuum_pa: float, pressure: float):
    """(largest fiber tension N over the jamming patterns, slip tension N at ``vacuum_pa``,
    the jammed fibers of that pattern) for one segment at chamber ``pressure`` (Pa), with
    every jammed fiber at vacuum magnitude ``vacuum_pa`` (Pa), from the equilibrium model.
    All 2^q - 1 patterns up to WORST_CASE_FULL_ENUMERATION fibers, singles, pairs and
    triples beyond.  Cached per geometry, materials, vacuum and pressure."""
    return _worst_pattern_load(tuple(segment.fiber_angles), segment.length, segment.inner_radius,
                               segment.wall_thickness, segment.fiber_radius, ogden, fiber, float(vacuum_pa),
                               float(pressure))
