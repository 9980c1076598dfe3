"""modbus_conformance against the simulated Modbus device (every check passes) and against each
misbehaving variant of it (the check that meets the fault fails, saying why; exit status 1):
coil or register writes refused, every request refused, its own vent coil set, a coil changed by
itself, an output reset, no communication fail-safe."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from jam_controller.boards.modbus_device import SimulatedModbusDevice, free_port
from jam_controller.boards.modbus_map import load_map_file
from jam_controller.modbus_conformance import main
from jam_model.scene import load_scene

CONFIG = Path(__file__).resolve().parents[2] / "config"
OMNI = load_scene(CONFIG / "scenes" / "omni.yaml")
MAP = load_map_file(CONFIG / "boards" / "modbus-omni.yaml", OMNI)
VENT_COIL = 8
AFTER = 0.2      # s: a misbehaving variant changes its outputs this long after the host cleared its vent coil


class ChangesByItself(SimulatedModbusDevice):
    """AFTER s after every write that clears the vent coil, ``change(self)`` runs in the device's loop."""

    change = staticmethod(lambda device: None)

    async def _action(self, function_code, start_address, address, count, registers, values):
        result = await super()._action(function_code, start_address, address, count, registers, values)
        if function_code == 5 and address == VENT_COIL and values is not None and not values[0] and result is None:
            asyncio.get_running_loop().call_later(AFTER, self.change, self)
        return result


def vents_by_itself(device):
    device._vent_outputs()


def changes_coil_0(device):
    device.coils = {**device.coils, 0: not device.coils[0]}
    device._store_coils()


def resets_outputs(device):
    device.coils = {a: False for a in device.coils}
    device.holding = {a: 0 for a in device.holding}
    device._store_coils()
    device._store_holding()
    device.board.vent()


def run(device, capsys, *extra) -> tuple[int, dict[str, tuple[str, str]]]:
    """main() against ``device``: (exit status, check name -> (result, detail))."""
    rc = main(["--port", str(device.port), "--map", str(CONFIG / "boards" / "modbus-omni.yaml"), "--scene",
               str(CONFIG / "scenes" / "omni.yaml"), "--hold", "1", "--settle", "3", "--watchdog", "0.3", *extra])
    out = capsys.readouterr().out
    rows = {}
    for line in out.splitlines():
        for result in ("PASS", "FAIL", "SKIP"):
            if f"  {result}  " in line:
                name, detail = line.split(f"  {result}  ", 1)
                rows[name.strip()] = (result, detail.strip())
    assert "safe state at the end" in rows, out
    return rc, rows


@pytest.fixture
def started():
    devices = []

    def start(cls=SimulatedModbusDevice, **kwargs):
        device = cls(OMNI, MAP, noise_std=0.0, **{"watchdog": 0.3, **kwargs}).start()
        devices.append(device)
        return device
    yield start
    for device in devices:
        device.stop()


def test_the_simulated_device_passes_every_check_and_is_left_in_the_safe_state(started, capsys):
    device = started()
    rc, rows = run(device, capsys)
    assert rc == 0 and {r for r, _ in rows.values()} == {"PASS"}, rows
    assert len(rows) == 10 and "vent coil 8 set" in rows["watchdog vent"][1]
    assert device.coils[VENT_COIL] and not any(device.coils[j] for j in range(8)) and device.holding[0] == 0


def test_without_watchdog_the_check_is_skipped_and_says_so(started, capsys):
    device = started()
    rc = main(["--port", str(device.port), "--hold", "0.2"])
    out = capsys.readouterr().out
    assert rc == 0 and "watchdog vent" in out and "SKIP" in out and "no --watchdog given" in out, out


@pytest.mark.parametrize("switch, check, reason", [
    ("refuse_coil_writes", "safe state", "the device refused writing the vent coil 8"),
    ("refuse_register_writes", "safe state", "the device refused writing holding registers 0..0"),
    ("refuse_all", "polls", "the device refused reading coils 0..8"),
])
def test_a_device_that_refuses_fails_where_it_refuses(started, capsys, switch, check, reason):
    device = started()
    setattr(device, switch, True)
    rc, rows = run(device, capsys)
    assert rc == 1 and rows[check][0] == "FAIL" and reason in rows[check][1], rows
    assert rows["connect"][0] == "PASS" and rows["safe state at the end"][0] == "FAIL"


@pytest.mark.parametrize("change, reason", [
    (vents_by_itself, "the device vented by itself (vent coil 8 set)"),
    (changes_coil_0, "the device changed outputs by itself"),
    (resets_outputs, "an output reset"),
])
def test_a_device_that_changes_its_outputs_by_itself_fails_with_the_reason(started, capsys, change, reason):
    cls = type(f"Device{change.__name__}", (ChangesByItself,), {"change": staticmethod(change)})
    device = started(cls)
    rc, rows = run(device, capsys)
    failed = [(name, detail) for name, (result, detail) in rows.items() if result == "FAIL"]
    # The first check that meets the change says what it was (the ones after it may fail on it too).
    assert rc == 1 and failed and failed[0][0] in ("scaling", "hold") and reason in failed[0][1], rows
    assert all(result == "PASS" for name, (result, _) in rows.items() if name in ("connect", "polls", "safe state",
                                                                                    "setpoints", "coils"))


def test_a_device_without_a_communication_fail_safe_fails_the_watchdog_check(started, capsys):
    device = started(watchdog=0.0)
    rc, rows = run(device, capsys)
    assert rc == 1 and rows["watchdog vent"][0] == "FAIL" and "the outputs are still on" in rows["watchdog vent"][1]
    assert [name for name, (result, _) in rows.items() if result == "FAIL"] == ["watchdog vent"]


def test_no_device_fails_connect_and_every_check_after_it(capsys):
    rc = main(["--port", str(free_port()), "--timeout", "0.1"])
    out = capsys.readouterr().out
    assert rc == 1 and "connect                FAIL" in out and out.count("not connected") == 9, out


def test_help_names_the_tcp_options(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    out = capsys.readouterr().out
    assert exc.value.code == 0 and "--host" in out and "--port" in out and "--watchdog" in out
