"""Parameter sets of the jamming-fiber model (SI units throughout).

Defaults: Table S2 (fiber), Table S3 (Ogden), Note S5 (actuator geometry); see
``docs/model.md``.  Every dataclass is frozen (hence hashable, so results that depend
only on parameters can be cached) and validates itself in ``__post_init__``.

The small ``_check_*`` helpers at the bottom are shared by the physics modules of the
package; they raise :class:`jam_model.errors.ModelError` with the parameter's name, the
value given and the valid range.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np

from .errors import ModelError

__all__ = ["FiberParams", "OgdenParams", "SegmentParams", "DEFAULT_FIBER_ANGLES"]

#: Eight fibers evenly spaced, j*pi/4 (the omnidirectional actuator of Fig 4).
DEFAULT_FIBER_ANGLES: tuple[float, ...] = tuple(j * math.pi / 4.0 for j in range(8))

_DEFAULT_OGDEN_COEFFICIENTS = (3.842, -0.3533)
_DEFAULT_OGDEN_ALPHAS = (1.915, 3.019)
#: mu_p = coefficient_p * unit, chosen so that 0.5 * sum mu_p alpha_p = 63.6 kPa, the
#: small-strain shear modulus 2 (C10 + C01) of the FEA material of Note S5.
DEFAULT_OGDEN_UNIT = 63.6e3 / (0.5 * sum(c * a for c, a in zip(_DEFAULT_OGDEN_COEFFICIENTS,
                                                                _DEFAULT_OGDEN_ALPHAS)))


# --------------------------------------------------------------------------- helpers
def _fmt(value) -> str:
    try:
        return f"{float(value):.6g}"
    except (TypeError, ValueError):
        return repr(value)


def _check_real(name: str, value) -> float:
    """A finite real scalar (bool refused)."""
    if type(value) is float or type(value) is int:
        if value == value and value not in (math.inf, -math.inf):
            return float(value)
        raise ModelError(f"{name} must be finite, got {value!r}")
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Real, np.floating, np.integer)):
        # accept 0-d numpy arrays too
        if isinstance(value, np.ndarray) and value.ndim == 0 and np.issubdtype(value.dtype, np.number) \
                and not np.issubdtype(value.dtype, np.bool_) and not np.iscomplexobj(value):
            value = value.item()
        else:
            raise ModelError(f"{name} must be a finite real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ModelError(f"{name} must be finite, got {v!r}")
    return v


def _check_positive(name: str, value, unit: str = "") -> float:
    v = _check_real(name, value)
    if not v > 0.0:
        raise ModelError(f"{name} must be > 0{(' ' + unit) if unit else ''}, got {_fmt(v)}")
    return v


def _check_nonneg(name: str, value, unit: str = "") -> float:
    v = _check_real(name, value)
    if not v >= 0.0:
        raise ModelError(f"{name} must be >= 0{(' ' + unit) if unit else ''}, got {_fmt(v)}")
    return v


def _check_range(name: str, value, lo: float, hi: float, lo_closed: bool = True,
                 hi_closed: bool = True) -> float:
    v = _check_real(name, value)
    ok_lo = v >= lo if lo_closed else v > lo
    ok_hi = v <= hi if hi_closed else v < hi
    if not (ok_lo and ok_hi):
        rng = f"{'[' if lo_closed else '('}{_fmt(lo)}, {_fmt(hi)}{']' if hi_closed else ')'}"
        raise ModelError(f"{name} must be in {rng}, got {_fmt(v)}")
    return v


def _check_int(name: str, value, minimum: int = 1) -> int:
    """An integer >= minimum; integral floats (8.0) are accepted, 8.5 and bools are not."""
    if type(value) is int and value >= minimum:
        return value
    if isinstance(value, (bool, np.bool_)):
        raise ModelError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if isinstance(value, (numbers.Integral, np.integer)):
        iv = int(value)
    elif isinstance(value, (numbers.Real, np.floating)):
        fv = float(value)
        if not math.isfinite(fv) or not fv.is_integer():
            raise ModelError(f"{name} must be an integer >= {minimum}, got {value!r}")
        iv = int(fv)
    else:
        raise ModelError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if iv < minimum:
        raise ModelError(f"{name} must be an integer >= {minimum}, got {iv}")
    return iv


def _as_float_array(name: str, value) -> np.ndarray:
    """A float64 array with only finite entries (bools and complex refused)."""
    try:
        arr = np.asarray(value)
    except Exception as exc:  # pragma: no cover - exotic inputs
        raise ModelError(f"{name} must be an array of finite real numbers, got {value!r}") from exc
    if arr.dtype == np.bool_ or not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise ModelError(f"{name} must be an array of finite real numbers, got dtype {arr.dtype}")
    arr = arr.astype(np.float64, copy=False)
    if not np.isfinite(arr).all():
        bad = arr[~np.isfinite(arr)].ravel()[0]
        raise ModelError(f"{name} must be finite everywhere, got {bad!r}")
    return arr


# --------------------------------------------------------------------------- params
#: An unjammed fiber in the equilibrium model: ``free`` (k = 0, the paper's kinematics; Note S1 calls
#: its effect negligible) or ``eq9`` (eq 9's N k_s + k_m, 35.3 N/m with Table S2, restraining the wall).
UNJAMMED_MODELS = ("free", "eq9")


@dataclass(frozen=True)
class FiberParams:
    """Minimal jamming-fiber model parameters (Note S2, Table S2), SI units."""

    E: float = 82e3           # Pa, Young's modulus of the silicone
    nu: float = 0.5           # Poisson ratio
    L: float = 0.120          # m, fibril length
    t0: float = 1e-3          # m, initial thickness of the silicone interface
    A_c: float = 1e-6         # m^2, fibril cross-section
    A_m: float = 25e-6        # m^2, membrane cross-section
    A_pp: float = 48e-6       # m^2, polyester-polyester shear area
    A_ps: float = 48e-6       # m^2, polyester-silicone shear area
    A_pm: float = 72e-6       # m^2, polyester-membrane shear area
    alpha: float = 0.15       # effective contact ratio (fitted)
    e: float = 0.1            # shear area ratio (fitted)
    mu: float = 1.52          # static friction coefficient (fitted)
    n_fibrils: int = 8        # N
    gamma: float = 0.7        # polyester length fraction, [0, 1)
    unjammed: str = "free"    # UNJAMMED_MODELS: what an unjammed fiber does in the equilibrium model

    def __post_init__(self):
        s = object.__setattr__
        if self.unjammed not in UNJAMMED_MODELS:
            raise ModelError(f"FiberParams.unjammed must be one of {list(UNJAMMED_MODELS)}, got {self.unjammed!r}")
        s(self, "E", _check_positive("FiberParams.E", self.E, "Pa"))
        s(self, "nu", _check_range("FiberParams.nu", self.nu, -1.0, 0.5, lo_closed=False))
        s(self, "L", _check_positive("FiberParams.L", self.L, "m"))
        s(self, "t0", _check_positive("FiberParams.t0", self.t0, "m"))
        s(self, "A_c", _check_positive("FiberParams.A_c", self.A_c, "m^2"))
        s(self, "A_m", _check_nonneg("FiberParams.A_m", self.A_m, "m^2"))
        s(self, "A_pp", _check_positive("FiberParams.A_pp", self.A_pp, "m^2"))
        s(self, "A_ps", _check_nonneg("FiberParams.A_ps", self.A_ps, "m^2"))
        s(self, "A_pm", _check_positive("FiberParams.A_pm", self.A_pm, "m^2"))
        s(self, "alpha", _check_range("FiberParams.alpha", self.alpha, 0.0, 1.0, lo_closed=False))
        s(self, "e", _check_range("FiberParams.e", self.e, 0.0, 1.0))
        s(self, "mu", _check_nonneg("FiberParams.mu", self.mu))
        s(self, "n_fibrils", _check_int("FiberParams.n_fibrils", self.n_fibrils, 1))
        s(self, "gamma", _check_range("FiberParams.gamma", self.gamma, 0.0, 1.0, hi_closed=False))

    @property
    def G(self) -> float:
        """Shear modulus of the silicone, E / (2 (1 + nu)), Pa."""
        return self.E / (2.0 * (1.0 + self.nu))


#: The chamber wall's generators: ``uniaxial`` (eq 28 as printed: lam, lam^-1/2, lam^-1/2) or
#: ``constrained`` (the radius held by the radial fibers, lam_2 = 1, lam_3 = 1/lam: the wall in planar
#: tension, P = (2T/R) sum mu_p (lam^(a_p-1) - lam^(-a_p-1))).
WALL_LAWS = ("uniaxial", "constrained")


@dataclass(frozen=True)
class OgdenParams:
    """N-term incompressible Ogden law (Table S3); mu_p = coefficients_p * unit (Pa)."""

    alphas: tuple[float, ...] = _DEFAULT_OGDEN_ALPHAS
    coefficients: tuple[float, ...] = _DEFAULT_OGDEN_COEFFICIENTS
    unit: float = DEFAULT_OGDEN_UNIT   # Pa, ~20.22 kPa
    wall_law: str = "uniaxial"         # WALL_LAWS: the state of stress of the chamber wall's generators

    def __post_init__(self):
        s = object.__setattr__
        if self.wall_law not in WALL_LAWS:
            raise ModelError(f"OgdenParams.wall_law must be one of {list(WALL_LAWS)}, got {self.wall_law!r}")
        try:
            alphas = tuple(_check_real(f"OgdenParams.alphas[{i}]", a) for i, a in enumerate(self.alphas))
            coeffs = tuple(_check_real(f"OgdenParams.coefficients[{i}]", c)
                           for i, c in enumerate(self.coefficients))
        except TypeError as exc:
            raise ModelError("OgdenParams.alphas and .coefficients must be sequences of numbers") from exc
        if len(alphas) == 0 or len(alphas) != len(coeffs):
            raise ModelError(f"OgdenParams.alphas and .coefficients must have the same length >= 1, got "
                             f"{len(alphas)} and {len(coeffs)}")
        for i, a in enumerate(alphas):
            if a == 0.0:
                raise ModelError(f"OgdenParams.alphas[{i}] must be non-zero, got 0")
        s(self, "alphas", alphas)
        s(self, "coefficients", coeffs)
        s(self, "unit", _check_positive("OgdenParams.unit", self.unit, "Pa"))
        mu0 = 0.5 * sum(c * a for c, a in zip(coeffs, alphas)) * self.unit
        if not mu0 > 0.0:
            raise ModelError(f"OgdenParams: initial shear modulus 0.5*sum(mu_p*alpha_p) must be > 0 Pa "
                             f"(stable at small strain), got {_fmt(mu0)} Pa")

    @property
    def lateral_exponent(self) -> float:
        """c with the generator's thickness stretch lam^-c: 1/2 for the uniaxial wall of eq 28
        (lam, lam^-1/2, lam^-1/2), 1 for the constrained one (hoop held: lam, 1, 1/lam)."""
        return 0.5 if self.wall_law == "uniaxial" else 1.0

    @property
    def mu(self) -> np.ndarray:
        """mu_p in Pa."""
        return np.asarray(self.coefficients, dtype=float) * self.unit

    @property
    def shear_modulus(self) -> float:
        """Small-strain shear modulus 0.5 * sum mu_p alpha_p, Pa."""
        return 0.5 * float(np.dot(self.mu, self.alphas))


@dataclass(frozen=True)
class SegmentParams:
    """One cylindrical actuator segment (Note S5 defaults)."""

    name: str = "seg0"
    fiber_angles: tuple[float, ...] = field(default=DEFAULT_FIBER_ANGLES)  # rad, base xy-plane from x, CCW
    length: float = 0.120          # m, rest length L
    inner_radius: float = 11.3e-3  # m, R in eq 28
    wall_thickness: float = 1.2e-3  # m, T in eq 28
    fiber_radius: float = 12.5e-3  # m, r in eq 29

    def __post_init__(self):
        s = object.__setattr__
        if not isinstance(self.name, str) or not self.name:
            raise ModelError(f"SegmentParams.name must be a non-empty string, got {self.name!r}")
        try:
            angles = tuple(_check_real(f"SegmentParams.fiber_angles[{i}]", a)
                           for i, a in enumerate(self.fiber_angles))
        except TypeError as exc:
            raise ModelError(f"SegmentParams.fiber_angles must be a sequence of angles (rad), got "
                             f"{self.fiber_angles!r}") from exc
        if len(angles) > 1:
            w = np.sort(np.mod(np.asarray(angles), 2.0 * math.pi))
            gaps = np.diff(np.concatenate([w, [w[0] + 2.0 * math.pi]]))
            if gaps.min() < 1e-9:
                raise ModelError(f"SegmentParams.fiber_angles must be distinct modulo 2*pi (>= 1e-9 rad apart), "
                                 f"got {angles!r}")
        s(self, "fiber_angles", angles)
        s(self, "length", _check_positive("SegmentParams.length", self.length, "m"))
        s(self, "inner_radius", _check_positive("SegmentParams.inner_radius", self.inner_radius, "m"))
        s(self, "wall_thickness", _check_positive("SegmentParams.wall_thickness", self.wall_thickness, "m"))
        s(self, "fiber_radius", _check_positive("SegmentParams.fiber_radius", self.fiber_radius, "m"))

    @property
    def n_fibers(self) -> int:
        return len(self.fiber_angles)
