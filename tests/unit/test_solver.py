"""Planner core (jam_controller.solver): candidates, direction targets, pose targets, the
reference search, statuses and bounds.

Expected values come from independent computations: forward_kinematics on the plans,
pattern_geometry on every raw pattern, brentq on the model's bend angle, the exhaustive
search; never from numbers copied from the solver's output.
"""

import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq
from scipy.spatial.transform import Rotation

from jam_model import Mode, ModelError, OgdenParams, SegmentParams, forward_kinematics, limit_point, pattern_geometry
from jam_controller.solver import ChainSolver, PlanResult, Status, exhaustive_pose_search

PI = math.pi
OG = OgdenParams()
PMAX = 15e3
EIGHT = tuple(j * PI / 4 for j in range(8))
FOUR = tuple(j * PI / 2 for j in range(4))
OMNI = [SegmentParams(name="omni", fiber_angles=EIGHT)]
ARM = [SegmentParams(name="s0", fiber_angles=FOUR), SegmentParams(name="s1", fiber_angles=FOUR)]


def pat(q, *on):
    m = np.zeros(q, dtype=bool)
    m[list(on)] = True
    return m


def fk_tip(segments, patterns, pressures, base=None):
    return np.asarray(forward_kinematics(segments, [np.asarray(p, bool) for p in patterns],
                                         np.asarray(pressures, float), OG, base).tips)[-1]


def angle(u, v):
    u = np.asarray(u, float) / np.linalg.norm(u)
    v = np.asarray(v, float) / np.linalg.norm(v)
    return math.atan2(np.linalg.norm(np.cross(u, v)), float(np.dot(u, v)))


def circ(a, b):
    return abs((a - b + PI) % (2 * PI) - PI)


def bend_pressure(segment, pattern, theta):
    """Pressure giving bend angle theta for a pattern, by brentq on forward_kinematics."""
    f = lambda p: float(forward_kinematics([segment], [pattern], [p], OG).bend_angle[-1]) - theta
    return brentq(f, 0.0, PMAX, xtol=1e-9)


def check_plan(solver, result, segments):
    """Common invariants: bounds, finiteness, tip = forward kinematics of the plan."""
    assert isinstance(result, PlanResult)
    assert result.pressures.shape == (len(segments),)
    assert np.all(result.pressures >= 0.0) and np.all(result.pressures <= solver.pressure_max)
    assert len(result.patterns) == len(segments)
    for p, s in zip(result.patterns, segments):
        assert p.dtype == np.bool_ and p.shape == (s.n_fibers,)
    tip = fk_tip(segments, result.patterns, result.pressures, solver.base)
    assert np.abs(tip - result.tip).max() <= 1e-8
    assert math.isfinite(result.position_error) and math.isfinite(result.orientation_error)
    assert result.solve_time >= 0.0
    return tip


@pytest.fixture(scope="module")
def omni():
    return ChainSolver(OMNI, OG, PMAX)


@pytest.fixture(scope="module")
def arm():
    return ChainSolver(ARM, OG, PMAX)


# ----------------------------------------------------------------------------- candidates
@pytest.mark.parametrize("angles", [EIGHT, FOUR, (0.0, 0.4, 2.0, 3.5, 5.0)])
def test_candidate_classes_match_kinematics(angles):
    seg = SegmentParams(fiber_angles=angles)
    solver = ChainSolver([seg], OG, PMAX)
    cands = solver.candidates[0]
    q = len(angles)
    # independent grouping: every raw pattern by its forward-kinematics tips at three pressures
    groups = {}
    for bits in itertools.product((False, True), repeat=q):
        m = np.array(bits)
        tips = np.stack([fk_tip([seg], [m], [p]) for p in (3e3, 9e3, PMAX)])
        key = tuple(np.round(tips[:, :3, :].ravel(), 9))
        groups.setdefault(key, []).append(m)
    assert len(cands) == len(groups)
    for c in cands:
        rep = np.array(c.pattern)
        tips = np.stack([fk_tip([seg], [rep], [p]) for p in (3e3, 9e3, PMAX)])
        members = groups[tuple(np.round(tips[:, :3, :].ravel(), 9))]
        assert c.members == len(members)
        fewest = min(int(m.sum()) for m in members)
        assert c.n_jammed == fewest
        lexmin = min(tuple(np.flatnonzero(m)) for m in members if m.sum() == fewest)
        assert c.jammed == lexmin
        g = pattern_geometry(angles, rep)
        assert c.mode == g.mode
        if g.mode == Mode.BEND:
            assert circ(c.direction, g.direction) <= 1e-9
            assert abs(c.half_angle - g.half_angle) <= 1e-9


