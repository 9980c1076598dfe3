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
from ..params import OgdenParams
from ._checks import ModelError

__all__ = ["LinearStretch", "OgdenStretch", "SegmentVolume", "MembraneVolume", "arc_length_coefficients"]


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


def _d2g(lam, mu, alphas):
    """g''(lam) of eq 28's material function g (Pa per unit stretch^2 before the factor 2T/R)."""
    out = 0.0
    for m, a in zip(mu, alphas):
        out += m * ((a - 1.0) * (a - 2.0) * lam ** (a - 3.0)
                    - (0.5 * a + 1.0) * (0.5 * a + 2.0) * lam ** (-0.5 * a - 3.0))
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
        object.__setattr__(self, "_slope0", 1.0 / (k * _dg(1.0, mu, alphas)))   # dlam/dp at p = 0, 1/Pa
        if has_limit:
            object.__setattr__(self, "_knee", (p_knee,) + self._on_branch(p_knee)[:2])

    def _on_branch(self, p):
        lam = _stretch_scalar(p, self.ogden, self.inner_radius, self.wall_thickness)
        d1 = self._k * _dg(lam, self._mu, self._alphas)        # dP/dlam, Pa
        d2 = self._k * _d2g(lam, self._mu, self._alphas)       # d2P/dlam2, Pa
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
