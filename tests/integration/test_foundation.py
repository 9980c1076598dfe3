"""The workspace as a ROS user meets it: executables found as `ros2 run` finds them, started,
stopped with SIGINT, refusing bad parameters with one clear line."""

from __future__ import annotations

import os
import re

import pytest

from harness import SCENES, publish_until, resolve_executable, wait_for
from jam_model.channels import fiber_channel

pytestmark = pytest.mark.integration

EXECUTABLES = [("jam_model", "model"), ("jam_controller", "planner"), ("jam_controller", "valve_driver")]


def test_generated_types_import():
    from jam_interfaces.msg import (ActuatorState, FiberStiffness, FiberStiffnessArray, Plan, SegmentState,
                                    ValveCommand, ValveState)
    from jam_interfaces.srv import Solve

    assert Plan.OK == 0 and Plan.APPROXIMATE == 1 and Plan.UNREACHABLE == 2 and Plan.INVALID == 3
    assert ValveCommand().vacuum_pressure == 0.0
    assert ValveState().fiber_names == []
    assert isinstance(Plan().command, ValveCommand)
    assert Solve.Response().plan.status == Plan.OK
    assert SegmentState.MODE_LOCKED == 2
    assert FiberStiffnessArray().fibers == [] and FiberStiffness().name == ""
    assert ActuatorState().segments == []


@pytest.mark.parametrize("package, executable", EXECUTABLES)
def test_executable_resolves_like_ros2_run(package, executable):
    path = resolve_executable(package, executable)
    prefix = path.parents[2]
    assert path.parent == prefix / "lib" / package
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / package).is_file()
    assert (prefix / "share" / package / "package.xml").read_text().count('format="3"') == 1
    assert os.access(path, os.X_OK)


@pytest.mark.parametrize("package, executable", EXECUTABLES)
@pytest.mark.parametrize("scene", ["default", "omni", "arm"])
def test_starts_and_stops_cleanly_on_sigint(launch, package, executable, scene):
    args = [] if scene == "default" else ["--ros-args", "--params-file", str(SCENES / f"{scene}.yaml")]
    proc = launch(package, executable, *args)
    proc.wait_for_log("[INFO]", timeout=30)
    assert proc.proc.poll() is None, proc.log()
    assert proc.stop() == 0, proc.log()
    assert "Traceback" not in proc.log()


@pytest.mark.parametrize("package, executable", EXECUTABLES)
@pytest.mark.parametrize("args, words", [
    (["-p", "pressure_max:=-5000.0"], ["pressure_max", "> 0"]),
    (["--params-file", "/nonexistent/scene.yaml"], ["/nonexistent/scene.yaml", "does not exist"]),
    (["-p", "vacuum_pressure:=-90000.0"], ["vacuum_pressure"]),
])
def test_bad_parameters_stop_with_one_clear_line(launch, package, executable, args, words):
    proc = launch(package, executable, "--ros-args", *args)
    code = proc.wait_exit(timeout=30)
    log = proc.log()
    assert code != 0, log
    assert "Traceback" not in log, log
    fatal = [line for line in log.splitlines() if "FATAL" in line]
    assert len(fatal) == 1, log
    for word in words:
        assert word in fatal[0], log


def test_valve_driver_bad_rate_is_refused(launch):
    proc = launch("jam_controller", "valve_driver", "--ros-args", "-p", "publish_rate:=-1.0")
    assert proc.wait_exit(timeout=30) != 0
    assert re.search(r"FATAL.*publish_rate", proc.log()), proc.log()