def test_locked_class_is_one_straight_candidate(omni):
    locked = [c for c in omni.candidates[0] if c.mode == Mode.LOCKED]
    assert len(locked) == 1
    assert locked[0].jammed == (0, 4)          # opposite fibers: fewest fibers, lexicographic first
    tip = fk_tip(OMNI, [np.array(locked[0].pattern)], [PMAX])
    assert np.allclose(tip[:3, :3], np.eye(3), atol=1e-12)
    assert tip[2, 3] == pytest.approx(OMNI[0].length, abs=1e-12)


def test_constructor_refuses_pressure_max_at_limit_point():
    _, p_lim = limit_point(OG, OMNI[0].inner_radius, OMNI[0].wall_thickness)
    with pytest.raises(ModelError, match="limit point"):
        ChainSolver(OMNI, OG, p_lim)
    with pytest.raises(ModelError):
        ChainSolver(OMNI, OG, -1.0)
    with pytest.raises(ModelError):
        ChainSolver([], OG, PMAX)
    with pytest.raises(ModelError):
        ChainSolver(OMNI, OG, PMAX, nominal_pressure=PMAX + 1.0)


# ----------------------------------------------------------------------------- direction targets
def test_direction_recovers_generating_plan(omni):
    rng = np.random.default_rng(7)
    for _ in range(25):
        j = int(rng.integers(8))
        p = float(rng.uniform(500.0, PMAX - 500.0))
        m = pat(8, j)
        target = fk_tip(OMNI, [m], [p])[:3, 2]
        r = omni.solve_direction(target * rng.uniform(0.1, 10.0))     # length does not matter
        tip = check_plan(omni, r, OMNI)
        assert r.status == Status.OK
        assert angle(tip[:3, 2], target) < 1e-6
        assert r.orientation_error == pytest.approx(angle(tip[:3, 2], target), abs=1e-9)
        assert r.position_error == 0.0
        # a single fiber is the unique cheapest way to bend toward a fiber
        assert np.array_equal(r.patterns[0], m)
        assert r.pressures[0] == pytest.approx(p, rel=1e-6)


def test_direction_any_reachable_plan_is_reached(omni):
    rng = np.random.default_rng(11)
    done = 0
    while done < 25:
        m = rng.random(8) < 0.35
        if pattern_geometry(EIGHT, m).mode != Mode.BEND:
            continue
        p = float(rng.uniform(300.0, PMAX))
        target = fk_tip(OMNI, [m], [p])[:3, 2]
        r = omni.solve_direction(target)
        tip = check_plan(omni, r, OMNI)
        assert angle(tip[:3, 2], target) < 1e-6
        assert r.status == Status.OK
        g, g_r = pattern_geometry(EIGHT, m), pattern_geometry(EIGHT, r.patterns[0])
        assert circ(g.direction, g_r.direction) < 1e-9        # same bend direction
        assert r.patterns[0].sum() <= m.sum()
        done += 1


def _class_directions(angles):
    dirs = set()
    for bits in itertools.product((False, True), repeat=len(angles)):
        g = pattern_geometry(angles, np.array(bits))
        if g.mode == Mode.BEND:
            dirs.add(round(g.direction % (2 * PI), 9))
    return sorted(dirs)


@pytest.mark.parametrize("phi_deg", [5.0, 17.0, 100.0, 200.0, 251.0, 359.0])
def test_direction_between_classes_picks_nearest(omni, phi_deg):
    phi, theta = math.radians(phi_deg), 0.8
    v = np.array([math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)])
    r = omni.solve_direction(v)
    tip = check_plan(omni, r, OMNI)
    dirs = _class_directions(EIGHT)
    nearest = min(dirs, key=lambda d: circ(d, phi))
    g = pattern_geometry(EIGHT, r.patterns[0])
    assert g.mode == Mode.BEND and circ(g.direction, nearest) < 1e-9
    # best possible in that bending plane: the angle out of the plane, asin(sin(theta) |sin(dphi)|)
    expected = math.asin(math.sin(theta) * abs(math.sin(circ(nearest, phi))))
    assert r.orientation_error == pytest.approx(expected, abs=1e-7)
    assert angle(tip[:3, 2], v) == pytest.approx(r.orientation_error, abs=1e-9)


