#!/usr/bin/env python3
"""Benchmark of the planner core (jam_controller.solver).

1. Direction targets, omni scene (1 segment, 8 fibers): solve time (median, p99) over seeded
   random directions (uniform on the sphere), and the error distribution.
2. Pose targets, arm (2 segments x 4 fibers at j*90 deg, pressure_max 15 kPa): solve time
   (median, p99) and position error against the exhaustive reference search (all pattern
   combinations x 200 pressures per segment + least_squares polish) on seeded targets, both
   reachable (forward kinematics of random plans) and random (uniform in a box around the
   workspace); the speed ratio solver / exhaustive.
3. Work-precision: error quantiles (median, p90, max) against median solve time on the
   reachable targets (whose true minimum is 0), sweeping the solver's budget (coarse grid
   size, max_candidates, max_time) and the exhaustive search's pressure grid (no polish) with
   the polished exhaustive search as the reference point; plotted error (log) vs time (log).

Timings are wall clock on this machine (PlanResult.solve_time), single-threaded numpy; the
exhaustive search's per-pattern tables are built once before timing (like the solver's).

    python bench/bench_planner.py [--quick] [--json PATH] [--plot PATH]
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
    from jam_controller.solver import ChainSolver, Status, exhaustive_pose_search
    from jam_model import Mode, OgdenParams, SegmentParams, forward_kinematics, pattern_geometry
except ImportError:  # source checkout without the workspace environment
    sys.path.insert(0, str(_ROOT / "src" / "jam_model"))
    sys.path.insert(0, str(_ROOT / "src" / "jam_controller"))
    from jam_controller.solver import ChainSolver, Status, exhaustive_pose_search
    from jam_model import Mode, OgdenParams, SegmentParams, forward_kinematics, pattern_geometry

PMAX = 15e3
OG = OgdenParams()
OMNI = [SegmentParams(name="omni", fiber_angles=tuple(j * math.pi / 4 for j in range(8)))]
ARM = [SegmentParams(name=f"s{i}", fiber_angles=tuple(j * math.pi / 2 for j in range(4))) for i in range(2)]
FLOOR = 1e-12   # m, errors below this are plotted at this value


def best_of(fn, repeat):
    """Run fn() repeat times; the result with the smallest solve_time (de-noises shared machines)."""
    return min((fn() for _ in range(repeat)), key=lambda r: r.solve_time)


def q(a, p):
    return float(np.percentile(np.asarray(a, dtype=float), p)) if len(a) else float("nan")


def err_quantiles(errs):
    return {"median": q(errs, 50), "p90": q(errs, 90), "max": float(np.max(errs)) if len(errs) else float("nan")}


def reachable_targets(rng, n):
    out = []
    while len(out) < n:
        pats = [rng.random(4) < 0.4 for _ in ARM]
        if all(pattern_geometry(s.fiber_angles, p).mode == Mode.LOCKED for s, p in zip(ARM, pats)):
            continue
        P = rng.uniform(0.0, PMAX, len(ARM))
        out.append(np.asarray(forward_kinematics(ARM, pats, P, OG).tips)[-1, :3, 3])
    return out


def random_targets(rng, n):
    return [rng.uniform([-0.25, -0.25, -0.10], [0.25, 0.25, 0.30]) for _ in range(n)]


# ----------------------------------------------------------------------------- 1. directions
def bench_direction(n, seed, repeat):
    solver = ChainSolver(OMNI, OG, PMAX)
    rng = np.random.default_rng(seed)
    V = rng.normal(size=(n, 3))
    for v in V[:20]:
        solver.solve_direction(v)             # warm-up
    times, errs, ok = [], [], 0
    for v in V:
        r = best_of(lambda: solver.solve_direction(v), repeat)
        times.append(r.solve_time)
        errs.append(r.orientation_error)
        ok += r.status == Status.OK
    vt = [best_of(lambda: solver.solve_direction(v, verify=True), repeat).solve_time for v in V[: max(50, n // 5)]]
    return {"n": n, "median_ms": 1e3 * q(times, 50), "p99_ms": 1e3 * q(times, 99),
            "verify_median_ms": 1e3 * q(vt, 50),
            "orientation_error_rad": err_quantiles(errs), "fraction_ok": ok / n,
            "candidates": len(solver.candidates[0])}


# ----------------------------------------------------------------------------- 2. poses
def bench_pose(n_solver, n_exh, seed, repeat):
    solver = ChainSolver(ARM, OG, PMAX)
    rng = np.random.default_rng(seed)
    sets = {"reachable": reachable_targets(rng, n_solver), "random": random_targets(rng, n_solver)}
    exhaustive_pose_search(ARM, OG, PMAX, [0.0, 0.0, 0.2])        # builds (caches) its tables
    for t in sets["random"][:5]:
        solver.solve_pose(t)                                       # warm-up
    out = {}
    for name, targets in sets.items():
        res = [best_of(lambda: solver.solve_pose(t), repeat) for t in targets]
        times = [r.solve_time for r in res]
        sec = {"n": len(targets), "median_ms": 1e3 * q(times, 50), "p99_ms": 1e3 * q(times, 99),
               "position_error_m": err_quantiles([r.position_error for r in res]),
               "polished_median": q([r.candidates for r in res], 50),
               "status_counts": {s.name: sum(r.status == s for r in res) for s in Status}}
        excess, rel_ok, ratios, ex_times = [], 0, [], []
        for t, r in zip(targets[:n_exh], res[:n_exh]):
            e = exhaustive_pose_search(ARM, OG, PMAX, t, pressures_per_segment=200, polish=True)
            excess.append(r.position_error - e.position_error)
            rel_ok += r.position_error <= e.position_error + max(0.01 * e.position_error, 1e-4)
            ratios.append(e.solve_time / r.solve_time)
            ex_times.append(e.solve_time)
        sec["vs_exhaustive"] = {
            "n": len(excess),
            "excess_error_m": err_quantiles(excess),      # solver - exhaustive (negative: solver better)
            "fraction_within_1pct_or_0.1mm": rel_ok / max(1, len(excess)),
            "exhaustive_median_ms": 1e3 * q(ex_times, 50),
            "speed_ratio_median": q(ratios, 50),
        }
        out[name] = sec
    return out


# ----------------------------------------------------------------------------- 3. work-precision
def bench_work_precision(n, seed, quick, repeat):
    rng = np.random.default_rng(seed + 1)
    targets = reachable_targets(rng, n)
    rows = []
    settings = [dict(grid_points=g) for g in ((4, 6, 8, 12, 16, 24) if not quick else (4, 8, 16))]
    settings += [dict(max_candidates=k) for k in ((1, 2, 4, 8) if not quick else (1, 4))]
    settings += [dict(max_time=t) for t in ((2e-4, 1e-3, 2e-3) if not quick else (1e-3,))]
    solvers = {}
    for s in settings:
        g = s.get("grid_points", 16)
        solver = solvers.setdefault(g, ChainSolver(ARM, OG, PMAX, grid_points=g))
        kw = {k: v for k, v in s.items() if k != "grid_points"}
        res = [best_of(lambda: solver.solve_pose(t, **kw), repeat) for t in targets]
        errs = [r.position_error for r in res]
        rows.append({"method": "solver", "setting": s, "median_ms": 1e3 * q([r.solve_time for r in res], 50),
                     "error_m": err_quantiles(errs)})
    n_ex = max(2, n // 8)
    for N, polish in ([(10, False), (20, False), (40, False), (80, False), (200, False), (200, True)]
                      if not quick else [(20, False), (80, False), (200, True)]):
        exhaustive_pose_search(ARM, OG, PMAX, targets[0], pressures_per_segment=N, polish=False)   # tables
        res = [exhaustive_pose_search(ARM, OG, PMAX, t, pressures_per_segment=N, polish=polish)
               for t in targets[:n_ex]]
        rows.append({"method": "exhaustive", "setting": {"pressures_per_segment": N, "polish": polish},
                     "median_ms": 1e3 * q([r.solve_time for r in res], 50),
                     "error_m": err_quantiles([r.position_error for r in res]), "n": len(res)})
    return {"n_targets": n, "rows": rows}


def speed_at_equal_error(wp):
    """For each exhaustive setting: the fastest solver setting whose p90 error is at most the
    exhaustive one's (floor 1e-9 m), and the ratio of their median times."""
    solver_rows = [r for r in wp["rows"] if r["method"] == "solver"]
    out = []
    for ex in (r for r in wp["rows"] if r["method"] == "exhaustive"):
        level = max(ex["error_m"]["p90"], 1e-9)
        good = [r for r in solver_rows if r["error_m"]["p90"] <= level]
        best = min(good, key=lambda r: r["median_ms"]) if good else None
        out.append({"exhaustive": ex["setting"], "exhaustive_p90_m": ex["error_m"]["p90"],
                    "exhaustive_median_ms": ex["median_ms"],
                    "solver": best["setting"] if best else None,
                    "solver_median_ms": best["median_ms"] if best else None,
                    "ratio": ex["median_ms"] / best["median_ms"] if best else None})
    return out


