"""Chamber volume laws: V(p, fiber pattern) with analytic dV/dp and d2V/dp2.

A law is a callable ``law(p_gauge, jammed) -> (V, dV/dp, d2V/dp2)`` (m^3, m^3/Pa, m^3/Pa^2)
with an attribute ``fibers``: the fiber channels whose jammed state it reads, in the order of
``jammed`` (a tuple of bools). The board passes the physical valve positions (stuck valves
included): a fiber counts as jammed from the instant its valve connects it to the vacuum
reservoir (``docs/pneumatics.md`` says why, and what that costs). Every law here is C1 in p
and returns finite, positive volumes for every p > -atmosphere; none uses finite differences.

Stretch laws give the free stretch of the chamber wall, ``law(p) -> (lam, dlam/dp, d2lam/dp2)``:

* :class:`LinearStretch` ``lam = 1 + p/K`` (p >= 0), ``exp(p/K)`` below (C1, stays positive).
* :class:`OgdenStretch` eq 28 of Note S3 inverted on its stable branch (``actuator``), with
  ``dlam/dp = 1/P'(lam)`` and ``d2lam/dp2 = -P''(lam)/P'(lam)^3`` in closed form; continued
  linearly (C1) above ``knee`` x P_max, where the real actuator balloons, so that trial states
  of an integrator beyond the limit point stay finite; ``exp(p/P'(1))`` below 0.

Volume laws (the chamber's own volume; ``ChamberSpec`` adds its tubing):

* :class:`SegmentVolume` (cylindrical actuator, Note S3): ``V = pi R^2 s`` with the arc
  length s of the pattern's kinematics. From ``kinematics.curvature_and_arc_length``,
  ``kappa = (lam - 1)/(r (1 + lam cos delta))`` and ``s = lam L/(1 + kappa r)`` give
  ``s/L = (1 + lam cos delta)/(1 + cos delta)`` for a taut pair at +-delta: (lam + 1)/2 for one
  taut fiber (eq 29), 1 in the LOCKED limit delta -> pi/2; EXTEND (nothing jammed) gives lam.
  So ``V = V0 (a + b lam(p))`` with (a, b) = (0, 1), (1, cos d)/(1 + cos d), (1, 0).
  The cross-section is pi R^2 along the whole arc (Pappus; the radial reinforcement holds R).
* :class:`EquilibriumSegmentVolume` (scenes with ``segment_model: equilibrium``): ``V = pi R^2 a L``
  with the centreline stretch a(p) of ``jam_model.equilibrium`` (finite fiber stiffness at the
  scene's vacuum), not the kinematic s: for one fiber at 10 kPa a = 1.253 where the kinematic
  (lam + 1)/2 = 1.165. da/dp comes from the implicit function theorem at each solved node
  (H dy/dp = (pi R^2, 0, 0), H the Hessian of the potential), so the law is a C1 cubic Hermite
  interpolant of exact values and slopes on a pressure grid; above the last node it is continued
  linearly, below 0 Pa as ``1 + c (exp(p/K) - 1)``, c = min(D K, 1) (D = da/dp at 0, K = 1/dlam/dp of
  eq 28 at 0): C1 at 0 and V > 0 for every p.
* :class:`MembraneVolume` (Note S4 membrane chamber): the cavity between the faces, of rest
  volume V0, follows the mean area of its two faces; a face grows by the free stretch lam along
  each of its directions that no jammed fiber set holds (``membrane_patterns.free_directions``):
  ``V = V0 (A_top + A_bottom)/2``, ``A = (lam if free along x else 1) (lam if free
  along y else 1)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..actuator import _branch, _dg, _stretch_scalar
import numpy as np

from ..params import OgdenParams
from ._checks import ModelError

__all__ = ["LinearStretch", "OgdenStretch", "SegmentVolume", "EquilibriumSegmentVolume", "MembraneVolume",
           "arc_length_coefficients"]


# ----------------------------------------------------------------------------- stretch laws


@dataclass(frozen=True)
class LinearStretch:
    """lam = 1 + p/K for p >= 0, exp(p/K) below (C1 at 0, positive). K in Pa."""

    modulus: float  # Pa

    def __call__(self, p: float) -> tuple[float, float, float]:
        K = self.modulus
        if p >= 0.0:
            return 1.0 + p / K, 1.0 / K, 0.0
        e = math.exp(p / K)
        return e, e / K, e / (K * K)


def _d2g(lam, mu, alphas, c=0.5):
    """g''(lam) of eq 28's material function g (Pa per unit stretch^2 before the factor 2T/R);
    c: the wall law's lateral exponent (``OgdenParams.lateral_exponent``)."""
    out = 0.0
    for m, a in zip(mu, alphas):
        out += m * ((a - 1.0) * (a - 2.0) * lam ** (a - 3.0)
                    - (c * a + 1.0) * (c * a + 2.0) * lam ** (-c * a - 3.0))
    return out


