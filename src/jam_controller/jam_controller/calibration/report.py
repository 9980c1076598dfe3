"""The fit's report for people: a text table and a plot (pure: matplotlib with the Agg backend).

The text says the tip residual before (the scene's constants) and after the fit, rms and max in
mm, what the measurement noise explains and the verdict, each constant with its standard error,
the correlation matrix, the registration of the mocap frame and the outliers. The plot shows
the measured against the predicted tips (before and after) and each sample's residual.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .fit import FitResult, ResidualVerdict, data_summary
from .scene_file import format_value

__all__ = ["plot", "report_text"]

_VERDICTS = {
    ResidualVerdict.NOISE: "the residual is what the measurement noise explains",
    ResidualVerdict.MODEL_FORM: ("a model-form error: no constants of this model reproduce the actuator (it does what "
                                 "the model lacks: finite fiber stiffness, hysteresis, gravity ...); the constants are "
                                 "the model's best, their standard errors include the misfit"),
    ResidualVerdict.UNKNOWN: "the samples carry no standard error: the residual cannot be judged against the noise",
}


def _short(name: str, width: int) -> str:
    return name if len(name) <= width else name[:width - 1] + "~"


def report_text(result: FitResult, scene_name: str, data: str) -> str:
    lines = [f"calibrate fit: scene {scene_name!r} from {data}", f"data: {data_summary(result.scene, result.samples)}",
             "", "tip residual (mm)             rms        max",
             f"  scene's constants   {result.rms_before * 1e3:11.4g} {result.max_before * 1e3:10.4g}",
             f"  fitted              {result.rms_after * 1e3:11.4g} {result.max_after * 1e3:10.4g}"]
    if not math.isnan(result.noise):
        lines.append(f"  noise explains      {result.noise * math.sqrt(3.0) * 1e3:11.4g}            "
                     f"(rms of a sample's tip distance; the fit's is {result.residual_ratio:.3g} x that)")
    lines.append(f"verdict: {result.verdict.value}: {_VERDICTS[result.verdict]}")
    if result.outliers:
        d = result.distances_after
        lines.append("outliers (left out of the standard errors): " + ", ".join(
            f"sample {i} ({result.samples[i].source or 'no source'}: {d[i] * 1e3:.3g} mm)" for i in result.outliers))
    lines += ["", f"{'constant':22s} {'scene':>14s} {'fitted':>14s} {'std error':>14s}   change"]
    for c in result.constants:
        unit = c.constant.unit
        lines.append(f"  {c.constant.name:20s} {format_value(c.start, unit):>14s} {format_value(c.value, unit):>14s} "
                     f"{format_value(c.std_error, unit, 2):>14s}   {100.0 * (c.value / c.start - 1.0):+.3g} %")
    if result.registration is not None:
        t, e = result.registration, result.registration_std
        start = result.registration_start_rms * 1e3
        lines += ["", f"registration: the base frame in the mocap frame {result.mocap_frame or '(unnamed)'!r} "
                      f"(rms after the Kabsch start with the scene's constants: {start:.4g} mm)",
                  "  xyz (mm)  " + "  ".join(f"{v * 1e3:10.4f} +- {s * 1e3:.2g}" for v, s in zip(t.xyz, e[3:])),
                  "  rpy (deg) " + "  ".join(f"{math.degrees(v):10.4f}" for v in t.rpy)
                  + f"   (rotation std error {math.degrees(float(np.linalg.norm(e[:3]))):.2g} deg)",
                  f"  static transform: ros2 run tf2_ros static_transform_publisher --x {t.xyz[0]:.6g} "
                  f"--y {t.xyz[1]:.6g} --z {t.xyz[2]:.6g} --roll {t.rpy[0]:.6g} --pitch {t.rpy[1]:.6g} "
                  f"--yaw {t.rpy[2]:.6g} --frame-id {result.mocap_frame or 'mocap'} "
                  f"--child-frame-id {result.scene.frame_id}"]
    names = [_short(n, 17) for n in result.names]
    lines += ["", "correlation", " " * 22 + " ".join(f"{n:>17s}" for n in names)]
    for name, row in zip(result.names, result.correlation):
        lines.append(f"  {_short(name, 20):20s}" + " ".join(f"{v:17.3f}" for v in row))
    return "\n".join(lines) + "\n"


def plot(result: FitResult, path: str | Path, title: str = "") -> None:
    """Measured against predicted tips (x-z and y-z, before and after) and each sample's residual (mm)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    measured = result.measured * 1e3
    before, after = result.predicted_before * 1e3, result.predicted_after * 1e3
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.8))
    for ax, (i, label) in zip(axes[:2], ((0, "x"), (1, "y"))):
        ax.scatter(measured[:, i], measured[:, 2], marker="o", facecolors="none", edgecolors="k", label="measured")
        ax.scatter(before[:, i], before[:, 2], marker="x", color="tab:red", label="scene's constants")
        ax.scatter(after[:, i], after[:, 2], marker="+", color="tab:green", s=80, label="fitted")
        for m, b in zip(measured, before):
            ax.plot([m[i], b[i]], [m[2], b[2]], color="tab:red", lw=0.5, alpha=0.5)
        ax.set_xlabel(f"{label} (mm)")
        ax.set_ylabel("z (mm)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"tips, {label}-z plane")
    axes[0].legend(loc="best", fontsize=8)
    k = np.arange(len(measured))
    axes[2].bar(k - 0.2, result.distances_before * 1e3, width=0.4, color="tab:red", label="scene's constants")
    axes[2].bar(k + 0.2, result.distances_after * 1e3, width=0.4, color="tab:green", label="fitted")
    axes[2].set_yscale("log")
    axes[2].set_xlabel("sample")
    axes[2].set_ylabel("tip distance (mm)")
    axes[2].set_title(f"residuals: rms {result.rms_before * 1e3:.3g} -> {result.rms_after * 1e3:.3g} mm")
    axes[2].legend(loc="best", fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
