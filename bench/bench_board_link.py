#!/usr/bin/env python3
"""The serial board link over a pty: command -> acknowledged state latency and the state stream at 500 Hz.

The virtual board (``jam_controller virtual_board``, omni scene, the pneumatics of board:=sim)
runs as its own process on a pseudo-terminal; this process is the host, speaking the protocol of
docs/valve-board-protocol.md with the shared codec (``jam_controller.boards.protocol``) on the pty
(pyserial, raw), as ``board:=serial`` does.

- HELLO asks STATE at 500 Hz (the protocol's maximum) with a 0.5 s board watchdog.
- Latency: ``n`` commands (SET_CHAMBERS + SET_FIBERS of one new sequence, alternating patterns),
  one at a time after a random 0-4 ms pause (so the command falls anywhere in the state period);
  latency = host receive time of the first STATE whose ``acked_sequence`` is the command's, minus
  the host time the command was written. A command without such a STATE within 0.5 s is lost.
- Sustained stream: ``duration`` s with only heartbeats (every 0.1 s); achieved rate = STATE
  frames received / time; missing = gaps in the STATE counter; late = a STATE more than 1.5 state
  periods (3 ms) after the previous one; the decoder's drops (CRC, framing).

Discovery of the virtual board's ROS node stays on localhost (jam_controller.processes.localhost_env).

    python bench/bench_board_link.py [--quick] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import random
import select
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

RATE = 500          # Hz, asked in HELLO
WATCHDOG_MS = 500   # ms, board watchdog


class Host:
    """The pty's host end: a reader thread decoding frames, stamped on arrival (time.perf_counter, s)."""

    def __init__(self, port: str):
        import serial

        from jam_controller.boards import protocol as p

        self.p = p
        self.port = serial.Serial(port, 921600, timeout=0)
        self.decoder = p.Decoder()
        self.states: list[tuple[float, object]] = []     # (receive time s, State)
        self.capabilities = None
        self.cond = threading.Condition()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self) -> None:
        fd = self.port.fileno()
        while not self.stop.is_set():
            # select + os.read, as board:=serial does: pyserial's read(size) waits for size bytes or its timeout.
            ready, _, _ = select.select([fd], [], [], 0.05)
            if not ready:
                continue
            data = os.read(fd, 65536)
            now = time.perf_counter()
            if not data:
                continue
            for frame in self.decoder.feed(data):
                with self.cond:
                    if isinstance(frame, self.p.State):
                        self.states.append((now, frame))
                    elif isinstance(frame, self.p.Capabilities):
                        self.capabilities = frame
                    self.cond.notify_all()

    def send(self, *frames) -> float:
        data = b"".join(self.p.encode(f) for f in frames)
        t = time.perf_counter()
        self.port.write(data)
        return t

    def wait(self, predicate, timeout: float):
        deadline = time.perf_counter() + timeout
        with self.cond:
            while True:
                value = predicate()
                if value or time.perf_counter() > deadline:
                    return value
                self.cond.wait(max(0.0, min(0.05, deadline - time.perf_counter())))

    def close(self) -> None:
        self.stop.set()
        self.thread.join(1.0)
        self.port.close()


def stats_ms(samples) -> dict:
    a = np.asarray(samples, dtype=float) * 1e3
    if not a.size:
        return {"n": 0}
    return {"n": int(a.size), "median": float(np.median(a)), "p90": float(np.percentile(a, 90)),
            "p99": float(np.percentile(a, 99)), "max": float(a.max()), "min": float(a.min())}


def measure(n: int, duration: float, logs: Path) -> dict:
    from jam_controller.processes import NodeProcess, localhost_env, wait_for
    from jam_controller.scene_files import resolve_scene

    link = logs / "board.link"
    board = NodeProcess("jam_controller", "virtual_board",
                        ["--ros-args", "--params-file", str(resolve_scene("omni")), "-p", f"link:={link}"],
                        localhost_env(), logs)
    host = None
    try:
        wait_for(link.exists, 30, f"the virtual board's pty link {link}")
        host = Host(str(link))
        p = host.p
        host.send(p.Hello(RATE, WATCHDOG_MS))
        if not host.wait(lambda: host.capabilities, 5.0):
            raise RuntimeError(f"no CAPABILITIES from the virtual board; log:\n{board.log()}")
        caps = host.capabilities
        host.wait(lambda: len(host.states) > 50, 5.0)
        rng = random.Random(0)
        latencies, lost = [], 0
        nf = len(caps.fibers)
        for k in range(1, n + 1):
            time.sleep(rng.uniform(0.0, 0.004))
            seq = 1000 + k
            setpoint = 5000 + 1000 * (k % 2)
            sent = host.send(p.SetChambers(seq, ((0, setpoint),)),
                             p.SetFibers(seq, -10000, tuple((j, (j + k) % 4 == 0) for j in range(nf))))
            start = len(host.states)

            def acked():
                for t, s in host.states[start:]:
                    if s.acked_sequence == seq and t >= sent:
                        return t
                return None
            t = host.wait(acked, 0.5)
            if t is None:
                lost += 1
            else:
                latencies.append(t - sent)
        # Sustained stream: heartbeats only.
        first = len(host.states)
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < duration:
            host.send(p.Heartbeat())
            time.sleep(0.1)
        t1 = time.perf_counter()
        with host.cond:
            window = [(t, s) for t, s in host.states[first:] if t0 <= t <= t1]
        times = np.array([t for t, _ in window])
        counters = [s.counter for _, s in window]
        missing = sum(((b - a - 1) & 0xFFFF) for a, b in zip(counters, counters[1:]) if ((b - a - 1) & 0xFFFF) < 0x8000)
        intervals = np.diff(times)
        late_threshold = 1.5 / RATE
        stream = {"asked_hz": RATE, "duration_s": t1 - t0, "frames": len(window),
                  "achieved_hz": len(window) / (t1 - t0), "missing": int(missing),
                  "late": int((intervals > late_threshold).sum()), "late_threshold_ms": late_threshold * 1e3,
                  "interval_ms": stats_ms(intervals), "decoder_dropped": host.decoder.dropped_total,
                  "board_rx_dropped": int(window[-1][1].rx_dropped) if window else None}
        return {"latency_ms": {**stats_ms(latencies), "lost": lost, "sent": n},
                "latency_samples_ms": [x * 1e3 for x in latencies], "stream": stream,
                "board": {"name": caps.board, "fibers": nf, "chambers": len(caps.chambers),
                          "max_state_rate_hz": caps.max_state_rate}}
    finally:
        if host is not None:
            try:
                host.send(host.p.Vent(9999))
            except Exception:
                pass
            host.close()
        board.stop()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    n, duration = (100, 3.0) if args.quick else (1000, 10.0)
    with tempfile.TemporaryDirectory() as tmp:
        data = measure(n, duration, Path(tmp))
    data["config"] = {"scene": "omni", "state_rate_hz": RATE, "watchdog_ms": WATCHDOG_MS, "commands": n,
                      "duration_s": duration, "link": "pty (os.openpty, raw), pyserial on the host end"}
    lm, st = data["latency_ms"], data["stream"]
    print(f"command -> acknowledged state: median {lm.get('median', float('nan')):.3f} ms, "
          f"p99 {lm.get('p99', float('nan')):.3f} ms, lost {lm['lost']}/{lm['sent']}; stream at {RATE} Hz: "
          f"{st['achieved_hz']:.1f} Hz achieved, {st['missing']} missing, {st['late']} late", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(data, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
