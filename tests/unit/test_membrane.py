"""Note S4: bilayer beam (eqs 32-33), the four membrane cases, eq 36-38, lazy import."""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import jam_model
from jam_model import ModelError
from jam_model.channels import fiber_channel


def closed_forms(lam, h):
    L0 = 8 * lam * (lam + 1) / (lam ** 2 + 14 * lam + 1)
    k0 = -3 * (lam - 1) * (lam ** 2 + 14 * lam + 1) / (8 * h * lam * (lam + 1) ** 2)
    return L0, k0


@pytest.mark.parametrize("lam", [0.5, 0.9, 1.0, 1.001, 1.2, 1.5, 2.0, 4.0])
def test_general_eqs_32_33_reduce_to_closed_forms_at_m_n_1(lam):
    from jam_model.membrane import bilayer_beam
    h = 2e-3
    L0, k0 = bilayer_beam(lam, h)
    eL0, ek0 = closed_forms(lam, h)
    assert L0 == pytest.approx(eL0, rel=1e-14)
    assert k0 == pytest.approx(ek0, rel=1e-14, abs=1e-300)


def test_bilayer_beam_small_mismatch_is_timoshenko():
    # Timoshenko bimetal, equal layers: k = 3/2 * mismatch strain / h for small mismatch
    from jam_model.membrane import bilayer_beam
    h, eps = 1e-3, 1e-6
    _, k0 = bilayer_beam(1 + eps, h)
    assert abs(k0) == pytest.approx(1.5 * eps / h, rel=1e-5)
    L0, _ = bilayer_beam(1 + eps, h)
    assert L0 == pytest.approx(1 + eps / 2, rel=1e-9)     # mid-plane takes the mean stretch


def test_bilayer_beam_other_ratios_are_finite_and_zero_at_lam_1():
    from jam_model.membrane import bilayer_beam
    for m in (0.5, 1.0, 2.0):
        for n in (0.3, 1.0, 3.0):
            L0, k0 = bilayer_beam(1.0, 1e-3, m, n)
            assert L0 == pytest.approx(1.0, rel=1e-14) and k0 == 0.0
            L0, k0 = bilayer_beam(1.3, 1e-3, m, n)
            assert math.isfinite(L0) and math.isfinite(k0) and k0 < 0


def test_flat():
    s = jam_model.membrane_shape("flat", 1.3, 2e-3)
    assert s.principal_curvatures == (0.0, 0.0) and s.gaussian == 0 and s.mean == 0
    assert np.all(s.points[:, 2] == 0)


def test_cylinder_has_zero_gaussian_curvature():
    lam, h = 1.2, 2e-3
    s = jam_model.membrane_shape("cylinder", lam, h, radius=0.04, n=31)
    _, k0 = closed_forms(lam, h)
    assert s.principal_curvatures[0] == pytest.approx(k0, rel=1e-14)
    assert s.principal_curvatures[1] == 0.0
    assert s.gaussian == 0.0 and s.mean == pytest.approx(k0 / 2)
    # points lie on the circle of curvature k0: (x, z - 1/k0) at distance 1/|k0| from the axis
    p = s.points
    rho = 1 / k0
    np.testing.assert_allclose(np.hypot(p[:, 0], p[:, 2] - rho), abs(rho), rtol=1e-12)


def test_cap_positive_gaussian_curvature_on_a_sphere():
    lam, h = 1.15, 3e-3
    s = jam_model.membrane_shape("cap", lam, h, radius=0.05, n=25)
    _, k0 = closed_forms(lam, h)
    k1, k2 = s.principal_curvatures
    assert k1 == k2 == pytest.approx(k0, rel=1e-14)
    assert s.gaussian > 0 and s.gaussian == pytest.approx(k0 ** 2)
    c = np.array([0, 0, 1 / k0])
    np.testing.assert_allclose(np.linalg.norm(s.points - c, axis=1), abs(1 / k0), rtol=1e-12)