@dataclass(frozen=True)
class OgdenStretch:
    """Free stretch of the Ogden chamber of Note S3 (eq 28) at gauge pressure p (Pa)."""

    ogden: OgdenParams = field(default_factory=OgdenParams)
    inner_radius: float = 11.3e-3  # m, R
    wall_thickness: float = 1.2e-3  # m, T
    knee: float = 0.9  # fraction of P_max above which the law is continued linearly

    def __post_init__(self):
        if not 0.0 < self.knee < 1.0:
            raise ModelError(f"OgdenStretch knee = {self.knee!r} must be in (0, 1)")
        lam_hi, g_hi, has_limit, *_rest = _branch(self.ogden)
        k = 2.0 * self.wall_thickness / self.inner_radius
        mu, alphas = _rest[2], _rest[3]
        p_hi = k * g_hi if has_limit else math.inf
        p_knee = self.knee * p_hi if has_limit else math.inf
        object.__setattr__(self, "_k", k)
        object.__setattr__(self, "_mu", mu)
        object.__setattr__(self, "_alphas", alphas)
        object.__setattr__(self, "_c", self.ogden.lateral_exponent)
        object.__setattr__(self, "_slope0", 1.0 / (k * _dg(1.0, mu, alphas, self._c)))   # dlam/dp at p = 0, 1/Pa
        if has_limit:
            object.__setattr__(self, "_knee", (p_knee,) + self._on_branch(p_knee)[:2])

    def _on_branch(self, p):
        lam = _stretch_scalar(p, self.ogden, self.inner_radius, self.wall_thickness)
        d1 = self._k * _dg(lam, self._mu, self._alphas, self._c)        # dP/dlam, Pa
        d2 = self._k * _d2g(lam, self._mu, self._alphas, self._c)       # d2P/dlam2, Pa
        return lam, 1.0 / d1, -d2 / d1 ** 3

    def __call__(self, p: float) -> tuple[float, float, float]:
        if p < 0.0:
            s = self._slope0
            e = math.exp(p * s)
            return e, s * e, s * s * e
        knee = getattr(self, "_knee", None)
        if knee is not None and p > knee[0]:
            p_k, lam_k, s_k = knee
            return lam_k + s_k * (p - p_k), s_k, 0.0
        return self._on_branch(p)


# ----------------------------------------------------------------------------- volume laws


def arc_length_coefficients(fiber_angles, jammed) -> tuple[float, float]:
    """(a, b) with s/L = a + b lam for a segment's jammed pattern (module docstring)."""
    from ..kinematics import Mode, pattern_geometry

    g = pattern_geometry(fiber_angles, jammed)
    if g.mode == Mode.EXTEND:
        return 0.0, 1.0
    if g.mode == Mode.LOCKED:
        return 1.0, 0.0
    c = math.cos(g.half_angle)
    return 1.0 / (1.0 + c), c / (1.0 + c)


