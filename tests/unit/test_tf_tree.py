"""The scene's frames as a tf tree (jam_model.tf_tree): mountings against scipy's rotations, segment
tips that compose back to the model's poses, and the static tree's lookups over random trees."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from jam_model.errors import ModelError
from jam_model.scene import load_scene
from jam_model.tf_tree import FrameTransform, StaticTree, moving_transforms, rpy_matrix, static_transforms

SCENES = Path(__file__).resolve().parents[2] / "config" / "scenes"
angle = st.floats(-np.pi, np.pi)
length = st.floats(-1.0, 1.0)


@given(st.tuples(length, length, length), st.tuples(angle, angle, angle))
def test_a_mounting_is_urdf_rpy_as_scipy_has_it(xyz, rpy):
    T = rpy_matrix(xyz, rpy)
    assert np.abs(T[:3, :3] - Rotation.from_euler("xyz", rpy).as_matrix()).max() < 1e-12
    assert T[:3, 3].tolist() == pytest.approx(list(xyz), abs=0) and T[3].tolist() == [0, 0, 0, 1]


def test_bad_mountings_are_refused():
    for xyz, rpy in (((0, 0), (0, 0, 0)), ((0, 0, float("nan")), (0, 0, 0)), ((0, 0, 0), (0, float("inf"), 0))):
        with pytest.raises(ModelError):
            rpy_matrix(xyz, rpy)


@pytest.mark.parametrize("name", ["arm", "gripper", "trunk"])
def test_segment_tips_compose_back_to_the_models_poses_and_chain_bases_are_static(name):
    from jam_model import forward_kinematics

    scene = load_scene(SCENES / f"{name}.yaml")
    rng = np.random.default_rng(3)
    tips = {}
    for chain in scene.chains:
        segments = scene.chain_segments(chain)
        patterns = [rng.random(len(s.fiber_angles)) < 0.3 for s in segments]
        pose = forward_kinematics(segments, patterns, rng.uniform(0, 12e3, len(segments)), scene.ogden,
                                  base=chain.base)
        tips[chain.name] = np.asarray(pose.tips)
    fixed = static_transforms(scene, "world", rpy_matrix((0.1, 0, 0.5), (0, 0, 1.0)), prefix="left/")
    assert fixed[0].parent == "world" and fixed[0].child == scene.frame_id
    assert {t.child for t in fixed[1:]} == {f"left/{c.name}_base" for c in scene.chains}
    moving = moving_transforms(scene, tips, prefix="left/")
    assert len(moving) == sum(len(c.segments) for c in scene.chains)
    tree = StaticTree()
    for t in fixed + moving:      # the whole tree, to compose with the same lookup
        tree.add(t)
    for chain in scene.chains:
        for k, seg in enumerate(chain.segments):
            got = tree.pose_in(scene.frame_id, f"left/{seg}_tip")
            assert np.abs(got - tips[chain.name][k]).max() < 1e-12
        assert np.abs(tree.pose_in("world", f"left/{chain.segments[-1]}_tip") -
                      rpy_matrix((0.1, 0, 0.5), (0, 0, 1.0)) @ tips[chain.name][-1]).max() < 1e-12


def _random_tree(draw, n):
    parents = [None] + [draw(st.integers(0, k - 1)) for k in range(1, n)]
    poses = [rpy_matrix(draw(st.tuples(length, length, length)), draw(st.tuples(angle, angle, angle)))
             for _ in range(n)]
    return parents, poses


@settings(max_examples=60, deadline=None)
@given(st.data(), st.integers(2, 12))
def test_static_lookups_agree_with_composing_the_path_by_hand(data, n):
    parents, poses = _random_tree(data.draw, n)
    tree = StaticTree()
    for k in range(1, n):
        tree.add(FrameTransform(f"f{parents[k]}", f"f{k}", poses[k]))

    def in_root(k):     # pose of frame k in f0, composed by hand
        T = np.eye(4)
        while k:
            T = poses[k] @ T
            k = parents[k]
        return T

    a, b = data.draw(st.integers(0, n - 1)), data.draw(st.integers(0, n - 1))
    expected = np.linalg.inv(in_root(a)) @ in_root(b)
    assert np.abs(tree.pose_in(f"f{a}", f"f{b}") - expected).max() < 1e-9
    assert tree.pose_in("f0", "not_a_frame") is None


def test_unconnected_frames_cycles_and_bad_transforms():
    tree = StaticTree()
    tree.add(FrameTransform("a", "b", np.eye(4)))
    tree.add(FrameTransform("c", "d", np.eye(4)))
    assert tree.pose_in("a", "d") is None
    tree.add(FrameTransform("b", "a", np.eye(4)))          # a cycle
    assert tree.pose_in("c", "a") is None
    for bad in (FrameTransform("x", "x", np.eye(4)), FrameTransform("", "y", np.eye(4)),
                FrameTransform("x", "y", np.full((4, 4), np.nan)), FrameTransform("x", "y", np.eye(3))):
        with pytest.raises(ModelError):
            tree.add(bad)


def test_a_calibrated_scenes_registered_mocap_frame_mounts_the_base_unless_a_parent_is_given():
    import dataclasses

    from jam_model.scene import CalibrationSpec
    from jam_model.tf_tree import mounting

    scene = load_scene(SCENES / "arm.yaml")
    assert mounting(scene) == ("", None)
    registered = dataclasses.replace(scene, calibration=CalibrationSpec(
        parameters=("ogden.unit",), covariance=(1.0,), mocap_frame="mocap", mocap_xyz=(0.3, -0.2, 0.05),
        mocap_rpy=(0.0, 0.0, np.pi / 6)))
    parent, pose = mounting(registered)
    assert parent == "mocap" and np.abs(pose - rpy_matrix((0.3, -0.2, 0.05), (0, 0, np.pi / 6))).max() == 0.0
    parent, pose = mounting(registered, "world", (1, 2, 3), (0, 0, 0))
    assert parent == "world" and pose[:3, 3].tolist() == [1, 2, 3]
    assert static_transforms(registered, *mounting(registered))[0].parent == "mocap"
