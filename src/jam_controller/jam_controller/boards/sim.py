"""The simulated valve board (``board:=sim``): :class:`ValveBoard` on ``jam_model.pneumatics``.

Only the channels the scene has are simulated: one chamber per segment (plus the membrane's),
one vacuum line per fiber. Chamber volumes come from the scene: a segment's chamber is
pi R^2 s, with the arc length s of the pattern its fibers' valves make and the free stretch of
the scene's Ogden law (Note S3, eq 28); the membrane's cavity follows the area of its faces
(``jam_model.pneumatics.volumes``, ``docs/pneumatics.md``). For a scene with an actuator the
board also simulates the actuator with constants of its own (:mod:`.sim_plant`, ``sim.plant.*``)
and a motion-capture system on its tips, which the driver publishes on ``tip_pose_measured``.
With ``sim.plant.lock_lengths: tracked`` the plant follows every true state: while a fiber valve
switches (from its command until, once it has taken effect, every sleeve's true vacuum is on the
side of the jam threshold its valve drives it to, or LOCK_WINDOW after it took effect) the board
advances in steps of at most LOCK_STEP, so the instant a sleeve passes the threshold, and the
chamber pressure then, are resolved to a fraction of a millisecond (the lock stretch of a fiber
jammed while its chamber fills at the board's full rate is within 1e-5 of a 0.01 ms resolution).
"""

from __future__ import annotations

import math
from typing import Mapping

from jam_model.channels import fiber_channels
from jam_model.motion_capture import SimulatedMotionCapture
from jam_model.plant import Plant, PlantConstants
from jam_model.pneumatics import ChamberSpec, FiberSpec, PneumaticConfig, PneumaticSim
from jam_model.pneumatics.volumes import LinearStretch, MembraneVolume
from jam_model.scene import MEMBRANE_CHAMBER, Scene

from ..faults import Fault, FaultCode
from .base import BoardReading, ValveBoard

__all__ = ["SimulatedBoard", "declare_sim_parameters", "LOCK_STEP", "LOCK_WINDOW"]

#: s: the largest step of the simulation while a fiber valve switches (plant with tracked locks).
LOCK_STEP = 2.5e-4
#: s: the longest the fine steps go on after a fiber valve took effect, if a sleeve has not passed
#: the jam threshold by then (a sleeve line passes 5 kPa within 2 ms; a weak vacuum supply never).
LOCK_WINDOW = 0.25


_FAULT_KEYS = {"sim.fault.leak_channel": "leak_channel", "sim.fault.leak_conductance": "leak_conductance",
               "sim.fault.stuck_channel": "stuck_channel", "sim.fault.stuck_mode": "stuck_mode"}


def fault_problem(scene: Scene, faults: Mapping[str, object]) -> str | None:
    """Why a set of injected faults cannot be applied to the scene's board (None: it can)."""
    from jam_model.pneumatics import FIBER_STUCK_MODES, REGULATOR_STUCK_MODES, RESERVOIR

    chambers = [seg.name for seg in scene.segments] + ([MEMBRANE_CHAMBER] if scene.membrane is not None else [])
    fibers = list(scene.fiber_names)
    leak, stuck, mode = faults["leak_channel"], faults["stuck_channel"], faults["stuck_mode"]
    if leak and leak not in chambers + fibers + [RESERVOIR]:
        return f"unknown leak channel {leak!r}; the board has {chambers + fibers + [RESERVOIR]}"
    if stuck:
        if stuck in fibers and mode not in FIBER_STUCK_MODES:
            return f"a fiber valve sticks at {' or '.join(FIBER_STUCK_MODES)}, not {mode!r}"
        if stuck in chambers and mode not in REGULATOR_STUCK_MODES:
            return f"a chamber regulator sticks {' or '.join(REGULATOR_STUCK_MODES)}, not {mode!r}"
        if stuck not in fibers + chambers:
            return f"unknown stuck channel {stuck!r}; the board has {chambers + fibers}"
    return None


