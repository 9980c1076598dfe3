"""Typed faults across the wire: ``ValveState.faults`` (texts, for people) with ``fault_codes``
(the ``FAULT_*`` constants of jam_interfaces/ValveState, for decisions), one code per text.

The constants are the message's; :class:`~jam_controller.faults.FaultCode` names them (FAULT_<NAME>),
so the two cannot drift apart unnoticed (tests/unit/test_fault_wire.py).
"""

from __future__ import annotations

from typing import Sequence

from .faults import Fault, FaultCode

__all__ = ["CODE_OF", "FAULT_OF", "faults_from_state", "wire_codes"]


def _table() -> tuple[dict[FaultCode, int], dict[int, FaultCode]]:
    from jam_interfaces.msg import ValveState

    code_of = {code: int(getattr(ValveState, f"FAULT_{code.name}")) for code in FaultCode}
    return code_of, {number: code for code, number in code_of.items()}


CODE_OF, FAULT_OF = _table()


def wire_codes(faults: Sequence[str]) -> list[int]:
    """The ``fault_codes`` of ``faults`` (FAULT_UNKNOWN for a text without a code)."""
    return [CODE_OF[getattr(f, "code", FaultCode.UNKNOWN)] for f in faults]


def faults_from_state(texts: Sequence[str], codes: Sequence[int]) -> list[Fault]:
    """A ValveState's faults, typed: each text with its code (UNKNOWN where the sender gave none or a
    code this side does not know)."""
    return [Fault(FAULT_OF.get(int(codes[i]), FaultCode.UNKNOWN) if i < len(codes) else FaultCode.UNKNOWN, text)
            for i, text in enumerate(texts)]
