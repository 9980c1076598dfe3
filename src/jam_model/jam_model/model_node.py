"""model: the measured valve state in, predicted fiber stiffness and actuator shape out.

Subscribes ``valve_state``; on every new valid state publishes, for what the scene names:

- ``fiber_stiffness`` (FiberStiffnessArray): every fiber, from its measured vacuum;
- ``actuator_state`` (ActuatorState) and ``actuator_poses`` (PoseArray of segment tips) for
  the ``actuator`` component;
- ``membrane_state`` (MembraneState) for ``membrane``;

and, for every measured tip on ``tip_pose_measured`` (``tip_pose_measured/<chain>`` with several
chains; the simulated board's motion capture or a lab's, remapped), ``model_error``
(``model_error/<chain>``, geometry_msgs/Vector3Stamped, m): the measured minus the predicted tip,
the prediction from the valve_state at the measurement's stamp (``jam_model.model_error``); and,
at ``display_rate`` (Hz of state time), the display topics: ``actuator_path`` (nav_msgs/Path,
the first chain's centreline), ``markers`` (MarkerArray for RViz) and ``membrane_surface``
(PointCloud2). QoS profiles: ``jam_model.qos``.

A fiber counts as jammed when its vacuum magnitude exceeds ``jam_threshold``; the kinematics
is binary (docs/model.md). ``lock_lengths``: ``rest`` (every jammed fiber locked at its rest
length, the paper's) or ``tracked``: each fiber locks at its stretch in the model's state of the
first valve_state in which it reads jammed (``jam_model.lock_tracker``); fibers already jammed in
a stream's first state are reported as assumed (lock stretch 1). Invalid or stale states are
ignored with a throttled warning; a state older than the last by more than ``restart_threshold``
starts a new stream (``jam_model.stream``), with the locks unknown again.
"""

from __future__ import annotations

import math
import sys

import numpy as np
from rclpy.node import Node

from .errors import ModelError
from .lock_tracker import LOCK_LENGTHS, LockState, follow_state, lock_arrays
from .model_error import PredictionHistory, TipLimits, TipRejection, TipRejections, check_tip
from .measurement import StateError, chain_inputs, chamber_inputs, measured_inputs
from .node_tools import LiveParameters, declare, declare_scene, pose_from_matrix, run_node, stamp_to_seconds
from .qos import pub_qos, sub_qos
from .scene import MEMBRANE_CHAMBER, MEMBRANE_FIBERS
from .stream import DisplayThrottle, StampGate, Verdict
from .channels import fiber_channel

_WARN_PERIOD = 2.0  # s, throttle of repeated warnings


def sample_topics(scene) -> list[str]:
    """The topics a model node on ``scene`` publishes for every valid state (not the display ones):
    what the demo's recorder waits for before the first target."""
    return ["fiber_stiffness"] + (["actuator_state", "actuator_poses"] if scene.has("actuator") else []) + (
        ["membrane_state"] if scene.has("membrane") else [])


