"""Fiber limits: a jammed fiber's strain (Note S1, 10 %) and the vacuum range eq 6 was fitted on
(0 to 40 kPa). Expected values come from closed forms written here (the axial balance of an opposite
pair, which has no bend) and from the model recomputed independently of the planners' own checks."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jam_model import FiberParams, ModelError, OgdenParams, SegmentParams
from jam_model.channels import fiber_channel
from jam_model.equilibrium import jammed_fiber_strain, segment_equilibrium, strain_limited_pressure, strain_reason
from jam_model.fiber import fiber_stiffness
from jam_model.scene import default_scene, load_scene

OGDEN, FIBER, SEG = OgdenParams(), FiberParams(), SegmentParams()
SCENES = Path(__file__).resolve().parents[2] / "src" / "jam_controller" / "config" / "scenes"
OPPOSITE = np.array([True, False, False, False, True, False, False, False])


def line_force(lam):
    """Eqs 26-27 per generator, written here: T sum mu_p (lam^(a-1) - lam^(-a/2-1)) (N/m)."""
    return SEG.wall_thickness * sum(m * (lam ** (a - 1) - lam ** (-a / 2 - 1)) for m, a in zip(OGDEN.mu, OGDEN.alphas))


def opposite_pair_pressure(strain, dp):
    """An opposite pair does not bend: the section stretches uniformly by a = 1 + e and the axial balance
    2 pi R n(a) + 2 k L e = P pi R^2 gives the pressure in closed form."""
    R, L = SEG.inner_radius, SEG.length
    k = fiber_stiffness(FIBER, vacuum_pa=dp).jammed
    return (2 * math.pi * R * line_force(1 + strain) + 2 * k * L * strain) / (math.pi * R * R)


def bisect(f, lo, hi):
    flo = f(lo) > 0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if (f(mid) > 0) == flo:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


# --------------------------------------------------------------------------- the model
def test_an_opposite_pair_at_15_kpa_stretches_its_fibers_past_10_percent():
    strain = bisect(lambda e: opposite_pair_pressure(e, 10e3) - 15e3, 0.0, 0.5)
    st_ = segment_equilibrium(SEG, OGDEN, FIBER, OPPOSITE, 10e3, 15e3)
    assert st_.fiber_strain[0] == pytest.approx(strain, rel=1e-9)
    assert st_.fiber_strain[4] == pytest.approx(strain, rel=1e-9)
    assert st_.fiber_extension[0] == pytest.approx(strain * SEG.length, rel=1e-9)
    assert jammed_fiber_strain(st_) == pytest.approx(strain, rel=1e-9)
    assert 0.116 < strain < 0.1162                                # 13.9 mm of 120 mm
    why = strain_reason(st_, 0.1, [fiber_channel("seg0", j) for j in range(8)])
    assert why is not None and "seg0/f0" in why and "11.61 %" in why and "strain limit 10 %" in why


@pytest.mark.parametrize("limit", [0.02, 0.05, 0.1])
@pytest.mark.parametrize("dp", [5e3, 10e3, 40e3])
def test_the_strain_limited_pressure_of_an_opposite_pair_is_the_closed_form(limit, dp):
    expected = opposite_pair_pressure(limit, dp)
    hi = 0.95 * 32.9e3
    got = strain_limited_pressure(SEG, OGDEN, FIBER, OPPOSITE, dp, limit, min(hi, 1.5 * expected))
    assert got == pytest.approx(expected, rel=1e-9)
    assert jammed_fiber_strain(segment_equilibrium(SEG, OGDEN, FIBER, OPPOSITE, dp, got)) <= limit
    # below the limit the pressure asked for is kept as it is
    assert strain_limited_pressure(SEG, OGDEN, FIBER, OPPOSITE, dp, limit, 0.5 * expected) == 0.5 * expected


def test_free_fibers_do_not_count_and_bad_limits_are_refused():
    none = np.zeros(8, bool)
    st_ = segment_equilibrium(SEG, OGDEN, FIBER, none, 10e3, 15e3)
    assert st_.fiber_strain.max() > 0.4                           # the free sleeves stretch with the wall...
    assert jammed_fiber_strain(st_) == 0.0 and strain_reason(st_, 0.1) is None   # ...but carry no load
    for bad in (0.0, 1.0, -0.1, math.nan):
        with pytest.raises(ModelError, match="strain limit must be"):
            strain_limited_pressure(SEG, OGDEN, FIBER, OPPOSITE, 10e3, bad, 15e3)


# --------------------------------------------------------------------------- the vacuum range
def test_the_graded_range_stops_at_the_fitted_range_of_eq_6_and_refuses_beyond():
    from jam_controller.graded import VacuumCapability, capability_for, graded_direction_plan
    from jam_controller.plan_status import Status

    scene = default_scene()
    assert scene.vacuum_fit_max == 40e3
    assert capability_for(scene, per_fiber=True).vacuum_max == 40e3      # was 0.9 E = 73.8 kPa
    with pytest.raises(ModelError, match=r"beyond the fitted range of eq 6 .* by 33800 Pa"):
        capability_for(scene, per_fiber=True, vacuum_max=73.8e3)
    plan = graded_direction_plan(scene, 0.3, VacuumCapability(True, 6e3, 73.8e3))
    assert plan.status == Status.INVALID and "beyond the fitted range of eq 6" in plan.message


# --------------------------------------------------------------------------- every planner
def _scene(name: str, model: str):
    from dataclasses import replace

    return replace(load_scene(SCENES / f"{name}.yaml"), segment_model=model)


def _check_plan_in_the_model(scene, chain, patterns, pressures, vacuums):
    """Recompute every jammed fiber's strain from jam_model alone; check it and the vacuums."""
    for i, seg in enumerate(scene.chain_segments(chain)):
        mask = np.asarray(patterns[i], bool)
        dp = np.where(mask, -scene.vacuum_pressure if vacuums is None else np.asarray(vacuums[i], float), 0.0)
        assert float(dp.max(initial=0.0)) <= scene.vacuum_fit_max
        if mask.any() and pressures[i] > 0.0:
            st_ = segment_equilibrium(seg, scene.ogden, scene.fiber, mask, dp, float(pressures[i]))
            k = st_.fiber_stiffness > 0
            assert float(st_.fiber_strain[k].max()) <= scene.strain_limit * (1 + 1e-9)


