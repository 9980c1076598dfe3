"""The five scenes: each demo runs end to end in short form; each scene builds only what it names."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from harness import REPO, SCENES, wait_for
from jam_controller.plan_status import Status

pytestmark = pytest.mark.integration

SCENE_NAMES = ["omni", "arm", "trunk", "gripper", "membrane", "fiber"]


def run_demo(scene: str, env: dict, out) -> dict:
    proc = subprocess.run([sys.executable, "-m", "jam_controller.demo", "--quick", "--scene",
                           str(SCENES / f"{scene}.yaml"), "--out", str(out)], env=env, cwd=REPO,
                          capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    last = proc.stdout.strip().splitlines()[-1]
    assert last.startswith("summary: scene " + scene), proc.stdout
    assert "worst error" in last and "median solve time" in last
    assert list(out.glob("*.png")), "the demo wrote no picture"
    return json.loads((out / "results.json").read_text())


@pytest.mark.parametrize("scene", SCENE_NAMES)
def test_demo_runs_in_short_form(scene, ros_env, tmp_path):
    results = run_demo(scene, ros_env, tmp_path)
    rows = results["rows"]
    assert rows and all(r["settled"] for r in rows)
    if scene == "omni":
        for r in rows:   # the quick sweep's directions are fiber directions: reached exactly
            assert r["error"] < 1e-6
        # Fig S8 measured through the loop (the first natural patterns in quick form) against the model
        from jam_model.fig_s8 import fig_s8_points
        from jam_model.scene import load_scene

        omni = load_scene(SCENES / "omni.yaml")
        predicted = {p.label: np.array(p.tip) for p in fig_s8_points(omni.segments[0], omni.nominal_pressure,
                                                                      omni.ogden)}
        measured = results["fig_s8"]
        assert len(measured) == 3
        assert results["fig_s8_readings"] == [{"fibers": 8, "points": 24, "directions": 16, "assumed": True},
                                              {"fibers": 12, "points": 24, "directions": 24, "assumed": False}]
        for label, tip in measured.items():
            assert np.linalg.norm(np.array(tip) - predicted[label]) < 1e-3, (label, tip, predicted[label])
    elif scene == "gripper":
        modes = {r["target"]: r["data"] for r in rows}
        assert all(d < -0.01 for d in modes["pinch"]["radial"]), modes["pinch"]        # toward the palm axis
        assert all(d > 0.01 for d in modes["hook"]["radial"]), modes["hook"]           # away from it
        tangential = modes["twist"]["tangential"]
        assert all(t > 0.01 for t in tangential) or all(t < -0.01 for t in tangential), modes["twist"]
        assert all(abs(r) < 1e-6 for r in modes["twist"]["radial"])
    elif scene == "membrane":
        shapes = {r["target"]: r["data"] for r in rows}
        assert abs(shapes["flat"]["gaussian"]) < 1e-12 and abs(shapes["flat"]["mean"]) < 1e-12
        assert abs(shapes["cylinder"]["gaussian"]) < 1e-9 and abs(shapes["cylinder"]["mean"]) > 1.0
        assert shapes["dome"]["gaussian"] > 1.0
        assert shapes["saddle"]["gaussian"] < -1.0 and abs(shapes["saddle"]["mean"]) < 1e-9
        for data in shapes.values():
            points = np.array(data["points"])
            assert points.shape[1] == 3 and np.isfinite(points).all()
    elif scene in ("arm", "trunk"):          # trunk: 3 segments x 8 fibers
        kinds = [r["data"]["kind"] for r in rows]
        assert "reachable" in kinds and "unreachable" in kinds
        for r in rows:
            if r["data"]["kind"] == "reachable":
                assert r["status"] == Status.OK.name and r["error"] < 1.5    # mm, measured tip vs target
            else:
                assert r["status"] == Status.UNREACHABLE.name
        if scene == "arm":    # the plant set 15 % / 1 mm off the model: the loop on the model misses, on the tip not
            by = {r["tip_feedback"]: r for r in results["plant_differs"]}
            assert by["model"]["measured_error_mm"] > 5.0 and by["model"]["model_error_mm"] > 5.0, by
            assert by["measured"]["outcome"] == "REACHED" and by["measured"]["measured_error_mm"] < 1.5, by
    elif scene == "fiber":
        reachable = [r for r in rows if r["status"] == Status.OK.name]
        assert len(reachable) >= 2
        for r in reachable:
            assert r["error"] / float(r["target"].split()[0]) < 0.02    # relative, measured vacuum
        stiffness = [r["data"]["stiffness"] for r in reachable]
        assert stiffness == sorted(stiffness)
        assert all(len(r["data"]["curve_force"]) > 10 for r in rows)


_ACTUATOR = {"fiber_stiffness", "actuator_state", "actuator_poses", "actuator_path", "markers"}
MODEL_TOPICS = {    # names under /jam; model_error: measured minus predicted tip, per chain when there are several
    "omni": _ACTUATOR | {"model_error"},
    "arm": _ACTUATOR | {"model_error"},
    "trunk": _ACTUATOR | {"model_error"},
    "gripper": _ACTUATOR | {"model_error/finger0", "model_error/finger1", "model_error/finger2"},
    "fiber": {"fiber_stiffness"},
    "membrane": {"fiber_stiffness", "membrane_state", "membrane_surface"},
}


@pytest.mark.parametrize("scene", SCENE_NAMES)
def test_model_publishes_only_what_the_scene_needs(scene, launch, client):
    launch("jam_model", "model", "--ros-args", "--params-file", str(SCENES / f"{scene}.yaml"))

    def topics():
        try:
            found = client.node.get_publisher_names_and_types_by_node("model", "/jam")
        except Exception:  # the node is not discovered yet
            return None
        names = {name[len("/jam/"):] for name, _ in found if name.startswith("/jam/")}
        return names if names >= MODEL_TOPICS[scene] else None

    # Discovery reports a node's publishers one by one: wait for all expected, then let the graph
    # settle and check that nothing else is there.
    wait_for(topics, 30, f"the model node of scene {scene} to publish {sorted(MODEL_TOPICS[scene])}")
    time.sleep(1.0)
    assert topics() == MODEL_TOPICS[scene]


@pytest.mark.parametrize("scene", SCENE_NAMES)
def test_driver_simulates_only_the_scene_channels(scene, launch, client):
    from jam_interfaces.msg import ValveState

    from jam_model.scene import load_scene

    launch("jam_controller", "valve_driver", "--ros-args", "--params-file", str(SCENES / f"{scene}.yaml"))
    states = client.collect(ValveState, "valve_state")
    state = wait_for(lambda: states[:1], 30, "a valve_state")[0]
    expected = load_scene(SCENES / f"{scene}.yaml")
    assert tuple(state.fiber_names) == expected.fiber_names
    assert tuple(state.chamber_names) == expected.chamber_names


IMPORTS = textwrap.dedent("""
    import sys, json
    import rclpy
    scene, module, cls = sys.argv[1], sys.argv[2], sys.argv[3]
    argv = ["node", "--ros-args", "--params-file", scene]
    rclpy.init(args=argv)
    mod = __import__(module, fromlist=[cls])
    node = getattr(mod, cls)(argv)
    print(json.dumps(sorted(m for m in sys.modules if m.startswith(("jam_model", "jam_controller")))))
    node.destroy_node()
    rclpy.try_shutdown()
