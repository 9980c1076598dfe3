"""Decisions read typed fields, never the text written for people: a structural check of the policy
and tool modules (and of the consumers in bench/ and tests/reliability/), and of the execution
policy's reports, each of which names its kind (the ExecutionState event)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "src" / "jam_controller" / "jam_controller"
MODULES = [PACKAGE / f"{name}.py" for name in (
    "execution", "faults", "fault_wire", "command_gate", "command_owner", "tip_feedback", "planner_node",
    "valve_driver_node", "demo", "target_cli", "modbus_conformance", "board_conformance")]
MODULES += sorted((PACKAGE / "planning").glob("*.py"))
MODULES += [ROOT / "bench" / "bench_heartbeat_load.py", ROOT / "tests" / "reliability" / "stack.py",
            ROOT / "tests" / "reliability" / "ns_probe.py"]

# Names under which human-readable text travels: a fault's sentence, a status line, a report, a message.
TEXT_NAMES = {"f", "fault", "faults", "status", "report", "reports", "message", "text", "line", "why", "reason",
              "outcome", "detail", "said", "told"}
LEVEL_WORDS = {"OK", "WARN", "ERROR"}


def _terminal(node: ast.AST) -> str:
    """The last name of an expression: ``m.data`` -> 'data', ``faults[0]`` -> 'faults'."""
    while isinstance(node, (ast.Subscript, ast.Call)):
        node = node.value if isinstance(node, ast.Subscript) else node.func
    if isinstance(node, ast.Attribute):
        return node.attr
    return node.id if isinstance(node, ast.Name) else ""


def _is_text(node: ast.AST) -> bool:
    """An expression that holds human text: by its name, or a String message's ``data`` (``m.data``)."""
    name = _terminal(node)
    if name == "data":
        return isinstance(node, ast.Attribute) and _terminal(node.value) in ("m", "msg")
    return name in TEXT_NAMES


def _prose(node: ast.AST) -> bool:
    return isinstance(node, ast.Constant) and isinstance(node.value, str) and " " in node.value


def text_decisions(source: str) -> list[str]:
    """Places in ``source`` that decide on human text: a literal looked for in a text (``"stuck" in f``),
    ``startswith``/``endswith`` on a text, a comparison with a level word ("OK", "WARN", "ERROR") and a
    dict keyed by them."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Compare):
            for op, right in zip(node.ops, node.comparators):
                literal = isinstance(node.left, ast.Constant) and isinstance(node.left.value, str)
                if isinstance(op, (ast.In, ast.NotIn)) and literal and (_is_text(right) or _prose(node.left)):
                    found.append(f"{node.lineno}: {ast.unparse(node)}")
                if isinstance(op, (ast.Eq, ast.NotEq)) and any(
                        isinstance(side, ast.Constant) and side.value in LEVEL_WORDS for side in (node.left, right)):
                    found.append(f"{node.lineno}: {ast.unparse(node)}")
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and \
                node.func.attr in ("startswith", "endswith") and _is_text(node.func.value):
            found.append(f"{node.lineno}: {ast.unparse(node)}")
        elif isinstance(node, ast.Dict) and any(isinstance(k, ast.Constant) and k.value in LEVEL_WORDS
                                                for k in node.keys):
            found.append(f"{node.lineno}: {ast.unparse(node)[:80]}")
    return found


def test_the_check_finds_each_kind_of_decision_on_text():
    planted = '''
if "stuck" in f:
    pass
done = [m for m in status if m.data.startswith("reached")]
ok = level == "WARN"
levels = {"OK": 0, "WARN": 1}
vented = "no valid command" in faults[0]
said = report.endswith("back")
'''
    assert len(text_decisions(planted)) == 6, text_decisions(planted)
    fine = '''
if "centreline" in r.data:      # a key of a dict
    pass
name = path.endswith(".yaml")
if event == Event.REACHED and m.outcome != m.OUTCOME_NONE:
    pass
'''
    assert text_decisions(fine) == []


def test_no_policy_tool_or_consumer_module_decides_on_human_text():
    found = {str(p.relative_to(ROOT)): text_decisions(p.read_text(encoding="utf-8")) for p in MODULES}
    assert all(p.is_file() for p in MODULES), [str(p) for p in MODULES if not p.is_file()]
    assert {p: f for p, f in found.items() if f} == {}


def _parents(tree: ast.AST) -> dict:
    return {child: parent for parent in ast.walk(tree) for child in ast.iter_child_nodes(parent)}


def test_every_report_of_the_execution_policy_names_its_event():
    """A TrackerUpdate made with a report gets ``event=`` (or an ``outcome``, whose event is implied);
    a report written into an update afterwards sets its event beside it, in the same block."""
    tree = ast.parse((PACKAGE / "execution.py").read_text(encoding="utf-8"))
    parents = _parents(tree)
    missing = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and _terminal(node.func) == "TrackerUpdate":
            keywords = {k.arg for k in node.keywords}
            has_report = len(node.args) > 1 or "report" in keywords
            if has_report and not keywords & {"event", "outcome"}:
                missing.append(f"{node.lineno}: {ast.unparse(node)[:90]}")
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Attribute) and t.attr == "report"
                                                for t in node.targets):
            block = parents[node]
            body = next(b for b in (getattr(block, "body", []), getattr(block, "orelse", [])) if node in b)
            if not any(isinstance(s, ast.Assign) and any(isinstance(t, ast.Attribute) and t.attr == "event"
                                                         for t in s.targets) for s in body):
                missing.append(f"{node.lineno}: {ast.unparse(node)[:90]}")
    assert missing == []


def test_the_execution_events_are_the_messages_constants():
    from jam_interfaces.msg import ExecutionState

    from jam_controller.execution import Event

    constants = {n[len("EVENT_"):]: getattr(ExecutionState, n) for n in dir(ExecutionState) if n.startswith("EVENT_")}
    assert {e.name: int(e) for e in Event} == constants
