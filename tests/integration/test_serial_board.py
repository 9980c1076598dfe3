"""board:=serial over a pty, against the virtual board: the topic tests unchanged, the handshake,
pulling the device mid-run (the vent sticks until a new target), lifecycle by its services."""

from __future__ import annotations

import os
import time

import pytest

from harness import SCENES, wait_for

import test_closed_loop as closed_loop

pytestmark = pytest.mark.integration

OMNI = ["--ros-args", "--params-file", str(SCENES / "omni.yaml")]


# The unchanged topic tests, with every valve_driver on board:=serial against a virtual board.
def test_serial_command_settles_and_is_echoed(serial_launch, client):
    closed_loop.test_command_settles_and_is_echoed(serial_launch, client)


def test_serial_jamming_fiber_k_bends_toward_it_and_matches_the_library(serial_launch, client):
    closed_loop.test_jamming_fiber_k_bends_toward_it_and_matches_the_library(serial_launch, client)


def test_serial_a_stuck_valve_shows_in_the_measured_state(serial_launch, client):
    closed_loop.test_a_stuck_valve_shows_in_the_measured_state(serial_launch, client)


def test_a_board_that_does_not_match_the_scene_stops_the_driver_with_one_fatal_line(launch, tmp_path):
    link = tmp_path / "arm-board"
    launch("jam_controller", "virtual_board", "--ros-args", "--params-file", str(SCENES / "arm.yaml"), "-p",
           f"link:={link}")
    wait_for(link.exists, 30, "the virtual board's link")
    driver = launch("jam_controller", "valve_driver", *OMNI, "-p", "board:=serial", "-p", f"serial.port:={link}")
    assert driver.wait_exit(30) == 2
    log = driver.log()
    fatal = [line for line in log.splitlines() if "[FATAL]" in line]
    assert len(fatal) == 1 and "does not match the scene" in fatal[0] and "chambers" in fatal[0], log
    assert "Traceback" not in log


def set_parameter(client, node: str, name: str, value) -> None:
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    setter = client.service_client(SetParameters, f"{node}/set_parameters", f"/jam/{node}")
    future = setter.call_async(SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()]))
    wait_for(future.done, 10, f"setting {name}")
    assert future.result().results[0].successful, future.result().results[0].reason