def test_direction_ties_fewest_fibers_then_tightest_pair_then_lowest_pressure(omni):
    theta = 1.0
    seg = OMNI[0]
    # phi = 0: {0} (one fiber, delta 0) and {1, 7} (two fibers, delta 45 deg) both reach it
    v = [math.sin(theta), 0.0, math.cos(theta)]
    r = omni.solve_direction(v)
    assert tuple(np.flatnonzero(r.patterns[0])) == (0,)
    # phi = 11.25 deg, exactly between {0} (0 deg) and {0, 1} (22.5 deg): equal errors -> fewest fibers
    phi = PI / 16
    r = omni.solve_direction([math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)])
    assert tuple(np.flatnonzero(r.patterns[0])) == (0,)
    # phi = 22.5 deg: {0, 1} (delta 22.5) and {2, 7} (delta 67.5) both have two fibers and reach it exactly.
    # The tighter pair wins although {2, 7} needs less pressure: the paper's rule is least credible for
    # wide pairs (docs/planner.md). This used to expect the lowest pressure, i.e. {2, 7}.
    phi = PI / 8
    v = [math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)]
    p01 = bend_pressure(seg, pat(8, 0, 1), theta)
    p27 = bend_pressure(seg, pat(8, 2, 7), theta)
    assert p27 < p01                                   # the old rule's choice would have been {2, 7}
    for th in (theta, math.radians(30), math.radians(60), math.radians(90)):
        v = [math.sin(th) * math.cos(phi), math.sin(th) * math.sin(phi), math.cos(th)]
        r = omni.solve_direction(v)
        assert tuple(np.flatnonzero(r.patterns[0])) == (0, 1)
        assert r.pressures[0] == pytest.approx(bend_pressure(seg, pat(8, 0, 1), th), rel=1e-6)
        assert r.orientation_error < 1e-9


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(phi=st.sampled_from([j * PI / 8 for j in range(16)]) | st.floats(0.0, 2 * PI), theta=st.floats(0.05, 1.5))
def test_direction_equally_exact_plans_use_the_tightest_covering_arc(omni, phi, theta):
    # Among the patterns with the fewest fibers that point exactly along the vector's azimuth and reach its
    # bend angle below pressure_max, the plan's covering arc (brute force over arc starts) is the smallest.
    v = [math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)]
    r = omni.solve_direction(v)
    if r.orientation_error > 1e-9 or not r.patterns[0].any():
        return                                         # not an exact plan: rule 1 (smallest error) decides
    got = _covering_half_arc(EIGHT, r.patterns[0])
    n = int(r.patterns[0].sum())
    g_r = pattern_geometry(EIGHT, r.patterns[0])
    for bits in itertools.combinations(range(8), n):
        m = pat(8, *bits)
        g = pattern_geometry(EIGHT, m)
        if g.mode != Mode.BEND or circ(g.direction, g_r.direction) > 1e-9:
            continue
        if float(forward_kinematics([OMNI[0]], [m], [PMAX], OG).bend_angle[-1]) >= theta:     # reachable
            assert got <= _covering_half_arc(EIGHT, m) + 1e-9


def _covering_half_arc(angles, mask):
    sel = [a % (2 * PI) for a, on in zip(angles, mask) if on]
    return min(max((a - s0) % (2 * PI) for a in sel) for s0 in sel) / 2.0


def test_direction_straight_up_is_empty_zero(omni):
    for v in ([0, 0, 1], [0, 0, 3.5]):
        r = omni.solve_direction(v)
        assert r.status == Status.OK
        assert not r.patterns[0].any() and r.pressures[0] == 0.0
        assert r.orientation_error == pytest.approx(0.0, abs=1e-12)


def test_direction_beyond_pressure_max_is_clamped():
    pm = 4e3
    solver = ChainSolver(OMNI, OG, pm)
    v = [1.0, 0.0, 0.0]                       # 90 deg: far beyond what 4 kPa bends
    r = solver.solve_direction(v)
    tip = check_plan(solver, r, OMNI)
    assert r.status == Status.APPROXIMATE
    assert r.pressures[0] == pm
    assert r.orientation_error == pytest.approx(angle(tip[:3, 2], v), abs=1e-9)
    # nothing reaches it: the plan is the best of all raw patterns at the clamped pressure (a
    # wider taut pair bends more per kPa, so it can beat the nearest direction by a bit)
    best = min(angle(fk_tip(OMNI, [np.array(b)], [pm])[:3, 2], v)
               for b in itertools.product((False, True), repeat=8))
    assert r.orientation_error == pytest.approx(best, abs=1e-7)
    assert r.orientation_error < PI / 2 - float(forward_kinematics(OMNI, [pat(8, 0)], [pm], OG).bend_angle[-1])


