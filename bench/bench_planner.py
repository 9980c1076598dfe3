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
4. Direction work-precision, omni: angle (rad) between the achieved tip z axis (recomputed with
   forward_kinematics from the returned plan, for every method) and the target, on seeded
   reachable directions (tip z axis of random one-segment BEND plans) and random unit vectors
   in the upper hemisphere; the solver (default, verify=True) as points against the exhaustive
   direction search (all 2^8 patterns x G pressures on [0, pressure_max], G swept, best angle)
   as the reference curve, both with forward_kinematics in bulk per target and with its z-axis
   table built once before timing (the per-target work is then one argmax); the solver's
   speed-up (exhaustive time / solver time) at equal or better p90 error.

Timings are wall clock on this machine (PlanResult.solve_time), single-threaded numpy; the
pose exhaustive search's per-pattern tables are built once before timing (like the solver's);
the direction search "exhaustive" runs forward_kinematics per target (timed once per target),
"exhaustive_table" looks its z-axis table up (best of N, like the solver).

    python bench/bench_planner.py [--quick] [--json PATH] [--plot PATH]
"""

from __future__ import annotations

import argparse
import itertools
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
FLOOR_RAD = 1e-16   # rad, same for direction errors
ALL_PATTERNS = np.array(list(itertools.product((False, True), repeat=len(OMNI[0].fiber_angles))), dtype=bool)
DIR_GRID = (8, 16, 32, 64, 128, 256, 512)
DIR_GRID_QUICK = (8, 32, 128)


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


def speed_at_equal_error(wp, err_key="error_m", floor=1e-9, unit="m"):
    """For each exhaustive setting: the fastest solver setting whose p90 error is at most the
    exhaustive one's (at least ``floor``), and the ratio exhaustive / solver of their median times."""
    solver_rows = [r for r in wp["rows"] if r["method"] == "solver"]
    out = []
    for ex in (r for r in wp["rows"] if r["method"] != "solver"):
        level = max(ex[err_key]["p90"], floor)
        good = [r for r in solver_rows if r[err_key]["p90"] <= level]
        best = min(good, key=lambda r: r["median_ms"]) if good else None
        out.append({"method": ex["method"], "exhaustive": ex["setting"],
                    f"exhaustive_p90_{unit}": ex[err_key]["p90"], "exhaustive_median_ms": ex["median_ms"],
                    "solver": best["setting"] if best else None,
                    f"solver_p90_{unit}": best[err_key]["p90"] if best else None,
                    "solver_median_ms": best["median_ms"] if best else None,
                    "ratio": ex["median_ms"] / best["median_ms"] if best else None})
    return out


# ----------------------------------------------------------------------------- 4. direction work-precision
def unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def angle_between(u, v):
    """Angle (rad) between 3-vectors (broadcast over leading dims), accurate near 0 and pi."""
    u, v = np.broadcast_arrays(np.asarray(u, dtype=float), np.asarray(v, dtype=float))
    return np.arctan2(np.linalg.norm(np.cross(u, v), axis=-1), np.sum(u * v, axis=-1))


def tip_axis(pattern, pressure):
    """Tip z axis of a one-segment omni plan, from forward_kinematics."""
    fk = forward_kinematics(OMNI, [np.asarray(pattern, dtype=bool)], np.array([float(pressure)]), OG,
                            samples_per_segment=0)
    return np.asarray(fk.tips, dtype=float)[-1, :3, 2]


def reachable_directions(rng, n):
    """Tip z axes of random one-segment plans: a BEND pattern, a pressure uniform on [0, pmax]."""
    seg, out = OMNI[0], []
    while len(out) < n:
        pat = rng.random(seg.n_fibers) < 0.3
        if pattern_geometry(seg.fiber_angles, pat).mode != Mode.BEND:
            continue
        out.append(unit(tip_axis(pat, rng.uniform(0.0, PMAX))))
    return out


def hemisphere_directions(rng, n):
    """Unit vectors uniform on the upper hemisphere (z >= 0); many beyond a 15 kPa bend."""
    V = rng.normal(size=(n, 3))
    V[:, 2] = np.abs(V[:, 2])
    return list(unit(V))


