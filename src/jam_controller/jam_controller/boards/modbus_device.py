"""A simulated Modbus valve terminal: pymodbus's own TCP server with the pneumatic simulation of
``board:=sim`` behind it, through a register map (tests, benchmarks, trying a map without hardware).

The simulation advances in real time in the server's event loop (every ``step`` s). A write of
coils or holding registers is applied to the simulation as a whole command (a value the simulation
refuses is answered with ILLEGAL_VALUE and not stored); while the vent coil is 1 every output is
vented and writes are only stored. A read of input registers returns the simulation's latest
measurement. ``watchdog`` (s, 0: off): no request for this long vents the device, as the
communication fail-safe of an industrial valve terminal does.

Fault switches (a device that misbehaves as real ones do), set from any thread:
``refuse_coil_writes`` / ``refuse_register_writes`` (those writes answered DEVICE_FAILURE, nothing
stored), ``refuse_all`` (every request answered DEVICE_FAILURE); changes the device makes by itself:
:meth:`vent_by_itself` (its own vent coil set, as an e-stop or its fail-safe does),
:meth:`set_coils_by_itself`, :meth:`set_holding_by_itself`, :meth:`reset_outputs` (every coil and
holding register 0, as after a power cycle of its output stage).

    device = SimulatedModbusDevice(scene, RegisterMap.contiguous(scene.fiber_names, scene.chamber_names))
    device.start()            # device.port: the TCP port on 127.0.0.1
    ...
    device.stop()
"""

from __future__ import annotations

import asyncio
import socket
import threading
import time

from .modbus_map import RegisterMap
from .sim import SimulatedBoard

__all__ = ["SimulatedModbusDevice", "free_port"]


