"""Closing the loop on a measured tip (pure: no rclpy, no messages).

The planner's ``tip_feedback`` parameter: ``model`` judges the pose the model predicts from the
measured pressures (the paper's model is then never checked), ``measured`` judges the tip a
motion-capture system measures (``tip_pose_measured``). This module holds what ``measured`` needs
besides the execution policy (:mod:`jam_controller.execution`):

- :class:`TipFilter`: exponential smoothing of one chain's measured tip, its noise estimated
  from consecutive samples, and the latency known: only samples stamped at or after a given
  instant (a command change plus ``settle_time``) count. A tip whose newest sample is older than
  ``timeout`` (by its stamp, against the planner's clock) is STALE: the hold goes on the model.
- :func:`jacobian` and :func:`tip_step`: the trim. The model's Jacobian of the tips with respect to
  the chamber pressures (finite differences) maps the *measured* tip error to a setpoint change,
  a least-squares step, bounded per trim and to [0, pressure_max]. A model 20 % off gives a
  Jacobian off by about as much: each trim still removes most of the error (Gauss-Newton with an
  approximate Jacobian; 70-75 % per trim on the arm with the Ogden unit 20 % off), so the
  measured tip converges.
- :func:`fit_mismatch`: the online estimate of the mismatch used to re-plan when the trims
  cannot remove the measured error (the pattern the model chose is wrong for this actuator): the
  Ogden unit and a scale of every fiber radius that make the model's tips at the measured
  pressures closest to the measured tips (least squares over the samples so far). These are the
  two constants the paper leaves open (the unit matched to the FEA's modulus, r against R). They
  are told apart by one tip of a bent chain: eq 28 is linear in the moduli, so the unit moves
  the stretch and with it both curvature and arc length, while r moves the curvature alone
  (kappa r, hence s, does not depend on r, eq 29). A rest length or free-fiber stiffness that
  is off is absorbed only in part (the trims take the rest).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

import numpy as np

__all__ = ["MismatchFit", "TipFeedback", "TipFilter", "TipObservation", "TipStatus", "TipStep", "fit_mismatch",
           "jacobian", "tip_step"]

_JACOBIAN_STEP = 50.0     # Pa: finite-difference step of the tips' sensitivity to one chamber pressure
_NOISE_ALPHA = 0.02       # 1: smoothing of the noise-variance estimate (about 50 samples)


class TipFeedback(enum.Enum):
    MODEL = "model"            # judge the model's pose from the measured pressures (the default)
    MEASURED = "measured"      # judge the measured tip


class TipStatus(enum.Enum):
    NONE = "none"              # no usable sample for the current command yet
    FRESH = "fresh"
    STALE = "stale"            # samples stopped (or lag) for longer than the timeout


@dataclass(frozen=True)
class TipObservation:
    """The filtered measured tips of the planned chains, in plan order, for the execution policy."""

    points: np.ndarray         # (k, 3) m, scene base frame
    std: float                 # m, standard deviation of one filtered coordinate (the worst chain)
    samples: int               # samples in the filters (since the last command change)


class TipFilter:
    """One chain's measured tip: smoothed, with its noise, and whether it is fresh."""

    def __init__(self, filter_time: float = 0.1, timeout: float = 0.2, min_samples: int = 5):
        self.filter_time = filter_time      # s, time constant of the smoothing
        self.timeout = timeout              # s, a newest sample older than this is stale
        self.min_samples = min_samples      # samples since the last reset before the value is used
        self.newest: float | None = None    # s, stamp of the newest sample received (used or not)
        self._since = -math.inf
        self._value: np.ndarray | None = None
        self._last_raw: np.ndarray | None = None
        self._last_stamp: float | None = None
        self._variance = math.nan           # m^2, of one raw coordinate
        self._alpha = 1.0                   # 1, the smoothing factor of the last sample
        self.samples = 0

    def reset(self, since: float) -> None:
        """Start again from samples stamped at or after ``since`` (s): a command changed the pose."""
        self._since = since
        self._value = None
        self._last_stamp = None
        self.samples = 0

    def add(self, stamp: float, position: Sequence[float]) -> None:
        """A measured tip (m) stamped ``stamp`` (s); samples older than the newest one are ignored."""
        x = np.asarray(position, dtype=float)
        if x.shape != (3,) or not np.isfinite(x).all() or not math.isfinite(stamp):
            return
        if self.newest is not None and stamp <= self.newest:
            return
        self.newest = stamp
        if stamp < self._since:
            return
        # The noise from consecutive samples of a settled pose only: a moving tip is not noise.
        if self._value is not None:
            half_square = 0.5 * float(np.mean((x - self._last_raw) ** 2))
            self._variance = half_square if math.isnan(self._variance) else \
                self._variance + _NOISE_ALPHA * (half_square - self._variance)
        self._last_raw = x
        dt = 0.01 if self._last_stamp is None else max(stamp - self._last_stamp, 1e-4)
        self._last_stamp = stamp
        self.samples += 1
        alpha = 1.0 - math.exp(-dt / self.filter_time) if self.filter_time > 0 else 1.0
        # The plain mean until there are 1/alpha samples (as the pressure filter of execution.py).
        weight = max(alpha, 1.0 / self.samples)
        self._value = x.copy() if self._value is None else self._value + weight * (x - self._value)
        self._alpha = alpha

    def status(self, now: float) -> TipStatus:
        """FRESH when the newest sample is at most ``timeout`` old at ``now`` (s) and enough samples
        count since the last reset; STALE when samples came and stopped; NONE otherwise."""
        if self.newest is not None and now - self.newest > self.timeout:
            return TipStatus.STALE
        if self._value is None or self.samples < self.min_samples:
            return TipStatus.NONE
        return TipStatus.FRESH

    def age(self, now: float) -> float:
        """s since the newest sample's stamp (inf: none yet)."""
        return math.inf if self.newest is None else now - self.newest

    @property
    def value(self) -> np.ndarray | None:
        return None if self._value is None else self._value.copy()

    @property
    def std(self) -> float:
        """m: standard deviation of one filtered coordinate, noise std x sqrt(alpha / (2 - alpha))."""
        if math.isnan(self._variance) or self._value is None:
            return 0.0
        return math.sqrt(self._variance * self._alpha / (2.0 - self._alpha))


