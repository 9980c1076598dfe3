"""The tip's uncertainty from a calibrated scene's covariance (jam_controller.calibration.uncertainty): against a
closed form on a free extension, and against the scatter of tips of constants drawn from the covariance."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from calibration_data import SCENES, arm, plant, plant_samples
from jam_controller.calibration import fit
from jam_controller.calibration.excitation import design
from jam_controller.calibration.scene_file import calibrated_scene
from jam_controller.calibration.uncertainty import tip_uncertainty
from jam_model.model_constants import constant_values, parse_constants, with_constants
from jam_model.scene import CalibrationSpec, load_scene


def test_a_free_extension_moves_along_z_by_the_closed_form_of_eq_28():
    """z = lam L with P = unit x f(lam) at the fixed pressure: dlam/dunit = -(P / unit) / (dP/dlam), dz/dL = lam;
    var z = J C J^T with J = (L dlam/dunit, lam)."""
    from jam_model.actuator import pressure_derivative, stretch_from_pressure

    scene = load_scene(SCENES / "omni.yaml")
    seg = scene.segments[0]
    cov = np.array([[400.0 ** 2, 0.3 * 400.0 * 1e-3], [0.3 * 400.0 * 1e-3, 1e-3 ** 2]])    # Pa^2, Pa m, m^2
    scene = replace(scene, calibration=CalibrationSpec(("ogden.unit", "seg0.length"), tuple(cov.ravel())))
    P = 9e3
    u = tip_uncertainty(scene, "omni", [], {"seg0": P})
    lam = float(stretch_from_pressure(P, scene.ogden, seg.inner_radius, seg.wall_thickness))
    dlam = -(P / scene.ogden.unit) / float(pressure_derivative(lam, scene.ogden, seg.inner_radius, seg.wall_thickness))
    J = np.array([seg.length * dlam, lam])
    assert u.jacobian[2] == pytest.approx(J, rel=1e-6)
    assert np.abs(u.jacobian[:2]).max() < 1e-12
    assert u.covariance[2, 2] == pytest.approx(J @ cov @ J, rel=1e-6)
    assert u.std == pytest.approx(np.sqrt(J @ cov @ J), rel=1e-6)
    assert u.std_along([0.0, 0.0, -2.0]) == pytest.approx(u.std, rel=1e-9)
    assert u.std_along([1.0, 0.0, 0.0]) < 1e-9


def test_the_first_order_covariance_is_the_scatter_of_tips_of_constants_drawn_from_it():
    scene = arm()
    result = fit(scene, plant_samples(scene, plant(scene), design(scene, 12)), ["ogden.unit", "seg0.fiber_radius",
                                                                                 "seg1.fiber_radius"])
    calibrated = calibrated_scene(result, "now", "plant")
    jammed, pressures = ("seg0/f1", "seg1/f2"), {"seg0": 10e3, "seg1": 7e3}
    u = tip_uncertainty(calibrated, "arm", jammed, pressures)
    constants = parse_constants(calibrated.calibration.parameters, ["seg0", "seg1"])
    mean = constant_values(calibrated, constants)
    draws = np.random.default_rng(5).multivariate_normal(mean, calibrated.calibration.covariance_matrix, 400)
    from jam_controller.calibration import Sample, predict_tips

    fibers = {f: (scene.vacuum_pressure if f in jammed else 0.0) for f in scene.fiber_names}
    sample = Sample("arm", fibers, pressures, (0.0, 0.0, 0.0))
    tips = np.array([predict_tips(with_constants(calibrated, constants, d), [sample])[0] for d in draws])
    scatter = np.cov(tips.T)
    print(f"first order: std {u.std * 1e3:.4f} mm; scatter of 400 draws: "
          f"{np.sqrt(np.linalg.eigvalsh(scatter).max()) * 1e3:.4f} mm")
    assert np.trace(u.covariance) == pytest.approx(np.trace(scatter), rel=0.2)
    assert u.std == pytest.approx(np.sqrt(np.linalg.eigvalsh(scatter).max()), rel=0.15)


def test_a_scene_without_a_covariance_has_no_tip_uncertainty():
    scene = arm()
    assert tip_uncertainty(scene, "arm", [], {"seg0": 5e3}) is None
    bare = replace(scene, calibration=CalibrationSpec(("ogden.unit",)))
    assert tip_uncertainty(bare, "arm", [], {"seg0": 5e3}) is None
