"""The Modbus register map (pure): parameters -> map, its checks, counts <-> Pa, the example file."""

from __future__ import annotations

from pathlib import Path

import pytest

from jam_controller.boards.modbus_map import MapError, RegisterMap, Scaled, load_map_file, spans
from jam_model.scene import load_scene

CONFIG = Path(__file__).resolve().parents[2] / "config"
OMNI = load_scene(CONFIG / "scenes" / "omni.yaml")


def omni_values(**changes):
    values = RegisterMap.contiguous(OMNI.fiber_names, OMNI.chamber_names).to_parameters()
    values.update(changes)
    return values


def build(values, scene=OMNI):
    return RegisterMap.from_parameters(values, fiber_names=scene.fiber_names, chamber_names=scene.chamber_names,
                                       pressure_max=scene.pressure_max, vacuum_pressure=scene.vacuum_pressure)


def test_the_example_map_covers_the_omni_scene_with_the_documented_addresses():
    m = load_map_file(CONFIG / "boards" / "modbus-omni.yaml", OMNI)
    assert [ch.name for ch in m.fibers] == list(OMNI.fiber_names)
    assert [ch.output for ch in m.fibers] == list(range(8)) and m.vent_coil == 8
    assert [ch.measured.address for ch in m.fibers] == list(range(1, 9))
    assert m.chambers[0].output == Scaled(0, 10.0, 0.0) and m.chambers[0].measured == Scaled(0, 10.0, -100000.0)
    assert m.vacuum_setpoint == Scaled(1, -10.0, 0.0) and m.supply_pressure.address == 9
    # -10 kPa of vacuum is 1000 counts of the vacuum regulator; 8 kPa is 800 counts of the chamber's.
    coils, registers = m.writes({"seg0/f1": True}, -10e3, {"seg0": 8e3})
    assert coils == {1: True} and registers == {0: 800, 1: 1000}


def test_counts_and_pascal_round_trip_unsigned_and_signed():
    reg = Scaled(3, 2.0, -65536.0)
    assert reg.to_pa(0, False) == -65536.0 and reg.to_pa(0xFFFF, False) == 65534.0
    assert reg.count_for(-10e3, False) == 27768 and reg.to_pa(27768, False) == -10e3
    assert reg.count_for(70e3, False) is None and reg.count_for(-70e3, False) is None
    signed = Scaled(0, 1.0, 0.0)
    assert signed.count_for(-1.0, True) == 0xFFFF and signed.to_pa(0xFFFF, True) == -1.0
    assert signed.count_for(-1.0, False) is None
    assert signed.pa_range(True) == (-32768.0, 32767.0)


def test_decode_reads_every_channel_in_scene_order():
    m = build(omni_values())
    coils = {a: a == 2 for a in m.coil_addresses()}
    holding = {a: 0 for a in m.holding_addresses()}
    holding[m.chambers[0].output.address] = m.chambers[0].output.count_for(8e3, False)
    inputs = {a: m.fibers[0].measured.count_for(0.0, False) for a in m.input_addresses()}
    inputs[m.fibers[2].measured.address] = m.fibers[2].measured.count_for(-9e3, False)
    values = build(omni_values()).decode(coils, holding, inputs)
    assert values["fiber_open"] == tuple(j == 2 for j in range(8))
    assert values["fiber_pressure"][2] == -9e3 and values["fiber_pressure"][0] == 0.0
    assert values["chamber_setpoint"] == (8e3,) and values["chamber_pressure"] == (0.0,)


def test_the_safe_state_vents_every_fiber_and_sets_every_chamber_to_zero():
    m = build(omni_values())
    coils, registers = m.safe_state()
    assert coils == {j: False for j in range(8)}
    assert [m.chambers[0].output.to_pa(registers[m.chambers[0].output.address], False)] == [0.0]


@pytest.mark.parametrize("changes, words", [
    (dict(fibers=["seg0/f0"] * 8), "every scene fiber once"),
    (dict(fibers=["seg0/f9", *OMNI.fiber_names[1:]]), "unknown ['seg0/f9']"),
    (dict(fiber_coils=[0, 1, 2]), "3 addresses for 8 fibers"),
    (dict(fiber_coils=[0, 1, 2, 3, 4, 5, 6, 6]), "coil addresses [6] are used twice"),
    (dict(fiber_coils=[0, 1, 2, 3, 4, 5, 6, 70000]), "outside [0, 65535]"),
    (dict(vent_coil=3), "coil addresses [3] are used twice"),
    (dict(chamber_setpoint_scale=[0.0]), "not 0"),
    (dict(chamber_setpoint_scale=[float("nan")]), "finite"),
    (dict(fiber_pressure_scale=[1.0, 2.0]), "2 values for 8 fibers"),
    (dict(chamber_setpoint_scale=[0.1], chamber_setpoint_offset=[0.0]), "does not cover [0, pressure_max 15000] Pa"),
    (dict(chamber_setpoint_offset=[100.0]), "does not cover"),
    (dict(vacuum_setpoint_scale=[0.1], vacuum_setpoint_offset=[0.0]), "not the scene's vacuum_pressure"),
    (dict(supply_pressure_register=0), "input register addresses [0] are used twice"),
])
def test_a_map_that_does_not_fit_the_scene_or_modbus_is_refused_with_the_reason(changes, words):
    with pytest.raises(MapError) as err:
        build(omni_values(**changes))
    assert words in str(err.value)


def test_a_value_outside_its_register_is_refused_before_anything_is_written():
    m = build(omni_values())
    with pytest.raises(MapError, match="does not fit register"):
        m.writes({"seg0/f0": True}, None, {"seg0": 1e6})


def test_only_contiguous_addresses_share_a_request():
    assert spans([5, 1, 2, 3, 9, 10], 125) == [(1, 3), (5, 1), (9, 2)]
    assert spans(range(6), 4) == [(0, 4), (4, 2)]
    assert spans([], 10) == []


def test_pascal_to_count_rounds_halves_to_even_as_docs_modbus_md_says():
    reg = Scaled(0, 10.0, 0.0)
    assert reg.count_for(12345.0, False) == 1234 and reg.count_for(12355.0, False) == 1236
    assert reg.count_for(12344.9, False) == 1234 and reg.count_for(12346.0, False) == 1235
