"""The model constants a calibration fits, by name (jam_model.model_constants)."""

from __future__ import annotations

import pytest

from calibration_data import arm
from jam_model import ModelError
from jam_model.model_constants import ConstantKind, constant_values, parse_constants, scene_keys, with_constants


def test_each_name_sets_what_it_says_and_nothing_else():
    scene = arm()
    constants = parse_constants(["ogden.unit", "seg1.fiber_radius", "seg0.length"], ["seg0", "seg1"])
    assert [c.kind for c in constants] == [ConstantKind.OGDEN_UNIT, ConstantKind.FIBER_RADIUS, ConstantKind.LENGTH]
    assert list(constant_values(scene, constants)) == [scene.ogden.unit, 0.0125, 0.12]
    changed = with_constants(scene, constants, [25e3, 0.014, 0.1])
    assert changed.ogden.unit == 25e3 and changed.ogden.alphas == scene.ogden.alphas
    assert [s.fiber_radius for s in changed.segments] == [0.0125, 0.014]
    assert [s.length for s in changed.segments] == [0.1, 0.12]
    assert changed.segments[0].fiber_angles == scene.segments[0].fiber_angles
    assert [scene_keys(c) for c in constants] == [["ogden.unit"], ["seg1.fiber_radius"], ["seg0.length"]]


def test_the_scene_wide_constants_set_every_segment():
    scene = arm()
    constants = parse_constants(["fiber_radius", "length_scale"], ["seg0", "seg1"])
    assert list(constant_values(scene, constants)) == [0.0125, 1.0]
    changed = with_constants(scene, constants, [0.0135, 1.1])
    assert [s.fiber_radius for s in changed.segments] == [0.0135, 0.0135]
    assert [s.length for s in changed.segments] == pytest.approx([0.132, 0.132])
    assert scene_keys(constants[1]) == ["seg0.length", "seg1.length"]


@pytest.mark.parametrize("value", [0.0, -1.0, float("nan"), float("inf")])
def test_a_value_the_model_cannot_take_is_refused(value):
    scene = arm()
    with pytest.raises(ModelError, match="finite number > 0"):
        with_constants(scene, parse_constants(["seg0.length"], ["seg0", "seg1"]), [value])
