"""Subsection of section 1: jam-timing plans on the omni scene (bench/bench_jam_timing.py)."""

from __future__ import annotations

from ..markdown import M, Report, fnum, fx, q

PARENT = "planner"
ORDER = 2
KEY = "jam_timing"
SCRIPT = "bench_jam_timing.py"


def render(rep: Report, data: dict, ctx: dict) -> None:
    c = data.get("config", {})
    rep.add("### Jam timing: directions between the static ones (omni, on/off valves)", "")
    pmax = fnum(q(c, "pressure_max_pa", default=0) / 1e3)
    rep.add(f"Source: `bench/bench_jam_timing.py`. One segment, pressure_max {pmax} kPa, the scene's one vacuum "
            f"level; {c.get('timing')}. Static: today's planner "
            "(`ChainSolver.solve_direction`); jam timing: `JamTimingSolver` (fiber f1 jammed at rest, its "
            "neighbour at p2, final pressure P; docs/planner.md). Sensitivity: the change of the planned "
            "direction if step 2's fiber jams 100 Pa off p2.", "")
    rows = []
    for r in data.get("rows", []):
        k = f"planner.jam_timing.{r.get('azimuth_deg')}_{r.get('bend_deg')}"
        rows.append([f"{r.get('azimuth_deg')} / {r.get('bend_deg')}", fnum(r.get("static_error_deg")),
                     M(k + ".error_deg", r.get("error_deg"), "deg"), r.get("steps"),
                     fnum(r.get("jam_pressure_pa")), _stretch(r.get("lock_stretch")), fnum(r.get("deg_per_100pa")),
                     M(k + ".solve_ms", r.get("solve_ms"), "ms"),
                     M(k + ".over_static", r.get("over_static"), "x", fx(r.get("over_static")))])
    rep.table(["azimuth / bend deg", "static error deg", "jam-timing error deg", "steps", "p2 Pa", "lock stretch",
               "deg per 100 Pa at the jam", "solve ms", "over the static solve"], rows)
    sw = data.get("sweep", {})
    rep.add(f"24 azimuths at a bend of 55 deg: static worst {fnum(q(sw, 'static', 'max_deg'))} deg, median "
            f"{fnum(q(sw, 'static', 'median_deg'))} deg; jam timing worst "
            f"{rep.figure(M('planner.jam_timing.sweep_max_deg', q(sw, 'jam_timing', 'max_deg'), ' deg'))}, median "
            f"{fnum(q(sw, 'jam_timing', 'median_deg'))} deg.", "")
    eq = data.get("equilibrium", [])
    if eq:
        rep.add("Equilibrium model (bend 55 deg): " + "; ".join(
            f"{r.get('azimuth_deg')} deg: {fnum(r.get('error_deg'))} deg in {fnum(r.get('solve_ms'))} ms "
            f"(static {fnum(r.get('static_error_deg'))} deg)" for r in eq) + ".", "")


def _stretch(v) -> str:
    return f"{v:.5f}" if isinstance(v, (int, float)) else fnum(v)


def headline_clause(data: dict) -> str:
    return (f"; jam timing: directions between the static ones within {fnum(data.get('worst_error_deg'))} deg in "
            f"{fnum(data.get('median_solve_ms'))} ms median ({fx(data.get('median_over_static'))} the static solve)")
