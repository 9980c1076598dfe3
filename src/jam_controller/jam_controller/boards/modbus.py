"""``board:=modbus``: industrial valve terminals and proportional pressure regulators on Modbus
(pymodbus: TCP, or RTU on a serial port), through the register map of the parameter file
(:mod:`.modbus_map`, docs/modbus.md).

One I/O thread per board owns the client, as in :mod:`.serial`: it connects (and reconnects every
``modbus.reconnect_period`` after the link is lost), starts every session by writing the safe state
(the device's outputs are unknown after a reconnect), writes the newest command whole or writes back
what of it the device took before a refusal, and polls coils, holding and input registers at
``modbus.poll_rate``. Every poll is compared with what was written: a vent is confirmed only by a
read-back of the whole safe state (written again until then), a difference is a fault, and the
device's own vent is a board-side vent that sticks until a new command. The driver's thread only
queues commands and reads the latest measurement. Modbus has no device clock: a measurement is
stamped with the host time half-way through its poll.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Callable, Mapping

from ..faults import Fault, FaultCode
from .base import BoardReading, BoardUnavailable, WholeCommandBoard
from .channels import SUPPLY_SENSOR, Calibration, ChannelMap, declare_channel_parameters
from .link import placeholder_reading, reading_with_link_fault, start_and_wait
from .modbus_map import (MAX_READ_COILS, MAX_READ_REGISTERS, MAX_WRITE_COILS, MAX_WRITE_REGISTERS, MapError,
                         RegisterMap, spans)

__all__ = ["DeviceRefused", "LinkError", "ModbusBoard", "declare_modbus_parameters"]

REFUSAL_WINDOW = 1.0      # s: a refused request stays an active fault this long
REHANDSHAKE_AFTER = 1.0   # s: no answer for this long (and 4 link timeouts): reconnect, a new session
# The fault of a board-side vent (the device's own vent coil, its outputs at the safe state by themselves), also
# given as the reading's board_vent: the driver treats it as the board having vented itself (it sticks).
BOARD_SIDE_VENT = FaultCode.BOARD_VENTED

_MAP_ARRAYS = {  # key -> (type, description); SI units in every description
    "fibers": ("s", "scene fiber names, every one once; the lists below are in this order"),
    "fiber_coils": ("i", "coil address per fiber (0-based): 1 = sleeve to vacuum, 0 = vent"),
    "fiber_pressure_registers": ("i", "input register per fiber: measured sleeve pressure"),
    "fiber_pressure_scale": ("d", "Pa per count of the sleeve pressure registers (1 value or 1 per fiber)"),
    "fiber_pressure_offset": ("d", "Pa at count 0 of the sleeve pressure registers (Pa = offset + scale * count)"),
    "chambers": ("s", "scene chamber names, every one once; the lists below are in this order"),
    "chamber_setpoint_registers": ("i", "holding register per chamber: pressure setpoint"),
    "chamber_setpoint_scale": ("d", "Pa per count of the setpoint registers (1 value or 1 per chamber)"),
    "chamber_setpoint_offset": ("d", "Pa at count 0 of the setpoint registers"),
    "chamber_pressure_registers": ("i", "input register per chamber: measured chamber pressure"),
    "chamber_pressure_scale": ("d", "Pa per count of the chamber pressure registers"),
    "chamber_pressure_offset": ("d", "Pa at count 0 of the chamber pressure registers"),
    "vacuum_setpoint_scale": ("d", "Pa per count of the vacuum setpoint register (1 value)"),
    "vacuum_setpoint_offset": ("d", "Pa at count 0 of the vacuum setpoint register (1 value)"),
    "supply_pressure_scale": ("d", "Pa per count of the supply (reservoir) pressure register (1 value)"),
    "supply_pressure_offset": ("d", "Pa at count 0 of the supply pressure register (1 value)"),
}


class LinkError(Exception):
    """No answer (connection lost, timeout): nothing is known to be applied."""


class DeviceRefused(Exception):
    """The device answered with a Modbus exception (illegal address, value, device failure)."""


def _declare_map(node, scene) -> RegisterMap:
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.parameter import Parameter

    from jam_model.node_tools import ConfigurationError, declare

    kinds = {"s": Parameter.Type.STRING_ARRAY, "i": Parameter.Type.INTEGER_ARRAY, "d": Parameter.Type.DOUBLE_ARRAY}
    values = {}
    for key, (kind, text) in _MAP_ARRAYS.items():
        name = f"modbus.map.{key}"
        try:
            value = node.declare_parameter(name, kinds[kind], ParameterDescriptor(description=text,
                                                                                  read_only=True)).value
        except Exception as exc:
            raise ConfigurationError(f"parameter {name!r}: {exc}".splitlines()[0]) from exc
        values[key] = list(value) if value is not None else []
    for key in ("vacuum_setpoint_scale", "supply_pressure_scale"):
        values[key] = values[key] or [1.0]
    for key in ("vacuum_setpoint_offset", "supply_pressure_offset"):
        values[key] = values[key] or [0.0]
    values["vacuum_setpoint_register"] = declare(
        node, "modbus.map.vacuum_setpoint_register", -1,
        "holding register of the vacuum level for open fibers (Pa gauge via scale/offset); -1: none (the device's own)",
        low=-1, high=65535, integer=True)
    values["supply_pressure_register"] = declare(
        node, "modbus.map.supply_pressure_register", -1,
        "input register of the measured vacuum reservoir pressure (Pa gauge); -1: none (reported as 0 Pa)",
        low=-1, high=65535, integer=True)
    values["vent_coil"] = declare(node, "modbus.map.vent_coil", -1,
                                  "coil that vents every output when 1; -1: none (a vent writes the safe state)",
                                  low=-1, high=65535, integer=True)
    values["signed"] = declare(node, "modbus.map.signed", False,
                               "true: registers are int16 counts (two's complement); false: uint16")
    try:
        return RegisterMap.from_parameters(values, fiber_names=scene.fiber_names, chamber_names=scene.chamber_names,
                                           pressure_max=scene.pressure_max, vacuum_pressure=scene.vacuum_pressure)
    except MapError as exc:
        raise ConfigurationError(f"register map (modbus.map.*): {exc}") from exc


def declare_modbus_parameters(node) -> dict:
    from jam_model.node_tools import ConfigurationError, declare

    cfg = {
        "transport": declare(node, "modbus.transport", "tcp", "tcp (Modbus TCP) or rtu (Modbus RTU on modbus.serial_port)"),
        "host": declare(node, "modbus.host", "127.0.0.1", "tcp: the device's address"),
        "port": declare(node, "modbus.port", 502, "tcp: the device's TCP port", low=1, high=65535, integer=True),
        "serial_port": declare(node, "modbus.serial_port", "", "rtu: serial device (e.g. /dev/ttyUSB0)"),
        "baud": declare(node, "modbus.baud", 19200, "bit/s; rtu: line speed", low=1200, high=4_000_000, integer=True),
        "parity": declare(node, "modbus.parity", "E", "rtu: parity N, E or O (Modbus default: E)"),
        "stop_bits": declare(node, "modbus.stop_bits", 1, "rtu: stop bits, 1 or 2", low=1, high=2, integer=True),
        "device_id": declare(node, "modbus.device_id", 1, "Modbus unit/slave id of the device", low=0, high=247,
                             integer=True),
        "timeout": declare(node, "modbus.timeout", 0.05, "s; a request without an answer for this long failed",
                           low=0.001, high=10.0),
        "poll_rate": declare(node, "modbus.poll_rate", 100, "Hz; coils and registers read this often",
                             low=1, high=1000, integer=True),
        "link_timeout": declare(node, "modbus.link_timeout", 0.1,
                                "s; no answered poll for this long is a link fault (LINK_SILENT)", low=0.005, high=10.0),
        "reconnect_period": declare(node, "modbus.reconnect_period", 0.2, "s; retry a lost connection this often",
                                    low=0.01, high=60.0),
        "connect_timeout": declare(node, "modbus.connect_timeout", 5.0,
                                   "s; configure fails when the device did not answer within this", low=0.1, high=600.0),
    }
    if cfg["transport"] not in ("tcp", "rtu"):
        raise ConfigurationError(f"parameter 'modbus.transport' = {cfg['transport']!r}: use tcp or rtu")
    if cfg["parity"] not in ("N", "E", "O"):
        raise ConfigurationError(f"parameter 'modbus.parity' = {cfg['parity']!r}: use N, E or O")
    if cfg["transport"] == "rtu" and not cfg["serial_port"]:
        raise ConfigurationError("parameter 'modbus.serial_port' is empty: modbus.transport:=rtu needs the serial "
                                 "device (e.g. modbus.serial_port:=/dev/ttyUSB0)")
    return cfg


def quiet_pymodbus() -> None:
    import logging

    logging.getLogger("pymodbus").setLevel(logging.CRITICAL)


def make_client(*, transport: str, host: str, port: int, serial_port: str, baud: int, parity: str, stop_bits: int,
                timeout: float):
    """A pymodbus synchronous client (no retries: the board's loop decides what a failure means).
    pymodbus's own log is kept to CRITICAL: link problems are this board's typed faults, not log lines."""
    from pymodbus.client import ModbusSerialClient, ModbusTcpClient

    quiet_pymodbus()

    if transport == "tcp":
        return ModbusTcpClient(host, port=port, timeout=timeout, retries=0, reconnect_delay=0.0)
    return ModbusSerialClient(serial_port, baudrate=baud, parity=parity, stopbits=stop_bits, bytesize=8,
                              timeout=timeout, retries=0, reconnect_delay=0.0)


class ModbusBoard(WholeCommandBoard):
    hardware_id = "modbus valve board"

    @classmethod
    def from_node(cls, node, scene, live=None) -> "ModbusBoard":
        cfg = declare_modbus_parameters(node)
        register_map = _declare_map(node, scene)
        channel_map, calibration = declare_channel_parameters(node, [*scene.fiber_names, *scene.chamber_names])
        if any(channel_map.board_name(n) != n for n in channel_map.to_board_names):
            from jam_model.node_tools import ConfigurationError

            raise ConfigurationError("channels.scene/channels.board do not apply to board:=modbus: the register map "
                                     "(modbus.map.*) names the scene's channels with their addresses")
        return cls(scene, register_map=register_map, calibration=calibration, **cfg)

    def __init__(self, scene, *, register_map: RegisterMap, transport: str = "tcp", host: str = "127.0.0.1",
                 port: int = 502, serial_port: str = "", baud: int = 19200, parity: str = "E", stop_bits: int = 1,
                 device_id: int = 1, timeout: float = 0.05, poll_rate: int = 100, link_timeout: float = 0.1,
                 reconnect_period: float = 0.2, connect_timeout: float = 5.0, calibration: Calibration | None = None,
                 clock: Callable[[], float] = time.time, client_factory: Callable[[], object] | None = None):
        self.scene = scene
        self.fiber_names = tuple(scene.fiber_names)
        self.chamber_names = tuple(scene.chamber_names)
        self.map = register_map
        self.device_id = int(device_id)
        self.poll_period = 1.0 / poll_rate
        self.link_timeout, self.reconnect_period, self.connect_timeout = link_timeout, reconnect_period, connect_timeout
        self.calibration = calibration or Calibration()
        self.channel_map = ChannelMap()
        self.clock = clock
        self.where = f"{host}:{port}" if transport == "tcp" else f"{serial_port} (RTU, {baud} bit/s, {parity}{stop_bits})"
        self.hardware_id = f"modbus valve board at {self.where}, device {device_id}"
        self._client_factory = client_factory or (lambda: make_client(
            transport=transport, host=host, port=port, serial_port=serial_port, baud=baud, parity=parity,
            stop_bits=stop_bits, timeout=timeout))
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._session = 0
        self._refusals: deque[tuple[float, str]] = deque(maxlen=8)
        self.stats = {"polls": 0, "requests": 0, "failed_requests": 0, "link_errors": 0, "reconnects": 0,
                      "writes": 0, "refused": 0, "vent_retries": 0}
        self._reads = {"coils": spans(self.map.coil_addresses(), MAX_READ_COILS),
                       "holding": spans(self.map.holding_addresses(), MAX_READ_REGISTERS),
                       "inputs": spans(self.map.input_addresses(), MAX_READ_REGISTERS)}
        safe_coils, safe_registers = self.map.safe_state()
        if self.map.vent_coil is not None:
            safe_coils = {**safe_coils, self.map.vent_coil: True}
        self._safe_image = (safe_coils, safe_registers)    # what a confirmed vent reads back
        self._vented = threading.Event()                 # set when the last vent asked was read back
        self._reset()

    def _reset(self) -> None:
        """The state of a board that is not open (also before a second open on the same object)."""
        self._pending: tuple | None = None     # (seq, coils, registers) of the newest command not written yet
        self._acked = 0
        self._connected = False
        self._fatal: str | None = None
        self._problem = Fault(FaultCode.LINK_DOWN, f"link down: {self.where} not connected yet")
        self._reading = placeholder_reading(self.fiber_names, self.chamber_names, self._problem, self._session,
                                            self.clock)
        self._last_answer = 0.0
        self._want_vent = False                # a vent (or a session's safe state) not yet confirmed by a read-back
        self._vent_written = False             # its safe state written since it was asked (a read-back means something)
        self._vent_sequence = 0
        self._expected: tuple[dict, dict] | None = None   # (coils, holding) the device should read back
        self._last_tables: tuple[dict, dict, dict] | None = None
        self._device_vent: str | None = None   # the device vented by itself: sticks until a new command
        self._held_at_device_vent = 0          # the sequence the board held when the device vented by itself
        self._refused_command: Fault | None = None   # the newest command, refused (undone): until the next one
        self._stop.clear()
        self._wake.clear()

    # ------------------------------------------------------------------ life cycle
    def open(self) -> None:
        if self._thread is not None:
            self.close()
        self._reset()
        start_and_wait(self, self._run, f"modbus board {self.where}", lambda: (
            f"no answer from the Modbus device at {self.where} within {self.connect_timeout:g} s ({self._problem})"))

    def close(self) -> None:
        if self._thread is not None:
            deadline = time.monotonic() + 0.5            # let the last command (the vent) go out
            while (self._pending is not None or self._want_vent) and self._connected and time.monotonic() < deadline:
                time.sleep(0.002)
            self._stop.set()
            self._wake.set()
            self._thread.join(2.0)
            self._thread = None
        with self._lock:
            self._connected = False

    # ------------------------------------------------------------------ commands (driver thread)
    def apply(self, jammed: Mapping[str, bool], vacuum_pressure: float | None, setpoints: Mapping[str, float],
              sequence: int = 0) -> None:
        coils, registers = self.map.writes(jammed, vacuum_pressure, setpoints)   # MapError: nothing applied
        with self._lock:
            if not self._connected:
                raise BoardUnavailable(str(self._problem))
            if self._device_vent is not None and sequence == self._held_at_device_vent:
                raise BoardUnavailable(f"{self._device_vent}; command {sequence} is the one the device held: "
                                       f"only a new command leaves a vent of the device's own")
            self._pending = (sequence, coils, registers)
            self._want_vent = False
        self._wake.set()

    def vent(self, sequence: int = 0) -> None:
        """Queue a vent: the whole safe state, written again until a read-back confirms it
        (:attr:`vent_confirmed`; the link down: the next session starts with the safe state)."""
        with self._lock:
            self._pending = None                   # a vent replaces a command not written yet
            self._want_vent, self._vent_written = True, False
            self._vent_sequence = sequence
            self._vented.clear()
        self._wake.set()

    @property
    def vent_confirmed(self) -> bool:
        """False from a vent until the device read back the whole safe state."""
        with self._lock:
            return not self._want_vent

    def wait_vented(self, timeout: float) -> bool:
        """Wait up to ``timeout`` (s) for the last vent's read-back; True when it confirmed the safe state."""
        return self._vented.wait(timeout) and self.vent_confirmed

    def read(self) -> BoardReading:
        with self._lock:
            return self._reading

    def link_values(self) -> dict:
        """Counters for /diagnostics."""
        with self._lock:
            return {**self.stats, "session": self._session}

    # ------------------------------------------------------------------ Modbus requests (I/O thread)
    def _call(self, client, what: str, method: str, *args, **kwargs):
        from pymodbus.exceptions import ModbusException

        self.stats["requests"] += 1
        try:
            response = getattr(client, method)(*args, device_id=self.device_id, **kwargs)
        except (ModbusException, OSError, ValueError, TypeError, IndexError) as exc:   # any reply: never a dead thread
            self.stats["failed_requests"] += 1
            raise LinkError(f"{what}: {type(exc).__name__}: {exc}".splitlines()[0]) from exc
        if response.isError():
            code = getattr(response, "exception_code", None)
            from pymodbus.constants import ExcCodes

            name = ExcCodes(code).name if code in ExcCodes._value2member_map_ else f"code {code}"
            raise DeviceRefused(f"the device refused {what} ({name})")
        return response

    def _read_tables(self, client) -> tuple[dict, dict, dict]:
        coils, holding, inputs = {}, {}, {}
        for first, count in self._reads["coils"]:
            bits = self._call(client, f"reading coils {first}..{first + count - 1}", "read_coils", first,
                              count=count).bits
            if len(bits) < count:
                raise LinkError(f"coils {first}..: {len(bits)} values for {count}")
            coils.update({first + i: bool(bits[i]) for i in range(count)})
        for table, method, out in (("holding", "read_holding_registers", holding),
                                   ("inputs", "read_input_registers", inputs)):
            name = "holding" if table == "holding" else "input"
            for first, count in self._reads[table]:
                regs = self._call(client, f"reading {name} registers {first}..{first + count - 1}", method, first,
                                  count=count).registers
                if len(regs) != count:
                    raise LinkError(f"{name} registers {first}..: {len(regs)} values for {count}")
                out.update({first + i: int(regs[i]) for i in range(count)})
        return coils, holding, inputs

    def _requests(self, coils: Mapping[int, bool], registers: Mapping[int, int], vent: bool | None) -> list:
        """The write requests of (coils, registers), in order: registers (setpoints) first, then the
        coils; a vent coil is set first (vent True) or cleared last (vent False)."""
        vent_coil = self.map.vent_coil
        out = []
        if vent and vent_coil is not None:
            out.append((f"writing the vent coil {vent_coil}", "write_coil", vent_coil, True, {vent_coil: True}, {}))
        for first, count in spans(registers, MAX_WRITE_REGISTERS):
            values = {a: registers[a] for a in range(first, first + count)}
            out.append((f"writing holding registers {first}..{first + count - 1}", "write_registers", first,
                        list(values.values()), {}, values))
        for first, count in spans(coils, MAX_WRITE_COILS):
            values = {a: coils[a] for a in range(first, first + count)}
            out.append((f"writing coils {first}..{first + count - 1}", "write_coils", first, list(values.values()),
                        values, {}))
        if vent is False and vent_coil is not None:
            out.append((f"clearing the vent coil {vent_coil}", "write_coil", vent_coil, False, {vent_coil: False}, {}))
        return out

    def _write(self, client, coils: Mapping[int, bool], registers: Mapping[int, int], vent: bool | None,
               done: list | None = None) -> None:
        """Every request in order; the first refusal stops it (DeviceRefused). ``done`` gets the
        (coils, registers) of each request the device answered."""
        for what, method, address, value, wrote_coils, wrote_registers in self._requests(coils, registers, vent):
            self._call(client, what, method, address, value)
            if done is not None:
                done.append((wrote_coils, wrote_registers))
        self.stats["writes"] += 1

    def _write_safe_state(self, client) -> list[str]:
        """Every request of the safe state, whatever the device refuses (the refusals, returned, are
        faults); LinkError when the device does not answer. The read-back decides whether it holds."""
        coils, registers = self.map.safe_state()
        refusals = []
        for what, method, address, value, _, _ in self._requests(coils, registers, vent=True):
            try:
                self._call(client, what, method, address, value)
            except DeviceRefused as exc:
                refusals.append(str(exc))
        self.stats["writes"] += 1
        return refusals

    # ------------------------------------------------------------------ I/O thread
    def _set_down(self, text: str) -> None:
        with self._lock:
            was = self._connected
            self._connected = False
            self._problem = Fault(FaultCode.LINK_DOWN, f"link down: {text}")
            self._reading = reading_with_link_fault(self._reading, self._problem, connected=False, session=self._session,
                                                    stamp=self.clock(), acked_sequence=0)
            if was:
                self.stats["link_errors"] += 1

    def _refused(self, text: str, now: float) -> None:
        with self._lock:
            self.stats["refused"] += 1
            self._refusals.append((now, text))

    def _start_session(self, client) -> None:
        """Connect, write the safe state, read every mapped address once (a device that refuses one
        does not have it: on the first session that is a register map that does not fit, fatal)."""
        try:
            connected = client.connect()
        except (OSError, ValueError) as exc:        # e.g. a serial port that does not exist
            raise LinkError(f"cannot connect to {self.where}: {exc}".splitlines()[0]) from exc
        if not connected:
            raise LinkError(f"cannot connect to {self.where}")
        try:
            refusals = self._write_safe_state(client)
            if refusals and self._session == 0:
                raise DeviceRefused(refusals[0])
            tables = self._read_tables(client)
        except DeviceRefused as exc:
            if self._session == 0:
                self._fatal = f"the Modbus device at {self.where} does not fit the register map: {exc}"
                self._stop.set()
            raise LinkError(str(exc)) from exc
        now = self.clock()
        for text in refusals:
            self._refused(f"safe state of a new session: {text}", now)
        with self._lock:
            self._session += 1
            if self._session > 1:
                self.stats["reconnects"] += 1
            self._acked = 0
            self._want_vent, self._vent_written, self._vent_sequence = True, True, 0   # the read-back below confirms it
            self._expected = self._safe_copy()
            self._device_vent = None
            self._refused_command = None
            self._connected = True
            self._problem = None
        self._publish(tables, now, self.clock())

    def _run(self) -> None:
        try:
            self._loop()
        except Exception as exc:           # never a dead thread that still looks connected
            self._set_down(f"the board's I/O thread stopped: {type(exc).__name__}: {exc}".splitlines()[0])
            raise

    def _loop(self) -> None:
        client = None
        while not self._stop.is_set():
            if client is None:
                client = self._client_factory()
                try:
                    self._start_session(client)
                except LinkError as exc:
                    self._set_down(str(exc))
                    client.close()
                    client = None
                    if not self._fatal:
                        self._stop.wait(self.reconnect_period)
                    continue
            cycle_start = time.monotonic()
            try:
                self._cycle(client)
            except LinkError as exc:
                silent = self.clock() - self._last_answer
                if silent > self.link_timeout:
                    self._mark_silent(f"link silent: no answered poll for {silent:.3f} s ({exc})")
                if silent > max(REHANDSHAKE_AFTER, 4 * self.link_timeout) or not getattr(client, "connected", True):
                    self._set_down(f"{exc} (no answer for {silent:.2f} s): reconnecting")
                    client.close()
                    client = None
                    self._stop.wait(self.reconnect_period)
                    continue
            self._wake.wait(max(0.0, self.poll_period - (time.monotonic() - cycle_start)))
            self._wake.clear()
        # stopping: the last vent goes out before the connection closes
        if client is not None:
            with self._lock:
                self._pending = None          # a command still to write is not written on the way out
                want_vent = self._want_vent
            if want_vent and self._connected:
                try:
                    self._write_safe_state(client)
                except LinkError:
                    pass
            client.close()

    def _cycle(self, client) -> None:
        with self._lock:
            pending, self._pending = self._pending, None
            want_vent = self._want_vent
        if pending is not None:
            self._command(client, pending)
        elif want_vent:                       # a vent, or its retry until the read-back confirms it
            if self._vent_written:
                self.stats["vent_retries"] += 1
            now = self.clock()
            refusals = self._write_safe_state(client)     # LinkError: still wanted, written again next time
            with self._lock:
                self._vent_written = True
                self._expected = self._safe_copy()
            for text in refusals:
                self._refused(f"vent {self._vent_sequence}: {text}", now)
        t0 = self.clock()
        try:
            tables = self._read_tables(client)
        except DeviceRefused as exc:          # an exception is no measurement: a link fault at once
            with self._lock:
                self.stats["refused"] += 1
            self._mark_silent(f"link silent: the device refused a poll ({exc}); no measurement for "
                              f"{t0 - self._last_answer:.3f} s")
            raise LinkError(str(exc)) from exc
        self._publish(tables, t0, self.clock())

    def _command(self, client, pending: tuple) -> None:
        """Write one command whole, or undo what of it the device took: a refused command never stays
        half applied (the writes answered before the refusal are written back from the last poll; an
        undo the device refuses too vents)."""
        sequence, coils, registers = pending
        done: list = []
        try:
            self._write(client, coils, registers, vent=False, done=done)
        except DeviceRefused as exc:          # shown by the fault below, until the next command or a vent
            undo = self._undo(client, done)
            with self._lock:
                self.stats["refused"] += 1
                held = self._acked
                if undo is None:
                    self._refused_command = Fault(FaultCode.BOARD_REFUSED, (
                        f"board refused command {sequence} ({exc}): {len(done)} of its writes written back, the "
                        f"device holds command {held}"))
                else:
                    self._refused_command = Fault(FaultCode.BOARD_REFUSED, (
                        f"board refused command {sequence} ({exc}) and the undo ({undo}): venting"))
                    self._want_vent, self._vent_written, self._vent_sequence = True, False, held
                    self._vented.clear()
            return
        except LinkError:
            with self._lock:      # not known to be applied: again, unless a newer command or a vent came meanwhile
                if self._pending is None and not self._want_vent:
                    self._pending = pending
            raise
        with self._lock:
            exp_coils, exp_registers = self._expected if self._expected is not None else ({}, {})
            exp_coils = {**exp_coils, **coils}
            if self.map.vent_coil is not None:
                exp_coils[self.map.vent_coil] = False
            self._expected = (exp_coils, {**exp_registers, **registers})
            self._acked = sequence
            self._device_vent = None
            self._refused_command = None

    def _undo(self, client, done: list) -> str | None:
        """Write back, from the last poll, what the answered writes of a refused command changed;
        None when done, else the reason it could not be."""
        if not done:
            return None
        # (the vent coil is cleared by a command's last request: it is never among the writes before a refusal)
        polled_coils, polled_holding, _ = self._last_tables
        coils, registers = {}, {}
        for wrote_coils, wrote_registers in done:
            coils.update({a: polled_coils[a] for a in wrote_coils})
            registers.update({a: polled_holding[a] for a in wrote_registers})
        try:
            self._write(client, coils, registers, vent=None)
        except DeviceRefused as exc:
            return str(exc)
        return None

    # ------------------------------------------------------------------ read-back
    def _differences(self, coils: Mapping[int, bool], holding: Mapping[int, int],
                     expected: tuple[dict, dict]) -> list[Fault]:
        """A STUCK fault per channel (or the vent coil, the vacuum setpoint) that reads back other
        than ``expected``."""
        want_coils, want_registers = expected
        out = []
        names = {ch.output: ch.name for ch in self.map.fibers}
        for address, want in want_coils.items():
            if bool(coils.get(address)) != bool(want):
                what = f"fiber {names[address]}" if address in names else f"the vent coil {address}"
                out.append(Fault(FaultCode.STUCK, f"{what}: coil {address} reads {int(bool(coils.get(address)))}, "
                                                  f"{int(bool(want))} was written", names.get(address, "")))
        chambers = {ch.output.address: ch for ch in self.map.chambers}
        s = self.map.signed
        for address, want in want_registers.items():
            got = holding.get(address)
            if got == want:
                continue
            ch = chambers.get(address)
            reg = ch.output if ch is not None else self.map.vacuum_setpoint
            what = f"chamber {ch.name}" if ch is not None else "the vacuum setpoint"
            got_pa = "nothing" if got is None else f"{reg.to_pa(got, s):.0f} Pa"
            out.append(Fault(FaultCode.STUCK, f"{what}: holding register {address} reads {got_pa}, "
                                              f"{reg.to_pa(want, s):.0f} Pa was written", ch.name if ch else ""))
        return out

    def _safe_copy(self) -> tuple[dict, dict]:
        return dict(self._safe_image[0]), dict(self._safe_image[1])

    def _at_safe_state(self, coils: Mapping[int, bool], holding: Mapping[int, int]) -> bool:
        """Every fiber coil 0 and every chamber setpoint at 0 Pa: the device's outputs vented."""
        safe_coils, safe_registers = self.map.safe_state()
        return all(not coils.get(a) for a in safe_coils) and all(holding.get(a) == v for a, v in safe_registers.items())

    def _check(self, coils: Mapping[int, bool], holding: Mapping[int, int]) -> list[Fault]:
        """The poll against what was written (under the lock): confirms a vent, finds the device's own
        vent and every other difference; returns the faults it shows."""
        if self._want_vent:
            if not self._vent_written:        # asked after this poll's writes: the next cycle writes it
                return []
            faults = self._differences(coils, holding, self._safe_image)
            if not faults:
                self._want_vent = False
                self._acked = self._vent_sequence
                self._expected = self._safe_copy()
                self._refused_command = None          # the device holds the safe state now, not that command
                self._vented.set()
                return []
            return [Fault(f.code, f"vent not confirmed: {f.text}", f.channel) for f in faults]
        if self._expected is None:
            return []
        faults = self._differences(coils, holding, self._expected)
        if faults and self._expected == self._safe_copy() and self._pending is None:
            # Vented, and the device reads otherwise (a request that timed out and landed late, a change of
            # its own): the safe state is written again until it reads back, unless a new command waits
            # to be written (it replaces the vent, as a command does at the driver).
            self._want_vent, self._vent_written, self._vent_sequence = True, False, self._acked
            self._vented.clear()
            return [Fault(f.code, f"vent not confirmed: {f.text}", f.channel) for f in faults]
        vent_coil = self.map.vent_coil
        if faults and self._device_vent is None:
            if vent_coil is not None and coils.get(vent_coil) and not self._expected[0].get(vent_coil):
                why = f"its vent coil {vent_coil} reads 1"
            elif self._at_safe_state(coils, holding):
                why = "every fiber coil reads 0 and every chamber setpoint 0 Pa"
            else:
                why = None
            if why is not None:
                self._device_vent = f"the device vented by itself ({why}; command {self._acked} was written)"
                self._held_at_device_vent = self._acked
        if self._device_vent is not None:
            return [Fault(BOARD_SIDE_VENT, self._device_vent)]
        return faults

    def _publish(self, tables, t0: float, t1: float) -> None:
        coils, holding, inputs = tables
        values = self.map.decode(coils, holding, inputs)
        cal = self.calibration
        now = t1
        with self._lock:
            self._last_tables = tables
            faults = self._check(coils, holding)
            faults += [Fault(FaultCode.BOARD_REFUSED, text) for at, text in self._refusals if now - at < REFUSAL_WINDOW]
            if self._refused_command is not None:
                faults.append(self._refused_command)
            stamp = 0.5 * (t0 + t1)
            self._reading = BoardReading(
                time=stamp, fiber_open=values["fiber_open"],
                fiber_pressure=tuple(cal(n, p) for n, p in zip(self.fiber_names, values["fiber_pressure"])),
                chamber_setpoint=values["chamber_setpoint"],
                chamber_pressure=tuple(cal(n, p) for n, p in zip(self.chamber_names, values["chamber_pressure"])),
                supply_vacuum=cal(SUPPLY_SENSOR, values["supply"] or 0.0), faults=tuple(faults), stamp=stamp,
                acked_sequence=self._acked, connected=True, session=self._session,
                board_vent=BOARD_SIDE_VENT if self._device_vent is not None else None)
            self._last_answer = now
            self.stats["polls"] += 1

    def _mark_silent(self, text: str) -> None:
        with self._lock:
            if not self._connected:
                return
            fault = Fault(FaultCode.LINK_SILENT, text)
            self._reading = reading_with_link_fault(self._reading, fault, connected=True, session=self._session,
                                                    stamp=self._reading.stamp,
                                                    acked_sequence=self._reading.acked_sequence)
