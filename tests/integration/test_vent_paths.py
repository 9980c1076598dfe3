"""Every path that must depressurize the actuator, judged by what the board measures (every chamber
and sleeve at atmosphere within a stated time), not by the driver's ``vented`` flag: on the sim
board, the serial board (the virtual board on a pty, measured on its own side of the link) and the
Modbus device (measured in this process).

Paths: the planner's ``stop``, a goal canceled with ``cancel_action:=vent``, ``release`` (then the
driver's watchdog), the driver's ``vent`` service (and the vent sticks while the planner still
heartbeats), lifecycle deactivate and shutdown, SIGINT and SIGTERM of the driver, and a lost serial
link (the board's own watchdog). Timeouts are the shipped ones; ``ATMOSPHERE`` and ``VENT_TIME`` are
in tests/board_probe.py.
"""

from __future__ import annotations

import math
import signal
import time

import pytest

from board_probe import VENT_TIME, BoardProbe
from harness import SCENES, stamp, wait_for

import test_closed_loop as closed_loop

pytestmark = pytest.mark.integration

OMNI = ["--ros-args", "--params-file", str(SCENES / "omni.yaml")]
BOARDS = ["sim", "serial", "modbus"]
COMMAND_TIMEOUT = 1.0     # s, the driver's shipped watchdog
BOARD_WATCHDOG = 0.5      # s, the serial board's shipped watchdog (serial.board_watchdog)


@pytest.fixture
def probe(board_launch, client):
    probe = BoardProbe(board_launch.board, client, board_launch.devices)
    yield probe
    probe.close()


def direction_goal(azimuth_deg: float, bend_deg: float = 50.0):
    from jam_interfaces.action import ReachTarget

    goal = ReachTarget.Goal(target_type=ReachTarget.Goal.TARGET_DIRECTION)
    goal.header.frame_id = "jam_base"
    theta, phi = math.radians(bend_deg), math.radians(azimuth_deg)
    goal.direction.x, goal.direction.y, goal.direction.z = (math.sin(theta) * math.cos(phi),
                                                            math.sin(theta) * math.sin(phi), math.cos(theta))
    return goal


def call(client, srv_type, name: str, server: str, request=None):
    service = client.service_client(srv_type, name, server)
    future = service.call_async(request if request is not None else srv_type.Request())
    wait_for(future.done, 10, f"the {name} response")
    return future.result()


def now() -> float:
    return time.time()


def hold_a_command(client, probe):
    """Command 1 (fiber 2 jammed, 6 kPa) with a 0.1 s heartbeat, as a planner holds a plan; returns the
    heartbeat once the board measures it pressurized."""
    pub = client.publisher(type(closed_loop.command(0)), "valve_command")
    client.wait_for_subscribers(pub)
    heartbeat = client.heartbeat(pub, period=0.1)
    sent = now()
    heartbeat.publish(closed_loop.command(1, jammed=(2,), pressure=6e3))
    probe.wait_pressurized(4e3, after=sent)
    return heartbeat


def assert_last_state_vented(states: list, what: str) -> None:
    """The sim board's last reading, published as its driver stops: every valve closed, every setpoint 0."""
    time.sleep(0.2)            # the last state is on its way
    last = list(states)[-1]
    assert not any(last.fiber_valve_open) and all(p == 0.0 for p in last.chamber_setpoint), \
        (what, list(last.fiber_valve_open), list(last.chamber_setpoint))
    assert last.vented, what


@pytest.mark.parametrize("board_launch", BOARDS, indirect=True)
def test_stop_cancel_release_and_the_vent_service_depressurize_the_board(board_launch, client, probe):
    """The planner runs with its shipped defaults, except for the cancel: settle_time is set to 4 s (live)
    for that goal alone, so that it is still settling when the cancel comes on a loaded machine."""
    from rclpy.action import ActionClient
    from std_srvs.srv import Trigger

    from jam_interfaces.action import ReachTarget

    board_launch("jam_controller", "valve_driver", *OMNI)
    board_launch("jam_controller", "planner", *OMNI, "-p", "cancel_action:=vent")
    action = ActionClient(client.node, ReachTarget, "reach_target")
    wait_for(action.server_is_ready, 30, "the reach_target action server")
    client.wait_until_seen_by("/jam/planner")
    R = ReachTarget.Result

    def send(azimuth):
        sent = now()
        future = action.send_goal_async(direction_goal(azimuth))
        wait_for(future.done, 10, "the goal response")
        assert future.result().accepted
        probe.wait_pressurized(3e3, after=sent)
        return future.result()

    def result_of(handle):
        future = handle.get_result_async()
        wait_for(future.done, 20, "the goal result")
        return future.result().result

    def settle_time(value: float) -> None:
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        request = SetParameters.Request(parameters=[Parameter("settle_time", value=value).to_parameter_msg()])
        assert call(client, SetParameters, "planner/set_parameters", "/jam/planner", request).results[0].successful

    # A goal canceled while it settles, with cancel_action vent.
    settle_time(4.0)
    handle = send(0.0)
    t = now()
    cancel = handle.cancel_goal_async()
    wait_for(cancel.done, 10, "the cancel response")
    assert result_of(handle).outcome == R.CANCELED
    probe.assert_vented_after(t, VENT_TIME, "cancel with vent")
    settle_time(0.3)                          # the shipped default again

    # The planner's stop.
    send(90.0)
    t = now()
    assert call(client, Trigger, "stop", "/jam/planner").success
    probe.assert_vented_after(t, VENT_TIME, "stop")

    # release: the heartbeat ends and the driver's watchdog vents.
    handle = send(180.0)
    assert result_of(handle).outcome == R.REACHED
    t = now()
    assert call(client, Trigger, "release", "/jam/planner").success
    probe.assert_vented_after(t, COMMAND_TIMEOUT + VENT_TIME, "release, then the driver's watchdog")

    # The driver's vent service, while the planner holds the plan and keeps sending its heartbeat.
    handle = send(270.0)
    assert result_of(handle).outcome == R.REACHED
    t = now()
    assert call(client, Trigger, "vent", "/jam/valve_driver").success
    vented = probe.assert_vented_after(t, VENT_TIME, "the driver's vent service")
    probe.assert_stays_vented(vented.stamp, 2 * COMMAND_TIMEOUT, "after the driver's vent service")


