"""The planner's planning without a node (jam_controller.planning.scene_planner, .tip_model,
.parameters): every kind of target, the refusals, the model corrected by measured tips, the tips the
closed loop judges; and that the planning package imports no rclpy."""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from harness import SCENES
from jam_controller.plan_status import Status
from jam_controller.planning.scene_planner import PlannerSettings, ScenePlanner, TargetType
from jam_controller.planning.tip_model import chain_tips, corrected_scene, fit_to_tips, predictor
from jam_model.channels import fiber_channel
from jam_model.kinematics import forward_kinematics
from jam_model.measurement import chamber_inputs, measured_inputs
from jam_model.scene import load_scene


def vec(x, y, z):
    return SimpleNamespace(x=float(x), y=float(y), z=float(z))


def pose(x, y, z, q=(0.0, 0.0, 0.0, 1.0)):
    return SimpleNamespace(position=vec(x, y, z), orientation=SimpleNamespace(x=q[0], y=q[1], z=q[2], w=q[3]))


@pytest.fixture(scope="module")
def arm():
    scene = load_scene(SCENES / "arm.yaml")
    return scene, ScenePlanner(scene, PlannerSettings(target_chain=scene.chains[0].name))


@pytest.fixture(scope="module")
def omni():
    scene = load_scene(SCENES / "omni.yaml")
    return scene, ScenePlanner(scene, PlannerSettings())


