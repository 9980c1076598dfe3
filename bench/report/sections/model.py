"""Section 3 of the benchmark report: Model throughput (bench/bench_model.py)."""

from __future__ import annotations

import re
from pathlib import Path

from ..markdown import M, Report, fnum, fx, image, isnum, log_barh, plt_agg, q

NUMBER = 3
NAME = "model"
TITLE = "Model throughput"
SCRIPT = "bench_model.py"
HEADLINE_LABEL = "Model"


def _find(data: dict, pattern: str):
    for k in sorted(data):
        if re.fullmatch(pattern, k):
            return k, q(data, k, "value")
    return None, None


def render(rep: Report, data: dict, ctx: dict) -> None:
    rep.add("Source: `bench/bench_model.py` (`jam_model`, medians of repeated runs, wall clock; "
            "baselines are measured in the same run).", "")
    v = lambda k: q(data, k, "value")   # noqa: E731
    naive = v("fk_naive_loop")
    rows = []

    def add(label, key_pat, rate_from_us=False, ratio=None, baseline=""):
        k, val = _find(data, key_pat)
        if k is None:
            return
        size = re.findall(r"_(\d{4,})", k)
        lab = label + (f" ({int(size[0]):,} per call)" if size else "")
        rate = 1e6 / val if rate_from_us and isnum(val) and val else val
        per = val if rate_from_us else (1e6 / val if isnum(val) and val else None)
        norm = re.sub(r"_(\d{4,})", "_N", k)
        rows.append([lab, M(f"model.{norm}.rate", rate, "/s"), fnum(per),
                     M(f"model.{norm}.vs_baseline", ratio, "x", fx(ratio)) if ratio is not None else "–", baseline])

    add("forward kinematics, one 2-segment chain with centreline", r"fk_single_2seg_median", True,
        v("fk_single_speedup_vs_naive"), "per-segment loop over the public API")
    add("forward kinematics, one 2-segment chain, no centreline",
        r"fk_single_2seg_(no_centreline|1sample)_median", True)
    for S in (16, 1, 0):
        k, val = _find(data, rf"fk_batched_\d+x2_samples{S}")
        add(f"forward kinematics batched, {S} samples/segment (segment evaluations)",
            rf"fk_batched_\d+x2_samples{S}", False,
            val / naive if isnum(val) and isnum(naive) and naive else None, "per-segment loop")
    add("per-segment loop (baseline)", r"fk_naive_loop")
    add("fiber stiffness, one call", r"fiber_stiffness_single", True)
    add("jammed stiffness, vectorized", r"jammed_stiffness_vector_\d+", False,
        v("jammed_stiffness_vector_speedup_vs_loop"), "Python loop of fiber_stiffness")
    add("fiber stiffness loop (baseline)", r"fiber_stiffness_loop_baseline")
    add("stretch from pressure (eq 28 inverse), one call", r"stretch_from_pressure_scalar", True)
    add("stretch from pressure, vectorized", r"stretch_from_pressure_vector_\d+", False,
        v("stretch_vector_speedup_vs_brentq"), "scipy brentq per element")
    add("brentq loop (baseline)", r"stretch_brentq_loop_baseline")
    rep.table(["evaluation", "per second", "µs each", "vs in-run baseline", "baseline"], rows)
    rep.add("<details><summary>All figures of bench_model.py</summary>", "")
    rep.table(["name", "value", "unit"],
              [[k, M("model." + re.sub(r"_(\d{4,})", "_N", k) + ".value", q(data, k, "value"),
                     q(data, k, "unit", default="")),
                q(data, k, "unit", default="")] for k in sorted(data) if isinstance(data[k], dict)])
    rep.add("</details>", "")
    image(rep, ctx.get("plot"), "model throughput: evaluations per second")


def plot(data: dict, path: Path) -> None:
    plt = plt_agg()
    items = [(k, q(data, k, "value")) for k in sorted(data)
             if isinstance(data[k], dict) and str(q(data, k, "unit", default="")).endswith("/s")
             and isnum(q(data, k, "value"))]
    log_barh(plt, path, [k for k, _ in items], [val for _, val in items], "C0", 0.35, 1.2,
              "evaluations per second (log, wall clock)", "jam_model throughput (bench_model.py)")


def headline(d: dict) -> str:
    k16, v16 = _find(d, r"fk_batched_\d+x2_samples16")
    k0, v0 = _find(d, r"fk_batched_\d+x2_samples0")
    kj, vj = _find(d, r"jammed_stiffness_vector_\d+")
    return (f"forward kinematics {fnum(q(d, 'fk_single_2seg_median', 'value'))} µs per 2-segment chain, "
            f"batched {fnum(v16)} segment evaluations/s with centreline "
            f"({fx(q(d, 'fk_batched_speedup_vs_naive', 'value'))} vs a per-segment loop)"
            + (f", {fnum(v0)}/s tips only" if v0 else "")
            + f"; fiber stiffness {fnum(q(d, 'fiber_stiffness_single_rate', 'value'))}/s single, "
              f"{fnum(vj)}/s vectorized")
