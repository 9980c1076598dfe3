"""Section 6 of the benchmark report: Equilibrium segment model and vacuum as a control
(bench/bench_equilibrium.py)."""

from __future__ import annotations

import statistics

from ..markdown import M, Report, fnum, isnum

NUMBER = 6
NAME = "equilibrium"
TITLE = "Equilibrium segment model, fiber tension and vacuum as a control"
SCRIPT = "bench_equilibrium.py"
HEADLINE_LABEL = "Equilibrium model"


def _med(xs):
    xs = [x for x in xs if isnum(x)]
    return statistics.median(xs) if xs else None


def _max(xs):
    xs = [x for x in xs if isnum(x)]
    return max(xs) if xs else None


def render(rep: Report, data: dict, ctx: dict) -> None:
    rep.add("Source: `bench/bench_equilibrium.py` (`jam_model.equilibrium`, `jam_model.slip`, "
            "`jam_controller.graded`; in-process, wall clock). Omni segment at "
            f"{fnum(data.get('pressure_pa'))} Pa, fibers at {fnum(data.get('vacuum_pa'))} Pa of vacuum (70% N8, "
            "Table S2); 'stiff' is the equilibrium model at k = 1e9 N/m.", "")
    rep.add("### Omni natural patterns at 10 kPa: kinematic rule vs equilibrium", "")
    rows = []
    for r in data.get("patterns", []):
        p = r["pattern"]
        rows.append([p, M(f"equilibrium.{p}.kinematic_bend", r["kinematic_bend_deg"], "deg"),
                     M(f"equilibrium.{p}.equilibrium_bend", r["equilibrium_bend_deg"], "deg"),
                     M(f"equilibrium.{p}.stiff_bend", r["stiff_bend_deg"], "deg"),
                     fnum(r["ratio_to_stiff"]), fnum(r["ratio_to_kinematic"]),
                     f"{fnum(r['kinematic_direction_deg'])} / {fnum(r['equilibrium_direction_deg'])}",
                     ", ".join(fnum(x) for x in r["fiber_stretch_mm"]),
                     ", ".join(fnum(x) for x in r["fiber_tension_n"]),
                     fnum(max(r["slip_usage"])),
                     M(f"equilibrium.{p}.kinematic_us", r["kinematic_us"], "us"),
                     M(f"equilibrium.{p}.equilibrium_us", r["equilibrium_us"], "us")])
    rep.table(["pattern", "bend, kinematic (deg)", "bend, equilibrium (deg)", "bend, stiff (deg)",
               "equilibrium / stiff", "equilibrium / kinematic", "direction kin / eq (deg)",
               "taut fiber stretch (mm)", "taut fiber tension (N)", "tension / slip tension",
               "solve, kinematic (us)", "solve, equilibrium (us)"], rows)
    rep.add("The equilibrium model bends more than the paper's rule (moment balance stretches the outer "
            "wall past eq 28's free stretch), and finite fibers bend less than stiff ones; see "
            "docs/model.md, 'Equilibrium segment model'.", "")
    rep.add("### One fiber at 10 kPa against its vacuum", "")
    rep.table(["vacuum (kPa)", "k_j (N/m)", "bend (deg)", "fiber stretch (mm)", "tension (N)", "slip tension (N)"],
              [[fnum(r["vacuum_kpa"]), fnum(r["stiffness_n_per_m"]), fnum(r["bend_deg"]), fnum(r["stretch_mm"]),
                fnum(r["tension_n"]), fnum(r["slip_tension_n"])] for r in data.get("vacuum_sweep", [])])
    a = data.get("azimuths", {})
    rep.add("### 24 azimuths at 10 kPa: binary vs graded vacuum", "")
    rep.table(["plans", "direction error, median (deg)", "direction error, max (deg)", "solve time, median (ms)",
               "bend of the plan, min (deg)"], [
        ["binary, kinematic rule", fnum(_med(a.get("kinematic_error_deg", []))),
         M("equilibrium.azimuth.kinematic_max", _max(a.get("kinematic_error_deg", [])), "deg"), "–", "–"],
        ["binary, equilibrium model (one vacuum level)", fnum(_med(a.get("binary_error_deg", []))),
         M("equilibrium.azimuth.binary_max", _max(a.get("binary_error_deg", [])), "deg"),
         M("equilibrium.azimuth.binary_ms", _med(a.get("binary_ms", [])), "ms"),
         fnum(min(a.get("binary_bend_deg", [0]) or [0]))],
        ["graded per-fiber vacuum, equilibrium model", fnum(_med(a.get("graded_error_deg", []))),
         M("equilibrium.azimuth.graded_max", _max(a.get("graded_error_deg", [])), "deg"),
         M("equilibrium.azimuth.graded_ms", _med(a.get("graded_ms", [])), "ms"),
         fnum(min(a.get("graded_bend_deg", [0]) or [0]))],
    ])
    cap = a.get("capability", {})
    rep.add(f"{a.get('n')} azimuths; graded vacuums in [{fnum(cap.get('vacuum_min'))}, "
            f"{fnum(cap.get('vacuum_max'))}] Pa (`capability_for`), every plan within (1 - slip_margin) of "
            "its fibers' slip tension.", "")
    arm = data.get("arm", [])
    rep.add("### Arm pose targets (kinematically reachable)", "")
    col = lambda k: [r[k] for r in arm]  # noqa: E731
    rep.table(["plan", "position error, median (m)", "position error, max (m)", "solve time, median (ms)"], [
        ["kinematic plan, evaluated in the equilibrium model", fnum(_med(col("kinematic_plan_in_equilibrium_m"))),
         M("equilibrium.arm.kinematic_in_eq_max", _max(col("kinematic_plan_in_equilibrium_m")), "m"),
         fnum(_med(col("kinematic_ms")))],
        ["binary: its patterns, pressures re-solved", fnum(_med(col("binary_error_m"))),
         M("equilibrium.arm.binary_max", _max(col("binary_error_m")), "m"),
         M("equilibrium.arm.binary_ms", _med(col("binary_ms")), "ms")],
        ["graded: pressures and per-fiber vacuums", fnum(_med(col("graded_error_m"))),
         M("equilibrium.arm.graded_max", _max(col("graded_error_m")), "m"),
         M("equilibrium.arm.graded_ms", _med(col("graded_ms")), "ms")],
    ])
    rep.add(f"{len(arm)} targets.", "")


def headline(d: dict) -> str:
    single = next((r for r in d.get("patterns", []) if r["pattern"] == "single"), {})
    a = d.get("azimuths", {})
    return (f"single fiber at 10 kPa bends {fnum(single.get('equilibrium_bend_deg'))} deg "
            f"(kinematic {fnum(single.get('kinematic_bend_deg'))}, stiff {fnum(single.get('stiff_bend_deg'))}); "
            f"24 azimuths: max error binary {fnum(_max(a.get('binary_error_deg', [])))} deg, graded "
            f"{fnum(_max(a.get('graded_error_deg', [])))} deg")
