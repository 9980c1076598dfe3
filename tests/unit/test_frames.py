"""The hand-written quaternion conversion agrees with scipy over all rotations."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from jam_model.frames import quaternion_from_matrix


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(lambda q: np.linalg.norm(q) > 1e-3))
def test_matches_scipy(q):
    R = Rotation.from_quat(q)
    expected = R.as_quat()
    if expected[3] < 0:
        expected = -expected
    got = np.array(quaternion_from_matrix(R.as_matrix()))
    assert got[3] >= 0.0
    assert abs(np.linalg.norm(got) - 1.0) < 1e-12
    # q and -q are the same rotation; at w == 0 both signs are valid
    assert min(np.abs(got - expected).max(), np.abs(got + expected).max()) < 1e-12


def test_every_branch_on_axis_rotations():
    for axis in np.eye(3):
        for angle in (0.0, 0.5, np.pi / 2, np.pi - 1e-9, np.pi):
            R = Rotation.from_rotvec(axis * angle)
            got = quaternion_from_matrix(R.as_matrix())
            assert Rotation.from_quat(got).approx_equal(R, atol=1e-12)
