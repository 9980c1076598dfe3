"""The model node's tf: the scene's frames (jam_model.tf_tree) on ``/tf_static`` once and the segment
tips on ``/tf`` with every displayed state (``display_rate``), stamped with that state's stamp.

QoS as tf2's broadcasters (jam_model.qos TF, TF_STATIC): ``/tf`` reliable, volatile, depth 100;
``/tf_static`` reliable, transient local, depth 1 (a late listener gets the whole static tree).
Parameters (read-only): ``parent_frame`` (the frame the scene's base is mounted in; empty: none),
``mount_xyz`` (m) and ``mount_rpy`` (rad), ``frame_prefix`` (prepended to the chain and segment
frames, for several stacks in one tf tree).
"""

from __future__ import annotations

import numpy as np

from .frames import quaternion_from_matrix
from .node_tools import ConfigurationError, declare
from .qos import pub_qos
from .tf_tree import mounting, moving_transforms, static_transforms

__all__ = ["TfPublisher"]


def _transform_stamped(t, header_stamp):
    from geometry_msgs.msg import TransformStamped

    out = TransformStamped()
    out.header.stamp = header_stamp
    out.header.frame_id = t.parent
    out.child_frame_id = t.child
    x, y, z = (float(v) for v in np.asarray(t.matrix)[:3, 3])
    out.transform.translation.x, out.transform.translation.y, out.transform.translation.z = x, y, z
    q = quaternion_from_matrix(np.asarray(t.matrix)[:3, :3])
    out.transform.rotation.x, out.transform.rotation.y, out.transform.rotation.z, out.transform.rotation.w = q
    return out


class TfPublisher:
    def __init__(self, node, scene):
        from tf2_msgs.msg import TFMessage

        self.TFMessage = TFMessage
        self.scene = scene
        parent = declare(node, "parent_frame", "", "frame the scene's base frame is mounted in, published on "
                         "/tf_static with mount_xyz and mount_rpy (empty: a calibrated scene's registered "
                         "motion-capture frame, else no mounting transform)")
        xyz = declare(node, "mount_xyz", [0.0, 0.0, 0.0], "m; the base frame's origin in parent_frame")
        rpy = declare(node, "mount_rpy", [0.0, 0.0, 0.0], "rad; the base frame's roll, pitch, yaw in parent_frame "
                      "(x-y-z fixed axes, as URDF)")
        self.prefix = declare(node, "frame_prefix", "", "prepended to the chain-base and segment-tip frames on /tf "
                              "(several stacks in one tf tree); the base frame keeps the scene's frame_id")
        try:
            parent, mount = mounting(scene, parent.strip(), xyz, rpy)
            fixed = static_transforms(scene, parent, mount, self.prefix)
        except Exception as exc:
            raise ConfigurationError(f"parameters parent_frame / mount_xyz / mount_rpy: {exc}") from None
        self.pub = node.create_publisher(TFMessage, "/tf", pub_qos("/tf"))
        self.static_pub = node.create_publisher(TFMessage, "/tf_static", pub_qos("/tf_static"))
        self.static_pub.publish(TFMessage(transforms=[_transform_stamped(t, node.get_clock().now().to_msg())
                                                      for t in fixed]))

    def message(self, header, models):
        """/tf for one state: every segment tip in its parent frame, with the state's stamp."""
        tips = {chain.name: np.asarray(m.pose.tips) for chain, m in zip(self.scene.chains, models)}
        return self.TFMessage(transforms=[_transform_stamped(t, header.stamp)
                                          for t in moving_transforms(self.scene, tips, self.prefix)])