def test_direction_nominal_pressure(omni):
    v = [math.cos(0.3), math.sin(0.3), 0.0]
    r = omni.solve_direction(v, use_nominal_pressure=True)
    check_plan(omni, r, OMNI)
    assert r.pressures[0] == omni.nominal_pressure
    g = pattern_geometry(EIGHT, r.patterns[0])
    assert circ(g.direction, PI / 8) < 1e-9           # nearest class direction to 0.3 rad
    assert r.orientation_error < PI / 8


def test_direction_chain_first_segment_then_next_when_clamped():
    solver = ChainSolver(ARM, OG, PMAX)
    t = fk_tip(ARM[:1], [pat(4, 1)], [6e3])[:3, 2]     # reachable by the first segment alone
    r = solver.solve_direction(t)
    tip = check_plan(solver, r, ARM)
    assert r.status == Status.OK and angle(tip[:3, 2], t) < 1e-6
    assert not r.patterns[1].any() and r.pressures[1] == 0.0
    low = ChainSolver(ARM, OG, 4e3)                   # first segment clamps: the second one helps
    v = [1.0, 0.0, 0.2]
    r = low.solve_direction(v)
    tip = check_plan(low, r, ARM)
    assert r.pressures[0] == 4e3 and r.pressures[1] > 0.0
    r1 = ChainSolver(ARM[:1], OG, 4e3).solve_direction(v)
    assert r.orientation_error < r1.orientation_error
    assert r.orientation_error == pytest.approx(angle(tip[:3, 2], v), abs=1e-9)


def test_direction_with_base_and_verify():
    base = np.eye(4)
    base[:3, :3] = Rotation.from_euler("xyz", [0.3, -0.2, 1.0]).as_matrix()
    base[:3, 3] = [0.1, 0.2, 0.3]
    solver = ChainSolver(OMNI, OG, PMAX, base=base)
    t_local = fk_tip(OMNI, [pat(8, 3)], [7e3])[:3, 2]
    v = base[:3, :3] @ t_local
    for verify in (False, True):
        r = solver.solve_direction(v, verify=verify)
        tip = check_plan(solver, r, OMNI)
        assert angle(tip[:3, 2], v) < 1e-6 and np.array_equal(r.patterns[0], pat(8, 3))


@pytest.mark.parametrize("bad", [[math.nan, 0, 1], [0, math.inf, 1], [0, 0, 0], [1e-300, 0, 0], [1, 2], "up", None])
def test_direction_invalid(omni, bad):
    r = omni.solve_direction(bad)
    assert r.status == Status.INVALID and r.message
    assert not any(p.any() for p in r.patterns) and np.all(r.pressures == 0.0)


# ----------------------------------------------------------------------------- pose targets
def random_plans(segments, rng, n):
    out = []
    while len(out) < n:
        pats = [rng.random(s.n_fibers) < 0.4 for s in segments]
        if all(pattern_geometry(s.fiber_angles, p).mode == Mode.LOCKED for s, p in zip(segments, pats)):
            continue
        out.append((pats, rng.uniform(0.0, PMAX, len(segments))))
    return out


def test_pose_recovers_reachable_targets(arm):
    rng = np.random.default_rng(3)
    for pats, P in random_plans(ARM, rng, 12):
        target = fk_tip(ARM, pats, P)[:3, 3]
        r = arm.solve_pose(target)
        tip = check_plan(arm, r, ARM)
        err = float(np.linalg.norm(tip[:3, 3] - target))
        assert err <= 1e-4
        assert r.position_error == pytest.approx(err, abs=1e-12)
        assert r.status == Status.OK
        assert r.n_jammed <= sum(int(p.sum()) for p in pats), (r.n_jammed, [p.astype(int).tolist() for p in pats])


def test_pose_with_orientation_recovers_plan(arm):
    rng = np.random.default_rng(5)
    for pats, P in random_plans(ARM, rng, 4):
        T = fk_tip(ARM, pats, P)
        q = Rotation.from_matrix(T[:3, :3]).as_quat()
        r = arm.solve_pose(T[:3, 3], q, orientation_weight=0.05)
        tip = check_plan(arm, r, ARM)
        assert np.linalg.norm(tip[:3, 3] - T[:3, 3]) <= 1e-4
        oe = Rotation.from_matrix(T[:3, :3].T @ tip[:3, :3]).magnitude()
        assert oe <= 1e-4 and r.orientation_error == pytest.approx(oe, abs=1e-7)
        assert r.status == Status.OK


