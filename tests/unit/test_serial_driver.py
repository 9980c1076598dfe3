"""The valve driver in-process on board:=serial against the board side of the protocol on a pty
(tests/board_fixtures.PtyBoard): what the driver does when the board vents by itself (an e-stop,
its watchdog, its over-pressure cut-out), reboots, or the link goes, judged by what the board
applies and what valve_state says, in order. The node is not spun: the test calls its command and
tick callbacks; the board runs in real time on its own thread. Every wait is bounded."""

from __future__ import annotations

import time
import types

import pytest

from board_fixtures import PtyBoard
from harness import wait_for
from jam_controller.boards import protocol as p
from jam_controller.fault_wire import faults_from_state
from jam_controller.faults import FaultCode
from jam_model.scene import default_scene

SCENE = default_scene()                  # omni: seg0/f0 .. seg0/f7 and the chamber seg0
WAIT = 5.0                               # s, bound of every wait for an event
BOARD_WATCHDOG = 0.4                     # s, serial.board_watchdog of these drivers
PARAMS = {"serial.state_rate": 200, "serial.board_watchdog": BOARD_WATCHDOG, "serial.reconnect_period": 0.05,
          "serial.link_timeout": 0.1, "serial.resend_period": 0.05,
          # The driver's own watchdog far away: the test calls the driver's callbacks at its own pace.
          "command_timeout": 30.0}


@pytest.fixture
def device(tmp_path):
    board = PtyBoard(SCENE, tmp_path / "board.link", vacuum_min=-20_000, vacuum_max=-5_000)
    yield board
    board.stop()


@pytest.fixture
def driver(device):
    import rclpy

    from jam_controller import valve_driver_node

    args = ["--ros-args", "-p", "board:=serial", "-p", f"serial.port:={device.link}"]
    for key, value in PARAMS.items():
        args += ["-p", f"{key}:={value}"]
    context = rclpy.Context()
    rclpy.init(args=args, context=context)
    node = valve_driver_node.ValveDriver([], context=context)
    published = []
    node.state_pub = types.SimpleNamespace(publish=published.append)
    logged = []
    node.get_logger = lambda: types.SimpleNamespace(
        **{level: (lambda text, level=level, **_: logged.append((level, text)))
           for level in ("debug", "info", "warn", "warning", "error")})
    yield types.SimpleNamespace(node=node, published=published, logged=logged)
    node.on_shutdown()
    node.destroy_node()
    context.try_shutdown()


def command(sequence, pressure=6e3, vacuum=-10e3):
    from jam_interfaces.msg import ValveCommand

    msg = ValveCommand()
    msg.sequence = sequence
    msg.fiber_names = ["seg0/f1"]
    msg.fiber_jammed = [True]
    msg.vacuum_pressure = vacuum
    msg.chamber_names = ["seg0"]
    msg.chamber_pressure = [pressure]
    return msg


def state_where(d, predicate, what: str, heartbeat=None, timeout: float = WAIT):
    """Tick the driver (and send ``heartbeat`` each tick, as a planner holding a plan) until a published
    valve_state satisfies ``predicate``; returns it."""
    def step():
        if heartbeat is not None:
            d.node.on_command(heartbeat)
        d.node.on_tick()
        state = d.published[-1]
        return state if predicate(state) else None
    return wait_for(step, timeout, what)


def codes(state) -> set:
    return {f.code for f in faults_from_state(list(state.faults), list(state.fault_codes))}


def held(d, device, sequence=1):
    d.node.on_command(command(sequence))
    return state_where(d, lambda s: s.last_sequence == sequence and not s.vented and s.fiber_valve_open[1]
                       and s.chamber_setpoint[0] == 6e3, f"command {sequence} held")


def sets_after(device, since: int) -> list:
    """The SET frames the board applied from index ``since`` of its applied list."""
    return [f for f in device.core.applied[since:] if isinstance(f, (p.SetChambers, p.SetFibers))]


