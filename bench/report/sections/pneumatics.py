"""Section 2 of the benchmark report: Simulation work-precision (bench/bench_pneumatics.py)."""

from __future__ import annotations

from ..markdown import M, Report, fnum, fx, image, isnum, q

NUMBER = 2
NAME = "pneumatics"
TITLE = "Simulation work-precision"
SCRIPT = "bench_pneumatics.py"
HEADLINE_LABEL = "Simulation"


METHODS = {
    "implicit": ("project", "implicit", "RODAS3 Rosenbrock, adaptive, analytic Jacobian"),
    "implicit_fixed": ("project", "implicit", "backward Euler + Newton, fixed step"),
    "explicit_euler": ("project", "explicit", "explicit Euler, fixed step"),
    "Radau": ("scipy baseline", "implicit", "scipy Radau IIA"),
    "BDF": ("scipy baseline", "implicit", "scipy BDF"),
    "LSODA": ("scipy baseline", "switching", "scipy LSODA (Adams / BDF)"),
    "RK45": ("scipy baseline", "explicit", "scipy Dormand-Prince"),
}
CASE_TITLES = {"normal": "(a) normal step sequence", "stiff": "(b) stiff: tiny fiber sleeves beside a large chamber",
               "near_equilibrium": "(c) near-zero pressure differences"}


def render(rep: Report, data: dict, ctx: dict) -> None:
    rep.add("Source: `bench/bench_pneumatics.py` (`jam_model.pneumatics.PneumaticSim` through its public "
            "API, `advance(0.01)` with commands between advances, as the board node uses it).", "")
    rep.add(f"Error: {data.get('error_metric', '?')}; tolerances: {data.get('tolerance_convention', '?')}. "
            "Integrators: " + "; ".join(f"`{k}` = {v[2]} ({v[0]}, {v[1]})" for k, v in METHODS.items()) + ".", "")
    unstable = []
    for cname, case in q(data, "cases", default={}).items():
        ref = case.get("reference", {})
        ref_t = ref.get("time_s")
        rep.add(f"### {CASE_TITLES.get(cname, cname)}", "",
                f"{case.get('description', '')}; {fnum(case.get('duration_s'))} s simulated. Reference: "
                f"{ref.get('method')} rtol {fnum(ref.get('rtol'))}, atol {fnum(ref.get('atol'))} Pa, "
                f"{fnum(ref_t * 1e3 if isnum(ref_t) else None)} ms, {ref.get('steps')} steps.", "")
        rows = []
        for r in case.get("runs", []):
            m = r.get("method")
            kind = METHODS.get(m, ("?", "?", ""))
            key = f"pneu.{cname}.{m}.{r.get('parameter')}={r.get('value')}"
            status = r.get("status")
            flag = {"ok": "ok", "unstable": "**UNSTABLE**", "budget": "**over budget**"}.get(status, f"**{status}**")
            if status == "ok" and r.get("oscillating"):
                flag = "ok, **oscillating**"
            if status != "ok" or r.get("oscillating"):
                unstable.append((cname, m, kind[1], f"{r.get('parameter')}={fnum(r.get('value'))}", flag,
                                 r.get("message") or (f"{r.get('extra_reversals')} extra reversals"
                                                      if r.get("oscillating") else "")))
            t = r.get("time_s")
            rows.append([m, f"{kind[0]}, {kind[1]}", f"{r.get('parameter')} = {fnum(r.get('value'))}", flag,
                         M(key + ".time_ms", t * 1e3 if isnum(t) else None, "ms"),
                         fx(t / ref_t) if isnum(t) and isnum(ref_t) and ref_t else "–",
                         r.get("steps") if r.get("steps") is not None else "–",
                         M(key + ".max_error_pa", r.get("max_error_pa"), "Pa"),
                         fnum(r.get("rms_error_pa")),
                         (r.get("message") or "")[:220]])
        rep.table(["integrator", "kind", "parameter", "status", "wall ms", "time / reference run", "steps",
                   "max error Pa", "rms error Pa", "note"], rows)
        tte = case.get("time_to_error_s", {})
        if tte:
            ths = list(next(iter(tte.values())).keys())
            trows = []
            for m, row in tte.items():
                trows.append([m] + [M(f"pneu.{cname}.tte.{m}.{th}", row.get(th) * 1e3 if isnum(row.get(th)) else None,
                                      "ms") for th in ths])

            def best(group):
                out = []
                for th in ths:
                    vals = [(row.get(th), m) for m, row in tte.items()
                            if METHODS.get(m, ("?",))[0] == group and isnum(row.get(th))]
                    out.append(min(vals) if vals else (None, None))
                return out
            bp, bs = best("project"), best("scipy baseline")
            trows.append(["best project / best scipy"] + [
                (f"{fx(p / s)} ({pm} vs {sm})" if isnum(p) and isnum(s) and s else "–")
                for (p, pm), (s, sm) in zip(bp, bs)])
            rep.add("Wall time (ms) to reach a max error of at most ... Pa (– : never, unstable or over budget):", "")
            rep.table(["integrator"] + [f"≤ {th} Pa" for th in ths], trows)
    rep.add("### Integrators that went unstable, over budget or oscillated", "")
    if unstable:
        rep.table(["case", "integrator", "kind", "setting", "status", "message"],
                  [[c, m, k, s, f, (msg or "")[:160]] for c, m, k, s, f, msg in unstable])
    else:
        rep.add("None in this run.", "")
    rt = data.get("realtime_factor_by_method") or {}
    if rt:
        rep.add("### Real-time factor", "", f"{data.get('realtime_setup', '')}.", "")
        base = rt.get(next(iter(rt)))
        rep.table(["method", "simulated s per wall s", "vs first row"],
                  [[m, M(f"pneu.realtime.{m}", v, "x"), fx(v / base) if isnum(v) and isnum(base) and base else "–"]
                   for m, v in rt.items()])
    image(rep, ctx.get("plot"), "pneumatics work-precision: max error vs wall time per integrator")


def headline(d: dict) -> str:
    txt = (f"simulated board runs {fnum(d['realtime_factor'])}× faster than real time "
           f"(default board, {d.get('default_method', 'default method')})")
    tte = q(d, "cases", "stiff", "time_to_error_s", default={})
    pj = [(v.get("1"), m) for m, v in tte.items() if METHODS.get(m, ("?",))[0] == "project" and isnum(v.get("1"))]
    sc = [(v.get("1"), m) for m, v in tte.items() if METHODS.get(m, ("?",))[0] != "project" and isnum(v.get("1"))]
    if pj and sc:
        (tp, mp), (ts, ms) = min(pj), min(sc)
        txt += (f"; stiff case to ≤ 1 Pa: {fnum(tp * 1e3)} ms ({mp}) vs {fnum(ts * 1e3)} ms (best scipy, {ms}), "
                f"{fx(tp / ts)}")
    bad = sorted({r["method"] for c in q(d, "cases", default={}).values() for r in c.get("runs", [])
                  if r.get("status") != "ok"})
    if bad:
        txt += f"; unstable or over budget somewhere: {', '.join(bad)}"
    return txt
