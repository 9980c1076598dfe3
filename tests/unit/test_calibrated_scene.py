"""A calibrated scene: the calibration block the loader validates, and the file a fit writes, which loads like
any other scene (jam_model.scene, jam_controller.calibration.scene_file)."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from calibration_data import SCENES, arm, plant, plant_samples
from jam_controller.calibration import fit
from jam_controller.calibration.excitation import design
from jam_controller.calibration.scene_file import calibrated_scene_text, write_calibrated_scene
from jam_model import ModelError
from jam_model.scene import load_scene, scene_from_parameters

ARM_TEXT = (SCENES / "arm.yaml").read_text()


@pytest.fixture(scope="module")
def result():
    scene = arm()
    return fit(scene, plant_samples(scene, plant(scene), design(scene, 12)), ["ogden.unit", "fiber_radius"])


def test_the_calibrated_scene_loads_with_the_fitted_constants_and_their_covariance(result, tmp_path):
    path = tmp_path / "arm_calibrated.yaml"
    scene = write_calibrated_scene(path, ARM_TEXT, result, "bag run1 (12 holds)", date="2026-12-20T10:00:00Z")
    unit, radius = result.constants
    assert scene.ogden.unit == unit.value
    assert [s.fiber_radius for s in scene.segments] == [radius.value, radius.value]     # every segment's key
    assert [s.length for s in scene.segments] == [0.12, 0.12]                           # not fitted: as it was
    assert scene.calibration.parameters == ("ogden.unit", "fiber_radius")
    assert np.array_equal(scene.calibration.covariance_matrix, result.covariance)
    assert scene.calibration.rms_residual == result.rms_after and scene.calibration.samples == 12
    assert scene.calibration.date == "2026-12-20T10:00:00Z" and scene.calibration.mocap_xyz is None
    rest = {k: v for k, v in scene.__dict__.items() if k not in ("ogden", "segments", "calibration")}
    assert rest == {k: v for k, v in arm().__dict__.items() if k not in ("ogden", "segments", "calibration")}
    text = path.read_text()
    head = text.split("/**")[0]
    assert head.startswith("# Calibrated by `calibrate fit` on 2026-12-20T10:00:00Z from bag run1 (12 holds).")
    assert "ogden.unit = " in head and "+-" in head and "Tip residual: rms " in head


def test_other_sections_of_the_scene_file_are_kept(result):
    source = ARM_TEXT + "valve_driver:\n  ros__parameters:\n    publish_rate: 50.0\n"
    tree = yaml.safe_load(calibrated_scene_text(source, result, "csv"))
    assert tree["valve_driver"] == {"ros__parameters": {"publish_rate": 50.0}}
    assert tree["/**"]["ros__parameters"]["calibration"]["parameters"] == ["ogden.unit", "fiber_radius"]


def test_a_registration_is_written_as_the_mocap_frame_and_the_base_pose_in_it(tmp_path):
    from scipy.spatial.transform import Rotation

    scene = arm()
    mocap = (Rotation.from_euler("z", 30.0, degrees=True), np.array([0.3, -0.2, 0.05]))
    samples = plant_samples(scene, plant(scene), design(scene, 12), transform=mocap, frame_id="world")
    registered = fit(scene, samples, ["ogden.unit", "fiber_radius"], register=True)
    written = write_calibrated_scene(tmp_path / "s.yaml", ARM_TEXT, registered, "csv")
    assert written.calibration.mocap_frame == "world"
    assert np.allclose(written.calibration.mocap_xyz, [0.3, -0.2, 0.05], atol=1e-4)
    assert np.degrees(written.calibration.mocap_rpy[2]) == pytest.approx(30.0, abs=0.05)


def test_a_node_declares_the_calibrated_scene_and_reads_back_the_same(result, tmp_path):
    import rclpy

    from jam_model.node_tools import declare_scene

    path = tmp_path / "arm_calibrated.yaml"
    written = write_calibrated_scene(path, ARM_TEXT, result, "csv")
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("scene_reader", context=context)
    try:
        declared = declare_scene(node, ["--ros-args", "--params-file", str(path)])
        assert declared == written
        assert node.get_parameter("calibration.parameters").value == ["ogden.unit", "fiber_radius"]
    finally:
        node.destroy_node()
        context.try_shutdown()


BASE = {"components": ["actuator"], "segments": ["seg0"], "seg0.fiber_count": 4}


@pytest.mark.parametrize("extra, reason", [
    ({"calibration.covariance": [1.0]}, "missing key 'calibration.parameters'"),
    ({"calibration.parameters": ["ogden.unit", "seg1.length"]}, "parameters: unknown constant 'seg1.length'"),
    ({"calibration.parameters": ["fiber_radius", "seg0.fiber_radius"]}, "both set the fiber radius"),
    ({"calibration.parameters": ["ogden.unit"], "calibration.covariance": [1.0, 0.0]}, "must have 1 entries"),
    ({"calibration.parameters": ["ogden.unit", "seg0.length"], "calibration.covariance": [1.0, 0.5, 0.4, 1.0]},
     "must be symmetric"),
    ({"calibration.parameters": ["ogden.unit", "seg0.length"], "calibration.covariance": [1.0, 2.0, 2.0, 1.0]},
     "not positive semi-definite"),
    ({"calibration.parameters": ["ogden.unit"], "calibration.covariance": [-1.0]}, "negative variance"),
    ({"calibration.parameters": ["ogden.unit"], "calibration.covariance": [float("nan")]}, "finite number"),
    ({"calibration.parameters": ["ogden.unit"], "calibration.mocap_xyz": [0.0, 0.0, 0.0]}, "together"),
    ({"calibration.parameters": ["ogden.unit"], "calibration.mocap_frame": "world",
      "calibration.mocap_xyz": [0.0, 0.0], "calibration.mocap_rpy": [0.0, 0.0, 0.0]}, "must have 3 entries"),
    ({"calibration.parameters": ["ogden.unit"], "calibration.rms_residual": -1.0}, "rms_residual must be >= 0 m"),
    ({"calibration.parameters": ["ogden.unit"], "calibration.colour": "red"}, "unknown key 'calibration.colour'"),
    ({"seg0.fiber_radius": -0.01}, "scene.yaml: seg0.fiber_radius must be > 0 m"),
    ({"seg0.length": 0.0}, "scene.yaml: seg0.length must be > 0 m"),
    ({"ogden.unit": -5.0}, "scene.yaml: ogden.unit must be > 0 Pa"),
])
def test_a_bad_calibration_block_or_constant_is_refused_naming_the_key(extra, reason):
    with pytest.raises(ModelError, match=reason):
        scene_from_parameters({**BASE, **extra}, "scene.yaml")


def test_a_scene_without_a_calibration_block_has_none_and_writes_none():
    scene = load_scene(SCENES / "arm.yaml")
    assert scene.calibration is None
    assert not any(k.startswith("calibration.") for k in scene.to_parameters())
