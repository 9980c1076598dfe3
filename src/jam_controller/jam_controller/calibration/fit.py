"""Fit the model's constants to measured tips (pure: no rclpy).

Given samples (:mod:`.samples`: the measured pressures of a settled pose and the measured tip)
and the constants to fit (:mod:`jam_model.model_constants`: ``ogden.unit``, ``fiber_radius``,
``length_scale``, ``<seg>.fiber_radius``, ``<seg>.length``), :func:`fit` finds the values that make
the model's tips at the measured pressures closest to the measured tips:

1. **Identifiability first.** The Jacobian of the tips with respect to the constants (central
   differences, each constant relative to its scene value) must have full rank: its columns are
   normalised and a singular value below :data:`RANK_RTOL` of the largest means the data cannot
   tell some constants apart (or do not move with one at all). The fit is then refused with the
   constants of that direction and what data would identify them (:class:`Unidentifiable`).
2. **Weights from the noise each sample's measurements explain**: the standard error of its
   measured tip (``tip_std``) and that of its mean chamber pressures (``chamber_std``) carried
   through the model's sensitivity to them (20 Pa of sensor noise moves the arm's predicted tip
   by up to 1 mm, ten times more at some poses than at others). Each residual is divided by it;
   samples without a ``tip_std`` (a CSV without the column) leave the fit unweighted.
3. **Bounded, robust least squares** (scipy's ``least_squares``, trust region reflective): a
   plain fit gives the residuals' scale (from the median distance, at least 1 in units of the
   expected noise); a second fit uses the ``soft_l1`` loss at three times that scale, so that a
   few bad samples (a marker knocked, a pose that never settled) weigh little. Bounds keep every
   constant where the model has a shape (the Ogden unit above the one whose limit point is the
   largest measured pressure).
4. **Standard errors and correlations** from the Jacobian at the solution over the inlier
   samples (a distance below :data:`OUTLIER_SIGMAS` residual scales): covariance
   ``s^2 (J^T J)^-1`` with ``s^2`` the residual variance (about 1 when the noise explains the
   residual; a model-form error widens them, as it should).
5. **The verdict on the residual**: its rms in units of the noise each sample's measurements
   explain; more than :data:`MODEL_FORM_RATIO` is a *model-form error*: the model cannot
   represent this actuator, the constants are the best it has (not a failure; reported).

With ``register`` the rigid transform of the motion-capture frame (:mod:`.registration`) is fitted
too: its start is the Kabsch registration of the scene's tips onto the measured ones, then its
rotation (a rotation vector on top of the start) and translation join the constants.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from jam_model.errors import ModelError
from jam_model.kinematics import Mode, pattern_geometry
from jam_model.model_constants import Constant, ConstantKind, constant_values, parse_constants, with_constants
from jam_model.scene import Scene

from .registration import RigidTransform, kabsch
from .samples import Sample
from jam_model.channels import fiber_channel

__all__ = ["FitError", "FitResult", "FittedConstant", "MODEL_FORM_RATIO", "RANK_RTOL", "ResidualVerdict",
           "Unidentifiable", "fit", "predict_tips"]

#: 1: a normalised Jacobian whose smallest singular value is below this fraction of its largest is rank-deficient.
RANK_RTOL = 1e-6
#: 1: a residual (rms per coordinate) this many times the samples' standard error is a model-form error.
MODEL_FORM_RATIO = 3.0
#: 1: a sample whose distance exceeds this many residual scales is an outlier (left out of the standard errors)
OUTLIER_SIGMAS = 5.0
#: normalised bounds (x the scene's value) of each kind of constant
_BOUNDS = {ConstantKind.OGDEN_UNIT: (0.2, 5.0), ConstantKind.FIBER_RADIUS: (0.2, 5.0), ConstantKind.LENGTH: (0.5, 2.0)}
_STEP = 1e-5                 # central-difference step: relative for constants, rad and m for the registration
_STD_FLOOR = 1e-6            # m: a sample's expected noise is taken as at least this (a CSV may say std 0)
_REGISTRATION_NAMES = ("mocap.rx", "mocap.ry", "mocap.rz", "mocap.x", "mocap.y", "mocap.z")


class FitError(ValueError):
    """A fit that cannot be made; the message is one line that says why."""


class Unidentifiable(FitError):
    """The data cannot identify some of the constants asked for (rank-deficient Jacobian)."""

    def __init__(self, message: str, names: Sequence[str]):
        super().__init__(message)
        self.names = tuple(names)


class ResidualVerdict(enum.Enum):
    NOISE = "noise"              # the residual is what the measurement noise explains
    MODEL_FORM = "model_form"    # larger: the model cannot represent this actuator (its best constants)
    UNKNOWN = "unknown"          # the samples carry no standard error to judge by


@dataclass(frozen=True)
class FittedConstant:
    constant: Constant
    start: float                 # the scene's value (SI, 1 for length_scale)
    value: float                 # fitted (SI)
    std_error: float             # SI


@dataclass(frozen=True)
class FitResult:
    constants: tuple[FittedConstant, ...]
    covariance: np.ndarray           # (n, n) of the constants, SI units squared
    names: tuple[str, ...]           # every fitted quantity: the constants, then mocap.* when registered
    correlation: np.ndarray          # (N, N) of every fitted quantity
    samples: tuple[Sample, ...]
    measured: np.ndarray             # (m, 3) m, the measured tips (tip frame)
    predicted_before: np.ndarray     # (m, 3) m, the scene's tips (registered by the Kabsch start when registering)
    predicted_after: np.ndarray      # (m, 3) m, the calibrated model's tips (tip frame)
    outliers: tuple[int, ...]        # sample indices left out of the standard errors
    noise: float                     # m, rms std of one coordinate of a sample's residual the noise explains
    residual_ratio: float            # 1, rms of the residuals in units of the noise each sample's explains (nan)
    verdict: ResidualVerdict
    scene: Scene                     # the scene with the fitted constants
    registration: RigidTransform | None = None
    registration_std: np.ndarray | None = None   # (6,) rad (rotation vector) and m (translation)
    registration_start_rms: float = math.nan     # m, rms distance after the Kabsch start (scene constants)
    mocap_frame: str = ""                        # frame_id of the measured tips ('': the scene's)

    @staticmethod
    def _distances(predicted, measured) -> np.ndarray:
        return np.linalg.norm(np.asarray(predicted) - np.asarray(measured), axis=1)

    @property
    def distances_before(self) -> np.ndarray:
        return self._distances(self.predicted_before, self.measured)

    @property
    def distances_after(self) -> np.ndarray:
        return self._distances(self.predicted_after, self.measured)

    @property
    def rms_before(self) -> float:
        """m, rms of the samples' tip distances with the scene's constants."""
        return float(np.sqrt(np.mean(self.distances_before ** 2)))

    @property
    def rms_after(self) -> float:
        return float(np.sqrt(np.mean(self.distances_after ** 2)))

    @property
    def max_before(self) -> float:
        return float(self.distances_before.max())

    @property
    def max_after(self) -> float:
        return float(self.distances_after.max())


# ------------------------------------------------------------------ the model's tips
@dataclass(frozen=True)
class _Inputs:
    chain: int
    patterns: tuple
    pressures: np.ndarray
    vacuums: tuple


def _inputs(scene: Scene, samples: Sequence[Sample]) -> list[_Inputs]:
    from jam_model.chain_model import chain_vacuums
    from jam_model.measurement import StateError, chain_inputs, chamber_inputs, measured_inputs

    chains = {c.name: i for i, c in enumerate(scene.chains)}
    out = []
    for k, s in enumerate(samples):
        if s.chain not in chains:
            raise FitError(f"sample {k} ({s.source}): chain {s.chain!r} is not one of the scene's {list(chains)}")
        chain = scene.chains[chains[s.chain]]
        try:
            fibers = measured_inputs(scene, list(s.fiber_pressure), list(s.fiber_pressure.values()),
                                     scene.jam_threshold)
            chambers = chamber_inputs(scene, list(s.chamber_pressure), list(s.chamber_pressure.values()))
        except StateError as exc:
            raise FitError(f"sample {k} ({s.source}): {exc}") from None
        segments = scene.chain_segments(chain)
        patterns, pressures = chain_inputs(segments, fibers, chambers)
        out.append(_Inputs(chains[s.chain], tuple(patterns), pressures, tuple(chain_vacuums(segments, fibers))))
    return out


def _tips(scene: Scene, inputs: Sequence[_Inputs]) -> np.ndarray:
    from jam_model.chain_model import chain_model

    out = np.empty((len(inputs), 3))
    chains = [(scene.chain_segments(c), c.base) for c in scene.chains]
    for k, x in enumerate(inputs):
        segments, base = chains[x.chain]
        pose = chain_model(scene, segments, x.patterns, x.pressures, x.vacuums, base=base).pose
        out[k] = np.asarray(pose.tips[-1])[:3, 3]
    return out


def predict_tips(scene: Scene, samples: Sequence[Sample]) -> np.ndarray:
    """(m, 3) m: the scene model's tip of each sample's chain at the sample's pressures (base frame)."""
    try:
        return _tips(scene, _inputs(scene, samples))
    except ModelError as exc:
        raise FitError(f"the model has no shape at a sample: {exc}") from None


