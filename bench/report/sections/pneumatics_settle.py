"""Subsection of section 2: chamber settle times with pattern-aware volumes vs the old pattern-blind
ones, in the same run (bench/bench_settle.py)."""

from __future__ import annotations

from ..markdown import M, Report, fnum, fx

PARENT = "pneumatics"
ORDER = 1
KEY = "settle"
SCRIPT = "bench_settle.py"

AWARE, BLIND = "pattern-aware", "pattern-blind (before)"


def _ms(x):
    return None if x is None else 1e3 * x


def render(rep: Report, data: dict, ctx: dict) -> None:
    rep.add("### Chamber settle times: volume that follows the pattern vs the old pattern-blind volume", "")
    rep.add("Source: `bench/bench_settle.py`. The omni board as `board:=sim` builds it (chamber volume pi R^2 s "
            "with the arc length s of the pattern its fiber valves make) against the same chamber with a "
            "pattern-blind volume (volume following the free stretch whatever the fibers do), same run. "
            "Fibers switched, 0.5 s to evacuate, then 0 -> 10 kPa; time from the command (4 ms valve delay "
            "included) until the pressure stays within 100 Pa / 10 Pa, 1 ms steps, no sensor noise.", "")
    rows = []
    for r in data.get("rows", []):
        a, b = r.get(AWARE, {}), r.get(BLIND, {})
        k = f"pneumatics.settle.{r.get('pattern', '').replace(' ', '_')}"
        a100, b100 = _ms(a.get("within_100_pa_s")), _ms(b.get("within_100_pa_s"))
        rows.append([r.get("pattern"), M(k + ".aware_100", a100, "ms"), fnum(_ms(a.get("within_10_pa_s"))),
                     fnum(b100), fnum(_ms(b.get("within_10_pa_s"))),
                     fx(b100 / a100) if a100 and b100 else "n/a"])
    rep.table(["pattern", "pattern-aware: within 100 Pa, ms", "within 10 Pa, ms", "pattern-blind (before): 100 Pa, ms",
               "10 Pa, ms", "before / now (100 Pa)"], rows)
