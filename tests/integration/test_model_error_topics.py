"""The simulated actuator and its measured tip over real topics: valve_driver (board:=sim) and model as
separate processes; model_error against what the test computes from the same valve_state."""

from __future__ import annotations

import numpy as np
import pytest

from harness import SCENES, stamp, wait_for
from jam_model.channels import fiber_channel

pytestmark = pytest.mark.integration

ARM = ["--ros-args", "--params-file", str(SCENES / "arm.yaml")]
NOISELESS = ["-p", "sim.noise_std:=0.0", "-p", "sim.plant.noise_std:=0.0"]
JAMMED = ("seg0/f0", "seg1/f1")


def arm_command(sequence, pressures):
    from jam_interfaces.msg import ValveCommand

    names = [fiber_channel(f"seg{i}", j) for i in range(2) for j in range(4)]
    return ValveCommand(sequence=sequence, fiber_names=names, fiber_jammed=[n in JAMMED for n in names],
                        vacuum_pressure=-10e3, chamber_names=["seg0", "seg1"], chamber_pressure=list(pressures))


def run_arm(launch, client, driver_args, pressures=(8e3, 6e3), hold=3.0):
    """Driver and model on the arm, one command held for ``hold`` s after it settled: (valve states,
    model errors) received, the states by stamp."""
    import time

    from geometry_msgs.msg import Vector3Stamped
    from jam_interfaces.msg import ValveState
    from jam_model.qos import SENSOR

    launch("jam_controller", "valve_driver", *ARM, *driver_args)
    launch("jam_model", "model", *ARM)
    states = client.collect(ValveState, "valve_state", qos=500)
    errors = []
    client.node.create_subscription(Vector3Stamped, "model_error", errors.append, SENSOR)
    pub = client.publisher(type(arm_command(0, pressures)), "valve_command")
    client.wait_for_subscribers(pub)
    client.heartbeat(pub).publish(arm_command(1, pressures))
    wait_for(lambda: any(s.last_sequence == 1 and abs(s.chamber_pressure[0] - pressures[0]) < 50 and
                         abs(s.chamber_pressure[1] - pressures[1]) < 50 for s in list(states)), 15,
             "both chambers at their setpoints")
    wait_for(lambda: errors, 15, "model_error from the model")
    time.sleep(hold)
    return {stamp(s): s for s in list(states)}, list(errors)


def test_with_no_plant_override_the_measured_tip_is_the_models_to_1e_9_m(launch, client):
    """Noiseless sensors (pressures and tip): after the chambers settle, the plant's tip and the model's
    prediction from the state at the measurement's stamp agree to 1e-9 m."""
    _, errors = run_arm(launch, client, NOISELESS)
    held = errors[-100:]
    assert len(held) == 100
    worst = max(float(np.linalg.norm([e.vector.x, e.vector.y, e.vector.z])) for e in held)
    print(f"no override, noiseless: worst |model_error| over the last 100 measurements {worst:.3g} m")
    assert worst <= 1e-9


