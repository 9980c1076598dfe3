"""Hypothesis property tests over the valid domain of the physics library."""

import math

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import jam_model
from jam_model import (FiberParams, Mode, OgdenParams, SegmentParams, fiber_force, fiber_stiffness,
                       forward_kinematics, limit_point, pattern_geometry, pressure_from_stretch,
                       stretch_from_pressure)
from jam_model.kinematics import classify_patterns

SET = settings(deadline=None, max_examples=150)
E = 82e3
OG = OgdenParams()

vacuum = st.floats(0.0, E * (1 - 1e-9), allow_nan=False)
gammas = st.floats(0.0, 0.999, allow_nan=False)
fibrils = st.integers(1, 1000)
radii = st.floats(1e-3, 0.1)
lengths = st.floats(1e-3, 10.0)


@st.composite
def fiber_params(draw):
    return FiberParams(t0=draw(st.floats(1e-4, 5e-3)), alpha=draw(st.floats(0.01, 1.0)),
                       e=draw(st.floats(0.0, 1.0)), A_m=draw(st.floats(0.0, 1e-4)),
                       A_pm=draw(st.floats(1e-6, 2e-4)), A_pp=draw(st.floats(1e-6, 2e-4)),
                       gamma=draw(gammas), n_fibrils=draw(fibrils))


def _finite_positive(s):
    vals = [s.unjammed, s.jammed, s.post_slip, s.jammed_eq12, s.k_s, s.k_pp, s.k_ps, s.k_pm, s.k_interface,
            s.slip_force]
    return all(math.isfinite(v) and v >= 0 for v in vals) and s.jammed > 0 and s.unjammed > 0


@SET
@given(p=fiber_params(), a=vacuum, b=vacuum)
def test_stiffness_monotone_in_vacuum(p, a, b):
    lo, hi = sorted((a, b))
    s1 = fiber_stiffness(p, vacuum_pa=lo)
    s2 = fiber_stiffness(p, vacuum_pa=hi)
    assert _finite_positive(s1) and _finite_positive(s2)
    tol = 1e-12
    assert s2.jammed >= s1.jammed * (1 - tol)
    assert s2.post_slip >= s1.post_slip * (1 - tol)
    assert s2.slip_force >= s1.slip_force
    assert s1.unjammed == s2.unjammed


@SET
@given(p=fiber_params(), dp=vacuum, n1=st.integers(3, 1000), n2=st.integers(3, 1000))
def test_stiffness_monotone_in_n(p, dp, n1, n2):
    lo, hi = sorted((n1, n2))
    a = fiber_stiffness(p, n_fibrils=lo, vacuum_pa=dp)
    b = fiber_stiffness(p, n_fibrils=hi, vacuum_pa=dp)
    assert b.jammed >= a.jammed * (1 - 1e-12)          # eq 12 for N >= 3
    assert b.unjammed >= a.unjammed
    # eq 12 alone is monotone from N = 1; N = 1 -> 2 (eq 10) rises too
    one = fiber_stiffness(p, n_fibrils=1, vacuum_pa=dp)
    two = fiber_stiffness(p, n_fibrils=2, vacuum_pa=dp)
    assert one.jammed_eq12 <= two.jammed_eq12 <= a.jammed_eq12 * (1 + 1e-12)
    assert one.jammed == one.unjammed


@SET
@given(p=fiber_params(), dp=st.floats(1.0, E * 0.999), x=st.lists(st.floats(0.0, 1.0), min_size=2, max_size=20))
def test_force_monotone_and_finite(p, dp, x):
    xs = np.sort(np.array(x))
    F = fiber_force(p, vacuum_pa=dp, extension_m=xs)
    assert np.all(np.isfinite(F)) and np.all(F >= 0)
    assert np.all(np.diff(F) >= -1e-12 * max(1.0, F.max()))


geometry = st.tuples(radii, st.floats(1e-3, 1.0)).map(lambda rt: (rt[0], rt[0] * rt[1]))


@SET
@given(geom=geometry, u1=st.floats(0, 1), u2=st.floats(0, 1))
def test_pressure_monotone_on_stable_branch(geom, u1, u2):
    R, T = geom
    lam_star, p_max = limit_point(OG, R, T)
    l1, l2 = sorted((1 + u1 * (lam_star - 1), 1 + u2 * (lam_star - 1)))
    p1, p2 = pressure_from_stretch([l1, l2], OG, R, T)
    assert 0 <= p1 <= p_max * (1 + 1e-15) and 0 <= p2 <= p_max * (1 + 1e-15)
    assert p2 >= p1 - 1e-15 * p_max
    if l2 - l1 > 1e-6 * lam_star and lam_star - l2 > 1e-3:
        assert p2 > p1


@SET
@given(geom=geometry, u=st.lists(st.floats(0, 1), min_size=1, max_size=30))
def test_stretch_inverts_pressure(geom, u):
    R, T = geom
    lam_star, p_max = limit_point(OG, R, T)
    lam = 1 + np.array(u) * (lam_star * (1 - 1e-4) - 1)   # away from the limit point: well conditioned
    for arr in (lam, np.concatenate([lam, np.full(10, 1.5)])):   # scalar and vector code paths
        back = stretch_from_pressure(pressure_from_stretch(arr, OG, R, T), OG, R, T)
        np.testing.assert_allclose(back, arr, rtol=1e-10)


