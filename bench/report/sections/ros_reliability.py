"""Subsection of section 4: reliability, summarized from docs/reliability.md's last run."""

from __future__ import annotations

from ..markdown import Report, fnum

PARENT = "ros"
ORDER = 2
KEY = "reliability"
SCRIPT = "bench_reliability.py"


def render(rep: Report, data: dict, ctx: dict) -> None:
    rep.add("### Reliability: fuzz, restarts, flood, two hosts", "")
    rep.add(f"Source: `docs/reliability.md` (`make reliability`, run {data.get('date')} on `{data.get('machine')}`); "
            "not re-measured by `make bench`.", "")
    defect = " (a defect, see the page)" if data.get("two_hosts_loss_vented") else ""
    loss = "skipped: " + str(data.get("two_hosts_skipped")) if data.get("two_hosts_skipped") else (
        f"clean hold vented states {data.get('two_hosts_clean_vented')}; 10 % loss: "
        f"{data.get('two_hosts_loss_vented')} of {data.get('two_hosts_loss_states')} states vented{defect}; "
        f"outage vent {fnum(data.get('two_hosts_outage_vent_s'))} s after the last command; recovered "
        f"{data.get('two_hosts_recovered')}")
    rep.table(["what", "figure"], [
        ["fuzz", f"{data.get('fuzz_inputs')} malformed inputs over {data.get('fuzz_interfaces')} interfaces "
                 f"({data.get('fuzz_per_interface')} each); crashes {data.get('crashes')}, unsafe commands "
                 f"{data.get('unsafe_commands')}, violations {data.get('violations')}"],
        ["driver killed mid-hold", f"'holding blind' after {fnum(data.get('driver_blind_after_s'))} s; held plan "
                                   f"re-applied {fnum(data.get('driver_back_applied_s'))} s after its restart"],
        ["model killed", f"a new target reached by the planner alone in {fnum(data.get('model_dead_reached_s'))} s"],
        ["planner killed", f"driver vented {fnum(data.get('planner_kill_vent_s'))} s after the last command"],
        ["1 kHz flood", f"{data.get('flood_sent')} sent, {data.get('flood_planned')} planned, "
                        f"{data.get('flood_dropped')} dropped; "
                        f"staleness max {fnum(data.get('flood_staleness_max_s'))} s; planner RSS +"
                        f"{data.get('flood_rss_growth_kb')} kB"],
        ["two hosts", loss]])
