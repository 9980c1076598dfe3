"""The planner in an equilibrium scene, in-process: plans are re-solved in the equilibrium model,
agree with what the model node computes, and never send a fiber past (1 - margin) of its slip
tension (checked from the model, independently of the planner's own check)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from jam_model.channels import fiber_channel

SCENES = Path(__file__).resolve().parents[2] / "config" / "scenes"


def equilibrium_scene(tmp_path: Path, name: str = "arm") -> Path:
    text = (SCENES / f"{name}.yaml").read_text()
    path = tmp_path / f"{name}_equilibrium.yaml"
    path.write_text(text.replace("    components: [actuator]",
                                 "    components: [actuator]\n    segment_model: equilibrium"))
    return path


@pytest.fixture
def planner_for(tmp_path):
    import rclpy

    from jam_controller.planner_node import PlannerNode

    made = []

    def make(scene_name: str, *extra: str):
        context = rclpy.Context()
        rclpy.init(context=context)
        node = PlannerNode(["planner", "--ros-args", "--params-file", str(equilibrium_scene(tmp_path, scene_name)),
                            *extra], context=context)
        made.append((node, context))
        return node

    yield make
    for node, context in made:
        node.destroy_node()
        context.try_shutdown()


def pose(x, y, z):
    from geometry_msgs.msg import Pose

    p = Pose()
    p.position.x, p.position.y, p.position.z = x, y, z
    return p


def loads_of(scene, plan):
    """Every fiber's tension / slip tension for the plan, from jam_model alone."""
    from jam_model.chain_model import chain_model

    chain = scene.chains[plan.chain_indices[0]]
    segs = scene.chain_segments(chain)
    patterns = [np.array([plan.fibers[fiber_channel(s.name, j)] for j in range(len(s.fiber_angles))]) for s in segs]
    pressures = np.array([plan.chambers[s.name] for s in segs])
    vacuums = [np.where(p, -scene.vacuum_pressure, 0.0) for p in patterns]
    model = chain_model(scene, segs, patterns, pressures, vacuums, base=chain.base, with_loads=True)
    return model, max(load.usage for load in model.loads.values())


def test_equilibrium_pose_plans_hit_the_target_in_that_model_and_stay_clear_of_slip(planner_for):
    from jam_controller.plan_status import Status

    from jam_model.chain_model import chain_model

    node = planner_for("arm")
    scene = node.scene
    assert scene.segment_model == "equilibrium"
    rng = np.random.default_rng(3)
    segs = scene.chain_segments(scene.chains[0])
    checked = 0
    for _ in range(6):
        patterns = [rng.random(len(s.fiber_angles)) < 0.3 for s in segs]
        pressures = rng.uniform(3e3, 12e3, len(segs))
        vac = [np.where(p, -scene.vacuum_pressure, 0.0) for p in patterns]
        target = chain_model(scene, segs, patterns, pressures, vac).pose.tips[-1][:3, 3]
        plan = node.plan_pose("", pose(*target))
        assert plan.status in (Status.OK, Status.APPROXIMATE), plan.message
        model, usage = loads_of(scene, plan)
        tip = model.pose.tips[-1][:3, 3]
        # the plan's predicted tip is the equilibrium model's, and its reported error is true
        assert np.linalg.norm(tip - plan.chain_tips[0][:3, 3]) < 1e-9
        assert abs(np.linalg.norm(tip - target) - plan.position_error) < 1e-9
        assert usage <= 1.0 - node.slip_margin
        assert plan.slip_usage == pytest.approx(usage, rel=1e-6)
        checked += plan.status == Status.OK
    assert checked >= 3                   # most of these known-reachable targets are found


def test_a_plan_whose_fibers_would_slip_is_refused_or_reported_with_the_reason(tmp_path):
    """With one vacuum level the scene loader already proved that nothing slips (so a planner in a
    loaded scene cannot produce this); a per-fiber vacuum can be weak: at 1.5 kPa on one fiber of the
    omni segment at 15 kPa the fiber carries more than its slip tension."""
    from jam_controller.equilibrium_plans import ChainPlan, check_slip
    from jam_controller.plan_status import Status
    from jam_model.scene import load_scene

    scene = load_scene(equilibrium_scene(tmp_path, "omni"))
    segs = scene.chain_segments(scene.chains[0])
    mask = np.array([True] + [False] * 7)
    weak = ChainPlan(Status.OK, [mask], np.array([15e3]), np.eye(4), vacuums=[np.where(mask, 1.5e3, 0.0)])
    refused = check_slip(scene, segs, weak, "refuse", scene.slip_margin)
    assert refused.status == Status.INVALID and "seg0/f0" in refused.message and "slip" in refused.message
    assert refused.slip_usage > 1.0 - scene.slip_margin
    weak = ChainPlan(Status.OK, [mask], np.array([15e3]), np.eye(4), vacuums=[np.where(mask, 1.5e3, 0.0)])
    reported = check_slip(scene, segs, weak, "report", scene.slip_margin)
    assert reported.status == Status.OK and "would slip" in reported.message
    strong = ChainPlan(Status.OK, [mask], np.array([15e3]), np.eye(4), vacuums=[np.where(mask, 10e3, 0.0)])
    assert check_slip(scene, segs, strong, "refuse", scene.slip_margin).status == Status.OK


def test_a_plan_without_an_equilibrium_is_refused_as_unsafe_not_an_internal_error(tmp_path):
    """Past the limit point (32.9 kPa for the omni segment) no equilibrium exists, so the fiber loads are
    unknown: the slip check refuses the plan with the model's reason."""
    from jam_controller.equilibrium_plans import ChainPlan, check_slip
    from jam_controller.plan_status import Status
    from jam_model.scene import load_scene

    scene = load_scene(equilibrium_scene(tmp_path, "omni"))
    segs = scene.chain_segments(scene.chains[0])
    mask = np.array([True] + [False] * 7)
    beyond = ChainPlan(Status.OK, [mask], np.array([40e3]), np.eye(4), vacuums=[np.where(mask, 10e3, 0.0)])
    refused = check_slip(scene, segs, beyond, "refuse", scene.slip_margin)
    assert refused.status == Status.INVALID and "no solution" in refused.message and "limit point" in refused.message
    assert refused.slip_usage == math.inf


def test_the_closed_loop_predicts_with_the_scene_s_segment_model(planner_for):
    """Planner and model node agree: the planner's prediction from a measured state is chain_model's."""
    from jam_model.chain_model import chain_model, chain_vacuums
    from jam_model.measurement import chain_inputs, chamber_inputs, measured_inputs

    node = planner_for("omni", "-p", "direction_mode:=azimuth")
    plan = node.plan_direction("", type("V", (), {"x": 0.0, "y": 1.0, "z": 0.0})())
    node.current = plan
    scene = node.scene
    names = list(scene.fiber_names)
    pressures = [-10e3 if plan.fibers[n] else 0.0 for n in names]
    fibers = measured_inputs(scene, names, pressures, scene.jam_threshold)
    chambers = chamber_inputs(scene, ["seg0"], [plan.chambers["seg0"]])
    predicted = node.predict_tips(fibers, chambers)[0]
    segs = scene.chain_segments(scene.chains[0])
    patterns, p = chain_inputs(segs, fibers, chambers)
    expected = chain_model(scene, segs, patterns, p, chain_vacuums(segs, fibers)).pose.tips[-1]
    assert np.allclose(predicted, expected, atol=1e-12)
    azimuth = math.atan2(predicted[1, 3], predicted[0, 3])
    assert abs(math.remainder(azimuth - math.pi / 2, 2 * math.pi)) < 0.05