class ModelNode(Node):
    def __init__(self, argv, context=None):
        super().__init__("model", namespace="/jam", context=context)
        self.scene = scene = declare_scene(self, argv)
        self.samples = declare(self, "samples_per_segment", 16,
                               "1; centreline samples per segment in actuator_path and markers",
                               low=1, high=1000, integer=True)
        self.curve_points = declare(self, "curve_points", 61,
                                    "1; points of the force-displacement curve (fiber component)",
                                    low=2, high=10000, integer=True)
        self.curve_extension = declare(self, "curve_max_extension", 0.012,
                                       "m; the force-displacement curve spans [0, this] (Fig 2A: 12 mm)",
                                       low=1e-6, high=1.0)
        self.lock_lengths = declare(self, "lock_lengths", "rest", f"lock lengths of the jammed fibers: "
                                    f"{' | '.join(LOCK_LENGTHS)} (rest: at their rest length, the paper's; tracked: "
                                    f"at their length when they jammed, from the valve_state history)")
        if self.lock_lengths not in LOCK_LENGTHS:
            from .node_tools import ConfigurationError

            raise ConfigurationError(f"parameter 'lock_lengths' = {self.lock_lengths!r}: use "
                                     f"{' or '.join(LOCK_LENGTHS)}")
        self.locks = LockState()        # the fibers' locks after the states accepted so far (tracked)
        live = LiveParameters(self)
        self.display = DisplayThrottle(live.declare(
            "display_rate", 20.0, "Hz of state time; rate of the display topics (markers, actuator_path, "
            "membrane_surface); 0 turns them off; at or above the state rate every state is shown",
            self._set_display_rate, low=0.0, high=1000.0))
        self.gate = StampGate(live.declare(
            "restart_threshold", 1.0, "s; a valve_state older than the last by more than this starts a new "
            "stream (restarted driver, replayed bag) instead of being ignored as stale",
            self._set_restart_threshold, low=0.0, high=1e9))
        self._warned: dict[str, float] = {}
        self.tip_limits = TipLimits(scene.frame_id, max_age=live.declare(
            "tip_max_age", 0.5, "s; a measured tip stamped longer ago than this (node clock) is ignored and counted",
            lambda v: self._set_tip_limits(max_age=v), low=0.0, high=1.5), max_lead=live.declare(
            "tip_max_lead", 0.05, "s; a measured tip stamped later than this after the node clock is ignored and "
            "counted (clock offset between the motion capture and this host)",
            lambda v: self._set_tip_limits(max_lead=v), low=0.0, high=1.0))
        self.history = PredictionHistory(span=2.0)      # s of state time, beyond tip_max_age + MAX_STATE_GAP
        self.tip_rejections = TipRejections()
        self._predicted: dict[str, np.ndarray] = {}
        from jam_interfaces.msg import FiberStiffnessArray

        self.fiber_pub = self.create_publisher(FiberStiffnessArray, "fiber_stiffness", pub_qos("fiber_stiffness"))
        topics = ["fiber_stiffness"]
        if scene.has("actuator"):
            from geometry_msgs.msg import PoseArray
            from jam_interfaces.msg import ActuatorState
            from nav_msgs.msg import Path
            from visualization_msgs.msg import MarkerArray

            self.state_pub = self.create_publisher(ActuatorState, "actuator_state", pub_qos("actuator_state"))
            self.poses_pub = self.create_publisher(PoseArray, "actuator_poses", pub_qos("actuator_poses"))
            self.path_pub = self.create_publisher(Path, "actuator_path", pub_qos("actuator_path"))
            self.marker_pub = self.create_publisher(MarkerArray, "markers", pub_qos("markers"))
            topics += ["actuator_state", "actuator_poses", "actuator_path", "markers"]
            self.chains = [(c, scene.chain_segments(c), c.base) for c in scene.chains]
            topics += self._subscribe_tips()
            from .tf_publisher import TfPublisher

            self.tf = TfPublisher(self, scene)
            topics += ["/tf", "/tf_static"]
        if scene.has("membrane"):
            from jam_interfaces.msg import MembraneState
            from sensor_msgs.msg import PointCloud2

            from . import membrane  # noqa: F401  (loaded at start-up, only by scenes that have one)

            self.membrane_pub = self.create_publisher(MembraneState, "membrane_state", pub_qos("membrane_state"))
            self.surface_pub = self.create_publisher(PointCloud2, "membrane_surface", pub_qos("membrane_surface"))
            topics += ["membrane_state", "membrane_surface"]
        from jam_interfaces.msg import ValveState

        self.create_subscription(ValveState, "valve_state", self.on_state, sub_qos("valve_state"))
        self.get_logger().info(f"scene '{scene.name}' components {sorted(scene.components)}: "
                               f"publishing {', '.join(topics)} in frame '{scene.frame_id}'")

    def _subscribe_tips(self) -> list[str]:
        """A measured-tip subscription and a model_error publisher per chain (SENSOR QoS: best effort,
        as motion-capture drivers publish)."""
        from geometry_msgs.msg import PoseStamped, Vector3Stamped

        from .motion_capture import model_error_topic, tip_topic

        names = [c.name for c, _, _ in self.chains]
        self.error_pubs = {}
        topics = []
        for chain in names:
            error_topic, tips = model_error_topic(names, chain), tip_topic(names, chain)
            self.error_pubs[chain] = self.create_publisher(Vector3Stamped, error_topic, pub_qos(error_topic))
            self.create_subscription(PoseStamped, tips, lambda msg, chain=chain: self.on_tip(msg, chain), sub_qos(tips))
            topics.append(model_error_topic(names, chain))
        return topics

    def _set_tip_limits(self, **changes) -> None:
        from dataclasses import replace

        self.tip_limits = replace(self.tip_limits, **changes)

    def _set_display_rate(self, rate: float) -> None:
        self.display.rate = float(rate)
        self.display.reset()

    def _set_restart_threshold(self, threshold: float) -> None:
        self.gate.restart_threshold = float(threshold)

    def warn(self, key: str, text: str) -> None:
        now = self.get_clock().now().nanoseconds * 1e-9
        if now - self._warned.get(key, -math.inf) >= _WARN_PERIOD:
            self._warned[key] = now
            self.get_logger().warning(text)

    # ------------------------------------------------------------------ input
    def on_state(self, msg) -> None:
        try:
            stamp = stamp_to_seconds(msg.header.stamp)
            verdict = self.gate.judge(stamp)
            if verdict is Verdict.STALE:
                self.warn("stale", f"ignoring a valve_state stamped {stamp:.6f} s, older than the last "
                                   f"({self.gate.last:.6f} s) by at most restart_threshold")
                return
            fibers = measured_inputs(self.scene, list(msg.fiber_names), list(msg.fiber_pressure),
                                     self.scene.jam_threshold)
            chambers = chamber_inputs(self.scene, list(msg.chamber_names), list(msg.chamber_pressure))
            if verdict is Verdict.RESTART:
                self.display.reset()
            locks = self._next_locks(verdict, fibers, chambers, stamp)
            show = self.display.due(stamp)
            outputs = self.predict(msg, fibers, chambers, display=show, locks=locks)
        except (StateError, ModelError) as exc:
            self.warn("invalid", f"ignoring a valve_state: {exc}")
            return
        except Exception as exc:  # never die on a message
            self.warn("error", f"ignoring a valve_state: {type(exc).__name__}: {exc}")
            return
        if verdict is Verdict.RESTART:
            self.get_logger().info(f"valve_state stream restarted: {stamp:.6f} s after {self.gate.last:.6f} s")
        self.gate.accept(stamp)
        self.locks = locks
        if self._predicted:
            self.history.add(stamp, self._predicted)
        if show:
            self.display.shown(stamp)
        for publisher, message in outputs:
            publisher.publish(message)

    def on_tip(self, msg, chain: str) -> None:
        """A measured tip: model_error = measured - predicted (from the state at its stamp), or ignored and counted."""
        try:
            stamp = stamp_to_seconds(msg.header.stamp)
            p, q = msg.pose.position, msg.pose.orientation
            position = (float(p.x), float(p.y), float(p.z))
            now = self.get_clock().now().nanoseconds * 1e-9
            reason = check_tip(stamp, msg.header.frame_id, position, (q.x, q.y, q.z, q.w), now, self.tip_limits)
            found = self.history.at(stamp) if reason is None else None
            if reason is None and (found is None or chain not in found[1]):
                reason = TipRejection.NO_STATE
            if reason is not None:
                self._refuse_tip(chain, reason, msg.header.frame_id, stamp, now)
                return
            error = np.asarray(position) - found[1][chain]
            from geometry_msgs.msg import Vector3Stamped

            out = Vector3Stamped(header=self.header_of(msg))
            out.vector.x, out.vector.y, out.vector.z = (float(v) for v in error)
        except Exception as exc:  # never die on a message
            self.warn("tip-error", f"ignoring a tip_pose_measured: {type(exc).__name__}: {exc}")
            return
        self.error_pubs[chain].publish(out)

    def _refuse_tip(self, chain: str, reason: TipRejection, frame_id: str, stamp: float, now: float) -> None:
        total = self.tip_rejections.add(reason)
        detail = {TipRejection.WRONG_FRAME: f" (frame {frame_id[:40]!r}, expected {self.scene.frame_id!r})",
                  TipRejection.FUTURE: f" ({stamp - now:.3g} s ahead of this node's clock)",
                  TipRejection.TOO_OLD: f" ({now - stamp:.3g} s old, tip_max_age {self.tip_limits.max_age:g} s)",
                  }.get(reason, "")
        self.warn(f"tip:{reason.name}", f"ignoring a measured tip of chain {chain!r}: {reason.value}{detail}; "
                                        f"{total} ignored so far ({self.tip_rejections.summary()})")

    def _next_locks(self, verdict, fibers, chambers, stamp: float) -> LockState:
        """The locks after this state (not kept until its outputs are made); a new stream starts unknown."""
        if self.lock_lengths != "tracked":
            return self.locks
        return follow_state(LockState() if verdict is Verdict.RESTART else self.locks, self.scene, fibers, chambers,
                            stamp)

    # ------------------------------------------------------------------ prediction
    def header_of(self, msg):
        """A new header: the state's stamp in the scene's frame (the incoming message is never changed)."""
        from builtin_interfaces.msg import Time
        from std_msgs.msg import Header

        stamp = msg.header.stamp
        return Header(stamp=Time(sec=stamp.sec, nanosec=stamp.nanosec), frame_id=self.scene.frame_id)

    def predict(self, msg, fibers, chambers, display: bool = True, locks: LockState | None = None) -> list:
        """Every message to publish for this state (display topics only if ``display``; ``locks``: the
        fibers' locks, default the node's); nothing is published if any part fails."""
        locks = self.locks if locks is None else locks
        models = self.chain_models(fibers, chambers, display, locks) if self.scene.has("actuator") else []
        self._predicted = {chain.name: np.array(m.pose.tips[-1][:3, 3]) for (chain, _, _), m in zip(
            getattr(self, "chains", []), models)}
        loads = {name: load for m in models for name, load in m.loads.items()}
        out = [(self.fiber_pub, self.fiber_message(msg, fibers, loads))]
        if self.scene.has("actuator"):
            out.extend(self.actuator_messages(msg, fibers, chambers, display, models, locks))
        if self.scene.has("membrane"):
            out.extend(self.membrane_messages(msg, fibers, chambers, display))
        return out

    def chain_models(self, fibers, chambers, display: bool, locks: LockState | None = None) -> list:
        """Every chain's pose (the scene's segment model, with the tracked locks) and its fibers' loads
        (equilibrium model)."""
        from .chain_model import chain_model, chain_vacuums

        tracked = self.lock_lengths == "tracked"
        models = []
        for chain, segments, base in self.chains:
            patterns, pressures = chain_inputs(segments, fibers, chambers)
            models.append(chain_model(self.scene, segments, patterns, pressures, chain_vacuums(segments, fibers),
                                      base=base, samples_per_segment=self.samples if display else 0,
                                      with_loads=True,
                                      lock_stretch=lock_arrays(segments, locks or self.locks) if tracked else None))
        return models

    def fiber_message(self, msg, fibers, loads=None):
        from jam_interfaces.msg import FiberStiffness, FiberStiffnessArray

        from .fiber import fiber_force, fiber_stiffness

        array = FiberStiffnessArray(header=self.header_of(msg), segment_model=self.scene.segment_model)
        params = self.scene.fiber
        first_vacuum = None
        for name, (jammed, vacuum) in fibers.items():
            k = fiber_stiffness(params, vacuum_pa=vacuum)
            item = FiberStiffness(name=name, jammed=jammed, vacuum_pressure=-vacuum,
                                  jammed_stiffness=k.jammed, unjammed_stiffness=k.unjammed,
                                  slip_force=k.slip_force, post_slip_stiffness=k.post_slip,
                                  stiffness=k.jammed if jammed else k.unjammed)
            load = (loads or {}).get(name)
            if load is not None:
                item.taut, item.extension, item.tension = load.taut, load.extension, load.tension
                item.slip_tension, item.slip_usage = load.slip_tension, load.usage
            else:   # not in a chain (fiber scene, membrane): unloaded
                from .slip import slip_tension

                item.slip_tension = float(slip_tension(params, vacuum if jammed else 0.0))
            array.fibers.append(item)
            if first_vacuum is None:
                first_vacuum = vacuum if jammed else 0.0
        if self.scene.has("fiber") and first_vacuum is not None:
            x = np.linspace(0.0, self.curve_extension, self.curve_points)
            array.curve_extension = x.tolist()
            array.curve_force = np.asarray(fiber_force(params, vacuum_pa=first_vacuum, extension_m=x)).tolist()
        return array

    def actuator_messages(self, msg, fibers, chambers, display: bool = True, models=None,
                          locks: LockState | None = None) -> list:
        from geometry_msgs.msg import Point, Pose, PoseArray, PoseStamped
        from jam_interfaces.msg import ActuatorState, SegmentState
        from nav_msgs.msg import Path
        from visualization_msgs.msg import Marker, MarkerArray

        header = self.header_of(msg)
        locks = self.locks if locks is None else locks
        if models is None:
            models = self.chain_models(fibers, chambers, display, locks)
        state = ActuatorState(header=header, segment_model=self.scene.segment_model)
        self._lock_fields(state, fibers, locks)
        poses = PoseArray(header=header)
        path = Path(header=header)
        markers = MarkerArray()
        for index, (chain, segments, base) in enumerate(self.chains):
            fk = models[index].pose
            pressures = [chambers[seg.name] for seg in segments]
            for i, seg in enumerate(segments):
                item = SegmentState(name=seg.name, mode=int(fk.mode[i]), chamber_pressure=float(pressures[i]),
                                    stretch=float(fk.stretch[i]), curvature=float(fk.curvature[i]),
                                    bend_direction=float(fk.direction[i]), bend_angle=float(fk.bend_angle[i]),
                                    arc_length=float(fk.arc_length[i]))
                pose_from_matrix(fk.tips[i], item.tip)
                state.segments.append(item)
                tip_pose = Pose()
                pose_from_matrix(fk.tips[i], tip_pose)
                poses.poses.append(tip_pose)
            chain_tip = Pose()
            pose_from_matrix(fk.tips[-1], chain_tip)
            state.chain_tips.append(chain_tip)
            if index == 0:
                state.tip = chain_tip
            if not display:
                continue
            if index == 0:
                for point in fk.centreline:
                    ps = PoseStamped(header=header)
                    ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = (float(v) for v in point)
                    ps.pose.orientation.w = 1.0
                    path.poses.append(ps)
            line = Marker(header=header, ns="centreline", id=index, type=Marker.LINE_STRIP,
                          action=Marker.ADD)
            line.scale.x = 2 * segments[0].fiber_radius
            line.color.r, line.color.g, line.color.b, line.color.a = 0.9, 0.5, 0.1, 0.8
            line.pose.orientation.w = 1.0
            line.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in fk.centreline]
            tip = Marker(header=header, ns="tip", id=index, type=Marker.SPHERE, action=Marker.ADD)
            pose_from_matrix(fk.tips[-1], tip.pose)
            tip.scale.x = tip.scale.y = tip.scale.z = 0.01
            tip.color.g, tip.color.a = 0.8, 1.0
            markers.markers.extend([line, tip])
        self._strain_fields(state, fibers, models)
        out = [(self.state_pub, state), (self.poses_pub, poses)]
        if display:
            out += [(self.path_pub, path), (self.marker_pub, markers), (self.tf.pub, self.tf.message(header, models))]
        return out

    def _strain_fields(self, state, fibers, models) -> None:
        """ActuatorState's strain fields: every segment fiber's strain from its segment's state (the
        fiber_names order of the lock fields), and whether a jammed one is past the scene's limit."""
        from .lock_kinematics import fiber_stretch

        over = False
        for index, (_, segments, _) in enumerate(self.chains):
            fk = models[index].pose
            for i, seg in enumerate(segments):
                strain = fiber_stretch(seg.fiber_angles, fk.curvature[i], fk.direction[i], fk.arc_length[i],
                                       seg.length, seg.fiber_radius) - 1.0
                state.fiber_strain.extend(float(e) for e in strain)
                over = over or any(fibers[fiber_channel(seg.name, j)][0] and e > self.scene.strain_limit
                                   for j, e in enumerate(strain))
        state.fiber_strain_limit = float(self.scene.strain_limit)
        state.strain_over_limit = bool(over)

    def _lock_fields(self, state, fibers, locks: LockState) -> None:
        """ActuatorState's lock fields: every segment fiber's lock stretch (0 free), assumed or seen."""
        tracked = self.lock_lengths == "tracked"
        state.lock_lengths = state.LOCKS_TRACKED if tracked else state.LOCKS_REST
        for _, segments, _ in self.chains:
            for seg in segments:
                for j in range(len(seg.fiber_angles)):
                    name = fiber_channel(seg.name, j)
                    lock = locks.locks.get(name) if tracked else None
                    state.fiber_names.append(name)
                    state.fiber_lock_stretch.append(0.0 if not fibers[name][0] else 1.0 if lock is None
                                                    else lock.stretch)
                    state.fiber_lock_assumed.append(bool(lock is not None and lock.assumed))
        state.locks_assumed = any(state.fiber_lock_assumed)

    def membrane_messages(self, msg, fibers, chambers, display: bool = True) -> list:
        from jam_interfaces.msg import MembraneState
        from sensor_msgs.msg import PointCloud2, PointField

        from .membrane import membrane_shape_for_pattern

        spec = self.scene.membrane
        jammed = {name: fibers[name][0] for name in MEMBRANE_FIBERS}
        stretch = spec.free_stretch(chambers[MEMBRANE_CHAMBER])
        shape = membrane_shape_for_pattern(jammed, stretch, spec.thickness, radius=spec.radius, n=spec.samples)
        case = shape.case
        header = self.header_of(msg)
        k1, k2 = shape.principal_curvatures
        state = MembraneState(header=header, shape_class=case, stretch=float(stretch),
                              principal_curvature_1=float(k1), principal_curvature_2=float(k2),
                              gaussian_curvature=float(shape.gaussian), mean_curvature=float(shape.mean))
        if not display:
            return [(self.membrane_pub, state)]
        points = np.ascontiguousarray(shape.points, dtype=np.float32)
        cloud = PointCloud2(header=header, height=1, width=int(points.shape[0]), is_dense=True,
                            is_bigendian=False, point_step=12, row_step=12 * int(points.shape[0]))
        cloud.fields = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                        for i, n in enumerate("xyz")]
        cloud.data = points.tobytes()
        return [(self.membrane_pub, state), (self.surface_pub, cloud)]


def main(args=None) -> int:
    return run_node(ModelNode, args, name="model")


if __name__ == "__main__":
    sys.exit(main())
