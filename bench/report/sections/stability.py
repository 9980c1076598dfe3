"""Section 5 of the benchmark report: Stability table (bench/stability.py)."""

from __future__ import annotations

from pathlib import Path

from ..markdown import M, Report, image, isnum, log_barh, plt_agg

NUMBER = 5
NAME = "stability"
TITLE = "Stability table"
SCRIPT = "stability.py"
HEADLINE_LABEL = "Stability"


def render(rep: Report, data: dict, ctx: dict) -> None:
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
    rep.table(["case", "quantity checked", "worst seen", "unit", "test's bound", "within", "checked by",
               "where / note"], rows)
    image(rep, ctx.get("plot"), "stability: worst error relative to the test's bound")


def plot(data: dict, path: Path) -> None:
    plt = plt_agg()
    rows = [r for r in data.get("rows", []) if r.get("status") == "ok" and isnum(r.get("worst"))
            and isnum(r.get("bound")) and r.get("bound")]
    vals = [max(r["worst"] / r["bound"], 1e-18) for r in rows]
    log_barh(plt, path, [r["name"] for r in rows], vals, ["C3" if v > 1 else "C2" for v in vals], 0.32, 1.4,
              "worst error / test's bound (log; < 1 is within; zero errors shown at 1e-18)",
              "stability cases (bench/stability.py)", vline=1.0)


def headline(d: dict) -> str:
    rows = d["rows"]
    ok = sum(r.get("within") is True for r in rows)
    bad = [r["name"] for r in rows if r.get("within") is False]
    err = [r["name"] for r in rows if r.get("status") != "ok"]
    return (f"{len(rows)} stiff/extreme cases recomputed, {ok} within the tests' bounds"
            + (f", OUTSIDE: {', '.join(bad)}" if bad else "") + (f", errors: {', '.join(err)}" if err else "")
            + ", the rest have no numeric bound")