_SOLVERS = {}


def _solver(scene, chain):
    from jam_controller.solver import ChainSolver

    key = (scene.name, chain.name)
    if key not in _SOLVERS:
        _SOLVERS[key] = ChainSolver(scene.chain_segments(chain), scene.ogden, scene.pressure_max, base=chain.base)
    return _SOLVERS[key]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(name=st.sampled_from(["omni", "arm", "trunk"]), model=st.sampled_from(["kinematic", "equilibrium"]),
       azimuth=st.floats(-math.pi, math.pi), polar=st.floats(0.0, math.pi), reach=st.floats(0.3, 1.1),
       limit=st.sampled_from([0.1, 0.04, 0.02]))
def test_no_chain_plan_stretches_a_fiber_past_the_limit_or_asks_a_vacuum_beyond_the_fit(name, model, azimuth, polar,
                                                                                        reach, limit):
    # The planner node's pipeline without ROS: ChainSolver, the equilibrium re-solve, then the fiber limits.
    # The shipped scenes' plans stay below 10 % (a single fiber reaches 6.9 % at 15 kPa); the lower limits
    # make the planners stop plans at the limit, which is what this checks.
    from dataclasses import replace

    from jam_controller.equilibrium_plans import equilibrium_direction, equilibrium_pose
    from jam_controller.fiber_limits import stop_at_strain_limit, vacuum_reason

    scene = replace(_scene(name, model), strain_limit=limit)
    chain = scene.chains[0]
    solver = _solver(scene, chain)
    v = np.array([math.sin(polar) * math.cos(azimuth), math.sin(polar) * math.sin(azimuth), math.cos(polar)])
    length = sum(s.length for s in scene.chain_segments(chain))
    target = chain.base[:3, 3] + reach * length * (chain.base[:3, :3] @ v)
    for r, refine in ((solver.solve_direction(chain.base[:3, :3] @ v), "direction"),
                      (solver.solve_pose(target, max_time=0.05), "pose")):
        if int(r.status) == 3:
            continue
        patterns, pressures, vacuums = r.patterns, r.pressures, None
        if model == "equilibrium":
            plan = (equilibrium_direction(scene, chain, r, chain.base[:3, :3] @ v, False, 0.02, True) if
                    refine == "direction" else equilibrium_pose(scene, chain, r, target, 1e-3, True))
            if int(plan.status) == 3:
                continue
            patterns, pressures, vacuums = plan.patterns, plan.pressures, plan.vacuums
        assert vacuum_reason(scene, scene.chain_segments(chain), patterns, vacuums) is None
        limited, _ = stop_at_strain_limit(scene, scene.chain_segments(chain), patterns, pressures, vacuums)
        assert np.all(limited <= np.asarray(pressures) + 1e-9)
        _check_plan_in_the_model(scene, chain, patterns, limited, vacuums)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(azimuth=st.floats(-math.pi, math.pi), pressure=st.floats(1e3, 15e3), per_fiber=st.booleans(),
       limit=st.sampled_from([0.1, 0.04, 0.02]))
