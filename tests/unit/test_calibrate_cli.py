"""The calibrate tool in this process (jam_controller.calibrate): --help of each subcommand, fit on a CSV and on a
bag (scene, report, plot), and bad inputs as one line with exit 2, no traceback. Collecting against a stack is
tests/integration/test_calibration.py."""

from __future__ import annotations

import pytest

from calibration_data import SCENES, arm, board_stream, plant, plant_samples, write_bag
from jam_controller.calibrate import main
from jam_controller.calibration.collect import progress_line
from jam_controller.calibration.excitation import design
from jam_model.scene import load_scene

ARM = str(SCENES / "arm.yaml")


def write_csv(path, samples, columns=("pattern", "vacuum", "pressure.seg0", "pressure.seg1", "x", "y", "z", "std"),
              replace=None):
    lines = [",".join(columns)]
    for s in samples:
        row = {"pattern": "+".join(f for f, p in s.fiber_pressure.items() if p < 0),
               "vacuum": repr(min(s.fiber_pressure.values())), "std": repr(s.tip_std),
               **{f"pressure.{c}": repr(p) for c, p in s.chamber_pressure.items()},
               **{a: repr(v) for a, v in zip("xyz", s.tip)}}
        row.update(replace or {})
        lines.append(",".join(row[c] for c in columns))
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def samples():
    scene = arm()
    return plant_samples(scene, plant(scene), design(scene, 12))


@pytest.mark.parametrize("command", ["collect", "fit"])
def test_each_subcommand_has_help(command, capsys):
    with pytest.raises(SystemExit) as done:
        main([command, "--help"])
    assert done.value.code == 0
    text = capsys.readouterr().out
    assert f"usage: calibrate {command}" in text and "--scene" in text and "--out" in text


