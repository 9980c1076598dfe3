#!/usr/bin/env python3
"""`make bench`: run every benchmark on this machine and write the report.

Runs, one after the other (never in parallel: they would disturb each other's timings), each
benchmark as its own process -- bench_planner.py, bench_pneumatics.py, bench_model.py,
bench_ros.py, stability.py, each with ``--json`` (and ``--plot`` where it has one) -- collects
their JSON and writes

    <out>/benchmarks.md            the report: machine, headline figures, sections 1-5
    <out>/benchmarks.json          every figure of this run (+ the sub-benchmarks' raw JSON)
    <out>/benchmarks_headline.md   the headline block alone, with date and machine (README)
    <out>/img/bench_*.png          the plots, linked from the report by relative paths

Every figure comes from this run, on this machine. Ratios against baselines measured in the
same run stand next to the absolute times (a shared machine is noisy; ratios much less so).
If <out>/benchmarks.json exists it is read first and every figure gets a "previous run" column:
the old value and new/old. A sub-benchmark that fails, times out or writes no JSON is shown as
failed in its section with its error; the report is still written, and the exit status is 1 at
the end so that `make bench` signals it.

    python bench/run_all.py [--quick] [--out DIR] [--parts planner,pneumatics,model,ros,stability]
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import platform
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BENCH = REPO / "bench"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@dataclass(frozen=True)
class Part:
    name: str
    section: int
    title: str
    script: str


PARTS = [
    Part("planner", 1, "Planner work-precision", "bench_planner.py"),
    Part("pneumatics", 2, "Simulation work-precision", "bench_pneumatics.py"),
    Part("model", 3, "Model throughput", "bench_model.py"),
    Part("ros", 4, "End to end over ROS 2", "bench_ros.py"),
    Part("stability", 5, "Stability table", "stability.py"),
]


# ============================================================================ running
def ros_domain(env: dict):
    """Localhost discovery and a free domain id for the whole run (rmw_test_fixture's isolation),
    else the inherited one, else one from the process id; never the default 0."""
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    inherited = os.environ.get("ROS_DOMAIN_ID", "")
    release = None
    try:
        from rmw_test_fixture_implementation import rmw_test_isolation_start, rmw_test_isolation_stop

        os.environ.pop("ROS_DOMAIN_ID", None)
        rmw_test_isolation_start()
        release = rmw_test_isolation_stop
    except Exception:
        pass
    domain = os.environ.get("ROS_DOMAIN_ID", "")
    if domain in ("", "0"):
        domain = inherited if inherited not in ("", "0") else str(10 + os.getpid() % 90)
    os.environ["ROS_DOMAIN_ID"] = domain
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = domain
    return domain, release


def has_option(script: Path, option: str) -> bool:
    try:
        return f'"{option}"' in script.read_text() or f"'{option}'" in script.read_text()
    except OSError:
        return False


def run_part(part: Part, quick: bool, tmp: Path, env: dict, timeout: float, log=print) -> dict:
    """Run one sub-benchmark as a process; never raises."""
    script = BENCH / part.script
    js, png = tmp / f"{part.name}.json", tmp / f"{part.name}.png"
    res = {"status": "failed", "script": f"bench/{part.script}", "rc": None, "wall_s": None, "error": None}
    if not script.is_file():
        res["error"] = f"bench/{part.script} does not exist"
        return res
    cmd = [sys.executable, str(script), "--json", str(js)]
    if has_option(script, "--plot"):
        cmd += ["--plot", str(png)]
    if quick:
        cmd.append("--quick")
    res["command"] = " ".join(["python", f"bench/{part.script}"] + [
        a if not a.startswith(str(tmp)) else Path(a).name for a in cmd[2:]])
    out_path, err_path = tmp / f"{part.name}.stdout", tmp / f"{part.name}.stderr"
    log(f"[run_all] {part.name}: {res['command']}", flush=True)
    t0 = time.perf_counter()
    with open(out_path, "wb") as out, open(err_path, "wb") as err:
        proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=out, stderr=err, stdin=subprocess.DEVNULL,
                                start_new_session=True)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            res["error"] = f"timed out after {timeout:g} s"
        finally:
            if proc.poll() is None:   # SIGINT first (bench_ros stops its nodes), then SIGKILL
                try:
                    os.killpg(proc.pid, signal.SIGINT)
                    proc.wait(15)
                except (subprocess.TimeoutExpired, ProcessLookupError):
                    pass
                if proc.poll() is None:
                    try:
                        os.killpg(proc.pid, signal.SIGKILL)
                    except ProcessLookupError:
                        pass
                    proc.wait(10)
    res["wall_s"] = time.perf_counter() - t0
    res["rc"] = proc.returncode
    stdout = out_path.read_text(errors="replace")
    stderr = err_path.read_text(errors="replace")
    res["stdout_tail"] = stdout[-3000:]
    res["stderr_tail"] = stderr[-3000:]
    data = None
    if js.is_file():
        try:
            data = json.loads(js.read_text())
        except ValueError as exc:
            res["error"] = res["error"] or f"invalid JSON: {exc}"
    res["data"] = data
    if res["error"] is None:
        if proc.returncode != 0:
            detail = (data or {}).get("error") if isinstance(data, dict) else None
            last = [ln for ln in stderr.strip().splitlines() if ln.strip()][-1:] or ["(no stderr)"]
            res["error"] = f"exit status {proc.returncode}: {detail or last[0]}"
        elif data is None:
            res["error"] = "no JSON written"
    if res["error"] is None:
        res["status"] = "ok"
    res["plot_tmp"] = str(png) if png.is_file() and png.read_bytes()[:8] == PNG_MAGIC else None
    log(f"[run_all] {part.name}: {res['status']} in {res['wall_s']:.1f} s"
        + (f" ({res['error']})" if res["error"] else ""), flush=True)
    return res


# ============================================================================ machine
def machine_info() -> dict:
    import numpy
    import scipy

    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith(("model name", "hardware", "processor\t: ")) and ":" in line:
                value = line.split(":", 1)[1].strip()
                if value and not value.isdigit():
                    cpu = value
                    break
    except OSError:
        cpu = platform.processor() or "unknown"
    try:
        import matplotlib

        mpl = matplotlib.__version__
    except Exception:
        mpl = None
    try:
        affinity = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        affinity = None
    git = {}
    try:
        git["commit"] = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True,
                                       text=True, timeout=10).stdout.strip() or None
        st = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=REPO,
                            capture_output=True, text=True, timeout=10).stdout
        git["modified_files"] = len([ln for ln in st.splitlines() if ln.strip()])
    except Exception:
        pass
    return {"name": platform.node(), "cpu": cpu, "cores": os.cpu_count(), "cores_usable": affinity,
            "arch": platform.machine(), "platform": platform.platform(), "python": platform.python_version(),
            "numpy": numpy.__version__, "scipy": scipy.__version__, "matplotlib": mpl,
            "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE"),
            "rmw": os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp"), "git": git}


def loadavg():
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None


# ============================================================================ formatting
def isnum(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def fnum(v) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float) and math.isinf(v):
        return "∞" if v > 0 else "−∞"
    if not isinstance(v, (int, float)):
        return str(v)
    if v == 0:
        return "0"
    a = abs(v)
    if isinstance(v, int) and a < 1e10:
        return f"{v:,d}"
    if 1000 <= a < 1e10:
        return f"{v:,.0f}"
    return f"{v:.3g}"


def fx(r) -> str:
    """A ratio, as ×r."""
    return f"×{fnum(r)}" if isnum(r) else "–"


def esc(s) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ")


class M:
    """A measured figure in a table: registered in the run's metrics, compared with the previous run."""

    def __init__(self, key: str, value, unit: str = "", text: str | None = None):
        self.key, self.value, self.unit = key, value, unit
        self.text = text if text is not None else fnum(value)


class Report:
    def __init__(self, prev_metrics: dict | None):
        self.prev = prev_metrics
        self.metrics: dict = {}
        self.lines: list[str] = []

    def add(self, *lines: str) -> None:
        self.lines.extend(lines)

    def _prev_cell(self, m: M) -> str:
        old = (self.prev or {}).get(m.key, {})
        old = old.get("value") if isinstance(old, dict) else None
        if old is None:
            return "–"
        if isnum(old) and isnum(m.value) and old != 0:
            return f"{fnum(old)} (×{m.value / old:.3g})"
        return fnum(old)

    def table(self, headers: list[str], rows: list[list]) -> None:
        metric_cols = {j for j in range(len(headers)) if any(j < len(r) and isinstance(r[j], M) for r in rows)}
        show_prev = self.prev is not None
        hdr = []
        for j, h in enumerate(headers):
            hdr.append(h)
            if show_prev and j in metric_cols:
                hdr.append(f"previous run: {h} (new/old)")
        self.add("| " + " | ".join(esc(h) for h in hdr) + " |", "|" + "---|" * len(hdr))
        for r in rows:
            cells = []
            for j in range(len(headers)):
                c = r[j] if j < len(r) else ""
                if isinstance(c, M):
                    if c.value is not None and not (isinstance(c.value, float) and math.isnan(c.value)):
                        self.metrics[c.key] = {"value": c.value, "unit": c.unit}
                    cells.append(esc(c.text))
                    if show_prev:
                        cells.append(esc(self._prev_cell(c)))
                else:
                    cells.append(esc(fnum(c) if isinstance(c, (int, float)) else c))
                    if show_prev and j in metric_cols:
                        cells.append("")
            self.add("| " + " | ".join(cells) + " |")
        self.add("")


def q(d, *path, default=None):
    """Nested get that never raises."""
    for k in path:
        if isinstance(d, dict) and k in d:
            d = d[k]
        elif isinstance(d, list) and isinstance(k, int) and -len(d) <= k < len(d):
            d = d[k]
        else:
            return default
    return d


def setting_text(s) -> str:
    return ", ".join(f"{k}={v}" for k, v in s.items()) if isinstance(s, dict) else str(s)


def image(rep: Report, rel: str | None, alt: str) -> None:
    if rel:
        rep.add(f"![{alt}]({rel})", "")


# ============================================================================ section 1: planner
def section_planner(rep: Report, data: dict, ctx: dict) -> None:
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


# ============================================================================ section 2: pneumatics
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


def section_pneumatics(rep: Report, data: dict, ctx: dict) -> None:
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


# ============================================================================ section 3: model
def _find(data: dict, pattern: str):
    for k in sorted(data):
        if re.fullmatch(pattern, k):
            return k, q(data, k, "value")
    return None, None


def section_model(rep: Report, data: dict, ctx: dict) -> None:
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
              [[k, M("model." + re.sub(r"_(\d{4,})", "_N", k) + ".value", q(data, k, "value"), q(data, k, "unit", default="")),
                q(data, k, "unit", default="")] for k in sorted(data) if isinstance(data[k], dict)])
    rep.add("</details>", "")
    image(rep, ctx.get("plot"), "model throughput: evaluations per second")


