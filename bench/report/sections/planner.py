"""Section 1 of the benchmark report: Planner work-precision (bench/bench_planner.py)."""

from __future__ import annotations

from ..markdown import M, Report, fnum, fx, image, isnum, q, setting_text

NUMBER = 1
NAME = "planner"
TITLE = "Planner work-precision"
SCRIPT = "bench_planner.py"
HEADLINE_LABEL = "Planner"


def render(rep: Report, data: dict, ctx: dict) -> None:
    d = q(data, "direction", default={})
    rep.add("Source: `bench/bench_planner.py` (the planner core, `jam_controller.solver`, in-process; "
            "`PlanResult.solve_time`, wall clock).", "")
    rep.add("### Direction targets (omni: 1 segment × 8 fibers)", "")
    err = q(d, "orientation_error_rad", default={})
    rep.table(["quantity", "value", "unit"], [
        ["targets (uniform on the sphere)", d.get("n"), ""],
        ["solve time, median", M("planner.direction.median_ms", d.get("median_ms"), "ms"), "ms"],
        ["solve time, p99", M("planner.direction.p99_ms", d.get("p99_ms"), "ms"), "ms"],
        ["solve + verification by forward kinematics, median",
         M("planner.direction.verify_median_ms", d.get("verify_median_ms"), "ms"), "ms"],
        ["orientation error, median", M("planner.direction.err_median", err.get("median"), "rad"), "rad"],
        ["orientation error, p90", M("planner.direction.err_p90", err.get("p90"), "rad"), "rad"],
        ["orientation error, max", M("planner.direction.err_max", err.get("max"), "rad"), "rad"],
        ["fraction within the orientation tolerance (status OK)",
         M("planner.direction.fraction_ok", d.get("fraction_ok"), ""), ""],
        ["candidate patterns", d.get("candidates"), ""],
    ])
    rep.add("The error is the distance to the nearest reachable bending direction of 8 discrete fibers, "
            "not a solver tolerance; the direction solve has no budget of its own, so its work-precision "
            "below sweeps the exhaustive direction search's pressure grid against it.", "")
    rep.add("### Pose targets (arm: 2 segments × 4 fibers) against the exhaustive search", "")
    rows = []
    for name in ("reachable", "random"):
        s = q(data, "pose", name, default={})
        if not s:
            continue
        vs = s.get("vs_exhaustive", {})
        e = s.get("position_error_m", {})
        rows.append([name, s.get("n"), M(f"planner.pose.{name}.median_ms", s.get("median_ms"), "ms"),
                     M(f"planner.pose.{name}.p99_ms", s.get("p99_ms"), "ms"),
                     M(f"planner.pose.{name}.err_p90", e.get("p90"), "m"), fnum(e.get("max")),
                     M(f"planner.pose.{name}.exhaustive_median_ms", vs.get("exhaustive_median_ms"), "ms"),
                     M(f"planner.pose.{name}.speedup_vs_exhaustive", vs.get("speed_ratio_median"), "x",
                       fx(vs.get("speed_ratio_median"))),
                     f"{fnum(vs.get('fraction_within_1pct_or_0.1mm'))} (n={vs.get('n')})"])
    rep.table(["targets", "n", "solver median ms", "solver p99 ms", "error p90 m", "error max m",
               "exhaustive median ms", "speed-up vs exhaustive (median)", "within 1 % or 0.1 mm of exhaustive"], rows)
    wp = q(data, "work_precision", default={})
    wrows = q(wp, "rows", default=[])
    ref = [r for r in wrows if r.get("method") == "exhaustive" and q(r, "setting", "polish")]
    ref_ms = ref[-1].get("median_ms") if ref else None
    rep.add(f"### Work-precision (pose, {wp.get('n_targets')} reachable targets: true minimum error 0)", "")
    rep.add("Error quantiles against the median solve time, sweeping the solver's budget (coarse grid, "
            "candidates polished, time limit) and the exhaustive search's pressure grid; the polished "
            "exhaustive search (200 pressures per segment) is the reference point"
            + (f" ({fnum(ref_ms)} ms)." if ref_ms else "."), "")
    rows = []
    for r in wrows:
        st = setting_text(r.get("setting"))
        key = f"planner.wp.{r.get('method')}.{st}"
        e = r.get("error_m", {})
        ms = r.get("median_ms")
        rows.append([r.get("method"), st, M(key + ".median_ms", ms, "ms"),
                     fx(ms / ref_ms) if isnum(ms) and isnum(ref_ms) and ref_ms else "–",
                     fnum(e.get("median")), M(key + ".err_p90", e.get("p90"), "m"), fnum(e.get("max"))])
    rep.table(["method", "setting", "median ms", "time / reference", "error median m", "error p90 m",
               "error max m"], rows)
    eq = wp.get("equal_error")
    if isinstance(eq, dict):
        if eq.get("ratio") is not None:
            rep.add(f"At equal error (p90 ≤ the default solver's {fnum(eq.get('solver_p90_error_m'))} m) the "
                    f"cheapest unpolished exhaustive grid ({setting_text(eq.get('exhaustive_setting'))}) takes "
                    f"{fnum(eq.get('exhaustive_median_ms'))} ms against the solver's "
                    f"{fnum(eq.get('solver_median_ms'))} ms ({fx(eq.get('ratio'))}).", "")
        else:
            rep.add(f"Equal error: {eq.get('note')} (solver p90 {fnum(eq.get('solver_p90_error_m'))} m in "
                    f"{fnum(eq.get('solver_median_ms'))} ms).", "")
    elif isinstance(eq, list) and eq:
        rep.add("At equal or better error: for each exhaustive setting, the fastest solver setting whose p90 "
                "error is at most the exhaustive one's (floor 1e-9 m), and exhaustive time / solver time:", "")
        rep.table(["exhaustive setting", "exhaustive p90 m", "exhaustive median ms", "fastest solver setting as good",
                   "solver median ms", "solver speed-up"],
                  [[setting_text(e.get("exhaustive")), fnum(e.get("exhaustive_p90_m")),
                    fnum(e.get("exhaustive_median_ms")),
                    setting_text(e.get("solver")) if e.get("solver") is not None else "none as good",
                    fnum(e.get("solver_median_ms")),
                    M(f"planner.wp.equal.{setting_text(e.get('exhaustive'))}.ratio", e.get("ratio"), "x",
                      fx(e.get("ratio")))] for e in eq])
    section_planner_direction_wp(rep, q(data, "direction_work_precision", default={}),
                                 q(data, "config", "pressure_max_pa"))
    image(rep, ctx.get("plot"), "planner work-precision: error vs solve time (pose; direction targets)")


