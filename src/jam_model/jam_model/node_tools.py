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
from .scene import Scene, default_scene, read_parameter_file, scene_from_parameters

__all__ = ["ConfigurationError", "declare", "declare_scene", "params_files", "pose_from_matrix", "run_node",
           "stamp_to_seconds"]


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


def pose_from_matrix(T, pose) -> None:
    """Fill a geometry_msgs/Pose from a 4x4 transform."""
    from .frames import quaternion_from_matrix

    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in T[:3, 3])
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = quaternion_from_matrix(T)


def stamp_to_seconds(stamp) -> float:
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def run_node(make_node: Callable[[Sequence[str]], Node], args: Sequence[str] | None = None,
             name: str = "node") -> int:
    """Start rclpy, build the node, spin until SIGINT; exit 0 on SIGINT, 2 on bad configuration.

    A configuration problem (bad parameter, unknown or invalid scene file) is one log line
    and a non-zero exit, never a traceback.
    """
    argv = list(sys.argv if args is None else args)
    for path in params_files(argv):
        try:
            read_parameter_file(path)
        except ModelError as exc:
            print(f"[FATAL] [{name}]: {exc}", file=sys.stderr, flush=True)
            return 2
    try:
        rclpy.init(args=argv)
    except Exception as exc:
        print(f"[FATAL] [{name}]: cannot start ROS 2: {exc}".splitlines()[0], file=sys.stderr, flush=True)
        return 2
    node = None
    code = 0
    try:
        node = make_node(argv)
        rclpy.spin(node)
    except ConfigurationError as exc:
        if node is not None:
            node.get_logger().fatal(str(exc))
        else:
            rclpy.logging.get_logger(name).fatal(str(exc))
        code = 2
    except KeyboardInterrupt:
        pass
    except Exception as exc:  # rclpy's ExternalShutdownException and friends on SIGINT
        if type(exc).__name__ != "ExternalShutdownException":
            raise
    finally:
        if node is not None:
            try:
                node.destroy_node()
            except Exception:
                pass
        if rclpy.ok():
            rclpy.try_shutdown()
    return code
