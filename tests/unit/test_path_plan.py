"""Path planning (jam_controller.solver.path_plan): a pattern and pressures per waypoint of a tip
path, planned as a whole with the fewest pattern switches, against planning each waypoint alone.

Expected values come from independent computations: forward_kinematics on every planned
waypoint, switches counted from the plans' raw patterns, transition times written here from the
documented rates, and the per-waypoint optimum of solve_pose.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jam_controller.solver import ChainSolver, Status
from jam_controller.solver.path_plan import (COST_RESOLUTION, FIBER_JAM_TIME, FIBER_VENT_TIME, INFLATE_RATE,
                                             VALVE_DELAY, VENT_RATE, PathInvalid, greedy_path, plan_path,
                                             transition_times)
from jam_model import forward_kinematics
from jam_model.scene import load_scene

ARM = load_scene(Path(__file__).resolve().parents[2] / "config" / "scenes" / "arm.yaml")
CHAIN = ARM.chains[0]
SEGMENTS = ARM.chain_segments(CHAIN)
TOL = 1e-3


def pattern(*jammed):
    out = []
    for fibers in jammed:
        p = np.zeros(4, dtype=bool)
        p[list(fibers)] = True
        out.append(p)
    return out


#: two static patterns: both segments bend towards fiber 0, then both towards fiber 1
BEND_0 = pattern((0,), (0,))
BEND_1 = pattern((1,), (1,))


def fk(patterns, pressures):
    tips = forward_kinematics(SEGMENTS, patterns, np.asarray(pressures, float), ARM.ogden, CHAIN.base).tips
    return np.asarray(tips)[-1][:3, 3]


def two_sweeps():
    """20 waypoints: BEND_0 inflated 2 -> 12 kPa and back to 1 kPa (near straight), then BEND_1
    from 1 kPa (seg1 at 0.6 of seg0) to 12 kPa."""
    first = np.concatenate([np.linspace(2e3, 12e3, 5), np.linspace(12e3, 1e3, 5)])
    second = np.linspace(1e3, 12e3, 10)
    return np.array([fk(BEND_0, [p, p]) for p in first] + [fk(BEND_1, [p, 0.6 * p]) for p in second])


@pytest.fixture(scope="module")
def solver():
    return ChainSolver(SEGMENTS, ARM.ogden, ARM.pressure_max, base=CHAIN.base, position_tolerance=TOL)


@pytest.fixture(scope="module")
def sweeps():
    return two_sweeps()


@pytest.fixture(scope="module")
def planned(solver, sweeps):
    return plan_path(solver, sweeps)


def counted_switches(plan):
    """Switches counted from the raw patterns of consecutive planned waypoints."""
    pats = [w.patterns for w in plan.waypoints if w.status == Status.OK]
    return sum(1 for a, b in zip(pats, pats[1:]) if any(not np.array_equal(x, y) for x, y in zip(a, b)))


def test_two_sweep_path_is_planned_within_tolerance_with_exactly_one_switch(planned, sweeps):
    assert len(planned.waypoints) == 20
    for w, target in zip(planned.waypoints, sweeps):
        assert w.status == Status.OK
        assert np.linalg.norm(fk(w.patterns, w.pressures) - target) <= TOL
        assert np.all((w.pressures >= 0.0) & (w.pressures <= ARM.pressure_max))
    assert counted_switches(planned) == 1
    assert planned.switches == 1


def test_planning_each_waypoint_alone_switches_more_on_the_two_sweep_path(solver, sweeps, planned):
    greedy = greedy_path(solver, sweeps)
    assert all(w.status == Status.OK for w in greedy.waypoints)
    print(f"switches: planned as a whole {planned.switches}, each waypoint alone {greedy.switches}")
    assert counted_switches(greedy) == greedy.switches
    assert greedy.switches > planned.switches
    assert greedy.switches >= 3


def test_an_unreachable_waypoint_is_marked_with_its_error_and_the_rest_is_planned(solver, sweeps):
    far = np.array([0.0, 0.0, 1.0])                   # 1 m above the base: the arm is at most ~0.3 m long
    path = np.insert(sweeps, 7, far, axis=0)
    plan = plan_path(solver, path)
    w = plan.waypoints[7]
    assert w.status == Status.UNREACHABLE
    assert plan.unreachable == [7]
    assert w.best_error >= np.linalg.norm(far - CHAIN.base[:3, 3]) - solver.max_reach
    assert w.best_error == pytest.approx(np.linalg.norm(fk(w.patterns, w.pressures) - far), abs=1e-9)
    assert math.isnan(w.arrival)
    others = [v for v in plan.waypoints if v.index != 7]
    assert all(v.status == Status.OK for v in others)
    for v, target in zip(others, sweeps):
        assert np.linalg.norm(fk(v.patterns, v.pressures) - target) <= TOL
    assert plan.switches == 1


@pytest.mark.parametrize("path", [np.zeros((0, 3)), [[0.0, 0.0, float("nan")]], [[0.1, 0.0]], "abc",
                                  [[0.0, float("inf"), 0.2], [0.0, 0.0, 0.2]]])
def test_empty_or_non_finite_paths_are_invalid_with_a_reason(solver, path):
    with pytest.raises(ValueError) as info:
        plan_path(solver, path)
    assert isinstance(info.value, PathInvalid)
    assert info.value.status == Status.INVALID
    assert str(info.value).startswith("INVALID: ")


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(n=st.integers(1, 8), where=st.integers(0, 7), axis=st.integers(0, 2),
       bad=st.sampled_from([math.nan, math.inf, -math.inf]))
def test_a_non_finite_coordinate_anywhere_refuses_the_whole_path(solver, n, where, axis, bad):
    path = np.tile([0.0, 0.05, 0.2], (n, 1))
    path[where % n, axis] = bad
    with pytest.raises(PathInvalid, match=f"waypoint {where % n} is not finite"):
        plan_path(solver, path)
    with pytest.raises(PathInvalid):
        greedy_path(solver, path)


@pytest.mark.parametrize("kwargs", [dict(position_tolerance=0.0), dict(position_tolerance=math.nan),
                                    dict(switch_penalty=-1.0), dict(switch_penalty=math.inf),
                                    dict(times=[0.0, 1.0]), dict(times=[0.0, 2.0, 1.0]),
                                    dict(times=[0.0, math.nan, 1.0])])
def test_bad_tolerances_penalties_and_times_are_invalid(solver, sweeps, kwargs):
    with pytest.raises(PathInvalid):
        plan_path(solver, sweeps[:3], **kwargs)


def test_a_zero_switch_penalty_gives_every_waypoint_its_per_waypoint_optimum(solver, sweeps, planned):
    free = plan_path(solver, sweeps, switch_penalty=0.0)
    alone = greedy_path(solver, sweeps)
    for w, g, target in zip(free.waypoints, alone.waypoints, sweeps):
        assert w.status == Status.OK
        error = np.linalg.norm(fk(w.patterns, w.pressures) - target)
        assert error == pytest.approx(w.error, abs=1e-12)
        assert error <= g.error + 1e-9                  # as good as solve_pose on the waypoint alone
        # the best of every pattern, up to the cost resolution (ties go to the earlier arrival)
        assert error <= w.best_error + COST_RESOLUTION * TOL
    assert sum(w.error for w in free.waypoints) <= sum(w.error for w in planned.waypoints) + 20 * COST_RESOLUTION * TOL


def test_switch_and_ramp_times_follow_the_documented_rates():
    # one segment keeps its pattern and goes 4 -> 10 kPa; the other switches at 10 kPa -> 5 kPa
    same = np.array([True, False])
    t = transition_times(same, np.array([4e3, 10e3]), np.array([10e3, 5e3]), np.array([False, True]),
                         np.array([False, True]))
    ramp = 6e3 / INFLATE_RATE
    switch = 10e3 / VENT_RATE + VALVE_DELAY + max(FIBER_JAM_TIME, FIBER_VENT_TIME) + 5e3 / INFLATE_RATE
    assert float(t) == pytest.approx(max(ramp, switch), rel=1e-12)
    down = transition_times(np.array([True]), np.array([9e3]), np.array([3e3]), np.array([False]),
                            np.array([False]))
    assert float(down) == pytest.approx(6e3 / VENT_RATE, rel=1e-12)


def ramp_time(p_from, p_to):
    """s, within one pattern: the slowest chamber at the documented rates (written here)."""
    return max((b - a) / INFLATE_RATE if b >= a else (a - b) / VENT_RATE for a, b in zip(p_from, p_to))


def test_feasible_times_are_met_and_infeasible_times_say_how_far_behind(solver, sweeps):
    path = sweeps[:10]                                 # one pattern: ramps only
    slow = plan_path(solver, path, times=np.arange(10) * 1.0)
    assert slow.switches == 0
    assert slow.stats["on_time"] is True
    start = slow.waypoints[0].arrival
    for k, w in enumerate(slow.waypoints):
        assert w.ramp_fits is True
        assert w.behind == 0.0
        assert w.arrival == pytest.approx(start + k * 1.0, abs=1e-12)
    tight = plan_path(solver, path, times=np.arange(10) * 1e-3)   # 1 ms apart: the ramps cannot keep up
    late, expected = tight.waypoints, 0.0
    for k in range(1, 10):
        expected += ramp_time(late[k - 1].pressures, late[k].pressures)
        assert late[k].ramp_fits is False
        assert late[k].behind == pytest.approx(expected - k * 1e-3, abs=1e-9)
    assert tight.max_behind == pytest.approx(expected - 9e-3, abs=1e-9)
    assert tight.stats["on_time"] is (tight.max_behind <= 0.2)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(keep=st.lists(st.booleans(), min_size=20, max_size=20).filter(lambda k: sum(k) >= 2))
def test_any_subpath_of_the_sweeps_never_switches_more_than_planning_alone(solver, sweeps, keep):
    path = sweeps[np.array(keep)]
    plan = plan_path(solver, path)
    alone = greedy_path(solver, path)
    assert all(w.status == Status.OK for w in plan.waypoints)
    assert plan.switches == counted_switches(plan) <= alone.switches
    assert plan.switches <= 1


def test_the_follow_path_action_carries_the_waypoint_statuses_of_the_path_plan():
    from geometry_msgs.msg import PoseStamped
    from jam_interfaces.action import FollowPath
    from nav_msgs.msg import Path as PathMsg

    R = FollowPath.Result
    assert (R.WAYPOINT_REACHED, R.WAYPOINT_APPROXIMATE, R.WAYPOINT_UNREACHABLE) == \
        (Status.OK, Status.APPROXIMATE, Status.UNREACHABLE)
    assert R.INVALID == Status.INVALID
    goal = FollowPath.Goal(path=PathMsg(poses=[PoseStamped()] * 3), position_tolerance=TOL, switch_penalty=100.0)
    assert len(goal.path.poses) == 3
    fb = FollowPath.Feedback(waypoint=2, measured_error=1e-4, switches=1, time_behind=0.05)
    assert (fb.waypoint, fb.switches) == (2, 1)
    result = R(waypoint_outcomes=[R.WAYPOINT_REACHED, R.WAYPOINT_UNREACHABLE], waypoint_errors=[1e-4, 0.7],
               waypoint_behind=[0.0, 0.0], switches=1)
    assert list(result.waypoint_outcomes) == [0, 2]


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(picks=st.lists(st.integers(0, 19), min_size=2, max_size=4), penalty=st.floats(0.0, 5.0))
def test_the_planned_cost_is_the_minimum_over_every_pattern_sequence(solver, sweeps, picks, penalty):
    """Brute force over every sequence of feasible combinations (errors from the same per-pattern
    optimum), against the dynamic programme's cost and switches."""
    import itertools

    from jam_controller.solver.path_plan import pose_combinations, waypoint_candidates

    path = sweeps[np.array(picks)]
    combos = pose_combinations(solver)
    err, _, _ = waypoint_candidates(solver, path, combos)
    options = [np.nonzero(e <= TOL)[0] for e in err]
    best = math.inf
    for seq in itertools.product(*options):
        switches = sum(combos[a] != combos[b] for a, b in zip(seq, seq[1:]))
        best = min(best, penalty * switches + sum(err[i, k] / TOL for i, k in enumerate(seq)))
    plan = plan_path(solver, path, switch_penalty=penalty)
    assert plan.cost == pytest.approx(best, abs=len(picks) * COST_RESOLUTION)
    assert plan.cost == pytest.approx(penalty * plan.switches + sum(w.error for w in plan.waypoints) / TOL,
                                      abs=1e-9)