def plot_model(data: dict, path: Path) -> None:
    plt = _plt()
    items = [(k, q(data, k, "value")) for k in sorted(data)
             if isinstance(data[k], dict) and str(q(data, k, "unit", default="")).endswith("/s")
             and isnum(q(data, k, "value"))]
    _log_barh(plt, path, [k for k, _ in items], [val for _, val in items], "C0", 0.35, 1.2,
              "evaluations per second (log, wall clock)", "jam_model throughput (bench_model.py)")


# ============================================================================ section 4: ROS
def section_ros(rep: Report, data: dict, ctx: dict) -> None:
    c = data.get("config", {})
    rep.add(f"Source: `bench/bench_ros.py`. The planner (`jam_controller planner`, {c.get('scene')}, "
            f"dry_run false) and a bare rclpy echo node (`bench/ros_echo.py`) run as separate processes; "
            f"this process publishes one target at a time and times the answer ({c.get('n')} measured after "
            f"{c.get('warmup')} warm-up). Sustained: {fnum(c.get('duration_s'))} s back to back with at most "
            f"{c.get('window')} unanswered. {c.get('rmw')}, ROS_DOMAIN_ID {c.get('ros_domain_id')}, discovery "
            f"{c.get('discovery_range')}.", "")
    fl, pl = data.get("floor", {}), data.get("planner", {})
    rows = []
    for name, key, r, what in (("floor: bare rclpy echo round trip", "floor", fl, "Vector3Stamped -> same back"),
                               ("planner: target -> valve command", "planner", pl,
                                "Vector3Stamped on /jam/target_direction -> ValveCommand")):
        lm = r.get("latency_ms", {})
        su = r.get("sustained", {})
        rows.append([name, what, M(f"ros.{key}.latency_median_ms", lm.get("median"), "ms"), fnum(lm.get("p90")),
                     M(f"ros.{key}.latency_p99_ms", lm.get("p99"), "ms"), fnum(lm.get("max")),
                     lm.get("lost"), M(f"ros.{key}.rate_hz", su.get("rate_hz"), "/s")])
    ra = data.get("ratios", {})
    ratio = lambda k: M(f"ros.ratio.{k}", ra.get(k), "x", fx(ra.get(k)))   # noqa: E731
    rows.append(["planner / floor", "", ratio("latency_median_planner_over_floor"), "",
                 ratio("latency_p99_planner_over_floor"), "", "", ratio("rate_planner_over_floor")])
    rep.table(["measurement", "messages", "median ms", "p90 ms", "p99 ms", "max ms", "lost", "sustained per s"], rows)
    st = pl.get("solve_time_ms", {})
    ov = data.get("overhead_ms", {})
    rep.add(f"Planner solve time reported in the plans (`Plan.solve_time`): median {fnum(st.get('median'))} ms, "
            f"p99 {fnum(st.get('p99'))} ms; end-to-end median minus solve median: "
            f"{fnum(ov.get('planner_median_minus_solve_median'))} ms; minus the echo floor: "
            f"{fnum(ov.get('planner_minus_floor_median'))} ms. Plan statuses: {pl.get('statuses')}. "
            f"Sustained: {q(pl, 'sustained', 'sent')} targets sent, {q(pl, 'sustained', 'answered_total')} plans "
            f"received, {q(pl, 'sustained', 'lost')} lost.", "")
    image(rep, ctx.get("plot"), "ROS 2 round-trip latency distributions")