def test_a_plant_that_differs_shows_its_difference_in_model_error(launch, client):
    """The plant's Ogden unit +15 % and fiber radius 13.5 mm: model_error is the plant's tip minus the
    model's for the state at its stamp, both computed here with the library (noiseless sensors)."""
    from jam_model.chain_model import chain_model, chain_vacuums
    from jam_model.measurement import chain_inputs, chamber_inputs, measured_inputs
    from jam_model.plant import Plant, PlantConstants
    from jam_model.scene import load_scene

    scene = load_scene(SCENES / "arm.yaml")
    constants = PlantConstants("kinematic", 1.15 * scene.ogden.unit, fiber_radius=13.5e-3)
    states, errors = run_arm(launch, client, NOISELESS + [
        "-p", f"sim.plant.ogden_unit:={constants.ogden_unit!r}", "-p", "sim.plant.fiber_radius:=0.0135"])
    plant = Plant(scene, constants)
    stamps = np.array(sorted(states))
    checked = 0
    for e in errors[-50:]:
        t = stamp(e)
        state = states[stamps[np.searchsorted(stamps, t, side="right") - 1]]
        fibers = dict(zip(state.fiber_names, state.fiber_pressure))
        chambers = dict(zip(state.chamber_names, state.chamber_pressure))
        f = measured_inputs(scene, list(fibers), list(fibers.values()), scene.jam_threshold)
        c = chamber_inputs(scene, list(chambers), list(chambers.values()))
        patterns, pressures = chain_inputs(scene.segments, f, c)
        model_tip = chain_model(scene, scene.segments, patterns, pressures, chain_vacuums(scene.segments, f)).pose.tip
        expected = plant.tips(fibers, chambers)["arm"][:3, 3] - model_tip[:3, 3]
        got = np.array([e.vector.x, e.vector.y, e.vector.z])
        assert np.abs(got - expected).max() <= 1e-9
        checked += 1
    assert checked == 50
    print(f"plant Ogden unit +15 %, fiber radius 13.5 mm, at 8 and 6 kPa: model_error {got * 1e3} mm, "
          f"|{np.linalg.norm(got) * 1e3:.2f}| mm")
    assert np.linalg.norm(got) > 5e-3


def test_tf_carries_every_segment_tip_at_the_display_rate_with_the_states_stamp(launch, client):
    """/tf_static (latched, joined late) and /tf composed by the project's own lookup give each segment
    tip of actuator_state at the same stamp to 1e-9 m; /tf comes at the shipped 20 Hz display rate."""
    import time

    from jam_interfaces.msg import ActuatorState
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from tf2_msgs.msg import TFMessage

    from jam_model.node_tools import stamp_to_seconds
    from jam_model.tf_tree import FrameTransform, StaticTree

    moving, actuator = [], []
    client.node.create_subscription(TFMessage, "/tf", moving.append, 100)
    client.node.create_subscription(ActuatorState, "actuator_state", actuator.append, 500)
    start = time.monotonic()
    run_arm(launch, client, NOISELESS, hold=2.0)
    elapsed = time.monotonic() - start
    fixed = []
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    client.node.create_subscription(TFMessage, "/tf_static", fixed.append, latched)
    wait_for(lambda: fixed, 10, "the latched /tf_static")

    def matrix(t):
        from scipy.spatial.transform import Rotation

        m = np.eye(4)
        r = t.transform.rotation
        m[:3, :3] = Rotation.from_quat([r.x, r.y, r.z, r.w]).as_matrix()
        m[:3, 3] = [t.transform.translation.x, t.transform.translation.y, t.transform.translation.z]
        return m

    by_stamp = {stamp(a): a for a in list(actuator)}
    checked = 0
    for message in list(moving)[-10:]:
        tree = StaticTree()
        for t in list(fixed[0].transforms) + list(message.transforms):
            tree.add(FrameTransform(t.header.frame_id, t.child_frame_id, matrix(t)))
        when = stamp_to_seconds(message.transforms[0].header.stamp)
        assert {stamp_to_seconds(t.header.stamp) for t in message.transforms} == {when}
        state = by_stamp[when]                       # a /tf for a state the model published
        for segment in state.segments:
            p = tree.pose_in("jam_base", f"{segment.name}_tip")[:3, 3]
            assert np.abs(p - [segment.tip.position.x, segment.tip.position.y, segment.tip.position.z]).max() < 1e-9
        checked += 1
    assert checked == 10
    assert {t.child_frame_id for t in fixed[0].transforms} == {"arm_base"}
    rate = len(moving) / elapsed
    print(f"/tf: {len(moving)} messages in {elapsed:.1f} s ({rate:.1f} Hz, display_rate 20 Hz)")
    assert len(moving) >= 20           # 20 Hz of state time over the > 2 s hold
