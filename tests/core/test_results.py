"""Results: signal access, validation, and exact round trips through npz, CSV and MAT."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from cosim.core.results import Results, UnknownSignalError
from cosim.errors import ConfigError, CosimError, InputError

N = 257
DT = 1.0 / 1024.0
DIAGRAM_TEXT = 'connections = ["src.y -> arm.tau"]\n\n[simulation]\nt_end = 0.25\n'


def _blocks(seed: int) -> dict[str, np.ndarray]:
    """Independent per-signal arrays: widths 1, 3 and 6."""
    rng = np.random.default_rng(seed)
    return {
        "src.y": rng.standard_normal((N, 1)),
        "pid.u": rng.standard_normal((N, 3)) * 1e3,
        "arm.q": rng.uniform(-np.pi, np.pi, (N, 6)),
    }


def _make(seed: int = 1, *, complete: bool = True, error: str | None = None) -> Results:
    parts = _blocks(seed)
    data = np.column_stack(list(parts.values()))
    signals = {"src.y": (0, 1), "pid.u": (1, 3), "arm.q": (4, 6)}
    return Results(
        np.arange(N) * DT,
        data,
        signals,
        units={"arm.q": "rad", "pid.u": "N m"},
        metadata={
            "name": "demo",
            "diagram": DIAGRAM_TEXT,
            "version": "0.1.0",
            "dt": DT,
            "ticks": N,
            "scheme": "gauss-seidel",
            "wall_time": 0.123,
        },
        complete=complete,
        error=error,
    )


def _hard_values(seed: int, shape: tuple[int, int]) -> np.ndarray:
    """Finite doubles from random bit patterns (every exponent), plus the awkward ones."""
    rng = np.random.default_rng(seed)
    x = rng.integers(0, 2**64, size=shape, dtype=np.uint64).view(np.float64).copy()
    bad = ~np.isfinite(x)
    x[bad] = rng.standard_normal(int(bad.sum()))
    flat = x.reshape(-1)
    flat[:8] = [np.inf, -np.inf, np.nan, -0.0, 5e-324, 2.2250738585072014e-308, 0.1, 1e308]
    return x


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


# --------------------------------------------------------------------------- access


def test_signal_views_match_the_arrays_they_were_built_from():
    parts = _blocks(1)
    r = _make(1)
    assert r.time.shape == (N,)
    np.testing.assert_array_equal(r.time, np.arange(N) / 1024.0)
    for name, block in parts.items():
        got = r[name]
        assert got.shape == block.shape
        np.testing.assert_array_equal(got, block)
        assert np.shares_memory(got, r.data)
    assert r["src.y"].shape == (N, 1)
    for i in range(6):
        got = r[f"arm.q[{i}]"]
        assert got.shape == (N,)
        np.testing.assert_array_equal(got, parts["arm.q"][:, i])
    np.testing.assert_array_equal(r["src.y[0]"], parts["src.y"][:, 0])


def test_results_are_read_only():
    r = _make()
    with pytest.raises(ValueError, match="read-only"):
        r["arm.q"][0, 0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        r.time[0] = 1.0


def test_float64_data_is_not_copied():
    data = np.zeros((4, 2))
    r = Results(np.arange(4.0), data, {"a.y": (0, 2)})
    assert np.shares_memory(r.data, data)
    data[1, 1] = 7.0  # the master's buffer, seen through the view
    assert r["a.y[1]"][1] == 7.0


def test_columns_names_len_contains_units_metadata():
    r = _make()
    assert r.columns() == [
        "src.y[0]",
        "pid.u[0]",
        "pid.u[1]",
        "pid.u[2]",
        *[f"arm.q[{i}]" for i in range(6)],
    ]
    assert r.names == ("src.y", "pid.u", "arm.q")
    assert len(r) == N
    assert "arm.q" in r
    assert "arm.q[5]" in r
    assert "arm.q[6]" not in r
    assert "arm.qq" not in r
    assert 3 not in r
    assert dict(r.units) == {"arm.q": "rad", "pid.u": "N m"}
    assert r.metadata["diagram"] == DIAGRAM_TEXT
    assert r.width("pid.u") == 3
    assert r.complete is True
    assert r.error is None


def test_names_follow_the_columns_whatever_the_mapping_order():
    r = Results(np.arange(2.0), np.arange(8.0).reshape(2, 4), {"b.y": (1, 3), "a.y": (0, 1)})
    assert r.names == ("a.y", "b.y")
    assert r.columns() == ["a.y[0]", "b.y[0]", "b.y[1]", "b.y[2]"]
    np.testing.assert_array_equal(r["b.y[0]"], [1.0, 5.0])


def _selections() -> Results:
    """What the master builds for record=["src.y", "arm.q[1:4]", "pid.u[2]", "arm.qd"]."""
    rng = np.random.default_rng(7)
    data = rng.standard_normal((N, 1 + 3 + 1 + 6))
    return Results(
        np.arange(N) * DT,
        data,
        {"src.y": (0, 1), "arm.q[1:4]": (1, 3), "pid.u[2]": (4, 1), "arm.qd": (5, 6)},
        units={"arm.q[1:4]": "rad", "arm.qd": "rad/s"},
    )


def test_channel_selections_use_the_ports_channel_numbers():
    r = _selections()
    d = r.data
    assert r.names == ("src.y", "arm.q[1:4]", "pid.u[2]", "arm.qd")
    assert r.columns() == [
        "src.y[0]",
        "arm.q[1]",
        "arm.q[2]",
        "arm.q[3]",
        "pid.u[2]",
        *[f"arm.qd[{i}]" for i in range(6)],
    ]
    np.testing.assert_array_equal(r["arm.q[1:4]"], d[:, 1:4])
    np.testing.assert_array_equal(r["arm.q[1]"], d[:, 1])
    np.testing.assert_array_equal(r["arm.q[3]"], d[:, 3])
    np.testing.assert_array_equal(r["arm.q[2:4]"], d[:, 2:4])
    assert r["pid.u[2]"].shape == (N,)
    np.testing.assert_array_equal(r["pid.u[2]"], d[:, 4])
    np.testing.assert_array_equal(r["arm.qd[1:3]"], d[:, 6:8])  # slice of a whole port
    assert r.column_range("arm.q[2]") == range(2, 3)
    assert r.column_range("arm.qd") == range(5, 11)
    assert r.width("arm.q[1:4]") == 3
    assert "arm.q[3]" in r
    assert "arm.q[0]" not in r
    assert "arm.q" not in r
    assert "arm.qd[0:6]" in r
    assert "arm.qd[0:7]" not in r


@pytest.mark.parametrize(
    ("key", "message"),
    [
        ("arm.q[0]", "channel 0 of 'arm.q' not recorded (recorded: arm.q[1:4])"),
        ("arm.q[0:2]", "channels 0..1 of 'arm.q' not recorded (recorded: arm.q[1:4])"),
        ("arm.q", "unknown signal 'arm.q' (did you mean 'arm.qd'?)"),
        ("arm.qd[4:9]", "signal 'arm.qd' has 6 channels (0..5); no channels 4..8"),
        ("arm.qd[4:2]", "'arm.qd[4:2]': empty channel range (need i < j in [i:j])"),
        ("pid.u[1]", "channel 1 of 'pid.u' not recorded (recorded: pid.u[2])"),
        ("pid.uu[1]", "unknown signal 'pid.uu[1]' (did you mean 'pid.u[1]'?)"),
    ],
)
def test_channel_selection_errors_word_for_word(key, message):
    with pytest.raises(UnknownSignalError) as info:
        _selections()[key]
    assert str(info.value) == message


@pytest.mark.parametrize("fmt", ["npz", "csv", "mat"])
def test_channel_selections_round_trip(tmp_path, fmt):
    r = _selections()
    back = Results.load(r.save(tmp_path / f"sel.{fmt}"))
    _same(r, back)
    np.testing.assert_array_equal(_bits(back["arm.q[2]"]), _bits(r.data[:, 2]))


def test_iterating_a_results_is_refused():
    with pytest.raises(TypeError):
        iter(_make())


@pytest.mark.parametrize(
    ("key", "message"),
    [
        ("arm.qq", "unknown signal 'arm.qq' (did you mean 'arm.q'?)"),
        ("arm.qq[2]", "unknown signal 'arm.qq[2]' (did you mean 'arm.q[2]'?)"),
        ("arm.q[6]", "signal 'arm.q' has 6 channels (0..5); no channel 6"),
        ("src.y[1]", "signal 'src.y' has 1 channel (0..0); no channel 1"),
        ("zzz", "unknown signal 'zzz' (recorded: src.y, pid.u, arm.q)"),
        ("arm.q[-1]", "unknown signal 'arm.q[-1]' (did you mean 'arm.q'?)"),
        (3, "signal names are strings like 'block.port', got int"),
    ],
)
def test_unknown_signal_errors_word_for_word(key, message):
    r = _make()
    with pytest.raises(UnknownSignalError) as info:
        r[key]
    assert str(info.value) == message
    assert isinstance(info.value, CosimError)
    assert isinstance(info.value, KeyError)


def test_unknown_signal_without_any_recorded():
    r = Results(np.arange(3.0), np.empty((3, 0)), {})
    with pytest.raises(
        KeyError, match=re.escape("unknown signal 'a.y' (no signals were recorded)")
    ):
        r["a.y"]
    assert r.columns() == []


def test_repr_names_size_span_signals_and_state():
    text = repr(_make(complete=False, error="block 'pid' raised ZeroDivisionError at tick 9"))
    first, *rest = text.splitlines()
    assert first == (
        "<Results: 257 samples, t = 0 .. 0.25 s, 3 signals (10 columns), "
        "INCOMPLETE: block 'pid' raised ZeroDivisionError at tick 9>"
    )
    assert rest == ["  src.y  width 1", "  pid.u  width 3  [N m]", "  arm.q  width 6  [rad]"]


# --------------------------------------------------------------------------- validation

_T = np.arange(3.0)
_D = np.zeros((3, 4))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"time": np.zeros((3, 1))}, "time: expected shape (N,), got (3, 1)"),
        ({"data": np.zeros((2, 4))}, "data: expected shape (N, W) with N = 3, got (2, 4)"),
        (
            {"time": [0.0, 1.0, 1.0]},
            "time: must be strictly increasing; sample 2 (1.0) follows 1.0",
        ),
        ({"time": [0.0, np.nan, 2.0]}, "time: contains NaN or inf"),
        ({"data": [["a"] * 4] * 3}, "data: expected a float array"),
        (
            {"signals": {"a.y": (0, 2), "b.y": (1, 2)}},
            "signals: 'b.y' (columns 1..2) overlaps 'a.y' (columns ..1)",
        ),
        ({"signals": {"a.y": (0, 1), "b.y": (2, 2)}}, "signals: columns 1..1 belong to no signal"),
        ({"signals": {"a.y": (0, 3)}}, "signals: columns 3..3 belong to no signal"),
        ({"signals": {"a.y": (0, 5)}}, "signals: 'a.y' ends at column 4 but data has 4 columns"),
        ({"signals": {"a.y": (0, 0), "b.y": (0, 4)}}, "signals['a.y']: need offset >= 0"),
        ({"signals": {"a.y": (0.0, 4)}}, "signals['a.y']: expected (offset, width) integers"),
        ({"signals": {"a.y": (True, 4)}}, "signals['a.y']: expected (offset, width) integers"),
        ({"signals": {"ay": (0, 4)}}, "signals: invalid name 'ay' (expected 'block.port'"),
        (
            {"signals": {"a.y[0]": (0, 4)}},
            "signals['a.y[0]']: the name selects 1 channel but the width is 4",
        ),
        (
            {"signals": {"a.y[2:4]": (0, 4)}},
            "signals['a.y[2:4]']: the name selects 2 channels but the width is 4",
        ),
        (
            {"signals": {"a.y[3:1]": (0, 4)}},
            "signals['a.y[3:1]']: the name selects 0 channels but the width is 4",
        ),
        ({"signals": {"a.y[x]": (0, 4)}}, "signals: invalid name 'a.y[x]'"),
        ({"signals": {"a.y[-1]": (0, 4)}}, "signals: invalid name 'a.y[-1]'"),
        ({"signals": {"a:b.y": (0, 4)}}, "signals: invalid name 'a:b.y'"),
        ({"signals": {"a.b.c": (0, 4)}}, "signals: invalid name 'a.b.c'"),
        ({"signals": {"a.y z": (0, 4)}}, "signals: invalid name 'a.y z'"),
        ({"units": {"a.yy": "rad"}}, "units: unknown signal 'a.yy' (did you mean 'a.y'?)"),
        ({"units": {"a.y": 1}}, "units['a.y']: expected a str, got int"),
        ({"metadata": {"f": object()}}, "metadata['f']: not JSON-serializable (object is not"),
        ({"metadata": {1: 2}}, "metadata: keys must be str, got 1"),
        ({"error": "boom"}, "error: a complete result carries no error (got one)"),
        ({"complete": False}, "error: an incomplete result needs the reason it stopped"),
        ({"complete": 0}, "complete: expected a bool, got int"),
    ],
)
def test_construction_errors_word_for_word(kwargs, message):
    args = {"time": _T, "data": _D, "signals": {"a.y": (0, 4)}, **kwargs}
    with pytest.raises(InputError) as info:
        Results(**args)
    assert str(info.value).startswith(message), str(info.value)


def test_metadata_is_stored_in_its_json_form():
    r = Results(
        _T,
        _D,
        {"a.y": (0, 4)},
        metadata={"dt": np.float64(0.5), "ticks": np.int64(3), "shape": (2, 3), "v": np.ones(2)},
    )
    assert dict(r.metadata) == {"dt": 0.5, "ticks": 3, "shape": [2, 3], "v": [1.0, 1.0]}
    assert type(r.metadata["ticks"]) is int


# --------------------------------------------------------------------------- files

FORMATS = ["npz", "csv", "mat"]


def _same(a: Results, b: Results) -> None:
    """Every field equal; arrays bitwise (NaN payloads aside for CSV, see its test)."""
    np.testing.assert_array_equal(_bits(a.time), _bits(b.time))
    np.testing.assert_array_equal(_bits(a.data), _bits(b.data))
    assert a.data.shape == b.data.shape
    assert dict(a.signals) == dict(b.signals)
    assert a.names == b.names
    assert dict(a.units) == dict(b.units)
    assert dict(a.metadata) == dict(b.metadata)
    assert a.complete == b.complete
    assert a.error == b.error


def _hard_results(seed: int, **kwargs) -> Results:
    data = _hard_values(seed, (N, 10))
    return Results(
        np.arange(N) * 0.1,  # 0.30000000000000004 and friends: repr must keep every digit
        data,
        {"src.y": (0, 1), "pid.u": (1, 3), "arm.q": (4, 6)},
        units={"arm.q": "rad", "pid.u": "N m", "src.y": "m/s²"},
        metadata={"name": "hard", "diagram": DIAGRAM_TEXT + "# µ ° ²\n", "nested": {"a": [1, 2]}},
        **kwargs,
    )


@pytest.mark.parametrize("fmt", FORMATS)
def test_round_trip_is_exact(tmp_path, fmt):
    r = _hard_results(3)
    path = r.save(tmp_path / f"run.{fmt}")
    assert path == tmp_path / f"run.{fmt}"
    back = Results.load(path)
    _same(r, back)
    for i in range(6):
        np.testing.assert_array_equal(_bits(back[f"arm.q[{i}]"]), _bits(r.data[:, 4 + i]))


@pytest.mark.parametrize("fmt", ["npz", "mat"])
def test_binary_formats_keep_nan_payloads(tmp_path, fmt):
    data = np.zeros((2, 1))
    data.view(np.uint64)[0, 0] = 0x7FF0_0000_0000_0001  # a signalling NaN
    r = Results(np.arange(2.0), data, {"a.y": (0, 1)})
    back = Results.load(r.save(tmp_path / f"x.{fmt}"))
    assert back.data.view(np.uint64)[0, 0] == 0x7FF0_0000_0000_0001


@pytest.mark.parametrize("fmt", FORMATS)
def test_incomplete_mark_survives(tmp_path, fmt):
    msg = "block 'arm' port 'q' produced NaN at tick 17 (t = 0.0166015625 s)"
    r = _make(4, complete=False, error=msg)
    back = Results.load(r.save(tmp_path / "out" / f"run.{fmt}"))
    assert back.complete is False
    assert back.error == msg
    _same(r, back)


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize(("n", "w"), [(0, 0), (0, 3), (4, 0)])
def test_empty_results_round_trip(tmp_path, fmt, n, w):
    signals = {"a.y": (0, w)} if w else {}
    r = Results(np.arange(n) * 0.5, np.zeros((n, w)), signals, complete=False, error="stopped")
    back = Results.load(r.save(tmp_path / f"e.{fmt}"))
    _same(r, back)


def test_save_creates_parents_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "a" / "b" / "run.npz"
    _make().save(target)
    assert sorted(p.name for p in target.parent.iterdir()) == ["run.npz"]


def test_explicit_format_overrides_the_suffix(tmp_path):
    r = _make()
    path = r.save(tmp_path / "run.dat", format="csv")
    assert path.name == "run.dat"
    assert path.read_text(encoding="utf-8").startswith("# cosim-results: 1\n")
    _same(r, Results.load(path, format="csv"))


def test_csv_layout(tmp_path):
    r = Results(
        np.array([0.0, 0.1 + 0.2]),
        np.array([[1.0, -0.0, 1e-300], [np.inf, np.nan, 2.5]]),
        {"a.u": (0, 1), "b.y": (1, 2)},
        units={"b.y": "rad"},
        metadata={"name": "x", "text": "line 1\nline 2"},
        complete=False,
        error="interrupted",
    )
    text = r.save(tmp_path / "r.csv").read_text(encoding="utf-8")
    assert text == (
        "# cosim-results: 1\n"
        '# signals: {"a.u": [0, 1], "b.y": [1, 2]}\n'
        '# units: {"b.y": "rad"}\n'
        '# metadata: {"name": "x", "text": "line 1\\nline 2"}\n'
        "# complete: false\n"
        '# error: "interrupted"\n'
        "time,a.u[0],b.y[0],b.y[1]\n"
        "0.0,1.0,-0.0,1e-300\n"
        "0.30000000000000004,inf,nan,2.5\n"
    )


def test_csv_reads_with_numpy_and_pandas(tmp_path):
    r = _hard_results(5)
    path = r.save(tmp_path / "r.csv")
    table = np.loadtxt(path, delimiter=",", skiprows=7)
    np.testing.assert_array_equal(_bits(table[:, 0]), _bits(r.time))
    np.testing.assert_array_equal(_bits(table[:, 1:]), _bits(r.data))
    pd = pytest.importorskip("pandas")
    frame = pd.read_csv(path, comment="#")
    assert list(frame.columns) == ["time", *r.columns()]
    np.testing.assert_array_equal(_bits(frame["arm.q[3]"].to_numpy()), _bits(r["arm.q[3]"]))


def test_plain_csv_without_comments_loads(tmp_path):
    path = tmp_path / "plain.csv"
    path.write_text("time,a.y,b.v[0],b.v[1]\n0,1,2,3\n0.5,4,5,6\n", encoding="utf-8")
    r = Results.load(path)
    assert dict(r.signals) == {"a.y": (0, 1), "b.v": (1, 2)}
    np.testing.assert_array_equal(r["b.v"], [[2.0, 3.0], [5.0, 6.0]])
    assert r.complete is True
    assert dict(r.metadata) == {}


def test_plain_csv_channel_selections_are_recovered(tmp_path):
    path = tmp_path / "plain.csv"
    path.write_text(
        "time,a.y[2],a.y[3],b.v[1],b.v[0],c.w[0],c.w[1],c.w[1]\n0,1,2,3,4,5,6,7\n",
        encoding="utf-8",
    )
    r = Results.load(path)
    assert dict(r.signals) == {
        "a.y[2:4]": (0, 2),
        "b.v[1]": (2, 1),
        "b.v": (3, 1),
        "c.w": (4, 2),
        "c.w[1]": (6, 1),
    }
    assert r["a.y[3]"][0] == 2.0
    assert r["c.w[1]"][0] == 7.0  # a recorded signal's own name comes first


def test_mat_layout_for_matlab_users(tmp_path):
    r = Results(
        np.arange(3.0),
        np.arange(12.0).reshape(3, 4),
        {"a_b.c": (0, 1), "a.b_c": (1, 2), "9x.y": (3, 1)},
        complete=False,
        error="interrupted",
    )
    m = scipy.io.loadmat(r.save(tmp_path / "r.mat"))
    assert m["time"].shape == (3, 1)
    assert m["data"].shape == (3, 4)
    assert [str(c[0][0]) for c in m["columns"]] == ["a_b.c[0]", "a.b_c[0]", "a.b_c[1]", "9x.y[0]"]
    struct = m["signals"][0, 0]
    assert struct.dtype.names == ("a_b_c", "a_b_c_2", "s9x_y")
    # MATLAB: data(:, signals.a_b_c_2) is result["a.b_c"]; indices are 1-based.
    np.testing.assert_array_equal(struct["a_b_c_2"], [[2.0, 3.0]])
    cols = struct["a_b_c_2"].astype(int)[0] - 1
    np.testing.assert_array_equal(m["data"][:, cols], r["a.b_c"])
    assert int(m["complete"][0, 0]) == 0
    assert str(m["error"][0]) == "interrupted"
    header = json.loads(str(m["header"][0]))
    assert header["signals"] == {"a_b.c": [0, 1], "a.b_c": [1, 2], "9x.y": [3, 1]}


# --------------------------------------------------------------------------- file errors


def test_format_errors(tmp_path):
    r = _make()
    with pytest.raises(InputError) as info:
        r.save(tmp_path / "run.txt")
    assert str(info.value) == (
        f"{tmp_path / 'run.txt'}: cannot tell the format from the suffix '.txt'; "
        "use .npz, .csv or .mat, or pass format="
    )
    with pytest.raises(InputError) as info:
        r.save(tmp_path / "run.npz", format="np")
    assert str(info.value) == (
        "format: unknown format 'np' (did you mean 'npz'?); use one of npz, csv, mat"
    )


def test_load_errors_name_the_file(tmp_path):
    missing = tmp_path / "none.npz"
    with pytest.raises(ConfigError) as info:
        Results.load(missing)
    assert str(info.value) == f"{missing}: no such results file"

    other = tmp_path / "other.npz"
    np.savez(other, x=np.zeros(2))
    with pytest.raises(ConfigError) as info:
        Results.load(other)
    assert str(info.value) == (f"{other}: not a cosim results file (no time, data, header array)")

    garbage = tmp_path / "garbage.mat"
    garbage.write_bytes(b"not a mat file")
    with pytest.raises(ConfigError, match=re.escape(f"{garbage}: cannot read mat results: ")):
        Results.load(garbage)

    npy = tmp_path / "single.npz"
    with npy.open("wb") as fh:
        np.save(fh, np.zeros(3))
    with pytest.raises(ConfigError) as info:
        Results.load(npy)
    assert str(info.value) == (
        f"{npy}: not a cosim results file (a single .npy array, not an .npz archive)"
    )

    broken = tmp_path / "broken.npz"
    broken.write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(ConfigError, match=re.escape(f"{broken}: cannot read npz results: ")):
        Results.load(broken)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("a,b\n1,2\n", "line 1: expected a header row starting with 'time'"),
        ("# only a comment\n", "line 1: expected a header row starting with 'time'"),
        ("time,a.y,a.y\n0,1,2\n", "line 1: the columns of 'a.y' appear twice"),
        ("time,a.y[0],b.y[0],a.y[0]\n0,1,2,3\n", "line 1: the columns of 'a.y' appear twice"),
        ("time,a.y[x]\n0,1\n", "signals: invalid name 'a.y[x]'"),
        (
            '# signals: {"a.y": [0, 2]}\ntime,a.y[0],b.y[0]\n0,1,2\n',
            "line 2: the header row does not match the '# signals' line",
        ),
        ("# signals: [1]\ntime\n0\n", "the '# signals' line is not a table"),
        ("# complete: nope\ntime\n0\n", "line 1: malformed 'complete' JSON"),
        ("# cosim-results: 2\ntime\n0\n", "unsupported results version 2"),
        ("time,a.y[0]\n0,x\n", "data rows after line 1:"),
        ("time,a.y[0]\n0,1,2\n", "data rows have 3 columns, the header row 2"),
        ("time,a.y[0]\n0,1\n1,2,3\n", "data rows after line 1:"),
        ("time,a.y[0]\n1,1\n0,2\n", "time: must be strictly increasing; sample 1 (0.0) follows"),
        ("# complete: false\n# error: null\ntime\n0\n", "error: an incomplete result needs"),
    ],
)
def test_malformed_csv_errors(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        Results.load(path)
    assert str(info.value).startswith(f"{path}: {message}"), str(info.value)


def test_load_accepts_str_paths(tmp_path):
    r = _make()
    path = str(tmp_path / "run.npz")
    r.save(path)
    _same(r, Results.load(path))
    assert isinstance(Results.load(Path(path)), Results)


@pytest.mark.parametrize(
    ("header", "message"),
    [
        ("{", "malformed header JSON"),
        ('{"format": "other"}', "not a cosim results file (no 'cosim-results' header)"),
        ('{"format": "cosim-results", "version": 2}', "unsupported results version 2"),
        ('{"format": "cosim-results", "version": 1}', "header lacks signals, units, metadata"),
        (
            '{"format": "cosim-results", "version": 1, "signals": {"a.y": [0, 3]}, '
            '"units": {}, "metadata": {}, "complete": true, "error": null}',
            "signals: 'a.y' ends at column 2 but data has 2 columns",
        ),
    ],
)
def test_npz_header_errors(tmp_path, header, message):
    path = tmp_path / "h.npz"
    np.savez(path, time=np.arange(2.0), data=np.zeros((2, 2)), header=np.array(header))
    with pytest.raises(ConfigError) as info:
        Results.load(path)
    assert str(info.value).startswith(f"{path}: {message}"), str(info.value)


@pytest.mark.parametrize("complete", [True, False])
def test_results_survive_pickle_and_a_process_boundary(complete):
    """A result crosses processes (sweep workers, Dask): a pickled copy is equal in every part,
    still read-only, and it arrives through a real child process unchanged."""
    import multiprocessing
    import pickle

    r = _make(3, complete=complete, error=None if complete else "stopped at t = 0.1 s")
    back = pickle.loads(pickle.dumps(r))
    assert np.array_equal(back.time, r.time)
    assert np.array_equal(back.data, r.data)
    assert dict(back.signals) == dict(r.signals)
    assert dict(back.units) == dict(r.units)
    assert dict(back.metadata) == dict(r.metadata)
    assert (back.complete, back.error) == (r.complete, r.error)
    assert not back.data.flags.writeable
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        echoed = pool.apply(pickle.loads, (pickle.dumps(r),))
    assert np.array_equal(echoed["arm.q"], r["arm.q"])
    assert echoed.error == r.error
