"""Session-wide test set-up.

The network rule holds for every process a test starts and for the test process itself:
DDS discovery stays on loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) in a ROS domain of
this test session's own, taken from rmw_test_fixture's isolation (a free domain id per
session) or, where that is not installed, derived from the process id.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

# Before anything can create a ROS context in this process.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_LOCALHOST_ONLY", None)
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
_ISOLATION = None


def pytest_configure(config):
    global _ISOLATION
    try:
        from rmw_test_fixture_implementation import rmw_test_isolation_start, rmw_test_isolation_stop

        os.environ.pop("ROS_DOMAIN_ID", None)
        rmw_test_isolation_start()
        _ISOLATION = rmw_test_isolation_stop
    except ImportError:
        pass
    if not os.environ.get("ROS_DOMAIN_ID"):
        os.environ["ROS_DOMAIN_ID"] = str(10 + os.getpid() % 90)
    # The isolation may set its own range variable; the rule wins.
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


# Started first under pytest-xdist (make test runs whole files on 2 workers): the longest files, so that the
# short unit files fill the end of the run instead of one long file running alone.
_LONGEST_FIRST = ("test_bench_report.py", "test_scenes.py", "test_shutdown.py", "test_hold.py", "test_calibration.py",
                  "test_vent_paths.py", "test_recording.py", "test_serial_board.py", "test_recovery.py",
                  "test_tip_feedback_loop.py", "test_action.py")


def pytest_collection_modifyitems(config, items):
    def weight(item) -> tuple:
        name = item.path.name
        first = _LONGEST_FIRST.index(name) if name in _LONGEST_FIRST else len(_LONGEST_FIRST)
        return (first, "integration" not in item.path.parts)
    items.sort(key=weight)      # stable: a file's tests keep their order


def pytest_unconfigure(config):
    if _ISOLATION is not None:
        _ISOLATION()


def pytest_report_header(config):
    return (f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')} "
            f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')}")


@pytest.hookimpl(tryfirst=True, hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    # A failing test shows the log of every node it started, in the failure report itself.
    if report.failed and report.when in ("setup", "call"):
        for proc in getattr(item, "jam_processes", []):
            report.sections.append((f"log of {proc.name} (pid {proc.proc.pid})", proc.log()))


@pytest.fixture
def ros_env() -> dict:
    """The environment every node process gets."""
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    env["RCUTILS_LOGGING_BUFFERED_STREAM"] = "0"
    return env


def pytest_addoption(parser):
    parser.addoption("--board", choices=("sim", "serial", "modbus"), default=os.environ.get("JAM_TEST_BOARD", "sim"),
                     help="board of every valve_driver the tests start: sim (default), serial against a "
                          "virtual board on a pty started beside each driver, or modbus against pymodbus's server "
                          "with the simulation behind it, in the test process on 127.0.0.1 (env JAM_TEST_BOARD)")


def _modbus_device(args: list[str], tmp_path: Path, index: int):
    """A simulated Modbus device for a valve_driver started with ``args``: the scene of its
    --params-file, its ``-p sim.*:=`` values, the scene's example map (config/boards/modbus-<scene>.yaml)
    or else a contiguous one; returns (device, the driver's extra arguments)."""
    import yaml

    from jam_controller.boards.modbus_device import SimulatedModbusDevice
    from jam_controller.boards.modbus_map import RegisterMap, load_map_file
    from jam_model.node_tools import params_files
    from jam_model.scene import default_scene, read_parameter_file, scene_from_parameters

    flat: dict = {}
    for path in params_files(args):
        flat.update(read_parameter_file(path)[0])
    scene = scene_from_parameters(flat) if flat else default_scene()
    sim = {}
    for flag, value in zip(args, args[1:]):
        if flag == "-p" and value.startswith("sim.") and ":=" in value and not value.startswith("sim.fault."):
            key, text = value[4:].split(":=", 1)
            sim[key] = yaml.safe_load(text)
    example = Path(__file__).resolve().parents[1] / "config" / "boards" / f"modbus-{scene.name}.yaml"
    if example.exists():
        register_map, map_file = load_map_file(example, scene), example
    else:
        register_map = RegisterMap.contiguous(scene.fiber_names, scene.chamber_names)
        map_file = tmp_path / f"modbus-map{index}.yaml"
        map_file.write_text(yaml.safe_dump({"/jam/valve_driver": {"ros__parameters": {
            "modbus": {"map": register_map.to_parameters()}}}}))
    device = SimulatedModbusDevice(scene, register_map, **sim).start()
    # A node's own section wins over -p (a /** rule): the device's port goes in a section too.
    port_file = tmp_path / f"modbus-port{index}.yaml"
    port_file.write_text(yaml.safe_dump({"/jam/valve_driver": {"ros__parameters": {
        "board": "modbus", "modbus": {"transport": "tcp", "host": "127.0.0.1", "port": device.port}}}}))
    return device, ["--params-file", str(map_file), "--params-file", str(port_file)]


def _launcher(request, ros_env, tmp_path, board: str, devices: list):
    from harness import NodeProcess, wait_for

    started: list[NodeProcess] = []
    request.node.jam_processes = started

    def start(package: str, executable: str, *args: str, env: dict | None = None) -> NodeProcess:
        args = list(args)
        board_proc = None
        if board == "serial" and (package, executable) == ("jam_controller", "valve_driver") and \
                not any(a.startswith("board:=") for a in args):
            # The same scene and sim.* parameters go to the virtual board (the driver ignores what it
            # does not declare); the driver talks to it through its pty.
            if "--ros-args" not in args:
                args = ["--ros-args", *args]
            link = tmp_path / f"board{len(started)}.link"
            board_proc = NodeProcess("jam_controller", "virtual_board", [*args, "-p", f"link:={link}"],
                                     env or ros_env, tmp_path / "logs")
            started.append(board_proc)
            try:
                wait_for(link.exists, 30, f"the virtual board's pty link {link}")
            except AssertionError as exc:
                raise AssertionError(f"{exc}; log:\n{board_proc.log()}") from None
            args += ["-p", "board:=serial", "-p", f"serial.port:={link}"]
        if board == "modbus" and (package, executable) == ("jam_controller", "valve_driver") and \
                not any(a.startswith("board:=") for a in args):
            if "--ros-args" not in args:
                args = ["--ros-args", *args]
            device, extra = _modbus_device(args, tmp_path, len(devices))
            devices.append(device)
            args += extra
        proc = NodeProcess(package, executable, args, env or ros_env, tmp_path / "logs")
        if board_proc is not None:      # the driver stops first (it vents through the link), then the board
            started.insert(started.index(board_proc), proc)
        else:
            started.append(proc)
        return proc

    start.devices = devices       # the simulated Modbus devices, in start order
    start.board = board
    start.processes = started     # every process started, the virtual boards included
    return start, started


def _launch_fixture(request, ros_env, tmp_path, board: str):
    devices: list = []
    start, started = _launcher(request, ros_env, tmp_path, board, devices)
    try:
        yield start
    finally:
        for proc in started:
            proc.stop()
        for device in devices:      # after the drivers: they vent through it when they stop
            device.stop()


@pytest.fixture
def launch(request, ros_env, tmp_path):
    """Start nodes as separate processes; stop them all afterwards and show their logs on failure.
    With ``--board serial`` every valve_driver runs board:=serial against a virtual board of its own,
    with ``--board modbus`` board:=modbus against a simulated Modbus device of its own."""
    yield from _launch_fixture(request, ros_env, tmp_path, request.config.getoption("--board"))


@pytest.fixture
def serial_launch(request, ros_env, tmp_path):
    """``launch`` with every valve_driver on board:=serial against a virtual board (whatever --board says)."""
    yield from _launch_fixture(request, ros_env, tmp_path, "serial")


@pytest.fixture
def modbus_launch(request, ros_env, tmp_path):
    """``launch`` with every valve_driver on board:=modbus against pymodbus's server with the simulated
    pneumatics behind it, in this process on 127.0.0.1 (whatever --board says)."""
    yield from _launch_fixture(request, ros_env, tmp_path, "modbus")


@pytest.fixture
def board_launch(request, ros_env, tmp_path):
    """``launch`` with every valve_driver on the board the test is parametrized with (``indirect``):
    sim, serial or modbus (whatever --board says); ``board_launch.board`` names it."""
    yield from _launch_fixture(request, ros_env, tmp_path, request.param)


@pytest.fixture
def client():
    from harness import Client

    c = Client()
    yield c
    c.close()