Predict = Callable[[Mapping[str, float]], np.ndarray]


def jacobian(predict: Predict, pressures: Mapping[str, float], names: Sequence[str]) -> np.ndarray:
    """(3 k, n) m/Pa: the predicted tips' sensitivity to each named chamber pressure (finite differences)."""
    base = np.asarray(predict(pressures), dtype=float)[..., :3, 3].ravel()
    columns = []
    for name in names:
        shifted = dict(pressures)
        shifted[name] = pressures[name] + _JACOBIAN_STEP
        columns.append((np.asarray(predict(shifted), dtype=float)[..., :3, 3].ravel() - base) / _JACOBIAN_STEP)
    return np.stack(columns, axis=1)


@dataclass(frozen=True)
class TipStep:
    setpoints: dict[str, float]    # Pa gauge, the new setpoints
    change: float                  # Pa, largest setpoint change
    expected_error: float          # m, the error the linear model expects after the step (worst chain)
    limited: bool                  # a setpoint is at a bound (0 or pressure_max), or the step was shortened


def tip_step(jac: np.ndarray, error: np.ndarray, setpoints: Mapping[str, float], names: Sequence[str],
             pressure_max: float, max_change: float) -> TipStep | None:
    """Setpoints moved to remove the measured tip ``error`` ((k, 3) m, plan minus measured) through the
    Jacobian ``jac`` ((3 k, n) m/Pa): least squares, at most ``max_change`` Pa per channel, within
    [0, pressure_max]. None when the bounds leave nothing to change."""
    e = np.asarray(error, dtype=float).ravel()
    scale = np.linalg.norm(jac, axis=0)
    scale[scale == 0.0] = 1.0
    step, *_ = np.linalg.lstsq(jac / scale, e, rcond=1e-6)
    step = step / scale
    shortened = False
    largest = float(np.max(np.abs(step))) if step.size else 0.0
    if largest > max_change:
        step *= max_change / largest
        shortened = True
    new = {}
    clipped = False
    for i, name in enumerate(names):
        value = float(np.clip(setpoints[name] + step[i], 0.0, pressure_max))
        clipped |= value != setpoints[name] + step[i]
        new[name] = value
    actual = np.array([new[n] - setpoints[n] for n in names])
    if not np.any(np.abs(actual) >= 1e-6):
        return None
    expected = (e - jac @ actual).reshape(-1, 3)
    return TipStep(setpoints=new, change=float(np.max(np.abs(actual))),
                   expected_error=float(np.max(np.linalg.norm(expected, axis=1))), limited=shortened or clipped)


@dataclass(frozen=True)
class MismatchFit:
    """The model's constants fitted to measured tips: the online estimate of the mismatch."""

    unit: float                    # Pa, the Ogden unit that fits the measured tips best
    radius_scale: float            # 1, every segment's fiber radius times this fits them best
    scene_unit: float              # Pa, the scene's Ogden unit
    rms_before: float              # m, rms tip error of the samples with the model's constants before the fit
    rms_after: float               # m, with the fitted ones
    samples: int

    def text(self) -> str:
        return (f"effective Ogden unit {self.unit:.5g} Pa ({100.0 * (self.unit / self.scene_unit - 1.0):+.1f} % of "
                f"the scene's) and fiber radii x {self.radius_scale:.4f}, fitted to {self.samples} measured tips: "
                f"rms error {self.rms_before * 1e3:.2f} -> {self.rms_after * 1e3:.2f} mm")


def fit_mismatch(residuals: Callable[[float, float], np.ndarray], scene_unit: float, start: tuple[float, float],
                 samples: int, bounds: tuple[float, float] = (0.5, 2.0)) -> MismatchFit:
    """The Ogden unit (Pa) and fiber-radius scale (1) in ``bounds`` x the scene's that minimize
    ``residuals(unit, radius_scale)`` ((m,) m: the model's tips at the measured pressures minus the
    measured tips, every sample), by least squares from ``start`` (the model's constants now)."""
    from scipy.optimize import least_squares

    def relative(x) -> np.ndarray:
        return np.asarray(residuals(x[0] * scene_unit, x[1]), dtype=float)

    x0 = np.clip([start[0] / scene_unit, start[1]], bounds[0], bounds[1])
    r0 = relative(x0)
    before = float(np.sqrt(np.mean(r0 * r0))) if r0.size else 0.0
    result = least_squares(relative, x0, bounds=([bounds[0]] * 2, [bounds[1]] * 2), x_scale=[0.1, 0.1],
                           diff_step=1e-4)
    after = float(np.sqrt(np.mean(result.fun ** 2))) if result.fun.size else 0.0
    x = result.x
    if not after < before:           # no better than the model already is: keep it
        x, after = x0, before
    return MismatchFit(unit=float(x[0] * scene_unit), radius_scale=float(x[1]), scene_unit=scene_unit,
                       rms_before=before, rms_after=after, samples=samples)
