"""Record a running stack into a rosbag2 bag (MCAP storage) from an rclpy node, with ``rosbags``.

rosbag2 itself is not among the PyPI wheels; ``rosbags`` (pure Python, pinned) writes the same
format: a folder with ``metadata.yaml`` and one ``.mcap`` file, which ``ros2 bag play``,
``ros2 bag info`` and Foxglove open. Messages are recorded as the serialized CDR bytes rclpy
receives (``raw=True`` subscriptions), so nothing is converted. The writer needs the message
definitions to store them in the file: the standard types come from rosbags' own type store,
``jam_interfaces`` types are registered from the installed ``.msg`` files.

A connection is added on a topic's first message, so a bag lists only the topics that had data.
The scene's parameter file is kept in the bag's ``custom_data`` (``scene``, ``scene_file``) so
a replay can rebuild the same model (``jam_controller.replay``).

A bag can start at its first ``valve_state`` (``start_at``): discovery under load matched the
recorder to the model's writers up to 2 s before the driver's, and a bag that holds model
outputs of states it lacks cannot be replayed. Nothing is written before that state, and
stamped messages (the model's outputs) stamped before it are left out, so every output in the
bag has its input in it. ``wait_until_recording`` waits for chosen topics to be in the bag, so a
run can begin once its recording has.
"""

from __future__ import annotations

import threading
from pathlib import Path

from rclpy.qos import QoSProfile, ReliabilityPolicy

from jam_model.qos import RECORD_MEASUREMENTS, RECORD_SAMPLES, TOPICS, topic as topic_entry

from .processes import package_prefix, wait_for

__all__ = ["RECORDED_TOPICS", "Recorder", "typestore"]

#: topic (relative to the node's namespace) -> ROS type name; what ``make demo`` and ``target --record`` keep: the
#: topics of jam_model.qos.TOPICS that have a recorder profile. Plan, execution_status and execution_state are
#: latched where the planner publishes them; a recorder started before the run needs no history, and a volatile
#: reliable reader matches a transient-local or a volatile writer (RECORD_EVENTS). State topics are read reliably
#: with a deep queue (RECORD_SAMPLES): the replay can reproduce only the states that were recorded.
RECORDED_TOPICS = {name: t.type for name, t in TOPICS.items() if t.record is not None}



def record_qos(name: str) -> QoSProfile:
    """How the recorder reads topic ``name``: the table's record profile; a best-effort deep reader for a
    best-effort topic the table does not record by default (measured tips); else RECORD_SAMPLES."""
    try:
        entry = topic_entry(name)
    except KeyError:
        return RECORD_SAMPLES
    if entry.record is not None:
        return entry.record
    return RECORD_MEASUREMENTS if entry.publisher.reliability == ReliabilityPolicy.BEST_EFFORT else RECORD_SAMPLES


def offered_qos(name: str):
    """The QoS the stack's writer of topic ``name`` offers (jam_model.qos), as rosbag2 metadata keeps it, so
    that ``ros2 bag play`` offers the same (a latched plan and status stay latched); () if unknown."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    try:
        qos = topic_entry(name).publisher
    except KeyError:
        return ()

    def duration(d) -> QosTime:
        ns = int(d.nanoseconds)
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)

    return (Qos(QosHistory[qos.history.name], int(qos.depth), QosReliability[qos.reliability.name],
                QosDurability[qos.durability.name], duration(qos.deadline), duration(qos.lifespan),
                QosLiveliness[qos.liveliness.name], duration(qos.liveliness_lease_duration),
                bool(qos.avoid_ros_namespace_conventions)),)


def typestore():
    """rosbags' Kilted type store plus every jam_interfaces message, from the installed .msg files."""
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    store = get_typestore(Stores.ROS2_KILTED)
    folder = package_prefix("jam_interfaces") / "share" / "jam_interfaces" / "msg"
    types = {}
    for path in sorted(folder.glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(encoding="utf-8"), f"jam_interfaces/msg/{path.stem}"))
    store.register(types)
    return store


def _header_stamp(data: bytes, cls) -> tuple[int, int]:
    from rclpy.serialization import deserialize_message

    stamp = deserialize_message(bytes(data), cls).header.stamp
    return int(stamp.sec), int(stamp.nanosec)


