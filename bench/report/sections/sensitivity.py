"""Section 7 of the benchmark report: what the paper does not fix (bench/paper_choices.py)."""

from __future__ import annotations

from pathlib import Path

from ..markdown import M, Report, fnum, image, isnum, plt_agg

NUMBER = 7
NAME = "sensitivity"
TITLE = "Sensitivity: the constants the paper does not fix"
SCRIPT = "paper_choices.py"
HEADLINE_LABEL = "Sensitivity"


def _tip(v):
    return "n/a" if not v else f"({v[0]:.1f}, {v[1]:.1f})"


def render(rep: Report, data: dict, ctx: dict) -> None:
    rep.add("Source: `bench/paper_choices.py` (docs/model.md, \"What the paper does not fix\"): one change from the "
            f"defaults per row; one Note S5 segment with fiber 0 jammed at {fnum(data.get('vacuum_pa'))} Pa of "
            f"vacuum and {fnum(data.get('pressure_pa'))} Pa in the chamber, and the arm scene with fiber 0 of both "
            "segments jammed; n/a: the kinematic rule has no fiber stiffness.", "")
    rows = []
    for i, r in enumerate(data.get("rows", [])):
        kin, eq_ = r.get("kinematic_bend_deg"), r.get("equilibrium_bend_deg")
        rows.append([r.get("case"),
                     M(f"sensitivity.{i}.kinematic_bend", kin, " deg") if isnum(kin) else "n/a",
                     M(f"sensitivity.{i}.equilibrium_bend", eq_, " deg") if isnum(eq_) else "n/a",
                     _tip(r.get("kinematic_arm_tip_mm")), _tip(r.get("equilibrium_arm_tip_mm"))])
    rep.table(["choice", "one fiber, kinematic", "one fiber, equilibrium", "arm tip (x, z) mm, kinematic",
               "arm tip (x, z) mm, equilibrium"], rows)
    image(rep, ctx.get("plot"), "tornado: change of the single-fiber bend from the default")


def plot(data: dict, path: Path) -> None:
    plt = plt_agg()
    rows = data.get("rows", [])
    if not rows:
        return
    base = rows[0]
    labels, kin, eq_ = [], [], []
    for r in rows[1:]:
        labels.append(r["case"])
        k = r.get("kinematic_bend_deg")
        kin.append(k - base["kinematic_bend_deg"] if isnum(k) else 0.0)
        eq_.append(r["equilibrium_bend_deg"] - base["equilibrium_bend_deg"])
    order = sorted(range(len(labels)), key=lambda i: max(abs(kin[i]), abs(eq_[i])))
    y = list(range(len(order)))
    fig, ax = plt.subplots(figsize=(9, 0.35 * len(order) + 1.4))
    ax.barh([v + 0.2 for v in y], [kin[i] for i in order], height=0.4, color="C0", label="kinematic")
    ax.barh([v - 0.2 for v in y], [eq_[i] for i in order], height=0.4, color="C1", label="equilibrium")
    ax.set_yticks(y)
    ax.set_yticklabels([labels[i] for i in order], fontsize=8)
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_xlabel("single-fiber bend at 10 kPa minus the default's (deg)")
    ax.set_title("what the paper does not fix (bench/paper_choices.py)")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(True, axis="x", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def headline(d: dict) -> str:
    rows = d["rows"]
    base = rows[0]
    worst = max(rows[1:], key=lambda r: abs(r["equilibrium_bend_deg"] - base["equilibrium_bend_deg"]))
    return (f"single-fiber bend {base['kinematic_bend_deg']:.1f} deg (kinematic), "
            f"{base['equilibrium_bend_deg']:.1f} deg (equilibrium) at the defaults; the largest change: "
            f"{worst['case']}, {worst['equilibrium_bend_deg']:.1f} deg")
