"""Vacuum as a control (jam_controller.graded) and the planner-side slip check
(jam_controller.slip_check), in the equilibrium segment model."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jam_model.equilibrium import segment_equilibrium
from jam_model.kinematics import forward_kinematics
from jam_model.scene import default_scene, load_scene, scene_from_parameters
from jam_model.slip import slip_tension
from jam_controller.graded import (VacuumCapability, binary_direction_plan, capability_for, graded_direction_plan,
                                   pose_plan)
from jam_controller.plan_status import Status
from jam_controller.slip_check import plan_slip_reason

OMNI = default_scene()
# jam_threshold 2 kPa: the graded range starts at 2.4 kPa, where a fiber slips at 1.4 N (eq 17)
_p = OMNI.to_parameters()
_p.update(jam_threshold=2e3, segment_model="equilibrium")
LOW = scene_from_parameters(_p)


def _usage_from_model(scene, plan):
    """Largest tension / slip tension of a plan, recomputed from the model."""
    worst = 0.0
    for seg, mask, P, vac in zip(scene.segments, plan.patterns, plan.pressures, plan.vacuums):
        st_ = segment_equilibrium(seg, scene.ogden, scene.fiber, mask, np.where(mask, vac, 0.0), P)
        for j in np.flatnonzero(mask):
            worst = max(worst, st_.fiber_tension[j] / float(slip_tension(scene.fiber, vac[j])))
    return worst


@settings(max_examples=12, deadline=None)
@given(azimuth=st.floats(-math.pi, math.pi), pressure=st.sampled_from([5e3, 10e3, 15e3]),
       margin=st.sampled_from([0.0, 0.1, 0.3]))
def test_no_graded_plan_has_a_fiber_above_one_minus_margin_of_its_slip_tension(azimuth, pressure, margin):
    plan = graded_direction_plan(LOW, azimuth, capability_for(LOW, per_fiber=True), pressure=pressure,
                                 margin=margin)
    if plan.status == Status.INVALID:
        assert "slip" in plan.message
        return
    assert _usage_from_model(LOW, plan) <= 1.0 - margin + 1e-12
    for mask, vac in zip(plan.patterns, plan.vacuums):
        assert np.all(vac[mask] >= 2.4e3 - 1e-9) and np.all(vac[mask] <= 0.9 * LOW.fiber.E + 1e-9)


def test_graded_vacuum_reaches_the_24_azimuths_that_binary_patterns_miss():
    cap = capability_for(OMNI, per_fiber=True)
    worst_binary, worst_graded = 0.0, 0.0
    for k in range(0, 24, 5):                         # 0, 75, 150, 225, 300, 345 deg
        az = math.radians(15 * k)
        b = binary_direction_plan(OMNI, az)
        g = graded_direction_plan(OMNI, az, cap)
        worst_binary = max(worst_binary, b.error)
        worst_graded = max(worst_graded, g.error)
        assert g.error <= b.error + 1e-12
        # the direction the plan claims is the model's
        st_ = segment_equilibrium(OMNI.segments[0], OMNI.ogden, OMNI.fiber, g.patterns[0], g.vacuums[0], 10e3)
        assert abs((st_.direction - az + math.pi) % (2 * math.pi) - math.pi) == pytest.approx(g.error, abs=1e-9)
    assert worst_binary > math.radians(1.0)            # 75 deg is 7.5 deg from a fiber pair's midpoint
    assert worst_graded <= 1e-4


def test_a_board_with_one_vacuum_supply_gets_the_binary_plan():
    cap = capability_for(OMNI, per_fiber=False)
    g = graded_direction_plan(OMNI, math.radians(75), cap)
    b = binary_direction_plan(OMNI, math.radians(75))
    assert g.error == b.error and all((g.patterns[0] == b.patterns[0]).tolist())
    vac = g.vacuums[0][g.patterns[0]]
    assert np.all(vac == vac[0])


def test_capability_refuses_an_empty_range():
    with pytest.raises(ValueError, match="vacuum range"):
        VacuumCapability(True, 10e3, 5e3)


def test_graded_pose_is_never_worse_than_binary_on_the_arm():
    arm = load_scene("config/scenes/arm.yaml")
    segs = list(arm.segments)
    pats = [np.array([1, 0, 0, 0], bool), np.array([0, 1, 0, 0], bool)]
    target = np.asarray(forward_kinematics(segs, pats, np.array([9e3, 7e3]), arm.ogden).tips)[-1, :3, 3]
    cap = capability_for(arm, per_fiber=True)
    b = pose_plan(arm, segs, pats, target, cap, start_pressures=[9e3, 7e3], graded=False)
    g = pose_plan(arm, segs, pats, target, cap, start_pressures=[9e3, 7e3], graded=True)
    assert b.status != Status.INVALID and g.status != Status.INVALID
    assert g.error <= b.error + 1e-9
    assert np.all((b.pressures >= 0) & (b.pressures <= arm.pressure_max))


def test_slip_reason_names_the_fiber_that_would_slip_and_its_usage():
    seg = OMNI.segments
    opposite = [np.array([1, 0, 0, 0, 1, 0, 0, 0], bool)]
    why, usage = plan_slip_reason(OMNI, seg, opposite, [15e3])
    assert why is None and 0.0 < usage < 0.5                 # 2.17 N of 5.74 N at the scene's vacuum
    why, usage = plan_slip_reason(OMNI, seg, opposite, [15e3], vacuums=[2e3], margin=0.1)   # slips at 1.16 N
    assert usage > 1.0 and why.startswith("seg0/f")


def test_slipping_fibers_get_the_smallest_safe_vacuum_or_the_plan_is_invalid():
    from jam_controller.graded import _Counter, _make_safe

    seg = list(OMNI.segments)
    opposite = [np.array([1, 0, 0, 0, 1, 0, 0, 0], bool)]
    weak = [np.where(opposite[0], 2.4e3, 0.0)]         # 1.4 N of slip tension; the pair carries ~2.1 N
    cap = capability_for(OMNI, per_fiber=True)
    _, _, loads, vac, why = _make_safe(OMNI, seg, opposite, [15e3], weak, cap, 0.1, _Counter())
    assert why is None and np.all(vac[0][opposite[0]] > 2.4e3)
    plan = type("P", (), {"patterns": opposite, "pressures": [15e3], "vacuums": vac})
    assert 0.8 < _usage_from_model(OMNI, plan) <= 0.9
    tight = VacuumCapability(True, 2.4e3, 2.4e3)       # the board cannot go higher
    *_, why = _make_safe(OMNI, seg, opposite, [15e3], weak, tight, 0.1, _Counter())
    assert why is not None and "slip tension" in why