DIR_METHODS = {"solver": "solver", "exhaustive": "exhaustive, forward_kinematics per target",
               "exhaustive_table": "exhaustive, table built before timing"}
DIR_SETS = {"reachable": "`reachable`, the tip z axes of random one-segment BEND plans (true minimum 0)",
            "random_hemisphere": "`random_hemisphere`, unit vectors uniform on the upper hemisphere (most are "
                                 "between classes or beyond a pressure_max bend: the minimum is > 0)"}


def _dir_setting(s, npat) -> str:
    if not isinstance(s, dict):
        return str(s)
    if "solver" in s:
        return str(s["solver"])
    if "pressures" in s:
        return f"{npat} patterns × {s['pressures']} pressures"
    return setting_text(s)


def section_planner_direction_wp(rep: Report, dwp: dict, pmax=None) -> None:
    """Direction work-precision (bench_planner.py `direction_work_precision`), if present."""
    sets = q(dwp, "sets", default={})
    if not sets:
        return
    npat = dwp.get("n_patterns", 256)
    rep.add("### Work-precision (direction, omni: 1 segment × 8 fibers"
            + (f", pressure_max {fnum(pmax / 1e3)} kPa)" if isnum(pmax) else ")"), "")
    rep.add(f"Error: {dwp.get('error', 'angle to the target (rad)')}. Targets, {dwp.get('n_targets')} per set, "
            "seeded: " + "; ".join(DIR_SETS.get(n, n) for n in sets)
            + ". The solver (`solve_direction`, default and `verify=True`) against the exhaustive direction "
            f"search: all {npat} patterns × a uniform grid of G pressures on [0, pressure_max] "
            f"(G = {', '.join(str(g) for g in dwp.get('pressure_grid', []))}), best angle; either with "
            "`forward_kinematics` in bulk (samples_per_segment=0) for each target (timed once per target), or with "
            "those tip axes tabulated once before timing, so that a target costs one argmax of dot products "
            "(best of N, like the solver). Median time per target; 'excess over best' is the error minus the "
            "smallest any method found for the same target.", "")
    rows = []
    for name, sec in sets.items():
        srows = sec.get("rows", [])
        base = next((r.get("median_ms") for r in srows if r.get("method") == "solver"), None)
        for r in srows:
            st = _dir_setting(r.get("setting"), npat)
            key = f"planner.dwp.{name}.{r.get('method')}.{setting_text(r.get('setting'))}"
            e, x, ms = r.get("error_rad", {}), r.get("excess_rad", {}), r.get("median_ms")
            rows.append([name, DIR_METHODS.get(r.get("method"), r.get("method")), st, r.get("n"),
                         M(key + ".median_ms", ms, "ms"),
                         fx(ms / base) if isnum(ms) and isnum(base) and base else "–",
                         fnum(e.get("median")), M(key + ".err_p90", e.get("p90"), "rad"), fnum(e.get("max")),
                         fnum(x.get("p90"))])
    rep.table(["targets", "method", "setting", "n", "median ms", "time / solver (default)", "error median rad",
               "error p90 rad", "error max rad", "excess over best p90 rad"], rows)
    rows = []
    for name, sec in sets.items():
        for e in sec.get("equal_error", []):
            ex = e.get("exhaustive") or {}
            meth = e.get("method", "exhaustive")
            rows.append([name, f"{DIR_METHODS.get(meth, meth)}, G = {ex.get('pressures')}",
                         fnum(e.get("exhaustive_p90_rad")), fnum(e.get("exhaustive_median_ms")),
                         (f"{q(e, 'solver', 'solver')} (p90 {fnum(e.get('solver_p90_rad'))} rad)"
                          if e.get("solver") is not None else "none as good"),
                         fnum(e.get("solver_median_ms")),
                         M(f"planner.dwp.{name}.equal.{meth}.G={ex.get('pressures')}.ratio", e.get("ratio"), "x",
                           fx(e.get("ratio")))])
    if rows:
        rep.add("Speed at equal or better error: for each exhaustive setting, the fastest solver setting whose p90 "
                "error is at most the exhaustive one's; solver speed-up = exhaustive median time / solver median "
                "time (below ×1: the exhaustive variant is faster at its, coarser, error).", "")
        rep.table(["targets", "exhaustive search", "exhaustive p90 rad", "exhaustive median ms",
                   "fastest solver as good", "solver median ms", "solver speed-up"], rows)
    dev = {n: s.get("solver_reported_vs_fk_max_rad") for n, s in sets.items()}
    if any(isnum(v) for v in dev.values()):
        rep.add("The solver's reported `orientation_error` against the angle recomputed with `forward_kinematics`: "
                "max |difference| " + ", ".join(f"{fnum(v)} rad ({n})" for n, v in dev.items()) + ".", "")