def test_valve_driver_echoes_the_command_sequence(launch, client):
    from jam_interfaces.msg import ValveCommand, ValveState

    launch("jam_controller", "valve_driver")
    states = client.collect(ValveState, "valve_state")
    first = wait_for(lambda: states[:1], 30, "a ValveState from start-up, before any command")[0]
    assert first.last_sequence == 0
    assert list(first.fiber_names) == [fiber_channel("seg0", j) for j in range(8)]
    assert list(first.chamber_names) == ["seg0"]
    pub = client.publisher(ValveCommand, "valve_command")
    client.wait_for_subscribers(pub)
    msg = ValveCommand(sequence=42, fiber_names=["seg0/f2"], fiber_jammed=[True], vacuum_pressure=-10e3,
                       chamber_names=["seg0"], chamber_pressure=[5e3])
    # the driver reads best effort: the first sample after matching can be lost (resends are heartbeats)
    publish_until(pub, msg, lambda: [s for s in list(states) if s.last_sequence == 42], 10,
                  "a ValveState with last_sequence 42")
    # The valves switch after their delay (4 ms): a later state shows the command applied.
    applied = wait_for(lambda: [s for s in list(states) if s.last_sequence == 42 and s.fiber_valve_open[2]],
                       5, "fiber seg0/f2 open to vacuum after command 42")
    assert applied[-1].chamber_setpoint[0] == 5e3
    assert [bool(v) for j, v in enumerate(applied[-1].fiber_valve_open) if j != 2] == [False] * 7
    assert not applied[-1].vented


def test_a_client_waits_until_the_server_s_process_has_discovered_it(launch, client):
    """The probe behind Client.service_client: answered once the driver knows this client, and a
    node that is not there fails it naming the node, instead of a later call waiting for a reply."""
    from std_srvs.srv import Trigger

    launch("jam_controller", "valve_driver")
    vent = client.service_client(Trigger, "vent", "/jam/valve_driver")
    future = vent.call_async(Trigger.Request())
    assert wait_for(future.done, 10, "the vent response") and future.result().success
    with pytest.raises(AssertionError, match="/jam/nobody did not answer a probe within 0.5 s"):
        client.wait_until_seen_by("/jam/nobody", timeout=0.5)
    assert not [c for c in client.node.clients if "nobody" in c.srv_name]      # the probe is gone


@pytest.mark.skipif(os.environ.get("JAM_MAKE_TEST") != "1",
                    reason="checks what `make test` built; run through `make test` (sources may have changed since)")
def test_the_workspace_is_up_to_date_after_a_build():
    """`make test` ran `make build` first: a second run has nothing to rebuild or reinstall."""
    import subprocess

    from harness import REPO

    proc = subprocess.run(["make", "-q", "build"], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, "make build is not up to date: " + proc.stdout + proc.stderr


@pytest.mark.parametrize("package, executable", EXECUTABLES)
def test_an_invalid_scene_file_stops_the_node_with_one_line(launch, package, executable, tmp_path):
    scene = tmp_path / "bad.yaml"
    scene.write_text((SCENES / "omni.yaml").read_text().replace("      fiber_count: 8", "      fiber_count: 4"))
    proc = launch(package, executable, "--ros-args", "--params-file", str(scene))
    assert proc.wait_exit(timeout=30) != 0
    log = proc.log()
    fatal = [line for line in log.splitlines() if "FATAL" in line]
    assert len(fatal) == 1 and "8 angles" in fatal[0] and "fiber_count = 4" in fatal[0], log
    assert "Traceback" not in log


@pytest.mark.parametrize("package,executable,parameter,unit", [
    ("jam_controller", "planner", "position_tolerance = 0.001", "m;"),
    ("jam_controller", "valve_driver", "command_timeout = 1.0", "s;"),
    ("jam_model", "model", "display_rate = 20.0", "Hz ")])
def test_help_prints_every_parameter_with_its_unit_and_exits_0(ros_env, package, executable, parameter, unit):
    import subprocess

    out = subprocess.run([str(resolve_executable(package, executable)), "--help"], env=ros_env, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr
    assert out.stdout.startswith(f"usage: {executable} ")
    line = next(ln for ln in out.stdout.splitlines() if ln.strip().startswith(parameter))
    assert unit in line, line
    assert "Traceback" not in out.stderr and "ready" not in out.stderr     # nothing was started (no board opened)