def test_pose_never_worse_than_exhaustive(arm):
    rng = np.random.default_rng(21)
    targets = [fk_tip(ARM, *random_plans(ARM, rng, 1)[0])[:3, 3]]
    targets += [rng.uniform([-0.2, -0.2, -0.05], [0.2, 0.2, 0.25]) for _ in range(3)]
    assert_never_worse_than_exhaustive(arm, ARM, targets, pressures_per_segment=200)


def assert_never_worse_than_exhaustive(solver, segments, targets, pressures_per_segment):
    """Within 1 % or 0.1 mm of the exhaustive reference search, target by target."""
    for t in targets:
        r = solver.solve_pose(t)
        e = exhaustive_pose_search(segments, OG, PMAX, t, pressures_per_segment=pressures_per_segment)
        check_plan(solver, r, segments)
        check_plan(solver, e, segments)
        assert r.position_error <= e.position_error + max(0.01 * e.position_error, 1e-4)


def test_pose_three_segments_small_grid():
    segs = [SegmentParams(name=f"t{i}", fiber_angles=FOUR, length=0.08) for i in range(3)]
    solver = ChainSolver(segs, OG, PMAX, grid_points=6)
    pats, P = [pat(4, 1), pat(4), pat(4, 2, 3)], np.array([9e3, 4e3, 12e3])
    t = fk_tip(segs, pats, P)[:3, 3]
    r = solver.solve_pose(t)
    tip = check_plan(solver, r, segs)
    assert np.linalg.norm(tip[:3, 3] - t) <= 1e-4 and r.status == Status.OK


def test_exhaustive_reference_itself(arm):
    rng = np.random.default_rng(8)
    pats, P = random_plans(ARM, rng, 1)[0]
    t = fk_tip(ARM, pats, P)[:3, 3]
    e = exhaustive_pose_search(ARM, OG, PMAX, t, pressures_per_segment=60)
    tip = check_plan(arm, e, ARM)
    assert e.position_error == pytest.approx(float(np.linalg.norm(tip[:3, 3] - t)), abs=1e-12)
    assert e.position_error <= 1e-6 and e.status == Status.OK
    coarse = exhaustive_pose_search(ARM, OG, PMAX, t, pressures_per_segment=60, polish=False)
    assert coarse.position_error >= e.position_error - 1e-12


def test_pose_far_target_is_unreachable_with_honest_error(arm):
    t = np.array([0.6, 0.2, 0.1])
    r = arm.solve_pose(t)
    tip = check_plan(arm, r, ARM)
    assert r.status == Status.UNREACHABLE
    assert r.position_error == pytest.approx(float(np.linalg.norm(tip[:3, 3] - t)), abs=1e-12)
    reach = sum(float(forward_kinematics([s], [pat(4)], [PMAX], OG).arc_length[-1]) for s in ARM)
    assert r.position_error >= np.linalg.norm(t) - reach - 1e-9
    e = exhaustive_pose_search(ARM, OG, PMAX, t, pressures_per_segment=80)
    assert e.status == Status.UNREACHABLE
    assert r.position_error <= e.position_error + 1e-4


@pytest.mark.parametrize("position,orientation,weight", [
    ([math.nan, 0, 0.1], None, 0.0),
    ([0, math.inf, 0.1], None, 0.0),
    ([0, 0], None, 0.0),
    ([0, 0, 0.1], [0, 0, 0, 0], 1.0),
    ([0, 0, 0.1], [0, math.nan, 0, 1], 1.0),
    ([0, 0, 0.1], [0, 0, 1], 1.0),
    ([0, 0, 0.1], None, -1.0),
    ([0, 0, 0.1], None, math.nan),
])
def test_pose_invalid(arm, position, orientation, weight):
    r = arm.solve_pose(position, orientation, orientation_weight=weight)
    assert r.status == Status.INVALID and r.message
    assert not any(p.any() for p in r.patterns) and np.all(r.pressures == 0.0)
    e = exhaustive_pose_search(ARM, OG, PMAX, position, orientation, orientation_weight=weight,
                               pressures_per_segment=10)
    assert e.status == Status.INVALID


