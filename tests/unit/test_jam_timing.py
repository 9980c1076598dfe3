"""Jam-timing plans (jam_controller.solver.jam_timing): direction targets of one segment reached by
jamming fibers mid-inflation, with on/off valves at one vacuum level.

Every plan is re-evaluated here from its steps alone: the lock stretch of the fiber that jams in
step 2 from the end state of step 1 with the fiber length written here (s/L (1 - kappa r
cos(theta_j - phi))), the final tip with forward_kinematics and those lock stretches, the error
as the angle between its axis and the target's. The static plans are compared with the planner's
own (ChainSolver.solve_direction), which is today's plan.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jam_controller.solver import ChainSolver
from jam_controller.solver.jam_timing import TIE, JamTimingSolver, target_vector
from jam_model import ModelError, forward_kinematics, segment_state
from jam_model.scene import load_scene

OMNI = load_scene(Path(__file__).resolve().parents[2] / "config" / "scenes" / "omni.yaml")
SEG = OMNI.segments[0]
DEG = math.pi / 180.0
ACCEPTANCE_AZIMUTHS = (10, 33, 77, 100, 200, 345)


@pytest.fixture(scope="module")
def solver():
    return JamTimingSolver(SEG, OMNI.ogden, OMNI.pressure_max)


@pytest.fixture(scope="module")
def chain():
    return ChainSolver(OMNI.segments, OMNI.ogden, OMNI.pressure_max)


def fiber_length(state, j):
    """Fiber j's stretch in a constant-curvature state, written here (Note S3)."""
    return state.arc_length / SEG.length * (1.0 - state.curvature * SEG.fiber_radius *
                                           math.cos(SEG.fiber_angles[j] - state.direction))


def replay(plan):
    """The final tip axis from the plan's steps alone: each step's new fibers lock at their length
    in the previous step's end state (at rest, 1, for the first)."""
    locks = np.ones(8)
    jammed = np.zeros(8, dtype=bool)
    previous = None
    for k, step in enumerate(plan.steps):
        assert step.jam_pressure == (0.0 if k == 0 else plan.steps[k - 1].pressure)
        for j in step.jam:
            assert not jammed[j]
            locks[j] = 1.0 if previous is None else fiber_length(previous, j)
            assert step.lock_stretch[j] == pytest.approx(locks[j], rel=1e-12)
            jammed[j] = True
        assert list(step.pattern) == jammed.tolist()
        previous = segment_state(SEG, OMNI.ogden, jammed, step.pressure, lock_stretch=locks)
        assert 0.0 <= step.pressure <= OMNI.pressure_max
    tip = forward_kinematics(OMNI.segments, [jammed], np.array([plan.steps[-1].pressure]), OMNI.ogden,
                             lock_stretch=[locks]).tip
    return tip[:3, 2]


def angle(u, v):
    return math.atan2(np.linalg.norm(np.cross(u, v)), float(np.dot(u, v)))


# --------------------------------------------------------------------------- acceptance
@pytest.mark.parametrize("azimuth", ACCEPTANCE_AZIMUTHS)
def test_omni_directions_between_the_static_ones_are_planned_within_half_a_degree(solver, chain, azimuth):
    for bend in (30, 42, 55, 68, 80):
        target = target_vector(bend * DEG, azimuth * DEG)
        plan = solver.solve(bend * DEG, azimuth * DEG)
        error = angle(replay(plan), target)
        static = chain.solve_direction(target).orientation_error
        print(f"azimuth {azimuth} deg, bend {bend} deg: {len(plan.steps)} steps, error {error / DEG:.2e} deg "
              f"(static {static / DEG:.3f} deg), {1e3 * plan.solve_time:.1f} ms")
        assert error < 0.5 * DEG
        assert plan.error == pytest.approx(error, abs=1e-9)
        assert static > 0.5 * DEG                       # the static patterns cannot do it
        assert len(plan.steps) == 2


@settings(max_examples=40, deadline=None)
@given(azimuth=st.floats(0.0, 360.0), bend=st.floats(30.0, 80.0))
def test_any_direction_with_a_bend_of_30_to_80_deg_is_planned_within_half_a_degree(solver, azimuth, bend):
    plan = solver.solve(bend * DEG, azimuth * DEG)
    assert angle(replay(plan), target_vector(bend * DEG, azimuth * DEG)) < 0.5 * DEG


# --------------------------------------------------------------------------- against the static plan
def test_never_worse_than_the_static_plan_which_is_todays(solver, chain):
    for azimuth in np.arange(0.0, 360.0, 7.3):
        for bend in (5.0, 30.0, 80.0, 150.0):
            target = target_vector(bend * DEG, azimuth * DEG)
            plan = solver.solve(bend * DEG, azimuth * DEG)
            today = chain.solve_direction(target)
            assert plan.static_error == pytest.approx(today.orientation_error, abs=1e-9)
            assert angle(replay(plan), target) <= today.orientation_error + TIE


@pytest.mark.parametrize("azimuth", [0.0, 22.5, 45.0, 202.5, 337.5])
def test_on_a_static_direction_the_plan_is_the_static_one(solver, chain, azimuth):
    target = target_vector(50 * DEG, azimuth * DEG)
    plan = solver.solve(50 * DEG, azimuth * DEG)
    today = chain.solve_direction(target)
    assert plan.static and plan.error <= 1e-9
    [step] = plan.steps
    assert list(step.pattern) == today.patterns[0].tolist() and step.jam_pressure == 0.0
    assert step.pressure == pytest.approx(float(today.pressures[0]), abs=1e-6)
    assert all(v == (1.0 if on else 0.0) for v, on in zip(step.lock_stretch, step.pattern))


