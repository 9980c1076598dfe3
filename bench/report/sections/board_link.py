"""Subsection of section 4: the serial board link over a pty with the virtual board (bench/bench_board_link.py):
command -> acknowledged state latency and the sustained state rate at 500 Hz."""

from __future__ import annotations

from ..markdown import M, Report, fnum

PARENT = "ros"
ORDER = 2
KEY = "board_link"
SCRIPT = "bench_board_link.py"


def render(rep: Report, data: dict, ctx: dict) -> None:
    c, lm, st = data.get("config", {}), data.get("latency_ms", {}), data.get("stream", {})
    rep.add("### Serial board link over a pty: command -> acknowledged state, state stream at 500 Hz", "")
    rep.add(f"Source: `bench/bench_board_link.py`. The virtual board (`jam_controller virtual_board`, "
            f"{c.get('scene')} scene, the pneumatics of board:=sim) runs as its own process on a pty; this process "
            f"is the host and speaks the protocol of docs/valve-board-protocol.md with the shared codec. HELLO asks "
            f"STATE at {fnum(c.get('state_rate_hz'))} Hz. Latency: {c.get('commands')} commands (SET_CHAMBERS + "
            f"SET_FIBERS, one at a time after a random 0-4 ms pause) from the write to the first STATE that shows "
            f"the command's sequence acknowledged: it includes the wait for the next STATE (up to one 2 ms period). "
            f"Stream: {fnum(c.get('duration_s'))} s of heartbeats only; late = a STATE more than "
            f"{fnum(st.get('late_threshold_ms'))} ms after the previous one; missing = gaps in the STATE counter.", "")
    rep.table(["measurement", "median ms", "p90 ms", "p99 ms", "max ms", "lost"],
              [["command -> acknowledged STATE", M("ros.board_link.latency_median_ms", lm.get("median"), "ms"),
                fnum(lm.get("p90")), M("ros.board_link.latency_p99_ms", lm.get("p99"), "ms"), fnum(lm.get("max")),
                f"{lm.get('lost')}/{lm.get('sent')}"]])
    iv = st.get("interval_ms", {})
    rep.table(["asked Hz", "achieved Hz", "frames", "missing", "late", "interval median ms", "interval p99 ms",
               "interval max ms", "dropped (host, board)"],
              [[fnum(st.get("asked_hz")), M("ros.board_link.state_rate_hz", st.get("achieved_hz"), "Hz"),
                st.get("frames"), M("ros.board_link.missing_frames", st.get("missing"), ""),
                M("ros.board_link.late_frames", st.get("late"), ""), fnum(iv.get("median")), fnum(iv.get("p99")),
                fnum(iv.get("max")), f"{st.get('decoder_dropped')}, {st.get('board_rx_dropped')}"]])


def headline_clause(data: dict) -> str:
    lm, st = data.get("latency_ms", {}), data.get("stream", {})
    if lm.get("median") is None or st.get("achieved_hz") is None:
        return ""
    return (f"; serial board over a pty: command -> acknowledged state median {fnum(lm['median'])} ms, p99 "
            f"{fnum(lm.get('p99'))} ms, state stream {fnum(st['achieved_hz'])} of 500 Hz ({st.get('missing')} missing, "
            f"{st.get('late')} late)")
