"""Scene keys of the equilibrium model: segment_model, slip_margin, and the loader's refusal
of a vacuum too weak for pressure_max (Note S2, eq 17)."""

from __future__ import annotations

import glob
import os

import pytest

from jam_model import ModelError
from jam_model.scene import SEGMENT_MODELS, default_scene, load_scene, scene_from_parameters
from jam_model.slip import slip_tension

SCENES = sorted(glob.glob(os.path.join(os.path.dirname(__file__), "..", "..", "config", "scenes", "*.yaml")))


@pytest.mark.parametrize("path", SCENES, ids=os.path.basename)
def test_shipped_scenes_load_with_the_kinematic_model_and_a_safe_vacuum(path):
    scene = load_scene(path)
    assert scene.segment_model == "kinematic"
    assert 0.0 <= scene.slip_margin < 1.0


def test_segment_model_round_trips_and_unknown_models_are_refused():
    p = default_scene().to_parameters()
    assert p["segment_model"] == "kinematic"
    for model in SEGMENT_MODELS:
        p["segment_model"] = model
        scene = scene_from_parameters(p)
        assert scene.segment_model == model
        assert scene_from_parameters(scene.to_parameters()) == scene
    p["segment_model"] = "cosserat"
    with pytest.raises(ModelError, match="segment_model must be one of"):
        scene_from_parameters(p)


def test_a_vacuum_too_weak_for_pressure_max_is_refused_with_how_far_it_is():
    p = default_scene().to_parameters()
    p["vacuum_pressure"] = -2e3                      # slip tension 1.16 N (eq 17)
    p["jam_threshold"] = 1e3
    with pytest.raises(ModelError) as info:
        scene_from_parameters(p)
    msg = str(info.value)
    assert "too weak for pressure_max" in msg and "% of its slip tension" in msg and "Pa of vacuum" in msg
    # an opposite pair carries about half the cap load P pi R^2 at pressure_max: 15 kPa x
    # pi (11.3 mm)^2 / 2 = 3.0 N inextensible, about 2.1 N with 70% N8 fibers; above 1.16 N
    assert float(slip_tension(None, 2e3)) < 2.0


def test_lower_pressure_max_or_zero_margin_accepts_the_weak_vacuum():
    p = default_scene().to_parameters()
    p.update(vacuum_pressure=-2e3, jam_threshold=1e3, pressure_max=6e3, nominal_pressure=5e3)
    assert scene_from_parameters(p).pressure_max == 6e3


def test_slip_margin_outside_0_1_is_refused():
    p = default_scene().to_parameters()
    p["slip_margin"] = 1.0
    with pytest.raises(ModelError, match="slip_margin must be in"):
        scene_from_parameters(p)