def assert_vent_sticks(d, device, cause: str, code: FaultCode | None) -> None:
    """The state shows the held command 1 vented with ``cause``; the held plan's heartbeat (sent on every
    tick for 0.5 s) applies nothing on the board; a new command leaves the vent."""
    vented = state_where(d, lambda s: s.vented, f"valve_state vented after {cause}", heartbeat=command(1))
    assert vented.last_sequence == 1, cause              # the last command, vented: the planner fails safe on it
    assert FaultCode.VENTED_BOARD in codes(vented) or FaultCode.VENTED_LINK in codes(vented), list(vented.faults)
    if code is not None:
        assert code in codes(vented), list(vented.faults)
    applied_at = len(device.core.applied)
    wait_for(lambda: device.core.session, WAIT, "the board in a session")
    end = time.monotonic() + 0.5
    while time.monotonic() < end:                        # the held plan's heartbeat, every tick
        d.node.on_command(command(1))
        d.node.on_tick()
        time.sleep(0.01)
    assert sets_after(device, applied_at) == [], sets_after(device, applied_at)
    assert d.published[-1].vented and d.published[-1].last_sequence == 1
    assert all(not o for o in device.core.fiber_open) and device.core.setpoints == [0]
    d.node.on_command(command(2))                        # a new target
    state_where(d, lambda s: s.last_sequence == 2 and not s.vented and s.fiber_valve_open[1], "command 2 applied")
    assert [f.sequence for f in sets_after(device, applied_at)][:1] == [2]


def test_a_board_that_vents_by_itself_vents_the_driver_and_the_vent_sticks(driver, device):
    held(driver, device)
    vents = len([f for f in device.core.applied if isinstance(f, p.Vent)])
    with device.lock:
        device.core.own_vent()                           # an e-stop on the board
    assert_vent_sticks(driver, device, "the board's own vent", FaultCode.BOARD_VENTED)
    assert len([f for f in device.core.applied if isinstance(f, p.Vent)]) == vents + 1     # the driver's VENT too


def test_an_over_pressure_cut_out_vents_the_driver_and_the_vent_sticks(driver, device):
    held(driver, device)
    with device.lock:
        device.core.trip_overpressure()
    assert_vent_sticks(driver, device, "the over-pressure cut-out", FaultCode.OVERPRESSURE)


def test_a_board_watchdog_vent_of_a_frozen_host_sticks_after_the_host_is_back(driver, device):
    """The host frozen for twice the board's watchdog (the board hears nothing): the board vents on its
    watchdog; once the host is back, the held plan's heartbeat must not re-pressurize it."""
    held(driver, device)
    device.deaf = True
    wait_for(lambda: device.core.watchdog_vented, WAIT, "the board's watchdog vent")
    device.deaf = False
    assert_vent_sticks(driver, device, "the board's watchdog", FaultCode.BOARD_WATCHDOG)


def test_a_board_that_rebooted_is_a_new_session_and_the_vent_sticks(driver, device):
    held(driver, device)
    with device.lock:
        device.core.reboot()
    assert_vent_sticks(driver, device, "a reboot", None)
    assert any("new board session" in text or "NOT_READY" in text for _, text in driver.logged), driver.logged


def test_a_lost_link_vents_and_the_vent_sticks_after_the_reconnect(driver, device):
    held(driver, device)
    device.unplug()
    down = state_where(driver, lambda s: FaultCode.LINK_DOWN in codes(s), "the link down", heartbeat=command(1))
    assert down.vented and down.last_sequence == 1 and FaultCode.VENTED_LINK in codes(down)
    device.plug()
    assert_vent_sticks(driver, device, "the lost link", FaultCode.VENTED_LINK)


def test_a_vacuum_outside_the_boards_declared_range_is_rejected_and_nothing_is_sent(driver, device):
    since = device.mark()
    driver.node.on_command(command(3, vacuum=-30e3))                 # inside (-E, 0), outside the board's range
    state = state_where(driver, lambda s: any("rejected" in f for f in s.faults), "the rejection")
    assert FaultCode.REJECTED in codes(state)
    assert "[-20000, -5000] Pa gauge (the vacuum range the board declares)" in " ".join(state.faults)
    assert [f for f in device.frames(since=since) if not isinstance(f, p.Heartbeat)] == []
