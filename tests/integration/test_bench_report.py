"""`make bench` still builds its report: bench/run_all.py in quick mode, into a temporary directory.

Benchmarks are not tests: nothing here looks at a timing. What is checked is the report itself:
it exists, names the machine, has sections 1-6 with valid PNG plots, compares with the previous
run when there is one, and a failing sub-benchmark is shown as failed instead of stopping it.
"""

from __future__ import annotations

import json
import platform
import re
import struct
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

REPO = Path(__file__).resolve().parents[2]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SECTIONS = ["1. Planner work-precision", "2. Simulation work-precision", "3. Model throughput",
            "4. End to end over ROS 2", "5. Stability table",
            "6. Equilibrium segment model, fiber tension and vacuum as a control"]


def run_all(out: Path, env: dict, *extra: str) -> subprocess.CompletedProcess:
    # ros_env carries ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and the session's own ROS_DOMAIN_ID
    return subprocess.run([sys.executable, str(REPO / "bench" / "run_all.py"), "--quick", "--out", str(out), *extra],
                          cwd=REPO, env=env, capture_output=True, text=True, timeout=280)


def why(proc: subprocess.CompletedProcess) -> str:
    return f"exit {proc.returncode}\nstdout:\n{proc.stdout[-4000:]}\nstderr:\n{proc.stderr[-4000:]}"


def assert_png(path: Path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, f"{path} is not a PNG"
    assert data[12:16] == b"IHDR", f"{path}: no IHDR chunk"
    width, height = struct.unpack(">II", data[16:24])
    assert width > 100 and height > 100, (path, width, height)
    assert data[-8:-4] == b"IEND", f"{path} is truncated"


def test_quick_bench_writes_the_report_and_then_compares_with_the_previous_run(ros_env, tmp_path):
    first = run_all(tmp_path, ros_env)
    assert first.returncode == 0, why(first)
    report = (tmp_path / "benchmarks.md").read_text()
    machine = platform.node()
    assert f"`{machine}`" in report
    for title in SECTIONS:
        assert f"\n## {title}\n" in report, title
    assert "FAILED" not in report, report
    assert "previous run" not in report.lower()          # nothing to compare with yet

    links = re.findall(r"!\[[^\]]*\]\((img/bench_[a-z_]+\.png)\)", report)
    assert {Path(x).stem for x in links} >= {"bench_planner", "bench_pneumatics", "bench_model", "bench_ros",
                                             "bench_stability"}, links
    for link in links:
        assert_png(tmp_path / link)

    results = json.loads((tmp_path / "benchmarks.json").read_text())
    assert results["machine"]["name"] == machine and results["quick"] is True
    assert {name: part["status"] for name, part in results["parts"].items()} == {
        "planner": "ok", "pneumatics": "ok", "model": "ok", "ros": "ok", "stability": "ok", "equilibrium": "ok",
        "sensitivity": "ok"}
    assert results["metrics"], "no figure was registered for the previous-run comparison"
    headline = (tmp_path / "benchmarks_headline.md").read_text()
    assert machine in headline and results["date_utc"] in headline
    assert "## Headline figures" in report and headline.count("\n- **") == 7      # one per part

    # the second run (a cheap subset) reads the first run's JSON before replacing it
    second = run_all(tmp_path, ros_env, "--parts", "model,stability")
    assert second.returncode == 0, why(second)
    report2 = (tmp_path / "benchmarks.md").read_text()
    assert f"**Previous run** (read from the `benchmarks.json` this run replaced): {results['date_utc']}" in report2
    header = [ln for ln in report2.splitlines() if ln.startswith("| evaluation | per second |")]
    assert header and "previous run: per second (new/old)" in header[0], header
    assert re.search(r"\| [0-9][0-9,.e+-]* \(×[0-9.e+-]+\) \|", report2), "no old value with its new/old ratio"
    assert "Not run in this invocation" in report2          # sections 1, 2, 4 of the subset run
    assert json.loads((tmp_path / "benchmarks.json").read_text())["previous_run"]["date_utc"] == results["date_utc"]


def test_a_failing_sub_benchmark_is_shown_as_failed_and_the_exit_status_says_so(ros_env, tmp_path):
    env = dict(ros_env)
    env["AMENT_PREFIX_PATH"] = str(tmp_path / "no-such-prefix")    # the planner cannot be found
    proc = run_all(tmp_path, env, "--parts", "ros")
    assert proc.returncode != 0, why(proc)
    report = (tmp_path / "benchmarks.md").read_text()
    section = report.split("\n## 4. End to end over ROS 2\n", 1)[1].split("\n## 5.", 1)[0]
    assert "**FAILED**" in section and "jam_controller" in section, section
    assert json.loads((tmp_path / "benchmarks.json").read_text())["parts"]["ros"]["status"] == "failed"
    assert not (tmp_path / "img" / "bench_ros.png").exists()