def test_pulling_the_device_mid_run_vents_the_board_and_the_vent_sticks_until_a_new_target(launch, client, tmp_path):
    """The held plan fails safe when the link goes (the planner reports it failed); after the device is back
    the held plan's heartbeat does not re-pressurize the board; a new target is applied and reached."""
    from geometry_msgs.msg import Vector3Stamped
    from jam_interfaces.msg import ExecutionState, ValveState

    link = tmp_path / "board"
    board = launch("jam_controller", "virtual_board", *OMNI, "-p", f"link:={link}")
    wait_for(link.exists, 30, "the virtual board's link")
    driver = launch("jam_controller", "valve_driver", *OMNI, "-p", "board:=serial", "-p", f"serial.port:={link}")
    launch("jam_model", "model", *OMNI)
    launch("jam_controller", "planner", *OMNI)
    states = client.collect(ValveState, "valve_state", qos=2000)
    measured = client.collect(ValveState, "virtual_board/measured_state", qos=2000)
    execution = client.collect(ExecutionState, "execution_state")
    pub = client.publisher(Vector3Stamped, "target_direction")
    client.wait_for_subscribers(pub)
    wait_for(lambda: states, 30, "valve_state")
    msg = Vector3Stamped()
    msg.vector.x, msg.vector.z = 0.5, 0.8
    pub.publish(msg)
    wait_for(lambda: [m for m in execution if m.event == m.EVENT_REACHED], 20, "reached")
    held = list(states)[-1]
    sequence, setpoint = held.last_sequence, held.chamber_setpoint[0]
    assert sequence > 0 and setpoint > 1e3 and not held.vented

    execution.clear()
    set_parameter(client, "virtual_board", "fault.disappear", True)        # unplug
    wait_for(lambda: not os.path.lexists(link), 5, "the link to vanish")
    gone_at = len(states)
    down = wait_for(lambda: [s for s in list(states)[gone_at:] if any(f.startswith("link down") for f in s.faults)],
                    5, "the link fault in valve_state")
    # Within one state period: at most the state in flight when the pty closed comes first.
    first = list(states).index(down[0])
    assert first - gone_at <= 2, [s.faults for s in list(states)[gone_at:first + 1]]
    assert down[0].vented and down[0].last_sequence == sequence     # the held command, vented
    failed = wait_for(lambda: [m for m in execution if m.phase == m.FAILED or m.event == m.EVENT_REACHED], 10,
                      "the planner's report of the vent")
    assert failed[0].event == failed[0].EVENT_FAILED_VENTED, failed[0].message
    board.wait_for_log("board watchdog: no frame from the host", 5)          # it vents by itself
    set_parameter(client, "virtual_board", "fault.disappear", False)       # plug back in
    back = wait_for(lambda: [s for s in list(states)[first:] if not any(f.startswith("link") for f in s.faults)],
                    15, "the link back")
    k = list(states).index(back[0])
    m0 = len(measured)
    time.sleep(2.0)                              # twice the driver's watchdog: a held heartbeat would be back
    after = list(states)[k:]
    assert after and all(s.vented and s.last_sequence == sequence for s in after), \
        next(s for s in after if not s.vented or s.last_sequence != sequence)
    board_side = list(measured)[m0:]
    assert board_side and all(abs(s.chamber_pressure[0]) < 300 and not any(s.fiber_valve_open) for s in board_side), \
        "the board was pressurized again without a new command"
    assert "new board session" in driver.log()
    s0 = len(execution)
    msg.vector.x, msg.vector.y = 0.0, 0.5                 # a new target leaves the vent
    pub.publish(msg)
    reached = wait_for(lambda: [m for m in list(execution)[s0:] if m.event == m.EVENT_REACHED or m.phase == m.FAILED],
                       20, "the new target's outcome")
    assert reached[0].event == reached[0].EVENT_REACHED, [m.message for m in execution]
    reached_state = list(states)[-1]
    assert not reached_state.vented and reached_state.last_sequence > sequence
    assert "Traceback" not in driver.log() + board.log()