def free_port(host: str = "127.0.0.1") -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def _bits_block(addresses):
    from pymodbus.simulator import DataType, SimData

    top = max(addresses, default=0)
    return [SimData(0, count=top // 16 + 2, values=False, datatype=DataType.BITS)]


def _register_block(addresses, initial: dict[int, int]):
    from pymodbus.simulator import DataType, SimData

    top = max(addresses, default=0)
    return [SimData(0, values=[initial.get(a, 0) for a in range(top + 1)], datatype=DataType.REGISTERS)]


class SimulatedModbusDevice:
    def __init__(self, scene, register_map: RegisterMap, *, host: str = "127.0.0.1", port: int | None = None,
                 device_id: int = 1, step: float = 0.005, watchdog: float = 0.0, **sim):
        self.scene = scene
        self.map = register_map
        self.host, self.port = host, port if port is not None else free_port(host)
        self.device_id = device_id
        self.step, self.watchdog = step, watchdog
        self.board = SimulatedBoard(scene, **sim)
        coils, holding = register_map.safe_state()
        self.coils: dict[int, bool] = {a: False for a in register_map.coil_addresses()} | coils
        if register_map.vent_coil is not None:
            self.coils[register_map.vent_coil] = True
        self.holding: dict[int, int] = {a: 0 for a in register_map.holding_addresses()} | holding
        if register_map.vacuum_setpoint is not None:
            self.holding[register_map.vacuum_setpoint.address] = register_map.vacuum_setpoint.count_for(
                scene.vacuum_pressure, register_map.signed) or 0
        self.refuse_coil_writes = False
        self.refuse_register_writes = False
        self.refuse_all = False
        self.requests = 0
        self.refused = 0
        self.watchdog_vents = 0
        self._last_request = time.monotonic()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._server = None
        self._ticker = None
        self._ready = threading.Event()
        self._error: BaseException | None = None

    # ------------------------------------------------------------------ start and stop
    def start(self, timeout: float = 5.0) -> "SimulatedModbusDevice":
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._serve, name=f"modbus device :{self.port}", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout) or self._error is not None:
            self.stop()
            raise RuntimeError(f"the simulated Modbus device did not start on {self.host}:{self.port}: {self._error}")
        return self

    def _serve(self) -> None:
        asyncio.set_event_loop(self._loop)
        try:
            self._loop.run_until_complete(self._start())
        except BaseException as exc:      # reported by start()
            self._error = exc
            self._ready.set()
            return
        self._ready.set()
        self._loop.run_forever()
        self._loop.close()

    async def _start(self) -> None:
        from pymodbus.server import ModbusTcpServer
        from pymodbus.simulator import SimDevice

        from .modbus import quiet_pymodbus

        quiet_pymodbus()

        m = self.map
        inputs = {a: 0 for a in m.input_addresses()}
        device = SimDevice(id=self.device_id, simdata=(
            _bits_block(m.coil_addresses()), _bits_block([0]),
            _register_block(m.holding_addresses(), self.holding), _register_block(m.input_addresses(), inputs)),
            action=self._action)
        # The coils' initial image (the SimData block starts all False).
        self._server = ModbusTcpServer(device, address=(self.host, self.port))
        runtime = self._server.context.devices[self.device_id]
        start, _, registers, _ = runtime.block["c"]
        for address, value in self.coils.items():
            if value:
                registers[address // 16 - start] |= 1 << (address % 16)
        await self._server.serve_forever(background=True)
        self._ticker = asyncio.ensure_future(self._advance())

    def stop(self) -> None:
        loop = self._loop
        if loop is None:
            return
        if self._thread is not None and self._thread.is_alive():
            async def shutdown():
                if self._ticker is not None:
                    self._ticker.cancel()
                if self._server is not None:
                    await self._server.shutdown()
            try:
                asyncio.run_coroutine_threadsafe(shutdown(), loop).result(5.0)
            except Exception:
                pass
            loop.call_soon_threadsafe(loop.stop)
            self._thread.join(5.0)
        self._loop = self._thread = None

    # ------------------------------------------------------------------ the device
    async def _advance(self) -> None:
        last = time.monotonic()
        while True:
            await asyncio.sleep(self.step)
            now = time.monotonic()
            if self.watchdog > 0 and now - self._last_request > self.watchdog and not self._vented():
                self._vent_outputs()
                self.watchdog_vents += 1
            self.board.advance(min(now - last, 0.05))
            last = now

    def _vent_outputs(self) -> None:
        self.board.vent()
        self.coils.update({ch.output: False for ch in self.map.fibers})
        if self.map.vent_coil is not None:
            self.coils[self.map.vent_coil] = True
        self._store_coils()

    # ------------------------------------------------------------------ changes the device makes by itself
    def _in_loop(self, change) -> None:
        """Run ``change()`` in the server's event loop (between requests) and wait for it."""
        async def run():
            change()
        asyncio.run_coroutine_threadsafe(run(), self._loop).result(5.0)

    def vent_by_itself(self) -> None:
        """The device vents every output and sets its own vent coil (an e-stop, its own fail-safe)."""
        self._in_loop(self._vent_outputs)

    def set_coils_by_itself(self, coils: dict[int, bool]) -> None:
        """The device changes coils without a request (a local panel, a program of its own)."""
        def change():
            self.coils = {**self.coils, **{a: bool(v) for a, v in coils.items()}}
            self._store_coils()
            self._apply(self.coils, self.holding)
        self._in_loop(change)

    def set_holding_by_itself(self, holding: dict[int, int]) -> None:
        """The device changes holding registers (setpoints) without a request."""
        def change():
            self.holding = {**self.holding, **{a: int(v) for a, v in holding.items()}}
            self._store_holding()
            self._apply(self.coils, self.holding)
        self._in_loop(change)

    def reset_outputs(self) -> None:
        """Every coil and holding register back to 0 (an output stage that restarted): every valve to
        atmosphere, every regulator at count 0, the vent coil 0."""
        def change():
            self.coils = {a: False for a in self.coils}
            self.holding = {a: 0 for a in self.holding}
            self._store_coils()
            self._store_holding()
            self.board.vent()
        self._in_loop(change)

    def _store_holding(self) -> None:
        runtime = self._server.context.devices[self.device_id]
        start, _, registers, _ = runtime.block["h"]
        for address, value in self.holding.items():
            registers[address - start] = value & 0xFFFF

    def _vented(self) -> bool:
        vc = self.map.vent_coil
        return vc is not None and self.coils.get(vc, False)

    def _store_coils(self) -> None:
        runtime = self._server.context.devices[self.device_id]
        start, _, registers, _ = runtime.block["c"]
        for address, value in self.coils.items():
            bit = 1 << (address % 16)
            index = address // 16 - start
            registers[index] = (registers[index] | bit) if value else (registers[index] & ~bit)

    async def _action(self, function_code, start_address, address, count, registers, values):
        from pymodbus.constants import ExcCodes

        self.requests += 1
        self._last_request = time.monotonic()
        if self.refuse_all or (values is not None and (
                (function_code in (5, 15) and self.refuse_coil_writes) or
                (function_code in (6, 16) and self.refuse_register_writes))):
            self.refused += 1
            return ExcCodes.DEVICE_FAILURE
        if function_code == 4:                     # read input registers: the latest measurement
            self._fill_inputs(start_address, registers)
            return None
        if values is None:
            return None
        if function_code in (5, 15):
            new_coils = dict(self.coils)
            new_coils.update({address + i: bool(v) for i, v in enumerate(values)})
            new_holding = self.holding
        elif function_code in (6, 16):
            new_holding = dict(self.holding)
            new_holding.update({address + i: int(v) for i, v in enumerate(values)})
            new_coils = self.coils
        else:
            return None
        try:
            self._apply(new_coils, new_holding)
        except ValueError:
            self.refused += 1
            return ExcCodes.ILLEGAL_VALUE
        self.coils, self.holding = new_coils, new_holding
        return None

    def _apply(self, coils: dict, holding: dict) -> None:
        from jam_model.errors import ModelError

        m, s = self.map, self.map.signed
        if m.vent_coil is not None and coils.get(m.vent_coil, False):
            self.board.vent()
            return
        jammed = {ch.name: bool(coils.get(ch.output, False)) for ch in m.fibers}
        setpoints = {ch.name: ch.output.to_pa(holding.get(ch.output.address, 0), s) for ch in m.chambers}
        vacuum = None if m.vacuum_setpoint is None else m.vacuum_setpoint.to_pa(holding[m.vacuum_setpoint.address], s)
        if vacuum is not None and vacuum >= 0:
            vacuum = None
        try:
            self.board.apply(jammed, vacuum, setpoints)
        except ModelError as exc:
            raise ValueError(str(exc)) from exc

    def _fill_inputs(self, start: int, registers: list) -> None:
        m, s = self.map, self.map.signed
        r = self.board.read()
        fibers = dict(zip(self.board.fiber_names, r.fiber_pressure))
        chambers = dict(zip(self.board.chamber_names, r.chamber_pressure))
        values = [(ch.measured, fibers[ch.name]) for ch in m.fibers]
        values += [(ch.measured, chambers[ch.name]) for ch in m.chambers]
        if m.supply_pressure is not None:
            values.append((m.supply_pressure, r.supply_vacuum))
        for reg, pa in values:
            low, high = reg.pa_range(s)
            count = reg.count_for(min(max(pa, low), high), s)
            registers[reg.address - start] = count if count is not None else 0
