"""Subsection of section 4: the loop closed on the model or on the measured tip, over plants that differ
from the model (bench/bench_tip_feedback.py)."""

from __future__ import annotations

from ..markdown import M, Report, fnum, image

PARENT = "ros"
ORDER = 4
KEY = "tip_feedback"
SCRIPT = "bench_tip_feedback.py"


def _key(r: dict) -> str:
    return (f"ros.tip_feedback.{r.get('mismatch', '').replace(' ', '_').replace('%', 'pc')}."
            f"{r.get('tip_feedback')}")


def render(rep: Report, data: dict, ctx: dict) -> None:
    c = data.get("config", {})
    rep.add("### Tip feedback: measured tip error and time to reach, plants that differ from the model", "")
    rep.add("Source: `bench/bench_tip_feedback.py`. One arm stack as processes (board:=sim), shipped defaults "
            "except what each row sets at run time: the simulated actuator's `sim.plant.ogden_unit` and "
            "`sim.plant.fiber_radius` (the mismatch; the scene has the unit x1 and 12.5 mm fibers) and the planner's "
            f"`tip_feedback`. {c.get('targets_per_row')} pose goal(s) per row through `reach_target`, each the "
            "plant's own tip for a static pattern (reachable by the true actuator), each from the vented board. "
            f"Measured tip error: the mean of {c.get('tip_samples')} tip_pose_measured samples after the result "
            "(noise 0.2 mm each) against the target; time: goal sent -> result.", "")
    rows = []
    for r in data.get("rows", []):
        k = _key(r)
        rows.append([r.get("mismatch"), r.get("tip_feedback"),
                     M(f"{k}.error_mm_median", r.get("error_mm_median"), "mm"), fnum(r.get("error_mm_max")),
                     M(f"{k}.time_s_median", r.get("time_s_median"), "s"),
                     f"{r.get('reached')}/{len(r.get('goals', []))}"])
    rep.table(["plant mismatch", "tip_feedback", "measured tip error median mm", "max mm", "time to result s median",
               "goals reached"], rows)
    rep.add("With `tip_feedback model` the planner judges the model's pose from the measured pressures, so it "
            "reports REACHED while the true tip is as far off as the mismatch moves it; with `measured` the trims "
            "and re-plans act on the measured tip.", "")
    image(rep, ctx.get("plot"), "tip feedback")


def headline_clause(data: dict) -> str:
    rows = data.get("rows", [])
    worst = max((r for r in rows if r.get("tip_feedback") == "model"), key=lambda r: r.get("error_mm_max") or 0.0,
                default=None)
    if worst is None:
        return ""
    same = next((r for r in rows if r.get("tip_feedback") == "measured" and r.get("mismatch") == worst.get("mismatch")),
                None)
    if same is None:
        return ""
    return (f"; plant {worst.get('mismatch')}: measured tip {fnum(worst.get('error_mm_max'))} mm off with tip_feedback "
            f"model, {fnum(same.get('error_mm_max'))} mm with measured")
