"""Which jammed fiber sets give which membrane shape (Note S4), and the planner's patterns.

The expected class comes from an independent reading of Note S4: along each direction, the face
that is free to grow (no jammed set along it) while the other is held bends the membrane; the sign
of the Gaussian curvature is the product of the two directions' bends.
"""

from __future__ import annotations

import itertools

import pytest

from jam_model import ModelError
from jam_model.membrane_patterns import SHAPE_CLASSES, TARGET_NAMES, pattern_for, shape_class

CHANNELS = ("top/f0", "top/f1", "bottom/f0", "bottom/f1")     # f0 along x, f1 along y


def expected_class(jammed):
    bend_x = (not jammed["top/f0"]) - (not jammed["bottom/f0"])
    bend_y = (not jammed["top/f1"]) - (not jammed["bottom/f1"])
    if bend_x == 0 and bend_y == 0:
        return "flat"
    if bend_x == 0 or bend_y == 0:
        return "cylinder"
    return "cap" if bend_x * bend_y > 0 else "saddle"


ALL_PATTERNS = [dict(zip(CHANNELS, bits)) for bits in itertools.product((False, True), repeat=4)]


@pytest.mark.parametrize("jammed", ALL_PATTERNS, ids=lambda j: "".join("1" if j[c] else "0" for c in CHANNELS))
def test_every_pattern_gets_the_class_of_its_bends(jammed):
    assert shape_class(jammed) == expected_class(jammed)


def test_the_sixteen_patterns_cover_every_class():
    assert {shape_class(j) for j in ALL_PATTERNS} == set(SHAPE_CLASSES)


def test_shape_class_reads_truthy_values_as_jammed():
    assert shape_class({"top/f0": 1, "top/f1": 1, "bottom/f0": 0, "bottom/f1": 0}) == "cap"


@pytest.mark.parametrize("target", sorted(TARGET_NAMES))
def test_the_pattern_for_a_target_gives_its_class_and_jams_as_few_sets_as_it_can(target):
    pattern = pattern_for(target)
    assert set(pattern) == set(CHANNELS)
    case = TARGET_NAMES[target]
    assert shape_class(pattern) == case
    fewest = min(sum(j.values()) for j in ALL_PATTERNS if expected_class(j) == case)
    assert sum(pattern.values()) == fewest or case == "cylinder"


def test_the_cap_and_the_cylinder_jam_a_whole_face():
    """The cylinder that the planner uses holds the top face both ways and the bottom along x (it
    bends about one axis only, and more stiffly than a single set would); the cap holds one face whole."""
    assert pattern_for("cylinder") == {"top/f0": True, "top/f1": True, "bottom/f0": True, "bottom/f1": False}
    assert pattern_for("dome") == pattern_for("cap") == {"top/f0": True, "top/f1": True,
                                                          "bottom/f0": False, "bottom/f1": False}


def test_the_pattern_is_a_copy():
    pattern = pattern_for("saddle")
    pattern["top/f0"] = not pattern["top/f0"]
    assert shape_class(pattern_for("saddle")) == "saddle"


@pytest.mark.parametrize("target", ["torus", "Dome", "", "caps"])
def test_an_unknown_target_is_refused_with_the_known_names(target):
    with pytest.raises(ModelError, match="unknown shape") as info:
        pattern_for(target)
    assert "'saddle'" in str(info.value)
