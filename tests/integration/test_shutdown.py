"""Stopping is clean at any moment: SIGINT, SIGTERM, or SIGINT then SIGTERM (as launch does),
while data flows and the CPU is loaded. Exit 0, no traceback, and the driver vents on its way out."""

from __future__ import annotations

import os
import random
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.integration

# Rounds of three nodes stopped in a random order at random moments. The signal kinds go round (a Latin
# square: in every three rounds each node gets each kind once), so `make test`'s 6 rounds stop every node
# under every kind twice; `make soak` (JAM_SOAK=1) runs 21.
ROUNDS = 21 if os.environ.get("JAM_SOAK") == "1" else 6
NODES = [("jam_controller", "valve_driver"), ("jam_model", "model"), ("jam_controller", "planner")]
SIGNALS = ["SIGINT", "SIGTERM", "SIGINT+SIGTERM"]


@pytest.fixture
def cpu_load():
    """One busy process beside the test (the machine has two cores)."""
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    yield
    busy.kill()
    busy.wait(5)


def send(proc, how: str) -> None:
    import signal

    if how == "SIGTERM":
        proc.proc.send_signal(signal.SIGTERM)
    else:
        proc.proc.send_signal(signal.SIGINT)
        if how == "SIGINT+SIGTERM":
            time.sleep(random.uniform(0.0, 0.05))
            proc.proc.send_signal(signal.SIGTERM)


def test_every_node_stops_cleanly_at_random_moments_while_data_flows(launch, client, cpu_load):
    from geometry_msgs.msg import Vector3Stamped

    rng = random.Random(20261215)
    pub = client.publisher(Vector3Stamped, "target_direction")
    stopped = {name: 0 for _, name in NODES}
    kinds = set()      # (node, signal kind) seen
    for round_ in range(ROUNDS):
        procs = [launch(package, executable) for package, executable in NODES]
        for proc in procs:
            proc.wait_for_log("[INFO]", timeout=60)
        # Targets keep coming (the planner plans, commands flow to the driver, states to everyone).
        msg = Vector3Stamped()
        msg.vector.x, msg.vector.y, msg.vector.z = rng.uniform(-1, 1), rng.uniform(-1, 1), 1.0
        order = rng.sample(procs, len(procs))
        moments = sorted(rng.uniform(0.0, 1.0) for _ in procs)
        t0 = time.monotonic()
        for proc, moment in zip(order, moments):
            while time.monotonic() - t0 < moment:
                pub.publish(msg)
                time.sleep(0.02)
            name = proc.name.split("/")[1]
            how = SIGNALS[(round_ + [n for _, n in NODES].index(name)) % len(SIGNALS)]
            kinds.add((name, how))
            send(proc, how)
        for proc in procs:
            code = proc.proc.wait(30)
            log = proc.log()
            assert code == 0, f"round {round_}: {proc.name} exited {code}\n{log}"
            assert "Traceback" not in log and "RCLError" not in log, f"round {round_}: {proc.name}\n{log}"
            stopped[proc.name.split("/")[1]] += 1
        driver = procs[0]
        assert "shutting down: every channel vented" in driver.log(), driver.log()
    assert stopped == {name: ROUNDS for _, name in NODES}
    assert {(name, how) for name, how in kinds} == {(n, h) for _, n in NODES for h in SIGNALS}, sorted(kinds)