def test_pose_budgets_are_reported(arm):
    t = np.array([0.05, -0.03, 0.16])
    r = arm.solve_pose(t, max_candidates=1)
    check_plan(arm, r, ARM)
    assert r.candidates == 1
    full = arm.solve_pose(t)
    assert full.position_error <= r.position_error + 1e-12
    r = arm.solve_pose(t, max_time=1e-6)
    check_plan(arm, r, ARM)
    assert r.candidates >= 1
    assert arm.solve_pose(t, max_candidates=0).status == Status.INVALID
    assert arm.solve_pose(t, max_time=-1.0).status == Status.INVALID


def test_solve_pressures_keeps_patterns(arm):
    pats, P = [pat(4, 0), pat(4, 1, 2)], np.array([6e3, 11e3])
    t = fk_tip(ARM, pats, P)[:3, 3]
    r = arm.solve_pressures(pats, t)
    tip = check_plan(arm, r, ARM)
    assert all(np.array_equal(a, b) for a, b in zip(r.patterns, pats))
    assert np.linalg.norm(tip[:3, 3] - t) <= 1e-6 and r.status == Status.OK
    # a target off that surface: best pressures for these patterns, warm-started
    t2 = t + [0.004, -0.003, 0.002]
    r2 = arm.solve_pressures(pats, t2, initial_pressures=P)
    check_plan(arm, r2, ARM)
    grid = np.linspace(0.0, PMAX, 61)
    PP = np.stack(np.meshgrid(grid, grid, indexing="ij"), -1).reshape(-1, 2)
    tips = np.asarray(forward_kinematics(ARM, pats, PP, OG).tips)[:, -1, :3, 3]
    assert r2.position_error <= np.linalg.norm(tips - t2, axis=1).min() + 1e-12
    assert arm.solve_pressures([pat(4, 0)], t).status == Status.INVALID
    assert arm.solve_pressures([pat(3, 0), pat(4)], t).status == Status.INVALID


# ----------------------------------------------------------------------------- properties
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(x=st.floats(-0.3, 0.3), y=st.floats(-0.3, 0.3), z=st.floats(-0.15, 0.4),
       rot=st.one_of(st.none(), st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1),
                                           st.floats(0.05, 1))),
       weight=st.sampled_from([0.0, 0.02, 0.1]))
def test_pose_property_finite_bounded_honest(arm, x, y, z, rot, weight):
    r = arm.solve_pose([x, y, z], rot, orientation_weight=weight if rot is not None else 0.0)
    assert r.status != Status.INVALID
    tip = check_plan(arm, r, ARM)
    assert r.position_error == pytest.approx(float(np.linalg.norm(tip[:3, 3] - [x, y, z])), abs=1e-9)
    if rot is not None:
        Rt = Rotation.from_quat(np.array(rot) / np.linalg.norm(rot)).as_matrix()
        oe = Rotation.from_matrix(Rt.T @ tip[:3, :3]).magnitude()
        assert r.orientation_error == pytest.approx(oe, abs=1e-7)
    if r.status == Status.OK:
        assert r.position_error <= arm.position_tolerance


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(v=st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)).filter(
    lambda t: np.linalg.norm(t) > 1e-3), nominal=st.booleans())
def test_direction_property_finite_bounded_honest(omni, v, nominal):
    r = omni.solve_direction(v, use_nominal_pressure=nominal)
    assert r.status in (Status.OK, Status.APPROXIMATE)
    tip = check_plan(omni, r, OMNI)
    if not nominal:
        assert r.orientation_error == pytest.approx(angle(tip[:3, 2], v), abs=1e-7)
        # never worse than doing nothing (straight up)
        assert r.orientation_error <= angle([0, 0, 1], v) + 1e-9


def test_nominal_pressure_ties_prefer_the_tightest_taut_pair():
    """At 67.5 deg both {f1, f2} (half-angle 22.5 deg) and {f0, f3} (67.5 deg) bend that way with
    two fibers; the tighter pair is chosen, although the wider one bends more at that pressure
    (so the rule is not "bend the most")."""
    solver = ChainSolver(OMNI, OG, PMAX, nominal_pressure=10e3)
    phi = math.radians(67.5)
    result = solver.solve_direction([math.cos(phi), math.sin(phi), 0.0], use_nominal_pressure=True)
    assert np.flatnonzero(result.patterns[0]).tolist() == [1, 2]
    assert result.pressures[0] == 10e3
    tight = float(forward_kinematics(OMNI, [pat(8, 1, 2)], [10e3], OG).bend_angle[-1])
    wide = float(forward_kinematics(OMNI, [pat(8, 0, 3)], [10e3], OG).bend_angle[-1])
    assert wide > tight > 0.0
    g_tight, g_wide = pattern_geometry(EIGHT, pat(8, 1, 2)), pattern_geometry(EIGHT, pat(8, 0, 3))
    assert circ(g_tight.direction, g_wide.direction) < 1e-9 and g_tight.half_angle < g_wide.half_angle