def test_cap_eq35_shape_factor():
    lam, h = 1.15, 3e-3
    _, k0 = closed_forms(lam, h)
    for g in (0.5, 1.0, 3.0):
        s = jam_model.membrane_shape("cap", lam, h, shape_factor=g)
        L = s.principal_curvatures[0]
        assert L + g ** 4 * (L - k0) == pytest.approx(0.0, abs=1e-12 * abs(k0))   # eq 35 (hats cancel)
    big = jam_model.membrane_shape("cap", lam, h, shape_factor=1e4).principal_curvatures[0]
    assert big == pytest.approx(k0, rel=1e-12)


@pytest.mark.parametrize("lam", [0.7, 1.05, 1.3, 2.0])
def test_saddle_eq36_37(lam):
    h = 2e-3
    s = jam_model.membrane_shape("saddle", lam, h, radius=0.03, n=15)
    k = 3 * (lam ** 2 - 1) / (2 * h * (1 + lam ** 2))
    k1, k2 = s.principal_curvatures
    assert k1 == pytest.approx(-k, rel=1e-13) and k2 == pytest.approx(k, rel=1e-13)
    assert s.mean == pytest.approx(0.0, abs=1e-12 * abs(k))
    assert s.gaussian < 0 and s.gaussian == pytest.approx(-k * k, rel=1e-12)
    # det(b - k a) = 0 for both roots (eq 37)
    a = (1 + lam ** 2) / 2 * np.eye(2)
    b = 3 * (lam ** 2 - 1) / (4 * h) * np.diag([-1, 1])
    for ki in (k1, k2):
        assert abs(np.linalg.det(b - ki * a)) <= 1e-9 * np.abs(b).max() ** 2
    x, y, z = s.points.T
    np.testing.assert_allclose(z, 0.5 * (k1 * x ** 2 + k2 * y ** 2), rtol=1e-14, atol=1e-14 * np.abs(z).max())


def test_saddle_at_unit_stretch_is_flat():
    s = jam_model.membrane_shape("saddle", 1.0, 1e-3)
    assert s.principal_curvatures == (0.0, 0.0)


def test_points_sample_a_disc():
    s = jam_model.membrane_shape("flat", 1.0, 1e-3, radius=0.05, n=21)
    r = np.hypot(s.points[:, 0], s.points[:, 1])
    assert s.points.shape[1] == 3 and r.max() <= 0.05 * (1 + 1e-9)
    assert np.any(np.all(s.points == 0, axis=1))      # centre included (odd n)
    assert s.points.shape[0] == pytest.approx(math.pi / 4 * 21 ** 2, rel=0.1)


def test_exact_surfaces_stay_finite_at_large_curvature():
    for case in ("cylinder", "cap", "saddle"):
        s = jam_model.membrane_shape(case, 4.0, 1e-4, radius=0.1, n=11)   # k |x| >> pi
        assert np.all(np.isfinite(s.points))


def test_small_stretch_limit_is_smooth():
    a = jam_model.membrane_shape("cap", 1 + 1e-12, 1e-3).points
    b = jam_model.membrane_shape("cap", 1.0, 1e-3).points
    np.testing.assert_allclose(a, b, atol=1e-10)   # z ~ k0 r^2 / 2 ~ 2e-12 m


@pytest.mark.parametrize("kw", [{"case": "dome"}, {"case": 3}, {"stretch": 0.0}, {"stretch": math.nan},
                                {"thickness": 0.0}, {"thickness": -1e-3}, {"radius": 0.0}, {"n": 1},
                                {"n": 2.5}, {"shape_factor": -1.0}])
def test_membrane_validation(kw):
    args = {"case": "cap", "stretch": 1.2, "thickness": 1e-3}
    args.update(kw)
    with pytest.raises(ModelError):
        jam_model.membrane_shape(**args)


def test_membrane_stretch_from_pressure():
    from jam_model.membrane import _sphere_g, membrane_stretch_from_pressure
    og = jam_model.OgdenParams()
    assert membrane_stretch_from_pressure(0.0, og) == 1.0
    for p in (1e2, 1e3, 1.5e3):          # the shell's limit pressure is ~1.58 kPa here
        lam = membrane_stretch_from_pressure(p, og, 0.05, 1e-3)
        assert lam > 1.0
        assert (2e-3 / 0.05) * _sphere_g(lam, og.mu, og.alphas) == pytest.approx(p, rel=1e-12)
    with pytest.raises(ModelError):
        membrane_stretch_from_pressure(-1.0, og)
    with pytest.raises(ModelError, match="limit"):
        membrane_stretch_from_pressure(1e9, og)


