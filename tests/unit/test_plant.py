"""The plant (jam_model.plant): the model exactly with no override, a different actuator with one."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from jam_model import ModelError
from jam_model.chain_model import chain_model, chain_vacuums
from jam_model.equilibrium import solve_segment, taut_fiber_stiffness
from jam_model.measurement import chain_inputs, chamber_inputs, measured_inputs
from jam_model.plant import Plant, PlantConstants, plant_problem
from jam_model.scene import load_scene

SCENES = Path(__file__).resolve().parents[2] / "config" / "scenes"
ACTUATOR_SCENES = ("omni", "arm", "trunk", "gripper")


def random_pressures(scene, rng):
    """True board pressures (Pa gauge): each fiber at vacuum or vented, each chamber in [0, pressure_max]."""
    fibers = {name: (scene.vacuum_pressure if rng.random() < 0.4 else 0.0) + rng.normal(0.0, 50.0)
              for name in scene.fiber_names}
    chambers = {name: rng.uniform(0.0, scene.pressure_max) for name in scene.chamber_names}
    return fibers, chambers


def model_tips(scene, fibers, chambers):
    """The chains' tips as the model node computes them (its functions, its scene)."""
    f = measured_inputs(scene, list(fibers), list(fibers.values()), scene.jam_threshold)
    c = chamber_inputs(scene, list(chambers), list(chambers.values()))
    out = {}
    for chain in scene.chains:
        segments = scene.chain_segments(chain)
        patterns, pressures = chain_inputs(segments, f, c)
        out[chain.name] = chain_model(scene, segments, patterns, pressures, chain_vacuums(segments, f),
                                      base=chain.base, samples_per_segment=16, with_loads=True).pose.tips[-1]
    return out


@pytest.mark.parametrize("name", ACTUATOR_SCENES)
@pytest.mark.parametrize("segment_model", ["kinematic", "equilibrium"])
def test_with_no_override_the_plant_is_the_model(name, segment_model):
    scene = dataclasses.replace(load_scene(SCENES / f"{name}.yaml"), segment_model=segment_model)
    plant = Plant(scene)
    assert plant.constants.differences(scene) == []
    rng = np.random.default_rng(7)
    for _ in range(5 if segment_model == "equilibrium" else 20):
        fibers, chambers = random_pressures(scene, rng)
        expected = model_tips(scene, fibers, chambers)
        got = plant.tips(fibers, chambers)
        assert set(got) == {c.name for c in scene.chains}
        for chain, tip in expected.items():
            assert np.abs(got[chain][:3, 3] - tip[:3, 3]).max() <= 1e-9


def one_fiber_state(scene, pressure):
    fibers = {name: (scene.vacuum_pressure if name == "seg0/f0" else 0.0) for name in scene.fiber_names}
    return fibers, {name: pressure for name in scene.chamber_names}


def test_an_ogden_unit_k_times_larger_bends_as_the_model_at_a_k_times_lower_pressure():
    """Eq 28: P(lam) is linear in the Ogden moduli, so a plant with the unit x k at P has the
    model's stretch at P / k (and the rest of the kinematics does not see the unit)."""
    scene = load_scene(SCENES / "arm.yaml")
    k = 1.15
    plant = Plant(scene, PlantConstants("kinematic", scene.ogden.unit * k))
    fibers = {name: (scene.vacuum_pressure if name in ("seg0/f0", "seg1/f1") else 0.0) for name in scene.fiber_names}
    for p in (3e3, 8e3, 12e3):
        chambers = {"seg0": p, "seg1": 0.7 * p}
        plant_tip = plant.tips(fibers, chambers)["arm"][:3, 3]
        model_at_lower = model_tips(scene, fibers, {n: v / k for n, v in chambers.items()})["arm"][:3, 3]
        model_at_same = model_tips(scene, fibers, chambers)["arm"][:3, 3]
        assert np.abs(plant_tip - model_at_lower).max() <= 1e-9
        # A stiffer wall bends less: the plant's tip is off the model's by centimetres at these pressures.
        assert np.linalg.norm(plant_tip - model_at_same) > 5e-3


def test_a_length_scale_stretches_a_free_segment_by_that_factor():
    scene = load_scene(SCENES / "omni.yaml")
    fibers = {name: 0.0 for name in scene.fiber_names}      # nothing jammed: the segment extends, lam L
    chambers = {"seg0": 10e3}
    model_z = model_tips(scene, fibers, chambers)["omni"][2, 3]
    plant = Plant(scene, dataclasses.replace(PlantConstants.of_scene(scene), length_scale=1.1))
    tip = plant.tips(fibers, chambers)["omni"]
    assert tip[2, 3] == pytest.approx(1.1 * model_z, rel=1e-12)
    assert abs(tip[0, 3]) < 1e-12 and abs(tip[1, 3]) < 1e-12


