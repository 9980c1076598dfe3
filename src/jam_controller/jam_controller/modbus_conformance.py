"""modbus_conformance: run a register map's checks against a Modbus TCP device, host side, and
print a pass/fail table a lab can attach to its device's configuration (docs/modbus.md).

    modbus_conformance --host 192.168.0.20 --port 502 --map config/boards/modbus-omni.yaml \\
        --scene omni --watchdog 0.5

Checks, in order (each with what it measured, or why it failed): connect; polls (every mapped
coil and register answered, the rate reached); safe state (written and read back, the sensors at
atmosphere); setpoints (each chamber's and the vacuum setpoint written and read back exactly);
coils (each fiber coil alone, read back); scaling (the measured pressures follow the setpoints
through the map's scale and offset); hold (nothing changes by itself while the host only polls:
no vent coil of its own, no coil or setpoint changed, no output reset); refusals (a write to an
address the device does not have is a Modbus exception, nothing else changes); watchdog vent (with
``--watchdog``: silence vents the device); and the safe state again at the end, whatever failed.

Exit status: 0 when every check that ran passed (a skipped check says why), 1 otherwise, 2 for bad
arguments. No ROS: it talks to the device alone (the driver must not run against it meanwhile).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from typing import Callable, Sequence

from .boards.modbus_map import (MAX_READ_COILS, MAX_READ_REGISTERS, MAX_WRITE_COILS, MAX_WRITE_REGISTERS, RegisterMap,
                                load_map_file, spans)

__all__ = ["Check", "Conformance", "main"]

PASS, FAIL, SKIP = "PASS", "FAIL", "SKIP"
POLL_PERIOD = 0.01        # s between the polls of the hold check (the driver's default rate, 100 Hz)


@dataclass(frozen=True)
class Check:
    name: str
    result: str          # PASS, FAIL or SKIP
    detail: str          # what was measured, or why it failed or was skipped


class CheckFailed(Exception):
    """One check failed; the message says why, in one sentence."""


class CheckSkipped(Exception):
    """One check was not made; the message says why, in one sentence."""


class Conformance:
    """The map's checks against one device through a pymodbus client (``connect``, ``read_*``, ``write_*``)."""

    def __init__(self, client, register_map: RegisterMap, scene, *, device_id: int = 1, polls: int = 50,
                 settle: float = 3.0, tolerance: float = 500.0, hold: float = 2.0, watchdog: float = 0.0,
                 refuse_address: int = 65535, clock: Callable[[], float] = time.monotonic):
        self.client, self.map, self.scene = client, register_map, scene
        self.device_id = device_id
        self.polls, self.settle, self.tolerance, self.hold = polls, settle, tolerance, hold
        self.watchdog, self.refuse_address = watchdog, refuse_address
        self.clock = clock
        self.signed = register_map.signed
        self.connected = False
        self.command: tuple[dict, dict] | None = None      # (coils, registers) the device should hold

    # ------------------------------------------------------------------ requests
    def call(self, what: str, method: str, *args, **kwargs):
        try:
            response = getattr(self.client, method)(*args, device_id=self.device_id, **kwargs)
        except Exception as exc:          # a timeout, a closed connection, a malformed reply
            raise CheckFailed(f"no answer {what} ({type(exc).__name__}: {exc})".splitlines()[0]) from exc
        if response.isError():
            code = getattr(response, "exception_code", "?")
            raise CheckFailed(f"the device refused {what} (Modbus exception {code})")
        return response

    def read(self) -> tuple[dict, dict, dict]:
        coils, holding, inputs = {}, {}, {}
        for first, count in spans(self.map.coil_addresses(), MAX_READ_COILS):
            bits = self.call(f"reading coils {first}..{first + count - 1}", "read_coils", first, count=count).bits
            coils.update({first + i: bool(bits[i]) for i in range(count)})
        for addresses, method, out, name in ((self.map.holding_addresses(), "read_holding_registers", holding,
                                              "holding"), (self.map.input_addresses(), "read_input_registers",
                                                           inputs, "input")):
            for first, count in spans(addresses, MAX_READ_REGISTERS):
                regs = self.call(f"reading {name} registers {first}..{first + count - 1}", method, first,
                                 count=count).registers
                if len(regs) != count:
                    raise CheckFailed(f"{name} registers {first}..: {len(regs)} values for {count}")
                out.update({first + i: int(regs[i]) for i in range(count)})
        return coils, holding, inputs

    def write(self, coils: dict, registers: dict, vent: bool | None) -> None:
        """Registers first, then coils; the vent coil set first (True) or cleared last (False)."""
        vc = self.map.vent_coil
        if vent and vc is not None:
            self.call(f"writing the vent coil {vc}", "write_coil", vc, True)
        for first, count in spans(registers, MAX_WRITE_REGISTERS):
            self.call(f"writing holding registers {first}..{first + count - 1}", "write_registers", first,
                      [registers[a] for a in range(first, first + count)])
        for first, count in spans(coils, MAX_WRITE_COILS):
            self.call(f"writing coils {first}..{first + count - 1}", "write_coils", first,
                      [coils[a] for a in range(first, first + count)])
        if vent is False and vc is not None:
            self.call(f"clearing the vent coil {vc}", "write_coil", vc, False)
        image_coils = dict(coils)
        if vc is not None and vent is not None:
            image_coils[vc] = bool(vent)
        old_coils, old_registers = self.command or ({}, {})
        self.command = ({**old_coils, **image_coils}, {**old_registers, **registers})

    def differences(self, coils: dict, holding: dict) -> list[str]:
        want_coils, want_registers = self.command or ({}, {})
        out = [f"coil {a} reads {int(coils[a])}, {int(v)} was written" for a, v in want_coils.items()
               if a in coils and coils[a] != v]
        out += [f"holding register {a} reads {holding[a]}, {v} was written" for a, v in want_registers.items()
                if a in holding and holding[a] != v]
        return out

    def pa(self, reg, raw: int) -> float:
        return reg.to_pa(raw, self.signed)

    def count(self, reg, pa: float) -> int:
        value = reg.count_for(pa, self.signed)
        if value is None:
            raise CheckFailed(f"{pa:.0f} Pa does not fit register {reg.address}")
        return value

    def safe(self) -> None:
        coils, registers = self.map.safe_state()
        self.write(coils, registers, vent=True)

    def measured(self, inputs: dict) -> dict[str, float]:
        return {ch.name: self.pa(ch.measured, inputs[ch.measured.address]) for ch in (*self.map.fibers,
                                                                                       *self.map.chambers)}

    def diagnose(self, coils: dict, holding: dict, since: float) -> None:
        """CheckFailed when the device holds other than what was written (it changed by itself)."""
        diffs = self.differences(coils, holding)
        if not diffs:
            return
        vc = self.map.vent_coil
        if vc is not None and coils.get(vc) and not self.command[0].get(vc):
            why = f"the device vented by itself (vent coil {vc} set)"
        elif not any(coils.values()) and not any(holding.values()):
            why = "an output reset (every coil and holding register 0)"
        else:
            why = "the device changed outputs by itself"
        raise CheckFailed(f"{why} {self.clock() - since:.2f} s after the last write, with polls only: " +
                          "; ".join(diffs[:3]))

    def wait_measured(self, want: dict[str, float], what: str) -> str:
        """Poll until every named channel measures within the tolerance of its value (within settle)."""
        t0 = self.clock()
        deadline = t0 + self.settle
        while True:
            coils, holding, inputs = self.read()
            self.diagnose(coils, holding, t0)
            got = self.measured(inputs)
            off = {n: got[n] for n, v in want.items() if abs(got[n] - v) > self.tolerance}
            if not off:
                return f"{what} within {self.tolerance:.0f} Pa"
            if self.clock() > deadline:
                worst = max(off, key=lambda n: abs(off[n] - want[n]))
                raise CheckFailed(f"{what}: {worst} measures {off[worst]:.0f} Pa, {want[worst]:.0f} Pa expected "
                                  f"(tolerance {self.tolerance:.0f} Pa) after {self.settle:g} s")
            time.sleep(0.02)

    def read_back(self, what: str) -> None:
        coils, holding, _ = self.read()
        diffs = self.differences(coils, holding)
        if diffs:
            raise CheckFailed(f"{what}: " + "; ".join(diffs[:3]) + (f" (+{len(diffs) - 3} more)" if len(diffs) > 3
                                                                    else ""))

    # ------------------------------------------------------------------ the checks
    def check_connect(self) -> str:
        try:
            ok = self.client.connect()
        except Exception as exc:
            raise CheckFailed(f"cannot connect: {type(exc).__name__}: {exc}".splitlines()[0]) from exc
        if not ok:
            raise CheckFailed("cannot connect (refused or no route)")
        self.connected = True
        return "connected"

    def check_polls(self) -> str:
        t0 = self.clock()
        for _ in range(self.polls):
            self.read()
        rate = self.polls / max(self.clock() - t0, 1e-9)
        n = len(self.map.coil_addresses()) + len(self.map.holding_addresses()) + len(self.map.input_addresses())
        return f"{self.polls} polls of {n} addresses answered, {rate:.0f} polls/s"

    def check_safe_state(self) -> str:
        self.safe()
        self.read_back("the safe state does not read back")
        return self.wait_measured({n: 0.0 for n in [*self.scene.fiber_names, *self.scene.chamber_names]},
                                  "safe state read back; every sensor at atmosphere")

    def check_setpoints(self) -> str:
        done = []
        for ch in self.map.chambers:
            for pa in (0.5 * self.scene.pressure_max, self.scene.pressure_max, 0.0):
                self.write({}, {ch.output.address: self.count(ch.output, pa)}, vent=None)
                self.read_back(f"chamber {ch.name} setpoint {pa:.0f} Pa")
            done.append(ch.name)
        if self.map.vacuum_setpoint is not None:
            reg = self.map.vacuum_setpoint
            self.write({}, {reg.address: self.count(reg, self.scene.vacuum_pressure)}, vent=None)
            self.read_back(f"vacuum setpoint {self.scene.vacuum_pressure:.0f} Pa")
            done.append("vacuum")
        return f"written and read back exactly: {', '.join(done)}"

    def check_coils(self) -> str:
        fibers = [ch.output for ch in self.map.fibers]
        for ch in self.map.fibers:
            self.write({a: a == ch.output for a in fibers}, {}, vent=None)
            self.read_back(f"fiber {ch.name} coil {ch.output} alone")
        self.write({a: False for a in fibers}, {}, vent=None)
        self.read_back("every fiber coil 0")
        return f"{len(fibers)} fiber coils, each alone, read back"

    def command_on(self) -> tuple[dict, float]:
        """Every fiber to vacuum, every chamber at half its safe maximum, the vent coil cleared."""
        half = 0.5 * self.scene.pressure_max
        registers = {ch.output.address: self.count(ch.output, half) for ch in self.map.chambers}
        if self.map.vacuum_setpoint is not None:
            registers[self.map.vacuum_setpoint.address] = self.count(self.map.vacuum_setpoint,
                                                                     self.scene.vacuum_pressure)
        self.write({ch.output: True for ch in self.map.fibers}, registers, vent=False)
        return registers, half

    def check_scaling(self) -> str:
        _, half = self.command_on()
        self.read_back("the command does not read back")
        want = {ch.name: half for ch in self.map.chambers}
        if self.map.vacuum_setpoint is not None:
            want.update({ch.name: self.scene.vacuum_pressure for ch in self.map.fibers})
        return self.wait_measured(want, f"chambers at {half:.0f} Pa" + (
            f", sleeves at {self.scene.vacuum_pressure:.0f} Pa" if self.map.vacuum_setpoint is not None else ""))

    def check_hold(self) -> str:
        if self.command is None or not any(self.command[0].get(ch.output) for ch in self.map.fibers):
            self.command_on()
        t0 = self.clock()
        polls = 0
        while self.clock() - t0 < self.hold:
            coils, holding, _ = self.read()
            polls += 1
            self.diagnose(coils, holding, t0)
            time.sleep(POLL_PERIOD)
        return f"{polls} polls in {self.hold:g} s, nothing changed by itself"

    def check_refusals(self) -> str:
        if self.refuse_address in self.map.holding_addresses():
            raise CheckFailed(f"--refuse-address {self.refuse_address} is in the map: give one the device does "
                              f"not have")
        try:
            response = self.client.write_register(self.refuse_address, 0, device_id=self.device_id)
        except Exception as exc:
            raise CheckFailed(f"a write to holding register {self.refuse_address} got no answer "
                              f"({type(exc).__name__}): a refusal must be a Modbus exception") from exc
        if not response.isError():
            raise CheckFailed(f"the device took a write to holding register {self.refuse_address}: give "
                              f"--refuse-address an address it does not have")
        self.read_back("outputs changed after a refused write")
        return (f"a write to holding register {self.refuse_address}: exception {response.exception_code}, "
                f"nothing changed")

    def check_watchdog(self) -> str:
        if self.watchdog <= 0:
            raise CheckSkipped("no --watchdog given (the device's communication fail-safe was not checked)")
        if self.command is None or not any(self.command[0].get(ch.output) for ch in self.map.fibers):
            self.command_on()
        wait = self.watchdog + max(0.5, self.watchdog)
        time.sleep(wait)                                     # nothing sent: the device's fail-safe runs out
        coils, holding, _ = self.read()
        vc = self.map.vent_coil
        safe_coils, safe_registers = self.map.safe_state()
        vented = (vc is not None and coils.get(vc)) or (
            all(not coils[a] for a in safe_coils) and all(holding[a] == v for a, v in safe_registers.items()))
        if not vented:
            raise CheckFailed(f"{wait:.2f} s without a request ({self.watchdog:g} s watchdog): the outputs are "
                              f"still on")
        self.command = None
        return f"vented after {wait:.2f} s without a request" + (f" (vent coil {vc} set)" if vc is not None and
                                                                 coils.get(vc) else "")

    def check_end(self) -> str:
        self.safe()
        self.read_back("the safe state does not read back")
        return "safe state written and read back"

    CHECKS = (("connect", "check_connect"), ("polls", "check_polls"), ("safe state", "check_safe_state"),
              ("setpoints", "check_setpoints"), ("coils", "check_coils"), ("scaling", "check_scaling"),
              ("hold", "check_hold"), ("refusals", "check_refusals"), ("watchdog vent", "check_watchdog"))

    def run(self) -> list[Check]:
        results = []
        for name, method in self.CHECKS:
            if name != "connect" and not self.connected:
                results.append(Check(name, FAIL, "not connected"))
                continue
            results.append(self._one(name, getattr(self, method)))
        results.append(self._one("safe state at the end", self.check_end) if self.connected else
                       Check("safe state at the end", FAIL, "not connected"))
        return results

    @staticmethod
    def _one(name: str, check: Callable[[], str]) -> Check:
        try:
            detail = check()
        except CheckFailed as exc:
            return Check(name, FAIL, str(exc))
        except CheckSkipped as exc:
            return Check(name, SKIP, str(exc))
        return Check(name, PASS, detail)