# ----------------------------------------------------------------------------- bad arguments
# Bad budgets and grid sizes are the caller's mistake, not the solver's: an INVALID result with
# the reason, never an exception (the node must not die on a request).
BAD_BUDGETS = [
    {"max_time": "0.05"}, {"max_time": True}, {"max_time": [0.05]}, {"max_time": math.nan},
    {"max_time": 0.0}, {"max_time": -1.0}, {"max_time": complex(1, 0)},
    {"max_candidates": 0}, {"max_candidates": 2.5}, {"max_candidates": "3"}, {"max_candidates": True},
    {"max_candidates": -4},
    {"grid_points": 0}, {"grid_points": 1}, {"grid_points": 2.5}, {"grid_points": "16"},
    {"grid_points": True}, {"grid_points": -3},
]


def assert_invalid_with_reason(r, word):
    assert r.status == Status.INVALID
    assert word in r.message
    assert not any(p.any() for p in r.patterns) and np.all(r.pressures == 0.0)
    assert r.position_error == math.inf and r.orientation_error == math.inf


@pytest.mark.parametrize("kwargs", BAD_BUDGETS, ids=lambda k: f"{next(iter(k))}={next(iter(k.values()))!r}")
def test_pose_bad_budget_or_grid_is_invalid_not_an_exception(arm, kwargs):
    r = arm.solve_pose([0.02, 0.01, 0.17], **kwargs)
    assert_invalid_with_reason(r, next(iter(kwargs)))


@pytest.mark.parametrize("grid", [0, 1, 2.5, "16", True, -3, [16]])
def test_solve_pressures_bad_grid_is_invalid_not_an_exception(arm, grid):
    pats = [pat(4, 0), pat(4, 1, 2)]
    r = arm.solve_pressures(pats, [0.02, 0.01, 0.17], grid_points=grid)
    assert_invalid_with_reason(r, "grid_points")


@pytest.mark.parametrize("bad", [[math.nan, 0.0], [1e3], "x", [0.0, -1.0, 2.0]])
def test_solve_pressures_bad_initial_pressures_is_invalid(arm, bad):
    r = arm.solve_pressures([pat(4, 0), pat(4, 1, 2)], [0.02, 0.01, 0.17], initial_pressures=bad)
    assert_invalid_with_reason(r, "initial_pressures")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(value=st.one_of(st.none(), st.booleans(), st.integers(-5, 40), st.floats(allow_nan=True, allow_infinity=True),
                       st.text(max_size=4), st.lists(st.floats(-1, 1), max_size=3)),
       name=st.sampled_from(["max_time", "max_candidates", "grid_points"]))
def test_pose_any_budget_value_gives_a_plan_or_invalid_never_raises(arm, value, name):
    r = arm.solve_pose([0.02, 0.01, 0.17], **{name: value})
    if r.status == Status.INVALID:
        assert name in r.message
    else:
        check_plan(arm, r, ARM)


# ----------------------------------------------------------------------------- long chains
def even(q):
    return tuple(j * 2 * PI / q for j in range(q))


def chain_of(n, q, length=0.1):
    return [SegmentParams(name=f"c{i}", fiber_angles=even(q), length=length) for i in range(n)]


@pytest.fixture(scope="module")
def trunk():
    """Three segments of four fibers: short enough for the exhaustive reference on a coarse grid."""
    segs = chain_of(3, 4, length=0.08)
    return segs, ChainSolver(segs, OG, PMAX)


@pytest.mark.parametrize("n,q", [(3, 8), (4, 4), (2, 16), (4, 8)])
def test_long_chains_are_solved_not_refused_and_reach_known_plans(n, q):
    segs = chain_of(n, q)
    solver = ChainSolver(segs, OG, PMAX)
    rng = np.random.default_rng(100 + 10 * n + q)
    for pats, P in random_plans(segs, rng, 4):
        target = fk_tip(segs, pats, P)[:3, 3]
        r = solver.solve_pose(target)
        tip = check_plan(solver, r, segs)
        assert r.status == Status.OK, r.message
        assert r.stats["method"] == "split"
        assert float(np.linalg.norm(tip[:3, 3] - target)) <= 1e-6
        assert r.position_error == pytest.approx(float(np.linalg.norm(tip[:3, 3] - target)), abs=1e-12)


