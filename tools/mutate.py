"""`make mutate`: mutation testing (mutmut) of the safety-critical modules, report in docs/mutation.md.

The tests import the colcon-installed packages, in a `src/<pkg>/<pkg>/` layout that mutmut does not
map to module names. So the packages are staged as `out/mutate/src/<pkg>/` (plus tests, config,
pytest.ini): mutmut then copies them into `out/mutate/mutants/src/`, puts that first on sys.path
(before install/), and a mutant in `src/jam_controller/commands.py` is `jam_controller.commands`,
the module the tests import. Its forced-fail check proves that the mutated copy is the one used.

Add a module: one line in TARGETS (its file under a package, the mutant names to run, the fast
unit tests that pin it). Accepted survivors (equivalent mutants) are in EQUIVALENT, keyed by the
module, the function, the original line and the mutated line (so an accepted reason never covers a
different mutant that happens to produce the same text), each with the reason it is equivalent.
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# (source file, as package/module.py; mutant-name glob; unit tests that pin it)
TARGETS = [
    ("jam_controller/commands.py", "jam_controller.commands.*", ["tests/unit/test_commands.py"]),
    ("jam_controller/execution.py", "jam_controller.execution.*",
     [f"tests/unit/test_execution_{phase}.py" for phase in ("settling", "holding", "failures", "heartbeat",
                                                            "filters")]),
    ("jam_controller/command_gate.py", "jam_controller.command_gate.*",
     ["tests/unit/test_command_gate.py"]),  # (the node test: rclpy does not survive mutmut's fork)
    ("jam_model/scene.py", "jam_model.scene.x__check_limits*", ["tests/unit/test_scene.py"]),
    ("jam_controller/boards/protocol.py", "jam_controller.boards.protocol.*",
     ["tests/unit/test_protocol.py"]),  # (not test_protocol_fuzz.py: 100k strings per mutant; see DESELECT)
    ("jam_controller/faults.py", "jam_controller.faults.*", ["tests/unit/test_faults.py"]),
    ("jam_controller/command_owner.py", "jam_controller.command_owner.*", ["tests/unit/test_command_owner.py"]),
    ("jam_controller/slip_check.py", "jam_controller.slip_check.*", ["tests/unit/test_graded.py"]),
    ("jam_controller/boards/link.py", "jam_controller.boards.link.*",
     ["tests/unit/test_faults.py", "tests/unit/test_serial_link.py"]),
    ("jam_controller/boards/serial.py", "jam_controller.boards.serial.*", ["tests/unit/test_serial_link.py"]),
    ("jam_controller/boards/modbus.py", "jam_controller.boards.modbus.*", ["tests/unit/test_modbus_board.py"]),
]
# Not here, and why: the nodes (valve_driver_node, planner_node) and their in-process tests create rclpy
# contexts, and Fast DDS's process-wide threads do not survive mutmut's fork of the test process; their
# policies are the pure modules above (command_gate, command_owner, execution, faults), and their glue is
# pinned by the integration tests (tests/integration/test_vent_paths.py judges every vent path on the board).

# Property tests left out of the mutation run: each runs for 5-30 s per mutant (1000 mutants of the codec),
# and the example tests of the same file pin the same rules (round trips of every frame type, exact bytes).
DESELECT = [
    "tests/unit/test_protocol.py::test_every_frame_round_trips_through_any_chunking",
    "tests/unit/test_protocol.py::test_cobs_decode_inverts_encode",
]

PACKAGES = {"jam_controller": ROOT / "src/jam_controller/jam_controller",
            "jam_model": ROOT / "src/jam_model/jam_model"}

# (module, function, the original line, the mutated line as mutmut writes it; both stripped) -> why the
# mutant is equivalent
_EXACT_TOLERANCE = ("differs from the original only when a difference is exactly 1e-6 Pa: the tolerance is there "
                    "for float rounding of a clipped value, and no pressure lands on it exactly")
_FLOAT_TIPS = ("the tips are float transforms (the model's, the plan's), and every later use is float arithmetic: "
               "the array's dtype changes no result")
_AXIS = "the arrays are (k, 3), one row per chain tip: axis 1 is axis -1"
_NO_EQ = (" (a private field: only the dataclass's == would see it, and trackers are never compared; a pose "
          "plan's array makes that == raise anyway)")
_CODEC_CASE = "Python looks codec names up case-insensitively: 'ASCII' is the 'ascii' codec"
_FALSY = ("only ever read for its truth value (if, not, and/or, the open wait of boards/link.start_and_wait): None "
          "and False are the same there")
EQUIVALENT: dict[tuple[str, str, str, str], str] = {
    ("jam_controller.boards.modbus", "ModbusBoard._set_down", "self._connected = False", "self._connected = None"):
        "ModbusBoard._connected is " + _FALSY,
    ("jam_controller.boards.modbus", "ModbusBoard.close", "self._connected = False", "self._connected = None"):
        "ModbusBoard._connected is " + _FALSY,
    ("jam_controller.boards.modbus", "ModbusBoard.apply", "self._want_vent = False", "self._want_vent = None"):
        "ModbusBoard._want_vent is " + _FALSY,
    ("jam_controller.boards.modbus", "ModbusBoard.close",
     "while (self._pending is not None or self._want_vent) and self._connected and time.monotonic() < deadline:",
     "while (self._pending is not None or self._want_vent) and self._connected and time.monotonic() <= deadline:"):
        "time.monotonic() is a float clock: it equals the deadline exactly on no run, and the loop body is a "
        "2 ms sleep",
    ("jam_controller.commands", "validate_command",
     '+ (f", {value - pressure_max:.6g} Pa over" if value > pressure_max else ""))',
     '+ (f", {value - pressure_max:.6g} Pa over" if value >= pressure_max else ""))'):
        "the clause is built only for a value outside [0, pressure_max], where >= and > agree",
    ("jam_controller.command_gate", "CommandGate.on_tick", 'self.on_vent(VentReason.WATCHDOG, now)',
     "self.on_vent(VentReason.WATCHDOG, None)"):
        "on_vent reads `now` only with a sequence (a vent command); the watchdog passes none",
    ("jam_controller.execution", "ExecutionTracker._trimmed",
     'if all(abs(trimmed[n] - self.setpoints[n]) < 1e-6 for n in trimmed):',
     "if all(abs(trimmed[n] - self.setpoints[n]) <= 1e-6 for n in trimmed):"): _EXACT_TOLERANCE,
    ("jam_controller.execution", "ExecutionTracker._trimmed",
     'self.limited = any(abs(v - self.config.pressure_max) < 1e-6 or v == 0.0 for v in trimmed.values())',
     "self.limited = any(abs(v - self.config.pressure_max) <= 1e-6 or v == 0.0 for v in trimmed.values())"):
        _EXACT_TOLERANCE,
    ("jam_controller.execution", "ExecutionTracker._limit_text",
     'at = [n for n, v in self.setpoints.items() if abs(v - self.config.pressure_max) < 1e-6]',
     "at = [n for n, v in self.setpoints.items() if abs(v - self.config.pressure_max) <= 1e-6]"): _EXACT_TOLERANCE,
    ("jam_controller.execution", "_points", 'arr = np.asarray(tips, dtype=float)',
     "arr = np.asarray(tips, dtype=None)"): _FLOAT_TIPS,
    ("jam_controller.execution", "_points", 'arr = np.asarray(tips, dtype=float)',
     "arr = np.asarray(tips, )"): _FLOAT_TIPS,
    ("jam_controller.execution", "ExecutionTracker._error",
     'return float(np.max(np.linalg.norm(tips - self.planned_points, axis=-1)))',
     "return float(np.max(np.linalg.norm(tips - self.planned_points, axis=+1)))"): _AXIS,
    ("jam_controller.execution", "ExecutionTracker.error_std",
     'variance += float(np.max(np.sum(slope * slope, axis=-1))) * f.std_of_value(alpha) ** 2',
     "variance += float(np.max(np.sum(slope * slope, axis=+1))) * f.std_of_value(alpha) ** 2"): _AXIS,
    ("jam_controller.execution", "ExecutionTracker.start", 'self._out_of_band_since = None',
     'self._out_of_band_since = ""'):
        "HOLDING is entered only through _hold, which sets it to None before any hold is judged",
    ("jam_controller.execution", "ExecutionTracker._judge_state", 'self._blind_reported = False',
     "self._blind_reported = None"):
        "read only for its truth value (`not self._blind_reported`, `was_blind = self._blind_reported and ...`): "
        "None and False are both falsy" + _NO_EQ,
    ("jam_controller.execution", "ExecutionTracker._judge_state", 'self._fibers_reported = False',
     "self._fibers_reported = None"):
        "read only as `not self._fibers_reported`: None and False are both falsy" + _NO_EQ,
    ("jam_controller.execution", "ExecutionTracker.update",
     'silent = now - self._last_state if self._last_state is not None else 0.0',
     "silent = now - self._last_state if self._last_state is not None else 1.0"):
        "silent is read only after a blind spell (was_blind), which needs a previous state: the value without one "
        "is never used",
    ("jam_controller.execution", "ExecutionTracker._smooth",
     'dt = 0.01 if self._last_state is None else max(now - self._last_state, 0.0)',
     "dt = 1.01 if self._last_state is None else max(now - self._last_state, 0.0)"):
        "the first state only starts the filters; its alpha reaches only the std, and with no noise estimate yet "
        "(one sample) the std is 0 whatever alpha is",
    ("jam_controller.execution", "ExecutionTracker._trimmed",
     'self.limited = any(abs(v - self.config.pressure_max) < 1e-6 or v == 0.0 for v in trimmed.values())',
     "self.limited = any(abs(v - self.config.pressure_max) < 1.000001 or v == 0.0 for v in trimmed.values())"):
        "differs only for a setpoint within 1 Pa below pressure_max (not at it) while every filtered pressure equals "
        "its plan to 1e-6 Pa (no trim left): measured pressures are never that exact",
    ("jam_controller.boards.protocol", "Decoder.__init__", 'self.reason = reason',
     "self._skipping = None"):
        "read only as `if self._skipping`: None and False are both falsy",
    ("jam_controller.boards.protocol", "Decoder.feed", 'self._skipping = False',
     "self._skipping = None"):
        "read only as `if self._skipping`: None and False are both falsy",
    ("jam_controller.boards.protocol", "_name", 'raw = text.encode("ascii", errors="replace")',
     'raw = text.encode("ASCII", errors="replace")'): _CODEC_CASE,
    ("jam_controller.boards.protocol", "_decode_names", 'names.append(raw.decode("ascii"))',
     'names.append(raw.decode("ASCII"))'): _CODEC_CASE,
    ("jam_controller.boards.protocol", "_name", 'raw = text.encode("ascii", errors="replace")',
     'raw = text.encode(errors="replace")'):
        "UTF-8 instead of ASCII: a name is refused unless text.isascii(), and an ASCII text has the same bytes in both "
        "(the refusal's message quotes the text, not the bytes)",
    ("jam_controller.execution", "ExecutionTracker.error_std", 'shifted[name] = pressures[name] + _SENSITIVITY_STEP',
     "shifted[name] = pressures[name] - _SENSITIVITY_STEP"):
        "a backward instead of a forward difference of the same step: the slope is squared, so both estimate the "
        "same sensitivity to first order (exactly, for the linear toy model and for any model linear over 50 Pa)",
    ("jam_controller.faults", "RejectionLog.__init__", 'self._unlogged = 0',
     "self._unlogged = None"):
        "read only after the first line() call, which sets it to 0 (the first rejection is always logged, "
        "and None and 0 are both falsy there)",
}


def selected(patterns: list[str]) -> list[tuple]:
    """The targets a run covers: every one without patterns, else those whose module a pattern names."""
    if not patterns:
        return list(TARGETS)
    return [t for t in TARGETS if any(fnmatch.fnmatch(t[1].removesuffix("*") + "x", p) or
                                      fnmatch.fnmatch(p.removesuffix("*"), t[1]) or p == t[1] for p in patterns)]


def stage(work: Path, targets: list[tuple]) -> None:
    if work.exists():
        shutil.rmtree(work)
    (work / "src").mkdir(parents=True)
    for name, path in PACKAGES.items():
        shutil.copytree(path, work / "src" / name, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(ROOT / "tests", work / "tests", ignore=shutil.ignore_patterns("__pycache__", ".hypothesis"))
    shutil.copytree(ROOT / "config", work / "config")
    shutil.copy2(ROOT / "pytest.ini", work / "pytest.ini")
    tests = sorted({t for _, _, files in targets for t in files})
    quoted = lambda items: "[" + ", ".join(json.dumps(i) for i in items) + "]"  # noqa: E731
    pytest_args = ["-p", "no:randomly", "-x", "-q", *(a for t in DESELECT for a in ("--deselect", t))]
    (work / "pyproject.toml").write_text(
        "[tool.mutmut]\n"
        'source_paths = ["src"]\n'
        f"only_mutate = {quoted('src/' + f for f, _, _ in targets)}\n"
        f"pytest_add_cli_args_test_selection = {quoted(tests)}\n"
        f"pytest_add_cli_args = {quoted(pytest_args)}\n"
        'also_copy = ["config", "pytest.ini"]\n'
        "use_git_change_detection = false\n")


MUTMUT_NICE = 10   # mutmut runs this much nicer than its caller, 19 at most (make mutate: mutmut at 19)


def mutmut(work: Path, *args: str, capture: bool = False) -> subprocess.CompletedProcess:
    return subprocess.run(["nice", "-n", str(MUTMUT_NICE), sys.executable, "-m", "mutmut", *args], cwd=work,
                          text=True, capture_output=capture, check=False)


def diff_lines(show: str) -> tuple[list[str], list[str]]:
    body = [ln for ln in show.splitlines() if not ln.startswith(("---", "+++", "#"))]
    return ([ln[1:].strip() for ln in body if ln.startswith("-")],
            [ln[1:].strip() for ln in body if ln.startswith("+")])


def function_of(name: str) -> str:
    tail = name.split(".")[-1]
    tail = tail.partition("__mutmut_")[0]
    return tail.removeprefix("x_").removeprefix("xǁ").replace("ǁ", ".")


def collect(work: Path, targets: list[tuple]) -> list[dict]:
    os.chdir(work)                       # mutmut reads its configuration from the working directory
    from mutmut.mutation.diff_apply import get_diff_for_mutant
    from mutmut.stats import status_by_exit_code

    rows = []
    for file, pattern, _ in targets:
        meta = work / "mutants" / "src" / (file + ".meta")
        codes = json.loads(meta.read_text())["exit_code_by_key"]
        module = file[:-3].replace("/", ".")
        for name, code in sorted(codes.items(), key=lambda kv: (kv[0].partition("__mutmut_")[0],
                                                               int(kv[0].rpartition("_")[2]))):
            if not fnmatch.fnmatch(name, pattern):
                continue
            row = {"module": module, "name": name, "function": function_of(name),
                   "status": status_by_exit_code[code]}
            if row["status"] not in ("killed", "not checked"):
                out = get_diff_for_mutant(name, path=Path("src") / file)
                row["removed"], row["added"] = diff_lines(out)
                key = (module, row["function"], row["removed"][0] if row["removed"] else "",
                       row["added"][0] if row["added"] else "")
                row["equivalent"] = EQUIVALENT.get(key)
            rows.append(row)
    return rows


def report(rows: list[dict], seconds: float, nice: int, path: Path, targets: list[tuple]) -> None:
    lines = ["# Mutation testing of the safety-critical modules", "",
             f"`make mutate` (mutmut, `tools/mutate.py`), {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
             f"{seconds:.0f} s on {os.cpu_count()} cores at nice {nice}. Each mutant runs only the unit tests "
             "that cover its function (`TARGETS` in tools/mutate.py names the test files per module). "
             "An accepted survivor is equivalent: no behaviour of the module changes; the reason is given.", ""]
    if len(targets) < len(TARGETS):
        lines += [f"A partial run: only {', '.join(f'`{t[1]}`' for t in targets)}; the other targets were not "
                  f"run (their results are in docs/mutation.md of the last full `make mutate`).", ""]
    lines += ["| module | mutants | killed | survived (equivalent) | other | kill rate "
              "| kill rate, equivalents excluded |",
              "|---|---|---|---|---|---|---|"]
    for file, pattern, _ in targets:
        module = file[:-3].replace("/", ".")
        mine = [r for r in rows if r["module"] == module]
        killed = sum(r["status"] == "killed" for r in mine)
        survived = [r for r in mine if r["status"] == "survived"]
        equivalent = sum(bool(r.get("equivalent")) for r in survived)
        other = len(mine) - killed - len(survived)
        rate = killed / len(mine) if mine else float("nan")
        rate_eq = killed / (len(mine) - equivalent) if len(mine) > equivalent else float("nan")
        scope = "" if pattern.endswith(".*") else f" (`{pattern.split('.')[-1].removesuffix('*')}`)"
        lines.append(f"| `{module}`{scope} | {len(mine)} | {killed} | {len(survived)} ({equivalent}) | {other} | "
                     f"{rate:.1%} | {rate_eq:.1%} |")
    unchecked = [r for r in rows if r["status"] == "not checked"]
    if unchecked:
        lines += ["", f"{len(unchecked)} mutants were not checked (the run was stopped before them): they are in "
                      f"'other' above and not listed below.", ""]
    untested: dict[str, int] = {}
    for r in rows:
        if r["status"] == "no tests" and not r.get("equivalent"):
            untested[f"{r['module']}.{r['function']}"] = untested.get(f"{r['module']}.{r['function']}", 0) + 1
    if untested:
        lines += ["", "## Functions no unit test reaches (their mutants: 'no tests')", ""]
        lines += [f"- `{name}`: {n} mutants" for name, n in untested.items()]
    open_rows = [r for r in rows if r["status"] not in ("killed", "not checked", "no tests")
                 and not r.get("equivalent")]
    eq_rows = [r for r in rows if r["status"] != "killed" and r.get("equivalent")]
    lines += ["", "## Survivors not accepted (a test is missing)", ""]
    if not open_rows:
        lines.append("None.")
    for r in open_rows:
        lines.append(f"- `{r['name']}` ({r['status']}): `{' / '.join(r['removed'])}` -> `{' / '.join(r['added'])}`")
    lines += ["", "## Accepted survivors (equivalent mutants)", ""]
    if not eq_rows:
        lines.append("None.")
    for r in eq_rows:
        lines.append(f"- `{r['module']}.{r['function']}`: `{' / '.join(r['added'])}`: {r['equivalent']}")
    path.write_text("\n".join(lines) + "\n")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", default=str(ROOT / "out" / "mutate"))
    parser.add_argument("--report", default=None, help="default: docs/mutation.md for a full run, "
                        "out/mutate/mutation-partial.md for a run of some patterns (the full report is kept)")
    parser.add_argument("--max-children", default="2")
    parser.add_argument("--report-only", action="store_true", help="rewrite the report from the last run")
    parser.add_argument("patterns", nargs="*", help="mutant-name globs (default: every target's)")
    args = parser.parse_args()
    work = Path(args.work).resolve()
    targets = selected(args.patterns)
    if not targets:
        parser.error(f"no target matches {args.patterns}: the targets are {[t[1] for t in TARGETS]}")
    partial = len(targets) < len(TARGETS)
    report_path = Path(args.report or (work / "mutation-partial.md" if partial else ROOT / "docs" / "mutation.md"))
    report_path = report_path.resolve()
    seconds = float("nan")
    if not args.report_only:
        stage(work, targets)
        start = time.monotonic()
        patterns = args.patterns or [p for _, p, _ in TARGETS]
        run = mutmut(work, "run", "--max-children", args.max_children, *patterns, capture=True)
        seconds = time.monotonic() - start
        (work / "seconds").write_text(f"{seconds:.1f}\n")
        (work / "nice").write_text(f"{min(os.nice(0) + MUTMUT_NICE, 19)}\n")
        if run.returncode != 0:
            sys.stdout.write(run.stdout[-4000:] + run.stderr[-4000:])
            return run.returncode
    else:
        seconds = float((work / "seconds").read_text()) if (work / "seconds").exists() else float("nan")
    nice = int((work / "nice").read_text()) if (work / "nice").exists() else MUTMUT_NICE
    rows = collect(work, targets)
    report(rows, seconds, nice, report_path, targets)
    bad = [r for r in rows if r["status"] not in ("killed", "not checked", "no tests") and not r.get("equivalent")]
    print(f"{len(rows)} mutants in {seconds:.0f} s: {sum(r['status'] == 'killed' for r in rows)} killed, "
          f"{len(bad)} survivors not accepted; report: {report_path}")
    for r in bad:
        print(f"  {r['name']}: {' / '.join(r['removed'])} -> {' / '.join(r['added'])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
