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
- ``DIAGNOSTICS`` (/diagnostics): reliable, volatile, keep last 10, as every ROS diagnostic tool publishes it.
- ``RECORD_EVENTS`` (the recorder's reader of plan, execution_status, execution_state): reliable, volatile, keep
  last 100; ``RECORD_SAMPLES`` (its reader of the state topics): reliable, keep last 1000, like rosbag2 does for
  reliable writers (every STATE publisher of the stack is reliable): a best-effort reader lost samples on a loaded
  machine, and the replay can reproduce only the states that were recorded.

``TOPICS`` is the one table of the stack's topics: name, type, publisher and subscriber profile, and how the
recorder reads it (None: not recorded). The nodes take their profiles from it (:func:`pub_qos`, :func:`sub_qos`),
the recorder its topics, README's QoS table lists it (tests/unit/test_topics.py checks all three).

A best-effort subscriber is compatible with a reliable publisher (it simply gets no
retransmissions); a reliable subscriber is *not* compatible with a best-effort publisher.
Transient local on the subscriber side needs a transient-local publisher, so ``LATCHED``
subscribers only pair with ``LATCHED`` publishers (every publisher of plan,
execution_status and execution_state uses it).

rclpy's ``QoSProfile`` is long-standing API (Humble, Jazzy, Kilted).
"""

from __future__ import annotations

from dataclasses import dataclass

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["COMMAND", "COMMAND_SUB", "DIAGNOSTICS", "DISPLAY", "LATCHED", "PROFILES", "RECORD_EVENTS", "RECORD_SAMPLES",
           "SENSOR", "STATE", "STATE_SUB", "TOPICS", "Topic", "profile_name", "pub_qos", "sub_qos", "topic"]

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
DIAGNOSTICS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
# tf2's broadcasters: /tf reliable, volatile, depth 100; /tf_static reliable, transient local, depth 1
TF = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.VOLATILE)
TF_STATIC = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
# how the recorder reads a best-effort topic it is asked for (measured tips): best effort, deep
RECORD_MEASUREMENTS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT,
                                 durability=DurabilityPolicy.VOLATILE)
RECORD_EVENTS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)
RECORD_SAMPLES = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.VOLATILE)

PROFILES = {"COMMAND": COMMAND, "COMMAND_SUB": COMMAND_SUB, "LATCHED": LATCHED, "STATE": STATE, "STATE_SUB": STATE_SUB,
            "DISPLAY": DISPLAY, "SENSOR": SENSOR, "DIAGNOSTICS": DIAGNOSTICS, "RECORD_EVENTS": RECORD_EVENTS,
            "RECORD_SAMPLES": RECORD_SAMPLES, "RECORD_MEASUREMENTS": RECORD_MEASUREMENTS, "TF": TF,
            "TF_STATIC": TF_STATIC}


@dataclass(frozen=True)
class Topic:
    name: str                         # relative to the namespace (absolute when it starts with /)
    type: str                         # ROS type name, package/msg/Name
    publisher: QoSProfile
    subscriber: QoSProfile
    record: QoSProfile | None = None  # how the recorder reads it; None: not recorded
    per_chain: bool = False           # in scenes with several chains: <name>/<chain>, one per chain


TOPICS = {t.name: t for t in (
    Topic("valve_command", "jam_interfaces/msg/ValveCommand", COMMAND, COMMAND_SUB, record=COMMAND),
    Topic("target_direction", "geometry_msgs/msg/Vector3Stamped", COMMAND, COMMAND),
    Topic("target_pose", "geometry_msgs/msg/PoseStamped", COMMAND, COMMAND),
    Topic("target_mode", "std_msgs/msg/String", COMMAND, COMMAND),
    Topic("target_stiffness", "std_msgs/msg/Float64", COMMAND, COMMAND),
    Topic("target_shape", "jam_interfaces/msg/ShapeTarget", COMMAND, COMMAND),
    Topic("plan", "jam_interfaces/msg/Plan", LATCHED, LATCHED, record=RECORD_EVENTS),
    Topic("execution_status", "std_msgs/msg/String", LATCHED, LATCHED, record=RECORD_EVENTS),
    Topic("execution_state", "jam_interfaces/msg/ExecutionState", LATCHED, LATCHED, record=RECORD_EVENTS),
    Topic("valve_state", "jam_interfaces/msg/ValveState", STATE, STATE_SUB, record=RECORD_SAMPLES),
    Topic("fiber_stiffness", "jam_interfaces/msg/FiberStiffnessArray", STATE, STATE_SUB, record=RECORD_SAMPLES),
    Topic("actuator_state", "jam_interfaces/msg/ActuatorState", STATE, STATE_SUB, record=RECORD_SAMPLES),
    Topic("actuator_poses", "geometry_msgs/msg/PoseArray", STATE, STATE_SUB, record=RECORD_SAMPLES),
    Topic("membrane_state", "jam_interfaces/msg/MembraneState", STATE, STATE_SUB, record=RECORD_SAMPLES),
    Topic("actuator_path", "nav_msgs/msg/Path", DISPLAY, DISPLAY, record=DISPLAY),
    Topic("markers", "visualization_msgs/msg/MarkerArray", DISPLAY, DISPLAY, record=DISPLAY),
    Topic("membrane_surface", "sensor_msgs/msg/PointCloud2", DISPLAY, DISPLAY, record=DISPLAY),
    Topic("tip_pose_measured", "geometry_msgs/msg/PoseStamped", SENSOR, SENSOR, per_chain=True),
    Topic("model_error", "geometry_msgs/msg/Vector3Stamped", SENSOR, SENSOR, per_chain=True),
    Topic("virtual_board/measured_state", "jam_interfaces/msg/ValveState", STATE, STATE_SUB),
    Topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", DIAGNOSTICS, DIAGNOSTICS),
    Topic("/tf", "tf2_msgs/msg/TFMessage", TF, TF),
    Topic("/tf_static", "tf2_msgs/msg/TFMessage", TF_STATIC, TF_STATIC),
)}


def topic(name: str) -> Topic:
    """The table's entry of topic ``name`` (``<name>/<chain>`` for a per-chain topic); KeyError if none."""
    if name in TOPICS:
        return TOPICS[name]
    base = name.rsplit("/", 1)[0]
    if base in TOPICS and TOPICS[base].per_chain:
        return TOPICS[base]
    raise KeyError(f"topic {name!r} is not in jam_model.qos.TOPICS (the stack's topics: {sorted(TOPICS)})")


def pub_qos(name: str) -> QoSProfile:
    """The profile a publisher of topic ``name`` uses."""
    return topic(name).publisher


def sub_qos(name: str) -> QoSProfile:
    """The profile a subscriber of topic ``name`` uses."""
    return topic(name).subscriber


def profile_name(profile: QoSProfile) -> str:
    """The name of one of the stack's profiles (PROFILES), for tables and messages."""
    return next(n for n, p in PROFILES.items() if p is profile)
