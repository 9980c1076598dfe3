"""Subsection of section 4: heartbeats of a held plan beside CPU hogs (bench/bench_heartbeat_load.py)."""

from __future__ import annotations

from ..markdown import M, Report, fnum

PARENT = "ros"
ORDER = 3
KEY = "heartbeat_load"
SCRIPT = "bench_heartbeat_load.py"


def render(rep: Report, data: dict, ctx: dict) -> None:
    c = data.get("config", {})
    rep.add("### Heartbeats beside CPU hogs: the gaps the driver's watchdog sees", "")
    rep.add(f"Source: `bench/bench_heartbeat_load.py`. Driver, model and planner run as processes with shipped "
            f"defaults (command_timeout {fnum(c.get('command_timeout_s'))} s, heartbeat every "
            f"{fnum(c.get('heartbeat_period_s'))} s); a plan is reached and held (omni: a direction, arm: a pose) "
            f"while N busy-loop processes run beside the stack at its own niceness on {c.get('cores')} cores, "
            f"{fnum(c.get('window_s'))} s per row. Heartbeat gap: between the header stamps of consecutive "
            "valve_commands (when the planner sent them) while the plan was held; arrival gap: between their "
            "arrivals at the measuring process, which shares the cores with the hogs (an upper bound). A vented "
            "state is a watchdog vent of the held plan (acceptance: none). The planner's heartbeat runs on a thread "
            "of its own and the driver takes the commands waiting in its reader before its watchdog vents "
            "(docs/execution.md); there is no \"before\" column: that code is gone (the commit that added the "
            "thread records the figures from before it).", "")
    rows = []
    for r in data.get("rows", []):
        k = f"ros.heartbeat_load.{r.get('scene')}.{r.get('hogs')}hogs"
        hb, ar = r.get("heartbeat", {}), r.get("arrival", {})
        vented = r.get("vented_states")
        rows.append([r.get("scene"), r.get("hogs"), M(f"{k}.gap_max_ms", hb.get("max_ms"), "ms"),
                     M(f"{k}.gap_p99_ms", hb.get("p99_ms"), "ms"), fnum(hb.get("median_ms")), hb.get("n"),
                     fnum(ar.get("max_ms")),
                     f"{vented}/{r.get('states')}" + (" (**vented**)" if vented else ""),
                     r.get("vent_events"), fnum(r.get("cpu_percent", {}).get("planner"))])
    rep.table(["scene", "hogs", "heartbeat gap max ms", "gap p99 ms", "gap median ms", "commands",
               "arrival gap max ms", "vented states / states", "vent events", "planner CPU % of a core"], rows)
    faults = sorted({f for r in data.get("rows", []) for f in r.get("vent_faults", [])})
    if faults:
        rep.add("Vent faults seen: " + "; ".join(f"`{f}`" for f in faults) + ".", "")


def headline_clause(data: dict) -> str:
    rows = data.get("rows", [])
    most = max((r.get("hogs", 0) for r in rows), default=None)
    loaded = [r for r in rows if r.get("hogs") == most]
    if not loaded:
        return ""
    worst = max(r.get("heartbeat", {}).get("max_ms") or 0.0 for r in loaded)
    vented = sum(r.get("vented_states") or 0 for r in loaded)
    timeout = data.get("config", {}).get("command_timeout_s")
    return (f"; a held plan beside {most} CPU hogs: heartbeat gap max {fnum(worst)} ms (watchdog "
            f"{fnum(timeout)} s), {vented} vented states")
