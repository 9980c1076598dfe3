"""Start the stack on one scene: valve_driver, model and planner in one namespace.

    ros2 launch jam_controller jam.launch.py                            # scene omni, namespace /jam
    ros2 launch jam_controller jam.launch.py scene:=arm namespace:=/left_arm
    ros2 launch jam_controller jam.launch.py scene:=/path/to/my_scene.yaml

``scene`` is an installed scene's name (share/jam_controller/config/scenes/<name>.yaml) or a
path; every node gets that file with ``--params-file``. Uses only long-standing launch and
launch_ros API (Humble, Jazzy, Kilted). launch is not among the PyPI wheels, so this file is
tested by evaluating it against a stand-in for that API (tests/unit/test_launch_file.py).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from jam_controller.scene_files import resolve_scene

#: (package, executable) of the stack's nodes, in start order.
NODES = (("jam_controller", "valve_driver"), ("jam_model", "model"), ("jam_controller", "planner"))


def _nodes(context, *args, **kwargs):
    scene = str(resolve_scene(LaunchConfiguration("scene").perform(context)))
    namespace = LaunchConfiguration("namespace").perform(context)
    return [Node(package=package, executable=executable, name=executable, namespace=namespace,
                 parameters=[scene], output="screen")
            for package, executable in NODES]


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("scene", default_value="omni",
                              description="installed scene name (omni, arm, gripper, membrane, fiber) "
                                          "or path to a scene parameter file"),
        DeclareLaunchArgument("namespace", default_value="/jam",
                              description="namespace of the three nodes and their topics"),
        OpaqueFunction(function=_nodes),
    ])