# ------------------------------------------------------------------ identifiability
_HINTS = {ConstantKind.OGDEN_UNIT: "free extension (no fiber of a segment jammed) at several pressures",
          ConstantKind.FIBER_RADIUS: "bending of {segs} (one fiber or an adjacent pair jammed)",
          ConstantKind.LENGTH: "{segs} free, locked or bent at several pressures, each segment at pressures of its own"}


def data_summary(scene: Scene, samples: Sequence[Sample]) -> str:
    """How many samples extend, bend and lock each segment, for people."""
    counts = {s.name: {m: 0 for m in Mode} for s in scene.segments}
    for sample in samples:
        for seg in scene.segments:
            jammed = [-sample.fiber_pressure.get(fiber_channel(seg.name, j), 0.0) > scene.jam_threshold
                      for j in range(seg.n_fibers)]
            counts[seg.name][pattern_geometry(seg.fiber_angles, np.array(jammed)).mode] += 1
    parts = [f"{name} {c[Mode.EXTEND]} free, {c[Mode.BEND]} bent, {c[Mode.LOCKED]} locked"
             for name, c in counts.items()]
    return f"{len(samples)} samples ({'; '.join(parts)})"


def _hint(names: Sequence[str], constants: Sequence[Constant]) -> str:
    out = []
    for c in constants:
        if c.name in names:
            segs = "segment " + c.segments[0] if len(c.segments) == 1 else "every segment"
            out.append(f"{c.name}: {_HINTS[c.kind].format(segs=segs)}")
    if any(n.startswith("mocap.") for n in names):
        out.append("the mocap frame: tips spread in three dimensions (bends in several directions)")
    return "; ".join(out)