""")

NODES = {"model": ("jam_model.model_node", "ModelNode"), "planner": ("jam_controller.planner_node", "PlannerNode"),
         "valve_driver": ("jam_controller.valve_driver_node", "ValveDriver")}


def imported_modules(scene: str, node: str, env: dict) -> set[str]:
    module, cls = NODES[node]
    proc = subprocess.run([sys.executable, "-c", IMPORTS, str(SCENES / f"{scene}.yaml"), module, cls], env=env,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    return set(json.loads(proc.stdout.strip().splitlines()[-1]))


@pytest.mark.parametrize("node", sorted(NODES))
def test_scenes_import_only_what_they_need(node, ros_env):
    omni = imported_modules("omni", node, ros_env)
    fiber = imported_modules("fiber", node, ros_env)
    membrane = imported_modules("membrane", node, ros_env)
    assert "jam_model.membrane" not in omni          # the omni scene never imports the membrane model
    assert "jam_model.membrane" not in fiber
    assert "jam_controller.solver" not in fiber       # no chain, no chain solver
    assert "jam_controller.solver" not in membrane
    if node == "model":
        assert "jam_model.membrane" in membrane         # and the membrane scene does
    # A small scene does not pay for a large one: it loads a subset of the larger scene's modules.
    assert fiber <= omni | membrane
