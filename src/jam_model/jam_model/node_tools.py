"""What every node of the stack does the same way: start, read its scene, stop.

This is the only module of jam_model that imports rclpy; the physics modules never do.
Works on Humble, Jazzy and Kilted (only long-standing rclpy APIs are used).
"""

from __future__ import annotations

import sys
from typing import Any, Callable, Sequence

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node

from .errors import ModelError
from .frames import pose_from_matrix, stamp_to_seconds  # the nodes' message helpers, kept importable from here
from .scene import Scene, default_scene, read_parameter_file, scene_from_parameters

__all__ = ["ConfigurationError", "LiveParameters", "declare", "declare_scene", "params_files", "pose_from_matrix", "run_node",
           "stamp_to_seconds", "subscribe_newest"]


class ConfigurationError(Exception):
    """A parameter or scene the node cannot start with; its message is the one log line."""


def params_files(argv: Sequence[str]) -> list[str]:
    """The ``--params-file`` paths among ROS arguments, in order."""
    files = []
    in_ros = False
    it = iter(argv)
    for arg in it:
        if arg == "--ros-args":
            in_ros = True
        elif arg == "--":
            in_ros = False
        elif in_ros and arg == "--params-file":
            files.append(next(it, ""))
    return files


def declare(node: Node, name: str, default: Any, description: str, *, low: float | None = None,
            high: float | None = None, integer: bool = False, read_only: bool = True) -> Any:
    """Declare one node parameter with a descriptor (unit in the description, range) and return its value."""
    if read_only and "read-only" not in description:
        description += " (read-only)"
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    if low is not None and high is not None:
        if integer:
            descriptor.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
        else:
            descriptor.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]
    try:
        value = node.declare_parameter(name, default, descriptor).value
    except Exception as exc:  # rclpy raises several types for bad overrides
        raise ConfigurationError(f"parameter {name!r}: {exc}".splitlines()[0]) from exc
    if low is not None and not integer and isinstance(value, float) and not (low <= value <= (high if high is not None else value)):
        raise ConfigurationError(f"parameter {name!r} = {value} is outside [{low}, {high}]")
    return value


_SCENE_DESCRIPTIONS = {
    "pressure_max": "Pa gauge; safe maximum chamber pressure, below every segment's limit point",
    "limit_margin": "1; fraction of the limit-point pressure kept as margin",
    "nominal_pressure": "Pa gauge; chamber pressure for direction targets without a bend angle",
    "vacuum_pressure": "Pa gauge; vacuum level for jammed fibers, in (-E, 0)",
    "jam_threshold": "Pa; a fiber counts as jammed when its |sleeve pressure| exceeds this",
    "frame_id": "base frame of every pose the stack publishes",
    "strain_limit": "1; largest strain of a jammed fiber a plan may ask for (Note S1: 0.1), in (0, 1)",
    "vacuum_fit_max": "Pa; largest vacuum magnitude a plan may use, the top of eq 6's fitted range (40 kPa)",
    "calibration.parameters": "the constants a calibration fitted (docs/calibration.md)",
    "calibration.covariance": "SI units squared; covariance of the fitted constants, row-major",
    "calibration.date": "when the calibration was fitted (ISO 8601, UTC)",
    "calibration.data": "what the calibration was fitted to",
    "calibration.samples": "1; samples the calibration was fitted to",
    "calibration.rms_residual": "m; rms tip distance the calibration left",
    "calibration.mocap_frame": "frame of the motion capture the calibration registered",
    "calibration.mocap_xyz": "m; the base frame's origin in the mocap frame",
    "calibration.mocap_rpy": "rad; the base frame's roll-pitch-yaw in the mocap frame (fixed axes x, y, z)",
}
_SUFFIX_UNITS = {
    "fiber_angles": "rad, fiber angles in the segment base xy-plane from x, CCW about z",
    "length": "m, rest length", "inner_radius": "m, chamber inner radius R (eq 28)",
    "wall_thickness": "m, wall thickness T (eq 28)", "fiber_radius": "m, radius r of the fibers (eq 29)",
    "base_xyz": "m, chain base position in the scene base frame",
    "base_rpy": "rad, chain base roll-pitch-yaw in the scene base frame",
}