def test_import_jam_model_does_not_import_membrane():
    src = Path(jam_model.__file__).resolve().parent.parent
    code = ("import sys, jam_model; assert 'jam_model.membrane' not in sys.modules, 'eager'; "
            "f = jam_model.membrane_shape; assert 'jam_model.membrane' in sys.modules; "
            "assert 'rclpy' not in sys.modules; print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=str(src),
                         env={"PYTHONPATH": str(src), "PATH": "/usr/bin:/bin"}, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_package_exports():
    for name in ("ModelError", "FiberParams", "OgdenParams", "SegmentParams", "FiberStiffness", "fiber_stiffness",
                 "fiber_force", "vacuum_for_stiffness", "pressure_from_stretch", "stretch_from_pressure",
                 "limit_point", "Mode", "PatternGeometry", "bend_direction", "pattern_geometry",
                 "curvature_and_arc_length", "arc_transform", "SegmentState", "segment_state", "ChainPose",
                 "forward_kinematics", "MembraneShape", "membrane_shape"):
        assert hasattr(jam_model, name), name
    with pytest.raises(AttributeError):
        jam_model.no_such_name
    from jam_model.errors import ModelError as E
    assert jam_model.ModelError is E and issubclass(E, ValueError)


# --------------------------------------------------------------------------- shapes from patterns
# Expected values from the physics of the pattern alone: along a direction, a face that no jammed
# set holds grows by the free stretch; the face that grows alone ends up convex (outside the
# bend). f0 sets run along x, f1 along y; z points from the bottom face to the top face.
FACE_SETS = ("top/f0", "top/f1", "bottom/f0", "bottom/f1")
ALL_PATTERNS = [dict(zip(FACE_SETS, (bool(b >> k & 1) for k in range(4)))) for b in range(16)]


def expected_convex_face(jammed, axis):
    top_free = not jammed[fiber_channel("top", axis)]
    bottom_free = not jammed[fiber_channel("bottom", axis)]
    return "top" if top_free and not bottom_free else "bottom" if bottom_free and not top_free else None


def measured_convex_face(points, axis, tol=1e-9):
    """From the surface points on the line through the centre along the axis: rim above the centre
    (z from bottom to top) means the bottom face is outside the bend, i.e. convex."""
    other = 1 - axis
    line = points[np.abs(points[:, other]) < 1e-12]
    centre = line[np.argmin(np.abs(line[:, axis]))][2]
    rim = line[np.argmax(np.abs(line[:, axis]))][2]
    if rim - centre > tol:
        return "bottom"
    if rim - centre < -tol:
        return "top"
    return None


@pytest.mark.parametrize("jammed", ALL_PATTERNS, ids=lambda j: "+".join(k for k, v in j.items() if v) or "none")
def test_the_free_face_is_convex_along_each_direction_it_alone_is_free(jammed):
    from jam_model.membrane import membrane_shape_for_pattern
    from jam_model.membrane_patterns import shape_class

    s = membrane_shape_for_pattern(jammed, 1.033, 2e-3, radius=0.05, n=21)
    assert s.case == shape_class(jammed)
    for axis in (0, 1):
        assert measured_convex_face(s.points, axis) == expected_convex_face(jammed, axis), (axis, s.principal_curvatures)


@pytest.mark.parametrize("shape, axis_of_cylinder", [("cylinder", 0), ("dome", None), ("saddle", None)])
def test_the_planners_patterns_give_the_shape_the_paper_describes(shape, axis_of_cylinder):
    # dome: top jammed both ways, bottom free: bowl whose free bottom face is convex;
    # cylinder: bottom free along y only: bends along y, straight generators along x (its axis);
    # saddle: top held along x, bottom held along y: bottom convex along x, top convex along y.
    from jam_model.membrane import membrane_shape_for_pattern
    from jam_model.membrane_patterns import pattern_for

    p = membrane_shape_for_pattern(pattern_for(shape), 1.05, 2e-3, radius=0.05, n=21).points
    faces = [measured_convex_face(p, a) for a in (0, 1)]
    if shape == "dome":
        assert faces == ["bottom", "bottom"]
        assert p[:, 2].max() > 0 and p[:, 2].min() == 0.0      # rim above the centre
    elif shape == "cylinder":
        assert faces == [None, "bottom"]
        line = p[np.abs(p[:, 1] - p[0, 1]) < 1e-12]          # one generator: constant y and z
        np.testing.assert_allclose(line[:, 2], line[0, 2], atol=1e-15)
    else:
        assert faces == ["bottom", "top"]


@settings(max_examples=100, deadline=None)
@given(bits=st.integers(0, 15), lam=st.floats(1.0 + 1e-6, 1.5), h=st.floats(5e-4, 1e-2))
def test_pattern_curvatures_are_eq_33_of_the_per_direction_stretch_ratio(bits, lam, h):
    from jam_model.membrane import membrane_shape_for_pattern

    jammed = ALL_PATTERNS[bits]
    s = membrane_shape_for_pattern(jammed, lam, h, n=5)
    for axis, k in enumerate(s.principal_curvatures):
        top = lam if not jammed[fiber_channel("top", axis)] else 1.0
        bottom = lam if not jammed[fiber_channel("bottom", axis)] else 1.0
        ratio = top / bottom
        if s.case == "saddle":     # eq 36 magnitude, sign from which face grows along this axis
            expect = 3 * (lam ** 2 - 1) / (2 * h * (1 + lam ** 2)) * (1 if ratio < 1 else -1)
        elif ratio < 1:            # the bottom grows: the mirror image of the top growing, k = -k0(lam)
            expect = -closed_forms(lam, h)[1]
        else:
            expect = closed_forms(ratio, h)[1]
        assert k == pytest.approx(expect, rel=1e-12, abs=1e-12 / h)


MIRROR = {"top/f0": "bottom/f0", "top/f1": "bottom/f1", "bottom/f0": "top/f0", "bottom/f1": "top/f1"}


@settings(max_examples=100, deadline=None)
@given(bits=st.integers(0, 15), lam=st.floats(0.5, 2.0), h=st.floats(5e-4, 1e-2))
def test_mirror_patterns_give_mirror_shapes(bits, lam, h):
    # Equal layers (m = n = 1): swapping which face is jammed is the reflection z -> -z, so every
    # curvature changes sign and keeps its magnitude, the closed form of eq 33 at longer/shorter face.
    from jam_model.membrane import membrane_shape_for_pattern

    jammed = ALL_PATTERNS[bits]
    mirror = {MIRROR[k]: v for k, v in jammed.items()}
    a = membrane_shape_for_pattern(jammed, lam, h, n=7)
    b = membrane_shape_for_pattern(mirror, lam, h, n=7)
    assert a.case == b.case
    assert b.principal_curvatures == (-a.principal_curvatures[0] + 0.0, -a.principal_curvatures[1] + 0.0)
    np.testing.assert_array_equal(b.points[:, :2], a.points[:, :2])
    np.testing.assert_allclose(b.points[:, 2], -a.points[:, 2], rtol=0, atol=1e-15)
    if a.case != "saddle":
        for axis, k in enumerate(a.principal_curvatures):
            grows = (not jammed[fiber_channel("top", axis)]) != (not jammed[fiber_channel("bottom", axis)])
            expect = abs(closed_forms(max(lam, 1 / lam), h)[1]) if grows else 0.0
            assert abs(k) == pytest.approx(expect, rel=1e-12, abs=1e-12 / h)


def test_thin_shell_gain_from_the_note_s5_silicone():
    from jam_model.membrane import SHEAR_MODULUS, thin_shell_stretch_gain

    mu0 = 2 * (0.0214e6 + 0.0104e6)            # Pa, Note S5 Mooney-Rivlin
    assert SHEAR_MODULUS == pytest.approx(mu0, rel=1e-15)
    a, h = 0.05, 2e-3
    # Laplace on a hemispherical cap of radius a: N = P a / 2, carried by one layer T = h/2;
    # equibiaxial incompressible small strain: sigma = 6 mu0 e
    P = 1.0
    e = (P * a / 2) / (h / 2) / (6 * mu0)
    assert thin_shell_stretch_gain(a, h) == pytest.approx(e / P, rel=1e-14)
    assert thin_shell_stretch_gain(a, h) == pytest.approx(6.55e-5, rel=1e-3)