def plot_ros(data: dict, path: Path) -> None:
    import numpy as np

    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for key, label in (("floor", "bare rclpy echo (floor)"), ("planner", "planner: target -> valve command")):
        s = np.sort(np.asarray(q(data, key, "latency_samples_ms", default=[]), dtype=float))
        if s.size:
            ax.step(s, np.arange(1, s.size + 1) / s.size, where="post", label=f"{label}, median {np.median(s):.3g} ms")
    ax.set_xscale("log")
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    ax.xaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("round-trip latency (ms, log)")
    ax.set_ylabel("fraction of messages")
    ax.set_title("ROS 2 across processes: latency CDF")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ============================================================================ section 5: stability
def section_stability(rep: Report, data: dict, ctx: dict) -> None:
    rep.add("Source: `bench/stability.py`: each case's worst error recomputed with the library against an "
            f"independent reference ({data.get('reference_note', '')}); the bound is the one the test applies.", "")
    rows = []
    for r in data.get("rows", []):
        tests = "<br>".join(f"`{t}`" + (" **(missing)**" if t in r.get("tests_missing", []) else "")
                            for t in r.get("tests", []))
        within = {True: "yes", False: "**NO**", None: "–"}.get(r.get("within"), str(r.get("within")))
        worst = (M(f"stability.{r.get('name')}.worst", r.get("worst"), r.get("unit", ""))
                 if r.get("status") == "ok" else f"**error**: {r.get('error')}")
        note = "; ".join(x for x in (r.get("at"), r.get("note")) if x)
        rows.append([r.get("name"), r.get("quantity"), worst, r.get("unit", ""), r.get("bound_text", ""), within,
                     tests, note])
    rep.table(["case", "quantity checked", "worst seen", "unit", "test's bound", "within", "checked by", "where / note"],
              rows)
    image(rep, ctx.get("plot"), "stability: worst error relative to the test's bound")


