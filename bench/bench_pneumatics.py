#!/usr/bin/env python3
"""Work-precision benchmark of the pneumatic board simulation (jam_model.pneumatics).

For three cases (a normal command sequence, a stiff board, settling near equilibrium) every
integrator is run through the public API exactly as the board node uses it (advance(0.01),
commands between advances) and its error is measured against a tight-tolerance Radau reference
at every publish instant: max |p - p_ref| over all channels (Pa). Tolerances (adaptive methods)
or step sizes (fixed-step methods) are swept. A run that leaves the physical pressure range or
goes non-finite is marked "unstable" (the simulation refuses it with a ModelError); a run over
its wall-time budget is marked "budget"; a run in which some channel reverses direction (its
10 ms increments, where larger than 1 Pa, change sign) more than twice beyond the reference's
reversals is flagged "oscillating". Also reports the real-time factor (simulated seconds per
wall second) of the default configuration (1 chamber, 8 fibers) at 100 Hz advance steps.

    python bench/bench_pneumatics.py [--quick] [--json PATH] [--plot PATH]
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np
from jam_model.channels import fiber_channel

try:
    from jam_model.errors import ModelError
    from jam_model.pneumatics import ChamberSpec, FiberSpec, PneumaticConfig, PneumaticSim
except ImportError:  # run from a source checkout without the workspace environment
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src" / "jam_model"))
    from jam_model.errors import ModelError
    from jam_model.pneumatics import ChamberSpec, FiberSpec, PneumaticConfig, PneumaticSim

DT = 0.01  # s, the board node's publish step
P_SCALE = 1e5  # Pa: atol = tol * P_SCALE, rtol = tol (tolerances relative to ~1 atm)
REFERENCE = dict(method="Radau", rtol=1e-11, atol=1e-6)
REFERENCE_QUICK = dict(method="Radau", rtol=1e-10, atol=1e-5)
THRESHOLDS = (100.0, 10.0, 1.0, 0.1)  # Pa, for the "time to reach this error" summary


# ----------------------------------------------------------------------------- cases

def _fibers(names, **kw):
    return tuple(FiberSpec(n, **kw) for n in names)


def _normal_schedule(duration):
    """(time, command kwargs) pairs: jam/unjam fibers and chamber setpoint steps."""
    f = [fiber_channel("seg0", j) for j in range(8)]
    steps = [
        (0.00, dict(fibers_jammed={n: True for n in f[:4]}, chamber_setpoints={"seg0": 10e3})),
        (0.50, dict(fibers_jammed={n: True for n in f[4:]}, chamber_setpoints={"seg0": 15e3})),
        (1.00, dict(fibers_jammed={f[0]: False, f[1]: False}, chamber_setpoints={"seg0": 5e3})),
        (1.50, "vent"),
        (2.00, dict(fibers_jammed={n: True for n in f}, chamber_setpoints={"seg0": 20e3})),
        (2.50, dict(fibers_jammed={n: False for n in f}, chamber_setpoints={"seg0": 0.0})),
    ]
    return [s for s in steps if s[0] < duration]


def make_cases(quick):
    cases = {}
    dur = 1.0 if quick else 3.0
    cases["normal"] = dict(
        description="default board (seg0 chamber + 8 fibers, 0.1 ml sleeves on 1 m of 2 mm tube): "
                    "jam/unjam fibers and chamber setpoint steps 0-20 kPa every 0.5 s",
        config=PneumaticConfig(noise_std=0.0),
        duration=dur, schedule=_normal_schedule(dur))
    # stiff: bare 0.1 ml sleeves (no tubing: laminar time constant ~20 us, choked ~1 ms) beside a
    # chamber with 0.1 l of extra volume (time constant ~1 s)
    names = [fiber_channel("seg0", j) for j in range(4)]
    cases["stiff"] = dict(
        description="stiff: four bare 0.1 ml sleeves (no tubing) beside a 0.15 l chamber",
        config=PneumaticConfig(chambers=(ChamberSpec("seg0", tubing_volume=1e-4),),
                               fibers=_fibers(names, tubing_volume=0.0), noise_std=0.0),
        duration=dur,
        schedule=[(0.0, dict(fibers_jammed={n: True for n in names[:2]}, chamber_setpoints={"seg0": 10e3})),
                  (0.5, dict(fibers_jammed={n: True for n in names[2:]}, chamber_setpoints={"seg0": 20e3})),
                  (1.0, dict(fibers_jammed={n: False for n in names[:3]})),
                  (2.0, "vent")][: (2 if quick else 4)])
    # near equilibrium: everything starts within a few tens of Pa of where it settles
    offs = [60.0, -30.0, 120.0, 10.0, -5.0, 40.0, 200.0, -80.0]
    fibers = tuple(FiberSpec(fiber_channel("seg0", j), initially_jammed=True, initial_pressure=-80e3 + o)
                   for j, o in enumerate(offs))
    cases["near_equilibrium"] = dict(
        description="near-zero pressure differences: fibers jammed within 5-200 Pa of the reservoir, "
                    "chamber 40 Pa above its 10 kPa setpoint, a 20 Pa setpoint step at 0.5 s",
        config=PneumaticConfig(chambers=(ChamberSpec("seg0", initial_pressure=10e3 + 40.0,
                                                     initial_setpoint=10e3),),
                               fibers=fibers, reservoir_initial=-80e3 + 30.0, noise_std=0.0),
        duration=0.6 if quick else 1.5,
        schedule=[(0.5, dict(chamber_setpoints={"seg0": 10e3 + 20.0}))])
    return cases


# ----------------------------------------------------------------------------- runs

def simulate(case, method, budget=None, **kw):
    """Run a case through the public API; returns (trajectory (n_out, n_nodes) or None, wall s,
    steps, status, message)."""
    n_out = int(round(case["duration"] / DT))
    sched = {int(round(t / DT)): c for t, c in case["schedule"]}
    t0 = time.perf_counter()
    try:
        sim = PneumaticSim(case["config"], seed=0, method=method, **kw)
        out = np.empty((n_out, len(sim.state_vector())))
        for k in range(n_out):
            c = sched.get(k)
            if c == "vent":
                sim.vent_all()
            elif c is not None:
                sim.command(**c)
            sim.advance(DT)
            out[k] = sim.state_vector()
            if budget is not None and time.perf_counter() - t0 > budget:
                return None, time.perf_counter() - t0, sim.integrator_steps, "budget", \
                    f"over the {budget:g} s budget at t = {sim.time:.3g} s"
    except ModelError as exc:
        return None, time.perf_counter() - t0, None, "unstable", str(exc)
    wall = time.perf_counter() - t0
    if not np.all(np.isfinite(out)):
        return None, wall, sim.integrator_steps, "unstable", "non-finite state"
    return out, wall, sim.integrator_steps, "ok", ""


def sweeps(quick):
    tols = [1e-3, 1e-5, 1e-7] if quick else [1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8]
    steps_be = [0.01, 0.002] if quick else [0.01, 0.005, 0.002, 0.001, 5e-4]
    steps_ee = [0.01, 1e-4] if quick else [0.01, 1e-3, 1e-4, 1e-5]
    rk = [1e-4] if quick else [1e-3, 1e-5, 1e-7]
    out = []
    for tol in tols:
        out.append(("implicit", "tol", tol, dict(method="implicit", rtol=tol, atol=tol * P_SCALE)))
    for st in steps_be:
        out.append(("implicit_fixed", "step", st, dict(method="implicit", step=st)))
    for m in ("Radau", "BDF", "LSODA"):
        for tol in tols:
            out.append((m, "tol", tol, dict(method=m, rtol=tol, atol=tol * P_SCALE)))
    for tol in rk:
        out.append(("RK45", "tol", tol, dict(method="RK45", rtol=tol, atol=tol * P_SCALE)))
    for st in steps_ee:
        out.append(("explicit_euler", "step", st, dict(method="explicit_euler", step=st)))
    return out


def reversals(traj, threshold=1.0):
    """Direction reversals per channel: sign changes of the 10 ms increments larger than threshold."""
    out = []
    for x in traj.T:
        d = np.diff(x)
        d = d[np.abs(d) > threshold]
        out.append(int(np.count_nonzero(np.sign(d[1:]) != np.sign(d[:-1]))))
    return np.array(out)


def run_case(name, case, quick, repeats, log):
    reference = REFERENCE_QUICK if quick else REFERENCE
    ref, ref_wall, ref_steps, status, msg = simulate(case, **reference)
    if status != "ok":
        raise SystemExit(f"reference failed on case {name}: {msg}")
    ref_rev = reversals(ref)
    runs = []
    slow_budget = 0.3 if quick else 20.0
    for label, pname, pval, kw in sweeps(quick):
        budget = slow_budget if label in ("RK45", "explicit_euler") else (5.0 if quick else 60.0)
        best = None
        for _ in range(repeats):
            res = simulate(case, budget=budget, **kw)
            if best is None or res[1] < best[1]:
                best = res
            if res[3] != "ok":
                break
        out, wall, steps, status, msg = best
        row = dict(method=label, parameter=pname, value=pval, time_s=wall, steps=steps, status=status)
        if status == "ok":
            err = np.abs(out - ref)
            row["max_error_pa"] = float(err.max())
            row["rms_error_pa"] = float(np.sqrt(np.mean(err ** 2)))
            extra = reversals(out) - ref_rev
            row["extra_reversals"] = int(extra.max())
            row["oscillating"] = bool(extra.max() > 2)  # ringing the reference does not have
        else:
            row["message"] = msg
        runs.append(row)
        log(f"  {name:17s} {label:15s} {pname}={pval:<8g} {status:8s} t={wall * 1e3:9.1f} ms "
            + (f"err={row['max_error_pa']:.3g} Pa steps={steps}" + (" OSCILLATING" if row["oscillating"] else "")
               if status == "ok" else msg[:70]))
    summary = {}
    for label in dict.fromkeys(r["method"] for r in runs):
        ok = [r for r in runs if r["method"] == label and r["status"] == "ok"]
        summary[label] = {f"{th:g}": (min((r["time_s"] for r in ok if r["max_error_pa"] <= th), default=None))
                          for th in THRESHOLDS}
    return dict(description=case["description"], duration_s=case["duration"], publish_step_s=DT,
                reference=dict(reference, time_s=ref_wall, steps=ref_steps),
                runs=runs, time_to_error_s=summary)


def realtime_factor(method_kw, sim_seconds):
    """Simulated seconds per wall second: default board, advance(0.01), commands every 0.25 s."""
    cfg = PneumaticConfig()
    sim = PneumaticSim(cfg, seed=0, **method_kw)
    names = sim.fiber_names
    n = int(round(sim_seconds / DT))
    t0 = time.perf_counter()
    for k in range(n):
        if k % 25 == 0:
            phase = k // 25
            sim.command(fibers_jammed={nm: bool((j + phase) % 3 == 0) for j, nm in enumerate(names)},
                        chamber_setpoints={"seg0": 5e3 * (phase % 4)})
        sim.advance(DT)
        sim.read()
    return sim_seconds / (time.perf_counter() - t0)


# ----------------------------------------------------------------------------- output

def plot(results, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = results["cases"]
    fig, axes = plt.subplots(1, len(cases), figsize=(5.2 * len(cases), 4.4), squeeze=False)
    styles = {"implicit": ("C0", "o"), "implicit_fixed": ("C0", "s"), "Radau": ("C1", "^"),
              "BDF": ("C2", "v"), "LSODA": ("C3", "D"), "RK45": ("C4", "P"), "explicit_euler": ("C5", "X")}
    for ax, (name, case) in zip(axes[0], cases.items()):
        ok_err = [r["max_error_pa"] for r in case["runs"] if r["status"] == "ok"]
        top = max(ok_err) * 3 if ok_err else 1e4
        for label in dict.fromkeys(r["method"] for r in case["runs"]):
            color, marker = styles.get(label, ("k", "."))
            rows = [r for r in case["runs"] if r["method"] == label]
            ok = [r for r in rows if r["status"] == "ok"]
            if ok:
                ax.plot([r["time_s"] for r in ok], [max(r["max_error_pa"], 1e-6) for r in ok],
                        color=color, marker=marker, ls="--" if label == "implicit_fixed" else "-",
                        label=label)
                osc = [r for r in ok if r["oscillating"]]
                if osc:
                    ax.scatter([r["time_s"] for r in osc], [r["max_error_pa"] for r in osc], s=160,
                               facecolors="none", edgecolors="k", lw=1.2, zorder=5)
            bad = [r for r in rows if r["status"] != "ok"]
            if bad:
                ax.scatter([r["time_s"] for r in bad], [top] * len(bad), color=color, marker="x", s=60,
                           label=f"{label}: unstable/budget" if not ok else None)
        ax.axhline(top, color="0.7", lw=0.8)
        ax.text(0.02, 0.97, "x on the grey line: unstable or over budget; ring: oscillating",
                transform=ax.transAxes,
                fontsize=7, va="top", color="0.4")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time of the run (s)")
        ax.set_ylabel("max error vs reference (Pa)")
        ax.set_title(f"{name} ({case['duration_s']:g} s simulated)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, loc="lower left")
    fig.suptitle(f"pneumatics work-precision; real-time factor (default board, 100 Hz): "
                 f"{results['realtime_factor']:.0f}x")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="short sweep, < 10 s")
    ap.add_argument("--json", metavar="PATH", help="write the results as JSON")
    ap.add_argument("--plot", metavar="PATH", help="write the work-precision plot (PNG)")
    args = ap.parse_args(argv)

    import scipy

    t_start = time.perf_counter()
    log = lambda s: print(s, flush=True)  # noqa: E731
    repeats = 1 if args.quick else 3
    results = dict(quick=args.quick, python=platform.python_version(), numpy=np.__version__,
                   scipy=scipy.__version__, tolerance_convention=f"rtol = tol, atol = tol * {P_SCALE:g} Pa",
                   error_metric="max over publish instants (10 ms) and channels of |p - p_ref| (Pa)",
                   cases={})
    for name, case in make_cases(args.quick).items():
        results["cases"][name] = run_case(name, case, args.quick, repeats, log)
    rt_seconds = 3.0 if args.quick else 60.0
    by_method = {}
    default_method = PneumaticSim(PneumaticConfig()).method
    for label, kw in [(f"default ({default_method})", {}), ("implicit", dict(method="implicit")),
                      ("implicit_fixed_0.01", dict(method="implicit", step=0.01)),
                      ("BDF", dict(method="BDF")), ("Radau", dict(method="Radau"))]:
        if args.quick and label not in (f"default ({default_method})", "implicit"):
            continue
        by_method[label] = realtime_factor(kw, rt_seconds)
        log(f"  real-time factor {label:20s} {by_method[label]:8.1f}x")
    results["realtime_factor"] = by_method[f"default ({default_method})"]
    results["default_method"] = default_method
    results["realtime_factor_by_method"] = by_method
    results["realtime_setup"] = (f"default PneumaticConfig (1 chamber, 8 fibers), default method and "
                                 f"tolerances, advance(0.01) + read() for {rt_seconds:g} simulated s, "
                                 f"commands every 0.25 s")
    results["wall_time_s"] = time.perf_counter() - t_start

    log("\ntime (s) to reach a max error of ... Pa (None: not reached / unstable):")
    for name, case in results["cases"].items():
        log(f"  {name}")
        for label, row in case["time_to_error_s"].items():
            cells = "  ".join(f"{th}: {'-' if v is None else f'{v:.3f}'}" for th, v in row.items())
            log(f"    {label:15s} {cells}")
    log(f"real-time factor (default): {results['realtime_factor']:.1f}x; bench wall time "
        f"{results['wall_time_s']:.1f} s")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(results, indent=2))
    if args.plot:
        Path(args.plot).parent.mkdir(parents=True, exist_ok=True)
        plot(results, args.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