def test_fewest_steps_that_reach_the_target_within_the_tolerance():
    # 200 deg is 2.5 deg of azimuth from the pair at 202.5 deg: at a bend of 30 deg the static plan is
    # 1.25 deg off; with a tolerance of 2 deg it reaches, and it is one step
    loose = JamTimingSolver(SEG, OMNI.ogden, OMNI.pressure_max, reach_tolerance=2 * DEG)
    plan = loose.solve(30 * DEG, 200 * DEG)
    assert plan.static and 1.0 * DEG < plan.error < 2 * DEG
    assert not JamTimingSolver(SEG, OMNI.ogden, OMNI.pressure_max).solve(30 * DEG, 200 * DEG).static


def test_the_two_steps_jam_the_nearer_fiber_at_rest_and_its_neighbour_later(solver):
    plan = solver.solve(55 * DEG, 10 * DEG)
    first, second = plan.steps
    assert first.jam == (0,) and first.jam_pressure == 0.0 and first.lock_stretch[0] == 1.0
    assert second.jam == (1,) and second.jam_pressure == first.pressure > 0.0
    assert second.lock_stretch[1] > 1.0                      # locked longer than at rest
    assert second.pressure > first.pressure
    assert first.direction == pytest.approx(0.0, abs=1e-12)  # step 1 bends toward f0 alone
    assert second.direction == pytest.approx(10 * DEG, abs=1e-9) and second.bend_angle == pytest.approx(55 * DEG)


def test_a_bend_beyond_pressure_max_is_clamped_and_reported():
    # at 3 kPa no pattern bends 150 deg (the widest pairs of the paper's rule reach ~175 deg at 15 kPa)
    low = JamTimingSolver(SEG, OMNI.ogden, 3e3)
    target = target_vector(150 * DEG, 10 * DEG)
    plan = low.solve(150 * DEG, 10 * DEG)
    assert plan.steps[-1].pressure == pytest.approx(3e3)
    assert plan.error <= ChainSolver(OMNI.segments, OMNI.ogden, 3e3).solve_direction(target).orientation_error + TIE
    assert plan.error > 1 * DEG and angle(replay(plan), target) == pytest.approx(plan.error, abs=1e-9)


def test_straight_up_is_no_fiber_at_rest(solver):
    plan = solver.solve(0.0, 1.0)
    assert plan.static and plan.error == 0.0 and not any(plan.steps[0].pattern) and plan.steps[0].pressure == 0.0


def test_a_rotated_base_takes_targets_in_the_planning_frame():
    from scipy.spatial.transform import Rotation

    base = np.eye(4)
    base[:3, :3] = Rotation.from_euler("xyz", [0.3, -0.2, 1.1]).as_matrix()
    rotated = JamTimingSolver(SEG, OMNI.ogden, OMNI.pressure_max, base=base)
    local = target_vector(60 * DEG, 100 * DEG)
    plan = rotated.solve_vector(3.0 * (base[:3, :3] @ local))
    assert angle(plan.steps[-1].tip[:3, 2], base[:3, :3] @ local) < 1e-9
    assert angle(base[:3, :3] @ replay(plan), base[:3, :3] @ local) < 1e-9


def test_the_equilibrium_model_plans_jam_timing_too():
    eq = JamTimingSolver(SEG, OMNI.ogden, OMNI.pressure_max, model="equilibrium", fiber=OMNI.fiber,
                         vacuum=abs(OMNI.vacuum_pressure))
    plan = eq.solve(55 * DEG, 345 * DEG)
    assert len(plan.steps) == 2 and plan.error < 1e-6
    from jam_model.equilibrium import segment_equilibrium

    first, second = plan.steps
    st1 = segment_equilibrium(SEG, OMNI.ogden, OMNI.fiber, np.array(first.pattern), abs(OMNI.vacuum_pressure),
                              first.pressure)
    assert second.lock_stretch[second.jam[0]] == pytest.approx(float(st1.fiber_stretch[second.jam[0]]), rel=1e-12)
    locks = np.where(np.array(second.pattern), second.lock_stretch, 1.0)
    st2 = segment_equilibrium(SEG, OMNI.ogden, OMNI.fiber, np.array(second.pattern), abs(OMNI.vacuum_pressure),
                              second.pressure, lock_stretch=locks)
    axis = target_vector(st2.bend_angle, st2.direction)
    assert angle(axis, target_vector(55 * DEG, 345 * DEG)) < 1e-6


@pytest.mark.parametrize("args, words", [((math.nan, 0.0), "finite"), ((math.pi, 0.0), r"\[0, pi\)"),
                                         ((-0.1, 0.0), r"\[0, pi\)")])
def test_bad_targets_are_refused_with_the_reason(solver, args, words):
    with pytest.raises(ModelError, match=words):
        solver.solve(*args)
    with pytest.raises(ModelError, match="nonzero 3-vector"):
        solver.solve_vector([0.0, 0.0, 0.0])


def test_bad_constructions_are_refused_with_the_reason():
    with pytest.raises(ModelError, match="limit point"):
        JamTimingSolver(SEG, OMNI.ogden, 40e3)
    with pytest.raises(ModelError, match="kinematic or equilibrium"):
        JamTimingSolver(SEG, OMNI.ogden, 10e3, model="rigid")
    with pytest.raises(ModelError, match="reach_tolerance"):
        JamTimingSolver(SEG, OMNI.ogden, 10e3, reach_tolerance=-1.0)
