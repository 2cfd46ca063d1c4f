"""Table alone: CSV and inline samples, zero-order hold and linear interpolation, errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cosim.blocks import Table
from cosim.errors import ConfigError

TIME = [0.0, 0.5, 1.0, 2.0]
VALUES = [[0.0, 10.0], [1.0, 20.0], [-1.0, 20.0], [3.0, 0.0]]


def _csv(tmp_path: Path, text: str, name: str = "table.csv") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _zoh_reference(t: np.ndarray, time: np.ndarray, values: np.ndarray) -> np.ndarray:
    """The last sample at or before each t (the first one before the table)."""
    out = np.empty((t.size, values.shape[1]))
    for n, tn in enumerate(t):
        at_or_before = [i for i in range(time.size) if time[i] <= tn + 1e-12]
        out[n] = values[at_or_before[-1] if at_or_before else 0]
    return out


def test_csv_with_header_zero_order_hold(run, tmp_path: Path) -> None:
    path = _csv(tmp_path, "time,q1,q2\n" + "".join(
        f"{t},{a},{b}\n" for t, (a, b) in zip(TIME, VALUES, strict=True)))  # fmt: skip
    r = run([Table("tab", file=path, unit="rad")], (), 3.0, 0.125)
    assert r["tab.y"].shape == (25, 2)
    want = _zoh_reference(r.time, np.array(TIME), np.array(VALUES))
    assert np.array_equal(r["tab.y"], want)
    assert r.units["tab.y"] == "rad"


def test_csv_without_header_with_comments_and_blank_lines(run, tmp_path: Path) -> None:
    path = _csv(tmp_path, "# reference\n\n0, 1.5\n 1 ,2.5\n\n# end\n2,3.5\n")
    tab = Table("tab", file=str(path))
    assert np.array_equal(tab.time, [0.0, 1.0, 2.0])
    assert np.array_equal(tab.values, [[1.5], [2.5], [3.5]])
    r = run([tab], (), 2.0, 0.5)
    assert np.array_equal(r["tab.y"][:, 0], [1.5, 1.5, 2.5, 2.5, 3.5])


def test_linear_interpolation_matches_numpy_interp(run) -> None:
    tab = Table("tab", time=TIME, values=VALUES, method="linear")
    r = run([tab], (), 3.0, 0.05)
    for c in range(2):  # np.interp also holds the end values outside the range
        want = np.interp(r.time, TIME, [row[c] for row in VALUES])
        np.testing.assert_allclose(r["tab.y"][:, c], want, rtol=0, atol=1e-14)
    assert np.array_equal(r["tab.y"][r.time >= 2.0], np.tile([3.0, 0.0], (21, 1)))


def test_end_values_are_held_outside_the_table(run) -> None:
    for method in ("zoh", "linear"):
        tab = Table("tab", time=[1.0, 2.0], values=[5.0, 7.0], method=method)
        r = run([tab], (), 3.0, 0.5)
        y = r["tab.y"][:, 0]
        assert np.all(y[r.time <= 1.0] == 5.0)
        assert np.all(y[r.time >= 2.0] == 7.0)


def test_a_repeated_time_is_a_jump(run) -> None:
    # linear ramp up to 1 at t = 1, then a jump to 5, then a ramp down
    tab = Table("tab", time=[0.0, 1.0, 1.0, 2.0], values=[0.0, 1.0, 5.0, 3.0], method="linear")
    r = run([tab], (), 2.0, 0.25)
    want = [0.0, 0.25, 0.5, 0.75, 5.0, 4.5, 4.0, 3.5, 3.0]
    np.testing.assert_allclose(r["tab.y"][:, 0], want, rtol=0, atol=1e-15)
    zoh = run([Table("tab", time=[0.0, 1.0, 1.0], values=[0.0, 1.0, 5.0])], (), 1.0, 0.5)
    assert np.array_equal(zoh["tab.y"][:, 0], [0.0, 0.0, 5.0])


def test_sample_times_reached_despite_rounding(run) -> None:
    # 3 * 0.3 == 0.8999999999999999 < 0.9: the sample at 0.9 still applies at tick 3
    r = run([Table("tab", time=[0.0, 0.9], values=[1.0, 2.0])], (), 1.2, 0.3)
    assert np.array_equal(r["tab.y"][:, 0], [1.0, 1.0, 1.0, 2.0, 2.0])


def test_one_sample_is_a_constant(run) -> None:
    r = run([Table("tab", time=[0.5], values=[[1.0, 2.0, 3.0]], method="linear")], (), 1.0, 0.5)
    assert np.array_equal(r["tab.y"], np.tile([1.0, 2.0, 3.0], (3, 1)))


# ---------------------------------------------------------------------------- errors


def _error(make) -> str:
    with pytest.raises(ConfigError) as info:
        make()
    return str(info.value)


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope.csv"
    assert _error(lambda: Table("tab", file=path)) == f"tab.file: no such file '{path}'"
    assert _error(lambda: Table("tab", file="no/such.csv")) == (
        "tab.file: no such file 'no/such.csv' (relative to the working directory)"
    )
    assert _error(lambda: Table("tab", file=tmp_path)) == f"tab.file: '{tmp_path}' is not a file"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("t,y\n0,1\n0.5,2\n0.25,3\n", "line 4: time 0.25 is before the time 0.5 on line 3 "
                                      "(time must be non-decreasing)"),
        ("0,1,2\n1,2\n", "line 2 has 2 columns but line 1 has 3 (every row needs the same "
                         "number of columns)"),
        ("t,a,b\n0,1,2\n1,2,3,4\n", "line 3 has 4 columns but line 1 has 3 (every row needs "
                                    "the same number of columns)"),
        ("0,1\n1,nan\n", "line 2, column 2: 'nan' is not finite"),
        ("0,1\n1,-inf\n", "line 2, column 2: '-inf' is not finite"),
        ("0,1\n1,abc\n", "line 2, column 2: 'abc' is not a number"),
        ("0,x\n", "line 1, column 2: 'x' is not a number"),
        ("0,1\n1,\n", "line 2, column 2 is empty"),
        ("0\n1\n", "line 1 has 1 column; a table needs a time column and at least one value "
                   "column"),
        ("time,y\n# nothing\n", "has no data rows"),
        ("", "has no data rows"),
    ],
)  # fmt: skip
def test_csv_errors_name_the_file_and_line(tmp_path: Path, text: str, message: str) -> None:
    path = _csv(tmp_path, text)
    assert _error(lambda: Table("tab", file=path)) == f"tab.file: '{path}' {message}"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"time": [0.0, 2.0, 1.0], "values": [1.0, 2.0, 3.0]},
         "tab.time: must be non-decreasing: time[2] = 1.0 < time[1] = 2.0"),
        ({"time": [0.0, 1.0], "values": [[1.0, 2.0], [3.0]]},
         "tab.values: row 1 has 1 value but row 0 has 2 (every row needs one value per "
         "channel)"),
        ({"time": [0.0, 1.0], "values": [[1.0, math.nan], [3.0, 4.0]]},
         "tab.values: must be finite (no nan or inf)"),
        ({"time": [0.0, math.nan], "values": [1.0, 2.0]},
         "tab.time: must be finite (no nan or inf)"),
        ({"time": [0.0, 1.0, 2.0], "values": [[1.0, 2.0, 3.0]]},
         "tab.values: has 1 row but time has 3 samples (one row per time sample, one column "
         "per channel)"),
        ({"time": [0.0, 1.0]}, "tab.values: must be given with time"),
        ({"values": [1.0]}, "tab.time: must be given with values"),
        ({}, "tab: needs a CSV file (file) or inline samples (time and values)"),
        ({"file": "x.csv", "time": [0.0]},
         "tab.file: give either a file or inline time and values, not both"),
        ({"file": 3}, "tab.file: must be a path (a string), got 3"),
        ({"time": [0.0], "values": [1.0], "method": "cubic"},
         "tab.method: must be one of 'zoh', 'linear', got 'cubic'"),
    ],
)  # fmt: skip
def test_inline_errors_word_for_word(kwargs: dict, message: str) -> None:
    assert _error(lambda: Table("tab", **kwargs)) == message


def test_path_parameters() -> None:
    assert Table.PATH_PARAMETERS == ("file",)