def _check_rank(jac: np.ndarray, names: Sequence[str], constants, summary: str, where: str) -> None:
    norms = np.linalg.norm(jac, axis=0)
    flat = [n for n, v in zip(names, norms) if not v > 0.0]
    if flat:
        raise Unidentifiable(f"the data cannot identify {', '.join(flat)}: the tips do not move with "
                             f"{'it' if len(flat) == 1 else 'them'} at all ({where}); needed: "
                             f"{_hint(flat, constants)}; the data: {summary}", flat)
    _, sv, vt = np.linalg.svd(jac / norms, full_matrices=False)
    ratio = sv[-1] / sv[0]
    if len(sv) < len(names) or ratio < RANK_RTOL:
        null = vt[-1]
        bad = [n for n, v in zip(names, null) if abs(v) > 0.2] or list(names)
        raise Unidentifiable(f"the data cannot tell {', '.join(bad)} apart: a change of them together moves the "
                             f"tips by {ratio:.2g} of the strongest change ({where}); needed: "
                             f"{_hint(bad, constants)}; the data: {summary}", bad)


# ------------------------------------------------------------------ the fit
def _central_jacobian(residual, z: np.ndarray, steps: np.ndarray) -> np.ndarray:
    columns = []
    for i, h in enumerate(steps):
        up, down = z.copy(), z.copy()
        up[i] += h
        down[i] -= h
        columns.append((residual(up) - residual(down)) / (2.0 * h))
    return np.stack(columns, axis=1)


def _unit_lower_bound(scene: Scene, samples: Sequence[Sample]) -> float:
    """x the scene's Ogden unit: the lowest unit whose limit-point pressure stays 2 % above the
    largest measured chamber pressure (the limit-point pressure is linear in the unit, eq 28)."""
    from jam_model.actuator import limit_point

    p_limit = min(limit_point(scene.ogden, s.inner_radius, s.wall_thickness)[1] for s in scene.segments)
    p_max = max((p for s in samples for c, p in s.chamber_pressure.items() if c in {g.name for g in scene.segments}),
                default=0.0)
    return 1.02 * p_max / p_limit


