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
from jam_controller.processes import Client, NodeProcess, resolve_executable, wait_for  # noqa: F401

REPO = Path(__file__).resolve().parents[1]
SCENES = REPO / "config" / "scenes"
