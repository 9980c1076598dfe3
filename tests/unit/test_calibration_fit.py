"""The calibration fit (jam_controller.calibration.fit) on data the plant generates with known constants:
recovery, standard errors against the scatter of repeated fits, refusals of what the data cannot identify,
outliers, the model-form verdict and the registration of a mocap frame."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calibration_data import arm, plant, plant_samples
from jam_controller.calibration import FitError, ResidualVerdict, Unidentifiable, fit, kabsch
from jam_controller.calibration.excitation import Excitation, design

PER_SEGMENT = ["ogden.unit", "seg0.fiber_radius", "seg1.fiber_radius"]


@pytest.fixture(scope="module")
def scene():
    return arm()


@pytest.fixture(scope="module")
def excitation(scene):
    return design(scene, 16, seed=0)


def truth(scene, unit_factor=1.15, radius=13.5e-3):
    return {"ogden.unit": unit_factor * scene.ogden.unit, "seg0.fiber_radius": radius, "seg1.fiber_radius": radius,
            "fiber_radius": radius}


def test_the_plants_ogden_unit_and_radii_are_recovered_and_their_standard_errors_cover_them(scene, excitation):
    result = fit(scene, plant_samples(scene, plant(scene), excitation), PER_SEGMENT)
    expected = truth(scene)
    for c in result.constants:
        error = c.value - expected[c.constant.name]
        print(f"{c.constant.name}: {c.value:.6g} +- {c.std_error:.2g} (truth {expected[c.constant.name]:.6g})")
        assert abs(error) <= 3.0 * c.std_error
        assert abs(error) <= 1e-3 * expected[c.constant.name]
    assert result.rms_before > 10e-3 and result.rms_after < 0.1e-3
    assert result.verdict is ResidualVerdict.NOISE and result.outliers == ()
    assert result.scene.ogden.unit == result.constants[0].value
    assert [s.fiber_radius for s in result.scene.segments] == [c.value for c in result.constants[1:]]


def test_a_length_scale_is_recovered_with_one_radius_and_the_unit(scene, excitation):
    actuator = plant(scene, unit_factor=0.9, fiber_radius=12.0e-3, length_scale=1.05)
    result = fit(scene, plant_samples(scene, actuator, excitation), ["ogden.unit", "fiber_radius", "length_scale"])
    values = {c.constant.name: c for c in result.constants}
    for name, value in {"ogden.unit": 0.9 * scene.ogden.unit, "fiber_radius": 12.0e-3, "length_scale": 1.05}.items():
        assert abs(values[name].value - value) <= 3.0 * values[name].std_error, name
    assert [s.length for s in result.scene.segments] == pytest.approx([0.12 * values["length_scale"].value] * 2)


def test_the_standard_errors_are_the_scatter_of_fits_to_other_noise(scene, excitation):
    """The reported standard errors against an independent estimate: the spread of the constants fitted to
    the same poses with other noise draws."""
    actuator = plant(scene)
    fits = [fit(scene, plant_samples(scene, actuator, excitation, seed=seed), PER_SEGMENT) for seed in range(12)]
    values = np.array([[c.value for c in f.constants] for f in fits])
    reported = np.array([[c.std_error for c in f.constants] for f in fits]).mean(axis=0)
    scatter = values.std(axis=0, ddof=1)
    print("reported", reported, "scatter", scatter)
    assert np.all(scatter < 2.0 * reported) and np.all(scatter > 0.5 * reported)
    # and the correlation of the unit with the radii has the sign of the scatter's
    assert np.sign(np.corrcoef(values.T)[0, 1]) == np.sign(fits[0].correlation[0, 1])


def test_free_extension_alone_cannot_identify_a_fiber_radius(scene):
    free = [e for e in design(scene, 12) if e.kind == "free"]
    samples = plant_samples(scene, plant(scene), free)
    with pytest.raises(Unidentifiable, match="bending") as refused:
        fit(scene, samples, ["ogden.unit", "fiber_radius"])
    assert refused.value.names == ("fiber_radius",)
    assert "4 free, 0 bent" in str(refused.value)
    fit(scene, samples, ["ogden.unit"])       # the unit alone it does identify


def test_locked_segments_alone_cannot_identify_the_ogden_unit(scene):
    locked = frozenset({"seg0/f0", "seg0/f2", "seg1/f1", "seg1/f3"})       # opposite pairs: no extension, no bend
    excitation = [Excitation(locked, {"seg0": p, "seg1": q}, "lock") for p, q in ((5e3, 9e3), (9e3, 5e3), (12e3, 12e3))]
    with pytest.raises(Unidentifiable, match="free extension") as refused:
        fit(scene, plant_samples(scene, plant(scene), excitation), ["ogden.unit", "seg0.length"])
    assert refused.value.names == ("ogden.unit",)


def test_one_pressure_of_free_extension_cannot_tell_the_unit_from_the_length(scene):
    e = Excitation(frozenset(), {"seg0": 8e3, "seg1": 8e3}, "free")
    samples = plant_samples(scene, plant(scene), [e, e, e])
    with pytest.raises(Unidentifiable, match="apart") as refused:
        fit(scene, samples, ["ogden.unit", "length_scale"])
    assert set(refused.value.names) == {"ogden.unit", "length_scale"}


@pytest.mark.parametrize("names, reason", [
    (["ogden.unit", "seg2.length"], "unknown constant 'seg2.length'"),
    (["wall_stiffness"], "unknown constant 'wall_stiffness'"),
    (["fiber_radius", "seg0.fiber_radius"], "both set the fiber radius of segment 'seg0'"),
    (["length_scale", "seg1.length"], "both set the length of segment 'seg1'"),
    (["ogden.unit", "ogden.unit"], "named twice"),
    ([], "name at least one"),
])
def test_a_parameter_set_the_scene_does_not_have_is_refused_by_name(scene, excitation, names, reason):
    with pytest.raises(FitError, match=reason):
        fit(scene, plant_samples(scene, plant(scene), excitation[:6]), names)


def test_bad_samples_are_refused_with_the_reason(scene, excitation):
    samples = plant_samples(scene, plant(scene), excitation)
    with pytest.raises(FitError, match="not finite"):
        fit(scene, [replace(samples[0], tip=(math.nan, 0.0, 0.1)), *samples[1:]], PER_SEGMENT)
    bad_pressure = dict(samples[0].chamber_pressure, seg0=math.nan)
    with pytest.raises(FitError, match="chamber 'seg0' pressure is nan"):
        fit(scene, [replace(samples[0], chamber_pressure=bad_pressure), *samples[1:]], PER_SEGMENT)
    with pytest.raises(FitError, match="chain 'hand'"):
        fit(scene, [replace(samples[0], chain="hand"), *samples[1:]], PER_SEGMENT)
    with pytest.raises(FitError, match="collect more"):
        fit(scene, samples[:1], PER_SEGMENT)
    with pytest.raises(FitError, match="no samples"):
        fit(scene, [], PER_SEGMENT)


def test_a_knocked_marker_weighs_little_and_is_left_out_of_the_errors(scene, excitation):
    samples = plant_samples(scene, plant(scene), excitation)
    x, y, z = samples[5].tip
    samples[5] = replace(samples[5], tip=(x + 0.02, y, z))         # 20 mm off
    result = fit(scene, samples, PER_SEGMENT)
    assert result.outliers == (5,)
    expected = truth(scene)
    for c in result.constants:
        assert abs(c.value - expected[c.constant.name]) <= 2e-3 * expected[c.constant.name], c.constant.name


def test_an_equilibrium_actuator_gets_the_best_kinematic_constants_and_a_model_form_verdict(scene, excitation):
    """The plant with finite fiber stiffness (segment_model equilibrium) and the scene's constants; the scene
    kinematic. No kinematic constants reproduce it: the fit lowers the residual and says it is model-form."""
    actuator = plant(scene, unit_factor=1.0, fiber_radius=None, segment_model="equilibrium")
    result = fit(scene, plant_samples(scene, actuator, excitation), ["ogden.unit", "fiber_radius", "length_scale"])
    print(f"equilibrium plant, kinematic scene: rms {result.rms_before * 1e3:.2f} -> {result.rms_after * 1e3:.2f} mm, "
          f"max {result.max_after * 1e3:.2f} mm, {result.residual_ratio:.0f} x the noise; "
          + ", ".join(f"{c.constant.name} {c.value:.4g} +- {c.std_error:.2g}" for c in result.constants))
    assert result.verdict is ResidualVerdict.MODEL_FORM
    assert result.rms_after < 0.5 * result.rms_before
    assert result.residual_ratio > 10
    # the same data from a kinematic plant: noise
    kinematic = fit(scene, plant_samples(scene, plant(scene), excitation), ["ogden.unit", "fiber_radius"])
    assert kinematic.verdict is ResidualVerdict.NOISE and kinematic.residual_ratio < 3


def test_without_standard_errors_the_verdict_is_unknown(scene, excitation):
    samples = [replace(s, tip_std=math.nan) for s in plant_samples(scene, plant(scene), excitation)]
    assert fit(scene, samples, PER_SEGMENT).verdict is ResidualVerdict.UNKNOWN


MOCAP = (Rotation.from_euler("z", 30.0, degrees=True), np.array([0.3, -0.2, 0.05]))


def test_register_recovers_a_shifted_and_rotated_mocap_frame_with_the_constants(scene, excitation):
    samples = plant_samples(scene, plant(scene), excitation, transform=MOCAP, frame_id="mocap")
    result = fit(scene, samples, PER_SEGMENT, register=True)
    t = result.registration
    offset = float(np.linalg.norm(t.translation - MOCAP[1]))
    angle = math.degrees(t.angle_to(type(t)(MOCAP[0], MOCAP[1])))
    print(f"registration: xyz {t.xyz} m, rpy {np.degrees(t.rpy)} deg; off by {offset * 1e3:.4f} mm, {angle:.5f} deg")
    assert offset < 0.5e-3 and angle < 0.2
    assert math.degrees(t.rpy[2]) == pytest.approx(30.0, abs=0.2)
    expected = truth(scene)
    for c in result.constants:
        assert abs(c.value - expected[c.constant.name]) <= 3.0 * c.std_error, c.constant.name
    assert result.names[-6:] == ("mocap.rx", "mocap.ry", "mocap.rz", "mocap.x", "mocap.y", "mocap.z")
    assert result.mocap_frame == "mocap" and result.rms_after < 0.1e-3
    assert result.registration_start_rms > 1e-3      # the scene's constants alone leave mm after Kabsch


def test_tips_in_another_frame_need_register(scene, excitation):
    samples = plant_samples(scene, plant(scene), excitation, transform=MOCAP, frame_id="mocap")
    with pytest.raises(FitError, match="--register"):
        fit(scene, samples, PER_SEGMENT)


def test_kabsch_recovers_a_known_transform_and_refuses_points_on_a_line():
    rng = np.random.default_rng(3)
    points = rng.normal(size=(10, 3))
    rotation = Rotation.from_rotvec([0.3, -0.5, 1.1])
    moved = rotation.apply(points) + [1.0, 2.0, -3.0]
    transform, rms = kabsch(points, moved)
    assert rms < 1e-12 and transform.angle_to(type(transform)(rotation, np.zeros(3))) < 1e-9
    assert np.allclose(transform.translation, [1.0, 2.0, -3.0])
    line = np.outer(np.arange(5.0), [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="one line"):
        kabsch(line, line)