@dataclass(frozen=True)
class SegmentVolume:
    """V = pi R^2 s(lam(p), pattern), for one segment's chamber (module docstring)."""

    stretch: object  # a stretch law: p -> (lam, dlam/dp, d2lam/dp2)
    inner_radius: float  # m, R
    length: float  # m, L
    fiber_angles: tuple[float, ...] = ()  # rad, one per entry of fibers
    fibers: tuple[str, ...] = ()  # fiber channel names, in the order of fiber_angles

    def __post_init__(self):
        if len(self.fiber_angles) != len(self.fibers):
            raise ModelError(f"SegmentVolume: {len(self.fiber_angles)} fiber angles for {len(self.fibers)} fibers")
        object.__setattr__(self, "fiber_angles", tuple(float(a) for a in self.fiber_angles))
        object.__setattr__(self, "fibers", tuple(self.fibers))
        object.__setattr__(self, "_coef", {})

    @property
    def rest_volume(self) -> float:
        return math.pi * self.inner_radius ** 2 * self.length

    def coefficients(self, jammed: tuple[bool, ...]) -> tuple[float, float]:
        ab = self._coef.get(jammed)
        if ab is None:
            ab = self._coef[jammed] = ((0.0, 1.0) if not any(jammed) else
                                       arc_length_coefficients(self.fiber_angles, list(jammed)))
        return ab

    def __call__(self, p: float, jammed: tuple[bool, ...] = ()) -> tuple[float, float, float]:
        a, b = self.coefficients(tuple(jammed)) if self.fibers else (0.0, 1.0)
        lam, d1, d2 = self.stretch(p)
        v0 = self.rest_volume
        return v0 * (a + b * lam), v0 * b * d1, v0 * b * d2


#: Pressure nodes of an equilibrium volume table (per pattern, between 0 and the highest solvable pressure).
EQUILIBRIUM_VOLUME_NODES = 33