def test_a_fiber_radius_changes_the_bend_as_eq_29_says():
    """One fiber jammed (half-angle 0): kappa = (lam - 1) / (r (1 + lam)), s = lam L / (1 + kappa r),
    tip (rho (1 - cos th), 0, rho sin th); lam read from the straight (unjammed) segment at the same pressure."""
    scene = load_scene(SCENES / "omni.yaml")
    p, r = 10e3, 13.5e-3
    free = {name: 0.0 for name in scene.fiber_names}
    lam = model_tips(scene, free, {"seg0": p})["omni"][2, 3] / scene.segments[0].length
    plant = Plant(scene, dataclasses.replace(PlantConstants.of_scene(scene), fiber_radius=r))
    fibers, chambers = one_fiber_state(scene, p)
    tip = plant.tips(fibers, chambers)["omni"][:3, 3]
    kappa = (lam - 1.0) / (r * (1.0 + lam))
    s = lam * scene.segments[0].length / (1.0 + kappa * r)
    theta = kappa * s
    expected = np.array([(1.0 - math.cos(theta)) / kappa, 0.0, math.sin(theta) / kappa])
    assert np.abs(tip - expected).max() <= 1e-9
    model_tip = model_tips(scene, fibers, chambers)["omni"][:3, 3]
    assert np.linalg.norm(tip - model_tip) > 1e-3      # 1 mm more radius: a visibly smaller bend


def test_free_fibers_with_stiffness_restrain_the_wall():
    """Equilibrium plant with eq 9's ~35 N/m free fibers: the same solve with that stiffness vector
    built here, and less bend than with free fibers of 0 N/m."""
    scene = dataclasses.replace(load_scene(SCENES / "omni.yaml"), segment_model="equilibrium")
    fibers, chambers = one_fiber_state(scene, 10e3)
    soft = Plant(scene).tips(fibers, chambers)["omni"]
    constants = dataclasses.replace(PlantConstants.of_scene(scene), unjammed_stiffness=35.0)
    stiff = Plant(scene, constants).tips(fibers, chambers)["omni"]
    seg = scene.segments[0]
    mask = np.array([j == 0 for j in range(seg.n_fibers)])
    k = taut_fiber_stiffness(scene.fiber, mask, -scene.vacuum_pressure)
    k[~mask] = 35.0
    state = solve_segment(seg, scene.ogden, k, 10e3)
    assert state.taut[~mask].any()        # the free fibers on the outside of the bend carry tension
    theta = state.bend_angle
    rho = 1.0 / state.curvature
    phi = state.direction
    expected = np.array([rho * (1.0 - math.cos(theta)) * math.cos(phi), rho * (1.0 - math.cos(theta)) * math.sin(phi),
                         rho * math.sin(theta)])
    assert np.abs(stiff[:3, 3] - expected).max() <= 1e-9
    bend = lambda tip: math.acos(np.clip(tip[2, 2], -1.0, 1.0))   # noqa: E731 - tip z axis against the base's
    assert bend(stiff) < bend(soft)


@pytest.mark.parametrize("change, words", [
    (dict(segment_model="rigid"), "segment_model must be one of"),
    (dict(ogden_unit=math.nan), "ogden_unit must be a finite number"),
    (dict(ogden_unit=-1.0), "ogden_unit must be > 0"),
    (dict(fiber_radius=0.0), "fiber_radius must be > 0"),
    (dict(fiber_radius=math.inf), "fiber_radius must be a finite number"),
    (dict(length_scale=0.0), "length_scale must be > 0"),
    (dict(unjammed_stiffness=-1.0), "unjammed_stiffness must be >= 0"),
    (dict(unjammed_stiffness=35.0), "needs segment_model equilibrium"),
    (dict(ogden_unit=5e3), "the plant would burst"),
])
def test_bad_constants_are_refused_with_the_reason(change, words):
    scene = load_scene(SCENES / "arm.yaml")
    constants = dataclasses.replace(PlantConstants.of_scene(scene), **change)
    assert words in plant_problem(scene, constants)
    with pytest.raises(ModelError, match=words):
        Plant(scene, constants)


def test_a_state_without_every_channel_is_refused():
    scene = load_scene(SCENES / "arm.yaml")
    fibers, chambers = one_fiber_state(scene, 5e3)
    del fibers["seg1/f2"]
    with pytest.raises(ModelError, match="seg1/f2"):
        Plant(scene).tips(fibers, chambers)


def test_differences_name_what_is_overridden():
    scene = load_scene(SCENES / "arm.yaml")
    constants = PlantConstants("kinematic", scene.ogden.unit * 1.15, fiber_radius=13.5e-3)
    text = " | ".join(constants.differences(scene))
    assert "+15 %" in text and "13.5 mm" in text and "12.5" in text