def table(results: Sequence[Check]) -> str:
    width = max(len(r.name) for r in results)
    lines = [f"{'check':<{width}}  result  detail", f"{'-' * width}  ------  ------"]
    lines += [f"{r.name:<{width}}  {r.result:<6}  {r.detail}" for r in results]
    failed = [r.name for r in results if r.result == FAIL]
    lines.append(f"{len(results) - len(failed)} of {len(results)} checks passed or skipped" +
                 (f"; failed: {', '.join(failed)}" if failed else ""))
    return "\n".join(lines)


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="modbus_conformance", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="docs/modbus.md, section 'Conformance check', says what each check means.")
    ap.add_argument("--host", default="127.0.0.1", help="the device's address (Modbus TCP); default 127.0.0.1")
    ap.add_argument("--port", type=int, default=502, help="the device's TCP port; default 502")
    ap.add_argument("--device-id", type=int, default=1, help="Modbus unit id; default 1")
    ap.add_argument("--map", default=None, help="parameter file with the register map (modbus.map.*); default: the "
                                                "installed config/boards/modbus-omni.yaml")
    ap.add_argument("--scene", default="omni", help="scene name or file; default omni")
    ap.add_argument("--timeout", type=float, default=0.2, help="s, one request; default 0.2")
    ap.add_argument("--settle", type=float, default=3.0, help="s, for the sensors to reach a setpoint; default 3")
    ap.add_argument("--tolerance", type=float, default=500.0, help="Pa, measured against setpoint; default 500")
    ap.add_argument("--hold", type=float, default=2.0, help="s of polls only in the hold check; default 2")
    ap.add_argument("--watchdog", type=float, default=0.0,
                    help="s, the device's communication fail-safe; 0 (default): that check is skipped")
    ap.add_argument("--refuse-address", type=int, default=65535,
                    help="a holding register the device does not have (the refusal check); default 65535")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    from jam_model.scene import load_scene

    from .boards.modbus import make_client
    from .scene_files import resolve_scene, share_directory

    try:
        scene_file = resolve_scene(args.scene)
        scene = load_scene(scene_file)
        map_file = args.map or share_directory() / "config" / "boards" / "modbus-omni.yaml"
        register_map = load_map_file(map_file, scene)
    except Exception as exc:              # a scene or map that does not load: one line, exit 2
        print(f"modbus_conformance: {exc}", file=sys.stderr)
        return 2
    client = make_client(transport="tcp", host=args.host, port=args.port, serial_port="", baud=19200, parity="E",
                         stop_bits=1, timeout=args.timeout)
    print(f"modbus_conformance: {args.host}:{args.port} device {args.device_id}, map {map_file}, scene {scene_file}")
    try:
        results = Conformance(client, register_map, scene, device_id=args.device_id, settle=args.settle,
                              tolerance=args.tolerance, hold=args.hold, watchdog=args.watchdog,
                              refuse_address=args.refuse_address).run()
    finally:
        client.close()
    print(table(results))
    return 1 if any(r.result == FAIL for r in results) else 0


if __name__ == "__main__":
    sys.exit(main())
