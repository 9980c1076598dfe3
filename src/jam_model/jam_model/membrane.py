"""Natural shapes of a jamming-fiber bilayer membrane (Note S4), qualitative model.

Layer stretch -> natural curvature of a bilayer beam (eqs 32-33, Timoshenko-type), then
one of four cases:

  flat      no curvature.
  cylinder  case 1: one principal direction bends with the beam curvature k0, the other
            stays straight (K = 0).
  cap       case 2: with a = a-bar (the paper's assumption before bifurcation) the
            stretching term of eq 30 vanishes and the bending term is minimised by
            b = b-bar, i.e. L = N = k0: a spherical cap with k1 = k2 = k0.  Eq 35 (which
            contradicts a = a-bar) is available as an option: ``shape_factor=g`` gives
            L = k0 g^4 / (1 + g^4) (eq 35 solved for L), and g -> infinity recovers k0.
  saddle    case 3, eq 36: a = (1 + lam^2)/2 I, b = 3 (lam^2 - 1)/(4 h) diag(-1, 1); the
            principal curvatures are the roots of det(b - k a) = 0 (eq 37):
            k = -+3 (lam^2 - 1) / (2 h (1 + lam^2)), H = 0, K < 0.

``stretch`` is the layer stretch: lam_tb (top relative to bottom, eqs 32-33) for the
cylinder and the cap, the lam of eq 36 for the saddle.  Frame: x, y in the membrane
plane (k1 is the curvature along x, k2 along y), z along the normal from the bottom layer
to the top layer; a negative curvature bends the surface away from the top layer (for
lam > 1 the longer top layer ends up convex).

Sampled points: a square n x n grid of material points (x, y) clipped to the disc of the
given radius, mapped onto the surface.  The cylinder and the cap use the exact surfaces
(circle / sphere of the principal curvature, arc length along x for the cylinder,
geodesic radius for the cap); the saddle uses the osculating quadric
z = (k1 x^2 + k2 y^2)/2 (exact curvatures at the centre only: no surface has constant
K < 0 and H = 0).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import eigh
from scipy.optimize import brentq

from .errors import ModelError
from .params import OgdenParams, _check_int, _check_positive, _check_real, _fmt

__all__ = ["MembraneShape", "membrane_shape", "membrane_shape_for_pattern", "bilayer_beam",
           "principal_curvatures", "membrane_stretch_from_pressure", "thin_shell_stretch_gain",
           "SHEAR_MODULUS", "CASES"]

#: Pa, small-strain shear modulus mu0 = 2 (C10 + C01) of the Note S5 silicone (Mooney-Rivlin
#: C10 = 0.0214 MPa, C01 = 0.0104 MPa), the same as the actuator's (docs/model.md).
SHEAR_MODULUS = 2.0 * (21.4e3 + 10.4e3)

CASES = ("flat", "cylinder", "cap", "saddle")


@dataclass(frozen=True)
class MembraneShape:
    case: str
    stretch: float
    thickness: float                          # m, total bilayer thickness h
    principal_curvatures: tuple[float, float]  # (k1 along x, k2 along y), 1/m
    gaussian: float                           # 1/m^2, K = k1 k2
    mean: float                               # 1/m, H = (k1 + k2)/2
    points: np.ndarray                        # (M, 3) m
    natural_stretch: float = 1.0              # Lambda0 (eq 32) for the stretch given
    natural_curvature: float = 0.0            # k0 (eq 33), 1/m


def bilayer_beam(stretch, thickness, m: float = 1.0, n: float = 1.0) -> tuple[float, float]:
    """Eqs 32-33: mid-plane stretch Lambda0 and curvature k0 (1/m) of a bilayer beam.

    stretch: lam_tb (> 0), thickness: total h (m), m: thickness ratio top/bottom,
    n: modulus ratio top/bottom.  At m = n = 1:
    Lambda0 = 8 lam (lam + 1)/(lam^2 + 14 lam + 1),
    k0 = -3 (lam - 1)(lam^2 + 14 lam + 1) / (8 h lam (lam + 1)^2).
    """
    lam = _check_positive("stretch", stretch)
    h = _check_positive("thickness", thickness, "m")
    m = _check_positive("m", m)
    n = _check_positive("n", n)
    inner = lam + m * n * (3 + lam + m * (3 + m + m * m * n + 3 * (1 + m) * lam))
    den = m ** 4 * n ** 2 + 2 * m * (2 + m * (3 + 2 * m)) * n * lam + lam ** 2
    Lambda0 = lam * inner / den
    k0 = 6 * (lam - 1) * m * (1 + m) ** 2 * n * den / (-h * lam * inner ** 2)
    return float(Lambda0), float(k0)


def principal_curvatures(a, b) -> tuple[float, float]:
    """Roots k of det(b - k a) = 0 (eq 37) for symmetric 2x2 forms a (positive definite), b."""
    A = np.asarray(a, dtype=float)
    B = np.asarray(b, dtype=float)
    if A.shape != (2, 2) or B.shape != (2, 2) or not (np.isfinite(A).all() and np.isfinite(B).all()):
        raise ModelError("a and b must be finite 2x2 arrays")
    if not (np.allclose(A, A.T) and np.allclose(B, B.T)):
        raise ModelError("a and b must be symmetric")
    if not (np.linalg.eigvalsh(A) > 0).all():
        raise ModelError("the metric a must be positive definite")
    k = eigh(B, A, eigvals_only=True)
    return float(k[0]), float(k[1])


def _sinc(x):
    return np.sinc(x / math.pi)   # sin(x)/x, exact at 0


def _grid(radius: float, n: int) -> np.ndarray:
    g = np.linspace(-radius, radius, n)
    X, Y = np.meshgrid(g, g, indexing="ij")
    keep = X * X + Y * Y <= radius * radius * (1 + 1e-12)
    return np.stack([X[keep], Y[keep]], axis=1)


def _surface(case: str, k1: float, k2: float, xy: np.ndarray) -> np.ndarray:
    x, y = xy[:, 0], xy[:, 1]
    if case == "flat":
        return np.column_stack([x, y, np.zeros_like(x)])
    if case == "cylinder":       # circle of the non-zero curvature, arc length along its axis
        if k1 == 0.0 and k2 != 0.0:   # bends along y (yz-plane), generators along x
            half = 0.5 * k2 * y
            return np.column_stack([x, y * _sinc(2 * half), y * half * _sinc(half) ** 2])
        half = 0.5 * k1 * x           # bends along x (xz-plane), generators along y
        return np.column_stack([x * _sinc(2 * half), y, x * half * _sinc(half) ** 2])
    if case == "cap":            # sphere of curvature k1 = k2, rho = geodesic radius
        rho = np.hypot(x, y)
        half = 0.5 * k1 * rho
        radial = _sinc(2 * half)                     # sin(k rho)/(k rho)
        return np.column_stack([x * radial, y * radial, rho * half * _sinc(half) ** 2])
    return np.column_stack([x, y, 0.5 * (k1 * x * x + k2 * y * y)])


def _check_sampling(thickness, radius, n) -> tuple[float, float, int]:
    """Validated (h m, radius m, n points per side)."""
    h = _check_positive("thickness", thickness, "m")
    rad = _check_positive("radius", radius, "m")
    npts = _check_int("n", n, 2)
    if npts > 2001:
        raise ModelError(f"n must be an integer in [2, 2001] (grid points per side), got {npts}")
    return h, rad, npts


def membrane_shape(case: str, stretch: float, thickness: float, radius: float = 0.05, n: int = 21,
                   shape_factor: float | None = None) -> MembraneShape:
    """Natural shape of the membrane for one of CASES (see the module docstring)."""
    if not isinstance(case, str) or case not in CASES:
        raise ModelError(f"case must be one of {CASES}, got {case!r}")
    lam = _check_positive("stretch", stretch)
    h, rad, npts = _check_sampling(thickness, radius, n)
    Lambda0, k0 = bilayer_beam(lam, h)
    if case == "flat":
        k1 = k2 = 0.0
    elif case == "cylinder":
        k1, k2 = k0, 0.0
    elif case == "cap":
        L = k0
        if shape_factor is not None:
            g = _check_positive("shape_factor", shape_factor)
            L = k0 * g ** 4 / (1.0 + g ** 4)          # eq 35: L + g^4 (L - k0) = 0
        k1 = k2 = L
    else:
        a = 0.5 * (1.0 + lam * lam) * np.eye(2)
        b = 3.0 * (lam * lam - 1.0) / (4.0 * h) * np.diag([-1.0, 1.0])
        k1, k2 = principal_curvatures(a, b)         # ascending: k1 <= 0 along x for lam >= 1
        if lam < 1.0:
            k1, k2 = k2, k1                          # keep k1 the x direction (diag(-1, 1))
        if lam == 1.0:
            k1 = k2 = 0.0
    if shape_factor is not None and case != "cap":
        _check_positive("shape_factor", shape_factor)   # validated, only the cap uses it
    pts = _surface(case, k1, k2, _grid(rad, npts))
    if not np.isfinite(pts).all():   # pragma: no cover - all forms are bounded
        raise ModelError("membrane surface evaluation produced non-finite points")
    return MembraneShape(case=case, stretch=lam, thickness=h, principal_curvatures=(k1, k2), gaussian=k1 * k2,
                         mean=0.5 * (k1 + k2), points=pts, natural_stretch=Lambda0, natural_curvature=k0)


def _held_face_beam(top_length: float, bottom_length: float, h: float) -> tuple[float, float]:
    """(Lambda0, k0) of eqs 32-33 for one direction whose faces have grown to these lengths
    (1 or the free stretch), relative to the shorter face: eq 33 at longer/shorter >= 1 when the
    top is longer, its exact negative when the bottom is (the mirror image); (1, 0) if equal."""
    if top_length == bottom_length:
        return bilayer_beam(1.0, h)
    Lambda0, k0 = bilayer_beam(max(top_length, bottom_length) / min(top_length, bottom_length), h)
    return Lambda0, (k0 if top_length > bottom_length else -k0)


def membrane_shape_for_pattern(jammed, free_stretch: float, thickness: float, radius: float = 0.05, n: int = 21,
                               shape_factor: float | None = None) -> MembraneShape:
    """Natural shape of the membrane for a jammed pattern of its four fiber sets.

    ``jammed``: {"top/f0", "top/f1", "bottom/f0", "bottom/f1"} -> bool (f0 along x, f1 along y);
    ``free_stretch``: the stretch lam of a face where no set holds it (from the pressure).
    Per principal direction i, lam_tb,i = (1 + e [top free along i]) / (1 + e [bottom free
    along i]), e = lam - 1 (``membrane_patterns.layer_stretch_ratios``), and
    k_i = k0(lam_tb,i) of eq 33 (eq 31: b-bar = diag(k0,1, k0,2)), so the face that grows ends
    up convex along every direction in which it alone is free. The shape class is
    ``membrane_patterns.shape_class``. The cap may use eq 35 (``shape_factor``). The saddle
    keeps eq 36's magnitude 3 |lam^2 - 1| / (2 h (1 + lam^2)) (eq 37 with diagonal a and b) and
    takes each direction's sign from its lam_tb,i. ``stretch`` in the result is the free stretch.
    """
    from .membrane_patterns import free_directions, layer_stretch_ratios, shape_class

    lam = _check_positive("free_stretch", free_stretch)
    h, rad, npts = _check_sampling(thickness, radius, n)
    if shape_factor is not None:
        g = _check_positive("shape_factor", shape_factor)
    case = shape_class(jammed)
    ratios = layer_stretch_ratios(jammed, lam)
    # Eq 33 measures lengths in the bottom layer's frame, so k0(1/lam) = lam |k0(lam)|: the dome and its
    # mirror (the other face jammed) would differ by the factor lam although the equal layers (m = n = 1)
    # make them mirror images. Each direction is evaluated with the held (shorter) face as the reference,
    # at the ratio longer/shorter >= 1, and the sign says which face is longer: mirrors are exact negatives.
    faces = free_directions(jammed)
    beams = [_held_face_beam(lam if faces[0][i] else 1.0, lam if faces[1][i] else 1.0, h) for i in (0, 1)]
    if case == "saddle":
        a_ii = 0.5 * (1.0 + lam * lam)                                  # eq 36, a = a_ii I
        b_mag = 3.0 * abs(lam * lam - 1.0) / (4.0 * h)                  # eq 36, |b_ii|
        curv = [0.0 if r == 1.0 else -math.copysign(b_mag, r - 1.0) / a_ii for r in ratios]   # eq 37
    else:
        curv = [k0 + 0.0 for _, k0 in beams]                             # + 0.0: no -0.0
        if case == "cap" and shape_factor is not None:
            curv = [k * g ** 4 / (1.0 + g ** 4) for k in curv]          # eq 35
    k1, k2 = (float(c) for c in curv)
    pts = _surface(case, k1, k2, _grid(rad, npts))
    if not np.isfinite(pts).all():   # pragma: no cover - all forms are bounded
        raise ModelError("membrane surface evaluation produced non-finite points")
    main = 0 if abs(beams[0][1]) >= abs(beams[1][1]) else 1
    return MembraneShape(case=case, stretch=lam, thickness=h, principal_curvatures=(k1, k2), gaussian=k1 * k2,
                         mean=0.5 * (k1 + k2), points=pts, natural_stretch=beams[main][0],
                         natural_curvature=beams[main][1] + 0.0)


def thin_shell_stretch_gain(radius: float, thickness: float, shear_modulus: float = SHEAR_MODULUS) -> float:
    """d lam / dP (1/Pa) of a membrane face, from a thin-shell (Laplace) estimate.

    The inflated membrane is taken as the hemispherical cap of Note S4 case 2 over the disc of
    the given radius a, so its radius of curvature is a and its tension per unit length is
    N = P a / 2 (Laplace). The growing face, one of the two equal layers (T = h/2, Note S4:
    m = 1), carries it: sigma = P a / (2 T) = P a / h. Small-strain equibiaxial stretching of
    the incompressible silicone (nu = 1/2) gives sigma = E/(1 - nu) e = 6 mu0 e. Hence
    e = P a / (6 mu0 h) and c = a / (6 mu0 h). For a = 50 mm, h = 2 mm and the Note S5
    silicone (mu0 = 63.6 kPa): c = 6.55e-5 1/Pa. It is a small-strain estimate: valid while
    c P is small (c P = 0.1 at 1.5 kPa here) and below the bare sheet's limit point
    (``membrane_stretch_from_pressure``, ~1.58 kPa for this sheet).
    """
    a = _check_positive("radius", radius, "m")
    h = _check_positive("thickness", thickness, "m")
    mu0 = _check_positive("shear_modulus", shear_modulus, "Pa")
    return a / (6.0 * mu0 * h)


# --------------------------------------------------------------------------- pressure -> stretch
def _sphere_g(lam, mu, alphas):
    return sum(m_ * (lam ** (a - 3.0) - lam ** (-2.0 * a - 3.0)) for m_, a in zip(mu, alphas))


@functools.lru_cache(maxsize=32)
def _sphere_limit(ogden: OgdenParams):
    mu = tuple(float(v) for v in ogden.mu)
    alphas = tuple(float(a) for a in ogden.alphas)
    grid = np.geomspace(1.0, 1e3, 4001)
    g = _sphere_g(grid, mu, alphas)
    i = int(np.argmax(g))
    if i == grid.size - 1:
        return grid[-1], float(g[-1]), mu, alphas
    from scipy.optimize import minimize_scalar
    res = minimize_scalar(lambda x: -_sphere_g(x, mu, alphas), bounds=(grid[max(i - 1, 0)], grid[i + 1]),
                          method="bounded", options={"xatol": 1e-13})
    return float(res.x), float(-res.fun), mu, alphas


def membrane_stretch_from_pressure(pressure, ogden: OgdenParams | None = None, radius_of_curvature: float = 0.05,
                                   thickness: float = 1e-3) -> float:
    """Equibiaxial stretch of an inflated thin spherical Ogden shell, stable branch.

    P = (2 T / R) sum mu_p (lam^(a_p - 3) - lam^(-2 a_p - 3)) (Laplace, sigma = P r / (2 t),
    r = lam R, t = T / lam^2).  This is one documented choice of the pressure -> layer
    stretch map that Note S4 leaves open: the free layer of a membrane whose other layer is
    held by jammed fibers grows by lam, so lam_tb = lam.  P >= the shell's limit pressure
    is refused.
    """
    og = OgdenParams() if ogden is None else ogden
    if not isinstance(og, OgdenParams):
        raise ModelError(f"ogden must be an OgdenParams, got {type(og).__name__}")
    p = _check_real("pressure", pressure)
    R = _check_positive("radius_of_curvature", radius_of_curvature, "m")
    T = _check_positive("thickness", thickness, "m")
    lam_hi, g_hi, mu, alphas = _sphere_limit(og)
    k = 2.0 * T / R
    p_hi = k * g_hi
    if p < 0.0:
        raise ModelError(f"pressure must be >= 0 Pa gauge, got {_fmt(p)} Pa; valid range 0 <= pressure < "
                         f"{_fmt(p_hi)} Pa")
    if p >= p_hi:
        raise ModelError(f"pressure = {_fmt(p)} Pa is at or above the spherical shell's limit pressure "
                         f"{_fmt(p_hi)} Pa (lam* = {lam_hi:.6g}), {_fmt(p - p_hi)} Pa beyond it")
    if p == 0.0:
        return 1.0
    return float(brentq(lambda x: k * _sphere_g(x, mu, alphas) - p, 1.0, lam_hi, xtol=1e-15, rtol=8.9e-16))