def _pressure_variance(scene: Scene, inputs: Sequence[_Inputs], samples: Sequence[Sample]) -> np.ndarray:
    """(m,) m^2: the variance of one coordinate of each sample's model tip from the noise of its mean chamber
    pressures (``chamber_std``), through the model's sensitivity to them (central differences)."""
    out = np.zeros(len(samples))
    for k, (x, sample) in enumerate(zip(inputs, samples)):
        chain = scene.chains[x.chain]
        for i, name in enumerate(chain.segments):
            sigma = float(sample.chamber_std.get(name, 0.0))
            if not sigma > 0.0:
                continue
            h = max(10.0, sigma)
            up, down = x.pressures.copy(), x.pressures.copy()
            up[i] += h
            down[i] = max(down[i] - h, 0.0)
            moved = _tips(scene, [replace(x, pressures=up), replace(x, pressures=down)])
            slope = (moved[0] - moved[1]) / (up[i] - down[i])
            out[k] += float(np.mean(slope ** 2)) * sigma ** 2
    return out


def _expected_std(scene: Scene, inputs: Sequence[_Inputs], samples: Sequence[Sample]) -> np.ndarray | None:
    """(m,) m: the standard deviation of one coordinate of each sample's residual that its measurements
    explain, the measured tip's own (``tip_std``) and the model's at the noisy mean pressures; at least
    :data:`_STD_FLOOR`. None when a sample carries no ``tip_std``."""
    stds = np.array([s.tip_std for s in samples], dtype=float)
    if not np.all(np.isfinite(stds)):
        return None
    return np.maximum(np.sqrt(stds ** 2 + _pressure_variance(scene, inputs, samples)), _STD_FLOOR)


def _scale(normalized: np.ndarray, weighted: bool) -> float:
    """The residuals' scale per coordinate from the median 3-d distance (1.538 sigma for a Gaussian); in
    units of the expected noise when weighted, and then at least 1."""
    scale = float(np.median(np.linalg.norm(normalized, axis=1))) / 1.538
    return max(scale, 1.0) if weighted else scale