def declare_sim_parameters(node, live=None) -> dict:
    """The simulation's node parameters (descriptors with units and ranges). With ``live``
    (jam_model.node_tools.LiveParameters) the fault switches apply at run time to ``node.board``."""
    from jam_model.node_tools import ConfigurationError, declare

    p = {
        "seed": declare(node, "sim.seed", 0, "1; seed of the sensor noise (deterministic runs)",
                        low=0, high=2**31 - 1, integer=True),
        "noise_std": declare(node, "sim.noise_std", 20.0, "Pa; standard deviation of the pressure sensor noise",
                             low=0.0, high=1e4),
        "valve_delay": declare(node, "sim.valve_delay", 4e-3, "s; valve switching delay (miniature solenoid)",
                               low=0.0, high=1.0),
        "supply_pressure": declare(node, "sim.supply_pressure", 50e3,
                                   "Pa gauge; pressure of the chambers' air supply", low=1e3, high=1e6),
        "reservoir_volume": declare(node, "sim.reservoir_volume", 2e-4,
                                    "m^3; vacuum reservoir volume (0.2 L)", low=1e-7, high=1.0),
        "pump_speed": declare(node, "sim.pump_speed", 2e-4,
                              "m^3/s; vacuum pump volumetric speed (12 L/min)", low=0.0, high=1.0),
        "method": declare(node, "sim.method", "auto",
                          "integrator: auto (default: LSODA, the fastest at equal error here, where scipy's is "
                          "re-entrant, scipy >= 1.17; implicit otherwise), LSODA, implicit (Rosenbrock), Radau, BDF "
                          "(read-only)"),
    }
    faults = {}

    def switch(key: str):
        def check(value):
            return fault_problem(node.scene, {**faults, key: value})

        def apply(value):
            faults[key] = value
            if getattr(node, "board", None) is not None:
                node.board.set_faults(**faults)
        return check, apply

    descriptions = {
        "leak_channel": ("", "fault for tests: channel with a leak to atmosphere ('' none)", {}),
        "leak_conductance": (2e-10, "m^3/(s Pa); sonic conductance of the injected leak", dict(low=0.0, high=1e-5)),
        "stuck_channel": ("", "fault for tests: channel whose valve is stuck ('' none)", {}),
        "stuck_mode": ("vent", "fiber: vacuum | vent; chamber: closed | supply | exhaust", {}),
    }
    for name, key in _FAULT_KEYS.items():
        default, text, limits = descriptions[key]
        if live is None:
            faults[key] = declare(node, name, default, text, **limits)
        else:
            check, apply = switch(key)
            faults[key] = live.declare(name, default, text, apply, **limits)
    p.update(faults)
    from .sim_plant import declare_plant_parameters

    p.update(declare_plant_parameters(node, node.scene, live))
    if p["method"] not in ("auto", "implicit", "Radau", "BDF", "LSODA"):
        raise ConfigurationError(f"parameter 'sim.method' = {p['method']!r}: use auto, implicit, Radau, BDF or LSODA "
                                 f"(explicit methods are unstable at the publish step)")
    if live is not None:
        for name, key in _FAULT_KEYS.items():      # checked once all four are known
            live.add_check(name, switch(key)[0])
    return p


def segment_volume_law(scene: Scene, seg):
    """The chamber volume law of a segment: None (the board's default, the kinematic arc length of
    the pattern) for the paper's model, the equilibrium model's arc length at the scene's vacuum
    for ``segment_model: equilibrium`` (the scene's own segment model fills its own chamber)."""
    if scene.segment_model != "equilibrium":
        return None
    from jam_model.pneumatics.volumes import EquilibriumSegmentVolume

    return EquilibriumSegmentVolume(seg, scene.ogden, scene.fiber, abs(scene.vacuum_pressure), scene.pressure_max,
                                    fiber_channels(seg.name, len(seg.fiber_angles)))


