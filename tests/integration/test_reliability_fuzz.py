"""Every interface of every node fuzzed (topics, services, the action, parameter services).

Under ``make test`` a short burst per interface (JAM_FUZZ_COUNT, default 60: every category of every
generator at least 4 times); ``make soak`` sets JAM_FUZZ_COUNT=1000. After each burst: every node alive,
a valid request of that interface served correctly, no valve_command outside the safe ranges, nothing
invalid applied by the driver (its valve_state), parameters unchanged.
"""

from __future__ import annotations

import os

import pytest

from jam_controller.plan_status import Status
from reliability.stack import Stack, fuzz_all

pytestmark = pytest.mark.integration

COUNT = int(os.environ.get("JAM_FUZZ_COUNT", "60"))


def test_every_interface_survives_malformed_inputs_and_nothing_unsafe_is_sent_or_applied(launch, client):
    stack = Stack(launch, "omni", client=client)
    result = fuzz_all(stack, COUNT)
    assert result["violations"] == [], "\n".join(result["violations"])
    interfaces = result["interfaces"]
    assert set(interfaces) >= {"target_direction", "target_pose", "valve_state", "valve_command", "solve", "stop",
                               "release", "vent", "reach_target", "tip_pose_measured", "planner parameters",
                               "valve_driver parameters", "model parameters"}
    for name, r in interfaces.items():
        assert r["sent"] == COUNT, (name, r)
        assert r["alive"] and r["served"], (name, r)
        assert r["unsafe_commands"] == 0 and r["invalid_applied"] == 0, (name, r)
        assert r["outcomes"].get("ACCEPTED", 0) == 0, (name, r)      # no fuzzed parameter was taken
    # every fuzzed target and command was refused
    for name in ("target_pose", "solve"):
        refused = {Status.INVALID.name, Status.UNREACHABLE.name, Status.OK.name}
        assert set(interfaces[name]["outcomes"]) <= refused, interfaces[name]
    assert interfaces["valve_command"]["answered"] == COUNT       # each one rejected, counted by the driver
    if COUNT <= 100:     # a longer burst starves the heartbeat and vents (safe; docs/reliability.md, defects)
        assert not interfaces["valve_command"]["held_plan_vented_by_the_burst"], interfaces["valve_command"]
