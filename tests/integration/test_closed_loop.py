"""The loop without hardware, over real topics: valve_driver and model as separate processes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harness import SCENES, publish_until, wait_for
from jam_model.channels import fiber_channel

pytestmark = pytest.mark.integration

OMNI = ["--ros-args", "--params-file", str(SCENES / "omni.yaml")]
SETTLE_TIME = 2.0   # s, documented in README: chamber within 1% and sleeves within 500 Pa of their targets


def command(sequence, jammed=(), pressure=10e3, n=8, vacuum=-10e3):
    from jam_interfaces.msg import ValveCommand

    return ValveCommand(sequence=sequence, fiber_names=[fiber_channel("seg0", j) for j in range(n)],
                        fiber_jammed=[j in jammed for j in range(n)], vacuum_pressure=vacuum,
                        chamber_names=["seg0"], chamber_pressure=[pressure])


def tip_of(pose) -> np.ndarray:
    return np.array([pose.position.x, pose.position.y, pose.position.z])


def driver_and_model(launch, client, *driver_args):
    """valve_driver and model on the omni scene; the client's state/pose lists and command publisher."""
    from jam_interfaces.msg import ActuatorState, ValveState

    launch("jam_controller", "valve_driver", *OMNI, *driver_args)
    launch("jam_model", "model", *OMNI)
    states = client.collect(ValveState, "valve_state", qos=500)
    poses = client.collect(ActuatorState, "actuator_state", qos=500)
    pub = client.publisher(type(command(0)), "valve_command")
    client.wait_for_subscribers(pub)
    wait_for(lambda: poses, 30, "actuator_state from the model")
    return states, poses, pub


def test_command_settles_and_is_echoed(launch, client):
    from jam_interfaces.msg import ValveState

    launch("jam_controller", "valve_driver", *OMNI, "-p", "sim.noise_std:=0.0")
    states = client.collect(ValveState, "valve_state")
    wait_for(lambda: states, 30, "valve_state from the driver")
    pub = client.publisher(type(command(0)), "valve_command")
    client.wait_for_subscribers(pub)
    client.heartbeat(pub).publish(command(5, jammed=(1,), pressure=8e3))
    first = wait_for(lambda: [s for s in list(states) if s.last_sequence == 5], 5, "last_sequence 5")[0]
    t0 = first.header.stamp.sec + 1e-9 * first.header.stamp.nanosec

    def settled():
        for s in list(states)[-5:]:
            t = s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec
            if (s.last_sequence == 5 and abs(s.chamber_pressure[0] - 8e3) < 80 and
                    abs(s.fiber_pressure[1] - (-10e3)) < 500 and
                    all(abs(p) < 500 for j, p in enumerate(s.fiber_pressure) if j != 1)):
                return t
        return None

    t_settled = wait_for(settled, 10, "chamber at 8 kPa and fiber 1 at -10 kPa")
    assert t_settled - t0 < SETTLE_TIME


def test_jamming_fiber_k_bends_toward_it_and_matches_the_library(launch, client):
    from jam_model import forward_kinematics
    from jam_model.measurement import chamber_inputs, measured_inputs
    from jam_model.scene import load_scene

    scene = load_scene(SCENES / "omni.yaml")
    states, poses, pub = driver_and_model(launch, client)
    for sequence, k in enumerate((0, 3, 6), start=1):
        deadline_msg = f"a settled bent pose for fiber {k}"

        def bent():
            pub.publish(command(sequence, jammed=(k,)))   # keep the watchdog fed
            for s in reversed(list(states)):
                if s.last_sequence == sequence and s.fiber_pressure[k] < -9e3 and s.chamber_pressure[0] > 9.5e3:
                    return s
            return None

        state = wait_for(bent, 10, deadline_msg, poll=0.05)
        stamp = (state.header.stamp.sec, state.header.stamp.nanosec)
        match = wait_for(lambda: [p for p in list(poses) if (p.header.stamp.sec, p.header.stamp.nanosec) == stamp],
                         5, "the actuator_state computed from that valve_state")[0]
        fibers = measured_inputs(scene, list(state.fiber_names), list(state.fiber_pressure), scene.jam_threshold)
        chambers = chamber_inputs(scene, list(state.chamber_names), list(state.chamber_pressure))
        pattern = np.array([fibers[fiber_channel("seg0", j)][0] for j in range(8)])
        assert pattern.tolist() == [j == k for j in range(8)]
        expected = forward_kinematics(scene.segments, [pattern], np.array([chambers["seg0"]]), scene.ogden).tip
        assert np.abs(tip_of(match.tip) - expected[:3, 3]).max() < 1e-9
        assert match.header.frame_id == "jam_base"
        azimuth = math.atan2(match.tip.position.y, match.tip.position.x)
        assert abs(math.remainder(azimuth - k * math.pi / 4, 2 * math.pi)) < 1e-6
        assert math.hypot(match.tip.position.x, match.tip.position.y) > 0.03   # clearly bent


