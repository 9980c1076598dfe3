"""Test harness for topic-level integration tests: the nodes run as separate processes.

- executables are resolved as ``ros2 run`` resolves them and started with
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST in the session's own ROS_DOMAIN_ID, output captured
  (``jam_controller.processes``, shared with the demo and benchmarks);
- every wait is bounded and fails with a message saying what did not arrive;
- every process is stopped with SIGINT, then SIGKILL.
"""

from __future__ import annotations

from pathlib import Path

# One implementation for tests, demo and benchmarks; re-exported here for the tests.
from jam_controller.processes import Client, NodeProcess, publish_until, resolve_executable, wait_for  # noqa: F401

REPO = Path(__file__).resolve().parents[1]
SCENES = REPO / "config" / "scenes"


def stamp(msg) -> float:
    """The header stamp of ``msg`` in seconds (the project's conversion, jam_model.node_tools)."""
    from jam_model.frames import stamp_to_seconds

    return stamp_to_seconds(msg.header.stamp)


def in_process_node(node_class, argv=()):
    """A node built in this process in a ROS context of its own (no spin), for unit tests of its
    message handling; a generator for a pytest fixture: yields the node, then destroys it."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context)
    node = node_class(list(argv), context=context)
    try:
        yield node
    finally:
        node.destroy_node()
        context.try_shutdown()
