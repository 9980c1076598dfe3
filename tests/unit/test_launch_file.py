"""The installed launch file, evaluated against a stand-in for the launch API.

``launch`` and ``launch_ros`` are not among the PyPI wheels, so jam.launch.py cannot run here.
This test injects small fake ``launch`` / ``launch_ros`` modules into ``sys.modules`` that record
what the file asks for (launch arguments, an OpaqueFunction, Node descriptions), loads the
*installed* file (share/jam_controller/launch/, found through the ament index), performs its
OpaqueFunction with the given launch arguments, and checks the three node descriptions: package,
executable, namespace and the scene file passed as their parameter file. It checks what the file
asks launch to do, not that launch does it: on a real ROS 2 install run
``ros2 launch jam_controller jam.launch.py scene:=arm``.
"""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path

import pytest

from jam_controller.scene_files import SceneNotFound, resolve_scene, share_directory

REPO = Path(__file__).resolve().parents[2]


class _Recorded:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class _LaunchConfiguration:
    def __init__(self, name):
        self.name = name

    def perform(self, context):          # launch's Substitution.perform(context) -> str
        return context.launch_configurations[self.name]


class _Context:
    def __init__(self, configurations):
        self.launch_configurations = dict(configurations)


@pytest.fixture
def fake_launch(monkeypatch):
    launch = types.ModuleType("launch")
    launch.LaunchDescription = type("LaunchDescription", (_Recorded,), {})
    actions = types.ModuleType("launch.actions")
    actions.DeclareLaunchArgument = type("DeclareLaunchArgument", (_Recorded,), {})
    actions.OpaqueFunction = type("OpaqueFunction", (_Recorded,), {})
    substitutions = types.ModuleType("launch.substitutions")
    substitutions.LaunchConfiguration = _LaunchConfiguration
    launch_ros = types.ModuleType("launch_ros")
    ros_actions = types.ModuleType("launch_ros.actions")
    ros_actions.Node = type("Node", (_Recorded,), {})
    launch.actions, launch.substitutions, launch_ros.actions = actions, substitutions, ros_actions
    for name, module in {"launch": launch, "launch.actions": actions, "launch.substitutions": substitutions,
                         "launch_ros": launch_ros, "launch_ros.actions": ros_actions}.items():
        monkeypatch.setitem(sys.modules, name, module)
    return types.SimpleNamespace(Node=ros_actions.Node, Opaque=actions.OpaqueFunction,
                                 Declare=actions.DeclareLaunchArgument)


def _evaluate(fake, **arguments):
    path = share_directory() / "launch" / "jam.launch.py"
    spec = importlib.util.spec_from_file_location("jam_launch_under_test", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    entities = description.args[0]
    declared = {e.args[0]: e.kwargs["default_value"] for e in entities if isinstance(e, fake.Declare)}
    context = _Context({**declared, **arguments})
    nodes = []
    for e in entities:
        if isinstance(e, fake.Opaque):
            nodes.extend(e.kwargs["function"](context))
    return declared, nodes


def test_the_launch_file_starts_three_nodes_on_the_installed_default_scene(fake_launch):
    declared, nodes = _evaluate(fake_launch)
    assert declared == {"scene": "omni", "namespace": "/jam", "params_file": "", "board": "", "tip_feedback": "",
                        "rviz": "false"}
    assert [(n.kwargs["package"], n.kwargs["executable"]) for n in nodes] == [
        ("jam_controller", "valve_driver"), ("jam_model", "model"), ("jam_controller", "planner")]
    installed = share_directory() / "config" / "scenes" / "omni.yaml"
    for node in nodes:
        assert node.kwargs["namespace"] == "/jam"
        assert node.kwargs["parameters"] == [str(installed)]
    assert installed.read_text() == (REPO / "config" / "scenes" / "omni.yaml").read_text()


def test_the_launch_file_takes_a_scene_name_or_path_and_a_namespace(fake_launch):
    _, nodes = _evaluate(fake_launch, scene="arm", namespace="/left_arm")
    assert {n.kwargs["namespace"] for n in nodes} == {"/left_arm"}
    assert {n.kwargs["parameters"][0] for n in nodes} == {str(share_directory() / "config/scenes/arm.yaml")}
    source = REPO / "config" / "scenes" / "gripper.yaml"
    _, nodes = _evaluate(fake_launch, scene=str(source), namespace="/jam")
    assert {n.kwargs["parameters"][0] for n in nodes} == {str(source.resolve())}


def test_an_unknown_scene_fails_at_launch_naming_the_installed_scenes(fake_launch):
    with pytest.raises(SceneNotFound, match="arm.*fiber.*gripper.*membrane.*omni"):
        _evaluate(fake_launch, scene="octopus")


def test_scenes_resolve_by_name_by_file_name_and_by_path(tmp_path):
    assert resolve_scene("arm") == resolve_scene("arm.yaml") == share_directory() / "config/scenes/arm.yaml"
    mine = tmp_path / "mine.yaml"
    mine.write_text("/**:\n  ros__parameters: {}\n")
    assert resolve_scene(mine) == mine.resolve()
    with pytest.raises(SceneNotFound, match="does not exist"):
        resolve_scene(tmp_path / "missing.yaml")
    with pytest.raises(SceneNotFound, match="empty"):
        resolve_scene(" ")


def test_board_tip_feedback_and_a_params_file_are_laid_over_the_scene(fake_launch, tmp_path):
    lab = tmp_path / "lab.yaml"
    lab.write_text("/**:\n  ros__parameters:\n    serial.port: /dev/ttyACM0\n")
    _, nodes = _evaluate(fake_launch, scene="arm", board="serial", tip_feedback="measured", params_file=str(lab))
    by = {n.kwargs["executable"]: n.kwargs["parameters"] for n in nodes}
    arm = str(share_directory() / "config/scenes/arm.yaml")
    assert by["valve_driver"] == [arm, str(lab.resolve()), {"board": "serial"}]
    assert by["planner"] == [arm, str(lab.resolve()), {"tip_feedback": "measured"}]
    assert by["model"] == [arm, str(lab.resolve())]
    # empty arguments leave the files' values alone
    _, nodes = _evaluate(fake_launch, scene="arm")
    assert {len(n.kwargs["parameters"]) for n in nodes} == {1}


def test_rviz_starts_with_the_config_moved_to_the_namespace(fake_launch):
    import yaml

    _, nodes = _evaluate(fake_launch, scene="arm", namespace="/left_arm", rviz="true")
    rviz = [n for n in nodes if n.kwargs["package"] == "rviz2"]
    assert len(rviz) == 1 and rviz[0].kwargs["arguments"][0] == "-d"
    config = yaml.safe_load(Path(rviz[0].kwargs["arguments"][1]).read_text())
    topics = {d["Topic"]["Value"] for d in config["Visualization Manager"]["Displays"] if "Topic" in d}
    assert topics and all(t.startswith("/left_arm/") for t in topics)
    Path(rviz[0].kwargs["arguments"][1]).unlink()
    assert not [n for n in _evaluate(fake_launch, scene="arm")[1] if n.kwargs["package"] == "rviz2"]