def test_split_search_never_worse_than_exhaustive_on_three_segments(trunk):
    segs, solver = trunk
    rng = np.random.default_rng(31)
    targets = [fk_tip(segs, *random_plans(segs, rng, 1)[0])[:3, 3]]
    targets += [rng.uniform([-0.2, -0.2, -0.05], [0.2, 0.2, 0.3]) for _ in range(2)] + [np.array([0.0, 0.5, 0.1])]
    assert_never_worse_than_exhaustive(solver, segs, targets, pressures_per_segment=12)


def test_split_and_bound_search_agree_on_three_segments(trunk):
    """The bound search (a proof up to its Lipschitz margin) on a small grid against the split search."""
    segs, solver = trunk
    rng = np.random.default_rng(32)
    for t in [rng.uniform([-0.15, -0.15, 0.0], [0.15, 0.15, 0.25]) for _ in range(3)]:
        s = solver.solve_pose(t, method="split")
        b = solver.solve_pose(t, method="bound", grid_points=6)
        assert s.stats["method"] == "split" and b.stats["method"] == "bound"
        assert s.position_error <= b.position_error + max(0.01 * b.position_error, 1e-4)


def test_split_search_with_orientation_recovers_plan(trunk):
    segs, solver = trunk
    rng = np.random.default_rng(33)
    for pats, P in random_plans(segs, rng, 3):
        T = fk_tip(segs, pats, P)
        r = solver.solve_pose(T[:3, 3], Rotation.from_matrix(T[:3, :3]).as_quat(), orientation_weight=0.05)
        tip = check_plan(solver, r, segs)
        assert np.linalg.norm(tip[:3, 3] - T[:3, 3]) <= 1e-4
        assert Rotation.from_matrix(T[:3, :3].T @ tip[:3, :3]).magnitude() <= 1e-3


def test_split_search_budgets_bound_the_work_and_are_reported(trunk):
    segs, solver = trunk
    t = np.array([0.0, 0.5, 0.1])                  # unreachable: every round is tried
    full = solver.solve_pose(t)
    r = solver.solve_pose(t, max_candidates=1)
    check_plan(solver, r, segs)
    assert r.candidates == 1 and r.stats["polished"] == 1
    assert r.stats["budget_exhausted"] and "max_candidates" in r.message
    assert full.position_error <= r.position_error + 1e-12
    r = solver.solve_pose(t, max_time=1e-6)
    check_plan(solver, r, segs)
    assert r.candidates >= 1 and r.stats["budget_exhausted"] and "max_time" in r.message


def test_pose_method_is_checked(arm, trunk):
    assert_invalid_with_reason(arm.solve_pose([0.02, 0.01, 0.17], method="fast"), "method")
    assert_invalid_with_reason(arm.solve_pose([0.02, 0.01, 0.17], method=None), "method")
    segs, solver = trunk
    assert_invalid_with_reason(solver.solve_pose([0.02, 0.01, 0.17], method="bound", grid_points=40), "grid_points")
    assert arm.solve_pose([0.02, 0.01, 0.17]).stats["method"] == "bound"
    assert arm.solve_pose([0.02, 0.01, 0.17], method="split").status != Status.INVALID


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(x=st.floats(-0.3, 0.3), y=st.floats(-0.3, 0.3), z=st.floats(-0.15, 0.35))
def test_split_search_property_finite_bounded_honest(trunk, x, y, z):
    segs, solver = trunk
    r = solver.solve_pose([x, y, z])
    assert r.status != Status.INVALID
    tip = check_plan(solver, r, segs)
    assert r.position_error == pytest.approx(float(np.linalg.norm(tip[:3, 3] - [x, y, z])), abs=1e-9)


def test_an_absurdly_far_pose_is_refused_by_a_range_check_not_an_internal_error():
    """Found by the reliability fuzz: a 1e308 m target overflowed inside the search (ValueError, caught
    as an 'internal error'); it is refused up front with the limit."""
    from jam_controller.plan_status import Status
    from jam_controller.solver import ChainSolver
    from jam_model.params import SegmentParams

    solver = ChainSolver([SegmentParams(name="seg0", fiber_angles=tuple(k * math.pi / 4 for k in range(8)))])
    for far in ([1e308, 0.0, 0.1], [0.0, -2e3, 0.0]):
        r = solver.solve_pose(far)
        assert r.status == Status.INVALID and "within 1000 m" in r.message, r.message
    assert solver.solve_pose([0.0, 0.0, 0.13]).status in (Status.OK, Status.APPROXIMATE)
