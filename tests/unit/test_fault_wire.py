"""Typed faults across the wire: every FaultCode has its ValveState constant, and a state's faults come
back with the codes the driver sent."""

from __future__ import annotations

from jam_controller.fault_wire import CODE_OF, faults_from_state, wire_codes
from jam_controller.faults import Fault, FaultCode


def test_every_fault_code_has_one_distinct_message_constant_and_back():
    from jam_interfaces.msg import ValveState

    constants = {name[len("FAULT_"):]: getattr(ValveState, name) for name in dir(ValveState)
                 if name.startswith("FAULT_")}
    assert set(constants) == {c.name for c in FaultCode}
    assert len(set(constants.values())) == len(constants)
    assert all(CODE_OF[c] == constants[c.name] for c in FaultCode)


def test_faults_round_trip_with_their_codes_and_untyped_ones_are_unknown():
    sent = [Fault(FaultCode.STUCK, "valve seg0/f1 stuck at vent", "seg0/f1"), Fault(FaultCode.LEAK, "leak on seg0"),
            "a text without a code"]
    codes = wire_codes(sent)
    back = faults_from_state([str(f) for f in sent], codes)
    assert [f.code for f in back] == [FaultCode.STUCK, FaultCode.LEAK, FaultCode.UNKNOWN]
    assert [str(f) for f in back] == [str(f) for f in sent]
    # an older sender without codes, and a code this side does not know
    assert [f.code for f in faults_from_state(["x", "y"], [])] == [FaultCode.UNKNOWN] * 2
    assert faults_from_state(["x"], [200])[0].code == FaultCode.UNKNOWN