def _message_class(type_name: str):
    from importlib import import_module

    package, _, name = type_name.split("/")
    return getattr(import_module(f"{package}.msg"), name)


class Recorder:
    """Subscribe to ``topics`` on ``node`` and write every message to a new bag at ``path``."""

    def __init__(self, node, path: str | Path, topics: dict[str, str] | None = None,
                 scene_file: str | Path | None = None, start_at: str | None = None):
        from rosbags.rosbag2 import StoragePlugin, Writer

        self.path = Path(path)
        topics = topics or RECORDED_TOPICS
        if start_at is not None and start_at not in topics:
            raise ValueError(f"start_at {start_at!r} is not among the recorded topics {sorted(topics)}")
        if self.path.exists():
            raise FileExistsError(f"{self.path} exists: a bag is written to a new folder")
        self._node = node
        self._store = typestore()
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        if scene_file is not None:
            self.set_scene(scene_file)
        self._writer.open()
        self._lock = threading.Lock()
        self._connections: dict[str, object] = {}
        self.counts: dict[str, int] = {}
        self._subscriptions = []
        self._names: dict[str, str] = {}       # topic -> its fully qualified name
        self._start_at = start_at
        self.start_stamp: tuple[int, int] | None = None     # (s, ns) of the bag's first start_at message
        self.left_out = 0       # messages received before the start or stamped before it
        self._classes = {t: _message_class(n) for t, n in topics.items()}
        # topics whose messages carry a header: checked against the start stamp until one passes
        self._unchecked = {t for t, cls in self._classes.items()
                           if start_at is not None and t != start_at and hasattr(cls, "header")}
        for topic, type_name in topics.items():
            qos = record_qos(topic)
            subscription = node.create_subscription(
                self._classes[topic], topic, lambda data, t=topic, n=type_name: self._write(t, n, data),
                qos, raw=True)
            self._names[topic] = subscription.topic_name
            self._subscriptions.append(subscription)

    def set_scene(self, scene_file: str | Path) -> None:
        """Keep the scene file (its path and text) in the bag's custom_data, for the replay."""
        self._writer.set_custom_data("scene_file", str(scene_file))
        self._writer.set_custom_data("scene", Path(scene_file).read_text(encoding="utf-8"))

    def _started(self, topic: str, data: bytes) -> bool:
        """Whether this message belongs in the bag (called under the lock)."""
        if self._start_at is None:
            return True
        if self.start_stamp is None:
            if topic != self._start_at:
                return False
            self.start_stamp = _header_stamp(data, self._classes[topic])
            return True
        if topic in self._unchecked:
            if _header_stamp(data, self._classes[topic]) < self.start_stamp:
                return False
            self._unchecked.discard(topic)       # stamps only grow from here on
        return True

    def _write(self, topic: str, type_name: str, data: bytes) -> None:
        stamp = self._node.get_clock().now().nanoseconds
        with self._lock:
            if self._writer is None:
                return
            if not self._started(topic, data):
                self.left_out += 1
                return
            connection = self._connections.get(topic)
            if connection is None:
                connection = self._connections[topic] = self._writer.add_connection(
                    self._names[topic], type_name, typestore=self._store, offered_qos_profiles=offered_qos(topic))
            self._writer.write(connection, stamp, bytes(data))
            self.counts[topic] = self.counts.get(topic, 0) + 1

    def wait_until_recording(self, topics, timeout: float) -> None:
        """Block until every topic of ``topics`` has a message in the bag (another thread spins the node)."""
        topics = list(topics)
        wait_for(lambda: all(self.counts.get(t, 0) for t in topics), timeout,
                 f"{', '.join(topics)} in the bag {self.path} (recorded so far: {dict(self.counts)})")

    def close(self) -> dict[str, int]:
        """Stop recording and finish the bag; returns the number of messages per topic."""
        with self._lock:
            writer, self._writer = self._writer, None
        for subscription in self._subscriptions:
            self._node.destroy_subscription(subscription)
        self._subscriptions = []
        if writer is not None:
            writer.close()
        return dict(self.counts)