@dataclass(frozen=True)
class EquilibriumSegmentVolume:
    """V = pi R^2 a(p) L with the equilibrium model's centreline stretch (module docstring).

    ``segment``: the scene's SegmentParams; ``vacuum_pa``: the vacuum magnitude (Pa) of a jammed
    fiber; ``pressure_max``: Pa, the top of the tabulated range (the scene's pressure_max or
    above); ``fibers``: the channel names in the order of the segment's fibers.
    """

    segment: object
    ogden: object
    fiber: object
    vacuum_pa: float
    pressure_max: float
    fibers: tuple[str, ...] = ()

    def __post_init__(self):
        from ..params import SegmentParams

        if not isinstance(self.segment, SegmentParams):
            raise ModelError(f"EquilibriumSegmentVolume segment must be a SegmentParams, got {self.segment!r}")
        if len(self.fibers) != self.segment.n_fibers:
            raise ModelError(f"EquilibriumSegmentVolume: {len(self.fibers)} fiber names for "
                             f"{self.segment.n_fibers} fibers of segment {self.segment.name!r}")
        if not (math.isfinite(self.vacuum_pa) and self.vacuum_pa >= 0.0):
            raise ModelError(f"EquilibriumSegmentVolume vacuum_pa = {self.vacuum_pa!r} must be a finite "
                             f"magnitude >= 0 Pa")
        if not (math.isfinite(self.pressure_max) and self.pressure_max > 0.0):
            raise ModelError(f"EquilibriumSegmentVolume pressure_max = {self.pressure_max!r} must be > 0 Pa")
        object.__setattr__(self, "fibers", tuple(self.fibers))
        object.__setattr__(self, "_tables", {})
        og = self.ogden if self.ogden is not None else OgdenParams()
        k0 = OgdenStretch(og, self.segment.inner_radius, self.segment.wall_thickness)(0.0)[1]
        object.__setattr__(self, "_K", 1.0 / k0)       # Pa, 1 / dlam/dp of eq 28 at 0 Pa

    @property
    def rest_volume(self) -> float:
        return math.pi * self.segment.inner_radius ** 2 * self.segment.length

    def stretch_and_slope(self, p: float, jammed: tuple[bool, ...]) -> tuple[float, float]:
        """(a, da/dp) of the equilibrium at pressure p (Pa, 0 <= p) for a jammed pattern: a solve."""
        from .. import equilibrium as eq

        seg = self.segment
        mask = list(jammed) if jammed else [False] * seg.n_fibers
        st = eq.segment_equilibrium(seg, self.ogden, self.fiber, mask, self.vacuum_pa, p)
        og = self.ogden if self.ogden is not None else OgdenParams()
        geo = eq._section(tuple(seg.fiber_angles), seg.inner_radius, seg.wall_thickness, seg.fiber_radius, og)
        beta_R = seg.inner_radius * st.curvature * st.stretch
        y = [st.strain, beta_R * math.cos(st.direction), beta_R * math.sin(st.direction)]
        parts = eq._evaluate(np.asarray(y), st.fiber_stiffness, st.pressure, geo, seg.wall_thickness, seg.length)
        if parts is None:    # pragma: no cover - a solved state lies in the convex domain
            raise ModelError(f"segment {seg.name!r}: equilibrium at {p:g} Pa left the convex domain")
        dy = np.linalg.solve(parts[1], np.array([math.pi * seg.inner_radius ** 2, 0.0, 0.0]))
        return st.stretch, float(dy[0])

    def _table(self, jammed: tuple[bool, ...]):
        tab = self._tables.get(jammed)
        if tab is not None:
            return tab
        from scipy.interpolate import CubicHermiteSpline

        # The solvable range of a bent pattern ends below eq 28's P_max (its outer generators reach lam*
        # first): the grid stops at the last pressure that solves, and the law continues linearly from it.
        top = 1.25 * self.pressure_max
        ps, a, da = [], [], []
        for p in np.linspace(0.0, top, EQUILIBRIUM_VOLUME_NODES):
            try:
                ai, di = self.stretch_and_slope(float(p), jammed)
                if p == 0.0:
                    # At rest no fiber is taut yet, so the Hessian there gives the free (left) slope; the
                    # fibers tighten at any p > 0: take the right-hand slope just above 0.
                    di = self.stretch_and_slope(1e-6, jammed)[1]
            except ModelError:
                break
            ps.append(float(p))
            a.append(ai)
            da.append(di)
        if len(ps) < 2:
            raise ModelError(f"segment {self.segment.name!r}: no equilibrium above 0 Pa for pattern {jammed!r}")
        spline = CubicHermiteSpline(ps, a, da)
        tab = self._tables[jammed] = (spline, spline.derivative(), spline.derivative(2), ps[-1], a[-1], da[-1],
                                      da[0])
        return tab

    def __call__(self, p: float, jammed: tuple[bool, ...] = ()) -> tuple[float, float, float]:
        spline, d1, d2, p_top, a_top, s_top, s0 = self._table(tuple(bool(j) for j in jammed))
        v0 = self.rest_volume
        if p < 0.0:
            # c <= 1 keeps V >= V0 exp(p/K) > 0; c = 1 (free extension) is the kinematic law's exp(p/K).
            K = self._K
            c = min(s0 * K, 1.0)
            e = math.exp(p / K)
            return v0 * (1.0 + c * (e - 1.0)), v0 * c * e / K, v0 * c * e / (K * K)
        if p > p_top:
            return v0 * (a_top + s_top * (p - p_top)), v0 * s_top, 0.0
        return v0 * float(spline(p)), v0 * float(d1(p)), v0 * float(d2(p))


@dataclass(frozen=True)
class MembraneVolume:
    """Membrane chamber: V = V0 (A_top + A_bottom)/2 (module docstring)."""

    stretch: object  # a stretch law of the free faces: p -> (lam, dlam/dp, d2lam/dp2)
    rest_volume: float  # m^3, V0
    fibers: tuple[str, ...] = ("top/f0", "top/f1", "bottom/f0", "bottom/f1")

    def __call__(self, p: float, jammed: tuple[bool, ...] = ()) -> tuple[float, float, float]:
        from ..membrane_patterns import free_directions

        lam, d1, d2 = self.stretch(p)
        state = dict(zip(self.fibers, jammed)) if jammed else {n: False for n in self.fibers}
        faces = free_directions(state)
        n2 = sum(1 for f in faces if all(f))          # faces free both ways: area lam^2
        n1 = sum(1 for f in faces if sum(f) == 1)     # free one way: area lam
        n0 = 2 - n1 - n2
        half = 0.5 * self.rest_volume
        V = half * (n2 * lam * lam + n1 * lam + n0)
        dV = half * (2.0 * n2 * lam + n1) * d1
        d2V = half * ((2.0 * n2 * lam + n1) * d2 + 2.0 * n2 * d1 * d1)
        return V, dV, d2V
