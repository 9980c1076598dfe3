"""The scene's frames as a tf tree (pure: numpy only; the model node publishes them).

Frames, for a scene with base frame B (``frame_id``, e.g. ``jam_base``) and a ``frame_prefix`` P:

- static (``/tf_static``): ``parent_frame -> B`` (the mounting: ``mount_xyz``, ``mount_rpy``; only
  when a parent frame is given; else a calibrated scene's registered motion-capture frame), and
  ``B -> P<chain>_base`` for every chain (the scene's ``base_xyz`` / ``base_rpy``);
- moving (``/tf``): ``P<chain>_base -> P<seg>_tip`` for a chain's first segment and
  ``P<prev>_tip -> P<seg>_tip`` for the next ones, from the model's state (segment tips in B).

So every segment tip is a frame a robot can mount a tool on, and RViz shows the chains. The prefix
keeps two stacks in one tf tree apart (as robot_state_publisher's ``frame_prefix``); ``B`` itself is
the scene's, unprefixed, as the targets' frame.

:class:`StaticTree` is the other direction: the transforms of ``/tf_static`` kept by child frame, and
the pose of any frame they connect to the base (the planner takes targets in such frames).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .errors import ModelError

__all__ = ["FrameTransform", "StaticTree", "chain_base_frame", "mounting", "moving_transforms", "rpy_matrix",
           "segment_frame", "static_transforms"]


@dataclass(frozen=True)
class FrameTransform:
    parent: str
    child: str
    matrix: np.ndarray            # (4, 4), the child frame's pose in the parent frame (m)


def rpy_matrix(xyz, rpy) -> np.ndarray:
    """4x4 transform of a translation (m) and roll-pitch-yaw (rad, x-y-z fixed axes, as URDF)."""
    values = [float(v) for v in (*xyz, *rpy)]
    if len(values) != 6 or not all(math.isfinite(v) for v in values):
        raise ModelError(f"a mounting needs 3 finite xyz (m) and 3 finite rpy (rad), got {list(xyz)}, {list(rpy)}")
    r, p, y = values[3:]
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    T = np.eye(4)
    T[:3, :3] = [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                 [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                 [-sp, cp * sr, cp * cr]]
    T[:3, 3] = values[:3]
    return T


def mounting(scene, parent_frame: str = "", xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> tuple[str, np.ndarray | None]:
    """(parent frame, the base frame's pose in it) to publish: the given ``parent_frame`` with ``xyz`` (m)
    and ``rpy`` (rad); with none given, a calibrated scene's registered motion-capture frame
    (``calibration.mocap_frame``, ``mocap_xyz``, ``mocap_rpy``: the base's pose in it); else ("", None)."""
    if parent_frame:
        return parent_frame, rpy_matrix(xyz, rpy)
    calibration = getattr(scene, "calibration", None)
    if calibration is not None and calibration.mocap_xyz is not None and calibration.mocap_frame:
        return calibration.mocap_frame, rpy_matrix(calibration.mocap_xyz, calibration.mocap_rpy)
    return "", None


def chain_base_frame(chain: str, prefix: str = "") -> str:
    return f"{prefix}{chain}_base"


def segment_frame(segment: str, prefix: str = "") -> str:
    return f"{prefix}{segment}_tip"


def static_transforms(scene, parent_frame: str = "", mount: np.ndarray | None = None,
                      prefix: str = "") -> list[FrameTransform]:
    """The scene's fixed frames: its mounting (``parent_frame`` -> base, when given) and its chain bases."""
    out = []
    if parent_frame:
        if parent_frame == scene.frame_id:
            raise ModelError(f"parent_frame {parent_frame!r} is the scene's own base frame")
        out.append(FrameTransform(parent_frame, scene.frame_id, np.eye(4) if mount is None else np.asarray(mount)))
    for chain in scene.chains:
        out.append(FrameTransform(scene.frame_id, chain_base_frame(chain.name, prefix), np.asarray(chain.base)))
    return out


def moving_transforms(scene, tips_by_chain, prefix: str = "") -> list[FrameTransform]:
    """Each segment tip in its parent frame: ``tips_by_chain`` maps a chain name to its segments' tips
    (n, 4, 4) in the scene's base frame, in chain order (ChainPose.tips)."""
    out = []
    for chain in scene.chains:
        tips = np.asarray(tips_by_chain[chain.name], dtype=float)
        if tips.shape != (len(chain.segments), 4, 4):
            raise ModelError(f"chain {chain.name!r}: {len(chain.segments)} segment tips expected, got shape "
                             f"{tips.shape}")
        parent, parent_pose = chain_base_frame(chain.name, prefix), np.asarray(chain.base, dtype=float)
        for name, tip in zip(chain.segments, tips):
            out.append(FrameTransform(parent, segment_frame(name, prefix), _relative(parent_pose, tip)))
            parent, parent_pose = segment_frame(name, prefix), tip
    return out


def _relative(parent: np.ndarray, child: np.ndarray) -> np.ndarray:
    """parent^-1 child for rigid transforms (R^T, -R^T t: exact, no general inverse)."""
    inv = np.eye(4)
    inv[:3, :3] = parent[:3, :3].T
    inv[:3, 3] = -parent[:3, :3].T @ parent[:3, 3]
    return inv @ child


@dataclass
class StaticTree:
    """Transforms from ``/tf_static`` by child frame (a child has one parent; a newer one replaces it)."""

    max_depth: int = 32                                   # frames between any frame and the base, at most
    _by_child: dict[str, FrameTransform] = field(default_factory=dict)

    def add(self, transform: FrameTransform) -> None:
        m = np.asarray(transform.matrix, dtype=float)
        if m.shape != (4, 4) or not np.all(np.isfinite(m)) or not transform.parent or not transform.child or \
                transform.parent == transform.child:
            raise ModelError(f"transform {transform.parent!r} -> {transform.child!r} is not a rigid transform "
                             f"between two named frames")
        self._by_child[transform.child] = FrameTransform(transform.parent, transform.child, m)

    @property
    def frames(self) -> set[str]:
        return set(self._by_child) | {t.parent for t in self._by_child.values()}

    def pose_in(self, base: str, frame: str) -> np.ndarray | None:
        """4x4 pose of ``frame`` in ``base`` through the static transforms (either may be the other's
        ancestor, or both below a common one), or None when they are not connected."""
        if frame == base:
            return np.eye(4)
        up_frame = self._to_root(frame)
        up_base = self._to_root(base)
        if up_frame is None or up_base is None or up_frame[0] != up_base[0]:
            return None
        # both as poses in the common root: base^-1 frame
        return _relative(up_base[1], up_frame[1])

    def _to_root(self, frame: str) -> tuple[str, np.ndarray] | None:
        """(root frame, pose of ``frame`` in it) following parents; None on a cycle or a deeper tree."""
        pose, current, seen = np.eye(4), frame, {frame}
        for _ in range(self.max_depth):
            t = self._by_child.get(current)
            if t is None:
                return current, pose
            pose = t.matrix @ pose
            current = t.parent
            if current in seen:
                return None
            seen.add(current)
        return None
