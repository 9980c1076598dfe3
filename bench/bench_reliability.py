#!/usr/bin/env python3
"""The reliability figures for `make bench` (section 4): read from docs/reliability.json,
which `make reliability` (tools/reliability.py, minutes of fuzz, restarts, flood and two hosts) writes.
Nothing is re-measured here: a bench run must stay short, and a fuzz is not a timing.

    python bench/bench_reliability.py [--quick] [--json PATH] [--source docs/reliability.json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def summary(d: dict) -> dict:
    fz, rs, fl, th = (d.get(k, {}) for k in ("fuzz", "restarts", "flood", "two_hosts"))
    interfaces = fz.get("interfaces", {})
    return {
        "date": d.get("date"), "machine": d.get("machine"),
        "fuzz_interfaces": len(interfaces), "fuzz_inputs": sum(r["sent"] for r in interfaces.values()),
        "fuzz_per_interface": fz.get("count_per_interface"),
        "crashes": sum(not r.get("alive") for r in interfaces.values()),
        "unsafe_commands": sum(r.get("unsafe_commands", 0) for r in interfaces.values()) + rs.get("unsafe_commands", 0),
        "violations": len(fz.get("violations", [])),
        "driver_blind_after_s": rs.get("driver_kill_reported_after_s"),
        "driver_back_applied_s": rs.get("driver_restart_to_plan_applied_s"),
        "planner_kill_vent_s": rs.get("planner_kill_silence_to_vent_s"),
        "model_dead_reached_s": rs.get("model_dead_target_reached_s"),
        "flood_sent": fl.get("sent"), "flood_dropped": fl.get("dropped"), "flood_planned": fl.get("planned"),
        "flood_staleness_max_s": fl.get("latency_max_s"),
        "flood_rss_growth_kb": (fl["rss_kb_max"] - fl["rss_kb_before"]) if "rss_kb_max" in fl else None,
        "two_hosts_skipped": th.get("skipped"),
        "two_hosts_clean_vented": (th.get("clean_hold") or {}).get("vented_states"),
        "two_hosts_loss_vented": (th.get("lossy_hold") or {}).get("vented_states"),
        "two_hosts_loss_states": (th.get("lossy_hold") or {}).get("driver_states"),
        "two_hosts_outage_vent_s": th.get("outage_vent_after_last_command_s"),
        "two_hosts_recovered": th.get("recovered"),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json")
    ap.add_argument("--source", default=str(REPO / "docs" / "reliability.json"))
    a = ap.parse_args()
    src = Path(a.source)
    if not src.is_file():
        print(f"{src} does not exist: run `make reliability` first", file=sys.stderr)
        return 1
    out = summary(json.loads(src.read_text()))
    text = json.dumps(out, indent=1)
    if a.json:
        Path(a.json).write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