def fit(scene: Scene, samples: Sequence[Sample], names: Sequence[str], *,
        register: bool = False) -> FitResult:
    """Fit the constants ``names`` (and with ``register`` the mocap frame) to the samples (module
    docstring). Raises FitError (Unidentifiable for a rank-deficient set) with the reason."""
    samples = tuple(samples)
    if not samples:
        raise FitError("no samples to fit")
    try:
        constants = parse_constants(names, [s.name for s in scene.segments])
    except ModelError as exc:
        raise FitError(str(exc)) from None
    frames = sorted({s.frame_id for s in samples} - {"", scene.frame_id})
    if frames and not register:
        raise FitError(f"the tips are measured in frame {frames[0]!r}, the scene's base frame is {scene.frame_id!r}: "
                       f"fit the transform between them too (--register)")
    measured = np.array([s.tip for s in samples], dtype=float)
    if not np.isfinite(measured).all():
        raise FitError("a sample's measured tip is not finite")
    n = len(constants)
    total = n + (6 if register else 0)
    if 3 * len(samples) <= total:
        raise FitError(f"{len(samples)} samples give {3 * len(samples)} coordinates, not more than the {total} "
                       f"quantities to fit: collect more")
    inputs = _inputs(scene, samples)
    start = constant_values(scene, constants)
    lower = np.array([_BOUNDS[c.kind][0] for c in constants])
    upper = np.array([_BOUNDS[c.kind][1] for c in constants])
    for i, c in enumerate(constants):
        if c.kind is ConstantKind.OGDEN_UNIT:
            lower[i] = max(lower[i], _unit_lower_bound(scene, samples))
            if not lower[i] < 1.0:
                raise FitError(f"the samples' chamber pressures reach the limit point of the scene's Ogden unit "
                               f"({start[i]:.6g} Pa): the scene cannot be the start of a fit to them")

    def model_tips(x: np.ndarray) -> np.ndarray:
        return _tips(with_constants(scene, constants, start * x[:n]), inputs)

    try:
        before_base = model_tips(np.ones(n))
    except ModelError as exc:
        raise FitError(f"the scene's model has no shape at a sample: {exc}") from None
    summary = data_summary(scene, samples)
    expected = _expected_std(scene, inputs, samples)
    weighted = expected is not None
    weights = 1.0 / expected if weighted else np.ones(len(samples))
    start_rms = math.nan
    if register:
        try:
            transform0, start_rms = kabsch(before_base, measured)
        except ValueError as exc:
            raise FitError(str(exc)) from None
        rotation0 = transform0.rotation

        def registered(z: np.ndarray, tips: np.ndarray) -> np.ndarray:
            return (Rotation.from_rotvec(z[n:n + 3]) * rotation0).apply(tips) + z[n + 3:n + 6]

        z0 = np.concatenate([np.ones(n), np.zeros(3), transform0.translation])
        predicted_before = transform0.apply(before_base)
    else:
        def registered(z: np.ndarray, tips: np.ndarray) -> np.ndarray:
            return tips

        z0 = np.ones(n)
        predicted_before = before_base

    def residual(z: np.ndarray) -> np.ndarray:
        return ((registered(z, model_tips(z)) - measured) * weights[:, None]).ravel()

    all_names = tuple(c.name for c in constants) + (_REGISTRATION_NAMES if register else ())
    steps = np.full(total, _STEP)
    try:
        _check_rank(_central_jacobian(residual, z0, steps), all_names, constants, summary,
                    "at the scene's constants")
        lo = np.concatenate([lower, np.full(total - n, -np.inf)])
        hi = np.concatenate([upper, np.full(total - n, np.inf)])
        plain = least_squares(residual, z0, bounds=(lo, hi), jac="3-point", x_scale="jac", method="trf")
        scale = _scale(plain.fun.reshape(-1, 3), weighted)
        z = plain.x
        if scale > 0.0:
            robust = least_squares(residual, plain.x, bounds=(lo, hi), jac="3-point", x_scale="jac", method="trf",
                                   loss="soft_l1", f_scale=3.0 * scale)
            z = robust.x
        jac = _central_jacobian(residual, z, steps)
        _check_rank(jac, all_names, constants, summary, "at the fitted constants")
        normalized = residual(z).reshape(-1, 3)
    except ModelError as exc:
        raise FitError(f"the model has no shape at a sample during the fit: {exc}") from None
    scale = _scale(normalized, weighted)
    distances = np.linalg.norm(normalized, axis=1)
    inliers = distances <= OUTLIER_SIGMAS * scale if scale > 0 else np.ones(len(samples), bool)
    rows = np.repeat(inliers, 3)
    j_in = jac[rows]
    dof = int(rows.sum()) - total
    variance = float(np.sum(normalized[inliers] ** 2)) / dof if dof > 0 else math.nan
    try:
        cov = np.linalg.inv(j_in.T @ j_in) * variance
        cov = 0.5 * (cov + cov.T)
    except np.linalg.LinAlgError:
        raise Unidentifiable(f"the inlier samples cannot identify {', '.join(all_names)}; the data: {summary}",
                             all_names) from None
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        correlation = cov / np.outer(std, std)
    correlation[~np.isfinite(correlation)] = 0.0
    np.fill_diagonal(correlation, 1.0)
    scale_si = np.concatenate([start, np.ones(total - n)])
    values = start * z[:n]
    cov_si = cov[:n, :n] * np.outer(start, start)
    fitted = tuple(FittedConstant(c, float(s), float(v), float(e))
                   for c, s, v, e in zip(constants, start, values, std[:n] * scale_si[:n]))
    ratio = float(np.sqrt(np.mean(normalized ** 2))) if weighted else math.nan
    verdict = ResidualVerdict.UNKNOWN if not weighted else (
        ResidualVerdict.MODEL_FORM if ratio > MODEL_FORM_RATIO else ResidualVerdict.NOISE)
    registration = registration_std = None
    if register:
        registration = RigidTransform(Rotation.from_rotvec(z[n:n + 3]) * rotation0, z[n + 3:n + 6].copy())
        registration_std = std[n:].copy()
    calibrated = with_constants(scene, constants, values)
    return FitResult(constants=fitted, covariance=cov_si, names=all_names, correlation=correlation,
                     samples=samples, measured=measured, predicted_before=predicted_before,
                     predicted_after=normalized / weights[:, None] + measured,
                     outliers=tuple(int(i) for i in np.flatnonzero(~inliers)),
                     noise=float(np.sqrt(np.mean(expected ** 2))) if weighted else math.nan,
                     residual_ratio=ratio, verdict=verdict, scene=calibrated, registration=registration,
                     registration_std=registration_std, registration_start_rms=start_rms,
                     mocap_frame=frames[0] if frames else "")
