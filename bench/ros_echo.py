#!/usr/bin/env python3
"""Bare rclpy echo node for bench/bench_ros.py: the floor of a ROS 2 round trip.

Subscribes ``/bench/ping`` (geometry_msgs/Vector3Stamped) and publishes every message back,
unchanged, on ``/bench/pong``; nothing else (no parameters, no logging per message). Same QoS
(reliable, keep last 10) and executor (rclpy.spin, single-threaded) as the planner node, so
the difference between the two round trips is the planner's own work. Stops on SIGINT (exit 0).

    python bench/ros_echo.py          # with ROS_DOMAIN_ID / ROS_AUTOMATIC_DISCOVERY_RANGE set
"""

from __future__ import annotations

import sys


def main() -> int:
    import rclpy
    from geometry_msgs.msg import Vector3Stamped

    rclpy.init(args=sys.argv)
    node = rclpy.create_node("bench_echo")
    pub = node.create_publisher(Vector3Stamped, "/bench/pong", 10)
    node.create_subscription(Vector3Stamped, "/bench/ping", pub.publish, 10)
    node.get_logger().info("echo ready: /bench/ping -> /bench/pong")
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    except Exception as exc:  # ExternalShutdownException on SIGINT (rclpy's signal handler)
        if type(exc).__name__ != "ExternalShutdownException":
            raise
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