def test_no_graded_plan_stretches_a_fiber_past_the_limit_or_asks_a_vacuum_beyond_the_fit(azimuth, pressure,
                                                                                         per_fiber, limit):
    from dataclasses import replace

    from jam_controller.graded import capability_for, graded_direction_plan
    from jam_controller.plan_status import Status

    scene = replace(_scene("omni", "equilibrium"), strain_limit=limit)
    plan = graded_direction_plan(scene, azimuth, capability_for(scene, per_fiber), pressure=pressure)
    if plan.status == Status.INVALID:
        return
    _check_plan_in_the_model(scene, scene.chains[0], plan.patterns, plan.pressures, plan.vacuums)
    if "strain limit" in plan.message:
        assert plan.status == Status.APPROXIMATE


def test_a_graded_plan_past_the_strain_limit_stops_at_it_approximate_with_the_reason():
    from dataclasses import replace

    from jam_controller.graded import capability_for, pose_plan
    from jam_controller.plan_status import Status

    scene = replace(_scene("omni", "equilibrium"), strain_limit=0.03)
    single = np.zeros(8, bool)
    single[0] = True
    far = [0.2, 0.0, 0.0]                       # out of reach: the least squares drives the pressure up
    plan = pose_plan(scene, scene.segments, [single], far, capability_for(scene, per_fiber=False))
    assert plan.status == Status.APPROXIMATE and "strain limit" in plan.message
    want = strain_limited_pressure(scene.segments[0], scene.ogden, scene.fiber, single, 10e3, 0.03, 15e3)
    assert plan.pressures[0] == pytest.approx(want, rel=1e-9)
    _check_plan_in_the_model(scene, scene.chains[0], plan.patterns, plan.pressures, plan.vacuums)


def test_the_planner_node_stops_a_direction_plan_at_the_strain_limit_and_says_why():
    import rclpy
    from geometry_msgs.msg import Vector3

    from jam_controller.plan_status import Status
    from jam_controller.planner_node import PlannerNode

    argv = ["planner", "--ros-args", "--params-file", str(SCENES / "omni.yaml"), "-p", "strain_limit:=0.03"]
    context = rclpy.Context()
    rclpy.init(args=argv, context=context)              # the context carries the -p override
    node = PlannerNode(argv, context=context)
    try:
        plan = node.plan_direction("", Vector3(x=1.0, y=0.0, z=0.0))       # 90 deg toward fiber 0: ~10 kPa
        scene = node.scene
        assert scene.strain_limit == 0.03
        assert plan.status == Status.APPROXIMATE and "stopped at the fiber strain limit" in plan.message
        single = np.array([plan.fibers[fiber_channel("seg0", j)] for j in range(8)])
        want = strain_limited_pressure(scene.segments[0], scene.ogden, scene.fiber, single, -scene.vacuum_pressure,
                                       0.03, 15e3)
        assert plan.chambers["seg0"] == pytest.approx(want, rel=1e-9)
        z = plan.chain_tips[0][:3, 2]
        assert plan.orientation_error == pytest.approx(math.acos(z[0]), abs=1e-9) and plan.orientation_error > 0.1
    finally:
        node.destroy_node()
        context.try_shutdown()
