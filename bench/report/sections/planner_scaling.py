"""Subsection of section 1: the pose search at scale (bench/bench_scaling.py)."""

from __future__ import annotations

from ..markdown import M, Report, fnum, fx, image, isnum, q

PARENT = "planner"
ORDER = 1
KEY = "scaling"
SCRIPT = "bench_scaling.py"


def render(rep: Report, data: dict, ctx: dict) -> None:
    c = data.get("config", {})
    rep.add("### Pose search at scale (chains of 1-4 segments × 4, 8, 16 fibers)", "")
    rep.add(f"Source: `bench/bench_scaling.py`. Evenly spaced fibers, segments {fnum(c.get('segment_length_m'))} m, "
            f"pressure_max {fnum(q(c, 'pressure_max_pa', default=0) / 1e3)} kPa; {c.get('reachable_targets')} "
            f"reachable targets (forward kinematics of random plans: true minimum 0) and {c.get('random_targets')} "
            f"random targets in a box per chain; {c.get('timing')}. Construction is cold (pattern classes and "
            f"tables built afresh). Random targets are compared with `multistart_pose_search` "
            f"({c.get('reference_starts')} random starts, each polished). Method: `bound` = coarse grid + lower "
            "bound (one or two segments), `split` = meet in the middle + Newton polish (docs/planner.md).", "")
    rows = []
    for r in data.get("rows", []):
        k = f"planner.scaling.{r.get('segments')}x{r.get('fibers')}"
        e, v = r.get("reachable_error_m", {}), r.get("random_vs_reference", {})
        rows.append([f"{r.get('segments')} × {r.get('fibers')}", r.get("combinations"), "/".join(r.get("method", [])),
                     M(k + ".build_s", r.get("build_s"), "s"), M(k + ".median_ms", r.get("median_ms"), "ms"),
                     M(k + ".p99_ms", r.get("p99_ms"), "ms"),
                     M(k + ".over_2x4", r.get("median_over_2x4"), "x", fx(r.get("median_over_2x4"))),
                     M(k + ".err_max", e.get("max"), "m"), fnum(e.get("fraction_within_1e-6")),
                     fnum(r.get("random_median_ms")),
                     f"{fnum(v.get('fraction_within_1pct_or_0.1mm'))} (n={r.get('n_random')})",
                     fnum(v.get("excess_max_m")), fnum(v.get("reference_median_s"))])
    rep.table(["chain", "combinations", "method", "construction s", "median ms", "p99 ms", "median / 2 × 4",
               "reachable error max m", "reachable ≤ 1e-6 m", "random median ms",
               "random within 1 % or 0.1 mm of reference", "random excess max m", "reference median s"], rows)
    ratio = data.get("ratio_3x8_over_2x4")
    if isnum(ratio):
        rep.add(f"3 × 8 median / 2 × 4 median of this run: {fx(ratio)} (acceptance: ≤ ×10).", "")
    image(rep, ctx.get("plot"), "pose search at scale: solve time vs candidate combinations (log-log)")


def headline_clause(data: dict) -> str:
    rows = {(r.get("segments"), r.get("fibers")): r for r in data.get("rows", [])}
    r48 = rows.get((4, 8))
    if not r48:
        return ""
    return (f"; at scale: 3 × 8 in {fx(data.get('ratio_3x8_over_2x4'))} the 2 × 4 time, 4 × 8 in "
            f"{fnum(r48.get('median_ms'))} ms median (construction {fnum(r48.get('build_s'))} s)")