def declare_scene(node: Node, argv: Sequence[str]) -> Scene:
    """Validate the scene file(s) given with ``--params-file``, declare the scene's parameters
    (so ``-p key:=value`` overrides them and they can be read back), and build the Scene.

    No parameter file: the default scene (one segment, 8 fibers). Any problem raises
    ConfigurationError with a one-line reason.
    """
    flat: dict[str, Any] = {}
    files = params_files(argv)
    try:
        for path in files:
            scene_part, _ = read_parameter_file(path)
            flat.update(scene_part)
        scene = scene_from_parameters(flat, source=", ".join(files)) if files else default_scene()
    except ModelError as exc:
        raise ConfigurationError(str(exc)) from exc
    values: dict[str, Any] = {}
    for key, default in scene.to_parameters().items():
        if isinstance(default, (list, tuple)) and not default:
            values[key] = []  # an empty array has no ROS type to declare; nothing to override
            continue
        leaf = key.rsplit(".", 1)[-1]
        description = _SCENE_DESCRIPTIONS.get(key) or _SUFFIX_UNITS.get(leaf) or "scene parameter, SI units (docs/scenes.md)"
        descriptor = ParameterDescriptor(description=description, read_only=True, dynamic_typing=True)
        try:
            values[key] = node.declare_parameter(key, default, descriptor).value
        except Exception as exc:
            raise ConfigurationError(f"scene parameter {key!r}: {exc}".splitlines()[0]) from exc
    try:
        return scene_from_parameters(values, source="parameters")
    except ModelError as exc:
        raise ConfigurationError(str(exc)) from exc


def subscribe_newest(node: Node, msg_type, topic: str, callback: Callable[[Any], None], qos,
                     on_dropped: Callable[[], None]):
    """A subscription on which the newest message wins: when messages come faster than ``callback``
    handles them, the ones still queued behind the newest are taken and dropped (``on_dropped`` once
    each). The executor hands over one message per wait; taking the rest in the callback (rclpy's own
    take, as its executors call it) is what lets the newest win without a second thread."""
    holder = {}

    def newest(msg):
        subscription = holder["subscription"]
        while True:
            try:
                with subscription.handle:
                    taken = subscription.handle.take_message(subscription.msg_type, subscription.raw)
            except Exception:   # an API this rclpy does not have: handle the one we were given
                return msg
            if taken is None:
                return msg
            on_dropped()
            msg = taken[0]

    holder["subscription"] = node.create_subscription(msg_type, topic, lambda msg: callback(newest(msg)), qos)
    return holder["subscription"]


class LiveParameters:
    """The writable parameters of a node, applied at run time by one on-set callback.

    rclpy checks type, range and read-only against the descriptors before the callback runs; each
    registered ``check`` adds what a range cannot say (one value against another, a driver's
    timeout) and returns a reason to refuse, or None. A change is checked whole and then applied
    whole: a refused batch changes nothing.
    """

    def __init__(self, node: Node):
        self._node = node
        self._entries: dict[str, tuple[Callable[[Any], str | None] | None, Callable[[Any], None]]] = {}
        node.add_on_set_parameters_callback(self._on_set)

    def declare(self, name: str, default: Any, description: str, apply: Callable[[Any], None], *,
                check: Callable[[Any], str | None] | None = None, **limits) -> Any:
        """Declare a writable parameter (description says it applies at run time) and return its value."""
        value = declare(self._node, name, default, description + " (applied at run time)", read_only=False, **limits)
        if check is not None:
            reason = check(value)
            if reason:
                raise ConfigurationError(f"parameter {name!r} = {value!r}: {reason}")
        self._entries[name] = (check, apply)
        return value

    def add_check(self, name: str, check: Callable[[Any], str | None]) -> None:
        """Add the run-time check of a parameter declared before what it is checked against."""
        self._entries[name] = (check, self._entries[name][1])

    def _on_set(self, parameters):
        from rcl_interfaces.msg import SetParametersResult

        for p in parameters:
            entry = self._entries.get(p.name)
            if entry is None or entry[0] is None:
                continue
            reason = entry[0](p.value)
            if reason:
                return SetParametersResult(successful=False, reason=f"{p.name} = {p.value!r} refused: {reason}")
        for p in parameters:
            entry = self._entries.get(p.name)
            if entry is not None:
                entry[1](p.value)
                self._node.get_logger().info(f"parameter {p.name} set to {p.value!r}")
        return SetParametersResult(successful=True)


def make_executor(context):
    """rclpy's EventsExecutor where this rclpy has it (Kilted and newer), else the single-threaded one.

    The single-threaded executor rebuilds its wait set on every spin: with the planner's ~30 entities
    (parameter services, the action server, QoS event handlers) that is ~0.4 ms per message here,
    more than its own planning. ``JAM_EXECUTOR=single`` forces the single-threaded executor.
    """
    import os

    from rclpy.executors import SingleThreadedExecutor

    if os.environ.get("JAM_EXECUTOR", "events") != "single":
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            pass
        else:
            return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


_RCLPY_PARAMETERS = {"use_sim_time", "start_type_description_service"}   # every rclpy node's own
_BUILDING_FOR_USAGE = False


def building_for_usage() -> bool:
    """True while a node is built only to print its parameters (--help): it must start nothing."""
    return _BUILDING_FOR_USAGE


