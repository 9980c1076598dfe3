"""Reading a measured valve state into model inputs: what is refused and what is clamped."""

from __future__ import annotations

import math

import pytest

from jam_model.channels import fiber_channel
from jam_model.measurement import StateError, chamber_inputs, measured_inputs
from jam_model.scene import default_scene

SCENE = default_scene()
FIBERS = [fiber_channel("seg0", j) for j in range(8)]


def test_jammed_above_the_threshold_only():
    pressures = [-10e3, -5e3, -5001.0, 0.0, 20.0, -4999.0, -80e3, -1.0]
    out = measured_inputs(SCENE, FIBERS, pressures, threshold=5e3)
    assert [out[n][0] for n in FIBERS] == [True, False, True, False, False, False, True, False]
    assert out["seg0/f4"][1] == 0.0 and out["seg0/f0"][1] == 10e3


def test_chamber_noise_below_zero_reads_as_zero():
    assert chamber_inputs(SCENE, ["seg0"], [-15.0]) == {"seg0": 0.0}
    assert chamber_inputs(SCENE, ["seg0"], [9e3]) == {"seg0": 9e3}


@pytest.mark.parametrize("names, pressures, words", [
    (FIBERS[:7], [0.0] * 7, "missing"),
    (FIBERS, [0.0] * 7, "8 entries"),
    (FIBERS + ["seg9/f0"], [0.0] * 9, "unknown fiber"),
    (FIBERS[:7] + ["seg0/f0"], [0.0] * 8, "twice"),
    (FIBERS, [0.0] * 7 + [math.nan], "nan"),
])
def test_bad_fiber_states_are_refused(names, pressures, words):
    with pytest.raises(StateError, match=words):
        measured_inputs(SCENE, names, pressures, 5e3)


def test_bad_chamber_states_are_refused():
    with pytest.raises(StateError, match="inf"):
        chamber_inputs(SCENE, ["seg0"], [math.inf])
    with pytest.raises(StateError, match="unknown chamber"):
        chamber_inputs(SCENE, ["seg0", "seg1"], [0.0, 0.0])


def test_chain_inputs_keep_the_fiber_order_of_each_segment_and_the_segment_order():
    """Two segments of 3 and 5 fibers, each with a pattern that reads differently backwards."""
    from types import SimpleNamespace

    import numpy as np

    from jam_model.measurement import chain_inputs

    segments = [SimpleNamespace(name="b", fiber_angles=(0.0, 1.0, 2.0)),
                SimpleNamespace(name="a", fiber_angles=(0.0, 1.0, 2.0, 3.0, 4.0))]
    jam_b, jam_a = [True, False, False], [False, False, True, True, False]
    fibers = {fiber_channel("b", j): (v, 9e3 if v else 0.0) for j, v in enumerate(jam_b)}
    fibers.update({fiber_channel("a", j): (v, 9e3 if v else 0.0) for j, v in enumerate(jam_a)})
    patterns, pressures = chain_inputs(segments, fibers, {"a": 3e3, "b": 7e3})
    assert [p.tolist() for p in patterns] == [jam_b, jam_a]
    assert all(p.dtype == bool for p in patterns)
    assert isinstance(pressures, np.ndarray) and pressures.tolist() == [7e3, 3e3]


def test_chain_inputs_of_the_default_scene_from_a_measured_state():
    from jam_model.measurement import chain_inputs

    pressures = [-10e3, 0.0, 0.0, -9e3, 0.0, 0.0, 0.0, 0.0]
    fibers = measured_inputs(SCENE, FIBERS, pressures, threshold=5e3)
    chambers = chamber_inputs(SCENE, ["seg0"], [8e3])
    (pattern,), p = chain_inputs(SCENE.segments, fibers, chambers)
    assert pattern.tolist() == [True, False, False, True, False, False, False, False]
    assert p.tolist() == [8e3]