def test_watchdog_vents_and_the_pose_returns_to_straight(launch, client):
    states, poses, pub = driver_and_model(launch, client, "-p", "command_timeout:=0.5")
    # published until acknowledged (a best-effort reader can lose the first sample after matching), then no more
    publish_until(pub, command(9, jammed=(2,)), lambda: any(s.last_sequence == 9 for s in list(states)), 5,
                  "command 9 acknowledged")
    wait_for(lambda: any(s.last_sequence == 9 and not s.vented and s.chamber_pressure[0] > 5e3 for s in list(states)),
             5, "the command applied")
    last_valid = max(s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec for s in list(states) if s.last_sequence == 9)
    vented = wait_for(lambda: [s for s in list(states) if s.vented and s.last_sequence == 9], 5,
                      "the driver to vent")[0]
    t_vent = vented.header.stamp.sec + 1e-9 * vented.header.stamp.nanosec
    # The first vented state follows the last command by at most timeout + one publish period (+ slack
    # for the time between the command's arrival and the first state that echoed it).
    assert t_vent - last_valid <= 0.5 + 0.01 + 0.05
    assert any("vented" in f for f in vented.faults)
    straight = wait_for(lambda: [p for p in list(poses)[-3:]
                                 if math.hypot(p.tip.position.x, p.tip.position.y) < 1e-4 and p.tip.position.z < 0.125],
                        10, "the model's pose back to straight")
    assert straight[-1].segments[0].curvature < 1.0


BAD_COMMANDS = [
    (dict(fiber_names=["seg0/f0"], fiber_jammed=[True, False]), "fiber_names has 1"),
    (dict(vacuum_pressure=float("nan")), "finite"),
    (dict(chamber_pressure=[20e3]), "safe maximum"),
    (dict(chamber_names=["seg4"]), "unknown chamber"),
    (dict(fiber_names=["arm/f0"], fiber_jammed=[True]), "unknown fiber"),
]


def test_bad_commands_are_rejected_whole(launch, client):
    """Each bad command, after a good one: rejected, reported, nothing of it applied; the next
    good command is accepted. One driver for all cases (the cases share nothing but the node)."""
    from jam_interfaces.msg import ValveState

    driver = launch("jam_controller", "valve_driver", *OMNI)
    states = client.collect(ValveState, "valve_state", qos=500)
    pub = client.publisher(type(command(0)), "valve_command")
    client.wait_for_subscribers(pub)
    good_commands = client.heartbeat(pub)        # keeps the last good command alive, as a planner does
    sequence = 0
    for bad, reason in BAD_COMMANDS:
        good, wrong = sequence + 1, sequence + 2
        sequence = wrong
        fiber = good % 8
        good_commands.publish(command(good, jammed=(fiber,), pressure=5e3))
        wait_for(lambda: any(s.last_sequence == good and s.fiber_valve_open[fiber] and
                             not any("rejected" in f for f in s.faults) for s in list(states)), 5,
                 f"command {good} applied")
        msg = command(wrong, jammed=(0, 1), pressure=12e3)
        for key, value in bad.items():
            setattr(msg, key, value)
        pub.publish(msg)
        rejected = wait_for(lambda: [s for s in list(states)
                                     if any(f"command {wrong} rejected" in f for f in s.faults)],
                            5, f"the rejection of command {wrong} ({reason}) reported in faults")
        assert any(reason in f for f in rejected[-1].faults), rejected[-1].faults
        later = list(states)[-1]
        assert later.last_sequence == good
        assert later.chamber_setpoint[0] == 5e3
        assert [bool(v) for v in later.fiber_valve_open] == [j == fiber for j in range(8)]
        assert driver.proc.poll() is None


def diagnostics_levels(client):
    from diagnostic_msgs.msg import DiagnosticArray

    return client.collect(DiagnosticArray, "/diagnostics")


