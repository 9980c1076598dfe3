"""Direction targets planned with jam timing by the planner (jam_controller.planning.jam_plans via
ScenePlanner.direction): strictly better than the static plan or not used; unchanged when off."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from harness import SCENES
from jam_controller.planning.scene_planner import PlannerSettings, ScenePlanner
from jam_controller.solver.jam_timing import target_vector
from jam_model import forward_kinematics
from jam_model.scene import load_scene

OMNI = load_scene(SCENES / "omni.yaml")
DEG = math.pi / 180.0
TARGETS = [(a, b) for a in (10, 33, 77, 100, 200, 345) for b in (30, 55, 80)]


def vec(azimuth, bend):
    v = target_vector(bend * DEG, azimuth * DEG)
    return SimpleNamespace(x=float(v[0]), y=float(v[1]), z=float(v[2]))


@pytest.fixture(scope="module")
def planners():
    return ScenePlanner(OMNI, PlannerSettings()), ScenePlanner(OMNI, PlannerSettings(jam_timing=True))


@pytest.mark.parametrize("azimuth,bend", TARGETS)
def test_acceptance_directions_are_planned_within_half_a_degree_and_never_worse(planners, azimuth, bend):
    static, timed = planners
    s = static.direction("", vec(azimuth, bend))
    t = timed.direction("", vec(azimuth, bend))
    assert t.orientation_error < 0.5 * DEG and t.orientation_error <= s.orientation_error
    assert s.steps == [] and s.orientation_error > 1.0 * DEG               # the static plan misses
    assert len(t.steps) == 2 and t.static_error == s.orientation_error
    # the final tip re-evaluated from the steps: forward kinematics with the planned lock stretches
    last = t.steps[-1]
    names = list(last.fibers)
    pattern = np.array([last.fibers[n] for n in names])
    locks = np.array([last.lock_stretch[n] if last.fibers[n] else 1.0 for n in names])
    tip = forward_kinematics(OMNI.segments, [pattern], [last.chambers["seg0"]], OMNI.ogden,
                             lock_stretch=[locks]).tips[-1]
    target = target_vector(bend * DEG, azimuth * DEG)
    assert math.acos(min(1.0, float(tip[:3, 2] @ target))) < 0.5 * DEG
    assert t.chambers == last.chambers and t.fibers == last.fibers


def test_a_direction_a_static_pattern_reaches_stays_static_and_off_is_unchanged(planners):
    static, timed = planners
    on_fiber = vec(0.0, 40.0)                                               # fiber 0's own bending plane
    assert timed.direction("", on_fiber).steps == []
    for azimuth, bend in TARGETS[:4]:
        a = static.direction("", vec(azimuth, bend))
        b = ScenePlanner(OMNI, PlannerSettings(jam_timing=False)).direction("", vec(azimuth, bend))
        assert (a.fibers, a.chambers, a.orientation_error, a.message) == (b.fibers, b.chambers, b.orientation_error,
                                                                            b.message)


def test_azimuth_mode_plans_no_sequences():
    planner = ScenePlanner(OMNI, PlannerSettings(jam_timing=True, direction_mode="azimuth"))
    assert planner.direction("", vec(33.0, 50.0)).steps == []


def test_relock_at_the_planned_jam_pressures_gives_the_planned_last_step(planners):
    _, timed = planners
    plan = timed.direction("", vec(77.0, 70.0))
    planned = {f: s.jam_pressure for s in plan.steps for f in s.jam}
    chambers, locks, tip = plan.relock(planned)
    assert chambers["seg0"] == pytest.approx(plan.chambers["seg0"], abs=1e-6)
    last = plan.steps[-1]
    expect = [last.lock_stretch[n] if last.fibers[n] else 1.0 for n in last.fibers]
    assert np.allclose(locks[0][0], expect, atol=1e-9) and np.allclose(tip, plan.chain_tips[0], atol=1e-9)
    # a fiber that jams later locks longer: the final pressure changes, the bend angle stays the target's
    f2 = plan.steps[1].jam[0]
    later = dict(planned, **{f2: planned[f2] + 300.0})
    _, locks_later, _ = plan.relock(later)
    j = list(last.fibers).index(f2)
    assert locks_later[0][0][j] > locks[0][0][j]