def test_the_planning_package_imports_no_rclpy():
    code = ("import sys\nimport jam_controller.planning.scene_planner, jam_controller.planning.plan_messages, "
            "jam_controller.planning.plan_runner, jam_controller.planning.outcomes, "
            "jam_controller.planning.measured_tips, jam_controller.planning.parameters, "
            "jam_controller.planning.tip_model\nprint('rclpy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


def test_a_reachable_pose_is_planned_ok_to_the_tolerance_and_its_tip_is_the_models(arm):
    scene, planner = arm
    patterns = [np.array([True, False, False, False]), np.array([False, True, True, False])]
    target = forward_kinematics(scene.segments, patterns, np.array([8e3, 11e3]), scene.ogden).tip[:3, 3]
    plan = planner.pose("", pose(*target))
    assert plan.status == Status.OK and plan.position_error <= 1e-3, plan.message
    assert plan.pose_target == (tuple(float(v) for v in target), None, 0.0)
    fibers = measured_inputs(scene, list(plan.fibers), [-20e3 if v else 0.0 for v in plan.fibers.values()],
                             scene.jam_threshold)
    tip = chain_tips(scene, fibers, plan.chambers, plan.chain_indices)[0]
    assert np.linalg.norm(tip[:3, 3] - target) == pytest.approx(plan.position_error, abs=1e-9)
    assert max(plan.chambers.values()) <= planner.planning_max == scene.pressure_max - 500.0


@pytest.mark.parametrize("make, why", [
    (lambda p: p.pose("world", pose(0, 0, 0.1)), "is not the base frame"),
    (lambda p: p.pose("", pose(0, 0, 0.1, (0, 0, 0, 0)), 1.0), "norm 0"),
    (lambda p: p.pose("", pose(0, 0, 0.1), -1.0), "orientation_weight must be finite and >= 0"),
    (lambda p: p.mode("pinch"), "has no named modes"),
    (lambda p: p.stiffness(100.0), "has no fiber component"),
    (lambda p: p.shape("dome", 1.0), "has no membrane"),
    (lambda p: p.request(SimpleNamespace(target_type=9), ""), "unknown target_type 9"),
])
def test_a_target_the_scene_cannot_take_is_invalid_with_the_reason(arm, make, why):
    plan = make(arm[1])
    assert plan.status == Status.INVALID and why in plan.message and not plan.fibers and not plan.chambers


def test_a_direction_of_a_scene_without_an_actuator_is_invalid():
    planner = ScenePlanner(load_scene(SCENES / "fiber.yaml"), PlannerSettings())
    plan = planner.direction("", vec(0, 0, 1))
    assert plan.status == Status.INVALID and "no actuator" in plan.message and planner.solvers == []


def test_a_request_is_planned_by_its_target_type(omni):
    scene, planner = omni
    direction = SimpleNamespace(target_type=TargetType.DIRECTION, direction=vec(1, 0, 1))
    assert planner.request(direction, "").fibers == planner.direction("", vec(1, 0, 1)).fibers
    pose_request = SimpleNamespace(target_type=TargetType.POSE, pose=pose(0.0, 0.0, 0.01), orientation_weight=0.0)
    assert planner.request(pose_request, "").status == Status.APPROXIMATE      # off the workspace (see the node test)


def test_target_types_are_the_solve_services_constants():
    from jam_interfaces.srv import Solve

    R = Solve.Request
    assert (TargetType.DIRECTION, TargetType.POSE, TargetType.MODE, TargetType.STIFFNESS, TargetType.SHAPE) == \
        (R.TARGET_DIRECTION, R.TARGET_POSE, R.TARGET_MODE, R.TARGET_STIFFNESS, R.TARGET_SHAPE)


def test_an_exception_while_planning_is_an_invalid_plan_and_is_told(omni):
    told = []
    plan = omni[1].safely(lambda: 1 / 0, told.append)
    assert plan.status == Status.INVALID and "ZeroDivisionError" in plan.message and plan.solve_time > 0
    assert told == ["planning failed: ZeroDivisionError: division by zero"]


def test_settings_change_the_solvers_tolerances():
    scene = load_scene(SCENES / "omni.yaml")
    planner = ScenePlanner(scene, PlannerSettings())
    down = vec(0.2, 0.1, -1)              # the binary patterns point 0.0155 rad from it at best
    assert planner.direction("", down).status == Status.OK
    planner.configure(orientation_tolerance=0.001)
    assert planner.direction("", down).status == Status.APPROXIMATE
    assert planner.solvers[0].orientation_tolerance == 0.001


@pytest.mark.parametrize("settings, why", [(dict(target_chain="nope"), "the scene's chains are"),
                                           (dict(direction_mode="sideways"), "use pointing or azimuth")])
def test_a_setting_the_scene_cannot_use_is_refused_with_the_reason(settings, why):
    with pytest.raises(ValueError, match=why):
        ScenePlanner(load_scene(SCENES / "omni.yaml"), PlannerSettings(**settings))


def test_the_corrected_model_plans_pose_targets_until_reset():
    scene = load_scene(SCENES / "arm.yaml")
    planner = ScenePlanner(scene, PlannerSettings())
    fit = SimpleNamespace(unit=1.1 * scene.ogden.unit, radius_scale=1.05, text=lambda: "fitted")
    planner.correct(fit)
    assert planner.model_scene.ogden.unit == pytest.approx(1.1 * scene.ogden.unit)
    assert planner.model_scene.segments[0].fiber_radius == pytest.approx(1.05 * scene.segments[0].fiber_radius)
    plan = planner.pose("", pose(0.02, 0.0, 0.15))
    assert "model corrected by measured tips: fitted" in plan.message
    planner.reset_model()
    assert planner.model_scene is scene and planner.unit_fit is None and "corrected" not in \
        planner.pose("", pose(0.02, 0.0, 0.15)).message


def test_chain_tips_are_the_kinematics_of_the_measured_state_on_every_chain():
    scene = load_scene(SCENES / "gripper.yaml")
    rng = np.random.default_rng(5)
    names = list(scene.fiber_names)
    jammed = rng.random(len(names)) < 0.3
    fibers = measured_inputs(scene, names, [-20e3 if j else 0.0 for j in jammed], scene.jam_threshold)
    chambers = {n: float(p) for n, p in zip(scene.chamber_names, rng.uniform(0, 12e3, len(scene.chamber_names)))}
    tips = chain_tips(scene, fibers, chambers, range(len(scene.chains)))
    for k, chain in enumerate(scene.chains):
        segs = scene.chain_segments(chain)
        patterns = [np.array([fibers[fiber_channel(s.name, j)][0] for j in range(len(s.fiber_angles))]) for s in segs]
        expected = forward_kinematics(segs, patterns, np.array([chambers[s.name] for s in segs]), scene.ogden,
                                      base=chain.base).tip
        np.testing.assert_allclose(tips[k], expected, atol=1e-12)


def test_a_predictor_keeps_the_measured_pressure_of_a_chamber_it_is_not_given():
    scene = load_scene(SCENES / "arm.yaml")
    fibers = measured_inputs(scene, list(scene.fiber_names), [0.0] * len(scene.fiber_names), scene.jam_threshold)
    predict = predictor(scene, scene, fibers, ["seg0", "seg1"], [4e3, -50.0], [0])
    both = chain_tips(scene, fibers, {"seg0": 6e3, "seg1": 0.0}, [0])       # -50 Pa reads as 0 (chamber_inputs)
    np.testing.assert_allclose(predict({"seg0": 6e3}), both, atol=1e-15)
    assert chamber_inputs(scene, ["seg0", "seg1"], [4e3, -50.0])["seg1"] == 0.0


def test_the_fit_to_measured_tips_finds_the_plants_unit_and_radius():
    """Tips of a plant with the Ogden unit +15 % and fibers 8 % thicker, at three pressures: the fit finds both."""
    scene = load_scene(SCENES / "arm.yaml")
    plant = corrected_scene(scene, 1.15 * scene.ogden.unit, 1.08)
    jam = {"seg0/f0", "seg1/f1"}
    names = list(scene.fiber_names)
    fibers = measured_inputs(scene, names, [-20e3 if n in jam else 0.0 for n in names], scene.jam_threshold)
    samples = []
    for p0, p1 in ((8e3, 6e3), (7e3, 7e3), (9e3, 5e3)):
        chambers = {"seg0": p0, "seg1": p1}
        samples.append((fibers, chambers, chain_tips(plant, fibers, chambers, [0])[:, :3, 3], [0]))
    fit = fit_to_tips(scene, samples, (scene.ogden.unit, 1.0))
    assert fit.unit == pytest.approx(1.15 * scene.ogden.unit, rel=1e-3)
    assert fit.radius_scale == pytest.approx(1.08, rel=1e-3)
    assert fit.rms_after < 1e-6 < fit.rms_before and fit.samples == 3


def test_the_parameter_table_fits_the_planner_the_tracker_and_its_own_ranges():
    from jam_controller.execution import ExecutionConfig
    from jam_controller.planning.parameters import PARAMETERS, PLANNER_FIELDS, TRACKER_FIELDS

    scene = load_scene(SCENES / "omni.yaml")
    names = [p.name for p in PARAMETERS]
    assert len(set(names)) == len(names)
    assert PLANNER_FIELDS <= set(names) and set(TRACKER_FIELDS) <= set(names)
    assert set(TRACKER_FIELDS.values()) <= {f.name for f in dataclasses.fields(ExecutionConfig)}
    for p in PARAMETERS:
        default, low, high = p.value("default", scene), p.value("low", scene), p.value("high", scene)
        assert p.problem(default) is None, p.name
        if low is not None:
            assert low <= default <= high and math.isfinite(high), p.name
        assert p.live or "(read-only)" in p.description or p.name == "target_chain", p.name
    slip = next(p for p in PARAMETERS if p.name == "slip_policy")
    assert slip.problem("ignore") == "use one of ['refuse', 'report', 'off']"
    feedback = next(p for p in PARAMETERS if p.name == "tip_feedback")
    assert feedback.problem("both") == "use model or measured" and feedback.check()("model") is None


def test_a_target_in_a_frame_the_static_transforms_connect_is_planned_in_the_base_frame():
    """A world frame with the base mounted at (0.3, -0.2, 0.5) m, turned 90 deg about z: a pose and a
    direction given in world are planned as the same target in the base frame; an unconnected frame is
    INVALID, naming the frames heard."""
    from jam_model.tf_tree import FrameTransform, rpy_matrix

    scene = load_scene(SCENES / "arm.yaml")
    planner = ScenePlanner(scene, PlannerSettings(target_chain=scene.chains[0].name))
    mount = rpy_matrix((0.3, -0.2, 0.5), (0.0, 0.0, math.pi / 2))
    planner.frames.add(FrameTransform("world", scene.frame_id, mount))
    patterns = [np.array([True, False, False, False]), np.array([False, True, True, False])]
    in_base = forward_kinematics(scene.segments, patterns, np.array([8e3, 11e3]), scene.ogden).tip[:3, 3]
    in_world = mount[:3, :3] @ in_base + mount[:3, 3]
    plan = planner.pose("world", pose(*in_world))
    direct = planner.pose("", pose(*in_base))
    assert plan.status == Status.OK and np.allclose(plan.pose_target[0], in_base, atol=1e-12)
    assert plan.chambers == pytest.approx(direct.chambers, abs=1e-6) and plan.fibers == direct.fibers
    omni_scene = load_scene(SCENES / "omni.yaml")
    omni_planner = ScenePlanner(omni_scene, PlannerSettings())
    omni_planner.frames.add(FrameTransform("world", omni_scene.frame_id, mount))
    world_direction = mount[:3, :3] @ np.array([0.5, 0.0, 0.8])
    turned = omni_planner.direction("world", vec(*world_direction))
    assert turned.status == omni_planner.direction("", vec(0.5, 0.0, 0.8)).status
    assert turned.fibers == omni_planner.direction("", vec(0.5, 0.0, 0.8)).fibers
    lost = planner.pose("map", pose(*in_world))
    assert lost.status == Status.INVALID and "'map'" in lost.message and "world" in lost.message


def test_static_transforms_heard_are_added_and_a_bad_one_is_refused_with_the_reason():
    """As /tf_static gives them (TransformStamped, duck-typed): a unit rotation joins the frames, a
    non-unit one is refused and named; a target in the joined frame is then planned in the base frame."""
    scene = load_scene(SCENES / "arm.yaml")
    planner = ScenePlanner(scene, PlannerSettings())

    def stamped(parent, child, q, xyz=(0.0, 0.0, 0.0)):
        return SimpleNamespace(header=SimpleNamespace(frame_id=parent), child_frame_id=child, transform=SimpleNamespace(
            rotation=SimpleNamespace(x=q[0], y=q[1], z=q[2], w=q[3]), translation=vec(*xyz)))

    refused = planner.add_static_transforms([stamped("world", scene.frame_id, (0, 0, 0, 1), (0.0, 0.0, 0.5)),
                                             stamped("world", "camera", (0, 0, 0, 2))])
    assert len(refused) == 1 and "'camera'" in refused[0] and "not a unit quaternion" in refused[0]
    assert "camera" not in planner.frames.frames and "world" in planner.frames.frames
    base = planner.pose("", pose(0.02, 0.0, 0.15))
    world = planner.pose("world", pose(0.02, 0.0, 0.65))                 # the same point, 0.5 m up in world
    assert world.status == base.status and world.chambers == pytest.approx(base.chambers)


def test_a_measured_tip_message_is_read_into_its_chains_filter():
    from jam_controller.planning.measured_tips import MeasuredTips

    tips = MeasuredTips("jam_base", 1, timeout=0.2)
    msg = SimpleNamespace(header=SimpleNamespace(stamp=SimpleNamespace(sec=10, nanosec=0), frame_id="jam_base"),
                          pose=pose(0.01, 0.0, 0.2))
    assert tips.add_pose(0, msg, 10.0) is None and tips.filters[0].newest == 10.0
    with pytest.raises(AttributeError):
        tips.add_pose(0, SimpleNamespace(), 10.0)                       # the node catches and logs it


def test_a_calibrated_scene_puts_its_parameter_uncertainty_on_the_plan():
    """The Ogden unit known to 2 % (1 sigma): a pose plan carries the predicted tip's standard deviation,
    as calibration.uncertainty gives it for the plan's pattern and pressures, and it is the tip's first
    order spread (the tip moved by one sigma of the unit is that far); without a covariance it is 0."""
    from jam_controller.calibration.uncertainty import tip_uncertainty
    from jam_model.scene import CalibrationSpec

    scene = load_scene(SCENES / "arm.yaml")
    sigma = 0.02 * scene.ogden.unit
    calibrated = dataclasses.replace(scene, calibration=CalibrationSpec(parameters=("ogden.unit",),
                                                                        covariance=(sigma ** 2,)))
    patterns = [np.array([True, False, False, False]), np.array([False, True, True, False])]
    target = forward_kinematics(scene.segments, patterns, np.array([8e3, 11e3]), scene.ogden).tip[:3, 3]
    plain = ScenePlanner(scene, PlannerSettings(target_chain="arm")).pose("", pose(*target))
    plan = ScenePlanner(calibrated, PlannerSettings(target_chain="arm")).pose("", pose(*target))
    assert plain.position_error_std == 0.0 and plan.fibers == plain.fibers and plan.status == Status.OK
    u = tip_uncertainty(calibrated, "arm", [n for n, on in plan.fibers.items() if on], plan.chambers,
                        plan.vacuum_pressure or None)
    assert plan.position_error_std == pytest.approx(u.std, rel=1e-12) and plan.position_error_std > 1e-4
    assert "calibration: tip +-" in plan.message
    bumped = dataclasses.replace(scene, ogden=dataclasses.replace(scene.ogden, unit=scene.ogden.unit + sigma))
    jammed = [np.array([plan.fibers[fiber_channel(s.name, j)] for j in range(len(s.fiber_angles))])
              for s in scene.segments]
    pressures = np.array([plan.chambers[s.name] for s in scene.segments])
    moved = forward_kinematics(bumped.segments, jammed, pressures, bumped.ogden).tip[:3, 3] - \
        forward_kinematics(scene.segments, jammed, pressures, scene.ogden).tip[:3, 3]
    assert np.linalg.norm(moved) == pytest.approx(plan.position_error_std, rel=0.05)
