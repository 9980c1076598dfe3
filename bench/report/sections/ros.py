"""Section 4 of the benchmark report: End to end over ROS 2 (bench/bench_ros.py)."""

from __future__ import annotations

from pathlib import Path

from ..markdown import isnum, M, Report, fnum, fx, image, plt_agg, q

NUMBER = 4
NAME = "ros"
TITLE = "End to end over ROS 2"
SCRIPT = "bench_ros.py"
HEADLINE_LABEL = "ROS 2 end to end"


def render(rep: Report, data: dict, ctx: dict) -> None:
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
    lm, fm = pl.get("latency_ms", {}), fl.get("latency_ms", {})
    if isnum(lm.get("median")) and isnum(fm.get("median")):
        rep.add(f"Planner median against 3 x half the bare round trip of this run: {fnum(lm['median'])} ms vs "
                f"{fnum(1.5 * fm['median'])} ms (the goal: <= 1 ms and <= this).", "")
    f = pl.get("flood")
    if f:
        rep.add(f"Flood (targets at {fnum(f.get('rate_asked_hz'))}/s for {fnum(f.get('duration_s'))} s, regardless of "
                f"answers): {f.get('sent')} sent, "
                f"{rep.figure(M('ros.flood.planned_rate_hz', f.get('planned_rate_hz'), '/s'))} "
                f"planned ({f.get('planned')}), {f.get('dropped')} dropped by the planner (the newest waiting target "
                f"wins; counted in Plan.targets_dropped), {f.get('unaccounted')} lost before it (DDS queues); the last "
                f"target answered {fnum(f.get('last_answer_after_last_target_ms'))} ms after it was sent.", "")
    image(rep, ctx.get("plot"), "ROS 2 round-trip latency distributions")


def plot(data: dict, path: Path) -> None:
    import numpy as np

    plt = plt_agg()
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


def headline(d: dict) -> str:
    fl, pl, ra = d["floor"], d["planner"], d["ratios"]
    return (f"target → valve command across processes {fnum(pl['latency_ms']['median'])} ms median, "
            f"p99 {fnum(pl['latency_ms']['p99'])} ms (bare rclpy round trip {fnum(fl['latency_ms']['median'])} ms, "
            f"{fx(ra['latency_median_planner_over_floor'])}); sustained {fnum(pl['sustained']['rate_hz'])} "
            f"targets/s (echo {fnum(fl['sustained']['rate_hz'])}/s)")