def _wants_help(argv: Sequence[str]) -> bool:
    """-h or --help among the arguments before --ros-args (the node's own, not ROS's)."""
    own = list(argv[:argv.index("--ros-args")]) if "--ros-args" in argv else list(argv)
    return any(a in ("-h", "--help") for a in own)


def print_usage(make_node: Callable[[Sequence[str]], Node], argv: Sequence[str], name: str) -> int:
    """Print how to run the node and every parameter it declares (default or the given value, its
    description with units, read-only or live, range), from the declarations themselves; exit code 0.
    The node is built without starting anything (``autostart:=false`` for a driver), then destroyed."""
    from rclpy.signals import SignalHandlerOptions

    global _BUILDING_FOR_USAGE
    ros = [a for a in argv if a not in ("-h", "--help")]
    context = rclpy.Context()
    _BUILDING_FOR_USAGE = True
    try:
        rclpy.init(args=ros, context=context, signal_handler_options=SignalHandlerOptions.NO)
        node = make_node(ros, context=context)
    except ConfigurationError as exc:
        print(f"[FATAL] [{name}]: {exc}", file=sys.stderr, flush=True)
        return 2
    finally:
        _BUILDING_FOR_USAGE = False
    try:
        print(f"usage: {name} [--ros-args --params-file SCENE.yaml] [-p NAME:=VALUE ...]\n\n"
              f"node {node.get_fully_qualified_name()}; parameters (SI units; live: settable at run time):")
        for pname in sorted(set(node._parameters) - _RCLPY_PARAMETERS):
            value = node.get_parameter(pname).value
            d = node.describe_parameter(pname)
            span = "".join(f" in [{r.from_value:g}, {r.to_value:g}]"
                           for r in list(d.floating_point_range) + list(d.integer_range))
            kind = "" if "read-only" in d.description else (" (read-only)" if d.read_only else " (live)")
            print(f"  {pname} = {value!r}{span}{kind}: {d.description}")
        sys.stdout.flush()
        return 0
    except BrokenPipeError:      # the reader (head, less) went away
        return 0
    finally:
        try:
            node.destroy_node()
        finally:
            context.try_shutdown()


def run_node(make_node: Callable[[Sequence[str]], Node], args: Sequence[str] | None = None,
             name: str = "node") -> int:
    """Start rclpy, build the node, spin until SIGINT or SIGTERM; exit 0 then, 2 on bad configuration.

    A configuration problem (bad parameter, unknown or invalid scene file) is one log line
    and a non-zero exit, never a traceback. rclpy's own signal handlers are not installed: they
    shut the context down under a running callback (``Failed to publish: publisher's context is
    invalid``, ``failed to initialize wait set``). Here a signal only sets a flag; the spin loop
    finishes the callback in progress, leaves, calls the node's ``on_shutdown()`` (the driver
    vents and closes its board) while the context is still valid, and only then shuts down.
    """
    import signal
    import threading

    stop = threading.Event()
    previous = {}

    def on_signal(signum, frame):
        stop.set()

    argv = list(sys.argv if args is None else args)
    if _wants_help(argv):
        return print_usage(make_node, argv, name)
    for sig in (signal.SIGINT, signal.SIGTERM):
        previous[sig] = signal.signal(sig, on_signal)
    for path in params_files(argv):
        try:
            read_parameter_file(path)
        except ModelError as exc:
            print(f"[FATAL] [{name}]: {exc}", file=sys.stderr, flush=True)
            return 2
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    context = rclpy.Context()
    try:
        rclpy.init(args=argv, context=context, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:
        print(f"[FATAL] [{name}]: cannot start ROS 2: {exc}".splitlines()[0], file=sys.stderr, flush=True)
        return 2
    node = None
    executor = None
    code = 0
    try:
        node = make_node(argv, context=context)
        executor = make_executor(context)
        executor.add_node(node)
        while not stop.is_set() and context.ok():
            executor.spin_once(timeout_sec=0.1)
    except ConfigurationError as exc:
        if node is not None:
            node.get_logger().fatal(str(exc))
        else:
            rclpy.logging.get_logger(name).fatal(str(exc))
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        # A second signal (launch sends SIGTERM after SIGINT) must not interrupt the clean-up, nor
        # kill the process while it exits: from here on both are ignored.
        for sig in previous:
            signal.signal(sig, signal.SIG_IGN)
        if node is not None:
            shutdown = getattr(node, "on_shutdown", None)
            if shutdown is not None:
                try:
                    shutdown()
                except Exception as exc:  # report, but still release everything
                    print(f"[ERROR] [{name}]: during shutdown: {type(exc).__name__}: {exc}", file=sys.stderr,
                          flush=True)
            if executor is not None:
                executor.shutdown(timeout_sec=1.0)
            try:
                node.destroy_node()
            except Exception:
                pass
        if context.ok():
            context.try_shutdown()
    return code