def test_link_corruption_is_counted_and_reported_and_the_loop_goes_on(launch, client, tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from jam_interfaces.msg import ValveState

    link = tmp_path / "board"
    launch("jam_controller", "virtual_board", *OMNI, "-p", f"link:={link}", "-p", "fault.flip_rate:=0.002")
    wait_for(link.exists, 30, "the virtual board's link")
    launch("jam_controller", "valve_driver", *OMNI, "-p", "board:=serial", "-p", f"serial.port:={link}")
    states = client.collect(ValveState, "valve_state", qos=500)
    diagnostics = client.collect(DiagnosticArray, "/diagnostics")
    pub = client.publisher(type(closed_loop.command(0)), "valve_command")
    client.wait_for_subscribers(pub)
    client.heartbeat(pub).publish(closed_loop.command(3, jammed=(2,), pressure=6e3))
    wait_for(lambda: [s for s in list(states) if s.last_sequence == 3 and abs(s.chamber_pressure[0] - 6e3) < 300],
             10, "the command applied over a noisy link")
    drops = wait_for(lambda: [s for s in list(states) if any(f.startswith("link drops") for f in s.faults)], 10,
                     "CRC drops reported in faults")
    assert "crc" in next(f for f in drops[-1].faults if f.startswith("link drops"))
    warn = wait_for(lambda: [d for d in list(diagnostics) if d.status[0].level >= DiagnosticStatus.WARN and
                             "link drops" in d.status[0].message], 10, "a WARN diagnostic for the drops")
    values = {kv.key: kv.value for kv in warn[-1].status[0].values}
    assert int(values["link_dropped"]) > 0 and "link_drops" in values["fault_codes"]


def test_a_managed_serial_driver_follows_its_lifecycle_services(serial_launch, client):
    from jam_interfaces.msg import ValveState
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState

    serial_launch("jam_controller", "valve_driver", *OMNI, "-p", "autostart:=false")
    states = client.collect(ValveState, "valve_state", qos=500)
    get = client.node.create_client(GetState, "valve_driver/get_state")
    change = client.service_client(ChangeState, "valve_driver/change_state", "/jam/valve_driver")
    wait_for(get.service_is_ready, 30, "valve_driver/get_state")

    def state() -> str:
        future = get.call_async(GetState.Request())
        wait_for(future.done, 10, "get_state")
        return future.result().current_state.label

    def transition(tid: int) -> None:
        future = change.call_async(ChangeState.Request(transition=Transition(id=tid)))
        wait_for(future.done, 10, f"transition {tid}")
        assert future.result().success

    assert state() == "unconfigured"
    time.sleep(0.3)
    assert not states                                    # nothing published before configure
    transition(Transition.TRANSITION_CONFIGURE)
    assert state() == "inactive"
    wait_for(lambda: states, 10, "valve_state once configured")
    pub = client.publisher(type(closed_loop.command(0)), "valve_command")
    client.wait_for_subscribers(pub)
    heartbeat = client.heartbeat(pub)
    heartbeat.publish(closed_loop.command(1, jammed=(0,), pressure=5e3))
    wait_for(lambda: [s for s in list(states) if any("not active" in f for f in s.faults)], 5,
             "the command refused while inactive")
    transition(Transition.TRANSITION_ACTIVATE)
    assert state() == "active"
    heartbeat.publish(closed_loop.command(2, jammed=(0,), pressure=5e3))
    wait_for(lambda: [s for s in list(states) if s.last_sequence == 2 and not s.vented], 5, "applied once active")
    transition(Transition.TRANSITION_DEACTIVATE)
    wait_for(lambda: [s for s in list(states) if s.vented and any("deactivate" in f for f in s.faults)], 5,
             "vented by deactivate")
    heartbeat.stop()
    transition(Transition.TRANSITION_CLEANUP)
    assert state() == "unconfigured"
    # Configured again (the same board object opens the port again) and active: commands apply.
    transition(Transition.TRANSITION_CONFIGURE)
    transition(Transition.TRANSITION_ACTIVATE)
    assert state() == "active"
    again = len(states)
    heartbeat = client.heartbeat(pub)
    heartbeat.publish(closed_loop.command(3, jammed=(1,), pressure=5e3))
    wait_for(lambda: [s for s in list(states)[again:] if s.last_sequence == 3 and s.fiber_valve_open[1] and
                      s.chamber_pressure[0] > 4e3], 10, "a command applied after cleanup and configure")
    heartbeat.stop()


def test_the_conformance_kit_passes_the_virtual_board_and_fails_one_that_quantizes(launch, tmp_path):
    """board_conformance as a lab runs it, against the virtual_board executable: exit 0 and every check passed;
    against one started with fault.quantize:=100 (setpoints held at 100 Pa steps, declaring 0 Pa): exit 1,
    with SET_CHAMBERS failed for the reason."""
    import subprocess

    from harness import resolve_executable

    kit = str(resolve_executable("jam_controller", "board_conformance"))
    for name, extra, code in (("good", [], 0), ("quantizing", ["-p", "fault.quantize:=100"], 1)):
        link = tmp_path / f"{name}.link"
        board = launch("jam_controller", "virtual_board", *OMNI, "-p", f"link:={link}", *extra)
        wait_for(link.exists, 30, f"the {name} virtual board's link")
        out = subprocess.run([kit, "--port", str(link), "--out", str(tmp_path / f"{name}.md")], capture_output=True,
                             text=True, timeout=120)
        assert out.returncode == code, out.stdout + out.stderr
        rows = [line for line in out.stdout.splitlines() if line.startswith("| ")]
        fails = [line for line in rows if "| FAIL |" in line]
        if code == 0:
            assert len(rows) > 20 and not fails and "the board conforms" in out.stdout, out.stdout
        else:
            assert any(line.startswith("| SET_CHAMBERS applied | FAIL |") and "9000 Pa for 9037 Pa asked" in line
                       for line in fails), out.stdout
        board.stop()
