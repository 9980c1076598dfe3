"""Start the stack's nodes as separate processes, the way a user's `ros2 run` would.

Used by the demo, the benchmarks and the test harness (one implementation for all):
executables are resolved as ``ros2 run`` resolves them (ament index, then lib/<pkg>/<exe>),
every process gets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, its output goes to a log file,
and stopping is SIGINT, then SIGKILL.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Callable, Sequence

__all__ = ["Client", "CpuHogs", "NodeProcess", "localhost_env", "package_prefix", "resolve_executable", "wait_for"]


def localhost_env(domain_id: int | None = None, base: dict | None = None) -> dict:
    """An environment whose DDS discovery stays on this machine, in ``domain_id`` if given."""
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_LOCALHOST_ONLY", None)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def package_prefix(package: str) -> Path:
    """The install prefix of ``package`` as the ament index finds it: the first prefix of
    AMENT_PREFIX_PATH with share/ament_index/resource_index/packages/PKG."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for prefix in prefixes:
        if Path(prefix, "share", "ament_index", "resource_index", "packages", package).is_file():
            return Path(prefix)
    raise LookupError(f"package {package!r} not found on AMENT_PREFIX_PATH={prefixes}")


def resolve_executable(package: str, executable: str) -> Path:
    """Find an executable exactly as ``ros2 run PKG EXE`` does.

    1. the package's prefix in the ament index (:func:`package_prefix`);
    2. the one executable file named EXE under <prefix>/lib/PKG/.
    """
    lib = package_prefix(package) / "lib" / package
    found = [Path(root, name) for root, _, files in os.walk(lib) for name in files
             if name == executable and os.access(Path(root, name), os.X_OK)]
    if len(found) != 1:
        raise LookupError(f"{len(found)} executables named {executable!r} under {lib}: {found}")
    return found[0]


