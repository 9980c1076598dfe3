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
    parser.addoption("--board", choices=("sim", "serial"), default=os.environ.get("JAM_TEST_BOARD", "sim"),
                     help="board of every valve_driver the tests start: sim (default), or serial against a "
                          "virtual board on a pty started beside each driver (env JAM_TEST_BOARD)")


def _launcher(request, ros_env, tmp_path, board: str):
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
        proc = NodeProcess(package, executable, args, env or ros_env, tmp_path / "logs")
        if board_proc is not None:      # the driver stops first (it vents through the link), then the board
            started.insert(started.index(board_proc), proc)
        else:
            started.append(proc)
        return proc

    return start, started


@pytest.fixture
def launch(request, ros_env, tmp_path):
    """Start nodes as separate processes; stop them all afterwards and show their logs on failure.
    With ``--board serial`` every valve_driver runs board:=serial against a virtual board of its own."""
    start, started = _launcher(request, ros_env, tmp_path, request.config.getoption("--board"))
    yield start
    for proc in started:
        proc.stop()


@pytest.fixture
def serial_launch(request, ros_env, tmp_path):
    """``launch`` with every valve_driver on board:=serial against a virtual board (whatever --board says)."""
    start, started = _launcher(request, ros_env, tmp_path, "serial")
    yield start
    for proc in started:
        proc.stop()


@pytest.fixture
def client():
    from harness import Client

    c = Client()
    yield c
    c.close()
