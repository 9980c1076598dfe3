"""The scene loader: every scene file loads; every mistake is one clear ModelError."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from jam_model import ModelError
from jam_model.actuator import limit_point
from jam_model.channels import fiber_channel
from jam_model.scene import default_scene, load_scene, read_parameter_file, scene_from_parameters

SCENES = Path(__file__).resolve().parents[2] / "config" / "scenes"


def omni_params(**changes):
    flat, _ = read_parameter_file(SCENES / "omni.yaml")
    flat.update(changes)
    return flat


@pytest.mark.parametrize("path", sorted(SCENES.glob("*.yaml")), ids=lambda p: p.stem)
def test_every_scene_file_loads_and_round_trips(path):
    scene = load_scene(path)
    assert scene.name == path.stem
    assert scene_from_parameters(scene.to_parameters()) == scene
    for seg in scene.segments:
        assert seg.name in scene.chamber_names
        for j in range(len(seg.fiber_angles)):
            assert fiber_channel(seg.name, j) in scene.fiber_names


def test_omni_matches_the_documented_defaults():
    scene = load_scene(SCENES / "omni.yaml")
    (seg,) = scene.segments
    assert seg.fiber_angles == pytest.approx([j * math.pi / 4 for j in range(8)], abs=1e-15)
    assert (seg.length, seg.inner_radius, seg.wall_thickness, seg.fiber_radius) == (0.12, 0.0113, 0.0012, 0.0125)
    assert scene.pressure_max == 15e3
    assert scene.fiber_names == tuple(fiber_channel("seg0", j) for j in range(8))
    assert default_scene().segments == scene.segments


def test_arm_has_two_segments_of_four_fibers_in_one_chain():
    scene = load_scene(SCENES / "arm.yaml")
    assert [s.name for s in scene.segments] == ["seg0", "seg1"]
    assert all(s.fiber_angles == pytest.approx([0, math.pi / 2, math.pi, 3 * math.pi / 2]) for s in scene.segments)
    assert scene.chains[0].segments == ("seg0", "seg1")


@pytest.mark.parametrize("changes, words", [
    ({"seg0.colour": "red"}, ["unknown key", "seg0.colour"]),
    ({"seg0.fiber_count": 4}, ["8 angles", "fiber_count = 4"]),
    ({"components": ["actuator", "laser"]}, ["unknown component", "laser"]),
    ({"components": []}, ["components", "empty"]),
    ({"pressure_max": -5.0}, ["pressure_max", "> 0"]),
    ({"pressure_max": 40e3}, ["pressure_max", "limit-point", "lower it by"]),
    ({"vacuum_pressure": -90e3}, ["vacuum_pressure", "(-E, 0)"]),
    ({"nominal_pressure": 20e3}, ["nominal_pressure", "pressure_max"]),
    ({"omni.segments": ["seg7"]}, ["unknown segment", "seg7"]),
    ({"seg0.length": float("nan")}, ["seg0.length", "finite"]),
    ({"membrane.radius": 0.1}, ["membrane", "not named"]),
])
def test_mistakes_are_refused_with_a_reason(changes, words):
    with pytest.raises(ModelError) as info:
        scene_from_parameters(omni_params(**changes))
    for word in words:
        assert word in str(info.value)


def test_missing_component_section_is_refused():
    flat = omni_params()
    del flat["segments"]
    with pytest.raises(ModelError, match="actuator.*segment"):
        scene_from_parameters(flat)


def test_pressure_limit_is_checked_against_the_limit_point_of_each_segment():
    _, p_max = limit_point(None, 0.0113, 0.0012)
    ok = scene_from_parameters(omni_params(pressure_max=0.899 * p_max))
    assert ok.pressure_max < p_max
    with pytest.raises(ModelError, match="limit-point"):
        scene_from_parameters(omni_params(pressure_max=0.901 * p_max))


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(ModelError, match="does not exist"):
        load_scene(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters: [1, 2\n")
    with pytest.raises(ModelError, match="not valid YAML"):
        load_scene(bad)
    wrong = tmp_path / "wrong.yaml"
    wrong.write_text("/**:\n  parameters: {}\n")
    with pytest.raises(ModelError, match="ros__parameters"):
        load_scene(wrong)


def test_node_sections_are_kept_apart(tmp_path):
    path = tmp_path / "scene.yaml"
    path.write_text((SCENES / "omni.yaml").read_text() +
                    "/jam/valve_driver:\n  ros__parameters:\n    publish_rate: 50.0\n")
    scene_part, node_part = read_parameter_file(path, ["/jam/valve_driver"])
    assert node_part == {"publish_rate": 50.0}
    assert "publish_rate" not in scene_part
    assert load_scene(path).name == "omni"


# ------------------------------------------------------------------ the limits, on their boundaries
# omni: pressure_max 15 kPa, nominal 10 kPa, vacuum -10 kPa, jam_threshold 5 kPa, E 82 kPa, margin 0.1.
@pytest.mark.parametrize("changes", [
    {"limit_margin": 0.0},
    {"pressure_max": 0.5, "nominal_pressure": 0.0},
    {"nominal_pressure": 0.0},
    {"nominal_pressure": 0.5},
    {"nominal_pressure": 15e3},
    {"vacuum_pressure": math.nextafter(-82e3, 0.0), "vacuum_fit_max": math.nextafter(82e3, 0.0)},
    {"vacuum_pressure": -40e3},                      # the top of eq 6's fitted range (Fig 2A), the default limit
    {"strain_limit": 0.2},
    {"strain_limit": math.nextafter(1.0, 0.0)},
    {"vacuum_fit_max": math.nextafter(10e3, 11e3)},
    # the weakest vacuum, with a pressure_max low enough that its fibers do not slip (the loader's slip check)
    {"vacuum_pressure": -1.0, "jam_threshold": 0.5, "pressure_max": 1.0, "nominal_pressure": 0.0},
    {"jam_threshold": 0.5},
    {"jam_threshold": math.nextafter(10e3, 0.0)},
    {"slip_margin": 0.0},
])
def test_values_on_and_just_inside_the_limits_are_accepted(changes):
    scene = scene_from_parameters(omni_params(**changes))
    for key, value in changes.items():
        assert getattr(scene, key) == value


@pytest.mark.parametrize("changes, words", [
    ({"limit_margin": 1.0}, ["limit_margin must be in [0, 1), got 1.0"]),
    ({"limit_margin": 1.5}, ["limit_margin must be in [0, 1), got 1.5"]),
    ({"limit_margin": -0.1}, ["limit_margin must be in [0, 1)"]),
    ({"pressure_max": 0.0, "nominal_pressure": 0.0}, ["pressure_max must be > 0 Pa", "got 0 Pa"]),
    ({"nominal_pressure": -0.5}, ["nominal_pressure must be in [0, pressure_max = 15000] Pa, got -0.5 Pa"]),
    ({"nominal_pressure": 15e3 + 0.5}, ["nominal_pressure must be in [0, pressure_max"]),
    ({"vacuum_pressure": -82e3}, ["vacuum_pressure must be in (-E, 0) = (-82000, 0) Pa gauge, got -82000 Pa"]),
    ({"vacuum_pressure": 0.0}, ["vacuum_pressure must be in (-E, 0)"]),
    ({"vacuum_pressure": 0.5}, ["vacuum_pressure must be in (-E, 0)"]),
    ({"jam_threshold": 0.0}, ["jam_threshold must be in (0, |vacuum_pressure| = 10000) Pa, got 0 Pa"]),
    ({"jam_threshold": 10e3}, ["jam_threshold must be in (0, |vacuum_pressure| = 10000) Pa, got 10000 Pa"]),
    ({"slip_margin": 1.0}, ["slip_margin must be in [0, 1), got 1.0"]),
    ({"slip_margin": 1.5}, ["slip_margin must be in [0, 1), got 1.5"]),
    ({"slip_margin": -0.1}, ["slip_margin must be in [0, 1), got -0.1"]),
    ({"strain_limit": 0.0}, ["strain_limit must be in (0, 1)", "got 0.0"]),
    ({"strain_limit": 1.0}, ["strain_limit must be in (0, 1)", "got 1.0"]),
    ({"vacuum_fit_max": 0.0}, ["vacuum_fit_max must be in (0, E) = (0, 82000) Pa", "got 0 Pa"]),
    ({"vacuum_fit_max": 82e3}, ["vacuum_fit_max must be in (0, E)"]),
    ({"vacuum_pressure": -41e3}, ["beyond the fitted range of eq 6", "vacuum_fit_max = 40000 Pa", "by 1000 Pa"]),
    ({"vacuum_fit_max": 9e3}, ["vacuum_pressure = -10000 Pa is beyond the fitted range", "by 1000 Pa"]),
])
def test_values_on_and_just_outside_the_limits_are_refused_with_the_limit(changes, words):
    with pytest.raises(ModelError) as info:
        scene_from_parameters(omni_params(**changes))
    for word in words:
        assert word in str(info.value)


def test_pressure_max_exactly_at_the_allowed_limit_is_accepted_and_above_it_says_by_how_much():
    _, p_limit = limit_point(None, 0.0113, 0.0012)
    allowed = (1.0 - 0.1) * p_limit
    assert scene_from_parameters(omni_params(pressure_max=allowed)).pressure_max == allowed
    with pytest.raises(ModelError) as info:
        scene_from_parameters(omni_params(pressure_max=40e3))
    assert f"lower it by {40e3 - allowed:.6g} Pa" in str(info.value)


@pytest.mark.parametrize("changes", [
    {"seg0.wall_thickness": 0.0024},                         # a thicker wall
    {"ogden.coefficients": [2 * 3.842, 2 * -0.3533]},        # a stiffer silicone
])
def test_the_limit_point_is_the_segments_own(changes):
    """The limit is computed from each segment's wall and the scene's silicone, not the defaults."""
    from jam_model.params import OgdenParams

    scene = scene_from_parameters(omni_params(**changes))
    (seg,) = scene.segments
    _, own = limit_point(scene.ogden, seg.inner_radius, seg.wall_thickness)
    _, default = limit_point(OgdenParams(), 0.0113, 0.0012)
    assert own > 1.2 * default
    pressure = 0.95 * 0.9 * own                               # allowed for this segment, not for the default one
    # (with a vacuum strong enough that no fiber slips at that pressure: the loader checks that too)
    assert scene_from_parameters(omni_params(pressure_max=pressure, vacuum_pressure=-60e3, vacuum_fit_max=60e3,
                                             **changes)).pressure_max == pressure
    with pytest.raises(ModelError, match="limit-point"):
        scene_from_parameters(omni_params(pressure_max=pressure))


@pytest.mark.parametrize("edits, words", [
    ({"jam_threshold: 5000.0": "jam_threshold: 5000.0\n    slip_margin: 1.0"},
     "slip_margin must be in [0, 1), got 1.0"),
    ({"vacuum_pressure: -10000.0": "vacuum_pressure: -2000.0", "jam_threshold: 5000.0": "jam_threshold: 1000.0"},
     "vacuum_pressure = -2000 Pa is too weak for pressure_max = 15000 Pa"),      # the slip check's refusal
])
def test_a_limit_error_starts_with_the_scene_file_it_comes_from(tmp_path, edits, words):
    text = (SCENES / "omni.yaml").read_text()
    for old, new in edits.items():
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "edited.yaml"
    path.write_text(text)
    with pytest.raises(ModelError) as info:
        load_scene(path)
    assert str(info.value).startswith(f"edited.yaml: {words}")


def test_the_unjammed_fiber_model_is_a_scene_key_defaulting_to_free():
    assert scene_from_parameters(omni_params()).fiber.unjammed == "free"
    assert scene_from_parameters(omni_params(**{"fiber_model.unjammed": "eq9"})).fiber.unjammed == "eq9"
    with pytest.raises(ModelError, match=r"scene: fiber_model.unjammed must be one of \[.free., .eq9.\], got .stiff."):
        scene_from_parameters(omni_params(**{"fiber_model.unjammed": "stiff"}))


def test_the_wall_law_is_a_scene_key_defaulting_to_eq_28s_uniaxial_wall():
    assert scene_from_parameters(omni_params()).ogden.wall_law == "uniaxial"
    assert scene_from_parameters(omni_params(**{"ogden.wall_law": "constrained"})).ogden.wall_law == "constrained"
    with pytest.raises(ModelError, match="scene: ogden.wall_law must be one of"):
        scene_from_parameters(omni_params(**{"ogden.wall_law": "biaxial"}))
