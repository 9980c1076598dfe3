"""Sections of the `make bench` report rendered from given data (no benchmark runs here)."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.append(str(Path(__file__).resolve().parents[2]))      # the repository root: bench.report


def _reliability_text(vented):
    from bench.report.markdown import Report
    from bench.report.sections import ros_reliability

    rep = Report(None)
    ros_reliability.render(rep, {"two_hosts_loss_vented": vented, "two_hosts_loss_states": 2990,
                                 "two_hosts_clean_vented": 0, "two_hosts_recovered": True}, {})
    return "\n".join(rep.lines)


def test_the_two_host_row_calls_vented_states_a_defect_only_when_there_are_some():
    assert "0 of 2990 states vented;" in _reliability_text(0)
    assert "a defect" not in _reliability_text(0)
    assert "3 of 2990 states vented (a defect, see the page);" in _reliability_text(3)


def test_a_figure_in_a_sentence_is_its_value_registered_and_compared_with_the_previous_run():
    from bench.report.markdown import M, Report
    from bench.report.sections import ros

    data = {"planner": {"flood": {"rate_asked_hz": 2000, "duration_s": 10, "sent": 20000, "planned_rate_hz": 1529.4,
                                  "planned": 15294, "dropped": 4614, "unaccounted": 92,
                                  "last_answer_after_last_target_ms": 1.03}}}
    rep = Report({"ros.flood.planned_rate_hz": {"value": 1266.0, "unit": "/s"}})
    ros.render(rep, data, {})
    flood = next(line for line in rep.lines if line.startswith("Flood"))
    assert "object at" not in flood
    assert "20000 sent, 1,529/s (previous run: 1,266 (×1.21)) planned (15294)" in flood
    assert rep.metrics["ros.flood.planned_rate_hz"] == {"value": 1529.4, "unit": "/s"}
    assert Report(None).figure(M("x", 2.5, " s")) == "2.5 s"


def _heartbeat_data(vented_arm_4):
    def row(scene, hogs, gap, vented):
        return {"scene": scene, "hogs": hogs, "heartbeat": {"n": 55, "max_ms": gap, "p99_ms": gap - 2.0,
                                                            "median_ms": 110.0},
                "arrival": {"max_ms": gap + 40.0}, "states": 600, "vented_states": vented,
                "vent_events": int(bool(vented)),
                "vent_faults": ["vented: no valid command for more than 1 s"] if vented else [],
                "cpu_percent": {"planner": 9.5}}
    return {"config": {"command_timeout_s": 1.0, "heartbeat_period_s": 0.1, "cores": 2, "window_s": 6.0},
            "rows": [row("omni", 0, 121.0, 0), row("omni", 4, 131.0, 0), row("arm", 4, 1350.0, vented_arm_4)]}


def test_the_heartbeat_table_has_a_row_per_scene_and_hog_count_and_names_vents():
    from bench.report.markdown import Report
    from bench.report.sections import ros_heartbeat_load

    rep = Report(None)
    ros_heartbeat_load.render(rep, _heartbeat_data(20), {})
    rows = [line for line in rep.lines if line.startswith(("| omni", "| arm"))]
    assert len(rows) == 3
    assert rows[2].startswith("| arm | 4 | 1,350 | 1,348 | 110 | 55 | 1,390 | 20/600 (**vented**) | 1 | 9.5 |"), rows[2]
    assert "(**vented**)" not in rows[1]
    assert rep.metrics["ros.heartbeat_load.arm.4hogs.gap_max_ms"] == {"value": 1350.0, "unit": "ms"}
    assert any("`vented: no valid command for more than 1 s`" in line for line in rep.lines)
    clause = ros_heartbeat_load.headline_clause(_heartbeat_data(0))
    assert clause == "; a held plan beside 4 CPU hogs: heartbeat gap max 1,350 ms (watchdog 1 s), 0 vented states"
    assert ros_heartbeat_load.headline_clause({"rows": []}) == ""


def test_the_sensitivity_section_tabulates_every_choice_and_names_the_largest_change():
    from bench.report.markdown import Report
    from bench.report.sections import sensitivity

    rows = [{"case": "default", "kinematic_bend_deg": 90.5, "equilibrium_bend_deg": 112.9,
             "kinematic_arm_tip_mm": [176.9, -1.6], "equilibrium_arm_tip_mm": [129.4, -54.7]},
            {"case": "r = R", "kinematic_bend_deg": 100.1, "equilibrium_bend_deg": 114.2,
             "kinematic_arm_tip_mm": [155.0, -27.7], "equilibrium_arm_tip_mm": [124.3, -56.0]},
            {"case": "unjammed eq 9", "kinematic_bend_deg": None, "equilibrium_bend_deg": 14.8,
             "kinematic_arm_tip_mm": None, "equilibrium_arm_tip_mm": [123.6, 221.5]}]
    rep = Report(None)
    sensitivity.render(rep, {"pressure_pa": 10e3, "vacuum_pa": 10e3, "rows": rows}, {})
    text = "\n".join(rep.lines)
    assert "| r = R | 100 | 114 | (155.0, -27.7) | (124.3, -56.0) |" in text
    assert "| unjammed eq 9 | n/a | 14.8 | n/a | (123.6, 221.5) |" in text
    assert sensitivity.headline({"rows": rows}).endswith("the largest change: unjammed eq 9, 14.8 deg")


def test_the_jam_timing_rows_show_both_errors_and_register_the_solve_times():
    from bench.report.markdown import Report
    from bench.report.sections import planner_jam_timing

    row = {"azimuth_deg": 10, "bend_deg": 55, "static_error_deg": 8.178, "error_deg": 1.3e-14, "steps": 2,
           "solve_ms": 6.1, "static_solve_ms": 0.09, "over_static": 67.8, "jam_pressure_pa": 4098.0,
           "lock_stretch": 1.01662, "deg_per_100pa": 0.354}
    data = {"config": {"pressure_max_pa": 15e3, "timing": "best of 5"}, "rows": [row], "equilibrium": [],
            "sweep": {"static": {"max_deg": 6.14, "median_deg": 6.14}, "jam_timing": {"max_deg": 7e-13,
                                                                                      "median_deg": 6e-13}},
            "worst_error_deg": 1.3e-14, "median_solve_ms": 6.1, "median_over_static": 67.8}
    rep = Report(None)
    planner_jam_timing.render(rep, data, {})
    line = next(x for x in rep.lines if x.startswith("| 10 / 55"))
    assert "| 8.18 | 1.3e-14 | 2 | 4,098 | 1.01662 | 0.354 | 6.1 | ×67.8 |" in line
    assert rep.metrics["planner.jam_timing.10_55.solve_ms"] == {"value": 6.1, "unit": "ms"}
    assert "jam timing worst 7e-13 deg" in "\n".join(rep.lines)
    assert "×67.8 the static solve" in planner_jam_timing.headline_clause(data)


def test_the_path_rows_show_both_switch_counts_and_register_the_planning_times():
    from bench.report.markdown import Report
    from bench.report.sections import planner_path

    row = {"path": "two sweeps", "waypoints": 20, "plan_ms": 495.6, "greedy_ms": 148.6, "over_greedy": 3.34,
           "plan": {"switches": 1, "unreachable": 0, "max_error_mm": 6.1e-9, "execution_s": 0.672},
           "greedy": {"switches": 4, "unreachable": 0, "max_error_mm": 9.1e-8, "execution_s": 0.882}}
    data = {"config": {"position_tolerance_m": 1e-3, "switch_penalty": 100.0, "candidates": 81,
                       "timing": "best of 3"}, "rows": [row]}
    rep = Report(None)
    planner_path.render(rep, data, {})
    line = next(x for x in rep.lines if x.startswith("| two sweeps"))
    assert line.startswith("| two sweeps | 20 | 1 | 4 | 0 | 6.1e-09 | 0.672 | 0.882 | 496 | 149 | ×3.34 |")
    assert rep.metrics["planner.path.two_sweeps.greedy_switches"] == {"value": 4, "unit": ""}
    assert "with 1 switch planned as a whole against 4 waypoint by waypoint" in planner_path.headline_clause(data)
