"""Subsection of section 1: path planning on the arm scene (bench/bench_path.py)."""

from __future__ import annotations

from ..markdown import M, Report, esc, fnum, fx, q

PARENT = "planner"
ORDER = 3
KEY = "path"
SCRIPT = "bench_path.py"


def _key(name: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in name).strip("_")


def render(rep: Report, data: dict, ctx: dict) -> None:
    c = data.get("config", {})
    rep.add("### Paths: planned as a whole vs each waypoint alone (arm)", "")
    rep.add(f"Source: `bench/bench_path.py`. Arm scene, {c.get('candidates')} pattern combinations per waypoint, "
            f"position tolerance {fnum(1e3 * (c.get('position_tolerance_m') or 0))} mm, switch penalty "
            f"{fnum(c.get('switch_penalty'))}; {c.get('timing')}. Whole: `plan_path` (dynamic programme over "
            "(waypoint, pattern), fewest switches first); alone: `greedy_path` (`solve_pose` per waypoint, "
            "today's planner). Execution: predicted time of the ramps and switches at the documented rates "
            "(docs/planner.md, section Paths). How the paths were chosen: the script's docstring.", "")
    rows = []
    for r in data.get("rows", []):
        k = f"planner.path.{_key(str(r.get('path')))}"
        w, g = r.get("plan", {}), r.get("greedy", {})
        rows.append([esc(r.get("path")), r.get("waypoints"),
                     M(k + ".switches", w.get("switches"), ""), M(k + ".greedy_switches", g.get("switches"), ""),
                     w.get("unreachable"), fnum(w.get("max_error_mm")),
                     fnum(w.get("execution_s")), fnum(g.get("execution_s")),
                     M(k + ".plan_ms", r.get("plan_ms"), "ms"), M(k + ".greedy_ms", r.get("greedy_ms"), "ms"),
                     M(k + ".over_greedy", r.get("over_greedy"), "x", fx(r.get("over_greedy")))])
    rep.table(["path", "waypoints", "switches, whole", "switches, alone", "unreachable", "max error mm",
               "execution s, whole", "execution s, alone", "planning ms, whole", "planning ms, alone",
               "whole over alone"], rows)


def headline_clause(data: dict) -> str:
    rows = {r.get("path"): r for r in data.get("rows", [])}
    r = rows.get("two sweeps", {})
    return (f"; paths: the 20-waypoint two-sweep path with {fnum(q(r, 'plan', 'switches'))} switch planned as a "
            f"whole against {fnum(q(r, 'greedy', 'switches'))} waypoint by waypoint, in "
            f"{fnum(r.get('plan_ms'))} ms ({fx(r.get('over_greedy'))} the greedy planning)")