def test_fit_on_a_csv_writes_a_scene_that_loads_a_report_and_a_plot(samples, tmp_path, capsys):
    csv = write_csv(tmp_path / "tips.csv", samples)
    out = tmp_path / "arm_calibrated.yaml"
    assert main(["fit", "--scene", ARM, "--csv", str(csv), "--out", str(out)]) == 0
    scene = load_scene(out)
    assert scene.calibration.parameters == ("ogden.unit", "seg0.fiber_radius", "seg1.fiber_radius")   # the default
    assert abs(scene.ogden.unit / (1.15 * arm().ogden.unit) - 1.0) < 1e-3
    printed = capsys.readouterr().out
    report = (tmp_path / "arm_calibrated.report.txt").read_text()
    assert report in printed and "verdict: noise" in report and "correlation" in report
    assert "scene's constants" in report and "std error" in report
    assert (tmp_path / "arm_calibrated.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_fit_on_a_bag_takes_the_scene_kept_in_it(tmp_path, capsys):
    scene = arm()
    states, tips = board_stream(scene, plant(scene).constants, design(scene, 9, seed=3), hold=0.6)
    write_bag(tmp_path / "bag", scene, states, tips)
    import yaml

    meta_path = tmp_path / "bag" / "metadata.yaml"
    meta = yaml.safe_load(meta_path.read_text())
    meta["rosbag2_bagfile_information"]["custom_data"] = {"scene": (SCENES / "arm.yaml").read_text()}
    meta_path.write_text(yaml.safe_dump(meta))
    out = tmp_path / "cal.yaml"
    assert main(["fit", "--bag", str(tmp_path / "bag"), "--out", str(out), "--params", "ogden.unit,fiber_radius",
                 "--latency", "fit"]) == 0
    printed = capsys.readouterr().out
    assert "latency fitted" in printed
    assert load_scene(out).calibration.data.startswith(f"bag {tmp_path / 'bag'} (9 holds")


def refused(argv, capsys) -> str:
    assert main(argv) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert "\n" not in err and "Traceback" not in captured.err + captured.out
    return err


def test_a_bag_without_tip_measurements_is_one_line_and_exit_2(tmp_path, capsys):
    scene = arm()
    states, tips = board_stream(scene, plant(scene).constants, design(scene, 2), hold=0.4)
    write_bag(tmp_path / "bag", scene, states, tips, with_tips=False)
    err = refused(["fit", "--scene", ARM, "--bag", str(tmp_path / "bag"), "--out", str(tmp_path / "c.yaml")], capsys)
    assert err.startswith("calibrate fit: bag ") and "has no tip measurements" in err
    assert not (tmp_path / "c.yaml").exists()


@pytest.mark.parametrize("change, line, words", [
    ({"columns": ("pattern", "vacuum", "pressure.seg0", "x", "y", "z")}, 1, "missing column pressure.seg1"),
    ({"replace": {"z": "nan"}}, 2, "column 'z' is 'nan', not a finite number"),
    ({"replace": {"pressure.seg0": ""}}, 2, "column 'pressure.seg0' must be a number"),
])
def test_a_csv_with_a_missing_column_or_nan_is_one_line_and_exit_2(samples, tmp_path, capsys, change, line, words):
    csv = write_csv(tmp_path / "tips.csv", samples, **change)
    err = refused(["fit", "--scene", ARM, "--csv", str(csv), "--out", str(tmp_path / "c.yaml")], capsys)
    assert err.startswith(f"calibrate fit: {csv}:{line}: ") and words in err


@pytest.mark.parametrize("argv, words", [
    (["--params", "ogden.unit,wall"], "--params: unknown constant 'wall': the scene has ogden.unit,"),
    (["--params", "fiber_radius,seg0.fiber_radius"], "both set the fiber radius"),
    (["--scene", "nosuchscene"], "no scene named 'nosuchscene'"),
    (["--out", "calibrated.txt"], "a scene file ends in .yaml"),
])
def test_bad_arguments_are_one_line_and_exit_2(samples, tmp_path, capsys, argv, words):
    csv = write_csv(tmp_path / "tips.csv", samples)
    args = {"--scene": ARM, "--csv": str(csv), "--out": str(tmp_path / "c.yaml")}
    args.update(dict(zip(argv[::2], argv[1::2])))
    if args["--out"] == "calibrated.txt":
        args["--out"] = str(tmp_path / "calibrated.txt")
    err = refused(["fit", *[x for kv in args.items() for x in kv]], capsys)
    assert words in err


def test_data_that_cannot_identify_the_constants_is_refused_with_the_reason(tmp_path, capsys):
    scene = arm()
    free = plant_samples(scene, plant(scene), [e for e in design(scene, 12) if e.kind == "free"])
    csv = write_csv(tmp_path / "free.csv", free)
    err = refused(["fit", "--scene", ARM, "--csv", str(csv), "--out", str(tmp_path / "c.yaml")], capsys)
    assert "cannot identify seg0.fiber_radius, seg1.fiber_radius" in err and "bending" in err


def test_fit_without_data_or_scene_is_refused(tmp_path, capsys):
    assert "give the data" in refused(["fit", "--scene", ARM, "--out", str(tmp_path / "c.yaml")], capsys)
    csv = write_csv(tmp_path / "tips.csv", [])
    assert "give --scene" in refused(["fit", "--csv", str(csv), "--out", str(tmp_path / "c.yaml")], capsys)


def test_collect_refuses_an_existing_bag_and_a_scene_it_cannot_find(tmp_path, capsys):
    (tmp_path / "bag").mkdir()
    assert "exists" in refused(["collect", "--scene", ARM, "--out", str(tmp_path / "bag")], capsys)
    assert "no scene named" in refused(["collect", "--scene", "nosuch", "--out", str(tmp_path / "b2")], capsys)
    fiber = str(SCENES / "fiber.yaml")
    assert "no actuator segment" in refused(["collect", "--scene", fiber, "--out", str(tmp_path / "b3")], capsys)


def test_the_progress_line_says_the_time_left_from_the_mean_time_per_pose():
    assert progress_line(0, 4, 0.0, "start", width=8) == "[........] 0/4 start"
    assert progress_line(1, 4, 2.0, "seg0/f0", width=8) == "[##......] 1/4 seg0/f0, ~6 s left"
    assert progress_line(4, 4, 9.0, "done", width=8) == "[########] 4/4 done"
