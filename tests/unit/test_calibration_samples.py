"""Calibration samples (jam_controller.calibration.samples, .latency): CSV rows, the pairing of measured tips
with the states at their stamps, holds and their settling, bags as the recorder writes them, the fitted
latency; malformed CSV fuzzed."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from calibration_data import arm, board_stream, plant, plant_samples, write_bag
from jam_controller.calibration import ResidualVerdict, SampleError, fit, read_bag, read_csv, samples_from_stream
from jam_controller.calibration.excitation import Excitation, design
from jam_controller.calibration.latency import estimate_latency
from jam_controller.calibration.samples import parse_csv

HEADER = "pattern,vacuum,pressure.seg0,pressure.seg1,x,y,z"


@pytest.fixture(scope="module")
def scene():
    return arm()


def csv_text(samples, header=HEADER):
    lines = [header]
    for s in samples:
        jammed = "+".join(f for f, p in s.fiber_pressure.items() if p < 0)
        vacuum = min(s.fiber_pressure.values())
        lines.append(f"{jammed},{vacuum!r},{s.chamber_pressure['seg0']!r},{s.chamber_pressure['seg1']!r},"
                     f"{s.tip[0]!r},{s.tip[1]!r},{s.tip[2]!r}")
    return "\n".join(lines) + "\n"


def test_csv_rows_are_read_as_the_samples_they_were_written_from(scene, tmp_path):
    samples = plant_samples(scene, plant(scene), design(scene, 9))
    path = tmp_path / "tips.csv"
    path.write_text("# measured by hand\n" + csv_text(samples))
    read = read_csv(path, scene)
    assert [r.tip for r in read] == [s.tip for s in samples]
    assert [r.chamber_pressure for r in read] == [s.chamber_pressure for s in samples]
    assert [r.fiber_pressure for r in read] == [s.fiber_pressure for s in samples]
    assert read[0].source == f"{path}:3" and all(math.isnan(r.tip_std) for r in read)
    assert read[0].chain == "arm"


@pytest.mark.parametrize("text, reason", [
    ("pattern,vacuum,pressure.seg0,x,y,z\n,0,1,0,0,0.2\n", r"missing column pressure\.seg1"),
    (HEADER + "\n,0,8000,nan,0,0,0.2\n", r":2: column 'pressure.seg1' is 'nan', not a finite number"),
    (HEADER + "\n,0,8000,6000,0,0,inf\n", r"column 'z' is 'inf'"),
    (HEADER + "\n,0,8000,six,0,0,0.2\n", r"column 'pressure.seg1' must be a number, got 'six'"),
    (HEADER + ",colour\n,0,8000,6000,0,0,0.2,red\n", r"unknown column 'colour'"),
    (HEADER + "\nseg0/f9,-10000,8000,6000,0,0,0.2\n", r"fiber 'seg0/f9'"),
    (HEADER + "\nseg0/f1,-3000,8000,6000,0,0,0.2\n", r"does not jam"),
    (HEADER + "\nseg0/f1+seg0/f1,-10000,8000,6000,0,0,0.2\n", r"names a fiber twice"),
    (HEADER + "\n,0,8000,6000,0,0\n", r":2: 6 fields, the header has 7"),
    (HEADER + "\n", r"no sample rows"),
    ("# nothing\n", r"no header row"),
    (HEADER + ",std\n,0,8000,6000,0,0,0.2,-1\n", r"'std' must be >= 0"),
    (HEADER + ",chain\n,0,8000,6000,0,0,0.2,hand\n", r"chain 'hand'"),
    ("pattern,vacuum,vacuum,pressure.seg0,pressure.seg1,x,y,z\n", r"named twice"),
    (HEADER + '\n"seg0/f1,-10000,8000,6000,0,0,0.2\n', r"tips.csv:2: unexpected end of data"),
])
def test_a_bad_csv_is_one_line_naming_the_line_and_the_column(scene, text, reason):
    with pytest.raises(SampleError, match=reason) as refused:
        parse_csv(text, scene, "tips.csv")
    assert "\n" not in str(refused.value)


def test_a_csv_that_cannot_be_read_is_a_sample_error(scene, tmp_path):
    with pytest.raises(SampleError, match="cannot be read"):
        read_csv(tmp_path / "missing.csv", scene)
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"\xff\xfe\x00pattern")
    with pytest.raises(SampleError, match="cannot be read"):
        read_csv(binary, scene)


VALID_ROW = "seg0/f0+seg1/f1,-10000,8000,6000,0.15,0.04,0.18"


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rows=st.lists(st.one_of(
    st.text(max_size=60),
    st.lists(st.one_of(st.text(max_size=12), st.floats(allow_nan=True, allow_infinity=True).map(repr),
                       st.sampled_from(["seg0/f0", "seg1/f3+seg0/f2", "", "nan", "-1e309", '"', "1e5"])),
             min_size=0, max_size=9).map(",".join),
), min_size=1, max_size=6), keep_valid=st.booleans())
def test_malformed_csv_rows_give_samples_or_one_sample_error_never_another_exception(scene, rows, keep_valid):
    text = "\n".join([HEADER, *([VALID_ROW] if keep_valid else []), *rows]) + "\n"
    try:
        samples = parse_csv(text, scene, "fuzz.csv")
    except SampleError as exc:
        assert "\n" not in str(exc)
        return
    for s in samples:
        assert all(math.isfinite(v) for v in (*s.tip, *s.chamber_pressure.values(), *s.fiber_pressure.values()))


# ------------------------------------------------------------------ streams: pairing and holds
def constants(scene):
    return plant(scene).constants


EXCITATION = [Excitation(frozenset({"seg0/f0", "seg1/f1"}), {"seg0": 8e3, "seg1": 6e3}, "bend"),
              Excitation(frozenset(), {"seg0": 12e3, "seg1": 5e3}, "free"),
              Excitation(frozenset({"seg0/f2"}), {"seg0": 10e3, "seg1": 10e3}, "bend")]


def test_each_settled_hold_is_one_sample_of_its_pressures_and_mean_tip(scene):
    states, tips = board_stream(scene, constants(scene), EXCITATION, hold=0.6)
    samples = samples_from_stream(scene, states, tips, settle=0.3)
    assert len(samples) == 3
    actuator = plant(scene)
    for sample, e in zip(samples, EXCITATION):
        assert sample.count == 30                                    # 0.6 s at 100 Hz less 0.3 s of settling
        assert {f for f, p in sample.fiber_pressure.items() if p < -scene.jam_threshold} == e.jammed
        for name, p in e.pressures.items():
            assert abs(sample.chamber_pressure[name] - p) < 60.0      # the mean of the measured pressures
        true_tip = actuator.tips(sample.fiber_pressure, sample.chamber_pressure)["arm"][:3, 3]
        # 0.2 mm noise over 30 tips and 60 Pa at ~5 um/Pa at most
        assert np.linalg.norm(np.array(sample.tip) - true_tip) < 0.5e-3
        assert 0.2e-3 / math.sqrt(30) / 2 < sample.tip_std < 0.2e-3 / math.sqrt(30) * 2


def test_the_first_tips_of_a_hold_do_not_count_until_it_settled(scene):
    states, tips = board_stream(scene, constants(scene), EXCITATION, hold=0.6)
    # the first 0.3 s of each hold: tips pushed 50 mm away; they must not reach the samples
    starts = [states[0].stamp] + [b.stamp for a, b in zip(states, states[1:]) if a.command != b.command]
    moved = [type(t)(t.stamp, t.chain, (t.position[0] + 0.05, *t.position[1:]))
             if any(0 <= t.stamp - s < 0.29 for s in starts) else t for t in tips]
    clean = samples_from_stream(scene, states, tips, settle=0.3)
    dirty = samples_from_stream(scene, states, moved, settle=0.3)
    assert [s.tip for s in dirty] == [s.tip for s in clean]
    assert len(samples_from_stream(scene, states, tips, settle=0.7)) == 0      # no hold is that long


def test_late_tips_pair_with_the_state_at_their_stamp_less_the_latency(scene):
    states, tips = board_stream(scene, constants(scene), EXCITATION, hold=0.8, latency=0.4)
    late = samples_from_stream(scene, states, tips, latency=0.4)
    states0, tips0 = board_stream(scene, constants(scene), EXCITATION, hold=0.8)
    on_time = samples_from_stream(scene, states0, tips0)
    assert [s.count for s in late] == [s.count for s in on_time]
    assert np.allclose([s.tip for s in late], [s.tip for s in on_time], atol=1e-12)
    # taken as on time, tips 0.3 to 0.4 s into a hold show the previous pose (the settling covers a
    # latency shorter than itself, not this one)
    wrong = samples_from_stream(scene, states, tips, latency=0.0)
    assert np.max(np.linalg.norm(np.array([s.tip for s in wrong[1:]]) - [s.tip for s in late[1:]], axis=1)) > 1e-3
    shorter = samples_from_stream(scene, *board_stream(scene, constants(scene), EXCITATION, hold=0.8, latency=0.2))
    assert np.allclose([s.tip for s in shorter], [s.tip for s in on_time], atol=0.2e-3)


def test_the_latency_is_fitted_from_when_the_tip_moves_even_with_the_wrong_constants(scene):
    excitation = design(scene, 6, seed=2)
    states, tips = board_stream(scene, constants(scene), excitation, hold=0.4, latency=0.04)
    latency = estimate_latency(scene, states, tips)      # the scene's constants: 15 % and 1 mm off the plant's
    assert abs(latency - 0.04) <= 0.01
    states0, tips0 = board_stream(scene, constants(scene), excitation, hold=0.4)
    assert estimate_latency(scene, states0, tips0) <= 0.01


def test_settled_poses_alone_cannot_give_a_latency(scene):
    states, tips = board_stream(scene, constants(scene), EXCITATION[:1], hold=0.6)
    settled = [s for s in states if s.stamp > states[0].stamp + 0.3]
    with pytest.raises(SampleError, match="only settled poses"):
        estimate_latency(scene, settled, [t for t in tips if t.stamp > settled[0].stamp])


def test_vented_states_and_states_without_tips_give_no_sample(scene):
    states, tips = board_stream(scene, constants(scene), EXCITATION[:1], hold=0.6)
    vented = [type(s)(**{**s.__dict__, "vented": True}) for s in states]
    assert samples_from_stream(scene, vented, tips) == []
    assert samples_from_stream(scene, states, []) == []
    with pytest.raises(SampleError, match="no valve_state"):
        samples_from_stream(scene, [], tips)


# ------------------------------------------------------------------ bags
def test_a_bag_gives_the_samples_its_stream_gives(scene, tmp_path):
    states, tips = board_stream(scene, constants(scene), EXCITATION, hold=0.6)
    write_bag(tmp_path / "bag", scene, states, tips)
    bag_states, bag_tips, scene_text = read_bag(tmp_path / "bag", scene)
    assert scene_text is None and len(bag_states) == len(states) and len(bag_tips) == len(tips)
    # (a settling that ends between two tips: stamps through sec/nanosec round differently at the boundary)
    from_bag = samples_from_stream(scene, bag_states, bag_tips, settle=0.305)
    from_stream = samples_from_stream(scene, states, tips, settle=0.305)
    assert np.allclose([s.tip for s in from_bag], [s.tip for s in from_stream], atol=1e-9)
    assert {s.frame_id for s in from_bag} == {"jam_base"}


def test_a_bag_without_tip_measurements_is_refused_naming_its_topics(scene, tmp_path):
    states, tips = board_stream(scene, constants(scene), EXCITATION[:1], hold=0.3)
    write_bag(tmp_path / "bag", scene, states, tips, with_tips=False)
    with pytest.raises(SampleError, match=r"no tip measurements \(tip_pose_measured\); its topics: /jam/valve_state"):
        read_bag(tmp_path / "bag", scene)
    with pytest.raises(SampleError, match="not a rosbag2 bag"):
        read_bag(tmp_path, scene)


def test_a_fit_of_a_bags_samples_recovers_the_plant(scene, tmp_path):
    states, tips = board_stream(scene, constants(scene), design(scene, 12, seed=4), hold=0.6)
    write_bag(tmp_path / "bag", scene, states, tips)
    samples = samples_from_stream(scene, *read_bag(tmp_path / "bag", scene)[:2])
    result = fit(scene, samples, ["ogden.unit", "fiber_radius"])
    unit, radius = result.constants
    print(f"from a bag: unit {unit.value:.6g} +- {unit.std_error:.2g}, r {radius.value * 1e3:.5g} mm "
          f"+- {radius.std_error * 1e3:.2g}; rms {result.rms_after * 1e3:.3f} mm, "
          f"{result.residual_ratio:.2f} x the noise")
    assert abs(unit.value / (1.15 * scene.ogden.unit) - 1.0) < 0.002
    assert abs(radius.value - 13.5e-3) < 0.02e-3
    # the residual is what the noise explains: the tips' and the mean pressures' through the model
    assert result.verdict is ResidualVerdict.NOISE
    tips_alone = math.sqrt(np.mean([s.tip_std ** 2 for s in samples]))
    assert result.noise > 1.3 * tips_alone
