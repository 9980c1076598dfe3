"""Direction rule, curvature, arc transforms and chains (Note S3 + model.md conventions)."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from jam_model import (ChainPose, Mode, ModelError, OgdenParams, SegmentParams, arc_transform, bend_direction,
                       classify_patterns, curvature_and_arc_length, forward_kinematics, pattern_geometry,
                       segment_state, stretch_from_pressure)

PI = math.pi
EIGHT = tuple(j * PI / 4 for j in range(8))
OG = OgdenParams()


def pat(q, *on):
    m = np.zeros(q, dtype=bool)
    m[list(on)] = True
    return m


def ang_close(a, b, tol=1e-12):
    return abs((a - b + PI) % (2 * PI) - PI) <= tol


# ----------------------------------------------------------------------------- direction rule
def test_no_fiber_jammed_extends():
    g = pattern_geometry(EIGHT, pat(8))
    assert g.mode == Mode.EXTEND and g.direction == 0.0 and g.half_angle == 0.0
    assert bend_direction(EIGHT, pat(8)) is None


@pytest.mark.parametrize("j", range(8))
def test_single_fiber_bends_toward_it(j):
    g = pattern_geometry(EIGHT, pat(8, j))
    assert g.mode == Mode.BEND and g.half_angle == 0.0
    assert ang_close(g.direction, EIGHT[j])
    assert -PI <= g.direction < PI


def test_paper_example_pi_over_2_and_pi():
    angles = (PI / 2, PI)
    g = pattern_geometry(angles, [True, True])
    assert g.mode == Mode.BEND
    assert ang_close(g.direction, 3 * PI / 4)
    assert g.half_angle == pytest.approx(PI / 4, abs=1e-15)


def test_covering_arc_not_circular_mean():
    # {0, pi/4, 3pi/4}: taut fibers at 0 and 3pi/4 force 67.5 deg (circular mean ~54.7 deg)
    g = pattern_geometry(EIGHT, pat(8, 0, 1, 3))
    assert g.mode == Mode.BEND
    assert math.degrees(g.direction) == pytest.approx(67.5, abs=1e-12)
    assert math.degrees(g.half_angle) == pytest.approx(67.5, abs=1e-12)
    circ = math.degrees(math.atan2(sum(math.sin(EIGHT[k]) for k in (0, 1, 3)),
                                   sum(math.cos(EIGHT[k]) for k in (0, 1, 3))))
    assert circ == pytest.approx(54.7, abs=0.1)


def test_wraparound_arc():
    # fibers at 0 and 3pi/2: the short arc is [3pi/2, 2pi], midpoint 7pi/4 = -pi/4
    g = pattern_geometry((0.0, 3 * PI / 2), [True, True])
    assert g.mode == Mode.BEND and ang_close(g.direction, -PI / 4)
    g = pattern_geometry(EIGHT, pat(8, 7, 0, 1))
    assert g.mode == Mode.BEND and ang_close(g.direction, 0.0) and g.half_angle == pytest.approx(PI / 4)


@pytest.mark.parametrize("on", [(0, 4), (1, 5), (2, 6), (3, 7), tuple(range(8)), (0, 3, 5), (0, 2, 4),
                                (1, 3, 5, 7), (0, 1, 4), (0, 2, 5)])
def test_locked_patterns(on):
    g = pattern_geometry(EIGHT, pat(8, *on))
    assert g.mode == Mode.LOCKED and g.direction == 0.0 and g.half_angle == 0.0
    assert bend_direction(EIGHT, pat(8, *on)) is None


def test_three_at_120_degrees_locked_with_rounding():
    angles = tuple(k * 2 * PI / 3 for k in range(3))
    assert pattern_geometry(angles, [True] * 3).mode == Mode.LOCKED
    # symmetric sets built from rounded sums (~1e-16 off pi) are still LOCKED
    a = 0.1 + 0.2
    angles = (a, a + PI * (1 - 1e-16))
    assert pattern_geometry(angles, [True, True]).mode == Mode.LOCKED
    assert pattern_geometry((-PI / 2, PI / 2), [True, True]).mode == Mode.LOCKED


def test_lock_tolerance_edges():
    eps = 1e-6
    g = pattern_geometry((0.0, PI - eps), [True, True])
    assert g.mode == Mode.BEND and g.half_angle == pytest.approx((PI - eps) / 2)
    assert pattern_geometry((0.0, PI - 1e-12), [True, True]).mode == Mode.LOCKED
    assert pattern_geometry((0.0, PI + 1e-12), [True, True]).mode == Mode.LOCKED


def test_classify_patterns_matches_scalar_rule_all_256():
    codes = np.arange(256)
    masks = ((codes[:, None] >> np.arange(8)) & 1).astype(bool)
    mode, phi, delta = classify_patterns(EIGHT, masks)
    for m, row in enumerate(masks):
        g = pattern_geometry(EIGHT, row)
        assert mode[m] == g.mode
        assert ang_close(phi[m], g.direction, 1e-12) and delta[m] == pytest.approx(g.half_angle, abs=1e-12)


@pytest.mark.parametrize("q", [3, 11, 20])
def test_classify_patterns_random_layouts(q):
    rng = np.random.default_rng(q)
    angles = tuple(rng.uniform(-3 * PI, 3 * PI, q))
    masks = rng.random((400, q)) < rng.uniform(0.05, 0.6)
    mode, phi, delta = classify_patterns(angles, masks.reshape(20, 20, q))
    assert mode.shape == (20, 20)
    for m, row in zip(mode.ravel(), masks):
        g = pattern_geometry(angles, row)
        assert m == g.mode


def brute_force_direction(angles, mask):
    """Independent check: the covering arc is the smallest arc [start, start + w] that contains
    all jammed angles, trying every jammed fiber as start."""
    sel = [a % (2 * PI) for a, m in zip(angles, mask) if m]
    best = None
    for s0 in sel:
        w = max((a - s0) % (2 * PI) for a in sel)
        if best is None or w < best[0]:
            best = (w, s0)
    return best


def test_direction_rule_against_brute_force():
    rng = np.random.default_rng(7)
    for _ in range(300):
        q = rng.integers(1, 10)
        angles = tuple(rng.uniform(0, 2 * PI, q))
        mask = rng.random(q) < 0.5
        if not mask.any():
            continue
        w, s0 = brute_force_direction(angles, mask)
        g = pattern_geometry(angles, mask)
        if w >= PI - 1e-9:
            assert g.mode == Mode.LOCKED
        else:
            assert g.mode == Mode.BEND
            assert ang_close(g.direction, s0 + w / 2, 1e-12)
            assert g.half_angle == pytest.approx(w / 2, abs=1e-12)


def test_pattern_validation():
    with pytest.raises(ModelError, match="one entry per fiber"):
        pattern_geometry(EIGHT, [True] * 7)
    with pytest.raises(ModelError):
        pattern_geometry(EIGHT, np.full(8, 0.5))
    with pytest.raises(ModelError):
        pattern_geometry(EIGHT, np.zeros((2, 8), bool))
    with pytest.raises(ModelError, match="distinct"):
        pattern_geometry((0.0, 2 * PI), [True, False])
    with pytest.raises(ModelError):
        pattern_geometry((0.0, math.nan), [True, False])
    with pytest.raises(ModelError):
        classify_patterns(EIGHT, np.zeros((5, 9), bool))
    assert pattern_geometry(EIGHT, [1, 0, 0, 0, 0, 0, 0, 0]).mode == Mode.BEND   # 0/1 ints accepted


# ----------------------------------------------------------------------------- curvature
def test_single_fiber_gives_eq29():
    lam = np.linspace(1.0, 4.3, 50)
    r, L = 12.5e-3, 0.12
    k, s = curvature_and_arc_length(lam, Mode.BEND, 0.0, L, r)
    np.testing.assert_allclose(k, (lam - 1) / (r * (lam + 1)), rtol=1e-14)
    np.testing.assert_allclose(s, L * (lam + 1) / 2, rtol=1e-14)
    np.testing.assert_allclose(k * s, L * (lam - 1) / (2 * r), rtol=1e-14)


def test_taut_pair_keeps_length_and_outer_generator_stretches():
    lam = np.linspace(1.0, 4.3, 30)[:, None]
    delta = np.linspace(0, 1.5, 7)[None, :]
    r, L = 12.5e-3, 0.12
    k, s = curvature_and_arc_length(lam, Mode.BEND, delta, L, r)
    np.testing.assert_allclose(s * (1 - k * r * np.cos(delta)), L, rtol=1e-13)   # taut fibers inextensible
    np.testing.assert_allclose(s * (1 + k * r), np.broadcast_to(lam * L, s.shape), rtol=1e-13)  # free side
    assert np.all(np.diff(k, axis=1) >= -1e-15)   # wider taut pair bends more at the same stretch


def test_extend_and_locked():
    k, s = curvature_and_arc_length(2.0, Mode.EXTEND, 0.0, 0.1, 0.01)
    assert k == 0.0 and s == pytest.approx(0.2)
    k, s = curvature_and_arc_length(2.0, Mode.LOCKED, 0.0, 0.1, 0.01)
    assert k == 0.0 and s == 0.1
    k, s = curvature_and_arc_length(1.0, Mode.BEND, 0.7, 0.1, 0.01)
    assert k == 0.0 and s == 0.1
    modes = np.array([0, 1, 2])
    k, s = curvature_and_arc_length(np.array([1.5, 1.5, 1.5]), modes, 0.0, 0.1, 0.01)
    assert k[0] == 0 and k[2] == 0 and k[1] > 0


@pytest.mark.parametrize("args", [(0.99, 1, 0.0, 0.1, 0.01), (1.5, 3, 0.0, 0.1, 0.01), (1.5, 1, PI / 2, 0.1, 0.01),
                                  (1.5, 1, -0.1, 0.1, 0.01), (1.5, 1, 0.0, 0.0, 0.01), (1.5, 1, 0.0, 0.1, -1.0),
                                  (math.nan, 1, 0.0, 0.1, 0.01), (1.5, 1.0, 0.0, 0.1, 0.01)])
def test_curvature_validation(args):
    with pytest.raises(ModelError):
        curvature_and_arc_length(*args)


# ----------------------------------------------------------------------------- transforms
def test_straight_transform_is_exact():
    T = arc_transform(0.0, 1.234, 0.12)
    expect = np.eye(4)
    expect[2, 3] = 0.12
    assert np.array_equal(T, expect)


def test_transform_matches_scipy_rotation_and_integrated_tip():
    rng = np.random.default_rng(11)
    for _ in range(40):
        k = rng.uniform(-50, 50) * (10.0 ** rng.integers(-6, 1))
        phi = rng.uniform(-PI, PI)
        s = rng.uniform(1e-3, 0.5)
        T = arc_transform(k, phi, s)
        Rref = Rotation.from_euler("ZYZ", [phi, k * s, -phi]).as_matrix()   # Rz(phi) Ry(th) Rz(-phi)
        np.testing.assert_allclose(T[:3, :3], Rref, atol=1e-13)
        # tip = integral of the tangent R(u) e_z over the arc
        tangent = lambda u, y: [math.sin(k * u) * math.cos(phi), math.sin(k * u) * math.sin(phi), math.cos(k * u)]
        sol = solve_ivp(tangent, (0, s), [0, 0, 0], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(T[:3, 3], sol.y[:, -1], atol=1e-11 * max(1.0, s))
        np.testing.assert_array_equal(T[3], [0, 0, 0, 1])


def test_transform_continuous_at_zero_curvature():
    T0 = arc_transform(0.0, 0.3, 0.2)
    for k in (1e-300, 1e-12, -1e-12, 1e-8):
        T = arc_transform(k, 0.3, 0.2)
        assert np.all(np.isfinite(T))
        np.testing.assert_allclose(T, T0, atol=1e-8 * 0.2 * 0.2 * 10 + 1e-17)


def test_transform_tip_formula():
    k, phi, s = 8.0, 0.7, 0.15
    th, rho = k * s, 1 / k
    T = arc_transform(k, phi, s)
    np.testing.assert_allclose(T[:3, 3], [rho * (1 - math.cos(th)) * math.cos(phi),
                                          rho * (1 - math.cos(th)) * math.sin(phi), rho * math.sin(th)], rtol=1e-14)


def test_transform_broadcasts():
    T = arc_transform(np.zeros((3, 1)), np.zeros((1, 4)), 0.1)
    assert T.shape == (3, 4, 4, 4)
    with pytest.raises(ModelError):
        arc_transform(1.0, 0.0, -0.1)
    with pytest.raises(ModelError):
        arc_transform(math.inf, 0.0, 0.1)


# ----------------------------------------------------------------------------- one segment
def test_segment_state_ninety_degrees_at_ten_kpa():
    seg = SegmentParams()
    st = segment_state(seg, OG, pat(8, 0), 10e3)
    assert st.mode == Mode.BEND
    assert math.degrees(st.bend_angle) == pytest.approx(90, abs=5)   # model.md: ~90 deg
    lam = stretch_from_pressure(10e3, OG, seg.inner_radius, seg.wall_thickness)
    assert st.stretch == lam
    assert st.bend_angle == pytest.approx(seg.length * (lam - 1) / (2 * seg.fiber_radius), rel=1e-14)
    assert st.pressure == 10e3 and st.name == "seg0"


def test_segment_state_modes():
    seg = SegmentParams()
    st = segment_state(seg, None, pat(8), 10e3)
    assert st.mode == Mode.EXTEND and st.curvature == 0 and st.arc_length == pytest.approx(st.stretch * seg.length)
    st = segment_state(seg, None, pat(8, 0, 4), 10e3)
    assert st.mode == Mode.LOCKED and st.arc_length == seg.length and st.bend_angle == 0
    with pytest.raises(ModelError, match="seg0"):
        segment_state(seg, None, pat(8), 1e6)
    with pytest.raises(ModelError):
        segment_state(seg, None, pat(8), math.nan)


# ----------------------------------------------------------------------------- chains
def two_segments():
    return [SegmentParams(name="a"), SegmentParams(name="b", length=0.08)]


def test_straight_chain_at_zero_pressure():
    segs = two_segments()
    for pats in ([pat(8), pat(8)], [pat(8, 0), pat(8, 2, 6)], [pat(8, 1, 2), pat(8, *range(8))]):
        cp = forward_kinematics(segs, pats, np.zeros(2))
        assert isinstance(cp, ChainPose)
        np.testing.assert_array_equal(cp.tips[0, :3, :3], np.eye(3))
        np.testing.assert_array_equal(cp.tips[1, :3, :3], np.eye(3))
        np.testing.assert_array_equal(cp.tips[0, :3, 3], [0, 0, 0.12])
        np.testing.assert_allclose(cp.tips[1, :3, 3], [0, 0, 0.20], rtol=1e-15)
        assert np.all(cp.curvature == 0) and np.all(cp.bend_angle == 0) and np.all(cp.stretch == 1)


def test_pure_extension_and_locked_chain():
    segs = two_segments()
    lam = stretch_from_pressure(8e3, OG, 11.3e-3, 1.2e-3)
    cp = forward_kinematics(segs, [pat(8), pat(8)], [8e3, 8e3])
    np.testing.assert_allclose(cp.tip[:3, 3], [0, 0, lam * 0.2], rtol=1e-14)
    cp = forward_kinematics(segs, [pat(8, 0, 4), pat(8, *range(8))], [8e3, 8e3])
    np.testing.assert_allclose(cp.tip[:3, 3], [0, 0, 0.2], rtol=1e-15)
    np.testing.assert_array_equal(cp.mode, [Mode.LOCKED, Mode.LOCKED])


def manual_chain(segs, pats, pressures, base=np.eye(4)):
    T = base.copy()
    out = []
    for sg, p, P in zip(segs, pats, pressures):
        st = segment_state(sg, OG, p, P)
        T = T @ arc_transform(st.curvature, st.direction, st.arc_length)
        out.append(T)
    return np.array(out)


def random_base(rng):
    B = np.eye(4)
    B[:3, :3] = Rotation.random(random_state=rng.integers(1 << 30)).as_matrix()
    B[:3, 3] = rng.normal(size=3)
    return B


def test_chain_equals_product_of_arc_transforms():
    rng = np.random.default_rng(5)
    segs = [SegmentParams(name=f"s{i}", fiber_angles=tuple(np.sort(rng.uniform(0, 2 * PI, q))),
                          length=rng.uniform(0.01, 0.3)) for i, q in enumerate([3, 8, 5, 12])]
    for _ in range(20):
        pats = [rng.random(sg.n_fibers) < 0.4 for sg in segs]
        P = rng.uniform(0, 25e3, len(segs))
        base = random_base(rng)
        cp = forward_kinematics(segs, pats, P, OG, base=base)
        np.testing.assert_allclose(cp.tips, manual_chain(segs, pats, P, base), atol=1e-14)


def test_batched_equals_single():
    rng = np.random.default_rng(9)
    segs = [SegmentParams(name="a"), SegmentParams(name="b", fiber_angles=(0.0, 2.0, 4.0), length=0.05)]
    pats = [rng.random((6, 8)) < 0.3, rng.random((6, 3)) < 0.3]
    P = rng.uniform(0, 20e3, (6, 2))
    cb = forward_kinematics(segs, pats, P, samples_per_segment=7)
    assert cb.tips.shape == (6, 2, 4, 4) and cb.centreline.shape == (6, 15, 3)
    for i in range(6):
        c1 = forward_kinematics(segs, [pats[0][i], pats[1][i]], P[i], samples_per_segment=7)
        for f in ("tips", "centreline", "stretch", "curvature", "direction", "bend_angle", "arc_length", "mode",
                  "half_angle"):
            np.testing.assert_allclose(getattr(cb, f)[i], getattr(c1, f), atol=1e-15, err_msg=f)


def test_broadcasting_of_batch_dims():
    segs = two_segments()
    pats = [np.zeros((4, 8), bool), np.eye(8, dtype=bool)[:4]]   # (4, 8)
    P = np.full((3, 1, 2), 5e3)                                    # (3, 1, 2)
    cp = forward_kinematics(segs, pats, P, samples_per_segment=3)
    assert cp.tips.shape == (3, 4, 2, 4, 4)
    assert cp.centreline.shape == (3, 4, 7, 3)
    assert cp.stretch.shape == cp.curvature.shape == cp.direction.shape == (3, 4, 2)
    assert cp.bend_angle.shape == cp.arc_length.shape == (3, 4, 2)
    base = np.broadcast_to(np.eye(4), (4, 4, 4))
    assert forward_kinematics(segs, pats, P, base=base).tips.shape == (3, 4, 2, 4, 4)


def test_centreline_consistency():
    rng = np.random.default_rng(2)
    segs = [SegmentParams(name=f"s{i}") for i in range(3)]
    pats = [pat(8, 0), pat(8, 2, 3), pat(8, 5)]
    base = random_base(rng)
    S = 400
    cp = forward_kinematics(segs, pats, [9e3, 11e3, 7e3], base=base, samples_per_segment=S)
    c = cp.centreline
    np.testing.assert_allclose(c[0], base[:3, 3], atol=1e-15)
    for i in range(3):
        np.testing.assert_allclose(c[(i + 1) * S], cp.tips[i, :3, 3], atol=1e-14)
        chord = np.linalg.norm(np.diff(c[i * S:(i + 1) * S + 1], axis=0), axis=1).sum()
        assert chord == pytest.approx(cp.arc_length[i], rel=1e-5)
    # tangent of the first segment at its base is the base z axis
    t0 = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
    assert np.dot(t0, base[:3, 2]) == pytest.approx(1.0, abs=1e-4)


def test_chain_tip_by_integrating_the_centreline_ode():
    # integrate dp/ds = R(s) e_z along the whole chain with scipy, segment by segment
    segs = [SegmentParams(name="a"), SegmentParams(name="b", fiber_angles=(0.3, 1.9, 4.0), length=0.07)]
    pats = [pat(8, 1, 2), pat(3, 1)]
    P = [12e3, 15e3]
    cp = forward_kinematics(segs, pats, P)
    R0 = np.eye(3)
    p0 = np.zeros(3)
    for i in range(2):
        k, phi, s = cp.curvature[i], cp.direction[i], cp.arc_length[i]
        axis = np.array([-math.sin(phi), math.cos(phi), 0.0])

        def rhs(u, y):
            Rl = Rotation.from_rotvec(axis * k * u).as_matrix()
            return R0 @ Rl @ np.array([0.0, 0.0, 1.0])
        sol = solve_ivp(rhs, (0, s), p0, rtol=1e-12, atol=1e-14)
        p0 = sol.y[:, -1]
        R0 = R0 @ Rotation.from_rotvec(axis * k * s).as_matrix()
        np.testing.assert_allclose(cp.tips[i, :3, 3], p0, atol=1e-11)
        np.testing.assert_allclose(cp.tips[i, :3, :3], R0, atol=1e-13)


def test_ten_segment_chain_orthonormal():
    rng = np.random.default_rng(4)
    segs = [SegmentParams(name=f"s{i}") for i in range(10)]
    pats = [rng.random((50, 8)) < 0.3 for _ in segs]
    P = rng.uniform(0, 30e3, (50, 10))
    cp = forward_kinematics(segs, pats, P)
    R = cp.tips[..., :3, :3]
    np.testing.assert_allclose(np.swapaxes(R, -1, -2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)


@pytest.mark.parametrize("L,r", [(1e-3, 1e-3), (10.0, 1e-3), (1e-3, 0.1), (10.0, 0.1)])
def test_extreme_segment_sizes(L, r):
    seg = SegmentParams(name="x", length=L, fiber_radius=r, inner_radius=r * 0.9, wall_thickness=r * 0.1)
    cp = forward_kinematics([seg, seg], [pat(8, 0), pat(8, 3)], [0.5 * 32e3 * 0 + 1e3, 2e3])
    assert np.all(np.isfinite(cp.tips)) and np.all(np.isfinite(cp.centreline))
    lam = stretch_from_pressure(1e3, OG, r * 0.9, r * 0.1)
    assert cp.bend_angle[0] == pytest.approx(L * (lam - 1) / (2 * r), rel=1e-13)


def test_forward_kinematics_validation():
    segs = two_segments()
    ok = [pat(8), pat(8)]
    with pytest.raises(ModelError, match="one entry per segment"):
        forward_kinematics(segs, [pat(8)], [0, 0])
    with pytest.raises(ModelError, match="patterns\\[1\\]"):
        forward_kinematics(segs, [pat(8), pat(7)], [0, 0])
    with pytest.raises(ModelError, match="pressures"):
        forward_kinematics(segs, ok, [0, 0, 0])
    with pytest.raises(ModelError, match="'b'"):
        forward_kinematics(segs, ok, [0, 1e6])
    with pytest.raises(ModelError, match="'a'"):
        forward_kinematics(segs, [np.zeros((3, 8), bool)] * 2, np.array([[-1.0, 0.0]] * 3))
    with pytest.raises(ModelError):
        forward_kinematics(segs, ok, [0, math.nan])
    with pytest.raises(ModelError):
        forward_kinematics(segs, np.zeros((2, 8), bool), [0, 0])
    with pytest.raises(ModelError):
        forward_kinematics([], [], [])
    with pytest.raises(ModelError):
        forward_kinematics(["seg"], [pat(8)], [0])
    with pytest.raises(ModelError):
        forward_kinematics(segs, ok, [0, 0], samples_per_segment=-1)
    with pytest.raises(ModelError):
        forward_kinematics(segs, ok, [0, 0], base=np.eye(3))
    with pytest.raises(ModelError):
        forward_kinematics(segs, ok, [0, 0], base=2 * np.eye(4))


def test_segment_params_validation():
    for kw in ({"length": 0.0}, {"length": -1.0}, {"inner_radius": 0}, {"wall_thickness": math.nan},
               {"fiber_radius": -1e-3}, {"fiber_angles": (0.0, 0.0)}, {"fiber_angles": (0.0, math.inf)},
               {"name": ""}, {"length": True}):
        with pytest.raises(ModelError):
            SegmentParams(**kw)
    assert SegmentParams(fiber_angles=[0, 1]).fiber_angles == (0.0, 1.0)   # hashable tuple
    hash(SegmentParams())


def test_segment_without_fibers_extends():
    seg = SegmentParams(name="plain", fiber_angles=())
    cp = forward_kinematics([seg], [np.zeros(0, bool)], [5e3])
    assert cp.mode[0] == Mode.EXTEND
    cp = forward_kinematics([seg], [np.zeros((4, 0), bool)], np.full((4, 1), 5e3))
    assert np.all(cp.mode == Mode.EXTEND)


def test_zero_samples_gives_base_point_only():
    segs = two_segments()
    cp = forward_kinematics(segs, [pat(8, 0), pat(8, 3)], [1e4, 1e4], samples_per_segment=0)
    assert cp.centreline.shape == (1, 3) and np.all(cp.centreline == 0)
    full = forward_kinematics(segs, [pat(8, 0), pat(8, 3)], [1e4, 1e4])
    np.testing.assert_array_equal(cp.tips, full.tips)
    cb = forward_kinematics(segs, [np.eye(8, dtype=bool)[:3]] * 2, np.full((3, 2), 1e4), samples_per_segment=0)
    assert cb.centreline.shape == (3, 1, 3) and cb.tips.shape == (3, 2, 4, 4)


def test_large_batches_are_chunked_consistently():
    from jam_model.kinematics import CHUNK
    rng = np.random.default_rng(12)
    segs = [SegmentParams(name="a"), SegmentParams(name="b", fiber_angles=(0.0, 2.0, 4.0), length=0.05)]
    n = 2 * CHUNK + 123
    pats = [rng.random((n, 8)) < 0.3, rng.random((1, 3)) < 0.5]       # second broadcasts
    P = rng.uniform(0, 25e3, (n, 2))
    base = np.eye(4)
    base[:3, 3] = (0.1, -0.2, 0.3)
    big = forward_kinematics(segs, pats, P, base=base, samples_per_segment=3)
    assert big.tips.shape == (n, 2, 4, 4) and big.centreline.shape == (n, 7, 3)
    idx = [0, CHUNK - 1, CHUNK, 2 * CHUNK + 5, n - 1]
    small = forward_kinematics(segs, [pats[0][idx], np.broadcast_to(pats[1], (5, 3))], P[idx], base=base,
                               samples_per_segment=3)
    for f in ("tips", "centreline", "stretch", "curvature", "direction", "bend_angle", "arc_length", "mode",
              "half_angle"):
        np.testing.assert_allclose(getattr(big, f)[idx], getattr(small, f), atol=1e-15, err_msg=f)
    with pytest.raises(ModelError, match="patterns\\[1\\]"):
        forward_kinematics(segs, [pats[0], np.zeros((n, 4), bool)], P)
    with pytest.raises(ModelError, match="broadcast"):
        forward_kinematics(segs, [pats[0], np.zeros((n + 1, 3), bool)], P)


def test_single_fiber_half_angles_are_never_negative():
    """Rounding of 2 pi - (a_next + 2 pi - a) left -4e-16 for fibers 3, 5, 7 of 8; the batched
    classifier's output must be valid input of curvature_and_arc_length."""
    import math

    import numpy as np

    from jam_model.kinematics import classify_patterns, curvature_and_arc_length

    angles = [j * math.pi / 4 for j in range(8)]
    patterns = np.eye(8, dtype=bool)
    mode, phi, delta = classify_patterns(angles, patterns)
    assert (delta >= 0.0).all() and (delta < 1e-15).all()
    kappa, s = curvature_and_arc_length(np.full(8, 2.0), mode, delta, 0.12, 0.0125)
    assert np.allclose(kappa, 1.0 / (0.0125 * 3.0))
