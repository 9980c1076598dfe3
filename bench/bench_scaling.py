#!/usr/bin/env python3
"""Benchmark of the pose search at scale: chains of 1..4 segments x 4, 8, 16 evenly
spaced fibers, pressure_max 15 kPa, segments 0.1 m.

Per chain: construction time (cold: the pattern classes and the split search's tables are
built afresh), the number of candidate combinations (prod_i C_i), the method "auto" picks,
median and p99 solve time and the position error on reachable targets (forward kinematics of
seeded random plans: true minimum 0, must be <= 1e-6 m), and on seeded random targets in a box
the error against a long reference search (multistart_pose_search: many random starts, each
polished; the solver's own result is never fed to it): fraction within 1 % or 0.1 mm, worst
excess.  Ratio: median solve time of each chain / the 2 x 4 median of the same run.
Wall clock on this machine (PlanResult.solve_time), best of ``repeat`` per target.

    python bench/bench_scaling.py [--quick] [--json PATH] [--plot PATH]
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np

_ROOT = Path(__file__).resolve().parents[1]
try:
    from jam_controller.solver import ChainSolver, multistart_pose_search
    from jam_controller.solver import candidates as _candidates
    from jam_controller.solver import split_search as _split
    from jam_model import Mode, OgdenParams, SegmentParams, forward_kinematics, pattern_geometry
except ImportError:  # source checkout without the workspace environment
    sys.path.insert(0, str(_ROOT / "src" / "jam_model"))
    sys.path.insert(0, str(_ROOT / "src" / "jam_controller"))
    from jam_controller.solver import ChainSolver, multistart_pose_search
    from jam_controller.solver import candidates as _candidates
    from jam_controller.solver import split_search as _split
    from jam_model import Mode, OgdenParams, SegmentParams, forward_kinematics, pattern_geometry

PMAX = 15e3            # Pa
OG = OgdenParams()
LENGTH = 0.1           # m per segment
REACHED = 1e-6         # m, a reachable target must be solved to this
FULL = [(n, q) for q in (4, 8, 16) for n in (1, 2, 3, 4)]
QUICK = [(1, 4), (2, 4), (3, 8), (4, 8)]


def chain(n, q):
    return [SegmentParams(name=f"s{i}", fiber_angles=tuple(j * 2 * math.pi / q for j in range(q)), length=LENGTH)
            for i in range(n)]


def quantile(a, p):
    return float(np.percentile(np.asarray(a, dtype=float), p)) if len(a) else float("nan")


def reachable_targets(segs, rng, n):
    out = []
    while len(out) < n:
        pats = [rng.random(s.n_fibers) < 0.35 for s in segs]
        if all(pattern_geometry(s.fiber_angles, p).mode == Mode.LOCKED for s, p in zip(segs, pats)):
            continue
        out.append(np.asarray(forward_kinematics(segs, pats, rng.uniform(0.0, PMAX, len(segs)), OG).tips)[-1, :3, 3])
    return out


def random_targets(segs, rng, n):
    L = LENGTH * len(segs)
    return [rng.uniform([-0.9 * L, -0.9 * L, -0.4 * L], [0.9 * L, 0.9 * L, 1.1 * L]) for _ in range(n)]


def cold_build(segs):
    """Construction from nothing: pattern classes and split tables not cached (s)."""
    _candidates.segment_classes.cache_clear()
    _split._CACHE.clear()
    t0 = time.perf_counter()
    solver = ChainSolver(segs, OG, PMAX)
    return solver, time.perf_counter() - t0


def bench_chain(n, q, n_reach, n_random, starts, repeat, seed):
    segs = chain(n, q)
    solver, build = cold_build(segs)
    rng = np.random.default_rng(seed + 97 * n + q)
    combos = math.prod(len(c) - 1 for c in solver.candidates)       # pose candidates (LOCKED left out)
    times, errs, methods = [], [], set()
    for t in reachable_targets(segs, rng, n_reach):
        r = min((solver.solve_pose(t) for _ in range(repeat)), key=lambda x: x.solve_time)
        times.append(r.solve_time)
        errs.append(r.position_error)
        methods.add(r.stats.get("method"))
    rtimes, excess, within, ref_times = [], [], [], []
    for t in random_targets(segs, rng, n_random):
        r = min((solver.solve_pose(t) for _ in range(repeat)), key=lambda x: x.solve_time)
        t0 = time.perf_counter()
        ref = multistart_pose_search(solver, t, starts=starts, seed=seed)
        ref_times.append(time.perf_counter() - t0)
        rtimes.append(r.solve_time)
        x = r.position_error - ref.position_error
        excess.append(x)
        within.append(x <= max(0.01 * ref.position_error, 1e-4))
    all_t = times + rtimes
    return {"segments": n, "fibers": q, "combinations": combos, "method": sorted(m for m in methods if m),
            "build_s": build, "n_reachable": len(times), "n_random": len(rtimes),
            "median_ms": 1e3 * quantile(times, 50), "p99_ms": 1e3 * quantile(times, 99),
            "random_median_ms": 1e3 * quantile(rtimes, 50), "random_p99_ms": 1e3 * quantile(rtimes, 99),
            "all_median_ms": 1e3 * quantile(all_t, 50),
            "reachable_error_m": {"median": quantile(errs, 50), "max": float(max(errs)) if errs else None,
                                  "fraction_within_1e-6": float(np.mean([e <= REACHED for e in errs]))},
            "random_vs_reference": {"starts": starts, "fraction_within_1pct_or_0.1mm": float(np.mean(within)),
                                    "excess_max_m": float(max(excess)), "excess_median_m": quantile(excess, 50),
                                    "reference_median_s": quantile(ref_times, 50)}}


def plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for q, mk in ((4, "o"), (8, "s"), (16, "^")):
        rs = sorted((r for r in rows if r["fibers"] == q), key=lambda r: r["combinations"])
        if rs:
            ax.plot([r["combinations"] for r in rs], [r["median_ms"] for r in rs], mk + "-",
                    label=f"{q} fibers, median")
            ax.plot([r["combinations"] for r in rs], [r["p99_ms"] for r in rs], mk + ":", alpha=0.5,
                    label=f"{q} fibers, p99")
            for r in rs:
                ax.annotate(f"{r['segments']}x{q}", (r["combinations"], r["median_ms"]), fontsize=7,
                            xytext=(3, 3), textcoords="offset points")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("candidate combinations prod_i C_i (log)")
    ax.set_ylabel("solve time, reachable targets (ms, log)")
    ax.set_title("pose search at scale (bench_scaling.py)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="four chains, few targets (~20 s)")
    ap.add_argument("--json", type=Path, help="write the results as JSON here")
    ap.add_argument("--plot", type=Path, help="write the log-log plot of solve time vs combinations here")
    ap.add_argument("--seed", type=int, default=2024)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    chains, n_reach, n_random, starts, repeat = (QUICK, 6, 3, 1024, 1) if args.quick else (FULL, 40, 15, 8192, 2)
    rows = []
    for n, q in chains:
        r = bench_chain(n, q, n_reach, n_random, starts, repeat, args.seed)
        rows.append(r)
        v = r["random_vs_reference"]
        print(f"[scaling] {n}x{q}: {r['combinations']} combinations, {'/'.join(r['method'])}, "
              f"build {r['build_s']:.2f} s, median {r['median_ms']:.2f} ms, p99 {r['p99_ms']:.2f} ms, "
              f"reachable error max {r['reachable_error_m']['max']:.2e} m; random vs reference: "
              f"within {100 * v['fraction_within_1pct_or_0.1mm']:.0f} %, "
              f"excess max {v['excess_max_m']:.2e} m", flush=True)
    base = next((r["median_ms"] for r in rows if (r["segments"], r["fibers"]) == (2, 4)), None)
    for r in rows:
        r["median_over_2x4"] = r["median_ms"] / base if base else None
    out = {"config": {"quick": args.quick, "seed": args.seed, "pressure_max_pa": PMAX, "segment_length_m": LENGTH,
                      "python": platform.python_version(), "numpy": np.__version__,
                      "timing": f"per target: best of {repeat} solves (PlanResult.solve_time)",
                      "reachable_targets": n_reach, "random_targets": n_random, "reference_starts": starts},
           "rows": rows, "baseline_2x4_median_ms": base}
    r38 = next((r for r in rows if (r["segments"], r["fibers"]) == (3, 8)), None)
    out["ratio_3x8_over_2x4"] = r38["median_over_2x4"] if r38 else None
    out["wall_time_s"] = time.perf_counter() - t0
    print(f"[scaling] 3x8 / 2x4 median: {out['ratio_3x8_over_2x4']}; total {out['wall_time_s']:.1f} s")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=2, default=float))
    if args.plot:
        plot(rows, args.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
