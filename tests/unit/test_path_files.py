"""Path files (jam_controller.path_files): CSV and YAML of x y z [t] into waypoints and times."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jam_controller.path_files import parse_csv, parse_yaml, read_path
from jam_controller.solver.path_plan import PathInvalid

coordinate = st.floats(-0.5, 0.5, allow_nan=False)


@settings(max_examples=50, deadline=None)
@given(points=st.lists(st.tuples(coordinate, coordinate, coordinate), min_size=1, max_size=12),
       timed=st.booleans(), comma=st.booleans())
def test_a_csv_or_yaml_path_reads_back_the_numbers_written(points, timed, comma):
    times = [0.5 * k for k in range(len(points))]
    rows = [list(p) + ([t] if timed else []) for p, t in zip(points, times)]
    sep = ", " if comma else "  "
    text = "x y z" + (" t" if timed else "") + "\n# a comment\n" + "\n".join(sep.join(repr(v) for v in r)
                                                                           for r in rows) + "\n"
    for pos, t in (parse_csv(text), parse_yaml(repr(rows))):
        assert np.array_equal(pos, np.array(points, dtype=float).reshape(-1, 3))
        if timed:
            assert np.array_equal(t, np.array(times))
        else:
            assert t is None


def test_times_are_taken_relative_to_the_first_waypoint():
    _, t = parse_yaml("waypoints:\n  - [0, 0, 0.2, 3.0]\n  - [0, 0, 0.21, 4.5]\n")
    assert t.tolist() == [0.0, 1.5]


@pytest.mark.parametrize("text, reason", [
    ("", "no waypoint"), ("# only a comment\n", "no waypoint"),
    ("0 0 0.2\n0 0\n", "line 2: 2 values"), ("0 0 0.2\n0 0 0.2 1\n", "line 2: 4 values"),
    ("0 0 0.2\n0 zero 0.2\n", "line 2"), ("0 0 nan\n", "waypoint 0 is not finite"),
    ("0 0 0.2 1\n0 0 0.2 0\n", "must not decrease"),
])
def test_a_bad_csv_is_invalid_naming_the_line(text, reason):
    with pytest.raises(PathInvalid, match=reason):
        parse_csv(text)


@pytest.mark.parametrize("text, reason", [
    ("{a: 1}", "'waypoints'"), ("3", "must be a list"), ("[[0, 0, true]]", "waypoint 0"),
    ("[[0, 0, 0.2], [0, 0, '0.3']]", "waypoint 1"), ("[: bad", "not YAML"), ("[]", "no waypoint"),
    ("[[0, 0, .inf]]", "not finite"),
])
def test_a_bad_yaml_is_invalid_naming_the_item(text, reason):
    with pytest.raises(PathInvalid, match=reason):
        parse_yaml(text)


def test_files_are_read_by_their_extension(tmp_path):
    (tmp_path / "p.csv").write_text("0,0,0.2\n0,0.01,0.2\n")
    (tmp_path / "p.yaml").write_text("- [0, 0, 0.2]\n")
    assert read_path(tmp_path / "p.csv")[0].shape == (2, 3)
    assert read_path(tmp_path / "p.yaml")[0].shape == (1, 3)
    with pytest.raises(PathInvalid, match="ends in"):
        read_path(tmp_path / "p.json")
    with pytest.raises(PathInvalid, match="cannot read"):
        read_path(tmp_path / "missing.csv")
    assert not math.isnan(read_path(tmp_path / "p.csv")[0].sum())


def test_yaml_exponents_without_a_dot_are_numbers():
    pos, _ = parse_yaml("- [1e-3, -2E-2, 2e-1]\n")
    assert pos.tolist() == [[1e-3, -2e-2, 0.2]]