class SimulatedBoard(ValveBoard):
    hardware_id = "simulated valve board"

    @classmethod
    def from_node(cls, node, scene, live=None) -> "SimulatedBoard":
        return cls(scene, **declare_sim_parameters(node, live))

    def __init__(self, scene: Scene, *, seed: int = 0, noise_std: float = 20.0, valve_delay: float = 4e-3,
                 supply_pressure: float = 50e3, reservoir_volume: float = 2e-4, pump_speed: float = 2e-4,
                 method: str = "auto", leak_channel: str = "",
                 leak_conductance: float = 2e-10, stuck_channel: str = "", stuck_mode: str = "vent",
                 plant: PlantConstants | None = None, tip_rate: float = 100.0, tip_noise_std: float = 2e-4,
                 tip_latency: float = 0.01, tip_frame=None, tip_frame_id: str = ""):
        from jam_model.errors import ModelError

        chambers = [ChamberSpec(name=seg.name, inner_radius=seg.inner_radius, length=seg.length,
                                fibers=fiber_channels(seg.name, len(seg.fiber_angles)),
                                fiber_angles=tuple(seg.fiber_angles), ogden=scene.ogden,
                                wall_thickness=seg.wall_thickness,
                                volume_law=segment_volume_law(scene, seg))
                    for seg in scene.segments]
        if scene.membrane is not None:
            m = scene.membrane
            cavity = math.pi * m.radius ** 2 * m.thickness     # m^3: a disc as deep as the bilayer
            chambers.append(ChamberSpec(name=MEMBRANE_CHAMBER, inner_radius=m.radius, length=m.thickness,
                                        volume_law=MembraneVolume(LinearStretch(1.0 / m.gain), cavity)))
        fibers = [FiberSpec(name=name) for name in scene.fiber_names]
        config = PneumaticConfig(chambers=tuple(chambers), fibers=tuple(fibers), noise_std=noise_std,
                                 valve_delay=valve_delay, supply_pressure=supply_pressure,
                                 reservoir_volume=reservoir_volume, pump_speed=pump_speed,
                                 pump_ultimate=scene.vacuum_pressure, reservoir_initial=scene.vacuum_pressure)
        self.sim = PneumaticSim(config, seed=seed, method=method)
        self.fiber_names = tuple(self.sim.fiber_names)
        self.chamber_names = tuple(self.sim.chamber_names)
        self._fault_channels: dict[str, list[str]] = {"leak": [], "stuck": []}
        self._faults: tuple[Fault, ...] = ()
        try:
            self.set_faults(leak_channel=leak_channel, leak_conductance=leak_conductance,
                            stuck_channel=stuck_channel, stuck_mode=stuck_mode)
        except ModelError as exc:
            from jam_model.node_tools import ConfigurationError

            raise ConfigurationError(f"fault injection: {exc}") from exc
        # The actuator itself and a motion-capture system on its tips (scenes with an actuator).
        self.scene = scene
        self.plant: Plant | None = None
        self.motion_capture: SimulatedMotionCapture | None = None
        self._fine_until = -math.inf       # s of simulated time: fine steps at most until then (tracked locks)
        self._valve_at = -math.inf         # s of simulated time: the last fiber command takes effect
        if scene.has("actuator"):
            try:
                self.plant = Plant(scene, plant)
                self.motion_capture = SimulatedMotionCapture(tip_rate, tip_noise_std, tip_latency, seed=(seed, 1),
                                                             frame=tip_frame, frame_id=tip_frame_id)
            except ModelError as exc:
                from jam_model.node_tools import ConfigurationError

                raise ConfigurationError(f"sim.plant: {exc}") from exc

    def set_plant(self, constants: PlantConstants) -> None:
        """Replace the plant's constants (refused with ModelError, changing nothing, if it cannot take them);
        the locks it has seen stay (the same actuator)."""
        plant = Plant(self.scene, constants)
        if self.plant is not None:
            plant.adopt(self.plant)
        self.plant = plant

    def true_tips(self) -> dict:
        """Chain name -> the plant's true tip (4, 4), m, from the noiseless pressures now (ModelError
        when the plant has no shape there); {} for a scene without an actuator."""
        if self.plant is None:
            return {}
        state = self.sim.true_state()
        return self.plant.tips(state.fiber_pressure, state.chamber_pressure)

    def set_faults(self, *, leak_channel: str = "", leak_conductance: float = 0.0, stuck_channel: str = "",
                   stuck_mode: str = "vent") -> None:
        """Replace the injected faults (the fault switches of tests); '' removes one."""
        for channel in self._fault_channels["leak"]:
            self.sim.set_leak(channel, 0.0)
        for channel in self._fault_channels["stuck"]:
            self.sim.set_stuck(channel, None)
        self._fault_channels = {"leak": [], "stuck": []}
        faults = []
        if leak_channel:
            self.sim.set_leak(leak_channel, leak_conductance)
            self._fault_channels["leak"].append(leak_channel)
            if leak_conductance > 0:
                faults.append(Fault(FaultCode.LEAK, f"leak on {leak_channel}: C = {leak_conductance:.3g} m^3/(s Pa) "
                                                    f"to atmosphere", leak_channel))
        if stuck_channel:
            self.sim.set_stuck(stuck_channel, stuck_mode)
            self._fault_channels["stuck"].append(stuck_channel)
            what = "valve" if stuck_channel in self.fiber_names else "regulator"
            at = " at" if what == "valve" else ""
            faults.append(Fault(FaultCode.STUCK, f"{what} {stuck_channel} stuck{at} {stuck_mode}", stuck_channel))
        self._faults = tuple(faults)
        self._fibers_switch()

    def _fibers_switch(self) -> None:
        """A fiber valve may switch now (after the valve delay): fine steps for a while."""
        self._valve_at = self.sim.time + self.sim.config.valve_delay
        self._fine_until = self._valve_at + LOCK_WINDOW

    def set_fibers(self, jammed: Mapping[str, bool], vacuum_pressure: float | None) -> None:
        self.sim.command(fibers_jammed=dict(jammed) if jammed else None, vacuum_level=vacuum_pressure)
        self._fibers_switch()

    def set_chambers(self, setpoints: Mapping[str, float]) -> None:
        if setpoints:
            self.sim.command(chamber_setpoints=dict(setpoints))

    def apply(self, jammed: Mapping[str, bool], vacuum_pressure: float | None,
              setpoints: Mapping[str, float], sequence: int = 0) -> None:
        # One sim.command call: it validates everything before it schedules anything.
        self.sim.command(fibers_jammed=dict(jammed) if jammed else None,
                         chamber_setpoints=dict(setpoints) if setpoints else None, vacuum_level=vacuum_pressure)
        if jammed:
            self._fibers_switch()

    def vent(self, sequence: int = 0) -> None:
        self.sim.vent_all()
        self._fibers_switch()

    def advance(self, dt: float) -> None:
        plant = self.plant
        if plant is None or not plant.tracks_locks:
            self.sim.advance(dt)
            return
        end = self.sim.time + dt
        while True:
            left = end - self.sim.time
            if left <= 1e-12 * max(1.0, abs(end)):
                break
            fine = self.sim.time < self._fine_until
            self.sim.advance(min(LOCK_STEP, left) if fine else left)
            state = self.sim.true_state()
            plant.observe(state.time, state.fiber_pressure, state.chamber_pressure)
            if fine and state.time > self._valve_at and self._fibers_settled(state):
                self._fine_until = -math.inf

    def _fibers_settled(self, state) -> bool:
        """Every sleeve's true vacuum on the side of the jam threshold its valve drives it to."""
        threshold = self.scene.jam_threshold
        return all((-state.fiber_pressure[n] > threshold) == bool(state.fiber_jammed[n]) for n in self.fiber_names)

    def read(self) -> BoardReading:
        r = self.sim.read()
        return BoardReading(
            time=r.time,
            fiber_open=tuple(bool(r.fiber_jammed[n]) for n in self.fiber_names),
            fiber_pressure=tuple(float(r.fiber_pressure[n]) for n in self.fiber_names),
            chamber_setpoint=tuple(float(r.chamber_setpoint[n]) for n in self.chamber_names),
            chamber_pressure=tuple(float(r.chamber_pressure[n]) for n in self.chamber_names),
            supply_vacuum=float(r.reservoir_pressure),
            faults=self._faults)
