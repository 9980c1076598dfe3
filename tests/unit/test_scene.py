"""The scene loader: every scene file loads; every mistake is one clear ModelError."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from jam_model import ModelError
from jam_model.actuator import limit_point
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
            assert f"{seg.name}/f{j}" in scene.fiber_names


def test_omni_matches_the_documented_defaults():
    scene = load_scene(SCENES / "omni.yaml")
    (seg,) = scene.segments
    assert seg.fiber_angles == pytest.approx([j * math.pi / 4 for j in range(8)], abs=1e-15)
    assert (seg.length, seg.inner_radius, seg.wall_thickness, seg.fiber_radius) == (0.12, 0.0113, 0.0012, 0.0125)
    assert scene.pressure_max == 15e3
    assert scene.fiber_names == tuple(f"seg0/f{j}" for j in range(8))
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