def plot(wp, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 5))
    for method, marker in (("solver", "o"), ("exhaustive", "s")):
        rows = [r for r in wp["rows"] if r["method"] == method]
        for stat, alpha in (("median", 1.0), ("p90", 0.6), ("max", 0.3)):
            xs = [r["median_ms"] for r in rows]
            ys = [max(r["error_m"][stat], FLOOR) for r in rows]
            ax.scatter(xs, ys, marker=marker, alpha=alpha, label=f"{method} {stat}")
        for r in rows:
            s = ",".join(f"{k}={v}" for k, v in r["setting"].items())
            ax.annotate(s, (r["median_ms"], max(r["error_m"]["median"], FLOOR)), fontsize=6,
                        xytext=(3, 3), textcoords="offset points")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("median solve time per pose (ms)")
    ax.set_ylabel(f"position error (m), floor {FLOOR:g}")
    ax.set_title("Pose planner, 2 segments x 4 fibers: work-precision (reachable targets)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sample sizes (< 20 s)")
    ap.add_argument("--json", type=Path, help="write the results as JSON here")
    ap.add_argument("--plot", type=Path, help="write the work-precision plot (PNG) here")
    ap.add_argument("--seed", type=int, default=2024)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    if args.quick:
        n_dir, n_pose, n_exh, n_wp, repeat = 300, 30, 2, 16, 2
    else:
        n_dir, n_pose, n_exh, n_wp, repeat = 500, 200, 30, 100, 3
    out = {"config": {"quick": args.quick, "seed": args.seed, "python": platform.python_version(),
                      "numpy": np.__version__, "machine": platform.machine(), "pressure_max_pa": PMAX}}
    out["config"]["timing"] = f"per target: best of {repeat} solves (PlanResult.solve_time)"
    out["direction"] = bench_direction(n_dir, args.seed, repeat)
    d = out["direction"]
    print(f"[direction] omni 1x8: median {d['median_ms']:.3f} ms, p99 {d['p99_ms']:.3f} ms "
          f"(verify with forward_kinematics: median {d['verify_median_ms']:.3f} ms); "
          f"error median {d['orientation_error_rad']['median']:.3g} rad, OK {100 * d['fraction_ok']:.0f} %")
    out["pose"] = bench_pose(n_pose, n_exh, args.seed, repeat)
    for name, sec in out["pose"].items():
        vs = sec["vs_exhaustive"]
        e = sec["position_error_m"]
        x = vs["excess_error_m"]
        print(f"[pose {name}] arm 2x4: median {sec['median_ms']:.2f} ms, p99 {sec['p99_ms']:.2f} ms; error median "
              f"{e['median']:.3g} p90 {e['p90']:.3g} max {e['max']:.3g} m; vs exhaustive (n={vs['n']}): excess "
              f"median {x['median']:.2g} p90 {x['p90']:.2g} max {x['max']:.2g} m, within 1%/0.1mm "
              f"{100 * vs['fraction_within_1pct_or_0.1mm']:.0f} %, exhaustive {vs['exhaustive_median_ms']:.0f} ms, "
              f"speed ratio x{vs['speed_ratio_median']:.0f}")
    out["work_precision"] = bench_work_precision(n_wp, args.seed, args.quick, repeat)
    out["work_precision"]["equal_error"] = speed_at_equal_error(out["work_precision"])
    print("[work-precision] reachable targets, position error (m) vs median time:")
    for r in out["work_precision"]["rows"]:
        s = ", ".join(f"{k}={v}" for k, v in r["setting"].items())
        e = r["error_m"]
        print(f"  {r['method']:10s} {s:38s} {r['median_ms']:9.2f} ms   median {e['median']:.2e}  "
              f"p90 {e['p90']:.2e}  max {e['max']:.2e}")
    for e in out["work_precision"]["equal_error"]:
        ex = ", ".join(f"{k}={v}" for k, v in e["exhaustive"].items())
        if e["ratio"] is None:
            print(f"  equal error: exhaustive ({ex}, p90 {e['exhaustive_p90_m']:.1e} m): no solver setting as good")
        else:
            sv = ", ".join(f"{k}={v}" for k, v in e["solver"].items())
            print(f"  equal error: exhaustive ({ex}, p90 {e['exhaustive_p90_m']:.1e} m) {e['exhaustive_median_ms']:.1f} ms"
                  f" vs solver ({sv}) {e['solver_median_ms']:.2f} ms: x{e['ratio']:.0f}")
    out["wall_time_s"] = time.perf_counter() - t0
    print(f"total {out['wall_time_s']:.1f} s")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=2, default=float))
    if args.plot:
        plot(out["work_precision"], args.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