def plot_stability(data: dict, path: Path) -> None:
    plt = _plt()
    rows = [r for r in data.get("rows", []) if r.get("status") == "ok" and isnum(r.get("worst"))
            and isnum(r.get("bound")) and r.get("bound")]
    vals = [max(r["worst"] / r["bound"], 1e-18) for r in rows]
    _log_barh(plt, path, [r["name"] for r in rows], vals, ["C3" if v > 1 else "C2" for v in vals], 0.32, 1.4,
              "worst error / test's bound (log; < 1 is within; zero errors shown at 1e-18)",
              "stability cases (bench/stability.py)", vline=1.0)


def _log_barh(plt, path: Path, labels, values, color, row_height: float, pad: float, xlabel: str, title: str,
              vline: float | None = None) -> None:
    """A horizontal bar chart on a log x axis, one bar a row, saved to ``path``."""
    fig, ax = plt.subplots(figsize=(8, row_height * len(labels) + pad))
    ax.barh(labels, values, color=color)
    if vline is not None:
        ax.axvline(vline, color="k", lw=0.8)
    ax.set_xscale("log")
    ax.set_xlabel(xlabel)
    ax.set_title(title)
    ax.grid(True, axis="x", which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


RENDER = {"planner": section_planner, "pneumatics": section_pneumatics, "model": section_model,
          "ros": section_ros, "stability": section_stability}
OWN_PLOTS = {"model": plot_model, "ros": plot_ros, "stability": plot_stability}


# ============================================================================ headline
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


def headline(parts: dict) -> list[str]:
    out = []

    def data(name):
        p = parts.get(name, {})
        return p.get("data") if p.get("status") == "ok" else None

    def guard(label, fn):
        try:
            d = data(label[1])
            out.append(f"- **{label[0]}**: " + (fn(d) if d is not None else "not available (the benchmark failed "
                                                  "or was not run)"))
        except Exception as exc:  # a missing field must not stop the report
            out.append(f"- **{label[0]}**: not available ({type(exc).__name__}: {exc})")

    def planner(d):
        di, re_ = d["direction"], d["pose"]["reachable"]
        return (f"direction target (omni, 8 fibers) solved in {fnum(di['median_ms'])} ms median "
                f"(p99 {fnum(di['p99_ms'])} ms); pose target (arm, 2 × 4 fibers, reachable) in "
                f"{fnum(re_['median_ms'])} ms median, p90 error {fnum(re_['position_error_m']['p90'])} m, "
                f"{fx(re_['vs_exhaustive']['speed_ratio_median'])} faster than the exhaustive search "
                f"({fnum(re_['vs_exhaustive']['exhaustive_median_ms'])} ms)" + _direction_headline(d))

    def pneu(d):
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

    def model(d):
        k16, v16 = _find(d, r"fk_batched_\d+x2_samples16")
        k0, v0 = _find(d, r"fk_batched_\d+x2_samples0")
        kj, vj = _find(d, r"jammed_stiffness_vector_\d+")
        return (f"forward kinematics {fnum(q(d, 'fk_single_2seg_median', 'value'))} µs per 2-segment chain, "
                f"batched {fnum(v16)} segment evaluations/s with centreline "
                f"({fx(q(d, 'fk_batched_speedup_vs_naive', 'value'))} vs a per-segment loop)"
                + (f", {fnum(v0)}/s tips only" if v0 else "")
                + f"; fiber stiffness {fnum(q(d, 'fiber_stiffness_single_rate', 'value'))}/s single, "
                  f"{fnum(vj)}/s vectorized")

    def ros(d):
        fl, pl, ra = d["floor"], d["planner"], d["ratios"]
        return (f"target → valve command across processes {fnum(pl['latency_ms']['median'])} ms median, "
                f"p99 {fnum(pl['latency_ms']['p99'])} ms (bare rclpy round trip {fnum(fl['latency_ms']['median'])} ms, "
                f"{fx(ra['latency_median_planner_over_floor'])}); sustained {fnum(pl['sustained']['rate_hz'])} "
                f"targets/s (echo {fnum(fl['sustained']['rate_hz'])}/s)")

    def stab(d):
        rows = d["rows"]
        ok = sum(r.get("within") is True for r in rows)
        bad = [r["name"] for r in rows if r.get("within") is False]
        err = [r["name"] for r in rows if r.get("status") != "ok"]
        return (f"{len(rows)} stiff/extreme cases recomputed, {ok} within the tests' bounds"
                + (f", OUTSIDE: {', '.join(bad)}" if bad else "") + (f", errors: {', '.join(err)}" if err else "")
                + ", the rest have no numeric bound")

    guard(("Planner", "planner"), planner)
    guard(("Simulation", "pneumatics"), pneu)
    guard(("Model", "model"), model)
    guard(("ROS 2 end to end", "ros"), ros)
    guard(("Stability", "stability"), stab)
    return out


# ============================================================================ main
def machine_line(m: dict) -> str:
    return (f"`{m.get('name')}` ({m.get('cpu')}, {m.get('cores')} cores"
            + (f", {m.get('cores_usable')} usable" if m.get("cores_usable") not in (None, m.get("cores")) else "")
            + f", {m.get('arch')})")


def write_report(out: Path, results: dict, prev: dict | None, rendered: Report, head: list[str]) -> None:
    m = results["machine"]
    lines = ["# Benchmarks", "",
             f"Generated by `{results['command']}` on {results['date_utc']} on {machine_line(m)}"
             + (" in **quick mode** (small sizes: a smoke run, not figures to quote)" if results["quick"] else "")
             + ". Every figure below was measured in this run, on this machine.", "",
             "| machine | |", "|---|---|",
             f"| host (platform.node()) | `{esc(m.get('name'))}` |",
             f"| CPU | {esc(m.get('cpu'))} |",
             f"| cores | {m.get('cores')} (usable by this process: {m.get('cores_usable')}) |",
             f"| platform | {esc(m.get('platform'))} |",
             f"| Python / numpy / scipy / matplotlib | {m.get('python')} / {m.get('numpy')} / {m.get('scipy')} / "
             f"{m.get('matplotlib')} |",
             f"| OPENBLAS_CORETYPE | {m.get('OPENBLAS_CORETYPE') or 'not set'} |",
             f"| RMW / ROS_DOMAIN_ID | {m.get('rmw')} / {results.get('ros_domain_id')} (discovery LOCALHOST) |",
             f"| load average (1, 5, 15 min) at start / end | {results.get('load_start')} / {results.get('load_end')} |",
             f"| git | {q(m, 'git', 'commit')} ({q(m, 'git', 'modified_files')} tracked files modified) |",
             f"| total wall time | {fnum(results.get('total_wall_s'))} s |", ""]
    if prev is not None:
        pm = prev.get("machine", {})
        lines += [f"**Previous run** (read from the `benchmarks.json` this run replaced): {prev.get('date_utc')} on "
                  f"{machine_line(pm)}" + (" in quick mode" if prev.get("quick") else "")
                  + ". The columns \"previous run: … (new/old)\" show its value and the ratio new/old."
                  + (" **The two runs used different sizes (quick vs full)**: compare with care."
                     if bool(prev.get("quick")) != bool(results["quick"]) else "")
                  + (" **It was measured on another machine.**" if pm.get("name") != m.get("name") else ""), ""]
    lines += ["## Headline figures", "", *head, "",
              "Shared machines are noisy: each section gives ratios against baselines measured in the same run "
              "next to the absolute times.", ""]
    lines += ["| part | status | wall s | command |", "|---|---|---|---|"]
    for p in PARTS:
        r = results["parts"].get(p.name)
        if r is None:
            lines.append(f"| {p.section}. {p.name} | not run (--parts) | – | – |")
        else:
            st = "ok" if r["status"] == "ok" else f"**FAILED**: {esc(r.get('error'))}"
            lines.append(f"| {p.section}. {p.name} | {st} | {fnum(r.get('wall_s'))} | `{esc(r.get('command', ''))}` |")
    lines += [""] + rendered.lines
    (out / "benchmarks.md").write_text("\n".join(lines).rstrip() + "\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="small sizes, whole run < ~60 s (smoke run)")
    ap.add_argument("--out", type=Path, default=REPO / "docs", help="output directory (default: docs/)")
    ap.add_argument("--parts", default=",".join(p.name for p in PARTS),
                    help="comma-separated subset of " + ",".join(p.name for p in PARTS))
    ap.add_argument("--timeout", type=float, help="s per sub-benchmark (default 300 quick, 3600 full)")
    args = ap.parse_args(argv)
    wanted = [s.strip() for s in args.parts.split(",") if s.strip()]
    unknown = set(wanted) - {p.name for p in PARTS}
    if unknown:
        ap.error(f"unknown part(s) {sorted(unknown)}; known: {[p.name for p in PARTS]}")
    timeout = args.timeout or (300.0 if args.quick else 3600.0)
    out = args.out.resolve()
    img = out / "img"
    img.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()

    prev = None
    prev_path = out / "benchmarks.json"
    if prev_path.is_file():               # read before anything overwrites it
        try:
            prev = json.loads(prev_path.read_text())
            if not isinstance(prev, dict):
                prev = None
        except ValueError as exc:
            print(f"[run_all] ignoring an unreadable previous {prev_path}: {exc}", file=sys.stderr)

    env = dict(os.environ)
    env["PYTHONUNBUFFERED"] = "1"
    env["MPLBACKEND"] = "Agg"
    env["RCUTILS_LOGGING_BUFFERED_STREAM"] = "0"
    domain, release = ros_domain(env)
    cmd = "python bench/run_all.py" + (" --quick" if args.quick else "") + (
        f" --out {args.out}" if args.out.resolve() != (REPO / "docs").resolve() else "") + (
        f" --parts {args.parts}" if set(wanted) != {p.name for p in PARTS} else "")
    results = {"schema": 1, "command": cmd, "quick": args.quick,
               "date_utc": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
               "machine": machine_info(), "ros_domain_id": domain, "load_start": loadavg(), "parts": {}}
    failures = []
    tmp = Path(tempfile.mkdtemp(prefix="jam_bench_"))
    try:
        for p in PARTS:
            if p.name in wanted:
                results["parts"][p.name] = run_part(p, args.quick, tmp, env, timeout)
    finally:
        if release is not None:
            try:
                release()
            except Exception:
                pass
    results["load_end"] = loadavg()

    rendered = Report(q(prev, "metrics", default={}) if prev is not None else None)
    for p in PARTS:
        rendered.add(f"## {p.section}. {p.title}", "")
        r = results["parts"].get(p.name)
        if r is None:
            rendered.add(f"Not run in this invocation (`--parts {args.parts}`).", "")
            continue
        plot_dst = img / f"bench_{p.name}.png"
        ctx = {}
        if r["status"] != "ok":
            failures.append(p.name)
            if isinstance(r.get("data"), dict) and r["data"].get("ok") is False:
                r["data"] = {"error": r["data"].get("error"), "traceback": r["data"].get("traceback")}
            plot_dst.unlink(missing_ok=True)     # no stale figure beside a failed part
            rendered.add(f"**FAILED**: `{esc(r.get('command'))}`: {esc(r.get('error'))}", "")
            tail = (r.get("stderr_tail") or r.get("stdout_tail") or "").strip()
            if tail:
                rendered.add("```", tail[-2500:], "```", "")
            if not isinstance(r.get("data"), dict) or "error" in r["data"]:
                continue
            rendered.add("Partial results it wrote:", "")
        try:
            if r.get("plot_tmp"):
                shutil.copyfile(r["plot_tmp"], plot_dst)
                ctx["plot"] = f"img/{plot_dst.name}"
            elif p.name in OWN_PLOTS and r["status"] == "ok":
                OWN_PLOTS[p.name](r["data"], plot_dst)
                ctx["plot"] = f"img/{plot_dst.name}"
            else:
                plot_dst.unlink(missing_ok=True)
        except Exception as exc:
            failures.append(f"{p.name} (plot)")
            rendered.add(f"**Plot failed**: {esc(type(exc).__name__)}: {esc(exc)}", "")
        try:
            RENDER[p.name](rendered, r["data"], ctx)
        except Exception as exc:
            failures.append(f"{p.name} (report)")
            rendered.add(f"**Report section failed**: {esc(type(exc).__name__)}: {esc(exc)}", "",
                         "```", traceback.format_exc()[-2000:], "```", "")
        rendered.add(f"Wall time of this part: {fnum(r.get('wall_s'))} s.", "")

    head = headline(results["parts"])
    results["headline"] = head
    results["metrics"] = rendered.metrics
    results["previous_run"] = ({"date_utc": prev.get("date_utc"), "machine": q(prev, "machine", "name"),
                                "quick": prev.get("quick")} if prev is not None else None)
    results["failed"] = failures
    results["total_wall_s"] = time.perf_counter() - t_start
    for r in results["parts"].values():
        r.pop("plot_tmp", None)
    write_report(out, results, prev, rendered, head)
    m = results["machine"]
    (out / "benchmarks_headline.md").write_text(
        f"Headline benchmark figures, measured {results['date_utc']} on {machine_line(m)}"
        + (" (quick mode)" if args.quick else "") + f" by `{cmd}` (full report: `docs/benchmarks.md`):\n\n"
        + "\n".join(head) + "\n")
    (out / "benchmarks.json").write_text(json.dumps(results, indent=1, default=str))
    shutil.rmtree(tmp, ignore_errors=True)
    print(f"[run_all] wrote {out / 'benchmarks.md'} in {results['total_wall_s']:.1f} s"
          + (f"; FAILED: {', '.join(failures)}" if failures else ""))
    for line in head:
        print(line)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
