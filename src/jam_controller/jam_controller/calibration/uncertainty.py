"""The tip's uncertainty from a calibrated scene's covariance, first order (pure).

A calibrated scene carries the covariance ``C`` of its fitted constants (``calibration.covariance``,
:class:`jam_model.scene.CalibrationSpec`). At a plan's pattern and pressures, the tip moves with the
constants by the model's Jacobian ``J`` (m per unit of each constant; central differences at the
fitted values), so the tip's covariance is ``J C J^T`` (m^2): how far the model's prediction of the
tip may be from the actuator's because its constants are known only so well. A plan's predicted
error is a distance to the target: its standard deviation from the constants is that covariance
seen along the error (:meth:`TipUncertainty.std_along`), or in the worst direction when the
predicted error is ~0 (:attr:`TipUncertainty.std`), reported beside the sensor-noise std.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Mapping

import numpy as np

from jam_model.model_constants import constant_values, parse_constants, with_constants
from jam_model.scene import Scene

from .fit import predict_tips
from .samples import Sample

__all__ = ["TipUncertainty", "tip_uncertainty"]

_RELATIVE_STEP = 1e-4      # central-difference step of each constant, relative to its value


@dataclass(frozen=True)
class TipUncertainty:
    covariance: np.ndarray     # (3, 3) m^2, of the chain's tip position from the constants' covariance
    jacobian: np.ndarray       # (3, n) m per unit of each constant (in calibration.parameters' order)

    @property
    def std(self) -> float:
        """m, the standard deviation in the direction the tip is least certain (largest eigenvalue)."""
        return float(np.sqrt(max(np.linalg.eigvalsh(self.covariance).max(), 0.0)))

    def std_along(self, direction) -> float:
        """m, the standard deviation of the tip along ``direction`` (any length; zero: :attr:`std`)."""
        u = np.asarray(direction, dtype=float)
        norm = float(np.linalg.norm(u))
        if not norm > 0.0 or not np.isfinite(norm):
            return self.std
        u = u / norm
        return float(np.sqrt(max(u @ self.covariance @ u, 0.0)))


def tip_uncertainty(scene: Scene, chain: str, jammed: Iterable[str], pressures: Mapping[str, float],
                    vacuum: float | None = None) -> TipUncertainty | None:
    """The tip uncertainty of ``chain`` with the fibers ``jammed`` (names, at ``vacuum`` Pa gauge, default the
    scene's vacuum_pressure) and the chamber ``pressures`` (Pa gauge; chambers not named at 0) from the scene's
    calibration covariance; None when the scene carries none."""
    spec = scene.calibration
    if spec is None or spec.covariance_matrix is None:
        return None
    constants = parse_constants(spec.parameters, [s.name for s in scene.segments])
    values = constant_values(scene, constants)
    jammed = set(jammed)
    v = scene.vacuum_pressure if vacuum is None else vacuum
    sample = Sample(chain, {f: (v if f in jammed else 0.0) for f in scene.fiber_names},
                    {c: float(pressures.get(c, 0.0)) for c in scene.chamber_names}, (0.0, 0.0, 0.0))
    columns = []
    for i, value in enumerate(values):
        h = _RELATIVE_STEP * value
        up, down = values.copy(), values.copy()
        up[i] += h
        down[i] -= h
        tips = [predict_tips(with_constants(scene, constants, x), [sample])[0] for x in (up, down)]
        columns.append((tips[0] - tips[1]) / (2.0 * h))
    jacobian = np.stack(columns, axis=1)
    covariance = jacobian @ spec.covariance_matrix @ jacobian.T
    return TipUncertainty(0.5 * (covariance + covariance.T), jacobian)