def test_the_simulated_board_follows_ramps_at_the_planned_rates_within_its_regulator_band():
    """Setpoints streamed every 10 ms along ramps at INFLATE_RATE (0 -> 12 kPa) and VENT_RATE
    (12 -> 1 kPa): the chamber lags by less than the proportional band (the regulator then
    still has opening to spare), and settles on the last setpoint."""
    from jam_model.pneumatics import PneumaticConfig, PneumaticSim

    cfg = PneumaticConfig.for_segments(["seg0"], fibers_per_segment=4, noise_std=0.0)
    band = cfg.chambers[0].regulator_band
    sim = PneumaticSim(cfg)
    dt = 0.01

    def ramp(p0, p1, rate):
        n = int(round(abs(p1 - p0) / rate / dt))
        lag = 0.0
        for k in range(1, n + 1):
            setpoint = p0 + (p1 - p0) * k / n
            sim.command(chamber_setpoints={"seg0": setpoint})
            sim.advance(dt)
            lag = max(lag, abs(setpoint - sim.true_state().chamber_pressure["seg0"]))
        sim.advance(0.3)
        return lag, sim.true_state().chamber_pressure["seg0"]

    up, end_up = ramp(0.0, 12e3, INFLATE_RATE)
    down, end_down = ramp(12e3, 1e3, VENT_RATE)
    print(f"lag: {up:.0f} Pa up at {INFLATE_RATE:.0f} Pa/s, {down:.0f} Pa down at {VENT_RATE:.0f} Pa/s")
    assert up < band and down < band
    assert end_up == pytest.approx(12e3, abs=100.0)
    assert end_down == pytest.approx(1e3, abs=100.0)
    # four times the rate up is beyond what the band follows: the test can tell a rate too fast
    sim = PneumaticSim(cfg)
    fast, _ = ramp(0.0, 12e3, 4 * INFLATE_RATE)
    assert fast > band
