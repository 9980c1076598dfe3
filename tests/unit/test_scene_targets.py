"""Targets that are not a chain pose: stiffness, grasp modes, membrane shapes (no ROS)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from jam_controller.plan_status import Status
from jam_controller.scene_targets import grasp_directions, plan_grasp, plan_shape, plan_stiffness
from jam_controller.solver import ChainSolver
from jam_model import forward_kinematics
from jam_model.channels import fiber_channel
from jam_model.fiber import fiber_stiffness
from jam_model.membrane import membrane_shape_for_pattern
from jam_model.membrane_patterns import shape_class
from jam_model.scene import load_scene

SCENES = Path(__file__).resolve().parents[2] / "config" / "scenes"
FIBER = load_scene(SCENES / "fiber.yaml")
GRIPPER = load_scene(SCENES / "gripper.yaml")
MEMBRANE = load_scene(SCENES / "membrane.yaml")


@settings(max_examples=60, deadline=None)
@given(st.floats(0.02, 0.98))
def test_reachable_stiffness_is_hit_by_the_vacuum_it_plans(fraction):
    low = fiber_stiffness(FIBER.fiber, vacuum_pa=FIBER.jam_threshold * 1.01).jammed
    high = fiber_stiffness(FIBER.fiber, vacuum_pa=-FIBER.vacuum_pressure).jammed
    target = low + fraction * (high - low)
    plan = plan_stiffness(FIBER, target)
    assert plan.status == Status.OK, plan.message
    assert plan.fibers == {"fiber0": True}
    assert -FIBER.fiber.E < plan.vacuum_pressure < 0
    achieved = fiber_stiffness(FIBER.fiber, vacuum_pa=-plan.vacuum_pressure).jammed
    assert achieved == pytest.approx(target, rel=1e-6)


def test_stiffness_beyond_reach_is_approximate_with_the_error():
    high = fiber_stiffness(FIBER.fiber, vacuum_pa=-FIBER.vacuum_pressure).jammed
    plan = plan_stiffness(FIBER, 2 * high)
    assert plan.status == Status.APPROXIMATE
    assert plan.vacuum_pressure == FIBER.vacuum_pressure
    assert plan.value_error == pytest.approx(high)
    assert "reachable range" in plan.message


@pytest.mark.parametrize("bad", [0.0, -5.0, float("nan"), float("inf")])
def test_bad_stiffness_is_invalid(bad):
    plan = plan_stiffness(FIBER, bad)
    assert plan.status == Status.INVALID and plan.fibers == {} and "N/m" in plan.message


def test_grasp_directions_point_inward_outward_and_around():
    for mode, sign in (("pinch", -1.0), ("hook", 1.0)):
        for chain, d in zip(GRIPPER.chains, grasp_directions(GRIPPER, mode)):
            radial = chain.base[:3, 3] / np.linalg.norm(chain.base[:3, 3])
            assert np.dot(d, radial) == pytest.approx(sign)
    twist = grasp_directions(GRIPPER, "twist")
    for chain, d in zip(GRIPPER.chains, twist):
        assert np.cross(chain.base[:3, 3], d)[2] > 0     # all counterclockwise
    with pytest.raises(ValueError, match="unknown grasp mode"):
        grasp_directions(GRIPPER, "wave")


def test_grasp_plans_move_every_fingertip_the_mode_s_way():
    solvers = [ChainSolver(GRIPPER.chain_segments(c), GRIPPER.ogden, GRIPPER.pressure_max, base=c.base,
                           nominal_pressure=GRIPPER.nominal_pressure) for c in GRIPPER.chains]
    for mode in ("pinch", "hook", "twist"):
        plan = plan_grasp(GRIPPER, solvers, mode)
        assert plan.status == Status.OK, plan.message
        for chain, tip, d in zip(GRIPPER.chains, plan.chain_tips, grasp_directions(GRIPPER, mode)):
            seg = GRIPPER.chain_segments(chain)
            pattern = [np.array([plan.fibers[fiber_channel(s.name, j)] for j in range(8)]) for s in seg]
            pressures = np.array([plan.chambers[s.name] for s in seg])
            fk = forward_kinematics(seg, pattern, pressures, GRIPPER.ogden, base=chain.base).tip
            np.testing.assert_allclose(fk, tip, atol=1e-9)
            move = tip[:3, 3] - chain.base[:3, 3]
            horizontal = move - np.dot(move, [0, 0, 1]) * np.array([0, 0, 1])
            assert np.dot(horizontal, d) / np.linalg.norm(horizontal) > 1 - 1e-9


@pytest.mark.parametrize("shape, sign", [("cylinder", 0), ("dome", 1), ("saddle", -1), ("flat", 0)])
def test_shape_plans_give_the_class_and_the_curvature(shape, sign):
    target = 0.0 if shape == "flat" else 10.0
    plan = plan_shape(MEMBRANE, shape, target or None)
    assert plan.status == Status.OK, plan.message
    pressure = plan.chambers["membrane"]
    assert 0.0 <= pressure <= MEMBRANE.pressure_max
    case = {"dome": "cap"}.get(shape, shape)
    assert set(plan.fibers) == set(MEMBRANE.fiber_names)
    assert shape_class(plan.fibers) == case          # the plan's own fibers, read before the model
    s = membrane_shape_for_pattern(plan.fibers, 1 + MEMBRANE.membrane.gain * pressure, MEMBRANE.membrane.thickness)
    assert s.case == case
    assert np.sign(round(s.gaussian, 9)) == sign
    if target:
        assert max(abs(k) for k in s.principal_curvatures) == pytest.approx(target, rel=1e-6)


def test_shape_beyond_the_pressure_limit_is_approximate():
    plan = plan_shape(MEMBRANE, "saddle", 1e4)
    assert plan.status == Status.APPROXIMATE
    assert plan.chambers["membrane"] == MEMBRANE.pressure_max
    assert plan.value_error > 0 and "pressure_max" in plan.message


@pytest.mark.parametrize("shape, magnitude", [("torus", 1.0), ("saddle", -1.0), ("dome", math.nan)])
def test_bad_shapes_are_invalid(shape, magnitude):
    assert plan_shape(MEMBRANE, shape, magnitude).status == Status.INVALID


def test_soft_targets_choose_between_unjammed_and_the_weakest_jam():
    free = fiber_stiffness(FIBER.fiber, vacuum_pa=0.0).unjammed
    low = fiber_stiffness(FIBER.fiber, vacuum_pa=FIBER.jam_threshold * 1.000001).jammed
    near_free = plan_stiffness(FIBER, free * 1.001)
    assert near_free.fibers == {"fiber0": False} and near_free.vacuum_pressure == 0.0
    near_low = plan_stiffness(FIBER, 0.5 * (free + low) * 1.01 if 0.5 * (free + low) * 1.01 < low else low)
    assert near_low.fibers == {"fiber0": True}
    assert -near_low.vacuum_pressure == pytest.approx(FIBER.jam_threshold, rel=1e-6)