@pytest.mark.parametrize("board_launch", BOARDS, indirect=True)
def test_lifecycle_deactivate_and_shutdown_depressurize_the_board(board_launch, client, probe):
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState

    driver = board_launch("jam_controller", "valve_driver", *OMNI)

    def transition(tid: int) -> None:
        result = call(client, ChangeState, "valve_driver/change_state", "/jam/valve_driver",
                      ChangeState.Request(transition=Transition(id=tid)))
        assert result.success, tid

    heartbeat = hold_a_command(client, probe)
    t = now()
    transition(Transition.TRANSITION_DEACTIVATE)
    vented = probe.assert_vented_after(t, VENT_TIME, "lifecycle deactivate")
    probe.assert_stays_vented(vented.stamp, COMMAND_TIMEOUT, "inactive, with the heartbeat still sent")
    transition(Transition.TRANSITION_ACTIVATE)
    sent = now()
    heartbeat.publish(closed_loop.command(2, jammed=(5,), pressure=6e3))
    probe.wait_pressurized(4e3, after=sent)
    t = now()
    transition(Transition.TRANSITION_ACTIVE_SHUTDOWN)
    if board_launch.board == "sim":      # the simulation stops with the driver's clock: its last reading
        assert_last_state_vented(probe.states(), "lifecycle shutdown")
    else:
        probe.assert_vented_after(t, VENT_TIME, "lifecycle shutdown")
    heartbeat.stop()
    assert driver.stop() == 0
    assert "Traceback" not in driver.log()


SIGNALS = [("serial", signal.SIGINT), ("serial", signal.SIGTERM), ("modbus", signal.SIGINT),
           ("modbus", signal.SIGTERM)]


@pytest.mark.parametrize("board_launch,signum", SIGNALS, indirect=["board_launch"],
                         ids=[f"{b}-{signal.Signals(s).name}" for b, s in SIGNALS])
def test_a_signal_to_the_driver_leaves_the_board_depressurized(board_launch, client, probe, signum):
    """The board outlives the driver: what it measures after the driver exited is the proof (before its
    own watchdog could vent it: the board's watchdog flag must not be what vented it)."""
    driver = board_launch("jam_controller", "valve_driver", *OMNI)
    heartbeat = hold_a_command(client, probe)
    t = now()
    driver.proc.send_signal(signum)
    assert driver.wait_exit(15) == 0
    heartbeat.stop()
    log = driver.log()
    assert "shutting down: every channel vented" in log and "Traceback" not in log, log
    probe.assert_vented_after(t, VENT_TIME, f"{signal.Signals(signum).name} to the driver")
    if board_launch.board == "serial":
        board = next(proc for proc in board_launch.processes if proc.name == "jam_controller/virtual_board")
        assert "board watchdog" not in board.log(), "the board vented on its own watchdog, not on the driver's VENT"


@pytest.mark.parametrize("board_launch", ["sim"], indirect=True)
def test_a_signal_to_a_sim_driver_vents_its_board_before_it_exits(board_launch, client):
    """The sim board lives in the driver's process: its last state shows every valve closed and every
    setpoint at 0 (the board's own reading after the vent, not the gate's flag)."""
    from jam_interfaces.msg import ValveState

    for signum in (signal.SIGINT, signal.SIGTERM):
        driver = board_launch("jam_controller", "valve_driver", *OMNI)
        states = client.collect(ValveState, "valve_state", qos=1000)
        pub = client.publisher(type(closed_loop.command(0)), "valve_command")
        client.wait_for_subscribers(pub)
        heartbeat = client.heartbeat(pub, period=0.1)
        heartbeat.publish(closed_loop.command(1, jammed=(2,), pressure=6e3))
        wait_for(lambda: [s for s in list(states) if s.chamber_pressure[0] > 4e3 and s.fiber_valve_open[2]], 20,
                 "the sim board pressurized")
        driver.proc.send_signal(signum)
        assert driver.wait_exit(15) == 0
        heartbeat.stop()
        assert_last_state_vented(states, signal.Signals(signum).name)


@pytest.mark.parametrize("board_launch", ["serial"], indirect=True)
def test_a_lost_serial_link_leaves_the_board_to_vent_on_its_own_watchdog(board_launch, client, probe):
    from jam_interfaces.msg import ValveState
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    board_launch("jam_controller", "valve_driver", *OMNI)
    states = client.collect(ValveState, "valve_state", qos=1000)
    heartbeat = hold_a_command(client, probe)
    t = now()
    request = SetParameters.Request(parameters=[Parameter("fault.disappear", value=True).to_parameter_msg()])
    assert call(client, SetParameters, "virtual_board/set_parameters", "/jam/virtual_board",
                request).results[0].successful
    probe.assert_vented_after(t, BOARD_WATCHDOG + VENT_TIME, "the link lost (the board's own watchdog)")
    down = wait_for(lambda: [s for s in list(states) if s.vented and s.last_sequence == 1 and stamp(s) > t], 10,
                    "the driver reporting the lost link as a vent of the last command")
    assert any(f.startswith("link down") for f in down[-1].faults), list(down[-1].faults)
    heartbeat.stop()