def _direction_headline(d: dict) -> str:
    """Clause on the direction work-precision (reachable targets, finest exhaustive grid), or ''."""
    sec = q(d, "direction_work_precision", "sets", "reachable", default={})
    sv = next((r for r in sec.get("rows", []) if r.get("method") == "solver"), None)
    eq = [e for e in sec.get("equal_error", []) if isnum(q(e, "exhaustive", "pressures"))]
    if sv is None or not eq:
        return ""
    fine = max(eq, key=lambda e: (e.get("method", "exhaustive") == "exhaustive", e["exhaustive"]["pressures"]))
    G = fine["exhaustive"]["pressures"]
    tab = next((e for e in eq if e.get("method") == "exhaustive_table" and e["exhaustive"]["pressures"] == G), None)
    return (f"; direction (reachable): p90 error {fnum(q(sv, 'error_rad', 'p90'))} rad in "
            f"{fnum(sv.get('median_ms'))} ms against {fnum(fine.get('exhaustive_p90_rad'))} rad for the exhaustive "
            f"search over {G} pressures per pattern ({fnum(fine.get('exhaustive_median_ms'))} ms: solver "
            f"{fx(fine.get('ratio'))} faster"
            + (f"; {fnum(tab.get('exhaustive_median_ms'))} ms from a table built beforehand: solver "
               f"{fx(tab.get('ratio'))}" if tab else "") + ")")


def headline(d: dict) -> str:
    di, re_ = d["direction"], d["pose"]["reachable"]
    return (f"direction target (omni, 8 fibers) solved in {fnum(di['median_ms'])} ms median "
            f"(p99 {fnum(di['p99_ms'])} ms); pose target (arm, 2 × 4 fibers, reachable) in "
            f"{fnum(re_['median_ms'])} ms median, p90 error {fnum(re_['position_error_m']['p90'])} m, "
            f"{fx(re_['vs_exhaustive']['speed_ratio_median'])} faster than the exhaustive search "
            f"({fnum(re_['vs_exhaustive']['exhaustive_median_ms'])} ms)" + _direction_headline(d))