class NodeProcess:
    """One node started as its own process, with its output in a log file."""

    def __init__(self, package: str, executable: str, args: Sequence[str], env: dict, log_dir: Path):
        path = resolve_executable(package, executable)
        self._start(f"{package}/{executable}", [str(path), *args], env, log_dir)

    @classmethod
    def command(cls, name: str, argv: Sequence[str], env: dict, log_dir: Path) -> "NodeProcess":
        """Any command (e.g. a helper script) started, logged and stopped the same way."""
        proc = cls.__new__(cls)
        proc._start(name, list(argv), env, log_dir)
        return proc

    def _start(self, name: str, argv: list, env: dict, log_dir: Path) -> None:
        self.name = name
        self.path = Path(argv[0])
        log_dir.mkdir(parents=True, exist_ok=True)
        self.log_path = log_dir / f"{name.replace('/', '.')}.{int(time.monotonic() * 1e3)}.log"
        self._log = open(self.log_path, "wb")
        self.proc = subprocess.Popen(argv, env=env, stdout=self._log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL)

    def log(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def wait_for_log(self, text: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.log():
                return
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f"{self.name} did not log {text!r} within {timeout} s; log:\n{self.log()}")

    def stop(self, timeout: float = 10.0) -> int:
        """SIGINT, then SIGKILL after ``timeout``; returns the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self._log.close()
        return self.proc.returncode

    def wait_exit(self, timeout: float) -> int:
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired as exc:
            raise AssertionError(f"{self.name} still running after {timeout} s; log:\n{self.log()}") from exc


_HOG = ("import sys, time\n"
        "end = time.monotonic() + float(sys.argv[1])\n"
        "while time.monotonic() < end:\n"
        "    pass\n")


class CpuHogs:
    """``count`` busy loops beside the stack, each a process of its own at this process's niceness, for
    load tests and benchmarks. Each ends by itself after ``seconds`` (a bound even if nobody stops it);
    :meth:`stop` (or leaving the ``with`` block) kills the ones still running."""

    def __init__(self, count: int, seconds: float):
        self.procs = []
        try:
            for _ in range(count):
                self.procs.append(subprocess.Popen([sys.executable, "-c", _HOG, f"{seconds:.3f}"],
                                                   stdin=subprocess.DEVNULL))
        except BaseException:
            self.stop()
            raise

    def running(self) -> int:
        return sum(p.poll() is None for p in self.procs)

    def stop(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.kill()
        for p in self.procs:
            p.wait(5)

    def __enter__(self) -> "CpuHogs":
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def wait_for(predicate: Callable[[], object], timeout: float, what: str, poll: float = 0.01):
    """Poll until predicate() is truthy; fail saying ``what`` did not happen."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(poll)


def publish_until(publisher, msg, done: Callable[[], object], timeout: float, what: str, period: float = 0.1):
    """Publish ``msg`` every ``period`` s until done() is truthy (returned), for readers that read best
    effort (the driver's valve_command, the model's valve_state): a sample published right after the
    writer matched can be lost before the reader has matched the writer too."""
    next_send = 0.0

    def sent_and_done():
        nonlocal next_send
        if time.monotonic() >= next_send:
            publisher.publish(msg)
            next_send = time.monotonic() + period
        return done()

    return wait_for(sent_and_done, timeout, what)


class Heartbeat:
    """Publish a message now and again every ``period`` s until :meth:`stop`."""

    def __init__(self, node, publisher, period: float):
        self._publisher = publisher
        self._message = None
        self._lock = threading.Lock()
        self._timer = node.create_timer(period, self._resend)

    def publish(self, message) -> None:
        with self._lock:
            self._message = message
        self._publisher.publish(message)

    def _resend(self) -> None:
        with self._lock:
            message = self._message
        if message is not None:
            self._publisher.publish(message)

    def stop(self) -> None:
        self._timer.cancel()


class Client:
    """An rclpy node in this process (tests, demo, benchmarks), spun in a background thread."""

    def __init__(self, name: str = "test_client", namespace: str = "/jam"):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, namespace=namespace, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._running = True
        self._thread.start()

    def _spin(self):
        while self._running and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # context shut down under us
                break

    def collect(self, msg_type, topic: str, qos: int = 50) -> list:
        """Subscribe and gather every message in a list (appended from the spin thread)."""
        received: list = []
        self.node.create_subscription(msg_type, topic, received.append, qos)
        return received

    def publisher(self, msg_type, topic: str, qos: int = 10):
        return self.node.create_publisher(msg_type, topic, qos)

    def heartbeat(self, publisher, period: float = 0.3) -> "Heartbeat":
        """Resend the last message given to the returned object's ``publish`` every ``period`` s, as a
        planner holding a plan does (for clients that drive the valve driver directly)."""
        return Heartbeat(self.node, publisher, period)

    def wait_for_subscribers(self, publisher, count: int = 1, timeout: float = 15.0) -> None:
        wait_for(lambda: publisher.get_subscription_count() >= count, timeout,
                 f"{count} subscriber(s) on {publisher.topic_name}")

    def service_client(self, srv_type, name: str, server: str, timeout: float = 30.0):
        """A client of service ``name`` that is ready and known to its server node ``server`` (fully
        qualified), so the first reply is not lost (``wait_until_seen_by``)."""
        client = self.node.create_client(srv_type, name)
        wait_for(client.service_is_ready, timeout, f"the {name} service")
        self.wait_until_seen_by(server, timeout)
        return client

    def wait_until_seen_by(self, node_name: str, timeout: float = 30.0) -> None:
        """Wait until the process of node ``node_name`` (fully qualified) knows this client's
        endpoints (``jam_controller.discovery``): call it after making the service or action clients."""
        from .discovery import seen_by

        def wait_done(future, seconds):
            end = time.monotonic() + seconds
            while (future is None or not future.done()) and time.monotonic() < end:
                time.sleep(0.01)

        if not seen_by(self.node, node_name, timeout, wait_done):
            raise AssertionError(f"{node_name} did not answer a probe within {timeout} s: it has not "
                                 "discovered this client, or it is not running")

    def close(self):
        self._running = False
        self._thread.join(2.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)