class Exhaustive:
    """Exhaustive direction search on the omni segment: every one of the 2^q patterns x a
    uniform grid of G pressures on [0, pressure_max], best angle to the target.

    ``search``: forward_kinematics in bulk (2^q x G tips, samples_per_segment=0) for each
    target; ``lookup``: the same tip z axes tabulated once, per target one argmax of dot
    products (the argmax of cos = the smallest angle)."""

    def __init__(self, G):
        self.G = G
        self.P = np.linspace(0.0, PMAX, G)
        self.table = None

    def _axes(self):
        fk = forward_kinematics(OMNI, [ALL_PATTERNS[:, None, :]], self.P[None, :, None], OG, samples_per_segment=0)
        return np.asarray(fk.tips, dtype=float)[:, :, -1, :3, 2].reshape(-1, 3)     # (2^q G, 3)

    def search(self, target):
        t0 = time.perf_counter()
        Z = self._axes()
        k = int(np.argmin(angle_between(Z, target)))
        dt = time.perf_counter() - t0
        return ALL_PATTERNS[k // self.G], float(self.P[k % self.G]), dt

    def lookup(self, target):
        if self.table is None:
            self.table = np.ascontiguousarray(self._axes())
        t0 = time.perf_counter()
        k = int(np.argmax(self.table @ target))
        dt = time.perf_counter() - t0
        return ALL_PATTERNS[k // self.G], float(self.P[k % self.G]), dt


def bench_direction_work_precision(n, seed, quick, repeat):
    rng = np.random.default_rng(seed + 2)
    sets = {"reachable": reachable_directions(rng, n), "random_hemisphere": hemisphere_directions(rng, n)}
    solver = ChainSolver(OMNI, OG, PMAX)
    grid = DIR_GRID_QUICK if quick else DIR_GRID
    ex = {G: Exhaustive(G) for G in grid}
    for e in ex.values():                  # warm-up (and the lookup tables, built before timing)
        e.search(sets["random_hemisphere"][0])
        e.lookup(sets["random_hemisphere"][0])
    for v in sets["random_hemisphere"][:20]:
        solver.solve_direction(v)
    out = {"n_targets": n, "pressure_grid": list(grid), "n_patterns": int(ALL_PATTERNS.shape[0]),
           "error": "angle (rad) between the tip z axis recomputed with forward_kinematics from the returned "
                    "plan and the target",
           "sets": {}}
    for name, targets in sets.items():
        rows, fk_dev = [], 0.0
        for label, kw in (("default", {}), ("verify=True", {"verify": True})):
            res = [best_of(lambda: solver.solve_direction(t, **kw), repeat) for t in targets]
            errs = [float(angle_between(tip_axis(r.patterns[0], r.pressures[0]), t)) for r, t in zip(res, targets)]
            fk_dev = max(fk_dev, max(abs(e - r.orientation_error) for e, r in zip(errs, res)))
            rows.append({"method": "solver", "setting": {"solver": label}, "n": len(targets),
                         "median_ms": 1e3 * q([r.solve_time for r in res], 50), "error_rad": err_quantiles(errs),
                         "_errs": errs})
        for method in ("exhaustive", "exhaustive_table"):
            for G, e in ex.items():
                fn = e.search if method == "exhaustive" else e.lookup
                times, errs = [], []
                for t in targets:
                    if method == "exhaustive":
                        pat, p, dt = fn(t)
                    else:
                        pat, p, dt = min((fn(t) for _ in range(repeat)), key=lambda x: x[2])
                    times.append(dt)
                    errs.append(float(angle_between(tip_axis(pat, p), t)))
                rows.append({"method": method, "setting": {"pressures": G}, "n": len(targets),
                             "median_ms": 1e3 * q(times, 50), "error_rad": err_quantiles(errs), "_errs": errs})
        # excess over the best any method found for the same target (random targets: most are
        # beyond the reachable cone or between classes, so their error has a floor > 0)
        best = np.min([r["_errs"] for r in rows], axis=0)
        for r in rows:
            r["excess_rad"] = err_quantiles(np.asarray(r.pop("_errs")) - best)
        sec = {"n": len(targets), "rows": rows,
               "solver_reported_vs_fk_max_rad": fk_dev}    # |orientation_error - recomputed angle|
        sec["equal_error"] = speed_at_equal_error(sec, "error_rad", FLOOR_RAD, "rad")
        out["sets"][name] = sec
    return out


def _plot_pose(ax, wp):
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
    ax.set_title(f"pose, arm 2 x 4 fibers ({wp['n_targets']} reachable targets)", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, ncol=2)


def _plot_direction(ax, sec, title, legend=True):
    """Exhaustive search: one curve per variant over its pressure grid G; solver: points.
    Line style (curves) / shade (points): median solid, p90 dashed, max dotted."""
    from matplotlib.lines import Line2D

    styles = {"median": ("-", 1.0), "p90": ("--", 0.65), "max": (":", 0.4)}
    handles = []
    for method, color, marker, label in (("exhaustive", "C1", "s", "exhaustive, forward_kinematics per target"),
                                         ("exhaustive_table", "C2", "^", "exhaustive, table built before timing")):
        rows = sorted((r for r in sec["rows"] if r["method"] == method), key=lambda r: r["setting"]["pressures"])
        if not rows:
            continue
        xs = [r["median_ms"] for r in rows]
        for stat, (ls, alpha) in styles.items():
            ax.plot(xs, [max(r["error_rad"][stat], FLOOR_RAD) for r in rows], ls=ls, marker=marker, ms=4,
                    color=color, alpha=alpha)
        for r in rows:
            ax.annotate(f"G={r['setting']['pressures']}", (r["median_ms"], max(r["error_rad"]["median"], FLOOR_RAD)),
                        fontsize=6, xytext=(3, 3), textcoords="offset points", color=color)
        handles.append(Line2D([], [], color=color, marker=marker, ms=4, label=f"{label} (256 patterns x G)"))
    for r, marker in zip((r for r in sec["rows"] if r["method"] == "solver"), ("o", "D")):
        for stat, (_, alpha) in styles.items():
            ax.scatter([r["median_ms"]], [max(r["error_rad"][stat], FLOOR_RAD)], marker=marker, color="C0",
                       alpha=alpha, zorder=3)
        handles.append(Line2D([], [], color="C0", marker=marker, ls="", label=f"solver {r['setting']['solver']}"))
    handles += [Line2D([], [], color="k", ls=ls, alpha=alpha, label=stat) for stat, (ls, alpha) in styles.items()]
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("median solve time per direction (ms)")
    ax.set_ylabel(f"angle to the target (rad), floor {FLOOR_RAD:g}")
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    if legend:
        ax.legend(handles=handles, fontsize=6, loc="best")


def plot(wp, path, dwp=None):
    """Pose work-precision, then (if given) direction work-precision on both target sets."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sets = list((dwp or {}).get("sets", {}).items())
    fig, axes = plt.subplots(1, 1 + len(sets), figsize=(7.5 + 6.5 * len(sets), 5.2), squeeze=False)
    _plot_pose(axes[0, 0], wp)
    titles = {"reachable": "direction, omni 1 x 8 fibers: {n} reachable targets",
              "random_hemisphere": "direction, omni 1 x 8 fibers: {n} random, upper hemisphere"}
    for j, (ax, (name, sec)) in enumerate(zip(axes[0, 1:], sets)):
        _plot_direction(ax, sec, titles.get(name, name).format(n=sec["n"]) + ("" if j == 0 else " (legend: left)"),
                        legend=j == 0)
    fig.suptitle("Planner work-precision: error (log) vs median solve time (log)", fontsize=11)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sample sizes (< 20 s)")
    ap.add_argument("--json", type=Path, help="write the results as JSON here")
    ap.add_argument("--plot", type=Path, help="write the work-precision plot (PNG: pose, direction panels) here")
    ap.add_argument("--seed", type=int, default=2024)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    if args.quick:
        n_dir, n_pose, n_exh, n_wp, n_dwp, repeat = 300, 30, 2, 16, 8, 2
    else:
        n_dir, n_pose, n_exh, n_wp, n_dwp, repeat = 500, 200, 30, 100, 60, 3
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
            print(f"  equal error: exhaustive ({ex}, p90 {e['exhaustive_p90_m']:.1e} m) "
                  f"{e['exhaustive_median_ms']:.1f} ms vs solver ({sv}) "
                  f"{e['solver_median_ms']:.2f} ms: x{e['ratio']:.0f}")
    out["direction_work_precision"] = bench_direction_work_precision(n_dwp, args.seed, args.quick, repeat)
    dwp = out["direction_work_precision"]
    print(f"[direction work-precision] omni 1x8, {dwp['n_patterns']} patterns x G pressures, "
          "angle (rad) to the target vs median time:")
    for name, sec in dwp["sets"].items():
        print(f"  {name} ({sec['n']} targets; solver orientation_error vs forward_kinematics: max "
              f"{sec['solver_reported_vs_fk_max_rad']:.1e} rad)")
        for r in sec["rows"]:
            st = ", ".join(f"{k}={v}" for k, v in r["setting"].items())
            e = r["error_rad"]
            print(f"    {r['method']:16s} {st:20s} {r['median_ms']:9.3f} ms   median {e['median']:.2e}  "
                  f"p90 {e['p90']:.2e}  max {e['max']:.2e}   excess over best p90 {r['excess_rad']['p90']:.1e}")
        for e in sec["equal_error"]:
            ex = f"{e.get('method', 'exhaustive')} G={e['exhaustive']['pressures']}"
            if e["ratio"] is None:
                print(f"    equal error: {ex} (p90 {e['exhaustive_p90_rad']:.1e} rad): no solver setting as good")
            else:
                print(f"    equal error: {ex} (p90 {e['exhaustive_p90_rad']:.1e} rad) "
                      f"{e['exhaustive_median_ms']:.3f} ms vs solver {e['solver']['solver']} "
                      f"{e['solver_median_ms']:.3f} ms: x{e['ratio']:.3g}")
    out["wall_time_s"] = time.perf_counter() - t0
    print(f"total {out['wall_time_s']:.1f} s")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=2, default=float))
    if args.plot:
        plot(out["work_precision"], args.plot, out["direction_work_precision"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