def test_diagnostics_report_ok_then_error_when_vented(launch, client):
    from diagnostic_msgs.msg import DiagnosticStatus

    diagnostics = diagnostics_levels(client)
    launch("jam_controller", "valve_driver", *OMNI)
    pub = client.publisher(type(command(0)), "valve_command")
    client.wait_for_subscribers(pub)
    idle = wait_for(lambda: list(diagnostics), 5, "a diagnostic before any command")[0]
    assert idle.status[0].level == DiagnosticStatus.OK and "idle" in idle.status[0].message
    heartbeat = client.heartbeat(pub)
    heartbeat.publish(command(1, jammed=(0,), pressure=5e3))
    ok = wait_for(lambda: [d for d in list(diagnostics) if d.status[0].level == DiagnosticStatus.OK
                           and d.status[0].values[0].value == "1"], 5, "an OK diagnostic while commands arrive")
    assert ok[0].status[0].hardware_id
    heartbeat.stop()           # the heartbeat ends: the shipped watchdog (1 s) vents
    error = wait_for(lambda: [d for d in list(diagnostics) if d.status[0].level == DiagnosticStatus.ERROR], 8,
                     "an ERROR diagnostic once the watchdog vented")
    assert "vented" in error[0].status[0].message
    values = {kv.key: kv.value for kv in error[0].status[0].values}
    assert values["vented"] == "True" and values["last_sequence"] == "1"


@pytest.mark.parametrize("fault, level, words", [
    (["-p", "sim.fault.leak_channel:=seg0"], "WARN", "leak on seg0"),
    (["-p", "sim.fault.stuck_channel:=seg0/f3", "-p", "sim.fault.stuck_mode:=vent"], "ERROR", "seg0/f3 stuck"),
])
def test_diagnostics_report_injected_faults(launch, client, fault, level, words):
    from diagnostic_msgs.msg import DiagnosticStatus

    diagnostics = diagnostics_levels(client)
    launch("jam_controller", "valve_driver", *OMNI, *fault)
    want = getattr(DiagnosticStatus, level)
    found = wait_for(lambda: [d for d in list(diagnostics) if d.status[0].level == want], 8,
                     f"a {level} diagnostic for the injected fault")
    assert words in found[0].status[0].message


def test_a_stuck_valve_shows_in_the_measured_state(launch, client):
    from jam_interfaces.msg import ValveState

    launch("jam_controller", "valve_driver", *OMNI, "-p", "sim.fault.stuck_channel:=seg0/f3",
           "-p", "sim.fault.stuck_mode:=vent")
    states = client.collect(ValveState, "valve_state", qos=500)
    pub = client.publisher(type(command(0)), "valve_command")
    client.wait_for_subscribers(pub)
    client.heartbeat(pub).publish(command(1, jammed=(3, 4), pressure=0.0))
    settled = wait_for(lambda: [s for s in list(states) if s.last_sequence == 1 and s.fiber_pressure[4] < -9e3], 5,
                       "fiber 4 at vacuum")
    assert abs(settled[-1].fiber_pressure[3]) < 500          # stuck at vent: no vacuum
    assert any("seg0/f3" in f and "stuck" in f for f in settled[-1].faults)


def test_model_ignores_invalid_and_stale_states(launch, client):
    from jam_interfaces.msg import ActuatorState, ValveState

    model = launch("jam_model", "model", *OMNI)
    poses = client.collect(ActuatorState, "actuator_state", qos=100)
    pub = client.publisher(ValveState, "valve_state")
    client.wait_for_subscribers(pub)

    def state(sec, fiber_pressure=None, names=None, chamber=5e3):
        msg = ValveState()
        msg.header.stamp.sec = sec
        msg.fiber_names = names or [fiber_channel("seg0", j) for j in range(8)]
        msg.fiber_pressure = fiber_pressure or [-10e3] + [0.0] * (len(msg.fiber_names) - 1)
        msg.fiber_valve_open = [p < -5e3 for p in msg.fiber_pressure]
        msg.chamber_names = ["seg0"]
        msg.chamber_setpoint = [chamber]
        msg.chamber_pressure = [chamber]
        return msg

    def delivered(msg, sec):
        """Publish until its pose arrives: the model reads valve_state best effort (QoS STATE_SUB), and the
        first sample right after matching can be lost."""
        publish_until(pub, msg, lambda: [p for p in list(poses) if p.header.stamp.sec == sec], 10,
                      f"the pose of the valid state stamped {sec} s", period=0.2)

    delivered(state(100), 100)
    stale = state(99)
    stale.header.stamp.nanosec = 500_000_000          # 0.5 s before the last valid state: stale, not a restart
    bad = [state(101, fiber_pressure=[float("nan")] + [0.0] * 7),
           state(102, names=[fiber_channel("seg0", j) for j in range(7)] + ["seg5/f0"]),
           state(103, chamber=float("inf")),
           stale]                                       # older than the last one used (by less than restart_threshold)
    for msg in bad:
        pub.publish(msg)
    delivered(state(104), 104)
    assert sorted({p.header.stamp.sec for p in poses}) == [100, 104]
    assert model.proc.poll() is None
    log = model.log()
    assert "ignoring a valve_state" in log and "Traceback" not in log
