"""The calibrated scene file a fit writes (pure: PyYAML, no rclpy).

The calibrated scene is the scene file it started from with the fitted keys changed
(``ogden.unit``, ``<seg>.fiber_radius``, ``<seg>.length``: ``fiber_radius`` and ``length_scale``
become every segment's own key), a ``calibration`` block (:class:`jam_model.scene.CalibrationSpec`:
which constants were fitted, their covariance, the registration of the mocap frame) and a comment
block at the top with the fit's date, data and residuals. It is an ordinary parameter file:
every node loads it as any other scene (``--params-file`` or a scene path).
"""

from __future__ import annotations

import datetime
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from jam_model.model_constants import scene_keys
from jam_model.scene import CalibrationSpec, Scene, flatten

from .fit import FitResult, data_summary

__all__ = ["calibrated_scene", "calibrated_scene_text", "format_value", "utc_now", "write_calibrated_scene"]


def utc_now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).replace(microsecond=0).isoformat().replace("+00:00", "Z")


def format_value(value: float, unit: str, digits: int = 6) -> str:
    """A value for people: lengths in mm, the rest in its SI unit, ``digits`` significant digits."""
    if unit == "m":
        return f"{value * 1e3:.{digits}g} mm"
    return f"{value:.{digits}g}{' ' + unit if unit != '1' else ''}"


def calibrated_scene(result: FitResult, date: str, data: str) -> Scene:
    """The fit's scene with its calibration block."""
    registration = result.registration
    spec = CalibrationSpec(parameters=tuple(c.constant.name for c in result.constants),
                           covariance=tuple(float(v) for v in np.asarray(result.covariance).ravel()),
                           date=date, data=data, samples=len(result.samples), rms_residual=result.rms_after,
                           mocap_frame=(result.mocap_frame or "mocap") if registration is not None else "",
                           mocap_xyz=registration.xyz if registration is not None else None,
                           mocap_rpy=registration.rpy if registration is not None else None)
    return replace(result.scene, calibration=spec)


def _nest(flat: dict[str, Any]) -> dict[str, Any]:
    tree: dict[str, Any] = {}
    for key, value in flat.items():
        node = tree
        *parents, leaf = key.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return tree


def _comment(result: FitResult, scene: Scene, date: str, data: str) -> list[str]:
    lines = [f"Calibrated by `calibrate fit` on {date} from {data}.",
             f"Data: {data_summary(scene, result.samples)}.", "Fitted (value +- standard error; the scene's before):"]
    for c in result.constants:
        unit = c.constant.unit
        lines.append(f"  {c.constant.name} = {format_value(c.value, unit)} +- {format_value(c.std_error, unit, 2)} "
                     f"({format_value(c.start, unit)})")
    lines.append(f"Tip residual: rms {result.rms_before * 1e3:.3g} -> {result.rms_after * 1e3:.3g} mm, "
                 f"max {result.max_before * 1e3:.3g} -> {result.max_after * 1e3:.3g} mm"
                 + (f" ({result.residual_ratio:.2g} x what the noise explains: {result.verdict.value})"
                    if not math.isnan(result.residual_ratio) else " (noise unknown)")
                 + (f"; {len(result.outliers)} outlier sample(s) left out of the errors" if result.outliers else ""))
    if result.registration is not None:
        t = result.registration
        lines.append(f"Mocap frame {scene.calibration.mocap_frame!r}: the base at xyz "
                     f"{', '.join(f'{v:.6g}' for v in t.xyz)} m, rpy "
                     f"{', '.join(f'{math.degrees(v):.5g}' for v in t.rpy)} deg (calibration.mocap_*)")
    lines.append("calibration.covariance: the fitted constants' covariance, row-major, SI units squared.")
    return ["# " + line if line else "#" for line in lines]


def calibrated_scene_text(source_text: str, result: FitResult, data: str, date: str | None = None) -> str:
    """The calibrated scene file: ``source_text`` (the scene file fitted from) with the fitted keys, the
    calibration block and the comment block (module docstring)."""
    import yaml

    date = date or utc_now()
    scene = calibrated_scene(result, date, data)
    tree = yaml.safe_load(source_text)
    if not isinstance(tree, dict) or not isinstance(tree.get("/**"), dict):
        raise ValueError("the scene file has no '/**' section to calibrate")
    flat = flatten(tree["/**"].get("ros__parameters") or {})
    flat = {k: v for k, v in flat.items() if not k.startswith("calibration.")}
    for fitted in result.constants:
        for key in scene_keys(fitted.constant):
            segment, _, leaf = key.rpartition(".")
            flat[key] = float(scene.ogden.unit if key == "ogden.unit" else getattr(scene.segment(segment), leaf))
    flat.update(scene.calibration.to_parameters())
    out = {section: ({"ros__parameters": _nest(flat)} if section == "/**" else body) for section, body in tree.items()}
    body = yaml.safe_dump(out, sort_keys=False, default_flow_style=None, width=120, allow_unicode=True)
    return "\n".join(_comment(result, scene, date, data)) + "\n" + body


def write_calibrated_scene(path: str | Path, source_text: str, result: FitResult, data: str,
                           date: str | None = None) -> Scene:
    """Write the calibrated scene to a new file and load it back (a file that does not load is not kept)."""
    from jam_model.scene import load_scene

    path = Path(path)
    path.write_text(calibrated_scene_text(source_text, result, data, date), encoding="utf-8")
    try:
        return load_scene(path)
    except Exception:
        path.unlink()
        raise
