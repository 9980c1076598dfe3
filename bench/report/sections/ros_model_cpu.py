"""Subsection of section 4: the model node's CPU at 100 Hz of state (bench/bench_model_cpu.py)."""

from __future__ import annotations

from ..markdown import M, Report, fnum, fx

PARENT = "ros"
ORDER = 1
KEY = "model_cpu"
SCRIPT = "bench_model_cpu.py"


def render(rep: Report, data: dict, ctx: dict) -> None:
    c = data.get("config", {})
    rep.add("### Model node CPU at 100 Hz of state: display topics at every state vs at display_rate", "")
    rep.add(f"Source: `bench/bench_model_cpu.py`. The model node runs as its own process; this process publishes "
            f"valve_state at {fnum(c.get('state_rate_hz'))} Hz for {fnum(c.get('duration_s'))} s and reads the node's "
            "user + system CPU time from /proc. `display_rate` 1000 Hz shows every state (markers and the path built "
            "on each); 20 Hz is the default. Percent of one core.", "")
    rows = []
    for r in data.get("rows", []):
        k = f"ros.model_cpu.{r.get('scene')}.{int(r.get('display_rate_hz', 0))}hz"
        rows.append([r.get("scene"), fnum(r.get("display_rate_hz")), M(k, r.get("cpu_percent"), "%"),
                     f"{r.get('actuator_state_received')}/{r.get('states_sent')}", r.get("markers_received")])
    rep.table(["scene", "display_rate Hz", "model CPU % of a core", "actuator_state received / states sent",
               "marker frames"], rows)
    ratios = data.get("ratios", {})
    rep.add("Every state / 20 Hz: " + ", ".join(f"{s} {fx(v)}" for s, v in ratios.items()) + ".", "")


def headline_clause(data: dict) -> str:
    by = {(r.get("scene"), r.get("display_rate_hz")): r.get("cpu_percent") for r in data.get("rows", [])}
    before, after = by.get(("arm", 1000.0)), by.get(("arm", 20.0))
    if before is None or after is None:
        return ""
    return (f"; model node at 100 Hz state (arm): {fnum(before)} % of a core with display at every state, "
            f"{fnum(after)} % at 20 Hz")