@SET
@given(geom=geometry, f=st.lists(st.floats(0, 1, exclude_max=True), min_size=1, max_size=30))
def test_stretch_backward_error_up_to_pmax(geom, f):
    R, T = geom
    lam_star, p_max = limit_point(OG, R, T)
    p = np.array(f) * p_max
    for arr in (p, np.concatenate([p, np.zeros(10)])):
        lam = stretch_from_pressure(arr, OG, R, T)
        assert np.all(np.isfinite(lam)) and np.all(lam >= 1) and np.all(lam <= lam_star)
        np.testing.assert_allclose(pressure_from_stretch(lam, OG, R, T), arr, rtol=1e-13, atol=1e-14 * p_max)


fiber_sets = st.lists(st.tuples(st.floats(0, 2 * math.pi, exclude_max=True), st.booleans()), min_size=1,
                      max_size=12)


def _distinct(angles):
    return all(abs((x - y + math.pi) % (2 * math.pi) - math.pi) > 1e-6
               for i, x in enumerate(angles) for y in angles[:i])


@SET
@given(fibers=fiber_sets)
def test_direction_rule_covers_jammed_fibers_minimally(fibers):
    angles = [a for a, _ in fibers]
    assume(_distinct(angles))
    mask = np.array([m for _, m in fibers], dtype=bool)
    g = pattern_geometry(tuple(angles), mask)
    sel = [a for a, m in zip(angles, mask) if m]
    if not sel:
        assert g.mode == Mode.EXTEND
        return
    # smallest covering arc by brute force
    w = min(max((a - s0) % (2 * math.pi) for a in sel) for s0 in sel)
    if w >= math.pi - 1e-9:
        assert g.mode == Mode.LOCKED
        return
    assert g.mode == Mode.BEND and -math.pi <= g.direction < math.pi
    assert abs(g.half_angle - w / 2) <= 1e-12
    for a in sel:   # every jammed fiber inside [phi - delta, phi + delta]
        assert abs((a - g.direction + math.pi) % (2 * math.pi) - math.pi) <= g.half_angle + 1e-12
    m, ph, de = classify_patterns(tuple(angles), mask[None])
    assert m[0] == g.mode and abs(de[0] - g.half_angle) < 1e-12


@st.composite
def chains(draw):
    n = draw(st.integers(1, 10))
    segs = []
    for i in range(n):
        q = draw(st.integers(0, 10))
        angles = tuple(j * 2 * math.pi / q + draw(st.floats(-0.2, 0.2)) * (q > 1) for j in range(q))
        r = draw(radii)
        segs.append(SegmentParams(name=f"s{i}", fiber_angles=angles, length=draw(lengths), fiber_radius=r,
                                  inner_radius=r * draw(st.floats(0.5, 1.0)),
                                  wall_thickness=r * draw(st.floats(0.01, 0.5))))
    batch = draw(st.integers(1, 4))
    pats = [np.array(draw(st.lists(st.lists(st.booleans(), min_size=s.n_fibers, max_size=s.n_fibers),
                                   min_size=batch, max_size=batch)), dtype=bool).reshape(batch, s.n_fibers)
            for s in segs]
    fr = np.array(draw(st.lists(st.floats(0, 1, exclude_max=True), min_size=batch * n, max_size=batch * n)))
    pmax = np.array([limit_point(OG, s.inner_radius, s.wall_thickness)[1] for s in segs])
    return segs, pats, fr.reshape(batch, n) * pmax


@SET
@given(chain=chains())
def test_chain_transforms_orthonormal_and_finite(chain):
    segs, pats, P = chain
    cp = forward_kinematics(segs, pats, P, OG, samples_per_segment=4)
    for arr in (cp.tips, cp.centreline, cp.stretch, cp.curvature, cp.direction, cp.bend_angle, cp.arc_length):
        assert np.all(np.isfinite(arr))
    R = cp.tips[..., :3, :3]
    np.testing.assert_allclose(np.swapaxes(R, -1, -2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_array_equal(cp.tips[..., 3, :], np.broadcast_to([0, 0, 0, 1.0], cp.tips.shape[:-1]))
    # single-chain fast path agrees with the batched path
    one = forward_kinematics(segs, [p[0] for p in pats], P[0], OG, samples_per_segment=4)
    scale = max(1.0, float(np.abs(cp.centreline[0]).max()))
    np.testing.assert_allclose(one.tips, cp.tips[0], atol=1e-12 * scale)
    np.testing.assert_allclose(one.centreline, cp.centreline[0], atol=1e-12 * scale)
    # a straight chain at zero pressure: tip at the summed rest length
    zero = forward_kinematics(segs, [p[0] for p in pats], np.zeros(len(segs)), OG)
    np.testing.assert_allclose(zero.tips[-1, :3, 3], [0, 0, sum(s.length for s in segs)], rtol=1e-14)
    np.testing.assert_array_equal(zero.tips[-1, :3, :3], np.eye(3))


@SET
@given(case=st.sampled_from(["flat", "cylinder", "cap", "saddle"]), lam=st.floats(0.5, 3.0),
       h=st.floats(1e-4, 1e-2), radius=st.floats(1e-3, 0.2))
def test_membrane_curvature_signs(case, lam, h, radius):
    s = jam_model.membrane_shape(case, lam, h, radius=radius, n=9)
    assert np.all(np.isfinite(s.points)) and s.points.shape[1] == 3
    k1, k2 = s.principal_curvatures
    assert s.gaussian == k1 * k2 and s.mean == 0.5 * (k1 + k2)
    if case in ("flat", "cylinder"):
        assert s.gaussian == 0
    elif case == "cap":
        assert s.gaussian > 0 or lam == 1.0
    else:
        assume(abs(lam - 1) > 1e-9)
        assert s.gaussian < 0 and abs(s.mean) <= 1e-12 * abs(k1)
