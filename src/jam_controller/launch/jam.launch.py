"""Start the stack on one scene: valve_driver, model and planner in one namespace.

    ros2 launch jam_controller jam.launch.py                            # scene omni, namespace /jam
    ros2 launch jam_controller jam.launch.py scene:=arm namespace:=/left_arm
    ros2 launch jam_controller jam.launch.py scene:=/path/to/my_scene.yaml
    ros2 launch jam_controller jam.launch.py scene:=arm board:=serial params_file:=/path/to/lab.yaml
    ros2 launch jam_controller jam.launch.py scene:=arm tip_feedback:=measured
    ros2 launch jam_controller jam.launch.py scene:=arm namespace:=/left_arm rviz:=true

``scene`` is an installed scene's name (share/jam_controller/config/scenes/<name>.yaml) or a
path; every node gets that file with ``--params-file``, then ``params_file`` (a parameter file
laid over the scene's, e.g. a lab's board settings; empty: none), then ``board`` (the driver's
``board``) and ``tip_feedback`` (the planner's), each only when given (empty: the files' values).
Uses only long-standing launch and launch_ros API (Humble, Jazzy, Kilted). launch is not among
the PyPI wheels, so this file is tested by evaluating it against a stand-in for that API
(tests/unit/test_launch_file.py).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from jam_controller.scene_files import resolve_scene

#: (package, executable) of the stack's nodes, in start order.
NODES = (("jam_controller", "valve_driver"), ("jam_model", "model"), ("jam_controller", "planner"))


#: launch argument -> (executable, parameter) it sets when not empty.
OVERRIDES = {"board": ("valve_driver", "board"), "tip_feedback": ("planner", "tip_feedback")}


def _nodes(context, *args, **kwargs):
    scene = str(resolve_scene(LaunchConfiguration("scene").perform(context)))
    namespace = LaunchConfiguration("namespace").perform(context)
    overlay = LaunchConfiguration("params_file").perform(context).strip()
    files = [scene] + ([str(resolve_scene(overlay))] if overlay else [])
    nodes = []
    for package, executable in NODES:
        values = {parameter: value for argument, (node, parameter) in OVERRIDES.items()
                  if node == executable and (value := LaunchConfiguration(argument).perform(context).strip())}
        nodes.append(Node(package=package, executable=executable, name=executable, namespace=namespace,
                          parameters=files + ([values] if values else []), output="screen"))
    if LaunchConfiguration("rviz").perform(context).strip().lower() in ("true", "1", "yes"):
        nodes.append(Node(package="rviz2", executable="rviz2", name="rviz2", namespace=namespace,
                          arguments=["-d", _rviz_config(namespace)], output="screen"))
    return nodes


def _rviz_config(namespace: str) -> str:
    """The installed jam.rviz with its topics in ``namespace``, written to a file of its own."""
    import tempfile

    from jam_controller.display_configs import for_namespace, installed_config

    handle, path = tempfile.mkstemp(prefix="jam_", suffix=".rviz")
    with open(handle, "w") as f:
        f.write(for_namespace(installed_config("rviz"), namespace))
    return path


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("scene", default_value="omni",
                              description="installed scene name (omni, omni12, arm, trunk, gripper, membrane, fiber) "
                                          "or path to a scene parameter file"),
        DeclareLaunchArgument("namespace", default_value="/jam",
                              description="namespace of the three nodes and their topics"),
        DeclareLaunchArgument("params_file", default_value="",
                              description="a parameter file laid over the scene's for every node (empty: none)"),
        DeclareLaunchArgument("board", default_value="",
                              description="the driver's board: sim, serial, modbus (empty: the files' value)"),
        DeclareLaunchArgument("rviz", default_value="false",
                              description="true: also start rviz2 with jam.rviz moved to the namespace"),
        DeclareLaunchArgument("tip_feedback", default_value="",
                              description="the planner's tip_feedback: model or measured (empty: the files' value)"),
        OpaqueFunction(function=_nodes),
    ])
