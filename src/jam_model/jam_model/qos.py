"""Named QoS profiles of the stack's topics: one owner, used by every node, tool and test.

Each profile, the topics that use it, and why:

- ``COMMAND`` (valve_command, target_*): reliable, volatile, keep last 10: a command must arrive, and a stale
  command replayed into a restarted driver would move hardware, so a late joiner gets nothing old.
- ``COMMAND_SUB`` (valve_command, the driver's reader): best effort, volatile, keep last 100: a held command is
  resent as a heartbeat (10 per watchdog period), so a lost sample is replaced by the next; a reliable reader
  holds every later sample back until a lost one is repaired, which took 2-4 s on Fast DDS at 10 % packet loss
  (its writers announce every 3 s) and vented held plans through the 1 s watchdog. Best effort matches any
  writer; the depth absorbs a burst of another publisher's commands without dropping the heartbeats.
- ``LATCHED`` (plan, execution_status, execution_state): reliable, transient local, depth 1: a late subscriber (a
  tool, RViz, a recorder) receives the last plan and the last outcome at once.
- ``STATE`` (valve_state, actuator_state, actuator_poses, fiber_stiffness, membrane_state; publishers): reliable,
  volatile, keep last 100: each measured sample carries the ack of the last command (``last_sequence``) and each
  model output is recorded and replayed sample for sample; at 100 Hz on one machine reliability costs little,
  and a late joiner only wants the next sample. The writer's history is what a reliable reader can still get
  after a stall: 100 samples are 1 s at 100 Hz (with 10, a recorder in a loaded process lost a quarter of the
  valve states).
- ``STATE_SUB`` (the same topics; subscribers): best effort, volatile, keep last 10: compatible with a ``STATE``
  publisher and with a sensor-data (best-effort) one, e.g. a hardware driver or a bag player that offers best
  effort.
- ``DISPLAY`` (markers, actuator_path, membrane_surface): reliable, volatile, keep last 1: for people and RViz, at
  ``display_rate``; only the newest picture matters.
- ``SENSOR`` (tip_pose_measured[/<chain>], publisher and subscribers; model_error[/<chain>], publisher): best
  effort, volatile, keep last 10 (rclpy's sensor data profile, depth 10): a motion-capture pose is a stream at
  100 Hz or more where only new samples matter; a lab's mocap driver (vrpn_mocap, mocap4ros2) publishes best
  effort, and a reliable reader would not match it.

A best-effort subscriber is compatible with a reliable publisher (it simply gets no
retransmissions); a reliable subscriber is *not* compatible with a best-effort publisher.
Transient local on the subscriber side needs a transient-local publisher, so ``LATCHED``
subscribers only pair with ``LATCHED`` publishers (every publisher of plan,
execution_status and execution_state uses it).

rclpy's ``QoSProfile`` is long-standing API (Humble, Jazzy, Kilted).
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["COMMAND", "COMMAND_SUB", "DISPLAY", "LATCHED", "PROFILES", "SENSOR", "STATE", "STATE_SUB",
           "TOPIC_PROFILES"]

COMMAND = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
COMMAND_SUB = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
STATE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.VOLATILE)
STATE_SUB = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)
DISPLAY = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
SENSOR = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.BEST_EFFORT,
                    durability=DurabilityPolicy.VOLATILE)

PROFILES = {"COMMAND": COMMAND, "COMMAND_SUB": COMMAND_SUB, "LATCHED": LATCHED, "STATE": STATE, "STATE_SUB": STATE_SUB,
            "DISPLAY": DISPLAY, "SENSOR": SENSOR}

#: topic (relative to the namespace) -> (publisher profile, subscriber profile)
TOPIC_PROFILES = {
    "valve_command": (COMMAND, COMMAND_SUB),
    "target_direction": (COMMAND, COMMAND),
    "target_pose": (COMMAND, COMMAND),
    "target_mode": (COMMAND, COMMAND),
    "target_stiffness": (COMMAND, COMMAND),
    "target_shape": (COMMAND, COMMAND),
    "plan": (LATCHED, LATCHED),
    "execution_status": (LATCHED, LATCHED),
    "execution_state": (LATCHED, LATCHED),
    "valve_state": (STATE, STATE_SUB),
    "actuator_state": (STATE, STATE_SUB),
    "actuator_poses": (STATE, STATE_SUB),
    "fiber_stiffness": (STATE, STATE_SUB),
    "membrane_state": (STATE, STATE_SUB),
    "actuator_path": (DISPLAY, DISPLAY),
    "markers": (DISPLAY, DISPLAY),
    "membrane_surface": (DISPLAY, DISPLAY),
    # Per chain in scenes with several: tip_pose_measured/<chain>, model_error/<chain>, same profiles.
    "tip_pose_measured": (SENSOR, SENSOR),
    "model_error": (SENSOR, SENSOR),
}
