"""The demo's own start-up failures: one line, exit 2, nothing left running (no ROS needed)."""

from __future__ import annotations

from pathlib import Path

from jam_controller import demo

SCENES = Path(__file__).resolve().parents[2] / "config" / "scenes"


def test_an_invalid_scene_file_is_one_line_and_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text((SCENES / "omni.yaml").read_text().replace("      fiber_count: 8", "      fiber_count: 4"))
    assert demo.main(["--scene", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert "invalid scene file" in err and "fiber_count = 4" in err


def test_a_failed_start_up_stops_the_nodes_already_started(tmp_path, monkeypatch, capsys):
    started, stopped = [], []

    class FakeProcess:
        def __init__(self, package, executable, args, env, log_dir):
            if executable == "planner":
                raise LookupError("0 executables named 'planner'")
            started.append(executable)

        def stop(self):
            stopped.append(started[len(stopped)])
            return 0

    monkeypatch.setattr(demo, "NodeProcess", FakeProcess)
    import jam_controller.discovery

    monkeypatch.setattr(jam_controller.discovery, "running_stack", lambda *a, **k: [])   # not what is tested here
    code = demo.main(["--scene", str(SCENES / "omni.yaml"), "--out", str(tmp_path / "out")])
    assert code == 2
    assert started == ["valve_driver", "model"] and sorted(stopped) == sorted(started)
    err = capsys.readouterr().err
    assert "cannot start the nodes" in err and "Traceback" not in err


def test_the_demo_refuses_to_start_over_a_running_stack(tmp_path, capsys):
    """A valve_driver already running (answering) in /jam of this domain: one line naming it, exit 2, no node
    started."""
    import rclpy

    import threading

    from rclpy.executors import SingleThreadedExecutor

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("valve_driver", namespace="/jam", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinning = threading.Event()
    spinning.set()

    def spin():          # a running node answers (a dead one's graph entry would not)
        while spinning.is_set():
            executor.spin_once(timeout_sec=0.05)
    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    try:
        code = demo.main(["--scene", str(SCENES / "omni.yaml"), "--out", str(tmp_path / "out"), "--no-record"])
    finally:
        spinning.clear()
        thread.join(2.0)
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
    assert code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "/jam/valve_driver" in err and "already running" in err, err
    assert not (tmp_path / "out" / "logs").exists()        # nothing was started
