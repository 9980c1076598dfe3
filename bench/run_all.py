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
The report's sections live in bench/report/sections/, one module each, found by discovery
(adding a section, or a subsection run within a section's part, is adding one file there);
bench/report/runner.py runs the processes, bench/report/markdown.py formats.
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
import os
import shutil
import sys
import tempfile
import time
import traceback
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from report.markdown import Report, esc, fnum, q  # noqa: E402
from report.runner import REPO, Part, loadavg, machine_info, ros_domain, run_part  # noqa: E402
from report.sections import discover  # noqa: E402

SECTIONS, SUBSECTIONS = discover()
PARTS = [Part(s.NAME, s.NUMBER, s.TITLE, s.SCRIPT) for s in SECTIONS]
BY_NAME = {s.NAME: s for s in SECTIONS}


def run_with_subsections(part: Part, quick: bool, tmp: Path, env: dict, timeout: float) -> dict:
    """The part's own script, then each subsection's script; their JSON under data[KEY]."""
    res = run_part(part, quick, tmp, env, timeout)
    for sub in SUBSECTIONS.get(part.name, []):
        r = run_part(Part(f"{part.name}_{sub.KEY}", part.section, part.title, sub.SCRIPT), quick, tmp, env, timeout)
        res["wall_s"] = (res.get("wall_s") or 0.0) + (r.get("wall_s") or 0.0)
        res.setdefault("subsections", {})[sub.KEY] = {k: r.get(k) for k in ("status", "command", "error", "wall_s",
                                                                           "plot_tmp")}
        if isinstance(res.get("data"), dict):
            res["data"][sub.KEY] = r.get("data")
        if r["status"] != "ok" and res["status"] == "ok":
            res["status"], res["error"] = "failed", f"{sub.SCRIPT}: {r.get('error')}"
            res["stderr_tail"] = r.get("stderr_tail")
    return res


def render_subsections(rendered: Report, part_name: str, r: dict, img: Path, failures: list) -> None:
    for sub in SUBSECTIONS.get(part_name, []):
        info = q(r, "subsections", sub.KEY, default={}) or {}
        data = q(r, "data", sub.KEY)
        dst = img / f"bench_{part_name}_{sub.KEY}.png"
        ctx = {}
        if info.get("plot_tmp") and info.get("status") == "ok":
            shutil.copyfile(info["plot_tmp"], dst)
            ctx["plot"] = f"img/{dst.name}"
        else:
            dst.unlink(missing_ok=True)
        if not isinstance(data, dict):
            continue
        try:
            sub.render(rendered, data, ctx)
        except Exception as exc:
            failures.append(f"{part_name}.{sub.KEY} (report)")
            rendered.add(f"**Report section failed**: {esc(type(exc).__name__)}: {esc(exc)}", "",
                         "```", traceback.format_exc()[-2000:], "```", "")


def headline(parts: dict) -> list[str]:
    out = []
    for s in SECTIONS:
        p = parts.get(s.NAME, {})
        d = p.get("data") if p.get("status") == "ok" else None
        try:
            if d is None:
                text = "not available (the benchmark failed or was not run)"
            else:
                text = s.headline(d)
                for sub in SUBSECTIONS.get(s.NAME, []):
                    if hasattr(sub, "headline_clause") and isinstance(d.get(sub.KEY), dict):
                        text += sub.headline_clause(d[sub.KEY])
            out.append(f"- **{s.HEADLINE_LABEL}**: {text}")
        except Exception as exc:  # a missing field must not stop the report
            out.append(f"- **{s.HEADLINE_LABEL}**: not available ({type(exc).__name__}: {exc})")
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
             f"| load average (1, 5, 15 min) at start / end | {results.get('load_start')} / "
             f"{results.get('load_end')} |",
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
                results["parts"][p.name] = run_with_subsections(p, args.quick, tmp, env, timeout)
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
            elif hasattr(BY_NAME[p.name], "plot") and r["status"] == "ok":
                BY_NAME[p.name].plot(r["data"], plot_dst)
                ctx["plot"] = f"img/{plot_dst.name}"
            else:
                plot_dst.unlink(missing_ok=True)
        except Exception as exc:
            failures.append(f"{p.name} (plot)")
            rendered.add(f"**Plot failed**: {esc(type(exc).__name__)}: {esc(exc)}", "")
        try:
            BY_NAME[p.name].render(rendered, r["data"], ctx)
            render_subsections(rendered, p.name, r, img, failures)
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
        for s in (r.get("subsections") or {}).values():
            s.pop("plot_tmp", None)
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
